//! `info`: what a log holds, in one streaming pass.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use lfd_rmp::{CycleAssembler, CycleStats, RobotProfile};
use serde::Serialize;

use crate::LogError;
use crate::metadata::{INTERFACES_METADATA_NAME, LFD_METADATA_NAME, LogMetadata};
use crate::reader::{Item, LogReader, LogRecord};
use crate::records::{
    CAN_ERROR_TOPIC, CanErrorRecord, Direction, EpisodeEventKind, EpisodeKind, RECORDER_STATS_TOPIC,
};

/// Name of the Metadata record a recorder may write at the end with its
/// final counters; `info` reads drop counters from it.
pub const RECORDER_STATS_METADATA_NAME: &str = "recorder_stats";

/// One channel's counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelSummary {
    /// Topic.
    pub topic: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Schema name, if any.
    pub schema: Option<String>,
    /// Messages read (including ones that did not decode).
    pub messages: u64,
    /// Messages that did not decode.
    pub bad_messages: u64,
    /// Earliest log time (ns).
    pub first_time_ns: Option<u64>,
    /// Latest log time (ns).
    pub last_time_ns: Option<u64>,
}

/// One attachment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttachmentSummary {
    /// Name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Size (bytes).
    pub bytes: u64,
}

/// One episode, from its start and stop events.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeSummary {
    /// Episode number.
    pub episode_id: u32,
    /// Demonstration or execution.
    pub kind: EpisodeKind,
    /// Task.
    pub task: String,
    /// Start event time (ns).
    pub start_time_ns: Option<u64>,
    /// Stop event time (ns).
    pub stop_time_ns: Option<u64>,
    /// Why it stopped.
    pub reason: Option<String>,
}

/// What a log holds. `Serialize` for `lfd log info --json`; `Display` for
/// people.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogInfo {
    /// The file.
    pub path: PathBuf,
    /// Its size.
    pub file_bytes: u64,
    /// Read to the end with no error: a finished log.
    pub complete: bool,
    /// The error that stopped reading, for an unfinished or corrupt log.
    pub error: Option<String>,
    /// Per channel, in topic order.
    pub channels: Vec<ChannelSummary>,
    /// All messages.
    pub messages: u64,
    /// Messages that did not decode.
    pub bad_messages: u64,
    /// Earliest message log time (ns).
    pub first_time_ns: Option<u64>,
    /// Latest message log time (ns).
    pub last_time_ns: Option<u64>,
    /// last - first (s).
    pub duration_s: f64,
    /// Interface names by index.
    pub interfaces: BTreeMap<u8, String>,
    /// Every Metadata record by name (the last one of a name wins).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments.
    pub attachments: Vec<AttachmentSummary>,
    /// Episodes by id.
    pub episodes: Vec<EpisodeSummary>,
    /// Status cycles re-assembled from the raw `/can/rx` frames per
    /// interface name: dropped, incomplete and repeated cycles.
    pub status_cycles: BTreeMap<String, CycleStats>,
    /// Drop counters the recorder reported: every integer field whose name
    /// mentions drop, overflow or lost, from the last `/recorder/stats`
    /// message and the `recorder_stats` metadata record (which wins).
    pub drops: BTreeMap<String, u64>,
    /// The last `/recorder/stats` message as written.
    pub recorder_stats: Option<serde_json::Value>,
    /// CAN error frames on `/can/error` by class (and controller detail as
    /// `controller_<detail>`, e.g. `controller_tx_passive`).
    pub can_errors: BTreeMap<String, u64>,
}

fn is_drop_key(key: &str) -> bool {
    let k = key.to_ascii_lowercase();
    k.contains("drop") || k.contains("overflow") || k.contains("lost")
}

fn collect_drops(
    prefix: &str,
    value: &serde_json::Value,
    depth: u32,
    out: &mut BTreeMap<String, u64>,
) {
    let serde_json::Value::Object(map) = value else {
        return;
    };
    for (k, v) in map {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            serde_json::Value::Number(n) if is_drop_key(k) => {
                if let Some(n) = n.as_u64() {
                    out.insert(key, n);
                }
            }
            serde_json::Value::Object(_) if depth < 3 => collect_drops(&key, v, depth + 1, out),
            _ => {}
        }
    }
}

