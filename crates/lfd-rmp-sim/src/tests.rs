//! Tests of the plant and the node loop, decoding everything with `lfd-rmp`.

use lfd_rmp::MemoryBus;
use lfd_rmp::{
    CanFrame, ConfigCommand, CycleAssembler, GainSchedule, IntegratorMask, MotionCommand,
    MotionCounts, Odometry, OperationalMode, Pose2, RmpMessage, RobotProfile, StatusCycle,
    StatusWord1, decode, encode_config, encode_motion, encode_shutdown, id,
};
use proptest::prelude::*;

use crate::{
    AfterShutdown, CYCLE_NS, CommandOutcome, ConfigOutcome, ConfigRejection, IgnoreReason,
    Integrators, NodeConfig, NoiseConfig, PlantConfig, RmpPlant, StopReason, run_node,
};

fn plant_with(noise: NoiseConfig, seed: u64) -> RmpPlant {
    RmpPlant::new(PlantConfig::new(RobotProfile::rmp200(), seed).with_noise(noise))
        .expect("valid config")
}

fn quiet_plant() -> RmpPlant {
    plant_with(NoiseConfig::OFF, 1)
}

fn motion(v: f64, w: f64) -> CanFrame {
    encode_motion(
        MotionCommand {
            velocity_mps: v,
            turn_radps: w,
        },
        &RobotProfile::rmp200(),
    )
}

fn config(cfg: ConfigCommand, v: f64) -> CanFrame {
    encode_config(
        cfg,
        MotionCommand {
            velocity_mps: v,
            turn_radps: 0.0,
        },
        &RobotProfile::rmp200(),
    )
}

/// Drives `plant` for `seconds` at 100 Hz, sending `cmd(t)` at 20 Hz while it
/// returns `Some`, and returns every cycle's frames.
fn drive(
    plant: &mut RmpPlant,
    seconds: f64,
    mut cmd: impl FnMut(f64) -> Option<CanFrame>,
) -> Vec<Vec<CanFrame>> {
    let cycles = (seconds * 100.0).round() as u64;
    let mut out = Vec::new();
    for k in 0..cycles {
        if k % 5 == 0
            && let Some(f) = cmd(k as f64 * 0.01)
        {
            plant.handle_frame(&f);
        }
        out.push(plant.cycle().as_slice().to_vec());
    }
    out
}

fn decode_cycles(cycles: &[Vec<CanFrame>], profile: &RobotProfile) -> Vec<StatusCycle> {
    let mut asm = CycleAssembler::new();
    let mut out: Vec<StatusCycle> = cycles
        .iter()
        .flatten()
        .enumerate()
        .filter_map(|(i, f)| asm.push_frame(i as u64, f, profile).cycle())
        .collect();
    out.extend(asm.finish());
    let stats = asm.stats();
    assert_eq!(stats.dropped_cycles, 0, "{stats:?}");
    assert_eq!(stats.incomplete_cycles, 0, "{stats:?}");
    assert_eq!(stats.short_frames + stats.unknown_frames, 0, "{stats:?}");
    out
}

/// The speed a velocity command of `v` m/s really asks for, after the
/// encoder's rounding to whole counts.
fn quantized(v: f64) -> f64 {
    let cps = RobotProfile::rmp200().velocity_command_counts_per_mps;
    (v * cps).round() / cps
}

fn close(what: &str, a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tolerance {tol})");
}

// ---------------------------------------------------------------- layout

#[test]
fn cycle_frames_have_bus_order_and_decode_to_the_state() {
    let mut plant = quiet_plant();
    let frames = drive(&mut plant, 1.5, |_| Some(motion(0.6, 0.4)));
    let last = frames.last().expect("cycles");
    let ids: Vec<u16> = last.iter().map(|f| f.id).collect();
    assert_eq!(
        ids,
        [
            0x400, 0x401, 0x680, 0x402, 0x403, 0x404, 0x405, 0x406, 0x407
        ]
    );
    assert!(last.iter().all(|f| f.len == 8));

    let p = RobotProfile::rmp200();
    let s = plant.state().clone();
    for f in last {
        match decode(f, &p).expect("decodes") {
            RmpMessage::CycleStart { slots } => {
                assert_eq!(slots[0], crate::SIM_BUILD_ID);
                assert_eq!(u64::from(slots[3]), s.cycles_emitted - 1);
            }
            RmpMessage::Attitude(a) => {
                assert_eq!(
                    (
                        a.pitch_rad,
                        a.roll_rad,
                        a.pitch_rate_radps,
                        a.roll_rate_radps
                    ),
                    (0.0, 0.0, 0.0, 0.0)
                );
            }
            RmpMessage::CuStatus(c) => {
                assert!(c.status_word_1.has(StatusWord1::MOTORS_ENABLED));
                assert!(!c.status_word_1.is_fault());
            }
            RmpMessage::WheelSpeeds(w) => {
                let q = 0.5 / p.wheel_speed_counts_per_mps;
                close("left", w.left_wheel_mps, s.left_wheel_mps, q);
                close("right", w.right_wheel_mps, s.right_wheel_mps, q);
                close("yaw rate", w.yaw_rate_radps, 0.4, 0.01);
                assert_eq!(w.servo_frames, 150);
            }
            RmpMessage::WheelDisplacement(w) => {
                let i = s.integrators.wire();
                assert_eq!(
                    (w.left_counts, w.right_counts),
                    (i.left_wheel, i.right_wheel)
                );
            }
            RmpMessage::Displacement(d) => {
                let i = s.integrators.wire();
                assert_eq!((d.fore_aft_counts, d.yaw_counts), (i.fore_aft, i.yaw));
                // Yaw from the integrator equals the true heading (noise off).
                close("yaw", d.yaw_rad, s.pose.theta_rad, 1e-4);
            }
            RmpMessage::MotorTorque(t) => {
                let q = 0.5 / p.torque_counts_per_nm;
                close("torque", t.left_nm, s.left_torque_nm, q);
                close("torque", t.right_nm, s.right_torque_nm, q);
            }
            RmpMessage::BatteryAndMode(b) => {
                assert_eq!(b.operational_mode, OperationalMode::Tractor);
                assert_eq!(b.gain_schedule, GainSchedule::Light);
                close("ui battery", b.ui_battery_v, 9.3, 0.0125);
                close("base battery", b.powerbase_battery_v, 76.0, 0.5);
            }
            RmpMessage::CommandEcho(e) => {
                let expect = motion(0.6, 0.4);
                assert_eq!(
                    e.velocity_counts.to_be_bytes(),
                    [expect.data[0], expect.data[1]]
                );
                assert_eq!(
                    e.turn_counts.to_be_bytes(),
                    [expect.data[2], expect.data[3]]
                );
            }
            other => panic!("unexpected message {other:?}"),
        }
    }
    // Speeds settled at the command: 0.6 m/s and 0.4 rad/s.
    close(
        "v",
        s.velocity_mps,
        0.6,
        0.5 / p.velocity_command_counts_per_mps,
    );
    close(
        "w",
        s.turn_rate_radps,
        0.4,
        0.5 / p.turn_command_counts_per_radps,
    );
}

