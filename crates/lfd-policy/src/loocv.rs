//! Bandwidth search by leave-one-out cross-validation (thesis 5.1.1, 7.1.2.1).
//!
//! The score of a bandwidth is the mean, over points, of the squared error of
//! predicting each point's action from all the others, each action dimension
//! divided by its range in the data so that m/s and rad/s weigh alike.
//!
//! The tree-based search makes one radius query per point, at the largest
//! candidate's truncation radius, and scores every candidate from that one
//! neighbour list; each candidate uses only the neighbours inside its own
//! truncation radius, so every score carries the truncation bound of
//! [`crate::LwrPolicy`], with epsilon = [`LOOCV_TRUNCATION_TOLERANCE`].

use serde::{Deserialize, Serialize};

use crate::index::PointIndex;
use crate::lwr::{check_bandwidth, truncation_exponent};

/// Truncation tolerance of the tree-based LOOCV: each left-out prediction
/// is within 1e-6 of the action range of the exact one, so each point's
/// normalized squared error moves by at most `2e-6 |e| + 1e-12` (with `|e|`
/// its normalized error): far below the differences between candidates.
pub const LOOCV_TRUNCATION_TOLERANCE: f64 = 1e-6;
use crate::scaling::sq_dist;
use crate::support::SupportStats;
use crate::{Dataset, Error, KernelScales};

/// One candidate bandwidth and its LOOCV score.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoocvPoint {
    /// Bandwidth `h`, scaled units.
    pub bandwidth: f64,
    /// Mean range-normalized squared error.
    pub mse: f64,
}

/// The outcome of a bandwidth search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoocvReport {
    /// Every candidate in the order given, with its score.
    pub candidates: Vec<LoocvPoint>,
    /// The candidate with the lowest score (the smaller bandwidth on a tie).
    pub best_bandwidth: f64,
    /// Its score.
    pub best_mse: f64,
    /// Points cross-validated.
    pub points: usize,
}

/// `count` bandwidths spaced evenly in log scale from `lo` to `hi`.
pub fn log_spaced(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    if count <= 1 {
        return vec![lo];
    }
    let (a, b) = (lo.ln(), hi.ln());
    (0..count)
        .map(|i| (a + (b - a) * i as f64 / (count - 1) as f64).exp())
        .collect()
}

/// The default grid: 16 bandwidths, log-spaced from a quarter of the mean
/// 1-NN distance to 0.1 of the unit range (with floors so the grid is never
/// degenerate). Narrower kernels than that make LWR a 1-NN policy; wider
/// ones average over a third of the range and cost O(n^2) to cross-validate.
/// If the best bandwidth is the grid's widest ([`LoocvReport::best_at_upper_edge`]),
/// search again on a wider grid.
pub fn default_bandwidth_grid(support: &SupportStats) -> Vec<f64> {
    let hi = 0.1;
    let lo = (0.25 * support.lambda).clamp(1e-4, hi / 16.0);
    log_spaced(lo, hi, 16)
}

impl LoocvReport {
    /// Whether the best bandwidth is the widest candidate, so a wider one
    /// might score better still.
    pub fn best_at_upper_edge(&self) -> bool {
        self.candidates
            .iter()
            .all(|c| c.bandwidth <= self.best_bandwidth)
    }
}

fn check_inputs(dataset: &Dataset, candidates: &[f64]) -> Result<(), Error> {
    if dataset.len() < 2 {
        return Err(Error::TooFewPoints {
            what: "LOOCV",
            needed: 2,
            found: dataset.len(),
        });
    }
    if candidates.is_empty() {
        return Err(Error::InvalidParameter {
            name: "candidates",
            value: 0.0,
            reason: "at least one bandwidth is needed",
        });
    }
    candidates.iter().try_for_each(|h| check_bandwidth(*h))
}

fn report(candidates: &[f64], sums: &[f64], n: usize) -> LoocvReport {
    let points: Vec<LoocvPoint> = candidates
        .iter()
        .zip(sums)
        .map(|(h, s)| LoocvPoint {
            bandwidth: *h,
            mse: s / n as f64,
        })
        .collect();
    let mut best = points[0];
    for p in &points[1..] {
        if p.mse < best.mse || (p.mse == best.mse && p.bandwidth < best.bandwidth) {
            best = *p;
        }
    }
    LoocvReport {
        candidates: points,
        best_bandwidth: best.bandwidth,
        best_mse: best.mse,
        points: n,
    }
}

