//! Write every record type, read it back, compare; the `.partial` life
//! cycle; `info` on the result.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{TempDir, meta};
use lfd_log::{
    Direction, EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, LogError, LogMetadata, LogReader,
    LogRecord, LogWriter, StatusRecord, TeleopCommand, WriterOptions, info, partial_path,
};
use lfd_rmp::{
    Attitude, BatteryAndMode, CanFrame, CommandEcho, CuStatus, Displacement, GainSchedule,
    MotorTorque, OperationalMode, Pose2, RobotProfile, StatusCycle, StatusWord1, WheelDisplacement,
    WheelSpeeds,
};

const T0: u64 = 1_700_000_000_000_000_000;

pub fn full_cycle() -> StatusCycle {
    StatusCycle {
        start_time_ns: T0,
        end_time_ns: T0 + 900_000,
        cycle_start: Some([1, 2, 3, 65535]),
        attitude: Some(Attitude {
            pitch_rad: -0.0157,
            pitch_rate_radps: 0.0336,
            roll_rad: -0.0022,
            roll_rate_radps: 0.0201,
        }),
        wheel_speeds: Some(WheelSpeeds {
            left_wheel_mps: 0.0361,
            right_wheel_mps: -0.0422,
            yaw_rate_radps: 0.1678,
            servo_frames: 6356,
        }),
        wheel_displacement: Some(WheelDisplacement {
            left_counts: -506,
            right_counts: 79,
            left_m: -0.0152341,
            right_m: 0.0023784,
        }),
        displacement: Some(Displacement {
            fore_aft_counts: i32::MIN,
            yaw_counts: i32::MAX,
            fore_aft_m: -0.03,
            yaw_rad: -0.0047,
        }),
        motor_torque: Some(MotorTorque {
            left_nm: -0.0064,
            right_nm: 0.1527,
        }),
        battery_and_mode: Some(BatteryAndMode {
            operational_mode: OperationalMode::Other(7),
            gain_schedule: GainSchedule::Heavy,
            ui_battery_v: 9.325,
            powerbase_battery_v: 78.0,
        }),
        command_echo: Some(CommandEcho {
            velocity_counts: -1176,
            turn_counts: 1024,
            velocity_mps: -3.576,
            turn_radps: 2.29,
        }),
        cu_status: Some(CuStatus {
            cu_mode: 1,
            status_word_1: StatusWord1(0x0180),
            status_word_2: 0,
        }),
    }
}

