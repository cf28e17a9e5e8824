//! `apply`: steps datasets plus annotation files to a training set.
//!
//! Every demonstration episode of the datasets becomes demonstration points
//! (steps with no action are left out); every execution episode is
//! available as an [`ExecutionTrace`] for the annotations that name its log
//! and episode. The annotations are then applied in the order given through
//! one [`FeedbackSession`]: critiques raise the critique scales of the
//! points that predicted the critiqued steps, credit and operators add
//! points. Everything is checked before anything is written: a bad
//! annotation (unknown operator, segment outside the execution, a log no
//! dataset holds, an operator on a dimension the task lacks, the same
//! annotation twice) is an error naming the file and line, and no output
//! appears. The same inputs give a byte-identical training set.
//!
//! Feedback is routed for a policy kind ([`crate::kinds`]): the one asked
//! for (`--policy`), else the kind of the policy that ran the annotated
//! executions when they agree, else `lwr`. Each execution's kind and
//! sub-policies come from its steps dataset (the log's `lfd.run` metadata,
//! carried by the converter); an item that the execution's kind or the
//! training set's kind cannot use is refused, naming the file, the item and
//! the kinds that would use it.
//!
//! Takeovers ([`ApplyExtras::takeover_as_demonstration`], `lfd apply
//! --takeover-as-demonstration`): the steps of an execution during which
//! a teacher had taken over from the runtime (`action_source` = `teleop`
//! in an execution episode, steps schema v3) become demonstration points
//! too, teacher [`TAKEOVER_TEACHER`]: demonstrations from the states the
//! learner's own policy reached, where it went wrong (thesis line 1256).

use std::collections::BTreeMap;
use std::path::PathBuf;

use lfd_dataset::{EpisodeRows, episode_rows, read_steps};
use lfd_feedback::{
    AnnotationFile, ExecutionStep, ExecutionTrace, FeedbackSession, OperatorSet, PredictionInfo,
    SHIPPED_OPERATOR_SETS, default_operator_set, default_operator_set_name, demonstration_point_id,
    shipped_operator_set,
};
use lfd_policy::{CritiqueParams, Dataset, PointMeta, PolicyKind, PolicySummary, SourceKind};
use lfd_task::{Task, TaskContext, task_by_name};
use serde::Serialize;

use crate::Error;
use crate::files::{file_name, line_of_key, read_text, sha256_bytes, sha256_file};
use crate::kinds::check_annotation_kinds;
use crate::trainset::{
    AnnotationInput, AnnotationOrigin, InputFile, OperatorSetRecord, PointOrigin, TrainingSet,
    new_manifest,
};

/// Which advice-operators annotations may name.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum OperatorChoice {
    /// The thesis's set for the task (Table 5.3 for positioning).
    #[default]
    TaskDefault,
    /// A shipped set by name.
    Shipped(String),
    /// An operator-set file.
    File(PathBuf),
}

/// What to apply.
#[derive(Debug, Clone)]
pub struct ApplyOptions {
    /// Steps datasets (demonstrations and executions), in order.
    pub datasets: Vec<PathBuf>,
    /// Annotation files, applied in this order.
    pub annotations: Vec<PathBuf>,
    /// Task; when `None`, the task of the first dataset.
    pub task: Option<String>,
    /// Operator set.
    pub operators: OperatorChoice,
    /// The policy kind to route feedback for; `None`: the annotated
    /// executions' kind when they agree, else `lwr`.
    pub policy: Option<PolicyKind>,
    /// Binary Critiquing's `kappa` (default 0.1, thesis Algorithm 2).
    pub kappa: Option<f64>,
    /// Training set to write.
    pub out: PathBuf,
}

/// Options of an apply that older callers do not set (their default keeps
/// what [`apply`] always did).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ApplyExtras {
    /// The takeover steps of the executions become demonstration points
    /// (see the module documentation).
    pub takeover_as_demonstration: bool,
}

/// The `teacher` of a demonstration point made from a takeover step.
pub const TAKEOVER_TEACHER: &str = "takeover";

/// Whether a steps row is a teacher's takeover step of an execution.
fn is_takeover_row(kind: &str, r: &lfd_dataset::StepRecord) -> bool {
    kind == "execution" && r.action_source.as_deref() == Some("teleop")
}

