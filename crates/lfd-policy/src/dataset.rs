//! Datasets in memory: points with stable ids and where they came from.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::Error;

/// Where a point came from (ALGORITHMS section 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// Recorded while a teacher drove.
    Demonstration,
    /// An executed point that the teacher credited as good.
    PositiveCredit,
    /// A point synthesized by an advice-operator.
    Correction,
}

impl SourceKind {
    /// The name used in manifests and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Demonstration => "demonstration",
            Self::PositiveCredit => "positive_credit",
            Self::Correction => "correction",
        }
    }
}

/// Everything about a point except its vectors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointMeta {
    /// Stable id, derived by the caller from the point's origin.
    pub id: u64,
    /// Source kind.
    pub source: SourceKind,
    /// Teacher who demonstrated or gave the feedback.
    pub teacher: String,
    /// Primitive (sub-policy) label, if any.
    pub primitive: Option<String>,
    /// Critique scale `m` (BC, thesis 3.1): starts at 1, only grows.
    pub critique_scale: f64,
}

impl PointMeta {
    /// A point with critique scale 1 and no primitive label.
    pub fn new(id: u64, source: SourceKind, teacher: &str) -> Self {
        Self {
            id,
            source,
            teacher: teacher.to_owned(),
            primitive: None,
            critique_scale: 1.0,
        }
    }

    /// The same point with a primitive label.
    pub fn with_primitive(mut self, primitive: &str) -> Self {
        self.primitive = Some(primitive.to_owned());
        self
    }
}

/// The observation-action points a policy is fitted on.
///
/// Observations and actions are stored flat, row-major: point `i` has
/// observation `observations()[i*obs_dim .. (i+1)*obs_dim]`. Every value is
/// finite, every id unique, every critique scale finite and >= 1: the
/// constructors refuse anything else, so downstream code need not check.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    obs_dim: usize,
    action_dim: usize,
    obs: Vec<f64>,
    actions: Vec<f64>,
    meta: Vec<PointMeta>,
    by_id: BTreeMap<u64, usize>,
}

/// One step of a critiqued segment: which point predicted it and how far
/// the query was from that point (`l_t`, squared scaled distance, thesis 3.1.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CritiqueStep {
    /// Id of the predicting point.
    pub point_id: u64,
    /// `l_t = (z_t - z_k)^T S (z_t - z_k)`, unscaled by `m`.
    pub sq_distance: f64,
}

/// Parameters of the critique update `m_k += kappa / max(l_t, floor)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CritiqueParams {
    /// `kappa` (thesis: 0.1).
    pub kappa: f64,
    /// Floor on `l_t`, so a step taken exactly at a data point raises its
    /// scale by at most `kappa / floor` (project choice: 1e-4, a hundredth of
    /// the unit range, squared).
    pub sq_distance_floor: f64,
}

impl Default for CritiqueParams {
    fn default() -> Self {
        Self {
            kappa: 0.1,
            sq_distance_floor: 1e-4,
        }
    }
}

/// What a critique changed: per point, the scale before and after, in the
/// order points were first critiqued.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CritiqueReport {
    /// `(point id, scale before, scale after)`.
    pub raised: Vec<(u64, f64, f64)>,
}

impl Dataset {
    /// An empty dataset for vectors of these lengths (both at least 1).
    pub fn new(obs_dim: usize, action_dim: usize) -> Result<Self, Error> {
        if obs_dim == 0 || action_dim == 0 {
            return Err(Error::DimensionMismatch {
                what: "dataset dimensions (observation, action)",
                expected: 1,
                found: 0,
            });
        }
        Ok(Self {
            obs_dim,
            action_dim,
            obs: Vec::new(),
            actions: Vec::new(),
            meta: Vec::new(),
            by_id: BTreeMap::new(),
        })
    }

