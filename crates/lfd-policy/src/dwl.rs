//! Demonstration Weight Learning: source selection and weight update
//! (thesis 7.1.2; ALGORITHMS section 9), in log space.
//!
//! Selection: `P_i = w_i exp(-l_i^2 / h^2) / sum_j (...)`, with `l_i` the
//! scaled distance from the query to source `i`'s nearest point and `h` the
//! selection bandwidth (the thesis's Eq. 7.6 multiplies by the raw distance,
//! which would favour far sources; ALGORITHMS section 9 adopts the kernel of
//! 7.1.2.1, and so does this crate). Computed as a softmax of
//! `ln w_i - l_i^2 / h^2`, so neither large weights nor far queries overflow
//! or underflow to NaN.
//!
//! Update after an execution with reward `r`: source `i`, selected on `n_i`
//! of the `n` steps, receives `r_i = r n_i / n`, scaled by the inverse of its
//! mean selection probability over the steps where it was selected (floored
//! at [`DwlParams::probability_floor`]), and `ln w_i += r_i / P_i` (Exp3).
//! Log weights are then shifted so the largest is 0 and floored at
//! [`DwlParams::log_weight_min`]: selection depends only on differences, and
//! no number can overflow however many updates are applied.

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::lwr::check_bandwidth;

/// DWL parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DwlParams {
    /// Selection bandwidth `h`, scaled units.
    pub selection_bandwidth: f64,
    /// Floor on the mean selection probability used to scale a reward
    /// (project choice 1e-3: bounds one update to 1000 |r|).
    pub probability_floor: f64,
    /// Rate of the running means in the reward baseline (thesis: 0.1).
    pub baseline_rate: f64,
    /// Lowest log weight relative to the best source (project choice -700:
    /// about the smallest ratio an f64 exponential resolves).
    pub log_weight_min: f64,
}

impl DwlParams {
    /// Defaults with this selection bandwidth.
    pub fn new(selection_bandwidth: f64) -> Self {
        Self {
            selection_bandwidth,
            probability_floor: 1e-3,
            baseline_rate: 0.1,
            log_weight_min: -700.0,
        }
    }

    fn validate(&self) -> Result<(), Error> {
        check_bandwidth(self.selection_bandwidth)?;
        if !(self.probability_floor > 0.0 && self.probability_floor <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "probability_floor",
                value: self.probability_floor,
                reason: "must be in (0, 1]",
            });
        }
        if !(self.baseline_rate > 0.0 && self.baseline_rate <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "baseline_rate",
                value: self.baseline_rate,
                reason: "must be in (0, 1]",
            });
        }
        if !(self.log_weight_min.is_finite() && self.log_weight_min < 0.0) {
            return Err(Error::InvalidParameter {
                name: "log_weight_min",
                value: self.log_weight_min,
                reason: "must be finite and negative",
            });
        }
        Ok(())
    }
}

/// Discounted running means the reward is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardBaseline {
    /// Running mean of the fraction of the task completed.
    pub mean_completion: f64,
    /// Running mean of the mean linear speed, m/s.
    pub mean_speed_mps: f64,
}

/// One executed step, as the weight update needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DwlStep {
    /// The source selected.
    pub source: usize,
    /// Its selection probability at that step.
    pub probability: f64,
}

/// What one update did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DwlUpdate {
    /// `r = (completion - mean) + (speed - mean)`, against the means before
    /// this update.
    pub reward: f64,
    /// Per source: the scaled reward `r_i / P_i` added to its log weight
    /// (0 for sources not selected).
    pub scaled_rewards: Vec<f64>,
}

/// Source weights and their selection rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DwlSelector {
    /// `ln w_i` per source (initially 0, i.e. `w = 1`).
    pub log_weights: Vec<f64>,
    /// Parameters.
    pub params: DwlParams,
    /// Reward baseline.
    pub baseline: RewardBaseline,
}

impl DwlSelector {
    /// Equal weights for `sources` sources.
    pub fn new(sources: usize, params: DwlParams) -> Result<Self, Error> {
        params.validate()?;
        Ok(Self {
            log_weights: vec![0.0; sources],
            params,
            baseline: RewardBaseline::default(),
        })
    }

