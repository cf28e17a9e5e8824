//! The simulated Segway RMP: a robot that speaks the RMP CAN protocol, for
//! every test, benchmark and study that needs a robot without one.
//!
//! In: a [`lfd_rmp::RobotProfile`], a seed and noise levels, CAN frames
//! (0x413 motion and configuration commands, the 0x412 shutdown) with their
//! times. Out: the robot's true pose and its 100 Hz status cycles in the real
//! frame layouts and bus order.
//!
//! - [`RmpPlant`] is the robot: a differential-drive plant with the
//!   profile's speed, turn-rate and acceleration limits, integrators, servo
//!   frame counter, attitude, torques, batteries, operational mode, status
//!   words and command timeout. Callers step it with a time delta.
//! - [`PlantBus`] is the one plant-on-a-bus adapter: the plant on the other
//!   end of an [`lfd_rmp::Bus`], on a clock of the caller's choice (virtual in
//!   simulation, real in the runtime's benchmark), with one frame-spacing
//!   rule ([`FRAME_SPACING_NS`]). The runtime's loop (`lfd-runtime`) and the
//!   worlds (`lfd-world`) run over it exactly as over SocketCAN.
//! - [`run_node`] is the 100 Hz loop of the `lfd-rmp-sim` binary, generic
//!   over any [`lfd_rmp::Bus`] ([`lfd_rmp::MemoryBus`] in tests, SocketCAN
//!   in the binary).
//! - [`SeededRng`] and [`derive_seed`]: the seeded, portable streams every
//!   simulated choice comes from.
//!
//! The library reads no clock but the one it is handed, opens no socket or
//! file, starts no thread and draws no unseeded randomness, so the same
//! seeds give the same frames. It never panics on any frame it is handed
//! and never sends a burst of old cycles to catch up. The binary
//! `lfd-rmp-sim` (feature `rmp-sim-bin`, on by default) is the only part
//! that touches SocketCAN; crates that only need the plant depend on this
//! one with `default-features = false`.

mod node;
mod noise;
mod plant;
mod plant_bus;
mod seeded;

pub use node::{
    ChannelReport, LATE_THRESHOLD_NS, NodeConfig, NodeReport, StopReason, TracePoint, run_node,
};
pub use noise::NoiseConfig;
pub use plant::{
    AfterShutdown, BATTERY_DRAIN_V_PER_H, BATTERY_SAG_V_PER_NM, CYCLE_NS, CommandOutcome,
    CommandStats, ConfigOutcome, ConfigRejection, IgnoreReason, Integrators, MAX_STATUS_FRAMES,
    PlantConfig, PlantState, ROLLING_TORQUE_NM, RmpPlant, RotationalDrift, SCALE_FULL,
    SIM_BUILD_ID, StatusFrames, TORQUE_NM_PER_MPS2, WireIntegrators,
};
pub use plant_bus::{FRAME_SPACING_NS, PlantBus, PlantBusError, SensorNode, SentFrame};
pub use seeded::{SeededRng, derive_seed};

/// What can go wrong in the simulated RMP library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration value is out of range.
    #[error("simulator configuration: `{field}` = {value} is invalid: {reason}")]
    InvalidConfig {
        /// The field, dotted (`profile.track_width_m`, `noise.attitude_deg`).
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
}

#[cfg(test)]
mod tests;
