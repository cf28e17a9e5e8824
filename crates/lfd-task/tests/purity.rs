//! `lfd-task` is pure: no I/O, no clock, no threads, in its source and in
//! its dependency tree.

use std::path::Path;

use lfd_purity::Allow;

/// Text that must not appear in the crate's source.
const FORBIDDEN_SOURCE: [&str; 16] = [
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
];

/// Crates that would bring threads, sockets, clocks or heavy I/O.
const FORBIDDEN_CRATES: [&str; 14] = [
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
];

#[test]
fn source_uses_no_io_clock_or_threads() {
    let files = lfd_purity::assert_sources_pure(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        &FORBIDDEN_SOURCE,
        &Allow::default(),
    );
    assert!(files > 3, "found the sources ({files} files)");
}

#[test]
fn dependency_tree_has_no_threads_sockets_or_clocks() {
    lfd_purity::assert_dependency_tree_pure(
        env!("CARGO_PKG_NAME"),
        &FORBIDDEN_CRATES,
        &["nalgebra"],
    );
}