#[test]
fn heartbeat_is_optional_and_in_bus_order() {
    let mut cfg = PlantConfig::new(RobotProfile::rmp200(), 3).with_noise(NoiseConfig::OFF);
    cfg.ui_heartbeat = true;
    let mut plant = RmpPlant::new(cfg).expect("valid");
    let ids: Vec<u16> = plant.cycle().as_slice().iter().map(|f| f.id).collect();
    assert_eq!(
        ids,
        [
            0x400, 0x401, 0x688, 0x680, 0x402, 0x403, 0x404, 0x405, 0x406, 0x407
        ]
    );
}

#[test]
fn servo_frames_advance_one_per_cycle_and_wrap() {
    let mut cfg = PlantConfig::new(RobotProfile::rmp200(), 3);
    cfg.servo_frames_start = 65534;
    let mut plant = RmpPlant::new(cfg).expect("valid");
    let servo: Vec<u16> = (0..4)
        .map(|_| {
            let f = *plant.cycle().get(id::WHEEL_SPEEDS).expect("0x402");
            u16::from_be_bytes([f.data[6], f.data[7]])
        })
        .collect();
    assert_eq!(servo, [65535, 0, 1, 2]);
    // Sub-cycle steps advance it by elapsed time, not by calls.
    for _ in 0..10 {
        plant.step(0.001);
    }
    assert_eq!(plant.servo_frames(), 3);
}

// ---------------------------------------------------------------- odometry

/// A 10 s drive (accelerate, arc, spin, reverse), odometry from the decoded
/// 0x404 frames against the true pose. Returns the worst position (m) and
/// heading (rad) errors over all cycles.
fn odometry_errors(noise: NoiseConfig, seed: u64) -> (f64, f64) {
    let start = Pose2 {
        x_m: 2.0,
        y_m: -1.0,
        theta_rad: 0.7,
    };
    let p = RobotProfile::rmp200();
    let mut plant = RmpPlant::new(
        PlantConfig::new(p.clone(), seed)
            .with_noise(noise)
            .with_start_pose(start),
    )
    .expect("valid");
    let script = |t: f64| {
        Some(match t {
            t if t < 3.0 => motion(1.0, 0.0),
            t if t < 6.0 => motion(0.8, 0.6),
            t if t < 8.0 => motion(0.0, -1.2),
            _ => motion(-0.5, 0.2),
        })
    };
    let mut odo = Odometry::new(start);
    let mut worst = (0.0f64, 0.0f64);
    let mut asm = CycleAssembler::new();
    for k in 0..1000u64 {
        if k % 5 == 0
            && let Some(f) = script(k as f64 * 0.01)
        {
            plant.handle_frame(&f);
        }
        for f in &plant.cycle() {
            if let Some(cycle) = asm.push_frame(k, f, &p).cycle() {
                odo.update(&cycle.displacement.expect("0x404"), &p);
                let (o, t) = (odo.pose(), plant.true_pose());
                worst.0 = worst.0.max((o.x_m - t.x_m).hypot(o.y_m - t.y_m));
                worst.1 = worst.1.max((o.theta_rad - t.theta_rad).abs());
            }
        }
    }
    // Net travel about 4 m forward (8 m of path).
    assert!(plant.state().integrators.fore_aft_counts > 3.0 * p.displacement_counts_per_m);
    worst
}

#[test]
fn odometry_matches_truth_without_noise() {
    // Stated tolerance: 1 mm and 0.1 mrad over 10 s and about 8 m of path
    // (count quantization and the midpoint rule of lfd-rmp's odometry;
    // measured: 0.08 mm, 0.03 mrad).
    let (pos_m, yaw_rad) = odometry_errors(NoiseConfig::OFF, 1);
    assert!(pos_m < 0.001, "position error {pos_m} m");
    assert!(yaw_rad < 1e-4, "heading error {yaw_rad} rad");
}

#[test]
fn odometry_drifts_boundedly_with_noise() {
    // Wheel slip at level 1 (2 % per wheel per cycle): the truth leaves the
    // odometry, by a few centimetres over this drive (measured over seeds
    // 0-7: worst 4 cm and 0.019 rad). Stated tolerance: 0.15 m and 0.06 rad
    // on every seed; and the drift is really there.
    // (Slip only: the rotational drift is tested below.)
    let mut any_drift = false;
    for seed in 0..8 {
        let (pos_m, yaw_rad) =
            odometry_errors(NoiseConfig::level(1.0).without_rotational_drift(), seed);
        assert!(pos_m < 0.15, "seed {seed}: position error {pos_m} m");
        assert!(yaw_rad < 0.06, "seed {seed}: heading error {yaw_rad} rad");
        any_drift |= pos_m > 0.005;
    }
    assert!(
        any_drift,
        "noise level 1 should move the truth off the odometry"
    );
}