/// What an apply did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ApplyReport {
    /// The training set written.
    pub out: PathBuf,
    /// Its SHA-256.
    pub sha256: String,
    /// Task.
    pub task: String,
    /// Rows in the training set.
    pub rows: u64,
    /// Rows per source kind.
    pub sources: BTreeMap<String, u64>,
    /// Demonstration steps left out for having no action.
    pub steps_without_action: u64,
    /// Execution episodes available for annotations.
    pub executions: u64,
    /// Per annotation: points added, critique steps.
    pub annotations: Vec<AnnotationInput>,
    /// Points whose critique scale is above 1.
    pub critiqued_points: u64,
    /// The policy kind the feedback was routed for.
    pub policy: PolicyKind,
    /// Demonstration points made from takeover steps (included in `rows`).
    pub takeover_points: u64,
}

/// One episode of one dataset (its index in the inputs, and its rows).
struct DatasetEpisode {
    dataset: usize,
    episode: EpisodeRows,
}

impl std::ops::Deref for DatasetEpisode {
    type Target = EpisodeRows;
    fn deref(&self) -> &EpisodeRows {
        &self.episode
    }
}

fn u64_of(v: i64) -> u64 {
    u64::try_from(v).unwrap_or(0)
}

/// Reads datasets and splits them into episodes, in file then row order.
fn read_episodes(
    paths: &[PathBuf],
    task: &dyn Task,
) -> Result<(Vec<DatasetEpisode>, Vec<InputFile>, ExecutionPolicies), Error> {
    let mut episodes: Vec<DatasetEpisode> = Vec::new();
    let mut inputs = Vec::new();
    let mut policies = ExecutionPolicies::new();
    let mut seen: BTreeMap<(String, u64), usize> = BTreeMap::new();
    for (di, path) in paths.iter().enumerate() {
        let (manifest, rows) = read_steps(path)?;
        if manifest.task.name != task.name() || manifest.task.version != task.version() {
            return Err(Error::Mismatch {
                path: path.clone(),
                reason: format!(
                    "dataset is for task `{}` v{}, this apply is for `{}` v{}",
                    manifest.task.name,
                    manifest.task.version,
                    task.name(),
                    task.version()
                ),
            });
        }
        inputs.push(InputFile {
            name: file_name(path),
            sha256: sha256_file(path)?,
        });
        for log in &manifest.inputs {
            if let Some(v) = &log.policy {
                let summary: PolicySummary = serde_json::from_value(v.clone()).map_err(|e| {
                    Error::bad(
                        path,
                        format!("log {}: its recorded policy does not parse: {e}", log.name),
                    )
                })?;
                policies.insert(log.sha256.to_ascii_lowercase(), (path.clone(), summary));
            }
        }
        for episode in episode_rows(&manifest, rows).map_err(|reason| Error::bad(path, reason))? {
            let key = (episode.log_sha256.clone(), episode.episode_id);
            if let Some(&other) = seen.get(&key) {
                return Err(Error::Mismatch {
                    path: path.clone(),
                    reason: format!(
                        "episode {} of log {} is also in {}: give each dataset once",
                        key.1,
                        key.0,
                        paths[other].display()
                    ),
                });
            }
            seen.insert(key, di);
            episodes.push(DatasetEpisode {
                dataset: di,
                episode,
            });
        }
    }
    Ok((episodes, inputs, policies))
}

/// Per execution log (by SHA-256): the dataset that said so and the policy
/// that ran it. A log missing here was run by an `lwr` policy (logs from
/// before policy kinds) or is a demonstration.
type ExecutionPolicies = BTreeMap<String, (PathBuf, PolicySummary)>;

fn kind_of_log(policies: &ExecutionPolicies, log_sha256: &str) -> PolicyKind {
    policies
        .get(&log_sha256.to_ascii_lowercase())
        .map_or(PolicyKind::Lwr, |(_, s)| s.kind)
}

fn trace_of(e: &EpisodeRows) -> ExecutionTrace {
    let context = e
        .rows
        .iter()
        .find_map(|r| r.goal)
        .map_or_else(TaskContext::none, |g| {
            TaskContext::goal_pose(g[0], g[1], g[2])
        });
    let steps = e
        .rows
        .iter()
        .filter_map(|r| {
            let a = r.a.clone()?;
            let prediction = match (r.predicting_point_id, r.support_distance) {
                (Some(id), Some(d)) => Some(PredictionInfo {
                    predicting_point_id: u64_of(id),
                    support_distance: d,
                    predicting_sq_distance: r.predicting_sq_distance,
                    sub_policy: r.sub_policy.clone(),
                }),
                _ => None,
            };
            Some(ExecutionStep::from_pose(
                u64_of(r.step_index),
                r.t_s,
                r.pose,
                r.v_mps,
                r.omega_radps,
                r.z.clone(),
                a,
                prediction,
            ))
        })
        .collect();
    ExecutionTrace {
        log_sha256: e.log_sha256.clone(),
        episode_id: e.episode_id,
        context,
        primitive: e.rows.first().and_then(|r| r.primitive.clone()),
        steps,
    }
}

