//! The derived Foxglove channels (`lfd_log::foxglove`): what the writer
//! derives from status cycles, 0x413 frames, episode events, run events and
//! CAN error frames; every message valid against Foxglove's own JSON Schemas
//! (`lfd_testkit::foxglove`) and ours; `rebuild_foxglove` on a log written
//! without them gives the messages a live writer writes, and on a log that
//! has them replaces them instead of adding a second copy. (No allocation
//! per status cycle: `foxglove_no_alloc.rs`, a process of its own.)

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use lfd_log::foxglove::{
    self, LOG_TOPIC, POSE_TOPIC, SCENE_TOPIC, SPEEDS_TOPIC, TRANSFORM_TOPIC, Time,
};
use lfd_log::{
    CAN_ERROR_SCHEMA_JSON, CAN_ERROR_SCHEMA_NAME, CAN_ERROR_TOPIC, Direction, EpisodeEvent,
    EpisodeEventKind, EpisodeKind, Goal, LogMetadata, LogReader, LogRecord, LogWriter,
    StatusRecord, WriterOptions, execution,
};
use lfd_rmp::{CanFrame, MotionCounts, Pose2, RobotProfile, StatusCycle, WheelSpeeds};
use lfd_testkit::foxglove::check_foxglove_channels;
use serde_json::{Value, json};

/// 2026-01-01T00:00:00.000000123Z: far above 2^53 ns.
const T0_NS: u64 = 1_767_225_600_000_000_123;
const CYCLE_NS: u64 = 10_000_000;
const CYCLES: u64 = 250;

fn status(k: u64) -> StatusRecord {
    let t = k as f64 * 0.01;
    StatusRecord {
        iface: 0,
        cycle: StatusCycle {
            start_time_ns: T0_NS + k * CYCLE_NS,
            end_time_ns: T0_NS + k * CYCLE_NS + 900_000,
            wheel_speeds: Some(WheelSpeeds {
                left_wheel_mps: 0.4,
                right_wheel_mps: 0.6,
                yaw_rate_radps: 0.2,
                servo_frames: k as u16,
            }),
            ..StatusCycle::default()
        },
        odom_pose: Pose2 {
            x_m: 0.5 * t,
            y_m: 0.1 * t * t,
            theta_rad: 0.2 * t,
        },
    }
}

fn command_frame() -> CanFrame {
    MotionCounts {
        velocity_counts: 160,
        turn_counts: -40,
        config_id: 0,
        config_param: 0,
    }
    .to_frame()
}

fn episode(event: EpisodeEventKind) -> EpisodeEvent {
    EpisodeEvent {
        event,
        episode_id: 3,
        kind: EpisodeKind::Demonstration,
        task: "positioning".into(),
        goal: Some(Goal {
            x_m: 1.5,
            y_m: 0.5,
            theta_rad: 0.7,
        }),
        teacher: Some("alice".into()),
        primitive: None,
        reason: (event == EpisodeEventKind::Stop).then(|| "duration".into()),
    }
}

/// A short log: an episode, status cycles at 100 Hz with a 0x413 from cycle
/// 50 on, a run event and a CAN error record. Returns the log's bytes.
fn write_log(opts: WriterOptions) -> Vec<u8> {
    let meta = LogMetadata::for_this_build(RobotProfile::rmp200());
    let mut w = LogWriter::from_writer(Cursor::new(Vec::new()), Path::new("mem"), &meta, opts)
        .expect("writer");
    let iface = w.add_interface("can0");
    w.write_episode(T0_NS, &episode(EpisodeEventKind::Start))
        .expect("episode");
    for k in 0..CYCLES {
        let t = T0_NS + k * CYCLE_NS;
        let frame = CanFrame::with_data(0x402, k.to_le_bytes());
        w.write_can(Direction::Rx, iface, t, &frame).expect("frame");
        if k >= 50 && k % 3 == 0 {
            w.write_can(Direction::Tx, iface, t + 1, &command_frame())
                .expect("command");
        }
        let rec = status(k);
        w.write_status(rec.cycle.end_time_ns, &rec).expect("status");
        if k == 100 {
            w.write_json(
                execution::RUN_EVENT_TOPIC,
                execution::RUN_EVENT_SCHEMA_NAME,
                execution::RUN_EVENT_SCHEMA_JSON,
                t,
                &json!({"event": "fault", "status_word_1": 4}),
            )
            .expect("run event");
            w.write_json(
                CAN_ERROR_TOPIC,
                CAN_ERROR_SCHEMA_NAME,
                CAN_ERROR_SCHEMA_JSON,
                t,
                &json!({"iface": 0, "class_bits": 4, "classes": ["controller"],
                        "controller": ["rx_warning"], "data": [0, 4, 0, 0, 0, 0, 0, 0]}),
            )
            .expect("can error");
        }
        w.tick(t).expect("tick");
    }
    w.write_episode(T0_NS + CYCLES * CYCLE_NS, &episode(EpisodeEventKind::Stop))
        .expect("episode");
    w.finish_into_inner().expect("finish").into_inner()
}

