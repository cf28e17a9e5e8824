//! Writes the committed fixture bundle and its expectation:
//! `cargo run -p lfd-policy --example gen_fixtures` from anywhere.
//! Each file goes to a temporary name first and is renamed into place.

#[path = "../tests/support/fixture.rs"]
mod fixture;

use std::path::{Path, PathBuf};

fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

fn main() -> std::io::Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let (bytes, expect) = fixture::positioning_small();
    let bundle = root.join(fixture::BUNDLE_PATH);
    if let Some(dir) = bundle.parent() {
        std::fs::create_dir_all(dir)?;
    }
    write_atomically(&bundle, &bytes)?;
    write_atomically(&root.join(fixture::EXPECT_PATH), expect.as_bytes())?;
    println!(
        "wrote {} ({} bytes) and {}",
        fixture::BUNDLE_PATH,
        bytes.len(),
        fixture::EXPECT_PATH
    );
    Ok(())
}
