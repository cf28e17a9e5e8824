//! can-utils candump log lines (`candump -l` files, `candump -L` output):
//! `(1436509052.249713) can0 413#0001020304050607`, with can-utils'
//! optional direction marker (`candump -x`: ` R` received, ` T` sent), and
//! import into / export from our logs. Export writes the marker and import
//! reads it, so `/can/tx` frames stay on `/can/tx` through a round trip; a
//! line without one is a received frame. Import can also mark episodes by
//! time range ([`EpisodeMark`]), so a capture from another tool becomes a
//! log that `lfd convert` turns into a dataset.
//!
//! Both write through an exclusive temporary beside the output (`lfd-fs`):
//! a failed or interrupted run leaves no file that looks like a crashed
//! recording, and an output that is the input is refused.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use lfd_rmp::{
    CanFrame, CycleAssembler, CycleStats, MAX_STANDARD_ID, Odometry, RmpMessage, StatusCycle,
    decode, id,
};
use serde::Serialize;

use crate::LogError;
use crate::metadata::{INTERFACES_METADATA_NAME, LogMetadata};
use crate::reader::{LogReader, LogRecord};
use crate::records::{
    Direction, EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, StatusRecord, TeleopCommand,
};
use crate::writer::{LogWriter, WriterOptions};

/// Longest line accepted (a CAN FD line is about 160 characters).
pub const MAX_LINE_BYTES: usize = 4096;
/// Garbage lines kept verbatim in an import report.
const GARBAGE_KEPT: usize = 10;
/// Characters of a bad token quoted in an error.
const QUOTE_CHARS: usize = 40;

/// One parsed candump line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CandumpLine {
    /// Timestamp (ns since the Unix epoch).
    pub time_ns: u64,
    /// Interface name as written (`can0`, `vcan1`).
    pub iface: String,
    /// The frame.
    pub frame: CanFrame,
    /// can-utils' direction marker: ` R` received, ` T` sent by the
    /// capturing host; `None` when the line has none.
    pub direction: Option<Direction>,
}

/// Why a line is not a classic standard-id candump data frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CandumpError {
    /// Nothing but whitespace.
    #[error("empty line")]
    Empty,
    /// No `(seconds.fraction)` at the start.
    #[error("no `(seconds.fraction)` timestamp at the start of the line")]
    MissingTimestamp,
    /// The timestamp does not parse.
    #[error("bad timestamp `{text}`")]
    BadTimestamp {
        /// The text between the parentheses.
        text: String,
    },
    /// No interface name after the timestamp.
    #[error("no interface name after the timestamp")]
    MissingInterface,
    /// No frame after the interface.
    #[error("no frame after the interface name")]
    MissingFrame,
    /// The frame token has no `#`.
    #[error("frame `{text}` has no `#` between identifier and data")]
    BadFrameSyntax {
        /// The token.
        text: String,
    },
    /// The identifier is not hex of 3 (standard) or 8 (extended) digits.
    #[error("bad CAN identifier `{text}`")]
    BadId {
        /// The identifier text.
        text: String,
    },
    /// A 3-digit identifier above 0x7FF.
    #[error("CAN identifier {id:#x} is above 0x7FF")]
    IdOutOfRange {
        /// The identifier.
        id: u32,
    },
    /// A 29-bit identifier: the RMP protocol uses standard ids only.
    #[error("extended CAN identifier {id:#010x}: not supported (the RMP uses 11-bit ids)")]
    ExtendedId {
        /// The 29-bit identifier.
        id: u32,
    },
    /// An error frame (CAN_ERR_FLAG set).
    #[error("error frame {id:#010x}: not a data frame")]
    ErrorFrame {
        /// The identifier with flags.
        id: u32,
    },
    /// A remote transmission request.
    #[error("remote frame (RTR) for id {id:#x}: not a data frame")]
    RemoteFrame {
        /// The identifier.
        id: u32,
    },
    /// `##`: a CAN FD frame.
    #[error("CAN FD frame: not supported (classic CAN only)")]
    CanFd,
    /// Data that is not pairs of hex digits.
    #[error("bad data bytes `{text}`")]
    BadHex {
        /// The data text.
        text: String,
    },
    /// More than 8 data bytes.
    #[error("{len} data bytes: classic CAN carries at most 8")]
    TooLong {
        /// Bytes given.
        len: usize,
    },
    /// Something after the frame.
    #[error("unexpected text after the frame: `{text}`")]
    TrailingText {
        /// The extra text.
        text: String,
    },
}

