//! Properties of the trajectory-following study's figures
//! (`TrajectoryFollowing::{precision_m2, point_turn_spans, point_turns}`),
//! on random traces, through the crate's public API.

use lfd_task::{RobotState, TaskContext, TraceStep, Trajectory, TrajectoryFollowing};
use proptest::prelude::*;

fn trace_of(rows: &[(f64, f64, f64, f64)]) -> Vec<TraceStep> {
    rows.iter()
        .enumerate()
        .map(|(i, &(x, y, v, w))| TraceStep {
            time_s: i as f64 / 30.0,
            world_from_robot: RobotState::from_pose(x, y, 0.0, v, w).world_from_robot,
            v_mps: v,
            omega_radps: w,
        })
        .collect()
}

/// Speeds that are often on the spot, often not, and sometimes near the
/// thresholds.
fn speed() -> impl Strategy<Value = (f64, f64)> {
    prop_oneof![
        (0.0..0.049f64, 0.11..1.5f64),
        (0.0..0.049f64, -1.5..-0.11f64),
        (0.06..1.2f64, -1.5..1.5f64),
        (0.0..0.1f64, -0.2..0.2f64),
    ]
}

proptest! {
    #[test]
    fn point_turn_spans_are_ordered_long_runs_of_turning_on_the_spot(
        runs in prop::collection::vec((speed(), 1usize..25), 0..30)
    ) {
        let mut rows = Vec::new();
        for ((v, w), n) in runs {
            rows.extend(std::iter::repeat_n((0.0, 0.0, v, w), n));
        }
        let trace = trace_of(&rows);
        let spans = TrajectoryFollowing::point_turn_spans(&trace);
        prop_assert_eq!(TrajectoryFollowing::point_turns(&trace), spans.len());
        let mut end = 0;
        for s in &spans {
            // Ordered, disjoint, more than a gap apart, long enough.
            prop_assert!(s.start >= end);
            prop_assert!(s.end <= trace.len());
            prop_assert!(s.len() >= TrajectoryFollowing::POINT_TURN_MIN_STEPS);
            if end > 0 {
                prop_assert!(s.start - end > TrajectoryFollowing::POINT_TURN_MAX_GAP_STEPS);
            }
            // Starts and ends turning on the spot, with no longer gap inside.
            prop_assert!(TrajectoryFollowing::turns_on_the_spot(&trace[s.start]));
            prop_assert!(TrajectoryFollowing::turns_on_the_spot(&trace[s.end - 1]));
            let mut gap = 0;
            for step in &trace[s.clone()] {
                gap = if TrajectoryFollowing::turns_on_the_spot(step) { 0 } else { gap + 1 };
                prop_assert!(gap <= TrajectoryFollowing::POINT_TURN_MAX_GAP_STEPS);
            }
            end = s.end;
        }
        // Every long enough unbroken run of on-the-spot steps is inside a span.
        let mut run = 0;
        for (i, step) in trace.iter().enumerate() {
            run = if TrajectoryFollowing::turns_on_the_spot(step) { run + 1 } else { 0 };
            if run >= TrajectoryFollowing::POINT_TURN_MIN_STEPS {
                prop_assert!(spans.iter().any(|s| s.contains(&i)), "step {} uncovered", i);
            }
        }
    }

    #[test]
    fn precision_is_the_mean_square_of_the_distances(
        points in prop::collection::vec((-1.0..5.0f64, -2.0..2.0f64), 1..60)
    ) {
        let path = Trajectory::study_sinusoid();
        let rows: Vec<_> = points.iter().map(|&(x, y)| (x, y, 0.0, 0.0)).collect();
        let trace = trace_of(&rows);
        let p = TrajectoryFollowing::precision_m2(&path, &trace).expect("finite");
        let mean = points
            .iter()
            .map(|&(x, y)| path.distance_to(&nalgebra::Point2::new(x, y)).powi(2))
            .sum::<f64>()
            / points.len() as f64;
        prop_assert!(p >= 0.0);
        prop_assert!((p - mean).abs() <= 1e-12 * mean.max(1.0));
        // The task's metrics report the same figure.
        let m = lfd_task::Task::metrics(
            &TrajectoryFollowing::new(),
            &trace,
            &TaskContext::trajectory(path.clone()),
        )
        .expect("metrics");
        prop_assert_eq!(m.get("precision_m2"), Some(p));
    }
}
