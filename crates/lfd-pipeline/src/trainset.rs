//! The training set: the rows a policy is fitted on, as a Parquet table.
//!
//! One row per point of the policy core's [`Dataset`], in point order: its
//! stable id, source kind, teacher, primitive, critique scale, `z`, `a`,
//! and where it came from (the log, episode and step it was recorded or
//! executed at, and for feedback points the annotation file, its content
//! hash, the item index and line, and the operator and parameter). The
//! footer key `lfd.manifest` holds a [`TrainingManifest`]: task, operator
//! set, every input dataset and annotation with its hash, the software
//! version, and counts. The same inputs give the same bytes.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{
    FixedSizeListBuilder, Float64Builder, Int32Builder, Int64Builder, StringBuilder,
};
use arrow_array::{
    Array, ArrayRef, FixedSizeListArray, Float64Array, Int32Array, Int64Array, RecordBatch,
    StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use lfd_policy::{CritiqueParams, Dataset, PointMeta, PolicyKind, SourceKind};
use lfd_task::{ActionSpec, ObservationSpec};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};

use crate::files::write_atomically;
use crate::{Error, SOFTWARE_VERSION};

/// Table kind recorded in the manifest.
pub const TRAINING_TABLE_KIND: &str = "lfd.training_set";
/// Version of the column layout and manifest. Version 2 added the
/// `sub_policy` column and the manifest's `policy_kind`; version 1 sets
/// still read (every point unrouted, kind `lwr`).
pub const TRAINING_SCHEMA_VERSION: u32 = 2;
/// Footer key of the manifest (the steps table's key, another table kind).
pub const TRAINING_MANIFEST_KEY: &str = "lfd.manifest";

/// Columns of the training-set table: name, type, nullable, meaning.
pub const TRAINING_COLUMNS: &[(&str, &str, bool, &str)] = &[
    (
        "point_id",
        "int64",
        false,
        "Stable id derived from the point's origin (lfd-feedback ids).",
    ),
    (
        "source",
        "utf8",
        false,
        "`demonstration`, `positive_credit` or `correction`.",
    ),
    (
        "teacher",
        "utf8",
        false,
        "Who demonstrated, or who gave the feedback.",
    ),
    (
        "primitive",
        "utf8",
        true,
        "Primitive (sub-policy) label, if any.",
    ),
    (
        "critique_scale",
        "float64",
        false,
        "Critique scale m (starts at 1; raised by critiques).",
    ),
    (
        "z",
        "fixed_size_list<float64>[obs_dim]",
        false,
        "Observation.",
    ),
    (
        "a",
        "fixed_size_list<float64>[action_dim]",
        false,
        "Action.",
    ),
    (
        "log_sha256",
        "utf8",
        false,
        "SHA-256 of the log the point was recorded or executed in.",
    ),
    ("episode_id", "int64", false, "Episode within that log."),
    (
        "step_index",
        "int64",
        false,
        "Step of that episode (the steps table's step_index).",
    ),
    (
        "annotation_file",
        "utf8",
        true,
        "Feedback points: file name of the annotation that made the point.",
    ),
    (
        "annotation_sha256",
        "utf8",
        true,
        "Feedback points: content hash of that annotation.",
    ),
    (
        "item_index",
        "int32",
        true,
        "Feedback points: 0-based index of the item in the annotation.",
    ),
    (
        "item_line",
        "int32",
        true,
        "Feedback points: line of the item's [[item]] header.",
    ),
    (
        "operator",
        "utf8",
        true,
        "Corrections: the advice-operator.",
    ),
    (
        "param",
        "utf8",
        true,
        "Corrections: its parameter, if it takes one.",
    ),
    (
        "sub_policy",
        "utf8",
        true,
        "FPS feedback points: the sub-policy dataset routing put the point in \
         (a primitive, or `feedback:<primitive>`). Null otherwise: demonstrations \
         go by their primitive, DWL points by their source.",
    ),
];

/// Where a point came from, beyond what [`PointMeta`] holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointOrigin {
    /// SHA-256 of the log the point was recorded or executed in.
    pub log_sha256: String,
    /// Episode within that log.
    pub episode_id: u64,
    /// Step of that episode.
    pub step_index: u64,
    /// For feedback points: the annotation and item that made it.
    pub annotation: Option<AnnotationOrigin>,
    /// FPS feedback points: the sub-policy dataset routing chose.
    pub sub_policy: Option<String>,
}

