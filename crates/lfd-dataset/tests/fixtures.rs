//! The committed generator of `fixtures/logs/`, `fixtures/datasets/` and
//! `schemas/dataset-steps.*`, and the tests that they are fresh and say what
//! their expectations say.
//!
//! Regenerate with `LFD_UPDATE_FIXTURES=1 cargo test -p lfd-dataset --test fixtures`.
//!
//! The logs are recorded as `lfd-record` would record them: the simulated
//! RMP (`lfd-rmp-sim`, seeded noise) runs in process at 100 Hz, a scripted
//! teacher drives it through `lfd-rmp`'s `IncrementalTeleop` with 0x413
//! frames at 20 Hz (seen on `/can/rx` and logged as `/teleop/command`), and
//! every status frame goes to `/can/rx` with its cycle on `/rmp/status`. The
//! execution log stands a go-to-goal controller in for the runtime: it sends
//! 0x413 on `/can/tx` at 30 Hz and logs `/policy/step`.

use std::path::{Path, PathBuf};

use lfd_dataset::synthetic::LogRecorder;
use lfd_dataset::{
    ConversionReport, ConvertOptions, convert, read_steps, schema_json, schema_markdown,
};
use lfd_log::{EpisodeEvent, EpisodeEventKind, EpisodeKind, Goal, LogReader, LogRecord};
use lfd_rmp::{
    IncrementalTeleop, MotionCommand, RobotProfile, TeleopIncrements, TeleopScript, encode_motion,
};
use lfd_rmp_sim::{NoiseConfig, PlantConfig, RmpPlant};
use lfd_task::{RobotState, TaskContext, task_by_name};

const START_NS: u64 = 1_767_225_600_000_000_000; // 2026-01-01T00:00:00Z
const CYCLE_NS: u64 = 10_000_000;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

struct Episode {
    id: u32,
    start_s: f64,
    stop_s: f64,
    goal: Goal,
    script: &'static str,
    primitive: Option<&'static str>,
}

const DEMO_EPISODES: [Episode; 2] = [
    Episode {
        id: 0,
        start_s: 0.5,
        stop_s: 6.5,
        goal: Goal {
            x_m: 1.6,
            y_m: 0.6,
            theta_rad: 0.6,
        },
        script: "0.0 key up\n0.3 key up\n0.6 key up\n0.9 key up\n1.5 key left\n3.0 key right\n\
                 4.0 key down\n4.5 key down\n5.0 key space\n",
        primitive: Some("left"),
    },
    Episode {
        id: 1,
        start_s: 7.5,
        stop_s: 13.5,
        goal: Goal {
            x_m: 2.6,
            y_m: -0.2,
            theta_rad: -0.8,
        },
        script: "0.0 key up\n0.4 key up\n0.8 key up\n1.2 key right\n2.5 key left\n3.5 set 0.25 -0.2\n\
                 5.2 key space\n",
        primitive: Some("right"),
    },
];

/// A bus outage in the demonstration log (s): the recorder receives nothing.
const DEMO_OUTAGE_S: (f64, f64) = (10.0, 10.3);

fn event(
    kind: EpisodeKind,
    ev: EpisodeEventKind,
    e: &Episode,
    teacher: Option<&str>,
) -> EpisodeEvent {
    EpisodeEvent {
        event: ev,
        episode_id: e.id,
        kind,
        task: "positioning".into(),
        goal: (ev == EpisodeEventKind::Start).then_some(e.goal),
        teacher: teacher.map(str::to_string),
        primitive: e.primitive.map(str::to_string),
        reason: (ev == EpisodeEventKind::Stop).then(|| "teacher stopped".to_string()),
    }
}

fn secs_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

fn plant(seed: u64) -> RmpPlant {
    // Slip and sensor noise as the fixtures were made (no rotational drift).
    let mut cfg = PlantConfig::new(RobotProfile::rmp200(), seed)
        .with_noise(NoiseConfig::level(1.0).without_rotational_drift());
    cfg.ui_heartbeat = true;
    RmpPlant::new(cfg).expect("plant")
}

fn record_cycle(rec: &mut LogRecorder, plant: &mut RmpPlant, t_ns: u64, record: bool) {
    let frames = plant.cycle();
    if record {
        for (i, f) in frames.as_slice().iter().enumerate() {
            rec.frame_rx(t_ns + 200_000 + i as u64 * 100_000, f)
                .expect("frame");
        }
    }
}