/// The operator set chosen, and its record.
pub fn operator_set(
    choice: &OperatorChoice,
    task: &dyn Task,
) -> Result<(OperatorSet, Option<OperatorSetRecord>), Error> {
    let spec = task.action_spec();
    let shipped_record = |name: &str| {
        SHIPPED_OPERATOR_SETS
            .iter()
            .find(|s| s.name == name)
            .map(|s| OperatorSetRecord {
                name: s.name.to_owned(),
                file: s.path.to_owned(),
                sha256: sha256_bytes(s.text.as_bytes()),
            })
    };
    match choice {
        OperatorChoice::TaskDefault => {
            let set = default_operator_set(task)?;
            let record = default_operator_set_name(task.name()).and_then(shipped_record);
            Ok((set, record))
        }
        OperatorChoice::Shipped(name) => {
            let set = shipped_operator_set(name, &spec)?;
            Ok((set, shipped_record(name)))
        }
        OperatorChoice::File(path) => {
            let text = read_text(path)?;
            let set = OperatorSet::parse(&path.display().to_string(), &text, &spec)?;
            let record = OperatorSetRecord {
                name: set.name().to_owned(),
                file: file_name(path),
                sha256: sha256_bytes(text.as_bytes()),
            };
            Ok((set, Some(record)))
        }
    }
}

/// Builds the training set in memory (no file is written).
pub fn build_training_set(opts: &ApplyOptions) -> Result<(TrainingSet, ApplyReport), Error> {
    build_training_set_with(opts, ApplyExtras::default())
}

