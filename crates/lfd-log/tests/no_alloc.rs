//! `write_can` (with `tick`) does no heap allocation per call: a counting
//! global allocator watches 200,000 calls. What remains is per chunk, not per
//! frame: the mcap writer's per-chunk message index grows by doubling and
//! is rebuilt each chunk, and a chunk header string.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use lfd_log::{Direction, LogMetadata, LogWriter, WriterOptions};
use lfd_rmp::{CanFrame, RobotProfile};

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

/// Allocations during `frames` calls of write_can + tick at `period_ns`
/// (after a warm-up), and the number of chunks the ticks closed.
fn allocations(frames: u64, period_ns: u64) -> (u64, u64) {
    let meta = LogMetadata::for_this_build(RobotProfile::rmp200());
    // The sink is preallocated so its own growth is not counted.
    let sink = Cursor::new(Vec::with_capacity(64 << 20));
    let mut w = LogWriter::from_writer(sink, Path::new("mem"), &meta, WriterOptions::default())
        .expect("writer");
    let iface = w.add_interface("can0");
    let frame = |i: u64| CanFrame::with_data(0x400 + (i % 8) as u16, (i * 7919).to_le_bytes());
    // Warm up: the first chunks, the encoder, the index vectors.
    let warm = 3 * 1_000_000_000 / period_ns;
    for i in 0..warm {
        w.write_can(Direction::Rx, iface, i * period_ns, &frame(i))
            .expect("write");
        w.tick(i * period_ns).expect("tick");
    }
    let before = ALLOCS.load(Ordering::Relaxed);
    for i in warm..warm + frames {
        let t = i * period_ns;
        w.write_can(Direction::Rx, iface, t, &frame(i))
            .expect("write");
        w.tick(t).expect("tick");
    }
    let allocs = ALLOCS.load(Ordering::Relaxed) - before;
    w.finish_into_inner().expect("finish");
    (allocs, frames * period_ns / 1_000_000_000)
}

#[test]
fn write_can_does_not_allocate_per_frame() {
    // The same 20 s of log time (20 chunks by tick) at 4 kHz and at 8 kHz:
    // twice the frames must not mean (nearly) twice the allocations.
    let (a4, chunks) = allocations(80_000, 250_000);
    let (a8, chunks8) = allocations(160_000, 125_000);
    assert_eq!(chunks, chunks8);
    eprintln!(
        "allocations: {a4} for 80,000 frames, {a8} for 160,000 frames, {chunks} chunks each \
         ({:.1} and {:.1} per chunk)",
        a4 as f64 / chunks as f64,
        a8 as f64 / chunks as f64
    );
    assert!(a8 <= chunks * 80, "{a8} allocations in {chunks} chunks");
    // One more doubling of each chunk's message index per chunk, and slack.
    assert!(
        a8 <= a4 + chunks * 4,
        "allocations grow with frames: {a4} at 80k frames, {a8} at 160k"
    );
}
