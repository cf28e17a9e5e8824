//! The programmed advisor of the trajectory-following study (thesis 5.2;
//! ALGORITHMS sections 10.2 and 11): looks at what the review page shows of
//! one execution, the ground path (logged odometry poses) drawn over the
//! target path, and answers with Table 5.1's operators
//! (`trajectory-table-5-1`: static changes of one action dimension, small
//! or large). Like [`crate::FeedbackTeacher`] it never sees the policy, its
//! data or any test run, and it writes only an annotation.
//!
//! Its targets are the thesis's (line 1130: "smooth sinusoidal trajectory
//! following with an absence of pauses and point turns"; line 1081: faster,
//! closer to the path). The rules, fixed from that text before any result
//! of this study existed (ARCHITECTURE.md, issue 13 set-up):
//!
//! 1. **Pauses and point turns.** A run of at least
//!    [`TrajectoryAdvisorConfig::min_fault_s`] where the drawn path hardly
//!    moves (below [`TrajectoryAdvisorConfig::pause_speed_mps`], the
//!    point-turn definition's speed), before the path's end is reached:
//!    "translational speed, large, inc" over the run.
//! 2. **Off the path.** A run of at least `min_fault_s` of moving steps
//!    further than [`TrajectoryAdvisorConfig::off_path_m`] from the target
//!    path and not heading back to it: "rotational speed, small" toward the
//!    path (cw when the robot is left of it), "large" where it got further
//!    than [`TrajectoryAdvisorConfig::far_off_path_m`].
//! 3. **Slow.** A run of at least `min_fault_s` of moving steps on the path
//!    (within `off_path_m`) slower than
//!    [`TrajectoryAdvisorConfig::target_speed_mps`]: "translational speed,
//!    small, inc".
//!
//! Segments never overlap (earlier rules first); the ends of every segment
//! move by a seeded few steps, as a person's selection does. A run with no
//! fault gets no annotation.

use lfd_feedback::{Annotation, OperatorSet};
use lfd_task::{Trajectory, angle_difference};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::teachers::feedback::{
    Draft, annotation_of, op, place, require_operators, require_positive, speeds, steps_in,
    turn_dir, turn_rates,
};
use crate::teachers::review::{ReviewPoint, ReviewView};

/// The advisor's thresholds (project choices, ARCHITECTURE.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryAdvisorConfig {
    /// Advisor id, recorded in annotations and on every point they make.
    pub name: String,
    /// The drawn path moving slower than this is a pause (m/s; the
    /// point-turn definition's 0.05 m/s, `lfd-task`).
    pub pause_speed_mps: f64,
    /// A fault shorter than this is not seen (s; 10 steps at 30 Hz, the
    /// point-turn definition's shortest run).
    pub min_fault_s: f64,
    /// Further than this from the target path is off it (m).
    pub off_path_m: f64,
    /// Further than this from the target path asks for the large rotational
    /// operator (m).
    pub far_off_path_m: f64,
    /// Moving slower than this on the path is slow (m/s; the positioning
    /// references' cruise speed, `lfd_world::REFERENCE_CRUISE_MPS`).
    pub target_speed_mps: f64,
    /// The path's end counts as reached within this distance (m; the
    /// task's end tolerance).
    pub end_tolerance_m: f64,
    /// Largest shift of a segment end, in steps.
    pub selection_jitter_steps: u32,
}

impl Default for TrajectoryAdvisorConfig {
    fn default() -> Self {
        Self {
            name: "sim-advisor".to_owned(),
            pause_speed_mps: 0.05,
            min_fault_s: 1.0 / 3.0,
            off_path_m: 0.1,
            far_off_path_m: 0.3,
            target_speed_mps: crate::REFERENCE_CRUISE_MPS,
            end_tolerance_m: lfd_task::TRAJECTORY_END_TOLERANCE_M,
            selection_jitter_steps: 3,
        }
    }
}

/// What the advisor made of an execution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryVerdict {
    /// No fault seen: no advice.
    Good,
    /// Paused or point-turned on the way (and perhaps more).
    Paused,
    /// Left the path (and perhaps slow).
    OffPath,
    /// Only slow.
    Slow,
}

/// The advisor's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryReview {
    /// What the advisor saw.
    pub verdict: TrajectoryVerdict,
    /// The annotation, when there is something to say.
    pub annotation: Option<Annotation>,
}

