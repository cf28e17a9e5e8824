//! The Foxglove channels, derived in one place: what a log carries beside
//! its raw frames so that Foxglove shows it as it is, without a converter.
//!
//! With [`WriterOptions::foxglove`](crate::WriterOptions) set, the
//! [`LogWriter`] derives these messages itself from what it is given to
//! write, so the recorder, the runtime (`lfd-run` and every simulated
//! execution), the simulator's demonstrations and the rebuild of an older
//! log ([`rebuild_foxglove`], `lfd log foxglove IN OUT`) share this code and
//! write the same messages for the same records:
//!
//! | topic | schema | from |
//! |-------|--------|------|
//! | [`POSE_TOPIC`] | `foxglove.PoseInFrame` | each `/rmp/status` of interface 0: the odometry pose in [`ODOM_FRAME`] |
//! | [`TRANSFORM_TOPIC`] | `foxglove.FrameTransform` | the same pose as [`ODOM_FRAME`] -> [`BASE_FRAME`] |
//! | [`SPEEDS_TOPIC`] | `lfd.Speeds` (ours, plottable) | each `/rmp/status` of interface 0: measured speeds (0x402), with the last commanded speeds (the last 0x413 on interface 0, received or sent) |
//! | [`SCENE_TOPIC`] | `foxglove.SceneUpdate` | the goal of each `/episode` start (an arrow and a label); the driven track, one line entity per second of status |
//! | [`LOG_TOPIC`] | `foxglove.Log` | each `/episode` event (INFO), each `/run/event` (the control core's safety events), each `/can/error` |
//!
//! Every time inside a message is a [`Time`] (`{sec, nsec}`), so nothing is
//! lost in JavaScript; the MCAP log time of each message is the time of the
//! record it came from. The raw frames stay the truth: the pose is the one
//! `/rmp/status` carries (itself integrated from the 0x404 frames by
//! `lfd-rmp`'s odometry), the commanded speeds are decoded from the raw
//! 0x413 frames with the log's profile. A trajectory task's reference path
//! is not in any log today, so the scene shows the goal (when the task has
//! one) and the driven track.
//!
//! Only interface 0 (the first interface a log names: the robot's) is
//! derived. The hot path (a status cycle) does not allocate: the messages
//! borrow their strings, the writer reuses its JSON buffer, and the track's
//! point buffer is allocated once.

