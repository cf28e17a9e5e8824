//! Command lines of the binaries and the glue from arguments to the loops:
//! parse, open the sockets (before any file is created), install the stop
//! flag, run, print. The `main` functions only call these.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use clap::{Parser, ValueEnum};
use lfd_log::{EpisodeKind, Goal, WriterOptions};
use lfd_rmp::{IncrementalTeleop, MotionCommand, RobotProfile, TeleopIncrements};

use crate::Error;
use crate::bus::SocketBus;
use crate::record::{EpisodeInfo, LiveStatus, RecordConfig, RecordEnd, RecordSummary};
use crate::teleop::{
    InputSource, KeyboardSource, ScriptSource, TeacherConfig, TeleopConfig, TeleopSummary,
    parse_teacher_script,
};

/// Loads `rmp200`, `rmp100` or a TOML file (a value ending in `.toml` or
/// containing a `/`).
pub fn load_profile(spec: &str) -> Result<RobotProfile, Error> {
    if spec.ends_with(".toml") || spec.contains('/') {
        let path = Path::new(spec);
        let text = std::fs::read_to_string(path).map_err(|source| Error::File {
            path: path.to_path_buf(),
            what: "reading the robot profile",
            source,
        })?;
        Ok(RobotProfile::from_toml(&text, spec)?)
    } else {
        Ok(RobotProfile::builtin(spec)?)
    }
}

/// Accepts a task name this build knows (`positioning`, ...): a recording
/// of an unknown task could not be converted later.
pub fn parse_task(s: &str) -> Result<String, String> {
    lfd_task::task_by_name(s)
        .map(|_| s.to_owned())
        .map_err(|e| e.to_string())
}

/// Parses a goal as `x_m,y_m,theta_rad` (the runtime's rule, used by every
/// command line that takes a goal).
pub use lfd_runtime::parse_goal;

fn parse_duration_s(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1.0e7 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of seconds")),
    }
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

/// Demonstration or execution, as typed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum KindArg {
    /// A teacher drives.
    Demonstration,
    /// A learned policy drives.
    Execution,
}

/// `lfd-record`: record CAN interfaces to an MCAP log.
#[derive(Debug, Parser)]
#[command(
    name = "lfd-record",
    version,
    about = "Record one or two SocketCAN interfaces of a Segway RMP to an MCAP log",
    after_help = "Example:\n  lfd-record --iface can0 --out logs/demo-001.mcap --kind demonstration \\\n      --task positioning --teacher alice --goal 2.0,0.5,0 --duration-s 60\n\n\
The log is written as FILE.partial and renamed to FILE when the recording \
ends (SIGINT, SIGTERM or --duration-s). Exit status: 0 recorded, 1 error \
(a log is still finished if the bus failed mid-recording), 2 bad arguments.\n\n\
Before the first recording: `lfd-record --check --iface can0 [--seconds N]` \
listens and says whether the bus is healthy (see `lfd-record --check --help`)."
)]
pub struct RecordArgs {
    /// CAN interface to record (give twice for the two CU channels).
    #[arg(long = "iface", required = true, num_args = 1)]
    pub ifaces: Vec<String>,
    /// The log to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists (otherwise refused).
    #[arg(long)]
    pub overwrite: bool,
    /// Who drives.
    #[arg(long, value_enum)]
    pub kind: KindArg,
    /// Task name (checked before any interface is opened: an unknown task is
    /// a usage error, exit 2).
    #[arg(long, value_parser = parse_task)]
    pub task: String,
    /// Teacher id.
    #[arg(long)]
    pub teacher: Option<String>,
    /// Goal pose x_m,y_m,theta_rad.
    #[arg(long, value_parser = parse_goal, allow_hyphen_values = true)]
    pub goal: Option<Goal>,
    /// Primitive label.
    #[arg(long)]
    pub primitive: Option<String>,
    /// Episode number within the log.
    #[arg(long, default_value_t = 0)]
    pub episode_id: u32,
    /// Robot profile: rmp200, rmp100 or a TOML file.
    #[arg(long, default_value = "rmp200")]
    pub profile: String,
    /// Stop after this many seconds.
    #[arg(long, value_parser = parse_duration_s)]
    pub duration_s: Option<f64>,
    /// No live status line and no summary (errors are still printed).
    #[arg(long)]
    pub quiet: bool,
    /// Also write the final summary as JSON to this file.
    #[arg(long)]
    pub summary_out: Option<PathBuf>,
}

