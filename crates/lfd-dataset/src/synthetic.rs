//! Synthetic logs for benchmarks and tests, written the way the recorder
//! writes real ones.
//!
//! [`LogRecorder`] wraps `lfd-log`'s writer and does what `lfd-record` does
//! with what it sees: every received frame goes to `/can/rx`, status frames
//! are assembled into cycles and each closed cycle (with the odometry pose
//! after it) goes to `/rmp/status`, teacher commands to `/teleop/command`,
//! episode events to `/episode`, runtime steps to `/policy/step`. The fixture
//! generator drives it from the simulated RMP (`lfd-rmp-sim`); the benchmark
//! drives it from [`KinematicRobot`], a plain unicycle that emits the status
//! frames of an RMP 200 in the order seen on a real bus. It is not a
//! simulator: no dynamics, no noise, no command handling.

use std::path::{Path, PathBuf};

use lfd_log::{
    Direction, EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, LogMetadata, LogWriter,
    StatusRecord, TeleopCommand, WriterOptions,
};
use lfd_rmp::{CanFrame, CycleAssembler, RmpMessage, RobotProfile, decode, id, put_integrator_i32};

use lfd_rmp::GuardedOdometry;

use crate::Error;

/// JSON Schema the recorder embeds for `/policy/step`: the fields the
/// converter reads, a subset of the runtime's record
/// (`lfd_log::execution::POLICY_STEP_SCHEMA_JSON`), so that the committed
/// fixture logs do not change whenever the runtime's schema gains a field.
/// `predicting_critique_scale` is the older name of `critique_scale`, still
/// read (the fixture execution log uses it).
pub const POLICY_STEP_SCHEMA_JSON: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "lfd.PolicyStep",
  "type": "object",
  "properties": {
    "step": { "type": "integer" },
    "z": { "type": ["array", "null"], "items": { "type": "number" } },
    "a": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 },
    "support_distance": { "type": ["number", "null"] },
    "predicting_point_id": { "type": ["integer", "null"] },
    "predicting_sq_distance": { "type": ["number", "null"] },
    "critique_scale": { "type": ["number", "null"] },
    "predicting_critique_scale": { "type": "number" },
    "sub_policy": { "type": ["string", "null"] },
    "sub_policy_index": { "type": ["integer", "null"] },
    "selection_probability": { "type": ["number", "null"] },
    "selection_draw": { "type": ["number", "null"] },
    "support_class": { "type": ["string", "null"] }
  },
  "required": ["a"]
}
"#;

/// Schema name of `/policy/step`.
pub use lfd_log::execution::POLICY_STEP_SCHEMA_NAME;

fn log_err(path: &Path, source: lfd_log::LogError) -> Error {
    Error::Log {
        path: path.to_path_buf(),
        source,
    }
}

/// Records a log as `lfd-record` would. See the module documentation.
#[derive(Debug)]
pub struct LogRecorder {
    writer: LogWriter,
    path: PathBuf,
    profile: RobotProfile,
    iface: u8,
    asm: CycleAssembler,
    odo: GuardedOdometry,
    frames: u64,
    cycles: u64,
}

impl LogRecorder {
    /// Starts a log at `path` with this metadata (fixed software version and
    /// git hash make the bytes reproducible).
    pub fn create(path: &Path, meta: &LogMetadata) -> Result<Self, Error> {
        let mut writer = LogWriter::create(path, meta, WriterOptions::default())
            .map_err(|e| log_err(path, e))?;
        let iface = writer.add_interface("can0");
        Ok(Self {
            writer,
            path: path.to_path_buf(),
            profile: meta.profile.clone(),
            iface,
            asm: CycleAssembler::new(),
            odo: GuardedOdometry::new(),
            frames: 0,
            cycles: 0,
        })
    }

    /// Metadata for a reproducible log: the given profile, and `software`
    /// as both version and git hash.
    pub fn metadata(profile: RobotProfile, software: &str) -> LogMetadata {
        let mut meta = LogMetadata::for_this_build(profile);
        meta.software_version = software.to_string();
        meta.git_hash = software.to_string();
        meta
    }