#[test]
fn integrators_wrap_and_odometry_continues() {
    let p = RobotProfile::rmp200();
    let mut cfg = PlantConfig::new(p.clone(), 1).with_noise(NoiseConfig::OFF);
    let near = f64::from(i32::MAX) - 5_000.0;
    cfg.integrators_start = Integrators {
        left_wheel_counts: near,
        right_wheel_counts: near,
        fore_aft_counts: near,
        yaw_counts: -near,
    };
    let mut plant = RmpPlant::new(cfg).expect("valid");
    let cycles = drive(&mut plant, 3.0, |_| Some(motion(1.0, -0.3)));
    let decoded = decode_cycles(&cycles, &p);
    let fa: Vec<i32> = decoded
        .iter()
        .map(|c| c.displacement.expect("0x404").fore_aft_counts)
        .collect();
    assert!(
        fa[0] > 0 && *fa.last().expect("cycles") < 0,
        "fore/aft wrapped"
    );
    let yaw_last = decoded.last().and_then(|c| c.displacement).expect("0x404");
    assert!(yaw_last.yaw_counts > 0, "yaw wrapped the other way");
    let left_last = decoded
        .last()
        .and_then(|c| c.wheel_displacement)
        .expect("0x403");
    assert!(left_last.left_counts < 0 && left_last.right_counts < 0);
    let mut odo = Odometry::new(Pose2::default());
    for c in &decoded {
        odo.update(&c.displacement.expect("0x404"), &p);
    }
    let (o, t) = (odo.pose(), plant.true_pose());
    assert!(
        (o.x_m - t.x_m).hypot(o.y_m - t.y_m) < 0.002,
        "{o:?} vs {t:?}"
    );
    assert!(odo.distance_m() > 2.0);
}

// ---------------------------------------------------------------- limits

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Whatever is commanded (any counts, any scales, any step sizes), speed,
    /// turn rate and their rates of change stay within the profile's limits.
    #[test]
    fn limits_are_never_exceeded(
        cmds in prop::collection::vec((any::<i16>(), any::<i16>(), 0u16..=20, 0u16..=20), 1..40),
        dts_ms in prop::collection::vec(1u64..=40, 1..40),
        noisy in any::<bool>(),
    ) {
        let p = RobotProfile::rmp200();
        let noise = if noisy { NoiseConfig::level(3.0) } else { NoiseConfig::OFF };
        let mut plant = plant_with(noise, 9);
        let eps = 1e-9;
        for (i, (v, t, cfg_id, param)) in cmds.iter().enumerate() {
            // Config ids 10-12 with parameters 0-20 (some out of range).
            let config_id = if *cfg_id <= 12 && *cfg_id >= 10 { *cfg_id } else { 0 };
            plant.command(MotionCounts { velocity_counts: *v, turn_counts: *t, config_id, config_param: *param });
            for dt_ms in dts_ms.iter().skip(i % 3) {
                let (v0, w0) = (plant.state().velocity_mps, plant.state().turn_rate_radps);
                let dt_ns = dt_ms * 1_000_000;
                plant.step_ns(dt_ns);
                let s = plant.state();
                let dt = dt_ns as f64 * 1e-9;
                prop_assert!(s.velocity_mps.abs() <= p.max_speed_mps + eps);
                prop_assert!(s.turn_rate_radps.abs() <= p.max_turn_rate_radps + eps);
                prop_assert!((s.velocity_mps - v0).abs() <= p.max_accel_mps2 * dt + eps);
                prop_assert!((s.turn_rate_radps - w0).abs() <= p.max_turn_accel_radps2 * dt + eps);
                prop_assert!(s.accel_mps2.abs() <= p.max_accel_mps2 + 1e-6);
                let _ = plant.status_cycle_frames();
            }
        }
    }

    /// No frame of any id and length makes the plant panic or leave its limits.
    #[test]
    fn any_frame_is_handled(id in 0u16..=0x7FF, len in 0u8..=8, data in any::<[u8; 8]>()) {
        let mut plant = quiet_plant();
        let mut d = data;
        d[usize::from(len)..].fill(0);
        plant.handle_frame(&CanFrame { id, len, data: d });
        plant.handle_frame(&CanFrame { id: 0x413, len, data: d });
        plant.step(1.0);
        prop_assert!(plant.state().velocity_mps.abs() <= RobotProfile::rmp200().max_speed_mps);
    }
}

#[test]
fn full_command_saturates_at_profile_speed_after_accel_time() {
    let p = RobotProfile::rmp200();
    let mut plant = quiet_plant();
    let frame = MotionCounts {
        velocity_counts: 1176,
        turn_counts: 0,
        config_id: 0,
        config_param: 0,
    }
    .to_frame();
    drive(&mut plant, 0.6, |_| Some(frame));
    // 1 m/s^2 for 0.6 s: 0.6 m/s, not the 3.6 m/s that 1176 counts mean.
    close("v", plant.state().velocity_mps, 0.6, 1e-9);
    drive(&mut plant, 1.0, |_| Some(frame));
    close("v", plant.state().velocity_mps, p.max_speed_mps, 1e-12);
}

// ---------------------------------------------------------------- timeout

