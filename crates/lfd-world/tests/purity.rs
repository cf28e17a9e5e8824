//! The worlds and teachers are sans-io: no clock, no socket, no thread, no
//! unseeded randomness. Two modules are left out on purpose: `simlog.rs`
//! and `world.rs` write logs into in-memory sinks (`std::io::Cursor` and a
//! sink that keeps nothing), and `files.rs` is the one place that writes
//! files the caller asked for (through `lfd-fs`).

#[test]
fn library_is_sans_io() {
    let allow = lfd_purity::Allow {
        inside_identifiers: false,
        files: &["files.rs"],
    };
    let files = lfd_purity::assert_sources_pure(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")),
        lfd_purity::SIMULATION_SOURCE,
        &allow,
    );
    // lib, world, goals, records, simlog, files and the teachers, at least.
    assert!(files >= 9, "found the sources ({files} files)");
}
