//! The positioning world: determinism, the log format, the converter's step
//! rule, executions run by the runtime's own loop (and replayed bit for
//! bit), odometry-only observations, runtime limits and episode ends.

mod support;

use std::path::Path;

use lfd_control::EndReason;
use lfd_log::execution::{POLICY_STEP_TOPIC, RUN_EVENT_TOPIC};
use lfd_log::{Direction, EpisodeEventKind, EpisodeKind, Goal, LogReader, LogRecord};
use lfd_rmp::{CycleAssembler, MotionCommand, Odometry, Pose2, RobotProfile, id};
use lfd_task::{RobotState, Task};
use lfd_world::{
    ControlError, ControlInput, ControlOutput, Controller, DEMONSTRATION_GOALS, DemonstrationEnd,
    DemonstrationTeacher, DemonstrationTeacherConfig, EpisodeEnd, EpisodeResult, EpisodeSpec,
    NoiseConfig, PositioningWorld, WorldConfig, step_offset_ns,
};

fn world() -> PositioningWorld {
    PositioningWorld::positioning().expect("world")
}

fn demonstration(
    world: &PositioningWorld,
    goal: Goal,
    plant_seed: u64,
    teacher_seed: u64,
) -> EpisodeResult {
    let spec = EpisodeSpec::demonstration(3, goal, plant_seed, "sim-teleop");
    let mut teacher = DemonstrationTeacher::new(
        DemonstrationTeacherConfig::default(),
        &world.config().profile,
        teacher_seed,
    )
    .expect("teacher");
    world.run_demonstration(&spec, &mut teacher).expect("runs")
}

/// Drives with a fixed function of time.
struct Scripted<F: FnMut(f64) -> MotionCommand>(F);

impl<F: FnMut(f64) -> MotionCommand> Controller for Scripted<F> {
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        Ok(ControlOutput::command((self.0)(input.time_s)))
    }
}

fn cmd(v: f64, w: f64) -> MotionCommand {
    MotionCommand {
        velocity_mps: v,
        turn_radps: w,
    }
}

#[test]
fn same_seeds_same_log_bytes_and_trace() {
    let w = world();
    let a = demonstration(&w, DEMONSTRATION_GOALS[2], 11, 12);
    let b = demonstration(&w, DEMONSTRATION_GOALS[2], 11, 12);
    let (la, lb) = (a.log.as_ref().expect("log"), b.log.as_ref().expect("log"));
    assert_eq!(la.bytes, lb.bytes, "same seeds must give the same bytes");
    assert_eq!(la.sha256, lb.sha256);
    assert_eq!(a, b);
    // Another plant seed changes the noise, hence the bytes.
    let c = demonstration(&w, DEMONSTRATION_GOALS[2], 13, 12);
    assert_ne!(c.log.as_ref().expect("log").sha256, la.sha256);
    // Another teacher seed changes the drive.
    let d = demonstration(&w, DEMONSTRATION_GOALS[2], 11, 14);
    assert_ne!(d.steps, a.steps);
}

/// Everything read back from a log.
#[derive(Default)]
struct Readback {
    rx: Vec<(u64, lfd_rmp::CanFrame)>,
    tx: Vec<(u64, lfd_rmp::CanFrame)>,
    events: Vec<(u64, serde_json::Value)>,
    status: Vec<(u64, lfd_log::StatusRecord)>,
    teleop: Vec<(u64, lfd_log::TeleopCommand)>,
    episodes: Vec<(u64, lfd_log::EpisodeEvent)>,
    policy: Vec<(u64, serde_json::Value)>,
    metadata: Vec<(String, std::collections::BTreeMap<String, String>)>,
    attachments: Vec<(String, Vec<u8>)>,
}

