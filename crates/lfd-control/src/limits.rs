//! Speed and acceleration limits, enforced on the wire values.
//!
//! Each axis (velocity, turn rate) takes the stricter of the bundle's action
//! spec and the robot profile: the narrower speed range and the smaller
//! acceleration. The limits are applied to the 0x413 counts themselves, with
//! the speed bounds rounded inwards (`ceil` of the minimum, `floor` of the
//! maximum) and the acceleration step rounded down, so the value the robot
//! decodes is within the limits exactly, not within half a count of them.

use lfd_rmp::{RobotProfile, TURN_COMMAND_LIMIT_COUNTS, VELOCITY_COMMAND_LIMIT_COUNTS};
use lfd_task::{ActionDim, ActionSpec};
use serde::{Deserialize, Serialize};

use crate::Error;

/// Limits of one command axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisLimits {
    /// Lowest allowed value (m/s or rad/s).
    pub min: f64,
    /// Highest allowed value.
    pub max: f64,
    /// Largest change per second (m/s^2 or rad/s^2).
    pub max_accel: f64,
    /// Wire counts per unit (the profile's command scale).
    pub counts_per_unit: f64,
    /// `min` in counts, rounded towards the inside of the range.
    pub min_counts: i16,
    /// `max` in counts, rounded towards the inside of the range.
    pub max_counts: i16,
}

impl AxisLimits {
    fn new(
        what: &'static str,
        dim: &ActionDim,
        profile_max: f64,
        profile_max_accel: f64,
        counts_per_unit: f64,
        protocol_limit_counts: i16,
        profile_name: &str,
    ) -> Result<Self, Error> {
        let min = dim.min.max(-profile_max);
        let max = dim.max.min(profile_max);
        let max_accel = dim.max_accel.min(profile_max_accel);
        let l = f64::from(protocol_limit_counts);
        let min_counts = (min * counts_per_unit).ceil().clamp(-l, l) as i16;
        let max_counts = (max * counts_per_unit).floor().clamp(-l, l) as i16;
        if !(min.is_finite() && max.is_finite()) || min_counts > max_counts {
            return Err(Error::EmptyLimits {
                what,
                spec_min: dim.min,
                spec_max: dim.max,
                profile: profile_name.to_owned(),
                profile_max,
            });
        }
        if !(max_accel.is_finite() && max_accel > 0.0) {
            return Err(Error::InvalidConfig {
                field: what,
                value: max_accel.to_string(),
                reason: "the acceleration limit must be finite and positive",
            });
        }
        Ok(Self {
            min,
            max,
            max_accel,
            counts_per_unit,
            min_counts,
            max_counts,
        })
    }

    /// The largest change in counts allowed over `dt_s` (rounded down).
    pub fn step_counts(&self, dt_s: f64) -> i32 {
        let step = (self.max_accel * dt_s * self.counts_per_unit).floor();
        if step.is_finite() && step > 0.0 {
            step.min(f64::from(u16::MAX)) as i32
        } else {
            0
        }
    }

    /// The counts to send for the desired value `desired` (finite), given the
    /// previous command `prev_counts` and `dt_s` since it: clamped to the
    /// speed range, then to within one acceleration step of `prev_counts`.
    /// Returns the counts and whether a limit changed the value.
    pub fn apply(&self, desired: f64, prev_counts: i16, dt_s: f64) -> (i16, bool) {
        let clamped = desired.clamp(self.min, self.max);
        let mut limited = clamped != desired;
        let wanted = ((clamped * self.counts_per_unit).round() as i32)
            .clamp(i32::from(self.min_counts), i32::from(self.max_counts));
        let step = self.step_counts(dt_s);
        let prev = i32::from(prev_counts);
        let lo = (prev - step).max(i32::from(self.min_counts));
        let hi = (prev + step).min(i32::from(self.max_counts));
        let out = if lo <= hi {
            wanted.clamp(lo, hi)
        } else {
            // The previous command lies outside the speed range (only when
            // the range excludes zero and the robot was stopped): come back
            // to the nearest edge of the range.
            prev.clamp(i32::from(self.min_counts), i32::from(self.max_counts))
        };
        limited |= out != wanted;
        (out as i16, limited)
    }

    /// `counts` in units.
    pub fn to_units(&self, counts: i16) -> f64 {
        f64::from(counts) / self.counts_per_unit
    }
}

/// The limits of both axes of the 0x413 command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandLimits {
    /// Translational speed (m/s).
    pub velocity: AxisLimits,
    /// Turn rate (rad/s).
    pub turn: AxisLimits,
    /// Index of `v` in the action vector.
    pub velocity_index: usize,
    /// Index of `omega` in the action vector.
    pub turn_index: usize,
    /// Number of action dimensions the predictor must return.
    pub action_len: usize,
}

