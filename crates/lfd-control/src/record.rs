//! What the core reports: one [`StepRecord`] per command (`/policy/step`),
//! [`CoreEvent`]s for safety transitions (`/run/event`), and why an episode
//! ended ([`EndReason`]).

use lfd_policy::SupportClass;
use lfd_rmp::Pose2;
use serde::{Deserialize, Serialize};

/// Why an episode ended. Every end sends the all-zero command and no motion
/// command follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The task's success criterion held ([`crate::EndRule::OnSuccess`]),
    /// or held when the robot came to rest ([`crate::EndRule::AtRest`]).
    GoalReached,
    /// The robot came to rest ([`crate::EndRule::AtRest`]) where the task's
    /// success criterion does not hold: the policy stopped short of (or
    /// past) the goal. A normal end, not a safety stop.
    AtRestNotAtGoal,
    /// The episode's maximum duration elapsed.
    MaxDuration,
    /// The operator (SIGINT/SIGTERM) asked to stop.
    StopRequest,
    /// Status word 1 reported a fault bit ([`lfd_rmp::StatusWord1::FAULT_MASK`]).
    Fault,
    /// No complete status cycle arrived within the first-status timeout.
    NoStatus,
    /// The observation held a NaN or an infinity (or could not be computed).
    NonFiniteObservation,
    /// The predictor returned a non-finite action or the wrong number of values.
    InvalidAction,
    /// The predictor returned an error.
    PredictionError,
    /// Too many consecutive steps overran the prediction deadline.
    DeadlineOverrun,
    /// The robot's servo frame counter went backwards (a restart): its
    /// integrators, hence the odometry, can no longer be trusted.
    RobotReset,
    /// One cycle's odometry step was faster than the robot can move.
    OdometryJump,
    /// The teacher ended the episode from `lfd-teleop`
    /// ([`crate::TeacherRequest::EndEpisode`]). A normal end.
    TeacherEnded,
}

impl EndReason {
    /// The reason as written to `/episode` and summaries.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::GoalReached => "goal_reached",
            Self::AtRestNotAtGoal => "at_rest_not_at_goal",
            Self::MaxDuration => "max_duration",
            Self::StopRequest => "stop_request",
            Self::Fault => "fault",
            Self::NoStatus => "no_status",
            Self::NonFiniteObservation => "non_finite_observation",
            Self::InvalidAction => "invalid_action",
            Self::PredictionError => "prediction_error",
            Self::DeadlineOverrun => "deadline_overrun",
            Self::RobotReset => "robot_reset",
            Self::OdometryJump => "odometry_jump",
            Self::TeacherEnded => "teacher_ended",
        }
    }

    /// Whether the end was a safety stop rather than a normal end (goal,
    /// at rest short of it, duration, operator, teacher).
    pub fn is_safety_stop(self) -> bool {
        !matches!(
            self,
            Self::GoalReached
                | Self::AtRestNotAtGoal
                | Self::MaxDuration
                | Self::StopRequest
                | Self::TeacherEnded
        )
    }
}

/// Why the core holds the robot (zero command) without ending the episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HoldReason {
    /// No complete status cycle yet.
    WaitingForStatus,
    /// No complete status cycle for longer than the status timeout.
    StatusSilent,
    /// A burst of dropped status cycles (servo frame counter gap).
    DroppedCycles,
    /// The CAN controller reported bus-off or error-passive
    /// ([`crate::ControlCore::on_bus_error`]): commands may not reach the robot.
    BusError,
    /// Dead-man mode ([`crate::ControlConfig::deadman_timeout_ns`]): the
    /// teacher's enable key is released, or its heartbeat is older than the
    /// timeout.
    DeadmanReleased,
}

impl HoldReason {
    /// The reason as a string.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::WaitingForStatus => "waiting_for_status",
            Self::StatusSilent => "status_silent",
            Self::DroppedCycles => "dropped_cycles",
            Self::BusError => "bus_error",
            Self::DeadmanReleased => "deadman_released",
        }
    }
}

/// What made a command: a scheduled tick or an operator's stop request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// [`crate::ControlCore::tick`].
    Tick,
    /// [`crate::ControlCore::request_stop`].
    StopRequest,
}

/// What the command of one step is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepMode {
    /// The policy's action, limited.
    Drive,
    /// Zero motion while inputs are stale or not yet there.
    Hold,
    /// Zero motion: the episode has ended.
    Stop,
    /// A teacher has taken over ([`crate::TeacherRequest::TakeOver`]): the
    /// first such step sends the zero command, the later ones send nothing
    /// and record the teacher's latest 0x413 as `a` (what the robot
    /// receives), with no prediction.
    Takeover,
}

/// The robot state a step was computed from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateRecord {
    /// Odometry pose (the episode's frame: the first status cycle is the
    /// origin).
    pub pose: Pose2,
    /// Measured speed: the mean of the wheel speeds (m/s).
    pub v_mps: f64,
    /// Measured yaw rate (rad/s).
    pub omega_radps: f64,
    /// Age of the status cycle at this step (ns; 0 if its time is later).
    pub status_age_ns: u64,
}

