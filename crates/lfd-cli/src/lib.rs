//! The `lfd` command: offline tools over logs, datasets and policies.
//!
//! In: command-line arguments (parsed by clap in `main`), files named by
//! them, and stdin for streaming tools. Out: files (always written to a
//! temporary name and renamed), reports on stdout (`--json` where a script
//! reads them), errors naming the file and the reason.
//!
//! Each subcommand group lives in its own module with its own clap `Args`
//! and a `run` function; adding one (convert, fit, export, apply, eval,
//! review, pipeline, track) means a module, a variant of [`Command`] and a match
//! arm in [`run`]. This crate never panics on input and holds no logic that
//! a library crate should own: it parses, calls, prints. Reports are
//! printed through [`stdout`] (a closed pipe ends the command quietly);
//! errors are printed once by `main` ([`error_message`]: each fact once),
//! and as a JSON object `{"error": "..."}` on stdout as well when `--json`
//! was asked for ([`json_error`]). Every output is checked against the
//! command's inputs (`lfd_fs::check_output`) before anything is written.

pub mod apply;
pub mod convert;
pub mod dataset;
pub mod dwl;
pub mod eval;
pub mod export;
pub mod fit;
pub mod log;
pub mod pipeline;
pub mod profile;
pub mod review;
pub mod stdout;
pub mod track;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causes_are_said_once_and_os_error_numbers_dropped() {
        let io = std::io::Error::from_raw_os_error(2);
        let e =
            anyhow::Error::new(io).context("/x.mcap: open: No such file or directory (os error 2)");
        assert_eq!(
            error_message(&e),
            "/x.mcap: open: No such file or directory"
        );
        let e = anyhow::anyhow!("the cause").context("reading robot profile");
        assert_eq!(error_message(&e), "reading robot profile: the cause");
        assert_eq!(
            without_os_error_numbers("a (os error x) b"),
            "a (os error x) b"
        );
        assert_eq!(json_error("a \"b\""), r#"{"error":"a \"b\""}"#);
    }
}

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
    after_help = "Exit codes: 0 done, 1 failed, 2 bad usage, 3 done but the input was incomplete.\n\
With --json, a failure also prints {\"error\": \"<message>\"} on stdout. A closed stdout \
(`| head`) ends a command quietly with exit 0; its files are written all the same."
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
    /// Export steps datasets to other tools' formats (LeRobot).
    Dataset(dataset::DatasetArgs),
    /// Apply annotation files to steps datasets: a training set.
    Apply(apply::ApplyArgs),
    /// Fit a policy to a training set (LOOCV bandwidth, support).
    Fit(fit::FitArgs),
    /// Write a policy bundle with provenance.
    Export(export::ExportArgs),
    /// Run a bundle on a seeded test set in the simulator.
    Eval(eval::EvalArgs),
    /// Demonstration Weight Learning: update a dwl bundle's source weights.
    Dwl(dwl::DwlArgs),
    /// Run declarative pipelines (the simulated studies).
    Pipeline(pipeline::PipelineArgs),
    /// Serve the review page for an execution: select segments, give feedback.
    Review(review::ReviewArgs),
    /// Track files: check them, generate new ones from a seed.
    Track(track::TrackArgs),
}

impl Cli {
    /// Whether the command asked for JSON on stdout (`--json`): its errors
    /// are then printed as a JSON object there too.
    pub fn wants_json(&self) -> bool {
        match &self.command {
            Command::Log(args) => match &args.command {
                log::LogCommand::Info { json, .. }
                | log::LogCommand::Recover { json, .. }
                | log::LogCommand::ImportCandump { json, .. }
                | log::LogCommand::ExportCandump { json, .. } => *json,
                _ => false,
            },
            Command::Convert(args) => args.json,
            Command::Dataset(args) => match &args.command {
                dataset::DatasetCommand::ExportLerobot(a) => a.json,
            },
            Command::Apply(args) => args.json,
            Command::Fit(args) => args.json,
            Command::Export(args) => args.json,
            Command::Eval(args) => args.json,
            Command::Dwl(args) => match &args.command {
                dwl::DwlCommand::Update { json, .. } => *json,
                dwl::DwlCommand::Variant { .. } => false,
            },
            Command::Track(args) => match &args.command {
                track::TrackCommand::Check { json, .. }
                | track::TrackCommand::Generate { json, .. } => *json,
            },
            Command::Pipeline(_) | Command::Review(_) => false,
        }
    }
}

/// An error in words, each fact once: the causes anyhow chains up are
/// appended only when they add something (library errors already say their
/// cause, and `lfd-fs` names the file once), and Rust's "(os error N)"
/// suffixes are dropped.
pub fn error_message(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = without_os_error_numbers(&cause.to_string());
        if part.is_empty() || text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

/// `text` without " (os error N)" parts.
fn without_os_error_numbers(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(" (os error ") {
        out.push_str(&rest[..i]);
        let after = &rest[i + " (os error ".len()..];
        match after.find(')') {
            Some(j) if after[..j].bytes().all(|b| b.is_ascii_digit()) => rest = &after[j + 1..],
            _ => {
                out.push_str(" (os error ");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// The JSON error object a `--json` command prints on stdout when it fails
/// (one line): `{"error": "<message>"}`.
pub fn json_error(message: &str) -> String {
    serde_json::json!({ "error": message }).to_string()
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<Exit> {
    match cli.command {
        Command::Log(args) => log::run(args),
        Command::Convert(args) => convert::run(&args),
        Command::Dataset(args) => dataset::run(args),
        Command::Apply(args) => apply::run(args),
        Command::Fit(args) => fit::run(args),
        Command::Export(args) => export::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Dwl(args) => dwl::run(args),
        Command::Pipeline(args) => pipeline::run(args),
        Command::Review(args) => review::run(args),
        Command::Track(args) => track::run(args),
    }
}
