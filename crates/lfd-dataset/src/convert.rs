//! The conversion: logs in, one steps file and a report out.

use std::cell::RefCell;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Arc;

use lfd_log::{Direction, LogError, LogMetadata, LogReader, LogRecord};
use lfd_rmp::{CycleAssembler, CycleEvent, CycleStats, Pose2, RobotProfile, StatusCycle, id};
use lfd_task::{RobotState, Task, TaskContext, task_by_name};
use sha2::{Digest, Sha256};

use crate::manifest::{Dim, InputLog, Manifest, Resampling, Software, TaskInfo};
use crate::parquet_io::StepsWriter;
use crate::report::{
    BadMessage, ConversionReport, EpisodeReport, InputReport, SkippedEpisode, Truncation,
};
use crate::resample::{
    DEFAULT_MAX_GAP_CYCLES, DEFAULT_RATE_HZ, EpisodeEnd, EpisodeInfo, EpisodeKind, PolicyStep,
    ResampleConfig, Resampler, STATUS_PERIOD_NS, StatusSample, Step, StepSink,
};
use crate::{Error, SCHEMA_VERSION, TABLE_KIND};
use lfd_rmp::GuardedOdometry;

/// The runtime's step records (the execution-log contract's topic).
pub use lfd_log::execution::POLICY_STEP_TOPIC;

/// The `lfd` metadata key under which a racetrack log carries its track
/// (the track file's TOML text; the runtime's `lfd_runtime::TRACK_KEY`).
pub const TRACK_METADATA_KEY: &str = "track";

/// How to treat inputs that do not agree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Reconcile {
    /// Allow logs recorded with different robot profiles: each is decoded
    /// with its own, and the manifest lists each (its `robot_profile` is
    /// then null).
    pub profiles: bool,
    /// Leave out episodes of other tasks (listed in the report).
    pub skip_other_tasks: bool,
    /// Convert episodes of other tasks with the requested task's
    /// observation function (their goal is kept).
    pub relabel_tasks: bool,
}

impl Reconcile {
    fn names(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.profiles {
            v.push("profiles".to_string());
        }
        if self.skip_other_tasks {
            v.push("skip-other-tasks".to_string());
        }
        if self.relabel_tasks {
            v.push("relabel-tasks".to_string());
        }
        v
    }
}

/// What to convert and how.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertOptions {
    /// The logs, in `log_index` order.
    pub logs: Vec<PathBuf>,
    /// Task whose observation function computes `z`.
    pub task: String,
    /// The dataset to write.
    pub out: PathBuf,
    /// Steps per second.
    pub rate_hz: f64,
    /// Gap rule parameter.
    pub max_gap_cycles: u32,
    /// Convert the readable part of truncated or corrupt logs instead of
    /// failing (the report says what was lost).
    pub allow_truncated: bool,
    /// How to treat disagreeing inputs.
    pub reconcile: Reconcile,
}

impl ConvertOptions {
    /// Defaults: 30 Hz, gaps over 10 cycles, strict.
    pub fn new(logs: Vec<PathBuf>, task: &str, out: &Path) -> Self {
        Self {
            logs,
            task: task.to_string(),
            out: out.to_path_buf(),
            rate_hz: DEFAULT_RATE_HZ,
            max_gap_cycles: DEFAULT_MAX_GAP_CYCLES,
            allow_truncated: false,
            reconcile: Reconcile::default(),
        }
    }
}

/// What a [`HashingReader`] has seen so far.
#[derive(Default)]
struct HashState {
    hasher: Sha256,
    bytes: u64,
}

/// A file reader that hashes every byte it hands to the log reader, so the
/// conversion pass itself yields the input's SHA-256 (no second read of the
/// file). The state is shared because the log reader owns its source.
struct HashingReader {
    file: File,
    state: Rc<RefCell<HashState>>,
}

impl Read for HashingReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.file.read(buf)?;
        let mut st = self.state.borrow_mut();
        st.hasher.update(&buf[..n]);
        st.bytes += n as u64;
        Ok(n)
    }
}