fn read(bytes: &[u8]) -> Readback {
    let mut r = Readback::default();
    for rec in LogReader::from_reader(bytes, Path::new("sim.mcap")) {
        match rec.expect("record decodes") {
            LogRecord::Can {
                dir: Direction::Rx,
                time_ns,
                frame,
                ..
            } => r.rx.push((time_ns, frame)),
            LogRecord::Can { time_ns, frame, .. } => r.tx.push((time_ns, frame)),
            LogRecord::Status { time_ns, rec } => r.status.push((time_ns, rec)),
            LogRecord::Teleop { time_ns, cmd } => r.teleop.push((time_ns, cmd)),
            LogRecord::Episode { time_ns, ev } => r.episodes.push((time_ns, ev)),
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } if channel == POLICY_STEP_TOPIC => r.policy.push((time_ns, value)),
            // Derived from the records above (tests/foxglove.rs).
            LogRecord::Json { channel, .. } if lfd_log::foxglove::is_foxglove_topic(&channel) => {}
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } => {
                assert_eq!(channel, RUN_EVENT_TOPIC);
                r.events.push((time_ns, value));
            }
            LogRecord::Metadata { name, map } => r.metadata.push((name, map)),
            LogRecord::Attachment { name, data, .. } => r.attachments.push((name, data)),
        }
    }
    r
}

