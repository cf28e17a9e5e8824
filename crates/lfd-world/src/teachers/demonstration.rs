//! The programmed demonstration teacher: drives to a goal the way a person
//! at the keyboard would, through `lfd-rmp`'s [`IncrementalTeleop`] and
//! nothing else (ALGORITHMS section 11).
//!
//! What it is held to. It changes the setpoint only by key presses (up,
//! down, left, right in fixed increments, space to stop), at most one key
//! per "look", with 100 to 300 ms between presses. It judges the robot from
//! what a person in the room sees: the true pose, as it was a reaction
//! delay ago (150 to 300 ms), with a jitter on each look and a constant
//! misjudgement of where the goal mark is. Heading is judged at human
//! scale (issue 12, item 3): the teacher stops the final turn once the
//! heading looks within 0.25 rad of the goal's, and misjudges the goal
//! heading by a constant drawn per demonstration (0.2 rad standard
//! deviation), with 0.05 rad of jitter per look. The thesis gives no number
//! for its teleoperator's precision; it says heading was the hard part on
//! this robot and that more demonstration did not improve it (5.3.2.1),
//! which a person aligning by eye to a few degrees would not explain.
//! ARCHITECTURE.md, "Teachers and world", gives the reasoning. Its strategy is simple
//! and suboptimal, as the thesis's teleoperated demonstrations were: turn
//! on the spot toward the goal if it is far off to the side, drive toward
//! it steering by the bearing, slow down on the approach, stop near the
//! goal, turn on the spot to the goal heading, wait half a second, done.
//! Cruise speed and steering gain vary per demonstration (seeded), so
//! repeated demonstrations to one goal differ.

use std::collections::VecDeque;

use lfd_rmp::{IncrementalTeleop, MotionCommand, Pose2, RobotProfile, TeleopIncrements, TeleopKey};
use lfd_task::{angle_difference, wrap_angle};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::world::{ControlError, ControlInput, ControlOutput, Controller};
use lfd_rmp_sim::SeededRng;

/// How the teacher drives. Ranges `[lo, hi]` are drawn uniformly (per
/// demonstration or per look, as documented).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemonstrationTeacherConfig {
    /// Teacher id, recorded in `/episode` and on every point.
    pub name: String,
    /// Key increments.
    pub increments: TeleopIncrements,
    /// Time between two key presses (s), per press.
    pub key_interval_s: [f64; 2],
    /// When no key is needed, the next look comes this much later (s).
    pub look_interval_s: f64,
    /// Reaction delay (s), per look: the teacher acts on the robot as it
    /// was this long ago.
    pub reaction_delay_s: [f64; 2],
    /// Jitter of the judged position on each look (m, standard deviation).
    pub look_jitter_m: f64,
    /// Jitter of the judged heading on each look (rad).
    pub look_jitter_rad: f64,
    /// Constant misjudgement of the goal position (m, standard deviation,
    /// per demonstration and axis).
    pub goal_misjudgement_m: f64,
    /// Constant misjudgement of the goal heading (rad, per demonstration).
    pub goal_misjudgement_rad: f64,
    /// Cruise speed (m/s), per demonstration.
    pub cruise_speed_mps: [f64; 2],
    /// Steering gain (rad/s of turn per rad of bearing), per demonstration.
    pub steer_gain: [f64; 2],
    /// Largest turn rate the teacher asks for while driving (rad/s).
    pub max_turn_radps: f64,
    /// The deceleration the teacher plans the approach with (m/s^2): the
    /// wanted speed is `sqrt(2 * braking * remaining distance)`.
    pub braking_mps2: f64,
    /// Goals further off the heading than this are first turned to on the
    /// spot (rad).
    pub point_turn_bearing_rad: f64,
    /// The teacher stops when the robot is this close to the goal (m).
    pub arrive_radius_m: f64,
    /// ... and turns on the spot until the heading is this close (rad).
    pub heading_tolerance_rad: f64,
    /// Turn rate bounds of the on-the-spot turns (rad/s).
    pub spot_turn_radps: [f64; 2],
    /// Stillness held at the end before the teacher is done (s).
    pub settle_s: f64,
}

