//! The programmed demonstration teacher of the racetracks: drives along a
//! track the way a person at the keyboard would (thesis 7.2.1.1, line 1794:
//! "teacher commands indicating to (in/de)crease linear speed or
//! (in/de)crease heading"; ALGORITHMS section 11), through `lfd-rmp`'s
//! [`IncrementalTeleop`] and nothing else, with the positioning teacher's
//! timing: at most one key per look, 100 to 300 ms between presses, a
//! reaction delay of 150 to 300 ms and a jitter on what it sees.
//!
//! What it sees is what a person beside the track sees: the robot (its
//! true pose, as it was a reaction delay ago) and the track. Its strategy
//! is simple and suboptimal, set before any racetrack result existed
//! (ARCHITECTURE, "The racetrack studies: set-up"): it steers toward the
//! centreline point [`LOOKAHEAD_M`] ahead of where the robot is along the
//! track, by a seeded gain, and holds a seeded cruise speed, slowing down
//! as the turn it wants grows. It never ends a demonstration itself: the
//! world ends it at the finish line or off the track.

use std::sync::Arc;

use lfd_rmp::{IncrementalTeleop, RobotProfile, TeleopKey};
use lfd_rmp_sim::SeededRng;
use lfd_task::wrap_angle;
use lfd_track::Track;

use crate::Error;
use crate::teachers::demonstration::{
    DemonstrationTeacherConfig, KeyPress, Sightings, key_toward, validate,
};
use crate::world::{ControlError, ControlInput, ControlOutput, Controller};

/// How far ahead along the centreline the teacher aims, m (project choice:
/// about half the width of a 1.5 m radius bend's chord at teaching speeds).
pub const LOOKAHEAD_M: f64 = 0.8;

/// At this wanted turn rate (rad/s) the teacher has slowed to half its
/// cruise speed.
pub const HALF_SPEED_TURN_RADPS: f64 = 1.0;

/// The racetrack teacher (module documentation). One instance drives one
/// demonstration.
#[derive(Debug, Clone)]
pub struct TrackTeacher {
    config: DemonstrationTeacherConfig,
    track: Arc<Track>,
    teleop: IncrementalTeleop,
    rng: SeededRng,
    cruise_mps: f64,
    gain: f64,
    next_look_s: f64,
    seen: Sightings,
    keys: Vec<KeyPress>,
}

impl TrackTeacher {
    /// A teacher for `track` on a robot with `profile`, seeded: its cruise
    /// speed and steering gain are drawn from `config`'s ranges.
    pub fn new(
        config: DemonstrationTeacherConfig,
        profile: &RobotProfile,
        track: Arc<Track>,
        seed: u64,
    ) -> Result<Self, Error> {
        let teleop = IncrementalTeleop::for_profile(profile, config.increments)
            .map_err(|source| Error::Teleop { source })?;
        validate(&config)?;
        let mut rng = SeededRng::new(seed, 0x7472_6163);
        let cruise_mps = rng.uniform(config.cruise_speed_mps[0], config.cruise_speed_mps[1]);
        let gain = rng.uniform(config.steer_gain[0], config.steer_gain[1]);
        Ok(Self {
            config,
            track,
            teleop,
            rng,
            cruise_mps,
            gain,
            next_look_s: 0.0,
            seen: Sightings::default(),
            keys: Vec::new(),
        })
    }

    /// The teacher's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// Keys pressed so far.
    pub fn keys(&self) -> &[KeyPress] {
        &self.keys
    }

    /// The key to press at a look, if any.
    fn decide(&mut self, t: f64) -> Option<TeleopKey> {
        let [dlo, dhi] = self.config.reaction_delay_s;
        let delay = self.rng.uniform(dlo, dhi);
        let mut pose = self.seen.at(t - delay)?;
        pose.x_m += self.rng.normal(self.config.look_jitter_m);
        pose.y_m += self.rng.normal(self.config.look_jitter_m);
        pose.theta_rad += self.rng.normal(self.config.look_jitter_rad);
        let along = self.track.project([pose.x_m, pose.y_m])?;
        let aim = self.track.point_at(along.progress_m + LOOKAHEAD_M)?;
        let bearing = wrap_angle((aim[1] - pose.y_m).atan2(aim[0] - pose.x_m) - pose.theta_rad);
        let max_turn = self.config.max_turn_radps;
        let w = (self.gain * bearing).clamp(-max_turn, max_turn);
        let v = self.cruise_mps / (1.0 + w.abs() / HALF_SPEED_TURN_RADPS);
        key_toward(self.config.increments, self.teleop.setpoint(), v, w)
    }
}

impl Controller for TrackTeacher {
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        let t = input.time_s;
        self.seen.see(t, input.true_pose);
        if t + 1e-9 >= self.next_look_s {
            match self.decide(t) {
                Some(key) => {
                    self.teleop.press(key);
                    self.keys.push(KeyPress { time_s: t, key });
                    let [lo, hi] = self.config.key_interval_s;
                    self.next_look_s = t + self.rng.uniform(lo, hi);
                }
                None => self.next_look_s = t + self.config.look_interval_s,
            }
        }
        Ok(ControlOutput::command(self.teleop.setpoint()))
    }
}
