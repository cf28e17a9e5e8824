//! The programmed teachers: the demonstration teacher reaches goals through
//! teleop keys alone; the feedback teacher's annotations are valid
//! `lfd-feedback` annotations of the executions they name, follow the
//! rules of thumb, and depend on nothing but the review page's view.

mod support;

use lfd_feedback::{AnnotationFile, Feedback, FeedbackSession, Segment, default_operator_set};
use lfd_log::Goal;
use lfd_policy::SupportClass;
use lfd_rmp::{IncrementalTeleop, RobotProfile, TeleopIncrements, TeleopInput, TeleopScript};
use lfd_task::{Task, task_by_name};
use lfd_world::{
    DemonstrationTeacherConfig, EpisodeSpec, FeedbackStyle, FeedbackTeacher, FeedbackTeacherConfig,
    GoalBounds, GoalSetKind, PositioningWorld, ReviewPoint, ReviewView, Verdict,
    baseline_demonstration_goals, write_file_atomically,
};

fn world() -> PositioningWorld {
    PositioningWorld::positioning().expect("world")
}

fn positioning() -> Box<dyn Task> {
    task_by_name("positioning").expect("task")
}

#[test]
fn demonstration_teacher_reaches_practice_goals() {
    let w = world();
    // Goals drawn like practice goals (a seed no study uses).
    let goals = GoalBounds::POSITIONING.sample(GoalSetKind::Practice, 424_242, 10);
    let demos = support::demonstrations(&w, &goals, 31);
    let reached = demos.iter().filter(|d| d.success()).count();
    let mean_pos = demos.iter().map(|d| d.position_error_m()).sum::<f64>() / 10.0;
    let mean_head = demos.iter().map(|d| d.heading_error_rad()).sum::<f64>() / 10.0;
    let points: usize = demos.iter().map(|d| d.steps.len()).sum();
    println!(
        "demonstration teacher: {reached}/10 goals reached, mean errors {mean_pos:.3} m, \
         {mean_head:.3} rad, {points} points"
    );
    assert!(reached >= 8, "only {reached}/10 goals reached");
    // Heading at human scale (0.25 rad tolerance, 0.2 rad misjudgement):
    // stated bound, their sum.
    assert!(
        mean_pos < 0.4 && mean_head < 0.45,
        "{mean_pos} m, {mean_head} rad"
    );
    // Teleop-style speeds only: every action is on the key lattice.
    let inc = DemonstrationTeacherConfig::default().increments;
    let p = RobotProfile::rmp200();
    for d in &demos {
        for s in &d.steps {
            let on_lattice = |x: f64, step: f64, counts_per: f64| {
                let k = (x / step).round();
                (x - k * step).abs() <= 0.6 / counts_per
            };
            assert!(
                on_lattice(s.a[0], inc.dv_mps, p.velocity_command_counts_per_mps)
                    && on_lattice(s.a[1], inc.domega_radps, p.turn_command_counts_per_radps),
                "step {} action {:?} is not a key setpoint",
                s.step_index,
                s.a
            );
        }
        assert!(
            d.steps.last().is_some_and(|s| s.a == [0.0, 0.0]),
            "ends stopped"
        );
    }
}

