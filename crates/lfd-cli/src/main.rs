//! `lfd`: the offline toolchain. Parses arguments and hands over to
//! [`lfd_cli::run`]; this is the one place that turns an error into a
//! message and an exit code.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = lfd_cli::Cli::parse();
    match lfd_cli::run(cli) {
        Ok(code) => code.into(),
        Err(e) => {
            eprintln!("error: {e:#}");
            lfd_cli::Exit::Failure.into()
        }
    }
}
