//! The loop of `lfd-teleop`: inputs (keyboard or script) through
//! [`IncrementalTeleop`] to 0x413 frames on a fixed absolute schedule.
//!
//! Timing: the RMP wants a motion command no more often than every 10 ms and
//! no less often than every 300 ms (it stops about 400 ms after the last).
//! The loop sends at `rate_hz` (20-50 Hz) on an absolute schedule, so it does
//! not drift; when it falls behind (the process was descheduled) it resumes
//! one period after the late send rather than catching up in a burst, so two
//! frames are never closer than 10 ms. Gaps longer than 1.5 periods are
//! counted as late sends and the longest gap is reported.
//!
//! Every exit path that still has a bus sends one zero-motion frame last: the
//! script's `end`, `q` on the keyboard, `--duration-s`, SIGINT and SIGTERM.
//!
//! Beside a running `lfd-run` ([`TeacherConfig`]: `--standby`, or
//! `--deadman`) the loop sends no motion at all until it has taken over:
//! the takeover key sends [`TeacherRequest::TakeOver`] (again every 200 ms,
//! for at most 1 s), and only after the runtime's
//! [`RuntimeNotice::TakenOver`] (the runtime has sent its last command)
//! does it send 0x413, from a zero setpoint and at least 10 ms after that
//! notice. Handing back (the same key) sends a zero command, then, 10 ms
//! later, [`TeacherRequest::HandBack`], and no more motion; ending the
//! episode (`e`, or quitting or a signal while driving) sends the zero
//! command and then [`TeacherRequest::EndEpisode`]. So the two senders
//! never command at once. An exit that never drove sends no 0x413 (the
//! runtime may be driving). In dead-man mode the loop sends the heartbeat
//! ([`lfd_control::teacher::heartbeat_frame`]) at every tick while the
//! enable key is held, and one release when it no longer is.

use lfd_control::teacher::{RuntimeNotice, TeacherRequest, heartbeat_frame};
use lfd_rmp::{
    CanFrame, IncrementalTeleop, MotionCommand, RobotProfile, TeleopError, TeleopInput,
    TeleopScript, encode_motion,
};
use serde::Serialize;

use crate::Error;
use crate::bus::Bus;
use crate::keyboard::{Key, KeyDecoder, RawTerminal};

/// A teacher's key beside a running `lfd-run` (keyboard `t`, `e`, `g`;
/// script `takeover`, `handback`, `end-episode`, `deadman down|up`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TeacherInput {
    /// Take over when standing by, hand back when driving (keyboard `t`).
    Toggle,
    /// Take over (scripts).
    TakeOver,
    /// Hand back (scripts).
    HandBack,
    /// End the run's episode (keyboard `e`).
    EndEpisode,
    /// One press of the dead-man's enable key (keyboard `g`, auto-repeated
    /// while held; see [`EnableKey`]).
    EnablePress,
    /// The enable key down or up (scripts).
    Enable(bool),
}

/// How long one press of the enable key counts as held (ns): a terminal
/// reports presses, not releases, and starts repeating a held key only
/// after its auto-repeat delay (typically 250-660 ms).
pub const ENABLE_FIRST_PRESS_NS: u64 = 700_000_000;
/// How long a repeated press counts as held (ns): auto-repeat sends one
/// every 25-50 ms, so a release is seen within this.
pub const ENABLE_REPEAT_NS: u64 = 150_000_000;

/// The dead-man's enable key, from presses (keyboard) or explicit states
/// (scripts). A press within [`ENABLE_FIRST_PRESS_NS`] of the previous one
/// is a repeat and holds for [`ENABLE_REPEAT_NS`]; a first press holds for
/// [`ENABLE_FIRST_PRESS_NS`]. So a release is noticed within 150 ms once
/// the key repeats, and within 0.7 s after a single tap.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EnableKey {
    last_press_ns: Option<u64>,
    held_until_ns: u64,
    explicit: Option<bool>,
}

impl EnableKey {
    /// One press at `now_ns`.
    pub fn press(&mut self, now_ns: u64) {
        let repeat = self
            .last_press_ns
            .is_some_and(|t| now_ns.saturating_sub(t) < ENABLE_FIRST_PRESS_NS);
        let hold = if repeat {
            ENABLE_REPEAT_NS
        } else {
            ENABLE_FIRST_PRESS_NS
        };
        self.held_until_ns = now_ns.saturating_add(hold);
        self.last_press_ns = Some(now_ns);
        self.explicit = None;
    }

    /// The key is down (`true`) or up, until told otherwise.
    pub fn set(&mut self, held: bool) {
        self.explicit = Some(held);
    }

    /// Whether the key counts as held at `now_ns`.
    pub fn is_held(&self, now_ns: u64) -> bool {
        self.explicit.unwrap_or(now_ns < self.held_until_ns)
    }
}

/// The teacher's verbs a teleop script may hold besides `key`, `set` and
/// `end`.
const TEACHER_VERBS: [&str; 4] = ["takeover", "handback", "end-episode", "deadman"];

