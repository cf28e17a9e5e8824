//! Multi-seed studies (issue 12, item 5; sharding: issue 16, item 4): one
//! study file run once per seed set, side by side, and one report across
//! the seed sets.
//!
//! A file with a `[seed_sets]` table names a study (a pipeline file with
//! stages) and a count. Seed set 0 is the study with its own seeds; seed set
//! `k` replaces every seed `s` of the study (demonstrations, practice goals
//! and so the teachers and plant noise of every run, test goals) by
//! `derive_seed(s, "seed-set", k)` ([`Pipeline::seed_set`]). Each seed set
//! runs into `OUT/seed-KK/` exactly as `lfd pipeline run STUDY --out-dir
//! OUT/seed-KK` would; up to the file's `threads` seed sets run at once,
//! each with the study's own `threads`.
//!
//! `--shard I/N` runs the seed sets `k` with `k mod N = I - 1` only, so N
//! jobs of a batch scheduler share the work; [`report_seed_sets`] (`lfd
//! pipeline report FILE`) then reads every seed set's outputs from disk and
//! writes `OUT/report/report.md` and `OUT/report/seed-sets.json`. An
//! unsharded run ends with the same call, so a merged report is the same
//! bytes as an unsharded one. The report depends only on the seed sets'
//! outputs: no time, host or shard is written into it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::outputs::EvalEntry;
use super::run::{Progress, RunSummary, run_pipeline};
use super::spec::{Claim, ClaimMetric, Pipeline, SeedSets, StageSpec};
use crate::Error;
use crate::eval::{EvalReport, read_eval};
use crate::files::{read_text, write_atomically};
use crate::stats::{bootstrap_mean_interval, mcnemar_exact, mean_sd};

/// The I-th (1-based) of N disjoint parts of a multi-seed study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1..=count.
    pub index: usize,
    /// Parts.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "shard `{s}`: write I/N with 1 <= I <= N, e.g. 2/3 (a job array's 0-based index i is shard i+1)"
            )
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl Shard {
    /// Whether seed set `k` (0-based) is in this shard.
    pub fn holds(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }
}

/// Directory of seed set `k` under `out`.
pub fn seed_set_dir(out: &Path, k: usize) -> PathBuf {
    out.join(format!("seed-{k:02}"))
}

/// Progress of one seed set: stage names prefixed with the set.
struct Prefixed<'a> {
    inner: &'a dyn Progress,
    prefix: String,
}

impl Progress for Prefixed<'_> {
    fn stage_start(&self, name: &str, kind: &str, steps: u64) {
        self.inner
            .stage_start(&format!("{}/{name}", self.prefix), kind, steps);
    }
    fn step(&self, stage: &str, what: &str, ran: bool) {
        self.inner
            .step(&format!("{}/{stage}", self.prefix), what, ran);
    }
    fn stage_end(&self, name: &str, summary: &str) {
        self.inner
            .stage_end(&format!("{}/{name}", self.prefix), summary);
    }
}

/// Runs the seed sets of a multi-seed study (those of `shard`, or all), up
/// to `pipeline.threads` at once; without a shard (or with `1/1`) ends with
/// the report across seed sets.
pub fn run_seed_sets(
    pipeline: &Pipeline,
    out_dir: Option<&Path>,
    progress: &dyn Progress,
    shard: Option<Shard>,
) -> Result<RunSummary, Error> {
    let sets = seed_sets_of(pipeline)?;
    let out = out_dir.map_or_else(|| pipeline.out_dir.clone(), Path::to_path_buf);
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, "create directory", e))?;
    let todo: Vec<usize> = (0..sets.count)
        .filter(|k| shard.is_none_or(|s| s.holds(*k)))
        .collect();
    // One bar for the whole study: a step per finished seed set.
    let overall = format!("{} seed sets", pipeline.name);
    progress.stage_start(&overall, "seed sets", todo.len() as u64);
    let next = std::sync::Mutex::new(0usize);
    let results: std::sync::Mutex<Vec<(usize, Result<RunSummary, Error>)>> =
        std::sync::Mutex::new(Vec::new());
    let worker = || {
        loop {
            let i = {
                let Ok(mut n) = next.lock() else { return };
                let i = *n;
                *n += 1;
                i
            };
            let Some(&k) = todo.get(i) else { return };
            let mut study = sets.study.seed_set(k);
            if !sets.curves {
                for s in &mut study.stages {
                    if let StageSpec::Evaluate { curves, .. } = s {
                        *curves = false;
                    }
                }
            }
            let prefixed = Prefixed {
                inner: progress,
                prefix: format!("seed-{k:02}"),
            };
            let r = run_pipeline(&study, Some(&seed_set_dir(&out, k)), &prefixed);
            let failed = r.is_err();
            progress.step(&overall, &format!("seed-{k:02}"), !failed);
            if let Ok(mut v) = results.lock() {
                v.push((k, r));
            }
            if failed {
                // Stop handing out seed sets; running ones finish.
                if let Ok(mut n) = next.lock() {
                    *n = todo.len();
                }
                return;
            }
        }
    };
    let threads = pipeline.threads.clamp(1, todo.len().max(1));
    std::thread::scope(|scope| {
        for _ in 1..threads {
            scope.spawn(worker);
        }
        worker();
    });
    let mut results = results
        .into_inner()
        .map_err(|_| Error::Sim("a seed-set thread stopped".into()))?;
    results.sort_by_key(|(k, _)| *k);
    progress.stage_end(
        &overall,
        &format!("{} of {} seed sets run", results.len(), sets.count),
    );
    let mut summary = RunSummary::default();
    for (k, r) in results {
        let r = r.map_err(|e| Error::Sim(format!("seed set {k}: {e}")))?;
        summary.steps_run += r.steps_run;
        summary.steps_skipped += r.steps_skipped;
        for (stage, n) in r.ran_by_stage {
            summary
                .ran_by_stage
                .insert(format!("seed-{k:02}/{stage}"), n);
        }
        for (kind, (n, secs)) in r.seconds_by_kind {
            let e = summary.seconds_by_kind.entry(kind).or_insert((0, 0.0));
            e.0 += n;
            e.1 += secs;
        }
        for (stage, b) in r.bundles {
            summary.bundles.push((format!("seed-{k:02}/{stage}"), b));
        }
    }
    if shard.is_none_or(|s| s.count == 1) {
        summary.report = Some(report_seed_sets(pipeline, Some(&out))?);
    }
    Ok(summary)
}

