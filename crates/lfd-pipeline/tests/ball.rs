//! Ball-interception logs of the world convert to dataset rows the way the
//! runtime saw them: the ball from the sensor's frames on `/can/rx` (the
//! reading heard before each status cycle closed), the previous step's
//! state for the observed changes, and actions as changes of the recorded
//! commands (zero before the first). A demonstration's rows carry the
//! teacher's observation and its changes of speed; an execution's rows the
//! runtime's own `z`.

use std::path::PathBuf;

use lfd_dataset::{ConvertOptions, convert, read_steps};
use lfd_world::ball::{BallStart, BallTeacher, TeacherPredictor};
use lfd_world::{EpisodeSpec, PositioningWorld};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lfd-pipeline-ball-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

#[test]
fn ball_logs_convert_to_the_observations_and_speed_changes_the_robot_had() {
    let dir = scratch("convert");
    let w = PositioningWorld::ball_interception().expect("world");
    let start = BallStart::draw(41, 0).expect("start");
    let demo = w
        .run_demonstration(
            &EpisodeSpec::ball_demonstration(0, start, 5, "ball-teacher"),
            &mut BallTeacher::default(),
        )
        .expect("demonstration");
    let file = lfd_runtime::BundleFile {
        bytes: Vec::new(),
        name: "ball-teacher.reference".into(),
        sha256: String::new(),
    };
    let start1 = BallStart::draw(41, 1).expect("start");
    let exec = w
        .run_execution_with(
            &EpisodeSpec::ball_execution(1, start1, 5),
            TeacherPredictor,
            None,
            &file,
        )
        .expect("execution");
    for (name, episode) in [("demo", &demo), ("exec", &exec)] {
        let log = dir.join(format!("{name}.mcap"));
        std::fs::write(&log, &episode.log.as_ref().expect("a log").bytes).expect("write");
        let out = dir.join(format!("{name}.parquet"));
        convert(&ConvertOptions::new(vec![log], "ball-interception", &out)).expect("converts");
        let (manifest, rows) = read_steps(&out).expect("rows");
        assert_eq!(manifest.task.name, "ball-interception");
        assert!(
            rows.len() >= episode.steps.len().min(5),
            "{name}: {} rows",
            rows.len()
        );
        // The converter's grid is the world's: row k is step k.
        let mut previous = [0.0, 0.0];
        let mut compared = 0;
        // An execution's last step is the runtime's stop.
        let steps = match name {
            "exec" => &episode.steps[..episode.steps.len() - 1],
            _ => &episode.steps[..],
        };
        for (row, step) in rows.iter().zip(steps) {
            for (a, b) in row.z.iter().zip(&step.z) {
                assert!(
                    (a - b).abs() < 1e-9,
                    "{name} step {}: z {:?} vs {:?}",
                    step.step_index,
                    row.z,
                    step.z
                );
            }
            let a = row.a.as_ref().expect("an action");
            let change = [step.a[0] - previous[0], step.a[1] - previous[1]];
            assert!(
                (a[0] - change[0]).abs() < 1e-9 && (a[1] - change[1]).abs() < 1e-9,
                "{name} step {}: a {a:?}, the command's change {change:?}",
                step.step_index
            );
            previous = step.a;
            compared += 1;
        }
        eprintln!("{name}: {compared} of {} rows compared", rows.len());
        assert!(compared >= 10, "{name}: {compared} rows compared");
    }
}

