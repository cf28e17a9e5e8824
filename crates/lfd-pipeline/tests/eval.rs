//! `lfd eval` runs the bundle's task's world: a trajectory-following bundle
//! runs along the study's sinusoid and reports precision and point turns; a
//! positioning bundle reports neither; a task with no world is refused with
//! the bundle's name and the tasks that have one.

use lfd_pipeline::eval::{TestSet, check_world_for, eval_bundle};
use lfd_pipeline::sim::WorldSettings;
use lfd_policy::{Dataset, PointMeta, SourceKind};
use lfd_task::{BallInterception, Task, Trajectory, TrajectoryFollowing};
use lfd_testkit::ScratchDir;
use lfd_testkit::bundles::{bundle_bytes, lwr_policy, synthetic_positioning_policy};
use lfd_world::{
    DemonstrationTeacherConfig, EpisodeSpec, PositioningWorld, SubgoalTeacher, study_subgoals,
};

/// A trajectory-following policy fitted on one subgoal demonstration.
fn trajectory_bundle() -> Vec<u8> {
    let world = PositioningWorld::trajectory_following().expect("world");
    let spec =
        EpisodeSpec::trajectory_demonstration(0, Trajectory::study_sinusoid(), 11, "sim-subgoal");
    let mut teacher = SubgoalTeacher::new(
        DemonstrationTeacherConfig::default(),
        &world.config().profile,
        &study_subgoals(),
        12,
    )
    .expect("teacher");
    let demo = world.run_demonstration(&spec, &mut teacher).expect("runs");
    let mut d = Dataset::new(3, 2).expect("dims");
    for (i, s) in demo.steps.iter().enumerate() {
        d.push(
            PointMeta::new(i as u64, SourceKind::Demonstration, "sim-subgoal"),
            &s.z,
            &s.a,
        )
        .expect("point");
    }
    let policy = lwr_policy(&TrajectoryFollowing::new(), "demonstration", d);
    bundle_bytes(&policy, "rmp200")
}

fn settings(task: &str) -> WorldSettings {
    WorldSettings {
        task: task.to_owned(),
        ..WorldSettings::default()
    }
}

fn test_set(seed: u64, goals: usize) -> TestSet {
    TestSet {
        goals,
        ..TestSet::positioning(seed)
    }
}

#[test]
fn a_trajectory_bundle_runs_along_the_sinusoid_with_the_studys_figures() {
    let dir = ScratchDir::new("eval-trajectory");
    let bundle = dir.path("trajectory.lfdb");
    std::fs::write(&bundle, trajectory_bundle()).expect("write");
    check_world_for(&bundle, &WorldSettings::for_task(TrajectoryFollowing::NAME))
        .expect("has a world");
    let r = eval_bundle(
        &bundle,
        &settings(TrajectoryFollowing::NAME),
        &test_set(3, 3),
        2,
        None,
    )
    .expect("evaluates");
    assert_eq!(r.episodes.len(), 3);
    let end = Trajectory::study_sinusoid().end();
    let end = (end.x, end.y);
    for e in &r.episodes {
        // Every run's goal is the path's end; its figures are finite.
        assert_eq!((e.goal.x_m, e.goal.y_m), end, "{e:?}");
        let p = e.precision_m2.expect("precision");
        assert!(p.is_finite() && p >= 0.0, "{p}");
        assert!(e.point_turns.is_some());
    }
    let s = &r.summary;
    let mean = r
        .episodes
        .iter()
        .filter_map(|e| e.precision_m2)
        .sum::<f64>()
        / 3.0;
    assert!((s.mean_precision_m2.expect("mean precision") - mean).abs() < 1e-12);
    assert!(s.mean_point_turns.is_some());
    // Runs differ by their noise seeds only; the same seed gives the same.
    let again = eval_bundle(
        &bundle,
        &settings(TrajectoryFollowing::NAME),
        &test_set(3, 3),
        1,
        None,
    )
    .expect("evaluates");
    assert_eq!(
        serde_json::to_string(&r.summary).expect("json"),
        serde_json::to_string(&again.summary).expect("json")
    );
    let text = r.to_string();
    assert!(text.contains("along the sinusoid"), "{text}");
}