fn seed_sets_of(pipeline: &Pipeline) -> Result<&SeedSets, Error> {
    pipeline.seed_sets.as_ref().ok_or_else(|| Error::Pipeline {
        at: pipeline.file.display().to_string(),
        reason: "this pipeline has no [seed_sets]: `--shard` and `lfd pipeline report` are for \
                 multi-seed studies"
            .into(),
    })
}

/// What the report reads of one seed set: the final evaluations of every
/// evaluate stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct SetResult {
    set: usize,
    /// Seeds of the set's stages, by stage name.
    seeds: BTreeMap<String, u64>,
    /// Final evaluations by evaluate stage, in stage order.
    finals: BTreeMap<String, Vec<EvalEntry>>,
    /// Ball interception: per evaluate stage, each final policy's mean
    /// execution time on the test starts every one of them intercepted
    /// (NaN when there is none).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    common_times: BTreeMap<String, BTreeMap<String, f64>>,
    /// Practice stages that re-executed their rounds: success before and
    /// after feedback (%).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    practice: BTreeMap<String, [f64; 2]>,
    /// `dwl` practice stages: each source's normalized weight after the
    /// last run.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    weights: BTreeMap<String, BTreeMap<String, f64>>,
}

/// Each final policy's mean execution time on the starts all of `finals`
/// intercepted (ball interception; empty for other tasks).
fn common_times(dir: &Path, finals: &[EvalEntry]) -> Result<BTreeMap<String, f64>, Error> {
    if finals
        .iter()
        .any(|e| e.summary.mean_min_ball_distance_m.is_none())
    {
        return Ok(BTreeMap::new());
    }
    let reports = finals
        .iter()
        .map(|e| read_eval(&dir.join(&e.report)))
        .collect::<Result<Vec<_>, _>>()?;
    let means = crate::eval::common_interception_times(&reports.iter().collect::<Vec<_>>())
        .and_then(|c| c.mean_execution_time_s);
    Ok(finals
        .iter()
        .enumerate()
        .map(|(k, e)| (e.stage.clone(), means.as_ref().map_or(f64::NAN, |m| m[k])))
        .collect())
}

/// Success before and after feedback (%) of every practice stage of `study`
/// whose history has a re-execution for each round.
fn practice_success(dir: &Path, study: &Pipeline) -> Result<BTreeMap<String, [f64; 2]>, Error> {
    let mut out = BTreeMap::new();
    for s in &study.stages {
        let StageSpec::Practice {
            name,
            reexecute: true,
            ..
        } = s
        else {
            continue;
        };
        let f = dir.join(name).join("history.json");
        let h: PracticeHistoryFile =
            serde_json::from_str(&read_text(&f)?).map_err(|err| Error::bad(&f, err.to_string()))?;
        let rounds: Vec<(bool, bool)> = h
            .runs
            .iter()
            .filter_map(|r| Some((r.outcome.as_ref()?.success, r.rerun.as_ref()?.success)))
            .collect();
        if rounds.is_empty() {
            continue;
        }
        let pct = |k: usize| 100.0 * k as f64 / rounds.len() as f64;
        out.insert(
            name.clone(),
            [
                pct(rounds.iter().filter(|r| r.0).count()),
                pct(rounds.iter().filter(|r| r.1).count()),
            ],
        );
    }
    Ok(out)
}

