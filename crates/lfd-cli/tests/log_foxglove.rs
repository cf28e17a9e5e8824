//! `lfd log foxglove IN OUT` through the built binary, on the committed
//! fixture logs (written before the Foxglove channels existed, and kept so
//! by design): the output carries the channels, every message valid
//! against Foxglove's own schemas, one pose per status cycle of interface
//! 0, the goal of each episode; every other record is copied unchanged; a
//! second rebuild gives the same channels, not twice as many; an output
//! that is the input, or a missing input, is refused by name.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lfd_log::foxglove::{LOG_TOPIC, POSE_TOPIC, SCENE_TOPIC, is_foxglove_topic};
use lfd_log::{LogReader, LogRecord};
use lfd_testkit::ScratchDir;
use lfd_testkit::foxglove::check_foxglove_channels;

fn lfd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .output()
        .expect("run lfd")
}

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

fn records(path: &Path) -> Vec<LogRecord> {
    LogReader::open(path)
        .expect("opens")
        .map(|r| r.expect("reads"))
        .collect()
}

fn not_derived(recs: &[LogRecord]) -> Vec<&LogRecord> {
    recs.iter()
        .filter(|r| !matches!(r, LogRecord::Json { channel, .. } if is_foxglove_topic(channel)))
        .collect()
}

#[test]
fn an_old_log_gets_the_channels_and_keeps_everything_else() {
    let dir = ScratchDir::new("cli-log-foxglove");
    for name in ["demo-positioning.mcap", "exec-positioning.mcap"] {
        let input = fixture(&format!("fixtures/logs/{name}"));
        let before = std::fs::read(&input).expect("fixture");
        let old = records(&input);
        assert!(
            not_derived(&old).len() == old.len(),
            "{name}: the fixture is an old log"
        );
        let out = dir.path(name);
        let run = lfd(&["log", "foxglove", "--json", p(&input), p(&out)]);
        assert!(
            run.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&run.stdout).expect("json report");
        assert_eq!(report["messages_dropped"], 0, "{report}");
        assert_eq!(report["foxglove_messages_replaced"], 0, "{report}");
        assert_eq!(
            std::fs::read(&input).expect("fixture"),
            before,
            "input untouched"
        );

        let new = records(&out);
        assert_eq!(
            not_derived(&new),
            not_derived(&old),
            "{name}: copied as it was"
        );
        let got = check_foxglove_channels(LogReader::open(&out).expect("opens"));
        let statuses = old
            .iter()
            .filter(|r| matches!(r, LogRecord::Status { rec, .. } if rec.iface == 0))
            .count();
        assert_eq!(got[POSE_TOPIC].len(), statuses, "{name}");
        let episodes = old
            .iter()
            .filter(|r| matches!(r, LogRecord::Episode { .. }))
            .count();
        assert!(got[LOG_TOPIC].len() >= episodes, "{name}");
        let goals = got[SCENE_TOPIC]
            .iter()
            .filter(|s| {
                s["entities"][0]["id"]
                    .as_str()
                    .is_some_and(|id| id.starts_with("goal/"))
            })
            .count();
        assert_eq!(goals, episodes / 2, "{name}: one goal per episode");

        // Rebuilt again: replaced, not doubled.
        let again = dir.path(&format!("again-{name}"));
        let run = lfd(&["log", "foxglove", p(&out), p(&again)]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(
            String::from_utf8_lossy(&run.stdout).contains("replaced"),
            "{}",
            String::from_utf8_lossy(&run.stdout)
        );
        assert_eq!(
            check_foxglove_channels(LogReader::open(&again).expect("opens")),
            got
        );
    }
}

#[test]
fn the_input_is_never_the_output_and_errors_name_the_file() {
    let dir = ScratchDir::new("cli-log-foxglove-refuse");
    let log = dir.path("a.mcap");
    std::fs::copy(fixture("fixtures/logs/demo-positioning.mcap"), &log).expect("copy");
    let before = std::fs::read(&log).expect("read");
    let run = lfd(&["log", "foxglove", p(&log), p(&log)]);
    assert_eq!(run.status.code(), Some(1));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("a.mcap"), "{err}");
    assert_eq!(std::fs::read(&log).expect("read"), before);

    let missing = dir.path("missing.mcap");
    let out = dir.path("out.mcap");
    let run = lfd(&["log", "foxglove", p(&missing), p(&out)]);
    assert_eq!(run.status.code(), Some(1));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("missing.mcap"), "{err}");
    assert!(!out.exists());
}
