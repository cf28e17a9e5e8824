//! The ball-interception world's kinematics (thesis 3.2.1.1, lines
//! 623-644; ALGORITHMS 10.1), as pure, deterministic functions: the ball's
//! decaying constant-velocity motion, the world's bounds, the robot's
//! differential drive under speed and acceleration bounds, and the
//! interception test on the distance swept within a step.
//!
//! One control step is [`CONTROL_PERIOD_S`] (30 Hz, ALGORITHMS line 10 and
//! thesis line 750): the thesis's section 3.2 gives no step of its own, and
//! its Eq. 3.2 (lines 627-631) drops the `dt` from the position update, a
//! typo this module reads as `x += v cos(theta) dt`, as ALGORITHMS 10.1 does.

use nalgebra::{Point2, Vector2};

use crate::angle::wrap_angle;
use crate::spec::CONTROL_PERIOD_S;
use crate::state::RobotState;
use crate::{Error, check_finite};

const TASK: &str = "ball-interception";

/// Lower bound of world `x` and `y`, m (thesis line 644).
pub const WORLD_MIN_M: f64 = 0.0;
/// Upper bound of world `x` and `y`, m (thesis line 644).
pub const WORLD_MAX_M: f64 = 5.0;
/// The ball's velocity is multiplied by this each step (`gamma`, thesis
/// lines 640-644, Eq. 3.3: the step from `t` uses `gamma^t` times the
/// initial velocity).
pub const BALL_DECAY_PER_STEP: f64 = 0.99;
/// Lowest initial ball velocity component, m/s (thesis lines 644 and 646;
/// line 644 prints it as a norm in [-2.5, 0], which cannot be negative, so
/// the per-component reading of line 646 is taken).
pub const BALL_INITIAL_VELOCITY_MIN_MPS: f64 = -2.5;
/// Highest initial ball velocity component, m/s (thesis lines 644, 646).
pub const BALL_INITIAL_VELOCITY_MAX_MPS: f64 = 0.0;
/// An interception is a robot-ball distance below this, m (`epsilon`,
/// thesis line 659).
pub const INTERCEPTION_RADIUS_M: f64 = 0.01;
/// Lowest translational speed, m/s (thesis line 640).
pub const V_MIN_MPS: f64 = 0.0;
/// Highest translational speed, m/s (thesis line 640).
pub const V_MAX_MPS: f64 = 2.0;
/// Highest rotational speed magnitude, rad/s (thesis line 640).
pub const OMEGA_MAX_RADPS: f64 = 3.0;
/// Highest translational acceleration magnitude, m/s^2. Thesis line 640
/// prints `v-dot in [0.0, 3.0]`; a robot that could never slow down would
/// contradict `v in [0, 2]` being reachable from above, so the symmetric
/// reading `|v-dot| <= 3` of ALGORITHMS 10.1 is taken.
pub const DV_MAX_MPS2: f64 = 3.0;
/// Highest rotational acceleration magnitude, rad/s^2 (thesis line 640).
pub const DOMEGA_MAX_RADPS2: f64 = 7.0;

/// Whether a point lies in the world, bounds included (thesis line 644).
/// A non-finite point is not in the world.
pub fn in_world_bounds(point_world: Point2<f64>) -> bool {
    let inside = |c: f64| (WORLD_MIN_M..=WORLD_MAX_M).contains(&c);
    inside(point_world.x) && inside(point_world.y)
}

/// The ball: where it is and how fast it moves, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ball {
    /// Position, m.
    pub position_world: Point2<f64>,
    /// Velocity over the next step, m/s.
    pub velocity_world_mps: Vector2<f64>,
}

