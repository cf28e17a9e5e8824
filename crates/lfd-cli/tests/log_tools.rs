//! `lfd log ...` with hostile and unlucky input, through the built binary: a
//! closed stdout ends quietly, pipes and FIFOs are refused without hanging,
//! an output that is the input is refused, non-zero 0x412 frames are not a
//! shutdown, and a candump capture marked with episodes converts to a
//! dataset.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use lfd_testkit::ScratchDir;

/// This file's scratch directories (`lfd-testkit`).
struct TempDir(ScratchDir);

impl TempDir {
    fn new(name: &str) -> Self {
        let d = ScratchDir::new(&format!("cli-logtools-{name}"));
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
            // A command that refuses its input exits without reading it.
            let _ = pipe.write_all(bytes);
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

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// Runs `lfd` with a stdout whose reading end is already closed, and
/// `stdin` fed in; returns (exit code, stderr).
fn with_closed_stdout(args: &[&str], stdin: &[u8]) -> (Option<i32>, String) {
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn lfd");
    {
        let mut pipe = child.stdin.take().expect("stdin");
        let _ = pipe.write_all(stdin);
    }
    let out = child.wait_with_output().expect("wait");
    (out.status.code(), text(&out.stderr))
}

#[test]
fn a_closed_stdout_ends_quietly_with_exit_0() {
    let log = fixture("fixtures/logs/exec-positioning.mcap");
    let log = p(&log);
    let lines = "(1.000000) can0 400#0000000000000000\n".repeat(20_000);
    for args in [
        &["log", "info", log][..],
        &["log", "info", "--json", log],
        &["log", "export-candump", log, "-"],
        &["log", "decode"],
    ] {
        let (code, stderr) = with_closed_stdout(args, lines.as_bytes());
        assert_eq!(code, Some(0), "{args:?}: {stderr}");
        assert!(!stderr.contains("Broken pipe"), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn export_candump_to_stdout_marks_directions() {
    let log = fixture("fixtures/logs/exec-positioning.mcap");
    let r = lfd(&["log", "export-candump", p(&log), "-"], None);
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stderr));
    let out = text(&r.stdout);
    assert!(out.lines().all(|l| l.ends_with(" R") || l.ends_with(" T")));
    assert!(
        out.lines()
            .any(|l| l.contains(" 413#") && l.ends_with(" T")),
        "lfd-run's sends"
    );
    assert!(
        text(&r.stderr).starts_with("exported "),
        "{}",
        text(&r.stderr)
    );
}

#[test]
fn a_piped_stdin_and_a_fifo_are_refused_at_once() {
    let t = TempDir::new("pipes");
    let log = std::fs::read(fixture("fixtures/logs/exec-positioning.mcap")).expect("fixture");
    let out = t.path("out.mcap");
    // `cat log.mcap | lfd log recover /dev/stdin out.mcap`
    let r = lfd(&["log", "recover", "/dev/stdin", p(&out)], Some(&log));
    assert_eq!(r.status.code(), Some(1), "{}", text(&r.stdout));
    let err = text(&r.stderr);
    assert!(
        err.contains("/dev/stdin") && err.contains("not a regular file"),
        "{err}"
    );
    assert!(!out.exists());

    let fifo = t.path("pipe.mcap");
    let ok = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(ok.success());
    let start = Instant::now();
    for args in [
        vec!["log", "info", p(&fifo)],
        vec!["log", "recover", p(&fifo), p(&out)],
        vec!["log", "export-candump", p(&fifo), p(&t.path("e.log"))],
        vec!["log", "import-candump", p(&fifo), p(&t.path("i.mcap"))],
    ] {
        let r = lfd(&args, None);
        assert_eq!(r.status.code(), Some(1), "{args:?}");
        assert!(
            text(&r.stderr).contains("FIFO"),
            "{args:?}: {}",
            text(&r.stderr)
        );
    }
    assert!(start.elapsed() < Duration::from_secs(20), "nothing hung");
    assert_eq!(t.names(), vec!["pipe.mcap".to_string()]);
}

#[test]
fn candump_tools_refuse_an_output_that_is_their_input() {
    let t = TempDir::new("same");
    let x = t.path("x.mcap");
    std::fs::copy(fixture("fixtures/logs/exec-positioning.mcap"), &x).expect("copy");
    let before = std::fs::read(&x).expect("read");
    let r = lfd(&["log", "export-candump", p(&x), p(&x)], None);
    assert_eq!(r.status.code(), Some(1));
    assert!(text(&r.stderr).contains("same file"), "{}", text(&r.stderr));
    assert_eq!(std::fs::read(&x).expect("read"), before);

    let s = t.path("s.log");
    std::fs::write(&s, "(1.000000) can0 400#0000000000000000\n").expect("write");
    let r = lfd(&["log", "import-candump", p(&s), p(&s)], None);
    assert_eq!(r.status.code(), Some(1));
    assert!(text(&r.stderr).contains("same file"), "{}", text(&r.stderr));
    assert_eq!(
        std::fs::read_to_string(&s).expect("read"),
        "(1.000000) can0 400#0000000000000000\n"
    );
    assert_eq!(t.names(), vec!["s.log".to_string(), "x.mcap".to_string()]);
}

#[test]
fn only_the_all_zero_0x412_decodes_as_shutdown() {
    let r = lfd(
        &["log", "decode"],
        Some(b"(1.000000) can0 412#00000000018E0000\n(2.000000) can0 412#0000000000000000\n"),
    );
    assert_eq!(r.status.code(), Some(0));
    let out = text(&r.stdout);
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["error_kind"], "unknown_0x412_payload", "{out}");
    assert!(!lines[0].to_string().contains("\"shutdown\""), "{out}");
    assert_eq!(lines[1]["message"], "shutdown", "{out}");
}

#[test]
fn json_commands_print_an_error_object_and_name_a_non_mcap_file_once() {
    let t = TempDir::new("json-error");
    let empty = t.path("empty.mcap");
    std::fs::write(&empty, b"").expect("write");
    let r = lfd(&["log", "info", "--json", p(&empty)], None);
    assert_eq!(r.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).expect("a JSON error object");
    let e = v["error"].as_str().expect("error string");
    assert!(e.contains("not an MCAP file"), "{e}");
    let err = text(&r.stderr);
    assert_eq!(err.matches("empty.mcap").count(), 1, "{err}");
    assert!(!err.contains("not finished"), "{err}");
}

#[test]
fn an_imported_capture_marked_with_an_episode_converts_to_steps() {
    let t = TempDir::new("episodes");
    let demo = fixture("fixtures/logs/demo-positioning.mcap");
    // Where the demonstration is, relative to the first frame.
    let r = lfd(&["log", "info", "--json", p(&demo)], None);
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stderr));
    let info: serde_json::Value = serde_json::from_slice(&r.stdout).expect("json");
    let first = info["first_time_ns"].as_u64().expect("first time");
    let ep = &info["episodes"][0];
    let start_s = (ep["start_time_ns"].as_u64().expect("start") - first) as f64 * 1e-9;
    let end_s = (ep["stop_time_ns"].as_u64().expect("stop") - first) as f64 * 1e-9;

