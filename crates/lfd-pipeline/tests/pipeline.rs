//! Pipeline runs on a tiny pipeline file (seconds): every stage kind, skip
//! on unchanged inputs, recompute on a changed parameter or a damaged
//! output, the report and its plots, and file:line errors for bad files.

use std::path::{Path, PathBuf};

use lfd_pipeline::pipeline::{NoProgress, Pipeline, RunSummary, run_pipeline};

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("lfd-pipeline-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tiny_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml"))
        .expect("tiny pipeline")
}

fn run(dir: &Path, text: &str) -> RunSummary {
    let file = dir.join("tiny.toml");
    std::fs::write(&file, text).expect("write pipeline");
    let p = Pipeline::read(&file).expect("valid pipeline");
    run_pipeline(&p, Some(&dir.join("out")), &NoProgress).expect("pipeline runs")
}

fn ran(s: &RunSummary, stage: &str) -> u64 {
    s.ran_by_stage.get(stage).copied().unwrap_or(u64::MAX)
}

#[test]
fn skips_what_is_unchanged_and_recomputes_what_changed() {
    let tmp = TempDir::new("cache");
    let text = tiny_text();
    let first = run(&tmp.0, &text);
    assert!(first.steps_run > 20, "{first:?}");
    for stage in [
        "demos", "steps", "base", "fb", "more", "test", "wide", "report",
    ] {
        assert!(ran(&first, stage) > 0, "{stage} ran nothing the first time");
    }
    let report = first.report.clone().expect("a report");
    let report_bytes = std::fs::read(&report).expect("report");

    // Unchanged: nothing runs, and the outputs are the same files.
    let second = run(&tmp.0, &text);
    assert_eq!(second.steps_run, 0, "{:?}", second.ran_by_stage);
    assert_eq!(second.steps_skipped, first.steps_run + first.steps_skipped);
    assert_eq!(std::fs::read(&report).expect("report"), report_bytes);
    assert_eq!(second.bundles, first.bundles);

    // A test-set parameter: only evaluation and report run again.
    let more_goals = text.replace("goals = 2\n", "goals = 3\n");
    assert_ne!(more_goals, text);
    let third = run(&tmp.0, &more_goals);
    for stage in ["demos", "steps", "base", "fb", "more"] {
        assert_eq!(
            ran(&third, stage),
            0,
            "{stage} ran again: {:?}",
            third.ran_by_stage
        );
    }
    assert!(ran(&third, "test") > 0 && ran(&third, "report") == 1);

    // One more practice run: only that run's six steps (and what reads
    // the new final policy) are computed; the first two runs are kept.
    let more_runs = more_goals.replace("runs = 2\n", "runs = 3\n");
    let fourth = run(&tmp.0, &more_runs);
    assert_eq!(ran(&fourth, "base"), 0);
    assert_eq!(ran(&fourth, "more"), 0);
    let fb = ran(&fourth, "fb");
    assert!((3..=6).contains(&fb), "fb ran {fb} steps");
    assert_eq!(fourth.outputs["fb"].runs.len(), 3);

    // A damaged output is remade, and only it.
    let log = tmp.0.join("out/demos/demo-001.mcap");
    std::fs::write(&log, b"not a log").expect("damage");
    let fifth = run(&tmp.0, &more_runs);
    assert_eq!(ran(&fifth, "demos"), 1);
    // Same bytes as before, so nothing downstream changes.
    assert_eq!(fifth.steps_run, 1, "{:?}", fifth.ran_by_stage);
    assert_ne!(std::fs::read(&log).expect("log"), b"not a log");
}

