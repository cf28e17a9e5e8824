//! Driving the simplified racetrack with three range-finders (thesis 7.2,
//! lines 1784-1820; ALGORITHMS 10.5): the task of the Demonstration Weight
//! Learning study. The set-up choices are in ARCHITECTURE.md ("The
//! racetrack studies: set-up").
//!
//! The robot is the thesis's point robot on a track whose borders are moved
//! in by its radius ([`TRACK_INSET_M`], line 1426). Its range-finders look
//! forward, left and right; their readings arrive in
//! [`Sensors::ranges_m`](crate::Sensors::ranges_m) (left, centre, right) with
//! the side of the border the centre one sees in
//! [`Sensors::centre_sees_right_border`](crate::Sensors::centre_sees_right_border).
//! The track itself is the task context's ([`TaskContext::track`]): the
//! metrics and the finish line need it, the observation does not.

use std::sync::Arc;

use nalgebra::{Isometry2, Point2};

use crate::spec::{ActionDim, ActionSpec, CONTROL_PERIOD_S, ObservationSpec};
use crate::state::{RobotState, TaskContext, TaskMetrics, TraceStep};
use crate::{Error, Task, check_finite};

/// How far each border is moved towards the centreline: the thesis's robot
/// radius, m (line 1426; [`lfd_track::THESIS_ROBOT_RADIUS_M`]).
pub const TRACK_INSET_M: f64 = lfd_track::THESIS_ROBOT_RADIUS_M;
/// The range-finders' reach, m (a project choice: chapter 6's camera
/// range); a finder that sees no border within it reads this.
pub const RANGE_MAX_M: f64 = 5.0;
/// The range-finders' directions from the heading, rad: left, centre,
/// right (line 1790).
pub const RANGE_DIRECTIONS_RAD: [f64; 3] = [
    std::f64::consts::FRAC_PI_2,
    0.0,
    -std::f64::consts::FRAC_PI_2,
];
/// The right range is floored at this in the ratio `left / right`, m, so a
/// robot touching the right border still has a finite observation.
pub const RATIO_FLOOR_M: f64 = 1e-3;
/// Lowest target speed, m/s.
pub const V_MIN_MPS: f64 = 0.0;
/// Highest target speed, m/s (project choice: chapter 6's, line 1424).
pub const V_MAX_MPS: f64 = 3.0;
/// Largest change of speed in one 30 Hz step, m/s (line 1792).
pub const DV_MAX_PER_STEP_MPS: f64 = 0.6;
/// Largest heading change in one 30 Hz step, rad (line 1792).
pub const DTHETA_MAX_PER_STEP_RAD: f64 = 0.52;
/// The static step of an advice-operator on `v`, m/s: `standard_accel *
/// dt` (thesis line 833). The thesis's simplified racetrack robot has a
/// per-step bound but no standard acceleration, and line 837's footnote
/// then allows "another reasonable option": one speed key of the teleop
/// a demonstration is driven with (0.1 m/s, lfd-world's
/// `DemonstrationTeacherConfig` increments), the amount a person changes
/// the speed by in one action (project choice, 2026-12-25, before any
/// correction of this task ran).
pub const STATIC_DV_MPS: f64 = 0.1;
/// The static step of an advice-operator on `dtheta`, rad: one heading key
/// of the same teleop (0.2 rad/s) held for one 30 Hz step, 0.2 / 30 rad
/// (see [`STATIC_DV_MPS`]).
pub const STATIC_DTHETA_RAD: f64 = 0.2 * CONTROL_PERIOD_S;
/// A run has finished once its progress is within this of the track's
/// length, m.
pub const FINISH_TOLERANCE_M: f64 = 0.01;

