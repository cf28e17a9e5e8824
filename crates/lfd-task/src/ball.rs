//! Ball interception (thesis 3.2, lines 615-700; ALGORITHMS 10.1): a
//! differential-drive robot drives to meet a rolling ball; the task of the
//! Binary Critiquing study.
//!
//! The observation reads the ball's position from [`Sensors::ball_world`]
//! now and in [`RobotState::previous`] (one step earlier); the world's
//! kinematics, bounds and the interception test on the swept distance are
//! in [`kinematics`], the hand-written demonstration teacher in [`teacher`],
//! and the study's success and execution-time figures over many executions
//! (Tables 3.1 and 3.2) in [`summary`].
//!
//! [`Sensors::ball_world`]: crate::Sensors::ball_world

pub mod critic;
pub mod kinematics;
pub mod summary;
pub mod teacher;

use nalgebra::{Isometry2, Point2};

use crate::angle::{angle_difference, wrap_angle};
use crate::spec::{ActionDim, ActionSpec, CONTROL_PERIOD_S, ObservationSpec};
use crate::state::{RobotState, TaskContext, TaskMetrics, TraceStep};
use crate::{Error, Task, check_finite};
use kinematics::{
    DOMEGA_MAX_RADPS2, DV_MAX_MPS2, OMEGA_MAX_RADPS, StepOutcome, V_MAX_MPS, V_MIN_MPS,
    step_outcome,
};

/// Below this ball distance the bearing is undefined; it is then taken as 0
/// ("ball straight ahead"), as positioning does for its goal.
const BEARING_UNDEFINED_BELOW_M: f64 = 1e-9;

/// The ball interception task.
///
/// Observation (6-D, thesis lines 648-650), in order: the ball's distance
/// `d_b` (m) and bearing `phi_b` (rad, from the robot's heading,
/// counter-clockwise positive) in the robot frame; their changes since the
/// previous step, `d_b - d_b'` (m) and `phi_b - phi_b'` (rad); the distance
/// the robot travelled in the last step (m, the straight-line distance
/// between its two positions) and its heading change in that step (rad).
/// Angles and angle changes are wrapped to (-pi, pi]. Without a previous
/// state (the first step of an execution) the four changes are 0.
///
/// Action (2-D, thesis line 650, whose text swaps the two names): the change
/// of translational speed `dv` (m/s) and of rotational speed `domega`
/// (rad/s) applied in one control step of [`CONTROL_PERIOD_S`]. Their limits
/// are the thesis's accelerations (line 640, `|dv/dt| <= 3 m/s^2`,
/// `|domega/dt| <= 7 rad/s^2`) times that step: `|dv| <= 0.1 m/s`,
/// `|domega| <= 7/30 rad/s` per step. The thesis bounds only these changes,
/// not how fast they change, so each dimension's `max_accel` is its full
/// range per step (the action may go from one limit to the other in one
/// step) and `standard_accel` half of it, the "average acceleration"
/// fallback of thesis 4.2.1 that positioning uses too.
///
/// Success (thesis line 659): the robot-ball distance falls below
/// [`kinematics::INTERCEPTION_RADIUS_M`] within a step, checked on the
/// distance swept between the previous and the current state, with both in
/// the world at that moment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BallInterception;

impl BallInterception {
    /// Task name.
    pub const NAME: &'static str = "ball-interception";
    /// Version of the observation function and action spec.
    pub const VERSION: u32 = 1;

    /// The task.
    pub fn new() -> Self {
        Self
    }

    /// Largest `|dv|` of one step, m/s: 3 m/s^2 (thesis line 640) times one
    /// control step.
    pub fn dv_max_per_step_mps() -> f64 {
        DV_MAX_MPS2 * CONTROL_PERIOD_S
    }

    /// Largest `|domega|` of one step, rad/s: 7 rad/s^2 (thesis line 640)
    /// times one control step.
    pub fn domega_max_per_step_radps() -> f64 {
        DOMEGA_MAX_RADPS2 * CONTROL_PERIOD_S
    }

    fn ball(state: &RobotState, field: &'static str) -> Result<Point2<f64>, Error> {
        let ball = state.sensors.ball_world.ok_or(Error::MissingContext {
            task: Self::NAME,
            field,
        })?;
        check_finite(Self::NAME, field, ball.x)?;
        check_finite(Self::NAME, field, ball.y)?;
        Ok(ball)
    }

