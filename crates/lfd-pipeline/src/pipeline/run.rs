//! Running a pipeline: each stage as cached steps, in file order.
//!
//! Simulated runs take exactly the path robot runs take: the world writes
//! an MCAP log in the robot's format, the `convert` step turns it into a
//! steps dataset, the feedback teacher is shown the review page's view of
//! that dataset (odometry path, support colour of each step from the
//! bundle's support statistics, goal, visible outcome) and answers with an
//! annotation file, and `apply`, `fit` and `export` make the next bundle.
//! The practice stages never see the test seed; the evaluate stage only
//! reads bundles.
//!
//! A demonstration run of a practice stage applies its data (so every run's
//! dataset size is known) but fits and exports a policy only where one is
//! used: after a run whose policy a learning curve keeps
//! (`snapshot_every`), after the last run, and after a run another stage
//! starts from. Nothing executes the others, and a policy depends only on
//! its data, so every kept policy is the same bytes as with a fit after
//! every run. Feedback runs fit after every changed run: the next run
//! executes that policy.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lfd_dataset::{ConvertOptions, convert, read_steps};
use lfd_feedback::default_operator_set;
use lfd_log::Goal;
use lfd_policy::{PolicyBundle, PolicyKind};
use lfd_task::task_by_name;
use lfd_world::teachers::critic::{BallCritic, BallCriticConfig};
use lfd_world::{
    DemonstrationTeacherConfig, FeedbackTeacher, FeedbackTeacherConfig, GoalBounds, GoalSetKind,
    ReferencePolicy, ReviewPoint, ReviewView, TrajectoryAdvisor, TrajectoryAdvisorConfig,
    derive_seed,
};
use serde::Serialize;

use super::cache::{Cache, Step};
pub use super::outputs::{EvalEntry, PracticeRun, RunOutcome, Snapshot, StageOutput};
use super::spec::{Improvement, Pipeline, StageSpec};
use crate::apply::{ApplyExtras, ApplyOptions, OperatorChoice, apply_with};
use crate::eval::{EvalReport, TestSet, evaluate_policy, read_eval, summarize, write_json};
use crate::export::{export, read_bundle};
use crate::files::{read_bytes, read_text, write_atomically};
use crate::fit::{FitOptions, fit};
use crate::sim::{Start, ball_start, demonstrate, execute};
use crate::trainset::TrainingSet;
use crate::{Error, SOFTWARE_VERSION};

/// Progress of a run, reported as it goes (the command line draws bars).
pub trait Progress: Sync {
    /// A stage begins; it has about `steps` steps.
    fn stage_start(&self, name: &str, kind: &str, steps: u64);
    /// A step of the current stage is done (`ran`: computed, not skipped).
    fn step(&self, stage: &str, what: &str, ran: bool);
    /// The stage is done.
    fn stage_end(&self, name: &str, summary: &str);
}

/// Progress that reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn stage_start(&self, _: &str, _: &str, _: u64) {}
    fn step(&self, _: &str, _: &str, _: bool) {}
    fn stage_end(&self, _: &str, _: &str) {}
}

/// What a pipeline run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// Outputs by stage name.
    pub outputs: BTreeMap<String, StageOutput>,
    /// Steps computed.
    pub steps_run: u64,
    /// Steps skipped (up to date).
    pub steps_skipped: u64,
    /// Steps computed, by stage.
    pub ran_by_stage: BTreeMap<String, u64>,
    /// The report, if the pipeline has a report stage.
    pub report: Option<PathBuf>,
    /// Final bundle of each train and practice stage.
    pub bundles: Vec<(String, PathBuf)>,
    /// Steps computed and their seconds, by step kind (`fit`, `execute`, ...).
    pub seconds_by_kind: BTreeMap<String, (u64, f64)>,
}

/// Where a practice stage stands after the runs so far: what its policy is
/// made of.
struct PracticeState {
    recipe: Recipe,
    datasets: Vec<PathBuf>,
    annotations: Vec<PathBuf>,
    bundle: PathBuf,
    points: u64,
    training_set: Option<PathBuf>,
    history: Vec<PracticeRun>,
    snapshots: Vec<Snapshot>,
}

/// How a stage makes a training set and its policy.
#[derive(Debug, Clone, Copy)]
struct Recipe {
    policy: PolicyKind,
    /// `lfd apply --takeover-as-demonstration`: the executions' takeover
    /// steps become demonstration points.
    takeover_as_demonstration: bool,
    /// `lfd fit --dwl-selection-loocv`.
    dwl_selection_loocv: bool,
}

/// Where a stage's episodes run: the world (the pipeline's, or one on the
/// stage's own track), the stage's track file and its hash (cache stamps),
/// and the primitive its runs are labelled with.
#[derive(Clone, Copy)]
struct Placement<'a> {
    world: &'a lfd_world::PositioningWorld,
    track: Option<(&'a str, &'a str)>,
    primitive: Option<&'a str>,
}

impl Placement<'_> {
    /// Adds the stage's own track (file and hash) and primitive to a step's
    /// cache parameters, each only when the stage has it (so the stamps of
    /// other studies stay the same).
    fn stamp(&self, params: &mut serde_json::Value) {
        if let Some((file, sha256)) = self.track {
            params["track"] = serde_json::json!({ "file": file, "sha256": sha256 });
        }
        if let Some(p) = self.primitive {
            params["primitive"] = serde_json::Value::String(p.to_owned());
        }
    }
}

/// A stage's own track: its world and its file's name and hash.
struct StageTrack {
    world: lfd_world::PositioningWorld,
    file: String,
    sha256: String,
}

/// What every run of a practice stage shares.
struct PracticeStage<'a> {
    name: &'a str,
    place: Placement<'a>,
    /// Runs (1-based counts) after which the stage's policy is used: kept
    /// for a learning curve, the last, or where another stage starts from.
    policy_needed_after: std::collections::BTreeSet<usize>,
    improvement: Improvement,
    teacher: &'a DemonstrationTeacherConfig,
    advisor: &'a (Advisor, u64),
    feedback_config: &'a FeedbackTeacherConfig,
    /// Re-execute each changed feedback run's start with the new policy.
    reexecute: bool,
}

/// Who reviews a practice stage's executions: the feedback teacher to a
/// goal, the trajectory study's advisor, or the ball study's critic.
enum Advisor {
    Goal(FeedbackTeacher),
    Trajectory(TrajectoryAdvisor, lfd_task::Trajectory),
    Ball(BallCritic),
    Track(
        lfd_world::teachers::track_advisor::TrackAdvisor,
        std::sync::Arc<lfd_track::Track>,
    ),
}

impl Advisor {
    /// The verdict's name, the annotation if any, and its items, from the
    /// review page's view of the converted execution `steps` under
    /// `bundle`'s support; `outcome` is what the page shows of the run's
    /// end (the ball study's critic sees whether the ball was caught).
    fn review(
        &self,
        steps: &Path,
        bundle: &Path,
        task: &str,
        outcome: &RunOutcome,
    ) -> Result<(serde_json::Value, Option<String>, usize, serde_json::Value), Error> {
        let (verdict, annotation, seen) = match self {
            Self::Goal(t) => {
                let view = review_view(steps, bundle, task)?;
                let r = t.review(&view);
                (json(&r.verdict), r.annotation, json(&view.outcome))
            }
            Self::Trajectory(t, path) => {
                let view = review_view(steps, bundle, task)?;
                let r = t.review(&view, path);
                (json(&r.verdict), r.annotation, json(&view.outcome))
            }
            Self::Ball(critic) => {
                let (view, ball) = ball_review_view(steps, bundle, outcome)?;
                let a = critic
                    .review_drawn(&view, &ball)
                    .map_err(|e| Error::Sim(format!("{}: {e}", steps.display())))?;
                let verdict = if a.is_some() {
                    "critiqued"
                } else {
                    "nothing-flagged"
                };
                (json(&verdict), a, json(&view.outcome))
            }
            Self::Track(t, track) => {
                let view = track_review_view(steps, bundle, track, task, outcome)?;
                let (verdict, a) = t.review(&view, track);
                (json(&verdict), a, json(&view.outcome))
            }
        };
        let items = annotation.as_ref().map_or(0, |a| a.items.len());
        Ok((
            verdict,
            annotation.as_ref().map(lfd_feedback::Annotation::to_toml),
            items,
            seen,
        ))
    }
}