/// The simplified racetrack task (module documentation).
///
/// Observation (5-D, thesis line 1794), in order: the left, centre and
/// right ranges (m); the ratio of the left range to the right one (the
/// right floored at [`RATIO_FLOOR_M`]); and which border the centre
/// range-finder sees, 0 the left, 1 the right, 0.5 neither within
/// [`RANGE_MAX_M`].
///
/// Action (2-D, line 1794): the target translational speed `v` (m/s) and
/// the heading change of one control step `dtheta` (rad); the robot is
/// commanded `v` and `omega = dtheta / dt`. Bounds per 30 Hz step (line
/// 1792): `|dv| <= 0.6 m/s`, `|dtheta| <= 0.52 rad`; the thesis bounds how
/// much the heading changes in a step, not how fast that change changes, so
/// `dtheta`'s `max_accel` is its full range per step. The standard
/// accelerations give advice-operators their static steps
/// ([`STATIC_DV_MPS`], [`STATIC_DTHETA_RAD`]).
///
/// Success (line 1788): the run reached the finish line on the track. The
/// metrics (line 1817) are the percent of the track completed and the mean
/// executed speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RacetrackRanges;

impl RacetrackRanges {
    /// Task name.
    pub const NAME: &'static str = "racetrack-ranges";
    /// Version of the observation function and action spec (2: the action
    /// dimensions' standard accelerations are one teleop key a step).
    pub const VERSION: u32 = 2;

    /// The task.
    pub fn new() -> Self {
        Self
    }

    /// The largest turn rate a heading change per step asks for, rad/s.
    pub fn omega_max_radps() -> f64 {
        DTHETA_MAX_PER_STEP_RAD / CONTROL_PERIOD_S
    }

    /// Where a state lies on the track: progress along the centreline (m)
    /// and whether it is within the inset borders. The states are in the
    /// context's odometry frame when it has one (a runtime's view).
    pub fn on_track(state_world: Point2<f64>, track: &lfd_track::Track) -> Option<(f64, bool)> {
        let q = track.project([state_world.x, state_world.y])?;
        let inside = q.lateral_m.abs() <= track.width_m() / 2.0 - TRACK_INSET_M;
        Some((q.progress_m, inside))
    }
}

fn track_of<'c>(
    task: &'static str,
    context: &'c TaskContext,
) -> Result<&'c Arc<lfd_track::Track>, Error> {
    context.track.as_ref().ok_or(Error::MissingContext {
        task,
        field: "track",
    })
}

fn in_track_frame(
    task: &'static str,
    context: &TaskContext,
    pose: &Isometry2<f64>,
) -> Result<Point2<f64>, Error> {
    let frame = context
        .world_from_odometry
        .unwrap_or_else(Isometry2::identity);
    let p = frame.transform_point(&Point2::from(pose.translation.vector));
    check_finite(task, "world_from_robot.x", p.x)?;
    check_finite(task, "world_from_robot.y", p.y)?;
    Ok(p)
}

/// A racetrack task's success: on the track and at its finish line.
fn track_success(
    task: &'static str,
    state: &RobotState,
    context: &TaskContext,
) -> Result<bool, Error> {
    let track = track_of(task, context)?;
    let p = in_track_frame(task, context, &state.world_from_robot)?;
    Ok(
        RacetrackRanges::on_track(p, track).is_some_and(|(progress_m, inside)| {
            inside && progress_m >= track.length_m() - FINISH_TOLERANCE_M
        }),
    )
}

/// A racetrack task's metrics (see [`RacetrackRanges`]'s `metrics`).
fn track_metrics(
    task: &'static str,
    trace: &[TraceStep],
    context: &TaskContext,
) -> Result<TaskMetrics, Error> {
    let track = track_of(task, context)?;
    let first = trace.first().ok_or(Error::EmptyTrace { task })?;
    let start_s = check_finite(task, "trace.time_s", first.time_s)?;
    let length_m = track.length_m();
    let mut furthest_m: f64 = 0.0;
    let mut speed_sum = 0.0;
    let mut read = 0usize;
    let mut end_s = start_s;
    let mut left_track = false;
    let mut finished = false;
    for step in trace {
        let t = check_finite(task, "trace.time_s", step.time_s)?;
        let v = check_finite(task, "trace.v_mps", step.v_mps)?;
        let p = in_track_frame(task, context, &step.world_from_robot)?;
        let Some((progress_m, inside)) = RacetrackRanges::on_track(p, track) else {
            continue;
        };
        read += 1;
        speed_sum += v;
        end_s = t;
        if !inside {
            left_track = true;
            break;
        }
        furthest_m = furthest_m.max(progress_m);
        if progress_m >= length_m - FINISH_TOLERANCE_M {
            finished = true;
            break;
        }
    }
    let mut m = TaskMetrics {
        success: finished,
        metrics: Vec::with_capacity(4),
    };
    // Reaching the finish line (within its tolerance) is all of it.
    let completion = if finished {
        100.0
    } else if length_m > 0.0 {
        100.0 * (furthest_m / length_m).min(1.0)
    } else {
        0.0
    };
    m.push("completion_percent", completion);
    m.push(
        "mean_speed_mps",
        if read == 0 {
            0.0
        } else {
            speed_sum / read as f64
        },
    );
    m.push("execution_time_s", end_s - start_s);
    m.push("left_track", f64::from(u8::from(left_track)));
    Ok(m)
}

