//! A dataset with its scaled observations and KD-tree.

use std::num::NonZeroUsize;

use crate::scaling::sq_dist;
use crate::tree::{MAX_OBS_DIM, Tree};
use crate::{Dataset, Error, KernelScales};

/// Relative slack added to tree query radii, so that kiddo's own rounding
/// never drops a point that this crate's distance formula puts inside.
const RADIUS_SLACK: f64 = 1e-9;

/// A dataset, its observations scaled by shared kernel scales, and a
/// KD-tree over them (none when the dataset is empty).
#[derive(Debug)]
pub(crate) struct PointIndex {
    pub(crate) dataset: Dataset,
    pub(crate) scales: KernelScales,
    pub(crate) scaled: Vec<f64>,
    tree: Option<Tree>,
}

impl PointIndex {
    pub(crate) fn new(dataset: Dataset, scales: KernelScales) -> Result<Self, Error> {
        let dim = dataset.obs_dim();
        if scales.dim() != dim {
            return Err(Error::DimensionMismatch {
                what: "kernel scales",
                expected: dim,
                found: scales.dim(),
            });
        }
        if dim > MAX_OBS_DIM {
            return Err(Error::UnsupportedDimension {
                dim,
                max: MAX_OBS_DIM,
            });
        }
        scales.validate()?;
        let scaled = scales.scale_all(dataset.observations());
        let tree = if dataset.is_empty() {
            None
        } else {
            Some(Tree::build(&scaled, dim)?)
        };
        Ok(Self {
            dataset,
            scales,
            scaled,
            tree,
        })
    }

    pub(crate) fn dim(&self) -> usize {
        self.dataset.obs_dim()
    }

    pub(crate) fn len(&self) -> usize {
        self.dataset.len()
    }

    pub(crate) fn point(&self, index: usize) -> &[f64] {
        let d = self.dim();
        &self.scaled[index * d..(index + 1) * d]
    }

    /// Scales a (checked) query into a stack buffer.
    pub(crate) fn scale_query(&self, z: &[f64]) -> [f64; MAX_OBS_DIM] {
        let mut u = [0.0; MAX_OBS_DIM];
        self.scales.scale_into(z, &mut u[..z.len()]);
        u
    }

    /// Nearest point to scaled `u`: `(index, squared distance)`, or `None`
    /// for an empty dataset.
    pub(crate) fn nearest(&self, u: &[f64]) -> Option<(usize, f64)> {
        let tree = self.tree.as_ref()?;
        let i = tree.nearest_one(u);
        Some((i, sq_dist(u, self.point(i))))
    }

    /// Up to `n` nearest points to scaled `u`, nearest first, with squared
    /// distances recomputed by this crate's formula.
    pub(crate) fn nearest_n(
        &self,
        u: &[f64],
        n: usize,
        out: &mut Vec<(usize, f64)>,
        scratch: &mut Vec<usize>,
    ) {
        out.clear();
        let (Some(tree), Some(n)) = (self.tree.as_ref(), NonZeroUsize::new(n)) else {
            return;
        };
        tree.nearest_n(u, n, scratch);
        out.extend(scratch.iter().map(|&i| (i, sq_dist(u, self.point(i)))));
    }

    /// Calls `visit(index, squared distance)` for every point within
    /// `radius_sq` of scaled `u` (a few just outside may be visited too).
    #[inline]
    pub(crate) fn visit_within(
        &self,
        u: &[f64],
        radius_sq: f64,
        mut visit: impl FnMut(usize, f64),
    ) {
        let Some(tree) = self.tree.as_ref() else {
            return;
        };
        let r = radius_sq * (1.0 + RADIUS_SLACK) + f64::MIN_POSITIVE;
        tree.visit_within(u, r, |i| {
            let d = sq_dist(u, self.point(i));
            visit(i, d)
        });
    }
}
