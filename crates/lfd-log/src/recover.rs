//! `recover`: turns a truncated or damaged log (a crashed recording's
//! `.partial`) into a finished one holding every record that is still
//! intact.
//!
//! The input is walked record by record with our own framing (opcode and
//! length), so every offset is known and a damaged chunk whose framing is
//! intact can be skipped without losing what follows. Chunks are checked
//! whole (decompressed with a bounded size, CRC verified) before any of their
//! records is copied, so nothing half-valid reaches the output. Memory is
//! bounded by the largest chunk.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::io::{BufReader, BufWriter, ErrorKind, Read, Seek, Write};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use serde::Serialize;

use crate::reader::{RECORD_LENGTH_LIMIT, parse_record_checked};
use crate::{LogError, sibling_with_suffix};

/// Most damaged spans listed one by one in a report.
const MAX_SPANS_LISTED: usize = 32;

/// Bytes of the input that did not make it into the output, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LostSpan {
    /// Offset of the record in the input.
    pub offset: u64,
    /// Its size.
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
    /// Damaged records skipped, first ones (see `skipped_spans`).
    pub lost_spans: Vec<LostSpan>,
    /// Count of damaged records skipped.
    pub skipped_spans: u64,
    /// Bytes of the input not carried over: skipped records plus everything
    /// after the point where reading stopped.
    pub bytes_lost: u64,
    /// Offset where reading stopped.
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
            writeln!(
                f,
                "  skipped {} bytes at {}: {}",
                s.bytes, s.offset, s.reason
            )?;
        }
        if self.skipped_spans > self.lost_spans.len() as u64 {
            writeln!(
                f,
                "  ... {} more damaged records skipped",
                self.skipped_spans - self.lost_spans.len() as u64
            )?;
        }
        match &self.stop_reason {
            Some(r) => writeln!(
                f,
                "  stopped at byte {} of {}: {r}",
                self.stopped_at, self.input_bytes
            )?,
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

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// Recovers `input` into a finished log at `output` (written to a temporary
/// name, then renamed). An input that is not an MCAP file at all (empty,
/// garbage from the first byte) is an `Err`; anything after a valid start
/// gives a report, however little survived.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, LogError> {
    if same_file(input, output) {
        return Err(LogError::usage(
            output,
            "recover writes a new file: the output must differ from the input",
        ));
    }
    let file = File::open(input).map_err(|e| LogError::io(input, "open", e))?;
    let input_len = file
        .metadata()
        .map_err(|e| LogError::io(input, "stat", e))?
        .len();
    let tmp = sibling_with_suffix(output, ".recovering");
    let out = File::create(&tmp).map_err(|e| LogError::io(&tmp, "create", e))?;
    let result = recover_stream(
        BufReader::with_capacity(1 << 20, file),
        input_len,
        input,
        BufWriter::with_capacity(1 << 18, out),
        &tmp,
    )
    .and_then(|(report, sink)| {
        let file = sink
            .into_inner()
            .map_err(|e| LogError::io(&tmp, "flush", e.into_error()))?;
        file.sync_all().map_err(|e| LogError::io(&tmp, "sync", e))?;
        std::fs::rename(&tmp, output)
            .map_err(|e| LogError::io(&tmp, format!("rename to {}", output.display()), e))?;
        Ok(report)
    });
    match result {
        Ok(mut report) => {
            report.output = output.to_path_buf();
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

struct Recovery<W: Write + Seek> {
    out: mcap::Writer<W>,
    out_label: PathBuf,
    schemas: HashSet<u16>,
    channels: HashMap<u16, String>,
    report: RecoverReport,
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

    /// Checks a whole chunk, then copies its records. `Err(reason)`: the
    /// chunk was dropped whole.
    fn chunk(&mut self, body: &[u8]) -> Result<Result<(), String>, LogError> {
        let (header, data) = match parse_record_checked(op::CHUNK, body) {
            Ok(Record::Chunk { header, data }) => (header, data),
            Ok(_) => return Ok(Err("not a chunk".into())),
            Err(e) => return Ok(Err(format!("chunk header: {e}"))),
        };
        let Some(size) = usize::try_from(header.uncompressed_size)
            .ok()
            .filter(|&s| s <= RECORD_LENGTH_LIMIT)
        else {
            return Ok(Err(format!(
                "chunk claims {} uncompressed bytes (limit {RECORD_LENGTH_LIMIT})",
                header.uncompressed_size
            )));
        };
        let raw: Cow<'_, [u8]> = match header.compression.as_str() {
            "" => Cow::Borrowed(&data[..]),
            "zstd" => match zstd::bulk::decompress(&data, size) {
                Ok(v) => Cow::Owned(v),
                Err(e) => return Ok(Err(format!("zstd: {e}"))),
            },
            other => return Ok(Err(format!("unsupported chunk compression `{other}`"))),
        };
        if raw.len() != size {
            return Ok(Err(format!(
                "chunk holds {} uncompressed bytes, its header says {size}",
                raw.len()
            )));
        }
        if header.uncompressed_crc != 0 {
            let crc = crc32fast::hash(&raw);
            if crc != header.uncompressed_crc {
                return Ok(Err(format!(
                    "chunk CRC mismatch (stored {:08x}, computed {crc:08x})",
                    header.uncompressed_crc
                )));
            }
        }
        let mut records = Vec::new();
        let mut i = 0usize;
        while i < raw.len() {
            let Some(head) = raw.get(i..i + 9) else {
                return Ok(Err(format!("chunk ends inside a record header at {i}")));
            };
            let opcode = head[0];
            let mut len_bytes = [0u8; 8];
            len_bytes.copy_from_slice(&head[1..9]);
            let len = u64::from_le_bytes(len_bytes);
            let Some(end) = usize::try_from(len)
                .ok()
                .and_then(|l| (i + 9).checked_add(l))
                .filter(|&e| e <= raw.len())
            else {
                return Ok(Err(format!("record at {i} in chunk overruns the chunk")));
            };
            match parse_record_checked(opcode, &raw[i + 9..end]) {
                Ok(r) => records.push(r),
                Err(e) => return Ok(Err(format!("record at {i} in chunk: {e}"))),
            }
            i = end;
        }
        for r in records {
            if let Some(reason) = self.apply(r)? {
                // One bad definition inside a good chunk: note it, go on.
                self.lose(0, 0, reason);
            }
        }
        Ok(Ok(()))
    }
}

/// The recovery on any byte source and sink: used by [`recover`] and by
/// the fuzz targets. `input_len` bounds record lengths before anything is
/// allocated.
pub fn recover_stream<R: Read, W: Write + Seek>(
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
            "the file is empty".to_string()
        } else {
            format!("not an MCAP file: the first {n} bytes are not the MCAP magic")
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

    let mut pos: u64 = magic.len() as u64;
    let mut body = Vec::new();
    let stop_reason: Option<String> = loop {
        let mut head = [0u8; 9];
        let n =
            read_full(&mut input, &mut head).map_err(|e| LogError::io(input_label, "read", e))?;
        if n == 0 {
            break Some(format!(
                "the file ends after byte {pos} without a data-end record: the log was not finished"
            ));
        }
        if n < head.len() {
            break Some(format!(
                "the file ends inside a record header at byte {pos}"
            ));
        }
        let opcode = head[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(len_bytes);
        let remaining = input_len.saturating_sub(pos + 9);
        if opcode == op::CHUNK && len == u64::MAX {
            break Some(format!(
                "unfinished chunk at byte {pos}: the writer stopped while filling it, so its \
                 messages (at most one chunk interval) never reached the file"
            ));
        }
        if len > remaining {
            break Some(format!(
                "record (opcode {opcode:#04x}) at byte {pos} claims {len} bytes but only {remaining} \
                 remain: the file is truncated"
            ));
        }
        let Some(len_usize) = usize::try_from(len)
            .ok()
            .filter(|&l| l <= RECORD_LENGTH_LIMIT)
        else {
            break Some(format!(
                "record (opcode {opcode:#04x}) at byte {pos} claims {len} bytes, over the limit \
                 of {RECORD_LENGTH_LIMIT}"
            ));
        };
        body.clear();
        body.resize(len_usize, 0);
        let got =
            read_full(&mut input, &mut body).map_err(|e| LogError::io(input_label, "read", e))?;
        if got < len_usize {
            break Some(format!("the file ends inside the record at byte {pos}"));
        }
        let record_bytes = 9 + len;
        let end = pos + record_bytes;
        match opcode {
            op::DATA_END | op::FOOTER => {
                rec.report.input_was_finished = true;
                pos = end;
                break None;
            }
            op::CHUNK => match rec.chunk(&body)? {
                Ok(()) => rec.report.chunks_recovered += 1,
                Err(reason) => {
                    rec.report.chunks_lost += 1;
                    rec.lose(pos, record_bytes, reason);
                }
            },
            op::HEADER
            | op::MESSAGE_INDEX
            | op::CHUNK_INDEX
            | op::ATTACHMENT_INDEX
            | op::STATISTICS
            | op::METADATA_INDEX
            | op::SUMMARY_OFFSET => {}
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA | op::ATTACHMENT => {
                match parse_record_checked(opcode, &body) {
                    Ok(r) => {
                        if let Some(reason) = rec.apply(r)? {
                            rec.lose(pos, record_bytes, reason);
                        }
                    }
                    Err(e) => rec.lose(pos, record_bytes, format!("opcode {opcode:#04x}: {e}")),
                }
            }
            // Private records (>= 0x80) are not ours to copy.
            o if o >= 0x80 => {}
            other => rec.lose(
                pos,
                record_bytes,
                format!("unknown record opcode {other:#04x}"),
            ),
        }
        pos = end;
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
