//! Encoding of 0x413 motion and configuration commands and 0x412 shutdown.

use serde::{Deserialize, Serialize};

use crate::frame::{CanFrame, id};
use crate::mode::OperationalMode;
use crate::profile::RobotProfile;

/// Velocity command clamp (counts): about +-8 mph.
pub const VELOCITY_COMMAND_LIMIT_COUNTS: i16 = 1176;
/// Turn command clamp (counts).
pub const TURN_COMMAND_LIMIT_COUNTS: i16 = 1024;

/// A motion command in SI units, before encoding.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MotionCommand {
    /// Translational speed (m/s), forward positive.
    pub velocity_mps: f64,
    /// Rotational speed (rad/s), counter-clockwise positive.
    pub turn_radps: f64,
}

/// The four fields of a 0x413 frame as carried on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MotionCounts {
    /// Velocity command (counts, within +-1176).
    pub velocity_counts: i16,
    /// Turn command (counts, within +-1024).
    pub turn_counts: i16,
    /// Configuration command id (0 = none).
    pub config_id: u16,
    /// Configuration parameter.
    pub config_param: u16,
}

impl MotionCounts {
    pub(crate) fn from_frame(frame: &CanFrame) -> Self {
        Self {
            velocity_counts: frame.slot_i16(0),
            turn_counts: frame.slot_i16(1),
            config_id: frame.slot_u16(2),
            config_param: frame.slot_u16(3),
        }
    }

    /// The 0x413 frame.
    pub fn to_frame(self) -> CanFrame {
        let mut d = [0u8; 8];
        d[0..2].copy_from_slice(&self.velocity_counts.to_be_bytes());
        d[2..4].copy_from_slice(&self.turn_counts.to_be_bytes());
        d[4..6].copy_from_slice(&self.config_id.to_be_bytes());
        d[6..8].copy_from_slice(&self.config_param.to_be_bytes());
        CanFrame::with_data(id::COMMAND, d)
    }

    /// The motion part in SI units through the profile's command scales.
    pub fn motion(self, profile: &RobotProfile) -> MotionCommand {
        MotionCommand {
            velocity_mps: f64::from(self.velocity_counts) / profile.velocity_command_counts_per_mps,
            turn_radps: f64::from(self.turn_counts) / profile.turn_command_counts_per_radps,
        }
    }

    /// The configuration part, if any. `None` for id 0; unknown ids and
    /// out-of-range parameters come back as [`ConfigCommand::Unknown`].
    pub fn config(self) -> Option<ConfigCommand> {
        ConfigCommand::from_raw(self.config_id, self.config_param)
    }
}

/// Integrators to reset with configuration command 50.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct IntegratorMask(pub u16);

impl IntegratorMask {
    /// Right wheel displacement.
    pub const RIGHT_WHEEL: Self = Self(0x01);
    /// Left wheel displacement.
    pub const LEFT_WHEEL: Self = Self(0x02);
    /// Integrated yaw.
    pub const YAW: Self = Self(0x04);
    /// Fore/aft displacement.
    pub const FORE_AFT: Self = Self(0x08);
    /// All four.
    pub const ALL: Self = Self(0x0F);

    /// Whether this mask includes all bits of `other`.
    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }
}

/// A configuration command (0x413 bytes 4-7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "config", rename_all = "snake_case")]
pub enum ConfigCommand {
    /// 10: max velocity scale, 0-16 (16 = 1.0).
    MaxVelocityScale(u8),
    /// 11: max acceleration scale, 0-16.
    MaxAccelerationScale(u8),
    /// 12: max turn-rate scale, 0-16.
    MaxTurnRateScale(u8),
    /// 13: gain schedule 0/1/2.
    GainSchedule(u8),
    /// 14: current-limit scale 0-256 (256 = 1.0).
    CurrentLimitScale(u16),
    /// 15: balance lockout (false allowed, true locked).
    BalanceLockout(bool),
    /// 16: operational mode (tractor, balance, power-down).
    OperationalMode(OperationalMode),
    /// 50: reset integrators.
    ResetIntegrators(IntegratorMask),
    /// An id this codec does not know, or a parameter out of range: kept raw.
    Unknown {
        /// Configuration id.
        config_id: u16,
        /// Parameter.
        param: u16,
    },
}

