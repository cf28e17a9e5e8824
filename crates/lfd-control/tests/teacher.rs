//! The teacher's features of the control core: dead-man mode (heartbeat,
//! 200 ms timeout on the core's clock, release, re-enable) and the takeover
//! handshake (zero then notice, silence while the teacher drives, the
//! teacher's commands recorded, handback, an end during a takeover).

mod common;

use common::{Constant, CycleSpec, MS, T0_NS, feed_cycle, setup};
use lfd_control::{
    ControlConfig, ControlCore, CoreEvent, DEFAULT_DEADMAN_TIMEOUT_NS, EndReason, RuntimeNotice,
    StepMode, StepOutput, TeacherRequest, teacher::heartbeat_frame,
};
use lfd_rmp::{MotionCounts, RobotProfile, id};

const PERIOD_NS: u64 = 33_333_333;

fn deadman_config() -> ControlConfig {
    ControlConfig {
        deadman_timeout_ns: Some(DEFAULT_DEADMAN_TIMEOUT_NS),
        ..ControlConfig::default()
    }
}

/// A core driving at 0.5 m/s towards a far goal, and its servo counter.
fn core(config: ControlConfig) -> ControlCore<Constant> {
    setup((20.0, 0.0, 0.0), config).start(Constant(vec![0.5, 0.0]), T0_NS)
}

/// One event in time order: a status cycle, a tick, or a teacher frame.
enum Input {
    Heartbeat(bool),
    Request(TeacherRequest),
    Teacher(i16, i16),
}

/// Runs from `from_ns` to `to_ns`: status cycles every 10 ms, ticks every
/// period, and `inputs` at their times; returns the ticks' outputs and
/// every event seen.
fn run(
    core: &mut ControlCore<Constant>,
    servo: &mut u16,
    from_ns: u64,
    to_ns: u64,
    inputs: &[(u64, Input)],
) -> (Vec<StepOutput>, Vec<CoreEvent>) {
    let mut outs = Vec::new();
    let mut events = Vec::new();
    let mut t = from_ns;
    let mut next_tick = from_ns + PERIOD_NS;
    let mut inputs = inputs.iter().peekable();
    while t < to_ns {
        while let Some((at, input)) = inputs.peek()
            && *at <= t
        {
            let frame = match input {
                Input::Heartbeat(held) => heartbeat_frame(*held),
                Input::Request(r) => r.to_frame(),
                Input::Teacher(v, w) => MotionCounts {
                    velocity_counts: *v,
                    turn_counts: *w,
                    config_id: 0,
                    config_param: 0,
                }
                .to_frame(),
            };
            events.extend(core.on_frame(*at, &frame).events);
            inputs.next();
        }
        if t.is_multiple_of(10 * MS) {
            events.extend(feed_cycle(core, t, &CycleSpec::at_rest(*servo)).1);
            *servo = servo.wrapping_add(1);
        }
        if t >= next_tick {
            let o = core.tick(t, 0);
            events.extend(o.events.iter().cloned());
            outs.push(o);
            next_tick += PERIOD_NS;
        }
        t += MS;
    }
    (outs, events)
}

fn heartbeats(from_ns: u64, to_ns: u64) -> Vec<(u64, Input)> {
    (from_ns..to_ns)
        .step_by(50 * MS as usize)
        .map(|t| (t, Input::Heartbeat(true)))
        .collect()
}