#[test]
fn stops_about_timeout_after_the_last_command() {
    let mut plant = quiet_plant();
    // Commands at 20 Hz until t = 2.0 s (last one at 1.95 s), then silence.
    let mut speeds = Vec::new();
    for k in 0..400u64 {
        let t = k as f64 * 0.01;
        if k % 5 == 0 && t < 2.0 {
            plant.handle_frame(&motion(0.8, 0.0));
        }
        plant.cycle();
        speeds.push((t + 0.01, plant.state().velocity_mps));
    }
    let at = |t: f64| {
        speeds
            .iter()
            .find(|(ts, _)| (ts - t).abs() < 1e-6)
            .map(|(_, v)| *v)
            .expect("sample")
    };
    let cruise = quantized(0.8);
    close("cruise", at(2.3), cruise, 1e-9);
    // Last command at 1.95 s: kept for 0.4 s, until 2.35 s.
    close("still kept at 2.35 s", at(2.35), cruise, 1e-9);
    assert!(at(2.37) < cruise - 0.015, "slowing by 2.37 s: {}", at(2.37));
    // Ramps down at 1 m/s^2: zero 0.8 s after the timeout.
    assert!(at(3.0) > 0.1 && at(3.0) < 0.3, "ramping: {}", at(3.0));
    assert_eq!(at(3.2), 0.0);
    // The echo goes to zero with the timeout.
    let mut last = plant.status_cycle_frames();
    let echo = last.get(id::COMMAND_ECHO).expect("0x407");
    assert_eq!(echo.data, [0; 8]);
    let _ = &mut last;
}

// ---------------------------------------------------------------- config

#[test]
fn scale_settings_scale_speed_turn_and_acceleration() {
    let p = RobotProfile::rmp200();
    let mut plant = quiet_plant();
    plant.handle_frame(&config(ConfigCommand::MaxVelocityScale(8), 0.8));
    drive(&mut plant, 2.0, |_| Some(motion(0.8, 0.0)));
    close("half speed", plant.state().velocity_mps, 0.4, 0.002);

    plant.handle_frame(&config(ConfigCommand::MaxTurnRateScale(4), 0.8));
    drive(&mut plant, 2.0, |_| Some(motion(0.0, 1.0)));
    close(
        "quarter turn rate",
        plant.state().turn_rate_radps,
        0.25,
        0.002,
    );

    // Acceleration scale 4: 0.25 m/s^2 up; braking stays at full rate.
    let mut plant = quiet_plant();
    let outcome = plant.handle_frame(&config(ConfigCommand::MaxAccelerationScale(4), 1.0));
    assert_eq!(
        outcome,
        CommandOutcome::Motion {
            config: ConfigOutcome::Applied(ConfigCommand::MaxAccelerationScale(4))
        }
    );
    drive(&mut plant, 1.0, |_| Some(motion(1.0, 0.0)));
    close("slow accel", plant.state().velocity_mps, 0.25, 1e-9);
    drive(&mut plant, 0.1, |_| Some(motion(0.0, 0.0)));
    close("full brake", plant.state().velocity_mps, 0.15, 1e-9);
    assert!(p.max_accel_mps2 == 1.0);
}

#[test]
fn config_commands_carry_motion_and_change_state() {
    let p = RobotProfile::rmp200();
    let mut plant = quiet_plant();
    drive(&mut plant, 1.0, |_| Some(motion(0.5, 0.0)));
    assert!(plant.state().integrators.fore_aft_counts > 1000.0);

    // Reset only yaw and fore/aft (0x04 | 0x08): wheels keep counting.
    plant.handle_frame(&config(
        ConfigCommand::ResetIntegrators(IntegratorMask(0x0C)),
        0.5,
    ));
    let i = plant.state().integrators;
    assert_eq!((i.fore_aft_counts, i.yaw_counts), (0.0, 0.0));
    assert!(i.left_wheel_counts > 1000.0 && i.right_wheel_counts > 1000.0);
    // The config frame's motion bytes kept the robot going.
    assert!(plant.command_active());
    let frames = plant.cycle();
    let RmpMessage::Displacement(d) =
        decode(frames.get(id::DISPLACEMENT).expect("0x404"), &p).expect("decodes")
    else {
        panic!("0x404")
    };
    assert!(d.fore_aft_counts > 0 && d.fore_aft_counts < 200, "{d:?}");
    plant.handle_frame(&config(
        ConfigCommand::ResetIntegrators(IntegratorMask::ALL),
        0.5,
    ));
    assert_eq!(plant.state().integrators, Integrators::default());
    // Each wheel bit on its own.
    drive(&mut plant, 0.2, |_| Some(motion(0.5, 0.0)));
    plant.handle_frame(&config(
        ConfigCommand::ResetIntegrators(IntegratorMask::RIGHT_WHEEL),
        0.5,
    ));
    let i = plant.state().integrators;
    assert!(i.right_wheel_counts == 0.0 && i.left_wheel_counts > 0.0);
    plant.handle_frame(&config(
        ConfigCommand::ResetIntegrators(IntegratorMask::LEFT_WHEEL),
        0.5,
    ));
    assert_eq!(plant.state().integrators.left_wheel_counts, 0.0);

    // Gain schedule, current limit, reported in state and 0x406.
    plant.handle_frame(&config(ConfigCommand::GainSchedule(2), 0.5));
    plant.handle_frame(&config(ConfigCommand::CurrentLimitScale(128), 0.5));
    assert_eq!(plant.state().current_limit_scale, 128);
    let frames = plant.cycle();
    let RmpMessage::BatteryAndMode(b) =
        decode(frames.get(id::BATTERY_AND_MODE).expect("0x406"), &p).expect("decodes")
    else {
        panic!("0x406")
    };
    assert_eq!(b.gain_schedule, GainSchedule::Heavy);

    // Unknown ids and out-of-range parameters are rejected, motion still taken.
    let bad = MotionCounts {
        velocity_counts: 100,
        turn_counts: 0,
        config_id: 10,
        config_param: 17,
    };
    assert!(matches!(
        plant.command(bad),
        CommandOutcome::Motion {
            config: ConfigOutcome::Rejected(_, ConfigRejection::UnknownOrOutOfRange)
        }
    ));
    assert_eq!(plant.state().active_command.velocity_counts, 100);
    assert_eq!(plant.state().velocity_scale, 16);
    let stats = plant.state().commands;
    assert_eq!((stats.config_applied, stats.config_rejected), (6, 1));
}

