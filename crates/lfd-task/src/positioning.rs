//! Spatial positioning (thesis 5.3.1.1, ALGORITHMS 10.3): reach a goal pose.

use crate::angle::{angle_difference, wrap_angle};
use crate::spec::{ActionSpec, ObservationSpec, differential_drive_action_spec};
use crate::state::{RobotState, TaskContext, TaskMetrics, TraceStep};
use crate::{Error, Task, check_finite};

/// Success needs the final position within this distance of the goal, m.
pub const POSITIONING_POSITION_TOLERANCE_M: f64 = 1.0;
/// Success needs the final heading within this angle of the goal's, rad.
pub const POSITIONING_HEADING_TOLERANCE_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// Below this goal distance the bearing to the goal is undefined; it is then
/// taken as 0 ("goal straight ahead"), which does not depend on the world
/// frame, unlike `atan2(0, 0) - theta`.
const BEARING_UNDEFINED_BELOW_M: f64 = 1e-9;

/// The spatial positioning task.
///
/// Observation (3-D): squared distance to the goal `(x_g-x)^2 + (y_g-y)^2`
/// (m^2); the angle from the robot heading to the vector towards the goal
/// (rad); the heading error `theta_g - theta` (rad); angles wrapped to
/// (-pi, pi]. With the current-action augmentation (thesis 4.2.3) the
/// measured `v` (m/s) and `omega` (rad/s) are appended (5-D); that variant is
/// a distinct task, [`Positioning::NAME_WITH_ACTION`].
///
/// Action: `(v, omega)`. Limits follow the rmp200 profile's teaching limits
/// (|v| <= 1.2 m/s, |omega| <= 1.5 rad/s, max accelerations 1.0 m/s^2 and
/// 3.0 rad/s^2); the standard accelerations are half the maxima, the
/// "average acceleration" fallback of thesis 4.2.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Positioning {
    with_current_action: bool,
}

impl Default for Positioning {
    fn default() -> Self {
        Self::new()
    }
}

impl Positioning {
    /// Task name of the 3-D variant.
    pub const NAME: &'static str = "positioning";
    /// Task name of the 5-D variant with the current action appended.
    pub const NAME_WITH_ACTION: &'static str = "positioning-with-action";
    /// Version of both variants' observation function and action spec.
    pub const VERSION: u32 = 1;

    /// The 3-D variant.
    pub fn new() -> Self {
        Self {
            with_current_action: false,
        }
    }

    /// The 5-D variant: observation plus measured `(v, omega)`.
    pub fn with_current_action() -> Self {
        Self {
            with_current_action: true,
        }
    }

    fn task_name(&self) -> &'static str {
        if self.with_current_action {
            Self::NAME_WITH_ACTION
        } else {
            Self::NAME
        }
    }

    /// Position error (m) and absolute heading error (rad, in [0, pi]) of a
    /// state with respect to the context's goal.
    pub fn goal_errors(
        &self,
        state: &RobotState,
        context: &TaskContext,
    ) -> Result<(f64, f64), Error> {
        let (dx, dy, heading_error) = self.goal_offsets(state, context)?;
        Ok((dx.hypot(dy), heading_error.abs()))
    }

    fn goal_offsets(
        &self,
        state: &RobotState,
        context: &TaskContext,
    ) -> Result<(f64, f64, f64), Error> {
        let name = self.task_name();
        let goal = context
            .world_from_goal
            .as_ref()
            .ok_or(Error::MissingContext {
                task: name,
                field: "world_from_goal",
            })?;
        let robot = &state.world_from_robot.translation.vector;
        let x = check_finite(name, "world_from_robot.x", robot.x)?;
        let y = check_finite(name, "world_from_robot.y", robot.y)?;
        let theta = check_finite(name, "world_from_robot.theta", state.heading_rad())?;
        let gx = check_finite(name, "world_from_goal.x", goal.translation.vector.x)?;
        let gy = check_finite(name, "world_from_goal.y", goal.translation.vector.y)?;
        let gtheta = check_finite(name, "world_from_goal.theta", goal.rotation.angle())?;
        Ok((gx - x, gy - y, angle_difference(gtheta, theta)))
    }
}

