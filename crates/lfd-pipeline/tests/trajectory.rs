//! The trajectory-following study's pipeline (thesis 5.2) on a short run:
//! the shipped `pipelines/trajectory.toml` with 3 feedback rounds, one more
//! demonstration and 2 test runs. Every stage works in the trajectory world
//! (demonstration along the sinusoid, advised executions through `apply`,
//! evaluations with the study's figures) and the report has the teacher's
//! row, Table 5.2's times and the paths drawn over the sinusoid. File
//! errors name the trajectory world's rules.

use std::path::Path;

use lfd_pipeline::pipeline::{NoProgress, Pipeline, StageOutput, run_pipeline};
use lfd_testkit::ScratchDir;

fn shipped() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines/trajectory.toml"),
    )
    .expect("shipped pipeline")
}

fn short() -> String {
    shipped()
        .replace("runs = 12", "runs = 3")
        .replace("snapshot_every = 4", "snapshot_every = 3")
        .replace("runs = 2", "runs = 1")
        .replace("goals = 50", "goals = 2")
        .replace("goals = 5\n", "goals = 2\n")
}

fn stage<'a>(s: &'a lfd_pipeline::pipeline::RunSummary, name: &str) -> &'a StageOutput {
    s.outputs.get(name).expect("stage output")
}

#[test]
fn the_trajectory_study_runs_end_to_end_with_the_studys_figures() {
    let dir = ScratchDir::new("pipeline-trajectory");
    let file = dir.path("trajectory.toml");
    std::fs::write(&file, short()).expect("write");
    let p = Pipeline::read(&file).expect("valid");
    let s = run_pipeline(&p, Some(&dir.path("out")), &NoProgress).expect("runs");

    // The advisor reviewed every execution with Table 5.1's operators, and
    // its advice reached the policy through apply.
    let fb = stage(&s, "feedback");
    assert_eq!(fb.runs.len(), 3);
    assert!(!fb.annotations.is_empty(), "{:?}", fb.runs);
    for a in &fb.annotations {
        let text = std::fs::read_to_string(a).expect("annotation");
        assert!(text.contains("trajectory-table-5-1"), "{text}");
        assert!(text.contains("task = \"trajectory-following\""), "{text}");
    }
    assert!(fb.points > stage(&s, "baseline").points);
    let md = stage(&s, "more-demonstration");
    assert_eq!(md.runs.len(), 1);
    assert!(md.points > stage(&s, "baseline").points);

    // Evaluations carry precision and point turns; the report shows them
    // beside the teacher's demonstration and the thesis's times.
    for e in &stage(&s, "test").evals {
        assert!(
            e.summary.mean_precision_m2.is_some_and(f64::is_finite),
            "{e:?}"
        );
        assert!(e.summary.mean_point_turns.is_some(), "{e:?}");
    }
    let report = s.report.as_ref().expect("report");
    let text = std::fs::read_to_string(report).expect("report text");
    for want in [
        "| Teacher Demo |",
        "| Baseline |",
        "| Feedback |",
        "| More Demonstration |",
        "| 10.89 |",
        "| 7.62 |",
        "precision (m^2)",
        "point turns",
        "curve-precision.svg",
    ] {
        assert!(text.contains(want), "missing {want}:\n{text}");
    }
    // The positioning study's success wording is not printed here.
    assert!(!text.contains("heading error below pi/2"), "{text}");
    let svg = std::fs::read_to_string(report.with_file_name("paths-feedback.svg")).expect("svg");
    assert!(
        svg.contains("<polyline") && svg.contains("target path"),
        "{svg}"
    );
    let parsed = is_one_svg(&svg);
    assert!(parsed, "the path plot is well-formed");
}

/// One whole SVG document (its single root opened and closed).
fn is_one_svg(svg: &str) -> bool {
    svg.starts_with("<svg")
        && svg.trim_end().ends_with("</svg>")
        && svg.matches("<svg").count() == 1
}

#[test]
fn the_trajectory_world_refuses_goal_demonstrations_and_positioning_references() {
    let base = shipped();
    let err = |text: &str| match Pipeline::parse(Path::new("t.toml"), text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    };
    let e = err(&base.replace("goals = \"sinusoid\"", "goals = \"baseline\""));
    assert!(
        e.starts_with("t.toml:") && e.contains("goals = \"sinusoid\""),
        "{e}"
    );
    let e = err(&base.replacen("references = false", "references = true", 1));
    assert!(e.contains("references = true"), "{e}");
    // And the positioning world refuses the sinusoid.
    let positioning = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines/positioning.toml"),
    )
    .expect("positioning");
    let e = err(&positioning.replace("goals = \"baseline\"", "goals = \"sinusoid\""));
    assert!(e.contains("trajectory-following world's"), "{e}");
}

#[test]
fn the_multi_seed_study_checks_the_thesiss_trajectory_findings() {
    let dir = ScratchDir::new("pipeline-trajectory-seeds");
    std::fs::write(dir.path("trajectory.toml"), short()).expect("write");
    let seeds = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines/trajectory-seeds.toml"),
    )
    .expect("shipped seeds file")
    .replace("count = 10", "count = 2");
    let file = dir.path("trajectory-seeds.toml");
    std::fs::write(&file, seeds).expect("write");
    let p = Pipeline::read(&file).expect("valid");
    let s = run_pipeline(&p, Some(&dir.path("out")), &NoProgress).expect("runs");
    let text = std::fs::read_to_string(s.report.as_ref().expect("report")).expect("text");
    assert!(text.contains("execution time mean (s)"), "{text}");
    assert!(text.contains("## End reached per seed set"), "{text}");
    // Every finding of the file has a row with a verdict: two seed sets
    // are enough for an interval (of two values).
    for finding in [
        "Feedback executes faster than Baseline",
        "Feedback follows the sinusoid more precisely than More Demonstration",
        "Feedback makes fewer point turns than More Demonstration",
    ] {
        let row = text
            .lines()
            .find(|l| l.starts_with(&format!("| {finding}")))
            .unwrap_or_else(|| panic!("no row for {finding}:\n{text}"));
        assert!(
            ["reproduced", "contradicted", "not separated"]
                .iter()
                .any(|v| row.contains(&format!("**{v}**"))),
            "{row}"
        );
        assert!(!row.contains("NaN"), "{row}");
    }
}
