//! The JSON Schema (draft 2020-12) of the track file's data model (TOML
//! maps onto JSON one to one for it). The committed
//! `schemas/track.schema.json` is this document, checked fresh by a test;
//! [`crate::Track::parse`] enforces more than a schema can say (no folds,
//! no crossings, no overlaps), naming the point.

use serde_json::{Value, json};

use crate::{MAX_COORDINATE_M, MAX_POINTS, TRACK_FILE_VERSION};

/// Repository path of the track schema.
pub const TRACK_SCHEMA_PATH: &str = "schemas/track.schema.json";

/// The track file schema.
pub fn track_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://example.invalid/lfd/schemas/track.schema.json",
        "title": "lfd track file",
        "description": "A racetrack as data (tracks/*.toml): a centreline in the world frame and a width. Generated from crates/lfd-track/src/schema.rs; checked fresh by a test. lfd_track::Track::parse also refuses centrelines that fold, cross or overlap themselves, and lfd_track::Track::check_robot a track narrower than the robot.",
        "type": "object",
        "additionalProperties": false,
        "required": ["version", "name", "width_m", "centreline_m"],
        "properties": {
            "version": {
                "description": "Format version.",
                "const": TRACK_FILE_VERSION
            },
            "name": {
                "description": "Short name of the track (shown in reports and on the review page).",
                "type": "string",
                "minLength": 1
            },
            "title": {
                "description": "One-line description: where the shape comes from.",
                "type": "string"
            },
            "closed": {
                "description": "true: the centreline is a loop (the last point joins the first; do not repeat it). false (default): an open track from a start line at the first point to a finish line at the last.",
                "type": "boolean"
            },
            "width_m": {
                "description": "Border-to-border width, metres (the thesis's racetrack: 1.5).",
                "type": "number",
                "exclusiveMinimum": 0,
                "maximum": MAX_COORDINATE_M
            },
            "centreline_m": {
                "description": "Centreline points [x, y] in the world frame, metres, in driving order; consecutive points distinct.",
                "type": "array",
                "minItems": 2,
                "maxItems": MAX_POINTS,
                "items": {
                    "type": "array",
                    "prefixItems": [
                        {"type": "number", "minimum": -MAX_COORDINATE_M, "maximum": MAX_COORDINATE_M},
                        {"type": "number", "minimum": -MAX_COORDINATE_M, "maximum": MAX_COORDINATE_M}
                    ],
                    "minItems": 2,
                    "maxItems": 2
                }
            }
        }
    })
}

/// The schema as committed: pretty JSON and a final newline.
pub fn schema_text(schema: &Value) -> String {
    let mut s = serde_json::to_string_pretty(schema).unwrap_or_default();
    s.push('\n');
    s
}
