//! `lfd apply`: steps datasets plus annotation files to a training set.

use std::path::PathBuf;

use clap::Args;
use lfd_pipeline::apply::{ApplyOptions, OperatorChoice, apply};

use crate::Exit;

/// Apply feedback (annotation files) to demonstrations and executions.
#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
lfd apply datasets/demos.parquet --out train/base.parquet\n  \
lfd apply datasets/demos.parquet datasets/run-3.parquet --annotation annotations/run-3.toml --out train/run-3.parquet\n\n\
Demonstration episodes become demonstration points; each annotation is applied to the execution it \
names (by log SHA-256 and episode), in the order given: critiques raise critique scales, credit and \
operators add points, each recording the annotation and item that made it. Any bad annotation \
(unknown operator, segment outside the execution, a log no dataset holds, the same annotation \
twice) is an error naming the file and line, and nothing is written.")]
pub struct ApplyArgs {
    /// Steps datasets (from `lfd convert`): demonstrations and the executions annotated.
    #[arg(required = true, value_name = "DATASET")]
    pub datasets: Vec<PathBuf>,
    /// Annotation files, applied in the order given (repeatable).
    #[arg(long = "annotation", short = 'a', value_name = "FILE")]
    pub annotations: Vec<PathBuf>,
    /// Training set to write (Parquet); replaced atomically.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Task (default: the first dataset's).
    #[arg(long, value_name = "NAME")]
    pub task: Option<String>,
    /// A shipped operator set by name (default: the task's, e.g. positioning-table-5-3).
    #[arg(long, value_name = "NAME", conflicts_with = "operators")]
    pub operator_set: Option<String>,
    /// An operator-set file (TOML) instead of a shipped set.
    #[arg(long, value_name = "FILE")]
    pub operators: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `lfd apply`.
pub fn run(args: ApplyArgs) -> anyhow::Result<Exit> {
    let operators = match (args.operator_set, args.operators) {
        (Some(name), _) => OperatorChoice::Shipped(name),
        (None, Some(path)) => OperatorChoice::File(path),
        (None, None) => OperatorChoice::TaskDefault,
    };
    let report = apply(&ApplyOptions {
        datasets: args.datasets,
        annotations: args.annotations,
        task: args.task,
        operators,
        out: args.out,
    })?;
    crate::stdout::print_report(&report, args.json)?;
    Ok(Exit::Success)
}
