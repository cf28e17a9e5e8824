//! `lfd-run` on the robot: its command line and the glue from arguments to
//! the runtime's loop (`lfd-runtime`, the same loop the simulator's worlds
//! run) on SocketCAN. Everything that can be refused is checked before the
//! interface is opened.

mod cli;

pub use cli::{
    DEFAULT_MAX_DURATION_S, EndOn, PreparedRun, RunArgs, capped_profile, exit_code, prepare,
    run_command,
};
pub use lfd_runtime::{
    BundleFile, ReplayReport, RunConfig, RunEnd, RunObserver, RunSummary, load_bundle,
    log_metadata, pose_is_finite, replay, replay_reader, run, run_into, run_metadata,
    summary_metadata,
};
