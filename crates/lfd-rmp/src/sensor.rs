//! Sensor readings beyond the RMP's own, as CAN frames on the robot's bus:
//! the ball sensor of the ball-interception task (thesis 3.2).
//!
//! A sensor node (a camera tracking the ball on a robot, the ball world in
//! simulation) sends the ball's position in the robot frame on a private
//! standard id the RMP ignores, like the teacher's frames of
//! `lfd_control::teacher`: the runtime logs every received frame, so the
//! log alone replays what the policy saw, and the dataset converter reads
//! the ball from the same frames.
//!
//! | id | sender | bytes 0-2 | bytes 3-4 | bytes 5-6 | byte 7 |
//! |----|--------|-----------|-----------|-----------|--------|
//! | [`BALL_SENSOR_ID`] 0x7B0 | sensor | `LFD` | x, mm, i16 big-endian | y, mm, i16 big-endian | 1 seen, 0 not seen |
//!
//! `x` is forward and `y` to the left of the robot, as the robot frame of
//! `lfd-task`; big-endian as the RMP's own payloads. One millimetre
//! resolution, +-32.767 m range: the ball world is 5 m square. A reading
//! outside that range is refused by [`ball_frame`], never wrapped.

use crate::CanFrame;

/// The ball sensor's reading (sensor to runtime).
pub const BALL_SENSOR_ID: u16 = 0x7B0;

const MAGIC: [u8; 3] = *b"LFD";

/// What a ball sensor frame says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BallReading {
    /// The ball, in the robot frame, m (millimetre resolution): `[x, y]`.
    Seen([f64; 2]),
    /// The sensor does not see the ball.
    NotSeen,
}

fn to_mm(m: f64) -> Option<i16> {
    let mm = (m * 1000.0).round();
    (mm.is_finite() && mm >= f64::from(i16::MIN) && mm <= f64::from(i16::MAX)).then_some(mm as i16)
}

/// The frame of a reading; `None` when a coordinate is not finite or out
/// of the frame's +-32.767 m.
pub fn ball_frame(reading: BallReading) -> Option<CanFrame> {
    let (x, y, seen) = match reading {
        BallReading::Seen([x, y]) => (to_mm(x)?, to_mm(y)?, 1),
        BallReading::NotSeen => (0, 0, 0),
    };
    let [x0, x1] = x.to_be_bytes();
    let [y0, y1] = y.to_be_bytes();
    Some(CanFrame::with_data(
        BALL_SENSOR_ID,
        [MAGIC[0], MAGIC[1], MAGIC[2], x0, x1, y0, y1, seen],
    ))
}

/// The reading a frame carries; `None` when it is not a ball sensor frame
/// (another id, fewer than 8 bytes, no `LFD`, a flag other than 0 or 1).
pub fn decode_ball(frame: &CanFrame) -> Option<BallReading> {
    if frame.id != BALL_SENSOR_ID || frame.len < 8 || frame.data[..3] != MAGIC {
        return None;
    }
    let d = &frame.data;
    let mm = |a: u8, b: u8| f64::from(i16::from_be_bytes([a, b])) / 1000.0;
    match d[7] {
        1 => Some(BallReading::Seen([mm(d[3], d[4]), mm(d[5], d[6])])),
        0 => Some(BallReading::NotSeen),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_frames() {
        let f = ball_frame(BallReading::Seen([1.2345, -0.5])).expect("in range");
        assert_eq!(f.id, 0x7B0);
        assert_eq!(f.len, 8);
        // 1235 mm = 0x04D3, -500 mm = 0xFE0C.
        assert_eq!(f.data, [b'L', b'F', b'D', 0x04, 0xD3, 0xFE, 0x0C, 1]);
        assert_eq!(decode_ball(&f), Some(BallReading::Seen([1.235, -0.5])));
        let none = ball_frame(BallReading::NotSeen).expect("frame");
        assert_eq!(decode_ball(&none), Some(BallReading::NotSeen));
    }

    #[test]
    fn out_of_range_and_foreign_frames_are_refused() {
        assert_eq!(ball_frame(BallReading::Seen([40.0, 0.0])), None);
        assert_eq!(ball_frame(BallReading::Seen([0.0, f64::NAN])), None);
        let good = ball_frame(BallReading::Seen([0.1, 0.2])).expect("frame");
        let mut other_id = good;
        other_id.id = 0x7A0;
        assert_eq!(decode_ball(&other_id), None);
        let mut short = good;
        short.len = 7;
        assert_eq!(decode_ball(&short), None);
        let mut foreign = good;
        foreign.data[0] = b'X';
        assert_eq!(decode_ball(&foreign), None);
        let mut flag = good;
        flag.data[7] = 2;
        assert_eq!(decode_ball(&flag), None);
    }

    proptest::proptest! {
        /// Every in-range reading comes back to the millimetre.
        #[test]
        fn readings_round_trip(x in -32.7f64..32.7, y in -32.7f64..32.7) {
            let f = ball_frame(BallReading::Seen([x, y])).expect("in range");
            let Some(BallReading::Seen(p)) = decode_ball(&f) else {
                return Err(proptest::test_runner::TestCaseError::fail("not decoded"));
            };
            proptest::prop_assert!((p[0] - x).abs() <= 0.0005 + 1e-12);
            proptest::prop_assert!((p[1] - y).abs() <= 0.0005 + 1e-12);
        }
    }
}
