//! The control core's rules, one case each: driving and limits, status
//! silence, dropped-cycle bursts, faults, non-finite observations, bad
//! predictions, deadline overruns, and every way an episode ends (under
//! both end rules).

mod common;

use common::{
    Constant, CycleSpec, MS, Scripted, T0_NS, cycle_frames, feed_cycle, setup, setup_with_profile,
};
use lfd_control::{
    ControlConfig, ControlCore, CoreEvent, DEFAULT_REST_STILL_STEPS, EndReason, EndRule,
    HoldReason, Predictor, StepMode, StepOutput, Trigger,
};
use lfd_rmp::RobotProfile;

const PERIOD_NS: u64 = 33_333_333;

fn far_goal() -> (f64, f64, f64) {
    (20.0, 0.0, 0.0)
}

/// Drives a core with 100 Hz cycles of a robot at rest and 30 Hz ticks for
/// `duration_ns`, starting at `from_ns`; returns the tick outputs.
fn run_at_rest<P: Predictor>(
    core: &mut ControlCore<P>,
    from_ns: u64,
    duration_ns: u64,
    servo: &mut u16,
) -> Vec<StepOutput> {
    let mut outs = Vec::new();
    let mut next_cycle = from_ns;
    let mut next_tick = from_ns + PERIOD_NS;
    let end = from_ns + duration_ns;
    while next_cycle < end || next_tick < end {
        if next_cycle <= next_tick {
            feed_cycle(core, next_cycle, &CycleSpec::at_rest(*servo));
            *servo = servo.wrapping_add(1);
            next_cycle += 10 * MS;
        } else {
            outs.push(core.tick(next_tick, 0));
            next_tick += PERIOD_NS;
        }
    }
    outs
}

fn counts(o: &StepOutput) -> (i16, i16) {
    (o.record.velocity_counts, o.record.turn_counts)
}

#[test]
fn holds_until_status_then_drives_within_limits() {
    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![5.0, -9.0]), T0_NS);
    let first = core.tick(T0_NS + PERIOD_NS, 0);
    assert_eq!(first.record.mode, StepMode::Hold);
    assert_eq!(first.record.reason.as_deref(), Some("waiting_for_status"));
    assert_eq!(first.frame.data, [0; 8]);
    let mut servo = 100;
    let outs = run_at_rest(&mut core, T0_NS + 2 * PERIOD_NS, 2_000 * MS, &mut servo);
    let driving: Vec<_> = outs
        .iter()
        .filter(|o| o.record.mode == StepMode::Drive)
        .collect();
    assert!(driving.len() > 50, "{} driving steps", driving.len());
    let limits = *core.setup().limits();
    // Ramps at the acceleration limit up to the speed limit, never past.
    let mut prev = (0i16, 0i16);
    for o in &driving {
        let c = counts(o);
        assert!(
            limits.admits(prev, c, 2.0 * PERIOD_NS as f64 * 1e-9),
            "{prev:?} -> {c:?}"
        );
        assert!(c.0 <= limits.velocity.max_counts && c.1 >= limits.turn.min_counts);
        prev = c;
    }
    let last = driving.last().expect("drove");
    assert_eq!(
        counts(last),
        (limits.velocity.max_counts, limits.turn.min_counts)
    );
    assert!(last.record.limited);
    assert!((last.record.a[0] - 394.0 / limits.velocity.counts_per_unit).abs() < 1e-12);
    assert_eq!(last.record.a_policy, Some(vec![5.0, -9.0]));
    assert_eq!(last.record.sub_policy.as_deref(), Some("main"));
    assert_eq!(last.record.predicting_point_id, Some(7));
    assert_eq!(last.record.critique_scale, Some(1.0));
    let z = last.record.z.as_ref().expect("z");
    assert_eq!(z[0], 400.0, "goal 20 m ahead of a robot at rest: d^2 = 400");
    // The wire frame carries the record's counts.
    let v = i16::from_be_bytes([last.frame.data[0], last.frame.data[1]]);
    let w = i16::from_be_bytes([last.frame.data[2], last.frame.data[3]]);
    assert_eq!((v, w), counts(last));
    assert_eq!(last.frame.id, 0x413);
    assert!(core.ended().is_none());
}