/// The target speed, the same in the action and the command: `[0, 3] m/s`,
/// changing by at most 0.6 m/s a step.
fn v_dim() -> ActionDim {
    ActionDim {
        name: "v".into(),
        unit: "m/s".into(),
        min: V_MIN_MPS,
        max: V_MAX_MPS,
        standard_accel: STATIC_DV_MPS / CONTROL_PERIOD_S,
        max_accel: DV_MAX_PER_STEP_MPS / CONTROL_PERIOD_S,
    }
}

impl Task for RacetrackRanges {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn version(&self) -> u32 {
        Self::VERSION
    }

    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec::from_pairs(&[
            ("range_left", "m"),
            ("range_centre", "m"),
            ("range_right", "m"),
            ("range_ratio_left_right", "1"),
            ("centre_sees_right_border", "1"),
        ])
    }

    fn obs_dim(&self) -> usize {
        5
    }

    fn action_spec(&self) -> ActionSpec {
        ActionSpec {
            dims: vec![
                v_dim(),
                ActionDim {
                    name: "dtheta".into(),
                    unit: "rad".into(),
                    min: -DTHETA_MAX_PER_STEP_RAD,
                    max: DTHETA_MAX_PER_STEP_RAD,
                    standard_accel: STATIC_DTHETA_RAD / CONTROL_PERIOD_S,
                    max_accel: 2.0 * DTHETA_MAX_PER_STEP_RAD / CONTROL_PERIOD_S,
                },
            ],
            control_period_s: CONTROL_PERIOD_S,
        }
    }

    /// The commanded speeds: `v in [0, 3] m/s` changing by at most 0.6 m/s
    /// a step, `omega` up to 0.52 rad per step (15.6 rad/s), free to change
    /// from one limit to the other in a step.
    fn command_spec(&self) -> ActionSpec {
        let omega = Self::omega_max_radps();
        ActionSpec {
            dims: vec![
                v_dim(),
                ActionDim {
                    name: "omega".into(),
                    unit: "rad/s".into(),
                    min: -omega,
                    max: omega,
                    standard_accel: omega / CONTROL_PERIOD_S,
                    max_accel: 2.0 * omega / CONTROL_PERIOD_S,
                },
            ],
            control_period_s: CONTROL_PERIOD_S,
        }
    }

    /// `v` as it is, the heading change spread over the step.
    fn commanded_speeds(&self, action: &[f64], _commanded: (f64, f64)) -> Option<(f64, f64)> {
        match action {
            [v, dtheta] => Some((*v, dtheta / CONTROL_PERIOD_S)),
            _ => None,
        }
    }

    /// A recorded command's action: its speed, and its turn rate times the
    /// step.
    fn action_from_commands(&self, command: [f64; 2], _previous: [f64; 2]) -> Option<[f64; 2]> {
        Some([command[0], command[1] * CONTROL_PERIOD_S])
    }

    fn observation(&self, state: &RobotState, _context: &TaskContext) -> Result<Vec<f64>, Error> {
        let [left, centre, right] = <[f64; 3]>::try_from(state.sensors.ranges_m.as_slice())
            .map_err(|_| Error::MissingContext {
                task: Self::NAME,
                field: "sensors.ranges_m (left, centre, right)",
            })?;
        let left = check_finite(Self::NAME, "sensors.ranges_m[0]", left)?;
        let centre = check_finite(Self::NAME, "sensors.ranges_m[1]", centre)?;
        let right = check_finite(Self::NAME, "sensors.ranges_m[2]", right)?;
        let flag = match state.sensors.centre_sees_right_border {
            Some(true) => 1.0,
            Some(false) => 0.0,
            None => 0.5,
        };
        Ok(vec![
            left,
            centre,
            right,
            left / right.max(RATIO_FLOOR_M),
            flag,
        ])
    }

    /// On the track and at its finish line.
    fn is_success(&self, state: &RobotState, context: &TaskContext) -> Result<bool, Error> {
        track_success(Self::NAME, state, context)
    }

    /// Metrics of an execution, read up to its first step off the track or
    /// at the finish line. In order: `completion_percent` (the furthest
    /// progress on the track over its length; 100 at the finish line),
    /// `mean_speed_mps` (mean of the measured translational speed over the
    /// steps read), `execution_time_s` (first to last step read),
    /// `left_track` (1 if the run ended off the track). Success is reaching
    /// the finish line.
    fn metrics(&self, trace: &[TraceStep], context: &TaskContext) -> Result<TaskMetrics, Error> {
        track_metrics(Self::NAME, trace, context)
    }
}