fn expected_records() -> Vec<LogRecord> {
    let frame = |id: u16, bytes: &[u8]| CanFrame::new(u32::from(id), bytes).expect("frame");
    vec![
        LogRecord::Episode {
            time_ns: T0,
            ev: EpisodeEvent {
                event: EpisodeEventKind::Start,
                episode_id: 3,
                kind: EpisodeKind::Demonstration,
                task: "reach_goal".into(),
                goal: Some(Goal {
                    x_m: 2.0,
                    y_m: -1.5,
                    theta_rad: 0.25,
                }),
                teacher: Some("alice".into()),
                primitive: Some("turn_left".into()),
                reason: None,
            },
        },
        LogRecord::Can {
            dir: Direction::Rx,
            iface: 0,
            time_ns: T0 + 1,
            frame: frame(0x402, &[0x00, 0x0C, 0xFF, 0xF2, 0x00, 0x4B, 0x18, 0xD4]),
        },
        LogRecord::Can {
            dir: Direction::Tx,
            iface: 1,
            time_ns: T0 + 2,
            frame: frame(0x413, &[0, 1, 2, 3, 4, 5, 6, 7]),
        },
        LogRecord::Can {
            dir: Direction::Rx,
            iface: 1,
            time_ns: T0 + 3,
            frame: frame(0x7FF, &[]),
        },
        LogRecord::Status {
            time_ns: T0 + 4,
            rec: StatusRecord {
                iface: 1,
                cycle: full_cycle(),
                odom_pose: Pose2 {
                    x_m: 1.0,
                    y_m: 2.0,
                    theta_rad: -7.5,
                },
            },
        },
        LogRecord::Status {
            time_ns: T0 + 5,
            rec: StatusRecord {
                iface: 0,
                cycle: StatusCycle::default(),
                odom_pose: Pose2::default(),
            },
        },
        LogRecord::Teleop {
            time_ns: T0 + 6,
            cmd: TeleopCommand {
                velocity_mps: 0.5,
                turn_radps: -0.25,
                velocity_counts: 164,
                turn_counts: -112,
                source: "bus:0x413".into(),
            },
        },
        LogRecord::Json {
            channel: "/policy/step".into(),
            time_ns: T0 + 7,
            value: serde_json::json!({"z": [1.0, 2.5], "a": [0.1, 0.0], "support_m": 0.3}),
        },
        LogRecord::Json {
            channel: "/recorder/stats".into(),
            time_ns: T0 + 8,
            value: serde_json::json!({"frames": 3, "kernel_drops": 2, "iface": {"can0": {"dropped_cycles": 5}}}),
        },
        LogRecord::Episode {
            time_ns: T0 + 9,
            ev: EpisodeEvent {
                event: EpisodeEventKind::Stop,
                episode_id: 3,
                kind: EpisodeKind::Demonstration,
                task: "reach_goal".into(),
                goal: None,
                teacher: None,
                primitive: None,
                reason: Some("goal_reached".into()),
            },
        },
    ]
}

fn write_all(w: &mut LogWriter<impl std::io::Write + std::io::Seek>, records: &[LogRecord]) {
    for r in records {
        match r {
            LogRecord::Can {
                dir,
                iface,
                time_ns,
                frame,
            } => w.write_can(*dir, *iface, *time_ns, frame),
            LogRecord::Status { time_ns, rec } => w.write_status(*time_ns, rec),
            LogRecord::Teleop { time_ns, cmd } => w.write_teleop(*time_ns, cmd),
            LogRecord::Episode { time_ns, ev } => w.write_episode(*time_ns, ev),
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } => w.write_json(channel, "test.Any", "{}", *time_ns, value),
            other => panic!("not a message: {other:?}"),
        }
        .expect("write");
    }
}

