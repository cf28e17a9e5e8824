//! The go-to-subgoal demonstration teacher of the trajectory-following
//! study (thesis 5.2.3.2, line 1130): "a simple policy, able to drive the
//! robot in a straight line to a specified (x, y) location", given "a
//! sequence of five (x, y) subgoal locations" by the advisor, made the
//! study's one demonstration. Here it is the positioning study's keyboard
//! teleoperator ([`DemonstrationTeacher`]'s person: the same
//! [`DemonstrationTeacherConfig`], increments, reaction delay, jitter and
//! speeds) driving leg by leg, and it drives only through
//! [`IncrementalTeleop`] key presses (ALGORITHMS section 11).
//!
//! Per subgoal: if the subgoal is more than `point_turn_bearing_rad` (1.0
//! rad, the positioning teacher's) off the heading, turn on the spot toward
//! it until it is within 0.3 rad, else drive off steering toward it; drive
//! toward it steering by the bearing and slowing down on the approach;
//! within `arrive_radius_m` (or once passing it) stop and wait until the
//! robot is at rest: the pause. Then the next subgoal. After the last one
//! it holds still for `settle_s` and is done. The pauses and the point
//! turns are what the thesis's subgoal policy showed: "The pauses and points
//! turns were a consequence of sequential subgoal execution with the
//! simpler policy" (line 1130), and its demonstration turned on the spot "at
//! the two points of greatest curvature" (line 1114). With the study's
//! subgoals ([`crate::study_subgoals`]) the bends near the crest and the
//! trough exceed 1.0 rad and the others do not; the rule is the positioning
//! teacher's, not chosen for this path. It has no goal heading to align
//! to, so the configuration's heading fields are unused.

use lfd_rmp::{IncrementalTeleop, MotionCommand, RobotProfile, TeleopKey};
use lfd_task::wrap_angle;
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::teachers::demonstration::{
    DemonstrationPhase, DemonstrationTeacherConfig, KeyPress, Sightings, key_toward, spot_turn,
    validate,
};
use crate::world::{ControlError, ControlInput, ControlOutput, Controller};
use lfd_rmp_sim::SeededRng;

#[cfg(doc)]
use crate::teachers::demonstration::DemonstrationTeacher;

/// A subgoal location in the world (odometry) frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Subgoal {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
}

/// A subgoal this close to the heading after a point turn starts the drive
/// toward it, rad: the positioning teacher's turn-then-drive bearing.
const DRIVE_OFF_BEARING_RAD: f64 = 0.3;

/// The go-to-subgoal teacher (module documentation). One instance drives
/// one demonstration.
#[derive(Debug, Clone)]
pub struct SubgoalTeacher {
    config: DemonstrationTeacherConfig,
    teleop: IncrementalTeleop,
    rng: SeededRng,
    cruise_mps: f64,
    gain: f64,
    subgoals: Vec<Subgoal>,
    /// Constant misjudgement of each subgoal mark (m, x and y).
    bias: Vec<[f64; 2]>,
    current: usize,
    reached: Vec<f64>,
    phase: DemonstrationPhase,
    phase_since_s: f64,
    spot_turning: bool,
    next_look_s: f64,
    closest_m: f64,
    seen: Sightings,
    keys: Vec<KeyPress>,
    end_s: Option<f64>,
}

