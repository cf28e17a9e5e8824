//! A status cycle with its derived Foxglove messages (pose, transform,
//! speeds, the track) does no heap allocation in the writer: a counting
//! global allocator watches 50 cycles, each with a 0x413 frame. A test
//! binary of its own, so no other test's thread is counted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use lfd_log::{Direction, LogMetadata, LogWriter, StatusRecord, WriterOptions};
use lfd_rmp::{CanFrame, MotionCounts, Pose2, RobotProfile, StatusCycle, WheelSpeeds};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const T0_NS: u64 = 1_767_225_600_000_000_123;
const CYCLE_NS: u64 = 10_000_000;

fn status(k: u64) -> StatusRecord {
    let t = k as f64 * 0.01;
    StatusRecord {
        iface: 0,
        cycle: StatusCycle {
            start_time_ns: T0_NS + k * CYCLE_NS,
            end_time_ns: T0_NS + k * CYCLE_NS + 900_000,
            wheel_speeds: Some(WheelSpeeds {
                left_wheel_mps: 0.4,
                right_wheel_mps: 0.6,
                yaw_rate_radps: 0.2,
                servo_frames: k as u16,
            }),
            ..StatusCycle::default()
        },
        odom_pose: Pose2 {
            x_m: 0.5 * t,
            y_m: 0.1 * t * t,
            theta_rad: 0.2 * t,
        },
    }
}

fn command_frame() -> CanFrame {
    MotionCounts {
        velocity_counts: 160,
        turn_counts: -40,
        config_id: 0,
        config_param: 0,
    }
    .to_frame()
}

#[test]
fn a_status_cycle_with_its_derived_messages_does_not_allocate() {
    let meta = LogMetadata::for_this_build(RobotProfile::rmp200());
    let sink = Cursor::new(Vec::with_capacity(64 << 20));
    let opts = WriterOptions {
        chunk_size_bytes: 64 << 20,
        ..WriterOptions::with_foxglove()
    };
    let mut w = LogWriter::from_writer(sink, Path::new("mem"), &meta, opts).expect("writer");
    let iface = w.add_interface("can0");
    let cycle = |w: &mut LogWriter<Cursor<Vec<u8>>>, k: u64| {
        let t = T0_NS + k * CYCLE_NS;
        w.write_can(Direction::Rx, iface, t, &command_frame())
            .expect("frame");
        let rec = status(k % 1000);
        w.write_status(t, &rec).expect("status");
    };
    // Warm up: buffers, the first track entities, the open chunk's
    // message indexes (which grow by doubling per chunk, not per message).
    for k in 0..300 {
        cycle(&mut w, k);
    }
    let before = ALLOCS.load(Ordering::Relaxed);
    // 50 cycles: half a second, within one chunk and one track entity.
    for k in 300..350 {
        cycle(&mut w, k);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    // The mcap writer's per-chunk message index grows by doubling: a few
    // reallocations per chunk, none per message.
    assert!(
        after - before <= 12,
        "{} allocations in 50 cycles",
        after - before
    );
}
