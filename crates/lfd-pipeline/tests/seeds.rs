//! Multi-seed studies on a tiny study: seed sets differ and set 0 is the
//! study itself; three shards merged by `report_seed_sets` give the same
//! report, byte for byte, as an unsharded run; a report with a shard
//! missing names the missing seed sets; bad `[seed_sets]` tables are
//! refused with the file and line.

use std::path::{Path, PathBuf};

use lfd_pipeline::pipeline::{
    NoProgress, Pipeline, Shard, report_seed_sets, run_pipeline, run_seed_sets,
};
use lfd_testkit::ScratchDir;

/// The tiny test pipeline cut down further: one feedback run.
fn study_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml"))
        .expect("tiny pipeline")
        .replace("runs = 2\n", "runs = 1\n")
}

const CLAIMS: &str = r#"
[[seed_sets.claim]]
text = "fb beats base"
metric = "success"
better = "fb"
worse = "base"
evaluate = "wide"

[[seed_sets.claim]]
text = "fb has fewer points than more"
metric = "points"
better = "fb"
worse = "more"
"#;

fn write_files(dir: &Path) -> PathBuf {
    std::fs::write(dir.join("study.toml"), study_text()).expect("study");
    let seeds = dir.join("seeds.toml");
    std::fs::write(
        &seeds,
        format!(
            "version = 1\nname = \"tiny-seeds\"\nthreads = 2\n\n[seed_sets]\nstudy = \"study.toml\"\ncount = 3\ncurves = false\n{CLAIMS}"
        ),
    )
    .expect("seeds");
    seeds
}

#[test]
fn shards_merged_give_the_unsharded_report_byte_for_byte() {
    let tmp = ScratchDir::new("seeds-shards");
    let file = write_files(tmp.root());
    let p = Pipeline::read(&file).expect("valid seeds pipeline");
    let sets = p.seed_sets.as_ref().expect("seed sets");
    assert_eq!(sets.count, 3);
    // Set 0 is the study itself; set 1 has other seeds everywhere.
    assert_eq!(sets.study.seed_set(0).stages, sets.study.stages);
    assert_ne!(sets.study.seed_set(1).stages, sets.study.stages);

    let whole = tmp.root().join("whole");
    let s = run_pipeline(&p, Some(&whole), &NoProgress).expect("unsharded run");
    let report = s.report.expect("a report across seed sets");
    let text = std::fs::read_to_string(&report).expect("report");
    for want in [
        "the study `study.toml` run for 3 seed sets",
        "## `test`: 2 test goals per seed set, 3 seed sets",
        "## `wide`: 4 test goals per seed set, 3 seed sets",
        "| fb beats base | 3 |",
        "| fb has fewer points than more | 3 |",
        "## Success per seed set (`wide`, %)",
        "McNemar p |",
    ] {
        assert!(text.contains(want), "missing {want:?} in\n{text}");
    }
    // Each seed set has its own study report, and the sets differ.
    let r0 = std::fs::read_to_string(whole.join("seed-00/report/report.md")).expect("set 0");
    let r1 = std::fs::read_to_string(whole.join("seed-01/report/report.md")).expect("set 1");
    assert_ne!(r0, r1);
    // `curves = false`: the seed sets evaluate final policies only.
    let summary =
        std::fs::read_to_string(whole.join("seed-00/test/summary.json")).expect("summary");
    let v: serde_json::Value = serde_json::from_str(&summary).expect("json");
    let evals = v["evaluations"].as_array().expect("evaluations");
    assert!(!evals.is_empty());
    assert!(evals.iter().all(|e| e["final_policy"] == true), "{summary}");

    let sharded = tmp.root().join("sharded");
    // Shard 2 first: the order of shards does not matter.
    for i in [2, 1] {
        let shard: Shard = format!("{i}/3").parse().expect("shard");
        let s = run_seed_sets(&p, Some(&sharded), &NoProgress, Some(shard)).expect("shard");
        assert!(s.report.is_none(), "a shard writes no merged report");
    }
    // One shard short: the report names what is missing and writes nothing.
    let err = report_seed_sets(&p, Some(&sharded)).expect_err("a shard is missing");
    let msg = err.to_string();
    assert!(
        msg.contains("1 of 3 seed sets") && msg.contains("seed-02") && msg.contains("--shard"),
        "{msg}"
    );
    assert!(!sharded.join("report/report.md").exists());
    let shard: Shard = "3/3".parse().expect("shard");
    run_seed_sets(&p, Some(&sharded), &NoProgress, Some(shard)).expect("last shard");
    let merged = report_seed_sets(&p, Some(&sharded)).expect("merged report");
    assert_eq!(
        std::fs::read(&merged).expect("merged"),
        std::fs::read(&report).expect("unsharded"),
        "the merged report differs from the unsharded one"
    );
    assert_eq!(
        std::fs::read(sharded.join("report/seed-sets.json")).expect("merged data"),
        std::fs::read(whole.join("report/seed-sets.json")).expect("unsharded data"),
    );
}

