//! Selection and prediction in one pass: the sub-policy the selector picks
//! predicts from the nearest point the selection already found, so an FPS
//! or DWL step makes one tree query fewer than selecting and then
//! predicting separately. FPS selection first asks one tree over every
//! sub-policy's points ([`FpsUnion`]) and queries each sub-policy only
//! when that cannot decide. The choice is the one the per-sub-policy rule
//! makes (up to rounding of the summed kernel values, on exact near-ties);
//! `tests::the_union_query_decides_as_the_per_sub_policy_queries_do` and
//! the benches check it against brute force.

use std::num::NonZeroUsize;

use crate::index::PointIndex;
use crate::policy::{Model, Prediction, Selector, SubPolicy};
use crate::scaling::sq_dist;
use crate::tree::{MAX_OBS_DIM, Tree};
use crate::{DwlSelector, Error, FpsSelector, Policy, check_query};

/// Relative margin below the farthest point a union query found: every
/// point it did not find lies at least this far (kiddo's own rounding of
/// distances is far smaller).
const UNFOUND_MARGIN: f64 = 1e-9;

/// The points of every FPS sub-policy in one KD-tree, each tagged with its
/// sub-policy. One query of `k (count + 1)` nearest points usually decides
/// the FPS choice exactly: a sub-policy whose `k` nearest were all found
/// has its exact score; one that was not has an upper bound (its missing
/// points lie beyond the farthest found). When the best exact score beats
/// every bound, that is the choice the per-sub-policy queries would make;
/// otherwise [`FpsUnion::select`] says it cannot tell and the caller
/// queries each sub-policy. Scores are summed in ascending distance, so
/// the two paths differ at most by rounding, on exact near-ties.
#[derive(Debug)]
pub(crate) struct FpsUnion {
    dim: usize,
    scaled: Vec<f64>,
    /// `(sub-policy, point index in it)` per union point.
    owner: Vec<(usize, usize)>,
    /// Points per sub-policy.
    lens: Vec<usize>,
    tree: Option<Tree>,
}

impl FpsUnion {
    pub(crate) fn new(subs: &[SubPolicy]) -> Result<Self, Error> {
        let dim = subs.first().map_or(1, |s| s.index().dim());
        let mut scaled = Vec::new();
        let mut owner = Vec::new();
        for (j, s) in subs.iter().enumerate() {
            let index = s.index();
            scaled.extend_from_slice(&index.scaled);
            owner.extend((0..index.len()).map(|i| (j, i)));
        }
        let tree = if owner.is_empty() {
            None
        } else {
            Some(Tree::build(&scaled, dim)?)
        };
        Ok(Self {
            dim,
            scaled,
            owner,
            lens: subs.iter().map(|s| s.index().len()).collect(),
            tree,
        })
    }

    /// The FPS choice at scaled `u` and the chosen sub-policy's nearest
    /// point `(index, squared distance)`, or `None` if one union query
    /// cannot decide it.
    pub(crate) fn select(&self, f: &FpsSelector, u: &[f64]) -> Option<(usize, (usize, f64))> {
        let tree = self.tree.as_ref()?;
        let count = self.lens.len();
        let wanted = f.k.saturating_mul(count + 1).min(self.owner.len());
        let mut found = Vec::with_capacity(wanted);
        tree.nearest_n(u, NonZeroUsize::new(wanted)?, &mut found);
        let everything = found.len() == self.owner.len();
        let mut per: Vec<Vec<(f64, usize)>> = vec![Vec::with_capacity(f.k); count];
        let mut farthest: f64 = 0.0;
        for &p in &found {
            let (j, i) = self.owner[p];
            let d = sq_dist(u, &self.scaled[p * self.dim..(p + 1) * self.dim]);
            farthest = farthest.max(d);
            per[j].push((d, i));
        }
        for v in &mut per {
            v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        }
        let floor = farthest * (1.0 - UNFOUND_MARGIN);
        let d_min = per
            .iter()
            .filter_map(|v| v.first())
            .map(|x| x.0)
            .fold(f64::INFINITY, f64::min);
        if !(everything || d_min < floor) {
            return None;
        }
        let inv_h2 = 1.0 / (f.bandwidth * f.bandwidth);
        let kernel = |d: f64| (-(d - d_min) * inv_h2).exp();
        let mut best: Option<(usize, f64)> = None;
        let mut bound: f64 = 0.0;
        for (j, v) in per.iter().enumerate() {
            let need = f.k.min(self.lens[j]);
            let complete = everything || (v.len() >= need && (need == 0 || v[need - 1].0 < floor));
            if complete {
                let score: f64 = v[..need].iter().map(|x| kernel(x.0)).sum();
                if best.is_none_or(|(_, b)| score > b) {
                    best = Some((j, score));
                }
            } else {
                // The i-th nearest is at least min(i-th found, floor) away.
                let upper: f64 = (0..need)
                    .map(|i| kernel(v.get(i).map_or(floor, |x| x.0.min(floor))))
                    .sum();
                bound = bound.max(upper);
            }
        }
        let (j, score) = best?;
        if score > bound {
            per[j].first().map(|&(d, i)| (j, (i, d)))
        } else {
            None
        }
    }
}

