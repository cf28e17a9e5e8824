//! `lfd pipeline run`: a declarative pipeline, recomputing only what
//! changed, with progress bars, ending in a report.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, Subcommand};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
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
        after_help = "Examples:\n  lfd pipeline run pipelines/positioning.toml\n  lfd pipeline run pipelines/positioning.toml --out-dir /tmp/study\n  lfd pipeline run pipelines/positioning-seeds.toml              (10 seed sets, 2 at a time)\n  lfd pipeline run pipelines/positioning-seeds.toml --shard 2/3  (a third; then `lfd pipeline report`)\n\n\
Stages that do not read each other run side by side on the file's `threads`; a multi-seed \
study runs whole seed sets side by side. \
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
        /// Run only the I-th of N disjoint parts of a multi-seed study (seed
        /// sets k with k mod N = I - 1), for a job array; merge with `lfd
        /// pipeline report`.
        #[arg(long, value_name = "I/N")]
        shard: Option<lfd_pipeline::pipeline::Shard>,
    },
    /// Write the report across the seed sets of a multi-seed study from the
    /// seed sets' outputs (after `run --shard I/N` for every I).
    #[command(
        after_help = "Examples:\n  for i in 1 2 3; do lfd pipeline run pipelines/positioning-seeds.toml --shard $i/3; done\n  lfd pipeline report pipelines/positioning-seeds.toml\n\n\
A Slurm array: `#SBATCH --array=1-10` and `lfd pipeline run FILE --shard $SLURM_ARRAY_TASK_ID/10`; \
a Kubernetes indexed job: `--shard $((JOB_COMPLETION_INDEX + 1))/N`; GNU parallel: \
`parallel lfd pipeline run FILE --quiet --shard {}/4 ::: 1 2 3 4`. The shards must share one \
output directory. The merged report is the same bytes as an unsharded run's."
    )]
    Report {
        /// The multi-seed pipeline file (with `[seed_sets]`).
        #[arg(value_name = "FILE")]
        file: PathBuf,
        /// Output directory the seed sets ran into (default: the file's `out_dir`).
        #[arg(long, value_name = "DIR")]
        out_dir: Option<PathBuf>,
    },
}

/// One bar per running stage (stages that do not read each other run side
/// by side), and a line per finished stage.
struct Bars {
    multi: MultiProgress,
    running: std::sync::Mutex<BTreeMap<String, (ProgressBar, Instant)>>,
    quiet: bool,
}

impl Bars {
    fn new(quiet: bool) -> Self {
        Self {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
            running: std::sync::Mutex::new(BTreeMap::new()),
            quiet,
        }
    }
}

impl Progress for Bars {
    fn stage_start(&self, name: &str, kind: &str, steps: u64) {
        let bar = if self.quiet {
            ProgressBar::hidden()
        } else {
            let bar = self.multi.add(ProgressBar::new(steps));
            let style = ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(format!("{name} ({kind})"));
            bar
        };
        if let Ok(mut r) = self.running.lock() {
            r.insert(name.to_owned(), (bar, Instant::now()));
        }
    }

    fn step(&self, stage: &str, what: &str, ran: bool) {
        if let Ok(r) = self.running.lock()
            && let Some((bar, _)) = r.get(stage)
        {
            bar.set_message(format!("{}{}", if ran { "" } else { "up to date: " }, what));
            bar.inc(1);
        }
    }

    fn stage_end(&self, name: &str, summary: &str) {
        let Some((bar, started)) = self.running.lock().ok().and_then(|mut r| r.remove(name)) else {
            return;
        };
        let secs = started.elapsed().as_secs_f64();
        bar.finish_and_clear();
        self.multi.remove(&bar);
        // Progress only: a closed stderr must not stop the run.
        let line = format!("{name}: {summary} ({secs:.1} s)");
        if self.quiet || self.multi.is_hidden() || self.multi.println(&line).is_err() {
            let _ = writeln!(std::io::stderr(), "{line}");
        }
    }
}

/// Runs `lfd pipeline ...`.
pub fn run(args: PipelineArgs) -> anyhow::Result<Exit> {
    match args.command {
        PipelineCommand::Report { file, out_dir } => {
            let pipeline = Pipeline::read(&file)?;
            let report = lfd_pipeline::pipeline::report_seed_sets(&pipeline, out_dir.as_deref())?;
            crate::stdout::print(&format!("report: {}\n", report.display()))?;
            Ok(Exit::Success)
        }
        PipelineCommand::Run {
            file,
            out_dir,
            quiet,
            shard,
        } => {
            let start = Instant::now();
            let pipeline = Pipeline::read(&file)?;
            let bars = Bars::new(quiet);
            let summary = match shard {
                Some(shard) => lfd_pipeline::pipeline::run_seed_sets(
                    &pipeline,
                    out_dir.as_deref(),
                    &bars,
                    Some(shard),
                )?,
                None => run_pipeline(&pipeline, out_dir.as_deref(), &bars)?,
            };
            let mut text = format!(
                "pipeline {}: {} steps computed, {} up to date, {:.1} s\n",
                pipeline.name,
                summary.steps_run,
                summary.steps_skipped,
                start.elapsed().as_secs_f64()
            );
            if !summary.seconds_by_kind.is_empty() {
                let parts: Vec<String> = summary
                    .seconds_by_kind
                    .iter()
                    .map(|(kind, (n, secs))| format!("{kind} {secs:.1} s ({n})"))
                    .collect();
                text.push_str(&format!("computed steps by kind: {}\n", parts.join(", ")));
            }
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
