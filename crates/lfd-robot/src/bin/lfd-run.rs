//! `lfd-run`: a policy bundle drives the robot over SocketCAN, and the run is
//! logged. See `lfd_robot::run`.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = lfd_robot::run::RunArgs::parse();
    let result = lfd_robot::run::run_command(&args);
    if let Err(e) = &result {
        eprintln!("lfd-run: {e}");
    }
    ExitCode::from(lfd_robot::run::exit_code(&result))
}