/// The annotation item that made a feedback point.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AnnotationOrigin {
    /// File name of the annotation.
    pub file: String,
    /// Its content hash.
    pub content_sha256: String,
    /// Item index (0-based).
    pub item_index: u32,
    /// Line of the item's header.
    pub item_line: u32,
    /// Operator, for corrections.
    pub operator: Option<String>,
    /// Its parameter.
    pub param: Option<String>,
}

/// A named input with its hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputFile {
    /// File name (no directory).
    pub name: String,
    /// SHA-256 of its bytes.
    pub sha256: String,
}

/// An annotation applied to make a training set.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnnotationInput {
    /// File name.
    pub name: String,
    /// SHA-256 of the file's bytes.
    pub sha256: String,
    /// Content hash (the id of the annotation).
    pub content_sha256: String,
    /// The execution's log.
    pub log_sha256: String,
    /// The execution's episode.
    pub episode_id: u64,
    /// Points it added.
    pub points: u64,
    /// Critique steps it applied.
    pub critique_steps: u64,
}

/// The task a training set is for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskRecord {
    /// Task name.
    pub name: String,
    /// Its version.
    pub version: u32,
    /// Observation layout.
    pub observation: ObservationSpec,
    /// Action layout and limits.
    pub action: ActionSpec,
}

/// The operator set feedback was applied with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorSetRecord {
    /// Set name.
    pub name: String,
    /// File it was read from (shipped path or given file name).
    pub file: String,
    /// SHA-256 of that file's text.
    pub sha256: String,
}

/// The training set's manifest (footer metadata).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingManifest {
    /// Always [`TRAINING_TABLE_KIND`].
    pub table_kind: String,
    /// [`TRAINING_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Software that wrote it ([`SOFTWARE_VERSION`]).
    pub software: String,
    /// The task.
    pub task: TaskRecord,
    /// The policy kind the feedback was routed for (`lwr` in version 1).
    #[serde(default = "lwr_kind")]
    pub policy_kind: PolicyKind,
    /// The operator set annotations were resolved with.
    pub operator_set: Option<OperatorSetRecord>,
    /// The critique parameters.
    pub critique: CritiqueParams,
    /// Steps datasets read, in the order given.
    pub datasets: Vec<InputFile>,
    /// Annotations applied, in the order applied.
    pub annotations: Vec<AnnotationInput>,
    /// Rows in the table.
    pub rows: u64,
    /// Rows per source kind.
    pub sources: BTreeMap<String, u64>,
    /// Points whose critique scale is above 1.
    pub critiqued_points: u64,
}

/// A training set in memory: the policy core's dataset, each point's origin
/// (aligned with the dataset's point order) and the manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingSet {
    /// Points.
    pub dataset: Dataset,
    /// Origin of point `i` at index `i`.
    pub origins: Vec<PointOrigin>,
    /// Manifest.
    pub manifest: TrainingManifest,
}

fn lwr_kind() -> PolicyKind {
    PolicyKind::Lwr
}

fn source_from_str(s: &str) -> Option<SourceKind> {
    [
        SourceKind::Demonstration,
        SourceKind::PositiveCredit,
        SourceKind::Correction,
    ]
    .into_iter()
    .find(|k| k.as_str() == s)
}

fn item_field() -> Arc<Field> {
    Arc::new(Field::new("item", DataType::Float64, false))
}

fn schema(obs_dim: usize, action_dim: usize) -> Arc<Schema> {
    let list = |n: usize| DataType::FixedSizeList(item_field(), i32::try_from(n).unwrap_or(1));
    let fields: Vec<Field> = TRAINING_COLUMNS
        .iter()
        .map(|(name, ty, nullable, _)| {
            let dt = match *ty {
                "int64" => DataType::Int64,
                "int32" => DataType::Int32,
                "float64" => DataType::Float64,
                "utf8" => DataType::Utf8,
                t if t.contains("obs_dim") => list(obs_dim),
                _ => list(action_dim),
            };
            Field::new(*name, dt, *nullable)
        })
        .collect();
    Arc::new(Schema::new(fields))
}

