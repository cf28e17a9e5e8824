//! The `lfd` command: offline tools over logs, datasets and policies.
//!
//! In: command-line arguments (parsed by clap in `main`), files named by
//! them, and stdin for streaming tools. Out: files (always written to a
//! temporary name and renamed), reports on stdout (`--json` where a script
//! reads them), errors naming the file and the reason.
//!
//! Each subcommand group lives in its own module with its own clap `Args`
//! and a `run` function; adding one (convert, fit, export, apply, eval,
//! review, pipeline) means a module, a variant of [`Command`] and a match
//! arm in [`run`]. This crate never panics on input and holds no logic that
//! a library crate should own: it parses, calls, prints.

pub mod apply;
pub mod convert;
pub mod eval;
pub mod export;
pub mod fit;
pub mod log;
pub mod pipeline;
pub mod profile;
pub mod review;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Exit codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// 0: done.
    Success,
    /// 1: failed (bad input, I/O): the message says which file and why.
    Failure,
    /// 2: bad command line (clap's own code).
    Usage,
    /// 3: done, but the input was incomplete or damaged (e.g. `log info` on
    /// an unfinished log: run `lfd log recover`).
    Incomplete,
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> Self {
        ExitCode::from(match e {
            Exit::Success => 0,
            Exit::Failure => 1,
            Exit::Usage => 2,
            Exit::Incomplete => 3,
        })
    }
}

/// Learning from demonstration for Segway RMP robots: offline tools.
#[derive(Debug, Parser)]
#[command(name = "lfd", version, about, long_about = None)]
#[command(
    after_help = "Exit codes: 0 done, 1 failed, 2 bad usage, 3 done but the input was incomplete."
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommand groups.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect, decode, recover, import and export MCAP logs.
    Log(log::LogArgs),
    /// Convert demonstration and execution logs into a Parquet steps dataset.
    Convert(convert::ConvertArgs),
    /// Apply annotation files to steps datasets: a training set.
    Apply(apply::ApplyArgs),
    /// Fit a policy to a training set (LOOCV bandwidth, support).
    Fit(fit::FitArgs),
    /// Write a policy bundle with provenance.
    Export(export::ExportArgs),
    /// Run a bundle on a seeded test set in the simulator.
    Eval(eval::EvalArgs),
    /// Run declarative pipelines (the simulated studies).
    Pipeline(pipeline::PipelineArgs),
    /// Serve the review page for an execution: select segments, give feedback.
    Review(review::ReviewArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<Exit> {
    match cli.command {
        Command::Log(args) => log::run(args),
        Command::Convert(args) => convert::run(&args),
        Command::Apply(args) => apply::run(args),
        Command::Fit(args) => fit::run(args),
        Command::Export(args) => export::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Pipeline(args) => pipeline::run(args),
        Command::Review(args) => review::run(args),
    }
}
