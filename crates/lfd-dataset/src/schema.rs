//! The steps table: its columns, their Arrow types, units and meaning, in one
//! place. The Arrow schema written to Parquet and the documents under
//! `schemas/` (`dataset-steps.json`, `dataset-steps.md`) are both generated
//! from [`COLUMNS`], and a test checks the committed documents are fresh.

use std::collections::HashMap;
use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};

/// Version of the steps table layout and of the manifest. Bumped whenever a
/// column is added, removed, renamed, retyped or changes meaning. Version 2
/// added `selection_probability`, `selection_draw`, `support_class` and the
/// manifest's `inputs[].policy` / `inputs[].selection_seed`. Version 3:
/// execution rows of a teacher's takeover have `action_source` = `teleop`
/// and the teacher's command as `a` (versions 1 and 2 had no takeovers, so
/// they read the same).
pub const SCHEMA_VERSION: u32 = 3;

/// The oldest version this build still reads: a version 1 file reads with
/// the columns it lacks as nulls and its inputs without a policy.
pub const OLDEST_READABLE_SCHEMA_VERSION: u32 = 1;

/// Name of the table kind, recorded in the manifest.
pub const TABLE_KIND: &str = "lfd.steps";

/// Footer key-value metadata key holding the manifest (JSON).
pub const MANIFEST_KEY: &str = "lfd.manifest";

/// Footer key-value metadata key holding [`SCHEMA_VERSION`] alone, for tools
/// that want to check it without parsing JSON.
pub const SCHEMA_VERSION_KEY: &str = "lfd.schema_version";

/// Rows per Parquet row group: 65,536 steps (36 minutes at 30 Hz, about
/// 16 MiB before compression), large enough for efficient scans and column
/// statistics, small enough that a reader can split a day of data across
/// cores and the writer's memory stays bounded.
pub const ROW_GROUP_ROWS: usize = 65_536;

/// zstd level of every column chunk.
pub const ZSTD_LEVEL: i32 = 3;

/// The logical type of a column, independent of the task's dimensions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnType {
    /// Signed 32-bit integer.
    Int32,
    /// Signed 64-bit integer.
    Int64,
    /// IEEE double.
    Float64,
    /// UTF-8 string.
    Utf8,
    /// Fixed-size list of doubles, as long as the task's observation.
    ObservationVector,
    /// Fixed-size list of doubles, as long as the task's action.
    ActionVector,
}

impl ColumnType {
    /// The Arrow type for a task with these dimensions.
    pub fn arrow(self, obs_dim: usize, action_dim: usize) -> DataType {
        let list = |n: usize| {
            DataType::FixedSizeList(
                Arc::new(Field::new("item", DataType::Float64, false)),
                i32::try_from(n).unwrap_or(i32::MAX),
            )
        };
        match self {
            Self::Int32 => DataType::Int32,
            Self::Int64 => DataType::Int64,
            Self::Float64 => DataType::Float64,
            Self::Utf8 => DataType::Utf8,
            Self::ObservationVector => list(obs_dim),
            Self::ActionVector => list(action_dim),
        }
    }

    /// The spelling used in the schema documents.
    pub fn doc_name(self) -> &'static str {
        match self {
            Self::Int32 => "int32",
            Self::Int64 => "int64",
            Self::Float64 => "float64",
            Self::Utf8 => "utf8",
            Self::ObservationVector => "fixed_size_list<float64>[obs_dim]",
            Self::ActionVector => "fixed_size_list<float64>[action_dim]",
        }
    }
}

/// One column of the steps table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// Column name.
    pub name: &'static str,
    /// Logical type.
    pub ty: ColumnType,
    /// Whether the column may hold nulls.
    pub nullable: bool,
    /// SI unit, or "" for identifiers and labels.
    pub unit: &'static str,
    /// What the value is and where it comes from.
    pub doc: &'static str,
    /// Dictionary-encoded in Parquet (columns whose values repeat).
    pub dictionary: bool,
}

const fn col(
    name: &'static str,
    ty: ColumnType,
    nullable: bool,
    unit: &'static str,
    doc: &'static str,
) -> Column {
    Column {
        name,
        ty,
        nullable,
        unit,
        doc,
        dictionary: matches!(ty, ColumnType::Utf8),
    }
}

/// A column whose values repeat run after run (ids): dictionary-encoded.
const fn dcol(
    name: &'static str,
    ty: ColumnType,
    nullable: bool,
    unit: &'static str,
    doc: &'static str,
) -> Column {
    let mut c = col(name, ty, nullable, unit, doc);
    c.dictionary = true;
    c
}

use ColumnType::{ActionVector, Float64, Int32, Int64, ObservationVector, Utf8};

