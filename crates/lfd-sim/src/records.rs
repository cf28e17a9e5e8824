//! The `/policy/step` record: what a runtime logs for each control step of
//! an execution. Defined here, once, until the on-robot runtime (`lfd-run`)
//! exists; its field names are the ones the dataset converter reads
//! (`a`, `support_distance`, `predicting_point_id`, `sub_policy`).

use lfd_policy::SupportClass;
use serde::{Deserialize, Serialize};

/// Topic of the runtime's per-step records.
pub const POLICY_STEP_TOPIC: &str = "/policy/step";
/// Schema name of `/policy/step`.
pub const POLICY_STEP_SCHEMA_NAME: &str = "lfd.PolicyStep";
/// JSON Schema of [`PolicyStepRecord`].
pub const POLICY_STEP_SCHEMA_JSON: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "lfd.PolicyStep",
  "description": "One control step of a policy execution: what the runtime observed, predicted and sent.",
  "type": "object",
  "properties": {
    "step": { "type": "integer", "minimum": 0, "description": "Step index k on the episode's grid t_k = start + round(k * 1e9 / 30) ns." },
    "z": { "type": "array", "items": { "type": "number" }, "description": "Observation, as computed by the task's observation function." },
    "a": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2, "description": "Action sent: v (m/s), omega (rad/s), after the runtime's limits." },
    "a_predicted": { "type": ["array", "null"], "items": { "type": "number" }, "description": "Action the policy predicted, before the limits." },
    "support_distance": { "type": ["number", "null"], "description": "Scaled 1-NN distance of z to the predicting sub-policy's data." },
    "support_class": { "enum": ["black", "dark_blue", "light_blue", null], "description": "Display class of the support distance." },
    "predicting_point_id": { "type": ["integer", "null"], "minimum": 0 },
    "nearest_point_id": { "type": ["integer", "null"], "minimum": 0 },
    "predicting_sq_distance": { "type": ["number", "null"], "description": "l_t: squared scaled distance to the predicting point." },
    "critique_scale": { "type": ["number", "null"], "description": "Critique scale of the predicting point." },
    "sub_policy": { "type": ["string", "null"] },
    "selection_probability": { "type": ["number", "null"] }
  },
  "required": ["step", "z", "a"],
  "additionalProperties": false
}
"#;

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

/// One `/policy/step` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyStepRecord {
    /// Step index on the episode's grid.
    pub step: u64,
    /// Observation.
    pub z: Vec<f64>,
    /// Action sent (v m/s, omega rad/s), after the runtime's limits.
    pub a: Vec<f64>,
    /// Action predicted, before the limits.
    pub a_predicted: Option<Vec<f64>>,
    /// Support distance.
    pub support_distance: Option<f64>,
    /// Support display class.
    pub support_class: Option<SupportClass>,
    /// Predicting point id.
    pub predicting_point_id: Option<u64>,
    /// Nearest point id.
    pub nearest_point_id: Option<u64>,
    /// `l_t`.
    pub predicting_sq_distance: Option<f64>,
    /// Critique scale of the predicting point.
    pub critique_scale: Option<f64>,
    /// Sub-policy name.
    pub sub_policy: Option<String>,
    /// DWL selection probability.
    pub selection_probability: Option<f64>,
}

impl PolicyStepRecord {
    /// The record of step `step` with this observation, sent and predicted
    /// action and prediction.
    pub fn new(
        step: u64,
        z: &[f64],
        a: [f64; 2],
        a_predicted: Option<[f64; 2]>,
        prediction: Option<&PredictionRecord>,
    ) -> Self {
        Self {
            step,
            z: z.to_vec(),
            a: a.to_vec(),
            a_predicted: a_predicted.map(|p| p.to_vec()),
            support_distance: prediction.map(|p| p.support_distance),
            support_class: prediction.map(|p| p.support_class),
            predicting_point_id: prediction.map(|p| p.predicting_point_id),
            nearest_point_id: prediction.map(|p| p.nearest_point_id),
            predicting_sq_distance: prediction.map(|p| p.predicting_sq_distance),
            critique_scale: prediction.map(|p| p.critique_scale),
            sub_policy: prediction.and_then(|p| p.sub_policy.clone()),
            selection_probability: prediction.and_then(|p| p.selection_probability),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_is_json_and_names_every_field() {
        let schema: serde_json::Value =
            serde_json::from_str(POLICY_STEP_SCHEMA_JSON).expect("schema parses");
        let props = schema["properties"].as_object().expect("properties");
        let rec = PolicyStepRecord::new(
            3,
            &[1.0, 0.5, -0.2],
            [0.4, 0.1],
            Some([0.5, 0.1]),
            Some(&PredictionRecord {
                support_distance: 0.02,
                support_class: SupportClass::DarkBlue,
                predicting_point_id: u64::MAX,
                nearest_point_id: 9,
                predicting_sq_distance: 0.0004,
                critique_scale: 1.5,
                sub_policy: Some("demo".into()),
                selection_probability: None,
            }),
        );
        let v = serde_json::to_value(&rec).expect("serializes");
        let obj = v.as_object().expect("object");
        for key in obj.keys() {
            assert!(props.contains_key(key), "schema lacks `{key}`");
        }
        assert_eq!(props.len(), obj.len());
        assert_eq!(v["support_class"], "dark_blue");
        assert_eq!(v["predicting_point_id"].as_u64(), Some(u64::MAX));
        let back: PolicyStepRecord = serde_json::from_value(v).expect("reads back");
        assert_eq!(back, rec);
    }
}