/// Adds the squared, range-normalized error of the weighted average in
/// `sum_wa / sum_w` against `target`.
#[inline]
fn add_error(sum_w: f64, sum_wa: &[f64], target: &[f64], inv_range: &[f64]) -> f64 {
    let mut e = 0.0;
    for ((s, t), r) in sum_wa.iter().zip(target).zip(inv_range) {
        let d = (s / sum_w - t) * r;
        e += d * d;
    }
    e
}

/// LOOCV over `candidates` using the KD-tree.
pub fn loocv(
    dataset: &Dataset,
    scales: &KernelScales,
    candidates: &[f64],
) -> Result<LoocvReport, Error> {
    loocv_inner(dataset, scales, candidates, None, None)
}

/// Leave-one-group-out cross-validation over `candidates` using the
/// KD-tree: each point's action is predicted from the points of every
/// *other* group (`groups[i]` is point `i`'s group: an episode, or a
/// segment), so near-duplicate neighbours along one 30 Hz trace cannot
/// score a kernel that only memorizes. Needs at least two groups.
pub fn loocv_grouped(
    dataset: &Dataset,
    scales: &KernelScales,
    candidates: &[f64],
    groups: &[u64],
) -> Result<LoocvReport, Error> {
    check_groups(dataset, groups)?;
    loocv_inner(dataset, scales, candidates, Some(groups), None)
}

/// [`loocv_grouped`] scored on at most `max_queries` points, evenly spaced
/// in point order (every point's left-out prediction still uses every
/// point of the other groups): the score is the mean over those points, an
/// estimate of the full one at `max_queries / n` of the cost.
pub fn loocv_grouped_subsampled(
    dataset: &Dataset,
    scales: &KernelScales,
    candidates: &[f64],
    groups: &[u64],
    max_queries: usize,
) -> Result<LoocvReport, Error> {
    check_groups(dataset, groups)?;
    loocv_inner(dataset, scales, candidates, Some(groups), Some(max_queries))
}

/// The points a score is taken over: all, or `max` evenly spaced ones.
pub fn query_points(n: usize, max: Option<usize>) -> Vec<usize> {
    match max {
        Some(m) if m > 0 && m < n => (0..m).map(|k| k * n / m).collect(),
        _ => (0..n).collect(),
    }
}

fn check_groups(dataset: &Dataset, groups: &[u64]) -> Result<(), Error> {
    if groups.len() != dataset.len() {
        return Err(Error::DimensionMismatch {
            what: "LOOCV groups",
            expected: dataset.len(),
            found: groups.len(),
        });
    }
    let distinct: std::collections::BTreeSet<u64> = groups.iter().copied().collect();
    if distinct.len() < 2 {
        return Err(Error::TooFewPoints {
            what: "leave-one-group-out LOOCV (groups)",
            needed: 2,
            found: distinct.len(),
        });
    }
    Ok(())
}

/// The nearest point to point `i` that is not left out with it, and its
/// squared distance: with groups, the k-nearest query doubles until one
/// outside `i`'s group appears.
fn nearest_other(
    index: &PointIndex,
    i: usize,
    groups: Option<&[u64]>,
    found: &mut Vec<(usize, f64)>,
    scratch: &mut Vec<usize>,
) -> f64 {
    let u = index.point(i);
    let n = index.len();
    let mut k = 2usize;
    loop {
        index.nearest_n(u, k.min(n), found, scratch);
        let other = found.iter().find(|(j, _)| match groups {
            None => *j != i,
            Some(g) => g[*j] != g[i],
        });
        if let Some((_, d)) = other {
            return *d;
        }
        if k >= n {
            return 0.0;
        }
        k *= 4;
    }
}

