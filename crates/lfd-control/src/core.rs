//! The control core: status frames and ticks in, commands and records out.

use lfd_policy::{PolicySummary, Prediction, SupportClass};
use lfd_rmp::sensor::{BallReading, RangeReading, decode_ball, decode_border_cubic, decode_ranges};
use lfd_rmp::{
    CanFrame, CycleAssembler, CycleStats, MotionCounts, Odometry, Pose2, RmpMessage, RobotProfile,
    StatusCycle, VELOCITY_COMMAND_LIMIT_COUNTS, decode, id,
};
use lfd_task::{ActionSpec, RobotState, Task, TaskContext};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::limits::CommandLimits;
use crate::record::{CoreEvent, EndReason, HoldReason, StateRecord, StepMode, StepRecord, Trigger};
use crate::teacher::{RuntimeNotice, TeacherRequest, decode_heartbeat};

/// Default control rate (Hz): the rate every task of this project is fitted at.
pub const DEFAULT_RATE_HZ: f64 = 30.0;
/// Lowest accepted control rate (Hz): 100 ms between commands, well inside
/// the RMP's 300 ms.
pub const MIN_RATE_HZ: f64 = 10.0;
/// Highest accepted control rate (Hz): 20 ms between commands, twice the
/// RMP's 10 ms minimum.
pub const MAX_RATE_HZ: f64 = 50.0;
/// Default status timeout: no complete status cycle for this long holds the
/// robot (100 ms, ten status cycles).
pub const DEFAULT_STATUS_TIMEOUT_NS: u64 = 100_000_000;
/// Default wait for the first complete status cycle before the episode ends
/// with [`EndReason::NoStatus`].
pub const DEFAULT_FIRST_STATUS_TIMEOUT_NS: u64 = 3_000_000_000;
/// Default burst: a gap of this many missing cycles or more holds the robot.
pub const DEFAULT_DROPPED_CYCLES_BURST: u64 = 5;
/// Default number of consecutive complete cycles after which a hold ends.
pub const DEFAULT_RESUME_AFTER_CYCLES: u32 = 3;
/// Default number of consecutive deadline overruns that stop the episode.
pub const DEFAULT_MAX_CONSECUTIVE_OVERRUNS: u32 = 3;
/// The RMP's status period (10 ms per servo frame).
const SERVO_FRAME_NS: u64 = 10_000_000;
/// Default [`EndRule::AtRest`] run of still steps: 15 (0.5 s at 30 Hz), the
/// positioning world's.
pub const DEFAULT_REST_STILL_STEPS: u32 = 15;
/// Default [`EndRule::AtRest`] speed bound (m/s): measured `|v|` below this
/// is still.
pub const DEFAULT_REST_V_EPS_MPS: f64 = 0.02;
/// Default [`EndRule::AtRest`] yaw rate bound (rad/s): measured `|omega|`
/// below this is still.
pub const DEFAULT_REST_OMEGA_EPS_RADPS: f64 = 0.05;
/// Default [`EndRule::AtRest`] earliest end (ns): 1 s, since the robot
/// starts at rest.
pub const DEFAULT_REST_MIN_ELAPSED_NS: u64 = 1_000_000_000;

/// When an episode ends by itself (besides the maximum duration, a stop
/// request and the safety stops, which apply under either rule).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum EndRule {
    /// As soon as the task's success criterion holds
    /// ([`EndReason::GoalReached`]). For positioning that is within 1 m and
    /// pi/2 of the goal, an evaluation criterion: the robot stops wherever
    /// it first holds, typically about 1 m short of the goal. The default
    /// of [`ControlConfig`], and what logs written before this rule existed
    /// ran with.
    #[default]
    OnSuccess,
    /// When the robot has come to rest: the measured speed and yaw rate of
    /// the latest status cycle have been below the bounds at `still_steps`
    /// consecutive control steps, and at least `min_elapsed_ns` have passed
    /// since the start (the run of still steps may begin earlier; the end
    /// waits). The episode then ends with [`EndReason::GoalReached`] if the
    /// task's success criterion holds at that state, else with
    /// [`EndReason::AtRestNotAtGoal`] (not a safety stop). A step that holds
    /// the robot (stale or missing status) breaks the run. The positioning
    /// world's rule, and `lfd-run`'s default.
    AtRest {
        /// Consecutive still steps needed (at least 1).
        still_steps: u32,
        /// Measured `|v|` below this is still (m/s, positive).
        v_eps_mps: f64,
        /// Measured `|omega|` below this is still (rad/s, positive).
        omega_eps_radps: f64,
        /// No end by this rule before this long after the start (ns).
        min_elapsed_ns: u64,
    },
}

impl EndRule {
    /// [`EndRule::AtRest`] with the positioning world's parameters: 15
    /// steps below 0.02 m/s and 0.05 rad/s, not before 1 s.
    pub const AT_REST_DEFAULT: Self = Self::AtRest {
        still_steps: DEFAULT_REST_STILL_STEPS,
        v_eps_mps: DEFAULT_REST_V_EPS_MPS,
        omega_eps_radps: DEFAULT_REST_OMEGA_EPS_RADPS,
        min_elapsed_ns: DEFAULT_REST_MIN_ELAPSED_NS,
    };

    /// Whether this is [`EndRule::OnSuccess`].
    pub fn is_on_success(&self) -> bool {
        matches!(self, Self::OnSuccess)
    }

    /// Checks the values are usable.
    pub fn validate(&self) -> Result<(), Error> {
        let Self::AtRest {
            still_steps,
            v_eps_mps,
            omega_eps_radps,
            ..
        } = *self
        else {
            return Ok(());
        };
        if still_steps == 0 {
            return Err(Error::InvalidConfig {
                field: "end_rule.still_steps",
                value: "0".into(),
                reason: "must be at least 1",
            });
        }
        for (field, v) in [
            ("end_rule.v_eps_mps", v_eps_mps),
            ("end_rule.omega_eps_radps", omega_eps_radps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::InvalidConfig {
                    field,
                    value: v.to_string(),
                    reason: "must be a positive finite number",
                });
            }
        }
        Ok(())
    }
}

/// What the core predicts with: the bundle's policy through
/// [`crate::PolicyPredictor`] (every kind, DWL with its draw stream), or
/// anything a test injects. Besides the action, a predictor can say what
/// the step record holds about the prediction: the predicting sub-policy's
/// name and support class and the step's selection draw; and what the run
/// metadata holds: the policy's summary and the draw stream's seed. A
/// predictor that knows none of these leaves them `null`.
pub trait Predictor {
    /// The action at observation `z` (one value per action dimension).
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error>;

