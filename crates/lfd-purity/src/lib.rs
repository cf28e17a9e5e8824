//! Purity checks for the pure crates of this workspace, used only as a
//! dev-dependency by their `tests/purity.rs`.
//!
//! Two checks, each given the calling crate's own lists. [`check_sources`]
//! reads every `.rs` file under a crate's `src/` and reports each line that
//! names a forbidden pattern (`std::fs`, `Instant`, `thread::spawn`, ...), as
//! `file:line: pattern`; comments count, since a mention is as suspicious as a
//! use. [`check_dependency_tree`] runs `cargo tree -e normal` for a package and
//! reports each forbidden crate it lists. Both return the violations as data;
//! [`assert_sources_pure`] and [`assert_dependency_tree_pure`] panic with all
//! of them, for use in a `#[test]`. What a crate may keep is said in
//! [`Allow`]; by default nothing is allowed.
//!
//! It has no dependencies beyond std, is not published, and is never a normal
//! dependency of anything: it reads files and runs `cargo`, which is what the
//! crates it checks must not do.

use std::fmt;
use std::io;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus};

/// Source text the pure core crates (`lfd-policy`, `lfd-task`, and with
/// additions `lfd-feedback`) must not contain: I/O, clocks, threads, printing.
pub const PURE_CORE_SOURCE: &[&str] = &[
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

/// Crates that would bring threads, sockets, clocks or heavy I/O into a pure
/// core crate's dependency tree.
pub const PURE_CORE_CRATES: &[&str] = &[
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
    // This workspace's adapters: files, sockets, logs, the runtime's loop.
    "lfd-can",
    "lfd-fs",
    "lfd-log",
    "lfd-dataset",
    "lfd-runtime",
    "lfd-robot",
    "lfd-rmp-sim",
    "lfd-world",
    "lfd-pipeline",
    "lfd-review",
];

/// Source text the simulator's libraries (`lfd-rmp-sim`, `lfd-world`) must
/// not contain: clocks, files, sockets, threads, processes, the environment,
/// SocketCAN and unseeded randomness. (They may name `std::io` where they
/// write logs into in-memory sinks; each crate says which files.)
pub const SIMULATION_SOURCE: &[&str] = &[
    "std::time",
    "std::fs",
    "std::net",
    "std::thread",
    "std::process",
    "std::env",
    "lfd_can",
    "libc",
    "Instant",
    "SystemTime",
    "from_entropy",
    "thread_rng",
];

/// Source text `lfd-control` forbids beyond [`PURE_CORE_SOURCE`]: the
/// runtime's core must not reach the OS at all, not even through `libc` or
/// `unsafe` code, nor keep global state.
pub const CONTROL_CORE_EXTRA_SOURCE: &[&str] = &["libc", "unsafe ", "static mut", "thread_local!"];

/// What a source scan lets through. `Allow::default()` lets nothing through.
#[derive(Debug, Clone, Copy, Default)]
pub struct Allow<'a> {
    /// Let a pattern through where it is the tail of a longer identifier:
    /// `AnnotationFile::parse` does not name `File::`, `File::open` does.
    pub inside_identifiers: bool,
    /// Files under `src/` that are not read, as paths relative to `src/`
    /// with `/` separators (`"simlog.rs"`, `"teachers/mod.rs"`); an entry
    /// ending in `/` leaves out a whole folder (`"bin/"`).
    pub files: &'a [&'a str],
}

impl Allow<'_> {
    fn skips(&self, relative: &str) -> bool {
        self.files.iter().any(|f| {
            if f.ends_with('/') {
                relative.starts_with(f)
            } else {
                relative == *f
            }
        })
    }

    fn matches(&self, line: &str, pattern: &str) -> bool {
        if !self.inside_identifiers {
            return line.contains(pattern);
        }
        line.match_indices(pattern).any(|(i, _)| {
            !line[..i]
                .chars()
                .next_back()
                .is_some_and(|c| c.is_alphanumeric() || c == '_')
        })
    }
}

/// One forbidden pattern on one source line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Violation {
    /// The file, as found under the scanned `src/`.
    pub file: PathBuf,
    /// 1-based line number.
    pub line: usize,
    /// The forbidden pattern found.
    pub pattern: String,
    /// The whole line, for the report.
    pub text: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}: `{}`: {}",
            self.file.display(),
            self.line,
            self.pattern,
            self.text.trim()
        )
    }
}

/// The outcome of [`check_sources`].
#[derive(Debug, Clone, Default)]
pub struct SourceScan {
    /// Every file read, sorted (allowed files are not in it).
    pub files: Vec<PathBuf>,
    /// Every forbidden pattern found, in file and line order.
    pub violations: Vec<Violation>,
}

/// The outcome of [`check_dependency_tree`].
#[derive(Debug, Clone, Default)]
pub struct TreeScan {
    /// Package names in the order `cargo tree` lists them (repeats kept).
    pub packages: Vec<String>,
    /// Forbidden crates the tree lists, each once, in order of appearance.
    pub violations: Vec<String>,
    /// The raw `cargo tree` output, for reports.
    pub listing: String,
}