/// Parses a teleop script that may also hold the teacher's lines
/// (`T takeover`, `T handback`, `T end-episode`, `T deadman down|up`):
/// those are taken out (their line numbers kept for messages) and the rest
/// is an ordinary [`TeleopScript`].
pub fn parse_teacher_script(
    text: &str,
    source_name: &str,
) -> Result<(TeleopScript, Vec<(u64, TeacherInput)>), Error> {
    let mut rest = String::with_capacity(text.len());
    let mut teacher: Vec<(u64, TeacherInput)> = Vec::new();
    for (idx, raw_line) in text.lines().enumerate() {
        let content = raw_line.split('#').next().unwrap_or("");
        let words: Vec<&str> = content.split_whitespace().collect();
        let is_teacher = words.get(1).is_some_and(|w| TEACHER_VERBS.contains(w));
        if !is_teacher {
            rest.push_str(raw_line);
            rest.push('\n');
            continue;
        }
        rest.push('\n');
        let err = |message: String| TeleopError::Script {
            source_name: source_name.to_string(),
            line: idx + 1,
            message,
        };
        let t_s: f64 = words[0]
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && (0.0..=1.0e6).contains(t))
            .ok_or_else(|| err(format!("`{}` is not a time in seconds", words[0])))?;
        let input = match (words[1], words.get(2).copied(), words.len()) {
            ("takeover", None, 2) => TeacherInput::TakeOver,
            ("handback", None, 2) => TeacherInput::HandBack,
            ("end-episode", None, 2) => TeacherInput::EndEpisode,
            ("deadman", Some("down"), 3) => TeacherInput::Enable(true),
            ("deadman", Some("up"), 3) => TeacherInput::Enable(false),
            ("deadman", _, _) => return Err(err("`deadman` needs down|up".into()).into()),
            (verb, _, _) => return Err(err(format!("`{verb}` takes no argument")).into()),
        };
        let offset_ns = (t_s * 1e9).round() as u64;
        if teacher.last().is_some_and(|(t, _)| offset_ns < *t) {
            return Err(err(format!(
                "time {} s is earlier than the previous teacher line",
                words[0]
            ))
            .into());
        }
        teacher.push((offset_ns, input));
    }
    Ok((TeleopScript::parse(&rest, source_name)?, teacher))
}

/// Lowest accepted send rate (Hz): 50 ms between commands.
pub const MIN_RATE_HZ: f64 = 20.0;
/// Highest accepted send rate (Hz): 20 ms between commands.
pub const MAX_RATE_HZ: f64 = 50.0;
pub use lfd_rmp::MIN_COMMAND_GAP_NS;

/// Where the teacher's inputs come from.
pub trait InputSource {
    /// Appends the inputs that arrived by `elapsed_ns` (from the start of the
    /// loop) to `out`.
    fn poll(&mut self, elapsed_ns: u64, out: &mut Vec<TeleopInput>) -> Result<(), Error>;
    /// Whether this is a person at a keyboard (the loop then reports an end
    /// as a quit rather than a script end).
    fn is_interactive(&self) -> bool {
        false
    }
    /// Appends the teacher's inputs that arrived by `elapsed_ns` (asked
    /// right after [`InputSource::poll`]). None by default.
    fn poll_teacher(&mut self, elapsed_ns: u64, out: &mut Vec<TeacherInput>) {
        let _ = (elapsed_ns, out);
    }
}

/// A parsed script played against the loop's clock.
#[derive(Debug, Clone)]
pub struct ScriptSource {
    script: TeleopScript,
    cursor: usize,
    teacher: Vec<(u64, TeacherInput)>,
    teacher_cursor: usize,
}

impl ScriptSource {
    /// Plays `script` from its first event.
    pub fn new(script: TeleopScript) -> Self {
        Self::with_teacher(script, Vec::new())
    }

    /// Plays `script` and the teacher's lines of [`parse_teacher_script`].
    pub fn with_teacher(script: TeleopScript, teacher: Vec<(u64, TeacherInput)>) -> Self {
        Self {
            script,
            cursor: 0,
            teacher,
            teacher_cursor: 0,
        }
    }
}

impl InputSource for ScriptSource {
    fn poll(&mut self, elapsed_ns: u64, out: &mut Vec<TeleopInput>) -> Result<(), Error> {
        out.extend(
            self.script
                .due(&mut self.cursor, elapsed_ns)
                .iter()
                .map(|e| e.input),
        );
        Ok(())
    }

    fn poll_teacher(&mut self, elapsed_ns: u64, out: &mut Vec<TeacherInput>) {
        while let Some((t, input)) = self.teacher.get(self.teacher_cursor)
            && *t <= elapsed_ns
        {
            out.push(*input);
            self.teacher_cursor += 1;
        }
    }
}

/// The terminal's keys, read without waiting at each tick.
#[derive(Debug)]
pub struct KeyboardSource {
    terminal: RawTerminal,
    decoder: KeyDecoder,
    buf: [u8; 64],
    keys: Vec<Key>,
    teacher: Vec<TeacherInput>,
}

impl KeyboardSource {
    /// Takes over standard input (restored when this is dropped).
    pub fn stdin() -> Result<Self, Error> {
        Ok(Self {
            terminal: RawTerminal::stdin()?,
            decoder: KeyDecoder::new(),
            buf: [0; 64],
            keys: Vec::new(),
            teacher: Vec::new(),
        })
    }
}

impl InputSource for KeyboardSource {
    fn poll(&mut self, _elapsed_ns: u64, out: &mut Vec<TeleopInput>) -> Result<(), Error> {
        loop {
            let n = self.terminal.read_available(&mut self.buf)?;
            if n == 0 {
                return Ok(());
            }
            self.keys.clear();
            self.decoder.feed_keys(&self.buf[..n], &mut self.keys);
            for k in &self.keys {
                match *k {
                    Key::Teleop(i) => out.push(i),
                    Key::Teacher(t) => self.teacher.push(t),
                }
            }
        }
    }

    fn is_interactive(&self) -> bool {
        true
    }

    fn poll_teacher(&mut self, _elapsed_ns: u64, out: &mut Vec<TeacherInput>) {
        out.append(&mut self.teacher);
    }
}

