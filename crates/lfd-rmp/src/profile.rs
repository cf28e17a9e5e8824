//! Robot profiles: model constants, calibratable scales and limits.
//!
//! Where the public drivers disagree (turn command scale, yaw sign, RMP 50/100
//! odometry), the value is a field here with a documented default, so a user
//! can calibrate it in TOML without touching code.

use serde::{Deserialize, Serialize};

/// Which powerbase family: the scale factors differ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RmpModel {
    /// RMP 50 and RMP 100.
    Rmp50_100,
    /// RMP 200 and RMP 400 (an RMP 400 is two RMP 200 powerbases).
    Rmp200_400,
}

/// Everything the codec, the plant and the runtime need to know about one
/// robot. Field defaults are those of an RMP 200 (see [`RobotProfile::rmp200`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    /// Profile name, recorded in logs and bundles (`rmp200`, `rmp100`, ...).
    pub name: String,
    /// Powerbase family.
    pub model: RmpModel,
    /// Pitch and roll: counts per degree (7.8 on all models).
    pub attitude_counts_per_deg: f64,
    /// Pitch, roll and yaw rate: counts per degree per second (7.8).
    pub rate_counts_per_degps: f64,
    /// Wheel speed feedback: counts per m/s (332 on 200/400, 401 on 50/100).
    pub wheel_speed_counts_per_mps: f64,
    /// Wheel and fore/aft displacement: counts per metre (33215 ; 40181).
    /// RMP 50/100 users report other values: calibrate.
    pub displacement_counts_per_m: f64,
    /// Integrated yaw: counts per revolution (112644 ; 117031).
    pub yaw_counts_per_rev: f64,
    /// Motor torque: counts per N m (1094 ; 1463).
    pub torque_counts_per_nm: f64,
    /// 0x413 velocity command: counts per m/s (147 counts/mph = 328.8).
    pub velocity_command_counts_per_mps: f64,
    /// 0x413 turn command: counts per rad/s. Undocumented publicly; the
    /// default 7.8 counts/(deg/s) = 446.9 counts/(rad/s) mirrors the yaw-rate
    /// feedback scale. Calibrate by commanding a fixed turn and reading the
    /// integrated yaw.
    pub turn_command_counts_per_radps: f64,
    /// +1: counter-clockwise positive after decoding (default); -1 negates
    /// yaw rate and integrated yaw for robots wired the other way.
    pub yaw_sign: f64,
    /// Distance between the wheel contact points (m), for the plant.
    pub track_width_m: f64,
    /// Translational speed limit (m/s) enforced by the runtime and the plant.
    pub max_speed_mps: f64,
    /// Rotational speed limit (rad/s).
    pub max_turn_rate_radps: f64,
    /// Translational acceleration limit (m/s^2).
    pub max_accel_mps2: f64,
    /// Rotational acceleration limit (rad/s^2).
    pub max_turn_accel_radps2: f64,
    /// How long the robot keeps a motion command before slowing to zero (s).
    pub command_timeout_s: f64,
}

/// Why a profile could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The TOML did not parse or had an unknown or ill-typed field.
    #[error("robot profile {source_name}: {message}")]
    Parse {
        /// Where the text came from (a path or a built-in name).
        source_name: String,
        /// The parser's explanation, with line and column.
        message: String,
    },
    /// A value is out of its physical range.
    #[error("robot profile {source_name}: field `{field}` = {value} is invalid: {reason}")]
    Invalid {
        /// Where the text came from.
        source_name: String,
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// No built-in profile of that name.
    #[error("no built-in robot profile named `{name}` (known: rmp200, rmp100)")]
    UnknownBuiltin {
        /// The requested name.
        name: String,
    },
}

/// The shipped profile texts, also under `crates/lfd-rmp/profiles/`.
pub const BUILTIN_PROFILES: &[(&str, &str)] = &[
    ("rmp200", include_str!("../profiles/rmp200.toml")),
    ("rmp100", include_str!("../profiles/rmp100.toml")),
    ("ball-sim", include_str!("../profiles/ball-sim.toml")),
    ("track-sim", include_str!("../profiles/track-sim.toml")),
    ("camera-sim", include_str!("../profiles/camera-sim.toml")),
];

impl Default for RobotProfile {
    fn default() -> Self {
        Self::rmp200()
    }
}

impl RobotProfile {
    /// RMP 200 constants (also valid for each powerbase of an RMP 400).
    pub fn rmp200() -> Self {
        Self {
            name: "rmp200".into(),
            model: RmpModel::Rmp200_400,
            attitude_counts_per_deg: 7.8,
            rate_counts_per_degps: 7.8,
            wheel_speed_counts_per_mps: 332.0,
            displacement_counts_per_m: 33215.0,
            yaw_counts_per_rev: 112644.0,
            torque_counts_per_nm: 1094.0,
            velocity_command_counts_per_mps: 147.0 / 0.44704,
            turn_command_counts_per_radps: 7.8 * 180.0 / std::f64::consts::PI,
            yaw_sign: 1.0,
            track_width_m: 0.54,
            max_speed_mps: 1.2,
            max_turn_rate_radps: 1.5,
            max_accel_mps2: 1.0,
            max_turn_accel_radps2: 3.0,
            command_timeout_s: 0.4,
        }
    }

