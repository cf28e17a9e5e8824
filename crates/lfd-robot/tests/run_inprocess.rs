//! `lfd-run`'s loop in process, on the simulated RMP plant behind an
//! in-memory bus on a virtual clock: a run is recorded and then re-simulated
//! from its log (the commands must come out bit for bit), a fitted bundle
//! reaches its goal, and the safety cases (silence, fault, stop request)
//! end or hold as they should, with the log complete.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lfd_control::{ControlConfig, ControlSetup, Predictor};
use lfd_log::execution::{POLICY_STEP_TOPIC, RUN_EVENT_TOPIC};
use lfd_log::{Direction, Goal, LogReader, LogRecord};
use lfd_rmp::{CanFrame, MotionCounts, RobotProfile};
use lfd_rmp_sim::PlantBus;
use lfd_rmp_sim::{NoiseConfig, PlantConfig, RmpPlant};
use lfd_robot::run::{BundleFile, RunConfig, RunEnd, RunSummary, load_bundle, replay};
use lfd_task::{Positioning, TaskContext};
use lfd_testkit::bundles;

const T0_NS: u64 = 1_700_000_000_000_000_000;
const S: u64 = 1_000_000_000;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfd-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn fixture_bundle() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bundles/positioning-small.lfdb")
}

fn plant(noise: f64, seed: u64) -> RmpPlant {
    RmpPlant::new(
        PlantConfig::new(RobotProfile::rmp200(), seed).with_noise(NoiseConfig::level(noise)),
    )
    .expect("plant")
}

fn goal(x_m: f64, y_m: f64, theta_rad: f64) -> Goal {
    Goal {
        x_m,
        y_m,
        theta_rad,
    }
}

/// Runs one episode of the bundle at `bundle_path` on `bus`; `predictor`
/// replaces the bundle's policy when given (the bundle is still attached).
fn run_on(
    bus: &mut PlantBus,
    bundle_path: &Path,
    g: Goal,
    config: ControlConfig,
    out: &Path,
    predictor: Option<Box<dyn Predictor>>,
) -> RunSummary {
    let task = Positioning::new();
    let profile = RobotProfile::rmp200();
    let (file, bundle): (BundleFile, _) =
        load_bundle(bundle_path, &task, &profile).expect("bundle loads");
    let spec = bundle.policy.action_spec().clone();
    let setup = ControlSetup::new(
        Box::new(task),
        TaskContext::goal_pose(g.x_m, g.y_m, g.theta_rad),
        profile,
        &spec,
        config,
    )
    .expect("setup");
    let cfg = RunConfig::new(out.to_path_buf(), 3, g);
    let flag = bus.stop_flag.clone();
    let stop = move || flag.get();
    let predictor: Box<dyn Predictor> =
        predictor.unwrap_or_else(|| Box::new(lfd_control::PolicyPredictor::new(bundle.policy, 0)));
    let summary = lfd_robot::run::run(bus, setup, predictor, &file, &cfg, &stop).expect("run");
    eprint!("{}", summary.text());
    summary
}

/// Everything a log holds, by channel.
#[derive(Default, Debug)]
struct Contents {
    rx: Vec<(u64, CanFrame)>,
    tx: Vec<(u64, CanFrame)>,
    status: usize,
    steps: Vec<serde_json::Value>,
    events: Vec<serde_json::Value>,
    episodes: Vec<lfd_log::EpisodeEvent>,
    attachments: Vec<(String, Vec<u8>)>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
}

fn read_log(path: &Path) -> Contents {
    let mut c = Contents::default();
    for rec in LogReader::open(path).expect("log opens") {
        match rec.expect("record decodes") {
            LogRecord::Can {
                dir: Direction::Rx,
                time_ns,
                frame,
                ..
            } => c.rx.push((time_ns, frame)),
            LogRecord::Can {
                dir: Direction::Tx,
                time_ns,
                frame,
                ..
            } => c.tx.push((time_ns, frame)),
            LogRecord::Status { .. } => c.status += 1,
            LogRecord::Json { channel, value, .. } if channel == POLICY_STEP_TOPIC => {
                c.steps.push(value)
            }
            LogRecord::Json { channel, value, .. } if channel == RUN_EVENT_TOPIC => {
                c.events.push(value)
            }
            LogRecord::Episode { ev, .. } => c.episodes.push(ev),
            // Derived from the records above (lfd-log's foxglove tests).
            LogRecord::Json { channel, .. } if lfd_log::foxglove::is_foxglove_topic(&channel) => {}
            LogRecord::Attachment { name, data, .. } => c.attachments.push((name, data)),
            LogRecord::Metadata { name, map } => {
                c.metadata.insert(name, map);
            }
            other => panic!("unexpected record {other:?}"),
        }
    }
    c
}