/// How the loop is run.
#[derive(Debug, Clone)]
pub struct TeleopConfig {
    /// Interface index on the bus to send on.
    pub iface: usize,
    /// Send rate (Hz), within [`MIN_RATE_HZ`]..=[`MAX_RATE_HZ`].
    pub rate_hz: f64,
    /// Stop after this long (ns), if set.
    pub duration_ns: Option<u64>,
    /// Command scales for encoding.
    pub profile: RobotProfile,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TeleopEnd {
    /// The script reached `end`.
    ScriptEnd,
    /// The person pressed `q`.
    Quit,
    /// `--duration-s` elapsed.
    Duration,
    /// SIGINT or SIGTERM.
    Signal,
    /// Reading the inputs or sending failed (returned as an error after
    /// the zero command was attempted).
    Error,
}

/// What the loop did: printed at exit and written by `--summary-out`, so a
/// test can compare the count with the recorder's log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TeleopSummary {
    /// Interface sent on.
    pub iface: String,
    /// Every 0x413 frame sent, including the final zero-motion frame.
    pub frames_sent: u64,
    /// Of those, frames with non-zero motion.
    pub moving_frames: u64,
    /// Time from the first to the last frame (s).
    pub duration_s: f64,
    /// Configured rate (Hz).
    pub rate_hz: f64,
    /// Achieved mean rate over the run (Hz).
    pub achieved_rate_hz: f64,
    /// Longest gap between two consecutive frames (ms).
    pub max_gap_ms: f64,
    /// Gaps longer than 1.5 periods (the loop fell behind).
    pub late_sends: u64,
    /// Gaps over the protocol's 300 ms: the robot may have started to stop.
    pub gaps_over_protocol_window: u64,
    /// Why it ended.
    pub end: TeleopEnd,
    /// Takeovers the runtime acknowledged (beside `lfd-run`).
    pub takeovers: u64,
    /// Takeover, handback and end requests sent (retries included).
    pub teacher_requests_sent: u64,
    /// Dead-man heartbeats sent (releases included).
    pub heartbeats_sent: u64,
}

/// Checks a send rate against the accepted range.
pub fn validate_rate_hz(rate_hz: f64) -> Result<(), Error> {
    if rate_hz.is_finite() && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate_hz) {
        Ok(())
    } else {
        Err(Error::InvalidArgument {
            arg: "--rate-hz",
            value: rate_hz.to_string(),
            reason: "must be between 20 and 50 Hz (the RMP wants a command every 10-300 ms)",
        })
    }
}

struct SendStats {
    frames_sent: u64,
    moving_frames: u64,
    first_ns: Option<u64>,
    last_ns: Option<u64>,
    max_gap_ns: u64,
    late_sends: u64,
    gaps_over_window: u64,
    late_threshold_ns: u64,
}

impl SendStats {
    fn record(&mut self, now_ns: u64, cmd: MotionCommand, profile: &RobotProfile) {
        if let Some(last) = self.last_ns {
            let gap = now_ns.saturating_sub(last);
            self.max_gap_ns = self.max_gap_ns.max(gap);
            self.late_sends += u64::from(gap > self.late_threshold_ns);
            self.gaps_over_window += u64::from(gap > 300_000_000);
        }
        self.first_ns.get_or_insert(now_ns);
        self.last_ns = Some(now_ns);
        self.frames_sent += 1;
        let (v, w) = lfd_rmp::motion_counts(cmd, profile);
        self.moving_frames += u64::from(v != 0 || w != 0);
    }
}

/// Runs the teleoperation loop until the source ends, the duration elapses
/// or `stop` returns true, then sends one zero-motion frame. `on_setpoint` is
/// called with each new setpoint (for the keyboard display).
pub fn drive<B: Bus, S: InputSource + ?Sized>(
    bus: &mut B,
    source: &mut S,
    teleop: &mut IncrementalTeleop,
    cfg: &TeleopConfig,
    stop: &dyn Fn() -> bool,
    on_setpoint: &mut dyn FnMut(MotionCommand),
) -> Result<TeleopSummary, Error> {
    drive_with_teacher(
        bus,
        source,
        teleop,
        cfg,
        TeacherConfig::default(),
        stop,
        on_setpoint,
        &mut |_| {},
    )
}

/// How `lfd-teleop` works beside a running `lfd-run` (see the module
/// documentation). Both off: plain teleoperation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TeacherConfig {
    /// Send no motion until a takeover was acknowledged (`--standby`).
    pub standby: bool,
    /// Send the dead-man heartbeat while the enable key is held
    /// (`--deadman`; implies `standby`).
    pub deadman: bool,
}

impl TeacherConfig {
    /// Whether the loop runs beside `lfd-run` (standby or dead-man).
    pub fn beside_run(self) -> bool {
        self.standby || self.deadman
    }
}

/// Where a teleop beside `lfd-run` stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    /// The runtime drives (or nothing does); no 0x413 from here.
    Standby,
    /// A takeover was asked for; no 0x413 until the notice.
    Requesting,
    /// The teacher drives.
    Driving,
    /// The teacher sent its last command and handed back (or ended the
    /// episode); waiting for the notice.
    HandingBack,
}

/// A request is sent again this often until answered (ns).
const REQUEST_RETRY_NS: u64 = 200_000_000;
/// A request not answered within this is given up (ns).
const REQUEST_GIVE_UP_NS: u64 = 1_000_000_000;

/// A request in flight: what, first sent, last sent.
type Pending = Option<(TeacherRequest, u64, u64)>;

fn send_frame<B: Bus>(bus: &mut B, iface: usize, frame: &CanFrame) -> Result<(), Error> {
    bus.send(iface, frame).map_err(|e| Error::bus(&e))
}