#[test]
fn bad_seed_set_tables_are_refused_with_the_file() {
    let tmp = ScratchDir::new("seeds-bad");
    write_files(tmp.root());
    // The first two cases also name what is wrong.
    let cases = [
        ("count = 1", "2 to 1000"),
        ("study = \"missing.toml\"", "missing.toml"),
    ];
    let base = format!(
        "version = 1\nname = \"s\"\n\n[seed_sets]\nstudy = \"study.toml\"\ncount = 3\n{CLAIMS}"
    );
    let bad = [
        base.replace("count = 3", cases[0].0),
        base.replace("study = \"study.toml\"", cases[1].0),
        base.replace("worse = \"base\"", "worse = \"nonesuch\""),
        base.replace("evaluate = \"wide\"", "evaluate = \"fb\""),
        format!("{base}\n[world]\nprofile = \"rmp200\"\n"),
        base.replace("study = \"study.toml\"", "study = \"seeds.toml\""),
    ];
    for (i, text) in bad.iter().enumerate() {
        let f = tmp.root().join("seeds.toml");
        std::fs::write(&f, text).expect("write");
        let err = Pipeline::read(&f).expect_err(&format!("case {i} accepted"));
        let msg = err.to_string();
        assert!(
            msg.contains("seeds.toml") || msg.contains("missing.toml"),
            "case {i}: {msg}"
        );
        if i < 2 {
            assert!(msg.contains(cases[i].1), "case {i}: {msg}");
        }
    }
    // A shard of a plain study is refused.
    let study = Pipeline::read(&tmp.root().join("study.toml")).expect("study");
    let err = run_seed_sets(
        &study,
        Some(&tmp.root().join("o")),
        &NoProgress,
        Some(Shard { index: 1, count: 2 }),
    )
    .expect_err("not a multi-seed study");
    assert!(err.to_string().contains("no [seed_sets]"), "{err}");
}

/// Issue 12, item 5: in every seed set of the shipped multi-seed study (and
/// so in the main job, its set 0) no practice goal and no development goal
/// drawn with a practice or test seed is a test goal.
#[test]
fn practice_and_dev_goals_never_hit_a_test_goal_in_the_shipped_seed_sets() {
    use lfd_pipeline::pipeline::StageSpec;
    use lfd_world::{GoalBounds, GoalSetKind};
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines/positioning-seeds.toml");
    let p = Pipeline::read(&file).expect("shipped seeds pipeline");
    let sets = p.seed_sets.as_ref().expect("seed sets");
    assert!(sets.count >= 10);
    let b = GoalBounds::POSITIONING;
    for k in 0..sets.count {
        let study = sets.study.seed_set(k);
        let (mut practice, mut test, mut seeds) = (Vec::new(), Vec::new(), Vec::new());
        for s in &study.stages {
            match s {
                StageSpec::Practice {
                    practice_seed,
                    runs,
                    ..
                } => {
                    practice.extend(b.sample(GoalSetKind::Practice, *practice_seed, *runs));
                    seeds.push(*practice_seed);
                }
                StageSpec::Evaluate {
                    test_seed,
                    goals,
                    goal_set,
                    ..
                } => {
                    assert_eq!(*goal_set, GoalSetKind::Test);
                    test.extend(b.sample(GoalSetKind::Test, *test_seed, *goals));
                    seeds.push(*test_seed);
                }
                _ => {}
            }
        }
        assert!(!practice.is_empty() && test.len() >= 225, "set {k}");
        let dev: Vec<_> = seeds
            .iter()
            .flat_map(|s| b.sample(GoalSetKind::Dev, *s, 200))
            .collect();
        let near = |a: &lfd_log::Goal, t: &lfd_log::Goal| {
            (a.x_m - t.x_m).abs() < 1e-9 && (a.y_m - t.y_m).abs() < 1e-9
        };
        for g in practice.iter().chain(&dev) {
            assert!(
                !test.iter().any(|t| near(g, t)),
                "set {k}: {g:?} is a test goal"
            );
        }
    }
}