#[test]
fn a_positioning_evaluation_reports_no_trajectory_figures() {
    let dir = ScratchDir::new("eval-positioning");
    let bundle = dir.path("positioning.lfdb");
    std::fs::write(
        &bundle,
        bundle_bytes(&synthetic_positioning_policy(60, 1), "rmp200"),
    )
    .expect("write");
    let r = eval_bundle(&bundle, &settings("positioning"), &test_set(3, 2), 1, None)
        .expect("evaluates");
    assert!(r.episodes.iter().all(|e| e.precision_m2.is_none()));
    assert!(r.summary.mean_precision_m2.is_none());
    let json = serde_json::to_string(&r).expect("json");
    assert!(!json.contains("precision"), "{json}");
    assert!(!r.to_string().contains("sinusoid"));
}

#[test]
fn every_task_has_a_world_and_a_ball_bundle_evaluates_on_seeded_starts() {
    let dir = ScratchDir::new("eval-ball");
    for task in lfd_task::TASK_NAMES {
        if task == lfd_task::RacetrackRanges::NAME || task == lfd_task::RacetrackCamera::NAME {
            // A racetrack world needs a track file, which these settings
            // do not name: refused, naming the bundle, the task, why and
            // the tasks it runs.
            let e = check_world_for(&dir.path("any.lfdb"), &WorldSettings::for_task(task))
                .expect_err("no track")
                .to_string();
            assert!(
                e.contains("any.lfdb")
                    && e.contains(task)
                    && e.contains("track file")
                    && e.contains("ball-interception"),
                "{e}"
            );
            continue;
        }
        check_world_for(&dir.path("any.lfdb"), &WorldSettings::for_task(task)).expect("a world");
    }
    let task = BallInterception::new();
    let mut d = Dataset::new(task.obs_dim(), 2).expect("dims");
    for i in 0..40u64 {
        let f = i as f64;
        let z = [
            f * 0.1,
            1.0 - f * 0.02,
            0.3,
            0.1 * (f * 0.7).sin(),
            0.2,
            0.0,
        ];
        d.push(
            PointMeta::new(i, SourceKind::Demonstration, "sim"),
            &z,
            &[0.01 * (f * 0.3).cos(), 0.02],
        )
        .expect("point");
    }
    let policy = lwr_policy(&task, "demonstration", d);
    let bundle = dir.path("ball.lfdb");
    std::fs::write(&bundle, bundle_bytes(&policy, "ball-sim")).expect("write");
    let world = lfd_pipeline::sim::WorldSettings::for_task(BallInterception::NAME);
    assert_eq!(
        (world.profile.as_str(), world.noise_level),
        ("ball-sim", 0.0)
    );
    let mut test = TestSet::positioning(7);
    test.goals = 6;
    let a = eval_bundle(&bundle, &world, &test, 2, None).expect("evaluates");
    let b = eval_bundle(&bundle, &world, &test, 1, None).expect("evaluates");
    assert_eq!(a.episodes, b.episodes, "threads change nothing");
    assert_eq!(a.summary.episodes, 6);
    for e in &a.episodes {
        let d = e.min_ball_distance_m.expect("closest approach");
        assert_eq!(e.position_error_m, d);
        assert!(e.execution_time_s.is_some());
        assert_eq!(e.success, d < 0.01);
    }
    assert!(a.summary.mean_min_ball_distance_m.is_some());
    let text = a.to_string();
    assert!(text.contains("interceptions"), "{text}");
    // Another seed draws other starts.
    test.seed = 8;
    let c = eval_bundle(&bundle, &world, &test, 2, None).expect("evaluates");
    assert_ne!(
        c.episodes.iter().map(|e| e.goal).collect::<Vec<_>>(),
        a.episodes.iter().map(|e| e.goal).collect::<Vec<_>>()
    );
}