fn counts(f: &CanFrame) -> (i16, i16) {
    (
        i16::from_be_bytes([f.data[0], f.data[1]]),
        i16::from_be_bytes([f.data[2], f.data[3]]),
    )
}

/// Checks every command of a log against the limits: speeds within the
/// rmp200/positioning limits, changes within the acceleration limits over
/// the time between commands (plus one count of rounding), stops exempt.
fn assert_within_limits(tx: &[(u64, CanFrame)], steps: &[serde_json::Value]) {
    let p = RobotProfile::rmp200();
    assert_eq!(tx.len(), steps.len(), "one step record per command");
    let mut prev: Option<(f64, (i16, i16))> = None;
    for (step, (_, f)) in steps.iter().zip(tx) {
        assert_eq!(f.id, 0x413);
        let (vc, wc) = counts(f);
        let v = f64::from(vc) / p.velocity_command_counts_per_mps;
        let w = f64::from(wc) / p.turn_command_counts_per_radps;
        assert!(
            v.abs() <= 1.2 && w.abs() <= 1.5,
            "command {v} m/s {w} rad/s"
        );
        assert_eq!(step["velocity_counts"].as_i64(), Some(i64::from(vc)));
        assert_eq!(step["turn_counts"].as_i64(), Some(i64::from(wc)));
        let t = step["t_episode_s"].as_f64().expect("t");
        if let Some((t0, (pv, pw))) = prev
            && (vc, wc) != (0, 0)
        {
            let dt = (t - t0).min(2.0 / 30.0);
            let dv = f64::from(vc - pv).abs() / p.velocity_command_counts_per_mps;
            let dw = f64::from(wc - pw).abs() / p.turn_command_counts_per_radps;
            assert!(dv <= 1.0 * dt + 1e-9, "dv {dv} over {dt} s");
            assert!(dw <= 3.0 * dt + 1e-9, "dw {dw} over {dt} s");
        }
        prev = Some((t, (vc, wc)));
    }
}

fn assert_log_complete(c: &Contents, bundle_path: &Path, end: &str) {
    assert_eq!(c.episodes.len(), 2, "episode start and stop");
    assert_eq!(c.episodes[1].reason.as_deref(), Some(end));
    assert_eq!(c.episodes[0].task, "positioning");
    let bundle = std::fs::read(bundle_path).expect("bundle");
    assert_eq!(c.attachments.len(), 1);
    assert_eq!(
        c.attachments[0].1, bundle,
        "the bundle run is attached as is"
    );
    for name in ["lfd", "lfd.run", "lfd.interfaces", "run_summary"] {
        assert!(c.metadata.contains_key(name), "metadata {name}");
    }
    assert_eq!(c.metadata["lfd"]["kind"], "execution");
    assert_eq!(c.metadata["run_summary"]["end"], end);
    assert!(c.status > 0 && !c.rx.is_empty());
    assert_eq!(c.tx.len(), c.steps.len());
    let last = c.tx.last().expect("a command");
    assert_eq!(last.1.data, [0; 8], "the last command is a stop");
}