struct Runner<'a> {
    pipeline: &'a Pipeline,
    cache: Cache,
    progress: &'a dyn Progress,
    outputs: std::sync::Mutex<BTreeMap<String, StageOutput>>,
    world: lfd_world::PositioningWorld,
}

/// The figures file written beside a trajectory demonstration's log.
pub(crate) fn demo_figures_file(log: &Path) -> PathBuf {
    log.with_extension("figures.json")
}

fn rel(out_dir: &Path, p: &Path) -> String {
    p.strip_prefix(out_dir).unwrap_or(p).display().to_string()
}

fn json<T: Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

/// Runs a pipeline file. `out_dir` overrides the file's output directory.
/// A multi-seed study (a file with `[seed_sets]`) runs every seed set and
/// its report across them ([`super::seeds`]).
///
/// Stages run as soon as the stages they read are done, up to the file's
/// `threads` at a time (a practice stage and another that does not read it
/// run side by side); each stage's outputs depend only on its inputs and
/// parameters, so the results do not depend on the order or the thread
/// count. The first failing stage stops the run: stages already started
/// finish, none is started after it.
pub fn run_pipeline(
    pipeline: &Pipeline,
    out_dir: Option<&Path>,
    progress: &dyn Progress,
) -> Result<RunSummary, Error> {
    if pipeline.seed_sets.is_some() {
        return super::seeds::run_seed_sets(pipeline, out_dir, progress, None);
    }
    let out = out_dir.map_or_else(|| pipeline.out_dir.clone(), Path::to_path_buf);
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, "create directory", e))?;
    let runner = Runner {
        pipeline,
        cache: Cache::new(&out),
        progress,
        outputs: std::sync::Mutex::new(BTreeMap::new()),
        world: pipeline.world.world()?,
    };
    let stages = &pipeline.stages;
    // Scheduling state: which stages are taken, which are done, the first error.
    struct Sched {
        taken: Vec<bool>,
        done: Vec<bool>,
        failed: Option<Error>,
    }
    let sched = std::sync::Mutex::new(Sched {
        taken: vec![false; stages.len()],
        done: vec![false; stages.len()],
        failed: None,
    });
    let wake = std::sync::Condvar::new();
    let ready = |st: &Sched, i: usize| -> bool {
        !st.taken[i]
            && stages[i].inputs().iter().all(|n| {
                stages
                    .iter()
                    .position(|s| s.name() == *n)
                    .is_some_and(|k| st.done[k])
            })
    };
    let worker = || {
        loop {
            let next = {
                let Ok(mut st) = sched.lock() else { return };
                loop {
                    if st.failed.is_some() || st.taken.iter().all(|t| *t) {
                        break None;
                    }
                    if let Some(i) = (0..stages.len()).find(|&i| ready(&st, i)) {
                        st.taken[i] = true;
                        break Some(i);
                    }
                    match wake.wait(st) {
                        Ok(g) => st = g,
                        Err(_) => return,
                    }
                }
            };
            let Some(i) = next else {
                wake.notify_all();
                return;
            };
            let result = runner.stage(&stages[i]);
            if let Ok(mut st) = sched.lock() {
                match result {
                    Ok(output) => {
                        if let Ok(mut o) = runner.outputs.lock() {
                            o.insert(stages[i].name().to_owned(), output);
                        }
                        st.done[i] = true;
                    }
                    Err(e) => {
                        if st.failed.is_none() {
                            st.failed = Some(e);
                        }
                    }
                }
            }
            wake.notify_all();
        }
    };
    let threads = pipeline.threads.clamp(1, stages.len().max(1));
    std::thread::scope(|scope| {
        for _ in 1..threads {
            scope.spawn(worker);
        }
        worker();
    });
    let st = sched
        .into_inner()
        .map_err(|_| Error::Sim("a pipeline thread stopped".into()))?;
    if let Some(e) = st.failed {
        return Err(e);
    }
    let outputs = runner
        .outputs
        .into_inner()
        .map_err(|_| Error::Sim("a pipeline thread stopped".into()))?;
    let mut summary = RunSummary::default();
    let ran_by_stage = runner.cache.ran_by_stage();
    for stage in stages {
        let name = stage.name();
        summary.ran_by_stage.insert(
            name.to_owned(),
            ran_by_stage.get(name).copied().unwrap_or(0),
        );
        let Some(output) = outputs.get(name) else {
            continue;
        };
        if let Some(r) = &output.report {
            summary.report = Some(r.clone());
        }
        if matches!(stage, StageSpec::Train { .. } | StageSpec::Practice { .. })
            && let Some(b) = &output.bundle
        {
            summary.bundles.push((name.to_owned(), b.clone()));
        }
    }
    let (ran, skipped) = runner.cache.counts();
    summary.steps_run = ran;
    summary.steps_skipped = skipped;
    summary.seconds_by_kind = runner
        .cache
        .seconds_by_kind()
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect();
    summary.outputs = outputs;
    Ok(summary)
}