/// What the selector picked at one query.
pub(crate) struct Selection {
    /// Sub-policy index.
    pub(crate) index: usize,
    /// Its selection probability (DWL).
    pub(crate) probability: Option<f64>,
    /// Its nearest point to the query, `(index, squared distance)`, when
    /// the selection found it.
    nearest: Option<(usize, f64)>,
}

impl Policy {
    /// The sub-policy the selector picks at `z` (DWL samples with `draw`,
    /// or takes the most probable source without one).
    pub(crate) fn selection(&self, z: &[f64], draw: Option<f64>) -> Result<Selection, Error> {
        check_query(z, self.observation_spec().len())?;
        let mut ubuf = [0.0; MAX_OBS_DIM];
        let u = &mut ubuf[..z.len()];
        self.scales().scale_into(z, u);
        let indices =
            || -> Vec<&PointIndex> { self.sub_policies().iter().map(|s| s.index()).collect() };
        match self.selector() {
            Selector::Single => Ok(Selection {
                index: 0,
                probability: None,
                nearest: None,
            }),
            Selector::Fps(f) => {
                if let Some((index, nearest)) =
                    self.fps_union().and_then(|union| union.select(f, u))
                {
                    return Ok(Selection {
                        index,
                        probability: None,
                        nearest: Some(nearest),
                    });
                }
                let (index, nearest) = f.select(&indices(), u)?;
                Ok(Selection {
                    index,
                    probability: None,
                    nearest,
                })
            }
            Selector::Dwl(d) => {
                let nearest: Vec<Option<(usize, f64)>> =
                    indices().iter().map(|i| i.nearest(u)).collect();
                let sq: Vec<Option<f64>> = nearest.iter().map(|n| n.map(|(_, d)| d)).collect();
                let p = d.probabilities(&sq)?;
                let index = match draw {
                    Some(draw) => DwlSelector::sample(&p, draw),
                    None => DwlSelector::most_probable(&p),
                };
                Ok(Selection {
                    index,
                    probability: Some(p[index]),
                    nearest: nearest[index],
                })
            }
        }
    }

    /// Selects and predicts (see the module documentation).
    pub(crate) fn predict_selected(
        &self,
        z: &[f64],
        draw: Option<f64>,
    ) -> Result<Prediction, Error> {
        let s = self.selection(z, draw)?;
        let sub = &self.sub_policies()[s.index];
        let mut p = match (sub.model(), s.nearest) {
            (Model::Lwr(lwr), Some(nearest)) => {
                let ubuf = lwr.index().scale_query(z);
                lwr.predict_scaled(&ubuf[..z.len()], nearest)?
            }
            _ => sub.predict(z)?,
        };
        p.sub_policy_index = Some(s.index);
        p.selection_probability = s.probability;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{queries_near, trajectory_dataset};
    use crate::{Dataset, KernelScales, LwrPolicy, SubPolicyRole};

    /// Four sub-policies (one empty) over interleaved trajectories: the
    /// union query decides nearly every query near the data, and always as
    /// the per-sub-policy queries do; far queries are decided or left to
    /// them, never decided differently.
    #[test]
    fn the_union_query_decides_as_the_per_sub_policy_queries_do() {
        let data = trajectory_dataset(3000, 4, 5).expect("dataset");
        let scales = KernelScales::from_datasets(&[&data]).expect("scales");
        let part = |keep: &dyn Fn(u64) -> bool| data.filter(|m| keep(m.id / 300));
        let parts = [
            part(&|g| g % 3 == 0),
            part(&|g| g % 3 == 1),
            part(&|g| g % 3 == 2 && g < 6),
            Dataset::new(4, 2).expect("dims"),
        ];
        let subs: Vec<SubPolicy> = parts
            .iter()
            .enumerate()
            .map(|(j, d)| {
                let role = SubPolicyRole::Primitive { feedback: None };
                let lwr = LwrPolicy::fit_with_scales(d.clone(), scales.clone(), 0.03).expect("fit");
                SubPolicy::lwr(&format!("p{j}"), role, lwr)
            })
            .collect();
        let union = FpsUnion::new(&subs).expect("union");
        let indices: Vec<&PointIndex> = subs.iter().map(|s| s.index()).collect();
        let fps = FpsSelector::new(0.05).expect("h");
        let mut u = vec![0.0; 4];
        let mut decided = 0;
        let near = queries_near(&data, 500, 0.03, 9);
        let far = queries_near(&data, 100, 2.0, 10);
        for (k, z) in near.iter().chain(&far).enumerate() {
            scales.scale_into(z, &mut u);
            let (index, nearest) = fps.select(&indices, &u).expect("a choice");
            if let Some(got) = union.select(&fps, &u) {
                // The same sub-policy and nearest distance (which of two
                // duplicate points is "the" nearest does not matter: the
                // LWR prediction settles ties to the lowest index).
                let nearest = nearest.expect("a nearest point");
                assert_eq!((got.0, got.1.1), (index, nearest.1), "query {k}");
                if k < near.len() {
                    decided += 1;
                }
            }
        }
        assert!(decided >= 450, "the union query decided {decided} of 500");
    }
}
