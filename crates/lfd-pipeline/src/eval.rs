//! `eval`: a bundle on a seeded test set in the in-process simulator.
//!
//! The test goals are drawn from the test seed alone
//! ([`lfd_world::GoalSetKind::Test`], a stream no practice set uses); each
//! goal is one execution from the start pose with its own plant-noise seed
//! derived from the test seed and the goal's index. Nothing is logged and
//! nothing feeds back: an evaluation only reads the bundle. The metrics are
//! the task's (positioning: success, final position and heading errors,
//! from the true pose), per goal and summarized.
//!
//! The world is the bundle's task's: a trajectory-following bundle runs
//! along the study's sinusoid ([`lfd_task::Trajectory::study_sinusoid`]),
//! one execution per test run with its own noise seed (the test set's
//! "goals" count runs; each run's goal is the path's end), and its report
//! adds the study's figures: execution time, precision (mean squared
//! distance to the path) and point turns. A task no world runs is refused
//! ([`check_world_for`]).

use std::path::{Path, PathBuf};

use lfd_log::Goal;
use lfd_policy::Policy;
use lfd_runtime::BundleFile;
use lfd_world::{
    EpisodeSpec, GoalBounds, GoalSetKind, PositioningWorld, ReferencePolicy, derive_seed,
};
use serde::{Deserialize, Serialize};

use crate::export::read_bundle;
use crate::files::{check_output, file_name, sha256_file, write_atomically};
use crate::sim::{Start, WorldSettings, ball_start, execute_spec, path_of};
use crate::trainset::InputFile;
use crate::{Error, SOFTWARE_VERSION};

/// Kind tag of an evaluation report.
pub const EVAL_KIND: &str = "lfd.eval";

/// The test set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestSet {
    /// Seed of the goals and of the plant noise.
    pub seed: u64,
    /// Number of goals.
    pub goals: usize,
    /// The box goals are drawn in.
    pub bounds: GoalBounds,
    /// Episode id of the first test execution (the rest follow).
    pub first_episode: u32,
    /// Which stream the goals come from: `test` (the default), or `dev`,
    /// the only set a study may calibrate on.
    #[serde(default = "test_kind", skip_serializing_if = "is_test_kind")]
    pub kind: GoalSetKind,
}

fn test_kind() -> GoalSetKind {
    GoalSetKind::Test
}

fn is_test_kind(k: &GoalSetKind) -> bool {
    *k == GoalSetKind::Test
}

impl TestSet {
    /// The thesis's test set size with the adopted bounds.
    pub fn positioning(seed: u64) -> Self {
        Self {
            seed,
            goals: lfd_world::TEST_SET_SIZE,
            bounds: GoalBounds::POSITIONING,
            first_episode: 10_000,
            kind: GoalSetKind::Test,
        }
    }

    /// The goals.
    pub fn goal_list(&self) -> Vec<Goal> {
        self.bounds.sample(self.kind, self.seed, self.goals)
    }
}

/// One test execution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalEpisode {
    /// The goal.
    pub goal: Goal,
    /// Task success (true pose).
    pub success: bool,
    /// Final position error (m).
    pub position_error_m: f64,
    /// Final heading error (rad, in [0, pi]).
    pub heading_error_rad: f64,
    /// Duration (s).
    pub duration_s: f64,
    /// Why it ended.
    pub end: String,
    /// Trajectory following: mean squared distance of the true path to
    /// the trajectory (m^2, thesis line 1065).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision_m2: Option<f64>,
    /// Trajectory following: point turns (measured speeds, `lfd-task`'s
    /// definition).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_turns: Option<usize>,
    /// Ball interception and racetracks: the task's execution time (s,
    /// Tables 3.2, 6.2 and 6.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub execution_time_s: Option<f64>,
    /// Ball interception: the closest approach to the ball (m; success is
    /// below 0.01 m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_ball_distance_m: Option<f64>,
    /// Racetrack: the percent of the track completed (thesis line 1817).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub completion_percent: Option<f64>,
    /// Racetrack: the mean executed translational speed (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_speed_mps: Option<f64>,
    /// Racetracks: whether the run ended off the track (the task's
    /// `left_track` metric).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left_track: Option<bool>,
    /// Racetracks: the largest measured translational speed (m/s) and
    /// turn rate magnitude (rad/s) of the run (thesis Table 6.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speeds: Option<[f64; 2]>,
    /// Drawn path: `[x, y, support class code]` (see [`crate::sim::class_code`]).
    pub path: Vec<[f64; 3]>,
    /// For a policy of several sub-policies, the index of the one that
    /// predicted each drawn point (255 where none did); empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub path_sub_policy: Vec<u8>,
}

