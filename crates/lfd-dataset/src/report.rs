//! The conversion report: what was seen, what was dropped, what was written,
//! per log and per episode. Serialized with `--json`; [`std::fmt::Display`]
//! gives the human text.

use std::fmt;

use lfd_rmp::CycleStats;
use serde::Serialize;

use crate::resample::{EpisodeCounts, EpisodeEnd};

/// One message that did not decode and was skipped (`--allow-truncated`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BadMessage {
    /// The reader's message (names channel and log time).
    pub error: String,
}

/// Where and why reading a log stopped early.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Truncation {
    /// The reader's error.
    pub error: String,
    /// Bytes the reader had taken from the file when it stopped (it reads
    /// ahead, so the damage is at or before this offset; the error names
    /// where it noticed it).
    pub bytes_read: u64,
    /// File size.
    pub bytes_total: u64,
    /// Log time of the last record read (ns), if any: everything after it
    /// is lost.
    pub last_record_time_ns: Option<u64>,
    /// The episode that was open when reading stopped (cut there).
    pub episode_cut: Option<u32>,
}

/// An episode left out of the dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedEpisode {
    /// Episode number.
    pub episode_id: u32,
    /// Its task.
    pub task: String,
    /// Why.
    pub reason: String,
}

/// One episode's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeReport {
    /// Steps, gaps, segments, how it ended.
    #[serde(flatten)]
    pub counts: EpisodeCounts,
    /// Frames received on `/can/rx` during the episode.
    pub can_frames: u64,
    /// Status cycles missing by the servo frame counter during the episode.
    pub cycles_dropped: u64,
    /// Status cycles with some of 0x400..=0x407 missing during the episode.
    pub incomplete_cycles: u64,
}

/// One log's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InputReport {
    /// Index in the manifest's `inputs` and the `log_index` column.
    pub log_index: i32,
    /// The path as given.
    pub path: String,
    /// SHA-256 of the file.
    pub sha256: String,
    /// File size.
    pub bytes: u64,
    /// Robot profile it was decoded with.
    pub robot_profile: String,
    /// Records read.
    pub records_read: u64,
    /// Frames on `/can/rx`.
    pub can_rx_frames: u64,
    /// Frames on `/can/tx` (not used for steps).
    pub can_tx_frames: u64,
    /// The interface status cycles were taken from.
    pub status_interface: Option<u8>,
    /// Status frames received on other interfaces (not used).
    pub other_interface_status_frames: u64,
    /// The cycle assembler's counters (frames seen, cycles, dropped...).
    pub cycles: CycleStats,
    /// Cycles that carried both 0x402 and 0x404 and so refreshed the state.
    pub cycles_refreshing_state: u64,
    /// Decoded `/rmp/status` records (the converter recomputes them from
    /// the raw frames and does not use these).
    pub status_records: u64,
    /// `/teleop/command` records.
    pub teleop_commands: u64,
    /// `/policy/step` records.
    pub policy_steps: u64,
    /// Other records (metadata, attachments, other channels).
    pub other_records: u64,
    /// Messages skipped because they did not decode.
    pub bad_messages: Vec<BadMessage>,
    /// Set when reading stopped before the end of the file.
    pub truncation: Option<Truncation>,
    /// Episodes converted.
    pub episodes: Vec<EpisodeReport>,
    /// Episodes left out.
    pub skipped_episodes: Vec<SkippedEpisode>,
}

impl InputReport {
    /// Whether everything in the file was read and used.
    pub fn complete(&self) -> bool {
        self.truncation.is_none() && self.bad_messages.is_empty()
    }
}

/// Sums over all logs.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct Totals {
    /// Logs converted.
    pub logs: u64,
    /// Frames on `/can/rx`.
    pub can_frames: u64,
    /// Status cycles assembled.
    pub status_cycles: u64,
    /// Cycles missing by the servo frame counter.
    pub cycles_dropped: u64,
    /// Cycles with frames missing.
    pub incomplete_cycles: u64,
    /// Episodes with steps considered.
    pub episodes: u64,
    /// Episodes left out.
    pub episodes_skipped: u64,
    /// Steps written.
    pub steps_written: u64,
    /// Gaps.
    pub gaps: u64,
    /// Grid steps not written because of gaps.
    pub steps_in_gaps: u64,
    /// Grid steps before an episode's first status.
    pub steps_before_status: u64,
    /// Steps written with a null action.
    pub steps_without_action: u64,
    /// Messages skipped.
    pub bad_messages: u64,
    /// Logs read only in part.
    pub truncated_logs: u64,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConversionReport {
    /// The dataset written.
    pub output: String,
    /// Task name.
    pub task: String,
    /// Task version.
    pub task_version: u32,
    /// Rows written.
    pub rows: u64,
    /// Row groups written.
    pub row_groups: usize,
    /// False when something in the inputs was not read (truncation, bad
    /// messages): the per-log entries say exactly what.
    pub complete: bool,
    /// Sums.
    pub totals: Totals,
    /// Per log.
    pub inputs: Vec<InputReport>,
}

