//! The vcan suite for policy kinds: `lfd-run` runs an `fps` and a `dwl`
//! bundle (the testkit's, fitted on the synthetic teacher's
//! demonstrations) on the simulated RMP (`lfd-rmp-sim`) over a real
//! SocketCAN interface, and `lfd convert` turns the logs into steps
//! datasets. Every driving step of a log names its sub-policy and support
//! class; a dwl log has the seed it was given and one draw per driving step,
//! equal to the seed's stream; both logs replay bit for bit; the datasets
//! keep the sub-policy (and, for dwl, the draw) of every executed step.
//!
//! `#[ignore]`d for a plain `cargo test`: run through
//! `tests/vcan/cargo-test.sh ... --test vcan_kinds -- --ignored --test-threads=1`
//! after building the release binaries.

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::Duration;

use arrow_array::{Array, Float64Array, StringArray};
use lfd_control::SelectionStream;
use lfd_log::{LogReader, LogRecord};
use lfd_system_tests::{read_json, run_ok, scratch, signal, spawn, vcan0, wait_timeout};
use lfd_testkit::bundles::{bundle_bytes, dwl_positioning_policy, fps_positioning_policy};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

const SEED: u64 = 20_261_218;

fn start_sim(dir: &Path) -> Child {
    let iface = vcan0();
    let sim = spawn(
        dir,
        "lfd-rmp-sim",
        &["--iface", iface.as_str(), "--seed", "3"],
    )
    .expect("start simulator");
    std::thread::sleep(Duration::from_millis(500));
    sim
}

fn stop_sim(mut sim: Child) {
    signal(&sim, libc::SIGTERM);
    let st = wait_timeout(&mut sim, "lfd-rmp-sim", Duration::from_secs(60)).expect("sim ends");
    assert!(st.success(), "simulator failed");
}

/// Runs `bundle` with `lfd-run` toward a demonstrated goal for at most 10 s;
/// returns the log.
fn run(dir: &Path, name: &str, bundle: &Path) -> PathBuf {
    let log = dir.join(format!("{name}.mcap"));
    let summary = dir.join(format!("{name}.summary.json"));
    let iface = vcan0();
    let seed = SEED.to_string();
    let args = [
        "--iface",
        iface.as_str(),
        "--bundle",
        bundle.to_str().expect("utf-8 path"),
        "--task",
        "positioning",
        "--goal",
        "2.0,0.5,0.3",
        "--out",
        log.to_str().expect("utf-8 path"),
        "--summary-out",
        summary.to_str().expect("utf-8 path"),
        "--max-duration-s",
        "10",
        "--selection-seed",
        &seed,
        "--quiet",
    ];
    let mut child = spawn(dir, "lfd-run", &args).expect("start lfd-run");
    let st = wait_timeout(&mut child, "lfd-run", Duration::from_secs(120)).expect("exits");
    let s = read_json(&summary).expect("summary");
    assert_eq!(st.code(), Some(0), "{name}: {s}");
    assert!(
        s["core"]["drive_steps"].as_u64().is_some_and(|n| n > 30),
        "{name}: {s}"
    );
    log
}

/// The `/policy/step` records and the `lfd.run` record of a log.
fn read_log(
    log: &Path,
) -> (
    Vec<serde_json::Value>,
    std::collections::BTreeMap<String, String>,
) {
    let mut steps = Vec::new();
    let mut run = Default::default();
    for rec in LogReader::open(log).expect("log opens") {
        match rec.expect("record") {
            LogRecord::Json { channel, value, .. } if channel == "/policy/step" => {
                steps.push(value)
            }
            LogRecord::Metadata { name, map } if name == "lfd.run" => run = map,
            _ => {}
        }
    }
    (steps, run)
}

