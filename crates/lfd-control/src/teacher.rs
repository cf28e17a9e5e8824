//! The teacher's signals to the runtime, as CAN frames on the robot's bus:
//! the dead-man heartbeat of `lfd-teleop --deadman` and the takeover
//! handshake between `lfd-teleop` and `lfd-run`.
//!
//! Three private standard ids that the RMP ignores (its protocol uses
//! 0x400-0x407, 0x412, 0x413, 0x680 and 0x688; the RMP 210 family 0x500 and
//! 0x501), low in priority (a high id loses arbitration to every RMP frame).
//! Every payload starts with the bytes `LFD` so that a stray frame on one of
//! these ids from another program is ignored, not obeyed:
//!
//! | id | sender | bytes 0-2 | byte 3 |
//! |----|--------|-----------|--------|
//! | [`DEADMAN_HEARTBEAT_ID`] 0x7A0 | teleop | `LFD` | 1 enable held, 0 released |
//! | [`TEACHER_REQUEST_ID`] 0x7A1 | teleop | `LFD` | [`TeacherRequest`] |
//! | [`RUNTIME_NOTICE_ID`] 0x7A2 | runtime | `LFD` | [`RuntimeNotice`] |
//!
//! The bus, not a local socket, carries them: `lfd-teleop` must be on the
//! bus anyway to send 0x413, so the bus reaches the runtime from wherever
//! teleop runs; and the runtime logs every received frame, so the log alone
//! replays the dead-man holds and the takeovers through the core.

use lfd_rmp::CanFrame;

/// The dead-man heartbeat (teleop to runtime), at least every 50 ms while
/// the enable key is held.
pub const DEADMAN_HEARTBEAT_ID: u16 = 0x7A0;
/// A teacher's takeover request, handback or end (teleop to runtime).
pub const TEACHER_REQUEST_ID: u16 = 0x7A1;
/// The runtime's answer (runtime to teleop).
pub const RUNTIME_NOTICE_ID: u16 = 0x7A2;
/// Default dead-man timeout: a heartbeat older than this holds the robot
/// (200 ms, measured on the runtime's clock).
pub const DEFAULT_DEADMAN_TIMEOUT_NS: u64 = 200_000_000;
/// How often `lfd-teleop --deadman` sends its heartbeat while the enable
/// key is held (ns): four heartbeats per timeout.
pub const DEADMAN_HEARTBEAT_PERIOD_NS: u64 = 50_000_000;

const MAGIC: [u8; 3] = *b"LFD";

fn frame(id: u16, code: u8) -> CanFrame {
    CanFrame::with_data(id, [MAGIC[0], MAGIC[1], MAGIC[2], code, 0, 0, 0, 0])
}

fn code_of(frame: &CanFrame, id: u16) -> Option<u8> {
    (frame.id == id && frame.len >= 4 && frame.data[..3] == MAGIC).then_some(frame.data[3])
}

/// A dead-man heartbeat: `held` says whether the enable key is down (a
/// release is sent once, so the robot holds at once rather than after the
/// timeout).
pub fn heartbeat_frame(held: bool) -> CanFrame {
    frame(DEADMAN_HEARTBEAT_ID, u8::from(held))
}

/// The heartbeat a frame carries: `Some(true)` enable held, `Some(false)`
/// released, `None` when it is not a heartbeat.
pub fn decode_heartbeat(frame: &CanFrame) -> Option<bool> {
    match code_of(frame, DEADMAN_HEARTBEAT_ID)? {
        0 => Some(false),
        1 => Some(true),
        _ => None,
    }
}

/// What a teacher asks of a running `lfd-run`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TeacherRequest {
    /// Stop sending motion: the teacher drives from the next command on
    /// (sent only after [`RuntimeNotice::TakenOver`]).
    TakeOver = 1,
    /// The teacher has sent its last command (zero): the policy drives again.
    HandBack = 2,
    /// End the episode ([`crate::EndReason::TeacherEnded`]).
    EndEpisode = 3,
}

impl TeacherRequest {
    /// The request's frame.
    pub fn to_frame(self) -> CanFrame {
        frame(TEACHER_REQUEST_ID, self as u8)
    }

    /// The request a frame carries, if it is one.
    pub fn decode(frame: &CanFrame) -> Option<Self> {
        Some(match code_of(frame, TEACHER_REQUEST_ID)? {
            1 => Self::TakeOver,
            2 => Self::HandBack,
            3 => Self::EndEpisode,
            _ => return None,
        })
    }
}

/// What the runtime answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuntimeNotice {
    /// The runtime has sent its last command (zero) and sends no 0x413
    /// until the handback: the teacher may drive now.
    TakenOver = 1,
    /// The runtime took the handback and drives again.
    HandedBack = 2,
    /// The episode has ended; the runtime sends nothing more.
    Ended = 3,
}

impl RuntimeNotice {
    /// The notice's frame.
    pub fn to_frame(self) -> CanFrame {
        frame(RUNTIME_NOTICE_ID, self as u8)
    }

    /// The notice a frame carries, if it is one.
    pub fn decode(frame: &CanFrame) -> Option<Self> {
        Some(match code_of(frame, RUNTIME_NOTICE_ID)? {
            1 => Self::TakenOver,
            2 => Self::HandedBack,
            3 => Self::Ended,
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_and_strays_are_ignored() {
        assert_eq!(decode_heartbeat(&heartbeat_frame(true)), Some(true));
        assert_eq!(decode_heartbeat(&heartbeat_frame(false)), Some(false));
        for r in [
            TeacherRequest::TakeOver,
            TeacherRequest::HandBack,
            TeacherRequest::EndEpisode,
        ] {
            assert_eq!(TeacherRequest::decode(&r.to_frame()), Some(r));
            assert_eq!(RuntimeNotice::decode(&r.to_frame()), None);
        }
        for n in [
            RuntimeNotice::TakenOver,
            RuntimeNotice::HandedBack,
            RuntimeNotice::Ended,
        ] {
            assert_eq!(RuntimeNotice::decode(&n.to_frame()), Some(n));
        }
        // Right id, wrong magic, unknown code or short: ignored.
        let stray = CanFrame::with_data(TEACHER_REQUEST_ID, [1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(TeacherRequest::decode(&stray), None);
        let mut unknown = TeacherRequest::TakeOver.to_frame();
        unknown.data[3] = 9;
        assert_eq!(TeacherRequest::decode(&unknown), None);
        let mut short = heartbeat_frame(true);
        short.len = 3;
        assert_eq!(decode_heartbeat(&short), None);
        assert_eq!(decode_heartbeat(&TeacherRequest::TakeOver.to_frame()), None);
    }
}
