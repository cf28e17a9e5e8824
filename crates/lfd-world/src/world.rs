//! The spatial-positioning world (thesis 5.3; ALGORITHMS 10.3): the
//! simulated RMP on a bus ([`lfd_rmp_sim::PlantBus`], a virtual clock), and
//! episodes written as the robot's logs. It is the worked example of a world
//! (ARCHITECTURE.md, "Adding a world"): the positioning task needs nothing
//! beyond the RMP plant, so its world only chooses goals, runs episodes and
//! scores them.
//!
//! # Executions
//!
//! An execution runs the runtime's own loop, [`lfd_runtime::run_into`], the
//! function `lfd-run` calls on the robot, over the plant bus: the same
//! application with its driver replaced. The control core computes `z`
//! from the frames it receives, the bundle's policy predicts (any kind; a
//! DWL policy samples its sources from the spec's `selection_seed`), the runtime's
//! limits apply, and the episode ends by the core's [`EndRule`]
//! ([`EXECUTION_END_RULE`]: at rest for 15 steps after the first second, or
//! [`EXECUTION_MAX_DURATION_S`]). The log is the one `lfd-run` writes
//! (`runtime` and `recorder` are `lfd-sim`, plus the simulator's seed and
//! noise), so a replay through the core reproduces its commands bit for bit.
//! The world keeps only what a person in the room sees: the plant's true
//! pose at each command.
//!
//! # Demonstrations
//!
//! A demonstration is a teacher driving through a teleop program (another
//! node on the bus) while a recorder logs what it hears, as `lfd-record`
//! does. The episode starts when the first status cycle has closed (the
//! teacher cannot act before it sees the robot); control step `k` is at
//! `t_k = start + round(k * 1e9 / 30)` ns, the dataset converter's grid.
//! At each step the teacher gets the observation `z` of the task, computed
//! from the latest status cycle closed at or before `t_k` (odometry pose;
//! `v` the mean wheel speed and `omega` the yaw rate of 0x402, as the
//! converter takes them), and the true pose (what the teacher sees). Its
//! command goes on the bus as a 0x413 at `t_k`; the recording host logs it
//! on `/can/rx` with the `/teleop/command` derived from it. A demonstration
//! ends when the teacher says it is done, or at
//! [`DEMONSTRATION_MAX_DURATION_S`]; the teleop program's last zero command
//! and the stop event follow [`END_DELAY_NS`] later. This is the only end
//! rule the world keeps of its own.
//!
//! Metrics are the task's, at the last step, from the true pose (what a
//! person measuring the floor would find); the same from odometry are kept
//! too.
//!
//! # Trajectory following
//!
//! The same world runs the trajectory-following task (thesis 5.2) when its
//! task is `trajectory-following` and the episode's spec carries a
//! trajectory ([`EpisodeSpec::trajectory_demonstration`],
//! [`EpisodeSpec::trajectory_execution`]): the task context is then the
//! path, not a goal, and the goal the logs record is the path's end.
//! Executions end by [`crate::TRAJECTORY_EXECUTION_END_RULE`] (module
//! `trajectory`).

use std::cell::Cell;
use std::collections::BTreeMap;
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::rc::Rc;
use std::sync::Arc;

use lfd_control::{
    ControlConfig, ControlSetup, EndReason, EndRule, PolicyPredictor, Predictor, StepMode,
    StepOutput,
};
use lfd_log::{EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, LogMetadata, LogWriter};
use lfd_policy::{Policy, SupportClass};
use lfd_rmp::{
    Bus, BusFrame, CanFrame, CycleAssembler, CycleStats, MotionCommand, Odometry, Pose2,
    RmpMessage, RobotProfile, decode, encode_motion, id,
};
use lfd_rmp_sim::{CYCLE_NS, FRAME_SPACING_NS, PlantBus, PlantConfig, RmpPlant};
use lfd_runtime::{BundleFile, RunConfig, RunObserver};
use lfd_task::{
    BallInterception, CONTROL_PERIOD_S, RobotState, Task, TaskContext, TaskMetrics, TraceStep,
    Trajectory, TrajectoryFollowing,
};
use lfd_track::Track;
use nalgebra::{Isometry2, Vector2};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::ball::{BALL_ROLLS_FROM_NS, BallSensor, BallStart};
use crate::records::PredictionRecord;
use crate::simlog::{SIM_IFACE, SimLog};
use lfd_rmp_sim::NoiseConfig;

/// Default log base time: 2023-11-14T22:13:20Z, a fixed instant so that
/// simulated logs are reproducible byte for byte.
pub const DEFAULT_LOG_EPOCH_NS: u64 = 1_700_000_000_000_000_000;

/// Log base times of consecutive episode ids are this far apart (1 h).
pub const EPISODE_TIME_SPACING_NS: u64 = 3_600_000_000_000;

/// A demonstration's stop event and final zero command follow its last
/// step by this much (1 ms, well before the next grid step).
pub const END_DELAY_NS: u64 = 1_000_000;

/// The longest execution (s).
pub const EXECUTION_MAX_DURATION_S: f64 = 20.0;

/// The longest demonstration (s).
pub const DEMONSTRATION_MAX_DURATION_S: f64 = 40.0;

/// How executions end: the runtime's default rule (at rest for 15 steps,
/// `|v| < 0.02 m/s`, `|omega| < 0.05 rad/s`, not before 1 s), as `lfd-run`
/// ends them on the robot.
pub const EXECUTION_END_RULE: EndRule = EndRule::AT_REST_DEFAULT;

/// The runtime's name in simulated logs (`lfd.run` and the `lfd` record).
pub const SIM_RUNTIME_NAME: &str = "lfd-sim";

/// Offset of control step `k` from the episode start (ns), the dataset
/// converter's grid at 30 Hz.
pub fn step_offset_ns(k: u64) -> u64 {
    (k as f64 * 1e9 * CONTROL_PERIOD_S).round() as u64
}

/// The world: robot, noise, task and log time base. Episodes are
/// independent: each starts a fresh plant at the origin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// The robot (limits, scales, track width).
    pub profile: RobotProfile,
    /// Plant noise (wheel slip and rotational dead-reckoning drift carry the
    /// odometry away from the true pose).
    pub noise: NoiseConfig,
    /// Task name (`positioning` or `positioning-with-action`).
    pub task: String,
    /// Base of the logs' time stamps (ns since the Unix epoch).
    pub log_epoch_ns: u64,
}

impl WorldConfig {
    /// The positioning world on an RMP 200 with level-1 noise.
    pub fn positioning() -> Self {
        Self {
            profile: RobotProfile::rmp200(),
            noise: NoiseConfig::default(),
            task: lfd_task::Positioning::NAME.to_owned(),
            log_epoch_ns: DEFAULT_LOG_EPOCH_NS,
        }
    }
}

/// The default selection seed of an episode: derived from its plant seed
/// and episode number (`lfd_rmp_sim::derive_seed`, label `selection`), so
/// different episodes draw unrelated streams and the same spec the same.
pub fn selection_seed_for(seed: u64, episode_id: u32) -> u64 {
    lfd_rmp_sim::derive_seed(seed, "selection", u64::from(episode_id))
}

/// One episode to run.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSpec {
    /// Episode number (in `/episode`, the log metadata and annotations).
    pub episode_id: u32,
    /// Demonstration (a teacher drives) or execution (a policy drives).
    pub kind: EpisodeKind,
    /// The goal, in the odometry frame (the robot starts at its origin).
    pub goal: Goal,
    /// Seed of the plant's noise.
    pub seed: u64,
    /// Seed of the runtime's selection draw stream (the sampled sources of
    /// a DWL policy; logged as `selection_seed`). The constructors derive it
    /// from `seed` and the episode number ([`selection_seed_for`]), so an
    /// execution is reproducible from its spec.
    pub selection_seed: u64,
    /// Teacher id (demonstrations).
    pub teacher: Option<String>,
    /// Primitive label.
    pub primitive: Option<String>,
    /// Longest episode (s).
    pub max_duration_s: f64,
    /// Keep the MCAP log (off for quick evaluations: the runtime still
    /// writes one, into a sink that keeps nothing).
    pub record_log: bool,
    /// The path to follow (trajectory following): when given, the task
    /// context is this path and `goal` is its end. `None` for positioning.
    pub trajectory: Option<Trajectory>,
    /// The start of a ball-interception episode (robot pose and ball, world
    /// frame): when given, the plant starts at the robot's pose, the ball
    /// sensor is on the bus and the task context is the ball; `goal` is the
    /// ball's start in the robot's start frame.
    pub ball: Option<BallStart>,
    /// The track of a racetrack episode: when given, the plant starts at
    /// the track's start pose, the range-finders are on the bus and the
    /// task context is the track; `goal` is the finish point in the
    /// robot's start frame.
    pub track: Option<Arc<Track>>,
}

