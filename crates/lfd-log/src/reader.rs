//! The streaming reader: fed from the file in pieces through mcap's sans-io
//! `LinearReader`, so memory is bounded by the largest chunk, never the file.
//! Chunks are handed to us whole and decoded by `chunk` (bounded
//! decompression, CRC, every inner record's length checked against the
//! chunk), not by the `mcap` crate.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{ErrorKind, Read};
use std::path::{Path, PathBuf};

use lfd_rmp::CanFrame;
use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::LogError;
use crate::can_record::{CAN_ENCODING, decode_can_record};
use crate::chunk::{chunk_data, framed_at};
use crate::records::{
    CAN_RX_TOPIC, CAN_TX_TOPIC, Direction, EPISODE_TOPIC, EpisodeEvent, JSON_ENCODING,
    STATUS_TOPIC, StatusRecord, TELEOP_TOPIC, TeleopCommand,
};

/// Largest record (or uncompressed chunk) the readers accept, so a corrupt
/// length cannot make them allocate without bound.
pub const RECORD_LENGTH_LIMIT: usize = 256 * 1024 * 1024;

/// Read size bounds for feeding the sans-io reader.
const MIN_READ: usize = 64 * 1024;
const MAX_READ: usize = 1024 * 1024;

/// One item of a log, in file order.
#[derive(Debug, Clone, PartialEq)]
pub enum LogRecord {
    /// A frame on `/can/rx` or `/can/tx`.
    Can {
        /// Which channel.
        dir: Direction,
        /// Interface index.
        iface: u8,
        /// Log time (ns since the Unix epoch).
        time_ns: u64,
        /// The frame.
        frame: CanFrame,
    },
    /// A decoded status cycle on `/rmp/status`.
    Status {
        /// Log time (ns).
        time_ns: u64,
        /// The record.
        rec: StatusRecord,
    },
    /// A teacher command on `/teleop/command`.
    Teleop {
        /// Log time (ns).
        time_ns: u64,
        /// The command.
        cmd: TeleopCommand,
    },
    /// An episode event on `/episode`.
    Episode {
        /// Log time (ns).
        time_ns: u64,
        /// The event.
        ev: EpisodeEvent,
    },
    /// A message on any other JSON channel.
    Json {
        /// Channel topic.
        channel: String,
        /// Log time (ns).
        time_ns: u64,
        /// The parsed value.
        value: serde_json::Value,
    },
    /// A Metadata record.
    Metadata {
        /// Record name (`lfd`, `lfd.interfaces`, ...).
        name: String,
        /// Its map.
        map: BTreeMap<String, String>,
    },
    /// An attachment.
    Attachment {
        /// Attachment name.
        name: String,
        /// Media type.
        media_type: String,
        /// Contents.
        data: Vec<u8>,
    },
}

/// What a channel carries, decided from its topic and message encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ChannelKind {
    Can(Direction),
    Status,
    Teleop,
    Episode,
    Json,
    /// A channel of no convention of ours: counted, not decoded.
    Other,
}

#[derive(Debug, Clone)]
pub(crate) struct ChannelInfo {
    pub topic: String,
    pub message_encoding: String,
    pub schema_id: u16,
    pub kind: ChannelKind,
}

fn classify(topic: &str, encoding: &str) -> ChannelKind {
    match (encoding, topic) {
        (CAN_ENCODING, CAN_RX_TOPIC) => ChannelKind::Can(Direction::Rx),
        (CAN_ENCODING, CAN_TX_TOPIC) => ChannelKind::Can(Direction::Tx),
        (JSON_ENCODING, STATUS_TOPIC) => ChannelKind::Status,
        (JSON_ENCODING, TELEOP_TOPIC) => ChannelKind::Teleop,
        (JSON_ENCODING, EPISODE_TOPIC) => ChannelKind::Episode,
        (JSON_ENCODING, _) => ChannelKind::Json,
        _ => ChannelKind::Other,
    }
}

