//! How a policy predicted a step ([`PredictionRecord`], kept in the world's
//! trace with its support class for review pages). The log's own record of
//! it is `/policy/step` (`lfd_log::execution`), written by the runtime.

use lfd_policy::SupportClass;
use serde::{Deserialize, Serialize};

/// How a policy made one prediction: what `/policy/step` records beside
/// `z` and `a`, and what a review page colours the path by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionRecord {
    /// Scaled Euclidean distance from the query to the nearest point of the
    /// predicting sub-policy's dataset.
    pub support_distance: f64,
    /// Display class of that distance under the sub-policy's support stats.
    pub support_class: SupportClass,
    /// Id of the predicting point (nearest for LWR, critique-scaled nearest
    /// for BC).
    pub predicting_point_id: u64,
    /// Id of the nearest point.
    pub nearest_point_id: u64,
    /// `l_t`, squared scaled distance to the predicting point.
    pub predicting_sq_distance: f64,
    /// Critique scale of the predicting point.
    pub critique_scale: f64,
    /// Name of the sub-policy that predicted.
    pub sub_policy: Option<String>,
    /// Its index in the policy.
    pub sub_policy_index: Option<usize>,
    /// DWL selection probability, when a source was sampled.
    pub selection_probability: Option<f64>,
}

impl PredictionRecord {
    /// The prediction as `lfd-feedback` needs it to apply annotations.
    pub fn to_feedback(&self) -> lfd_feedback::PredictionInfo {
        lfd_feedback::PredictionInfo {
            predicting_point_id: self.predicting_point_id,
            support_distance: self.support_distance,
            predicting_sq_distance: Some(self.predicting_sq_distance),
            sub_policy: self.sub_policy.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_record_converts_for_feedback() {
        let p = PredictionRecord {
            support_distance: 0.02,
            support_class: SupportClass::DarkBlue,
            predicting_point_id: u64::MAX,
            nearest_point_id: 9,
            predicting_sq_distance: 0.0004,
            critique_scale: 1.5,
            sub_policy: Some("demo".into()),
            sub_policy_index: Some(0),
            selection_probability: None,
        };
        let f = p.to_feedback();
        assert_eq!(f.predicting_point_id, u64::MAX);
        assert_eq!(f.critique_sq_distance(), 0.0004);
        assert_eq!(f.sub_policy.as_deref(), Some("demo"));
        let json = serde_json::to_value(&p).expect("serializes");
        assert_eq!(json["support_class"], "dark_blue");
    }
}