fn write_demo_log(path: &Path) {
    let profile = RobotProfile::rmp200();
    let mut rec =
        LogRecorder::create(path, &LogRecorder::metadata(profile.clone(), "fixture")).expect("log");
    let mut plant = plant(7);
    let total_cycles = 1_400;
    let mut active: Option<(usize, IncrementalTeleop, TeleopScript, usize)> = None;
    for c in 0..total_cycles {
        let t_ns = START_NS + c * CYCLE_NS;
        let t_s = c as f64 * 0.01;
        for (i, e) in DEMO_EPISODES.iter().enumerate() {
            if secs_ns(e.start_s) == c * CYCLE_NS {
                rec.episode(
                    t_ns,
                    &event(
                        EpisodeKind::Demonstration,
                        EpisodeEventKind::Start,
                        e,
                        Some("fixture-teacher"),
                    ),
                )
                .expect("start");
                let teleop = IncrementalTeleop::for_profile(&profile, TeleopIncrements::default())
                    .expect("teleop");
                let script = TeleopScript::parse(e.script, "fixture script").expect("script");
                active = Some((i, teleop, script, 0));
            }
            if secs_ns(e.stop_s) == c * CYCLE_NS {
                rec.episode(
                    t_ns,
                    &event(
                        EpisodeKind::Demonstration,
                        EpisodeEventKind::Stop,
                        e,
                        Some("fixture-teacher"),
                    ),
                )
                .expect("stop");
                active = None;
            }
        }
        // The teacher's keyboard sends the setpoint every 50 ms.
        if let Some((i, teleop, script, cursor)) = active.as_mut()
            && c % 5 == 0
        {
            let elapsed = t_ns - START_NS - secs_ns(DEMO_EPISODES[*i].start_s);
            for ev in script.due(cursor, elapsed) {
                teleop.apply(ev.input);
            }
            let frame = encode_motion(teleop.setpoint(), &profile);
            plant.handle_frame(&frame);
            if !(t_s >= DEMO_OUTAGE_S.0 && t_s < DEMO_OUTAGE_S.1) {
                rec.frame_rx(t_ns + 50_000, &frame).expect("0x413");
            }
        }
        let record = !(t_s >= DEMO_OUTAGE_S.0 && t_s < DEMO_OUTAGE_S.1);
        record_cycle(&mut rec, &mut plant, t_ns, record);
    }
    rec.finish().expect("finish");
}

fn write_exec_log(path: &Path) {
    let profile = RobotProfile::rmp200();
    let mut rec =
        LogRecorder::create(path, &LogRecorder::metadata(profile.clone(), "fixture")).expect("log");
    let mut plant = plant(11);
    let task = task_by_name("positioning").expect("task");
    let e = Episode {
        id: 0,
        start_s: 0.5,
        stop_s: 7.5,
        goal: Goal {
            x_m: 1.2,
            y_m: 0.5,
            theta_rad: 0.4,
        },
        script: "",
        primitive: None,
    };
    let ctx = TaskContext::goal_pose(e.goal.x_m, e.goal.y_m, e.goal.theta_rad);
    let mut step = 0u64;
    for c in 0..800u64 {
        let t_ns = START_NS + c * CYCLE_NS;
        if secs_ns(e.start_s) == c * CYCLE_NS {
            rec.episode(
                t_ns,
                &event(EpisodeKind::Execution, EpisodeEventKind::Start, &e, None),
            )
            .expect("start");
        }
        if secs_ns(e.stop_s) == c * CYCLE_NS {
            rec.episode(
                t_ns,
                &event(EpisodeKind::Execution, EpisodeEventKind::Stop, &e, None),
            )
            .expect("stop");
        }
        let in_episode = c * CYCLE_NS >= secs_ns(e.start_s) && c * CYCLE_NS < secs_ns(e.stop_s);
        // A 30 Hz runtime: a step whenever its period has come round.
        let elapsed_ns = (c * CYCLE_NS).saturating_sub(secs_ns(e.start_s));
        if in_episode && elapsed_ns >= step * 1_000_000_000 / 30 {
            let pose = plant.true_pose();
            let state = RobotState::from_pose(pose.x_m, pose.y_m, pose.theta_rad, 0.0, 0.0);
            let z = task.observation(&state, &ctx).expect("z");
            let (dx, dy) = (e.goal.x_m - pose.x_m, e.goal.y_m - pose.y_m);
            let dist = dx.hypot(dy);
            let bearing = lfd_task::angle_difference(dy.atan2(dx), pose.theta_rad);
            let v = (0.8 * dist).min(0.5) * bearing.cos().max(0.0);
            let w = (1.5 * bearing).clamp(-1.0, 1.0);
            let frame = encode_motion(
                MotionCommand {
                    velocity_mps: v,
                    turn_radps: w,
                },
                &profile,
            );
            plant.handle_frame(&frame);
            rec.frame_tx(t_ns + 20_000, &frame).expect("tx");
            let support = 0.02 + 0.01 * (step % 7) as f64;
            let value = serde_json::json!({
                "step": step,
                "z": z,
                "a": [v, w],
                "support_distance": support,
                "predicting_point_id": (step * 37) % 900,
                "predicting_sq_distance": support * support,
                "predicting_critique_scale": 1.0 + 0.1 * (step % 3) as f64,
                "sub_policy": if w >= 0.0 { "left" } else { "right" },
                "selection_probability": 1.0,
                "support_class": if support < 0.05 { "black" } else { "dark_blue" },
            });
            rec.policy_step(t_ns + 30_000, &value).expect("policy step");
            step += 1;
        }
        record_cycle(&mut rec, &mut plant, t_ns, true);
    }
    rec.finish().expect("finish");
}