fn to_i64(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

impl TrainingSet {
    /// Recomputes the manifest's counts from the points.
    pub fn refresh_counts(&mut self) {
        let mut sources = BTreeMap::new();
        let mut critiqued = 0;
        for m in self.dataset.metas() {
            *sources.entry(m.source.as_str().to_owned()).or_insert(0) += 1;
            if m.critique_scale > 1.0 {
                critiqued += 1;
            }
        }
        self.manifest.rows = self.dataset.len() as u64;
        self.manifest.sources = sources;
        self.manifest.critiqued_points = critiqued;
    }

    /// The table as Parquet bytes (deterministic).
    pub fn to_parquet_bytes(&self, path_for_errors: &Path) -> Result<Vec<u8>, Error> {
        let d = &self.dataset;
        let (obs_dim, action_dim) = (d.obs_dim(), d.action_dim());
        let err = |e: &dyn std::fmt::Display| Error::parquet(path_for_errors, e);
        let mut id = Int64Builder::new();
        let mut source = StringBuilder::new();
        let mut teacher = StringBuilder::new();
        let mut primitive = StringBuilder::new();
        let mut scale = Float64Builder::new();
        let mut z = FixedSizeListBuilder::new(Float64Builder::new(), obs_dim as i32)
            .with_field(item_field());
        let mut a = FixedSizeListBuilder::new(Float64Builder::new(), action_dim as i32)
            .with_field(item_field());
        let mut log = StringBuilder::new();
        let mut episode = Int64Builder::new();
        let mut step = Int64Builder::new();
        let mut ann_file = StringBuilder::new();
        let mut ann_sha = StringBuilder::new();
        let mut item_index = Int32Builder::new();
        let mut item_line = Int32Builder::new();
        let mut operator = StringBuilder::new();
        let mut param = StringBuilder::new();
        let mut sub_policy = StringBuilder::new();
        if self.origins.len() != d.len() {
            return Err(Error::bad(
                path_for_errors,
                format!("{} origins for {} points", self.origins.len(), d.len()),
            ));
        }
        for (i, o) in self.origins.iter().enumerate() {
            let m = d.meta(i);
            id.append_value(to_i64(m.id));
            source.append_value(m.source.as_str());
            teacher.append_value(&m.teacher);
            primitive.append_option(m.primitive.as_deref());
            scale.append_value(m.critique_scale);
            z.values().append_slice(d.observation(i));
            z.append(true);
            a.values().append_slice(d.action(i));
            a.append(true);
            log.append_value(&o.log_sha256);
            episode.append_value(to_i64(o.episode_id));
            step.append_value(to_i64(o.step_index));
            let ann = o.annotation.as_ref();
            ann_file.append_option(ann.map(|x| x.file.as_str()));
            ann_sha.append_option(ann.map(|x| x.content_sha256.as_str()));
            item_index.append_option(ann.map(|x| i32::try_from(x.item_index).unwrap_or(i32::MAX)));
            item_line.append_option(ann.map(|x| i32::try_from(x.item_line).unwrap_or(i32::MAX)));
            operator.append_option(ann.and_then(|x| x.operator.as_deref()));
            param.append_option(ann.and_then(|x| x.param.as_deref()));
            sub_policy.append_option(o.sub_policy.as_deref());
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(id.finish()),
            Arc::new(source.finish()),
            Arc::new(teacher.finish()),
            Arc::new(primitive.finish()),
            Arc::new(scale.finish()),
            Arc::new(z.finish()),
            Arc::new(a.finish()),
            Arc::new(log.finish()),
            Arc::new(episode.finish()),
            Arc::new(step.finish()),
            Arc::new(ann_file.finish()),
            Arc::new(ann_sha.finish()),
            Arc::new(item_index.finish()),
            Arc::new(item_line.finish()),
            Arc::new(operator.finish()),
            Arc::new(param.finish()),
            Arc::new(sub_policy.finish()),
        ];
        let schema = schema(obs_dim, action_dim);
        let batch = RecordBatch::try_new(schema.clone(), columns).map_err(|e| err(&e))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(
                ZstdLevel::try_new(3).map_err(|e| err(&e))?,
            ))
            .build();
        let mut out = Vec::new();
        let mut w = ArrowWriter::try_new(&mut out, schema, Some(props)).map_err(|e| err(&e))?;
        w.write(&batch).map_err(|e| err(&e))?;
        let manifest = serde_json::to_string(&self.manifest).map_err(|e| err(&e))?;
        w.append_key_value_metadata(KeyValue::new(TRAINING_MANIFEST_KEY.to_owned(), manifest));
        w.close().map_err(|e| err(&e))?;
        Ok(out)
    }

    /// Writes the table to `path` (temporary name, then rename).
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let bytes = self.to_parquet_bytes(path)?;
        write_atomically(path, &bytes)
    }

    /// Reads a training set written by [`TrainingSet::write`].
    pub fn read(path: &Path) -> Result<Self, Error> {
        let file = crate::files::open_input(path)?;
        let not = |reason: String| Error::bad(path, format!("not a training set: {reason}"));
        let builder = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| not(format!("not Parquet ({e})")))?;
        let text = builder
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .and_then(|kv| kv.iter().find(|k| k.key == TRAINING_MANIFEST_KEY))
            .and_then(|k| k.value.clone())
            .ok_or_else(|| not(format!("no `{TRAINING_MANIFEST_KEY}` footer metadata")))?;
        let kind = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v.get("table_kind")?.as_str().map(str::to_owned))
            .unwrap_or_default();
        if kind != TRAINING_TABLE_KIND {
            return Err(not(format!(
                "table kind `{kind}` (a steps dataset? `lfd apply` makes a training set of it)"
            )));
        }
        let manifest: TrainingManifest = serde_json::from_str(&text)
            .map_err(|e| not(format!("manifest does not parse: {e}")))?;
        if !(1..=TRAINING_SCHEMA_VERSION).contains(&manifest.schema_version) {
            return Err(not(format!(
                "schema version {}, this build reads {TRAINING_SCHEMA_VERSION}",
                manifest.schema_version
            )));
        }
        let obs_dim = manifest.task.observation.len();
        let action_dim = manifest.task.action.len();
        let mut dataset =
            Dataset::new(obs_dim, action_dim).map_err(|e| Error::policy(path, "dataset", e))?;
        let mut origins = Vec::new();
        let reader = builder.build().map_err(|e| Error::parquet(path, e))?;
        for batch in reader {
            let batch = batch.map_err(|e| Error::parquet(path, e))?;
            read_batch(path, &batch, &mut dataset, &mut origins)?;
        }
        Ok(Self {
            dataset,
            origins,
            manifest,
        })
    }
}