/// The Binary Critiquing loop on the ball task, every stage the robot's:
/// the teacher's demonstrations convert, a `bc` policy is fitted and
/// exported for the ball world's robot, its execution converts, the critic
/// answers with critiques, and apply raises the critique scales of exactly
/// the points that predicted critiqued steps; the re-fitted bundle runs.
#[test]
fn the_bc_loop_closes_on_the_ball_task() {
    use lfd_pipeline::apply::{ApplyOptions, OperatorChoice, apply};
    use lfd_pipeline::export::{export, read_bundle};
    use lfd_pipeline::fit::{FitOptions, fit};
    use lfd_policy::PolicyKind;
    use lfd_world::teachers::critic::{BallCritic, BallCriticConfig};
    let dir = scratch("bc-loop");
    let w = PositioningWorld::ball_interception().expect("world");
    let mut logs = Vec::new();
    for i in 0..12u32 {
        let start = BallStart::draw(43, u64::from(i)).expect("start");
        let demo = w
            .run_demonstration(
                &EpisodeSpec::ball_demonstration(i, start, 5, "ball-teacher"),
                &mut BallTeacher::default(),
            )
            .expect("demonstration");
        let log = dir.join(format!("demo-{i}.mcap"));
        std::fs::write(&log, &demo.log.expect("log").bytes).expect("write");
        logs.push(log);
    }
    let demos = dir.join("demos.parquet");
    convert(&ConvertOptions::new(logs, "ball-interception", &demos)).expect("converts");
    let bundle = |name: &str, datasets: &[PathBuf], annotations: &[PathBuf]| -> PathBuf {
        let train = dir.join(format!("{name}.train.parquet"));
        apply(&ApplyOptions {
            datasets: datasets.to_vec(),
            annotations: annotations.to_vec(),
            task: None,
            operators: OperatorChoice::TaskDefault,
            policy: Some(PolicyKind::Bc),
            kappa: None,
            out: train.clone(),
        })
        .expect("apply");
        let fit_path = dir.join(format!("{name}.fit.json"));
        fit(&train, &fit_path, &FitOptions::default()).expect("fit");
        let out = dir.join(format!("{name}.lfdb"));
        export(&train, &fit_path, &out, Some("ball-sim")).expect("export");
        out
    };
    let b0 = bundle("bc0", std::slice::from_ref(&demos), &[]);
    let p0 = read_bundle(&b0).expect("bundle");
    assert_eq!(p0.policy.kind(), PolicyKind::Bc);
    let bytes = std::fs::read(&b0).expect("bundle");
    let file = lfd_runtime::BundleFile {
        sha256: lfd_dataset::sha256_file(&b0).expect("hash").0,
        name: "bc0.lfdb".into(),
        bytes,
    };
    // An execution the critic answers.
    let critic = BallCritic::new(BallCriticConfig::default(), 3);
    let (run, annotation) = (100..120u32)
        .find_map(|i| {
            let start = BallStart::draw(44, u64::from(i)).expect("start");
            let spec = EpisodeSpec::ball_execution(i, start, 5);
            let run = w.run_execution(&spec, &p0.policy, &file).expect("runs");
            let a = critic.review(&run).expect("reviews")?;
            Some((run, a))
        })
        .expect("the critic answers one of 20 executions");
    let log = dir.join("exec.mcap");
    std::fs::write(&log, &run.log.as_ref().expect("log").bytes).expect("write");
    let exec = dir.join("exec.parquet");
    convert(&ConvertOptions::new(vec![log], "ball-interception", &exec)).expect("converts");
    let ann = dir.join("exec.review.toml");
    std::fs::write(&ann, annotation.to_toml()).expect("annotation");
    let b1 = bundle("bc1", &[demos, exec], std::slice::from_ref(&ann));
    let p1 = read_bundle(&b1).expect("bundle");
    let scales = |b: &lfd_policy::PolicyBundle| -> Vec<(u64, f64)> {
        let d = b.policy.sub_policies()[0].dataset();
        d.metas().iter().map(|m| (m.id, m.critique_scale)).collect()
    };
    let (before, after) = (scales(&p0), scales(&p1));
    assert_eq!(before.len(), after.len(), "a critique adds no points");
    let raised = before.iter().zip(&after).filter(|(b, a)| a.1 > b.1).count();
    assert!(raised > 0, "the critique raised some scales");
    assert!(
        before
            .iter()
            .zip(&after)
            .all(|(b, a)| a.1 >= b.1 && a.0 == b.0),
        "no scale fell, no point moved"
    );
    eprintln!(
        "bc loop: {} points, {} critiqued items raised {raised} scales",
        before.len(),
        annotation.items.len()
    );
    // The re-fitted bundle runs the same start.
    let bytes = std::fs::read(&b1).expect("bundle");
    let file1 = lfd_runtime::BundleFile {
        sha256: lfd_dataset::sha256_file(&b1).expect("hash").0,
        name: "bc1.lfdb".into(),
        bytes,
    };
    let start = run.ball.expect("a ball run");
    let rerun = w
        .run_execution(
            &EpisodeSpec::ball_execution(run.episode_id, start, 5),
            &p1.policy,
            &file1,
        )
        .expect("runs");
    assert!(!rerun.steps.is_empty());
}
