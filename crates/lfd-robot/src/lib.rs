//! What runs on the robot: the loops behind `lfd-record` (SocketCAN to an
//! MCAP log) and `lfd-teleop` (keyboard or scripted teleoperation onto the
//! bus), and room for `lfd-run` (the thin runtime) next to them.
//!
//! In: one or two CAN interfaces behind the [`bus::Bus`] trait, a robot
//! profile, episode metadata, teacher inputs. Out: an MCAP log written with
//! `lfd-log` ([`record::record`]), 0x413 motion commands on the bus
//! ([`teleop::drive`]), and summaries that tests compare. The binaries in
//! `src/bin/` only parse arguments, install the stop flag, open the sockets
//! and call these; the loops themselves run unchanged on an in-memory bus in
//! the unit tests, so they are tested on machines without CAN.
//!
//! Where `/teleop/command` comes from: the recorder derives it from the 0x413
//! frames it sees on the bus, one command per frame, rather than
//! `lfd-teleop` publishing its intent. The bus is the truth of what the robot
//! was commanded, whoever sent it: `lfd-teleop`, a programmed teacher, a
//! joystick driver or another program entirely, and it is what the robot
//! acted on (with the clamping and the timing that actually happened). A
//! published intent could disagree with the bus and would need a second
//! channel between two processes; a derived one cannot disagree and needs
//! nothing. The cost: the log does not know which program or device sent a
//! frame (the source is `bus:0x413:<iface>`); the teacher is named in the
//! `/episode` event instead.
//!
//! This crate never links arrow, parquet or a web server (a test reads
//! `cargo tree`), never allocates per received frame in the recorder's loop,
//! and never leaves the robot with a non-zero command when `lfd-teleop` ends
//! by any path it controls.

pub mod bus;
pub mod cli;
pub mod keyboard;
pub mod record;
pub mod teleop;
#[doc(hidden)]
pub mod testkit;
mod util;

pub use util::write_file_atomically;

use std::path::PathBuf;

/// Everything that can go wrong in the on-robot loops. Each variant names
/// what it was about.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A CAN interface could not be opened or used (the error names it).
    #[error(transparent)]
    Can(#[from] lfd_can::CanError),
    /// Writing the log failed.
    #[error(transparent)]
    Log(#[from] lfd_log::LogError),
    /// The robot profile did not load.
    #[error(transparent)]
    Profile(#[from] lfd_rmp::ProfileError),
    /// A teleop setting or script was rejected (scripts: file and line).
    #[error(transparent)]
    Teleop(#[from] lfd_rmp::TeleopError),
    /// `poll` over the CAN sockets failed.
    #[error("waiting for CAN frames (poll) failed: {source}")]
    Poll {
        /// The OS error.
        source: std::io::Error,
    },
    /// A loop was asked for an interface the bus does not have.
    #[error("interface index {index} out of range (the bus has {count})")]
    NoSuchIfaceIndex {
        /// Requested index.
        index: usize,
        /// Interfaces on the bus.
        count: usize,
    },
    /// An argument out of range.
    #[error("{arg} = {value}: {reason}")]
    InvalidArgument {
        /// The flag.
        arg: &'static str,
        /// The value given.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// Reading or writing a file.
    #[error("{path}: {what}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The bus failed mid-recording; the log was finished up to that point.
    #[error("recording stopped by a bus error ({message}); the log up to then is {log}")]
    BusFailed {
        /// The finished log.
        log: PathBuf,
        /// The bus error.
        message: String,
    },
    /// The SIGINT/SIGTERM handlers could not be installed.
    #[error("installing the SIGINT/SIGTERM handlers failed: {source}")]
    Signals {
        /// The OS error.
        source: std::io::Error,
    },
    /// The terminal could not be used for keyboard input.
    #[error("{what}: {source}")]
    Terminal {
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}
