//! `lfd log ...`: inspect, decode, recover, import and export MCAP logs, and
//! rebuild a log's Foxglove channels (`lfd log foxglove`).
//!
//! Reports go to stdout (JSON with `--json`); a closed stdout (`lfd log
//! info F | head`) ends the command quietly with exit 0.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use lfd_log::{
    CandumpError, EpisodeKind, EpisodeMark, Goal, LogMetadata, LogReader, export_candump,
    export_candump_to, import_candump_with_episodes, info, parse_candump_line, recover,
};
use lfd_rmp::{RmpMessage, RobotProfile, decode};
use serde_json::{Value, json};

use crate::Exit;
use crate::profile::load_profile;

/// Longest stdin line `decode` looks at; longer ones are reported as garbage.
const MAX_DECODE_LINE: usize = 4096;

/// `lfd log`.
#[derive(Debug, Args)]
pub struct LogArgs {
    /// Which log tool.
    #[command(subcommand)]
    pub command: LogCommand,
}

/// The log tools.
#[derive(Debug, Subcommand)]
pub enum LogCommand {
    /// Channels, message counts, duration, drops and metadata of a log.
    #[command(
        after_help = "Examples:\n  lfd log info logs/run1.mcap\n  lfd log info --json logs/run1.mcap\n\nExit code 3: the log is unfinished or damaged (what is readable is still shown); run `lfd log recover`."
    )]
    Info {
        /// The log.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Decode candump lines from stdin: one JSON object per line, SI values.
    #[command(
        after_help = "Example:\n  candump -L can0 | lfd log decode --profile rmp200\n  lfd log decode < capture.log > decoded.jsonl\n\nUnknown ids, short frames and garbage lines come out as objects with an `error` field; decoding never stops on them."
    )]
    Decode {
        /// Robot profile: rmp200, rmp100, or a profile TOML file.
        #[arg(long, default_value = "rmp200")]
        profile: String,
    },
    /// Turn a truncated or damaged log (a crashed recording's .partial) into a finished one.
    #[command(
        after_help = "Example:\n  lfd log recover logs/run1.mcap.partial logs/run1.mcap\n\nExit code 3: something was lost (the report says what and where)."
    )]
    Recover {
        /// The damaged log.
        input: PathBuf,
        /// The finished log to write.
        output: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Import a can-utils candump log (candump -l / -L / -x) into an MCAP log.
    #[command(
        after_help = "Examples:\n  lfd log import-candump candump-2015-07-10.log logs/imported.mcap --profile rmp200\n  lfd log import-candump capture.log logs/demo.mcap --task positioning \\\n      --episode 2.0..14.5 --goal 1.5,0.3,0.8 --episode 20..31 --goal 2.0,-1.0,0\n  lfd convert logs/demo.mcap --task positioning ...\n\nLines marked ` T` (candump -x) go to /can/tx, all others to /can/rx. --episode marks an episode from START_S to END_S seconds after the capture's first frame (repeatable); --goal gives one goal for all episodes or one per --episode, in order.\n\nExit code 3: some lines were not imported (the report lists the first few)."
    )]
    ImportCandump {
        /// The candump file.
        input: PathBuf,
        /// The log to write.
        output: PathBuf,
        /// Robot profile for decoding status: rmp200, rmp100, or a profile TOML file.
        #[arg(long, default_value = "rmp200")]
        profile: String,
        /// Mark an episode: START_S..END_S, seconds after the first frame (repeatable).
        #[arg(long = "episode", value_name = "START_S..END_S", value_parser = parse_time_range, requires = "task")]
        episodes: Vec<(f64, f64)>,
        /// Task of the marked episodes (`positioning`, ...).
        #[arg(long)]
        task: Option<String>,
        /// Goal x_m,y_m,theta_rad: one for all episodes or one per --episode.
        #[arg(long = "goal", value_name = "X_M,Y_M,THETA_RAD", value_parser = parse_goal)]
        goals: Vec<Goal>,
        /// Who drove in the marked episodes.
        #[arg(long, value_enum, default_value = "demonstration")]
        kind: KindArg,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Copy a log with its Foxglove channels (pose, odom -> base_link, speeds, goal and track, events) rebuilt from its records.
    #[command(
        after_help = "Examples:\n  lfd log foxglove logs/old-run.mcap logs/old-run.foxglove.mcap\n  lfd log foxglove --json logs/demo.mcap /tmp/demo.mcap\n\nFor logs written before lfd-record, lfd-run and the simulator wrote the channels themselves; a log that already has them gets them rebuilt, not twice. Raw frames, every lfd channel, metadata and attachments are copied; the output must not be the input. Open the output in Foxglove with deploy/foxglove/lfd-layout.json.\n\nExit code 3: messages of foreign channels, or that did not decode, were not copied (the report counts them)."
    )]
    Foxglove {
        /// The log to read.
        input: PathBuf,
        /// The log to write.
        output: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Export the CAN frames of a log as a candump log (both directions with R/T markers, log order).
    #[command(
        after_help = "Examples:\n  lfd log export-candump logs/run1.mcap run1.log && canplayer -I run1.log\n  lfd log export-candump logs/run1.mcap - | grep ' 413#'\n\nLines carry can-utils' direction marker (` R` received, ` T` sent, as candump -x logs them). With `-` as the output the lines go to stdout and the summary to stderr."
    )]
    ExportCandump {
        /// The log.
        input: PathBuf,
        /// The candump file to write, or `-` for stdout.
        output: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Who drove in episodes marked at import.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum KindArg {
    /// A teacher drove.
    Demonstration,
    /// A policy drove.
    Execution,
}

fn parse_time_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("`{s}`: expected START_S..END_S, e.g. 2.5..14"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| format!("`{t}` is not a time in seconds (a number >= 0)"))
    };
    let (start, end) = (num(a)?, num(b)?);
    if end <= start {
        return Err(format!("`{s}`: the end must be after the start"));
    }
    Ok((start, end))
}

