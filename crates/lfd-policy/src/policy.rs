//! The composite policy: sub-policies, a selector, and one prediction type.

use lfd_task::{ActionSpec, ObservationSpec, Task};
use serde::{Deserialize, Serialize};

use crate::index::PointIndex;
use crate::selection::FpsUnion;
use crate::support::SupportStats;
use crate::{
    BcPolicy, Dataset, DwlSelector, Error, FpsSelector, KernelScales, LwrPolicy, SubPolicyRole,
};

/// What a prediction returns, whatever produced it.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The action, one value per action dimension; always finite.
    pub action: Vec<f64>,
    /// Scaled Euclidean distance from the query to the nearest point of the
    /// predicting sub-policy's dataset (the support of thesis 2.3.2.1).
    pub support_distance: f64,
    /// Id of that nearest point.
    pub nearest_point_id: u64,
    /// Id of the predicting point: the nearest for LWR, the critique-scaled
    /// nearest for BC.
    pub predicting_point_id: u64,
    /// `l_t`: squared scaled distance to the predicting point, unscaled by
    /// its critique scale (the input of a BC critique).
    pub predicting_sq_distance: f64,
    /// Critique scale of the predicting point.
    pub critique_scale: f64,
    /// Index of the sub-policy that predicted (in a [`Policy`]).
    pub sub_policy_index: Option<usize>,
    /// Probability with which that sub-policy was selected (DWL only).
    pub selection_probability: Option<f64>,
}

/// The four policy kinds a bundle can hold, one per feedback mechanism of
/// the thesis. The kind decides which feedback a policy can use and where
/// it goes (ALGORITHMS sections 3, 5, 8, 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyKind {
    /// One LWR policy; corrections and positive credit add points (A-OPI,
    /// chapter 5).
    Lwr,
    /// Critique-scaled 1-NN; critiques raise the predicting points' scales
    /// (Binary Critiquing, chapter 3).
    Bc,
    /// One LWR sub-policy per primitive plus feedback sub-policies, selected
    /// by summed kernel values (Feedback for Policy Scaffolding, chapter 6).
    Fps,
    /// One LWR sub-policy per data source, sampled by learned weights
    /// (Demonstration Weight Learning, chapter 7).
    Dwl,
}

impl PolicyKind {
    /// Every kind, in manifest order.
    pub const ALL: [PolicyKind; 4] = [Self::Lwr, Self::Bc, Self::Fps, Self::Dwl];

    /// Name as manifests and command lines spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Lwr => "lwr",
            Self::Bc => "bc",
            Self::Fps => "fps",
            Self::Dwl => "dwl",
        }
    }

    /// The kind of this name, if it is one.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// The known names, comma-separated (for error messages).
    pub fn known() -> String {
        Self::ALL.map(Self::as_str).join(", ")
    }

    /// Whether a policy of this kind uses critiques (only `bc`).
    pub fn uses_critique(self) -> bool {
        self == Self::Bc
    }

    /// Whether a policy of this kind uses corrections and positive credit
    /// (every kind but `bc`).
    pub fn uses_points(self) -> bool {
        self != Self::Bc
    }
}

/// `lwr`: what a bundle, a training set or a fit report that predates
/// policy kinds holds.
impl Default for PolicyKind {
    fn default() -> Self {
        Self::Lwr
    }
}

impl std::fmt::Display for PolicyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for PolicyKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::parse(s)
            .ok_or_else(|| format!("unknown policy kind `{s}` (known: {})", PolicyKind::known()))
    }
}

/// What a running policy is, in the words feedback needs: its kind and,
/// per sub-policy, the name the runtime logs, the role, the method and the
/// support statistics (FPS routing's `mu + 5 sigma`). The runtime writes it
/// into each execution log's `lfd.run` metadata (key `policy`, as JSON), the
/// converter carries it into the steps dataset, and `lfd apply` and the
/// review page read it back, so a dataset alone says how its executions'
/// feedback is routed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySummary {
    /// The kind.
    pub kind: PolicyKind,
    /// Sub-policies in the policy's order (`sub_policy_index` indexes it).
    pub sub_policies: Vec<SubPolicySummary>,
}

