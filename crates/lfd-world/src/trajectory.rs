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
//!
//! # A reference controller
//!
//! [`PathFollower`] is a programmed pure-pursuit controller that follows
//! the path smoothly, for a report to set beside the learned policies (as
//! the positioning study's [`crate::ReferencePolicy`]): it never turns on
//! the spot and never pauses. It sees only the task's observation, the
//! odometry pose, as a learned policy does.

use lfd_control::{EndRule, Predictor};
use lfd_policy::Prediction;
use lfd_task::{Trajectory, TrajectoryFollowing, wrap_angle};

use crate::{REFERENCE_BRAKING_MPS2, REFERENCE_CRUISE_MPS};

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
/// writes them ([`Trajectory::waypoints_text`]).
pub fn format_waypoints(trajectory: &Trajectory) -> String {
    trajectory.waypoints_text()
}

/// The trajectory a `sim.trajectory` log key names
/// ([`Trajectory::from_waypoints_text`]), so that a log alone gives an
/// episode's path back (a converter or an evaluation scoring a simulated
/// run). Refuses a malformed pair, a non-finite coordinate and fewer than
/// two waypoints, naming the pair.
pub fn parse_waypoints(text: &str) -> Result<Trajectory, Error> {
    Trajectory::from_waypoints_text(text).map_err(|e| match e {
        lfd_task::Error::WaypointsText { pair, reason } => Error::TrajectoryText { pair, reason },
        other => Error::TrajectoryText {
            pair: 0,
            reason: other.to_string(),
        },
    })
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

/// Look-ahead distance of [`PathFollower`] along the path, m. A choice:
/// about the robot's length (the RMP 200's 0.54 m track width, rounded
/// down), short against the 0.41 m radius of the sinusoid's sharpest bends
/// only by as much as a pure-pursuit follower cuts a corner.
pub const PATH_FOLLOWER_LOOKAHEAD_M: f64 = 0.5;

/// Largest turn rate [`PathFollower`] asks for, rad/s: the demonstration
/// teacher's largest turn while driving (its `max_turn_radps` default).
pub const PATH_FOLLOWER_MAX_TURN_RADPS: f64 = 1.0;

/// How far ahead of its last progress the follower looks for the nearest
/// point of the path, m (so that it never jumps to a later part of the path
/// that happens to pass near).
const PATH_FOLLOWER_SEARCH_M: f64 = 1.0;

/// A pure-pursuit path follower (module documentation): steers toward the
/// point [`PATH_FOLLOWER_LOOKAHEAD_M`] further along the path than the
/// nearest one, `omega = 2 v sin(alpha) / L`, at the positioning
/// references' cruise speed ([`REFERENCE_CRUISE_MPS`]) and braking rule
/// ([`REFERENCE_BRAKING_MPS2`], `v = sqrt(2 a d)` to the end), slowed so
/// that the turn stays within [`PATH_FOLLOWER_MAX_TURN_RADPS`]. Its
/// observation is the trajectory task's `(x, y, theta)`.
#[derive(Debug, Clone)]
pub struct PathFollower {
    waypoints: Vec<(f64, f64)>,
    /// Arc length at each waypoint, m.
    arc_m: Vec<f64>,
    /// Index of the nearest waypoint at the last step (progress).
    progress: usize,
}

impl PathFollower {
    /// A follower of `trajectory`, starting from its beginning.
    pub fn new(trajectory: &Trajectory) -> Self {
        let waypoints: Vec<(f64, f64)> = trajectory
            .waypoints_world()
            .iter()
            .map(|p| (p.x, p.y))
            .collect();
        let mut arc_m = Vec::with_capacity(waypoints.len());
        let mut s = 0.0;
        for (i, p) in waypoints.iter().enumerate() {
            if i > 0 {
                let q = waypoints[i - 1];
                s += (p.0 - q.0).hypot(p.1 - q.1);
            }
            arc_m.push(s);
        }
        Self {
            waypoints,
            arc_m,
            progress: 0,
        }
    }

    /// The command at the odometry pose `(x, y, theta)`.
    fn action(&mut self, x: f64, y: f64, theta: f64) -> [f64; 2] {
        let d = |i: usize| {
            let p = self.waypoints[i];
            (p.0 - x).hypot(p.1 - y)
        };
        let last = self.waypoints.len() - 1;
        let horizon = self.arc_m[self.progress] + PATH_FOLLOWER_SEARCH_M;
        let mut nearest = self.progress;
        for i in self.progress..=last {
            if self.arc_m[i] > horizon {
                break;
            }
            if d(i) < d(nearest) {
                nearest = i;
            }
        }
        self.progress = nearest;
        let target_arc = self.arc_m[nearest] + PATH_FOLLOWER_LOOKAHEAD_M;
        let target = (nearest..=last)
            .find(|&i| self.arc_m[i] >= target_arc)
            .unwrap_or(last);
        let (tx, ty) = self.waypoints[target];
        let alpha = wrap_angle((ty - y).atan2(tx - x) - theta);
        let remaining_m = self.arc_m[last] - self.arc_m[nearest] + d(nearest);
        let mut v = REFERENCE_CRUISE_MPS.min((2.0 * REFERENCE_BRAKING_MPS2 * remaining_m).sqrt());
        let bend = 2.0 * alpha.sin().abs() / PATH_FOLLOWER_LOOKAHEAD_M;
        if bend > 0.0 {
            v = v.min(PATH_FOLLOWER_MAX_TURN_RADPS / bend);
        }
        let omega = (v * 2.0 * alpha.sin() / PATH_FOLLOWER_LOOKAHEAD_M)
            .clamp(-PATH_FOLLOWER_MAX_TURN_RADPS, PATH_FOLLOWER_MAX_TURN_RADPS);
        [v, omega]
    }
}

impl Predictor for PathFollower {
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        if z.len() != 3 || z.iter().any(|v| !v.is_finite()) {
            return Err(lfd_policy::Error::DimensionMismatch {
                what: "path follower observation (x, y, theta: 3 finite values)",
                expected: 3,
                found: z.len(),
            });
        }
        Ok(crate::reference::programmed_prediction(
            self.action(z[0], z[1], z[2]),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_path_follower_steers_toward_the_path_ahead_and_slows_to_its_end() {
        let path = Trajectory::study_sinusoid();
        let mut f = PathFollower::new(&path);
        // At the start, heading along x: the path climbs at 57 degrees, so
        // it turns left, slowed so the turn stays within the bound.
        let [v, w] = f.action(0.0, 0.0, 0.0);
        assert!(v > 0.0 && v < REFERENCE_CRUISE_MPS, "{v}");
        assert!((w - PATH_FOLLOWER_MAX_TURN_RADPS).abs() < 1e-9, "{w}");
        // Driven along the path, heading along it: progress follows, the
        // speed is cruise where the path is straight enough, it turns right
        // after the crest, and it brakes toward the end.
        let mut f = PathFollower::new(&path);
        let tangent = |x: f64| {
            let k = std::f64::consts::TAU / Trajectory::STUDY_WAVELENGTH_M;
            (Trajectory::STUDY_AMPLITUDE_M * k * (k * x).cos()).atan()
        };
        let mut at = |x: f64| f.action(x, Trajectory::study_sinusoid_y_m(x), tangent(x));
        for i in 0..100 {
            at(i as f64 * 0.01);
        }
        let [v, w] = at(1.0);
        assert!(
            v > 0.0 && w < 0.0,
            "the path bends right after the crest: {v} {w}"
        );
        let [v, w] = at(2.0);
        assert!((v - REFERENCE_CRUISE_MPS).abs() < 1e-9, "{v}");
        assert!(w.abs() < 0.3, "nearly straight at the zero crossing: {w}");
        for i in 200..390 {
            at(i as f64 * 0.01);
        }
        let [v, _] = at(3.95);
        assert!(v < REFERENCE_CRUISE_MPS, "brakes toward the end: {v}");
        assert_eq!(f.progress, 395);
        // It never jumps back, nor more than its search ahead.
        let mut f = PathFollower::new(&path);
        f.action(1.0, 1.0, 0.0);
        let p = f.progress;
        assert!(f.arc_m[p] <= PATH_FOLLOWER_SEARCH_M + 1e-9);
        f.action(3.9, 0.0, 0.0);
        assert!(f.progress >= p && f.arc_m[f.progress] <= f.arc_m[p] + PATH_FOLLOWER_SEARCH_M);
        f.action(0.0, 0.0, 0.0);
        assert!(f.progress >= p);
        // Only the task's 3-D observation is accepted.
        assert!(f.predict(&[0.0, 0.0]).is_err());
        assert!(f.predict(&[0.0, f64::NAN, 0.0]).is_err());
        assert!(f.predict(&[0.0, 0.0, 0.0]).is_ok());
    }
}
