//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use lfd_log::{Direction, LogMetadata, LogReader, LogRecord};
use lfd_rmp::{CanFrame, RobotProfile};

/// A directory under the system temp dir, removed on drop.
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "lfd-log-{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        Self(dir)
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub fn meta() -> LogMetadata {
    LogMetadata::for_this_build(RobotProfile::rmp200())
}

/// Frame number `i` carries `i` in its first four bytes, so a reader can
/// tell which frames survived.
pub fn numbered_frame(i: u32) -> CanFrame {
    let mut data = [0u8; 8];
    data[0..4].copy_from_slice(&i.to_be_bytes());
    data[4] = (i % 251) as u8;
    CanFrame::with_data(0x400 + (i % 8) as u16, data)
}

pub fn frame_number(f: &CanFrame) -> u32 {
    u32::from_be_bytes([f.data[0], f.data[1], f.data[2], f.data[3]])
}

/// (number, time) of every rx frame in a log, and the count of errors seen.
pub fn read_frames(path: &Path) -> (Vec<(u32, u64)>, usize) {
    let mut frames = Vec::new();
    let mut errors = 0;
    for r in LogReader::open(path).expect("open") {
        match r {
            Ok(LogRecord::Can {
                dir: Direction::Rx,
                frame,
                time_ns,
                ..
            }) => frames.push((frame_number(&frame), time_ns)),
            Ok(_) => {}
            Err(_) => errors += 1,
        }
    }
    (frames, errors)
}
