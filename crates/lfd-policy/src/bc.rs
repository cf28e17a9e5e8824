//! Binary Critiquing: critique-scaled 1-NN (thesis 3.1; ALGORITHMS section 5).
//!
//! `a(z) = a_k`, `k = argmin_i m_i |u_i - u|^2`, with `u` the scaled
//! observation (inverse range) and `m_i >= 1` the critique scales.
//!
//! # Exactness with a KD-tree
//!
//! Since every `m_i >= 1`, the unscaled squared distance `|u_i - u|^2` is a
//! lower bound of the scaled one. Let `j` be the unscaled nearest point and
//! `B = m_j |u_j - u|^2`. The minimizer `k` has `|u_k - u|^2 <= m_k |u_k - u|^2
//! <= B`, so it lies inside the radius `sqrt(B)`; one radius query then
//! finds it exactly. Ties go to the lowest point index, as in the brute
//! force.

use crate::index::PointIndex;
use crate::policy::Prediction;
use crate::scaling::sq_dist;
use crate::support::{SupportReport, SupportStats};
use crate::{Dataset, Error, KernelScales, check_action, check_query};

/// A critique-scaled nearest-neighbour policy.
#[derive(Debug)]
pub struct BcPolicy {
    index: PointIndex,
    support: SupportStats,
}

struct Choice {
    predicting: usize,
    predicting_sq: f64,
    nearest: usize,
    nearest_sq: f64,
}

impl BcPolicy {
    /// Fits on `dataset` with kernel scales from its own observations.
    pub fn fit(dataset: Dataset) -> Result<Self, Error> {
        let scales = KernelScales::from_datasets(&[&dataset])?;
        Self::fit_with_scales(dataset, scales)
    }

    /// Fits with given kernel scales.
    pub fn fit_with_scales(dataset: Dataset, scales: KernelScales) -> Result<Self, Error> {
        let index = PointIndex::new(dataset, scales)?;
        let support = SupportReport::from_index(&index).stats;
        Ok(Self { index, support })
    }

    pub(crate) fn from_index(index: PointIndex, support: SupportStats) -> Self {
        Self { index, support }
    }

    pub(crate) fn index(&self) -> &PointIndex {
        &self.index
    }

    /// The dataset (with its critique scales).
    pub fn dataset(&self) -> &Dataset {
        &self.index.dataset
    }

    /// The kernel scales.
    pub fn scales(&self) -> &KernelScales {
        &self.index.scales
    }

    /// Support statistics of the dataset.
    pub fn support(&self) -> &SupportStats {
        &self.support
    }

    /// Predicts with the KD-tree (exact; see the module documentation).
    pub fn predict(&self, z: &[f64]) -> Result<Prediction, Error> {
        let dim = self.index.dim();
        check_query(z, dim)?;
        let ubuf = self.index.scale_query(z);
        let u = &ubuf[..dim];
        let (nearest, nearest_sq) = self.index.nearest(u).ok_or_else(|| Error::EmptyDataset {
            what: "BC prediction".into(),
        })?;
        let metas = self.index.dataset.metas();
        let bound = metas[nearest].critique_scale * nearest_sq;
        let mut choice = Choice {
            predicting: nearest,
            predicting_sq: nearest_sq,
            nearest,
            nearest_sq,
        };
        let mut best = bound;
        self.index.visit_within(u, bound, |i, d| {
            let scaled = metas[i].critique_scale * d;
            if scaled < best || (scaled == best && i < choice.predicting) {
                best = scaled;
                choice.predicting = i;
                choice.predicting_sq = d;
            }
            if d < choice.nearest_sq || (d == choice.nearest_sq && i < choice.nearest) {
                choice.nearest = i;
                choice.nearest_sq = d;
            }
        });
        self.finish(&choice)
    }

    /// The same by brute force over every point (test and bench reference).
    pub fn predict_brute_force(&self, z: &[f64]) -> Result<Prediction, Error> {
        let dim = self.index.dim();
        check_query(z, dim)?;
        if self.index.len() == 0 {
            return Err(Error::EmptyDataset {
                what: "BC prediction".into(),
            });
        }
        let ubuf = self.index.scale_query(z);
        let u = &ubuf[..dim];
        let metas = self.index.dataset.metas();
        let mut choice = Choice {
            predicting: 0,
            predicting_sq: f64::INFINITY,
            nearest: 0,
            nearest_sq: f64::INFINITY,
        };
        let mut best = f64::INFINITY;
        for (i, meta) in metas.iter().enumerate() {
            let d = sq_dist(u, self.index.point(i));
            let scaled = meta.critique_scale * d;
            if scaled < best {
                best = scaled;
                choice.predicting = i;
                choice.predicting_sq = d;
            }
            if d < choice.nearest_sq {
                choice.nearest = i;
                choice.nearest_sq = d;
            }
        }
        self.finish(&choice)
    }

    fn finish(&self, c: &Choice) -> Result<Prediction, Error> {
        let dataset = &self.index.dataset;
        let action = dataset.action(c.predicting).to_vec();
        check_action(&action)?;
        let meta = dataset.meta(c.predicting);
        Ok(Prediction {
            action,
            support_distance: c.nearest_sq.sqrt(),
            nearest_point_id: dataset.meta(c.nearest).id,
            predicting_point_id: meta.id,
            predicting_sq_distance: c.predicting_sq,
            critique_scale: meta.critique_scale,
            sub_policy_index: None,
            selection_probability: None,
        })
    }
}
