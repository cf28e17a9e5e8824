//! The simulated Segway RMP: a differential-drive plant that obeys 0x413
//! commands and reports its state as 100 Hz status cycles.
//!
//! Physics in one paragraph. The controller tracks a body speed `v` and turn
//! rate `w` toward the commanded target, rate-limited by the profile's
//! accelerations, clamped by its speed limits. The wheels (encoders) turn
//! exactly as `v`, `w` and the track width say; the integrators and wheel
//! speeds report the encoders. The ground under each wheel moves the encoder
//! travel times `1 + slip` (seeded noise), and the true pose integrates the
//! ground motion along exact arcs. So with the noise off the odometry a host
//! computes from 0x404 equals the true pose up to count quantization; with it
//! on the two drift apart the way a real robot's do. The drift is mostly
//! rotational, as the thesis found on this platform ("highly sensitive to
//! rotational dead reckoning error accumulation", 5.3.2.1): per plant, a
//! wheel-diameter mismatch (heading drift per metre driven) and a turn
//! scale error (per radian turned) are drawn from the seed, and the true
//! rotation also takes a random walk ([`NoiseConfig`]).

use lfd_rmp::{
    CanFrame, ConfigCommand, GainSchedule, IntegratorMask, MotionCounts, OperationalMode, Pose2,
    RmpMessage, RobotProfile, StatusWord1, TURN_COMMAND_LIMIT_COUNTS,
    VELOCITY_COMMAND_LIMIT_COUNTS, decode, id, put_integrator_i32,
};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::noise::{Gaussian, NoiseConfig};

/// One status cycle: 10 ms, the servo frame period.
pub const CYCLE_NS: u64 = 10_000_000;

/// The most frames one status cycle holds (with the optional 0x688).
pub const MAX_STATUS_FRAMES: usize = 10;

/// What slot 0 of 0x400 carries: the simulator's build id (the field's
/// meaning on real robots is disputed). ASCII "SI", so a log shows at a
/// glance that it came from the simulator.
pub const SIM_BUILD_ID: u16 = 0x5349;

/// Full scale of the velocity, acceleration and turn-rate scale settings.
pub const SCALE_FULL: u8 = 16;

/// Motor torque per wheel acceleration (N m per m/s^2): a 60 kg robot on
/// 0.24 m wheels through a 24:1 gearbox, about 0.3; rounded up for the
/// casters' drag.
pub const TORQUE_NM_PER_MPS2: f64 = 0.35;

/// Motor torque that rolling resistance takes while a wheel turns (N m).
pub const ROLLING_TORQUE_NM: f64 = 0.05;

/// Powerbase battery drain (V per hour of simulated time).
pub const BATTERY_DRAIN_V_PER_H: f64 = 2.0;

/// Powerbase battery sag under load (V per N m of summed motor torque).
pub const BATTERY_SAG_V_PER_NM: f64 = 0.5;

/// What the plant does once shut down (0x412, or configuration 16 = 3).
///
/// Either way the robot brakes to a stop at the profile's acceleration,
/// ignores all later motion commands (they are counted, not applied) and
/// stays down for the rest of the run, as a real RMP does until someone
/// presses its power button.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AfterShutdown {
    /// Keep sending status cycles that report operational mode power-down
    /// (3), motors disabled and a zero command echo (the default: a host can
    /// see and log that the shutdown took).
    #[default]
    ReportPowerDown,
    /// Stop sending status at once, like a robot whose power was cut: the
    /// host sees its inputs go stale.
    GoSilent,
}

/// The robot's four integrators in counts, unwrapped. The wire carries them
/// as wrapping `i32` ([`Integrators::wire`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Integrators {
    /// Left wheel displacement (counts).
    pub left_wheel_counts: f64,
    /// Right wheel displacement (counts).
    pub right_wheel_counts: f64,
    /// Fore/aft displacement (counts): the mean of the wheels.
    pub fore_aft_counts: f64,
    /// Integrated yaw (counts, in the wire's sign convention).
    pub yaw_counts: f64,
}

/// The integrators as sent: rounded and wrapped to `i32`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct WireIntegrators {
    /// 0x403 bytes 0-3.
    pub left_wheel: i32,
    /// 0x403 bytes 4-7.
    pub right_wheel: i32,
    /// 0x404 bytes 0-3.
    pub fore_aft: i32,
    /// 0x404 bytes 4-7.
    pub yaw: i32,
}

fn wrap_i32(counts: f64) -> i32 {
    // `as i64` saturates (NaN -> 0); the truncation to i32 is the wrap.
    counts.round() as i64 as i32
}

