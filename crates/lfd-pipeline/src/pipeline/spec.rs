//! Pipeline files: declarative stages with inputs and parameters (TOML;
//! schema `schemas/pipeline.schema.json`).
//!
//! ```toml
//! version = 1
//! name = "positioning"
//! out_dir = "../target/lfd/positioning"   # relative to this file
//!
//! [world]
//! profile = "rmp200"
//! noise_level = 1.0
//!
//! [[stage]]
//! name = "demonstrations"
//! kind = "demonstrate"
//! goals = "baseline"
//! seed = 11
//!
//! [[stage]]
//! name = "demo-steps"
//! kind = "convert"
//! inputs = ["demonstrations"]
//! ```
//!
//! Stages run in file order; `inputs` name earlier stages. Every stage's
//! parameters are part of the hash its outputs are stamped with, so
//! changing one recomputes that stage and what depends on it, and nothing
//! else.

use std::path::{Path, PathBuf};

use lfd_log::Goal;
use lfd_world::{DemonstrationTeacherConfig, FeedbackTeacherConfig};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::files::read_text;
use crate::sim::{Start, WorldSettings, ball_start};

/// Version of the pipeline file format.
pub const PIPELINE_VERSION: u32 = 1;

/// Which goals a demonstration stage drives to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GoalsSpec {
    /// A named set: `baseline` (the positioning study's nine demonstrations
    /// to five goals), `sinusoid` (the trajectory-following study's one
    /// demonstration along its sinusoid, thesis 5.2; its goal is the path's
    /// end), or `ball-starts` (ball interception, thesis 3.2: the stage's
    /// `starts` uniform starts drawn from its seed), or `track-runs` (the
    /// racetracks: `starts` demonstrations from the track's start, each
    /// with its own teacher and noise seed).
    Named(String),
    /// Explicit goals `[x_m, y_m, theta_rad]`.
    List(Vec<[f64; 3]>),
}

/// How a practice stage improves its policy after each practice run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Improvement {
    /// The policy runs on the practice goal; the programmed feedback teacher
    /// reviews the run and its annotation is applied (A-OPI).
    Feedback,
    /// The programmed demonstration teacher demonstrates the practice goal.
    Demonstration,
}

/// Published figures to show beside ours, per policy stage name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ThesisFigures {
    /// Where they are from (`Table 5.4, thesis line 1218`).
    #[serde(default)]
    pub source: String,
    /// Test-set success in percent, by stage name.
    #[serde(default)]
    pub success_percent: std::collections::BTreeMap<String, f64>,
    /// Label of each stage in the report, by stage name.
    #[serde(default)]
    pub labels: std::collections::BTreeMap<String, String>,
    /// Mean execution time in seconds, by stage name; `demonstration` for
    /// the teacher's (trajectory following, thesis Table 5.2).
    #[serde(default)]
    pub execution_time_s: std::collections::BTreeMap<String, f64>,
    /// Practice-round success before and after feedback, per block of
    /// rounds (ball interception, thesis Table 3.1).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub practice_blocks: Vec<PracticeBlockFigures>,
    /// Mean executed speed and its standard deviation over the test runs,
    /// `[mean, sd]` in m/s, by stage name (racetrack, thesis 7.2.2.2).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub speed_mps: std::collections::BTreeMap<String, [f64; 2]>,
}

/// One row of thesis Table 3.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PracticeBlockFigures {
    /// First round of the block (1-based).
    pub first: usize,
    /// Last round of the block.
    pub last: usize,
    /// Success of the rounds' executions before their feedback (%).
    pub pre_percent: f64,
    /// Success of their re-executions after it (%).
    pub post_percent: f64,
}

