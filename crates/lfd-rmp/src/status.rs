//! Decoding of status messages into typed SI values.
//!
//! The one place where raw counts become physical units.

use serde::{Deserialize, Serialize};

use crate::frame::{CanFrame, id};
use crate::mode::OperationalMode;
use crate::profile::RobotProfile;

/// A frame that cannot be decoded as the message its identifier names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Fewer data bytes than the message needs.
    #[error("CAN id {id:#05x}: {len} data bytes, the message needs {needed}")]
    ShortFrame {
        /// Identifier.
        id: u16,
        /// Bytes carried.
        len: u8,
        /// Bytes needed.
        needed: u8,
    },
}

/// 0x401: body attitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Attitude {
    /// Pitch angle (rad).
    pub pitch_rad: f64,
    /// Pitch rate (rad/s).
    pub pitch_rate_radps: f64,
    /// Roll angle (rad).
    pub roll_rad: f64,
    /// Roll rate (rad/s).
    pub roll_rate_radps: f64,
}

/// 0x402: wheel speeds, yaw rate and the servo frame counter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WheelSpeeds {
    /// Left wheel speed (m/s).
    pub left_wheel_mps: f64,
    /// Right wheel speed (m/s).
    pub right_wheel_mps: f64,
    /// Yaw rate (rad/s), counter-clockwise positive after the profile's sign.
    pub yaw_rate_radps: f64,
    /// Servo frame counter (0.01 s per count, wraps at 65536).
    pub servo_frames: u16,
}

impl WheelSpeeds {
    /// The servo frame counter as seconds since it last wrapped.
    pub fn servo_time_s(&self) -> f64 {
        f64::from(self.servo_frames) * 0.01
    }
}

/// 0x403: integrated wheel displacements.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WheelDisplacement {
    /// Raw left integrator (counts, wraps).
    pub left_counts: i32,
    /// Raw right integrator (counts, wraps).
    pub right_counts: i32,
    /// Left displacement (m) as of the raw value.
    pub left_m: f64,
    /// Right displacement (m).
    pub right_m: f64,
}

/// 0x404: integrated fore/aft displacement and yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Displacement {
    /// Raw fore/aft integrator (counts, wraps).
    pub fore_aft_counts: i32,
    /// Raw yaw integrator (counts, wraps; sign as on the wire).
    pub yaw_counts: i32,
    /// Fore/aft displacement (m).
    pub fore_aft_m: f64,
    /// Integrated yaw (rad), counter-clockwise positive after the profile's sign.
    pub yaw_rad: f64,
}

/// 0x405: motor torques.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MotorTorque {
    /// Left motor torque (N m).
    pub left_nm: f64,
    /// Right motor torque (N m).
    pub right_nm: f64,
}

/// Gain schedule reported in 0x406.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainSchedule {
    /// 0.
    Light,
    /// 1.
    Tall,
    /// 2.
    Heavy,
    /// Any other value.
    Other(u16),
}

impl GainSchedule {
    /// From the wire value.
    pub fn from_raw(v: u16) -> Self {
        match v {
            0 => Self::Light,
            1 => Self::Tall,
            2 => Self::Heavy,
            other => Self::Other(other),
        }
    }

    /// To the wire value.
    pub fn to_raw(self) -> u16 {
        match self {
            Self::Light => 0,
            Self::Tall => 1,
            Self::Heavy => 2,
            Self::Other(v) => v,
        }
    }
}

/// 0x406: mode, gain schedule and batteries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BatteryAndMode {
    /// Operational mode.
    pub operational_mode: OperationalMode,
    /// Gain schedule.
    pub gain_schedule: GainSchedule,
    /// UI battery (V) = 1.4 + 0.0125 * counts.
    pub ui_battery_v: f64,
    /// Powerbase battery (V) = counts / 4.
    pub powerbase_battery_v: f64,
}

