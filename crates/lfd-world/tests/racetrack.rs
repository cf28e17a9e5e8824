//! The simplified racetrack world (thesis 7.2; ARCHITECTURE "The racetrack
//! studies: set-up"): the range-finders measure to the inset borders, a
//! programmed driver runs through the runtime's loop on the shipped track,
//! the world stops a run off the track or at the finish line, the metrics
//! score it against the track, and the log replays bit for bit.

use std::sync::Arc;

use lfd_task::racetrack::{RANGE_MAX_M, TRACK_INSET_M};
use lfd_world::racetrack::{CentringDriver, RangeSensor, track_start_pose};
use lfd_world::{EpisodeSpec, PositioningWorld};

fn no_bundle() -> lfd_runtime::BundleFile {
    lfd_runtime::BundleFile {
        bytes: Vec::new(),
        name: "centring.reference".into(),
        sha256: String::new(),
    }
}

fn simplified() -> Arc<lfd_track::Track> {
    Arc::new(lfd_track::shipped::simplified_racetrack().expect("shipped track"))
}

#[test]
fn the_range_finders_see_the_inset_borders_from_the_start() {
    let t = simplified();
    let r = RangeSensor::exact_reading(&t, track_start_pose(&t));
    let half = t.width_m() / 2.0 - TRACK_INSET_M;
    assert!((r.ranges_m[0] - half).abs() < 1e-6, "{r:?}");
    assert!((r.ranges_m[2] - half).abs() < 1e-6, "{r:?}");
    // Ahead: the first straight is 2 m, then a left bend: the centre ray
    // meets the outer (right) border within the finders' reach.
    assert!(r.ranges_m[1] > 2.0 && r.ranges_m[1] < RANGE_MAX_M, "{r:?}");
    assert_eq!(r.centre_sees_right_border, Some(true), "{r:?}");
}

#[test]
fn a_centring_driver_runs_the_track_through_the_runtime_and_the_log_replays() {
    let w = PositioningWorld::racetrack_ranges().expect("world");
    let t = simplified();
    let mut completions = Vec::new();
    let mut finished = 0;
    let mut first_run = None;
    for seed in 0..6u64 {
        let spec = EpisodeSpec::track_execution(seed as u32, Arc::clone(&t), seed);
        let run = w
            .run_execution_with(&spec, CentringDriver::default(), None, &no_bundle())
            .expect("runs");
        let completion = run.metrics.get("completion_percent").expect("completion");
        assert!((0.0..=100.0).contains(&completion), "{completion}");
        let left = run.metrics.get("left_track").expect("left_track");
        // A run ends at the finish line or off the track, not at the 60 s
        // limit, and its score says which.
        assert!(run.duration_s() < 59.0, "{:?}", run.end);
        assert_eq!(
            run.success(),
            left == 0.0 && completion == 100.0,
            "{:?}",
            run.metrics
        );
        finished += usize::from(run.success());
        completions.push(completion);
        // Every step saw five values with both side ranges within the
        // track's width (plus noise).
        for s in &run.steps {
            assert_eq!(s.z.len(), 5);
            assert!(s.z[0] >= 0.0 && s.z[0] <= 1.5 * RANGE_MAX_M);
        }
        if seed == 0 {
            first_run = Some(run);
        }
    }
    eprintln!("centring driver: {finished} of 6 finished, completion {completions:?}");
    // The driver is a check of the world, not a result: it must get round
    // some of the track.
    assert!(completions.iter().all(|c| *c > 5.0), "{completions:?}");

    // A policy of the driver's first run (its actions: the speed and the
    // heading change of each step) runs and its log replays bit for bit,
    // the track and the start pose coming from the log.
    let run = first_run.expect("a run");
    let task = lfd_task::RacetrackRanges::new();
    let mut d = lfd_policy::Dataset::new(5, 2).expect("dims");
    for (i, s) in run.steps.iter().enumerate() {
        let a = [s.a[0], s.a[1] * lfd_task::CONTROL_PERIOD_S];
        d.push(
            lfd_policy::PointMeta::new(i as u64, lfd_policy::SourceKind::Demonstration, "sim"),
            &s.z,
            &a,
        )
        .expect("point");
    }
    let policy = lfd_testkit::bundles::lwr_policy(&task, "lwr", d);
    let bundle =
        lfd_testkit::bundles::bundle_file(&policy, lfd_world::racetrack::TRACK_PROFILE_NAME);
    let spec = EpisodeSpec::track_execution(7, Arc::clone(&t), 7);
    let exec = w.run_execution(&spec, &policy, &bundle).expect("runs");
    assert!(exec.steps.len() > 10, "{} steps", exec.steps.len());
    let log = exec.log.as_ref().expect("log");
    let r = lfd_runtime::replay_reader(&log.bytes[..], std::path::Path::new("track.mcap"))
        .expect("replays");
    assert!(r.is_exact(), "{r:?}");
    eprintln!(
        "policy of one driver run: completion {:?} %",
        exec.metrics.get("completion_percent")
    );
}

#[test]
fn the_world_refuses_track_episodes_elsewhere_and_trackless_ones_here() {
    let w = PositioningWorld::racetrack_ranges().expect("world");
    let goal = lfd_log::Goal {
        x_m: 1.0,
        y_m: 0.0,
        theta_rad: 0.0,
    };
    let e = w
        .run_execution_with(
            &EpisodeSpec::execution(0, goal, 1),
            CentringDriver::default(),
            None,
            &no_bundle(),
        )
        .expect_err("no track");
    assert!(e.to_string().contains("track"), "{e}");
    let p = PositioningWorld::positioning().expect("world");
    let e = p
        .run_execution_with(
            &EpisodeSpec::track_execution(0, simplified(), 1),
            CentringDriver::default(),
            None,
            &no_bundle(),
        )
        .expect_err("a track in the positioning world");
    assert!(e.to_string().contains("track"), "{e}");
}