impl Default for DemonstrationTeacherConfig {
    fn default() -> Self {
        Self {
            name: "sim-teleop".to_owned(),
            increments: TeleopIncrements {
                dv_mps: 0.1,
                domega_radps: 0.2,
            },
            key_interval_s: [0.10, 0.25],
            look_interval_s: 0.1,
            reaction_delay_s: [0.15, 0.30],
            look_jitter_m: 0.01,
            look_jitter_rad: 0.05,
            goal_misjudgement_m: 0.04,
            goal_misjudgement_rad: 0.2,
            cruise_speed_mps: [0.7, 1.0],
            steer_gain: [1.2, 1.8],
            max_turn_radps: 1.0,
            braking_mps2: 0.6,
            point_turn_bearing_rad: 1.0,
            arrive_radius_m: 0.2,
            heading_tolerance_rad: 0.25,
            spot_turn_radps: [0.2, 1.0],
            settle_s: 0.5,
        }
    }
}

/// Where the teacher is in its drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DemonstrationPhase {
    /// Turning on the spot toward the goal.
    Orient,
    /// Driving toward the goal.
    Approach,
    /// Stopped the robot; waiting for it to come to rest.
    Brake,
    /// Turning on the spot to the goal heading.
    Align,
    /// Holding still before declaring the demonstration done.
    Settle,
    /// Done.
    Done,
}

/// One key press, as a teleop script line would have it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KeyPress {
    /// Time since the episode start (s).
    pub time_s: f64,
    /// The key.
    pub key: TeleopKey,
}

/// The programmed demonstration teacher (module documentation). One
/// instance drives one demonstration.
#[derive(Debug, Clone)]
pub struct DemonstrationTeacher {
    config: DemonstrationTeacherConfig,
    teleop: IncrementalTeleop,
    rng: SeededRng,
    cruise_mps: f64,
    gain: f64,
    goal_bias: [f64; 3],
    phase: DemonstrationPhase,
    phase_since_s: f64,
    next_look_s: f64,
    closest_m: f64,
    /// True poses seen, newest last (about the last second).
    seen: Sightings,
    keys: Vec<KeyPress>,
    end_s: Option<f64>,
}

impl DemonstrationTeacher {
    /// A teacher for one demonstration on a robot with `profile`, seeded.
    pub fn new(
        config: DemonstrationTeacherConfig,
        profile: &RobotProfile,
        seed: u64,
    ) -> Result<Self, Error> {
        let teleop = IncrementalTeleop::for_profile(profile, config.increments)
            .map_err(|source| Error::Teleop { source })?;
        validate(&config)?;
        let mut rng = SeededRng::new(seed, 0x6465_6d6f);
        let cruise_mps = rng.uniform(config.cruise_speed_mps[0], config.cruise_speed_mps[1]);
        let gain = rng.uniform(config.steer_gain[0], config.steer_gain[1]);
        let goal_bias = [
            rng.normal(config.goal_misjudgement_m),
            rng.normal(config.goal_misjudgement_m),
            rng.normal(config.goal_misjudgement_rad),
        ];
        Ok(Self {
            config,
            teleop,
            rng,
            cruise_mps,
            gain,
            goal_bias,
            phase: DemonstrationPhase::Orient,
            phase_since_s: 0.0,
            next_look_s: 0.0,
            closest_m: f64::INFINITY,
            seen: Sightings::default(),
            keys: Vec::new(),
            end_s: None,
        })
    }

    /// The teacher's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// The phase it is in.
    pub fn phase(&self) -> DemonstrationPhase {
        self.phase
    }

    /// Every key pressed, in order.
    pub fn keys(&self) -> &[KeyPress] {
        &self.keys
    }

