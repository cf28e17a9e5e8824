//! The FPS racetrack study in miniature (issue 14, item 2): two primitives
//! demonstrated on their subsets of the thesis racetrack, phase 1 feedback
//! on each primitive's own policy (its points go to that primitive), the
//! scaffolded `fps` policy of the refined primitives, phase 2 feedback on
//! the full track, a More Demonstration arm whose full-track
//! demonstrations are a primitive of their own, and the report's Table 6.2
//! and 6.3 rows, through the same pipeline code as
//! `pipelines/racetrack-fps.toml`.

use std::path::Path;

use lfd_pipeline::pipeline::{NoProgress, Pipeline, run_pipeline};
use lfd_testkit::ScratchDir;

fn text(tracks: &Path) -> String {
    let t = |name: &str| tracks.join(name).display().to_string();
    format!(
        r#"version = 1
name = "fps-mini"
out_dir = "out"
threads = 2

[world]
profile = "camera-sim"
task = "racetrack-camera"
track = "{full}"

[[stage]]
name = "demo-right"
kind = "demonstrate"
goals = "track-runs"
starts = 2
seed = 1
track = "{right}"
primitive = "right"

[[stage]]
name = "demo-straight"
kind = "demonstrate"
goals = "track-runs"
starts = 2
seed = 2
first_episode = 10
track = "{straight}"
primitive = "straight"

[[stage]]
name = "steps-right"
kind = "convert"
inputs = ["demo-right"]

[[stage]]
name = "steps-straight"
kind = "convert"
inputs = ["demo-straight"]

[[stage]]
name = "base-right"
kind = "train"
inputs = ["steps-right"]

[[stage]]
name = "base-straight"
kind = "train"
inputs = ["steps-straight"]

[[stage]]
name = "fb-right"
kind = "practice"
inputs = ["base-right"]
improvement = "feedback"
runs = 2
practice_seed = 3
first_episode = 100
snapshot_every = 2
track = "{right}"
primitive = "right"

[[stage]]
name = "fb-straight"
kind = "practice"
inputs = ["base-straight"]
improvement = "feedback"
runs = 2
practice_seed = 4
first_episode = 200
snapshot_every = 2
track = "{straight}"
primitive = "straight"

[[stage]]
name = "scaffold"
kind = "train"
inputs = ["fb-right", "fb-straight"]
policy = "fps"

[[stage]]
name = "fps"
kind = "practice"
inputs = ["scaffold"]
improvement = "feedback"
runs = 2
practice_seed = 5
first_episode = 300
snapshot_every = 2

[[stage]]
name = "md-full"
kind = "practice"
inputs = ["scaffold"]
improvement = "demonstration"
runs = 1
practice_seed = 6
first_episode = 400
snapshot_every = 1
primitive = "full-track"

[[stage]]
name = "test-right"
kind = "evaluate"
inputs = ["base-right", "fb-right"]
test_seed = 7
goals = 2
first_episode = 1000
curves = false
track = "{right}"

[[stage]]
name = "test-full"
kind = "evaluate"
inputs = ["scaffold", "fps", "md-full"]
test_seed = 8
goals = 2
first_episode = 2000
curves = false

[[stage]]
name = "report"
kind = "report"
inputs = ["test-full", "test-right"]

[stage.thesis]
success_percent = {{ "fb-right" = 97.61, fps = 97.51 }}
"#,
        full = t("thesis-racetrack.toml"),
        right = t("thesis-racetrack-right.toml"),
        straight = t("thesis-racetrack-straight.toml"),
    )
}

#[test]
fn phase_1_refines_each_primitive_and_phase_2_scaffolds_them_on_the_full_track() {
    let tmp = ScratchDir::new("fps-mini");
    let dir = tmp.root().to_path_buf();
    let tracks = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tracks");
    let file = tmp.path("mini.toml");
    std::fs::write(&file, text(&tracks)).expect("write");
    let p = Pipeline::read(&file).expect("valid pipeline");
    let s = run_pipeline(&p, None, &NoProgress).expect("runs");
    let out = dir.join("out");
    let bundle = |stage: &str| {
        let b = s.outputs[stage].bundle.as_ref().expect("bundle");
        lfd_pipeline::export::read_bundle(b).expect("reads")
    };
    let names = |stage: &str| -> Vec<String> {
        bundle(stage)
            .policy
            .sub_policies()
            .iter()
            .map(|s| s.name().to_owned())
            .collect()
    };
    // Phase 1: a primitive's policy is its own, and its practice runs are
    // labelled with it and drive its subset.
    assert_eq!(
        bundle("fb-right").policy.kind(),
        lfd_policy::PolicyKind::Lwr
    );
    let runs = &s.outputs["fb-right"].runs;
    assert_eq!(runs.len(), 2);
    let steps = out.join("fb-right/run-001/exec.parquet");
    let (manifest, rows) = lfd_dataset::read_steps(&steps).expect("steps");
    assert!(rows.iter().all(|r| r.primitive.as_deref() == Some("right")));
    let track = manifest.inputs[0]
        .track
        .as_deref()
        .expect("the log's track");
    assert!(track.contains("thesis-racetrack-right"), "{track}");
    // Phase 2: the scaffolded policy selects among the refined primitives,
    // whose data includes phase 1's feedback (more points than their
    // demonstrations).
    let scaffold = bundle("scaffold");
    assert_eq!(scaffold.policy.kind(), lfd_policy::PolicyKind::Fps);
    let n = names("scaffold");
    assert_eq!(&n[..2], ["right", "straight"], "{n:?}");
    let demo_points: u64 = ["base-right", "base-straight"]
        .iter()
        .map(|st| s.outputs[*st].points)
        .sum();
    let fb_points: u64 = ["fb-right", "fb-straight"]
        .iter()
        .map(|st| s.outputs[*st].points)
        .sum();
    assert!(fb_points > demo_points, "{fb_points} vs {demo_points}");
    assert_eq!(s.outputs["scaffold"].points, fb_points);
    // More Demonstration: the full-track demonstrations are a primitive.
    assert!(names("md-full").contains(&"full-track".to_owned()));
    // The report reads against Tables 6.2 and 6.3, and draws the full
    // track's runs by the sub-policy that drove each step.
    let md = std::fs::read_to_string(s.report.as_ref().expect("report")).expect("report");
    assert!(md.contains("the full track (thesis Table 6.3"), "{md}");
    assert!(
        md.contains("`thesis-racetrack-right.toml` (thesis Table 6.2"),
        "{md}"
    );
    assert!(
        md.contains("| thesis (%) |") && md.contains("| 97.61 |"),
        "{md}"
    );
    let paths = std::fs::read_to_string(out.join("report/paths-fps.svg")).expect("paths");
    assert!(paths.contains("sub-policy right") && paths.contains("sub-policy straight"));
}
