//! The loop of `lfd-record`: every frame of one or two interfaces into an
//! MCAP log, plus what can be derived on the way.
//!
//! Per received frame: the raw frame on `/can/rx` at its kernel receive time
//! (the source of truth); the interface's [`CycleAssembler`] and
//! [`Odometry`], which emit `/rmp/status` when a cycle closes; and for 0x413
//! frames a `/teleop/command` (see the crate documentation for why the
//! command comes from the bus). Once per second `/recorder/stats` with the
//! counters; at the start and end an `/episode` event; at the end the
//! metadata record `recorder_stats` with the final numbers, then the log is
//! finished (renamed from `.partial` into place). With
//! `WriterOptions::foxglove` (what `lfd-record` runs) the log writer derives
//! the Foxglove channels from these records itself (`lfd_log::foxglove`:
//! pose, transform, speeds, goal and track, episode events), so nothing here
//! knows them.
//!
//! No heap allocation per frame: the frame record is written by value, the
//! JSON of status cycles and teleop commands is serialised by `lfd-log` into
//! a buffer it reuses, the teleop record's `source` string is built once per
//! interface, and the per-interface state is allocated before the loop
//! (the Foxglove channels add none: `tests/no_per_frame_allocation_foxglove.rs`). The
//! per-second statistics and the status line allocate (a few small strings),
//! at 1 Hz and 4 Hz. A test with a counting allocator holds this.
//!
//! The open cycle at the end is flushed as it is (it may be incomplete), as
//! an offline decoder of the raw frames would do.
//!
//! Odometry: a 0x413 configuration command that resets integrators makes the
//! interface's odometry take its next reading as a new reference, and a step
//! faster than twice the protocol's top speed (an unannounced reset or a
//! robot restart) is taken as a new reference too, so a reset never becomes
//! a jump of the pose; both are counted (`odometry_rebases`).

use std::collections::BTreeMap;
use std::path::PathBuf;

use lfd_log::{
    Direction, EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, LogMetadata, LogWriter,
    RECORDER_STATS_TOPIC, StatusRecord, TeleopCommand, WriterOptions,
};
use lfd_rmp::{
    ConfigCommand, CycleAssembler, CycleStats, GuardedOdometry, Pose2, RmpMessage, RobotProfile,
    StatusCycle, decode, id,
};
use serde::Serialize;

use crate::Error;
use crate::bus::{Bus, BusFrame};

/// Schema name of `/recorder/stats`.
pub const RECORDER_STATS_SCHEMA_NAME: &str = "lfd.RecorderStats";
/// JSON Schema of [`RecorderStats`].
pub const RECORDER_STATS_SCHEMA_JSON: &str = include_str!("../schemas/recorder-stats.schema.json");
/// Name of the metadata record with the final counters (`recorder_stats`).
pub use lfd_log::RECORDER_STATS_METADATA_NAME;

/// Interval of `/recorder/stats` messages (ns).
const STATS_INTERVAL_NS: u64 = 1_000_000_000;
/// Interval of the live status line (ns): about 4 Hz.
const LIVE_INTERVAL_NS: u64 = 250_000_000;
/// Longest wait for a frame before the loop looks at its clocks again (ns).
const MAX_WAIT_NS: u64 = 50_000_000;

/// What the episode is; written to `/episode` and to the log metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// Episode number within the log.
    pub episode_id: u32,
    /// Demonstration or execution.
    pub kind: EpisodeKind,
    /// Task name.
    pub task: String,
    /// Teacher id.
    pub teacher: Option<String>,
    /// Goal pose, if the task has one.
    pub goal: Option<Goal>,
    /// Primitive label.
    pub primitive: Option<String>,
}

/// How to record.
#[derive(Debug, Clone)]
pub struct RecordConfig {
    /// The log to write (`<out>.partial` while recording).
    pub out: PathBuf,
    /// The episode.
    pub episode: EpisodeInfo,
    /// Decoding scales.
    pub profile: RobotProfile,
    /// Stop after this long (ns), if set.
    pub duration_ns: Option<u64>,
    /// Log writer options (chunk interval, compression).
    pub writer: WriterOptions,
}

/// Counters of one interface.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InterfaceStats {
    /// Interface name.
    pub iface: String,
    /// Frames recorded.
    pub frames: u64,
    /// Frames per second over the last interval.
    pub frames_per_s: f64,
    /// Frames the kernel dropped because the socket's queue overflowed
    /// (`SO_RXQ_OVFL`, cumulative; as of the last frame received).
    pub kernel_drops: u64,
    /// Frames skipped by the socket: not classic 11-bit data frames.
    pub foreign_frames: u64,
    /// 0x413 frames seen, each one `/teleop/command`.
    pub teleop_commands: u64,
    /// Odometry re-references (integrator resets, implausible jumps).
    pub odometry_rebases: u64,
    /// The status cycle assembler's counters (cycles, dropped cycles, ...).
    pub cycles: CycleStats,
}

/// The counters of a recording: `/recorder/stats` once per second and the
/// final numbers at exit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderStats {
    /// Time since the recording started (s).
    pub elapsed_s: f64,
    /// Frames recorded on all interfaces.
    pub frames_total: u64,
    /// Frames per second over the last interval (all interfaces); in the
    /// final summary, the mean over the whole recording.
    pub frames_per_s: f64,
    /// Sum of the interfaces' kernel drop counts.
    pub kernel_drops_total: u64,
    /// Sum of the interfaces' dropped status cycles (servo counter gaps).
    pub dropped_cycles_total: u64,
    /// Per interface, in `--iface` order.
    pub interfaces: Vec<InterfaceStats>,
}

/// A few numbers for the live status line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveStatus {
    /// Time since the start (s).
    pub elapsed_s: f64,
    /// Frames so far.
    pub frames_total: u64,
    /// Frames per second over the last quarter second.
    pub frames_per_s: f64,
    /// Kernel drops so far.
    pub kernel_drops_total: u64,
    /// Dropped status cycles so far.
    pub dropped_cycles_total: u64,
}

