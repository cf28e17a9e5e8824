//! The ball-interception world run end to end from the crate's pure parts:
//! robot and ball kinematics, the task's observation and step outcome, and
//! the hand-written teacher. The teacher intercepts a slow ball from a
//! favourable start, and is suboptimal: a straight full-speed drive meets a
//! crossing ball that the teacher's pursuit misses.

use lfd_task::ball::kinematics::{Ball, DriveState, StepOutcome};
use lfd_task::ball::teacher::teacher_action;
use lfd_task::{BallInterception, CONTROL_PERIOD_S, Task, TaskContext, TraceStep};
use nalgebra::{Point2, Vector2};

/// An execution's end and its trace.
struct Run {
    outcome: StepOutcome,
    steps: usize,
    trace: Vec<TraceStep>,
}

fn trace_step(k: usize, robot: &DriveState) -> TraceStep {
    TraceStep {
        time_s: k as f64 * CONTROL_PERIOD_S,
        world_from_robot: robot.robot_state().world_from_robot,
        v_mps: robot.v_mps,
        omega_radps: robot.omega_radps,
    }
}

/// Runs a controller of the observation until the step outcome ends the
/// execution or `max_steps` pass.
fn run(
    mut robot: DriveState,
    mut ball: Ball,
    max_steps: usize,
    mut controller: impl FnMut(&[f64; 6]) -> [f64; 2],
) -> Run {
    let task = BallInterception::new();
    let mut state = robot.robot_state();
    state.sensors.ball_world = Some(ball.position_world);
    let mut trace = vec![trace_step(0, &robot)];
    for k in 1..=max_steps {
        let z: [f64; 6] = task
            .observation(&state, &TaskContext::none())
            .expect("observable")
            .try_into()
            .expect("6-D");
        let [dv, domega] = controller(&z);
        robot = robot.step(dv, domega).expect("finite action");
        ball = ball.step();
        let mut next = robot.robot_state();
        next.sensors.ball_world = Some(ball.position_world);
        // One level of history is all the task needs.
        state.previous = None;
        next.previous = Some(Box::new(state));
        state = next;
        trace.push(trace_step(k, &robot));
        let (outcome, _) = task
            .step_outcome(&state, &TaskContext::none())
            .expect("finite");
        if outcome.ends_execution() {
            return Run {
                outcome,
                steps: k,
                trace,
            };
        }
    }
    Run {
        outcome: StepOutcome::Continue,
        steps: max_steps,
        trace,
    }
}

fn teacher(z: &[f64; 6]) -> [f64; 2] {
    teacher_action(z).expect("finite observation")
}

#[test]
fn the_teacher_intercepts_a_slow_ball_from_a_favourable_start() {
    // Ball 2.5 m ahead and a little to the left, rolling slowly towards the
    // robot.
    let robot = DriveState::new(1.0, 2.0, 0.0, 0.0, 0.0).expect("finite");
    let ball = Ball::new(Point2::new(3.5, 2.3), Vector2::new(-0.3, -0.1)).expect("finite");
    let result = run(robot, ball, 300, teacher);
    assert_eq!(
        result.outcome,
        StepOutcome::Intercepted,
        "{} steps",
        result.steps
    );
    // The task's metrics agree with the loop's own outcome.
    let metrics = BallInterception::new()
        .metrics(&result.trace, &TaskContext::ball(ball))
        .expect("metrics");
    assert!(metrics.success, "{metrics:?}");
    let time = metrics.get("execution_time_s").unwrap_or(f64::NAN);
    assert!(
        (time - result.steps as f64 * CONTROL_PERIOD_S).abs() < 1e-9,
        "{metrics:?}"
    );
    // At most 2 m/s from rest over some 2.2 m: not instantaneous.
    assert!(time > 1.0, "{metrics:?}");
}

#[test]
fn the_teacher_is_suboptimal_a_straight_drive_meets_a_ball_it_misses() {
    // The robot faces +y at x = 2.5, at rest. Driving straight at full
    // acceleration, where is it when a ball rolling -x along a horizontal
    // line from x = 4.5 reaches x = 2.5? Put the ball's line there.
    let start = DriveState::new(2.5, 0.5, std::f64::consts::FRAC_PI_2, 0.0, 0.0).expect("finite");
    let vx = -2.2;
    let probe = Ball::new(Point2::new(4.5, 0.0), Vector2::new(vx, 0.0)).expect("finite");
    let mut ball = probe;
    let mut robot = start;
    let mut k = 0;
    while ball.step().position_world.x > 2.5 {
        ball = ball.step();
        robot = robot.step(1.0, 0.0).expect("finite");
        k += 1;
    }
    let s = (ball.position_world.x - 2.5) / (ball.position_world.x - ball.step().position_world.x);
    let next = robot.step(1.0, 0.0).expect("finite");
    let meet_y = robot.y_m + s * (next.y_m - robot.y_m);
    assert!(
        k > 10 && (0.5..5.0).contains(&meet_y),
        "k = {k}, y = {meet_y}"
    );
    let ball = Ball::new(Point2::new(4.5, meet_y), Vector2::new(vx, 0.0)).expect("finite");

    let straight = run(start, ball, 300, |_| [1.0, 0.0]);
    assert_eq!(straight.outcome, StepOutcome::Intercepted);
    assert_eq!(straight.steps, k + 1);

    let pursued = run(start, ball, 300, teacher);
    assert_ne!(
        pursued.outcome,
        StepOutcome::Intercepted,
        "{} steps",
        pursued.steps
    );
}

#[test]
fn the_teacher_respects_the_per_step_bounds_and_refuses_non_finite_input() {
    let task = BallInterception::new();
    let spec = task.action_spec();
    for z in [
        [1.0, 3.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, -3.0, 0.0, 0.0, 0.1, -0.1],
        [0.5, 0.0, -0.05, 0.0, 0.0667, 0.0],
    ] {
        let a = teacher_action(&z).expect("finite");
        for (value, dim) in a.iter().zip(&spec.dims) {
            assert!(dim.min <= *value && *value <= dim.max, "{z:?} -> {a:?}");
        }
    }
    // Ball to the left: turn left; behind: do not speed up.
    let left = teacher_action(&[1.0, 1.0, 0.0, 0.0, 0.0, 0.0]).expect("finite");
    assert!(left[1] > 0.0);
    let behind = teacher_action(&[1.0, 3.0, 0.0, 0.0, 0.0, 0.0]).expect("finite");
    assert!(behind[0] <= 0.0 && behind[1] > 0.0);
    assert!(teacher_action(&[1.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]).is_err());
}
