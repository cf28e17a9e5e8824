//! The spatial-positioning world (thesis 5.3; ALGORITHMS 10.3): the
//! simulated RMP in-process, a 30 Hz control loop that sees only what the
//! robot would see, and the episode written as the robot's log.
//!
//! # Timeline
//!
//! Simulated time starts at the episode's log base time (ns since the Unix
//! epoch, [`WorldConfig::log_epoch_ns`] plus one hour per episode id). The
//! plant sends a status cycle every 10 ms (cycle `n` at `base + n * 10 ms`,
//! its frames [`FRAME_SPACING_NS`] apart in bus order), stepped exactly to
//! each cycle and to each command's arrival. The host side assembles the
//! frames with `lfd-rmp`'s [`CycleAssembler`] and integrates 0x404 with
//! [`Odometry`] from the first reading, exactly as the recorder and the
//! dataset converter do. The episode starts when the first status cycle has
//! closed (a runtime cannot act before it has a state); control step `k` is
//! at `t_k = start + round(k * 1e9 / 30)` ns, the dataset converter's grid.
//!
//! At each step the controller gets the observation `z` of the task,
//! computed from the latest status cycle closed at or before `t_k`
//! (odometry pose; `v` the mean wheel speed and `omega` the yaw rate of
//! 0x402, as the converter takes them), never from the true pose. Its
//! command goes on the bus as a 0x413 at `t_k`, so the plant obeys it with
//! its own limits and noise. An execution runs through the runtime's own
//! control core (`lfd-control`, what `lfd-run` runs on the robot): it gets
//! every received frame, computes `z` itself (the world checks it is the
//! same), takes the controller's prediction, limits it exactly as on the
//! robot and writes the `/policy/step` record; its command goes on
//! `/can/tx`. A demonstration's command is a teleop program's: another node
//! on the bus, so the recording host logs it on `/can/rx` with the
//! `/teleop/command` derived from it. So a step of the returned trace is the
//! same row the dataset converter makes of the log: same state, same `z`,
//! same action.
//!
//! # Episode end
//!
//! The thesis scores the pose where the robot ends up. An execution ends
//! ([`EndRule::EXECUTION`]) when the robot has been still (measured
//! `|v| < 0.02 m/s` and `|omega| < 0.05 rad/s`) for 15 consecutive steps
//! (0.5 s), not before 1 s has passed (the robot starts at rest); or at
//! 20 s. It does not end on the task's success test: positioning's
//! criterion (within 1 m and pi/2) holds long before a good run is over,
//! and ending there would score a robot that is still driving. A
//! demonstration ([`EndRule::DEMONSTRATION`]) ends when the teacher says it
//! is done, or at 40 s. The last step is the one at which the rule held;
//! the stop event follows 1 ms later, after a zero command (the runtime
//! stopping the robot, or the teleop program's last frame). Metrics are
//! the task's, at the last step, from the true pose (what a person
//! measuring the floor would find); the same from odometry are kept too.

use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};

use lfd_control::{ControlConfig, ControlCore, ControlSetup, Predictor, StepMode, StepOutput};
use lfd_log::{EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, LogMetadata};
use lfd_policy::Prediction;
use lfd_rmp::{
    CanFrame, CycleAssembler, CycleStats, MotionCommand, Odometry, Pose2, RmpMessage, RobotProfile,
    decode, encode_motion, id,
};
use lfd_task::{CONTROL_PERIOD_S, RobotState, Task, TaskContext, TaskMetrics, TraceStep};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::noise::NoiseConfig;
use crate::plant::{CYCLE_NS, PlantConfig, RmpPlant};
use crate::records::PredictionRecord;
use crate::simlog::{SIM_IFACE, SimLog};

/// Time between two frames of a status cycle on the bus (ns): a classic
/// frame with 8 data bytes is 111 to 130 bits at 1 Mbit/s.
pub const FRAME_SPACING_NS: u64 = 130_000;

/// Default log base time: 2023-11-14T22:13:20Z, a fixed instant so that
/// simulated logs are reproducible byte for byte.
pub const DEFAULT_LOG_EPOCH_NS: u64 = 1_700_000_000_000_000_000;

/// Log base times of consecutive episode ids are this far apart (1 h).
pub const EPISODE_TIME_SPACING_NS: u64 = 3_600_000_000_000;

/// The stop event and the final zero command follow the last step by this
/// much (1 ms, well before the next grid step).
pub const END_DELAY_NS: u64 = 1_000_000;

/// Media type of an attached policy bundle (the runtime's).
pub const BUNDLE_MEDIA_TYPE: &str = "application/x-lfd-policy-bundle";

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
    /// Plant noise (wheel slip drifts the odometry away from the truth).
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