impl Integrators {
    /// The values as the robot sends them (wrapping two's complement).
    pub fn wire(&self) -> WireIntegrators {
        WireIntegrators {
            left_wheel: wrap_i32(self.left_wheel_counts),
            right_wheel: wrap_i32(self.right_wheel_counts),
            fore_aft: wrap_i32(self.fore_aft_counts),
            yaw: wrap_i32(self.yaw_counts),
        }
    }
}

/// Everything needed to build a plant. Start with [`PlantConfig::new`] and
/// adjust fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantConfig {
    /// Model constants, command scales and limits.
    pub profile: RobotProfile,
    /// Seed of all noise.
    pub seed: u64,
    /// Noise deviations ([`NoiseConfig::OFF`] for none).
    pub noise: NoiseConfig,
    /// True pose at time 0 (world frame).
    pub start_pose: Pose2,
    /// Servo frame counter at time 0.
    pub servo_frames_start: u16,
    /// Integrator values at time 0 (a real robot starts wherever its last
    /// reset left them; tests start near the wrap).
    pub integrators_start: Integrators,
    /// Powerbase battery at time 0 (V).
    pub powerbase_battery_v: f64,
    /// UI battery (V), constant.
    pub ui_battery_v: f64,
    /// Also emit a 0x688 UI heartbeat in each cycle (the UI board sends it
    /// on a real bus; its content is not simulated: all zero).
    pub ui_heartbeat: bool,
    /// Behaviour after a shutdown.
    pub after_shutdown: AfterShutdown,
}

impl PlantConfig {
    /// Defaults: noise level 1, start at the origin, counters at zero,
    /// batteries 76 V and 9.3 V, no heartbeat, report power-down.
    pub fn new(profile: RobotProfile, seed: u64) -> Self {
        Self {
            profile,
            seed,
            noise: NoiseConfig::default(),
            start_pose: Pose2::default(),
            servo_frames_start: 0,
            integrators_start: Integrators::default(),
            powerbase_battery_v: 76.0,
            ui_battery_v: 9.3,
            ui_heartbeat: false,
            after_shutdown: AfterShutdown::default(),
        }
    }

    /// The same with other noise.
    pub fn with_noise(mut self, noise: NoiseConfig) -> Self {
        self.noise = noise;
        self
    }

    /// The same with another start pose.
    pub fn with_start_pose(mut self, pose: Pose2) -> Self {
        self.start_pose = pose;
        self
    }

    fn validate(&self) -> Result<(), Error> {
        let invalid = |field: &'static str, value: f64, reason: &'static str| {
            Err(Error::InvalidConfig {
                field,
                value,
                reason,
            })
        };
        let p = &self.profile;
        for (field, value) in [
            ("profile.track_width_m", p.track_width_m),
            ("profile.max_speed_mps", p.max_speed_mps),
            ("profile.max_turn_rate_radps", p.max_turn_rate_radps),
            ("profile.max_accel_mps2", p.max_accel_mps2),
            ("profile.max_turn_accel_radps2", p.max_turn_accel_radps2),
            ("profile.command_timeout_s", p.command_timeout_s),
            (
                "profile.velocity_command_counts_per_mps",
                p.velocity_command_counts_per_mps,
            ),
            (
                "profile.turn_command_counts_per_radps",
                p.turn_command_counts_per_radps,
            ),
            (
                "profile.displacement_counts_per_m",
                p.displacement_counts_per_m,
            ),
            ("profile.yaw_counts_per_rev", p.yaw_counts_per_rev),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return invalid(field, value, "must be a positive finite number");
            }
        }
        if p.yaw_sign != 1.0 && p.yaw_sign != -1.0 {
            return invalid("profile.yaw_sign", p.yaw_sign, "must be 1 or -1");
        }
        if let Some((field, value)) = self.noise.invalid_field() {
            return invalid(field, value, "must be a finite number >= 0");
        }
        let s = self.start_pose;
        for (field, value) in [
            ("start_pose.x_m", s.x_m),
            ("start_pose.y_m", s.y_m),
            ("start_pose.theta_rad", s.theta_rad),
            (
                "integrators_start.left_wheel_counts",
                self.integrators_start.left_wheel_counts,
            ),
            (
                "integrators_start.right_wheel_counts",
                self.integrators_start.right_wheel_counts,
            ),
            (
                "integrators_start.fore_aft_counts",
                self.integrators_start.fore_aft_counts,
            ),
            (
                "integrators_start.yaw_counts",
                self.integrators_start.yaw_counts,
            ),
        ] {
            if !value.is_finite() {
                return invalid(field, value, "must be finite");
            }
        }
        for (field, value) in [
            ("powerbase_battery_v", self.powerbase_battery_v),
            ("ui_battery_v", self.ui_battery_v),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return invalid(field, value, "must be a finite number >= 0");
            }
        }
        Ok(())
    }
}

