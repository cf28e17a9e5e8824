//! The world side of the A-OPI trajectory-following study (thesis 5.2;
//! ALGORITHMS 10.2): the world configuration, how executions end, the
//! advisor's subgoals on the study's sinusoid, and the study's figures of an
//! episode.
//!
//! The world is [`PositioningWorld`] with the task `trajectory-following`
//! ([`WorldConfig::trajectory_following`]); an episode's spec carries the
//! path ([`crate::EpisodeSpec::trajectory_demonstration`],
//! [`crate::EpisodeSpec::trajectory_execution`]), which is its task context,
//! and the goal its logs record is the path's end. The path, its metrics
//! and the definition of a point turn are `lfd-task`'s
//! ([`Trajectory::study_sinusoid`], [`TrajectoryFollowing`]), so the
//! converter and `lfd eval` compute the same figures from the same trace.
//!
//! # How an execution ends
//!
//! An execution ends when the robot has reached the end of the path: its
//! measured (odometry) position within
//! [`lfd_task::TrajectoryFollowing`]'s end tolerance (0.3 m) of the path's
//! last point, the task's success criterion, checked by the runtime's core
//! at every step ([`TRAJECTORY_EXECUTION_END_RULE`], `EndRule::OnSuccess`);
//! or at [`TRAJECTORY_EXECUTION_MAX_DURATION_S`]; or by one of the core's
//! safety stops. Not the positioning world's at-rest rule: the study's
//! demonstrations pause at the bends (thesis line 1130), and a policy that
//! learned those pauses would end there. The core ends a run at the step it
//! first finds the end reached, so the execution time is the time to reach
//! the end, not to come to rest after it.

use lfd_control::EndRule;
use lfd_task::{Trajectory, TrajectoryFollowing};

use crate::Error;
use crate::teachers::subgoal::Subgoal;
use crate::world::{DEFAULT_LOG_EPOCH_NS, EpisodeResult, PositioningWorld, WorldConfig};

/// How trajectory-following executions end: as soon as the task's success
/// criterion holds (the end of the path is reached; module documentation).
pub const TRAJECTORY_EXECUTION_END_RULE: EndRule = EndRule::OnSuccess;

/// The longest trajectory-following execution (s). A choice: the thesis's
/// slowest average execution took 11.35 s (Baseline, Table 5.2, line 1101);
/// 30 s leaves a slow policy time to finish, and a policy that stalls is
/// stopped within three times that.
pub const TRAJECTORY_EXECUTION_MAX_DURATION_S: f64 = 30.0;

/// Subgoals the advisor gives the demonstration's go-to-subgoal teacher:
/// "a sequence of five (x, y) subgoal locations" (thesis line 1130).
pub const STUDY_SUBGOAL_COUNT: usize = 5;

impl WorldConfig {
    /// The trajectory-following world on an RMP 200 with level-1 noise: the
    /// positioning world's robot and noise, the task `trajectory-following`.
    pub fn trajectory_following() -> Self {
        Self {
            task: TrajectoryFollowing::NAME.to_owned(),
            log_epoch_ns: DEFAULT_LOG_EPOCH_NS,
            ..Self::positioning()
        }
    }
}

/// The advisor's five subgoals on the study's sinusoid
/// ([`Trajectory::study_sinusoid`]), in driving order: on the curve at
/// `x = 0.8, 1.6, 2.4, 3.2, 4.0` m, the last at the path's end. The thesis
/// says only that there were five, shown as "end points of the blue line
/// segments" of its Figure 5.6 (line 1130), which is not in the text;
/// spacing them evenly along x is the choice made here. On this curve the
/// straight legs between them bend by 1.30 rad near the crest and the
/// trough (after the first and the fourth subgoal) and by 0.55 rad after
/// the second and the third; the first leg is 0.87 rad off the start
/// heading.
pub fn study_subgoals() -> [Subgoal; STUDY_SUBGOAL_COUNT] {
    let step_m = Trajectory::STUDY_LENGTH_M / STUDY_SUBGOAL_COUNT as f64;
    std::array::from_fn(|i| {
        let x_m = step_m * (i + 1) as f64;
        Subgoal {
            x_m,
            y_m: Trajectory::study_sinusoid_y_m(x_m),
        }
    })
}

/// A trajectory's waypoints as the simulator's `sim.trajectory` log key
/// writes them: `x,y` pairs (m, shortest round-trip decimal) joined by `;`.
pub fn format_waypoints(trajectory: &Trajectory) -> String {
    let mut s = String::new();
    for (i, p) in trajectory.waypoints_world().iter().enumerate() {
        if i > 0 {
            s.push(';');
        }
        s.push_str(&format!("{},{}", p.x, p.y));
    }
    s
}

/// The trajectory a `sim.trajectory` log key names ([`format_waypoints`]),
/// so that a log alone gives an episode's path back (a converter or an
/// evaluation scoring a simulated run). Refuses a malformed pair, a
/// non-finite coordinate and fewer than two waypoints, naming the pair.
pub fn parse_waypoints(text: &str) -> Result<Trajectory, Error> {
    let bad = |pair: usize, reason: String| Error::TrajectoryText { pair, reason };
    let mut points = Vec::new();
    for (i, item) in text.split(';').enumerate() {
        let Some((x, y)) = item.split_once(',') else {
            return Err(bad(i, format!("`{item}` is not `x,y`")));
        };
        let num = |w: &str| match w.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(bad(i, format!("`{w}` is not a finite number"))),
        };
        points.push((num(x)?, num(y)?));
    }
    Trajectory::from_xy_m(&points).map_err(|e| bad(0, e.to_string()))
}

impl EpisodeResult {
    /// Execution time (s, thesis Table 5.2): the task's `execution_time_s`,
    /// from the first to the last step. NaN for an episode without it.
    pub fn execution_time_s(&self) -> f64 {
        self.metrics.get("execution_time_s").unwrap_or(f64::NAN)
    }

    /// Precision (m^2, thesis line 1065): the mean squared distance of the
    /// true path to the trajectory. NaN for an episode without one.
    pub fn precision_m2(&self) -> f64 {
        self.metrics.get("precision_m2").unwrap_or(f64::NAN)
    }

    /// The number of point turns (measured speeds;
    /// [`TrajectoryFollowing::point_turns`]). `None` for an episode without
    /// the metric.
    pub fn point_turns(&self) -> Option<usize> {
        self.metrics.get("point_turns").map(|n| n as usize)
    }
}

impl PositioningWorld {
    /// Whether this world runs the trajectory-following task.
    pub fn follows_trajectories(&self) -> bool {
        self.config().task == TrajectoryFollowing::NAME
    }
}