impl Task for Positioning {
    fn name(&self) -> &'static str {
        self.task_name()
    }

    fn version(&self) -> u32 {
        Self::VERSION
    }

    fn observation_spec(&self) -> ObservationSpec {
        let mut pairs = vec![
            ("goal_distance_sq", "m^2"),
            ("goal_bearing", "rad"),
            ("heading_error", "rad"),
        ];
        if self.with_current_action {
            pairs.push(("current_v", "m/s"));
            pairs.push(("current_omega", "rad/s"));
        }
        ObservationSpec::from_pairs(&pairs)
    }

    fn obs_dim(&self) -> usize {
        if self.with_current_action { 5 } else { 3 }
    }

    fn action_spec(&self) -> ActionSpec {
        differential_drive_action_spec()
    }

    fn observation(&self, state: &RobotState, context: &TaskContext) -> Result<Vec<f64>, Error> {
        let (dx, dy, heading_error) = self.goal_offsets(state, context)?;
        let distance_sq = dx * dx + dy * dy;
        let bearing = if distance_sq.sqrt() < BEARING_UNDEFINED_BELOW_M {
            0.0
        } else {
            wrap_angle(dy.atan2(dx) - state.heading_rad())
        };
        let mut z = Vec::with_capacity(self.obs_dim());
        z.extend([distance_sq, bearing, heading_error]);
        if self.with_current_action {
            let name = self.task_name();
            z.push(check_finite(name, "v_mps", state.v_mps)?);
            z.push(check_finite(name, "omega_radps", state.omega_radps)?);
        }
        Ok(z)
    }

    fn is_success(&self, state: &RobotState, context: &TaskContext) -> Result<bool, Error> {
        let (position_error_m, heading_error_rad) = self.goal_errors(state, context)?;
        Ok(position_error_m < POSITIONING_POSITION_TOLERANCE_M
            && heading_error_rad < POSITIONING_HEADING_TOLERANCE_RAD)
    }

    /// Metrics, in order: `position_error_m`, `heading_error_rad`,
    /// `execution_time_s`, all at the last step of the trace.
    fn metrics(&self, trace: &[TraceStep], context: &TaskContext) -> Result<TaskMetrics, Error> {
        let (first, last) = match (trace.first(), trace.last()) {
            (Some(f), Some(l)) => (f, l),
            _ => {
                return Err(Error::EmptyTrace {
                    task: self.task_name(),
                });
            }
        };
        let state = RobotState::new(last.world_from_robot, last.v_mps, last.omega_radps);
        let (position_error_m, heading_error_rad) = self.goal_errors(&state, context)?;
        let mut out = TaskMetrics {
            success: self.is_success(&state, context)?,
            metrics: Vec::new(),
        };
        out.push("position_error_m", position_error_m);
        out.push("heading_error_rad", heading_error_rad);
        out.push("execution_time_s", last.time_s - first.time_s);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn check(state: RobotState, goal: (f64, f64, f64), expected: [f64; 3]) {
        let ctx = TaskContext::goal_pose(goal.0, goal.1, goal.2);
        let z = Positioning::new()
            .observation(&state, &ctx)
            .expect("valid input");
        for (got, want) in z.iter().zip(expected) {
            assert!(
                (got - want).abs() < 1e-12,
                "z = {z:?}, expected {expected:?}"
            );
        }
    }

    #[test]
    fn observation_known_cases() {
        // Goal 3 m ahead, same heading.
        check(
            RobotState::from_pose(0.0, 0.0, 0.0, 0.0, 0.0),
            (3.0, 0.0, 0.0),
            [9.0, 0.0, 0.0],
        );
        // Goal to the left, robot facing +x: bearing +pi/2; goal heading pi.
        check(
            RobotState::from_pose(1.0, 1.0, 0.0, 0.0, 0.0),
            (1.0, 3.0, PI),
            [4.0, FRAC_PI_2, PI],
        );
        // Robot facing +y, goal behind it: bearing wraps to pi; heading error -pi/2 -> wrapped.
        check(
            RobotState::from_pose(0.0, 0.0, FRAC_PI_2, 0.0, 0.0),
            (0.0, -2.0, 0.0),
            [4.0, PI, -FRAC_PI_2],
        );
        // At the goal the bearing is defined as 0.
        check(
            RobotState::from_pose(2.0, 2.0, 1.0, 0.0, 0.0),
            (2.0, 2.0, 1.5),
            [0.0, 0.0, 0.5],
        );
        // Heading error wraps across pi.
        check(
            RobotState::from_pose(0.0, 0.0, 3.0, 0.0, 0.0),
            (1.0, 0.0, -3.0),
            [1.0, wrap_angle(-3.0), wrap_angle(-6.0)],
        );
    }

    #[test]
    fn augmented_variant_appends_measured_velocities() {
        let ctx = TaskContext::goal_pose(3.0, 0.0, 0.0);
        let state = RobotState::from_pose(0.0, 0.0, 0.0, 0.4, -0.2);
        let task = Positioning::with_current_action();
        let z = task.observation(&state, &ctx).expect("valid");
        assert_eq!(z, vec![9.0, 0.0, 0.0, 0.4, -0.2]);
        assert_eq!(task.name(), Positioning::NAME_WITH_ACTION);
        assert_eq!(task.obs_dim(), 5);
    }

    #[test]
    fn missing_goal_and_nan_are_typed_errors() {
        let task = Positioning::new();
        let state = RobotState::from_pose(0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(matches!(
            task.observation(&state, &TaskContext::none()),
            Err(Error::MissingContext {
                field: "world_from_goal",
                ..
            })
        ));
        let bad = RobotState::from_pose(f64::NAN, 0.0, 0.0, 0.0, 0.0);
        assert!(matches!(
            task.observation(&bad, &TaskContext::goal_pose(1.0, 0.0, 0.0)),
            Err(Error::NonFinite { .. })
        ));
        let bad_v = RobotState::from_pose(0.0, 0.0, 0.0, f64::INFINITY, 0.0);
        assert!(matches!(
            Positioning::with_current_action()
                .observation(&bad_v, &TaskContext::goal_pose(1.0, 0.0, 0.0)),
            Err(Error::NonFinite { field: "v_mps", .. })
        ));
    }

    #[test]
    fn success_criterion_and_metrics() {
        let ctx = TaskContext::goal_pose(2.0, 0.0, 0.0);
        let step = |t: f64, x: f64, theta: f64| TraceStep {
            time_s: t,
            world_from_robot: RobotState::from_pose(x, 0.0, theta, 0.0, 0.0).world_from_robot,
            v_mps: 0.0,
            omega_radps: 0.0,
        };
        let task = Positioning::new();
        let ok = task
            .metrics(&[step(0.0, 0.0, 0.0), step(4.5, 1.2, 1.0)], &ctx)
            .expect("metrics");
        assert!(ok.success);
        assert!((ok.get("position_error_m").unwrap_or(f64::NAN) - 0.8).abs() < 1e-12);
        assert!((ok.get("heading_error_rad").unwrap_or(f64::NAN) - 1.0).abs() < 1e-12);
        assert_eq!(ok.get("execution_time_s"), Some(4.5));
        // Position fine, heading error just over pi/2: failure.
        let bad = task.metrics(&[step(0.0, 1.5, 1.6)], &ctx).expect("metrics");
        assert!(!bad.success);
        // Heading fine, 1.0 m away exactly: failure (strict).
        let far = task.metrics(&[step(0.0, 1.0, 0.0)], &ctx).expect("metrics");
        assert!(!far.success);
        assert!(matches!(
            task.metrics(&[], &ctx),
            Err(Error::EmptyTrace { .. })
        ));
    }

    proptest! {
        #[test]
        fn observation_is_finite_wrapped_and_frame_invariant(
            x in -10.0f64..10.0, y in -10.0f64..10.0, th in -7.0f64..7.0,
            gx in -10.0f64..10.0, gy in -10.0f64..10.0, gth in -7.0f64..7.0,
            shift_x in -5.0f64..5.0, shift_y in -5.0f64..5.0, rot in -3.0f64..3.0,
        ) {
            let task = Positioning::new();
            let z = task.observation(
                &RobotState::from_pose(x, y, th, 0.0, 0.0),
                &TaskContext::goal_pose(gx, gy, gth),
            ).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(z.len(), 3);
            prop_assert!(z.iter().all(|v| v.is_finite()));
            prop_assert!(z[1] > -PI && z[1] <= PI && z[2] > -PI && z[2] <= PI);
            // Moving the whole world (robot and goal) changes nothing.
            let world = nalgebra::Isometry2::new(nalgebra::Vector2::new(shift_x, shift_y), rot);
            let robot = world * RobotState::from_pose(x, y, th, 0.0, 0.0).world_from_robot;
            let goal = world * nalgebra::Isometry2::new(nalgebra::Vector2::new(gx, gy), gth);
            let z2 = task.observation(&RobotState::new(robot, 0.0, 0.0), &TaskContext::goal(goal))
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((z[0] - z2[0]).abs() < 1e-9 * (1.0 + z[0]));
            if z[0] > 1e-6 {
                prop_assert!(angle_difference(z[1], z2[1]).abs() < 1e-6);
            }
            prop_assert!(angle_difference(z[2], z2[2]).abs() < 1e-9);
        }
    }
}
