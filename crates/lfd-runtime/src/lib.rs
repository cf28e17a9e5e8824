//! The runtime's application loop: what `lfd-run` runs on the robot and
//! what the simulator's worlds run for every execution, generic over a
//! [`lfd_rmp::Bus`] and the clock that bus keeps. A policy bundle drives the
//! robot through the sans-io [`lfd_control::ControlCore`], and the run is
//! logged as the execution-log contract ([`lfd_log::execution`]) says.
//! On the robot the bus is SocketCAN (`lfd-robot`); beside the simulated
//! plant it is `lfd-rmp-sim`'s `PlantBus` on a virtual clock: the same
//! application with its driver replaced.
//!
//! Before the bus: [`load_bundle`] reads the bundle and checks its magic,
//! format version, checksum, policy kind (one this build runs, with
//! sub-policies that fit it), task (name, version, observation and action
//! specs) and robot profile, and [`lfd_control::ControlSetup`] checks the
//! limits and the goal; a refusal is an error that says why, and nothing has
//! been opened or sent yet.
//!
//! Per received frame: the raw frame on `/can/rx` (kernel receive time), the
//! core's [`lfd_control::ControlCore::on_frame`], the decoded cycle on
//! `/rmp/status` when one closes, and the core's events on `/run/event`. Per
//! control period (an absolute schedule, no catch-up bursts, at least 10 ms
//! between commands): the frames already queued are read first (so a fault
//! that has arrived is seen by this step: the reaction to a frame is at
//! most the one command whose step was being computed when it arrived),
//! then [`lfd_control::ControlCore::tick`] with the measured work time of
//! the previous step, then `/policy/step`, the 0x413 frame sent and logged
//! on `/can/tx`, and the events. A frame that begins a stop or a
//! hold makes the next command go out at once (10 ms after the previous at
//! the earliest). A stop request (SIGINT/SIGTERM on the robot): the core's
//! stop command is sent, then the log is finished. The episode ends by
//! itself by the core's [`lfd_control::EndRule`]. The bundle is attached to
//! the log and the core's configuration written as the metadata record
//! `lfd.run` with the policy's summary and the seed of the DWL selection
//! draws ([`lfd_control::PolicyPredictor`]), so the log alone is enough to
//! replay the run, sampled sources included ([`replay`]).
//!
//! The teacher's frames ([`lfd_control::teacher`]) are received and logged
//! like any other; the core decides. While a teacher has taken over, a
//! step may send no 0x413 ([`lfd_control::StepOutput::send_motion`]), a
//! step's notice to teleop goes out right after its command, and every
//! 0x413 the teacher sends is logged on `/teleop/command` (source
//! `bus:0x413:IFACE`, as the recorder names it) at its receive time.
//!
//! CAN error frames ([`lfd_rmp::Bus::take_error_frame`], taken after every
//! receive) of the run's interface go on `/can/error`; bus-off and
//! error-passive ([`lfd_rmp::ErrorFrame::holds_robot`]) hold the robot
//! through [`lfd_control::ControlCore::on_bus_error`] (zero commands, an
//! `inputs_stale` event with reason `bus_error`, the next command at once),
//! and it resumes as after silence.
//!
//! Order of writes, which [`replay`] relies on: a frame's `/can/rx`, then its
//! `/rmp/status` (or `/teleop/command`), then its events; a step's
//! `/policy/step`, then its `/can/tx` (command, then notice), then its
//! events.
//!
//! Reads no clock but the bus's, opens no socket, starts no thread; the only
//! file it opens is the bundle ([`load_bundle`]) and the log it is asked to
//! write ([`run`]) or replay ([`replay`]).

mod replay;

pub use replay::{ReplayReport, replay, replay_reader};

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

use lfd_control::{
    ControlCore, ControlSetup, CoreEvent, CoreStats, EndReason, Predictor, StepOutput,
};
use lfd_log::{
    CAN_ERROR_SCHEMA_JSON, CAN_ERROR_SCHEMA_NAME, CAN_ERROR_TOPIC, CanErrorRecord, Direction,
    EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, LogMetadata, LogWriter, StatusRecord,
    TeleopCommand, WriterOptions,
};
use lfd_policy::{BundleCheck, PolicyBundle};
use lfd_rmp::{CycleStats, Pose2, RobotProfile};
use lfd_task::Task;
use serde::Serialize;