use std::io::{BufReader, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use lfd_rmp::{CanFrame, Pose2, RmpMessage, RobotProfile, decode, id};
use serde::Serialize;
use serde::ser::SerializeSeq;

use crate::execution::RUN_EVENT_TOPIC;
use crate::metadata::{INTERFACES_METADATA_NAME, LFD_METADATA_NAME};
use crate::reader::{Item, LogReader, LogRecord};
use crate::records::{CAN_ERROR_TOPIC, EpisodeEvent, EpisodeEventKind, EpisodeKind, StatusRecord};
use crate::{LogError, LogMetadata, LogWriter, WriterOptions};

/// Prefix of every derived topic; [`LogWriter::write_json`] refuses it.
pub const TOPIC_PREFIX: &str = "/foxglove/";
/// The robot's odometry pose.
pub const POSE_TOPIC: &str = "/foxglove/pose";
/// The odom -> base_link transform.
pub const TRANSFORM_TOPIC: &str = "/foxglove/tf";
/// Goal and driven track.
pub const SCENE_TOPIC: &str = "/foxglove/scene";
/// Episode and safety events.
pub const LOG_TOPIC: &str = "/foxglove/log";
/// Commanded and measured speeds.
pub const SPEEDS_TOPIC: &str = "/foxglove/speeds";

/// Schema name of [`POSE_TOPIC`].
pub const POSE_SCHEMA_NAME: &str = "foxglove.PoseInFrame";
/// Schema name of [`TRANSFORM_TOPIC`].
pub const TRANSFORM_SCHEMA_NAME: &str = "foxglove.FrameTransform";
/// Schema name of [`SCENE_TOPIC`].
pub const SCENE_SCHEMA_NAME: &str = "foxglove.SceneUpdate";
/// Schema name of [`LOG_TOPIC`].
pub const LOG_SCHEMA_NAME: &str = "foxglove.Log";
/// Schema name of [`SPEEDS_TOPIC`] (ours: Foxglove defines no such schema).
pub const SPEEDS_SCHEMA_NAME: &str = "lfd.Speeds";

/// JSON Schema stored with [`POSE_TOPIC`]: what we write, in Foxglove's
/// field names (`schemas/foxglove-pose-in-frame.schema.json`).
pub const POSE_SCHEMA_JSON: &str =
    include_str!("../../../schemas/foxglove-pose-in-frame.schema.json");
/// JSON Schema stored with [`TRANSFORM_TOPIC`].
pub const TRANSFORM_SCHEMA_JSON: &str =
    include_str!("../../../schemas/foxglove-frame-transform.schema.json");
/// JSON Schema stored with [`SCENE_TOPIC`].
pub const SCENE_SCHEMA_JSON: &str =
    include_str!("../../../schemas/foxglove-scene-update.schema.json");
/// JSON Schema stored with [`LOG_TOPIC`].
pub const LOG_SCHEMA_JSON: &str = include_str!("../../../schemas/foxglove-log.schema.json");
/// JSON Schema of [`SPEEDS_TOPIC`] (`schemas/speeds.schema.json`).
pub const SPEEDS_SCHEMA_JSON: &str = include_str!("../../../schemas/speeds.schema.json");

/// The derived channels: (topic, schema name, schema), in registration order.
pub const CHANNELS: [(&str, &str, &str); 5] = [
    (POSE_TOPIC, POSE_SCHEMA_NAME, POSE_SCHEMA_JSON),
    (
        TRANSFORM_TOPIC,
        TRANSFORM_SCHEMA_NAME,
        TRANSFORM_SCHEMA_JSON,
    ),
    (SPEEDS_TOPIC, SPEEDS_SCHEMA_NAME, SPEEDS_SCHEMA_JSON),
    (SCENE_TOPIC, SCENE_SCHEMA_NAME, SCENE_SCHEMA_JSON),
    (LOG_TOPIC, LOG_SCHEMA_NAME, LOG_SCHEMA_JSON),
];
const POSE: usize = 0;
const TRANSFORM: usize = 1;
const SPEEDS: usize = 2;
const SCENE: usize = 3;
const LOG: usize = 4;

/// The fixed frame: the log's odometry frame (origin at the first cycle).
pub const ODOM_FRAME: &str = "odom";
/// The robot's frame.
pub const BASE_FRAME: &str = "base_link";

/// A track entity ends after this much log time of status (ns).
const TRACK_ENTITY_NS: u64 = 1_000_000_000;
/// A track point is kept when the robot moved at least this far (m).
const TRACK_MIN_STEP_M: f64 = 0.01;
/// Track points buffered per entity (at 100 Hz and the step above, a
/// second holds at most 101); allocated once.
const TRACK_CAPACITY: usize = 128;

/// Whether `topic` is a derived channel (rebuilt, never copied).
pub fn is_foxglove_topic(topic: &str) -> bool {
    topic.starts_with(TOPIC_PREFIX)
}

/// A time as Foxglove's JSON encoding has it: whole seconds and
/// nanoseconds, each exact in a JavaScript number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Seconds since the Unix epoch.
    pub sec: u32,
    /// Nanoseconds within the second (0..=999,999,999).
    pub nsec: u32,
}

impl Time {
    /// The time of `ns` since the Unix epoch (seconds saturate in 2106).
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A duration (`lifetime`: zero is forever).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nsec: u32,
}