/// When an episode ends (module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndRule {
    /// Longest episode (s); it ends at the last step before this.
    pub max_duration_s: f64,
    /// End after this many consecutive still steps; `None`: never.
    pub still_steps: Option<u32>,
    /// Still means measured `|v|` below this (m/s)...
    pub still_speed_mps: f64,
    /// ... and measured `|omega|` below this (rad/s).
    pub still_turn_radps: f64,
    /// The still rule applies only from this time on (s).
    pub min_duration_s: f64,
    /// Also end as soon as the task's success test holds (on odometry).
    pub end_on_success: bool,
}

impl EndRule {
    /// Executions: still for 0.5 s after the first second, or 20 s.
    pub const EXECUTION: Self = Self {
        max_duration_s: 20.0,
        still_steps: Some(15),
        still_speed_mps: 0.02,
        still_turn_radps: 0.05,
        min_duration_s: 1.0,
        end_on_success: false,
    };

    /// Demonstrations: the teacher ends them, or 40 s.
    pub const DEMONSTRATION: Self = Self {
        max_duration_s: 40.0,
        still_steps: None,
        still_speed_mps: 0.02,
        still_turn_radps: 0.05,
        min_duration_s: 0.0,
        end_on_success: false,
    };

    fn validate(&self) -> Result<(), Error> {
        for (field, value) in [
            ("end.max_duration_s", self.max_duration_s),
            ("end.still_speed_mps", self.still_speed_mps),
            ("end.still_turn_radps", self.still_turn_radps),
            ("end.min_duration_s", self.min_duration_s),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::InvalidConfig {
                    field,
                    value,
                    reason: "must be a finite number >= 0",
                });
            }
        }
        if self.max_duration_s > 3600.0 {
            return Err(Error::InvalidConfig {
                field: "end.max_duration_s",
                value: self.max_duration_s,
                reason: "must be at most 3600 s",
            });
        }
        Ok(())
    }
}

/// A file attached to an execution's log (the policy bundle it ran).
#[derive(Debug, Clone, PartialEq)]
pub struct Attachment {
    /// Attachment name (`policy.lfdb`).
    pub name: String,
    /// Media type ([`BUNDLE_MEDIA_TYPE`] for bundles).
    pub media_type: String,
    /// Contents.
    pub bytes: Vec<u8>,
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
    /// Teacher id (demonstrations).
    pub teacher: Option<String>,
    /// Primitive label.
    pub primitive: Option<String>,
    /// When the episode ends.
    pub end: EndRule,
    /// Attached to the log (the bundle an execution ran).
    pub attachment: Option<Attachment>,
    /// Write the MCAP log (off for quick evaluations).
    pub record_log: bool,
}

impl EpisodeSpec {
    /// A demonstration by `teacher` to `goal`, logged.
    pub fn demonstration(episode_id: u32, goal: Goal, seed: u64, teacher: &str) -> Self {
        Self {
            episode_id,
            kind: EpisodeKind::Demonstration,
            goal,
            seed,
            teacher: Some(teacher.to_owned()),
            primitive: None,
            end: EndRule::DEMONSTRATION,
            attachment: None,
            record_log: true,
        }
    }

    /// An execution to `goal`, logged, run through the runtime's control core.
    pub fn execution(episode_id: u32, goal: Goal, seed: u64) -> Self {
        Self {
            episode_id,
            kind: EpisodeKind::Execution,
            goal,
            seed,
            teacher: None,
            primitive: None,
            end: EndRule::EXECUTION,
            attachment: None,
            record_log: true,
        }
    }

    /// The same with the bundle attached to the log.
    pub fn with_bundle(mut self, name: &str, bytes: Vec<u8>) -> Self {
        self.attachment = Some(Attachment {
            name: name.to_owned(),
            media_type: BUNDLE_MEDIA_TYPE.to_owned(),
            bytes,
        });
        self
    }

    /// The same without a log (metrics and trace only; faster).
    pub fn without_log(mut self) -> Self {
        self.record_log = false;
        self
    }

    /// The goal as the task's context.
    pub fn context(&self) -> TaskContext {
        goal_context(&self.goal)
    }
}