/// Counters of what the plant was sent. Partial success is data: the truth
/// file and tests read these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CommandStats {
    /// 0x413 and 0x412 frames handed to the plant.
    pub received: u64,
    /// 0x413 frames whose motion part was taken.
    pub applied: u64,
    /// 0x413 frames ignored because the robot was shut down.
    pub ignored_shut_down: u64,
    /// 0x413 frames too short to decode.
    pub short_frames: u64,
    /// Configuration commands carried out.
    pub config_applied: u64,
    /// Configuration commands refused (unknown id, parameter out of range,
    /// balance locked out).
    pub config_rejected: u64,
    /// 0x412 frames.
    pub shutdowns: u64,
    /// Frames of any other identifier (not commands to the robot).
    pub other_frames: u64,
}

/// Why a configuration command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConfigRejection {
    /// An id the robot does not know, or a parameter out of its range.
    UnknownOrOutOfRange,
    /// Balance mode requested while balance lockout is on.
    BalanceLockedOut,
}

/// What became of the configuration part of a 0x413.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConfigOutcome {
    /// The frame carried no configuration (id 0).
    None,
    /// Carried out.
    Applied(ConfigCommand),
    /// Refused.
    Rejected(ConfigCommand, ConfigRejection),
}

/// Why a frame changed nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IgnoreReason {
    /// The robot is shut down.
    ShutDown,
    /// A 0x413 with fewer than 8 data bytes.
    ShortFrame {
        /// Data bytes carried.
        len: u8,
    },
    /// Not a command to the robot (status frames, heartbeats, unknown ids).
    NotACommand {
        /// The identifier.
        id: u16,
    },
}

/// What one frame handed to [`RmpPlant::handle_frame`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandOutcome {
    /// A 0x413 whose motion part is now the active command.
    Motion {
        /// What became of its configuration part.
        config: ConfigOutcome,
    },
    /// A 0x412: the robot is shutting down.
    Shutdown,
    /// Nothing changed.
    Ignored(IgnoreReason),
}

/// The plant's observable state. Read it with [`RmpPlant::state`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantState {
    /// Simulated time since the plant was built (ns).
    pub time_ns: u64,
    /// True pose in the world (heading continuous, not wrapped).
    pub pose: Pose2,
    /// Body speed the wheels drive (m/s): the rate-limited controller state.
    pub velocity_mps: f64,
    /// Body turn rate the wheels drive (rad/s).
    pub turn_rate_radps: f64,
    /// Acceleration over the last substep (m/s^2).
    pub accel_mps2: f64,
    /// Turn acceleration over the last substep (rad/s^2).
    pub turn_accel_radps2: f64,
    /// Left wheel (encoder) speed (m/s).
    pub left_wheel_mps: f64,
    /// Right wheel (encoder) speed (m/s).
    pub right_wheel_mps: f64,
    /// True (ground) yaw rate over the last substep (rad/s): the gyro's truth.
    pub ground_yaw_rate_radps: f64,
    /// Left motor torque, noise-free model (N m).
    pub left_torque_nm: f64,
    /// Right motor torque, noise-free model (N m).
    pub right_torque_nm: f64,
    /// The robot's integrators.
    pub integrators: Integrators,
    /// Commanded operational mode (tractor at start).
    pub mode: OperationalMode,
    /// Gain schedule (light at start).
    pub gain_schedule: GainSchedule,
    /// Max velocity scale, 0-16 (16 = 1.0).
    pub velocity_scale: u8,
    /// Max acceleration scale, 0-16.
    pub accel_scale: u8,
    /// Max turn-rate scale, 0-16.
    pub turn_scale: u8,
    /// Current-limit scale, 0-256 (stored and reported; no effect on the
    /// dynamics, whose limits are the profile's).
    pub current_limit_scale: u16,
    /// Balance lockout (refuses balance mode; does not leave it).
    pub balance_lockout: bool,
    /// Fault bits forced into status word 1 (by tests, `--fault-at-s`).
    pub fault_bits: u16,
    /// Whether the robot has been shut down (latched).
    pub shut_down: bool,
    /// The last accepted motion command, clamped to the protocol limits
    /// (configuration fields zero).
    pub active_command: MotionCounts,
    /// Plant time of the last accepted 0x413 (ns), if any.
    pub last_command_ns: Option<u64>,
    /// Status cycles emitted so far (the 0x400 counter).
    pub cycles_emitted: u64,
    /// What the plant was sent.
    pub commands: CommandStats,
}

/// The frames of one status cycle, in bus order. No heap: a fixed array and
/// a length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusFrames {
    frames: [CanFrame; MAX_STATUS_FRAMES],
    len: usize,
}

