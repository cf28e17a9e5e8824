//! Odometry as the recorder keeps it: integrate every 0x404 reading, start
//! afresh (keeping the pose) after a commanded integrator reset or a jump no
//! robot can make between two cycles. One implementation for the recorder and
//! the dataset converter.

use crate::command::{ConfigCommand, VELOCITY_COMMAND_LIMIT_COUNTS};
use crate::cycle::StatusCycle;
use crate::frame::{CanFrame, id};
use crate::odometry::{Odometry, Pose2};
use crate::profile::RobotProfile;
use crate::status::{RmpMessage, decode};

/// Odometry guarded against integrator resets and impossible jumps: what
/// `lfd-record` logs on `/rmp/status` and `lfd convert` recomputes from the
/// raw frames, so both give the same pose bit for bit.
#[derive(Debug, Clone, Default)]
pub struct GuardedOdometry {
    odometry: Odometry,
    last_cycle_ns: Option<u64>,
    rebase_pending: bool,
    rebases: u64,
}

impl GuardedOdometry {
    /// Starts at the origin with the first reading.
    pub fn new() -> Self {
        Self {
            odometry: Odometry::new(Pose2::default()),
            ..Self::default()
        }
    }

    /// The current pose.
    pub fn pose(&self) -> Pose2 {
        self.odometry.pose()
    }

    /// Times the integration started afresh.
    pub fn rebases(&self) -> u64 {
        self.rebases
    }

    /// Looks at a frame seen on the bus: a 0x413 that resets the
    /// integrators makes the next reading a new reference.
    pub fn observe_frame(&mut self, frame: &CanFrame, profile: &RobotProfile) {
        if frame.id == id::COMMAND
            && let Ok(RmpMessage::Command(c)) = decode(frame, profile)
            && matches!(c.config(), Some(ConfigCommand::ResetIntegrators(_)))
        {
            self.rebase_pending = true;
        }
    }

    /// Makes the next reading a new reference (the caller saw an integrator
    /// reset command itself).
    pub fn request_rebase(&mut self) {
        self.rebase_pending = true;
    }

    /// Integrates a closed cycle's 0x404, if it has one.
    pub fn update(&mut self, cycle: &StatusCycle, profile: &RobotProfile) {
        let Some(reading) = cycle.displacement else {
            return;
        };
        if self.rebase_pending {
            self.rebase_pending = false;
            self.odometry.rebase();
            self.rebases += 1;
        }
        let dt_s = self
            .last_cycle_ns
            .map_or(0.0, |t| cycle.end_time_ns.saturating_sub(t) as f64 / 1e9);
        self.last_cycle_ns = Some(cycle.end_time_ns);
        let before = self.odometry.clone();
        let (ds_m, dtheta_rad) = self.odometry.update(&reading, profile);
        // Twice the protocol's top speed, plus slack for timestamp jitter.
        let top_mps =
            f64::from(VELOCITY_COMMAND_LIMIT_COUNTS) / profile.velocity_command_counts_per_mps;
        let max_ds_m = 2.0 * top_mps * dt_s + 0.05;
        let max_dtheta_rad = 4.0 * profile.max_turn_rate_radps.max(3.0) * dt_s + 0.1;
        if ds_m.abs() > max_ds_m || dtheta_rad.abs() > max_dtheta_rad {
            self.odometry = before;
            self.odometry.rebase();
            self.odometry.update(&reading, profile);
            self.rebases += 1;
        }
    }
}
