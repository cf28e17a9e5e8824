//! `lfd-teleop`: keyboard or scripted teleoperation onto the bus. See
//! `lfd_robot::teleop`.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = lfd_robot::cli::TeleopArgs::parse();
    match lfd_robot::cli::run_teleop(&args) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lfd-teleop: {e}");
            ExitCode::FAILURE
        }
    }
}
