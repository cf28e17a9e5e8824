//! `lfd-control` is pure: its source names no file, socket, clock, thread,
//! process or environment API, and its dependency tree holds nothing that
//! would bring them.

use std::path::Path;

use lfd_purity::Allow;

/// Text that must not appear in the crate's source (comments included: a
/// mention is as suspicious as a use): the pure core's list and the control
/// core's additions, both from `lfd-purity`.
fn forbidden_source() -> Vec<&'static str> {
    let mut v = lfd_purity::PURE_CORE_SOURCE.to_vec();
    v.extend_from_slice(lfd_purity::CONTROL_CORE_EXTRA_SOURCE);
    v
}

#[test]
fn source_names_no_io_clock_or_thread() {
    let files = lfd_purity::assert_sources_pure(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        &forbidden_source(),
        &Allow::default(),
    );
    assert!(files >= 4, "found the sources ({files} files)");
}

#[test]
fn the_scan_would_catch_a_clock() {
    let sample = "let t = std::time::Instant::now();";
    assert!(forbidden_source().iter().any(|p| sample.contains(p)));
    let sample = "unsafe { libc::clock_gettime(0, p) }";
    assert!(forbidden_source().iter().any(|p| sample.contains(p)));
}

#[test]
fn dependency_tree_is_pure() {
    lfd_purity::assert_dependency_tree_pure(
        env!("CARGO_PKG_NAME"),
        lfd_purity::PURE_CORE_CRATES,
        &["lfd-rmp", "lfd-task", "lfd-policy"],
    );
}
