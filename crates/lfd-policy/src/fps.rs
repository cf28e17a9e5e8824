//! Feedback for Policy Scaffolding: primitive selection and feedback
//! routing (thesis 6.1.3; ALGORITHMS section 8).

use serde::{Deserialize, Serialize};

use crate::index::PointIndex;
use crate::lwr::check_bandwidth;
use crate::support::SupportStats;
use crate::{Dataset, Error, KernelScales};

/// Number of largest kernel values summed per dataset (thesis: k = 5).
pub const FPS_K: usize = 5;

/// Selection by summed kernel values: for each sub-policy's dataset, the sum
/// of the `k` largest `exp(-|u_i - u|^2 / h^2)` (its `k` nearest points);
/// the largest sum wins, ties to the lowest index. An empty dataset scores 0
/// and is never chosen while another has points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FpsSelector {
    /// Selection bandwidth `h` (tuned by [`tune_fps_bandwidth`]).
    pub bandwidth: f64,
    /// `k`, the number of kernel values summed.
    pub k: usize,
}

impl FpsSelector {
    /// A selector with `k` = [`FPS_K`].
    pub fn new(bandwidth: f64) -> Result<Self, Error> {
        check_bandwidth(bandwidth)?;
        Ok(Self {
            bandwidth,
            k: FPS_K,
        })
    }