impl EpisodeSpec {
    /// A demonstration by `teacher` to `goal`, logged.
    pub fn demonstration(episode_id: u32, goal: Goal, seed: u64, teacher: &str) -> Self {
        Self {
            episode_id,
            kind: EpisodeKind::Demonstration,
            goal,
            seed,
            selection_seed: selection_seed_for(seed, episode_id),
            teacher: Some(teacher.to_owned()),
            primitive: None,
            max_duration_s: DEMONSTRATION_MAX_DURATION_S,
            record_log: true,
            trajectory: None,
            ball: None,
            track: None,
        }
    }

    /// An execution to `goal`, logged, run by the runtime's loop.
    pub fn execution(episode_id: u32, goal: Goal, seed: u64) -> Self {
        Self {
            episode_id,
            kind: EpisodeKind::Execution,
            goal,
            seed,
            selection_seed: selection_seed_for(seed, episode_id),
            teacher: None,
            primitive: None,
            max_duration_s: EXECUTION_MAX_DURATION_S,
            record_log: true,
            trajectory: None,
            ball: None,
            track: None,
        }
    }

    /// A demonstration by `teacher` along `trajectory`, logged. The goal
    /// recorded is the path's end ([`trajectory_end_goal`]).
    pub fn trajectory_demonstration(
        episode_id: u32,
        trajectory: Trajectory,
        seed: u64,
        teacher: &str,
    ) -> Self {
        let goal = trajectory_end_goal(&trajectory);
        Self {
            trajectory: Some(trajectory),
            ..Self::demonstration(episode_id, goal, seed, teacher)
        }
    }

    /// An execution along `trajectory`, logged, run by the runtime's loop
    /// and ended by [`crate::TRAJECTORY_EXECUTION_END_RULE`], at most
    /// [`crate::TRAJECTORY_EXECUTION_MAX_DURATION_S`].
    pub fn trajectory_execution(episode_id: u32, trajectory: Trajectory, seed: u64) -> Self {
        let goal = trajectory_end_goal(&trajectory);
        Self {
            trajectory: Some(trajectory),
            max_duration_s: crate::TRAJECTORY_EXECUTION_MAX_DURATION_S,
            ..Self::execution(episode_id, goal, seed)
        }
    }

    /// A ball-interception demonstration from `start` by `teacher`, logged,
    /// ended by the world when the ball is intercepted or leaves the field
    /// (or the robot does), within
    /// [`crate::ball::BALL_EXECUTION_MAX_DURATION_S`].
    pub fn ball_demonstration(episode_id: u32, start: BallStart, seed: u64, teacher: &str) -> Self {
        let exec = Self::ball_execution(episode_id, start, seed);
        Self {
            kind: EpisodeKind::Demonstration,
            teacher: Some(teacher.to_owned()),
            ..exec
        }
    }

    /// A ball-interception execution from `start`, logged, run by the
    /// runtime's loop, ended by [`crate::ball::BALL_EXECUTION_END_RULE`]
    /// within [`crate::ball::BALL_EXECUTION_MAX_DURATION_S`] or by the world
    /// when the ball or the robot leaves the field.
    pub fn ball_execution(episode_id: u32, start: BallStart, seed: u64) -> Self {
        let b = start.ball_in_start_frame();
        let goal = Goal {
            x_m: b.x,
            y_m: b.y,
            theta_rad: 0.0,
        };
        Self {
            ball: Some(start),
            max_duration_s: crate::ball::BALL_EXECUTION_MAX_DURATION_S,
            ..Self::execution(episode_id, goal, seed)
        }
    }

    /// A racetrack demonstration on `track` by `teacher`, logged, ended by
    /// the world at the finish line or off the track, within
    /// [`crate::racetrack::TRACK_EXECUTION_MAX_DURATION_S`].
    pub fn track_demonstration(
        episode_id: u32,
        track: Arc<Track>,
        seed: u64,
        teacher: &str,
    ) -> Self {
        Self {
            kind: EpisodeKind::Demonstration,
            teacher: Some(teacher.to_owned()),
            ..Self::track_execution(episode_id, track, seed)
        }
    }

    /// A racetrack execution on `track`, logged, run by the runtime's loop
    /// from the track's start, ended by
    /// [`crate::racetrack::TRACK_EXECUTION_END_RULE`] at the finish line
    /// (as the core sees it), by the world off the track, or at
    /// [`crate::racetrack::TRACK_EXECUTION_MAX_DURATION_S`].
    pub fn track_execution(episode_id: u32, track: Arc<Track>, seed: u64) -> Self {
        let start = crate::racetrack::track_start_pose(&track);
        let world_from_start = Isometry2::new(Vector2::new(start.x_m, start.y_m), start.theta_rad);
        let line = track.centreline_m();
        let (a, b) = (line[line.len() - 2], line[line.len() - 1]);
        let finish = world_from_start.inverse_transform_point(&nalgebra::Point2::new(b[0], b[1]));
        let goal = Goal {
            x_m: finish.x,
            y_m: finish.y,
            theta_rad: lfd_task::wrap_angle((b[1] - a[1]).atan2(b[0] - a[0]) - start.theta_rad),
        };
        Self {
            track: Some(track),
            max_duration_s: crate::racetrack::TRACK_EXECUTION_MAX_DURATION_S,
            ..Self::execution(episode_id, goal, seed)
        }
    }

    /// Where the robot starts in the task's world frame when that is not
    /// the odometry origin: a ball episode's robot pose, a racetrack's start
    /// pose.
    pub fn start_pose(&self) -> Option<Pose2> {
        match (&self.ball, &self.track) {
            (Some(b), _) => Some(b.robot_world),
            (None, Some(t)) => Some(crate::racetrack::track_start_pose(t)),
            (None, None) => None,
        }
    }

    /// The same without a log (metrics and trace only; faster).
    pub fn without_log(mut self) -> Self {
        self.record_log = false;
        self
    }

    /// The task's context: the trajectory if the spec has one, else the
    /// goal.
    pub fn context(&self) -> TaskContext {
        episode_context(
            &self.goal,
            self.trajectory.as_ref(),
            self.ball.as_ref(),
            self.track.as_ref(),
        )
    }

    fn validate(&self) -> Result<(), Error> {
        let g = self.goal;
        for (field, value) in [
            ("goal.x_m", g.x_m),
            ("goal.y_m", g.y_m),
            ("goal.theta_rad", g.theta_rad),
        ] {
            if !value.is_finite() {
                return Err(Error::InvalidConfig {
                    field,
                    value,
                    reason: "must be finite",
                });
            }
        }
        let d = self.max_duration_s;
        if !(d.is_finite() && d > 0.0 && d <= 3600.0) {
            return Err(Error::InvalidConfig {
                field: "max_duration_s",
                value: d,
                reason: "must be a number of seconds in (0, 3600]",
            });
        }
        Ok(())
    }
}

/// A goal as a task context.
pub fn goal_context(goal: &Goal) -> TaskContext {
    TaskContext::goal_pose(goal.x_m, goal.y_m, goal.theta_rad)
}