fn loocv_inner(
    dataset: &Dataset,
    scales: &KernelScales,
    candidates: &[f64],
    groups: Option<&[u64]>,
    max_queries: Option<usize>,
) -> Result<LoocvReport, Error> {
    check_inputs(dataset, candidates)?;
    let index = PointIndex::new(dataset.clone(), scales.clone())?;
    let n = index.len();
    let ad = dataset.action_dim();
    let inv_range: Vec<f64> = dataset.action_ranges().iter().map(|r| 1.0 / r).collect();
    let actions = dataset.actions();
    // The truncation uses n - 1 points (one is left out).
    let exponent = truncation_exponent(n - 1, LOOCV_TRUNCATION_TOLERANCE);
    // Work on the candidates in ascending order; truncation radii grow with
    // the bandwidth, so a neighbour inside candidate c's radius is inside
    // every larger one's.
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by(|&a, &b| candidates[a].total_cmp(&candidates[b]));
    let sorted: Vec<f64> = order.iter().map(|&c| candidates[c]).collect();
    let count = sorted.len();
    let cut: Vec<f64> = sorted.iter().map(|h| exponent * h * h).collect();
    let inv_h2: Vec<f64> = sorted.iter().map(|h| 1.0 / (h * h)).collect();
    let mut sums_sorted = vec![0.0; count];
    let mut neighbours: Vec<(f64, usize)> = Vec::new();
    let mut found = Vec::with_capacity(2);
    let mut scratch = Vec::with_capacity(2);
    let mut sum_w = vec![0.0; count];
    let mut sum_wa = vec![0.0; count * ad];
    let queries = query_points(n, max_queries);
    for &i in &queries {
        let u = index.point(i);
        let d1 = nearest_other(&index, i, groups, &mut found, &mut scratch);
        neighbours.clear();
        index.visit_within(u, d1 + cut[count - 1], |j, d| {
            let left_out = match groups {
                None => j == i,
                Some(g) => g[j] == g[i],
            };
            if !left_out {
                neighbours.push((d - d1, j));
            }
        });
        sum_w.iter_mut().for_each(|s| *s = 0.0);
        sum_wa.iter_mut().for_each(|s| *s = 0.0);
        for &(excess, j) in &neighbours {
            let a = &actions[j * ad..(j + 1) * ad];
            let first = cut.partition_point(|c| *c < excess);
            for c in first..count {
                let w = (-excess * inv_h2[c]).exp();
                sum_w[c] += w;
                for (s, v) in sum_wa[c * ad..(c + 1) * ad].iter_mut().zip(a) {
                    *s += w * v;
                }
            }
        }
        let target = &actions[i * ad..(i + 1) * ad];
        for c in 0..count {
            // The nearest other point is always inside, so sum_w >= 1.
            sums_sorted[c] +=
                add_error(sum_w[c], &sum_wa[c * ad..(c + 1) * ad], target, &inv_range);
        }
    }
    let mut sums = vec![0.0; count];
    for (k, &c) in order.iter().enumerate() {
        sums[c] = sums_sorted[k];
    }
    Ok(report(candidates, &sums, queries.len()))
}

/// LOOCV by brute force, O(n^2) per bandwidth, exact (no truncation): the
/// reference for tests and benches.
pub fn loocv_naive(
    dataset: &Dataset,
    scales: &KernelScales,
    candidates: &[f64],
) -> Result<LoocvReport, Error> {
    let singletons: Vec<u64> = (0..dataset.len() as u64).collect();
    loocv_grouped_naive(dataset, scales, candidates, &singletons)
}

