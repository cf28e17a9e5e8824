//! `lfd-control` is pure: its source names no file, socket, clock, thread,
//! process or environment API, and its dependency tree holds nothing that
//! would bring them.

use std::path::Path;

use lfd_purity::Allow;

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
    "lfd-rmp-sim",
    "lfd-world",
    "lfd-runtime",
    "mcap",
    "rayon",
    "tokio",
    "mio",
    "socketcan",
    "chrono",
    "time",
    "getrandom",
];

#[test]
fn source_names_no_io_clock_or_thread() {
    let files = lfd_purity::assert_sources_pure(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        FORBIDDEN_SOURCE,
        &Allow::default(),
    );
    assert!(files >= 4, "found the sources ({files} files)");
}

#[test]
fn the_scan_would_catch_a_clock() {
    let sample = "let t = std::time::Instant::now();";
    assert!(FORBIDDEN_SOURCE.iter().any(|p| sample.contains(p)));
}

#[test]
fn dependency_tree_is_pure() {
    lfd_purity::assert_dependency_tree_pure(
        env!("CARGO_PKG_NAME"),
        FORBIDDEN_CRATES,
        &["lfd-rmp", "lfd-task", "lfd-policy"],
    );
}