    /// Name of sub-policy `index`, for the step record.
    fn sub_policy_name(&self, index: usize) -> Option<&str> {
        let _ = index;
        None
    }

    /// Support class of a prediction by sub-policy `index` at
    /// `support_distance` (that sub-policy's support statistics).
    fn support_class(&self, index: usize, support_distance: f64) -> Option<SupportClass> {
        let _ = (index, support_distance);
        None
    }

    /// The uniform draw the latest [`Predictor::predict`] selected its
    /// source with (DWL), if it drew one.
    fn selection_draw(&self) -> Option<f64> {
        None
    }

    /// The policy's kind and sub-policies, for the run metadata.
    fn policy_summary(&self) -> Option<PolicySummary> {
        None
    }

    /// The seed of the selection draw stream, for the run metadata.
    fn selection_seed(&self) -> Option<u64> {
        None
    }
}

impl<P: Predictor + ?Sized> Predictor for Box<P> {
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        (**self).predict(z)
    }

    fn sub_policy_name(&self, index: usize) -> Option<&str> {
        (**self).sub_policy_name(index)
    }

    fn support_class(&self, index: usize, support_distance: f64) -> Option<SupportClass> {
        (**self).support_class(index, support_distance)
    }

    fn selection_draw(&self) -> Option<f64> {
        (**self).selection_draw()
    }

    fn policy_summary(&self) -> Option<PolicySummary> {
        (**self).policy_summary()
    }

    fn selection_seed(&self) -> Option<u64> {
        (**self).selection_seed()
    }
}

/// The core's timing, safety and end parameters. Recorded in execution logs,
/// so a replay runs with the same ones.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Control period (ns): the runtime ticks the core this often.
    pub control_period_ns: u64,
    /// No complete status cycle for longer than this holds the robot (ns).
    pub status_timeout_ns: u64,
    /// No complete status cycle at all this long after the start ends the
    /// episode ([`EndReason::NoStatus`]) (ns).
    pub first_status_timeout_ns: u64,
    /// A servo frame gap of this many missing cycles or more holds the robot.
    pub dropped_cycles_burst: u64,
    /// A hold ends after this many consecutive complete, gap-free cycles.
    pub resume_after_cycles: u32,
    /// A step whose work (observation, prediction, limits, encoding) takes
    /// longer than this overruns (ns).
    pub prediction_deadline_ns: u64,
    /// This many consecutive overruns stop the episode.
    pub max_consecutive_overruns: u32,
    /// The episode ends after this long (ns), if set.
    pub max_duration_ns: Option<u64>,
    /// When the episode ends by itself ([`EndRule`]). Left out of the JSON
    /// when it is [`EndRule::OnSuccess`], and read as that when absent: logs
    /// written before the rule existed ran it, and keep their bytes.
    #[serde(default, skip_serializing_if = "EndRule::is_on_success")]
    pub end_rule: EndRule,
    /// Dead-man mode (`lfd-run --deadman`): motion only while the teacher's
    /// heartbeat ([`crate::DEADMAN_HEARTBEAT_ID`]) says the enable key is
    /// held and is at most this old (ns; default
    /// [`crate::DEFAULT_DEADMAN_TIMEOUT_NS`]). `None` (the default, left out
    /// of the JSON): no dead-man.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadman_timeout_ns: Option<u64>,
}

impl Default for ControlConfig {
    fn default() -> Self {
        let period = (1e9 / DEFAULT_RATE_HZ).round() as u64;
        Self {
            control_period_ns: period,
            status_timeout_ns: DEFAULT_STATUS_TIMEOUT_NS,
            first_status_timeout_ns: DEFAULT_FIRST_STATUS_TIMEOUT_NS,
            dropped_cycles_burst: DEFAULT_DROPPED_CYCLES_BURST,
            resume_after_cycles: DEFAULT_RESUME_AFTER_CYCLES,
            prediction_deadline_ns: period / 2,
            max_consecutive_overruns: DEFAULT_MAX_CONSECUTIVE_OVERRUNS,
            max_duration_ns: None,
            end_rule: EndRule::OnSuccess,
            deadman_timeout_ns: None,
        }
    }
}

impl ControlConfig {
    /// Defaults at `rate_hz` (within [`MIN_RATE_HZ`]..=[`MAX_RATE_HZ`]); the
    /// prediction deadline is half the period.
    pub fn at_rate_hz(rate_hz: f64) -> Result<Self, Error> {
        if !(rate_hz.is_finite() && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate_hz)) {
            return Err(Error::InvalidConfig {
                field: "rate_hz",
                value: rate_hz.to_string(),
                reason: "must be between 10 and 50 Hz (the RMP wants a command every 10-300 ms)",
            });
        }
        let period = (1e9 / rate_hz).round() as u64;
        Ok(Self {
            control_period_ns: period,
            prediction_deadline_ns: period / 2,
            ..Self::default()
        })
    }

    /// Checks the values are usable.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &'static str, value: u64, reason: &'static str| {
            Err(Error::InvalidConfig {
                field,
                value: value.to_string(),
                reason,
            })
        };
        let min_period = (1e9 / MAX_RATE_HZ) as u64;
        let max_period = (1e9 / MIN_RATE_HZ) as u64;
        if !(min_period..=max_period).contains(&self.control_period_ns) {
            return bad(
                "control_period_ns",
                self.control_period_ns,
                "must be 20-100 ms (10-50 Hz)",
            );
        }
        if self.status_timeout_ns == 0 {
            return bad("status_timeout_ns", 0, "must be positive");
        }
        if self.dropped_cycles_burst == 0 {
            return bad("dropped_cycles_burst", 0, "must be at least 1");
        }
        if self.max_consecutive_overruns == 0 {
            return bad("max_consecutive_overruns", 0, "must be at least 1");
        }
        if self.max_duration_ns == Some(0) {
            return bad("max_duration_ns", 0, "must be positive");
        }
        if self.deadman_timeout_ns == Some(0) {
            return bad("deadman_timeout_ns", 0, "must be positive");
        }
        self.end_rule.validate()
    }
}

/// Everything the core needs except the predictor and the start time,
/// checked: the runtime builds this before it opens the bus, so a bad
/// combination is refused before anything is sent.
#[derive(Debug)]
pub struct ControlSetup {
    task: Box<dyn Task>,
    context: TaskContext,
    profile: RobotProfile,
    limits: CommandLimits,
    config: ControlConfig,
}

