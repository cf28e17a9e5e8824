//! The trajectory-following study's world (thesis 5.2): the go-to-subgoal
//! demonstration through the five subgoals, its log in the robot's format,
//! and an execution of a policy fitted on it, ended at the path's end, with
//! the study's figures; the teacher is its key presses.

mod support;

use std::path::Path;

use lfd_control::EndReason;
use lfd_feedback::{Feedback, Segment};
use lfd_log::{Direction, EpisodeEventKind, EpisodeKind, LogReader, LogRecord};
use lfd_rmp::{IncrementalTeleop, TeleopInput, TeleopScript, id};
use lfd_task::{RobotState, Task, TaskContext, TraceStep, Trajectory, TrajectoryFollowing};
use lfd_world::{
    DEMONSTRATION_GOALS, DemonstrationEnd, DemonstrationTeacherConfig, EpisodeEnd, EpisodeResult,
    EpisodeSpec, Error, PathFollower, PositioningWorld, ReviewView, STUDY_SUBGOAL_COUNT,
    SubgoalTeacher, TRAJECTORY_EXECUTION_MAX_DURATION_S, TrajectoryAdvisor,
    TrajectoryAdvisorConfig, derive_seed, parse_waypoints, study_subgoals,
};

const SEED: u64 = 20090502;

fn world() -> PositioningWorld {
    PositioningWorld::trajectory_following().expect("world")
}

fn demonstration(world: &PositioningWorld, episode_id: u32) -> (EpisodeResult, SubgoalTeacher) {
    let spec = EpisodeSpec::trajectory_demonstration(
        episode_id,
        Trajectory::study_sinusoid(),
        derive_seed(SEED, "plant", u64::from(episode_id)),
        "sim-subgoal",
    );
    let config = DemonstrationTeacherConfig {
        name: "sim-subgoal".into(),
        ..DemonstrationTeacherConfig::default()
    };
    let mut teacher = SubgoalTeacher::new(
        config,
        &world.config().profile,
        &study_subgoals(),
        derive_seed(SEED, "teacher", u64::from(episode_id)),
    )
    .expect("teacher");
    let res = world
        .run_demonstration(&spec, &mut teacher)
        .expect("demonstration runs");
    (res, teacher)
}

/// The trace of an episode's true poses with its measured speeds, as the
/// world scores it.
fn true_trace(e: &EpisodeResult) -> Vec<TraceStep> {
    e.steps
        .iter()
        .map(|s| TraceStep {
            time_s: s.time_s,
            world_from_robot: RobotState::from_pose(
                s.true_pose.x_m,
                s.true_pose.y_m,
                s.true_pose.theta_rad,
                0.0,
                0.0,
            )
            .world_from_robot,
            v_mps: s.v_mps,
            omega_radps: s.omega_radps,
        })
        .collect()
}