/// `foxglove.Vector3` / `foxglove.Point3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// A rotation of `yaw_rad` about +z.
    pub fn from_yaw(yaw_rad: f64) -> Self {
        let (s, c) = (yaw_rad / 2.0).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position (m).
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// A planar pose on the floor (z = 0).
    pub fn planar(x_m: f64, y_m: f64, theta_rad: f64) -> Self {
        Self {
            position: Vector3 {
                x: x_m,
                y: y_m,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(theta_rad),
        }
    }
}

/// `foxglove.PoseInFrame`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseInFrame<'a> {
    /// Time of the status cycle.
    pub timestamp: Time,
    /// [`ODOM_FRAME`].
    pub frame_id: &'a str,
    /// The pose.
    pub pose: Pose,
}

/// `foxglove.FrameTransform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameTransform<'a> {
    /// Time of the status cycle.
    pub timestamp: Time,
    /// [`ODOM_FRAME`].
    pub parent_frame_id: &'a str,
    /// [`BASE_FRAME`].
    pub child_frame_id: &'a str,
    /// The robot's position in the parent frame (m).
    pub translation: Vector3,
    /// The robot's heading.
    pub rotation: Quaternion,
}

/// `lfd.Speeds`: commanded and measured speeds, one record per status
/// cycle (null where not known yet).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Speeds {
    /// Time of the status cycle.
    pub timestamp: Time,
    /// The last 0x413's translational speed (m/s).
    pub commanded_velocity_mps: Option<f64>,
    /// The last 0x413's turn rate (rad/s).
    pub commanded_turn_radps: Option<f64>,
    /// Mean of the wheel speeds of 0x402 (m/s).
    pub measured_velocity_mps: Option<f64>,
    /// Yaw rate of 0x402 (rad/s).
    pub measured_turn_radps: Option<f64>,
}

/// `foxglove.LogLevel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogLevel {
    /// 2.
    Info,
    /// 3.
    Warning,
    /// 4.
    Error,
}

impl Serialize for LogLevel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(match self {
            Self::Info => 2,
            Self::Warning => 3,
            Self::Error => 4,
        })
    }
}

/// `foxglove.Log`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Log<'a> {
    /// Time of the event.
    pub timestamp: Time,
    /// Level.
    pub level: LogLevel,
    /// The event in words.
    pub message: &'a str,
    /// Where it came from: the source channel (`/episode`, `/run/event`,
    /// `/can/error`).
    pub name: &'a str,
    /// Empty (not from a source file).
    pub file: &'a str,
    /// 0.
    pub line: u32,
}

/// An empty array (the primitive kinds we do not use).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Empty;

impl Serialize for Empty {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_seq(Some(0))?.end()
    }
}

/// `foxglove.Color` (0..1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

const GOAL_COLOR: Color = Color {
    r: 0.1,
    g: 0.8,
    b: 0.2,
    a: 1.0,
};
const TRACK_COLOR: Color = Color {
    r: 0.2,
    g: 0.4,
    b: 1.0,
    a: 1.0,
};

/// `foxglove.ArrowPrimitive`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Arrow {
    /// Tail and direction.
    pub pose: Pose,
    /// m.
    pub shaft_length: f64,
    /// m.
    pub shaft_diameter: f64,
    /// m.
    pub head_length: f64,
    /// m.
    pub head_diameter: f64,
    /// Colour.
    pub color: Color,
}

/// `foxglove.LinePrimitive` (a line strip).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Line<'a> {
    /// 0: LINE_STRIP.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Identity: points are in the entity's frame.
    pub pose: Pose,
    /// m.
    pub thickness: f64,
    /// Thickness in m, not pixels.
    pub scale_invariant: bool,
    /// The points.
    pub points: &'a [Vector3],
    /// Colour of the whole line.
    pub color: Color,
    /// No per-point colours.
    pub colors: Empty,
    /// No indices: the points in order.
    pub indices: Empty,
}

/// `foxglove.TextPrimitive`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Text<'a> {
    /// Where.
    pub pose: Pose,
    /// Faces the camera.
    pub billboard: bool,
    /// Pixels (scale invariant).
    pub font_size: f64,
    /// Size in pixels.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: &'a str,
}

