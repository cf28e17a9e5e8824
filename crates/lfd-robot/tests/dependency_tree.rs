//! Invariant: the on-robot binaries link no arrow, no parquet and no web
//! server (DESIGN.md, invariant 1). Read from `cargo tree`, so a dependency
//! that sneaks in through any path fails here.

use std::process::Command;

/// Crate names, or name prefixes ending in `*`, that must not be linked.
const FORBIDDEN: &[&str] = &[
    "arrow*",
    "parquet",
    "datafusion*",
    "polars*",
    // Web servers and their stacks (the review server lives in lfd-cli).
    "axum*",
    "hyper*",
    "actix*",
    "warp",
    "tiny_http",
    "rouille",
    "rocket*",
    "tide",
    "poem*",
    "salvo*",
    "tower-http",
    // Our offline crates.
    "lfd-cli",
    "lfd-dataset",
    "lfd-review",
    "lfd-pipeline",
];

fn is_forbidden(name: &str) -> bool {
    FORBIDDEN.iter().any(|f| match f.strip_suffix('*') {
        Some(prefix) => name.starts_with(prefix),
        None => name == *f,
    })
}

#[test]
fn no_arrow_parquet_or_web_server() {
    let cargo = env!("CARGO");
    let out = Command::new(cargo)
        .args([
            "tree",
            "-p",
            "lfd-robot",
            "-e",
            "normal",
            "--prefix",
            "none",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap_or_else(|e| panic!("cannot run `{cargo} tree` (is cargo installed?): {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "`cargo tree` failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let names: Vec<&str> = stdout
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    // The listing is the real tree, not an empty or garbled one, and it
    // covers lfd-run's dependencies (the control core, the policy, kiddo).
    for expected in [
        "lfd-robot",
        "lfd-rmp",
        "lfd-can",
        "lfd-log",
        "mcap",
        "libc",
        "lfd-control",
        "lfd-policy",
        "lfd-task",
        "kiddo",
    ] {
        assert!(
            names.contains(&expected),
            "`{expected}` missing from cargo tree output:\n{stdout}"
        );
    }
    let bad: Vec<&&str> = names.iter().filter(|n| is_forbidden(n)).collect();
    assert!(
        bad.is_empty(),
        "lfd-robot links forbidden crates {bad:?}; full tree:\n{stdout}"
    );
}

#[test]
fn the_filter_catches_what_it_should() {
    for n in [
        "arrow-array",
        "arrow",
        "parquet",
        "hyper-util",
        "axum",
        "lfd-dataset",
    ] {
        assert!(is_forbidden(n), "{n}");
    }
    for n in [
        "mcap",
        "lfd-log",
        "libc",
        "serde_json",
        "zstd",
        "parquetish-not",
    ] {
        assert!(!is_forbidden(n), "{n}");
    }
}