#[test]
fn the_report_renders_with_its_plots() {
    let tmp = TempDir::new("report");
    let s = run(&tmp.0, &tiny_text());
    let report = s.report.expect("report");
    let md = std::fs::read_to_string(&report).expect("report text");
    assert!(
        md.contains("| policy |") && md.contains("thesis success"),
        "{md}"
    );
    assert!(md.contains("| Feedback | 2 |"), "{md}");
    assert!(md.contains("| Base | 0 | 2 | 0 |"), "{md}");
    assert!(md.contains(" 10 % |") && md.contains(" 20 % |"));
    let dir = report.parent().expect("report dir");
    let mut svgs = 0;
    for line in md.lines() {
        if let Some(file) = line.strip_prefix("![").and_then(|l| l.split("](").nth(1)) {
            let file = file.trim_end_matches(')');
            let svg = std::fs::read_to_string(dir.join(file)).expect("plot exists");
            assert!(
                svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
                "{file}"
            );
            assert_eq!(svg.matches("<svg").count(), 1);
            svgs += 1;
        }
    }
    // Seven curves (three over practice runs, three over dataset points,
    // the dataset size), five path plots (three policies, two references).
    assert_eq!(svgs, 12, "{md}");
    // Both evaluate stages have a table; the references are rows of the
    // first only; each table compares every pair of learned policies.
    assert!(
        md.contains("## Final policies on the 2 test goals of seed 9 (`test`)"),
        "{md}"
    );
    assert!(
        md.contains("## Final policies on the 4 test goals of seed 10 (`wide`)"),
        "{md}"
    );
    assert_eq!(
        md.matches(
            "| Reference: drive straight 1.7 m and stop (ignores the goal) | - | - | - | - |"
        )
        .count(),
        1,
        "{md}"
    );
    assert_eq!(
        md.matches("| Reference: drive to the goal position, ignore its heading |")
            .count(),
        1
    );
    assert_eq!(md.matches("McNemar p |").count(), 2, "{md}");
    assert_eq!(md.matches("\n| Base | Feedback | ").count(), 2, "{md}");
    assert!(dir.join("paths-reference-straight-and-stop.svg").exists());
    let paths = std::fs::read_to_string(dir.join("paths-fb.svg")).expect("paths");
    // Path segments coloured by support class, goal markers, the start.
    assert!(paths.matches("<line").count() > 50);
    assert!(paths.contains("#000000") || paths.contains("#1f3c88") || paths.contains("#7fb3ff"));
    assert!(paths.contains("<rect") && paths.contains("<circle"));
}

#[test]
fn runs_are_deterministic() {
    let a = TempDir::new("det-a");
    let b = TempDir::new("det-b");
    let text = tiny_text();
    let sa = run(&a.0, &text);
    let sb = run(&b.0, &text);
    for ((name, pa), (_, pb)) in sa.bundles.iter().zip(&sb.bundles) {
        assert_eq!(
            std::fs::read(pa).expect("bundle"),
            std::fs::read(pb).expect("bundle"),
            "bundle of {name} differs between runs"
        );
    }
    let ra = std::fs::read(sa.report.expect("report")).expect("read");
    let rb = std::fs::read(sb.report.expect("report")).expect("read");
    assert_eq!(ra, rb);
}

