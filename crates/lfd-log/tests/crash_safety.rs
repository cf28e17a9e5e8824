//! Crash safety: copies of a `.partial` taken mid-write, truncations at many
//! offsets, a real `kill -9` of a writing process, damaged chunks, garbage.
//! Everything older than the last chunk interval must survive; nothing may
//! panic.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use common::{TempDir, meta, numbered_frame, read_frames};
use lfd_log::{Direction, LogError, LogWriter, WriterOptions, partial_path, recover};

const T0: u64 = 1_700_000_000_000_000_000;
const SEC: u64 = 1_000_000_000;

/// Writes frames at `period_ns` of log time with a tick after each, calling
/// `snapshot(i, t)` after frame `i`.
fn write_with_ticks(
    path: &Path,
    frames: u32,
    period_ns: u64,
    mut snapshot: impl FnMut(u32, u64, &Path),
) -> LogWriter {
    let mut w = LogWriter::create(path, &meta(), WriterOptions::default()).expect("create");
    let iface = w.add_interface("can0");
    for i in 0..frames {
        let t = T0 + u64::from(i) * period_ns;
        w.write_can(Direction::Rx, iface, t, &numbered_frame(i))
            .expect("write");
        w.tick(t).expect("tick");
        snapshot(i, t, &partial_path(path));
    }
    w
}

/// The recovered frames are exactly frames 0..n in order, n covering every
/// frame older than `must_have_before_ns`.
fn check_prefix(frames: &[(u32, u64)], must_have_before_ns: u64, context: &str) {
    for (k, (n, _)) in frames.iter().enumerate() {
        assert_eq!(*n as usize, k, "{context}: frame {k} is #{n}: not a prefix");
    }
    let last_t = frames.last().map_or(0, |f| f.1);
    assert!(
        frames.is_empty() && must_have_before_ns <= T0 || last_t + 1_000_000 >= must_have_before_ns,
        "{context}: last recovered frame at {} s, frames up to {} s were due",
        last_t.saturating_sub(T0) as f64 * 1e-9,
        must_have_before_ns.saturating_sub(T0) as f64 * 1e-9
    );
}

#[test]
fn copies_of_the_partial_taken_mid_write_recover_all_but_the_last_interval() {
    let dir = TempDir::new("mid-write");
    let path = dir.path("run.mcap");
    // 1 kHz for 4.5 s of log time; copy the partial at several instants.
    let copy_at = [700u32, 1_500, 2_999, 3_000, 3_001, 4_321];
    let mut copies = Vec::new();
    let w = write_with_ticks(&path, 4_500, 1_000_000, |i, t, partial| {
        if copy_at.contains(&i) {
            let copy = dir.path(&format!("copy-{i}.mcap.partial"));
            std::fs::copy(partial, &copy).expect("copy");
            copies.push((copy, t));
        }
    });
    w.finish().expect("finish");
    assert_eq!(copies.len(), copy_at.len());
    for (copy, t) in &copies {
        let out = copy.with_extension("recovered");
        let report = recover(copy, &out).expect("recover");
        assert!(!report.input_was_finished);
        assert!(report.stop_reason.is_some());
        let (frames, errors) = read_frames(&out);
        assert_eq!(errors, 0);
        assert_eq!(
            report.messages.get("/can/rx").copied().unwrap_or(0),
            frames.len() as u64
        );
        check_prefix(&frames, t.saturating_sub(SEC), &format!("copy at {t}"));
        // The metadata written before the first chunk is always there.
        let info = lfd_log::info(&out).expect("info");
        assert!(info.complete);
        assert_eq!(info.interfaces[&0], "can0");
        assert!(info.metadata.contains_key("lfd"));
    }
}