    fn pose(state: &RobotState, prefix: Prefix) -> Result<(Point2<f64>, f64), Error> {
        let p = state.position_world();
        let [fx, fy, ftheta] = prefix.pose_fields();
        check_finite(Self::NAME, fx, p.x)?;
        check_finite(Self::NAME, fy, p.y)?;
        let theta = check_finite(Self::NAME, ftheta, state.heading_rad())?;
        Ok((p, theta))
    }

    /// Ball distance (m) and bearing (rad) in the robot frame.
    fn ball_polar(state: &RobotState, prefix: Prefix) -> Result<(f64, f64), Error> {
        let ball = Self::ball(state, prefix.ball_field())?;
        Self::pose(state, prefix)?;
        let in_robot = state.world_from_robot.inverse_transform_point(&ball);
        let distance_m = in_robot.coords.norm();
        let bearing_rad = if distance_m < BEARING_UNDEFINED_BELOW_M {
            0.0
        } else {
            wrap_angle(in_robot.y.atan2(in_robot.x))
        };
        Ok((distance_m, bearing_rad))
    }

    /// The outcome of the step that ended at `state` (from its previous
    /// state, or a zero-length step at `state` if it has none) and the
    /// closest approach within it.
    ///
    /// The states' positions are in the context's odometry frame when it
    /// has one ([`TaskContext::world_from_odometry`]: a runtime's view),
    /// mapped into the world frame for the bounds; else in the world frame.
    pub fn step_outcome(
        &self,
        state: &RobotState,
        context: &TaskContext,
    ) -> Result<(StepOutcome, kinematics::ClosestApproach), Error> {
        let frame = context
            .world_from_odometry
            .unwrap_or_else(Isometry2::identity);
        let ball_end = Self::ball(state, Prefix::Now.ball_field())?;
        let (robot_end, _) = Self::pose(state, Prefix::Now)?;
        let (robot_start, ball_start) = match state.previous.as_deref() {
            Some(prev) => (
                Self::pose(prev, Prefix::Previous)?.0,
                Self::ball(prev, Prefix::Previous.ball_field())?,
            ),
            None => (robot_end, ball_end),
        };
        let w = |p: Point2<f64>| frame.transform_point(&p);
        step_outcome(w(robot_start), w(robot_end), w(ball_start), w(ball_end))
    }
}

/// Which state of a pair a field belongs to, for error messages.
#[derive(Clone, Copy)]
enum Prefix {
    Now,
    Previous,
}

impl Prefix {
    fn ball_field(self) -> &'static str {
        match self {
            Self::Now => "sensors.ball_world",
            Self::Previous => "previous.sensors.ball_world",
        }
    }

    fn pose_fields(self) -> [&'static str; 3] {
        match self {
            Self::Now => [
                "world_from_robot.x",
                "world_from_robot.y",
                "world_from_robot.theta",
            ],
            Self::Previous => [
                "previous.world_from_robot.x",
                "previous.world_from_robot.y",
                "previous.world_from_robot.theta",
            ],
        }
    }
}

/// Where a step's observation `z` puts the ball, in the frame of the robot's
/// pose `pose` (`[x_m, y_m, theta_rad]`, the odometry frame for a logged
/// step): the point at the observed distance `z[0]` and bearing `z[1]`. This
/// is the ball as the robot's sensor saw it, which the review page draws
/// beside the robot's path. `None` when `z` has fewer than two values or
/// they are not finite.
pub fn ball_from_observation(pose: [f64; 3], z: &[f64]) -> Option<[f64; 2]> {
    let (&d, &bearing) = (z.first()?, z.get(1)?);
    if !(d.is_finite() && bearing.is_finite()) {
        return None;
    }
    let p = Isometry2::new(nalgebra::Vector2::new(pose[0], pose[1]), pose[2])
        .transform_point(&Point2::new(d * bearing.cos(), d * bearing.sin()));
    Some([p.x, p.y])
}

