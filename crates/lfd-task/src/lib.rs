//! Tasks: what the robot is asked to do, as pure functions.
//!
//! A [`Task`] turns a robot state and a task context (goal, reference path,
//! sensor readings) into the observation vector `z` that a policy is fitted
//! on and queried with; it names every observation dimension
//! ([`ObservationSpec`]), describes the action space with its speed limits
//! and the standard and maximum accelerations that advice-operators use
//! ([`ActionSpec`]), and scores an execution ([`Task::metrics`]). The dataset
//! converter, the runtime on the robot and the simulator all call the same
//! observation function, found by name and version through [`task_by_name`],
//! and a policy bundle records that name and version so a policy is never run
//! with a different observation than it was fitted on.
//!
//! Implemented: spatial positioning (thesis 5.3), with and without the
//! current-action augmentation of thesis 4.2.3, trajectory following
//! (thesis 5.2), and ball interception (thesis 3.2, [`BallInterception`],
//! with its world's kinematics in [`ball::kinematics`]), whose inputs travel
//! in [`RobotState::sensors`] and [`RobotState::previous`], and the
//! simplified racetrack with range-finders (thesis 7.2,
//! [`RacetrackRanges`]) and the chapter 6 racetrack with a camera (thesis
//! 6.2, [`RacetrackCamera`]), whose track is their context's.
//!
//! This crate does no I/O, reads no clock, starts no thread and never panics
//! on input: a non-finite state or a missing goal is an [`Error`].

#![forbid(unsafe_code)]

mod angle;
pub mod ball;
mod path;
mod positioning;
pub mod racetrack;
mod spec;
mod state;
mod trajectory;

pub use angle::{angle_difference, wrap_angle};
pub use ball::BallInterception;
pub use path::Trajectory;
pub use positioning::{
    POSITIONING_HEADING_TOLERANCE_RAD, POSITIONING_POSITION_TOLERANCE_M, Positioning,
};
pub use racetrack::{RacetrackCamera, RacetrackRanges};
pub use spec::{ActionDim, ActionSpec, CONTROL_PERIOD_S, ObservationDim, ObservationSpec};
pub use state::{Metric, RobotState, Sensors, TaskContext, TaskMetrics, TraceStep};
pub use trajectory::{TRAJECTORY_END_TOLERANCE_M, TrajectoryFollowing};

/// Everything that can go wrong computing an observation or a metric.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// No task has this name.
    #[error("unknown task `{name}` (known: {known})")]
    UnknownTask {
        /// The name asked for.
        name: String,
        /// The names this build knows, comma separated.
        known: String,
    },
    /// The task needs a piece of context the caller did not give.
    #[error("task `{task}` needs `{field}` in its task context")]
    MissingContext {
        /// Task name.
        task: &'static str,
        /// The missing context field.
        field: &'static str,
    },
    /// A state or context value is NaN or infinite.
    #[error("task `{task}`: `{field}` is not finite ({value})")]
    NonFinite {
        /// Task name.
        task: &'static str,
        /// Which value.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A metric was asked of an empty trace.
    #[error("task `{task}`: the trace is empty")]
    EmptyTrace {
        /// Task name.
        task: &'static str,
    },
    /// A reference trajectory needs at least two waypoints.
    #[error("trajectory has {found} waypoints; at least 2 are needed")]
    TrajectoryTooShort {
        /// How many waypoints were given.
        found: usize,
    },
    /// A waypoints text ([`Trajectory::waypoints_text`]) is not a path.
    #[error("trajectory waypoints, pair {pair}: {reason}")]
    WaypointsText {
        /// Index of the offending `x,y` pair (0 for a path too short).
        pair: usize,
        /// What is wrong.
        reason: String,
    },
}

/// A task: observation function, action space and success metrics.
///
/// Implementations are pure and deterministic: the same state and context
/// always give the same observation, bit for bit, on every machine that runs
/// the same software version.
pub trait Task: std::fmt::Debug + Send + Sync {
    /// Stable name, recorded in bundles and logs (`positioning`, ...).
    fn name(&self) -> &'static str;

    /// Version of the observation function and action spec. Bumped whenever
    /// either changes, so an old bundle is refused rather than misread.
    fn version(&self) -> u32;

