//! Exact predictions by brute force: the reference that the KD-tree paths
//! ([`Policy::predict`], [`Policy::predict_sampled`]) are measured against
//! in tests and benches.
//!
//! Every distance is computed to every point of every sub-policy: FPS's `k`
//! nearest per dataset by a full scan, DWL's nearest point per source by a
//! full scan, and the chosen sub-policy's prediction without truncation
//! (LWR) or by scanning every critique-scaled distance (BC). Same rules,
//! same tie-breaks, no tree; cost `O(n)` per query.

use crate::policy::{Model, Prediction, Selector, SubPolicy};
use crate::scaling::sq_dist;
use crate::{DwlSelector, Error, Policy, check_query, fps};

impl SubPolicy {
    /// Predicts with this sub-policy alone, by brute force: exact LWR
    /// ([`crate::LwrPolicy::predict_exact`]) or the BC scan
    /// ([`crate::BcPolicy::predict_brute_force`]).
    pub fn predict_exact(&self, z: &[f64]) -> Result<Prediction, Error> {
        match self.model() {
            Model::Lwr(p) => p.predict_exact(z),
            Model::Bc(p) => p.predict_brute_force(z),
        }
    }

    /// Squared scaled distances from scaled `u` to every point, in order.
    fn sq_distances(&self, u: &[f64]) -> Vec<f64> {
        let index = self.index();
        (0..index.len())
            .map(|i| sq_dist(u, index.point(i)))
            .collect()
    }
}

impl Policy {
    /// [`Policy::predict`] (`draw` `None`) or [`Policy::predict_sampled`]
    /// (`draw` `Some`) by brute force, selection included (see the module
    /// documentation).
    pub fn predict_exact(&self, z: &[f64], draw: Option<f64>) -> Result<Prediction, Error> {
        let (i, probability) = self.select_exact(z, draw)?;
        let mut p = self.sub_policies()[i].predict_exact(z)?;
        p.sub_policy_index = Some(i);
        p.selection_probability = probability;
        Ok(p)
    }

    /// [`Policy::select`] by brute force.
    pub fn select_exact(
        &self,
        z: &[f64],
        draw: Option<f64>,
    ) -> Result<(usize, Option<f64>), Error> {
        check_query(z, self.observation_spec().len())?;
        let mut u = vec![0.0; z.len()];
        self.scales().scale_into(z, &mut u);
        match self.selector() {
            Selector::Single => Ok((0, None)),
            Selector::Fps(f) => {
                let nearest: Vec<Vec<f64>> = self
                    .sub_policies()
                    .iter()
                    .map(|s| {
                        let mut d = s.sq_distances(&u);
                        d.sort_by(f64::total_cmp);
                        d.truncate(f.k);
                        d
                    })
                    .collect();
                let (i, _) =
                    fps::choose(&nearest, f.bandwidth).ok_or_else(|| Error::EmptyDataset {
                        what: "FPS selection (every sub-policy dataset is empty)".into(),
                    })?;
                Ok((i, None))
            }
            Selector::Dwl(d) => {
                let nearest: Vec<Option<f64>> = self
                    .sub_policies()
                    .iter()
                    .map(|s| s.sq_distances(&u).into_iter().reduce(f64::min))
                    .collect();
                let p = d.probabilities(&nearest)?;
                let i = match draw {
                    Some(draw) => DwlSelector::sample(&p, draw),
                    None => DwlSelector::most_probable(&p),
                };
                Ok((i, Some(p[i])))
            }
        }
    }
}
