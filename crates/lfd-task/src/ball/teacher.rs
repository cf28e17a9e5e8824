//! The demonstration teacher of the ball-interception study: "a hand-written
//! suboptimal controller able to select changes in rotational and
//! translational speed" (thesis line 646; footnote at line 291: the one
//! study of the thesis whose teacher is not a human). The thesis gives no
//! more of it than that, and reports that it intercepted 62 % of the test
//! starts (Table 3.2, line 697).
//!
//! The law here is pure pursuit of the ball's *current* position: turn
//! towards the ball's bearing and drive forward as far as the ball is ahead.
//! It never predicts where the ball is going, so a ball crossing the robot's
//! path is chased from behind instead of met, and it slows down whenever the
//! ball is off to the side: suboptimal by construction, and the kind of
//! error critiques can correct (Fig. 3.4's loop is what it makes of a ball
//! that passes beside it). Its only constants are the thesis's limits; no
//! gain of it was chosen by looking at how often it succeeds.

use std::f64::consts::FRAC_PI_2;

use crate::spec::CONTROL_PERIOD_S;
use crate::{Error, check_finite};

use super::BallInterception;
use super::kinematics::{OMEGA_MAX_RADPS, V_MAX_MPS};

/// The teacher's action `(dv, domega)` for a ball-interception observation
/// (the order of [`BallInterception`]'s observation spec).
///
/// The robot's current speeds are read from the observation: the distance
/// travelled in the last step over [`CONTROL_PERIOD_S`] is `v`, the heading
/// change over it is `omega` (both 0 at the first step, when the robot is
/// taken to be at rest). The target rotational speed is the full 3 rad/s
/// (thesis line 640) towards the ball when its bearing is a right angle or
/// more, and proportionally less for a smaller bearing; the target
/// translational speed is the full 2 m/s scaled by the cosine of the
/// bearing, and 0 for a ball behind. The action moves each speed towards its
/// target as far as one step's acceleration bound allows (line 640). A
/// non-finite observation is an error.
pub fn teacher_action(observation: &[f64; 6]) -> Result<[f64; 2], Error> {
    const FIELDS: [&str; 6] = [
        "z.ball_distance",
        "z.ball_bearing",
        "z.ball_distance_change",
        "z.ball_bearing_change",
        "z.distance_travelled",
        "z.heading_change",
    ];
    for (value, field) in observation.iter().zip(FIELDS) {
        check_finite(BallInterception::NAME, field, *value)?;
    }
    let bearing_rad = observation[1];
    let v_now_mps = observation[4] / CONTROL_PERIOD_S;
    let omega_now_radps = observation[5] / CONTROL_PERIOD_S;
    let omega_target_radps = OMEGA_MAX_RADPS * (bearing_rad / FRAC_PI_2).clamp(-1.0, 1.0);
    let v_target_mps = V_MAX_MPS * bearing_rad.cos().max(0.0);
    let dv_max = BallInterception::dv_max_per_step_mps();
    let domega_max = BallInterception::domega_max_per_step_radps();
    Ok([
        (v_target_mps - v_now_mps).clamp(-dv_max, dv_max),
        (omega_target_radps - omega_now_radps).clamp(-domega_max, domega_max),
    ])
}