/// A goal as a task context.
pub fn goal_context(goal: &Goal) -> TaskContext {
    TaskContext::goal_pose(goal.x_m, goal.y_m, goal.theta_rad)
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

/// Anything that drives the robot: a policy (through
/// [`crate::PolicyController`]), a programmed teacher, a test's script.
pub trait Controller {
    /// The command for this step.
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError>;

    /// Names of the sub-policies a [`PredictionRecord::sub_policy_index`]
    /// refers to (none for drivers that are not policies).
    fn sub_policy_names(&self) -> Vec<String> {
        Vec::new()
    }
}

/// Why an episode ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The robot stood still for the rule's number of steps.
    Stopped,
    /// The maximum duration was reached.
    MaxDuration,
    /// The controller said it was done.
    ControllerDone,
    /// The task's success test held ([`EndRule::end_on_success`]).
    Success,
    /// The controller failed; the robot was stopped.
    ControllerFailed {
        /// Its message.
        message: String,
    },
    /// The observation could not be computed; the robot was stopped.
    ObservationFailed {
        /// The task's message.
        message: String,
    },
}

impl EndReason {
    /// The reason as written to the `/episode` stop event.
    pub fn as_text(&self) -> String {
        match self {
            Self::Stopped => "stopped".into(),
            Self::MaxDuration => "max_duration".into(),
            Self::ControllerDone => "teacher_done".into(),
            Self::Success => "success".into(),
            Self::ControllerFailed { message } => format!("controller failed: {message}"),
            Self::ObservationFailed { message } => format!("observation failed: {message}"),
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
    pub end: EndReason,
    /// The task's metrics at the last step, from the true pose.
    pub metrics: TaskMetrics,
    /// The same from the odometry pose.
    pub odometry_metrics: TaskMetrics,
    /// The host side's cycle assembler counters.
    pub cycle_stats: CycleStats,
    /// The log, if one was recorded.
    pub log: Option<EpisodeLog>,
}

impl EpisodeResult {
    /// The episode's task context (its goal).
    pub fn context(&self) -> TaskContext {
        goal_context(&self.goal)
    }

    /// Whether the task's success criterion held at the end (true pose).
    pub fn success(&self) -> bool {
        self.metrics.success
    }

    /// Final position error (m, true pose).
    pub fn position_error_m(&self) -> f64 {
        self.metrics.get("position_error_m").unwrap_or(f64::NAN)
    }

    /// Final heading error (rad, true pose, in [0, pi]).
    pub fn heading_error_rad(&self) -> f64 {
        self.metrics.get("heading_error_rad").unwrap_or(f64::NAN)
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

/// The latest status cycle's view of the robot.
#[derive(Debug, Clone, Copy)]
struct Observed {
    /// Log time of the frame that closed the cycle.
    close_ns: u64,
    pose: Pose2,
    v_mps: f64,
    omega_radps: f64,
}

/// The bus, host and log of one running episode.
struct Run<'a> {
    profile: &'a RobotProfile,
    plant: RmpPlant,
    base_ns: u64,
    next_cycle: u64,
    pending: VecDeque<(u64, CanFrame)>,
    asm: CycleAssembler,
    odo: Odometry,
    latest: Option<Observed>,
    log: Option<SimLog>,
    derive_teleop: bool,
    /// Executions: the runtime's control core, fed every received frame.
    core: Option<ControlCore<Mailbox>>,
    /// Frames received before the core was started (power-up), for it.
    preroll: Vec<(u64, CanFrame)>,
    /// The bus has run up to here (ns).
    now_ns: u64,
}

impl Run<'_> {
    /// Plant time corresponding to log time `t_ns`.
    fn plant_ns(&self, t_ns: u64) -> u64 {
        t_ns.saturating_sub(self.base_ns)
    }

    /// Runs the bus up to and including `t_ns`: cycles due by then are
    /// produced and every frame sent by then is received.
    fn advance_to(&mut self, t_ns: u64) -> Result<(), Error> {
        self.now_ns = self.now_ns.max(t_ns);
        loop {
            while let Some(&(ft, frame)) = self.pending.front() {
                if ft > t_ns {
                    return Ok(());
                }
                self.pending.pop_front();
                self.receive(ft, &frame)?;
            }
            let cycle_ns = self.next_cycle * CYCLE_NS;
            if self.base_ns + cycle_ns > t_ns {
                return Ok(());
            }
            let now = self.plant.time_ns();
            self.plant.step_ns(cycle_ns.saturating_sub(now));
            let frames = self.plant.status_cycle_frames();
            for (i, f) in frames.as_slice().iter().enumerate() {
                self.pending
                    .push_back((self.base_ns + cycle_ns + i as u64 * FRAME_SPACING_NS, *f));
            }
            self.next_cycle += 1;
        }
    }

    /// What the host does with a frame it receives: log it, derive the
    /// teleop command, assemble, integrate odometry.
    fn receive(&mut self, t_ns: u64, frame: &CanFrame) -> Result<(), Error> {
        if let Some(log) = self.log.as_mut() {
            log.can_rx(t_ns, frame)?;
            if self.derive_teleop
                && frame.id == id::COMMAND
                && let Ok(RmpMessage::Command(c)) = decode(frame, self.profile)
            {
                log.teleop(t_ns, c, self.profile)?;
            }
        }
        match self.core.as_mut() {
            Some(core) => {
                let out = core.on_frame(t_ns, frame);
                if let Some(log) = self.log.as_mut() {
                    log.run_events(t_ns, &out.events)?;
                }
            }
            None if !self.derive_teleop => self.preroll.push((t_ns, *frame)),
            None => {}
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
                });
            }
        }
        Ok(())
    }

    /// Sends a 0x413 at `t_ns`: the plant takes it then. A teleop program
    /// is another node, so the recording host receives its frames (`/can/rx`,
    /// and the teleop command derived from them); the runtime's own frames
    /// are logged as sent (`/can/tx`).
    fn send(&mut self, t_ns: u64, frame: &CanFrame) -> Result<(), Error> {
        self.advance_to(t_ns)?;
        let target = self.plant_ns(t_ns);
        let now = self.plant.time_ns();
        self.plant.step_ns(target.saturating_sub(now));
        self.plant.handle_frame(frame);
        if !self.derive_teleop {
            match self.log.as_mut() {
                Some(log) => log.can_tx(t_ns, frame),
                None => Ok(()),
            }
        } else {
            self.receive(t_ns, frame)
        }
    }

    /// Logs a step of the control core and sends its command.
    fn emit(&mut self, out: &StepOutput) -> Result<(), Error> {
        if let Some(log) = self.log.as_mut() {
            log.policy_step(out.time_ns, &out.record)?;
        }
        self.send(out.time_ns, &out.frame)?;
        if let Some(log) = self.log.as_mut() {
            log.run_events(out.time_ns, &out.events)?;
        }
        Ok(())
    }
}

