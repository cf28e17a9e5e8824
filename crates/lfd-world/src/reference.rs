//! Reference policies of the positioning study (issue 12, item 4): two
//! programmed controllers evaluated beside the learned policies on the same
//! test goals, to show how lenient the thesis's success test is (final
//! position within 1.0 m and heading within pi/2 of the goal, thesis 5.3.1.3
//! line 1188).
//!
//! - [`ReferencePolicy::StraightAndStop`]: drive straight ahead 1.7 m and
//!   stop, whatever the goal. The adopted goal box is `x in [1.0, 2.4] m`,
//!   `y in [-1.9, 2.1] m`, `theta in [-1.0, 2.1] rad`
//!   ([`crate::GoalBounds::POSITIONING`]); 1.7 m is its x centre, so every
//!   goal with `|y| < 1.0 m` and a heading within pi/2 of 0 counts as reached
//!   without looking at the goal at all.
//! - [`ReferencePolicy::PositionOnly`]: turn towards the goal position,
//!   drive to it and stop there, ignoring the goal heading; it succeeds
//!   wherever the heading the robot arrives with is within pi/2 of the
//!   goal's.
//!
//! Both see only what a learned policy sees: the task's observation `z`
//! (squared goal distance, bearing, heading error) computed by the control
//! core from odometry, so they suffer the same dead-reckoning drift. The
//! straight-line controller also needs where it started, which `z` and the
//! goal give: the odometry pose is the goal pose minus the observed offset.
//! Their commands pass the runtime's limits like any policy's. Speeds are
//! the demonstration teacher's cruise range (0.7-1.0 m/s, its default), at
//! its lower end, with the same braking rule `v = sqrt(2 a d)` at the
//! standard deceleration.

use lfd_control::Predictor;
use lfd_log::Goal;
use lfd_policy::Prediction;
use serde::{Deserialize, Serialize};

/// Distance the straight-line reference drives, m.
pub const STRAIGHT_DISTANCE_M: f64 = 1.7;
/// Cruise speed of both references, m/s (the demonstration teacher's lower
/// cruise bound).
pub const REFERENCE_CRUISE_MPS: f64 = 0.7;
/// Braking deceleration of the speed profile `sqrt(2 a d)`, m/s^2 (the
/// rmp200 teaching profile's standard deceleration, half its maximum).
pub const REFERENCE_BRAKING_MPS2: f64 = 0.5;
/// The position-only reference stops within this distance of the goal, m.
pub const POSITION_ONLY_STOP_M: f64 = 0.05;
/// Steering gain of the position-only reference, (rad/s) per rad of bearing.
pub const POSITION_ONLY_TURN_GAIN: f64 = 1.5;
/// Largest turn rate the position-only reference asks for, rad/s.
pub const POSITION_ONLY_MAX_TURN_RADPS: f64 = 1.0;
/// Bearing beyond which the position-only reference turns in place, rad.
pub const POSITION_ONLY_TURN_IN_PLACE_RAD: f64 = 0.5;

/// A programmed reference controller (module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferencePolicy {
    /// Drive straight 1.7 m and stop.
    StraightAndStop,
    /// Reach the goal position; ignore the goal heading.
    PositionOnly,
    /// The ball-interception study's hand-written teacher
    /// ([`crate::ball::TeacherPredictor`]): the "demonstration policy" the
    /// thesis evaluates on its test set beside the learner (3.2.1.3).
    BallTeacher,
}

impl ReferencePolicy {
    /// The positioning study's two references, in report order.
    pub const ALL: [Self; 2] = [Self::StraightAndStop, Self::PositionOnly];

    /// The references of `task`'s world, in report order (none for a task
    /// without).
    pub fn for_task(task: &str) -> &'static [Self] {
        match task {
            lfd_task::Positioning::NAME | lfd_task::Positioning::NAME_WITH_ACTION => &Self::ALL,
            lfd_task::BallInterception::NAME => &[Self::BallTeacher],
            _ => &[],
        }
    }

    /// Name used in files and reports (`straight-and-stop`).
    pub fn name(self) -> &'static str {
        match self {
            Self::StraightAndStop => "straight-and-stop",
            Self::PositionOnly => "position-only",
            Self::BallTeacher => "ball-teacher",
        }
    }

    /// What it does, for a report.
    pub fn description(self) -> &'static str {
        match self {
            Self::StraightAndStop => "drive straight 1.7 m and stop (ignores the goal)",
            Self::PositionOnly => "drive to the goal position, ignore its heading",
            Self::BallTeacher => "the demonstration teacher (pursuit of the ball without lead)",
        }
    }

    /// The controller for one episode towards `goal`.
    pub fn predictor(self, goal: Goal) -> ReferencePredictor {
        ReferencePredictor { policy: self, goal }
    }
}

impl std::str::FromStr for ReferencePolicy {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        [Self::StraightAndStop, Self::PositionOnly, Self::BallTeacher]
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| {
                format!(
                    "reference policy `{s}`: the references are straight-and-stop, position-only, ball-teacher"
                )
            })
    }
}

