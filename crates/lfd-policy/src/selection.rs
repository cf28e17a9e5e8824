//! Selection and prediction in one pass: the sub-policy the selector picks
//! predicts from the nearest point the selection already found, so an FPS
//! or DWL step makes one tree query fewer than selecting and then
//! predicting separately. Same results as [`Policy::select`] followed by
//! [`crate::SubPolicy::predict`].

use crate::index::PointIndex;
use crate::policy::{Model, Prediction, Selector};
use crate::tree::MAX_OBS_DIM;
use crate::{DwlSelector, Error, Policy, check_query};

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