/// [`drive`] with the teacher's features: beside `lfd-run`, the takeover
/// handshake and the dead-man heartbeat. `on_teacher` is told each change
/// of role in words (for the keyboard display).
#[allow(clippy::too_many_arguments)]
pub fn drive_with_teacher<B: Bus, S: InputSource + ?Sized>(
    bus: &mut B,
    source: &mut S,
    teleop: &mut IncrementalTeleop,
    cfg: &TeleopConfig,
    teacher: TeacherConfig,
    stop: &dyn Fn() -> bool,
    on_setpoint: &mut dyn FnMut(MotionCommand),
    on_teacher: &mut dyn FnMut(&str),
) -> Result<TeleopSummary, Error> {
    validate_rate_hz(cfg.rate_hz)?;
    let iface_name = bus
        .ifaces()
        .get(cfg.iface)
        .cloned()
        .ok_or(Error::NoSuchIfaceIndex {
            index: cfg.iface,
            count: bus.ifaces().len(),
        })?;
    let period_ns = (1e9 / cfg.rate_hz).round() as u64;
    let mut stats = SendStats {
        frames_sent: 0,
        moving_frames: 0,
        first_ns: None,
        last_ns: None,
        max_gap_ns: 0,
        late_sends: 0,
        gaps_over_window: 0,
        late_threshold_ns: period_ns + period_ns / 2,
    };
    let beside_run = teacher.beside_run();
    let mut role = if beside_run {
        Role::Standby
    } else {
        Role::Driving
    };
    let mut pending: Pending = None;
    let mut earliest_command_ns = 0u64;
    let mut enable = EnableKey::default();
    let mut enable_reported = false;
    let mut counts = TeacherCounts::default();
    let start_ns = bus.now_ns();
    let mut next_ns = start_ns;
    let mut inputs = Vec::with_capacity(16);
    let mut teacher_inputs = Vec::with_capacity(4);
    let mut shown = None;
    // An input or send failure still ends with the zero command (best
    // effort), then is returned.
    let mut failure: Option<Error> = None;
    let end = loop {
        if stop() {
            break TeleopEnd::Signal;
        }
        let now_ns = bus.now_ns();
        let elapsed_ns = now_ns.saturating_sub(start_ns);
        if cfg.duration_ns.is_some_and(|d| elapsed_ns >= d) {
            break TeleopEnd::Duration;
        }
        inputs.clear();
        if let Err(e) = source.poll(elapsed_ns, &mut inputs) {
            failure = Some(e);
            break TeleopEnd::Error;
        }
        teacher_inputs.clear();
        source.poll_teacher(elapsed_ns, &mut teacher_inputs);
        let mut ended = false;
        for &input in &inputs {
            if !teleop.apply(input) {
                ended = true;
                break;
            }
        }
        if ended {
            break if source.is_interactive() {
                TeleopEnd::Quit
            } else {
                TeleopEnd::ScriptEnd
            };
        }
        if beside_run {
            let step = TeacherStep {
                cfg,
                teacher,
                now_ns,
            };
            if let Err(e) = step.run(
                bus,
                teleop,
                &teacher_inputs,
                &mut role,
                &mut pending,
                &mut enable,
                &mut enable_reported,
                &mut stats,
                &mut counts,
                on_teacher,
            ) {
                failure = Some(e);
                break TeleopEnd::Error;
            }
        }
        if role == Role::Driving {
            let cmd = teleop.setpoint();
            if shown != Some(cmd) {
                on_setpoint(cmd);
                shown = Some(cmd);
            }
            let now_ns = bus.now_ns();
            if now_ns >= earliest_command_ns {
                if let Err(e) = bus.send(cfg.iface, &encode_motion(cmd, &cfg.profile)) {
                    failure = Some(Error::bus(&e));
                    break TeleopEnd::Error;
                }
                stats.record(now_ns, cmd, &cfg.profile);
            }
        }
        next_ns += period_ns;
        let now_ns = bus.now_ns();
        if next_ns < now_ns + MIN_COMMAND_GAP_NS {
            // Fell behind: resume the schedule from now instead of bursting.
            next_ns = now_ns + period_ns;
        }
        if !beside_run {
            bus.sleep_until_ns(next_ns);
            continue;
        }
        // Beside lfd-run: wait for the runtime's notices until the next tick.
        loop {
            let now_ns = bus.now_ns();
            if now_ns >= next_ns {
                break;
            }
            let frame = match bus.recv(next_ns - now_ns) {
                Ok(Some(f)) => f,
                Ok(None) => continue,
                Err(e) => {
                    failure = Some(Error::bus(&e));
                    break;
                }
            };
            let Some(notice) = RuntimeNotice::decode(&frame.frame) else {
                continue;
            };
            match (notice, role) {
                (RuntimeNotice::TakenOver, Role::Requesting) => {
                    role = Role::Driving;
                    pending = None;
                    counts.takeovers += 1;
                    // From standstill, and 10 ms after the runtime's last
                    // command (sent just before its notice).
                    teleop.stop();
                    earliest_command_ns = bus.now_ns() + MIN_COMMAND_GAP_NS;
                    on_teacher("you drive (t hands back, e ends the episode)");
                }
                (RuntimeNotice::HandedBack, Role::HandingBack) => {
                    role = Role::Standby;
                    pending = None;
                    on_teacher("lfd-run drives (t takes over)");
                }
                (RuntimeNotice::Ended, Role::Requesting | Role::HandingBack) => {
                    role = Role::Standby;
                    pending = None;
                    on_teacher("the run's episode has ended");
                }
                (RuntimeNotice::Ended, Role::Driving) => {
                    on_teacher("the run's episode has ended; you still drive");
                }
                _ => {}
            }
        }
        if failure.is_some() {
            break TeleopEnd::Error;
        }
    };
    // The last word is always "stop" when this loop commanded. Keep the
    // 10 ms minimum gap to the previous command.
    let driving = role == Role::Driving;
    let mut zero_sent = Ok(());
    if driving {
        teleop.stop();
        let cmd = teleop.setpoint();
        if let Some(last) = stats.last_ns {
            let earliest = last + MIN_COMMAND_GAP_NS;
            if bus.now_ns() < earliest {
                bus.sleep_until_ns(earliest);
            }
        }
        if shown != Some(cmd) {
            on_setpoint(cmd);
        }
        let now_ns = bus.now_ns();
        zero_sent = send_frame(bus, cfg.iface, &encode_motion(cmd, &cfg.profile));
        if zero_sent.is_ok() {
            stats.record(now_ns, cmd, &cfg.profile);
        }
        if beside_run && zero_sent.is_ok() {
            // Quitting while driving ends the run's episode: the policy
            // must not resume behind a teacher who left.
            let t = bus.now_ns() + MIN_COMMAND_GAP_NS;
            bus.sleep_until_ns(t);
            if send_frame(bus, cfg.iface, &TeacherRequest::EndEpisode.to_frame()).is_ok() {
                counts.requests_sent += 1;
            }
        }
    }
    if teacher.deadman
        && enable_reported
        && send_frame(bus, cfg.iface, &heartbeat_frame(false)).is_ok()
    {
        counts.heartbeats_sent += 1;
    }
    if let Some(e) = failure {
        return Err(e);
    }
    zero_sent?;

    let span_ns = match (stats.first_ns, stats.last_ns) {
        (Some(a), Some(b)) => b.saturating_sub(a),
        _ => 0,
    };
    let duration_s = span_ns as f64 / 1e9;
    Ok(TeleopSummary {
        iface: iface_name,
        frames_sent: stats.frames_sent,
        moving_frames: stats.moving_frames,
        duration_s,
        rate_hz: cfg.rate_hz,
        achieved_rate_hz: if stats.frames_sent > 1 && span_ns > 0 {
            (stats.frames_sent - 1) as f64 / duration_s
        } else {
            0.0
        },
        max_gap_ms: stats.max_gap_ns as f64 / 1e6,
        late_sends: stats.late_sends,
        gaps_over_protocol_window: stats.gaps_over_window,
        end,
        takeovers: counts.takeovers,
        teacher_requests_sent: counts.requests_sent,
        heartbeats_sent: counts.heartbeats_sent,
    })
}

