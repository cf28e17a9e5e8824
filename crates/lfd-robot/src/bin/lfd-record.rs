//! `lfd-record`: SocketCAN to MCAP. See `lfd_robot::record`.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = lfd_robot::cli::RecordArgs::parse();
    match lfd_robot::cli::run_record(&args) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lfd-record: {e}");
            ExitCode::FAILURE
        }
    }
}
