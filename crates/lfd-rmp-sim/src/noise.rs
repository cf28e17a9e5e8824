//! Seeded noise: the simulator's only source of randomness.
//!
//! Three independent ChaCha8 streams come from one seed: one perturbs the
//! physics (wheel slip), one the sensors (attitude, gyro, torque), and one
//! draws the rotational dead-reckoning drift (the per-plant wheel mismatch
//! and turn scale, then the turn random walk). So
//! whether or how often status frames are produced never changes the true
//! trajectory, and the same seed with the same commands gives the same
//! frames bit for bit.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

/// Standard deviations of the simulated noise. All zero is a noise-free
/// plant whose odometry equals the true pose up to count quantization.
///
/// [`NoiseConfig::level`] scales the documented defaults (level 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// Wheel slip: standard deviation of the relative difference between a
    /// wheel's ground travel and its encoder travel, per 10 ms cycle, drawn
    /// independently for each wheel (scaled by `sqrt(10 ms / dt)` for other
    /// step sizes, so the drift per metre does not depend on the step).
    /// Level 1: 0.02. The encoders (integrators, wheel speeds) stay exact;
    /// the true pose drifts away from them, as on a real floor.
    pub wheel_slip_frac: f64,
    /// Pitch and roll sensor noise (deg). Level 1: 0.1.
    pub attitude_deg: f64,
    /// Pitch, roll and yaw rate sensor noise (deg/s). Level 1: 0.3.
    pub rate_degps: f64,
    /// Motor torque sensor noise (N m). Level 1: 0.01.
    pub torque_nm: f64,
    /// Rotational dead reckoning, systematic part 1 (unequal effective
    /// wheel diameters): standard deviation of the relative difference
    /// right minus left, drawn once per plant (one plant per episode, from
    /// the episode's seed). Driving straight, the true heading then turns
    /// away from the encoders' by `mismatch / track_width` rad per metre.
    /// Level 1: 0.005 (0.0093 rad/m on the RMP 200's 0.54 m track).
    /// Missing in a file: 0.
    #[serde(default)]
    pub wheel_mismatch_frac: f64,
    /// Rotational dead reckoning, systematic part 2 (effective track width
    /// differs from the nominal one the odometry uses: tyre scrub): the
    /// true rotation is the encoders' times `1 + e`, `e` normal with this
    /// deviation, drawn once per plant. Level 1: 0.04 (0.04 rad per rad
    /// turned). Missing in a file: 0.
    #[serde(default)]
    pub turn_scale_frac: f64,
    /// Rotational dead reckoning, random part: the true rotation takes a
    /// random walk whose deviation grows with the square root of the angle
    /// turned (rad per sqrt(rad) of encoder rotation). Level 1: 0.02.
    /// Missing in a file: 0.
    #[serde(default)]
    pub turn_walk_rad_per_sqrt_rad: f64,
}

impl NoiseConfig {
    /// No noise at all.
    pub const OFF: Self = Self {
        wheel_slip_frac: 0.0,
        attitude_deg: 0.0,
        rate_degps: 0.0,
        torque_nm: 0.0,
        wheel_mismatch_frac: 0.0,
        turn_scale_frac: 0.0,
        turn_walk_rad_per_sqrt_rad: 0.0,
    };

    /// The defaults scaled by `level` (0 = off, 1 = the documented
    /// defaults). A negative or non-finite level is treated as 0.
    pub fn level(level: f64) -> Self {
        let l = if level.is_finite() && level > 0.0 {
            level
        } else {
            0.0
        };
        Self {
            wheel_slip_frac: 0.02 * l,
            attitude_deg: 0.1 * l,
            rate_degps: 0.3 * l,
            torque_nm: 0.01 * l,
            wheel_mismatch_frac: 0.005 * l,
            turn_scale_frac: 0.04 * l,
            turn_walk_rad_per_sqrt_rad: 0.02 * l,
        }
    }

    /// Whether every deviation is zero.
    pub fn is_off(&self) -> bool {
        self.wheel_slip_frac == 0.0
            && self.attitude_deg == 0.0
            && self.rate_degps == 0.0
            && self.torque_nm == 0.0
            && self.wheel_mismatch_frac == 0.0
            && self.turn_scale_frac == 0.0
            && self.turn_walk_rad_per_sqrt_rad == 0.0
    }

    /// The same without the rotational dead-reckoning drift (wheel slip
    /// and sensor noise only).
    pub fn without_rotational_drift(self) -> Self {
        Self {
            wheel_mismatch_frac: 0.0,
            turn_scale_frac: 0.0,
            turn_walk_rad_per_sqrt_rad: 0.0,
            ..self
        }
    }

    /// The first field that is negative or not finite, if any.
    pub(crate) fn invalid_field(&self) -> Option<(&'static str, f64)> {
        [
            ("noise.wheel_slip_frac", self.wheel_slip_frac),
            ("noise.attitude_deg", self.attitude_deg),
            ("noise.rate_degps", self.rate_degps),
            ("noise.torque_nm", self.torque_nm),
            ("noise.wheel_mismatch_frac", self.wheel_mismatch_frac),
            ("noise.turn_scale_frac", self.turn_scale_frac),
            (
                "noise.turn_walk_rad_per_sqrt_rad",
                self.turn_walk_rad_per_sqrt_rad,
            ),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v >= 0.0))
    }
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self::level(1.0)
    }
}

/// A seeded Gaussian source on one ChaCha8 stream.
#[derive(Debug, Clone)]
pub(crate) struct Gaussian {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Gaussian {
    /// Stream `stream` of `seed`.
    pub(crate) fn new(seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self { rng, spare: None }
    }

    /// Uniform in (0, 1]: never 0, so the logarithm below is finite.
    fn open_unit(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// One standard normal sample (Box-Muller, the pair's second value kept).
    pub(crate) fn standard(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let r = (-2.0 * self.open_unit().ln()).sqrt();
        let phi = std::f64::consts::TAU * self.open_unit();
        self.spare = Some(r * phi.sin());
        r * phi.cos()
    }

    /// A normal sample with deviation `sigma`; no draw at all when it is 0,
    /// so a noise-free plant consumes no randomness.
    pub(crate) fn sample(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            0.0
        } else {
            sigma * self.standard()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_variance_and_is_seeded() {
        let mut g = Gaussian::new(7, 0);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| g.standard()).collect();
        let mean = xs.iter().sum::<f64>() / f64::from(n);
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / f64::from(n);
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
        let mut again = Gaussian::new(7, 0);
        assert!(xs.iter().take(100).all(|x| *x == again.standard()));
        let mut other_stream = Gaussian::new(7, 1);
        assert_ne!(xs[0], other_stream.standard());
    }

    #[test]
    fn level_scales_and_zero_is_off() {
        assert!(NoiseConfig::level(0.0).is_off());
        assert!(NoiseConfig::level(f64::NAN).is_off());
        assert!(NoiseConfig::level(-3.0).is_off());
        let two = NoiseConfig::level(2.0);
        assert_eq!(two.wheel_slip_frac, 0.04);
        assert!(two.invalid_field().is_none());
        let bad = NoiseConfig {
            torque_nm: -1.0,
            ..NoiseConfig::OFF
        };
        assert_eq!(bad.invalid_field(), Some(("noise.torque_nm", -1.0)));
    }
}