#[test]
fn deadman_holds_until_the_enable_key_and_after_a_missing_heartbeat() {
    let mut c = core(deadman_config());
    let mut servo = 0;
    // No heartbeat yet: held (one event), though status is fresh.
    let (outs, events) = run(&mut c, &mut servo, T0_NS, T0_NS + 500 * MS, &[]);
    assert!(outs.len() > 10);
    assert!(outs[5..].iter().all(|o| o.record.mode == StepMode::Hold
        && o.record.reason.as_deref() == Some("deadman_released")
        && o.frame.data == [0; 8]
        && o.send_motion));
    assert_eq!(
        events
            .iter()
            .filter(|e| matches!(
                e,
                CoreEvent::DeadmanReleased {
                    last_heartbeat_ns: None
                }
            ))
            .count(),
        1,
        "{events:?}"
    );
    // Heartbeats from 500 ms to 1000 ms, then none.
    let t1 = T0_NS + 500 * MS;
    let last_beat = t1 + 450 * MS;
    let (outs, events) = run(
        &mut c,
        &mut servo,
        t1,
        t1 + 1_000 * MS,
        &heartbeats(t1, t1 + 500 * MS),
    );
    assert!(
        events
            .iter()
            .any(|e| matches!(e, CoreEvent::DeadmanEngaged { .. }))
    );
    let driving: Vec<&StepOutput> = outs
        .iter()
        .filter(|o| o.record.mode == StepMode::Drive)
        .collect();
    assert!(driving.len() > 10, "drives while the key is held");
    // The first driving step ramps up from zero (acceleration limit).
    assert!(
        driving[0].record.velocity_counts < 164,
        "{:?}",
        driving[0].record
    );
    // Held again once the last heartbeat is more than 200 ms old, and not
    // before.
    let held_again = outs
        .iter()
        .find(|o| o.time_ns > last_beat && o.record.mode == StepMode::Hold)
        .expect("held after the heartbeat stopped");
    assert!(held_again.time_ns - last_beat > DEFAULT_DEADMAN_TIMEOUT_NS);
    assert!(held_again.time_ns - last_beat <= DEFAULT_DEADMAN_TIMEOUT_NS + PERIOD_NS);
    assert!(outs.iter().all(|o| o.time_ns <= last_beat
        || o.time_ns - last_beat > DEFAULT_DEADMAN_TIMEOUT_NS
        || o.record.mode == StepMode::Drive));
    assert!(events.iter().any(|e| matches!(
        e,
        CoreEvent::DeadmanReleased {
            last_heartbeat_ns: Some(t)
        } if *t == last_beat
    )));
    assert_eq!(c.stats().deadman_holds, 2);
}

#[test]
fn deadman_release_frame_holds_at_the_next_command() {
    let mut c = core(deadman_config());
    let mut servo = 0;
    let t1 = T0_NS + 500 * MS;
    let mut inputs = heartbeats(T0_NS, t1);
    inputs.push((t1 + MS, Input::Heartbeat(false)));
    let (outs, _) = run(&mut c, &mut servo, T0_NS, t1 + 100 * MS, &inputs);
    let after: Vec<&StepOutput> = outs.iter().filter(|o| o.time_ns > t1 + MS).collect();
    assert!(!after.is_empty());
    assert!(after.iter().all(|o| o.record.mode == StepMode::Hold));
    // The release asks for an urgent command.
    let mut c = core(deadman_config());
    let mut servo = 0;
    run(&mut c, &mut servo, T0_NS, t1, &heartbeats(T0_NS, t1));
    assert!(c.on_frame(t1, &heartbeat_frame(false)).urgent);
}

#[test]
fn without_deadman_mode_heartbeats_change_nothing() {
    let mut a = core(ControlConfig::default());
    let mut b = core(ControlConfig::default());
    let (mut sa, mut sb) = (0, 0);
    let (oa, _) = run(&mut a, &mut sa, T0_NS, T0_NS + 600 * MS, &[]);
    let inputs = vec![(T0_NS + 100 * MS, Input::Heartbeat(false))];
    let (ob, _) = run(&mut b, &mut sb, T0_NS, T0_NS + 600 * MS, &inputs);
    assert_eq!(oa, ob);
    assert!(
        ControlConfig {
            deadman_timeout_ns: Some(0),
            ..ControlConfig::default()
        }
        .validate()
        .is_err()
    );
    // Absent from the JSON when off: older logs keep their bytes.
    let json = serde_json::to_string(&ControlConfig::default()).expect("json");
    assert!(!json.contains("deadman"), "{json}");
}