/// Each `dwl` practice stage's sources' normalized weights `w / sum w`
/// after its last run.
fn final_weights(
    dir: &Path,
    study: &Pipeline,
) -> Result<BTreeMap<String, BTreeMap<String, f64>>, Error> {
    let mut out = BTreeMap::new();
    for s in &study.stages {
        let StageSpec::Practice { name, .. } = s else {
            continue;
        };
        let f = dir.join(name).join("history.json");
        let h: PracticeHistoryFile =
            serde_json::from_str(&read_text(&f)?).map_err(|err| Error::bad(&f, err.to_string()))?;
        let Some(w) = h.runs.iter().rev().find_map(|r| r.weights.as_ref()) else {
            continue;
        };
        out.insert(
            name.clone(),
            w.sources.iter().cloned().zip(w.normalized()).collect(),
        );
    }
    Ok(out)
}

#[derive(Deserialize)]
struct PracticeHistoryFile {
    runs: Vec<super::outputs::PracticeRun>,
}

#[derive(Deserialize)]
struct EvalSummaryFile {
    evaluations: Vec<EvalEntry>,
}

fn seeds_of(study: &Pipeline) -> BTreeMap<String, u64> {
    study
        .stages
        .iter()
        .filter_map(|s| match s {
            StageSpec::Demonstrate { name, seed, .. } => Some((name.clone(), *seed)),
            StageSpec::Practice {
                name,
                practice_seed,
                ..
            } => Some((name.clone(), *practice_seed)),
            StageSpec::Evaluate {
                name, test_seed, ..
            } => Some((name.clone(), *test_seed)),
            _ => None,
        })
        .collect()
}

/// Writes the report across the seed sets of a multi-seed study from what
/// the seed sets wrote (all of them must have run); returns its path.
pub fn report_seed_sets(pipeline: &Pipeline, out_dir: Option<&Path>) -> Result<PathBuf, Error> {
    let sets = seed_sets_of(pipeline)?;
    let out = out_dir.map_or_else(|| pipeline.out_dir.clone(), Path::to_path_buf);
    let evaluates: Vec<&str> = sets
        .study
        .stages
        .iter()
        .filter(|s| s.kind() == "evaluate")
        .map(StageSpec::name)
        .collect();
    let mut results = Vec::with_capacity(sets.count);
    let mut missing = Vec::new();
    for k in 0..sets.count {
        let dir = seed_set_dir(&out, k);
        let mut finals = BTreeMap::new();
        let mut complete = true;
        for e in &evaluates {
            let f = dir.join(e).join("summary.json");
            if !f.exists() {
                complete = false;
                break;
            }
            let s: EvalSummaryFile = serde_json::from_str(&read_text(&f)?)
                .map_err(|err| Error::bad(&f, err.to_string()))?;
            finals.insert(
                (*e).to_owned(),
                s.evaluations
                    .into_iter()
                    .filter(|x| x.final_policy)
                    .collect::<Vec<_>>(),
            );
        }
        if !complete {
            missing.push(k);
            continue;
        }
        let mut times = BTreeMap::new();
        for (e, f) in &finals {
            let t = common_times(&dir, f)?;
            if !t.is_empty() {
                times.insert(e.clone(), t);
            }
        }
        results.push(SetResult {
            set: k,
            seeds: seeds_of(&sets.study.seed_set(k)),
            practice: practice_success(&dir, &sets.study)?,
            weights: final_weights(&dir, &sets.study)?,
            common_times: times,
            finals,
        });
    }
    if !missing.is_empty() {
        let list: Vec<String> = missing.iter().map(|k| format!("seed-{k:02}")).collect();
        return Err(Error::Pipeline {
            at: pipeline.file.display().to_string(),
            reason: format!(
                "{} of {} seed sets have not run under {} ({}): run them with `lfd pipeline run {} \
                 --shard I/N` (every I of the same N) before `lfd pipeline report`",
                missing.len(),
                sets.count,
                out.display(),
                list.join(", "),
                pipeline.file.display()
            ),
        });
    }
    let dir = out.join("report");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "create directory", e))?;
    let md = render(pipeline, sets, &out, &evaluates, &results)?;
    let data = serde_json::json!({
        "kind": "lfd.seed_sets",
        "software": crate::SOFTWARE_VERSION,
        "study": crate::files::file_name(&sets.study.file),
        "seed_sets": results,
    });
    let mut text = serde_json::to_string_pretty(&data).map_err(|e| Error::Sim(e.to_string()))?;
    text.push('\n');
    write_atomically(&dir.join("seed-sets.json"), text.as_bytes())?;
    let path = dir.join("report.md");
    write_atomically(&path, md.as_bytes())?;
    Ok(path)
}