/// [`loocv_grouped`] by brute force, exact: the reference for tests.
pub fn loocv_grouped_naive(
    dataset: &Dataset,
    scales: &KernelScales,
    candidates: &[f64],
    groups: &[u64],
) -> Result<LoocvReport, Error> {
    check_inputs(dataset, candidates)?;
    let n = dataset.len();
    let dim = dataset.obs_dim();
    let ad = dataset.action_dim();
    let scaled = scales.scale_all(dataset.observations());
    let point = |i: usize| &scaled[i * dim..(i + 1) * dim];
    let inv_range: Vec<f64> = dataset.action_ranges().iter().map(|r| 1.0 / r).collect();
    let actions = dataset.actions();
    let mut sums = vec![0.0; candidates.len()];
    let mut sum_wa = vec![0.0; ad];
    for (c, h) in candidates.iter().enumerate() {
        let inv_h2 = 1.0 / (h * h);
        for i in 0..n {
            let u = point(i);
            let d1 = (0..n)
                .filter(|&j| groups[j] != groups[i])
                .map(|j| sq_dist(u, point(j)))
                .fold(f64::INFINITY, f64::min);
            let mut sum_w = 0.0;
            sum_wa.iter_mut().for_each(|s| *s = 0.0);
            for j in (0..n).filter(|&j| groups[j] != groups[i]) {
                let w = (-(sq_dist(u, point(j)) - d1) * inv_h2).exp();
                sum_w += w;
                for (s, v) in sum_wa.iter_mut().zip(&actions[j * ad..(j + 1) * ad]) {
                    *s += w * v;
                }
            }
            sums[c] += add_error(sum_w, &sum_wa, &actions[i * ad..(i + 1) * ad], &inv_range);
        }
    }
    Ok(report(candidates, &sums, n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PointMeta, SourceKind};

    /// Three "episodes" of a noisy 1-D trace, consecutive points nearly
    /// duplicate each other.
    fn traces() -> (Dataset, Vec<u64>) {
        let mut d = Dataset::new(2, 1).expect("dims");
        let mut groups = Vec::new();
        let mut id = 0;
        for e in 0..3u64 {
            for k in 0..40 {
                let x = k as f64 / 40.0;
                let wobble = ((k * 7 + e as usize * 13) % 11) as f64 / 110.0;
                let z = [x, 0.3 * e as f64 + 0.01 * wobble];
                let a = [(3.0 * x).sin() + wobble];
                d.push(PointMeta::new(id, SourceKind::Demonstration, "t"), &z, &a)
                    .expect("push");
                groups.push(e);
                id += 1;
            }
        }
        (d, groups)
    }

    #[test]
    fn grouped_matches_brute_force_and_singleton_groups_are_point_loocv() {
        let (d, groups) = traces();
        let scales = KernelScales::from_datasets(&[&d]).expect("scales");
        let grid = log_spaced(0.005, 0.3, 8);
        let fast = loocv_grouped(&d, &scales, &grid, &groups).expect("grouped");
        let slow = loocv_grouped_naive(&d, &scales, &grid, &groups).expect("naive");
        for (a, b) in fast.candidates.iter().zip(&slow.candidates) {
            assert!(
                (a.mse - b.mse).abs() <= 1e-5 * b.mse.max(1e-9),
                "{a:?} vs {b:?}"
            );
        }
        assert_eq!(fast.best_bandwidth, slow.best_bandwidth);
        let singletons: Vec<u64> = (0..d.len() as u64).collect();
        let as_points = loocv_grouped(&d, &scales, &grid, &singletons).expect("points");
        let points = loocv(&d, &scales, &grid).expect("points");
        assert_eq!(as_points, points);
        // Leaving whole traces out scores wider kernels than leaving one
        // point out of a 30 Hz trace does.
        assert!(
            fast.best_bandwidth >= points.best_bandwidth,
            "{fast:?} {points:?}"
        );
    }

    #[test]
    fn a_subsample_scores_its_points_exactly() {
        let (d, groups) = traces();
        let scales = KernelScales::from_datasets(&[&d]).expect("scales");
        let grid = log_spaced(0.005, 0.3, 6);
        let all = loocv_grouped(&d, &scales, &grid, &groups).expect("all");
        let big = loocv_grouped_subsampled(&d, &scales, &grid, &groups, 10_000).expect("big");
        assert_eq!(all, big);
        let some = loocv_grouped_subsampled(&d, &scales, &grid, &groups, 30).expect("some");
        assert_eq!(some.points, 30);
        // The points scored are evenly spaced and start at the first, and
        // each is predicted from every point of the other groups: the score
        // is the brute-force mean over exactly those points.
        let q = query_points(d.len(), Some(30));
        assert_eq!(q.len(), 30);
        assert!(q.windows(2).all(|w| w[0] < w[1]) && q[0] == 0);
        let scaled = scales.scale_all(d.observations());
        let u = |i: usize| &scaled[i * 2..(i + 1) * 2];
        let range = d.action_ranges()[0];
        for c in &some.candidates {
            let inv_h2 = 1.0 / (c.bandwidth * c.bandwidth);
            let mut sum = 0.0;
            for &i in &q {
                let others: Vec<usize> = (0..d.len()).filter(|&j| groups[j] != groups[i]).collect();
                let d1 = others
                    .iter()
                    .map(|&j| sq_dist(u(i), u(j)))
                    .fold(f64::INFINITY, f64::min);
                let (mut w, mut wa) = (0.0, 0.0);
                for &j in &others {
                    let k = (-(sq_dist(u(i), u(j)) - d1) * inv_h2).exp();
                    w += k;
                    wa += k * d.action(j)[0];
                }
                let e = (wa / w - d.action(i)[0]) / range;
                sum += e * e;
            }
            let want = sum / q.len() as f64;
            assert!(
                (c.mse - want).abs() <= 1e-5 * want.max(1e-9),
                "{c:?}: brute force {want}"
            );
        }
    }

    #[test]
    fn one_group_is_refused() {
        let (d, _) = traces();
        let scales = KernelScales::from_datasets(&[&d]).expect("scales");
        let err = loocv_grouped(&d, &scales, &[0.1], &vec![7; d.len()]).expect_err("one group");
        assert!(err.to_string().contains("groups"), "{err}");
        let err = loocv_grouped(&d, &scales, &[0.1], &[1, 2]).expect_err("length");
        assert!(matches!(err, Error::DimensionMismatch { .. }), "{err}");
    }
}