/// Means over the test set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSummary {
    /// Executions.
    pub episodes: usize,
    /// Successful ones.
    pub successes: usize,
    /// `successes / episodes`, in percent.
    pub success_percent: f64,
    /// Mean final position error (m).
    pub mean_position_error_m: f64,
    /// Mean final heading error (rad).
    pub mean_heading_error_rad: f64,
    /// Mean duration (s).
    pub mean_duration_s: f64,
    /// Fraction of all steps whose support was black / dark blue / light blue.
    pub support_fractions: [f64; 3],
    /// Trajectory following: mean precision (m^2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_precision_m2: Option<f64>,
    /// Trajectory following: mean point turns per run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_point_turns: Option<f64>,
    /// Ball interception and racetracks: mean execution time of the
    /// successful runs (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_success_time_s: Option<f64>,
    /// Ball interception: mean closest approach to the ball (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_min_ball_distance_m: Option<f64>,
    /// Racetrack: mean percent of the track completed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_completion_percent: Option<f64>,
    /// Racetrack: mean of the runs' mean speeds (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_speed_mps: Option<f64>,
}

/// An evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalReport {
    /// Always [`EVAL_KIND`].
    pub kind: String,
    /// Software.
    pub software: String,
    /// The bundle evaluated.
    pub bundle: InputFile,
    /// Points in the policy.
    pub points: u64,
    /// Its kind (`lwr` in reports that predate kinds).
    #[serde(default)]
    pub policy: lfd_policy::PolicyKind,
    /// Set when a programmed reference controller was evaluated instead of a
    /// bundle (then `bundle` names the reference, `points` is 0 and `policy`
    /// means nothing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferencePolicy>,
    /// The world.
    pub world: WorldSettings,
    /// The test set.
    pub test: TestSet,
    /// Summary.
    pub summary: EvalSummary,
    /// Per goal, in test-set order.
    pub episodes: Vec<EvalEpisode>,
}

/// The most test goals one evaluation runs: each goal is a simulated
/// execution of up to a minute and its path is kept in the report, so this
/// bounds the work (hours on a laptop) and the report (about 100 MB of JSON).
pub const MAX_TEST_GOALS: usize = 10_000;

/// Steps between kept path points.
pub const PATH_STRIDE: usize = 3;

/// Runs `policy` on every goal of `test` in `world`, on up to `threads`
/// threads (results do not depend on the thread count). In a
/// trajectory-following world each goal is a run along the study's
/// sinusoid, whose goal is the path's end; in the ball world each is a
/// start drawn from the test seed's own stream.
pub fn evaluate_policy(
    world: &PositioningWorld,
    policy: &Policy,
    test: &TestSet,
    threads: usize,
) -> Result<Vec<EvalEpisode>, Error> {
    evaluate_runs(world, test, threads, |spec, _| {
        execute_spec(world, policy, None, spec)
    })
}

/// The starts of `test` in `world`: its goals, or in the ball world the
/// test seed's ball starts (robot and ball uniform on the field), in the
/// trajectory world the path's end once per run.
pub fn test_starts(world: &PositioningWorld, test: &TestSet) -> Result<Vec<Start>, Error> {
    if world.intercepts_balls() {
        return (0..test.goals as u64)
            .map(|i| ball_start(test.seed, "ball-test", i).map(Start::Ball))
            .collect();
    }
    if world.drives_tracks() {
        // Each run drives the world's track; its goal is the finish.
        let track = world.track().ok_or_else(|| {
            Error::Sim("the racetrack world has no track to evaluate on".to_owned())
        })?;
        let end = EpisodeSpec::track_execution(0, std::sync::Arc::clone(track), 0).goal;
        return Ok(vec![Start::Goal(end); test.goals]);
    }
    if world.follows_trajectories() {
        // Each run is along the sinusoid; its goal is the path's end.
        let path = lfd_task::Trajectory::study_sinusoid();
        let end = EpisodeSpec::trajectory_execution(0, path, 0).goal;
        return Ok(vec![Start::Goal(end); test.goals]);
    }
    Ok(test.goal_list().into_iter().map(Start::Goal).collect())
}