impl ControlSetup {
    /// Checks that `action_spec` (the bundle's) maps onto the RMP command
    /// with non-empty limits under `profile`, that `config` is valid, and
    /// that `context` gives the task what its observation needs.
    pub fn new(
        task: Box<dyn Task>,
        context: TaskContext,
        profile: RobotProfile,
        action_spec: &ActionSpec,
        config: ControlConfig,
    ) -> Result<Self, Error> {
        config.validate()?;
        // A task whose actions are not the speeds (ball interception's
        // changes of speed) is limited by the speeds it commands, and its
        // bundle must carry the task's own action dimensions.
        let command_spec = task.command_spec();
        let limits = if command_spec == task.action_spec() {
            CommandLimits::new(action_spec, &profile)?
        } else {
            let names = |s: &ActionSpec| s.dims.iter().map(|d| d.name.clone()).collect::<Vec<_>>();
            if names(action_spec) != names(&task.action_spec()) {
                return Err(Error::TaskActionSpace {
                    task: task.name().to_owned(),
                    expected: names(&task.action_spec()).join(", "),
                    found: names(action_spec).join(", "),
                });
            }
            CommandLimits::new(&command_spec, &profile)?
        };
        // The observation at the origin, with every sensor reading present
        // (they come from the bus, not the context), tells whether the
        // context is enough.
        let mut probe = RobotState::from_pose(0.0, 0.0, 0.0, 0.0, 0.0);
        probe.see_ball_from_robot([1.0, 0.0]);
        probe.see_ranges([1.0; 3], None);
        probe.see_border_cubic([0.0; 4]);
        // The end test (the core asks it every step) needs its context too.
        task.observation(&probe, &context)
            .and_then(|_| task.is_success(&probe, &context))
            .map_err(|source| Error::Context {
                task: task.name().to_owned(),
                source,
            })?;
        Ok(Self {
            task,
            context,
            profile,
            limits,
            config,
        })
    }

    /// The task.
    pub fn task(&self) -> &dyn Task {
        self.task.as_ref()
    }

    /// The robot profile.
    pub fn profile(&self) -> &RobotProfile {
        &self.profile
    }

    /// The command limits in force.
    pub fn limits(&self) -> &CommandLimits {
        &self.limits
    }

    /// The configuration.
    pub fn config(&self) -> &ControlConfig {
        &self.config
    }

    /// Starts the core at `start_time_ns` (the episode starts then; the
    /// odometry origin is the first complete status cycle).
    pub fn start<P: Predictor>(self, predictor: P, start_time_ns: u64) -> ControlCore<P> {
        ControlCore {
            setup: self,
            predictor,
            start_ns: start_time_ns,
            assembler: CycleAssembler::new(),
            odometry: Odometry::new(Pose2::default()),
            latest: None,
            last_servo: None,
            last_cycle_ns: None,
            hold: None,
            ended: None,
            step: 0,
            prev_counts: (0, 0),
            last_command_ns: None,
            overruns: 0,
            still_run: 0,
            last_step_predicted: false,
            stats: CoreStats::default(),
            enable_held: false,
            last_heartbeat_ns: None,
            deadman_hold_since_ns: None,
            takeover: None,
            notice: None,
            teacher_seen: false,
            ended_noticed: false,
            ball_robot: None,
            ranges: None,
            border_cubic: None,
            previous_state: None,
        }
    }
}

/// Counters of one run. Partial success is data: the runtime's summary and
/// the tests read these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CoreStats {
    /// Commands produced (every step).
    pub steps: u64,
    /// Steps that drove (policy action, limited).
    pub drive_steps: u64,
    /// Of those, steps whose action a limit changed.
    pub limited_steps: u64,
    /// Steps that held (zero) with inputs stale or not there yet.
    pub hold_steps: u64,
    /// Zero commands after the episode ended.
    pub stop_steps: u64,
    /// Status cycles closed.
    pub cycles: u64,
    /// Complete cycles taken as the state.
    pub fresh_cycles: u64,
    /// Cycles missing by the servo frame counter.
    pub dropped_cycles: u64,
    /// Transitions into a hold.
    pub stale_events: u64,
    /// Steps that overran the prediction deadline.
    pub overruns: u64,
    /// Longest measured step work (ns).
    pub max_compute_ns: u64,
    /// Status word 1 faults seen (frames).
    pub fault_frames: u64,
    /// Dead-man holds begun (enable key released or heartbeat too old).
    #[serde(default)]
    pub deadman_holds: u64,
    /// Takeovers begun (acknowledged to the teacher).
    #[serde(default)]
    pub takeovers: u64,
    /// Steps during which a teacher drove (the runtime sent no motion).
    #[serde(default)]
    pub takeover_steps: u64,
}

/// A status cycle closed by a frame, with the odometry pose after it (what
/// the runtime logs on `/rmp/status`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleReport {
    /// The cycle.
    pub cycle: StatusCycle,
    /// Odometry pose after integrating it.
    pub odom_pose: Pose2,
}

/// What one frame (or cycle) fed to the core produced.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameOutput {
    /// The cycle this frame closed, if any.
    pub cycle: Option<CycleReport>,
    /// Safety transitions.
    pub events: Vec<CoreEvent>,
    /// A stop or hold began: the runtime should tick now (within the
    /// protocol's 10 ms minimum gap) rather than wait for the next period.
    pub urgent: bool,
    /// The frame was the teacher's 0x413 during a takeover: what the
    /// runtime logs on `/teleop/command`.
    pub teacher_command: Option<MotionCounts>,
}

/// One command and everything about it.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// The time the step was taken at (the tick's time).
    pub time_ns: u64,
    /// The 0x413 frame of this step: sent when [`StepOutput::send_motion`]
    /// is set.
    pub frame: CanFrame,
    /// Whether the runtime sends [`StepOutput::frame`]: false while a
    /// teacher drives (every takeover step but the first, which sends the
    /// zero command; and an end during a takeover).
    pub send_motion: bool,
    /// A notice to the teacher's `lfd-teleop` ([`crate::RUNTIME_NOTICE_ID`]),
    /// sent after the motion frame.
    pub notice: Option<CanFrame>,
    /// The `/policy/step` record.
    pub record: StepRecord,
    /// Safety transitions of this step.
    pub events: Vec<CoreEvent>,
    /// Set once the episode has ended (on this step or before): the runtime
    /// sends this stop command and finishes.
    pub ended: Option<EndReason>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Latest {
    time_ns: u64,
    pose: Pose2,
    v_mps: f64,
    omega_radps: f64,
    /// The ball sensor's reading heard before this cycle closed (robot
    /// frame, m): a step sees the ball of its status cycle, as the
    /// recorder and the dataset converter do.
    ball_robot: Option<[f64; 2]>,
    /// The range-finders' reading heard before this cycle closed, the
    /// same way.
    ranges: Option<RangeReading>,
    /// The camera's border cubic heard before this cycle closed, the same
    /// way.
    border_cubic: Option<[f64; 4]>,
}

