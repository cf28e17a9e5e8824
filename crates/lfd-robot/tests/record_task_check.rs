//! `lfd-record --task NAME` checks the task before it opens any interface:
//! an unknown task is a usage error (exit 2) naming the task, even when the
//! interface does not exist (no CAN interface is needed to run this).

use std::process::Command;

#[test]
fn an_unknown_task_is_refused_before_the_interface_is_opened() {
    let dir = std::env::temp_dir().join(format!("lfd-record-task-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let out = dir.join("never.mcap");
    let run = |task: &str| {
        Command::new(env!("CARGO_BIN_EXE_lfd-record"))
            .args(["--iface", "nosuchcan7", "--out"])
            .arg(&out)
            .args(["--kind", "demonstration", "--task", task, "--quiet"])
            .output()
            .expect("run lfd-record")
    };
    let r = run("no-such-task");
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains("no-such-task"), "{err}");
    assert!(
        !err.contains("nosuchcan7"),
        "the interface was opened first: {err}"
    );
    // A known task gets past the check and fails on the missing interface.
    let r = run("positioning");
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "stderr: {err}");
    assert!(err.contains("nosuchcan7"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&dir).expect("list").collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