/// One stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StageSpec {
    /// Simulated teleoperated demonstrations, logged as the robot logs them.
    Demonstrate {
        /// Stage name.
        name: String,
        /// Goals.
        goals: GoalsSpec,
        /// Seed of the teacher's and the plant's randomness.
        seed: u64,
        /// Episode id of the first demonstration.
        #[serde(default)]
        first_episode: u32,
        /// The teacher (default: `lfd-world`'s defaults).
        #[serde(default)]
        teacher: Option<DemonstrationTeacherConfig>,
        /// With `goals = "ball-starts"`: how many starts (demonstrations).
        #[serde(default)]
        starts: Option<usize>,
        /// Racetracks: the track file these runs drive instead of the
        /// world's (relative to the pipeline file), such as a primitive's
        /// subset (thesis Fig. 6.2).
        #[serde(default)]
        track: Option<String>,
        /// The motion primitive these runs demonstrate (`lfd-record
        /// --primitive`), the dataset an `fps` policy gives them.
        #[serde(default)]
        primitive: Option<String>,
    },
    /// MCAP logs to one steps dataset (`lfd convert`).
    Convert {
        /// Stage name.
        name: String,
        /// Stages whose logs to convert.
        #[serde(default)]
        inputs: Vec<String>,
        /// Log files (relative to the pipeline file), converted after the
        /// inputs' logs.
        #[serde(default)]
        files: Vec<String>,
    },
    /// Datasets (and annotation files) to a training set, fit and bundle
    /// (`lfd apply`, `lfd fit`, `lfd export`).
    Train {
        /// Stage name.
        name: String,
        /// Stages whose datasets to use.
        inputs: Vec<String>,
        /// Annotation files (relative to the pipeline file), in order.
        #[serde(default)]
        annotations: Vec<String>,
        /// Policy kind (`lwr` by default); practice stages that start from
        /// this stage keep it.
        #[serde(default)]
        policy: lfd_policy::PolicyKind,
        /// Teacher takeovers in the datasets' executions enter the training
        /// set as demonstration points (`lfd apply
        /// --takeover-as-demonstration`); practice stages from this stage
        /// keep it unless they say otherwise.
        #[serde(default)]
        takeover_as_demonstration: bool,
        /// `dwl`: select sources with the whole training set's LOOCV
        /// bandwidth (`lfd fit --dwl-selection-loocv`) rather than h = 1;
        /// practice stages from this stage keep it.
        #[serde(default)]
        dwl_selection_loocv: bool,
    },
    /// Practice runs: execute-feedback-update (or demonstrate-update) cycles
    /// on practice goals, starting from a trained policy.
    Practice {
        /// Stage name.
        name: String,
        /// The `train` stage to start from.
        inputs: Vec<String>,
        /// What each practice run adds.
        improvement: Improvement,
        /// Practice runs in all (counting those taken over by `start_from`).
        runs: usize,
        /// Seed of the practice goals and the runs' noise.
        practice_seed: u64,
        /// Episode id of the first practice run.
        #[serde(default)]
        first_episode: u32,
        /// Keep the policy after every this many runs (learning curves).
        #[serde(default = "default_snapshot_every")]
        snapshot_every: usize,
        /// Take over the first `start_run` runs of this earlier practice
        /// stage (same practice seed), then continue with `improvement`.
        #[serde(default)]
        start_from: Option<String>,
        /// See `start_from`.
        #[serde(default)]
        start_run: usize,
        /// Demonstration teacher (default: `lfd-world`'s).
        #[serde(default)]
        teacher: Option<DemonstrationTeacherConfig>,
        /// Feedback teacher (default: `lfd-world`'s).
        #[serde(default)]
        feedback_teacher: Option<FeedbackTeacherConfig>,
        /// Takeover steps as demonstration points (default: the train
        /// stage's choice). The programmed teachers never take over, so in
        /// a simulated study this matters only for datasets given as files.
        #[serde(default)]
        takeover_as_demonstration: Option<bool>,
        /// After each feedback run whose policy changed, run the same start
        /// again with the updated policy (thesis 3.2.1.3's re-execution; its
        /// outcome is the post-feedback column of Table 3.1). Measured only:
        /// the re-execution gets no feedback.
        #[serde(default)]
        reexecute: bool,
        /// Racetracks: the track file the practice runs drive instead of the
        /// world's (a primitive's subset, FPS phase 1).
        #[serde(default)]
        track: Option<String>,
        /// The motion primitive the runs practise (`lfd-run --primitive`):
        /// the feedback on an execution of a primitive's own policy goes to
        /// that primitive's dataset (FPS phase 1, thesis 6.1.2).
        #[serde(default)]
        primitive: Option<String>,
    },
    /// Policies on a test set (`lfd eval`); with `curves`, every kept
    /// policy of practice stages too.
    Evaluate {
        /// Stage name.
        name: String,
        /// `train` and `practice` stages whose policies to evaluate.
        inputs: Vec<String>,
        /// Seed of the test goals and their noise.
        test_seed: u64,
        /// Number of test goals.
        #[serde(default = "default_test_goals")]
        goals: usize,
        /// Episode id of the first test execution.
        #[serde(default = "default_test_episode")]
        first_episode: u32,
        /// Evaluate the kept intermediate policies too.
        #[serde(default = "default_true")]
        curves: bool,
        /// Also evaluate the programmed reference controllers
        /// (`lfd_world::ReferencePolicy`) on the same goals.
        #[serde(default)]
        references: bool,
        /// The goal stream: `test` (default), or `dev` for a development
        /// set, the only one a set-up choice may be calibrated on.
        #[serde(default = "default_goal_set")]
        goal_set: lfd_world::GoalSetKind,
        /// Racetrack generalisation (issue 14, item 4): run on this many
        /// tracks drawn by the track generator (`lfd track generate`, the
        /// default options at the world track's length) from seeds derived
        /// from `test_seed`, instead of the world's track; the `goals` runs
        /// are shared out evenly. 0 (the default): the world's track.
        #[serde(default)]
        generated_tracks: usize,
        /// Racetracks: the track file the test runs drive instead of the
        /// world's (a primitive's subset, thesis 6.2.1.3).
        #[serde(default)]
        track: Option<String>,
    },
    /// The report: Markdown with SVG plots.
    Report {
        /// Stage name.
        name: String,
        /// The `evaluate` stages: the first gives the learning curves and
        /// the paths, each gives a table of final policies.
        inputs: Vec<String>,
        /// Report title.
        #[serde(default)]
        title: Option<String>,
        /// Published figures shown beside ours.
        #[serde(default)]
        thesis: ThesisFigures,
    },
}