/// Every column, in table order.
pub const COLUMNS: &[Column] = &[
    dcol(
        "log_index",
        Int32,
        false,
        "",
        "Index of the step's log in the manifest's `inputs` (0-based).",
    ),
    dcol(
        "episode_id",
        Int64,
        false,
        "",
        "Episode number within its log (from the /episode start event).",
    ),
    col(
        "episode_kind",
        Utf8,
        false,
        "",
        "`demonstration` (a teacher drove) or `execution` (a policy drove).",
    ),
    dcol(
        "segment",
        Int32,
        false,
        "",
        "0-based; increases by one after each status gap longer than the manifest's \
         `max_gap_cycles`. Steps inside a gap are not written.",
    ),
    col(
        "step_index",
        Int64,
        false,
        "",
        "k on the episode's step grid, time = start + k / rate_hz. Indexes of steps \
         not written (inside a gap, before the first status) are absent.",
    ),
    col(
        "time_ns",
        Int64,
        false,
        "ns",
        "Log time of the step (the recorder's clock, as the log's message log_time).",
    ),
    col(
        "t_s",
        Float64,
        false,
        "s",
        "Time since the episode's start event.",
    ),
    col(
        "status_time_ns",
        Int64,
        false,
        "ns",
        "Log time at which the status cycle the state was taken from closed (the \
         latest at or before time_ns).",
    ),
    col(
        "x_m",
        Float64,
        false,
        "m",
        "Odometry x, from the 0x404 integrators, integrated from the log's first \
         status cycle (the recorder's odometry frame).",
    ),
    col(
        "y_m",
        Float64,
        false,
        "m",
        "Odometry y (same frame as x_m).",
    ),
    col(
        "theta_rad",
        Float64,
        false,
        "rad",
        "Odometry heading, counter-clockwise from +x, continuous (not wrapped).",
    ),
    col(
        "v_mps",
        Float64,
        false,
        "m/s",
        "Measured translational speed: mean of the 0x402 wheel speeds.",
    ),
    col(
        "omega_radps",
        Float64,
        false,
        "rad/s",
        "Measured yaw rate (0x402), counter-clockwise positive.",
    ),
    col(
        "goal_x_m",
        Float64,
        true,
        "m",
        "Task context: goal x in the odometry frame (null when the episode has no goal).",
    ),
    col("goal_y_m", Float64, true, "m", "Task context: goal y."),
    col(
        "goal_theta_rad",
        Float64,
        true,
        "rad",
        "Task context: goal heading.",
    ),
    col(
        "z",
        ObservationVector,
        false,
        "",
        "Observation: the task's own observation function of this step's state and \
         context; dimension names and units are in the manifest's `task.observation`.",
    ),
    col(
        "a",
        ActionVector,
        true,
        "",
        "Action (v m/s, omega rad/s): what was commanded, the latest command at or \
         before time_ns (teleop for demonstrations and an execution's takeover steps, \
         the runtime's /policy/step for the rest of an execution); null when there was \
         none within the manifest's \
         `action_timeout_ns`.",
    ),
    col(
        "action_source",
        Utf8,
        true,
        "",
        "`teleop` (demonstrations, and the steps of an execution during which a \
         teacher had taken over from the runtime: `a` is then the teacher's latest \
         /teleop/command since the takeover began) or `policy`; null when `a` is null.",
    ),
    col(
        "action_time_ns",
        Int64,
        true,
        "ns",
        "Log time of the command used for `a`; null when `a` is null.",
    ),
    col(
        "support_distance",
        Float64,
        true,
        "",
        "Executions: the runtime's recorded 1-NN distance of its query to the \
         dataset (scaled observation space), from the latest /policy/step at or \
         before time_ns. Null for demonstrations.",
    ),
    col(
        "predicting_point_id",
        Int64,
        true,
        "",
        "Executions: id of the dataset point that predicted the action. Null for \
         demonstrations.",
    ),
    col(
        "predicting_sq_distance",
        Float64,
        true,
        "",
        "Executions: squared scaled distance to the predicting point (l_t of binary \
         critiquing), when the runtime recorded it. Null for demonstrations.",
    ),
    col(
        "critique_scale",
        Float64,
        true,
        "",
        "Executions: critique scale m of the predicting point at run time, when \
         recorded. Null for demonstrations.",
    ),
    col(
        "sub_policy",
        Utf8,
        true,
        "",
        "Executions: name of the sub-policy that predicted (a primitive or feedback \
         sub-policy of an FPS policy, a data source of a DWL one, `lwr` / `bc` for a \
         single policy), from /policy/step. Null for demonstrations.",
    ),
    col(
        "selection_probability",
        Float64,
        true,
        "",
        "Executions: probability with which that sub-policy was selected (the DWL \
         source's p_i; 1 when selection is deterministic), when recorded. Null for \
         demonstrations and for steps without a prediction.",
    ),
    col(
        "selection_draw",
        Float64,
        true,
        "",
        "Executions of DWL policies: the uniform draw in [0, 1) of the logged seeded \
         stream that selected the source (the run's seed is the manifest's \
         `inputs[].selection_seed`). Null for every other kind and for demonstrations.",
    ),
    col(
        "support_class",
        Utf8,
        true,
        "",
        "Executions: `black`, `dark_blue` or `light_blue`: support_distance classified \
         by the predicting sub-policy's support statistics at run time (mu + sigma, \
         mu + 3 sigma). Null for demonstrations and for steps without a prediction.",
    ),
    col(
        "teacher",
        Utf8,
        true,
        "",
        "Teacher id from the episode start event.",
    ),
    col(
        "primitive",
        Utf8,
        true,
        "",
        "Primitive label from the episode start event.",
    ),
];

