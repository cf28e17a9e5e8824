//! An execution with a teacher's takeover converts with the takeover's
//! steps marked `action_source` = `teleop` and the teacher's commands as
//! their action; the steps before and after stay `policy`.

use std::path::PathBuf;

use lfd_dataset::synthetic::{KinematicRobot, LogRecorder};
use lfd_dataset::{ConvertOptions, SCHEMA_VERSION, convert, read_manifest, read_steps};
use lfd_log::{EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, TeleopCommand};
use lfd_rmp::RobotProfile;

const T0_NS: u64 = 1_700_000_000_000_000_000;
const MS: u64 = 1_000_000;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "lfd-dataset-takeover-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn episode(event: EpisodeEventKind) -> EpisodeEvent {
    EpisodeEvent {
        event,
        episode_id: 0,
        kind: EpisodeKind::Execution,
        task: "positioning".into(),
        goal: Some(Goal {
            x_m: 3.0,
            y_m: 0.0,
            theta_rad: 0.0,
        }),
        teacher: None,
        primitive: None,
        reason: None,
    }
}

/// A 3 s execution: the policy drives at 0.2 m/s, a teacher takes over
/// from 1.0 s to 2.0 s and drives at 0.4 m/s (its `/teleop/command` every
/// 33 ms from 1.02 s), then the policy again.
fn write_log(path: &std::path::Path) {
    let profile = RobotProfile::rmp200();
    let mut rec =
        LogRecorder::create(path, &LogRecorder::metadata(profile.clone(), "test")).expect("log");
    let mut robot = KinematicRobot::new(profile);
    rec.episode(T0_NS, &episode(EpisodeEventKind::Start))
        .expect("start");
    let mut next_step = T0_NS + 33 * MS;
    let mut next_teacher = T0_NS + 1_020 * MS;
    let mut step = 0u64;
    for c in 0..300u64 {
        let t = T0_NS + c * 10 * MS;
        let taken_over = (T0_NS + 1_000 * MS..T0_NS + 2_000 * MS).contains(&t);
        if taken_over && t >= next_teacher {
            let cmd = TeleopCommand {
                velocity_mps: 0.4,
                turn_radps: 0.0,
                velocity_counts: 132,
                turn_counts: 0,
                source: "bus:0x413:can0".into(),
            };
            rec.teleop(t + 500, &cmd).expect("teleop");
            next_teacher += 33 * MS;
        }
        if t >= next_step {
            let mode = if taken_over { "takeover" } else { "drive" };
            let a = if taken_over { 0.4 } else { 0.2 };
            let value = serde_json::json!({
                "step": step, "trigger": "tick", "mode": mode,
                "a": [a, 0.0],
                "support_distance": if taken_over { serde_json::Value::Null } else { serde_json::json!(0.1) },
            });
            rec.policy_step(t + 1_000, &value).expect("step");
            step += 1;
            next_step += 33 * MS;
        }
        let v = if taken_over { 0.4 } else { 0.2 };
        for f in robot.step(v, 0.0, 0.01) {
            rec.frame_rx(t, &f).expect("frame");
        }
    }
    rec.episode(T0_NS + 3_000 * MS, &episode(EpisodeEventKind::Stop))
        .expect("stop");
    rec.finish().expect("finish");
}

#[test]
fn takeover_steps_have_the_teleop_source_and_the_teachers_action() {
    let dir = scratch("convert");
    let log = dir.join("takeover.mcap");
    write_log(&log);
    let out = dir.join("takeover.parquet");
    convert(&ConvertOptions::new(vec![log], "positioning", &out)).expect("converts");
    assert_eq!(
        read_manifest(&out).expect("manifest").schema_version,
        SCHEMA_VERSION
    );
    let (_, rows) = read_steps(&out).expect("reads");
    let source_at = |t_ms: u64| {
        let r = rows
            .iter()
            .find(|r| r.time_ns as u64 >= T0_NS + t_ms * MS)
            .expect("a row");
        (r.action_source.clone(), r.a.clone())
    };
    for t_ms in [100, 500, 950, 2_100, 2_800] {
        let (src, a) = source_at(t_ms);
        assert_eq!(src.as_deref(), Some("policy"), "{t_ms} ms");
        assert!(a.is_some_and(|a| (a[0] - 0.2).abs() < 1e-9), "{t_ms} ms");
    }
    for t_ms in [1_100, 1_500, 1_950] {
        let (src, a) = source_at(t_ms);
        assert_eq!(src.as_deref(), Some("teleop"), "{t_ms} ms");
        assert!(a.is_some_and(|a| (a[0] - 0.4).abs() < 1e-9), "{t_ms} ms");
    }
    let teleop_rows = rows
        .iter()
        .filter(|r| r.action_source.as_deref() == Some("teleop"))
        .count();
    // 1.0 s to 2.0 s at 30 Hz: about 30 rows.
    assert!((28..=32).contains(&teleop_rows), "{teleop_rows}");
    assert!(rows.iter().all(|r| r.episode_kind == "execution"));
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