    /// A frame received from the bus at `time_ns`.
    pub fn frame_rx(&mut self, time_ns: u64, frame: &CanFrame) -> Result<(), Error> {
        self.writer
            .write_can(Direction::Rx, self.iface, time_ns, frame)
            .map_err(|e| log_err(&self.path, e))?;
        self.frames += 1;
        self.odo.observe_frame(frame, &self.profile);
        // The teacher's 0x413 commands are on the bus: log them as
        // `/teleop/command`, as the recorder does.
        if frame.id == id::COMMAND
            && let Ok(RmpMessage::Command(c)) = decode(frame, &self.profile)
        {
            let motion = c.motion(&self.profile);
            let cmd = TeleopCommand {
                velocity_mps: motion.velocity_mps,
                turn_radps: motion.turn_radps,
                velocity_counts: c.velocity_counts,
                turn_counts: c.turn_counts,
                source: "bus:0x413:can0".into(),
            };
            self.writer
                .write_teleop(time_ns, &cmd)
                .map_err(|e| log_err(&self.path, e))?;
        }
        if let Some(cycle) = self.asm.push_frame(time_ns, frame, &self.profile).cycle() {
            self.odo.update(&cycle, &self.profile);
            let rec = StatusRecord {
                iface: self.iface,
                cycle,
                odom_pose: self.odo.pose(),
            };
            self.writer
                .write_status(cycle.end_time_ns, &rec)
                .map_err(|e| log_err(&self.path, e))?;
            self.cycles += 1;
        }
        self.writer
            .tick(time_ns)
            .map_err(|e| log_err(&self.path, e))
    }

    /// A frame this host sent at `time_ns` (`/can/tx`).
    pub fn frame_tx(&mut self, time_ns: u64, frame: &CanFrame) -> Result<(), Error> {
        self.writer
            .write_can(Direction::Tx, self.iface, time_ns, frame)
            .map_err(|e| log_err(&self.path, e))
    }

    /// A teacher command.
    pub fn teleop(&mut self, time_ns: u64, cmd: &TeleopCommand) -> Result<(), Error> {
        self.writer
            .write_teleop(time_ns, cmd)
            .map_err(|e| log_err(&self.path, e))
    }

    /// An episode event.
    pub fn episode(&mut self, time_ns: u64, ev: &EpisodeEvent) -> Result<(), Error> {
        self.writer
            .write_episode(time_ns, ev)
            .map_err(|e| log_err(&self.path, e))
    }

    /// A metadata record (the runtime's `lfd.run`, for example).
    pub fn write_metadata(
        &mut self,
        name: &str,
        map: std::collections::BTreeMap<String, String>,
    ) -> Result<(), Error> {
        self.writer
            .write_metadata(name, map)
            .map_err(|e| log_err(&self.path, e))
    }

    /// A runtime step record on `/policy/step`.
    pub fn policy_step(&mut self, time_ns: u64, value: &serde_json::Value) -> Result<(), Error> {
        self.writer
            .write_json(
                crate::POLICY_STEP_TOPIC,
                POLICY_STEP_SCHEMA_NAME,
                POLICY_STEP_SCHEMA_JSON,
                time_ns,
                value,
            )
            .map_err(|e| log_err(&self.path, e))
    }

    /// Frames and status cycles recorded so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.frames, self.cycles)
    }

    /// Ends the log and renames it into place.
    pub fn finish(self) -> Result<PathBuf, Error> {
        let path = self.path.clone();
        self.writer.finish().map_err(|e| log_err(&path, e))
    }
}

fn slots(s: [i16; 4]) -> [u8; 8] {
    let mut d = [0u8; 8];
    for (i, v) in s.iter().enumerate() {
        d[2 * i..2 * i + 2].copy_from_slice(&v.to_be_bytes());
    }
    d
}

