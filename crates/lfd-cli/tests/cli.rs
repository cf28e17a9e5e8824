//! The `lfd` binary end to end: `lfd log` subcommands, their output, exit
//! codes and error messages.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use lfd_log::{
    Direction, LogMetadata, LogWriter, WriterOptions, format_candump_line, partial_path,
};
use lfd_rmp::{CanFrame, RobotProfile};

use lfd_testkit::ScratchDir;

/// This file's scratch directories (`lfd-testkit`).
struct TempDir(ScratchDir);

impl TempDir {
    fn new(name: &str) -> Self {
        let d = ScratchDir::new(&format!("cli-{name}"));
        Self(d)
    }
}

impl std::ops::Deref for TempDir {
    type Target = ScratchDir;
    fn deref(&self) -> &ScratchDir {
        &self.0
    }
}

fn lfd(args: &[&str], stdin: Option<&[u8]>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn lfd");
    {
        let mut pipe = child.stdin.take().expect("stdin");
        if let Some(bytes) = stdin {
            pipe.write_all(bytes).expect("write stdin");
        }
    }
    child.wait_with_output().expect("wait")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

/// A small finished log: 3 s of frames at 1 kHz, plus its crashed twin (a
/// copy of the .partial taken after 2.5 s).
fn write_log(dir: &TempDir) -> (PathBuf, PathBuf) {
    let path = dir.path("run.mcap");
    let crashed = dir.path("crashed.mcap.partial");
    let meta = LogMetadata::for_this_build(RobotProfile::rmp200());
    let mut w = LogWriter::create(&path, &meta, WriterOptions::default()).expect("create");
    let iface = w.add_interface("can0");
    let t0 = 1_700_000_000_000_000_000u64;
    for i in 0..3_000u64 {
        let t = t0 + i * 1_000_000;
        let f = CanFrame::with_data(0x400 + (i % 8) as u16, i.to_be_bytes());
        w.write_can(Direction::Rx, iface, t, &f).expect("write");
        w.tick(t).expect("tick");
        if i == 2_500 {
            std::fs::copy(partial_path(&path), &crashed).expect("copy");
        }
    }
    w.finish().expect("finish");
    (path, crashed)
}

#[test]
fn info_text_and_json() {
    let dir = TempDir::new("info");
    let (log, crashed) = write_log(&dir);
    let out = lfd(&["log", "info", p(&log)], None);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(
        s.contains("/can/rx") && s.contains("3000") && s.contains("complete"),
        "{s}"
    );

    let out = lfd(&["log", "info", "--json", p(&log)], None);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["messages"], 3_000);
    assert_eq!(v["complete"], true);
    assert!((v["duration_s"].as_f64().expect("duration") - 2.999).abs() < 1e-6);

    // An unfinished log: readable part shown, exit code 3.
    let out = lfd(&["log", "info", p(&crashed)], None);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stdout));
    assert!(text(&out.stdout).contains("INCOMPLETE"));

    // A missing file: exit 1, the message names it.
    let out = lfd(&["log", "info", p(&dir.path("nope.mcap"))], None);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("nope.mcap"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn recover_then_info() {
    let dir = TempDir::new("recover");
    let (_, crashed) = write_log(&dir);
    let fixed = dir.path("fixed.mcap");
    let out = lfd(&["log", "recover", p(&crashed), p(&fixed), "--json"], None);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let n = v["messages"]["/can/rx"].as_u64().expect("count");
    assert!((1_500..=2_501).contains(&n), "{n}");
    let out = lfd(&["log", "info", "--json", p(&fixed)], None);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["messages"].as_u64(), Some(n));

    // Garbage input: exit 1, named, for recover and info alike.
    let junk = dir.path("junk.bin");
    std::fs::write(&junk, b"junk").expect("write");
    let out = lfd(&["log", "info", p(&junk)], None);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("junk.bin"),
        "{}",
        text(&out.stderr)
    );
    let out = lfd(&["log", "recover", p(&junk), p(&dir.path("o.mcap"))], None);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("junk.bin"));
}