/// A teacher's takeover in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Takeover {
    /// Whether the runtime has sent its zero command and the notice.
    acked: bool,
    /// Time of the takeover step (ns), once acknowledged.
    since_ns: u64,
    /// The teacher's latest 0x413 counts.
    teacher: Option<(i16, i16)>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Hold {
    reason: HoldReason,
    since_ns: u64,
    good_run: u32,
    /// Whether a hold step (a zero command) has gone out: cycles count
    /// toward the resume only after one has, so a hold always reaches the
    /// robot, however many fresh cycles were queued behind its cause.
    stepped: bool,
}

/// The sans-io control core. Feed it every received frame
/// ([`ControlCore::on_frame`]) and tick it at the control rate
/// ([`ControlCore::tick`]); send each [`StepOutput::frame`]. Deterministic:
/// the same inputs give the same outputs, bit for bit.
///
/// Rules, in the order a tick applies them:
///
/// 1. Deadline: the runtime hands in how long the previous step's work took;
///    if that step predicted, longer than
///    [`ControlConfig::prediction_deadline_ns`] is an overrun
///    (an event); an overrun step's command was still sent (it is late, not
///    wrong, and within limits). [`ControlConfig::max_consecutive_overruns`]
///    in a row stop the episode ([`EndReason::DeadlineOverrun`]): a policy
///    that cannot keep up drives on stale decisions.
/// 2. Maximum duration, then status: no complete cycle yet holds the robot
///    (and ends the episode after the first-status timeout); the last
///    complete cycle older than the status timeout holds it (event). A hold
///    sends zero and ends after [`ControlConfig::resume_after_cycles`]
///    consecutive complete, gap-free cycles (event), counted from its first
///    step: every hold sends at least one zero command.
/// 3. A takeover ([`crate::TeacherRequest::TakeOver`], see
///    [`crate::teacher`]): the first step after the request sends the zero
///    command and the [`crate::RuntimeNotice::TakenOver`] notice (event
///    `takeover_started`); every later step until the handback sends no
///    0x413 ([`StepOutput::send_motion`] false) and records the teacher's
///    latest 0x413 as `a` ([`StepMode::Takeover`]); an end then sends no
///    motion either, only the [`crate::RuntimeNotice::Ended`] notice. The
///    handback (event `takeover_ended`) lets the policy drive from the next
///    step, ramping up from zero. Then, in dead-man mode
///    ([`ControlConfig::deadman_timeout_ns`]): no "held" heartbeat within
///    the timeout, or a release, holds the robot (event `deadman_released`)
///    until the key is held again (event `deadman_engaged`).
/// 4. The episode's end rule ([`ControlConfig::end_rule`]):
///    [`EndRule::OnSuccess`] ends it as soon as the task's success criterion
///    holds ([`EndReason::GoalReached`]); [`EndRule::AtRest`] ends it once
///    the measured speeds have been still for its run of steps after its
///    earliest time, with [`EndReason::GoalReached`] if the criterion holds
///    then and [`EndReason::AtRestNotAtGoal`] if not (the criterion holding
///    while the robot still moves ends nothing). Under either rule a
///    criterion that cannot be evaluated stops
///    ([`EndReason::NonFiniteObservation`]).
/// 5. The observation (the task's own function, from odometry and the
///    measured speeds); a non-finite one stops.
/// 6. The prediction; an error, a non-finite action or a wrong length stops.
/// 7. Limits (see [`CommandLimits`]); the acceleration budget is the time
///    since the previous command, at most two control periods, from that
///    command (zero if it is older than the robot's command timeout).
///
/// Frames: a status word 1 fault (in any 0x680, complete cycle or not) ends
/// the episode at once; a servo frame gap of
/// [`ControlConfig::dropped_cycles_burst`] or more holds the robot; the
/// counter going backwards (a robot restart) or an odometry step faster than
/// twice the protocol's top speed ends it. Every end and every hold sends the
/// all-zero command, and no motion command follows an end.
#[derive(Debug)]
pub struct ControlCore<P> {
    setup: ControlSetup,
    predictor: P,
    start_ns: u64,
    assembler: CycleAssembler,
    odometry: Odometry,
    latest: Option<Latest>,
    last_servo: Option<u16>,
    last_cycle_ns: Option<u64>,
    hold: Option<Hold>,
    ended: Option<EndReason>,
    step: u64,
    prev_counts: (i16, i16),
    last_command_ns: Option<u64>,
    overruns: u32,
    /// Consecutive ticks at which the robot was still ([`EndRule::AtRest`]).
    still_run: u32,
    last_step_predicted: bool,
    stats: CoreStats,
    /// Dead-man: the latest heartbeat said "held".
    enable_held: bool,
    /// Dead-man: receive time of the latest "held" heartbeat.
    last_heartbeat_ns: Option<u64>,
    /// Dead-man: holding since (ns).
    deadman_hold_since_ns: Option<u64>,
    takeover: Option<Takeover>,
    /// The notice the next step sends.
    notice: Option<RuntimeNotice>,
    /// A teacher request arrived: the end is announced to teleop.
    teacher_seen: bool,
    /// The end's notice went out.
    ended_noticed: bool,
    /// The ball sensor's latest reading (robot frame, m): `Some(None)` once
    /// it said it does not see the ball ([`lfd_rmp::sensor`]); the next
    /// status cycle to close takes it.
    ball_robot: Option<Option<[f64; 2]>>,
    /// The range-finders' latest reading ([`lfd_rmp::sensor`]); the next
    /// status cycle to close takes it.
    ranges: Option<RangeReading>,
    /// The camera's latest border cubic ([`lfd_rmp::sensor`]), the same
    /// way.
    border_cubic: Option<[f64; 4]>,
    /// The state of the last step that predicted, for tasks that observe
    /// changes since the previous step; cleared by a hold, so the first step
    /// after one observes no change, as the first step of an episode.
    previous_state: Option<RobotState>,
}

