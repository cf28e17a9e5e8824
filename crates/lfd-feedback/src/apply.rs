//! Applying annotation files to execution traces (thesis Algorithms 2 and 3;
//! ALGORITHMS sections 5 and 7).
//!
//! - `critique`: for every step of the segment, in order, the predicting
//!   point's critique scale grows by `kappa / max(l_t, floor)` (BC). Scales
//!   are therefore a pure function of the demonstrations and the ordered
//!   critiques: apply the batches in the same order and get the same scales,
//!   bit for bit.
//! - `credit`: every executed point `(z, a)` of the segment is added
//!   unchanged, as a positive-credit point.
//! - an action operator: every point `(z, a')` is added, `a'` the corrected
//!   action ([`crate::OperatorSet::correct_actions`]).
//! - `reset_goal`: every point `(z', a)` is added, where `z'` is the task's
//!   own observation of the step's recorded state against a new goal: the
//!   pose recorded at the *last step of the segment*. The choice: the
//!   segment's own last pose is the pose the selected actions actually led
//!   to, and it depends on nothing outside the teacher's selection (a
//!   segment ending at the last step of the run has no later pose to use).
//!
//! Every new point's id is [`crate::feedback_point_id`] of the annotation's
//! content hash, the item index and the step index, and the point records
//! that origin. A session refuses to apply the same annotation (same
//! content hash) twice. All checks run before any output is made: an error
//! returns nothing, and leaves the session as it was.

use std::collections::BTreeMap;

use lfd_policy::{CritiqueParams, CritiqueReport, CritiqueStep, Dataset, PointMeta, SourceKind};
use lfd_task::Task;

use crate::annotation::{AnnotationFile, Feedback, Segment};
use crate::error::{Error, Location};
use crate::ids::feedback_point_id;
use crate::operators::{OperatorKind, OperatorSet, ResolvedOperator};
use crate::trace::{ExecutionTrace, PredictionInfo};

/// Where a new point or a critique came from.
#[derive(Debug, Clone, PartialEq)]
pub struct PointOrigin {
    /// File name of the annotation, as given to the parser.
    pub annotation_file: String,
    /// Content hash of the annotation (the id's input).
    pub annotation_sha256: String,
    /// Index of the item in the annotation (0-based).
    pub item_index: usize,
    /// Line of the item's `[[item]]` header.
    pub item_line: usize,
    /// Step index of the executed step.
    pub step_index: u64,
    /// Operator name, for corrections.
    pub operator: Option<String>,
    /// Operator parameter, for corrections with one.
    pub param: Option<String>,
    /// How the executed step was predicted (FPS routing needs it).
    pub prediction: Option<PredictionInfo>,
}

/// A point to add to a training set.
#[derive(Debug, Clone, PartialEq)]
pub struct NewPoint {
    /// Stable id derived from the origin.
    pub id: u64,
    /// `PositiveCredit` (credit) or `Correction` (operator).
    pub source: SourceKind,
    /// The annotation's teacher.
    pub teacher: String,
    /// The execution's primitive label, if any.
    pub primitive: Option<String>,
    /// Observation.
    pub observation: Vec<f64>,
    /// Action.
    pub action: Vec<f64>,
    /// Origin.
    pub origin: PointOrigin,
}

impl NewPoint {
    /// The policy core's metadata for this point (critique scale 1).
    pub fn meta(&self) -> PointMeta {
        let meta = PointMeta::new(self.id, self.source, &self.teacher);
        match &self.primitive {
            Some(p) => meta.with_primitive(p),
            None => meta,
        }
    }
}

/// One step's critique of the point that predicted it.
#[derive(Debug, Clone, PartialEq)]
pub struct CritiqueUpdate {
    /// The predicting point.
    pub point_id: u64,
    /// `l_t`, squared scaled distance of the query to that point.
    pub sq_distance: f64,
    /// `kappa / max(l_t, floor)`, the amount its scale grows by.
    pub increment: f64,
    /// Origin (no operator; the prediction is the step's).
    pub origin: PointOrigin,
}