/// An episode's task context: the ball when there is one, the track when
/// there is one, the trajectory when there is one, else the goal.
fn episode_context(
    goal: &Goal,
    trajectory: Option<&Trajectory>,
    ball: Option<&BallStart>,
    track: Option<&Arc<Track>>,
) -> TaskContext {
    match (trajectory, ball, track) {
        (_, Some(b), _) => TaskContext::ball(b.ball),
        (_, None, Some(t)) => TaskContext::track(Arc::clone(t)),
        (Some(t), None, None) => TaskContext::trajectory(t.clone()),
        (None, None, None) => goal_context(goal),
    }
}

/// The goal a trajectory episode records (`/episode`, the `lfd` record):
/// the path's end, heading along its last piece. The trajectory task judges
/// the end from it when a context has only the goal (a replay, a
/// conversion), the same way as from the path.
pub fn trajectory_end_goal(trajectory: &Trajectory) -> Goal {
    let end = trajectory.end();
    Goal {
        x_m: end.x,
        y_m: end.y,
        theta_rad: trajectory.end_heading_rad(),
    }
}

/// What a controller is given at one control step.
#[derive(Debug, Clone, Copy)]
pub struct ControlInput<'a> {
    /// Step index `k`.
    pub step_index: u64,
    /// Time since the episode start (s).
    pub time_s: f64,
    /// The task's observation, from odometry.
    pub z: &'a [f64],
    /// The robot state `z` was computed from: odometry pose, measured speeds.
    pub state: &'a RobotState,
    /// The episode's goal (in the odometry frame).
    pub goal: Goal,
    /// The robot's true pose: what a person in the room sees. Teachers may
    /// look at it; a policy must not (the runtime on a robot has no such
    /// thing).
    pub true_pose: Pose2,
}

/// What a controller answers.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlOutput {
    /// The command to send (clamped to the limits by the world).
    pub command: MotionCommand,
    /// How a policy predicted it (`None` for teachers).
    pub prediction: Option<PredictionRecord>,
    /// The driver is done (a teacher ending its demonstration).
    pub done: bool,
}

impl ControlOutput {
    /// A command with no prediction record.
    pub fn command(command: MotionCommand) -> Self {
        Self {
            command,
            prediction: None,
            done: false,
        }
    }
}

/// Why a controller could not produce a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct ControlError {
    /// What went wrong.
    pub message: String,
}

/// Whoever drives a demonstration: a programmed teacher, a test's script.
/// (Executions are driven by a bundle's policy through the runtime's loop.)
pub trait Controller {
    /// The command for this step.
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError>;
}

/// How a demonstration ended (the world's own rule; executions end by the
/// control core's [`EndReason`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DemonstrationEnd {
    /// The teacher said it was done.
    TeacherDone,
    /// The maximum duration was reached.
    MaxDuration,
    /// The teacher failed; the teleop program sent zero.
    TeacherFailed {
        /// Its message.
        message: String,
    },
    /// The observation could not be computed; the teleop program sent zero.
    ObservationFailed {
        /// The task's message.
        message: String,
    },
    /// The world saw the task end (ball interception: `intercepted`, or
    /// `left_field` when the ball or the robot left it).
    TaskEnded {
        /// What ended it.
        outcome: String,
    },
}

/// Why an episode ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEnd {
    /// An execution, ended by the control core.
    Execution(EndReason),
    /// A demonstration.
    Demonstration(DemonstrationEnd),
}

impl EpisodeEnd {
    /// The reason as written to the `/episode` stop event.
    pub fn as_text(&self) -> String {
        match self {
            Self::Execution(r) => r.as_str().into(),
            Self::Demonstration(DemonstrationEnd::TeacherDone) => "teacher_done".into(),
            Self::Demonstration(DemonstrationEnd::MaxDuration) => "max_duration".into(),
            Self::Demonstration(DemonstrationEnd::TeacherFailed { message }) => {
                format!("teacher failed: {message}")
            }
            Self::Demonstration(DemonstrationEnd::ObservationFailed { message }) => {
                format!("observation failed: {message}")
            }
            Self::Demonstration(DemonstrationEnd::TaskEnded { outcome }) => outcome.clone(),
        }
    }
}

/// One control step of an episode: what the robot saw and did.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldStep {
    /// Step index `k`.
    pub step_index: u64,
    /// Time since the episode start (s): `round(k * 1e9 / 30) / 1e9`.
    pub time_s: f64,
    /// Log time (ns since the Unix epoch).
    pub time_ns: u64,
    /// Odometry pose of the latest status cycle (what the robot knows).
    pub odom_pose: Pose2,
    /// True pose at `t_k` (what happened).
    pub true_pose: Pose2,
    /// Measured speed (mean of the wheel speeds of 0x402), m/s.
    pub v_mps: f64,
    /// Measured yaw rate (0x402), rad/s.
    pub omega_radps: f64,
    /// Observation.
    pub z: Vec<f64>,
    /// Action as the log records it: for executions the command sent (after
    /// the limits, `a` of `/policy/step`); for demonstrations the teleop
    /// command decoded from the 0x413 (`/teleop/command`). `[v, omega]`.
    pub a: [f64; 2],
    /// The controller's command before the limits.
    pub a_requested: [f64; 2],
    /// How the policy predicted (executions).
    pub prediction: Option<PredictionRecord>,
}

impl WorldStep {
    /// The odometry-based state the observation was computed from.
    pub fn state(&self) -> RobotState {
        RobotState::from_pose(
            self.odom_pose.x_m,
            self.odom_pose.y_m,
            self.odom_pose.theta_rad,
            self.v_mps,
            self.omega_radps,
        )
    }
}

/// The log of an episode, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLog {
    /// The MCAP file's bytes.
    pub bytes: Vec<u8>,
    /// Their SHA-256 (lowercase hex): the hash annotations name.
    pub sha256: String,
    /// CAN frames on `/can/rx`.
    pub frames: u64,
    /// `/teleop/command` messages.
    pub teleop_commands: u64,
}

impl EpisodeLog {
    /// A finished log's bytes and counts; hashes them.
    pub fn new(bytes: Vec<u8>, frames: u64, teleop_commands: u64) -> Self {
        Self {
            sha256: lfd_feedback::sha256_hex(&bytes),
            bytes,
            frames,
            teleop_commands,
        }
    }
}

/// Everything an episode produced.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeResult {
    /// Episode number.
    pub episode_id: u32,
    /// Demonstration or execution.
    pub kind: EpisodeKind,
    /// Task name.
    pub task: String,
    /// The goal.
    pub goal: Goal,
    /// Teacher id.
    pub teacher: Option<String>,
    /// Primitive label.
    pub primitive: Option<String>,
    /// Plant noise seed.
    pub seed: u64,
    /// Log time of the episode start event (ns).
    pub start_ns: u64,
    /// The steps, in order.
    pub steps: Vec<WorldStep>,
    /// Why it ended.
    pub end: EpisodeEnd,
    /// The task's metrics at the last step, from the true pose.
    pub metrics: TaskMetrics,
    /// The same from the odometry pose.
    pub odometry_metrics: TaskMetrics,
    /// The host side's cycle assembler counters.
    pub cycle_stats: CycleStats,
    /// The log, if one was recorded.
    pub log: Option<EpisodeLog>,
    /// The path followed (trajectory following), else `None`.
    pub trajectory: Option<Trajectory>,
    /// The start of a ball-interception episode, else `None`.
    pub ball: Option<BallStart>,
    /// The track of a racetrack episode, else `None`.
    pub track: Option<Arc<Track>>,
}

impl EpisodeResult {
    /// The episode's task context (its ball, its track, its trajectory,
    /// else its goal).
    pub fn context(&self) -> TaskContext {
        episode_context(
            &self.goal,
            self.trajectory.as_ref(),
            self.ball.as_ref(),
            self.track.as_ref(),
        )
    }

    /// Whether the task's success criterion held at the end (true pose).
    pub fn success(&self) -> bool {
        self.metrics.success
    }