#[test]
fn decode_stdin_to_json_lines() {
    let input = "\
(1436509052.249713) can0 401#FFF9000FFFFF0009
(1436509052.249800) can0 414#0102
garbage line here
(1436509052.249900) can0 402#0102

(1436509052.250000) can0 413#00A4FF90000D0002
(1436509052.250100) can0 12345678#00
";
    let out = lfd(&["log", "decode"], Some(input.as_bytes()));
    assert!(out.status.success(), "{}", text(&out.stderr));
    let lines: Vec<serde_json::Value> = text(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(lines.len(), 6);
    assert_eq!(lines[0]["message"], "attitude");
    let pitch_deg = lines[0]["pitch_rad"].as_f64().expect("pitch").to_degrees();
    assert!((pitch_deg + 0.897).abs() < 0.13, "{pitch_deg}");
    assert_eq!(lines[0]["time_ns"], 1_436_509_052_249_713_000u64);
    assert_eq!(lines[0]["iface"], "can0");
    assert_eq!(lines[1]["error_kind"], "unknown_id");
    assert_eq!(lines[1]["id"], "0x414");
    assert_eq!(lines[2]["line"], 3);
    assert!(lines[2]["error"].is_string());
    assert_eq!(lines[3]["error_kind"], "short_frame");
    assert_eq!(lines[4]["message"], "command");
    assert_eq!(lines[4]["velocity_counts"], 164);
    assert!((lines[4]["velocity_mps"].as_f64().expect("v") - 164.0 / 328.8).abs() < 1e-3);
    assert!(
        lines[4]["config"]
            .as_str()
            .expect("config")
            .contains("Gain")
    );
    assert_eq!(lines[5]["error_kind"], "extended_id");
    assert!(
        text(&out.stderr).contains("2 messages"),
        "{}",
        text(&out.stderr)
    );

    // Profiles: built-in rmp100 scales differ; a bad name is a clear error.
    let line = b"(1.0) can0 402#014C000000000000\n";
    let a = lfd(&["log", "decode", "--profile", "rmp200"], Some(line));
    let b = lfd(&["log", "decode", "--profile", "rmp100"], Some(line));
    let va: serde_json::Value = serde_json::from_slice(&a.stdout).expect("json");
    let vb: serde_json::Value = serde_json::from_slice(&b.stdout).expect("json");
    assert!((va["left_wheel_mps"].as_f64().expect("v") - 1.0).abs() < 1e-9);
    assert!((vb["left_wheel_mps"].as_f64().expect("v") - 332.0 / 401.0).abs() < 1e-9);
    let bad = lfd(&["log", "decode", "--profile", "rmp9000"], Some(line));
    assert_eq!(bad.status.code(), Some(1));
    assert!(text(&bad.stderr).contains("rmp9000"));
    let dir = TempDir::new("decode-profile");
    let toml = dir.path("mine.toml");
    std::fs::write(
        &toml,
        "name = \"mine\"\nwheel_speed_counts_per_mps = 166.0\n",
    )
    .expect("write");
    let c = lfd(&["log", "decode", "--profile", p(&toml)], Some(line));
    let vc: serde_json::Value = serde_json::from_slice(&c.stdout).expect("json");
    assert!((vc["left_wheel_mps"].as_f64().expect("v") - 2.0).abs() < 1e-9);
}

#[test]
fn import_and_export_candump() {
    let dir = TempDir::new("candump");
    let mut lines = Vec::new();
    for i in 0..100u64 {
        let f = CanFrame::with_data(0x400 + (i % 8) as u16, i.to_le_bytes());
        lines.push(format_candump_line(
            1_436_509_052_000_000_000 + i * 1_000_000,
            "can0",
            &f,
        ));
    }
    let mut input = lines.join("\n");
    input.push('\n');
    let clean = dir.path("clean.log");
    std::fs::write(&clean, &input).expect("write");
    let log = dir.path("clean.mcap");
    let out = lfd(
        &[
            "log",
            "import-candump",
            p(&clean),
            p(&log),
            "--profile",
            "rmp100",
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    assert!(
        text(&out.stdout).contains("100 frames"),
        "{}",
        text(&out.stdout)
    );
    let back = dir.path("back.log");
    let out = lfd(&["log", "export-candump", p(&log), p(&back)], None);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // Export marks each line's direction as `candump -x` does (all received).
    let marked: String = input.lines().map(|l| format!("{l} R\n")).collect();
    assert_eq!(std::fs::read_to_string(&back).expect("read"), marked);
    let out = lfd(&["log", "info", "--json", p(&log)], None);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["metadata"]["lfd"]["profile_name"], "rmp100");

    // Garbage lines: still imported, exit 3, the report shows the line.
    let dirty = dir.path("dirty.log");
    std::fs::write(&dirty, format!("{input}nonsense\n")).expect("write");
    let out = lfd(
        &[
            "log",
            "import-candump",
            p(&dirty),
            p(&dir.path("dirty.mcap")),
            "--json",
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(3));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["frames"], 100);
    assert_eq!(v["first_garbage"][0]["line"], 101);
}

#[test]
fn usage_errors_and_help() {
    let out = lfd(&["log", "frobnicate"], None);
    assert_eq!(out.status.code(), Some(2));
    let out = lfd(&["log", "decode", "--help"], None);
    assert!(out.status.success());
    assert!(text(&out.stdout).contains("candump -L can0 | lfd log decode"));
    let out = lfd(&["--help"], None);
    assert!(text(&out.stdout).contains("Exit codes"));
}