impl Ball {
    /// A ball; every component must be finite.
    pub fn new(
        position_world: Point2<f64>,
        velocity_world_mps: Vector2<f64>,
    ) -> Result<Self, Error> {
        check_finite(TASK, "ball.position_world.x", position_world.x)?;
        check_finite(TASK, "ball.position_world.y", position_world.y)?;
        check_finite(TASK, "ball.velocity_world_mps.x", velocity_world_mps.x)?;
        check_finite(TASK, "ball.velocity_world_mps.y", velocity_world_mps.y)?;
        Ok(Self {
            position_world,
            velocity_world_mps,
        })
    }

    /// A starting ball from four uniform samples in [0, 1] (position x, y,
    /// velocity x, y), mapped onto the thesis's start distribution: position
    /// `U(0, 5) m`, velocity components `U(-2.5, 0) m/s` (thesis line 646).
    /// Samples outside [0, 1] are clamped into it; a NaN is an error.
    pub fn from_unit_samples(u: [f64; 4]) -> Result<Self, Error> {
        let fields = [
            "ball_sample.x",
            "ball_sample.y",
            "ball_sample.vx",
            "ball_sample.vy",
        ];
        let mut unit = [0.0; 4];
        for ((out, value), field) in unit.iter_mut().zip(u).zip(fields) {
            *out = check_finite(TASK, field, value)?.clamp(0.0, 1.0);
        }
        let span = |lo: f64, hi: f64, s: f64| lo + (hi - lo) * s;
        Self::new(
            Point2::new(
                span(WORLD_MIN_M, WORLD_MAX_M, unit[0]),
                span(WORLD_MIN_M, WORLD_MAX_M, unit[1]),
            ),
            Vector2::new(
                span(
                    BALL_INITIAL_VELOCITY_MIN_MPS,
                    BALL_INITIAL_VELOCITY_MAX_MPS,
                    unit[2],
                ),
                span(
                    BALL_INITIAL_VELOCITY_MIN_MPS,
                    BALL_INITIAL_VELOCITY_MAX_MPS,
                    unit[3],
                ),
            ),
        )
    }

    /// The ball one control step later (thesis Eq. 3.3, line 642): it moves
    /// by its velocity times [`CONTROL_PERIOD_S`], and the velocity then
    /// decays by [`BALL_DECAY_PER_STEP`].
    pub fn step(&self) -> Self {
        Self {
            position_world: self.position_world + self.velocity_world_mps * CONTROL_PERIOD_S,
            velocity_world_mps: self.velocity_world_mps * BALL_DECAY_PER_STEP,
        }
    }

    /// Whether the ball is in the world.
    pub fn in_bounds(&self) -> bool {
        in_world_bounds(self.position_world)
    }

    /// The ball's position `elapsed_s` after this state, stepping whole
    /// control steps and moving linearly within the last, partial one (the
    /// ball moves at constant velocity within a step). A negative elapsed
    /// time is taken as zero.
    pub fn position_after(&self, elapsed_s: f64) -> Result<Point2<f64>, Error> {
        let elapsed_s = check_finite(TASK, "elapsed_s", elapsed_s)?.max(0.0);
        let steps = (elapsed_s / CONTROL_PERIOD_S).floor();
        let mut ball = *self;
        // Bounded by the caller's time; an episode is a few hundred steps.
        for _ in 0..(steps as u64) {
            ball = ball.step();
        }
        let fraction_s = elapsed_s - steps * CONTROL_PERIOD_S;
        Ok(ball.position_world + ball.velocity_world_mps * fraction_s)
    }
}

/// Where robot and ball came closest within one step, both moving linearly
/// from their start to their end positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestApproach {
    /// The smallest robot-ball distance over the step, m.
    pub distance_m: f64,
    /// When, as a fraction of the step in [0, 1] (0 = its start).
    pub fraction: f64,
    /// The robot's position at that moment.
    pub robot_world: Point2<f64>,
    /// The ball's position at that moment.
    pub ball_world: Point2<f64>,
}

impl ClosestApproach {
    /// Whether this approach is an interception: closer than
    /// [`INTERCEPTION_RADIUS_M`] with robot and ball in the world at that
    /// moment (thesis line 659).
    pub fn is_interception(&self) -> bool {
        self.distance_m < INTERCEPTION_RADIUS_M
            && in_world_bounds(self.robot_world)
            && in_world_bounds(self.ball_world)
    }
}

