//! The ball-interception world's executions: the hand-written teacher
//! drives through the runtime's loop on the plant bus, the ball sensor's
//! frames reach the control core and the log, the world stops a run whose
//! ball or robot leaves the field, and the task's metrics score the run
//! against the ball the sensor reported.

use lfd_control::EndReason;
use lfd_log::{Direction, LogReader, LogRecord};
use lfd_task::ball::summary::success_percent;
use lfd_world::ball::{BallStart, TeacherPredictor};
use lfd_world::{EpisodeEnd, EpisodeSpec, PositioningWorld};

fn no_bundle() -> lfd_runtime::BundleFile {
    lfd_runtime::BundleFile {
        bytes: Vec::new(),
        name: "ball-teacher.reference".into(),
        sha256: String::new(),
    }
}

#[test]
fn the_teacher_runs_through_the_runtime_and_is_scored_on_the_ball_it_saw() {
    let w = PositioningWorld::ball_interception().expect("world");
    assert!(w.intercepts_balls());
    let mut metrics = Vec::new();
    let mut ends = std::collections::BTreeMap::<String, usize>::new();
    let mut disagree = 0;
    for i in 0..40u32 {
        let start = BallStart::draw(20261225, u64::from(i)).expect("start");
        let spec = EpisodeSpec::ball_execution(i, start, 5).without_log();
        let run = w
            .run_execution_with(&spec, TeacherPredictor, None, &no_bundle())
            .expect("runs");
        // The core ends on the interception it sees (odometry and the
        // sensor's latest reading); the score is the task's metrics on the
        // true poses at the runtime's steps, the ball replayed from the
        // first step. They may differ only on a near miss.
        let core_saw = run.end == EpisodeEnd::Execution(EndReason::GoalReached);
        if core_saw != run.metrics.success {
            disagree += 1;
            let d = run.metrics.get("min_ball_distance_m").unwrap_or(f64::NAN);
            assert!(d < 0.03, "start {i}: {:?}, closest {d} m", run.end);
        }
        assert!(
            run.duration_s() <= 10.0 + 1.0 / 30.0 + 1e-6,
            "{} s, {:?}",
            run.duration_s(),
            run.end
        );
        let first = run.steps.first().expect("a step");
        assert!((first.time_s - 1.0 / 30.0).abs() < 1e-6, "{}", first.time_s);
        // The plant starts at the robot's start pose in the world.
        assert!((first.true_pose.x_m - start.robot_world.x_m).abs() < 0.1);
        *ends.entry(run.end.as_text()).or_default() += 1;
        metrics.push(run.metrics);
    }
    let success = success_percent(&metrics).expect("runs");
    eprintln!(
        "ball teacher through the runtime: {success:.1} % of 40 starts intercepted; ends {ends:?}; core and truth disagree on {disagree}"
    );
    assert!(
        disagree <= 4,
        "{disagree} of 40 near misses judged differently"
    );
    // Misses end by the world's stop (ball or robot off the field) or the
    // time limit, never by a safety stop.
    for end in ends.keys() {
        assert!(
            ["goal_reached", "stop_request", "max_duration"]
                .iter()
                .any(|e| end.contains(e)),
            "{ends:?}"
        );
    }
}

