//! Test support written once for the workspace's tests (a dev-dependency
//! only): JSON Schema validation of what our programs write (log records,
//! annotation and operator-set files, pipeline files) against the schemas
//! under `schemas/`, by the `jsonschema` crate (draft 2020-12), instead of
//! a hand-written validator per crate; and policy bundles fitted the way
//! `lfd fit` and `lfd export` fit them ([`bundles`]); scratch directories
//! ([`ScratchDir`]).
//!
//! It never resolves a remote reference: the schemas are self-contained and
//! the crate's network and file resolvers are compiled out.

pub mod bundles;
pub mod foxglove;
mod scratch;

pub use scratch::ScratchDir;

use serde_json::Value;

/// A compiled schema.
#[derive(Debug)]
pub struct Schema {
    validator: jsonschema::Validator,
}

impl Schema {
    /// Compiles a schema given as JSON text; panics (a test failure) with
    /// the reason when it is not a valid draft 2020-12 schema.
    pub fn parse(text: &str) -> Self {
        let value: Value = serde_json::from_str(text).unwrap_or_else(|e| {
            panic!("schema is not JSON: {e}");
        });
        Self::new(&value)
    }

    /// Compiles a schema; panics (a test failure) when it is not valid.
    pub fn new(schema: &Value) -> Self {
        let validator = jsonschema::draft202012::options()
            .should_validate_formats(true)
            .build(schema)
            .unwrap_or_else(|e| panic!("not a valid draft 2020-12 schema: {e}"));
        Self { validator }
    }

    /// Every violation of `instance`, as `path: message` lines (empty when
    /// it conforms).
    pub fn errors(&self, instance: &Value) -> Vec<String> {
        self.validator
            .iter_errors(instance)
            .map(|e| format!("{}: {e}", e.instance_path()))
            .collect()
    }

    /// Whether `instance` conforms.
    pub fn is_valid(&self, instance: &Value) -> bool {
        self.validator.is_valid(instance)
    }
}

/// Every violation of `instance` against `schema` (compiled on the way).
pub fn errors(schema: &Value, instance: &Value) -> Vec<String> {
    Schema::new(schema).errors(instance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn reports_what_a_schema_forbids_and_accepts_what_it_allows() {
        let s = Schema::new(&json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "type": "object",
            "properties": { "a": { "type": "integer", "minimum": 0 } },
            "required": ["a"],
            "additionalProperties": false
        }));
        assert!(s.errors(&json!({ "a": 3 })).is_empty());
        assert!(!s.is_valid(&json!({ "a": -1 })));
        assert!(!s.errors(&json!({ "a": 1, "b": 2 })).is_empty());
        let missing = s.errors(&json!({}));
        assert_eq!(missing.len(), 1, "{missing:?}");
    }
}