fn iface_name(interfaces: &BTreeMap<u8, String>, iface: u8) -> String {
    interfaces
        .get(&iface)
        .cloned()
        .unwrap_or_else(|| format!("iface{iface}"))
}

/// Reads a log once and summarises it. A truncated or corrupt log still
/// gets a summary of what is readable, with `complete: false` and the
/// reason in `error`; a file that cannot be opened, or of which not one
/// record is readable (not an MCAP file), is an `Err`.
pub fn info(path: &Path) -> Result<LogInfo, LogError> {
    let file = lfd_fs::open_regular(path)?;
    let file_bytes = file
        .metadata()
        .map_err(|e| LogError::io(path, "stat", e))?
        .len();
    let mut reader = LogReader::from_reader(file, path);
    let mut channels: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
    let mut interfaces = BTreeMap::new();
    let mut metadata = BTreeMap::new();
    let mut attachments = Vec::new();
    let mut episodes: BTreeMap<u32, EpisodeSummary> = BTreeMap::new();
    let mut assemblers: BTreeMap<u8, CycleAssembler> = BTreeMap::new();
    let mut profile = RobotProfile::default();
    let mut recorder_stats = None;
    let mut can_errors: BTreeMap<String, u64> = BTreeMap::new();
    let mut error = None;
    let mut first_error: Option<LogError> = None;
    let mut messages = 0u64;
    let mut bad_messages = 0u64;

    // Counts one message on a channel.
    fn count(
        channels: &mut BTreeMap<u16, ChannelSummary>,
        key: u16,
        make: impl FnOnce() -> ChannelSummary,
        time_ns: u64,
        bad: bool,
    ) {
        let c = channels.entry(key).or_insert_with(make);
        c.messages += 1;
        c.bad_messages += u64::from(bad);
        c.first_time_ns = Some(c.first_time_ns.map_or(time_ns, |t| t.min(time_ns)));
        c.last_time_ns = Some(c.last_time_ns.map_or(time_ns, |t| t.max(time_ns)));
    }

    while let Some(item) = reader.next_item() {
        let record = match item {
            Ok(Item::Message {
                channel_id,
                time_ns,
                record,
            }) => {
                messages += 1;
                count(
                    &mut channels,
                    channel_id,
                    || summary_for(&reader, channel_id),
                    time_ns,
                    false,
                );
                match record {
                    Some(r) => r,
                    None => continue,
                }
            }
            Ok(Item::Bad { channel_id, error }) => {
                messages += 1;
                bad_messages += 1;
                let time_ns = match &error {
                    LogError::BadMessage { time_ns, .. } => *time_ns,
                    _ => 0,
                };
                count(
                    &mut channels,
                    channel_id,
                    || summary_for(&reader, channel_id),
                    time_ns,
                    true,
                );
                continue;
            }
            Ok(Item::Record(r)) => r,
            Err(e) => {
                // Structural errors stop the reader; a record that does not
                // parse lets it go on. Keep the first, without the path
                // (the summary names the file once).
                if first_error.is_none() {
                    error = Some(match &e {
                        LogError::Corrupt { offset, reason, .. } if *offset > 0 => {
                            format!("at or before byte {offset}: {reason}")
                        }
                        LogError::Corrupt { reason, .. } => reason.clone(),
                        other => other.to_string(),
                    });
                    first_error = Some(e);
                }
                continue;
            }
        };
        match record {
            LogRecord::Can {
                dir: Direction::Rx,
                iface,
                time_ns,
                frame,
            } => {
                assemblers
                    .entry(iface)
                    .or_default()
                    .push_frame(time_ns, &frame, &profile);
            }
            LogRecord::Episode { time_ns, ev } => {
                let e = episodes
                    .entry(ev.episode_id)
                    .or_insert_with(|| EpisodeSummary {
                        episode_id: ev.episode_id,
                        kind: ev.kind,
                        task: ev.task.clone(),
                        start_time_ns: None,
                        stop_time_ns: None,
                        reason: None,
                    });
                match ev.event {
                    EpisodeEventKind::Start => e.start_time_ns = Some(time_ns),
                    EpisodeEventKind::Stop => {
                        e.stop_time_ns = Some(time_ns);
                        e.reason = ev.reason;
                    }
                }
            }
            LogRecord::Json { channel, value, .. } if channel == RECORDER_STATS_TOPIC => {
                recorder_stats = Some(value);
            }
            LogRecord::Json { channel, value, .. } if channel == CAN_ERROR_TOPIC => {
                match serde_json::from_value::<CanErrorRecord>(value) {
                    Ok(r) => {
                        for k in r.count_keys() {
                            *can_errors.entry(k).or_default() += 1;
                        }
                    }
                    Err(_) => *can_errors.entry("undecodable".into()).or_default() += 1,
                }
            }
            LogRecord::Metadata { name, map } => {
                if name == LFD_METADATA_NAME {
                    if let Ok(meta) = LogMetadata::from_map(&map, path) {
                        profile = meta.profile;
                    }
                } else if name == INTERFACES_METADATA_NAME {
                    for (k, v) in &map {
                        if let Ok(i) = k.parse::<u8>() {
                            interfaces.insert(i, v.clone());
                        }
                    }
                }
                metadata.insert(name, map);
            }
            LogRecord::Attachment {
                name,
                media_type,
                data,
            } => attachments.push(AttachmentSummary {
                name,
                media_type,
                bytes: data.len() as u64,
            }),
            _ => {}
        }
    }

    if messages == 0
        && metadata.is_empty()
        && attachments.is_empty()
        && let Some(e) = first_error
    {
        // Nothing readable at all: not a log (the error says so when the
        // magic is missing), or not one any more.
        return Err(match e {
            LogError::Corrupt {
                path,
                offset,
                reason,
            } if offset > 0 => LogError::Corrupt {
                path,
                offset,
                reason: format!("no readable record: {reason}"),
            },
            other => other,
        });
    }
    let mut drops = BTreeMap::new();
    if let Some(stats) = &recorder_stats {
        collect_drops("", stats, 0, &mut drops);
    }
    if let Some(map) = metadata.get(RECORDER_STATS_METADATA_NAME) {
        for (k, v) in map {
            if let (true, Ok(n)) = (is_drop_key(k), v.trim().parse::<u64>()) {
                drops.insert(k.clone(), n);
            }
        }
    }
    let status_cycles = assemblers
        .into_iter()
        .map(|(iface, mut asm)| {
            asm.finish();
            (iface_name(&interfaces, iface), asm.stats())
        })
        .collect();
    let mut channels: Vec<ChannelSummary> = channels.into_values().collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    let first_time_ns = channels.iter().filter_map(|c| c.first_time_ns).min();
    let last_time_ns = channels.iter().filter_map(|c| c.last_time_ns).max();
    let duration_s = match (first_time_ns, last_time_ns) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    Ok(LogInfo {
        path: path.to_path_buf(),
        file_bytes,
        complete: error.is_none(),
        error,
        channels,
        messages,
        bad_messages,
        first_time_ns,
        last_time_ns,
        duration_s,
        interfaces,
        metadata,
        attachments,
        episodes: episodes.into_values().collect(),
        status_cycles,
        drops,
        recorder_stats,
        can_errors,
    })
}

