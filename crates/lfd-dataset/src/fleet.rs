//! Fleet datasets: many logs into one Hive-partitioned directory that query
//! engines (DuckDB, polars, Spark) read as one table.
//!
//! `DIR/robot=R/task=T/date=D/part-NNNN.parquet`, one steps file per log
//! (`NNNN` is the log's 0-based position on the command line), for any
//! subset of the keys in the order given, and `DIR/_manifest.json` listing
//! every file with its partition values, rows, own SHA-256 and the SHA-256 of
//! the log it was made from. The partition values of a log:
//! - `robot`: the log metadata's `robot` entry (a robot's own name, when the
//!   recorder was given one), else its robot profile's name;
//! - `task`: `--task` if given, else the task of the log's first episode;
//! - `date`: the UTC date (`YYYY-MM-DD`) of the log's first episode start
//!   (a log that runs past midnight stays under the day it started).
//!
//! Values are escaped the way Hive escapes them (`%XX` for anything but
//! ASCII letters, digits, `.`, `_` and `-`). Logs convert in parallel on
//! `threads` scoped threads; each file depends only on its log and the
//! options, so the directory is byte-identical whatever the thread count.
//! The directory is written under a temporary name beside it and renamed
//! into place; an existing directory is refused, never merged into.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use crate::convert::log_facts;
use crate::{ConversionReport, ConvertOptions, Error, Reconcile, Software, convert, sha256_file};

/// The dataset-level manifest's file name inside the directory.
pub const FLEET_MANIFEST: &str = "_manifest.json";

/// `kind` of a fleet manifest.
pub const FLEET_KIND: &str = "lfd.fleet-dataset";

/// Version of the fleet manifest layout.
pub const FLEET_VERSION: u32 = 1;

/// Largest fleet manifest read back (bytes).
const MANIFEST_LIMIT_BYTES: u64 = 64 << 20;

/// A partition key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum PartitionKey {
    /// The robot (metadata `robot`, else the profile name).
    Robot,
    /// The task.
    Task,
    /// The UTC date of the log's first episode start.
    Date,
}

impl PartitionKey {
    /// The column name in paths and queries.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Robot => "robot",
            Self::Task => "task",
            Self::Date => "date",
        }
    }
}

/// What to convert and how.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetOptions {
    /// The logs; a log's position names its file (`part-NNNN`).
    pub logs: Vec<PathBuf>,
    /// The task for every log, or None: each log's first episode's task.
    pub task: Option<String>,
    /// The directory to create.
    pub out_dir: PathBuf,
    /// Partition keys, outermost first (may be empty).
    pub partition_by: Vec<PartitionKey>,
    /// Worker threads (at least 1).
    pub threads: usize,
    /// As for one file: steps per second.
    pub rate_hz: f64,
    /// As for one file: the gap rule.
    pub max_gap_cycles: u32,
    /// As for one file.
    pub allow_truncated: bool,
    /// As for one file.
    pub reconcile: Reconcile,
}

/// A partition value of one file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartitionValue {
    /// `robot`, `task` or `date`.
    pub key: String,
    /// The value (unescaped).
    pub value: String,
}

/// The log a file was made from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetInput {
    /// File name (no directory).
    pub name: String,
    /// SHA-256 of the log, lowercase hex.
    pub sha256: String,
    /// Its size.
    pub bytes: u64,
}

/// One file of a fleet dataset.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetFile {
    /// Path relative to the directory, `/`-separated.
    pub path: String,
    /// Its partition values, in `partition_by` order.
    pub partition: Vec<PartitionValue>,
    /// Task whose observation filled `z`.
    pub task: String,
    /// Rows.
    pub rows: u64,
    /// SHA-256 of the file itself.
    pub sha256: String,
    /// Its size.
    pub bytes: u64,
    /// The log.
    pub input: FleetInput,
}

/// `DIR/_manifest.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetManifest {
    /// [`FLEET_KIND`].
    pub kind: String,
    /// [`FLEET_VERSION`].
    pub version: u32,
    /// The converter.
    pub software: Software,
    /// Partition keys, outermost first.
    pub partition_by: Vec<String>,
    /// Total rows.
    pub rows: u64,
    /// Every file, in log order.
    pub files: Vec<FleetFile>,
}

