//! The shipped operator sets: their mapping of the thesis tables, what each
//! Table 5.3 operator gives under the `limits` and `eta` constraints, and
//! the constraint of each set on every synthesized action (property tests
//! over random executions).

mod support;

use lfd_feedback::{
    ALPHA, Annotation, AnnotationFile, Constraint, ExecutionRef, ExecutionStep, ExecutionTrace,
    Feedback, FeedbackSession, Item, OperatorKind, OperatorSet, PredictionInfo,
    SHIPPED_OPERATOR_SETS, Segment, default_operator_set, shipped_operator_set,
};
use lfd_task::{
    ActionSpec, CONTROL_PERIOD_S, Positioning, RacetrackRanges, Task, TaskContext,
    TrajectoryFollowing,
};
use proptest::prelude::*;
use support::LOG_SHA256;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

/// Every shipped set with a task it is for: each task's default, and the
/// eta variant of Table 5.3 with the task it is meant for.
fn shipped() -> Vec<(Box<dyn Task>, OperatorSet)> {
    let tasks: Vec<Box<dyn Task>> = vec![
        Box::new(Positioning::new()),
        Box::new(Positioning::with_current_action()),
        Box::new(TrajectoryFollowing::new()),
        Box::new(RacetrackRanges::new()),
    ];
    let mut out: Vec<(Box<dyn Task>, OperatorSet)> = tasks
        .into_iter()
        .map(|t| {
            let ops = default_operator_set(t.as_ref()).expect("shipped set compiles");
            (t, ops)
        })
        .collect();
    let task = Positioning::with_current_action();
    let eta = shipped_operator_set("positioning-table-5-3-eta", &task.action_spec())
        .expect("shipped set compiles");
    out.push((Box::new(task), eta));
    out
}

#[test]
fn shipped_sets_state_the_constraint_the_thesis_gives_them() {
    let spec = Positioning::new().action_spec();
    let constraint = |name: &str| {
        shipped_operator_set(name, &spec)
            .expect("compiles")
            .constraint()
    };
    // Both tables were made by hand (thesis lines 1063 and 1152-1153).
    assert_eq!(constraint("positioning-table-5-3"), Constraint::Limits);
    assert_eq!(constraint("trajectory-table-5-1"), Constraint::Limits);
    // The declared second variant keeps eta (thesis 4.2.2.1, 4.2.3).
    assert_eq!(constraint("positioning-table-5-3-eta"), Constraint::Eta);
    // The default for both positioning tasks stays the thesis's table.
    for task in [Positioning::new(), Positioning::with_current_action()] {
        let set = default_operator_set(&task).expect("compiles");
        assert_eq!(set.name(), "positioning-table-5-3");
    }
    // The eta variant offers exactly Table 5.3's operators.
    let names = |name: &str| -> Vec<(Option<u32>, String, Vec<String>)> {
        shipped_operator_set(name, &spec)
            .expect("compiles")
            .offered()
            .into_iter()
            .map(|o| (o.number, o.name, o.params))
            .collect()
    };
    assert_eq!(
        names("positioning-table-5-3"),
        names("positioning-table-5-3-eta")
    );
}

#[test]
fn every_shipped_set_compiles_for_the_action_spec_of_its_task() {
    let spec = Positioning::new().action_spec();
    for s in SHIPPED_OPERATOR_SETS {
        let spec = if s.name == "racetrack-table-6-1" {
            lfd_task::RacetrackCamera::new().action_spec()
        } else if s.name.starts_with("racetrack-") {
            RacetrackRanges::new().action_spec()
        } else {
            spec.clone()
        };
        let set = shipped_operator_set(s.name, &spec).expect("compiles");
        assert_eq!(set.name(), s.name);
        assert!(!set.offered().is_empty());
        assert_eq!(set.file(), s.path);
        assert_eq!(set.file_sha256().len(), 64);
    }
    // Table 7.1 names `dtheta`, which the RMP spec does not have.
    let err = shipped_operator_set("racetrack-table-7-1", &spec)
        .expect_err("no dtheta")
        .to_string();
    assert!(err.contains("dtheta"), "{err}");
}

/// A set's offered operators as (number, label, parameters).
fn numbered_labels(set: &OperatorSet) -> Vec<(Option<u32>, String, Vec<String>)> {
    set.offered()
        .into_iter()
        .map(|o| (o.number, o.label, o.params))
        .collect()
}

