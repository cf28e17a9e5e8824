//! Simulated robots and worlds for the learning-from-demonstration
//! toolchain: a Segway RMP that speaks the RMP CAN protocol, the
//! spatial-positioning world built on it, and programmed teachers.
//!
//! In: a [`lfd_rmp::RobotProfile`], seeds, noise levels, CAN frames, and
//! controllers (fitted policies, teachers); out: the robot's true pose and
//! 100 Hz status cycles, whole episodes (steps with `z`, `a`, poses and
//! prediction records, the task's metrics) and their MCAP logs in exactly
//! the robot's format, and the feedback teacher's annotation files.
//!
//! - [`RmpPlant`] is the robot: a differential-drive plant with the
//!   profile's speed, turn-rate and acceleration limits, integrators,
//!   servo frame counter, attitude, torques, batteries, operational mode,
//!   status words and command timeout. Callers step it with a time delta.
//! - [`run_node`] is the 100 Hz loop of the `lfd-rmp-sim` binary, generic
//!   over a [`SimBus`]; [`VirtualBus`] runs it on a virtual clock in tests.
//! - [`PositioningWorld`] runs the plant in-process with a 30 Hz control
//!   loop that sees only the odometry a robot would compute from the
//!   status frames, for any [`Controller`]: a fitted policy through
//!   [`PolicyController`], or the [`DemonstrationTeacher`], which drives
//!   only through `lfd-rmp`'s incremental teleop keys. Executions run
//!   through the runtime's own control core (`lfd-control`). Each episode
//!   is written as the log `lfd-record` (demonstrations) or `lfd-run`
//!   (executions: `/policy/step`, `/run/event`, the bundle attached) would
//!   write, so it flows through the same dataset converter.
//! - [`FeedbackTeacher`] reviews an execution from a [`ReviewView`] (the
//!   drawn path, its support colours and the visible outcome) and answers
//!   with an `lfd-feedback` annotation using the task's operators.
//! - Goal sets for the positioning study: [`GoalBounds`],
//!   [`DEMONSTRATION_GOALS`], seeded practice and test sets.
//!
//! The plant, the node loop, the world and the teachers read no clock,
//! open no socket, spawn no thread and draw no unseeded randomness: time
//! is an argument (or comes through the [`SimBus`]), and all noise and
//! every teacher's choice come from ChaCha8 streams of explicit seeds, so
//! the same seeds give the same episodes and the same log bytes. Logs are
//! built in memory; the only files the library writes are the ones it is
//! asked to ([`EpisodeLog::write_to`], [`write_file_atomically`]), always
//! to a temporary name renamed into place. It never panics on any frame it
//! is handed. The binary `lfd-rmp-sim` (`src/bin/lfd-rmp-sim.rs`, feature
//! `rmp-sim-bin`) is the only part that touches SocketCAN.

mod files;
mod goals;
mod node;
mod noise;
mod plant;
mod policy_controller;
mod records;
mod seeded;
mod simlog;
pub mod teachers;
mod world;

pub use files::write_file_atomically;
pub use goals::{
    BASELINE_DEMONSTRATION_ORDER, DEFAULT_PRACTICE_SEED, DEFAULT_TEST_SEED, DEMONSTRATION_GOALS,
    GoalBounds, GoalSetKind, TEST_SET_SIZE, baseline_demonstration_goals,
};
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
pub use policy_controller::PolicyController;
pub use records::{
    POLICY_STEP_SCHEMA_JSON, POLICY_STEP_SCHEMA_NAME, POLICY_STEP_TOPIC, PredictionRecord,
    RUN_EVENT_SCHEMA_JSON, RUN_EVENT_SCHEMA_NAME, RUN_EVENT_TOPIC,
};
pub use seeded::{SeededRng, derive_seed};
pub use simlog::SIM_IFACE;
pub use teachers::demonstration::{
    DemonstrationPhase, DemonstrationTeacher, DemonstrationTeacherConfig, KeyPress,
};
pub use teachers::feedback::{
    FeedbackStyle, FeedbackTeacher, FeedbackTeacherConfig, Review, Verdict,
};
pub use teachers::review::{ReviewPoint, ReviewView, VisibleOutcome};
pub use world::{
    Attachment, BUNDLE_MEDIA_TYPE, ControlError, ControlInput, ControlOutput, Controller,
    DEFAULT_LOG_EPOCH_NS, END_DELAY_NS, EPISODE_TIME_SPACING_NS, EndReason, EndRule, EpisodeLog,
    EpisodeResult, EpisodeSpec, FRAME_SPACING_NS, PositioningWorld, WorldConfig, WorldStep,
    goal_context, step_offset_ns,
};

