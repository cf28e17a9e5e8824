//! Shared helpers of the integration tests: synthetic executions.

#![allow(dead_code)]

use lfd_feedback::{ExecutionStep, ExecutionTrace, PredictionInfo};
use lfd_task::{CONTROL_PERIOD_S, RobotState, Task, TaskContext};

/// SHA-256 of the bytes `example log`: the "log" the example annotations name.
pub const LOG_SHA256: &str = "27ba4c110e28d18d46d93ef74bbb0fc332cf5ad1f993033bcfbc726573b8eabe";
/// SHA-256 of `other log`.
pub const OTHER_LOG_SHA256: &str =
    "c32dd399b7ce192d2f65a7e5ff052da5e99563588b6cccba4b1430828367b790";

/// Ids of the demonstration points the synthetic predictions name.
pub const DEMO_IDS: [u64; 7] = [1000, 1001, 1002, 1003, 1004, 1005, 1006];

/// Commanded action at step `i` of the synthetic run: smooth, inside the
/// RMP teaching limits (|v| <= 1.2, |omega| <= 1.5).
pub fn action_at(i: usize) -> [f64; 2] {
    let t = i as f64;
    [0.5 + 0.3 * (t / 10.0).sin(), 0.4 * (t / 7.0).cos()]
}

/// An `n`-step execution of `task` towards the goal (3, 1, 0.5): unicycle
/// kinematics from the origin, step `i` at time `i / 30` s, every step
/// predicted (ids from [`DEMO_IDS`], alternately with and without `l_t`).
pub fn trace(task: &dyn Task, n: usize, context: TaskContext) -> ExecutionTrace {
    let (mut x, mut y, mut theta) = (0.0f64, 0.0f64, 0.0f64);
    let mut steps = Vec::with_capacity(n);
    let mut measured = [0.0, 0.0];
    for i in 0..n {
        let a = action_at(i);
        let state = RobotState::from_pose(x, y, theta, measured[0], measured[1]);
        let z = task
            .observation(&state, &context)
            .expect("synthetic state is valid");
        let prediction = PredictionInfo {
            predicting_point_id: DEMO_IDS[i % DEMO_IDS.len()],
            support_distance: 0.01 * (1 + i % 5) as f64,
            predicting_sq_distance: (i % 2 == 0).then_some(0.002 * (1 + i % 3) as f64),
            sub_policy: None,
        };
        steps.push(ExecutionStep {
            step_index: i as u64,
            time_s: i as f64 / 30.0,
            state,
            z,
            a: a.to_vec(),
            prediction: Some(prediction),
        });
        x += a[0] * theta.cos() * CONTROL_PERIOD_S;
        y += a[0] * theta.sin() * CONTROL_PERIOD_S;
        theta += a[1] * CONTROL_PERIOD_S;
        measured = a;
    }
    ExecutionTrace {
        log_sha256: LOG_SHA256.to_owned(),
        episode_id: 0,
        context,
        primitive: None,
        steps,
    }
}

/// The positioning goal the examples use.
pub fn goal() -> TaskContext {
    TaskContext::goal_pose(3.0, 1.0, 0.5)
}