/// `foxglove.SceneEntity`, with the primitives we draw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SceneEntity<'a> {
    /// Time of the record it came from.
    pub timestamp: Time,
    /// [`ODOM_FRAME`].
    pub frame_id: &'a str,
    /// `goal/<episode>` or `track/<n>`.
    pub id: &'a str,
    /// Zero: until replaced or deleted.
    pub lifetime: Duration,
    /// Drawn where the frame was at `timestamp`.
    pub frame_locked: bool,
    /// None.
    pub metadata: Empty,
    /// The goal's arrow.
    pub arrows: &'a [Arrow],
    /// None.
    pub cubes: Empty,
    /// None.
    pub spheres: Empty,
    /// None.
    pub cylinders: Empty,
    /// The track.
    pub lines: &'a [Line<'a>],
    /// None.
    pub triangles: Empty,
    /// The goal's label.
    pub texts: &'a [Text<'a>],
    /// None.
    pub models: Empty,
}

/// `foxglove.SceneUpdate` (no deletions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SceneUpdate<'a> {
    /// None.
    pub deletions: Empty,
    /// The entities added or replaced.
    pub entities: &'a [SceneEntity<'a>],
}

const NO_LIFETIME: Duration = Duration { sec: 0, nsec: 0 };

fn entity<'a>(time_ns: u64, id: &'a str) -> SceneEntity<'a> {
    SceneEntity {
        timestamp: Time::from_ns(time_ns),
        frame_id: ODOM_FRAME,
        id,
        lifetime: NO_LIFETIME,
        frame_locked: false,
        metadata: Empty,
        arrows: &[],
        cubes: Empty,
        spheres: Empty,
        cylinders: Empty,
        lines: &[],
        triangles: Empty,
        texts: &[],
        models: Empty,
    }
}

/// The pose message of a status cycle.
pub fn pose_in_frame(time_ns: u64, pose: Pose2) -> PoseInFrame<'static> {
    PoseInFrame {
        timestamp: Time::from_ns(time_ns),
        frame_id: ODOM_FRAME,
        pose: Pose::planar(pose.x_m, pose.y_m, pose.theta_rad),
    }
}

/// The odom -> base_link transform of a status cycle.
pub fn frame_transform(time_ns: u64, pose: Pose2) -> FrameTransform<'static> {
    let p = Pose::planar(pose.x_m, pose.y_m, pose.theta_rad);
    FrameTransform {
        timestamp: Time::from_ns(time_ns),
        parent_frame_id: ODOM_FRAME,
        child_frame_id: BASE_FRAME,
        translation: p.position,
        rotation: p.orientation,
    }
}

/// The speeds record of a status cycle, with the last commanded speeds.
pub fn speeds(time_ns: u64, rec: &StatusRecord, commanded: Option<(f64, f64)>) -> Speeds {
    let w = rec.cycle.wheel_speeds;
    Speeds {
        timestamp: Time::from_ns(time_ns),
        commanded_velocity_mps: commanded.map(|c| c.0),
        commanded_turn_radps: commanded.map(|c| c.1),
        measured_velocity_mps: w.map(|w| 0.5 * (w.left_wheel_mps + w.right_wheel_mps)),
        measured_turn_radps: w.map(|w| w.yaw_rate_radps),
    }
}