/// A thesis table as [`numbered_labels`] gives it.
fn table(rows: &[(u32, &str, &[&str])]) -> Vec<(Option<u32>, String, Vec<String>)> {
    rows.iter()
        .map(|(n, label, params)| {
            (
                Some(*n),
                (*label).to_owned(),
                params.iter().map(|p| (*p).to_owned()).collect(),
            )
        })
        .collect()
}

#[test]
fn table_7_1_operators_as_the_thesis_lists_them() {
    let task = RacetrackRanges::new();
    let set = default_operator_set(&task).expect("compiles");
    assert_eq!(set.name(), "racetrack-table-7-1");
    // Line 1815: made by the principled approach.
    assert_eq!(set.constraint(), Constraint::Eta);
    let static_params: &[&str] = &["dec", "inc", "zero"];
    assert_eq!(
        numbered_labels(&set),
        table(&[
            (0, "Modify heading, static", static_params),
            (1, "Modify linear speed, static", static_params),
            (2, "Curve", &["dec", "inc"]),
        ])
    );
    // One teleop key a point: 0.1 m/s, 0.2 rad/s over a 30 Hz step.
    let exec = vec![vec![0.8, 0.03], vec![0.9, -0.02]];
    let dth = 0.2 * CONTROL_PERIOD_S;
    let out = set
        .correct_actions("heading_static", Some("inc"), &exec)
        .expect("applies");
    assert!(close(out[0][1], 0.03 + dth) && close(out[1][1], -0.02 + dth));
    assert!(close(out[0][0], 0.8) && close(out[1][0], 0.9));
    let out = set
        .correct_actions("speed_static", Some("dec"), &exec)
        .expect("applies");
    assert!(close(out[0][0], 0.7) && close(out[1][0], 0.8));
    // Zero: dtheta may reach 0 in a step; v only 0.6 m/s nearer (eta).
    let out = set
        .correct_actions("heading_static", Some("zero"), &exec)
        .expect("applies");
    assert!(out.iter().all(|a| a[1] == 0.0));
    let out = set
        .correct_actions("speed_static", Some("zero"), &exec)
        .expect("applies");
    assert!(close(out[0][0], 0.2) && close(out[1][0], 0.3));
    // Curve inc: a tighter curve, |dtheta| up a third, v down a third.
    let out = set
        .correct_actions("curve", Some("inc"), &exec)
        .expect("applies");
    assert!(close(out[0][1], 0.04) && close(out[1][1], -0.02 * 4.0 / 3.0));
    assert!(close(out[0][0], 0.8 * 2.0 / 3.0) && close(out[1][0], 0.6));
    let out = set
        .correct_actions("curve", Some("dec"), &exec)
        .expect("applies");
    assert!(close(out[0][1], 0.02) && close(out[0][0], 0.8 * 4.0 / 3.0));
}