    /// Checks the parameters (bundle input).
    pub fn validate(&self) -> Result<(), Error> {
        check_bandwidth(self.bandwidth)?;
        if self.k == 0 {
            return Err(Error::InvalidParameter {
                name: "fps.k",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }

    /// Chosen index and the chosen dataset's nearest point `(index,
    /// squared distance)` for scaled query `u`. Scores (see `choose`) are
    /// relative: all are multiplied by `exp(d_min^2 / h^2)`, with `d_min`
    /// the distance to the nearest point of any dataset, so they never
    /// underflow together.
    pub(crate) fn select(
        &self,
        indices: &[&PointIndex],
        u: &[f64],
    ) -> Result<(usize, Option<(usize, f64)>), Error> {
        let mut nearest: Vec<Vec<(usize, f64)>> = Vec::with_capacity(indices.len());
        let mut scratch = Vec::with_capacity(self.k);
        for index in indices {
            let mut found = Vec::with_capacity(self.k);
            index.nearest_n(u, self.k, &mut found, &mut scratch);
            nearest.push(found);
        }
        let sq: Vec<Vec<f64>> = nearest
            .iter()
            .map(|f| f.iter().map(|(_, d)| *d).collect())
            .collect();
        let (best, _) = choose(&sq, self.bandwidth).ok_or_else(|| Error::EmptyDataset {
            what: "FPS selection (every sub-policy dataset is empty)".into(),
        })?;
        Ok((best, nearest[best].first().copied()))
    }
}

/// Picks the dataset with the largest shifted kernel sum; `None` if every
/// list is empty.
pub(crate) fn choose(sq_distances: &[Vec<f64>], bandwidth: f64) -> Option<(usize, Vec<f64>)> {
    let d_min = sq_distances
        .iter()
        .flatten()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if !d_min.is_finite() {
        return None;
    }
    let inv_h2 = 1.0 / (bandwidth * bandwidth);
    let scores: Vec<f64> = sq_distances
        .iter()
        .map(|ds| ds.iter().map(|d| (-(d - d_min) * inv_h2).exp()).sum())
        .collect();
    let mut best = 0;
    for (j, s) in scores.iter().enumerate() {
        if *s > scores[best] {
            best = j;
        }
    }
    Some((best, scores))
}

/// What a sub-policy is for, which decides where feedback on its
/// predictions goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SubPolicyRole {
    /// The only sub-policy of a plain policy.
    Single,
    /// An FPS primitive, with the index of its feedback sub-policy (phase 2).
    Primitive {
        /// Index of the feedback sub-policy, if phase 2 has begun.
        feedback: Option<usize>,
    },
    /// An FPS feedback sub-policy of the primitive at this index.
    Feedback {
        /// Index of the primitive.
        primitive: usize,
    },
    /// A DWL data source.
    Source,
}

/// FPS dataset selection for a feedback point (thesis 6.1.3.2): a point
/// predicted by a primitive goes to that primitive if the prediction was
/// strongly supported by it (`support_distance < mu + 5 sigma`), else to
/// its feedback sub-policy; a point predicted by any other sub-policy goes
/// back to the one that predicted it.
pub fn fps_route(
    roles: &[SubPolicyRole],
    supports: &[SupportStats],
    predicted_by: usize,
    support_distance: f64,
) -> Result<usize, Error> {
    let count = roles.len();
    let role = roles.get(predicted_by).ok_or(Error::UnknownSubPolicy {
        index: predicted_by,
        count,
    })?;
    let support = supports.get(predicted_by).ok_or(Error::UnknownSubPolicy {
        index: predicted_by,
        count: supports.len(),
    })?;
    match role {
        SubPolicyRole::Primitive { feedback: Some(f) }
            if !support.is_strongly_supported(support_distance) =>
        {
            if *f < count {
                Ok(*f)
            } else {
                Err(Error::UnknownSubPolicy { index: *f, count })
            }
        }
        _ => Ok(predicted_by),
    }
}

/// The outcome of tuning the selection bandwidth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FpsTuning {
    /// `(bandwidth, misclassification rate)` for every candidate, in order.
    pub candidates: Vec<(f64, f64)>,
    /// The bandwidth with the lowest rate (the larger one on a tie).
    pub best_bandwidth: f64,
    /// Its rate.
    pub best_error_rate: f64,
}

/// Deterministic fold of a point: a hash of its id, so folds do not depend
/// on the order datasets list their points.
fn fold_of(id: u64, folds: usize) -> usize {
    let mut x = id.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^= x >> 31;
    (x % folds as u64) as usize
}

/// Tunes the selection bandwidth by `folds`-fold cross-validation on the
/// classification error of "which dataset does this point belong to"
/// (thesis 6.1.3.1 uses 10 folds). Labels are the datasets' positions.
pub fn tune_fps_bandwidth(
    datasets: &[&Dataset],
    scales: &KernelScales,
    candidates: &[f64],
    folds: usize,
) -> Result<FpsTuning, Error> {
    candidates.iter().try_for_each(|h| check_bandwidth(*h))?;
    if candidates.is_empty() {
        return Err(Error::InvalidParameter {
            name: "candidates",
            value: 0.0,
            reason: "at least one bandwidth is needed",
        });
    }
    if folds < 2 {
        return Err(Error::InvalidParameter {
            name: "folds",
            value: folds as f64,
            reason: "must be at least 2",
        });
    }
    let total: usize = datasets.iter().map(|d| d.len()).sum();
    if total < folds {
        return Err(Error::TooFewPoints {
            what: "FPS cross-validation",
            needed: folds,
            found: total,
        });
    }
    let mut errors = vec![0usize; candidates.len()];
    let mut tested = 0usize;
    let mut found = Vec::with_capacity(FPS_K);
    let mut scratch = Vec::with_capacity(FPS_K);
    for fold in 0..folds {
        let train: Vec<PointIndex> = datasets
            .iter()
            .map(|d| PointIndex::new(d.filter(|m| fold_of(m.id, folds) != fold), scales.clone()))
            .collect::<Result<_, _>>()?;
        let mut u = vec![0.0; scales.dim()];
        for (label, d) in datasets.iter().enumerate() {
            for i in 0..d.len() {
                if fold_of(d.meta(i).id, folds) != fold {
                    continue;
                }
                scales.scale_into(d.observation(i), &mut u);
                let sq: Vec<Vec<f64>> = train
                    .iter()
                    .map(|t| {
                        t.nearest_n(&u, FPS_K, &mut found, &mut scratch);
                        found.iter().map(|(_, d)| *d).collect()
                    })
                    .collect();
                tested += 1;
                for (c, h) in candidates.iter().enumerate() {
                    if choose(&sq, *h).map(|(j, _)| j) != Some(label) {
                        errors[c] += 1;
                    }
                }
            }
        }
    }
    let rates: Vec<(f64, f64)> = candidates
        .iter()
        .zip(&errors)
        .map(|(h, e)| (*h, *e as f64 / tested.max(1) as f64))
        .collect();
    let mut best = rates[0];
    for r in &rates[1..] {
        if r.1 < best.1 || (r.1 == best.1 && r.0 > best.0) {
            best = *r;
        }
    }
    Ok(FpsTuning {
        candidates: rates,
        best_bandwidth: best.0,
        best_error_rate: best.1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choose_sums_the_kernel_values_and_skips_empty_sets() {
        // Dataset 0: one very close point; dataset 1: five moderately close.
        let sq = vec![vec![0.0, 1.0, 1.0, 1.0, 1.0], vec![0.01; 5], vec![]];
        let (j, scores) = choose(&sq, 0.5).expect("non-empty");
        assert_eq!(j, 1, "{scores:?}");
        assert_eq!(scores[2], 0.0);
        assert!(choose(&[vec![], vec![]], 0.5).is_none());
        // Far from everything: no underflow, still a choice.
        let (j, _) = choose(&[vec![1e6], vec![1e6 + 1.0]], 1e-3).expect("non-empty");
        assert_eq!(j, 0);
    }

    #[test]
    fn routing_follows_support() {
        let roles = [
            SubPolicyRole::Primitive { feedback: Some(1) },
            SubPolicyRole::Feedback { primitive: 0 },
        ];
        let s = SupportStats::from_distances(&[0.01, 0.01]);
        let supports = [s, s];
        assert_eq!(fps_route(&roles, &supports, 0, 0.0).ok(), Some(0));
        assert_eq!(
            fps_route(&roles, &supports, 0, s.strong_below).ok(),
            Some(1)
        );
        assert_eq!(fps_route(&roles, &supports, 1, 10.0).ok(), Some(1));
        assert!(matches!(
            fps_route(&roles, &supports, 2, 0.0),
            Err(Error::UnknownSubPolicy { index: 2, .. })
        ));
    }
}