impl Task for BallInterception {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn version(&self) -> u32 {
        Self::VERSION
    }

    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec::from_pairs(&[
            ("ball_distance", "m"),
            ("ball_bearing", "rad"),
            ("ball_distance_change", "m"),
            ("ball_bearing_change", "rad"),
            ("distance_travelled", "m"),
            ("heading_change", "rad"),
        ])
    }

    fn obs_dim(&self) -> usize {
        6
    }

    fn action_spec(&self) -> ActionSpec {
        let dim = |name: &str, unit: &str, max_per_step: f64| {
            let range_per_s = 2.0 * max_per_step / CONTROL_PERIOD_S;
            ActionDim {
                name: name.into(),
                unit: unit.into(),
                min: -max_per_step,
                max: max_per_step,
                standard_accel: range_per_s / 2.0,
                max_accel: range_per_s,
            }
        };
        ActionSpec {
            dims: vec![
                dim("dv", "m/s", Self::dv_max_per_step_mps()),
                dim("domega", "rad/s", Self::domega_max_per_step_radps()),
            ],
            control_period_s: CONTROL_PERIOD_S,
        }
    }

    /// The commanded speeds of thesis line 640: `v in [0, 2] m/s`,
    /// `omega in [-3, 3] rad/s`, accelerations 3 m/s^2 and 7 rad/s^2 (the
    /// largest, and half of each as the standard one).
    fn command_spec(&self) -> ActionSpec {
        let dim = |name: &str, unit: &str, min: f64, max: f64, accel: f64| ActionDim {
            name: name.into(),
            unit: unit.into(),
            min,
            max,
            standard_accel: accel / 2.0,
            max_accel: accel,
        };
        ActionSpec {
            dims: vec![
                dim("v", "m/s", V_MIN_MPS, V_MAX_MPS, DV_MAX_MPS2),
                dim(
                    "omega",
                    "rad/s",
                    -OMEGA_MAX_RADPS,
                    OMEGA_MAX_RADPS,
                    DOMEGA_MAX_RADPS2,
                ),
            ],
            control_period_s: CONTROL_PERIOD_S,
        }
    }

    /// An action is a change of each speed: the command is the last one plus
    /// the change (the runtime then clamps it to [`Task::command_spec`] and
    /// the robot's limits).
    fn commanded_speeds(&self, action: &[f64], commanded: (f64, f64)) -> Option<(f64, f64)> {
        match action {
            [dv, domega] => Some((commanded.0 + dv, commanded.1 + domega)),
            _ => None,
        }
    }

    /// A recorded command's action is its change from the previous one.
    fn action_from_commands(&self, command: [f64; 2], previous: [f64; 2]) -> Option<[f64; 2]> {
        Some([command[0] - previous[0], command[1] - previous[1]])
    }

    fn observation(&self, state: &RobotState, _context: &TaskContext) -> Result<Vec<f64>, Error> {
        let (distance_m, bearing_rad) = Self::ball_polar(state, Prefix::Now)?;
        let (robot_now, heading_now) = Self::pose(state, Prefix::Now)?;
        let changes = match state.previous.as_deref() {
            None => [0.0; 4],
            Some(prev) => {
                let (prev_distance_m, prev_bearing_rad) = Self::ball_polar(prev, Prefix::Previous)?;
                let (robot_prev, heading_prev) = Self::pose(prev, Prefix::Previous)?;
                [
                    distance_m - prev_distance_m,
                    angle_difference(bearing_rad, prev_bearing_rad),
                    (robot_now - robot_prev).norm(),
                    angle_difference(heading_now, heading_prev),
                ]
            }
        };
        let mut z = Vec::with_capacity(6);
        z.extend([distance_m, bearing_rad]);
        z.extend(changes);
        Ok(z)
    }

    /// Whether the step that ended at `state` intercepted the ball (see
    /// [`BallInterception::step_outcome`]).
    fn is_success(&self, state: &RobotState, context: &TaskContext) -> Result<bool, Error> {
        Ok(self.step_outcome(state, context)?.0 == StepOutcome::Intercepted)
    }

    /// Metrics of an execution; the context holds the ball at the trace's
    /// first step ([`TaskContext::ball`]), and the ball's position at each
    /// step's time follows from it ([`kinematics::Ball::position_after`]).
    /// The trace is read up to the first step that ends the execution
    /// ([`StepOutcome::ends_execution`]); a trace recorded past it does not
    /// change the result. In order:
    /// `execution_time_s` (from the first step to the end of the ending step,
    /// or to the last step if none ended it: Table 3.2's execution time),
    /// `min_ball_distance_m` (the smallest swept robot-ball distance up to
    /// then), `ball_left_world` and `robot_left_world` (1 if the execution
    /// ended that way, else 0). Success is an interception.
    fn metrics(&self, trace: &[TraceStep], context: &TaskContext) -> Result<TaskMetrics, Error> {
        let first = trace
            .first()
            .ok_or(Error::EmptyTrace { task: Self::NAME })?;
        let ball = context.ball.as_ref().ok_or(Error::MissingContext {
            task: Self::NAME,
            field: "ball",
        })?;
        let start_s = check_finite(Self::NAME, "trace.time_s", first.time_s)?;
        let position = |step: &TraceStep| -> Result<(Point2<f64>, Point2<f64>), Error> {
            let t = check_finite(Self::NAME, "trace.time_s", step.time_s)?;
            let robot = Point2::from(step.world_from_robot.translation.vector);
            Ok((robot, ball.position_after(t - start_s)?))
        };
        let (mut robot_prev, mut ball_prev) = position(first)?;
        // A one-step trace is a zero-length step at its only sample.
        let mut outcome = step_outcome(robot_prev, robot_prev, ball_prev, ball_prev)?;
        let mut min_distance_m = outcome.1.distance_m;
        let mut end_s = start_s;
        for step in &trace[1..] {
            if outcome.0.ends_execution() {
                break;
            }
            let (robot, ball_now) = position(step)?;
            outcome = step_outcome(robot_prev, robot, ball_prev, ball_now)?;
            min_distance_m = min_distance_m.min(outcome.1.distance_m);
            end_s = step.time_s;
            (robot_prev, ball_prev) = (robot, ball_now);
        }
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let mut out = TaskMetrics {
            success: outcome.0 == StepOutcome::Intercepted,
            metrics: Vec::new(),
        };
        out.push("execution_time_s", end_s - start_s);
        out.push("min_ball_distance_m", min_distance_m);
        out.push(
            "ball_left_world",
            flag(outcome.0 == StepOutcome::BallLeftWorld),
        );
        out.push(
            "robot_left_world",
            flag(outcome.0 == StepOutcome::RobotLeftWorld),
        );
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kinematics::{Ball, INTERCEPTION_RADIUS_M};
    use nalgebra::{Isometry2, Vector2};
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn state(pose: (f64, f64, f64), ball: (f64, f64)) -> RobotState {
        let mut s = RobotState::from_pose(pose.0, pose.1, pose.2, 0.0, 0.0);
        s.sensors.ball_world = Some(Point2::new(ball.0, ball.1));
        s
    }

    fn with_previous(mut now: RobotState, previous: RobotState) -> RobotState {
        now.previous = Some(Box::new(previous));
        now
    }

    fn check(state: &RobotState, expected: [f64; 6]) {
        let z = BallInterception::new()
            .observation(state, &TaskContext::none())
            .expect("valid input");
        assert_eq!(z.len(), 6);
        for (got, want) in z.iter().zip(expected) {
            assert!(
                (got - want).abs() < 1e-12,
                "z = {z:?}, expected {expected:?}"
            );
        }
    }

    /// A runtime's states are in its odometry frame, whose origin is the
    /// robot's start on the field: the bounds are checked through the
    /// context's frame, the interception distance needs none.
    #[test]
    fn success_checks_the_bounds_in_the_world_frame() {
        let task = BallInterception::new();
        let mut state = RobotState::from_pose(-0.5, 0.0, 0.0, 0.0, 0.0);
        state.sensors.ball_world = Some(Point2::new(-0.495, 0.0));
        // In the world frame itself, x = -0.5 is off the field.
        assert!(
            !task
                .is_success(&state, &TaskContext::none())
                .expect("finite")
        );
        // The robot started at (2, 2) on the field: it is at (1.5, 2).
        let on_field = TaskContext::none()
            .with_world_from_odometry(Isometry2::new(nalgebra::Vector2::new(2.0, 2.0), 0.0));
        assert!(task.is_success(&state, &on_field).expect("finite"));
    }

    #[test]
    fn actions_are_changes_of_the_commanded_speeds() {
        let task = BallInterception::new();
        let command = task.command_spec();
        command.validate().expect("valid command spec");
        assert_eq!(command.index_of("v"), Some(0));
        assert_eq!(command.index_of("omega"), Some(1));
        assert_eq!((command.dims[0].min, command.dims[0].max), (0.0, 2.0));
        assert_eq!((command.dims[1].min, command.dims[1].max), (-3.0, 3.0));
        assert_eq!(
            task.commanded_speeds(&[0.1, -0.2], (1.0, 0.5)),
            Some((1.1, 0.3))
        );
        assert_eq!(task.commanded_speeds(&[0.1], (1.0, 0.5)), None);
        // The converter's inverse.
        assert_eq!(
            task.action_from_commands([1.1, 0.3], [1.0, 0.5]),
            Some([1.1 - 1.0, 0.3 - 0.5])
        );
        // A task whose action is the speeds keeps the default.
        let positioning = crate::Positioning::new();
        assert_eq!(positioning.commanded_speeds(&[0.3, 0.1], (1.0, 0.5)), None);
        assert_eq!(positioning.command_spec(), positioning.action_spec());
        assert_eq!(
            positioning.action_from_commands([1.0, 0.5], [0.0, 0.0]),
            None
        );
    }

    #[test]
    fn observation_known_cases() {
        // First step: ball 3 m ahead, no changes.
        check(
            &state((1.0, 1.0, 0.0), (4.0, 1.0)),
            [3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        // Robot facing +y: a ball on the -x side is to its left (+pi/2), on
        // the +x side to its right (-pi/2), and at -y behind it (pi).
        check(
            &state((2.0, 2.0, FRAC_PI_2), (0.0, 2.0)),
            [2.0, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0],
        );
        check(
            &state((2.0, 2.0, FRAC_PI_2), (2.0, 0.0)),
            [2.0, PI, 0.0, 0.0, 0.0, 0.0],
        );
        check(
            &state((2.0, 2.0, FRAC_PI_2), (4.0, 2.0)),
            [2.0, -FRAC_PI_2, 0.0, 0.0, 0.0, 0.0],
        );
        // A step: robot moved 0.3 m along +x and turned 0.1 rad; the ball
        // moved from 2 m ahead to (3, 1).
        let now = with_previous(
            state((1.3, 0.0, 0.1), (3.0, 1.0)),
            state((1.0, 0.0, 0.0), (3.0, 0.0)),
        );
        let d_now = 1.7f64.hypot(1.0);
        let b_now = 1.0f64.atan2(1.7) - 0.1;
        check(&now, [d_now, b_now, d_now - 2.0, b_now, 0.3, 0.1]);
        // Bearing change wraps across pi: ball behind, slightly left then right.
        let now = with_previous(
            state((2.0, 2.0, 0.0), (1.0, 1.99)),
            state((2.0, 2.0, 0.0), (1.0, 2.01)),
        );
        let z = BallInterception::new()
            .observation(&now, &TaskContext::none())
            .expect("valid");
        assert!(z[3].abs() < 0.03, "{z:?}");
        // Heading change wraps too.
        let now = with_previous(
            state((2.0, 2.0, -3.1), (3.0, 2.0)),
            state((2.0, 2.0, 3.1), (3.0, 2.0)),
        );
        let z = BallInterception::new()
            .observation(&now, &TaskContext::none())
            .expect("valid");
        assert!((z[5] - (2.0 * PI - 6.2)).abs() < 1e-12, "{z:?}");
    }

    #[test]
    fn missing_and_non_finite_inputs_are_typed_errors() {
        let task = BallInterception::new();
        let bare = RobotState::from_pose(1.0, 1.0, 0.0, 0.0, 0.0);
        assert!(matches!(
            task.observation(&bare, &TaskContext::none()),
            Err(Error::MissingContext {
                field: "sensors.ball_world",
                ..
            })
        ));
        let no_prev_ball = with_previous(state((1.0, 1.0, 0.0), (2.0, 2.0)), bare);
        assert!(matches!(
            task.observation(&no_prev_ball, &TaskContext::none()),
            Err(Error::MissingContext {
                field: "previous.sensors.ball_world",
                ..
            })
        ));
        for bad in [
            state((f64::NAN, 1.0, 0.0), (2.0, 2.0)),
            state((1.0, 1.0, 0.0), (2.0, f64::INFINITY)),
            with_previous(
                state((1.0, 1.0, 0.0), (2.0, 2.0)),
                state((1.0, f64::NAN, 0.0), (2.0, 2.0)),
            ),
        ] {
            assert!(matches!(
                task.observation(&bad, &TaskContext::none()),
                Err(Error::NonFinite { .. })
            ));
            assert!(matches!(
                task.is_success(&bad, &TaskContext::none()),
                Err(Error::NonFinite { .. })
            ));
        }
    }

    #[test]
    fn action_limits_are_the_thesis_accelerations_per_control_step() {
        let spec = BallInterception::new().action_spec();
        spec.validate().expect("valid spec");
        assert_eq!(spec.control_period_s, CONTROL_PERIOD_S);
        assert_eq!(spec.dims[0].name, "dv");
        assert!((spec.dims[0].max - 0.1).abs() < 1e-15);
        assert!((spec.dims[0].min + 0.1).abs() < 1e-15);
        assert_eq!(spec.dims[1].name, "domega");
        assert!((spec.dims[1].max - 7.0 / 30.0).abs() < 1e-15);
        let mut a = [1.0, -1.0];
        spec.clamp(&mut a);
        assert!((a[0] - 0.1).abs() < 1e-15 && (a[1] + 7.0 / 30.0).abs() < 1e-15);
    }

    #[test]
    fn success_uses_the_swept_distance_of_the_last_step() {
        let task = BallInterception::new();
        // Robot passes through the ball's path as the ball crosses it; both
        // samples are 0.14 m apart.
        let now = with_previous(
            state((2.1, 2.0, 0.0), (2.0, 1.9)),
            state((1.9, 2.0, 0.0), (2.0, 2.1)),
        );
        assert!(task.is_success(&now, &TaskContext::none()).expect("valid"));
        // Without history only the sample counts.
        let alone = state((2.1, 2.0, 0.0), (2.0, 1.9));
        assert!(
            !task
                .is_success(&alone, &TaskContext::none())
                .expect("valid")
        );
        let touching = state((2.0, 2.0, 0.0), (2.0, 2.0 + INTERCEPTION_RADIUS_M / 2.0));
        assert!(
            task.is_success(&touching, &TaskContext::none())
                .expect("valid")
        );
    }

    fn step(time_s: f64, x: f64, y: f64) -> TraceStep {
        TraceStep {
            time_s,
            world_from_robot: Isometry2::new(Vector2::new(x, y), 0.0),
            v_mps: 0.0,
            omega_radps: 0.0,
        }
    }

    #[test]
    fn metrics_of_an_interception_a_miss_and_an_exit() {
        let task = BallInterception::new();
        let dt = CONTROL_PERIOD_S;
        // The ball rolls -y along x = 2 at 1.5 m/s from (2, 3); the robot
        // drives +x along y = 2 at the speed that puts both at (2, 2) between
        // steps 20 and 21.
        let ball = Ball::new(Point2::new(2.0, 3.0), Vector2::new(0.0, -1.5)).expect("finite");
        let ctx = TaskContext::ball(ball);
        let mut b = ball;
        let mut k_cross = 0;
        while b.step().position_world.y > 2.0 {
            b = b.step();
            k_cross += 1;
        }
        // Fraction of step k_cross at which the ball is at y = 2.
        let s = (b.position_world.y - 2.0) / (b.position_world.y - b.step().position_world.y);
        let t_cross = (f64::from(k_cross) + s) * dt;
        let speed = 1.0 / t_cross;
        let trace: Vec<TraceStep> = (0..60)
            .map(|k| {
                let t = f64::from(k) * dt;
                step(t, 1.0 + speed * t, 2.0)
            })
            .collect();
        let m = task.metrics(&trace, &ctx).expect("metrics");
        assert!(m.success, "{m:?}");
        let time = m.get("execution_time_s").unwrap_or(f64::NAN);
        assert!((time - f64::from(k_cross + 1) * dt).abs() < 1e-12, "{m:?}");
        assert!(m.get("min_ball_distance_m").unwrap_or(f64::NAN) < INTERCEPTION_RADIUS_M);
        assert_eq!(m.get("ball_left_world"), Some(0.0));
        // Both samples around the crossing are farther than epsilon.
        let sample_gap = |k: usize| {
            let t = trace[k].time_s;
            (ball.position_after(t).expect("finite") - Point2::new(1.0 + speed * t, 2.0)).norm()
        };
        let k = usize::try_from(k_cross).expect("small");
        assert!(sample_gap(k) > INTERCEPTION_RADIUS_M && sample_gap(k + 1) > INTERCEPTION_RADIUS_M);

        // A robot that stays put misses; the ball leaves the world at y < 0.
        let still: Vec<TraceStep> = (0..200)
            .map(|k| step(f64::from(k) * dt, 1.0, 2.0))
            .collect();
        let m = task.metrics(&still, &ctx).expect("metrics");
        assert!(!m.success);
        assert_eq!(m.get("ball_left_world"), Some(1.0));
        assert_eq!(m.get("robot_left_world"), Some(0.0));
        assert!((m.get("min_ball_distance_m").unwrap_or(f64::NAN) - 1.0).abs() < 1e-12);
        let exit_time = m.get("execution_time_s").unwrap_or(f64::NAN);
        assert!(exit_time > 1.9 && exit_time < f64::from(199) * dt, "{m:?}");

        // A robot driving out of the world fails at that step.
        let out: Vec<TraceStep> = (0..60)
            .map(|k| step(f64::from(k) * dt, 4.9 + f64::from(k) * 0.05, 4.0))
            .collect();
        let m = task.metrics(&out, &ctx).expect("metrics");
        assert_eq!(m.get("robot_left_world"), Some(1.0));
        assert!((m.get("execution_time_s").unwrap_or(f64::NAN) - 3.0 * dt).abs() < 1e-12);

        // A still trace that ends early: neither outcome, time to the end.
        let m = task.metrics(&still[..10], &ctx).expect("metrics");
        assert!(!m.success && m.get("ball_left_world") == Some(0.0));
        assert!((m.get("execution_time_s").unwrap_or(f64::NAN) - 9.0 * dt).abs() < 1e-12);

        assert!(matches!(
            task.metrics(&[], &ctx),
            Err(Error::EmptyTrace { .. })
        ));
        assert!(matches!(
            task.metrics(&trace, &TaskContext::none()),
            Err(Error::MissingContext { field: "ball", .. })
        ));
        let mut bad = trace.clone();
        bad[5].time_s = f64::NAN;
        assert!(matches!(
            task.metrics(&bad, &ctx),
            Err(Error::NonFinite { .. })
        ));
    }

    proptest! {
        #[test]
        fn observation_is_finite_wrapped_and_frame_invariant(
            x in 0.0f64..5.0, y in 0.0f64..5.0, th in -7.0f64..7.0,
            px in 0.0f64..5.0, py in 0.0f64..5.0, pth in -7.0f64..7.0,
            bx in 0.0f64..5.0, by in 0.0f64..5.0, pbx in 0.0f64..5.0, pby in 0.0f64..5.0,
            shift_x in -5.0f64..5.0, shift_y in -5.0f64..5.0, rot in -3.0f64..3.0,
        ) {
            let task = BallInterception::new();
            let now = with_previous(state((x, y, th), (bx, by)), state((px, py, pth), (pbx, pby)));
            let z = task.observation(&now, &TaskContext::none())
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(z.len(), 6);
            prop_assert!(z.iter().all(|v| v.is_finite()));
            for i in [1, 3, 5] {
                prop_assert!(z[i] > -PI && z[i] <= PI);
            }
            prop_assert!(z[0] >= 0.0 && z[4] >= 0.0);
            // Moving the whole world changes nothing.
            let world = Isometry2::new(Vector2::new(shift_x, shift_y), rot);
            let moved = |s: &RobotState| {
                let mut m = RobotState::new(world * s.world_from_robot, 0.0, 0.0);
                m.sensors.ball_world = s.sensors.ball_world.map(|b| world * b);
                m
            };
            let prev = now.previous.as_deref().map(moved);
            let mut now2 = moved(&now);
            now2.previous = prev.map(Box::new);
            let z2 = task.observation(&now2, &TaskContext::none())
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            for i in [0, 2, 4] {
                prop_assert!((z[i] - z2[i]).abs() < 1e-9);
            }
            for i in [1, 3, 5] {
                if z[0] > 1e-6 || i == 5 {
                    prop_assert!(angle_difference(z[i], z2[i]).abs() < 1e-6, "dim {}: {} vs {}", i, z[i], z2[i]);
                }
            }
        }
    }
}
