//! Writing and reading steps files.
//!
//! The writer streams: rows are appended to column builders, turned into a
//! record batch every [`BATCH_ROWS`] rows and handed to the Parquet writer,
//! which holds at most one row group ([`ROW_GROUP_ROWS`]) before flushing.
//! It writes to an exclusive temporary beside the target (`lfd-fs`: a
//! unique name, created with `O_EXCL | O_NOFOLLOW`, so a planted link is
//! never followed) and renames it into place only when the file is
//! complete; dropping an unfinished writer removes the temporary file, so a
//! failed or interrupted conversion leaves the old dataset (or none), never
//! half of one, and its errors name the dataset, not the temporary.

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use lfd_fs::PendingFile;
use std::sync::Arc;

use arrow_array::builder::{
    FixedSizeListBuilder, Float64Builder, Int32Builder, Int64Builder, StringBuilder,
};
use arrow_array::{
    Array, ArrayRef, FixedSizeListArray, Float64Array, Int32Array, Int64Array, RecordBatch,
    StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;

use crate::Error;
use crate::manifest::Manifest;
use crate::resample::{EpisodeInfo, Step};
use crate::schema::{
    MANIFEST_KEY, OLDEST_READABLE_SCHEMA_VERSION, ROW_GROUP_ROWS, SCHEMA_VERSION,
    SCHEMA_VERSION_KEY, ZSTD_LEVEL, arrow_schema,
};

/// Target size of a data page before compression: small enough that the
/// pages being filled (one per column) stay a few MiB in all, large enough
/// that page headers cost nothing (8,192 doubles).
pub const DATA_PAGE_BYTES: usize = 64 * 1024;

/// Rows per record batch handed to the Parquet writer.
pub const BATCH_ROWS: usize = 8_192;

fn to_i64(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

fn item_field() -> Arc<Field> {
    Arc::new(Field::new("item", DataType::Float64, false))
}

struct Builders {
    log_index: Int32Builder,
    episode_id: Int64Builder,
    episode_kind: StringBuilder,
    segment: Int32Builder,
    step_index: Int64Builder,
    time_ns: Int64Builder,
    t_s: Float64Builder,
    status_time_ns: Int64Builder,
    x_m: Float64Builder,
    y_m: Float64Builder,
    theta_rad: Float64Builder,
    v_mps: Float64Builder,
    omega_radps: Float64Builder,
    goal_x_m: Float64Builder,
    goal_y_m: Float64Builder,
    goal_theta_rad: Float64Builder,
    z: FixedSizeListBuilder<Float64Builder>,
    a: FixedSizeListBuilder<Float64Builder>,
    action_source: StringBuilder,
    action_time_ns: Int64Builder,
    support_distance: Float64Builder,
    predicting_point_id: Int64Builder,
    predicting_sq_distance: Float64Builder,
    critique_scale: Float64Builder,
    sub_policy: StringBuilder,
    selection_probability: Float64Builder,
    selection_draw: Float64Builder,
    support_class: StringBuilder,
    teacher: StringBuilder,
    primitive: StringBuilder,
}

impl Builders {
    fn new(obs_dim: i32, action_dim: i32) -> Self {
        Self {
            log_index: Int32Builder::new(),
            episode_id: Int64Builder::new(),
            episode_kind: StringBuilder::new(),
            segment: Int32Builder::new(),
            step_index: Int64Builder::new(),
            time_ns: Int64Builder::new(),
            t_s: Float64Builder::new(),
            status_time_ns: Int64Builder::new(),
            x_m: Float64Builder::new(),
            y_m: Float64Builder::new(),
            theta_rad: Float64Builder::new(),
            v_mps: Float64Builder::new(),
            omega_radps: Float64Builder::new(),
            goal_x_m: Float64Builder::new(),
            goal_y_m: Float64Builder::new(),
            goal_theta_rad: Float64Builder::new(),
            z: FixedSizeListBuilder::new(Float64Builder::new(), obs_dim).with_field(item_field()),
            a: FixedSizeListBuilder::new(Float64Builder::new(), action_dim)
                .with_field(item_field()),
            action_source: StringBuilder::new(),
            action_time_ns: Int64Builder::new(),
            support_distance: Float64Builder::new(),
            predicting_point_id: Int64Builder::new(),
            predicting_sq_distance: Float64Builder::new(),
            critique_scale: Float64Builder::new(),
            sub_policy: StringBuilder::new(),
            selection_probability: Float64Builder::new(),
            selection_draw: Float64Builder::new(),
            support_class: StringBuilder::new(),
            teacher: StringBuilder::new(),
            primitive: StringBuilder::new(),
        }
    }

    /// The arrays, in [`crate::COLUMNS`] order; resets the builders.
    fn finish(&mut self) -> Vec<ArrayRef> {
        vec![
            Arc::new(self.log_index.finish()),
            Arc::new(self.episode_id.finish()),
            Arc::new(self.episode_kind.finish()),
            Arc::new(self.segment.finish()),
            Arc::new(self.step_index.finish()),
            Arc::new(self.time_ns.finish()),
            Arc::new(self.t_s.finish()),
            Arc::new(self.status_time_ns.finish()),
            Arc::new(self.x_m.finish()),
            Arc::new(self.y_m.finish()),
            Arc::new(self.theta_rad.finish()),
            Arc::new(self.v_mps.finish()),
            Arc::new(self.omega_radps.finish()),
            Arc::new(self.goal_x_m.finish()),
            Arc::new(self.goal_y_m.finish()),
            Arc::new(self.goal_theta_rad.finish()),
            Arc::new(self.z.finish()),
            Arc::new(self.a.finish()),
            Arc::new(self.action_source.finish()),
            Arc::new(self.action_time_ns.finish()),
            Arc::new(self.support_distance.finish()),
            Arc::new(self.predicting_point_id.finish()),
            Arc::new(self.predicting_sq_distance.finish()),
            Arc::new(self.critique_scale.finish()),
            Arc::new(self.sub_policy.finish()),
            Arc::new(self.selection_probability.finish()),
            Arc::new(self.selection_draw.finish()),
            Arc::new(self.support_class.finish()),
            Arc::new(self.teacher.finish()),
            Arc::new(self.primitive.finish()),
        ]
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriteSummary {
    /// The file, now in place.
    pub path: PathBuf,
    /// Rows written.
    pub rows: u64,
    /// Row groups written.
    pub row_groups: usize,
}

/// A steps file being written.
pub struct StepsWriter {
    path: PathBuf,
    schema: Arc<Schema>,
    writer: Option<ArrowWriter<BufWriter<PendingFile>>>,
    builders: Builders,
    obs_dim: usize,
    action_dim: usize,
    buffered: usize,
    rows: u64,
}

impl std::fmt::Debug for StepsWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StepsWriter")
            .field("path", &self.path)
            .field("rows", &self.rows)
            .finish_non_exhaustive()
    }
}

impl StepsWriter {
    /// Starts a file for a task with these dimensions. Nothing appears at
    /// `path` until [`StepsWriter::finish`].
    pub fn create(path: &Path, obs_dim: usize, action_dim: usize) -> Result<Self, Error> {
        let (Ok(obs_i32), Ok(act_i32)) = (i32::try_from(obs_dim), i32::try_from(action_dim)) else {
            return Err(Error::parquet(
                path,
                "observation or action dimension too large",
            ));
        };
        let file = PendingFile::create(path)?;
        let schema = Arc::new(arrow_schema(obs_dim, action_dim));
        let level = ZstdLevel::try_new(ZSTD_LEVEL).map_err(|e| Error::parquet(path, e))?;
        // Dictionary encoding only where values repeat (labels, ids): for
        // measured floats it never pays, and each dictionary is a buffer of
        // up to a page that a long conversion would fill.
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(level))
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_statistics_enabled(EnabledStatistics::Chunk)
            .set_dictionary_enabled(false)
            .set_data_page_size_limit(DATA_PAGE_BYTES);
        for c in crate::COLUMNS.iter().filter(|c| c.dictionary) {
            props = props.set_column_dictionary_enabled(ColumnPath::from(c.name), true);
        }
        let props = props.build();
        let writer = ArrowWriter::try_new(
            BufWriter::with_capacity(1 << 20, file),
            schema.clone(),
            Some(props),
        )
        .map_err(|e| Error::parquet(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            schema,
            writer: Some(writer),
            builders: Builders::new(obs_i32, act_i32),
            obs_dim,
            action_dim,
            buffered: 0,
            rows: 0,
        })
    }

    /// Rows appended so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Appends one step. `z` must have the observation dimension given to
    /// [`StepsWriter::create`].
    pub fn push(
        &mut self,
        log_index: i32,
        ep: &EpisodeInfo,
        step: &Step,
        z: &[f64],
    ) -> Result<(), Error> {
        if z.len() != self.obs_dim {
            return Err(Error::parquet(
                &self.path,
                format!(
                    "observation has {} values, the schema {}",
                    z.len(),
                    self.obs_dim
                ),
            ));
        }
        let b = &mut self.builders;
        b.log_index.append_value(log_index);
        b.episode_id.append_value(i64::from(ep.episode_id));
        b.episode_kind.append_value(ep.kind.as_str());
        b.segment.append_value(step.segment);
        b.step_index.append_value(to_i64(step.step_index));
        b.time_ns.append_value(to_i64(step.time_ns));
        b.t_s
            .append_value(step.time_ns.saturating_sub(ep.start_ns) as f64 * 1e-9);
        b.status_time_ns.append_value(to_i64(step.status.time_ns));
        b.x_m.append_value(step.status.x_m);
        b.y_m.append_value(step.status.y_m);
        b.theta_rad.append_value(step.status.theta_rad);
        b.v_mps.append_value(step.status.v_mps);
        b.omega_radps.append_value(step.status.omega_radps);
        b.goal_x_m.append_option(ep.goal.map(|g| g[0]));
        b.goal_y_m.append_option(ep.goal.map(|g| g[1]));
        b.goal_theta_rad.append_option(ep.goal.map(|g| g[2]));
        b.z.values().append_slice(z);
        b.z.append(true);
        match step.action {
            Some((a, source, at)) => {
                for i in 0..self.action_dim {
                    b.a.values().append_value(a.get(i).copied().unwrap_or(0.0));
                }
                b.a.append(true);
                b.action_source.append_value(source.as_str());
                b.action_time_ns.append_value(to_i64(at));
            }
            None => {
                // A null list slot still holds `action_dim` (non-null) values.
                for _ in 0..self.action_dim {
                    b.a.values().append_value(0.0);
                }
                b.a.append(false);
                b.action_source.append_null();
                b.action_time_ns.append_null();
            }
        }
        let policy = step.policy.as_ref();
        b.support_distance
            .append_option(policy.and_then(|p| p.support_distance));
        b.predicting_point_id
            .append_option(policy.and_then(|p| p.predicting_point_id));
        b.predicting_sq_distance
            .append_option(policy.and_then(|p| p.predicting_sq_distance));
        b.critique_scale
            .append_option(policy.and_then(|p| p.critique_scale));
        b.sub_policy
            .append_option(policy.and_then(|p| p.sub_policy.as_deref()));
        b.selection_probability
            .append_option(policy.and_then(|p| p.selection_probability));
        b.selection_draw
            .append_option(policy.and_then(|p| p.selection_draw));
        b.support_class
            .append_option(policy.and_then(|p| p.support_class.as_deref()));
        b.teacher.append_option(ep.teacher.as_deref());
        b.primitive.append_option(ep.primitive.as_deref());
        self.buffered += 1;
        self.rows += 1;
        if self.buffered >= BATCH_ROWS {
            self.flush_batch()?;
        }
        Ok(())
    }

    fn flush_batch(&mut self) -> Result<(), Error> {
        if self.buffered == 0 {
            return Ok(());
        }
        self.buffered = 0;
        let batch = RecordBatch::try_new(self.schema.clone(), self.builders.finish())
            .map_err(|e| Error::parquet(&self.path, e))?;
        let Some(w) = self.writer.as_mut() else {
            return Err(Error::parquet(&self.path, "writer already finished"));
        };
        w.write(&batch).map_err(|e| self.write_error(e))
    }

    /// Writes the footer with `manifest`, syncs, and renames the file into
    /// place.
    pub fn finish(mut self, manifest: &Manifest) -> Result<WriteSummary, Error> {
        self.flush_batch()?;
        let Some(mut w) = self.writer.take() else {
            return Err(Error::parquet(&self.path, "writer already finished"));
        };
        w.append_key_value_metadata(KeyValue::new(MANIFEST_KEY.to_string(), manifest.to_json()));
        w.append_key_value_metadata(KeyValue::new(
            SCHEMA_VERSION_KEY.to_string(),
            SCHEMA_VERSION.to_string(),
        ));
        // Close the last row group, then write the footer and take the
        // buffered temporary back; sync and rename it (a failure drops the
        // temporary).
        w.flush().map_err(|e| self.write_error(e))?;
        let row_groups = w.flushed_row_groups().len();
        let buffered = w.into_inner().map_err(|e| self.write_error(e))?;
        let pending = buffered
            .into_inner()
            .map_err(|e| Error::from(lfd_fs::Error::io(&self.path, "write", e.into_error())))?;
        pending.commit()?;
        Ok(WriteSummary {
            path: self.path.clone(),
            rows: self.rows,
            row_groups,
        })
    }
}

impl StepsWriter {
    /// A Parquet writer's error: an I/O failure underneath (a full disk)
    /// is said as such, naming the dataset; anything else is Parquet's.
    fn write_error(&self, e: parquet::errors::ParquetError) -> Error {
        match e {
            parquet::errors::ParquetError::External(inner) => {
                match inner.downcast::<std::io::Error>() {
                    Ok(io) => lfd_fs::Error::io(&self.path, "write", *io).into(),
                    Err(other) => Error::parquet(&self.path, other),
                }
            }
            other => Error::parquet(&self.path, other),
        }
    }
}

/// One row of a steps file, owned.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// `log_index`.
    pub log_index: i32,
    /// `episode_id`.
    pub episode_id: i64,
    /// `episode_kind`.
    pub episode_kind: String,
    /// `segment`.
    pub segment: i32,
    /// `step_index`.
    pub step_index: i64,
    /// `time_ns`.
    pub time_ns: i64,
    /// `t_s`.
    pub t_s: f64,
    /// `status_time_ns`.
    pub status_time_ns: i64,
    /// `x_m`, `y_m`, `theta_rad`.
    pub pose: [f64; 3],
    /// `v_mps`.
    pub v_mps: f64,
    /// `omega_radps`.
    pub omega_radps: f64,
    /// `goal_x_m`, `goal_y_m`, `goal_theta_rad`.
    pub goal: Option<[f64; 3]>,
    /// `z`.
    pub z: Vec<f64>,
    /// `a`.
    pub a: Option<Vec<f64>>,
    /// `action_source`.
    pub action_source: Option<String>,
    /// `action_time_ns`.
    pub action_time_ns: Option<i64>,
    /// `support_distance`.
    pub support_distance: Option<f64>,
    /// `predicting_point_id`.
    pub predicting_point_id: Option<i64>,
    /// `predicting_sq_distance`.
    pub predicting_sq_distance: Option<f64>,
    /// `critique_scale`.
    pub critique_scale: Option<f64>,
    /// `sub_policy`.
    pub sub_policy: Option<String>,
    /// `selection_probability` (null in version 1 files).
    pub selection_probability: Option<f64>,
    /// `selection_draw` (null in version 1 files).
    pub selection_draw: Option<f64>,
    /// `support_class` (null in version 1 files).
    pub support_class: Option<String>,
    /// `teacher`.
    pub teacher: Option<String>,
    /// `primitive`.
    pub primitive: Option<String>,
}