/// An item including messages of foreign channels, for `info`.
#[derive(Debug)]
pub(crate) enum Item {
    /// A message; `record` is `None` for a foreign channel.
    Message {
        channel_id: u16,
        time_ns: u64,
        record: Option<LogRecord>,
    },
    /// A message that did not decode.
    Bad { channel_id: u16, error: LogError },
    /// Metadata or attachment.
    Record(LogRecord),
}

/// Whether an Attachment record body is long enough for mcap's parser,
/// which slices without checking (a short body would panic it).
fn attachment_body_ok(body: &[u8]) -> bool {
    let mut pos: usize = 16; // log_time, create_time
    for _ in 0..2 {
        let Some(len_bytes) = body.get(pos..pos + 4) else {
            return false;
        };
        let len = u32::from_le_bytes([len_bytes[0], len_bytes[1], len_bytes[2], len_bytes[3]]);
        let Some(next) = pos.checked_add(4).and_then(|p| p.checked_add(len as usize)) else {
            return false;
        };
        pos = next;
    }
    // data_len (8) then at least the CRC (4).
    pos.checked_add(12).is_some_and(|end| end <= body.len())
}

/// `mcap::parse_record` with the guards it lacks.
pub(crate) fn parse_record_checked(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    if opcode == op::ATTACHMENT && !attachment_body_ok(body) {
        return Err(format!(
            "attachment record of {} bytes is truncated",
            body.len()
        ));
    }
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

/// Turns a LinearReader error into words a user can act on.
pub(crate) fn explain(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::UnexpectedEof => {
            "the file ends in the middle of a record: the log was not finished (crash or copy \
             in progress); `lfd log recover` salvages what is complete"
                .to_string()
        }
        mcap::McapError::BadMagic => {
            "the MCAP magic at the end of the file is damaged or missing".to_string()
        }
        other => other.to_string(),
    }
}

/// Streams the records of a log. Yields `Err` for a message that does not
/// decode and goes on; yields one `Err` and stops when the file itself is
/// broken (truncated, bad CRC). Messages of channels that follow none of our
/// conventions are skipped and counted ([`LogReader::skipped_messages`]).
pub struct LogReader<R: Read = File> {
    source: R,
    path: PathBuf,
    reader: LinearReader,
    channels: HashMap<u16, ChannelInfo>,
    /// Schema name and data by id (the data for copying a log:
    /// `rebuild_foxglove`).
    schemas: HashMap<u16, (String, Vec<u8>)>,
    bytes_read: u64,
    /// Records seen so far (to tell "not MCAP" from "damaged MCAP").
    records: u64,
    /// The decompressed records of the chunk being read, and where the
    /// next one starts (`chunk_pos == chunk.len()`: none left).
    chunk: Vec<u8>,
    chunk_pos: usize,
    done: bool,
    skipped: u64,
}

impl<R: Read> std::fmt::Debug for LogReader<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogReader")
            .field("path", &self.path)
            .field("bytes_read", &self.bytes_read)
            .field("done", &self.done)
            .finish_non_exhaustive()
    }
}

impl LogReader<File> {
    /// Opens a log file. Anything but a regular file (a FIFO, a terminal, a
    /// directory) is refused at once instead of hanging or being misread.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let file = lfd_fs::open_regular(path)?;
        Ok(Self::from_reader(file, path))
    }
}

