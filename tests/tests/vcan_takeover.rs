//! A teacher beside `lfd-run` on vcan (issue 17 items 4 and 5): the real
//! `lfd-teleop` and `lfd-run` with the simulated RMP on one SocketCAN bus.
//!
//! - Takeover mid-run and handback: `lfd-teleop --standby` takes over with
//!   its script's `takeover`, drives, hands back; `lfd-run` keeps driving
//!   after. On the bus frames (the runtime's log holds its own 0x413 as
//!   `/can/tx` and every other sender's as `/can/rx`, one clock): the
//!   runtime's last command before the takeover is zero and precedes its
//!   notice; every teacher 0x413 lies between that notice and the handback
//!   request; no runtime 0x413 lies between them; so the two senders never
//!   command at once. The log converts with the takeover's steps as
//!   `action_source` = `teleop`, and `lfd apply --takeover-as-demonstration`
//!   turns them into demonstration points.
//! - Dead-man released mid-run: `lfd-run --deadman` holds until the enable
//!   key, drives while `lfd-teleop --deadman` sends heartbeats, holds at the
//!   next command after a release, drives again, and holds once the
//!   heartbeat stops (teleop killed, so no release is sent) for more than
//!   200 ms.
//!
//! `#[ignore]`d: they need `vcan0` and run through `tests/vcan/cargo-test.sh`
//! with the release binaries built first.

use std::path::{Path, PathBuf};
use std::time::Duration;

use arrow_array::{Array, StringArray};
use lfd_control::{RUNTIME_NOTICE_ID, RuntimeNotice, TeacherRequest, teacher::decode_heartbeat};
use lfd_log::{Direction, LogReader, LogRecord};
use lfd_rmp::{CanFrame, id};
use lfd_system_tests::{run_ok, scratch, signal, spawn, vcan0, wait_timeout};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

const MS: u64 = 1_000_000;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn start_sim(dir: &Path) -> std::process::Child {
    let iface = vcan0();
    let child = spawn(dir, "lfd-rmp-sim", &["--iface", &iface, "--noise", "0"]).expect("sim");
    std::thread::sleep(Duration::from_millis(500));
    child
}

fn stop(mut child: std::process::Child, what: &str) {
    signal(&child, libc::SIGTERM);
    let _ = wait_timeout(&mut child, what, Duration::from_secs(60));
}

fn start_run(dir: &Path, log: &Path, extra: &[&str]) -> std::process::Child {
    let iface = vcan0();
    let bundle = repo().join("fixtures/bundles/positioning-small.lfdb");
    let (l, b) = (
        log.to_string_lossy().into_owned(),
        bundle.to_string_lossy().into_owned(),
    );
    let mut args = vec![
        "--iface",
        &iface,
        "--bundle",
        &b,
        "--task",
        "positioning",
        "--goal",
        "20,0,0",
        "--out",
        &l,
        "--max-turn-radps",
        "0.5",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let child = spawn(dir, "lfd-run", &args).expect("lfd-run");
    // lfd-run creates its log once the interface is open.
    lfd_system_tests::wait_for_file(&lfd_log::partial_path(log), Duration::from_secs(60))
        .expect("lfd-run started");
    child
}

fn start_teleop(dir: &Path, script: &str, flag: &str) -> std::process::Child {
    let path = dir.join("teacher.txt");
    std::fs::write(&path, script).expect("script");
    let p = path.to_string_lossy().into_owned();
    let summary = dir.join("teleop.json").to_string_lossy().into_owned();
    let iface = vcan0();
    spawn(
        dir,
        "lfd-teleop",
        &[
            "--iface",
            &iface,
            "--script",
            &p,
            flag,
            "--summary-out",
            &summary,
            "--quiet",
        ],
    )
    .expect("lfd-teleop")
}

/// What the runtime's log says: its own frames, everything it heard, its
/// steps, events and `/teleop/command` records, each with its log time.
#[derive(Default)]
struct RunLog {
    tx: Vec<(u64, CanFrame)>,
    rx: Vec<(u64, CanFrame)>,
    steps: Vec<(u64, serde_json::Value)>,
    events: Vec<(u64, serde_json::Value)>,
    teleop: Vec<u64>,
}

fn read_run_log(path: &Path) -> RunLog {
    let mut l = RunLog::default();
    for rec in LogReader::open(path).expect("log opens") {
        match rec.expect("record") {
            LogRecord::Can {
                dir,
                time_ns,
                frame,
                ..
            } => match dir {
                Direction::Tx => l.tx.push((time_ns, frame)),
                Direction::Rx => l.rx.push((time_ns, frame)),
            },
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } => match channel.as_str() {
                "/policy/step" => l.steps.push((time_ns, value)),
                "/run/event" => l.events.push((time_ns, value)),
                _ => {}
            },
            LogRecord::Teleop { time_ns, .. } => l.teleop.push(time_ns),
            _ => {}
        }
    }
    l
}

