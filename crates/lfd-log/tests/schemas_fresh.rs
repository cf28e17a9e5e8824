//! The JSON Schemas under `schemas/` describe exactly what the code writes:
//! sample values of every record (all optional parts present, all absent,
//! every enum form) are serialized and checked against the schema files
//! with the workspace's JSON Schema validator (`lfd-testkit`, draft
//! 2020-12). A field added to or removed from a struct (here or in lfd-rmp)
//! fails this test until the schema follows.

use std::path::PathBuf;

use lfd_log::{
    EPISODE_SCHEMA_JSON, EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, STATUS_SCHEMA_JSON,
    StatusRecord, TELEOP_SCHEMA_JSON, TeleopCommand,
};
use lfd_rmp::{
    Attitude, BatteryAndMode, CommandEcho, CuStatus, Displacement, GainSchedule, MotorTorque,
    OperationalMode, Pose2, StatusCycle, StatusWord1, WheelDisplacement, WheelSpeeds,
};
use serde_json::Value;

fn schema_file(name: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../schemas")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Our convention: every object schema lists all its properties as required
/// (serde always writes every field, null when absent) and forbids others.
fn check_conventions(schema: &Value, path: &str) {
    let Some(s) = schema.as_object() else { return };
    if let Some(props) = s.get("properties").and_then(Value::as_object) {
        let mut required: Vec<&str> = s["required"]
            .as_array()
            .unwrap_or_else(|| panic!("{path}: no required list"))
            .iter()
            .filter_map(Value::as_str)
            .collect();
        let mut names: Vec<&str> = props.keys().map(String::as_str).collect();
        required.sort_unstable();
        names.sort_unstable();
        assert_eq!(required, names, "{path}: required != properties");
        assert_eq!(
            s.get("additionalProperties"),
            Some(&Value::Bool(false)),
            "{path}"
        );
        for (k, p) in props {
            check_conventions(p, &format!("{path}.{k}"));
        }
    }
    for key in ["items"] {
        if let Some(sub) = s.get(key) {
            check_conventions(sub, path);
        }
    }
    if let Some(alts) = s.get("oneOf").and_then(Value::as_array) {
        for a in alts {
            check_conventions(a, path);
        }
    }
}

fn check<T: serde::Serialize>(schema_text: &str, samples: &[T]) {
    let schema: Value = serde_json::from_str(schema_text).expect("schema parses");
    check_conventions(&schema, "$");
    for s in samples {
        let v = serde_json::to_value(s).expect("serializes");
        let errors = lfd_testkit::errors(&schema, &v);
        assert!(
            errors.is_empty(),
            "value {v}\nviolates the schema:\n{}",
            errors.join("\n")
        );
    }
}

fn full_cycle(mode: OperationalMode, gain: GainSchedule) -> StatusCycle {
    StatusCycle {
        start_time_ns: 1,
        end_time_ns: u64::MAX,
        cycle_start: Some([0, 1, 2, 65535]),
        attitude: Some(Attitude {
            pitch_rad: 0.1,
            pitch_rate_radps: -0.2,
            roll_rad: 0.0,
            roll_rate_radps: 1.0,
        }),
        wheel_speeds: Some(WheelSpeeds {
            left_wheel_mps: 0.5,
            right_wheel_mps: -0.5,
            yaw_rate_radps: 1.0,
            servo_frames: 65535,
        }),
        wheel_displacement: Some(WheelDisplacement {
            left_counts: i32::MIN,
            right_counts: i32::MAX,
            left_m: -1.0,
            right_m: 1.0,
        }),
        displacement: Some(Displacement {
            fore_aft_counts: -1,
            yaw_counts: 1,
            fore_aft_m: 0.0,
            yaw_rad: 0.0,
        }),
        motor_torque: Some(MotorTorque {
            left_nm: 1.0,
            right_nm: -1.0,
        }),
        battery_and_mode: Some(BatteryAndMode {
            operational_mode: mode,
            gain_schedule: gain,
            ui_battery_v: 9.3,
            powerbase_battery_v: 78.0,
        }),
        command_echo: Some(CommandEcho {
            velocity_counts: i16::MIN,
            turn_counts: i16::MAX,
            velocity_mps: 1.0,
            turn_radps: 1.0,
        }),
        cu_status: Some(CuStatus {
            cu_mode: 0,
            status_word_1: StatusWord1(0xFFFF),
            status_word_2: 7,
        }),
    }
}

#[test]
fn status_schema_matches_the_code() {
    assert_eq!(STATUS_SCHEMA_JSON, schema_file("rmp-status.schema.json"));
    let pose = Pose2 {
        x_m: 1.0,
        y_m: -2.0,
        theta_rad: 12.0,
    };
    let mut samples = vec![StatusRecord {
        iface: 255,
        cycle: StatusCycle::default(),
        odom_pose: pose,
    }];
    for (mode, gain) in [
        (OperationalMode::Disabled, GainSchedule::Light),
        (OperationalMode::Tractor, GainSchedule::Tall),
        (OperationalMode::Balance, GainSchedule::Heavy),
        (OperationalMode::PowerDown, GainSchedule::Other(9)),
        (OperationalMode::Other(65535), GainSchedule::Light),
    ] {
        samples.push(StatusRecord {
            iface: 0,
            cycle: full_cycle(mode, gain),
            odom_pose: pose,
        });
    }
    check(STATUS_SCHEMA_JSON, &samples);
}

#[test]
fn teleop_schema_matches_the_code() {
    assert_eq!(
        TELEOP_SCHEMA_JSON,
        schema_file("teleop-command.schema.json")
    );
    check(
        TELEOP_SCHEMA_JSON,
        &[TeleopCommand {
            velocity_mps: -0.3,
            turn_radps: 0.0,
            velocity_counts: -99,
            turn_counts: i16::MIN,
            source: "keyboard".into(),
        }],
    );
}

#[test]
fn episode_schema_matches_the_code() {
    assert_eq!(EPISODE_SCHEMA_JSON, schema_file("episode.schema.json"));
    let full = EpisodeEvent {
        event: EpisodeEventKind::Start,
        episode_id: u32::MAX,
        kind: EpisodeKind::Execution,
        task: "reach".into(),
        goal: Some(Goal {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: 3.0,
        }),
        teacher: Some("t".into()),
        primitive: Some("p".into()),
        reason: Some("r".into()),
    };
    let empty = EpisodeEvent {
        event: EpisodeEventKind::Stop,
        kind: EpisodeKind::Demonstration,
        goal: None,
        teacher: None,
        primitive: None,
        reason: None,
        ..full.clone()
    };
    check(EPISODE_SCHEMA_JSON, &[full, empty]);
}

#[test]
fn the_validator_catches_drift() {
    // A field the schema does not know, a missing field, a wrong type.
    let schema: Value = serde_json::from_str(TELEOP_SCHEMA_JSON).expect("parses");
    for bad in [
        serde_json::json!({"velocity_mps": 0.0, "turn_radps": 0.0, "velocity_counts": 0, "turn_counts": 0, "source": "x", "extra": 1}),
        serde_json::json!({"velocity_mps": 0.0, "turn_radps": 0.0, "velocity_counts": 0, "turn_counts": 0}),
        serde_json::json!({"velocity_mps": "fast", "turn_radps": 0.0, "velocity_counts": 0, "turn_counts": 0, "source": "x"}),
        serde_json::json!({"velocity_mps": 0.0, "turn_radps": 0.0, "velocity_counts": 40000, "turn_counts": 0, "source": "x"}),
    ] {
        let errors = lfd_testkit::errors(&schema, &bad);
        assert!(!errors.is_empty(), "{bad} passed");
    }
}

#[test]
fn can_frame_spec_is_embedded() {
    assert_eq!(lfd_log::CAN_SCHEMA_TEXT, schema_file("can-frame.md"));
    assert!(lfd_log::CAN_SCHEMA_TEXT.contains(lfd_log::CAN_ENCODING));
    assert_eq!(lfd_log::CAN_RECORD_LEN, 16);
}

#[test]
fn can_error_schema_matches_the_code() {
    use lfd_log::{CAN_ERROR_SCHEMA_JSON, CanErrorRecord};
    use lfd_rmp::ErrorFrame;
    use lfd_rmp::error_frame::{class, controller};
    assert_eq!(CAN_ERROR_SCHEMA_JSON, schema_file("can-error.schema.json"));
    let frame = |class_bits, byte1| ErrorFrame {
        iface: 0,
        time_ns: 1,
        class_bits,
        data: [0, byte1, 0, 0, 0, 0, 0, 255],
    };
    check(
        CAN_ERROR_SCHEMA_JSON,
        &[
            CanErrorRecord::new(0, &frame(class::ALL, 0x7F)),
            CanErrorRecord::new(255, &frame(class::BUS_OFF, 0)),
            CanErrorRecord::new(1, &frame(class::CONTROLLER, controller::TX_PASSIVE)),
            CanErrorRecord::new(0, &frame(0, 0)),
        ],
    );
}