    /// Names and units of the observation dimensions, in order.
    fn observation_spec(&self) -> ObservationSpec;

    /// Number of observation dimensions.
    fn obs_dim(&self) -> usize {
        self.observation_spec().dims.len()
    }

    /// Action dimensions, limits and accelerations.
    fn action_spec(&self) -> ActionSpec;

    /// The speeds the robot is commanded, `v` (m/s) and `omega` (rad/s),
    /// with their ranges and accelerations. For a task whose action is those
    /// speeds (the default) it is [`Task::action_spec`]; a task whose action
    /// is something else (ball interception's changes of speed) says here
    /// what its actions become.
    fn command_spec(&self) -> ActionSpec {
        self.action_spec()
    }

    /// The speeds `(v, omega)` to command for `action` (in
    /// [`Task::action_spec`]'s order) when the last command sent was
    /// `commanded` (`(v, omega)`; zero after a stop or a command timeout).
    /// `None`, the default, means the action is the speeds themselves.
    fn commanded_speeds(&self, action: &[f64], commanded: (f64, f64)) -> Option<(f64, f64)> {
        let _ = (action, commanded);
        None
    }

    /// The inverse of [`Task::commanded_speeds`], for the dataset converter:
    /// the action that took the robot's command from `previous` to `command`
    /// (both `[v, omega]`; `previous` is zero at an episode's first step).
    /// `None`, the default, means the action is the command itself.
    fn action_from_commands(&self, command: [f64; 2], previous: [f64; 2]) -> Option<[f64; 2]> {
        let _ = (command, previous);
        None
    }

    /// The observation vector `z` (length [`Task::obs_dim`]) for this state in
    /// this context. Angles are wrapped to (-pi, pi].
    fn observation(&self, state: &RobotState, context: &TaskContext) -> Result<Vec<f64>, Error>;

    /// Whether the task's success criterion holds at this state (the runtime
    /// uses it to end an episode; [`Task::metrics`] applies it to the final
    /// state of a trace).
    fn is_success(&self, state: &RobotState, context: &TaskContext) -> Result<bool, Error>;

    /// Success and task metrics of a finished execution.
    fn metrics(&self, trace: &[TraceStep], context: &TaskContext) -> Result<TaskMetrics, Error>;
}

/// Names accepted by [`task_by_name`].
pub const TASK_NAMES: [&str; 6] = [
    Positioning::NAME,
    Positioning::NAME_WITH_ACTION,
    TrajectoryFollowing::NAME,
    BallInterception::NAME,
    RacetrackRanges::NAME,
    RacetrackCamera::NAME,
];

/// The task with this name, at the version this build implements.
pub fn task_by_name(name: &str) -> Result<Box<dyn Task>, Error> {
    match name {
        Positioning::NAME => Ok(Box::new(Positioning::new())),
        Positioning::NAME_WITH_ACTION => Ok(Box::new(Positioning::with_current_action())),
        TrajectoryFollowing::NAME => Ok(Box::new(TrajectoryFollowing::new())),
        BallInterception::NAME => Ok(Box::new(BallInterception::new())),
        RacetrackRanges::NAME => Ok(Box::new(RacetrackRanges::new())),
        RacetrackCamera::NAME => Ok(Box::new(RacetrackCamera::new())),
        _ => Err(Error::UnknownTask {
            name: name.to_owned(),
            known: TASK_NAMES.join(", "),
        }),
    }
}

pub(crate) fn check_finite(
    task: &'static str,
    field: &'static str,
    value: f64,
) -> Result<f64, Error> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::NonFinite { task, field, value })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_name_resolves_and_reports_itself() {
        for name in TASK_NAMES {
            let task = task_by_name(name).expect("listed task resolves");
            assert_eq!(task.name(), name);
            assert_eq!(task.obs_dim(), task.observation_spec().dims.len());
            assert!(task.version() >= 1);
            task.action_spec()
                .validate()
                .expect("shipped action spec is valid");
        }
    }

    #[test]
    fn unknown_name_is_an_error_listing_the_known_ones() {
        let err = task_by_name("ball").expect_err("no such task yet");
        let text = err.to_string();
        assert!(
            text.contains("ball") && text.contains("positioning"),
            "{text}"
        );
    }
}
