//! The Segway RMP (classic CAN models 50/100/200/400) wire protocol, pure.
//!
//! In: CAN frames ([`CanFrame`]) with the receive time as a number; out:
//! typed status messages in SI units ([`decode`]), assembled status cycles
//! with drop counts ([`CycleAssembler`]), odometry ([`Odometry`]), and encoded
//! 0x413 motion and configuration commands and the 0x412 shutdown
//! ([`encode_motion`], [`encode_config`], [`encode_shutdown`]). Model
//! constants and calibratable scales live in a [`RobotProfile`] loaded from
//! TOML. Called by the recorder, the runtime, the simulator, the log tools and
//! the dataset converter alike, so every raw count becomes an SI value at
//! exactly one place: here.
//!
//! This crate never touches sockets, files or clocks, and never panics on
//! input: a short frame is a [`DecodeError`], an unknown identifier is a
//! [`RmpMessage::Unknown`] value.
//!
//! The protocol facts come from `shared/RMP-PROTOCOL.md`, itself compiled
//! from public open-source RMP drivers.

pub mod bus;
mod command;
mod cycle;
pub mod error_frame;
mod frame;
mod guarded;
mod mode;
mod odometry;
mod profile;
pub mod sensor;
mod status;
mod teleop;

pub use bus::{Bus, BusFrame, Clock, MIN_COMMAND_GAP_NS, MemoryBus, MemoryBusError, VirtualClock};
pub use command::{
    ConfigCommand, IntegratorMask, MotionCommand, MotionCounts, TURN_COMMAND_LIMIT_COUNTS,
    VELOCITY_COMMAND_LIMIT_COUNTS, encode_config, encode_motion, encode_shutdown, is_shutdown,
    motion_counts,
};
pub use cycle::{CycleAssembler, CycleEvent, CycleStats, StatusCycle};
pub use error_frame::ErrorFrame;
pub use frame::{CanFrame, FrameError, MAX_STANDARD_ID, id, put_integrator_i32};
pub use guarded::GuardedOdometry;
pub use mode::OperationalMode;
pub use odometry::{Odometry, Pose2};
pub use profile::{ProfileError, RmpModel, RobotProfile};
pub use status::{
    Attitude, BatteryAndMode, CommandEcho, CuStatus, DecodeError, Displacement, GainSchedule,
    MotorTorque, RmpMessage, StatusWord1, WheelDisplacement, WheelSpeeds, decode,
};
pub use teleop::{
    IncrementalTeleop, ScriptEvent, TeleopError, TeleopIncrements, TeleopInput, TeleopKey,
    TeleopLimits, TeleopScript,
};