/// One sub-policy of a [`PolicySummary`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubPolicySummary {
    /// Name, as `/policy/step` logs it in `sub_policy`.
    pub name: String,
    /// Role.
    pub role: SubPolicyRole,
    /// Method.
    pub method: Method,
    /// Points in its dataset.
    pub points: usize,
    /// Support statistics of its dataset.
    pub support: SupportStats,
}

/// The regression method of a sub-policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Locally weighted regression.
    Lwr,
    /// Critique-scaled 1-NN (Binary Critiquing).
    BcNearest,
}

#[derive(Debug)]
pub(crate) enum Model {
    Lwr(LwrPolicy),
    Bc(BcPolicy),
}

/// One sub-policy: a name, a role and a fitted model.
#[derive(Debug)]
pub struct SubPolicy {
    name: String,
    role: SubPolicyRole,
    model: Model,
}

impl SubPolicy {
    /// An LWR sub-policy.
    pub fn lwr(name: &str, role: SubPolicyRole, policy: LwrPolicy) -> Self {
        Self {
            name: name.to_owned(),
            role,
            model: Model::Lwr(policy),
        }
    }

    /// A BC sub-policy.
    pub fn bc(name: &str, role: SubPolicyRole, policy: BcPolicy) -> Self {
        Self {
            name: name.to_owned(),
            role,
            model: Model::Bc(policy),
        }
    }

    /// Name (`turn_left`, `demo`, `feedback_c`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Role.
    pub fn role(&self) -> SubPolicyRole {
        self.role
    }

    /// Method.
    pub fn method(&self) -> Method {
        match self.model {
            Model::Lwr(_) => Method::Lwr,
            Model::Bc(_) => Method::BcNearest,
        }
    }

    pub(crate) fn model(&self) -> &Model {
        &self.model
    }

    pub(crate) fn index(&self) -> &PointIndex {
        match &self.model {
            Model::Lwr(p) => p.index(),
            Model::Bc(p) => p.index(),
        }
    }

    /// The dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.index().dataset
    }

    /// Kernel scales.
    pub fn scales(&self) -> &KernelScales {
        &self.index().scales
    }

    /// Support statistics of the dataset.
    pub fn support(&self) -> &SupportStats {
        match &self.model {
            Model::Lwr(p) => p.support(),
            Model::Bc(p) => p.support(),
        }
    }

    /// LWR bandwidth (none for BC).
    pub fn bandwidth(&self) -> Option<f64> {
        match &self.model {
            Model::Lwr(p) => Some(p.bandwidth()),
            Model::Bc(_) => None,
        }
    }

    /// Predicts with this sub-policy alone.
    pub fn predict(&self, z: &[f64]) -> Result<Prediction, Error> {
        match &self.model {
            Model::Lwr(p) => p.predict(z),
            Model::Bc(p) => p.predict(z),
        }
    }
}

/// How a policy chooses the sub-policy that predicts.
#[derive(Debug, Clone, PartialEq)]
pub enum Selector {
    /// One sub-policy, always.
    Single,
    /// FPS: largest summed kernel values.
    Fps(FpsSelector),
    /// DWL: sampled by weight and kernelized distance.
    Dwl(DwlSelector),
}

/// A policy for one task: sub-policies sharing one kernel scaling, and a
/// selector. This is what a bundle holds.
#[derive(Debug)]
pub struct Policy {
    task_name: String,
    task_version: u32,
    observation_spec: ObservationSpec,
    action_spec: ActionSpec,
    scales: KernelScales,
    sub_policies: Vec<SubPolicy>,
    selector: Selector,
    /// FPS only: every sub-policy's points in one tree (one query per step
    /// instead of one per sub-policy; see `selection`).
    fps_union: Option<FpsUnion>,
}

