//! The core on a task whose actions are changes of speed and whose
//! observation needs a sensor beyond the RMP's: ball interception. The
//! ball sensor's frames (`lfd_rmp::sensor`) give the observation its
//! ball, the previous step gives it its changes, and each action moves the
//! last command by its change, within the task's and the robot's limits.

mod common;

use common::{Constant, MS, T0_NS, run_with_sensor};
use lfd_control::{
    ControlConfig, ControlCore, ControlSetup, EndReason, Error, Predictor, StepMode,
};
use lfd_rmp::RobotProfile;
use lfd_rmp::sensor::{BallReading, ball_frame};
use lfd_task::{BallInterception, Positioning, Task, TaskContext};

fn ball_setup() -> ControlSetup {
    let task = BallInterception::new();
    let spec = task.action_spec();
    ControlSetup::new(
        Box::new(task),
        TaskContext::default(),
        RobotProfile::rmp200(),
        &spec,
        ControlConfig::default(),
    )
    .expect("a ball setup")
}

/// [`common::run_with_sensor`] with the ball reading of each cycle.
fn run<P: Predictor>(
    core: &mut ControlCore<P>,
    duration_ns: u64,
    ball: impl Fn(u64) -> BallReading,
) -> Vec<lfd_control::StepOutput> {
    run_with_sensor(core, duration_ns, |t| {
        ball_frame(ball(t)).expect("ball in range")
    })
}

#[test]
fn limits_are_the_commanded_speeds_and_a_speeds_bundle_is_refused() {
    let setup = ball_setup();
    let limits = setup.limits();
    // v in [0, 2] m/s (thesis) within the RMP 200's 1.2 m/s.
    assert_eq!(limits.velocity.min, 0.0);
    assert!((limits.velocity.max - 1.2).abs() < 1e-12, "{limits:?}");
    let speeds = Positioning::new().action_spec();
    let e = ControlSetup::new(
        Box::new(BallInterception::new()),
        TaskContext::default(),
        RobotProfile::rmp200(),
        &speeds,
        ControlConfig::default(),
    )
    .expect_err("a (v, omega) bundle for the ball task");
    assert!(matches!(e, Error::TaskActionSpace { .. }), "{e}");
    assert!(e.to_string().contains("[dv, domega]"), "{e}");
}

#[test]
fn changes_of_speed_integrate_into_commands_and_the_ball_is_observed() {
    let mut core = ball_setup().start(Constant(vec![0.02, 0.0]), T0_NS);
    let ball = |_| BallReading::Seen([2.0, 0.5]);
    let outs = run(&mut core, 1_000 * MS, ball);
    let drive: Vec<_> = outs
        .iter()
        .filter(|o| o.record.mode == StepMode::Drive)
        .collect();
    assert!(drive.len() > 20, "{} drive steps", drive.len());
    let per_mps = RobotProfile::rmp200().velocity_command_counts_per_mps;
    let mut prev = 0i16;
    for o in &drive {
        let v = o.record.velocity_counts;
        // Each step adds 0.02 m/s (6.6 counts) to the last command.
        let expected = ((f64::from(prev) / per_mps + 0.02) * per_mps).round() as i16;
        assert_eq!(v, expected, "after {prev}");
        assert_eq!(o.record.turn_counts, 0);
        prev = v;
        let z = o.record.z.as_ref().expect("z");
        // A robot at rest at the origin sees the ball 2.06 m away, 0.245 rad
        // to the left, and nothing changes from step to step.
        assert!((z[0] - 2.0f64.hypot(0.5)).abs() < 1e-9, "{z:?}");
        assert!((z[1] - 0.5f64.atan2(2.0)).abs() < 1e-9, "{z:?}");
        assert!(z[2..].iter().all(|c| c.abs() < 1e-12), "{z:?}");
    }
}

#[test]
fn a_moving_ball_is_seen_changing_and_a_lost_ball_ends_the_episode() {
    let mut core = ball_setup().start(Constant(vec![0.0, 0.0]), T0_NS);
    // The ball rolls towards the robot at 1 m/s until 500 ms, then the
    // sensor loses it.
    let ball = |t_ns: u64| {
        let t_s = (t_ns - T0_NS) as f64 * 1e-9;
        if t_s < 0.5 {
            BallReading::Seen([3.0 - t_s, 0.0])
        } else {
            BallReading::NotSeen
        }
    };
    let outs = run(&mut core, 1_000 * MS, ball);
    let drive: Vec<_> = outs
        .iter()
        .filter(|o| o.record.mode == StepMode::Drive)
        .collect();
    assert!(drive.len() > 5);
    // After the first drive step (no previous: no change), the distance
    // shrinks by what the ball rolled between the two steps' readings.
    for o in &drive[1..] {
        let z = o.record.z.as_ref().expect("z");
        assert!(z[2] < -0.02 && z[2] > -0.05, "{z:?}");
    }
    assert_eq!(core.ended(), Some(EndReason::NonFiniteObservation));
    let last = outs.iter().find(|o| o.record.mode == StepMode::Stop);
    let detail = last
        .and_then(|o| o.record.detail.clone())
        .expect("a stop with its reason");
    assert!(detail.contains("ball"), "{detail}");
}