#[test]
fn silence_holds_with_an_event_and_recovers_after_fresh_cycles() {
    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    let outs = run_at_rest(&mut core, T0_NS, 1_000 * MS, &mut servo);
    assert_eq!(outs.last().map(|o| o.record.mode), Some(StepMode::Drive));
    let moving = counts(outs.last().expect("out"));
    assert_ne!(moving, (0, 0));
    // Status stops: the ticks within 100 ms still drive, then hold.
    let last_cycle_ns = T0_NS + 990 * MS + 800_000;
    let t_ok = last_cycle_ns + 90 * MS;
    assert_eq!(core.tick(t_ok, 0).record.mode, StepMode::Drive);
    let stale = core.tick(last_cycle_ns + 101 * MS, 0);
    assert_eq!(stale.record.mode, StepMode::Hold);
    assert_eq!(stale.record.reason.as_deref(), Some("status_silent"));
    assert_eq!(stale.frame.data, [0; 8]);
    assert!(matches!(
        stale.events.as_slice(),
        [CoreEvent::InputsStale {
            reason: HoldReason::StatusSilent,
            last_status_ns: Some(t),
            ..
        }] if *t == last_cycle_ns
    ));
    // One event per hold, not per tick.
    let again = core.tick(last_cycle_ns + 140 * MS, 0);
    assert!(again.events.is_empty() && again.record.mode == StepMode::Hold);
    // Status resumes after a gap: the gap itself is a burst, so the hold
    // continues for three clean cycles, then the policy drives from zero.
    let resume = last_cycle_ns + 500 * MS;
    servo = servo.wrapping_add(50);
    let mut events = Vec::new();
    for k in 0..4 {
        events.extend(feed_cycle(&mut core, resume + k * 10 * MS, &CycleSpec::at_rest(servo)).1);
        servo = servo.wrapping_add(1);
        if k < 3 {
            assert_eq!(core.holding(), Some(HoldReason::StatusSilent));
        }
    }
    assert!(
        matches!(events.as_slice(), [CoreEvent::InputsFresh { .. }]),
        "{events:?}"
    );
    let back = core.tick(resume + 40 * MS, 0);
    assert_eq!(back.record.mode, StepMode::Drive);
    let step = core
        .setup()
        .limits()
        .velocity
        .step_counts(2.0 * PERIOD_NS as f64 * 1e-9);
    assert_eq!(
        back.record.velocity_counts, step as i16,
        "ramps again from zero"
    );
}

#[test]
fn a_burst_of_dropped_cycles_holds_at_once() {
    let cfg = ControlConfig::default();
    let mut core = setup(far_goal(), cfg).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 10;
    run_at_rest(&mut core, T0_NS, 500 * MS, &mut servo);
    // Four missing cycles: below the burst, nothing happens.
    servo = servo.wrapping_add(4);
    let (urgent, events) = feed_cycle(&mut core, T0_NS + 550 * MS, &CycleSpec::at_rest(servo));
    assert!(!urgent && events.is_empty());
    servo = servo.wrapping_add(1 + 5);
    let (urgent, events) = feed_cycle(&mut core, T0_NS + 620 * MS, &CycleSpec::at_rest(servo));
    assert!(urgent, "a hold wants its zero command now");
    assert!(matches!(
        events.as_slice(),
        [CoreEvent::InputsStale {
            reason: HoldReason::DroppedCycles,
            dropped_cycles: 5,
            ..
        }]
    ));
    let out = core.tick(T0_NS + 621 * MS, 0);
    assert_eq!((out.record.mode, out.frame.data), (StepMode::Hold, [0; 8]));
    assert_eq!(core.stats().dropped_cycles, 9);
}

