//! Conformance with lz4, MCAP's other registered chunk compression: a log
//! written by a foreign writer (the PyPI `mcap` package with
//! `CompressionType.LZ4`, generated fresh by the committed script
//! `write_lz4_with_python.py`) is read whole by the streaming reader (what
//! `lfd convert` reads through), summarised by `info` as complete, and
//! recovered chunk by chunk, also after damage. Skipped, loudly, where
//! python3 with `mcap` and `lz4` is missing (tests/install-deps.sh installs
//! them).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{TempDir, frame_number};
use lfd_log::{Direction, LogReader, LogRecord, info, recover};

fn python_with_lz4_writer() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap.writer, lz4.frame"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Writes the foreign lz4 log of `frames` frames; `None` (skip) without
/// python.
fn foreign_lz4_log(dir: &TempDir, frames: u32) -> Option<PathBuf> {
    if !python_with_lz4_writer() {
        eprintln!(
            "SKIPPED lz4 conformance: python3 with the `mcap` and `lz4` packages is not \
             installed (tests/install-deps.sh)"
        );
        return None;
    }
    let path = dir.path("foreign-lz4.mcap");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/write_lz4_with_python.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&path)
        .arg(frames.to_string())
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "python writer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&path).expect("read");
    assert!(
        bytes.windows(3).filter(|w| w == b"lz4").count() > 10,
        "the writer made lz4 chunks"
    );
    Some(path)
}

/// (rx, tx, json) counts and the rx frame numbers, erroring on any error.
fn read_all(path: &Path) -> (u64, u64, u64, Vec<u32>) {
    let (mut rx, mut tx, mut json) = (0, 0, 0);
    let mut numbers = Vec::new();
    for r in LogReader::open(path).expect("open") {
        match r.expect("every record reads") {
            LogRecord::Can { dir, frame, .. } => {
                if dir == Direction::Rx {
                    rx += 1;
                } else {
                    tx += 1;
                }
                numbers.push(frame_number(&frame));
            }
            LogRecord::Json { .. } => json += 1,
            _ => {}
        }
    }
    (rx, tx, json, numbers)
}

#[test]
fn a_foreign_lz4_log_reads_summarises_and_recovers() {
    let dir = TempDir::new("lz4");
    let Some(log) = foreign_lz4_log(&dir, 3_000) else {
        return;
    };
    let (rx, tx, json, numbers) = read_all(&log);
    assert_eq!((rx, tx, json), (2_700, 300, 6));
    assert_eq!(numbers, (0..3_000).collect::<Vec<u32>>());

    let i = info(&log).expect("info");
    assert!(i.complete, "{i}");
    assert_eq!(i.messages, 3_006);
    assert_eq!(i.interfaces[&0], "can0");

    let out = dir.path("recovered.mcap");
    let report = recover(&log, &out).expect("recover");
    assert!(report.input_was_finished, "{report}");
    assert_eq!(report.chunks_lost, 0, "{report}");
    assert!(report.chunks_recovered > 10, "{report}");
    assert_eq!(report.messages_total, 3_006, "{report}");
    assert_eq!(report.bytes_lost, 0, "{report}");
    assert_eq!(read_all(&out).0, 2_700);
}

#[test]
fn a_damaged_lz4_chunk_costs_that_chunk_only() {
    let dir = TempDir::new("lz4-damaged");
    let Some(log) = foreign_lz4_log(&dir, 3_000) else {
        return;
    };
    let mut bytes = std::fs::read(&log).expect("read");
    // The fifth chunk: flip a byte inside its compressed data.
    let mut pos = 8usize;
    let mut seen = 0;
    let (at, len) = loop {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().expect("8")) as usize;
        if bytes[pos] == 0x06 {
            seen += 1;
            if seen == 5 {
                break (pos, len);
            }
        }
        pos += 9 + len;
    };
    bytes[at + 9 + len - 20] ^= 0x55;
    let bad = dir.path("bad.mcap");
    std::fs::write(&bad, &bytes).expect("write");
    let out = dir.path("fixed.mcap");
    let report = recover(&bad, &out).expect("recover");
    assert_eq!(report.chunks_lost, 1, "{report}");
    assert_eq!(report.lost_spans[0].offset, at as u64, "{report}");
    let (rx, tx, _, _) = {
        let mut counts = (0, 0, 0, ());
        for r in LogReader::open(&out).expect("open") {
            if let Ok(LogRecord::Can { dir, .. }) = r {
                if dir == Direction::Rx {
                    counts.0 += 1;
                } else {
                    counts.1 += 1;
                }
            }
        }
        counts
    };
    let kept = rx + tx;
    assert!(kept < 3_000 && kept > 2_800, "kept {kept} frames: {report}");
}