impl<P: Predictor> ControlCore<P> {
    /// The setup it runs with.
    pub fn setup(&self) -> &ControlSetup {
        &self.setup
    }

    /// The predictor.
    pub fn predictor(&self) -> &P {
        &self.predictor
    }

    /// When the episode started (ns).
    pub fn start_time_ns(&self) -> u64 {
        self.start_ns
    }

    /// Why the episode ended, once it has.
    pub fn ended(&self) -> Option<EndReason> {
        self.ended
    }

    /// Why the robot is held, if it is (stale inputs or no status yet).
    pub fn holding(&self) -> Option<HoldReason> {
        match (&self.latest, &self.hold) {
            (None, _) => Some(HoldReason::WaitingForStatus),
            (_, Some(h)) => Some(h.reason),
            _ => None,
        }
    }

    /// The odometry pose (episode frame).
    pub fn pose(&self) -> Pose2 {
        self.odometry.pose()
    }

    /// The counters so far.
    pub fn stats(&self) -> CoreStats {
        self.stats
    }

    /// The cycle assembler's counters.
    pub fn cycle_stats(&self) -> CycleStats {
        self.assembler.stats()
    }

    /// Whether the task's success criterion holds at the latest state
    /// (`None` before any status or when it cannot be evaluated).
    pub fn is_success_now(&self) -> Option<bool> {
        let l = self.latest?;
        self.setup
            .task
            .is_success(&robot_state(&l), &self.setup.context)
            .ok()
    }

    /// Whether a teacher drives now (a takeover acknowledged and not
    /// handed back).
    pub fn teacher_drives(&self) -> bool {
        self.takeover.is_some_and(|t| t.acked)
    }

    /// Feeds one received frame (its receive time). Status frames are
    /// assembled into cycles here; the teacher's frames
    /// ([`crate::teacher`]) drive the dead-man and the takeover.
    pub fn on_frame(&mut self, time_ns: u64, frame: &CanFrame) -> FrameOutput {
        let mut out = FrameOutput::default();
        if let Some(held) = decode_heartbeat(frame) {
            if self.setup.config.deadman_timeout_ns.is_some() {
                if held {
                    self.last_heartbeat_ns = Some(time_ns);
                } else if self.enable_held && self.ended.is_none() {
                    // A release holds at the next command, not after the
                    // timeout.
                    out.urgent = true;
                }
                self.enable_held = held;
            }
            return out;
        }
        if let Some(request) = TeacherRequest::decode(frame) {
            self.on_teacher_request(time_ns, request, &mut out);
            return out;
        }
        if let Some(reading) = decode_ball(frame) {
            self.ball_robot = Some(match reading {
                BallReading::Seen(p) => Some(p),
                BallReading::NotSeen => None,
            });
            return out;
        }
        if let Some(reading) = decode_ranges(frame) {
            self.ranges = Some(reading);
            return out;
        }
        if let Some(cubic) = decode_border_cubic(frame) {
            self.border_cubic = Some(cubic);
            return out;
        }
        if frame.id == id::COMMAND && self.teacher_drives() {
            if let Ok(RmpMessage::Command(c)) = decode(frame, &self.setup.profile)
                && let Some(t) = self.takeover.as_mut()
            {
                t.teacher = Some((c.velocity_counts, c.turn_counts));
                out.teacher_command = Some(c);
            }
            return out;
        }
        if frame.id == id::CU_STATUS
            && let Ok(RmpMessage::CuStatus(c)) = decode(frame, &self.setup.profile)
            && c.status_word_1.is_fault()
        {
            self.fault(c.status_word_1.0, &mut out);
        }
        if let Some(cycle) = self
            .assembler
            .push_frame(time_ns, frame, &self.setup.profile)
            .cycle()
        {
            self.cycle_closed(&cycle, &mut out);
        }
        out
    }

    /// The CAN controller reported bus-off or error-passive (the runtime
    /// decides which error frames count: `lfd_rmp::ErrorFrame::holds_robot`):
    /// the robot is held (zero commands, an `inputs_stale` event with reason
    /// `bus_error`) and resumes as after silence, once
    /// [`ControlConfig::resume_after_cycles`] complete cycles have arrived
    /// after it. A second report during the hold restarts that count.
    pub fn on_bus_error(&mut self) -> FrameOutput {
        let mut out = FrameOutput::default();
        if self.ended.is_some() {
            return out;
        }
        let was_holding = self.hold.is_some();
        self.start_hold(HoldReason::BusError, 0, &mut out.events);
        out.urgent = !was_holding;
        out
    }

    /// Feeds a cycle assembled elsewhere (instead of its frames: use one way
    /// or the other).
    pub fn on_cycle(&mut self, cycle: &StatusCycle) -> FrameOutput {
        let mut out = FrameOutput::default();
        self.cycle_closed(cycle, &mut out);
        out
    }

    fn on_teacher_request(&mut self, time_ns: u64, request: TeacherRequest, out: &mut FrameOutput) {
        self.teacher_seen = true;
        if self.ended.is_some() {
            // Whatever was asked, the answer is that the episode is over.
            self.notice = Some(RuntimeNotice::Ended);
            out.urgent = true;
            return;
        }
        match request {
            TeacherRequest::TakeOver => match self.takeover {
                Some(t) if t.acked => self.notice = Some(RuntimeNotice::TakenOver),
                Some(_) => {}
                None => {
                    self.takeover = Some(Takeover {
                        acked: false,
                        since_ns: time_ns,
                        teacher: None,
                    });
                    out.urgent = true;
                }
            },
            TeacherRequest::HandBack => {
                if let Some(t) = self.takeover.take()
                    && t.acked
                {
                    out.events.push(CoreEvent::TakeoverEnded {
                        duration_ns: time_ns.saturating_sub(t.since_ns),
                        pose: self.latest.map(|l| l.pose),
                    });
                }
                self.notice = Some(RuntimeNotice::HandedBack);
                out.urgent = true;
            }
            TeacherRequest::EndEpisode => {
                self.end(EndReason::TeacherEnded, self.step, &mut out.events);
                out.urgent = true;
            }
        }
    }

    fn fault(&mut self, status_word_1: u16, out: &mut FrameOutput) {
        self.stats.fault_frames += 1;
        if self.ended.is_none() {
            out.events.push(CoreEvent::Fault { status_word_1 });
            self.end(EndReason::Fault, self.step, &mut out.events);
            out.urgent = true;
        }
    }

