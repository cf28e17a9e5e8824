//! Steps datasets to the LeRobot dataset format, v3.0 layout (what
//! `LeRobotDataset` of LeRobot 0.4 reads): no videos, one state and one
//! action vector per frame.
//!
//! ```text
//! DIR/meta/info.json                          codebase_version "v3.0", fps, features, paths
//! DIR/meta/tasks.parquet                      task (pandas index), task_index
//! DIR/meta/episodes/chunk-000/file-000.parquet one row per episode: length, tasks,
//!                                             data file and row range, stats/<feature>/<stat>
//! DIR/meta/stats.json                         min, max, mean, std, count per feature
//! DIR/meta/lfd_provenance.json                the input datasets, their logs' SHA-256, units
//! DIR/data/chunk-CCC/file-FFF.parquet         the frames, whole episodes per file
//! ```
//!
//! The mapping is [`MAPPING`] (also in `lfd dataset export-lerobot --help`).
//! The directory is written under a temporary name beside `DIR` and renamed
//! into place; an existing `DIR` is refused. Each input dataset is read
//! whole (one at a time).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, FixedSizeListArray, Float32Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::Serialize;
use serde_json::{Value, json};

use crate::{Error, Manifest, StepRecord, ZSTD_LEVEL, read_steps};

/// The LeRobot format version written.
pub const CODEBASE_VERSION: &str = "v3.0";

/// Files per chunk directory (LeRobot's default `chunks_size`).
pub const CHUNK_FILES: usize = 1000;

/// Default frames per data file (whole episodes; a file is closed at the
/// first episode end past this). About 30 MB for a 4-dim observation.
pub const DEFAULT_FRAMES_PER_FILE: usize = 1_000_000;

/// How steps rows become LeRobot frames.
pub const MAPPING: &str = "\
Mapping (steps dataset -> LeRobot v3.0):
  z (the task's observation)  -> observation.state, float32[n], names = the task's observation dims
  a (v m/s, omega rad/s)      -> action, float32[2], names = [v, omega]
  fps                         <- the datasets' rate_hz (must be a whole number; 30 by default)
  episode                     <- one run of consecutive steps of one (dataset, log, episode, segment):
                                 a segment after a status gap is its own episode
  frame_index                 =  0, 1, ... within the episode; timestamp = frame_index / fps (s)
  episode_index, index        =  0, 1, ... over the export (episodes; frames)
  task, task_index            <- the task name and its goal, e.g.
                                 \"positioning: reach x=1.000 m, y=0.500 m, theta=0.000 rad (odometry frame)\"
  robot_type                  <- the datasets' common robot profile name (null when mixed)
Rows without an action (a is null: no command within the action timeout) are dropped and
counted in the report; the episode they interrupt continues as a new episode after them, so
every episode's timestamps stay exactly 1/fps apart. Provenance (input datasets, their logs'
SHA-256, source episode ids and segments, units) is in meta/lfd_provenance.json and in the
episodes table's lfd/* columns.";

/// What to export.
#[derive(Debug, Clone, PartialEq)]
pub struct LeRobotOptions {
    /// Steps datasets (from `lfd convert`), in episode order.
    pub datasets: Vec<PathBuf>,
    /// The directory to create.
    pub out: PathBuf,
    /// Frames per data file (at least 1).
    pub frames_per_file: usize,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeRobotReport {
    /// The directory written.
    pub output: String,
    /// Frames per second.
    pub fps: u32,
    /// Episodes written.
    pub episodes: u64,
    /// Frames written.
    pub frames: u64,
    /// Distinct tasks.
    pub tasks: u64,
    /// Data files written.
    pub data_files: u64,
    /// Rows dropped because their action was null.
    pub rows_without_action_dropped: u64,
    /// Episodes that begin after such rows inside a source segment that
    /// already had an episode (the splits the rule made).
    pub episodes_split_by_null_actions: u64,
}

impl std::fmt::Display for LeRobotReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}: LeRobot {CODEBASE_VERSION}, {} episodes, {} frames at {} fps, {} tasks, {} data files",
            self.output, self.episodes, self.frames, self.fps, self.tasks, self.data_files
        )?;
        writeln!(
            f,
            "  {} rows without an action dropped ({} episodes split by them)",
            self.rows_without_action_dropped, self.episodes_split_by_null_actions
        )
    }
}