impl CandumpError {
    /// A short stable name of the reason, for counting.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Empty => "empty",
            Self::MissingTimestamp => "missing_timestamp",
            Self::BadTimestamp { .. } => "bad_timestamp",
            Self::MissingInterface => "missing_interface",
            Self::MissingFrame => "missing_frame",
            Self::BadFrameSyntax { .. } => "bad_frame_syntax",
            Self::BadId { .. } => "bad_id",
            Self::IdOutOfRange { .. } => "id_out_of_range",
            Self::ExtendedId { .. } => "extended_id",
            Self::ErrorFrame { .. } => "error_frame",
            Self::RemoteFrame { .. } => "remote_frame",
            Self::CanFd => "can_fd",
            Self::BadHex { .. } => "bad_hex",
            Self::TooLong { .. } => "too_long",
            Self::TrailingText { .. } => "trailing_text",
        }
    }
}

fn quote(s: &str) -> String {
    s.chars().take(QUOTE_CHARS).collect()
}

fn parse_timestamp(text: &str) -> Result<u64, CandumpError> {
    let bad = || CandumpError::BadTimestamp { text: quote(text) };
    let (sec, frac) = text.split_once('.').ok_or_else(bad)?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(sec) || !digits(frac) || frac.len() > 9 || sec.len() > 11 {
        return Err(bad());
    }
    let scale = 10u64.pow(9 - frac.len() as u32);
    let sec: u64 = sec.parse().map_err(|_| bad())?;
    let frac: u64 = frac.parse().map_err(|_| bad())?;
    sec.checked_mul(1_000_000_000)
        .and_then(|ns| ns.checked_add(frac * scale))
        .ok_or_else(bad)
}

fn hex_nibble(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

fn parse_frame(token: &str) -> Result<CanFrame, CandumpError> {
    let (id_text, data_text) = token
        .split_once('#')
        .ok_or_else(|| CandumpError::BadFrameSyntax { text: quote(token) })?;
    if data_text.starts_with('#') {
        return Err(CandumpError::CanFd);
    }
    let bad_id = || CandumpError::BadId {
        text: quote(id_text),
    };
    if id_text.is_empty() || !id_text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad_id());
    }
    let raw_id = u32::from_str_radix(id_text, 16).map_err(|_| bad_id())?;
    let id = match id_text.len() {
        1..=3 => {
            if raw_id > u32::from(MAX_STANDARD_ID) {
                return Err(CandumpError::IdOutOfRange { id: raw_id });
            }
            raw_id
        }
        8 => {
            if raw_id & 0x2000_0000 != 0 {
                return Err(CandumpError::ErrorFrame { id: raw_id });
            }
            return Err(CandumpError::ExtendedId {
                id: raw_id & 0x1FFF_FFFF,
            });
        }
        _ => return Err(bad_id()),
    };
    if data_text.starts_with(['R', 'r']) {
        return Err(CandumpError::RemoteFrame { id });
    }
    // `11223344_E`: an 8-byte frame whose raw DLC was above 8 (len8_dlc);
    // the data is what counts.
    let data_part = match data_text.split_once('_') {
        Some((d, dlc)) if dlc.len() == 1 && dlc.bytes().all(|b| b.is_ascii_hexdigit()) => d,
        Some(_) => {
            return Err(CandumpError::BadHex {
                text: quote(data_text),
            });
        }
        None => data_text,
    };
    let mut data = [0u8; 8];
    let mut len = 0usize;
    let mut high: Option<u8> = None;
    for b in data_part.bytes() {
        if b == b'.' && high.is_none() {
            continue;
        }
        let Some(v) = hex_nibble(b) else {
            return Err(CandumpError::BadHex {
                text: quote(data_text),
            });
        };
        match high.take() {
            None => high = Some(v),
            Some(h) => {
                if len == 8 {
                    let bytes = data_part.bytes().filter(|b| *b != b'.').count() / 2;
                    return Err(CandumpError::TooLong { len: bytes });
                }
                data[len] = h << 4 | v;
                len += 1;
            }
        }
    }
    if high.is_some() {
        return Err(CandumpError::BadHex {
            text: quote(data_text),
        });
    }
    Ok(CanFrame {
        id: id as u16,
        len: len as u8,
        data,
    })
}

