//! Helpers for the workspace-level tests: finding the built binaries,
//! spawning them, waiting on files and processes with deadlines, and reading
//! their JSON outputs.
//!
//! The vcan suite (`tests/vcan_*.rs`) needs real SocketCAN interfaces
//! `vcan0`/`vcan1`. Its tests are `#[ignore]`d for a plain `cargo test`; the
//! project's test command (`tests/run-all.sh`) runs them with `--ignored`
//! where the kernel has vcan, or inside the small VM of `tests/vcan/vm.sh`.
//! Nothing here is used by the product.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// Directory holding the workspace's built binaries: `$LFD_BIN_DIR`, or the
/// profile directory this test executable was built into.
pub fn bin_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("LFD_BIN_DIR") {
        return PathBuf::from(d);
    }
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> or target/<profile>/<bin> -> target/<profile>
    let dir = exe.parent().expect("executable dir");
    if dir.file_name().is_some_and(|n| n == "deps") {
        dir.parent().expect("target dir").to_path_buf()
    } else {
        dir.to_path_buf()
    }
}

/// Path of a workspace binary, failing loudly if it was not built.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "binary {} not built: run `cargo build --release --bins` first (or set LFD_BIN_DIR)",
        p.display()
    );
    p
}

/// A fresh scratch directory for one test, under `$LFD_TEST_OUT` (writable in
/// the VM) or the system temp dir.
pub fn scratch(test: &str) -> PathBuf {
    let base = std::env::var_os("LFD_TEST_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let d = base.join(format!("lfd-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}

/// Spawns a binary with arguments, stdout/stderr to files in `dir`.
pub fn spawn(dir: &Path, name: &str, args: &[&str]) -> Result<Child> {
    let out = std::fs::File::create(dir.join(format!("{name}.stdout")))?;
    let err = std::fs::File::create(dir.join(format!("{name}.stderr")))?;
    Command::new(bin(name))
        .args(args)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .with_context(|| format!("spawn {name}"))
}

/// Starts `lfd-record` writing `log` with the further `args`, and waits until
/// it is recording: it opens every interface before it creates
/// `<log>.partial`, so the file's existence means no frame will be missed.
pub fn start_recorder(dir: &Path, log: &Path, args: &[&str]) -> Result<Child> {
    let out = log.to_str().context("log path is not UTF-8")?;
    let mut all = vec!["--out", out];
    all.extend_from_slice(args);
    let child = spawn(dir, "lfd-record", &all)?;
    wait_for_file(&lfd_log::partial_path(log), Duration::from_secs(60))?;
    Ok(child)
}

/// Runs a binary to completion and returns its stdout, failing with its
/// stderr when it exits non-zero.
pub fn run_ok(name: &str, args: &[&str]) -> Result<String> {
    let out = Command::new(bin(name))
        .args(args)
        .stdin(Stdio::null())
        .output()?;
    if !out.status.success() {
        bail!(
            "{name} {args:?} failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(String::from_utf8(out.stdout)?)
}

/// Runs a binary to completion: (exit code, stdout, stderr).
pub fn run_status(name: &str, args: &[&str]) -> Result<(i32, String, String)> {
    let out = Command::new(bin(name))
        .args(args)
        .stdin(Stdio::null())
        .output()?;
    Ok((
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

/// Sends a signal to a child.
pub fn signal(child: &Child, sig: i32) {
    // SAFETY: kill on a pid we spawned.
    unsafe { libc::kill(child.id() as i32, sig) };
}

/// Waits for a child with a deadline; kills it and fails on timeout.
pub fn wait_timeout(child: &mut Child, what: &str, timeout: Duration) -> Result<ExitStatus> {
    let start = Instant::now();
    loop {
        if let Some(st) = child.try_wait()? {
            return Ok(st);
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            bail!("{what} did not exit within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until `path` exists (a process signalling readiness by creating it).
pub fn wait_for_file(path: &Path, timeout: Duration) -> Result<()> {
    let start = Instant::now();
    while !path.exists() {
        if start.elapsed() > timeout {
            bail!("{} did not appear within {timeout:?}", path.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parse {}", path.display()))
}

/// The first vcan interface of the suite (`$LFD_VCAN0`, default `vcan0`).
pub fn vcan0() -> String {
    std::env::var("LFD_VCAN0").unwrap_or_else(|_| "vcan0".into())
}

/// The second vcan interface (`$LFD_VCAN1`, default `vcan1`).
pub fn vcan1() -> String {
    std::env::var("LFD_VCAN1").unwrap_or_else(|_| "vcan1".into())
}
