//! The ball-interception world (thesis 3.2; ALGORITHMS 10.1): the simulated
//! robot on the plant bus, with the thesis's speeds and accelerations, and a
//! ball the world rolls on the bus's clock and reports through a ball sensor
//! on the same bus ([`lfd_rmp::sensor`]), as a camera on a robot would.
//!
//! - *Frames.* The world frame is the thesis's 5 m square. The plant starts
//!   at the robot's start pose in it, so the plant's true pose is in the
//!   world frame; the runtime's odometry starts at its own origin, and the
//!   sensor reports the ball in the robot frame (from the true pose), so the
//!   control core never needs the world frame.
//! - *Ball clock.* The ball rests at its start until the episode's first
//!   control step ([`BALL_ROLLS_FROM_NS`] after the bus starts), then rolls
//!   by thesis Eq. 3.3 ([`lfd_task::ball::kinematics::Ball::position_after`]),
//!   so the task's metrics, which replay the ball from the first step,
//!   score the run against the ball the sensor saw.
//! - *End.* The core ends the run on an interception it sees
//!   ([`BALL_EXECUTION_END_RULE`]); the world, which sees the field, raises
//!   the loop's stop flag when the ball or the robot leaves it (thesis line
//!   648); the run is capped at [`BALL_EXECUTION_MAX_DURATION_S`] from the
//!   runtime's start. The score is the task's metrics on the true poses.
//! - *Robot.* [`ball_profile`]: the RMP 200's wire constants with the
//!   thesis's limits (line 640), `v <= 2 m/s`, `|omega| <= 3 rad/s`,
//!   `|dv/dt| <= 3 m/s^2`, `|domega/dt| <= 7 rad/s^2`; its turn-command scale
//!   is set so that the 0x413 turn field's full range is 3 rad/s (the RMP
//!   200's own scale tops out at 2.29 rad/s).

use std::cell::Cell;
use std::rc::Rc;

use lfd_control::{EndRule, Predictor};
use lfd_policy::Prediction;
use lfd_rmp::sensor::{BallReading, ball_frame};
use lfd_rmp::{CanFrame, Pose2, RobotProfile};
use lfd_rmp_sim::{SeededRng, SensorNode, derive_seed};
use lfd_task::ball::kinematics::{
    Ball, OMEGA_MAX_RADPS, StepOutcome, V_MAX_MPS, WORLD_MAX_M, WORLD_MIN_M, step_outcome,
};
use lfd_task::ball::teacher::teacher_action;
use nalgebra::{Isometry2, Point2, Vector2};

use crate::reference::programmed_prediction;
use crate::{
    ControlError, ControlInput, ControlOutput, Controller, Error, PositioningWorld, WorldConfig,
};
use lfd_rmp::MotionCommand;
use lfd_rmp_sim::NoiseConfig;
use lfd_task::BallInterception;

/// When the ball of an execution starts to roll, ns after the bus starts:
/// the runtime's first control step (one control period after its start,
/// which is the bus's start in the world). A demonstration's ball rolls
/// from the demonstration's first step.
pub const BALL_ROLLS_FROM_NS: u64 = 33_333_333;

/// Longest ball-interception execution, s (ARCHITECTURE.md, "The
/// ball-interception and trajectory studies: set-up": a ball decayed by
/// gamma = 0.99 per step comes to rest within 8.3 m; the thesis's times are
/// 2-3 s).
pub const BALL_EXECUTION_MAX_DURATION_S: f64 = 10.0;

/// A ball-interception execution ends the moment the ball is intercepted.
pub const BALL_EXECUTION_END_RULE: EndRule = EndRule::OnSuccess;

/// The name of the ball world's simulated robot profile.
pub const BALL_PROFILE_NAME: &str = "ball-sim";

/// The simulated robot of the ball world (module documentation): the
/// built-in profile [`BALL_PROFILE_NAME`] (`crates/lfd-rmp/profiles/`).
pub fn ball_profile() -> RobotProfile {
    // Shipped with lfd-rmp and parsed by its tests: cannot fail.
    RobotProfile::builtin(BALL_PROFILE_NAME).unwrap_or_else(|_| RobotProfile::rmp200())
}

