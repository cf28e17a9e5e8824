//! JSON Schemas (draft 2020-12) of the two file kinds, describing the data
//! model of the TOML files (TOML maps onto JSON one to one for these files).
//! The committed `schemas/annotation.schema.json` and
//! `schemas/operators.schema.json` are these documents, checked fresh by a
//! test; the parsers enforce more than a schema can say (segments inside
//! the execution, known operators, no cycles), with file and line.

use serde_json::{Value, json};

use crate::annotation::ANNOTATION_VERSION;
use crate::operators::{MAX_EXPANSION, OPERATOR_SET_VERSION};

/// Repository path of the annotation schema.
pub const ANNOTATION_SCHEMA_PATH: &str = "schemas/annotation.schema.json";
/// Repository path of the operator-set schema.
pub const OPERATORS_SCHEMA_PATH: &str = "schemas/operators.schema.json";

/// The annotation file schema.
pub fn annotation_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://example.invalid/lfd/schemas/annotation.schema.json",
        "title": "lfd annotation file",
        "description": "Feedback on one execution, written as TOML (annotations/*.toml). Generated from crates/lfd-feedback/src/schema.rs; checked fresh by a test. Validated with file and line by lfd_feedback::AnnotationFile::parse and FeedbackSession::apply.",
        "type": "object",
        "additionalProperties": false,
        "required": ["version", "teacher", "execution"],
        "properties": {
            "version": {
                "description": "Format version.",
                "const": ANNOTATION_VERSION
            },
            "teacher": {
                "description": "Who gave the feedback; recorded on every point it makes.",
                "type": "string",
                "minLength": 1
            },
            "task": {
                "description": "Task the annotation was written for; if present it must be the task feedback is applied for.",
                "type": "string",
                "minLength": 1
            },
            "operator_set": {
                "description": "Operator set the operator names refer to; if present it must be the set in use.",
                "type": "string",
                "minLength": 1
            },
            "allow_operator_overlap": {
                "description": "Whether operator items may share steps (each adds its own corrected point). Other overlaps are refused, except an operator over a critique.",
                "type": "boolean",
                "default": false
            },
            "execution": {
                "description": "The execution the feedback is about.",
                "type": "object",
                "additionalProperties": false,
                "required": ["log_sha256", "episode"],
                "properties": {
                    "log_sha256": {
                        "description": "SHA-256 of the log file holding the execution (hex).",
                        "type": "string",
                        "pattern": "^[0-9a-fA-F]{64}$"
                    },
                    "episode": {
                        "description": "Episode number within the log.",
                        "type": "integer",
                        "minimum": 0
                    }
                }
            },
            "item": {
                "description": "Feedback items, in order (critiques are applied in this order).",
                "type": "array",
                "items": { "$ref": "#/$defs/item" }
            }
        },
        "$defs": {
            "item": {
                "description": "A segment plus exactly one of critique, credit or operator.",
                "type": "object",
                "additionalProperties": false,
                "properties": {
                    "steps": {
                        "description": "Step indices [first, last], inclusive; both must lie within the execution's recorded steps.",
                        "type": "array",
                        "items": { "type": "integer", "minimum": 0 },
                        "minItems": 2,
                        "maxItems": 2
                    },
                    "time_s": {
                        "description": "Seconds since the episode start [from, to], inclusive; must end within the execution.",
                        "type": "array",
                        "items": { "type": "number", "minimum": 0 },
                        "minItems": 2,
                        "maxItems": 2
                    },
                    "critique": {
                        "description": "The segment was bad: raise the critique scales of the points that predicted it.",
                        "const": true
                    },
                    "credit": {
                        "description": "The segment was good: add its points unchanged.",
                        "const": true
                    },
                    "operator": {
                        "description": "Correct the segment with this advice-operator of the operator set.",
                        "type": "string",
                        "minLength": 1
                    },
                    "param": {
                        "description": "The operator's parameter, when it takes one.",
                        "type": "string"
                    },
                    "note": {
                        "description": "The teacher's remark; no effect.",
                        "type": "string"
                    }
                },
                "allOf": [
                    { "oneOf": [ { "required": ["steps"] }, { "required": ["time_s"] } ] },
                    { "oneOf": [
                        { "required": ["critique"] },
                        { "required": ["credit"] },
                        { "required": ["operator"] }
                    ] }
                ],
                "dependentRequired": { "param": ["operator"] }
            }
        }
    })
}