    /// Checks parameters and weights (bundle input).
    pub fn validate(&self) -> Result<(), Error> {
        self.params.validate()?;
        if let Some(w) = self.log_weights.iter().find(|w| !w.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "log_weights",
                value: *w,
                reason: "must be finite",
            });
        }
        for v in [self.baseline.mean_completion, self.baseline.mean_speed_mps] {
            if !v.is_finite() {
                return Err(Error::InvalidParameter {
                    name: "baseline",
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        Ok(())
    }

    /// Selection probabilities from each source's squared scaled 1-NN
    /// distance (`None` for a source with no point). They sum to 1 up to
    /// rounding; a source with no point has probability 0.
    pub fn probabilities(&self, nn_sq_distances: &[Option<f64>]) -> Result<Vec<f64>, Error> {
        if nn_sq_distances.len() != self.log_weights.len() {
            return Err(Error::DimensionMismatch {
                what: "DWL source distances",
                expected: self.log_weights.len(),
                found: nn_sq_distances.len(),
            });
        }
        let inv_h2 = 1.0 / (self.params.selection_bandwidth * self.params.selection_bandwidth);
        let logits: Vec<Option<f64>> = nn_sq_distances
            .iter()
            .zip(&self.log_weights)
            .map(|(d, w)| d.filter(|d| d.is_finite()).map(|d| w - d * inv_h2))
            .collect();
        let max = logits
            .iter()
            .flatten()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            return Err(Error::EmptyDataset {
                what: "DWL selection (every source is empty)".into(),
            });
        }
        let exps: Vec<f64> = logits
            .iter()
            .map(|l| l.map_or(0.0, |l| (l - max).exp()))
            .collect();
        let total: f64 = exps.iter().sum();
        Ok(exps.iter().map(|e| e / total).collect())
    }

    /// The source a uniform draw in [0, 1) selects (inverse CDF); draws
    /// outside [0, 1) are clamped into it.
    pub fn sample(probabilities: &[f64], draw: f64) -> usize {
        let draw = if draw.is_nan() {
            0.0
        } else {
            draw.clamp(0.0, 1.0)
        };
        let mut cumulative = 0.0;
        let mut last_possible = 0;
        for (i, p) in probabilities.iter().enumerate() {
            if *p > 0.0 {
                last_possible = i;
                cumulative += p;
                if draw < cumulative {
                    return i;
                }
            }
        }
        last_possible
    }

    /// The most probable source (ties to the lowest index).
    pub fn most_probable(probabilities: &[f64]) -> usize {
        let mut best = 0;
        for (i, p) in probabilities.iter().enumerate() {
            if *p > probabilities[best] {
                best = i;
            }
        }
        best
    }

    /// Updates weights and baseline after one execution. `completion` is
    /// the fraction of the task completed, `mean_speed_mps` the execution's
    /// mean linear speed. Bad input (unknown source, probability outside
    /// (0, 1], non-finite values) changes nothing.
    pub fn update(
        &mut self,
        steps: &[DwlStep],
        completion: f64,
        mean_speed_mps: f64,
    ) -> Result<DwlUpdate, Error> {
        for (name, v) in [
            ("completion", completion),
            ("mean_speed_mps", mean_speed_mps),
        ] {
            if !v.is_finite() {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        let sources = self.log_weights.len();
        let mut counts = vec![0usize; sources];
        let mut prob_sums = vec![0.0; sources];
        for step in steps {
            if step.source >= sources {
                return Err(Error::UnknownSubPolicy {
                    index: step.source,
                    count: sources,
                });
            }
            if !(step.probability > 0.0 && step.probability <= 1.0) {
                return Err(Error::InvalidParameter {
                    name: "probability",
                    value: step.probability,
                    reason: "must be in (0, 1]",
                });
            }
            counts[step.source] += 1;
            prob_sums[step.source] += step.probability;
        }
        let b = &mut self.baseline;
        let reward = (completion - b.mean_completion) + (mean_speed_mps - b.mean_speed_mps);
        let rate = self.params.baseline_rate;
        b.mean_completion += rate * (completion - b.mean_completion);
        b.mean_speed_mps += rate * (mean_speed_mps - b.mean_speed_mps);
        let n = steps.len();
        let mut scaled_rewards = vec![0.0; sources];
        if n > 0 {
            for i in 0..sources {
                if counts[i] == 0 {
                    continue;
                }
                let share = reward * counts[i] as f64 / n as f64;
                let mean_p = (prob_sums[i] / counts[i] as f64).max(self.params.probability_floor);
                scaled_rewards[i] = share / mean_p;
                self.log_weights[i] += scaled_rewards[i];
            }
            let max = self
                .log_weights
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            for w in &mut self.log_weights {
                *w = (*w - max).max(self.params.log_weight_min);
            }
        }
        Ok(DwlUpdate {
            reward,
            scaled_rewards,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probabilities_follow_weight_and_distance() {
        let s = DwlSelector::new(3, DwlParams::new(0.5)).expect("valid");
        let p = s
            .probabilities(&[Some(0.0), Some(0.25), None])
            .expect("some source");
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!(p[0] > p[1] && p[2] == 0.0);
        assert!((p[1] / p[0] - (-1.0f64).exp()).abs() < 1e-12);
        assert!(s.probabilities(&[None, None, None]).is_err());
        assert_eq!(DwlSelector::sample(&p, 0.0), 0);
        assert_eq!(DwlSelector::sample(&p, 0.99999), 1);
        assert_eq!(DwlSelector::sample(&p, 7.0), 1);
    }

    #[test]
    fn update_rewards_contributors_by_share_over_probability() {
        let mut s = DwlSelector::new(2, DwlParams::new(0.5)).expect("valid");
        let steps = [
            DwlStep {
                source: 0,
                probability: 0.5,
            },
            DwlStep {
                source: 0,
                probability: 0.5,
            },
            DwlStep {
                source: 1,
                probability: 0.25,
            },
        ];
        let u = s.update(&steps, 1.0, 0.5).expect("valid");
        assert!((u.reward - 1.5).abs() < 1e-15);
        assert!((u.scaled_rewards[0] - 1.5 * 2.0 / 3.0 / 0.5).abs() < 1e-12);
        assert!((u.scaled_rewards[1] - 1.5 / 3.0 / 0.25).abs() < 1e-12);
        // Shifted so the best is 0.
        assert_eq!(s.log_weights[0], 0.0);
        assert!((s.log_weights[1] - (2.0 - 2.0)).abs() < 1e-12);
        assert!((s.baseline.mean_completion - 0.1).abs() < 1e-15);
        let before = s.clone();
        assert!(
            s.update(
                &[DwlStep {
                    source: 5,
                    probability: 0.5
                }],
                1.0,
                0.5
            )
            .is_err()
        );
        assert_eq!(s, before);
    }
}