impl StatusFrames {
    const EMPTY: Self = Self {
        frames: [CanFrame::with_data(0, [0; 8]); MAX_STATUS_FRAMES],
        len: 0,
    };

    fn push(&mut self, frame: CanFrame) {
        if let Some(slot) = self.frames.get_mut(self.len) {
            *slot = frame;
            self.len += 1;
        }
    }

    /// The frames, in the order they go on the bus.
    pub fn as_slice(&self) -> &[CanFrame] {
        &self.frames[..self.len]
    }

    /// Number of frames (0 for a silent, shut-down robot).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the cycle has no frames.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The frame with this identifier, if present.
    pub fn get(&self, frame_id: u16) -> Option<&CanFrame> {
        self.as_slice().iter().find(|f| f.id == frame_id)
    }
}

impl<'a> IntoIterator for &'a StatusFrames {
    type Item = &'a CanFrame;
    type IntoIter = std::slice::Iter<'a, CanFrame>;
    fn into_iter(self) -> Self::IntoIter {
        self.as_slice().iter()
    }
}

/// The simulated RMP. Pure: time advances only through [`RmpPlant::step`].
///
/// Typical use, one 100 Hz cycle: hand the commands received since the last
/// cycle to [`RmpPlant::handle_frame`], call [`RmpPlant::step`] with 0.01 s,
/// then send [`RmpPlant::status_cycle_frames`].
#[derive(Debug, Clone)]
pub struct RmpPlant {
    config: PlantConfig,
    state: PlantState,
    /// Physics noise (wheel slip).
    slip: Gaussian,
    /// Sensor noise (attitude, gyro, torque).
    sensor: Gaussian,
    /// Rotational drift random walk (after the per-plant draws).
    drift: Gaussian,
    /// The per-plant rotational dead-reckoning errors.
    rotational_drift: RotationalDrift,
}

/// The systematic rotational dead-reckoning errors of one plant, drawn from
/// its seed ([`NoiseConfig::wheel_mismatch_frac`],
/// [`NoiseConfig::turn_scale_frac`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotationalDrift {
    /// Right minus left effective wheel diameter, relative.
    pub wheel_mismatch_frac: f64,
    /// True rotation per encoder rotation, minus 1.
    pub turn_scale_frac: f64,
}

fn sat_i16(x: f64) -> i16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

fn sat_u16(x: f64) -> u16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(0.0, f64::from(u16::MAX)) as u16
    }
}

fn slots(s: [u16; 4]) -> [u8; 8] {
    let mut d = [0u8; 8];
    for (i, v) in s.iter().enumerate() {
        d[2 * i..2 * i + 2].copy_from_slice(&v.to_be_bytes());
    }
    d
}

fn slots_i16(s: [i16; 4]) -> [u8; 8] {
    slots(s.map(|v| v as u16))
}

/// Moves `current` toward `target` by at most `limit * h`; `brake_limit`
/// applies instead while the change slows the motion (toward zero).
fn approach(current: f64, target: f64, limit: f64, brake_limit: f64, h_s: f64) -> f64 {
    let delta = target - current;
    let braking = current != 0.0 && delta.signum() == -current.signum();
    let step = if braking { brake_limit } else { limit } * h_s;
    current + delta.clamp(-step, step)
}

impl RmpPlant {
    /// A plant at rest at the configured start pose, in tractor mode with
    /// motors enabled, all scales full.
    pub fn new(config: PlantConfig) -> Result<Self, Error> {
        config.validate()?;
        let state = PlantState {
            time_ns: 0,
            pose: config.start_pose,
            velocity_mps: 0.0,
            turn_rate_radps: 0.0,
            accel_mps2: 0.0,
            turn_accel_radps2: 0.0,
            left_wheel_mps: 0.0,
            right_wheel_mps: 0.0,
            ground_yaw_rate_radps: 0.0,
            left_torque_nm: 0.0,
            right_torque_nm: 0.0,
            integrators: config.integrators_start,
            mode: OperationalMode::Tractor,
            gain_schedule: GainSchedule::Light,
            velocity_scale: SCALE_FULL,
            accel_scale: SCALE_FULL,
            turn_scale: SCALE_FULL,
            current_limit_scale: 256,
            balance_lockout: false,
            fault_bits: 0,
            shut_down: false,
            active_command: MotionCounts::default(),
            last_command_ns: None,
            cycles_emitted: 0,
            commands: CommandStats::default(),
        };
        let mut drift = Gaussian::new(config.seed, 2);
        let rotational_drift = RotationalDrift {
            wheel_mismatch_frac: drift.sample(config.noise.wheel_mismatch_frac),
            turn_scale_frac: drift.sample(config.noise.turn_scale_frac),
        };
        Ok(Self {
            slip: Gaussian::new(config.seed, 0),
            sensor: Gaussian::new(config.seed, 1),
            drift,
            rotational_drift,
            config,
            state,
        })
    }

