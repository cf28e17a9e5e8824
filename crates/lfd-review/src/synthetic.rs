//! Synthetic executions of any length, for the page's responsiveness
//! measurements and browser tests: a steps dataset (Parquet, as `lfd
//! convert` writes them) of one `positioning` execution whose recorded
//! support distances rise and fall so that all three colours appear under
//! the recorded-thresholds rule, and whose sub-policy follows the turn
//! direction (`left` / `right`), like a scaffolded policy's. With a policy
//! summary ([`write_execution_of`]) the manifest records it as the log's
//! `lfd.run` policy would be, and the steps name its sub-policies in turn
//! (three seconds each; a `dwl` policy also records a draw per step). Not a
//! simulation: poses are integrated from a fixed smooth command.

use std::path::Path;

use lfd_dataset::{
    ActionSource, Dim, EpisodeInfo, EpisodeKind, InputLog, Manifest, PolicyStep, Resampling,
    SCHEMA_VERSION, Software, StatusSample, Step, StepsWriter, TABLE_KIND, TaskInfo,
};
use lfd_feedback::sha256_hex;
use lfd_task::{RobotState, TaskContext, task_by_name};

use crate::Error;

/// Start of the synthetic episode, ns (2026-01-01T00:00:00Z).
const START_NS: u64 = 1_767_225_600_000_000_000;

/// The command at time `t_s`: a meandering drive.
pub fn command(t_s: f64) -> [f64; 2] {
    let v = 0.45 + 0.15 * (t_s / 7.0).sin();
    let w = 0.55 * (t_s / 5.0).sin() + 0.25 * (t_s / 13.0).sin();
    [v, w]
}

/// Recorded support distance at step `i`: low, with smooth bumps that reach
/// dark and light blue under the execution's own Poisson thresholds.
pub fn support_distance(i: usize) -> f64 {
    let t = i as f64 / 30.0;
    let bump = ((t / 9.0).sin().max(0.0)).powi(6);
    0.25 + 0.05 * ((i % 11) as f64) + 5.0 * bump
}

/// The log hash recorded for a synthetic execution of `points` steps.
pub fn log_sha256(points: usize) -> String {
    sha256_hex(format!("lfd-review synthetic execution, {points} steps").as_bytes())
}

/// Writes a synthetic execution of `points` steps to `path` (temporary
/// name, then rename, by the dataset writer). Returns the log hash its
/// manifest records.
pub fn write_execution(path: &Path, points: usize) -> Result<String, Error> {
    write_execution_of(path, points, None)
}

/// [`write_execution`] of a policy: `policy` is a policy summary's JSON
/// (`lfd_policy::PolicySummary`), recorded in the manifest's input;
/// step `i` names its sub-policy `(i / 90) % n`.
pub fn write_execution_of(
    path: &Path,
    points: usize,
    policy: Option<&serde_json::Value>,
) -> Result<String, Error> {
    write_execution_with(path, points, policy, None)
}

