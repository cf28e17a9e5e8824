//! Errors a user meets before any bus traffic: these run everywhere, with or
//! without SocketCAN in the kernel.

use std::process::Command;

use lfd_system_tests::{bin, scratch};

#[test]
fn recorder_names_a_missing_interface_and_leaves_no_log() {
    let dir = scratch("noiface");
    let log = dir.join("x.mcap");
    let out = Command::new(bin("lfd-record"))
        .args([
            "--iface",
            "nosuchcan7",
            "--out",
            log.to_str().expect("UTF-8 path"),
            "--kind",
            "demonstration",
            "--task",
            "positioning",
        ])
        .output()
        .expect("run lfd-record");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("nosuchcan7"),
        "error does not name the interface: {stderr}"
    );
    assert!(!log.exists() && !lfd_log::partial_path(&log).exists());
}

#[test]
fn teleop_and_simulator_name_a_missing_interface() {
    let dir = scratch("noiface-teleop");
    let script = dir.join("stop.txt");
    std::fs::write(&script, "0.0 set 0 0\n1.0 end\n").expect("write script");
    let script = script.to_str().expect("utf-8 path").to_string();
    for (name, args) in [
        (
            "lfd-teleop",
            vec!["--iface", "nosuchcan8", "--script", script.as_str()],
        ),
        (
            "lfd-rmp-sim",
            vec!["--iface", "nosuchcan9", "--duration-s", "1"],
        ),
    ] {
        let out = Command::new(bin(name))
            .args(&args)
            .stdin(std::process::Stdio::null())
            .output()
            .expect("run");
        assert!(
            !out.status.success(),
            "{name} succeeded on a missing interface"
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains(args[1]),
            "{name}: error does not name the interface: {stderr}"
        );
    }
}