#[test]
fn table_6_1_operators_as_the_thesis_lists_them() {
    let task = lfd_task::RacetrackCamera::new();
    let set = default_operator_set(&task).expect("compiles");
    assert_eq!(set.name(), "racetrack-table-6-1");
    // Line 1432: made by the principled approach.
    assert_eq!(set.constraint(), Constraint::Eta);
    let dec_inc: &[&str] = &["dec", "inc"];
    let fractional: &[&str] = &["dec", "inc", "zero"];
    let turn: &[&str] = &["loosen", "tighten"];
    assert_eq!(
        numbered_labels(&set),
        table(&[
            (0, "Modify speed, static (rotational)", &["cw", "ccw"]),
            (1, "Modify speed, static (translational)", dec_inc),
            (2, "Modify speed, fractional (rotational)", fractional),
            (3, "Modify speed, fractional (translational)", fractional),
            (
                4,
                "Modify speed, incremental fractional (rotational)",
                dec_inc
            ),
            (
                5,
                "Modify speed, incremental fractional (translational)",
                dec_inc
            ),
            (6, "Adjust both, fractional", dec_inc),
            (7, "Adjust turn, fractional", turn),
            (8, "Adjust turn, incremental fractional", turn),
        ])
    );
    // (v, omega) executed; static steps are standard_accel * dt = 5/30.
    let exec = vec![vec![1.2, 0.6], vec![0.9, -0.3]];
    let d = 5.0 * CONTROL_PERIOD_S;
    let out = set
        .correct_actions("rot_static", Some("cw"), &exec)
        .expect("applies");
    assert!(close(out[0][1], 0.6 - d) && close(out[1][1], -0.3 - d));
    let out = set
        .correct_actions("tr_static", Some("inc"), &exec)
        .expect("applies");
    assert!(close(out[0][0], 1.2 + d) && close(out[1][0], 0.9 + d));
    // Tighten: |omega| up a third, v down a third, each within eta = 1/3
    // of the executed value (1.2 m/s may drop to 0.867 only).
    let eta = 10.0 * CONTROL_PERIOD_S;
    let out = set
        .correct_actions("adjust_turn", Some("tighten"), &exec)
        .expect("applies");
    assert!(close(out[0][1], 0.8) && close(out[1][1], -0.4), "{out:?}");
    assert!(
        close(out[0][0], 1.2 - eta) && close(out[1][0], 0.6),
        "{out:?}"
    );
    // Fractional inc on 1.2 m/s would be +0.4: eta holds it to +1/3.
    let out = set
        .correct_actions("tr_fractional", Some("inc"), &exec)
        .expect("applies");
    assert!(close(out[0][0], 1.2 + eta), "{out:?}");
    assert!(close(out[1][0], 1.2), "{out:?}");
    let out = set
        .correct_actions("adjust_both", Some("dec"), &exec)
        .expect("applies");
    assert!(
        close(out[0][0], 1.2 - eta) && close(out[0][1], 0.4),
        "{out:?}"
    );
}

#[test]
fn table_5_1_operators_as_the_thesis_lists_them() {
    let set = shipped_operator_set(
        "trajectory-table-5-1",
        &TrajectoryFollowing::new().action_spec(),
    )
    .expect("compiles");
    let offered = set.offered();
    let listed: Vec<(Option<u32>, &str, Vec<&str>)> = offered
        .iter()
        .map(|o| {
            (
                o.number,
                o.name.as_str(),
                o.params.iter().map(String::as_str).collect(),
            )
        })
        .collect();
    assert_eq!(
        listed,
        vec![
            (Some(0), "rot_static_small", vec!["cw", "ccw"]),
            (Some(1), "rot_static_large", vec!["cw", "ccw"]),
            (Some(2), "tr_static_small", vec!["dec", "inc"]),
            (Some(3), "tr_static_large", vec!["dec", "inc"]),
        ]
    );
    let exec = vec![vec![0.3, 0.2]; 5];
    let delta = set.delta();
    let apply = |op: &str, p: &str| set.correct_actions(op, Some(p), &exec).expect("ok");
    assert!(
        apply("rot_static_small", "ccw")
            .iter()
            .all(|a| close(a[1], 0.2 + delta[1]))
    );
    assert!(
        apply("rot_static_small", "cw")
            .iter()
            .all(|a| close(a[1], 0.2 - delta[1]))
    );
    assert!(
        apply("rot_static_large", "cw")
            .iter()
            .all(|a| close(a[1], 0.2 - 2.0 * delta[1]))
    );
    assert!(
        apply("tr_static_small", "inc")
            .iter()
            .all(|a| close(a[0], 0.3 + delta[0]))
    );
    assert!(
        apply("tr_static_large", "dec")
            .iter()
            .all(|a| close(a[0], 0.3 - 2.0 * delta[0]))
    );
}

