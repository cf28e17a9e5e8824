//! The simulator's logs carry the Foxglove channels (`lfd_log::foxglove`)
//! as `lfd-record` and `lfd-run` write them: a simulated demonstration
//! (the world's recorder, `simlog.rs`) and a simulated execution (the
//! runtime's loop), every message valid against Foxglove's own schemas
//! (`lfd_testkit::foxglove`), one pose, transform and speeds record per
//! status cycle, the goal, the episode's events; and `lfd log foxglove` on
//! such a log rebuilds exactly the messages it carries.

mod support;

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use lfd_log::foxglove::{
    LOG_TOPIC, POSE_TOPIC, SCENE_TOPIC, SPEEDS_TOPIC, TRANSFORM_TOPIC, rebuild_foxglove_stream,
};
use lfd_log::{LogReader, LogRecord};
use lfd_testkit::foxglove::check_foxglove_channels;
use lfd_world::{
    DEMONSTRATION_GOALS, DemonstrationTeacher, DemonstrationTeacherConfig, EpisodeSpec,
    PositioningWorld, SubgoalTeacher, study_subgoals,
};
use serde_json::Value;

fn derived(bytes: &[u8]) -> BTreeMap<String, Vec<Value>> {
    check_foxglove_channels(LogReader::from_reader(Cursor::new(bytes), Path::new("sim")))
}

fn status_count(bytes: &[u8]) -> usize {
    LogReader::from_reader(Cursor::new(bytes), Path::new("sim"))
        .filter(|r| matches!(r, Ok(LogRecord::Status { rec, .. }) if rec.iface == 0))
        .count()
}

/// What every simulated log must show, and that a rebuild gives the same.
fn check_log(bytes: &[u8], kind: &str) -> BTreeMap<String, Vec<Value>> {
    check_log_of(bytes, kind, "positioning")
}

/// [`check_log`] for a log of `task`.
fn check_log_of(bytes: &[u8], kind: &str, task: &str) -> BTreeMap<String, Vec<Value>> {
    let got = derived(bytes);
    let n = status_count(bytes);
    assert!(n > 100, "{kind}: {n} status cycles");
    for topic in [POSE_TOPIC, TRANSFORM_TOPIC, SPEEDS_TOPIC] {
        assert_eq!(got[topic].len(), n, "{kind}: {topic}");
    }
    let scene = &got[SCENE_TOPIC];
    assert!(
        scene[0]["entities"][0]["id"]
            .as_str()
            .is_some_and(|id| id.starts_with("goal/")),
        "{kind}: {}",
        scene[0]
    );
    assert!(scene.len() > 1, "{kind}: no track");
    let logs = &got[LOG_TOPIC];
    assert!(
        logs[0]["message"]
            .as_str()
            .is_some_and(|m| m.contains(&format!("start: {kind} of {task}"))),
        "{kind}: {logs:?}"
    );
    // Commanded speeds appear once the first 0x413 is on the bus.
    assert!(
        got[SPEEDS_TOPIC].iter().any(|s| s["commanded_velocity_mps"]
            .as_f64()
            .is_some_and(|v| v != 0.0)),
        "{kind}: never commanded"
    );
    let (_, rebuilt) = rebuild_foxglove_stream(
        Cursor::new(bytes),
        Path::new("in"),
        Cursor::new(Vec::new()),
        Path::new("out"),
    )
    .expect("rebuilds");
    assert_eq!(derived(&rebuilt.into_inner()), got, "{kind}: rebuild");
    got
}

#[test]
fn a_simulated_demonstration_log_carries_the_foxglove_channels() {
    let world = PositioningWorld::positioning().expect("world");
    let spec = EpisodeSpec::demonstration(3, DEMONSTRATION_GOALS[1], 5, "sim-teleop");
    let mut teacher = DemonstrationTeacher::new(
        DemonstrationTeacherConfig::default(),
        &world.config().profile,
        6,
    )
    .expect("teacher");
    let demo = world.run_demonstration(&spec, &mut teacher).expect("runs");
    let log = demo.log.as_ref().expect("log");
    check_log(&log.bytes, "demonstration");
}

#[test]
fn a_simulated_execution_log_carries_the_foxglove_channels() {
    let world = PositioningWorld::positioning().expect("world");
    let demos = support::demonstrations(&world, &DEMONSTRATION_GOALS[..2], 9);
    let policy = support::fit(support::dataset(&demos));
    let bundle = support::bundle(&policy);
    let spec = EpisodeSpec::execution(40, DEMONSTRATION_GOALS[0], 3);
    let exec = world.run_execution(&spec, &policy, &bundle).expect("runs");
    let log = exec.log.as_ref().expect("log");
    let got = check_log(&log.bytes, "execution");
    // The run's end is a run event, logged beside the episode's stop.
    assert!(
        got[LOG_TOPIC].iter().any(|m| m["name"] == "/run/event"),
        "{:?}",
        got[LOG_TOPIC]
    );
}

#[test]
fn a_trajectory_demonstration_log_carries_the_foxglove_channels() {
    let world = PositioningWorld::trajectory_following().expect("world");
    let path = lfd_task::Trajectory::study_sinusoid();
    let spec = EpisodeSpec::trajectory_demonstration(4, path, 5, "sim-subgoal");
    let mut teacher = SubgoalTeacher::new(
        DemonstrationTeacherConfig::default(),
        &world.config().profile,
        &study_subgoals(),
        6,
    )
    .expect("teacher");
    let demo = world.run_demonstration(&spec, &mut teacher).expect("runs");
    let log = demo.log.as_ref().expect("log");
    // Valid channels, the goal entity (the path's end), the track, and the
    // start line naming the task.
    check_log_of(&log.bytes, "demonstration", "trajectory-following");
}
