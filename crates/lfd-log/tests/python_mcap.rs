//! Interoperability: the PyPI `mcap` package reads a log we wrote and sees
//! the same frames, JSON messages, metadata and attachments. Skipped, loudly,
//! where python3 or its `mcap` package is missing (`pip install mcap`).

mod common;

use std::path::Path;
use std::process::Command;

use common::{TempDir, meta};
use lfd_log::{Direction, LogWriter, TeleopCommand, WriterOptions};
use lfd_rmp::CanFrame;

fn python_with_mcap() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn pypi_mcap_reads_our_log() {
    if !python_with_mcap() {
        eprintln!(
            "SKIPPED pypi_mcap_reads_our_log: python3 with the `mcap` package is not installed \
             (pip install mcap)"
        );
        return;
    }
    let dir = TempDir::new("python");
    let path = dir.path("py.mcap");
    let mut w = LogWriter::create(&path, &meta(), WriterOptions::default()).expect("create");
    let iface = w.add_interface("vcan0");
    let t0 = 1_436_509_052_249_713_000u64;
    for i in 0..2_500u64 {
        let f = CanFrame::new(0x400 + (i % 8) as u32, &(i as u32).to_be_bytes()).expect("frame");
        let dir = if i % 10 == 9 {
            Direction::Tx
        } else {
            Direction::Rx
        };
        w.write_can(dir, iface, t0 + i * 1_000_000, &f)
            .expect("write");
        w.tick(t0 + i * 1_000_000).expect("tick");
    }
    w.write_teleop(
        t0,
        &TeleopCommand {
            velocity_mps: 0.25,
            turn_radps: -0.5,
            velocity_counts: 82,
            turn_counts: -223,
            source: "script:test".into(),
        },
    )
    .expect("teleop");
    w.attach("notes.txt", "text/plain", t0, b"hello")
        .expect("attach");
    w.finish().expect("finish");

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_with_python.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&path)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "python reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("python output is JSON");
    assert_eq!(v["counts"]["/can/rx"], 2_250);
    assert_eq!(v["counts"]["/can/tx"], 250);
    assert_eq!(v["counts"]["/teleop/command"], 1);
    assert_eq!(v["statistics_message_count"], 2_501);
    let first = &v["frames"][0];
    assert_eq!(first[0], "/can/rx");
    assert_eq!(first[1], 0);
    assert_eq!(first[2], 0x400);
    assert_eq!(first[3], "00000000");
    assert_eq!(first[4], t0);
    let tenth = &v["frames"][9];
    assert_eq!(
        (tenth[0].as_str(), tenth[2].as_u64()),
        (Some("/can/tx"), Some(0x401))
    );
    assert_eq!(v["json"][0][2]["source"], "script:test");
    assert_eq!(v["schemas"]["/teleop/command"][1], "jsonschema");
    assert_eq!(v["schemas"]["/can/rx"][1], "lfd-can-frame-v1");
    assert_eq!(v["metadata"]["lfd"]["robot_model"], "rmp200");
    assert_eq!(v["metadata"]["lfd.interfaces"]["0"], "vcan0");
    assert_eq!(v["attachments"][0][0], "notes.txt");
}