fn parse_goal(s: &str) -> Result<Goal, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let nums: Option<Vec<f64>> = parts
        .iter()
        .map(|p| p.parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect();
    match nums.as_deref() {
        Some(&[x_m, y_m, theta_rad]) => Ok(Goal {
            x_m,
            y_m,
            theta_rad,
        }),
        _ => Err(format!(
            "`{s}`: expected three numbers X_M,Y_M,THETA_RAD, e.g. 1.5,0.3,0.8"
        )),
    }
}

/// Writes `text` and a newline to stdout; a closed stdout is not an error
/// (`Ok(false)`: stop writing).
fn emit(text: &str) -> anyhow::Result<bool> {
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(anyhow::Error::new(e).context("stdout: writing")),
    }
}

fn print_report<T: serde::Serialize + std::fmt::Display>(
    report: &T,
    as_json: bool,
) -> anyhow::Result<()> {
    let text = if as_json {
        serde_json::to_string_pretty(report)?
    } else {
        report.to_string()
    };
    emit(&text)?;
    Ok(())
}

/// Runs one log tool.
pub fn run(args: LogArgs) -> anyhow::Result<Exit> {
    match args.command {
        LogCommand::Info { file, json } => {
            let info = info(&file)?;
            print_report(&info, json)?;
            Ok(if info.complete {
                Exit::Success
            } else {
                Exit::Incomplete
            })
        }
        LogCommand::Decode { profile } => {
            let profile = load_profile(&profile)?;
            let stdin = std::io::stdin();
            let stdout = std::io::stdout();
            let summary = decode_stream(&mut stdin.lock(), &mut stdout.lock(), &profile)?;
            eprintln!(
                "decoded {} messages; {} unknown ids, {} undecodable frames, {} garbage lines",
                summary.decoded, summary.unknown, summary.undecodable, summary.garbage
            );
            Ok(Exit::Success)
        }
        LogCommand::Recover {
            input,
            output,
            json,
        } => {
            let report = recover(&input, &output)?;
            print_report(&report, json)?;
            let lost =
                report.bytes_lost > 0 || report.orphan_messages > 0 || !report.input_was_finished;
            Ok(if lost {
                Exit::Incomplete
            } else {
                Exit::Success
            })
        }
        LogCommand::ImportCandump {
            input,
            output,
            profile,
            episodes,
            task,
            goals,
            kind,
            json,
        } => {
            if !goals.is_empty() && goals.len() != 1 && goals.len() != episodes.len() {
                eprintln!(
                    "error: {} --goal for {} --episode: give one goal for all episodes or one \
                     per episode",
                    goals.len(),
                    episodes.len()
                );
                return Ok(Exit::Usage);
            }
            let marks: Vec<EpisodeMark> = episodes
                .iter()
                .enumerate()
                .map(|(i, &(start_s, end_s))| EpisodeMark {
                    start_s,
                    end_s,
                    kind: match kind {
                        KindArg::Demonstration => EpisodeKind::Demonstration,
                        KindArg::Execution => EpisodeKind::Execution,
                    },
                    task: task.clone().unwrap_or_default(),
                    goal: goals.get(i).or(goals.first()).copied(),
                })
                .collect();
            let profile = load_profile(&profile)?;
            let meta = LogMetadata::for_this_build(profile);
            let report = import_candump_with_episodes(&input, &output, &meta, &marks)?;
            print_report(&report, json)?;
            Ok(if report.garbage_lines > 0 {
                Exit::Incomplete
            } else {
                Exit::Success
            })
        }
        LogCommand::Foxglove {
            input,
            output,
            json,
        } => {
            let report = lfd_log::foxglove::rebuild_foxglove(&input, &output)?;
            print_report(&report, json)?;
            Ok(if report.messages_dropped > 0 {
                Exit::Incomplete
            } else {
                Exit::Success
            })
        }
        LogCommand::ExportCandump {
            input,
            output,
            json,
        } => {
            let to_stdout = output == Path::new("-");
            let report = if to_stdout {
                let reader = LogReader::open(&input)?;
                let mut out = std::io::stdout().lock();
                match export_candump_to(reader, &input, &mut out, Path::new("<stdout>")) {
                    Ok(r) => r,
                    // The reader of the lines went away: a normal end.
                    Err(e) if e.is_broken_pipe() => return Ok(Exit::Success),
                    Err(e) => return Err(e.into()),
                }
            } else {
                export_candump(&input, &output)?
            };
            let summary = if json {
                serde_json::to_string_pretty(&report)?
            } else {
                format!(
                    "exported {} frames ({} rx, {} tx) from {} to {}{}",
                    report.frames,
                    report.rx_frames,
                    report.tx_frames,
                    report.input.display(),
                    report.output.display(),
                    if report.bad_messages > 0 {
                        format!("; {} undecodable messages skipped", report.bad_messages)
                    } else {
                        String::new()
                    }
                )
            };
            if to_stdout {
                eprintln!("{summary}");
            } else {
                emit(&summary)?;
            }
            Ok(if report.bad_messages > 0 {
                Exit::Incomplete
            } else {
                Exit::Success
            })
        }
    }
}

