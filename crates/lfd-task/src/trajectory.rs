//! Trajectory following (thesis 5.2.1.1, ALGORITHMS 10.2): follow a path.

use nalgebra::Point2;

use crate::angle::wrap_angle;
use crate::path::Trajectory;
use crate::spec::{ActionSpec, ObservationSpec, differential_drive_action_spec};
use crate::state::{RobotState, TaskContext, TaskMetrics, TraceStep};
use crate::{Error, Task, check_finite};

/// Success needs the final position within this distance of the path's end, m
/// (a project choice: the thesis scores this task by time and precision only).
pub const TRAJECTORY_END_TOLERANCE_M: f64 = 1.0;

/// A step counts as a point turn below this speed, m/s, ...
const POINT_TURN_MAX_SPEED_MPS: f64 = 0.05;
/// ... and above this turn rate, rad/s.
const POINT_TURN_MIN_TURN_RADPS: f64 = 0.1;

/// The trajectory following task.
///
/// Observation (3-D): the odometry pose `(x, y, theta)` in the world frame
/// (m, m, rad; theta wrapped to (-pi, pi]). The context's trajectory is used
/// only by the metrics. Action: `(v, omega)`, as for positioning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrajectoryFollowing;

impl TrajectoryFollowing {
    /// Task name.
    pub const NAME: &'static str = "trajectory-following";
    /// Version of the observation function and action spec.
    pub const VERSION: u32 = 1;

    /// The task.
    pub fn new() -> Self {
        Self
    }

    fn trajectory<'c>(&self, context: &'c TaskContext) -> Result<&'c Trajectory, Error> {
        context.trajectory.as_ref().ok_or(Error::MissingContext {
            task: Self::NAME,
            field: "trajectory",
        })
    }
}

impl Task for TrajectoryFollowing {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn version(&self) -> u32 {
        Self::VERSION
    }

    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec::from_pairs(&[("x", "m"), ("y", "m"), ("theta", "rad")])
    }

    fn obs_dim(&self) -> usize {
        3
    }

    fn action_spec(&self) -> ActionSpec {
        differential_drive_action_spec()
    }

    fn observation(&self, state: &RobotState, _context: &TaskContext) -> Result<Vec<f64>, Error> {
        let t = &state.world_from_robot.translation.vector;
        Ok(vec![
            check_finite(Self::NAME, "world_from_robot.x", t.x)?,
            check_finite(Self::NAME, "world_from_robot.y", t.y)?,
            wrap_angle(check_finite(
                Self::NAME,
                "world_from_robot.theta",
                state.heading_rad(),
            )?),
        ])
    }

    fn is_success(&self, state: &RobotState, context: &TaskContext) -> Result<bool, Error> {
        let end = self.trajectory(context)?.end();
        let p = state.position_world();
        check_finite(Self::NAME, "world_from_robot.x", p.x)?;
        check_finite(Self::NAME, "world_from_robot.y", p.y)?;
        Ok((p - end).norm() < TRAJECTORY_END_TOLERANCE_M)
    }

    /// Metrics, in order: `precision_m2` (mean squared distance of the
    /// executed positions to the path, thesis 5.2.1.2), `execution_time_s`,
    /// `end_error_m` (final distance to the path's end), and
    /// `point_turn_fraction` (share of steps turning on the spot).
    fn metrics(&self, trace: &[TraceStep], context: &TaskContext) -> Result<TaskMetrics, Error> {
        let trajectory = self.trajectory(context)?;
        let (first, last) = match (trace.first(), trace.last()) {
            (Some(f), Some(l)) => (f, l),
            _ => return Err(Error::EmptyTrace { task: Self::NAME }),
        };
        let mut sum_sq = 0.0;
        let mut point_turns = 0usize;
        for step in trace {
            let p = Point2::from(step.world_from_robot.translation.vector);
            let d = trajectory.distance_to(&p);
            sum_sq += d * d;
            if step.v_mps.abs() < POINT_TURN_MAX_SPEED_MPS
                && step.omega_radps.abs() > POINT_TURN_MIN_TURN_RADPS
            {
                point_turns += 1;
            }
        }
        let n = trace.len() as f64;
        let last_state = RobotState::new(last.world_from_robot, last.v_mps, last.omega_radps);
        let end_error_m = (last_state.position_world() - trajectory.end()).norm();
        let mut out = TaskMetrics {
            success: self.is_success(&last_state, context)?,
            metrics: Vec::new(),
        };
        out.push(
            "precision_m2",
            check_finite(Self::NAME, "precision_m2", sum_sq / n)?,
        );
        out.push("execution_time_s", last.time_s - first.time_s);
        out.push("end_error_m", end_error_m);
        out.push("point_turn_fraction", point_turns as f64 / n);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observation_is_the_wrapped_pose() {
        let z = TrajectoryFollowing::new()
            .observation(
                &RobotState::from_pose(1.5, -2.0, 7.0, 0.3, 0.0),
                &TaskContext::none(),
            )
            .expect("valid");
        assert_eq!(z[0], 1.5);
        assert_eq!(z[1], -2.0);
        assert!((z[2] - wrap_angle(7.0)).abs() < 1e-12);
    }

    #[test]
    fn distance_to_polyline() {
        let t = Trajectory::new(vec![
            Point2::new(0.0, 0.0),
            Point2::new(2.0, 0.0),
            Point2::new(2.0, 2.0),
        ])
        .expect("valid");
        assert!((t.distance_to(&Point2::new(1.0, 1.0)) - 1.0).abs() < 1e-12);
        assert!((t.distance_to(&Point2::new(3.0, 1.0)) - 1.0).abs() < 1e-12);
        assert!((t.distance_to(&Point2::new(-3.0, -4.0)) - 5.0).abs() < 1e-12);
        assert!(matches!(
            Trajectory::new(vec![Point2::new(0.0, 0.0)]),
            Err(Error::TrajectoryTooShort { found: 1 })
        ));
    }

    #[test]
    fn metrics_of_a_path_that_runs_parallel_to_the_reference() {
        let reference = Trajectory::sinusoid(0.0, 1.0, 4.0, 8).expect("valid");
        let ctx = TaskContext::trajectory(reference);
        let trace: Vec<TraceStep> = (0..=40)
            .map(|i| TraceStep {
                time_s: i as f64 * 0.1,
                world_from_robot: RobotState::from_pose(i as f64 * 0.1, 0.5, 0.0, 1.0, 0.0)
                    .world_from_robot,
                v_mps: if i == 0 { 0.0 } else { 1.0 },
                omega_radps: if i == 0 { 0.5 } else { 0.0 },
            })
            .collect();
        let m = TrajectoryFollowing::new()
            .metrics(&trace, &ctx)
            .expect("metrics");
        assert!((m.get("precision_m2").unwrap_or(f64::NAN) - 0.25).abs() < 1e-12);
        assert!((m.get("end_error_m").unwrap_or(f64::NAN) - 0.5).abs() < 1e-12);
        assert!((m.get("point_turn_fraction").unwrap_or(f64::NAN) - 1.0 / 41.0).abs() < 1e-12);
        assert!(m.success);
        assert!(matches!(
            TrajectoryFollowing::new().metrics(&trace, &TaskContext::none()),
            Err(Error::MissingContext {
                field: "trajectory",
                ..
            })
        ));
    }
}
