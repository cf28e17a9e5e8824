//! A KD-tree over scaled observations of any supported dimension.
//!
//! kiddo's trees are generic over a const dimension; observation dimensions
//! are known only at run time, so this enum holds one variant per supported
//! dimension. Built with `ImmutableKdTree::new_from_slice` (the mutable tree
//! refuses more than a bucket of points sharing a coordinate, which
//! demonstration data, paused robots in particular, produce).

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::Error;

/// Largest observation dimension supported.
pub const MAX_OBS_DIM: usize = 8;

macro_rules! define_tree {
    ($($variant:ident = $k:literal),* $(,)?) => {
        /// A KD-tree whose items are point indices.
        pub(crate) enum Tree {
            $($variant(ImmutableKdTree<f64, $k>),)*
        }

        impl Tree {
            /// Builds a tree over `points` (flat, row-major, `dim` wide, at
            /// least one point, all finite).
            pub(crate) fn build(points: &[f64], dim: usize) -> Result<Self, Error> {
                if points.len() / dim.max(1) > u32::MAX as usize {
                    return Err(Error::Tree { reason: "more than u32::MAX points".into() });
                }
                match dim {
                    $($k => {
                        let rows: Vec<[f64; $k]> = points
                            .chunks_exact($k)
                            .map(|c| {
                                let mut a = [0.0; $k];
                                a.copy_from_slice(c);
                                a
                            })
                            .collect();
                        let tree = ImmutableKdTree::<f64, $k>::new_from_slice(&rows)
                            .map_err(|e| Error::Tree { reason: e.to_string() })?;
                        Ok(Tree::$variant(tree))
                    })*
                    _ => Err(Error::UnsupportedDimension { dim, max: MAX_OBS_DIM }),
                }
            }

            /// Index of a nearest point to `q` (`q.len()` = the tree's dimension).
            #[inline]
            pub(crate) fn nearest_one(&self, q: &[f64]) -> usize {
                match self {
                    $(Tree::$variant(t) => {
                        let mut a = [0.0; $k];
                        a.copy_from_slice(q);
                        let r = t.query(&a).nearest_one::<SquaredEuclidean<f64>>().execute();
                        r.item as usize
                    })*
                }
            }

            /// Indices of the `n` nearest points to `q`, nearest first.
            #[inline]
            pub(crate) fn nearest_n(&self, q: &[f64], n: NonZeroUsize, out: &mut Vec<usize>) {
                out.clear();
                match self {
                    $(Tree::$variant(t) => {
                        let mut a = [0.0; $k];
                        a.copy_from_slice(q);
                        let r = t.query(&a).nearest_n::<SquaredEuclidean<f64>>(n).execute();
                        out.extend(r.iter().map(|x| x.item as usize));
                    })*
                }
            }

            /// Calls `visit` with the index of every point whose squared
            /// distance to `q` is at most `radius_sq` (and perhaps a few
            /// more at the boundary; callers recompute distances).
            #[inline]
            pub(crate) fn visit_within(&self, q: &[f64], radius_sq: f64, mut visit: impl FnMut(usize)) {
                match self {
                    $(Tree::$variant(t) => {
                        let mut a = [0.0; $k];
                        a.copy_from_slice(q);
                        t.query(&a)
                            .within::<SquaredEuclidean<f64>>(radius_sq)
                            .unsorted()
                            .visit(|r| visit(r.item as usize));
                    })*
                }
            }
        }
    };
}

define_tree!(
    D1 = 1,
    D2 = 2,
    D3 = 3,
    D4 = 4,
    D5 = 5,
    D6 = 6,
    D7 = 7,
    D8 = 8
);

impl std::fmt::Debug for Tree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Tree")
    }
}