/// Makes every generated file under `root` (same layout as the repository);
/// returns their paths relative to `root`.
fn generate(root: &Path) -> Vec<PathBuf> {
    let logs = root.join("fixtures/logs");
    let datasets = root.join("fixtures/datasets");
    let schemas = root.join("schemas");
    for d in [&logs, &datasets, &schemas] {
        std::fs::create_dir_all(d).expect("dirs");
    }
    let mut out = Vec::new();
    write_demo_log(&logs.join("demo-positioning.mcap"));
    write_exec_log(&logs.join("exec-positioning.mcap"));
    for name in ["demo-positioning", "exec-positioning"] {
        let log = logs.join(format!("{name}.mcap"));
        let parquet = datasets.join(format!("{name}.parquet"));
        let mut report =
            convert(&ConvertOptions::new(vec![log], "positioning", &parquet)).expect("convert");
        normalize(&mut report);
        write(
            &datasets.join(format!("{name}.report.json")),
            format!("{}\n", report.to_json()).as_bytes(),
        );
        write(
            &datasets.join(format!("{name}.report.txt")),
            report.to_string().as_bytes(),
        );
        for p in [
            format!("fixtures/logs/{name}.mcap"),
            format!("fixtures/datasets/{name}.parquet"),
            format!("fixtures/datasets/{name}.report.json"),
            format!("fixtures/datasets/{name}.report.txt"),
        ] {
            out.push(PathBuf::from(p));
        }
    }
    write(
        &schemas.join("dataset-steps.json"),
        schema_json().as_bytes(),
    );
    write(
        &schemas.join("dataset-steps.md"),
        schema_markdown().as_bytes(),
    );
    out.push("schemas/dataset-steps.json".into());
    out.push("schemas/dataset-steps.md".into());
    out
}