use lfd_log::execution::{
    BUNDLE_MEDIA_TYPE, POLICY_STEP_SCHEMA_JSON, POLICY_STEP_SCHEMA_NAME, POLICY_STEP_TOPIC,
    RUN_EVENT_SCHEMA_JSON, RUN_EVENT_SCHEMA_NAME, RUN_EVENT_TOPIC, RUN_METADATA_NAME,
    RUN_SUMMARY_METADATA_NAME, RunMetadata, RunSummaryRecord,
};
use lfd_rmp::{Bus, BusFrame, MIN_COMMAND_GAP_NS};

/// Everything that can go wrong around the loop. Each variant names what it
/// was about.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Writing or reading the log failed.
    #[error(transparent)]
    Log(#[from] lfd_log::LogError),
    /// The loop was asked for an interface the bus does not have.
    #[error("interface index {index} out of range (the bus has {count})")]
    NoSuchIfaceIndex {
        /// Requested index.
        index: usize,
        /// Interfaces on the bus.
        count: usize,
    },
    /// A value that must be logged does not serialize.
    #[error("{what} does not serialize to JSON: {reason}")]
    Json {
        /// What.
        what: &'static str,
        /// Why.
        reason: &'static str,
    },
    /// Reading a file.
    #[error("{path}: {what}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The policy bundle was refused (the source says which check failed).
    #[error("policy bundle {path} refused, nothing was sent: {source}")]
    BundleRefused {
        /// The bundle file.
        path: PathBuf,
        /// Why.
        source: lfd_policy::Error,
    },
    /// An execution log cannot be replayed.
    #[error("replaying {path}: {reason}")]
    Replay {
        /// The log.
        path: PathBuf,
        /// What is missing or wrong.
        reason: String,
    },
}

/// Parses a goal as `x_m,y_m,theta_rad` (how the `lfd` record and the
/// command lines write it).
pub fn parse_goal(s: &str) -> Result<Goal, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y, t] = parts.as_slice() else {
        return Err(format!("`{s}`: expected x_m,y_m,theta_rad (three numbers)"));
    };
    let num = |w: &str| -> Result<f64, String> {
        match w.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("`{w}` in `{s}` is not a finite number")),
        }
    };
    Ok(Goal {
        x_m: num(x)?,
        y_m: num(y)?,
        theta_rad: num(t)?,
    })
}

/// A goal as the `lfd` record writes it.
pub fn format_goal(g: &Goal) -> String {
    format!("{},{},{}", g.x_m, g.y_m, g.theta_rad)
}
/// At most this many queued frames are read before a due step (a flooded
/// bus cannot hold commands back).
const MAX_DRAIN_FRAMES: usize = 512;

/// A bundle file as the log attaches it.
#[derive(Debug, Clone)]
pub struct BundleFile {
    /// The file's bytes, as they are.
    pub bytes: Vec<u8>,
    /// The attachment name: the file name.
    pub name: String,
    /// The bundle's verified checksum (hex SHA-256).
    pub sha256: String,
}

/// Reads the bundle at `path` and verifies it for `task` and `profile`
/// (magic, format version, checksum, task name and version, observation and
/// action specs, robot profile). The error names the file and says which
/// check failed.
pub fn load_bundle(
    path: &Path,
    task: &dyn Task,
    profile: &RobotProfile,
) -> Result<(BundleFile, PolicyBundle), Error> {
    let bytes = std::fs::read(path).map_err(|source| Error::File {
        path: path.to_path_buf(),
        what: "reading the policy bundle",
        source,
    })?;
    let check = BundleCheck {
        task,
        robot_profile: Some(&profile.name),
    };
    let bundle =
        PolicyBundle::from_bytes(&bytes, &check).map_err(|source| Error::BundleRefused {
            path: path.to_path_buf(),
            source,
        })?;
    let name = path.file_name().map_or_else(
        || "bundle.lfdb".into(),
        |n| n.to_string_lossy().into_owned(),
    );
    let file = BundleFile {
        bytes,
        name,
        sha256: bundle.sha256.clone(),
    };
    Ok((file, bundle))
}

