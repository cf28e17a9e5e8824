//! The closed loop at simulation level (issue 12, item 1): execute a fitted
//! LWR policy on a kinematic unicycle at 30 Hz, correct the run with a
//! Table 5.3 operator, add the points, refit, and execute again. It shows
//! that a correction reaches the robot's behaviour under `limits` (the
//! shipped Table 5.3), that operator 6 starts a translation from rest, and
//! how much less the same correction does under `eta` (the declared
//! variant). The bandwidth is fixed (not searched): these are checks of the
//! mechanism, not a study.

mod support;

use lfd_feedback::{
    Annotation, AnnotationFile, ExecutionRef, ExecutionStep, ExecutionTrace, Feedback,
    FeedbackSession, Item, OperatorSet, PredictionInfo, Segment, shipped_operator_set,
};
use lfd_policy::{Dataset, LwrPolicy, PointMeta, SourceKind};
use lfd_task::{CONTROL_PERIOD_S, Positioning, RobotState, Task, TaskContext};
use support::LOG_SHA256;

/// Fixed LWR bandwidth, in the kernel's scaled units.
const BANDWIDTH: f64 = 0.2;

fn goal() -> TaskContext {
    TaskContext::goal_pose(1.5, 0.0, 0.0)
}

/// Adds one demonstration: from `start` (x, y, theta), `n` steps of the
/// action `action(i)`, unicycle kinematics. Ids from `first_id` on.
fn demonstrate(
    data: &mut Dataset,
    start: [f64; 3],
    n: usize,
    action: impl Fn(usize) -> [f64; 2],
    first_id: u64,
) {
    let task = Positioning::new();
    let [mut x, mut y, mut th] = start;
    let mut measured = [0.0, 0.0];
    for i in 0..n {
        let a = action(i);
        let state = RobotState::from_pose(x, y, th, measured[0], measured[1]);
        let z = task.observation(&state, &goal()).expect("valid state");
        data.push(
            PointMeta::new(first_id + i as u64, SourceKind::Demonstration, "demo"),
            &z,
            &a,
        )
        .expect("point");
        x += a[0] * th.cos() * CONTROL_PERIOD_S;
        y += a[0] * th.sin() * CONTROL_PERIOD_S;
        th += a[1] * CONTROL_PERIOD_S;
        measured = a;
    }
}

/// Executes `policy` for `n` steps from the origin; the trace as
/// `lfd apply` sees it.
fn execute(policy: &LwrPolicy, n: usize, episode_id: u64) -> ExecutionTrace {
    let task = Positioning::new();
    let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
    let mut measured = [0.0, 0.0];
    let mut steps = Vec::with_capacity(n);
    for i in 0..n {
        let state = RobotState::from_pose(x, y, th, measured[0], measured[1]);
        let z = task.observation(&state, &goal()).expect("valid state");
        let p = policy.predict(&z).expect("prediction");
        let mut a = p.action.clone();
        task.action_spec().clamp(&mut a);
        steps.push(ExecutionStep {
            step_index: i as u64,
            time_s: i as f64 * CONTROL_PERIOD_S,
            state,
            z,
            a: a.clone(),
            prediction: Some(PredictionInfo {
                predicting_point_id: p.predicting_point_id,
                support_distance: p.support_distance,
                predicting_sq_distance: Some(p.predicting_sq_distance),
                sub_policy: None,
            }),
        });
        x += a[0] * th.cos() * CONTROL_PERIOD_S;
        y += a[0] * th.sin() * CONTROL_PERIOD_S;
        th += a[1] * CONTROL_PERIOD_S;
        measured = [a[0], a[1]];
    }
    ExecutionTrace {
        log_sha256: LOG_SHA256.to_owned(),
        episode_id,
        context: goal(),
        primitive: None,
        steps,
    }
}

/// Final x of a trace's last step (the robot drives along x).
fn final_x(run: &ExecutionTrace) -> f64 {
    let last = run.steps.last().expect("steps");
    let a = &last.a;
    last.state.position_world().x + a[0] * CONTROL_PERIOD_S
}

/// Corrects steps `first..=last` of `run` with `op`/`param` from `set`,
/// adds the points to `data` and refits.
fn correct(
    data: &mut Dataset,
    set: &OperatorSet,
    run: &ExecutionTrace,
    (first, last): (usize, usize),
    op: &str,
    param: Option<&str>,
) -> LwrPolicy {
    let annotation = Annotation {
        teacher: "closed-loop".into(),
        task: Some(Positioning::NAME.into()),
        operator_set: Some(set.name().into()),
        allow_operator_overlap: false,
        execution: ExecutionRef {
            log_sha256: LOG_SHA256.into(),
            episode_id: run.episode_id,
        },
        items: vec![Item {
            segment: Segment::Steps {
                first: first as u64,
                last: last as u64,
            },
            feedback: Feedback::Operator {
                name: op.into(),
                param: param.map(Into::into),
            },
            note: None,
        }],
    };
    let file = AnnotationFile::from_annotation("a.toml", &annotation).expect("valid annotation");
    let mut session =
        FeedbackSession::new(Box::new(Positioning::new()), set.clone()).expect("session");
    let batch = session.apply(&file, run).expect("applies");
    batch.apply_to(data).expect("points added");
    LwrPolicy::fit(data.clone(), BANDWIDTH).expect("fit")
}