    /// The rotational dead-reckoning errors drawn for this plant.
    pub fn rotational_drift(&self) -> RotationalDrift {
        self.rotational_drift
    }

    /// The configuration the plant was built with.
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// The robot profile.
    pub fn profile(&self) -> &RobotProfile {
        &self.config.profile
    }

    /// Everything observable about the plant.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// The true pose (world frame).
    pub fn true_pose(&self) -> Pose2 {
        self.state.pose
    }

    /// Simulated time (ns since construction).
    pub fn time_ns(&self) -> u64 {
        self.state.time_ns
    }

    /// The servo frame counter: +1 per 10 ms of simulated time, wrapping.
    pub fn servo_frames(&self) -> u16 {
        self.config
            .servo_frames_start
            .wrapping_add((self.state.time_ns / CYCLE_NS) as u16)
    }

    /// Moves the robot in the world without touching its encoders or
    /// integrators (an episode reset in a simulated world).
    pub fn set_true_pose(&mut self, pose: Pose2) {
        if pose.x_m.is_finite() && pose.y_m.is_finite() && pose.theta_rad.is_finite() {
            self.state.pose = pose;
        }
    }

    /// Forces bits into status word 1 (e.g. [`StatusWord1::SYSTEM_INTEGRITY_FAULT`]).
    /// The plant keeps obeying commands: the point is to test what the host
    /// does when it sees a fault.
    pub fn set_fault_bits(&mut self, bits: u16) {
        self.state.fault_bits |= bits;
    }

    /// Clears forced status word 1 bits.
    pub fn clear_fault_bits(&mut self, bits: u16) {
        self.state.fault_bits &= !bits;
    }

    /// Whether the motors drive: not shut down, in tractor or balance mode.
    pub fn motors_enabled(&self) -> bool {
        !self.state.shut_down
            && matches!(
                self.state.mode,
                OperationalMode::Tractor | OperationalMode::Balance
            )
    }

    /// Whether the last command is still being obeyed (younger than the
    /// profile's command timeout).
    pub fn command_active(&self) -> bool {
        let timeout_ns = (self.config.profile.command_timeout_s * 1e9).round() as u64;
        self.state
            .last_command_ns
            .is_some_and(|t| self.state.time_ns.saturating_sub(t) < timeout_ns)
    }

    /// The speed and turn rate the controller is heading for now (m/s,
    /// rad/s): the active command through the command scales and the scale
    /// settings, clamped to the profile's limits; zero when the command
    /// timed out or the motors are off.
    pub fn motion_target(&self) -> (f64, f64) {
        if !self.motors_enabled() || !self.command_active() {
            return (0.0, 0.0);
        }
        let p = &self.config.profile;
        let c = self.state.active_command;
        let v = f64::from(c.velocity_counts) / p.velocity_command_counts_per_mps
            * f64::from(self.state.velocity_scale)
            / f64::from(SCALE_FULL);
        let w = f64::from(c.turn_counts) / p.turn_command_counts_per_radps
            * f64::from(self.state.turn_scale)
            / f64::from(SCALE_FULL);
        (
            v.clamp(-p.max_speed_mps, p.max_speed_mps),
            w.clamp(-p.max_turn_rate_radps, p.max_turn_rate_radps),
        )
    }

    /// Status word 1 as sent: motors enabled, balance mode and forced bits.
    pub fn status_word_1(&self) -> u16 {
        let mut w = self.state.fault_bits;
        if self.motors_enabled() {
            w |= StatusWord1::MOTORS_ENABLED;
        }
        if !self.state.shut_down && self.state.mode == OperationalMode::Balance {
            w |= StatusWord1::BALANCE_MODE;
        }
        w
    }

    /// The operational mode as reported in 0x406: power-down once shut down.
    pub fn reported_mode(&self) -> OperationalMode {
        if self.state.shut_down {
            OperationalMode::PowerDown
        } else {
            self.state.mode
        }
    }

