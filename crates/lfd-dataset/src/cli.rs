//! `lfd convert`: the argument struct and the runner that `lfd-cli` wires
//! in (the runner returns the report's text; it never prints). `--out FILE`
//! writes one steps file; `--out-dir DIR` a fleet dataset ([`crate::fleet`]),
//! reporting progress through the caller's callback. Exit codes: 0 everything converted; 3 converted with losses
//! (`--allow-truncated` and a log was read only in part: the report says
//! exactly what); errors are returned for `main` to print.

use std::path::PathBuf;

use crate::fleet::{FleetOptions, PartitionKey, convert_fleet};
use crate::{ConvertOptions, DEFAULT_MAX_GAP_CYCLES, Reconcile, convert};

/// Exit code of a conversion that lost something under `--allow-truncated`.
pub const EXIT_PARTIAL: i32 = 3;

/// How to reconcile disagreeing inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReconcileArg {
    /// Allow logs of different robot profiles (each decoded with its own).
    Profiles,
    /// Leave out episodes of other tasks (reported).
    SkipOtherTasks,
    /// Compute the requested task's observation for episodes of other tasks.
    RelabelTasks,
}

/// Convert demonstration and execution logs into a Parquet steps dataset.
#[derive(Debug, Clone, clap::Args)]
#[command(
    after_help = "Examples:\n  lfd convert logs/demo-*.mcap --task positioning --out datasets/demos.parquet\n  \
lfd convert fleet/*.mcap --out-dir datasets/fleet --partition-by robot,task,date --threads 8\n\n\
With --out-dir, each log becomes DIR/robot=R/task=T/date=D/part-NNNN.parquet (NNNN: the log's \
position on the command line; the keys in the order given, any subset) and DIR/_manifest.json \
lists every file with its partition values, rows, SHA-256 and its log's SHA-256. robot: the log \
metadata's `robot` entry, else its robot profile's name; task: --task, else the log's first \
episode's task; date: the UTC date of the log's first episode start. Logs convert in parallel \
(--threads, default: the cores); the output is the same bytes for any thread count. The \
directory must not exist; it is written under a temporary name and renamed into place.\n\n\
Exit status: 0 converted completely, 3 converted with losses (--allow-truncated), 1 error."
)]
pub struct ConvertArgs {
    /// MCAP logs to convert, in the order their episodes are written.
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// Task whose observation function computes `z` (e.g. positioning).
    /// With --out-dir it may be left out: each log's first episode's task.
    #[arg(long, value_name = "NAME", required_unless_present = "out_dir")]
    pub task: Option<String>,
    /// Dataset to write (Parquet); replaced atomically.
    #[arg(long, value_name = "FILE", required_unless_present = "out_dir")]
    pub out: Option<PathBuf>,
    /// Write a fleet dataset instead: a new Hive-partitioned directory, one
    /// file per log (see below).
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub out_dir: Option<PathBuf>,
    /// Partition keys of --out-dir, outermost first (comma separated).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        value_name = "KEYS",
        requires = "out_dir"
    )]
    pub partition_by: Vec<PartitionKey>,
    /// Logs converted at once with --out-dir (default: the cores).
    #[arg(long, value_name = "N", requires = "out_dir", value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Option<u32>,
    /// Steps per second.
    #[arg(long, value_name = "HZ", default_value_t = crate::DEFAULT_RATE_HZ)]
    pub rate_hz: f64,
    /// More than this many status cycles missing in a row is a gap, which
    /// splits the episode into segments.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_GAP_CYCLES)]
    pub max_gap_cycles: u32,
    /// Convert the readable part of truncated or corrupt logs instead of
    /// failing; the report lists what was lost and the exit status is 3.
    #[arg(long)]
    pub allow_truncated: bool,
    /// How to reconcile logs that disagree (repeatable, or comma separated).
    #[arg(long, value_enum, value_delimiter = ',', value_name = "HOW")]
    pub reconcile: Vec<ReconcileArg>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

impl ConvertArgs {
    fn reconcile(&self) -> Reconcile {
        Reconcile {
            profiles: self.reconcile.contains(&ReconcileArg::Profiles),
            skip_other_tasks: self.reconcile.contains(&ReconcileArg::SkipOtherTasks),
            relabel_tasks: self.reconcile.contains(&ReconcileArg::RelabelTasks),
        }
    }

    /// The library options these arguments mean (one dataset file).
    pub fn options(&self) -> ConvertOptions {
        let out = self.out.clone().unwrap_or_default();
        let mut opts = ConvertOptions::new(
            self.logs.clone(),
            self.task.as_deref().unwrap_or_default(),
            &out,
        );
        opts.rate_hz = self.rate_hz;
        opts.max_gap_cycles = self.max_gap_cycles;
        opts.allow_truncated = self.allow_truncated;
        opts.reconcile = self.reconcile();
        opts
    }