impl ConfigCommand {
    /// (id, parameter) on the wire, with parameters clamped to their ranges.
    pub fn to_raw(self) -> (u16, u16) {
        match self {
            Self::MaxVelocityScale(s) => (10, u16::from(s.min(16))),
            Self::MaxAccelerationScale(s) => (11, u16::from(s.min(16))),
            Self::MaxTurnRateScale(s) => (12, u16::from(s.min(16))),
            Self::GainSchedule(g) => (13, u16::from(g.min(2))),
            Self::CurrentLimitScale(s) => (14, s.min(256)),
            Self::BalanceLockout(locked) => (15, u16::from(locked)),
            Self::OperationalMode(m) => (16, m.to_raw()),
            Self::ResetIntegrators(mask) => (50, mask.0 & 0x0F),
            Self::Unknown { config_id, param } => (config_id, param),
        }
    }

    /// From the wire; `None` for id 0 (no configuration).
    pub fn from_raw(config_id: u16, param: u16) -> Option<Self> {
        let small = |max: u16| (param <= max).then_some(param as u8);
        let known = match config_id {
            0 => return None,
            10 => small(16).map(Self::MaxVelocityScale),
            11 => small(16).map(Self::MaxAccelerationScale),
            12 => small(16).map(Self::MaxTurnRateScale),
            13 => small(2).map(Self::GainSchedule),
            14 => (param <= 256).then_some(Self::CurrentLimitScale(param)),
            15 => (param <= 1).then_some(Self::BalanceLockout(param == 1)),
            16 => (1..=3)
                .contains(&param)
                .then_some(Self::OperationalMode(OperationalMode::from_raw(param))),
            50 => (param <= 0x0F).then_some(Self::ResetIntegrators(IntegratorMask(param))),
            _ => None,
        };
        Some(known.unwrap_or(Self::Unknown { config_id, param }))
    }
}

fn clamp_counts(value: f64, limit: i16) -> i16 {
    if value.is_nan() {
        return 0;
    }
    let l = f64::from(limit);
    value.round().clamp(-l, l) as i16
}

/// Motion command counts, clamped to the protocol limits (a NaN becomes 0).
pub fn motion_counts(cmd: MotionCommand, profile: &RobotProfile) -> (i16, i16) {
    (
        clamp_counts(
            cmd.velocity_mps * profile.velocity_command_counts_per_mps,
            VELOCITY_COMMAND_LIMIT_COUNTS,
        ),
        clamp_counts(
            cmd.turn_radps * profile.turn_command_counts_per_radps,
            TURN_COMMAND_LIMIT_COUNTS,
        ),
    )
}

/// A 0x413 frame carrying only motion.
pub fn encode_motion(cmd: MotionCommand, profile: &RobotProfile) -> CanFrame {
    let (velocity_counts, turn_counts) = motion_counts(cmd, profile);
    MotionCounts {
        velocity_counts,
        turn_counts,
        config_id: 0,
        config_param: 0,
    }
    .to_frame()
}

/// A 0x413 frame carrying a configuration command plus the current motion
/// (the protocol treats bytes 0-3 as motion, so omitting it would be a
/// momentary stop).
pub fn encode_config(
    config: ConfigCommand,
    current_motion: MotionCommand,
    profile: &RobotProfile,
) -> CanFrame {
    let (velocity_counts, turn_counts) = motion_counts(current_motion, profile);
    let (config_id, config_param) = config.to_raw();
    MotionCounts {
        velocity_counts,
        turn_counts,
        config_id,
        config_param,
    }
    .to_frame()
}

/// The 0x412 shutdown frame (all-zero data).
pub fn encode_shutdown() -> CanFrame {
    CanFrame::with_data(id::SHUTDOWN, [0; 8])
}