fn col<'a, T: 'static>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a T, Error> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| {
            Error::bad(
                path,
                format!("not a training set: column `{name}` is missing or has another type"),
            )
        })
}

fn list_row(a: &FixedSizeListArray, i: usize, path: &Path) -> Result<Vec<f64>, Error> {
    let v = a.value(i);
    let f = v
        .as_any()
        .downcast_ref::<Float64Array>()
        .ok_or_else(|| Error::bad(path, "list column of another item type"))?;
    Ok(f.values().to_vec())
}

fn read_batch(
    path: &Path,
    batch: &RecordBatch,
    dataset: &mut Dataset,
    origins: &mut Vec<PointOrigin>,
) -> Result<(), Error> {
    let s = |n| col::<StringArray>(batch, n, path);
    let i64c = |n| col::<Int64Array>(batch, n, path);
    let i32c = |n| col::<Int32Array>(batch, n, path);
    let (id, source, teacher, primitive) = (
        i64c("point_id")?,
        s("source")?,
        s("teacher")?,
        s("primitive")?,
    );
    let scale = col::<Float64Array>(batch, "critique_scale", path)?;
    let z = col::<FixedSizeListArray>(batch, "z", path)?;
    let a = col::<FixedSizeListArray>(batch, "a", path)?;
    let (log, episode, step) = (s("log_sha256")?, i64c("episode_id")?, i64c("step_index")?);
    let (ann_file, ann_sha) = (s("annotation_file")?, s("annotation_sha256")?);
    let (item_index, item_line) = (i32c("item_index")?, i32c("item_line")?);
    let (operator, param) = (s("operator")?, s("param")?);
    // Version 1 sets have no `sub_policy` column.
    let sub_policy = match batch.column_by_name("sub_policy") {
        None => None,
        Some(_) => Some(s("sub_policy")?),
    };
    let opt = |a: &StringArray, i: usize| a.is_valid(i).then(|| a.value(i).to_owned());
    for i in 0..batch.num_rows() {
        let row = i + 1 + dataset.len();
        let kind = source_from_str(source.value(i)).ok_or_else(|| {
            Error::bad(
                path,
                format!("row {row}: unknown source `{}`", source.value(i)),
            )
        })?;
        let pid = u64::try_from(id.value(i))
            .map_err(|_| Error::bad(path, format!("row {row}: negative point id")))?;
        let mut meta = PointMeta::new(pid, kind, teacher.value(i));
        meta.primitive = opt(primitive, i);
        meta.critique_scale = scale.value(i);
        dataset
            .push(meta, &list_row(z, i, path)?, &list_row(a, i, path)?)
            .map_err(|e| Error::policy(path, "reading points", e))?;
        let annotation = if ann_sha.is_valid(i) {
            Some(AnnotationOrigin {
                file: opt(ann_file, i).unwrap_or_default(),
                content_sha256: ann_sha.value(i).to_owned(),
                item_index: u32::try_from(item_index.value(i)).unwrap_or(0),
                item_line: u32::try_from(item_line.value(i)).unwrap_or(0),
                operator: opt(operator, i),
                param: opt(param, i),
            })
        } else {
            None
        };
        origins.push(PointOrigin {
            log_sha256: log.value(i).to_owned(),
            episode_id: u64::try_from(episode.value(i)).unwrap_or(0),
            step_index: u64::try_from(step.value(i)).unwrap_or(0),
            annotation,
            sub_policy: sub_policy.and_then(|c| opt(c, i)),
        });
    }
    Ok(())
}