/// An episode event in words, for [`LOG_TOPIC`].
pub fn episode_text(ev: &EpisodeEvent) -> String {
    let kind = match ev.kind {
        EpisodeKind::Demonstration => "demonstration",
        EpisodeKind::Execution => "execution",
    };
    let mut s = match ev.event {
        EpisodeEventKind::Start => {
            format!("episode {} start: {kind} of {}", ev.episode_id, ev.task)
        }
        EpisodeEventKind::Stop => format!("episode {} stop: {kind} of {}", ev.episode_id, ev.task),
    };
    if let Some(g) = ev.goal {
        s.push_str(&format!(
            ", goal x {:.3} m, y {:.3} m, theta {:.3} rad",
            g.x_m, g.y_m, g.theta_rad
        ));
    }
    if let Some(t) = &ev.teacher {
        s.push_str(&format!(", teacher {t}"));
    }
    if let Some(p) = &ev.primitive {
        s.push_str(&format!(", primitive {p}"));
    }
    if let Some(r) = &ev.reason {
        s.push_str(&format!(", ended by {r}"));
    }
    s
}

/// The level and words of a `/run/event` record (its JSON): a fault is an
/// error, the return of fresh inputs and the episode's end are news, the
/// rest (holds, overruns) are warnings.
pub fn run_event_log(value: &serde_json::Value) -> (LogLevel, String) {
    let event = value
        .get("event")
        .and_then(serde_json::Value::as_str)
        .unwrap_or("unknown");
    let level = match event {
        "fault" => LogLevel::Error,
        "inputs_fresh" | "episode_ended" => LogLevel::Info,
        _ => LogLevel::Warning,
    };
    let mut details = String::new();
    if let Some(map) = value.as_object() {
        for (k, v) in map.iter().filter(|(k, _)| *k != "event") {
            if !details.is_empty() {
                details.push_str(", ");
            }
            details.push_str(&format!("{k} {v}"));
        }
    }
    let text = if details.is_empty() {
        format!("run event {event}")
    } else {
        format!("run event {event}: {details}")
    };
    (level, text)
}

