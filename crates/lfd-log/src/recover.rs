//! `recover`: turns a truncated or damaged log (a crashed recording's
//! `.partial`) into a finished one holding every record that is still
//! intact.
//!
//! The input is walked record by record with our own framing (opcode and
//! length), so every offset is known. A record whose content is damaged but
//! whose framing is intact (a chunk with a bad CRC) is skipped by its length;
//! a record whose framing is broken (a flipped bit in a length, the writer's
//! placeholder length of an unfinished chunk) makes recovery scan forward to
//! the next record that checks out whole (a chunk that decompresses and
//! matches its CRC, or a record that parses and is followed by a plausible
//! record header) and go on from there. The report lists every byte range
//! skipped and why.
//!
//! Chunks are checked whole (decompressed with a bounded size, CRC
//! verified, every record parsed) before any of their records is copied, so
//! nothing half-valid reaches the output. Memory is bounded by a fixed budget
//! ([`RECOVER_BUFFER_LIMIT_BYTES`] for a record and as much for its
//! decompressed chunk), whatever sizes a damaged file declares: a larger
//! record is reported and skipped.
//!
//! The input must be a regular file (recovery seeks in it); the output is
//! written through an exclusive temporary (`lfd-fs`) and never replaces the
//! input.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::{BufReader, BufWriter, ErrorKind, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use serde::Serialize;

use crate::LogError;
use crate::chunk::{chunk_data, chunk_records};
use crate::reader::parse_record_checked;

/// The most bytes `recover` holds for one record, and again for one
/// decompressed chunk: 64 MiB, 64 times the chunks our writer makes. A
/// record or chunk declaring more is reported and skipped (the streaming
/// reader behind `lfd log info` and `lfd convert` may still read it).
pub const RECOVER_BUFFER_LIMIT_BYTES: usize = 64 << 20;

/// Bytes scanned per read while looking for the next valid record.
const SCAN_WINDOW_BYTES: usize = 1 << 20;

/// Most damaged spans listed one by one in a report.
const MAX_SPANS_LISTED: usize = 32;

/// Bytes of the input that did not make it into the output, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LostSpan {
    /// Offset of the first byte skipped (a record's start).
    pub offset: u64,
    /// Bytes skipped from `offset` on; 0 for one record dropped from inside
    /// a chunk that was otherwise copied (`offset` is then the chunk's).
    pub bytes: u64,
    /// Why it was dropped.
    pub reason: String,
}

/// What `recover` salvaged and what it lost.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecoverReport {
    /// The damaged log.
    pub input: PathBuf,
    /// The finished log written.
    pub output: PathBuf,
    /// Size of the input.
    pub input_bytes: u64,
    /// The input had its data-end record: it was a finished log.
    pub input_was_finished: bool,
    /// Messages copied, per channel topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages copied in all.
    pub messages_total: u64,
    /// Messages dropped because their channel's definition was lost.
    pub orphan_messages: u64,
    /// Metadata records copied.
    pub metadata_records: u64,
    /// Attachments copied.
    pub attachments: u64,
    /// Chunks copied.
    pub chunks_recovered: u64,
    /// Chunks dropped (bad CRC, bad compression, broken records).
    pub chunks_lost: u64,
    /// Byte ranges skipped, in file order, the first ones (see
    /// `skipped_spans`).
    pub lost_spans: Vec<LostSpan>,
    /// Count of byte ranges (and records inside copied chunks) skipped.
    pub skipped_spans: u64,
    /// Bytes of the input not carried over: the skipped ranges plus
    /// everything from `stopped_at` to the end.
    pub bytes_lost: u64,
    /// Offset where reading stopped (the input's size when it was read to
    /// its end or its data-end record).
    pub stopped_at: u64,
    /// Why reading stopped before a data-end record; `None` for a finished
    /// input.
    pub stop_reason: Option<String>,
    /// Earliest message log time copied (ns).
    pub first_time_ns: Option<u64>,
    /// Latest message log time copied (ns).
    pub last_time_ns: Option<u64>,
}