/// 0x407: echo of the commands the robot is executing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandEcho {
    /// Velocity command echo (raw counts).
    pub velocity_counts: i16,
    /// Turn command echo (raw counts).
    pub turn_counts: i16,
    /// Velocity command echo (m/s) through the profile's command scale.
    pub velocity_mps: f64,
    /// Turn command echo (rad/s) through the profile's command scale.
    pub turn_radps: f64,
}

/// The bits of status word 1 (0x680 bytes 2-3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusWord1(pub u16);

impl StatusWord1 {
    /// Safety shutdown 1.
    pub const SAFETY_SHUTDOWN_1: u16 = 0x0001;
    /// Safety shutdown 2.
    pub const SAFETY_SHUTDOWN_2: u16 = 0x0004;
    /// Disable response.
    pub const DISABLE_RESPONSE: u16 = 0x0008;
    /// Speed limited to 4 mph.
    pub const SPEED_LIMIT_4MPH: u16 = 0x0010;
    /// Speed limited to 0 mph.
    pub const SPEED_LIMIT_0MPH: u16 = 0x0020;
    /// System integrity fault.
    pub const SYSTEM_INTEGRITY_FAULT: u16 = 0x0040;
    /// Motors enabled.
    pub const MOTORS_ENABLED: u16 = 0x0080;
    /// Balance mode.
    pub const BALANCE_MODE: u16 = 0x0100;
    /// Yaw transient.
    pub const YAW_TRANSIENT: u16 = 0x0200;
    /// Empty battery hazard.
    pub const EMPTY_BATTERY_HAZARD: u16 = 0x0400;
    /// Wheel slip.
    pub const WHEEL_SLIP: u16 = 0x1000;
    /// Motor feedback fault.
    pub const MOTOR_FEEDBACK_FAULT: u16 = 0x2000;
    /// Low battery hazard.
    pub const LOW_BATTERY_HAZARD: u16 = 0x4000;

    /// The bits that mean the robot must not be driven.
    pub const FAULT_MASK: u16 = Self::SAFETY_SHUTDOWN_1
        | Self::SAFETY_SHUTDOWN_2
        | Self::DISABLE_RESPONSE
        | Self::SPEED_LIMIT_0MPH
        | Self::SYSTEM_INTEGRITY_FAULT
        | Self::EMPTY_BATTERY_HAZARD
        | Self::MOTOR_FEEDBACK_FAULT;

    /// Whether a bit is set.
    pub fn has(self, bit: u16) -> bool {
        self.0 & bit != 0
    }

    /// Whether any fault bit is set.
    pub fn is_fault(self) -> bool {
        self.0 & Self::FAULT_MASK != 0
    }
}

/// 0x680: CU mode and status words.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CuStatus {
    /// CU mode / wake (raw).
    pub cu_mode: u16,
    /// Status word 1.
    pub status_word_1: StatusWord1,
    /// Status word 2 (raw; bits undocumented).
    pub status_word_2: u16,
}

/// One decoded frame of the RMP protocol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "message", rename_all = "snake_case")]
pub enum RmpMessage {
    /// 0x400: opens a status cycle; the four slots kept raw (meaning disputed).
    CycleStart {
        /// The four big-endian 16-bit slots.
        slots: [u16; 4],
    },
    /// 0x401.
    Attitude(Attitude),
    /// 0x402.
    WheelSpeeds(WheelSpeeds),
    /// 0x403.
    WheelDisplacement(WheelDisplacement),
    /// 0x404.
    Displacement(Displacement),
    /// 0x405.
    MotorTorque(MotorTorque),
    /// 0x406.
    BatteryAndMode(BatteryAndMode),
    /// 0x407: closes a status cycle.
    CommandEcho(CommandEcho),
    /// 0x680.
    CuStatus(CuStatus),
    /// 0x688: UI heartbeat, kept raw.
    UiHeartbeat {
        /// Data bytes.
        data: [u8; 8],
    },
    /// 0x413: a host command (motion plus optional configuration).
    Command(crate::command::MotionCounts),
    /// 0x412 with eight zero data bytes: the shutdown command.
    Shutdown,
    /// 0x412 with any other data (the UI sends such frames, for example
    /// with only its green button on): not a shutdown, kept raw, never acts.
    #[serde(rename = "unknown_0x412_payload")]
    Unknown412 {
        /// Data bytes carried.
        len: u8,
        /// The data (bytes past `len` are zero).
        data: [u8; 8],
    },
    /// Any other identifier: logged and skipped, never fatal.
    Unknown {
        /// The identifier.
        id: u16,
    },
}