/// Parses one line of a candump log. Leading and trailing whitespace
/// (including `\r\n`) is ignored; an optional single `R`/`T` direction
/// token after the frame (can-utils' `candump -x` log format) is read. Only classic data frames with
/// standard ids parse; every other kind is a [`CandumpError`] that says
/// what the line was.
pub fn parse_candump_line(line: &str) -> Result<CandumpLine, CandumpError> {
    let line = line.trim();
    if line.is_empty() {
        return Err(CandumpError::Empty);
    }
    let rest = line
        .strip_prefix('(')
        .ok_or(CandumpError::MissingTimestamp)?;
    let (ts, rest) = rest.split_once(')').ok_or(CandumpError::MissingTimestamp)?;
    let time_ns = parse_timestamp(ts)?;
    if !rest.starts_with([' ', '\t']) {
        return Err(CandumpError::MissingInterface);
    }
    let mut tokens = rest.split_ascii_whitespace();
    let iface = tokens.next().ok_or(CandumpError::MissingInterface)?;
    let frame_token = tokens.next().ok_or(CandumpError::MissingFrame)?;
    let frame = parse_frame(frame_token)?;
    let direction = match tokens.next() {
        None => None,
        Some("R") => Some(Direction::Rx),
        Some("T") => Some(Direction::Tx),
        Some(t) => {
            return Err(CandumpError::TrailingText { text: quote(t) });
        }
    };
    if let Some(t) = tokens.next() {
        return Err(CandumpError::TrailingText { text: quote(t) });
    }
    Ok(CandumpLine {
        time_ns,
        iface: iface.to_string(),
        frame,
        direction,
    })
}

/// Appends one candump line (no newline) to `out`, without allocating
/// beyond `out`'s own growth. Microsecond resolution, as candump writes it:
/// sub-microsecond digits are dropped.
pub fn write_candump_line<W: std::fmt::Write>(
    out: &mut W,
    time_ns: u64,
    iface: &str,
    frame: &CanFrame,
) -> std::fmt::Result {
    write!(
        out,
        "({:010}.{:06}) {} {:03X}#",
        time_ns / 1_000_000_000,
        (time_ns % 1_000_000_000) / 1_000,
        iface,
        frame.id
    )?;
    for b in frame.payload() {
        write!(out, "{b:02X}")?;
    }
    Ok(())
}

/// Appends one candump line with can-utils' direction marker (` R` for
/// `/can/rx`, ` T` for `/can/tx`, as `candump -x` logs it), no newline.
pub fn write_candump_line_with_direction<W: std::fmt::Write>(
    out: &mut W,
    time_ns: u64,
    iface: &str,
    frame: &CanFrame,
    direction: Direction,
) -> std::fmt::Result {
    write_candump_line(out, time_ns, iface, frame)?;
    out.write_str(match direction {
        Direction::Rx => " R",
        Direction::Tx => " T",
    })
}

/// One candump line (no newline).
pub fn format_candump_line(time_ns: u64, iface: &str, frame: &CanFrame) -> String {
    let mut s = String::with_capacity(48);
    // Writing to a String cannot fail.
    let _ = write_candump_line(&mut s, time_ns, iface, frame);
    s
}

/// A line an import could not use.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct GarbageLine {
    /// 1-based line number.
    pub line: u64,
    /// Why.
    pub reason: String,
    /// The line (first characters).
    pub text: String,
}

/// What an import did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImportReport {
    /// The candump file.
    pub input: PathBuf,
    /// The log written.
    pub output: PathBuf,
    /// Lines read.
    pub lines: u64,
    /// Blank lines (skipped silently).
    pub blank_lines: u64,
    /// Frames written (to `/can/rx`, or `/can/tx` for lines marked ` T`).
    pub frames: u64,
    /// Of which written to `/can/tx`.
    pub tx_frames: u64,
    /// Episodes marked ([`EpisodeMark`]).
    pub episodes: u64,
    /// Status cycles written to `/rmp/status`.
    pub status_records: u64,
    /// 0x413 commands written to `/teleop/command`.
    pub teleop_commands: u64,
    /// Lines not imported.
    pub garbage_lines: u64,
    /// Lines not imported, by reason ([`CandumpError::kind`], `not_utf8`,
    /// `too_long_line`).
    pub rejected: BTreeMap<String, u64>,
    /// The first few lines not imported.
    pub first_garbage: Vec<GarbageLine>,
    /// Interfaces seen, by index.
    pub interfaces: Vec<String>,
    /// Cycle assembly counters per interface.
    pub cycle_stats: BTreeMap<String, CycleStats>,
    /// Earliest frame time (ns).
    pub first_time_ns: Option<u64>,
    /// Latest frame time (ns).
    pub last_time_ns: Option<u64>,
}

impl std::fmt::Display for ImportReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "imported {} -> {}",
            self.input.display(),
            self.output.display()
        )?;
        writeln!(
            f,
            "  {} lines: {} frames ({} sent), {} status cycles, {} teleop commands, {} episodes \
             marked, {} lines not imported",
            self.lines,
            self.frames,
            self.tx_frames,
            self.status_records,
            self.teleop_commands,
            self.episodes,
            self.garbage_lines
        )?;
        for (k, n) in &self.rejected {
            writeln!(f, "  rejected {k}: {n}")?;
        }
        for g in &self.first_garbage {
            writeln!(f, "  line {}: {} `{}`", g.line, g.reason, g.text)?;
        }
        for (iface, s) in &self.cycle_stats {
            writeln!(
                f,
                "  {iface}: {} cycles, {} dropped, {} incomplete",
                s.cycles, s.dropped_cycles, s.incomplete_cycles
            )?;
        }
        write!(f, "  interfaces: {}", self.interfaces.join(", "))
    }
}

