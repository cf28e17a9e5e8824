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

use lfd_rmp::{
    IncrementalTeleop, MotionCommand, RobotProfile, TeleopInput, TeleopScript, encode_motion,
};
use serde::Serialize;

use crate::Error;
use crate::bus::Bus;
use crate::keyboard::{KeyDecoder, RawTerminal};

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
}

/// A parsed script played against the loop's clock.
#[derive(Debug, Clone)]
pub struct ScriptSource {
    script: TeleopScript,
    cursor: usize,
}

impl ScriptSource {
    /// Plays `script` from its first event.
    pub fn new(script: TeleopScript) -> Self {
        Self { script, cursor: 0 }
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
}

/// The terminal's keys, read without waiting at each tick.
#[derive(Debug)]
pub struct KeyboardSource {
    terminal: RawTerminal,
    decoder: KeyDecoder,
    buf: [u8; 64],
}

impl KeyboardSource {
    /// Takes over standard input (restored when this is dropped).
    pub fn stdin() -> Result<Self, Error> {
        Ok(Self {
            terminal: RawTerminal::stdin()?,
            decoder: KeyDecoder::new(),
            buf: [0; 64],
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
            self.decoder.feed(&self.buf[..n], out);
        }
    }

    fn is_interactive(&self) -> bool {
        true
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
    let start_ns = bus.now_ns();
    let mut next_ns = start_ns;
    let mut inputs = Vec::with_capacity(16);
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
        let cmd = teleop.setpoint();
        if shown != Some(cmd) {
            on_setpoint(cmd);
            shown = Some(cmd);
        }
        if let Err(e) = bus.send(cfg.iface, &encode_motion(cmd, &cfg.profile)) {
            failure = Some(Error::bus(&e));
            break TeleopEnd::Error;
        }
        stats.record(now_ns, cmd, &cfg.profile);
        next_ns += period_ns;
        if next_ns < now_ns + MIN_COMMAND_GAP_NS {
            // Fell behind: resume the schedule from now instead of bursting.
            next_ns = now_ns + period_ns;
        }
        bus.sleep_until_ns(next_ns);
    };
    // The last word is always "stop". Keep the 10 ms minimum gap to the
    // previous command.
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
    let zero_sent = bus
        .send(cfg.iface, &encode_motion(cmd, &cfg.profile))
        .map_err(|e| Error::bus(&e));
    if let Some(e) = failure {
        return Err(e);
    }
    zero_sent?;
    stats.record(now_ns, cmd, &cfg.profile);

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
    })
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
}
