//! The crash-safe log writer.
//!
//! Crash safety comes from MCAP chunking: a chunk is written in one piece
//! with its length and CRC, so every chunk finished before a crash is
//! readable afterwards. [`LogWriter::tick`] finishes the open chunk and hands
//! the bytes to the operating system once its oldest message is
//! `chunk_interval_ns` old, so a `kill -9` loses at most that much. The file
//! is written as `<path>.partial` and renamed to `<path>` by
//! [`LogWriter::finish`]; a `.partial` left behind is a crashed recording,
//! and `recover` turns it into a finished log.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use lfd_rmp::CanFrame;
use mcap::records::{MessageHeader, Metadata};
use serde::Serialize;

use crate::can_record::{
    CAN_ENCODING, CAN_SCHEMA_NAME, CAN_SCHEMA_TEXT, encode_can_record, frame_is_storable,
};
use crate::foxglove::{self, Deriver, Sink};
use crate::metadata::{INTERFACES_METADATA_NAME, LFD_METADATA_NAME, LogMetadata};
use crate::records::{
    CAN_RX_TOPIC, CAN_TX_TOPIC, Direction, EPISODE_SCHEMA_JSON, EPISODE_SCHEMA_NAME, EPISODE_TOPIC,
    EpisodeEvent, JSON_ENCODING, JSON_SCHEMA_ENCODING, STATUS_SCHEMA_JSON, STATUS_SCHEMA_NAME,
    STATUS_TOPIC, StatusRecord, TELEOP_SCHEMA_JSON, TELEOP_SCHEMA_NAME, TELEOP_TOPIC,
    TeleopCommand,
};
use crate::{LogError, partial_path};

/// zstd worker threads: 0 compresses in the writing thread. The recorder
/// runs on a small computer next to other work; a frame costs a memcpy
/// either way and compression of a 1 MiB chunk takes a few ms.
const ZSTD_THREADS: u32 = 0;

/// Size of the buffer between the MCAP writer and the file.
const FILE_BUFFER_BYTES: usize = 256 * 1024;

/// How the writer chunks and compresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// `tick` ends a chunk once its oldest message is this old (ns): the
    /// most a crash can lose. Default 1 s.
    pub chunk_interval_ns: u64,
    /// A chunk also ends when it holds this many uncompressed bytes.
    /// Default 1 MiB.
    pub chunk_size_bytes: u64,
    /// zstd-compress chunks. Default on.
    pub compression: bool,
    /// Derive the Foxglove channels (`crate::foxglove`: pose, transform,
    /// speeds, scene, log) from what is written. Default off; the
    /// recorder, the runtime and the simulator turn it on
    /// ([`WriterOptions::with_foxglove`]).
    pub foxglove: bool,
}

impl WriterOptions {
    /// The defaults with the Foxglove channels on: what `lfd-record`,
    /// `lfd-run` and the simulator write.
    pub fn with_foxglove() -> Self {
        Self {
            foxglove: true,
            ..Self::default()
        }
    }
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            chunk_interval_ns: 1_000_000_000,
            chunk_size_bytes: 1024 * 1024,
            compression: true,
            foxglove: false,
        }
    }
}

/// A channel this writer has registered.
#[derive(Debug)]
struct JsonChannel {
    topic: String,
    schema_name: String,
    id: u16,
    sequence: u32,
}

// Indexes of the fixed JSON channels in `LogWriter::json_channels`.
const STATUS: usize = 0;
const TELEOP: usize = 1;
const EPISODE: usize = 2;

/// Topics that only the typed methods may write.
const RESERVED_TOPICS: [&str; 5] = [
    CAN_RX_TOPIC,
    CAN_TX_TOPIC,
    STATUS_TOPIC,
    TELEOP_TOPIC,
    EPISODE_TOPIC,
];

/// Writes one MCAP log. See the module documentation for the crash
/// guarantees. `W` is a file by default; any seekable sink works (the
/// benchmark writes to memory).
pub struct LogWriter<W: Write + Seek = BufWriter<File>> {
    mcap: mcap::Writer<W>,
    /// The file being written (the `.partial` for file logs), for errors.
    path: PathBuf,
    /// Where `finish` renames the file to (file logs only).
    final_path: Option<PathBuf>,
    opts: WriterOptions,
    can_channels: [u16; 2],
    can_sequence: [u32; 2],
    json_channels: Vec<JsonChannel>,
    json_buf: Vec<u8>,
    interfaces: Vec<String>,
    /// Log time of the oldest message not yet handed to the OS.
    unflushed_since_ns: Option<u64>,
    /// An error from a call that cannot return one (`add_interface`),
    /// reported by the next call that can.
    deferred_error: Option<LogError>,
    /// The Foxglove derivation, when [`WriterOptions::foxglove`] is set.
    foxglove: Option<Box<Deriver>>,
}