#[test]
fn truncation_at_many_offsets_never_panics_and_keeps_a_growing_prefix() {
    let dir = TempDir::new("truncate");
    let path = dir.path("run.mcap");
    // 500 Hz for 6 s: several chunks closed by tick.
    write_with_ticks(&path, 3_000, 2_000_000, |_, _, _| {})
        .finish()
        .expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    let (all, _) = read_frames(&path);
    assert_eq!(all.len(), 3_000);
    let mut offsets: Vec<usize> = (0..64).collect();
    offsets.extend((0..bytes.len()).step_by(bytes.len() / 150 + 1));
    offsets.push(bytes.len() - 1);
    offsets.push(bytes.len());
    let cut = dir.path("cut.mcap.partial");
    let out = dir.path("cut.mcap");
    let mut last_count = 0;
    for &n in &offsets {
        std::fs::write(&cut, &bytes[..n]).expect("write");
        match recover(&cut, &out) {
            Err(e) => {
                assert!(n < 8, "recover failed on a {n}-byte prefix: {e}");
                assert!(matches!(e, LogError::Corrupt { .. }), "{e}");
                assert!(e.to_string().contains("cut.mcap.partial"), "{e}");
            }
            Ok(report) => {
                let (frames, errors) = read_frames(&out);
                assert_eq!(
                    errors, 0,
                    "recovered log of a {n}-byte prefix reads with errors"
                );
                check_prefix(&frames, T0, &format!("cut at {n}"));
                assert!(
                    frames.len() >= last_count,
                    "cut at {n}: fewer frames than a shorter cut"
                );
                last_count = frames.len();
                assert_eq!(report.input_bytes, n as u64);
                assert!(report.bytes_lost <= n as u64);
            }
        }
    }
    assert_eq!(last_count, 3_000, "the whole file recovers everything");
}

#[test]
fn a_damaged_chunk_is_skipped_and_the_rest_recovered() {
    let dir = TempDir::new("damaged");
    let path = dir.path("run.mcap");
    write_with_ticks(&path, 4_000, 1_000_000, |_, _, _| {})
        .finish()
        .expect("finish");
    let mut bytes = std::fs::read(&path).expect("read");
    // Find the chunks: opcode 0x06, walk top-level records.
    let mut pos = 8usize;
    let mut chunks = Vec::new();
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().expect("8")) as usize;
        if bytes[pos] == 0x06 {
            chunks.push((pos, len));
        }
        if bytes[pos] == 0x0F {
            break;
        }
        pos += 9 + len;
    }
    assert!(
        chunks.len() >= 4,
        "expected a chunk per second, got {}",
        chunks.len()
    );
    let (at, len) = chunks[2];
    bytes[at + 9 + len - 10] ^= 0x5A; // inside the compressed records
    let bad = dir.path("bad.mcap");
    std::fs::write(&bad, &bytes).expect("write");

    // The reader reports the damage.
    let (_, errors) = read_frames(&bad);
    assert!(errors > 0);
    let info = lfd_log::info(&bad).expect("info");
    assert!(!info.complete && info.error.is_some(), "{info}");

    let out = dir.path("fixed.mcap");
    let report = recover(&bad, &out).expect("recover");
    assert_eq!(report.chunks_lost, 1, "{report}");
    assert!(report.input_was_finished);
    assert_eq!(report.lost_spans[0].offset, at as u64);
    let (frames, errors) = read_frames(&out);
    assert_eq!(errors, 0);
    assert!(
        frames.len() < 4_000 && frames.len() > 2_000,
        "{}",
        frames.len()
    );
    assert!(
        frames.iter().any(|f| f.0 == 3_999),
        "frames after the damage survive"
    );
    assert!(frames.windows(2).all(|w| w[0].0 < w[1].0));
}