fn default_snapshot_every() -> usize {
    10
}
fn default_test_goals() -> usize {
    lfd_world::TEST_SET_SIZE
}
fn default_test_episode() -> u32 {
    10_000
}
fn default_true() -> bool {
    true
}
fn default_goal_set() -> lfd_world::GoalSetKind {
    lfd_world::GoalSetKind::Test
}

impl StageSpec {
    /// Stage name.
    pub fn name(&self) -> &str {
        match self {
            Self::Demonstrate { name, .. }
            | Self::Convert { name, .. }
            | Self::Train { name, .. }
            | Self::Practice { name, .. }
            | Self::Evaluate { name, .. }
            | Self::Report { name, .. } => name,
        }
    }

    /// Kind name.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Demonstrate { .. } => "demonstrate",
            Self::Convert { .. } => "convert",
            Self::Train { .. } => "train",
            Self::Practice { .. } => "practice",
            Self::Evaluate { .. } => "evaluate",
            Self::Report { .. } => "report",
        }
    }

    /// The track file a demonstrate, practice or evaluate stage drives
    /// instead of the world's, as written (relative to the pipeline file).
    pub fn track(&self) -> Option<&str> {
        match self {
            Self::Demonstrate { track, .. }
            | Self::Practice { track, .. }
            | Self::Evaluate { track, .. } => track.as_deref(),
            _ => None,
        }
    }

    /// [`Self::track`], to resolve it against the file it was read from.
    fn track_mut(&mut self) -> Option<&mut String> {
        match self {
            Self::Demonstrate { track, .. }
            | Self::Practice { track, .. }
            | Self::Evaluate { track, .. } => track.as_mut(),
            _ => None,
        }
    }

    /// Names of the stages it reads (an evaluate stage's `STAGE:VARIANT`
    /// input reads `STAGE`).
    pub fn inputs(&self) -> Vec<&str> {
        let mut v: Vec<&str> = match self {
            Self::Demonstrate { .. } => Vec::new(),
            Self::Convert { inputs, .. }
            | Self::Train { inputs, .. }
            | Self::Practice { inputs, .. }
            | Self::Report { inputs, .. } => inputs.iter().map(String::as_str).collect(),
            Self::Evaluate { inputs, .. } => inputs
                .iter()
                .map(|i| variant_input(i).map_or(i.as_str(), |(stage, _)| stage))
                .collect(),
        };
        if let Self::Practice {
            start_from: Some(s),
            ..
        } = self
        {
            v.push(s);
        }
        v
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPipeline {
    version: u32,
    name: String,
    #[serde(default)]
    title: Option<String>,
    #[serde(default)]
    out_dir: Option<String>,
    #[serde(default)]
    threads: Option<usize>,
    #[serde(default)]
    world: Option<WorldSettings>,
    #[serde(default)]
    stage: Vec<StageSpec>,
    #[serde(default)]
    seed_sets: Option<RawSeedSets>,
    #[serde(default)]
    extends: Option<String>,
    #[serde(default)]
    operators: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSeedSets {
    study: String,
    count: usize,
    #[serde(default = "default_true")]
    curves: bool,
    #[serde(default)]
    claim: Vec<Claim>,
}

/// What a claim compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClaimMetric {
    /// Test-set success (percent); higher is better.
    Success,
    /// Mean final heading error (rad); lower is better.
    HeadingError,
    /// Mean final position error (m); lower is better.
    PositionError,
    /// Points in the final policy's dataset; fewer is "more focused".
    Points,
    /// Trajectory following: mean execution time (s); lower is better.
    ExecutionTime,
    /// Trajectory following: mean squared distance to the path (m^2);
    /// lower is better.
    Precision,
    /// Trajectory following: mean point turns per run; fewer is better.
    PointTurns,
    /// Ball interception: mean execution time (s) on the test starts that
    /// every final policy of the evaluate stage (and its references)
    /// intercepted, as thesis Table 3.2 compares; lower is better.
    CommonInterceptionTime,
    /// Ball interception: practice-round success (%) of a practice stage
    /// with `reexecute`, `STAGE:post` (the re-executions after feedback)
    /// against `STAGE:pre` (the rounds' own executions), thesis Table 3.1;
    /// higher is better.
    PracticeSuccess,
    /// Racetrack: mean percent of the track completed over the test runs;
    /// higher is better.
    Completion,
    /// Racetrack: mean executed speed over the test runs (m/s); higher is
    /// better.
    Speed,
    /// DWL: a source's normalized weight `w / sum w` after a practice
    /// stage's last run, `STAGE:SOURCE` against another source of the same
    /// stage (thesis Fig. 7.3); higher is favoured.
    FinalWeight,
}

/// A published finding, checked across seed sets: `better` beats `worse`
/// on `metric` (higher success; lower error or fewer points).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    /// The finding in words, with where the thesis says it.
    pub text: String,
    /// What is compared.
    pub metric: ClaimMetric,
    /// The stage the thesis found better.
    pub better: String,
    /// The stage the thesis found worse.
    pub worse: String,
    /// The evaluate stage whose final evaluations are compared (not needed
    /// for `points`).
    #[serde(default)]
    pub evaluate: Option<String>,
}