/// The Arrow schema of a steps table for a task with these dimensions.
/// Each field carries its unit (if any) as field metadata `unit`.
pub fn arrow_schema(obs_dim: usize, action_dim: usize) -> Schema {
    let fields: Vec<Field> = COLUMNS
        .iter()
        .map(|c| {
            let f = Field::new(c.name, c.ty.arrow(obs_dim, action_dim), c.nullable);
            if c.unit.is_empty() {
                f
            } else {
                f.with_metadata(HashMap::from([("unit".to_string(), c.unit.to_string())]))
            }
        })
        .collect();
    Schema::new(fields)
}

/// The `schemas/dataset-steps.json` document.
pub fn schema_json() -> String {
    let columns: Vec<serde_json::Value> = COLUMNS
        .iter()
        .map(|c| {
            serde_json::json!({
                "name": c.name,
                "type": c.ty.doc_name(),
                "nullable": c.nullable,
                "unit": c.unit,
                "description": c.doc,
            })
        })
        .collect();
    let doc = serde_json::json!({
        "title": "lfd steps dataset (Parquet)",
        "table_kind": TABLE_KIND,
        "schema_version": SCHEMA_VERSION,
        "generated_by": "crates/lfd-dataset/src/schema.rs (checked fresh by a test)",
        "compression": format!("zstd level {ZSTD_LEVEL}"),
        "row_group_rows": ROW_GROUP_ROWS,
        "footer_metadata": {
            MANIFEST_KEY: "the manifest, JSON (see `manifest`)",
            SCHEMA_VERSION_KEY: "the schema version, decimal",
        },
        "resampling": crate::resample::RESAMPLING_RULE,
        "columns": columns,
        "manifest": crate::manifest::MANIFEST_FIELDS
            .iter()
            .map(|(k, v)| serde_json::json!({ "field": k, "description": v }))
            .collect::<Vec<_>>(),
    });
    let mut text = serde_json::to_string_pretty(&doc).unwrap_or_default();
    text.push('\n');
    text
}

/// The `schemas/dataset-steps.md` document: the same facts as a table.
pub fn schema_markdown() -> String {
    let mut out = String::new();
    out.push_str("# lfd steps dataset (Parquet)\n\n");
    out.push_str(
        "Generated from `crates/lfd-dataset/src/schema.rs`; do not edit (a test checks it).\n\n",
    );
    out.push_str(&format!(
        "Table kind `{TABLE_KIND}`, schema version {SCHEMA_VERSION}. zstd level {ZSTD_LEVEL}, \
         {ROW_GROUP_ROWS} rows per row group. Footer key-value metadata: `{MANIFEST_KEY}` \
         (the manifest, JSON) and `{SCHEMA_VERSION_KEY}`.\n\n"
    ));
    out.push_str("## Resampling\n\n");
    out.push_str(crate::resample::RESAMPLING_RULE);
    out.push_str("\n\n## Columns\n\n| column | type | nullable | unit | description |\n|---|---|---|---|---|\n");
    for c in COLUMNS {
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {} |\n",
            c.name,
            c.ty.doc_name(),
            if c.nullable { "yes" } else { "no" },
            c.unit,
            c.doc
        ));
    }
    out.push_str("\n## Manifest\n\n| field | description |\n|---|---|\n");
    for (k, v) in crate::manifest::MANIFEST_FIELDS {
        out.push_str(&format!("| `{k}` | {v} |\n"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_snake_case() {
        let mut seen = std::collections::BTreeSet::new();
        for c in COLUMNS {
            assert!(seen.insert(c.name), "duplicate column {}", c.name);
            assert!(
                c.name
                    .chars()
                    .all(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || ch == '_'),
                "{}",
                c.name
            );
        }
    }

    #[test]
    fn arrow_schema_follows_the_table() {
        let s = arrow_schema(3, 2);
        assert_eq!(s.fields().len(), COLUMNS.len());
        let z = s.field_with_name("z").expect("z");
        assert_eq!(z.data_type(), &ColumnType::ObservationVector.arrow(3, 2));
        assert!(!z.is_nullable());
        let x = s.field_with_name("x_m").expect("x_m");
        assert_eq!(x.metadata().get("unit").map(String::as_str), Some("m"));
    }
}
