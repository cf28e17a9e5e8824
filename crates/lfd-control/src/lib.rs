//! The runtime's control core, sans-io: what `lfd-run` does between the bus
//! and the policy, as a pure state machine.
//!
//! In: every received CAN frame with its receive time
//! ([`ControlCore::on_frame`]), a tick at the control rate with the measured
//! duration of the previous step ([`ControlCore::tick`]), and stop requests
//! ([`ControlCore::request_stop`]). Out: per tick one 0x413 motion command
//! within the speed and acceleration limits ([`CommandLimits`]: the stricter
//! of the bundle's action spec and the robot profile), the `/policy/step`
//! record of how it was made ([`StepRecord`]), safety events
//! ([`CoreEvent`]) and the episode's end ([`EndReason`]). Inside: the status
//! cycle assembler and odometry of `lfd-rmp`, the task's own observation
//! function and success criterion (`lfd-task`, the same function the dataset
//! converter calls), and a [`Predictor`] (the bundle's `lfd_policy::Policy`
//! of any kind through [`PolicyPredictor`], or whatever a test injects).
//! A DWL policy samples its source at every predicting step with one draw
//! of a seeded [`SelectionStream`] (SplitMix64, 53-bit draws in [0, 1)); the
//! step record names the predicting sub-policy, its support class and the
//! draw, so a replay from the logged seed reproduces the run. The safety rules are documented on
//! [`ControlCore`].
//!
//! Besides the safety stops, the maximum duration and a stop request, an
//! episode ends by its [`EndRule`] ([`ControlConfig::end_rule`]):
//! [`EndRule::OnSuccess`] (the config's default) ends it the moment the
//! task's success criterion holds; [`EndRule::AtRest`] (what `lfd-run` uses
//! by default, with the positioning world's 15 still steps below 0.02 m/s
//! and 0.05 rad/s, not before 1 s) ends it once the robot has stopped, as
//! [`EndReason::GoalReached`] inside the criterion and
//! [`EndReason::AtRestNotAtGoal`] outside it. Positioning's criterion
//! (within 1 m and pi/2) is an evaluation threshold, so ending on it stops
//! the robot about a metre short of the goal; at rest, the policy finishes
//! its approach.
//!
//! Two teacher features ride on the same bus ([`teacher`]): dead-man mode
//! ([`ControlConfig::deadman_timeout_ns`], `lfd-run --deadman`) holds the
//! robot (zero commands, a `deadman_released` event) whenever the
//! teacher's heartbeat says the enable key is up or is older than the
//! timeout (200 ms by default, on the runtime's clock), and drives again,
//! ramping from zero, once it is held; a takeover
//! ([`TeacherRequest::TakeOver`]) makes the next step send the zero command
//! and the [`RuntimeNotice::TakenOver`] notice, after which the core sends
//! no motion at all ([`StepMode::Takeover`] records the teacher's 0x413 as
//! `a`) until the handback ([`TeacherRequest::HandBack`], sent by teleop
//! after its own last command) or the episode's end. So the two senders
//! never command the robot at once.
//!
//! Called by `lfd-run` (crate `lfd-robot`) on the robot, by its replay of an
//! execution log (which reproduces the logged commands bit for bit, since
//! the core is deterministic and every input is in the log), and by tests
//! and benchmarks.
//!
//! This crate does no I/O, reads no clock, starts no thread and never panics
//! on input (a test scans its source): time is an argument, and a bad frame,
//! a NaN or a failing predictor becomes a zero command and an event. It
//! never produces a motion command while a fault is reported, while its
//! inputs are stale, or after the episode ended.

#![forbid(unsafe_code)]

mod core;
mod limits;
mod record;
mod selection;
pub mod teacher;

pub use crate::core::{
    ControlConfig, ControlCore, ControlSetup, CoreStats, CycleReport, DEFAULT_DROPPED_CYCLES_BURST,
    DEFAULT_FIRST_STATUS_TIMEOUT_NS, DEFAULT_MAX_CONSECUTIVE_OVERRUNS, DEFAULT_RATE_HZ,
    DEFAULT_REST_MIN_ELAPSED_NS, DEFAULT_REST_OMEGA_EPS_RADPS, DEFAULT_REST_STILL_STEPS,
    DEFAULT_REST_V_EPS_MPS, DEFAULT_RESUME_AFTER_CYCLES, DEFAULT_STATUS_TIMEOUT_NS, EndRule,
    FrameOutput, MAX_RATE_HZ, MIN_RATE_HZ, Predictor, StepOutput,
};
pub use limits::{AxisLimits, CommandLimits};
pub use record::{CoreEvent, EndReason, HoldReason, StateRecord, StepMode, StepRecord, Trigger};
pub use selection::{PolicyPredictor, SelectionStream, seed_from_time_ns};
pub use teacher::{
    DEADMAN_HEARTBEAT_ID, DEADMAN_HEARTBEAT_PERIOD_NS, DEFAULT_DEADMAN_TIMEOUT_NS,
    RUNTIME_NOTICE_ID, RuntimeNotice, TEACHER_REQUEST_ID, TeacherRequest,
};

/// Why a core could not be set up. Each variant says what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The action spec is not the RMP's `(v, omega)`.
    #[error("the action space [{found}] is not the RMP's (v, omega)")]
    ActionSpace {
        /// The spec's dimension names.
        found: String,
    },
    /// The bundle's action dimensions are not those of a task whose actions
    /// are not the speeds (ball interception's changes of speed).
    #[error("the action space [{found}] is not task {task}'s [{expected}]")]
    TaskActionSpace {
        /// The task.
        task: String,
        /// The task's action dimension names.
        expected: String,
        /// The bundle's dimension names.
        found: String,
    },
    /// The action spec is malformed.
    #[error("invalid action spec: {reason}")]
    ActionSpec {
        /// What is wrong (dimension and rule).
        reason: String,
    },
    /// The spec's range and the profile's limit leave nothing in between.
    #[error(
        "{what} limits are empty: the action spec allows [{spec_min}, {spec_max}], robot profile `{profile}` allows +-{profile_max}"
    )]
    EmptyLimits {
        /// Which axis.
        what: &'static str,
        /// Spec minimum.
        spec_min: f64,
        /// Spec maximum.
        spec_max: f64,
        /// Profile name.
        profile: String,
        /// Profile limit.
        profile_max: f64,
    },
    /// A configuration value is out of range.
    #[error("control configuration: `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
        /// The rule.
        reason: &'static str,
    },
    /// The task cannot compute an observation with the given context.
    #[error("the task context does not fit task `{task}`: {source}")]
    Context {
        /// Task name.
        task: String,
        /// Why.
        source: lfd_task::Error,
    },
}