impl Runner<'_> {
    fn out(&self) -> &Path {
        self.cache.out_dir()
    }

    fn input(&self, name: &str) -> Result<StageOutput, Error> {
        let outputs = self
            .outputs
            .lock()
            .map_err(|_| Error::Sim("a pipeline thread stopped".into()))?;
        outputs.get(name).cloned().ok_or_else(|| Error::Pipeline {
            at: self.pipeline.stage_at(name),
            reason: format!("stage `{name}` has no output"),
        })
    }

    fn step(
        &self,
        stage: &str,
        step: &Step<'_>,
        compute: impl FnOnce() -> Result<Vec<PathBuf>, Error>,
    ) -> Result<Vec<PathBuf>, Error> {
        let (outputs, ran) = self.cache.run(step, compute)?;
        self.progress.step(stage, &step.id, ran);
        Ok(outputs)
    }

    fn stage(&self, stage: &StageSpec) -> Result<StageOutput, Error> {
        let name = stage.name();
        let out = match stage {
            StageSpec::Demonstrate {
                goals,
                seed,
                first_episode,
                teacher,
                starts,
                track,
                primitive,
                ..
            } => {
                let goals = Pipeline::starts(goals, *starts, *seed)?;
                self.progress
                    .stage_start(name, stage.kind(), goals.len() as u64);
                let teacher = teacher.clone().unwrap_or_default();
                let own = self.stage_track(track.as_deref())?;
                let place = self.placement(own.as_ref(), primitive.as_deref());
                let mut logs = Vec::new();
                for (i, goal) in goals.iter().enumerate() {
                    let episode = first_episode.saturating_add(i as u32);
                    let path = self.out().join(name).join(format!("demo-{i:03}.mcap"));
                    let s = derive_seed(*seed, "demonstration", i as u64);
                    self.demo_step(
                        name,
                        &format!("{name}/demo-{i:03}"),
                        &teacher,
                        place,
                        episode,
                        *goal,
                        s,
                        &path,
                    )?;
                    logs.push(path);
                }
                StageOutput {
                    logs,
                    ..StageOutput::default()
                }
            }
            StageSpec::Convert { inputs, files, .. } => {
                self.progress.stage_start(name, stage.kind(), 1);
                let mut logs = Vec::new();
                for i in inputs {
                    logs.extend(self.input(i)?.logs.iter().cloned());
                }
                logs.extend(files.iter().map(|f| self.pipeline.resolve(f)));
                let path = self.out().join(name).join("steps.parquet");
                self.convert_step(name, &format!("{name}/convert"), &logs, &path)?;
                StageOutput {
                    datasets: vec![path],
                    ..StageOutput::default()
                }
            }
            StageSpec::Train {
                inputs,
                annotations,
                policy,
                takeover_as_demonstration,
                dwl_selection_loocv,
                ..
            } => {
                self.progress.stage_start(name, stage.kind(), 3);
                let recipe = Recipe {
                    policy: *policy,
                    takeover_as_demonstration: *takeover_as_demonstration,
                    dwl_selection_loocv: *dwl_selection_loocv,
                };
                // From practice stages: their data and the feedback on it
                // (FPS phase 2 scaffolds the primitives phase 1 refined).
                let mut datasets = Vec::new();
                let mut from_inputs = Vec::new();
                for i in inputs {
                    let out = self.input(i)?;
                    datasets.extend(out.datasets.iter().cloned());
                    from_inputs.extend(out.annotations.iter().cloned());
                }
                let annotations: Vec<PathBuf> = from_inputs
                    .into_iter()
                    .chain(annotations.iter().map(|a| self.pipeline.resolve(a)))
                    .collect();
                let dir = self.out().join(name);
                let (train, bundle, points) = self.train(
                    name,
                    &format!("{name}/train"),
                    &dir,
                    &datasets,
                    &annotations,
                    recipe,
                )?;
                StageOutput {
                    policy: *policy,
                    takeover_as_demonstration: *takeover_as_demonstration,
                    dwl_selection_loocv: *dwl_selection_loocv,
                    datasets,
                    annotations,
                    training_set: Some(train),
                    snapshots: vec![Snapshot {
                        run: 0,
                        bundle: rel(self.out(), &bundle),
                        points,
                    }],
                    bundle: Some(bundle),
                    points,
                    ..StageOutput::default()
                }
            }
            StageSpec::Practice { .. } => self.practice(stage)?,
            StageSpec::Evaluate { .. } => self.evaluate(stage)?,
            StageSpec::Report { .. } => self.report(stage)?,
        };
        let summary = match stage {
            StageSpec::Demonstrate { .. } => format!("{} logs", out.logs.len()),
            StageSpec::Convert { .. } => "1 dataset".to_owned(),
            StageSpec::Train { .. } | StageSpec::Practice { .. } => {
                format!("{} points", out.points)
            }
            StageSpec::Evaluate { .. } => format!("{} evaluations", out.evals.len()),
            StageSpec::Report { .. } => out
                .report
                .as_ref()
                .map_or_else(String::new, |r| r.display().to_string()),
        };
        self.progress.stage_end(name, &summary);
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn demo_step(
        &self,
        stage: &str,
        id: &str,
        teacher: &DemonstrationTeacherConfig,
        place: Placement<'_>,
        episode: u32,
        start: Start,
        seed: u64,
        path: &Path,
    ) -> Result<(), Error> {
        let mut params = self.episode_params(place, episode, start, seed);
        params["teacher"] = json(teacher);
        self.step(
            stage,
            &Step {
                id: id.to_owned(),
                kind: "demonstrate",
                params,
                inputs: &[],
            },
            || {
                let r = demonstrate(place.world, teacher, episode, start, seed, place.primitive)?;
                let mut outputs = vec![path.to_path_buf()];
                // The teacher's own figures (trajectory following reports
                // the demonstration beside the policies, thesis Table 5.2).
                if place.world.follows_trajectories() {
                    let figures = demo_figures_file(path);
                    write_json(
                        &figures,
                        &serde_json::json!({
                            "execution_time_s": r.execution_time_s(),
                            "precision_m2": r.precision_m2(),
                            "point_turns": r.point_turns(),
                            "end": r.end.as_text(),
                        }),
                    )?;
                    outputs.push(figures);
                }
                let log = r
                    .log
                    .ok_or_else(|| Error::Sim("the demonstration wrote no log".into()))?;
                write_atomically(path, &log.bytes)?;
                Ok(outputs)
            },
        )?;
        Ok(())
    }

    fn convert_step(
        &self,
        stage: &str,
        id: &str,
        logs: &[PathBuf],
        path: &Path,
    ) -> Result<(), Error> {
        let task = self.pipeline.world.task.clone();
        self.step(
            stage,
            &Step {
                id: id.to_owned(),
                kind: "convert",
                params: serde_json::json!({ "task": task }),
                inputs: logs,
            },
            || {
                if let Some(dir) = path.parent() {
                    std::fs::create_dir_all(dir)
                        .map_err(|e| Error::io(dir, "create directory", e))?;
                }
                convert(&ConvertOptions::new(logs.to_vec(), &task, path))?;
                Ok(vec![path.to_path_buf()])
            },
        )?;
        Ok(())
    }

    /// apply, fit, export into `dir`; returns training set, bundle, points.
    fn train(
        &self,
        stage: &str,
        id: &str,
        dir: &Path,
        datasets: &[PathBuf],
        annotations: &[PathBuf],
        recipe: Recipe,
    ) -> Result<(PathBuf, PathBuf, u64), Error> {
        let (train, bundle, points) =
            self.train_steps(stage, id, dir, datasets, annotations, recipe, true, None)?;
        let bundle = bundle.ok_or_else(|| Error::Sim("internal: no bundle was made".into()))?;
        Ok((train, bundle, points))
    }

    /// apply, and with `with_policy` fit and export, into `dir`; returns
    /// the training set, the bundle (with `with_policy`) and the points.
    #[allow(clippy::too_many_arguments)]
    fn train_steps(
        &self,
        stage: &str,
        id: &str,
        dir: &Path,
        datasets: &[PathBuf],
        annotations: &[PathBuf],
        recipe: Recipe,
        with_policy: bool,
        weights_from: Option<&Path>,
    ) -> Result<(PathBuf, Option<PathBuf>, u64), Error> {
        let policy = recipe.policy;
        let train = dir.join("train.parquet");
        let fit_path = dir.join("fit.json");
        let bundle = dir.join("policy.lfdb");
        let task = self.pipeline.world.task.clone();
        let mut inputs = datasets.to_vec();
        inputs.extend(annotations.iter().cloned());
        let mut params = serde_json::json!({
            "task": task,
            "datasets": datasets.len(),
            "operators": self.pipeline.operators.as_deref().unwrap_or("task-default"),
            "policy": policy,
        });
        // Only when on, so the stamps of studies without it stay the same.
        if recipe.takeover_as_demonstration {
            params["takeover_as_demonstration"] = serde_json::Value::Bool(true);
        }
        self.step(
            stage,
            &Step {
                id: format!("{id}/apply"),
                kind: "apply",
                params,
                inputs: &inputs,
            },
            || {
                apply_with(
                    &ApplyOptions {
                        datasets: datasets.to_vec(),
                        annotations: annotations.to_vec(),
                        task: Some(task.clone()),
                        operators: self
                            .pipeline
                            .operators
                            .clone()
                            .map_or(OperatorChoice::TaskDefault, OperatorChoice::Shipped),
                        policy: Some(policy),
                        kappa: None,
                        out: train.clone(),
                    },
                    ApplyExtras {
                        takeover_as_demonstration: recipe.takeover_as_demonstration,
                    },
                )?;
                Ok(vec![train.clone()])
            },
        )?;
        if !with_policy {
            let points = TrainingSet::read(&train)?.manifest.rows;
            return Ok((train, None, points));
        }
        let mut fit_params =
            serde_json::json!({ "policy": policy, "loocv": FitOptions::default().loocv });
        // Only when on, so the stamps of studies without it stay the same.
        if recipe.dwl_selection_loocv {
            fit_params["dwl_selection_loocv"] = serde_json::Value::Bool(true);
        }
        self.step(
            stage,
            &Step {
                id: format!("{id}/fit"),
                kind: "fit",
                params: fit_params,
                inputs: std::slice::from_ref(&train),
            },
            || {
                fit(
                    &train,
                    &fit_path,
                    &FitOptions {
                        policy: Some(policy),
                        dwl_selection_loocv: recipe.dwl_selection_loocv,
                        ..FitOptions::default()
                    },
                )?;
                Ok(vec![fit_path.clone()])
            },
        )?;
        let profile = self.pipeline.world.profile.clone();
        let mut export_inputs = vec![train.clone(), fit_path.clone()];
        export_inputs.extend(weights_from.map(Path::to_path_buf));
        self.step(
            stage,
            &Step {
                id: format!("{id}/export"),
                kind: "export",
                params: serde_json::json!({ "robot_profile": profile }),
                inputs: &export_inputs,
            },
            || {
                export(&train, &fit_path, &bundle, Some(&profile), weights_from)?;
                Ok(vec![bundle.clone()])
            },
        )?;
        let points = TrainingSet::read(&train)?.manifest.rows;
        Ok((train, Some(bundle), points))
    }

    fn practice(&self, stage: &StageSpec) -> Result<StageOutput, Error> {
        let StageSpec::Practice {
            name,
            inputs,
            improvement,
            runs,
            practice_seed,
            first_episode,
            snapshot_every,
            start_from,
            start_run,
            teacher,
            feedback_teacher,
            takeover_as_demonstration,
            reexecute,
            track,
            primitive,
        } = stage
        else {
            return Err(Error::Sim("internal: not a practice stage".into()));
        };
        let own = self.stage_track(track.as_deref())?;
        let place = self.placement(own.as_ref(), primitive.as_deref());
        let base = self.input(&inputs[0])?;
        let per_run = match improvement {
            Improvement::Feedback => 6 + u64::from(*reexecute),
            Improvement::Demonstration => 5,
        };
        self.progress
            .stage_start(name, stage.kind(), (runs - start_run) as u64 * per_run);
        // Practice starts: goals from the practice stream, or in the ball
        // world ball starts from its own practice stream.
        let goals: Vec<Start> = if self.world.intercepts_balls() {
            (0..*runs as u64)
                .map(|i| ball_start(*practice_seed, "ball-practice", i).map(Start::Ball))
                .collect::<Result<_, _>>()?
        } else {
            GoalBounds::POSITIONING
                .sample(GoalSetKind::Practice, *practice_seed, *runs)
                .into_iter()
                .map(Start::Goal)
                .collect()
        };
        let teacher = teacher.clone().unwrap_or_default();
        let feedback_config: FeedbackTeacherConfig = feedback_teacher.clone().unwrap_or_default();
        let task = task_by_name(&self.pipeline.world.task).map_err(|source| Error::Task {
            path: self.pipeline.file.clone(),
            source,
        })?;
        let operators = match &self.pipeline.operators {
            Some(name) => lfd_feedback::shipped_operator_set(name, &task.action_spec())?,
            None => default_operator_set(task.as_ref())?,
        };
        let advisor_seed = derive_seed(*practice_seed, "feedback-teacher", 0);
        let advisor = if let Some(track) = place.world.track() {
            Advisor::Track(
                lfd_world::teachers::track_advisor::TrackAdvisor::new(
                    lfd_world::teachers::track_advisor::TrackAdvisorConfig {
                        name: feedback_config.name.clone(),
                        selection_jitter_steps: feedback_config.selection_jitter_steps,
                        ..lfd_world::teachers::track_advisor::TrackAdvisorConfig::for_task(
                            &self.pipeline.world.task,
                        )
                    },
                    &operators,
                    advisor_seed,
                )
                .map_err(|e| Error::Sim(e.to_string()))?,
                std::sync::Arc::clone(track),
            )
        } else if self.world.intercepts_balls() {
            Advisor::Ball(BallCritic::new(
                BallCriticConfig {
                    name: feedback_config.name.clone(),
                    selection_jitter_steps: feedback_config.selection_jitter_steps,
                },
                advisor_seed,
            ))
        } else if self.world.follows_trajectories() {
            Advisor::Trajectory(
                TrajectoryAdvisor::new(
                    TrajectoryAdvisorConfig {
                        name: feedback_config.name.clone(),
                        selection_jitter_steps: feedback_config.selection_jitter_steps,
                        ..TrajectoryAdvisorConfig::default()
                    },
                    &operators,
                    advisor_seed,
                )
                .map_err(|e| Error::Sim(e.to_string()))?,
                lfd_task::Trajectory::study_sinusoid(),
            )
        } else {
            Advisor::Goal(
                FeedbackTeacher::new(feedback_config.clone(), &operators, advisor_seed)
                    .map_err(|e| Error::Sim(e.to_string()))?,
            )
        };
        let advisor = (advisor, advisor_seed);

        let mut st = self.practice_start(
            &base,
            &inputs[0],
            start_from.as_deref(),
            *start_run,
            *snapshot_every,
        )?;
        if let Some(t) = takeover_as_demonstration {
            st.recipe.takeover_as_demonstration = *t;
        }
        let mut policy_needed_after: std::collections::BTreeSet<usize> = (1..=*runs)
            .filter(|k| k % snapshot_every == 0 || k == runs)
            .collect();
        for other in &self.pipeline.stages {
            if let StageSpec::Practice {
                start_from: Some(from),
                start_run,
                ..
            } = other
                && from == name
            {
                policy_needed_after.insert(*start_run);
            }
        }
        let practice = PracticeStage {
            name,
            place,
            policy_needed_after,
            improvement: *improvement,
            teacher: &teacher,
            advisor: &advisor,
            feedback_config: &feedback_config,
            reexecute: *reexecute,
        };
        for (r, &goal) in goals.iter().enumerate().skip(*start_run) {
            let seed = derive_seed(*practice_seed, "practice-episode", r as u64);
            let episode = first_episode.saturating_add(r as u32);
            let run = self.practice_run(&practice, &mut st, r, goal, episode, seed)?;
            if (r + 1) % snapshot_every == 0 || r + 1 == *runs {
                st.snapshots.push(Snapshot {
                    run: r + 1,
                    bundle: run.bundle.clone(),
                    points: st.points,
                });
            }
            st.history.push(run);
        }
        let history_file = self.out().join(name).join("history.json");
        write_json(
            &history_file,
            &serde_json::json!({
                "kind": "lfd.practice_history",
                "software": SOFTWARE_VERSION,
                "stage": name,
                "improvement": improvement,
                "start_from": start_from,
                "start_run": start_run,
                "runs": st.history,
                "snapshots": st.snapshots,
            }),
        )?;
        Ok(StageOutput {
            policy: st.recipe.policy,
            takeover_as_demonstration: st.recipe.takeover_as_demonstration,
            dwl_selection_loocv: st.recipe.dwl_selection_loocv,
            datasets: st.datasets,
            annotations: st.annotations,
            training_set: st.training_set,
            bundle: Some(st.bundle),
            points: st.points,
            runs: st.history,
            snapshots: st.snapshots,
            summary_file: Some(history_file),
            ..StageOutput::default()
        })
    }

    /// Where a practice stage starts: its input's policy, or the state
    /// after run `start_run` of the stage `start_from`.
    fn practice_start(
        &self,
        base: &StageOutput,
        input: &str,
        start_from: Option<&str>,
        start_run: usize,
        snapshot_every: usize,
    ) -> Result<PracticeState, Error> {
        let bundle = base
            .bundle
            .clone()
            .ok_or_else(|| Error::Sim(format!("stage `{input}` made no bundle")))?;
        let mut st = PracticeState {
            recipe: Recipe {
                policy: base.policy,
                takeover_as_demonstration: base.takeover_as_demonstration,
                dwl_selection_loocv: base.dwl_selection_loocv,
            },
            datasets: base.datasets.clone(),
            annotations: base.annotations.clone(),
            snapshots: vec![Snapshot {
                run: 0,
                bundle: rel(self.out(), &bundle),
                points: base.points,
            }],
            bundle,
            points: base.points,
            training_set: base.training_set.clone(),
            history: Vec::new(),
        };
        let Some(from) = start_from else {
            return Ok(st);
        };
        let src = self.input(from)?;
        let taken = &src.runs[..start_run.min(src.runs.len())];
        if let Some(last) = taken.last() {
            st.datasets = src.datasets[..last.datasets].to_vec();
            st.annotations = src.annotations[..last.annotations].to_vec();
            st.bundle = self.out().join(&last.bundle);
            st.points = last.points;
            st.training_set = None;
        }
        st.history.extend(taken.iter().cloned());
        st.snapshots.extend(
            src.snapshots
                .iter()
                .filter(|s| s.run > 0 && s.run <= start_run)
                .cloned(),
        );
        if !start_run.is_multiple_of(snapshot_every) {
            st.snapshots.push(Snapshot {
                run: start_run,
                bundle: rel(self.out(), &st.bundle),
                points: st.points,
            });
        }
        Ok(st)
    }

    /// Practice run `r` (0-based): a demonstration, or an execution the
    /// feedback teacher reviews; the policy is re-trained when it changed.
    fn practice_run(
        &self,
        p: &PracticeStage<'_>,
        st: &mut PracticeState,
        r: usize,
        start: Start,
        episode: u32,
        seed: u64,
    ) -> Result<PracticeRun, Error> {
        let name = p.name;
        let dir = self.out().join(name).join(format!("run-{:03}", r + 1));
        let id = format!("{name}/run-{:03}", r + 1);
        let mut run = PracticeRun {
            run: r + 1,
            goal: start.goal(),
            improvement: p.improvement,
            outcome: None,
            verdict: None,
            rerun: None,
            items: 0,
            points: st.points,
            datasets: st.datasets.len(),
            annotations: st.annotations.len(),
            bundle: rel(self.out(), &st.bundle),
            weights: None,
        };
        let changed = match p.improvement {
            Improvement::Demonstration => {
                let log = dir.join("demo.mcap");
                self.demo_step(
                    name,
                    &format!("{id}/demonstrate"),
                    p.teacher,
                    p.place,
                    episode,
                    start,
                    seed,
                    &log,
                )?;
                let steps = dir.join("demo.parquet");
                self.convert_step(name, &format!("{id}/convert"), &[log], &steps)?;
                st.datasets.push(steps);
                true
            }
            Improvement::Feedback => {
                let (steps, outcome) =
                    self.execute_step(name, &id, &dir, &st.bundle, p.place, episode, start, seed)?;
                run.outcome = Some(outcome.clone());
                if st.recipe.policy == PolicyKind::Dwl {
                    // Algorithm 6 lines 12-13: the run's reward adapts the
                    // weights before the teacher's feedback is applied.
                    st.bundle = self.dwl_step(name, &id, &dir, &st.bundle)?;
                }
                let (verdict, annotation, items) = self.teach_step(
                    name,
                    &id,
                    &dir,
                    &steps,
                    &st.bundle,
                    p.advisor,
                    p.feedback_config,
                    &outcome,
                )?;
                run.verdict = Some(verdict);
                run.items = items;
                match annotation {
                    Some(a) => {
                        st.datasets.push(steps);
                        st.annotations.push(a);
                        true
                    }
                    None => {
                        for what in ["apply", "fit", "export"] {
                            self.progress
                                .step(name, &format!("{id}/{what} (no feedback)"), false);
                        }
                        false
                    }
                }
            }
        };
        // A demonstration run's policy is made only where something uses it
        // (module documentation); an execution's always is (the next run
        // executes it).
        let with_policy =
            p.improvement == Improvement::Feedback || p.policy_needed_after.contains(&(r + 1));
        let mut kept = true;
        if changed {
            let weights_from = (st.recipe.policy == PolicyKind::Dwl
                && p.improvement == Improvement::Feedback)
                .then(|| st.bundle.clone());
            let (t, b, points) = self.train_steps(
                name,
                &id,
                &dir,
                &st.datasets,
                &st.annotations,
                st.recipe,
                with_policy,
                weights_from.as_deref(),
            )?;
            st.training_set = Some(t);
            st.points = points;
            match b {
                Some(b) => st.bundle = b,
                None => {
                    kept = false;
                    for what in ["fit", "export"] {
                        self.progress
                            .step(name, &format!("{id}/{what} (no policy needed)"), false);
                    }
                }
            }
        }
        if p.reexecute && p.improvement == Improvement::Feedback {
            run.rerun =
                if changed {
                    Some(self.reexecute_step(
                        name, &id, &dir, &st.bundle, p.place, episode, start, seed,
                    )?)
                } else {
                    // The same policy from the same start and seed: the same run.
                    run.outcome.clone()
                };
        }
        if st.recipe.policy == PolicyKind::Dwl && kept {
            run.weights = Some(source_weights(&st.bundle)?);
        }
        run.points = st.points;
        run.datasets = st.datasets.len();
        run.annotations = st.annotations.len();
        run.bundle = if kept {
            rel(self.out(), &st.bundle)
        } else {
            String::new()
        };
        Ok(run)
    }

    /// `lfd dwl update` of `bundle` with the run's log (`dir/exec.mcap`):
    /// the bundle with the adapted weights.
    fn dwl_step(&self, stage: &str, id: &str, dir: &Path, bundle: &Path) -> Result<PathBuf, Error> {
        let log = dir.join("exec.mcap");
        let out = dir.join("weights.lfdb");
        self.step(
            stage,
            &Step {
                id: format!("{id}/dwl-update"),
                kind: "dwl-update",
                params: serde_json::json!({}),
                inputs: &[bundle.to_path_buf(), log.clone()],
            },
            || {
                crate::dwl::dwl_update(bundle, std::slice::from_ref(&log), &out)?;
                Ok(vec![out.clone()])
            },
        )?;
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn execute_step(
        &self,
        stage: &str,
        id: &str,
        dir: &Path,
        bundle: &Path,
        place: Placement<'_>,
        episode: u32,
        start: Start,
        seed: u64,
    ) -> Result<(PathBuf, RunOutcome), Error> {
        let log = dir.join("exec.mcap");
        let outcome_file = dir.join("outcome.json");
        let params = self.episode_params(place, episode, start, seed);
        self.step(
            stage,
            &Step {
                id: format!("{id}/execute"),
                kind: "execute",
                params,
                inputs: std::slice::from_ref(&bundle.to_path_buf()),
            },
            || {
                let bytes = read_bytes(bundle)?;
                let b = read_bundle(bundle)?;
                let r = execute(
                    place.world,
                    &b.policy,
                    Some(("policy.lfdb", &bytes)),
                    episode,
                    start,
                    seed,
                    place.primitive,
                )?;
                let outcome = RunOutcome::of(&r);
                let log_bytes = r
                    .log
                    .ok_or_else(|| Error::Sim("the execution wrote no log".into()))?;
                write_atomically(&log, &log_bytes.bytes)?;
                write_json(&outcome_file, &outcome)?;
                Ok(vec![log.clone(), outcome_file.clone()])
            },
        )?;
        let outcome = read_outcome(&outcome_file)?;
        let steps = dir.join("exec.parquet");
        self.convert_step(stage, &format!("{id}/convert"), &[log], &steps)?;
        Ok((steps, outcome))
    }

    /// The practice start run again with the updated `bundle` (same episode
    /// and seed), unlogged: its outcome only.
    #[allow(clippy::too_many_arguments)]
    fn reexecute_step(
        &self,
        stage: &str,
        id: &str,
        dir: &Path,
        bundle: &Path,
        place: Placement<'_>,
        episode: u32,
        start: Start,
        seed: u64,
    ) -> Result<RunOutcome, Error> {
        let outcome_file = dir.join("rerun.json");
        let params = self.episode_params(place, episode, start, seed);
        self.step(
            stage,
            &Step {
                id: format!("{id}/reexecute"),
                kind: "execute",
                params,
                inputs: std::slice::from_ref(&bundle.to_path_buf()),
            },
            || {
                let b = read_bundle(bundle)?;
                let r = execute(
                    place.world,
                    &b.policy,
                    None,
                    episode,
                    start,
                    seed,
                    place.primitive,
                )?;
                write_json(&outcome_file, &RunOutcome::of(&r))?;
                Ok(vec![outcome_file.clone()])
            },
        )?;
        read_outcome(&outcome_file)
    }

    /// A simulated episode's cache parameters: the world, the episode, its
    /// seed and its start ([`Start::cache_param`]), and the stage's
    /// placement ([`Placement::stamp`]).
    fn episode_params(
        &self,
        place: Placement<'_>,
        episode: u32,
        start: Start,
        seed: u64,
    ) -> serde_json::Value {
        let mut params = serde_json::json!({
            "world": json(&self.pipeline.world),
            "episode": episode,
            "seed": seed,
        });
        let (key, value) = start.cache_param();
        params[key] = value;
        place.stamp(&mut params);
        params
    }

    /// The world of a stage's own track file, if it names one.
    fn stage_track(&self, track: Option<&str>) -> Result<Option<StageTrack>, Error> {
        let Some(file) = track else {
            return Ok(None);
        };
        let path = Path::new(file);
        let t = crate::sim::read_track(path)?;
        Ok(Some(StageTrack {
            world: self
                .pipeline
                .world
                .world()?
                .with_track(std::sync::Arc::new(t)),
            file: file.to_owned(),
            sha256: self.cache.hash(path)?,
        }))
    }

    /// Where a stage's episodes run: on its own track if it has one, else
    /// in the pipeline's world; labelled with `primitive`.
    fn placement<'s>(
        &'s self,
        own: Option<&'s StageTrack>,
        primitive: Option<&'s str>,
    ) -> Placement<'s> {
        Placement {
            world: own.map_or(&self.world, |o| &o.world),
            track: own.map(|o| (o.file.as_str(), o.sha256.as_str())),
            primitive,
        }
    }

    /// The feedback teacher reviews the converted execution.
    #[allow(clippy::too_many_arguments)]
    fn teach_step(
        &self,
        stage: &str,
        id: &str,
        dir: &Path,
        steps: &Path,
        bundle: &Path,
        advisor: &(Advisor, u64),
        config: &FeedbackTeacherConfig,
        outcome: &RunOutcome,
    ) -> Result<(String, Option<PathBuf>, usize), Error> {
        let (advisor, advisor_seed) = (&advisor.0, advisor.1);
        let review_file = dir.join("review.json");
        let annotation = dir.join("annotation.toml");
        let task_name = self.pipeline.world.task.clone();
        self.step(
            stage,
            &Step {
                id: format!("{id}/review"),
                kind: "review",
                params: serde_json::json!({ "teacher": json(config), "seed": advisor_seed }),
                inputs: &[steps.to_path_buf(), bundle.to_path_buf()],
            },
            || {
                let (verdict, text, items, seen) =
                    advisor.review(steps, bundle, &task_name, outcome)?;
                let mut outputs = vec![review_file.clone()];
                if let Some(text) = &text {
                    write_atomically(&annotation, text.as_bytes())?;
                    outputs.push(annotation.clone());
                } else if annotation.exists() {
                    std::fs::remove_file(&annotation)
                        .map_err(|e| Error::io(&annotation, "remove", e))?;
                }
                write_json(
                    &review_file,
                    &serde_json::json!({
                        "verdict": verdict,
                        "items": items,
                        "annotation": text.is_some(),
                        "outcome_seen": seen,
                    }),
                )?;
                Ok(outputs)
            },
        )?;
        let v: serde_json::Value = serde_json::from_str(&read_text(&review_file)?)
            .map_err(|e| Error::bad(&review_file, e.to_string()))?;
        let verdict = v
            .get("verdict")
            .and_then(|x| x.as_str())
            .unwrap_or("unknown")
            .to_owned();
        let items = v
            .get("items")
            .and_then(serde_json::Value::as_u64)
            .unwrap_or(0) as usize;
        let annotated = v
            .get("annotation")
            .and_then(serde_json::Value::as_bool)
            .unwrap_or(false);
        Ok((verdict, annotated.then_some(annotation), items))
    }

    /// The racetrack worlds of `count` generated tracks (the default
    /// generator options at the world track's length, track `k` from seed
    /// `derive_seed(test_seed, "generated-track", k)`, each checked to fit
    /// the robot), each with its share of the `goals` test runs: a test set
    /// of its own seed and episodes from `first_episode` on. Empty for
    /// `count` 0.
    fn generated_worlds(
        &self,
        test_seed: u64,
        count: usize,
        goals: usize,
        first_episode: u32,
    ) -> Result<Vec<(lfd_world::PositioningWorld, TestSet)>, Error> {
        if count == 0 {
            return Ok(Vec::new());
        }
        let base = self.world.track().ok_or_else(|| Error::Pipeline {
            at: self.pipeline.file.display().to_string(),
            reason: "generated_tracks is for a racetrack world".into(),
        })?;
        let options = lfd_track::GenerateOptions {
            length_m: base.length_m(),
            ..lfd_track::GenerateOptions::default()
        };
        let mut out = Vec::with_capacity(count);
        let mut first = 0usize;
        for k in 0..count {
            let seed = derive_seed(test_seed, "generated-track", k as u64);
            let (_, track) = lfd_track::generate(seed, &options)
                .map_err(|e| Error::Sim(format!("generated track {k}: {e}")))?;
            track
                .check_robot(track.name(), lfd_track::THESIS_ROBOT_RADIUS_M)
                .map_err(|e| Error::Sim(format!("generated track {k}: {e}")))?;
            let n = goals / count + usize::from(k < goals % count);
            let world = self
                .pipeline
                .world
                .world()?
                .with_track(std::sync::Arc::new(track));
            out.push((
                world,
                TestSet {
                    seed: derive_seed(test_seed, "generated-track-runs", k as u64),
                    goals: n,
                    bounds: GoalBounds::POSITIONING,
                    first_episode: first_episode.saturating_add(first as u32),
                    kind: lfd_world::GoalSetKind::Test,
                },
            ));
            first += n;
        }
        Ok(out)
    }

    fn evaluate(&self, stage: &StageSpec) -> Result<StageOutput, Error> {
        let StageSpec::Evaluate {
            name,
            inputs,
            test_seed,
            goals,
            first_episode,
            curves,
            references,
            goal_set,
            generated_tracks,
            track,
        } = stage
        else {
            return Err(Error::Sim("internal: not an evaluate stage".into()));
        };
        let own = self.stage_track(track.as_deref())?;
        let place = self.placement(own.as_ref(), None);
        // Generalisation: the worlds of the generated tracks, and each
        // one's share of the runs.
        let generated =
            self.generated_worlds(*test_seed, *generated_tracks, *goals, *first_episode)?;
        let test = TestSet {
            seed: *test_seed,
            goals: *goals,
            bounds: GoalBounds::POSITIONING,
            first_episode: *first_episode,
            kind: *goal_set,
        };
        let mut todo: Vec<(String, Snapshot, bool)> = Vec::new();
        for i in inputs {
            if let Some((stage_name, variant)) = super::spec::variant_input(i) {
                // A Table 7.2 variant of the stage's final `dwl` policy.
                let out = self.input(stage_name)?;
                let last = out
                    .snapshots
                    .last()
                    .cloned()
                    .ok_or_else(|| Error::Pipeline {
                        at: self.pipeline.stage_at(name),
                        reason: format!("stage `{stage_name}` kept no policy"),
                    })?;
                let from = self.out().join(&last.bundle);
                if let crate::dwl::DwlVariant::Source(source) = &variant {
                    // A source the practice never gave data has no policy
                    // of its own: nothing to evaluate (the report says so
                    // by its missing row).
                    let has = read_bundle(&from)?
                        .policy
                        .sub_policies()
                        .iter()
                        .any(|s| s.name() == source);
                    if !has {
                        self.progress.step(
                            name,
                            &format!("{name}/{i} (no `{source}` data)"),
                            false,
                        );
                        continue;
                    }
                }
                let file = format!("{}.lfdb", variant.label().replace(':', "-"));
                let to = self.out().join(name).join(stage_name).join(file);
                self.step(
                    name,
                    &Step {
                        id: format!("{name}/{i}"),
                        kind: "dwl-variant",
                        params: serde_json::json!({ "variant": variant.label() }),
                        inputs: std::slice::from_ref(&from),
                    },
                    || {
                        crate::dwl::dwl_variant(&from, &variant, &to)?;
                        Ok(vec![to.clone()])
                    },
                )?;
                let points = read_bundle(&to)?
                    .policy
                    .sub_policies()
                    .iter()
                    .map(|s| s.dataset().len() as u64)
                    .sum();
                todo.push((
                    i.clone(),
                    Snapshot {
                        run: last.run,
                        bundle: rel(self.out(), &to),
                        points,
                    },
                    true,
                ));
                continue;
            }
            let out = self.input(i)?;
            let last = out.snapshots.len().saturating_sub(1);
            for (k, s) in out.snapshots.iter().enumerate() {
                if *curves || k == last {
                    todo.push((i.clone(), s.clone(), k == last));
                }
            }
        }
        let reference_list: &[ReferencePolicy] = if *references {
            ReferencePolicy::for_task(&self.pipeline.world.task)
        } else {
            &[]
        };
        self.progress.stage_start(
            name,
            stage.kind(),
            (todo.len() + reference_list.len()) as u64,
        );
        let mut evals = Vec::new();
        for (input, snap, final_policy) in todo {
            let bundle = self.out().join(&snap.bundle);
            let hash = self.cache.hash(&bundle)?;
            let report = self
                .out()
                .join(name)
                .join(format!("eval-{}.json", &hash[..16]));
            self.step(
                name,
                &Step {
                    id: format!("{name}/eval-{}", &hash[..16]),
                    kind: "evaluate",
                    params: {
                        let mut p = serde_json::json!({
                            "world": json(&self.pipeline.world),
                            "test": json(&test),
                        });
                        // Only when set, so other studies' stamps stay.
                        if *generated_tracks > 0 {
                            p["generated_tracks"] = serde_json::json!(generated_tracks);
                        }
                        place.stamp(&mut p);
                        p
                    },
                    inputs: std::slice::from_ref(&bundle),
                },
                || {
                    let bytes = read_bytes(&bundle)?;
                    let task =
                        task_by_name(&self.pipeline.world.task).map_err(|source| Error::Task {
                            path: bundle.clone(),
                            source,
                        })?;
                    let b = PolicyBundle::from_bytes(
                        &bytes,
                        &lfd_policy::BundleCheck {
                            task: task.as_ref(),
                            robot_profile: None,
                        },
                    )
                    .map_err(|e| Error::policy(&bundle, "reading the bundle", e))?;
                    let episodes = if generated.is_empty() {
                        evaluate_policy(place.world, &b.policy, &test, self.pipeline.threads)?
                    } else {
                        let mut all = Vec::with_capacity(test.goals);
                        for (world, share) in &generated {
                            all.extend(evaluate_policy(
                                world,
                                &b.policy,
                                share,
                                self.pipeline.threads,
                            )?);
                        }
                        all
                    };
                    let r = EvalReport {
                        kind: crate::eval::EVAL_KIND.to_owned(),
                        software: SOFTWARE_VERSION.to_owned(),
                        bundle: crate::trainset::InputFile {
                            name: crate::files::file_name(&bundle),
                            sha256: hash.clone(),
                        },
                        points: snap.points,
                        policy: b.policy.kind(),
                        reference: None,
                        world: self.pipeline.world.clone(),
                        test,
                        summary: summarize(&episodes),
                        episodes,
                    };
                    write_json(&report, &r)?;
                    Ok(vec![report.clone()])
                },
            )?;
            let r = read_eval(&report)?;
            evals.push(EvalEntry {
                stage: input,
                run: snap.run,
                points: snap.points,
                final_policy,
                report: rel(self.out(), &report),
                summary: r.summary,
                reference: None,
            });
        }
        for &reference in reference_list {
            let report = self
                .out()
                .join(name)
                .join(format!("reference-{}.json", reference.name()));
            self.step(
                name,
                &Step {
                    id: format!("{name}/reference-{}", reference.name()),
                    kind: "evaluate-reference",
                    params: serde_json::json!({
                        "world": json(&self.pipeline.world),
                        "test": json(&test),
                        "reference": reference,
                    }),
                    inputs: &[],
                },
                || {
                    let episodes = crate::eval::evaluate_reference(
                        place.world,
                        reference,
                        &test,
                        self.pipeline.threads,
                    )?;
                    let r = EvalReport {
                        kind: crate::eval::EVAL_KIND.to_owned(),
                        software: SOFTWARE_VERSION.to_owned(),
                        bundle: crate::trainset::InputFile {
                            name: format!("{}.reference", reference.name()),
                            sha256: String::new(),
                        },
                        points: 0,
                        policy: PolicyKind::default(),
                        reference: Some(reference),
                        world: self.pipeline.world.clone(),
                        test,
                        summary: summarize(&episodes),
                        episodes,
                    };
                    write_json(&report, &r)?;
                    Ok(vec![report.clone()])
                },
            )?;
            let r = read_eval(&report)?;
            evals.push(EvalEntry {
                stage: format!("reference:{}", reference.name()),
                run: 0,
                points: 0,
                final_policy: true,
                report: rel(self.out(), &report),
                summary: r.summary,
                reference: Some(reference),
            });
        }
        let summary_file = self.out().join(name).join("summary.json");
        write_json(
            &summary_file,
            &serde_json::json!({
                "kind": "lfd.evaluations",
                "software": SOFTWARE_VERSION,
                "test": json(&test),
                "world": json(&self.pipeline.world),
                "evaluations": evals,
            }),
        )?;
        Ok(StageOutput {
            evals,
            summary_file: Some(summary_file),
            ..StageOutput::default()
        })
    }

    fn report(&self, stage: &StageSpec) -> Result<StageOutput, Error> {
        let StageSpec::Report {
            name,
            inputs,
            title,
            thesis,
        } = stage
        else {
            return Err(Error::Sim("internal: not a report stage".into()));
        };
        self.progress.stage_start(name, stage.kind(), 1);
        // Inputs: each evaluation summary (every figure of every policy),
        // the final evaluations (their paths), and each practice history.
        let mut files: Vec<PathBuf> = Vec::new();
        let mut owned: Vec<(String, StageOutput)> = Vec::new();
        let mut tables: Vec<(String, Vec<EvalEntry>)> = Vec::new();
        for input in inputs {
            let eval_stage = self.input(input)?;
            files.extend(eval_stage.summary_file.iter().cloned());
            for e in &eval_stage.evals {
                // A variant's (`dwl:equal`) is its stage's.
                let stage =
                    super::spec::variant_input(&e.stage).map_or(e.stage.as_str(), |(s, _)| s);
                if e.reference.is_none() && !owned.iter().any(|(n, _)| n == stage) {
                    let o = self.input(stage)?;
                    files.extend(o.summary_file.iter().cloned());
                    owned.push((stage.to_owned(), o));
                }
                if e.final_policy {
                    files.push(self.out().join(&e.report));
                }
            }
            tables.push((input.clone(), eval_stage.evals));
        }
        // Trajectory following: the teacher's demonstrations have their own
        // row (the evaluations depend on them, so they are done).
        if self.world.follows_trajectories() {
            for s in &self.pipeline.stages {
                if let StageSpec::Demonstrate { name, .. } = s {
                    let o = self.input(name)?;
                    files.extend(o.logs.iter().map(|l| demo_figures_file(l)));
                    owned.push((name.clone(), o));
                }
            }
        }
        let practice: Vec<(String, &StageOutput)> =
            owned.iter().map(|(n, o)| (n.clone(), o)).collect();
        let dir = self.out().join(name);
        let report_path = dir.join("report.md");
        let title = title
            .clone()
            .or_else(|| self.pipeline.title.clone())
            .unwrap_or_else(|| self.pipeline.name.clone());
        let outputs = self.step(
            name,
            &Step {
                id: format!("{name}/report"),
                kind: "report",
                params: serde_json::json!({ "title": title, "thesis": json(thesis), "pipeline": self.pipeline.name }),
                inputs: &files,
            },
            || {
                super::report::write_report(&super::report::ReportInput {
                    title: &title,
                    pipeline: self.pipeline,
                    out_dir: self.out(),
                    dir: &dir,
                    tables: &tables,
                    stages: &practice,
                    thesis,
                })
            },
        )?;
        Ok(StageOutput {
            report: outputs.into_iter().find(|p| p == &report_path),
            ..StageOutput::default()
        })
    }
}