/// Hashes what the log reader left unread (after a truncation, or past the
/// footer) and returns the digest and the file size.
fn finish_hash(state: &Rc<RefCell<HashState>>, path: &Path) -> Result<(String, u64), Error> {
    let bytes_seen = state.borrow().bytes;
    let mut file = lfd_fs::open_regular(path)?;
    std::io::Seek::seek(&mut file, std::io::SeekFrom::Start(bytes_seen))
        .map_err(|e| Error::io(path, "seek", e))?;
    let mut rest = HashingReader {
        file,
        state: state.clone(),
    };
    let mut buf = vec![0u8; 1 << 16];
    loop {
        match rest.read(&mut buf) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(Error::io(path, "read", e)),
        }
    }
    let st = std::mem::take(&mut *state.borrow_mut());
    Ok((format!("{:x}", st.hasher.finalize()), st.bytes))
}

/// SHA-256 of a file, lowercase hex, and its size.
pub fn sha256_file(path: &Path) -> Result<(String, u64), Error> {
    let mut file = lfd_fs::open_regular(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut total = 0u64;
    loop {
        let n = match file.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(Error::io(path, "read", e)),
        };
        hasher.update(&buf[..n]);
        total += n as u64;
    }
    Ok((format!("{:x}", hasher.finalize()), total))
}

/// Reads a log's `lfd` metadata record (the first record a writer puts in).
fn read_metadata(path: &Path) -> Result<LogMetadata, Error> {
    let reader = LogReader::from_reader(std::io::BufReader::new(lfd_fs::open_regular(path)?), path);
    for rec in reader {
        match rec {
            Ok(LogRecord::Metadata { name, map }) if name == lfd_log::LFD_METADATA_NAME => {
                return LogMetadata::from_map(&map, path).map_err(|source| Error::Log {
                    path: path.to_path_buf(),
                    source,
                });
            }
            Ok(LogRecord::Can { .. }) => break,
            Ok(_) | Err(LogError::BadMessage { .. }) => {}
            Err(source) => {
                return Err(Error::Log {
                    path: path.to_path_buf(),
                    source,
                });
            }
        }
    }
    Err(Error::NoProfile {
        path: path.to_path_buf(),
    })
}

