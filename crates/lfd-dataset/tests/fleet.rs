//! Fleet datasets (`lfd convert --out-dir`): the Hive layout and manifest,
//! byte-identical output on 1 and 2 threads, refusals that leave nothing
//! behind, partition filters, and DuckDB, polars and Spark reading the same
//! directory and agreeing with lfd's reader.
//!
//! The Python part follows `python_interop.rs`: skipped with a note when the
//! modules are missing, a failure under `LFD_REQUIRE_PYTHON_INTEROP=1`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use lfd_dataset::fleet::{FLEET_MANIFEST, read_fleet_manifest};
use lfd_dataset::synthetic::{SyntheticSpec, write_synthetic_log};
use lfd_dataset::{
    FleetOptions, PartitionKey, Reconcile, convert_fleet, read_steps, select_files, sha256_file,
};
use lfd_rmp::RobotProfile;
use serde_json::json;

const DAY_NS: u64 = 86_400_000_000_000;
/// 2026-01-01T00:00:00Z.
const JAN1_NS: u64 = 1_767_225_600_000_000_000;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lfd-dataset-fleet-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

/// Four short logs: three of rmp200 (two on Jan 1, one on Jan 2) and one
/// of rmp100 on Jan 1.
fn fleet_logs(dir: &Path) -> Vec<PathBuf> {
    let specs = [
        (RobotProfile::rmp200(), JAN1_NS + 3_600_000_000_000),
        (RobotProfile::rmp200(), JAN1_NS + DAY_NS + 60_000_000_000),
        (RobotProfile::rmp100(), JAN1_NS + 7_200_000_000_000),
        (RobotProfile::rmp200(), JAN1_NS + 10_800_000_000_000),
    ];
    specs
        .into_iter()
        .enumerate()
        .map(|(i, (profile, start_ns))| {
            let path = dir.join(format!("log-{i}.mcap"));
            let spec = SyntheticSpec {
                duration_s: 8.0,
                episode_s: 3.0,
                start_ns,
                profile,
                ..SyntheticSpec::default()
            };
            write_synthetic_log(&path, &spec).expect("synthetic log");
            path
        })
        .collect()
}

fn options(logs: &[PathBuf], out_dir: &Path, threads: usize) -> FleetOptions {
    FleetOptions {
        logs: logs.to_vec(),
        task: None,
        out_dir: out_dir.to_path_buf(),
        partition_by: vec![PartitionKey::Robot, PartitionKey::Task, PartitionKey::Date],
        threads,
        rate_hz: 30.0,
        max_gap_cycles: 10,
        allow_truncated: false,
        reconcile: Reconcile::default(),
    }
}

/// Every file under `dir`, relative path -> bytes.
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).expect("under").display().to_string();
                out.insert(rel, std::fs::read(&p).expect("read"));
            }
        }
    }
    out
}