/// How to run one episode.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// The log to write (`<out>.partial` while running).
    pub out: PathBuf,
    /// Index of the interface on the bus.
    pub iface: usize,
    /// Episode number within the log.
    pub episode_id: u32,
    /// The goal (odometry frame of the episode).
    pub goal: Goal,
    /// Log writer options.
    pub writer: WriterOptions,
    /// Which program runs the loop, as `lfd.run` and the `lfd` record name
    /// it ([`RUNTIME_NAME`] on the robot).
    pub runtime: String,
    /// The primitive this execution runs (`/episode`), if any.
    pub primitive: Option<String>,
    /// Where the episode's odometry origin lies in the task's world frame,
    /// when the task has one (ball interception: the robot's start pose on
    /// the field, for the field bounds); logged in the `lfd` record as
    /// [`FIELD_ORIGIN_KEY`] so that a replay checks the same bounds.
    pub field_origin: Option<Goal>,
    /// The track of a racetrack episode (its task scores the run against
    /// it); logged in the `lfd` record as [`TRACK_KEY`], the track file's
    /// text, so that a replay judges the same finish line.
    pub track: Option<std::sync::Arc<lfd_track::Track>>,
}

/// The `lfd` metadata key of [`RunConfig::track`] (the track file's text).
pub const TRACK_KEY: &str = "track";

/// The `lfd` metadata key of [`RunConfig::field_origin`] (`x,y,theta`, as a
/// goal is written).
pub const FIELD_ORIGIN_KEY: &str = "field_origin";

/// The runtime's name in the logs it writes on a robot.
pub const RUNTIME_NAME: &str = "lfd-run";

impl RunConfig {
    /// An episode on interface 0 with default writer options and the
    /// Foxglove channels on, run by [`RUNTIME_NAME`].
    pub fn new(out: PathBuf, episode_id: u32, goal: Goal) -> Self {
        Self {
            out,
            iface: 0,
            episode_id,
            goal,
            writer: WriterOptions::with_foxglove(),
            runtime: RUNTIME_NAME.to_owned(),
            primitive: None,
            field_origin: None,
            track: None,
        }
    }
}

/// Why a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunEnd {
    /// The episode ended (the core's reason).
    Episode(EndReason),
    /// The bus failed; the log was still finished (no stop command could be
    /// confirmed sent).
    BusError(String),
}

impl RunEnd {
    /// The reason as written to the `/episode` stop event.
    pub fn reason(&self) -> String {
        match self {
            Self::Episode(r) => r.as_str().into(),
            Self::BusError(e) => format!("bus error: {e}"),
        }
    }

    /// Whether the episode ended by a safety stop (or the bus failed).
    pub fn is_safety_stop(&self) -> bool {
        match self {
            Self::Episode(r) => r.is_safety_stop(),
            Self::BusError(_) => true,
        }
    }
}

/// What a run reports: printed at exit, written by `--summary-out`, and
/// stored as the `run_summary` metadata record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// The finished log.
    pub path: PathBuf,
    /// Why it ended.
    pub end: RunEnd,
    /// The end reason as text.
    pub end_reason: String,
    /// Whether the task's success criterion held at the last state.
    pub success: Option<bool>,
    /// Episode duration (s).
    pub duration_s: f64,
    /// Odometry pose at the end.
    pub final_pose: Pose2,
    /// The goal.
    pub goal: Goal,
    /// Distance from the final pose to the goal position (m).
    pub goal_distance_m: f64,
    /// 0x413 frames sent.
    pub frames_sent: u64,
    /// Of those, with non-zero motion.
    pub moving_frames: u64,
    /// Frames received.
    pub frames_received: u64,
    /// The core's counters.
    pub core: CoreStats,
    /// The cycle assembler's counters.
    pub cycles: CycleStats,
    /// Longest gap between two commands (ms).
    pub max_command_gap_ms: f64,
}

impl RunSummary {
    /// One human-readable line per fact.
    pub fn text(&self) -> String {
        let c = &self.core;
        let mut text = self.counters_text();
        if c.takeovers > 0 || c.deadman_holds > 0 {
            text.push_str(&format!(
                "  {} takeovers ({} steps driven by the teacher), {} dead-man holds\n",
                c.takeovers, c.takeover_steps, c.deadman_holds
            ));
        }
        text
    }