impl LiveStatus {
    /// The line as printed (no carriage return).
    pub fn line(&self) -> String {
        format!(
            "{:7.1} s  {:9} frames  {:7.0} frames/s  drops: {} kernel, {} cycles",
            self.elapsed_s,
            self.frames_total,
            self.frames_per_s,
            self.kernel_drops_total,
            self.dropped_cycles_total
        )
    }
}

/// Why a recording ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordEnd {
    /// SIGINT or SIGTERM.
    Signal,
    /// `--duration-s` elapsed.
    Duration,
    /// Reading an interface failed; the log was still finished.
    BusError(String),
}

impl RecordEnd {
    /// The reason as written to the `/episode` stop event.
    pub fn reason(&self) -> String {
        match self {
            Self::Signal => "signal".into(),
            Self::Duration => "duration".into(),
            Self::BusError(e) => format!("bus error: {e}"),
        }
    }
}

/// What a finished recording reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordSummary {
    /// The finished log.
    pub path: PathBuf,
    /// Why it ended.
    pub end: RecordEnd,
    /// Final counters (rate = mean over the recording).
    pub stats: RecorderStats,
}

impl RecordSummary {
    /// Human-readable lines for the end of a run.
    pub fn text(&self) -> String {
        let s = &self.stats;
        let mut out = format!(
            "{}: {} frames in {:.1} s ({:.0} frames/s), kernel drops {}, dropped cycles {}, ended by {}\n",
            self.path.display(),
            s.frames_total,
            s.elapsed_s,
            s.frames_per_s,
            s.kernel_drops_total,
            s.dropped_cycles_total,
            self.end.reason()
        );
        for i in &s.interfaces {
            out.push_str(&format!(
                "  {}: {} frames, {} status cycles ({} incomplete, {} dropped), {} teleop commands, {} kernel drops\n",
                i.iface,
                i.frames,
                i.cycles.cycles,
                i.cycles.incomplete_cycles,
                i.cycles.dropped_cycles,
                i.teleop_commands,
                i.kernel_drops
            ));
        }
        out
    }
}

/// Per-interface state, allocated once before the loop.
struct Channel {
    name: String,
    log_iface: u8,
    assembler: CycleAssembler,
    odometry: GuardedOdometry,
    frames: u64,
    frames_at_last_stats: u64,
    kernel_drops: u64,
    teleop_commands: u64,
    teleop: TeleopCommand,
    status: StatusRecord,
}

impl Channel {
    fn stats(&self, interval_s: f64, foreign_frames: u64) -> InterfaceStats {
        InterfaceStats {
            iface: self.name.clone(),
            frames: self.frames,
            frames_per_s: if interval_s > 0.0 {
                (self.frames - self.frames_at_last_stats) as f64 / interval_s
            } else {
                0.0
            },
            kernel_drops: self.kernel_drops,
            foreign_frames,
            teleop_commands: self.teleop_commands,
            odometry_rebases: self.odometry.rebases(),
            cycles: self.assembler.stats(),
        }
    }
}

/// The recorder's state between frames.
struct Recorder<'a> {
    profile: &'a RobotProfile,
    channels: Vec<Channel>,
}

impl Recorder<'_> {
    fn on_frame<W: std::io::Write + std::io::Seek>(
        &mut self,
        log: &mut LogWriter<W>,
        rx: &BusFrame,
    ) -> Result<(), Error> {
        let Some(ch) = self.channels.get_mut(rx.iface) else {
            return Ok(());
        };
        log.write_can(Direction::Rx, ch.log_iface, rx.time_ns, &rx.frame)?;
        ch.frames += 1;
        ch.kernel_drops = u64::from(rx.drops_total);
        if rx.frame.id == id::COMMAND
            && let Ok(RmpMessage::Command(c)) = decode(&rx.frame, self.profile)
        {
            let motion = c.motion(self.profile);
            ch.teleop.velocity_mps = motion.velocity_mps;
            ch.teleop.turn_radps = motion.turn_radps;
            ch.teleop.velocity_counts = c.velocity_counts;
            ch.teleop.turn_counts = c.turn_counts;
            log.write_teleop(rx.time_ns, &ch.teleop)?;
            ch.teleop_commands += 1;
            if matches!(c.config(), Some(ConfigCommand::ResetIntegrators(_))) {
                ch.odometry.request_rebase();
            }
        }
        if let Some(cycle) = ch
            .assembler
            .push_frame(rx.time_ns, &rx.frame, self.profile)
            .cycle()
        {
            write_cycle(log, ch, cycle, self.profile)?;
        }
        Ok(())
    }

    /// Logs a CAN error frame on `/can/error` (rare: the record's class
    /// names are the only allocation, never on a data frame's path).
    fn on_error<W: std::io::Write + std::io::Seek>(
        &mut self,
        log: &mut LogWriter<W>,
        e: &lfd_rmp::ErrorFrame,
    ) -> Result<(), Error> {
        let Some(ch) = self.channels.get(e.iface) else {
            return Ok(());
        };
        log.write_json(
            lfd_log::CAN_ERROR_TOPIC,
            lfd_log::CAN_ERROR_SCHEMA_NAME,
            lfd_log::CAN_ERROR_SCHEMA_JSON,
            e.time_ns,
            &lfd_log::CanErrorRecord::new(ch.log_iface, e),
        )?;
        Ok(())
    }

    fn stats<B: Bus>(&self, bus: &B, elapsed_s: f64, interval_s: f64) -> RecorderStats {
        let interfaces: Vec<InterfaceStats> = self
            .channels
            .iter()
            .enumerate()
            .map(|(i, c)| c.stats(interval_s, bus.foreign_frames(i)))
            .collect();
        let frames_total = interfaces.iter().map(|i| i.frames).sum();
        RecorderStats {
            elapsed_s,
            frames_total,
            frames_per_s: interfaces.iter().map(|i| i.frames_per_s).sum(),
            kernel_drops_total: interfaces.iter().map(|i| i.kernel_drops).sum(),
            dropped_cycles_total: interfaces.iter().map(|i| i.cycles.dropped_cycles).sum(),
            interfaces,
        }
    }

    fn live(&self, elapsed_s: f64, frames_before: u64, interval_s: f64) -> LiveStatus {
        let frames_total: u64 = self.channels.iter().map(|c| c.frames).sum();
        LiveStatus {
            elapsed_s,
            frames_total,
            frames_per_s: if interval_s > 0.0 {
                (frames_total - frames_before) as f64 / interval_s
            } else {
                0.0
            },
            kernel_drops_total: self.channels.iter().map(|c| c.kernel_drops).sum(),
            dropped_cycles_total: self
                .channels
                .iter()
                .map(|c| c.assembler.stats().dropped_cycles)
                .sum(),
        }
    }
}