#[test]
fn garbage_and_empty_inputs_are_errors_or_reports() {
    let dir = TempDir::new("garbage");
    let out = dir.path("out.mcap");
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty", vec![]),
        ("short", b"\x89MC".to_vec()),
        ("text", b"this is not an mcap file at all\n".repeat(10)),
        ("magic+garbage", {
            let mut v = mcap::MAGIC.to_vec();
            v.extend((0..5000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
            v
        }),
        ("magic+huge length", {
            let mut v = mcap::MAGIC.to_vec();
            v.push(0x06);
            v.extend(u64::MAX.to_le_bytes());
            v
        }),
        ("magic+attachment stub", {
            let mut v = mcap::MAGIC.to_vec();
            let body = [0u8; 32];
            v.push(0x09);
            v.extend((body.len() as u64).to_le_bytes());
            v.extend(body);
            v
        }),
    ];
    for (name, bytes) in cases {
        let input = dir.path(&format!("{}.mcap", name.replace(['+', ' '], "-")));
        std::fs::write(&input, &bytes).expect("write");
        match recover(&input, &out) {
            Ok(report) => {
                assert!(
                    bytes.starts_with(mcap::MAGIC),
                    "{name}: accepted without magic"
                );
                assert!(
                    report.stop_reason.is_some() || report.skipped_spans > 0,
                    "{name}"
                );
                let (_, errors) = read_frames(&out);
                assert_eq!(errors, 0, "{name}");
            }
            Err(e) => {
                assert!(!bytes.starts_with(mcap::MAGIC), "{name}: {e}");
                assert!(
                    e.to_string()
                        .contains(input.file_name().and_then(|s| s.to_str()).unwrap_or("?"))
                );
            }
        }
        // The reader and info never panic either.
        let _ = read_frames_lenient(&input);
        let _ = lfd_log::info(&input);
    }
    let e = recover(&dir.path("missing.mcap"), &out)
        .expect_err("must fail")
        .to_string();
    assert!(e.contains("missing.mcap"), "{e}");
    let same = dir.path("same.mcap");
    std::fs::write(&same, mcap::MAGIC).expect("write");
    assert!(recover(&same, &same).is_err());
}

fn read_frames_lenient(path: &Path) -> usize {
    lfd_log::LogReader::open(path).map_or(0, |r| r.count())
}

/// The child side of the kill test: writes numbered frames stamped with the
/// real clock, ticking, until killed. Runs only when the parent sets
/// `LFD_KILL_CHILD_LOG`.
#[test]
#[ignore = "run by kill_9_loses_at_most_the_last_interval"]
fn kill_child_writer() {
    let Ok(path) = std::env::var("LFD_KILL_CHILD_LOG") else {
        return;
    };
    let path = Path::new(&path);
    let mut w = LogWriter::create(path, &meta(), WriterOptions::default()).expect("create");
    let iface = w.add_interface("can0");
    let now = || {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64)
    };
    println!("started");
    for i in 0u32.. {
        let t = now();
        w.write_can(Direction::Rx, iface, t, &numbered_frame(i))
            .expect("write");
        w.tick(t).expect("tick");
        // About 2 kHz.
        std::thread::sleep(Duration::from_micros(500));
    }
}

#[test]
fn kill_9_loses_at_most_the_last_interval() {
    let dir = TempDir::new("kill9");
    let path = dir.path("killed.mcap");
    let exe = std::env::current_exe().expect("test binary");
    let mut child = Command::new(exe)
        .args(["kill_child_writer", "--exact", "--ignored", "--nocapture"])
        .env("LFD_KILL_CHILD_LOG", &path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn child");
    // Wait for the child to start writing, then let it run about 2.5 s.
    let partial = partial_path(&path);
    let start = std::time::Instant::now();
    while !partial.exists() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(partial.exists(), "child never created its log");
    std::thread::sleep(Duration::from_millis(2_500));
    child.kill().expect("SIGKILL"); // SIGKILL on Unix
    let killed_at_ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    child.wait().expect("reap");
    assert!(!path.exists(), "a killed writer cannot have finished");

    let out = dir.path("recovered.mcap");
    let report = recover(&partial, &out).expect("recover");
    let (frames, errors) = read_frames(&out);
    assert_eq!(errors, 0);
    assert!(!frames.is_empty(), "{report}");
    for (k, (n, _)) in frames.iter().enumerate() {
        assert_eq!(*n as usize, k, "recovered frames are not a prefix");
    }
    let last_ns = frames.last().map_or(0, |f| f.1);
    let lost_s = killed_at_ns.saturating_sub(last_ns) as f64 * 1e-9;
    // One chunk interval, plus scheduling slack for a loaded machine.
    assert!(
        lost_s <= 1.25,
        "lost the last {lost_s:.3} s (report: {report})"
    );
    println!(
        "kill -9: recovered {} frames, lost the last {lost_s:.3} s",
        frames.len()
    );
}
