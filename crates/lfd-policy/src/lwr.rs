//! Locally weighted regression (thesis 2.1.1.3; ALGORITHMS section 2).
//!
//! `a(z) = sum_i w_i a_i / sum_i w_i`, `w_i = exp(-|u_i - u|^2 / h^2)`, with
//! `u` the scaled observation (see [`KernelScales`]) and `h` the bandwidth.
//!
//! # Truncation and its bound
//!
//! Weights are computed relative to the nearest point: with `d_1^2` its
//! squared distance, `w_i = exp(-(d_i^2 - d_1^2) / h^2)`. This is the same
//! normalized average (the common factor cancels) but the nearest point
//! always has weight 1, so the sum never underflows and no query, however far
//! from the data, yields NaN: far from the data the prediction tends to the
//! nearest point's action, which is the fallback the method asks for.
//!
//! Only points with `d_i^2 <= d_1^2 + T h^2` are visited (one KD-tree radius
//! query), `T = ln(n) + ln(1/epsilon)`. Each of the at most `n` points left out
//! has relative weight below `exp(-T) = epsilon / n`, and the visited weights
//! sum to at least 1, so for every action dimension `j`
//!
//! `|a_truncated_j - a_exact_j| <= n exp(-T) range_j = epsilon range_j`,
//!
//! with `range_j` the spread of that action dimension in the data. The
//! default `epsilon` is [`DEFAULT_TRUNCATION_TOLERANCE`] = 1e-9 of the action
//! range; the benches measure the deviation against brute force.

use serde::{Deserialize, Serialize};

use crate::index::PointIndex;
use crate::policy::Prediction;
use crate::scaling::sq_dist;
use crate::support::{SupportReport, SupportStats};
use crate::{Dataset, Error, KernelScales, check_action, check_query};

/// Default truncation tolerance `epsilon`, as a fraction of the action range.
pub const DEFAULT_TRUNCATION_TOLERANCE: f64 = 1e-9;

/// The truncation exponent `T = ln(n) + ln(1/epsilon)`.
pub(crate) fn truncation_exponent(points: usize, tolerance: f64) -> f64 {
    (points.max(1) as f64).ln() + (1.0 / tolerance).ln()
}

pub(crate) fn check_bandwidth(bandwidth: f64) -> Result<(), Error> {
    if bandwidth.is_finite() && bandwidth > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "bandwidth",
            value: bandwidth,
            reason: "must be finite and positive",
        })
    }
}

pub(crate) fn check_tolerance(tolerance: f64) -> Result<(), Error> {
    if tolerance.is_finite() && tolerance > 0.0 && tolerance < 1.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "truncation_tolerance",
            value: tolerance,
            reason: "must be in (0, 1)",
        })
    }
}

/// Parameters of a fitted LWR policy, as a bundle records them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LwrParams {
    pub(crate) bandwidth: f64,
    pub(crate) truncation_tolerance: f64,
}

/// An LWR policy: a dataset, its KD-tree, a bandwidth.
#[derive(Debug)]
pub struct LwrPolicy {
    index: PointIndex,
    bandwidth: f64,
    tolerance: f64,
    exponent: f64,
    support: SupportStats,
}

impl LwrPolicy {
    /// Fits on `dataset` with kernel scales from its own observations.
    pub fn fit(dataset: Dataset, bandwidth: f64) -> Result<Self, Error> {
        let scales = KernelScales::from_datasets(&[&dataset])?;
        Self::fit_with_scales(dataset, scales, bandwidth)
    }

    /// Fits with given scales (shared by the sub-policies of one policy)
    /// and the default truncation tolerance.
    pub fn fit_with_scales(
        dataset: Dataset,
        scales: KernelScales,
        bandwidth: f64,
    ) -> Result<Self, Error> {
        Self::fit_with_tolerance(dataset, scales, bandwidth, DEFAULT_TRUNCATION_TOLERANCE)
    }

    /// Fits with given scales and truncation tolerance. An empty dataset is
    /// allowed here (an FPS feedback dataset starts empty) but cannot
    /// predict.
    pub fn fit_with_tolerance(
        dataset: Dataset,
        scales: KernelScales,
        bandwidth: f64,
        tolerance: f64,
    ) -> Result<Self, Error> {
        check_bandwidth(bandwidth)?;
        check_tolerance(tolerance)?;
        let index = PointIndex::new(dataset, scales)?;
        let support = SupportReport::from_index(&index).stats;
        Ok(Self::from_index(index, bandwidth, tolerance, support))
    }

    pub(crate) fn from_index(
        index: PointIndex,
        bandwidth: f64,
        tolerance: f64,
        support: SupportStats,
    ) -> Self {
        let exponent = truncation_exponent(index.len(), tolerance);
        Self {
            index,
            bandwidth,
            tolerance,
            exponent,
            support,
        }
    }