/// Whether a frame is the shutdown command: id 0x412 with eight data
/// bytes, all zero. Any other 0x412 (the UI sends some) is not.
pub fn is_shutdown(frame: &CanFrame) -> bool {
    frame.id == id::SHUTDOWN && frame.len == 8 && frame.data == [0; 8]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RmpMessage, decode};
    use proptest::prelude::*;

    #[test]
    fn motion_clamps_to_protocol_limits() {
        let p = RobotProfile::rmp200();
        let f = encode_motion(
            MotionCommand {
                velocity_mps: 100.0,
                turn_radps: -100.0,
            },
            &p,
        );
        assert_eq!(f.data[0..4], [0x04, 0x98, 0xFC, 0x00]); // 1176, -1024
        let f = encode_motion(
            MotionCommand {
                velocity_mps: f64::NAN,
                turn_radps: 0.0,
            },
            &p,
        );
        assert_eq!(f.data, [0; 8]);
    }

    #[test]
    fn one_mph_is_147_counts() {
        let p = RobotProfile::rmp200();
        let f = encode_motion(
            MotionCommand {
                velocity_mps: 0.44704,
                turn_radps: 0.0,
            },
            &p,
        );
        assert_eq!(i16::from_be_bytes([f.data[0], f.data[1]]), 147);
    }

    #[test]
    fn config_carries_motion_and_id() {
        let p = RobotProfile::rmp200();
        let motion = MotionCommand {
            velocity_mps: 0.5,
            turn_radps: 0.1,
        };
        let f = encode_config(
            ConfigCommand::ResetIntegrators(IntegratorMask::ALL),
            motion,
            &p,
        );
        let RmpMessage::Command(c) = decode(&f, &p).expect("decodes") else {
            panic!()
        };
        assert_eq!((c.config_id, c.config_param), (50, 0x0F));
        assert_eq!(
            c.config(),
            Some(ConfigCommand::ResetIntegrators(IntegratorMask::ALL))
        );
        assert_eq!(encode_motion(motion, &p).data[0..4], f.data[0..4]);
        assert_eq!(encode_shutdown().id, 0x412);
    }

    fn config_strategy() -> impl Strategy<Value = ConfigCommand> {
        prop_oneof![
            (0u8..=16).prop_map(ConfigCommand::MaxVelocityScale),
            (0u8..=16).prop_map(ConfigCommand::MaxAccelerationScale),
            (0u8..=16).prop_map(ConfigCommand::MaxTurnRateScale),
            (0u8..=2).prop_map(ConfigCommand::GainSchedule),
            (0u16..=256).prop_map(ConfigCommand::CurrentLimitScale),
            any::<bool>().prop_map(ConfigCommand::BalanceLockout),
            (1u16..=3).prop_map(|m| ConfigCommand::OperationalMode(OperationalMode::from_raw(m))),
            (0u16..=15).prop_map(|m| ConfigCommand::ResetIntegrators(IntegratorMask(m))),
        ]
    }

    proptest! {
        #[test]
        fn motion_round_trips_within_one_count(v in -3.5f64..3.5, w in -2.2f64..2.2) {
            let p = RobotProfile::rmp200();
            let f = encode_motion(MotionCommand { velocity_mps: v, turn_radps: w }, &p);
            let RmpMessage::Command(c) = decode(&f, &p).expect("decodes") else { panic!() };
            let back = c.motion(&p);
            prop_assert!((back.velocity_mps - v).abs() <= 0.5 / p.velocity_command_counts_per_mps + 1e-12);
            prop_assert!((back.turn_radps - w).abs() <= 0.5 / p.turn_command_counts_per_radps + 1e-12);
        }

        #[test]
        fn counts_round_trip_exactly(v in any::<i16>(), t in any::<i16>(), cid in any::<u16>(), par in any::<u16>()) {
            let c = MotionCounts { velocity_counts: v, turn_counts: t, config_id: cid, config_param: par };
            let RmpMessage::Command(back) = decode(&c.to_frame(), &RobotProfile::rmp200()).expect("decodes") else { panic!() };
            prop_assert_eq!(back, c);
        }

        #[test]
        fn config_round_trips(cfg in config_strategy()) {
            let (i, p) = cfg.to_raw();
            prop_assert_eq!(ConfigCommand::from_raw(i, p), Some(cfg));
        }

        #[test]
        fn any_motion_stays_within_limits(v in any::<f64>(), w in any::<f64>()) {
            let p = RobotProfile::rmp200();
            let (vc, tc) = motion_counts(MotionCommand { velocity_mps: v, turn_radps: w }, &p);
            prop_assert!(vc.abs() <= VELOCITY_COMMAND_LIMIT_COUNTS);
            prop_assert!(tc.abs() <= TURN_COMMAND_LIMIT_COUNTS);
        }
    }
}
