//! Trajectory following (thesis 5.2.1.1, ALGORITHMS 10.2): follow a path.
//!
//! The study's figures are pure functions of a trace, here, so that the
//! world, the dataset converter and `lfd eval` compute them the same way:
//! execution time ([`TrajectoryFollowing::execution_time_s`]), precision
//! ([`TrajectoryFollowing::precision_m2`]) and point turns
//! ([`TrajectoryFollowing::point_turns`]).

use nalgebra::Point2;

use crate::angle::wrap_angle;
use crate::path::Trajectory;
use crate::spec::{ActionSpec, ObservationSpec, differential_drive_action_spec};
use crate::state::{RobotState, TaskContext, TaskMetrics, TraceStep};
use crate::{Error, Task, check_finite};

/// The end of the path is reached within this distance of its last point, m
/// (success, and the end of a simulated execution). A project choice: the
/// thesis scores this task by time and precision only (lines 1065, 1098)
/// and says nothing of how a run ended. 0.3 m puts the end mark under the
/// robot: about half the RMP 200's 0.54 m track width.
pub const TRAJECTORY_END_TOLERANCE_M: f64 = 0.3;

/// The trajectory following task.
///
/// Observation (3-D): the odometry pose `(x, y, theta)` in the world frame
/// (m, m, rad; theta wrapped to (-pi, pi]). The context's trajectory is used
/// only by the metrics. Action: `(v, omega)`, as for positioning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrajectoryFollowing;

impl TrajectoryFollowing {
    /// Task name.
    pub const NAME: &'static str = "trajectory-following";
    /// Version of the observation function and action spec.
    pub const VERSION: u32 = 1;

    /// The task.
    pub fn new() -> Self {
        Self
    }

    /// A step turns on the spot when its measured speed is below this, m/s
    /// ...
    pub const POINT_TURN_MAX_SPEED_MPS: f64 = 0.05;
    /// ... and its measured turn rate above this, rad/s.
    pub const POINT_TURN_MIN_TURN_RADPS: f64 = 0.1;
    /// A point turn is a run of at least this many consecutive steps that
    /// turn on the spot (1/3 s at 30 Hz). The thesis names point turns
    /// ("point turns were executed at the two points of greatest
    /// curvature", line 1114; "turning on spot", line 1148; removing "pauses
    /// and point turns" was the goal of feedback, line 1130) but gives no
    /// threshold. The run length is a choice: long enough that the few
    /// steps of a robot starting to drive off while it already turns, or of
    /// a stop while still turning, do not count, short enough that a turn
    /// of a few tens of degrees at the teacher's rates does.
    pub const POINT_TURN_MIN_STEPS: usize = 10;
    /// Up to this many steps that do not turn on the spot inside a run do
    /// not end it (1/15 s at 30 Hz): the measured yaw rate is noisy (the
    /// RMP's 0x402 rate, and the simulator's noise on it), and one reading
    /// below the turn threshold in the middle of a turn does not make two
    /// turns of it.
    pub const POINT_TURN_MAX_GAP_STEPS: usize = 2;

    /// Precision as the study defines it: "the mean-squared Euclidean
    /// distance to this path" (thesis line 1065), m^2, over every step of
    /// the trace (pass the true pose for what a person measuring the floor
    /// would find).
    pub fn precision_m2(trajectory: &Trajectory, trace: &[TraceStep]) -> Result<f64, Error> {
        if trace.is_empty() {
            return Err(Error::EmptyTrace { task: Self::NAME });
        }
        let mut sum_sq = 0.0;
        for step in trace {
            let p = Point2::from(step.world_from_robot.translation.vector);
            check_finite(Self::NAME, "world_from_robot.x", p.x)?;
            check_finite(Self::NAME, "world_from_robot.y", p.y)?;
            let d = trajectory.distance_to(&p);
            sum_sq += d * d;
        }
        check_finite(Self::NAME, "precision_m2", sum_sq / trace.len() as f64)
    }

    /// Execution time (thesis Table 5.2, "efficiency is defined as faster
    /// execution time", line 1065): from the first to the last step, s.
    pub fn execution_time_s(trace: &[TraceStep]) -> Result<f64, Error> {
        match (trace.first(), trace.last()) {
            (Some(f), Some(l)) => check_finite(Self::NAME, "execution_time_s", l.time_s - f.time_s),
            _ => Err(Error::EmptyTrace { task: Self::NAME }),
        }
    }