/// Running statistics of one vector feature (Welford per dimension).
#[derive(Debug, Clone)]
struct Stats {
    n: u64,
    min: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Stats {
    fn new(dim: usize) -> Self {
        Self {
            n: 0,
            min: vec![f64::INFINITY; dim],
            max: vec![f64::NEG_INFINITY; dim],
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }

    fn push(&mut self, x: &[f64]) {
        self.n += 1;
        let n = self.n as f64;
        for (i, &v) in x.iter().enumerate() {
            self.min[i] = self.min[i].min(v);
            self.max[i] = self.max[i].max(v);
            let d = v - self.mean[i];
            self.mean[i] += d / n;
            self.m2[i] += d * (v - self.mean[i]);
        }
    }

    /// Chan et al.'s combination of two partial results.
    fn merge(&mut self, o: &Stats) {
        if o.n == 0 {
            return;
        }
        let (na, nb) = (self.n as f64, o.n as f64);
        let n = na + nb;
        for i in 0..self.mean.len() {
            let d = o.mean[i] - self.mean[i];
            self.mean[i] += d * nb / n;
            self.m2[i] += o.m2[i] + d * d * na * nb / n;
            self.min[i] = self.min[i].min(o.min[i]);
            self.max[i] = self.max[i].max(o.max[i]);
        }
        self.n += o.n;
    }

    /// Population standard deviation (numpy's default, as LeRobot uses).
    fn std(&self) -> Vec<f64> {
        self.m2
            .iter()
            .map(|m| (m / self.n.max(1) as f64).max(0.0).sqrt())
            .collect()
    }

    fn json(&self) -> Value {
        json!({
            "min": self.min,
            "max": self.max,
            "mean": self.mean,
            "std": self.std(),
            "count": [self.n],
        })
    }
}

/// The features with statistics, in table order.
const FEATURES: [&str; 7] = [
    "observation.state",
    "action",
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// One episode's bookkeeping.
struct Episode {
    index: i64,
    task: String,
    length: i64,
    from: i64,
    file_number: usize,
    stats: Vec<Stats>,
    source_dataset: usize,
    log_sha256: String,
    source_episode_id: i64,
    segment: i32,
    kind: String,
    teacher: Option<String>,
}

/// Frames of the data file being filled.
#[derive(Default)]
struct FileRows {
    state: Vec<f32>,
    action: Vec<f32>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
    task_index: Vec<i64>,
}

impl FileRows {
    fn len(&self) -> usize {
        self.index.len()
    }
}

struct Export<'a> {
    dir: &'a Path,
    target: &'a Path,
    fps: u32,
    obs_dim: usize,
    frames_per_file: usize,
    file: FileRows,
    file_number: usize,
    episodes: Vec<Episode>,
    open: Option<Episode>,
    tasks: Vec<String>,
    frames: i64,
}

fn props(kv: Vec<KeyValue>) -> Result<WriterProperties, Error> {
    let level = ZstdLevel::try_new(ZSTD_LEVEL).map_err(|e| Error::parquet("zstd", e))?;
    Ok(WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .set_key_value_metadata(Some(kv))
        .build())
}

/// Writes one record batch as a new Parquet file (exclusive temporary,
/// linked into place); errors name `shown` (the path inside the target).
fn write_parquet(
    path: &Path,
    shown: &Path,
    batch: &RecordBatch,
    kv: Vec<KeyValue>,
) -> Result<(), Error> {
    lfd_fs::create_parent_dir(path)?;
    let pending = lfd_fs::PendingFile::create(path)?;
    let mut w = ArrowWriter::try_new(pending, batch.schema(), Some(props(kv)?))
        .map_err(|e| Error::parquet(shown, e))?;
    w.write(batch).map_err(|e| Error::parquet(shown, e))?;
    let pending = w.into_inner().map_err(|e| Error::parquet(shown, e))?;
    pending.commit_new()?;
    Ok(())
}

fn f32_list(values: Vec<f32>, dim: usize) -> Result<ArrayRef, Error> {
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    let size = i32::try_from(dim).map_err(|e| Error::parquet("list", e))?;
    FixedSizeListArray::try_new(item, size, Arc::new(Float32Array::from(values)), None)
        .map(|a| Arc::new(a) as ArrayRef)
        .map_err(|e| Error::parquet("list", e))
}

fn chunk_path(kind: &str, number: usize) -> String {
    format!(
        "{kind}/chunk-{:03}/file-{:03}.parquet",
        number / CHUNK_FILES,
        number % CHUNK_FILES
    )
}

/// The task text of an episode.
pub fn task_text(task: &str, goal: Option<[f64; 3]>) -> String {
    match goal {
        Some([x, y, th]) => {
            format!("{task}: reach x={x:.3} m, y={y:.3} m, theta={th:.3} rad (odometry frame)")
        }
        None => task.to_string(),
    }
}

impl Export<'_> {
    fn flush_file(&mut self) -> Result<(), Error> {
        if self.file.index.is_empty() {
            return Ok(());
        }
        let rows = std::mem::take(&mut self.file);
        let cols: Vec<(&str, ArrayRef)> = vec![
            ("observation.state", f32_list(rows.state, self.obs_dim)?),
            ("action", f32_list(rows.action, 2)?),
            ("timestamp", Arc::new(Float32Array::from(rows.timestamp))),
            ("frame_index", Arc::new(Int64Array::from(rows.frame_index))),
            (
                "episode_index",
                Arc::new(Int64Array::from(rows.episode_index)),
            ),
            ("index", Arc::new(Int64Array::from(rows.index))),
            ("task_index", Arc::new(Int64Array::from(rows.task_index))),
        ];
        let rel = chunk_path("data", self.file_number);
        let batch = batch(cols, &rel, self.target)?;
        write_parquet(
            &self.dir.join(&rel),
            &self.target.join(&rel),
            &batch,
            Vec::new(),
        )?;
        self.file_number += 1;
        Ok(())
    }

    fn close_episode(&mut self) -> Result<(), Error> {
        if let Some(ep) = self.open.take() {
            self.episodes.push(ep);
            if self.file.len() >= self.frames_per_file {
                self.flush_file()?;
            }
        }
        Ok(())
    }

    fn task_index(&mut self, text: &str) -> i64 {
        let i = match self.tasks.iter().position(|t| t == text) {
            Some(i) => i,
            None => {
                self.tasks.push(text.to_string());
                self.tasks.len() - 1
            }
        };
        i as i64
    }

    fn open_episode(&mut self, source: usize, sha: &str, row: &StepRecord, task: &str) {
        let text = task_text(task, row.goal);
        self.task_index(&text);
        self.open = Some(Episode {
            index: self.episodes.len() as i64,
            task: text,
            length: 0,
            from: self.frames,
            file_number: self.file_number,
            stats: vec![
                Stats::new(self.obs_dim),
                Stats::new(2),
                Stats::new(1),
                Stats::new(1),
                Stats::new(1),
                Stats::new(1),
                Stats::new(1),
            ],
            source_dataset: source,
            log_sha256: sha.to_string(),
            source_episode_id: row.episode_id,
            segment: row.segment,
            kind: row.episode_kind.clone(),
            teacher: row.teacher.clone(),
        });
    }

    fn push(&mut self, z: &[f64], a: &[f64]) {
        let Some(ep) = self.open.as_mut() else {
            return;
        };
        let task_index = self
            .tasks
            .iter()
            .position(|t| *t == ep.task)
            .unwrap_or_default() as i64;
        let frame = ep.length;
        let state: Vec<f32> = z.iter().map(|&v| v as f32).collect();
        let action: Vec<f32> = a.iter().map(|&v| v as f32).collect();
        let ts = (frame as f64 / f64::from(self.fps)) as f32;
        ep.stats[0].push(&state.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
        ep.stats[1].push(&action.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
        ep.stats[2].push(&[f64::from(ts)]);
        ep.stats[3].push(&[frame as f64]);
        ep.stats[4].push(&[ep.index as f64]);
        ep.stats[5].push(&[self.frames as f64]);
        ep.stats[6].push(&[task_index as f64]);
        self.file.state.extend_from_slice(&state);
        self.file.action.extend_from_slice(&action);
        self.file.timestamp.push(ts);
        self.file.frame_index.push(frame);
        self.file.episode_index.push(ep.index);
        self.file.index.push(self.frames);
        self.file.task_index.push(task_index);
        ep.length += 1;
        self.frames += 1;
    }
}

fn batch(cols: Vec<(&str, ArrayRef)>, rel: &str, target: &Path) -> Result<RecordBatch, Error> {
    let fields: Vec<Field> = cols
        .iter()
        .map(|(n, a)| Field::new(*n, a.data_type().clone(), true))
        .collect();
    RecordBatch::try_new(
        Arc::new(Schema::new(fields)),
        cols.into_iter().map(|(_, a)| a).collect(),
    )
    .map_err(|e| Error::parquet(target.join(rel), e))
}

/// Checks that the datasets can go into one export; returns the fps.
fn check_compatible(opts: &LeRobotOptions, manifests: &[Manifest]) -> Result<u32, Error> {
    let first = &manifests[0];
    for (m, path) in manifests.iter().zip(&opts.datasets).skip(1) {
        if m.task != first.task || m.resampling.rate_hz != first.resampling.rate_hz {
            return Err(Error::refused(
                path,
                format!(
                    "has task `{}` v{} at {} Hz, but {} has `{}` v{} at {} Hz: one LeRobot dataset \
                     has one feature layout and one fps, export them separately",
                    m.task.name,
                    m.task.version,
                    m.resampling.rate_hz,
                    opts.datasets[0].display(),
                    first.task.name,
                    first.task.version,
                    first.resampling.rate_hz
                ),
            ));
        }
    }
    if first.task.action.len() != 2 {
        return Err(Error::refused(
            &opts.datasets[0],
            format!(
                "has {} action dimensions, the export maps two (v, omega)",
                first.task.action.len()
            ),
        ));
    }
    let hz = first.resampling.rate_hz;
    let whole = (1.0..=f64::from(u16::MAX)).contains(&hz) && hz.fract() == 0.0;
    if !whole {
        return Err(Error::refused(
            &opts.datasets[0],
            format!(
                "was resampled at {hz} Hz; LeRobot's fps is a whole number of frames per second: convert again with a whole --rate-hz"
            ),
        ));
    }
    Ok(hz as u32)
}

/// Exports steps datasets as a new LeRobot v3.0 dataset directory.
pub fn export_lerobot(opts: &LeRobotOptions) -> Result<LeRobotReport, Error> {
    if opts.datasets.is_empty() {
        return Err(Error::NoInput);
    }
    if opts.out.symlink_metadata().is_ok() {
        return Err(Error::refused(
            &opts.out,
            "exists: the LeRobot dataset is written as a new directory (remove it, or choose another --out)",
        ));
    }
    let inputs: Vec<&Path> = opts.datasets.iter().map(PathBuf::as_path).collect();
    lfd_fs::check_output(&opts.out, &inputs)?;
    let mut manifests = Vec::with_capacity(opts.datasets.len());
    for path in &opts.datasets {
        lfd_fs::require_regular(path)?;
        manifests.push(crate::read_manifest(path)?);
    }
    let fps = check_compatible(opts, &manifests)?;
    let first = &manifests[0];
    let obs_dim = first.task.observation.len();

    lfd_fs::create_parent_dir(&opts.out)?;
    let pending = lfd_fs::PendingDir::create(&opts.out)?;
    let mut ex = Export {
        dir: pending.path(),
        target: &opts.out,
        fps,
        obs_dim,
        frames_per_file: opts.frames_per_file.max(1),
        file: FileRows::default(),
        file_number: 0,
        episodes: Vec::new(),
        open: None,
        tasks: Vec::new(),
        frames: 0,
    };
    let mut dropped = 0u64;
    let mut split = 0u64;
    for (d, path) in opts.datasets.iter().enumerate() {
        let (manifest, rows) = read_steps(path)?;
        // The key of the source segment a row belongs to, and the step it
        // must follow to continue the open episode.
        let mut prev: Option<((i32, i64, i32), i64)> = None;
        let mut interrupted = false;
        let mut segment_exported = false;
        for row in rows {
            let key = (row.log_index, row.episode_id, row.segment);
            let same_segment = prev.is_some_and(|(k, _)| k == key);
            let follows = prev.is_some_and(|(k, s)| k == key && row.step_index == s + 1);
            if !same_segment {
                interrupted = false;
                segment_exported = false;
            }
            let Some(a) = row.a.as_ref().filter(|a| a.len() == 2) else {
                dropped += 1;
                interrupted = true;
                ex.close_episode()?;
                prev = Some((key, row.step_index));
                continue;
            };
            if row.z.len() != obs_dim {
                return Err(Error::NotADataset {
                    path: path.clone(),
                    reason: format!(
                        "a row's z has {} values, the manifest names {obs_dim}",
                        row.z.len()
                    ),
                });
            }
            if !follows || ex.open.is_none() {
                ex.close_episode()?;
                let sha = usize::try_from(row.log_index)
                    .ok()
                    .and_then(|i| manifest.inputs.get(i))
                    .map(|l| l.sha256.to_ascii_lowercase())
                    .ok_or_else(|| Error::NotADataset {
                        path: path.clone(),
                        reason: format!(
                            "a row names log_index {} not in the manifest",
                            row.log_index
                        ),
                    })?;
                if interrupted && segment_exported {
                    split += 1;
                }
                interrupted = false;
                segment_exported = true;
                ex.open_episode(d, &sha, &row, &manifest.task.name);
            }
            ex.push(&row.z, a);
            prev = Some((key, row.step_index));
        }
        ex.close_episode()?;
    }
    ex.flush_file()?;
    if ex.episodes.is_empty() {
        return Err(Error::refused(
            &opts.out,
            format!("no frame to export: all {dropped} rows have no action, nothing was written"),
        ));
    }
    write_meta(&ex, &manifests, opts, fps)?;
    let report = LeRobotReport {
        output: opts.out.display().to_string(),
        fps,
        episodes: ex.episodes.len() as u64,
        frames: ex.frames as u64,
        tasks: ex.tasks.len() as u64,
        data_files: ex.file_number as u64,
        rows_without_action_dropped: dropped,
        episodes_split_by_null_actions: split,
    };
    drop(ex);
    pending.commit_new()?;
    Ok(report)
}

fn write_json(dir: &Path, rel: &str, v: &Value) -> Result<(), Error> {
    let path = dir.join(rel);
    lfd_fs::create_parent_dir(&path)?;
    let mut text = serde_json::to_string_pretty(v).unwrap_or_default();
    text.push('\n');
    lfd_fs::write_new(&path, text.as_bytes())?;
    Ok(())
}

fn write_meta(
    ex: &Export<'_>,
    manifests: &[Manifest],
    opts: &LeRobotOptions,
    fps: u32,
) -> Result<(), Error> {
    let first = &manifests[0];
    let names = |dims: &[crate::Dim]| dims.iter().map(|d| d.name.clone()).collect::<Vec<_>>();
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let features = json!({
        "observation.state": {"dtype": "float32", "shape": [ex.obs_dim], "names": names(&first.task.observation)},
        "action": {"dtype": "float32", "shape": [2], "names": names(&first.task.action)},
        "timestamp": scalar("float32"),
        "frame_index": scalar("int64"),
        "episode_index": scalar("int64"),
        "index": scalar("int64"),
        "task_index": scalar("int64"),
    });
    let robot_type = manifests
        .iter()
        .map(|m| m.robot_profile.as_ref().map(|p| p.name.clone()))
        .reduce(|a, b| if a == b { a } else { None })
        .flatten();
    let n_eps = ex.episodes.len();
    let info = json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": n_eps,
        "total_frames": ex.frames,
        "total_tasks": ex.tasks.len(),
        "chunks_size": CHUNK_FILES,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": fps,
        "splits": {"train": format!("0:{n_eps}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": features,
    });
    write_json(ex.dir, "meta/info.json", &info)?;

    // Dataset statistics: the episodes' combined.
    let mut total: Vec<Stats> = ex.episodes[0]
        .stats
        .iter()
        .map(|s| Stats::new(s.mean.len()))
        .collect();
    for ep in &ex.episodes {
        for (t, s) in total.iter_mut().zip(&ep.stats) {
            t.merge(s);
        }
    }
    let stats: serde_json::Map<String, Value> = FEATURES
        .iter()
        .zip(&total)
        .map(|(f, s)| ((*f).to_string(), s.json()))
        .collect();
    write_json(ex.dir, "meta/stats.json", &Value::Object(stats))?;

    // Tasks: pandas reads `task` back as the index, as LeRobot expects.
    let task_index: Vec<i64> = (0..ex.tasks.len() as i64).collect();
    let tasks = batch(
        vec![
            ("task_index", Arc::new(Int64Array::from(task_index))),
            ("task", Arc::new(StringArray::from(ex.tasks.clone()))),
        ],
        "meta/tasks.parquet",
        ex.target,
    )?;
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "lfd-dataset", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.0.0"
    });
    // In the Arrow schema's metadata, where pyarrow's pandas conversion
    // looks for it.
    let schema = tasks
        .schema()
        .as_ref()
        .clone()
        .with_metadata(std::collections::HashMap::from([(
            "pandas".to_string(),
            pandas.to_string(),
        )]));
    let tasks = tasks
        .with_schema(Arc::new(schema))
        .map_err(|e| Error::parquet(ex.target.join("meta/tasks.parquet"), e))?;
    write_parquet(
        &ex.dir.join("meta/tasks.parquet"),
        &ex.target.join("meta/tasks.parquet"),
        &tasks,
        Vec::new(),
    )?;

    write_episodes(ex)?;

    let provenance = json!({
        "exported_by": {"name": env!("CARGO_PKG_NAME"), "version": env!("CARGO_PKG_VERSION")},
        "mapping": MAPPING,
        "task": {"name": first.task.name, "version": first.task.version},
        "units": {
            "observation.state": first.task.observation.iter().map(|d| d.unit.clone()).collect::<Vec<_>>(),
            "action": first.task.action.iter().map(|d| d.unit.clone()).collect::<Vec<_>>(),
            "timestamp": "s",
        },
        "datasets": opts.datasets.iter().zip(manifests).map(|(p, m)| json!({
            "name": p.file_name().map(|n| n.to_string_lossy().into_owned()),
            "rows": m.rows,
            "logs": m.inputs.iter().map(|l| json!({"name": l.name, "sha256": l.sha256})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    });
    write_json(ex.dir, "meta/lfd_provenance.json", &provenance)
}

fn write_episodes(ex: &Export<'_>) -> Result<(), Error> {
    let eps = &ex.episodes;
    let i64s = |f: &dyn Fn(&Episode) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from(eps.iter().map(f).collect::<Vec<_>>()))
    };
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for ep in eps {
        tasks.values().append_value(&ep.task);
        tasks.append(true);
    }
    let mut cols: Vec<(String, ArrayRef)> = vec![
        ("episode_index".into(), i64s(&|e| e.index)),
        ("tasks".into(), Arc::new(tasks.finish())),
        ("length".into(), i64s(&|e| e.length)),
        (
            "data/chunk_index".into(),
            i64s(&|e| (e.file_number / CHUNK_FILES) as i64),
        ),
        (
            "data/file_index".into(),
            i64s(&|e| (e.file_number % CHUNK_FILES) as i64),
        ),
        ("dataset_from_index".into(), i64s(&|e| e.from)),
        ("dataset_to_index".into(), i64s(&|e| e.from + e.length)),
        ("meta/episodes/chunk_index".into(), i64s(&|_| 0)),
        ("meta/episodes/file_index".into(), i64s(&|_| 0)),
    ];
    for (fi, feature) in FEATURES.iter().enumerate() {
        type Pick = fn(&Stats) -> Vec<f64>;
        let picks: [(&str, Pick); 4] = [
            ("min", |s| s.min.clone()),
            ("max", |s| s.max.clone()),
            ("mean", |s| s.mean.clone()),
            ("std", Stats::std),
        ];
        for (name, pick) in picks {
            let mut b = ListBuilder::new(Float64Builder::new());
            for ep in eps {
                b.values().append_slice(&pick(&ep.stats[fi]));
                b.append(true);
            }
            cols.push((format!("stats/{feature}/{name}"), Arc::new(b.finish())));
        }
        let mut b = ListBuilder::new(Int64Builder::new());
        for ep in eps {
            b.values().append_value(ep.stats[fi].n as i64);
            b.append(true);
        }
        cols.push((format!("stats/{feature}/count"), Arc::new(b.finish())));
    }
    let mut teacher = StringBuilder::new();
    for ep in eps {
        teacher.append_option(ep.teacher.as_deref());
    }
    cols.extend([
        (
            "lfd/source_dataset".to_string(),
            i64s(&|e| e.source_dataset as i64),
        ),
        (
            "lfd/log_sha256".to_string(),
            Arc::new(StringArray::from(
                eps.iter().map(|e| e.log_sha256.clone()).collect::<Vec<_>>(),
            )) as ArrayRef,
        ),
        ("lfd/episode_id".to_string(), i64s(&|e| e.source_episode_id)),
        ("lfd/segment".to_string(), i64s(&|e| i64::from(e.segment))),
        (
            "lfd/episode_kind".to_string(),
            Arc::new(StringArray::from(
                eps.iter().map(|e| e.kind.clone()).collect::<Vec<_>>(),
            )),
        ),
        ("lfd/teacher".to_string(), Arc::new(teacher.finish())),
    ]);
    let rel = "meta/episodes/chunk-000/file-000.parquet";
    let named: Vec<(&str, ArrayRef)> = cols.iter().map(|(n, a)| (n.as_str(), a.clone())).collect();
    let b = batch(named, rel, ex.target)?;
    write_parquet(&ex.dir.join(rel), &ex.target.join(rel), &b, Vec::new())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_statistics_equal_those_of_all_values() {
        let xs = [1.0, 2.0, 4.0, 8.0, -3.0];
        let mut all = Stats::new(1);
        let (mut a, mut b) = (Stats::new(1), Stats::new(1));
        for (i, x) in xs.iter().enumerate() {
            all.push(&[*x]);
            if i < 2 { a.push(&[*x]) } else { b.push(&[*x]) }
        }
        a.merge(&b);
        assert_eq!(a.n, 5);
        assert!((a.mean[0] - all.mean[0]).abs() < 1e-12);
        assert!((a.std()[0] - all.std()[0]).abs() < 1e-12);
        // np.std([1, 2, 4, 8, -3]): mean 2.4, squared deviations sum 65.2.
        assert!((all.std()[0] - (65.2f64 / 5.0).sqrt()).abs() < 1e-12);
        assert_eq!((a.min[0], a.max[0]), (-3.0, 8.0));
    }

    #[test]
    fn task_text_names_the_goal() {
        assert_eq!(
            task_text("positioning", Some([1.0, 0.5, -0.25])),
            "positioning: reach x=1.000 m, y=0.500 m, theta=-0.250 rad (odometry frame)"
        );
        assert_eq!(task_text("track", None), "track");
        assert_eq!(chunk_path("data", 1001), "data/chunk-001/file-001.parquet");
    }
}
