//! The offline commands end to end: `lfd convert`, `apply`, `fit`, `export`,
//! `eval` and `pipeline run`, their outputs, exit codes and errors; bad
//! input names the file and line and leaves no output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lfd_testkit::ScratchDir;

/// This file's scratch directories (`lfd-testkit`).
struct TempDir(ScratchDir);

impl TempDir {
    fn new(name: &str) -> Self {
        let d = ScratchDir::new(&format!("cli-off-{name}"));
        Self(d)
    }
}

impl std::ops::Deref for TempDir {
    type Target = ScratchDir;
    fn deref(&self) -> &ScratchDir {
        &self.0
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixture(rel: &str) -> String {
    root().join(rel).display().to_string()
}

fn lfd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .output()
        .expect("run lfd")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        text(&out.stdout),
        text(&out.stderr)
    );
    text(&out.stdout)
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

fn demo() -> String {
    fixture("fixtures/datasets/demo-positioning.parquet")
}

fn exec() -> String {
    fixture("fixtures/datasets/exec-positioning.parquet")
}

fn exec_log_sha() -> String {
    lfd_pipeline::files::sha256_file(&root().join("fixtures/logs/exec-positioning.mcap"))
        .expect("fixture log")
}

/// A valid annotation of the fixture execution, and its lines: the
/// operator item's `operator` at line 12, the credit's `steps` at line 16.
fn annotation(sha: &str) -> String {
    format!(
        "version = 1\nteacher = \"alice\"\ntask = \"positioning\"\noperator_set = \"positioning-table-5-3\"\n\n\
[execution]\nlog_sha256 = \"{sha}\"\nepisode = 0\n\n\
[[item]]\nsteps = [10, 40]\noperator = \"turn_tightness\"\nparam = \"more\"\n\n\
[[item]]\nsteps = [100, 150]\ncredit = true\n"
    )
}

fn assert_fails_at(out: &Output, file: &Path, line: usize, words: &str, not_written: &Path) {
    assert_eq!(out.status.code(), Some(1), "stderr: {}", text(&out.stderr));
    let err = text(&out.stderr);
    let at = format!("{}:{line}:", file.display());
    assert!(err.contains(&at), "expected `{at}` in: {err}");
    assert!(err.contains(words), "expected `{words}` in: {err}");
    assert!(
        !not_written.exists(),
        "{} was written",
        not_written.display()
    );
    let dir = not_written.parent().expect("dir");
    let stray: Vec<_> = std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(|e| e.ok())
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with('.') && n.contains(".tmp")
        })
        .collect();
    assert!(stray.is_empty(), "temporary files left: {stray:?}");
}