/// A racetrack bundle evaluates on a track file: its runs drive the track
/// from its start on the `track-sim` robot with the thesis's noise, and the
/// report gives the percent of the track completed and the mean speed; the
/// same on 1 and 2 threads. Without a track, or with a broken one, it is
/// refused naming why; a positioning world refuses a track.
#[test]
fn a_racetrack_bundle_evaluates_on_a_track_file() {
    use lfd_world::racetrack::CentringDriver;
    let dir = ScratchDir::new("eval-track");
    let track_file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tracks/simplified-racetrack.toml")
        .display()
        .to_string();
    let world_settings = WorldSettings {
        track: Some(track_file.clone()),
        ..WorldSettings::for_task(lfd_task::RacetrackRanges::NAME)
    };
    assert_eq!(world_settings.profile, "track-sim");
    let world = world_settings.world().expect("world");
    let track = std::sync::Arc::clone(world.track().expect("its track"));
    // A policy of one run of a programmed driver (its actions: speed and
    // heading change per step).
    let run = world
        .run_execution_with(
            &EpisodeSpec::track_execution(0, track, 3),
            CentringDriver::default(),
            None,
            &lfd_runtime::BundleFile {
                bytes: Vec::new(),
                name: "centring.reference".into(),
                sha256: String::new(),
            },
        )
        .expect("runs");
    let mut d = Dataset::new(5, 2).expect("dims");
    for (i, s) in run.steps.iter().enumerate() {
        d.push(
            PointMeta::new(i as u64, SourceKind::Demonstration, "sim"),
            &s.z,
            &[s.a[0], s.a[1] * lfd_task::CONTROL_PERIOD_S],
        )
        .expect("point");
    }
    let policy = lwr_policy(&lfd_task::RacetrackRanges::new(), "demonstration", d);
    let bundle = dir.path("track.lfdb");
    std::fs::write(&bundle, bundle_bytes(&policy, "track-sim")).expect("write");
    let mut test = TestSet::positioning(9);
    test.goals = 3;
    let a = eval_bundle(&bundle, &world_settings, &test, 2, None).expect("evaluates");
    let b = eval_bundle(&bundle, &world_settings, &test, 1, None).expect("evaluates");
    assert_eq!(a.episodes, b.episodes, "threads change nothing");
    for e in &a.episodes {
        let c = e.completion_percent.expect("completion");
        assert!((0.0..=100.0).contains(&c), "{c}");
        assert!(e.mean_speed_mps.is_some_and(|v| v > 0.0));
        assert_eq!(e.success, c == 100.0);
    }
    assert!(a.summary.mean_completion_percent.is_some());
    let text = a.to_string();
    assert!(text.contains("track completed"), "{text}");
    eprintln!("{text}");
    // No track file: refused, saying how to give one.
    let e = check_world_for(
        &bundle,
        &WorldSettings::for_task(lfd_task::RacetrackRanges::NAME),
    )
    .expect_err("no track")
    .to_string();
    assert!(
        e.contains("--track FILE") && e.contains("track.lfdb"),
        "{e}"
    );
    // A broken track file: refused naming it.
    let broken = dir.path("broken.toml");
    std::fs::write(&broken, "version = 1\nname = \"x\"\n").expect("write");
    let e = WorldSettings {
        track: Some(broken.display().to_string()),
        ..world_settings.clone()
    }
    .world()
    .expect_err("broken")
    .to_string();
    assert!(e.contains("broken.toml"), "{e}");
    // A positioning world has no track.
    let e = WorldSettings {
        track: Some(track_file),
        ..WorldSettings::for_task("positioning")
    }
    .world()
    .expect_err("no track in positioning")
    .to_string();
    assert!(e.contains("racetrack"), "{e}");
}