/// Why a check could not run (as opposed to finding violations).
#[derive(Debug)]
pub enum Error {
    /// A source file or folder could not be read (or is not UTF-8).
    Read { path: PathBuf, source: io::Error },
    /// `cargo` could not be started.
    CargoSpawn { cargo: String, source: io::Error },
    /// `cargo tree` ran and failed.
    CargoTree {
        package: String,
        status: ExitStatus,
        stderr: String,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Read { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            Error::CargoSpawn { cargo, source } => write!(f, "cannot run `{cargo}`: {source}"),
            Error::CargoTree {
                package,
                status,
                stderr,
            } => write!(f, "`cargo tree -p {package}` failed ({status}):\n{stderr}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Read { source, .. } | Error::CargoSpawn { source, .. } => Some(source),
            Error::CargoTree { .. } => None,
        }
    }
}

/// The lines of `text` (read from `file`) that name a pattern of
/// `forbidden`, one violation per line and pattern.
pub fn scan_text(file: &Path, text: &str, forbidden: &[&str], allow: &Allow) -> Vec<Violation> {
    let mut found = Vec::new();
    for (n, line) in text.lines().enumerate() {
        for pattern in forbidden {
            if allow.matches(line, pattern) {
                found.push(Violation {
                    file: file.to_path_buf(),
                    line: n + 1,
                    pattern: (*pattern).to_owned(),
                    text: line.to_owned(),
                });
            }
        }
    }
    found
}

/// Scans every `.rs` file under `crate_dir/src` (recursively, except the
/// files `allow` leaves out) for the `forbidden` patterns.
pub fn check_sources(
    crate_dir: &Path,
    forbidden: &[&str],
    allow: &Allow,
) -> Result<SourceScan, Error> {
    let src = crate_dir.join("src");
    let mut all = Vec::new();
    rust_files(&src, &mut all)?;
    all.sort();
    let mut scan = SourceScan::default();
    for path in all {
        let relative = path
            .strip_prefix(&src)
            .unwrap_or(&path)
            .components()
            .map(|c| c.as_os_str().to_string_lossy())
            .collect::<Vec<_>>()
            .join("/");
        if allow.skips(&relative) {
            continue;
        }
        let text = std::fs::read_to_string(&path).map_err(|source| Error::Read {
            path: path.clone(),
            source,
        })?;
        scan.violations
            .extend(scan_text(&path, &text, forbidden, allow));
        scan.files.push(path);
    }
    Ok(scan)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), Error> {
    let read_error = |source| Error::Read {
        path: dir.to_path_buf(),
        source,
    };
    for entry in std::fs::read_dir(dir).map_err(read_error)? {
        let path = entry.map_err(read_error)?.path();
        if path.is_dir() {
            rust_files(&path, out)?;
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    Ok(())
}

/// Lists `package`'s normal (non-dev, non-build) dependency tree with
/// `cargo tree --offline` and reports the `forbidden` crates in it.
pub fn check_dependency_tree(package: &str, forbidden: &[&str]) -> Result<TreeScan, Error> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(&cargo)
        .args([
            "tree",
            "--offline",
            "-p",
            package,
            "-e",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        // Any directory of the workspace resolves `-p` the same way.
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .map_err(|source| Error::CargoSpawn {
            cargo: cargo.clone(),
            source,
        })?;
    if !out.status.success() {
        return Err(Error::CargoTree {
            package: package.to_owned(),
            status: out.status,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    let listing = String::from_utf8_lossy(&out.stdout).into_owned();
    let packages: Vec<String> = listing
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_owned)
        .collect();
    let mut violations: Vec<String> = Vec::new();
    for name in &packages {
        if forbidden.contains(&name.as_str()) && !violations.contains(name) {
            violations.push(name.clone());
        }
    }
    Ok(TreeScan {
        packages,
        violations,
        listing,
    })
}

/// [`check_sources`], panicking with every violation (or with why the scan
/// could not run, or if it read no file). Returns how many files it read, so
/// a test can also require that it saw the crate's sources.
#[track_caller]
pub fn assert_sources_pure(crate_dir: &Path, forbidden: &[&str], allow: &Allow) -> usize {
    let scan = match check_sources(crate_dir, forbidden, allow) {
        Ok(scan) => scan,
        Err(e) => panic!("source scan of {} could not run: {e}", crate_dir.display()),
    };
    assert!(
        !scan.files.is_empty(),
        "no .rs file under {}/src",
        crate_dir.display()
    );
    let lines: Vec<String> = scan.violations.iter().map(ToString::to_string).collect();
    assert!(
        lines.is_empty(),
        "forbidden in a pure crate ({} hits):\n{}",
        lines.len(),
        lines.join("\n")
    );
    scan.files.len()
}

/// [`check_dependency_tree`], panicking on any forbidden crate (or if
/// `cargo tree` fails). `must_list` names crates the tree is known to hold,
/// so an empty or garbled listing cannot pass.
#[track_caller]
pub fn assert_dependency_tree_pure(package: &str, forbidden: &[&str], must_list: &[&str]) {
    let tree = match check_dependency_tree(package, forbidden) {
        Ok(tree) => tree,
        Err(e) => panic!("dependency check of {package} could not run: {e}"),
    };
    for expected in must_list {
        assert!(
            tree.packages.iter().any(|p| p == expected),
            "the tree of {package} does not list {expected}:\n{}",
            tree.listing
        );
    }
    assert!(
        tree.violations.is_empty(),
        "forbidden dependencies {:?} in the tree of {package}:\n{}",
        tree.violations,
        tree.listing
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hits(text: &str, forbidden: &[&str], allow: &Allow) -> Vec<(usize, String)> {
        scan_text(Path::new("x.rs"), text, forbidden, allow)
            .into_iter()
            .map(|v| (v.line, v.pattern))
            .collect()
    }

    #[test]
    fn substring_matching_reports_every_line_and_pattern() {
        let text = "fn a() {}\nlet t = std::time::Instant::now();\n// std::fs here\n";
        let found = hits(
            text,
            &["std::time", "Instant", "std::fs"],
            &Allow::default(),
        );
        assert_eq!(
            found,
            [
                (2, "std::time".to_owned()),
                (2, "Instant".to_owned()),
                (3, "std::fs".to_owned())
            ]
        );
        // Without the allowance, a longer identifier still counts.
        assert_eq!(
            hits("AnnotationFile::parse(x)", &["File::"], &Allow::default()).len(),
            1
        );
    }

    #[test]
    fn identifier_allowance_sees_real_uses_only() {
        let allow = Allow {
            inside_identifiers: true,
            ..Allow::default()
        };
        assert_eq!(hits("let f = File::open(p);", &["File::"], &allow).len(), 1);
        assert!(hits("AnnotationFile::parse(x)", &["File::"], &allow).is_empty());
        assert_eq!(hits("use std::fs;", &["std::fs"], &allow).len(), 1);
        // One real use among tails is still a use.
        assert_eq!(hits("MyFile::a(); File::b()", &["File::"], &allow).len(), 1);
    }

    #[test]
    fn violations_print_as_file_line_pattern() {
        let v = &scan_text(
            Path::new("src/a.rs"),
            "\n  use std::fs;",
            &["std::fs"],
            &Allow::default(),
        )[0];
        assert_eq!(v.to_string(), "src/a.rs:2: `std::fs`: use std::fs;");
    }

    #[test]
    fn file_allowance_matches_whole_paths_and_folders() {
        let allow = Allow {
            files: &["simlog.rs", "bin/"],
            ..Allow::default()
        };
        assert!(allow.skips("simlog.rs"));
        assert!(allow.skips("bin/tool.rs"));
        assert!(!allow.skips("teachers/simlog.rs"));
        assert!(!allow.skips("binary.rs"));
    }

    #[test]
    fn this_crate_fails_its_own_source_scan() {
        // This crate reads files, so a scan for `std::fs` must find it; no
        // line holds a U+0001 control character.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let scan = check_sources(dir, &["std::fs", "\u{1}"], &Allow::default())
            .expect("own sources are readable");
        assert_eq!(scan.files.len(), 1, "{:?}", scan.files);
        assert!(scan.violations.iter().any(|v| v.pattern == "std::fs"));
        assert!(scan.violations.iter().all(|v| v.pattern == "std::fs"));
        // Leaving the only file out leaves nothing to find.
        let allow = Allow {
            files: &["lib.rs"],
            ..Allow::default()
        };
        let scan = check_sources(dir, &["std::fs"], &allow).expect("readable");
        assert!(scan.files.is_empty() && scan.violations.is_empty());
    }

    #[test]
    #[should_panic(expected = "forbidden in a pure crate")]
    fn the_source_assertion_panics_on_a_hit() {
        assert_sources_pure(
            Path::new(env!("CARGO_MANIFEST_DIR")),
            &["std::process"],
            &Allow::default(),
        );
    }

    #[test]
    fn a_missing_src_folder_is_an_error() {
        let e = check_sources(
            Path::new("/nonexistent/lfd-purity"),
            &["x"],
            &Allow::default(),
        );
        assert!(matches!(e, Err(Error::Read { .. })), "{e:?}");
    }

    #[test]
    fn the_tree_check_finds_a_listed_crate() {
        // `cargo tree` lists the root package itself, so forbidding it must
        // be reported: the check reads a real listing.
        let tree =
            check_dependency_tree("lfd-purity", &["lfd-purity", "tokio"]).expect("cargo tree runs");
        assert_eq!(tree.violations, ["lfd-purity"], "{}", tree.listing);
        assert_dependency_tree_pure("lfd-purity", &["tokio"], &["lfd-purity"]);
    }

    #[test]
    fn an_unknown_package_is_an_error() {
        let e = check_dependency_tree("lfd-no-such-package", &[]);
        assert!(matches!(e, Err(Error::CargoTree { .. })), "{e:?}");
    }
}