impl WorldConfig {
    /// The ball-interception world: [`ball_profile`], no plant noise (the
    /// thesis's simulated world of 3.2.1.1 has none; ARCHITECTURE set-up),
    /// the task `ball-interception`.
    pub fn ball_interception() -> Self {
        Self {
            profile: ball_profile(),
            noise: NoiseConfig::OFF,
            task: BallInterception::NAME.to_owned(),
            ..Self::positioning()
        }
    }
}

impl PositioningWorld {
    /// The world running the ball-interception task
    /// ([`WorldConfig::ball_interception`]).
    pub fn ball_interception() -> Result<Self, Error> {
        Self::new(WorldConfig::ball_interception())
    }

    /// Whether this world runs the ball-interception task.
    pub fn intercepts_balls(&self) -> bool {
        self.config().task == BallInterception::NAME
    }
}

/// Where a ball-interception episode starts: the robot's pose and the ball,
/// both in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallStart {
    /// The robot's start pose (at rest).
    pub robot_world: Pose2,
    /// The ball at the first control step.
    pub ball: Ball,
}

impl BallStart {
    /// Start `index` of the seeded stream `seed`: robot position `U(0, 5)`
    /// m in x and y, heading `U(-pi, pi)`, ball position `U(0, 5)` m and
    /// velocity components `U(-2.5, 0)` m/s (thesis line 646; ARCHITECTURE
    /// set-up). The same seed and index always give the same start.
    pub fn draw(seed: u64, index: u64) -> Result<Self, Error> {
        let mut rng = SeededRng::new(derive_seed(seed, "ball-start", index), 0);
        let x = rng.uniform(WORLD_MIN_M, WORLD_MAX_M);
        let y = rng.uniform(WORLD_MIN_M, WORLD_MAX_M);
        let theta = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
        let u = [rng.unit(), rng.unit(), rng.unit(), rng.unit()];
        let ball = Ball::from_unit_samples(u).map_err(|source| Error::Task {
            what: "drawing a ball start",
            source,
        })?;
        Ok(Self {
            robot_world: Pose2 {
                x_m: x,
                y_m: y,
                theta_rad: theta,
            },
            ball,
        })
    }

    /// The robot's start frame (the odometry frame of a run) in the world.
    pub fn world_from_start(&self) -> Isometry2<f64> {
        let r = self.robot_world;
        Isometry2::new(Vector2::new(r.x_m, r.y_m), r.theta_rad)
    }

    /// The ball's start in the robot's start frame: what a log records as
    /// the episode's goal.
    pub fn ball_in_start_frame(&self) -> Point2<f64> {
        self.world_from_start()
            .inverse_transform_point(&self.ball.position_world)
    }

    /// The start as text for a log's metadata (`sim.ball`): robot x, y,
    /// heading; ball x, y, vx, vy (m, rad, m/s).
    pub fn to_text(&self) -> String {
        let r = self.robot_world;
        let b = self.ball;
        format!(
            "robot={},{},{};ball={},{};velocity={},{}",
            r.x_m,
            r.y_m,
            r.theta_rad,
            b.position_world.x,
            b.position_world.y,
            b.velocity_world_mps.x,
            b.velocity_world_mps.y
        )
    }
}

/// The ball sensor of the world: after each status cycle, the ball's
/// position in the robot frame (from the plant's true pose). The world sees
/// the field too: between two cycles it applies the task's step outcome
/// ([`lfd_task::ball::kinematics::step_outcome`]) to the true robot and the
/// ball, and raises the stop flag once the ball or the robot has left the
/// field. An interception is the core's to see (its own test, on odometry
/// and the millimetre readings of the latest cycle); the score is the
/// task's metrics on the true poses at the runtime's steps, which may
/// differ from the core's view on a near miss within the 1 cm radius
/// (counted by the study, not hidden).
#[derive(Debug, Clone)]
pub struct BallSensor {
    ball: Ball,
    /// When the ball starts to roll (ns after the bus's start); `None`: it
    /// rests until the world sets it (a demonstration starts when the
    /// recorder has heard the robot and the ball).
    rolls_from_ns: Rc<Cell<Option<u64>>>,
    /// Robot and ball at the previous cycle (true, world frame).
    last: Option<(Point2<f64>, Point2<f64>)>,
    /// Readings sent, for tests and diagnostics.
    pub readings: u64,
    /// How the world saw the run end, if it did.
    pub outcome: Option<StepOutcome>,
}