    /// The drive as a teleop script (`lfd_rmp::TeleopScript` format): the
    /// same key presses at the same times, then `end`. Played through
    /// `lfd-teleop --script` it drives the same demonstration on a bus.
    pub fn script(&self) -> String {
        let mut s = format!(
            "# {} demonstration: {} key presses\n",
            self.config.name,
            self.keys.len()
        );
        for k in &self.keys {
            s.push_str(&format!("{:.3} key {}\n", k.time_s, k.key.name()));
        }
        if let Some(t) = self.end_s {
            s.push_str(&format!("{t:.3} end\n"));
        }
        s
    }

    fn press(&mut self, time_s: f64, key: TeleopKey) {
        self.teleop.press(key);
        self.keys.push(KeyPress { time_s, key });
        let [lo, hi] = self.config.key_interval_s;
        self.next_look_s = time_s + self.rng.uniform(lo, hi);
    }

    fn set_phase(&mut self, phase: DemonstrationPhase, time_s: f64) {
        self.phase = phase;
        self.phase_since_s = time_s;
    }

    /// Decides the key to press at a look, if any.
    fn decide(&mut self, input: &ControlInput<'_>) -> Option<TeleopKey> {
        let t = input.time_s;
        let [dlo, dhi] = self.config.reaction_delay_s;
        let delay = self.rng.uniform(dlo, dhi);
        let mut pose = self.seen.at(t - delay)?;
        pose.x_m += self.rng.normal(self.config.look_jitter_m);
        pose.y_m += self.rng.normal(self.config.look_jitter_m);
        pose.theta_rad += self.rng.normal(self.config.look_jitter_rad);
        let speed = self.seen.speed(t - delay);
        let turning = self.seen.turn_rate(t - delay);
        let gx = input.goal.x_m + self.goal_bias[0];
        let gy = input.goal.y_m + self.goal_bias[1];
        let gtheta = input.goal.theta_rad + self.goal_bias[2];
        let (dx, dy) = (gx - pose.x_m, gy - pose.y_m);
        let distance = dx.hypot(dy);
        let bearing = wrap_angle(dy.atan2(dx) - pose.theta_rad);
        let heading_error = angle_difference(gtheta, pose.theta_rad);
        let c = self.config.clone();
        let sp = self.teleop.setpoint();

        let (v_want, w_want) = match self.phase {
            DemonstrationPhase::Orient => {
                if distance < 2.0 * c.arrive_radius_m {
                    self.set_phase(DemonstrationPhase::Brake, t);
                    return self.stop_key(sp);
                }
                if bearing.abs() < 0.3 {
                    self.set_phase(DemonstrationPhase::Approach, t);
                    (0.0, self.gain * bearing)
                } else if self.keys.is_empty() && bearing.abs() < c.point_turn_bearing_rad {
                    // Close enough to the heading: drive off steering.
                    self.set_phase(DemonstrationPhase::Approach, t);
                    (0.0, self.gain * bearing)
                } else {
                    (0.0, spot_turn(bearing, &c))
                }
            }
            DemonstrationPhase::Approach => {
                self.closest_m = self.closest_m.min(distance);
                let passing =
                    distance < 3.0 * c.arrive_radius_m && distance > self.closest_m + 0.05;
                if distance < c.arrive_radius_m || passing {
                    self.set_phase(DemonstrationPhase::Brake, t);
                    return self.stop_key(sp);
                }
                let remaining = (distance - c.arrive_radius_m).max(0.0);
                let mut v = self
                    .cruise_mps
                    .min((2.0 * c.braking_mps2 * remaining).sqrt());
                if bearing.abs() > 0.8 {
                    v = v.min(0.2);
                }
                (
                    v,
                    (self.gain * bearing).clamp(-c.max_turn_radps, c.max_turn_radps),
                )
            }
            DemonstrationPhase::Brake => {
                if sp.velocity_mps != 0.0 || sp.turn_radps != 0.0 {
                    return self.stop_key(sp);
                }
                if speed < 0.03 && turning.abs() < 0.05 {
                    self.set_phase(DemonstrationPhase::Align, t);
                }
                (0.0, 0.0)
            }
            DemonstrationPhase::Align => {
                if heading_error.abs() < c.heading_tolerance_rad {
                    self.set_phase(DemonstrationPhase::Settle, t);
                    return self.stop_key(sp);
                }
                (0.0, spot_turn(heading_error, &c))
            }
            DemonstrationPhase::Settle => {
                if sp.velocity_mps != 0.0 || sp.turn_radps != 0.0 {
                    return self.stop_key(sp);
                }
                if speed < 0.03 && turning.abs() < 0.05 && t - self.phase_since_s >= c.settle_s {
                    self.set_phase(DemonstrationPhase::Done, t);
                }
                (0.0, 0.0)
            }
            DemonstrationPhase::Done => return None,
        };
        self.key_toward(sp, v_want, w_want)
    }