    fn end(&mut self, reason: EndReason, step: u64, events: &mut Vec<CoreEvent>) {
        if self.ended.is_some() {
            return;
        }
        self.ended = Some(reason);
        events.push(CoreEvent::EpisodeEnded {
            reason,
            step,
            pose: self.latest.map(|l| l.pose),
        });
    }

    fn start_hold(&mut self, reason: HoldReason, dropped: u64, events: &mut Vec<CoreEvent>) {
        let last_status_ns = self.latest.map(|l| l.time_ns);
        match self.hold.as_mut() {
            Some(h) => h.good_run = 0,
            None => {
                self.hold = Some(Hold {
                    reason,
                    since_ns: last_status_ns.unwrap_or(self.start_ns),
                    good_run: 0,
                    stepped: false,
                });
                self.stats.stale_events += 1;
                events.push(CoreEvent::InputsStale {
                    reason,
                    last_status_ns,
                    dropped_cycles: dropped,
                });
            }
        }
    }

    fn cycle_closed(&mut self, cycle: &StatusCycle, out: &mut FrameOutput) {
        self.stats.cycles += 1;
        if let Some(c) = cycle.cu_status
            && c.status_word_1.is_fault()
            && self.ended.is_none()
        {
            self.fault(c.status_word_1.0, out);
        }
        let mut gap = 0u64;
        let mut repeated = false;
        let mut reset = false;
        let mut robot_dt_ns = None;
        if let Some(servo) = cycle.servo_frames() {
            if let Some(last) = self.last_servo {
                match servo.wrapping_sub(last) {
                    0 => repeated = true,
                    d @ 1..=0x7FFF => {
                        gap = u64::from(d - 1);
                        robot_dt_ns = Some(u64::from(d) * SERVO_FRAME_NS);
                    }
                    _ => reset = true,
                }
            }
            self.last_servo = Some(servo);
        }
        self.stats.dropped_cycles += gap;
        if reset {
            self.end(EndReason::RobotReset, self.step, &mut out.events);
            out.urgent = true;
        }
        if let Some(d) = cycle.displacement {
            let dt_ns = robot_dt_ns.unwrap_or_else(|| {
                self.last_cycle_ns
                    .map_or(0, |t| cycle.end_time_ns.saturating_sub(t))
            });
            let (ds_m, _) = self.odometry.update(&d, &self.setup.profile);
            let top_mps = f64::from(VELOCITY_COMMAND_LIMIT_COUNTS)
                / self.setup.profile.velocity_command_counts_per_mps;
            let max_ds_m = 2.0 * top_mps * dt_ns as f64 * 1e-9 + 0.05;
            let plausible = ds_m.abs() <= max_ds_m; // false for NaN too
            if !plausible && self.ended.is_none() {
                self.end(EndReason::OdometryJump, self.step, &mut out.events);
                out.urgent = true;
            }
        }
        self.last_cycle_ns = Some(cycle.end_time_ns);
        out.cycle = Some(CycleReport {
            cycle: *cycle,
            odom_pose: self.odometry.pose(),
        });
        if !cycle.is_complete() || repeated || reset {
            return;
        }
        let (Some(w), true) = (cycle.wheel_speeds, cycle.displacement.is_some()) else {
            return;
        };
        self.stats.fresh_cycles += 1;
        self.latest = Some(Latest {
            time_ns: cycle.end_time_ns,
            pose: self.odometry.pose(),
            v_mps: 0.5 * (w.left_wheel_mps + w.right_wheel_mps),
            omega_radps: w.yaw_rate_radps,
            ball_robot: self.ball_robot.flatten(),
            ranges: self.ranges,
            border_cubic: self.border_cubic,
        });
        if gap >= self.setup.config.dropped_cycles_burst {
            let was_holding = self.hold.is_some();
            self.start_hold(HoldReason::DroppedCycles, gap, &mut out.events);
            out.urgent |= !was_holding && self.ended.is_none();
        } else if let Some(h) = self.hold.as_mut().filter(|h| h.stepped) {
            h.good_run += 1;
            if h.good_run >= self.setup.config.resume_after_cycles {
                let held_ns = cycle.end_time_ns.saturating_sub(h.since_ns);
                self.hold = None;
                if self.ended.is_none() {
                    out.events.push(CoreEvent::InputsFresh { held_ns });
                }
            }
        }
    }