/// One command and how it was made (`/policy/step`). Fields that did not
/// apply to this step are `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRecord {
    /// Step number, from 0, counting every command.
    pub step: u64,
    /// What made this command.
    pub trigger: Trigger,
    /// Drive, hold or stop.
    pub mode: StepMode,
    /// Why the command is zero (hold or stop reason), or `null` when driving.
    pub reason: Option<String>,
    /// More about a stop (an error's text), if any.
    pub detail: Option<String>,
    /// Time since the episode started (s).
    pub t_episode_s: f64,
    /// How long the previous step's work took, as measured by the runtime
    /// and handed in (ns): the input of the deadline rule.
    pub last_compute_ns: u64,
    /// The state used, once the first complete status cycle arrived (and
    /// while it is finite).
    pub state: Option<StateRecord>,
    /// Observation `z`, when one was computed and is finite (a non-finite
    /// one stops the episode and is described in `detail`).
    pub z: Option<Vec<f64>>,
    /// The command sent (v m/s, omega rad/s): the wire counts decoded, so
    /// exactly what the robot receives.
    pub a: [f64; 2],
    /// The 0x413 velocity field.
    pub velocity_counts: i16,
    /// The 0x413 turn field.
    pub turn_counts: i16,
    /// The predictor's action before limits, when finite (a non-finite one
    /// stops the episode and is described in `detail`).
    pub a_policy: Option<Vec<f64>>,
    /// Whether a speed or acceleration limit changed the action.
    pub limited: bool,
    /// Support distance of the prediction.
    pub support_distance: Option<f64>,
    /// Nearest point's id.
    pub nearest_point_id: Option<u64>,
    /// Predicting point's id.
    pub predicting_point_id: Option<u64>,
    /// Squared scaled distance to the predicting point (`l_t`).
    pub predicting_sq_distance: Option<f64>,
    /// Critique scale of the predicting point.
    pub critique_scale: Option<f64>,
    /// Name of the sub-policy that predicted.
    pub sub_policy: Option<String>,
    /// Its index.
    pub sub_policy_index: Option<usize>,
    /// Its selection probability (DWL).
    pub selection_probability: Option<f64>,
    /// The predicting sub-policy's support class at `support_distance`
    /// (its own support statistics), when the step predicted.
    pub support_class: Option<SupportClass>,
    /// The uniform draw in [0, 1) the step selected its source with: set on
    /// every predicting step of a DWL policy, `null` for the other kinds
    /// and for steps that did not predict.
    pub selection_draw: Option<f64>,
}

/// A safety transition or notable event (`/run/event`). The time is the
/// input's time (the runtime writes it as the message's log time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum CoreEvent {
    /// The core started holding the robot: status silent or a burst of
    /// dropped cycles.
    InputsStale {
        /// Why.
        reason: HoldReason,
        /// Receive time of the last complete status cycle (ns), if any.
        last_status_ns: Option<u64>,
        /// Cycles missing in the gap (dropped-cycle bursts).
        dropped_cycles: u64,
    },
    /// Inputs are fresh again (enough consecutive complete cycles): the
    /// policy drives from the next tick.
    InputsFresh {
        /// How long the core held (ns).
        held_ns: u64,
    },
    /// A step's work took longer than the prediction deadline.
    DeadlineOverrun {
        /// Measured work time (ns).
        compute_ns: u64,
        /// The deadline (ns).
        deadline_ns: u64,
        /// Consecutive overruns so far.
        consecutive: u32,
    },
    /// The robot reported a fault.
    Fault {
        /// Status word 1 as received.
        status_word_1: u16,
    },
    /// Dead-man mode: the enable key was released or its heartbeat is older
    /// than the timeout; the robot is held (zero commands).
    DeadmanReleased {
        /// Receive time of the last heartbeat that said "held" (ns), if any.
        last_heartbeat_ns: Option<u64>,
    },
    /// Dead-man mode: the enable key is held again; the policy drives from
    /// this step, ramping up from zero.
    DeadmanEngaged {
        /// How long the dead-man held the robot (ns).
        held_ns: u64,
    },
    /// A teacher took over: the runtime sent its last command (zero) and
    /// its notice, and sends no motion until the handback.
    TakeoverStarted {
        /// Step number of that zero command.
        step: u64,
        /// Odometry pose then, if any status arrived.
        pose: Option<Pose2>,
    },
    /// The teacher handed back: the policy drives from the next step.
    TakeoverEnded {
        /// How long the teacher drove (ns, from the takeover step).
        duration_ns: u64,
        /// Odometry pose then, if any status arrived.
        pose: Option<Pose2>,
    },
    /// The episode ended.
    EpisodeEnded {
        /// Why.
        reason: EndReason,
        /// Step number of the stop command.
        step: u64,
        /// Odometry pose at the end, if any status arrived.
        pose: Option<Pose2>,
    },
}