impl Policy {
    /// A policy for `task`. Checks that there is at least one sub-policy,
    /// that every sub-policy's dimensions match the task, that they share
    /// the same kernel scales, and that the selector fits them (a single
    /// selector needs exactly one sub-policy, DWL one weight per source).
    pub fn new(
        task: &dyn Task,
        sub_policies: Vec<SubPolicy>,
        selector: Selector,
    ) -> Result<Self, Error> {
        Self::from_parts(
            task.name().to_owned(),
            task.version(),
            task.observation_spec(),
            task.action_spec(),
            sub_policies,
            selector,
        )
    }

    /// A `dwl` policy of its source `name` alone (weight 1, this policy's
    /// selection parameters): thesis Table 7.2's "Source" policies, each
    /// the policy of one source's data. Errors for another kind or a source
    /// the policy does not have.
    pub fn dwl_source_alone(self, name: &str) -> Result<Self, Error> {
        let Selector::Dwl(dwl) = &self.selector else {
            return Err(Error::Manifest {
                reason: format!("a `{}` policy has no sources", self.kind()),
            });
        };
        let params = dwl.params;
        let names: Vec<String> = self.sub_policies.iter().map(|s| s.name.clone()).collect();
        let Some(sub) = self.sub_policies.into_iter().find(|s| s.name == name) else {
            return Err(Error::Manifest {
                reason: format!("no source `{name}` (the policy has {})", names.join(", ")),
            });
        };
        Self::from_parts(
            self.task_name,
            self.task_version,
            self.observation_spec,
            self.action_spec,
            vec![sub],
            Selector::Dwl(DwlSelector::new(1, params)?),
        )
    }

    pub(crate) fn from_parts(
        task_name: String,
        task_version: u32,
        observation_spec: ObservationSpec,
        action_spec: ActionSpec,
        sub_policies: Vec<SubPolicy>,
        selector: Selector,
    ) -> Result<Self, Error> {
        let inconsistent = |reason: String| Err(Error::Manifest { reason });
        let Some(first) = sub_policies.first() else {
            return inconsistent("a policy needs at least one sub-policy".into());
        };
        let scales = first.scales().clone();
        for (i, s) in sub_policies.iter().enumerate() {
            if s.dataset().obs_dim() != observation_spec.len() {
                return Err(Error::DimensionMismatch {
                    what: "sub-policy observation length vs task",
                    expected: observation_spec.len(),
                    found: s.dataset().obs_dim(),
                });
            }
            if s.dataset().action_dim() != action_spec.len() {
                return Err(Error::DimensionMismatch {
                    what: "sub-policy action length vs task",
                    expected: action_spec.len(),
                    found: s.dataset().action_dim(),
                });
            }
            if *s.scales() != scales {
                return inconsistent(format!(
                    "sub-policy {i} (`{}`) has different kernel scales",
                    s.name
                ));
            }
            let count = sub_policies.len();
            let target = match s.role {
                SubPolicyRole::Primitive { feedback: Some(f) } => Some(f),
                SubPolicyRole::Feedback { primitive } => Some(primitive),
                _ => None,
            };
            if let Some(t) = target.filter(|t| *t >= count) {
                return Err(Error::UnknownSubPolicy { index: t, count });
            }
        }
        match &selector {
            Selector::Single if sub_policies.len() != 1 => {
                return inconsistent(format!(
                    "a single selector needs 1 sub-policy, found {}",
                    sub_policies.len()
                ));
            }
            Selector::Fps(f) => f.validate()?,
            Selector::Dwl(d) => {
                d.validate()?;
                if d.log_weights.len() != sub_policies.len() {
                    return inconsistent(format!(
                        "DWL has {} weights for {} sources",
                        d.log_weights.len(),
                        sub_policies.len()
                    ));
                }
            }
            Selector::Single => {}
        }
        for (i, s) in sub_policies.iter().enumerate() {
            let role_fits = matches!(
                (&selector, s.role),
                (Selector::Single, SubPolicyRole::Single)
                    | (Selector::Fps(_), SubPolicyRole::Primitive { .. })
                    | (Selector::Fps(_), SubPolicyRole::Feedback { .. })
                    | (Selector::Dwl(_), SubPolicyRole::Source)
            );
            if !role_fits {
                return inconsistent(format!(
                    "sub-policy {i} (`{}`) has role {:?}, which this selector does not use",
                    s.name, s.role
                ));
            }
            if !matches!(selector, Selector::Single) && s.method() != Method::Lwr {
                return inconsistent(format!(
                    "sub-policy {i} (`{}`) is {:?}: FPS and DWL sub-policies are LWR",
                    s.name,
                    s.method()
                ));
            }
        }
        let fps_union = match selector {
            Selector::Fps(_) if sub_policies.len() > 1 => Some(FpsUnion::new(&sub_policies)?),
            _ => None,
        };
        Ok(Self {
            task_name,
            task_version,
            observation_spec,
            action_spec,
            scales,
            sub_policies,
            selector,
            fps_union,
        })
    }

