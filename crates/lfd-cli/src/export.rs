//! `lfd export`: a training set and its fit to a policy bundle.

use std::path::PathBuf;

use clap::Args;

use crate::Exit;

/// Write a policy bundle (.lfdb): the policy, its support statistics and its provenance.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  lfd export train/run-3.parquet --fit train/run-3.fit.json --out bundles/run-3.lfdb --robot-profile rmp200\n\n\
The bundle records the SHA-256 of the training set, the fit, every dataset and annotation it was \
made from, and the software version; it is checksummed, and read back before it is put in place."
)]
pub struct ExportArgs {
    /// Training set (from `lfd apply`).
    #[arg(value_name = "TRAINING_SET")]
    pub train: PathBuf,
    /// Fit report of that training set (from `lfd fit`).
    #[arg(long, value_name = "FILE")]
    pub fit: PathBuf,
    /// Bundle to write; replaced atomically.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Robot profile the bundle is for (the runtime refuses it on another).
    #[arg(long, value_name = "NAME")]
    pub robot_profile: Option<String>,
    /// For a `dwl` policy: keep the source weights learned in this `dwl`
    /// bundle (by source name; a new source starts at weight 1), and its
    /// weight-update history. Without it the weights start equal.
    #[arg(long, value_name = "BUNDLE")]
    pub weights_from: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `lfd export`.
pub fn run(args: ExportArgs) -> anyhow::Result<Exit> {
    let report = lfd_pipeline::export::export(
        &args.train,
        &args.fit,
        &args.out,
        args.robot_profile.as_deref(),
        args.weights_from.as_deref(),
    )?;
    crate::stdout::print_report(&report, args.json)?;
    Ok(Exit::Success)
}
