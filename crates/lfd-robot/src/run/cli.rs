//! The command line of `lfd-run` and the glue from arguments to the loop:
//! everything that can be refused is checked before the bus is opened.

use std::path::PathBuf;

use clap::{Parser, ValueEnum};
use lfd_control::{ControlConfig, EndRule};
use lfd_log::Goal;
use lfd_task::{TaskContext, task_by_name};

use lfd_runtime::{RunConfig, RunSummary, load_bundle};

use crate::Error;
use crate::bus::SocketBus;
use crate::cli::{load_profile, parse_goal};

fn parse_rate_hz(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    ControlConfig::at_rate_hz(v).map_err(|e| e.to_string())?;
    Ok(v)
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1.0e7 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of seconds")),
    }
}

fn parse_cap(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

/// `--max-duration-s` when it is not given (s). A first run on a real robot
/// wants a run that ends by itself even if the policy never comes to rest:
/// 60 s is longer than any positioning episode of the bundled tasks (they
/// end at rest within about 20 s) and short enough to wait out.
pub const DEFAULT_MAX_DURATION_S: f64 = 60.0;

fn parse_ms(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1.0e6 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of milliseconds")),
    }
}

/// How `lfd-run` ends an episode by itself (`--end-on`): [`EndOn::Rest`] is
/// [`EndRule::AT_REST_DEFAULT`], [`EndOn::Success`] is [`EndRule::OnSuccess`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EndOn {
    /// Once the robot has come to rest (15 still steps, after 1 s)
    Rest,
    /// As soon as the task's success criterion holds
    Success,
}

impl EndOn {
    /// The core's rule.
    pub fn rule(self) -> EndRule {
        match self {
            Self::Rest => EndRule::AT_REST_DEFAULT,
            Self::Success => EndRule::OnSuccess,
        }
    }
}

