//! An executed episode as feedback needs it: per step the state, the
//! observation and action, and how the policy made the prediction.

use lfd_task::{RobotState, Task, TaskContext};

use crate::Error;
use crate::ids::is_sha256_hex;

/// How the runtime predicted one step (the `/policy/step` record).
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionInfo {
    /// Id of the point that made the prediction (the nearest for LWR, the
    /// critique-scaled nearest for BC).
    pub predicting_point_id: u64,
    /// Support: scaled Euclidean distance from the query to the nearest
    /// point of the predicting sub-policy's dataset.
    pub support_distance: f64,
    /// `l_t`, squared scaled distance to the predicting point (BC). When the
    /// log does not carry it, `support_distance^2` is used, which is exact
    /// for LWR, where the predicting point is the nearest one.
    pub predicting_sq_distance: Option<f64>,
    /// Name of the sub-policy that predicted (FPS primitive or feedback
    /// policy, DWL source), if the policy has several.
    pub sub_policy: Option<String>,
}

impl PredictionInfo {
    /// `l_t` as the critique update uses it.
    pub fn critique_sq_distance(&self) -> f64 {
        self.predicting_sq_distance
            .unwrap_or(self.support_distance * self.support_distance)
    }
}

/// One control step of an execution.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecutionStep {
    /// `k` on the episode's step grid (the steps table's `step_index`);
    /// annotation step ranges refer to these numbers. Gaps are allowed.
    pub step_index: u64,
    /// Time since the episode's start, s (the steps table's `t_s`).
    pub time_s: f64,
    /// The robot state the observation was computed from (pose, measured
    /// speeds, and whatever history or sensors the task needs).
    pub state: RobotState,
    /// Observation `z`, as executed.
    pub z: Vec<f64>,
    /// Action `a`, as executed.
    pub a: Vec<f64>,
    /// The prediction record; `None` for steps no policy predicted (a
    /// demonstration), which can be credited but not critiqued.
    pub prediction: Option<PredictionInfo>,
}

impl ExecutionStep {
    /// A step from a planar pose and measured speeds, as a steps-table row
    /// gives them.
    #[allow(clippy::too_many_arguments)]
    pub fn from_pose(
        step_index: u64,
        time_s: f64,
        pose: [f64; 3],
        v_mps: f64,
        omega_radps: f64,
        z: Vec<f64>,
        a: Vec<f64>,
        prediction: Option<PredictionInfo>,
    ) -> Self {
        Self {
            step_index,
            time_s,
            state: RobotState::from_pose(pose[0], pose[1], pose[2], v_mps, omega_radps),
            z,
            a,
            prediction,
        }
    }
}

/// One executed episode.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecutionTrace {
    /// SHA-256 (hex) of the log file the episode was recorded in.
    pub log_sha256: String,
    /// Episode number within that log.
    pub episode_id: u64,
    /// The episode's task context (its goal); constant over the episode.
    pub context: TaskContext,
    /// Primitive label of the episode, if it had one (FPS phase 1).
    pub primitive: Option<String>,
    /// Steps in order of `step_index`.
    pub steps: Vec<ExecutionStep>,
}

impl ExecutionTrace {
    /// Checks the trace against a task: hash format, increasing step
    /// indices, finite non-decreasing times, vector lengths, finite values.
    pub fn validate(&self, task: &dyn Task) -> Result<(), Error> {
        let bad = |reason: String| Err(Error::InvalidTrace { reason });
        if !is_sha256_hex(&self.log_sha256) {
            return bad(format!(
                "log_sha256 `{}` is not a SHA-256 in hex",
                self.log_sha256
            ));
        }
        let obs_dim = task.obs_dim();
        let action_dim = task.action_spec().len();
        let mut previous: Option<&ExecutionStep> = None;
        for s in &self.steps {
            let k = s.step_index;
            if let Some(p) = previous {
                if s.step_index <= p.step_index {
                    return bad(format!(
                        "step_index {k} follows {}; indices must increase",
                        p.step_index
                    ));
                }
                if s.time_s < p.time_s {
                    return bad(format!("step {k}: time goes backwards"));
                }
            }
            if !s.time_s.is_finite() {
                return bad(format!("step {k}: time is not finite"));
            }
            if s.z.len() != obs_dim || s.a.len() != action_dim {
                return bad(format!(
                    "step {k}: z has {} values and a {}; task `{}` needs {obs_dim} and {action_dim}",
                    s.z.len(),
                    s.a.len(),
                    task.name()
                ));
            }
            if s.z.iter().chain(&s.a).any(|v| !v.is_finite()) {
                return bad(format!("step {k}: z or a holds a non-finite value"));
            }
            if let Some(p) = &s.prediction {
                let l = p.critique_sq_distance();
                let finite_non_negative = |x: f64| x.is_finite() && x >= 0.0;
                if !(finite_non_negative(p.support_distance) && finite_non_negative(l)) {
                    return bad(format!(
                        "step {k}: support distance {} / l_t {l} must be finite and non-negative",
                        p.support_distance
                    ));
                }
            }
            previous = Some(s);
        }
        Ok(())
    }

    /// First and last step index, if the trace has steps.
    pub fn step_span(&self) -> Option<(u64, u64)> {
        Some((
            self.steps.first()?.step_index,
            self.steps.last()?.step_index,
        ))
    }
}