fn derived(bytes: &[u8]) -> BTreeMap<String, Vec<Value>> {
    check_foxglove_channels(LogReader::from_reader(Cursor::new(bytes), Path::new("mem")))
}

/// Every message of the derived channels with its log time, in log order.
fn derived_with_times(bytes: &[u8]) -> Vec<(String, u64, Value)> {
    LogReader::from_reader(Cursor::new(bytes), Path::new("mem"))
        .filter_map(|r| match r.expect("reads") {
            LogRecord::Json {
                channel,
                time_ns,
                value,
            } if foxglove::is_foxglove_topic(&channel) => Some((channel, time_ns, value)),
            _ => None,
        })
        .collect()
}

#[test]
fn the_writer_derives_every_channel_and_each_message_is_valid() {
    let got = derived(&write_log(WriterOptions::with_foxglove()));
    let count = |t: &str| got.get(t).map_or(0, Vec::len);
    assert_eq!(count(POSE_TOPIC), CYCLES as usize);
    assert_eq!(count(TRANSFORM_TOPIC), CYCLES as usize);
    assert_eq!(count(SPEEDS_TOPIC), CYCLES as usize);
    // Two episode events, the fault, the CAN error.
    assert_eq!(count(LOG_TOPIC), 4);
    let levels: Vec<u64> = got[LOG_TOPIC]
        .iter()
        .map(|m| m["level"].as_u64().expect("level"))
        .collect();
    assert_eq!(levels, [2, 4, 3, 2]);
    assert!(
        got[LOG_TOPIC][0]["message"]
            .as_str()
            .is_some_and(|m| m.contains("episode 3 start") && m.contains("goal x 1.500 m")),
        "{}",
        got[LOG_TOPIC][0]
    );
    // The goal, and the track in one-second pieces (2.5 s of motion).
    let scene = &got[SCENE_TOPIC];
    assert_eq!(scene[0]["entities"][0]["id"], "goal/3");
    assert_eq!(
        scene[0]["entities"][0]["arrows"][0]["pose"]["position"]["x"],
        1.5
    );
    let tracks: Vec<&Value> = scene[1..].iter().map(|s| &s["entities"][0]).collect();
    assert_eq!(tracks.len(), 3, "{scene:?}");
    for (n, t) in tracks.iter().enumerate() {
        assert_eq!(t["id"], format!("track/{n}"));
    }
    // Each piece starts where the last ended.
    for pair in tracks.windows(2) {
        let end = pair[0]["lines"][0]["points"]
            .as_array()
            .expect("points")
            .last()
            .cloned();
        assert_eq!(end.as_ref(), pair[1]["lines"][0]["points"].get(0));
    }

    // Timestamps exact: the first cycle ends at T0 + 0.9 ms.
    let t = &got[POSE_TOPIC][0]["timestamp"];
    assert_eq!(
        (t["sec"].as_u64(), t["nsec"].as_u64()),
        (Some(1_767_225_600), Some(900_123))
    );
    assert_eq!(
        Time::from_ns(T0_NS),
        Time {
            sec: 1_767_225_600,
            nsec: 123
        }
    );

    // Pose and transform agree with /rmp/status.
    let last = status(CYCLES - 1);
    let tf = &got[TRANSFORM_TOPIC][CYCLES as usize - 1];
    assert_eq!(tf["parent_frame_id"], "odom");
    assert_eq!(tf["child_frame_id"], "base_link");
    assert_eq!(tf["translation"]["x"].as_f64(), Some(last.odom_pose.x_m));
    let yaw = 2.0
        * tf["rotation"]["z"]
            .as_f64()
            .expect("z")
            .atan2(tf["rotation"]["w"].as_f64().expect("w"));
    assert!((yaw - last.odom_pose.theta_rad).abs() < 1e-12);

    // Speeds: commanded null until the first 0x413 (cycle 51), then its
    // decoded value; measured from 0x402.
    let sp = &got[SPEEDS_TOPIC];
    assert_eq!(sp[50]["commanded_velocity_mps"], Value::Null);
    let p = RobotProfile::rmp200();
    assert_eq!(
        sp[51]["commanded_velocity_mps"].as_f64(),
        Some(160.0 / p.velocity_command_counts_per_mps)
    );
    assert_eq!(
        sp[51]["commanded_turn_radps"].as_f64(),
        Some(-40.0 / p.turn_command_counts_per_radps)
    );
    assert_eq!(sp[0]["measured_velocity_mps"].as_f64(), Some(0.5));
    assert_eq!(sp[0]["measured_turn_radps"].as_f64(), Some(0.2));
}