#[test]
fn an_execution_log_carries_the_ball_sensor_and_is_deterministic() {
    let w = PositioningWorld::ball_interception().expect("world");
    let start = BallStart::draw(3, 1).expect("start");
    let spec = EpisodeSpec::ball_execution(1, start, 5);
    let a = w
        .run_execution_with(&spec, TeacherPredictor, None, &no_bundle())
        .expect("runs");
    let b = w
        .run_execution_with(&spec, TeacherPredictor, None, &no_bundle())
        .expect("runs");
    let log = a.log.as_ref().expect("a log");
    assert_eq!(
        log.bytes,
        b.log.as_ref().expect("a log").bytes,
        "same bytes"
    );
    let reader = LogReader::from_reader(
        std::io::Cursor::new(log.bytes.clone()),
        std::path::Path::new("ball"),
    );
    let mut ball_frames = 0;
    let mut metadata = None;
    for rec in reader {
        match rec.expect("record") {
            LogRecord::Can {
                dir: Direction::Rx,
                frame,
                ..
            } if frame.id == lfd_rmp::sensor::BALL_SENSOR_ID => ball_frames += 1,
            LogRecord::Metadata { name, map } if name == "lfd" => metadata = Some(map),
            _ => {}
        }
    }
    assert!(
        ball_frames > 10,
        "{ball_frames} ball sensor frames on /can/rx"
    );
    let meta = metadata.expect("lfd metadata");
    assert_eq!(meta.get("sim.world").map(String::as_str), Some("ball"));
    assert_eq!(meta.get("sim.ball"), Some(&start.to_text()));
}

#[test]
fn ball_specs_and_worlds_must_match() {
    let ball = PositioningWorld::ball_interception().expect("world");
    let positioning = PositioningWorld::positioning().expect("world");
    let start = BallStart::draw(3, 2).expect("start");
    let spec = EpisodeSpec::ball_execution(2, start, 5).without_log();
    let e = positioning
        .run_execution_with(&spec, TeacherPredictor, None, &no_bundle())
        .expect_err("a ball in the positioning world");
    assert!(e.to_string().contains("ball"), "{e}");
    let goal = spec.goal;
    let plain = EpisodeSpec::execution(2, goal, 5).without_log();
    let e = ball
        .run_execution_with(&plain, TeacherPredictor, None, &no_bundle())
        .expect_err("no ball in the ball world");
    assert!(e.to_string().contains("ball start"), "{e}");
}

/// A policy fitted on the teacher's own steps (z and its changes of speed)
/// runs as a bundle through the runtime's loop, its changes integrated into
/// commands; its log, which carries the ball sensor's frames and the field
/// origin, replays through the control core bit for bit.
#[test]
fn a_fitted_ball_policy_runs_and_its_log_replays_bit_for_bit() {
    use lfd_policy::{Dataset, PointMeta, SourceKind};
    let w = PositioningWorld::ball_interception().expect("world");
    let task = lfd_task::BallInterception::new();
    let mut data = Dataset::new(6, 2).expect("dataset");
    let mut id = 0u64;
    for i in 0..12u32 {
        let start = BallStart::draw(11, u64::from(i)).expect("start");
        let spec = EpisodeSpec::ball_execution(i, start, 5).without_log();
        let run = w
            .run_execution_with(&spec, TeacherPredictor, None, &no_bundle())
            .expect("runs");
        for s in run.steps.iter().filter(|s| s.z.len() == 6) {
            id += 1;
            data.push(
                PointMeta::new(id, SourceKind::Demonstration, "ball-teacher"),
                &s.z,
                &s.a_requested,
            )
            .expect("a point");
        }
    }
    let policy = lfd_testkit::bundles::lwr_policy(&task, "lwr", data);
    let bundle = lfd_testkit::bundles::bundle_file(&policy, "ball-sim");
    let start = BallStart::draw(11, 100).expect("start");
    let spec = EpisodeSpec::ball_execution(100, start, 5);
    let run = w.run_execution(&spec, &policy, &bundle).expect("runs");
    assert!(run.steps.len() > 3, "{:?}", run.end);
    // Commands are the integrated changes: the speeds move by at most one
    // step's change of the task's action spec.
    let per_step = lfd_task::BallInterception::dv_max_per_step_mps();
    let driven: Vec<_> = run
        .steps
        .iter()
        .filter(|s| s.prediction.is_some())
        .collect();
    for pair in driven.windows(2) {
        assert!(
            (pair[1].a[0] - pair[0].a[0]).abs() <= per_step + 0.01,
            "{pair:?}"
        );
    }
    let log = run.log.as_ref().expect("log");
    let r = lfd_runtime::replay_reader(&log.bytes[..], std::path::Path::new("ball.mcap"))
        .expect("replays");
    assert!(r.is_exact(), "{r:?}");
}

