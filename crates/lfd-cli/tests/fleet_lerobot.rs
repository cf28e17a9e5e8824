//! `lfd convert --out-dir`, `lfd apply DIR --where` and `lfd dataset
//! export-lerobot` end to end: the commands, their exit codes and messages.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lfd_testkit::ScratchDir;

/// This file's scratch directories (`lfd-testkit`).
struct TempDir(ScratchDir);

impl TempDir {
    fn new(name: &str) -> Self {
        let d = ScratchDir::new(&format!("cli-fleet-{name}"));
        Self(d)
    }
}

impl std::ops::Deref for TempDir {
    type Target = ScratchDir;
    fn deref(&self) -> &ScratchDir {
        &self.0
    }
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lfd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .output()
        .expect("run lfd")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn a_fleet_directory_converts_and_apply_reads_it_filtered() {
    let t = TempDir::new("fleet");
    let demo = repo().join("fixtures/logs/demo-positioning.mcap");
    let exec = repo().join("fixtures/logs/exec-positioning.mcap");
    let dir = t.path("fleet");
    let o = lfd(&[
        "convert",
        s(&demo),
        s(&exec),
        "--out-dir",
        s(&dir),
        "--partition-by",
        "task,date",
        "--threads",
        "2",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("task=positioning/date=2026-01-01/part-0001.parquet"));
    assert!(dir.join("_manifest.json").is_file());
    // Again into the same directory: refused, the directory is untouched.
    let o = lfd(&["convert", s(&demo), "--out-dir", s(&dir)]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("exists"), "{}", text(&o));

    // The fleet directory is a DATASET of `lfd apply`, filtered by --where.
    let train = t.path("train.parquet");
    let o = lfd(&[
        "apply",
        s(&dir),
        "--where",
        "task=positioning",
        "--where",
        "date=2026-01-01",
        "--out",
        s(&train),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(train.is_file());
    // The same as applying its two files named one by one.
    let direct = t.path("direct.parquet");
    let parts: Vec<PathBuf> = ["part-0000", "part-0001"]
        .iter()
        .map(|p| dir.join(format!("task=positioning/date=2026-01-01/{p}.parquet")))
        .collect();
    let o = lfd(&["apply", s(&parts[0]), s(&parts[1]), "--out", s(&direct)]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read(&train).expect("train"),
        std::fs::read(&direct).expect("direct")
    );
    for (filter, says) in [
        ("date=2027-01-01", "no file of this fleet dataset matches"),
        ("robot=rmp200", "not by `robot`"),
        ("task", "is not KEY=VALUE"),
    ] {
        let o = lfd(&[
            "apply",
            s(&dir),
            "--where",
            filter,
            "--out",
            s(&t.path("x.parquet")),
        ]);
        assert!(!o.status.success(), "{filter}");
        assert!(text(&o).contains(says), "{filter}: {}", text(&o));
    }
    let demo_set = repo().join("fixtures/datasets/demo-positioning.parquet");
    let o = lfd(&[
        "apply",
        s(&demo_set),
        "--where",
        "task=positioning",
        "--out",
        s(&t.path("x.parquet")),
    ]);
    assert!(text(&o).contains("no DATASET is one"), "{}", text(&o));
    assert!(!t.path("x.parquet").exists());
}

#[test]
fn export_lerobot_writes_the_layout_documents_the_mapping_and_refuses_an_existing_dir() {
    let t = TempDir::new("lerobot");
    let help = lfd(&["dataset", "export-lerobot", "--help"]);
    let h = text(&help);
    for needle in [
        "observation.state",
        "action",
        "frame_index",
        "a segment after a status gap",
        "dropped",
    ] {
        assert!(h.contains(needle), "--help lacks {needle}:\n{h}");
    }
    let demo = repo().join("fixtures/datasets/demo-positioning.parquet");
    let out = t.path("lerobot");
    let o = lfd(&[
        "dataset",
        "export-lerobot",
        s(&demo),
        "--out",
        s(&out),
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json report");
    assert_eq!(report["fps"], 30);
    assert_eq!(report["episodes"], 3, "two episodes, one split by a gap");
    for f in [
        "meta/info.json",
        "meta/tasks.parquet",
        "meta/stats.json",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let o = lfd(&[
        "dataset",
        "export-lerobot",
        s(&demo),
        "--out",
        s(&out),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json error");
    assert!(
        err["error"].as_str().is_some_and(|e| e.contains("exists")),
        "{err}"
    );
}