/// A `/can/error` record (its JSON) in words.
pub fn can_error_text(value: &serde_json::Value) -> String {
    let classes = value
        .get("classes")
        .and_then(serde_json::Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(serde_json::Value::as_str)
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default();
    let iface = value.get("iface").and_then(serde_json::Value::as_u64);
    match iface {
        Some(i) => format!("CAN error frame on interface {i}: {classes}"),
        None => format!("CAN error frame: {classes}"),
    }
}

/// The writer's derivation state (one per log, allocated when it starts).
#[derive(Debug)]
pub(crate) struct Deriver {
    profile: RobotProfile,
    /// Indexes of the derived channels in the writer's JSON channels.
    channels: [usize; 5],
    commanded: Option<(f64, f64)>,
    track: Vec<Vector3>,
    track_started_ns: Option<u64>,
    track_last_ns: u64,
    track_entities: u32,
    id_buf: String,
}

impl Deriver {
    pub(crate) fn new(profile: RobotProfile, channels: [usize; 5]) -> Self {
        Self {
            profile,
            channels,
            commanded: None,
            track: Vec::with_capacity(TRACK_CAPACITY),
            track_started_ns: None,
            track_last_ns: 0,
            track_entities: 0,
            id_buf: String::with_capacity(32),
        }
    }

    /// A raw frame: a 0x413 on interface 0 sets the commanded speeds.
    #[inline]
    pub(crate) fn on_frame(&mut self, iface: u8, frame: &CanFrame) {
        if iface == 0
            && frame.id == id::COMMAND
            && let Ok(RmpMessage::Command(c)) = decode(frame, &self.profile)
        {
            let m = c.motion(&self.profile);
            self.commanded = Some((m.velocity_mps, m.turn_radps));
        }
    }
}

/// What a derivation step asks the writer to write (the writer owns the
/// channels and the JSON buffer).
pub(crate) trait Sink {
    fn put<T: Serialize>(&mut self, index: usize, time_ns: u64, value: &T) -> Result<(), LogError>;
}

/// A status cycle: pose, transform, speeds, and the track (interface 0).
pub(crate) fn on_status<S: Sink>(
    d: &mut Deriver,
    out: &mut S,
    time_ns: u64,
    rec: &StatusRecord,
) -> Result<(), LogError> {
    if rec.iface != 0 {
        return Ok(());
    }
    let p = rec.odom_pose;
    out.put(d.channels[POSE], time_ns, &pose_in_frame(time_ns, p))?;
    out.put(d.channels[TRANSFORM], time_ns, &frame_transform(time_ns, p))?;
    out.put(
        d.channels[SPEEDS],
        time_ns,
        &speeds(time_ns, rec, d.commanded),
    )?;
    let point = Vector3 {
        x: p.x_m,
        y: p.y_m,
        z: 0.0,
    };
    let moved = d
        .track
        .last()
        .is_none_or(|q| (q.x - point.x).hypot(q.y - point.y) >= TRACK_MIN_STEP_M);
    if moved && point.x.is_finite() && point.y.is_finite() {
        if d.track.len() == d.track.capacity() {
            flush_track(d, out)?;
        }
        d.track.push(point);
        d.track_last_ns = time_ns;
        d.track_started_ns.get_or_insert(time_ns);
    }
    if d.track_started_ns
        .is_some_and(|t0| time_ns.saturating_sub(t0) >= TRACK_ENTITY_NS)
    {
        flush_track(d, out)?;
    }
    Ok(())
}

/// Writes the buffered track points as the next `track/<n>` entity, and
/// keeps the last point as the start of the next one (the line goes on).
pub(crate) fn flush_track<S: Sink>(d: &mut Deriver, out: &mut S) -> Result<(), LogError> {
    if d.track.len() >= 2 {
        use std::fmt::Write as _;
        d.id_buf.clear();
        let _ = write!(d.id_buf, "track/{}", d.track_entities);
        d.track_entities += 1;
        let lines = [Line {
            kind: 0,
            pose: Pose::planar(0.0, 0.0, 0.0),
            thickness: 0.03,
            scale_invariant: false,
            points: &d.track,
            color: TRACK_COLOR,
            colors: Empty,
            indices: Empty,
        }];
        let t = d.track_last_ns;
        let entities = [SceneEntity {
            lines: &lines,
            ..entity(t, &d.id_buf)
        }];
        out.put(
            d.channels[SCENE],
            t,
            &SceneUpdate {
                deletions: Empty,
                entities: &entities,
            },
        )?;
        let last = d.track[d.track.len() - 1];
        d.track.clear();
        d.track.push(last);
        d.track_started_ns = Some(t);
    }
    Ok(())
}

/// An episode event: a Log line; at a start with a goal, the goal entity.
pub(crate) fn on_episode<S: Sink>(
    d: &mut Deriver,
    out: &mut S,
    time_ns: u64,
    ev: &EpisodeEvent,
) -> Result<(), LogError> {
    let text = episode_text(ev);
    out.put(
        d.channels[LOG],
        time_ns,
        &Log {
            timestamp: Time::from_ns(time_ns),
            level: LogLevel::Info,
            message: &text,
            name: crate::records::EPISODE_TOPIC,
            file: "",
            line: 0,
        },
    )?;
    if let (EpisodeEventKind::Start, Some(g)) = (ev.event, ev.goal) {
        let id = format!("goal/{}", ev.episode_id);
        let pose = Pose::planar(g.x_m, g.y_m, g.theta_rad);
        let arrows = [Arrow {
            pose,
            shaft_length: 0.3,
            shaft_diameter: 0.04,
            head_length: 0.12,
            head_diameter: 0.1,
            color: GOAL_COLOR,
        }];
        let label = format!("goal {}", ev.episode_id);
        let texts = [Text {
            pose: Pose::planar(g.x_m, g.y_m, 0.0),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: GOAL_COLOR,
            text: &label,
        }];
        let entities = [SceneEntity {
            arrows: &arrows,
            texts: &texts,
            ..entity(time_ns, &id)
        }];
        out.put(
            d.channels[SCENE],
            time_ns,
            &SceneUpdate {
                deletions: Empty,
                entities: &entities,
            },
        )?;
    }
    Ok(())
}

/// Whether a message on `channel` (written by `write_json`) has a derived
/// message: `/run/event` and `/can/error`.
pub(crate) fn derives_from_json(channel: &str) -> bool {
    channel == RUN_EVENT_TOPIC || channel == CAN_ERROR_TOPIC
}

/// A message on another JSON channel (already serialised as `json`): a
/// `/run/event` or `/can/error` becomes a Log line.
pub(crate) fn on_json<S: Sink>(
    d: &mut Deriver,
    out: &mut S,
    channel: &str,
    time_ns: u64,
    json: &[u8],
) -> Result<(), LogError> {
    let (level, text) = match channel {
        RUN_EVENT_TOPIC => match serde_json::from_slice(json) {
            Ok(v) => run_event_log(&v),
            Err(_) => return Ok(()),
        },
        CAN_ERROR_TOPIC => match serde_json::from_slice(json) {
            Ok(v) => (LogLevel::Warning, can_error_text(&v)),
            Err(_) => return Ok(()),
        },
        _ => return Ok(()),
    };
    out.put(
        d.channels[LOG],
        time_ns,
        &Log {
            timestamp: Time::from_ns(time_ns),
            level,
            message: &text,
            name: channel,
            file: "",
            line: 0,
        },
    )
}

/// What [`rebuild_foxglove`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct FoxgloveReport {
    /// The log read.
    pub input: PathBuf,
    /// The log written.
    pub output: PathBuf,
    /// Messages copied (raw frames and every channel of ours).
    pub messages_copied: u64,
    /// Messages of derived channels in the input, dropped and rebuilt.
    pub foxglove_messages_replaced: u64,
    /// Messages of channels of no convention of ours, or that did not
    /// decode: not copied (the raw frames never are among them).
    pub messages_dropped: u64,
    /// Metadata records and attachments copied.
    pub records_copied: u64,
}