/// Everything one annotation file does to the training data, in item order
/// and, within an item, step order.
#[derive(Debug, Clone, PartialEq)]
pub struct FeedbackBatch {
    /// File name of the annotation.
    pub annotation_file: String,
    /// SHA-256 of the file's bytes.
    pub annotation_file_sha256: String,
    /// Content hash of the annotation.
    pub annotation_sha256: String,
    /// The teacher.
    pub teacher: String,
    /// The execution's log hash.
    pub log_sha256: String,
    /// The execution's episode.
    pub episode_id: u64,
    /// Critique updates, in order.
    pub critiques: Vec<CritiqueUpdate>,
    /// New points, in order.
    pub points: Vec<NewPoint>,
    /// The critique parameters the increments were computed with.
    pub critique_params: CritiqueParams,
}

impl FeedbackBatch {
    /// The critiques as the policy core's [`Dataset::apply_critique`] takes them.
    pub fn critique_steps(&self) -> Vec<CritiqueStep> {
        self.critiques
            .iter()
            .map(|c| CritiqueStep {
                point_id: c.point_id,
                sq_distance: c.sq_distance,
            })
            .collect()
    }

    /// Applies the batch to one dataset: critiques first (they concern
    /// existing points), then the new points. All or nothing: on error the
    /// dataset is unchanged. For policies with several datasets (FPS, DWL),
    /// route the points with [`crate::FpsRouter`] or [`crate::DwlSource`]
    /// and the critiques to the dataset holding each point instead.
    pub fn apply_to(&self, dataset: &mut Dataset) -> Result<CritiqueReport, Error> {
        let mut next = dataset.clone();
        let report = if self.critiques.is_empty() {
            CritiqueReport::default()
        } else {
            next.apply_critique(&self.critique_steps(), &self.critique_params)
                .map_err(|source| Error::Policy {
                    what: "applying critiques",
                    source,
                })?
        };
        for p in &self.points {
            next.push(p.meta(), &p.observation, &p.action)
                .map_err(|source| Error::Policy {
                    what: "adding feedback points",
                    source,
                })?;
        }
        *dataset = next;
        Ok(report)
    }
}

#[derive(Debug, Clone, Copy)]
enum Resolved {
    Critique,
    Credit,
    Operator(ResolvedOperator),
}

impl Resolved {
    fn kind_name(self) -> &'static str {
        match self {
            Self::Critique => "critique",
            Self::Credit => "credit",
            Self::Operator(_) => "operator",
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct ResolvedItem {
    index: usize,
    line: usize,
    /// Positions into the trace's steps.
    start: usize,
    end: usize,
    feedback: Resolved,
}

/// Applies annotations for one task and one operator set, remembering which
/// annotations it applied.
#[derive(Debug)]
pub struct FeedbackSession {
    task: Box<dyn Task>,
    operators: OperatorSet,
    critique: CritiqueParams,
    applied: BTreeMap<String, String>,
}

impl FeedbackSession {
    /// A session for `task` with `operators`, which must have been compiled
    /// for the task's action spec. Critique parameters: the thesis's
    /// `kappa = 0.1` and the policy core's floor ([`CritiqueParams::default`]).
    pub fn new(task: Box<dyn Task>, operators: OperatorSet) -> Result<Self, Error> {
        let spec = task.action_spec();
        if &spec != operators.action_spec() {
            let describe = |s: &lfd_task::ActionSpec| {
                let dims: Vec<String> = s
                    .dims
                    .iter()
                    .map(|d| {
                        format!(
                            "{} [{}, {}] accel {}/{}",
                            d.name, d.min, d.max, d.standard_accel, d.max_accel
                        )
                    })
                    .collect();
                format!("({}) dt {}", dims.join("; "), s.control_period_s)
            };
            return Err(Error::ActionSpecMismatch {
                set: operators.name().to_owned(),
                set_dims: describe(operators.action_spec()),
                task: task.name().to_owned(),
                task_dims: describe(&spec),
            });
        }
        Ok(Self {
            task,
            operators,
            critique: CritiqueParams::default(),
            applied: BTreeMap::new(),
        })
    }

    /// The same session with other critique parameters (both finite and
    /// positive).
    pub fn with_critique_params(mut self, params: CritiqueParams) -> Result<Self, Error> {
        for (field, value) in [
            ("kappa", params.kappa),
            ("sq_distance_floor", params.sq_distance_floor),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidValue {
                    at: Location::new("critique parameters", 0),
                    field,
                    reason: format!("{value} must be finite and positive"),
                });
            }
        }
        self.critique = params;
        Ok(self)
    }

