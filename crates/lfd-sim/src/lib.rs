//! Simulated robots for the learning-from-demonstration toolchain: first of
//! all a Segway RMP that speaks the RMP CAN protocol.
//!
//! In: a [`lfd_rmp::RobotProfile`], a seed, noise levels, and CAN frames
//! (0x413 motion and configuration commands, 0x412 shutdown); out: the
//! robot's true pose and state, and its 100 Hz status cycles as
//! [`lfd_rmp::CanFrame`]s with the real byte layouts and bus order, encoded
//! through `lfd-rmp`'s own helpers.
//!
//! - [`RmpPlant`] is the robot: a differential-drive plant with the
//!   profile's speed, turn-rate and acceleration limits, integrators,
//!   servo frame counter, attitude, torques, batteries, operational mode,
//!   status words and command timeout. Callers step it with a time delta;
//!   in-process users (the positioning world and programmed teachers of
//!   later issues, `lfd eval`, runtime tests) use it with no bus at all.
//! - [`run_node`] is the 100 Hz loop of the `lfd-rmp-sim` binary, generic
//!   over a [`SimBus`]; [`VirtualBus`] runs it on a virtual clock in tests.
//!
//! The library never reads a clock, opens a socket or file, spawns a thread
//! or draws unseeded randomness: time is an argument (or comes through the
//! [`SimBus`]), and all noise comes from ChaCha8 streams of the seed. It
//! never panics on any frame it is handed. The binary `lfd-rmp-sim`
//! (`src/bin/lfd-rmp-sim.rs`) is the only part that touches SocketCAN
//! (through `lfd-can`) and files.

mod node;
mod noise;
mod plant;

pub use node::{
    ChannelReport, LATE_THRESHOLD_NS, NodeConfig, NodeReport, SimBus, StopReason, TracePoint,
    VirtualBus, VirtualBusError, run_node,
};
pub use noise::NoiseConfig;
pub use plant::{
    AfterShutdown, BATTERY_DRAIN_V_PER_H, BATTERY_SAG_V_PER_NM, CYCLE_NS, CommandOutcome,
    CommandStats, ConfigOutcome, ConfigRejection, IgnoreReason, Integrators, MAX_STATUS_FRAMES,
    PlantConfig, PlantState, ROLLING_TORQUE_NM, RmpPlant, SCALE_FULL, SIM_BUILD_ID, StatusFrames,
    TORQUE_NM_PER_MPS2, WireIntegrators,
};

/// What can go wrong in the simulator library.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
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