/// What a fleet conversion did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FleetReport {
    /// The directory written.
    pub output_dir: String,
    /// False when a log was read only in part (`allow_truncated`).
    pub complete: bool,
    /// The manifest written.
    pub manifest: FleetManifest,
    /// Each log's conversion report, in log order.
    pub reports: Vec<ConversionReport>,
}

impl std::fmt::Display for FleetReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}: {} rows in {} files from {} logs{}",
            self.output_dir,
            self.manifest.rows,
            self.manifest.files.len(),
            self.reports.len(),
            if self.complete {
                ""
            } else {
                " (some logs read only in part: see --json)"
            }
        )?;
        for file in &self.manifest.files {
            writeln!(
                f,
                "  {}: {} rows from {}",
                file.path, file.rows, file.input.name
            )?;
        }
        Ok(())
    }
}

/// Hive's escaping of a partition value.
pub fn hive_escape(value: &str) -> String {
    if value.is_empty() {
        return "__HIVE_DEFAULT_PARTITION__".to_string();
    }
    let mut out = String::with_capacity(value.len());
    for b in value.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-') {
            out.push(char::from(b));
        } else {
            out.push('%');
            out.push_str(&format!("{b:02X}"));
        }
    }
    if out == "." || out == ".." {
        out = out.replace('.', "%2E");
    }
    out
}

