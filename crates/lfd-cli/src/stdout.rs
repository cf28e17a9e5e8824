//! Printing reports on stdout, once for every command.
//!
//! A reader that stops early (`lfd eval ... | head -1`, `... | true`) closes
//! the pipe; Rust ignores SIGPIPE, so the next write fails with `EPIPE`,
//! and `println!` would panic ("failed printing to stdout"). Every report
//! goes through [`print`] instead: a closed stdout becomes
//! [`StdoutClosed`], which `main` turns into a quiet exit 0 (the command's
//! files are already written; only the reader went away).

use std::io::Write;

use serde::Serialize;

/// Stdout was closed by its reader: the command ends quietly.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StdoutClosed;

impl std::fmt::Display for StdoutClosed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("stdout was closed")
    }
}

impl std::error::Error for StdoutClosed {}

/// Whether an error is (or was caused by) a closed stdout.
pub fn is_stdout_closed(e: &anyhow::Error) -> bool {
    e.chain()
        .any(|c| c.downcast_ref::<StdoutClosed>().is_some())
}

/// The error of a failed write to stdout: [`StdoutClosed`] for a closed
/// pipe, else the reason in words.
pub fn write_error(e: &std::io::Error) -> anyhow::Error {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        StdoutClosed.into()
    } else {
        anyhow::anyhow!("stdout: cannot write: {}", lfd_fs::describe_io(e))
    }
}

/// Writes `text` to stdout and flushes it.
pub fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| write_error(&e))
}

/// Writes `text` and a newline to stdout.
pub fn println(text: &str) -> anyhow::Result<()> {
    print(&format!("{text}\n"))
}

/// Writes a value as pretty JSON and a newline to stdout.
pub fn print_json<T: Serialize>(value: &T) -> anyhow::Result<()> {
    println(&serde_json::to_string_pretty(value)?)
}

/// Prints a report as pretty JSON or as its text form.
pub fn print_report<T: Serialize + std::fmt::Display>(
    report: &T,
    json: bool,
) -> anyhow::Result<()> {
    if json {
        print_json(report)
    } else {
        print(&report.to_string())
    }
}