impl ConversionReport {
    /// Fills `totals` and `complete` from the per-log entries.
    pub(crate) fn summarize(&mut self) {
        let mut t = Totals::default();
        for i in &self.inputs {
            t.logs += 1;
            t.can_frames += i.can_rx_frames;
            t.status_cycles += i.cycles.cycles;
            t.cycles_dropped += i.cycles.dropped_cycles;
            t.incomplete_cycles += i.cycles.incomplete_cycles;
            t.episodes += i.episodes.len() as u64;
            t.episodes_skipped += i.skipped_episodes.len() as u64;
            t.bad_messages += i.bad_messages.len() as u64;
            t.truncated_logs += u64::from(i.truncation.is_some());
            for e in &i.episodes {
                t.steps_written += e.counts.steps_written;
                t.gaps += e.counts.gaps.len() as u64;
                t.steps_in_gaps += e.counts.gaps.iter().map(|g| g.steps_dropped).sum::<u64>();
                t.steps_before_status += e.counts.steps_before_status;
                t.steps_without_action += e.counts.steps_without_action;
            }
        }
        self.complete = self.inputs.iter().all(InputReport::complete);
        self.totals = t;
    }

    /// The JSON form (`--json`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn ended(e: EpisodeEnd) -> &'static str {
    match e {
        EpisodeEnd::Stop => "stop event",
        EpisodeEnd::NextStart => "next episode's start (no stop event)",
        EpisodeEnd::EndOfLog => "end of log (no stop event)",
        EpisodeEnd::Truncated => "CUT: reading stopped (see below)",
    }
}

impl fmt::Display for ConversionReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = &self.totals;
        writeln!(
            f,
            "{}: {} steps in {} episodes from {} logs ({} row groups), task {} v{}",
            self.output,
            self.rows,
            t.episodes,
            t.logs,
            self.row_groups,
            self.task,
            self.task_version
        )?;
        writeln!(
            f,
            "  {} CAN frames, {} status cycles ({} dropped, {} incomplete); {} gaps ({} steps not written), \
             {} steps before first status, {} steps without action",
            t.can_frames,
            t.status_cycles,
            t.cycles_dropped,
            t.incomplete_cycles,
            t.gaps,
            t.steps_in_gaps,
            t.steps_before_status,
            t.steps_without_action
        )?;
        if !self.complete {
            writeln!(
                f,
                "  INCOMPLETE: {} logs read only in part, {} messages skipped (details below)",
                t.truncated_logs, t.bad_messages
            )?;
        }
        for i in &self.inputs {
            let sha: String = i.sha256.chars().take(12).collect();
            writeln!(
                f,
                "log {} {} (sha256 {sha}..., {} bytes, profile {}): {} records, {} rx frames, {} tx frames, \
                 {} cycles ({} dropped, {} incomplete, {} refreshed the state), {} teleop, {} policy steps",
                i.log_index,
                i.path,
                i.bytes,
                i.robot_profile,
                i.records_read,
                i.can_rx_frames,
                i.can_tx_frames,
                i.cycles.cycles,
                i.cycles.dropped_cycles,
                i.cycles.incomplete_cycles,
                i.cycles_refreshing_state,
                i.teleop_commands,
                i.policy_steps
            )?;
            if i.other_interface_status_frames > 0 {
                writeln!(
                    f,
                    "  {} status frames on interfaces other than {:?} were not used",
                    i.other_interface_status_frames, i.status_interface
                )?;
            }
            for e in &i.episodes {
                let c = &e.counts;
                writeln!(
                    f,
                    "  episode {} {} ({}), {:.3} s: {} steps in {} segments, {} gaps, {} before first status, \
                     {} without action; {} frames, {} cycles dropped; ended by {}",
                    c.episode_id,
                    c.kind.as_str(),
                    c.task,
                    secs(c.end_ns.saturating_sub(c.start_ns)),
                    c.steps_written,
                    c.segments,
                    c.gaps.len(),
                    c.steps_before_status,
                    c.steps_without_action,
                    e.can_frames,
                    e.cycles_dropped,
                    ended(c.ended_by)
                )?;
                for g in &c.gaps {
                    let after = g.after_status_ns.map_or("episode start".to_string(), |t| {
                        format!("{:.3} s", secs(t.saturating_sub(c.start_ns)))
                    });
                    let until = g
                        .before_status_ns
                        .map_or("the episode's end".to_string(), |t| {
                            format!("{:.3} s", secs(t.saturating_sub(c.start_ns)))
                        });
                    let missing = g
                        .missing_cycles
                        .map_or("unknown".to_string(), |m| m.to_string());
                    writeln!(
                        f,
                        "    gap: no status from {after} to {until} ({missing} cycles missing), {} steps not written",
                        g.steps_dropped
                    )?;
                }
            }
            for s in &i.skipped_episodes {
                writeln!(
                    f,
                    "  episode {} ({}) left out: {}",
                    s.episode_id, s.task, s.reason
                )?;
            }
            for b in &i.bad_messages {
                writeln!(f, "  LOST message: {}", b.error)?;
            }
            if let Some(tr) = &i.truncation {
                writeln!(
                    f,
                    "  LOST: reading stopped ({} of {} bytes taken by the reader): {}",
                    tr.bytes_read, tr.bytes_total, tr.error
                )?;
                match tr.last_record_time_ns {
                    Some(t) => writeln!(
                        f,
                        "  everything after log time {t} ns ({} records read) is lost",
                        i.records_read
                    )?,
                    None => writeln!(f, "  no record was readable: the whole log is lost")?,
                }
                if let Some(ep) = tr.episode_cut {
                    writeln!(
                        f,
                        "  episode {ep} was cut there: its remaining steps are lost"
                    )?;
                }
            }
        }
        Ok(())
    }
}
