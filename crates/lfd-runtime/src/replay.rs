//! Replay of an execution log through the control core: the determinism
//! check. The log holds every input of the core (the frames on `/can/rx`,
//! the time, trigger and measured work time of each step on `/policy/step`)
//! and everything needed to rebuild it (the bundle attachment, the `lfd`
//! profile, the `lfd.run` configuration and start time, the goal), so
//! feeding the inputs to a new core must reproduce the logged outputs (the
//! `/can/tx` frames, the `/policy/step` records, the `/rmp/status` cycles and
//! the `/run/event` events) exactly, in order. A DWL run's draw stream is
//! started again from the logged `selection_seed`, so every sampled source,
//! hence every command, is reproduced too.

use std::path::Path;

use lfd_control::{ControlConfig, ControlCore, ControlSetup, PolicyPredictor};
use lfd_log::{
    Direction, EpisodeEventKind, LFD_METADATA_NAME, LogMetadata, LogReader, LogRecord, StatusRecord,
};
use lfd_policy::{BundleCheck, PolicyBundle, PolicyKind};
use lfd_rmp::CanFrame;
use lfd_task::{TaskContext, task_by_name};
use serde::Serialize;

use lfd_log::execution::{
    BUNDLE_MEDIA_TYPE, POLICY_STEP_TOPIC, RUN_EVENT_TOPIC, RUN_METADATA_NAME,
};

use crate::Error;

/// What a replay found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Frames fed to the core.
    pub frames: u64,
    /// Steps (ticks and stop requests) fed to the core.
    pub steps: u64,
    /// Logged outputs compared (commands, step records, cycles, events).
    pub outputs_compared: u64,
    /// Of those, 0x413 commands compared bit for bit.
    pub commands_compared: u64,
    /// The first difference, if any: position and both sides.
    pub first_mismatch: Option<String>,
    /// Outputs logged but not reproduced, or reproduced but not logged.
    pub count_mismatch: Option<(u64, u64)>,
    /// The end reason the log's `/episode` stop event gives.
    pub logged_end: Option<String>,
    /// The end reason of the replayed core.
    pub replayed_end: Option<String>,
}

