//! On the real robot (issue 17): the README's "On your robot" section, the
//! shipped systemd-networkd file, `lfd-record --check`, CAN error frames
//! injected on vcan, and `lfd-run`'s caps and bus-error hold on vcan.
//!
//! The first tests need no CAN and run in the normal test run: they parse
//! the README section and the `.network` file. The `#[ignore]`d ones need
//! `vcan0` and run through `tests/vcan/cargo-test.sh` (natively or in the
//! suite's VM), with the binaries built first.
//!
//! Error frames on vcan: a raw socket may write a frame with `CAN_ERR_FLAG`
//! set, and the kernel delivers it to the other sockets of the interface
//! that subscribed to error frames (`CAN_RAW_ERR_FILTER`), as it would a
//! controller's report; [`error_frames_written_on_vcan_are_delivered_as_errors`]
//! shows it, and the recorder and runtime tests inject them that way.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use lfd_can::CanSocket;
use lfd_log::{Direction, LogReader, LogRecord};
use lfd_rmp::error_frame::{class, controller};
use lfd_rmp::{CanFrame, id};
use lfd_robot::check::{RMP_BITRATE_BPS, STATUS_IDS};
use lfd_system_tests::{bin, run_status, scratch, signal, spawn, vcan0, wait_timeout};

const NEEDS_VCAN: &str = "needs vcan0: run through tests/vcan/cargo-test.sh";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The command lines of the README's "On your robot" section: every line of
/// its ```sh blocks.
fn readme_commands() -> Vec<String> {
    let text = std::fs::read_to_string(repo().join("README.md")).expect("README");
    let start = text
        .find("## On your robot")
        .expect("an On your robot section");
    let rest = &text[start + 3..];
    let section = &rest[..rest.find("\n## ").unwrap_or(rest.len())];
    let mut out = Vec::new();
    let mut in_sh = false;
    for line in section.lines() {
        match line.trim() {
            "```sh" => in_sh = true,
            "```" => in_sh = false,
            l if in_sh && !l.is_empty() => out.push(l.to_string()),
            _ => {}
        }
    }
    out
}

/// Commands that change the system: not run by the tests (the `.network`
/// file they install is parsed instead).
const NOT_RUN: [&str; 3] = [
    "cp deploy/systemd-networkd/80-rmp-can.network /etc/systemd/network/",
    "systemctl enable --now systemd-networkd",
    "networkctl status can0",
];

/// Parses an INI-style systemd unit: (section, key, value) in order.
fn parse_unit(text: &str) -> Vec<(String, String, String)> {
    let mut section = String::new();
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') || l.starts_with(';') {
            continue;
        }
        if let Some(s) = l.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
            section = s.to_string();
            continue;
        }
        let (k, v) = l
            .split_once('=')
            .unwrap_or_else(|| panic!("line {}: not key=value: {l}", n + 1));
        assert!(!section.is_empty(), "line {}: key outside a section", n + 1);
        out.push((section.clone(), k.trim().to_string(), v.trim().to_string()));
    }
    out
}

#[test]
fn the_shipped_network_file_sets_the_rmp_bitrate_and_restart() {
    let path = repo().join("deploy/systemd-networkd/80-rmp-can.network");
    let keys = parse_unit(&std::fs::read_to_string(&path).expect("network file"));
    let get = |s: &str, k: &str| {
        keys.iter()
            .find(|(a, b, _)| a == s && b == k)
            .map(|(_, _, v)| v.clone())
            .unwrap_or_else(|| panic!("[{s}] {k}= missing"))
    };
    let names = get("Match", "Name");
    assert!(names.split_whitespace().any(|n| n == "can0"), "{names}");
    assert_eq!(get("CAN", "BitRate"), RMP_BITRATE_BPS.to_string());
    assert_eq!(get("CAN", "RestartSec"), "100ms");
    let sections: Vec<&str> = keys.iter().map(|(s, _, _)| s.as_str()).collect();
    assert!(
        sections.iter().all(|s| ["Match", "CAN"].contains(s)),
        "{sections:?}"
    );
}