    pub(crate) fn index(&self) -> &PointIndex {
        &self.index
    }

    /// The dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.index.dataset
    }

    /// The kernel scales.
    pub fn scales(&self) -> &KernelScales {
        &self.index.scales
    }

    /// Bandwidth `h`, in scaled units.
    pub fn bandwidth(&self) -> f64 {
        self.bandwidth
    }

    /// Truncation tolerance `epsilon` (fraction of the action range).
    pub fn truncation_tolerance(&self) -> f64 {
        self.tolerance
    }

    /// Support statistics of the dataset.
    pub fn support(&self) -> &SupportStats {
        &self.support
    }

    /// Predicts the action at observation `z`, visiting only the points
    /// within the truncation radius (see the module documentation).
    pub fn predict(&self, z: &[f64]) -> Result<Prediction, Error> {
        let dim = self.index.dim();
        check_query(z, dim)?;
        let ubuf = self.index.scale_query(z);
        let u = &ubuf[..dim];
        let nearest = self.index.nearest(u).ok_or_else(|| Error::EmptyDataset {
            what: "LWR prediction".into(),
        })?;
        self.predict_scaled(u, nearest)
    }

    /// [`LwrPolicy::predict`] at the scaled, checked query `u` whose nearest
    /// point `(index, squared distance)` is already known (a composite
    /// policy's selection found it): one tree query instead of two.
    pub(crate) fn predict_scaled(
        &self,
        u: &[f64],
        (nearest, d1): (usize, f64),
    ) -> Result<Prediction, Error> {
        let h2 = self.bandwidth * self.bandwidth;
        let inv_h2 = 1.0 / h2;
        let ad = self.index.dataset.action_dim();
        let actions = self.index.dataset.actions();
        let mut sum_w = 0.0;
        let mut sum_wa = vec![0.0; ad];
        // Among equally near points the lowest index is "the" nearest, as in
        // the brute force, so that both report the same point.
        let (mut best, mut best_d) = (nearest, d1);
        self.index.visit_within(u, d1 + self.exponent * h2, |i, d| {
            if d < best_d || (d == best_d && i < best) {
                best = i;
                best_d = d;
            }
            let w = (-(d - d1) * inv_h2).exp();
            sum_w += w;
            for (s, a) in sum_wa.iter_mut().zip(&actions[i * ad..(i + 1) * ad]) {
                *s += w * a;
            }
        });
        self.finish(sum_w, sum_wa, best, best_d)
    }

    /// Exact LWR by brute force over every point: the reference the
    /// truncated [`LwrPolicy::predict`] is measured against.
    pub fn predict_exact(&self, z: &[f64]) -> Result<Prediction, Error> {
        let dim = self.index.dim();
        check_query(z, dim)?;
        let n = self.index.len();
        if n == 0 {
            return Err(Error::EmptyDataset {
                what: "LWR prediction".into(),
            });
        }
        let ubuf = self.index.scale_query(z);
        let u = &ubuf[..dim];
        let mut nearest = 0;
        let mut d1 = f64::INFINITY;
        for i in 0..n {
            let d = sq_dist(u, self.index.point(i));
            if d < d1 {
                d1 = d;
                nearest = i;
            }
        }
        let inv_h2 = 1.0 / (self.bandwidth * self.bandwidth);
        let ad = self.index.dataset.action_dim();
        let actions = self.index.dataset.actions();
        let mut sum_w = 0.0;
        let mut sum_wa = vec![0.0; ad];
        for i in 0..n {
            let w = (-(sq_dist(u, self.index.point(i)) - d1) * inv_h2).exp();
            sum_w += w;
            for (s, a) in sum_wa.iter_mut().zip(&actions[i * ad..(i + 1) * ad]) {
                *s += w * a;
            }
        }
        self.finish(sum_w, sum_wa, nearest, d1)
    }

    fn finish(
        &self,
        sum_w: f64,
        mut sum_wa: Vec<f64>,
        nearest: usize,
        d1: f64,
    ) -> Result<Prediction, Error> {
        let dataset = &self.index.dataset;
        if sum_w > 0.0 && sum_w.is_finite() {
            for s in &mut sum_wa {
                *s /= sum_w;
            }
        } else {
            // Unreachable (the nearest point has weight 1); fall back to it.
            sum_wa.copy_from_slice(dataset.action(nearest));
        }
        check_action(&sum_wa)?;
        let meta = dataset.meta(nearest);
        Ok(Prediction {
            action: sum_wa,
            support_distance: d1.sqrt(),
            nearest_point_id: meta.id,
            predicting_point_id: meta.id,
            predicting_sq_distance: d1,
            critique_scale: meta.critique_scale,
            sub_policy_index: None,
            selection_probability: None,
        })
    }
}
