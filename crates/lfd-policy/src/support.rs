//! Dataset support (F3MRP, thesis 2.3.2.1; ALGORITHMS section 3).

use serde::{Deserialize, Serialize};

use crate::index::PointIndex;
use crate::scaling::sq_dist;
use crate::{Dataset, Error, KernelScales};

/// The display class of a query's support (thesis Figure 2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SupportClass {
    /// `l < mu + sigma`: well supported.
    Black,
    /// `mu + sigma <= l < mu + 3 sigma`.
    DarkBlue,
    /// `l >= mu + 3 sigma`: weakly supported.
    LightBlue,
}

/// Summary of the 1-NN distances between dataset points, in the scaled
/// observation space (Euclidean, not squared).
///
/// The thesis models them as Poisson with `lambda = mean`, so
/// `mu = lambda` and `sigma = sqrt(lambda)`; the thresholds below use that
/// model. The empirical standard deviation is reported beside it, since
/// `sqrt(lambda)` is only meaningful under the Poisson model. A dataset of
/// fewer than two points has no 1-NN distance: then `lambda = 0` and every
/// query with a positive distance is weakly supported.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportStats {
    /// Number of 1-NN distances summarized.
    pub points: usize,
    /// Mean 1-NN distance (`lambda = mu`).
    pub lambda: f64,
    /// Poisson standard deviation `sqrt(lambda)`.
    pub sigma: f64,
    /// Empirical (population) standard deviation of the 1-NN distances.
    pub empirical_std: f64,
    /// `mu + sigma`: below it, [`SupportClass::Black`].
    pub black_below: f64,
    /// `mu + 3 sigma`: from it on, [`SupportClass::LightBlue`].
    pub light_blue_from: f64,
    /// `mu + 5 sigma`: below it a prediction is strongly supported
    /// (FPS routing, thesis 6.1.3.2).
    pub strong_below: f64,
}

impl SupportStats {
    /// Statistics of these 1-NN distances.
    pub fn from_distances(distances: &[f64]) -> Self {
        let n = distances.len();
        let (lambda, empirical_std) = if n == 0 {
            (0.0, 0.0)
        } else {
            let mean = distances.iter().sum::<f64>() / n as f64;
            let var = distances
                .iter()
                .map(|d| (d - mean) * (d - mean))
                .sum::<f64>()
                / n as f64;
            (mean, var.sqrt())
        };
        let sigma = lambda.sqrt();
        Self {
            points: n,
            lambda,
            sigma,
            empirical_std,
            black_below: lambda + sigma,
            light_blue_from: lambda + 3.0 * sigma,
            strong_below: lambda + 5.0 * sigma,
        }
    }

    /// Display class of a query with 1-NN distance `distance`.
    pub fn classify(&self, distance: f64) -> SupportClass {
        if distance < self.black_below {
            SupportClass::Black
        } else if distance < self.light_blue_from {
            SupportClass::DarkBlue
        } else {
            SupportClass::LightBlue
        }
    }

    /// Whether a prediction at 1-NN distance `distance` is strongly supported.
    pub fn is_strongly_supported(&self, distance: f64) -> bool {
        distance < self.strong_below
    }

    /// Checks that every value is finite and non-negative (bundle input).
    pub fn validate(&self) -> Result<(), Error> {
        for (name, v) in [
            ("support.lambda", self.lambda),
            ("support.sigma", self.sigma),
            ("support.empirical_std", self.empirical_std),
            ("support.black_below", self.black_below),
            ("support.light_blue_from", self.light_blue_from),
            ("support.strong_below", self.strong_below),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite and >= 0",
                });
            }
        }
        Ok(())
    }
}

/// Per-point 1-NN distances and their summary.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportReport {
    /// For point `i`, the distance to its nearest other point.
    pub nn_distances: Vec<f64>,
    /// Their summary.
    pub stats: SupportStats,
}

impl SupportReport {
    /// Computes support with a KD-tree (one 2-NN query per point).
    pub fn compute(dataset: &Dataset, scales: &KernelScales) -> Result<Self, Error> {
        let index = PointIndex::new(dataset.clone(), scales.clone())?;
        Ok(Self::from_index(&index))
    }

    pub(crate) fn from_index(index: &PointIndex) -> Self {
        let n = index.len();
        let mut nn_distances = Vec::with_capacity(n);
        if n >= 2 {
            let mut found = Vec::with_capacity(2);
            let mut scratch = Vec::with_capacity(2);
            for i in 0..n {
                let u = index.point(i);
                index.nearest_n(u, 2, &mut found, &mut scratch);
                // Of the two nearest, the first that is not `i` (a duplicate
                // of `i` may come first; either way its distance is right).
                let d = found.iter().find(|(j, _)| *j != i).map_or(0.0, |(_, d)| *d);
                nn_distances.push(d.sqrt());
            }
        }
        let stats = SupportStats::from_distances(&nn_distances);
        Self {
            nn_distances,
            stats,
        }
    }

    /// The same by brute force, O(n^2): the reference for tests and benches.
    pub fn compute_naive(dataset: &Dataset, scales: &KernelScales) -> Result<Self, Error> {
        let dim = dataset.obs_dim();
        let scaled = scales.scale_all(dataset.observations());
        let n = dataset.len();
        let mut nn_distances = Vec::with_capacity(n);
        if n >= 2 {
            for i in 0..n {
                let u = &scaled[i * dim..(i + 1) * dim];
                let mut best = f64::INFINITY;
                for j in 0..n {
                    if j != i {
                        best = best.min(sq_dist(u, &scaled[j * dim..(j + 1) * dim]));
                    }
                }
                nn_distances.push(best.sqrt());
            }
        }
        let stats = SupportStats::from_distances(&nn_distances);
        Ok(Self {
            nn_distances,
            stats,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_thresholds_and_classes() {
        let s = SupportStats::from_distances(&[0.04, 0.04, 0.16, 0.16]);
        assert!((s.lambda - 0.1).abs() < 1e-15);
        assert!((s.sigma - 0.1f64.sqrt()).abs() < 1e-15);
        assert!((s.empirical_std - 0.06).abs() < 1e-12);
        assert_eq!(s.classify(0.1), SupportClass::Black);
        assert_eq!(s.classify(s.black_below), SupportClass::DarkBlue);
        assert_eq!(s.classify(s.light_blue_from), SupportClass::LightBlue);
        assert!(s.is_strongly_supported(s.strong_below - 1e-9));
        assert!(!s.is_strongly_supported(s.strong_below));
        let empty = SupportStats::from_distances(&[]);
        assert_eq!(empty.lambda, 0.0);
        assert!(!empty.is_strongly_supported(1e-9));
    }
}
