//! The recorder's receive loop allocates nothing per frame with the Foxglove
//! channels on (as `lfd-record` runs): recording ten times more RMP traffic
//! over the same (simulated) time, so ten times more status cycles each
//! with a pose, a transform, a speeds record and track points, costs no more
//! heap allocations beyond the per-chunk and per-second work. The same
//! count as `no_per_frame_allocation.rs`, with `WriterOptions::with_foxglove`;
//! one test in this binary so no other test's allocations are counted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use lfd_log::{EpisodeKind, WriterOptions};
use lfd_rmp::{CanFrame, MotionCounts, RobotProfile};
use lfd_robot::bus::MemoryBus;
use lfd_robot::record::{EpisodeInfo, RecordConfig, record};
use lfd_robot::testkit::status_cycle_frames;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const T0_NS: u64 = 1_700_000_000_000_000_000;
const SPAN_NS: u64 = 2_000_000_000;

/// Frames spread evenly over 2 s: `raw` plain frames, or full RMP traffic
/// (status cycles and one 0x413 per cycle) when `rmp`.
fn bus(n: u64, rmp: bool) -> MemoryBus {
    let mut bus = MemoryBus::new(&["vcan0"], T0_NS);
    let dt = SPAN_NS / n;
    let mut k = 0;
    while k < n {
        if rmp {
            let cycle = k / 9;
            let mut frames: Vec<CanFrame> =
                status_cycle_frames(cycle as u16, cycle as i32 * 40, cycle as i32 * 3, (5, -5))
                    .to_vec();
            frames.push(
                MotionCounts {
                    velocity_counts: 5,
                    turn_counts: -5,
                    config_id: 0,
                    config_param: 0,
                }
                .to_frame(),
            );
            for f in frames {
                bus.push_rx(0, T0_NS + k * dt, f, 0);
                k += 1;
            }
        } else {
            let f = CanFrame::with_data(0x123, k.to_be_bytes());
            bus.push_rx(0, T0_NS + k * dt, f, 0);
            k += 1;
        }
    }
    bus
}

fn allocations_while_recording(n: u64, rmp: bool, dir: &std::path::Path) -> u64 {
    let out = dir.join(format!("alloc-{n}-{rmp}.mcap"));
    let cfg = RecordConfig {
        out: out.clone(),
        episode: EpisodeInfo {
            episode_id: 0,
            kind: EpisodeKind::Demonstration,
            task: "alloc".into(),
            teacher: None,
            goal: None,
            primitive: None,
        },
        profile: RobotProfile::rmp200(),
        duration_ns: Some(SPAN_NS + 1),
        writer: WriterOptions {
            chunk_size_bytes: 64 << 20,
            ..WriterOptions::with_foxglove()
        },
    };
    let mut b = bus(n, rmp);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let summary = record(&mut b, &cfg, &|| false, &mut |_| {}).expect("records");
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(summary.stats.frames_total, n);
    std::fs::remove_file(&out).expect("cleanup");
    after - before
}

#[test]
fn recording_more_frames_with_the_foxglove_channels_does_not_allocate_more() {
    let dir = std::env::temp_dir().join(format!("lfd-robot-alloc-foxglove-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let small = allocations_while_recording(9_000, true, &dir);
    let large = allocations_while_recording(90_000, true, &dir);
    eprintln!("with Foxglove channels: {small} allocations for 9k frames, {large} for 90k");
    // As in no_per_frame_allocation.rs: what is left is per chunk and
    // amortised buffer growth; anything per frame or per status cycle
    // (9k more cycles) would be thousands.
    assert!(
        large.saturating_sub(small) < 200,
        "{small} allocations for 9k frames, {large} for 90k"
    );
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