impl CommandLimits {
    /// The stricter of the action spec `spec` (from the bundle) and the robot
    /// profile. The spec must name exactly the dimensions `v` and `omega`.
    pub fn new(spec: &ActionSpec, profile: &RobotProfile) -> Result<Self, Error> {
        spec.validate().map_err(|e| Error::ActionSpec {
            reason: e.to_string(),
        })?;
        let (Some(vi), Some(wi)) = (spec.index_of("v"), spec.index_of("omega")) else {
            return Err(Error::ActionSpace {
                found: spec
                    .dims
                    .iter()
                    .map(|d| d.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        if spec.len() != 2 {
            return Err(Error::ActionSpace {
                found: spec
                    .dims
                    .iter()
                    .map(|d| d.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let velocity = AxisLimits::new(
            "velocity",
            &spec.dims[vi],
            profile.max_speed_mps,
            profile.max_accel_mps2,
            profile.velocity_command_counts_per_mps,
            VELOCITY_COMMAND_LIMIT_COUNTS,
            &profile.name,
        )?;
        let turn = AxisLimits::new(
            "turn rate",
            &spec.dims[wi],
            profile.max_turn_rate_radps,
            profile.max_turn_accel_radps2,
            profile.turn_command_counts_per_radps,
            TURN_COMMAND_LIMIT_COUNTS,
            &profile.name,
        )?;
        Ok(Self {
            velocity,
            turn,
            velocity_index: vi,
            turn_index: wi,
            action_len: spec.len(),
        })
    }

    /// Whether `(v, w)` counts are a command these limits allow after
    /// `prev` with `dt_s` of acceleration budget: the all-zero stop, or
    /// within both speed ranges and one acceleration step of `prev`.
    pub fn admits(&self, prev: (i16, i16), next: (i16, i16), dt_s: f64) -> bool {
        if next == (0, 0) {
            return true;
        }
        let ok = |a: &AxisLimits, p: i16, n: i16| {
            (a.min_counts..=a.max_counts).contains(&n)
                && (i32::from(n) - i32::from(p)).abs() <= a.step_counts(dt_s)
        };
        ok(&self.velocity, prev.0, next.0) && ok(&self.turn, prev.1, next.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfd_task::{Positioning, Task};

    fn limits() -> CommandLimits {
        CommandLimits::new(&Positioning::new().action_spec(), &RobotProfile::rmp200())
            .expect("limits")
    }

    #[test]
    fn the_stricter_source_wins() {
        let mut profile = RobotProfile::rmp200();
        profile.max_speed_mps = 0.5;
        profile.max_turn_accel_radps2 = 10.0;
        let l = CommandLimits::new(&Positioning::new().action_spec(), &profile).expect("ok");
        assert_eq!((l.velocity.min, l.velocity.max), (-0.5, 0.5));
        assert_eq!(l.turn.max_accel, 3.0, "the spec's 3 rad/s^2 is stricter");
        // 0.5 m/s * 328.8 counts/(m/s) = 164.4: the bound rounds inwards.
        assert_eq!(l.velocity.max_counts, 164);
        assert_eq!(l.velocity.min_counts, -164);
        assert!(l.velocity.to_units(l.velocity.max_counts) <= 0.5);
    }

    #[test]
    fn apply_clamps_speed_then_acceleration() {
        let l = limits();
        let dt = 1.0 / 30.0;
        // 1 m/s^2 over 1/30 s = 10.96 counts: 10.
        assert_eq!(l.velocity.step_counts(dt), 10);
        assert_eq!(l.velocity.apply(5.0, 0, dt), (10, true));
        assert_eq!(l.velocity.apply(5.0, 390, dt), (394, true)); // 1.2 m/s = 394.6
        assert_eq!(l.velocity.apply(0.0, 394, dt), (384, true));
        let (c, limited) = l.velocity.apply(0.1, 30, dt);
        assert_eq!((c, limited), (33, false)); // 0.1 m/s = 32.9 counts
        assert_eq!(l.turn.apply(-9.0, 0, dt), (-44, true));
        assert_eq!(
            l.velocity.apply(1.0, 0, 0.0),
            (0, true),
            "no time, no change"
        );
    }

    #[test]
    fn admits_the_stop_and_rejects_jumps() {
        let l = limits();
        let dt = 1.0 / 30.0;
        assert!(l.admits((300, 400), (0, 0), dt));
        assert!(l.admits((0, 0), (10, -44), dt));
        assert!(!l.admits((0, 0), (11, 0), dt));
        assert!(!l.admits((394, 0), (395, 0), 1.0));
    }

    #[test]
    fn empty_ranges_and_other_action_spaces_are_errors() {
        let mut spec = Positioning::new().action_spec();
        spec.dims[0].min = 2.0;
        spec.dims[0].max = 3.0;
        let e = CommandLimits::new(&spec, &RobotProfile::rmp200()).expect_err("empty");
        assert!(e.to_string().contains("velocity"), "{e}");
        let mut spec = Positioning::new().action_spec();
        spec.dims[1].name = "steer".into();
        let e = CommandLimits::new(&spec, &RobotProfile::rmp200()).expect_err("names");
        assert!(e.to_string().contains("steer"), "{e}");
    }
}