fn velocity(f: &CanFrame) -> i16 {
    i16::from_be_bytes([f.data[0], f.data[1]])
}

fn action_sources(path: &Path) -> Vec<Option<String>> {
    let file = std::fs::File::open(path).expect("dataset opens");
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .expect("parquet")
        .build()
        .expect("reader");
    let mut out = Vec::new();
    for batch in reader {
        let batch = batch.expect("batch");
        let col = batch
            .column_by_name("action_source")
            .expect("column")
            .clone();
        let col = col.as_any().downcast_ref::<StringArray>().expect("utf8");
        for i in 0..batch.num_rows() {
            out.push((!col.is_null(i)).then(|| col.value(i).to_owned()));
        }
    }
    out
}

#[test]
#[ignore = "needs vcan0: run through tests/vcan/cargo-test.sh"]
fn takeover_mid_run_handback_and_the_converted_sources() {
    let dir = scratch("takeover");
    let sim = start_sim(&dir);
    let log = dir.join("run.mcap");
    let mut run = start_run(&dir, &log, &["--max-duration-s", "9"]);
    // The teacher stands by, takes over at 2 s, speeds up, hands back at
    // 4.5 s and leaves at 6 s (standing by: no command at its exit).
    let mut teleop = start_teleop(
        &dir,
        "2 takeover\n2.3 key up\n2.6 key up\n3 key left\n4.5 handback\n6 end\n",
        "--standby",
    );
    let tcode = wait_timeout(&mut teleop, "lfd-teleop", Duration::from_secs(120))
        .expect("teleop ends")
        .code();
    let code = wait_timeout(&mut run, "lfd-run", Duration::from_secs(120))
        .expect("lfd-run ends")
        .code();
    stop(sim, "lfd-rmp-sim");
    assert_eq!(tcode, Some(0), "see {}", dir.display());
    assert_eq!(code, Some(0), "see {}", dir.display());
    let teleop_summary = lfd_system_tests::read_json(&dir.join("teleop.json")).expect("summary");
    assert_eq!(teleop_summary["takeovers"], 1, "{teleop_summary}");

    let l = read_run_log(&log);
    let notice =
        l.tx.iter()
            .position(|(_, f)| RuntimeNotice::decode(f) == Some(RuntimeNotice::TakenOver))
            .expect("the runtime acknowledged");
    let notice_ns = l.tx[notice].0;
    let request = |r: TeacherRequest| {
        l.rx.iter()
            .find(|(_, f)| TeacherRequest::decode(f) == Some(r))
            .map(|(t, _)| *t)
            .expect("the request is on the bus")
    };
    let (take_ns, back_ns) = (
        request(TeacherRequest::TakeOver),
        request(TeacherRequest::HandBack),
    );
    assert!(take_ns < notice_ns && notice_ns < back_ns);
    // Before the notice: the runtime drove, and its last command was zero.
    let runtime_cmds: Vec<&(u64, CanFrame)> =
        l.tx.iter().filter(|(_, f)| f.id == id::COMMAND).collect();
    let teacher_cmds: Vec<&(u64, CanFrame)> =
        l.rx.iter().filter(|(_, f)| f.id == id::COMMAND).collect();
    let last_before = runtime_cmds
        .iter()
        .rfind(|(t, _)| *t <= notice_ns)
        .expect("commands before");
    assert_eq!(last_before.1.data, [0; 8]);
    assert!(
        runtime_cmds
            .iter()
            .any(|(t, f)| *t < take_ns && velocity(f) > 0)
    );
    // No runtime command between the notice and the handback; every
    // teacher command inside that interval, the first at least 10 ms after
    // the runtime's last, the teacher's last (zero) before the handback.
    assert!(
        !runtime_cmds
            .iter()
            .any(|(t, _)| *t > notice_ns && *t < back_ns)
    );
    assert!(teacher_cmds.len() > 30, "{}", teacher_cmds.len());
    assert!(
        teacher_cmds
            .iter()
            .all(|(t, _)| *t > notice_ns && *t < back_ns)
    );
    assert!(teacher_cmds[0].0 >= last_before.0 + 10 * MS);
    let teacher_last = teacher_cmds.last().expect("teacher commands");
    assert_eq!(teacher_last.1.data, [0; 8]);
    assert!(
        teacher_cmds.iter().any(|(_, f)| velocity(f) > 0),
        "the teacher drove"
    );
    // After the handback the runtime drives again, 10 ms or more after the
    // teacher's last command.
    let first_after = runtime_cmds
        .iter()
        .find(|(t, _)| *t > back_ns)
        .expect("the runtime resumed");
    assert!(first_after.0 >= teacher_last.0 + 10 * MS);
    assert!(
        runtime_cmds
            .iter()
            .any(|(t, f)| *t > back_ns && velocity(f) > 0)
    );
    assert!(
        l.tx.iter()
            .any(|(_, f)| RuntimeNotice::decode(f) == Some(RuntimeNotice::HandedBack))
    );
    // Every teacher command is on /teleop/command; the events say when.
    assert_eq!(l.teleop.len(), teacher_cmds.len());
    let kinds: Vec<&str> = l
        .events
        .iter()
        .filter_map(|e| e.1["event"].as_str())
        .filter(|e| e.starts_with("takeover"))
        .collect();
    assert_eq!(kinds, ["takeover_started", "takeover_ended"]);
    assert!(l.steps.iter().any(|s| s.1["mode"] == "takeover"));
    let report = lfd_robot::run::replay(&log).expect("replay");
    assert!(report.is_exact(), "{report:?}");

    // The converted dataset: policy, then teleop for the takeover, then
    // policy again.
    let dataset = dir.join("run.parquet");
    let (d, lg) = (
        dataset.to_string_lossy().into_owned(),
        log.to_string_lossy().into_owned(),
    );
    run_ok(
        "lfd",
        &["convert", &lg, "--task", "positioning", "--out", &d],
    )
    .expect("lfd convert");
    let sources = action_sources(&dataset);
    let mut runs: Vec<(String, usize)> = Vec::new();
    for s in sources.iter().flatten() {
        match runs.last_mut() {
            Some((last, n)) if last == s => *n += 1,
            _ => runs.push((s.clone(), 1)),
        }
    }
    let order: Vec<&str> = runs.iter().map(|(s, _)| s.as_str()).collect();
    assert_eq!(order, ["policy", "teleop", "policy"], "{runs:?}");
    // About 2.5 s of takeover at 30 Hz.
    assert!((60..=85).contains(&runs[1].1), "{runs:?}");
    let train = dir.join("train.parquet").to_string_lossy().into_owned();
    let out = run_ok(
        "lfd",
        &[
            "apply",
            &d,
            "--takeover-as-demonstration",
            "--out",
            &train,
            "--json",
        ],
    )
    .expect("lfd apply");
    let report: serde_json::Value = serde_json::from_str(&out).expect("json report");
    assert_eq!(report["takeover_points"], runs[1].1, "{report}");
    eprintln!(
        "takeover: notice {:.1} ms after the request; teacher commands {}; first {:.1} ms after the runtime's zero; runtime resumed {:.1} ms after the teacher's zero; dataset runs {runs:?}",
        (notice_ns - take_ns) as f64 / 1e6,
        teacher_cmds.len(),
        (teacher_cmds[0].0 - last_before.0) as f64 / 1e6,
        (first_after.0 - teacher_last.0) as f64 / 1e6,
    );
}

