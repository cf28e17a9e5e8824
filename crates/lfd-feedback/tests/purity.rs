//! `lfd-feedback` is pure: no I/O, no clock, no threads, no randomness, in
//! its source and in its dependency tree.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Text that must not appear in the crate's source.
const FORBIDDEN_SOURCE: [&str; 18] = [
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
    "TcpStream",
    "UdpSocket",
    "println!",
    "eprintln!",
    "rayon",
    "rand::",
    "HashMap",
];

/// Crates that would bring threads, sockets, clocks, randomness or heavy I/O.
const FORBIDDEN_CRATES: [&str; 16] = [
    "rayon",
    "rayon-core",
    "crossbeam-utils",
    "crossbeam-deque",
    "tokio",
    "mio",
    "socket2",
    "socketcan",
    "mcap",
    "arrow",
    "parquet",
    "chrono",
    "time",
    "getrandom",
    "rand",
    "lfd-log",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable src dir") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Whether `pat` occurs in `line` not as the tail of a longer identifier
/// (`AnnotationFile::parse` is not `File::`).
fn contains_token(line: &str, pat: &str) -> bool {
    line.match_indices(pat).any(|(i, _)| {
        !line[..i]
            .chars()
            .next_back()
            .is_some_and(|c| c.is_alphanumeric() || c == '_')
    })
}

#[test]
fn token_matching_sees_real_uses_only() {
    assert!(contains_token("let f = File::open(p);", "File::"));
    assert!(!contains_token("AnnotationFile::parse(x)", "File::"));
    assert!(contains_token("use std::fs;", "std::fs"));
}

#[test]
fn source_uses_no_io_clock_threads_or_randomness() {
    let mut files = Vec::new();
    rust_files(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src"),
        &mut files,
    );
    assert!(files.len() > 5, "found the sources");
    let mut hits = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("utf-8 source");
        for (n, line) in text.lines().enumerate() {
            for pat in FORBIDDEN_SOURCE {
                if contains_token(line, pat) {
                    hits.push(format!("{}:{}: `{pat}`: {line}", f.display(), n + 1));
                }
            }
        }
    }
    assert!(
        hits.is_empty(),
        "forbidden in a pure crate:\n{}",
        hits.join("\n")
    );
}

#[test]
fn dependency_tree_has_no_threads_sockets_clocks_or_randomness() {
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
    assert!(names.contains(&"toml"), "tree lists dependencies: {text}");
    let bad: Vec<&&str> = names
        .iter()
        .filter(|n| FORBIDDEN_CRATES.contains(n))
        .collect();
    assert!(bad.is_empty(), "forbidden dependencies {bad:?} in:\n{text}");
}