#[test]
fn demonstration_log_has_the_recorders_channels() {
    let w = world();
    let res = demonstration(&w, DEMONSTRATION_GOALS[0], 1, 2);
    let log = res.log.as_ref().expect("log");
    let r = read(&log.bytes);
    assert_eq!(r.rx.len() as u64, log.frames);
    assert!(r.tx.is_empty() && r.events.is_empty());
    // Status frames at 100 Hz, each cycle assembled and logged.
    let status_frames =
        r.rx.iter()
            .filter(|(_, f)| f.id == id::COMMAND_ECHO)
            .count();
    assert_eq!(r.status.len(), status_frames);
    assert!(r.status.len() as f64 >= res.duration_s() * 100.0);
    // One 0x413 per step plus the final zero, each a /teleop/command.
    let commands = r.rx.iter().filter(|(_, f)| f.id == id::COMMAND).count();
    assert_eq!(commands, res.steps.len() + 1);
    assert_eq!(r.teleop.len(), commands);
    assert!(r.teleop.iter().all(|(_, c)| c.source == "bus:0x413:can0"));
    assert!(r.policy.is_empty() && r.attachments.is_empty());
    // Start and stop, in order, with the goal and the teacher.
    let kinds: Vec<EpisodeEventKind> = r.episodes.iter().map(|(_, e)| e.event).collect();
    assert_eq!(kinds, [EpisodeEventKind::Start, EpisodeEventKind::Stop]);
    let (start_ns, start) = &r.episodes[0];
    assert_eq!(*start_ns, res.start_ns);
    assert_eq!(start.kind, EpisodeKind::Demonstration);
    assert_eq!(start.goal, Some(DEMONSTRATION_GOALS[0]));
    assert_eq!(start.teacher.as_deref(), Some("sim-teleop"));
    assert_eq!(start.task, "positioning");
    assert_eq!(r.episodes[1].1.reason.as_deref(), Some("teacher_done"));
    // Metadata: the robot's, with the simulator named.
    let lfd = &r
        .metadata
        .iter()
        .find(|(n, _)| n == "lfd")
        .expect("lfd metadata")
        .1;
    let meta = lfd_log::LogMetadata::from_map(lfd, Path::new("sim.mcap")).expect("parses");
    assert_eq!(meta.profile, RobotProfile::rmp200());
    assert_eq!(meta.extra["recorder"], "lfd-sim");
    assert_eq!(meta.extra["kind"], "demonstration");
    assert_eq!(meta.extra["task"], "positioning");
    assert!(
        r.metadata
            .iter()
            .any(|(n, _)| n == lfd_log::RECORDER_STATS_METADATA_NAME)
    );
    // Log time never goes backwards (the converter reads in file order).
    let mut times: Vec<u64> = r.rx.iter().map(|(t, _)| *t).collect();
    let sorted = {
        let mut s = times.clone();
        s.sort_unstable();
        s
    };
    assert_eq!(times, sorted);
    times.clear();
    // lfd-log's own summary agrees.
    let dir = std::env::temp_dir().join(format!("lfd-world-world-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("demo.mcap");
    log.write_to(&path).expect("writes");
    let info = lfd_log::info(&path).expect("info");
    assert_eq!(info.episodes.len(), 1);
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

/// The dataset converter's rule (`lfd-dataset`'s RESAMPLING_RULE), applied
/// to a log independently: cycles assembled from `/can/rx`, odometry from
/// the first 0x404, grid `t_k = start + round(k * 1e9 / 30)`, state of the
/// latest cycle closed at or before `t_k`, action of the latest command at
/// or before it.
fn converter_rows(bytes: &[u8]) -> Vec<(Pose2, f64, f64, [f64; 2])> {
    let p = RobotProfile::rmp200();
    let r = read(bytes);
    let start = r.episodes[0].0;
    let stop = r.episodes[1].0;
    let mut asm = CycleAssembler::new();
    let mut odo = Odometry::new(Pose2::default());
    let mut states: Vec<(u64, Pose2, f64, f64)> = Vec::new();
    for (t, f) in &r.rx {
        if let Some(c) = asm.push_frame(*t, f, &p).cycle() {
            if let Some(d) = c.displacement {
                odo.update(&d, &p);
            }
            if let (Some(_), Some(w)) = (c.displacement, c.wheel_speeds) {
                states.push((
                    *t,
                    odo.pose(),
                    0.5 * (w.left_wheel_mps + w.right_wheel_mps),
                    w.yaw_rate_radps,
                ));
            }
        }
    }
    let actions: Vec<(u64, [f64; 2])> = r
        .teleop
        .iter()
        .map(|(t, c)| (*t, [c.velocity_mps, c.turn_radps]))
        .collect();
    let mut rows = Vec::new();
    for k in 0.. {
        let t = start + step_offset_ns(k);
        if t > stop {
            break;
        }
        let s = states.iter().rev().find(|s| s.0 <= t).expect("a state");
        let a = actions.iter().rev().find(|a| a.0 <= t).expect("an action");
        rows.push((s.1, s.2, s.3, a.1));
    }
    rows
}

fn check_rows_match(res: &EpisodeResult, task: &dyn Task) {
    let rows = converter_rows(&res.log.as_ref().expect("log").bytes);
    assert_eq!(rows.len(), res.steps.len(), "one row per step");
    for (s, (pose, v, w, a)) in res.steps.iter().zip(&rows) {
        assert_eq!(s.odom_pose, *pose, "step {}", s.step_index);
        assert_eq!((s.v_mps, s.omega_radps), (*v, *w), "step {}", s.step_index);
        assert_eq!(s.a, *a, "step {}", s.step_index);
        let z = task
            .observation(
                &RobotState::from_pose(pose.x_m, pose.y_m, pose.theta_rad, *v, *w),
                &res.context(),
            )
            .expect("z");
        assert_eq!(s.z, z, "step {}", s.step_index);
    }
}

#[test]
fn demonstration_steps_are_the_rows_the_converter_makes_of_the_log() {
    let w = world();
    let demo = demonstration(&w, DEMONSTRATION_GOALS[3], 5, 6);
    assert_eq!(demo.kind, EpisodeKind::Demonstration);
    check_rows_match(&demo, w.task());
}

/// A policy fitted on two demonstrations, and its bundle.
fn fitted(w: &PositioningWorld) -> (lfd_policy::Policy, lfd_runtime::BundleFile) {
    let demos = support::demonstrations(w, &DEMONSTRATION_GOALS[..2], 9);
    let policy = support::fit(support::dataset(&demos));
    let bundle = support::bundle(&policy);
    (policy, bundle)
}

#[test]
fn executions_run_the_runtimes_loop_and_replay_bit_for_bit() {
    let w = world();
    let (policy, bundle) = fitted(&w);
    let spec = EpisodeSpec::execution(40, DEMONSTRATION_GOALS[0], 3);
    let exec = w.run_execution(&spec, &policy, &bundle).expect("runs");
    let again = w.run_execution(&spec, &policy, &bundle).expect("runs");
    assert_eq!(exec, again, "same inputs, same episode and log bytes");
    let log = exec.log.as_ref().expect("log");
    let r = read(&log.bytes);
    // lfd-run's channels: one /policy/step and one /can/tx command per
    // step, the bundle attached, nothing received on 0x413.
    assert_eq!(r.policy.len(), r.tx.len());
    assert_eq!(r.policy.len(), exec.steps.len(), "every step had a state");
    assert!(r.rx.iter().all(|(_, f)| f.id != id::COMMAND));
    assert!(r.teleop.is_empty());
    assert_eq!(
        r.attachments,
        vec![("policy.lfdb".to_owned(), bundle.bytes.clone())]
    );
    for ((t, v), s) in r.policy.iter().zip(&exec.steps) {
        assert_eq!(*t, s.time_ns);
        assert_eq!(v["last_compute_ns"].as_u64(), Some(0), "virtual clock");
        if v["mode"] == "drive" {
            let p = s.prediction.as_ref().expect("a drive step predicted");
            assert_eq!(
                v["predicting_point_id"].as_u64(),
                Some(p.predicting_point_id)
            );
            assert_eq!(v["critique_scale"].as_f64(), Some(p.critique_scale));
            assert_eq!(v["sub_policy"].as_str(), Some("demonstration"));
        }
    }
    let run = &r
        .metadata
        .iter()
        .find(|(n, _)| n == "lfd.run")
        .expect("lfd.run")
        .1;
    assert_eq!(run["runtime"], "lfd-sim");
    assert_eq!(run["start_time_ns"], exec.start_ns.to_string());
    assert_eq!(run["bundle_sha256"], bundle.sha256);
    assert!(r.metadata.iter().any(|(n, _)| n == "run_summary"));
    // The episode ended by the core's rule, with its stop command last.
    assert!(
        matches!(
            exec.end,
            EpisodeEnd::Execution(EndReason::GoalReached | EndReason::AtRestNotAtGoal)
        ),
        "{:?}",
        exec.end
    );
    assert_eq!(
        r.tx.last().map(|(_, f)| f.data[..4].to_vec()),
        Some(vec![0; 4])
    );
    assert_eq!(
        r.episodes[1].1.reason.as_deref(),
        Some(exec.end.as_text().as_str())
    );
    // The log alone replays through the control core, bit for bit.
    let report =
        lfd_runtime::replay_reader(log.bytes.as_slice(), Path::new("exec.mcap")).expect("replays");
    assert!(report.is_exact(), "{report:?}");
    assert_eq!(report.commands_compared, r.tx.len() as u64);
    assert!(report.commands_compared > 30);
}

#[test]
fn observations_come_from_odometry_not_the_true_pose() {
    let mut cfg = WorldConfig::positioning();
    cfg.noise = NoiseConfig::level(5.0);
    let w = PositioningWorld::new(cfg).expect("world");
    let (policy, bundle) = fitted(&w);
    let spec = EpisodeSpec::execution(1, DEMONSTRATION_GOALS[0], 77).without_log();
    let res = w.run_execution(&spec, &policy, &bundle).expect("runs");
    let last = res.steps.last().expect("steps");
    let drift =
        (last.odom_pose.x_m - last.true_pose.x_m).hypot(last.odom_pose.y_m - last.true_pose.y_m);
    assert!(
        drift > 0.005,
        "slip should separate odometry and truth, drift {drift}"
    );
    for s in res.steps.iter().filter(|s| !s.z.is_empty()) {
        assert_eq!(
            s.z,
            w.task().observation(&s.state(), &res.context()).expect("z")
        );
    }
    assert!(res.log.is_none());
    assert!(res.execution_trace().is_err(), "no log, no hash");
    // Metrics: true pose and odometry differ by the drift.
    assert_ne!(res.metrics, res.odometry_metrics);
}

#[test]
fn executions_are_held_to_the_runtime_limits() {
    let w = world();
    let (policy, bundle) = fitted(&w);
    let spec = EpisodeSpec::execution(2, DEMONSTRATION_GOALS[1], 1).without_log();
    let res = w.run_execution(&spec, &policy, &bundle).expect("runs");
    let spec_a = w.task().action_spec();
    let mut prev = [0.0, 0.0];
    for s in &res.steps {
        for i in 0..2 {
            let d = &spec_a.dims[i];
            assert!(
                s.a[i] >= d.min && s.a[i] <= d.max,
                "step {}: {:?}",
                s.step_index,
                s.a
            );
            // The runtime's budget is per elapsed time; steps are 1/30 s
            // apart, so one step's change stays within max_accel / 30
            // (with the wire counts' rounding).
            let eta = d.max_accel * spec_a.control_period_s;
            assert!(
                (s.a[i] - prev[i]).abs() <= eta * 1.05 + 0.01,
                "step {}: {:?} after {prev:?}",
                s.step_index,
                s.a
            );
        }
        prev = s.a;
    }
    // (The loop above starts from rest: the first command too is within
    // one step's budget of zero.)
}

#[test]
fn demonstrations_end_by_the_teacher_or_the_time() {
    let w = world();
    let spec = EpisodeSpec::demonstration(3, DEMONSTRATION_GOALS[0], 1, "script");
    // A teacher that never says it is done: 40 s at 30 Hz.
    let res = w
        .run_demonstration(&spec, &mut Scripted(|_| cmd(0.0, 0.0)))
        .expect("runs");
    assert_eq!(
        res.end,
        EpisodeEnd::Demonstration(DemonstrationEnd::MaxDuration)
    );
    assert_eq!(res.steps.len(), 1200);
    // A teacher that fails is answered with a zero command.
    struct Failing;
    impl Controller for Failing {
        fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
            if input.step_index == 20 {
                return Err(ControlError {
                    message: "boom".into(),
                });
            }
            Ok(ControlOutput::command(cmd(0.5, 0.0)))
        }
    }
    let res = w.run_demonstration(&spec, &mut Failing).expect("runs");
    assert_eq!(
        res.end,
        EpisodeEnd::Demonstration(DemonstrationEnd::TeacherFailed {
            message: "boom".into()
        })
    );
    assert_eq!(res.steps.len(), 21);
    assert_eq!(res.steps[20].a, [0.0, 0.0]);
    // A non-finite command too.
    let res = w
        .run_demonstration(&spec, &mut Scripted(|_| cmd(f64::NAN, 0.0)))
        .expect("runs");
    assert!(matches!(
        res.end,
        EpisodeEnd::Demonstration(DemonstrationEnd::TeacherFailed { .. })
    ));
    assert_eq!(res.steps.len(), 1);
    // Bad specs are errors; so is a spec of the other kind.
    let mut bad = spec.clone();
    bad.goal.x_m = f64::INFINITY;
    assert!(
        w.run_demonstration(&bad, &mut Scripted(|_| cmd(0.0, 0.0)))
            .is_err()
    );
    let mut bad = spec;
    bad.max_duration_s = -1.0;
    let e = w
        .run_demonstration(&bad, &mut Scripted(|_| cmd(0.0, 0.0)))
        .expect_err("bad duration");
    assert!(e.to_string().contains("max_duration_s"), "{e}");
    let exec = EpisodeSpec::execution(3, DEMONSTRATION_GOALS[0], 1);
    assert!(
        w.run_demonstration(&exec, &mut Scripted(|_| cmd(0.0, 0.0)))
            .is_err()
    );
}

#[test]
fn worlds_refuse_tasks_they_cannot_run() {
    let mut cfg = WorldConfig::positioning();
    cfg.task = "no-such-task".into();
    assert!(PositioningWorld::new(cfg).is_err());
    let mut cfg = WorldConfig::positioning();
    cfg.profile.track_width_m = 0.0;
    let e = PositioningWorld::new(cfg).expect_err("bad profile");
    assert!(e.to_string().contains("track_width_m"), "{e}");
    let mut cfg = WorldConfig::positioning();
    cfg.task = "positioning-with-action".into();
    let w = PositioningWorld::new(cfg).expect("5-D variant runs too");
    let res = w
        .run_demonstration(
            &EpisodeSpec::demonstration(0, DEMONSTRATION_GOALS[0], 0, "script").without_log(),
            &mut Scripted(|_| cmd(0.3, 0.1)),
        )
        .expect("runs");
    assert_eq!(res.steps[10].z.len(), 5);
}
