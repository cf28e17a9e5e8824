//! A simulated demonstration's MCAP log, written in memory exactly as the
//! robot's recorder writes one (`crates/lfd-robot/src/record.rs`): every
//! frame the host receives on `/can/rx` (status frames and the teleop
//! program's 0x413 commands), each assembled status cycle with the odometry
//! pose on `/rmp/status`, a `/teleop/command` derived from every 0x413,
//! `/episode` start and stop events, the Foxglove channels the log writer
//! derives from them (`lfd_log::foxglove`), the `lfd` metadata record (robot
//! profile, software version and git hash, episode extras) and a final
//! `recorder_stats` metadata record. (Executions are logged by the runtime's
//! own loop, `lfd-runtime`, as on the robot.)
//!
//! What differs from a robot's log, by design: `recorder` is `lfd-sim` in
//! the metadata, the metadata carries the simulator's seed and noise, and
//! there is no `/recorder/stats` channel (a simulated bus drops nothing).
//!
//! The log lives in memory (an MCAP file is a few hundred kB per episode);
//! [`crate::EpisodeLog::write_to`] puts it on disk.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use lfd_log::{
    Direction, EpisodeEvent, LogMetadata, LogWriter, StatusRecord, TeleopCommand, WriterOptions,
};
use lfd_rmp::{CanFrame, MotionCounts, Pose2, RobotProfile, StatusCycle};

use crate::Error;

/// Name of the simulated CAN interface.
pub const SIM_IFACE: &str = "can0";

fn log_err(what: &'static str) -> impl FnOnce(lfd_log::LogError) -> Error {
    move |source| Error::Log { what, source }
}

/// The writer of one episode's log.
pub(crate) struct SimLog {
    writer: LogWriter<Cursor<Vec<u8>>>,
    iface: u8,
    teleop: TeleopCommand,
    status: StatusRecord,
    frames: u64,
    teleop_commands: u64,
}

impl std::fmt::Debug for SimLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimLog")
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

impl SimLog {
    /// Starts a log with this metadata; registers the interface.
    pub(crate) fn new(meta: &LogMetadata, label: &str) -> Result<Self, Error> {
        let mut writer = LogWriter::from_writer(
            Cursor::new(Vec::with_capacity(256 * 1024)),
            Path::new(label),
            meta,
            WriterOptions::with_foxglove(),
        )
        .map_err(log_err("starting the log"))?;
        let iface = writer.add_interface(SIM_IFACE);
        Ok(Self {
            writer,
            iface,
            teleop: TeleopCommand {
                velocity_mps: 0.0,
                turn_radps: 0.0,
                velocity_counts: 0,
                turn_counts: 0,
                source: format!("bus:0x413:{SIM_IFACE}"),
            },
            status: StatusRecord {
                iface,
                cycle: StatusCycle::default(),
                odom_pose: Pose2::default(),
            },
            frames: 0,
            teleop_commands: 0,
        })
    }

    /// A frame received on the bus.
    pub(crate) fn can_rx(&mut self, time_ns: u64, frame: &CanFrame) -> Result<(), Error> {
        self.frames += 1;
        self.writer
            .write_can(Direction::Rx, self.iface, time_ns, frame)
            .map_err(log_err("writing /can/rx"))?;
        self.writer
            .tick(time_ns)
            .map_err(log_err("flushing a chunk"))
    }

    /// A closed status cycle and the odometry pose after it.
    pub(crate) fn status(
        &mut self,
        time_ns: u64,
        cycle: &StatusCycle,
        pose: Pose2,
    ) -> Result<(), Error> {
        self.status.cycle = *cycle;
        self.status.odom_pose = pose;
        self.writer
            .write_status(time_ns, &self.status)
            .map_err(log_err("writing /rmp/status"))
    }

    /// The teacher command a recorder derives from a 0x413 on the bus.
    pub(crate) fn teleop(
        &mut self,
        time_ns: u64,
        counts: MotionCounts,
        profile: &RobotProfile,
    ) -> Result<(), Error> {
        let motion = counts.motion(profile);
        self.teleop.velocity_mps = motion.velocity_mps;
        self.teleop.turn_radps = motion.turn_radps;
        self.teleop.velocity_counts = counts.velocity_counts;
        self.teleop.turn_counts = counts.turn_counts;
        self.teleop_commands += 1;
        self.writer
            .write_teleop(time_ns, &self.teleop)
            .map_err(log_err("writing /teleop/command"))
    }

    /// An episode boundary.
    pub(crate) fn episode(&mut self, time_ns: u64, ev: &EpisodeEvent) -> Result<(), Error> {
        self.writer
            .write_episode(time_ns, ev)
            .map_err(log_err("writing /episode"))
    }

    /// Frames and teleop commands written so far.
    pub(crate) fn counts(&self) -> (u64, u64) {
        (self.frames, self.teleop_commands)
    }

    /// Writes a metadata record.
    pub(crate) fn metadata(
        &mut self,
        name: &str,
        map: BTreeMap<String, String>,
    ) -> Result<(), Error> {
        self.writer
            .write_metadata(name, map)
            .map_err(log_err("writing metadata"))
    }

    /// Ends the log; returns its bytes.
    pub(crate) fn finish(self) -> Result<Vec<u8>, Error> {
        Ok(self
            .writer
            .finish_into_inner()
            .map_err(log_err("finishing the log"))?
            .into_inner())
    }
}