impl std::fmt::Display for FoxgloveReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} -> {}: {} messages and {} metadata records or attachments copied, Foxglove \
             channels rebuilt",
            self.input.display(),
            self.output.display(),
            self.messages_copied,
            self.records_copied
        )?;
        if self.foxglove_messages_replaced > 0 {
            write!(
                f,
                " ({} messages of the input's own replaced)",
                self.foxglove_messages_replaced
            )?;
        }
        if self.messages_dropped > 0 {
            write!(
                f,
                "; {} messages of foreign channels or that did not decode were not copied",
                self.messages_dropped
            )?;
        }
        Ok(())
    }
}

/// `lfd log foxglove IN OUT`: writes `output`, a copy of `input` with the
/// Foxglove channels rebuilt by the same derivation the live writers use
/// (channels of an input that already has them are replaced, not
/// duplicated). Raw frames, every channel of ours, metadata and
/// attachments are copied in file order; an attachment gets the log time of
/// the record before it (the reader does not keep its own). `output` must
/// not be `input`; it is written through an exclusive temporary renamed
/// into place, so a failure leaves nothing behind.
pub fn rebuild_foxglove(input: &Path, output: &Path) -> Result<FoxgloveReport, LogError> {
    lfd_fs::check_output(output, &[input])?;
    let file = lfd_fs::open_regular(input)?;
    let mut pending = lfd_fs::PendingFile::create(output)?;
    let report = {
        let sink = BufWriter::with_capacity(1 << 18, pending.file_mut());
        let (report, sink) =
            rebuild_foxglove_stream(BufReader::with_capacity(1 << 16, file), input, sink, output)?;
        sink.into_inner()
            .map_err(|e| LogError::io(output, "write", e.into_error()))?;
        report
    };
    pending.commit()?;
    Ok(report)
}