#[test]
fn a_fault_bit_stops_for_good() {
    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.3]), T0_NS);
    let mut servo = 0;
    let outs = run_at_rest(&mut core, T0_NS, 400 * MS, &mut servo);
    assert_eq!(outs.last().map(|o| o.record.mode), Some(StepMode::Drive));
    // A fault in a cycle whose 0x400 and 0x401 were lost: the 0x680 arrives
    // with no cycle open, yet it stops the robot.
    let mut c = CycleSpec::at_rest(servo);
    c.status_word_1 = 0x0040 | 0x0080;
    let frames = cycle_frames(&c);
    let mut urgent = false;
    let mut events = Vec::new();
    for f in &frames[2..] {
        let o = core.on_frame(T0_NS + 410 * MS, f);
        urgent |= o.urgent;
        events.extend(o.events);
    }
    assert!(urgent);
    assert!(matches!(
        events.as_slice(),
        [
            CoreEvent::Fault {
                status_word_1: 0x00C0
            },
            CoreEvent::EpisodeEnded {
                reason: EndReason::Fault,
                ..
            }
        ]
    ));
    // The fault clears; clean cycles come; nothing moves again.
    servo = servo.wrapping_add(1);
    let outs = run_at_rest(&mut core, T0_NS + 420 * MS, 500 * MS, &mut servo);
    assert!(outs.iter().all(|o| o.frame.data == [0; 8]
        && o.record.mode == StepMode::Stop
        && o.ended == Some(EndReason::Fault)));
}

#[test]
fn non_finite_observations_stop() {
    // A profile whose yaw scale turns any yaw step into infinity.
    let mut profile = RobotProfile::rmp200();
    profile.yaw_counts_per_rev = 1e-308;
    let mut core = setup_with_profile(far_goal(), ControlConfig::default(), profile)
        .start(Constant(vec![0.3, 0.3]), T0_NS);
    let mut servo = 0;
    run_at_rest(&mut core, T0_NS, 200 * MS, &mut servo);
    let mut c = CycleSpec::at_rest(servo);
    c.yaw_counts = 12;
    feed_cycle(&mut core, T0_NS + 205 * MS, &c);
    let out = core.tick(T0_NS + 210 * MS, 0);
    assert_eq!(out.ended, Some(EndReason::NonFiniteObservation));
    assert_eq!((out.record.mode, out.frame.data), (StepMode::Stop, [0; 8]));
    assert!(
        out.record
            .detail
            .as_deref()
            .is_some_and(|d| d.contains("not finite"))
    );
    assert!(
        out.record.state.is_none(),
        "a non-finite state is not logged as numbers"
    );
}

#[test]
fn bad_predictions_stop_and_say_why() {
    for (script, reason, detail) in [
        (
            vec![Ok(vec![f64::NAN, 0.0])],
            EndReason::InvalidAction,
            "NaN",
        ),
        (vec![Ok(vec![0.1])], EndReason::InvalidAction, "expected 2"),
        (
            vec![Err(lfd_policy::Error::EmptyDataset {
                what: "LWR prediction".into(),
            })],
            EndReason::PredictionError,
            "empty",
        ),
    ] {
        let mut core =
            setup(far_goal(), ControlConfig::default()).start(Scripted::new(script), T0_NS);
        let mut servo = 0;
        let outs = run_at_rest(&mut core, T0_NS, 300 * MS, &mut servo);
        let stop = outs
            .iter()
            .find(|o| o.record.mode == StepMode::Stop)
            .expect("stopped");
        assert_eq!(stop.ended, Some(reason));
        assert!(
            stop.record
                .detail
                .as_deref()
                .is_some_and(|d| d.contains(detail)),
            "{:?}",
            stop.record.detail
        );
        assert!(outs.iter().all(|o| o.frame.data == [0; 8]));
    }
}

#[test]
fn deadline_overruns_stop_after_three_in_a_row() {
    let cfg = ControlConfig::default();
    let deadline = cfg.prediction_deadline_ns;
    let mut core = setup(far_goal(), cfg).start(Constant(vec![0.5, 0.0]), T0_NS);
    // Steps that did not predict (waiting for status) are not judged.
    for k in 1..=5 {
        let o = core.tick(T0_NS + k * MS, deadline * 10);
        assert!(o.events.is_empty() && o.ended.is_none());
    }
    let mut servo = 0;
    let mut t = T0_NS + 5 * MS;
    let mut step = |core: &mut ControlCore<Constant>, compute_ns: u64| {
        feed_cycle(core, t, &CycleSpec::at_rest(servo));
        servo = servo.wrapping_add(1);
        t += PERIOD_NS;
        core.tick(t, compute_ns)
    };
    step(&mut core, 0);
    // Two overruns, then an on-time step: the count starts over.
    for compute in [deadline + 1, deadline * 3, deadline] {
        let o = step(&mut core, compute);
        assert_eq!(
            o.record.mode,
            StepMode::Drive,
            "an overrun step still drives"
        );
    }
    let o1 = step(&mut core, deadline + 1);
    let o2 = step(&mut core, deadline + 1);
    assert_eq!(o2.record.mode, StepMode::Drive);
    assert!(matches!(
        o1.events.as_slice(),
        [CoreEvent::DeadlineOverrun { consecutive: 1, .. }]
    ));
    let o3 = step(&mut core, deadline + 1);
    assert_eq!(o3.ended, Some(EndReason::DeadlineOverrun));
    assert_eq!(o3.frame.data, [0; 8]);
    assert_eq!(core.stats().overruns, 5);
}