#[test]
fn a_recorded_run_replays_bit_for_bit() {
    let dir = temp_dir("replay");
    let log = dir.join("run.mcap");
    let mut bus = PlantBus::virtual_clock(plant(1.0, 11), "sim0", T0_NS);
    let cfg = ControlConfig {
        max_duration_ns: Some(4 * S),
        ..ControlConfig::default()
    };
    let summary = run_on(
        &mut bus,
        &fixture_bundle(),
        goal(2.2, 1.5, 0.8),
        cfg,
        &log,
        None,
    );
    let c = read_log(&log);
    assert!(summary.moving_frames > 30, "{summary:?}");
    assert_within_limits(&c.tx, &c.steps);
    assert_log_complete(&c, &fixture_bundle(), &summary.end_reason);
    // The commands the plant received are those logged.
    let sent: Vec<CanFrame> = bus.sent.iter().map(|s| s.frame).collect();
    let logged: Vec<CanFrame> = c.tx.iter().map(|t| t.1).collect();
    assert_eq!(sent, logged);
    // Steps carry the prediction.
    let driving: Vec<_> = c.steps.iter().filter(|s| s["mode"] == "drive").collect();
    assert!(!driving.is_empty());
    for s in &driving {
        assert!(s["support_distance"].as_f64().is_some_and(|d| d >= 0.0));
        assert!(s["predicting_point_id"].as_u64().is_some());
        assert_eq!(s["sub_policy"], "main");
        assert_eq!(s["critique_scale"].as_f64(), Some(1.0));
        assert_eq!(s["z"].as_array().map(Vec::len), Some(3));
    }

    let report = replay(&log).expect("replays");
    assert!(report.is_exact(), "{report:?}");
    assert_eq!(report.commands_compared, c.tx.len() as u64);
    assert_eq!(report.steps, c.steps.len() as u64);
    assert!(report.frames > 300, "{report:?}");
    assert_eq!(
        report.replayed_end.as_deref(),
        Some(summary.end_reason.as_str())
    );
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

/// A predictor that is not the attached bundle's policy: its log cannot
/// replay exactly, which shows the replay compares what it claims to.
#[derive(Debug)]
struct Spin;

impl Predictor for Spin {
    fn predict(&mut self, _z: &[f64]) -> Result<lfd_policy::Prediction, lfd_policy::Error> {
        Ok(lfd_policy::Prediction {
            action: vec![0.2, 0.9],
            support_distance: 0.0,
            nearest_point_id: 0,
            predicting_point_id: 0,
            predicting_sq_distance: 0.0,
            critique_scale: 1.0,
            sub_policy_index: None,
            selection_probability: None,
        })
    }
}

#[test]
fn replay_detects_commands_the_bundle_did_not_make() {
    let dir = temp_dir("replay-mismatch");
    let log = dir.join("run.mcap");
    let mut bus = PlantBus::virtual_clock(plant(0.0, 1), "sim0", T0_NS);
    let cfg = ControlConfig {
        max_duration_ns: Some(S),
        ..ControlConfig::default()
    };
    run_on(
        &mut bus,
        &fixture_bundle(),
        goal(2.2, 1.5, 0.8),
        cfg,
        &log,
        Some(Box::new(Spin)),
    );
    let report = replay(&log).expect("replays");
    assert!(!report.is_exact());
    let m = report.first_mismatch.expect("a mismatch");
    assert!(m.contains("drive"), "{m}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn a_fitted_bundle_reaches_its_goal_on_the_plant() {
    let dir = temp_dir("goal");
    let bundle = dir.join("demo.lfdb");
    std::fs::write(
        &bundle,
        bundles::bundle_bytes(&bundles::synthetic_positioning_policy(150, 5), "rmp200"),
    )
    .expect("write");
    for (i, &(x, y, th)) in [bundles::GOALS[0], bundles::GOALS[4], bundles::GOALS[6]]
        .iter()
        .enumerate()
    {
        let log = dir.join(format!("goal-{i}.mcap"));
        let mut bus = PlantBus::virtual_clock(plant(1.0, 20 + i as u64), "sim0", T0_NS);
        let cfg = ControlConfig {
            max_duration_ns: Some(20 * S),
            ..ControlConfig::default()
        };
        let summary = run_on(&mut bus, &bundle, goal(x, y, th), cfg, &log, None);
        assert_eq!(
            summary.end,
            RunEnd::Episode(lfd_control::EndReason::GoalReached)
        );
        assert_eq!(summary.success, Some(true));
        assert!(summary.goal_distance_m < 1.0, "{summary:?}");
        // The simulator's true pose agrees with the odometry's verdict.
        let truth = bus.plant.true_pose();
        let true_dist = (truth.x_m - x).hypot(truth.y_m - y);
        assert!(true_dist < 1.1, "true distance {true_dist}");
        let c = read_log(&log);
        assert_within_limits(&c.tx, &c.steps);
        assert_log_complete(&c, &bundle, "goal_reached");
        assert!(replay(&log).expect("replay").is_exact());
    }
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn status_silence_holds_the_robot_then_driving_resumes() {
    let dir = temp_dir("silence");
    let log = dir.join("run.mcap");
    let mut bus = PlantBus::virtual_clock(plant(0.0, 2), "sim0", T0_NS);
    bus.silence.push((1_500_000_000, 2_000_000_000));
    let cfg = ControlConfig {
        max_duration_ns: Some(3 * S),
        ..ControlConfig::default()
    };
    let summary = run_on(
        &mut bus,
        &fixture_bundle(),
        goal(20.0, 0.0, 0.0),
        cfg,
        &log,
        None,
    );
    let c = read_log(&log);
    let stale = c
        .events
        .iter()
        .position(|e| e["event"] == "inputs_stale" && e["reason"] == "status_silent")
        .expect("a silence event");
    assert!(
        c.events[stale..]
            .iter()
            .any(|e| e["event"] == "inputs_fresh")
    );
    // Every command from the first hold to the resumption is zero, and
    // there are many (the hold lasts about 0.4 s at 30 Hz).
    let first_hold = c
        .steps
        .iter()
        .position(|s| s["reason"] == "status_silent")
        .expect("held");
    let resumed = first_hold
        + c.steps[first_hold..]
            .iter()
            .position(|s| s["mode"] == "drive")
            .expect("drives again");
    assert!(
        resumed - first_hold >= 10,
        "{} held steps",
        resumed - first_hold
    );
    assert!(c.tx[first_hold..resumed].iter().all(|t| t.1.data == [0; 8]));
    assert!(c.tx[first_hold - 1].1.data != [0; 8], "it was moving");
    // The last cycle before the silence is older than 100 ms at the hold.
    let last_rx_before =
        c.rx.iter()
            .filter(|r| r.0 <= c.tx[first_hold].0)
            .map(|r| r.0)
            .max()
            .expect("frames");
    assert!(c.tx[first_hold].0 - last_rx_before > 100_000_000);
    assert!(summary.core.stale_events >= 1);
    assert!(replay(&log).expect("replay").is_exact());
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn a_fault_stops_at_once_and_for_good() {
    let dir = temp_dir("fault");
    let log = dir.join("run.mcap");
    let mut bus = PlantBus::virtual_clock(plant(0.0, 3), "sim0", T0_NS);
    bus.fault_at = Some((1_000_000_000, lfd_rmp::StatusWord1::MOTOR_FEEDBACK_FAULT));
    let cfg = ControlConfig {
        max_duration_ns: Some(5 * S),
        ..ControlConfig::default()
    };
    let summary = run_on(
        &mut bus,
        &fixture_bundle(),
        goal(20.0, 0.0, 0.0),
        cfg,
        &log,
        None,
    );
    assert_eq!(summary.end, RunEnd::Episode(lfd_control::EndReason::Fault));
    assert!(summary.end.is_safety_stop());
    let c = read_log(&log);
    assert_log_complete(&c, &fixture_bundle(), "fault");
    // The first fault frame's time; nothing but zero commands after it, and
    // the stop went out within 10 ms (not at the next period).
    let fault_ns = c
        .rx
        .iter()
        .find(|r| r.1.id == 0x680 && u16::from_be_bytes([r.1.data[2], r.1.data[3]]) & 0x2000 != 0)
        .map(|r| r.0)
        .expect("fault frame");
    let after: Vec<_> = c.tx.iter().filter(|t| t.0 > fault_ns).collect();
    assert!(!after.is_empty() && after.iter().all(|t| t.1.data == [0; 8]));
    assert!(
        after[0].0 - fault_ns <= 10_000_000,
        "stop {} ns after the fault",
        after[0].0 - fault_ns
    );
    assert!(c.events.iter().any(|e| e["event"] == "fault"));
    assert!(replay(&log).expect("replay").is_exact());
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn a_stop_request_sends_a_stop_and_finishes_the_log() {
    let dir = temp_dir("stop");
    let log = dir.join("run.mcap");
    let mut bus = PlantBus::virtual_clock(plant(0.0, 4), "sim0", T0_NS);
    bus.stop_at = Some(1_500_000_000);
    let summary = run_on(
        &mut bus,
        &fixture_bundle(),
        goal(20.0, 0.0, 0.0),
        ControlConfig::default(),
        &log,
        None,
    );
    assert_eq!(
        summary.end,
        RunEnd::Episode(lfd_control::EndReason::StopRequest)
    );
    assert!(!summary.end.is_safety_stop());
    assert!(log.exists() && !lfd_log::partial_path(&log).exists());
    let c = read_log(&log);
    assert_log_complete(&c, &fixture_bundle(), "stop_request");
    let last = c.steps.last().expect("steps");
    assert_eq!(last["trigger"], "stop_request");
    assert!(
        c.tx[c.tx.len() - 2].1.data != [0; 8],
        "it was moving until the stop"
    );
    // The plant got the stop: its active command is zero.
    assert_eq!(bus.plant.state().active_command, MotionCounts::default());
    assert!(replay(&log).expect("replay").is_exact());
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn bundles_for_another_task_or_robot_are_refused() {
    let dir = temp_dir("refuse");
    let other_robot = dir.join("rmp100.lfdb");
    std::fs::write(
        &other_robot,
        bundles::bundle_bytes(&bundles::synthetic_positioning_policy(20, 1), "rmp100"),
    )
    .expect("write");
    let e = load_bundle(&other_robot, &Positioning::new(), &RobotProfile::rmp200())
        .expect_err("other robot");
    let text = e.to_string();
    assert!(
        text.contains("rmp100") && text.contains("rmp200") && text.contains("rmp100.lfdb"),
        "{text}"
    );
    let e = load_bundle(
        &fixture_bundle(),
        &Positioning::with_current_action(),
        &RobotProfile::rmp200(),
    )
    .expect_err("other task");
    let text = e.to_string();
    assert!(
        text.contains("positioning-with-action") && text.contains("nothing was sent"),
        "{text}"
    );
    let mut bytes = std::fs::read(fixture_bundle()).expect("fixture");
    let n = bytes.len();
    bytes[n / 2] ^= 0x55;
    let damaged = dir.join("damaged.lfdb");
    std::fs::write(&damaged, &bytes).expect("write");
    let e =
        load_bundle(&damaged, &Positioning::new(), &RobotProfile::rmp200()).expect_err("damaged");
    assert!(e.to_string().contains("checksum"), "{e}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

fn schema(text: &str) -> serde_json::Value {
    serde_json::from_str(text).expect("schema parses")
}

/// Every `/policy/step` and `/run/event` of runs that drive, hold, resume
/// and stop for a fault validates against `schemas/`, and so does one
/// sample of each event kind; a record with a field too many or too few
/// does not.
#[test]
fn step_records_and_events_match_their_schemas() {
    use lfd_log::execution::{POLICY_STEP_SCHEMA_JSON, RUN_EVENT_SCHEMA_JSON};
    let steps_schema = schema(POLICY_STEP_SCHEMA_JSON);
    let events_schema = schema(RUN_EVENT_SCHEMA_JSON);
    // The embedded schemas are the files under schemas/.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../schemas");
    for (name, text) in [
        ("policy-step.schema.json", POLICY_STEP_SCHEMA_JSON),
        ("run-event.schema.json", RUN_EVENT_SCHEMA_JSON),
    ] {
        assert_eq!(
            std::fs::read_to_string(root.join(name)).expect("schema file"),
            text
        );
    }
    let dir = temp_dir("schemas");
    let log = dir.join("run.mcap");
    let mut bus = PlantBus::virtual_clock(plant(0.0, 8), "sim0", T0_NS);
    bus.silence.push((1_000_000_000, 1_300_000_000));
    bus.fault_at = Some((2_000_000_000, lfd_rmp::StatusWord1::SYSTEM_INTEGRITY_FAULT));
    run_on(
        &mut bus,
        &fixture_bundle(),
        goal(20.0, 0.0, 0.0),
        ControlConfig::default(),
        &log,
        None,
    );
    let c = read_log(&log);
    let modes: std::collections::BTreeSet<String> = c
        .steps
        .iter()
        .map(|s| s["mode"].as_str().unwrap_or("").to_string())
        .collect();
    assert_eq!(modes.len(), 3, "drive, hold and stop steps: {modes:?}");
    for s in &c.steps {
        let e = lfd_testkit::errors(&steps_schema, s);
        assert!(e.is_empty(), "{e:?}");
    }
    let mut samples = c.events.clone();
    for ev in [
        lfd_control::CoreEvent::DeadlineOverrun {
            compute_ns: 20_000_000,
            deadline_ns: 16_666_666,
            consecutive: 2,
        },
        lfd_control::CoreEvent::InputsStale {
            reason: lfd_control::HoldReason::DroppedCycles,
            last_status_ns: None,
            dropped_cycles: 7,
        },
        lfd_control::CoreEvent::EpisodeEnded {
            reason: lfd_control::EndReason::NoStatus,
            step: 90,
            pose: None,
        },
    ] {
        samples.push(serde_json::to_value(&ev).expect("json"));
    }
    let kinds: std::collections::BTreeSet<String> = samples
        .iter()
        .map(|e| e["event"].as_str().unwrap_or("").to_string())
        .collect();
    assert_eq!(kinds.len(), 5, "every event kind: {kinds:?}");
    for e in &samples {
        let errs = lfd_testkit::errors(&events_schema, e);
        assert!(errs.is_empty(), "{errs:?}");
    }
    // The validator rejects what it should.
    let mut extra = c.steps[0].clone();
    extra["bogus"] = serde_json::json!(1);
    assert!(!lfd_testkit::errors(&steps_schema, &extra).is_empty());
    let mut missing = c.steps[0].clone();
    missing.as_object_mut().expect("object").remove("z");
    assert!(!lfd_testkit::errors(&steps_schema, &missing).is_empty());
    let mut bad = samples[0].clone();
    bad["event"] = serde_json::json!("explosion");
    assert!(!lfd_testkit::errors(&events_schema, &bad).is_empty());
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
