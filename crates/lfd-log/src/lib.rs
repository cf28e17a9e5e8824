//! MCAP logs of a Segway RMP on CAN: the conventions, a crash-safe writer, a
//! streaming reader, recovery of truncated logs, and can-utils candump
//! import/export.
//!
//! In: raw CAN frames with their receive times, decoded status cycles,
//! teacher commands, episode events and any other JSON channel, from the
//! recorder (`lfd-record`), the runtime (`lfd-run`) and the log tools. Out:
//! `.mcap` files readable by any MCAP tool (Foxglove, the `mcap` CLI, the
//! Python `mcap` package), and the same records back as [`LogRecord`]s for
//! the dataset converter and `lfd log`.
//!
//! Conventions (see `schemas/`): raw frames on `/can/rx` and `/can/tx` as a
//! 16-byte binary record (`schemas/can-frame.md`); `/rmp/status`,
//! `/teleop/command` and `/episode` as JSON with JSON Schemas; Metadata
//! record `lfd` (robot model, profile as TOML, software version, git hash)
//! and `lfd.interfaces` (interface index to name). Log time is the frame's
//! receive time, ns since the Unix epoch. With [`WriterOptions::foxglove`]
//! the writer also derives the Foxglove channels ([`foxglove`]: pose,
//! odom -> base_link, speeds, goal and track, events, in Foxglove's schemas)
//! from what it is given, and [`foxglove::rebuild_foxglove`] rebuilds them
//! for an older log; times inside those messages, and `/rmp/status`'s
//! `start_time` / `end_time`, are `{sec, nsec}`, exact in JavaScript.
//!
//! Guarantees: [`LogWriter`] writes `<path>.partial` (created exclusively,
//! never through a link) and renames it on [`LogWriter::finish`]; chunks end
//! at least every `chunk_interval_ns` of log time (default 1 s) when the
//! caller ticks, so a `kill -9` loses at most that much, and [`recover`]
//! salvages the rest, resynchronizing after damaged framing and naming every
//! byte range it skipped. [`LogWriter::write_can`] does no heap allocation.
//! The readers never load a whole file: memory is bounded by the largest
//! chunk, and `recover`'s by a fixed budget ([`RECOVER_BUFFER_LIMIT_BYTES`]).
//! Chunks may be zstd- or lz4-compressed (MCAP's two registered
//! compressions); ours are zstd. `recover`, candump import and export write
//! through `lfd-fs` (an exclusive temporary renamed into place, an output
//! that is an input refused, a full disk said plainly) and take regular
//! files only, so a FIFO or a pipe is refused instead of hanging or being
//! misread. Nothing here panics on input: truncated, corrupt or garbage
//! files, bad candump lines and undecodable messages are errors or counted
//! in reports. This crate reads no clock: every time is an argument.

mod can_record;
mod candump;
mod chunk;
mod error;
pub mod execution;
pub mod foxglove;
mod info;
mod metadata;
mod reader;
mod records;
mod recover;
mod writer;

#[doc(hidden)]
pub mod fuzzing;

use std::ffi::OsString;
use std::path::{Path, PathBuf};

pub use can_record::{
    CAN_ENCODING, CAN_RECORD_LEN, CAN_SCHEMA_NAME, CAN_SCHEMA_TEXT, CanRecordError,
    decode_can_record, encode_can_record,
};
pub use candump::{
    CandumpError, CandumpLine, EpisodeMark, ExportReport, GarbageLine, ImportReport,
    MAX_LINE_BYTES, export_candump, export_candump_to, format_candump_line, import_candump,
    import_candump_stream, import_candump_with_episodes, parse_candump_line, write_candump_line,
    write_candump_line_with_direction,
};
pub use error::LogError;
pub use info::{
    AttachmentSummary, ChannelSummary, EpisodeSummary, LogInfo, RECORDER_STATS_METADATA_NAME, info,
};
pub use metadata::{
    GIT_HASH, INTERFACES_METADATA_NAME, LFD_METADATA_NAME, LogMetadata, SOFTWARE_VERSION,
};
pub use reader::{LogReader, LogRecord, RECORD_LENGTH_LIMIT};
pub use records::{
    CAN_ERROR_SCHEMA_JSON, CAN_ERROR_SCHEMA_NAME, CAN_ERROR_TOPIC, CAN_RX_TOPIC, CAN_TX_TOPIC,
    CanErrorRecord, Direction, EPISODE_SCHEMA_JSON, EPISODE_SCHEMA_NAME, EPISODE_TOPIC,
    EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, JSON_ENCODING, JSON_SCHEMA_ENCODING,
    RECORDER_STATS_TOPIC, STATUS_SCHEMA_JSON, STATUS_SCHEMA_NAME, STATUS_TOPIC, StatusRecord,
    TELEOP_SCHEMA_JSON, TELEOP_SCHEMA_NAME, TELEOP_TOPIC, TeleopCommand,
};
pub use recover::{LostSpan, RECOVER_BUFFER_LIMIT_BYTES, RecoverReport, recover, recover_stream};
pub use writer::{LogWriter, WriterOptions};

/// Where [`LogWriter::create`] writes until `finish`: `<path>.partial`
/// (the recorder's crash-safe convention, which `recover` reads; created
/// exclusively and never through a link).
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name: OsString = path.file_name().map(OsString::from).unwrap_or_default();
    name.push(".partial");
    path.with_file_name(name)
}