    pub(crate) fn fps_union(&self) -> Option<&FpsUnion> {
        self.fps_union.as_ref()
    }

    /// Task name.
    pub fn task_name(&self) -> &str {
        &self.task_name
    }

    /// Task version.
    pub fn task_version(&self) -> u32 {
        self.task_version
    }

    /// Observation spec the policy was fitted with.
    pub fn observation_spec(&self) -> &ObservationSpec {
        &self.observation_spec
    }

    /// Action spec and limits.
    pub fn action_spec(&self) -> &ActionSpec {
        &self.action_spec
    }

    /// Shared kernel scales.
    pub fn scales(&self) -> &KernelScales {
        &self.scales
    }

    /// Sub-policies, in order.
    pub fn sub_policies(&self) -> &[SubPolicy] {
        &self.sub_policies
    }

    /// The selector.
    pub fn selector(&self) -> &Selector {
        &self.selector
    }

    /// The policy's kind, from its selector and methods (checked at
    /// construction: every policy is exactly one kind).
    pub fn kind(&self) -> PolicyKind {
        match (&self.selector, self.sub_policies[0].method()) {
            (Selector::Single, Method::Lwr) => PolicyKind::Lwr,
            (Selector::Single, Method::BcNearest) => PolicyKind::Bc,
            (Selector::Fps(_), _) => PolicyKind::Fps,
            (Selector::Dwl(_), _) => PolicyKind::Dwl,
        }
    }

    /// Kind and sub-policies, as execution logs record them.
    pub fn summary(&self) -> PolicySummary {
        PolicySummary {
            kind: self.kind(),
            sub_policies: self
                .sub_policies
                .iter()
                .map(|s| SubPolicySummary {
                    name: s.name.clone(),
                    role: s.role,
                    method: s.method(),
                    points: s.dataset().len(),
                    support: *s.support(),
                })
                .collect(),
        }
    }

    /// Replaces the DWL selector state (after a weight update).
    pub fn set_dwl(&mut self, dwl: DwlSelector) -> Result<(), Error> {
        dwl.validate()?;
        if dwl.log_weights.len() != self.sub_policies.len() {
            return Err(Error::DimensionMismatch {
                what: "DWL weights",
                expected: self.sub_policies.len(),
                found: dwl.log_weights.len(),
            });
        }
        self.selector = Selector::Dwl(dwl);
        Ok(())
    }

    /// Predicts deterministically: a DWL policy uses its most probable source.
    pub fn predict(&self, z: &[f64]) -> Result<Prediction, Error> {
        self.predict_inner(z, None)
    }

    /// Predicts; a DWL policy samples its source with the uniform `draw` in
    /// [0, 1) (the caller owns the random stream, so runs can be replayed).
    /// Other selectors ignore `draw`.
    pub fn predict_sampled(&self, z: &[f64], draw: f64) -> Result<Prediction, Error> {
        self.predict_inner(z, Some(draw))
    }

    /// The sub-policy the selector picks at `z`, and its selection
    /// probability for DWL.
    pub fn select(&self, z: &[f64], draw: Option<f64>) -> Result<(usize, Option<f64>), Error> {
        let s = self.selection(z, draw)?;
        Ok((s.index, s.probability))
    }

    fn predict_inner(&self, z: &[f64], draw: Option<f64>) -> Result<Prediction, Error> {
        self.predict_selected(z, draw)
    }
}