/// `lfd-record --check`: listen and judge the bus (`crate::check`).
#[derive(Debug, Parser)]
#[command(
    name = "lfd-record --check",
    version,
    about = "Check a Segway RMP's CAN bus before recording or running: status rates, complete cycles, error frames, another commander",
    after_help = "Example:\n  lfd-record --check --iface can0 --seconds 3\n\n\
Listens (sends nothing) and prints per status id (0x400..0x407) the frames \
seen and their rate against the protocol's 100 Hz, the share of complete \
status cycles, error frames by class, any 0x413 commands from another \
sender, and which profile the traffic fits (the RMP 50/100 and 200/400 send \
identical frames: the check says so rather than guess). Exit status: 0 \
healthy, 3 unhealthy (each problem printed with what to do: power the RMP, \
set the bitrate to 500000, stop the other commander...), 1 error (no such \
interface...), 2 bad arguments."
)]
pub struct CheckArgs {
    /// Check the bus instead of recording (required: it selects this mode).
    #[arg(long, required = true)]
    pub check: bool,
    /// CAN interface to check (give twice for the two CU channels).
    #[arg(long = "iface", required = true, num_args = 1)]
    pub ifaces: Vec<String>,
    /// How long to listen (s).
    #[arg(long, default_value_t = 3.0, value_parser = parse_duration_s)]
    pub seconds: f64,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `lfd-record --check` and prints the report; `Ok(healthy)`.
pub fn run_check(args: &CheckArgs) -> Result<bool, Error> {
    let mut bus = SocketBus::open(&args.ifaces)?;
    let stop = lfd_can::StopFlag::install().map_err(|source| Error::Signals { source })?;
    let report = crate::check::check_bus(&mut bus, args.seconds, &|| stop.is_set())?;
    let text = if args.json {
        let mut t = serde_json::to_string_pretty(&report).map_err(|e| Error::Bus {
            message: format!("the report does not serialize: {e}"),
        })?;
        t.push('\n');
        t
    } else {
        report.to_string()
    };
    // A closed stdout (a pipe to `head`) is not an error of the check.
    let _ = std::io::stdout().write_all(text.as_bytes());
    Ok(report.healthy())
}

/// Runs `lfd-record`. Opens every interface before creating the log, so a
/// missing interface leaves no file behind.
pub fn run_record(args: &RecordArgs) -> Result<RecordSummary, Error> {
    if args.ifaces.len() > 2 {
        return Err(Error::InvalidArgument {
            arg: "--iface",
            value: args.ifaces.join(","),
            reason: "at most two interfaces (the RMP's two CU channels)",
        });
    }
    if args.out.exists() && !args.overwrite {
        return Err(Error::File {
            path: args.out.clone(),
            what: "refusing to replace an existing log (use --overwrite)",
            source: std::io::Error::from(std::io::ErrorKind::AlreadyExists),
        });
    }
    if args.ifaces.len() == 2 && args.ifaces[0] == args.ifaces[1] {
        return Err(Error::InvalidArgument {
            arg: "--iface",
            value: args.ifaces.join(","),
            reason: "the same interface twice would record every frame twice",
        });
    }
    let profile = load_profile(&args.profile)?;
    let mut bus = SocketBus::open(&args.ifaces)?;
    let stop = lfd_can::StopFlag::install().map_err(|source| Error::Signals { source })?;
    let cfg = RecordConfig {
        out: args.out.clone(),
        episode: EpisodeInfo {
            episode_id: args.episode_id,
            kind: match args.kind {
                KindArg::Demonstration => EpisodeKind::Demonstration,
                KindArg::Execution => EpisodeKind::Execution,
            },
            task: args.task.clone(),
            teacher: args.teacher.clone(),
            goal: args.goal,
            primitive: args.primitive.clone(),
        },
        profile,
        duration_ns: args.duration_s.map(|s| (s * 1e9) as u64),
        writer: WriterOptions::with_foxglove(),
    };
    let live_line = !args.quiet && std::io::stderr().is_terminal();
    let mut on_live = |s: &LiveStatus| {
        if live_line {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r{}\x1b[K", s.line());
            let _ = err.flush();
        }
    };
    let summary = crate::record::record(&mut bus, &cfg, &|| stop.is_set(), &mut on_live)?;
    if live_line {
        eprintln!();
    }
    if !args.quiet {
        print!("{}", summary.text());
    }
    if let Some(p) = &args.summary_out {
        write_json(p, &summary)?;
    }
    if let RecordEnd::BusError(e) = &summary.end {
        return Err(Error::BusFailed {
            log: summary.path.clone(),
            message: e.clone(),
        });
    }
    Ok(summary)
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), Error> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| Error::File {
        path: path.to_path_buf(),
        what: "serialising the summary",
        source: std::io::Error::other(e),
    })?;
    bytes.push(b'\n');
    crate::write_file_atomically(path, &bytes)
}

