//! What runs on the robot: the loops behind `lfd-record` (SocketCAN to an
//! MCAP log; with `--check`, the bus health check of [`check`]),
//! `lfd-teleop` (keyboard or scripted teleoperation onto the bus) and
//! `lfd-run` (the thin runtime: a policy bundle drives the robot).
//!
//! In: one or two CAN interfaces behind the [`bus::Bus`] trait, a robot
//! profile, episode metadata, teacher inputs, a policy bundle. Out: an MCAP
//! log written with `lfd-log` ([`record::record`], [`run::run`]), 0x413
//! motion commands on the bus ([`teleop::drive`], [`run::run`], whose
//! decisions come from the sans-io `lfd-control` core), and summaries that
//! tests compare; [`run::replay`] re-runs an execution log through the core
//! and compares. The binaries in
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
//! A teacher beside a running `lfd-run`: `lfd-run --deadman` drives only
//! while `lfd-teleop --deadman` reports its enable key held, and
//! `lfd-teleop --standby` can take over mid-run and hand back
//! ([`teleop::drive_with_teacher`]; the frames and the core's rules are in
//! `lfd_control::teacher`). During a takeover the runtime logs the
//! teacher's 0x413 frames on `/teleop/command` itself, as the recorder
//! would.
//!
//! This crate never links arrow, parquet or a web server (a test reads
//! `cargo tree`), never allocates per received frame in the recorder's loop,
//! and never leaves the robot with a non-zero command when `lfd-teleop` or
//! `lfd-run` ends by any path it controls (a teleop beside `lfd-run` that
//! never took over sends no command at all); `lfd-run` sends nothing before
//! its bundle is verified, and no motion while a teacher drives.

pub mod bus;
pub mod check;
pub mod cli;
pub mod keyboard;
pub mod record;
pub mod run;
pub mod teleop;
#[doc(hidden)]
pub mod testkit;
mod util;

pub use util::write_file_atomically;

use std::path::PathBuf;

impl Error {
    /// A bus error of any bus, as text (it names the interface).
    pub fn bus(e: &dyn std::error::Error) -> Self {
        Self::Bus {
            message: e.to_string(),
        }
    }
}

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
    /// A bus operation failed (the message names the interface).
    #[error("the CAN bus failed: {message}")]
    Bus {
        /// The bus's error.
        message: String,
    },
    /// The runtime's loop failed (log, bundle, replay).
    #[error(transparent)]
    Runtime(#[from] lfd_runtime::Error),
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
    /// The task name is unknown.
    #[error(transparent)]
    Task {
        /// The task crate's error (lists the known tasks).
        #[from]
        source: lfd_task::Error,
    },
    /// The control core cannot run with these limits, goal or settings.
    #[error("cannot run: {0}")]
    Control(#[from] lfd_control::Error),
    /// The terminal could not be used for keyboard input.
    #[error("{what}: {source}")]
    Terminal {
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}