fn write_cycle<W: std::io::Write + std::io::Seek>(
    log: &mut LogWriter<W>,
    ch: &mut Channel,
    cycle: StatusCycle,
    profile: &RobotProfile,
) -> Result<(), Error> {
    ch.odometry.update(&cycle, profile);
    ch.status.cycle = cycle;
    ch.status.odom_pose = ch.odometry.pose();
    log.write_status(cycle.end_time_ns, &ch.status)?;
    Ok(())
}

fn episode_event(
    info: &EpisodeInfo,
    event: EpisodeEventKind,
    reason: Option<String>,
) -> EpisodeEvent {
    EpisodeEvent {
        event,
        episode_id: info.episode_id,
        kind: info.kind,
        task: info.task.clone(),
        goal: info.goal,
        teacher: info.teacher.clone(),
        primitive: info.primitive.clone(),
        reason,
    }
}

/// The log metadata of a recording: build, profile, and the episode.
pub fn log_metadata(cfg: &RecordConfig, ifaces: &[String]) -> LogMetadata {
    let mut meta = LogMetadata::for_this_build(cfg.profile.clone());
    let e = &cfg.episode;
    let kind = match e.kind {
        EpisodeKind::Demonstration => "demonstration",
        EpisodeKind::Execution => "execution",
    };
    let mut put = |k: &str, v: String| {
        meta.extra.insert(k.to_string(), v);
    };
    put("recorder", "lfd-record".into());
    put("task", e.task.clone());
    put("kind", kind.into());
    put("episode_id", e.episode_id.to_string());
    put("interfaces", ifaces.join(","));
    if let Some(t) = &e.teacher {
        put("teacher", t.clone());
    }
    if let Some(p) = &e.primitive {
        put("primitive", p.clone());
    }
    if let Some(g) = e.goal {
        put("goal", format!("{},{},{}", g.x_m, g.y_m, g.theta_rad));
    }
    meta
}

/// The final counters as a flat metadata map (`recorder_stats`).
pub fn stats_metadata(summary_end: &RecordEnd, s: &RecorderStats) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("end".into(), summary_end.reason());
    m.insert("duration_s".into(), format!("{:.3}", s.elapsed_s));
    m.insert("frames_total".into(), s.frames_total.to_string());
    m.insert("frames_per_s".into(), format!("{:.1}", s.frames_per_s));
    m.insert(
        "kernel_drops_total".into(),
        s.kernel_drops_total.to_string(),
    );
    m.insert(
        "dropped_cycles_total".into(),
        s.dropped_cycles_total.to_string(),
    );
    for i in &s.interfaces {
        let c = &i.cycles;
        for (k, v) in [
            ("frames", i.frames),
            ("kernel_drops", i.kernel_drops),
            ("foreign_frames", i.foreign_frames),
            ("teleop_commands", i.teleop_commands),
            ("odometry_rebases", i.odometry_rebases),
            ("cycles", c.cycles),
            ("incomplete_cycles", c.incomplete_cycles),
            ("dropped_cycles", c.dropped_cycles),
            ("repeated_cycles", c.repeated_cycles),
            ("servo_resets", c.servo_resets),
            ("duplicate_frames", c.duplicate_frames),
            ("unknown_frames", c.unknown_frames),
            ("short_frames", c.short_frames),
            ("other_frames", c.other_frames),
        ] {
            m.insert(format!("{}.{k}", i.iface), v.to_string());
        }
    }
    m
}

/// Records until `stop` returns true, the duration elapses or the bus
/// fails; then finishes the log and returns the summary. `on_live` is called
/// about four times a second (for the terminal status line).
///
/// A bus error mid-recording still finishes the log (its end says why) and
/// is reported as [`RecordEnd::BusError`]; a log write error returns `Err`
/// and leaves `<out>.partial`, which `lfd log recover` can read.
pub fn record<B: Bus>(
    bus: &mut B,
    cfg: &RecordConfig,
    stop: &dyn Fn() -> bool,
    on_live: &mut dyn FnMut(&LiveStatus),
) -> Result<RecordSummary, Error> {
    let ifaces = bus.ifaces().to_vec();
    let meta = log_metadata(cfg, &ifaces);
    let mut log = LogWriter::create(&cfg.out, &meta, cfg.writer)?;
    let end = record_into(bus, &mut log, cfg, stop, on_live)?;
    let (end, stats) = end;
    let path = log.finish()?;
    Ok(RecordSummary { path, end, stats })
}