/// A multi-seed study: one study file run once per seed set.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedSets {
    /// The study (a pipeline file with stages).
    pub study: Box<Pipeline>,
    /// Seed sets (at least 2). Set 0 keeps the study's own seeds; set `k`
    /// replaces every seed `s` of the study by `derive_seed(s, "seed-set", k)`.
    pub count: usize,
    /// Findings to check across the seed sets.
    pub claims: Vec<Claim>,
    /// Whether the seed sets keep their evaluate stages' learning curves
    /// (`curves = false` evaluates final policies only, which is all the
    /// report across seed sets reads).
    pub curves: bool,
}

/// Most seed sets one file may ask for.
pub const MAX_SEED_SETS: usize = 1000;

/// A parsed, checked pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Pipeline {
    /// The file it was read from.
    pub file: PathBuf,
    /// Directory relative paths in it are resolved against.
    pub base_dir: PathBuf,
    /// Name.
    pub name: String,
    /// Title.
    pub title: Option<String>,
    /// Output directory (resolved).
    pub out_dir: PathBuf,
    /// Threads for evaluations.
    pub threads: usize,
    /// The world.
    pub world: WorldSettings,
    /// Stages in order.
    pub stages: Vec<StageSpec>,
    /// A multi-seed study's seed sets (then `stages` is empty).
    pub seed_sets: Option<SeedSets>,
    /// The shipped operator set that feedback is given and applied with
    /// (default: the task's, Table 5.3 for positioning).
    pub operators: Option<String>,
    /// The file the stages were read from (`file`, or the file it extends).
    pub stages_file: PathBuf,
    text: String,
    stages_text: String,
}

impl Pipeline {
    /// Reads and checks a pipeline file.
    pub fn read(path: &Path) -> Result<Self, Error> {
        let text = read_text(path)?;
        Self::parse(path, &text)
    }