/// The log's reference path (`sim.trajectory`), checked, verbatim.
fn trajectory_of(meta: &LogMetadata, path: &Path) -> Result<Option<String>, Error> {
    let Some(text) = meta.extra.get("sim.trajectory") else {
        return Ok(None);
    };
    lfd_task::Trajectory::from_waypoints_text(text).map_err(|e| Error::TrajectoryMetadata {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(Some(text.clone()))
}

/// The log's track ([`TRACK_METADATA_KEY`]): its text, verbatim, and the
/// track it parses to (a track that does not parse is an error naming the
/// log, the line or point and the reason).
fn track_of(
    meta: &LogMetadata,
    path: &Path,
) -> Result<Option<(String, Arc<lfd_track::Track>)>, Error> {
    let Some(text) = meta.extra.get(TRACK_METADATA_KEY) else {
        return Ok(None);
    };
    let track =
        lfd_track::Track::parse(TRACK_METADATA_KEY, text).map_err(|e| Error::TrackMetadata {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    Ok(Some((text.clone(), Arc::new(track))))
}

/// What a fleet conversion needs to know of a log before converting it: its
/// metadata, and the task and log time of its first `/episode` start (None
/// when the readable part has none). A read error after the metadata ends
/// the scan quietly: the conversion itself reports it.
pub(crate) fn log_facts(path: &Path) -> Result<(LogMetadata, Option<(String, u64)>), Error> {
    let meta = read_metadata(path)?;
    let reader = LogReader::from_reader(std::io::BufReader::new(lfd_fs::open_regular(path)?), path);
    for rec in reader {
        match rec {
            Ok(LogRecord::Episode { time_ns, ev })
                if ev.event == lfd_log::EpisodeEventKind::Start =>
            {
                return Ok((meta, Some((ev.task, time_ns))));
            }
            Ok(_) | Err(LogError::BadMessage { .. }) => {}
            Err(_) => break,
        }
    }
    Ok((meta, None))
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Computes `z` and appends rows.
struct RowSink<'a> {
    writer: &'a mut StepsWriter,
    task: &'a dyn Task,
    log_index: i32,
    path: &'a Path,
    context: Option<(u32, TaskContext)>,
    /// The log's track (racetracks): every episode's context carries it.
    track: Option<Arc<lfd_track::Track>>,
    /// The episode's previous row: its state (for a task that observes
    /// changes since the last step) and its command (for a task whose
    /// action is a change of command).
    previous: Option<(u32, RobotState, Option<[f64; 2]>)>,
}

impl StepSink for RowSink<'_> {
    fn step(&mut self, episode: &EpisodeInfo, step: &Step) -> Result<(), Error> {
        let ctx = match &self.context {
            Some((id, ctx)) if *id == episode.episode_id => ctx,
            _ => {
                let mut ctx = match episode.goal {
                    Some([x, y, th]) => TaskContext::goal_pose(x, y, th),
                    None => TaskContext::none(),
                };
                ctx.track = self.track.clone();
                &self.context.insert((episode.episode_id, ctx)).1
            }
        };
        let s = &step.status;
        let mut state = RobotState::from_pose(s.x_m, s.y_m, s.theta_rad, s.v_mps, s.omega_radps);
        if let Some(ball) = s.ball_robot_m {
            state.see_ball_from_robot(ball);
        }
        if let Some(r) = s.ranges {
            state.see_ranges(r.ranges_m, r.centre_sees_right_border);
        }
        if let Some(c) = s.border_cubic {
            state.see_border_cubic(c);
        }
        let (previous_state, previous_command) = match self.previous.take() {
            Some((id, st, c)) if id == episode.episode_id => (Some(st), c),
            _ => (None, None),
        };
        state.previous = previous_state.map(Box::new);
        let z = self
            .task
            .observation(&state, ctx)
            .map_err(|source| Error::Observation {
                path: self.path.to_path_buf(),
                episode_id: episode.episode_id,
                source,
            })?;
        // A task whose action is a change of command (ball interception)
        // gets the change from the episode's previous command (zero at its
        // first step, the robot starting at rest).
        let command = step.action.map(|(a, _, _)| a);
        let row = match step.action.and_then(|(a, source, at)| {
            let previous = previous_command.unwrap_or([0.0, 0.0]);
            self.task
                .action_from_commands(a, previous)
                .map(|change| (change, source, at))
        }) {
            Some(action) => Step {
                action: Some(action),
                ..step.clone()
            },
            None => step.clone(),
        };
        state.previous = None;
        self.previous = Some((episode.episode_id, state, command.or(previous_command)));
        self.writer.push(self.log_index, episode, &row, &z)
    }
}

/// The state of reading one log.
struct LogPass<'a> {
    path: &'a Path,
    opts: &'a ConvertOptions,
    task_name: &'a str,
    profile: RobotProfile,
    asm: CycleAssembler,
    odo: GuardedOdometry,
    v_mps: f64,
    omega_radps: f64,
    resampler: Resampler,
    report: InputReport,
    /// Counters at the open episode's start: frames, cycle stats.
    episode_base: Option<(u64, CycleStats)>,
    /// An episode being skipped (other task): its id.
    skipping: Option<u32>,
    last_time_ns: Option<u64>,
    /// What the log's `lfd.run` metadata says of the policy that ran.
    run: RunPolicy,
    /// Time of the first `/policy/step` of the takeover in progress, if a
    /// teacher has taken over.
    takeover_since_ns: Option<u64>,
    /// The ball sensor's latest reading on `/can/rx` (`Some(None)` once it
    /// said it does not see the ball); the next status cycle takes it.
    ball: Option<Option<[f64; 2]>>,
    /// The range-finders' latest reading on `/can/rx`, the same way.
    ranges: Option<lfd_rmp::sensor::RangeReading>,
    /// The camera's latest border cubic on `/can/rx`, the same way.
    border_cubic: Option<[f64; 4]>,
}

/// The `lfd.run` keys the manifest carries per input log.
#[derive(Debug, Default)]
struct RunPolicy {
    /// `policy`: the running bundle's policy summary, JSON.
    policy: Option<serde_json::Value>,
    /// `selection_seed`.
    selection_seed: Option<u64>,
}

impl RunPolicy {
    /// Reads the two keys of an `lfd.run` record; a value that does not
    /// parse is an error naming the log and the key (a log whose policy
    /// cannot be told would route its feedback wrongly).
    fn from_map(
        map: &std::collections::BTreeMap<String, String>,
        path: &Path,
    ) -> Result<Self, Error> {
        let bad = |key: &'static str, reason: String| Error::RunMetadata {
            path: path.to_path_buf(),
            key,
            reason,
        };
        let policy = match map.get("policy") {
            None => None,
            Some(text) => match serde_json::from_str::<serde_json::Value>(text) {
                Ok(v) if v.is_object() => Some(v),
                Ok(_) => return Err(bad("policy", "not a JSON object".into())),
                Err(e) => return Err(bad("policy", format!("not JSON: {e}"))),
            },
        };
        let selection_seed = match map.get("selection_seed") {
            None => None,
            Some(text) => Some(
                text.trim()
                    .parse::<u64>()
                    .map_err(|e| bad("selection_seed", format!("`{text}`: {e}")))?,
            ),
        };
        Ok(Self {
            policy,
            selection_seed,
        })
    }
}

impl LogPass<'_> {
    fn on_cycle(
        &mut self,
        cycle: &StatusCycle,
        close_ns: u64,
        sink: &mut RowSink<'_>,
    ) -> Result<(), Error> {
        self.odo.update(cycle, &self.profile);
        if let Some(w) = cycle.wheel_speeds {
            self.v_mps = 0.5 * (w.left_wheel_mps + w.right_wheel_mps);
            self.omega_radps = w.yaw_rate_radps;
        }
        if cycle.displacement.is_some() && cycle.wheel_speeds.is_some() {
            self.report.cycles_refreshing_state += 1;
            let p: Pose2 = self.odo.pose();
            let sample = StatusSample {
                time_ns: close_ns,
                x_m: p.x_m,
                y_m: p.y_m,
                theta_rad: p.theta_rad,
                v_mps: self.v_mps,
                omega_radps: self.omega_radps,
                ball_robot_m: self.ball.flatten(),
                ranges: self.ranges,
                border_cubic: self.border_cubic,
            };
            self.resampler.status(sample, sink)?;
        }
        Ok(())
    }

    fn end_episode(
        &mut self,
        time_ns: u64,
        why: EpisodeEnd,
        sink: &mut RowSink<'_>,
    ) -> Result<(), Error> {
        if !self.resampler.in_episode() {
            return Ok(());
        }
        self.resampler.end(time_ns, why, sink)?;
        let (frames0, stats0) = self.episode_base.take().unwrap_or_default();
        let stats = self.asm.stats();
        for counts in self.resampler.take_finished() {
            self.report.episodes.push(EpisodeReport {
                counts,
                can_frames: self.report.can_rx_frames - frames0,
                cycles_dropped: stats.dropped_cycles - stats0.dropped_cycles,
                incomplete_cycles: stats.incomplete_cycles - stats0.incomplete_cycles,
            });
        }
        Ok(())
    }

    fn on_record(&mut self, rec: LogRecord, sink: &mut RowSink<'_>) -> Result<(), Error> {
        match rec {
            LogRecord::Can {
                dir: Direction::Rx,
                iface,
                time_ns,
                frame,
            } => {
                self.report.can_rx_frames += 1;
                self.last_time_ns = Some(time_ns);
                if let Some(reading) = lfd_rmp::sensor::decode_ball(&frame) {
                    self.ball = Some(match reading {
                        lfd_rmp::sensor::BallReading::Seen(p) => Some(p),
                        lfd_rmp::sensor::BallReading::NotSeen => None,
                    });
                    return Ok(());
                }
                if let Some(reading) = lfd_rmp::sensor::decode_ranges(&frame) {
                    self.ranges = Some(reading);
                    return Ok(());
                }
                if let Some(cubic) = lfd_rmp::sensor::decode_border_cubic(&frame) {
                    self.border_cubic = Some(cubic);
                    return Ok(());
                }
                self.odo.observe_frame(&frame, &self.profile);
                let is_status = (id::CYCLE_START..=id::COMMAND_ECHO).contains(&frame.id)
                    || frame.id == id::CU_STATUS;
                match self.report.status_interface {
                    Some(i) if i != iface => {
                        self.report.other_interface_status_frames += u64::from(is_status);
                        return Ok(());
                    }
                    None if is_status => self.report.status_interface = Some(iface),
                    _ => {}
                }
                match self.asm.push_frame(time_ns, &frame, &self.profile) {
                    CycleEvent::Pending => {}
                    CycleEvent::Cycle(c) | CycleEvent::CycleAndOpened(c) => {
                        self.on_cycle(&c, time_ns, sink)?
                    }
                }
            }
            LogRecord::Can { time_ns, .. } => {
                self.report.can_tx_frames += 1;
                self.last_time_ns = Some(time_ns);
            }
            LogRecord::Status { time_ns, .. } => {
                self.report.status_records += 1;
                self.last_time_ns = Some(time_ns);
            }
            LogRecord::Teleop { time_ns, cmd } => {
                self.report.teleop_commands += 1;
                self.last_time_ns = Some(time_ns);
                self.resampler
                    .teleop(time_ns, [cmd.velocity_mps, cmd.turn_radps]);
            }
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } if channel == POLICY_STEP_TOPIC => {
                self.report.policy_steps += 1;
                self.last_time_ns = Some(time_ns);
                let mut step = policy_step(time_ns, &value);
                // A takeover's steps are the teacher's, from its first step.
                self.takeover_since_ns = step
                    .takeover_since_ns
                    .map(|t| self.takeover_since_ns.unwrap_or(t));
                step.takeover_since_ns = self.takeover_since_ns;
                self.resampler.policy(step);
            }
            LogRecord::Episode { time_ns, ev } => {
                self.last_time_ns = Some(time_ns);
                self.on_episode(time_ns, ev, sink)?;
            }
            LogRecord::Json { time_ns, .. } => {
                self.report.other_records += 1;
                self.last_time_ns = Some(time_ns);
            }
            LogRecord::Metadata { name, map } if name == lfd_log::execution::RUN_METADATA_NAME => {
                self.report.other_records += 1;
                self.run = RunPolicy::from_map(&map, self.path)?;
            }
            LogRecord::Metadata { .. } | LogRecord::Attachment { .. } => {
                self.report.other_records += 1
            }
        }
        Ok(())
    }

    fn on_episode(
        &mut self,
        time_ns: u64,
        ev: lfd_log::EpisodeEvent,
        sink: &mut RowSink<'_>,
    ) -> Result<(), Error> {
        match ev.event {
            lfd_log::EpisodeEventKind::Start => {
                self.end_episode(time_ns, EpisodeEnd::NextStart, sink)?;
                self.skipping = None;
                if ev.task != self.task_name {
                    let r = self.opts.reconcile;
                    if r.skip_other_tasks {
                        self.skipping = Some(ev.episode_id);
                        self.report.skipped_episodes.push(SkippedEpisode {
                            episode_id: ev.episode_id,
                            task: ev.task.clone(),
                            reason: format!(
                                "task `{}` is not `{}` (--reconcile skip-other-tasks)",
                                ev.task, self.task_name
                            ),
                        });
                        return Ok(());
                    }
                    if !r.relabel_tasks {
                        return Err(Error::OtherTask {
                            path: self.path.to_path_buf(),
                            episode_id: ev.episode_id,
                            found: ev.task,
                            expected: self.task_name.to_string(),
                        });
                    }
                }
                let info = EpisodeInfo {
                    episode_id: ev.episode_id,
                    kind: match ev.kind {
                        lfd_log::EpisodeKind::Demonstration => EpisodeKind::Demonstration,
                        lfd_log::EpisodeKind::Execution => EpisodeKind::Execution,
                    },
                    task: ev.task,
                    goal: ev.goal.map(|g| [g.x_m, g.y_m, g.theta_rad]),
                    teacher: ev.teacher,
                    primitive: ev.primitive,
                    start_ns: time_ns,
                };
                self.episode_base = Some((self.report.can_rx_frames, self.asm.stats()));
                self.resampler.start(info, sink)?;
            }
            lfd_log::EpisodeEventKind::Stop => {
                if self.skipping.take().is_some() {
                    return Ok(());
                }
                // A stop for another episode than the open one still ends it.
                self.end_episode(time_ns, EpisodeEnd::Stop, sink)?;
            }
        }
        Ok(())
    }

    fn finish(&mut self, why: EpisodeEnd, sink: &mut RowSink<'_>) -> Result<(), Error> {
        let last = self.last_time_ns.unwrap_or(0);
        if let Some(c) = self.asm.finish() {
            self.on_cycle(&c, last, sink)?;
        }
        self.report.cycles = self.asm.stats();
        self.end_episode(last, why, sink)
    }
}