    /// The task.
    pub fn task(&self) -> &dyn Task {
        self.task.as_ref()
    }

    /// The operator set.
    pub fn operators(&self) -> &OperatorSet {
        &self.operators
    }

    /// `(content hash, file name)` of every annotation applied so far.
    pub fn applied(&self) -> impl Iterator<Item = (&str, &str)> {
        self.applied.iter().map(|(h, f)| (h.as_str(), f.as_str()))
    }

    /// Checks `annotation` against `trace`, the task and the operator set,
    /// and computes what it does. On error nothing is recorded.
    pub fn apply(
        &mut self,
        annotation: &AnnotationFile,
        trace: &ExecutionTrace,
    ) -> Result<FeedbackBatch, Error> {
        if let Some(first) = self.applied.get(annotation.content_sha256()) {
            return Err(Error::AlreadyApplied {
                file: annotation.file().to_owned(),
                first_file: first.clone(),
                content_sha256: annotation.content_sha256().to_owned(),
            });
        }
        let batch = self.compute(annotation, trace)?;
        self.applied.insert(
            annotation.content_sha256().to_owned(),
            annotation.file().to_owned(),
        );
        Ok(batch)
    }

    /// Applies several annotations in order, all or nothing: on the first
    /// error, nothing is returned and the session is unchanged (a run that
    /// names the same file twice fails here).
    pub fn apply_all(
        &mut self,
        inputs: &[(&AnnotationFile, &ExecutionTrace)],
    ) -> Result<Vec<FeedbackBatch>, Error> {
        let saved = self.applied.clone();
        let mut out = Vec::with_capacity(inputs.len());
        for (annotation, trace) in inputs {
            match self.apply(annotation, trace) {
                Ok(b) => out.push(b),
                Err(e) => {
                    self.applied = saved;
                    return Err(e);
                }
            }
        }
        Ok(out)
    }

    fn compute(
        &self,
        file: &AnnotationFile,
        trace: &ExecutionTrace,
    ) -> Result<FeedbackBatch, Error> {
        trace.validate(self.task.as_ref())?;
        let a = file.annotation();
        let lines = file.lines();
        if !a
            .execution
            .log_sha256
            .eq_ignore_ascii_case(&trace.log_sha256)
        {
            return Err(Error::LogHashMismatch {
                at: file.at(lines.log_sha256),
                annotation: a.execution.log_sha256.clone(),
                execution: trace.log_sha256.to_ascii_lowercase(),
            });
        }
        if a.execution.episode_id != trace.episode_id {
            return Err(Error::EpisodeMismatch {
                at: file.at(lines.episode),
                annotation: a.execution.episode_id,
                execution: trace.episode_id,
            });
        }
        if let Some(task) = &a.task
            && task != self.task.name()
        {
            return Err(Error::TaskMismatch {
                at: file.at(lines.task),
                annotation: task.clone(),
                task: self.task.name().to_owned(),
            });
        }
        if let Some(set) = &a.operator_set
            && set != self.operators.name()
        {
            return Err(Error::OperatorSetMismatch {
                at: file.at(lines.operator_set),
                annotation: set.clone(),
                set: self.operators.name().to_owned(),
            });
        }
        let mut resolved = Vec::with_capacity(a.items.len());
        for (index, item) in a.items.iter().enumerate() {
            let il = lines.items.get(index).copied().unwrap_or_default();
            let (start, end) = self.locate(file, trace, &item.segment, il.segment)?;
            let feedback = match &item.feedback {
                Feedback::Critique => {
                    if let Some(s) = trace.steps[start..end]
                        .iter()
                        .find(|s| s.prediction.is_none())
                    {
                        return Err(Error::MissingPrediction {
                            at: file.at(il.feedback),
                            step_index: s.step_index,
                        });
                    }
                    Resolved::Critique
                }
                Feedback::Credit => Resolved::Credit,
                Feedback::Operator { name, param } => {
                    let at = file.at(il.feedback);
                    let r = self.operators.resolve(name, param.as_deref(), &at)?;
                    if self.operators.kind_of(r) == OperatorKind::ObservationModifying
                        && trace.context.world_from_goal.is_none()
                    {
                        return Err(Error::NotApplicable {
                            at,
                            operator: name.clone(),
                            reason: format!(
                                "it resets the goal, and this execution of task `{}` has no goal \
                                 in its context",
                                self.task.name()
                            ),
                        });
                    }
                    Resolved::Operator(r)
                }
            };
            resolved.push(ResolvedItem {
                index,
                line: il.header,
                start,
                end,
                feedback,
            });
        }
        check_overlaps(file, trace, &resolved, a.allow_operator_overlap)?;

        let mut batch = FeedbackBatch {
            annotation_file: file.file().to_owned(),
            annotation_file_sha256: file.file_sha256().to_owned(),
            annotation_sha256: file.content_sha256().to_owned(),
            teacher: a.teacher.clone(),
            log_sha256: trace.log_sha256.to_ascii_lowercase(),
            episode_id: trace.episode_id,
            critiques: Vec::new(),
            points: Vec::new(),
            critique_params: self.critique,
        };
        for item in &resolved {
            self.emit(file, trace, item, &mut batch)?;
        }
        Ok(batch)
    }