/// The teacher demonstrates: it drives by 0x413 commands, each its last one
/// plus its changes of speed, while the recorder logs what it hears (the
/// ball sensor's frames included); the world ends the demonstration on the
/// interception or off the field; the same spec gives the same log bytes.
#[test]
fn the_teacher_demonstrates_through_the_recorder_and_the_world_ends_it() {
    use lfd_world::DemonstrationEnd;
    use lfd_world::ball::BallTeacher;
    let w = PositioningWorld::ball_interception().expect("world");
    let mut ends = std::collections::BTreeMap::<String, usize>::new();
    let mut disagree = 0;
    for i in 0..20u32 {
        let start = BallStart::draw(20261225, u64::from(i)).expect("start");
        let spec = EpisodeSpec::ball_demonstration(i, start, 5, "ball-teacher").without_log();
        let demo = w
            .run_demonstration(&spec, &mut BallTeacher::default())
            .expect("runs");
        let first = demo.steps.first().expect("a step");
        // The first step waits for the ball sensor's first reading.
        assert_eq!(first.z.len(), 6);
        assert!(first.z[0] > 0.0);
        // Commands move by at most one step's change.
        for pair in demo.steps.windows(2) {
            assert!(
                (pair[1].a[0] - pair[0].a[0]).abs() <= 0.1 + 0.01,
                "{pair:?}"
            );
        }
        let world_saw = demo.end
            == EpisodeEnd::Demonstration(DemonstrationEnd::TaskEnded {
                outcome: "intercepted".into(),
            });
        if world_saw != demo.metrics.success {
            disagree += 1;
        }
        *ends.entry(demo.end.as_text()).or_default() += 1;
    }
    eprintln!(
        "ball teacher demonstrations: ends {ends:?}; the world's view and the score disagree on {disagree}"
    );
    assert!(disagree <= 2, "{disagree}");
    assert!(ends.contains_key("left_field"), "{ends:?}");

    let start = BallStart::draw(20261225, 1).expect("start");
    let spec = EpisodeSpec::ball_demonstration(1, start, 5, "ball-teacher");
    let a = w
        .run_demonstration(&spec, &mut BallTeacher::default())
        .expect("runs");
    let b = w
        .run_demonstration(&spec, &mut BallTeacher::default())
        .expect("runs");
    let (la, lb) = (a.log.expect("log"), b.log.expect("log"));
    assert_eq!(la.bytes, lb.bytes);
    assert!(la.teleop_commands > 3);
    let sensed = LogReader::from_reader(std::io::Cursor::new(la.bytes), std::path::Path::new("d"))
        .filter_map(Result::ok)
        .filter(|r| {
            matches!(r, LogRecord::Can { dir: Direction::Rx, frame, .. }
                if frame.id == lfd_rmp::sensor::BALL_SENSOR_ID)
        })
        .count();
    assert!(sensed > 3, "{sensed}");
}

