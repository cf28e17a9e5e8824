//! The DWL racetrack study in miniature (issue 14, item 3): demonstrations
//! on the simplified track, a `dwl` policy, practice rounds that update the
//! source weights after every run and keep them through the refits, the
//! Table 7.2 variants and an evaluation on generated tracks, through the
//! same pipeline code as `pipelines/racetrack-dwl.toml`.

use std::path::Path;

use lfd_pipeline::pipeline::{NoProgress, Pipeline, run_pipeline};
use lfd_testkit::ScratchDir;

fn text(track: &Path) -> String {
    format!(
        r#"version = 1
name = "racetrack-mini"
out_dir = "out"
threads = 2

[world]
profile = "track-sim"
noise_level = 1.0
task = "racetrack-ranges"
track = "{}"

[[stage]]
name = "demos"
kind = "demonstrate"
goals = "track-runs"
starts = 2
seed = 5

[[stage]]
name = "steps"
kind = "convert"
inputs = ["demos"]

[[stage]]
name = "base"
kind = "train"
inputs = ["steps"]
policy = "dwl"

[[stage]]
name = "dwl"
kind = "practice"
inputs = ["base"]
improvement = "feedback"
runs = 4
practice_seed = 6
first_episode = 100
snapshot_every = 2

[[stage]]
name = "test"
kind = "evaluate"
inputs = ["dwl", "dwl:equal", "dwl:source:demo", "dwl:source:nothing"]
test_seed = 7
goals = 2
first_episode = 1000
curves = false

[[stage]]
name = "generated"
kind = "evaluate"
inputs = ["dwl"]
test_seed = 8
goals = 3
generated_tracks = 2
first_episode = 2000
curves = false

[[stage]]
name = "report"
kind = "report"
inputs = ["test", "generated"]
"#,
        track.display()
    )
}

#[test]
fn practice_updates_and_keeps_the_weights_and_the_variants_and_generated_tracks_are_evaluated() {
    let tmp = ScratchDir::new("racetrack-mini");
    let dir = tmp.root().to_path_buf();
    let track =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tracks/simplified-racetrack.toml");
    let file = tmp.path("mini.toml");
    std::fs::write(&file, text(&track)).expect("write");
    let p = Pipeline::read(&file).expect("valid pipeline");
    let s = run_pipeline(&p, None, &NoProgress).expect("runs");

    // Every practice run updated the weights from its own log, and the
    // weights after run k are those of run k's update (a refit kept them).
    let runs = &s.outputs["dwl"].runs;
    assert_eq!(runs.len(), 4);
    let weights_of = |path: &Path| -> Vec<(String, f64)> {
        let b = lfd_pipeline::export::read_bundle(path).expect("bundle");
        let lfd_policy::Selector::Dwl(d) = b.policy.selector() else {
            panic!("{} is not dwl", path.display())
        };
        b.policy
            .sub_policies()
            .iter()
            .map(|s| s.name().to_owned())
            .zip(d.log_weights.iter().copied())
            .collect()
    };
    let mut refits = 0;
    for r in runs {
        let w = r.weights.as_ref().expect("a dwl run records its weights");
        assert_eq!(w.sources[0], "demo");
        assert_eq!(w.log_weights.len(), w.sources.len());
        assert!((0.0..=1.0).contains(&w.completion), "{w:?}");
        assert!(w.mean_speed_mps > 0.0, "{w:?}");
        let run_dir = dir.join("out").join(format!("dwl/run-{:03}", r.run));
        let bundle =
            lfd_pipeline::export::read_bundle(&dir.join("out").join(&r.bundle)).expect("bundle");
        assert_eq!(
            bundle.info.dwl_history.len(),
            r.run,
            "one update per run so far"
        );
        // A refit after feedback keeps what the run's update learned: each
        // source of the updated bundle has the same log weight after it; a
        // new source starts at 0 (weight 1).
        let refit = run_dir.join("policy.lfdb");
        if refit.exists() {
            refits += 1;
            let updated = weights_of(&run_dir.join("weights.lfdb"));
            for (name, l) in weights_of(&refit) {
                let want = updated
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map_or(0.0, |x| x.1);
                assert_eq!(l, want, "run {}: source {name}", r.run);
            }
        }
    }
    assert!(refits > 0, "no practice run got feedback");
    // The variants: equal weights and the demo source alone were
    // evaluated; a source with no data has no row.
    let test: Vec<&str> = s.outputs["test"]
        .evals
        .iter()
        .filter(|e| e.final_policy)
        .map(|e| e.stage.as_str())
        .collect();
    assert_eq!(test, ["dwl", "dwl:equal", "dwl:source:demo"]);
    for e in &s.outputs["test"].evals {
        assert!(e.summary.mean_completion_percent.is_some(), "{e:?}");
    }
    // Generated tracks: 3 runs shared over 2 tracks.
    let g = &s.outputs["generated"].evals[0];
    assert_eq!(g.summary.episodes, 3);
    let report = std::fs::read_to_string(s.report.as_ref().expect("report")).expect("report");
    assert!(report.contains("## Generalisation: the final policies on 2 generated tracks"));
    assert!(report.contains("Source weights over the practice of `dwl`"));
    assert!(report.contains("curve-source-weights.svg"));
}
