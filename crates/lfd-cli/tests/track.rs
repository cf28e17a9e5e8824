//! `lfd track` end to end: the shipped tracks check, `generate` is seeded
//! and never replaces a file, bad files are refused with the file and the
//! reason.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lfd_testkit::ScratchDir;

fn lfd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfd"))
        .args(args)
        .output()
        .expect("run lfd")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

fn shipped(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tracks")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn shipped_tracks_check_and_say_their_length() {
    let r = lfd(&[
        "track",
        "check",
        &shipped("simplified-racetrack.toml"),
        &shipped("thesis-racetrack.toml"),
        "--json",
    ]);
    assert!(r.status.success(), "{}", text(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).expect("JSON");
    let length = v[0]["length_m"].as_f64().expect("length");
    assert!((length - 10.34).abs() < 1e-3, "{v}");
    assert_eq!(v[1]["name"], "thesis-racetrack");
}

#[test]
fn generate_is_seeded_and_never_replaces_a_file() {
    let t = ScratchDir::new("cli-track-gen");
    let (a, b, c) = (t.path("a.toml"), t.path("b.toml"), t.path("c.toml"));
    for (seed, out) in [("7", &a), ("7", &b), ("8", &c)] {
        let r = lfd(&["track", "generate", "--seed", seed, "--out", p(out)]);
        assert!(r.status.success(), "{}", text(&r.stderr));
    }
    let read = |f: &Path| std::fs::read_to_string(f).expect("written");
    assert_eq!(read(&a), read(&b));
    assert_ne!(read(&a), read(&c));
    assert!(read(&a).contains("--seed 7"), "says how it was made");
    let r = lfd(&["track", "check", p(&a)]);
    assert!(r.status.success(), "{}", text(&r.stderr));
    // The file is the generator's track (after its header line).
    let (_, track) =
        lfd_track::generate(8, &lfd_track::GenerateOptions::default()).expect("generates");
    let before = read(&c);
    assert_eq!(
        before.lines().skip(1).collect::<Vec<_>>(),
        track.to_toml("").lines().collect::<Vec<_>>()
    );
    // An existing file stays as it was.
    let r = lfd(&["track", "generate", "--seed", "9", "--out", p(&c)]);
    assert_eq!(r.status.code(), Some(1));
    let err = text(&r.stderr);
    assert!(
        err.contains("c.toml") && err.contains("never replaces"),
        "{err}"
    );
    assert_eq!(read(&c), before);
    // Options the generator cannot meet are refused.
    let r = lfd(&[
        "track",
        "generate",
        "--seed",
        "1",
        "--length-m",
        "0.1",
        "--out",
        p(&t.path("d.toml")),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(!t.path("d.toml").exists());
}

#[test]
fn bad_track_files_are_refused_with_file_and_reason() {
    let t = ScratchDir::new("cli-track-bad");
    let cases = [
        ("syntax.toml", "version = 1\nname = \n", "syntax.toml:2:"),
        (
            "narrow.toml",
            "version = 1\nname = \"n\"\nwidth_m = 0.5\ncentreline_m = [[0.0, 0.0], [2.0, 0.0]]\n",
            "not wider than the robot",
        ),
        (
            "cross.toml",
            "version = 1\nname = \"x\"\nwidth_m = 0.5\n\
             centreline_m = [[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [5.0, 5.0], [5.0, -5.0]]\n",
            "crosses itself",
        ),
    ];
    for (name, body, want) in cases {
        let f = t.path(name);
        std::fs::write(&f, body).expect("write");
        let r = lfd(&["track", "check", p(&f), "--json"]);
        assert_eq!(r.status.code(), Some(1), "{name}");
        let err = text(&r.stderr);
        assert!(err.contains(name) && err.contains(want), "{name}: {err}");
        let v: serde_json::Value = serde_json::from_slice(&r.stdout).expect("JSON error");
        assert!(v["error"].as_str().is_some_and(|e| e.contains(want)), "{v}");
    }
    let r = lfd(&["track", "check", "/nonexistent/track.toml"]);
    assert_eq!(r.status.code(), Some(1));
    assert!(text(&r.stderr).contains("/nonexistent/track.toml"));
}