#[test]
fn takeover_sends_zero_then_notice_then_nothing_until_handback() {
    let mut c = core(ControlConfig::default());
    let mut servo = 0;
    let t_req = T0_NS + 500 * MS;
    let t_back = T0_NS + 1_000 * MS;
    let inputs = vec![
        (t_req, Input::Request(TeacherRequest::TakeOver)),
        (t_req + 40 * MS, Input::Teacher(100, 20)),
        (t_req + 80 * MS, Input::Teacher(120, 0)),
        (t_back - 5 * MS, Input::Teacher(0, 0)),
        (t_back, Input::Request(TeacherRequest::HandBack)),
    ];
    let (outs, events) = run(&mut c, &mut servo, T0_NS, T0_NS + 1_500 * MS, &inputs);
    let before: Vec<&StepOutput> = outs.iter().filter(|o| o.time_ns < t_req).collect();
    assert!(
        before
            .iter()
            .any(|o| o.record.mode == StepMode::Drive && o.record.velocity_counts > 0)
    );
    let during: Vec<&StepOutput> = outs
        .iter()
        .filter(|o| o.time_ns >= t_req && o.time_ns < t_back)
        .collect();
    // First: the zero command and the notice; then nothing sent.
    let first = during[0];
    assert_eq!(first.record.mode, StepMode::Takeover);
    assert!(first.send_motion && first.frame.data == [0; 8]);
    assert_eq!(
        first.notice.as_ref().and_then(RuntimeNotice::decode),
        Some(RuntimeNotice::TakenOver)
    );
    assert!(during[1..].iter().all(|o| !o.send_motion
        && o.notice.is_none()
        && o.record.mode == StepMode::Takeover
        && o.record.z.is_none()
        && o.record.a_policy.is_none()));
    // The record's `a` is the teacher's latest command.
    let late = during
        .iter()
        .find(|o| o.time_ns > t_req + 80 * MS)
        .expect("a step after the teacher's second command");
    assert_eq!(
        (late.record.velocity_counts, late.record.turn_counts),
        (120, 0)
    );
    assert!(
        (late.record.a[0] - 120.0 / RobotProfile::rmp200().velocity_command_counts_per_mps).abs()
            < 1e-12
    );
    // Handback: the policy drives again, ramping from zero, with the notice.
    let after: Vec<&StepOutput> = outs.iter().filter(|o| o.time_ns >= t_back).collect();
    assert_eq!(after[0].record.mode, StepMode::Drive);
    assert!(after[0].send_motion);
    assert!(
        after[0].record.velocity_counts < 164,
        "{:?}",
        after[0].record
    );
    assert_eq!(
        after[0].notice.as_ref().and_then(RuntimeNotice::decode),
        Some(RuntimeNotice::HandedBack)
    );
    let kinds: Vec<&str> = events
        .iter()
        .filter_map(|e| match e {
            CoreEvent::TakeoverStarted { .. } => Some("started"),
            CoreEvent::TakeoverEnded { .. } => Some("ended"),
            _ => None,
        })
        .collect();
    assert_eq!(kinds, ["started", "ended"]);
    let stats = c.stats();
    assert_eq!(stats.takeovers, 1);
    assert_eq!(stats.takeover_steps, during.len() as u64);
}

#[test]
fn teacher_commands_are_reported_only_during_a_takeover() {
    let mut c = core(ControlConfig::default());
    let cmd = MotionCounts {
        velocity_counts: 50,
        turn_counts: 0,
        config_id: 0,
        config_param: 0,
    }
    .to_frame();
    assert_eq!(cmd.id, id::COMMAND);
    assert!(c.on_frame(T0_NS, &cmd).teacher_command.is_none());
    assert!(
        c.on_frame(T0_NS, &TeacherRequest::TakeOver.to_frame())
            .urgent
    );
    // Requested but not yet acknowledged: the teacher must not drive yet.
    assert!(c.on_frame(T0_NS + MS, &cmd).teacher_command.is_none());
    let ack = c.tick(T0_NS + 2 * MS, 0);
    assert!(ack.notice.is_some());
    assert_eq!(
        c.on_frame(T0_NS + 3 * MS, &cmd)
            .teacher_command
            .map(|m| m.velocity_counts),
        Some(50)
    );
}

#[test]
fn an_end_during_a_takeover_sends_no_motion_but_the_notice() {
    // By the teacher's end request.
    let mut c = core(ControlConfig::default());
    let mut servo = 0;
    let t_req = T0_NS + 300 * MS;
    let inputs = vec![
        (t_req, Input::Request(TeacherRequest::TakeOver)),
        (t_req + 200 * MS, Input::Request(TeacherRequest::EndEpisode)),
    ];
    let (outs, _) = run(&mut c, &mut servo, T0_NS, T0_NS + 700 * MS, &inputs);
    let last = outs.iter().find(|o| o.ended.is_some()).expect("an end");
    assert_eq!(last.ended, Some(EndReason::TeacherEnded));
    assert!(!EndReason::TeacherEnded.is_safety_stop());
    assert!(!last.send_motion, "the teacher still drives");
    assert_eq!(
        last.notice.as_ref().and_then(RuntimeNotice::decode),
        Some(RuntimeNotice::Ended)
    );
    // By the operator's stop request.
    let mut c = core(ControlConfig::default());
    let mut servo = 0;
    let inputs = vec![(t_req, Input::Request(TeacherRequest::TakeOver))];
    run(&mut c, &mut servo, T0_NS, t_req + 100 * MS, &inputs);
    let stop = c.request_stop(t_req + 100 * MS);
    assert_eq!(stop.ended, Some(EndReason::StopRequest));
    assert!(!stop.send_motion);
    assert!(stop.notice.is_some());
    // An end with no teacher around sends its zero and no notice.
    let mut c = core(ControlConfig::default());
    let stop = c.request_stop(T0_NS + MS);
    assert!(stop.send_motion && stop.notice.is_none());
}
