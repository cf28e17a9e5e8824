//! `lfd-feedback` is pure: no I/O, no clock, no threads, no randomness, in
//! its source and in its dependency tree.

use std::path::Path;

use lfd_purity::Allow;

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

/// Names such as `AnnotationFile::parse` end in a forbidden pattern without
/// naming it, so a pattern counts only where it starts an identifier.
const ALLOW: Allow = Allow {
    inside_identifiers: true,
    files: &[],
};

#[test]
fn token_matching_sees_real_uses_only() {
    let hits =
        |line: &str| lfd_purity::scan_text(Path::new("x.rs"), line, &FORBIDDEN_SOURCE, &ALLOW);
    assert_eq!(hits("let f = File::open(p);").len(), 1);
    assert!(hits("AnnotationFile::parse(x)").is_empty());
    assert_eq!(hits("use std::fs;").len(), 1);
}

#[test]
fn source_uses_no_io_clock_threads_or_randomness() {
    let files = lfd_purity::assert_sources_pure(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        &FORBIDDEN_SOURCE,
        &ALLOW,
    );
    assert!(files > 5, "found the sources ({files} files)");
}

#[test]
fn dependency_tree_has_no_threads_sockets_clocks_or_randomness() {
    lfd_purity::assert_dependency_tree_pure(env!("CARGO_PKG_NAME"), &FORBIDDEN_CRATES, &["toml"]);
}