fn label(sets: &SeedSets, stage: &str) -> String {
    let none = super::spec::ThesisFigures::default();
    super::report::label_of(thesis_of(sets).unwrap_or(&none), stage)
}

fn thesis_of(sets: &SeedSets) -> Option<&super::spec::ThesisFigures> {
    sets.study.stages.iter().find_map(|s| match s {
        StageSpec::Report { thesis, .. } => Some(thesis),
        _ => None,
    })
}

fn metric_of(e: &EvalEntry, m: ClaimMetric) -> f64 {
    match m {
        ClaimMetric::Success => e.summary.success_percent,
        ClaimMetric::HeadingError => e.summary.mean_heading_error_rad,
        ClaimMetric::PositionError => e.summary.mean_position_error_m,
        ClaimMetric::Points => e.points as f64,
        ClaimMetric::ExecutionTime => e.summary.mean_duration_s,
        ClaimMetric::Precision => e.summary.mean_precision_m2.unwrap_or(f64::NAN),
        ClaimMetric::PointTurns => e.summary.mean_point_turns.unwrap_or(f64::NAN),
        // Read from the seed set's own figures (`claim_differences`).
        ClaimMetric::Completion => e.summary.mean_completion_percent.unwrap_or(f64::NAN),
        ClaimMetric::Speed => e.summary.mean_speed_mps.unwrap_or(f64::NAN),
        ClaimMetric::CommonInterceptionTime
        | ClaimMetric::PracticeSuccess
        | ClaimMetric::FinalWeight => f64::NAN,
    }
}

/// `m` of stage `st` in evaluate stage `ev`, one value per seed set that
/// has it.
fn values_of(results: &[SetResult], ev: &str, st: &str, m: ClaimMetric) -> Vec<f64> {
    results
        .iter()
        .filter_map(|r| entry(r, ev, st).map(|e| metric_of(e, m)))
        .collect()
}

fn entry<'a>(r: &'a SetResult, evaluate: &str, stage: &str) -> Option<&'a EvalEntry> {
    r.finals.get(evaluate)?.iter().find(|e| e.stage == stage)
}

/// Seed of the bootstrap resampling: fixed, so a report is reproducible.
const BOOTSTRAP_SEED: u64 = 0x5eed_5e75;