impl std::fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "recovered {} -> {}",
            self.input.display(),
            self.output.display()
        )?;
        writeln!(
            f,
            "  {} messages, {} metadata records, {} attachments, {} chunks ({} lost)",
            self.messages_total,
            self.metadata_records,
            self.attachments,
            self.chunks_recovered,
            self.chunks_lost
        )?;
        for (topic, n) in &self.messages {
            writeln!(f, "  {topic:<20} {n:>10}")?;
        }
        if self.orphan_messages > 0 {
            writeln!(
                f,
                "  {} messages dropped: their channel definition was lost",
                self.orphan_messages
            )?;
        }
        for s in &self.lost_spans {
            if s.bytes == 0 {
                writeln!(
                    f,
                    "  dropped a record of the chunk at byte {}: {}",
                    s.offset, s.reason
                )?;
            } else {
                writeln!(
                    f,
                    "  skipped bytes {}..{} ({} bytes): {}",
                    s.offset,
                    s.offset + s.bytes,
                    s.bytes,
                    s.reason
                )?;
            }
        }
        if self.skipped_spans > self.lost_spans.len() as u64 {
            writeln!(
                f,
                "  ... and {} more skipped",
                self.skipped_spans - self.lost_spans.len() as u64
            )?;
        }
        match &self.stop_reason {
            Some(r) if self.stopped_at < self.input_bytes => writeln!(
                f,
                "  stopped at byte {}: {r}; bytes {}..{} were not recovered",
                self.stopped_at, self.stopped_at, self.input_bytes
            )?,
            Some(r) => writeln!(f, "  at the end ({} bytes): {r}", self.input_bytes)?,
            None => writeln!(f, "  the input was a finished log")?,
        }
        write!(
            f,
            "  {} of {} input bytes lost",
            self.bytes_lost, self.input_bytes
        )
    }
}

/// Reads up to `buf.len()` bytes, fewer only at end of input.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Recovers `input` into a finished log at `output`, written through an
/// exclusive temporary beside it and renamed into place. The input must be
/// a regular file other than the output. An input that is not an MCAP file
/// at all (empty, garbage from the first byte) is an `Err`; anything after a
/// valid start gives a report, however little survived.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, LogError> {
    lfd_fs::check_output(output, &[input])?;
    let file = lfd_fs::open_regular(input)?;
    let input_len = file
        .metadata()
        .map_err(|e| LogError::io(input, "stat", e))?
        .len();
    let mut pending = lfd_fs::PendingFile::create(output)?;
    let (mut report, sink) = recover_stream(
        BufReader::with_capacity(1 << 20, file),
        input_len,
        input,
        BufWriter::with_capacity(1 << 18, pending.file_mut()),
        output,
    )?;
    sink.into_inner()
        .map_err(|e| LogError::io(output, "write", e.into_error()))?;
    pending.commit()?;
    report.output = output.to_path_buf();
    Ok(report)
}

/// The input, read at offsets; seeks only when a read is not where the
/// last one ended.
struct Source<R> {
    inner: R,
    cursor: u64,
    len: u64,
    label: PathBuf,
}

impl<R: Read + Seek> Source<R> {
    fn read_at(&mut self, pos: u64, buf: &mut [u8]) -> Result<usize, LogError> {
        let err = |e| LogError::io(&self.label, "read", e);
        if pos != self.cursor {
            self.inner.seek(SeekFrom::Start(pos)).map_err(err)?;
            self.cursor = pos;
        }
        let n = read_full(&mut self.inner, buf).map_err(err)?;
        self.cursor += n as u64;
        Ok(n)
    }

    /// Bytes after `pos`.
    fn remaining(&self, pos: u64) -> u64 {
        self.len.saturating_sub(pos)
    }
}

/// The fixed part of a chunk record, read without its data.
struct ChunkHead {
    uncompressed_size: u64,
    compression: String,
}

/// Opcodes of MCAP's top-level records.
fn is_record_opcode(opcode: u8) -> bool {
    matches!(
        opcode,
        op::HEADER
            | op::FOOTER
            | op::SCHEMA
            | op::CHANNEL
            | op::MESSAGE
            | op::CHUNK
            | op::MESSAGE_INDEX
            | op::CHUNK_INDEX
            | op::ATTACHMENT
            | op::ATTACHMENT_INDEX
            | op::STATISTICS
            | op::METADATA
            | op::METADATA_INDEX
            | op::SUMMARY_OFFSET
            | op::DATA_END
    )
}