/// The control core's predictor in the world: the controller has already
/// been asked (with the same `z`, computed by the same function from the
/// same frames), and its prediction waits here for the core's tick.
#[derive(Debug)]
struct Mailbox {
    next: RefCell<Option<Prediction>>,
    names: Vec<String>,
}

impl Predictor for Mailbox {
    fn predict(&mut self, _z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        self.next
            .get_mut()
            .take()
            .ok_or_else(|| lfd_policy::Error::EmptyDataset {
                what: "the simulated controller (no prediction waiting)".into(),
            })
    }

    fn sub_policy_name(&self, index: usize) -> Option<&str> {
        self.names.get(index).map(String::as_str)
    }
}

/// The task as the world hands it to the control core: the same name,
/// specs, observation and metrics, but a success test that never ends the
/// episode. The world decides when an episode ends (module documentation):
/// positioning's success criterion scores the final pose, it is not a stop
/// rule, and the core would otherwise stop the robot as soon as it holds.
#[derive(Debug)]
struct WorldEndsEpisodes(Box<dyn Task>);

impl Task for WorldEndsEpisodes {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn version(&self) -> u32 {
        self.0.version()
    }
    fn observation_spec(&self) -> lfd_task::ObservationSpec {
        self.0.observation_spec()
    }
    fn obs_dim(&self) -> usize {
        self.0.obs_dim()
    }
    fn action_spec(&self) -> lfd_task::ActionSpec {
        self.0.action_spec()
    }
    fn observation(
        &self,
        state: &RobotState,
        context: &TaskContext,
    ) -> Result<Vec<f64>, lfd_task::Error> {
        self.0.observation(state, context)
    }
    fn is_success(
        &self,
        state: &RobotState,
        context: &TaskContext,
    ) -> Result<bool, lfd_task::Error> {
        // Still computed, so that a state the task refuses is refused here too.
        self.0.is_success(state, context).map(|_| false)
    }
    fn metrics(
        &self,
        trace: &[TraceStep],
        context: &TaskContext,
    ) -> Result<TaskMetrics, lfd_task::Error> {
        self.0.metrics(trace, context)
    }
}

/// The prediction the core is handed for a controller's output.
fn prediction_of(out: &ControlOutput) -> Prediction {
    let p = out.prediction.as_ref();
    Prediction {
        action: vec![out.command.velocity_mps, out.command.turn_radps],
        // No record (a scripted driver): no support, written as null.
        support_distance: p.map_or(f64::NAN, |p| p.support_distance),
        nearest_point_id: p.map_or(0, |p| p.nearest_point_id),
        predicting_point_id: p.map_or(0, |p| p.predicting_point_id),
        predicting_sq_distance: p.map_or(f64::NAN, |p| p.predicting_sq_distance),
        predicting_critique_scale: p.map_or(f64::NAN, |p| p.critique_scale),
        sub_policy: p.and_then(|p| p.sub_policy_index),
        selection_probability: p.and_then(|p| p.selection_probability),
    }
}