    /// Adds a point; returns its index. Refuses wrong lengths, non-finite
    /// values, a duplicate id or an invalid critique scale, leaving the
    /// dataset unchanged.
    pub fn push(
        &mut self,
        meta: PointMeta,
        observation: &[f64],
        action: &[f64],
    ) -> Result<usize, Error> {
        if observation.len() != self.obs_dim {
            return Err(Error::DimensionMismatch {
                what: "point observation",
                expected: self.obs_dim,
                found: observation.len(),
            });
        }
        if action.len() != self.action_dim {
            return Err(Error::DimensionMismatch {
                what: "point action",
                expected: self.action_dim,
                found: action.len(),
            });
        }
        for (what, values) in [("observation", observation), ("action", action)] {
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinitePoint {
                    id: meta.id,
                    what,
                    index,
                    value: values[index],
                });
            }
        }
        if !(meta.critique_scale.is_finite() && meta.critique_scale >= 1.0) {
            return Err(Error::InvalidCritiqueScale {
                id: meta.id,
                value: meta.critique_scale,
            });
        }
        if self.by_id.contains_key(&meta.id) {
            return Err(Error::DuplicatePointId { id: meta.id });
        }
        let index = self.meta.len();
        self.by_id.insert(meta.id, index);
        self.obs.extend_from_slice(observation);
        self.actions.extend_from_slice(action);
        self.meta.push(meta);
        Ok(index)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action length.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Observation of point `index` (panics only on a caller's index bug:
    /// indices come from this dataset).
    pub fn observation(&self, index: usize) -> &[f64] {
        &self.obs[index * self.obs_dim..(index + 1) * self.obs_dim]
    }

    /// Action of point `index`.
    pub fn action(&self, index: usize) -> &[f64] {
        &self.actions[index * self.action_dim..(index + 1) * self.action_dim]
    }

    /// Metadata of point `index`.
    pub fn meta(&self, index: usize) -> &PointMeta {
        &self.meta[index]
    }

    /// All metadata, in point order.
    pub fn metas(&self) -> &[PointMeta] {
        &self.meta
    }

    /// All observations, flat row-major.
    pub fn observations(&self) -> &[f64] {
        &self.obs
    }

    /// All actions, flat row-major.
    pub fn actions(&self) -> &[f64] {
        &self.actions
    }

    /// Index of the point with this id.
    pub fn index_of(&self, id: u64) -> Option<usize> {
        self.by_id.get(&id).copied()
    }

    /// The points for which `keep` holds, in order (e.g. one primitive's).
    pub fn filter(&self, mut keep: impl FnMut(&PointMeta) -> bool) -> Self {
        let mut out = Self {
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            obs: Vec::new(),
            actions: Vec::new(),
            meta: Vec::new(),
            by_id: BTreeMap::new(),
        };
        for (i, m) in self.meta.iter().enumerate() {
            if keep(m) {
                out.by_id.insert(m.id, out.meta.len());
                out.obs.extend_from_slice(self.observation(i));
                out.actions.extend_from_slice(self.action(i));
                out.meta.push(m.clone());
            }
        }
        out
    }

    /// Appends every point of `other` (same dimensions, no shared id); on
    /// error nothing is added.
    pub fn extend_from(&mut self, other: &Dataset) -> Result<(), Error> {
        if other.obs_dim != self.obs_dim || other.action_dim != self.action_dim {
            return Err(Error::DimensionMismatch {
                what: "dataset observation length",
                expected: self.obs_dim,
                found: other.obs_dim,
            });
        }
        if let Some(m) = other.meta.iter().find(|m| self.by_id.contains_key(&m.id)) {
            return Err(Error::DuplicatePointId { id: m.id });
        }
        for (i, m) in other.meta.iter().enumerate() {
            self.by_id.insert(m.id, self.meta.len());
            self.obs.extend_from_slice(other.observation(i));
            self.actions.extend_from_slice(other.action(i));
            self.meta.push(m.clone());
        }
        Ok(())
    }

    /// Applies a Binary Critiquing flag to the steps of a segment (thesis
    /// Algorithm 2, lines 11-13): for each step, in order, the predicting
    /// point's scale grows by `kappa / max(l_t, floor)`. Only the predicting
    /// points change. All steps are checked before any scale changes, so a
    /// bad step (unknown id, negative or non-finite distance) changes nothing.
    ///
    /// Replaying the same ordered critiques on the same dataset gives the
    /// same scales bit for bit.
    pub fn apply_critique(
        &mut self,
        steps: &[CritiqueStep],
        params: &CritiqueParams,
    ) -> Result<CritiqueReport, Error> {
        if !(params.kappa.is_finite() && params.kappa > 0.0) {
            return Err(Error::InvalidParameter {
                name: "kappa",
                value: params.kappa,
                reason: "must be finite and positive",
            });
        }
        if !(params.sq_distance_floor.is_finite() && params.sq_distance_floor > 0.0) {
            return Err(Error::InvalidParameter {
                name: "sq_distance_floor",
                value: params.sq_distance_floor,
                reason: "must be finite and positive",
            });
        }
        let mut indices = Vec::with_capacity(steps.len());
        for step in steps {
            let index = self
                .index_of(step.point_id)
                .ok_or(Error::UnknownPointId { id: step.point_id })?;
            if !(step.sq_distance.is_finite() && step.sq_distance >= 0.0) {
                return Err(Error::InvalidParameter {
                    name: "sq_distance",
                    value: step.sq_distance,
                    reason: "must be finite and non-negative",
                });
            }
            indices.push(index);
        }
        let mut report = CritiqueReport::default();
        let mut position: BTreeMap<u64, usize> = BTreeMap::new();
        for (step, index) in steps.iter().zip(indices) {
            let meta = &mut self.meta[index];
            let before = meta.critique_scale;
            let after = before + params.kappa / step.sq_distance.max(params.sq_distance_floor);
            // Saturate instead of overflowing: a scale of f64::MAX already
            // removes the point from every neighbourhood.
            meta.critique_scale = if after.is_finite() { after } else { f64::MAX };
            match position.get(&meta.id) {
                Some(&p) => report.raised[p].2 = meta.critique_scale,
                None => {
                    position.insert(meta.id, report.raised.len());
                    report.raised.push((meta.id, before, meta.critique_scale));
                }
            }
        }
        Ok(report)
    }

    /// Sets one point's critique scale (finite, >= 1), as recorded elsewhere.
    pub fn set_critique_scale(&mut self, id: u64, scale: f64) -> Result<(), Error> {
        let index = self.index_of(id).ok_or(Error::UnknownPointId { id })?;
        if !(scale.is_finite() && scale >= 1.0) {
            return Err(Error::InvalidCritiqueScale { id, value: scale });
        }
        self.meta[index].critique_scale = scale;
        Ok(())
    }

    /// Per action dimension, `max - min` over the points (1 where all values
    /// are equal or the dataset is empty), used to normalize errors.
    pub fn action_ranges(&self) -> Vec<f64> {
        column_ranges(&self.actions, self.action_dim)
    }
}