#[test]
fn table_5_3_operators_as_the_thesis_lists_them() {
    let set = shipped_operator_set("positioning-table-5-3", &Positioning::new().action_spec())
        .expect("compiles");
    let offered = set.offered();
    let listed: Vec<(Option<u32>, &str, Vec<&str>)> = offered
        .iter()
        .map(|o| {
            (
                o.number,
                o.name.as_str(),
                o.params.iter().map(String::as_str).collect(),
            )
        })
        .collect();
    assert_eq!(
        listed,
        vec![
            (Some(0), "reset_goal", vec![]),
            (Some(1), "no_turning", vec![]),
            (Some(2), "start_turning", vec!["cw", "ccw"]),
            (Some(3), "smooth_rotational_speed", vec!["dec", "inc"]),
            (Some(4), "no_translation", vec![]),
            (Some(5), "smooth_translational_speed", vec!["dec", "inc"]),
            (Some(6), "translational_acceleration", vec!["dec", "inc"]),
            (Some(7), "turn_tightness", vec!["less", "more"]),
            (Some(8), "stop_all_motion", vec![]),
        ]
    );
    assert_eq!(offered[0].kind, OperatorKind::ObservationModifying);
    assert!(
        offered[1..]
            .iter()
            .all(|o| o.kind == OperatorKind::ActionModifying)
    );

    // Small executed values (the results would be the same under eta).
    let exec = vec![vec![0.03, 0.06]; 4];
    let d = set.delta();
    let run = |op: &str, p: Option<&str>| set.correct_actions(op, p, &exec).expect("ok");
    let all = |out: Vec<Vec<f64>>, f: &dyn Fn(usize, &[f64]) -> bool| {
        out.iter().enumerate().all(|(i, a)| f(i, a))
    };
    assert!(all(run("no_turning", None), &|_, a| a == [0.03, 0.0]));
    assert!(all(run("no_translation", None), &|_, a| a == [0.0, 0.06]));
    assert!(all(run("stop_all_motion", None), &|_, a| a == [0.0, 0.0]));
    assert!(all(run("start_turning", Some("ccw")), &|_, a| close(
        a[1],
        0.06 + d[1]
    )));
    assert!(all(run("start_turning", Some("cw")), &|_, a| close(
        a[1],
        0.06 - d[1]
    )));
    assert!(all(run("smooth_rotational_speed", Some("dec")), &|_, a| {
        close(a[1], 0.06 * (1.0 - ALPHA)) && a[0] == 0.03
    }));
    assert!(all(
        run("smooth_translational_speed", Some("inc")),
        &|_, a| { close(a[0], 0.03 * (1.0 + ALPHA)) && a[1] == 0.06 }
    ));
    assert!(all(
        run("translational_acceleration", Some("inc")),
        &|i, a| { close(a[0], 0.03 + (i + 1) as f64 * d[0]) && a[1] == 0.06 }
    ));
    assert!(all(run("turn_tightness", Some("more")), &|_, a| {
        close(a[1], 0.06 * (1.0 + ALPHA)) && close(a[0], 0.03 * (1.0 - ALPHA))
    }));
    assert!(all(run("turn_tightness", Some("less")), &|_, a| {
        close(a[1], 0.06 * (1.0 - ALPHA)) && close(a[0], 0.03 * (1.0 + ALPHA))
    }));
    assert!(set.correct_actions("reset_goal", None, &exec).is_err());
}

/// `(operator, parameter)` for every choice a set offers.
fn choices(set: &OperatorSet) -> Vec<(String, Option<String>, OperatorKind)> {
    let mut out = Vec::new();
    for o in set.offered() {
        if o.params.is_empty() {
            out.push((o.name.clone(), None, o.kind));
        }
        for p in &o.params {
            out.push((o.name.clone(), Some(p.clone()), o.kind));
        }
    }
    out
}

/// `out` obeys `constraint` for the executed action `executed`: inside the
/// limits, and within eta of `executed` under [`Constraint::Eta`].
fn within(
    spec: &ActionSpec,
    constraint: Constraint,
    executed: &[f64],
    out: &[f64],
) -> Result<(), TestCaseError> {
    prop_assert_eq!(out.len(), spec.dims.len());
    for ((v, e), d) in out.iter().zip(executed).zip(&spec.dims) {
        let eta = match constraint {
            Constraint::Eta => d.max_accel * spec.control_period_s,
            Constraint::Limits => f64::INFINITY,
        };
        prop_assert!(v.is_finite());
        prop_assert!(
            *v >= e - eta && *v <= e + eta,
            "{} = {} not within {} of {}",
            d.name,
            v,
            eta,
            e
        );
        prop_assert!(
            *v >= d.min && *v <= d.max,
            "{} = {} outside [{}, {}]",
            d.name,
            v,
            d.min,
            d.max
        );
    }
    Ok(())
}

