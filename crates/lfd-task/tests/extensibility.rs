//! A task whose observation comes from a simulated sensor and the previous
//! step (shaped like ball interception, thesis 3.2.1.2) can be written
//! against the public interface, and generic callers run it unchanged.

use lfd_task::{
    ActionDim, ActionSpec, CONTROL_PERIOD_S, Error, ObservationSpec, RobotState, Task, TaskContext,
    TaskMetrics, TraceStep, angle_difference, task_by_name, wrap_angle,
};
use nalgebra::Point2;

/// Ball distance and bearing in the robot frame, and their changes since
/// the previous step.
#[derive(Debug)]
struct BallLike;

fn ball_polar(state: &RobotState) -> Option<(f64, f64)> {
    let ball = state.sensors.ball_world?;
    let in_robot = state.world_from_robot.inverse_transform_point(&ball);
    Some((in_robot.coords.norm(), in_robot.y.atan2(in_robot.x)))
}

impl Task for BallLike {
    fn name(&self) -> &'static str {
        "ball-like"
    }
    fn version(&self) -> u32 {
        1
    }
    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec::from_pairs(&[
            ("ball_distance", "m"),
            ("ball_angle", "rad"),
            ("ball_distance_change", "m"),
            ("ball_angle_change", "rad"),
        ])
    }
    fn action_spec(&self) -> ActionSpec {
        let dim = |name: &str, unit: &str, lo, hi, a| ActionDim {
            name: name.into(),
            unit: unit.into(),
            min: lo,
            max: hi,
            standard_accel: a / 2.0,
            max_accel: a,
        };
        ActionSpec {
            dims: vec![
                dim("dv", "m/s", -0.1, 0.1, 3.0),
                dim("domega", "rad/s", -0.23, 0.23, 7.0),
            ],
            control_period_s: CONTROL_PERIOD_S,
        }
    }
    fn observation(&self, state: &RobotState, _: &TaskContext) -> Result<Vec<f64>, Error> {
        let missing = Error::MissingContext {
            task: "ball-like",
            field: "sensors.ball_world",
        };
        let (d, a) = ball_polar(state).ok_or(missing.clone())?;
        let (pd, pa) = match state.previous.as_deref() {
            Some(prev) => ball_polar(prev).ok_or(missing)?,
            None => (d, a),
        };
        Ok(vec![d, wrap_angle(a), d - pd, angle_difference(a, pa)])
    }
    fn is_success(&self, state: &RobotState, c: &TaskContext) -> Result<bool, Error> {
        Ok(self.observation(state, c)?[0] < 0.01)
    }
    fn metrics(&self, _: &[TraceStep], _: &TaskContext) -> Result<TaskMetrics, Error> {
        Ok(TaskMetrics {
            success: false,
            metrics: Vec::new(),
        })
    }
}

/// What the converter, runtime and simulator do with any task.
fn observe(task: &dyn Task, state: &RobotState, context: &TaskContext) -> Result<Vec<f64>, Error> {
    let z = task.observation(state, context)?;
    assert_eq!(z.len(), task.obs_dim());
    Ok(z)
}

#[test]
fn sensor_and_history_tasks_fit_the_interface() {
    let mut previous = RobotState::from_pose(0.0, 0.0, 0.0, 0.5, 0.0);
    previous.sensors.ball_world = Some(Point2::new(2.0, 0.0));
    let mut now = RobotState::from_pose(0.1, 0.0, 0.0, 0.5, 0.0);
    now.sensors.ball_world = Some(Point2::new(2.0, 0.19));
    now.previous = Some(Box::new(previous));
    let z = observe(&BallLike, &now, &TaskContext::none()).expect("observable");
    assert!((z[0] - (1.9f64.hypot(0.19))).abs() < 1e-12);
    assert!(z[2] < 0.0 && z[3] > 0.0);
    // The same generic caller runs a shipped task.
    let positioning = task_by_name("positioning").expect("shipped");
    let z = observe(
        positioning.as_ref(),
        &now,
        &TaskContext::goal_pose(1.0, 0.0, 0.0),
    )
    .expect("observable");
    assert_eq!(z.len(), 3);
    // Without the sensor, a typed error.
    let bare = RobotState::from_pose(0.0, 0.0, 0.0, 0.0, 0.0);
    assert!(matches!(
        observe(&BallLike, &bare, &TaskContext::none()),
        Err(Error::MissingContext { .. })
    ));
}