    /// Positions `start..end` of the trace's steps a segment selects.
    fn locate(
        &self,
        file: &AnnotationFile,
        trace: &ExecutionTrace,
        segment: &Segment,
        line: usize,
    ) -> Result<(usize, usize), Error> {
        let at = file.at(line);
        let steps = &trace.steps;
        let (Some(first), Some(last)) = (steps.first(), steps.last()) else {
            return Err(Error::SegmentOutsideExecution {
                at,
                segment: segment.to_string(),
                execution: "it has no steps".to_owned(),
            });
        };
        let (start, end) = match *segment {
            Segment::Steps {
                first: from,
                last: to,
            } => {
                if from < first.step_index || to > last.step_index {
                    return Err(Error::SegmentOutsideExecution {
                        at,
                        segment: segment.to_string(),
                        execution: format!(
                            "steps {}..={}, {} recorded",
                            first.step_index,
                            last.step_index,
                            steps.len()
                        ),
                    });
                }
                (
                    steps.partition_point(|s| s.step_index < from),
                    steps.partition_point(|s| s.step_index <= to),
                )
            }
            Segment::Time { from_s, to_s } => {
                // Half a control period of slack for a review page's rounding.
                // A range may start before the first recorded step (steps
                // begin after the episode's start event) but not end after
                // the last.
                let slack = self.task.action_spec().control_period_s / 2.0;
                if to_s > last.time_s + slack {
                    return Err(Error::SegmentOutsideExecution {
                        at,
                        segment: segment.to_string(),
                        execution: format!(
                            "times {}..={} s, {} steps",
                            first.time_s,
                            last.time_s,
                            steps.len()
                        ),
                    });
                }
                (
                    steps.partition_point(|s| s.time_s < from_s),
                    steps.partition_point(|s| s.time_s <= to_s),
                )
            }
        };
        if start >= end {
            return Err(Error::EmptySegment {
                at,
                segment: segment.to_string(),
            });
        }
        Ok((start, end))
    }