/// Reads one line of at most [`MAX_LINE_BYTES`] into `buf` (newline
/// stripped). `Ok(None)` at end of input; `Ok(Some(false))` for a line that
/// was too long (its remainder is skipped).
fn read_line_bounded<R: BufRead>(r: &mut R, buf: &mut Vec<u8>) -> std::io::Result<Option<bool>> {
    buf.clear();
    let n = Read::take(&mut *r, MAX_LINE_BYTES as u64 + 1).read_until(b'\n', buf)?;
    if n == 0 {
        return Ok(None);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
        return Ok(Some(true));
    }
    if buf.len() <= MAX_LINE_BYTES {
        return Ok(Some(true)); // last line without newline
    }
    // Too long: discard up to the next newline.
    let mut skip = Vec::new();
    loop {
        skip.clear();
        let k = Read::take(&mut *r, 64 * 1024).read_until(b'\n', &mut skip)?;
        if k == 0 || skip.last() == Some(&b'\n') {
            return Ok(Some(false));
        }
    }
}

/// Per-interface decoding state of an import.
struct IfaceState {
    assembler: CycleAssembler,
    odometry: Odometry,
}

fn status_record(
    iface: u8,
    state: &mut IfaceState,
    cycle: StatusCycle,
    meta: &LogMetadata,
) -> StatusRecord {
    if let Some(d) = cycle.displacement {
        state.odometry.update(&d, &meta.profile);
    }
    StatusRecord {
        iface,
        cycle,
        odom_pose: state.odometry.pose(),
    }
}

/// An episode to mark in an imported capture: its time range, counted in
/// seconds from the capture's first frame, and what it was.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMark {
    /// Start, seconds after the first frame.
    pub start_s: f64,
    /// End, seconds after the first frame (after `start_s`).
    pub end_s: f64,
    /// Demonstration (a teacher drove) or execution (a policy drove).
    pub kind: EpisodeKind,
    /// Task name (`positioning`, ...), as `lfd convert --task` expects it.
    pub task: String,
    /// The goal, if the task has one.
    pub goal: Option<Goal>,
}

/// Checks episode marks: finite, start before end, not before the first
/// frame, no overlap. Returns them sorted by start.
fn checked_marks(output: &Path, marks: &[EpisodeMark]) -> Result<Vec<EpisodeMark>, LogError> {
    let mut sorted = marks.to_vec();
    for (i, m) in sorted.iter().enumerate() {
        if !(m.start_s.is_finite() && m.end_s.is_finite() && m.start_s >= 0.0) {
            return Err(LogError::usage(
                output,
                format!(
                    "episode {}: times must be finite seconds from the first frame, got {}..{}",
                    i + 1,
                    m.start_s,
                    m.end_s
                ),
            ));
        }
        if m.end_s <= m.start_s {
            return Err(LogError::usage(
                output,
                format!(
                    "episode {}: its end ({} s) is not after its start ({} s)",
                    i + 1,
                    m.end_s,
                    m.start_s
                ),
            ));
        }
        if m.task.is_empty() {
            return Err(LogError::usage(
                output,
                format!("episode {}: no task", i + 1),
            ));
        }
    }
    sorted.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    if let Some(w) = sorted.windows(2).find(|w| w[1].start_s < w[0].end_s) {
        return Err(LogError::usage(
            output,
            format!(
                "episodes {}..{} s and {}..{} s overlap",
                w[0].start_s, w[0].end_s, w[1].start_s, w[1].end_s
            ),
        ));
    }
    Ok(sorted)
}

/// Seconds from the first frame to a log time (ns), rounded to the ns.
fn offset_ns(first_ns: u64, s: f64) -> u64 {
    first_ns.saturating_add((s * 1e9).round() as u64)
}

/// Imports a candump log into a new log at `output`: every frame on
/// `/can/rx` (`/can/tx` for lines marked ` T`), decoded status cycles (with
/// odometry) on `/rmp/status`, 0x413 commands seen on the bus on
/// `/teleop/command` (source `bus:0x413`). Lines that are not classic data
/// frames are counted with their line numbers, never fatal.
///
/// The input must be a regular file other than `output`; the log is written
/// through an exclusive temporary and renamed into place, so a failure (a
/// full disk) leaves nothing behind.
pub fn import_candump(
    input: &Path,
    output: &Path,
    meta: &LogMetadata,
) -> Result<ImportReport, LogError> {
    import_candump_with_episodes(input, output, meta, &[])
}