/// Executed actions anywhere inside the limits.
fn arb_actions(
    spec: &ActionSpec,
    len: std::ops::Range<usize>,
) -> impl Strategy<Value = Vec<Vec<f64>>> + use<> {
    let dims: Vec<(f64, f64)> = spec.dims.iter().map(|d| (d.min, d.max)).collect();
    let one = dims
        .into_iter()
        .map(|(lo, hi)| prop_oneof![3 => lo..=hi, 1 => Just(lo), 1 => Just(hi), 1 => Just(0.0)])
        .collect::<Vec<_>>();
    proptest::collection::vec(one, len)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn every_synthesized_action_obeys_its_sets_constraint(
        executed in arb_actions(&Positioning::new().action_spec(), 1..60),
    ) {
        for (_, set) in shipped() {
            let spec = set.action_spec().clone();
            // An execution within this set's task's limits.
            let executed: Vec<Vec<f64>> = executed
                .iter()
                .map(|a| a.iter().zip(&spec.dims).map(|(x, d)| x.clamp(d.min, d.max)).collect())
                .collect();
            for (op, param, kind) in choices(&set) {
                if kind != OperatorKind::ActionModifying {
                    continue;
                }
                let out = set.correct_actions(&op, param.as_deref(), &executed)
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
                prop_assert_eq!(out.len(), executed.len());
                for (o, e) in out.iter().zip(&executed) {
                    within(&spec, set.constraint(), e, o)?;
                }
            }
        }
    }

    #[test]
    fn baseline_signs_move_the_value_the_way_they_say(
        executed in arb_actions(&Positioning::new().action_spec(), 1..30),
    ) {
        let set = OperatorSet::baseline(&Positioning::new().action_spec()).expect("valid");
        for (d, dim) in ["v", "omega"].iter().enumerate() {
            let inc = set.correct_actions(&format!("static.{dim}"), Some("inc"), &executed).expect("ok");
            let dec = set.correct_actions(&format!("static.{dim}"), Some("dec"), &executed).expect("ok");
            let shrink = set.correct_actions(&format!("fractional.{dim}"), Some("dec"), &executed).expect("ok");
            for i in 0..executed.len() {
                let e = executed[i][d];
                prop_assert!(inc[i][d] >= e && dec[i][d] <= e);
                prop_assert!(shrink[i][d].abs() <= e.abs() && shrink[i][d] * e >= 0.0);
            }
        }
    }
}

/// A random execution of `task`: random start, random in-limit actions.
fn arb_trace(task_index: usize) -> impl Strategy<Value = ExecutionTrace> {
    let spec = Positioning::new().action_spec();
    (
        (-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0),
        (-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0),
        arb_actions(&spec, 2..50),
    )
        .prop_map(move |(start, goal, actions)| {
            let (mut x, mut y, mut th) = start;
            let task = task_for(task_index);
            let context = if task_index == 2 {
                TaskContext::none()
            } else {
                TaskContext::goal_pose(goal.0, goal.1, goal.2)
            };
            let mut steps = Vec::new();
            let mut measured = [0.0, 0.0];
            for (i, a) in actions.iter().enumerate() {
                let s = ExecutionStep::from_pose(
                    i as u64,
                    i as f64 / 30.0,
                    [x, y, th],
                    measured[0],
                    measured[1],
                    Vec::new(),
                    a.clone(),
                    Some(PredictionInfo {
                        predicting_point_id: 7,
                        support_distance: 0.1,
                        predicting_sq_distance: None,
                        sub_policy: None,
                    }),
                );
                let z = task.observation(&s.state, &context).expect("finite state");
                steps.push(ExecutionStep { z, ..s });
                x += a[0] * th.cos() * CONTROL_PERIOD_S;
                y += a[0] * th.sin() * CONTROL_PERIOD_S;
                th += a[1] * CONTROL_PERIOD_S;
                measured = [a[0], a[1]];
            }
            ExecutionTrace {
                log_sha256: LOG_SHA256.to_owned(),
                episode_id: 1,
                context,
                primitive: None,
                steps,
            }
        })
}

