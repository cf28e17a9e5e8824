//! Writes the committed fixture bundles (one per policy kind: lwr, bc, fps,
//! dwl) and their expectations:
//! `cargo run -p lfd-policy --example gen_fixtures` from anywhere.
//! Each file is written to a temporary beside it and renamed into place
//! (`lfd_fs::write_atomically`).

#[path = "../tests/support/fixture.rs"]
mod fixture;

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    for f in fixture::all() {
        let bundle = root.join(f.bundle_path);
        if let Some(dir) = bundle.parent()
            && let Err(e) = std::fs::create_dir_all(dir)
        {
            eprintln!(
                "gen_fixtures: cannot create {}: {}",
                dir.display(),
                lfd_fs::describe_io(&e)
            );
            return ExitCode::FAILURE;
        }
        for (path, bytes) in [
            (bundle, f.bytes.as_slice()),
            (root.join(f.expect_path), f.expect.as_bytes()),
        ] {
            if let Err(e) = lfd_fs::write_atomically(&path, bytes) {
                eprintln!("gen_fixtures: {e}");
                return ExitCode::FAILURE;
            }
        }
        println!(
            "wrote {} ({}, {} bytes) and {}",
            f.bundle_path,
            f.kind,
            f.bytes.len(),
            f.expect_path
        );
    }
    ExitCode::SUCCESS
}