    /// RMP 50/100 constants.
    pub fn rmp100() -> Self {
        Self {
            name: "rmp100".into(),
            model: RmpModel::Rmp50_100,
            wheel_speed_counts_per_mps: 401.0,
            displacement_counts_per_m: 40181.0,
            yaw_counts_per_rev: 117031.0,
            torque_counts_per_nm: 1463.0,
            track_width_m: 0.44,
            ..Self::rmp200()
        }
    }

    /// A built-in profile by name, parsed from its shipped TOML.
    pub fn builtin(name: &str) -> Result<Self, ProfileError> {
        let (_, text) = BUILTIN_PROFILES
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| ProfileError::UnknownBuiltin {
                name: name.to_string(),
            })?;
        Self::from_toml(text, name)
    }

    /// Parses a profile. `source_name` (a path) is only used in errors.
    /// Fields left out take the defaults of the model's built-in profile.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ProfileError> {
        let parse_err = |e: toml::de::Error| ProfileError::Parse {
            source_name: source_name.to_string(),
            message: e.to_string(),
        };
        let table: toml::Table = text.parse().map_err(parse_err)?;
        let model = match table.get("model").and_then(|v| v.as_str()) {
            Some("rmp50_100") => RmpModel::Rmp50_100,
            _ => RmpModel::Rmp200_400,
        };
        let base = match model {
            RmpModel::Rmp50_100 => Self::rmp100(),
            RmpModel::Rmp200_400 => Self::rmp200(),
        };
        // Overlay the given fields on the model's defaults.
        let mut merged = toml::Table::try_from(&base).map_err(|e| ProfileError::Parse {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })?;
        for (k, v) in table {
            merged.insert(k, v);
        }
        let profile: Self = merged.try_into().map_err(parse_err)?;
        profile.validate(source_name)?;
        Ok(profile)
    }

    fn validate(&self, source_name: &str) -> Result<(), ProfileError> {
        let positive: [(&'static str, f64); 14] = [
            ("attitude_counts_per_deg", self.attitude_counts_per_deg),
            ("rate_counts_per_degps", self.rate_counts_per_degps),
            (
                "wheel_speed_counts_per_mps",
                self.wheel_speed_counts_per_mps,
            ),
            ("displacement_counts_per_m", self.displacement_counts_per_m),
            ("yaw_counts_per_rev", self.yaw_counts_per_rev),
            ("torque_counts_per_nm", self.torque_counts_per_nm),
            (
                "velocity_command_counts_per_mps",
                self.velocity_command_counts_per_mps,
            ),
            (
                "turn_command_counts_per_radps",
                self.turn_command_counts_per_radps,
            ),
            ("track_width_m", self.track_width_m),
            ("max_speed_mps", self.max_speed_mps),
            ("max_turn_rate_radps", self.max_turn_rate_radps),
            ("max_accel_mps2", self.max_accel_mps2),
            ("max_turn_accel_radps2", self.max_turn_accel_radps2),
            ("command_timeout_s", self.command_timeout_s),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ProfileError::Invalid {
                    source_name: source_name.to_string(),
                    field,
                    value,
                    reason: "must be a positive finite number",
                });
            }
        }
        if self.yaw_sign != 1.0 && self.yaw_sign != -1.0 {
            return Err(ProfileError::Invalid {
                source_name: source_name.to_string(),
                field: "yaw_sign",
                value: self.yaw_sign,
                reason: "must be 1 or -1",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_profiles_parse_and_match_code() {
        assert_eq!(
            RobotProfile::builtin("rmp200").expect("rmp200"),
            RobotProfile::rmp200()
        );
        assert_eq!(
            RobotProfile::builtin("rmp100").expect("rmp100"),
            RobotProfile::rmp100()
        );
    }

    #[test]
    fn partial_profile_takes_model_defaults() {
        let p = RobotProfile::from_toml(
            "name = \"my-rmp50\"\nmodel = \"rmp50_100\"\ndisplacement_counts_per_m = 15000.0\n",
            "my.toml",
        )
        .expect("parses");
        assert_eq!(p.wheel_speed_counts_per_mps, 401.0);
        assert_eq!(p.displacement_counts_per_m, 15000.0);
    }

    #[test]
    fn bad_profiles_name_the_problem() {
        let e = RobotProfile::from_toml("name = \"x\"\nyaw_sign = 0.5\n", "p.toml")
            .expect_err("bad yaw sign");
        assert!(
            e.to_string().contains("p.toml") && e.to_string().contains("yaw_sign"),
            "{e}"
        );
        let e = RobotProfile::from_toml("name = \"x\"\nbogus = 1\n", "q.toml")
            .expect_err("unknown key");
        assert!(
            e.to_string().contains("q.toml") && e.to_string().contains("bogus"),
            "{e}"
        );
        assert!(RobotProfile::builtin("rmp9000").is_err());
    }
}
