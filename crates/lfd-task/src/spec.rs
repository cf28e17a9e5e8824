//! Observation and action specifications, as recorded in bundles.

use serde::{Deserialize, Serialize};

/// Control period of every task in this project: 30 Hz (thesis, all chapters).
pub const CONTROL_PERIOD_S: f64 = 1.0 / 30.0;

/// One observation dimension.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationDim {
    /// Name, stable across versions of the task (`goal_distance_sq`).
    pub name: String,
    /// SI unit (`m^2`, `rad`, `m/s`).
    pub unit: String,
}

/// The observation vector's layout: names and units in order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationSpec {
    /// Dimensions in the order the observation vector holds them.
    pub dims: Vec<ObservationDim>,
}

impl ObservationSpec {
    /// A spec from `(name, unit)` pairs.
    pub fn from_pairs(pairs: &[(&str, &str)]) -> Self {
        Self {
            dims: pairs
                .iter()
                .map(|(name, unit)| ObservationDim {
                    name: (*name).to_owned(),
                    unit: (*unit).to_owned(),
                })
                .collect(),
        }
    }

    /// Number of dimensions.
    pub fn len(&self) -> usize {
        self.dims.len()
    }

    /// Whether the spec has no dimension.
    pub fn is_empty(&self) -> bool {
        self.dims.is_empty()
    }
}

/// One action dimension: what it is, its limits, and its accelerations.
///
/// `standard_accel` and `max_accel` are in `unit` per second (m/s^2 for a
/// speed in m/s). Advice-operators use `standard_accel * dt` as their static
/// step and clamp every synthesized action to within `max_accel * dt` of the
/// executed one (thesis 4.2.1, 4.2.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionDim {
    /// Name (`v`, `omega`).
    pub name: String,
    /// SI unit (`m/s`, `rad/s`).
    pub unit: String,
    /// Lowest allowed value, in `unit`.
    pub min: f64,
    /// Highest allowed value, in `unit`.
    pub max: f64,
    /// A typical acceleration, in `unit`/s.
    pub standard_accel: f64,
    /// The largest acceleration the robot can follow, in `unit`/s.
    pub max_accel: f64,
}

/// The action space: dimensions in order and the control period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    /// Dimensions in the order action vectors hold them.
    pub dims: Vec<ActionDim>,
    /// Control period, s.
    pub control_period_s: f64,
}

/// Why an action spec is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("action dimension `{dim}`: {reason}")]
pub struct ActionSpecError {
    /// Dimension name.
    pub dim: String,
    /// What is wrong.
    pub reason: &'static str,
}

impl ActionSpec {
    /// Number of action dimensions.
    pub fn len(&self) -> usize {
        self.dims.len()
    }

    /// Whether there is no action dimension.
    pub fn is_empty(&self) -> bool {
        self.dims.is_empty()
    }

    /// Index of the dimension with this name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.dims.iter().position(|d| d.name == name)
    }

    /// Checks that limits are finite and ordered and accelerations positive.
    pub fn validate(&self) -> Result<(), ActionSpecError> {
        let fail = |dim: &ActionDim, reason| {
            Err(ActionSpecError {
                dim: dim.name.clone(),
                reason,
            })
        };
        if !(self.control_period_s.is_finite() && self.control_period_s > 0.0) {
            return Err(ActionSpecError {
                dim: String::new(),
                reason: "control period must be finite and positive",
            });
        }
        for dim in &self.dims {
            if !(dim.min.is_finite() && dim.max.is_finite()) {
                return fail(dim, "limits must be finite");
            }
            if dim.min > dim.max {
                return fail(dim, "min exceeds max");
            }
            if !(dim.standard_accel.is_finite() && dim.standard_accel > 0.0) {
                return fail(dim, "standard_accel must be finite and positive");
            }
            if !(dim.max_accel.is_finite() && dim.max_accel >= dim.standard_accel) {
                return fail(dim, "max_accel must be finite and at least standard_accel");
            }
        }
        Ok(())
    }

    /// Clamps each value of `action` into its dimension's limits; a NaN
    /// becomes the value in the range closest to zero (a stop). Extra values
    /// beyond the spec's dimensions are left alone.
    pub fn clamp(&self, action: &mut [f64]) {
        for (value, dim) in action.iter_mut().zip(&self.dims) {
            if value.is_nan() {
                *value = 0.0_f64.clamp(dim.min, dim.max);
            } else {
                *value = value.clamp(dim.min, dim.max);
            }
        }
    }
}

/// The `(v, omega)` action space shared by positioning and trajectory
/// following on the Segway RMP.
pub(crate) fn differential_drive_action_spec() -> ActionSpec {
    ActionSpec {
        dims: vec![
            ActionDim {
                name: "v".into(),
                unit: "m/s".into(),
                min: -1.2,
                max: 1.2,
                standard_accel: 0.5,
                max_accel: 1.0,
            },
            ActionDim {
                name: "omega".into(),
                unit: "rad/s".into(),
                min: -1.5,
                max: 1.5,
                standard_accel: 1.5,
                max_accel: 3.0,
            },
        ],
        control_period_s: CONTROL_PERIOD_S,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ActionSpec {
        ActionSpec {
            dims: vec![ActionDim {
                name: "v".into(),
                unit: "m/s".into(),
                min: 0.2,
                max: 1.0,
                standard_accel: 0.5,
                max_accel: 1.0,
            }],
            control_period_s: CONTROL_PERIOD_S,
        }
    }

    #[test]
    fn clamp_holds_limits_and_turns_nan_into_the_value_nearest_zero() {
        let s = spec();
        let mut a = [f64::NAN];
        s.clamp(&mut a);
        assert_eq!(a, [0.2]);
        let mut a = [f64::INFINITY];
        s.clamp(&mut a);
        assert_eq!(a, [1.0]);
        let mut a = [0.5];
        s.clamp(&mut a);
        assert_eq!(a, [0.5]);
    }

    #[test]
    fn validate_names_the_bad_dimension() {
        let mut s = spec();
        s.dims[0].max_accel = 0.1;
        let err = s.validate().expect_err("max below standard");
        assert_eq!(err.dim, "v");
    }
}
