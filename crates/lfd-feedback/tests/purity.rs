//! `lfd-feedback` is pure: no I/O, no clock, no threads, no randomness, in
//! its source and in its dependency tree.

use std::path::Path;

use lfd_purity::Allow;

/// The pure core's forbidden source text, plus randomness and unordered maps
/// (their iteration order would break byte-identical output).
fn forbidden_source() -> Vec<&'static str> {
    [lfd_purity::PURE_CORE_SOURCE, &["rand::", "HashMap"]].concat()
}

/// The pure core's forbidden crates, plus randomness and the log crate.
fn forbidden_crates() -> Vec<&'static str> {
    [lfd_purity::PURE_CORE_CRATES, &["rand", "lfd-log"]].concat()
}

/// Names such as `AnnotationFile::parse` end in a forbidden pattern without
/// naming it, so a pattern counts only where it starts an identifier.
const ALLOW: Allow = Allow {
    inside_identifiers: true,
    files: &[],
};

#[test]
fn token_matching_sees_real_uses_only() {
    let hits =
        |line: &str| lfd_purity::scan_text(Path::new("x.rs"), line, &forbidden_source(), &ALLOW);
    assert_eq!(hits("let f = File::open(p);").len(), 1);
    assert!(hits("AnnotationFile::parse(x)").is_empty());
    assert_eq!(hits("use std::fs;").len(), 1);
}

#[test]
fn source_uses_no_io_clock_threads_or_randomness() {
    let files = lfd_purity::assert_sources_pure(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        &forbidden_source(),
        &ALLOW,
    );
    assert!(files > 5, "found the sources ({files} files)");
}

#[test]
fn dependency_tree_has_no_threads_sockets_clocks_or_randomness() {
    lfd_purity::assert_dependency_tree_pure(env!("CARGO_PKG_NAME"), &forbidden_crates(), &["toml"]);
}