/// The minimum robot-ball distance over a step in which both move linearly
/// (the swept distance, so that a ball passed through between two samples is
/// still seen). A zero-length step gives the distance at its start. Any
/// non-finite coordinate is an error.
pub fn closest_approach(
    robot_start_world: Point2<f64>,
    robot_end_world: Point2<f64>,
    ball_start_world: Point2<f64>,
    ball_end_world: Point2<f64>,
) -> Result<ClosestApproach, Error> {
    let points = [
        ("robot_start.x", robot_start_world.x),
        ("robot_start.y", robot_start_world.y),
        ("robot_end.x", robot_end_world.x),
        ("robot_end.y", robot_end_world.y),
        ("ball_start.x", ball_start_world.x),
        ("ball_start.y", ball_start_world.y),
        ("ball_end.x", ball_end_world.x),
        ("ball_end.y", ball_end_world.y),
    ];
    for (field, value) in points {
        check_finite(TASK, field, value)?;
    }
    // Ball relative to robot: r(s) = r0 + s w, s in [0, 1].
    let r0 = ball_start_world - robot_start_world;
    let w = (ball_end_world - ball_start_world) - (robot_end_world - robot_start_world);
    let w_sq = w.norm_squared();
    let fraction = if w_sq > 0.0 && w_sq.is_finite() {
        (-r0.dot(&w) / w_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let robot_world = robot_start_world + (robot_end_world - robot_start_world) * fraction;
    let ball_world = ball_start_world + (ball_end_world - ball_start_world) * fraction;
    Ok(ClosestApproach {
        distance_m: (r0 + w * fraction).norm(),
        fraction,
        robot_world,
        ball_world,
    })
}

/// How a step ended, by the thesis's end rule (line 648: an execution ends
/// when the robot intercepts the ball or the ball leaves the world) and
/// success rule (line 659: both must stay in the world).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// The robot intercepted the ball during the step: success.
    Intercepted,
    /// The ball ended the step outside the world: failure.
    BallLeftWorld,
    /// The robot ended the step outside the world: failure.
    RobotLeftWorld,
    /// Neither; the execution goes on.
    Continue,
}

impl StepOutcome {
    /// Whether the execution ends with this step.
    pub fn ends_execution(self) -> bool {
        self != Self::Continue
    }
}

/// The outcome of a step from its start and end positions; an interception
/// within the step wins over leaving the world at its end.
pub fn step_outcome(
    robot_start_world: Point2<f64>,
    robot_end_world: Point2<f64>,
    ball_start_world: Point2<f64>,
    ball_end_world: Point2<f64>,
) -> Result<(StepOutcome, ClosestApproach), Error> {
    let approach = closest_approach(
        robot_start_world,
        robot_end_world,
        ball_start_world,
        ball_end_world,
    )?;
    let outcome = if approach.is_interception() {
        StepOutcome::Intercepted
    } else if !in_world_bounds(ball_end_world) {
        StepOutcome::BallLeftWorld
    } else if !in_world_bounds(robot_end_world) {
        StepOutcome::RobotLeftWorld
    } else {
        StepOutcome::Continue
    };
    Ok((outcome, approach))
}

/// The robot of the ball-interception world: a differential drive whose
/// low-level controller takes speed commands (thesis line 625), here driven
/// by the task's action, a change of speed per step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveState {
    /// World x, m.
    pub x_m: f64,
    /// World y, m.
    pub y_m: f64,
    /// Heading in the world frame, rad.
    pub theta_rad: f64,
    /// Translational speed, m/s.
    pub v_mps: f64,
    /// Rotational speed, rad/s.
    pub omega_radps: f64,
}

