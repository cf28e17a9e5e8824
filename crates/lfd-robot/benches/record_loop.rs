//! Throughput of the recorder's loop, CPU-bound, on the in-memory bus.
//!
//! `cargo bench -p lfd-robot --bench record_loop`
//!
//! Four runs over the same simulated traffic rate (8,000 frames/s, the
//! ceiling of a 1 Mbit/s bus; chunks close by time every simulated second):
//! 1. baseline: `LogWriter::write_can` + `tick` alone, the floor set by
//!    lfd-log;
//! 2. the full recorder loop on raw frames of an unknown id (frame record,
//!    cycle assembler, counters, stats);
//! 3. the full loop on RMP traffic: 100 Hz status cycles (0x400-0x407,
//!    0x680, 0x688) and 0x413 at about 33 Hz, so `/rmp/status` JSON and
//!    `/teleop/command` JSON are in the cost;
//! 4. the same RMP traffic with the Foxglove channels on (as `lfd-record`
//!    runs: `WriterOptions::with_foxglove`), so per status cycle a pose, a
//!    transform and a speeds record more, and the track once a second; the
//!    cost of the channels is printed as the ratio of 4 to 3, measured in
//!    the same run (best of `LFD_BENCH_REPEATS`, default 3, of each).
//!
//! The socket's `recvmsg` (one syscall per frame) is not in these numbers:
//! this machine has no CAN; the vcan suite measures it.

use std::time::Instant;

use lfd_log::{Direction, EpisodeKind, LogMetadata, LogWriter, WriterOptions};
use lfd_rmp::{CanFrame, MotionCounts, RobotProfile};
use lfd_robot::bus::MemoryBus;
use lfd_robot::record::{EpisodeInfo, RecordConfig, record};
use lfd_robot::testkit::status_cycle_frames;

const T0_NS: u64 = 1_700_000_000_000_000_000;
const RATE_FPS: u64 = 8_000;

fn raw_frames(n: u64) -> Vec<(u64, CanFrame)> {
    let dt = 1_000_000_000 / RATE_FPS;
    (0..n)
        .map(|k| (T0_NS + k * dt, CanFrame::with_data(0x123, k.to_be_bytes())))
        .collect()
}

/// RMP traffic at 8,000 frames/s: each 10 ms holds one status cycle (10
/// frames), a 0x413 every third cycle, and filler frames of id 0x500.
fn rmp_frames(n: u64) -> Vec<(u64, CanFrame)> {
    let per_cycle = RATE_FPS / 100; // 80 frames per 10 ms
    let dt = 10_000_000 / per_cycle;
    let mut out = Vec::with_capacity(n as usize);
    let mut cycle = 0u64;
    while (out.len() as u64) < n {
        let t0 = T0_NS + cycle * 10_000_000;
        let mut frames: Vec<CanFrame> = status_cycle_frames(
            cycle as u16,
            (cycle * 50) as i32,
            (cycle * 7) as i32,
            (160, -40),
        )
        .to_vec();
        frames.insert(2, CanFrame::with_data(0x688, [0; 8]));
        frames.insert(3, CanFrame::with_data(0x680, [0, 0, 0, 0x80, 0, 0, 0, 0]));
        if cycle.is_multiple_of(3) {
            frames.push(
                MotionCounts {
                    velocity_counts: 160,
                    turn_counts: -40,
                    config_id: 0,
                    config_param: 0,
                }
                .to_frame(),
            );
        }
        while (frames.len() as u64) < per_cycle {
            frames.push(CanFrame::with_data(0x500, cycle.to_be_bytes()));
        }
        for (j, f) in frames.into_iter().enumerate() {
            out.push((t0 + j as u64 * dt, f));
        }
        cycle += 1;
    }
    out.truncate(n as usize);
    out
}