/// [`build_training_set`] with the extras.
pub fn build_training_set_with(
    opts: &ApplyOptions,
    extras: ApplyExtras,
) -> Result<(TrainingSet, ApplyReport), Error> {
    let first = opts
        .datasets
        .first()
        .ok_or_else(|| Error::bad(&opts.out, "no dataset given"))?;
    let task_name = match &opts.task {
        Some(t) => t.clone(),
        None => lfd_dataset::read_manifest(first)?.task.name,
    };
    let task = task_by_name(&task_name).map_err(|source| Error::Task {
        path: first.clone(),
        source,
    })?;
    let (episodes, dataset_inputs, policies) = read_episodes(&opts.datasets, task.as_ref())?;
    let (operators, operator_record) = operator_set(&opts.operators, task.as_ref())?;

    // Demonstration points first, in dataset and row order.
    let mut dataset = Dataset::new(task.obs_dim(), task.action_spec().len())
        .map_err(|e| Error::policy(first, "dataset", e))?;
    let mut origins = Vec::new();
    let mut without_action = 0u64;
    let mut takeover_points = 0u64;
    let mut traces: BTreeMap<(String, u64), usize> = BTreeMap::new();
    let mut trace_list = Vec::new();
    for e in &episodes {
        if e.kind == "demonstration" {
            for r in &e.rows {
                let Some(a) = &r.a else {
                    without_action += 1;
                    continue;
                };
                let step = u64_of(r.step_index);
                let id = demonstration_point_id(&e.log_sha256, e.episode_id, step);
                let mut meta = PointMeta::new(
                    id,
                    SourceKind::Demonstration,
                    r.teacher.as_deref().unwrap_or("unknown"),
                );
                meta.primitive = r.primitive.clone();
                dataset.push(meta, &r.z, a).map_err(|err| {
                    Error::policy(&opts.datasets[e.dataset], "demonstration point", err)
                })?;
                origins.push(PointOrigin {
                    log_sha256: e.log_sha256.clone(),
                    episode_id: e.episode_id,
                    step_index: step,
                    annotation: None,
                    sub_policy: None,
                });
            }
        } else {
            if extras.takeover_as_demonstration {
                for r in e.rows.iter().filter(|r| is_takeover_row(&e.kind, r)) {
                    let Some(a) = &r.a else { continue };
                    let step = u64_of(r.step_index);
                    let id = demonstration_point_id(&e.log_sha256, e.episode_id, step);
                    let mut meta = PointMeta::new(id, SourceKind::Demonstration, TAKEOVER_TEACHER);
                    meta.primitive = r.primitive.clone();
                    dataset.push(meta, &r.z, a).map_err(|err| {
                        Error::policy(&opts.datasets[e.dataset], "takeover point", err)
                    })?;
                    origins.push(PointOrigin {
                        log_sha256: e.log_sha256.clone(),
                        episode_id: e.episode_id,
                        step_index: step,
                        annotation: None,
                        sub_policy: None,
                    });
                    takeover_points += 1;
                }
            }
            traces.insert((e.log_sha256.clone(), e.episode_id), trace_list.len());
            trace_list.push(trace_of(e));
        }
    }

    // Parse every annotation and find its execution before applying any.
    let mut files = Vec::with_capacity(opts.annotations.len());
    for path in &opts.annotations {
        let text = read_text(path)?;
        let shown = path.display().to_string();
        let file = AnnotationFile::parse(&shown, &text)?;
        let exec = &file.annotation().execution;
        let key = (exec.log_sha256.to_ascii_lowercase(), exec.episode_id);
        let index = match traces.get(&key) {
            Some(&i) => i,
            None => {
                let same_log: Vec<String> = traces
                    .keys()
                    .filter(|(s, _)| *s == key.0)
                    .map(|(_, e)| e.to_string())
                    .collect();
                let (line, reason) = if same_log.is_empty() {
                    let known: Vec<String> = traces.keys().map(|(s, _)| s.clone()).collect();
                    (
                        line_of_key(&text, "log_sha256"),
                        format!(
                            "annotation is for log sha256 {}, but no execution in the datasets \
                             given is from that log (their logs: {})",
                            key.0,
                            if known.is_empty() {
                                "none".into()
                            } else {
                                known.join(", ")
                            }
                        ),
                    )
                } else {
                    (
                        line_of_key(&text, "episode"),
                        format!(
                            "annotation is for episode {} of log {}, but the datasets hold \
                             executions {} of it",
                            key.1,
                            key.0,
                            same_log.join(", ")
                        ),
                    )
                };
                return Err(Error::AnnotationTarget {
                    at: format!("{shown}:{line}"),
                    reason,
                });
            }
        };
        files.push((file, index));
    }
    let execution_kinds: Vec<PolicyKind> = files
        .iter()
        .map(|(f, _)| kind_of_log(&policies, &f.annotation().execution.log_sha256))
        .collect();
    let set_kind = match opts.policy {
        Some(k) => k,
        None => match execution_kinds.first() {
            Some(k) if execution_kinds.iter().all(|e| e == k) => *k,
            _ => PolicyKind::Lwr,
        },
    };
    for ((file, _), (exec_kind, path)) in files
        .iter()
        .zip(execution_kinds.iter().zip(&opts.annotations))
    {
        check_annotation_kinds(file, &path.display().to_string(), *exec_kind, set_kind)?;
    }
    let mut session = FeedbackSession::new(
        task_by_name(&task_name).map_err(|source| Error::Task {
            path: first.clone(),
            source,
        })?,
        operators,
    )?;
    if let Some(kappa) = opts.kappa {
        session = session.with_critique_params(CritiqueParams {
            kappa,
            ..CritiqueParams::default()
        })?;
    }
    let inputs: Vec<(&AnnotationFile, &ExecutionTrace)> =
        files.iter().map(|(f, i)| (f, &trace_list[*i])).collect();
    let batches = session.apply_all(&inputs)?;

    let mut manifest = new_manifest(task.as_ref());
    manifest.policy_kind = set_kind;
    manifest.operator_set = operator_record;
    manifest.datasets = dataset_inputs;
    for (batch, path) in batches.iter().zip(&opts.annotations) {
        batch.apply_to(&mut dataset).map_err(|e| Error::Mismatch {
            path: path.clone(),
            reason: format!("{e} (was the execution run by a policy fitted on these datasets?)"),
        })?;
        let routes = fps_routes(set_kind, &policies, batch, path)?;
        for (p, sub_policy) in batch.points.iter().zip(routes) {
            origins.push(PointOrigin {
                log_sha256: batch.log_sha256.clone(),
                episode_id: batch.episode_id,
                step_index: p.origin.step_index,
                annotation: Some(AnnotationOrigin {
                    file: file_name(path),
                    content_sha256: p.origin.annotation_sha256.clone(),
                    item_index: u32::try_from(p.origin.item_index).unwrap_or(u32::MAX),
                    item_line: u32::try_from(p.origin.item_line).unwrap_or(u32::MAX),
                    operator: p.origin.operator.clone(),
                    param: p.origin.param.clone(),
                }),
                sub_policy,
            });
        }
        manifest.annotations.push(AnnotationInput {
            name: file_name(path),
            sha256: batch.annotation_file_sha256.clone(),
            content_sha256: batch.annotation_sha256.clone(),
            log_sha256: batch.log_sha256.clone(),
            episode_id: batch.episode_id,
            points: batch.points.len() as u64,
            critique_steps: batch.critiques.len() as u64,
        });
        manifest.critique = batch.critique_params;
    }
    let mut set = TrainingSet {
        dataset,
        origins,
        manifest,
    };
    set.refresh_counts();
    let report = ApplyReport {
        out: opts.out.clone(),
        sha256: String::new(),
        task: task_name,
        rows: set.manifest.rows,
        sources: set.manifest.sources.clone(),
        steps_without_action: without_action,
        executions: trace_list.len() as u64,
        annotations: set.manifest.annotations.clone(),
        critiqued_points: set.manifest.critiqued_points,
        policy: set_kind,
        takeover_points,
    };
    Ok((set, report))
}