    /// The fleet options, when `--out-dir` was given.
    pub fn fleet_options(&self) -> Option<FleetOptions> {
        let out_dir = self.out_dir.clone()?;
        let threads = match self.threads {
            Some(n) => n as usize,
            None => std::thread::available_parallelism().map_or(1, usize::from),
        };
        Some(FleetOptions {
            logs: self.logs.clone(),
            task: self.task.clone(),
            out_dir,
            partition_by: self.partition_by.clone(),
            threads,
            rate_hz: self.rate_hz,
            max_gap_cycles: self.max_gap_cycles,
            allow_truncated: self.allow_truncated,
            reconcile: self.reconcile(),
        })
    }
}

/// Runs `lfd convert`: converts, and returns the report as it is to be
/// printed (text, or JSON with `--json`) and the exit code. The caller
/// prints it (`lfd-cli` does, treating a closed stdout as a quiet end).
/// With `--out-dir`, `progress` is called with the number of logs done.
pub fn run_convert(
    args: &ConvertArgs,
    progress: &(dyn Fn(usize) + Sync),
) -> anyhow::Result<(String, i32)> {
    if args.out_dir.is_none() && (!args.partition_by.is_empty() || args.threads.is_some()) {
        anyhow::bail!(
            "--partition-by and --threads apply to --out-dir (a fleet dataset), not to --out"
        );
    }
    if let Some(fleet) = args.fleet_options() {
        let report = convert_fleet(&fleet, progress)?;
        let text = if args.json {
            format!(
                "{}\n",
                serde_json::to_string_pretty(&report).unwrap_or_default()
            )
        } else {
            report.to_string()
        };
        return Ok((text, if report.complete { 0 } else { EXIT_PARTIAL }));
    }
    let report = convert(&args.options())?;
    let text = if args.json {
        format!("{}\n", report.to_json())
    } else {
        report.to_string()
    };
    Ok((text, if report.complete { 0 } else { EXIT_PARTIAL }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: ConvertArgs,
    }

    #[test]
    fn parses_the_documented_command_line() {
        let cli = Cli::try_parse_from([
            "lfd-convert",
            "a.mcap",
            "b.mcap",
            "--task",
            "positioning",
            "--out",
            "d.parquet",
            "--rate-hz",
            "20",
            "--max-gap-cycles",
            "5",
            "--allow-truncated",
            "--reconcile",
            "profiles,skip-other-tasks",
            "--json",
        ])
        .expect("parses");
        let o = cli.args.options();
        assert_eq!(o.logs.len(), 2);
        assert_eq!(
            (o.rate_hz, o.max_gap_cycles, o.allow_truncated),
            (20.0, 5, true)
        );
        assert!(o.reconcile.profiles && o.reconcile.skip_other_tasks && !o.reconcile.relabel_tasks);
        assert!(cli.args.json);
    }

    #[test]
    fn parses_the_fleet_command_line() {
        let cli = Cli::try_parse_from([
            "x",
            "a.mcap",
            "b.mcap",
            "--out-dir",
            "fleet",
            "--partition-by",
            "robot,task,date",
            "--threads",
            "2",
        ])
        .expect("parses without --task");
        let f = cli.args.fleet_options().expect("fleet");
        assert_eq!(
            f.partition_by,
            vec![PartitionKey::Robot, PartitionKey::Task, PartitionKey::Date]
        );
        assert_eq!((f.threads, f.task.as_deref()), (2, None));
        // --out and --out-dir exclude each other; bad keys and thread counts
        // do not parse; --partition-by without --out-dir is refused on run.
        for bad in [
            &["x", "a", "--out-dir", "d", "--out", "f"][..],
            &["x", "a", "--out-dir", "d", "--partition-by", "site"][..],
            &["x", "a", "--out-dir", "d", "--threads", "0"][..],
        ] {
            assert!(Cli::try_parse_from(bad).is_err(), "{bad:?}");
        }
        let cli = Cli::try_parse_from([
            "x",
            "a",
            "--task",
            "t",
            "--out",
            "f",
            "--partition-by",
            "task",
        ])
        .expect("parses");
        let e = run_convert(&cli.args, &|_| {}).expect_err("no --out-dir");
        assert!(e.to_string().contains("apply to --out-dir"), "{e}");
    }

    #[test]
    fn defaults_and_required_arguments() {
        let cli =
            Cli::try_parse_from(["x", "a.mcap", "--task", "positioning", "--out", "d.parquet"])
                .expect("parses");
        let o = cli.args.options();
        assert_eq!(
            (o.rate_hz, o.max_gap_cycles, o.allow_truncated),
            (30.0, 10, false)
        );
        assert_eq!(o.reconcile, Reconcile::default());
        assert!(Cli::try_parse_from(["x", "--task", "t", "--out", "d"]).is_err());
        assert!(Cli::try_parse_from(["x", "a.mcap", "--out", "d"]).is_err());
        assert!(cli.args.fleet_options().is_none());
        assert!(
            Cli::try_parse_from([
                "x",
                "a",
                "--task",
                "t",
                "--out",
                "d",
                "--reconcile",
                "guess"
            ])
            .is_err()
        );
    }
}
