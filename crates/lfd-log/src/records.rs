//! The typed records of the JSON channels, their channel names and their
//! JSON Schemas (the files under `schemas/`, embedded).

use lfd_rmp::{ErrorFrame, Pose2, StatusCycle};
use serde::{Deserialize, Serialize};

use crate::foxglove::Time;

/// Channel of frames received.
pub const CAN_RX_TOPIC: &str = "/can/rx";
/// Channel of frames this host sent.
pub const CAN_TX_TOPIC: &str = "/can/tx";
/// Channel of decoded status cycles.
pub const STATUS_TOPIC: &str = "/rmp/status";
/// Channel of teacher commands.
pub const TELEOP_TOPIC: &str = "/teleop/command";
/// Channel of episode start/stop events.
pub const EPISODE_TOPIC: &str = "/episode";
/// Channel of CAN error frames ([`CanErrorRecord`]).
pub const CAN_ERROR_TOPIC: &str = "/can/error";
/// Channel the recorder writes its counters to (free-form JSON); `info`
/// reads drop counters from it.
pub const RECORDER_STATS_TOPIC: &str = "/recorder/stats";

/// Message encoding of JSON channels.
pub const JSON_ENCODING: &str = "json";
/// Schema encoding of JSON channels.
pub const JSON_SCHEMA_ENCODING: &str = "jsonschema";

/// `/rmp/status` schema name and text.
pub const STATUS_SCHEMA_NAME: &str = "lfd.RmpStatus";
/// JSON Schema of [`StatusRecord`] (`schemas/rmp-status.schema.json`).
pub const STATUS_SCHEMA_JSON: &str = include_str!("../../../schemas/rmp-status.schema.json");
/// `/teleop/command` schema name.
pub const TELEOP_SCHEMA_NAME: &str = "lfd.TeleopCommand";
/// JSON Schema of [`TeleopCommand`] (`schemas/teleop-command.schema.json`).
pub const TELEOP_SCHEMA_JSON: &str = include_str!("../../../schemas/teleop-command.schema.json");
/// `/can/error` schema name.
pub const CAN_ERROR_SCHEMA_NAME: &str = "lfd.CanError";
/// JSON Schema of [`CanErrorRecord`] (`schemas/can-error.schema.json`).
pub const CAN_ERROR_SCHEMA_JSON: &str = include_str!("../../../schemas/can-error.schema.json");
/// `/episode` schema name.
pub const EPISODE_SCHEMA_NAME: &str = "lfd.Episode";
/// JSON Schema of [`EpisodeEvent`] (`schemas/episode.schema.json`).
pub const EPISODE_SCHEMA_JSON: &str = include_str!("../../../schemas/episode.schema.json");

/// Which way a frame went: the channel it is logged on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Received from the bus: `/can/rx`.
    Rx,
    /// Sent by this host: `/can/tx`.
    Tx,
}

impl Direction {
    /// The channel topic.
    pub fn topic(self) -> &'static str {
        match self {
            Self::Rx => CAN_RX_TOPIC,
            Self::Tx => CAN_TX_TOPIC,
        }
    }
}

/// One decoded status cycle and the odometry pose after it (`/rmp/status`).
///
/// Written with `start_time` and `end_time` beside the cycle: its
/// `start_time_ns` and `end_time_ns` as `{sec, nsec}` ([`Time`]), which a
/// JavaScript reader gets exactly (a u64 of ns above 2^53 it does not).
/// They are derived, so reading ignores them and accepts records without
/// them (logs written before they existed).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, from = "StatusRecordIn")]
pub struct StatusRecord {
    /// Interface index the frames came in on.
    pub iface: u8,
    /// The assembled cycle, SI values.
    pub cycle: StatusCycle,
    /// Odometry pose after integrating this cycle's 0x404.
    pub odom_pose: Pose2,
}

impl Serialize for StatusRecord {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Out<'a> {
            iface: u8,
            cycle: &'a StatusCycle,
            odom_pose: &'a Pose2,
            start_time: Time,
            end_time: Time,
        }
        Out {
            iface: self.iface,
            cycle: &self.cycle,
            odom_pose: &self.odom_pose,
            start_time: Time::from_ns(self.cycle.start_time_ns),
            end_time: Time::from_ns(self.cycle.end_time_ns),
        }
        .serialize(s)
    }
}

/// A `/rmp/status` record as read: the derived times are optional and not
/// kept.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StatusRecordIn {
    iface: u8,
    cycle: StatusCycle,
    odom_pose: Pose2,
    #[serde(default, rename = "start_time")]
    _start_time: Option<serde::de::IgnoredAny>,
    #[serde(default, rename = "end_time")]
    _end_time: Option<serde::de::IgnoredAny>,
}

impl From<StatusRecordIn> for StatusRecord {
    fn from(r: StatusRecordIn) -> Self {
        Self {
            iface: r.iface,
            cycle: r.cycle,
            odom_pose: r.odom_pose,
        }
    }
}

/// What the teacher commanded (`/teleop/command`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeleopCommand {
    /// Translational speed (m/s).
    pub velocity_mps: f64,
    /// Rotational speed (rad/s), counter-clockwise positive.
    pub turn_radps: f64,
    /// The 0x413 velocity field as sent.
    pub velocity_counts: i16,
    /// The 0x413 turn field as sent.
    pub turn_counts: i16,
    /// Origin: `bus:0x413` (derived from the bus), `keyboard`, `script:NAME`...
    pub source: String,
}

/// One CAN error frame (`/can/error`): the kernel's classes by name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanErrorRecord {
    /// Interface index in the log.
    pub iface: u8,
    /// The identifier's class bits.
    pub class_bits: u32,
    /// Class names ([`ErrorFrame::classes`]).
    pub classes: Vec<String>,
    /// Controller details ([`ErrorFrame::controller_details`]).
    pub controller: Vec<String>,
    /// The data bytes.
    pub data: [u8; 8],
}

impl CanErrorRecord {
    /// The record of `frame` on log interface `iface`.
    pub fn new(iface: u8, frame: &ErrorFrame) -> Self {
        Self {
            iface,
            class_bits: frame.class_bits,
            classes: frame.classes().map(str::to_owned).collect(),
            controller: frame.controller_details().map(str::to_owned).collect(),
            data: frame.data,
        }
    }

    /// The names `lfd log info` counts: each class, and each controller
    /// detail as `controller_<detail>`.
    pub fn count_keys(&self) -> impl Iterator<Item = String> + '_ {
        self.classes
            .iter()
            .cloned()
            .chain(self.controller.iter().map(|d| format!("controller_{d}")))
    }
}

/// Start or stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEventKind {
    /// The episode begins.
    Start,
    /// The episode ends.
    Stop,
}

/// Who drove during the episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeKind {
    /// A teacher drove (teleoperation or a programmed teacher).
    Demonstration,
    /// A learned policy drove.
    Execution,
}

/// A goal pose in the odometry frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// x (m).
    pub x_m: f64,
    /// y (m).
    pub y_m: f64,
    /// Heading (rad).
    pub theta_rad: f64,
}

/// An episode boundary (`/episode`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeEvent {
    /// Start or stop.
    pub event: EpisodeEventKind,
    /// Episode number within the log.
    pub episode_id: u32,
    /// Demonstration or execution.
    pub kind: EpisodeKind,
    /// Task name.
    pub task: String,
    /// Goal, if the task has one.
    pub goal: Option<Goal>,
    /// Teacher id (demonstrations).
    pub teacher: Option<String>,
    /// Primitive label.
    pub primitive: Option<String>,
    /// Why it stopped (stop events).
    pub reason: Option<String>,
}