    /// One control step at `time_ns`. `last_compute_ns` is how long the
    /// previous step's work took, as the runtime measured it (0 for the
    /// first). Always returns a command to send.
    pub fn tick(&mut self, time_ns: u64, last_compute_ns: u64) -> StepOutput {
        let step = self.step;
        self.step += 1;
        let mut events = Vec::new();
        let cfg = self.setup.config;
        self.stats.max_compute_ns = self.stats.max_compute_ns.max(last_compute_ns);
        // The deadline is the prediction's: only a step that predicted is
        // judged (a hold or a stop does little work and cannot overrun).
        if self.last_step_predicted && self.ended.is_none() {
            if last_compute_ns > cfg.prediction_deadline_ns {
                self.overruns += 1;
                self.stats.overruns += 1;
                events.push(CoreEvent::DeadlineOverrun {
                    compute_ns: last_compute_ns,
                    deadline_ns: cfg.prediction_deadline_ns,
                    consecutive: self.overruns,
                });
                if self.overruns >= cfg.max_consecutive_overruns {
                    self.end(EndReason::DeadlineOverrun, step, &mut events);
                }
            } else {
                self.overruns = 0;
            }
        }
        let elapsed_ns = time_ns.saturating_sub(self.start_ns);
        if cfg.max_duration_ns.is_some_and(|d| elapsed_ns >= d) {
            self.end(EndReason::MaxDuration, step, &mut events);
        }
        if self.ended.is_none() {
            match self.latest {
                None if elapsed_ns >= cfg.first_status_timeout_ns => {
                    self.end(EndReason::NoStatus, step, &mut events);
                }
                Some(l) if time_ns.saturating_sub(l.time_ns) > cfg.status_timeout_ns => {
                    self.start_hold(HoldReason::StatusSilent, 0, &mut events);
                }
                _ => {}
            }
        }
        let mut draft = Draft::new(self, step, Trigger::Tick, time_ns, last_compute_ns);
        if self.ended.is_some() {
            return self.finish(draft, events);
        }
        if let Some(t) = self.takeover.as_mut() {
            // The teacher drives: no end by rest, no dead-man, no prediction.
            self.still_run = 0;
            draft.mode = StepMode::Takeover;
            draft.reason = Some("takeover".to_owned());
            if t.acked {
                draft.counts = t.teacher.unwrap_or((0, 0));
                draft.sends_motion = false;
            } else {
                t.acked = true;
                t.since_ns = time_ns;
                self.stats.takeovers += 1;
                self.notice = Some(RuntimeNotice::TakenOver);
                events.push(CoreEvent::TakeoverStarted {
                    step,
                    pose: self.latest.map(|l| l.pose),
                });
            }
            return self.finish(draft, events);
        }
        if let Some(timeout_ns) = cfg.deadman_timeout_ns {
            let enabled = self.enable_held
                && self
                    .last_heartbeat_ns
                    .is_some_and(|h| time_ns.saturating_sub(h) <= timeout_ns);
            match (enabled, self.deadman_hold_since_ns) {
                (false, None) => {
                    self.deadman_hold_since_ns = Some(time_ns);
                    self.stats.deadman_holds += 1;
                    events.push(CoreEvent::DeadmanReleased {
                        last_heartbeat_ns: self.last_heartbeat_ns,
                    });
                }
                (true, Some(since)) => {
                    self.deadman_hold_since_ns = None;
                    events.push(CoreEvent::DeadmanEngaged {
                        held_ns: time_ns.saturating_sub(since),
                    });
                }
                _ => {}
            }
        }
        let deadman = self
            .deadman_hold_since_ns
            .map(|_| HoldReason::DeadmanReleased);
        let latest = match (self.holding().or(deadman), self.latest) {
            (None, Some(l)) => l,
            (reason, _) => {
                // Stale or missing status says nothing about rest.
                self.still_run = 0;
                self.previous_state = None;
                if let Some(h) = self.hold.as_mut() {
                    h.stepped = true;
                }
                draft.mode = StepMode::Hold;
                draft.reason = reason.map(|r| r.as_str().to_owned());
                return self.finish(draft, events);
            }
        };
        let mut state = robot_state(&latest);
        state.previous = self.previous_state.take().map(Box::new);
        let success = match self.setup.task.is_success(&state, &self.setup.context) {
            Ok(s) => s,
            Err(e) => {
                draft.detail = Some(e.to_string());
                self.end(EndReason::NonFiniteObservation, step, &mut events);
                return self.finish(draft, events);
            }
        };
        let end = match cfg.end_rule {
            EndRule::OnSuccess => success.then_some(EndReason::GoalReached),
            EndRule::AtRest {
                still_steps,
                v_eps_mps,
                omega_eps_radps,
                min_elapsed_ns,
            } => {
                // NaN speeds are not still (and stop at the observation).
                let still =
                    latest.v_mps.abs() < v_eps_mps && latest.omega_radps.abs() < omega_eps_radps;
                self.still_run = if still {
                    self.still_run.saturating_add(1)
                } else {
                    0
                };
                (self.still_run >= still_steps && elapsed_ns >= min_elapsed_ns).then_some(
                    if success {
                        EndReason::GoalReached
                    } else {
                        EndReason::AtRestNotAtGoal
                    },
                )
            }
        };
        if let Some(reason) = end {
            self.end(reason, step, &mut events);
            return self.finish(draft, events);
        }
        let observation = self.setup.task.observation(&state, &self.setup.context);
        let z = match observation {
            Ok(z) if z.iter().all(|v| v.is_finite()) => z,
            Ok(z) => {
                draft.detail = Some(format!("observation {z:?}"));
                self.end(EndReason::NonFiniteObservation, step, &mut events);
                return self.finish(draft, events);
            }
            Err(e) => {
                draft.detail = Some(e.to_string());
                self.end(EndReason::NonFiniteObservation, step, &mut events);
                return self.finish(draft, events);
            }
        };
        let prediction = self.predictor.predict(&z);
        state.previous = None;
        self.previous_state = Some(state);
        draft.predicted = true;
        draft.z = Some(z);
        draft.selection_draw = self.predictor.selection_draw();
        let p = match prediction {
            Ok(p) => p,
            Err(e) => {
                draft.detail = Some(e.to_string());
                self.end(EndReason::PredictionError, step, &mut events);
                return self.finish(draft, events);
            }
        };
        let limits = self.setup.limits;
        if p.action.len() != limits.action_len || !p.action.iter().all(|v| v.is_finite()) {
            draft.detail = Some(format!(
                "predicted action {:?} (expected {} finite values)",
                p.action, limits.action_len
            ));
            self.end(EndReason::InvalidAction, step, &mut events);
            return self.finish(draft, events);
        }
        let (prev, dt_s) = self.acceleration_budget(time_ns);
        let commanded = (
            limits.velocity.to_units(prev.0),
            limits.turn.to_units(prev.1),
        );
        let (v, omega) = self
            .setup
            .task
            .commanded_speeds(&p.action, commanded)
            .unwrap_or((p.action[limits.velocity_index], p.action[limits.turn_index]));
        let (vc, lv) = limits.velocity.apply(v, prev.0, dt_s);
        let (tc, lt) = limits.turn.apply(omega, prev.1, dt_s);
        draft.mode = StepMode::Drive;
        draft.counts = (vc, tc);
        draft.limited = lv || lt;
        draft.support_distance = Some(p.support_distance);
        draft.nearest_point_id = Some(p.nearest_point_id);
        draft.predicting_point_id = Some(p.predicting_point_id);
        draft.predicting_sq_distance = Some(p.predicting_sq_distance);
        draft.critique_scale = Some(p.critique_scale);
        draft.sub_policy = p
            .sub_policy_index
            .and_then(|i| self.predictor.sub_policy_name(i))
            .map(str::to_owned);
        draft.support_class = p
            .sub_policy_index
            .and_then(|i| self.predictor.support_class(i, p.support_distance));
        draft.sub_policy_index = p.sub_policy_index;
        draft.selection_probability = p.selection_probability;
        draft.a_policy = Some(p.action);
        self.finish(draft, events)
    }

    /// The operator asked to stop (SIGINT/SIGTERM): ends the episode and
    /// returns the stop command to send at once.
    pub fn request_stop(&mut self, time_ns: u64) -> StepOutput {
        let step = self.step;
        self.step += 1;
        let mut events = Vec::new();
        self.end(EndReason::StopRequest, step, &mut events);
        let draft = Draft::new(self, step, Trigger::StopRequest, time_ns, 0);
        self.finish(draft, events)
    }