/// A manifest for a new training set of `task`.
pub fn new_manifest(task: &dyn lfd_task::Task) -> TrainingManifest {
    TrainingManifest {
        table_kind: TRAINING_TABLE_KIND.to_owned(),
        schema_version: TRAINING_SCHEMA_VERSION,
        software: SOFTWARE_VERSION.to_owned(),
        task: TaskRecord {
            name: task.name().to_owned(),
            version: task.version(),
            observation: task.observation_spec(),
            action: task.action_spec(),
        },
        policy_kind: PolicyKind::Lwr,
        operator_set: None,
        critique: CritiqueParams::default(),
        datasets: Vec::new(),
        annotations: Vec::new(),
        rows: 0,
        sources: BTreeMap::new(),
        critiqued_points: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// id, source kind, critique scale, z, a, (item index, item line).
    type Row = (u64, u8, f64, [f64; 3], [f64; 2], Option<(u32, u32)>);

    fn set_of(rows: &[Row]) -> TrainingSet {
        let task = lfd_task::task_by_name("positioning").expect("task");
        let mut dataset = Dataset::new(3, 2).expect("dims");
        let mut origins = Vec::new();
        for (i, (id, kind, scale, z, a, ann)) in rows.iter().enumerate() {
            let source = [
                SourceKind::Demonstration,
                SourceKind::PositiveCredit,
                SourceKind::Correction,
            ][usize::from(*kind % 3)];
            let mut meta = PointMeta::new(*id, source, "t");
            meta.critique_scale = *scale;
            if i % 2 == 0 {
                meta.primitive = Some("left".into());
            }
            if dataset.push(meta, z, a).is_err() {
                continue; // a duplicate id drawn by the strategy
            }
            origins.push(PointOrigin {
                log_sha256: format!("{:064x}", id),
                episode_id: i as u64,
                step_index: *id % 1000,
                annotation: ann.map(|(item, line)| AnnotationOrigin {
                    file: "a.toml".into(),
                    content_sha256: "ab".repeat(32),
                    item_index: item,
                    item_line: line,
                    operator: (item % 2 == 0).then(|| "turn_tightness".to_owned()),
                    param: (item % 4 == 0).then(|| "more".to_owned()),
                }),
                sub_policy: (i % 3 == 0).then(|| "feedback:left".to_owned()),
            });
        }
        let mut set = TrainingSet {
            dataset,
            origins,
            manifest: new_manifest(task.as_ref()),
        };
        set.refresh_counts();
        set
    }

    proptest! {
        #[test]
        fn parquet_round_trip_is_exact_and_deterministic(
            rows in proptest::collection::vec(
                (0u64..(1 << 62), 0u8..3, 1.0f64..1e6,
                 proptest::array::uniform3(-1e3f64..1e3), proptest::array::uniform2(-2.0f64..2.0),
                 proptest::option::of((0u32..50, 1u32..500))),
                1..40,
            )
        ) {
            let set = set_of(&rows);
            let dir = std::env::temp_dir().join(format!("lfd-trainset-prop-{}", std::process::id()));
            let path = dir.join("t.parquet");
            set.write(&path).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let back = TrainingSet::read(&path).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(&back, &set);
            let again = set.to_parquet_bytes(&path).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(std::fs::read(&path).map_err(|e| TestCaseError::fail(e.to_string()))?, again);
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    #[test]
    fn a_steps_dataset_is_not_a_training_set() {
        let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/datasets/demo-positioning.parquet");
        let err = TrainingSet::read(&fixture).expect_err("a steps table");
        let text = err.to_string();
        assert!(
            text.contains("demo-positioning.parquet") && text.contains("lfd apply"),
            "{text}"
        );
    }
}
