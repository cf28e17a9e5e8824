//! Synthetic RMP traffic for this crate's tests and benchmarks (not a
//! simulator: `lfd-rmp-sim` has the plant). Builds the frames of one status
//! cycle with the real identifiers, order and byte layout.

use lfd_rmp::{CanFrame, put_integrator_i32};

/// The eight frames 0x400..=0x407 of one status cycle, in bus order, with
/// servo frame counter `servo`, the fore/aft and yaw integrators (0x404),
/// and velocity/turn command echo counts (0x407).
pub fn status_cycle_frames(
    servo: u16,
    fore_aft_counts: i32,
    yaw_counts: i32,
    echo_counts: (i16, i16),
) -> [CanFrame; 8] {
    let mut disp = [0u8; 8];
    put_integrator_i32(&mut disp[0..4], fore_aft_counts);
    put_integrator_i32(&mut disp[4..8], yaw_counts);
    let s = servo.to_be_bytes();
    let v = echo_counts.0.to_be_bytes();
    let w = echo_counts.1.to_be_bytes();
    [
        CanFrame::with_data(0x400, [0; 8]),
        CanFrame::with_data(0x401, [0xFF, 0xF9, 0x00, 0x0F, 0xFF, 0xFF, 0x00, 0x09]),
        CanFrame::with_data(0x402, [0, 0x0C, 0xFF, 0xF2, 0, 0x4B, s[0], s[1]]),
        CanFrame::with_data(0x403, [0xFE, 0x06, 0xFF, 0xFF, 0x00, 0x4F, 0x00, 0x00]),
        CanFrame::with_data(0x404, disp),
        CanFrame::with_data(0x405, [0xFF, 0xF9, 0x00, 0xA7, 0x00, 0x80, 0, 0]),
        CanFrame::with_data(0x406, [0, 1, 0, 0, 0x02, 0x7A, 0x01, 0x38]),
        CanFrame::with_data(0x407, [v[0], v[1], w[0], w[1], 0, 0, 0, 0]),
    ]
}
