//! Interop with clients no one here wrote: pyarrow, polars and DuckDB read
//! the committed fixture datasets and must see the documented columns, types,
//! nullability and the values our reader sees; the PyPI `mcap` package reads
//! the fixture logs, channels, schemas and metadata included.
//!
//! The scripts are `tests/interop/*.py`. Python is `$LFD_PYTHON` or
//! `python3`. When the packages are missing the tests say so and pass,
//! unless `LFD_REQUIRE_PYTHON_INTEROP=1` (as CI sets it), where they fail.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use lfd_dataset::{StepRecord, read_steps};
use lfd_log::{Direction, LogReader, LogRecord};
use serde_json::{Value, json};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python() -> String {
    std::env::var("LFD_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

/// Whether python and `modules` are there; panics when they are required.
fn have_python(modules: &str) -> bool {
    let required = std::env::var("LFD_REQUIRE_PYTHON_INTEROP").is_ok_and(|v| v == "1");
    let ok = Command::new(python())
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            !required,
            "LFD_REQUIRE_PYTHON_INTEROP=1 but `{} -c 'import {modules}'` fails: pip install pyarrow polars duckdb mcap",
            python()
        );
        eprintln!(
            "SKIPPED: python modules {modules} not importable (set LFD_REQUIRE_PYTHON_INTEROP=1 to fail instead)"
        );
    }
    ok
}

