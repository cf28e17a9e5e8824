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
