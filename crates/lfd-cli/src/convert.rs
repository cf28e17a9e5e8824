//! `lfd convert`: MCAP logs to a Parquet steps dataset, or with `--out-dir`
//! to a Hive-partitioned fleet dataset. The arguments and the runner are
//! `lfd-dataset`'s ([`lfd_dataset::cli`]); this module draws the progress
//! bar of a fleet conversion on stderr (only when stderr is a terminal),
//! prints the report and maps its exit code.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::Exit;

pub use lfd_dataset::cli::ConvertArgs;

/// Runs `lfd convert`.
pub fn run(args: &ConvertArgs) -> anyhow::Result<Exit> {
    let bar = args.out_dir.as_ref().map(|_| {
        let bar = ProgressBar::with_draw_target(
            Some(args.logs.len() as u64),
            ProgressDrawTarget::stderr(),
        );
        let style =
            ProgressStyle::with_template("converting [{bar:30}] {pos}/{len} logs {per_sec}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
        bar.set_style(style);
        bar
    });
    let progress = |done: usize| {
        if let Some(bar) = &bar {
            bar.set_position(done as u64);
        }
    };
    let result = lfd_dataset::cli::run_convert(args, &progress);
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let (report, code) = result?;
    crate::stdout::print(&report)?;
    Ok(match code {
        0 => Exit::Success,
        _ => Exit::Incomplete,
    })
}