/// The teacher demonstrates through the teleop keys while the recorder
/// logs what it hears (the range-finders' frames included); the world ends
/// each demonstration at the finish line or off the track; the same spec
/// gives the same log bytes.
#[test]
fn the_track_teacher_demonstrates_through_the_keys_and_the_world_ends_it() {
    use lfd_world::DemonstrationEnd;
    use lfd_world::teachers::track::TrackTeacher;
    let w = PositioningWorld::racetrack_ranges().expect("world");
    let t = simplified();
    let mut ends = std::collections::BTreeMap::<String, usize>::new();
    let mut bytes = Vec::new();
    for seed in 0..6u64 {
        let spec =
            EpisodeSpec::track_demonstration(seed as u32, Arc::clone(&t), seed, "sim-teleop");
        let mut teacher = TrackTeacher::new(
            lfd_world::DemonstrationTeacherConfig::default(),
            &w.config().profile,
            Arc::clone(&t),
            seed,
        )
        .expect("teacher");
        let demo = w.run_demonstration(&spec, &mut teacher).expect("runs");
        assert!(teacher.keys().len() > 3, "{} keys", teacher.keys().len());
        let lfd_world::EpisodeEnd::Demonstration(end) = &demo.end else {
            panic!("{:?}", demo.end);
        };
        let name = match end {
            DemonstrationEnd::TaskEnded { outcome } => outcome.clone(),
            other => format!("{other:?}"),
        };
        *ends.entry(name).or_insert(0) += 1;
        for s in &demo.steps {
            assert_eq!(s.z.len(), 5, "{:?}", s.z);
        }
        let completion = demo.metrics.get("completion_percent").expect("completion");
        eprintln!(
            "demonstration {seed}: {end:?}, {completion:.1} %, {} steps",
            demo.steps.len()
        );
        if seed == 0 {
            bytes = demo.log.expect("log").bytes;
        }
    }
    eprintln!("teacher demonstrations: {ends:?}");
    assert!(
        ends.keys().all(|k| k == "finished" || k == "left_track"),
        "every demonstration ends on the track's terms: {ends:?}"
    );
    let spec = EpisodeSpec::track_demonstration(0, Arc::clone(&t), 0, "sim-teleop");
    let mut teacher = TrackTeacher::new(
        lfd_world::DemonstrationTeacherConfig::default(),
        &w.config().profile,
        Arc::clone(&t),
        0,
    )
    .expect("teacher");
    let again = w.run_demonstration(&spec, &mut teacher).expect("runs");
    assert_eq!(again.log.expect("log").bytes, bytes, "deterministic");
}

/// The chapter 6 racetrack world (thesis 6.2.1.1): the track teacher
/// drives each primitive's subset and the full thesis racetrack through
/// the keys with the camera on the bus; every step's observation is the
/// speeds and the camera's cubic, which follows the track (non-zero until
/// the track's end is close, and bending the way the subset turns); the
/// world ends each run at the finish line.
#[test]
fn the_camera_world_demonstrates_the_primitives_and_the_full_track() {
    use lfd_world::DemonstrationEnd;
    use lfd_world::teachers::track::TrackTeacher;
    let w = PositioningWorld::racetrack_camera().expect("world");
    let mut tracks: Vec<Arc<lfd_track::Track>> = (0..3)
        .map(|k| {
            Arc::new(
                lfd_track::shipped::thesis_primitive_track(k)
                    .expect("three")
                    .expect("section"),
            )
        })
        .collect();
    tracks.push(Arc::new(
        lfd_track::shipped::thesis_racetrack().expect("shipped"),
    ));
    for (k, t) in tracks.iter().enumerate() {
        let spec = EpisodeSpec::track_demonstration(k as u32, Arc::clone(t), 7, "sim-teleop");
        let mut teacher = TrackTeacher::new(
            lfd_world::DemonstrationTeacherConfig::default(),
            &w.config().profile,
            Arc::clone(t),
            7,
        )
        .expect("teacher");
        let demo = w.run_demonstration(&spec, &mut teacher).expect("runs");
        let lfd_world::EpisodeEnd::Demonstration(DemonstrationEnd::TaskEnded { outcome }) =
            &demo.end
        else {
            panic!("{}: {:?}", t.name(), demo.end);
        };
        let completion = demo.metrics.get("completion_percent").expect("completion");
        eprintln!(
            "{}: {outcome}, {completion:.1} %, {} steps",
            t.name(),
            demo.steps.len()
        );
        assert_eq!(outcome, "finished", "{}", t.name());
        assert!(demo.steps.iter().all(|s| s.z.len() == 6));
        let zero: Vec<usize> = (0..demo.steps.len())
            .filter(|&i| demo.steps[i].z[2..].iter().all(|c| *c == 0.0))
            .collect();
        // Only at the very end of an open track is there nothing in view.
        assert!(
            zero.iter().all(|&i| i + 15 >= demo.steps.len()),
            "{}: zero cubic at {zero:?}",
            t.name()
        );
        // Mean curvature term over the run: a right turn bends right
        // (negative), a left one left.
        let c2: f64 = demo.steps.iter().map(|s| s.z[4]).sum::<f64>() / demo.steps.len() as f64;
        match k {
            0 => assert!(c2 < 0.0, "right: {c2}"),
            2 => assert!(c2 > 0.0, "left: {c2}"),
            _ => {}
        }
    }
}