/// The spatial-positioning world. See the module documentation.
#[derive(Debug)]
pub struct PositioningWorld {
    config: WorldConfig,
    task: Box<dyn Task>,
}

impl PositioningWorld {
    /// A world for `config`. The task must be a positioning task (its
    /// context is a goal) with the `(v, omega)` action space.
    pub fn new(config: WorldConfig) -> Result<Self, Error> {
        let task = lfd_task::task_by_name(&config.task).map_err(|source| Error::Task {
            what: "choosing the world's task",
            source,
        })?;
        let spec = task.action_spec();
        if spec.len() != 2 || spec.index_of("v") != Some(0) || spec.index_of("omega") != Some(1) {
            return Err(Error::UnsupportedTask {
                task: config.task.clone(),
                reason: "the world drives a differential-drive robot: actions must be (v, omega)",
            });
        }
        // Building a plant validates the profile and noise.
        RmpPlant::new(PlantConfig::new(config.profile.clone(), 0).with_noise(config.noise))?;
        Ok(Self { config, task })
    }

    /// The positioning world with its defaults ([`WorldConfig::positioning`]).
    pub fn positioning() -> Result<Self, Error> {
        Self::new(WorldConfig::positioning())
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

    /// The log metadata of an episode: this build, the profile, and the
    /// episode's extras (the keys `lfd-record` writes, with `recorder =
    /// lfd-sim`, plus the simulator's seed and noise).
    pub fn log_metadata(&self, spec: &EpisodeSpec) -> LogMetadata {
        let mut meta = LogMetadata::for_this_build(self.config.profile.clone());
        let kind = match spec.kind {
            EpisodeKind::Demonstration => "demonstration",
            EpisodeKind::Execution => "execution",
        };
        let g = spec.goal;
        let mut put = |k: &str, v: String| {
            meta.extra.insert(k.to_owned(), v);
        };
        put("recorder", "lfd-sim".into());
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
        put("goal", format!("{},{},{}", g.x_m, g.y_m, g.theta_rad));
        put("sim.world", "positioning".into());
        put("sim.seed", spec.seed.to_string());
        let n = self.config.noise;
        put(
            "sim.noise",
            format!(
                "wheel_slip_frac={},attitude_deg={},rate_degps={},torque_nm={}",
                n.wheel_slip_frac, n.attitude_deg, n.rate_degps, n.torque_nm
            ),
        );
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

    /// Runs one episode with `controller` driving. Deterministic: the same
    /// configuration, spec and controller (same seed) give the same steps
    /// and the same log bytes.
    ///
    /// A demonstration's commands go on the bus as a teleop program's do
    /// (the world only clamps them to the action spec). An execution runs
    /// through the runtime's own control core (`lfd-control`, what
    /// `lfd-run` runs on the robot): the core computes the observation from
    /// the frames it receives, takes the controller's prediction, applies the
    /// runtime's speed and acceleration limits on the wire counts (so the
    /// first command, with no time since a previous one, is zero), and
    /// writes the `/policy/step` record; the world checks that the core's
    /// `z` is its own. The episode's end is the world's ([`EndRule`]), sent
    /// to the core as a stop request; a controller error is one too, and an
    /// invalid command is the core's own stop.
    pub fn run_episode(
        &self,
        spec: &EpisodeSpec,
        controller: &mut dyn Controller,
    ) -> Result<EpisodeResult, Error> {
        spec.end.validate()?;
        let g = spec.goal;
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
        let execution = spec.kind == EpisodeKind::Execution;
        let profile = &self.config.profile;
        let context = spec.context();
        let action_spec = self.task.action_spec();
        let setup = if execution {
            let task = lfd_task::task_by_name(&self.config.task).map_err(|source| Error::Task {
                what: "choosing the runtime's task",
                source,
            })?;
            Some(
                ControlSetup::new(
                    Box::new(WorldEndsEpisodes(task)),
                    context.clone(),
                    profile.clone(),
                    &action_spec,
                    ControlConfig::default(),
                )
                .map_err(|source| Error::Control { source })?,
            )
        } else {
            None
        };
        let plant = RmpPlant::new(
            PlantConfig::new(profile.clone(), spec.seed).with_noise(self.config.noise),
        )?;
        let base_ns = self.episode_base_ns(spec.episode_id);
        let bundle_sha256 = spec.attachment.as_ref().map(|a| {
            lfd_policy::PolicyBundle::inspect(&a.bytes)
                .map_or_else(|_| lfd_feedback::sha256_hex(&a.bytes), |b| b.sha256)
        });
        let log = if spec.record_log {
            let label = format!("episode-{}.mcap", spec.episode_id);
            let mut meta = self.log_metadata(spec);
            if let (Some(a), Some(h)) = (&spec.attachment, &bundle_sha256) {
                meta.extra.insert("bundle".into(), a.name.clone());
                meta.extra.insert("bundle_sha256".into(), h.clone());
            }
            Some(SimLog::new(&meta, &label)?)
        } else {
            None
        };
        let mut run = Run {
            profile,
            plant,
            base_ns,
            next_cycle: 1,
            pending: VecDeque::new(),
            asm: CycleAssembler::new(),
            odo: Odometry::new(Pose2::default()),
            latest: None,
            log,
            derive_teleop: !execution,
            core: None,
            preroll: Vec::new(),
            now_ns: base_ns,
        };
        if let (Some(log), Some(att)) = (run.log.as_mut(), &spec.attachment) {
            log.attach(&att.name, &att.media_type, base_ns, &att.bytes)?;
        }

        // Power-up: the episode starts when the first status cycle closed.
        for n in 1..=10u64 {
            run.advance_to(base_ns + n * CYCLE_NS + 16 * FRAME_SPACING_NS)?;
            if run.latest.is_some() {
                break;
            }
        }
        let start_ns = run.latest.map(|o| o.close_ns).ok_or(Error::NoStatus {
            episode_id: spec.episode_id,
        })?;
        if let Some(setup) = setup {
            let mailbox = Mailbox {
                next: RefCell::new(None),
                names: controller.sub_policy_names(),
            };
            let mut core = setup.start(mailbox, start_ns);
            let mut events = Vec::new();
            for (t, f) in std::mem::take(&mut run.preroll) {
                events.extend(core.on_frame(t, &f).events);
            }
            if let Some(log) = run.log.as_mut() {
                log.metadata(
                    RUN_METADATA_NAME,
                    run_metadata(&core, spec, bundle_sha256.as_deref())?,
                )?;
                log.run_events(start_ns, &events)?;
            }
            run.core = Some(core);
        }
        if let Some(log) = run.log.as_mut() {
            log.episode(
                start_ns,
                &self.episode_event(spec, EpisodeEventKind::Start, None),
            )?;
        }

        // Steps at times before the maximum (1e-6 absorbs 1/30 rounding).
        let max_steps = (spec.end.max_duration_s / CONTROL_PERIOD_S - 1e-6)
            .ceil()
            .max(1.0) as u64;
        let mut steps: Vec<WorldStep> = Vec::with_capacity(max_steps.min(4096) as usize);
        let mut still = 0u32;
        let mut k = 0u64;
        let end = loop {
            let t_ns = start_ns + step_offset_ns(k);
            run.advance_to(t_ns)?;
            let time_s = step_offset_ns(k) as f64 * 1e-9;
            let Some(obs) = run.latest else {
                return Err(Error::NoStatus {
                    episode_id: spec.episode_id,
                });
            };
            // The true pose at t_k: the plant's, stepped to that instant.
            let target = run.plant_ns(t_ns);
            let now = run.plant.time_ns();
            run.plant.step_ns(target.saturating_sub(now));
            let true_pose = run.plant.true_pose();
            let state = RobotState::from_pose(
                obs.pose.x_m,
                obs.pose.y_m,
                obs.pose.theta_rad,
                obs.v_mps,
                obs.omega_radps,
            );
            let z = match self.task.observation(&state, &context) {
                Ok(z) => z,
                Err(e) => {
                    if let Some(core) = run.core.as_mut() {
                        let out = core.request_stop(t_ns);
                        run.emit(&out)?;
                    }
                    break EndReason::ObservationFailed {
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
            let asked = controller.step(&input);
            let requested = match &asked {
                Ok(out) => [out.command.velocity_mps, out.command.turn_radps],
                Err(_) => [0.0, 0.0],
            };
            let mut failure = None;
            let (a, prediction, done) = match run.core.as_mut() {
                Some(core) => {
                    let out = match &asked {
                        Ok(o) => {
                            core.predictor().next.replace(Some(prediction_of(o)));
                            core.tick(t_ns, 0)
                        }
                        // The world's driver failed: the runtime is asked to stop.
                        Err(e) => {
                            failure = Some(e.message.clone());
                            core.request_stop(t_ns)
                        }
                    };
                    if out.record.mode == StepMode::Drive && out.record.z.as_deref() != Some(&z[..])
                    {
                        return Err(Error::CoreDisagrees {
                            step: k,
                            world: z,
                            core: out.record.z.clone(),
                        });
                    }
                    if failure.is_none() && out.ended.is_some() {
                        failure = Some(
                            out.record
                                .detail
                                .clone()
                                .or_else(|| out.record.reason.clone())
                                .unwrap_or_else(|| "stopped by the control core".into()),
                        );
                    }
                    run.emit(&out)?;
                    let prediction = match (&asked, out.record.mode) {
                        (Ok(o), StepMode::Drive) => o.prediction.clone(),
                        _ => None,
                    };
                    let done = asked.as_ref().is_ok_and(|o| o.done);
                    (out.record.a, prediction, done)
                }
                None => {
                    let out = match asked {
                        Ok(o) => o,
                        Err(e) => {
                            failure = Some(e.message);
                            ControlOutput::command(MotionCommand::default())
                        }
                    };
                    let c = out.command;
                    let mut a = [c.velocity_mps, c.turn_radps];
                    if !a.iter().all(|v| v.is_finite()) {
                        failure = Some(format!("non-finite command ({}, {})", a[0], a[1]));
                        a = [0.0, 0.0];
                    }
                    for (v, d) in a.iter_mut().zip(&action_spec.dims) {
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
                    run.send(t_ns, &frame)?;
                    (a, None, out.done)
                }
            };
            let is_still = obs.v_mps.abs() < spec.end.still_speed_mps
                && obs.omega_radps.abs() < spec.end.still_turn_radps;
            still = if is_still { still.saturating_add(1) } else { 0 };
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
                prediction,
            });
            if let Some(message) = failure {
                break EndReason::ControllerFailed { message };
            }
            if done {
                break EndReason::ControllerDone;
            }
            if spec.end.end_on_success
                && self
                    .task
                    .is_success(&state, &context)
                    .map_err(|source| Error::Task {
                        what: "testing success",
                        source,
                    })?
            {
                break EndReason::Success;
            }
            if spec
                .end
                .still_steps
                .is_some_and(|n| still >= n && time_s + 1e-9 >= spec.end.min_duration_s)
            {
                break EndReason::Stopped;
            }
            k += 1;
            if k >= max_steps {
                break EndReason::MaxDuration;
            }
        };

        // Stop the robot (the runtime's stop command, or the teleop
        // program's last zero frame), then end the episode.
        let end_ns = run.now_ns + END_DELAY_NS;
        run.advance_to(end_ns)?;
        let already_stopped = run.core.as_ref().is_some_and(|c| c.ended().is_some());
        match run.core.as_mut() {
            Some(_) if already_stopped => {}
            Some(core) => {
                let out = core.request_stop(end_ns);
                run.emit(&out)?;
            }
            None => run.send(end_ns, &encode_motion(MotionCommand::default(), profile))?,
        }
        if let Some(log) = run.log.as_mut() {
            log.episode(
                end_ns,
                &self.episode_event(spec, EpisodeEventKind::Stop, Some(end.as_text())),
            )?;
        }
        let cycle_stats = run.asm.stats();
        let (metrics, odometry_metrics) = self.metrics(&steps, &context, start_ns)?;
        let log = match run.log.take() {
            Some(mut log) => {
                let (frames, teleop_commands) = log.counts();
                match run.core.as_ref() {
                    Some(core) => log.metadata(
                        RUN_SUMMARY_METADATA_NAME,
                        run_summary(core, &end, &spec.goal, end_ns - start_ns, log.sent()),
                    )?,
                    None => log.metadata(
                        lfd_log::RECORDER_STATS_METADATA_NAME,
                        recorder_stats(
                            &end,
                            end_ns - base_ns,
                            frames,
                            teleop_commands,
                            &cycle_stats,
                        ),
                    )?,
                }
                let bytes = log.finish()?;
                Some(EpisodeLog {
                    sha256: lfd_feedback::sha256_hex(&bytes),
                    bytes,
                    frames,
                    teleop_commands,
                })
            }
            None => None,
        };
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
        })
    }

    fn metrics(
        &self,
        steps: &[WorldStep],
        context: &TaskContext,
        start_ns: u64,
    ) -> Result<(TaskMetrics, TaskMetrics), Error> {
        let trace = |pose: fn(&WorldStep) -> Pose2| -> Vec<TraceStep> {
            steps
                .iter()
                .map(|s| {
                    let p = pose(s);
                    TraceStep {
                        time_s: s.time_s,
                        world_from_robot: RobotState::from_pose(
                            p.x_m,
                            p.y_m,
                            p.theta_rad,
                            0.0,
                            0.0,
                        )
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
            metrics_of(trace(|s| s.true_pose))?,
            metrics_of(trace(|s| s.odom_pose))?,
        ))
    }
}

/// Name of the metadata record with the runtime's configuration (as
/// `lfd-run` writes it).
pub const RUN_METADATA_NAME: &str = "lfd.run";
/// Name of the metadata record with an execution's final counters (as
/// `lfd-run` writes it).
pub const RUN_SUMMARY_METADATA_NAME: &str = "run_summary";

/// The `lfd.run` record: the keys `lfd-run` writes, so a replay of the
/// control core finds what it needs (`runtime` is `lfd-sim`).
fn run_metadata(
    core: &ControlCore<Mailbox>,
    spec: &EpisodeSpec,
    bundle_sha256: Option<&str>,
) -> Result<BTreeMap<String, String>, Error> {
    let setup = core.setup();
    let json = |v: &dyn erased::Json| v.json();
    let mut m = BTreeMap::new();
    m.insert("runtime".into(), "lfd-sim".into());
    m.insert("start_time_ns".into(), core.start_time_ns().to_string());
    m.insert("iface".into(), SIM_IFACE.into());
    m.insert("task".into(), setup.task().name().to_owned());
    m.insert("task_version".into(), setup.task().version().to_string());
    m.insert("control_config".into(), json(setup.config())?);
    m.insert("limits".into(), json(setup.limits())?);
    if let Some(a) = &spec.attachment {
        m.insert("bundle_name".into(), a.name.clone());
    }
    if let Some(h) = bundle_sha256 {
        m.insert("bundle_sha256".into(), h.to_owned());
    }
    Ok(m)
}

mod erased {
    use crate::Error;

    pub(super) trait Json {
        fn json(&self) -> Result<String, Error>;
    }

    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> Result<String, Error> {
            serde_json::to_string(self).map_err(|e| Error::Json {
                what: "the runtime's configuration",
                message: e.to_string(),
            })
        }
    }
}

/// What went out on `/can/tx`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Sent {
    pub(crate) frames: u64,
    pub(crate) moving: u64,
    pub(crate) last_ns: Option<u64>,
    pub(crate) max_gap_ns: u64,
}

/// The `run_summary` record with the keys `lfd-run` writes.
fn run_summary(
    core: &ControlCore<Mailbox>,
    end: &EndReason,
    goal: &Goal,
    duration_ns: u64,
    sent: Sent,
) -> BTreeMap<String, String> {
    let pose = core.pose();
    let mut m = BTreeMap::new();
    m.insert("end".into(), end.as_text());
    let success = lfd_task::task_by_name(core.setup().task().name())
        .ok()
        .and_then(|t| {
            t.is_success(
                &RobotState::from_pose(pose.x_m, pose.y_m, pose.theta_rad, 0.0, 0.0),
                &goal_context(goal),
            )
            .ok()
        });
    m.insert(
        "success".into(),
        success.map_or_else(|| "unknown".into(), |b| b.to_string()),
    );
    m.insert(
        "duration_s".into(),
        format!("{:.3}", duration_ns as f64 * 1e-9),
    );
    m.insert(
        "goal_distance_m".into(),
        format!("{:.4}", (goal.x_m - pose.x_m).hypot(goal.y_m - pose.y_m)),
    );
    m.insert("frames_sent".into(), sent.frames.to_string());
    m.insert("moving_frames".into(), sent.moving.to_string());
    let c = core.stats();
    m.insert(
        "frames_received".into(),
        core.cycle_stats().cycles.to_string(),
    );
    for (k, v) in [
        ("steps", c.steps),
        ("drive_steps", c.drive_steps),
        ("limited_steps", c.limited_steps),
        ("hold_steps", c.hold_steps),
        ("stop_steps", c.stop_steps),
        ("cycles", c.cycles),
        ("fresh_cycles", c.fresh_cycles),
        ("dropped_cycles", c.dropped_cycles),
        ("stale_events", c.stale_events),
        ("overruns", c.overruns),
        ("max_compute_ns", c.max_compute_ns),
        ("fault_frames", c.fault_frames),
    ] {
        m.insert(k.into(), v.to_string());
    }
    m
}

/// The final counters, with the keys `lfd-record` writes (a simulated bus
/// drops nothing).
fn recorder_stats(
    end: &EndReason,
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
