//! `lfd dataset`: steps datasets to other tools' formats. `export-lerobot`
//! writes the LeRobot v3.0 dataset layout (`lfd_dataset::lerobot`).

use std::path::PathBuf;

use clap::{Args, Subcommand};
use lfd_dataset::lerobot::{DEFAULT_FRAMES_PER_FILE, LeRobotOptions, MAPPING, export_lerobot};

use crate::Exit;

/// Dataset tools.
#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: DatasetCommand,
}

/// `lfd dataset` subcommands.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Export steps datasets as a LeRobot v3.0 dataset directory.
    #[command(after_help = format!("{HELP}{MAPPING}"))]
    ExportLerobot(ExportLerobotArgs),
}

const HELP: &str = "Example:\n  lfd dataset export-lerobot datasets/demos.parquet --out lerobot/segway-positioning\n\n\
Writes meta/info.json, meta/tasks.parquet, meta/episodes/chunk-000/file-000.parquet, \
meta/stats.json, meta/lfd_provenance.json and data/chunk-CCC/file-FFF.parquet. DIR must not exist: \
it is written under a temporary name and renamed into place.\n\n";

/// Arguments of `lfd dataset export-lerobot`.
#[derive(Debug, Args)]
#[command(long_about = None)]
pub struct ExportLerobotArgs {
    /// Steps datasets (from `lfd convert`) of one task and rate, in episode order.
    #[arg(required = true, value_name = "DATASET")]
    pub datasets: Vec<PathBuf>,
    /// The LeRobot dataset directory to create.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Frames per data file (whole episodes; a file closes at the first
    /// episode end past this).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_FRAMES_PER_FILE,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub frames_per_file: usize,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `lfd dataset`.
pub fn run(args: DatasetArgs) -> anyhow::Result<Exit> {
    match args.command {
        DatasetCommand::ExportLerobot(a) => {
            let report = export_lerobot(&LeRobotOptions {
                datasets: a.datasets,
                out: a.out,
                frames_per_file: a.frames_per_file,
            })?;
            crate::stdout::print_report(&report, a.json)?;
            Ok(Exit::Success)
        }
    }
}