#[test]
fn balance_mode_and_lockout() {
    let p = RobotProfile::rmp200();
    let mut plant = quiet_plant();
    let mode = |m| ConfigCommand::OperationalMode(OperationalMode::from_raw(m));
    plant.handle_frame(&config(ConfigCommand::BalanceLockout(true), 0.0));
    assert!(matches!(
        plant.handle_frame(&config(mode(2), 0.0)),
        CommandOutcome::Motion {
            config: ConfigOutcome::Rejected(_, ConfigRejection::BalanceLockedOut)
        }
    ));
    assert_eq!(plant.state().mode, OperationalMode::Tractor);
    plant.handle_frame(&config(ConfigCommand::BalanceLockout(false), 0.0));
    plant.handle_frame(&config(mode(2), 0.0));
    let frames = plant.cycle();
    let RmpMessage::CuStatus(c) =
        decode(frames.get(id::CU_STATUS).expect("0x680"), &p).expect("ok")
    else {
        panic!("0x680")
    };
    assert!(c.status_word_1.has(StatusWord1::BALANCE_MODE));
    assert!(c.status_word_1.has(StatusWord1::MOTORS_ENABLED));
    plant.handle_frame(&config(mode(1), 0.0));
    assert_eq!(plant.state().mode, OperationalMode::Tractor);
    assert_eq!(plant.status_word_1() & StatusWord1::BALANCE_MODE, 0);
}

#[test]
fn shutdown_brakes_reports_power_down_and_latches() {
    let p = RobotProfile::rmp200();
    for via_config in [false, true] {
        let mut plant = quiet_plant();
        drive(&mut plant, 1.5, |_| Some(motion(1.0, 0.0)));
        let shutdown = if via_config {
            config(
                ConfigCommand::OperationalMode(OperationalMode::PowerDown),
                1.0,
            )
        } else {
            encode_shutdown()
        };
        plant.handle_frame(&shutdown);
        assert!(plant.state().shut_down);
        // Keeps commanding: ignored, counted.
        drive(&mut plant, 1.5, |_| Some(motion(1.0, 0.0)));
        assert_eq!(plant.state().velocity_mps, 0.0);
        assert_eq!(plant.state().commands.ignored_shut_down, 30);
        assert!(matches!(
            plant.handle_frame(&motion(1.0, 0.0)),
            CommandOutcome::Ignored(IgnoreReason::ShutDown)
        ));
        let frames = plant.cycle();
        let RmpMessage::BatteryAndMode(b) =
            decode(frames.get(id::BATTERY_AND_MODE).expect("0x406"), &p).expect("ok")
        else {
            panic!("0x406")
        };
        assert_eq!(b.operational_mode, OperationalMode::PowerDown);
        let RmpMessage::CuStatus(c) =
            decode(frames.get(id::CU_STATUS).expect("0x680"), &p).expect("ok")
        else {
            panic!("0x680")
        };
        assert!(!c.status_word_1.has(StatusWord1::MOTORS_ENABLED));
        // Tractor mode does not wake it.
        plant.handle_frame(&config(
            ConfigCommand::OperationalMode(OperationalMode::Tractor),
            0.0,
        ));
        assert!(!plant.motors_enabled());
    }

    // Braking from 1 m/s takes 1 s at the profile's deceleration.
    let mut plant = quiet_plant();
    drive(&mut plant, 1.5, |_| Some(motion(1.0, 0.0)));
    close("cruise", plant.state().velocity_mps, quantized(1.0), 1e-9);
    plant.handle_frame(&encode_shutdown());
    drive(&mut plant, 0.5, |_| None);
    close(
        "braking",
        plant.state().velocity_mps,
        quantized(1.0) - 0.5,
        1e-9,
    );

    // The silent variant sends nothing once shut down.
    let mut cfg = PlantConfig::new(RobotProfile::rmp200(), 1);
    cfg.after_shutdown = AfterShutdown::GoSilent;
    let mut plant = RmpPlant::new(cfg).expect("valid");
    assert_eq!(plant.cycle().len(), 9);
    plant.handle_frame(&encode_shutdown());
    assert!(plant.cycle().is_empty());
    assert_eq!(plant.state().commands.shutdowns, 1);
}

#[test]
fn a_non_zero_0x412_does_not_shut_down() {
    let mut plant = quiet_plant();
    drive(&mut plant, 1.5, |_| Some(motion(1.0, 0.0)));
    // A UI 0x412 seen in a real RMP capture: not the all-zero shutdown.
    let ui = CanFrame::with_data(id::SHUTDOWN, [0, 0, 0, 0, 0x01, 0x8E, 0, 0]);
    assert!(matches!(
        plant.handle_frame(&ui),
        CommandOutcome::Ignored(IgnoreReason::NotACommand { id: 0x412 })
    ));
    assert!(!plant.state().shut_down);
    assert_eq!(plant.state().commands.shutdowns, 0);
    drive(&mut plant, 0.5, |_| Some(motion(1.0, 0.0)));
    close(
        "still cruising",
        plant.state().velocity_mps,
        quantized(1.0),
        1e-9,
    );
}