    fn counters_text(&self) -> String {
        let c = &self.core;
        format!(
            "{}: episode ended by {} after {:.1} s, success {}, {:.2} m from the goal\n  \
             {} commands ({} moving, {} driving steps, {} limited, {} held, {} stop), longest gap {:.1} ms\n  \
             {} frames received, {} status cycles ({} dropped), {} stale events, {} deadline overruns, slowest step {:.0} us\n",
            self.path.display(),
            self.end_reason,
            self.duration_s,
            self.success
                .map_or_else(|| "unknown".to_string(), |s| s.to_string()),
            self.goal_distance_m,
            self.frames_sent,
            self.moving_frames,
            c.drive_steps,
            c.limited_steps,
            c.hold_steps,
            c.stop_steps,
            self.max_command_gap_ms,
            self.frames_received,
            self.cycles.cycles,
            c.dropped_cycles,
            c.stale_events,
            c.overruns,
            c.max_compute_ns as f64 / 1e3,
        )
    }
}

/// The `lfd.run` metadata: everything besides the bundle and the `lfd`
/// record that a replay needs, with the predictor's policy summary
/// (`policy`) and selection seed (`selection_seed`) when it has them (a
/// [`lfd_control::PolicyPredictor`] always does).
pub fn run_metadata<P: Predictor>(
    core: &ControlCore<P>,
    runtime: &str,
    iface: &str,
    bundle: &BundleFile,
) -> Result<RunMetadata, Error> {
    let setup = core.setup();
    Ok(RunMetadata {
        runtime: runtime.to_owned(),
        start_time_ns: core.start_time_ns(),
        iface: iface.to_owned(),
        task: setup.task().name().to_owned(),
        task_version: setup.task().version(),
        control_config_json: to_json("control_config", setup.config())?,
        limits_json: to_json("limits", setup.limits())?,
        bundle_name: Some(bundle.name.clone()),
        bundle_sha256: Some(bundle.sha256.clone()),
        policy_json: core
            .predictor()
            .policy_summary()
            .map(|s| to_json("policy summary", &s))
            .transpose()?,
        selection_seed: core.predictor().selection_seed(),
    })
}

/// A value as compact JSON, or an error naming it.
fn to_json<T: Serialize>(what: &'static str, v: &T) -> Result<String, Error> {
    serde_json::to_string(v).map_err(|e| Error::Json {
        what,
        reason: if e.is_data() {
            "non-finite number"
        } else {
            "not representable"
        },
    })
}

/// The `lfd` metadata record of an execution log.
pub fn log_metadata(
    profile: &RobotProfile,
    task: &dyn Task,
    cfg: &RunConfig,
    iface: &str,
    bundle: &BundleFile,
) -> LogMetadata {
    let mut meta = LogMetadata::for_this_build(profile.clone());
    let mut put = |k: &str, v: String| {
        meta.extra.insert(k.to_string(), v);
    };
    put("recorder", cfg.runtime.clone());
    put("kind", "execution".into());
    put("task", task.name().into());
    put("episode_id", cfg.episode_id.to_string());
    put("interfaces", iface.to_string());
    put("goal", format_goal(&cfg.goal));
    if let Some(p) = &cfg.primitive {
        put("primitive", p.clone());
    }
    if let Some(o) = &cfg.field_origin {
        put(FIELD_ORIGIN_KEY, format_goal(o));
    }
    if let Some(t) = &cfg.track {
        put(
            TRACK_KEY,
            t.to_toml("The track this execution drove (lfd-run)."),
        );
    }
    put("bundle", bundle.name.clone());
    put("bundle_sha256", bundle.sha256.clone());
    meta
}

fn episode_event(
    task: &str,
    cfg: &RunConfig,
    event: EpisodeEventKind,
    reason: Option<String>,
) -> EpisodeEvent {
    EpisodeEvent {
        event,
        episode_id: cfg.episode_id,
        kind: EpisodeKind::Execution,
        task: task.to_string(),
        goal: Some(cfg.goal),
        teacher: None,
        primitive: cfg.primitive.clone(),
        reason,
    }
}

/// The name of interface `index` of `bus`.
fn iface_name<B: Bus>(bus: &B, index: usize) -> Result<String, Error> {
    bus.ifaces()
        .get(index)
        .cloned()
        .ok_or(Error::NoSuchIfaceIndex {
            index,
            count: bus.ifaces().len(),
        })
}

/// What the caller of [`run_into`] sees while the loop runs, besides the log.
pub trait RunObserver {
    /// Whether the run must stop now (SIGINT/SIGTERM on the robot). Asked
    /// once per loop iteration.
    fn stop_requested(&mut self) -> bool;
    /// A step went out: its record was logged and its frame sent (or the
    /// send failed; the loop ends then). The simulator keeps its trace here.
    fn on_step(&mut self, out: &StepOutput) {
        let _ = out;
    }
}

