//! The simplified racetrack world of the Demonstration Weight Learning study
//! (thesis 7.2.1.1, lines 1788-1794; ALGORITHMS 10.5; the set-up choices in
//! ARCHITECTURE.md, "The racetrack studies: set-up").
//!
//! The robot is the simulated RMP with the built-in `track-sim` profile (the
//! thesis's per-step bounds on the wire) on a track from a track file
//! (`lfd-track`), started on the centreline at the track's start, heading
//! along it, at rest. Its three range-finders ([`RangeSensor`], a
//! [`SensorNode`] on the plant bus) measure from the true pose to the
//! borders moved in by the robot's radius, with 5 % Gaussian noise on each
//! range, and send one 0x7B1 frame (`lfd_rmp::sensor`) after every status
//! cycle; the world stops the run when the robot leaves the inset track
//! (the finish line is the task's success, which the core sees on
//! odometry; the score is the task's metrics on the true poses, which may
//! differ from the core's view by the odometry's drift). The 5 % noise on the executed speed and heading
//! is the plant's per-wheel slip, with a standard deviation of 5 % of each
//! wheel's travel over one 30 Hz step ([`track_noise`]).
//!
//! The runtime's states are in its odometry frame, which starts at the
//! track's start pose: the task context carries the track and that pose
//! (`TaskContext::world_from_odometry`), and the execution's log carries
//! both (`RunConfig::track`, `RunConfig::field_origin`), so a replay judges
//! the same finish line.

use std::cell::Cell;
use std::sync::Arc;

use lfd_control::{EndRule, Predictor};
use lfd_policy::Prediction;
use lfd_rmp::sensor::{RangeReading, border_cubic_frame, range_frame};
use lfd_rmp::{CanFrame, Pose2, RobotProfile};
use lfd_rmp_sim::{CYCLE_NS, NoiseConfig, SeededRng, SensorNode, derive_seed};
use lfd_task::CONTROL_PERIOD_S;
use lfd_task::racetrack::{
    CAMERA_HISTORY_STEPS, DTHETA_MAX_PER_STEP_RAD, FINISH_TOLERANCE_M, RANGE_DIRECTIONS_RAD,
    RANGE_MAX_M, RacetrackCamera, RacetrackRanges, TRACK_INSET_M, V_MAX_MPS, V_MIN_MPS,
    fit_border_cubic,
};
use lfd_track::{Border, THESIS_CAMERA_FOV_RAD, THESIS_CAMERA_RANGE_M, Track};

use crate::reference::programmed_prediction;
use crate::{Error, PositioningWorld, WorldConfig};

/// The name of the racetrack world's simulated robot profile.
pub const TRACK_PROFILE_NAME: &str = "track-sim";

/// Longest racetrack execution, s (ARCHITECTURE set-up: 60 s).
pub const TRACK_EXECUTION_MAX_DURATION_S: f64 = 60.0;

/// A racetrack execution ends at the finish line.
pub const TRACK_EXECUTION_END_RULE: EndRule = EndRule::OnSuccess;

/// Relative standard deviation of the noise on each range, on the
/// executed speed and on the heading (thesis line 1792).
pub const TRACK_NOISE_FRAC: f64 = 0.05;

/// The simulated robot of the racetrack world: the built-in profile
/// [`TRACK_PROFILE_NAME`] (`crates/lfd-rmp/profiles/`).
pub fn track_profile() -> Result<RobotProfile, Error> {
    builtin_profile(
        TRACK_PROFILE_NAME,
        RacetrackRanges::NAME,
        "the built-in track-sim profile does not parse",
    )
}

/// The built-in profile `name` of a racetrack world, refused as `task`'s.
fn builtin_profile(name: &str, task: &str, reason: &'static str) -> Result<RobotProfile, Error> {
    RobotProfile::builtin(name).map_err(|_| Error::UnsupportedTask {
        task: task.to_owned(),
        reason,
    })
}

/// Per-wheel slip whose standard deviation over one 30 Hz step is
/// `frac_per_step` of the wheel's travel (the plant draws slip per 10 ms
/// cycle, independently, so the per-cycle deviation is that times the
/// square root of the cycles in a step), and no other noise.
fn step_slip_noise(frac_per_step: f64) -> NoiseConfig {
    let cycles_per_step = CONTROL_PERIOD_S / (CYCLE_NS as f64 * 1e-9);
    NoiseConfig {
        wheel_slip_frac: frac_per_step * cycles_per_step.sqrt(),
        ..NoiseConfig::OFF
    }
}