/// Table 5.3 with operator 6 mapped as before issue 12 (incremental
/// fractional), to show what the ramp changes.
fn old_operator_6() -> OperatorSet {
    let text = "version = 1\nname = \"old-6\"\nconstraint = \"limits\"\n\n[[operator]]\n\
                name = \"translational_acceleration\"\n\
                children = [{ operator = \"incremental_fractional.v\" }]\n\
                params = [{ name = \"dec\", children = [\"dec\"] }, { name = \"inc\", children = [\"inc\"] }]\n";
    OperatorSet::parse("old-6.toml", text, &Positioning::new().action_spec()).expect("valid")
}

/// A learner that learned to sit at the start (1 s of rest demonstrated
/// there, plus a drive from further on) does not move; "translational
/// acceleration inc" over its 2 s run makes the refitted policy move it.
#[test]
fn a_correction_starts_a_translation_from_rest() {
    let mut base = Dataset::new(3, 2).expect("dims");
    demonstrate(&mut base, [0.0, 0.0, 0.0], 30, |_| [0.0, 0.0], 1);
    demonstrate(&mut base, [0.5, 0.0, 0.0], 60, |_| [0.5, 0.0], 100);
    let policy = LwrPolicy::fit(base.clone(), BANDWIDTH).expect("fit");
    let run = execute(&policy, 60, 1);
    assert!(
        final_x(&run) < 0.01,
        "the learner sits: x = {}",
        final_x(&run)
    );

    let spec = Positioning::new().action_spec();
    let mut moved = Vec::new();
    for set in [
        shipped_operator_set("positioning-table-5-3", &spec).expect("compiles"),
        shipped_operator_set("positioning-table-5-3-eta", &spec).expect("compiles"),
        old_operator_6(),
    ] {
        let mut data = base.clone();
        let refit = correct(
            &mut data,
            &set,
            &run,
            (0, 59),
            "translational_acceleration",
            Some("inc"),
        );
        let after = execute(&refit, 60, 2);
        moved.push((set.name().to_owned(), final_x(&after)));
    }
    let [(_, limits), (_, eta), (_, old)] = [&moved[0], &moved[1], &moved[2]].map(Clone::clone);
    eprintln!("moved in 2 s after one correction: {moved:?}");
    assert!(limits > 0.1, "limits: the ramp starts the robot: {moved:?}");
    assert!(eta > 0.0, "eta: it creeps off: {moved:?}");
    assert!(
        limits > 3.0 * eta,
        "one correction does more under limits: {moved:?}"
    );
    // The old mapping adds points equal to the executed ones (a fractional
    // amount of v = 0 is 0): the robot stays where the uncorrected run did.
    let sat = final_x(&run);
    assert!(
        (old - sat).abs() < 1e-3,
        "incremental fractional leaves the robot at rest: {moved:?}, before {sat}"
    );
}

/// A learner that learned to drive through the goal overshoots it; "stop
/// all motion" from where it passed the goal to the end of the run brings
/// the refitted robot to rest nearer the goal under `limits`, and barely
/// changes it under `eta` (each corrected point is v - 1/30 m/s).
#[test]
fn a_stop_correction_shortens_an_overshoot() {
    let mut base = Dataset::new(3, 2).expect("dims");
    for (k, y0) in [0.0, 0.1, -0.1].into_iter().enumerate() {
        demonstrate(
            &mut base,
            [0.0, y0, 0.0],
            150,
            |_| [0.6, 0.0],
            1 + 1000 * k as u64,
        );
    }
    let policy = LwrPolicy::fit(base.clone(), BANDWIDTH).expect("fit");
    let run = execute(&policy, 150, 1);
    let overshoot = final_x(&run) - 1.5;
    assert!(overshoot > 0.5, "the learner drives through: {overshoot}");
    let past = run
        .steps
        .iter()
        .position(|s| s.state.position_world().x > 1.5)
        .expect("passes the goal");

    let spec = Positioning::new().action_spec();
    let mut after = Vec::new();
    for name in ["positioning-table-5-3", "positioning-table-5-3-eta"] {
        let set = shipped_operator_set(name, &spec).expect("compiles");
        let mut data = base.clone();
        let mut policy = correct(&mut data, &set, &run, (past, 149), "stop_all_motion", None);
        let mut runs = Vec::new();
        // Three rounds of the same advice on each new run's overshoot.
        for round in 0..3u64 {
            let next = execute(&policy, 150, 2 + round);
            runs.push(final_x(&next) - 1.5);
            let Some(past) = next
                .steps
                .iter()
                .position(|s| s.state.position_world().x > 1.5)
            else {
                break;
            };
            policy = correct(&mut data, &set, &next, (past, 149), "stop_all_motion", None);
        }
        after.push((name, runs));
    }
    eprintln!("overshoot {overshoot} m, after rounds: {after:?}");
    let limits = after[0].1.last().copied().expect("runs");
    let eta = after[1].1.last().copied().expect("runs");
    assert!(
        limits < 0.5 * overshoot,
        "limits: stops nearer the goal than {overshoot}: {after:?}"
    );
    assert!(
        eta > 0.8 * overshoot,
        "eta: one reachable step per point changes little: {after:?}"
    );
}