/// Reads the manifest from a steps file's footer.
pub fn read_manifest(path: &Path) -> Result<Manifest, Error> {
    let file = lfd_fs::open_regular(path)?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| Error::parquet(path, e))?;
    manifest_of(
        path,
        builder.metadata().file_metadata().key_value_metadata(),
    )
}

fn manifest_of(path: &Path, kv: Option<&Vec<KeyValue>>) -> Result<Manifest, Error> {
    let not = |reason: String| Error::NotADataset {
        path: path.to_path_buf(),
        reason,
    };
    let text = kv
        .and_then(|kv| kv.iter().find(|k| k.key == MANIFEST_KEY))
        .and_then(|k| k.value.clone())
        .ok_or_else(|| not(format!("no `{MANIFEST_KEY}` footer metadata")))?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| not(format!("manifest does not parse: {e}")))?;
    if !(OLDEST_READABLE_SCHEMA_VERSION..=SCHEMA_VERSION).contains(&manifest.schema_version) {
        return Err(not(format!(
            "schema version {}, this build reads {OLDEST_READABLE_SCHEMA_VERSION} to \
             {SCHEMA_VERSION}",
            manifest.schema_version
        )));
    }
    Ok(manifest)
}

fn column<'a, T: 'static>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a T, Error> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| Error::NotADataset {
            path: path.to_path_buf(),
            reason: format!("column `{name}` is missing or has another type"),
        })
}