#[test]
#[ignore = "needs vcan0: run through tests/vcan/cargo-test.sh"]
fn deadman_released_mid_run_holds_the_robot() {
    let dir = scratch("deadman");
    let sim = start_sim(&dir);
    let log = dir.join("run.mcap");
    let mut run = start_run(&dir, &log, &["--deadman", "--max-duration-s", "9"]);
    // Held from 1 s, released at 3 s, held again at 4 s; killed at about
    // 6 s (no release sent: the heartbeat just stops).
    let teleop = start_teleop(
        &dir,
        "1 deadman down\n3 deadman up\n4 deadman down\n30 end\n",
        "--deadman",
    );
    std::thread::sleep(Duration::from_secs(6));
    let mut teleop = teleop;
    signal(&teleop, libc::SIGKILL);
    let _ = wait_timeout(&mut teleop, "lfd-teleop", Duration::from_secs(30));
    let code = wait_timeout(&mut run, "lfd-run", Duration::from_secs(120))
        .expect("lfd-run ends")
        .code();
    stop(sim, "lfd-rmp-sim");
    assert_eq!(code, Some(0), "see {}", dir.display());

    let l = read_run_log(&log);
    let beats: Vec<(u64, bool)> =
        l.rx.iter()
            .filter_map(|(t, f)| decode_heartbeat(f).map(|h| (*t, h)))
            .collect();
    let held: Vec<u64> = beats.iter().filter(|b| b.1).map(|b| b.0).collect();
    let release = beats.iter().find(|b| !b.1).expect("a release").0;
    let first_beat = *held.first().expect("heartbeats");
    let last_beat = *held.last().expect("heartbeats");
    let mode_at = |from: u64, to: u64| -> Vec<String> {
        l.steps
            .iter()
            .filter(|(t, _)| *t > from && *t < to)
            .map(|(_, s)| s["mode"].as_str().unwrap_or("").to_owned())
            .collect()
    };
    // Before the enable key: held.
    assert!(mode_at(0, first_beat).iter().all(|m| m == "hold"));
    // While held: it drives (after the ramp's first steps).
    let driving = mode_at(first_beat, release);
    assert!(
        driving.iter().filter(|m| *m == "drive").count() > 30,
        "{driving:?}"
    );
    // A release holds at the next command.
    let after_release: Vec<&(u64, serde_json::Value)> =
        l.steps.iter().filter(|(t, _)| *t > release).collect();
    assert_eq!(after_release[0].1["mode"], "hold");
    assert_eq!(after_release[0].1["reason"], "deadman_released");
    assert!(after_release[0].0 - release < 40 * MS);
    // Held again: drives again.
    let second = held.iter().find(|t| **t > release).expect("held again");
    assert!(mode_at(*second, last_beat).iter().any(|m| m == "drive"));
    // The heartbeat stopped: held after more than 200 ms, not much later.
    let stop_hold = l
        .steps
        .iter()
        .find(|(t, s)| *t > last_beat && s["mode"] == "hold")
        .expect("held after the heartbeat stopped");
    let gap = stop_hold.0 - last_beat;
    assert!(
        gap > 200 * MS && gap < 200 * MS + 60 * MS,
        "{} ms",
        gap / MS
    );
    assert!(
        mode_at(last_beat, last_beat + 200 * MS)
            .iter()
            .all(|m| m == "drive")
    );
    assert!(
        l.tx.iter()
            .filter(|(t, f)| *t >= stop_hold.0 && f.id == id::COMMAND)
            .all(|(_, f)| f.data == [0; 8])
    );
    let released = l
        .events
        .iter()
        .filter(|e| e.1["event"] == "deadman_released")
        .count();
    assert_eq!(released, 3, "start, release, stop");
    assert!(!l.tx.iter().any(|(_, f)| f.id == RUNTIME_NOTICE_ID));
    let report = lfd_robot::run::replay(&log).expect("replay");
    assert!(report.is_exact(), "{report:?}");
    eprintln!(
        "deadman: {} heartbeats; hold {:.1} ms after the release, {:.1} ms after the last heartbeat",
        held.len(),
        (after_release[0].0 - release) as f64 / 1e6,
        gap as f64 / 1e6
    );
}
