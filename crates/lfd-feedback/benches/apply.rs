//! Applying feedback at scale, beside a baseline measured in the same run.
//! Run on one core:
//!
//!     taskset -c 0 cargo bench -p lfd-feedback --bench apply
//!
//! Input: a 9,000-step positioning execution (5 minutes at 30 Hz) and one
//! annotation with 300 non-overlapping 30-step items that cycle through
//! critique, credit and every choice of the Table 5.3 operator set, so every
//! step is covered once. Baseline: validating the trace and copying every
//! step's `z` and `a` into a new vector, the least work any implementation
//! that emits one point per step must do.

use std::hint::black_box;
use std::time::Instant;

use lfd_feedback::{
    Annotation, AnnotationFile, ExecutionRef, ExecutionStep, ExecutionTrace, Feedback,
    FeedbackSession, Item, PredictionInfo, Segment, default_operator_set,
};
use lfd_task::{CONTROL_PERIOD_S, Positioning, RobotState, Task, TaskContext};

const STEPS: usize = 9000;
const ITEM_STEPS: usize = 30;
const REPEATS: usize = 20;
const LOG: &str = "27ba4c110e28d18d46d93ef74bbb0fc332cf5ad1f993033bcfbc726573b8eabe";

fn trace(task: &dyn Task) -> ExecutionTrace {
    let context = TaskContext::goal_pose(3.0, 1.0, 0.5);
    let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
    let steps = (0..STEPS)
        .map(|i| {
            let t = i as f64;
            let a = vec![0.5 + 0.3 * (t / 10.0).sin(), 0.4 * (t / 7.0).cos()];
            let state = RobotState::from_pose(x, y, th, a[0], a[1]);
            let z = task.observation(&state, &context).expect("valid");
            x += a[0] * th.cos() * CONTROL_PERIOD_S;
            y += a[0] * th.sin() * CONTROL_PERIOD_S;
            th += a[1] * CONTROL_PERIOD_S;
            ExecutionStep {
                step_index: i as u64,
                time_s: t / 30.0,
                state,
                z,
                a,
                prediction: Some(PredictionInfo {
                    predicting_point_id: (i % 900) as u64,
                    support_distance: 0.02,
                    predicting_sq_distance: None,
                    sub_policy: None,
                }),
            }
        })
        .collect();
    ExecutionTrace {
        log_sha256: LOG.to_owned(),
        episode_id: 0,
        context,
        primitive: None,
        steps,
    }
}

fn annotation(choices: &[Feedback]) -> Annotation {
    let items = (0..STEPS / ITEM_STEPS)
        .map(|k| Item {
            segment: Segment::Steps {
                first: (k * ITEM_STEPS) as u64,
                last: ((k + 1) * ITEM_STEPS - 1) as u64,
            },
            feedback: choices[k % choices.len()].clone(),
            note: None,
        })
        .collect();
    Annotation {
        teacher: "bench".into(),
        task: Some("positioning".into()),
        operator_set: Some("positioning-table-5-3".into()),
        allow_operator_overlap: false,
        execution: ExecutionRef {
            log_sha256: LOG.into(),
            episode_id: 0,
        },
        items,
    }
}

fn best_of<T>(mut f: impl FnMut() -> T) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..REPEATS {
        let t = Instant::now();
        black_box(f());
        best = best.min(t.elapsed().as_secs_f64());
    }
    best
}

fn main() {
    let task = Positioning::new();
    let run = trace(&task);
    let ops = default_operator_set(&task).expect("shipped");
    let mut choices = vec![Feedback::Critique, Feedback::Credit];
    for o in ops.offered() {
        if o.params.is_empty() {
            choices.push(Feedback::Operator {
                name: o.name.clone(),
                param: None,
            });
        }
        for p in &o.params {
            choices.push(Feedback::Operator {
                name: o.name.clone(),
                param: Some(p.clone()),
            });
        }
    }
    let text = annotation(&choices).to_toml();

    let parse_s = best_of(|| AnnotationFile::parse("bench.toml", &text).expect("parses"));
    let file = AnnotationFile::parse("bench.toml", &text).expect("parses");
    let apply_s = best_of(|| {
        let mut session =
            FeedbackSession::new(Box::new(Positioning::new()), ops.clone()).expect("spec");
        session.apply(&file, &run).expect("applies")
    });
    let baseline_s = best_of(|| {
        run.validate(&task).expect("valid");
        run.steps
            .iter()
            .map(|s| (s.z.clone(), s.a.clone()))
            .collect::<Vec<_>>()
    });
    let mut session =
        FeedbackSession::new(Box::new(Positioning::new()), ops.clone()).expect("spec");
    let batch = session.apply(&file, &run).expect("applies");
    println!(
        "annotation: {} items, {} bytes; trace: {STEPS} steps; output: {} points, {} critique updates",
        STEPS / ITEM_STEPS,
        text.len(),
        batch.points.len(),
        batch.critiques.len()
    );
    println!(
        "parse annotation        {:9.3} ms  ({:.1} MB/s)",
        parse_s * 1e3,
        text.len() as f64 / parse_s / 1e6
    );
    println!(
        "apply (session + batch) {:9.3} ms  ({:.2} M steps/s)",
        apply_s * 1e3,
        STEPS as f64 / apply_s / 1e6
    );
    println!(
        "baseline: validate + copy z, a {:9.3} ms  ({:.2} M steps/s); apply / baseline = {:.1}x",
        baseline_s * 1e3,
        STEPS as f64 / baseline_s / 1e6,
        apply_s / baseline_s
    );
}