/// A sensor's relative noise: `frac` when it is finite and positive, else
/// none.
fn noise_or_none(frac: f64) -> f64 {
    if frac.is_finite() && frac > 0.0 {
        frac
    } else {
        0.0
    }
}

/// The plant noise of the racetrack world: per-wheel slip whose standard
/// deviation over one 30 Hz step is [`TRACK_NOISE_FRAC`] of the wheel's
/// travel ([`step_slip_noise`]); no other noise (the thesis names none).
pub fn track_noise() -> NoiseConfig {
    step_slip_noise(TRACK_NOISE_FRAC)
}

impl WorldConfig {
    /// The simplified racetrack world: [`track_profile`], [`track_noise`],
    /// the task `racetrack-ranges`.
    pub fn racetrack_ranges() -> Result<Self, Error> {
        Ok(Self {
            profile: track_profile()?,
            noise: track_noise(),
            task: RacetrackRanges::NAME.to_owned(),
            ..Self::positioning()
        })
    }
}

/// The name of the chapter 6 racetrack world's simulated robot profile.
pub const CAMERA_PROFILE_NAME: &str = "camera-sim";

/// The simulated robot of the chapter 6 racetrack world: the built-in
/// profile [`CAMERA_PROFILE_NAME`] (`crates/lfd-rmp/profiles/`).
pub fn camera_profile() -> Result<RobotProfile, Error> {
    builtin_profile(
        CAMERA_PROFILE_NAME,
        RacetrackCamera::NAME,
        "the built-in camera-sim profile does not parse",
    )
}

/// The plant noise of the chapter 6 racetrack world: per-wheel slip whose
/// standard deviation over one 30 Hz step is [`CAMERA_NOISE_FRAC`] of the
/// wheel's travel (thesis line 1424: 1 % on "robot position updates";
/// [`step_slip_noise`]).
pub fn camera_noise() -> NoiseConfig {
    step_slip_noise(CAMERA_NOISE_FRAC)
}

impl WorldConfig {
    /// The chapter 6 racetrack world: [`camera_profile`], [`camera_noise`],
    /// the task `racetrack-camera`.
    pub fn racetrack_camera() -> Result<Self, Error> {
        Ok(Self {
            profile: camera_profile()?,
            noise: camera_noise(),
            task: RacetrackCamera::NAME.to_owned(),
            ..Self::positioning()
        })
    }
}

impl PositioningWorld {
    /// The world running the chapter 6 racetrack
    /// ([`WorldConfig::racetrack_camera`]).
    pub fn racetrack_camera() -> Result<Self, Error> {
        Self::new(WorldConfig::racetrack_camera()?)
    }

    /// The world running the simplified racetrack
    /// ([`WorldConfig::racetrack_ranges`]).
    pub fn racetrack_ranges() -> Result<Self, Error> {
        Self::new(WorldConfig::racetrack_ranges()?)
    }

    /// Whether this world drives racetracks.
    pub fn drives_tracks(&self) -> bool {
        is_track_task(&self.config().task)
    }
}

/// Whether `task` drives racetracks: `racetrack-ranges` (range-finders)
/// or `racetrack-camera` (the camera).
pub fn is_track_task(task: &str) -> bool {
    task == RacetrackRanges::NAME || task == RacetrackCamera::NAME
}

/// Where a track episode starts: the track's start pose (first centreline
/// point, heading along the first segment).
pub fn track_start_pose(track: &Track) -> Pose2 {
    let (p, theta) = track.start_pose();
    Pose2 {
        x_m: p[0],
        y_m: p[1],
        theta_rad: theta,
    }
}

/// A pose of a racetrack run's odometry frame in its track's frame. The
/// runtime's odometry starts at the robot's start pose, and every racetrack
/// episode starts at its track's start pose ([`track_start_pose`]): the
/// review and the report draw a run on its track through this.
pub fn odometry_on_track(track: &Track, odometry: Pose2) -> Pose2 {
    let s = track_start_pose(track);
    let (sin, cos) = s.theta_rad.sin_cos();
    Pose2 {
        x_m: s.x_m + cos * odometry.x_m - sin * odometry.y_m,
        y_m: s.y_m + sin * odometry.x_m + cos * odometry.y_m,
        theta_rad: lfd_task::wrap_angle(s.theta_rad + odometry.theta_rad),
    }
}

