//! can-utils candump log lines (`candump -l` files, `candump -L` output):
//! `(1436509052.249713) can0 413#0001020304050607`, and import into / export
//! from our logs.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use lfd_rmp::{
    CanFrame, CycleAssembler, CycleStats, MAX_STANDARD_ID, Odometry, RmpMessage, StatusCycle,
    decode, id,
};
use serde::Serialize;

use crate::metadata::{INTERFACES_METADATA_NAME, LogMetadata};
use crate::reader::{LogReader, LogRecord};
use crate::records::{Direction, StatusRecord, TeleopCommand};
use crate::writer::{LogWriter, WriterOptions};
use crate::{LogError, sibling_with_suffix};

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
/// token after the frame is accepted. Only classic data frames with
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
    match tokens.next() {
        None | Some("R" | "T") => {}
        Some(t) => {
            return Err(CandumpError::TrailingText { text: quote(t) });
        }
    }
    if let Some(t) = tokens.next() {
        return Err(CandumpError::TrailingText { text: quote(t) });
    }
    Ok(CandumpLine {
        time_ns,
        iface: iface.to_string(),
        frame,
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
    /// Frames written to `/can/rx`.
    pub frames: u64,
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
            "  {} lines: {} frames, {} status cycles, {} teleop commands, {} lines not imported",
            self.lines, self.frames, self.status_records, self.teleop_commands, self.garbage_lines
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

/// Imports a candump log into a new log at `output`: every frame on
/// `/can/rx`, decoded status cycles (with odometry) on `/rmp/status`, 0x413
/// commands seen on the bus on `/teleop/command` (source `bus:0x413`).
/// Lines that are not classic data frames are counted with their line
/// numbers, never fatal.
pub fn import_candump(
    input: &Path,
    output: &Path,
    meta: &LogMetadata,
) -> Result<ImportReport, LogError> {
    let file = File::open(input).map_err(|e| LogError::io(input, "open", e))?;
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let mut writer = LogWriter::create(output, meta, WriterOptions::default())?;
    let mut report = ImportReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        lines: 0,
        blank_lines: 0,
        frames: 0,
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
    let mut states: BTreeMap<u8, IfaceState> = BTreeMap::new();
    let mut buf = Vec::with_capacity(256);
    let result = (|| -> Result<(), LogError> {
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
            let iface = writer.add_interface(&line.iface);
            writer.write_can(Direction::Rx, iface, t, &line.frame)?;
            report.frames += 1;
            report.first_time_ns = Some(report.first_time_ns.map_or(t, |f| f.min(t)));
            report.last_time_ns = Some(report.last_time_ns.map_or(t, |l| l.max(t)));
            let state = states.entry(iface).or_insert_with(|| IfaceState {
                assembler: CycleAssembler::new(),
                odometry: Odometry::default(),
            });
            if line.frame.id == id::COMMAND
                && let Ok(RmpMessage::Command(counts)) = decode(&line.frame, &meta.profile)
            {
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
        Ok(())
    })();
    if let Err(e) = result {
        // Leave no half log behind: the partial is ours, from this run.
        let partial = writer.path().to_path_buf();
        drop(writer);
        let _ = std::fs::remove_file(partial);
        return Err(e);
    }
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
    writer.finish()?;
    Ok(report)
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

/// Writes every CAN frame of a log as candump lines (in log order, both
/// directions; interface names from the log's `lfd.interfaces`, `canN` when
/// unnamed). A log that is truncated or corrupt is an error: recover it
/// first.
pub fn export_candump(input: &Path, output: &Path) -> Result<ExportReport, LogError> {
    let reader = LogReader::open(input)?;
    let tmp = sibling_with_suffix(output, ".tmp");
    let file = File::create(&tmp).map_err(|e| LogError::io(&tmp, "create", e))?;
    let mut out = BufWriter::with_capacity(1 << 16, file);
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
    let result = (|| -> Result<(), LogError> {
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
                    let _ = write_candump_line(&mut line, time_ns, name, &frame);
                    line.push('\n');
                    out.write_all(line.as_bytes())
                        .map_err(|e| LogError::io(&tmp, "write", e))?;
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
        let file = out
            .into_inner()
            .map_err(|e| LogError::io(&tmp, "flush", e.into_error()))?;
        file.sync_all().map_err(|e| LogError::io(&tmp, "sync", e))?;
        std::fs::rename(&tmp, output)
            .map_err(|e| LogError::io(&tmp, format!("rename to {}", output.display()), e))
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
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
            ok(2_000_000_000, "can0", frame(0x402, &[1])),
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