/// [`import_candump`], marking `episodes` (start and stop events on
/// `/episode` at their times) so that `lfd convert` finds them.
pub fn import_candump_with_episodes(
    input: &Path,
    output: &Path,
    meta: &LogMetadata,
    episodes: &[EpisodeMark],
) -> Result<ImportReport, LogError> {
    lfd_fs::check_output(output, &[input])?;
    let marks = checked_marks(output, episodes)?;
    let file = lfd_fs::open_regular(input)?;
    let mut pending = lfd_fs::PendingFile::create(output)?;
    let (report, sink) = import_candump_stream(
        BufReader::with_capacity(1 << 16, file),
        input,
        BufWriter::with_capacity(1 << 18, pending.file_mut()),
        output,
        meta,
        &marks,
    )?;
    sink.into_inner()
        .map_err(|e| LogError::io(output, "write", e.into_error()))?;
    pending.commit()?;
    Ok(report)
}

/// The import on any line source and seekable sink (`input` and `output`
/// name them in the report and in errors); what [`import_candump`] runs.
pub fn import_candump_stream<R: BufRead, W: Write + Seek>(
    mut reader: R,
    input: &Path,
    sink: W,
    output: &Path,
    meta: &LogMetadata,
    episodes: &[EpisodeMark],
) -> Result<(ImportReport, W), LogError> {
    let marks = checked_marks(output, episodes)?;
    let mut writer = LogWriter::from_writer(sink, output, meta, WriterOptions::default())?;
    let mut report = ImportReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        lines: 0,
        blank_lines: 0,
        frames: 0,
        tx_frames: 0,
        episodes: 0,
        status_records: 0,
        teleop_commands: 0,
        garbage_lines: 0,
        rejected: BTreeMap::new(),
        first_garbage: Vec::new(),
        interfaces: Vec::new(),
        cycle_stats: BTreeMap::new(),
        first_time_ns: None,
        last_time_ns: None,
    };
    // Episode events in time order: (time, mark index, start?).
    let mut events: Vec<(u64, usize, bool)> = Vec::new();
    let mut next_event = 0usize;
    let emit = |writer: &mut LogWriter<W>,
                report: &mut ImportReport,
                events: &[(u64, usize, bool)],
                next_event: &mut usize,
                up_to_ns: u64|
     -> Result<(), LogError> {
        while let Some(&(t, i, start)) = events.get(*next_event) {
            if t > up_to_ns {
                break;
            }
            let m = &marks[i];
            writer.write_episode(
                t,
                &EpisodeEvent {
                    event: if start {
                        EpisodeEventKind::Start
                    } else {
                        EpisodeEventKind::Stop
                    },
                    episode_id: i as u32 + 1,
                    kind: m.kind,
                    task: m.task.clone(),
                    goal: m.goal,
                    teacher: None,
                    primitive: None,
                    reason: (!start).then(|| "marked at import".to_string()),
                },
            )?;
            report.episodes += u64::from(start);
            *next_event += 1;
        }
        Ok(())
    };
    let mut states: BTreeMap<u8, IfaceState> = BTreeMap::new();
    let mut buf = Vec::with_capacity(256);
    loop {
        let fits = match read_line_bounded(&mut reader, &mut buf) {
            Ok(None) => break,
            Ok(Some(fits)) => fits,
            Err(e) => return Err(LogError::io(input, "read", e)),
        };
        report.lines += 1;
        let parsed = if !fits {
            Err((
                "too_long_line",
                format!("line longer than {MAX_LINE_BYTES} bytes"),
            ))
        } else {
            match std::str::from_utf8(&buf) {
                Err(_) => Err(("not_utf8", "line is not UTF-8".to_string())),
                Ok(text) => match parse_candump_line(text) {
                    Ok(l) => Ok(l),
                    Err(CandumpError::Empty) => {
                        report.blank_lines += 1;
                        continue;
                    }
                    Err(e) => Err((e.kind(), e.to_string())),
                },
            }
        };
        let line = match parsed {
            Ok(l) => l,
            Err((kind, reason)) => {
                report.garbage_lines += 1;
                *report.rejected.entry(kind.to_string()).or_default() += 1;
                if report.first_garbage.len() < GARBAGE_KEPT {
                    report.first_garbage.push(GarbageLine {
                        line: report.lines,
                        reason,
                        text: quote(&String::from_utf8_lossy(&buf)),
                    });
                }
                continue;
            }
        };
        let t = line.time_ns;
        if report.first_time_ns.is_none() {
            for (i, m) in marks.iter().enumerate() {
                events.push((offset_ns(t, m.start_s), i, true));
                events.push((offset_ns(t, m.end_s), i, false));
            }
            events.sort();
        }
        emit(&mut writer, &mut report, &events, &mut next_event, t)?;
        let iface = writer.add_interface(&line.iface);
        let dir = line.direction.unwrap_or(Direction::Rx);
        writer.write_can(dir, iface, t, &line.frame)?;
        report.frames += 1;
        report.tx_frames += u64::from(dir == Direction::Tx);
        report.first_time_ns = Some(report.first_time_ns.map_or(t, |f| f.min(t)));
        report.last_time_ns = Some(report.last_time_ns.map_or(t, |l| l.max(t)));
        let state = states.entry(iface).or_insert_with(|| IfaceState {
            assembler: CycleAssembler::new(),
            odometry: Odometry::default(),
        });
        if line.frame.id == id::COMMAND
            && let Ok(RmpMessage::Command(counts)) = decode(&line.frame, &meta.profile)
        {
            // The bus is the truth of what the robot was commanded, whoever
            // sent it: sent frames count too.
            let motion = counts.motion(&meta.profile);
            writer.write_teleop(
                t,
                &TeleopCommand {
                    velocity_mps: motion.velocity_mps,
                    turn_radps: motion.turn_radps,
                    velocity_counts: counts.velocity_counts,
                    turn_counts: counts.turn_counts,
                    source: "bus:0x413".to_string(),
                },
            )?;
            report.teleop_commands += 1;
            if matches!(
                counts.config(),
                Some(lfd_rmp::ConfigCommand::ResetIntegrators(_))
            ) {
                // The next 0x404 restarts from zero: do not count the jump.
                state.odometry.rebase();
            }
        }
        if let Some(cycle) = state
            .assembler
            .push_frame(t, &line.frame, &meta.profile)
            .cycle()
        {
            let rec = status_record(iface, state, cycle, meta);
            writer.write_status(cycle.end_time_ns, &rec)?;
            report.status_records += 1;
        }
        writer.tick(t)?;
    }
    for (iface, state) in &mut states {
        if let Some(cycle) = state.assembler.finish() {
            let rec = status_record(*iface, state, cycle, meta);
            writer.write_status(cycle.end_time_ns, &rec)?;
            report.status_records += 1;
        }
    }
    if let (Some(&(_, i, _)), Some(last)) =
        (events.get(next_event).filter(|e| e.2), report.last_time_ns)
    {
        return Err(LogError::usage(
            output,
            format!(
                "episode {}..{} s starts after the capture's last frame ({:.3} s after its \
                 first); nothing was written",
                marks[i].start_s,
                marks[i].end_s,
                (last - report.first_time_ns.unwrap_or(last)) as f64 * 1e-9
            ),
        ));
    }
    if report.first_time_ns.is_none() && !marks.is_empty() {
        return Err(LogError::usage(
            output,
            "episodes were asked for but the capture holds no frame; nothing was written",
        ));
    }
    // Stops after the last frame are written at their own times.
    emit(&mut writer, &mut report, &events, &mut next_event, u64::MAX)?;
    report.interfaces = writer.interfaces().to_vec();
    report.cycle_stats = states
        .iter()
        .map(|(i, s)| {
            let name = report
                .interfaces
                .get(usize::from(*i))
                .cloned()
                .unwrap_or_else(|| format!("iface{i}"));
            (name, s.assembler.stats())
        })
        .collect();
    let sink = writer.finish_into_inner()?;
    Ok((report, sink))
}