/// Paths in reports are where the generator ran: keep the file names.
fn normalize(report: &mut ConversionReport) {
    let name = |p: &str| {
        Path::new(p)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    report.output = name(&report.output);
    for i in &mut report.inputs {
        i.path = name(&i.path);
    }
}

fn write(path: &Path, bytes: &[u8]) {
    let tmp = path.with_extension("tmp-gen");
    std::fs::write(&tmp, bytes).expect("write");
    std::fs::rename(&tmp, path).expect("rename");
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "lfd-dataset-fixtures-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

#[test]
fn fixtures_and_schema_documents_are_fresh() {
    let root = scratch("fresh");
    let files = generate(&root);
    let repo = repo_root();
    let update = std::env::var_os("LFD_UPDATE_FIXTURES").is_some();
    let mut stale = Vec::new();
    for rel in &files {
        let fresh = std::fs::read(root.join(rel)).expect("generated");
        let committed = std::fs::read(repo.join(rel)).ok();
        if committed.as_deref() != Some(fresh.as_slice()) {
            if update {
                std::fs::create_dir_all(repo.join(rel).parent().expect("parent")).expect("dir");
                write(&repo.join(rel), &fresh);
            } else {
                stale.push(rel.display().to_string());
            }
        }
    }
    assert!(
        stale.is_empty(),
        "stale generated files (regenerate with LFD_UPDATE_FIXTURES=1 cargo test -p lfd-dataset --test fixtures): {stale:?}"
    );
}

#[test]
fn generation_is_deterministic() {
    let (a, b) = (scratch("det-a"), scratch("det-b"));
    let files = generate(&a);
    generate(&b);
    for rel in files {
        assert_eq!(
            std::fs::read(a.join(&rel)).expect("a"),
            std::fs::read(b.join(&rel)).expect("b"),
            "{}",
            rel.display()
        );
    }
}

#[test]
fn demonstration_fixture_converts_as_expected() {
    let root = scratch("demo");
    generate(&root);
    let log = root.join("fixtures/logs/demo-positioning.mcap");
    let (manifest, rows) =
        read_steps(&root.join("fixtures/datasets/demo-positioning.parquet")).expect("dataset");
    assert_eq!(manifest.inputs[0].name, "demo-positioning.mcap");
    assert_eq!(manifest.inputs[0].recorded_software_version, "fixture");
    // Two 6 s episodes: 181 grid steps each, less the outage in the second.
    let ep0: Vec<_> = rows.iter().filter(|r| r.episode_id == 0).collect();
    let ep1: Vec<_> = rows.iter().filter(|r| r.episode_id == 1).collect();
    assert_eq!(ep0.len(), 181);
    assert!(ep1.len() < 181 && ep1.len() > 160, "{}", ep1.len());
    assert!(ep0.iter().all(|r| r.segment == 0));
    assert_eq!(ep1.iter().map(|r| r.segment).max(), Some(1));
    assert!(ep0.iter().all(|r| r.primitive.as_deref() == Some("left")));
    // The teacher drove forward and turned: the robot moved.
    let last0 = ep0.last().expect("rows");
    assert!(last0.pose[0] > 0.5, "{:?}", last0.pose);
    // Every action is a teleop command, except at each episode's first
    // step: the teacher's first command comes 50 us after the start event.
    for r in &rows {
        if r.step_index == 0 {
            assert!(r.a.is_none() && r.action_source.is_none(), "{r:?}");
        } else {
            assert_eq!(r.action_source.as_deref(), Some("teleop"), "{r:?}");
        }
    }

    // The converter's pose is the recorder's pose (/rmp/status) at the
    // status cycle each row used.
    let mut status = std::collections::BTreeMap::new();
    for rec in LogReader::open(&log).expect("open") {
        if let Ok(LogRecord::Status { rec, .. }) = rec {
            status.insert(rec.cycle.end_time_ns as i64, rec.odom_pose);
        }
    }
    for r in &rows {
        let p = status
            .get(&r.status_time_ns)
            .expect("a status record at the row's status time");
        // Equal up to the JSON round trip of /rmp/status (1 ulp).
        for (logged, converted) in [p.x_m, p.y_m, p.theta_rad].iter().zip(r.pose) {
            assert!(
                (logged - converted).abs() <= 1e-12 * converted.abs().max(1.0),
                "{p:?} vs {:?}",
                r.pose
            );
        }
    }

    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(root.join("fixtures/datasets/demo-positioning.report.json"))
            .expect("report"),
    )
    .expect("json");
    let gaps = &report["inputs"][0]["episodes"][1]["gaps"];
    assert_eq!(gaps.as_array().map(Vec::len), Some(1), "{report}");
    let missing = gaps[0]["missing_cycles"].as_u64().expect("missing");
    assert!((29..=31).contains(&missing), "{missing}");
    assert_eq!(report["complete"], true);
}

#[test]
fn execution_fixture_carries_the_runtime_records() {
    let root = scratch("exec");
    generate(&root);
    let (_, rows) =
        read_steps(&root.join("fixtures/datasets/exec-positioning.parquet")).expect("dataset");
    assert_eq!(rows.len(), 211); // 7 s at 30 Hz, stop inclusive
    assert!(
        rows.iter()
            .all(|r| r.episode_kind == "execution" && r.teacher.is_none())
    );
    // The runtime's first step record comes 30 us after the start event, so
    // the first grid step has no action or prediction info.
    assert!(rows[0].a.is_none() && rows[0].support_distance.is_none());
    for r in &rows[1..] {
        assert_eq!(r.action_source.as_deref(), Some("policy"));
        let sd = r.support_distance.expect("support");
        assert!((r.predicting_sq_distance.expect("sq") - sd * sd).abs() < 1e-12);
        assert!(r.critique_scale.expect("m") >= 1.0);
        assert!(r.predicting_point_id.expect("id") < 900);
        assert_eq!(r.selection_probability, Some(1.0));
        assert_eq!(r.selection_draw, None);
        let class = if sd < 0.05 { "black" } else { "dark_blue" };
        assert_eq!(r.support_class.as_deref(), Some(class));
    }
    // The controller brings the robot near its goal.
    let last = rows.last().expect("rows");
    let g = last.goal.expect("goal");
    assert!(
        (last.pose[0] - g[0]).hypot(last.pose[1] - g[1]) < 0.3,
        "{:?} vs {g:?}",
        last.pose
    );
}