    /// Handles one frame from the bus: 0x413 and 0x412 act; anything else is
    /// counted and ignored. Never panics on any frame.
    pub fn handle_frame(&mut self, frame: &CanFrame) -> CommandOutcome {
        match frame.id {
            id::COMMAND => {
                self.state.commands.received += 1;
                match decode(frame, &self.config.profile) {
                    Ok(RmpMessage::Command(counts)) => self.take_command(counts),
                    _ => {
                        self.state.commands.short_frames += 1;
                        CommandOutcome::Ignored(IgnoreReason::ShortFrame { len: frame.len })
                    }
                }
            }
            // Only the all-zero 0x412 is the shutdown command; the UI's other
            // 0x412 frames fall through to `other` and never act.
            id::SHUTDOWN if lfd_rmp::is_shutdown(frame) => {
                self.state.commands.received += 1;
                self.state.commands.shutdowns += 1;
                self.shutdown();
                CommandOutcome::Shutdown
            }
            other => {
                self.state.commands.other_frames += 1;
                CommandOutcome::Ignored(IgnoreReason::NotACommand { id: other })
            }
        }
    }

    /// Handles a 0x413 given as its fields (the same as the frame
    /// `counts.to_frame()`), for in-process hosts.
    pub fn command(&mut self, counts: MotionCounts) -> CommandOutcome {
        self.handle_frame(&counts.to_frame())
    }

    fn take_command(&mut self, counts: MotionCounts) -> CommandOutcome {
        if self.state.shut_down {
            self.state.commands.ignored_shut_down += 1;
            return CommandOutcome::Ignored(IgnoreReason::ShutDown);
        }
        self.state.commands.applied += 1;
        self.state.active_command = MotionCounts {
            velocity_counts: counts.velocity_counts.clamp(
                -VELOCITY_COMMAND_LIMIT_COUNTS,
                VELOCITY_COMMAND_LIMIT_COUNTS,
            ),
            turn_counts: counts
                .turn_counts
                .clamp(-TURN_COMMAND_LIMIT_COUNTS, TURN_COMMAND_LIMIT_COUNTS),
            config_id: 0,
            config_param: 0,
        };
        self.state.last_command_ns = Some(self.state.time_ns);
        let config = match counts.config() {
            None => ConfigOutcome::None,
            Some(cfg) => {
                let outcome = self.apply_config(cfg);
                match outcome {
                    ConfigOutcome::Applied(_) => self.state.commands.config_applied += 1,
                    ConfigOutcome::Rejected(..) => self.state.commands.config_rejected += 1,
                    ConfigOutcome::None => {}
                }
                outcome
            }
        };
        CommandOutcome::Motion { config }
    }

    fn apply_config(&mut self, cfg: ConfigCommand) -> ConfigOutcome {
        let s = &mut self.state;
        match cfg {
            ConfigCommand::MaxVelocityScale(v) => s.velocity_scale = v.min(SCALE_FULL),
            ConfigCommand::MaxAccelerationScale(v) => s.accel_scale = v.min(SCALE_FULL),
            ConfigCommand::MaxTurnRateScale(v) => s.turn_scale = v.min(SCALE_FULL),
            ConfigCommand::GainSchedule(g) => s.gain_schedule = GainSchedule::from_raw(g.into()),
            ConfigCommand::CurrentLimitScale(c) => s.current_limit_scale = c.min(256),
            ConfigCommand::BalanceLockout(locked) => s.balance_lockout = locked,
            ConfigCommand::OperationalMode(OperationalMode::Tractor) => {
                s.mode = OperationalMode::Tractor;
            }
            ConfigCommand::OperationalMode(OperationalMode::Balance) => {
                if s.balance_lockout {
                    return ConfigOutcome::Rejected(cfg, ConfigRejection::BalanceLockedOut);
                }
                s.mode = OperationalMode::Balance;
            }
            ConfigCommand::OperationalMode(OperationalMode::PowerDown) => self.shutdown(),
            ConfigCommand::OperationalMode(_) | ConfigCommand::Unknown { .. } => {
                return ConfigOutcome::Rejected(cfg, ConfigRejection::UnknownOrOutOfRange);
            }
            ConfigCommand::ResetIntegrators(mask) => {
                let i = &mut s.integrators;
                if mask.contains(IntegratorMask::RIGHT_WHEEL) {
                    i.right_wheel_counts = 0.0;
                }
                if mask.contains(IntegratorMask::LEFT_WHEEL) {
                    i.left_wheel_counts = 0.0;
                }
                if mask.contains(IntegratorMask::YAW) {
                    i.yaw_counts = 0.0;
                }
                if mask.contains(IntegratorMask::FORE_AFT) {
                    i.fore_aft_counts = 0.0;
                }
            }
        }
        ConfigOutcome::Applied(cfg)
    }

    /// Shuts the robot down (what 0x412 and configuration 16 = 3 do): it
    /// brakes to a stop and stays down. See [`AfterShutdown`].
    pub fn shutdown(&mut self) {
        self.state.shut_down = true;
        self.state.active_command = MotionCounts::default();
    }

