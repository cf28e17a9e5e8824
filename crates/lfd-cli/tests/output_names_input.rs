//! Every `lfd` command that writes a file refuses an output that is one of
//! its own inputs: named directly, through a symlink, a hard link, a `./`
//! prefix or `..`. Each case must exit 1 with an error naming the output,
//! and leave the input's bytes as they were (issue 15, item 1).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use lfd_testkit::ScratchDir;

/// This file's scratch directories (`lfd-testkit`).
struct TempDir(ScratchDir);

impl TempDir {
    fn new(name: &str) -> Self {
        let d = ScratchDir::new(&format!("cli-same-{name}"));
        std::fs::create_dir_all(d.path("sub")).expect("sub dir");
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

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Runs `lfd` with a deadline: a command that does not refuse and goes on
/// (the review server) is killed and reported, never left hanging.
fn lfd(args: &[String], deadline: Duration) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run lfd");
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if start.elapsed() > deadline {
            let _ = child.kill();
            let mut out = child.wait_with_output().expect("output");
            out.stderr
                .extend_from_slice(b"\n[test: killed after the deadline, it did not refuse]");
            return out;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn ok(args: &[String]) {
    let out = lfd(args, Duration::from_secs(300));
    assert!(
        out.status.success(),
        "setup {args:?} failed: {}",
        text(&out.stderr)
    );
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// The ways to name `input` (a file directly in `dir`) as an output.
fn aliases(dir: &TempDir, input: &Path) -> Vec<(&'static str, PathBuf)> {
    let name = input
        .file_name()
        .expect("name")
        .to_string_lossy()
        .into_owned();
    let sym = dir.path(&format!("sym-{name}"));
    let hard = dir.path(&format!("hard-{name}"));
    let _ = std::fs::remove_file(&sym);
    let _ = std::fs::remove_file(&hard);
    std::os::unix::fs::symlink(input, &sym).expect("symlink");
    std::fs::hard_link(input, &hard).expect("hard link");
    vec![
        ("directly", input.to_path_buf()),
        ("through a symlink", sym),
        ("through a hard link", hard),
        ("with a ./ prefix", dir.root().join(".").join(&name)),
        ("through ..", dir.root().join("sub").join("..").join(&name)),
    ]
}

/// One writing command: its arguments with `{OUT}` where the output goes,
/// and the inputs the output is tried as.
struct Case {
    what: &'static str,
    args: Vec<String>,
    inputs: Vec<PathBuf>,
}

fn with_out(args: &[String], out: &Path) -> Vec<String> {
    args.iter()
        .map(|a| if a == "{OUT}" { s(out) } else { a.clone() })
        .collect()
}

#[test]
fn every_writing_command_refuses_an_output_that_is_an_input() {
    let t = TempDir::new("all");
    let copy = |rel: &str, name: &str| {
        let to = t.path(name);
        std::fs::copy(root().join(rel), &to).expect("copy fixture");
        to
    };
    let demo_log = copy("fixtures/logs/demo-positioning.mcap", "demo.mcap");
    let exec_log = copy("fixtures/logs/exec-positioning.mcap", "x.mcap");
    let demo = copy("fixtures/datasets/demo-positioning.parquet", "demo.parquet");
    let exec = copy("fixtures/datasets/exec-positioning.parquet", "exec.parquet");
    let bundle = copy("fixtures/bundles/positioning-small.lfdb", "b.lfdb");
    let ops = copy(
        "crates/lfd-feedback/operators/positioning-table-5-3.toml",
        "ops.toml",
    );
    let candump = t.path("s.log");
    std::fs::write(
        &candump,
        "(1.000000) can0 500#0000000000000000\n(1.010000) can0 501#0000000000000000\n",
    )
    .expect("candump file");
    let sha = lfd_pipeline::files::sha256_file(&exec_log).expect("hash");
    let ann = t.path("good.toml");
    std::fs::write(
        &ann,
        format!(
            "version = 1\nteacher = \"alice\"\ntask = \"positioning\"\n\
             operator_set = \"positioning-table-5-3\"\n\n[execution]\nlog_sha256 = \"{sha}\"\n\
             episode = 0\n\n[[item]]\nsteps = [100, 150]\ncredit = true\n"
        ),
    )
    .expect("annotation");
    let train = t.path("train.parquet");
    let fit = t.path("fit.json");
    ok(&["apply".into(), s(&demo), "--out".into(), s(&train)]);
    ok(&["fit".into(), s(&train), "--out".into(), s(&fit)]);

    let v = |xs: &[&str]| xs.iter().map(|x| (*x).to_owned()).collect::<Vec<_>>();
    let cases = vec![
        Case {
            what: "convert",
            args: [
                v(&["convert"]),
                vec![s(&demo_log)],
                v(&["--task", "positioning", "--out", "{OUT}"]),
            ]
            .concat(),
            inputs: vec![demo_log.clone()],
        },
        Case {
            what: "apply",
            args: [
                v(&["apply"]),
                vec![s(&demo), s(&exec), "-a".into(), s(&ann)],
                v(&["--out", "{OUT}"]),
            ]
            .concat(),
            inputs: vec![ann.clone(), demo.clone(), exec.clone()],
        },
        Case {
            what: "apply --operators",
            args: [
                v(&["apply"]),
                vec![s(&demo), "--operators".into(), s(&ops)],
                v(&["--out", "{OUT}"]),
            ]
            .concat(),
            inputs: vec![ops.clone()],
        },
        Case {
            what: "fit",
            args: [v(&["fit"]), vec![s(&train)], v(&["--out", "{OUT}"])].concat(),
            inputs: vec![train.clone()],
        },
        Case {
            what: "export",
            args: [
                v(&["export"]),
                vec![s(&train), "--fit".into(), s(&fit)],
                v(&["--out", "{OUT}"]),
            ]
            .concat(),
            inputs: vec![fit.clone(), train.clone()],
        },
        Case {
            what: "eval",
            args: [
                v(&["eval"]),
                vec![s(&bundle)],
                v(&["--test-seed", "1", "--goals", "1", "--out", "{OUT}"]),
            ]
            .concat(),
            inputs: vec![bundle.clone()],
        },
        Case {
            what: "review",
            args: [
                v(&["review"]),
                vec![s(&exec), "--bundle".into(), s(&bundle)],
                v(&["--no-open", "--annotations", "{OUT}"]),
            ]
            .concat(),
            inputs: vec![exec.clone(), bundle.clone()],
        },
        Case {
            what: "log recover",
            args: [v(&["log", "recover"]), vec![s(&exec_log)], v(&["{OUT}"])].concat(),
            inputs: vec![exec_log.clone()],
        },
        Case {
            what: "log export-candump",
            args: [
                v(&["log", "export-candump"]),
                vec![s(&exec_log)],
                v(&["{OUT}"]),
            ]
            .concat(),
            inputs: vec![exec_log.clone()],
        },
        Case {
            what: "log import-candump",
            args: [
                v(&["log", "import-candump"]),
                vec![s(&candump)],
                v(&["{OUT}"]),
            ]
            .concat(),
            inputs: vec![candump.clone()],
        },
    ];

    let mut failures = Vec::new();
    let mut runs = 0;
    for case in &cases {
        for input in &case.inputs {
            let before = std::fs::read(input).expect("input bytes");
            for (how, out) in aliases(&t, input) {
                runs += 1;
                let r = lfd(&with_out(&case.args, &out), Duration::from_secs(60));
                let err = text(&r.stderr);
                let after = std::fs::read(input).expect("input bytes");
                let named = err.contains(&s(&out)) && err.contains("same file");
                if r.status.code() != Some(1) || !named || after != before {
                    failures.push(format!(
                        "{} with the output naming {} {how}: exit {:?}, input {}, stderr: {}",
                        case.what,
                        input.display(),
                        r.status.code(),
                        if after == before {
                            "unchanged"
                        } else {
                            "CHANGED"
                        },
                        err.trim()
                    ));
                    std::fs::write(input, &before).expect("restore input");
                }
            }
        }
    }
    assert!(runs >= 60, "only {runs} runs");
    assert!(
        failures.is_empty(),
        "{} of {runs} cases did not refuse:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