#[test]
fn every_record_type_round_trips() {
    let dir = TempDir::new("round-trip");
    let path = dir.path("run.mcap");
    let mut meta = meta();
    meta.extra.insert("task".into(), "reach_goal".into());
    let mut w = LogWriter::create(&path, &meta, WriterOptions::default()).expect("create");
    assert_eq!(w.add_interface("can0"), 0);
    assert_eq!(w.add_interface("can1"), 1);
    assert_eq!(w.add_interface("can0"), 0);
    assert!(partial_path(&path).exists() && !path.exists());

    let messages = expected_records();
    write_all(&mut w, &messages);
    let bundle: Vec<u8> = (0..=255u8).cycle().take(10_000).collect();
    w.attach("policy.lfdb", "application/x-lfd-bundle", T0 + 10, &bundle)
        .expect("attach");
    let stats: BTreeMap<String, String> = [("kernel_drops".to_string(), "4".to_string())].into();
    w.write_metadata("recorder_stats", stats.clone())
        .expect("meta");
    assert_eq!(w.finish().expect("finish"), path);
    assert!(path.exists() && !partial_path(&path).exists());

    let read: Vec<LogRecord> = LogReader::open(&path)
        .expect("open")
        .map(|r| r.expect("record"))
        .collect();
    let mut got_messages = Vec::new();
    let mut metadata = BTreeMap::new();
    let mut attachments = Vec::new();
    for r in read {
        match r {
            LogRecord::Metadata { name, map } => {
                metadata.insert(name, map);
            }
            LogRecord::Attachment {
                name,
                media_type,
                data,
            } => attachments.push((name, media_type, data)),
            m => got_messages.push(m),
        }
    }
    assert_eq!(got_messages, messages);
    assert_eq!(
        attachments,
        vec![(
            "policy.lfdb".to_string(),
            "application/x-lfd-bundle".to_string(),
            bundle
        )]
    );
    assert_eq!(metadata["recorder_stats"], stats);
    assert_eq!(metadata["lfd.interfaces"]["1"], "can1");
    let back = LogMetadata::from_map(&metadata["lfd"], &path).expect("lfd metadata");
    assert_eq!(back, meta);

    let info = info(&path).expect("info");
    assert!(info.complete, "{info}");
    assert_eq!(info.messages, messages.len() as u64);
    let count = |topic: &str| {
        info.channels
            .iter()
            .find(|c| c.topic == topic)
            .map_or(0, |c| c.messages)
    };
    assert_eq!(count("/can/rx"), 2);
    assert_eq!(count("/can/tx"), 1);
    assert_eq!(count("/rmp/status"), 2);
    assert_eq!(count("/episode"), 2);
    assert_eq!(count("/policy/step"), 1);
    assert_eq!(info.first_time_ns, Some(T0));
    assert_eq!(info.last_time_ns, Some(T0 + 9));
    assert_eq!(info.interfaces[&1], "can1");
    assert_eq!(info.attachments.len(), 1);
    assert_eq!(info.episodes.len(), 1);
    assert_eq!(info.episodes[0].reason.as_deref(), Some("goal_reached"));
    // Metadata wins over the stats channel for the same key.
    assert_eq!(info.drops["kernel_drops"], 4);
    assert_eq!(info.drops["iface.can0.dropped_cycles"], 5);
    let json = serde_json::to_value(&info).expect("json");
    assert_eq!(json["complete"], true);
    let text = info.to_string();
    assert!(
        text.contains("/can/rx") && text.contains("kernel_drops=4"),
        "{text}"
    );
}

#[test]
fn uncompressed_and_in_memory_logs_read_back() {
    let messages = expected_records();
    let opts = WriterOptions {
        compression: false,
        chunk_size_bytes: 64,
        ..WriterOptions::default()
    };
    let mut w = LogWriter::from_writer(
        std::io::Cursor::new(Vec::new()),
        Path::new("mem"),
        &meta(),
        opts,
    )
    .expect("writer");
    write_all(&mut w, &messages);
    let bytes = w.finish_into_inner().expect("finish").into_inner();
    let got: Vec<LogRecord> =
        LogReader::from_reader(std::io::Cursor::new(&bytes), Path::new("mem"))
            .map(|r| r.expect("record"))
            .filter(|r| !matches!(r, LogRecord::Metadata { .. }))
            .collect();
    assert_eq!(got, messages);
}

#[test]
fn a_leftover_partial_is_not_overwritten() {
    let dir = TempDir::new("partial-exists");
    let path = dir.path("run.mcap");
    std::fs::write(partial_path(&path), b"crashed recording").expect("write");
    let e = LogWriter::create(&path, &meta(), WriterOptions::default()).expect_err("must fail");
    assert!(matches!(e, LogError::PartialExists { .. }), "{e}");
    assert!(e.to_string().contains("run.mcap.partial"), "{e}");
    assert_eq!(
        std::fs::read(partial_path(&path)).expect("read"),
        b"crashed recording"
    );
}

#[test]
fn misuse_is_an_error_naming_the_file() {
    let dir = TempDir::new("misuse");
    let path = dir.path("m.mcap");
    let mut w = LogWriter::create(&path, &meta(), WriterOptions::default()).expect("create");
    let e = w
        .write_json("/can/rx", "x", "{}", 0, &1)
        .expect_err("must fail")
        .to_string();
    assert!(e.contains("m.mcap.partial") && e.contains("/can/rx"), "{e}");
    let bad = CanFrame {
        id: 0x800,
        len: 8,
        data: [0; 8],
    };
    assert!(w.write_can(Direction::Rx, 0, 0, &bad).is_err());
    let bad = CanFrame {
        id: 0x100,
        len: 9,
        data: [0; 8],
    };
    assert!(w.write_can(Direction::Rx, 0, 0, &bad).is_err());
    w.finish().expect("finish");
    let e = LogReader::open(&dir.path("missing.mcap"))
        .expect_err("must fail")
        .to_string();
    assert!(e.contains("missing.mcap"), "{e}");
}