    /// Whether one step turns on the spot: `|v| <`
    /// [`Self::POINT_TURN_MAX_SPEED_MPS`] and `|omega| >`
    /// [`Self::POINT_TURN_MIN_TURN_RADPS`] (measured speeds). A non-finite
    /// speed does not.
    pub fn turns_on_the_spot(step: &TraceStep) -> bool {
        step.v_mps.abs() < Self::POINT_TURN_MAX_SPEED_MPS
            && step.omega_radps.abs() > Self::POINT_TURN_MIN_TURN_RADPS
    }

    /// The point turns of a trace: maximal runs of steps that turn on the
    /// spot ([`Self::turns_on_the_spot`]), at least
    /// [`Self::POINT_TURN_MIN_STEPS`] long from their first to their last
    /// such step, as step index ranges `start..end` into `trace`. Gaps of at
    /// most [`Self::POINT_TURN_MAX_GAP_STEPS`] steps inside a run do not
    /// break it.
    pub fn point_turn_spans(trace: &[TraceStep]) -> Vec<std::ops::Range<usize>> {
        let mut spans = Vec::new();
        // (first, last) on-the-spot step of the current run.
        let mut run: Option<(usize, usize)> = None;
        let close = |first: usize, last: usize, spans: &mut Vec<std::ops::Range<usize>>| {
            if last + 1 - first >= Self::POINT_TURN_MIN_STEPS {
                spans.push(first..last + 1);
            }
        };
        for (i, step) in trace.iter().enumerate() {
            if !Self::turns_on_the_spot(step) {
                continue;
            }
            run = match run {
                Some((first, last)) if i - last - 1 <= Self::POINT_TURN_MAX_GAP_STEPS => {
                    Some((first, i))
                }
                Some((first, last)) => {
                    close(first, last, &mut spans);
                    Some((i, i))
                }
                None => Some((i, i)),
            };
        }
        if let Some((first, last)) = run {
            close(first, last, &mut spans);
        }
        spans
    }

    /// The number of point turns of a trace ([`Self::point_turn_spans`]).
    pub fn point_turns(trace: &[TraceStep]) -> usize {
        Self::point_turn_spans(trace).len()
    }

    /// Where the path ends: the trajectory's last point, or, in a context
    /// with a goal and no trajectory, the goal's position (a log records the
    /// path's end as its goal, so a replay or a conversion that has only
    /// the goal judges the end the same way).
    fn end_point(&self, context: &TaskContext) -> Result<Point2<f64>, Error> {
        match (&context.trajectory, &context.world_from_goal) {
            (Some(t), _) => Ok(t.end()),
            (None, Some(g)) => Ok(Point2::from(g.translation.vector)),
            (None, None) => Err(Error::MissingContext {
                task: Self::NAME,
                field: "trajectory",
            }),
        }
    }

    fn trajectory<'c>(&self, context: &'c TaskContext) -> Result<&'c Trajectory, Error> {
        context.trajectory.as_ref().ok_or(Error::MissingContext {
            task: Self::NAME,
            field: "trajectory",
        })
    }
}

