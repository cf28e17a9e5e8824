//! MCAP logs to Parquet step datasets, with provenance.
//!
//! In: demonstration and execution logs written by `lfd-log` (raw `/can/rx`
//! frames, `/teleop/command`, `/policy/step`, `/episode`, and the `lfd`
//! metadata record with the robot profile), a task name from `lfd-task`, and
//! resampling options. Out: one Parquet steps table at the control rate
//! (30 Hz by default) with pose, velocities, task context, the task's own
//! observation `z`, the commanded action `a` and, for executions, the
//! runtime's prediction info; its manifest (schema version, input log
//! SHA-256 hashes, task and version, robot profile, software version) in the
//! file footer; and a [`ConversionReport`] (frames seen, cycles dropped,
//! steps written, gaps, per episode). Called by `lfd convert` (through
//! [`cli`]), and by later stages that read datasets back ([`read_steps`],
//! [`read_manifest`]). [`fleet`] converts many logs in parallel into one
//! Hive-partitioned directory with a dataset-level manifest; [`lerobot`]
//! exports steps datasets in the LeRobot v3 dataset format.
//!
//! The resampling and gap rules are [`RESAMPLING_RULE`]: sample-and-hold, no
//! interpolation, and a status gap longer than `max_gap_cycles` splits the
//! episode into segments; it is never bridged. The column layout is
//! [`COLUMNS`], from which `schemas/dataset-steps.*` are generated.
//!
//! This crate never writes a file in place (temporary name, then rename),
//! never puts a clock reading, host name or directory in a dataset (the same
//! logs and software version give the same bytes), never holds a whole log
//! or dataset in memory while converting, and never panics on input: a
//! truncated or corrupt log, logs of different robot profiles or tasks, and
//! bad options are [`Error`]s that name the file.

mod convert;
mod episodes;
mod error;
pub mod fleet;
pub mod lerobot;
mod manifest;
mod parquet_io;
mod report;
mod resample;
mod schema;
pub mod synthetic;

#[cfg(feature = "cli")]
pub mod cli;

pub use convert::{
    ConvertOptions, POLICY_STEP_TOPIC, Reconcile, TRACK_METADATA_KEY, convert, policy_step,
    sha256_file,
};
pub use episodes::{EpisodeRows, episode_rows};
pub use error::Error;
pub use fleet::{
    FleetManifest, FleetOptions, FleetReport, PartitionKey, convert_fleet, is_fleet_dir,
    select_files,
};
pub use manifest::{Dim, InputLog, MANIFEST_FIELDS, Manifest, Resampling, Software, TaskInfo};
pub use parquet_io::{
    BATCH_ROWS, StepRecord, StepsWriter, WriteSummary, read_manifest, read_steps,
};
pub use report::{
    BadMessage, ConversionReport, EpisodeReport, InputReport, SkippedEpisode, Totals, Truncation,
};
pub use resample::{
    ActionSource, DEFAULT_MAX_GAP_CYCLES, DEFAULT_RATE_HZ, EpisodeCounts, EpisodeEnd, EpisodeInfo,
    EpisodeKind, Gap, PolicyStep, RESAMPLING_RULE, ResampleConfig, Resampler, STATUS_PERIOD_NS,
    StatusSample, Step, StepSink, missing_cycles,
};
pub use schema::{
    COLUMNS, Column, ColumnType, MANIFEST_KEY, OLDEST_READABLE_SCHEMA_VERSION, ROW_GROUP_ROWS,
    SCHEMA_VERSION, SCHEMA_VERSION_KEY, TABLE_KIND, ZSTD_LEVEL, arrow_schema, schema_json,
    schema_markdown,
};