/// `lfd-teleop`: drive the robot from the keyboard or a script.
#[derive(Debug, Parser)]
#[command(
    name = "lfd-teleop",
    version,
    about = "Teleoperate a Segway RMP over CAN: keyboard increments or a script of timed inputs",
    after_help = "Examples:\n  lfd-teleop --iface can0 --keyboard\n  lfd-teleop --iface vcan0 --script drive.txt --summary-out sent.json\n  \
lfd-teleop --iface can0 --keyboard --standby      # beside lfd-run: t takes over\n  \
lfd-teleop --iface can0 --keyboard --deadman      # with lfd-run --deadman: hold g\n\n\
Keyboard: up/down arrows raise/lower the speed by --dv-mps, left/right the \
turn rate by --domega-radps, space stops, q quits. Script lines: `t_s key \
up|down|left|right|space`, `t_s set v_mps omega_radps`, `t_s end`; # comments. \
Every exit (end, q, --duration-s, SIGINT, SIGTERM) that commanded sends a \
zero command last.\n\n\
Beside a running lfd-run (--standby, or --deadman): nothing moves the robot \
from here until you take over. t: take over (lfd-run sends a zero command \
and acknowledges; then you drive from standstill); t again: hand back (a \
zero command, then lfd-run drives again); e: end the run's episode; q or a \
signal while driving also ends it. --deadman: lfd-run --deadman drives only \
while you hold g (a terminal reports key presses, not releases: a first \
press counts 0.7 s, the key's auto-repeat 0.15 s each; lfd-run holds the \
robot 200 ms after the last heartbeat). Script lines for the same: `t_s \
takeover`, `t_s handback`, `t_s end-episode`, `t_s deadman down|up`."
)]
pub struct TeleopArgs {
    /// CAN interface to send on.
    #[arg(long)]
    pub iface: String,
    /// 0x413 send rate, 20-50 Hz.
    #[arg(long, default_value_t = 30.0)]
    pub rate_hz: f64,
    /// Read the arrow keys from the terminal.
    #[arg(long, conflicts_with = "script", required_unless_present = "script")]
    pub keyboard: bool,
    /// Play a script of timed inputs.
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Robot profile: rmp200, rmp100 or a TOML file (scales and limits).
    #[arg(long, default_value = "rmp200")]
    pub profile: String,
    /// Stop after this many seconds.
    #[arg(long, value_parser = parse_duration_s)]
    pub duration_s: Option<f64>,
    /// Speed step of up/down (m/s).
    #[arg(long, default_value_t = 0.05, value_parser = parse_positive)]
    pub dv_mps: f64,
    /// Turn-rate step of left/right (rad/s).
    #[arg(long, default_value_t = 0.1, value_parser = parse_positive)]
    pub domega_radps: f64,
    /// Also write the summary (frames sent...) as JSON to this file.
    #[arg(long)]
    pub summary_out: Option<PathBuf>,
    /// No summary on standard output.
    #[arg(long)]
    pub quiet: bool,
    /// Beside a running `lfd-run`: send no motion until a takeover (key t,
    /// script `takeover`) was acknowledged.
    #[arg(long)]
    pub standby: bool,
    /// Dead-man mode (implies --standby): send the heartbeat that lets
    /// `lfd-run --deadman` drive while the enable key g is held (script
    /// `deadman down|up`).
    #[arg(long)]
    pub deadman: bool,
}