    /// Parses and checks pipeline text read from `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Self, Error> {
        let shown = path.display().to_string();
        let raw: RawPipeline = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(0, |s| {
                text[..s.start.min(text.len())].matches('\n').count() + 1
            });
            Error::Pipeline {
                at: format!("{shown}:{line}"),
                reason: e.message().to_owned(),
            }
        })?;
        let base_dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let out_dir = normalize(
            &base_dir.join(
                raw.out_dir
                    .clone()
                    .unwrap_or_else(|| format!("../target/lfd/{}", raw.name)),
            ),
        );
        let mut p = Self {
            file: path.to_path_buf(),
            base_dir,
            name: raw.name,
            title: raw.title,
            out_dir,
            threads: raw.threads.unwrap_or(2).max(1),
            world: raw.world.clone().unwrap_or_default(),
            stages: raw.stage,
            seed_sets: None,
            operators: raw.operators.clone(),
            stages_file: path.to_path_buf(),
            text: text.to_owned(),
            stages_text: text.to_owned(),
        };
        // A track file is named relative to the pipeline file.
        if let Some(t) = p.world.track.clone() {
            p.world.track = Some(p.resolve(&t).display().to_string());
        }
        let base_dir = p.base_dir.clone();
        for t in p.stages.iter_mut().filter_map(StageSpec::track_mut) {
            *t = normalize(&base_dir.join(&*t)).display().to_string();
        }
        if raw.version != PIPELINE_VERSION {
            return Err(p.error_at(
                "version",
                format!(
                    "pipeline version {} is not supported (this build reads {PIPELINE_VERSION})",
                    raw.version
                ),
            ));
        }
        if let Some(base) = &raw.extends {
            if !p.stages.is_empty() || raw.seed_sets.is_some() {
                return Err(p.error_at(
                    "extends",
                    "a file that extends another takes its stages from it; it has no [[stage]] \
                     or [seed_sets] of its own"
                        .into(),
                ));
            }
            let base_path = p.resolve(base);
            if normalize(&base_path) == normalize(path) {
                return Err(p.error_at("extends", "a file cannot extend itself".into()));
            }
            let b = Self::read(&base_path)?;
            if b.seed_sets.is_some() {
                return Err(p.error_at(
                    "extends",
                    format!(
                        "`{}` is a multi-seed study; extend a file with stages",
                        base_path.display()
                    ),
                ));
            }
            p.stages = b.stages;
            p.stages_file = b.stages_file;
            p.stages_text = b.stages_text;
            if raw.world.is_none() {
                p.world = b.world;
            }
            if p.operators.is_none() {
                p.operators = b.operators;
            }
            if raw.threads.is_none() {
                p.threads = b.threads;
            }
        }
        if let Some(name) = &p.operators {
            let task = lfd_task::task_by_name(&p.world.task)
                .map_err(|e| p.error_at("task", e.to_string()))?;
            if let Err(e) = lfd_feedback::shipped_operator_set(name, &task.action_spec()) {
                return Err(p.error_at("operators", format!("operators = \"{name}\": {e}")));
            }
        }
        if let Some(sets) = raw.seed_sets {
            if !p.stages.is_empty() || raw.world.is_some() {
                return Err(p.error_at(
                    "seed_sets",
                    "a file with [seed_sets] takes its stages and world from its study; \
                     it has no [[stage]] or [world] of its own"
                        .into(),
                ));
            }
            if !(2..=MAX_SEED_SETS).contains(&sets.count) {
                return Err(p.error_at(
                    "count",
                    format!(
                        "count = {}: a multi-seed study has 2 to {MAX_SEED_SETS} seed sets",
                        sets.count
                    ),
                ));
            }
            let study_path = p.resolve(&sets.study);
            if normalize(&study_path) == normalize(path) {
                return Err(p.error_at("study", "a study cannot be its own study".into()));
            }
            let study = Self::read(&study_path)?;
            if study.seed_sets.is_some() {
                return Err(p.error_at(
                    "study",
                    format!(
                        "study `{}` is itself a multi-seed study; name a file with stages",
                        study_path.display()
                    ),
                ));
            }
            for c in &sets.claim {
                let known = |n: &str| {
                    let n = match c.metric {
                        ClaimMetric::PracticeSuccess => match n.rsplit_once(':') {
                            Some((stage, "pre" | "post")) => stage,
                            _ => return false,
                        },
                        ClaimMetric::FinalWeight => match n.split_once(':') {
                            Some((stage, source)) if !source.is_empty() => stage,
                            _ => return false,
                        },
                        _ => n,
                    };
                    // A Table 7.2 variant an evaluate stage reads.
                    let variant = study.stages.iter().any(|s| match s {
                        StageSpec::Evaluate { inputs, .. } => {
                            inputs.iter().any(|i| i == n && variant_input(i).is_some())
                        }
                        _ => false,
                    });
                    variant
                        || study.stages.iter().any(|s| s.name() == n)
                        || n.strip_prefix("reference:").is_some_and(|r| {
                            lfd_world::ReferencePolicy::for_task(&study.world.task)
                                .iter()
                                .any(|x| x.name() == r)
                        })
                };
                let evaluate_ok = match (&c.evaluate, c.metric) {
                    (
                        None,
                        ClaimMetric::Points
                        | ClaimMetric::PracticeSuccess
                        | ClaimMetric::FinalWeight,
                    ) => true,
                    (None, _) => false,
                    (Some(e), _) => study
                        .stages
                        .iter()
                        .any(|s| s.name() == e && s.kind() == "evaluate"),
                };
                if !known(&c.better) || !known(&c.worse) || !evaluate_ok {
                    return Err(p.error_at(
                        "claim",
                        format!(
                            "claim \"{}\": `better`, `worse` must name stages of `{}` (or its \
                             references, `reference:NAME`; `STAGE:post` and `STAGE:pre` for \
                             practice_success; `STAGE:SOURCE` for final_weight; an evaluate \
                             stage's `STAGE:equal` or `STAGE:source:NAME`), and `evaluate` one \
                             of its evaluate stages (needed unless metric = \"points\", \
                             \"practice_success\" or \"final_weight\")",
                            c.text, sets.study
                        ),
                    ));
                }
            }
            p.world = study.world.clone();
            p.seed_sets = Some(SeedSets {
                study: Box::new(study),
                count: sets.count,
                claims: sets.claim,
                curves: sets.curves,
            });
            return Ok(p);
        }
        p.check()?;
        Ok(p)
    }

    /// Seed set `k` of a study: the same stages with every seed replaced
    /// (set 0 is the study itself). It keeps the study's threads: with seed
    /// sets side by side the cores are oversubscribed, which costs little,
    /// and the last seed sets of a run still use every core.
    pub fn seed_set(&self, k: usize) -> Self {
        let mut p = self.clone();
        p.seed_sets = None;
        if k == 0 {
            return p;
        }
        let remap = |s: &mut u64| *s = lfd_world::derive_seed(*s, "seed-set", k as u64);
        for stage in &mut p.stages {
            match stage {
                StageSpec::Demonstrate { seed, .. } => remap(seed),
                StageSpec::Practice { practice_seed, .. } => remap(practice_seed),
                StageSpec::Evaluate { test_seed, .. } => remap(test_seed),
                StageSpec::Convert { .. } | StageSpec::Train { .. } | StageSpec::Report { .. } => {}
            }
        }
        p
    }

    /// How many generated tracks the evaluate stage `name` runs on (0: the
    /// world's track, or no such stage).
    pub fn generated_tracks_of(&self, name: &str) -> usize {
        match self.stage(name) {
            Some(StageSpec::Evaluate {
                generated_tracks, ..
            }) => *generated_tracks,
            _ => 0,
        }
    }

    /// The stage named `name`, if any.
    pub fn stage(&self, name: &str) -> Option<&StageSpec> {
        self.stages.iter().find(|s| s.name() == name)
    }

    /// `file:line` of the line naming stage `name` (or the file).
    pub fn stage_at(&self, name: &str) -> String {
        let needle = format!("\"{name}\"");
        let line = self
            .stages_text
            .lines()
            .position(|l| {
                let t = l.trim_start();
                t.starts_with("name") && t.contains(&needle)
            })
            .map_or(0, |i| i + 1);
        format!("{}:{line}", self.stages_file.display())
    }

    fn error_at(&self, key: &str, reason: String) -> Error {
        Error::Pipeline {
            at: format!(
                "{}:{}",
                self.file.display(),
                crate::files::line_of_key(&self.text, key)
            ),
            reason,
        }
    }

    /// Checks names, references and parameter ranges.
    fn check(&self) -> Result<(), Error> {
        let mut seen: Vec<(&str, &'static str)> = Vec::new();
        for s in &self.stages {
            let at = || self.stage_at(s.name());
            let fail = |reason: String| Error::Pipeline { at: at(), reason };
            let name = s.name();
            if name.is_empty()
                || !name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(fail(format!(
                    "stage name `{name}`: use letters, digits, `-` and `_` only"
                )));
            }
            if seen.iter().any(|(n, _)| *n == name) {
                return Err(fail(format!("stage `{name}` is defined twice")));
            }
            for input in s.inputs() {
                let Some((_, kind)) = seen.iter().find(|(n, _)| *n == input) else {
                    return Err(fail(format!(
                        "stage `{name}` reads `{input}`, which is not an earlier stage"
                    )));
                };
                let ok = match s {
                    StageSpec::Convert { .. } => *kind == "demonstrate",
                    // A train stage from practice stages continues from their
                    // data and feedback (FPS phase 2 scaffolds the primitives
                    // phase 1 refined).
                    StageSpec::Train { .. } => *kind == "convert" || *kind == "practice",
                    StageSpec::Practice { start_from, .. } => {
                        if start_from.as_deref() == Some(input) {
                            *kind == "practice"
                        } else {
                            *kind == "train"
                        }
                    }
                    StageSpec::Evaluate { .. } => *kind == "train" || *kind == "practice",
                    StageSpec::Report { .. } => *kind == "evaluate",
                    StageSpec::Demonstrate { .. } => false,
                };
                if !ok {
                    return Err(fail(format!(
                        "a `{}` stage cannot read `{input}`, a `{kind}` stage",
                        s.kind()
                    )));
                }
            }
            match s {
                StageSpec::Demonstrate { goals, starts, .. } => {
                    let world_set = match self.world.task.as_str() {
                        lfd_task::TrajectoryFollowing::NAME => Some("sinusoid"),
                        lfd_task::BallInterception::NAME => Some("ball-starts"),
                        lfd_task::RacetrackRanges::NAME | lfd_task::RacetrackCamera::NAME => {
                            Some("track-runs")
                        }
                        _ => None,
                    };
                    if let GoalsSpec::Named(n) = goals
                        && !["baseline", "sinusoid", "ball-starts", "track-runs"]
                            .contains(&n.as_str())
                    {
                        return Err(fail(format!(
                            "goals = \"{n}\": the named sets are: baseline, sinusoid, ball-starts, \
                             track-runs"
                        )));
                    }
                    let named = match goals {
                        GoalsSpec::Named(n) => Some(n.as_str()),
                        GoalsSpec::List(_) => None,
                    };
                    match world_set {
                        Some(only) if named != Some(only) => {
                            return Err(fail(format!(
                                "goals: the `{}` world demonstrates from its own starts only: \
                                 goals = \"{only}\"",
                                self.world.task
                            )));
                        }
                        None if matches!(
                            named,
                            Some("sinusoid" | "ball-starts" | "track-runs")
                        ) =>
                        {
                            let owner = match named {
                                Some("sinusoid") => lfd_task::TrajectoryFollowing::NAME,
                                Some("ball-starts") => lfd_task::BallInterception::NAME,
                                _ => lfd_task::RacetrackRanges::NAME,
                            };
                            return Err(fail(format!(
                                "goals = \"{}\" is the {owner} world's; the `{}` world \
                                 demonstrates to goals",
                                named.unwrap_or_default(),
                                self.world.task
                            )));
                        }
                        _ => {}
                    }
                    if matches!(named, Some("ball-starts" | "track-runs")) != starts.is_some() {
                        return Err(fail(
                            "starts = N goes with goals = \"ball-starts\" or \"track-runs\", and \
                             only with them"
                                .into(),
                        ));
                    }
                    if *starts == Some(0) {
                        return Err(fail("starts: at least one start is needed".into()));
                    }
                    if matches!(goals, GoalsSpec::List(l) if l.is_empty()) {
                        return Err(fail("goals: at least one goal is needed".into()));
                    }
                }
                StageSpec::Convert { inputs, files, .. }
                    if inputs.is_empty() && files.is_empty() =>
                {
                    return Err(fail("a convert stage needs `inputs` or `files`".into()));
                }
                StageSpec::Train { inputs, .. } if inputs.is_empty() => {
                    return Err(fail("a train stage needs at least one input".into()));
                }
                StageSpec::Practice {
                    inputs,
                    runs,
                    start_from,
                    start_run,
                    snapshot_every,
                    ..
                } => {
                    if inputs.len() != 1 {
                        return Err(fail(
                            "a practice stage reads exactly one train stage".into(),
                        ));
                    }
                    if *snapshot_every == 0 {
                        return Err(fail("snapshot_every must be at least 1".into()));
                    }
                    if start_from.is_some() && (*start_run == 0 || *start_run > *runs) {
                        return Err(fail(format!(
                            "start_run = {start_run} must be in 1..={runs} with start_from"
                        )));
                    }
                    if start_from.is_none() && *start_run != 0 {
                        return Err(fail("start_run needs start_from".into()));
                    }
                }
                StageSpec::Evaluate { inputs, goals, .. } if inputs.is_empty() || *goals == 0 => {
                    return Err(fail(
                        "an evaluate stage needs inputs and at least one goal".into(),
                    ));
                }
                StageSpec::Evaluate {
                    references: true, ..
                } if lfd_world::ReferencePolicy::for_task(&self.world.task).is_empty() => {
                    return Err(fail(format!(
                        "references = true: the `{}` world has no reference controllers",
                        self.world.task
                    )));
                }
                StageSpec::Evaluate {
                    generated_tracks,
                    goals,
                    ..
                } if *generated_tracks > 0
                    && (!lfd_world::racetrack::is_track_task(&self.world.task)
                        || *generated_tracks > *goals) =>
                {
                    return Err(fail(format!(
                        "generated_tracks = {generated_tracks}: generated tracks are for the \
                         racetrack worlds (tasks `{}`, `{}`), at most one per test run (goals = \
                         {goals})",
                        lfd_task::RacetrackRanges::NAME,
                        lfd_task::RacetrackCamera::NAME
                    )));
                }
                StageSpec::Evaluate {
                    generated_tracks,
                    track: Some(_),
                    ..
                } if *generated_tracks > 0 => {
                    return Err(fail(
                        "`track` and `generated_tracks`: an evaluate stage drives one track or \
                         generated ones, not both"
                            .into(),
                    ));
                }
                StageSpec::Evaluate { goal_set, .. }
                    if *goal_set == lfd_world::GoalSetKind::Practice =>
                {
                    return Err(fail(
                        "goal_set = \"practice\": an evaluate stage draws `test` or `dev` goals, \
                         never the goals practice runs learn from"
                            .into(),
                    ));
                }
                StageSpec::Report { inputs, .. } if inputs.is_empty() => {
                    return Err(fail(
                        "a report stage reads at least one evaluate stage".into(),
                    ));
                }
                _ => {}
            }
            if s.track().is_some() && !lfd_world::racetrack::is_track_task(&self.world.task) {
                return Err(fail(format!(
                    "`track` is for the racetrack worlds; the `{}` world has none",
                    self.world.task
                )));
            }
            seen.push((name, s.kind()));
        }
        // A practice stage taken over must share the start stage and seed.
        for s in &self.stages {
            if let StageSpec::Practice {
                name,
                inputs,
                practice_seed,
                start_from: Some(from),
                start_run,
                ..
            } = s
                && let Some(StageSpec::Practice {
                    inputs: from_inputs,
                    practice_seed: from_seed,
                    runs: from_runs,
                    ..
                }) = self.stages.iter().find(|t| t.name() == from)
                && (from_inputs != inputs || from_seed != practice_seed || start_run > from_runs)
            {
                return Err(Error::Pipeline {
                    at: self.stage_at(name),
                    reason: format!(
                        "start_from `{from}` must start from the same train stage, use the \
                         same practice_seed and have at least start_run = {start_run} runs"
                    ),
                });
            }
        }
        Ok(())
    }

    /// The starts of a demonstrate stage's `goals` (and `starts`) under
    /// its `seed`.
    pub fn starts(spec: &GoalsSpec, starts: Option<usize>, seed: u64) -> Result<Vec<Start>, Error> {
        let goal = |x_m: f64, y_m: f64, theta_rad: f64| {
            Start::Goal(Goal {
                x_m,
                y_m,
                theta_rad,
            })
        };
        Ok(match spec {
            GoalsSpec::Named(n) if n == "sinusoid" => {
                let path = lfd_task::Trajectory::study_sinusoid();
                vec![goal(path.end().x, path.end().y, path.end_heading_rad())]
            }
            GoalsSpec::Named(n) if n == "ball-starts" => (0..starts.unwrap_or(0) as u64)
                .map(|i| ball_start(seed, "ball-demonstration", i).map(Start::Ball))
                .collect::<Result<_, _>>()?,
            // A racetrack run starts at the track's start whatever its goal.
            GoalsSpec::Named(n) if n == "track-runs" => {
                vec![goal(0.0, 0.0, 0.0); starts.unwrap_or(0)]
            }
            GoalsSpec::Named(_) => lfd_world::baseline_demonstration_goals()
                .into_iter()
                .map(Start::Goal)
                .collect(),
            GoalsSpec::List(l) => l.iter().map(|g| goal(g[0], g[1], g[2])).collect(),
        })
    }

    /// A path written in the file, resolved against its directory.
    pub fn resolve(&self, p: &str) -> PathBuf {
        normalize(&self.base_dir.join(p))
    }
}

