//! Seeded draws for worlds and teachers: uniform and normal samples from a
//! ChaCha8 stream, and seed derivation by label.
//!
//! Every random choice of the world and the programmed teachers comes from
//! a [`SeededRng`] built from an explicit seed, so a study is a pure function
//! of its seeds.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};

/// A seeded stream of uniform and normal draws.
#[derive(Debug, Clone)]
pub struct SeededRng {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl SeededRng {
    /// Stream `stream` of `seed` (independent streams of one seed).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self { rng, spare: None }
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi) (lo when the range is empty).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        if hi > lo {
            lo + (hi - lo) * self.unit()
        } else {
            lo
        }
    }

    /// A uniform integer in `lo..=hi` (lo when the range is empty).
    pub fn int_inclusive(&mut self, lo: i64, hi: i64) -> i64 {
        if hi <= lo {
            return lo;
        }
        let span = (hi - lo) as u64 + 1;
        lo + (self.rng.next_u64() % span) as i64
    }

    /// A normal sample with deviation `sigma` (Box-Muller); no draw for 0.
    pub fn normal(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            return 0.0;
        }
        if let Some(z) = self.spare.take() {
            return sigma * z;
        }
        // (0, 1]: the logarithm stays finite.
        let u1 = ((self.rng.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64);
        let u2 = self.unit();
        let r = (-2.0 * u1.ln()).sqrt();
        let phi = std::f64::consts::TAU * u2;
        self.spare = Some(r * phi.sin());
        sigma * r * phi.cos()
    }
}

/// A seed for item `index` of the part `label` of a study whose seed is
/// `base` (SplitMix64 over an FNV-1a hash of the label): different labels
/// or indices give unrelated seeds, and nothing else goes in.
pub fn derive_seed(base: u64, label: &str, index: u64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in label.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    splitmix(splitmix(base ^ h) ^ index)
}

fn splitmix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_seeded_and_in_range() {
        let mut a = SeededRng::new(5, 2);
        let mut b = SeededRng::new(5, 2);
        for _ in 0..1000 {
            let x = a.uniform(-1.0, 2.0);
            assert_eq!(x, b.uniform(-1.0, 2.0));
            assert!((-1.0..2.0).contains(&x));
            let k = a.int_inclusive(-3, 3);
            assert_eq!(k, b.int_inclusive(-3, 3));
            assert!((-3..=3).contains(&k));
        }
        let mut other = SeededRng::new(5, 3);
        assert_ne!(SeededRng::new(5, 2).unit(), other.unit());
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| a.normal(2.0)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.06 && (var - 4.0).abs() < 0.2, "{mean} {var}");
    }

    #[test]
    fn derived_seeds_differ_by_label_and_index() {
        let s = derive_seed(1, "practice", 0);
        assert_eq!(s, derive_seed(1, "practice", 0));
        assert_ne!(s, derive_seed(1, "practice", 1));
        assert_ne!(s, derive_seed(1, "test", 0));
        assert_ne!(s, derive_seed(2, "practice", 0));
    }
}
