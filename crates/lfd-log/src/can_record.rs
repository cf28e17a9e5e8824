//! The fixed-size binary record that carries one CAN frame on `/can/rx` and
//! `/can/tx`. Specified in `schemas/can-frame.md`, which is also embedded in
//! every log as the channel's Schema record.

use lfd_rmp::{CanFrame, MAX_STANDARD_ID};

/// Bytes per record.
pub const CAN_RECORD_LEN: usize = 16;

/// Message (and schema) encoding name of the CAN channels.
pub const CAN_ENCODING: &str = "lfd-can-frame-v1";

/// Schema name of the CAN channels.
pub const CAN_SCHEMA_NAME: &str = "lfd.CanFrame";

/// The specification, stored as the schema data.
pub const CAN_SCHEMA_TEXT: &str = include_str!("../../../schemas/can-frame.md");

/// Why 16 bytes are not a CAN record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CanRecordError {
    /// Wrong size.
    #[error("CAN record is {len} bytes, expected {CAN_RECORD_LEN}")]
    Length {
        /// Bytes given.
        len: usize,
    },
    /// Flags or reserved byte not zero (a newer writer, or corruption).
    #[error("CAN record has unsupported flags {flags:#04x} / reserved byte {reserved:#04x}")]
    Flags {
        /// Byte 1.
        flags: u8,
        /// Byte 3.
        reserved: u8,
    },
    /// Length code above 8.
    #[error("CAN record has data length {len} (classic CAN carries at most 8)")]
    DataLength {
        /// Byte 2.
        len: u8,
    },
    /// Identifier does not fit in 11 bits.
    #[error("CAN record has identifier {id:#x}, not a standard 11-bit identifier")]
    Identifier {
        /// Bytes 4-7.
        id: u32,
    },
}

/// Whether a frame can be stored (id within 11 bits, at most 8 bytes).
pub fn frame_is_storable(frame: &CanFrame) -> bool {
    frame.len <= 8 && frame.id <= MAX_STANDARD_ID
}

/// Encodes one frame. Bytes past `len` are written as zero whatever the
/// frame holds. The caller checks [`frame_is_storable`].
pub fn encode_can_record(iface: u8, frame: &CanFrame) -> [u8; CAN_RECORD_LEN] {
    let mut out = [0u8; CAN_RECORD_LEN];
    let len = frame.len.min(8);
    out[0] = iface;
    out[2] = len;
    out[4..8].copy_from_slice(&u32::from(frame.id).to_le_bytes());
    let n = usize::from(len);
    out[8..8 + n].copy_from_slice(&frame.data[..n]);
    out
}

/// Decodes one record into the interface index and the frame. Data bytes
/// past the length are cleared, so the frame keeps `lfd_rmp`'s invariant.
pub fn decode_can_record(bytes: &[u8]) -> Result<(u8, CanFrame), CanRecordError> {
    let rec: &[u8; CAN_RECORD_LEN] = bytes
        .try_into()
        .map_err(|_| CanRecordError::Length { len: bytes.len() })?;
    let (flags, len, reserved) = (rec[1], rec[2], rec[3]);
    if flags != 0 || reserved != 0 {
        return Err(CanRecordError::Flags { flags, reserved });
    }
    if len > 8 {
        return Err(CanRecordError::DataLength { len });
    }
    let id = u32::from_le_bytes([rec[4], rec[5], rec[6], rec[7]]);
    if id > u32::from(MAX_STANDARD_ID) {
        return Err(CanRecordError::Identifier { id });
    }
    let mut data = [0u8; 8];
    let n = usize::from(len);
    data[..n].copy_from_slice(&rec[8..8 + n]);
    Ok((
        rec[0],
        CanFrame {
            id: id as u16,
            len,
            data,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_matches_the_spec() {
        let frame = CanFrame::new(0x402, &[0x00, 0x0C, 0xFF, 0xF2, 0x00]).expect("frame");
        let rec = encode_can_record(1, &frame);
        assert_eq!(
            rec,
            [
                1, 0, 5, 0, 0x02, 0x04, 0, 0, 0x00, 0x0C, 0xFF, 0xF2, 0x00, 0, 0, 0
            ]
        );
        assert_eq!(decode_can_record(&rec), Ok((1, frame)));
    }

    #[test]
    fn garbage_past_len_is_neither_written_nor_read() {
        let frame = CanFrame {
            id: 0x7FF,
            len: 2,
            data: [1, 2, 3, 4, 5, 6, 7, 8],
        };
        let rec = encode_can_record(0, &frame);
        assert_eq!(&rec[10..], &[0; 6]);
        let mut dirty = rec;
        dirty[15] = 0xAA;
        let (_, back) = decode_can_record(&dirty).expect("decodes");
        assert_eq!(back.data, [1, 2, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn bad_records_are_errors() {
        assert_eq!(
            decode_can_record(&[0; 15]),
            Err(CanRecordError::Length { len: 15 })
        );
        let mut rec = [0u8; 16];
        rec[2] = 9;
        assert_eq!(
            decode_can_record(&rec),
            Err(CanRecordError::DataLength { len: 9 })
        );
        rec[2] = 0;
        rec[1] = 1;
        assert!(matches!(
            decode_can_record(&rec),
            Err(CanRecordError::Flags { .. })
        ));
        rec[1] = 0;
        rec[5] = 0x08;
        assert_eq!(
            decode_can_record(&rec),
            Err(CanRecordError::Identifier { id: 0x800 })
        );
    }
}