/// A stop closure as an observer that keeps nothing.
struct StopOnly<'a>(&'a dyn Fn() -> bool);

impl RunObserver for StopOnly<'_> {
    fn stop_requested(&mut self) -> bool {
        (self.0)()
    }
}

/// Runs one episode on `bus`: creates the log, runs [`run_into`], finishes
/// the log. `setup` and `bundle` were checked before the bus was opened.
pub fn run<B: Bus, P: Predictor>(
    bus: &mut B,
    setup: ControlSetup,
    predictor: P,
    bundle: &BundleFile,
    cfg: &RunConfig,
    stop: &dyn Fn() -> bool,
) -> Result<RunSummary, Error> {
    let iface = iface_name(bus, cfg.iface)?;
    let meta = log_metadata(setup.profile(), setup.task(), cfg, &iface, bundle);
    let mut log = LogWriter::create(&cfg.out, &meta, cfg.writer)?;
    let mut summary = run_into(
        bus,
        &mut log,
        setup,
        predictor,
        bundle,
        cfg,
        &mut StopOnly(stop),
    )?;
    summary.path = log.finish()?;
    Ok(summary)
}

/// Counters of what went out.
#[derive(Debug, Default)]
struct Sent {
    frames: u64,
    moving: u64,
    last_ns: Option<u64>,
    max_gap_ns: u64,
}