/// What a teleop beside `lfd-run` sent besides motion.
#[derive(Debug, Clone, Copy, Default)]
struct TeacherCounts {
    takeovers: u64,
    requests_sent: u64,
    heartbeats_sent: u64,
}

/// One tick's teacher work: the teacher's inputs, request retries, the
/// heartbeat.
struct TeacherStep<'a> {
    cfg: &'a TeleopConfig,
    teacher: TeacherConfig,
    now_ns: u64,
}

impl TeacherStep<'_> {
    #[allow(clippy::too_many_arguments)]
    fn run<B: Bus>(
        &self,
        bus: &mut B,
        teleop: &mut IncrementalTeleop,
        inputs: &[TeacherInput],
        role: &mut Role,
        pending: &mut Pending,
        enable: &mut EnableKey,
        enable_reported: &mut bool,
        stats: &mut SendStats,
        counts: &mut TeacherCounts,
        on_teacher: &mut dyn FnMut(&str),
    ) -> Result<(), Error> {
        let iface = self.cfg.iface;
        let now_ns = self.now_ns;
        let mut request = |bus: &mut B, r: TeacherRequest, pending: &mut Pending| {
            *pending = Some((r, now_ns, now_ns));
            counts.requests_sent += 1;
            send_frame(bus, iface, &r.to_frame())
        };
        for &input in inputs {
            match (input, *role) {
                (TeacherInput::Toggle | TeacherInput::TakeOver, Role::Standby) => {
                    *role = Role::Requesting;
                    request(bus, TeacherRequest::TakeOver, pending)?;
                    on_teacher("asking lfd-run to hand over...");
                }
                (TeacherInput::Toggle | TeacherInput::HandBack, Role::Driving) => {
                    self.last_command(bus, teleop, stats)?;
                    *role = Role::HandingBack;
                    request(bus, TeacherRequest::HandBack, pending)?;
                    on_teacher("handing back...");
                }
                (TeacherInput::EndEpisode, Role::Driving | Role::Standby) => {
                    if *role == Role::Driving {
                        self.last_command(bus, teleop, stats)?;
                    }
                    *role = Role::HandingBack;
                    request(bus, TeacherRequest::EndEpisode, pending)?;
                    on_teacher("ending the run's episode...");
                }
                (TeacherInput::EnablePress, _) => enable.press(now_ns),
                (TeacherInput::Enable(held), _) => enable.set(held),
                _ => {}
            }
        }
        if let Some((r, first_ns, last_ns)) = *pending {
            if now_ns.saturating_sub(first_ns) >= REQUEST_GIVE_UP_NS {
                *pending = None;
                *role = Role::Standby;
                on_teacher("no answer from lfd-run on this bus");
            } else if now_ns.saturating_sub(last_ns) >= REQUEST_RETRY_NS {
                *pending = Some((r, first_ns, now_ns));
                counts.requests_sent += 1;
                send_frame(bus, iface, &r.to_frame())?;
            }
        }
        if self.teacher.deadman {
            let held = enable.is_held(now_ns);
            if held || *enable_reported {
                send_frame(bus, iface, &heartbeat_frame(held))?;
                counts.heartbeats_sent += 1;
            }
            *enable_reported = held;
        }
        Ok(())
    }

    /// The teacher's last command before a handback or an end: zero, 10 ms
    /// after the previous command, then 10 ms of silence, so the runtime's
    /// next command keeps the protocol's minimum gap.
    fn last_command<B: Bus>(
        &self,
        bus: &mut B,
        teleop: &mut IncrementalTeleop,
        stats: &mut SendStats,
    ) -> Result<(), Error> {
        teleop.stop();
        let cmd = teleop.setpoint();
        if let Some(last) = stats.last_ns {
            bus.sleep_until_ns(last + MIN_COMMAND_GAP_NS);
        }
        let t = bus.now_ns();
        send_frame(bus, self.cfg.iface, &encode_motion(cmd, &self.cfg.profile))?;
        stats.record(t, cmd, &self.cfg.profile);
        bus.sleep_until_ns(t + MIN_COMMAND_GAP_NS);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::MemoryBus;
    use lfd_rmp::{MotionCounts, RmpMessage, TeleopIncrements, decode};
    use std::cell::Cell;

    const T0_NS: u64 = 1_700_000_000_000_000_000;

    fn cfg(rate_hz: f64, duration_s: Option<f64>) -> TeleopConfig {
        TeleopConfig {
            iface: 0,
            rate_hz,
            duration_ns: duration_s.map(|d| (d * 1e9) as u64),
            profile: RobotProfile::rmp200(),
        }
    }

    fn teleop() -> IncrementalTeleop {
        IncrementalTeleop::for_profile(&RobotProfile::rmp200(), TeleopIncrements::default())
            .expect("valid")
    }

    fn counts(f: &lfd_rmp::CanFrame) -> MotionCounts {
        match decode(f, &RobotProfile::rmp200()) {
            Ok(RmpMessage::Command(c)) => c,
            other => panic!("not a command: {other:?}"),
        }
    }

    fn run_script(text: &str, c: &TeleopConfig) -> (TeleopSummary, MemoryBus) {
        let script = TeleopScript::parse(text, "test.txt").expect("parses");
        let mut bus = MemoryBus::new(&["vcan0"], T0_NS);
        let mut shown = Vec::new();
        let summary = drive(
            &mut bus,
            &mut ScriptSource::new(script),
            &mut teleop(),
            c,
            &|| false,
            &mut |s| shown.push(s),
        )
        .expect("drives");
        (summary, bus)
    }

    #[test]
    fn script_runs_on_schedule_and_ends_with_zero() {
        let (s, bus) = run_script(
            "0 key up\n0 key up\n1 key left\n2 set 0.5 -0.2\n3 end\n",
            &cfg(30.0, None),
        );
        assert_eq!(s.end, TeleopEnd::ScriptEnd);
        // Ticks every 33_333_333 ns from 0 before the end at 3 s: k = 0..=90
        // (the last at 2.99999997 s), plus the zero.
        assert_eq!(s.frames_sent, 92);
        assert_eq!(bus.sent.len() as u64, s.frames_sent);
        assert_eq!(s.moving_frames, 91);
        assert_eq!(s.late_sends, 0);
        assert!((s.max_gap_ms - 33.333).abs() < 0.01, "{s:?}");
        let first = counts(&bus.sent[0].2);
        assert_eq!(first.velocity_counts, 33); // 0.10 m/s * 328.8
        // Tick 30 is at 0.99999999 s, so tick 31 is the first after the event.
        let at_1s = counts(&bus.sent[31].2);
        assert_eq!((at_1s.velocity_counts, at_1s.turn_counts), (33, 45));
        let at_2s = counts(&bus.sent[61].2);
        assert_eq!((at_2s.velocity_counts, at_2s.turn_counts), (164, -89));
        let last = bus.sent.last().expect("frames");
        assert_eq!(counts(&last.2), MotionCounts::default());
        // Gaps always inside the protocol window.
        for w in bus.sent.windows(2) {
            let gap = w[1].1 - w[0].1;
            assert!((MIN_COMMAND_GAP_NS..=300_000_000).contains(&gap), "{gap}");
        }
    }

    #[test]
    fn duration_and_signal_stop_with_zero() {
        let (s, bus) = run_script("0 set 0.3 0\n", &cfg(20.0, Some(1.0)));
        assert_eq!(s.end, TeleopEnd::Duration);
        assert_eq!(s.frames_sent, 21);
        assert_eq!(counts(&bus.sent[20].2), MotionCounts::default());

        let script = TeleopScript::parse("0 set 0.3 0\n", "s").expect("parses");
        let mut bus = MemoryBus::new(&["vcan0"], T0_NS);
        let calls = Cell::new(0);
        let stop = || {
            calls.set(calls.get() + 1);
            calls.get() > 5
        };
        let s = drive(
            &mut bus,
            &mut ScriptSource::new(script),
            &mut teleop(),
            &cfg(50.0, None),
            &stop,
            &mut |_| {},
        )
        .expect("drives");
        assert_eq!(s.end, TeleopEnd::Signal);
        assert_eq!(s.frames_sent, 6);
        assert_eq!(s.moving_frames, 5);
    }

    /// A bus whose sleeps overshoot once, as a descheduled process would.
    struct StallingBus {
        inner: MemoryBus,
        stall_at_send: usize,
    }

    impl Bus for StallingBus {
        type Error = crate::bus::MemoryBusError;

        fn ifaces(&self) -> &[String] {
            self.inner.ifaces()
        }
        fn now_ns(&mut self) -> u64 {
            self.inner.now_ns()
        }
        fn sleep_until_ns(&mut self, t_ns: u64) {
            let extra = if self.inner.sent.len() == self.stall_at_send {
                200_000_000
            } else {
                0
            };
            self.inner.sleep_until_ns(t_ns + extra);
        }
        fn send(&mut self, iface: usize, frame: &lfd_rmp::CanFrame) -> Result<(), Self::Error> {
            self.inner.send(iface, frame)
        }
        fn recv(&mut self, timeout_ns: u64) -> Result<Option<crate::bus::BusFrame>, Self::Error> {
            self.inner.recv(timeout_ns)
        }
    }

    #[test]
    fn falling_behind_does_not_burst() {
        let script = TeleopScript::parse("0 set 0.3 0\n", "s").expect("parses");
        let mut bus = StallingBus {
            inner: MemoryBus::new(&["vcan0"], T0_NS),
            stall_at_send: 10,
        };
        let s = drive(
            &mut bus,
            &mut ScriptSource::new(script),
            &mut teleop(),
            &cfg(30.0, Some(2.0)),
            &|| false,
            &mut |_| {},
        )
        .expect("drives");
        assert_eq!(s.late_sends, 1);
        assert!((s.max_gap_ms - 233.333).abs() < 0.01, "{s:?}");
        for w in bus.inner.sent.windows(2) {
            assert!(w[1].1 - w[0].1 >= period_of(30.0), "burst after stall");
        }
    }

    fn period_of(rate_hz: f64) -> u64 {
        (1e9 / rate_hz).round() as u64
    }

    /// A source that fails on its third poll, as a keyboard read error would.
    struct FailingSource(u32);

    impl InputSource for FailingSource {
        fn poll(&mut self, _: u64, out: &mut Vec<TeleopInput>) -> Result<(), Error> {
            self.0 += 1;
            if self.0 == 3 {
                return Err(Error::Terminal {
                    what: "reading the keyboard",
                    source: std::io::Error::from_raw_os_error(libc::EIO),
                });
            }
            out.push(TeleopInput::Key(lfd_rmp::TeleopKey::Up));
            Ok(())
        }
    }

    #[test]
    fn input_failure_still_sends_zero_then_reports() {
        let mut bus = MemoryBus::new(&["vcan0"], T0_NS);
        let r = drive(
            &mut bus,
            &mut FailingSource(0),
            &mut teleop(),
            &cfg(30.0, None),
            &|| false,
            &mut |_| {},
        );
        assert!(matches!(r, Err(Error::Terminal { .. })), "{r:?}");
        assert_eq!(bus.sent.len(), 3);
        assert_eq!(counts(&bus.sent[1].2).velocity_counts, 33);
        assert_eq!(counts(&bus.sent[2].2), MotionCounts::default());
    }

    #[test]
    fn bad_rate_or_iface_is_rejected() {
        let e = validate_rate_hz(60.0).expect_err("too fast");
        assert!(e.to_string().contains("--rate-hz"), "{e}");
        assert!(validate_rate_hz(f64::NAN).is_err());
        assert!(validate_rate_hz(20.0).is_ok() && validate_rate_hz(50.0).is_ok());
        let mut bus = MemoryBus::new(&["vcan0"], T0_NS);
        let mut c = cfg(30.0, Some(1.0));
        c.iface = 3;
        let r = drive(
            &mut bus,
            &mut ScriptSource::new(TeleopScript::default()),
            &mut teleop(),
            &c,
            &|| false,
            &mut |_| {},
        );
        assert!(matches!(r, Err(Error::NoSuchIfaceIndex { index: 3, .. })));
        assert!(bus.sent.is_empty());
    }

    /// A memory bus with a runtime behind it that answers every teacher
    /// request 1 ms later (or never, with `answer` off).
    struct RuntimeBus {
        inner: MemoryBus,
        answer: bool,
    }

    impl Bus for RuntimeBus {
        type Error = crate::bus::MemoryBusError;

        fn ifaces(&self) -> &[String] {
            self.inner.ifaces()
        }
        fn now_ns(&mut self) -> u64 {
            self.inner.now_ns()
        }
        fn sleep_until_ns(&mut self, t_ns: u64) {
            self.inner.sleep_until_ns(t_ns);
        }
        fn send(&mut self, iface: usize, frame: &lfd_rmp::CanFrame) -> Result<(), Self::Error> {
            self.inner.send(iface, frame)?;
            if let (true, Some(r)) = (self.answer, TeacherRequest::decode(frame)) {
                let notice = match r {
                    TeacherRequest::TakeOver => RuntimeNotice::TakenOver,
                    TeacherRequest::HandBack => RuntimeNotice::HandedBack,
                    TeacherRequest::EndEpisode => RuntimeNotice::Ended,
                };
                let t = self.inner.now_ns() + 1_000_000;
                self.inner.push_rx(iface, t, notice.to_frame(), 0);
            }
            Ok(())
        }
        fn recv(&mut self, timeout_ns: u64) -> Result<Option<crate::bus::BusFrame>, Self::Error> {
            self.inner.recv(timeout_ns)
        }
    }

    fn run_teacher(
        text: &str,
        teacher: TeacherConfig,
        answer: bool,
    ) -> (TeleopSummary, Vec<(u64, lfd_rmp::CanFrame)>, Vec<String>) {
        let (script, lines) = parse_teacher_script(text, "t.txt").expect("parses");
        let mut bus = RuntimeBus {
            inner: MemoryBus::new(&["vcan0"], T0_NS),
            answer,
        };
        let mut said = Vec::new();
        let summary = drive_with_teacher(
            &mut bus,
            &mut ScriptSource::with_teacher(script, lines),
            &mut teleop(),
            &cfg(30.0, None),
            teacher,
            &|| false,
            &mut |_| {},
            &mut |w| said.push(w.to_owned()),
        )
        .expect("drives");
        let sent = bus.inner.sent.iter().map(|(_, t, f)| (*t, *f)).collect();
        (summary, sent, said)
    }

    const STANDBY: TeacherConfig = TeacherConfig {
        standby: true,
        deadman: false,
    };

    #[test]
    fn standby_drives_only_between_the_acknowledgement_and_the_handback() {
        let (s, sent, said) = run_teacher(
            "0 key up\n0.5 takeover\n0.6 key up\n1.5 handback\n2 end\n",
            STANDBY,
            true,
        );
        let request_at = |r: TeacherRequest| {
            sent.iter()
                .find(|(_, f)| TeacherRequest::decode(f) == Some(r))
                .map(|(t, _)| *t)
                .expect("request sent")
        };
        let takeover = request_at(TeacherRequest::TakeOver);
        let handback = request_at(TeacherRequest::HandBack);
        let commands: Vec<&(u64, lfd_rmp::CanFrame)> = sent
            .iter()
            .filter(|(_, f)| f.id == lfd_rmp::id::COMMAND)
            .collect();
        assert!(!commands.is_empty());
        // The notice comes 1 ms after the request; the first command at
        // least 10 ms after that, from standstill (the `key up` before the
        // takeover does not count).
        assert!(commands[0].0 >= takeover + 1_000_000 + MIN_COMMAND_GAP_NS);
        assert_eq!(counts(&commands[0].1), MotionCounts::default());
        assert!(
            commands
                .iter()
                .any(|(_, f)| counts(f).velocity_counts == 16)
        );
        // The last command is zero, at least 10 ms before the handback, and
        // nothing follows the handback.
        let last = commands.last().expect("commands");
        assert_eq!(counts(&last.1), MotionCounts::default());
        assert!(last.0 + MIN_COMMAND_GAP_NS <= handback);
        assert!(commands.iter().all(|(t, _)| *t < handback));
        assert_eq!(s.takeovers, 1);
        assert_eq!(s.frames_sent, commands.len() as u64);
        assert_eq!(s.teacher_requests_sent, 2);
        assert_eq!(said.len(), 4, "{said:?}");
    }

    #[test]
    fn standby_without_an_answer_sends_no_motion_and_gives_up() {
        let (s, sent, said) = run_teacher("0.1 takeover\n2 end\n", STANDBY, false);
        assert!(
            sent.iter()
                .all(|(_, f)| f.id == lfd_control::TEACHER_REQUEST_ID)
        );
        // Sent at 0.1 s, again every 200 ms, given up after 1 s.
        assert_eq!(sent.len(), 5, "{sent:?}");
        assert_eq!(s.frames_sent, 0);
        assert_eq!(s.teacher_requests_sent, 5);
        assert!(
            said.last().is_some_and(|w| w.contains("no answer")),
            "{said:?}"
        );
    }

    #[test]
    fn quitting_while_driving_sends_zero_then_ends_the_episode() {
        let (_, sent, _) = run_teacher("0 takeover\n0.2 key up\n0.5 end\n", STANDBY, true);
        let n = sent.len();
        assert_eq!(
            TeacherRequest::decode(&sent[n - 1].1),
            Some(TeacherRequest::EndEpisode)
        );
        assert_eq!(counts(&sent[n - 2].1), MotionCounts::default());
        assert!(sent[n - 2].0 + MIN_COMMAND_GAP_NS <= sent[n - 1].0);
    }

    #[test]
    fn deadman_heartbeats_while_held_then_one_release() {
        let teacher = TeacherConfig {
            standby: false,
            deadman: true,
        };
        let (s, sent, _) = run_teacher("0 deadman down\n0.5 deadman up\n1 end\n", teacher, true);
        let beats: Vec<(u64, Option<bool>)> = sent
            .iter()
            .map(|(t, f)| (*t, lfd_control::teacher::decode_heartbeat(f)))
            .collect();
        assert!(
            beats.iter().all(|(_, b)| b.is_some()),
            "only heartbeats: {sent:?}"
        );
        let held: Vec<u64> = beats
            .iter()
            .filter(|(_, b)| *b == Some(true))
            .map(|(t, _)| *t)
            .collect();
        // Every tick (33 ms) from 0 to 0.5 s (the 16th at 499.99 ms), well
        // inside 200 ms.
        assert_eq!(held.len(), 16);
        assert!(held.windows(2).all(|w| w[1] - w[0] < 50_000_000));
        assert_eq!(beats.last().map(|b| b.1), Some(Some(false)));
        assert_eq!(beats.iter().filter(|(_, b)| *b == Some(false)).count(), 1);
        assert_eq!(s.heartbeats_sent, 17);
    }

    #[test]
    fn enable_key_counts_presses_as_held_for_a_while() {
        let ms = 1_000_000u64;
        let mut k = EnableKey::default();
        assert!(!k.is_held(0));
        k.press(1_000 * ms);
        assert!(k.is_held(1_000 * ms + 690 * ms), "the auto-repeat delay");
        assert!(!k.is_held(1_000 * ms + 700 * ms));
        // Repeats every 40 ms: held, and released 150 ms after the last.
        for i in 1..10 {
            k.press(1_500 * ms + i * 40 * ms);
        }
        let last = 1_500 * ms + 9 * 40 * ms;
        assert!(k.is_held(last + 140 * ms));
        assert!(!k.is_held(last + 150 * ms));
        k.set(true);
        assert!(k.is_held(u64::MAX));
        k.set(false);
        assert!(!k.is_held(last));
    }

    #[test]
    fn teacher_script_lines_are_checked_with_their_line_numbers() {
        let (script, lines) = parse_teacher_script(
            "0 key up\n1 takeover # mid-run\n2 deadman down\n3 end\n",
            "s",
        )
        .expect("parses");
        assert_eq!(script.events().len(), 2);
        assert_eq!(
            lines,
            [
                (1_000_000_000, TeacherInput::TakeOver),
                (2_000_000_000, TeacherInput::Enable(true))
            ]
        );
        for (text, line, what) in [
            ("0 key up\n1 deadman\n", 2, "down|up"),
            ("x takeover\n", 1, "not a time"),
            ("1 handback now\n", 1, "no argument"),
            ("2 takeover\n1 handback\n", 2, "earlier"),
            ("0 takeover\n1 jump\n", 2, "unknown action"),
        ] {
            let e = parse_teacher_script(text, "s").expect_err(text).to_string();
            assert!(
                e.contains(&format!("s:{line}:")) && e.contains(what),
                "{text:?}: {e}"
            );
        }
    }
}