/// Counts from [`decode_stream`].
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct DecodeSummary {
    /// Frames decoded into a known message.
    pub decoded: u64,
    /// Frames with an identifier the protocol does not know.
    pub unknown: u64,
    /// Frames too short for their message.
    pub undecodable: u64,
    /// Lines that are not candump data frames.
    pub garbage: u64,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

/// One output object for one line, or `None` for a blank line.
pub fn decode_line(
    line_no: u64,
    text: &str,
    profile: &RobotProfile,
    summary: &mut DecodeSummary,
) -> Option<Value> {
    let parsed = match parse_candump_line(text) {
        Ok(p) => p,
        Err(CandumpError::Empty) => return None,
        Err(e) => {
            summary.garbage += 1;
            return Some(json!({
                "line": line_no,
                "error": e.to_string(),
                "error_kind": e.kind(),
                "text": text.chars().take(200).collect::<String>(),
            }));
        }
    };
    let frame = parsed.frame;
    let mut obj = serde_json::Map::new();
    obj.insert("line".into(), json!(line_no));
    obj.insert("time_ns".into(), json!(parsed.time_ns));
    obj.insert("iface".into(), json!(parsed.iface));
    obj.insert("id".into(), json!(format!("{:#05x}", frame.id)));
    match decode(&frame, profile) {
        Ok(RmpMessage::Unknown { id }) => {
            summary.unknown += 1;
            obj.insert("error".into(), json!(format!("unknown CAN id {id:#05x}")));
            obj.insert("error_kind".into(), json!("unknown_id"));
            obj.insert("data".into(), json!(hex(frame.payload())));
        }
        Ok(RmpMessage::Unknown412 { .. }) => {
            summary.unknown += 1;
            obj.insert(
                "error".into(),
                json!("unknown 0x412 payload (only all-zero data is the shutdown command)"),
            );
            obj.insert("error_kind".into(), json!("unknown_0x412_payload"));
            obj.insert("data".into(), json!(hex(frame.payload())));
        }
        Ok(msg) => {
            summary.decoded += 1;
            if let Ok(Value::Object(fields)) = serde_json::to_value(msg) {
                obj.extend(fields);
            }
            if let RmpMessage::Command(counts) = msg {
                let motion = counts.motion(profile);
                obj.insert("velocity_mps".into(), json!(motion.velocity_mps));
                obj.insert("turn_radps".into(), json!(motion.turn_radps));
                if let Some(config) = counts.config() {
                    obj.insert("config".into(), json!(format!("{config:?}")));
                }
            }
        }
        Err(e) => {
            summary.undecodable += 1;
            obj.insert("error".into(), json!(e.to_string()));
            obj.insert("error_kind".into(), json!("short_frame"));
            obj.insert("data".into(), json!(hex(frame.payload())));
        }
    }
    Some(Value::Object(obj))
}

/// Decodes candump lines from `input` to JSON lines on `output`. Only I/O
/// errors stop it.
pub fn decode_stream<R: BufRead, W: Write>(
    input: &mut R,
    output: &mut W,
    profile: &RobotProfile,
) -> anyhow::Result<DecodeSummary> {
    let mut summary = DecodeSummary::default();
    let mut buf = Vec::with_capacity(256);
    let mut line_no = 0u64;
    loop {
        buf.clear();
        let n = std::io::Read::take(&mut *input, MAX_DECODE_LINE as u64 + 1)
            .read_until(b'\n', &mut buf)
            .context("stdin: reading")?;
        if n == 0 {
            break;
        }
        line_no += 1;
        let complete = buf.last() == Some(&b'\n') || buf.len() <= MAX_DECODE_LINE;
        let obj = if !complete {
            // Skip the rest of the overlong line.
            let mut rest = Vec::new();
            loop {
                rest.clear();
                let k = std::io::Read::take(&mut *input, 64 * 1024)
                    .read_until(b'\n', &mut rest)
                    .context("stdin: reading")?;
                if k == 0 || rest.last() == Some(&b'\n') {
                    break;
                }
            }
            summary.garbage += 1;
            Some(
                json!({"line": line_no, "error": format!("line longer than {MAX_DECODE_LINE} bytes"), "error_kind": "too_long_line"}),
            )
        } else {
            let text = String::from_utf8_lossy(&buf);
            decode_line(line_no, &text, profile, &mut summary)
        };
        if let Some(obj) = obj {
            let written = serde_json::to_writer(&mut *output, &obj)
                .map_err(std::io::Error::from)
                .and_then(|()| output.write_all(b"\n"))
                .and_then(|()| output.flush());
            match written {
                Ok(()) => {}
                // The reader went away (`| head`): stop quietly.
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => break,
                Err(e) => return Err(anyhow::Error::new(e).context("stdout: writing")),
            }
        }
    }
    Ok(summary)
}