fn sat_i16(v: f64) -> i16 {
    v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// A unicycle emitting RMP 200 status frames (see the module documentation).
#[derive(Debug, Clone)]
pub struct KinematicRobot {
    profile: RobotProfile,
    fore_aft_m: f64,
    yaw_rad: f64,
    left_m: f64,
    right_m: f64,
    servo: u16,
}

/// Frames of one status cycle in real-bus order (12 frames).
pub type CycleFrames = [CanFrame; 12];

impl KinematicRobot {
    /// At rest at the origin.
    pub fn new(profile: RobotProfile) -> Self {
        Self {
            profile,
            fore_aft_m: 0.0,
            yaw_rad: 0.0,
            left_m: 0.0,
            right_m: 0.0,
            servo: 0,
        }
    }

    /// Moves for `dt_s` at `v_mps`, `omega_radps` and returns the cycle's
    /// frames: 0x400, 0x401, 0x688, 0x680, 0x402, 0x403, 0x404, 0x414,
    /// 0x405, 0x406, 0x688, 0x407.
    pub fn step(&mut self, v_mps: f64, omega_radps: f64, dt_s: f64) -> CycleFrames {
        let p = &self.profile;
        let half = 0.5 * p.track_width_m * omega_radps;
        self.fore_aft_m += v_mps * dt_s;
        self.yaw_rad += omega_radps * dt_s;
        self.left_m += (v_mps - half) * dt_s;
        self.right_m += (v_mps + half) * dt_s;
        self.servo = self.servo.wrapping_add(1);
        let counts = |m: f64| (m * p.displacement_counts_per_m).round() as i64 as i32;
        let yaw_counts = (p.yaw_sign * self.yaw_rad / std::f64::consts::TAU * p.yaw_counts_per_rev)
            .round() as i64 as i32;
        let mut wheel_disp = [0u8; 8];
        put_integrator_i32(&mut wheel_disp[0..4], counts(self.left_m));
        put_integrator_i32(&mut wheel_disp[4..8], counts(self.right_m));
        let mut disp = [0u8; 8];
        put_integrator_i32(&mut disp[0..4], counts(self.fore_aft_m));
        put_integrator_i32(&mut disp[4..8], yaw_counts);
        let deg = 180.0 / std::f64::consts::PI;
        let speeds = slots([
            sat_i16((v_mps - half) * p.wheel_speed_counts_per_mps),
            sat_i16((v_mps + half) * p.wheel_speed_counts_per_mps),
            sat_i16(p.yaw_sign * omega_radps * deg * p.rate_counts_per_degps),
            self.servo as i16,
        ]);
        let echo = slots([
            sat_i16(v_mps * p.velocity_command_counts_per_mps),
            sat_i16(omega_radps * p.turn_command_counts_per_radps),
            0,
            0,
        ]);
        [
            CanFrame::with_data(id::CYCLE_START, [0; 8]),
            CanFrame::with_data(id::ATTITUDE, [0; 8]),
            CanFrame::with_data(id::UI_HEARTBEAT, [0; 8]),
            CanFrame::with_data(id::CU_STATUS, [0, 0, 0, 0x80, 0, 0, 0, 0]),
            CanFrame::with_data(id::WHEEL_SPEEDS, speeds),
            CanFrame::with_data(id::WHEEL_DISPLACEMENT, wheel_disp),
            CanFrame::with_data(id::DISPLACEMENT, disp),
            CanFrame::with_data(id::UNKNOWN_414, [0; 8]),
            CanFrame::with_data(id::MOTOR_TORQUE, [0; 8]),
            CanFrame::with_data(id::BATTERY_AND_MODE, [0, 1, 0, 0, 0x02, 0x7A, 0x01, 0x38]),
            CanFrame::with_data(id::UI_HEARTBEAT, [0; 8]),
            CanFrame::with_data(id::COMMAND_ECHO, echo),
        ]
    }
}

/// What [`write_synthetic_log`] makes.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticSpec {
    /// Length of the log (s).
    pub duration_s: f64,
    /// Length of each episode (s). Episode `k` starts at `k * (episode_s +
    /// 1) + 0.1` s, if it can stop before the log ends.
    pub episode_s: f64,
    /// Teleop command rate (Hz).
    pub teleop_hz: f64,
    /// Log time of the first frame (ns).
    pub start_ns: u64,
    /// Robot profile recorded in the metadata and used for the frames.
    pub profile: RobotProfile,
    /// Task named in the episode events.
    pub task: String,
    /// Executions (a runtime at 30 Hz writing `/policy/step`) instead of
    /// demonstrations.
    pub execution: bool,
    /// No frames at all in this interval (s from the start): a bus outage.
    pub outage_s: Option<(f64, f64)>,
    /// Executions: the `policy` of the log's `lfd.run` record (a policy
    /// summary as JSON, `{kind, sub_policies: [{name, ...}]}`), or `None`
    /// for a log without `lfd.run` (as logs before policy kinds were).
    /// Its sub-policy names are the ones the steps name (alternating with
    /// the turn direction); a `dwl` kind also records a draw per step.
    pub policy_json: Option<String>,
    /// Executions with `policy_json`: the `lfd.run` `selection_seed`.
    pub selection_seed: u64,
    /// The `sim.trajectory` metadata value (a trajectory-following log's
    /// reference path, `x,y;x,y;...`), verbatim; `None` for none.
    pub trajectory: Option<String>,
    /// The `track` metadata value (a racetrack log's track file text, as
    /// the runtime logs it, [`crate::TRACK_METADATA_KEY`]), verbatim;
    /// `None` for none.
    pub track: Option<String>,
    /// A range-finder frame (`lfd_rmp::sensor`) after every status cycle
    /// `c`: [`synthetic_ranges`]`(c)`.
    pub ranges: bool,
}