#[test]
fn the_channels_are_off_by_default_and_cannot_be_written_by_hand() {
    assert!(derived(&write_log(WriterOptions::default())).is_empty());
    let meta = LogMetadata::for_this_build(RobotProfile::rmp200());
    let mut w = LogWriter::from_writer(
        Cursor::new(Vec::new()),
        Path::new("mem"),
        &meta,
        WriterOptions::with_foxglove(),
    )
    .expect("writer");
    let e = w
        .write_json(POSE_TOPIC, "foxglove.PoseInFrame", "{}", 1, &json!({}))
        .expect_err("a derived channel is refused");
    assert!(e.to_string().contains("derived by the writer"), "{e}");
}

#[test]
fn rebuilding_an_old_log_gives_the_live_messages_and_never_duplicates() {
    let live = write_log(WriterOptions::with_foxglove());
    let old = write_log(WriterOptions::default());
    let rebuild = |bytes: &[u8]| {
        let (report, out) = foxglove::rebuild_foxglove_stream(
            Cursor::new(bytes),
            Path::new("in.mcap"),
            Cursor::new(Vec::new()),
            Path::new("out.mcap"),
        )
        .expect("rebuilds");
        (report, out.into_inner())
    };
    let (report, rebuilt) = rebuild(&old);
    assert_eq!(report.foxglove_messages_replaced, 0);
    assert_eq!(report.messages_dropped, 0);
    assert_eq!(derived_with_times(&rebuilt), derived_with_times(&live));
    // Everything else is copied as it was.
    let others = |bytes: &[u8]| -> Vec<LogRecord> {
        LogReader::from_reader(Cursor::new(bytes), Path::new("mem"))
            .map(|r| r.expect("reads"))
            .filter(|r| !matches!(r, LogRecord::Json { channel, .. } if foxglove::is_foxglove_topic(channel)))
            .collect()
    };
    assert_eq!(others(&rebuilt), others(&old));

    // A log that has the channels: replaced, not added to.
    let (report, again) = rebuild(&live);
    let n_live = derived_with_times(&live).len() as u64;
    assert_eq!(report.foxglove_messages_replaced, n_live);
    assert_eq!(derived_with_times(&again), derived_with_times(&live));
}

#[test]
fn rebuild_refuses_its_input_as_output_and_names_a_missing_input() {
    let dir = lfd_testkit::ScratchDir::new("foxglove-rebuild");
    let log = dir.path("a.mcap");
    std::fs::write(&log, write_log(WriterOptions::default())).expect("write");
    let before = std::fs::read(&log).expect("read");
    let e = foxglove::rebuild_foxglove(&log, &log).expect_err("same file");
    assert!(e.to_string().contains("a.mcap"), "{e}");
    assert_eq!(
        std::fs::read(&log).expect("read"),
        before,
        "input untouched"
    );
    let missing = dir.path("missing.mcap");
    let e = foxglove::rebuild_foxglove(&missing, &dir.path("out.mcap")).expect_err("missing");
    assert!(e.to_string().contains("missing.mcap"), "{e}");
    assert!(!dir.path("out.mcap").exists());
    let out = dir.path("b.mcap");
    let report = foxglove::rebuild_foxglove(&log, &out).expect("rebuilds");
    assert!(report.messages_copied > 0);
    assert_eq!(
        derived(&std::fs::read(&out).expect("out"))[POSE_TOPIC].len(),
        CYCLES as usize
    );
}

