//! LeRobot export (`lfd dataset export-lerobot`): the fixture datasets
//! exported and read back against the LeRobot v3.0 layout with pyarrow and
//! pandas (`tests/interop/read_lerobot.py`), validated by `lerobot-doctor`
//! from PyPI, and the refusals. LeRobot's own reader (`lerobot`, and
//! `lerobot-dataset`) needs torch, so CI does not install it.
//!
//! The Python part follows `python_interop.rs`: skipped with a note when the
//! modules are missing, a failure under `LFD_REQUIRE_PYTHON_INTEROP=1`.

use std::path::{Path, PathBuf};
use std::process::Command;

use lfd_dataset::lerobot::{LeRobotOptions, export_lerobot};
use lfd_dataset::{ConvertOptions, convert, read_steps};
use serde_json::{Value, json};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixtures() -> Vec<PathBuf> {
    ["demo-positioning", "exec-positioning"]
        .iter()
        .map(|n| repo().join(format!("fixtures/datasets/{n}.parquet")))
        .collect()
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("lfd-dataset-lerobot-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

/// The episodes the documented mapping gives, worked out here from the
/// rows: runs of consecutive steps with an action, within one (log,
/// episode, segment). Returns them and the rows dropped.
fn expected_episodes(datasets: &[PathBuf]) -> (Vec<Value>, u64) {
    let mut out = Vec::new();
    let mut dropped = 0;
    for path in datasets {
        let (manifest, rows) = read_steps(path).expect("fixture");
        let mut run: Vec<&lfd_dataset::StepRecord> = Vec::new();
        let mut flush = |run: &mut Vec<&lfd_dataset::StepRecord>| {
            if let (Some(first), Some(last)) = (run.first(), run.last()) {
                let task = match first.goal {
                    Some([x, y, th]) => format!(
                        "{}: reach x={x:.3} m, y={y:.3} m, theta={th:.3} rad (odometry frame)",
                        manifest.task.name
                    ),
                    None => manifest.task.name.clone(),
                };
                out.push(json!({
                    "length": run.len(),
                    "task": task,
                    "first_state": first.z,
                    "first_action": first.a,
                    "last_action": last.a,
                }));
            }
            run.clear();
        };
        let mut prev: Option<&lfd_dataset::StepRecord> = None;
        for row in &rows {
            let continues = prev.is_some_and(|p| {
                (p.log_index, p.episode_id, p.segment)
                    == (row.log_index, row.episode_id, row.segment)
                    && p.step_index + 1 == row.step_index
                    && p.a.is_some()
            });
            if !continues {
                flush(&mut run);
            }
            if row.a.is_some() {
                run.push(row);
            } else {
                dropped += 1;
            }
            prev = Some(row);
        }
        flush(&mut run);
    }
    (out, dropped)
}

fn python() -> String {
    std::env::var("LFD_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

fn have_python(modules: &str, required: bool) -> bool {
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
fn the_fixtures_export_to_the_v3_layout_that_pyarrow_and_lerobot_doctor_read() {
    let dir = scratch("export");
    let out = dir.join("lerobot");
    // A small file budget: several data files, each of whole episodes.
    let report = export_lerobot(&LeRobotOptions {
        datasets: fixtures(),
        out: out.clone(),
        frames_per_file: 150,
    })
    .expect("exports");
    let (episodes, dropped) = expected_episodes(&fixtures());
    assert_eq!(report.episodes as usize, episodes.len());
    assert_eq!(report.rows_without_action_dropped, dropped);
    assert!(dropped > 0, "the fixtures have rows without an action");
    // The demo fixture has a status gap: its second segment is an episode.
    let (_, demo_rows) = read_steps(&fixtures()[0]).expect("fixture");
    assert!(demo_rows.iter().any(|r| r.segment == 1));
    assert!(report.data_files > 1, "{report:?}");
    let info: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).expect("info"))
            .expect("json");
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(info["fps"], 30);
    assert_eq!(info["robot_type"], "rmp200");
    assert_eq!(info["total_frames"], report.frames);

    let required = std::env::var("LFD_REQUIRE_PYTHON_INTEROP").is_ok_and(|v| v == "1");
    if !have_python("pyarrow, pandas, numpy", required) {
        return;
    }
    let doctor = have_python("lerobot_doctor", required);
    let expected = dir.join("expected.json");
    let (manifest, _) = read_steps(&fixtures()[0]).expect("fixture");
    let names = |dims: &[lfd_dataset::Dim]| dims.iter().map(|d| d.name.clone()).collect::<Vec<_>>();
    let want = json!({
        "fps": 30,
        "state_names": names(&manifest.task.observation),
        "action_names": names(&manifest.task.action),
        "episodes": episodes,
    });
    std::fs::write(&expected, want.to_string()).expect("write");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/interop/read_lerobot.py");
    let mut cmd = Command::new(python());
    cmd.arg(&script).arg(&out).arg(&expected);
    if doctor {
        cmd.arg("--doctor");
    }
    let o = cmd.output().expect("run python");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!("{text}");
    assert!(o.status.success(), "read_lerobot.py failed:\n{text}");
    assert!(text.contains("pyarrow: v3.0 layout ok"), "{text}");
    assert_eq!(text.contains("lerobot-doctor: "), doctor, "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_existing_directory_mixed_datasets_and_a_fractional_rate_are_refused() {
    let dir = scratch("refuse");
    let out = dir.join("lerobot");
    std::fs::create_dir(&out).expect("mkdir");
    let opts = |datasets: Vec<PathBuf>, out: &Path| LeRobotOptions {
        datasets,
        out: out.to_path_buf(),
        frames_per_file: 1000,
    };
    let e = export_lerobot(&opts(fixtures(), &out)).expect_err("exists");
    assert!(e.to_string().contains("exists"), "{e}");
    assert!(std::fs::read_dir(&out).expect("dir").next().is_none());
    std::fs::remove_dir(&out).expect("rmdir");

    // A dataset at 12.5 Hz has no whole fps; with one at 30 Hz, no one fps.
    let odd = dir.join("odd.parquet");
    let mut c = ConvertOptions::new(
        vec![repo().join("fixtures/logs/demo-positioning.mcap")],
        "positioning",
        &odd,
    );
    c.rate_hz = 12.5;
    convert(&c).expect("converts at 12.5 Hz");
    let e = export_lerobot(&opts(vec![odd.clone()], &out)).expect_err("fractional");
    assert!(e.to_string().contains("whole number"), "{e}");
    let e = export_lerobot(&opts(vec![fixtures()[0].clone(), odd], &out)).expect_err("mixed");
    assert!(e.to_string().contains("export them separately"), "{e}");
    assert!(!out.exists());
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("dir")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // An input is never the output.
    let e = export_lerobot(&opts(fixtures(), &fixtures()[0])).expect_err("input");
    assert!(
        e.to_string().contains("exists") || e.to_string().contains("same"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