/// What an export did.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ExportReport {
    /// The log read.
    pub input: PathBuf,
    /// The candump file written.
    pub output: PathBuf,
    /// Lines written (one per frame, `/can/rx` and `/can/tx` in log order).
    pub frames: u64,
    /// Of which received.
    pub rx_frames: u64,
    /// Of which sent.
    pub tx_frames: u64,
    /// Messages that did not decode (skipped).
    pub bad_messages: u64,
}

/// Writes every CAN frame of a log as candump lines with can-utils'
/// direction marker (` R` for `/can/rx`, ` T` for `/can/tx`; in log order;
/// interface names from the log's `lfd.interfaces`, `canN` when unnamed),
/// through an exclusive temporary renamed into place. A log that is
/// truncated or corrupt is an error: recover it first. The output must not
/// be the input.
pub fn export_candump(input: &Path, output: &Path) -> Result<ExportReport, LogError> {
    lfd_fs::check_output(output, &[input])?;
    let reader = LogReader::open(input)?;
    let mut pending = lfd_fs::PendingFile::create(output)?;
    let mut out = BufWriter::with_capacity(1 << 16, pending.file_mut());
    let report = export_candump_to(reader, input, &mut out, output)?;
    out.into_inner()
        .map_err(|e| LogError::io(output, "write", e.into_error()))?;
    pending.commit()?;
    Ok(report)
}