fn parse_err(text: &str) -> String {
    match Pipeline::parse(Path::new("p.toml"), text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_pipeline_files_name_the_file_and_line() {
    let base = tiny_text();
    let e = parse_err(&base.replace("inputs = [\"demos\"]", "inputs = [\"demoz\"]"));
    assert!(e.starts_with("p.toml:") && e.contains("demoz"), "{e}");
    let line: usize = e["p.toml:".len()..]
        .split(':')
        .next()
        .and_then(|n| n.parse().ok())
        .expect("a line");
    assert!(
        base.lines()
            .nth(line - 1)
            .is_some_and(|l| l.contains("\"steps\"")),
        "{e}"
    );

    let e = parse_err(&base.replace("seed = 1\n", "seed = 1\nsede = 2\n"));
    assert!(e.starts_with("p.toml:") && e.contains("sede"), "{e}");
    let e = parse_err(&base.replace("version = 1", "version = 7"));
    assert!(e.contains("version 7"), "{e}");
    let e = parse_err(&base.replace(
        "inputs = [\"base\", \"fb\", \"more\"]",
        "inputs = [\"steps\"]",
    ));
    assert!(e.contains("cannot read `steps`"), "{e}");
    let e = parse_err(&base.replace("name = \"more\"", "name = \"fb\""));
    assert!(e.contains("defined twice"), "{e}");
    // An evaluation never draws the goals practice runs learn from.
    let e = parse_err(&base.replace("references = true", "goal_set = \"practice\""));
    assert!(
        e.starts_with("p.toml:") && e.contains("never the goals practice"),
        "{e}"
    );
    let e = parse_err(&base.replace("references = true", "goal_set = \"training\""));
    assert!(e.contains("goal_set") || e.contains("training"), "{e}");
    // A shipped operator set that does not exist is named.
    let e = parse_err(&format!("operators = \"no-such-set\"\n{base}"));
    assert!(e.contains("no-such-set"), "{e}");
    // Generated tracks are the racetrack's.
    let e = parse_err(&base.replace("references = true", "generated_tracks = 2"));
    assert!(
        e.starts_with("p.toml:") && e.contains("generated tracks are for the racetrack"),
        "{e}"
    );
    // A stage's own track is the racetrack worlds'.
    let e = parse_err(&base.replace(
        "references = true",
        "track = \"../tracks/thesis-racetrack-right.toml\"",
    ));
    assert!(
        e.starts_with("p.toml:") && e.contains("`track` is for the racetrack worlds"),
        "{e}"
    );
    // A Table 7.2 variant names a stage and `equal` or `source:NAME`.
    let e = parse_err(&base.replace(
        "inputs = [\"base\", \"fb\", \"more\"]",
        "inputs = [\"fb:sideways\"]",
    ));
    assert!(e.contains("fb:sideways"), "{e}");
    // `track-runs` is the racetrack world's.
    let e = parse_err(&base.replace(
        "goals = [[2.0, 0.5, 0.4], [1.5, -1.0, -0.5]]",
        "goals = \"track-runs\"\nstarts = 2",
    ));
    assert!(e.contains("track-runs") && e.contains("racetrack"), "{e}");
}

/// A demonstration stage fits a policy only after the runs something uses
/// (a learning-curve snapshot, the last run, a run another stage starts
/// from); the other runs still apply, so the dataset sizes are known.
#[test]
fn demonstration_runs_fit_only_the_policies_that_are_used() {
    let tmp = TempDir::new("demo-fits");
    let text = tiny_text()
        .replace(
            "improvement = \"demonstration\"\nruns = 1\n",
            "improvement = \"demonstration\"\nruns = 4\nsnapshot_every = 3\n",
        )
        .replace(
            "[[stage]]\nname = \"test\"",
            "[[stage]]\nname = \"hybrid\"\nkind = \"practice\"\ninputs = [\"base\"]\n\
             improvement = \"feedback\"\nstart_from = \"more\"\nstart_run = 1\nruns = 2\n\
             practice_seed = 7\nfirst_episode = 300\n\n[[stage]]\nname = \"test\"",
        );
    assert!(text.contains("runs = 4") && text.contains("name = \"hybrid\""));
    let s = run(&tmp.0, &text);
    let more = tmp.0.join("out/more");
    for (run, fitted) in [(1, true), (2, false), (3, true), (4, true)] {
        let dir = more.join(format!("run-{run:03}"));
        assert!(dir.join("train.parquet").exists(), "run {run} applies");
        assert_eq!(dir.join("policy.lfdb").exists(), fitted, "run {run}");
        assert_eq!(dir.join("fit.json").exists(), fitted, "run {run}");
    }
    let runs = &s.outputs["more"].runs;
    assert_eq!(runs[1].bundle, "", "no policy is kept after run 2");
    assert!(runs[1].points > runs[0].points && runs[2].points > runs[1].points);
    assert_eq!(runs[3].bundle, "more/run-004/policy.lfdb");
    // The snapshot after run 3 and the final policy are kept; the hybrid
    // started from run 1's policy.
    let snaps: Vec<usize> = s.outputs["more"].snapshots.iter().map(|x| x.run).collect();
    assert_eq!(snaps, vec![0, 3, 4]);
    assert_eq!(
        s.outputs["hybrid"].runs[0].bundle,
        "more/run-001/policy.lfdb"
    );
}