/// The loop of [`record`] on an open writer (any sink); writes everything up
/// to and including the final metadata, but does not finish the log.
pub fn record_into<B: Bus, W: std::io::Write + std::io::Seek>(
    bus: &mut B,
    log: &mut LogWriter<W>,
    cfg: &RecordConfig,
    stop: &dyn Fn() -> bool,
    on_live: &mut dyn FnMut(&LiveStatus),
) -> Result<(RecordEnd, RecorderStats), Error> {
    let mut rec = Recorder {
        profile: &cfg.profile,
        channels: Vec::with_capacity(bus.ifaces().len()),
    };
    for name in bus.ifaces() {
        let log_iface = log.add_interface(name);
        rec.channels.push(Channel {
            name: name.clone(),
            log_iface,
            assembler: CycleAssembler::new(),
            odometry: GuardedOdometry::new(),
            frames: 0,
            frames_at_last_stats: 0,
            kernel_drops: 0,
            teleop_commands: 0,
            teleop: TeleopCommand {
                velocity_mps: 0.0,
                turn_radps: 0.0,
                velocity_counts: 0,
                turn_counts: 0,
                source: format!("bus:0x413:{name}"),
            },
            status: StatusRecord {
                iface: log_iface,
                cycle: StatusCycle::default(),
                odom_pose: Pose2::default(),
            },
        });
    }

    let start_ns = bus.now_ns();
    log.write_episode(
        start_ns,
        &episode_event(&cfg.episode, EpisodeEventKind::Start, None),
    )?;
    let deadline_ns = cfg.duration_ns.map(|d| start_ns.saturating_add(d));
    let mut last_stats_ns = start_ns;
    let mut last_live_ns = start_ns;
    let mut frames_at_last_live = 0u64;

    let end = loop {
        if stop() {
            break RecordEnd::Signal;
        }
        let now_ns = bus.now_ns();
        if deadline_ns.is_some_and(|d| now_ns >= d) {
            break RecordEnd::Duration;
        }
        if now_ns.saturating_sub(last_stats_ns) >= STATS_INTERVAL_NS {
            let interval_s = now_ns.saturating_sub(last_stats_ns) as f64 / 1e9;
            let elapsed_s = now_ns.saturating_sub(start_ns) as f64 / 1e9;
            let stats = rec.stats(bus, elapsed_s, interval_s);
            log.write_json(
                RECORDER_STATS_TOPIC,
                RECORDER_STATS_SCHEMA_NAME,
                RECORDER_STATS_SCHEMA_JSON,
                now_ns,
                &stats,
            )?;
            for ch in &mut rec.channels {
                ch.frames_at_last_stats = ch.frames;
            }
            last_stats_ns = now_ns;
        }
        if now_ns.saturating_sub(last_live_ns) >= LIVE_INTERVAL_NS {
            let interval_s = now_ns.saturating_sub(last_live_ns) as f64 / 1e9;
            let elapsed_s = now_ns.saturating_sub(start_ns) as f64 / 1e9;
            let live = rec.live(elapsed_s, frames_at_last_live, interval_s);
            on_live(&live);
            frames_at_last_live = live.frames_total;
            last_live_ns = now_ns;
        }
        log.tick(now_ns)?;
        let mut wait_ns = MAX_WAIT_NS
            .min((last_live_ns + LIVE_INTERVAL_NS).saturating_sub(now_ns))
            .max(1_000_000);
        if let Some(d) = deadline_ns {
            wait_ns = wait_ns.min(d.saturating_sub(now_ns).max(1));
        }
        match bus.recv(wait_ns) {
            Ok(Some(rx)) => rec.on_frame(log, &rx)?,
            Ok(None) => {}
            Err(e) => break RecordEnd::BusError(e.to_string()),
        }
        while let Some(e) = bus.take_error_frame() {
            rec.on_error(log, &e)?;
        }
    };

    for ch in &mut rec.channels {
        if let Some(cycle) = ch.assembler.finish() {
            write_cycle(log, ch, cycle, &cfg.profile)?;
        }
    }
    let now_ns = bus.now_ns();
    let elapsed_ns = now_ns.saturating_sub(start_ns);
    let elapsed_s = elapsed_ns as f64 / 1e9;
    // Final /recorder/stats over the last interval, then the totals.
    let last = rec.stats(
        bus,
        elapsed_s,
        now_ns.saturating_sub(last_stats_ns) as f64 / 1e9,
    );
    log.write_json(
        RECORDER_STATS_TOPIC,
        RECORDER_STATS_SCHEMA_NAME,
        RECORDER_STATS_SCHEMA_JSON,
        now_ns,
        &last,
    )?;
    for ch in &mut rec.channels {
        ch.frames_at_last_stats = 0;
    }
    let totals = rec.stats(bus, elapsed_s, elapsed_s);
    log.write_episode(
        now_ns,
        &episode_event(&cfg.episode, EpisodeEventKind::Stop, Some(end.reason())),
    )?;
    log.write_metadata(RECORDER_STATS_METADATA_NAME, stats_metadata(&end, &totals))?;
    Ok((end, totals))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::MemoryBus;
    use crate::teleop::{ScriptSource, TeleopConfig, drive};
    use crate::testkit::status_cycle_frames;
    use lfd_log::{LogReader, LogRecord};
    use lfd_rmp::{IncrementalTeleop, MotionCounts, TeleopIncrements, TeleopScript};
    use std::cell::Cell;
    use std::path::Path;

    const T0_NS: u64 = 1_700_000_000_000_000_000;
    const MS: u64 = 1_000_000;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("lfd-robot-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    fn config(out: &Path, duration_s: f64) -> RecordConfig {
        RecordConfig {
            out: out.to_path_buf(),
            episode: EpisodeInfo {
                episode_id: 7,
                kind: EpisodeKind::Demonstration,
                task: "reach".into(),
                teacher: Some("alice".into()),
                goal: Some(Goal {
                    x_m: 2.0,
                    y_m: -1.0,
                    theta_rad: 0.5,
                }),
                primitive: Some("left".into()),
            },
            profile: RobotProfile::rmp200(),
            duration_ns: Some((duration_s * 1e9) as u64),
            writer: WriterOptions::default(),
        }
    }

    /// Everything read back from a log, sorted by channel.
    #[derive(Default)]
    struct Readback {
        can: Vec<(u8, u64, lfd_rmp::CanFrame)>,
        status: Vec<(u64, StatusRecord)>,
        teleop: Vec<(u64, TeleopCommand)>,
        episodes: Vec<EpisodeEvent>,
        stats: Vec<serde_json::Value>,
        /// Messages on the derived Foxglove channels.
        foxglove: usize,
        metadata: BTreeMap<String, BTreeMap<String, String>>,
    }

    fn read_back(path: &Path) -> Readback {
        let mut r = Readback::default();
        for rec in LogReader::open(path).expect("opens") {
            match rec.expect("record decodes") {
                LogRecord::Can {
                    dir,
                    iface,
                    time_ns,
                    frame,
                } => {
                    assert_eq!(dir, Direction::Rx);
                    r.can.push((iface, time_ns, frame));
                }
                LogRecord::Status { time_ns, rec } => r.status.push((time_ns, rec)),
                LogRecord::Teleop { time_ns, cmd } => r.teleop.push((time_ns, cmd)),
                LogRecord::Episode { ev, .. } => r.episodes.push(ev),
                LogRecord::Json { channel, .. }
                    if lfd_log::foxglove::is_foxglove_topic(&channel) =>
                {
                    r.foxglove += 1;
                }
                LogRecord::Json { channel, value, .. } => {
                    assert_eq!(channel, RECORDER_STATS_TOPIC);
                    r.stats.push(value);
                }
                LogRecord::Metadata { name, map } => {
                    r.metadata.insert(name, map);
                }
                LogRecord::Attachment { .. } => panic!("no attachments expected"),
            }
        }
        r
    }

    /// Queues `n` status cycles at 100 Hz on `iface` from `t0`, driving
    /// forward at 0.5 m/s while turning at 0.2 rad/s, skipping the cycles in
    /// `lost` (their servo counts still advance), with kernel drops rising
    /// by one every 50 cycles when `drops` is set. Returns frames queued.
    fn queue_cycles(
        frames: &mut Vec<(u64, usize, lfd_rmp::CanFrame, u32)>,
        iface: usize,
        t0_ns: u64,
        n: u32,
        lost: &[u32],
        drops: bool,
    ) -> usize {
        let p = RobotProfile::rmp200();
        let before = frames.len();
        for k in 0..n {
            if lost.contains(&k) {
                continue;
            }
            let t = k as f64 * 0.01;
            let fa = (0.5 * t * p.displacement_counts_per_m).round() as i32;
            let yaw = (0.2 * t / std::f64::consts::TAU * p.yaw_counts_per_rev).round() as i32;
            let d = if drops { k / 50 } else { 0 };
            for (j, f) in status_cycle_frames(100 + k as u16, fa, yaw, (164, 89))
                .into_iter()
                .enumerate()
            {
                frames.push((
                    t0_ns + u64::from(k) * 10 * MS + j as u64 * 50_000,
                    iface,
                    f,
                    d,
                ));
            }
        }
        frames.len() - before
    }

    fn bus_from(
        mut frames: Vec<(u64, usize, lfd_rmp::CanFrame, u32)>,
        ifaces: &[&str],
    ) -> MemoryBus {
        frames.sort_by_key(|f| f.0);
        let mut bus = MemoryBus::new(ifaces, T0_NS);
        for (t, i, f, d) in frames {
            bus.push_rx(i, t, f, d);
        }
        bus
    }

    #[test]
    fn records_two_interfaces_with_status_teleop_stats_and_episode() {
        let dir = temp_dir("two");
        let out = dir.join("demo.mcap");
        let mut frames = Vec::new();
        let t0 = T0_NS + 5 * MS;
        let n0 = queue_cycles(&mut frames, 0, t0, 300, &[], false);
        let n1 = queue_cycles(
            &mut frames,
            1,
            t0 + MS,
            300,
            &[100, 101, 102, 103, 104],
            true,
        );
        // 0x413 at 30 Hz on interface 0, one with a configuration command
        // that is not a reset, plus unknown ids.
        let mut cmds = 0;
        for k in 0..90u64 {
            let c = MotionCounts {
                velocity_counts: k as i16,
                turn_counts: -(k as i16),
                config_id: if k == 45 { 10 } else { 0 },
                config_param: if k == 45 { 8 } else { 0 },
            };
            frames.push((t0 + 3 * MS + k * 33_333_333, 0, c.to_frame(), 0));
            cmds += 1;
        }
        for k in 0..20u64 {
            frames.push((
                t0 + 7 * MS + k * 100 * MS,
                1,
                lfd_rmp::CanFrame::with_data(0x414, [0; 8]),
                5,
            ));
        }
        let mut bus = bus_from(frames, &["vcan0", "vcan1"]);
        let mut lives = Vec::new();
        let summary = record(&mut bus, &config(&out, 3.5), &|| false, &mut |l| {
            lives.push(*l)
        })
        .expect("records");
        assert_eq!(summary.end, RecordEnd::Duration);
        assert_eq!(summary.path, out);
        assert!(out.exists() && !dir.join("demo.mcap.partial").exists());
        assert_eq!(bus.pending(), 0);

        let s = &summary.stats;
        assert_eq!(s.interfaces[0].frames as usize, n0 + cmds);
        assert_eq!(s.interfaces[1].frames as usize, n1 + 20);
        assert_eq!(s.frames_total as usize, n0 + n1 + cmds + 20);
        assert_eq!(s.interfaces[0].teleop_commands, 90);
        assert_eq!(s.interfaces[1].cycles.cycles, 295);
        assert_eq!(s.interfaces[1].cycles.dropped_cycles, 5);
        assert_eq!(s.interfaces[1].cycles.unknown_frames, 20);
        assert_eq!(s.interfaces[0].cycles.dropped_cycles, 0);
        assert_eq!(s.dropped_cycles_total, 5);
        // The 0x414 frames carry drops_total 5; the last status frame 299/50.
        assert_eq!(s.interfaces[1].kernel_drops, 5);
        assert_eq!(s.kernel_drops_total, 5);
        assert_eq!(s.interfaces[0].odometry_rebases, 0);
        assert!((s.elapsed_s - 3.5).abs() < 0.06, "{}", s.elapsed_s);
        // ~4 Hz live line over 3.5 s.
        assert!(
            (12..=15).contains(&lives.len()),
            "{} live updates",
            lives.len()
        );
        assert!(
            lives
                .windows(2)
                .all(|w| w[1].frames_total >= w[0].frames_total)
        );

        let r = read_back(&out);
        // Raw frames: every one, on the right interface, at its time, in order per interface.
        assert_eq!(r.can.len(), s.frames_total as usize);
        assert_eq!(r.can.iter().filter(|c| c.0 == 0).count(), n0 + cmds);
        assert!(r.can.iter().all(|c| c.1 >= T0_NS));
        // Status: one per cycle per interface, with the iface index and pose.
        let st0: Vec<_> = r.status.iter().filter(|s| s.1.iface == 0).collect();
        let st1: Vec<_> = r.status.iter().filter(|s| s.1.iface == 1).collect();
        assert_eq!((st0.len(), st1.len()), (300, 295));
        let last = st0.last().expect("status").1.odom_pose;
        // 2.99 s of an arc at 0.5 m/s and 0.2 rad/s.
        let (t, v, w): (f64, f64, f64) = (2.99, 0.5, 0.2);
        let (x, y) = (v / w * (w * t).sin(), v / w * (1.0 - (w * t).cos()));
        assert!(
            (last.x_m - x).abs() < 2e-3
                && (last.y_m - y).abs() < 2e-3
                && (last.theta_rad - w * t).abs() < 1e-3,
            "{last:?} vs ({x}, {y})"
        );
        assert!(st0.iter().all(|s| s.1.cycle.is_complete()));
        assert_eq!(
            st0[0].1.cycle.command_echo.map(|c| c.velocity_counts),
            Some(164)
        );
        // Teleop: one per 0x413, values through the profile's scales.
        assert_eq!(r.teleop.len(), 90);
        let p = RobotProfile::rmp200();
        for (k, (_, c)) in r.teleop.iter().enumerate() {
            assert_eq!((c.velocity_counts, c.turn_counts), (k as i16, -(k as i16)));
            assert!((c.velocity_mps - k as f64 / p.velocity_command_counts_per_mps).abs() < 1e-12);
            assert_eq!(c.source, "bus:0x413:vcan0");
        }
        // Episode start and stop.
        assert_eq!(r.episodes.len(), 2);
        assert_eq!(r.episodes[0].event, EpisodeEventKind::Start);
        assert_eq!(r.episodes[1].event, EpisodeEventKind::Stop);
        assert_eq!(r.episodes[1].reason.as_deref(), Some("duration"));
        assert_eq!(r.episodes[0].task, "reach");
        assert_eq!(r.episodes[0].teacher.as_deref(), Some("alice"));
        assert_eq!(r.episodes[0].episode_id, 7);
        assert_eq!(r.episodes[0].goal.map(|g| g.x_m), Some(2.0));
        // Stats once per second plus the final one.
        assert_eq!(r.stats.len(), 4, "{:?}", r.stats);
        let last_stats = r.stats.last().expect("stats");
        assert_eq!(last_stats["frames_total"], s.frames_total);
        assert_eq!(last_stats["interfaces"][1]["cycles"]["dropped_cycles"], 5);
        let first_rate = r.stats[0]["frames_per_s"].as_f64().expect("rate");
        assert!((1500.0..1800.0).contains(&first_rate), "{first_rate}");
        // Metadata: build + episode, interfaces, final counters.
        let lfd = &r.metadata["lfd"];
        assert_eq!(lfd["task"], "reach");
        assert_eq!(lfd["kind"], "demonstration");
        assert_eq!(lfd["profile_name"], "rmp200");
        assert_eq!(r.metadata["lfd.interfaces"]["1"], "vcan1");
        let m = &r.metadata[RECORDER_STATS_METADATA_NAME];
        assert_eq!(m["frames_total"], s.frames_total.to_string());
        assert_eq!(m["vcan1.dropped_cycles"], "5");
        assert_eq!(m["kernel_drops_total"], "5");
        assert_eq!(m["end"], "duration");
        // lfd-log's info sees the same drops and the episode.
        let info = lfd_log::info(&out).expect("info");
        assert!(info.complete, "{:?}", info.error);
        assert_eq!(info.drops.get("kernel_drops_total"), Some(&5));
        assert_eq!(info.drops.get("dropped_cycles_total"), Some(&5));
        assert_eq!(info.status_cycles["vcan1"].dropped_cycles, 5);
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn teleop_frames_sent_equal_teleop_commands_logged() {
        let dir = temp_dir("pair");
        let out = dir.join("pair.mcap");
        let script = TeleopScript::parse(
            "0 key up\n0.2 key up\n0.5 key left\n1.0 set 0.4 -0.3\n1.7 key space\n2.0 end\n",
            "pair.txt",
        )
        .expect("parses");
        let mut teleop_bus = MemoryBus::new(&["vcan0"], T0_NS + 2 * MS);
        let mut teleop =
            IncrementalTeleop::for_profile(&RobotProfile::rmp200(), TeleopIncrements::default())
                .expect("teleop");
        let sent = drive(
            &mut teleop_bus,
            &mut ScriptSource::new(script),
            &mut teleop,
            &TeleopConfig {
                iface: 0,
                rate_hz: 30.0,
                duration_ns: None,
                profile: RobotProfile::rmp200(),
            },
            &|| false,
            &mut |_| {},
        )
        .expect("drives");
        let mut frames: Vec<_> = teleop_bus
            .sent
            .iter()
            .map(|&(i, t, f)| (t, i, f, 0))
            .collect();
        queue_cycles(&mut frames, 0, T0_NS, 250, &[], false);
        let mut bus = bus_from(frames, &["vcan0"]);
        let summary =
            record(&mut bus, &config(&out, 2.6), &|| false, &mut |_| {}).expect("records");
        let r = read_back(&out);
        // Ticks k * 33_333_333 ns for k = 0..=60 before the end at 2 s, plus the zero.
        assert_eq!(sent.frames_sent, 62);
        assert_eq!(r.teleop.len() as u64, sent.frames_sent);
        assert_eq!(
            summary.stats.interfaces[0].teleop_commands,
            sent.frames_sent
        );
        // Same values, same order, same times as sent.
        for ((t_log, c), (_, t_sent, f)) in r.teleop.iter().zip(&teleop_bus.sent) {
            assert_eq!(*t_log, *t_sent);
            assert_eq!(
                (c.velocity_counts, c.turn_counts),
                (
                    i16::from_be_bytes([f.data[0], f.data[1]]),
                    i16::from_be_bytes([f.data[2], f.data[3]])
                )
            );
        }
        let last = &r.teleop.last().expect("teleop").1;
        assert_eq!((last.velocity_counts, last.turn_counts), (0, 0));
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn stop_request_finishes_a_complete_log() {
        let dir = temp_dir("stop");
        let out = dir.join("stop.mcap");
        let mut frames = Vec::new();
        queue_cycles(&mut frames, 0, T0_NS, 500, &[], false);
        let mut bus = bus_from(frames, &["vcan0"]);
        let calls = Cell::new(0u32);
        let stop = || {
            calls.set(calls.get() + 1);
            calls.get() > 1003
        };
        let mut cfg = config(&out, 100.0);
        cfg.duration_ns = None;
        let summary = record(&mut bus, &cfg, &stop, &mut |_| {}).expect("records");
        assert_eq!(summary.end, RecordEnd::Signal);
        // One frame per loop pass: 1003 frames.
        assert_eq!(summary.stats.frames_total, 1003);
        let r = read_back(&out);
        assert_eq!(r.can.len(), 1003);
        // 125 complete cycles plus the open one (3 frames) flushed at the end.
        assert_eq!(r.status.len(), 126);
        assert_eq!(summary.stats.interfaces[0].cycles.incomplete_cycles, 1);
        assert_eq!(r.episodes[1].reason.as_deref(), Some("signal"));
        assert!(lfd_log::info(&out).expect("info").complete);
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    /// Error frames go on `/can/error` with the log's interface index and
    /// are counted by class by `lfd log info`.
    #[test]
    fn error_frames_are_logged_on_can_error() {
        use lfd_rmp::error_frame::{class, controller};
        let dir = temp_dir("errors");
        let out = dir.join("errors.mcap");
        let mut frames = Vec::new();
        queue_cycles(&mut frames, 1, T0_NS, 100, &[], false);
        let mut bus = bus_from(frames, &["vcan0", "vcan1"]);
        for (k, (iface, bits, byte1)) in [
            (1, class::BUS_OFF, 0),
            (0, class::CONTROLLER, controller::TX_PASSIVE),
        ]
        .into_iter()
        .enumerate()
        {
            bus.push_error(lfd_rmp::ErrorFrame {
                iface,
                time_ns: T0_NS + 200_000_000 + k as u64,
                class_bits: bits,
                data: [0, byte1, 0, 0, 0, 0, 0, 0],
            });
        }
        let cfg = config(&out, 1.0);
        record(&mut bus, &cfg, &|| false, &mut |_| {}).expect("records");
        let mut errors = Vec::new();
        for rec in lfd_log::LogReader::open(&out).expect("opens") {
            if let lfd_log::LogRecord::Json {
                channel,
                value,
                time_ns,
            } = rec.expect("record")
                && channel == lfd_log::CAN_ERROR_TOPIC
            {
                errors.push((time_ns, value));
            }
        }
        assert_eq!(errors.len(), 2, "{errors:?}");
        assert_eq!(errors[0].0, T0_NS + 200_000_000);
        assert_eq!(errors[0].1["iface"], 1);
        assert_eq!(errors[0].1["classes"][0], "bus_off");
        assert_eq!(errors[1].1["controller"][0], "tx_passive");
        let info = lfd_log::info(&out).expect("info");
        assert_eq!(info.can_errors.get("bus_off"), Some(&1));
        assert_eq!(info.can_errors.get("controller_tx_passive"), Some(&1));
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn integrator_reset_does_not_jump_the_pose() {
        let dir = temp_dir("reset");
        let out = dir.join("reset.mcap");
        let p = RobotProfile::rmp200();
        let mut frames = Vec::new();
        // 1 m forward over 100 cycles, a reset command, then counts restart
        // at 0 one cycle later and go on to another 0.5 m.
        let per_cycle = (0.01 * p.displacement_counts_per_m).round() as i32;
        let mut k = 0u32;
        let push_cycle = |frames: &mut Vec<_>, k: u32, fa: i32| {
            for (j, f) in status_cycle_frames(k as u16, fa, 0, (0, 0))
                .into_iter()
                .enumerate()
            {
                frames.push((T0_NS + u64::from(k) * 10 * MS + j as u64 * 50_000, 0, f, 0));
            }
        };
        for i in 0..=100 {
            push_cycle(&mut frames, k, i * per_cycle);
            k += 1;
        }
        let reset = lfd_rmp::encode_config(
            ConfigCommand::ResetIntegrators(lfd_rmp::IntegratorMask::ALL),
            lfd_rmp::MotionCommand::default(),
            &p,
        );
        frames.push((T0_NS + u64::from(k) * 10 * MS - 2 * MS, 0, reset, 0));
        push_cycle(&mut frames, k, 101 * per_cycle); // not yet reset
        k += 1;
        for i in 0..=50 {
            push_cycle(&mut frames, k, i * per_cycle);
            k += 1;
        }
        let mut bus = bus_from(frames, &["vcan0"]);
        let summary =
            record(&mut bus, &config(&out, 1.6), &|| false, &mut |_| {}).expect("records");
        let r = read_back(&out);
        let pose = r.status.last().expect("status").1.odom_pose;
        // 1.01 m before the reset (the late cycle moved too), 0.5 m after.
        let expected = (101.0 + 50.0) * per_cycle as f64 / p.displacement_counts_per_m;
        assert!((pose.x_m - expected).abs() < 0.02, "{pose:?} vs {expected}");
        assert_eq!(summary.stats.interfaces[0].odometry_rebases, 2);
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    /// A bus that fails after a number of frames, as an interface taken
    /// down would.
    struct FailingBus {
        inner: MemoryBus,
        frames_left: u32,
    }

    impl Bus for FailingBus {
        type Error = Error;

        fn ifaces(&self) -> &[String] {
            self.inner.ifaces()
        }
        fn now_ns(&mut self) -> u64 {
            self.inner.now_ns()
        }
        fn sleep_until_ns(&mut self, t_ns: u64) {
            self.inner.sleep_until_ns(t_ns)
        }
        fn send(&mut self, iface: usize, frame: &lfd_rmp::CanFrame) -> Result<(), Error> {
            self.inner.send(iface, frame).map_err(|e| Error::bus(&e))
        }
        fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Error> {
            if self.frames_left == 0 {
                return Err(Error::Poll {
                    source: std::io::Error::from_raw_os_error(libc::ENETDOWN),
                });
            }
            self.frames_left -= 1;
            self.inner.recv(timeout_ns).map_err(|e| Error::bus(&e))
        }
    }

    #[test]
    fn bus_error_still_finishes_the_log() {
        let dir = temp_dir("fail");
        let out = dir.join("fail.mcap");
        let mut frames = Vec::new();
        queue_cycles(&mut frames, 0, T0_NS, 100, &[], false);
        let mut bus = FailingBus {
            inner: bus_from(frames, &["vcan0"]),
            frames_left: 400,
        };
        let summary =
            record(&mut bus, &config(&out, 10.0), &|| false, &mut |_| {}).expect("records");
        assert!(
            matches!(summary.end, RecordEnd::BusError(ref e) if e.contains("poll")),
            "{:?}",
            summary.end
        );
        let r = read_back(&out);
        assert_eq!(r.can.len(), 400);
        assert!(
            r.episodes[1]
                .reason
                .as_deref()
                .is_some_and(|s| s.starts_with("bus error"))
        );
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn refuses_to_overwrite_a_partial() {
        let dir = temp_dir("partial");
        let out = dir.join("x.mcap");
        std::fs::write(dir.join("x.mcap.partial"), b"crashed").expect("write");
        let mut bus = MemoryBus::new(&["vcan0"], T0_NS);
        let e = record(&mut bus, &config(&out, 1.0), &|| false, &mut |_| {})
            .expect_err("partial exists");
        assert!(e.to_string().contains("x.mcap"), "{e}");
        assert_eq!(
            std::fs::read(dir.join("x.mcap.partial")).expect("read"),
            b"crashed"
        );
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    /// With the Foxglove channels on (as `lfd-record` runs), the log carries
    /// them, every message valid against Foxglove's schemas: one pose,
    /// transform and speeds record per status cycle of the first interface
    /// (the second interface's cycles are not derived), the commanded speeds
    /// of the last 0x413, the goal, the episode's start and stop; and
    /// `lfd log foxglove` on the same recording made without them writes the
    /// same messages.
    #[test]
    fn the_recorder_writes_the_foxglove_channels_and_a_rebuild_matches_them() {
        let dir = temp_dir("foxglove");
        let traffic = || {
            let mut frames = Vec::new();
            let t0 = T0_NS + 5 * MS;
            queue_cycles(&mut frames, 0, t0, 200, &[], false);
            queue_cycles(&mut frames, 1, t0 + MS, 50, &[], false);
            for k in 0..60u64 {
                let c = MotionCounts {
                    velocity_counts: 100 + k as i16,
                    turn_counts: 20,
                    config_id: 0,
                    config_param: 0,
                };
                frames.push((t0 + 3 * MS + k * 33_333_333, 0, c.to_frame(), 0));
            }
            bus_from(frames, &["vcan0", "vcan1"])
        };
        let live = dir.join("live.mcap");
        let cfg = RecordConfig {
            writer: WriterOptions::with_foxglove(),
            ..config(&live, 2.1)
        };
        let summary = record(&mut traffic(), &cfg, &|| false, &mut |_| {}).expect("records");
        assert_eq!(summary.stats.interfaces[0].cycles.cycles, 200);
        let got =
            lfd_testkit::foxglove::check_foxglove_channels(LogReader::open(&live).expect("opens"));
        let r = read_back(&live);
        let iface0 = r.status.iter().filter(|(_, s)| s.iface == 0).count();
        assert_eq!(iface0, 200);
        for topic in [
            lfd_log::foxglove::POSE_TOPIC,
            lfd_log::foxglove::TRANSFORM_TOPIC,
            lfd_log::foxglove::SPEEDS_TOPIC,
        ] {
            assert_eq!(got[topic].len(), iface0, "{topic}");
        }
        let last_pose = r
            .status
            .iter()
            .rev()
            .find(|(_, s)| s.iface == 0)
            .expect("a pose");
        let last_tf = got[lfd_log::foxglove::TRANSFORM_TOPIC].last().expect("tf");
        assert_eq!(
            last_tf["translation"]["x"].as_f64(),
            Some(last_pose.1.odom_pose.x_m)
        );
        let last_cmd = r.teleop.last().expect("a command");
        let last_speeds = got[lfd_log::foxglove::SPEEDS_TOPIC].last().expect("speeds");
        assert_eq!(
            last_speeds["commanded_velocity_mps"].as_f64(),
            Some(last_cmd.1.velocity_mps)
        );
        let logs: Vec<&str> = got[lfd_log::foxglove::LOG_TOPIC]
            .iter()
            .filter_map(|m| m["message"].as_str())
            .collect();
        assert_eq!(logs.len(), 2, "{logs:?}");
        assert!(
            logs[0].starts_with("episode 7 start: demonstration of reach"),
            "{logs:?}"
        );
        assert!(logs[1].contains("ended by duration"), "{logs:?}");
        let scene = &got[lfd_log::foxglove::SCENE_TOPIC];
        assert_eq!(scene[0]["entities"][0]["id"], "goal/7");
        assert!(
            scene.len() >= 3,
            "goal and two seconds of track: {}",
            scene.len()
        );

        // The same recording without the channels, rebuilt.
        let old = dir.join("old.mcap");
        record(&mut traffic(), &config(&old, 2.1), &|| false, &mut |_| {}).expect("records");
        assert_eq!(read_back(&old).foxglove, 0);
        let rebuilt = dir.join("rebuilt.mcap");
        lfd_log::foxglove::rebuild_foxglove(&old, &rebuilt).expect("rebuilds");
        let again = lfd_testkit::foxglove::check_foxglove_channels(
            LogReader::open(&rebuilt).expect("opens"),
        );
        assert_eq!(again, got);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
