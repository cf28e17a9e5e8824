//! The vcan suite: the simulated RMP, scripted teleop and the recorder on
//! real SocketCAN interfaces.
//!
//! These tests need `vcan0` and `vcan1` and are `#[ignore]`d for a plain
//! `cargo test`; `tests/run-all.sh` runs them with `--ignored` through
//! `tests/vcan/cargo-test.sh`, natively where the kernel has vcan, or in the
//! suite's VM. Build the release binaries first (`cargo build --release
//! --bins`), or point `LFD_BIN_DIR` at them.
//!
//! Assertions are on outcomes (counts, contents, poses), never on timing: the
//! VM runs several times slower than a robot's computer.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use lfd_log::{Direction, LogReader, LogRecord};
use lfd_rmp::CanFrame;
use lfd_system_tests::{
    read_json, run_ok, run_status, scratch, signal, spawn, start_recorder, vcan0, vcan1,
    wait_timeout,
};

const NEEDS_VCAN: &str = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh";

/// Everything a log holds that these tests look at.
#[derive(Default)]
struct LogContents {
    rx: Vec<(u8, u64, CanFrame)>,
    status: Vec<lfd_log::StatusRecord>,
    teleop: usize,
    episodes: Vec<lfd_log::EpisodeEvent>,
}

fn read_log(path: &Path) -> LogContents {
    let mut out = LogContents::default();
    let reader = LogReader::open(path).unwrap_or_else(|e| panic!("open {}: {e}", path.display()));
    for rec in reader {
        match rec.unwrap_or_else(|e| panic!("read {}: {e}", path.display())) {
            LogRecord::Can {
                dir: Direction::Rx,
                iface,
                time_ns,
                frame,
            } => out.rx.push((iface, time_ns, frame)),
            LogRecord::Status { rec, .. } => out.status.push(rec),
            LogRecord::Teleop { .. } => out.teleop += 1,
            LogRecord::Episode { ev, .. } => out.episodes.push(ev),
            _ => {}
        }
    }
    out
}

/// Frames of a candump -L file, in order.
fn read_candump(path: &Path) -> Vec<CanFrame> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            lfd_log::parse_candump_line(l)
                .expect("the simulator's sent log parses")
                .frame
        })
        .collect()
}

fn count_by_id(frames: impl Iterator<Item = CanFrame>) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    for f in frames {
        *m.entry(format!("{:#05x}", f.id)).or_insert(0) += 1;
    }
    m
}

fn write_script(dir: &Path) -> std::path::PathBuf {
    // About 10 s of driving: straight, a left arc, a right arc, stop.
    let script = "# vcan suite drive\n\
                  0.0 set 0.30 0.0\n\
                  2.5 set 0.40 0.35\n\
                  5.0 set 0.35 -0.30\n\
                  7.5 key up\n\
                  8.0 key left\n\
                  9.5 set 0 0\n\
                  10.0 end\n";
    let p = dir.join("drive.txt");
    std::fs::write(&p, script).expect("write script");
    p
}

