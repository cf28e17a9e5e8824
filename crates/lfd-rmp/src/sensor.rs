//! Sensor readings beyond the RMP's own, as CAN frames on the robot's bus:
//! the ball sensor of the ball-interception task (thesis 3.2), the
//! range-finders of the simplified racetrack (thesis 7.2) and the forward
//! camera of the chapter 6 racetrack (thesis 6.2).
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
//! | id | sender | byte 0 | bytes 1-2 | bytes 3-4 | bytes 5-6 | byte 7 |
//! |----|--------|--------|-----------|-----------|-----------|--------|
//! | [`RANGE_SENSOR_ID`] 0x7B1 | sensor | `R` | left range, mm, u16 big-endian | centre | right | the centre's border: 0 left, 1 right, 2 none |
//!
//! | id | sender | bytes 0-1 | bytes 2-3 | bytes 4-5 | bytes 6-7 |
//! |----|--------|-----------|-----------|-----------|-----------|
//! | [`BORDER_CUBIC_ID`] 0x7B2 | camera | `c0`, mm | `c1`, 1e-4 | `c2`, 1e-4 /m | `c3`, 1e-4 /m^2 |
//!
//! The camera frame carries the track model a forward camera's vision
//! computes, as automotive lane cameras send a lane's cubic on CAN: the
//! coefficients of `y = c0 + c1 x + c2 x^2 + c3 x^3` (robot frame, m) fitted
//! to the border points it saw in its recent images (thesis line 1450), each
//! an i16 big-endian at the scale given, saturating at the i16 range (a
//! fit that far out is an outlier the policy sees as the limit).
//!
//! `x` is forward and `y` to the left of the robot, as the robot frame of
//! `lfd-task`; big-endian as the RMP's own payloads. One millimetre
//! resolution, +-32.767 m range: the ball world is 5 m square. A reading
//! outside that range is refused by [`ball_frame`], never wrapped.

use crate::CanFrame;

/// The range-finders' reading (sensor to runtime).
pub const RANGE_SENSOR_ID: u16 = 0x7B1;

const RANGE_TAG: u8 = b'R';

/// What a range-finder frame says: three ranges (left, centre, right; m,
/// millimetre resolution, 0 to 65.535 m) and which border the centre one
/// sees (`Some(true)` the right, `Some(false)` the left, `None` neither).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeReading {
    /// Left, centre and right range, m.
    pub ranges_m: [f64; 3],
    /// Whether the centre range-finder sees the right border.
    pub centre_sees_right_border: Option<bool>,
}

/// The frame of a range reading; `None` when a range is not finite,
/// negative or beyond the frame's 65.535 m.
pub fn range_frame(reading: RangeReading) -> Option<CanFrame> {
    let mut data = [0u8; 8];
    data[0] = RANGE_TAG;
    for (k, r) in reading.ranges_m.iter().enumerate() {
        let mm = (r * 1000.0).round();
        if !(mm.is_finite() && (0.0..=f64::from(u16::MAX)).contains(&mm)) {
            return None;
        }
        let [a, b] = (mm as u16).to_be_bytes();
        data[1 + 2 * k] = a;
        data[2 + 2 * k] = b;
    }
    data[7] = match reading.centre_sees_right_border {
        Some(false) => 0,
        Some(true) => 1,
        None => 2,
    };
    Some(CanFrame::with_data(RANGE_SENSOR_ID, data))
}

/// The reading a frame carries; `None` when it is not a range-finder frame
/// (another id, fewer than 8 bytes, no `R`, a side other than 0, 1 or 2).
pub fn decode_ranges(frame: &CanFrame) -> Option<RangeReading> {
    if frame.id != RANGE_SENSOR_ID || frame.len < 8 || frame.data[0] != RANGE_TAG {
        return None;
    }
    let d = &frame.data;
    let m = |k: usize| f64::from(u16::from_be_bytes([d[1 + 2 * k], d[2 + 2 * k]])) / 1000.0;
    let side = match d[7] {
        0 => Some(false),
        1 => Some(true),
        2 => None,
        _ => return None,
    };
    Some(RangeReading {
        ranges_m: [m(0), m(1), m(2)],
        centre_sees_right_border: side,
    })
}

/// The forward camera's border cubic (camera to runtime).
pub const BORDER_CUBIC_ID: u16 = 0x7B2;

/// The scales of the border cubic's fields: coefficient `k` is its field's
/// counts times `BORDER_CUBIC_SCALES[k]` (m, 1, 1/m, 1/m^2).
pub const BORDER_CUBIC_SCALES: [f64; 4] = [1e-3, 1e-4, 1e-4, 1e-4];