/// Every README command is one the vcan test below runs or one of the known
/// system commands; the bitrate and restart in it are those of the shipped
/// file and the protocol.
#[test]
fn every_readme_robot_command_is_exercised_or_listed() {
    let cmds = readme_commands();
    assert!(cmds.len() >= 10, "{cmds:?}");
    for c in &cmds {
        let known = NOT_RUN.contains(&c.as_str()) || exercise_plan(c).is_some();
        assert!(known, "README command not exercised by a test: {c}");
    }
    let bring_up = cmds
        .iter()
        .find(|c| c.contains("bitrate"))
        .expect("a bitrate command");
    assert_eq!(
        bring_up,
        &format!("ip link set can0 type can bitrate {RMP_BITRATE_BPS} restart-ms 100")
    );
    for c in NOT_RUN {
        assert!(cmds.iter().any(|x| x == c), "{c} no longer in the README");
    }
    assert!(
        repo()
            .join("deploy/systemd-networkd/80-rmp-can.network")
            .is_file()
    );
}

/// How the vcan test runs a README command: (program, arguments), with
/// `can0` as the vcan interface, `policy.lfdb` as the fixture bundle, and
/// long durations shortened for the VM. `None` for a command it does not
/// know. The bitrate command has no vcan form: `Some` with no program.
fn exercise_plan(cmd: &str) -> Option<(Option<String>, Vec<String>)> {
    let words: Vec<&str> = cmd.split_whitespace().collect();
    let iface = vcan0();
    let bundle = repo().join("fixtures/bundles/positioning-small.lfdb");
    let map = |w: &&str| -> String {
        match *w {
            "can0" => iface.clone(),
            "policy.lfdb" => bundle.to_string_lossy().into_owned(),
            other => other.to_string(),
        }
    };
    let mut args: Vec<String> = words.iter().skip(1).map(map).collect();
    match words.as_slice() {
        ["ip", "link", "set", "can0", "type", "can", "bitrate", ..] => Some((None, vec![])),
        ["ip", "link", "set", "can0", "down" | "up"]
        | ["ip", "-details", "link", "show", "can0"] => Some((Some("ip".into()), args)),
        ["mkdir", "-p", "logs"] => Some((Some("mkdir".into()), args)),
        ["lfd-record", "--check", ..] | ["lfd", "log", "info", ..] => {
            Some((Some(words[0].into()), args))
        }
        ["lfd-record", ..] => {
            if let Some(k) = args.iter().position(|a| a == "--duration-s") {
                args[k + 1] = "2".into();
            }
            Some((Some("lfd-record".into()), args))
        }
        ["lfd-run", ..] => {
            args.extend(["--max-duration-s".into(), "5".into()]);
            Some((Some("lfd-run".into()), args))
        }
        _ => None,
    }
}

/// Starts the simulated RMP on vcan0 (noise off), until SIGTERM.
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

#[test]
#[ignore = "needs vcan0: run through tests/vcan/cargo-test.sh"]
fn readme_robot_commands_run_on_vcan() {
    let dir = scratch("readme-robot");
    // The simulated RMP starts once the interface is back up (a socket's
    // sends fail while its interface is down).
    let mut sim = None;
    let mut ran = 0;
    for cmd in readme_commands() {
        if NOT_RUN.contains(&cmd.as_str()) {
            continue;
        }
        let (program, args) = exercise_plan(&cmd).expect(NEEDS_VCAN);
        let Some(program) = program else { continue };
        let exe = if program.starts_with("lfd") {
            sim.get_or_insert_with(|| start_sim(&dir));
            bin(&program)
        } else {
            PathBuf::from(&program)
        };
        let out = std::process::Command::new(&exe)
            .args(&args)
            .current_dir(&dir)
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("{cmd}: {e}"));
        assert!(
            out.status.success(),
            "{cmd} -> {program} {args:?}: {}\n{}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        eprintln!("ran: {program} {args:?}");
        ran += 1;
    }
    stop(sim.expect("the simulator ran"), "lfd-rmp-sim");
    assert!(ran >= 8, "{ran} commands ran");
    assert!(dir.join("logs/demo-001.mcap").is_file());
    assert!(dir.join("logs/run-001.mcap").is_file());
}