#[test]
fn demonstration_teacher_is_its_key_presses() {
    let w = world();
    let goal = baseline_demonstration_goals()[1];
    let spec = EpisodeSpec::demonstration(0, goal, 5, "sim-teleop");
    let profile = w.config().profile.clone();
    let mut teacher =
        lfd_world::DemonstrationTeacher::new(DemonstrationTeacherConfig::default(), &profile, 6)
            .expect("teacher");
    let res = w.run_demonstration(&spec, &mut teacher).expect("runs");
    let keys = teacher.keys();
    assert!(keys.len() >= 5);
    // Human pace: at least 100 ms between two presses.
    for pair in keys.windows(2) {
        assert!(pair[1].time_s - pair[0].time_s >= 0.1 - 1e-9, "{pair:?}");
    }
    // The script replays to the same setpoint at every step.
    let script = TeleopScript::parse(&teacher.script(), "demo.txt").expect("script parses");
    let mut replay =
        IncrementalTeleop::for_profile(&profile, DemonstrationTeacherConfig::default().increments)
            .expect("teleop");
    let mut cursor = 0;
    for s in &res.steps {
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
    // Other increments are honoured.
    let cfg = DemonstrationTeacherConfig {
        increments: TeleopIncrements {
            dv_mps: 0.25,
            domega_radps: 0.5,
        },
        ..DemonstrationTeacherConfig::default()
    };
    let mut coarse = lfd_world::DemonstrationTeacher::new(cfg, &profile, 6).expect("teacher");
    let res = w.run_demonstration(&spec, &mut coarse).expect("runs");
    assert!(
        res.steps
            .iter()
            .all(|s| (s.a_requested[0] / 0.25).fract() == 0.0)
    );
    // Bad settings are refused.
    let bad = DemonstrationTeacherConfig {
        key_interval_s: [0.3, 0.1],
        ..DemonstrationTeacherConfig::default()
    };
    let e = lfd_world::DemonstrationTeacher::new(bad, &profile, 1).expect_err("bad range");
    assert!(e.to_string().contains("key_interval_s"), "{e}");
}

#[test]
fn feedback_annotations_are_valid_for_their_executions() {
    let w = world();
    let demos = support::demonstrations(&w, &baseline_demonstration_goals(), 1);
    let policy = support::fit(support::dataset(&demos));
    let task = positioning();
    let ops = default_operator_set(task.as_ref()).expect("operators");
    let teacher = FeedbackTeacher::new(FeedbackTeacherConfig::default(), &ops, 3).expect("teacher");
    let mut session = FeedbackSession::new(positioning(), ops.clone()).expect("session");
    let goals = GoalBounds::POSITIONING.sample(GoalSetKind::Practice, 99, 8);
    let bundle = support::bundle(&policy);
    let dir = std::env::temp_dir().join(format!("lfd-world-teachers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let mut annotated = 0;
    let mut verdicts = Vec::new();
    for (i, g) in goals.iter().enumerate() {
        let spec = EpisodeSpec::execution(100 + i as u32, *g, 700 + i as u64);
        let res = w.run_execution(&spec, &policy, &bundle).expect("runs");
        let view = ReviewView::from_episode(&res, task.as_ref()).expect("view");
        let review = teacher.review(&view);
        assert_eq!(review, teacher.review(&view), "deterministic");
        verdicts.push(review.verdict);
        let Some(text) = review.annotation_text() else {
            assert_eq!(review.verdict, Verdict::Good);
            continue;
        };
        annotated += 1;
        // Written to disk, read back, parsed like a hand-written file.
        let path = dir.join(format!("exec-{i}.toml"));
        write_file_atomically(&path, text.as_bytes()).expect("writes");
        let read = std::fs::read_to_string(&path).expect("reads");
        let file = AnnotationFile::parse(&path.display().to_string(), &read).expect("parses");
        let a = file.annotation();
        assert_eq!(
            a.execution.log_sha256,
            res.log.as_ref().expect("log").sha256
        );
        assert_eq!(a.execution.episode_id, u64::from(res.episode_id));
        assert_eq!(a.operator_set.as_deref(), Some("positioning-table-5-3"));
        // Corrections and, by default, credits (issue 12, item 3).
        assert!(
            a.items
                .iter()
                .all(|it| matches!(it.feedback, Feedback::Operator { .. } | Feedback::Credit))
        );
        // lfd-feedback accepts it against the execution and makes points.
        let batch = session
            .apply(&file, &res.execution_trace().expect("trace"))
            .expect("applies");
        assert!(!batch.points.is_empty());
        assert_eq!(batch.teacher, "sim-advisor");
        // ... but not against another execution.
        let mut other = res.execution_trace().expect("trace");
        other.log_sha256 = "0".repeat(64);
        assert!(
            FeedbackSession::new(positioning(), ops.clone())
                .expect("session")
                .apply(&file, &other)
                .is_err()
        );
    }
    std::fs::remove_dir_all(&dir).expect("cleanup");
    println!("feedback teacher verdicts: {verdicts:?}");
    assert!(annotated >= 3, "only {annotated} of 8 executions annotated");
}

/// A path from poses at 30 Hz, all black.
fn path(poses: &[(f64, f64, f64)]) -> Vec<ReviewPoint> {
    poses
        .iter()
        .enumerate()
        .map(|(i, &(x, y, th))| ReviewPoint {
            step_index: i as u64,
            time_s: i as f64 / 30.0,
            x_m: x,
            y_m: y,
            theta_rad: th,
            support: Some(SupportClass::Black),
        })
        .collect()
}

/// Drives straight along +x from 0 to `to_m` at `speed`, then rests `rest` steps.
fn straight(to_m: f64, speed: f64, rest: usize, theta: f64) -> Vec<(f64, f64, f64)> {
    let n = (to_m / speed * 30.0).round() as usize;
    let mut v: Vec<(f64, f64, f64)> = (0..=n)
        .map(|i| (to_m * i as f64 / n as f64, 0.0, theta))
        .collect();
    let last = *v.last().expect("poses");
    v.extend(std::iter::repeat_n(last, rest));
    v
}

fn view(goal: Goal, poses: &[(f64, f64, f64)]) -> ReviewView {
    ReviewView::new(
        &"ab".repeat(32),
        4,
        positioning().as_ref(),
        goal,
        path(poses),
    )
    .expect("view")
}

fn teacher(style: FeedbackStyle) -> FeedbackTeacher {
    let ops = default_operator_set(positioning().as_ref()).expect("operators");
    let cfg = FeedbackTeacherConfig {
        style,
        selection_jitter_steps: 0,
        ..FeedbackTeacherConfig::default()
    };
    FeedbackTeacher::new(cfg, &ops, 1).expect("teacher")
}

/// Checks the verdict and the items (operator name, param) of a review.
fn check(view: &ReviewView, verdict: Verdict, expected: &[(&str, Option<&str>)]) {
    let review = teacher(FeedbackStyle::Corrections).review(view);
    assert_eq!(review.verdict, verdict);
    let got: Vec<(String, Option<String>)> = review
        .annotation
        .iter()
        .flat_map(|a| &a.items)
        .map(|it| match &it.feedback {
            Feedback::Operator { name, param } => (name.clone(), param.clone()),
            other => (format!("{other:?}"), None),
        })
        .collect();
    let want: Vec<(String, Option<String>)> = expected
        .iter()
        .map(|(n, p)| ((*n).to_owned(), p.map(str::to_owned)))
        .collect();
    assert_eq!(got, want, "{verdict:?}");
}

fn goal(x: f64, y: f64, th: f64) -> Goal {
    Goal {
        x_m: x,
        y_m: y,
        theta_rad: th,
    }
}

#[test]
fn feedback_teacher_rules_of_thumb() {
    // Arrived and aligned: nothing to say.
    check(
        &view(goal(2.0, 0.0, 0.0), &straight(1.95, 0.6, 20, 0.05)),
        Verdict::Good,
        &[],
    );
    // Drove 0.8 m past the goal and stopped: slow down on the approach, stop there.
    let v = view(goal(1.5, 0.0, 0.0), &straight(2.3, 0.6, 20, 0.0));
    check(
        &v,
        Verdict::Overshoot,
        &[
            ("smooth_translational_speed", Some("dec")),
            ("stop_all_motion", None),
        ],
    );
    let r = teacher(FeedbackStyle::Corrections).review(&v);
    let items = &r.annotation.as_ref().expect("annotation").items;
    // The slowing segment ends at the closest approach (x = 1.5 m, step 75).
    assert!(
        matches!(
            items[0].segment,
            Segment::Steps {
                first: 25,
                last: 75
            }
        ),
        "{:?}",
        items[0].segment
    );
    // At the goal, heading 0.8 rad short counter-clockwise: start turning ccw.
    check(
        &view(goal(2.0, 0.0, 0.8), &straight(1.95, 0.6, 20, 0.0)),
        Verdict::WrongHeading,
        &[("start_turning", Some("ccw"))],
    );
    check(
        &view(goal(2.0, 0.0, -0.8), &straight(1.95, 0.6, 20, 0.0)),
        Verdict::WrongHeading,
        &[("start_turning", Some("cw"))],
    );
    // Stopped 1 m short, goal straight ahead: keep driving; and, as it
    // then stood there 1.3 s, start again from rest (operator 6).
    check(
        &view(goal(2.5, 0.0, 0.0), &straight(1.5, 0.6, 40, 0.0)),
        Verdict::StoppedShort,
        &[
            ("smooth_translational_speed", Some("inc")),
            ("translational_acceleration", Some("inc")),
        ],
    );
    // Stopped short, the run ending 0.67 s later (less than a second of
    // standing): no operator 6.
    check(
        &view(goal(2.5, 0.0, 0.0), &straight(1.5, 0.6, 20, 0.0)),
        Verdict::StoppedShort,
        &[("smooth_translational_speed", Some("inc"))],
    );
    // Never moved, goal straight ahead: start translating from rest.
    check(
        &view(goal(2.0, 0.0, 0.0), &[(0.0, 0.0, 0.0); 90]),
        Verdict::NotMoving,
        &[("translational_acceleration", Some("inc"))],
    );
    // A clean drive that ended 1.2 m beside the goal: reset goal, whole run.
    let v = view(goal(1.5, 1.2, 0.0), &straight(1.5, 0.6, 20, 0.0));
    check(&v, Verdict::OffTarget, &[("reset_goal", None)]);
    let r = teacher(FeedbackStyle::Corrections).review(&v);
    let seg = r.annotation.as_ref().expect("annotation").items[0].segment;
    assert_eq!(
        seg,
        Segment::Steps {
            first: 0,
            last: v.path.len() as u64 - 1
        }
    );
    // Still driving at the end, far away: start turning toward the goal (on the left).
    let away: Vec<(f64, f64, f64)> = (0..200).map(|i| (i as f64 * 0.02, 0.0, 0.0)).collect();
    check(
        &view(goal(0.5, 2.0, 0.0), &away),
        Verdict::Missed,
        &[("start_turning", Some("ccw"))],
    );
    // Never moved, goal off to the right: start turning cw.
    check(
        &view(goal(1.0, -2.0, 0.0), &[(0.0, 0.0, 0.0); 40]),
        Verdict::NotMoving,
        &[("start_turning", Some("cw"))],
    );
    // Reached it but kept circling: stop all motion.
    let circling: Vec<(f64, f64, f64)> = (0..300)
        .map(|i| {
            let a = i as f64 * 0.05;
            (2.0 + 0.3 * a.sin(), 0.3 - 0.3 * a.cos(), a)
        })
        .collect();
    check(
        &view(goal(2.0, 0.0, 0.0), &circling),
        Verdict::KeptMoving,
        &[("stop_all_motion", None)],
    );
}

#[test]
fn feedback_teacher_answers_every_fault_and_credits_good_thin_parts() {
    // Goal at (3, 0), heading 1.0. The run: stands still 1.5 s (hesitation),
    // drives off pointing 0.9 rad to the left of the goal for 2 s without
    // turning (pointing away), turns to face it and drives straight at it,
    // through it, 0.8 m past, stops and stands with heading 0 (overshoot,
    // and a wrong final heading inside the success radius). The straight
    // drive toward the goal is light blue (weakly supported): credit.
    let mut poses: Vec<(f64, f64, f64)> = vec![(0.0, 0.0, 0.0); 45];
    let away: f64 = 0.9;
    let (mut x, mut y) = (0.0, 0.0);
    for _ in 0..60 {
        x += 0.02 * away.cos();
        y += 0.02 * away.sin();
        poses.push((x, y, away));
    }
    // Turn on the spot to face the goal.
    let face = (0.0 - y).atan2(3.0 - x);
    for k in 1..=15 {
        poses.push((x, y, away + (face - away) * f64::from(k) / 15.0));
    }
    let toward_start = poses.len();
    let (dx, dy) = (face.cos(), face.sin());
    let to_goal = (3.0 - x).hypot(0.0 - y);
    let steps = ((to_goal + 0.8) / 0.02).round() as usize;
    for _ in 0..steps {
        x += 0.02 * dx;
        y += 0.02 * dy;
        poses.push((x, y, face));
    }
    let last = *poses.last().expect("poses");
    poses.extend(std::iter::repeat_n(last, 30));
    let mut v = view(goal(3.0, 0.0, 1.0), &poses);
    for p in &mut v.path[toward_start..toward_start + 30] {
        p.support = Some(SupportClass::LightBlue);
    }
    let review = teacher(FeedbackStyle::CorrectionsAndCredit).review(&v);
    assert_eq!(review.verdict, Verdict::Overshoot);
    let items = review.annotation.expect("annotation").items;
    let got: Vec<String> = items
        .iter()
        .map(|it| match &it.feedback {
            Feedback::Operator { name, param } => {
                format!(
                    "{name}{}",
                    param.as_ref().map(|p| format!(" {p}")).unwrap_or_default()
                )
            }
            other => format!("{other:?}"),
        })
        .collect();
    assert_eq!(
        got,
        [
            "translational_acceleration inc",
            "start_turning cw",
            "Credit",
            "smooth_translational_speed dec",
            "stop_all_motion",
            "start_turning ccw",
        ],
        "{items:?}"
    );
    // Several segments, none overlapping, in path order.
    let spans: Vec<(u64, u64)> = items
        .iter()
        .map(|it| match it.segment {
            Segment::Steps { first, last } => (first, last),
            ref other => panic!("step segments, got {other:?}"),
        })
        .collect();
    assert!(spans.windows(2).all(|w| w[0].1 < w[1].0), "{spans:?}");
    // The credit is inside the light blue part; the hesitation ramp ends
    // where the robot first moved.
    assert!(spans[2].0 >= toward_start as u64 && spans[2].1 < toward_start as u64 + 30);
    assert!(spans[0].1 >= 44 && spans[0].1 <= 46, "{spans:?}");
    // Without credit style the same faults, no credit.
    let plain = teacher(FeedbackStyle::Corrections).review(&v);
    let items = plain.annotation.expect("annotation").items;
    assert_eq!(items.len(), 5);
    assert!(items.iter().all(|it| it.feedback != Feedback::Credit));
}

#[test]
fn feedback_styles_and_jitter() {
    // Critique style flags the overshoot instead of correcting it.
    let over = view(goal(1.5, 0.0, 0.0), &straight(2.3, 0.6, 20, 0.0));
    let r = teacher(FeedbackStyle::Critique).review(&over);
    let a = r.annotation.expect("annotation");
    assert!(a.items.iter().all(|i| i.feedback == Feedback::Critique));
    // Reset goal has no critique counterpart.
    let off = view(goal(1.5, 1.2, 0.0), &straight(1.5, 0.6, 20, 0.0));
    assert_eq!(
        teacher(FeedbackStyle::Critique).review(&off).annotation,
        None
    );
    // Credit style credits good, weakly supported runs.
    let mut good = view(goal(2.0, 0.0, 0.0), &straight(1.95, 0.6, 20, 0.05));
    for p in &mut good.path[30..50] {
        p.support = Some(SupportClass::LightBlue);
    }
    let r = teacher(FeedbackStyle::CorrectionsAndCredit).review(&good);
    let items = r.annotation.expect("credit").items;
    assert_eq!(items.len(), 1);
    assert_eq!(items[0].feedback, Feedback::Credit);
    assert_eq!(
        items[0].segment,
        Segment::Steps {
            first: 30,
            last: 49
        }
    );
    assert_eq!(
        teacher(FeedbackStyle::Corrections).review(&good).annotation,
        None
    );
    // Jitter moves segment ends by at most the configured steps, seeded.
    let ops = default_operator_set(positioning().as_ref()).expect("operators");
    let jittery = |seed| {
        FeedbackTeacher::new(FeedbackTeacherConfig::default(), &ops, seed)
            .expect("teacher")
            .review(&over)
            .annotation
            .expect("annotation")
            .items[0]
            .segment
    };
    assert_eq!(jittery(5), jittery(5));
    for seed in 0..20 {
        let Segment::Steps { first, last } = jittery(seed) else {
            panic!("step segments");
        };
        assert!(
            (22..=28).contains(&first) && (72..=78).contains(&last),
            "{first} {last}"
        );
    }
}

#[test]
fn feedback_teacher_sees_only_the_review_view() {
    // Two executions with the same path and colours but different policy
    // internals (point ids, critique scales, distances) get the same answer.
    let w = world();
    let demos = support::demonstrations(&w, &baseline_demonstration_goals()[..3], 2);
    let policy = support::fit(support::dataset(&demos));
    let spec = EpisodeSpec::execution(7, baseline_demonstration_goals()[4], 8);
    let bundle = support::bundle(&policy);
    let res = w.run_execution(&spec, &policy, &bundle).expect("runs");
    let mut altered = res.clone();
    for s in &mut altered.steps {
        if let Some(p) = s.prediction.as_mut() {
            p.predicting_point_id ^= 0xdead_beef;
            p.nearest_point_id = 1;
            p.critique_scale += 10.0;
            p.support_distance *= 1.01;
            p.predicting_sq_distance = 0.5;
        }
    }
    let task = positioning();
    let t = FeedbackTeacher::new(
        FeedbackTeacherConfig::default(),
        &default_operator_set(task.as_ref()).expect("ops"),
        4,
    )
    .expect("teacher");
    let a = ReviewView::from_episode(&res, task.as_ref()).expect("view");
    let b = ReviewView::from_episode(&altered, task.as_ref()).expect("view");
    assert_eq!(a, b, "the view holds no policy internals");
    assert_eq!(t.review(&a), t.review(&b));
    // A set without the rules' operators is refused up front.
    let baseline_only = lfd_feedback::OperatorSet::baseline(&task.action_spec()).expect("baseline");
    let e = FeedbackTeacher::new(FeedbackTeacherConfig::default(), &baseline_only, 1)
        .expect_err("missing");
    assert!(e.to_string().contains("reset_goal"), "{e}");
}