impl<R: Read> LogReader<R> {
    /// Reads a log from any byte source; `label` names it in errors.
    pub fn from_reader(source: R, label: &Path) -> Self {
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT);
        Self {
            source,
            path: label.to_path_buf(),
            reader: LinearReader::new_with_options(options),
            channels: HashMap::new(),
            schemas: HashMap::new(),
            bytes_read: 0,
            records: 0,
            chunk: Vec::new(),
            chunk_pos: 0,
            done: false,
            skipped: 0,
        }
    }

    /// Bytes taken from the source so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    /// Messages skipped because their channel follows none of our conventions.
    pub fn skipped_messages(&self) -> u64 {
        self.skipped
    }

    pub(crate) fn channel(&self, id: u16) -> Option<&ChannelInfo> {
        self.channels.get(&id)
    }

    pub(crate) fn schema_name(&self, id: u16) -> Option<&str> {
        self.schemas.get(&id).map(|(name, _)| name.as_str())
    }

    /// The schema name and text of a channel (empty text when the data is
    /// not UTF-8).
    pub(crate) fn schema_of(&self, channel_id: u16) -> Option<(String, String)> {
        let info = self.channels.get(&channel_id)?;
        let (name, data) = self.schemas.get(&info.schema_id)?;
        Some((
            name.clone(),
            String::from_utf8(data.clone()).unwrap_or_default(),
        ))
    }

    /// The next item, including foreign-channel messages.
    pub(crate) fn next_item(&mut self) -> Option<Result<Item, LogError>> {
        if self.done {
            return None;
        }
        loop {
            if self.chunk_pos < self.chunk.len() {
                match framed_at(&self.chunk, self.chunk_pos) {
                    Ok(Some((opcode, body))) => {
                        self.chunk_pos = body.end;
                        let out = handle_record(
                            &mut self.channels,
                            &mut self.schemas,
                            &self.path,
                            self.bytes_read,
                            opcode,
                            &self.chunk[body],
                        );
                        if let Some(out) = out {
                            return Some(out);
                        }
                        continue;
                    }
                    Ok(None) => self.chunk_pos = self.chunk.len(),
                    Err(reason) => {
                        self.done = true;
                        self.chunk_pos = self.chunk.len();
                        return Some(Err(LogError::Corrupt {
                            path: self.path.clone(),
                            offset: self.bytes_read,
                            reason,
                        }));
                    }
                }
            }
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => {
                    self.done = true;
                    let magic_len = mcap::MAGIC.len() as u64;
                    let (offset, reason) = match e {
                        // Not even the magic: not a log, not a cut one.
                        mcap::McapError::UnexpectedEof if self.bytes_read == 0 => {
                            (0, "the file is empty: not an MCAP file".to_string())
                        }
                        mcap::McapError::UnexpectedEof if self.bytes_read < magic_len => (
                            0,
                            format!(
                                "not an MCAP file: {} bytes, too short to hold the MCAP magic",
                                self.bytes_read
                            ),
                        ),
                        mcap::McapError::BadMagic
                            if self.bytes_read <= magic_len || self.records == 0 =>
                        {
                            (
                                0,
                                "not an MCAP file: it does not start with the MCAP magic"
                                    .to_string(),
                            )
                        }
                        e => (self.bytes_read, explain(&e)),
                    };
                    return Some(Err(LogError::Corrupt {
                        path: self.path.clone(),
                        offset,
                        reason,
                    }));
                }
                Some(Ok(event)) => event,
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need.clamp(MIN_READ, MAX_READ));
                    let n = loop {
                        match self.source.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                            Err(e) => {
                                self.done = true;
                                return Some(Err(LogError::io(&self.path, "read", e)));
                            }
                        }
                    };
                    self.reader.notify_read(n);
                    self.bytes_read += n as u64;
                }
                LinearReadEvent::Record { opcode, data } if opcode == op::CHUNK => {
                    self.records += 1;
                    match chunk_data(data, RECORD_LENGTH_LIMIT, "the reader's record limit") {
                        Ok(raw) => {
                            self.chunk = raw;
                            self.chunk_pos = 0;
                        }
                        Err(reason) => {
                            self.done = true;
                            return Some(Err(LogError::Corrupt {
                                path: self.path.clone(),
                                offset: self.bytes_read,
                                reason,
                            }));
                        }
                    }
                }
                LinearReadEvent::Record { opcode, data } => {
                    self.records += 1;
                    let out = handle_record(
                        &mut self.channels,
                        &mut self.schemas,
                        &self.path,
                        self.bytes_read,
                        opcode,
                        data,
                    );
                    if let Some(out) = out {
                        return Some(out);
                    }
                }
            }
        }
    }
}

