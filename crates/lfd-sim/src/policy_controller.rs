//! Runs a fitted `lfd-policy` [`Policy`] in the world: predicts from `z`
//! alone and reports how it predicted (support distance and class, the
//! predicting point, its critique scale, the sub-policy).

use lfd_policy::{Policy, SupportClass};
use lfd_rmp::MotionCommand;

use crate::records::PredictionRecord;
use crate::seeded::SeededRng;
use crate::world::{ControlError, ControlInput, ControlOutput, Controller};

/// A [`Controller`] that queries a policy with the observation and nothing
/// else. A DWL policy samples its source from a seeded stream; other
/// policies are deterministic.
#[derive(Debug)]
pub struct PolicyController<'p> {
    policy: &'p Policy,
    draws: Option<SeededRng>,
}

impl<'p> PolicyController<'p> {
    /// Deterministic prediction (a DWL policy uses its most probable source).
    pub fn new(policy: &'p Policy) -> Self {
        Self {
            policy,
            draws: None,
        }
    }

    /// A DWL policy samples its source with uniform draws from `seed`.
    pub fn sampled(policy: &'p Policy, seed: u64) -> Self {
        Self {
            policy,
            draws: Some(SeededRng::new(seed, 0x6477_6c00)),
        }
    }
}

impl Controller for PolicyController<'_> {
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        let prediction = match self.draws.as_mut() {
            Some(rng) => self.policy.predict_sampled(input.z, rng.unit()),
            None => self.policy.predict(input.z),
        }
        .map_err(|e| ControlError {
            message: format!("policy prediction failed: {e}"),
        })?;
        let (v, w) = match prediction.action.as_slice() {
            [v, w] => (*v, *w),
            other => {
                return Err(ControlError {
                    message: format!("policy returned {} action values, expected 2", other.len()),
                });
            }
        };
        let sub = prediction
            .sub_policy
            .and_then(|i| self.policy.sub_policies().get(i))
            .or_else(|| self.policy.sub_policies().first());
        let support_class = sub.map_or(SupportClass::LightBlue, |s| {
            s.support().classify(prediction.support_distance)
        });
        Ok(ControlOutput {
            command: MotionCommand {
                velocity_mps: v,
                turn_radps: w,
            },
            prediction: Some(PredictionRecord {
                support_distance: prediction.support_distance,
                support_class,
                predicting_point_id: prediction.predicting_point_id,
                nearest_point_id: prediction.nearest_point_id,
                predicting_sq_distance: prediction.predicting_sq_distance,
                critique_scale: prediction.predicting_critique_scale,
                sub_policy: sub.map(|s| s.name().to_owned()),
                sub_policy_index: prediction.sub_policy,
                selection_probability: prediction.selection_probability,
            }),
            done: false,
        })
    }

    fn sub_policy_names(&self) -> Vec<String> {
        self.policy
            .sub_policies()
            .iter()
            .map(|s| s.name().to_owned())
            .collect()
    }
}