/// `a/b/../c` as `a/c`, lexically (no file system access); a leading `..`
/// that cannot be removed stays.
pub fn normalize(p: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component<'_>> = Vec::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.last() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                Some(Component::RootDir | Component::Prefix(_)) => {}
                _ => out.push(c),
            },
            _ => out.push(c),
        }
    }
    if out.is_empty() {
        return PathBuf::from(".");
    }
    out.iter().collect()
}

/// An evaluate stage's input `STAGE:equal` or `STAGE:source:NAME`: a
/// Table 7.2 variant of a `dwl` stage's final policy
/// ([`crate::dwl::DwlVariant`]); `None` for a plain stage name.
pub fn variant_input(input: &str) -> Option<(&str, crate::dwl::DwlVariant)> {
    let (stage, variant) = input.split_once(':')?;
    Some((stage, crate::dwl::DwlVariant::parse(variant)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_normalized_lexically() {
        let check = |a: &str, b: &str| assert_eq!(normalize(Path::new(a)), PathBuf::from(b), "{a}");
        check("pipelines/../target/lfd/x", "target/lfd/x");
        check("./pipelines/./a", "pipelines/a");
        check("../a/../../b", "../../b");
        check("/a/../../b", "/b");
        check("pipelines/..", ".");
    }
}