/// The named columns of a steps dataset's execution rows.
fn dataset_columns(path: &Path) -> (Vec<Option<String>>, Vec<Option<f64>>) {
    let file = std::fs::File::open(path).expect("dataset opens");
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .expect("parquet")
        .build()
        .expect("reader");
    let (mut names, mut draws) = (Vec::new(), Vec::new());
    for batch in reader {
        let batch = batch.expect("batch");
        let col = |name: &str| {
            batch
                .column_by_name(name)
                .unwrap_or_else(|| panic!("the steps dataset has a `{name}` column"))
                .clone()
        };
        let sub = col("sub_policy");
        let sub = sub.as_any().downcast_ref::<StringArray>().expect("utf8");
        let draw = col("selection_draw");
        let draw = draw.as_any().downcast_ref::<Float64Array>().expect("f64");
        for i in 0..batch.num_rows() {
            names.push((!sub.is_null(i)).then(|| sub.value(i).to_owned()));
            draws.push((!draw.is_null(i)).then(|| draw.value(i)));
        }
    }
    (names, draws)
}

fn convert(dir: &Path, log: &Path, name: &str) -> PathBuf {
    let out = dir.join(format!("{name}.parquet"));
    run_ok(
        "lfd",
        &[
            "convert",
            log.to_str().expect("utf-8 path"),
            "--task",
            "positioning",
            "--out",
            out.to_str().expect("utf-8 path"),
        ],
    )
    .expect("lfd convert");
    out
}

#[test]
#[ignore = "needs vcan0/vcan1: run through tests/vcan/cargo-test.sh"]
fn fps_and_dwl_bundles_run_on_the_simulated_rmp_and_their_logs_convert() {
    let dir = scratch("run-kinds");
    let fps = fps_positioning_policy(150, 5);
    let dwl = dwl_positioning_policy(150, 5);
    let sim = start_sim(&dir);
    let mut logs = Vec::new();
    for (name, policy) in [("fps", &fps), ("dwl", &dwl)] {
        let bundle = dir.join(format!("{name}.lfdb"));
        std::fs::write(&bundle, bundle_bytes(policy, "rmp200")).expect("bundle");
        logs.push((name, policy, run(&dir, name, &bundle)));
    }
    stop_sim(sim);
    for (name, policy, log) in logs {
        let (steps, run) = read_log(&log);
        assert_eq!(run["selection_seed"], SEED.to_string(), "{name}");
        let kind: serde_json::Value = serde_json::from_str(&run["policy"]).expect("policy JSON");
        assert_eq!(kind["kind"], name);
        let names: Vec<&str> = policy.sub_policies().iter().map(|s| s.name()).collect();
        let mut stream = SelectionStream::new(SEED);
        let drive: Vec<_> = steps.iter().filter(|s| s["mode"] == "drive").collect();
        assert!(!drive.is_empty(), "{name}");
        for s in &drive {
            let sub = s["sub_policy"].as_str().expect("named");
            assert!(names.contains(&sub), "{name}: {sub}");
            assert!(s["support_class"].is_string(), "{name}: {s}");
            if name == "dwl" {
                let d = s["selection_draw"].as_f64().expect("a draw");
                assert_eq!(
                    d.to_bits(),
                    stream.next_draw().to_bits(),
                    "the seed's stream"
                );
            } else {
                assert!(s["selection_draw"].is_null());
            }
        }
        let report = lfd_robot::run::replay(&log).expect("replay");
        assert!(report.is_exact(), "{name}: {report:?}");

        let dataset = convert(&dir, &log, name);
        let (subs, draws) = dataset_columns(&dataset);
        let named: Vec<&String> = subs.iter().flatten().collect();
        assert!(!named.is_empty(), "{name}: rows name their sub-policy");
        assert!(named.iter().all(|n| names.contains(&n.as_str())), "{name}");
        let drawn: Vec<f64> = draws.iter().flatten().copied().collect();
        if name == "dwl" {
            assert!(!drawn.is_empty(), "dwl rows keep their draws");
            assert!(drawn.iter().all(|d| (0.0..1.0).contains(d)));
        } else {
            assert!(drawn.is_empty(), "{name} rows have no draws");
        }
        eprintln!(
            "{name}: {} driving steps, sub-policies {:?}, {} dataset rows named, {} with a draw",
            drive.len(),
            drive
                .iter()
                .map(|s| s["sub_policy"].as_str().unwrap_or(""))
                .collect::<std::collections::BTreeSet<_>>(),
            named.len(),
            drawn.len()
        );
    }
}