/// [`rebuild_foxglove`] on any source and seekable sink.
pub fn rebuild_foxglove_stream<R: std::io::Read, W: Write + Seek>(
    source: R,
    input: &Path,
    sink: W,
    output: &Path,
) -> Result<(FoxgloveReport, W), LogError> {
    let mut reader = LogReader::from_reader(source, input);
    let mut report = FoxgloveReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        ..FoxgloveReport::default()
    };
    let mut sink = Some(sink);
    let mut writer: Option<LogWriter<W>> = None;
    let mut last_ns = 0u64;
    let no_metadata = || {
        LogError::usage(
            input,
            "has no `lfd` metadata record before its first message",
        )
    };
    while let Some(item) = reader.next_item() {
        let item = item?;
        let record = match item {
            Item::Bad { .. } => {
                report.messages_dropped += 1;
                continue;
            }
            Item::Message { record: None, .. } => {
                report.messages_dropped += 1;
                continue;
            }
            Item::Message {
                channel_id,
                record: Some(record),
                ..
            } => {
                if let LogRecord::Json {
                    channel,
                    time_ns,
                    value,
                } = &record
                {
                    last_ns = *time_ns;
                    if is_foxglove_topic(channel) {
                        report.foxglove_messages_replaced += 1;
                        continue;
                    }
                    let w = writer.as_mut().ok_or_else(no_metadata)?;
                    let (name, text) = reader.schema_of(channel_id).unwrap_or_default();
                    w.write_json(channel, &name, &text, *time_ns, value)?;
                    report.messages_copied += 1;
                    continue;
                }
                record
            }
            Item::Record(record) => record,
        };
        match record {
            LogRecord::Metadata { name, map } if name == LFD_METADATA_NAME && writer.is_none() => {
                let meta = LogMetadata::from_map(&map, input)?;
                let opts = WriterOptions {
                    foxglove: true,
                    ..WriterOptions::default()
                };
                let s = sink.take().ok_or_else(no_metadata)?;
                writer = Some(LogWriter::from_writer(s, output, &meta, opts)?);
                report.records_copied += 1;
            }
            other => {
                let w = writer.as_mut().ok_or_else(no_metadata)?;
                copy_record(w, other, &mut last_ns, &mut report)?;
            }
        }
    }
    let w = writer.ok_or_else(no_metadata)?;
    Ok((report, w.finish_into_inner()?))
}

fn copy_record<W: Write + Seek>(
    w: &mut LogWriter<W>,
    record: LogRecord,
    last_ns: &mut u64,
    report: &mut FoxgloveReport,
) -> Result<(), LogError> {
    match record {
        LogRecord::Can {
            dir,
            iface,
            time_ns,
            frame,
        } => {
            *last_ns = time_ns;
            w.write_can(dir, iface, time_ns, &frame)?;
            w.tick(time_ns)?;
            report.messages_copied += 1;
        }
        LogRecord::Status { time_ns, rec } => {
            *last_ns = time_ns;
            w.write_status(time_ns, &rec)?;
            report.messages_copied += 1;
        }
        LogRecord::Teleop { time_ns, cmd } => {
            *last_ns = time_ns;
            w.write_teleop(time_ns, &cmd)?;
            report.messages_copied += 1;
        }
        LogRecord::Episode { time_ns, ev } => {
            *last_ns = time_ns;
            w.write_episode(time_ns, &ev)?;
            report.messages_copied += 1;
        }
        // Copied by the caller, which knows the channel's schema.
        LogRecord::Json { .. } => {}
        LogRecord::Metadata { name, map } => {
            if name == INTERFACES_METADATA_NAME {
                // Index order: add_interface gives the same indexes back.
                let mut names: Vec<(usize, String)> = map
                    .into_iter()
                    .filter_map(|(k, v)| k.parse().ok().map(|i| (i, v)))
                    .collect();
                names.sort();
                for (_, n) in names {
                    w.add_interface(&n);
                }
            } else {
                w.write_metadata(&name, map)?;
            }
            report.records_copied += 1;
        }
        LogRecord::Attachment {
            name,
            media_type,
            data,
        } => {
            w.attach(&name, &media_type, *last_ns, &data)?;
            report.records_copied += 1;
        }
    }
    Ok(())
}