/// The operator-set file schema.
pub fn operators_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://example.invalid/lfd/schemas/operators.schema.json",
        "title": "lfd advice-operator set",
        "description": format!("Scaffolded and observation-modifying advice-operators, written as TOML, compiled against a task's action spec (baseline operators static.<dim> and fractional.<dim> [dec inc zero], incremental_fractional.<dim> and ramp.<dim> [dec inc], zero.<dim> exist without being written; ramp is a speed change of i * standard_accel * dt at the i-th point, towards or away from 0). Generated from crates/lfd-feedback/src/schema.rs; checked fresh by a test. Validated with file and line by lfd_feedback::OperatorSet::parse (unknown references, cycles, parameters; at most {MAX_EXPANSION} baseline applications per operator)."),
        "type": "object",
        "additionalProperties": false,
        "required": ["version", "name", "constraint"],
        "properties": {
            "version": { "description": "Format version.", "const": OPERATOR_SET_VERSION },
            "constraint": {
                "description": "What bounds a synthesized action (thesis 4.2.2.1). eta: a set made by the principled approach of thesis 4.2; each corrected action is clamped to within max_accel * dt of the executed one, then to the action limits. limits: a hand-made set (thesis Tables 5.1 and 5.3); only the action limits apply, so a zero operator gives exactly 0. Required: a file without it is refused at its version line.",
                "enum": ["eta", "limits"]
            },
            "name": {
                "description": "Set name, named by annotations' operator_set.",
                "type": "string",
                "pattern": "^[a-z0-9_-]+$"
            },
            "title": { "description": "Human title.", "type": "string" },
            "offer_baseline": {
                "description": "Whether the baseline operators are offered to teachers directly.",
                "type": "boolean",
                "default": false
            },
            "operator": {
                "type": "array",
                "items": { "$ref": "#/$defs/operator" }
            }
        },
        "$defs": {
            "operator": {
                "type": "object",
                "additionalProperties": false,
                "required": ["name"],
                "properties": {
                    "name": {
                        "description": "Operator name (no dots: those are reserved for baseline operators).",
                        "type": "string",
                        "pattern": "^[a-z0-9_-]+$"
                    },
                    "label": { "description": "Human label.", "type": "string" },
                    "number": { "description": "Number in the thesis's table.", "type": "integer", "minimum": 0 },
                    "offered": {
                        "description": "Whether teachers may choose it (false for building blocks).",
                        "type": "boolean",
                        "default": true
                    },
                    "observation": {
                        "description": "An observation-modifying operator: the goal becomes the pose at the segment's last step and observations are recomputed by the task.",
                        "enum": ["reset_goal"]
                    },
                    "children": {
                        "description": "A scaffolded operator: children applied in order, each on its range of the segment.",
                        "type": "array",
                        "minItems": 1,
                        "items": { "$ref": "#/$defs/child" }
                    },
                    "params": {
                        "description": "Named parameters, each one parameter per child (\"\" for a child that takes none). Leave out for an operator without parameters.",
                        "type": "array",
                        "minItems": 1,
                        "items": { "$ref": "#/$defs/param" }
                    }
                },
                "oneOf": [
                    { "required": ["observation"], "not": { "anyOf": [ { "required": ["children"] }, { "required": ["params"] } ] } },
                    { "required": ["children"], "not": { "required": ["observation"] } }
                ]
            },
            "child": {
                "type": "object",
                "additionalProperties": false,
                "required": ["operator"],
                "properties": {
                    "operator": { "description": "Baseline operator (static.v) or another operator of the file.", "type": "string" },
                    "percent": {
                        "description": "Application range in whole percent of the segment, [from, to], from < to.",
                        "type": "array",
                        "items": { "type": "integer", "minimum": 0, "maximum": 100 },
                        "minItems": 2,
                        "maxItems": 2,
                        "default": [0, 100]
                    },
                    "param": { "description": "Fixed parameter, for children of an operator without params.", "type": "string" }
                }
            },
            "param": {
                "type": "object",
                "additionalProperties": false,
                "required": ["name", "children"],
                "properties": {
                    "name": { "type": "string", "pattern": "^[a-z0-9_-]+$" },
                    "children": { "type": "array", "items": { "type": "string" } }
                }
            }
        }
    })
}

/// A schema as the committed file holds it: pretty JSON with keys sorted
/// (whatever map type serde_json was built with) and a newline.
pub fn schema_text(schema: &Value) -> String {
    let mut text = serde_json::to_string_pretty(&sorted(schema)).unwrap_or_default();
    text.push('\n');
    text
}

fn sorted(v: &Value) -> Value {
    match v {
        Value::Object(map) => {
            let mut entries: Vec<(&String, &Value)> = map.iter().collect();
            entries.sort_by(|a, b| a.0.cmp(b.0));
            Value::Object(
                entries
                    .into_iter()
                    .map(|(k, v)| (k.clone(), sorted(v)))
                    .collect(),
            )
        }
        Value::Array(items) => Value::Array(items.iter().map(sorted).collect()),
        other => other.clone(),
    }
}