    /// Final position error (m, true pose): the task's metric, or, for a
    /// task without one (trajectory following), the distance to the goal
    /// (there the path's end); for ball interception the closest approach
    /// to the ball; NaN without steps.
    pub fn position_error_m(&self) -> f64 {
        if self.ball.is_some() {
            // Ball interception: the closest approach to the ball.
            return self.metrics.get("min_ball_distance_m").unwrap_or(f64::NAN);
        }
        self.metrics.get("position_error_m").unwrap_or_else(|| {
            self.steps.last().map_or(f64::NAN, |s| {
                (self.goal.x_m - s.true_pose.x_m).hypot(self.goal.y_m - s.true_pose.y_m)
            })
        })
    }

    /// Final heading error (rad, true pose, in [0, pi]): the task's
    /// metric, or, for a task without one, against the goal's heading
    /// (there the path's heading at its end); 0 for ball interception,
    /// which has no heading to reach; NaN without steps.
    pub fn heading_error_rad(&self) -> f64 {
        if self.ball.is_some() {
            // Ball interception has no heading to reach.
            return 0.0;
        }
        self.metrics.get("heading_error_rad").unwrap_or_else(|| {
            self.steps.last().map_or(f64::NAN, |s| {
                lfd_task::angle_difference(self.goal.theta_rad, s.true_pose.theta_rad).abs()
            })
        })
    }

    /// Duration (s) from the first to the last step.
    pub fn duration_s(&self) -> f64 {
        self.steps.last().map_or(0.0, |s| s.time_s)
    }

    /// The executed episode as `lfd-feedback` applies annotations to it:
    /// odometry states (the dataset's), `z`, `a` and prediction records.
    /// Needs the log (its hash identifies the execution).
    pub fn execution_trace(&self) -> Result<lfd_feedback::ExecutionTrace, Error> {
        let log = self.log.as_ref().ok_or(Error::NoLog {
            episode_id: self.episode_id,
        })?;
        Ok(lfd_feedback::ExecutionTrace {
            log_sha256: log.sha256.clone(),
            episode_id: u64::from(self.episode_id),
            context: self.context(),
            primitive: self.primitive.clone(),
            steps: self
                .steps
                .iter()
                .map(|s| lfd_feedback::ExecutionStep {
                    step_index: s.step_index,
                    time_s: s.time_s,
                    state: s.state(),
                    z: s.z.clone(),
                    a: s.a.to_vec(),
                    prediction: s.prediction.as_ref().map(PredictionRecord::to_feedback),
                })
                .collect(),
        })
    }
}

/// The latest status cycle's view of the robot (a demonstration's host).
#[derive(Debug, Clone, Copy)]
struct Observed {
    /// Log time of the frame that closed the cycle.
    close_ns: u64,
    pose: Pose2,
    v_mps: f64,
    omega_radps: f64,
    /// The ball sensor's reading heard before the cycle closed (robot frame,
    /// m), as the control core and the converter take it.
    ball: Option<[f64; 2]>,
    /// The range-finders' reading heard before the cycle closed, the same
    /// way.
    ranges: Option<lfd_rmp::sensor::RangeReading>,
    /// The camera's border cubic heard before the cycle closed, the same
    /// way.
    border_cubic: Option<[f64; 4]>,
}

/// The recording host of a demonstration: what `lfd-record` does with what
/// it hears, plus the latest state for the teacher.
struct Recorder<'a> {
    profile: &'a RobotProfile,
    asm: CycleAssembler,
    odo: Odometry,
    latest: Option<Observed>,
    /// The ball sensor's latest reading (receive time, robot frame m; the
    /// point `None` once it says it does not see the ball).
    ball: Option<(u64, Option<[f64; 2]>)>,
    /// The range-finders' latest reading.
    ranges: Option<lfd_rmp::sensor::RangeReading>,
    /// The camera's latest border cubic.
    border_cubic: Option<[f64; 4]>,
    log: Option<SimLog>,
}

impl Recorder<'_> {
    /// A frame heard on the bus: logged, a 0x413 turned into the teleop
    /// command, status assembled and integrated.
    fn hear(&mut self, t_ns: u64, frame: &CanFrame) -> Result<(), Error> {
        if let Some(reading) = lfd_rmp::sensor::decode_ball(frame) {
            self.ball = Some((
                t_ns,
                match reading {
                    lfd_rmp::sensor::BallReading::Seen(p) => Some(p),
                    lfd_rmp::sensor::BallReading::NotSeen => None,
                },
            ));
        }
        if let Some(reading) = lfd_rmp::sensor::decode_ranges(frame) {
            self.ranges = Some(reading);
        }
        if let Some(cubic) = lfd_rmp::sensor::decode_border_cubic(frame) {
            self.border_cubic = Some(cubic);
        }
        if let Some(log) = self.log.as_mut() {
            log.can_rx(t_ns, frame)?;
            if frame.id == id::COMMAND
                && let Ok(RmpMessage::Command(c)) = decode(frame, self.profile)
            {
                log.teleop(t_ns, c, self.profile)?;
            }
        }
        if let Some(cycle) = self.asm.push_frame(t_ns, frame, self.profile).cycle() {
            if let Some(d) = cycle.displacement {
                self.odo.update(&d, self.profile);
            }
            let pose = self.odo.pose();
            if let Some(log) = self.log.as_mut() {
                log.status(cycle.end_time_ns, &cycle, pose)?;
            }
            if let (Some(_), Some(w)) = (cycle.displacement, cycle.wheel_speeds) {
                self.latest = Some(Observed {
                    close_ns: t_ns,
                    pose,
                    v_mps: 0.5 * (w.left_wheel_mps + w.right_wheel_mps),
                    omega_radps: w.yaw_rate_radps,
                    ball: self.ball.and_then(|(_, b)| b),
                    ranges: self.ranges,
                    border_cubic: self.border_cubic,
                });
            }
        }
        Ok(())
    }

    /// Hears everything on the bus up to and including `t_ns`.
    fn hear_until(&mut self, bus: &mut PlantBus, t_ns: u64) -> Result<(), Error> {
        loop {
            let wait_ns = t_ns.saturating_sub(bus.now_ns());
            match bus.recv(wait_ns).map_err(plant_bus_error)? {
                Some(BusFrame { time_ns, frame, .. }) => self.hear(time_ns, &frame)?,
                None => return Ok(()),
            }
        }
    }

    /// The teleop program sends `frame` now: the plant takes it and the
    /// recorder hears it.
    fn teleop_sends(&mut self, bus: &mut PlantBus, frame: &CanFrame) -> Result<(), Error> {
        let t_ns = bus.now_ns();
        bus.send(0, frame).map_err(plant_bus_error)?;
        self.hear(t_ns, frame)
    }
}

fn plant_bus_error(e: lfd_rmp_sim::PlantBusError) -> Error {
    Error::Bus {
        message: e.to_string(),
    }
}

/// A log sink that keeps nothing (evaluations without a log): the runtime
/// still writes its log, at the cost of serialising it, and nothing more.
#[derive(Debug, Default)]
struct Discard {
    pos: u64,
    len: u64,
}

impl Write for Discard {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pos += buf.len() as u64;
        self.len = self.len.max(self.pos);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Discard {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let base = |b: u64, d: i64| {
            b.checked_add_signed(d)
                .ok_or_else(|| std::io::Error::from(std::io::ErrorKind::InvalidInput))
        };
        self.pos = match to {
            SeekFrom::Start(n) => n,
            SeekFrom::End(d) => base(self.len, d)?,
            SeekFrom::Current(d) => base(self.pos, d)?,
        };
        Ok(self.pos)
    }
}

/// What an execution keeps of its steps besides the log; it asks the loop
/// to stop when the plant bus's stop flag is up (the world saw the episode
/// end: a ball off the field).
#[derive(Debug, Default)]
struct StepTrace {
    steps: Vec<StepOutput>,
    stop: Rc<Cell<bool>>,
}

impl RunObserver for StepTrace {
    fn stop_requested(&mut self) -> bool {
        self.stop.get()
    }

    fn on_step(&mut self, out: &StepOutput) {
        self.steps.push(out.clone());
    }
}