/// A run's outcome file.
fn read_outcome(path: &Path) -> Result<RunOutcome, Error> {
    serde_json::from_str(&read_text(path)?).map_err(|e| Error::bad(path, e.to_string()))
}

/// What the review page draws of an execution dataset: the log's hash, the
/// episode, its goal, and each drawn step (odometry pose and support colour
/// under the bundle's support statistics) with its observation.
struct DrawnRows {
    log_sha256: String,
    episode_id: u64,
    /// The goal (none for a racetrack run).
    goal: Option<Goal>,
    points: Vec<(ReviewPoint, Vec<f64>)>,
}

fn drawn_rows(steps: &Path, bundle: &Path) -> Result<DrawnRows, Error> {
    let (manifest, rows) = read_steps(steps)?;
    let b = read_bundle(bundle)?;
    // Each step's support colour is its predicting sub-policy's (a `dwl`
    // run names its source per step), as the review page draws it.
    let subs = b.policy.sub_policies();
    if subs.is_empty() {
        return Err(Error::bad(bundle, "bundle has no sub-policy"));
    }
    let support_of = |name: Option<&str>| {
        let sub = name
            .and_then(|n| subs.iter().find(|s| s.name() == n))
            .unwrap_or(&subs[0]);
        *sub.support()
    };
    let first = rows.first().ok_or_else(|| Error::bad(steps, "no steps"))?;
    let goal = first.goal.map(|g| Goal {
        x_m: g[0],
        y_m: g[1],
        theta_rad: g[2],
    });
    let log = manifest
        .inputs
        .first()
        .ok_or_else(|| Error::bad(steps, "manifest lists no log"))?;
    let points = rows
        .iter()
        .filter(|r| {
            r.a.is_some() && r.log_index == first.log_index && r.episode_id == first.episode_id
        })
        .map(|r| {
            let p = ReviewPoint {
                step_index: u64::try_from(r.step_index).unwrap_or(0),
                time_s: r.t_s,
                x_m: r.pose[0],
                y_m: r.pose[1],
                theta_rad: r.pose[2],
                support: r
                    .support_distance
                    .map(|d| support_of(r.sub_policy.as_deref()).classify(d)),
            };
            (p, r.z.clone())
        })
        .collect();
    Ok(DrawnRows {
        log_sha256: log.sha256.clone(),
        episode_id: u64::try_from(first.episode_id).unwrap_or(0),
        goal,
        points,
    })
}

