//! Where feedback points go when a policy has several datasets: FPS
//! routing (thesis 6.1.3.2; ALGORITHMS section 8) and DWL sources (thesis
//! 7.1; ALGORITHMS section 9).

use lfd_policy::{PolicySummary, SourceKind, SubPolicyRole, SupportStats, fps_route};

use crate::Error;
use crate::apply::NewPoint;

/// One sub-policy of an FPS policy, as routing needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct FpsSubPolicy {
    /// Name, as the runtime logs it in `sub_policy`.
    pub name: String,
    /// Primitive (with its feedback sub-policy, once phase 2 began) or
    /// feedback sub-policy.
    pub role: SubPolicyRole,
    /// Support statistics of its dataset (`mu`, `sigma`).
    pub support: SupportStats,
}

/// Routes feedback points to the dataset they belong in: a point whose step
/// a primitive predicted goes to that primitive's dataset if the prediction
/// was strongly supported (`l < mu_j + 5 sigma_j`), otherwise to the
/// primitive's feedback dataset; a point a feedback policy predicted goes
/// to that feedback dataset. The rule itself is the policy core's
/// [`fps_route`]; this adds the lookup by logged name.
#[derive(Debug, Clone, PartialEq)]
pub struct FpsRouter {
    subs: Vec<FpsSubPolicy>,
    roles: Vec<SubPolicyRole>,
    supports: Vec<SupportStats>,
}

impl FpsRouter {
    /// A router over these sub-policies, in the policy's order.
    pub fn new(subs: Vec<FpsSubPolicy>) -> Self {
        let roles = subs.iter().map(|s| s.role).collect();
        let supports = subs.iter().map(|s| s.support).collect();
        Self {
            subs,
            roles,
            supports,
        }
    }

    /// A router over the sub-policies of a running policy, as its
    /// execution log recorded them.
    pub fn from_summary(summary: &PolicySummary) -> Self {
        Self::new(
            summary
                .sub_policies
                .iter()
                .map(|s| FpsSubPolicy {
                    name: s.name.clone(),
                    role: s.role,
                    support: s.support,
                })
                .collect(),
        )
    }

    /// Name of the dataset `point` goes to. As [`Self::route`], except that
    /// a weakly supported point predicted by a primitive that has no
    /// feedback sub-policy yet goes to the one it will have:
    /// [`fps_feedback_name`] of the primitive (phase 2 begins with an empty
    /// feedback dataset per primitive, thesis 6.1.3; an empty dataset cannot
    /// be a sub-policy, so it is created by its first point).
    pub fn route_name(&self, point: &NewPoint) -> Result<String, Error> {
        let index = self.route(point)?;
        let sub = &self.subs[index];
        let weak = point
            .origin
            .prediction
            .as_ref()
            .is_some_and(|p| !sub.support.is_strongly_supported(p.support_distance));
        Ok(match sub.role {
            SubPolicyRole::Primitive { feedback: None } if weak => fps_feedback_name(&sub.name),
            _ => sub.name.clone(),
        })
    }

    /// The sub-policies.
    pub fn sub_policies(&self) -> &[FpsSubPolicy] {
        &self.subs
    }

    /// Index (in the router's order) of the dataset `point` goes to. A
    /// point without a prediction record, or predicted by a sub-policy the
    /// router does not know, is an error; a prediction without a sub-policy
    /// name is accepted only when there is exactly one sub-policy.
    pub fn route(&self, point: &NewPoint) -> Result<usize, Error> {
        let unknown = |name: &str| Error::UnknownSubPolicy {
            point_id: point.id,
            name: name.to_owned(),
            known: self
                .subs
                .iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        };
        let Some(prediction) = &point.origin.prediction else {
            return Err(unknown("<no prediction record>"));
        };
        let index = match &prediction.sub_policy {
            Some(name) => self
                .subs
                .iter()
                .position(|s| &s.name == name)
                .ok_or_else(|| unknown(name))?,
            None if self.subs.len() == 1 => 0,
            None => return Err(unknown("<none>")),
        };
        fps_route(
            &self.roles,
            &self.supports,
            index,
            prediction.support_distance,
        )
        .map_err(|source| Error::Policy {
            what: "FPS routing",
            source,
        })
    }

    /// [`Self::route`] for every point, in order.
    pub fn route_all(&self, points: &[NewPoint]) -> Result<Vec<usize>, Error> {
        points.iter().map(|p| self.route(p)).collect()
    }
}

/// Name of the FPS feedback sub-policy of a primitive: `feedback:<primitive>`.
pub fn fps_feedback_name(primitive: &str) -> String {
    format!("{FPS_FEEDBACK_PREFIX}{primitive}")
}

/// Prefix of an FPS feedback sub-policy's name.
pub const FPS_FEEDBACK_PREFIX: &str = "feedback:";

/// Sub-policy name of the demonstration source in DWL.
pub const DWL_DEMONSTRATION: &str = "demo";
/// Sub-policy name of the positive-credit source (thesis: FeedbackP).
pub const DWL_POSITIVE_CREDIT: &str = "feedback_p";
/// Sub-policy name of the correction source (thesis: FeedbackC).
pub const DWL_CORRECTION: &str = "feedback_c";

/// A DWL data source: each has its own dataset, policy and weight.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum DwlSource {
    /// Demonstrations, of one teacher when sources are split by teacher.
    Demonstration {
        /// The teacher, when demonstrations are split by teacher.
        teacher: Option<String>,
    },
    /// Positive credit (FeedbackP).
    PositiveCredit,
    /// Corrections (FeedbackC).
    Correction,
}

impl DwlSource {
    /// The source of a point of this kind and teacher. With
    /// `split_demonstrations_by_teacher`, each demonstration teacher is its
    /// own source (thesis 7.1: "a demonstration teacher"); feedback sources
    /// are by feedback type whoever gave it.
    pub fn of(source: SourceKind, teacher: &str, split_demonstrations_by_teacher: bool) -> Self {
        match source {
            SourceKind::Demonstration => Self::Demonstration {
                teacher: split_demonstrations_by_teacher.then(|| teacher.to_owned()),
            },
            SourceKind::PositiveCredit => Self::PositiveCredit,
            SourceKind::Correction => Self::Correction,
        }
    }

    /// The source of a new feedback point.
    pub fn of_point(point: &NewPoint) -> Self {
        Self::of(point.source, &point.teacher, false)
    }

    /// Sub-policy name: `demo` (or `demo:<teacher>`), `feedback_p`, `feedback_c`.
    pub fn name(&self) -> String {
        match self {
            Self::Demonstration { teacher: None } => DWL_DEMONSTRATION.to_owned(),
            Self::Demonstration { teacher: Some(t) } => format!("{DWL_DEMONSTRATION}:{t}"),
            Self::PositiveCredit => DWL_POSITIVE_CREDIT.to_owned(),
            Self::Correction => DWL_CORRECTION.to_owned(),
        }
    }

    /// Position of this source among a policy's sub-policy names.
    pub fn index_in(&self, names: &[&str]) -> Option<usize> {
        let name = self.name();
        names.iter().position(|n| *n == name)
    }
}