/// For an `fps` training set, the dataset each of the batch's points goes
/// to: on an `fps` execution by [`lfd_feedback::FpsRouter`]; on an
/// execution of one primitive's own policy (phase 1, thesis 6.1.2), that
/// primitive. Other kinds route by source kind at fit time: all `None`.
fn fps_routes(
    set_kind: PolicyKind,
    policies: &ExecutionPolicies,
    batch: &lfd_feedback::FeedbackBatch,
    path: &std::path::Path,
) -> Result<Vec<Option<String>>, Error> {
    if set_kind != PolicyKind::Fps {
        return Ok(vec![None; batch.points.len()]);
    }
    let summary = policies.get(&batch.log_sha256.to_ascii_lowercase());
    match summary {
        Some((_, s)) if s.kind == PolicyKind::Fps => {
            let router = lfd_feedback::FpsRouter::from_summary(s);
            batch
                .points
                .iter()
                .map(|p| router.route_name(p).map(Some).map_err(Error::from))
                .collect()
        }
        _ => batch
            .points
            .iter()
            .map(|p| match &p.primitive {
                Some(prim) => Ok(Some(prim.clone())),
                None => Err(Error::AnnotationTarget {
                    at: format!("{}:{}", path.display(), p.origin.item_line),
                    reason: format!(
                        "item {} adds points to an `fps` training set from an execution that \
                         was neither run by an `fps` policy nor labelled with a primitive \
                         (`lfd-run --primitive NAME`): no dataset to route them to",
                        p.origin.item_index
                    ),
                }),
            })
            .collect(),
    }
}

/// Runs `apply`: builds the training set and writes it (temporary name,
/// then rename). On any error nothing is written.
pub fn apply(opts: &ApplyOptions) -> Result<ApplyReport, Error> {
    apply_with(opts, ApplyExtras::default())
}

/// [`apply`] with the extras (`lfd apply --takeover-as-demonstration`, and
/// what a pipeline arm option calls).
pub fn apply_with(opts: &ApplyOptions, extras: ApplyExtras) -> Result<ApplyReport, Error> {
    let mut inputs: Vec<&std::path::Path> = opts.datasets.iter().map(PathBuf::as_path).collect();
    inputs.extend(opts.annotations.iter().map(PathBuf::as_path));
    if let OperatorChoice::File(path) = &opts.operators {
        inputs.push(path);
    }
    crate::files::check_output(&opts.out, &inputs)?;
    let (set, mut report) = build_training_set_with(opts, extras)?;
    if set.dataset.is_empty() {
        return Err(Error::bad(
            &opts.out,
            "the training set would be empty: no demonstration step with an action, and no \
             feedback point",
        ));
    }
    let bytes = set.to_parquet_bytes(&opts.out)?;
    report.sha256 = sha256_bytes(&bytes);
    crate::files::write_atomically(&opts.out, &bytes)?;
    Ok(report)
}

impl std::fmt::Display for ApplyReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "training set {} ({} rows, task {})",
            self.out.display(),
            self.rows,
            self.task
        )?;
        for (k, v) in &self.sources {
            writeln!(f, "  {k}: {v}")?;
        }
        if self.steps_without_action > 0 {
            writeln!(
                f,
                "  demonstration steps without an action, left out: {}",
                self.steps_without_action
            )?;
        }
        for a in &self.annotations {
            writeln!(
                f,
                "  {}: {} points, {} critique steps (log {}, episode {})",
                a.name,
                a.points,
                a.critique_steps,
                &a.log_sha256[..a.log_sha256.len().min(12)],
                a.episode_id
            )?;
        }
        if self.takeover_points > 0 {
            writeln!(
                f,
                "  demonstration points from takeovers: {}",
                self.takeover_points
            )?;
        }
        if self.critiqued_points > 0 {
            writeln!(
                f,
                "  points with a raised critique scale: {}",
                self.critiqued_points
            )?;
        }
        writeln!(f, "  sha256 {}", self.sha256)
    }
}