/// Runs every test execution of `test` in `world`, without a log: `run`
/// gets each one's episode and its goal.
fn evaluate_runs(
    world: &PositioningWorld,
    test: &TestSet,
    threads: usize,
    run: impl Fn(EpisodeSpec, Goal) -> Result<lfd_world::EpisodeResult, Error> + Sync,
) -> Result<Vec<EvalEpisode>, Error> {
    let starts = test_starts(world, test)?;
    let goals = starts.iter().map(Start::goal).collect();
    evaluate_goals(test, goals, threads, |episode, goal, seed| {
        let i = episode.saturating_sub(test.first_episode) as usize;
        let start = starts
            .get(i)
            .copied()
            .ok_or_else(|| Error::Sim(format!("no test start for episode {episode}")))?;
        run(
            start.execution_spec(world, episode, seed).without_log(),
            goal,
        )
    })
}

/// Refuses a bundle of a task `lfd eval` cannot run in the world of
/// `settings` (the task's defaults and, for a racetrack, its track),
/// saying why and naming the tasks it runs.
pub fn check_world_for(bundle: &Path, settings: &WorldSettings) -> Result<(), Error> {
    let why = match settings.world() {
        Ok(_) => return Ok(()),
        Err(e) => e.to_string(),
    };
    let worlds: Vec<&str> = lfd_task::TASK_NAMES
        .iter()
        .copied()
        .filter(|t| WorldSettings::for_task(t).world().is_ok())
        .collect();
    Err(Error::Mismatch {
        path: bundle.to_path_buf(),
        reason: format!(
            "bundle is for task `{}`, which `lfd eval` cannot run here: {why} (tasks it runs \
             without a track file: {})",
            settings.task,
            worlds.join(", ")
        ),
    })
}

/// Runs a reference controller on every goal of `test` in `world`, as
/// [`evaluate_policy`] runs a policy (same goals or starts, same noise
/// seeds).
pub fn evaluate_reference(
    world: &PositioningWorld,
    reference: ReferencePolicy,
    test: &TestSet,
    threads: usize,
) -> Result<Vec<EvalEpisode>, Error> {
    let file = BundleFile {
        bytes: Vec::new(),
        name: format!("{}.reference", reference.name()),
        sha256: String::new(),
    };
    evaluate_runs(world, test, threads, |spec, goal| {
        world
            .run_execution_with(&spec, reference.predictor(goal), None, &file)
            .map_err(|e| Error::Sim(e.to_string()))
    })
}

