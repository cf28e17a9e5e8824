//! Applying annotation files to executions: what each kind of feedback
//! makes, provenance and ids, determinism, and refusals with file and line.

mod support;

use lfd_feedback::{
    AnnotationFile, DwlSource, Error, FeedbackSession, FpsRouter, FpsSubPolicy, NewPoint,
    OperatorSet, PredictionInfo, default_operator_set, feedback_point_id, shipped_operator_set,
};
use lfd_policy::{Dataset, PointMeta, SourceKind, SubPolicyRole, SupportStats};
use lfd_task::{Positioning, Task, TaskContext, TrajectoryFollowing};
use support::{DEMO_IDS, LOG_SHA256, OTHER_LOG_SHA256, goal, trace};

const POSITIONING_REVIEW: &str = include_str!("data/annotations/positioning-review.toml");
const POSITIONING_FILE: &str = "annotations/positioning-review.toml";
const TRAJECTORY_REVIEW: &str = include_str!("data/annotations/trajectory-review.toml");

fn positioning_session() -> FeedbackSession {
    let task = Positioning::new();
    let ops = default_operator_set(&task).expect("shipped set compiles");
    FeedbackSession::new(Box::new(task), ops).expect("spec matches")
}

fn review() -> AnnotationFile {
    AnnotationFile::parse(POSITIONING_FILE, POSITIONING_REVIEW).expect("example parses")
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn each_kind_of_feedback_makes_what_the_method_says() {
    let task = Positioning::new();
    let run = trace(&task, 100, goal());
    let file = review();
    let batch = positioning_session().apply(&file, &run).expect("applies");
    assert_eq!(batch.annotation_sha256, file.content_sha256());
    assert_eq!(batch.annotation_file, POSITIONING_FILE);
    assert_eq!(batch.teacher, "alice");
    assert_eq!(batch.log_sha256, LOG_SHA256);

    // Item 0: critique of steps 0..=29, one update per step, in order.
    assert_eq!(batch.critiques.len(), 30);
    for (i, c) in batch.critiques.iter().enumerate() {
        let p = run.steps[i].prediction.as_ref().expect("predicted");
        let l = p
            .predicting_sq_distance
            .unwrap_or(p.support_distance * p.support_distance);
        assert_eq!(c.point_id, DEMO_IDS[i % DEMO_IDS.len()]);
        assert_eq!(c.sq_distance, l);
        assert_eq!(c.increment, 0.1 / l.max(1e-4));
        assert_eq!((c.origin.item_index, c.origin.step_index), (0, i as u64));
        assert_eq!(c.origin.item_line, 12);
    }

    // Points in item order, then step order: 20 corrections, 16 credited,
    // 20 reset-goal corrections.
    let by_item = |k: usize| -> Vec<&NewPoint> {
        batch
            .points
            .iter()
            .filter(|p| p.origin.item_index == k)
            .collect()
    };
    assert_eq!(batch.points.len(), 56);
    let items: Vec<usize> = batch.points.iter().map(|p| p.origin.item_index).collect();
    let mut sorted = items.clone();
    sorted.sort();
    assert_eq!(items, sorted);

    // Item 1: turn tightness `more`: omega up by a third, v down by a third,
    // held only to the speed limits (Table 5.3 is a `limits` set); z
    // unchanged.
    let tight = by_item(1);
    assert_eq!(tight.len(), 20);
    for p in &tight {
        let step = &run.steps[p.origin.step_index as usize];
        assert_eq!(p.source, SourceKind::Correction);
        assert_eq!(p.observation, step.z);
        let (v, w) = (step.a[0], step.a[1]);
        let want_v = (v * (1.0 - 1.0 / 3.0)).clamp(-1.2, 1.2);
        let want_w = (w * (1.0 + 1.0 / 3.0)).clamp(-1.5, 1.5);
        assert!(
            close(p.action[0], want_v) && close(p.action[1], want_w),
            "{p:?}"
        );
        assert_eq!(p.origin.operator.as_deref(), Some("turn_tightness"));
        assert_eq!(p.origin.param.as_deref(), Some("more"));
    }
    assert_eq!(
        tight
            .iter()
            .map(|p| p.origin.step_index)
            .collect::<Vec<_>>(),
        (10..30).collect::<Vec<u64>>()
    );

    // Item 2: credit of time 1.5..=2.0 s, the executed points unchanged.
    let credit = by_item(2);
    assert_eq!(
        credit
            .iter()
            .map(|p| p.origin.step_index)
            .collect::<Vec<_>>(),
        (45..=60).collect::<Vec<u64>>()
    );
    for p in &credit {
        let step = &run.steps[p.origin.step_index as usize];
        assert_eq!(p.source, SourceKind::PositiveCredit);
        assert_eq!((&p.observation, &p.action), (&step.z, &step.a));
        assert_eq!(p.origin.operator, None);
    }

    // Item 3: reset goal: actions kept, observations recomputed by the task
    // against the pose at the segment's last step (so that step is at the goal).
    let reset = by_item(3);
    assert_eq!(reset.len(), 20);
    let reached = run.steps[99].state.world_from_robot;
    for p in &reset {
        let step = &run.steps[p.origin.step_index as usize];
        assert_eq!(p.action, step.a);
        let expected = task
            .observation(&step.state, &TaskContext::goal(reached))
            .expect("valid");
        assert_eq!(p.observation, expected);
        assert_ne!(p.observation, step.z);
    }
    assert_eq!(reset[19].observation, vec![0.0, 0.0, 0.0]);

    // Every point records its origin and has the id derived from it.
    for p in &batch.points {
        assert_eq!(
            p.id,
            feedback_point_id(
                file.content_sha256(),
                p.origin.item_index,
                p.origin.step_index
            )
        );
        assert_eq!(p.origin.annotation_sha256, file.content_sha256());
        assert_eq!(p.origin.annotation_file, POSITIONING_FILE);
        assert_eq!(p.teacher, "alice");
        assert!(p.origin.prediction.is_some());
    }
}

#[test]
fn same_inputs_give_identical_output_and_a_second_application_is_refused() {
    let task = Positioning::new();
    let run = trace(&task, 100, goal());
    let a = positioning_session().apply(&review(), &run).expect("ok");
    let b = positioning_session().apply(&review(), &run).expect("ok");
    assert_eq!(a, b);
    assert_eq!(format!("{a:?}"), format!("{b:?}"), "bit-identical values");

    let mut session = positioning_session();
    session.apply(&review(), &run).expect("first time");
    let again = session.apply(&review(), &run).expect_err("second time");
    assert!(matches!(again, Error::AlreadyApplied { .. }), "{again}");
    // A reformatted copy is the same annotation.
    let copy = AnnotationFile::parse(
        "copy.toml",
        &review()
            .annotation()
            .to_toml()
            .replace("\n\n", "\n\n# copied\n"),
    )
    .expect("parses");
    let err = session.apply(&copy, &run).expect_err("same content");
    assert!(
        err.to_string().contains("already applied") && err.to_string().contains(POSITIONING_FILE),
        "{err}"
    );
    assert_eq!(session.applied().count(), 1);
}

#[test]
fn apply_all_is_all_or_nothing() {
    let task = Positioning::new();
    let run = trace(&task, 100, goal());
    let good = review();
    let other = AnnotationFile::parse(
        "other.toml",
        &POSITIONING_REVIEW.replace("teacher = \"alice\"", "teacher = \"carol\""),
    )
    .expect("parses");
    let mut session = positioning_session();
    let err = session
        .apply_all(&[(&good, &run), (&other, &run), (&good, &run)])
        .expect_err("the same file twice in one run");
    assert!(matches!(err, Error::AlreadyApplied { .. }), "{err}");
    assert_eq!(session.applied().count(), 0, "nothing recorded");
    let batches = session
        .apply_all(&[(&good, &run), (&other, &run)])
        .expect("distinct annotations");
    assert_eq!(batches.len(), 2);
    let ids_a: Vec<u64> = batches[0].points.iter().map(|p| p.id).collect();
    assert!(batches[1].points.iter().all(|p| !ids_a.contains(&p.id)));
}

#[test]
fn batches_land_in_a_dataset_with_replayable_critique_scales() {
    let task = Positioning::new();
    let run = trace(&task, 100, goal());
    let mut demos = Dataset::new(3, 2).expect("dims");
    for (k, id) in DEMO_IDS.iter().enumerate() {
        demos
            .push(
                PointMeta::new(*id, SourceKind::Demonstration, "teacher"),
                &[k as f64, 0.0, 0.0],
                &[0.1, 0.0],
            )
            .expect("valid point");
    }
    let batch = positioning_session().apply(&review(), &run).expect("ok");
    let mut d = demos.clone();
    let report = batch.apply_to(&mut d).expect("applies");
    assert_eq!(d.len(), DEMO_IDS.len() + batch.points.len());
    assert_eq!(report.raised.len(), DEMO_IDS.len());
    for id in DEMO_IDS {
        let expected = batch
            .critiques
            .iter()
            .filter(|c| c.point_id == id)
            .fold(1.0, |m, c| m + c.increment);
        let index = d.index_of(id).expect("present");
        assert_eq!(d.meta(index).critique_scale, expected, "point {id}");
    }
    for p in &batch.points {
        let index = d.index_of(p.id).expect("added");
        assert_eq!(d.meta(index).source, p.source);
        assert_eq!(d.observation(index), p.observation.as_slice());
        assert_eq!(d.action(index), p.action.as_slice());
    }
    // Replaying from the demonstrations gives the same dataset bit for bit.
    let mut replay = demos.clone();
    batch.apply_to(&mut replay).expect("applies");
    assert_eq!(replay, d);
    // Applying the batch to a dataset that already has its points changes nothing.
    let before = d.clone();
    let err = batch.apply_to(&mut d).expect_err("duplicate ids");
    assert!(matches!(err, Error::Policy { .. }), "{err}");
    assert_eq!(d, before);
}

/// The error's message, which must start with `file:line: `.
fn message_at(err: &Error, file: &str, line: usize) -> String {
    let text = err.to_string();
    assert!(
        text.starts_with(&format!("{file}:{line}: ")),
        "expected {file}:{line}, got: {text}"
    );
    text
}

fn apply_text(text: &str, run: &lfd_feedback::ExecutionTrace) -> Error {
    let file = AnnotationFile::parse(POSITIONING_FILE, text).expect("parses");
    let mut session = positioning_session();
    let err = session.apply(&file, run).expect_err("refused");
    assert_eq!(session.applied().count(), 0);
    err
}

#[test]
fn bad_annotations_are_refused_with_file_and_line() {
    let task = Positioning::new();
    let run = trace(&task, 100, goal());
    let f = POSITIONING_FILE;

    let err = apply_text(
        &POSITIONING_REVIEW.replace("turn_tightness", "turn_harder"),
        &run,
    );
    let text = message_at(&err, f, 18);
    assert!(text.contains("unknown operator `turn_harder`") && text.contains("reset_goal"));

    let err = apply_text(POSITIONING_REVIEW, &trace(&task, 90, goal()));
    let text = message_at(&err, f, 27);
    assert!(
        text.contains("outside the execution") && text.contains("0..=89"),
        "{text}"
    );

    let mut other_log = run.clone();
    other_log.log_sha256 = OTHER_LOG_SHA256.to_owned();
    let err = apply_text(POSITIONING_REVIEW, &other_log);
    let text = message_at(&err, f, 9);
    assert!(
        text.contains(OTHER_LOG_SHA256) && text.contains(LOG_SHA256),
        "{text}"
    );

    let err = apply_text(
        &POSITIONING_REVIEW.replace("operator = \"reset_goal\"", "operator = \"zero.heading\""),
        &run,
    );
    let text = message_at(&err, f, 28);
    assert!(
        text.contains("dimension `heading`") && text.contains("v, omega"),
        "{text}"
    );

    let err = apply_text(&POSITIONING_REVIEW.replace("\"more\"", "\"much\""), &run);
    let text = message_at(&err, f, 18);
    assert!(text.contains("no parameter `much`") && text.contains("less, more"));

    let err = apply_text(
        &POSITIONING_REVIEW.replace(
            "operator = \"reset_goal\"",
            "operator = \"no_turning\"\nparam = \"cw\"",
        ),
        &run,
    );
    message_at(&err, f, 28);
    assert!(matches!(err, Error::UnexpectedParameter { .. }), "{err}");

    let mut episode = run.clone();
    episode.episode_id = 4;
    let err = apply_text(POSITIONING_REVIEW, &episode);
    message_at(&err, f, 10);

    let overlapping = format!("{POSITIONING_REVIEW}\n[[item]]\nsteps = [25, 30]\ncredit = true\n");
    let err = apply_text(&overlapping, &run);
    let text = message_at(&err, f, 31);
    assert!(
        text.contains("overlaps the critique item at line 12 on steps 25..=29"),
        "{text}"
    );
    let two_ops = format!(
        "{POSITIONING_REVIEW}\n[[item]]\nsteps = [90, 95]\noperator = \"stop_all_motion\"\n"
    );
    let err = apply_text(&two_ops, &run);
    assert!(
        message_at(&err, f, 31).contains("allow_operator_overlap"),
        "{err}"
    );
    let beyond = format!("{POSITIONING_REVIEW}\n[[item]]\ntime_s = [3.0, 3.5]\ncredit = true\n");
    message_at(&apply_text(&beyond, &run), f, 32);

    let mut unpredicted = run.clone();
    unpredicted.steps[5].prediction = None;
    let err = apply_text(POSITIONING_REVIEW, &unpredicted);
    assert!(message_at(&err, f, 14).contains("step 5"), "{err}");

    let mut gap = run.clone();
    gap.steps.retain(|s| !(40..=70).contains(&s.step_index));
    let err = apply_text(POSITIONING_REVIEW, &gap);
    assert!(message_at(&err, f, 23).contains("gap"), "{err}");

    let mut no_goal = run.clone();
    no_goal.context = TaskContext::none();
    let err = apply_text(POSITIONING_REVIEW, &no_goal);
    assert!(message_at(&err, f, 28).contains("no goal"), "{err}");

    // The annotation names another task or operator set than the session's.
    let task = TrajectoryFollowing::new();
    let ops = shipped_operator_set("positioning-table-5-3", &task.action_spec()).expect("ok");
    let mut session = FeedbackSession::new(Box::new(task), ops).expect("same spec");
    let err = session.apply(&review(), &run).expect_err("task differs");
    message_at(&err, f, 5);
    let task = Positioning::new();
    let ops = shipped_operator_set("trajectory-table-5-1", &task.action_spec()).expect("ok");
    let mut session = FeedbackSession::new(Box::new(task), ops).expect("same spec");
    let err = session.apply(&review(), &run).expect_err("set differs");
    message_at(&err, f, 6);

    // A malformed trace is refused before anything else.
    let mut short = run.clone();
    short.steps[3].z.pop();
    let err = apply_text(POSITIONING_REVIEW, &short);
    assert!(err.to_string().contains("step 3"), "{err}");
}

#[test]
fn operator_sets_must_match_the_task_action_spec() {
    let mut spec = Positioning::new().action_spec();
    spec.dims[0].max = 2.0;
    let ops = OperatorSet::baseline(&spec).expect("valid spec");
    let err = FeedbackSession::new(Box::new(Positioning::new()), ops).expect_err("differs");
    assert!(matches!(err, Error::ActionSpecMismatch { .. }), "{err}");
}

#[test]
fn trajectory_table_operators_with_allowed_overlap() {
    let task = TrajectoryFollowing::new();
    let run = trace(&task, 100, TaskContext::none());
    let ops = default_operator_set(&task).expect("shipped");
    assert_eq!(ops.name(), "trajectory-table-5-1");
    let mut session = FeedbackSession::new(Box::new(task), ops).expect("ok");
    let file = AnnotationFile::parse("t.toml", TRAJECTORY_REVIEW).expect("parses");
    let batch = session.apply(&file, &run).expect("applies");
    assert_eq!(batch.points.len(), 50 + 40 + 40);
    assert_eq!(
        batch.log_sha256, LOG_SHA256,
        "hash compared case-insensitively"
    );
    for p in batch.points.iter().filter(|p| p.origin.item_index == 0) {
        let e = &run.steps[p.origin.step_index as usize].a;
        // Twice the static step on v (Table 5.1 is a `limits` set; 2 delta
        // happens to equal eta for this spec).
        assert!(close(p.action[0], e[0] + 1.0 / 30.0), "{p:?}");
        assert_eq!(p.action[1], e[1]);
    }
    for p in batch.points.iter().filter(|p| p.origin.item_index == 1) {
        let e = &run.steps[p.origin.step_index as usize].a;
        assert!(close(p.action[1], e[1] + 0.05), "{p:?}");
        assert_eq!(p.action[0], e[0]);
    }
}

fn predicted_by(run: &mut lfd_feedback::ExecutionTrace, name: Option<&str>, support: f64) {
    for s in &mut run.steps {
        s.prediction = Some(PredictionInfo {
            predicting_point_id: 1,
            support_distance: support,
            predicting_sq_distance: None,
            sub_policy: name.map(str::to_owned),
        });
    }
}

fn credited_points(run: &lfd_feedback::ExecutionTrace) -> Vec<NewPoint> {
    let text = format!(
        "version = 1\nteacher = \"t\"\n[execution]\nlog_sha256 = \"{LOG_SHA256}\"\nepisode = 0\n\
         [[item]]\nsteps = [0, 1]\ncredit = true\n"
    );
    let file = AnnotationFile::parse("c.toml", &text).expect("parses");
    positioning_session()
        .apply(&file, run)
        .expect("applies")
        .points
}

#[test]
fn fps_routing_follows_support_and_the_predicting_sub_policy() {
    let support = SupportStats::from_distances(&[0.04; 10]);
    let router = FpsRouter::new(vec![
        FpsSubPolicy {
            name: "left".into(),
            role: SubPolicyRole::Primitive { feedback: Some(2) },
            support,
        },
        FpsSubPolicy {
            name: "right".into(),
            role: SubPolicyRole::Primitive { feedback: Some(3) },
            support,
        },
        FpsSubPolicy {
            name: "left_feedback".into(),
            role: SubPolicyRole::Feedback { primitive: 0 },
            support,
        },
        FpsSubPolicy {
            name: "right_feedback".into(),
            role: SubPolicyRole::Feedback { primitive: 1 },
            support,
        },
    ]);
    let strong = support.strong_below;
    let task = Positioning::new();
    let mut run = trace(&task, 10, goal());
    let cases = [
        (Some("left"), strong * 0.5, Ok(0)),
        (Some("left"), strong, Ok(2)),
        (Some("right"), strong * 2.0, Ok(3)),
        (Some("right"), 0.0, Ok(1)),
        (Some("left_feedback"), 0.0, Ok(2)),
        (Some("right_feedback"), 100.0, Ok(3)),
        (Some("straight"), 0.0, Err("straight")),
        (None, 0.0, Err("<none>")),
    ];
    for (name, distance, expected) in cases {
        predicted_by(&mut run, name, distance);
        let points = credited_points(&run);
        match (router.route_all(&points), expected) {
            (Ok(routes), Ok(want)) => assert_eq!(routes, vec![want, want], "{name:?} {distance}"),
            (Err(e), Err(needle)) => assert!(e.to_string().contains(needle), "{e}"),
            (got, want) => panic!("{name:?} {distance}: got {got:?}, want {want:?}"),
        }
    }
    let single = FpsRouter::new(vec![FpsSubPolicy {
        name: "policy".into(),
        role: SubPolicyRole::Single,
        support,
    }]);
    predicted_by(&mut run, None, 5.0);
    assert_eq!(
        single.route_all(&credited_points(&run)).ok(),
        Some(vec![0, 0])
    );
}

#[test]
fn dwl_sources_by_kind() {
    let task = Positioning::new();
    let run = trace(&task, 100, goal());
    let batch = positioning_session().apply(&review(), &run).expect("ok");
    let names = ["demo", "feedback_p", "feedback_c"];
    for p in &batch.points {
        let source = DwlSource::of_point(p);
        let want = match p.source {
            SourceKind::PositiveCredit => 1,
            SourceKind::Correction => 2,
            SourceKind::Demonstration => 0,
        };
        assert_eq!(source.index_in(&names), Some(want));
    }
    assert_eq!(
        DwlSource::of(SourceKind::Demonstration, "ann", true).name(),
        "demo:ann"
    );
    assert_eq!(
        DwlSource::of(SourceKind::Demonstration, "ann", false).name(),
        "demo"
    );
    assert_eq!(
        DwlSource::of(SourceKind::Correction, "ann", true).index_in(&names),
        Some(2)
    );
}
