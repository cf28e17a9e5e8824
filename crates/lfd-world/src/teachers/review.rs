//! What the review page shows of one execution, and nothing more: the
//! ground path (the logged odometry poses) with the support colour of each
//! step, the goal, and the visible outcome. The feedback teacher is given
//! this and only this.

use lfd_log::Goal;
use lfd_policy::SupportClass;
use lfd_task::{RobotState, Task, TaskContext, angle_difference};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::world::{EpisodeResult, goal_context};

/// One point of the drawn path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReviewPoint {
    /// Step index (what annotation segments name).
    pub step_index: u64,
    /// Time since the episode start (s).
    pub time_s: f64,
    /// Position x (m), odometry frame.
    pub x_m: f64,
    /// Position y (m).
    pub y_m: f64,
    /// Heading (rad).
    pub theta_rad: f64,
    /// Support colour of the step (`None` for steps no policy predicted).
    pub support: Option<SupportClass>,
}

/// The outcome as the page shows it, from the drawn path's last point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VisibleOutcome {
    /// Distance from the final position to the goal (m).
    pub position_error_m: f64,
    /// Goal heading minus final heading, wrapped to (-pi, pi] (rad):
    /// positive means the robot should have turned further
    /// counter-clockwise.
    pub heading_error_rad: f64,
    /// The task's success test at the final point.
    pub success: bool,
    /// Length of the execution (s).
    pub duration_s: f64,
    /// Whether the robot was at rest over the last half second of the path.
    pub at_rest: bool,
}

/// The review page's view of one execution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReviewView {
    /// SHA-256 of the execution's log.
    pub log_sha256: String,
    /// Episode number within that log.
    pub episode_id: u64,
    /// Task name.
    pub task: String,
    /// The goal.
    pub goal: Goal,
    /// The drawn path, in step order.
    pub path: Vec<ReviewPoint>,
    /// The outcome.
    pub outcome: VisibleOutcome,
}

/// The robot counts as at rest when the drawn path moved less than this
/// over the last half second (m/s and rad/s).
const REST_SPEED_MPS: f64 = 0.03;
const REST_TURN_RADPS: f64 = 0.05;

impl ReviewView {
    /// The view of a path (from a log's steps, or a simulated episode).
    pub fn new(
        log_sha256: &str,
        episode_id: u64,
        task: &dyn Task,
        goal: Goal,
        path: Vec<ReviewPoint>,
    ) -> Result<Self, Error> {
        let last = *path.last().ok_or(Error::EmptyReview { episode_id })?;
        let ctx: TaskContext = goal_context(&goal);
        let state = RobotState::from_pose(last.x_m, last.y_m, last.theta_rad, 0.0, 0.0);
        let success = task
            .is_success(&state, &ctx)
            .map_err(|source| Error::Task {
                what: "judging the visible outcome",
                source,
            })?;
        let outcome = VisibleOutcome {
            position_error_m: (goal.x_m - last.x_m).hypot(goal.y_m - last.y_m),
            heading_error_rad: angle_difference(goal.theta_rad, last.theta_rad),
            success,
            duration_s: last.time_s - path[0].time_s,
            at_rest: at_rest(&path),
        };
        Ok(Self {
            log_sha256: log_sha256.to_owned(),
            episode_id,
            task: task.name().to_owned(),
            goal,
            path,
            outcome,
        })
    }

    /// The view of a simulated execution: its logged path and support
    /// colours. Needs the log (its hash names the execution).
    pub fn from_episode(result: &EpisodeResult, task: &dyn Task) -> Result<Self, Error> {
        let log = result.log.as_ref().ok_or(Error::NoLog {
            episode_id: result.episode_id,
        })?;
        Self::new(
            &log.sha256,
            u64::from(result.episode_id),
            task,
            result.goal,
            drawn_path(result),
        )
    }
}

/// The path the page draws of a simulated episode: its logged (odometry)
/// poses with each step's support colour.
pub fn drawn_path(result: &EpisodeResult) -> Vec<ReviewPoint> {
    result
        .steps
        .iter()
        .map(|s| ReviewPoint {
            step_index: s.step_index,
            time_s: s.time_s,
            x_m: s.odom_pose.x_m,
            y_m: s.odom_pose.y_m,
            theta_rad: s.odom_pose.theta_rad,
            support: s.prediction.as_ref().map(|p| p.support_class),
        })
        .collect()
}

fn at_rest(path: &[ReviewPoint]) -> bool {
    let Some(last) = path.last() else {
        return true;
    };
    let Some(first) = path.iter().rev().find(|p| last.time_s - p.time_s >= 0.5) else {
        return false;
    };
    let dt = last.time_s - first.time_s;
    let moved = (last.x_m - first.x_m).hypot(last.y_m - first.y_m);
    let turned = angle_difference(last.theta_rad, first.theta_rad).abs();
    moved / dt < REST_SPEED_MPS && turned / dt < REST_TURN_RADPS
}
