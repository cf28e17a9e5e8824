//! Dead-man and takeover through `lfd-run`'s loop, in process on the
//! simulated plant (virtual clock): the teacher's frames (heartbeats,
//! requests, its 0x413 during the takeover) reach the loop as received
//! frames through the bus trait (a wrapper around the plant's bus); the
//! vcan suite runs the real `lfd-teleop` beside the real `lfd-run`
//! (`tests/tests/vcan_takeover.rs`). Each log replays exactly.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use clap::Parser;
use lfd_control::TeacherRequest;
use lfd_control::teacher::heartbeat_frame;
use lfd_log::execution::{POLICY_STEP_TOPIC, RUN_EVENT_TOPIC};
use lfd_log::{Direction, LogReader, LogRecord};
use lfd_rmp::{Bus, BusFrame, CanFrame, MotionCounts, RobotProfile, id};
use lfd_rmp_sim::{NoiseConfig, PlantBus, PlantConfig, RmpPlant};
use lfd_robot::run::{RunArgs, RunSummary, prepare, replay};

const T0_NS: u64 = 1_700_000_000_000_000_000;
const MS: u64 = 1_000_000;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfd-teacher-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The plant's bus plus a teacher's frames, received at given times.
struct TeacherBus {
    inner: PlantBus,
    frames: VecDeque<(u64, CanFrame)>,
}

impl TeacherBus {
    fn new(mut frames: Vec<(u64, CanFrame)>) -> Self {
        frames.sort_by_key(|f| f.0);
        let plant = RmpPlant::new(
            PlantConfig::new(RobotProfile::rmp200(), 5).with_noise(NoiseConfig::level(0.0)),
        )
        .expect("plant");
        Self {
            inner: PlantBus::virtual_clock(plant, "sim0", T0_NS),
            frames: frames.into_iter().map(|(t, f)| (T0_NS + t, f)).collect(),
        }
    }
}

impl Bus for TeacherBus {
    type Error = <PlantBus as Bus>::Error;
    fn ifaces(&self) -> &[String] {
        self.inner.ifaces()
    }
    fn now_ns(&mut self) -> u64 {
        self.inner.now_ns()
    }
    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.inner.sleep_until_ns(t_ns)
    }
    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), Self::Error> {
        self.inner.send(iface, frame)
    }
    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Self::Error> {
        let now = self.inner.now_ns();
        if let Some(&(t, frame)) = self.frames.front() {
            if t <= now {
                self.frames.pop_front();
                return Ok(Some(BusFrame {
                    iface: 0,
                    frame,
                    time_ns: t,
                    drops_total: 0,
                }));
            }
            return self.inner.recv(timeout_ns.min(t - now));
        }
        self.inner.recv(timeout_ns)
    }
}

fn run_args(out: &Path, extra: &[&str]) -> RunArgs {
    let b = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/bundles/positioning-small.lfdb"
    );
    let o = out.to_string_lossy().into_owned();
    let mut argv = vec![
        "lfd-run",
        "--iface",
        "sim0",
        "--bundle",
        b,
        "--task",
        "positioning",
        "--goal",
        "20,0,0",
        "--out",
        &o,
    ];
    argv.extend_from_slice(extra);
    RunArgs::try_parse_from(argv).expect("parses")
}

fn run_with(bus: &mut TeacherBus, args: &RunArgs) -> RunSummary {
    let p = prepare(args).expect("prepared");
    let summary =
        lfd_robot::run::run(bus, p.setup, p.predictor, &p.file, &p.cfg, &|| false).expect("run");
    eprint!("{}", summary.text());
    summary
}

#[derive(Default)]
struct Contents {
    tx: Vec<(u64, CanFrame)>,
    steps: Vec<(u64, serde_json::Value)>,
    events: Vec<(u64, serde_json::Value)>,
    teleop: Vec<(u64, serde_json::Value)>,
}

