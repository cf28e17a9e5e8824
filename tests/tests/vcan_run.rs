//! The vcan suite for `lfd-run`: the runtime against the simulated RMP
//! (`lfd-rmp-sim`) on a real SocketCAN interface. Each safety case (status
//! silence, a fault bit, SIGTERM, a non-finite observation, prediction
//! deadline overruns, a bundle for another task or robot), and a positioning
//! goal reached by a bundle fitted from synthetic demonstrations of a
//! programmed teacher.
//!
//! `#[ignore]`d for a plain `cargo test`: run through
//! `tests/vcan/cargo-test.sh ... --test vcan_run -- --ignored --test-threads=1`
//! after building the release binaries. Besides `lfd-run`'s own log, a
//! listener socket in this process records what actually went over the bus,
//! so "no frame sent" and "nothing moved after the fault" are checked
//! independently of the runtime's account. Assertions are on outcomes, not
//! timing: the VM runs several times slower than a robot's computer.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use lfd_log::{Direction, LogReader, LogRecord};
use lfd_policy::synthetic::positioning_demonstrations;
use lfd_policy::{
    BundleInfo, KernelScales, LwrPolicy, Policy, Selector, SubPolicy, SubPolicyRole, SupportReport,
    default_bandwidth_grid, loocv,
};
use lfd_rmp::{CanFrame, MotionCommand, RobotProfile, encode_motion};
use lfd_system_tests::{
    read_json, run_ok, run_status, scratch, signal, spawn, start_recorder, vcan0, wait_timeout,
};
use lfd_task::Positioning;

/// Goals of the synthetic demonstrations (x m, y m, theta rad), each from
/// the origin facing +x.
const GOALS: [(f64, f64, f64); 8] = [
    (2.0, 0.5, 0.3),
    (2.5, -1.0, -0.6),
    (1.5, 1.5, 1.2),
    (3.0, 0.0, 0.0),
    (2.0, -2.0, -1.2),
    (1.0, -1.5, -1.5),
    (3.0, 1.5, 0.5),
    (2.5, 2.5, 1.0),
];

/// A goal far outside the demonstrations: the policy keeps driving (LWR
/// falls back on the nearest demonstrated action), so the episode lasts
/// until the test ends it.
const FAR_GOAL: &str = "12.0,0.5,0.0";

/// Fits an LWR policy (LOOCV bandwidth) on the programmed go-to-goal
/// teacher's demonstrations of `GOALS` through `task`'s observation
/// function, and writes it as a bundle for `robot_profile`.
fn write_bundle(path: &Path, task: &Positioning, robot_profile: &str) {
    let demos = positioning_demonstrations(task, &GOALS, 150, 5).expect("demonstrations");
    let scales = KernelScales::from_datasets(&[&demos]).expect("scales");
    let support = SupportReport::compute(&demos, &scales)
        .expect("support")
        .stats;
    let cv = loocv(&demos, &scales, &default_bandwidth_grid(&support)).expect("loocv");
    let lwr = LwrPolicy::fit_with_scales(demos, scales, cv.best_bandwidth).expect("fit");
    let policy = Policy::new(
        task,
        vec![SubPolicy::lwr("demo", SubPolicyRole::Single, lwr)],
        Selector::Single,
    )
    .expect("policy");
    let bytes = policy
        .to_bundle_bytes(&BundleInfo {
            software_version: "vcan_run".into(),
            robot_profile: Some(robot_profile.into()),
            provenance: Vec::new(),
            dwl_history: Vec::new(),
        })
        .expect("bundle");
    std::fs::write(path, bytes).expect("write bundle");
}

fn positioning_bundle(dir: &Path) -> PathBuf {
    let p = dir.join("positioning.lfdb");
    write_bundle(&p, &Positioning::new(), "rmp200");
    p
}

/// Every frame seen on an interface by a socket of this process.
struct Listener {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Vec<(u64, CanFrame)>>,
}

impl Listener {
    fn start(iface: &str) -> Self {
        let mut sock = lfd_can::CanSocket::open(iface).expect("listener socket");
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let mut frames = Vec::new();
            while !flag.load(Ordering::Relaxed) {
                if let Ok(Some(rx)) = sock.recv(Some(Duration::from_millis(20))) {
                    frames.push((rx.time_ns, rx.frame));
                }
            }
            // Drain what is queued.
            while let Ok(Some(rx)) = sock.recv_nonblocking() {
                frames.push((rx.time_ns, rx.frame));
            }
            frames
        });
        Self { stop, handle }
    }

    fn finish(self) -> Vec<(u64, CanFrame)> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().expect("listener thread")
    }
}

fn is_zero_command(f: &CanFrame) -> bool {
    f.id == 0x413 && f.data == [0; 8]
}

fn counts(f: &CanFrame) -> (i16, i16) {
    (
        i16::from_be_bytes([f.data[0], f.data[1]]),
        i16::from_be_bytes([f.data[2], f.data[3]]),
    )
}

/// Everything an execution log holds that these tests look at.
#[derive(Default, Debug)]
struct RunLog {
    rx: Vec<(u64, CanFrame)>,
    tx: Vec<(u64, CanFrame)>,
    /// Position of each `rx` and `tx` entry in the log's record order (the
    /// order the runtime processed and sent them in).
    rx_pos: Vec<usize>,
    tx_pos: Vec<usize>,
    status: usize,
    steps: Vec<(u64, serde_json::Value)>,
    events: Vec<(u64, serde_json::Value)>,
    episodes: Vec<lfd_log::EpisodeEvent>,
    attachments: Vec<Vec<u8>>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
}