#[test]
fn a_demonstration_reaches_the_end_through_the_five_subgoals_with_point_turns() {
    let w = world();
    let (demo, teacher) = demonstration(&w, 0);
    assert_eq!(
        demo.end,
        EpisodeEnd::Demonstration(DemonstrationEnd::TeacherDone)
    );
    let subgoals = study_subgoals();
    assert_eq!(teacher.reached_s().len(), STUDY_SUBGOAL_COUNT);
    // The true path passes each subgoal, in order, within the teacher's
    // arrive radius plus its misjudgement of the mark.
    let mut from = 0;
    for (i, g) in subgoals.iter().enumerate() {
        let (k, d) = demo.steps[from..]
            .iter()
            .enumerate()
            .map(|(k, s)| {
                (
                    from + k,
                    (s.true_pose.x_m - g.x_m).hypot(s.true_pose.y_m - g.y_m),
                )
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("steps");
        assert!(d < 0.35, "subgoal {i} at {g:?}: closest {d:.3} m");
        from = k;
    }
    // It ends at the path's end.
    assert!(demo.success(), "{:?}", demo.metrics);
    assert!(demo.metrics.get("end_error_m").expect("end error") < 0.3);

    // Point turns: where the teacher sets off, at the start or a subgoal,
    // including the bends near the crest and the trough (after the first
    // and the fourth subgoal), where the legs bend by 1.3 rad.
    let trace = true_trace(&demo);
    let spans = TrajectoryFollowing::point_turn_spans(&trace);
    assert_eq!(demo.point_turns(), Some(spans.len()));
    let mut places = Vec::new();
    let mut turned_rad = Vec::new();
    for span in &spans {
        let s = &demo.steps[span.start];
        let start = std::iter::once((0.0, 0.0));
        let marks = start.chain(subgoals.iter().map(|g| (g.x_m, g.y_m)));
        let (place, d) = marks
            .enumerate()
            .map(|(i, (x, y))| (i, (s.true_pose.x_m - x).hypot(s.true_pose.y_m - y)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("marks");
        assert!(
            d < 0.5,
            "a point turn {d:.2} m from the start and every subgoal"
        );
        places.push(place);
        let e = &demo.steps[span.end - 1];
        turned_rad.push(lfd_task::angle_difference(
            e.true_pose.theta_rad,
            s.true_pose.theta_rad,
        ));
    }
    // Place 1 is the first subgoal, place 4 the fourth.
    assert!(places.contains(&1) && places.contains(&4), "{places:?}");
    for (place, turned) in places.iter().zip(&turned_rad) {
        if [1, 4].contains(place) {
            assert!(turned.abs() > 1.0, "{places:?} {turned_rad:?}");
        }
    }
    // It pauses: at rest between legs, not only at the end.
    let still_before_end = demo
        .steps
        .iter()
        .filter(|s| s.time_s < teacher.reached_s()[STUDY_SUBGOAL_COUNT - 1])
        .filter(|s| s.v_mps.abs() < 0.02 && s.omega_radps.abs() < 0.05)
        .count();
    assert!(still_before_end > STUDY_SUBGOAL_COUNT - 1);

    // The study's figures, from the same pure functions as the metrics.
    let ctx = TaskContext::trajectory(Trajectory::study_sinusoid());
    let precision = TrajectoryFollowing::precision_m2(&Trajectory::study_sinusoid(), &trace)
        .expect("precision");
    assert_eq!(demo.precision_m2(), precision);
    assert!(precision > 0.0 && precision < 0.1, "{precision}");
    assert_eq!(
        demo.execution_time_s(),
        TrajectoryFollowing::execution_time_s(&trace).expect("time")
    );
    assert_eq!(demo.context(), ctx);
    eprintln!(
        "demonstration: {} points at 30 Hz, {:.2} s, precision {:.4} m^2, {} point turns \
         (spans {:?} at marks {:?}, turning {:?} rad), subgoals reached at {:?} s, \
         {} key presses (thesis: 330 points, 10.89 s)",
        demo.steps.len(),
        demo.execution_time_s(),
        demo.precision_m2(),
        spans.len(),
        spans,
        places,
        turned_rad,
        teacher.reached_s(),
        teacher.keys().len()
    );

    // Deterministic: the same seeds drive the same demonstration.
    let (again, _) = demonstration(&w, 0);
    assert_eq!(again, demo);
}

/// The records of a log, by kind.
#[derive(Default)]
struct Readback {
    rx: Vec<(u64, lfd_rmp::CanFrame)>,
    tx: usize,
    status: usize,
    teleop: usize,
    episodes: Vec<(u64, lfd_log::EpisodeEvent)>,
    policy: usize,
    metadata: Vec<(String, std::collections::BTreeMap<String, String>)>,
}

fn read(bytes: &[u8]) -> Readback {
    let mut r = Readback::default();
    for rec in LogReader::from_reader(bytes, Path::new("sim.mcap")) {
        match rec.expect("record decodes") {
            LogRecord::Can {
                dir: Direction::Rx,
                time_ns,
                frame,
                ..
            } => r.rx.push((time_ns, frame)),
            LogRecord::Can { .. } => r.tx += 1,
            LogRecord::Status { .. } => r.status += 1,
            LogRecord::Teleop { .. } => r.teleop += 1,
            LogRecord::Episode { time_ns, ev } => r.episodes.push((time_ns, ev)),
            LogRecord::Json { channel, .. } if channel == lfd_log::execution::POLICY_STEP_TOPIC => {
                r.policy += 1
            }
            LogRecord::Json { .. } | LogRecord::Attachment { .. } => {}
            LogRecord::Metadata { name, map } => r.metadata.push((name, map)),
        }
    }
    r
}

fn lfd_metadata(r: &Readback) -> lfd_log::LogMetadata {
    let map = &r
        .metadata
        .iter()
        .find(|(n, _)| n == "lfd")
        .expect("lfd metadata")
        .1;
    lfd_log::LogMetadata::from_map(map, Path::new("sim.mcap")).expect("parses")
}

#[test]
fn the_demonstration_log_is_the_recorders_mcap_with_the_path_end_as_goal() {
    let w = world();
    let (demo, _) = demonstration(&w, 2);
    let log = demo.log.as_ref().expect("log");
    let r = read(&log.bytes);
    assert_eq!(r.rx.len() as u64, log.frames);
    assert_eq!(r.tx, 0);
    assert_eq!(r.policy, 0);
    // One 0x413 per step plus the teleop program's final zero, each a
    // /teleop/command; every status cycle logged.
    let commands = r.rx.iter().filter(|(_, f)| f.id == id::COMMAND).count();
    assert_eq!(commands, demo.steps.len() + 1);
    assert_eq!(r.teleop, commands);
    assert_eq!(
        r.status,
        r.rx.iter()
            .filter(|(_, f)| f.id == id::COMMAND_ECHO)
            .count()
    );
    // Start and stop; the goal is the path's end, the task the trajectory's.
    let kinds: Vec<EpisodeEventKind> = r.episodes.iter().map(|(_, e)| e.event).collect();
    assert_eq!(kinds, [EpisodeEventKind::Start, EpisodeEventKind::Stop]);
    let start = &r.episodes[0].1;
    assert_eq!(start.kind, EpisodeKind::Demonstration);
    assert_eq!(start.task, TrajectoryFollowing::NAME);
    assert_eq!(start.teacher.as_deref(), Some("sim-subgoal"));
    let path = Trajectory::study_sinusoid();
    let goal = start.goal.expect("goal");
    assert_eq!((goal.x_m, goal.y_m), (path.end().x, path.end().y));
    assert_eq!(goal.theta_rad, path.end_heading_rad());
    assert_eq!(r.episodes[1].1.reason.as_deref(), Some("teacher_done"));
    // The metadata: the robot's, with the simulated world and its path.
    let meta = lfd_metadata(&r);
    assert_eq!(meta.extra["task"], TrajectoryFollowing::NAME);
    assert_eq!(meta.extra["kind"], "demonstration");
    assert_eq!(meta.extra["recorder"], "lfd-sim");
    assert_eq!(meta.extra["sim.world"], "trajectory");
    // The log gives the path back, bit for bit.
    assert_eq!(
        parse_waypoints(&meta.extra["sim.trajectory"]).expect("parses"),
        path
    );
    for (text, pair) in [("0,0;1", 1), ("0,0;1,x", 1), ("0,NaN;1,1", 0), ("0,0", 0)] {
        match parse_waypoints(text) {
            Err(Error::TrajectoryText { pair: p, .. }) => assert_eq!(p, pair, "{text}"),
            other => panic!("`{text}` gave {other:?}"),
        }
    }
    // Log time never goes backwards.
    assert!(r.rx.windows(2).all(|p| p[0].0 <= p[1].0));
    // lfd-log reads the file as the robot's.
    let dir = std::env::temp_dir().join(format!("lfd-world-trajectory-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("demo.mcap");
    log.write_to(&file).expect("writes");
    let info = lfd_log::info(&file).expect("info");
    assert_eq!(info.episodes.len(), 1);
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn an_execution_of_the_fitted_demonstration_follows_the_path_to_its_end_and_replays() {
    let w = world();
    let (demo, _) = demonstration(&w, 0);
    let policy = support::fit_for(
        TrajectoryFollowing::NAME,
        support::dataset(std::slice::from_ref(&demo)),
    );
    let bundle = support::bundle(&policy);
    let spec = EpisodeSpec::trajectory_execution(10, Trajectory::study_sinusoid(), 5);
    assert_eq!(spec.max_duration_s, TRAJECTORY_EXECUTION_MAX_DURATION_S);
    let exec = w.run_execution(&spec, &policy, &bundle).expect("runs");
    // Ended at the path's end or by the time limit, never by a fault.
    let EpisodeEnd::Execution(reason) = exec.end else {
        panic!("an execution ends by the core: {:?}", exec.end)
    };
    assert!(
        matches!(reason, EndReason::GoalReached | EndReason::MaxDuration),
        "{reason:?}"
    );
    if reason == EndReason::GoalReached {
        // The core judged the end on odometry; it holds there.
        let last = exec.steps.last().expect("steps");
        let end = Trajectory::study_sinusoid().end();
        let d = (last.odom_pose.x_m - end.x).hypot(last.odom_pose.y_m - end.y);
        assert!(d < 0.3 + 0.05, "{d}");
    }
    // The study's figures are finite.
    assert!(exec.execution_time_s().is_finite() && exec.execution_time_s() > 1.0);
    assert!(exec.execution_time_s() <= TRAJECTORY_EXECUTION_MAX_DURATION_S);
    assert!(exec.precision_m2().is_finite() && exec.precision_m2() >= 0.0);
    let turns = exec.point_turns().expect("point turns");
    assert_eq!(
        turns,
        TrajectoryFollowing::point_turns(&true_trace(&exec)),
        "the metric is the pure function of the true trace"
    );
    // Every observation is the task's of the odometry state.
    for s in exec.steps.iter() {
        assert_eq!(
            s.z,
            w.task()
                .observation(&s.state(), &exec.context())
                .expect("z")
        );
    }
    eprintln!(
        "baseline execution: {:?} after {:.2} s, precision {:.4} m^2, {} point turns, \
         {} steps (demonstration: {:.2} s, {:.4} m^2, {:?} point turns)",
        reason,
        exec.execution_time_s(),
        exec.precision_m2(),
        turns,
        exec.steps.len(),
        demo.execution_time_s(),
        demo.precision_m2(),
        demo.point_turns(),
    );
    // The log is lfd-run's and replays through the control core bit for
    // bit: it records the path's end as its goal, and the task judges the
    // end from it.
    let log = exec.log.as_ref().expect("log");
    let r = read(&log.bytes);
    assert_eq!(r.policy, r.tx);
    let meta = lfd_metadata(&r);
    assert_eq!(meta.extra["sim.world"], "trajectory");
    let report =
        lfd_runtime::replay_reader(log.bytes.as_slice(), Path::new("exec.mcap")).expect("replays");
    assert!(report.is_exact(), "{report:?}");
    assert!(report.commands_compared > 30);
    // The execution's trace for feedback carries the path as its context.
    let trace = exec.execution_trace().expect("trace");
    assert_eq!(
        trace.context,
        TaskContext::trajectory(Trajectory::study_sinusoid())
    );
}

#[test]
fn contexts_must_fit_the_worlds_task() {
    let traj = world();
    let pos = PositioningWorld::positioning().expect("world");
    let profile = traj.config().profile.clone();
    let teacher = || {
        SubgoalTeacher::new(
            DemonstrationTeacherConfig::default(),
            &profile,
            &study_subgoals(),
            1,
        )
        .expect("teacher")
    };
    // A goal episode in the trajectory world, and a path in the positioning
    // world, are refused before anything runs.
    let goal_spec = EpisodeSpec::demonstration(0, DEMONSTRATION_GOALS[0], 1, "t");
    assert!(matches!(
        traj.run_demonstration(&goal_spec, &mut teacher()),
        Err(Error::UnsupportedTask { .. })
    ));
    let path_spec = EpisodeSpec::trajectory_demonstration(0, Trajectory::study_sinusoid(), 1, "t");
    assert!(matches!(
        pos.run_demonstration(&path_spec, &mut teacher()),
        Err(Error::UnsupportedTask { .. })
    ));
    assert!(traj.follows_trajectories() && !pos.follows_trajectories());
    // The spec's context is the path; its goal the path's end.
    assert_eq!(
        path_spec.context(),
        TaskContext::trajectory(Trajectory::study_sinusoid())
    );
    assert_eq!(path_spec.goal.x_m, Trajectory::STUDY_LENGTH_M);
    assert!(traj.task().obs_dim() == 3);
}

#[test]
fn the_subgoal_teacher_is_its_key_presses() {
    let w = world();
    let (demo, teacher) = demonstration(&w, 0);
    let keys = teacher.keys();
    assert!(keys.len() >= 5 * STUDY_SUBGOAL_COUNT);
    // Human pace: at least 100 ms between two presses.
    for pair in keys.windows(2) {
        assert!(pair[1].time_s - pair[0].time_s >= 0.1 - 1e-9, "{pair:?}");
    }
    // Its script, played through teleop, gives the command of every step.
    let script = TeleopScript::parse(&teacher.script(), "demo.txt").expect("script parses");
    let mut replay = IncrementalTeleop::for_profile(
        &w.config().profile,
        DemonstrationTeacherConfig::default().increments,
    )
    .expect("teleop");
    let mut cursor = 0;
    for s in &demo.steps {
        let due = script.due(&mut cursor, (s.time_s * 1e9).round() as u64 + 1_000_000);
        for e in due {
            replay.apply(e.input);
        }
        let sp = replay.setpoint();
        assert!(
            (sp.velocity_mps - s.a_requested[0]).abs() < 1e-12
                && (sp.turn_radps - s.a_requested[1]).abs() < 1e-12,
            "step {}: replay {sp:?}, drove {:?}",
            s.step_index,
            s.a_requested
        );
    }
    assert_eq!(
        script.events().last().map(|e| e.input),
        Some(TeleopInput::End)
    );
    assert!(demo.steps.last().is_some_and(|s| s.a == [0.0, 0.0]));
}

#[test]
fn the_path_follower_reference_reaches_the_end_without_point_turns() {
    let w = world();
    let path = Trajectory::study_sinusoid();
    let spec = EpisodeSpec::trajectory_execution(20, path.clone(), 9);
    let file = lfd_runtime::BundleFile {
        bytes: Vec::new(),
        name: "path-follower.reference".into(),
        sha256: String::new(),
    };
    let exec = w
        .run_execution_with(&spec, PathFollower::new(&path), None, &file)
        .expect("runs");
    assert_eq!(exec.end, EpisodeEnd::Execution(EndReason::GoalReached));
    assert_eq!(exec.point_turns(), Some(0));
    // It keeps to the path: within the corner a 0.5 m look-ahead cuts.
    assert!(exec.precision_m2() < 0.01, "{}", exec.precision_m2());
    // Never at rest on the way after its first half second (no pauses).
    assert!(
        exec.steps
            .iter()
            .skip(15)
            .all(|s| s.v_mps.abs() > 0.05 || s.omega_radps.abs() > 0.05)
    );
    eprintln!(
        "path follower: {:.2} s, precision {:.4} m^2, {:?} point turns",
        exec.execution_time_s(),
        exec.precision_m2(),
        exec.point_turns()
    );
}

/// The advisor on an execution: its review names only Table 5.1 operators,
/// passes every check a hand-written annotation gets, and answers every
/// point turn the execution made with the large translational increase.
fn advise(exec: &EpisodeResult) -> lfd_world::TrajectoryReview {
    let task = TrajectoryFollowing::new();
    let operators = lfd_feedback::shipped_operator_set("trajectory-table-5-1", &task.action_spec())
        .expect("Table 5.1");
    let advisor =
        TrajectoryAdvisor::new(TrajectoryAdvisorConfig::default(), &operators, 3).expect("advisor");
    let view = ReviewView::from_episode(exec, &task).expect("view");
    let review = advisor.review(&view, &Trajectory::study_sinusoid());
    if let Some(a) = &review.annotation {
        lfd_feedback::AnnotationFile::from_annotation("advice.toml", a).expect("a valid file");
        for item in &a.items {
            let Feedback::Operator { name, .. } = &item.feedback else {
                panic!("advice only: {item:?}")
            };
            assert!(name.starts_with("rot_static") || name.starts_with("tr_static"));
        }
    }
    review
}

#[test]
fn the_advisor_answers_the_baselines_point_turns_and_leaves_a_smooth_run_alone() {
    let w = world();
    let (demo, _) = demonstration(&w, 0);
    let policy = support::fit_for(
        TrajectoryFollowing::NAME,
        support::dataset(std::slice::from_ref(&demo)),
    );
    let bundle = support::bundle(&policy);
    let spec = EpisodeSpec::trajectory_execution(10, Trajectory::study_sinusoid(), 5);
    let exec = w.run_execution(&spec, &policy, &bundle).expect("runs");
    let review = advise(&exec);
    let turns = TrajectoryFollowing::point_turn_spans(&true_trace(&exec));
    let a = review.annotation.as_ref();
    let items = a.map_or(&[][..], |a| a.items.as_slice());
    eprintln!(
        "baseline: {:?}, {} items, point turns at {turns:?}",
        review.verdict,
        items.len()
    );
    for span in &turns {
        let covered = items.iter().any(|it| {
            let Segment::Steps { first, last } = it.segment else {
                return false;
            };
            let Feedback::Operator { name, param } = &it.feedback else {
                return false;
            };
            name == "tr_static_large"
                && param.as_deref() == Some("inc")
                && first <= exec.steps[span.end - 1].step_index
                && last >= exec.steps[span.start].step_index
        });
        assert!(covered, "point turn {span:?} unanswered: {items:?}");
    }
    // The segments are apart.
    for pair in items.windows(2) {
        let (Segment::Steps { last, .. }, Segment::Steps { first, .. }) =
            (pair[0].segment, pair[1].segment)
        else {
            panic!("step segments")
        };
        assert!(first > last);
    }

    // The path follower drives without pauses or point turns: nothing of
    // rule 1 to say.
    let path = Trajectory::study_sinusoid();
    let file = lfd_runtime::BundleFile {
        bytes: Vec::new(),
        name: "path-follower.reference".into(),
        sha256: String::new(),
    };
    let smooth = w
        .run_execution_with(
            &EpisodeSpec::trajectory_execution(21, path.clone(), 9),
            PathFollower::new(&path),
            None,
            &file,
        )
        .expect("runs");
    let review = advise(&smooth);
    let items = review.annotation.map_or(Vec::new(), |a| a.items);
    assert!(
        items.iter().all(|it| !matches!(
            &it.feedback,
            Feedback::Operator { name, .. } if name == "tr_static_large"
        )),
        "{items:?}"
    );
}
