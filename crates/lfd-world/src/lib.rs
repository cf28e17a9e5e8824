//! The simulated worlds the studies run in, their goal sets and their
//! programmed teachers: the simulated RMP (`lfd-rmp-sim`) plus whatever a
//! task needs beyond it, with every execution run through the runtime's own
//! loop (`lfd-runtime`) and every episode written as the robot's log.
//!
//! In: a world configuration (robot profile, noise, task), episode specs,
//! fitted policies in verified bundles, teachers; out: whole episodes (steps
//! with `z`, `a`, odometry and true poses, prediction records, the task's
//! metrics) and their MCAP logs in exactly the robot's format, and the
//! feedback teacher's annotation files.
//!
//! - [`PositioningWorld`] (thesis 5.3): the plant on a virtual-clock bus.
//!   Executions are [`lfd_runtime::run_into`] over it (what `lfd-run` runs on
//!   the robot); demonstrations are a teacher driving through teleop while a
//!   recorder logs what it hears. It is the worked example of the world
//!   extension point (ARCHITECTURE.md, "Adding a world").
//! - [`DemonstrationTeacher`] drives only through `lfd-rmp`'s incremental
//!   teleop keys; [`FeedbackTeacher`] reviews an execution from a
//!   [`ReviewView`] (the drawn path, its support colours and the visible
//!   outcome) and answers with an `lfd-feedback` annotation.
//! - The trajectory-following study (thesis 5.2): the same world with the
//!   task `trajectory-following` ([`WorldConfig::trajectory_following`]),
//!   episodes along a path ([`EpisodeSpec::trajectory_execution`]) that end
//!   at the path's end ([`TRAJECTORY_EXECUTION_END_RULE`]), the advisor's
//!   subgoals ([`study_subgoals`]) and the go-to-subgoal
//!   [`SubgoalTeacher`], which also drives only through teleop keys; a
//!   programmed reference, the pure-pursuit [`PathFollower`].
//! - The ball-interception study (thesis 3.2, [`ball`]): the `ball-sim`
//!   robot, seeded ball starts, the ball sensor on the bus, the
//!   hand-written teacher and, in [`teachers::critic`], the critic.
//! - The simplified racetrack (thesis 7.2, [`racetrack`]): the `track-sim`
//!   robot on a track file, the range-finders on the bus, and the
//!   teleoperating [`teachers::track::TrackTeacher`].
//! - Goal sets for the positioning study: [`GoalBounds`],
//!   [`DEMONSTRATION_GOALS`], seeded practice and test sets.
//!
//! The worlds and teachers read no clock, open no socket, spawn no thread
//! and draw no unseeded randomness: time is the bus's virtual clock, and
//! all noise and every teacher's choice come from ChaCha8 streams of
//! explicit seeds, so the same seeds give the same episodes and the same
//! log bytes. Logs are built in memory; the only files the library writes
//! are the ones it is asked to ([`EpisodeLog::write_to`],
//! [`write_file_atomically`]), through `lfd-fs`.

pub mod ball;
mod files;
mod goals;
pub mod racetrack;
mod records;
mod reference;
mod simlog;
pub mod teachers;
mod trajectory;
mod world;

pub use files::write_file_atomically;
pub use goals::{
    BASELINE_DEMONSTRATION_ORDER, DEFAULT_PRACTICE_SEED, DEFAULT_TEST_SEED, DEMONSTRATION_GOALS,
    GoalBounds, GoalSetKind, TEST_SET_SIZE, baseline_demonstration_goals,
};
pub use lfd_rmp_sim::{NoiseConfig, SeededRng, derive_seed};
pub use records::PredictionRecord;
pub use reference::{
    POSITION_ONLY_STOP_M, REFERENCE_BRAKING_MPS2, REFERENCE_CRUISE_MPS, ReferencePolicy,
    ReferencePredictor, STRAIGHT_DISTANCE_M,
};
pub use simlog::SIM_IFACE;
pub use teachers::advisor::{
    TrajectoryAdvisor, TrajectoryAdvisorConfig, TrajectoryReview, TrajectoryVerdict,
};
pub use teachers::demonstration::{
    DemonstrationPhase, DemonstrationTeacher, DemonstrationTeacherConfig, KeyPress,
};
pub use teachers::feedback::{
    FeedbackStyle, FeedbackTeacher, FeedbackTeacherConfig, Review, Verdict,
};
pub use teachers::review::{ReviewPoint, ReviewView, VisibleOutcome};
pub use teachers::subgoal::{Subgoal, SubgoalTeacher};
pub use trajectory::{
    PATH_FOLLOWER_LOOKAHEAD_M, PATH_FOLLOWER_MAX_TURN_RADPS, PathFollower, STUDY_SUBGOAL_COUNT,
    TRAJECTORY_EXECUTION_END_RULE, TRAJECTORY_EXECUTION_MAX_DURATION_S, format_waypoints,
    parse_waypoints, study_subgoals,
};
pub use world::{
    ControlError, ControlInput, ControlOutput, Controller, DEFAULT_LOG_EPOCH_NS,
    DEMONSTRATION_MAX_DURATION_S, DemonstrationEnd, END_DELAY_NS, EPISODE_TIME_SPACING_NS,
    EXECUTION_END_RULE, EXECUTION_MAX_DURATION_S, EpisodeEnd, EpisodeLog, EpisodeResult,
    EpisodeSpec, PositioningWorld, SIM_RUNTIME_NAME, WorldConfig, WorldStep, goal_context,
    selection_seed_for, step_offset_ns, trajectory_end_goal,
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
    #[error(transparent)]
    File(#[from] lfd_fs::Error),
    /// The simulated RMP refused its configuration.
    #[error(transparent)]
    Plant(#[from] lfd_rmp_sim::Error),
    /// The runtime's loop failed (its log).
    #[error(transparent)]
    Runtime(#[from] lfd_runtime::Error),
    /// The plant bus failed (cannot happen with the simulated plant; kept
    /// so that it is an error, not a panic).
    #[error("the simulated bus: {message}")]
    Bus {
        /// What failed.
        message: String,
    },
    /// A `sim.trajectory` text is not a path.
    #[error("trajectory waypoints, pair {pair}: {reason}")]
    TrajectoryText {
        /// Index of the offending `x,y` pair (0 for a path too short).
        pair: usize,
        /// Why.
        reason: String,
    },
    /// A spec of the wrong kind was handed to a runner.
    #[error("this runner runs {expected} episodes only")]
    WrongKind {
        /// The kind it runs.
        expected: &'static str,
    },
}