fn read_run_log(path: &Path) -> RunLog {
    let mut c = RunLog::default();
    let reader = LogReader::open(path).unwrap_or_else(|e| panic!("open {}: {e}", path.display()));
    for (pos, rec) in reader.enumerate() {
        match rec.unwrap_or_else(|e| panic!("read {}: {e}", path.display())) {
            LogRecord::Can {
                dir: Direction::Rx,
                time_ns,
                frame,
                ..
            } => {
                c.rx.push((time_ns, frame));
                c.rx_pos.push(pos);
            }
            LogRecord::Can {
                dir: Direction::Tx,
                time_ns,
                frame,
                ..
            } => {
                c.tx.push((time_ns, frame));
                c.tx_pos.push(pos);
            }
            LogRecord::Status { .. } => c.status += 1,
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } => match channel.as_str() {
                "/policy/step" => c.steps.push((time_ns, value)),
                "/run/event" => c.events.push((time_ns, value)),
                // Derived from the records above (lfd-log's foxglove tests).
                other if lfd_log::foxglove::is_foxglove_topic(other) => {}
                other => panic!("unexpected channel {other}"),
            },
            LogRecord::Episode { ev, .. } => c.episodes.push(ev),
            LogRecord::Attachment { data, .. } => c.attachments.push(data),
            LogRecord::Metadata { name, map } => {
                c.metadata.insert(name, map);
            }
            LogRecord::Teleop { .. } => panic!("lfd-run writes no teleop commands"),
        }
    }
    c
}

/// The log is whole: finished, episode start and stop with `end`, bundle
/// attached as it is, one step record per command, the metadata a replay
/// needs, a stop command last; and every command within the limits.
fn assert_complete_and_within_limits(log: &Path, bundle: &Path, end: &str) -> RunLog {
    assert!(log.exists(), "{} finished", log.display());
    assert!(!lfd_log::partial_path(log).exists(), "no partial left");
    let c = read_run_log(log);
    assert_eq!(c.episodes.len(), 2, "episode start and stop");
    assert_eq!(c.episodes[1].reason.as_deref(), Some(end));
    assert_eq!(c.attachments, vec![std::fs::read(bundle).expect("bundle")]);
    for name in ["lfd", "lfd.run", "lfd.interfaces", "run_summary"] {
        assert!(c.metadata.contains_key(name), "metadata {name}");
    }
    assert!(c.status > 0 && !c.rx.is_empty(), "status logged");
    assert_eq!(c.tx.len(), c.steps.len(), "one /policy/step per command");
    assert!(
        is_zero_command(&c.tx.last().expect("commands").1),
        "stop last"
    );
    let p = RobotProfile::rmp200();
    let mut prev: Option<(f64, (i16, i16))> = None;
    for ((_, step), (_, f)) in c.steps.iter().zip(&c.tx) {
        assert_eq!(f.id, 0x413);
        let (vc, wc) = counts(f);
        assert_eq!(step["velocity_counts"].as_i64(), Some(i64::from(vc)));
        assert_eq!(step["turn_counts"].as_i64(), Some(i64::from(wc)));
        let v = f64::from(vc) / p.velocity_command_counts_per_mps;
        let w = f64::from(wc) / p.turn_command_counts_per_radps;
        assert!(v.abs() <= 1.2 && w.abs() <= 1.5, "{v} m/s, {w} rad/s");
        let t = step["t_episode_s"].as_f64().expect("t_episode_s");
        if let Some((t0, (pv, pw))) = prev
            && (vc, wc) != (0, 0)
        {
            // A base that heard no command for its timeout has stopped by
            // itself: the step after such a gap starts from rest.
            let (pv, pw) = if t - t0 > p.command_timeout_s {
                (0, 0)
            } else {
                (pv, pw)
            };
            let dt = (t - t0).min(2.0 / 30.0);
            let dv = f64::from(vc - pv).abs() / p.velocity_command_counts_per_mps;
            let dw = f64::from(wc - pw).abs() / p.turn_command_counts_per_radps;
            assert!(
                dv <= dt + 1e-9 && dw <= 3.0 * dt + 1e-9,
                "{dv} m/s, {dw} rad/s in {dt} s"
            );
        }
        prev = Some((t, (vc, wc)));
    }
    c
}