/// Sends status frames of `ids` (100 Hz cycles) and, every `command_every`
/// cycles, a zero 0x413, until `stop` is set.
fn send_traffic(
    ids: &'static [u16],
    command_every: Option<u64>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    let iface = vcan0();
    std::thread::spawn(move || {
        let s = CanSocket::open(&iface).expect("socket");
        let mut c = 0u64;
        let t0 = lfd_can::now_realtime_ns();
        while !stop.load(Ordering::SeqCst) {
            for &sid in ids {
                let mut data = [0u8; 8];
                if sid == id::WHEEL_SPEEDS {
                    data[6..8].copy_from_slice(&(c as u16).to_be_bytes());
                }
                let _ = s.send(&CanFrame::with_data(sid, data));
            }
            if command_every.is_some_and(|n| c.is_multiple_of(n)) {
                let _ = s.send(&CanFrame::with_data(id::COMMAND, [0; 8]));
            }
            c += 1;
            lfd_can::sleep_until_ns(t0 + c * 10_000_000);
        }
    })
}

fn check(seconds: &str) -> (i32, String) {
    let iface = vcan0();
    let (code, out, err) = run_status(
        "lfd-record",
        &["--check", "--iface", &iface, "--seconds", seconds],
    )
    .expect("check runs");
    eprintln!("{out}{err}");
    (code, out)
}

#[test]
#[ignore = "needs vcan0: run through tests/vcan/cargo-test.sh"]
fn the_health_check_on_vcan_silent_healthy_partial_and_a_second_commander() {
    let dir = scratch("check");
    let (code, out) = check("1");
    assert_eq!(code, 3, "silent is unhealthy: {out}");
    assert!(out.contains("silent ("), "{out}");

    let sim = start_sim(&dir);
    let (code, out) = check("3");
    assert_eq!(code, 0, "the simulated RMP is a healthy bus: {out}");
    assert!(
        out.contains("HEALTHY") && out.contains("rmp200 or rmp100"),
        "{out}"
    );
    // A second commander beside the healthy RMP.
    let flag = Arc::new(AtomicBool::new(false));
    let t = send_traffic(&[], Some(5), flag.clone());
    let (code, out) = check("2");
    flag.store(true, Ordering::SeqCst);
    t.join().expect("sender");
    stop(sim, "lfd-rmp-sim");
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("another_commander ("), "{out}");

    // Partial traffic: only 0x400..0x404 of each cycle.
    let flag = Arc::new(AtomicBool::new(false));
    let t = send_traffic(&STATUS_IDS[..5], None, flag.clone());
    let (code, out) = check("2");
    flag.store(true, Ordering::SeqCst);
    t.join().expect("sender");
    assert_eq!(code, 3, "{out}");
    assert!(
        out.contains("partial_traffic (") && out.contains("0x405 0x406 0x407"),
        "{out}"
    );
}

#[test]
#[ignore = "needs vcan0: run through tests/vcan/cargo-test.sh"]
fn error_frames_written_on_vcan_are_delivered_as_errors() {
    let iface = vcan0();
    let tx = CanSocket::open(&iface).expect("tx socket");
    let mut rx = CanSocket::open(&iface).expect("rx socket");
    tx.send_error_frame(class::BUS_OFF | class::RESTARTED, [0; 8])
        .expect("the kernel accepts an error-class frame on vcan");
    tx.send_error_frame(
        class::CONTROLLER,
        [0, controller::TX_PASSIVE, 0, 0, 0, 0, 0, 0],
    )
    .expect("second");
    tx.send(&CanFrame::with_data(0x400, [0; 8])).expect("data");
    let data = rx.recv(Some(Duration::from_secs(5))).expect("recv");
    assert_eq!(
        data.map(|d| d.frame.id),
        Some(0x400),
        "data frames still arrive"
    );
    let a = rx
        .take_error_frame()
        .expect("the bus-off frame is delivered as an error");
    assert!(a.is_bus_off(), "{a:?}");
    assert_eq!(a.classes().collect::<Vec<_>>(), ["bus_off", "restarted"]);
    let b = rx.take_error_frame().expect("the controller frame");
    assert!(b.is_error_passive(), "{b:?}");
    assert_eq!(rx.take_error_frame(), None);
    assert_eq!(rx.foreign_frames(), 0, "error frames are data, not foreign");
}