#[test]
fn fault_bits_show_in_status_word_1() {
    let p = RobotProfile::rmp200();
    let mut plant = quiet_plant();
    plant.set_fault_bits(StatusWord1::SYSTEM_INTEGRITY_FAULT);
    let frames = plant.cycle();
    let RmpMessage::CuStatus(c) =
        decode(frames.get(id::CU_STATUS).expect("0x680"), &p).expect("ok")
    else {
        panic!("0x680")
    };
    assert!(c.status_word_1.is_fault());
    assert!(c.status_word_1.has(StatusWord1::MOTORS_ENABLED));
    plant.clear_fault_bits(StatusWord1::SYSTEM_INTEGRITY_FAULT);
    assert!(!StatusWord1(plant.status_word_1()).is_fault());
}

#[test]
fn short_and_foreign_frames_are_counted_not_obeyed() {
    let mut plant = quiet_plant();
    let short = CanFrame::new(0x413, &[0x01, 0x00]).expect("frame");
    assert_eq!(
        plant.handle_frame(&short),
        CommandOutcome::Ignored(IgnoreReason::ShortFrame { len: 2 })
    );
    assert_eq!(
        plant.handle_frame(&CanFrame::with_data(0x402, [1; 8])),
        CommandOutcome::Ignored(IgnoreReason::NotACommand { id: 0x402 })
    );
    let s = plant.state().commands;
    assert_eq!(
        (s.received, s.applied, s.short_frames, s.other_frames),
        (1, 0, 1, 1)
    );
    assert!(!plant.command_active());
}

#[test]
fn invalid_configs_name_the_field() {
    let mut cfg = PlantConfig::new(RobotProfile::rmp200(), 1);
    cfg.profile.track_width_m = 0.0;
    let e = RmpPlant::new(cfg).expect_err("invalid");
    assert!(e.to_string().contains("profile.track_width_m"), "{e}");
    let cfg = PlantConfig::new(RobotProfile::rmp200(), 1).with_start_pose(Pose2 {
        x_m: f64::NAN,
        y_m: 0.0,
        theta_rad: 0.0,
    });
    let e = RmpPlant::new(cfg).expect_err("invalid");
    assert!(e.to_string().contains("start_pose.x_m"), "{e}");
}

/// Drives `seconds` at `(v, w)` (odometry from 0x404 against the truth) and
/// returns (true heading change, odometry heading change, odometry path
/// length) in rad, rad, m.
fn heading_changes(noise: NoiseConfig, seed: u64, v: f64, w: f64, seconds: f64) -> (f64, f64, f64) {
    let p = RobotProfile::rmp200();
    let mut plant =
        RmpPlant::new(PlantConfig::new(p.clone(), seed).with_noise(noise)).expect("valid");
    let mut odo = Odometry::new(Pose2::default());
    let mut asm = CycleAssembler::new();
    let mut path_m = 0.0;
    for k in 0..(seconds * 100.0).round() as u64 {
        if k % 5 == 0 {
            plant.handle_frame(&motion(v, w));
        }
        for f in &plant.cycle() {
            if let Some(cycle) = asm.push_frame(k, f, &p).cycle() {
                path_m += odo.update(&cycle.displacement.expect("0x404"), &p).0.abs();
            }
        }
    }
    // Headings unwrapped: the plant's and the odometry's both accumulate.
    (plant.true_pose().theta_rad, odo.pose().theta_rad, path_m)
}

fn std_dev(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}

#[test]
fn turn_scale_drift_makes_true_heading_leave_odometry_per_radian_turned() {
    // A 6 s spin on the spot at 1 rad/s, turn scale error only: the true
    // rotation is the odometry's times (1 + e), e the plant's drawn value,
    // whose spread over seeds is the configured 0.04 (level 1).
    let noise = NoiseConfig {
        turn_scale_frac: NoiseConfig::level(1.0).turn_scale_frac,
        ..NoiseConfig::OFF
    };
    assert_eq!(noise.turn_scale_frac, 0.04);
    let mut drawn = Vec::new();
    for seed in 0..200 {
        let e = plant_with(noise, seed).rotational_drift().turn_scale_frac;
        let (truth, odo, _) = heading_changes(noise, seed, 0.0, 1.0, 6.0);
        assert!(odo > 5.0, "seed {seed}: turned {odo} rad");
        let rate = (truth - odo) / odo;
        assert!(
            (rate - e).abs() < 1e-3,
            "seed {seed}: {rate} rad/rad, drawn {e}"
        );
        drawn.push(rate);
    }
    let sd = std_dev(&drawn);
    assert!((sd - 0.04).abs() < 0.008, "spread {sd} rad per rad turned");
}

#[test]
fn wheel_mismatch_drift_turns_true_heading_per_metre_driven() {
    // 6 s straight at 0.8 m/s, wheel mismatch only: the odometry sees no
    // turn, the truth turns mismatch / track width per metre (0.0093 rad/m
    // at one deviation, level 1).
    let noise = NoiseConfig {
        wheel_mismatch_frac: NoiseConfig::level(1.0).wheel_mismatch_frac,
        ..NoiseConfig::OFF
    };
    let track_m = RobotProfile::rmp200().track_width_m;
    let mut rates = Vec::new();
    for seed in 0..200 {
        let m = plant_with(noise, seed)
            .rotational_drift()
            .wheel_mismatch_frac;
        let (truth, odo, path_m) = heading_changes(noise, seed, 0.8, 0.0, 6.0);
        assert!(
            odo.abs() < 1e-6 && path_m > 4.0,
            "seed {seed}: {odo} rad, {path_m} m"
        );
        let rate = truth / path_m;
        assert!(
            (rate - m / track_m).abs() < 2e-4,
            "seed {seed}: {rate} rad/m, drawn {m}"
        );
        rates.push(rate);
    }
    let sd = std_dev(&rates);
    assert!((sd - 0.005 / track_m).abs() < 0.002, "spread {sd} rad/m");
}