/// The UTC calendar date of a Unix time in nanoseconds, `YYYY-MM-DD`.
pub fn utc_date(time_ns: u64) -> String {
    let days = i64::try_from(time_ns / 86_400_000_000_000).unwrap_or(i64::MAX / 2);
    // Days since 1970-01-01 to a proleptic Gregorian date, by 400-year eras
    // of 146097 days counted from 0000-03-01.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

/// One log's plan: where its file goes and with which task.
struct Plan {
    task: String,
    partition: Vec<PartitionValue>,
    rel_path: String,
}

fn plan(i: usize, log: &Path, opts: &FleetOptions) -> Result<Plan, Error> {
    let (meta, first) = log_facts(log)?;
    let task = match (&opts.task, &first) {
        (Some(t), _) => t.clone(),
        (None, Some((t, _))) => t.clone(),
        (None, None) => {
            return Err(Error::refused(
                log,
                "has no `/episode` start, so its task is unknown: pass --task",
            ));
        }
    };
    let mut partition = Vec::new();
    let mut rel = String::new();
    for key in &opts.partition_by {
        let value = match key {
            PartitionKey::Robot => meta
                .extra
                .get("robot")
                .cloned()
                .unwrap_or_else(|| meta.profile.name.clone()),
            PartitionKey::Task => task.clone(),
            PartitionKey::Date => match &first {
                Some((_, t)) => utc_date(*t),
                None => {
                    return Err(Error::refused(
                        log,
                        "has no `/episode` start, so it has no date to partition by",
                    ));
                }
            },
        };
        rel.push_str(&format!("{}={}/", key.as_str(), hive_escape(&value)));
        partition.push(PartitionValue {
            key: key.as_str().to_string(),
            value,
        });
    }
    rel.push_str(&format!("part-{i:04}.parquet"));
    Ok(Plan {
        task,
        partition,
        rel_path: rel,
    })
}

/// One log's outcome.
type LogResult = Result<(FleetFile, ConversionReport), Error>;

fn convert_log(
    i: usize,
    log: &Path,
    opts: &FleetOptions,
    temp_dir: &Path,
) -> Result<(FleetFile, ConversionReport), Error> {
    let plan = plan(i, log, opts)?;
    let out = temp_dir.join(&plan.rel_path);
    lfd_fs::create_parent_dir(&out)?;
    let mut one = ConvertOptions::new(vec![log.to_path_buf()], &plan.task, &out);
    one.rate_hz = opts.rate_hz;
    one.max_gap_cycles = opts.max_gap_cycles;
    one.allow_truncated = opts.allow_truncated;
    one.reconcile = opts.reconcile;
    let mut report = convert(&one)?;
    let (sha256, bytes) = sha256_file(&out)?;
    let final_path = opts.out_dir.join(&plan.rel_path);
    report.output = final_path.display().to_string();
    let input = report
        .inputs
        .first()
        .ok_or_else(|| Error::refused(log, "the conversion reported no input (internal error)"))?;
    let file = FleetFile {
        path: plan.rel_path,
        partition: plan.partition,
        task: plan.task,
        rows: report.rows,
        sha256,
        bytes,
        input: FleetInput {
            name: log.file_name().map_or_else(
                || log.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
            sha256: input.sha256.clone(),
            bytes: input.bytes,
        },
    };
    Ok((file, report))
}

/// Converts the logs into a new partitioned directory. `progress` is called
/// with the number of logs done after each one (from worker threads).
pub fn convert_fleet(
    opts: &FleetOptions,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FleetReport, Error> {
    if opts.logs.is_empty() {
        return Err(Error::NoInput);
    }
    let mut seen = Vec::new();
    for key in &opts.partition_by {
        if seen.contains(key) {
            return Err(Error::refused(
                &opts.out_dir,
                format!("partition key `{}` given twice", key.as_str()),
            ));
        }
        seen.push(*key);
    }
    if opts.out_dir.symlink_metadata().is_ok() {
        return Err(Error::refused(
            &opts.out_dir,
            "exists: a fleet dataset is written as a new directory (remove it, or choose another --out-dir)",
        ));
    }
    let inputs: Vec<&Path> = opts.logs.iter().map(PathBuf::as_path).collect();
    lfd_fs::check_output(&opts.out_dir, &inputs)?;
    for log in &opts.logs {
        lfd_fs::require_regular(log)?;
    }
    lfd_fs::create_parent_dir(&opts.out_dir)?;
    let pending = lfd_fs::PendingDir::create(&opts.out_dir)?;

    let n = opts.logs.len();
    let results: Mutex<Vec<Option<LogResult>>> = Mutex::new((0..n).map(|_| None).collect());
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let threads = opts.threads.clamp(1, n);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    if failed.load(Ordering::Relaxed) {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let r = convert_log(i, &opts.logs[i], opts, pending.path());
                    if r.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    }
                    results
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)[i] = Some(r);
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
    let results = results
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);

    let mut files: Vec<FleetFile> = Vec::with_capacity(n);
    let mut reports = Vec::with_capacity(n);
    // The first failure in log order is the one said (a later log may not
    // have been tried once a failure stopped the workers).
    for (i, r) in results.into_iter().enumerate() {
        let Some(r) = r else { continue };
        let (file, report) = r?;
        if let Some(j) = files
            .iter()
            .position(|f| f.input.sha256 == file.input.sha256)
        {
            return Err(Error::DuplicateInput {
                first: opts.logs[j].clone(),
                second: opts.logs[i].clone(),
                sha256: file.input.sha256,
            });
        }
        files.push(file);
        reports.push(report);
    }
    let manifest = FleetManifest {
        kind: FLEET_KIND.to_string(),
        version: FLEET_VERSION,
        software: Software::this_build(),
        partition_by: opts
            .partition_by
            .iter()
            .map(|k| k.as_str().to_string())
            .collect(),
        rows: files.iter().map(|f| f.rows).sum(),
        files,
    };
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| Error::refused(&opts.out_dir, format!("manifest: {e}")))?;
    lfd_fs::write_new(&pending.path().join(FLEET_MANIFEST), text.as_bytes())?;
    pending.commit_new()?;
    Ok(FleetReport {
        output_dir: opts.out_dir.display().to_string(),
        complete: reports.iter().all(|r| r.complete),
        manifest,
        reports,
    })
}

/// Whether `path` is a fleet dataset directory (has [`FLEET_MANIFEST`]).
pub fn is_fleet_dir(path: &Path) -> bool {
    path.is_dir() && path.join(FLEET_MANIFEST).is_file()
}