/// The review page's view of an execution dataset: odometry path, support
/// colour of each step under the bundle's support statistics, goal.
pub fn review_view(steps: &Path, bundle: &Path, task_name: &str) -> Result<ReviewView, Error> {
    let d = drawn_rows(steps, bundle)?;
    let task = task_by_name(task_name).map_err(|source| Error::Task {
        path: steps.to_path_buf(),
        source,
    })?;
    let goal = d
        .goal
        .ok_or_else(|| Error::bad(steps, "the execution has no goal"))?;
    ReviewView::new(
        &d.log_sha256,
        d.episode_id,
        task.as_ref(),
        goal,
        d.points.into_iter().map(|(p, _)| p).collect(),
    )
    .map_err(|e| Error::Sim(e.to_string()))
}

/// The review page's view of a ball-interception execution dataset: the
/// robot's path as [`review_view`] draws it, the ball where the robot's
/// sensor saw it at each drawn step (from the observation's distance and
/// bearing), and whether the ball was caught (`outcome`, what the page
/// shows of the run's end).
pub fn ball_review_view(
    steps: &Path,
    bundle: &Path,
    outcome: &RunOutcome,
) -> Result<(ReviewView, Vec<[f64; 2]>), Error> {
    let d = drawn_rows(steps, bundle)?;
    let mut path = Vec::with_capacity(d.points.len());
    let mut ball = Vec::with_capacity(d.points.len());
    for (p, z) in d.points {
        let b = lfd_task::ball::ball_from_observation([p.x_m, p.y_m, p.theta_rad], &z).ok_or_else(
            || {
                Error::bad(
                    steps,
                    format!(
                        "step {}: no finite ball distance and bearing in z",
                        p.step_index
                    ),
                )
            },
        )?;
        ball.push(b);
        path.push(p);
    }
    let view = ReviewView {
        log_sha256: d.log_sha256,
        episode_id: d.episode_id,
        task: lfd_task::BallInterception::NAME.to_owned(),
        goal: d
            .goal
            .ok_or_else(|| Error::bad(steps, "the execution has no goal"))?,
        path,
        outcome: lfd_world::VisibleOutcome {
            position_error_m: outcome.position_error_m,
            heading_error_rad: 0.0,
            success: outcome.success,
            duration_s: outcome.duration_s,
            at_rest: false,
        },
    };
    Ok((view, ball))
}