fn bad_message(path: &Path, channel: &str, time_ns: u64, reason: impl ToString) -> LogError {
    LogError::BadMessage {
        path: path.to_path_buf(),
        channel: channel.to_string(),
        time_ns,
        reason: reason.to_string(),
    }
}

fn handle_record(
    channels: &mut HashMap<u16, ChannelInfo>,
    schemas: &mut HashMap<u16, (String, Vec<u8>)>,
    path: &Path,
    offset: u64,
    opcode: u8,
    data: &[u8],
) -> Option<Result<Item, LogError>> {
    let record = match parse_record_checked(opcode, data) {
        Ok(r) => r,
        Err(reason) => {
            return Some(Err(LogError::Corrupt {
                path: path.to_path_buf(),
                offset,
                reason: format!("record with opcode {opcode:#04x}: {reason}"),
            }));
        }
    };
    let item = match record {
        Record::Schema { header, data } => {
            schemas.insert(header.id, (header.name, data.into_owned()));
            return None;
        }
        Record::Channel(c) => {
            let kind = classify(&c.topic, &c.message_encoding);
            channels.insert(
                c.id,
                ChannelInfo {
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    schema_id: c.schema_id,
                    kind,
                },
            );
            return None;
        }
        Record::Message { header, data } => {
            let time_ns = header.log_time;
            let channel_id = header.channel_id;
            let Some(info) = channels.get(&channel_id) else {
                let name = format!("#{channel_id}");
                return Some(Ok(Item::Bad {
                    channel_id,
                    error: bad_message(path, &name, time_ns, "unknown channel id"),
                }));
            };
            let topic = info.topic.as_str();
            let decoded: Result<Option<LogRecord>, String> = match info.kind {
                ChannelKind::Can(dir) => decode_can_record(&data)
                    .map(|(iface, frame)| {
                        Some(LogRecord::Can {
                            dir,
                            iface,
                            time_ns,
                            frame,
                        })
                    })
                    .map_err(|e| e.to_string()),
                ChannelKind::Status => serde_json::from_slice(&data)
                    .map(|rec| Some(LogRecord::Status { time_ns, rec }))
                    .map_err(|e| e.to_string()),
                ChannelKind::Teleop => serde_json::from_slice(&data)
                    .map(|cmd| Some(LogRecord::Teleop { time_ns, cmd }))
                    .map_err(|e| e.to_string()),
                ChannelKind::Episode => serde_json::from_slice(&data)
                    .map(|ev| Some(LogRecord::Episode { time_ns, ev }))
                    .map_err(|e| e.to_string()),
                ChannelKind::Json => serde_json::from_slice(&data)
                    .map(|value| {
                        Some(LogRecord::Json {
                            channel: topic.to_string(),
                            time_ns,
                            value,
                        })
                    })
                    .map_err(|e| e.to_string()),
                ChannelKind::Other => Ok(None),
            };
            match decoded {
                Ok(record) => Ok(Item::Message {
                    channel_id,
                    time_ns,
                    record,
                }),
                Err(reason) => Ok(Item::Bad {
                    channel_id,
                    error: bad_message(path, topic, time_ns, reason),
                }),
            }
        }
        Record::Metadata(m) => Ok(Item::Record(LogRecord::Metadata {
            name: m.name,
            map: m.metadata,
        })),
        Record::Attachment { header, data, .. } => Ok(Item::Record(LogRecord::Attachment {
            name: header.name,
            media_type: header.media_type,
            data: data.into_owned(),
        })),
        _ => return None,
    };
    Some(item)
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<LogRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.next_item()? {
                Ok(Item::Record(r)) => return Some(Ok(r)),
                Ok(Item::Message {
                    record: Some(r), ..
                }) => return Some(Ok(r)),
                Ok(Item::Message { record: None, .. }) => self.skipped += 1,
                Ok(Item::Bad { error, .. }) => return Some(Err(error)),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}