impl DriveState {
    /// A robot state; every value must be finite.
    pub fn new(
        x_m: f64,
        y_m: f64,
        theta_rad: f64,
        v_mps: f64,
        omega_radps: f64,
    ) -> Result<Self, Error> {
        Ok(Self {
            x_m: check_finite(TASK, "drive.x_m", x_m)?,
            y_m: check_finite(TASK, "drive.y_m", y_m)?,
            theta_rad: check_finite(TASK, "drive.theta_rad", theta_rad)?,
            v_mps: check_finite(TASK, "drive.v_mps", v_mps)?,
            omega_radps: check_finite(TASK, "drive.omega_radps", omega_radps)?,
        })
    }

    /// Position in the world frame, m.
    pub fn position_world(&self) -> Point2<f64> {
        Point2::new(self.x_m, self.y_m)
    }

    /// The state as a task sees it (no history, no sensors).
    pub fn robot_state(&self) -> RobotState {
        RobotState::from_pose(
            self.x_m,
            self.y_m,
            self.theta_rad,
            self.v_mps,
            self.omega_radps,
        )
    }

    /// One control step of [`CONTROL_PERIOD_S`] under the action `(dv,
    /// domega)` (thesis Eq. 3.2, lines 627-631, and the bounds of line
    /// 640). The changes are first clamped to the acceleration bounds times
    /// the step (`|dv| <= 3 dt`, `|domega| <= 7 dt`), the new speeds to
    /// `v in [0, 2] m/s` and `omega in [-3, 3] rad/s`; the robot then moves
    /// at the new speeds from its current heading, `x += v cos(theta) dt`,
    /// `y += v sin(theta) dt`, `theta += omega dt` (wrapped to (-pi, pi]).
    /// A non-finite action is an error.
    pub fn step(&self, dv_mps: f64, domega_radps: f64) -> Result<Self, Error> {
        let dv_max = DV_MAX_MPS2 * CONTROL_PERIOD_S;
        let domega_max = DOMEGA_MAX_RADPS2 * CONTROL_PERIOD_S;
        let dv = check_finite(TASK, "action.dv", dv_mps)?.clamp(-dv_max, dv_max);
        let domega =
            check_finite(TASK, "action.domega", domega_radps)?.clamp(-domega_max, domega_max);
        let v = (self.v_mps + dv).clamp(V_MIN_MPS, V_MAX_MPS);
        let omega = (self.omega_radps + domega).clamp(-OMEGA_MAX_RADPS, OMEGA_MAX_RADPS);
        Ok(Self {
            x_m: self.x_m + v * self.theta_rad.cos() * CONTROL_PERIOD_S,
            y_m: self.y_m + v * self.theta_rad.sin() * CONTROL_PERIOD_S,
            theta_rad: wrap_angle(self.theta_rad + omega * CONTROL_PERIOD_S),
            v_mps: v,
            omega_radps: omega,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    fn p(x: f64, y: f64) -> Point2<f64> {
        Point2::new(x, y)
    }

    fn check(robot: [(f64, f64); 2], ball: [(f64, f64); 2], distance_m: f64, fraction: f64) {
        let a = closest_approach(
            p(robot[0].0, robot[0].1),
            p(robot[1].0, robot[1].1),
            p(ball[0].0, ball[0].1),
            p(ball[1].0, ball[1].1),
        )
        .expect("finite input");
        assert!(
            (a.distance_m - distance_m).abs() < 1e-12 && (a.fraction - fraction).abs() < 1e-12,
            "robot {robot:?} ball {ball:?}: got {a:?}, expected {distance_m} at {fraction}"
        );
    }

    #[test]
    fn a_crossing_between_samples_is_caught() {
        // Robot drives +x through (2, 2); the ball rolls -y through the same
        // point at the same moment. Both samples are 0.1 * sqrt(2) m apart.
        let robot = [(1.9, 2.0), (2.1, 2.0)];
        let ball = [(2.0, 2.1), (2.0, 1.9)];
        check(robot, ball, 0.0, 0.5);
        let ends = [
            (p(1.9, 2.0) - p(2.0, 2.1)).norm(),
            (p(2.1, 2.0) - p(2.0, 1.9)).norm(),
        ];
        assert!(ends.iter().all(|d| *d > INTERCEPTION_RADIUS_M), "{ends:?}");
        let (outcome, _) =
            step_outcome(p(1.9, 2.0), p(2.1, 2.0), p(2.0, 2.1), p(2.0, 1.9)).expect("finite");
        assert_eq!(outcome, StepOutcome::Intercepted);
        // The same paths half a step out of phase do not meet.
        let (outcome, a) =
            step_outcome(p(1.9, 2.0), p(2.1, 2.0), p(2.0, 2.2), p(2.0, 2.0)).expect("finite");
        assert_eq!(outcome, StepOutcome::Continue);
        assert!(a.distance_m > 0.05, "{a:?}");
    }

    #[test]
    fn known_approaches() {
        // Parallel motion at equal velocity: the distance never changes.
        check([(1.0, 1.0), (1.5, 1.0)], [(1.0, 2.0), (1.5, 2.0)], 1.0, 0.0);
        // Parallel, the ball behind and slower: the gap widens, closest at the start.
        check([(1.0, 1.0), (1.5, 1.0)], [(0.0, 1.0), (0.2, 1.0)], 1.0, 0.0);
        // Parallel, closing but not reaching within the step: closest at the end.
        check([(1.0, 1.0), (1.5, 1.0)], [(2.0, 1.0), (2.1, 1.0)], 0.6, 1.0);
        // Zero-length step for both: the distance at the sample.
        check([(1.0, 1.0), (1.0, 1.0)], [(4.0, 5.0), (4.0, 5.0)], 5.0, 0.0);
        // Robot still, ball passes it 0.005 m to the side: caught mid-step.
        check(
            [(3.0, 3.0), (3.0, 3.0)],
            [(2.9, 3.005), (3.1, 3.005)],
            0.005,
            0.5,
        );
    }

    #[test]
    fn interception_needs_both_in_the_world() {
        // They meet at x = 5.05, outside the world.
        let (outcome, a) =
            step_outcome(p(5.15, 1.0), p(4.95, 1.0), p(4.95, 1.0), p(5.15, 1.0)).expect("finite");
        assert!(a.distance_m < INTERCEPTION_RADIUS_M);
        assert!(!a.is_interception());
        assert_eq!(outcome, StepOutcome::BallLeftWorld);
        let (outcome, _) =
            step_outcome(p(4.9, 1.0), p(5.1, 1.0), p(3.0, 3.0), p(3.0, 3.0)).expect("finite");
        assert_eq!(outcome, StepOutcome::RobotLeftWorld);
        assert!(in_world_bounds(p(0.0, 5.0)));
        assert!(!in_world_bounds(p(-1e-12, 2.0)));
        assert!(!in_world_bounds(p(f64::NAN, 2.0)));
    }

    #[test]
    fn non_finite_input_is_an_error() {
        let ok = p(1.0, 1.0);
        let bad = [
            p(f64::NAN, 1.0),
            p(1.0, f64::INFINITY),
            p(f64::NEG_INFINITY, 0.0),
        ];
        for b in bad {
            for args in [
                [b, ok, ok, ok],
                [ok, b, ok, ok],
                [ok, ok, b, ok],
                [ok, ok, ok, b],
            ] {
                let got = closest_approach(args[0], args[1], args[2], args[3]);
                assert!(
                    matches!(got, Err(Error::NonFinite { .. })),
                    "{args:?}: {got:?}"
                );
            }
        }
        // Finite but huge: overflows to a non-finite distance without panicking.
        let a = closest_approach(p(-1e308, 0.0), p(1e308, 0.0), p(1e308, 0.0), p(-1e308, 0.0));
        assert!(a.is_ok());
        assert!(Ball::new(p(f64::NAN, 0.0), Vector2::zeros()).is_err());
        assert!(Ball::from_unit_samples([0.5, f64::NAN, 0.5, 0.5]).is_err());
    }

    #[test]
    fn ball_decays_by_gamma_per_step() {
        let ball = Ball::new(p(4.0, 4.0), Vector2::new(-1.5, -0.3)).expect("finite");
        let next = ball.step();
        assert_eq!(
            next.position_world,
            p(4.0 - 1.5 * CONTROL_PERIOD_S, 4.0 - 0.3 * CONTROL_PERIOD_S)
        );
        assert_eq!(
            next.velocity_world_mps,
            Vector2::new(-1.5 * 0.99, -0.3 * 0.99)
        );
        // Eq. 3.3: after n steps the ball has moved v0 dt (1 - gamma^n) / (1 - gamma).
        let mut b = ball;
        for _ in 0..60 {
            b = b.step();
        }
        let travelled = CONTROL_PERIOD_S * (1.0 - 0.99f64.powi(60)) / (1.0 - 0.99);
        assert!((b.position_world.x - (4.0 - 1.5 * travelled)).abs() < 1e-12);
        let at = ball
            .position_after(60.0 * CONTROL_PERIOD_S)
            .expect("finite");
        assert!((at - b.position_world).norm() < 1e-12);
        // Half a step: halfway along the first step.
        let half = ball.position_after(0.5 * CONTROL_PERIOD_S).expect("finite");
        assert!(
            (half - p(4.0 - 0.75 * CONTROL_PERIOD_S, 4.0 - 0.15 * CONTROL_PERIOD_S)).norm() < 1e-12
        );
        assert_eq!(
            ball.position_after(-1.0).expect("finite"),
            ball.position_world
        );
        assert!(ball.position_after(f64::NAN).is_err());
    }

    #[test]
    fn unit_samples_map_onto_the_thesis_start_ranges() {
        let lo = Ball::from_unit_samples([0.0; 4]).expect("finite");
        assert_eq!(lo.position_world, p(0.0, 0.0));
        assert_eq!(lo.velocity_world_mps, Vector2::new(-2.5, -2.5));
        let hi = Ball::from_unit_samples([1.0, 1.0, 1.0, 7.0]).expect("finite");
        assert_eq!(hi.position_world, p(5.0, 5.0));
        assert_eq!(hi.velocity_world_mps, Vector2::new(0.0, 0.0));
    }

    #[test]
    fn drive_step_follows_eq_3_2_within_the_bounds() {
        let dt = CONTROL_PERIOD_S;
        let start = DriveState::new(1.0, 1.0, 0.0, 1.0, 0.0).expect("finite");
        // Within the bounds: speeds change by the action, then the robot moves.
        let next = start.step(0.05, 0.1).expect("finite");
        assert!((next.v_mps - 1.05).abs() < 1e-15);
        assert!((next.omega_radps - 0.1).abs() < 1e-15);
        assert!((next.x_m - (1.0 + 1.05 * dt)).abs() < 1e-15);
        assert_eq!(next.y_m, 1.0);
        assert!((next.theta_rad - 0.1 * dt).abs() < 1e-15);
        // Changes beyond the accelerations are clamped to 3 dt and 7 dt.
        let next = start.step(10.0, -10.0).expect("finite");
        assert!((next.v_mps - (1.0 + 3.0 * dt)).abs() < 1e-15);
        assert!((next.omega_radps + 7.0 * dt).abs() < 1e-15);
        // Speeds stay within [0, 2] and [-3, 3].
        let fast = DriveState::new(1.0, 1.0, FRAC_PI_2, 1.99, 2.99).expect("finite");
        let next = fast.step(0.1, 0.2).expect("finite");
        assert_eq!((next.v_mps, next.omega_radps), (2.0, 3.0));
        assert!((next.y_m - (1.0 + 2.0 * dt)).abs() < 1e-15);
        let stopped = DriveState::new(1.0, 1.0, 0.0, 0.01, 0.0).expect("finite");
        let next = stopped.step(-0.1, 0.0).expect("finite");
        assert_eq!(next.v_mps, 0.0);
        assert_eq!(next.position_world(), stopped.position_world());
        // Heading wraps.
        let turning = DriveState::new(1.0, 1.0, 3.1, 0.0, 3.0).expect("finite");
        let next = turning.step(0.0, 0.0).expect("finite");
        assert!((next.theta_rad - (3.1 + 0.1 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
        assert!(start.step(f64::NAN, 0.0).is_err());
        assert!(start.step(0.0, f64::INFINITY).is_err());
        assert!(DriveState::new(0.0, 0.0, f64::NAN, 0.0, 0.0).is_err());
    }

    proptest! {
        #[test]
        fn swept_distance_is_at_most_both_samples_and_never_below_the_true_minimum(
            r0 in (0.0f64..5.0, 0.0f64..5.0), r1 in (0.0f64..5.0, 0.0f64..5.0),
            b0 in (0.0f64..5.0, 0.0f64..5.0), b1 in (0.0f64..5.0, 0.0f64..5.0),
        ) {
            let (r0, r1, b0, b1) = (p(r0.0, r0.1), p(r1.0, r1.1), p(b0.0, b0.1), p(b1.0, b1.1));
            let a = closest_approach(r0, r1, b0, b1).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((0.0..=1.0).contains(&a.fraction));
            prop_assert!(a.distance_m <= (b0 - r0).norm() + 1e-12);
            prop_assert!(a.distance_m <= (b1 - r1).norm() + 1e-12);
            prop_assert!(((a.ball_world - a.robot_world).norm() - a.distance_m).abs() < 1e-9);
            // No sampled moment of the step is closer than the minimum.
            for i in 0..=100 {
                let s = f64::from(i) / 100.0;
                let d = ((b0 + (b1 - b0) * s) - (r0 + (r1 - r0) * s)).norm();
                prop_assert!(d >= a.distance_m - 1e-9, "s = {s}: {d} < {}", a.distance_m);
            }
        }

        #[test]
        fn swept_distance_is_symmetric_in_robot_and_ball(
            r0 in (0.0f64..5.0, 0.0f64..5.0), r1 in (0.0f64..5.0, 0.0f64..5.0),
            b0 in (0.0f64..5.0, 0.0f64..5.0), b1 in (0.0f64..5.0, 0.0f64..5.0),
        ) {
            let (r0, r1, b0, b1) = (p(r0.0, r0.1), p(r1.0, r1.1), p(b0.0, b0.1), p(b1.0, b1.1));
            let a = closest_approach(r0, r1, b0, b1).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let b = closest_approach(b0, b1, r0, r1).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((a.distance_m - b.distance_m).abs() < 1e-9);
        }

        #[test]
        fn drive_step_always_holds_the_speed_and_acceleration_bounds(
            v in -1.0f64..3.0, omega in -4.0f64..4.0, th in -4.0f64..4.0,
            dv in -5.0f64..5.0, domega in -5.0f64..5.0,
        ) {
            let start = DriveState::new(2.0, 2.0, th, v, omega).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let next = start.step(dv, domega).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((V_MIN_MPS..=V_MAX_MPS).contains(&next.v_mps));
            prop_assert!(next.omega_radps.abs() <= OMEGA_MAX_RADPS);
            let dt = CONTROL_PERIOD_S;
            if (V_MIN_MPS..=V_MAX_MPS).contains(&v) {
                prop_assert!((next.v_mps - v).abs() <= DV_MAX_MPS2 * dt + 1e-12);
            }
            if omega.abs() <= OMEGA_MAX_RADPS {
                prop_assert!((next.omega_radps - omega).abs() <= DOMEGA_MAX_RADPS2 * dt + 1e-12);
            }
            let moved = (next.position_world() - start.position_world()).norm();
            prop_assert!((moved - next.v_mps * dt).abs() < 1e-12);
        }
    }
}
