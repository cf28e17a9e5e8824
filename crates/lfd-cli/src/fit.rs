//! `lfd fit`: a training set to fitted LWR parameters.

use std::path::PathBuf;

use clap::Args;

use crate::Exit;

/// Fit an LWR policy: bandwidth by leave-one-out cross-validation, support statistics.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  lfd fit train/run-3.parquet --out train/run-3.fit.json\n  lfd export train/run-3.parquet --fit train/run-3.fit.json --out policy.lfdb\n\n\
The fit report (JSON) names the training set by SHA-256; `lfd export` refuses a fit of other data."
)]
pub struct FitArgs {
    /// Training set (from `lfd apply`).
    #[arg(value_name = "TRAINING_SET")]
    pub train: PathBuf,
    /// Fit report to write (JSON); replaced atomically.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `lfd fit`.
pub fn run(args: FitArgs) -> anyhow::Result<Exit> {
    let report = lfd_pipeline::fit::fit(&args.train, &args.out)?;
    crate::stdout::print_report(&report, args.json)?;
    Ok(Exit::Success)
}
