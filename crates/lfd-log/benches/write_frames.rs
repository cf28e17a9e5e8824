//! Writes raw CAN frames to an in-memory MCAP log through `LogWriter`, the
//! recorder's hot path, and reports frames per second against baselines
//! measured in the same run:
//!
//! - `memcpy`: the same 16-byte records appended to a `Vec` (the floor);
//! - `mcap, uncompressed` and `mcap, zstd` (the default): `write_can` plus a
//!   `tick` per frame, as the recorder calls them.
//!
//! Run: `cargo bench -p lfd-log --bench write_frames` (release profile).
//! `LFD_BENCH_FRAMES` overrides the frame count (default 5,000,000).

use std::hint::black_box;
use std::io::Cursor;
use std::path::Path;
use std::time::Instant;

use lfd_log::{
    Direction, LogMetadata, LogReader, LogRecord, LogWriter, WriterOptions, encode_can_record,
};
use lfd_rmp::{CanFrame, RobotProfile, put_integrator_i32};

/// Frames like a real bus: status cycles of 8 frames with moving counters.
fn frame(i: u64) -> CanFrame {
    let k = (i / 8) as u16;
    let mut data = [0u8; 8];
    let id = 0x400 + (i % 8) as u16;
    match id {
        0x402 => {
            data[0..2].copy_from_slice(&(k % 300).to_be_bytes());
            data[6..8].copy_from_slice(&k.to_be_bytes());
        }
        0x403 | 0x404 => {
            put_integrator_i32(&mut data[0..4], i32::from(k) * 33);
            put_integrator_i32(&mut data[4..8], -i32::from(k) * 7);
        }
        _ => data[0..2].copy_from_slice(&k.to_be_bytes()),
    }
    CanFrame::with_data(id, data)
}

/// 8,000 frames/s: the ceiling of a 1 Mbit/s bus.
const PERIOD_NS: u64 = 125_000;
const T0_NS: u64 = 1_700_000_000_000_000_000;

fn run_writer(n: u64, compression: bool) -> (f64, usize) {
    let meta = LogMetadata::for_this_build(RobotProfile::rmp200());
    let opts = WriterOptions {
        compression,
        ..WriterOptions::default()
    };
    let sink = Cursor::new(Vec::with_capacity(64 << 20));
    let mut w = LogWriter::from_writer(sink, Path::new("<memory>"), &meta, opts).expect("writer");
    let iface = w.add_interface("can0");
    let start = Instant::now();
    for i in 0..n {
        let t = T0_NS + i * PERIOD_NS;
        w.write_can(Direction::Rx, iface, t, &frame(i))
            .expect("write");
        w.tick(t).expect("tick");
    }
    let bytes = w.finish_into_inner().expect("finish").into_inner();
    let secs = start.elapsed().as_secs_f64();
    let size = bytes.len();
    // Correctness of what was timed: every frame reads back.
    let frames = LogReader::from_reader(Cursor::new(&bytes), Path::new("<memory>"))
        .filter(|r| matches!(r, Ok(LogRecord::Can { .. })))
        .count() as u64;
    assert_eq!(frames, n, "frames read back");
    (secs, size)
}

fn run_memcpy(n: u64) -> (f64, usize) {
    let mut out: Vec<u8> = Vec::with_capacity(64 << 20);
    let start = Instant::now();
    for i in 0..n {
        let rec = encode_can_record(0, &frame(i));
        out.extend_from_slice(&rec);
        black_box(T0_NS + i * PERIOD_NS);
    }
    black_box(&out);
    (start.elapsed().as_secs_f64(), out.len())
}

fn report(name: &str, n: u64, (secs, bytes): (f64, usize)) -> f64 {
    let fps = n as f64 / secs;
    let ns_per_frame = secs * 1e9 / n as f64;
    println!(
        "{name:<22} {n:>9} frames in {secs:>7.3} s: {:>7.2} M frames/s, {ns_per_frame:>6.1} ns/frame, \
         {:>6.1} bytes/frame, CPU per 1,000 frames/s: {:.4} %",
        fps / 1e6,
        bytes as f64 / n as f64,
        ns_per_frame * 1000.0 / 1e9 * 100.0,
    );
    fps
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` runs it with
    // no such flag: keep that run short.
    let benching = std::env::args().any(|a| a == "--bench");
    let n: u64 = std::env::var("LFD_BENCH_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if benching { 5_000_000 } else { 20_000 });
    println!("write_frames: {n} RMP status frames, 8 kHz log time, tick per frame, in memory");
    report("memcpy (baseline)", n, run_memcpy(n));
    report("mcap uncompressed", n, run_writer(n, false));
    let fps = report("mcap zstd (default)", n, run_writer(n, true));
    let target = 1_000_000.0;
    println!(
        "target >= {:.1} M frames/s with zstd: {}",
        target / 1e6,
        if fps >= target { "met" } else { "NOT met" }
    );
}
