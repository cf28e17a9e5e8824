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
use lfd_rmp::sensor::{RangeReading, range_frame};
use lfd_rmp::{CanFrame, Pose2, RobotProfile};
use lfd_rmp_sim::{CYCLE_NS, NoiseConfig, SeededRng, SensorNode, derive_seed};
use lfd_task::CONTROL_PERIOD_S;
use lfd_task::racetrack::{
    DTHETA_MAX_PER_STEP_RAD, FINISH_TOLERANCE_M, RANGE_DIRECTIONS_RAD, RANGE_MAX_M,
    RacetrackRanges, TRACK_INSET_M, V_MAX_MPS, V_MIN_MPS,
};
use lfd_track::{Border, Track};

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
    RobotProfile::builtin(TRACK_PROFILE_NAME).map_err(|_| Error::UnsupportedTask {
        task: RacetrackRanges::NAME.to_owned(),
        reason: "the built-in track-sim profile does not parse",
    })
}

/// The plant noise of the racetrack world: per-wheel slip whose standard
/// deviation over one 30 Hz step is [`TRACK_NOISE_FRAC`] of the wheel's
/// travel (the plant draws slip per 10 ms cycle, independently, so the
/// per-cycle deviation is that times the square root of the cycles in a
/// step); no other noise (the thesis names none).
pub fn track_noise() -> NoiseConfig {
    let cycles_per_step = CONTROL_PERIOD_S / (CYCLE_NS as f64 * 1e-9);
    NoiseConfig {
        wheel_slip_frac: TRACK_NOISE_FRAC * cycles_per_step.sqrt(),
        ..NoiseConfig::OFF
    }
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

impl PositioningWorld {
    /// The world running the simplified racetrack
    /// ([`WorldConfig::racetrack_ranges`]).
    pub fn racetrack_ranges() -> Result<Self, Error> {
        Self::new(WorldConfig::racetrack_ranges()?)
    }

    /// Whether this world drives racetracks.
    pub fn drives_tracks(&self) -> bool {
        self.config().task == RacetrackRanges::NAME
    }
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

/// How the world saw a racetrack run end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackOutcome {
    /// The robot reached the finish line on the track.
    Finished,
    /// The robot left the (inset) track.
    LeftTrack,
}

impl TrackOutcome {
    /// The outcome as a demonstration's end reason names it.
    pub fn as_text(self) -> &'static str {
        match self {
            Self::Finished => "finished",
            Self::LeftTrack => "left_track",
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
            noise_frac: if noise_frac.is_finite() && noise_frac > 0.0 {
                noise_frac
            } else {
                0.0
            },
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

impl SensorNode for RangeSensor {
    fn after_cycle(
        &mut self,
        _offset_ns: u64,
        true_pose: Pose2,
        stop: &Cell<bool>,
    ) -> Option<CanFrame> {
        if let Some((progress_m, inside)) = RacetrackRanges::on_track(
            nalgebra::Point2::new(true_pose.x_m, true_pose.y_m),
            &self.track,
        ) {
            // Leaving the track stops the run; the finish line is the
            // task's to see (the core ends on it, on odometry, as it ends a
            // ball run on the interception it sees). A run past the finish
            // that the core did not see end (odometry drift) is stopped
            // when it leaves the track beyond it, still finished: the
            // thesis's execution ends at the finish (line 1788).
            match self.outcome {
                None if !inside => {
                    self.outcome = Some(TrackOutcome::LeftTrack);
                    stop.set(true);
                }
                None if progress_m >= self.track.length_m() - FINISH_TOLERANCE_M => {
                    self.outcome = Some(TrackOutcome::Finished);
                }
                Some(TrackOutcome::Finished) if !inside => stop.set(true),
                _ => {}
            }
        }
        let mut r = Self::exact_reading(&self.track, true_pose);
        for range in &mut r.ranges_m {
            // Multiplicative noise, kept within what the frame carries.
            *range = (*range * (1.0 + self.rng.normal(self.noise_frac))).clamp(0.0, 65.0);
        }
        self.readings += 1;
        range_frame(r)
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