/// A reference controller running one episode.
#[derive(Debug, Clone, Copy)]
pub struct ReferencePredictor {
    policy: ReferencePolicy,
    goal: Goal,
}

fn braking_speed(remaining_m: f64) -> f64 {
    (2.0 * REFERENCE_BRAKING_MPS2 * remaining_m.max(0.0))
        .sqrt()
        .min(REFERENCE_CRUISE_MPS)
}

impl ReferencePredictor {
    fn action(&self, z: &[f64]) -> [f64; 2] {
        let (distance_m, bearing, heading_error) = (z[0].max(0.0).sqrt(), z[1], z[2]);
        match self.policy {
            ReferencePolicy::StraightAndStop => {
                // Odometry pose from the goal and the observed offset.
                let theta = self.goal.theta_rad - heading_error;
                let x = self.goal.x_m - distance_m * (theta + bearing).cos();
                let remaining = STRAIGHT_DISTANCE_M - x;
                if remaining <= 0.0 {
                    [0.0, 0.0]
                } else {
                    [braking_speed(remaining), 0.0]
                }
            }
            // `predict` hands the ball teacher's observation to it.
            ReferencePolicy::BallTeacher => [0.0, 0.0],
            ReferencePolicy::PositionOnly => {
                if distance_m < POSITION_ONLY_STOP_M {
                    return [0.0, 0.0];
                }
                let omega = (POSITION_ONLY_TURN_GAIN * bearing)
                    .clamp(-POSITION_ONLY_MAX_TURN_RADPS, POSITION_ONLY_MAX_TURN_RADPS);
                let v = if bearing.abs() > POSITION_ONLY_TURN_IN_PLACE_RAD {
                    0.0
                } else {
                    braking_speed(distance_m - POSITION_ONLY_STOP_M) * bearing.cos()
                };
                [v, omega]
            }
        }
    }
}

impl Predictor for ReferencePredictor {
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        if self.policy == ReferencePolicy::BallTeacher {
            return crate::ball::TeacherPredictor.predict(z);
        }
        if z.len() < 3 || z.iter().any(|v| !v.is_finite()) {
            return Err(lfd_policy::Error::DimensionMismatch {
                what: "reference policy observation (3 finite values)",
                expected: 3,
                found: z.len(),
            });
        }
        Ok(programmed_prediction(self.action(z)))
    }
}

/// The prediction of a programmed controller: its action, and no data
/// behind it (zero support distance, no predicting point or sub-policy).
pub(crate) fn programmed_prediction(action: [f64; 2]) -> Prediction {
    Prediction {
        action: action.to_vec(),
        support_distance: 0.0,
        nearest_point_id: 0,
        predicting_point_id: 0,
        predicting_sq_distance: 0.0,
        critique_scale: 1.0,
        sub_policy_index: None,
        selection_probability: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn z_at(goal: Goal, x: f64, y: f64, theta: f64) -> Vec<f64> {
        let (dx, dy) = (goal.x_m - x, goal.y_m - y);
        let bearing = lfd_task::wrap_angle(dy.atan2(dx) - theta);
        vec![
            dx * dx + dy * dy,
            bearing,
            lfd_task::wrap_angle(goal.theta_rad - theta),
        ]
    }

    #[test]
    fn straight_and_stop_recovers_its_position_and_stops_at_1_7_m() {
        let goal = Goal {
            x_m: 2.2,
            y_m: -1.3,
            theta_rad: 1.9,
        };
        let r = ReferencePolicy::StraightAndStop.predictor(goal);
        let at = |x: f64| r.action(&z_at(goal, x, 0.0, 0.0));
        assert!((at(0.0)[0] - REFERENCE_CRUISE_MPS).abs() < 1e-12);
        // Braking: 0.2 m left at 0.5 m/s^2 gives sqrt(0.2) m/s.
        assert!((at(1.5)[0] - 0.2f64.sqrt()).abs() < 1e-9, "{:?}", at(1.5));
        assert_eq!(at(1.7 + 1e-6), [0.0, 0.0]);
        assert_eq!(at(1.0)[1], 0.0);
    }

    #[test]
    fn position_only_turns_first_then_drives_and_stops_near_the_goal() {
        let goal = Goal {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: -1.0,
        };
        let r = ReferencePolicy::PositionOnly.predictor(goal);
        let start = r.action(&z_at(goal, 0.0, 0.0, 0.0));
        assert_eq!(start[0], 0.0, "turns in place at a 1.1 rad bearing");
        assert!(start[1] > 0.0);
        let aligned = r.action(&z_at(goal, 0.0, 0.0, 2.0f64.atan2(1.0)));
        assert!(aligned[0] > 0.5 && aligned[1].abs() < 1e-9, "{aligned:?}");
        assert_eq!(r.action(&z_at(goal, 0.99, 1.99, 0.3)), [0.0, 0.0]);
    }

    #[test]
    fn names_round_trip() {
        for r in ReferencePolicy::ALL
            .into_iter()
            .chain([ReferencePolicy::BallTeacher])
        {
            assert_eq!(r.name().parse::<ReferencePolicy>(), Ok(r));
        }
        assert!("drive".parse::<ReferencePolicy>().is_err());
    }
}