#[test]
fn turn_random_walk_grows_with_the_square_root_of_the_turn() {
    // Random walk only, 0.02 rad per sqrt(rad): over a 6 rad spin the
    // heading error's spread across seeds is about 0.02 * sqrt(6) = 0.049.
    let noise = NoiseConfig {
        turn_walk_rad_per_sqrt_rad: 0.02,
        ..NoiseConfig::OFF
    };
    let errors: Vec<f64> = (0..200)
        .map(|seed| {
            let (truth, odo, _) = heading_changes(noise, seed, 0.0, 1.0, 6.0);
            (truth - odo) / odo.sqrt()
        })
        .collect();
    let sd = std_dev(&errors);
    assert!((sd - 0.02).abs() < 0.004, "spread {sd} rad per sqrt(rad)");
}

#[test]
fn rotational_drift_is_seeded_and_off_when_configured_off() {
    let a = plant_with(NoiseConfig::level(1.0), 9).rotational_drift();
    assert_eq!(a, plant_with(NoiseConfig::level(1.0), 9).rotational_drift());
    assert_ne!(
        a,
        plant_with(NoiseConfig::level(1.0), 10).rotational_drift()
    );
    let off = plant_with(NoiseConfig::OFF, 9).rotational_drift();
    assert_eq!((off.wheel_mismatch_frac, off.turn_scale_frac), (0.0, 0.0));
    let noise = NoiseConfig {
        wheel_mismatch_frac: -0.1,
        ..NoiseConfig::OFF
    };
    let e = RmpPlant::new(PlantConfig::new(RobotProfile::rmp200(), 1).with_noise(noise))
        .expect_err("invalid");
    assert!(e.to_string().contains("noise.wheel_mismatch_frac"), "{e}");
}

// ---------------------------------------------------------------- determinism

fn noisy_run(seed: u64) -> Vec<Vec<CanFrame>> {
    let mut plant = plant_with(NoiseConfig::level(1.0), seed);
    drive(&mut plant, 3.0, |t| Some(motion(0.9, (t * 2.0).sin())))
}

#[test]
fn same_seed_same_commands_same_frames() {
    let a = noisy_run(42);
    assert_eq!(a, noisy_run(42));
    assert_ne!(a, noisy_run(43));
    // Noise is really in the frames (attitude varies).
    let attitudes: std::collections::HashSet<[u8; 8]> = a
        .iter()
        .flatten()
        .filter(|f| f.id == id::ATTITUDE)
        .map(|f| f.data)
        .collect();
    assert!(attitudes.len() > 10);
}

#[test]
fn sensor_sampling_does_not_change_the_physics() {
    // Emitting status or not must not change the true trajectory.
    let mut a = plant_with(NoiseConfig::level(1.0), 5);
    let mut b = plant_with(NoiseConfig::level(1.0), 5);
    for k in 0..300 {
        if k % 5 == 0 {
            a.handle_frame(&motion(1.0, 0.5));
            b.handle_frame(&motion(1.0, 0.5));
        }
        a.cycle();
        b.step_ns(CYCLE_NS);
    }
    assert_eq!(a.true_pose(), b.true_pose());
}

// ---------------------------------------------------------------- node loop

const T0: u64 = 1_700_000_000_000_000_000;

/// A scripted teleop on the virtual bus: `v` m/s at 20 Hz from `from_s` to
/// `until_s` (plant time), on `channel`.
fn teleop(bus: &mut MemoryBus, channel: usize, from_s: f64, until_s: f64, v: f64) -> u64 {
    let mut n = 0;
    let mut t = from_s;
    while t < until_s {
        // Off the cycle grid, as a real sender would be.
        bus.push_rx(
            channel,
            T0 + (t * 1e9) as u64 + 3_000_000,
            motion(v, 0.1),
            0,
        );
        n += 1;
        t += 0.05;
    }
    n
}

#[test]
fn node_runs_on_schedule_and_accounts_for_everything() {
    let mut plant = quiet_plant();
    let mut bus = MemoryBus::with_ifaces(2, T0);
    let sent_cmds = teleop(&mut bus, 0, 0.0, 3.0, 0.8);
    bus.push_rx(1, T0 + 1_234_567, CanFrame::with_data(0x414, [0; 8]), 0);
    let report = run_node(
        &mut plant,
        &mut bus,
        &NodeConfig {
            duration_ns: Some(5_000_000_000),
            fault_at_ns: Some(4_000_000_000),
            fault_bits: StatusWord1::SYSTEM_INTEGRITY_FAULT,
        },
        &|| false,
    );
    assert_eq!(report.stop_reason, StopReason::Duration);
    assert_eq!(report.cycles, 500);
    assert_eq!(report.cycles_sent, 500);
    assert_eq!((report.cycles_late, report.cycles_skipped), (0, 0));
    assert_eq!(report.frames_sent_total, 2 * 9 * 500);
    assert_eq!(report.frames_sent_by_id.get("0x402"), Some(&1000));
    assert_eq!(report.frames_sent_by_id.len(), 9);
    assert_eq!(report.channels[0].frames_sent_total, 4500);
    assert_eq!(report.channels[0].frames_received, sent_cmds);
    assert_eq!(report.channels[1].frames_received, 1);
    assert_eq!(report.commands.received, sent_cmds);
    assert_eq!(report.commands.applied, sent_cmds);
    assert_eq!(report.commands.other_frames, 1);
    assert_eq!(report.fault_set_at_ns, Some(4_000_000_000));
    assert_eq!(report.trace.len(), 500);
    assert_eq!(bus.sent.len() as u64, report.frames_sent_total);

    // Cycle k goes out at its deadline, identical on both channels.
    for (k, chunk) in bus.sent.chunks(18).enumerate() {
        assert_eq!(chunk[0].1, T0 + k as u64 * CYCLE_NS);
        for pair in chunk.chunks(2) {
            assert_eq!((pair[0].0, pair[1].0), (0, 1));
            assert_eq!(pair[0].2, pair[1].2);
        }
    }
    // The trace is the pose each cycle reported, matched by servo frames,
    // and odometry from channel 0 follows it.
    let p = RobotProfile::rmp200();
    let mut asm = CycleAssembler::new();
    let mut odo = Odometry::new(report.start_pose);
    let mut matched = 0;
    for (_, t, f) in bus.sent.iter().filter(|(ch, _, _)| *ch == 0) {
        if let Some(c) = asm.push_frame(*t, f, &p).cycle() {
            odo.update(&c.displacement.expect("0x404"), &p);
            let truth = report
                .trace
                .iter()
                .find(|tp| Some(tp.servo_frames) == c.servo_frames())
                .expect("trace point");
            assert_eq!(truth.time_ns, c.start_time_ns);
            let o = odo.pose();
            assert!((o.x_m - truth.x_m).hypot(o.y_m - truth.y_m) < 0.002);
            assert_eq!(c.has_fault(), truth.time_ns >= T0 + 4_000_000_000);
            matched += 1;
        }
    }
    assert_eq!(matched, 500); // 0x407 closes each cycle
    // Teleop stopped at 3 s: the robot stopped within timeout + braking.
    assert_eq!(plant.state().velocity_mps, 0.0);
    assert!(report.final_pose.x_m > 1.5);
}