/// Operators (and parameters) the rules use.
const USED: [(&str, &[&str]); 4] = [
    ("rot_static_small", &["cw", "ccw"]),
    ("rot_static_large", &["cw", "ccw"]),
    ("tr_static_small", &["inc"]),
    (TR_LARGE, &["inc"]),
];
const TR_LARGE: &str = "tr_static_large";

/// The programmed trajectory advisor (module documentation).
#[derive(Debug, Clone)]
pub struct TrajectoryAdvisor {
    config: TrajectoryAdvisorConfig,
    operator_set: String,
    seed: u64,
}

/// Where a drawn point lies against the target path.
#[derive(Debug, Clone, Copy)]
struct Projection {
    /// Signed distance, left of the path positive (m).
    offset_m: f64,
    /// Heading of the path at the nearest point (rad).
    tangent_rad: f64,
    /// Distance along the path to the nearest point (m).
    along_m: f64,
}

fn project(path: &Trajectory, x_m: f64, y_m: f64) -> Projection {
    let w = path.waypoints_world();
    let mut best = (f64::INFINITY, 0.0, 0.0, 0.0);
    let mut along = 0.0;
    for s in w.windows(2) {
        let (a, b) = (s[0], s[1]);
        let d = b - a;
        let len2 = d.norm_squared();
        let len = len2.sqrt();
        let t = if len2 > 0.0 {
            (((x_m - a.x) * d.x + (y_m - a.y) * d.y) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (px, py) = (a.x + t * d.x, a.y + t * d.y);
        let dist = (x_m - px).hypot(y_m - py);
        if dist < best.0 {
            let cross = d.x * (y_m - a.y) - d.y * (x_m - a.x);
            let sign = if cross >= 0.0 { 1.0 } else { -1.0 };
            best = (dist, sign * dist, d.y.atan2(d.x), along + t * len);
        }
        along += len;
    }
    Projection {
        offset_m: best.1,
        tangent_rad: best.2,
        along_m: best.3,
    }
}

impl TrajectoryAdvisor {
    /// An advisor choosing from `operators` (which must offer the operators
    /// the rules use: Table 5.1 does), seeded.
    pub fn new(
        config: TrajectoryAdvisorConfig,
        operators: &OperatorSet,
        seed: u64,
    ) -> Result<Self, Error> {
        require_operators(operators, &USED)?;
        require_positive(&[
            ("advisor.pause_speed_mps", config.pause_speed_mps),
            ("advisor.min_fault_s", config.min_fault_s),
            ("advisor.off_path_m", config.off_path_m),
            ("advisor.far_off_path_m", config.far_off_path_m),
            ("advisor.target_speed_mps", config.target_speed_mps),
            ("advisor.end_tolerance_m", config.end_tolerance_m),
        ])?;
        Ok(Self {
            config,
            operator_set: operators.name().to_owned(),
            seed,
        })
    }

    /// The advisor's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// Reviews one execution of following `path` (drawn on the page under
    /// the robot's). Deterministic in (seed, view, path).
    pub fn review(&self, view: &ReviewView, path: &Trajectory) -> TrajectoryReview {
        let (verdict, drafts) = self.judge(&view.path, path);
        let n = view.path.len();
        let drafts = place(drafts, n, n.max(1));
        if drafts.is_empty() {
            return TrajectoryReview {
                verdict: TrajectoryVerdict::Good,
                annotation: None,
            };
        }
        TrajectoryReview {
            verdict,
            annotation: Some(annotation_of(
                drafts,
                view,
                self.seed,
                self.config.selection_jitter_steps,
                &self.config.name,
                Some(&self.operator_set),
            )),
        }
    }

    fn judge(&self, p: &[ReviewPoint], path: &Trajectory) -> (TrajectoryVerdict, Vec<Draft>) {
        let c = &self.config;
        let n = p.len();
        if n < 2 {
            return (TrajectoryVerdict::Good, Vec::new());
        }
        let min_steps = steps_in(p, c.min_fault_s);
        let speed = speeds(p);
        let turn = turn_rates(p);
        let proj: Vec<Projection> = p.iter().map(|q| project(path, q.x_m, q.y_m)).collect();
        let length = path.length_m();
        let end = path.end();
        // Steps from the first one within the end tolerance on are the end
        // of the run, not a pause.
        let reached = p
            .iter()
            .position(|q| (q.x_m - end.x).hypot(q.y_m - end.y) <= c.end_tolerance_m)
            .unwrap_or(n);
        let moving = |i: usize| speed[i] >= c.pause_speed_mps;
        let mut drafts = Vec::new();
        let mut verdict = TrajectoryVerdict::Good;

        // 1. Pauses and point turns.
        for (first, last) in runs(0..reached, min_steps, |i| !moving(i)) {
            verdict = TrajectoryVerdict::Paused;
            let turning = turn[first..=last].iter().any(|w| w.abs() > 0.1);
            drafts.push(Draft {
                first,
                last,
                feedback: op(TR_LARGE, Some("inc")),
                note: if turning {
                    "point turn: keep driving through the bend"
                } else {
                    "paused: keep driving"
                },
            });
        }

        // 2. Off the path, not heading back to it.
        let away = |i: usize| {
            let e = proj[i].offset_m;
            // Heading relative to the path, positive to its left: heading
            // back means turned toward the side the path is on.
            let rel = angle_difference(p[i].theta_rad, proj[i].tangent_rad);
            moving(i) && e.abs() > c.off_path_m && e.signum() * rel.sin() > -0.05
        };
        for (first, last) in runs(0..reached, min_steps, away) {
            if verdict == TrajectoryVerdict::Good {
                verdict = TrajectoryVerdict::OffPath;
            }
            let far = proj[first..=last]
                .iter()
                .any(|q| q.offset_m.abs() > c.far_off_path_m);
            // Left of the path: turn clockwise back to it.
            let dir = turn_dir(-proj[first].offset_m);
            drafts.push(Draft {
                first,
                last,
                feedback: op(
                    if far {
                        "rot_static_large"
                    } else {
                        "rot_static_small"
                    },
                    Some(dir),
                ),
                note: "off the path and not coming back: turn toward it",
            });
        }

        // 3. Slow on the path (short of its end by more than a braking
        // distance's worth of the end tolerance).
        let slow = |i: usize| {
            moving(i)
                && speed[i] < c.target_speed_mps
                && proj[i].offset_m.abs() <= c.off_path_m
                && proj[i].along_m < length - c.end_tolerance_m
        };
        for (first, last) in runs(0..reached, min_steps, slow) {
            if verdict == TrajectoryVerdict::Good {
                verdict = TrajectoryVerdict::Slow;
            }
            drafts.push(Draft {
                first,
                last,
                feedback: op("tr_static_small", Some("inc")),
                note: "slow along the path: faster",
            });
        }
        (verdict, drafts)
    }
}

/// Maximal runs `first..=last` within `range` where `hold` holds, at least
/// `min_steps` long.
fn runs(
    range: std::ops::Range<usize>,
    min_steps: usize,
    hold: impl Fn(usize) -> bool,
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = range.start;
    while i < range.end {
        if !hold(i) {
            i += 1;
            continue;
        }
        let first = i;
        while i < range.end && hold(i) {
            i += 1;
        }
        if i - first >= min_steps.max(1) {
            out.push((first, i - 1));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_projection_is_signed_left_positive_with_the_tangent_and_progress() {
        let line = Trajectory::from_xy_m(&[(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)]).expect("path");
        let left = project(&line, 1.0, 0.3);
        assert!((left.offset_m - 0.3).abs() < 1e-12);
        assert!(left.tangent_rad.abs() < 1e-12);
        assert!((left.along_m - 1.0).abs() < 1e-12);
        let right = project(&line, 1.0, -0.2);
        assert!((right.offset_m + 0.2).abs() < 1e-12);
        // On the second leg (heading +y), x > 2 is to its right.
        let second = project(&line, 2.5, 1.0);
        assert!((second.offset_m + 0.5).abs() < 1e-12);
        assert!((second.tangent_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((second.along_m - 3.0).abs() < 1e-12);
    }

    #[test]
    fn runs_are_maximal_and_long_enough() {
        let on = [0, 1, 1, 1, 0, 1, 0, 1, 1];
        let got = runs(0..on.len(), 2, |i| on[i] == 1);
        assert_eq!(got, [(1, 3), (7, 8)]);
        assert_eq!(runs(0..4, 2, |i| on[i] == 1), [(1, 3)]);
        assert!(runs(0..0, 1, |_| true).is_empty());
    }
}