/// How the world saw a racetrack run end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackOutcome {
    /// The robot reached the finish line on the track.
    Finished,
    /// The robot left the (inset) track.
    LeftTrack,
    /// The robot stopped moving (the chapter 6 racetrack, thesis line
    /// 1420).
    Stopped,
}

impl TrackOutcome {
    /// The outcome as a demonstration's end reason names it.
    pub fn as_text(self) -> &'static str {
        match self {
            Self::Finished => "finished",
            Self::LeftTrack => "left_track",
            Self::Stopped => "stopped",
        }
    }
}

/// The three range-finders of the world (module documentation).
#[derive(Debug, Clone)]
pub struct RangeSensor {
    track: Arc<Track>,
    rng: SeededRng,
    noise_frac: f64,
    /// Readings sent, for tests and diagnostics.
    pub readings: u64,
    /// How the world saw the run end, if it did: off the track (which
    /// stops it), or past the finish line on the true pose.
    pub outcome: Option<TrackOutcome>,
}

impl RangeSensor {
    /// The range-finders of an episode on `track`, with multiplicative
    /// Gaussian noise of relative deviation `noise_frac` (the study's is
    /// [`TRACK_NOISE_FRAC`]; not finite or negative: none), seeded by
    /// `seed` (the episode's).
    pub fn new(track: Arc<Track>, seed: u64, noise_frac: f64) -> Self {
        Self {
            track,
            noise_frac: noise_or_none(noise_frac),
            rng: SeededRng::new(derive_seed(seed, "range-finders", 0), 0),
            readings: 0,
            outcome: None,
        }
    }

    /// The noiseless reading from `pose` (world frame): each finder's range
    /// to the first inset border within [`RANGE_MAX_M`] (that range when it
    /// sees none), and the border the centre one sees.
    pub fn exact_reading(track: &Track, pose: Pose2) -> RangeReading {
        let mut ranges_m = [RANGE_MAX_M; 3];
        let mut centre = None;
        for (k, dir) in RANGE_DIRECTIONS_RAD.iter().enumerate() {
            if let Some(hit) = track.range_m(
                [pose.x_m, pose.y_m],
                pose.theta_rad + dir,
                RANGE_MAX_M,
                TRACK_INSET_M,
            ) {
                ranges_m[k] = hit.range_m;
                if k == 1 {
                    centre = Some(hit.border == Border::Right);
                }
            }
        }
        RangeReading {
            ranges_m,
            centre_sees_right_border: centre,
        }
    }
}

/// How a racetrack run ends on its true pose: off the (inset) track stops
/// it; past the finish line it is finished (the core ends it there, on
/// odometry, as it ends a ball run on the interception it sees), and a run
/// past the finish that the core did not see end (odometry drift) is
/// stopped when it leaves the track beyond it, still finished: the
/// thesis's execution ends at the finish (line 1788). Shared by the
/// range-finders and the camera, the world's two track sensors.
fn judge_track(
    track: &Track,
    outcome: &mut Option<TrackOutcome>,
    true_pose: Pose2,
    stop: &Cell<bool>,
) {
    if let Some((progress_m, inside)) =
        RacetrackRanges::on_track(nalgebra::Point2::new(true_pose.x_m, true_pose.y_m), track)
    {
        match *outcome {
            None if !inside => {
                *outcome = Some(TrackOutcome::LeftTrack);
                stop.set(true);
            }
            None if progress_m >= track.length_m() - FINISH_TOLERANCE_M => {
                *outcome = Some(TrackOutcome::Finished);
            }
            Some(TrackOutcome::Finished) if !inside => stop.set(true),
            _ => {}
        }
    }
}

impl SensorNode for RangeSensor {
    fn after_cycle(
        &mut self,
        _offset_ns: u64,
        true_pose: Pose2,
        stop: &Cell<bool>,
    ) -> Option<CanFrame> {
        judge_track(&self.track, &mut self.outcome, true_pose, stop);
        let mut r = Self::exact_reading(&self.track, true_pose);
        for range in &mut r.ranges_m {
            // Multiplicative noise, kept within what the frame carries.
            *range = (*range * (1.0 + self.rng.normal(self.noise_frac))).clamp(0.0, 65.0);
        }
        self.readings += 1;
        range_frame(r)
    }
}

