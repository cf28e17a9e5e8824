//! Hostile and unlucky input to the offline commands (issue 15): inputs that
//! are not regular files, SIGTERM mid-conversion, closed stdout pipes,
//! unbounded counts and text sizes, empty conversions, profile mismatches,
//! a full disk, and error wording.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use lfd_log::{Direction, LogMetadata, LogWriter, WriterOptions};
use lfd_rmp::{CanFrame, RobotProfile};

use lfd_testkit::ScratchDir;

/// This file's scratch directories (`lfd-testkit`).
struct TempDir(ScratchDir);

impl TempDir {
    fn new(name: &str) -> Self {
        let d = ScratchDir::new(&format!("cli-hostile-{name}"));
        Self(d)
    }
}

impl std::ops::Deref for TempDir {
    type Target = ScratchDir;
    fn deref(&self) -> &ScratchDir {
        &self.0
    }
}

/// Names in the directory that look like temporaries (hidden files).
fn hidden(t: &TempDir) -> Vec<String> {
    t.names()
        .into_iter()
        .filter(|n| n.starts_with('.') || n.contains(".tmp"))
        .collect()
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixture(rel: &str) -> String {
    root().join(rel).display().to_string()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

fn spawn(args: &[&str], stdout: Stdio) -> Child {
    Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::piped())
        .spawn()
        .expect("run lfd")
}

/// Waits for `child` at most `deadline`; a command still running then is
/// killed and the test fails: it hung.
fn finish(mut child: Child, deadline: Duration, what: &str) -> Output {
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "{what} hung (killed after {deadline:?}): {}",
                text(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().expect("output")
}

fn lfd(args: &[&str]) -> Output {
    finish(
        spawn(args, Stdio::piped()),
        Duration::from_secs(300),
        &args.join(" "),
    )
}

fn mkfifo(path: &Path) {
    let st = Command::new("mkfifo").arg(path).status().expect("mkfifo");
    assert!(st.success(), "mkfifo failed");
}

/// A log of `frames` CAN frames and no `/episode` event (a capture from
/// another tool looks like this).
fn log_without_episodes(path: &Path, frames: u32) {
    let meta = LogMetadata::for_this_build(RobotProfile::builtin("rmp200").expect("profile"));
    let mut w = LogWriter::create(path, &meta, WriterOptions::default()).expect("create");
    let iface = w.add_interface("can0");
    let frame = CanFrame::new(0x500, &[0; 8]).expect("frame");
    let t0 = 1_000_000_000u64;
    for i in 0..u64::from(frames) {
        let t = t0 + i * 1_000_000;
        w.write_can(Direction::Rx, iface, t, &frame).expect("write");
        if i % 1000 == 0 {
            w.tick(t).expect("tick");
        }
    }
    w.finish().expect("finish");
}

// Item 6: inputs that are not regular files.
#[test]
fn convert_refuses_fifos_with_or_without_a_writer_and_does_not_hang() {
    let t = TempDir::new("fifo");
    let fifo = t.path("pipe.mcap");
    mkfifo(&fifo);
    let out = t.path("out.parquet");
    let args = [
        "convert",
        p(&fifo),
        "--task",
        "positioning",
        "--out",
        p(&out),
    ];
    let r = finish(
        spawn(&args, Stdio::piped()),
        Duration::from_secs(20),
        "convert of a FIFO without a writer",
    );
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains(p(&fifo)) && err.contains("FIFO"), "{err}");
    // Now with a writer holding the FIFO open and data in it.
    let mut writer = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&fifo)
        .expect("open the FIFO read-write (never blocks on Linux)");
    std::io::Write::write_all(&mut writer, b"\x89MCAP0\r\n").expect("write into the FIFO");
    let r = finish(
        spawn(&args, Stdio::piped()),
        Duration::from_secs(20),
        "convert of a FIFO with a writer",
    );
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("FIFO"), "{err}");
    drop(writer);
    assert!(!out.exists());
    assert!(hidden(&t).is_empty(), "left behind: {:?}", hidden(&t));
    // A directory is refused too (it used to fail deep in the reader).
    let r = lfd(&[
        "convert",
        p(t.root()),
        "--task",
        "positioning",
        "--out",
        p(&out),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(text(&r.stderr).contains("directory"), "{}", text(&r.stderr));
}

// Item 6: SIGTERM during a conversion leaves no temporary.
#[test]
fn sigterm_during_convert_leaves_no_temporary() {
    let t = TempDir::new("sigterm");
    let log = t.path("big.mcap");
    log_without_episodes(&log, 1_500_000);
    let out = t.path("out.parquet");
    let mut signalled = 0;
    for _attempt in 0..5 {
        let child = spawn(
            &[
                "convert",
                p(&log),
                "--task",
                "positioning",
                "--out",
                p(&out),
            ],
            Stdio::piped(),
        );
        // Wait until its temporary exists, then stop it.
        let start = Instant::now();
        let mut seen = false;
        while start.elapsed() < Duration::from_secs(30) {
            if hidden(&t).iter().any(|n| n.starts_with(".out.parquet.")) {
                seen = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if seen {
            // SAFETY-free: `kill` is an external command.
            let st = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status()
                .expect("kill");
            assert!(st.success());
        }
        let r = finish(child, Duration::from_secs(30), "convert after SIGTERM");
        if seen && r.status.signal() == Some(15) {
            signalled += 1;
            assert!(
                hidden(&t).is_empty(),
                "left behind after SIGTERM: {:?}",
                hidden(&t)
            );
            assert!(!out.exists());
        }
        if signalled >= 2 {
            break;
        }
    }
    assert!(
        signalled >= 1,
        "never caught the conversion while its temporary existed"
    );
}

// Item 7: a closed stdout ends a printing command quietly.
#[test]
fn a_closed_stdout_ends_commands_quietly() {
    let t = TempDir::new("pipe");
    let out = t.path("d.parquet");
    let log = fixture("fixtures/logs/demo-positioning.mcap");
    let bundle = fixture("fixtures/bundles/positioning-small.lfdb");
    let demo = fixture("fixtures/datasets/demo-positioning.parquet");
    let train = t.path("t.parquet");
    let cases: Vec<Vec<&str>> = vec![
        vec!["convert", &log, "--task", "positioning", "--out", p(&out)],
        vec![
            "convert",
            &log,
            "--task",
            "positioning",
            "--out",
            p(&out),
            "--json",
        ],
        vec!["eval", &bundle, "--test-seed", "1", "--goals", "1"],
        vec![
            "eval",
            &bundle,
            "--test-seed",
            "1",
            "--goals",
            "1",
            "--json",
        ],
        vec!["apply", &demo, "--out", p(&train)],
    ];
    for args in cases {
        let mut child = spawn(&args, Stdio::piped());
        // Close the read end before the command prints.
        drop(child.stdout.take());
        let r = finish(child, Duration::from_secs(300), &args.join(" "));
        let err = text(&r.stderr);
        assert_eq!(r.status.code(), Some(0), "{args:?}: {err}");
        assert!(
            !err.contains("panicked") && !err.contains("failed printing"),
            "{args:?}: {err}"
        );
    }
}

// Item 8: bounds on counts and on text inputs.
#[test]
fn goal_counts_and_text_inputs_are_bounded() {
    let bundle = fixture("fixtures/bundles/positioning-small.lfdb");
    for goals in ["100000000000", "10001", "0"] {
        let r = lfd(&["eval", &bundle, "--test-seed", "1", "--goals", goals]);
        let err = text(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "--goals {goals}: {err}");
        assert!(err.contains("--goals") && err.contains("10000"), "{err}");
    }
    let t = TempDir::new("bounds");
    let demo = fixture("fixtures/datasets/demo-positioning.parquet");
    let out = t.path("t.parquet");
    let start = Instant::now();
    let r = lfd(&["apply", &demo, "-a", "/dev/zero", "--out", p(&out)]);
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(
        err.contains("/dev/zero") && err.contains("not a regular file"),
        "{err}"
    );
    assert!(start.elapsed() < Duration::from_secs(30));
    // A regular file above the limit (sparse: nothing is really written).
    let big = t.path("big.toml");
    std::fs::File::create(&big)
        .and_then(|f| f.set_len(lfd_fs::TEXT_INPUT_LIMIT_BYTES + 1))
        .expect("sparse file");
    for flag in ["-a", "--operators"] {
        let r = lfd(&["apply", &demo, flag, p(&big), "--out", p(&out)]);
        let err = text(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{err}");
        assert!(
            err.contains(p(&big)) && err.contains("larger than"),
            "{err}"
        );
    }
    // A robot profile is a hand-written text input too.
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(["log", "decode", "--profile", "/dev/zero"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run");
    drop(child.stdin.take());
    let r = finish(child, Duration::from_secs(20), "decode --profile /dev/zero");
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("/dev/zero"), "{err}");
    assert!(!out.exists());
}

// Item 14: a conversion that produces no step fails and says why.
#[test]
fn a_conversion_without_steps_fails_and_says_why() {
    let t = TempDir::new("empty");
    let log = t.path("capture.mcap");
    log_without_episodes(&log, 500);
    let out = t.path("d.parquet");
    let r = lfd(&[
        "convert",
        p(&log),
        "--task",
        "positioning",
        "--out",
        p(&out),
    ]);
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains(p(&out)), "{err}");
    assert!(err.contains("no `/episode` events"), "{err}");
    assert!(err.contains("500 CAN frames"), "{err}");
    assert!(err.contains("lfd log import-candump"), "{err}");
    assert!(!out.exists());
    assert!(hidden(&t).is_empty(), "left behind: {:?}", hidden(&t));
}

// Item 15: a bundle for rmp100 is refused on the rmp200 simulator.
#[test]
fn eval_refuses_a_bundle_of_another_robot_profile() {
    let t = TempDir::new("profile");
    let train = t.path("t.parquet");
    let fit = t.path("f.json");
    let b100 = t.path("b100.lfdb");
    let demo = fixture("fixtures/datasets/demo-positioning.parquet");
    for args in [
        vec!["apply", &demo, "--out", p(&train)],
        vec!["fit", p(&train), "--out", p(&fit)],
        vec![
            "export",
            p(&train),
            "--fit",
            p(&fit),
            "--out",
            p(&b100),
            "--robot-profile",
            "rmp100",
        ],
    ] {
        let r = lfd(&args);
        assert!(r.status.success(), "{args:?}: {}", text(&r.stderr));
    }
    let r = lfd(&["eval", p(&b100), "--test-seed", "1", "--goals", "1"]);
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("rmp100") && err.contains("rmp200"), "{err}");
    let r = lfd(&[
        "eval",
        p(&b100),
        "--test-seed",
        "1",
        "--goals",
        "1",
        "--profile",
        "rmp100",
    ]);
    assert!(r.status.success(), "{}", text(&r.stderr));
}

// Item 16: each fact once, JSON errors for --json, usage errors.
#[test]
fn errors_say_each_fact_once_and_json_commands_print_a_json_error() {
    let t = TempDir::new("words");
    let out = t.path("x.parquet");
    let r = lfd(&[
        "convert",
        "/nonexistent.mcap",
        "--task",
        "positioning",
        "--out",
        p(&out),
    ]);
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert_eq!(err.matches("/nonexistent.mcap").count(), 1, "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(!err.contains("os error"), "{err}");
    assert!(r.stdout.is_empty(), "no --json, nothing on stdout");
    // With --json the same error is also a JSON object on stdout.
    let r = lfd(&[
        "convert",
        "/nonexistent.mcap",
        "--task",
        "positioning",
        "--out",
        p(&out),
        "--json",
    ]);
    assert_eq!(r.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).expect("a JSON error object");
    let msg = v["error"].as_str().expect("error string");
    assert!(msg.contains("/nonexistent.mcap"), "{msg}");
    let r = lfd(&["fit", "/nonexistent.parquet", "--out", p(&out), "--json"]);
    assert_eq!(r.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).expect("a JSON error object");
    assert!(
        v["error"]
            .as_str()
            .is_some_and(|m| m.contains("/nonexistent.parquet"))
    );
    // An output in a missing directory names the output, not a temporary.
    let bad_out = t.path("no/such/dir/d.parquet");
    let log = fixture("fixtures/logs/demo-positioning.mcap");
    let r = lfd(&[
        "convert",
        &log,
        "--task",
        "positioning",
        "--out",
        p(&bad_out),
    ]);
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains(p(&bad_out)) && !err.contains(".tmp"), "{err}");
}

// Items 2/3 with a real full disk: a small tmpfs (needs root to mount;
// the message says when it cannot, and the injected-failure unit test in
// lfd-dataset covers the same path without root).
#[test]
fn convert_on_a_full_disk_removes_its_temporary_and_says_so() {
    let t = TempDir::new("full");
    let mnt = t.path("small");
    std::fs::create_dir_all(&mnt).expect("mount point");
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=16k", "tmpfs", p(&mnt)])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (not root)");
        return;
    }
    let out = mnt.join("d.parquet");
    let log = fixture("fixtures/logs/demo-positioning.mcap");
    let r = lfd(&["convert", &log, "--task", "positioning", "--out", p(&out)]);
    let left: Vec<String> = std::fs::read_dir(&mnt)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    let _ = Command::new("umount").arg(p(&mnt)).status();
    let err = text(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(
        err.contains(p(&out)) && err.contains("disk is full"),
        "{err}"
    );
    assert!(!err.contains(".tmp"), "names the temporary: {err}");
    assert!(left.is_empty(), "left on the full disk: {left:?}");
}

// Items 2/3: a temporary left by a killed conversion (kill -9: no cleanup
// could run) is removed by the next conversion of the same output; a link
// planted at a temporary name is never followed.
#[test]
fn a_killed_conversions_temporary_is_cleaned_and_planted_links_are_not_followed() {
    let t = TempDir::new("stale");
    let out = t.path("d.parquet");
    // pid 2^22+7 is above Linux's pid_max default: never running.
    let stale = t.path(".d.parquet.4194311.0.tmp");
    std::fs::write(&stale, b"half a dataset").expect("stale temporary");
    let victim = t.path("victim.txt");
    std::fs::write(&victim, b"precious").expect("victim");
    // The old fixed name, and the next names this process could pick.
    std::os::unix::fs::symlink(&victim, t.path(".d.parquet.tmp-1")).expect("plant");
    let log = fixture("fixtures/logs/demo-positioning.mcap");
    let r = lfd(&["convert", &log, "--task", "positioning", "--out", p(&out)]);
    assert!(r.status.success(), "{}", text(&r.stderr));
    assert!(
        !stale.exists(),
        "the dead process's temporary is still there"
    );
    assert_eq!(std::fs::read(&victim).expect("victim"), b"precious");
    assert!(out.exists());
}