/// Checks a chunk record's body whole: header, bounded decompression, CRC,
/// and the framing and parse of every record inside. Returns the
/// decompressed records.
fn decode_chunk(body: &[u8]) -> Result<Vec<u8>, String> {
    let raw = chunk_data(body, RECOVER_BUFFER_LIMIT_BYTES, "recover's memory budget")?;
    for r in chunk_records(&raw) {
        r?;
    }
    Ok(raw)
}

/// The fixed part of a chunk record from the first bytes of its body, if it
/// is consistent with the record's length `len`.
fn parse_chunk_head(buf: &[u8], len: u64) -> Result<ChunkHead, String> {
    let u64_at = |i: usize| {
        buf.get(i..i + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    };
    let (Some(uncompressed_size), Some(name_len)) = (
        u64_at(16),
        buf.get(28..32)
            .map(|b| u32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as usize),
    ) else {
        return Err("chunk header is cut short".into());
    };
    if name_len > 64 {
        return Err(format!("chunk compression name of {name_len} bytes"));
    }
    let (Some(name), Some(compressed_size)) = (buf.get(32..32 + name_len), u64_at(32 + name_len))
    else {
        return Err("chunk header is cut short".into());
    };
    let header_len = 32 + name_len as u64 + 8;
    if len.checked_sub(header_len) != Some(compressed_size) {
        return Err(format!(
            "chunk length {len} disagrees with its header ({header_len} header bytes and \
                 {compressed_size} compressed bytes)"
        ));
    }
    let Ok(compression) = std::str::from_utf8(name) else {
        return Err("chunk compression name is not UTF-8".into());
    };
    Ok(ChunkHead {
        uncompressed_size,
        compression: compression.to_string(),
    })
}

/// What the record at an offset turned out to be.
enum Step {
    /// Handled (copied, or skipped for its content); go on at this offset.
    Next(u64),
    /// A data-end record or footer ending at this offset: the log was
    /// finished.
    Finished(u64),
    /// The input ends exactly here.
    End,
    /// The framing at this offset is broken: resynchronize.
    Broken(String),
}

struct Recovery<W: Write + Seek> {
    out: mcap::Writer<W>,
    out_label: PathBuf,
    schemas: HashSet<u16>,
    channels: HashMap<u16, String>,
    report: RecoverReport,
    /// The body of the record being looked at (at most the budget).
    body: Vec<u8>,
}

impl<W: Write + Seek> Recovery<W> {
    fn write_err(&self, source: mcap::McapError) -> LogError {
        LogError::Write {
            path: self.out_label.clone(),
            source,
        }
    }

    fn lose(&mut self, offset: u64, bytes: u64, reason: String) {
        self.report.skipped_spans += 1;
        self.report.bytes_lost += bytes;
        if self.report.lost_spans.len() < MAX_SPANS_LISTED {
            self.report.lost_spans.push(LostSpan {
                offset,
                bytes,
                reason,
            });
        }
    }

    /// Copies one parsed record. `Ok(Some(reason))` means it was skipped.
    fn apply(&mut self, record: Record<'_>) -> Result<Option<String>, LogError> {
        match record {
            Record::Schema { header, data } => {
                if header.id == 0 {
                    return Ok(Some("schema record with id 0".into()));
                }
                if let Err(e) =
                    self.out
                        .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                {
                    return Ok(Some(format!("schema {} ({}): {e}", header.id, header.name)));
                }
                self.schemas.insert(header.id);
            }
            Record::Channel(c) => {
                if c.schema_id != 0 && !self.schemas.contains(&c.schema_id) {
                    return Ok(Some(format!(
                        "channel {} refers to schema {}, whose definition was lost",
                        c.topic, c.schema_id
                    )));
                }
                if let Err(e) = self.out.add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                ) {
                    return Ok(Some(format!("channel {} ({}): {e}", c.id, c.topic)));
                }
                self.channels.insert(c.id, c.topic);
            }
            Record::Message { header, data } => {
                let Some(topic) = self.channels.get(&header.channel_id) else {
                    self.report.orphan_messages += 1;
                    return Ok(None);
                };
                *self.report.messages.entry(topic.clone()).or_default() += 1;
                self.out
                    .write_to_known_channel(&header, &data)
                    .map_err(|e| self.write_err(e))?;
                let r = &mut self.report;
                r.messages_total += 1;
                let t = header.log_time;
                r.first_time_ns = Some(r.first_time_ns.map_or(t, |f| f.min(t)));
                r.last_time_ns = Some(r.last_time_ns.map_or(t, |l| l.max(t)));
            }
            Record::Metadata(m) => {
                self.out.write_metadata(&m).map_err(|e| self.write_err(e))?;
                self.report.metadata_records += 1;
            }
            Record::Attachment { header, data, .. } => {
                self.out
                    .attach(&mcap::Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data,
                    })
                    .map_err(|e| self.write_err(e))?;
                self.report.attachments += 1;
            }
            // Indexes, statistics and summary records are rebuilt by the
            // writer; headers are our own.
            _ => {}
        }
        Ok(None)
    }

    /// Reads the body of the record at `pos` (`len` bytes, within the
    /// budget) into `self.body`; `false` if the input ends first.
    fn read_body<R: Read + Seek>(
        &mut self,
        src: &mut Source<R>,
        pos: u64,
        len: u64,
    ) -> Result<bool, LogError> {
        let len = usize::try_from(len).unwrap_or(usize::MAX);
        self.body.clear();
        self.body.resize(len.min(RECOVER_BUFFER_LIMIT_BYTES), 0);
        let got = src.read_at(pos + 9, &mut self.body)?;
        Ok(got == len)
    }

    /// The fixed part of the chunk record at `pos` (body `len` bytes), if
    /// it is consistent with that length. A chunk within the budget is
    /// read whole into `self.body` on the way (one read, no seek back).
    fn chunk_head<R: Read + Seek>(
        &mut self,
        src: &mut Source<R>,
        pos: u64,
        len: u64,
    ) -> Result<Result<ChunkHead, String>, LogError> {
        if len <= RECOVER_BUFFER_LIMIT_BYTES as u64 {
            if !self.read_body(src, pos, len)? {
                return Ok(Err("the file ends inside the chunk".into()));
            }
            return Ok(parse_chunk_head(&self.body, len));
        }
        // start, end (16), uncompressed size (8), CRC (4), name length (4),
        // name (short), compressed size (8).
        let mut buf = [0u8; 32 + 64 + 8];
        let n = src.read_at(pos + 9, &mut buf)?;
        Ok(parse_chunk_head(&buf[..n], len))
    }

    /// Copies the records of a checked chunk at `pos`.
    fn copy_chunk(&mut self, pos: u64, raw: &[u8]) -> Result<(), LogError> {
        for r in chunk_records(raw) {
            let Ok(r) = r else { break }; // checked by decode_chunk
            if let Some(reason) = self.apply(r)? {
                // One bad definition inside a good chunk: note it, go on.
                self.lose(pos, 0, reason);
            }
        }
        Ok(())
    }

    /// Reads and handles the record at `pos`.
    fn step<R: Read + Seek>(&mut self, src: &mut Source<R>, pos: u64) -> Result<Step, LogError> {
        if src.remaining(pos) == 0 {
            return Ok(Step::End);
        }
        let mut head = [0u8; 9];
        if src.read_at(pos, &mut head)? < head.len() {
            return Ok(Step::Broken("the file ends inside a record header".into()));
        }
        let opcode = head[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(len_bytes);
        let remaining = src.remaining(pos + 9);
        if opcode == op::CHUNK && len == u64::MAX {
            return Ok(Step::Broken(
                "unfinished chunk: its length is still the writer's placeholder (the writer \
                 stopped while filling it)"
                    .into(),
            ));
        }
        if len > remaining {
            return Ok(Step::Broken(format!(
                "record (opcode {opcode:#04x}) claims {len} bytes but only {remaining} follow"
            )));
        }
        let end = pos + 9 + len;
        let record_bytes = 9 + len;
        if opcode >= 0x80 {
            // Private records are not ours to copy.
            return Ok(Step::Next(end));
        }
        if !is_record_opcode(opcode) {
            return Ok(Step::Broken(format!("unknown record opcode {opcode:#04x}")));
        }
        if opcode == op::CHUNK {
            let head = match self.chunk_head(src, pos, len)? {
                Ok(h) => h,
                Err(reason) => return Ok(Step::Broken(reason)),
            };
            if head.uncompressed_size > RECOVER_BUFFER_LIMIT_BYTES as u64
                || len > RECOVER_BUFFER_LIMIT_BYTES as u64
            {
                self.report.chunks_lost += 1;
                self.lose(
                    pos,
                    record_bytes,
                    format!(
                        "chunk of {len} bytes ({} uncompressed) is over recover's memory \
                         budget of {RECOVER_BUFFER_LIMIT_BYTES} bytes",
                        head.uncompressed_size
                    ),
                );
                return Ok(Step::Next(end));
            }
            // Within the budget: chunk_head read the body.
            match decode_chunk(&self.body) {
                Ok(raw) => {
                    self.copy_chunk(pos, &raw)?;
                    self.report.chunks_recovered += 1;
                }
                Err(reason) => {
                    self.report.chunks_lost += 1;
                    self.lose(pos, record_bytes, reason);
                }
            }
            return Ok(Step::Next(end));
        }
        if len > RECOVER_BUFFER_LIMIT_BYTES as u64 {
            self.lose(
                pos,
                record_bytes,
                format!(
                    "record (opcode {opcode:#04x}) of {len} bytes is over recover's memory \
                     budget of {RECOVER_BUFFER_LIMIT_BYTES} bytes"
                ),
            );
            return Ok(Step::Next(end));
        }
        if !self.read_body(src, pos, len)? {
            return Ok(Step::Broken("the file ends inside the record".into()));
        }
        let body = std::mem::take(&mut self.body);
        let step = match parse_record_checked(opcode, &body) {
            Err(e) => Step::Broken(format!("record (opcode {opcode:#04x}): {e}")),
            Ok(_) if matches!(opcode, op::DATA_END | op::FOOTER) => Step::Finished(end),
            Ok(r) => {
                if let Some(reason) = self.apply(r)? {
                    self.lose(pos, record_bytes, reason);
                }
                Step::Next(end)
            }
        };
        self.body = body;
        Ok(step)
    }

    /// Whether a whole, valid record starts at `q`: a chunk that checks out
    /// (or a consistent chunk header over the budget), or another record
    /// that parses and is followed by the end of the file or a plausible
    /// record header.
    fn valid_at<R: Read + Seek>(
        &mut self,
        src: &mut Source<R>,
        q: u64,
        opcode: u8,
        len: u64,
    ) -> Result<bool, LogError> {
        if opcode == op::CHUNK {
            let Ok(head) = self.chunk_head(src, q, len)? else {
                return Ok(false);
            };
            if head.uncompressed_size > RECOVER_BUFFER_LIMIT_BYTES as u64
                || len > RECOVER_BUFFER_LIMIT_BYTES as u64
            {
                return Ok(matches!(head.compression.as_str(), "" | "zstd" | "lz4"));
            }
            return Ok(decode_chunk(&self.body).is_ok());
        }
        if len > RECOVER_BUFFER_LIMIT_BYTES as u64 || !self.read_body(src, q, len)? {
            return Ok(false);
        }
        if parse_record_checked(opcode, &self.body).is_err() {
            return Ok(false);
        }
        let next = q + 9 + len;
        if src.remaining(next) == 0 {
            return Ok(true);
        }
        let mut head = [0u8; 9];
        if src.read_at(next, &mut head)? < head.len() {
            return Ok(false);
        }
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&head[1..]);
        let next_len = u64::from_le_bytes(len_bytes);
        Ok(is_record_opcode(head[0])
            && (next_len <= src.remaining(next + 9)
                || head[0] == op::CHUNK && next_len == u64::MAX))
    }

    /// The offset of the next valid record at or after `from`, if any.
    fn find_sync<R: Read + Seek>(
        &mut self,
        src: &mut Source<R>,
        from: u64,
    ) -> Result<Option<u64>, LogError> {
        let mut window = vec![0u8; SCAN_WINDOW_BYTES + 8];
        let mut base = from;
        while src.remaining(base) >= 9 {
            let n = src.read_at(base, &mut window)?;
            if n < 9 {
                break;
            }
            let candidates = (n - 8).min(SCAN_WINDOW_BYTES);
            for i in 0..candidates {
                let opcode = window[i];
                if !is_record_opcode(opcode) {
                    continue;
                }
                let mut len_bytes = [0u8; 8];
                len_bytes.copy_from_slice(&window[i + 1..i + 9]);
                let len = u64::from_le_bytes(len_bytes);
                let q = base + i as u64;
                if len > src.remaining(q + 9) {
                    continue;
                }
                if self.valid_at(src, q, opcode, len)? {
                    return Ok(Some(q));
                }
            }
            base += candidates as u64;
        }
        Ok(None)
    }
}