#[test]
#[ignore = "needs vcan0: run through tests/vcan/cargo-test.sh"]
fn the_recorder_logs_injected_error_frames_and_log_info_counts_them() {
    let dir = scratch("record-errors");
    let log = dir.join("errors.mcap");
    let iface = vcan0();
    let mut rec = lfd_system_tests::start_recorder(
        &dir,
        &log,
        &[
            "--iface",
            &iface,
            "--kind",
            "demonstration",
            "--task",
            "positioning",
            "--duration-s",
            "2",
            "--quiet",
        ],
    )
    .expect("recorder");
    let tx = CanSocket::open(&iface).expect("tx socket");
    tx.send_error_frame(class::BUS_OFF, [0; 8])
        .expect("bus off");
    tx.send_error_frame(class::LOST_ARBITRATION, [3, 0, 0, 0, 0, 0, 0, 0])
        .expect("lost arbitration");
    tx.send_error_frame(
        class::CONTROLLER,
        [0, controller::RX_WARNING, 0, 0, 0, 0, 0, 0],
    )
    .expect("warning");
    let st = wait_timeout(&mut rec, "lfd-record", Duration::from_secs(60)).expect("ends");
    assert!(st.success(), "see {}", dir.display());
    let path = log.to_string_lossy().into_owned();
    let (code, out, err) = run_status("lfd", &["log", "info", &path]).expect("info");
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains(
            "can errors  bus_off=1 controller=1 controller_rx_warning=1 lost_arbitration=1"
        ),
        "{out}"
    );
}

#[test]
#[ignore = "needs vcan0: run through tests/vcan/cargo-test.sh"]
fn lfd_run_on_vcan_caps_commands_and_holds_on_bus_off() {
    let dir = scratch("run-caps");
    let iface = vcan0();
    let sim = start_sim(&dir);
    let log = dir.join("run.mcap");
    let bundle = repo().join("fixtures/bundles/positioning-small.lfdb");
    let (l, b) = (
        log.to_string_lossy().into_owned(),
        bundle.to_string_lossy().into_owned(),
    );
    let mut run = spawn(
        &dir,
        "lfd-run",
        &[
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
            "--max-speed-mps",
            "0.3",
            "--max-turn-radps",
            "0.4",
            "--max-duration-s",
            "6",
            "--quiet",
        ],
    )
    .expect("lfd-run");
    std::thread::sleep(Duration::from_secs(3));
    let tx = CanSocket::open(&iface).expect("tx socket");
    tx.send_error_frame(class::BUS_OFF, [0; 8])
        .expect("bus off");
    let code = wait_timeout(&mut run, "lfd-run", Duration::from_secs(120))
        .expect("ends")
        .code();
    stop(sim, "lfd-rmp-sim");
    assert_eq!(code, Some(0), "see {}", dir.display());
    let profile = lfd_rmp::RobotProfile::rmp200();
    let v_max = (0.3 * profile.velocity_command_counts_per_mps).ceil() as i16;
    let w_max = (0.4 * profile.turn_command_counts_per_radps).ceil() as i16;
    let mut tx_frames = Vec::new();
    let mut errors = 0;
    let mut bus_error_holds = 0;
    let mut held_steps = 0;
    for rec in LogReader::open(&log).expect("log") {
        match rec.expect("record") {
            LogRecord::Can {
                dir: Direction::Tx,
                frame,
                ..
            } => tx_frames.push(frame),
            LogRecord::Json { channel, value, .. } => {
                if channel == lfd_log::CAN_ERROR_TOPIC {
                    errors += 1;
                } else if value["event"] == "inputs_stale" && value["reason"] == "bus_error" {
                    bus_error_holds += 1;
                } else if channel == "/policy/step"
                    && value["mode"] == "hold"
                    && (value["reason"] == "bus_error" || bus_error_holds > 0)
                {
                    // A hold step after the bus-off: its reason is bus_error,
                    // or the reason of a hold already running when the
                    // bus-off came (a status gap in a loaded VM).
                    held_steps += 1;
                }
            }
            _ => {}
        }
    }
    let v = |f: &CanFrame| i16::from_be_bytes([f.data[0], f.data[1]]);
    let w = |f: &CanFrame| i16::from_be_bytes([f.data[2], f.data[3]]);
    assert!(tx_frames.iter().any(|f| v(f) > v_max / 2), "it drove");
    assert!(
        tx_frames
            .iter()
            .all(|f| v(f).abs() <= v_max && w(f).abs() <= w_max)
    );
    assert_eq!(errors, 1, "the bus-off frame is on /can/error");
    assert_eq!(bus_error_holds, 1);
    assert!(held_steps >= 1, "zero commands while held");
}