/// The range reading a synthetic log with `ranges` sends after status
/// cycle `c`: left `0.4 + 0.001 (c mod 100)` m, centre 2 m, right 0.6 m,
/// the centre seeing the right border on odd cycles, the left on even.
pub fn synthetic_ranges(c: u64) -> lfd_rmp::sensor::RangeReading {
    lfd_rmp::sensor::RangeReading {
        ranges_m: [0.4 + 0.001 * (c % 100) as f64, 2.0, 0.6],
        centre_sees_right_border: Some(c % 2 == 1),
    }
}

impl Default for SyntheticSpec {
    fn default() -> Self {
        Self {
            duration_s: 60.0,
            episode_s: 20.0,
            teleop_hz: 20.0,
            start_ns: 1_700_000_000_000_000_000,
            profile: RobotProfile::rmp200(),
            task: "positioning".into(),
            execution: false,
            outage_s: None,
            policy_json: None,
            selection_seed: 0,
            trajectory: None,
            track: None,
            ranges: false,
        }
    }
}

/// The goal of synthetic episode `episode_id`.
pub fn synthetic_goal(episode_id: u32) -> Goal {
    Goal {
        x_m: 2.0 + f64::from(episode_id % 5),
        y_m: 1.0,
        theta_rad: 0.5,
    }
}

/// The command of the synthetic teacher (or runtime) at `t_s` from the
/// start: smooth curves within the rmp200 limits.
pub fn synthetic_command(t_s: f64) -> [f64; 2] {
    [0.5 + 0.3 * (0.2 * t_s).sin(), 0.4 * (0.13 * t_s).sin()]
}

/// The `lfd.run` record of a synthetic execution: the keys the runtime
/// writes (fixed values) plus `policy` and `selection_seed`.
fn run_metadata(
    spec: &SyntheticSpec,
    policy_json: &str,
) -> std::collections::BTreeMap<String, String> {
    let mut m = std::collections::BTreeMap::new();
    for (k, v) in [
        ("runtime", "lfd-sim"),
        ("iface", "can0"),
        ("task_version", "1"),
        ("control_config", "{}"),
        ("limits", "{}"),
        ("bundle_name", "synthetic.lfdb"),
    ] {
        m.insert(k.to_string(), v.to_string());
    }
    m.insert("start_time_ns".into(), spec.start_ns.to_string());
    m.insert("task".into(), spec.task.clone());
    m.insert("policy".into(), policy_json.to_string());
    m.insert("selection_seed".into(), spec.selection_seed.to_string());
    m
}