/// A 10 s scripted drive of the simulated RMP, recorded: the log holds every
/// frame the simulator and teleop sent, the status decoded from them, and
/// odometry matching the simulator's true pose.
#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn scripted_drive_is_recorded_completely() {
    let _ = NEEDS_VCAN;
    let dir = scratch("drive");
    let log = dir.join("drive.mcap");
    let iface = vcan0();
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
            "3.0,1.0,0.5",
            "--quiet",
            "--summary-out",
            dir.join("record.json").to_str().expect("UTF-8 path"),
        ],
    )
    .expect("start recorder");

    let truth = dir.join("truth.json");
    let sent = dir.join("sim-sent.log");
    let mut sim = spawn(
        &dir,
        "lfd-rmp-sim",
        &[
            "--iface",
            &iface,
            "--seed",
            "7",
            "--noise",
            "0",
            "--truth-out",
            truth.to_str().expect("UTF-8 path"),
            "--sent-log",
            sent.to_str().expect("UTF-8 path"),
        ],
    )
    .expect("start simulator");
    std::thread::sleep(Duration::from_millis(500));
    let script = write_script(&dir);
    let teleop_json = dir.join("teleop.json");
    let mut teleop = spawn(
        &dir,
        "lfd-teleop",
        &[
            "--iface",
            &iface,
            "--script",
            script.to_str().expect("UTF-8 path"),
            "--summary-out",
            teleop_json.to_str().expect("UTF-8 path"),
            "--quiet",
        ],
    )
    .expect("start teleop");
    let st =
        wait_timeout(&mut teleop, "lfd-teleop", Duration::from_secs(120)).expect("teleop ends");
    assert!(st.success(), "teleop failed: see {}", dir.display());
    std::thread::sleep(Duration::from_millis(500));
    signal(&sim, libc::SIGTERM);
    let st = wait_timeout(&mut sim, "lfd-rmp-sim", Duration::from_secs(60)).expect("sim ends");
    assert!(st.success(), "simulator failed: see {}", dir.display());
    std::thread::sleep(Duration::from_millis(300));
    signal(&rec, libc::SIGTERM);
    let st = wait_timeout(&mut rec, "lfd-record", Duration::from_secs(60)).expect("recorder ends");
    assert!(st.success(), "recorder failed: see {}", dir.display());

    // SIGTERM finalized the log: the partial file is gone, the log is whole.
    assert!(log.exists() && !lfd_log::partial_path(&log).exists());
    let contents = read_log(&log);
    let truth = read_json(&truth).expect("truth file");
    let teleop = read_json(&teleop_json).expect("teleop summary");
    let summary = read_json(&dir.join("record.json")).expect("recorder summary");
    assert_eq!(
        summary["stats"]["kernel_drops_total"], 0,
        "recorder dropped frames"
    );

    // Every frame sent is in the log: counts per id equal the senders' own.
    let mut expected = truth["frames_sent_by_id"]
        .as_object()
        .expect("frames_sent_by_id")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_u64().expect("count")))
        .collect::<BTreeMap<_, _>>();
    let teleop_frames = teleop["frames_sent"].as_u64().expect("frames_sent");
    assert!(
        teleop_frames >= 250,
        "10 s at 30 Hz sends about 300 frames, got {teleop_frames}"
    );
    *expected.entry("0x413".into()).or_insert(0) += teleop_frames;
    let logged = count_by_id(contents.rx.iter().map(|r| r.2));
    assert_eq!(logged, expected, "frames per id: log vs senders");

    // The simulator's frames are in the log in order and byte for byte.
    let sim_frames = read_candump(&sent);
    let logged_sim: Vec<CanFrame> = contents
        .rx
        .iter()
        .map(|r| r.2)
        .filter(|f| f.id != 0x413)
        .collect();
    assert_eq!(
        logged_sim, sim_frames,
        "simulator frames differ from the log"
    );

    // The decoded status is the simulator's: one record per sent cycle, and
    // the servo counters are those the simulator reported.
    let trace = truth["trace"].as_array().expect("trace");
    let sent_cycles: BTreeMap<u64, (f64, f64, f64)> = trace
        .iter()
        .filter(|p| p["sent"].as_bool() == Some(true))
        .map(|p| {
            let f = |k: &str| p[k].as_f64().expect("pose field");
            (
                p["servo_frames"].as_u64().expect("servo"),
                (f("x_m"), f("y_m"), f("theta_rad")),
            )
        })
        .collect();
    assert_eq!(
        contents.status.len() as u64,
        truth["cycles_sent"].as_u64().expect("cycles_sent")
    );
    assert!(
        contents.status.iter().all(|s| s.cycle.is_complete()),
        "incomplete cycles"
    );

    // Odometry matches the true pose. Noise is off, so the encoders are exact
    // and the tolerance is the integration error: 1 cm and 0.01 rad.
    let mut max_pos_err_m: f64 = 0.0;
    let mut max_heading_err_rad: f64 = 0.0;
    let mut matched = 0;
    for s in &contents.status {
        let servo = u64::from(s.cycle.servo_frames().expect("servo frames"));
        let Some(&(x, y, th)) = sent_cycles.get(&servo) else {
            continue;
        };
        matched += 1;
        max_pos_err_m = max_pos_err_m
            .max(((s.odom_pose.x_m - x).powi(2) + (s.odom_pose.y_m - y).powi(2)).sqrt());
        max_heading_err_rad = max_heading_err_rad.max((s.odom_pose.theta_rad - th).abs());
    }
    assert_eq!(
        matched,
        contents.status.len(),
        "status cycles without a simulator cycle"
    );
    let final_pose = &contents.status.last().expect("status").odom_pose;
    let travelled_m = (final_pose.x_m.powi(2) + final_pose.y_m.powi(2)).sqrt();
    assert!(travelled_m > 2.0, "the robot barely moved: {travelled_m} m");
    assert!(max_pos_err_m < 0.01, "odometry vs truth: {max_pos_err_m} m");
    assert!(
        max_heading_err_rad < 0.01,
        "odometry vs truth: {max_heading_err_rad} rad"
    );

    // Teleop commands were derived from the bus, one per 0x413 frame, and
    // the episode has its start and stop.
    assert_eq!(contents.teleop as u64, teleop_frames);
    assert_eq!(contents.episodes.len(), 2, "episode start and stop");
    assert_eq!(contents.episodes[0].task, "positioning");

    // `lfd log info` agrees.
    let info: serde_json::Value = serde_json::from_str(
        &run_ok(
            "lfd",
            &["log", "info", log.to_str().expect("UTF-8 path"), "--json"],
        )
        .expect("lfd log info"),
    )
    .expect("info json");
    let info_text = info.to_string();
    assert!(
        info_text.contains("/can/rx") && info_text.contains("/rmp/status"),
        "{info_text}"
    );
    eprintln!(
        "drive: {} frames, {} cycles, odometry error {max_pos_err_m:.4} m / {max_heading_err_rad:.4} rad over {travelled_m:.2} m",
        contents.rx.len(),
        contents.status.len()
    );
}