/// The setpoint line of the keyboard display.
pub fn setpoint_line(cmd: MotionCommand) -> String {
    format!(
        "v {:+.2} m/s  omega {:+.2} rad/s   (arrows change, space stops, q quits)",
        cmd.velocity_mps, cmd.turn_radps
    )
}

/// Runs `lfd-teleop`. Reads and checks the script, the profile and the
/// terminal before the interface is opened, so nothing is sent when they are
/// wrong.
pub fn run_teleop(args: &TeleopArgs) -> Result<TeleopSummary, Error> {
    crate::teleop::validate_rate_hz(args.rate_hz)?;
    let profile = load_profile(&args.profile)?;
    let mut teleop = IncrementalTeleop::for_profile(
        &profile,
        TeleopIncrements {
            dv_mps: args.dv_mps,
            domega_radps: args.domega_radps,
        },
    )?;
    let script = match &args.script {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| Error::File {
                path: path.clone(),
                what: "reading the teleop script",
                source,
            })?;
            Some(parse_teacher_script(&text, &path.display().to_string())?)
        }
        None => None,
    };
    let mut source: Box<dyn InputSource> = match script {
        Some((s, teacher)) => Box::new(ScriptSource::with_teacher(s, teacher)),
        None => Box::new(KeyboardSource::stdin()?),
    };
    let teacher = TeacherConfig {
        standby: args.standby,
        deadman: args.deadman,
    };
    let mut bus = SocketBus::open(std::slice::from_ref(&args.iface))?;
    let stop = lfd_can::StopFlag::install().map_err(|source| Error::Signals { source })?;
    let cfg = TeleopConfig {
        iface: 0,
        rate_hz: args.rate_hz,
        duration_ns: args.duration_s.map(|s| (s * 1e9) as u64),
        profile,
    };
    let show = args.keyboard;
    let mut on_setpoint = |cmd: MotionCommand| {
        if show {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r{}\x1b[K", setpoint_line(cmd));
            let _ = err.flush();
        }
    };
    let quiet = args.quiet;
    let mut on_teacher = |what: &str| {
        if show {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r{what}\x1b[K\n");
            let _ = err.flush();
        } else if !quiet {
            eprintln!("lfd-teleop: {what}");
        }
    };
    let result = crate::teleop::drive_with_teacher(
        &mut bus,
        source.as_mut(),
        &mut teleop,
        &cfg,
        teacher,
        &|| stop.is_set(),
        &mut on_setpoint,
        &mut on_teacher,
    );
    // Restore the terminal before printing anything else.
    drop(source);
    if show {
        eprintln!();
    }
    let summary = result?;
    if !args.quiet {
        println!(
            "{}: sent {} 0x413 frames ({} moving) in {:.1} s at {:.1} Hz; longest gap {:.1} ms, {} late; ended by {:?}",
            summary.iface,
            summary.frames_sent,
            summary.moving_frames,
            summary.duration_s,
            summary.achieved_rate_hz,
            summary.max_gap_ms,
            summary.late_sends,
            summary.end
        );
    }
    if let Some(p) = &args.summary_out {
        write_json(p, &summary)?;
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;
    use lfd_rmp::TeleopScript;

    #[test]
    fn command_lines_are_consistent() {
        RecordArgs::command().debug_assert();
        TeleopArgs::command().debug_assert();
    }

    #[test]
    fn record_args_parse() {
        let a = RecordArgs::try_parse_from([
            "lfd-record",
            "--iface",
            "vcan0",
            "--iface",
            "vcan1",
            "--out",
            "x.mcap",
            "--kind",
            "execution",
            "--task",
            "positioning",
            "--goal",
            "-1.5,2,0.25",
            "--duration-s",
            "3",
        ])
        .expect("parses");
        assert_eq!(a.ifaces, vec!["vcan0", "vcan1"]);
        assert_eq!(a.kind, KindArg::Execution);
        assert_eq!(
            a.goal,
            Some(Goal {
                x_m: -1.5,
                y_m: 2.0,
                theta_rad: 0.25
            })
        );
        assert_eq!(a.profile, "rmp200");
        let e = RecordArgs::try_parse_from([
            "lfd-record",
            "--iface",
            "vcan0",
            "--out",
            "x",
            "--kind",
            "demonstration",
            "--task",
            "positioning",
            "--goal",
            "1,2",
        ])
        .expect_err("bad goal");
        assert!(e.to_string().contains("x_m,y_m,theta_rad"), "{e}");
    }

    #[test]
    fn teleop_args_need_exactly_one_source() {
        assert!(TeleopArgs::try_parse_from(["lfd-teleop", "--iface", "vcan0"]).is_err());
        assert!(
            TeleopArgs::try_parse_from([
                "lfd-teleop",
                "--iface",
                "v",
                "--keyboard",
                "--script",
                "s"
            ])
            .is_err()
        );
        let a = TeleopArgs::try_parse_from(["lfd-teleop", "--iface", "v", "--script", "s"])
            .expect("parses");
        assert_eq!((a.rate_hz, a.dv_mps, a.domega_radps), (30.0, 0.05, 0.1));
        assert!(
            TeleopArgs::try_parse_from([
                "lfd-teleop",
                "--iface",
                "v",
                "--keyboard",
                "--dv-mps",
                "0"
            ])
            .is_err()
        );
    }

    #[test]
    fn goals_and_profiles() {
        assert!(parse_goal("1,2,nan").is_err());
        assert!(parse_goal("1,2,3,4").is_err());
        assert_eq!(load_profile("rmp100").expect("builtin").name, "rmp100");
        let e = load_profile("rmp9").expect_err("unknown");
        assert!(e.to_string().contains("rmp9"), "{e}");
        let e = load_profile("/no/such/profile.toml").expect_err("missing");
        assert!(e.to_string().contains("/no/such/profile.toml"), "{e}");
    }

    #[test]
    fn missing_interface_fails_before_any_file_exists() {
        let dir = std::env::temp_dir().join(format!("lfd-robot-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let out = dir.join("never.mcap");
        let args = RecordArgs::try_parse_from([
            "lfd-record",
            "--iface",
            "nosuchcan3",
            "--out",
            out.to_str().expect("utf-8 path"),
            "--kind",
            "demonstration",
            "--task",
            "positioning",
            "--quiet",
        ])
        .expect("parses");
        let e = run_record(&args).expect_err("no interface");
        assert!(e.to_string().contains("nosuchcan3"), "{e}");
        let left: Vec<_> = std::fs::read_dir(&dir).expect("list").collect();
        assert!(left.is_empty(), "files left behind: {left:?}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn shipped_demo_script_parses_and_ends() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/demo-drive.txt");
        let text = std::fs::read_to_string(path).expect("shipped script");
        let s = TeleopScript::parse(&text, path).expect("parses");
        assert_eq!(s.end_offset_ns(), Some(12_000_000_000));
    }

    #[test]
    fn teleop_checks_script_before_touching_the_bus() {
        let dir = std::env::temp_dir().join(format!("lfd-robot-tcli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let script = dir.join("bad.txt");
        std::fs::write(&script, "0 key up\n1 key warp\n").expect("write");
        let args = TeleopArgs::try_parse_from([
            "lfd-teleop",
            "--iface",
            "nosuchcan4",
            "--script",
            script.to_str().expect("utf-8 path"),
        ])
        .expect("parses");
        let e = run_teleop(&args).expect_err("bad script").to_string();
        assert!(e.contains("bad.txt:2:") && e.contains("warp"), "{e}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
