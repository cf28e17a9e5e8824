//! The dataset manifest: what a steps file was made from and how, stored as
//! JSON in the Parquet footer's key-value metadata ([`crate::MANIFEST_KEY`]).
//!
//! It holds no clock reading, host name or path beyond the logs' file names,
//! so the same logs converted by the same software version give the same
//! bytes. The converter's git hash is left out for the same reason (fixtures
//! would change with every commit); the crate version names the software.

use lfd_rmp::RobotProfile;
use serde::{Deserialize, Serialize};

/// Documentation of each manifest field, for the generated schema documents.
pub const MANIFEST_FIELDS: &[(&str, &str)] = &[
    ("table_kind", "always `lfd.steps`"),
    (
        "schema_version",
        "version of the column layout and of this manifest",
    ),
    (
        "software",
        "`{name, version}` of the converter (lfd-dataset); no git hash, so that \
         fixtures are stable across commits of the same version",
    ),
    (
        "task",
        "`{name, version, observation: [{name, unit}], action: [{name, unit}]}`: the \
         observation function that computed `z` and the layout of `z` and `a`",
    ),
    (
        "resampling",
        "`{rate_hz, max_gap_cycles, status_period_ns, gap_threshold_ns, action_timeout_ns}`",
    ),
    (
        "robot_profile",
        "the robot profile all logs share (every field), or null when mixed profiles \
         were reconciled (see `inputs[].robot_profile`)",
    ),
    (
        "reconcile",
        "the `--reconcile` choices in force (`profiles`, `skip-other-tasks`, \
         `relabel-tasks`), empty when none",
    ),
    (
        "inputs",
        "one entry per log in `log_index` order: `{name, sha256, bytes, robot_profile, \
         recorded_software_version, recorded_git_hash, complete, records_read}`; \
         `complete` is false when `--allow-truncated` converted only a readable prefix; \
         executions also carry `policy` (the running bundle's policy summary, JSON \
         verbatim from the log's `lfd.run` metadata: `{kind, sub_policies: [{name, role, \
         method, points, support}]}`) and `selection_seed` (the seed of the DWL draw \
         stream), each absent when the log does not record it; a trajectory-following \
         log carries `trajectory` (its reference path from the `sim.trajectory` metadata, \
         `x,y` pairs in m joined by `;`), absent otherwise; a racetrack log carries `track` \
         (the track file's TOML text from its `track` metadata, verbatim, checked to parse \
         as a track), absent otherwise",
    ),
    ("rows", "steps in the file"),
    ("episodes", "episodes with at least one step in the file"),
];

/// The converter, as recorded.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Software {
    /// `lfd-dataset`.
    pub name: String,
    /// Its version.
    pub version: String,
}

impl Software {
    /// This build.
    pub fn this_build() -> Self {
        Self {
            name: env!("CARGO_PKG_NAME").to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// One named, unit-carrying dimension.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dim {
    /// Name.
    pub name: String,
    /// SI unit.
    pub unit: String,
}

/// The task whose observation function filled `z`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskInfo {
    /// Task name.
    pub name: String,
    /// Version of its observation function and action spec.
    pub version: u32,
    /// Layout of `z`.
    pub observation: Vec<Dim>,
    /// Layout of `a`.
    pub action: Vec<Dim>,
}

/// The resampling parameters in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resampling {
    /// Steps per second.
    pub rate_hz: f64,
    /// Gap rule parameter.
    pub max_gap_cycles: u32,
    /// Nominal status period (ns).
    pub status_period_ns: u64,
    /// Status cycles at least this far apart are a gap (ns).
    pub gap_threshold_ns: u64,
    /// Commands older than this give a null action (ns).
    pub action_timeout_ns: u64,
}

/// One input log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputLog {
    /// File name (no directory).
    pub name: String,
    /// SHA-256 of the whole file, lowercase hex.
    pub sha256: String,
    /// File size.
    pub bytes: u64,
    /// Name of the robot profile it was recorded (and decoded) with.
    pub robot_profile: String,
    /// Software version that recorded it.
    pub recorded_software_version: String,
    /// Git hash of that software.
    pub recorded_git_hash: String,
    /// False when only a readable prefix was converted.
    pub complete: bool,
    /// Records read from it.
    pub records_read: u64,
    /// The running bundle's policy summary (`lfd_policy::PolicySummary` as
    /// JSON), verbatim from the log's `lfd.run` metadata key `policy`;
    /// `None` for demonstrations and logs that do not record it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<serde_json::Value>,
    /// The seed of the run's source-selection draws (`lfd.run` key
    /// `selection_seed`); `None` when the log does not record it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection_seed: Option<u64>,
    /// The reference path of a trajectory-following log (its metadata key
    /// `sim.trajectory`: `x,y` pairs in m joined by `;`,
    /// `lfd_task::Trajectory::waypoints_text`), checked and verbatim;
    /// `None` when the log records none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<String>,
    /// The track of a racetrack log (its metadata key `track`, written by
    /// the runtime: the track file's TOML text), checked to parse with
    /// `lfd_track::Track::parse` and verbatim; `None` when the log records
    /// none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track: Option<String>,
}

/// What a steps file was made from and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`crate::TABLE_KIND`].
    pub table_kind: String,
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The converter.
    pub software: Software,
    /// The task.
    pub task: TaskInfo,
    /// Resampling parameters.
    pub resampling: Resampling,
    /// The common robot profile, or `None` when mixed profiles were reconciled.
    pub robot_profile: Option<RobotProfile>,
    /// Reconcile choices in force.
    pub reconcile: Vec<String>,
    /// The logs, in `log_index` order.
    pub inputs: Vec<InputLog>,
    /// Rows in the file.
    pub rows: u64,
    /// Episodes with at least one row.
    pub episodes: u64,
}

impl Manifest {
    /// The JSON stored in the footer.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}