impl Task for TrajectoryFollowing {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn version(&self) -> u32 {
        Self::VERSION
    }

    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec::from_pairs(&[("x", "m"), ("y", "m"), ("theta", "rad")])
    }

    fn obs_dim(&self) -> usize {
        3
    }

    fn action_spec(&self) -> ActionSpec {
        differential_drive_action_spec()
    }

    fn observation(&self, state: &RobotState, _context: &TaskContext) -> Result<Vec<f64>, Error> {
        let t = &state.world_from_robot.translation.vector;
        Ok(vec![
            check_finite(Self::NAME, "world_from_robot.x", t.x)?,
            check_finite(Self::NAME, "world_from_robot.y", t.y)?,
            wrap_angle(check_finite(
                Self::NAME,
                "world_from_robot.theta",
                state.heading_rad(),
            )?),
        ])
    }

    /// The end of the path is reached: within [`TRAJECTORY_END_TOLERANCE_M`]
    /// of its last point (of the goal, in a context with only a goal).
    fn is_success(&self, state: &RobotState, context: &TaskContext) -> Result<bool, Error> {
        let end = self.end_point(context)?;
        let p = state.position_world();
        check_finite(Self::NAME, "world_from_robot.x", p.x)?;
        check_finite(Self::NAME, "world_from_robot.y", p.y)?;
        Ok((p - end).norm() < TRAJECTORY_END_TOLERANCE_M)
    }

    /// Metrics, in order: `precision_m2` (mean squared distance of the
    /// executed positions to the path, thesis 5.2.1.2), `execution_time_s`,
    /// `end_error_m` (final distance to the path's end),
    /// `point_turn_fraction` (share of steps turning on the spot) and
    /// `point_turns` (their runs of at least [`Self::POINT_TURN_MIN_STEPS`]).
    fn metrics(&self, trace: &[TraceStep], context: &TaskContext) -> Result<TaskMetrics, Error> {
        let trajectory = self.trajectory(context)?;
        let Some(last) = trace.last() else {
            return Err(Error::EmptyTrace { task: Self::NAME });
        };
        let precision_m2 = Self::precision_m2(trajectory, trace)?;
        let execution_time_s = Self::execution_time_s(trace)?;
        let on_the_spot = trace.iter().filter(|s| Self::turns_on_the_spot(s)).count();
        let n = trace.len() as f64;
        let last_state = RobotState::new(last.world_from_robot, last.v_mps, last.omega_radps);
        let end_error_m = (last_state.position_world() - trajectory.end()).norm();
        let mut out = TaskMetrics {
            success: self.is_success(&last_state, context)?,
            metrics: Vec::new(),
        };
        out.push("precision_m2", precision_m2);
        out.push("execution_time_s", execution_time_s);
        out.push("end_error_m", end_error_m);
        out.push("point_turn_fraction", on_the_spot as f64 / n);
        out.push("point_turns", Self::point_turns(trace) as f64);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observation_is_the_wrapped_pose() {
        let z = TrajectoryFollowing::new()
            .observation(
                &RobotState::from_pose(1.5, -2.0, 7.0, 0.3, 0.0),
                &TaskContext::none(),
            )
            .expect("valid");
        assert_eq!(z[0], 1.5);
        assert_eq!(z[1], -2.0);
        assert!((z[2] - wrap_angle(7.0)).abs() < 1e-12);
    }

    #[test]
    fn distance_to_polyline() {
        let t = Trajectory::new(vec![
            Point2::new(0.0, 0.0),
            Point2::new(2.0, 0.0),
            Point2::new(2.0, 2.0),
        ])
        .expect("valid");
        assert!((t.distance_to(&Point2::new(1.0, 1.0)) - 1.0).abs() < 1e-12);
        assert!((t.distance_to(&Point2::new(3.0, 1.0)) - 1.0).abs() < 1e-12);
        assert!((t.distance_to(&Point2::new(-3.0, -4.0)) - 5.0).abs() < 1e-12);
        assert!(matches!(
            Trajectory::new(vec![Point2::new(0.0, 0.0)]),
            Err(Error::TrajectoryTooShort { found: 1 })
        ));
    }

    #[test]
    fn metrics_of_a_path_that_runs_parallel_to_the_reference() {
        let reference = Trajectory::sinusoid(0.0, 1.0, 4.0, 8).expect("valid");
        let ctx = TaskContext::trajectory(reference);
        let trace: Vec<TraceStep> = (0..=40)
            .map(|i| TraceStep {
                time_s: i as f64 * 0.1,
                world_from_robot: RobotState::from_pose(i as f64 * 0.1, 0.5, 0.0, 1.0, 0.0)
                    .world_from_robot,
                v_mps: if i == 0 { 0.0 } else { 1.0 },
                omega_radps: if i == 0 { 0.5 } else { 0.0 },
            })
            .collect();
        let m = TrajectoryFollowing::new()
            .metrics(&trace, &ctx)
            .expect("metrics");
        assert!((m.get("precision_m2").unwrap_or(f64::NAN) - 0.25).abs() < 1e-12);
        assert!((m.get("end_error_m").unwrap_or(f64::NAN) - 0.5).abs() < 1e-12);
        assert!((m.get("point_turn_fraction").unwrap_or(f64::NAN) - 1.0 / 41.0).abs() < 1e-12);
        // One step on the spot is no point turn.
        assert_eq!(m.get("point_turns"), Some(0.0));
        // 0.5 m from the end is not at it.
        assert!(!m.success);
        assert!(matches!(
            TrajectoryFollowing::new().metrics(&trace, &TaskContext::none()),
            Err(Error::MissingContext {
                field: "trajectory",
                ..
            })
        ));
    }

    fn step(time_s: f64, x: f64, y: f64, v: f64, w: f64) -> TraceStep {
        TraceStep {
            time_s,
            world_from_robot: RobotState::from_pose(x, y, 0.0, v, w).world_from_robot,
            v_mps: v,
            omega_radps: w,
        }
    }

    #[test]
    fn a_path_on_the_sinusoid_has_precision_zero_and_an_offset_its_square() {
        let t = Trajectory::study_sinusoid();
        let on: Vec<TraceStep> = t
            .waypoints_world()
            .iter()
            .enumerate()
            .map(|(i, p)| step(i as f64 / 30.0, p.x, p.y, 0.5, 0.0))
            .collect();
        let p = TrajectoryFollowing::precision_m2(&t, &on).expect("precision");
        assert!(p.abs() < 1e-24, "{p}");
        // Between the samples, on the analytic curve: the polyline's bound.
        let between: Vec<TraceStep> = (0..400)
            .map(|i| {
                let x = (i as f64 + 0.5) * 0.01;
                step(0.0, x, Trajectory::study_sinusoid_y_m(x), 0.0, 0.0)
            })
            .collect();
        let p = TrajectoryFollowing::precision_m2(&t, &between).expect("precision");
        assert!(p < 3.2e-5 * 3.2e-5, "{p}");
        // Every point moved 0.1 m along the curve's normal (well inside the
        // 0.4 m radius of curvature at the crests): precision 0.01 m^2.
        let offset_m = 0.1;
        let off: Vec<TraceStep> = (1..400)
            .map(|i| {
                let x = i as f64 * 0.01;
                let slope = std::f64::consts::TAU / Trajectory::STUDY_WAVELENGTH_M
                    * Trajectory::STUDY_AMPLITUDE_M
                    * (std::f64::consts::TAU * x / Trajectory::STUDY_WAVELENGTH_M).cos();
                let n = nalgebra::Vector2::new(-slope, 1.0).normalize();
                let q = Point2::new(x, Trajectory::study_sinusoid_y_m(x)) + n * offset_m;
                step(0.0, q.x, q.y, 0.0, 0.0)
            })
            .collect();
        let p = TrajectoryFollowing::precision_m2(&t, &off).expect("precision");
        assert!((p - offset_m * offset_m).abs() < 1e-5, "{p}");
        // Exactly on a straight path: half the points 0.2 m off, half 0.
        let line =
            Trajectory::new(vec![Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)]).expect("valid");
        let mixed: Vec<TraceStep> = (0..10)
            .map(|i| step(0.0, i as f64, if i % 2 == 0 { 0.2 } else { 0.0 }, 0.0, 0.0))
            .collect();
        let p = TrajectoryFollowing::precision_m2(&line, &mixed).expect("precision");
        assert!((p - 0.02).abs() < 1e-15, "{p}");
        assert!(matches!(
            TrajectoryFollowing::precision_m2(&line, &[]),
            Err(Error::EmptyTrace { .. })
        ));
        let bad = [step(0.0, f64::NAN, 0.0, 0.0, 0.0)];
        assert!(matches!(
            TrajectoryFollowing::precision_m2(&line, &bad),
            Err(Error::NonFinite { .. })
        ));
    }

    /// A trace of `(v, omega)` per step at 30 Hz.
    fn speeds(steps: &[(usize, f64, f64)]) -> Vec<TraceStep> {
        let mut out = Vec::new();
        for &(n, v, w) in steps {
            for _ in 0..n {
                out.push(step(out.len() as f64 / 30.0, 0.0, 0.0, v, w));
            }
        }
        out
    }

    #[test]
    fn point_turns_are_runs_of_turning_on_the_spot() {
        let min = TrajectoryFollowing::POINT_TURN_MIN_STEPS;
        // Drive, turn on the spot (both ways), drive, turn at the end.
        let trace = speeds(&[
            (30, 0.8, 0.1),
            (min, 0.0, 0.8),
            (5, 0.3, 0.0),
            (min + 5, 0.02, -0.5),
            (40, 0.8, 0.3),
            (min, 0.0, 1.0),
        ]);
        let spans = TrajectoryFollowing::point_turn_spans(&trace);
        let a = 30;
        let b = a + min + 5;
        let c = b + min + 5 + 40;
        assert_eq!(spans, vec![a..a + min, b..b + min + 5, c..c + min]);
        assert_eq!(TrajectoryFollowing::point_turns(&trace), 3);
        // Too short, too slow a turn, a turn while driving, a pause: none.
        let none = speeds(&[
            (min - 1, 0.0, 1.0),
            (1, 0.5, 0.0),
            (3 * min, 0.0, 0.05),
            (3 * min, 0.2, 1.0),
            (3 * min, 0.0, 0.0),
            (min - 1, 0.0, -1.0),
        ]);
        assert_eq!(TrajectoryFollowing::point_turns(&none), 0);
        // A gap of up to two steps (a noisy reading) does not break a run;
        // three do, and each part counts if it is long enough.
        let gap = TrajectoryFollowing::POINT_TURN_MAX_GAP_STEPS;
        let noisy = speeds(&[(min / 2, 0.0, 0.5), (gap, 0.0, 0.05), (min / 2, 0.0, 0.5)]);
        assert_eq!(
            TrajectoryFollowing::point_turn_spans(&noisy),
            vec![0..min + gap]
        );
        let broken = speeds(&[(min, 0.0, 0.5), (gap + 1, 0.3, 0.5), (min, 0.0, 0.5)]);
        assert_eq!(TrajectoryFollowing::point_turns(&broken), 2);
        let halves = speeds(&[
            (min / 2, 0.0, 0.5),
            (gap + 1, 0.3, 0.5),
            (min / 2, 0.0, 0.5),
        ]);
        assert_eq!(TrajectoryFollowing::point_turns(&halves), 0);
        // A trailing gap is not part of the span.
        let trailing = speeds(&[(min, 0.0, 0.5), (1, 0.0, 0.0)]);
        assert_eq!(
            TrajectoryFollowing::point_turn_spans(&trailing),
            vec![0..min]
        );
        // NaN speeds never turn on the spot.
        let nan = speeds(&[(2 * min, f64::NAN, 1.0), (2 * min, 0.0, f64::NAN)]);
        assert_eq!(TrajectoryFollowing::point_turns(&nan), 0);
        assert_eq!(TrajectoryFollowing::point_turns(&[]), 0);
        // The task's metrics carry the count and the time.
        let ctx = TaskContext::trajectory(Trajectory::study_sinusoid());
        let m = TrajectoryFollowing::new()
            .metrics(&trace, &ctx)
            .expect("metrics");
        assert_eq!(m.get("point_turns"), Some(3.0));
        let expected_s = (trace.len() - 1) as f64 / 30.0;
        assert_eq!(m.get("execution_time_s"), Some(expected_s));
        assert_eq!(
            TrajectoryFollowing::execution_time_s(&trace).ok(),
            Some(expected_s)
        );
    }

    #[test]
    fn the_end_is_reached_near_the_paths_end_or_the_goal_that_records_it() {
        let task = TrajectoryFollowing::new();
        let t = Trajectory::study_sinusoid();
        let ctx = TaskContext::trajectory(t.clone());
        let e = t.end();
        let at = |dx: f64| RobotState::from_pose(e.x + dx, e.y, 0.0, 0.0, 0.0);
        assert_eq!(task.is_success(&at(-0.29), &ctx), Ok(true));
        assert_eq!(task.is_success(&at(-0.31), &ctx), Ok(false));
        // A log keeps the end as its goal: the same judgement from it.
        let goal = TaskContext::goal_pose(e.x, e.y, t.end_heading_rad());
        assert_eq!(task.is_success(&at(0.29), &goal), Ok(true));
        assert_eq!(task.is_success(&at(0.31), &goal), Ok(false));
        assert!(matches!(
            task.is_success(&at(0.0), &TaskContext::none()),
            Err(Error::MissingContext { .. })
        ));
    }
}
