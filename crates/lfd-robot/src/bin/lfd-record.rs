//! `lfd-record`: SocketCAN to MCAP. See `lfd_robot::record`. With `--check`,
//! the bus health check instead (`lfd_robot::check`).

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    if std::env::args_os().skip(1).any(|a| a == "--check") {
        let args = lfd_robot::cli::CheckArgs::parse();
        return match lfd_robot::cli::run_check(&args) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(3),
            Err(e) => {
                eprintln!("lfd-record --check: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let args = lfd_robot::cli::RecordArgs::parse();
    match lfd_robot::cli::run_record(&args) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lfd-record: {e}");
            ExitCode::FAILURE
        }
    }
}