/// Both CU channels recorded at once: every frame on each, per interface.
#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn two_interfaces_are_recorded_separately() {
    let dir = scratch("two-ifaces");
    let log = dir.join("two.mcap");
    let (a, b) = (vcan0(), vcan1());
    let mut rec = start_recorder(
        &dir,
        &log,
        &[
            "--iface",
            &a,
            "--iface",
            &b,
            "--kind",
            "execution",
            "--task",
            "positioning",
            "--quiet",
        ],
    )
    .expect("start recorder");
    let truth = dir.join("truth.json");
    let mut sim = spawn(
        &dir,
        "lfd-rmp-sim",
        &[
            "--iface",
            &a,
            "--iface",
            &b,
            "--duration-s",
            "3",
            "--truth-out",
            truth.to_str().expect("UTF-8 path"),
        ],
    )
    .expect("start simulator");
    assert!(
        wait_timeout(&mut sim, "lfd-rmp-sim", Duration::from_secs(60))
            .expect("sim")
            .success()
    );
    std::thread::sleep(Duration::from_millis(300));
    signal(&rec, libc::SIGINT);
    assert!(
        wait_timeout(&mut rec, "lfd-record", Duration::from_secs(60))
            .expect("rec")
            .success()
    );

    let truth = read_json(&truth).expect("truth");
    let contents = read_log(&log);
    let channels = truth["channels"].as_array().expect("channels");
    assert_eq!(channels.len(), 2);
    for (i, ch) in channels.iter().enumerate() {
        let logged = contents.rx.iter().filter(|r| usize::from(r.0) == i).count() as u64;
        let sent: u64 = ch["frames_sent_by_id"]
            .as_object()
            .expect("per-channel ids")
            .values()
            .map(|v| v.as_u64().expect("count"))
            .sum();
        assert_eq!(logged, sent, "interface {i}: logged vs sent");
    }
    let per_iface_status = |i: u8| contents.status.iter().filter(|s| s.iface == i).count();
    assert!(per_iface_status(0) > 100 && per_iface_status(0) == per_iface_status(1));
}

/// kill -9 of the recorder mid-run: `lfd log recover` yields a readable log
/// holding everything up to the last second before the kill.
#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn kill_9_loses_at_most_the_last_second() {
    let dir = scratch("kill9");
    let log = dir.join("killed.mcap");
    let iface = vcan0();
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
            "--quiet",
        ],
    )
    .expect("start recorder");
    let partial = lfd_log::partial_path(&log);
    let sent = dir.join("sent.log");
    let mut sim = spawn(
        &dir,
        "lfd-rmp-sim",
        &[
            "--iface",
            &iface,
            "--sent-log",
            sent.to_str().expect("UTF-8 path"),
            "--duration-s",
            "6",
        ],
    )
    .expect("start simulator");
    // Let 4 s of log accumulate, then kill the recorder without warning.
    std::thread::sleep(Duration::from_secs(4));
    signal(&rec, libc::SIGKILL);
    let kill_time_ns = lfd_can::now_realtime_ns();
    let _ = wait_timeout(&mut rec, "lfd-record", Duration::from_secs(30));
    assert!(
        wait_timeout(&mut sim, "lfd-rmp-sim", Duration::from_secs(60))
            .expect("sim")
            .success()
    );
    assert!(
        partial.exists() && !log.exists(),
        "a killed recorder leaves only the partial file"
    );

    let recovered = dir.join("recovered.mcap");
    // Exit code 3 means "recovered, something was lost": a killed log always
    // loses its unfinished tail.
    let (code, report, stderr) = run_status(
        "lfd",
        &[
            "log",
            "recover",
            partial.to_str().expect("UTF-8 path"),
            recovered.to_str().expect("UTF-8 path"),
        ],
    )
    .expect("lfd log recover");
    assert!(
        code == 0 || code == 3,
        "lfd log recover exited {code}: {stderr}"
    );
    let contents = read_log(&recovered);
    assert!(!contents.rx.is_empty(), "nothing recovered: {report}");
    // Everything recovered is a prefix of what the simulator sent ...
    let sim_frames = read_candump(&sent);
    let got: Vec<CanFrame> = contents.rx.iter().map(|r| r.2).collect();
    assert_eq!(
        got[..],
        sim_frames[..got.len()],
        "recovered frames are not a prefix of the sent ones"
    );
    // ... and reaches to within a second (plus scheduling slack in the VM)
    // of the kill.
    let last_ns = contents.rx.last().expect("frames").1;
    let lost_s = kill_time_ns.saturating_sub(last_ns) as f64 / 1e9;
    let slack_s = if std::env::var("LFD_VCAN_MODE").as_deref() == Ok("vm") {
        0.5
    } else {
        0.1
    };
    assert!(
        lost_s <= 1.0 + slack_s,
        "lost the last {lost_s:.2} s (report: {report})"
    );
    eprintln!(
        "kill -9: recovered {} frames, lost the last {lost_s:.2} s",
        got.len()
    );
}

