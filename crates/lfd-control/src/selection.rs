//! The seeded draw stream of DWL source selection, and the predictor that
//! runs a bundle's policy of any kind ([`PolicyPredictor`]).
//!
//! The stream is SplitMix64 (Steele, Lea and Flood, "Fast splittable
//! pseudorandom number generators", 2014): the state advances by the golden
//! ratio increment `0x9E37_79B9_7F4A_7C15` and each output is the state
//! mixed by two xor-shift-multiply rounds and a final xor-shift. A draw is
//! the output's top 53 bits divided by 2^53, so every draw is one of the
//! 2^53 evenly spaced values in [0, 1) and none is 1. The stream is a pure
//! function of its seed: the runtime logs the seed (`selection_seed` in
//! `lfd.run`) and each step's draw (`selection_draw` in `/policy/step`), and
//! a replay that starts the stream from the logged seed draws the same
//! values in the same order.

use std::borrow::Borrow;

use lfd_policy::{Policy, PolicyKind, PolicySummary, Prediction, SupportClass};

use crate::core::Predictor;

/// SplitMix64's state increment (2^64 divided by the golden ratio, odd).
const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// 2^-53: one unit of a 53-bit draw.
const DRAW_UNIT: f64 = 1.0 / (1u64 << 53) as f64;

/// The deterministic stream of uniform draws in [0, 1) that DWL source
/// selection samples with (see the module documentation).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SelectionStream {
    state: u64,
}

impl SelectionStream {
    /// The stream of `seed`.
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64-bit output of SplitMix64.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        mix64(self.state)
    }

    /// The next draw: the next output's top 53 bits over 2^53, in [0, 1).
    pub fn next_draw(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * DRAW_UNIT
    }
}

/// SplitMix64's output function: a bijection on u64 that spreads every
/// input bit over the output.
const fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A selection seed derived from a time (ns): the time mixed by SplitMix64's
/// output function, so that runs started a nanosecond apart get unrelated
/// streams. What `lfd-run` uses when no seed is given (it logs the result).
pub const fn seed_from_time_ns(time_ns: u64) -> u64 {
    mix64(time_ns.wrapping_add(GOLDEN_GAMMA))
}

/// The bundle's policy as the core's [`Predictor`], for every kind: a DWL
/// policy samples its source with one draw of its [`SelectionStream`] per
/// predicting step ([`Policy::predict_sampled`]); the other kinds predict
/// with [`Policy::predict`] and draw nothing. It reports the predicting
/// sub-policy's name and support class, the step's draw, the policy's
/// summary and the seed, which the step records and the run metadata hold.
///
/// `P` is the policy owned or borrowed (`&Policy`: several cores in turn,
/// one policy, as benchmarks and replays of many episodes do).
#[derive(Debug)]
pub struct PolicyPredictor<P: Borrow<Policy> = Policy> {
    policy: P,
    selection_seed: u64,
    /// Present exactly for DWL policies.
    stream: Option<SelectionStream>,
    last_draw: Option<f64>,
}

impl<P: Borrow<Policy>> PolicyPredictor<P> {
    /// `policy` with its draw stream started from `selection_seed` (used
    /// only by a DWL policy; every run logs it all the same).
    pub fn new(policy: P, selection_seed: u64) -> Self {
        let stream = (policy.borrow().kind() == PolicyKind::Dwl)
            .then(|| SelectionStream::new(selection_seed));
        Self {
            policy,
            selection_seed,
            stream,
            last_draw: None,
        }
    }

    /// The policy.
    pub fn policy(&self) -> &Policy {
        self.policy.borrow()
    }

    /// The seed the draw stream started from.
    pub fn seed(&self) -> u64 {
        self.selection_seed
    }

    /// The policy back.
    pub fn into_policy(self) -> P {
        self.policy
    }
}

impl<P: Borrow<Policy>> Predictor for PolicyPredictor<P> {
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        let policy = self.policy.borrow();
        match self.stream.as_mut() {
            Some(stream) => {
                // The draw is taken whether or not the prediction succeeds:
                // one draw per predicting step, as a replay counts them.
                let draw = stream.next_draw();
                self.last_draw = Some(draw);
                policy.predict_sampled(z, draw)
            }
            None => {
                self.last_draw = None;
                policy.predict(z)
            }
        }
    }

    fn sub_policy_name(&self, index: usize) -> Option<&str> {
        self.policy().sub_policies().get(index).map(|s| s.name())
    }

    fn support_class(&self, index: usize, support_distance: f64) -> Option<SupportClass> {
        self.policy()
            .sub_policies()
            .get(index)
            .map(|s| s.support().classify(support_distance))
    }

    fn selection_draw(&self) -> Option<f64> {
        self.last_draw
    }

    fn policy_summary(&self) -> Option<PolicySummary> {
        Some(self.policy().summary())
    }

    fn selection_seed(&self) -> Option<u64> {
        Some(self.selection_seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_published_sequence() {
        // The reference outputs of SplitMix64 from seed 0.
        let mut s = SelectionStream::new(0);
        assert_eq!(s.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(s.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(s.next_u64(), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn draws_are_53_bit_values_in_the_unit_interval() {
        let mut a = SelectionStream::new(42);
        let mut b = SelectionStream::new(42);
        for _ in 0..10_000 {
            let d = a.next_draw();
            assert!((0.0..1.0).contains(&d), "{d}");
            // Exactly a multiple of 2^-53.
            let units = d * (1u64 << 53) as f64;
            assert_eq!(units, units.trunc());
            assert_eq!(d.to_bits(), b.next_draw().to_bits());
        }
        // The top of the range maps below 1.
        assert!(((u64::MAX >> 11) as f64 * DRAW_UNIT) < 1.0);
    }

    #[test]
    fn draws_are_roughly_uniform_and_seeds_differ() {
        let mut s = SelectionStream::new(7);
        let mut bins = [0u32; 10];
        for _ in 0..100_000 {
            bins[(s.next_draw() * 10.0) as usize] += 1;
        }
        for b in bins {
            assert!((9_500..10_500).contains(&b), "{bins:?}");
        }
        let first = |seed| SelectionStream::new(seed).next_draw();
        assert_ne!(first(1).to_bits(), first(2).to_bits());
        assert_ne!(seed_from_time_ns(1), seed_from_time_ns(2));
    }
}