fn render(
    pipeline: &Pipeline,
    sets: &SeedSets,
    out: &Path,
    evaluates: &[&str],
    results: &[SetResult],
) -> Result<String, Error> {
    let mut md = String::new();
    let title = pipeline
        .title
        .clone()
        .unwrap_or_else(|| pipeline.name.clone());
    let study_name = crate::files::file_name(&sets.study.file);
    let _ = writeln!(md, "# {title}\n");
    let _ = writeln!(
        md,
        "Made by `lfd pipeline run` of `{}` ({}, git {}): the study `{study_name}` run for {} \
         seed sets. Seed set 0 has the study's own seeds; seed set k replaces every seed s of \
         the study by `derive_seed(s, \"seed-set\", k)`, so the demonstrations, the practice \
         goals, the teachers' and the plant's randomness in every run, and the test goals are \
         all drawn anew. Each seed set's own report is `seed-KK/report/report.md`. Test goals \
         come from their own stream and chose nothing; no set-up choice was calibrated, so no \
         development (`dev`) goals were drawn.\n",
        crate::files::file_name(&pipeline.file),
        crate::STAMP_VERSION,
        lfd_log::GIT_HASH,
        results.len(),
    );
    // Each evaluate stage's policies, in the order of the first set's table
    // (studies evaluate different policies in different stages: FPS's
    // primitives each on their subset).
    let stages_of = |ev: &str| -> Vec<String> {
        results
            .first()
            .and_then(|r| r.finals.get(ev))
            .map(|v| v.iter().map(|e| e.stage.clone()).collect())
            .unwrap_or_default()
    };
    let thesis = thesis_of(sets);
    for ev in evaluates {
        let stages = stages_of(ev);
        let goals = results
            .first()
            .and_then(|r| r.finals.get(*ev))
            .and_then(|v| v.first())
            .map_or(0, |e| e.summary.episodes);
        let follows = results
            .first()
            .and_then(|r| r.finals.get(*ev))
            .and_then(|v| v.first())
            .is_some_and(|e| e.summary.mean_precision_m2.is_some());
        if follows {
            trajectory_table(&mut md, sets, ev, goals, &stages, results);
            continue;
        }
        let ball = results
            .first()
            .and_then(|r| r.finals.get(*ev))
            .and_then(|v| v.first())
            .is_some_and(|e| e.summary.mean_min_ball_distance_m.is_some());
        if ball {
            ball_table(&mut md, sets, ev, goals, &stages, results);
            paired_across_sets(&mut md, sets, out, ev, &stages, results)?;
            continue;
        }
        let track = results
            .first()
            .and_then(|r| r.finals.get(*ev))
            .and_then(|v| v.first())
            .is_some_and(|e| e.summary.mean_completion_percent.is_some());
        if track {
            let first = evaluates.first() == Some(ev);
            track_table(&mut md, sets, ev, goals, &stages, results, first);
            paired_across_sets(&mut md, sets, out, ev, &stages, results)?;
            continue;
        }
        let _ = writeln!(
            md,
            "## `{ev}`: {goals} test goals per seed set, {} seed sets\n",
            results.len()
        );
        let _ = writeln!(
            md,
            "| policy | success mean (%) | sd | min - max | thesis (%) | heading error mean (rad) | sd | position error mean (m) | sd | points mean | sd |\n\
             |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        );
        for st in &stages {
            let vals = |m: ClaimMetric| values_of(results, ev, st, m);
            let s = vals(ClaimMetric::Success);
            if s.is_empty() {
                continue;
            }
            let (sm, ssd) = mean_sd(&s);
            let lo = s.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let (hm, hsd) = mean_sd(&vals(ClaimMetric::HeadingError));
            let (pm, psd) = mean_sd(&vals(ClaimMetric::PositionError));
            let points = if st.starts_with("reference:") {
                "- | -".to_owned()
            } else {
                let (nm, nsd) = mean_sd(&vals(ClaimMetric::Points));
                format!("{nm:.0} | {nsd:.0}")
            };
            let th = thesis
                .and_then(|t| t.success_percent.get(st))
                .map_or_else(String::new, |v| format!("{v:.0}"));
            let _ = writeln!(
                md,
                "| {} | {sm:.1} | {ssd:.1} | {lo:.0} - {hi:.0} | {th} | {hm:.3} | {hsd:.3} | {pm:.3} | {psd:.3} | {points} |",
                label(sets, st)
            );
        }
        let _ = writeln!(md);
        paired_across_sets(&mut md, sets, out, ev, &stages, results)?;
    }
    findings(&mut md, sets, results);
    // Per seed set.
    if let Some(ev) = evaluates.last() {
        let stages = stages_of(ev);
        // Trajectory following's success is reaching the path's end.
        let follows = pipeline_follows(sets);
        let what = if follows { "End reached" } else { "Success" };
        let _ = writeln!(md, "## {what} per seed set (`{ev}`, %)\n");
        let mut head = String::from("| seed set |");
        let mut rule = String::from("|---:|");
        for st in &stages {
            let _ = write!(head, " {} |", label(sets, st));
            rule.push_str("---:|");
        }
        let _ = writeln!(md, "{head}\n{rule}");
        for r in results {
            let mut line = format!("| {} |", r.set);
            for st in &stages {
                match entry(r, ev, st) {
                    Some(e) => {
                        let _ = write!(line, " {:.1} |", e.summary.success_percent);
                    }
                    None => line.push_str(" |"),
                }
            }
            let _ = writeln!(md, "{line}");
        }
        let _ = writeln!(md);
    }
    if let Some(t) = thesis
        && !t.source.is_empty()
    {
        let _ = writeln!(md, "Thesis figures: {}.", t.source);
    }
    Ok(md)
}

/// Whether the study runs the trajectory-following world.
fn pipeline_follows(sets: &SeedSets) -> bool {
    sets.study.world.task == lfd_task::TrajectoryFollowing::NAME
}

/// Trajectory following: each policy's execution time, precision and point
/// turns across seed sets, beside thesis Table 5.2's times.
fn trajectory_table(
    md: &mut String,
    sets: &SeedSets,
    ev: &str,
    runs: usize,
    stages: &[String],
    results: &[SetResult],
) {
    let _ = writeln!(
        md,
        "## `{ev}`: {runs} runs along the sinusoid per policy and seed set, {} seed sets\n\n\
         | policy | end reached mean (%) | sd | execution time mean (s) | sd | thesis time (s) | \
         precision mean (m^2) | sd | point turns mean | sd | points mean | sd |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        results.len()
    );
    let thesis = thesis_of(sets);
    for st in stages {
        let vals = |m: ClaimMetric| values_of(results, ev, st, m);
        let s = vals(ClaimMetric::Success);
        if s.is_empty() {
            continue;
        }
        let (sm, ssd) = mean_sd(&s);
        let (tm, tsd) = mean_sd(&vals(ClaimMetric::ExecutionTime));
        let (pm, psd) = mean_sd(&vals(ClaimMetric::Precision));
        let (km, ksd) = mean_sd(&vals(ClaimMetric::PointTurns));
        let (nm, nsd) = mean_sd(&vals(ClaimMetric::Points));
        let th = thesis
            .and_then(|t| t.execution_time_s.get(st))
            .map_or_else(String::new, |v| format!("{v:.2}"));
        let _ = writeln!(
            md,
            "| {} | {sm:.1} | {ssd:.1} | {tm:.2} | {tsd:.2} | {th} | {pm:.4} | {psd:.4} | {km:.2} | {ksd:.2} | {nm:.0} | {nsd:.0} |",
            label(sets, st)
        );
    }
    let _ = writeln!(
        md,
        "\nEnd reached: the true pose within 0.3 m of the path's end when the run stopped \
         (a run that never gets there stops at 30 s and counts 30 s). Precision: mean squared \
         distance of the true path to the sinusoid (thesis line 1065). Point turns: runs of at \
         least 10 steps turning on the spot. The teacher's demonstration of each seed set is in \
         that set's own report.\n"
    );
}

/// Ball interception: each policy's test success and its execution time
/// on the starts every policy intercepted, across seed sets, beside thesis
/// Table 3.2; then each re-executing practice stage's Table 3.1 figures.
fn ball_table(
    md: &mut String,
    sets: &SeedSets,
    ev: &str,
    starts: usize,
    stages: &[String],
    results: &[SetResult],
) {
    let thesis = thesis_of(sets);
    let _ = writeln!(
        md,
        "## `{ev}`: {starts} test starts per seed set, {} seed sets (thesis Table 3.2)\n\n\
         | policy | success mean (%) | sd | min - max | thesis (%) | time on starts all intercepted, mean (s) | sd | seed sets with such starts | thesis time (s) | closest approach mean (m) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        results.len()
    );
    for st in stages {
        let s = values_of(results, ev, st, ClaimMetric::Success);
        if s.is_empty() {
            continue;
        }
        let (sm, ssd) = mean_sd(&s);
        let lo = s.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let times: Vec<f64> = results
            .iter()
            .filter_map(|r| r.common_times.get(ev)?.get(st).copied())
            .filter(|t| t.is_finite())
            .collect();
        let (tm, tsd) = mean_sd(&times);
        let closest: Vec<f64> = results
            .iter()
            .filter_map(|r| entry(r, ev, st)?.summary.mean_min_ball_distance_m)
            .collect();
        let (cm, _) = mean_sd(&closest);
        let th = |m: Option<&BTreeMap<String, f64>>, d: usize| {
            m.and_then(|m| m.get(st))
                .map_or_else(String::new, |v| format!("{v:.d$}"))
        };
        let (time, time_sd) = if times.is_empty() {
            ("-".to_owned(), "-".to_owned())
        } else {
            (format!("{tm:.2}"), format!("{tsd:.2}"))
        };
        let _ = writeln!(
            md,
            "| {} | {sm:.1} | {ssd:.1} | {lo:.0} - {hi:.0} | {} | {time} | {time_sd} | {} | {} | {cm:.3} |",
            label(sets, st),
            th(thesis.map(|t| &t.success_percent), 0),
            times.len(),
            th(thesis.map(|t| &t.execution_time_s), 2),
        );
    }
    let _ = writeln!(
        md,
        "\nSuccess: within 0.01 m of the ball with both on the field. Time: each seed set's \
         mean execution time on its test starts that every row intercepted (thesis 3.2.2.2); \
         a seed set with no such start has none.\n"
    );
    let practice: Vec<&String> = results
        .first()
        .map(|r| r.practice.keys().collect())
        .unwrap_or_default();
    for st in practice {
        let pre: Vec<f64> = results
            .iter()
            .filter_map(|r| Some(r.practice.get(st)?[0]))
            .collect();
        let post: Vec<f64> = results
            .iter()
            .filter_map(|r| Some(r.practice.get(st)?[1]))
            .collect();
        let ((a, asd), (b, bsd)) = (mean_sd(&pre), mean_sd(&post));
        let th = thesis.filter(|t| !t.practice_blocks.is_empty()).map(|t| {
            let n = t.practice_blocks.len() as f64;
            (
                t.practice_blocks.iter().map(|b| b.pre_percent).sum::<f64>() / n,
                t.practice_blocks
                    .iter()
                    .map(|b| b.post_percent)
                    .sum::<f64>()
                    / n,
            )
        });
        let _ = writeln!(
            md,
            "Practice rounds of {} (thesis Table 3.1): success before feedback {a:.1} ± {asd:.1} %, \
             after it {b:.1} ± {bsd:.1} % (mean ± sd over {} seed sets){}.\n",
            label(sets, st),
            pre.len(),
            th.map_or_else(String::new, |(p, q)| format!(
                "; thesis {p:.1} % and {q:.1} %"
            ))
        );
    }
}

/// Every pair of learned policies: the per-seed-set difference in success
/// (mean, bootstrap interval over seed sets) and McNemar's exact test on
/// the discordant goals pooled over seed sets.
fn paired_across_sets(
    md: &mut String,
    sets: &SeedSets,
    out: &Path,
    ev: &str,
    stages: &[String],
    results: &[SetResult],
) -> Result<(), Error> {
    let learned: Vec<&String> = stages
        .iter()
        .filter(|s| !s.starts_with("reference:"))
        .collect();
    if learned.len() < 2 {
        return Ok(());
    }
    // Each seed set's reports of this evaluate stage, by stage.
    let mut reports: Vec<BTreeMap<&str, EvalReport>> = Vec::with_capacity(results.len());
    for r in results {
        let mut m = BTreeMap::new();
        for st in &learned {
            if let Some(e) = entry(r, ev, st) {
                m.insert(
                    st.as_str(),
                    read_eval(&seed_set_dir(out, r.set).join(&e.report))?,
                );
            }
        }
        reports.push(m);
    }
    let _ = writeln!(
        md,
        "Paired, A against B on the same goals of each seed set: the mean over seed sets of A's \
         success minus B's, its 95 % bootstrap interval (seed sets resampled), how many seed \
         sets A won, tied and lost, and McNemar's exact test on the goals where exactly one of \
         the two succeeded, pooled over seed sets.\n\n\
         | A | B | A - B mean (points of %) | 95 % interval | seed sets A won / tied / lost | A only | B only | McNemar p |\n\
         |---|---|---:|---:|---:|---:|---:|---:|"
    );
    for i in 0..learned.len() {
        for j in i + 1..learned.len() {
            let (a, b) = (learned[i].as_str(), learned[j].as_str());
            let mut diffs = Vec::new();
            let (mut a_only, mut b_only) = (0u64, 0u64);
            for m in &reports {
                let (Some(ra), Some(rb)) = (m.get(a), m.get(b)) else {
                    continue;
                };
                if let Some(c) = super::report::paired_counts(ra, rb) {
                    a_only += c[1];
                    b_only += c[2];
                }
                diffs.push(ra.summary.success_percent - rb.summary.success_percent);
            }
            let (mean, _) = mean_sd(&diffs);
            let ci = bootstrap_mean_interval(&diffs, BOOTSTRAP_SEED).map_or_else(
                || "-".to_owned(),
                |(lo, hi)| format!("{lo:+.1} to {hi:+.1}"),
            );
            let won = diffs.iter().filter(|d| **d > 0.0).count();
            let tied = diffs.iter().filter(|d| **d == 0.0).count();
            let _ = writeln!(
                md,
                "| {} | {} | {mean:+.1} | {ci} | {won} / {tied} / {} | {a_only} | {b_only} | {} |",
                label(sets, a),
                label(sets, b),
                diffs.len() - won - tied,
                crate::stats::format_p(mcnemar_exact(a_only, b_only))
            );
        }
    }
    let _ = writeln!(md);
    Ok(())
}

/// Racetrack: completion and speed of each policy, mean and spread of the
/// seed sets' means, beside the thesis's speed; then (`with_weights`, the
/// first evaluate stage's table) each `dwl` practice stage's final source
/// weights across the seed sets.
fn track_table(
    md: &mut String,
    sets: &SeedSets,
    ev: &str,
    runs: usize,
    stages: &[String],
    results: &[SetResult],
    with_weights: bool,
) {
    let thesis = thesis_of(sets);
    let generated = sets.study.generated_tracks_of(ev) > 0;
    let _ = writeln!(
        md,
        "## `{ev}`: {runs} test runs per seed set, {} seed sets\n\n\
         Each seed set's mean over its test runs, then the mean and standard deviation of \
         those means across seed sets.\n\n\
         | policy | finished mean (%) | sd | completion mean (%) | sd | speed mean (m/s) | sd | \
         thesis speed (m/s) | points mean |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|",
        results.len()
    );
    for st in stages {
        let vals = |m: ClaimMetric| values_of(results, ev, st, m);
        let s = vals(ClaimMetric::Success);
        if s.is_empty() {
            continue;
        }
        let (sm, ssd) = mean_sd(&s);
        let (cm, csd) = mean_sd(&vals(ClaimMetric::Completion));
        let (vm, vsd) = mean_sd(&vals(ClaimMetric::Speed));
        let (nm, _) = mean_sd(&vals(ClaimMetric::Points));
        // The thesis measured its own track only.
        let th = thesis
            .filter(|_| !generated)
            .and_then(|t| t.speed_mps.get(st))
            .map_or_else(String::new, |[m, sd]| format!("{m:.2} ± {sd:.2}"));
        let _ = writeln!(
            md,
            "| {} | {sm:.1} | {ssd:.1} | {cm:.1} | {csd:.1} | {vm:.3} | {vsd:.3} | {th} | {nm:.0} |",
            label(sets, st)
        );
    }
    let _ = writeln!(md);
    let stages_with_weights: Vec<&String> = results
        .first()
        .filter(|_| with_weights)
        .map(|r| r.weights.keys().collect())
        .unwrap_or_default();
    for stage in stages_with_weights {
        let sources: Vec<String> = results
            .iter()
            .flat_map(|r| {
                r.weights
                    .get(stage)
                    .into_iter()
                    .flat_map(|w| w.keys().cloned())
            })
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        let _ = writeln!(
            md,
            "Normalized source weights `w / sum w` after the last practice run of `{stage}` \
             (thesis Fig. 7.3: they come to favour FeedbackC):\n\n\
             | source | weight mean | sd | seed sets where it has the largest weight |\n\
             |---|---:|---:|---:|"
        );
        for src in &sources {
            let v: Vec<f64> = results
                .iter()
                .filter_map(|r| r.weights.get(stage)?.get(src).copied())
                .collect();
            let (m, sd) = mean_sd(&v);
            let top = results
                .iter()
                .filter(|r| {
                    r.weights.get(stage).is_some_and(|w| {
                        w.iter()
                            .max_by(|a, b| a.1.total_cmp(b.1))
                            .is_some_and(|(n, _)| n == src)
                    })
                })
                .count();
            let _ = writeln!(
                md,
                "| {src} | {m:.3} | {sd:.3} | {top} of {} |",
                results.len()
            );
        }
        let _ = writeln!(md);
    }
}

/// The published findings, each checked by the per-seed-set paired
/// difference and its bootstrap interval.
fn findings(md: &mut String, sets: &SeedSets, results: &[SetResult]) {
    if sets.claims.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Which thesis findings are reproduced\n\n\
         Each finding is checked by the difference between its two policies in every seed set \
         (better minus worse: success in points of %, errors in their units, dataset points), \
         with a 95 % bootstrap interval over seed sets. Reproduced: the interval lies wholly on \
         the thesis's side of 0. Contradicted: wholly on the other side. Not separated: it \
         holds 0.\n\n\
         | finding | seed sets | difference mean | 95 % interval | verdict |\n\
         |---|---:|---:|---:|---|"
    );
    for c in &sets.claims {
        let diffs = claim_differences(c, results);
        let (mean, _) = mean_sd(&diffs);
        // Oriented so that positive means "as the thesis found".
        let sign = match c.metric {
            ClaimMetric::Success
            | ClaimMetric::PracticeSuccess
            | ClaimMetric::Completion
            | ClaimMetric::Speed
            | ClaimMetric::FinalWeight => 1.0,
            _ => -1.0,
        };
        let (ci, verdict) = match bootstrap_mean_interval(&diffs, BOOTSTRAP_SEED) {
            Some((lo, hi)) => {
                let (olo, ohi) = if sign > 0.0 { (lo, hi) } else { (-hi, -lo) };
                let v = if olo > 0.0 {
                    "reproduced"
                } else if ohi < 0.0 {
                    "contradicted"
                } else {
                    "not separated"
                };
                (format!("{lo:+.3} to {hi:+.3}"), v)
            }
            None => ("-".to_owned(), "too few seed sets"),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {mean:+.3} | {ci} | **{verdict}** |",
            c.text,
            diffs.len()
        );
    }
    let _ = writeln!(md);
}