fn config(out: &std::path::Path, span_ns: u64, writer: WriterOptions) -> RecordConfig {
    RecordConfig {
        out: out.to_path_buf(),
        episode: EpisodeInfo {
            episode_id: 0,
            kind: EpisodeKind::Demonstration,
            task: "bench".into(),
            teacher: None,
            goal: None,
            primitive: None,
        },
        profile: RobotProfile::rmp200(),
        duration_ns: Some(span_ns + 1),
        writer,
    }
}

fn report(label: &str, n: u64, secs: f64, bytes: u64) {
    let ns_per_frame = secs * 1e9 / n as f64;
    println!(
        "{label:<34} {n:>9} frames {secs:>7.3} s  {:>10.0} frames/s  {ns_per_frame:>7.1} ns/frame  \
         CPU at 8000 frames/s {:>5.2} %  per 1000 frames/s {:>6.3} %  file {:.1} MB",
        n as f64 / secs,
        8000.0 * ns_per_frame / 1e7,
        1000.0 * ns_per_frame / 1e7,
        bytes as f64 / 1e6
    );
}

fn main() {
    let n: u64 = std::env::var("LFD_BENCH_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000_000);
    let dir = std::env::temp_dir().join(format!("lfd-robot-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let span_ns = n * (1_000_000_000 / RATE_FPS);
    println!(
        "recorder loop, {n} frames at a simulated {RATE_FPS} frames/s ({:.0} s of traffic), log in {}",
        span_ns as f64 / 1e9,
        dir.display()
    );

    // 1. Baseline: the writer alone.
    let frames = raw_frames(n);
    let path = dir.join("baseline.mcap");
    let meta = LogMetadata::for_this_build(RobotProfile::rmp200());
    let start = Instant::now();
    let mut w = LogWriter::create(&path, &meta, WriterOptions::default()).expect("create");
    let iface = w.add_interface("vcan0");
    for (t, f) in &frames {
        w.write_can(Direction::Rx, iface, *t, f).expect("write");
        w.tick(*t).expect("tick");
    }
    let path = w.finish().expect("finish");
    let secs = start.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
    report("baseline write_can+tick", n, secs, bytes);
    std::fs::remove_file(&path).expect("cleanup");

    // 2. and 3. The recorder loop; 4. with the Foxglove channels.
    let repeats: usize = std::env::var("LFD_BENCH_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let rmp = rmp_frames(n);
    let mut best = Vec::new();
    for (label, frames, writer) in [
        (
            "recorder loop, raw frames",
            &frames,
            WriterOptions::default(),
        ),
        ("recorder loop, RMP traffic", &rmp, WriterOptions::default()),
        (
            "recorder loop, RMP + Foxglove",
            &rmp,
            WriterOptions::with_foxglove(),
        ),
    ] {
        let mut best_secs = f64::INFINITY;
        let mut bytes = 0;
        for _ in 0..repeats {
            let mut bus = MemoryBus::new(&["vcan0"], T0_NS);
            for (t, f) in frames {
                bus.push_rx(0, *t, *f, 0);
            }
            let path = dir.join("loop.mcap");
            let cfg = config(&path, span_ns, writer);
            let start = Instant::now();
            let summary = record(&mut bus, &cfg, &|| false, &mut |_| {}).expect("records");
            let secs = start.elapsed().as_secs_f64();
            assert_eq!(summary.stats.frames_total, n, "every frame recorded");
            bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
            std::fs::remove_file(&path).expect("cleanup");
            best_secs = best_secs.min(secs);
        }
        report(label, n, best_secs, bytes);
        best.push((best_secs, bytes));
    }
    let (plain, fox) = (best[1], best[2]);
    println!(
        "Foxglove channels: CPU x{:.3} of the RMP-traffic loop ({:+.1} ns/frame), file x{:.3}",
        fox.0 / plain.0,
        (fox.0 - plain.0) * 1e9 / n as f64,
        fox.1 as f64 / plain.1 as f64
    );
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