fn opt_str(a: &StringArray, i: usize) -> Option<String> {
    a.is_valid(i).then(|| a.value(i).to_string())
}

fn opt_f64(a: &Float64Array, i: usize) -> Option<f64> {
    a.is_valid(i).then(|| a.value(i))
}

fn opt_i64(a: &Int64Array, i: usize) -> Option<i64> {
    a.is_valid(i).then(|| a.value(i))
}

fn list_values(a: &FixedSizeListArray, i: usize, path: &Path) -> Result<Vec<f64>, Error> {
    let v = a.value(i);
    let f = v
        .as_any()
        .downcast_ref::<Float64Array>()
        .ok_or_else(|| Error::NotADataset {
            path: path.to_path_buf(),
            reason: "list column of another item type".into(),
        })?;
    Ok(f.values().to_vec())
}

/// Reads a whole steps file (manifest and rows). For tests and small
/// datasets; readers of large ones use Parquet directly.
pub fn read_steps(path: &Path) -> Result<(Manifest, Vec<StepRecord>), Error> {
    let file = lfd_fs::open_regular(path)?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| Error::parquet(path, e))?;
    let manifest = manifest_of(
        path,
        builder.metadata().file_metadata().key_value_metadata(),
    )?;
    let reader = builder.build().map_err(|e| Error::parquet(path, e))?;
    let mut out = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| Error::parquet(path, e))?;
        let i32c = |n| column::<Int32Array>(&batch, n, path);
        let i64c = |n| column::<Int64Array>(&batch, n, path);
        let f64c = |n| column::<Float64Array>(&batch, n, path);
        let strc = |n| column::<StringArray>(&batch, n, path);
        let listc = |n| column::<FixedSizeListArray>(&batch, n, path);
        let (log_index, episode_id, kind, segment) = (
            i32c("log_index")?,
            i64c("episode_id")?,
            strc("episode_kind")?,
            i32c("segment")?,
        );
        let (step_index, time_ns, t_s, status_time_ns) = (
            i64c("step_index")?,
            i64c("time_ns")?,
            f64c("t_s")?,
            i64c("status_time_ns")?,
        );
        let (x, y, th, v, w) = (
            f64c("x_m")?,
            f64c("y_m")?,
            f64c("theta_rad")?,
            f64c("v_mps")?,
            f64c("omega_radps")?,
        );
        let (gx, gy, gt) = (
            f64c("goal_x_m")?,
            f64c("goal_y_m")?,
            f64c("goal_theta_rad")?,
        );
        let (z, a, src, at) = (
            listc("z")?,
            listc("a")?,
            strc("action_source")?,
            i64c("action_time_ns")?,
        );
        let (sd, pid, sp) = (
            f64c("support_distance")?,
            i64c("predicting_point_id")?,
            strc("sub_policy")?,
        );
        let (sq, cs) = (f64c("predicting_sq_distance")?, f64c("critique_scale")?);
        let (teacher, primitive) = (strc("teacher")?, strc("primitive")?);
        // Version 1 files have no selection columns: those read as nulls.
        let v2 = manifest.schema_version >= 2;
        let (selp, draw, class) = if v2 {
            (
                Some(f64c("selection_probability")?),
                Some(f64c("selection_draw")?),
                Some(strc("support_class")?),
            )
        } else {
            (None, None, None)
        };
        for i in 0..batch.num_rows() {
            let goal = match (opt_f64(gx, i), opt_f64(gy, i), opt_f64(gt, i)) {
                (Some(a), Some(b), Some(c)) => Some([a, b, c]),
                _ => None,
            };
            out.push(StepRecord {
                log_index: log_index.value(i),
                episode_id: episode_id.value(i),
                episode_kind: kind.value(i).to_string(),
                segment: segment.value(i),
                step_index: step_index.value(i),
                time_ns: time_ns.value(i),
                t_s: t_s.value(i),
                status_time_ns: status_time_ns.value(i),
                pose: [x.value(i), y.value(i), th.value(i)],
                v_mps: v.value(i),
                omega_radps: w.value(i),
                goal,
                z: list_values(z, i, path)?,
                a: if a.is_valid(i) {
                    Some(list_values(a, i, path)?)
                } else {
                    None
                },
                action_source: opt_str(src, i),
                action_time_ns: opt_i64(at, i),
                support_distance: opt_f64(sd, i),
                predicting_point_id: opt_i64(pid, i),
                predicting_sq_distance: opt_f64(sq, i),
                critique_scale: opt_f64(cs, i),
                sub_policy: opt_str(sp, i),
                selection_probability: selp.and_then(|c| opt_f64(c, i)),
                selection_draw: draw.and_then(|c| opt_f64(c, i)),
                support_class: class.and_then(|c| opt_str(c, i)),
                teacher: opt_str(teacher, i),
                primitive: opt_str(primitive, i),
            });
        }
    }
    Ok((manifest, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("lfd-dataset-pq-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch");
        dir
    }

    fn entries(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect()
    }

    #[test]
    fn a_full_disk_is_said_naming_the_dataset_and_the_temporary_goes() {
        // Injected: the error the Parquet writer returns when a write of
        // the temporary fails with ENOSPC.
        let dir = scratch("full");
        let out = dir.join("d.parquet");
        let w = StepsWriter::create(&out, 3, 2).expect("create");
        assert_eq!(entries(&dir).len(), 1, "the temporary exists");
        let full = std::io::Error::from(std::io::ErrorKind::StorageFull);
        let e = w.write_error(parquet::errors::ParquetError::External(Box::new(full)));
        let msg = e.to_string();
        assert!(msg.starts_with(&format!("{}:", out.display())), "{msg}");
        assert!(msg.contains("the disk is full"), "{msg}");
        assert!(!msg.contains(".tmp"), "{msg}");
        drop(w);
        assert!(entries(&dir).is_empty(), "left: {:?}", entries(&dir));
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn a_version_1_file_reads_with_nulls_for_the_selection_columns() {
        // A version 1 file is a version 2 file without the three columns
        // and with the older manifest: made here from the fixture.
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/datasets/exec-positioning.parquet");
        let (manifest, rows) = read_steps(&fixture).expect("fixture");
        assert!(rows.iter().any(|r| r.support_class.is_some()));
        let builder =
            ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(&fixture).expect("open"))
                .expect("builder");
        let batches: Vec<RecordBatch> = builder
            .build()
            .expect("reader")
            .map(|b| b.expect("batch"))
            .collect();
        let new = ["selection_probability", "selection_draw", "support_class"];
        let keep: Vec<usize> = batches[0]
            .schema()
            .fields()
            .iter()
            .enumerate()
            .filter(|(_, f)| !new.contains(&f.name().as_str()))
            .map(|(i, _)| i)
            .collect();
        let dir = scratch("v1");
        let out = dir.join("v1.parquet");
        let schema = Arc::new(batches[0].schema().project(&keep).expect("project"));
        let mut w =
            ArrowWriter::try_new(std::fs::File::create(&out).expect("create"), schema, None)
                .expect("writer");
        for b in &batches {
            w.write(&b.project(&keep).expect("project")).expect("write");
        }
        let mut v1 = manifest.clone();
        v1.schema_version = 1;
        w.append_key_value_metadata(KeyValue::new(MANIFEST_KEY.into(), v1.to_json()));
        w.close().expect("close");

        let (m1, rows1) = read_steps(&out).expect("a version 1 file reads");
        assert_eq!(m1.schema_version, 1);
        assert_eq!(rows1.len(), rows.len());
        for (old, new) in rows1.iter().zip(&rows) {
            assert_eq!(old.selection_probability, None);
            assert_eq!(old.selection_draw, None);
            assert_eq!(old.support_class, None);
            let mut same = new.clone();
            same.selection_probability = None;
            same.selection_draw = None;
            same.support_class = None;
            assert_eq!(old, &same);
        }
        // A version 2 file missing a column is damaged, not old.
        let mut v2 = manifest;
        v2.schema_version = 2;
        let out2 = dir.join("v2-missing.parquet");
        let schema = Arc::new(batches[0].schema().project(&keep).expect("project"));
        let mut w =
            ArrowWriter::try_new(std::fs::File::create(&out2).expect("create"), schema, None)
                .expect("writer");
        w.write(&batches[0].project(&keep).expect("project"))
            .expect("write");
        w.append_key_value_metadata(KeyValue::new(MANIFEST_KEY.into(), v2.to_json()));
        w.close().expect("close");
        let e = read_steps(&out2).expect_err("missing column");
        assert!(e.to_string().contains("selection_probability"), "{e}");
        // And a version from the future is refused by name.
        let mut v9 = m1;
        v9.schema_version = 9;
        let out9 = dir.join("v9.parquet");
        let schema = Arc::new(batches[0].schema().project(&keep).expect("project"));
        let mut w =
            ArrowWriter::try_new(std::fs::File::create(&out9).expect("create"), schema, None)
                .expect("writer");
        w.append_key_value_metadata(KeyValue::new(MANIFEST_KEY.into(), v9.to_json()));
        w.close().expect("close");
        let e = read_manifest(&out9).expect_err("future");
        assert!(e.to_string().contains("schema version 9"), "{e}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn a_link_planted_at_the_old_temporary_name_is_not_followed() {
        // The old writer created `.NAME.tmp-PID` with create-and-truncate.
        let dir = scratch("link");
        let victim = dir.join("victim");
        std::fs::write(&victim, b"precious").expect("victim");
        let out = dir.join("d.parquet");
        let planted = dir.join(format!(".d.parquet.tmp-{}", std::process::id()));
        std::os::unix::fs::symlink(&victim, &planted).expect("plant");
        let w = StepsWriter::create(&out, 3, 2).expect("create");
        drop(w);
        assert_eq!(std::fs::read(&victim).expect("victim"), b"precious");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