#[test]
fn apply_fit_export_eval_chain() {
    let t = TempDir::new("chain");
    let ann = t.path("review.toml");
    std::fs::write(&ann, annotation(&exec_log_sha())).expect("write");
    let train = t.path("train.parquet");
    let out = ok(&lfd(&[
        "apply",
        &demo(),
        &exec(),
        "--annotation",
        p(&ann),
        "--out",
        p(&train),
        "--json",
    ]));
    let report: serde_json::Value = serde_json::from_str(&out).expect("JSON report");
    // 31 corrected steps (10..=40) and 51 credited (100..=150).
    assert_eq!(report["sources"]["correction"], 31);
    assert_eq!(report["sources"]["positive_credit"], 51);
    assert_eq!(report["annotations"][0]["points"], 82);
    // Deterministic: the same inputs give the same bytes.
    let again = t.path("again.parquet");
    ok(&lfd(&[
        "apply",
        &demo(),
        &exec(),
        "-a",
        p(&ann),
        "--out",
        p(&again),
    ]));
    assert_eq!(
        std::fs::read(&train).expect("a"),
        std::fs::read(&again).expect("b")
    );

    // Every new point records the annotation and item that made it.
    let set = lfd_pipeline::trainset::TrainingSet::read(&train).expect("read back");
    let feedback: Vec<_> = set
        .origins
        .iter()
        .filter_map(|o| o.annotation.as_ref())
        .collect();
    assert_eq!(feedback.len(), 82);
    assert!(feedback.iter().all(|a| a.file == "review.toml"));
    assert_eq!(
        feedback
            .iter()
            .filter(|a| a.item_index == 0 && a.item_line == 10)
            .count(),
        31
    );
    assert!(
        feedback
            .iter()
            .filter(|a| a.item_index == 0)
            .all(|a| a.operator.as_deref() == Some("turn_tightness")
                && a.param.as_deref() == Some("more"))
    );

    let fit = t.path("fit.json");
    let out = ok(&lfd(&["fit", p(&train), "--out", p(&fit)]));
    assert!(out.contains("bandwidth"), "{out}");
    let bundle = t.path("policy.lfdb");
    let out = ok(&lfd(&[
        "export",
        p(&train),
        "--fit",
        p(&fit),
        "--out",
        p(&bundle),
        "--robot-profile",
        "rmp200",
        "--json",
    ]));
    let r: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    let names: Vec<&str> = r["provenance"]
        .as_array()
        .expect("provenance")
        .iter()
        .filter_map(|e| e["name"].as_str())
        .collect();
    for want in [
        "training_set:train.parquet",
        "fit:fit.json",
        "dataset:demo-positioning.parquet",
        "dataset:exec-positioning.parquet",
        "annotation:review.toml",
    ] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }

    // A fit of other data is refused.
    let other = t.path("other.parquet");
    ok(&lfd(&["apply", &demo(), "--out", p(&other)]));
    let refused = lfd(&[
        "export",
        p(&other),
        "--fit",
        p(&fit),
        "--out",
        p(&t.path("x.lfdb")),
    ]);
    assert_eq!(refused.status.code(), Some(1));
    assert!(
        text(&refused.stderr).contains("run `lfd fit`"),
        "{}",
        text(&refused.stderr)
    );
    assert!(!t.path("x.lfdb").exists());

    // eval: seeded, deterministic, JSON for scripts.
    let e1 = ok(&lfd(&[
        "eval",
        p(&bundle),
        "--test-seed",
        "5",
        "--goals",
        "3",
        "--json",
    ]));
    let e2 = ok(&lfd(&[
        "eval",
        p(&bundle),
        "--test-seed",
        "5",
        "--goals",
        "3",
        "--json",
        "--threads",
        "1",
    ]));
    assert_eq!(e1, e2);
    let v: serde_json::Value = serde_json::from_str(&e1).expect("JSON");
    assert_eq!(v["summary"]["episodes"], 3);
    assert_eq!(v["test"]["seed"], 5);
    let human = ok(&lfd(&[
        "eval",
        p(&bundle),
        "--test-seed",
        "5",
        "--goals",
        "3",
    ]));
    assert!(
        human.contains("success") && human.contains("position error"),
        "{human}"
    );
}