/// Spacing of the border points the camera sees, m (ARCHITECTURE set-up:
/// standing for "one point per image pixel", thesis line 1424).
pub const CAMERA_POINT_SPACING_M: f64 = 0.05;

/// Relative standard deviation of the noise on each border point's
/// coordinates and on the robot's executed motion (thesis line 1424: 1 %).
pub const CAMERA_NOISE_FRAC: f64 = 0.01;

/// The chapter 6 robot stops moving, a failure (thesis line 1420), when
/// after it first moved it covers less than this speed times
/// [`STOPPED_WINDOW_S`] over that window (ARCHITECTURE set-up: 0.05 m/s
/// for 1 s).
pub const STOPPED_SPEED_MPS: f64 = 0.05;
/// See [`STOPPED_SPEED_MPS`].
pub const STOPPED_WINDOW_S: f64 = 1.0;

/// The forward camera of the chapter 6 racetrack (thesis 6.2.1.1): at 30 Hz
/// it images the inset borders' points within 130 degrees and 5 m of the
/// true pose ([`lfd_track::BorderSamples::visible_into`], points every
/// [`CAMERA_POINT_SPACING_M`]), each coordinate with multiplicative
/// Gaussian noise ([`CAMERA_NOISE_FRAC`]), and sends the cubic through the
/// points of this image and the 4 before it, carried into the present
/// frame by the poses it imaged from ([`lfd_task::racetrack::fit_border_cubic`]),
/// as one 0x7B2 frame ([`lfd_rmp::sensor::border_cubic_frame`]). Its vision
/// thus holds the recent past the thesis's robot fits (line 1450); the
/// control core gets the model, not the points, as from a lane camera.
/// It ends runs as the range-finders do, and also when the robot stops
/// moving ([`STOPPED_SPEED_MPS`]).
#[derive(Debug, Clone)]
pub struct CameraSensor {
    track: Arc<Track>,
    samples: lfd_track::BorderSamples,
    rng: SeededRng,
    noise_frac: f64,
    next_image_ns: u64,
    /// The recent images: the pose each was taken from, its points (robot
    /// frame then), oldest first; buffers reused.
    images: std::collections::VecDeque<(nalgebra::Isometry2<f64>, Vec<nalgebra::Point2<f64>>)>,
    seen: Vec<([f64; 2], lfd_track::Border)>,
    scratch: Vec<nalgebra::Point2<f64>>,
    /// Positions over the last [`STOPPED_WINDOW_S`], one per cycle.
    recent: std::collections::VecDeque<(u64, [f64; 2])>,
    moved: bool,
    /// Images taken, for tests and diagnostics.
    pub images_taken: u64,
    /// How the world saw the run end, if it did.
    pub outcome: Option<TrackOutcome>,
}

impl CameraSensor {
    /// The camera of an episode on `track`, noise of relative deviation
    /// `noise_frac` (not finite or negative: none), seeded by `seed`.
    pub fn new(track: Arc<Track>, seed: u64, noise_frac: f64) -> Self {
        let samples = track.border_samples(CAMERA_POINT_SPACING_M, TRACK_INSET_M);
        Self {
            track,
            samples,
            rng: SeededRng::new(derive_seed(seed, "camera", 0), 0),
            noise_frac: noise_or_none(noise_frac),
            next_image_ns: 0,
            images: std::collections::VecDeque::with_capacity(CAMERA_HISTORY_STEPS + 1),
            seen: Vec::new(),
            scratch: Vec::new(),
            recent: std::collections::VecDeque::new(),
            moved: false,
            images_taken: 0,
            outcome: None,
        }
    }

    /// Whether the robot has stopped moving after it first moved.
    fn stopped(&mut self, offset_ns: u64, p: [f64; 2]) -> bool {
        let window_ns = (STOPPED_WINDOW_S * 1e9) as u64;
        self.recent.push_back((offset_ns, p));
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| offset_ns.saturating_sub(*t) > window_ns)
        {
            self.recent.pop_front();
        }
        let Some(&(t0, p0)) = self.recent.front() else {
            return false;
        };
        let span_s = offset_ns.saturating_sub(t0) as f64 * 1e-9;
        let d = ((p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2)).sqrt();
        // Slower than the threshold over the window seen so far.
        let slow = d < STOPPED_SPEED_MPS * span_s.max(CYCLE_NS as f64 * 1e-9);
        if !slow {
            self.moved = true;
        }
        let full = span_s + CYCLE_NS as f64 * 1e-9 >= STOPPED_WINDOW_S;
        self.moved && full && slow
    }
}

