//! `lfd pipeline run`: a declarative pipeline, recomputing only what
//! changed, with progress bars, ending in a report.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lfd_pipeline::pipeline::{Pipeline, Progress, run_pipeline};

use crate::Exit;

/// `lfd pipeline`.
#[derive(Debug, Args)]
pub struct PipelineArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: PipelineCommand,
}

/// Pipeline commands.
#[derive(Debug, Subcommand)]
pub enum PipelineCommand {
    /// Run a pipeline file: every stage whose inputs, parameters or software changed.
    #[command(
        after_help = "Examples:\n  lfd pipeline run pipelines/positioning.toml\n  lfd pipeline run pipelines/positioning.toml --out-dir /tmp/study\n\n\
Every output is stamped with the hashes of its inputs, its parameters and the software version \
(<out_dir>/.stamps); a step whose stamp matches and whose outputs are intact is skipped. The \
run ends by printing where the report and the bundles are."
    )]
    Run {
        /// The pipeline file (TOML; schema: schemas/pipeline.schema.json).
        #[arg(value_name = "FILE")]
        file: PathBuf,
        /// Output directory (default: the file's `out_dir`, relative to the file).
        #[arg(long, value_name = "DIR")]
        out_dir: Option<PathBuf>,
        /// No progress bars (one line per stage on stderr instead).
        #[arg(long)]
        quiet: bool,
    },
}

struct Bars {
    bar: std::sync::Mutex<Option<ProgressBar>>,
    quiet: bool,
    started: std::sync::Mutex<Instant>,
}

impl Progress for Bars {
    fn stage_start(&self, name: &str, kind: &str, steps: u64) {
        if let Ok(mut t) = self.started.lock() {
            *t = Instant::now();
        }
        if self.quiet {
            return;
        }
        let bar = ProgressBar::with_draw_target(Some(steps), ProgressDrawTarget::stderr());
        let style = ProgressStyle::with_template("{prefix:>22} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        bar.set_style(style);
        bar.set_prefix(format!("{name} ({kind})"));
        if let Ok(mut b) = self.bar.lock() {
            *b = Some(bar);
        }
    }

    fn step(&self, _stage: &str, what: &str, ran: bool) {
        if let Ok(b) = self.bar.lock()
            && let Some(bar) = b.as_ref()
        {
            bar.set_message(format!("{}{}", if ran { "" } else { "up to date: " }, what));
            bar.inc(1);
        }
    }

    fn stage_end(&self, name: &str, summary: &str) {
        let secs = self
            .started
            .lock()
            .map_or(0.0, |t| t.elapsed().as_secs_f64());
        if let Ok(mut b) = self.bar.lock()
            && let Some(bar) = b.take()
        {
            bar.finish_and_clear();
        }
        // Progress only: a closed stderr must not stop the run.
        let _ = writeln!(std::io::stderr(), "{name}: {summary} ({secs:.1} s)");
    }
}

/// Runs `lfd pipeline ...`.
pub fn run(args: PipelineArgs) -> anyhow::Result<Exit> {
    match args.command {
        PipelineCommand::Run {
            file,
            out_dir,
            quiet,
        } => {
            let start = Instant::now();
            let pipeline = Pipeline::read(&file)?;
            let bars = Bars {
                bar: std::sync::Mutex::new(None),
                quiet,
                started: std::sync::Mutex::new(Instant::now()),
            };
            let summary = run_pipeline(&pipeline, out_dir.as_deref(), &bars)?;
            let mut text = format!(
                "pipeline {}: {} steps computed, {} up to date, {:.1} s\n",
                pipeline.name,
                summary.steps_run,
                summary.steps_skipped,
                start.elapsed().as_secs_f64()
            );
            for (stage, bundle) in &summary.bundles {
                text.push_str(&format!("bundle ({stage}): {}\n", bundle.display()));
            }
            if let Some(report) = &summary.report {
                text.push_str(&format!("report: {}\n", report.display()));
            }
            crate::stdout::print(&text)?;
            Ok(Exit::Success)
        }
    }
}