/// The fields of a `/policy/step` record the dataset keeps. Missing or
/// ill-typed fields become nulls: the runtime's schema owns the record.
pub fn policy_step(time_ns: u64, v: &serde_json::Value) -> PolicyStep {
    let num = |k: &str| {
        v.get(k)
            .and_then(serde_json::Value::as_f64)
            .filter(|x| x.is_finite())
    };
    let text = |k: &str| {
        v.get(k)
            .and_then(serde_json::Value::as_str)
            .map(str::to_string)
    };
    let a = v.get("a").and_then(|a| a.as_array()).and_then(|a| {
        let x = a.first()?.as_f64()?;
        let y = a.get(1)?.as_f64()?;
        (x.is_finite() && y.is_finite()).then_some([x, y])
    });
    let id = v.get("predicting_point_id");
    PolicyStep {
        time_ns,
        a,
        support_distance: num("support_distance"),
        predicting_point_id: id
            .and_then(serde_json::Value::as_u64)
            .and_then(|id| i64::try_from(id).ok())
            .or_else(|| id.and_then(serde_json::Value::as_i64)),
        predicting_sq_distance: num("predicting_sq_distance"),
        critique_scale: num("predicting_critique_scale").or_else(|| num("critique_scale")),
        sub_policy: text("sub_policy"),
        selection_probability: num("selection_probability"),
        selection_draw: num("selection_draw"),
        support_class: text("support_class"),
        // `mode` = `takeover`: a teacher drove this step (the converter
        // widens this to the takeover's first step).
        takeover_since_ns: (text("mode").as_deref() == Some("takeover")).then_some(time_ns),
    }
}