impl<W: Write + Seek> fmt::Debug for LogWriter<W> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogWriter")
            .field("path", &self.path)
            .field("opts", &self.opts)
            .field("interfaces", &self.interfaces)
            .field("unflushed_since_ns", &self.unflushed_since_ns)
            .finish_non_exhaustive()
    }
}

impl LogWriter<BufWriter<File>> {
    /// Starts a log at `path`: writes `<path>.partial`, which [`finish`]
    /// renames to `path`. Refuses to start when a `.partial` from an earlier
    /// recording is still there (recover or remove it first).
    ///
    /// [`finish`]: LogWriter::finish
    pub fn create(path: &Path, meta: &LogMetadata, opts: WriterOptions) -> Result<Self, LogError> {
        let partial = partial_path(path);
        // Exclusive and never through a link: a planted symlink named like
        // the partial is refused, its target untouched.
        let opened = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o644)
            .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
            .open(&partial);
        let file = match opened {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                if partial
                    .symlink_metadata()
                    .is_ok_and(|m| m.file_type().is_symlink())
                {
                    return Err(LogError::usage(
                        &partial,
                        "is a symbolic link, not a recording's leftover; remove it (nothing was \
                         written through it)",
                    ));
                }
                return Err(LogError::PartialExists {
                    path: path.to_path_buf(),
                    partial,
                });
            }
            Err(e) => return Err(LogError::io(&partial, "create", e)),
        };
        let sink = BufWriter::with_capacity(FILE_BUFFER_BYTES, file);
        let mut writer = Self::from_writer(sink, &partial, meta, opts)?;
        writer.final_path = Some(path.to_path_buf());
        Ok(writer)
    }

    /// Ends the log: writes the summary, syncs the file to disk and renames
    /// `<path>.partial` to `<path>`. Returns `<path>`.
    pub fn finish(self) -> Result<PathBuf, LogError> {
        let partial = self.path.clone();
        let final_path = self.final_path.clone();
        let sink = self.finish_into_inner()?;
        let file = sink
            .into_inner()
            .map_err(|e| LogError::io(&partial, "flush", e.into_error()))?;
        file.sync_all()
            .map_err(|e| LogError::io(&partial, "sync", e))?;
        drop(file);
        let Some(final_path) = final_path else {
            return Ok(partial);
        };
        std::fs::rename(&partial, &final_path).map_err(|e| {
            LogError::io(&partial, format!("rename to {}", final_path.display()), e)
        })?;
        // Make the rename itself durable; failure here loses nothing written.
        if let Some(dir) = final_path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = File::open(dir)
        {
            let _ = d.sync_all();
        }
        Ok(final_path)
    }
}