/// `lfd-run`: run a policy bundle on the robot.
#[derive(Debug, Parser)]
#[command(
    name = "lfd-run",
    version,
    about = "Run a policy bundle on a Segway RMP over SocketCAN, safely, and log the run to MCAP",
    after_help = "Example:\n  lfd-run --iface can0 --bundle policy.lfdb --task positioning --goal 2.0,0.5,0 \\\n      --out logs/run-001.mcap --max-duration-s 30\n\n\
The bundle is checked (checksum, format version, policy kind, task, robot \
profile) before the interface is opened: a bundle for another task or robot, \
or of a kind this build does not run, is refused and nothing is sent. Every \
kind runs (lwr, bc, fps, dwl); a dwl bundle samples its source at every step \
from a seeded stream (--selection-seed N, default derived from the start \
time; the seed is logged, each draw is in /policy/step, and a replay \
reproduces the run). The goal is in the episode's odometry frame (the robot's \
pose at the first status cycle is the origin, facing +x). End: by default \
(--end-on rest) the episode ends once the robot has come to rest, measured \
|v| < 0.02 m/s and |omega| < 0.05 rad/s at 15 consecutive steps, not before \
1 s: goal_reached if the task's success criterion holds there, else \
at_rest_not_at_goal. --end-on success ends it the moment the criterion holds \
(for positioning, within 1 m and pi/2: about a metre short of the goal). \
Either way --max-duration-s (default 60 s: a first run ends by itself even \
if the policy never comes to rest) and SIGINT/SIGTERM end it too. Speed: \
--max-speed-mps and --max-turn-radps cap the commands below the bundle's \
and the profile's limits (the strictest of the three wins); start a first \
run with e.g. --max-speed-mps 0.3 --max-turn-radps 0.5. Safety: CAN \
bus-off or error-passive, or status \
silent for more than 100 ms or a burst of dropped cycles holds the robot \
(zero commands) until status is steady again; a fault bit in status word 1, a \
non-finite observation, a bad prediction, three consecutive overruns of the \
prediction deadline, a robot restart, SIGINT or SIGTERM end the episode with \
a zero command. The log (FILE.partial until finished) holds the raw frames \
(/can/rx, /can/tx), CAN error frames (/can/error), /rmp/status, \
/policy/step, /run/event, /episode and the bundle.\n\n\
Teacher: --deadman drives only while `lfd-teleop --deadman` reports its \
enable key held (heartbeat older than 200 ms, or released: hold, with an \
event). At any time `lfd-teleop` on the same bus can take over (key t): this \
runtime sends one zero command, acknowledges, and sends no motion while the \
teacher drives (logged on /teleop/command, steps in mode takeover); key t \
again hands back (the policy drives, ramping up from zero), key e ends the \
episode (teacher_ended).\n\n\
Exit status: 0 the episode ended by its goal, at rest away from it, its \
maximum duration or a stop request; 3 it ended by a safety stop (the log says which); 1 an error (the \
bundle was refused, the bus failed...); 2 bad arguments."
)]
pub struct RunArgs {
    /// CAN interface to drive the robot on.
    #[arg(long)]
    pub iface: String,
    /// The policy bundle (`lfd export`).
    #[arg(long)]
    pub bundle: PathBuf,
    /// Task name; the bundle must be for this task and version.
    #[arg(long)]
    pub task: String,
    /// Goal pose x_m,y_m,theta_rad in the episode's odometry frame.
    #[arg(long, value_parser = parse_goal, allow_hyphen_values = true)]
    pub goal: Goal,
    /// The execution log to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists (otherwise refused).
    #[arg(long)]
    pub overwrite: bool,
    /// Robot profile: rmp200, rmp100 or a TOML file; the bundle must be for it.
    #[arg(long, default_value = "rmp200")]
    pub profile: String,
    /// Control rate (Hz), 10-50.
    #[arg(long, default_value_t = lfd_control::DEFAULT_RATE_HZ, value_parser = parse_rate_hz)]
    pub rate_hz: f64,
    /// End the episode after this many seconds (default 60: a first run
    /// ends by itself even if the policy never comes to rest).
    #[arg(long, value_parser = parse_seconds, default_value_t = DEFAULT_MAX_DURATION_S)]
    pub max_duration_s: f64,
    /// Cap the translational speed (m/s) below the bundle's and the
    /// profile's limits (the strictest wins).
    #[arg(long, value_parser = parse_cap)]
    pub max_speed_mps: Option<f64>,
    /// Cap the turn rate (rad/s) below the bundle's and the profile's
    /// limits (the strictest wins).
    #[arg(long, value_parser = parse_cap)]
    pub max_turn_radps: Option<f64>,
    /// When the episode ends by itself: `rest` once the robot has stopped
    /// (goal_reached or at_rest_not_at_goal), `success` as soon as the
    /// task's success criterion holds.
    #[arg(long, value_enum, default_value_t = EndOn::Rest)]
    pub end_on: EndOn,
    /// Episode number within the log.
    #[arg(long, default_value_t = 0)]
    pub episode_id: u32,
    /// Prediction deadline (ms); default half the control period.
    #[arg(long, value_parser = parse_ms)]
    pub deadline_ms: Option<f64>,
    /// Status timeout (ms): silence longer than this holds the robot.
    #[arg(long, default_value_t = 100.0, value_parser = parse_ms)]
    pub status_timeout_ms: f64,
    /// No summary on standard output (errors are still printed).
    #[arg(long)]
    pub quiet: bool,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    pub summary_out: Option<PathBuf>,
    /// Seed of the draw stream a `dwl` bundle samples its source with at
    /// every step (a replay reproduces the run from it). Default: derived
    /// from the time the run starts. Logged for every run (`lfd.run`
    /// `selection_seed`).
    #[arg(long, value_name = "N")]
    pub selection_seed: Option<u64>,
    /// Dead-man mode: send motion only while the teacher holds the enable
    /// key of `lfd-teleop --deadman` (its heartbeat, CAN id 0x7A0 on this
    /// interface); a heartbeat older than --deadman-timeout-ms, or a
    /// release, holds the robot with a `deadman_released` event.
    #[arg(long)]
    pub deadman: bool,
    /// Dead-man timeout (ms), on the bus clock.
    #[arg(long, default_value_t = 200.0, value_parser = parse_ms, requires = "deadman")]
    pub deadman_timeout_ms: f64,
}