    /// Space if anything moves.
    fn stop_key(&self, sp: MotionCommand) -> Option<TeleopKey> {
        (sp.velocity_mps != 0.0 || sp.turn_radps != 0.0).then_some(TeleopKey::Space)
    }

    /// The one key that moves the setpoint toward `(v, w)`, if it is more
    /// than half an increment away in either dimension (the larger first).
    fn key_toward(&self, sp: MotionCommand, v: f64, w: f64) -> Option<TeleopKey> {
        key_toward(self.config.increments, sp, v, w)
    }
}

/// What a teacher has seen of the robot: its true poses by time, about the
/// last second of them, newest last.
#[derive(Debug, Clone, Default)]
pub(crate) struct Sightings(VecDeque<(f64, Pose2)>);

impl Sightings {
    /// The robot seen at `t_s`; older sightings than a second go.
    pub(crate) fn see(&mut self, t_s: f64, pose: Pose2) {
        self.0.push_back((t_s, pose));
        while self.0.front().is_some_and(|(t0, _)| t_s - *t0 > 1.0) {
            self.0.pop_front();
        }
    }

    /// The pose seen at `t_s` (the latest at or before it; the oldest kept
    /// if none).
    pub(crate) fn at(&self, t_s: f64) -> Option<Pose2> {
        self.0
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_s)
            .or_else(|| self.0.front())
            .map(|(_, p)| *p)
    }

    /// The speed seen (m/s, from the motion over the 0.2 s before `t_s`).
    pub(crate) fn speed(&self, t_s: f64) -> f64 {
        match (self.at(t_s), self.at(t_s - 0.2)) {
            (Some(a), Some(b)) => (a.x_m - b.x_m).hypot(a.y_m - b.y_m) / 0.2,
            _ => 0.0,
        }
    }

    /// The turn rate seen (rad/s, over the 0.2 s before `t_s`).
    pub(crate) fn turn_rate(&self, t_s: f64) -> f64 {
        match (self.at(t_s), self.at(t_s - 0.2)) {
            (Some(a), Some(b)) => angle_difference(a.theta_rad, b.theta_rad) / 0.2,
            _ => 0.0,
        }
    }
}

/// The one key that moves the setpoint `sp` toward `(v, w)`, if it is more
/// than half an increment away in either dimension (the larger first).
pub(crate) fn key_toward(
    inc: TeleopIncrements,
    sp: MotionCommand,
    v: f64,
    w: f64,
) -> Option<TeleopKey> {
    let nv = (v - sp.velocity_mps) / inc.dv_mps;
    let nw = (w - sp.turn_radps) / inc.domega_radps;
    if nv.abs() < 0.5 && nw.abs() < 0.5 {
        return None;
    }
    Some(if nv.abs() >= nw.abs() {
        if nv > 0.0 {
            TeleopKey::Up
        } else {
            TeleopKey::Down
        }
    } else if nw > 0.0 {
        TeleopKey::Left
    } else {
        TeleopKey::Right
    })
}

