//! `lfd dwl update`: a `dwl` bundle's source weights from the outcomes of
//! its runs (Demonstration Weight Learning, thesis 7.1.2); `lfd dwl
//! variant`: its Table 7.2 variants (equal weights, one source alone).

use std::path::PathBuf;

use clap::{Args, Subcommand};

use crate::Exit;

/// `lfd dwl`.
#[derive(Debug, Args)]
pub struct DwlArgs {
    /// Which DWL tool.
    #[command(subcommand)]
    pub command: DwlCommand,
}

/// The DWL tools.
#[derive(Debug, Subcommand)]
pub enum DwlCommand {
    /// Update a dwl bundle's source weights from the logs of runs it made.
    #[command(after_help = "Example:\n  \
lfd dwl update policy.lfdb runs/run-1.mcap runs/run-2.mcap --out policy-w2.lfdb\n\n\
Per run, in the order given: reward = (completion - its running mean) + (mean speed - its running \
mean); each source gets the share of the steps it predicted, divided by its mean selection \
probability, added to its log weight (Exp3). Completion of a goal-reaching run is 1 - d_T / d_0 \
(distances of the first and last pose to the goal). A log another policy ran, or one already \
applied, is refused. The new bundle lists every update in its provenance (`dwl_history`).")]
    Update {
        /// The dwl bundle the runs were made with.
        bundle: PathBuf,
        /// The runs' logs (from `lfd-run` or `lfd eval --keep-logs`).
        #[arg(required = true, value_name = "RUN_LOG")]
        logs: Vec<PathBuf>,
        /// The bundle to write (never the input); replaced atomically.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write a Table 7.2 variant of a dwl bundle: equal weights, or one source alone.
    #[command(after_help = "Examples:\n  \
lfd dwl variant policy.lfdb --equal --out all-equal.lfdb\n  \
lfd dwl variant policy.lfdb --source feedback_c --out source-c.lfdb\n\n\
The variant keeps the bundle's sub-policies as they are (data, fits, support): --equal sets every \
source's weight to 1 (thesis Table 7.2, All Equal); --source keeps one source's policy alone \
(Source Demo, Source FeedbackP, Source FeedbackC).")]
    Variant {
        /// The dwl bundle.
        bundle: PathBuf,
        /// Every source, weighted equally.
        #[arg(long, conflicts_with = "source", required_unless_present = "source")]
        equal: bool,
        /// One source alone (`demo`, `feedback_p`, `feedback_c`).
        #[arg(long, value_name = "NAME")]
        source: Option<String>,
        /// The bundle to write (never the input); replaced atomically.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
}

/// Runs `lfd dwl`.
pub fn run(args: DwlArgs) -> anyhow::Result<Exit> {
    match args.command {
        DwlCommand::Update {
            bundle,
            logs,
            out,
            json,
        } => {
            let report = lfd_pipeline::dwl::dwl_update(&bundle, &logs, &out)?;
            crate::stdout::print_report(&report, json)?;
            Ok(Exit::Success)
        }
        DwlCommand::Variant {
            bundle,
            equal,
            source,
            out,
        } => {
            let variant = match (equal, source) {
                (_, Some(name)) => lfd_pipeline::dwl::DwlVariant::Source(name),
                _ => lfd_pipeline::dwl::DwlVariant::Equal,
            };
            let out = lfd_pipeline::dwl::dwl_variant(&bundle, &variant, &out)?;
            crate::stdout::println(&format!("bundle {} ({})", out.display(), variant.label()))?;
            Ok(Exit::Success)
        }
    }
}