fn task_for(index: usize) -> Box<dyn Task> {
    match index {
        0 => Box::new(Positioning::new()),
        1 => Box::new(Positioning::with_current_action()),
        _ => Box::new(TrajectoryFollowing::new()),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn corrections_applied_to_random_traces_hold_the_sets_constraint(
        (task_index, run, choice, a, b) in (0usize..3).prop_flat_map(|t| {
            (Just(t), arb_trace(t), 0usize..64, 0.0f64..1.0, 0.0f64..1.0)
        }),
    ) {
        let task = task_for(task_index);
        let set = default_operator_set(task.as_ref()).expect("compiles");
        let spec = set.action_spec().clone();
        let constraint = set.constraint();
        let all = choices(&set);
        let (op, param, kind) = all[choice % all.len()].clone();
        let n = run.steps.len();
        let (mut lo, mut hi) = ((a * n as f64) as usize, (b * n as f64) as usize);
        if lo > hi { std::mem::swap(&mut lo, &mut hi); }
        let hi = hi.min(n - 1);
        let lo = lo.min(hi);
        let annotation = Annotation {
            teacher: "prop".into(),
            task: Some(task.name().into()),
            operator_set: Some(set.name().into()),
            allow_operator_overlap: false,
            execution: ExecutionRef { log_sha256: LOG_SHA256.into(), episode_id: 1 },
            items: vec![Item {
                segment: Segment::Steps { first: lo as u64, last: hi as u64 },
                feedback: Feedback::Operator { name: op.clone(), param: param.clone() },
                note: None,
            }],
        };
        let file = AnnotationFile::from_annotation("p.toml", &annotation)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut session = FeedbackSession::new(task_for(task_index), set)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        let batch = session.apply(&file, &run).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(batch.points.len(), hi - lo + 1);
        for p in &batch.points {
            let step = &run.steps[p.origin.step_index as usize];
            within(&spec, constraint, &step.a, &p.action)?;
            prop_assert!(p.observation.iter().all(|v| v.is_finite()));
            match kind {
                OperatorKind::ActionModifying => prop_assert_eq!(&p.observation, &step.z),
                OperatorKind::ObservationModifying => prop_assert_eq!(&p.action, &step.a),
            }
        }
        // Applying it again in the same session is an error, not a duplicate.
        prop_assert!(session.apply(&file, &run).is_err());
    }
}

/// Every Table 5.3 action operator on a concrete segment driven at
/// v = 0.8 m/s, omega = 0.5 rad/s (4 steps), under `limits` (the shipped
/// table) and `eta` (the declared variant). RMP teaching spec: delta_v =
/// 0.5/30, delta_omega = 1.5/30, eta_v = 1/30, eta_omega = 0.1.
#[test]
fn table_5_3_operators_under_limits_and_eta_on_a_moving_robot() {
    let spec = Positioning::new().action_spec();
    let limits = shipped_operator_set("positioning-table-5-3", &spec).expect("compiles");
    let eta = shipped_operator_set("positioning-table-5-3-eta", &spec).expect("compiles");
    let (dw, ev, ew) = (1.5 / 30.0, 1.0 / 30.0, 0.1);
    let (v, w) = (0.8, 0.5);
    let exec = vec![vec![v, w]; 4];
    type Want = fn(usize) -> [f64; 2];
    /// Operator, parameter, want under limits, want under eta (every step).
    type Case<'a> = (&'a str, Option<&'a str>, [f64; 2], [f64; 2]);
    let cases: Vec<Case> = vec![
        ("no_turning", None, [v, 0.0], [v, w - ew]),
        ("no_translation", None, [0.0, w], [v - ev, w]),
        ("stop_all_motion", None, [0.0, 0.0], [v - ev, w - ew]),
        ("start_turning", Some("ccw"), [v, w + dw], [v, w + dw]),
        ("start_turning", Some("cw"), [v, w - dw], [v, w - dw]),
        (
            "smooth_rotational_speed",
            Some("dec"),
            [v, w * 2.0 / 3.0],
            [v, w - ew],
        ),
        (
            "smooth_rotational_speed",
            Some("inc"),
            [v, w * 4.0 / 3.0],
            [v, w + ew],
        ),
        (
            "smooth_translational_speed",
            Some("dec"),
            [v * 2.0 / 3.0, w],
            [v - ev, w],
        ),
        (
            "smooth_translational_speed",
            Some("inc"),
            [v * 4.0 / 3.0, w],
            [v + ev, w],
        ),
        (
            "turn_tightness",
            Some("more"),
            [v * 2.0 / 3.0, w * 4.0 / 3.0],
            [v - ev, w + ew],
        ),
        (
            "turn_tightness",
            Some("less"),
            [v * 4.0 / 3.0, w * 2.0 / 3.0],
            [v + ev, w - ew],
        ),
    ];
    for (op, p, want_limits, want_eta) in cases {
        for (set, want) in [(&limits, want_limits), (&eta, want_eta)] {
            let out = set.correct_actions(op, p, &exec).expect("ok");
            assert!(
                out.iter()
                    .all(|a| close(a[0], want[0]) && close(a[1], want[1])),
                "{op} {p:?} under {:?}: {out:?}, want {want:?}",
                set.constraint()
            );
        }
    }
    // "Stop all motion" under limits is exactly zero, not merely close.
    let out = limits
        .correct_actions("stop_all_motion", None, &exec)
        .expect("ok");
    assert!(out.iter().all(|a| a[0] == 0.0 && a[1] == 0.0), "{out:?}");
    // Operator 6 ramps at the standard acceleration: i * delta_v at step i.
    let ramps: [(&OperatorSet, &str, Want); 4] = [
        (&limits, "inc", |i| [0.8 + (i + 1) as f64 * 0.5 / 30.0, 0.5]),
        (&limits, "dec", |i| [0.8 - (i + 1) as f64 * 0.5 / 30.0, 0.5]),
        (&eta, "inc", |i| {
            [0.8 + (0.5 / 30.0 * (i + 1) as f64).min(1.0 / 30.0), 0.5]
        }),
        (&eta, "dec", |i| {
            [0.8 - (0.5 / 30.0 * (i + 1) as f64).min(1.0 / 30.0), 0.5]
        }),
    ];
    for (set, p, want) in ramps {
        let out = set
            .correct_actions("translational_acceleration", Some(p), &exec)
            .expect("ok");
        for (i, a) in out.iter().enumerate() {
            let w = want(i);
            assert!(
                close(a[0], w[0]) && close(a[1], w[1]),
                "{p} under {:?}, step {i}: {a:?}, want {w:?}",
                set.constraint()
            );
        }
    }
}

/// From rest (3 s at v = 0, omega = 0), "translational acceleration inc"
/// starts a translation: v_i = i * delta_v up to the speed limit under
/// `limits`; one reachable step (delta_v, then eta_v) under `eta`. Nothing
/// else of the table moves a zero v, and "dec" keeps it at rest.
#[test]
fn table_5_3_starts_a_translation_from_rest() {
    let spec = Positioning::new().action_spec();
    let limits = shipped_operator_set("positioning-table-5-3", &spec).expect("compiles");
    let eta = shipped_operator_set("positioning-table-5-3-eta", &spec).expect("compiles");
    let dv = 0.5 / 30.0;
    let rest = vec![vec![0.0, 0.0]; 90];
    let out = limits
        .correct_actions("translational_acceleration", Some("inc"), &rest)
        .expect("ok");
    for (i, a) in out.iter().enumerate() {
        let want = ((i + 1) as f64 * dv).min(1.2);
        assert!(
            close(a[0], want) && a[1] == 0.0,
            "step {i}: {a:?}, want {want}"
        );
    }
    assert!(
        close(out[29][0], 0.5),
        "after 1 s at 0.5 m/s^2: {:?}",
        out[29]
    );
    assert_eq!(out[89][0], 1.2, "held to the speed limit");
    let out = eta
        .correct_actions("translational_acceleration", Some("inc"), &rest)
        .expect("ok");
    assert!(close(out[0][0], dv));
    assert!(
        out[1..].iter().all(|a| close(a[0], 1.0 / 30.0)),
        "{:?}",
        &out[..3]
    );
    for set in [&limits, &eta] {
        let out = set
            .correct_actions("translational_acceleration", Some("dec"), &rest)
            .expect("ok");
        assert!(out.iter().all(|a| a[0] == 0.0), "dec never reverses");
        for (op, p) in [
            ("smooth_translational_speed", Some("inc")),
            ("turn_tightness", Some("less")),
        ] {
            let out = set.correct_actions(op, p, &rest).expect("ok");
            assert!(
                out.iter().all(|a| a[0] == 0.0),
                "{op}: fractional of 0 is 0"
            );
        }
    }
}