impl BallSensor {
    /// The sensor of an episode starting at `start`, whose ball rolls from
    /// `rolls_from_ns` after the bus's start once that is set.
    pub fn new(start: &BallStart, rolls_from_ns: Rc<Cell<Option<u64>>>) -> Self {
        Self {
            ball: start.ball,
            rolls_from_ns,
            last: None,
            readings: 0,
            outcome: None,
        }
    }

    /// The ball's world position at `offset_ns` after the bus's start.
    pub fn ball_at(&self, offset_ns: u64) -> Point2<f64> {
        let Some(from_ns) = self.rolls_from_ns.get() else {
            return self.ball.position_world;
        };
        let rolled_s = offset_ns.saturating_sub(from_ns) as f64 * 1e-9;
        // Finite by construction: a checked ball and a finite time.
        self.ball
            .position_after(rolled_s)
            .unwrap_or(self.ball.position_world)
    }
}

impl SensorNode for BallSensor {
    fn after_cycle(
        &mut self,
        offset_ns: u64,
        true_pose: Pose2,
        stop: &Cell<bool>,
    ) -> Option<CanFrame> {
        let ball = self.ball_at(offset_ns);
        let robot = Point2::new(true_pose.x_m, true_pose.y_m);
        let (robot_before, ball_before) = self.last.unwrap_or((robot, ball));
        self.last = Some((robot, ball));
        if self.outcome.is_none()
            && let Ok((outcome, _)) = step_outcome(robot_before, robot, ball_before, ball)
            && matches!(
                outcome,
                StepOutcome::BallLeftWorld | StepOutcome::RobotLeftWorld
            )
        {
            self.outcome = Some(outcome);
            stop.set(true);
        }
        let in_robot = Isometry2::new(Vector2::new(robot.x, robot.y), true_pose.theta_rad)
            .inverse_transform_point(&ball);
        self.readings += 1;
        // Within the field both points lie in a 5 m square: in range.
        ball_frame(BallReading::Seen([in_robot.x, in_robot.y]))
    }
}

/// The hand-written teacher of the study
/// ([`lfd_task::ball::teacher::teacher_action`]) as a predictor, so that it
/// drives an execution through the runtime's loop like a policy: the
/// teacher's reference success in this world.
#[derive(Debug, Clone, Copy, Default)]
pub struct TeacherPredictor;

impl Predictor for TeacherPredictor {
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        let Ok(z6) = <[f64; 6]>::try_from(z) else {
            return Err(lfd_policy::Error::DimensionMismatch {
                what: "ball-interception observation",
                expected: 6,
                found: z.len(),
            });
        };
        // The teacher refuses only a non-finite observation, which the core
        // never passes on (it stops first).
        let action = teacher_action(&z6).map_err(|_| lfd_policy::Error::DimensionMismatch {
            what: "finite ball-interception observation",
            expected: 6,
            found: z.len(),
        })?;
        Ok(programmed_prediction(action))
    }
}

/// The hand-written teacher driving a demonstration: each step it adds
/// [`teacher_action`]'s changes of speed to the command it sent last (zero
/// at the start) and sends that, within thesis line 640's speeds, as the
/// thesis's programmed teacher "able to select changes in rotational and
/// translational speed" (line 646).
#[derive(Debug, Clone, Copy, Default)]
pub struct BallTeacher {
    commanded: (f64, f64),
}

