//! The core on the simplified racetrack's task (thesis 7.2): the
//! range-finders' frames (`lfd_rmp::sensor`, 0x7B1) give the observation
//! its ranges and the centre's border side, read as the status cycle they
//! arrived in closes, and the action (a target speed and a heading change
//! per step) becomes the speed and the turn rate that change spread over
//! the step.

mod common;

use common::{Constant, CycleSpec, MS, T0_NS, feed_cycle, run_with_sensor};
use lfd_control::{ControlConfig, ControlCore, ControlSetup, Predictor, StepMode};
use lfd_rmp::RobotProfile;
use lfd_rmp::sensor::{RangeReading, range_frame};
use lfd_task::{RacetrackRanges, Task, TaskContext};

const PERIOD_NS: u64 = 33_333_333;

/// A straight track 20 m long from the origin along +x.
fn track() -> TaskContext {
    let t = lfd_track::Track::new(
        "t",
        "straight",
        "",
        false,
        1.5,
        vec![[0.0, 0.0], [20.0, 0.0]],
    )
    .expect("track");
    TaskContext::track(std::sync::Arc::new(t))
}

fn setup() -> ControlSetup {
    let task = RacetrackRanges::new();
    let spec = task.action_spec();
    ControlSetup::new(
        Box::new(task),
        track(),
        RobotProfile::rmp200(),
        &spec,
        ControlConfig::default(),
    )
    .expect("a racetrack setup")
}

/// [`common::run_with_sensor`] with the ranges reading of each cycle.
fn run<P: Predictor>(
    core: &mut ControlCore<P>,
    duration_ns: u64,
    ranges: impl Fn(u64) -> RangeReading,
) -> Vec<lfd_control::StepOutput> {
    run_with_sensor(core, duration_ns, |t| {
        range_frame(ranges(t)).expect("ranges in range")
    })
}

#[test]
fn ranges_are_observed_and_a_heading_change_is_commanded_as_a_turn_rate() {
    // A target speed of 0.3 m/s and 0.01 rad of heading per step: 0.3 rad/s.
    let mut core = setup().start(Constant(vec![0.3, 0.01]), T0_NS);
    // The readings change every cycle: each step sees the one of its
    // cycle, never an older one.
    let ranges = |t_ns: u64| {
        let k = ((t_ns - T0_NS) / (10 * MS)) as f64;
        RangeReading {
            ranges_m: [0.4, 2.0 + 0.001 * k, 0.5],
            centre_sees_right_border: Some(k as u64 % 2 == 1),
        }
    };
    let outs = run(&mut core, 1_000 * MS, ranges);
    let drive: Vec<_> = outs
        .iter()
        .filter(|o| o.record.mode == StepMode::Drive)
        .collect();
    assert!(drive.len() > 20, "{} drive steps", drive.len());
    let profile = RobotProfile::rmp200();
    for o in &drive {
        let z = o.record.z.as_ref().expect("z");
        assert_eq!(z.len(), 5);
        assert!(
            (z[0] - 0.4).abs() < 1e-9 && (z[2] - 0.5).abs() < 1e-9,
            "{z:?}"
        );
        assert!((z[3] - 0.8).abs() < 1e-9, "left / right: {z:?}");
        // The centre range names its cycle; the flag is that cycle's.
        let k = ((z[1] - 2.0) / 0.001).round();
        assert!(k >= 0.0, "{z:?}");
        assert_eq!(z[4], if k as u64 % 2 == 1 { 1.0 } else { 0.0 }, "{z:?}");
        // The cycle closed before the step: at most one cycle old.
        let cycle_ns = T0_NS + k as u64 * 10 * MS;
        assert!(
            o.time_ns >= cycle_ns && o.time_ns - cycle_ns < 20 * MS,
            "{z:?}"
        );
    }
    // Once the speed has ramped up (0.6 m/s per step allowed by the task,
    // the RMP 200's own acceleration below that), the command is 0.3 m/s
    // and 0.3 rad/s.
    let last = drive.last().expect("a step");
    let v = f64::from(last.record.velocity_counts) / profile.velocity_command_counts_per_mps;
    let omega = f64::from(last.record.turn_counts) / profile.turn_command_counts_per_radps;
    assert!((v - 0.3).abs() < 0.01, "v {v}");
    assert!((omega - 0.3).abs() < 0.01, "omega {omega}");
}

#[test]
fn a_setup_without_its_track_is_refused() {
    let task = RacetrackRanges::new();
    let spec = task.action_spec();
    let e = ControlSetup::new(
        Box::new(task),
        TaskContext::default(),
        RobotProfile::rmp200(),
        &spec,
        ControlConfig::default(),
    )
    .expect_err("no track");
    assert!(e.to_string().contains("track"), "{e}");
}

#[test]
fn without_range_frames_the_episode_ends_naming_the_ranges() {
    let mut core = setup().start(Constant(vec![0.3, 0.0]), T0_NS);
    let mut outs = Vec::new();
    let mut servo = 0u16;
    let mut t = T0_NS;
    while t < T0_NS + 300 * MS {
        feed_cycle(&mut core, t, &CycleSpec::at_rest(servo));
        servo = servo.wrapping_add(1);
        if (t - T0_NS) % PERIOD_NS < 10 * MS {
            outs.push(core.tick(t + 5 * MS, 0));
        }
        t += 10 * MS;
    }
    assert!(core.ended().is_some(), "the core stops without its sensor");
    let detail = outs
        .iter()
        .find_map(|o| o.record.detail.clone())
        .expect("a stop with its reason");
    assert!(detail.contains("ranges"), "{detail}");
}