fn read_log(path: &Path) -> Contents {
    let mut c = Contents::default();
    for rec in LogReader::open(path).expect("log opens") {
        match rec.expect("record decodes") {
            LogRecord::Can {
                dir: Direction::Tx,
                time_ns,
                frame,
                ..
            } => c.tx.push((time_ns, frame)),
            LogRecord::Json {
                channel,
                value,
                time_ns,
            } => match channel.as_str() {
                POLICY_STEP_TOPIC => c.steps.push((time_ns, value)),
                RUN_EVENT_TOPIC => c.events.push((time_ns, value)),
                _ => {}
            },
            LogRecord::Teleop { time_ns, cmd, .. } => {
                c.teleop
                    .push((time_ns, serde_json::to_value(cmd).expect("json")));
            }
            _ => {}
        }
    }
    c
}

/// Every step record and event of the log matches its JSON Schema (the
/// files under `schemas/`, embedded by `lfd-log`).
fn assert_schemas(c: &Contents) {
    use lfd_log::execution::{POLICY_STEP_SCHEMA_JSON, RUN_EVENT_SCHEMA_JSON};
    let schema = |t: &str| serde_json::from_str::<serde_json::Value>(t).expect("schema JSON");
    let (steps, events) = (
        schema(POLICY_STEP_SCHEMA_JSON),
        schema(RUN_EVENT_SCHEMA_JSON),
    );
    for (_, s) in &c.steps {
        let e = lfd_testkit::errors(&steps, s);
        assert!(e.is_empty(), "{s}: {e:?}");
    }
    for (_, ev) in &c.events {
        let e = lfd_testkit::errors(&events, ev);
        assert!(e.is_empty(), "{ev}: {e:?}");
    }
}

fn command(v: i16) -> CanFrame {
    MotionCounts {
        velocity_counts: v,
        turn_counts: 0,
        config_id: 0,
        config_param: 0,
    }
    .to_frame()
}