/// The sub-policy names and kind a synthetic execution's steps use.
fn step_policy(spec: &SyntheticSpec) -> (Vec<String>, bool) {
    let parsed: Option<serde_json::Value> = spec
        .policy_json
        .as_deref()
        .and_then(|t| serde_json::from_str(t).ok());
    let names: Vec<String> = parsed
        .as_ref()
        .and_then(|p| p.get("sub_policies"))
        .and_then(serde_json::Value::as_array)
        .map(|subs| {
            subs.iter()
                .filter_map(|s| s.get("name").and_then(serde_json::Value::as_str))
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default();
    let dwl = parsed
        .as_ref()
        .and_then(|p| p.get("kind"))
        .and_then(serde_json::Value::as_str)
        == Some("dwl");
    if names.is_empty() {
        (vec!["left".into(), "right".into()], dwl)
    } else {
        (names, dwl)
    }
}

/// Writes a log along `spec`; returns (frames, cycles) recorded.
pub fn write_synthetic_log(path: &Path, spec: &SyntheticSpec) -> Result<(u64, u64), Error> {
    let profile = spec.profile.clone();
    let mut meta = LogRecorder::metadata(profile.clone(), "synthetic");
    if let Some(t) = &spec.trajectory {
        meta.extra.insert("sim.trajectory".to_owned(), t.clone());
    }
    if let Some(t) = &spec.track {
        meta.extra
            .insert(crate::TRACK_METADATA_KEY.to_owned(), t.clone());
    }
    let mut rec = LogRecorder::create(path, &meta)?;
    if spec.execution
        && let Some(policy) = &spec.policy_json
    {
        rec.write_metadata(
            lfd_log::execution::RUN_METADATA_NAME,
            run_metadata(spec, policy),
        )?;
    }
    let (sub_names, dwl) = step_policy(spec);
    let mut robot = KinematicRobot::new(profile.clone());
    let cycles = (spec.duration_s * 100.0).round() as u64;
    let teleop_every = ((100.0 / spec.teleop_hz).round() as u64).max(1);
    let episode_cycles = ((spec.episode_s + 1.0) * 100.0).round() as u64;
    let active_cycles = (spec.episode_s * 100.0).round() as u64;
    let kind = if spec.execution {
        EpisodeKind::Execution
    } else {
        EpisodeKind::Demonstration
    };
    let mut episode_id = 0u32;
    let mut runtime_step = 0u64;
    for c in 0..cycles {
        let t0 = spec.start_ns + c * 10_000_000;
        let ts = c as f64 * 0.01;
        let [v, w] = synthetic_command(ts);
        // Each episode starts 100 ms into its slot, so a status cycle is
        // always known at its first step.
        let in_ep = (c % episode_cycles).wrapping_sub(10);
        if in_ep == 0 && c + active_cycles < cycles {
            let ev = EpisodeEvent {
                event: EpisodeEventKind::Start,
                episode_id,
                kind,
                task: spec.task.clone(),
                goal: Some(synthetic_goal(episode_id)),
                teacher: (!spec.execution).then(|| "synthetic".to_string()),
                primitive: None,
                reason: None,
            };
            rec.episode(t0, &ev)?;
        }
        if in_ep == active_cycles {
            let ev = EpisodeEvent {
                event: EpisodeEventKind::Stop,
                episode_id,
                kind,
                task: spec.task.clone(),
                goal: None,
                teacher: None,
                primitive: None,
                reason: Some("done".into()),
            };
            rec.episode(t0, &ev)?;
            episode_id += 1;
        }
        if spec.execution {
            // A 30 Hz runtime: one step whenever its period has come round.
            let due = (ts * 30.0).floor() as u64;
            if due >= runtime_step {
                runtime_step = due + 1;
                // The fields of the runtime's record (lfd_control's
                // StepRecord) that a drive step fills; the state is left
                // out (the converter rebuilds it from the frames).
                let support = 0.01 * (due % 50) as f64;
                let k = usize::from(w < 0.0) % sub_names.len();
                let n = sub_names.len() as f64;
                let value = serde_json::json!({
                    "step": due,
                    "trigger": "tick",
                    "mode": "drive",
                    "reason": null,
                    "detail": null,
                    "t_episode_s": 0.0,
                    "last_compute_ns": 0,
                    "state": null,
                    "z": [0.0, 0.0, 0.0],
                    "a": [v, w],
                    "a_policy": [v, w],
                    "limited": false,
                    "support_distance": support,
                    "nearest_point_id": (due * 7) % 900,
                    "predicting_point_id": (due * 7) % 900,
                    "predicting_sq_distance": support * support,
                    "critique_scale": 1.0,
                    "sub_policy": sub_names[k],
                    "sub_policy_index": k,
                    "selection_probability": if dwl { 1.0 / n } else { 1.0 },
                    "selection_draw": if dwl {
                        serde_json::json!(((due * 37) % 100) as f64 / 100.0)
                    } else {
                        serde_json::Value::Null
                    },
                    "support_class": if support < 0.2 { "black" } else if support < 0.4 { "dark_blue" } else { "light_blue" },
                });
                rec.policy_step(t0 + 1_000, &value)?;
            }
        } else if c % teleop_every == 0 {
            let cmd = TeleopCommand {
                velocity_mps: v,
                turn_radps: w,
                velocity_counts: sat_i16(v * profile.velocity_command_counts_per_mps),
                turn_counts: sat_i16(w * profile.turn_command_counts_per_radps),
                source: "script:synthetic".into(),
            };
            rec.teleop(t0 + 1_000, &cmd)?;
        }
        let frames = robot.step(v, w, 0.01);
        if spec.outage_s.is_some_and(|(a, b)| ts >= a && ts < b) {
            continue;
        }
        for (i, f) in frames.iter().enumerate() {
            rec.frame_rx(t0 + 2_000 + i as u64 * 50_000, f)?;
        }
        if spec.ranges
            && let Some(f) = lfd_rmp::sensor::range_frame(synthetic_ranges(c))
        {
            rec.frame_rx(t0 + 2_000 + frames.len() as u64 * 50_000, &f)?;
        }
    }
    let counts = rec.counts();
    rec.finish()?;
    Ok(counts)
}
