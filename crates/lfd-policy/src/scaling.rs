//! The observation scaling `S` shares with every kernel: inverse range.

use serde::{Deserialize, Serialize};

use crate::dataset::column_ranges;
use crate::{Dataset, Error};

/// Per-dimension offset and range: the scaled observation is
/// `u_d = (z_d - min_d) / range_d`, so the data live in [0, 1] on every
/// dimension (ALGORITHMS section 2). A dimension constant over the data gets
/// range 1. Kernel distances are Euclidean in `u`; the bandwidth `h` then
/// enters as `exp(-|u_i - u|^2 / h^2)`, so the thesis's `S` is
/// `diag(1 / (range_d^2 h^2))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KernelScales {
    /// `min_d` over the data.
    pub obs_min: Vec<f64>,
    /// `max_d - min_d` over the data (1 where that is 0).
    pub obs_range: Vec<f64>,
}

impl KernelScales {
    /// Scales from the observations of one or more datasets (all of the
    /// same dimension; at least one point overall).
    pub fn from_datasets(datasets: &[&Dataset]) -> Result<Self, Error> {
        let dim = match datasets.first() {
            Some(d) => d.obs_dim(),
            None => {
                return Err(Error::EmptyDataset {
                    what: "kernel scales".into(),
                });
            }
        };
        let mut flat = Vec::new();
        for d in datasets {
            if d.obs_dim() != dim {
                return Err(Error::DimensionMismatch {
                    what: "dataset observation length",
                    expected: dim,
                    found: d.obs_dim(),
                });
            }
            flat.extend_from_slice(d.observations());
        }
        if flat.is_empty() {
            return Err(Error::EmptyDataset {
                what: "kernel scales".into(),
            });
        }
        let obs_range = column_ranges(&flat, dim);
        let mut obs_min = vec![f64::INFINITY; dim];
        for row in flat.chunks_exact(dim) {
            for (m, v) in obs_min.iter_mut().zip(row) {
                *m = m.min(*v);
            }
        }
        Ok(Self { obs_min, obs_range })
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.obs_min.len()
    }

    /// Checks lengths agree and values are finite with positive ranges
    /// (for scales read from a bundle).
    pub fn validate(&self) -> Result<(), Error> {
        if self.obs_min.len() != self.obs_range.len() || self.obs_min.is_empty() {
            return Err(Error::DimensionMismatch {
                what: "kernel scales (min, range)",
                expected: self.obs_min.len(),
                found: self.obs_range.len(),
            });
        }
        for (m, r) in self.obs_min.iter().zip(&self.obs_range) {
            if !m.is_finite() {
                return Err(Error::InvalidParameter {
                    name: "obs_min",
                    value: *m,
                    reason: "must be finite",
                });
            }
            if !(r.is_finite() && *r > 0.0) {
                return Err(Error::InvalidParameter {
                    name: "obs_range",
                    value: *r,
                    reason: "must be finite and positive",
                });
            }
        }
        Ok(())
    }

    /// Writes the scaled `z` into `out` (same length as `z`).
    pub fn scale_into(&self, z: &[f64], out: &mut [f64]) {
        for (((o, v), m), r) in out
            .iter_mut()
            .zip(z)
            .zip(&self.obs_min)
            .zip(&self.obs_range)
        {
            *o = (v - m) / r;
        }
    }

    /// Scales a flat row-major array of observations.
    pub fn scale_all(&self, flat: &[f64]) -> Vec<f64> {
        let dim = self.dim();
        let mut out = vec![0.0; flat.len()];
        for (row_in, row_out) in flat.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
            self.scale_into(row_in, row_out);
        }
        out
    }
}

/// Squared Euclidean distance; the one formula every path (tree, brute
/// force, LOOCV) uses, so that they agree bit for bit on each term.
#[inline]
pub(crate) fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        let d = x - y;
        s += d * d;
    }
    s
}