impl SensorNode for CameraSensor {
    fn after_cycle(
        &mut self,
        offset_ns: u64,
        true_pose: Pose2,
        stop: &Cell<bool>,
    ) -> Option<CanFrame> {
        judge_track(&self.track, &mut self.outcome, true_pose, stop);
        if self.outcome.is_none() && self.stopped(offset_ns, [true_pose.x_m, true_pose.y_m]) {
            self.outcome = Some(TrackOutcome::Stopped);
            stop.set(true);
        }
        if offset_ns < self.next_image_ns {
            return None;
        }
        self.next_image_ns = offset_ns + (CONTROL_PERIOD_S * 1e9).round() as u64;
        let world_from_robot = nalgebra::Isometry2::new(
            nalgebra::Vector2::new(true_pose.x_m, true_pose.y_m),
            true_pose.theta_rad,
        );
        self.samples.visible_into(
            [true_pose.x_m, true_pose.y_m],
            true_pose.theta_rad,
            THESIS_CAMERA_FOV_RAD,
            THESIS_CAMERA_RANGE_M,
            &mut self.seen,
        );
        let mut points = if self.images.len() >= CAMERA_HISTORY_STEPS {
            self.images.pop_front().map(|(_, p)| p).unwrap_or_default()
        } else {
            Vec::new()
        };
        points.clear();
        for &([x, y], _) in &self.seen {
            let nx = x * (1.0 + self.rng.normal(self.noise_frac));
            let ny = y * (1.0 + self.rng.normal(self.noise_frac));
            points.push(nalgebra::Point2::new(nx, ny));
        }
        self.images.push_back((world_from_robot, points));
        self.images_taken += 1;
        let cubic = fit_border_cubic(
            RacetrackCamera::NAME,
            &world_from_robot,
            self.images.iter().map(|(pose, p)| (pose, p.as_slice())),
            &mut self.scratch,
        )
        .ok()?;
        border_cubic_frame(cubic)
    }
}

/// A programmed reference driver for the racetrack (not the study's
/// teacher): it steers to balance the left and right ranges and slows down
/// when the centre range is short. It sees only the task's observation, as
/// a policy would. The world's tests run it to check the world; the study's
/// teachers drive through the teleop keys.
#[derive(Debug, Clone, Copy)]
pub struct CentringDriver {
    /// Cruise speed, m/s.
    pub cruise_mps: f64,
    /// Heading change per step per metre of left-right imbalance, rad/m.
    pub gain_rad_per_m: f64,
}

impl Default for CentringDriver {
    fn default() -> Self {
        Self {
            cruise_mps: 0.6,
            gain_rad_per_m: 0.08,
        }
    }
}

impl CentringDriver {
    /// Its action for a racetrack observation (`[left, centre, right,
    /// ratio, flag]`): target speed, heading change per step.
    pub fn action(&self, z: &[f64]) -> [f64; 2] {
        let [left, centre, right, ..] = z else {
            return [0.0, 0.0];
        };
        // Towards the side with more room, harder when the track ahead
        // is close (a bend).
        let ahead = (1.0 - centre / RANGE_MAX_M).clamp(0.0, 1.0);
        let turn = self.gain_rad_per_m * (left - right) * (1.0 + 2.0 * ahead);
        let v = self.cruise_mps * (0.5 + 0.5 * (centre / 2.0).min(1.0));
        [
            v.clamp(V_MIN_MPS, V_MAX_MPS),
            turn.clamp(-DTHETA_MAX_PER_STEP_RAD, DTHETA_MAX_PER_STEP_RAD),
        ]
    }
}

impl Predictor for CentringDriver {
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        if z.len() != 5 || z.iter().any(|v| !v.is_finite()) {
            return Err(lfd_policy::Error::DimensionMismatch {
                what: "racetrack observation (5 finite values)",
                expected: 5,
                found: z.len(),
            });
        }
        Ok(programmed_prediction(self.action(z)))
    }
}