#[test]
fn episodes_end_by_goal_duration_stop_request_or_no_status() {
    // The goal is within the success tolerance of the start pose.
    let mut core =
        setup((0.5, 0.0, 0.0), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    let outs = run_at_rest(&mut core, T0_NS, 200 * MS, &mut servo);
    assert_eq!(outs[0].ended, Some(EndReason::GoalReached));
    assert!(outs.iter().all(|o| o.frame.data == [0; 8]));
    assert_eq!(core.is_success_now(), Some(true));

    let cfg = ControlConfig {
        max_duration_ns: Some(300 * MS),
        ..ControlConfig::default()
    };
    let mut core = setup(far_goal(), cfg).start(Constant(vec![0.5, 0.0]), T0_NS);
    let outs = run_at_rest(&mut core, T0_NS, 500 * MS, &mut servo);
    let first_stop = outs.iter().position(|o| o.ended.is_some()).expect("ended");
    assert_eq!(outs[first_stop].ended, Some(EndReason::MaxDuration));
    assert!(outs[first_stop].record.t_episode_s >= 0.3);
    assert!(
        outs[..first_stop]
            .iter()
            .all(|o| o.record.t_episode_s < 0.3)
    );

    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    run_at_rest(&mut core, T0_NS, 300 * MS, &mut servo);
    let stop = core.request_stop(T0_NS + 301 * MS);
    assert_eq!(stop.record.trigger, Trigger::StopRequest);
    assert_eq!(
        (stop.ended, stop.frame.data),
        (Some(EndReason::StopRequest), [0; 8])
    );
    assert!(matches!(
        stop.events.as_slice(),
        [CoreEvent::EpisodeEnded {
            reason: EndReason::StopRequest,
            pose: Some(_),
            ..
        }]
    ));

    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let o = core.tick(T0_NS + 2_999 * MS, 0);
    assert_eq!(o.record.reason.as_deref(), Some("waiting_for_status"));
    let o = core.tick(T0_NS + 3_000 * MS, 0);
    assert_eq!(o.ended, Some(EndReason::NoStatus));
}

#[test]
fn a_robot_restart_or_an_odometry_jump_stops() {
    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 30_000;
    run_at_rest(&mut core, T0_NS, 200 * MS, &mut servo);
    let (urgent, events) = feed_cycle(&mut core, T0_NS + 205 * MS, &CycleSpec::at_rest(3));
    assert!(urgent);
    assert!(matches!(
        events.as_slice(),
        [CoreEvent::EpisodeEnded {
            reason: EndReason::RobotReset,
            ..
        }]
    ));

    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    run_at_rest(&mut core, T0_NS, 200 * MS, &mut servo);
    let mut c = CycleSpec::at_rest(servo);
    c.fore_aft_counts = 33_215 * 5; // 5 m in 10 ms
    feed_cycle(&mut core, T0_NS + 205 * MS, &c);
    assert_eq!(core.ended(), Some(EndReason::OdometryJump));
}

#[test]
fn setup_refuses_what_cannot_run() {
    use lfd_control::ControlSetup;
    use lfd_task::{Positioning, Task, TaskContext};
    let task = Positioning::new();
    let spec = task.action_spec();
    let e = ControlSetup::new(
        Box::new(task),
        TaskContext::none(),
        RobotProfile::rmp200(),
        &spec,
        ControlConfig::default(),
    )
    .expect_err("no goal");
    assert!(e.to_string().contains("world_from_goal"), "{e}");
    let e = ControlConfig::at_rate_hz(100.0).expect_err("too fast");
    assert!(e.to_string().contains("rate_hz"), "{e}");
    let cfg = ControlConfig::at_rate_hz(20.0).expect("ok");
    assert_eq!(cfg.control_period_ns, 50_000_000);
    assert_eq!(cfg.prediction_deadline_ns, 25_000_000);
}

/// Like [`run_at_rest`], but the cycles report both wheels at
/// `wheel_counts` (332 counts per m/s on the rmp200; the odometry
/// integrators stay put, so the pose does not change).
fn run_with_wheels<P: Predictor>(
    core: &mut ControlCore<P>,
    from_ns: u64,
    duration_ns: u64,
    servo: &mut u16,
    wheel_counts: i16,
) -> Vec<StepOutput> {
    let mut outs = Vec::new();
    let mut next_cycle = from_ns;
    let mut next_tick = from_ns + PERIOD_NS;
    let end = from_ns + duration_ns;
    while next_cycle < end || next_tick < end {
        if next_cycle <= next_tick {
            let mut c = CycleSpec::at_rest(*servo);
            c.wheel_counts = wheel_counts;
            feed_cycle(core, next_cycle, &c);
            *servo = servo.wrapping_add(1);
            next_cycle += 10 * MS;
        } else {
            outs.push(core.tick(next_tick, 0));
            next_tick += PERIOD_NS;
        }
    }
    outs
}

fn at_rest_config() -> ControlConfig {
    ControlConfig {
        end_rule: EndRule::AT_REST_DEFAULT,
        ..ControlConfig::default()
    }
}

/// The default rule is today's: the criterion ends the episode even while
/// the robot moves.
#[test]
fn on_success_ends_as_soon_as_the_criterion_holds_even_while_moving() {
    assert_eq!(ControlConfig::default().end_rule, EndRule::OnSuccess);
    let mut core =
        setup((0.5, 0.0, 0.0), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    let outs = run_with_wheels(&mut core, T0_NS, 200 * MS, &mut servo, 33);
    assert_eq!(outs[0].ended, Some(EndReason::GoalReached));
}

/// Under AtRest the criterion holding while the robot moves ends nothing;
/// once it is still for 15 steps (and 1 s has passed) the episode ends at
/// that step with GoalReached, with a zero command and none moving after.
#[test]
fn at_rest_inside_the_criterion_ends_with_goal_reached_only_once_still() {
    let mut core = setup((0.5, 0.0, 0.0), at_rest_config()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    // About 0.1 m/s measured, for 2 s: the criterion holds throughout.
    let moving = run_with_wheels(&mut core, T0_NS, 2_000 * MS, &mut servo, 33);
    assert!(
        moving.iter().all(|o| o.ended.is_none()),
        "ended while moving"
    );
    assert!(
        moving
            .iter()
            .skip(3)
            .all(|o| o.record.mode == StepMode::Drive)
    );
    assert_eq!(core.is_success_now(), Some(true));
    // 0.018 m/s is below the 0.02 m/s bound: still.
    let still = run_with_wheels(&mut core, T0_NS + 2_000 * MS, 1_000 * MS, &mut servo, 6);
    let end = still.iter().position(|o| o.ended.is_some()).expect("ended");
    assert_eq!(
        end + 1,
        DEFAULT_REST_STILL_STEPS as usize,
        "the 15th still step"
    );
    assert_eq!(still[end].ended, Some(EndReason::GoalReached));
    assert_eq!(still[end].record.mode, StepMode::Stop);
    assert_eq!(still[end].record.reason.as_deref(), Some("goal_reached"));
    assert!(
        still[..end]
            .iter()
            .all(|o| o.record.mode == StepMode::Drive)
    );
    assert!(still[end..].iter().all(|o| o.frame.data == [0; 8]));
    assert!(matches!(
        still[end].events.as_slice(),
        [CoreEvent::EpisodeEnded {
            reason: EndReason::GoalReached,
            ..
        }]
    ));
}

/// At rest outside the criterion: the episode ends (not before 1 s) with
/// AtRestNotAtGoal, which is not a safety stop.
#[test]
fn at_rest_outside_the_criterion_ends_with_the_non_safety_reason() {
    let mut core = setup(far_goal(), at_rest_config()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    let outs = run_at_rest(&mut core, T0_NS, 1_500 * MS, &mut servo);
    let end = outs.iter().position(|o| o.ended.is_some()).expect("ended");
    let reason = outs[end].ended.expect("reason");
    assert_eq!(reason, EndReason::AtRestNotAtGoal);
    assert_eq!(reason.as_str(), "at_rest_not_at_goal");
    assert!(!reason.is_safety_stop());
    assert!(outs[end].record.t_episode_s >= 1.0);
    assert!(outs[..end].iter().all(|o| o.record.t_episode_s < 1.0));
    assert!(outs[end..].iter().all(|o| o.frame.data == [0; 8]));
    assert_eq!(core.is_success_now(), Some(false));
}

/// A measured speed just over the bound, or a hold, breaks the run of still
/// steps.
#[test]
fn at_rest_needs_an_unbroken_run_of_still_steps() {
    let mut core = setup(far_goal(), at_rest_config()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    // 0.021 m/s is not still.
    let outs = run_with_wheels(&mut core, T0_NS, 2_000 * MS, &mut servo, 7);
    assert!(outs.iter().all(|o| o.ended.is_none()));
    // 10 still steps, then 300 ms of silence (a hold), then still again:
    // the end needs 15 still steps after the hold.
    let t = T0_NS + 2_000 * MS;
    let outs = run_with_wheels(&mut core, t, 10 * PERIOD_NS, &mut servo, 0);
    assert!(outs.iter().all(|o| o.ended.is_none()));
    let mut held = 0;
    for k in 1..=9 {
        let o = core.tick(t + 10 * PERIOD_NS + k * PERIOD_NS, 0);
        held += usize::from(o.record.mode == StepMode::Hold);
        assert!(o.ended.is_none());
    }
    assert!(held > 0, "the silence held the robot");
    let t = t + 20 * PERIOD_NS;
    let outs = run_at_rest(&mut core, t, 2_000 * MS, &mut servo);
    let end = outs.iter().position(|o| o.ended.is_some()).expect("ended");
    let driving_before = outs[..end]
        .iter()
        .filter(|o| o.record.mode == StepMode::Drive)
        .count();
    assert_eq!(driving_before + 1, DEFAULT_REST_STILL_STEPS as usize);
    assert_eq!(outs[end].ended, Some(EndReason::AtRestNotAtGoal));
}

#[test]
fn end_rules_are_validated_and_old_configs_read_as_on_success() {
    let json = serde_json::to_string(&at_rest_config()).expect("json");
    assert!(
        json.contains(r#""end_rule":{"rule":"at_rest","still_steps":15"#),
        "{json}"
    );
    let back: ControlConfig = serde_json::from_str(&json).expect("parse");
    assert_eq!(back, at_rest_config());
    // OnSuccess is left out, so its JSON is what it was before the rule
    // existed, and such a log (no `end_rule`) reads as OnSuccess.
    let old = serde_json::to_string(&ControlConfig::default()).expect("json");
    assert!(!old.contains("end_rule"), "{old}");
    let old: ControlConfig = serde_json::from_str(&old).expect("old config");
    assert_eq!(old.end_rule, EndRule::OnSuccess);
    let explicit = r#"{"control_period_ns":33333333,"status_timeout_ns":1,"first_status_timeout_ns":1,"dropped_cycles_burst":1,"resume_after_cycles":1,"prediction_deadline_ns":1,"max_consecutive_overruns":1,"max_duration_ns":null,"end_rule":{"rule":"on_success"}}"#;
    let explicit: ControlConfig = serde_json::from_str(explicit).expect("explicit");
    assert_eq!(explicit.end_rule, EndRule::OnSuccess);
    let typo = json.replace("still_steps", "still_step");
    assert!(
        serde_json::from_str::<ControlConfig>(&typo).is_err(),
        "{typo}"
    );
    for (rule, field) in [
        (
            EndRule::AtRest {
                still_steps: 0,
                v_eps_mps: 0.02,
                omega_eps_radps: 0.05,
                min_elapsed_ns: 0,
            },
            "still_steps",
        ),
        (
            EndRule::AtRest {
                still_steps: 15,
                v_eps_mps: f64::NAN,
                omega_eps_radps: 0.05,
                min_elapsed_ns: 0,
            },
            "v_eps_mps",
        ),
        (
            EndRule::AtRest {
                still_steps: 15,
                v_eps_mps: 0.02,
                omega_eps_radps: 0.0,
                min_elapsed_ns: 0,
            },
            "omega_eps_radps",
        ),
    ] {
        let cfg = ControlConfig {
            end_rule: rule,
            ..ControlConfig::default()
        };
        let e = cfg.validate().expect_err("refused");
        assert!(e.to_string().contains(field), "{e}");
    }
}

/// Bus-off or error-passive holds at once with one event, and the hold ends
/// as after silence: after `resume_after_cycles` complete cycles.
#[test]
fn a_bus_error_holds_with_an_event_and_resumes_after_fresh_cycles() {
    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    let outs = run_at_rest(&mut core, T0_NS, 1_000 * MS, &mut servo);
    assert_eq!(outs.last().map(|o| o.record.mode), Some(StepMode::Drive));
    let t = T0_NS + 1_000 * MS;
    let first = core.on_bus_error();
    assert!(first.urgent, "the hold goes out at once");
    assert!(
        matches!(
            first.events.as_slice(),
            [CoreEvent::InputsStale {
                reason: HoldReason::BusError,
                ..
            }]
        ),
        "{:?}",
        first.events
    );
    let again = core.on_bus_error();
    assert!(
        !again.urgent && again.events.is_empty(),
        "one event per hold"
    );
    let held = core.tick(t + MS, 0);
    assert_eq!(held.record.mode, StepMode::Hold);
    assert_eq!(held.record.reason.as_deref(), Some("bus_error"));
    assert_eq!(held.frame.data, [0; 8]);
    let resume = ControlConfig::default().resume_after_cycles;
    let mut events = Vec::new();
    for k in 0..u64::from(resume) {
        assert_eq!(core.holding(), Some(HoldReason::BusError));
        events.extend(feed_cycle(&mut core, t + (k + 2) * 10 * MS, &CycleSpec::at_rest(servo)).1);
        servo = servo.wrapping_add(1);
    }
    assert_eq!(core.holding(), None);
    assert!(
        matches!(events.as_slice(), [CoreEvent::InputsFresh { .. }]),
        "{events:?}"
    );
    assert_eq!(core.tick(t + 100 * MS, 0).record.mode, StepMode::Drive);
}

/// A hold always reaches the robot: fresh cycles queued behind a bus-off
/// (a runtime that lagged drains them before its next step) do not end the
/// hold before one zero command has gone out; they count from that step.
/// (The vcan bus-off test saw no hold step when the runtime lagged 30 ms.)
#[test]
fn a_hold_sends_a_zero_command_before_queued_fresh_cycles_can_end_it() {
    let mut core =
        setup(far_goal(), ControlConfig::default()).start(Constant(vec![0.5, 0.0]), T0_NS);
    let mut servo = 0;
    run_at_rest(&mut core, T0_NS, 1_000 * MS, &mut servo);
    let t = T0_NS + 1_000 * MS;
    core.on_bus_error();
    let resume = u64::from(ControlConfig::default().resume_after_cycles);
    for k in 0..2 * resume {
        let (_, events) = feed_cycle(&mut core, t + (k + 1) * 10 * MS, &CycleSpec::at_rest(servo));
        servo = servo.wrapping_add(1);
        assert!(events.is_empty(), "{events:?}");
    }
    assert_eq!(core.holding(), Some(HoldReason::BusError), "still held");
    let t_step = t + (2 * resume + 1) * 10 * MS;
    let held = core.tick(t_step, 0);
    assert_eq!(held.record.mode, StepMode::Hold);
    assert_eq!(held.frame.data, [0; 8]);
    let mut events = Vec::new();
    for k in 0..resume {
        events.extend(
            feed_cycle(
                &mut core,
                t_step + (k + 1) * 10 * MS,
                &CycleSpec::at_rest(servo),
            )
            .1,
        );
        servo = servo.wrapping_add(1);
    }
    assert_eq!(core.holding(), None);
    assert!(
        matches!(events.as_slice(), [CoreEvent::InputsFresh { .. }]),
        "{events:?}"
    );
}