/// The spatial-positioning world. See the module documentation.
#[derive(Debug)]
pub struct PositioningWorld {
    config: WorldConfig,
    task: Box<dyn Task>,
    /// The track a racetrack world's evaluations and demonstrations run on
    /// when their spec does not name one ([`Self::with_track`]).
    track: Option<Arc<Track>>,
    /// Relative standard deviation of the range-finders' noise.
    range_noise_frac: f64,
    /// Relative standard deviation of the camera's noise on border points.
    camera_noise_frac: f64,
}

impl PositioningWorld {
    /// A world for `config`. The task must be a positioning task (its
    /// context is a goal) with the `(v, omega)` action space.
    pub fn new(config: WorldConfig) -> Result<Self, Error> {
        let task = lfd_task::task_by_name(&config.task).map_err(|source| Error::Task {
            what: "choosing the world's task",
            source,
        })?;
        // The tasks this world has the sensors and context for.
        const RUNS: [&str; 6] = [
            lfd_task::Positioning::NAME,
            lfd_task::Positioning::NAME_WITH_ACTION,
            lfd_task::TrajectoryFollowing::NAME,
            lfd_task::BallInterception::NAME,
            lfd_task::RacetrackRanges::NAME,
            lfd_task::RacetrackCamera::NAME,
        ];
        if !RUNS.contains(&task.name()) {
            return Err(Error::UnsupportedTask {
                task: config.task.clone(),
                reason: "no simulated world has this task's sensors yet",
            });
        }
        let spec = task.command_spec();
        if spec.len() != 2 || spec.index_of("v") != Some(0) || spec.index_of("omega") != Some(1) {
            return Err(Error::UnsupportedTask {
                task: config.task.clone(),
                reason: "the world drives a differential-drive robot: commands must be (v, omega)",
            });
        }
        // Building a plant validates the profile and noise.
        RmpPlant::new(PlantConfig::new(config.profile.clone(), 0).with_noise(config.noise))?;
        Ok(Self {
            config,
            task,
            track: None,
            range_noise_frac: crate::racetrack::TRACK_NOISE_FRAC,
            camera_noise_frac: crate::racetrack::CAMERA_NOISE_FRAC,
        })
    }

    /// The positioning world with its defaults ([`WorldConfig::positioning`]).
    pub fn positioning() -> Result<Self, Error> {
        Self::new(WorldConfig::positioning())
    }

    /// The world running the trajectory-following task
    /// ([`WorldConfig::trajectory_following`]).
    pub fn trajectory_following() -> Result<Self, Error> {
        Self::new(WorldConfig::trajectory_following())
    }

    /// Refuses a spec whose context does not fit the world's task: a
    /// trajectory-following world runs episodes along a trajectory, every
    /// other task's episodes have none.
    fn check_context(&self, spec: &EpisodeSpec) -> Result<(), Error> {
        let intercepts = self.config.task == BallInterception::NAME;
        match (intercepts, spec.ball.is_some()) {
            (true, false) => {
                return Err(Error::UnsupportedTask {
                    task: self.config.task.clone(),
                    reason: "an episode of this task needs a ball start (EpisodeSpec::ball_execution)",
                });
            }
            (false, true) => {
                return Err(Error::UnsupportedTask {
                    task: self.config.task.clone(),
                    reason: "the episode has a ball, which only `ball-interception` intercepts",
                });
            }
            _ => {}
        }
        let drives = crate::racetrack::is_track_task(&self.config.task);
        match (drives, spec.track.is_some()) {
            (true, false) => {
                return Err(Error::UnsupportedTask {
                    task: self.config.task.clone(),
                    reason: "an episode of this task needs a track (EpisodeSpec::track_execution)",
                });
            }
            (false, true) => {
                return Err(Error::UnsupportedTask {
                    task: self.config.task.clone(),
                    reason: "the episode has a track, which only the racetrack tasks drive",
                });
            }
            _ => {}
        }
        let follows = self.config.task == TrajectoryFollowing::NAME;
        match (follows, spec.trajectory.is_some()) {
            (true, false) => Err(Error::UnsupportedTask {
                task: self.config.task.clone(),
                reason: "an episode of this task needs a trajectory (EpisodeSpec::trajectory_*)",
            }),
            (false, true) => Err(Error::UnsupportedTask {
                task: self.config.task.clone(),
                reason: "the episode has a trajectory, which only `trajectory-following` follows",
            }),
            _ => Ok(()),
        }
    }

    /// The same world with `track` as its track (a racetrack world's
    /// evaluations and the offline stages run on it).
    pub fn with_track(mut self, track: Arc<Track>) -> Self {
        self.track = Some(track);
        self
    }

    /// The same world with the range-finders' noise at `frac` of each range
    /// (standard deviation; default [`crate::racetrack::TRACK_NOISE_FRAC`]).
    pub fn with_range_noise(mut self, frac: f64) -> Self {
        self.range_noise_frac = frac;
        self
    }

    /// The same world with the camera's noise at `frac` of each border
    /// point's coordinates (default [`crate::racetrack::CAMERA_NOISE_FRAC`]).
    pub fn with_camera_noise(mut self, frac: f64) -> Self {
        self.camera_noise_frac = frac;
        self
    }

    /// The world's track, if it has one.
    pub fn track(&self) -> Option<&Arc<Track>> {
        self.track.as_ref()
    }

    /// The configuration.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// The task.
    pub fn task(&self) -> &dyn Task {
        self.task.as_ref()
    }

    /// Log base time of an episode id.
    pub fn episode_base_ns(&self, episode_id: u32) -> u64 {
        self.config
            .log_epoch_ns
            .saturating_add(u64::from(episode_id).saturating_mul(EPISODE_TIME_SPACING_NS))
    }

    /// A fresh plant on a bus at the episode's base time.
    fn plant_bus(&self, spec: &EpisodeSpec) -> Result<PlantBus, Error> {
        self.plant_bus_with(spec, Rc::new(Cell::new(Some(BALL_ROLLS_FROM_NS))))
    }

    /// A fresh plant on a bus; a ball episode's ball rolls from the time in
    /// `ball_rolls_from_ns` once it is set.
    fn plant_bus_with(
        &self,
        spec: &EpisodeSpec,
        ball_rolls_from_ns: Rc<Cell<Option<u64>>>,
    ) -> Result<PlantBus, Error> {
        let mut config =
            PlantConfig::new(self.config.profile.clone(), spec.seed).with_noise(self.config.noise);
        if let Some(p) = spec.start_pose() {
            config = config.with_start_pose(p);
        }
        let plant = RmpPlant::new(config)?;
        let mut bus =
            PlantBus::virtual_clock(plant, SIM_IFACE, self.episode_base_ns(spec.episode_id));
        if let Some(b) = &spec.ball {
            bus.sensor = Some(Box::new(BallSensor::new(b, ball_rolls_from_ns)));
        }
        if let Some(t) = &spec.track {
            bus.sensor = Some(if self.config.task == lfd_task::RacetrackCamera::NAME {
                Box::new(crate::racetrack::CameraSensor::new(
                    Arc::clone(t),
                    spec.seed,
                    self.camera_noise_frac,
                ))
            } else {
                Box::new(crate::racetrack::RangeSensor::new(
                    Arc::clone(t),
                    spec.seed,
                    self.range_noise_frac,
                ))
            });
        }
        Ok(bus)
    }

    /// The simulator's own extras of every log: world, seed and noise.
    fn put_sim_extras(&self, meta: &mut LogMetadata, spec: &EpisodeSpec) {
        let n = self.config.noise;
        let world = if spec.ball.is_some() {
            "ball"
        } else if spec.track.is_some() {
            "racetrack"
        } else if spec.trajectory.is_some() {
            "trajectory"
        } else {
            "positioning"
        };
        meta.extra.insert("sim.world".into(), world.into());
        if let Some(b) = &spec.ball {
            meta.extra.insert("sim.ball".into(), b.to_text());
        }
        if let Some(t) = &spec.track {
            meta.extra.insert("sim.track".into(), t.name().to_owned());
        }
        if let Some(t) = &spec.trajectory {
            meta.extra
                .insert("sim.trajectory".into(), crate::format_waypoints(t));
        }
        meta.extra.insert("sim.seed".into(), spec.seed.to_string());
        meta.extra.insert(
            "sim.noise".into(),
            format!(
                "wheel_slip_frac={},attitude_deg={},rate_degps={},torque_nm={}",
                n.wheel_slip_frac, n.attitude_deg, n.rate_degps, n.torque_nm
            ),
        );
    }

