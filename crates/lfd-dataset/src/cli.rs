//! `lfd convert`: the argument struct and the runner that `lfd-cli` wires
//! in (the runner returns the report's text; it never prints). Exit codes: 0 everything converted; 3 converted with losses
//! (`--allow-truncated` and a log was read only in part: the report says
//! exactly what); errors are returned for `main` to print.

use std::path::PathBuf;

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
    after_help = "Example:\n  lfd convert logs/demo-*.mcap --task positioning --out datasets/demos.parquet\n\n\
Exit status: 0 converted completely, 3 converted with losses (--allow-truncated), 1 error."
)]
pub struct ConvertArgs {
    /// MCAP logs to convert, in the order their episodes are written.
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// Task whose observation function computes `z` (e.g. positioning).
    #[arg(long, value_name = "NAME")]
    pub task: String,
    /// Dataset to write (Parquet); replaced atomically.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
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
    /// The library options these arguments mean.
    pub fn options(&self) -> ConvertOptions {
        let mut opts = ConvertOptions::new(self.logs.clone(), &self.task, &self.out);
        opts.rate_hz = self.rate_hz;
        opts.max_gap_cycles = self.max_gap_cycles;
        opts.allow_truncated = self.allow_truncated;
        opts.reconcile = Reconcile {
            profiles: self.reconcile.contains(&ReconcileArg::Profiles),
            skip_other_tasks: self.reconcile.contains(&ReconcileArg::SkipOtherTasks),
            relabel_tasks: self.reconcile.contains(&ReconcileArg::RelabelTasks),
        };
        opts
    }
}

/// Runs `lfd convert`: converts, and returns the report as it is to be
/// printed (text, or JSON with `--json`) and the exit code. The caller
/// prints it (`lfd-cli` does, treating a closed stdout as a quiet end).
pub fn run_convert(args: &ConvertArgs) -> anyhow::Result<(String, i32)> {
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