impl<W: Write + Seek> LogWriter<W> {
    /// Starts a log on any seekable sink. `label` names it in errors.
    /// Writes the MCAP header, the `lfd` metadata record and the channel
    /// definitions, and flushes them.
    pub fn from_writer(
        sink: W,
        label: &Path,
        meta: &LogMetadata,
        opts: WriterOptions,
    ) -> Result<Self, LogError> {
        let path = label.to_path_buf();
        let write_err = |source| LogError::Write {
            path: path.clone(),
            source,
        };
        let compression = if opts.compression {
            Some(mcap::Compression::Zstd)
        } else {
            None
        };
        let meta_map = meta.to_map(&path)?;
        let mut mcap = mcap::WriteOptions::new()
            .profile("lfd")
            .library(format!(
                "lfd-log/{} ({})",
                crate::metadata::SOFTWARE_VERSION,
                mcap::LIBRARY_IDENTIFIER
            ))
            .compression(compression)
            .chunk_size(Some(opts.chunk_size_bytes.max(1)))
            .compression_threads(ZSTD_THREADS)
            .create(sink)
            .map_err(write_err)?;
        mcap.write_metadata(&Metadata {
            name: LFD_METADATA_NAME.to_string(),
            metadata: meta_map,
        })
        .map_err(write_err)?;

        let no_meta = BTreeMap::new();
        let can_schema = mcap
            .add_schema(CAN_SCHEMA_NAME, CAN_ENCODING, CAN_SCHEMA_TEXT.as_bytes())
            .map_err(write_err)?;
        let rx = mcap
            .add_channel(can_schema, CAN_RX_TOPIC, CAN_ENCODING, &no_meta)
            .map_err(write_err)?;
        let tx = mcap
            .add_channel(can_schema, CAN_TX_TOPIC, CAN_ENCODING, &no_meta)
            .map_err(write_err)?;
        let mut json_channels = Vec::with_capacity(8);
        for (topic, schema_name, schema) in [
            (STATUS_TOPIC, STATUS_SCHEMA_NAME, STATUS_SCHEMA_JSON),
            (TELEOP_TOPIC, TELEOP_SCHEMA_NAME, TELEOP_SCHEMA_JSON),
            (EPISODE_TOPIC, EPISODE_SCHEMA_NAME, EPISODE_SCHEMA_JSON),
        ] {
            let schema_id = mcap
                .add_schema(schema_name, JSON_SCHEMA_ENCODING, schema.as_bytes())
                .map_err(write_err)?;
            let id = mcap
                .add_channel(schema_id, topic, JSON_ENCODING, &no_meta)
                .map_err(write_err)?;
            json_channels.push(JsonChannel {
                topic: topic.to_string(),
                schema_name: schema_name.to_string(),
                id,
                sequence: 0,
            });
        }
        let mut derived = [0usize; 5];
        if opts.foxglove {
            for (slot, (topic, schema_name, schema)) in foxglove::CHANNELS.iter().enumerate() {
                let schema_id = mcap
                    .add_schema(schema_name, JSON_SCHEMA_ENCODING, schema.as_bytes())
                    .map_err(write_err)?;
                let id = mcap
                    .add_channel(schema_id, topic, JSON_ENCODING, &no_meta)
                    .map_err(write_err)?;
                derived[slot] = json_channels.len();
                json_channels.push(JsonChannel {
                    topic: topic.to_string(),
                    schema_name: schema_name.to_string(),
                    id,
                    sequence: 0,
                });
            }
        }
        // Channel definitions reach the OS before any message that uses them.
        mcap.flush().map_err(write_err)?;
        Ok(Self {
            mcap,
            path,
            final_path: None,
            opts,
            can_channels: [rx, tx],
            can_sequence: [0, 0],
            json_channels,
            json_buf: Vec::with_capacity(4096),
            interfaces: Vec::new(),
            unflushed_since_ns: None,
            deferred_error: None,
            foxglove: opts
                .foxglove
                .then(|| Box::new(Deriver::new(meta.profile.clone(), derived))),
        })
    }

    /// The file being written (the `.partial` for file logs).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The interface names added so far, by index.
    pub fn interfaces(&self) -> &[String] {
        &self.interfaces
    }

    fn write_err(&self, source: mcap::McapError) -> LogError {
        LogError::Write {
            path: self.path.clone(),
            source,
        }
    }

