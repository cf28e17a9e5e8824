//! What a task is computed from: robot state, sensors, context, traces.

use nalgebra::{Isometry2, Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::ball::kinematics::Ball;
use crate::path::Trajectory;

/// The robot as the observation function sees it at one control step.
///
/// `v_mps` and `omega_radps` are the robot's *current* velocities as measured
/// (from the status cycle, or the simulated plant), not the last command: the
/// dataset converter, the runtime and the simulator all fill them the same
/// way, which is what keeps the current-action augmentation consistent.
///
/// The struct is `#[non_exhaustive]`: build it with [`RobotState::new`] and
/// set optional fields afterwards, so that new sensors can be added without
/// changing callers.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct RobotState {
    /// Pose of the robot frame in the world frame.
    pub world_from_robot: Isometry2<f64>,
    /// Translational speed, m/s, forward positive.
    pub v_mps: f64,
    /// Rotational speed, rad/s, counter-clockwise positive.
    pub omega_radps: f64,
    /// The state one control step earlier, for tasks that observe changes
    /// since the last step (ball interception) or a recent past (racetrack).
    /// Callers keep as many levels as the task needs; tasks of this version
    /// need none.
    pub previous: Option<Box<RobotState>>,
    /// Simulated or real sensor readings beyond odometry.
    pub sensors: Sensors,
}

impl RobotState {
    /// A state with no history and no extra sensors.
    pub fn new(world_from_robot: Isometry2<f64>, v_mps: f64, omega_radps: f64) -> Self {
        Self {
            world_from_robot,
            v_mps,
            omega_radps,
            previous: None,
            sensors: Sensors::default(),
        }
    }

    /// A state from a planar pose `(x_m, y_m, theta_rad)` in the world frame.
    pub fn from_pose(x_m: f64, y_m: f64, theta_rad: f64, v_mps: f64, omega_radps: f64) -> Self {
        Self::new(
            Isometry2::new(Vector2::new(x_m, y_m), theta_rad),
            v_mps,
            omega_radps,
        )
    }

    /// Records a ball seen at `robot_frame_m` (`[x, y]`, m, in this
    /// state's robot frame) as [`Sensors::ball_world`]: what the control
    /// core, a world's recorder and the dataset converter do with a ball
    /// sensor's reading.
    pub fn see_ball_from_robot(&mut self, robot_frame_m: [f64; 2]) {
        let [x, y] = robot_frame_m;
        self.sensors.ball_world = Some(self.world_from_robot.transform_point(&Point2::new(x, y)));
    }

    /// Records a range-finder reading (left, centre, right, m, and the side
    /// of the border the centre one sees) as [`Sensors::ranges_m`] and
    /// [`Sensors::centre_sees_right_border`]: what the control core, a
    /// world's recorder and the dataset converter do with one.
    pub fn see_ranges(&mut self, ranges_m: [f64; 3], centre_sees_right_border: Option<bool>) {
        self.sensors.ranges_m = ranges_m.to_vec();
        self.sensors.centre_sees_right_border = centre_sees_right_border;
    }

    /// Records a camera's border cubic as [`Sensors::border_cubic`]: what
    /// the control core, a world's recorder and the dataset converter do
    /// with one.
    pub fn see_border_cubic(&mut self, cubic: [f64; 4]) {
        self.sensors.border_cubic = Some(cubic);
    }

    /// Position in the world frame, m.
    pub fn position_world(&self) -> Point2<f64> {
        Point2::from(self.world_from_robot.translation.vector)
    }

    /// Heading in the world frame, rad, in (-pi, pi].
    pub fn heading_rad(&self) -> f64 {
        self.world_from_robot.rotation.angle()
    }
}

/// Sensor readings beyond odometry. Empty by default; `#[non_exhaustive]` so
/// that sensors can be added (camera border points, range finders) without
/// changing callers that do not use them.
#[derive(Debug, Clone, PartialEq, Default)]
#[non_exhaustive]
pub struct Sensors {
    /// Ball position in the world frame, m (ball interception).
    pub ball_world: Option<Point2<f64>>,
    /// The forward camera's track model (chapter 6 racetrack): the cubic
    /// `[c0, c1, c2, c3]` of `y = c0 + c1 x + c2 x^2 + c3 x^3` in the robot
    /// frame (m) through the border points of its recent images
    /// (`crate::racetrack::fit_border_cubic`).
    pub border_cubic: Option<[f64; 4]>,
    /// Range-finder readings, m, in the order the task documents
    /// (simplified racetrack: left, centre, right).
    pub ranges_m: Vec<f64>,
    /// Simplified racetrack: whether the centre range-finder sees the right
    /// border (`Some(true)`), the left one (`Some(false)`) or none within
    /// its reach (`None`).
    pub centre_sees_right_border: Option<bool>,
}