#[test]
fn node_reports_late_and_skipped_cycles_instead_of_bunching() {
    let mut plant = quiet_plant();
    let mut bus = MemoryBus::with_ifaces(1, T0);
    // Each send costs 0.3 ms (a cycle's 9 frames take 2.7 ms, within the
    // period), and one send in cycle 10 stalls 35 ms: cycle 10 ends at
    // 137.7 ms, so cycles 11 and 12 (due 110, 120 ms) are a whole period
    // late and skipped, and cycle 13 (due 130 ms) goes out 7.7 ms late.
    bus.send_cost_ns = 300_000;
    bus.stall_at_send = Some((10 * 9 + 4, 35_000_000));
    let report = run_node(
        &mut plant,
        &mut bus,
        &NodeConfig {
            duration_ns: Some(200_000_000),
            ..NodeConfig::default()
        },
        &|| false,
    );
    assert_eq!(report.cycles, 20);
    assert_eq!(report.cycles_skipped, 2);
    assert_eq!(report.cycles_sent, 18);
    assert_eq!(report.cycles_late, 1);
    assert_eq!(report.max_lateness_ns, 7_700_000);
    assert_eq!(report.frames_sent_total, 18 * 9);
    // The late cycle's trace point carries its real send time.
    let late = report
        .trace
        .iter()
        .find(|t| t.servo_frames == 13)
        .expect("cycle 13");
    assert!(late.sent && late.time_ns == T0 + 137_700_000);
    // Skipped cycles advance the servo counter: a recorder counts them as
    // dropped, exactly.
    let p = RobotProfile::rmp200();
    let mut asm = CycleAssembler::new();
    for (_, t, f) in &bus.sent {
        asm.push_frame(*t, f, &p);
    }
    asm.finish();
    assert_eq!(asm.stats().dropped_cycles, report.cycles_skipped);
    assert_eq!(report.trace.iter().filter(|t| !t.sent).count(), 2);
}

#[test]
fn node_stops_on_request_and_on_bus_errors() {
    let mut plant = quiet_plant();
    let mut bus = MemoryBus::with_ifaces(1, T0);
    bus.stop_at_ns = Some(T0 + 1_005_000_000);
    let flag = bus.stop_flag.clone();
    let report = run_node(&mut plant, &mut bus, &NodeConfig::default(), &|| flag.get());
    assert_eq!(report.stop_reason, StopReason::StopRequested);
    assert_eq!(report.cycles, 101);

    let mut plant = quiet_plant();
    let mut bus = MemoryBus::with_ifaces(2, T0);
    bus.fail_recv_at_ns = Some(T0 + 500_000_000);
    bus.failing_ifaces = vec![1];
    let report = run_node(&mut plant, &mut bus, &NodeConfig::default(), &|| false);
    assert!(matches!(report.stop_reason, StopReason::BusError { .. }));
    // Cycle 50 (due at 500 ms) still goes out; the next receive fails.
    assert_eq!(report.cycles, 51);
    assert_eq!(report.channels[1].send_errors, 51 * 9);
    assert_eq!(report.channels[1].frames_sent_total, 0);
    assert!(report.channels[1].first_send_error.is_some());
    assert_eq!(report.channels[0].frames_sent_total, 51 * 9);
}

#[test]
fn node_is_deterministic() {
    let run = || {
        let mut plant = plant_with(NoiseConfig::level(1.0), 11);
        let mut bus = MemoryBus::with_ifaces(1, T0);
        teleop(&mut bus, 0, 0.0, 2.0, 1.0);
        let report = run_node(
            &mut plant,
            &mut bus,
            &NodeConfig {
                duration_ns: Some(2_500_000_000),
                ..NodeConfig::default()
            },
            &|| false,
        );
        (bus.sent, report)
    };
    assert_eq!(run(), run());
}

// ---------------------------------------------------------------- invariants

#[test]
fn library_is_sans_io() {
    // The library reads no clock, opens no file or socket, starts no thread:
    // only the binary (src/bin) may. Checked on the sources themselves.
    // This file names the banned words.
    let mut banned = lfd_purity::SIMULATION_SOURCE.to_vec();
    // The plant writes no log either: not even in-memory I/O.
    banned.push("std::io");
    let allow = lfd_purity::Allow {
        inside_identifiers: false,
        files: &["bin/", "tests.rs"],
    };
    let files = lfd_purity::assert_sources_pure(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")),
        &banned,
        &allow,
    );
    // lib, noise, node, plant, plant_bus and seeded, at least.
    assert!(files >= 6, "found the sources ({files} files)");
}