/// `--deadman`: held until the first heartbeat, drives while heartbeats
/// come every 50 ms, holds (event) once the last is more than 200 ms old.
#[test]
fn deadman_released_mid_run_holds_the_robot() {
    let dir = temp_dir("deadman");
    let out = dir.join("deadman.mcap");
    let args = run_args(&out, &["--deadman", "--max-duration-s", "4"]);
    let last_beat_ms = 2_000;
    let beats = (300..=last_beat_ms)
        .step_by(50)
        .map(|t| (t * MS, heartbeat_frame(true)))
        .collect();
    let mut bus = TeacherBus::new(beats);
    let summary = run_with(&mut bus, &args);
    let c = read_log(&out);
    let last_beat = T0_NS + last_beat_ms * MS;
    let mode = |s: &serde_json::Value| s["mode"].as_str().unwrap_or("").to_owned();
    // Before the first heartbeat: held by the dead-man.
    assert!(
        c.steps
            .iter()
            .filter(|(t, _)| *t < T0_NS + 300 * MS)
            .all(|(_, s)| mode(s) == "hold")
    );
    // While the key is held: it drives.
    let moving =
        c.tx.iter()
            .filter(|(t, f)| *t > T0_NS + 400 * MS && *t <= last_beat && f.data[..2] != [0, 0])
            .count();
    assert!(moving > 20, "{moving}");
    // After: every command more than 200 ms + one period after the last
    // heartbeat is zero, and the first hold is within a period of 200 ms.
    let first_hold = c
        .steps
        .iter()
        .find(|(t, s)| *t > last_beat && mode(s) == "hold")
        .expect("held again");
    assert_eq!(first_hold.1["reason"], "deadman_released");
    assert!(first_hold.0 - last_beat > 200 * MS);
    assert!(first_hold.0 - last_beat <= 200 * MS + 34 * MS);
    assert!(
        c.tx.iter()
            .filter(|(t, _)| *t >= first_hold.0)
            .all(|(_, f)| f.data == [0; 8])
    );
    let released: Vec<&serde_json::Value> = c
        .events
        .iter()
        .map(|e| &e.1)
        .filter(|e| e["event"] == "deadman_released")
        .collect();
    assert_eq!(released.len(), 2, "{:?}", c.events);
    assert!(released[0]["last_heartbeat_ns"].is_null());
    assert_eq!(released[1]["last_heartbeat_ns"], last_beat);
    assert_eq!(summary.core.deadman_holds, 2);
    assert_schemas(&c);
    assert_eq!(summary.end_reason, "max_duration");
    let report = replay(&out).expect("replays");
    assert!(report.is_exact(), "{report:?}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

/// A takeover mid-run: one zero command and the notice, then no 0x413 from
/// the runtime until the handback; the teacher's commands are logged on
/// `/teleop/command` and recorded as the takeover steps' `a`; after the
/// handback the policy drives again.
#[test]
fn takeover_mid_run_and_handback() {
    let dir = temp_dir("takeover");
    let out = dir.join("takeover.mcap");
    let args = run_args(&out, &["--max-duration-s", "4"]);
    let (t_req, t_back) = (1_000 * MS, 2_020 * MS);
    let mut frames = vec![
        (t_req, TeacherRequest::TakeOver.to_frame()),
        (t_back, TeacherRequest::HandBack.to_frame()),
    ];
    // The teacher drives from 1.05 s, its last command (zero) at 2.0 s.
    let mut t = 1_050 * MS;
    while t < 2_000 * MS {
        frames.push((t, command(100)));
        t += 33 * MS;
    }
    frames.push((2_000 * MS, command(0)));
    let teacher_commands = frames.iter().filter(|f| f.1.id == id::COMMAND).count();
    let mut bus = TeacherBus::new(frames);
    let summary = run_with(&mut bus, &args);
    let c = read_log(&out);
    let notice =
        c.tx.iter()
            .position(|(_, f)| f.id == lfd_control::RUNTIME_NOTICE_ID)
            .expect("the notice went out");
    let notice_ns = c.tx[notice].0;
    assert!(notice_ns >= T0_NS + t_req && notice_ns <= T0_NS + t_req + 12 * MS);
    // Right before the notice: the runtime's zero; before that it drove.
    assert_eq!(c.tx[notice - 1].1.data, [0; 8]);
    assert!(
        c.tx[..notice - 1]
            .iter()
            .any(|(_, f)| f.data[..2] != [0, 0])
    );
    // No 0x413 from the runtime between its notice and the handback.
    let back_ns = T0_NS + t_back;
    assert!(
        !c.tx
            .iter()
            .any(|(t, f)| f.id == id::COMMAND && *t > notice_ns && *t < back_ns)
    );
    // After the handback: the policy drives again.
    assert!(
        c.tx.iter()
            .any(|(t, f)| *t > back_ns && f.id == id::COMMAND && f.data[..2] != [0, 0])
    );
    // The teacher's commands are on /teleop/command, each at its time.
    assert_eq!(c.teleop.len(), teacher_commands);
    assert_eq!(c.teleop[0].1["velocity_counts"], 100);
    assert_eq!(c.teleop[0].1["source"], "bus:0x413:sim0");
    let takeover_steps: Vec<&serde_json::Value> = c
        .steps
        .iter()
        .map(|s| &s.1)
        .filter(|s| s["mode"] == "takeover")
        .collect();
    assert!(takeover_steps.len() > 25, "{}", takeover_steps.len());
    assert!(
        takeover_steps[5..]
            .iter()
            .any(|s| s["velocity_counts"] == 100)
    );
    assert!(takeover_steps.iter().all(|s| s["z"].is_null()));
    let kinds: Vec<&str> = c
        .events
        .iter()
        .filter_map(|e| e.1["event"].as_str())
        .filter(|e| e.starts_with("takeover"))
        .collect();
    assert_eq!(kinds, ["takeover_started", "takeover_ended"]);
    assert_eq!(summary.core.takeovers, 1);
    assert_schemas(&c);
    assert!(
        summary.text().contains("1 takeovers (") && summary.text().contains("0 dead-man holds"),
        "{}",
        summary.text()
    );
    assert_eq!(summary.end_reason, "max_duration");
    let report = replay(&out).expect("replays");
    assert!(report.is_exact(), "{report:?}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