/// Writes a step's record, sends its frame, logs it, writes its events.
fn emit_step<B: Bus, W: Write + Seek>(
    bus: &mut B,
    log: &mut LogWriter<W>,
    iface: usize,
    log_iface: u8,
    out: &StepOutput,
    sent: &mut Sent,
) -> Result<Result<(), String>, Error> {
    log.write_json(
        POLICY_STEP_TOPIC,
        POLICY_STEP_SCHEMA_NAME,
        POLICY_STEP_SCHEMA_JSON,
        out.time_ns,
        &out.record,
    )?;
    let mut sent_ok = Ok(());
    if out.send_motion {
        sent_ok = match bus.send(iface, &out.frame) {
            Ok(()) => {
                let t = bus.now_ns();
                log.write_can(Direction::Tx, log_iface, t, &out.frame)?;
                if let Some(last) = sent.last_ns {
                    sent.max_gap_ns = sent.max_gap_ns.max(out.time_ns.saturating_sub(last));
                }
                sent.last_ns = Some(out.time_ns);
                sent.frames += 1;
                sent.moving += u64::from(out.frame.data[..4] != [0; 4]);
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        };
    } else {
        // A teacher drives: the takeover is no gap in the runtime's
        // commands.
        sent.last_ns = None;
    }
    if let (Ok(()), Some(notice)) = (&sent_ok, &out.notice) {
        sent_ok = match bus.send(iface, notice) {
            Ok(()) => {
                let t = bus.now_ns();
                log.write_can(Direction::Tx, log_iface, t, notice)?;
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        };
    }
    write_events(log, out.time_ns, &out.events)?;
    Ok(sent_ok)
}

/// Logs a received frame, feeds it to the core, logs the cycle it closed
/// (when its odometry pose is finite: a broken profile's infinite pose has
/// no JSON form; the raw frames stay on `/can/rx`), the teacher's command
/// during a takeover on `/teleop/command`, and the events. Returns whether
/// the core wants a command now.
fn on_frame<W: Write + Seek, P: Predictor>(
    log: &mut LogWriter<W>,
    core: &mut ControlCore<P>,
    status: &mut StatusRecord,
    log_iface: u8,
    teacher_source: &str,
    rx: &BusFrame,
) -> Result<bool, Error> {
    log.write_can(Direction::Rx, log_iface, rx.time_ns, &rx.frame)?;
    let fo = core.on_frame(rx.time_ns, &rx.frame);
    if let Some(c) = fo.teacher_command {
        let m = c.motion(core.setup().profile());
        log.write_teleop(
            rx.time_ns,
            &TeleopCommand {
                velocity_mps: m.velocity_mps,
                turn_radps: m.turn_radps,
                velocity_counts: c.velocity_counts,
                turn_counts: c.turn_counts,
                source: teacher_source.to_owned(),
            },
        )?;
    }
    if let Some(c) = fo.cycle
        && pose_is_finite(&c.odom_pose)
    {
        status.cycle = c.cycle;
        status.odom_pose = c.odom_pose;
        log.write_status(c.cycle.end_time_ns, status)?;
    }
    write_events(log, rx.time_ns, &fo.events)?;
    Ok(fo.urgent)
}

/// Takes every pending error frame of the bus: those of interface `iface`
/// are logged on `/can/error`, and one that holds the robot is fed to the
/// core (its events logged at the frame's time). Returns whether the core
/// wants a command now.
fn take_errors<B: Bus, W: Write + Seek, P: Predictor>(
    bus: &mut B,
    log: &mut LogWriter<W>,
    core: &mut ControlCore<P>,
    iface: usize,
    log_iface: u8,
) -> Result<bool, Error> {
    let mut urgent = false;
    while let Some(e) = bus.take_error_frame() {
        if e.iface != iface {
            continue;
        }
        log.write_json(
            CAN_ERROR_TOPIC,
            CAN_ERROR_SCHEMA_NAME,
            CAN_ERROR_SCHEMA_JSON,
            e.time_ns,
            &CanErrorRecord::new(log_iface, &e),
        )?;
        if e.holds_robot() {
            let out = core.on_bus_error();
            write_events(log, e.time_ns, &out.events)?;
            urgent |= out.urgent;
        }
    }
    Ok(urgent)
}

/// Whether a pose can be logged as JSON numbers.
pub fn pose_is_finite(p: &Pose2) -> bool {
    p.x_m.is_finite() && p.y_m.is_finite() && p.theta_rad.is_finite()
}

fn write_events<W: Write + Seek>(
    log: &mut LogWriter<W>,
    time_ns: u64,
    events: &[CoreEvent],
) -> Result<(), Error> {
    for ev in events {
        log.write_json(
            RUN_EVENT_TOPIC,
            RUN_EVENT_SCHEMA_NAME,
            RUN_EVENT_SCHEMA_JSON,
            time_ns,
            ev,
        )?;
    }
    Ok(())
}

/// The loop of [`run`] on an open writer (any sink): attaches the bundle,
/// writes `lfd.run`, the episode start, the run, the episode stop and the
/// `run_summary` record, but does not finish the log.
pub fn run_into<B: Bus, W: Write + Seek, P: Predictor>(
    bus: &mut B,
    log: &mut LogWriter<W>,
    setup: ControlSetup,
    predictor: P,
    bundle: &BundleFile,
    cfg: &RunConfig,
    observer: &mut dyn RunObserver,
) -> Result<RunSummary, Error> {
    let iface_name = iface_name(bus, cfg.iface)?;
    let log_iface = log.add_interface(&iface_name);
    let task_name = setup.task().name().to_string();
    let start_ns = bus.now_ns();
    let mut core = setup.start(predictor, start_ns);
    log.attach(&bundle.name, BUNDLE_MEDIA_TYPE, start_ns, &bundle.bytes)?;
    log.write_metadata(
        RUN_METADATA_NAME,
        run_metadata(&core, &cfg.runtime, &iface_name, bundle)?.to_map(),
    )?;
    log.write_episode(
        start_ns,
        &episode_event(&task_name, cfg, EpisodeEventKind::Start, None),
    )?;

    let period_ns = core.setup().config().control_period_ns;
    let mut next_tick_ns = start_ns + period_ns;
    let mut urgent = false;
    let mut last_compute_ns = 0u64;
    let mut sent = Sent::default();
    let mut frames_received = 0u64;
    let mut status = StatusRecord {
        iface: log_iface,
        cycle: lfd_rmp::StatusCycle::default(),
        odom_pose: Pose2::default(),
    };
    let mut bus_error: Option<String> = None;
    // What the recorder calls a 0x413 it heard on this interface.
    let teacher = format!("bus:0x413:{iface_name}");
    let end = loop {
        if observer.stop_requested() {
            let out = core.request_stop(bus.now_ns());
            let sent_ok = emit_step(bus, log, cfg.iface, log_iface, &out, &mut sent)?;
            observer.on_step(&out);
            if let Err(e) = sent_ok {
                break RunEnd::BusError(e);
            }
            break RunEnd::Episode(EndReason::StopRequest);
        }
        let now_ns = bus.now_ns();
        let mut due_ns = next_tick_ns;
        if urgent {
            due_ns = due_ns.min(sent.last_ns.map_or(now_ns, |t| t + MIN_COMMAND_GAP_NS));
        }
        if now_ns >= due_ns {
            // Read what is already queued first, so the step sees the
            // freshest state (a fault that has arrived stops this step).
            let mut drained = 0;
            while drained < MAX_DRAIN_FRAMES {
                match bus.recv(0) {
                    Ok(Some(rx)) => {
                        drained += 1;
                        if rx.iface == cfg.iface {
                            frames_received += 1;
                            on_frame(log, &mut core, &mut status, log_iface, &teacher, &rx)?;
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        bus_error = Some(e.to_string());
                        break;
                    }
                }
            }
            take_errors(bus, log, &mut core, cfg.iface, log_iface)?;
            if let Some(e) = bus_error.take() {
                break RunEnd::BusError(e);
            }
            urgent = false;
            let now_ns = bus.now_ns();
            let out = core.tick(now_ns, last_compute_ns);
            last_compute_ns = bus.now_ns().saturating_sub(now_ns);
            let sent_ok = emit_step(bus, log, cfg.iface, log_iface, &out, &mut sent)?;
            observer.on_step(&out);
            if let Err(e) = sent_ok {
                break RunEnd::BusError(e);
            }
            if now_ns >= next_tick_ns {
                next_tick_ns += period_ns;
                if next_tick_ns <= now_ns {
                    // Fell behind: resume the schedule from now, no burst.
                    next_tick_ns = now_ns + period_ns;
                }
            }
            next_tick_ns = next_tick_ns.max(now_ns + MIN_COMMAND_GAP_NS);
            if let Some(reason) = out.ended {
                break RunEnd::Episode(reason);
            }
            continue;
        }
        log.tick(now_ns)?;
        match bus.recv(due_ns - now_ns) {
            Ok(Some(rx)) if rx.iface == cfg.iface => {
                frames_received += 1;
                urgent |= on_frame(log, &mut core, &mut status, log_iface, &teacher, &rx)?;
            }
            Ok(_) => {}
            Err(e) => break RunEnd::BusError(e.to_string()),
        }
        urgent |= take_errors(bus, log, &mut core, cfg.iface, log_iface)?;
    };

    let now_ns = bus.now_ns();
    log.write_episode(
        now_ns,
        &episode_event(&task_name, cfg, EpisodeEventKind::Stop, Some(end.reason())),
    )?;
    let pose = core.pose();
    let summary = RunSummary {
        path: PathBuf::new(),
        end_reason: end.reason(),
        end,
        success: core.is_success_now(),
        duration_s: now_ns.saturating_sub(start_ns) as f64 / 1e9,
        final_pose: pose,
        goal: cfg.goal,
        goal_distance_m: (cfg.goal.x_m - pose.x_m).hypot(cfg.goal.y_m - pose.y_m),
        frames_sent: sent.frames,
        moving_frames: sent.moving,
        frames_received,
        core: core.stats(),
        cycles: core.cycle_stats(),
        max_command_gap_ms: sent.max_gap_ns as f64 / 1e6,
    };
    log.write_metadata(RUN_SUMMARY_METADATA_NAME, summary_metadata(&summary))?;
    Ok(summary)
}

/// The final counters as the `run_summary` record.
pub fn summary_metadata(s: &RunSummary) -> BTreeMap<String, String> {
    let c = &s.core;
    RunSummaryRecord {
        end: s.end_reason.clone(),
        success: s.success,
        duration_s: s.duration_s,
        goal_distance_m: s.goal_distance_m,
        frames_sent: s.frames_sent,
        moving_frames: s.moving_frames,
        frames_received: s.frames_received,
        counters: vec![
            ("steps", c.steps),
            ("drive_steps", c.drive_steps),
            ("limited_steps", c.limited_steps),
            ("hold_steps", c.hold_steps),
            ("stop_steps", c.stop_steps),
            ("cycles", c.cycles),
            ("fresh_cycles", c.fresh_cycles),
            ("dropped_cycles", c.dropped_cycles),
            ("stale_events", c.stale_events),
            ("overruns", c.overruns),
            ("max_compute_ns", c.max_compute_ns),
            ("fault_frames", c.fault_frames),
        ]
        .into_iter()
        .chain(
            // Only runs that had them: older summaries keep their bytes.
            [
                ("deadman_holds", c.deadman_holds),
                ("takeovers", c.takeovers),
                ("takeover_steps", c.takeover_steps),
            ]
            .into_iter()
            .filter(|(_, n)| *n > 0),
        )
        .collect(),
    }
    .to_map()
}