#[test]
fn undecodable_messages_are_reported_and_reading_goes_on() {
    // A message on /rmp/status that is not a StatusRecord, between two good
    // frames, written with the raw mcap writer.
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).expect("writer");
    let can_schema = w
        .add_schema(lfd_log::CAN_SCHEMA_NAME, lfd_log::CAN_ENCODING, b"")
        .expect("schema");
    let rx = w
        .add_channel(
            can_schema,
            "/can/rx",
            lfd_log::CAN_ENCODING,
            &BTreeMap::new(),
        )
        .expect("channel");
    let status = w
        .add_channel(0, "/rmp/status", "json", &BTreeMap::new())
        .expect("channel");
    let foreign = w
        .add_channel(0, "/camera", "cdr", &BTreeMap::new())
        .expect("channel");
    let header = |channel_id, t| mcap::records::MessageHeader {
        channel_id,
        sequence: 0,
        log_time: t,
        publish_time: t,
    };
    let rec = lfd_log::encode_can_record(0, &CanFrame::with_data(0x401, [1; 8]));
    w.write_to_known_channel(&header(rx, 1), &rec).expect("w");
    w.write_to_known_channel(&header(status, 2), b"{\"iface\": 1}")
        .expect("w");
    w.write_to_known_channel(&header(rx, 3), &rec[..15])
        .expect("w");
    w.write_to_known_channel(&header(foreign, 4), b"\x00\x01")
        .expect("w");
    w.write_to_known_channel(&header(rx, 5), &rec).expect("w");
    w.finish().expect("finish");
    let bytes = w.into_inner().into_inner();
    let mut reader = LogReader::from_reader(std::io::Cursor::new(&bytes), Path::new("x.mcap"));
    let items: Vec<_> = reader.by_ref().collect();
    assert_eq!(items.len(), 4, "{items:?}");
    assert!(matches!(items[0], Ok(LogRecord::Can { time_ns: 1, .. })));
    let e = items[1].as_ref().expect_err("must fail").to_string();
    assert!(e.contains("x.mcap") && e.contains("/rmp/status"), "{e}");
    assert!(matches!(
        items[2],
        Err(LogError::BadMessage { time_ns: 3, .. })
    ));
    assert!(matches!(items[3], Ok(LogRecord::Can { time_ns: 5, .. })));
    assert_eq!(reader.skipped_messages(), 1);
    // info counts them all.
    let dir = TempDir::new("bad-messages");
    let path = dir.path("x.mcap");
    std::fs::write(&path, &bytes).expect("write");
    let info = info(&path).expect("info");
    assert_eq!((info.messages, info.bad_messages), (5, 2));
    assert!(info.complete);
}

#[test]
fn metadata_profile_survives() {
    let dir = TempDir::new("profile");
    let path = dir.path("p.mcap");
    let mut profile = RobotProfile::rmp100();
    profile.displacement_counts_per_m = 15_000.0;
    profile.name = "my-rmp50".into();
    let meta = LogMetadata::for_this_build(profile.clone());
    LogWriter::create(&path, &meta, WriterOptions::default())
        .expect("create")
        .finish()
        .expect("finish");
    let map = LogReader::open(&path)
        .expect("open")
        .find_map(|r| match r {
            Ok(LogRecord::Metadata { name, map }) if name == "lfd" => Some(map),
            _ => None,
        })
        .expect("lfd metadata");
    assert_eq!(
        LogMetadata::from_map(&map, &path).expect("parse").profile,
        profile
    );
}