/// `deploy/foxglove/lfd-layout.json` names only what the logs carry: each
/// topic is a derived channel, each plotted field a property of its
/// channel's schema, the 3D panel follows base_link, the log panel shows
/// `/foxglove/log`.
#[test]
fn the_shipped_layout_names_only_derived_channels_and_fields() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/foxglove/lfd-layout.json");
    let text = std::fs::read_to_string(&path).expect("layout");
    let layout: Value = serde_json::from_str(&text).expect("layout is JSON");
    let panels = layout["configById"].as_object().expect("panels");
    let schema_of = |topic: &str| -> Value {
        let (_, _, text) = foxglove::CHANNELS
            .iter()
            .find(|(t, _, _)| *t == topic)
            .unwrap_or_else(|| panic!("{topic} is not a derived channel"));
        serde_json::from_str(text).expect("schema")
    };
    let mut plotted = 0;
    for (id, config) in panels {
        if id.starts_with("3D!") {
            assert_eq!(config["followTf"], foxglove::BASE_FRAME);
            for topic in config["topics"].as_object().expect("topics").keys() {
                schema_of(topic);
            }
        } else if id.starts_with("Plot!") {
            for p in config["paths"].as_array().expect("paths") {
                let value = p["value"].as_str().expect("path");
                let (topic, field) = value.split_once('.').expect("topic.field");
                assert!(
                    schema_of(topic)["properties"].get(field).is_some(),
                    "{value}: no such field"
                );
                plotted += 1;
            }
        } else if id.starts_with("RosOut!") {
            assert_eq!(config["topicToRender"], LOG_TOPIC);
        } else {
            panic!("unexpected panel {id}");
        }
    }
    assert_eq!(plotted, 4, "commanded and measured v and omega");
    assert!(text.contains(SPEEDS_TOPIC) && text.contains(SCENE_TOPIC) && text.contains(POSE_TOPIC));
}

/// `/rmp/status` carries its cycle's times as `{sec, nsec}` beside the ns
/// integers (exact in JavaScript), and a record written before them still
/// reads.
#[test]
fn status_records_carry_exact_times_and_old_records_still_read() {
    let rec = status(7);
    let v = serde_json::to_value(&rec).expect("serializes");
    assert_eq!(
        v["start_time"],
        json!({"sec": 1_767_225_600, "nsec": 70_000_123})
    );
    assert_eq!(
        v["end_time"],
        json!({"sec": 1_767_225_600, "nsec": 70_900_123})
    );
    assert_eq!(
        v["cycle"]["end_time_ns"].as_u64(),
        Some(rec.cycle.end_time_ns)
    );
    let errors = lfd_testkit::errors(
        &serde_json::from_str(lfd_log::STATUS_SCHEMA_JSON).expect("schema"),
        &v,
    );
    assert!(errors.is_empty(), "{errors:?}");
    let back: StatusRecord = serde_json::from_value(v.clone()).expect("reads");
    assert_eq!(back, rec);
    let mut old = v;
    let o = old.as_object_mut().expect("object");
    o.remove("start_time");
    o.remove("end_time");
    let back: StatusRecord = serde_json::from_value(old.clone()).expect("an old record reads");
    assert_eq!(back, rec);
    old.as_object_mut()
        .expect("object")
        .insert("extra".into(), json!(1));
    assert!(
        serde_json::from_value::<StatusRecord>(old).is_err(),
        "unknown fields refused"
    );
}

/// The check against Foxglove's schemas has teeth: a pose whose timestamp
/// is an integer of ns (what our other channels write) is refused by
/// Foxglove's `foxglove.PoseInFrame`, ours as written is accepted.
#[test]
fn foxglove_schemas_refuse_an_integer_ns_timestamp() {
    let Some(schemas) = lfd_testkit::foxglove::foxglove_schemas() else {
        return; // the reason is printed; under CI this fails instead
    };
    let pose = &schemas["foxglove.PoseInFrame"];
    let ours = serde_json::to_value(foxglove::pose_in_frame(T0_NS, status(3).odom_pose))
        .expect("serializes");
    assert!(pose.errors(&ours).is_empty(), "{:?}", pose.errors(&ours));
    let mut ns = ours.clone();
    ns["timestamp"] = json!(T0_NS);
    assert!(!pose.errors(&ns).is_empty(), "an integer timestamp passed");
}