impl RunArgs {
    /// The core's configuration from the arguments.
    pub fn control_config(&self) -> Result<ControlConfig, Error> {
        let mut cfg = ControlConfig::at_rate_hz(self.rate_hz)?;
        cfg.max_duration_ns = Some((self.max_duration_s * 1e9).round() as u64);
        if let Some(ms) = self.deadline_ms {
            cfg.prediction_deadline_ns = (ms * 1e6).round() as u64;
        }
        cfg.status_timeout_ns = (self.status_timeout_ms * 1e6).round() as u64;
        cfg.end_rule = self.end_on.rule();
        if self.deadman {
            cfg.deadman_timeout_ns = Some((self.deadman_timeout_ms * 1e6).round() as u64);
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

/// A run checked and ready for a bus: what [`prepare`] makes of the
/// arguments.
#[derive(Debug)]
pub struct PreparedRun {
    /// The core's setup (profile with the caps applied, limits, goal).
    pub setup: lfd_control::ControlSetup,
    /// The bundle's policy (any kind) with its selection draw stream
    /// seeded (`--selection-seed`, or from the time of [`prepare`]).
    pub predictor: lfd_control::PolicyPredictor,
    /// The bundle file as the log attaches it.
    pub file: lfd_runtime::BundleFile,
    /// The episode's configuration.
    pub cfg: RunConfig,
}

/// The profile with `--max-speed-mps` / `--max-turn-radps` applied: each
/// limit becomes the smaller of the profile's and the flag's (the bundle's
/// own limits are applied after, by the core: the strictest wins).
pub fn capped_profile(
    mut profile: lfd_rmp::RobotProfile,
    max_speed_mps: Option<f64>,
    max_turn_radps: Option<f64>,
) -> lfd_rmp::RobotProfile {
    if let Some(v) = max_speed_mps {
        profile.max_speed_mps = profile.max_speed_mps.min(v);
    }
    if let Some(w) = max_turn_radps {
        profile.max_turn_rate_radps = profile.max_turn_rate_radps.min(w);
    }
    profile
}

/// Checks everything that can be refused before a bus is opened: profile
/// (with the caps), task, bundle (verified), limits, goal and the output.
pub fn prepare(args: &RunArgs) -> Result<PreparedRun, Error> {
    let profile = capped_profile(
        load_profile(&args.profile)?,
        args.max_speed_mps,
        args.max_turn_radps,
    );
    let task = task_by_name(&args.task).map_err(|source| Error::Task { source })?;
    let (file, bundle) = load_bundle(&args.bundle, task.as_ref(), &profile)?;
    let config = args.control_config()?;
    let context = TaskContext::goal_pose(args.goal.x_m, args.goal.y_m, args.goal.theta_rad);
    let spec = bundle.policy.action_spec().clone();
    let setup = lfd_control::ControlSetup::new(task, context, profile, &spec, config)?;
    if args.out.exists() && !args.overwrite {
        return Err(Error::File {
            path: args.out.clone(),
            what: "refusing to replace an existing log (use --overwrite)",
            source: std::io::Error::from(std::io::ErrorKind::AlreadyExists),
        });
    }
    let selection_seed = args
        .selection_seed
        .unwrap_or_else(|| lfd_control::seed_from_time_ns(wall_clock_ns()));
    Ok(PreparedRun {
        setup,
        predictor: lfd_control::PolicyPredictor::new(bundle.policy, selection_seed),
        file,
        cfg: RunConfig::new(args.out.clone(), args.episode_id, args.goal),
    })
}

/// Now on the wall clock (ns since the Unix epoch; 0 before it), the
/// clock the run's start time is on.
fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Runs `lfd-run`: profile, task, bundle (verified), limits and goal are
/// checked first ([`prepare`]); then the interface is opened, then the log
/// is created.
pub fn run_command(args: &RunArgs) -> Result<RunSummary, Error> {
    let p = prepare(args)?;
    let mut bus = SocketBus::open(std::slice::from_ref(&args.iface))?;
    let stop = lfd_can::StopFlag::install().map_err(|source| Error::Signals { source })?;
    let summary = lfd_runtime::run(&mut bus, p.setup, p.predictor, &p.file, &p.cfg, &|| {
        stop.is_set()
    })?;
    if !args.quiet {
        print!("{}", summary.text());
    }
    if let Some(p) = &args.summary_out {
        let mut bytes = serde_json::to_vec_pretty(&summary).map_err(|e| Error::File {
            path: p.clone(),
            what: "serialising the summary",
            source: std::io::Error::other(e),
        })?;
        bytes.push(b'\n');
        crate::write_file_atomically(p, &bytes)?;
    }
    Ok(summary)
}

/// The process exit code for a run's result (see `--help`).
pub fn exit_code(result: &Result<RunSummary, Error>) -> u8 {
    match result {
        Ok(s) if s.end.is_safety_stop() => 3,
        Ok(_) => 0,
        Err(_) => 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn fixture_bundle() -> String {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../fixtures/bundles/positioning-small.lfdb"
        )
        .to_string()
    }

    fn args(extra: &[&str]) -> RunArgs {
        let mut argv = vec!["lfd-run", "--iface", "nosuchcan5", "--out"];
        argv.extend_from_slice(extra);
        RunArgs::try_parse_from(argv).expect("parses")
    }

    #[test]
    fn command_line_is_consistent_and_parses() {
        RunArgs::command().debug_assert();
        let b = fixture_bundle();
        let a = args(&[
            "x.mcap",
            "--bundle",
            &b,
            "--task",
            "positioning",
            "--goal",
            "-1.5,2,0.25",
            "--max-duration-s",
            "12",
            "--deadline-ms",
            "5",
        ]);
        assert_eq!((a.rate_hz, a.profile.as_str()), (30.0, "rmp200"));
        let cfg = a.control_config().expect("config");
        assert_eq!(cfg.max_duration_ns, Some(12_000_000_000));
        assert_eq!(cfg.prediction_deadline_ns, 5_000_000);
        assert_eq!(cfg.status_timeout_ns, 100_000_000);
        assert_eq!(cfg.end_rule, EndRule::AT_REST_DEFAULT, "rest by default");
        let on_success = RunArgs::try_parse_from([
            "lfd-run", "--iface", "v", "--out", "x", "--bundle", "b", "--task", "t", "--goal",
            "1,2,3", "--end-on", "success",
        ])
        .expect("parses");
        let cfg = on_success.control_config().expect("config");
        assert_eq!(cfg.end_rule, EndRule::OnSuccess);
        assert_eq!(
            cfg.max_duration_ns,
            Some(60_000_000_000),
            "a documented default end"
        );
        let e = RunArgs::try_parse_from([
            "lfd-run",
            "--iface",
            "v",
            "--out",
            "x",
            "--bundle",
            "b",
            "--task",
            "t",
            "--goal",
            "1,2,3",
            "--rate-hz",
            "200",
        ])
        .expect_err("too fast");
        assert!(e.to_string().contains("10 and 50 Hz"), "{e}");
    }

    #[test]
    fn the_selection_seed_is_the_flag_or_derived_from_the_time() {
        let b = fixture_bundle();
        let base = [
            "x.mcap",
            "--bundle",
            &b,
            "--task",
            "positioning",
            "--goal",
            "1,0,0",
        ];
        let mut seeded = base.to_vec();
        seeded.extend(["--selection-seed", "18446744073709551615"]);
        let p = prepare(&args(&seeded)).expect("prepared");
        assert_eq!(
            lfd_control::Predictor::selection_seed(&p.predictor),
            Some(u64::MAX)
        );
        let a = prepare(&args(&base)).expect("prepared");
        let b2 = prepare(&args(&base)).expect("prepared");
        // Two runs a moment apart get different streams.
        assert_ne!(a.predictor.seed(), b2.predictor.seed());
        let mut bad = base.to_vec();
        bad.extend(["--selection-seed", "-1"]);
        let mut argv = vec!["lfd-run", "--iface", "v", "--out"];
        argv.extend_from_slice(&bad);
        assert!(
            RunArgs::try_parse_from(argv).is_err(),
            "a negative seed is refused"
        );
    }

    /// The bundle is checked before the interface is opened: a wrong one is
    /// refused with its reason even though the interface does not exist.
    #[test]
    fn a_refused_bundle_is_reported_before_the_interface_is_touched() {
        let dir = std::env::temp_dir().join(format!("lfd-run-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let out = dir.join("never.mcap");
        let b = fixture_bundle();
        let o = out.to_string_lossy().into_owned();
        let e = run_command(&args(&[
            &o,
            "--bundle",
            &b,
            "--task",
            "positioning-with-action",
            "--goal",
            "1,0,0",
        ]))
        .expect_err("wrong task");
        let text = e.to_string();
        assert!(
            matches!(e, Error::Runtime(lfd_runtime::Error::BundleRefused { .. })),
            "{text}"
        );
        assert!(
            text.contains("positioning-with-action") && !text.contains("nosuchcan5"),
            "{text}"
        );
        let e = run_command(&args(&[
            &o,
            "--bundle",
            &b,
            "--task",
            "positioning",
            "--goal",
            "1,0,0",
            "--profile",
            "rmp100",
        ]))
        .expect_err("wrong robot");
        assert!(e.to_string().contains("rmp100"), "{e}");
        // A good bundle gets as far as the interface, whose error names it.
        let e = run_command(&args(&[
            &o,
            "--bundle",
            &b,
            "--task",
            "positioning",
            "--goal",
            "1,0,0",
        ]))
        .expect_err("no interface");
        assert!(e.to_string().contains("nosuchcan5"), "{e}");
        let left: Vec<_> = std::fs::read_dir(&dir).expect("list").collect();
        assert!(left.is_empty(), "files left behind: {left:?}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
        assert_eq!(exit_code(&Err(e)), 1);
    }
}