impl ReplayReport {
    /// Whether the replay reproduced the log exactly.
    pub fn is_exact(&self) -> bool {
        self.first_mismatch.is_none() && self.count_mismatch.is_none() && self.logged_end.is_some()
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Output {
    Command(CanFrame),
    Step(serde_json::Value),
    Status(serde_json::Value),
    Event(serde_json::Value),
}

fn to_json<T: Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

fn bad_log(path: &Path, reason: impl Into<String>) -> Error {
    Error::Replay {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// What must be read before the first input.
#[derive(Default)]
struct Preamble {
    meta: Option<LogMetadata>,
    run: Option<std::collections::BTreeMap<String, String>>,
    bundle: Option<Vec<u8>>,
}

fn build_core(path: &Path, p: &Preamble) -> Result<ControlCore<PolicyPredictor>, Error> {
    let meta = p
        .meta
        .as_ref()
        .ok_or_else(|| bad_log(path, "no `lfd` metadata record"))?;
    let run = p
        .run
        .as_ref()
        .ok_or_else(|| bad_log(path, format!("no `{RUN_METADATA_NAME}` metadata record")))?;
    let bytes = p
        .bundle
        .as_ref()
        .ok_or_else(|| bad_log(path, "no policy bundle attached"))?;
    let get = |k: &str| {
        run.get(k)
            .ok_or_else(|| bad_log(path, format!("`{RUN_METADATA_NAME}` has no `{k}`")))
    };
    let task_name = get("task")?;
    let task = task_by_name(task_name).map_err(|e| bad_log(path, e.to_string()))?;
    let config: ControlConfig = serde_json::from_str(get("control_config")?)
        .map_err(|e| bad_log(path, format!("control_config: {e}")))?;
    let start_ns: u64 = get("start_time_ns")?
        .parse()
        .map_err(|e| bad_log(path, format!("start_time_ns: {e}")))?;
    let goal = meta
        .extra
        .get("goal")
        .ok_or_else(|| bad_log(path, "the `lfd` record has no goal"))?;
    let g = crate::parse_goal(goal).map_err(|e| bad_log(path, e))?;
    let bundle = PolicyBundle::from_bytes(
        bytes,
        &BundleCheck {
            task: task.as_ref(),
            robot_profile: Some(&meta.profile.name),
        },
    )
    .map_err(|source| Error::BundleRefused {
        path: path.to_path_buf(),
        source,
    })?;
    // The draw stream starts from the logged seed. Logs written before the
    // seed was logged ran no sampled selection; a DWL run needs its seed.
    let seed = match run.get("selection_seed") {
        Some(v) => v
            .parse::<u64>()
            .map_err(|e| bad_log(path, format!("selection_seed `{v}`: {e}")))?,
        None if bundle.policy.kind() == PolicyKind::Dwl => {
            return Err(bad_log(
                path,
                format!(
                    "`{RUN_METADATA_NAME}` has no `selection_seed`, which a dwl run's sampled source selection needs"
                ),
            ));
        }
        None => 0,
    };
    let mut context = match meta.extra.get(crate::TRACK_KEY) {
        Some(text) => {
            let track = lfd_track::Track::parse(crate::TRACK_KEY, text)
                .map_err(|e| bad_log(path, format!("the logged track: {e}")))?;
            TaskContext::track(std::sync::Arc::new(track))
        }
        None => TaskContext::goal_pose(g.x_m, g.y_m, g.theta_rad),
    };
    if let Some(o) = meta.extra.get(crate::FIELD_ORIGIN_KEY) {
        let o = crate::parse_goal(o)
            .map_err(|e| bad_log(path, format!("{}: {e}", crate::FIELD_ORIGIN_KEY)))?;
        context = context.with_odometry_origin(o.x_m, o.y_m, o.theta_rad);
    }
    let spec = bundle.policy.action_spec().clone();
    let setup = ControlSetup::new(task, context, meta.profile.clone(), &spec, config)
        .map_err(|e| bad_log(path, e.to_string()))?;
    Ok(setup.start(PolicyPredictor::new(bundle.policy, seed), start_ns))
}

/// Step record fields added after logs were first written: a logged record
/// without one is compared without it (its run had no such output).
const LATER_STEP_FIELDS: [&str; 2] = ["support_class", "selection_draw"];

fn drop_fields_older_logs_lack(logged: &serde_json::Value, replayed: &mut serde_json::Value) {
    if let (Some(l), Some(r)) = (logged.as_object(), replayed.as_object_mut()) {
        for k in LATER_STEP_FIELDS {
            if !l.contains_key(k) {
                r.remove(k);
            }
        }
    }
}

/// Replays the execution log at `path` (see the module documentation).
pub fn replay(path: &Path) -> Result<ReplayReport, Error> {
    replay_records(path, LogReader::open(path)?)
}

/// Replays an execution log held in memory (a simulated run's); `label`
/// names it in errors.
pub fn replay_reader<R: std::io::Read>(source: R, label: &Path) -> Result<ReplayReport, Error> {
    replay_records(label, LogReader::from_reader(source, label))
}

fn replay_records<R: std::io::Read>(
    path: &Path,
    reader: LogReader<R>,
) -> Result<ReplayReport, Error> {
    let mut pre = Preamble::default();
    let mut core: Option<ControlCore<PolicyPredictor>> = None;
    // lfd-run logs one interface, index 0.
    let log_iface = 0u8;
    let mut logged: Vec<Output> = Vec::new();
    let mut replayed: Vec<Output> = Vec::new();
    let mut report = ReplayReport {
        frames: 0,
        steps: 0,
        outputs_compared: 0,
        commands_compared: 0,
        first_mismatch: None,
        count_mismatch: None,
        logged_end: None,
        replayed_end: None,
    };
    for rec in reader {
        let rec = rec?;
        let needs_core = matches!(
            &rec,
            LogRecord::Can { .. } | LogRecord::Status { .. } | LogRecord::Json { .. }
        );
        if needs_core && core.is_none() {
            core = Some(build_core(path, &pre)?);
        }
        match rec {
            LogRecord::Metadata { name, map } if name == LFD_METADATA_NAME => {
                pre.meta = Some(LogMetadata::from_map(&map, path)?);
            }
            LogRecord::Metadata { name, map } if name == RUN_METADATA_NAME => {
                pre.run = Some(map);
            }
            LogRecord::Attachment {
                media_type, data, ..
            } if media_type == BUNDLE_MEDIA_TYPE => pre.bundle = Some(data),
            LogRecord::Can {
                dir,
                iface,
                time_ns,
                frame,
            } => {
                let Some(c) = core.as_mut() else { continue };
                match dir {
                    Direction::Rx if iface == log_iface => {
                        report.frames += 1;
                        let out = c.on_frame(time_ns, &frame);
                        if let Some(cy) = out.cycle
                            && crate::pose_is_finite(&cy.odom_pose)
                        {
                            replayed.push(Output::Status(to_json(&StatusRecord {
                                iface: log_iface,
                                cycle: cy.cycle,
                                odom_pose: cy.odom_pose,
                            })));
                        }
                        replayed.extend(out.events.iter().map(|e| Output::Event(to_json(e))));
                    }
                    Direction::Tx => logged.push(Output::Command(frame)),
                    Direction::Rx => {}
                }
            }
            LogRecord::Status { rec, .. } => logged.push(Output::Status(to_json(&rec))),
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } => {
                let Some(c) = core.as_mut() else { continue };
                if channel == POLICY_STEP_TOPIC {
                    report.steps += 1;
                    let out = match value.get("trigger").and_then(|t| t.as_str()) {
                        Some("stop_request") => c.request_stop(time_ns),
                        Some("tick") => {
                            let compute = value
                                .get("last_compute_ns")
                                .and_then(serde_json::Value::as_u64)
                                .ok_or_else(|| {
                                    bad_log(path, "a /policy/step record has no last_compute_ns")
                                })?;
                            c.tick(time_ns, compute)
                        }
                        other => {
                            return Err(bad_log(
                                path,
                                format!("a /policy/step record has trigger {other:?}"),
                            ));
                        }
                    };
                    let mut step = to_json(&out.record);
                    drop_fields_older_logs_lack(&value, &mut step);
                    logged.push(Output::Step(value));
                    replayed.push(Output::Step(step));
                    if out.send_motion {
                        replayed.push(Output::Command(out.frame));
                    }
                    if let Some(notice) = out.notice {
                        replayed.push(Output::Command(notice));
                    }
                    replayed.extend(out.events.iter().map(|e| Output::Event(to_json(e))));
                } else if channel == RUN_EVENT_TOPIC {
                    logged.push(Output::Event(value));
                } else if channel == lfd_log::CAN_ERROR_TOPIC {
                    // The runtime held the robot on bus-off / error-passive.
                    let rec: lfd_log::CanErrorRecord = serde_json::from_value(value)
                        .map_err(|e| bad_log(path, format!("a /can/error record: {e}")))?;
                    let frame = lfd_rmp::ErrorFrame {
                        iface: 0,
                        time_ns,
                        class_bits: rec.class_bits,
                        data: rec.data,
                    };
                    if frame.holds_robot() {
                        let out = c.on_bus_error();
                        replayed.extend(out.events.iter().map(|e| Output::Event(to_json(e))));
                    }
                }
            }
            LogRecord::Episode { ev, .. } if ev.event == EpisodeEventKind::Stop => {
                report.logged_end = ev.reason;
            }
            _ => {}
        }
    }
    report.replayed_end = core
        .as_ref()
        .and_then(|c| c.ended())
        .map(|r| r.as_str().to_string());
    for (i, (a, b)) in logged.iter().zip(&replayed).enumerate() {
        report.outputs_compared += 1;
        report.commands_compared += u64::from(matches!(a, Output::Command(_)));
        if a != b {
            report.first_mismatch = Some(format!("output {i}: logged {a:?}, replayed {b:?}"));
            break;
        }
    }
    if logged.len() != replayed.len() {
        report.count_mismatch = Some((logged.len() as u64, replayed.len() as u64));
    }
    if report.logged_end.is_some() && report.logged_end != report.replayed_end {
        report.first_mismatch.get_or_insert(format!(
            "episode end: logged {:?}, replayed {:?}",
            report.logged_end, report.replayed_end
        ));
    }
    Ok(report)
}
