//! `lfd`: the offline toolchain. Parses arguments and hands over to
//! [`lfd_cli::run`]; this is the one place that turns an error into a
//! message and an exit code.

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // Before any other thread starts: a SIGINT, SIGTERM or SIGHUP removes
    // the temporaries of outputs being written, then ends the process.
    lfd_fs::remove_temporaries_on_termination();
    let cli = lfd_cli::Cli::parse();
    let json = cli.wants_json();
    match lfd_cli::run(cli) {
        Ok(code) => code.into(),
        // The reader of our stdout went away: nothing more to say to it.
        Err(e) if lfd_cli::stdout::is_stdout_closed(&e) => lfd_cli::Exit::Success.into(),
        Err(e) => {
            let message = lfd_cli::error_message(&e);
            // Best effort on closed streams: the exit code still tells.
            let _ = writeln!(std::io::stderr(), "error: {message}");
            if json {
                let _ = lfd_cli::stdout::println(&lfd_cli::json_error(&message));
            }
            lfd_cli::Exit::Failure.into()
        }
    }
}