fn run(script: &str, args: &[&Path]) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/interop")
        .join(script);
    let out = Command::new(python())
        .arg(&path)
        .args(args)
        .output()
        .expect("run python");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "{script} failed:\n{text}");
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("lfd-dataset-interop-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

fn row_json(r: &StepRecord) -> Value {
    json!({
        "log_index": r.log_index,
        "episode_id": r.episode_id,
        "episode_kind": r.episode_kind,
        "segment": r.segment,
        "step_index": r.step_index,
        "time_ns": r.time_ns,
        "t_s": r.t_s,
        "status_time_ns": r.status_time_ns,
        "x_m": r.pose[0],
        "y_m": r.pose[1],
        "theta_rad": r.pose[2],
        "v_mps": r.v_mps,
        "omega_radps": r.omega_radps,
        "goal_x_m": r.goal.map(|g| g[0]),
        "goal_y_m": r.goal.map(|g| g[1]),
        "goal_theta_rad": r.goal.map(|g| g[2]),
        "z": r.z,
        "a": r.a,
        "action_source": r.action_source,
        "action_time_ns": r.action_time_ns,
        "support_distance": r.support_distance,
        "predicting_point_id": r.predicting_point_id,
        "predicting_sq_distance": r.predicting_sq_distance,
        "critique_scale": r.critique_scale,
        "sub_policy": r.sub_policy,
        "selection_probability": r.selection_probability,
        "selection_draw": r.selection_draw,
        "support_class": r.support_class,
        "teacher": r.teacher,
        "primitive": r.primitive,
    })
}

fn check_dataset(name: &str) {
    let dataset = repo().join(format!("fixtures/datasets/{name}.parquet"));
    let log = repo().join(format!("fixtures/logs/{name}.mcap"));
    check_dataset_at(name, &dataset, &log, &[0, 1]);
}

/// Checks `dataset` (converted from `log`) with the Python readers; the
/// sample rows are `first`, the last row and the first of a later segment.
fn check_dataset_at(name: &str, dataset: &Path, log: &Path, first: &[usize]) {
    let (manifest, rows) = read_steps(dataset).expect("dataset");
    let mut per_episode: BTreeMap<String, (usize, i32)> = BTreeMap::new();
    for r in &rows {
        let e = per_episode.entry(r.episode_id.to_string()).or_default();
        e.0 += 1;
        e.1 = e.1.max(r.segment);
    }
    // Samples: the first rows (the very first has a null action), the last,
    // and the first of a later segment if any.
    let mut samples = BTreeMap::new();
    for &i in first.iter().chain([rows.len() - 1].iter()) {
        samples.insert(i.to_string(), row_json(&rows[i]));
    }
    if let Some(i) = rows.iter().position(|r| r.segment > 0) {
        samples.insert(i.to_string(), row_json(&rows[i]));
    }
    let expected = json!({
        "rows": rows.len(),
        "task": manifest.task.name,
        "obs_dim": manifest.task.observation.len(),
        "action_dim": manifest.task.action.len(),
        "per_episode": per_episode.iter().map(|(k, (n, s))| (k.clone(), json!([n, s]))).collect::<serde_json::Map<_, _>>(),
        "null_actions": rows.iter().filter(|r| r.a.is_none()).count(),
        "rows_with_support": rows.iter().filter(|r| r.support_distance.is_some()).count(),
        "sum_x_m": rows.iter().map(|r| r.pose[0]).sum::<f64>(),
        "input_policy": manifest.inputs[0].policy,
        "input_selection_seed": manifest.inputs[0].selection_seed,
        "sample_rows": samples,
    });
    let dir = scratch(name);
    let exp = dir.join("expected.json");
    std::fs::write(&exp, expected.to_string()).expect("expected");
    run(
        "read_dataset.py",
        &[
            dataset,
            &repo().join("schemas/dataset-steps.json"),
            &exp,
            log,
        ],
    );
}

fn check_log(name: &str) {
    let log = repo().join(format!("fixtures/logs/{name}.mcap"));
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut echo = 0u64;
    let mut profile = String::new();
    for rec in LogReader::open(&log).expect("open") {
        let topic = match rec.expect("fixture log reads") {
            LogRecord::Can { dir, frame, .. } => {
                echo += u64::from(frame.id == 0x407);
                match dir {
                    Direction::Rx => "/can/rx".to_string(),
                    Direction::Tx => "/can/tx".to_string(),
                }
            }
            LogRecord::Status { .. } => "/rmp/status".into(),
            LogRecord::Teleop { .. } => "/teleop/command".into(),
            LogRecord::Episode { .. } => "/episode".into(),
            LogRecord::Json { channel, .. } => channel,
            LogRecord::Metadata { name, map } => {
                if name == "lfd" {
                    profile = map.get("profile_name").cloned().unwrap_or_default();
                }
                continue;
            }
            LogRecord::Attachment { .. } => continue,
        };
        *counts.entry(topic).or_default() += 1;
    }
    let can = json!({"message_encoding": "lfd-can-frame-v1", "schema_name": "lfd.CanFrame", "schema_encoding": "lfd-can-frame-v1"});
    let js = |schema: &str| json!({"message_encoding": "json", "schema_name": schema, "schema_encoding": "jsonschema"});
    let mut channels = json!({
        "/can/rx": can,
        "/can/tx": can,
        "/rmp/status": js("lfd.RmpStatus"),
        "/teleop/command": js("lfd.TeleopCommand"),
        "/episode": js("lfd.Episode"),
    });
    if counts.contains_key("/policy/step") {
        channels["/policy/step"] = js("lfd.PolicyStep");
    }
    let expected = json!({
        "channels": channels,
        "counts": counts,
        "command_echo_frames": echo,
        "profile_name": profile,
    });
    let dir = scratch(&format!("log-{name}"));
    let exp = dir.join("expected.json");
    std::fs::write(&exp, expected.to_string()).expect("expected");
    run("read_log.py", &[&log, &exp]);
}

#[test]
fn pyarrow_polars_duckdb_read_the_demonstration_dataset() {
    if have_python("pyarrow, polars, duckdb") {
        check_dataset("demo-positioning");
    }
}

#[test]
fn pyarrow_polars_duckdb_read_the_execution_dataset() {
    if have_python("pyarrow, polars, duckdb") {
        check_dataset("exec-positioning");
    }
}

#[test]
fn pyarrow_polars_duckdb_read_a_dwl_execution_with_its_policy_and_draws() {
    if !have_python("pyarrow, polars, duckdb") {
        return;
    }
    let dir = scratch("dwl-input");
    let log = dir.join("dwl.mcap");
    let policy = r#"{"kind":"dwl","sub_policies":[{"name":"demo","role":{"kind":"source"},"method":"lwr","points":3,"support":{"points":3,"lambda":0.1,"sigma":0.3,"empirical_std":0.0,"black_below":0.4,"light_blue_from":1.0,"strong_below":1.6}},{"name":"feedback_c","role":{"kind":"source"},"method":"lwr","points":3,"support":{"points":3,"lambda":0.1,"sigma":0.3,"empirical_std":0.0,"black_below":0.4,"light_blue_from":1.0,"strong_below":1.6}}]}"#;
    lfd_dataset::synthetic::write_synthetic_log(
        &log,
        &lfd_dataset::synthetic::SyntheticSpec {
            duration_s: 9.5,
            episode_s: 4.0,
            execution: true,
            policy_json: Some(policy.into()),
            selection_seed: u64::MAX,
            ..lfd_dataset::synthetic::SyntheticSpec::default()
        },
    )
    .expect("log");
    let dataset = dir.join("dwl.parquet");
    lfd_dataset::convert(&lfd_dataset::ConvertOptions::new(
        vec![log.clone()],
        "positioning",
        &dataset,
    ))
    .expect("converts");
    let (_, rows) = read_steps(&dataset).expect("reads");
    // Sample rows that carry a draw (the first step of an episode precedes
    // the runtime's first record).
    let drawn: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].selection_draw.is_some())
        .take(3)
        .collect();
    assert_eq!(drawn.len(), 3);
    check_dataset_at("dwl", &dataset, &log, &drawn);
}

#[test]
fn pypi_mcap_reads_our_logs_with_channels_and_schemas() {
    if have_python("mcap") {
        check_log("demo-positioning");
        check_log("exec-positioning");
    }
}
