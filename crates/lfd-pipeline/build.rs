//! Fingerprints the sources of every crate whose code decides what a
//! pipeline step computes, so that the software version stamped on outputs
//! (`SOFTWARE_VERSION`) changes whenever that code does, even when the
//! crate versions do not: a changed simulator, teacher, converter or
//! learner then recomputes every step instead of reusing stale results.
//! FNV-1a over the sorted paths and contents; no dependency.

use std::path::{Path, PathBuf};

/// The crates whose behaviour reaches pipeline outputs.
const CRATES: [&str; 12] = [
    "lfd-rmp",
    "lfd-task",
    "lfd-policy",
    "lfd-feedback",
    "lfd-log",
    "lfd-dataset",
    "lfd-control",
    "lfd-runtime",
    "lfd-rmp-sim",
    "lfd-world",
    "lfd-fs",
    "lfd-pipeline",
];

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs" || x == "toml") {
            out.push(p);
        }
    }
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default());
    let crates = manifest.join("..");
    let mut files = Vec::new();
    for c in CRATES {
        let root = crates.join(c);
        println!("cargo:rerun-if-changed={}", root.join("src").display());
        println!(
            "cargo:rerun-if-changed={}",
            root.join("Cargo.toml").display()
        );
        // Shipped operator sets and other compiled-in data.
        for sub in ["src", "operators"] {
            collect(&root.join(sub), &mut files);
        }
        files.push(root.join("Cargo.toml"));
    }
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for f in &files {
        let rel = f.strip_prefix(&crates).unwrap_or(f);
        eat(rel.to_string_lossy().as_bytes());
        eat(&[0]);
        eat(&std::fs::read(f).unwrap_or_default());
        eat(&[0]);
    }
    println!("cargo:rustc-env=LFD_SOURCE_FINGERPRINT={h:016x}");
}