    /// The log metadata of a demonstration: this build, the profile, and
    /// the keys `lfd-record` writes (with `recorder = lfd-sim`), plus the
    /// simulator's seed and noise.
    pub fn log_metadata(&self, spec: &EpisodeSpec) -> LogMetadata {
        let mut meta = LogMetadata::for_this_build(self.config.profile.clone());
        let kind = match spec.kind {
            EpisodeKind::Demonstration => "demonstration",
            EpisodeKind::Execution => "execution",
        };
        let mut put = |k: &str, v: String| {
            meta.extra.insert(k.to_owned(), v);
        };
        put("recorder", SIM_RUNTIME_NAME.into());
        put("task", self.config.task.clone());
        put("kind", kind.into());
        put("episode_id", spec.episode_id.to_string());
        put("interfaces", SIM_IFACE.into());
        if let Some(t) = &spec.teacher {
            put("teacher", t.clone());
        }
        if let Some(p) = &spec.primitive {
            put("primitive", p.clone());
        }
        put("goal", lfd_runtime::format_goal(&spec.goal));
        self.put_sim_extras(&mut meta, spec);
        meta
    }

    fn episode_event(
        &self,
        spec: &EpisodeSpec,
        event: EpisodeEventKind,
        reason: Option<String>,
    ) -> EpisodeEvent {
        EpisodeEvent {
            event,
            episode_id: spec.episode_id,
            kind: spec.kind,
            task: self.config.task.clone(),
            goal: Some(spec.goal),
            teacher: spec.teacher.clone(),
            primitive: spec.primitive.clone(),
            reason,
        }
    }

    /// Runs one demonstration with `teacher` driving through a teleop
    /// program (module documentation). Deterministic: the same
    /// configuration, spec and teacher (same seed) give the same steps and
    /// the same log bytes. The world only clamps the teacher's commands to
    /// the action spec, as a teleop program's limits would.
    pub fn run_demonstration(
        &self,
        spec: &EpisodeSpec,
        teacher: &mut dyn Controller,
    ) -> Result<EpisodeResult, Error> {
        spec.validate()?;
        self.check_context(spec)?;
        if spec.kind != EpisodeKind::Demonstration {
            return Err(Error::WrongKind {
                expected: "demonstration",
            });
        }
        let profile = &self.config.profile;
        let rolls_from = Rc::new(Cell::new(None));
        let mut bus = self.plant_bus_with(spec, Rc::clone(&rolls_from))?;
        let base_ns = bus.start_ns();
        let log = if spec.record_log {
            let label = format!("episode-{}.mcap", spec.episode_id);
            Some(SimLog::new(&self.log_metadata(spec), &label)?)
        } else {
            None
        };
        let mut rec = Recorder {
            profile,
            asm: CycleAssembler::new(),
            odo: Odometry::new(Pose2::default()),
            latest: None,
            ball: None,
            ranges: None,
            border_cubic: None,
            log,
        };
        // Power-up: the episode starts when the first status cycle closed
        // (within ten cycles of a healthy plant).
        let power_up_ns = base_ns + 10 * CYCLE_NS + 16 * FRAME_SPACING_NS;
        // A ball episode waits for a cycle that closed with the ball heard,
        // a racetrack episode for one with its track sensor heard.
        while rec.latest.is_none_or(|o| {
            (spec.ball.is_some() && o.ball.is_none())
                || (spec.track.is_some() && o.ranges.is_none() && o.border_cubic.is_none())
        }) {
            let wait_ns = power_up_ns.saturating_sub(bus.now_ns());
            match bus.recv(wait_ns).map_err(plant_bus_error)? {
                Some(BusFrame { time_ns, frame, .. }) => rec.hear(time_ns, &frame)?,
                None => break,
            }
        }
        let start_ns = rec.latest.map(|o| o.close_ns).ok_or(Error::NoStatus {
            episode_id: spec.episode_id,
        })?;
        // The ball rolls from the first step.
        rolls_from.set(Some(start_ns - base_ns));
        if let Some(log) = rec.log.as_mut() {
            log.episode(
                start_ns,
                &self.episode_event(spec, EpisodeEventKind::Start, None),
            )?;
        }
        let (steps, end) = self.demonstration_steps(spec, teacher, &mut bus, &mut rec, start_ns)?;

        // The teleop program's last word is a zero command; then the end.
        let end_ns = bus.now_ns() + END_DELAY_NS;
        rec.hear_until(&mut bus, end_ns)?;
        rec.teleop_sends(&mut bus, &encode_motion(MotionCommand::default(), profile))?;
        let end = EpisodeEnd::Demonstration(end);
        let cycle_stats = rec.asm.stats();
        let log = match rec.log.take() {
            Some(mut log) => {
                log.episode(
                    end_ns,
                    &self.episode_event(spec, EpisodeEventKind::Stop, Some(end.as_text())),
                )?;
                let (frames, teleop_commands) = log.counts();
                log.metadata(
                    lfd_log::RECORDER_STATS_METADATA_NAME,
                    recorder_stats(
                        &end,
                        end_ns - base_ns,
                        frames,
                        teleop_commands,
                        &cycle_stats,
                    ),
                )?;
                let bytes = log.finish()?;
                Some(EpisodeLog::new(bytes, frames, teleop_commands))
            }
            None => None,
        };
        self.result(spec, start_ns, steps, end, cycle_stats, log)
    }