impl SubgoalTeacher {
    /// A teacher driving through `subgoals` in order, on a robot with
    /// `profile`, seeded. Refuses an empty or non-finite subgoal list.
    pub fn new(
        config: DemonstrationTeacherConfig,
        profile: &RobotProfile,
        subgoals: &[Subgoal],
        seed: u64,
    ) -> Result<Self, Error> {
        let teleop = IncrementalTeleop::for_profile(profile, config.increments)
            .map_err(|source| Error::Teleop { source })?;
        validate(&config)?;
        if subgoals.is_empty() {
            return Err(Error::InvalidConfig {
                field: "teacher.subgoals",
                value: 0.0,
                reason: "a go-to-subgoal teacher needs at least one subgoal",
            });
        }
        for g in subgoals {
            for (field, value) in [
                ("teacher.subgoal.x_m", g.x_m),
                ("teacher.subgoal.y_m", g.y_m),
            ] {
                if !value.is_finite() {
                    return Err(Error::InvalidConfig {
                        field,
                        value,
                        reason: "must be finite",
                    });
                }
            }
        }
        let mut rng = SeededRng::new(seed, 0x7375_6267);
        let cruise_mps = rng.uniform(config.cruise_speed_mps[0], config.cruise_speed_mps[1]);
        let gain = rng.uniform(config.steer_gain[0], config.steer_gain[1]);
        let bias = subgoals
            .iter()
            .map(|_| {
                [
                    rng.normal(config.goal_misjudgement_m),
                    rng.normal(config.goal_misjudgement_m),
                ]
            })
            .collect();
        Ok(Self {
            config,
            teleop,
            rng,
            cruise_mps,
            gain,
            subgoals: subgoals.to_vec(),
            bias,
            current: 0,
            reached: Vec::with_capacity(subgoals.len()),
            phase: DemonstrationPhase::Orient,
            phase_since_s: 0.0,
            spot_turning: false,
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

    /// The subgoals, in driving order.
    pub fn subgoals(&self) -> &[Subgoal] {
        &self.subgoals
    }

    /// When each subgoal reached so far was reached (s since the start: the
    /// look at which the teacher stopped for it).
    pub fn reached_s(&self) -> &[f64] {
        &self.reached
    }

    /// Every key pressed, in order.
    pub fn keys(&self) -> &[KeyPress] {
        &self.keys
    }

    /// The drive as a teleop script (`lfd_rmp::TeleopScript` format), as
    /// [`DemonstrationTeacher::script`] writes it.
    pub fn script(&self) -> String {
        let mut s = format!(
            "# {} go-to-subgoal demonstration ({} subgoals): {} key presses\n",
            self.config.name,
            self.subgoals.len(),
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

    fn stop_key(sp: MotionCommand) -> Option<TeleopKey> {
        (sp.velocity_mps != 0.0 || sp.turn_radps != 0.0).then_some(TeleopKey::Space)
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
        let c = &self.config;
        let sp = self.teleop.setpoint();
        let i = self.current.min(self.subgoals.len() - 1);
        let gx = self.subgoals[i].x_m + self.bias[i][0];
        let gy = self.subgoals[i].y_m + self.bias[i][1];
        let (dx, dy) = (gx - pose.x_m, gy - pose.y_m);
        let distance = dx.hypot(dy);
        let bearing = wrap_angle(dy.atan2(dx) - pose.theta_rad);
        let (point_turn_bearing, arrive, braking, max_turn, settle_s) = (
            c.point_turn_bearing_rad,
            c.arrive_radius_m,
            c.braking_mps2,
            c.max_turn_radps,
            c.settle_s,
        );
        let spot = spot_turn(bearing, c);

        let (v_want, w_want) = match self.phase {
            DemonstrationPhase::Orient => {
                if !self.spot_turning && bearing.abs() >= point_turn_bearing {
                    self.spot_turning = true;
                }
                if !self.spot_turning || bearing.abs() < DRIVE_OFF_BEARING_RAD {
                    self.spot_turning = false;
                    self.closest_m = f64::INFINITY;
                    self.set_phase(DemonstrationPhase::Approach, t);
                    (0.0, self.gain * bearing)
                } else {
                    (0.0, spot)
                }
            }
            DemonstrationPhase::Approach => {
                self.closest_m = self.closest_m.min(distance);
                let passing = distance < 3.0 * arrive && distance > self.closest_m + 0.05;
                if distance < arrive || passing {
                    self.reached.push(t);
                    self.set_phase(DemonstrationPhase::Brake, t);
                    return Self::stop_key(sp);
                }
                let remaining = (distance - arrive).max(0.0);
                let mut v = self.cruise_mps.min((2.0 * braking * remaining).sqrt());
                if bearing.abs() > 0.8 {
                    v = v.min(0.2);
                }
                (v, (self.gain * bearing).clamp(-max_turn, max_turn))
            }
            DemonstrationPhase::Brake => {
                if sp.velocity_mps != 0.0 || sp.turn_radps != 0.0 {
                    return Self::stop_key(sp);
                }
                if speed < 0.03 && turning.abs() < 0.05 {
                    self.current += 1;
                    if self.current < self.subgoals.len() {
                        self.set_phase(DemonstrationPhase::Orient, t);
                    } else {
                        self.set_phase(DemonstrationPhase::Settle, t);
                    }
                }
                (0.0, 0.0)
            }
            DemonstrationPhase::Settle => {
                if sp.velocity_mps != 0.0 || sp.turn_radps != 0.0 {
                    return Self::stop_key(sp);
                }
                if speed < 0.03 && turning.abs() < 0.05 && t - self.phase_since_s >= settle_s {
                    self.set_phase(DemonstrationPhase::Done, t);
                }
                (0.0, 0.0)
            }
            // No goal heading to align to; Align is never entered.
            DemonstrationPhase::Align | DemonstrationPhase::Done => return None,
        };
        key_toward(self.config.increments, sp, v_want, w_want)
    }
}

impl Controller for SubgoalTeacher {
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
    fn refuses_no_subgoals_and_non_finite_ones() {
        let p = RobotProfile::rmp200();
        let c = DemonstrationTeacherConfig::default();
        assert!(matches!(
            SubgoalTeacher::new(c.clone(), &p, &[], 1),
            Err(Error::InvalidConfig {
                field: "teacher.subgoals",
                ..
            })
        ));
        let bad = [Subgoal {
            x_m: 1.0,
            y_m: f64::NAN,
        }];
        assert!(matches!(
            SubgoalTeacher::new(c.clone(), &p, &bad, 1),
            Err(Error::InvalidConfig {
                field: "teacher.subgoal.y_m",
                ..
            })
        ));
        let t = SubgoalTeacher::new(c, &p, &crate::study_subgoals(), 1).expect("teacher");
        assert_eq!(t.subgoals().len(), 5);
        assert!(t.reached_s().is_empty());
    }
}