/// Starts the simulator on vcan0 and gives it a moment.
fn start_sim(dir: &Path, extra: &[&str]) -> Child {
    let truth = dir.join("truth.json");
    let iface = vcan0();
    let mut args = vec![
        "--iface",
        iface.as_str(),
        "--seed",
        "3",
        "--truth-out",
        truth.to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    let sim = spawn(dir, "lfd-rmp-sim", &args).expect("start simulator");
    std::thread::sleep(Duration::from_millis(500));
    sim
}

fn stop_sim(mut sim: Child) {
    signal(&sim, libc::SIGTERM);
    let st = wait_timeout(&mut sim, "lfd-rmp-sim", Duration::from_secs(60)).expect("sim ends");
    assert!(st.success(), "simulator failed");
}

fn run_args<'a>(bundle: &'a str, out: &'a str, goal: &'a str, summary: &'a str) -> Vec<&'a str> {
    vec![
        "--bundle",
        bundle,
        "--task",
        "positioning",
        "--goal",
        goal,
        "--out",
        out,
        "--summary-out",
        summary,
        "--quiet",
    ]
}

fn start_run(dir: &Path, args: &[&str]) -> Child {
    let iface = vcan0();
    let mut all = vec!["--iface", iface.as_str()];
    all.extend_from_slice(args);
    spawn(dir, "lfd-run", &all).expect("start lfd-run")
}

/// Waits until the runtime has started (its partial log appears), then
/// gives the policy two seconds to drive.
fn wait_for_motion(log_dir: &Path, timeout: Duration) {
    let start = Instant::now();
    while start.elapsed() < timeout {
        let partial = std::fs::read_dir(log_dir)
            .expect("dir")
            .filter_map(Result::ok)
            .any(|e| e.file_name().to_string_lossy().ends_with(".mcap.partial"));
        if partial {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
}

fn exit_code(child: &mut Child, what: &str, timeout: Duration) -> i32 {
    wait_timeout(child, what, timeout)
        .expect("exits")
        .code()
        .unwrap_or(-1)
}

fn paths(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join("run.mcap"), dir.join("summary.json"))
}

/// A small study: two simulated demonstrations, then two practice runs
/// whose feedback teacher's corrections go through `lfd apply` (the
/// operator sets as shipped) and `lfd fit` (leave-one-episode-out LOOCV).
const STUDY: &str = r#"
version = 1
name = "vcan-study"
out_dir = "out"
threads = 2

[world]
profile = "rmp200"
noise_level = 1.0

[[stage]]
name = "demos"
kind = "demonstrate"
goals = [[2.0, 0.5, 0.4], [1.5, -1.0, -0.5], [2.4, 0.1, 0.3]]
seed = 1

[[stage]]
name = "steps"
kind = "convert"
inputs = ["demos"]

[[stage]]
name = "base"
kind = "train"
inputs = ["steps"]

[[stage]]
name = "fb"
kind = "practice"
inputs = ["base"]
improvement = "feedback"
runs = 3
practice_seed = 7
first_episode = 100
"#;

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn a_bundle_from_the_pipelines_fit_and_corrections_reaches_its_goal() {
    let dir = scratch("run-study");
    let file = dir.join("study.toml");
    std::fs::write(&file, STUDY).expect("study file");
    let out = run_ok("lfd", &["pipeline", "run", file.to_str().expect("utf-8")]).expect("study");
    let bundle = out
        .lines()
        .find_map(|l| l.strip_prefix("bundle (fb): "))
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("no fb bundle in: {out}"));
    let bundle = if bundle.is_absolute() {
        bundle
    } else {
        dir.join(bundle)
    };
    // The bundle is what the new fit makes: episode LOOCV, and feedback
    // applied with the shipped (limits-constrained) operator set.
    let fit = read_json(&bundle.with_file_name("fit.json")).expect("fit report");
    assert_eq!(fit["loocv_unit"], "episode", "{fit}");
    let history = read_json(&dir.join("out/fb/history.json")).expect("practice history");
    let annotations = history["runs"]
        .as_array()
        .and_then(|r| r.last())
        .and_then(|r| r["annotations"].as_u64())
        .unwrap_or(0);
    assert!(annotations > 0, "the teacher corrected nothing: {history}");
    let (log, summary) = paths(&dir);
    let sim = start_sim(&dir, &[]);
    let goal = "2.0,0.5,0.4";
    let mut args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        goal,
        summary.to_str().expect("utf-8 path"),
    );
    args.extend(["--max-duration-s", "40", "--end-on", "success"]);
    let mut run = start_run(&dir, &args);
    let code = exit_code(&mut run, "lfd-run", Duration::from_secs(120));
    stop_sim(sim);
    assert_eq!(code, 0, "lfd-run exit: see {}", dir.display());
    let s = read_json(&summary).expect("summary");
    assert_eq!(s["end_reason"], "goal_reached", "{s}");
    assert_eq!(s["success"], true, "{s}");
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn a_fitted_bundle_reaches_its_positioning_goal() {
    let dir = scratch("run-goal");
    let bundle = positioning_bundle(&dir);
    let (log, summary) = paths(&dir);
    let sim = start_sim(&dir, &[]);
    let listener = Listener::start(&vcan0());
    let (x, y, th) = GOALS[0];
    let goal = format!("{x},{y},{th}");
    let mut args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        &goal,
        summary.to_str().expect("utf-8 path"),
    );
    // On success: the synthetic teacher's demonstrations end mid-approach
    // with +-0.02 noise on every command, so this policy never comes to
    // rest and `--end-on rest` (the default) would run to the maximum
    // duration. The loop test below runs at rest, on demonstrations that
    // stop.
    args.extend(["--max-duration-s", "40", "--end-on", "success"]);
    let mut run = start_run(&dir, &args);
    let code = exit_code(&mut run, "lfd-run", Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(300));
    let seen = listener.finish();
    stop_sim(sim);
    assert_eq!(code, 0, "lfd-run exit: see {}", dir.display());
    let s = read_json(&summary).expect("summary");
    assert_eq!(s["end_reason"], "goal_reached", "{s}");
    assert_eq!(s["success"], true);
    assert!(
        s["goal_distance_m"].as_f64().is_some_and(|d| d < 1.0),
        "{s}"
    );
    let c = assert_complete_and_within_limits(&log, &bundle, "goal_reached");
    assert!(c.steps.iter().any(|(_, st)| st["mode"] == "drive"));
    // The simulator's true pose agrees (the default noise makes odometry
    // drift a little).
    let truth = read_json(&dir.join("truth.json")).expect("truth");
    let (tx, ty) = (
        truth["final_pose"]["x_m"].as_f64().expect("x"),
        truth["final_pose"]["y_m"].as_f64().expect("y"),
    );
    let true_dist = (tx - x).hypot(ty - y);
    assert!(true_dist < 1.2, "true distance to the goal {true_dist} m");
    // What went over the bus is what the log says was sent.
    let on_bus: Vec<CanFrame> = seen.iter().map(|s| s.1).filter(|f| f.id == 0x413).collect();
    let logged: Vec<CanFrame> = c.tx.iter().map(|t| t.1).collect();
    assert_eq!(on_bus, logged, "0x413 on the bus vs /can/tx");
    // The run replays bit for bit from its log.
    let report = lfd_robot::run::replay(&log).expect("replay");
    assert!(report.is_exact(), "{report:?}");
    eprintln!(
        "goal: reached in {:.1} s, {} commands, odometry {:.2} m / truth {true_dist:.2} m from the goal; replay compared {} outputs",
        s["duration_s"].as_f64().unwrap_or(0.0),
        c.tx.len(),
        s["goal_distance_m"].as_f64().unwrap_or(0.0),
        report.outputs_compared
    );
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn status_silence_holds_with_zero_commands_and_an_event() {
    let dir = scratch("run-silence");
    let bundle = positioning_bundle(&dir);
    let (log, summary) = paths(&dir);
    let sim = start_sim(&dir, &[]);
    let listener = Listener::start(&vcan0());
    let mut args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        FAR_GOAL,
        summary.to_str().expect("utf-8 path"),
    );
    args.extend(["--max-duration-s", "120"]);
    let mut run = start_run(&dir, &args);
    wait_for_motion(&dir, Duration::from_secs(30));
    // The robot's status stops: the simulator is frozen for 1.5 s.
    signal(&sim, libc::SIGSTOP);
    let stopped_ns = lfd_can::now_realtime_ns();
    std::thread::sleep(Duration::from_millis(1500));
    let resumed_ns = lfd_can::now_realtime_ns();
    signal(&sim, libc::SIGCONT);
    std::thread::sleep(Duration::from_secs(2));
    signal(&run, libc::SIGTERM);
    let code = exit_code(&mut run, "lfd-run", Duration::from_secs(60));
    let seen = listener.finish();
    stop_sim(sim);
    assert_eq!(code, 0, "stopped by SIGTERM: see {}", dir.display());
    let c = assert_complete_and_within_limits(&log, &bundle, "stop_request");
    // The runtime saw the silence: an event, then only zero commands until
    // status was steady again, then it drove again.
    let (stale_ns, stale) = c
        .events
        .iter()
        .find(|(_, e)| e["event"] == "inputs_stale" && e["reason"] == "status_silent")
        .expect("a status_silent event");
    assert!(stale["last_status_ns"].as_u64().is_some());
    let fresh_ns = c
        .events
        .iter()
        .find(|(t, e)| e["event"] == "inputs_fresh" && t > stale_ns)
        .map(|(t, _)| *t)
        .expect("inputs fresh again");
    let held: Vec<_> = c
        .steps
        .iter()
        .zip(&c.tx)
        .filter(|((t, _), _)| t >= stale_ns && *t < fresh_ns)
        .collect();
    assert!(held.len() >= 5, "{} held commands", held.len());
    assert!(
        held.iter()
            .all(|((_, st), (_, f))| st["mode"] == "hold" && is_zero_command(f))
    );
    assert!(
        c.steps
            .iter()
            .any(|(t, st)| *t > fresh_ns && st["mode"] == "drive")
    );
    assert!(
        c.steps
            .iter()
            .any(|(t, st)| t < stale_ns && st["mode"] == "drive")
    );
    // On the bus: from 300 ms into the freeze until it ended, every 0x413 is
    // zero, and the runtime kept sending them.
    let during: Vec<&CanFrame> = seen
        .iter()
        .filter(|(t, f)| f.id == 0x413 && *t > stopped_ns + 300_000_000 && *t < resumed_ns)
        .map(|(_, f)| f)
        .collect();
    assert!(
        !during.is_empty(),
        "commands kept coming during the silence"
    );
    assert!(
        during.iter().all(|f| is_zero_command(f)),
        "motion during the silence"
    );
    eprintln!(
        "silence: {} zero commands held over {:.2} s; {} on the bus during the freeze",
        held.len(),
        (fresh_ns - stale_ns) as f64 / 1e9,
        during.len()
    );
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn a_fault_bit_stops_the_robot_and_nothing_moves_afterwards() {
    let dir = scratch("run-fault");
    let bundle = positioning_bundle(&dir);
    let (log, summary) = paths(&dir);
    let sim = start_sim(&dir, &["--fault-at-s", "4", "--fault-bits", "0x2000"]);
    let listener = Listener::start(&vcan0());
    let mut args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        FAR_GOAL,
        summary.to_str().expect("utf-8 path"),
    );
    args.extend(["--max-duration-s", "120"]);
    let mut run = start_run(&dir, &args);
    let code = exit_code(&mut run, "lfd-run", Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(500));
    let seen = listener.finish();
    stop_sim(sim);
    assert_eq!(code, 3, "a safety stop exits 3: see {}", dir.display());
    let s = read_json(&summary).expect("summary");
    assert_eq!(s["end_reason"], "fault");
    let c = assert_complete_and_within_limits(&log, &bundle, "fault");
    assert!(c.events.iter().any(|(_, e)| e["event"] == "fault"
        && e["status_word_1"].as_u64().is_some_and(|w| w & 0x2000 != 0)));
    let has_fault =
        |f: &CanFrame| f.id == 0x680 && u16::from_be_bytes([f.data[2], f.data[3]]) & 0x2000 != 0;
    // In the runtime's log, in the order it processed frames and sent
    // commands: moving before it read the first fault frame, zero after.
    let first =
        c.rx.iter()
            .position(|r| has_fault(&r.1))
            .expect("fault frame");
    let fault_pos = c.rx_pos[first];
    let before_after = |after: bool| {
        c.tx.iter()
            .zip(&c.tx_pos)
            .filter(move |(_, p)| (**p > fault_pos) == after)
            .map(|(t, _)| t.1)
    };
    assert!(
        before_after(false).any(|f| !is_zero_command(&f)),
        "it drove"
    );
    assert!(before_after(true).count() >= 1, "a stop after the fault");
    assert!(
        before_after(true).all(|f| is_zero_command(&f)),
        "motion after the fault"
    );
    // On the bus, independently: after the first fault frame, at most the
    // one command whose step was being computed when the frame arrived may
    // still move; then only zero.
    let bus_fault = seen
        .iter()
        .position(|(_, f)| has_fault(f))
        .expect("fault on the bus");
    let after: Vec<&CanFrame> = seen[bus_fault..]
        .iter()
        .map(|(_, f)| f)
        .filter(|f| f.id == 0x413)
        .collect();
    let first_zero = after
        .iter()
        .position(|f| is_zero_command(f))
        .expect("a stop");
    assert!(
        first_zero <= 1,
        "{first_zero} moving commands after the fault"
    );
    assert!(
        after[first_zero..].iter().all(|f| is_zero_command(f)),
        "motion after the stop"
    );
    assert!(
        seen[..bus_fault]
            .iter()
            .any(|(_, f)| f.id == 0x413 && !is_zero_command(f))
    );
    eprintln!(
        "fault: {} commands in flight after the fault frame, then {} zero commands",
        first_zero,
        after.len() - first_zero
    );
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn sigterm_sends_a_stop_command_then_finishes_the_log() {
    let dir = scratch("run-sigterm");
    let bundle = positioning_bundle(&dir);
    let (log, summary) = paths(&dir);
    let sim = start_sim(&dir, &[]);
    let listener = Listener::start(&vcan0());
    let args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        FAR_GOAL,
        summary.to_str().expect("utf-8 path"),
    );
    let mut run = start_run(&dir, &args);
    wait_for_motion(&dir, Duration::from_secs(30));
    signal(&run, libc::SIGTERM);
    let code = exit_code(&mut run, "lfd-run", Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(300));
    let seen = listener.finish();
    stop_sim(sim);
    assert_eq!(code, 0, "see {}", dir.display());
    let c = assert_complete_and_within_limits(&log, &bundle, "stop_request");
    let (_, last) = c.steps.last().expect("steps");
    assert_eq!(last["trigger"], "stop_request");
    assert_eq!(last["mode"], "stop");
    let commands: Vec<&CanFrame> = seen
        .iter()
        .map(|s| &s.1)
        .filter(|f| f.id == 0x413)
        .collect();
    assert!(commands.iter().any(|f| !is_zero_command(f)), "it drove");
    assert!(
        is_zero_command(commands.last().expect("commands")),
        "the last word is stop"
    );
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn bundles_for_another_task_or_robot_are_refused_before_anything_is_sent() {
    let dir = scratch("run-refuse");
    let other_task = dir.join("with-action.lfdb");
    write_bundle(&other_task, &Positioning::with_current_action(), "rmp200");
    let other_robot = dir.join("rmp100.lfdb");
    write_bundle(&other_robot, &Positioning::new(), "rmp100");
    let listener = Listener::start(&vcan0());
    let iface = vcan0();
    for (bundle, must_say) in [
        (&other_task, ["positioning-with-action", "`positioning`"]),
        (&other_robot, ["rmp100", "rmp200"]),
    ] {
        let log = dir.join("never.mcap");
        let (code, _, stderr) = run_status(
            "lfd-run",
            &[
                "--iface",
                &iface,
                "--bundle",
                bundle.to_str().expect("utf-8 path"),
                "--task",
                "positioning",
                "--goal",
                "2,0.5,0",
                "--out",
                log.to_str().expect("utf-8 path"),
            ],
        )
        .expect("lfd-run runs");
        assert_eq!(code, 1, "{stderr}");
        for word in must_say {
            assert!(stderr.contains(word), "`{word}` not in: {stderr}");
        }
        assert!(
            stderr.contains("refused") && stderr.contains("nothing was sent"),
            "{stderr}"
        );
        assert!(
            !log.exists() && !lfd_log::partial_path(&log).exists(),
            "no log"
        );
    }
    std::thread::sleep(Duration::from_millis(500));
    let seen = listener.finish();
    assert_eq!(listener_commands(&seen), 0, "frames sent: {seen:?}");
}

fn listener_commands(seen: &[(u64, CanFrame)]) -> usize {
    seen.iter().filter(|(_, f)| f.id == 0x413).count()
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn a_non_finite_observation_stops() {
    let dir = scratch("run-nonfinite");
    let bundle = positioning_bundle(&dir);
    let (log, summary) = paths(&dir);
    // A miscalibrated profile (same robot, yaw scale absurdly small): the
    // first yaw step the robot reports overflows the heading to infinity.
    let profile = dir.join("broken.toml");
    std::fs::write(&profile, "name = \"rmp200\"\nyaw_counts_per_rev = 1e-308\n").expect("profile");
    let sim = start_sim(&dir, &[]);
    let (x, y, th) = GOALS[0];
    let goal = format!("{x},{y},{th}");
    let mut args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        &goal,
        summary.to_str().expect("utf-8 path"),
    );
    args.extend([
        "--profile",
        profile.to_str().expect("utf-8 path"),
        "--max-duration-s",
        "60",
    ]);
    let mut run = start_run(&dir, &args);
    let code = exit_code(&mut run, "lfd-run", Duration::from_secs(120));
    stop_sim(sim);
    assert_eq!(code, 3, "see {}", dir.display());
    let c = read_run_log(&log);
    assert_eq!(
        c.episodes[1].reason.as_deref(),
        Some("non_finite_observation")
    );
    let stop = c
        .steps
        .iter()
        .position(|(_, s)| s["reason"] == "non_finite_observation")
        .expect("stop step");
    assert!(
        c.steps[stop].1["detail"]
            .as_str()
            .is_some_and(|d| d.contains("not finite"))
    );
    assert!(c.tx[stop..].iter().all(|(_, f)| is_zero_command(f)));
    assert!(
        c.tx[..stop].iter().any(|(_, f)| !is_zero_command(f)),
        "it had started to turn"
    );
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn prediction_deadline_overruns_stop_after_three() {
    let dir = scratch("run-deadline");
    let bundle = positioning_bundle(&dir);
    let (log, summary) = paths(&dir);
    let sim = start_sim(&dir, &[]);
    // A deadline of 1 ns: every prediction overruns it.
    let mut args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        FAR_GOAL,
        summary.to_str().expect("utf-8 path"),
    );
    args.extend(["--deadline-ms", "0.000001", "--max-duration-s", "60"]);
    let mut run = start_run(&dir, &args);
    let code = exit_code(&mut run, "lfd-run", Duration::from_secs(120));
    stop_sim(sim);
    assert_eq!(code, 3, "see {}", dir.display());
    let c = assert_complete_and_within_limits(&log, &bundle, "deadline_overrun");
    let overruns: Vec<u64> = c
        .events
        .iter()
        .filter(|(_, e)| e["event"] == "deadline_overrun")
        .map(|(_, e)| e["consecutive"].as_u64().expect("consecutive"))
        .collect();
    assert_eq!(overruns, vec![1, 2, 3]);
    let driven = c.steps.iter().filter(|(_, s)| s["mode"] == "drive").count();
    assert_eq!(
        driven, 3,
        "three late steps drove (late, not wrong), then the stop"
    );
}

/// A scripted demonstration: drive at `v_mps`, `omega_radps` for `drive_s`,
/// then stop.
#[derive(Debug, Clone, Copy)]
struct Demo {
    v_mps: f64,
    omega_radps: f64,
    drive_s: f64,
}

const DEMOS: [Demo; 6] = [
    Demo {
        v_mps: 0.5,
        omega_radps: 0.0,
        drive_s: 4.0,
    },
    Demo {
        v_mps: 0.5,
        omega_radps: 0.25,
        drive_s: 4.0,
    },
    Demo {
        v_mps: 0.5,
        omega_radps: -0.25,
        drive_s: 4.0,
    },
    Demo {
        v_mps: 0.5,
        omega_radps: 0.45,
        drive_s: 3.5,
    },
    Demo {
        v_mps: 0.5,
        omega_radps: -0.45,
        drive_s: 3.5,
    },
    Demo {
        v_mps: 0.6,
        omega_radps: 0.12,
        drive_s: 4.5,
    },
];

impl Demo {
    fn script(&self) -> String {
        format!(
            "# scripted demonstration\n0.0 set {} {}\n{} set 0 0\n{} end\n",
            self.v_mps,
            self.omega_radps,
            self.drive_s,
            self.drive_s + 1.0
        )
    }

    /// Where the script leaves the robot (its goal), from the simulated
    /// plant commanded at 30 Hz without noise: the pose in the frame of the
    /// start pose.
    fn end_pose(&self) -> (f64, f64, f64) {
        let profile = RobotProfile::rmp200();
        let mut plant = lfd_rmp_sim::RmpPlant::new(
            lfd_rmp_sim::PlantConfig::new(profile.clone(), 0)
                .with_noise(lfd_rmp_sim::NoiseConfig::OFF),
        )
        .expect("plant");
        let steps = ((self.drive_s + 3.0) * 100.0) as usize;
        for k in 0..steps {
            let t_s = k as f64 * 0.01;
            if k % 3 == 0 {
                let cmd = if t_s < self.drive_s {
                    MotionCommand {
                        velocity_mps: self.v_mps,
                        turn_radps: self.omega_radps,
                    }
                } else {
                    MotionCommand::default()
                };
                plant.handle_frame(&encode_motion(cmd, &profile));
            }
            plant.step(0.01);
        }
        let p = plant.true_pose();
        (p.x_m, p.y_m, p.theta_rad)
    }
}

/// The programmed teacher's credit: every run of at least five consecutive
/// steps the policy drove (holds, whose zero commands are the runtime's, not
/// the policy's, are left out), as time segments of the execution. A
/// converted step holds the command of the step before it, so each segment
/// starts one control period after the run's first step.
fn credit_items(run: &RunLog) -> String {
    let mut items = String::new();
    let mut start: Option<f64> = None;
    let mut last = 0.0;
    let mut len = 0;
    let steps = run
        .steps
        .iter()
        .map(|(_, s)| s)
        .chain(std::iter::once(&serde_json::Value::Null));
    for s in steps {
        let t = s["t_episode_s"].as_f64().unwrap_or(0.0);
        if s["mode"] == "drive" {
            start.get_or_insert(t);
            last = t;
            len += 1;
            continue;
        }
        if let Some(first) = start.take()
            && len >= 5
        {
            items.push_str(&format!(
                "\n[[item]]\ntime_s = [{:.3}, {:.3}]\ncredit = true\n",
                first + 1.0 / 30.0 + 0.005,
                last
            ));
        }
        len = 0;
    }
    items
}

fn sha256_file(path: &Path) -> String {
    use sha2::{Digest, Sha256};
    let bytes = std::fs::read(path).expect("read");
    Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Fits and exports a bundle from steps datasets (and annotations) with
/// the offline tools, as a user would.
fn fit_and_export(dir: &Path, name: &str, datasets: &[&Path], annotations: &[&Path]) -> PathBuf {
    let train = dir.join(format!("{name}.train.parquet"));
    let fit = dir.join(format!("{name}.fit.json"));
    let bundle = dir.join(format!("{name}.lfdb"));
    let mut args: Vec<String> = vec!["apply".into()];
    args.extend(datasets.iter().map(|d| d.display().to_string()));
    for a in annotations {
        args.push("--annotation".into());
        args.push(a.display().to_string());
    }
    args.extend(["--task", "positioning", "--out"].map(String::from));
    args.push(train.display().to_string());
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    run_ok("lfd", &argv).expect("lfd apply");
    run_ok(
        "lfd",
        &[
            "fit",
            train.to_str().expect("utf-8 path"),
            "--out",
            fit.to_str().expect("utf-8 path"),
        ],
    )
    .expect("lfd fit");
    run_ok(
        "lfd",
        &[
            "export",
            train.to_str().expect("utf-8 path"),
            "--fit",
            fit.to_str().expect("utf-8 path"),
            "--out",
            bundle.to_str().expect("utf-8 path"),
            "--robot-profile",
            "rmp200",
        ],
    )
    .expect("lfd export");
    bundle
}

/// Runs `bundle` towards `goal` until the goal is reached (`end_on`: `rest`
/// or `success`); returns the log and the summary.
fn run_to_goal(
    dir: &Path,
    name: &str,
    bundle: &Path,
    goal: (f64, f64, f64),
    end_on: &str,
) -> (PathBuf, serde_json::Value) {
    let log = dir.join(format!("{name}.mcap"));
    let summary = dir.join(format!("{name}.summary.json"));
    let goal_arg = format!("{},{},{}", goal.0, goal.1, goal.2);
    let mut args = run_args(
        bundle.to_str().expect("utf-8 path"),
        log.to_str().expect("utf-8 path"),
        &goal_arg,
        summary.to_str().expect("utf-8 path"),
    );
    args.extend([
        "--max-duration-s",
        "40",
        "--episode-id",
        "0",
        "--end-on",
        end_on,
    ]);
    let mut disturbed_before = None;
    loop {
        let mut run = start_run(dir, &args);
        let code = exit_code(&mut run, "lfd-run", Duration::from_secs(120));
        let s = read_json(&summary).expect("summary");
        assert_eq!(code, 0, "{name}: {s}");
        if s["end_reason"] != "goal_reached" {
            let trace = trace_outline(&read_run_log(&log));
            // A machine that stalls the simulator or the runtime (stale
            // status, overruns, held steps) disturbs the episode; the
            // disturbance itself is covered by its own tests (status
            // silence, bus-off, overruns). Such a run is run once more,
            // said loudly; an undisturbed miss, or a second one, fails.
            let disturbance = disturbance(&s);
            if let (Some(d), None) = (&disturbance, &disturbed_before) {
                eprintln!(
                    "{name}: ended {} after a disturbance of the machine ({d}); running it once more. Its trace:\n{trace}",
                    s["end_reason"]
                );
                disturbed_before = disturbance;
                for path in [&log, &summary] {
                    let kept = path.with_extension(format!(
                        "disturbed.{}",
                        path.extension().and_then(|e| e.to_str()).unwrap_or("out")
                    ));
                    std::fs::rename(path, kept).expect("keep the disturbed run");
                }
                continue;
            }
            panic!(
                "{name}: ended {} ({}), earlier disturbed run: {}\nsummary: {s}\ntrace:\n{trace}",
                s["end_reason"],
                disturbance.as_deref().unwrap_or("not disturbed"),
                disturbed_before.as_deref().unwrap_or("none")
            );
        }
        assert_complete_and_within_limits(&log, bundle, "goal_reached");
        return (log, s);
    }
}

/// What in a run summary says the machine stalled the episode: stale
/// status events, compute overruns, held steps.
fn disturbance(summary: &serde_json::Value) -> Option<String> {
    let core = &summary["core"];
    let n = |k: &str| core[k].as_u64().unwrap_or(0);
    let (stale, overruns, holds) = (n("stale_events"), n("overruns"), n("hold_steps"));
    (stale + overruns + holds > 0)
        .then(|| format!("{stale} stale status events, {overruns} overruns, {holds} held steps"))
}

/// A run's steps in brief, for a failure message: every 15th step and every
/// step that is not a drive step, with time, mode, pose and counts.
fn trace_outline(run: &RunLog) -> String {
    let mut out = String::new();
    for (i, (_, s)) in run.steps.iter().enumerate() {
        if i % 15 != 0 && s["mode"] == "drive" {
            continue;
        }
        let pose = &s["state"]["pose"];
        out.push_str(&format!(
            "  t {:.3} s {} ({}) pose ({:.2}, {:.2}, {:.2}) counts ({}, {}) a_policy {}\n",
            s["t_episode_s"].as_f64().unwrap_or(f64::NAN),
            s["mode"].as_str().unwrap_or("?"),
            s["trigger"].as_str().unwrap_or("?"),
            pose["x_m"].as_f64().unwrap_or(f64::NAN),
            pose["y_m"].as_f64().unwrap_or(f64::NAN),
            pose["theta_rad"].as_f64().unwrap_or(f64::NAN),
            s["velocity_counts"],
            s["turn_counts"],
            s["a_policy"]
        ));
    }
    for (_, e) in &run.events {
        out.push_str(&format!("  event {e}\n"));
    }
    out
}

/// The whole loop on the bus: scripted teleop demonstrations of the
/// simulated RMP recorded with `lfd-record`; `lfd convert`, `lfd apply`,
/// `lfd fit`, `lfd export`; `lfd-run` reaches a demonstrated goal; its
/// execution log converts, takes an annotation file written by a programmed
/// teacher (credit for the successful execution), the policy is re-fitted
/// on demonstrations plus feedback, and the re-fitted bundle reaches the
/// goal again.
#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn the_loop_closes_demonstrations_to_bundle_to_run_to_refit() {
    let dir = scratch("run-loop");
    let iface = vcan0();
    let sim = start_sim(&dir, &["--noise", "0"]);
    let mut demo_logs = Vec::new();
    let mut goals = Vec::new();
    for (i, demo) in DEMOS.iter().enumerate() {
        let goal = demo.end_pose();
        goals.push(goal);
        let log = dir.join(format!("demo-{i}.mcap"));
        let script = dir.join(format!("demo-{i}.txt"));
        std::fs::write(&script, demo.script()).expect("script");
        let goal_arg = format!("{},{},{}", goal.0, goal.1, goal.2);
        let episode = i.to_string();
        let mut rec = start_recorder(
            &dir,
            &log,
            &[
                "--iface",
                &iface,
                "--kind",
                "demonstration",
                "--task",
                "positioning",
                "--teacher",
                "script",
                "--goal",
                &goal_arg,
                "--episode-id",
                &episode,
                "--quiet",
            ],
        )
        .expect("start recorder");
        let mut teleop = spawn(
            &dir,
            "lfd-teleop",
            &[
                "--iface",
                &iface,
                "--script",
                script.to_str().expect("utf-8 path"),
                "--quiet",
            ],
        )
        .expect("start teleop");
        let st = wait_timeout(&mut teleop, "lfd-teleop", Duration::from_secs(120)).expect("teleop");
        assert!(st.success(), "teleop {i} failed: see {}", dir.display());
        std::thread::sleep(Duration::from_millis(300));
        signal(&rec, libc::SIGTERM);
        let st = wait_timeout(&mut rec, "lfd-record", Duration::from_secs(60)).expect("recorder");
        assert!(st.success(), "recorder {i} failed");
        demo_logs.push(log);
    }

    // Offline: demonstrations to a bundle.
    let demos = dir.join("demos.parquet");
    let mut args: Vec<String> = vec!["convert".into()];
    args.extend(demo_logs.iter().map(|p| p.display().to_string()));
    args.extend(["--task", "positioning", "--out"].map(String::from));
    args.push(demos.display().to_string());
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    run_ok("lfd", &argv).expect("lfd convert");
    let bundle = fit_and_export(&dir, "policy-1", &[&demos], &[]);

    // The runtime reaches a demonstrated goal: ending on the success
    // criterion stops it inside 1 m; ending at rest (the default) lets the
    // policy finish its approach, closer.
    let goal = goals[1];
    let (_, s0) = run_to_goal(&dir, "run-0", &bundle, goal, "success");
    let (run1, s1) = run_to_goal(&dir, "run-1", &bundle, goal, "rest");
    let distance = |s: &serde_json::Value| s["goal_distance_m"].as_f64().expect("distance");
    assert!(
        distance(&s1) < distance(&s0),
        "at rest {} m, on success {} m from the goal",
        distance(&s1),
        distance(&s0)
    );

    // Feedback: the execution converts; the programmed teacher credits it
    // (it reached the goal) in an annotation file.
    let exec = dir.join("run-1.parquet");
    run_ok(
        "lfd",
        &[
            "convert",
            run1.to_str().expect("utf-8 path"),
            "--task",
            "positioning",
            "--out",
            exec.to_str().expect("utf-8 path"),
        ],
    )
    .expect("lfd convert execution");
    let items = credit_items(&read_run_log(&run1));
    assert!(!items.is_empty(), "the run drove");
    let annotation = dir.join("run-1.review.toml");
    std::fs::write(
        &annotation,
        format!(
            "# written by the programmed teacher of vcan_run: credit what the policy drove in a run that reached its goal\n\
             version = 1\nteacher = \"programmed\"\ntask = \"positioning\"\n\
             operator_set = \"positioning-table-5-3\"\n\n[execution]\nlog_sha256 = \"{}\"\nepisode = 0\n{items}",
            sha256_file(&run1)
        ),
    )
    .expect("annotation");
    let bundle2 = fit_and_export(&dir, "policy-2", &[&demos, &exec], &[&annotation]);
    let size = |p: &Path| std::fs::metadata(p).expect("bundle").len();
    assert!(
        size(&bundle2) > size(&bundle),
        "the re-fitted bundle holds the credited points"
    );
    assert_ne!(sha256_file(&bundle2), sha256_file(&bundle));

    // The re-fitted bundle runs again.
    let (_, s2) = run_to_goal(&dir, "run-2", &bundle2, goal, "rest");
    stop_sim(sim);
    eprintln!(
        "loop: {} demonstrations; on success {:.2} m from the goal after {:.1} s; at rest: run 1 {:.2} m after {:.1} s, run 2 (re-fitted, {} -> {} bytes) {:.2} m after {:.1} s",
        DEMOS.len(),
        distance(&s0),
        s0["duration_s"].as_f64().unwrap_or(0.0),
        distance(&s1),
        s1["duration_s"].as_f64().unwrap_or(0.0),
        size(&bundle),
        size(&bundle2),
        distance(&s2),
        s2["duration_s"].as_f64().unwrap_or(0.0)
    );
}