fn summary_for(reader: &LogReader, id: u16) -> ChannelSummary {
    let c = reader.channel(id);
    ChannelSummary {
        topic: c.map_or_else(|| format!("#{id}"), |c| c.topic.clone()),
        message_encoding: c.map(|c| c.message_encoding.clone()).unwrap_or_default(),
        schema: c
            .filter(|c| c.schema_id != 0)
            .and_then(|c| reader.schema_name(c.schema_id))
            .map(str::to_string),
        messages: 0,
        bad_messages: 0,
        first_time_ns: None,
        last_time_ns: None,
    }
}

fn fmt_time(t: Option<u64>) -> String {
    t.map_or_else(
        || "-".to_string(),
        |t| format!("{}.{:09}", t / 1_000_000_000, t % 1_000_000_000),
    )
}

impl fmt::Display for LogInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let state = if self.complete {
            "complete"
        } else {
            "INCOMPLETE"
        };
        writeln!(
            f,
            "file        {} ({} bytes, {state})",
            self.path.display(),
            self.file_bytes
        )?;
        if let Some(e) = &self.error {
            writeln!(f, "error       {e}")?;
        }
        if let Some(m) = self.metadata.get(LFD_METADATA_NAME) {
            let g = |k: &str| m.get(k).map_or("?", String::as_str);
            writeln!(
                f,
                "robot       {} (profile {}), written by lfd {} git {}",
                g("robot_model"),
                g("profile_name"),
                g("software_version"),
                g("git_hash")
            )?;
        }
        writeln!(
            f,
            "time        {} .. {} ({:.3} s)",
            fmt_time(self.first_time_ns),
            fmt_time(self.last_time_ns),
            self.duration_s
        )?;
        if !self.interfaces.is_empty() {
            let list: Vec<String> = self
                .interfaces
                .iter()
                .map(|(i, n)| format!("{i}={n}"))
                .collect();
            writeln!(f, "interfaces  {}", list.join(" "))?;
        }
        writeln!(
            f,
            "messages    {} ({} did not decode)",
            self.messages, self.bad_messages
        )?;
        for c in &self.channels {
            let span = match (c.first_time_ns, c.last_time_ns) {
                (Some(a), Some(b)) if b > a && c.messages > 1 => {
                    format!(
                        "{:.1} Hz",
                        (c.messages - 1) as f64 / ((b - a) as f64 * 1e-9)
                    )
                }
                _ => String::new(),
            };
            writeln!(
                f,
                "  {:<20} {:>10} msgs {:>10}  {}{}",
                c.topic,
                c.messages,
                span,
                c.schema.as_deref().unwrap_or(&c.message_encoding),
                if c.bad_messages > 0 {
                    format!("  ({} bad)", c.bad_messages)
                } else {
                    String::new()
                }
            )?;
        }
        if self.can_errors.is_empty() {
            writeln!(f, "can errors  none")?;
        } else {
            let list: Vec<String> = self
                .can_errors
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect();
            writeln!(f, "can errors  {}", list.join(" "))?;
        }
        if self.drops.is_empty() {
            writeln!(f, "drops       none reported by the recorder")?;
        } else {
            let list: Vec<String> = self.drops.iter().map(|(k, v)| format!("{k}={v}")).collect();
            writeln!(f, "drops       {}", list.join(" "))?;
        }
        for (iface, s) in &self.status_cycles {
            writeln!(
                f,
                "cycles      {iface}: {} cycles, {} dropped, {} incomplete, {} repeated, {} unknown ids, {} short frames",
                s.cycles,
                s.dropped_cycles,
                s.incomplete_cycles,
                s.repeated_cycles,
                s.unknown_frames,
                s.short_frames
            )?;
        }
        for e in &self.episodes {
            writeln!(
                f,
                "episode     {} {:?} task {} {} .. {}{}",
                e.episode_id,
                e.kind,
                e.task,
                fmt_time(e.start_time_ns),
                fmt_time(e.stop_time_ns),
                e.reason
                    .as_ref()
                    .map_or(String::new(), |r| format!(" ({r})"))
            )?;
        }
        for a in &self.attachments {
            writeln!(
                f,
                "attachment  {} ({}, {} bytes)",
                a.name, a.media_type, a.bytes
            )?;
        }
        let names: Vec<&str> = self.metadata.keys().map(String::as_str).collect();
        write!(f, "metadata    {}", names.join(", "))
    }
}