/// The critic answers from the drawn paths only: critiques of the flagged
/// segments, within the run's steps, in a file that parses back; the same
/// execution always gets the same answer; an interception draws loops only.
/// The teacher's runs have no policy behind their steps, which a critique
/// could not reach, so the critic leaves them alone; drawn as if a policy
/// had predicted every step but the last (the stop), they are critiqued.
#[test]
fn the_critic_critiques_flagged_segments_of_ball_runs() {
    use lfd_feedback::{AnnotationFile, Feedback, Segment};
    use lfd_task::ball::ball_from_observation;
    use lfd_world::teachers::critic::{BallCritic, BallCriticConfig};
    use lfd_world::teachers::review::{ReviewView, VisibleOutcome, drawn_path};
    let w = PositioningWorld::ball_interception().expect("world");
    let critic = BallCritic::new(BallCriticConfig::default(), 9);
    let mut answered = 0;
    for i in 0..20u32 {
        let start = BallStart::draw(77, u64::from(i)).expect("start");
        let spec = EpisodeSpec::ball_execution(i, start, 5);
        let run = w
            .run_execution_with(&spec, TeacherPredictor, None, &no_bundle())
            .expect("runs");
        assert_eq!(
            critic.review(&run).expect("reviews"),
            None,
            "no policy step"
        );
        let mut path = drawn_path(&run);
        let n = path.len();
        for p in &mut path[..n - 1] {
            p.support = Some(lfd_policy::SupportClass::Black);
        }
        let ball: Vec<[f64; 2]> = path
            .iter()
            .zip(&run.steps)
            .map(|(p, s)| ball_from_observation([p.x_m, p.y_m, p.theta_rad], &s.z).expect("z"))
            .collect();
        let view = ReviewView {
            log_sha256: run.log.as_ref().expect("log").sha256.clone(),
            episode_id: u64::from(run.episode_id),
            task: run.task.clone(),
            goal: run.goal,
            path,
            outcome: VisibleOutcome {
                position_error_m: run.position_error_m(),
                heading_error_rad: 0.0,
                success: run.success(),
                duration_s: run.duration_s(),
                at_rest: false,
            },
        };
        let a = critic.review_drawn(&view, &ball).expect("reviews");
        assert_eq!(
            a,
            critic.review_drawn(&view, &ball).expect("reviews"),
            "deterministic"
        );
        let Some(a) = a else { continue };
        answered += 1;
        // Within the predicted steps: never the final stop.
        let steps = run.steps.first().map(|s| s.step_index).unwrap_or(0)
            ..=run.steps[run.steps.len() - 2].step_index;
        for item in &a.items {
            assert_eq!(item.feedback, Feedback::Critique);
            let Segment::Steps { first, last } = item.segment else {
                panic!("step segments: {:?}", item.segment);
            };
            assert!(steps.contains(&first) && steps.contains(&last) && first <= last);
            if run.success() {
                assert_eq!(
                    item.note.as_deref(),
                    Some("looped without gaining on the ball")
                );
            }
        }
        let log = run.log.as_ref().expect("log");
        assert_eq!(a.execution.log_sha256, log.sha256);
        let back = AnnotationFile::parse("critic.toml", &a.to_toml()).expect("parses");
        assert_eq!(back.annotation(), &a);
    }
    eprintln!("critic: answered {answered} of 20 teacher runs");
    assert!(answered > 0);
}

/// Why the study's success rates are low (a property of the set-up, not of
/// any policy): with the thesis's decay of gamma = 0.99 per step and the
/// project's 30 Hz step, a ball rolls 1 / (1 - gamma) = 100 steps of its
/// initial speed, 3.3 s worth, so from the thesis's start distribution
/// (position U(0, 5) m, velocity components U(-2.5, 0) m/s) few balls come
/// to rest on the 5 m field; the rest roll off it, most within 2 s.
/// Measured here on starts of a stream no study uses.
#[test]
fn few_balls_come_to_rest_on_the_field_at_the_30_hz_step() {
    let n = 4000u64;
    let stays = (0..n)
        .filter(|&i| {
            let mut b = BallStart::draw(0x0062_616c_6c00, i).expect("start").ball;
            // 0.99^2000 < 2e-9: the ball has stopped.
            for _ in 0..2000 {
                if !b.in_bounds() {
                    return false;
                }
                b = b.step();
            }
            b.in_bounds()
        })
        .count();
    let percent = 100.0 * stays as f64 / n as f64;
    eprintln!("balls at rest on the field: {percent:.1} % of {n} starts");
    // The closed form: per axis the roll is R = 100 |v| / 30 ~ U(0, 8.33) m
    // and the ball stays if x0 >= R, x0 ~ U(0, 5): P = E[x0] / 8.33 = 0.3;
    // both axes, 0.09. (At a 100 Hz step it would be 0.56, at 10 Hz 0.01.)
    assert!((6.0..12.0).contains(&percent), "{percent}");
}