/// Per column `(max - min)`, 1 where a column is constant or empty.
pub(crate) fn column_ranges(flat: &[f64], dim: usize) -> Vec<f64> {
    let mut lo = vec![f64::INFINITY; dim];
    let mut hi = vec![f64::NEG_INFINITY; dim];
    for row in flat.chunks_exact(dim) {
        for j in 0..dim {
            lo[j] = lo[j].min(row[j]);
            hi[j] = hi[j].max(row[j]);
        }
    }
    lo.iter()
        .zip(&hi)
        .map(|(l, h)| {
            let r = h - l;
            if r.is_finite() && r > 0.0 { r } else { 1.0 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Dataset {
        let mut d = Dataset::new(2, 1).expect("dims");
        d.push(
            PointMeta::new(10, SourceKind::Demonstration, "t"),
            &[0.0, 0.0],
            &[1.0],
        )
        .expect("ok");
        d.push(
            PointMeta::new(11, SourceKind::Correction, "t"),
            &[1.0, 0.0],
            &[2.0],
        )
        .expect("ok");
        d
    }

    #[test]
    fn push_refuses_bad_points_and_changes_nothing() {
        let mut d = small();
        let before = d.clone();
        let m = |id| PointMeta::new(id, SourceKind::Demonstration, "t");
        assert!(matches!(
            d.push(m(10), &[0.0, 1.0], &[0.0]),
            Err(Error::DuplicatePointId { id: 10 })
        ));
        assert!(matches!(
            d.push(m(12), &[0.0], &[0.0]),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            d.push(m(12), &[0.0, f64::NAN], &[0.0]),
            Err(Error::NonFinitePoint { index: 1, .. })
        ));
        assert!(matches!(
            d.push(m(12), &[0.0, 0.0], &[f64::INFINITY]),
            Err(Error::NonFinitePoint { what: "action", .. })
        ));
        let mut low = m(12);
        low.critique_scale = 0.5;
        assert!(matches!(
            d.push(low, &[0.0, 0.0], &[0.0]),
            Err(Error::InvalidCritiqueScale { .. })
        ));
        assert_eq!(d, before);
    }

    #[test]
    fn critique_raises_only_the_predicting_points() {
        let mut d = small();
        let report = d
            .apply_critique(
                &[
                    CritiqueStep {
                        point_id: 11,
                        sq_distance: 0.5,
                    },
                    CritiqueStep {
                        point_id: 11,
                        sq_distance: 0.0,
                    },
                ],
                &CritiqueParams::default(),
            )
            .expect("valid");
        assert_eq!(d.meta(0).critique_scale, 1.0);
        let expected = 1.0 + 0.1 / 0.5 + 0.1 / 1e-4;
        assert!((d.meta(1).critique_scale - expected).abs() < 1e-9);
        assert_eq!(report.raised.len(), 1);
        assert_eq!(report.raised[0].0, 11);
        // An unknown id anywhere in the list changes nothing.
        let before = d.clone();
        let err = d.apply_critique(
            &[
                CritiqueStep {
                    point_id: 10,
                    sq_distance: 0.1,
                },
                CritiqueStep {
                    point_id: 99,
                    sq_distance: 0.1,
                },
            ],
            &CritiqueParams::default(),
        );
        assert!(matches!(err, Err(Error::UnknownPointId { id: 99 })));
        assert_eq!(d, before);
    }

    #[test]
    fn filter_and_extend_keep_ids_and_refuse_duplicates() {
        let d = small();
        let corrections = d.filter(|m| m.source == SourceKind::Correction);
        assert_eq!(corrections.len(), 1);
        assert_eq!(corrections.index_of(11), Some(0));
        let mut all = d.filter(|m| m.source == SourceKind::Demonstration);
        all.extend_from(&corrections).expect("disjoint");
        assert_eq!(all.len(), 2);
        assert!(matches!(
            all.extend_from(&corrections),
            Err(Error::DuplicatePointId { id: 11 })
        ));
    }
}