/// Converts the logs into one steps file. On error nothing is written (an
/// existing file at `out` is left as it was).
pub fn convert(opts: &ConvertOptions) -> Result<ConversionReport, Error> {
    if opts.logs.is_empty() {
        return Err(Error::NoInput);
    }
    let task = task_by_name(&opts.task).map_err(Error::Task)?;
    // The logs record commands: the task's commanded speeds must be the
    // RMP's (its actions may be changes of them).
    let action = task.command_spec();
    if action.dims.len() != 2
        || action.index_of("v") != Some(0)
        || action.index_of("omega") != Some(1)
    {
        return Err(Error::ActionSpace {
            task: opts.task.clone(),
            found: action
                .dims
                .iter()
                .map(|d| d.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        });
    }

    // Never replace an input with the dataset (through a link or `..`
    // too), and refuse inputs that are not regular files (a FIFO would hang
    // the reader) before anything is read or written.
    let inputs: Vec<&Path> = opts.logs.iter().map(PathBuf::as_path).collect();
    lfd_fs::check_output(&opts.out, &inputs)?;
    for path in &opts.logs {
        lfd_fs::require_regular(path)?;
    }

    // Check every input's metadata before writing anything.
    let mut metas: Vec<LogMetadata> = Vec::with_capacity(opts.logs.len());
    let mut tracks = Vec::with_capacity(opts.logs.len());
    for path in &opts.logs {
        let meta = read_metadata(path)?;
        tracks.push(track_of(&meta, path)?);
        if let Some(first) = metas.first()
            && first.profile != meta.profile
            && !opts.reconcile.profiles
        {
            let same_name = first.profile.name == meta.profile.name;
            return Err(Error::MixedProfiles {
                path: path.clone(),
                found: if same_name {
                    format!("{} (same name, other values)", meta.profile.name)
                } else {
                    meta.profile.name.clone()
                },
                first_path: opts.logs[0].clone(),
                expected: first.profile.name.clone(),
            });
        }
        metas.push(meta);
    }

    let mut writer = StepsWriter::create(&opts.out, task.obs_dim(), 2)?;
    let mut report = ConversionReport {
        output: opts.out.display().to_string(),
        task: task.name().to_string(),
        task_version: task.version(),
        rows: 0,
        row_groups: 0,
        complete: true,
        totals: Default::default(),
        inputs: Vec::new(),
    };
    let mut inputs = Vec::with_capacity(opts.logs.len());
    for (i, path) in opts.logs.iter().enumerate() {
        let log_index = i32::try_from(i).unwrap_or(i32::MAX);
        let meta = &metas[i];
        let cfg = ResampleConfig {
            rate_hz: opts.rate_hz,
            max_gap_cycles: opts.max_gap_cycles,
            action_timeout_ns: (meta.profile.command_timeout_s * 1e9).round() as u64,
        };
        cfg.validate()?;
        let track = tracks[i].as_ref().map(|(_, t)| Arc::clone(t));
        let (input, run) = convert_one(
            path,
            log_index,
            meta,
            cfg,
            opts,
            task.as_ref(),
            track,
            &mut writer,
        )?;
        let (sha, bytes) = (input.sha256.clone(), input.bytes);
        // The same file twice would duplicate its episodes: refuse (the
        // unfinished dataset is discarded).
        if let Some(j) = inputs.iter().position(|l: &InputLog| l.sha256 == sha) {
            return Err(Error::DuplicateInput {
                first: opts.logs[j].clone(),
                second: path.clone(),
                sha256: sha,
            });
        }
        inputs.push(InputLog {
            name: file_name(path),
            sha256: sha,
            bytes,
            robot_profile: meta.profile.name.clone(),
            recorded_software_version: meta.software_version.clone(),
            recorded_git_hash: meta.git_hash.clone(),
            complete: input.complete(),
            records_read: input.records_read,
            policy: run.policy,
            selection_seed: run.selection_seed,
            trajectory: trajectory_of(meta, path)?,
            track: tracks[i].take().map(|(text, _)| text),
        });
        report.inputs.push(input);
    }
    report.summarize();
    if writer.rows() == 0 && report.complete {
        // An empty dataset would only fail later (apply, fit) with less to
        // go on: say here what was missing. The writer is dropped with its
        // temporary. (A log read only in part under `--allow-truncated`
        // goes on: its report says what was lost, and the exit status is 3.)
        return Err(Error::NoSteps {
            output: opts.out.clone(),
            reason: why_no_steps(&report),
        });
    }

    let first_profile = &metas[0].profile;
    let common = metas.iter().all(|m| m.profile == *first_profile);
    let cfg0 = ResampleConfig {
        rate_hz: opts.rate_hz,
        max_gap_cycles: opts.max_gap_cycles,
        action_timeout_ns: (first_profile.command_timeout_s * 1e9).round() as u64,
    };
    let manifest = Manifest {
        table_kind: TABLE_KIND.to_string(),
        schema_version: SCHEMA_VERSION,
        software: Software::this_build(),
        task: TaskInfo {
            name: task.name().to_string(),
            version: task.version(),
            observation: task
                .observation_spec()
                .dims
                .iter()
                .map(|d| Dim {
                    name: d.name.clone(),
                    unit: d.unit.clone(),
                })
                .collect(),
            action: action
                .dims
                .iter()
                .map(|d| Dim {
                    name: d.name.clone(),
                    unit: d.unit.clone(),
                })
                .collect(),
        },
        resampling: Resampling {
            rate_hz: opts.rate_hz,
            max_gap_cycles: opts.max_gap_cycles,
            status_period_ns: STATUS_PERIOD_NS,
            gap_threshold_ns: cfg0.gap_threshold_ns(),
            action_timeout_ns: cfg0.action_timeout_ns,
        },
        robot_profile: common.then(|| first_profile.clone()),
        reconcile: opts.reconcile.names(),
        inputs,
        rows: writer.rows(),
        episodes: report
            .inputs
            .iter()
            .flat_map(|i| &i.episodes)
            .filter(|e| e.counts.steps_written > 0)
            .count() as u64,
    };
    let summary = writer.finish(&manifest)?;
    report.rows = summary.rows;
    report.row_groups = summary.row_groups;
    Ok(report)
}

/// Why a conversion wrote no step, and what to do about it.
fn why_no_steps(report: &ConversionReport) -> String {
    let t = &report.totals;
    if t.episodes == 0 && t.episodes_skipped == 0 {
        format!(
            "the logs hold no `/episode` events ({} CAN frames, {} status cycles read), so no \
             step belongs to an episode. A capture made by another tool (for example one \
             imported with `lfd log import-candump`) has none: mark its episodes by time \
             range, with their task and goal, using the episode-marking command of `lfd log` \
             (see `lfd log --help`), then convert again",
            t.can_frames, t.status_cycles
        )
    } else if t.episodes == 0 {
        format!(
            "all {} episodes were left out (other tasks than `{}`)",
            t.episodes_skipped, report.task
        )
    } else {
        format!(
            "{} episodes were found but none has a step: {} status cycles were read, \
             {} steps came before the first status of their episode (is the status \
             interface recorded?)",
            t.episodes, t.status_cycles, t.steps_before_status
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn convert_one(
    path: &Path,
    log_index: i32,
    meta: &LogMetadata,
    cfg: ResampleConfig,
    opts: &ConvertOptions,
    task: &dyn Task,
    track: Option<Arc<lfd_track::Track>>,
    writer: &mut StepsWriter,
) -> Result<(InputReport, RunPolicy), Error> {
    let file = lfd_fs::open_regular(path)?;
    let bytes_total = file
        .metadata()
        .map_err(|e| Error::io(path, "stat", e))?
        .len();
    let hash = Rc::new(RefCell::new(HashState::default()));
    let mut reader = LogReader::from_reader(
        HashingReader {
            file,
            state: hash.clone(),
        },
        path,
    );
    let mut pass = LogPass {
        path,
        opts,
        task_name: task.name(),
        profile: meta.profile.clone(),
        asm: CycleAssembler::new(),
        odo: GuardedOdometry::new(),
        v_mps: 0.0,
        omega_radps: 0.0,
        resampler: Resampler::new(cfg),
        takeover_since_ns: None,
        ball: None,
        ranges: None,
        border_cubic: None,
        report: InputReport {
            log_index,
            path: path.display().to_string(),
            sha256: String::new(),
            bytes: bytes_total,
            robot_profile: meta.profile.name.clone(),
            records_read: 0,
            can_rx_frames: 0,
            can_tx_frames: 0,
            status_interface: None,
            other_interface_status_frames: 0,
            cycles: CycleStats::default(),
            cycles_refreshing_state: 0,
            status_records: 0,
            teleop_commands: 0,
            policy_steps: 0,
            other_records: 0,
            bad_messages: Vec::new(),
            truncation: None,
            episodes: Vec::new(),
            skipped_episodes: Vec::new(),
        },
        episode_base: None,
        skipping: None,
        last_time_ns: None,
        run: RunPolicy::default(),
    };
    let mut sink = RowSink {
        writer,
        task,
        log_index,
        path,
        context: None,
        track,
        previous: None,
    };
    let mut end = EpisodeEnd::EndOfLog;
    for rec in reader.by_ref() {
        match rec {
            Ok(rec) => {
                pass.report.records_read += 1;
                if let Some(t) = record_time(&rec)
                    && i64::try_from(t).is_err()
                {
                    return Err(Error::TimeRange {
                        path: path.to_path_buf(),
                        time_ns: t,
                    });
                }
                pass.on_record(rec, &mut sink)?;
            }
            Err(e @ LogError::BadMessage { .. }) => {
                if !opts.allow_truncated {
                    return Err(Error::Log {
                        path: path.to_path_buf(),
                        source: e,
                    });
                }
                pass.report.bad_messages.push(BadMessage {
                    error: e.to_string(),
                });
            }
            Err(e) => {
                if !opts.allow_truncated {
                    return Err(Error::Log {
                        path: path.to_path_buf(),
                        source: e,
                    });
                }
                pass.report.truncation = Some(Truncation {
                    error: e.to_string(),
                    bytes_read: 0,
                    bytes_total,
                    last_record_time_ns: pass.last_time_ns,
                    episode_cut: pass.resampler.open_episode().map(|e| e.episode_id),
                });
                end = EpisodeEnd::Truncated;
                break;
            }
        }
    }
    if let Some(t) = pass.report.truncation.as_mut() {
        t.bytes_read = reader.bytes_read();
    }
    pass.finish(end, &mut sink)?;
    drop(reader);
    let (sha, bytes) = finish_hash(&hash, path)?;
    pass.report.sha256 = sha;
    pass.report.bytes = bytes;
    Ok((pass.report, pass.run))
}

fn record_time(rec: &LogRecord) -> Option<u64> {
    match rec {
        LogRecord::Can { time_ns, .. }
        | LogRecord::Status { time_ns, .. }
        | LogRecord::Teleop { time_ns, .. }
        | LogRecord::Episode { time_ns, .. }
        | LogRecord::Json { time_ns, .. } => Some(*time_ns),
        LogRecord::Metadata { .. } | LogRecord::Attachment { .. } => None,
    }
}
