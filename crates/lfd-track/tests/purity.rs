//! `lfd-track` is pure: no I/O, no clock, no threads, in its source and in
//! its dependency tree (the racetrack worlds and the robot's runtime can
//! link it).

use std::path::Path;

use lfd_purity::Allow;
use lfd_purity::{PURE_CORE_CRATES as FORBIDDEN_CRATES, PURE_CORE_SOURCE as FORBIDDEN_SOURCE};

#[test]
fn source_uses_no_io_clock_or_threads() {
    let files = lfd_purity::assert_sources_pure(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        FORBIDDEN_SOURCE,
        &Allow::default(),
    );
    assert!(files > 3, "found the sources ({files} files)");
}

#[test]
fn dependency_tree_has_no_threads_sockets_or_clocks() {
    lfd_purity::assert_dependency_tree_pure(env!("CARGO_PKG_NAME"), FORBIDDEN_CRATES, &[]);
}