    // A capture from another tool: frames only, no episodes.
    let capture = t.path("capture.log");
    let r = lfd(&["log", "export-candump", p(&demo), p(&capture)], None);
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stderr));
    let range = format!("{start_s:.3}..{end_s:.3}");
    let imported = t.path("imported.mcap");
    let r = lfd(
        &[
            "log",
            "import-candump",
            p(&capture),
            p(&imported),
            "--task",
            "positioning",
            "--episode",
            &range,
            "--goal",
            "1.5,0.3,0.8",
        ],
        None,
    );
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stderr));
    assert!(
        text(&r.stdout).contains("1 episodes marked"),
        "{}",
        text(&r.stdout)
    );

    let steps = t.path("steps.parquet");
    let r = lfd(
        &[
            "convert",
            p(&imported),
            "--task",
            "positioning",
            "--out",
            p(&steps),
            "--json",
        ],
        None,
    );
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stderr));
    let report: serde_json::Value = serde_json::from_slice(&r.stdout).expect("json");
    let written = report["totals"]["steps_written"]
        .as_u64()
        .expect("steps_written");
    assert!(written > 0, "{report}");
    assert!(steps.exists());

    // An episode past the end is refused, and nothing is written.
    let r = lfd(
        &[
            "log",
            "import-candump",
            p(&capture),
            p(&t.path("late.mcap")),
            "--task",
            "positioning",
            "--episode",
            "100000..100001",
        ],
        None,
    );
    assert_eq!(r.status.code(), Some(1), "{}", text(&r.stdout));
    assert!(!t.path("late.mcap").exists());
    // --episode needs --task (a usage error).
    let r = lfd(
        &[
            "log",
            "import-candump",
            p(&capture),
            p(&t.path("u.mcap")),
            "--episode",
            "1..2",
        ],
        None,
    );
    assert_eq!(r.status.code(), Some(2));
}