/// How many camera images of border points the track model fits: this one
/// and the 4 before it, at 30 Hz (1/6 s; ARCHITECTURE set-up, "the current
/// and recent-past timesteps", thesis line 1450).
pub const CAMERA_HISTORY_STEPS: usize = 5;
/// Ridge on the cubic fit's normal equations, so that too few or clustered
/// border points still give a fit (the missing coefficients go to 0).
pub const CUBIC_RIDGE: f64 = 1e-6;
/// Chapter 6's robot (line 1424): `v in [0, 3] m/s`, `|omega| <= 5 rad/s`,
/// accelerations 10 m/s^2 and 10 rad/s^2.
pub const CAMERA_V_MAX_MPS: f64 = 3.0;
/// See [`CAMERA_V_MAX_MPS`].
pub const CAMERA_OMEGA_MAX_RADPS: f64 = 5.0;
/// See [`CAMERA_V_MAX_MPS`].
pub const CAMERA_ACCEL: f64 = 10.0;

/// The chapter 6 racetrack task with a forward camera (thesis 6.2.1.1,
/// lines 1420-1450): the task of the policy scaffolding study.
///
/// Observation (6-D, line 1450), in order: the current translational and
/// rotational speed (m/s, rad/s), then the coefficients `c0..c3` of the
/// least-squares cubic `y = c0 + c1 x + c2 x^2 + c3 x^3` (robot frame, x
/// forward, y left) through the border points of the camera's image at
/// this step and the [`CAMERA_HISTORY_STEPS`]` - 1` before it
/// ([`fit_border_cubic`]), as the camera sends it
/// ([`crate::Sensors::border_cubic`]; a state without one is an error).
/// Action: target `(v, omega)` within line 1424's limits. Success and
/// metrics as [`RacetrackRanges`]'s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RacetrackCamera;

impl RacetrackCamera {
    /// Task name.
    pub const NAME: &'static str = "racetrack-camera";
    /// Version of the observation function and action spec.
    pub const VERSION: u32 = 1;

    /// The task.
    pub fn new() -> Self {
        Self
    }
}

/// The least-squares cubic `[c0, c1, c2, c3]` through `points` (`x`, `y`),
/// with [`CUBIC_RIDGE`] added to the normal equations' diagonal; zeros for
/// no points. Non-finite points are errors of `task`.
pub fn fit_cubic(task: &'static str, points: &[Point2<f64>]) -> Result<[f64; 4], Error> {
    let mut a = nalgebra::Matrix4::<f64>::zeros();
    let mut b = nalgebra::Vector4::<f64>::zeros();
    for p in points {
        check_finite(task, "sensors.border_points_robot.x", p.x)?;
        check_finite(task, "sensors.border_points_robot.y", p.y)?;
        let row = nalgebra::Vector4::new(1.0, p.x, p.x * p.x, p.x * p.x * p.x);
        a += row * row.transpose();
        b += row * p.y;
    }
    for k in 0..4 {
        a[(k, k)] += CUBIC_RIDGE;
    }
    let c = a
        .cholesky()
        .map(|ch| ch.solve(&b))
        .unwrap_or_else(nalgebra::Vector4::zeros);
    Ok([c[0], c[1], c[2], c[3]])
}

