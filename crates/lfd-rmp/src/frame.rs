//! The raw CAN frame and the identifiers of the RMP protocol.

use serde::{Deserialize, Serialize};

/// CAN identifiers used by the RMP (standard 11-bit).
pub mod id {
    /// Opens a status cycle (build id / counter; fields disputed).
    pub const CYCLE_START: u16 = 0x400;
    /// Pitch, pitch rate, roll, roll rate.
    pub const ATTITUDE: u16 = 0x401;
    /// Wheel speeds, yaw rate, servo frames.
    pub const WHEEL_SPEEDS: u16 = 0x402;
    /// Integrated left and right wheel displacement.
    pub const WHEEL_DISPLACEMENT: u16 = 0x403;
    /// Integrated fore/aft displacement and yaw.
    pub const DISPLACEMENT: u16 = 0x404;
    /// Left and right motor torque.
    pub const MOTOR_TORQUE: u16 = 0x405;
    /// Operational mode, gain schedule, batteries.
    pub const BATTERY_AND_MODE: u16 = 0x406;
    /// Echo of the velocity and turn commands; closes a cycle.
    pub const COMMAND_ECHO: u16 = 0x407;
    /// 0x412: the shutdown command when its 8 data bytes are all zero; the
    /// UI also sends 0x412 frames with other data, which are not.
    pub const SHUTDOWN: u16 = 0x412;
    /// Motion and configuration command (host to robot).
    pub const COMMAND: u16 = 0x413;
    /// Seen on real buses, meaning unknown.
    pub const UNKNOWN_414: u16 = 0x414;
    /// CU mode and status words.
    pub const CU_STATUS: u16 = 0x680;
    /// UI heartbeat (UI to CU).
    pub const UI_HEARTBEAT: u16 = 0x688;
}

/// The largest standard (11-bit) identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// One classic CAN frame: an 11-bit identifier and up to 8 data bytes.
///
/// Plain data with no heap: the recorder's hot loop copies these by value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CanFrame {
    /// Standard 11-bit identifier.
    pub id: u16,
    /// Data length code, 0..=8.
    pub len: u8,
    /// Data bytes; bytes past `len` are zero.
    pub data: [u8; 8],
}

/// Why bytes cannot form a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The identifier does not fit in 11 bits.
    #[error("CAN id {id:#x} is not a standard 11-bit identifier")]
    IdOutOfRange {
        /// The offending identifier.
        id: u32,
    },
    /// More than 8 data bytes.
    #[error("CAN frame with {len} data bytes (classic CAN carries at most 8)")]
    TooLong {
        /// The offending length.
        len: usize,
    },
}

impl CanFrame {
    /// A frame from an identifier and data bytes.
    pub fn new(id: u32, bytes: &[u8]) -> Result<Self, FrameError> {
        if id > u32::from(MAX_STANDARD_ID) {
            return Err(FrameError::IdOutOfRange { id });
        }
        if bytes.len() > 8 {
            return Err(FrameError::TooLong { len: bytes.len() });
        }
        let mut data = [0u8; 8];
        data[..bytes.len()].copy_from_slice(bytes);
        Ok(Self {
            id: id as u16,
            len: bytes.len() as u8,
            data,
        })
    }

    /// A full 8-byte frame; infallible for a valid identifier constant.
    pub const fn with_data(id: u16, data: [u8; 8]) -> Self {
        Self {
            id: id & MAX_STANDARD_ID,
            len: 8,
            data,
        }
    }

    /// The data bytes actually carried.
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.len.min(8))]
    }

    /// Big-endian u16 in slot `s` (bytes 2s, 2s+1). Caller checks `len`.
    pub(crate) fn slot_u16(&self, s: usize) -> u16 {
        u16::from_be_bytes([self.data[2 * s], self.data[2 * s + 1]])
    }

    /// Big-endian i16 in slot `s`.
    pub(crate) fn slot_i16(&self, s: usize) -> i16 {
        self.slot_u16(s) as i16
    }

    /// The word-swapped signed 32-bit integrator starting at byte `at`
    /// (0 or 4): low 16-bit word first, each word big-endian.
    pub(crate) fn integrator_i32(&self, at: usize) -> i32 {
        let b = &self.data[at..at + 4];
        (u32::from(b[2]) << 24 | u32::from(b[3]) << 16 | u32::from(b[0]) << 8 | u32::from(b[1]))
            as i32
    }
}

/// Writes a word-swapped 32-bit integrator into `out` (4 bytes): the inverse
/// of the decoder, used by the simulator.
pub fn put_integrator_i32(out: &mut [u8], value: i32) {
    let v = value as u32;
    out[0] = (v >> 8) as u8;
    out[1] = v as u8;
    out[2] = (v >> 24) as u8;
    out[3] = (v >> 16) as u8;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrator_round_trips() {
        for v in [0, 1, -1, 79, -506, i32::MAX, i32::MIN, 0x1234_5678] {
            let mut data = [0u8; 8];
            put_integrator_i32(&mut data[4..8], v);
            assert_eq!(CanFrame::with_data(0x403, data).integrator_i32(4), v);
        }
    }

    #[test]
    fn rejects_bad_frames() {
        assert_eq!(
            CanFrame::new(0x800, &[]),
            Err(FrameError::IdOutOfRange { id: 0x800 })
        );
        assert_eq!(
            CanFrame::new(0x400, &[0; 9]),
            Err(FrameError::TooLong { len: 9 })
        );
        let f = CanFrame::new(0x413, &[1, 2, 3]).expect("valid");
        assert_eq!(f.payload(), &[1, 2, 3]);
    }
}