    /// The control steps of a demonstration, until the teacher is done,
    /// fails, or the time is up.
    fn demonstration_steps(
        &self,
        spec: &EpisodeSpec,
        teacher: &mut dyn Controller,
        bus: &mut PlantBus,
        rec: &mut Recorder<'_>,
        start_ns: u64,
    ) -> Result<(Vec<WorldStep>, DemonstrationEnd), Error> {
        let profile = &self.config.profile;
        let context = spec.context();
        // What the teleop program's limits clamp: the commanded speeds.
        let command_spec = self.task.command_spec();
        // A ball or racetrack episode's states are in the odometry frame of
        // the start.
        let field_context = spec.start_pose().map(|r| {
            spec.context()
                .with_odometry_origin(r.x_m, r.y_m, r.theta_rad)
        });
        let (success_outcome, stop_outcome) = if spec.track.is_some() {
            ("finished", "left_track")
        } else {
            ("intercepted", "left_field")
        };
        let mut previous: Option<RobotState> = None;
        // Steps at times before the maximum (1e-6 absorbs 1/30 rounding).
        let max_steps = (spec.max_duration_s / CONTROL_PERIOD_S - 1e-6)
            .ceil()
            .max(1.0) as u64;
        let mut steps: Vec<WorldStep> = Vec::with_capacity(max_steps.min(4096) as usize);
        let mut k = 0u64;
        let end = loop {
            let t_ns = start_ns + step_offset_ns(k);
            rec.hear_until(bus, t_ns)?;
            let time_s = step_offset_ns(k) as f64 * 1e-9;
            let Some(obs) = rec.latest else {
                return Err(Error::NoStatus {
                    episode_id: spec.episode_id,
                });
            };
            let true_pose = bus.true_pose_now();
            let mut state = RobotState::from_pose(
                obs.pose.x_m,
                obs.pose.y_m,
                obs.pose.theta_rad,
                obs.v_mps,
                obs.omega_radps,
            );
            if let Some(ball) = obs.ball {
                state.see_ball_from_robot(ball);
            }
            if let Some(r) = obs.ranges {
                state.see_ranges(r.ranges_m, r.centre_sees_right_border);
            }
            if let Some(c) = obs.border_cubic {
                state.see_border_cubic(c);
            }
            state.previous = previous.take().map(Box::new);
            let z = match self.task.observation(&state, &context) {
                Ok(z) => z,
                Err(e) => {
                    break DemonstrationEnd::ObservationFailed {
                        message: e.to_string(),
                    };
                }
            };
            let input = ControlInput {
                step_index: k,
                time_s,
                z: &z,
                state: &state,
                goal: spec.goal,
                true_pose,
            };
            let (out, mut failure) = match teacher.step(&input) {
                Ok(o) => (o, None),
                Err(e) => (
                    ControlOutput::command(MotionCommand::default()),
                    Some(e.message),
                ),
            };
            let c = out.command;
            let requested = [c.velocity_mps, c.turn_radps];
            let mut a = requested;
            if !a.iter().all(|v| v.is_finite()) {
                failure = Some(format!("non-finite command ({}, {})", a[0], a[1]));
                a = [0.0, 0.0];
            }
            for (v, d) in a.iter_mut().zip(&command_spec.dims) {
                *v = v.clamp(d.min, d.max);
            }
            let frame = encode_motion(
                MotionCommand {
                    velocity_mps: a[0],
                    turn_radps: a[1],
                },
                profile,
            );
            // What the recorder's /teleop/command says: the 0x413 decoded.
            if let Ok(RmpMessage::Command(counts)) = decode(&frame, profile) {
                let m = counts.motion(profile);
                a = [m.velocity_mps, m.turn_radps];
            }
            rec.teleop_sends(bus, &frame)?;
            steps.push(WorldStep {
                step_index: k,
                time_s,
                time_ns: t_ns,
                odom_pose: obs.pose,
                true_pose,
                v_mps: obs.v_mps,
                omega_radps: obs.omega_radps,
                z,
                a,
                a_requested: requested,
                prediction: None,
            });
            if let Some(message) = failure {
                break DemonstrationEnd::TeacherFailed { message };
            }
            if out.done {
                break DemonstrationEnd::TeacherDone;
            }
            // The world ends a ball or racetrack demonstration as it ends an
            // execution: on the task's success (the interception, the
            // finish line) or when its sensor stops the run (off the field,
            // off the track).
            if let Some(ctx) = &field_context {
                if self.task.is_success(&state, ctx).unwrap_or(false) {
                    break DemonstrationEnd::TaskEnded {
                        outcome: success_outcome.into(),
                    };
                }
                if bus.stop_flag.get() {
                    break DemonstrationEnd::TaskEnded {
                        outcome: stop_outcome.into(),
                    };
                }
            }
            state.previous = None;
            previous = Some(state);
            k += 1;
            if k >= max_steps {
                break DemonstrationEnd::MaxDuration;
            }
        };
        Ok((steps, end))
    }

    /// Runs one execution of `policy` (the policy of `bundle`, already
    /// verified) through the runtime's own loop over the plant bus (module
    /// documentation). Deterministic: the same configuration, spec and
    /// bundle give the same steps and the same log bytes, and the log
    /// replays through the control core bit for bit.
    pub fn run_execution(
        &self,
        spec: &EpisodeSpec,
        policy: &Policy,
        bundle: &BundleFile,
    ) -> Result<EpisodeResult, Error> {
        self.run_execution_with(
            spec,
            PolicyPredictor::new(policy, spec.selection_seed),
            Some(policy),
            bundle,
        )
    }

    /// [`Self::run_execution`] with any predictor, such as a
    /// [`crate::ReferencePolicy`]'s controller. `policy`, when given, is the
    /// predictor's policy: its action spec bounds the commands and its
    /// support statistics classify the steps; without one the task's action
    /// spec applies and the steps carry no prediction record (a programmed
    /// controller has no dataset to be supported by).
    pub fn run_execution_with<P: Predictor>(
        &self,
        spec: &EpisodeSpec,
        predictor: P,
        policy: Option<&Policy>,
        bundle: &BundleFile,
    ) -> Result<EpisodeResult, Error> {
        spec.validate()?;
        self.check_context(spec)?;
        if spec.kind != EpisodeKind::Execution {
            return Err(Error::WrongKind {
                expected: "execution",
            });
        }
        let profile = &self.config.profile;
        let task = lfd_task::task_by_name(&self.config.task).map_err(|source| Error::Task {
            what: "choosing the runtime's task",
            source,
        })?;
        let end_rule = if spec.ball.is_some() {
            crate::ball::BALL_EXECUTION_END_RULE
        } else if spec.track.is_some() {
            crate::racetrack::TRACK_EXECUTION_END_RULE
        } else if spec.trajectory.is_some() {
            crate::TRAJECTORY_EXECUTION_END_RULE
        } else {
            EXECUTION_END_RULE
        };
        let mut control = ControlConfig {
            end_rule,
            ..ControlConfig::default()
        };
        control.max_duration_ns = Some((spec.max_duration_s * 1e9).round() as u64);
        let mut cfg = RunConfig::new(
            format!("episode-{}.mcap", spec.episode_id).into(),
            spec.episode_id,
            spec.goal,
        );
        cfg.runtime = SIM_RUNTIME_NAME.into();
        cfg.primitive = spec.primitive.clone();
        cfg.field_origin = spec.start_pose().map(|p| Goal {
            x_m: p.x_m,
            y_m: p.y_m,
            theta_rad: p.theta_rad,
        });
        cfg.track = spec.track.clone();
        cfg.writer.compression = spec.record_log;
        let mut meta = lfd_runtime::log_metadata(profile, task.as_ref(), &cfg, SIM_IFACE, bundle);
        self.put_sim_extras(&mut meta, spec);
        let action_spec = policy.map_or_else(|| task.action_spec(), |p| p.action_spec().clone());
        // The runtime's states are in its odometry frame: a ball episode's
        // context says where that frame lies on the field.
        let context = match &cfg.field_origin {
            Some(o) => spec
                .context()
                .with_odometry_origin(o.x_m, o.y_m, o.theta_rad),
            None => spec.context(),
        };
        let setup = ControlSetup::new(task, context, profile.clone(), &action_spec, control)
            .map_err(|source| Error::Control { source })?;
        let mut bus = self.plant_bus(spec)?;
        let mut trace = StepTrace {
            steps: Vec::new(),
            stop: Rc::clone(&bus.stop_flag),
        };
        let label = cfg.out.clone();
        let mut predictor = Some(predictor);
        let (summary, log) = if spec.record_log {
            let mut w = LogWriter::from_writer(
                Cursor::new(Vec::with_capacity(256 * 1024)),
                &label,
                &meta,
                cfg.writer,
            )
            .map_err(|source| Error::Log {
                what: "starting the log",
                source,
            })?;
            let s = lfd_runtime::run_into(
                &mut bus,
                &mut w,
                setup,
                predictor.take().ok_or(Error::WrongKind {
                    expected: "one run per predictor",
                })?,
                bundle,
                &cfg,
                &mut trace,
            )?;
            let bytes = w
                .finish_into_inner()
                .map_err(|source| Error::Log {
                    what: "finishing the log",
                    source,
                })?
                .into_inner();
            let frames = s.frames_received;
            (s, Some(EpisodeLog::new(bytes, frames, 0)))
        } else {
            // Nothing is kept, so nothing is derived for a viewer either.
            let writer = lfd_log::WriterOptions {
                foxglove: false,
                ..cfg.writer
            };
            let mut w = LogWriter::from_writer(Discard::default(), &label, &meta, writer).map_err(
                |source| Error::Log {
                    what: "starting the log",
                    source,
                },
            )?;
            let s = lfd_runtime::run_into(
                &mut bus,
                &mut w,
                setup,
                predictor.take().ok_or(Error::WrongKind {
                    expected: "one run per predictor",
                })?,
                bundle,
                &cfg,
                &mut trace,
            )?;
            (s, None)
        };
        let end = match &summary.end {
            lfd_runtime::RunEnd::Episode(r) => EpisodeEnd::Execution(*r),
            lfd_runtime::RunEnd::BusError(message) => {
                return Err(Error::Bus {
                    message: message.clone(),
                });
            }
        };
        let steps = execution_steps(
            policy,
            self.task.as_ref(),
            &spec.context(),
            &trace.steps,
            &bus,
        )?;
        let start_ns = bus.start_ns();
        // The ball rolls from the first control step, and the task's metrics
        // replay it from the trace's first step: the two must be one.
        if spec.ball.is_some()
            && let Some(first) = steps.first()
            && first.time_ns != start_ns + BALL_ROLLS_FROM_NS
        {
            return Err(Error::Bus {
                message: format!(
                    "the ball rolls from {BALL_ROLLS_FROM_NS} ns but the first step is at {} ns",
                    first.time_ns - start_ns
                ),
            });
        }
        self.result(spec, start_ns, steps, end, summary.cycles, log)
    }