/// The camera's track model: the least-squares cubic ([`fit_cubic`]) in the
/// frame of `world_from_robot_now` through the border points of `images`,
/// each image its robot pose (world frame) and the points it saw in that
/// pose's frame, carried into the present frame by the poses.
pub fn fit_border_cubic<'a>(
    task: &'static str,
    world_from_robot_now: &nalgebra::Isometry2<f64>,
    images: impl IntoIterator<Item = (&'a nalgebra::Isometry2<f64>, &'a [Point2<f64>])>,
    scratch: &mut Vec<Point2<f64>>,
) -> Result<[f64; 4], Error> {
    scratch.clear();
    let now_from_world = world_from_robot_now.inverse();
    for (world_from_then, points) in images {
        let now_from_then = now_from_world * world_from_then;
        scratch.extend(points.iter().map(|p| now_from_then.transform_point(p)));
    }
    fit_cubic(task, scratch)
}

impl Task for RacetrackCamera {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn version(&self) -> u32 {
        Self::VERSION
    }

    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec::from_pairs(&[
            ("v", "m/s"),
            ("omega", "rad/s"),
            ("border_cubic_c0", "m"),
            ("border_cubic_c1", "1"),
            ("border_cubic_c2", "1/m"),
            ("border_cubic_c3", "1/m^2"),
        ])
    }

    fn obs_dim(&self) -> usize {
        6
    }

    fn action_spec(&self) -> ActionSpec {
        let dim = |name: &str, unit: &str, min: f64, max: f64| ActionDim {
            name: name.into(),
            unit: unit.into(),
            min,
            max,
            standard_accel: CAMERA_ACCEL / 2.0,
            max_accel: CAMERA_ACCEL,
        };
        ActionSpec {
            dims: vec![
                dim("v", "m/s", 0.0, CAMERA_V_MAX_MPS),
                dim(
                    "omega",
                    "rad/s",
                    -CAMERA_OMEGA_MAX_RADPS,
                    CAMERA_OMEGA_MAX_RADPS,
                ),
            ],
            control_period_s: CONTROL_PERIOD_S,
        }
    }

    fn observation(&self, state: &RobotState, _context: &TaskContext) -> Result<Vec<f64>, Error> {
        let v = check_finite(Self::NAME, "v_mps", state.v_mps)?;
        let omega = check_finite(Self::NAME, "omega_radps", state.omega_radps)?;
        let c = state.sensors.border_cubic.ok_or(Error::MissingContext {
            task: Self::NAME,
            field: "sensors.border_cubic (the camera's track model)",
        })?;
        for x in c {
            check_finite(Self::NAME, "sensors.border_cubic", x)?;
        }
        Ok(vec![v, omega, c[0], c[1], c[2], c[3]])
    }

    fn is_success(&self, state: &RobotState, context: &TaskContext) -> Result<bool, Error> {
        track_success(Self::NAME, state, context)
    }

    fn metrics(&self, trace: &[TraceStep], context: &TaskContext) -> Result<TaskMetrics, Error> {
        track_metrics(Self::NAME, trace, context)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// A straight open track 10 m long along +x, 1.5 m wide.
    fn straight() -> Arc<lfd_track::Track> {
        Arc::new(
            lfd_track::Track::new(
                "t",
                "straight",
                "",
                false,
                1.5,
                vec![[0.0, 0.0], [10.0, 0.0]],
            )
            .expect("track"),
        )
    }

    fn state(x: f64, y: f64, ranges: [f64; 3], right: Option<bool>) -> RobotState {
        let mut s = RobotState::from_pose(x, y, 0.0, 0.5, 0.0);
        s.sensors.ranges_m = ranges.to_vec();
        s.sensors.centre_sees_right_border = right;
        s
    }

    #[test]
    fn the_observation_is_the_ranges_their_ratio_and_the_centre_flag() {
        let t = RacetrackRanges::new();
        let c = TaskContext::none();
        let z = t
            .observation(&state(0.0, 0.0, [0.3, 5.0, 0.6], None), &c)
            .expect("z");
        assert_eq!(z, vec![0.3, 5.0, 0.6, 0.5, 0.5]);
        let z = t
            .observation(&state(0.0, 0.0, [0.2, 1.0, 0.0], Some(true)), &c)
            .expect("z");
        assert_eq!(z[3], 0.2 / RATIO_FLOOR_M);
        assert_eq!(z[4], 1.0);
        assert_eq!(z.len(), t.obs_dim());
        assert_eq!(t.observation_spec().dims.len(), t.obs_dim());
        // Missing or non-finite ranges are errors, not guesses.
        let mut s = state(0.0, 0.0, [0.2, 1.0, 0.4], Some(false));
        s.sensors.ranges_m.pop();
        assert!(t.observation(&s, &c).is_err());
        let s = state(0.0, 0.0, [0.2, f64::NAN, 0.4], Some(false));
        assert!(t.observation(&s, &c).is_err());
    }

    #[test]
    fn actions_are_a_speed_and_a_heading_change_per_step() {
        let t = RacetrackRanges::new();
        let (v, omega) = t
            .commanded_speeds(&[1.0, 0.52], (0.0, 0.0))
            .expect("speeds");
        assert_eq!(v, 1.0);
        assert!((omega - 15.6).abs() < 1e-9, "{omega}");
        let a = t
            .action_from_commands([v, omega], [0.0, 0.0])
            .expect("action");
        assert!((a[0] - 1.0).abs() < 1e-12 && (a[1] - 0.52).abs() < 1e-12);
        let spec = t.command_spec();
        assert_eq!(spec.index_of("v"), Some(0));
        assert_eq!(spec.index_of("omega"), Some(1));
        // 0.6 m/s per 30 Hz step.
        assert!((spec.dims[0].max_accel * CONTROL_PERIOD_S - 0.6).abs() < 1e-12);
        // Operators step by one teleop key: 0.1 m/s, 0.2 rad/s for a step.
        let spec = t.action_spec();
        assert!((spec.dims[0].standard_accel * CONTROL_PERIOD_S - 0.1).abs() < 1e-12);
        assert!((spec.dims[1].standard_accel * CONTROL_PERIOD_S - 0.2 / 30.0).abs() < 1e-12);
        assert!(spec.validate().is_ok());
    }

    #[test]
    fn metrics_read_the_track_up_to_the_finish_or_the_first_step_off_it() {
        let t = RacetrackRanges::new();
        let c = TaskContext::track(straight());
        let step = |time_s: f64, x: f64, y: f64| TraceStep {
            time_s,
            world_from_robot: Isometry2::new(Vector2::new(x, y), 0.0),
            v_mps: 1.0,
            omega_radps: 0.0,
        };
        // Finishes: 100 %.
        let run: Vec<TraceStep> = (0..=20)
            .map(|k| step(f64::from(k) * 0.5, f64::from(k) * 0.5, 0.0))
            .collect();
        let m = t.metrics(&run, &c).expect("metrics");
        assert!(m.success);
        assert_eq!(m.get("completion_percent"), Some(100.0));
        assert_eq!(m.get("execution_time_s"), Some(10.0));
        assert_eq!(m.get("left_track"), Some(0.0));
        // Leaves the inset track (0.45 m from the centreline) at x = 4 m:
        // 40 % completed; what follows does not count.
        let run = vec![
            step(0.0, 0.0, 0.0),
            step(1.0, 4.0, 0.4),
            step(2.0, 5.0, 0.5),
            step(3.0, 9.0, 0.0),
        ];
        let m = t.metrics(&run, &c).expect("metrics");
        assert!(!m.success);
        assert_eq!(m.get("completion_percent"), Some(40.0));
        assert_eq!(m.get("left_track"), Some(1.0));
        assert_eq!(m.get("execution_time_s"), Some(2.0));
        // In an odometry frame: the same run started at x = 2 m.
        let c2 = TaskContext::track(straight()).with_odometry_origin(2.0, 0.0, 0.0);
        let run = vec![step(0.0, 0.0, 0.0), step(1.0, 2.0, 0.0)];
        let m = t.metrics(&run, &c2).expect("metrics");
        assert_eq!(m.get("completion_percent"), Some(40.0));
        // The finish line, on the track, is success.
        assert!(
            t.is_success(&RobotState::from_pose(10.0, 0.2, 0.0, 0.0, 0.0), &c)
                .expect("checks")
        );
        assert!(
            !t.is_success(&RobotState::from_pose(9.0, 0.0, 0.0, 0.0, 0.0), &c)
                .expect("checks")
        );
        // Without a track there is nothing to score against.
        assert!(t.metrics(&run, &TaskContext::none()).is_err());
    }

    #[test]
    fn the_camera_model_fits_a_cubic_through_now_and_the_recent_past() {
        const T: &str = RacetrackCamera::NAME;
        let mut scratch = Vec::new();
        // Points on y = 0.5 + 0.1 x - 0.02 x^2 + 0.003 x^3, seen now.
        let cubic = |x: f64| 0.5 + 0.1 * x - 0.02 * x * x + 0.003 * x * x * x;
        let now = nalgebra::Isometry2::new(nalgebra::Vector2::new(1.0, 2.0), 0.3);
        let seen: Vec<Point2<f64>> = (0..20)
            .map(|k| {
                let x = 0.25 * f64::from(k);
                Point2::new(x, cubic(x))
            })
            .collect();
        let c = fit_border_cubic(T, &now, [(&now, seen.as_slice())], &mut scratch).expect("fit");
        for (got, want) in c.iter().zip([0.5, 0.1, -0.02, 0.003]) {
            assert!((got - want).abs() < 1e-4, "{c:?}");
        }
        // The same line seen one image earlier from a pose 0.1 m behind
        // (and nothing now) fits the line moved back by 0.1 m along x.
        let now = nalgebra::Isometry2::new(nalgebra::Vector2::new(1.1, 0.0), 0.0);
        let before = nalgebra::Isometry2::new(nalgebra::Vector2::new(1.0, 0.0), 0.0);
        let line: Vec<Point2<f64>> = (0..20)
            .map(|k| {
                let x = 0.25 * f64::from(k);
                Point2::new(x, 0.5 + 0.1 * x)
            })
            .collect();
        let images = [(&now, &[][..]), (&before, line.as_slice())];
        let c = fit_border_cubic(T, &now, images, &mut scratch).expect("fit");
        // y = 0.5 + 0.1 (x + 0.1) = 0.51 + 0.1 x.
        assert!(
            (c[0] - 0.51).abs() < 1e-4 && (c[1] - 0.1).abs() < 1e-4,
            "{c:?}"
        );
        assert!(c[2].abs() < 1e-4 && c[3].abs() < 1e-4, "{c:?}");
        // Nothing seen: a flat zero fit, not an error; a NaN point is one.
        let c = fit_border_cubic(T, &now, [(&now, &[][..])], &mut scratch).expect("fit");
        assert_eq!(c, [0.0; 4]);
        let bad = [Point2::new(f64::NAN, 0.0)];
        assert!(fit_border_cubic(T, &now, [(&now, &bad[..])], &mut scratch).is_err());
    }

    #[test]
    fn the_camera_observation_is_the_speeds_and_the_cameras_cubic() {
        let t = RacetrackCamera::new();
        let c = TaskContext::none();
        let mut s = RobotState::from_pose(1.0, 2.0, 0.3, 0.8, -0.2);
        // No camera reading yet: an error naming the field.
        let err = t.observation(&s, &c).expect_err("no cubic").to_string();
        assert!(err.contains("border_cubic"), "{err}");
        s.see_border_cubic([0.5, 0.1, -0.02, 0.003]);
        let z = t.observation(&s, &c).expect("z");
        assert_eq!(z.len(), t.obs_dim());
        assert_eq!(z, vec![0.8, -0.2, 0.5, 0.1, -0.02, 0.003]);
        s.see_border_cubic([f64::NAN, 0.0, 0.0, 0.0]);
        assert!(t.observation(&s, &c).is_err());
    }

    #[test]
    fn the_camera_tasks_actions_are_the_speeds_within_chapter_6s_limits() {
        let spec = RacetrackCamera::new().action_spec();
        assert_eq!(spec.index_of("v"), Some(0));
        assert_eq!(spec.index_of("omega"), Some(1));
        assert_eq!((spec.dims[0].max, spec.dims[1].max), (3.0, 5.0));
        assert_eq!(spec.dims[0].max_accel, 10.0);
        assert_eq!(RacetrackCamera::new().command_spec(), spec);
    }
}