/// [`write_execution_of`] where a teacher took over for steps
/// `first..=last` of `takeover`: those rows have `action_source` `teleop`
/// and no prediction, as `lfd convert` writes a takeover.
pub fn write_execution_with(
    path: &Path,
    points: usize,
    policy: Option<&serde_json::Value>,
    takeover: Option<(usize, usize)>,
) -> Result<String, Error> {
    let names: Vec<String> = policy
        .and_then(|p| p.get("sub_policies"))
        .and_then(serde_json::Value::as_array)
        .map(|subs| {
            subs.iter()
                .filter_map(|s| s.get("name").and_then(serde_json::Value::as_str))
                .map(str::to_owned)
                .collect()
        })
        .unwrap_or_default();
    let dwl = policy
        .and_then(|p| p.get("kind"))
        .and_then(serde_json::Value::as_str)
        == Some("dwl");
    let task = task_by_name("positioning").map_err(|source| Error::Task {
        path: path.to_path_buf(),
        source,
    })?;
    let dt = task.action_spec().control_period_s;
    let dt_ns = (dt * 1e9).round() as u64;
    // Integrate the whole run first, so the goal can be its end.
    let mut poses = Vec::with_capacity(points);
    let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..points {
        let [v, w] = command(i as f64 * dt);
        poses.push(([x, y, th], [v, w]));
        x += v * th.cos() * dt;
        y += v * th.sin() * dt;
        th += w * dt;
    }
    let goal = [x, y, th];
    let ctx = TaskContext::goal_pose(goal[0], goal[1], goal[2]);
    let obs_dim = task.obs_dim();
    let mut writer = StepsWriter::create(path, obs_dim, 2)?;
    let episode = EpisodeInfo {
        episode_id: 0,
        kind: EpisodeKind::Execution,
        task: task.name().to_owned(),
        goal: Some(goal),
        teacher: None,
        primitive: None,
        start_ns: START_NS,
    };
    for (i, (pose, a)) in poses.iter().enumerate() {
        let time_ns = START_NS + i as u64 * dt_ns;
        let state = RobotState::from_pose(pose[0], pose[1], pose[2], a[0], a[1]);
        let z = task
            .observation(&state, &ctx)
            .map_err(|source| Error::Task {
                path: path.to_path_buf(),
                source,
            })?;
        let d = support_distance(i);
        let taken_over = takeover.is_some_and(|(first, last)| (first..=last).contains(&i));
        let step = Step {
            segment: 0,
            step_index: i as u64,
            time_ns,
            status: StatusSample {
                time_ns,
                x_m: pose[0],
                y_m: pose[1],
                theta_rad: pose[2],
                v_mps: a[0],
                omega_radps: a[1],
                ball_robot_m: None,
                ranges: None,
                border_cubic: None,
            },
            action: Some((
                *a,
                if taken_over {
                    ActionSource::Teleop
                } else {
                    ActionSource::Policy
                },
                time_ns,
            )),
            policy: Some(if taken_over {
                PolicyStep {
                    time_ns,
                    a: Some(*a),
                    takeover_since_ns: Some(START_NS),
                    ..PolicyStep::default()
                }
            } else {
                PolicyStep {
                    time_ns,
                    a: Some(*a),
                    support_distance: Some(d),
                    predicting_point_id: Some((i % 997) as i64),
                    predicting_sq_distance: Some(d * d),
                    critique_scale: Some(1.0),
                    sub_policy: Some(if names.is_empty() {
                        if a[1] >= 0.0 { "left" } else { "right" }.to_owned()
                    } else {
                        names[(i / 90) % names.len()].clone()
                    }),
                    selection_probability: Some(if dwl {
                        1.0 / names.len().max(1) as f64
                    } else {
                        1.0
                    }),
                    selection_draw: dwl.then(|| ((i * 37) % 100) as f64 / 100.0),
                    support_class: None,
                    takeover_since_ns: None,
                }
            }),
        };
        writer.push(0, &episode, &step, &z)?;
    }
    let sha = log_sha256(points);
    let dims = |names: Vec<(String, String)>| -> Vec<Dim> {
        names
            .into_iter()
            .map(|(name, unit)| Dim { name, unit })
            .collect()
    };
    let manifest = Manifest {
        table_kind: TABLE_KIND.to_owned(),
        schema_version: SCHEMA_VERSION,
        software: Software::this_build(),
        task: TaskInfo {
            name: task.name().to_owned(),
            version: task.version(),
            observation: dims(
                task.observation_spec()
                    .dims
                    .iter()
                    .map(|d| (d.name.clone(), d.unit.clone()))
                    .collect(),
            ),
            action: dims(
                task.action_spec()
                    .dims
                    .iter()
                    .map(|d| (d.name.clone(), d.unit.clone()))
                    .collect(),
            ),
        },
        resampling: Resampling {
            rate_hz: 1.0 / dt,
            max_gap_cycles: 10,
            status_period_ns: 10_000_000,
            gap_threshold_ns: 110_000_000,
            action_timeout_ns: 500_000_000,
        },
        robot_profile: None,
        reconcile: Vec::new(),
        inputs: vec![InputLog {
            name: format!("synthetic-{points}.mcap"),
            sha256: sha.clone(),
            bytes: 0,
            robot_profile: "rmp200".to_owned(),
            recorded_software_version: "synthetic".to_owned(),
            recorded_git_hash: "synthetic".to_owned(),
            complete: true,
            records_read: 0,
            policy: policy.cloned(),
            selection_seed: policy.map(|_| 7),
            trajectory: None,
            track: None,
        }],
        rows: points as u64,
        episodes: 1,
    };
    writer.finish(&manifest)?;
    Ok(sha)
}