    fn result(
        &self,
        spec: &EpisodeSpec,
        start_ns: u64,
        steps: Vec<WorldStep>,
        end: EpisodeEnd,
        cycle_stats: CycleStats,
        log: Option<EpisodeLog>,
    ) -> Result<EpisodeResult, Error> {
        let (metrics, odometry_metrics) = self.metrics(&steps, spec, start_ns)?;
        Ok(EpisodeResult {
            episode_id: spec.episode_id,
            kind: spec.kind,
            task: self.config.task.clone(),
            goal: spec.goal,
            teacher: spec.teacher.clone(),
            primitive: spec.primitive.clone(),
            seed: spec.seed,
            start_ns,
            steps,
            end,
            metrics,
            odometry_metrics,
            cycle_stats,
            log,
            trajectory: spec.trajectory.clone(),
            ball: spec.ball,
            track: spec.track.clone(),
        })
    }

    fn metrics(
        &self,
        steps: &[WorldStep],
        spec: &EpisodeSpec,
        start_ns: u64,
    ) -> Result<(TaskMetrics, TaskMetrics), Error> {
        let context = &spec.context();
        // The odometry frame is the robot's start frame: in the ball and
        // racetrack worlds the robot starts at its start pose, elsewhere at
        // the origin.
        let world_from_odom = spec.start_pose().map_or_else(Isometry2::identity, |p| {
            Isometry2::new(Vector2::new(p.x_m, p.y_m), p.theta_rad)
        });
        let trace = |pose: fn(&WorldStep) -> Pose2, frame: Isometry2<f64>| -> Vec<TraceStep> {
            steps
                .iter()
                .map(|s| {
                    let p = pose(s);
                    TraceStep {
                        time_s: s.time_s,
                        world_from_robot: frame
                            * RobotState::from_pose(p.x_m, p.y_m, p.theta_rad, 0.0, 0.0)
                                .world_from_robot,
                        v_mps: s.v_mps,
                        omega_radps: s.omega_radps,
                    }
                })
                .collect()
        };
        let metrics_of = |t: Vec<TraceStep>| {
            self.task
                .metrics(&t, context)
                .map_err(|source| Error::Task {
                    what: "scoring the episode",
                    source,
                })
        };
        if steps.is_empty() {
            return Err(Error::EmptyEpisode { start_ns });
        }
        Ok((
            metrics_of(trace(|s| s.true_pose, Isometry2::identity()))?,
            metrics_of(trace(|s| s.odom_pose, world_from_odom))?,
        ))
    }
}

/// The steps of an execution as the world reports them: every step the
/// runtime took with a measured state, with the true pose at its command.
/// A step the core did not drive (its stop) has no `z` of the core's; it
/// gets the task's observation of the same state, as the converter does.
fn execution_steps(
    policy: Option<&Policy>,
    task: &dyn Task,
    context: &TaskContext,
    outs: &[StepOutput],
    bus: &PlantBus,
) -> Result<Vec<WorldStep>, Error> {
    if outs.len() != bus.sent.len() {
        return Err(Error::Bus {
            message: format!(
                "{} steps but {} frames on the bus",
                outs.len(),
                bus.sent.len()
            ),
        });
    }
    let start_ns = bus.start_ns();
    let mut steps: Vec<WorldStep> = Vec::with_capacity(outs.len());
    for (out, sent) in outs.iter().zip(&bus.sent) {
        let r = &out.record;
        let Some(state) = r.state else { continue };
        let prediction = match (r.mode, r.support_distance, policy) {
            (StepMode::Drive, Some(d), Some(policy)) => Some(PredictionRecord {
                support_distance: d,
                // The runtime's own class; computed here only for a record
                // without one.
                support_class: r
                    .support_class
                    .unwrap_or_else(|| support_class(policy, r.sub_policy_index, d)),
                predicting_point_id: r.predicting_point_id.unwrap_or(0),
                nearest_point_id: r.nearest_point_id.unwrap_or(0),
                predicting_sq_distance: r.predicting_sq_distance.unwrap_or(f64::NAN),
                critique_scale: r.critique_scale.unwrap_or(f64::NAN),
                sub_policy: r.sub_policy.clone(),
                sub_policy_index: r.sub_policy_index,
                selection_probability: r.selection_probability,
            }),
            _ => None,
        };
        let a_requested = match r.a_policy.as_deref() {
            Some([v, w]) => [*v, *w],
            _ => r.a,
        };
        // The converter's grid index of the step (grid 0 is the episode's
        // start, the runtime's first tick one period later): what the
        // dataset's rows, and so annotation segments, call it.
        let offset_ns = out.time_ns.saturating_sub(start_ns);
        steps.push(WorldStep {
            step_index: (offset_ns as f64 * 1e-9 / CONTROL_PERIOD_S).round() as u64,
            time_s: offset_ns as f64 * 1e-9,
            time_ns: out.time_ns,
            odom_pose: state.pose,
            true_pose: sent.true_pose,
            v_mps: state.v_mps,
            omega_radps: state.omega_radps,
            z: match (&r.z, steps.last()) {
                (Some(z), _) => z.clone(),
                // A task that observes a sensor (the ball, the ranges)
                // cannot observe a stop step from its record's state: it
                // keeps the last view.
                (None, Some(last)) if context.ball.is_some() || context.track.is_some() => {
                    last.z.clone()
                }
                (None, _) => task
                    .observation(
                        &RobotState::from_pose(
                            state.pose.x_m,
                            state.pose.y_m,
                            state.pose.theta_rad,
                            state.v_mps,
                            state.omega_radps,
                        ),
                        context,
                    )
                    .map_err(|source| Error::Task {
                        what: "observing a stop step",
                        source,
                    })?,
            },
            a: r.a,
            a_requested,
            prediction,
        });
    }
    Ok(steps)
}

/// The display class of a support distance under the predicting
/// sub-policy's statistics (the first sub-policy when none is named).
fn support_class(policy: &Policy, sub_policy: Option<usize>, distance: f64) -> SupportClass {
    let subs = policy.sub_policies();
    sub_policy
        .and_then(|i| subs.get(i))
        .or_else(|| subs.first())
        .map_or(SupportClass::LightBlue, |s| s.support().classify(distance))
}

/// The final counters, with the keys `lfd-record` writes (a simulated bus
/// drops nothing).
fn recorder_stats(
    end: &EpisodeEnd,
    elapsed_ns: u64,
    frames: u64,
    teleop_commands: u64,
    c: &CycleStats,
) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("end".into(), end.as_text());
    m.insert(
        "duration_s".into(),
        format!("{:.3}", elapsed_ns as f64 * 1e-9),
    );
    m.insert("frames_total".into(), frames.to_string());
    m.insert("kernel_drops_total".into(), "0".into());
    m.insert("dropped_cycles_total".into(), c.dropped_cycles.to_string());
    for (k, v) in [
        ("frames", frames),
        ("kernel_drops", 0),
        ("teleop_commands", teleop_commands),
        ("cycles", c.cycles),
        ("incomplete_cycles", c.incomplete_cycles),
        ("dropped_cycles", c.dropped_cycles),
        ("other_frames", c.other_frames),
    ] {
        m.insert(format!("{SIM_IFACE}.{k}"), v.to_string());
    }
    m
}