/// Reads a fleet directory's manifest.
pub fn read_fleet_manifest(dir: &Path) -> Result<FleetManifest, Error> {
    let path = dir.join(FLEET_MANIFEST);
    let text = lfd_fs::read_text_bounded(&path, MANIFEST_LIMIT_BYTES)?;
    let m: FleetManifest = serde_json::from_str(&text)
        .map_err(|e| Error::refused(&path, format!("not an lfd fleet manifest: {e}")))?;
    if m.kind != FLEET_KIND || m.version != FLEET_VERSION {
        return Err(Error::refused(
            &path,
            format!(
                "is `{}` version {}, this build reads `{FLEET_KIND}` version {FLEET_VERSION}",
                m.kind, m.version
            ),
        ));
    }
    Ok(m)
}

/// Parses a `--where KEY=VALUE` filter.
pub fn parse_filter(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((k, v)) if !k.is_empty() => Ok((k.to_string(), v.to_string())),
        _ => Err(format!("`{s}` is not KEY=VALUE (e.g. task=positioning)")),
    }
}

/// The files of a fleet directory whose partition values match every
/// filter (AND), in manifest order. A filter on a key the directory is not
/// partitioned by is an error (it would silently match nothing), and so is
/// a file that the manifest lists but that is missing or changed size.
pub fn select_files(dir: &Path, filters: &[(String, String)]) -> Result<Vec<PathBuf>, Error> {
    let m = read_fleet_manifest(dir)?;
    for (k, _) in filters {
        if !m.partition_by.iter().any(|p| p == k) {
            return Err(Error::refused(
                dir,
                format!(
                    "--where {k}=...: the directory is partitioned by [{}], not by `{k}`",
                    m.partition_by.join(", ")
                ),
            ));
        }
    }
    let mut out = Vec::new();
    for f in &m.files {
        let values: BTreeMap<&str, &str> = f
            .partition
            .iter()
            .map(|p| (p.key.as_str(), p.value.as_str()))
            .collect();
        if filters
            .iter()
            .all(|(k, v)| values.get(k.as_str()) == Some(&v.as_str()))
        {
            if f.path.split('/').any(|c| c == ".." || c.is_empty()) || f.path.starts_with('/') {
                return Err(Error::refused(
                    dir,
                    format!("manifest lists `{}`, a path outside the directory", f.path),
                ));
            }
            let path = dir.join(&f.path);
            let len = std::fs::symlink_metadata(&path)
                .map_err(|e| Error::io(&path, "stat", e))?
                .len();
            if len != f.bytes {
                return Err(Error::refused(
                    &path,
                    format!(
                        "is {len} bytes, the fleet manifest says {}: the directory was changed",
                        f.bytes
                    ),
                ));
            }
            out.push(path);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_utc_calendar_days() {
        assert_eq!(utc_date(0), "1970-01-01");
        assert_eq!(utc_date(1_767_225_600_000_200_000), "2026-01-01");
        assert_eq!(utc_date(1_767_225_599_999_999_999), "2025-12-31");
        // 2024-02-29 00:00:00 UTC = 1709164800 s.
        assert_eq!(utc_date(1_709_164_800 * 1_000_000_000), "2024-02-29");
        assert_eq!(utc_date(951_782_400 * 1_000_000_000), "2000-02-29");
    }

    #[test]
    fn partition_values_are_escaped_as_hive_does() {
        assert_eq!(hive_escape("rmp200"), "rmp200");
        assert_eq!(hive_escape("a b/c=d"), "a%20b%2Fc%3Dd");
        assert_eq!(hive_escape(""), "__HIVE_DEFAULT_PARTITION__");
        assert_eq!(hive_escape(".."), "%2E%2E");
    }

    #[test]
    fn filters_parse_as_key_value() {
        assert_eq!(
            parse_filter("task=positioning"),
            Ok(("task".into(), "positioning".into()))
        );
        assert_eq!(parse_filter("date="), Ok(("date".into(), String::new())));
        assert!(parse_filter("task").is_err());
        assert!(parse_filter("=x").is_err());
    }
}
