//! Angle wrapping, the one place where angles are brought to (-pi, pi].

use std::f64::consts::{PI, TAU};

/// `angle` wrapped to (-pi, pi]. Non-finite input comes back unchanged (NaN
/// stays NaN) so that callers' finiteness checks still see it.
pub fn wrap_angle(angle: f64) -> f64 {
    if !angle.is_finite() {
        return angle;
    }
    let r = angle.rem_euclid(TAU);
    // rem_euclid gives [0, 2 pi]; the upper end can be reached by rounding.
    if r > PI { r - TAU } else { r }
}

/// `to - from`, wrapped to (-pi, pi].
pub fn angle_difference(to: f64, from: f64) -> f64 {
    wrap_angle(to - from)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn check(input: f64, expected: f64) {
        let got = wrap_angle(input);
        assert!(
            (got - expected).abs() < 1e-12,
            "wrap({input}) = {got}, expected {expected}"
        );
    }

    #[test]
    fn known_values() {
        check(0.0, 0.0);
        check(PI, PI);
        check(-PI, PI);
        check(3.0 * PI, PI);
        check(-3.0 * PI / 2.0, PI / 2.0);
        check(TAU + 0.25, 0.25);
        check(-1e-20, -1e-20);
    }

    proptest! {
        #[test]
        fn wrapped_is_in_half_open_interval_and_equivalent(a in -1e6f64..1e6) {
            let w = wrap_angle(a);
            prop_assert!(w > -PI && w <= PI, "{w}");
            // Same direction: sine and cosine agree.
            prop_assert!((w.sin() - a.sin()).abs() < 1e-6);
            prop_assert!((w.cos() - a.cos()).abs() < 1e-6);
        }
    }
}