    /// Advances the plant by `dt_s` seconds (rounded to whole ns; a
    /// non-finite or non-positive step does nothing).
    pub fn step(&mut self, dt_s: f64) {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.step_ns((dt_s * 1e9).round() as u64);
        }
    }

    /// Advances the plant by `dt_ns`, in substeps of at most one cycle.
    pub fn step_ns(&mut self, dt_ns: u64) {
        let mut left = dt_ns;
        while left > 0 {
            let h = left.min(CYCLE_NS);
            self.substep(h);
            left -= h;
        }
    }

    fn substep(&mut self, h_ns: u64) {
        let h = h_ns as f64 * 1e-9;
        let p = &self.config.profile;
        let (v_target, w_target) = self.motion_target();
        let s = &mut self.state;
        let accel_limit = p.max_accel_mps2 * f64::from(s.accel_scale) / f64::from(SCALE_FULL);
        let v0 = s.velocity_mps;
        let w0 = s.turn_rate_radps;
        let v1 = approach(v0, v_target, accel_limit, p.max_accel_mps2, h)
            .clamp(-p.max_speed_mps, p.max_speed_mps);
        let w1 = approach(
            w0,
            w_target,
            p.max_turn_accel_radps2,
            p.max_turn_accel_radps2,
            h,
        )
        .clamp(-p.max_turn_rate_radps, p.max_turn_rate_radps);

        // Encoder travel over the substep (constant acceleration: exact).
        let half_track = 0.5 * p.track_width_m;
        let d_center = 0.5 * (v0 + v1) * h;
        let d_theta = 0.5 * (w0 + w1) * h;
        let d_left = d_center - d_theta * half_track;
        let d_right = d_center + d_theta * half_track;

        // Ground travel: encoder travel times (1 + slip).
        let slip_sigma = self.config.noise.wheel_slip_frac * (CYCLE_NS as f64 / h_ns as f64).sqrt();
        // Rotational drift: unequal wheel diameters, the turn scale error,
        // and a random walk growing with the square root of the turn.
        let rd = self.rotational_drift;
        let g_left =
            d_left * (1.0 + self.slip.sample(slip_sigma)) * (1.0 - 0.5 * rd.wheel_mismatch_frac);
        let g_right =
            d_right * (1.0 + self.slip.sample(slip_sigma)) * (1.0 + 0.5 * rd.wheel_mismatch_frac);
        let g_center = 0.5 * (g_left + g_right);
        let walk = self
            .drift
            .sample(self.config.noise.turn_walk_rad_per_sqrt_rad * d_theta.abs().sqrt());
        let g_theta = (g_right - g_left) / p.track_width_m * (1.0 + rd.turn_scale_frac) + walk;

        // True pose along the exact arc of that ground motion.
        let half = 0.5 * g_theta;
        let chord = if half.abs() > 1e-9 {
            g_center * half.sin() / half
        } else {
            g_center
        };
        let mid = s.pose.theta_rad + half;
        s.pose.x_m += chord * mid.cos();
        s.pose.y_m += chord * mid.sin();
        s.pose.theta_rad += g_theta;

        // Integrators report the encoders.
        let per_m = p.displacement_counts_per_m;
        let i = &mut s.integrators;
        i.left_wheel_counts += d_left * per_m;
        i.right_wheel_counts += d_right * per_m;
        i.fore_aft_counts += d_center * per_m;
        i.yaw_counts += p.yaw_sign * d_theta / std::f64::consts::TAU * p.yaw_counts_per_rev;

        // Wheel speeds, accelerations, torques.
        let (l0, r0) = (s.left_wheel_mps, s.right_wheel_mps);
        s.velocity_mps = v1;
        s.turn_rate_radps = w1;
        s.accel_mps2 = (v1 - v0) / h;
        s.turn_accel_radps2 = (w1 - w0) / h;
        s.left_wheel_mps = v1 - w1 * half_track;
        s.right_wheel_mps = v1 + w1 * half_track;
        s.ground_yaw_rate_radps = g_theta / h;
        let torque = |a: f64, v: f64| {
            let rolling = if v.abs() > 1e-6 {
                ROLLING_TORQUE_NM * v.signum()
            } else {
                0.0
            };
            TORQUE_NM_PER_MPS2 * a + rolling
        };
        s.left_torque_nm = torque((s.left_wheel_mps - l0) / h, s.left_wheel_mps);
        s.right_torque_nm = torque((s.right_wheel_mps - r0) / h, s.right_wheel_mps);
        s.time_ns += h_ns;
    }

    /// Powerbase battery now (V): the start value less drain and load sag.
    pub fn powerbase_battery_v(&self) -> f64 {
        let hours = self.state.time_ns as f64 / 3.6e12;
        let load = self.state.left_torque_nm.abs() + self.state.right_torque_nm.abs();
        (self.config.powerbase_battery_v
            - BATTERY_DRAIN_V_PER_H * hours
            - BATTERY_SAG_V_PER_NM * load)
            .max(0.0)
    }

    /// The frames of one status cycle for the current state, in the order
    /// seen on a real bus: 0x400, 0x401, (0x688), 0x680, 0x402, 0x403, 0x404,
    /// 0x405, 0x406, 0x407. Empty once shut down with
    /// [`AfterShutdown::GoSilent`]. Draws sensor noise (hence `&mut`) but
    /// does not advance time: call [`RmpPlant::step`] between cycles.
    pub fn status_cycle_frames(&mut self) -> StatusFrames {
        let mut out = StatusFrames::EMPTY;
        if self.state.shut_down && self.config.after_shutdown == AfterShutdown::GoSilent {
            return out;
        }
        let p = &self.config.profile;
        let noise = self.config.noise;
        let deg = 180.0 / std::f64::consts::PI;

        // Sensor draws in a fixed order, whatever the state.
        let pitch_deg = self.sensor.sample(noise.attitude_deg);
        let pitch_rate_degps = self.sensor.sample(noise.rate_degps);
        let roll_deg = self.sensor.sample(noise.attitude_deg);
        let roll_rate_degps = self.sensor.sample(noise.rate_degps);
        let yaw_rate_degps =
            self.state.ground_yaw_rate_radps * deg + self.sensor.sample(noise.rate_degps);
        let left_torque_nm = self.state.left_torque_nm + self.sensor.sample(noise.torque_nm);
        let right_torque_nm = self.state.right_torque_nm + self.sensor.sample(noise.torque_nm);

        let counter = self.state.cycles_emitted as u16;
        out.push(CanFrame::with_data(
            id::CYCLE_START,
            slots([SIM_BUILD_ID, 0, 0, counter]),
        ));
        let att = |d: f64| sat_i16(d * p.attitude_counts_per_deg);
        let rate = |d: f64| sat_i16(d * p.rate_counts_per_degps);
        out.push(CanFrame::with_data(
            id::ATTITUDE,
            slots_i16([
                att(pitch_deg),
                rate(pitch_rate_degps),
                att(roll_deg),
                rate(roll_rate_degps),
            ]),
        ));
        if self.config.ui_heartbeat {
            out.push(CanFrame::with_data(id::UI_HEARTBEAT, [0; 8]));
        }
        let cu_mode = u16::from(!self.state.shut_down);
        out.push(CanFrame::with_data(
            id::CU_STATUS,
            slots([cu_mode, self.status_word_1(), 0, 0]),
        ));
        let wheel = |v: f64| sat_i16(v * p.wheel_speed_counts_per_mps) as u16;
        out.push(CanFrame::with_data(
            id::WHEEL_SPEEDS,
            slots([
                wheel(self.state.left_wheel_mps),
                wheel(self.state.right_wheel_mps),
                rate(p.yaw_sign * yaw_rate_degps) as u16,
                self.servo_frames(),
            ]),
        ));
        let w = self.state.integrators.wire();
        let mut d = [0u8; 8];
        put_integrator_i32(&mut d[0..4], w.left_wheel);
        put_integrator_i32(&mut d[4..8], w.right_wheel);
        out.push(CanFrame::with_data(id::WHEEL_DISPLACEMENT, d));
        put_integrator_i32(&mut d[0..4], w.fore_aft);
        put_integrator_i32(&mut d[4..8], w.yaw);
        out.push(CanFrame::with_data(id::DISPLACEMENT, d));
        let torque = |t: f64| sat_i16(t * p.torque_counts_per_nm);
        out.push(CanFrame::with_data(
            id::MOTOR_TORQUE,
            slots_i16([torque(left_torque_nm), torque(right_torque_nm), 0, 0]),
        ));
        out.push(CanFrame::with_data(
            id::BATTERY_AND_MODE,
            slots([
                self.reported_mode().to_raw(),
                self.state.gain_schedule.to_raw(),
                sat_u16((self.config.ui_battery_v - 1.4) / 0.0125),
                sat_u16(self.powerbase_battery_v() * 4.0),
            ]),
        ));
        let echo = if self.motors_enabled() && self.command_active() {
            self.state.active_command
        } else {
            MotionCounts::default()
        };
        out.push(CanFrame::with_data(
            id::COMMAND_ECHO,
            slots_i16([echo.velocity_counts, echo.turn_counts, 0, 0]),
        ));
        self.state.cycles_emitted += 1;
        out
    }

    /// One whole 100 Hz cycle: step 10 ms, then the status frames.
    pub fn cycle(&mut self) -> StatusFrames {
        self.step_ns(CYCLE_NS);
        self.status_cycle_frames()
    }
}