/// What can go wrong in the simulator library.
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
    /// The world cannot run this task.
    #[error("the positioning world cannot run task `{task}`: {reason}")]
    UnsupportedTask {
        /// Task name.
        task: String,
        /// Why.
        reason: &'static str,
    },
    /// The task refused a state or context.
    #[error("{what}: {source}")]
    Task {
        /// What the world was doing.
        what: &'static str,
        /// The task's error.
        source: lfd_task::Error,
    },
    /// The runtime's control core refused its setup.
    #[error("the runtime's control core: {source}")]
    Control {
        /// Its error.
        source: lfd_control::Error,
    },
    /// The control core computed another observation than the world (a bug
    /// in one of them: they run the same function on the same frames).
    #[error("step {step}: the control core's observation {core:?} is not the world's {world:?}")]
    CoreDisagrees {
        /// The step.
        step: u64,
        /// The world's `z`.
        world: Vec<f64>,
        /// The core's.
        core: Option<Vec<f64>>,
    },
    /// A value did not serialize to JSON.
    #[error("{what} does not serialize to JSON: {message}")]
    Json {
        /// What.
        what: &'static str,
        /// serde_json's message.
        message: String,
    },
    /// A teleop setting was rejected.
    #[error("teacher's teleop: {source}")]
    Teleop {
        /// The teleop error.
        source: lfd_rmp::TeleopError,
    },
    /// Writing the in-memory log failed.
    #[error("simulated log: {what}: {source}")]
    Log {
        /// What was being written.
        what: &'static str,
        /// The writer's error.
        source: lfd_log::LogError,
    },
    /// `lfd-feedback` refused an annotation or an operator set.
    #[error("{what}: {source}")]
    Feedback {
        /// What was being done.
        what: &'static str,
        /// Its error (with file and line), boxed: it is large.
        source: Box<lfd_feedback::Error>,
    },
    /// An operator set lacks an operator (or parameter) the feedback
    /// teacher's rules use.
    #[error("operator set `{set}` offers no `{operator}`{}", param.map(|p| format!(" with parameter `{p}`")).unwrap_or_default())]
    MissingOperator {
        /// The set.
        set: String,
        /// The operator.
        operator: &'static str,
        /// The parameter, when the operator exists without it.
        param: Option<&'static str>,
    },
    /// No status cycle arrived at power-up (cannot happen with a healthy
    /// plant; kept so that it is an error, not a hang).
    #[error("episode {episode_id}: the simulated robot sent no status")]
    NoStatus {
        /// The episode.
        episode_id: u32,
    },
    /// An episode ended before its first step.
    #[error("the episode starting at {start_ns} ns has no step")]
    EmptyEpisode {
        /// Start time.
        start_ns: u64,
    },
    /// A review needs a path.
    #[error("episode {episode_id}: nothing to review (empty path)")]
    EmptyReview {
        /// The episode.
        episode_id: u64,
    },
    /// The episode was run without a log, so it has no hash to name it by.
    #[error("episode {episode_id} was run without a log: it has no hash for annotations")]
    NoLog {
        /// The episode.
        episode_id: u32,
    },
    /// A file could not be written.
    #[error("{}: {op} failed: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The operation.
        op: &'static str,
        /// The OS error (an I/O error, named through the one module
        /// that does file I/O).
        source: files::IoError,
    },
}

#[cfg(test)]
mod tests;
