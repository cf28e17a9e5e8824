//! `lfd convert`: MCAP logs to a Parquet steps dataset. The arguments and
//! the runner are `lfd-dataset`'s ([`lfd_dataset::cli`]); this module
//! prints the report and maps its exit code.

use crate::Exit;

pub use lfd_dataset::cli::ConvertArgs;

/// Runs `lfd convert`.
pub fn run(args: &ConvertArgs) -> anyhow::Result<Exit> {
    let (report, code) = lfd_dataset::cli::run_convert(args)?;
    crate::stdout::print(&report)?;
    Ok(match code {
        0 => Exit::Success,
        _ => Exit::Incomplete,
    })
}