/// Sends `n` frames with sequence numbers as fast as the socket takes them.
fn burst(iface: &str, n: u32, rate_hz: Option<f64>) -> (u32, f64) {
    let sock = lfd_can::CanSocket::open(iface).expect("open burst socket");
    let start = Instant::now();
    let t0 = lfd_can::now_realtime_ns();
    let mut sent = 0;
    for seq in 0..n {
        if let Some(r) = rate_hz {
            lfd_can::sleep_until_ns(t0 + (f64::from(seq) / r * 1e9) as u64);
        }
        let mut data = [0u8; 8];
        data[..4].copy_from_slice(&seq.to_be_bytes());
        data[4..].copy_from_slice(&0xC0FFEEu32.to_be_bytes());
        if sock.send(&CanFrame::with_data(0x123, data)).is_ok() {
            sent += 1;
        }
    }
    (sent, f64::from(sent) / start.elapsed().as_secs_f64())
}

/// A sustained high-rate burst: either nothing is lost, or what is lost is
/// exactly what the recorder's kernel drop counter says.
#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn burst_loss_is_zero_or_counted_exactly() {
    let dir = scratch("burst");
    let iface = vcan0();
    for (name, n, rate) in [
        ("paced-8k", 16_000u32, Some(8_000.0)),
        ("flat-out", 100_000, None),
    ] {
        let log = dir.join(format!("{name}.mcap"));
        let summary = dir.join(format!("{name}.json"));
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
                "--quiet",
                "--summary-out",
                summary.to_str().expect("UTF-8 path"),
            ],
        )
        .expect("start recorder");
        let (sent, rate_fps) = burst(&iface, n, rate);
        // The kernel reports a socket's drop count only with the next frame it
        // queues: let the recorder drain, then send one sentinel frame.
        std::thread::sleep(Duration::from_secs(1));
        lfd_can::CanSocket::open(&iface)
            .and_then(|s| s.send(&CanFrame::with_data(0x124, [0; 8])))
            .expect("send sentinel");
        std::thread::sleep(Duration::from_millis(500));
        signal(&rec, libc::SIGTERM);
        assert!(
            wait_timeout(&mut rec, "lfd-record", Duration::from_secs(120))
                .expect("rec")
                .success()
        );
        let contents = read_log(&log);
        let seqs: Vec<u32> = contents
            .rx
            .iter()
            .filter(|r| r.2.id == 0x123)
            .map(|r| u32::from_be_bytes([r.2.data[0], r.2.data[1], r.2.data[2], r.2.data[3]]))
            .collect();
        // What arrived arrived once and in order.
        assert!(
            seqs.windows(2).all(|w| w[0] < w[1]),
            "{name}: duplicated or reordered frames"
        );
        let drops = read_json(&summary).expect("summary")["stats"]["kernel_drops_total"]
            .as_u64()
            .expect("kernel_drops_total");
        let logged = seqs.len() as u64;
        assert_eq!(
            logged + drops,
            u64::from(sent),
            "{name}: {logged} logged + {drops} counted drops != {sent} sent"
        );
        if std::env::var("LFD_VCAN_MODE").as_deref() == Ok("native") && rate.is_some() {
            assert_eq!(
                drops, 0,
                "{name}: the recorder must be lossless at 8,000 frames/s"
            );
        }
        eprintln!(
            "burst {name}: sent {sent} at {rate_fps:.0} frames/s, logged {logged}, kernel drops {drops} (mode {})",
            std::env::var("LFD_VCAN_MODE").unwrap_or_default()
        );
    }
}