/// Per seed set, the claim's better minus worse; a seed set without both
/// figures, or where one is not a number (no start every policy
/// intercepted), has none.
fn claim_differences(c: &Claim, results: &[SetResult]) -> Vec<f64> {
    results
        .iter()
        .filter_map(|r| {
            if c.metric == ClaimMetric::PracticeSuccess {
                let side = |n: &str| -> Option<f64> {
                    let (stage, which) = n.rsplit_once(':')?;
                    let v = r.practice.get(stage)?;
                    Some(if which == "post" { v[1] } else { v[0] })
                };
                return Some(side(&c.better)? - side(&c.worse)?);
            }
            if c.metric == ClaimMetric::FinalWeight {
                let side = |n: &str| -> Option<f64> {
                    let (stage, source) = n.split_once(':')?;
                    r.weights.get(stage)?.get(source).copied()
                };
                return Some(side(&c.better)? - side(&c.worse)?);
            }
            let ev = match &c.evaluate {
                Some(e) => e.clone(),
                // Points do not depend on the test set: any evaluate stage.
                None => r.finals.keys().next()?.clone(),
            };
            if c.metric == ClaimMetric::CommonInterceptionTime {
                let t = r.common_times.get(&ev)?;
                let d = t.get(&c.better)? - t.get(&c.worse)?;
                return d.is_finite().then_some(d);
            }
            let b = entry(r, &ev, &c.better)?;
            let w = entry(r, &ev, &c.worse)?;
            Some(metric_of(b, c.metric) - metric_of(w, c.metric))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_seed_sets() {
        let shards: Vec<Shard> = ["1/3", "2/3", "3/3"]
            .iter()
            .map(|s| s.parse().expect("shard"))
            .collect();
        for k in 0..10 {
            assert_eq!(shards.iter().filter(|s| s.holds(k)).count(), 1, "{k}");
        }
        for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