/// The recovery on any seekable byte source and sink: used by [`recover`]
/// and by the fuzz targets. `input_len` bounds record lengths before
/// anything is allocated.
pub fn recover_stream<R: Read + Seek, W: Write + Seek>(
    mut input: R,
    input_len: u64,
    input_label: &Path,
    sink: W,
    output_label: &Path,
) -> Result<(RecoverReport, W), LogError> {
    let mut magic = [0u8; 8];
    let n = read_full(&mut input, &mut magic).map_err(|e| LogError::io(input_label, "read", e))?;
    if n < magic.len() || magic != mcap::MAGIC {
        let reason = if input_len == 0 && n == 0 {
            "the file is empty: not an MCAP file".to_string()
        } else if n < magic.len() {
            format!("not an MCAP file: {n} bytes, too short to hold the MCAP magic")
        } else {
            "not an MCAP file: it does not start with the MCAP magic".to_string()
        };
        return Err(LogError::Corrupt {
            path: input_label.to_path_buf(),
            offset: 0,
            reason,
        });
    }
    let out = mcap::WriteOptions::new()
        .profile("lfd")
        .library(format!(
            "lfd-log/{} recover ({})",
            crate::metadata::SOFTWARE_VERSION,
            mcap::LIBRARY_IDENTIFIER
        ))
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 20))
        .compression_threads(0)
        .create(sink)
        .map_err(|source| LogError::Write {
            path: output_label.to_path_buf(),
            source,
        })?;
    let mut rec = Recovery {
        out,
        out_label: output_label.to_path_buf(),
        schemas: HashSet::new(),
        channels: HashMap::new(),
        body: Vec::new(),
        report: RecoverReport {
            input: input_label.to_path_buf(),
            output: output_label.to_path_buf(),
            input_bytes: input_len,
            input_was_finished: false,
            messages: BTreeMap::new(),
            messages_total: 0,
            orphan_messages: 0,
            metadata_records: 0,
            attachments: 0,
            chunks_recovered: 0,
            chunks_lost: 0,
            lost_spans: Vec::new(),
            skipped_spans: 0,
            bytes_lost: 0,
            stopped_at: 0,
            stop_reason: None,
            first_time_ns: None,
            last_time_ns: None,
        },
    };
    let mut src = Source {
        inner: input,
        cursor: magic.len() as u64,
        len: input_len,
        label: input_label.to_path_buf(),
    };

    let mut pos: u64 = magic.len() as u64;
    let stop_reason: Option<String> = loop {
        match rec.step(&mut src, pos)? {
            Step::Next(next) => pos = next,
            Step::Finished(end) => {
                rec.report.input_was_finished = true;
                pos = end;
                break None;
            }
            Step::End => {
                break Some(
                    "the file ends without a data-end record: the log was not finished".into(),
                );
            }
            Step::Broken(reason) => match rec.find_sync(&mut src, pos + 1)? {
                Some(next) => {
                    rec.lose(
                        pos,
                        next - pos,
                        format!("{reason}; reading resumed at the next valid record"),
                    );
                    pos = next;
                }
                None if src.remaining(pos) > 9 => {
                    break Some(format!("{reason}; no valid record follows"));
                }
                None => break Some(reason),
            },
        }
    };

    rec.report.stopped_at = pos;
    if stop_reason.is_some() {
        rec.report.bytes_lost += input_len.saturating_sub(pos);
    }
    rec.report.stop_reason = stop_reason;
    let Recovery {
        mut out,
        out_label,
        report,
        ..
    } = rec;
    out.finish().map_err(|source| LogError::Write {
        path: out_label.clone(),
        source,
    })?;
    Ok((report, out.into_inner()))
}