fn need(frame: &CanFrame, needed: u8) -> Result<(), DecodeError> {
    if frame.len < needed {
        Err(DecodeError::ShortFrame {
            id: frame.id,
            len: frame.len,
            needed,
        })
    } else {
        Ok(())
    }
}

/// Decodes one frame with the profile's scales.
///
/// Unknown identifiers decode to [`RmpMessage::Unknown`]; a frame too short
/// for its message is a [`DecodeError`].
pub fn decode(frame: &CanFrame, profile: &RobotProfile) -> Result<RmpMessage, DecodeError> {
    let deg = std::f64::consts::PI / 180.0;
    let att = |s| f64::from(frame.slot_i16(s)) / profile.attitude_counts_per_deg * deg;
    let rate = |s| f64::from(frame.slot_i16(s)) / profile.rate_counts_per_degps * deg;
    let per_m = profile.displacement_counts_per_m;
    let msg = match frame.id {
        id::CYCLE_START => {
            need(frame, 8)?;
            RmpMessage::CycleStart {
                slots: [
                    frame.slot_u16(0),
                    frame.slot_u16(1),
                    frame.slot_u16(2),
                    frame.slot_u16(3),
                ],
            }
        }
        id::ATTITUDE => {
            need(frame, 8)?;
            RmpMessage::Attitude(Attitude {
                pitch_rad: att(0),
                pitch_rate_radps: rate(1),
                roll_rad: att(2),
                roll_rate_radps: rate(3),
            })
        }
        id::WHEEL_SPEEDS => {
            need(frame, 8)?;
            RmpMessage::WheelSpeeds(WheelSpeeds {
                left_wheel_mps: f64::from(frame.slot_i16(0)) / profile.wheel_speed_counts_per_mps,
                right_wheel_mps: f64::from(frame.slot_i16(1)) / profile.wheel_speed_counts_per_mps,
                yaw_rate_radps: profile.yaw_sign * rate(2),
                servo_frames: frame.slot_u16(3),
            })
        }
        id::WHEEL_DISPLACEMENT => {
            need(frame, 8)?;
            let (l, r) = (frame.integrator_i32(0), frame.integrator_i32(4));
            RmpMessage::WheelDisplacement(WheelDisplacement {
                left_counts: l,
                right_counts: r,
                left_m: f64::from(l) / per_m,
                right_m: f64::from(r) / per_m,
            })
        }
        id::DISPLACEMENT => {
            need(frame, 8)?;
            let (fa, yaw) = (frame.integrator_i32(0), frame.integrator_i32(4));
            RmpMessage::Displacement(Displacement {
                fore_aft_counts: fa,
                yaw_counts: yaw,
                fore_aft_m: f64::from(fa) / per_m,
                yaw_rad: profile.yaw_sign * f64::from(yaw) / profile.yaw_counts_per_rev
                    * std::f64::consts::TAU,
            })
        }
        id::MOTOR_TORQUE => {
            need(frame, 4)?;
            RmpMessage::MotorTorque(MotorTorque {
                left_nm: f64::from(frame.slot_i16(0)) / profile.torque_counts_per_nm,
                right_nm: f64::from(frame.slot_i16(1)) / profile.torque_counts_per_nm,
            })
        }
        id::BATTERY_AND_MODE => {
            need(frame, 8)?;
            RmpMessage::BatteryAndMode(BatteryAndMode {
                operational_mode: OperationalMode::from_raw(frame.slot_u16(0)),
                gain_schedule: GainSchedule::from_raw(frame.slot_u16(1)),
                ui_battery_v: 1.4 + 0.0125 * f64::from(frame.slot_u16(2)),
                powerbase_battery_v: f64::from(frame.slot_u16(3)) / 4.0,
            })
        }
        id::COMMAND_ECHO => {
            need(frame, 4)?;
            let (v, t) = (frame.slot_i16(0), frame.slot_i16(1));
            RmpMessage::CommandEcho(CommandEcho {
                velocity_counts: v,
                turn_counts: t,
                velocity_mps: f64::from(v) / profile.velocity_command_counts_per_mps,
                turn_radps: f64::from(t) / profile.turn_command_counts_per_radps,
            })
        }
        id::CU_STATUS => {
            need(frame, 6)?;
            RmpMessage::CuStatus(CuStatus {
                cu_mode: frame.slot_u16(0),
                status_word_1: StatusWord1(frame.slot_u16(1)),
                status_word_2: frame.slot_u16(2),
            })
        }
        id::UI_HEARTBEAT => RmpMessage::UiHeartbeat { data: frame.data },
        id::COMMAND => {
            need(frame, 8)?;
            RmpMessage::Command(crate::command::MotionCounts::from_frame(frame))
        }
        id::SHUTDOWN if crate::command::is_shutdown(frame) => RmpMessage::Shutdown,
        id::SHUTDOWN => RmpMessage::Unknown412 {
            len: frame.len,
            data: frame.data,
        },
        other => RmpMessage::Unknown { id: other },
    };
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_all_zero_0x412_is_shutdown() {
        let p = RobotProfile::rmp200();
        let zero = CanFrame::with_data(id::SHUTDOWN, [0; 8]);
        assert_eq!(decode(&zero, &p), Ok(RmpMessage::Shutdown));
        assert!(crate::is_shutdown(&zero));
        // A real UI frame from an RMP capture (green button only).
        let ui = CanFrame::with_data(id::SHUTDOWN, [0, 0, 0, 0, 0x01, 0x8E, 0, 0]);
        assert_eq!(
            decode(&ui, &p),
            Ok(RmpMessage::Unknown412 {
                len: 8,
                data: [0, 0, 0, 0, 0x01, 0x8E, 0, 0]
            })
        );
        assert!(!crate::is_shutdown(&ui));
        // Shorter frames are not the 8-byte command either.
        let short = CanFrame::new(0x412, &[0, 0]).expect("frame");
        assert!(matches!(
            decode(&short, &p),
            Ok(RmpMessage::Unknown412 { len: 2, .. })
        ));
        let json = serde_json::to_value(decode(&ui, &p).expect("decodes")).expect("json");
        assert_eq!(json["message"], "unknown_0x412_payload");
    }

    fn dec(id: u16, data: [u8; 8]) -> RmpMessage {
        decode(&CanFrame::with_data(id, data), &RobotProfile::rmp200()).expect("decodes")
    }

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b} (tolerance {tol})");
    }

    const DEG: f64 = std::f64::consts::PI / 180.0;

    // Test vectors from shared/RMP-PROTOCOL.md (the BSD driver's tests).
    #[test]
    fn vector_0x401_attitude() {
        let RmpMessage::Attitude(a) = dec(0x401, [0xFF, 0xF9, 0x00, 0x0F, 0xFF, 0xFF, 0x00, 0x09])
        else {
            panic!("wrong message")
        };
        let tol = 0.128 * DEG;
        close(a.pitch_rad, -0.897 * DEG, tol);
        close(a.pitch_rate_radps, 1.923 * DEG, tol);
        close(a.roll_rad, -0.128 * DEG, tol);
        close(a.roll_rate_radps, 1.154 * DEG, tol);
    }

    #[test]
    fn vector_0x402_wheel_speeds() {
        let RmpMessage::WheelSpeeds(w) =
            dec(0x402, [0x00, 0x0C, 0xFF, 0xF2, 0x00, 0x4B, 0x18, 0xD4])
        else {
            panic!("wrong message")
        };
        close(w.left_wheel_mps, 0.0361, 1e-4);
        close(w.right_wheel_mps, -0.0422, 1e-4);
        close(w.yaw_rate_radps, 9.6154 * DEG, 1e-4 * DEG);
        close(w.servo_time_s(), 63.56, 1e-9);
    }

    #[test]
    fn vector_0x403_wheel_displacement() {
        let RmpMessage::WheelDisplacement(w) =
            dec(0x403, [0xFE, 0x06, 0xFF, 0xFF, 0x00, 0x4F, 0x00, 0x00])
        else {
            panic!("wrong message")
        };
        close(w.left_m, -0.0152341, 1e-7);
        close(w.right_m, 0.0023784, 1e-7);
    }

    #[test]
    fn vector_0x404_displacement() {
        let RmpMessage::Displacement(d) =
            dec(0x404, [0xFC, 0x19, 0xFF, 0xFF, 0xFF, 0xAC, 0xFF, 0xFF])
        else {
            panic!("wrong message")
        };
        close(d.fore_aft_m, -0.0300768, 1e-7);
        // The published figure carries the driver's float rounding (5e-6 deg).
        close(d.yaw_rad, -0.268452 * DEG, 1e-5 * DEG);
    }

    #[test]
    fn vector_0x405_torque() {
        let RmpMessage::MotorTorque(t) = dec(0x405, [0xFF, 0xF9, 0x00, 0xA7, 0x00, 0x80, 0, 0])
        else {
            panic!("wrong message")
        };
        close(t.left_nm, -0.006399, 1e-6);
        close(t.right_nm, 0.152651, 1e-6);
    }

    #[test]
    fn vector_0x406_battery_and_mode() {
        let RmpMessage::BatteryAndMode(b) =
            dec(0x406, [0x00, 0x01, 0x00, 0x00, 0x02, 0x7A, 0x01, 0x38])
        else {
            panic!("wrong message")
        };
        assert_eq!(b.operational_mode, OperationalMode::Tractor);
        assert_eq!(b.gain_schedule, GainSchedule::Light);
        close(b.ui_battery_v, 9.325, 1e-9);
        close(b.powerbase_battery_v, 78.0, 1e-9);
    }

    #[test]
    fn yaw_sign_negates_yaw_only() {
        let mut p = RobotProfile::rmp200();
        p.yaw_sign = -1.0;
        let f = CanFrame::with_data(0x404, [0xFC, 0x19, 0xFF, 0xFF, 0xFF, 0xAC, 0xFF, 0xFF]);
        let RmpMessage::Displacement(d) = decode(&f, &p).expect("decodes") else {
            panic!("wrong message")
        };
        close(d.yaw_rad, 0.268452 * DEG, 1e-5 * DEG);
        close(d.fore_aft_m, -0.0300768, 1e-7);
    }

    #[test]
    fn status_word_bits() {
        let w = StatusWord1(0x0080 | 0x2000);
        assert!(w.has(StatusWord1::MOTORS_ENABLED));
        assert!(w.is_fault());
        assert!(!StatusWord1(0x0080 | 0x0100).is_fault());
    }

    #[test]
    fn short_and_unknown_frames_are_values_not_panics() {
        let p = RobotProfile::rmp200();
        let short = CanFrame::new(0x402, &[0, 1, 2]).expect("frame");
        assert_eq!(
            decode(&short, &p),
            Err(DecodeError::ShortFrame {
                id: 0x402,
                len: 3,
                needed: 8
            })
        );
        let unknown = CanFrame::new(0x414, &[]).expect("frame");
        assert_eq!(decode(&unknown, &p), Ok(RmpMessage::Unknown { id: 0x414 }));
        for id in 0..=0x7FFu16 {
            for len in 0..=8u8 {
                let f = CanFrame {
                    id,
                    len,
                    data: [0xA5; 8],
                };
                let _ = decode(&f, &p);
            }
        }
    }
}