impl Controller for BallTeacher {
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        let z: [f64; 6] = input.z.try_into().map_err(|_| ControlError {
            message: format!(
                "a ball-interception observation has 6 values, not {}",
                input.z.len()
            ),
        })?;
        let [dv, domega] = teacher_action(&z).map_err(|e| ControlError {
            message: e.to_string(),
        })?;
        let v = (self.commanded.0 + dv).clamp(0.0, V_MAX_MPS);
        let omega = (self.commanded.1 + domega).clamp(-OMEGA_MAX_RADPS, OMEGA_MAX_RADPS);
        self.commanded = (v, omega);
        Ok(ControlOutput::command(MotionCommand {
            velocity_mps: v,
            turn_radps: omega,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfd_rmp::TURN_COMMAND_LIMIT_COUNTS;
    use lfd_rmp::sensor::decode_ball;
    use lfd_task::ball::kinematics::{DOMEGA_MAX_RADPS2, DV_MAX_MPS2};

    #[test]
    fn starts_are_seeded_uniform_and_in_the_field() {
        let a = BallStart::draw(7, 3).expect("start");
        assert_eq!(a, BallStart::draw(7, 3).expect("start"));
        assert_ne!(a, BallStart::draw(7, 4).expect("start"));
        assert_ne!(a, BallStart::draw(8, 3).expect("start"));
        for i in 0..200 {
            let s = BallStart::draw(1, i).expect("start");
            let r = s.robot_world;
            assert!(lfd_task::ball::kinematics::in_world_bounds(Point2::new(
                r.x_m, r.y_m
            )));
            assert!(r.theta_rad.abs() <= std::f64::consts::PI);
            assert!(s.ball.in_bounds());
            let v = s.ball.velocity_world_mps;
            assert!((-2.5..=0.0).contains(&v.x) && (-2.5..=0.0).contains(&v.y));
        }
        assert!(a.to_text().starts_with("robot="), "{}", a.to_text());
    }

    #[test]
    fn the_profile_reaches_the_thesis_speeds_on_the_wire() {
        let p = RobotProfile::builtin(BALL_PROFILE_NAME).expect("shipped");
        assert_eq!(p, ball_profile());
        assert_eq!(p.name, BALL_PROFILE_NAME);
        // The task's limits (thesis line 640), one source with the profile.
        assert_eq!(p.max_speed_mps, V_MAX_MPS);
        assert_eq!(p.max_accel_mps2, DV_MAX_MPS2);
        assert_eq!(p.max_turn_rate_radps, OMEGA_MAX_RADPS);
        assert_eq!(p.max_turn_accel_radps2, DOMEGA_MAX_RADPS2);
        let full_turn = f64::from(TURN_COMMAND_LIMIT_COUNTS) / p.turn_command_counts_per_radps;
        assert!((full_turn - 3.0).abs() < 1e-12);
        let full_v =
            f64::from(lfd_rmp::VELOCITY_COMMAND_LIMIT_COUNTS) / p.velocity_command_counts_per_mps;
        assert!(full_v >= 2.0, "{full_v}");
        assert_eq!((p.max_speed_mps, p.max_accel_mps2), (2.0, 3.0));
        assert_eq!((p.max_turn_rate_radps, p.max_turn_accel_radps2), (3.0, 7.0));
    }

    #[test]
    fn the_sensor_reports_the_rolling_ball_in_the_robot_frame_and_stops_off_the_field() {
        let start = BallStart {
            robot_world: Pose2 {
                x_m: 1.0,
                y_m: 1.0,
                theta_rad: std::f64::consts::FRAC_PI_2,
            },
            ball: Ball::new(Point2::new(1.0, 3.0), Vector2::new(-1.0, 0.0)).expect("ball"),
        };
        let mut sensor = BallSensor::new(&start, Rc::new(Cell::new(Some(BALL_ROLLS_FROM_NS))));
        let stop = Cell::new(false);
        let pose = start.robot_world;
        // Before the first step the ball rests: 2 m straight ahead.
        let f = sensor.after_cycle(10_000_000, pose, &stop).expect("frame");
        let Some(BallReading::Seen([px, py])) = decode_ball(&f) else {
            panic!("a reading");
        };
        let p = Point2::new(px, py);
        assert!((p.x - 2.0).abs() < 1e-3 && p.y.abs() < 1e-3, "{p:?}");
        // One step after it starts to roll, it has moved 1/30 m to -x: to
        // the robot's left (the robot faces +y).
        let t = BALL_ROLLS_FROM_NS + 33_333_333;
        let b = sensor.ball_at(t);
        assert!((b.x - (1.0 - 1.0 / 30.0)).abs() < 1e-6, "{b:?}");
        let f = sensor.after_cycle(t, pose, &stop).expect("frame");
        let Some(BallReading::Seen([px, py])) = decode_ball(&f) else {
            panic!("a reading");
        };
        let p = Point2::new(px, py);
        assert!((p.y - 1.0 / 30.0).abs() < 1e-3, "{p:?}");
        assert!(!stop.get());
        // The ball rolls off the field at x < 0 after about 1.05 s.
        let off = sensor.after_cycle(BALL_ROLLS_FROM_NS + 1_200_000_000, pose, &stop);
        assert!(off.is_some());
        assert!(stop.get());
        assert_eq!(sensor.outcome, Some(StepOutcome::BallLeftWorld));
    }
}