/// The frame of a border cubic `[c0, c1, c2, c3]`, each field saturated at
/// the i16 range; `None` when a coefficient is not finite.
pub fn border_cubic_frame(c: [f64; 4]) -> Option<CanFrame> {
    let mut data = [0u8; 8];
    for (k, (v, scale)) in c.iter().zip(BORDER_CUBIC_SCALES).enumerate() {
        if !v.is_finite() {
            return None;
        }
        let counts = (v / scale)
            .round()
            .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        data[2 * k..2 * k + 2].copy_from_slice(&counts.to_be_bytes());
    }
    Some(CanFrame::with_data(BORDER_CUBIC_ID, data))
}

/// The border cubic a frame carries; `None` when it is not a camera frame
/// (another id, fewer than 8 bytes).
pub fn decode_border_cubic(frame: &CanFrame) -> Option<[f64; 4]> {
    if frame.id != BORDER_CUBIC_ID || frame.len < 8 {
        return None;
    }
    let d = &frame.data;
    let mut c = [0.0; 4];
    for (k, (out, scale)) in c.iter_mut().zip(BORDER_CUBIC_SCALES).enumerate() {
        *out = f64::from(i16::from_be_bytes([d[2 * k], d[2 * k + 1]])) * scale;
    }
    Some(c)
}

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

    #[test]
    fn range_frames_known_and_refused() {
        let r = RangeReading {
            ranges_m: [0.45, 5.0, 1.2344],
            centre_sees_right_border: Some(true),
        };
        let f = range_frame(r).expect("in range");
        assert_eq!(f.id, 0x7B1);
        // 450 mm = 0x01C2, 5000 = 0x1388, 1234 = 0x04D2.
        assert_eq!(f.data, [b'R', 0x01, 0xC2, 0x13, 0x88, 0x04, 0xD2, 1]);
        let back = decode_ranges(&f).expect("decodes");
        assert_eq!(back.ranges_m, [0.45, 5.0, 1.234]);
        assert_eq!(back.centre_sees_right_border, Some(true));
        let none = RangeReading {
            centre_sees_right_border: None,
            ..r
        };
        assert_eq!(
            decode_ranges(&range_frame(none).expect("frame")).map(|x| x.centre_sees_right_border),
            Some(None)
        );
        for bad in [-0.1, 70.0, f64::NAN] {
            assert_eq!(
                range_frame(RangeReading {
                    ranges_m: [bad, 1.0, 1.0],
                    ..r
                }),
                None
            );
        }
        let mut side = f;
        side.data[7] = 3;
        assert_eq!(decode_ranges(&side), None);
        let mut tag = f;
        tag.data[0] = b'L';
        assert_eq!(decode_ranges(&tag), None);
        // A ball frame is not a range frame, nor the other way round.
        let ball = ball_frame(BallReading::Seen([0.1, 0.2])).expect("frame");
        assert_eq!(decode_ranges(&ball), None);
        assert_eq!(decode_ball(&f), None);
    }

    #[test]
    fn border_cubic_frames_known_saturated_and_refused() {
        let f = border_cubic_frame([0.25, -0.5, 0.3333, -0.01]).expect("finite");
        assert_eq!(f.id, 0x7B2);
        // 250 = 0x00FA, -5000 = 0xEC78, 3333 = 0x0D05, -100 = 0xFF9C.
        assert_eq!(f.data, [0x00, 0xFA, 0xEC, 0x78, 0x0D, 0x05, 0xFF, 0x9C]);
        let back = decode_border_cubic(&f).expect("decodes");
        for (b, w) in back.iter().zip([0.25, -0.5, 0.3333, -0.01]) {
            assert!((b - w).abs() < 1e-9, "{back:?}");
        }
        let far = border_cubic_frame([100.0, -10.0, 0.0, 0.0]).expect("saturates");
        let c = decode_border_cubic(&far).expect("decodes");
        assert!(
            (c[0] - 32.767).abs() < 1e-9 && (c[1] + 3.2768).abs() < 1e-9,
            "{c:?}"
        );
        assert_eq!(border_cubic_frame([0.0, f64::NAN, 0.0, 0.0]), None);
        let mut short = f;
        short.len = 6;
        assert_eq!(decode_border_cubic(&short), None);
        let ranges = range_frame(RangeReading {
            ranges_m: [1.0; 3],
            centre_sees_right_border: None,
        })
        .expect("frame");
        assert_eq!(decode_border_cubic(&ranges), None);
        assert_eq!(decode_ranges(&f), None);
        assert_eq!(decode_ball(&f), None);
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