/// What the task is about in this episode: goal, reference path, track.
/// `#[non_exhaustive]`: build it with the constructors.
#[derive(Debug, Clone, PartialEq, Default)]
#[non_exhaustive]
pub struct TaskContext {
    /// Goal pose in the world frame (positioning).
    pub world_from_goal: Option<Isometry2<f64>>,
    /// Reference path in the world frame (trajectory following).
    pub trajectory: Option<Trajectory>,
    /// The ball at the first step of the execution (ball interception): its
    /// metrics replay the ball's motion from it, since a trace step holds
    /// only the robot.
    pub ball: Option<Ball>,
    /// Where the states' frame lies in the task's world frame, when they are
    /// not in it: a runtime's odometry starts at the robot's start pose, so
    /// ball interception's field bounds (thesis line 644) are checked
    /// through this (the robot's start pose on the field). `None`: the
    /// states are in the world frame.
    pub world_from_odometry: Option<Isometry2<f64>>,
    /// The track driven (racetracks), shared: a context is cloned per
    /// episode, the track's points are not.
    pub track: Option<std::sync::Arc<lfd_track::Track>>,
}

impl TaskContext {
    /// No context (tasks whose observation needs none).
    pub fn none() -> Self {
        Self::default()
    }

    /// A positioning goal.
    pub fn goal(world_from_goal: Isometry2<f64>) -> Self {
        Self {
            world_from_goal: Some(world_from_goal),
            ..Self::default()
        }
    }

    /// A positioning goal from `(x_m, y_m, theta_rad)` in the world frame.
    pub fn goal_pose(x_m: f64, y_m: f64, theta_rad: f64) -> Self {
        Self::goal(Isometry2::new(Vector2::new(x_m, y_m), theta_rad))
    }

    /// A reference trajectory.
    pub fn trajectory(trajectory: Trajectory) -> Self {
        Self {
            trajectory: Some(trajectory),
            ..Self::default()
        }
    }

    /// The track of a racetrack episode.
    pub fn track(track: std::sync::Arc<lfd_track::Track>) -> Self {
        Self {
            track: Some(track),
            ..Self::default()
        }
    }

    /// The ball at the first step of a ball-interception execution.
    pub fn ball(ball: Ball) -> Self {
        Self {
            ball: Some(ball),
            ..Self::default()
        }
    }

    /// The same context for states in a frame that lies at
    /// `world_from_odometry` in the world frame.
    pub fn with_world_from_odometry(mut self, world_from_odometry: Isometry2<f64>) -> Self {
        self.world_from_odometry = Some(world_from_odometry);
        self
    }

    /// [`Self::with_world_from_odometry`] from the odometry origin's pose
    /// `(x_m, y_m, theta_rad)` in the world frame.
    pub fn with_odometry_origin(self, x_m: f64, y_m: f64, theta_rad: f64) -> Self {
        self.with_world_from_odometry(Isometry2::new(Vector2::new(x_m, y_m), theta_rad))
    }
}

/// One step of an executed trace, as metrics need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceStep {
    /// Time since the episode started, s.
    pub time_s: f64,
    /// Pose of the robot in the world frame.
    pub world_from_robot: Isometry2<f64>,
    /// Translational speed, m/s.
    pub v_mps: f64,
    /// Rotational speed, rad/s.
    pub omega_radps: f64,
}

impl TraceStep {
    /// A step at `time_s` with the robot at `pose` = `[x_m, y_m, theta_rad]`.
    pub fn from_pose(time_s: f64, pose: [f64; 3], v_mps: f64, omega_radps: f64) -> Self {
        Self {
            time_s,
            world_from_robot: Isometry2::new(Vector2::new(pose[0], pose[1]), pose[2]),
            v_mps,
            omega_radps,
        }
    }
}

/// One named metric value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metric {
    /// Name (`position_error_m`).
    pub name: String,
    /// Value in the unit the name carries.
    pub value: f64,
}

/// The outcome of one execution by the task's own criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskMetrics {
    /// Whether the task's success criterion held at the end.
    pub success: bool,
    /// Metrics in a fixed, documented order.
    pub metrics: Vec<Metric>,
}

impl TaskMetrics {
    /// The value of the metric with this name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.metrics
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.value)
    }

    pub(crate) fn push(&mut self, name: &str, value: f64) {
        self.metrics.push(Metric {
            name: name.to_owned(),
            value,
        });
    }
}