/// The review page's view of a racetrack execution dataset: the path as
/// [`review_view`] draws it (support colours of each step's source; the
/// steps the policy predicted), on
/// `track`, whose finish stands as the view's goal (the run's task is
/// `task_name`); `outcome` is what the page shows of the run's end (whether
/// it reached the finish).
pub fn track_review_view(
    steps: &Path,
    bundle: &Path,
    track: &lfd_track::Track,
    task_name: &str,
    outcome: &RunOutcome,
) -> Result<ReviewView, Error> {
    let d = drawn_rows(steps, bundle)?;
    // Only the steps the policy predicted: a step without a prediction (the
    // core's last command as the run ends) has no sub-policy for FPS's
    // routing to send feedback on it to, and is not the policy's to correct.
    // Drawn on the track: the odometry frame starts at the track's start.
    let path: Vec<ReviewPoint> = d
        .points
        .into_iter()
        .map(|(p, _)| p)
        .filter(|p| p.support.is_some())
        .map(|p| {
            let q = lfd_world::racetrack::odometry_on_track(
                track,
                lfd_rmp::Pose2 {
                    x_m: p.x_m,
                    y_m: p.y_m,
                    theta_rad: p.theta_rad,
                },
            );
            ReviewPoint {
                x_m: q.x_m,
                y_m: q.y_m,
                theta_rad: q.theta_rad,
                ..p
            }
        })
        .collect();
    let centre = track.centreline_m();
    let (finish, before) = match centre {
        [.., a, b] => (*b, *a),
        _ => return Err(Error::bad(steps, "the track has no centreline")),
    };
    let last = path
        .last()
        .ok_or_else(|| Error::bad(steps, "no predicted step to draw"))?;
    let duration_s = last.time_s - path[0].time_s;
    Ok(ReviewView {
        log_sha256: d.log_sha256,
        episode_id: d.episode_id,
        task: task_name.to_owned(),
        goal: Goal {
            x_m: finish[0],
            y_m: finish[1],
            theta_rad: (finish[1] - before[1]).atan2(finish[0] - before[0]),
        },
        outcome: lfd_world::VisibleOutcome {
            position_error_m: (finish[0] - last.x_m).hypot(finish[1] - last.y_m),
            heading_error_rad: 0.0,
            success: outcome.success,
            duration_s,
            at_rest: false,
        },
        path,
    })
}

/// A `dwl` bundle's sources after a practice run: weights, points per
/// source, and the figures its last weight update read.
fn source_weights(bundle: &Path) -> Result<super::outputs::SourceWeights, Error> {
    let b = read_bundle(bundle)?;
    let lfd_policy::Selector::Dwl(dwl) = b.policy.selector() else {
        return Err(Error::bad(bundle, "not a `dwl` bundle"));
    };
    let last = b.info.dwl_history.last();
    Ok(super::outputs::SourceWeights {
        sources: b
            .policy
            .sub_policies()
            .iter()
            .map(|s| s.name().to_owned())
            .collect(),
        log_weights: dwl.log_weights.clone(),
        points: b
            .policy
            .sub_policies()
            .iter()
            .map(|s| s.dataset().len() as u64)
            .collect(),
        completion: last.map_or(f64::NAN, |h| h.completion),
        mean_speed_mps: last.map_or(f64::NAN, |h| h.mean_speed_mps),
    })
}
