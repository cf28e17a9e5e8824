//! `lfd apply` with takeovers: an execution's takeover steps (the
//! teacher's commands from the learner's own states) become demonstration
//! points only when asked (`ApplyExtras::takeover_as_demonstration`), with
//! the teacher `takeover`, their `z` and the teacher's `a`.

use std::path::{Path, PathBuf};

use lfd_dataset::synthetic::{KinematicRobot, LogRecorder};
use lfd_dataset::{ConvertOptions, convert};
use lfd_log::{EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, TeleopCommand};
use lfd_pipeline::apply::{
    ApplyExtras, ApplyOptions, OperatorChoice, TAKEOVER_TEACHER, apply, apply_with,
};
use lfd_pipeline::trainset::TrainingSet;
use lfd_rmp::RobotProfile;

const T0_NS: u64 = 1_700_000_000_000_000_000;
const MS: u64 = 1_000_000;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "lfd-pipeline-takeover-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn episode(event: EpisodeEventKind, kind: EpisodeKind) -> EpisodeEvent {
    EpisodeEvent {
        event,
        episode_id: 0,
        kind,
        task: "positioning".into(),
        goal: Some(Goal {
            x_m: 3.0,
            y_m: 0.0,
            theta_rad: 0.0,
        }),
        teacher: (kind == EpisodeKind::Demonstration).then(|| "kim".to_owned()),
        primitive: None,
        reason: None,
    }
}

/// A 3 s episode at 0.2 m/s; an execution has a takeover from 1.0 s to
/// 2.0 s at 0.4 m/s, a demonstration is driven by teleop throughout.
fn write_log(path: &Path, kind: EpisodeKind) {
    let profile = RobotProfile::rmp200();
    let mut rec =
        LogRecorder::create(path, &LogRecorder::metadata(profile.clone(), "test")).expect("log");
    let mut robot = KinematicRobot::new(profile);
    rec.episode(T0_NS, &episode(EpisodeEventKind::Start, kind))
        .expect("start");
    let mut next_step = T0_NS + 33 * MS;
    let mut step = 0u64;
    for c in 0..300u64 {
        let t = T0_NS + c * 10 * MS;
        let taken_over = (T0_NS + 1_000 * MS..T0_NS + 2_000 * MS).contains(&t);
        let v = if taken_over { 0.4 } else { 0.2 };
        if t >= next_step {
            if kind == EpisodeKind::Execution {
                let value = serde_json::json!({
                    "step": step, "trigger": "tick",
                    "mode": if taken_over { "takeover" } else { "drive" },
                    "a": [v, 0.0],
                });
                rec.policy_step(t + 1_000, &value).expect("step");
            }
            if kind == EpisodeKind::Demonstration || taken_over {
                let cmd = TeleopCommand {
                    velocity_mps: v,
                    turn_radps: 0.0,
                    velocity_counts: (v * 328.8) as i16,
                    turn_counts: 0,
                    source: "bus:0x413:can0".into(),
                };
                rec.teleop(t + 500, &cmd).expect("teleop");
            }
            step += 1;
            next_step += 33 * MS;
        }
        for f in robot.step(v, 0.0, 0.01) {
            rec.frame_rx(t, &f).expect("frame");
        }
    }
    rec.episode(T0_NS + 3_000 * MS, &episode(EpisodeEventKind::Stop, kind))
        .expect("stop");
    rec.finish().expect("finish");
}

fn dataset(dir: &Path, name: &str, kind: EpisodeKind) -> PathBuf {
    let log = dir.join(format!("{name}.mcap"));
    write_log(&log, kind);
    let out = dir.join(format!("{name}.parquet"));
    convert(&ConvertOptions::new(vec![log], "positioning", &out)).expect("converts");
    out
}

fn options(datasets: Vec<PathBuf>, out: PathBuf) -> ApplyOptions {
    ApplyOptions {
        datasets,
        annotations: Vec::new(),
        task: None,
        operators: OperatorChoice::TaskDefault,
        policy: None,
        kappa: None,
        out,
    }
}

#[test]
fn takeover_steps_become_demonstration_points_only_when_asked() {
    let dir = scratch("apply");
    let demo = dataset(&dir, "demo", EpisodeKind::Demonstration);
    let exec = dataset(&dir, "exec", EpisodeKind::Execution);
    let inputs = vec![demo, exec];

    let plain = apply(&options(inputs.clone(), dir.join("plain.parquet"))).expect("applies");
    assert_eq!(plain.takeover_points, 0);
    let with = apply_with(
        &options(inputs, dir.join("with.parquet")),
        ApplyExtras {
            takeover_as_demonstration: true,
        },
    )
    .expect("applies");
    // About one second at 30 Hz.
    assert!((28..=32).contains(&with.takeover_points), "{with:?}");
    assert_eq!(with.rows, plain.rows + with.takeover_points);
    assert_eq!(
        with.sources.get("demonstration"),
        Some(&(plain.sources["demonstration"] + with.takeover_points))
    );
    let set = TrainingSet::read(&dir.join("with.parquet")).expect("reads");
    let takeover: Vec<usize> = (0..set.dataset.len())
        .filter(|&i| set.dataset.meta(i).teacher == TAKEOVER_TEACHER)
        .collect();
    assert_eq!(takeover.len() as u64, with.takeover_points);
    for &i in &takeover {
        assert!((set.dataset.action(i)[0] - 0.4).abs() < 1e-9);
        // From the learner's own states: the execution's log, mid-motion.
        assert!(set.dataset.observation(i).iter().all(|v| v.is_finite()));
    }
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

/// The pipeline arm option: a train stage with `takeover_as_demonstration`
/// gives the same training set as `lfd apply --takeover-as-demonstration`
/// on the same logs; without it the takeover steps stay out.
#[test]
fn a_pipeline_train_stage_takes_takeovers_when_its_option_says_so() {
    use lfd_pipeline::pipeline::{NoProgress, Pipeline, run_pipeline};
    let dir = scratch("pipeline");
    write_log(&dir.join("demo.mcap"), EpisodeKind::Demonstration);
    write_log(&dir.join("exec.mcap"), EpisodeKind::Execution);
    let text = |on: bool| {
        format!(
            "version = 1\nname = \"takeover\"\n\n[[stage]]\nname = \"steps\"\nkind = \"convert\"\n\
             files = [\"demo.mcap\", \"exec.mcap\"]\n\n[[stage]]\nname = \"train\"\nkind = \"train\"\n\
             inputs = [\"steps\"]\ntakeover_as_demonstration = {on}\n"
        )
    };
    let mut rows = Vec::new();
    for on in [false, true] {
        let file = dir.join(format!("p-{on}.toml"));
        std::fs::write(&file, text(on)).expect("pipeline");
        let p = Pipeline::read(&file).expect("valid");
        let out = dir.join(format!("out-{on}"));
        run_pipeline(&p, Some(&out), &NoProgress).expect("runs");
        let set = TrainingSet::read(&out.join("train/train.parquet")).expect("training set");
        let takeover = (0..set.dataset.len())
            .filter(|&i| set.dataset.meta(i).teacher == TAKEOVER_TEACHER)
            .count();
        rows.push((set.dataset.len(), takeover));
    }
    assert_eq!(rows[0].1, 0, "{rows:?}");
    assert!((28..=32).contains(&rows[1].1), "{rows:?}");
    assert_eq!(rows[1].0, rows[0].0 + rows[1].1);
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