/// Writes the CAN frames of an open log as candump lines to any sink (a
/// file, stdout); `output` names the sink in the report and in errors. A
/// closed pipe is an `Io` error with [`LogError::is_broken_pipe`].
pub fn export_candump_to<R: Read, W: Write>(
    reader: LogReader<R>,
    input: &Path,
    out: &mut W,
    output: &Path,
) -> Result<ExportReport, LogError> {
    let mut report = ExportReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        frames: 0,
        rx_frames: 0,
        tx_frames: 0,
        bad_messages: 0,
    };
    let mut names: BTreeMap<u8, String> = BTreeMap::new();
    let mut line = String::with_capacity(64);
    for item in reader {
        match item {
            Ok(LogRecord::Can {
                dir,
                iface,
                time_ns,
                frame,
            }) => {
                line.clear();
                let name = names.entry(iface).or_insert_with(|| format!("can{iface}"));
                let _ = write_candump_line_with_direction(&mut line, time_ns, name, &frame, dir);
                line.push('\n');
                out.write_all(line.as_bytes())
                    .map_err(|e| LogError::io(output, "write", e))?;
                report.frames += 1;
                match dir {
                    Direction::Rx => report.rx_frames += 1,
                    Direction::Tx => report.tx_frames += 1,
                }
            }
            Ok(LogRecord::Metadata { name, map }) if name == INTERFACES_METADATA_NAME => {
                for (k, v) in map {
                    if let Ok(i) = k.parse::<u8>() {
                        names.insert(i, v);
                    }
                }
            }
            Ok(_) => {}
            Err(LogError::BadMessage { .. }) => report.bad_messages += 1,
            Err(e) => return Err(e),
        }
    }
    out.flush().map_err(|e| LogError::io(output, "write", e))?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(id: u16, bytes: &[u8]) -> CanFrame {
        CanFrame::new(u32::from(id), bytes).expect("frame")
    }

    fn check(line: &str, expected: Result<CandumpLine, CandumpError>) {
        assert_eq!(parse_candump_line(line), expected, "line {line:?}");
    }

    fn ok(time_ns: u64, iface: &str, f: CanFrame) -> Result<CandumpLine, CandumpError> {
        Ok(CandumpLine {
            time_ns,
            iface: iface.into(),
            frame: f,
            direction: None,
        })
    }

    #[test]
    fn good_lines() {
        check(
            "(1436509052.249713) can0 413#0001020304050607",
            ok(
                1_436_509_052_249_713_000,
                "can0",
                frame(0x413, &[0, 1, 2, 3, 4, 5, 6, 7]),
            ),
        );
        check(
            "  (0000000001.000001) vcan1 7FF#  \r\n",
            ok(1_000_001_000, "vcan1", frame(0x7FF, &[])),
        );
        check(
            "(1.5) can0 1#aB",
            ok(1_500_000_000, "can0", frame(0x001, &[0xAB])),
        );
        check(
            "(1.123456789) can0 400#11.22.33",
            ok(1_123_456_789, "can0", frame(0x400, &[0x11, 0x22, 0x33])),
        );
        check(
            "(2.000000) can0 402#0102030405060708_C",
            ok(
                2_000_000_000,
                "can0",
                frame(0x402, &[1, 2, 3, 4, 5, 6, 7, 8]),
            ),
        );
        check(
            "(2.000000) can0 402#01 R",
            Ok(CandumpLine {
                direction: Some(Direction::Rx),
                ..ok(2_000_000_000, "can0", frame(0x402, &[1])).expect("ok")
            }),
        );
        check(
            "(0000000002.000000)  vcan0 413#0001020304050607 T",
            Ok(CandumpLine {
                direction: Some(Direction::Tx),
                ..ok(
                    2_000_000_000,
                    "vcan0",
                    frame(0x413, &[0, 1, 2, 3, 4, 5, 6, 7]),
                )
                .expect("ok")
            }),
        );
    }

    #[test]
    fn bad_lines() {
        check("", Err(CandumpError::Empty));
        check("   \t", Err(CandumpError::Empty));
        check(
            "1436509052.249713 can0 413#00",
            Err(CandumpError::MissingTimestamp),
        );
        check(
            "(1436509052.249713 can0 413#00",
            Err(CandumpError::MissingTimestamp),
        );
        check(
            "(14365x9052.2) can0 413#00",
            Err(CandumpError::BadTimestamp {
                text: "14365x9052.2".into(),
            }),
        );
        check(
            "(1436509052) can0 413#00",
            Err(CandumpError::BadTimestamp {
                text: "1436509052".into(),
            }),
        );
        check(
            "(1.0000000001) can0 413#00",
            Err(CandumpError::BadTimestamp {
                text: "1.0000000001".into(),
            }),
        );
        check("(1.0)can0 413#00", Err(CandumpError::MissingInterface));
        check("(1.0) ", Err(CandumpError::MissingInterface));
        check("(1.0) can0", Err(CandumpError::MissingFrame));
        check(
            "(1.0) can0 41300",
            Err(CandumpError::BadFrameSyntax {
                text: "41300".into(),
            }),
        );
        check(
            "(1.0) can0 4G3#00",
            Err(CandumpError::BadId { text: "4G3".into() }),
        );
        check(
            "(1.0) can0 #00",
            Err(CandumpError::BadId {
                text: String::new(),
            }),
        );
        check(
            "(1.0) can0 12345#00",
            Err(CandumpError::BadId {
                text: "12345".into(),
            }),
        );
        check(
            "(1.0) can0 800#00",
            Err(CandumpError::IdOutOfRange { id: 0x800 }),
        );
        check(
            "(1.0) can0 12345678#00",
            Err(CandumpError::ExtendedId { id: 0x1234_5678 }),
        );
        check(
            "(1.0) can0 20000080#0000000000000000",
            Err(CandumpError::ErrorFrame { id: 0x2000_0080 }),
        );
        check(
            "(1.0) can0 413#R",
            Err(CandumpError::RemoteFrame { id: 0x413 }),
        );
        check(
            "(1.0) can0 413#R8",
            Err(CandumpError::RemoteFrame { id: 0x413 }),
        );
        check("(1.0) can0 413##1112233", Err(CandumpError::CanFd));
        check(
            "(1.0) can0 413#0G",
            Err(CandumpError::BadHex { text: "0G".into() }),
        );
        check(
            "(1.0) can0 413#012",
            Err(CandumpError::BadHex { text: "012".into() }),
        );
        check(
            "(1.0) can0 413#0.1",
            Err(CandumpError::BadHex { text: "0.1".into() }),
        );
        check(
            "(1.0) can0 413#000102030405060708",
            Err(CandumpError::TooLong { len: 9 }),
        );
        check(
            "(1.0) can0 413#00 extra",
            Err(CandumpError::TrailingText {
                text: "extra".into(),
            }),
        );
        check(
            "(1.0) can0 413#00 T more",
            Err(CandumpError::TrailingText {
                text: "more".into(),
            }),
        );
        check(
            "(99999999999999999.0) can0 413#00",
            Err(CandumpError::BadTimestamp {
                text: "99999999999999999.0".into(),
            }),
        );
        check(
            "(1.0) can0 413#ÄÖ",
            Err(CandumpError::BadHex {
                text: "ÄÖ".into()
            }),
        );
    }

    #[test]
    fn formats_like_candump() {
        let f = frame(0x41, &[0xDE, 0xAD]);
        assert_eq!(
            format_candump_line(1_436_509_052_249_713_999, "can0", &f),
            "(1436509052.249713) can0 041#DEAD"
        );
        assert_eq!(
            format_candump_line(5_000_000, "vcan0", &frame(0x7FF, &[])),
            "(0000000000.005000) vcan0 7FF#"
        );
    }

    #[test]
    fn direction_marker_as_candump_x_writes_it() {
        let f = frame(0x413, &[1, 2]);
        let mut s = String::new();
        write_candump_line_with_direction(&mut s, 1_000_001_000, "can0", &f, Direction::Tx)
            .expect("fmt");
        assert_eq!(s, "(0000000001.000001) can0 413#0102 T");
        assert_eq!(
            parse_candump_line(&s).expect("parses").direction,
            Some(Direction::Tx)
        );
        s.clear();
        write_candump_line_with_direction(&mut s, 0, "can0", &f, Direction::Rx).expect("fmt");
        assert!(s.ends_with(" R"), "{s}");
    }

    #[test]
    fn format_then_parse_round_trips() {
        for (t, id, data) in [
            (
                1_436_509_052_249_713_000u64,
                0x413u16,
                &[0u8, 1, 2, 3, 4, 5, 6, 7][..],
            ),
            (0, 0, &[][..]),
            (999_999_999_999_999_000, 0x7FF, &[0xFF; 8][..]),
        ] {
            let f = frame(id, data);
            let line = format_candump_line(t, "can1", &f);
            assert_eq!(parse_candump_line(&line), ok(t, "can1", f), "{line}");
        }
    }
}
