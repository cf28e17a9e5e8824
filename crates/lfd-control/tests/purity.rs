//! `lfd-control` is pure: its source names no file, socket, clock, thread,
//! process or environment API, and its dependency tree holds nothing that
//! would bring them.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Text that must not appear in the crate's source (comments included: a
/// mention is as suspicious as a use).
const FORBIDDEN_SOURCE: &[&str] = &[
    "std::fs",
    "std::net",
    "std::time",
    "Instant",
    "SystemTime",
    "std::thread",
    "thread::spawn",
    "std::process",
    "std::env",
    "std::io",
    "File::",
    "libc",
    "unsafe ",
    "println!",
    "eprintln!",
    "static mut",
    "thread_local!",
];

/// Crates that would bring I/O, threads or clocks into the core.
const FORBIDDEN_CRATES: &[&str] = &[
    "lfd-can",
    "lfd-log",
    "lfd-robot",
    "lfd-sim",
    "mcap",
    "rayon",
    "tokio",
    "mio",
    "socketcan",
    "chrono",
    "time",
    "getrandom",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable source directory") {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn source_names_no_io_clock_or_thread() {
    let mut files = Vec::new();
    rust_files(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("src"),
        &mut files,
    );
    assert!(files.len() >= 4, "found the sources: {files:?}");
    let mut hits = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("utf-8 source");
        for (n, line) in text.lines().enumerate() {
            for pat in FORBIDDEN_SOURCE {
                if line.contains(pat) {
                    hits.push(format!("{}:{}: `{pat}` in: {line}", f.display(), n + 1));
                }
            }
        }
    }
    assert!(hits.is_empty(), "not pure:\n{}", hits.join("\n"));
}

#[test]
fn the_scan_would_catch_a_clock() {
    let sample = "let t = std::time::Instant::now();";
    assert!(FORBIDDEN_SOURCE.iter().any(|p| sample.contains(p)));
}

#[test]
fn dependency_tree_is_pure() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "-p",
            env!("CARGO_PKG_NAME"),
            "-e",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let names: Vec<&str> = text
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    for expected in ["lfd-rmp", "lfd-task", "lfd-policy"] {
        assert!(names.contains(&expected), "tree lists {expected}: {text}");
    }
    let bad: Vec<&&str> = names
        .iter()
        .filter(|n| FORBIDDEN_CRATES.contains(n))
        .collect();
    assert!(bad.is_empty(), "impure dependencies {bad:?} in:\n{text}");
}