#[test]
fn apply_refuses_bad_annotations_with_file_line_and_no_output() {
    let t = TempDir::new("bad");
    let sha = exec_log_sha();
    let good = annotation(&sha);
    let cases: Vec<(&str, String, usize, &str)> = vec![
        (
            "unknown-operator.toml",
            good.replace("turn_tightness", "turn_sharpness"),
            12,
            "unknown operator `turn_sharpness`",
        ),
        (
            "beyond.toml",
            good.replace("[100, 150]", "[100, 500]"),
            16,
            "outside the execution",
        ),
        (
            "other-log.toml",
            good.replace(&sha, &"ab".repeat(32)),
            7,
            "no execution in the datasets",
        ),
        (
            "no-such-dim.toml",
            good.replace("turn_tightness", "static.heading")
                .replace("\"more\"", "\"inc\""),
            12,
            "action dimension `heading`, which the task lacks",
        ),
        (
            "other-episode.toml",
            good.replace("episode = 0", "episode = 4"),
            8,
            "episode 4",
        ),
    ];
    for (name, body, line, words) in cases {
        let file = t.path(name);
        std::fs::write(&file, body).expect("write");
        let out = t.path("train.parquet");
        let r = lfd(&["apply", &demo(), &exec(), "-a", p(&file), "--out", p(&out)]);
        assert_fails_at(&r, &file, line, words, &out);
    }
    // The same annotation twice in one run.
    let file = t.path("twice.toml");
    std::fs::write(&file, &good).expect("write");
    let out = t.path("train.parquet");
    let r = lfd(&[
        "apply",
        &demo(),
        &exec(),
        "-a",
        p(&file),
        "-a",
        p(&file),
        "--out",
        p(&out),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        text(&r.stderr).contains("already applied"),
        "{}",
        text(&r.stderr)
    );
    assert!(!out.exists());
    // ... and under another name (same content).
    let copy = t.path("copy.toml");
    std::fs::write(
        &copy,
        good.replace("teacher = \"alice\"", "teacher = \"alice\"  # reformatted"),
    )
    .expect("write");
    let r = lfd(&[
        "apply",
        &demo(),
        &exec(),
        "-a",
        p(&file),
        "-a",
        p(&copy),
        "--out",
        p(&out),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        text(&r.stderr).contains("already applied"),
        "{}",
        text(&r.stderr)
    );
    assert!(!out.exists());
    // An existing output is left as it was.
    std::fs::write(&out, b"old").expect("write");
    let bad = t.path("unknown-operator.toml");
    let r = lfd(&["apply", &demo(), &exec(), "-a", p(&bad), "--out", p(&out)]);
    assert_eq!(r.status.code(), Some(1));
    assert_eq!(std::fs::read(&out).expect("old"), b"old");
}

#[test]
fn bad_files_for_fit_export_eval_are_named() {
    let t = TempDir::new("badfiles");
    let r = lfd(&["fit", &demo(), "--out", p(&t.path("f.json"))]);
    assert_eq!(r.status.code(), Some(1));
    let err = text(&r.stderr);
    assert!(
        err.contains("demo-positioning.parquet") && err.contains("not a training set"),
        "{err}"
    );
    let junk = t.path("junk.lfdb");
    std::fs::write(&junk, b"not a bundle").expect("write");
    let r = lfd(&["eval", p(&junk), "--test-seed", "1"]);
    assert_eq!(r.status.code(), Some(1));
    assert!(text(&r.stderr).contains("junk.lfdb"), "{}", text(&r.stderr));
    let r = lfd(&[
        "apply",
        p(&t.path("missing.parquet")),
        "--out",
        p(&t.path("o.parquet")),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        text(&r.stderr).contains("missing.parquet"),
        "{}",
        text(&r.stderr)
    );
}

#[test]
fn convert_is_wired() {
    let t = TempDir::new("convert");
    let out = t.path("steps.parquet");
    let log = fixture("fixtures/logs/exec-positioning.mcap");
    let stdout = ok(&lfd(&[
        "convert",
        &log,
        "--task",
        "positioning",
        "--out",
        p(&out),
    ]));
    assert!(stdout.contains("211 steps"), "{stdout}");
    assert!(out.exists());
    let r = lfd(&[
        "convert",
        p(&t.path("none.mcap")),
        "--task",
        "positioning",
        "--out",
        p(&t.path("x.parquet")),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(text(&r.stderr).contains("none.mcap"));
}

#[test]
fn pipeline_run_prints_where_the_report_and_bundles_are() {
    let t = TempDir::new("pipeline");
    let file = root().join("crates/lfd-pipeline/tests/data/tiny.toml");
    let out_dir = t.path("out");
    let first = ok(&lfd(&[
        "pipeline",
        "run",
        p(&file),
        "--out-dir",
        p(&out_dir),
        "--quiet",
    ]));
    assert!(
        first.contains("report: ") && first.contains("bundle (fb): "),
        "{first}"
    );
    let report = first
        .lines()
        .find_map(|l| l.strip_prefix("report: "))
        .expect("report line");
    assert!(Path::new(report).exists());
    let second = ok(&lfd(&[
        "pipeline",
        "run",
        p(&file),
        "--out-dir",
        p(&out_dir),
        "--quiet",
    ]));
    assert!(second.contains(" 0 steps computed"), "{second}");
    let bad = t.path("bad.toml");
    std::fs::write(&bad, "version = 1\nname = \"x\"\n[[stage]]\nname = \"a\"\nkind = \"convert\"\ninputs = [\"nope\"]\n").expect("write");
    let r = lfd(&["pipeline", "run", p(&bad)]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        text(&r.stderr).contains(&format!("{}:4:", bad.display())),
        "{}",
        text(&r.stderr)
    );
    // The first run printed the time by step kind.
    assert!(first.contains("computed steps by kind: "), "{first}");
    // Shards and merged reports are for multi-seed studies only.
    for args in [
        vec!["pipeline", "run", p(&file), "--shard", "1/2"],
        vec!["pipeline", "report", p(&file), "--out-dir", p(&out_dir)],
    ] {
        let r = lfd(&args);
        assert_eq!(r.status.code(), Some(1), "{args:?}");
        assert!(
            text(&r.stderr).contains("no [seed_sets]"),
            "{}",
            text(&r.stderr)
        );
    }
    let r = lfd(&["pipeline", "run", p(&file), "--shard", "0/2"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        text(&r.stderr).contains("1 <= I <= N"),
        "{}",
        text(&r.stderr)
    );
}

#[test]
fn every_offline_command_has_help_with_an_example() {
    for cmd in ["convert", "apply", "fit", "export", "eval"] {
        let out = ok(&lfd(&[cmd, "--help"]));
        assert!(out.contains("Example"), "{cmd} --help:\n{out}");
        assert!(out.contains(&format!("lfd {cmd} ")), "{cmd} --help:\n{out}");
    }
    let out = ok(&lfd(&["pipeline", "run", "--help"]));
    assert!(
        out.contains("lfd pipeline run pipelines/positioning.toml"),
        "{out}"
    );
    assert!(out.contains("--shard 2/3"), "{out}");
    let out = ok(&lfd(&["pipeline", "report", "--help"]));
    assert!(
        out.contains("lfd pipeline report pipelines/positioning-seeds.toml"),
        "{out}"
    );
}

#[test]
fn policy_kinds_through_fit_export_and_dwl_update() {
    let t = TempDir::new("kinds");
    let train = t.path("demos.parquet");
    ok(&lfd(&["apply", &demo(), "--out", p(&train)]));
    // bc from demonstrations alone: no bandwidth search.
    let fit = t.path("bc.fit.json");
    let out = ok(&lfd(&[
        "fit",
        p(&train),
        "--policy",
        "bc",
        "--out",
        p(&fit),
    ]));
    assert!(
        out.contains("bc policy") && out.contains("no bandwidth"),
        "{out}"
    );
    let bundle = t.path("bc.lfdb");
    let out = ok(&lfd(&[
        "export",
        p(&train),
        "--fit",
        p(&fit),
        "--out",
        p(&bundle),
    ]));
    assert!(out.contains("bc policy"), "{out}");
    let b = lfd_pipeline::export::read_bundle(&bundle).expect("bundle");
    assert_eq!(b.policy.kind(), lfd_policy::PolicyKind::Bc);

    // An unknown kind lists the known ones.
    let out = lfd(&["fit", p(&train), "--policy", "gp", "--out", p(&fit)]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("unknown policy kind `gp` (known: lwr, bc, fps, dwl)"),
        "{err}"
    );

    // fps: one sub-policy per demonstrated primitive (the fixture's
    // demonstrations carry `--primitive` labels).
    let fps_fit = t.path("fps.fit.json");
    let out = ok(&lfd(&[
        "fit",
        p(&train),
        "--policy",
        "fps",
        "--out",
        p(&fps_fit),
    ]));
    assert!(out.contains("FPS selection bandwidth"), "{out}");
    let fps = t.path("fps.lfdb");
    ok(&lfd(&[
        "export",
        p(&train),
        "--fit",
        p(&fps_fit),
        "--out",
        p(&fps),
    ]));
    let b = lfd_pipeline::export::read_bundle(&fps).expect("bundle");
    assert_eq!(b.policy.kind(), lfd_policy::PolicyKind::Fps);
    let set = lfd_pipeline::trainset::TrainingSet::read(&train).expect("set");
    let mut labels: Vec<String> = set
        .dataset
        .metas()
        .iter()
        .filter_map(|m| m.primitive.clone())
        .collect();
    labels.dedup();
    labels.sort();
    labels.dedup();
    let mut names: Vec<String> = b
        .policy
        .sub_policies()
        .iter()
        .map(|s| s.name().to_owned())
        .collect();
    names.sort();
    assert_eq!(names, labels);

    // A training set whose feedback was applied for lwr fits no other kind.
    let ann = t.path("review.toml");
    std::fs::write(&ann, annotation(&exec_log_sha())).expect("write");
    let with_feedback = t.path("fb.parquet");
    ok(&lfd(&[
        "apply",
        &demo(),
        &exec(),
        "-a",
        p(&ann),
        "--out",
        p(&with_feedback),
    ]));
    let out = lfd(&[
        "fit",
        p(&with_feedback),
        "--policy",
        "dwl",
        "--out",
        p(&t.path("dwl.fit.json")),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("lfd apply --policy dwl"), "{err}");

    // dwl update takes only a dwl bundle.
    let out = lfd(&[
        "dwl",
        "update",
        p(&bundle),
        &fixture("fixtures/logs/exec-positioning.mcap"),
        "--out",
        p(&t.path("w.lfdb")),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.contains("bc.lfdb") && err.contains("`bc` bundle"),
        "{err}"
    );
    assert!(!t.path("w.lfdb").exists());
}

#[test]
fn loocv_leaves_out_episodes_by_default_and_points_on_request() {
    let t = TempDir::new("loocv-unit");
    let train = t.path("demos.parquet");
    ok(&lfd(&["apply", &demo(), "--out", p(&train)]));
    let fit = |unit: Option<&str>, name: &str| -> serde_json::Value {
        let out = t.path(name);
        let mut args = vec!["fit", p(&train), "--out", p(&out), "--json"];
        if let Some(u) = unit {
            args.extend(["--loocv", u]);
        }
        serde_json::from_str(&ok(&lfd(&args))).expect("JSON")
    };
    let episode = fit(None, "episode.json");
    let point = fit(Some("point"), "point.json");
    assert_eq!(episode["loocv_unit"], "episode");
    assert_eq!(point["loocv_unit"], "point");
    let (he, hp) = (
        episode["bandwidth"].as_f64().expect("h"),
        point["bandwidth"].as_f64().expect("h"),
    );
    // Leaving a whole demonstration out cannot reward memorizing one's
    // 30 Hz neighbours: the kernel it picks is wider.
    assert!(he > hp, "episode h {he}, point h {hp}");
    let out = lfd(&[
        "fit",
        p(&train),
        "--loocv",
        "segment",
        "--out",
        p(&t.path("x.json")),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("known: episode, point"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn eval_runs_a_ball_bundle_in_the_ball_world_and_refuses_it_on_another_robot() {
    let t = TempDir::new("eval-ball");
    let task = lfd_task::BallInterception::new();
    let mut d = lfd_policy::Dataset::new(6, 2).expect("dims");
    for i in 0..30u64 {
        let f = i as f64;
        d.push(
            lfd_policy::PointMeta::new(i, lfd_policy::SourceKind::Demonstration, "sim"),
            &[f * 0.1, 2.0 - f * 0.05, 0.5, (0.3 * f).sin(), 1.0, 0.2],
            &[0.01 * (0.2 * f).cos(), 0.03],
        )
        .expect("point");
    }
    let policy = lfd_testkit::bundles::lwr_policy(&task, "demonstration", d);
    let bundle = t.path("ball.lfdb");
    std::fs::write(
        &bundle,
        lfd_testkit::bundles::bundle_bytes(&policy, "rmp200"),
    )
    .expect("bundle");
    let out = t.path("eval.json");
    let eval = |goals: &str| {
        lfd(&[
            "eval",
            p(&bundle),
            "--test-seed",
            "1",
            "--goals",
            goals,
            "--out",
            p(&out),
        ])
    };
    // Exported for the RMP 200, it is refused on the ball world's robot,
    // naming both.
    let r = eval("2");
    assert_eq!(r.status.code(), Some(1));
    let e = text(&r.stderr);
    assert!(
        e.contains("ball.lfdb") && e.contains("rmp200") && e.contains("ball-sim"),
        "{e}"
    );
    assert!(!out.exists());
    // Exported for the ball world's robot, it runs on seeded starts.
    std::fs::write(
        &bundle,
        lfd_testkit::bundles::bundle_bytes(&policy, "ball-sim"),
    )
    .expect("bundle");
    let r = eval("3");
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stderr));
    let stdout = text(&r.stdout);
    assert!(
        stdout.contains("interceptions") && stdout.contains("closest approach"),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&out).expect("report")).expect("json");
    assert_eq!(report["world"]["profile"], "ball-sim");
    assert_eq!(report["episodes"].as_array().map(Vec::len), Some(3));
    assert!(report["episodes"][0]["min_ball_distance_m"].is_f64());
}