#[test]
fn one_and_two_threads_write_the_same_bytes_in_the_hive_layout() {
    let dir = scratch("threads");
    let logs = fleet_logs(&dir);
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let progress = |_: usize| {
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    let one = convert_fleet(&options(&logs, &dir.join("one"), 1), &progress).expect("1 thread");
    let two = convert_fleet(&options(&logs, &dir.join("two"), 2), &progress).expect("2 threads");
    assert_eq!(calls.into_inner(), 8, "progress after every log");
    assert_eq!(one.manifest, two.manifest);
    let (a, b) = (tree(&dir.join("one")), tree(&dir.join("two")));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        vec![
            "_manifest.json",
            "robot=rmp100/task=positioning/date=2026-01-01/part-0002.parquet",
            "robot=rmp200/task=positioning/date=2026-01-01/part-0000.parquet",
            "robot=rmp200/task=positioning/date=2026-01-01/part-0003.parquet",
            "robot=rmp200/task=positioning/date=2026-01-02/part-0001.parquet",
        ]
    );
    assert!(a == b, "1 and 2 threads wrote different bytes");

    // The manifest lists every file with its own hash and its log's.
    let m = read_fleet_manifest(&dir.join("one")).expect("manifest");
    assert_eq!(m.partition_by, ["robot", "task", "date"]);
    assert_eq!(m.files.len(), 4);
    let mut rows = 0;
    for (i, f) in m.files.iter().enumerate() {
        let (log_sha, log_bytes) = sha256_file(&logs[i]).expect("hash log");
        assert_eq!((&f.input.sha256, f.input.bytes), (&log_sha, log_bytes));
        assert_eq!(f.input.name, format!("log-{i}.mcap"));
        let path = dir.join("one").join(&f.path);
        assert_eq!(sha256_file(&path).expect("hash part").0, f.sha256);
        let (manifest, steps) = read_steps(&path).expect("part reads");
        assert_eq!(manifest.inputs[0].sha256, log_sha);
        assert_eq!(steps.len() as u64, f.rows);
        assert!(f.rows > 0);
        rows += f.rows;
    }
    assert_eq!(m.rows, rows);
    assert_eq!(m.files[2].partition[0].value, "rmp100");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_existing_directory_or_a_bad_log_is_refused_and_leaves_nothing() {
    let dir = scratch("refuse");
    let logs = fleet_logs(&dir);
    let out = dir.join("out");
    std::fs::create_dir(&out).expect("mkdir");
    let e = convert_fleet(&options(&logs, &out, 2), &|_| {}).expect_err("exists");
    assert!(e.to_string().contains("exists"), "{e}");
    std::fs::remove_dir(&out).expect("rmdir");

    let mut with_bad = logs.clone();
    let bad = dir.join("not-a-log.mcap");
    std::fs::write(&bad, b"not an mcap file").expect("write");
    with_bad.insert(1, bad);
    let e = convert_fleet(&options(&with_bad, &out, 2), &|_| {}).expect_err("bad log");
    assert!(e.to_string().contains("not-a-log.mcap"), "{e}");
    assert!(!out.exists());
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("read dir")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "temporaries left: {leftovers:?}");

    // The same log twice would duplicate its episodes.
    let twice = vec![logs[0].clone(), logs[1].clone(), logs[0].clone()];
    let e = convert_fleet(&options(&twice, &out, 2), &|_| {}).expect_err("duplicate");
    assert!(e.to_string().contains("same log"), "{e}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn filters_select_partitions_and_unknown_keys_are_errors() {
    let dir = scratch("filters");
    let logs = fleet_logs(&dir);
    let out = dir.join("fleet");
    let mut opts = options(&logs, &out, 2);
    opts.partition_by = vec![PartitionKey::Robot, PartitionKey::Date];
    convert_fleet(&opts, &|_| {}).expect("converts");
    let w = |pairs: &[(&str, &str)]| -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(k, v)| ((*k).to_string(), (*v).to_string()))
            .collect()
    };
    let names = |files: Vec<PathBuf>| -> Vec<String> {
        files
            .iter()
            .map(|p| p.strip_prefix(&out).expect("under").display().to_string())
            .collect()
    };
    assert_eq!(select_files(&out, &[]).expect("all").len(), 4);
    assert_eq!(
        names(select_files(&out, &w(&[("robot", "rmp200"), ("date", "2026-01-01")])).expect("and")),
        [
            "robot=rmp200/date=2026-01-01/part-0000.parquet",
            "robot=rmp200/date=2026-01-01/part-0003.parquet"
        ]
    );
    assert!(
        select_files(&out, &w(&[("robot", "rmp300")]))
            .expect("none")
            .is_empty()
    );
    let e = select_files(&out, &w(&[("task", "positioning")])).expect_err("not a key");
    assert!(e.to_string().contains("not by `task`"), "{e}");
    // A file changed after the manifest was written is refused.
    let first = out.join("robot=rmp200/date=2026-01-01/part-0000.parquet");
    std::fs::write(&first, b"x").expect("clobber");
    let e = select_files(&out, &[]).expect_err("changed");
    assert!(e.to_string().contains("was changed"), "{e}");
    assert!(out.join(FLEET_MANIFEST).is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

fn python() -> String {
    std::env::var("LFD_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

fn have_python(modules: &str) -> bool {
    let required = std::env::var("LFD_REQUIRE_PYTHON_INTEROP").is_ok_and(|v| v == "1");
    let ok = Command::new(python())
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            !required,
            "LFD_REQUIRE_PYTHON_INTEROP=1 but `{} -c 'import {modules}'` fails: run tests/install-deps.sh",
            python()
        );
        eprintln!("SKIPPED: python modules {modules} not importable");
    }
    ok
}

#[test]
fn duckdb_polars_and_spark_agree_on_a_fleet_directory() {
    if !have_python("duckdb, polars") {
        return;
    }
    // Spark also needs a Java runtime; it is required where pyspark is.
    let spark = have_python("pyspark")
        && Command::new("java")
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success());
    let dir = scratch("engines");
    let logs = fleet_logs(&dir);
    let out = dir.join("fleet");
    let report = convert_fleet(&options(&logs, &out, 2), &|_| {}).expect("converts");
    let mut per: BTreeMap<String, u64> = BTreeMap::new();
    let mut sum_v = 0.0;
    for f in &report.manifest.files {
        let key = format!("{}|{}", f.partition[0].value, f.partition[2].value);
        *per.entry(key).or_default() += f.rows;
        let (_, rows) = read_steps(&out.join(&f.path)).expect("reads");
        sum_v += rows.iter().map(|r| r.v_mps).sum::<f64>();
    }
    let expected = dir.join("expected.json");
    let want = json!({"rows": report.manifest.rows, "sum_v_mps": sum_v, "per_robot_date": per});
    std::fs::write(&expected, want.to_string()).expect("write expected");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/interop/read_fleet.py");
    let mut cmd = Command::new(python());
    cmd.arg(&script).arg(&out).arg(&expected);
    if spark {
        cmd.arg("--spark");
    }
    let o = cmd.output().expect("run python");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!("{text}");
    assert!(o.status.success(), "read_fleet.py failed:\n{text}");
    assert!(
        text.contains("duckdb: ") && text.contains("polars: "),
        "{text}"
    );
    assert_eq!(text.contains("spark: "), spark, "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}