    /// The previous command and the acceleration budget (s) for a command
    /// at `time_ns`.
    fn acceleration_budget(&self, time_ns: u64) -> ((i16, i16), f64) {
        let since_ns = self.last_command_ns.unwrap_or(self.start_ns);
        let gap_ns = time_ns.saturating_sub(since_ns);
        let timeout_ns = (self.setup.profile.command_timeout_s * 1e9) as u64;
        let prev = if gap_ns > timeout_ns {
            (0, 0)
        } else {
            self.prev_counts
        };
        let budget_ns = gap_ns.min(2 * self.setup.config.control_period_ns);
        (prev, budget_ns as f64 * 1e-9)
    }

    fn finish(&mut self, mut draft: Draft, events: Vec<CoreEvent>) -> StepOutput {
        self.last_step_predicted = draft.predicted;
        // While a teacher drives, the runtime sends no motion, not even at
        // the end: its zero would race the teacher's commands.
        let send_motion = draft.sends_motion && !(self.ended.is_some() && self.teacher_drives());
        if let Some(reason) = self.ended {
            draft.mode = StepMode::Stop;
            draft.reason = Some(reason.as_str().to_owned());
        }
        if !matches!(draft.mode, StepMode::Drive | StepMode::Takeover) {
            draft.counts = (0, 0);
        }
        if draft.mode != StepMode::Drive {
            draft.limited = false;
        }
        match draft.mode {
            StepMode::Drive => {
                self.stats.drive_steps += 1;
                self.stats.limited_steps += u64::from(draft.limited);
            }
            StepMode::Hold => self.stats.hold_steps += 1,
            StepMode::Stop => self.stats.stop_steps += 1,
            StepMode::Takeover => self.stats.takeover_steps += 1,
        }
        self.stats.steps += 1;
        if send_motion {
            self.prev_counts = draft.counts;
            self.last_command_ns = Some(draft.time_ns);
        } else {
            // After the handback the policy ramps up from zero.
            self.prev_counts = (0, 0);
        }
        if self.ended.is_some() && self.teacher_seen && !self.ended_noticed {
            self.ended_noticed = true;
            self.notice = Some(RuntimeNotice::Ended);
        }
        let notice = self.notice.take().map(RuntimeNotice::to_frame);
        let limits = &self.setup.limits;
        let counts = MotionCounts {
            velocity_counts: draft.counts.0,
            turn_counts: draft.counts.1,
            config_id: 0,
            config_param: 0,
        };
        let a_policy = draft.a_policy.filter(|a| a.iter().all(|v| v.is_finite()));
        let record = StepRecord {
            step: draft.step,
            trigger: draft.trigger,
            mode: draft.mode,
            reason: draft.reason,
            detail: draft.detail,
            t_episode_s: draft.time_ns.saturating_sub(self.start_ns) as f64 * 1e-9,
            last_compute_ns: draft.last_compute_ns,
            state: draft.state,
            z: draft.z,
            a: [
                limits.velocity.to_units(draft.counts.0),
                limits.turn.to_units(draft.counts.1),
            ],
            velocity_counts: draft.counts.0,
            turn_counts: draft.counts.1,
            a_policy,
            limited: draft.limited,
            support_distance: draft.support_distance,
            nearest_point_id: draft.nearest_point_id,
            predicting_point_id: draft.predicting_point_id,
            predicting_sq_distance: draft.predicting_sq_distance,
            critique_scale: draft.critique_scale,
            sub_policy: draft.sub_policy,
            sub_policy_index: draft.sub_policy_index,
            selection_probability: draft.selection_probability,
            support_class: draft.support_class,
            selection_draw: draft.selection_draw,
        };
        StepOutput {
            time_ns: draft.time_ns,
            frame: counts.to_frame(),
            send_motion,
            notice,
            record,
            events,
            ended: self.ended,
        }
    }
}

/// The state of the latest cycle, with its ball in the odometry frame, its
/// ranges and its camera's cubic.
fn robot_state(l: &Latest) -> RobotState {
    let mut state = RobotState::from_pose(
        l.pose.x_m,
        l.pose.y_m,
        l.pose.theta_rad,
        l.v_mps,
        l.omega_radps,
    );
    if let Some(ball) = l.ball_robot {
        state.see_ball_from_robot(ball);
    }
    if let Some(r) = l.ranges {
        state.see_ranges(r.ranges_m, r.centre_sees_right_border);
    }
    if let Some(c) = l.border_cubic {
        state.see_border_cubic(c);
    }
    state
}

/// A step record being filled in.
struct Draft {
    predicted: bool,
    /// Whether the runtime sends this step's 0x413 (false while a teacher
    /// drives).
    sends_motion: bool,
    step: u64,
    trigger: Trigger,
    time_ns: u64,
    last_compute_ns: u64,
    mode: StepMode,
    reason: Option<String>,
    detail: Option<String>,
    state: Option<StateRecord>,
    z: Option<Vec<f64>>,
    counts: (i16, i16),
    a_policy: Option<Vec<f64>>,
    limited: bool,
    support_distance: Option<f64>,
    nearest_point_id: Option<u64>,
    predicting_point_id: Option<u64>,
    predicting_sq_distance: Option<f64>,
    critique_scale: Option<f64>,
    sub_policy: Option<String>,
    sub_policy_index: Option<usize>,
    selection_probability: Option<f64>,
    support_class: Option<SupportClass>,
    selection_draw: Option<f64>,
}

impl Draft {
    fn new<P>(
        core: &ControlCore<P>,
        step: u64,
        trigger: Trigger,
        time_ns: u64,
        last_compute_ns: u64,
    ) -> Self {
        let state = core
            .latest
            .filter(|l| {
                l.pose.x_m.is_finite()
                    && l.pose.y_m.is_finite()
                    && l.pose.theta_rad.is_finite()
                    && l.v_mps.is_finite()
                    && l.omega_radps.is_finite()
            })
            .map(|l| StateRecord {
                pose: l.pose,
                v_mps: l.v_mps,
                omega_radps: l.omega_radps,
                status_age_ns: time_ns.saturating_sub(l.time_ns),
            });
        Self {
            predicted: false,
            sends_motion: true,
            step,
            trigger,
            time_ns,
            last_compute_ns,
            mode: StepMode::Stop,
            reason: None,
            detail: None,
            state,
            z: None,
            counts: (0, 0),
            a_policy: None,
            limited: false,
            support_distance: None,
            nearest_point_id: None,
            predicting_point_id: None,
            predicting_sq_distance: None,
            critique_scale: None,
            sub_policy: None,
            sub_policy_index: None,
            selection_probability: None,
            support_class: None,
            selection_draw: None,
        }
    }
}