    fn check_deferred(&mut self) -> Result<(), LogError> {
        match self.deferred_error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Registers a CAN interface and returns the index that frame records
    /// carry. Adding a name twice returns the same index. Names are stored in
    /// the metadata record `lfd.interfaces`. More than 256 interfaces, or a
    /// write failure, is reported by the next fallible call.
    pub fn add_interface(&mut self, name: &str) -> u8 {
        if let Some(i) = self.interfaces.iter().position(|n| n == name) {
            return i as u8;
        }
        if self.interfaces.len() > usize::from(u8::MAX) {
            self.deferred_error.get_or_insert(LogError::usage(
                &self.path,
                format!("interface `{name}`: a log holds at most 256 interfaces"),
            ));
            return u8::MAX;
        }
        self.interfaces.push(name.to_string());
        let map = self
            .interfaces
            .iter()
            .enumerate()
            .map(|(i, n)| (i.to_string(), n.clone()))
            .collect();
        if let Err(e) = self.write_metadata_now(INTERFACES_METADATA_NAME, map) {
            self.deferred_error.get_or_insert(e);
        }
        (self.interfaces.len() - 1) as u8
    }

    /// Logs one CAN frame. The hot path: no heap allocation, one 16-byte
    /// record copied into the open chunk.
    #[inline]
    pub fn write_can(
        &mut self,
        dir: Direction,
        iface: u8,
        time_ns: u64,
        frame: &CanFrame,
    ) -> Result<(), LogError> {
        if self.deferred_error.is_some() {
            self.check_deferred()?;
        }
        if !frame_is_storable(frame) {
            return Err(LogError::usage(
                &self.path,
                format!(
                    "CAN frame id {:#x} len {} cannot be logged (standard 11-bit ids, at most 8 bytes)",
                    frame.id, frame.len
                ),
            ));
        }
        let slot = dir as usize;
        let record = encode_can_record(iface, frame);
        let sequence = self.can_sequence[slot].wrapping_add(1);
        self.can_sequence[slot] = sequence;
        let header = MessageHeader {
            channel_id: self.can_channels[slot],
            sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        if let Err(e) = self.mcap.write_to_known_channel(&header, &record) {
            return Err(self.write_err(e));
        }
        self.unflushed_since_ns.get_or_insert(time_ns);
        if let Some(d) = &mut self.foxglove {
            d.on_frame(iface, frame);
        }
        Ok(())
    }

    /// Logs a decoded status cycle on `/rmp/status`.
    pub fn write_status(&mut self, time_ns: u64, rec: &StatusRecord) -> Result<(), LogError> {
        self.write_json_at(STATUS, time_ns, rec)?;
        self.derive(|d, w| foxglove::on_status(d, w, time_ns, rec))
    }

    /// Logs a teacher command on `/teleop/command`.
    pub fn write_teleop(&mut self, time_ns: u64, cmd: &TeleopCommand) -> Result<(), LogError> {
        self.write_json_at(TELEOP, time_ns, cmd)
    }

    /// Logs an episode start or stop on `/episode`.
    pub fn write_episode(&mut self, time_ns: u64, ev: &EpisodeEvent) -> Result<(), LogError> {
        self.write_json_at(EPISODE, time_ns, ev)?;
        self.derive(|d, w| foxglove::on_episode(d, w, time_ns, ev))
    }

    /// Runs one derivation step with the deriver taken out of `self` (so
    /// the step can write through `self`), if the Foxglove channels are on.
    fn derive(
        &mut self,
        step: impl FnOnce(&mut Deriver, &mut Self) -> Result<(), LogError>,
    ) -> Result<(), LogError> {
        let Some(mut d) = self.foxglove.take() else {
            return Ok(());
        };
        let result = step(&mut d, self);
        self.foxglove = Some(d);
        result
    }

    /// Logs a value on any other JSON channel (`/policy/step`,
    /// `/recorder/stats`, `/events`...). The channel and its JSON Schema are
    /// registered on first use; the pair (channel, schema name) identifies
    /// it. The CAN, status, teleop and episode channels are refused here: use
    /// their typed methods; so are the derived `/foxglove/` channels (see
    /// [`WriterOptions::foxglove`]). With the Foxglove channels on, a
    /// `/run/event` or `/can/error` message is also logged on `/foxglove/log`.
    pub fn write_json<T: Serialize>(
        &mut self,
        channel: &str,
        schema_name: &str,
        schema_json: &str,
        time_ns: u64,
        value: &T,
    ) -> Result<(), LogError> {
        if foxglove::is_foxglove_topic(channel) {
            return Err(LogError::usage(
                &self.path,
                format!(
                    "channel {channel} is derived by the writer (WriterOptions::foxglove), not \
                     written by write_json"
                ),
            ));
        }
        let index = match self
            .json_channels
            .iter()
            .position(|c| c.topic == channel && c.schema_name == schema_name)
        {
            Some(i) => i,
            None => self.register_json_channel(channel, schema_name, schema_json)?,
        };
        self.write_json_at(index, time_ns, value)?;
        if self.foxglove.is_some() && foxglove::derives_from_json(channel) {
            let json = std::mem::take(&mut self.json_buf);
            let result = self.derive(|d, w| foxglove::on_json(d, w, channel, time_ns, &json));
            self.json_buf = json;
            result?;
        }
        Ok(())
    }

    fn register_json_channel(
        &mut self,
        channel: &str,
        schema_name: &str,
        schema_json: &str,
    ) -> Result<usize, LogError> {
        if RESERVED_TOPICS.contains(&channel) {
            return Err(LogError::usage(
                &self.path,
                format!("channel {channel} is written by its typed method, not write_json"),
            ));
        }
        if channel.is_empty() || schema_name.is_empty() {
            return Err(LogError::usage(
                &self.path,
                "write_json needs a channel name and a schema name",
            ));
        }
        let schema_id = self
            .mcap
            .add_schema(schema_name, JSON_SCHEMA_ENCODING, schema_json.as_bytes())
            .map_err(|e| self.write_err(e))?;
        let id = self
            .mcap
            .add_channel(schema_id, channel, JSON_ENCODING, &BTreeMap::new())
            .map_err(|e| self.write_err(e))?;
        self.json_channels.push(JsonChannel {
            topic: channel.to_string(),
            schema_name: schema_name.to_string(),
            id,
            sequence: 0,
        });
        Ok(self.json_channels.len() - 1)
    }

    fn write_json_at<T: Serialize>(
        &mut self,
        index: usize,
        time_ns: u64,
        value: &T,
    ) -> Result<(), LogError> {
        self.check_deferred()?;
        let Self {
            mcap,
            json_channels,
            json_buf,
            path,
            ..
        } = self;
        let channel = &mut json_channels[index];
        json_buf.clear();
        serde_json::to_writer(&mut *json_buf, value).map_err(|e| {
            LogError::usage(
                &*path,
                format!(
                    "value for {} does not serialize to JSON: {e}",
                    channel.topic
                ),
            )
        })?;
        channel.sequence = channel.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: channel.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        mcap.write_to_known_channel(&header, json_buf)
            .map_err(|source| LogError::Write {
                path: path.clone(),
                source,
            })?;
        self.unflushed_since_ns.get_or_insert(time_ns);
        Ok(())
    }

    /// Attaches a file (a policy bundle, a config). Written outside chunks
    /// and flushed at once.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        time_ns: u64,
        bytes: &[u8],
    ) -> Result<(), LogError> {
        self.check_deferred()?;
        self.mcap
            .attach(&mcap::Attachment {
                log_time: time_ns,
                create_time: time_ns,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data: Cow::Borrowed(bytes),
            })
            .map_err(|e| self.write_err(e))?;
        self.flush()
    }

    /// Writes a Metadata record (for example `recorder_stats` at the end of
    /// a recording) and flushes it.
    pub fn write_metadata(
        &mut self,
        name: &str,
        map: BTreeMap<String, String>,
    ) -> Result<(), LogError> {
        self.check_deferred()?;
        self.write_metadata_now(name, map)
    }

    fn write_metadata_now(
        &mut self,
        name: &str,
        map: BTreeMap<String, String>,
    ) -> Result<(), LogError> {
        self.mcap
            .write_metadata(&Metadata {
                name: name.to_string(),
                metadata: map,
            })
            .map_err(|e| self.write_err(e))?;
        self.flush()
    }

    /// Call often from the record loop with the current time (same clock as
    /// the messages' `time_ns`). Ends the open chunk and hands everything to
    /// the OS once the oldest unflushed message is `chunk_interval_ns` away
    /// from `now_ns` (either way, so a clock step cannot hold data back).
    #[inline]
    pub fn tick(&mut self, now_ns: u64) -> Result<(), LogError> {
        match self.unflushed_since_ns {
            Some(oldest) if now_ns.abs_diff(oldest) >= self.opts.chunk_interval_ns => self.flush(),
            _ => Ok(()),
        }
    }

    /// Ends the open chunk now and hands everything to the OS.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.mcap.flush().map_err(|e| self.write_err(e))?;
        self.unflushed_since_ns = None;
        Ok(())
    }

    /// Ends the log (summary, footer) and returns the sink. For file logs
    /// use [`LogWriter::finish`], which also renames the file into place.
    pub fn finish_into_inner(mut self) -> Result<W, LogError> {
        self.check_deferred()?;
        self.derive(foxglove::flush_track)?;
        self.mcap.finish().map_err(|e| self.write_err(e))?;
        Ok(self.mcap.into_inner())
    }
}

impl<W: Write + Seek> Sink for LogWriter<W> {
    fn put<T: Serialize>(&mut self, index: usize, time_ns: u64, value: &T) -> Result<(), LogError> {
        self.write_json_at(index, time_ns, value)
    }
}