fn evaluate_goals(
    test: &TestSet,
    goals: Vec<Goal>,
    threads: usize,
    run: impl Fn(u32, Goal, u64) -> Result<lfd_world::EpisodeResult, Error> + Sync,
) -> Result<Vec<EvalEpisode>, Error> {
    let run_one = |i: usize, goal: Goal| -> Result<EvalEpisode, Error> {
        let seed = derive_seed(test.seed, "test-episode", i as u64);
        let episode = test
            .first_episode
            .saturating_add(u32::try_from(i).unwrap_or(u32::MAX));
        let r = run(episode, goal, seed)?;
        Ok(EvalEpisode {
            goal,
            success: r.success(),
            position_error_m: r.position_error_m(),
            heading_error_rad: r.heading_error_rad(),
            duration_s: r.duration_s(),
            end: r.end.as_text(),
            precision_m2: r.metrics.get("precision_m2"),
            point_turns: r.point_turns(),
            execution_time_s: (r.ball.is_some() || r.track.is_some())
                .then(|| r.metrics.get("execution_time_s"))
                .flatten(),
            min_ball_distance_m: r.metrics.get("min_ball_distance_m"),
            completion_percent: r.metrics.get("completion_percent"),
            mean_speed_mps: r.metrics.get("mean_speed_mps"),
            left_track: r.metrics.get("left_track").map(|v| v > 0.5),
            max_speeds: r.track.is_some().then(|| {
                r.steps.iter().fold([0.0f64, 0.0f64], |[v, w], s| {
                    [v.max(s.v_mps), w.max(s.omega_radps.abs())]
                })
            }),
            path: path_of(&r, PATH_STRIDE),
            path_sub_policy: crate::sim::path_sub_policies(&r, PATH_STRIDE),
        })
    };
    let threads = threads.clamp(1, goals.len().max(1));
    if threads == 1 {
        return goals
            .iter()
            .enumerate()
            .map(|(i, g)| run_one(i, *g))
            .collect();
    }
    let mut slots: Vec<Option<Result<EvalEpisode, Error>>> =
        (0..goals.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let chunks: Vec<_> = slots.chunks_mut(goals.len().div_ceil(threads)).collect();
        let mut start = 0;
        for chunk in chunks {
            let first = start;
            start += chunk.len();
            let goals = &goals;
            let run_one = &run_one;
            scope.spawn(move || {
                for (k, slot) in chunk.iter_mut().enumerate() {
                    *slot = Some(run_one(first + k, goals[first + k]));
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|s| s.unwrap_or_else(|| Err(Error::Sim("an evaluation thread stopped".into()))))
        .collect()
}

/// Summarizes test executions.
pub fn summarize(episodes: &[EvalEpisode]) -> EvalSummary {
    let n = episodes.len();
    let mean = |f: &dyn Fn(&EvalEpisode) -> f64| {
        if n == 0 {
            0.0
        } else {
            episodes.iter().map(f).sum::<f64>() / n as f64
        }
    };
    let mut classes = [0u64; 3];
    for e in episodes {
        for p in &e.path {
            let c = p[2] as usize;
            if c < 3 {
                classes[c] += 1;
            }
        }
    }
    let total = classes.iter().sum::<u64>().max(1) as f64;
    let successes = episodes.iter().filter(|e| e.success).count();
    EvalSummary {
        episodes: n,
        successes,
        success_percent: if n == 0 {
            0.0
        } else {
            100.0 * successes as f64 / n as f64
        },
        mean_position_error_m: mean(&|e| e.position_error_m),
        mean_heading_error_rad: mean(&|e| e.heading_error_rad),
        mean_duration_s: mean(&|e| e.duration_s),
        mean_precision_m2: mean_of(episodes.iter().map(|e| e.precision_m2)),
        mean_point_turns: mean_of(episodes.iter().map(|e| e.point_turns.map(|k| k as f64))),
        mean_success_time_s: mean_of(
            episodes
                .iter()
                .filter(|e| e.success)
                .map(|e| e.execution_time_s),
        )
        .filter(|_| episodes.iter().all(|e| e.execution_time_s.is_some())),
        mean_min_ball_distance_m: mean_of(episodes.iter().map(|e| e.min_ball_distance_m)),
        mean_completion_percent: mean_of(episodes.iter().map(|e| e.completion_percent)),
        mean_speed_mps: mean_of(episodes.iter().map(|e| e.mean_speed_mps)),
        support_fractions: classes.map(|c| c as f64 / total),
    }
}

/// Ball interception: each report's mean execution time over the test
/// starts every report intercepted (thesis Table 3.2, via
/// [`lfd_task::ball::summary::mean_time_where_all_succeeded`]); `None` when
/// the reports did not run the same starts.
pub fn common_interception_times(
    reports: &[&EvalReport],
) -> Option<lfd_task::ball::summary::CommonSuccessTimes> {
    let first = reports.first()?;
    let n = first.episodes.len();
    if reports
        .iter()
        .any(|r| r.test != first.test || r.episodes.len() != n)
    {
        return None;
    }
    let metrics = |e: &EvalEpisode| lfd_task::TaskMetrics {
        success: e.success,
        metrics: e
            .execution_time_s
            .map(|value| lfd_task::Metric {
                name: "execution_time_s".into(),
                value,
            })
            .into_iter()
            .collect(),
    };
    let per_start: Vec<Vec<lfd_task::TaskMetrics>> = (0..n)
        .map(|i| reports.iter().map(|r| metrics(&r.episodes[i])).collect())
        .collect();
    Some(lfd_task::ball::summary::mean_time_where_all_succeeded(
        &per_start,
    ))
}

/// The mean of values every episode has (`None` when one lacks it or
/// there are none).
fn mean_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Option<Vec<f64>> = values.collect();
    v.filter(|v| !v.is_empty())
        .map(|v| v.iter().sum::<f64>() / v.len() as f64)
}

/// Runs `eval` on a bundle file; writes the report to `out` when given.
pub fn eval_bundle(
    bundle: &Path,
    world_settings: &WorldSettings,
    test: &TestSet,
    threads: usize,
    out: Option<&PathBuf>,
) -> Result<EvalReport, Error> {
    if let Some(out) = out {
        check_output(out, &[bundle])?;
    }
    if test.goals == 0 || test.goals > MAX_TEST_GOALS {
        return Err(Error::Sim(format!(
            "{} test goals: an evaluation runs 1 to {MAX_TEST_GOALS}",
            test.goals
        )));
    }
    let b = read_bundle(bundle)?;
    if b.policy.task_name() != world_settings.task {
        return Err(Error::Mismatch {
            path: bundle.to_path_buf(),
            reason: format!(
                "bundle is for task `{}`, the world runs `{}`",
                b.policy.task_name(),
                world_settings.task
            ),
        });
    }
    // As the runtime does: a bundle made for one robot profile is refused
    // on another (a bundle that names no profile runs on any).
    if let Some(made_for) = b.info.robot_profile.as_deref()
        && made_for != world_settings.profile
    {
        return Err(Error::Mismatch {
            path: bundle.to_path_buf(),
            reason: format!(
                "bundle is for robot profile `{made_for}`, the simulated robot is `{}`: \
                 pass `--profile {made_for}`, or export the policy for `{}`",
                world_settings.profile, world_settings.profile
            ),
        });
    }
    let world = world_settings.world()?;
    let episodes = evaluate_policy(&world, &b.policy, test, threads)?;
    let points = b
        .policy
        .sub_policies()
        .iter()
        .map(|s| s.dataset().len() as u64)
        .sum();
    let report = EvalReport {
        kind: EVAL_KIND.to_owned(),
        software: SOFTWARE_VERSION.to_owned(),
        bundle: InputFile {
            name: file_name(bundle),
            sha256: sha256_file(bundle)?,
        },
        points,
        policy: b.policy.kind(),
        reference: None,
        world: world_settings.clone(),
        test: *test,
        summary: summarize(&episodes),
        episodes,
    };
    if let Some(out) = out {
        write_json(out, &report)?;
    }
    Ok(report)
}

/// Writes a value as pretty JSON (temporary name, then rename).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), Error> {
    let mut text =
        serde_json::to_string_pretty(value).map_err(|e| Error::bad(path, e.to_string()))?;
    text.push('\n');
    write_atomically(path, text.as_bytes())
}

/// Reads an evaluation report.
pub fn read_eval(path: &Path) -> Result<EvalReport, Error> {
    let text = crate::files::read_report_text(path)?;
    let r: EvalReport = serde_json::from_str(&text)
        .map_err(|e| Error::bad(path, format!("not an evaluation report: {e}")))?;
    if r.kind != EVAL_KIND {
        return Err(Error::bad(
            path,
            format!("not an evaluation report: kind `{}`", r.kind),
        ));
    }
    Ok(r)
}

impl std::fmt::Display for EvalReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = &self.summary;
        writeln!(
            f,
            "{}: {} policy, {} test goals (seed {}), {} points",
            self.bundle.name, self.policy, s.episodes, self.test.seed, self.points
        )?;
        if let (Some(c), Some(v)) = (s.mean_completion_percent, s.mean_speed_mps) {
            writeln!(
                f,
                "  finished {:.0} % ({}/{}), mean track completed {c:.1} %, mean speed {v:.2} m/s, mean duration {:.1} s",
                s.success_percent, s.successes, s.episodes, s.mean_duration_s,
            )?;
        } else if let Some(d) = s.mean_min_ball_distance_m {
            let time = s
                .mean_success_time_s
                .map_or_else(|| "none succeeded".to_owned(), |t| format!("{t:.2} s"));
            writeln!(
                f,
                "  interceptions {:.0} % ({}/{}), mean execution time of the interceptions {time}, mean closest approach {d:.3} m",
                s.success_percent, s.successes, s.episodes,
            )?;
        } else {
            writeln!(
                f,
                "  success {:.0} % ({}/{}), mean position error {:.3} m, mean heading error {:.3} rad, mean duration {:.1} s",
                s.success_percent,
                s.successes,
                s.episodes,
                s.mean_position_error_m,
                s.mean_heading_error_rad,
                s.mean_duration_s
            )?;
        }
        if let (Some(p), Some(t)) = (s.mean_precision_m2, s.mean_point_turns) {
            writeln!(
                f,
                "  along the sinusoid: mean precision {p:.4} m^2 (mean squared distance to the path), \
                 {t:.1} point turns per run"
            )?;
        }
        writeln!(
            f,
            "  support along the paths: {:.0} % black, {:.0} % dark blue, {:.0} % light blue",
            100.0 * s.support_fractions[0],
            100.0 * s.support_fractions[1],
            100.0 * s.support_fractions[2]
        )
    }
}