    fn emit(
        &self,
        file: &AnnotationFile,
        trace: &ExecutionTrace,
        item: &ResolvedItem,
        batch: &mut FeedbackBatch,
    ) -> Result<(), Error> {
        let steps = &trace.steps[item.start..item.end];
        let teacher = &file.annotation().teacher;
        let origin = |step_index: u64,
                      prediction: &Option<PredictionInfo>,
                      operator: Option<ResolvedOperator>| PointOrigin {
            annotation_file: file.file().to_owned(),
            annotation_sha256: file.content_sha256().to_owned(),
            item_index: item.index,
            item_line: item.line,
            step_index,
            operator: operator.map(|r| self.operators.name_of(r).to_owned()),
            param: operator.and_then(|r| self.operators.param_name(r).map(str::to_owned)),
            prediction: prediction.clone(),
        };
        let point = |source, step: &crate::ExecutionStep, z: Vec<f64>, a: Vec<f64>, op| NewPoint {
            id: feedback_point_id(file.content_sha256(), item.index, step.step_index),
            source,
            teacher: teacher.clone(),
            primitive: trace.primitive.clone(),
            observation: z,
            action: a,
            origin: origin(step.step_index, &step.prediction, op),
        };
        match item.feedback {
            Resolved::Critique => {
                for step in steps {
                    // Checked present while resolving.
                    let Some(p) = &step.prediction else { continue };
                    let l = p.critique_sq_distance();
                    batch.critiques.push(CritiqueUpdate {
                        point_id: p.predicting_point_id,
                        sq_distance: l,
                        increment: self.critique.kappa / l.max(self.critique.sq_distance_floor),
                        origin: origin(step.step_index, &step.prediction, None),
                    });
                }
            }
            Resolved::Credit => {
                for step in steps {
                    batch.points.push(point(
                        SourceKind::PositiveCredit,
                        step,
                        step.z.clone(),
                        step.a.clone(),
                        None,
                    ));
                }
            }
            Resolved::Operator(r) => match self.operators.kind_of(r) {
                OperatorKind::ActionModifying => {
                    let executed: Vec<Vec<f64>> = steps.iter().map(|s| s.a.clone()).collect();
                    let corrected = self.operators.apply_resolved(r, &executed);
                    for (step, a) in steps.iter().zip(corrected) {
                        batch.points.push(point(
                            SourceKind::Correction,
                            step,
                            step.z.clone(),
                            a,
                            Some(r),
                        ));
                    }
                }
                OperatorKind::ObservationModifying => {
                    let mut context = trace.context.clone();
                    let reached =
                        steps
                            .last()
                            .map(|s| s.state.world_from_robot)
                            .ok_or_else(|| Error::EmptySegment {
                                at: file.at(item.line),
                                segment: format!("item {}", item.index),
                            })?;
                    context.world_from_goal = Some(reached);
                    for step in steps {
                        let z = self
                            .task
                            .observation(&step.state, &context)
                            .map_err(|source| Error::Observation {
                                at: file.at(item.line),
                                step_index: step.step_index,
                                source,
                            })?;
                        batch.points.push(point(
                            SourceKind::Correction,
                            step,
                            z,
                            step.a.clone(),
                            Some(r),
                        ));
                    }
                }
            },
        }
        Ok(())
    }
}

/// Refuses overlaps that would contradict or double-count: any overlap
/// except operator over critique (a correction of a critiqued stretch) and,
/// when the file allows it, operator over operator.
fn check_overlaps(
    file: &AnnotationFile,
    trace: &ExecutionTrace,
    items: &[ResolvedItem],
    allow_operator_overlap: bool,
) -> Result<(), Error> {
    let mut order: Vec<&ResolvedItem> = items.iter().collect();
    order.sort_by_key(|i| (i.start, i.index));
    for (k, later) in order.iter().enumerate() {
        for earlier in &order[..k] {
            if earlier.end <= later.start {
                continue;
            }
            let rule = match (earlier.feedback, later.feedback) {
                (Resolved::Operator(_), Resolved::Critique)
                | (Resolved::Critique, Resolved::Operator(_)) => continue,
                (Resolved::Operator(_), Resolved::Operator(_)) if allow_operator_overlap => {
                    continue;
                }
                (Resolved::Operator(_), Resolved::Operator(_)) => {
                    "operators may overlap only with `allow_operator_overlap = true`"
                }
                (Resolved::Critique, Resolved::Critique) => {
                    "a step is critiqued at most once per annotation"
                }
                (Resolved::Credit, Resolved::Credit) => {
                    "a step is credited at most once per annotation"
                }
                (Resolved::Credit, Resolved::Critique) | (Resolved::Critique, Resolved::Credit) => {
                    "a step cannot be both credited and critiqued"
                }
                (Resolved::Credit, Resolved::Operator(_))
                | (Resolved::Operator(_), Resolved::Credit) => {
                    "a step cannot be both credited unchanged and corrected"
                }
            };
            // Report at the item written later in the file.
            let (this, other) = if later.index > earlier.index {
                (**later, **earlier)
            } else {
                (**earlier, **later)
            };
            let shared_start = later.start.max(earlier.start);
            let shared_end = later.end.min(earlier.end);
            return Err(Error::OverlappingItems {
                at: file.at(this.line),
                kind: this.feedback.kind_name(),
                other_line: other.line,
                other_kind: other.feedback.kind_name(),
                first_step: trace.steps[shared_start].step_index,
                last_step: trace.steps[shared_end - 1].step_index,
                rule,
            });
        }
    }
    Ok(())
}