/// The turn rate of an on-the-spot turn toward an angle error.
pub(crate) fn spot_turn(error_rad: f64, c: &DemonstrationTeacherConfig) -> f64 {
    let [lo, hi] = c.spot_turn_radps;
    error_rad.signum() * (1.2 * error_rad.abs()).clamp(lo, hi)
}

pub(crate) fn validate(c: &DemonstrationTeacherConfig) -> Result<(), Error> {
    let range = |field: &'static str, r: [f64; 2]| {
        if r.iter().all(|v| v.is_finite() && *v >= 0.0) && r[0] <= r[1] {
            Ok(())
        } else {
            Err(Error::InvalidConfig {
                field,
                value: r[0],
                reason: "must be a range [lo, hi] of finite numbers, 0 <= lo <= hi",
            })
        }
    };
    range("teacher.key_interval_s", c.key_interval_s)?;
    range("teacher.reaction_delay_s", c.reaction_delay_s)?;
    range("teacher.cruise_speed_mps", c.cruise_speed_mps)?;
    range("teacher.steer_gain", c.steer_gain)?;
    range("teacher.spot_turn_radps", c.spot_turn_radps)?;
    for (field, value) in [
        ("teacher.look_interval_s", c.look_interval_s),
        ("teacher.look_jitter_m", c.look_jitter_m),
        ("teacher.look_jitter_rad", c.look_jitter_rad),
        ("teacher.goal_misjudgement_m", c.goal_misjudgement_m),
        ("teacher.goal_misjudgement_rad", c.goal_misjudgement_rad),
        ("teacher.max_turn_radps", c.max_turn_radps),
        ("teacher.point_turn_bearing_rad", c.point_turn_bearing_rad),
        ("teacher.heading_tolerance_rad", c.heading_tolerance_rad),
        ("teacher.settle_s", c.settle_s),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(Error::InvalidConfig {
                field,
                value,
                reason: "must be a finite number >= 0",
            });
        }
    }
    for (field, value) in [
        ("teacher.braking_mps2", c.braking_mps2),
        ("teacher.arrive_radius_m", c.arrive_radius_m),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(Error::InvalidConfig {
                field,
                value,
                reason: "must be a positive finite number",
            });
        }
    }
    if c.key_interval_s[1] <= 0.0 && c.look_interval_s <= 0.0 {
        return Err(Error::InvalidConfig {
            field: "teacher.look_interval_s",
            value: c.look_interval_s,
            reason: "a teacher must take time between looks",
        });
    }
    Ok(())
}

impl Controller for DemonstrationTeacher {
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        let t = input.time_s;
        self.seen.see(t, input.true_pose);
        if self.phase != DemonstrationPhase::Done && t + 1e-9 >= self.next_look_s {
            match self.decide(input) {
                Some(key) => self.press(t, key),
                None => self.next_look_s = t + self.config.look_interval_s,
            }
        }
        let done = self.phase == DemonstrationPhase::Done;
        if done && self.end_s.is_none() {
            self.end_s = Some(t);
        }
        Ok(ControlOutput {
            command: self.teleop.setpoint(),
            prediction: None,
            done,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_is_judged_at_human_scale() {
        // Issue 12, item 3: tolerance and misjudgement of about 0.2-0.3 rad.
        let c = DemonstrationTeacherConfig::default();
        assert_eq!(c.heading_tolerance_rad, 0.25);
        assert_eq!(c.goal_misjudgement_rad, 0.2);
        assert_eq!(c.look_jitter_rad, 0.05);
        // The per-demonstration misjudgement really has that spread.
        let p = RobotProfile::rmp200();
        let biases: Vec<f64> = (0..400)
            .map(|seed| {
                DemonstrationTeacher::new(c.clone(), &p, seed)
                    .expect("teacher")
                    .goal_bias[2]
            })
            .collect();
        let n = biases.len() as f64;
        let mean = biases.iter().sum::<f64>() / n;
        let sd = (biases.iter().map(|b| (b - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.03, "mean misjudgement {mean} rad");
        assert!((sd - 0.2).abs() < 0.03, "misjudgement spread {sd} rad");
    }
}
