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
        export(&train, &fit_path, &out, Some("ball-sim"), None).expect("export");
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

fn shipped(name: &str) -> String {
    std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../pipelines/{name}")),
    )
    .expect("shipped pipeline")
}

/// The shipped study, short: 12 demonstrations, 4 practice rounds kept
/// every 2, 10 test starts.
fn short_study() -> String {
    shipped("ball-interception.toml")
        .replace("starts = 100", "starts = 12")
        .replace("runs = 120", "runs = 4")
        .replace("snapshot_every = 20", "snapshot_every = 2")
        .replace("goals = 100", "goals = 10")
}

/// The Binary Critiquing study's pipeline end to end on a short run: the
/// teacher's demonstrations from ball starts, a `bc` policy, practice
/// rounds the critic answers with critiques only (apply raises scales, adds
/// no point) and re-executes, the test starts with the teacher beside the
/// learner, and a report with Tables 3.1 and 3.2 beside the thesis's.
#[test]
fn the_ball_study_runs_end_to_end_with_tables_3_1_and_3_2() {
    use lfd_pipeline::pipeline::{NoProgress, Pipeline, run_pipeline};
    let dir = scratch("study");
    let file = dir.join("ball-interception.toml");
    std::fs::write(&file, short_study()).expect("write");
    let p = Pipeline::read(&file).expect("valid");
    let s = run_pipeline(&p, Some(&dir.join("out")), &NoProgress).expect("runs");
    let out = |n: &str| s.outputs.get(n).expect("stage output");
    assert_eq!(out("demonstrations").logs.len(), 12);
    let base = out("baseline");
    assert_eq!(base.policy, lfd_policy::PolicyKind::Bc);
    let practice = out("critique");
    assert_eq!(practice.runs.len(), 4);
    // Critiques add no point; every round was re-executed (or kept its own
    // outcome when nothing was flagged).
    assert_eq!(practice.points, base.points);
    for r in &practice.runs {
        let (o, again) = (
            r.outcome.as_ref().expect("executed"),
            r.rerun.as_ref().expect("re-executed"),
        );
        if r.items == 0 {
            assert_eq!(o, again, "nothing flagged: the same run");
        }
    }
    assert!(!practice.annotations.is_empty(), "{:?}", practice.runs);
    for a in &practice.annotations {
        let text = std::fs::read_to_string(a).expect("annotation");
        assert!(text.contains("critique = true"), "{text}");
        assert!(!text.contains("operator"), "critique only: {text}");
    }
    // The practice starts are not the test starts, nor the demonstrations'.
    let test = out("test");
    let teacher = test
        .evals
        .iter()
        .find(|e| e.stage == "reference:ball-teacher")
        .expect("the teacher is evaluated");
    assert_eq!(teacher.summary.episodes, 10);
    let report = |e: &lfd_pipeline::pipeline::EvalEntry| {
        lfd_pipeline::eval::read_eval(&dir.join("out").join(&e.report)).expect("eval")
    };
    let test_goals: Vec<_> = report(teacher).episodes.iter().map(|e| e.goal).collect();
    for r in &practice.runs {
        assert!(
            !test_goals.contains(&r.goal),
            "practice start {} is a test start",
            r.run
        );
    }
    // Learning curve: the initial policy and every kept one.
    let runs: Vec<usize> = test
        .evals
        .iter()
        .filter(|e| e.stage == "critique")
        .map(|e| e.run)
        .collect();
    assert_eq!(runs, [0, 2, 4]);
    let text = std::fs::read_to_string(s.report.as_ref().expect("report")).expect("report text");
    for want in [
        "thesis Table 3.2",
        "| Learner initial |",
        "| Learner final (BC) |",
        "| Teacher |",
        "| 56 % |",
        "| 2.87 |",
        "thesis Table 3.1",
        "| 1-2 |",
        "| all 4 |",
        "60.8 %",
        "curve-success.svg",
    ] {
        assert!(text.contains(want), "missing {want}:\n{text}");
    }
    assert!(!text.contains("heading error below pi/2"), "{text}");
}

#[test]
fn the_ball_world_demonstrates_from_ball_starts_only() {
    use lfd_pipeline::pipeline::Pipeline;
    let base = shipped("ball-interception.toml");
    let err = |text: &str| match Pipeline::parse(std::path::Path::new("b.toml"), text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    };
    let e = err(&base.replace("goals = \"ball-starts\"", "goals = \"baseline\""));
    assert!(
        e.starts_with("b.toml:") && e.contains("goals = \"ball-starts\""),
        "{e}"
    );
    let e = err(&base.replace("starts = 100\n", ""));
    assert!(e.contains("starts = N"), "{e}");
    let e = err(&base.replace("starts = 100", "starts = 0"));
    assert!(e.contains("at least one start"), "{e}");
    let positioning = shipped("positioning.toml");
    let e = err(&positioning.replace("goals = \"baseline\"", "goals = \"ball-starts\""));
    assert!(e.contains("ball-interception world's"), "{e}");
}

#[test]
fn the_multi_seed_ball_study_checks_the_thesiss_findings() {
    use lfd_pipeline::pipeline::{NoProgress, Pipeline, run_pipeline};
    let dir = scratch("seeds");
    std::fs::write(dir.join("ball-interception.toml"), short_study()).expect("write");
    let seeds = shipped("ball-interception-seeds.toml").replace("count = 10", "count = 2");
    let file = dir.join("ball-interception-seeds.toml");
    std::fs::write(&file, seeds).expect("write");
    let p = Pipeline::read(&file).expect("valid");
    let s = run_pipeline(&p, Some(&dir.join("out")), &NoProgress).expect("runs");
    let text = std::fs::read_to_string(s.report.as_ref().expect("report")).expect("text");
    assert!(text.contains("thesis Table 3.2"), "{text}");
    assert!(
        text.contains("Practice rounds of Learner final (BC) (thesis Table 3.1)"),
        "{text}"
    );
    for finding in [
        "Critiquing improves interception success",
        "The critiqued learner intercepts more often than its teacher",
        "Practice rounds succeed more often after their feedback",
        "Critiquing makes interceptions faster",
    ] {
        let row = text
            .lines()
            .find(|l| l.starts_with(&format!("| {finding}")))
            .unwrap_or_else(|| panic!("no row for {finding}:\n{text}"));
        assert!(
            [
                "reproduced",
                "contradicted",
                "not separated",
                "too few seed sets"
            ]
            .iter()
            .any(|v| row.contains(&format!("**{v}**"))),
            "{row}"
        );
    }
}
