//! End-to-end conversions of synthetic logs: values, determinism, gaps,
//! truncation, disagreeing inputs, atomic output.

use std::path::{Path, PathBuf};

use lfd_dataset::synthetic::{
    SyntheticSpec, synthetic_command, synthetic_goal, write_synthetic_log,
};
use lfd_dataset::{
    ConvertOptions, EpisodeEnd, Error, Reconcile, convert, read_manifest, read_steps, sha256_file,
};
use lfd_rmp::RobotProfile;
use lfd_task::{RobotState, TaskContext, task_by_name};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lfd-dataset-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn short_spec() -> SyntheticSpec {
    SyntheticSpec {
        duration_s: 9.5,
        episode_s: 4.0,
        ..SyntheticSpec::default()
    }
}

fn log(dir: &Path, name: &str, spec: &SyntheticSpec) -> PathBuf {
    let path = dir.join(name);
    write_synthetic_log(&path, spec).expect("synthetic log");
    path
}

#[test]
fn demonstration_steps_have_the_documented_values() {
    let dir = scratch("values");
    let spec = short_spec();
    let input = log(&dir, "demo.mcap", &spec);
    let out = dir.join("steps.parquet");
    let report = convert(&ConvertOptions::new(
        vec![input.clone()],
        "positioning",
        &out,
    ))
    .expect("converts");
    assert!(report.complete);
    // Two episodes of 4 s (121 grid steps each at 30 Hz, stop inclusive).
    assert_eq!(report.inputs[0].episodes.len(), 2);
    for e in &report.inputs[0].episodes {
        assert_eq!(e.counts.steps_written, 121, "{e:?}");
        assert_eq!(e.counts.ended_by, EpisodeEnd::Stop);
        assert!(e.counts.gaps.is_empty());
        assert_eq!(e.counts.steps_before_status, 0);
        assert_eq!(e.counts.steps_without_action, 0);
        assert_eq!(e.cycles_dropped, 0);
    }
    assert_eq!(report.totals.can_frames, 950 * 12);
    assert_eq!(report.totals.status_cycles, 950);
    assert_eq!(report.rows, 242);
    assert_eq!(report.row_groups, 1);

    let (manifest, rows) = read_steps(&out).expect("reads");
    assert_eq!(rows.len(), 242);
    assert_eq!(manifest.rows, 242);
    assert_eq!(manifest.episodes, 2);
    assert_eq!(manifest.task.name, "positioning");
    assert_eq!(manifest.task.observation.len(), 3);
    assert_eq!(
        manifest.robot_profile.as_ref().map(|p| p.name.as_str()),
        Some("rmp200")
    );
    assert_eq!(
        manifest.inputs[0].sha256,
        sha256_file(&input).expect("hash").0
    );
    assert_eq!(manifest.inputs[0].name, "demo.mcap");
    assert!(manifest.inputs[0].complete);

    let task = task_by_name("positioning").expect("task");
    for (i, r) in rows.iter().enumerate() {
        let k = if i < 121 { i } else { i - 121 };
        assert_eq!(r.step_index, k as i64);
        assert_eq!(r.episode_kind, "demonstration");
        assert_eq!(r.segment, 0);
        assert!(r.time_ns >= r.status_time_ns && r.time_ns - r.status_time_ns < 11_000_000);
        // The action is the synthetic teacher's command of at most 50 ms before.
        let a = r.a.as_ref().expect("action");
        let at = r.action_time_ns.expect("action time");
        assert!(r.time_ns - at < 50_000_000 && at <= r.time_ns);
        let t_cmd = (at - 1_000 - 1_700_000_000_000_000_000) as f64 * 1e-9;
        let expect = synthetic_command(t_cmd);
        assert!((a[0] - expect[0]).abs() < 1e-12 && (a[1] - expect[1]).abs() < 1e-12);
        assert_eq!(r.action_source.as_deref(), Some("teleop"));
        assert_eq!(r.support_distance, None);
        assert_eq!(r.predicting_point_id, None);
        assert_eq!(r.sub_policy, None);
        assert_eq!(r.teacher.as_deref(), Some("synthetic"));
        let g = synthetic_goal(r.episode_id as u32);
        assert_eq!(r.goal, Some([g.x_m, g.y_m, g.theta_rad]));
        // Measured velocity matches the command the unicycle moved with
        // (to the wheel-speed count resolution).
        let state_t = (r.status_time_ns - 1_700_000_000_000_000_000) as f64 * 1e-9;
        let cmd = synthetic_command((state_t * 100.0).floor() / 100.0);
        assert!((r.v_mps - cmd[0]).abs() < 0.01, "{} vs {}", r.v_mps, cmd[0]);
        // z is the task's own observation of this row's state and goal.
        let state = RobotState::from_pose(r.pose[0], r.pose[1], r.pose[2], r.v_mps, r.omega_radps);
        let z = task
            .observation(&state, &TaskContext::goal_pose(g.x_m, g.y_m, g.theta_rad))
            .expect("z");
        assert_eq!(r.z, z);
    }
    // Odometry: the robot moved forward, heading follows the integrated turn.
    let last = rows.last().expect("rows");
    assert!(last.pose[0] > 3.0, "{:?}", last.pose);
}

#[test]
fn same_logs_give_byte_identical_datasets() {
    let dir = scratch("determinism");
    let a = log(&dir, "a.mcap", &short_spec());
    let out1 = dir.join("one.parquet");
    let out2 = dir.join("two.parquet");
    convert(&ConvertOptions::new(vec![a.clone()], "positioning", &out1)).expect("first");
    convert(&ConvertOptions::new(vec![a.clone()], "positioning", &out2)).expect("second");
    let (b1, b2) = (
        std::fs::read(&out1).expect("1"),
        std::fs::read(&out2).expect("2"),
    );
    assert_eq!(b1, b2);
    // And a regenerated log is the same log.
    let again = log(&scratch("determinism-again"), "a.mcap", &short_spec());
    assert_eq!(
        sha256_file(&a).expect("a").0,
        sha256_file(&again).expect("b").0
    );
}

#[test]
fn executions_carry_prediction_info() {
    let dir = scratch("exec");
    let spec = SyntheticSpec {
        execution: true,
        ..short_spec()
    };
    let input = log(&dir, "exec.mcap", &spec);
    let out = dir.join("exec.parquet");
    let report = convert(&ConvertOptions::new(vec![input], "positioning", &out)).expect("converts");
    assert!(report.inputs[0].policy_steps > 200);
    let (_, rows) = read_steps(&out).expect("reads");
    assert_eq!(rows.len(), 242);
    let with_info = rows.iter().filter(|r| r.support_distance.is_some()).count();
    // Only the very first grid step of each episode can precede the
    // runtime's first step record.
    assert!(with_info >= 240, "{with_info}");
    for r in rows.iter().filter(|r| r.support_distance.is_some()) {
        assert_eq!(r.episode_kind, "execution");
        assert_eq!(r.action_source.as_deref(), Some("policy"));
        assert!(r.predicting_point_id.is_some());
        assert!(matches!(r.sub_policy.as_deref(), Some("left" | "right")));
        assert_eq!(r.teacher, None);
    }
}

/// A DWL policy summary as the runtime writes it into `lfd.run`.
const DWL_POLICY: &str = r#"{"kind":"dwl","sub_policies":[
 {"name":"demonstration","role":{"kind":"source"},"method":"lwr","points":120,
  "support":{"points":120,"lambda":0.04,"sigma":0.2,"empirical_std":0.01,"black_below":0.24,"light_blue_from":0.64,"strong_below":1.04}},
 {"name":"correction","role":{"kind":"source"},"method":"lwr","points":30,
  "support":{"points":30,"lambda":0.09,"sigma":0.3,"empirical_std":0.02,"black_below":0.39,"light_blue_from":0.99,"strong_below":1.59}}]}"#;

#[test]
fn executions_carry_the_policy_summary_seed_and_selection_of_each_step() {
    let dir = scratch("exec-dwl");
    let spec = SyntheticSpec {
        execution: true,
        policy_json: Some(DWL_POLICY.into()),
        selection_seed: 18_446_744_073_709_551_557,
        ..short_spec()
    };
    let input = log(&dir, "dwl.mcap", &spec);
    let out = dir.join("dwl.parquet");
    convert(&ConvertOptions::new(vec![input], "positioning", &out)).expect("converts");
    let (manifest, rows) = read_steps(&out).expect("reads");
    let want: serde_json::Value = serde_json::from_str(DWL_POLICY).expect("json");
    assert_eq!(manifest.inputs[0].policy.as_ref(), Some(&want));
    assert_eq!(
        manifest.inputs[0].selection_seed,
        Some(18_446_744_073_709_551_557)
    );
    let predicted: Vec<_> = rows
        .iter()
        .filter(|r| r.support_distance.is_some())
        .collect();
    assert!(predicted.len() >= 240, "{}", predicted.len());
    for r in &predicted {
        assert!(matches!(
            r.sub_policy.as_deref(),
            Some("demonstration" | "correction")
        ));
        assert_eq!(r.selection_probability, Some(0.5));
        let draw = r.selection_draw.expect("a dwl step records its draw");
        assert!((0.0..1.0).contains(&draw), "{draw}");
        let d = r.support_distance.expect("d");
        let want = if d < 0.2 {
            "black"
        } else if d < 0.4 {
            "dark_blue"
        } else {
            "light_blue"
        };
        assert_eq!(r.support_class.as_deref(), Some(want));
    }
    // Grouped by episode, each execution knows its log's policy kind.
    let episodes = lfd_dataset::episode_rows(&manifest, rows).expect("groups");
    assert_eq!(episodes.len(), 2);
    for e in &episodes {
        assert_eq!(e.policy_kind(), Some("dwl"));
        assert_eq!(e.selection_seed, Some(18_446_744_073_709_551_557));
    }
    // The footer manifest holds the summary verbatim.
    let m = read_manifest(&out).expect("manifest");
    assert_eq!(m.inputs[0].policy.as_ref(), Some(&want));
}

#[test]
fn an_execution_log_without_the_policy_converts_with_nulls() {
    let dir = scratch("exec-old");
    let spec = SyntheticSpec {
        execution: true,
        ..short_spec()
    };
    let out = dir.join("old.parquet");
    let input = log(&dir, "old.mcap", &spec);
    convert(&ConvertOptions::new(vec![input], "positioning", &out)).expect("converts");
    let (manifest, rows) = read_steps(&out).expect("reads");
    assert_eq!(manifest.inputs[0].policy, None);
    assert_eq!(manifest.inputs[0].selection_seed, None);
    // The manifest JSON of such a log has no `policy` key at all (old
    // readers with deny_unknown_fields still read it).
    assert!(!manifest.to_json().contains("\"policy\""));
    assert!(rows.iter().all(|r| r.selection_draw.is_none()));
    let episodes = lfd_dataset::episode_rows(&manifest, rows).expect("groups");
    assert!(episodes.iter().all(|e| e.policy_kind().is_none()));
}

#[test]
fn a_policy_that_is_not_json_is_refused_naming_the_log_and_key() {
    let dir = scratch("exec-badpolicy");
    for (policy, key) in [("{not json", "policy"), ("[1, 2]", "policy")] {
        let spec = SyntheticSpec {
            execution: true,
            policy_json: Some(policy.into()),
            ..short_spec()
        };
        let input = log(&dir, "bad.mcap", &spec);
        let out = dir.join("bad.parquet");
        let e =
            convert(&ConvertOptions::new(vec![input], "positioning", &out)).expect_err("refused");
        let msg = e.to_string();
        assert!(
            msg.contains("bad.mcap") && msg.contains(&format!("`lfd.run` metadata `{key}`")),
            "{msg}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn an_outage_splits_the_episode_and_is_reported() {
    let dir = scratch("outage");
    let spec = SyntheticSpec {
        outage_s: Some((2.0, 2.5)),
        ..short_spec()
    };
    let input = log(&dir, "outage.mcap", &spec);
    let out = dir.join("outage.parquet");
    let report = convert(&ConvertOptions::new(vec![input], "positioning", &out)).expect("converts");
    let e = &report.inputs[0].episodes[0];
    assert_eq!(e.counts.gaps.len(), 1, "{e:?}");
    let g = &e.counts.gaps[0];
    assert_eq!(g.missing_cycles, Some(50));
    assert_eq!(e.counts.segments, 2);
    assert_eq!(e.counts.steps_written + g.steps_dropped, 121);
    // 0.5 s outage plus the last cycle before it: about 15 steps not written.
    assert!((15..=16).contains(&g.steps_dropped), "{g:?}");
    assert_eq!(e.cycles_dropped, 50, "the servo counter agrees");
    let text = report.to_string();
    assert!(text.contains("gap: no status from"), "{text}");
    let (_, rows) = read_steps(&out).expect("reads");
    let ep0: Vec<_> = rows.iter().filter(|r| r.episode_id == 0).collect();
    assert!(ep0.iter().any(|r| r.segment == 1));
    for r in &ep0 {
        assert!(r.time_ns - r.status_time_ns < 115_000_000);
    }
    // With a wider gap rule the outage (50 cycles) is still a gap at 49 and
    // bridged (as documented) at 50.
    let mut opts = ConvertOptions::new(
        report
            .inputs
            .iter()
            .map(|i| PathBuf::from(&i.path))
            .collect(),
        "positioning",
        &out,
    );
    opts.max_gap_cycles = 50;
    let r50 = convert(&opts).expect("converts");
    assert!(r50.inputs[0].episodes[0].counts.gaps.is_empty());
    opts.max_gap_cycles = 49;
    let r49 = convert(&opts).expect("converts");
    assert_eq!(r49.inputs[0].episodes[0].counts.gaps.len(), 1);
}

fn truncate_copy(src: &Path, dst: &Path, fraction: f64) {
    let bytes = std::fs::read(src).expect("read");
    let n = (bytes.len() as f64 * fraction) as usize;
    std::fs::write(dst, &bytes[..n]).expect("write");
}

#[test]
fn truncated_log_is_an_error_unless_allowed_and_then_the_loss_is_reported() {
    let dir = scratch("truncated");
    let spec = SyntheticSpec {
        duration_s: 30.0,
        episode_s: 9.0,
        ..SyntheticSpec::default()
    };
    let full = log(&dir, "full.mcap", &spec);
    let cut = dir.join("cut.mcap");
    truncate_copy(&full, &cut, 0.5);
    let out = dir.join("cut.parquet");
    std::fs::write(&out, b"old dataset").expect("old");

    let err = convert(&ConvertOptions::new(vec![cut.clone()], "positioning", &out))
        .expect_err("truncated");
    let text = err.to_string();
    assert!(matches!(err, Error::Log { .. }), "{err:?}");
    assert!(text.contains("cut.mcap"), "{text}");
    // Nothing changed: the old file is intact and no temporary is left.
    assert_eq!(std::fs::read(&out).expect("old"), b"old dataset");
    assert_eq!(std::fs::read_dir(&dir).expect("dir").count(), 3);

    let mut opts = ConvertOptions::new(vec![cut.clone()], "positioning", &out);
    opts.allow_truncated = true;
    let report = convert(&opts).expect("partial conversion");
    assert!(!report.complete);
    let input = &report.inputs[0];
    let tr = input.truncation.as_ref().expect("truncation reported");
    assert!(tr.bytes_total > 0 && tr.last_record_time_ns.is_some());
    let cut_episode = tr.episode_cut.expect("an episode was open at the cut");
    let last = input.episodes.last().expect("episodes");
    assert_eq!(last.counts.episode_id, cut_episode);
    assert_eq!(last.counts.ended_by, EpisodeEnd::Truncated);
    assert!(last.counts.steps_written > 0 && last.counts.steps_written < 271);
    let text = report.to_string();
    assert!(
        text.contains("LOST: reading stopped") && text.contains("was cut there"),
        "{text}"
    );
    let manifest = read_manifest(&out).expect("manifest");
    assert!(!manifest.inputs[0].complete);
    // Every step written before the cut equals the full log's.
    let full_out = dir.join("full.parquet");
    convert(&ConvertOptions::new(vec![full], "positioning", &full_out)).expect("full");
    let (_, full_rows) = read_steps(&full_out).expect("full rows");
    let (_, cut_rows) = read_steps(&out).expect("cut rows");
    assert!(cut_rows.len() < full_rows.len());
    // The cut episode's last steps may be held differently; all before it match.
    let before: Vec<_> = cut_rows
        .iter()
        .filter(|r| r.episode_id < i64::from(cut_episode))
        .collect();
    assert!(!before.is_empty());
    for (c, f) in before.iter().zip(&full_rows) {
        assert_eq!(*c, f);
    }
}

#[test]
fn garbage_file_is_a_clear_error() {
    let dir = scratch("garbage");
    let bad = dir.join("notes.mcap");
    std::fs::write(&bad, b"this is not an mcap file at all").expect("write");
    let out = dir.join("x.parquet");
    let err = convert(&ConvertOptions::new(vec![bad], "positioning", &out)).expect_err("garbage");
    assert!(err.to_string().contains("notes.mcap"), "{err}");
    assert!(!out.exists());
}

#[test]
fn mixed_profiles_need_reconciling() {
    let dir = scratch("profiles");
    let a = log(&dir, "a200.mcap", &short_spec());
    let b = log(
        &dir,
        "b100.mcap",
        &SyntheticSpec {
            profile: RobotProfile::rmp100(),
            ..short_spec()
        },
    );
    let out = dir.join("mixed.parquet");
    let err = convert(&ConvertOptions::new(
        vec![a.clone(), b.clone()],
        "positioning",
        &out,
    ))
    .expect_err("mixed");
    let text = err.to_string();
    assert!(matches!(err, Error::MixedProfiles { .. }), "{err:?}");
    assert!(
        text.contains("b100.mcap")
            && text.contains("rmp100")
            && text.contains("--reconcile profiles"),
        "{text}"
    );
    assert!(!out.exists());

    let mut opts = ConvertOptions::new(vec![a, b], "positioning", &out);
    opts.reconcile = Reconcile {
        profiles: true,
        ..Reconcile::default()
    };
    let report = convert(&opts).expect("reconciled");
    assert_eq!(report.rows, 484);
    let (m, rows) = read_steps(&out).expect("reads");
    assert_eq!(m.robot_profile, None);
    assert_eq!(m.reconcile, vec!["profiles".to_string()]);
    assert_eq!(m.inputs[1].robot_profile, "rmp100");
    // Each log decoded with its own profile: the same motion either way.
    let (r0, r1) = (&rows[100], &rows[242 + 100]);
    assert_eq!((r0.log_index, r1.log_index), (0, 1));
    assert!(
        (r0.pose[0] - r1.pose[0]).abs() < 1e-3,
        "{:?} vs {:?}",
        r0.pose,
        r1.pose
    );
}

#[test]
fn other_tasks_need_reconciling() {
    let dir = scratch("tasks");
    let a = log(
        &dir,
        "follow.mcap",
        &SyntheticSpec {
            task: "trajectory".into(),
            ..short_spec()
        },
    );
    let out = dir.join("t.parquet");
    let err = convert(&ConvertOptions::new(vec![a.clone()], "positioning", &out))
        .expect_err("other task");
    assert!(
        matches!(err, Error::OtherTask { episode_id: 0, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("follow.mcap"), "{err}");

    let mut opts = ConvertOptions::new(vec![a.clone()], "positioning", &out);
    opts.reconcile.skip_other_tasks = true;
    // Every episode left out: no step, so no dataset, and the error says why.
    let err = convert(&opts).expect_err("nothing left");
    assert!(matches!(err, Error::NoSteps { .. }), "{err:?}");
    assert!(
        err.to_string().contains("all 2 episodes were left out"),
        "{err}"
    );
    assert!(!out.exists());

    opts.reconcile = Reconcile {
        relabel_tasks: true,
        ..Reconcile::default()
    };
    let report = convert(&opts).expect("relabel");
    assert_eq!(report.rows, 242);
}

#[test]
fn the_same_log_twice_is_refused_and_options_are_checked() {
    let dir = scratch("dup");
    let a = log(&dir, "a.mcap", &short_spec());
    let copy = dir.join("copy.mcap");
    std::fs::copy(&a, &copy).expect("copy");
    let out = dir.join("d.parquet");
    let err = convert(&ConvertOptions::new(
        vec![a.clone(), copy],
        "positioning",
        &out,
    ))
    .expect_err("dup");
    assert!(matches!(err, Error::DuplicateInput { .. }), "{err:?}");

    let mut opts = ConvertOptions::new(vec![a.clone()], "positioning", &out);
    opts.rate_hz = 0.0;
    assert!(matches!(
        convert(&opts),
        Err(Error::Option {
            option: "--rate-hz",
            ..
        })
    ));
    let err =
        convert(&ConvertOptions::new(vec![a.clone()], "positioning", &a)).expect_err("out = input");
    assert!(
        matches!(err, Error::File(lfd_fs::Error::SameFile { .. })),
        "{err:?}"
    );
    assert!(a.exists());
    let err = convert(&ConvertOptions::new(vec![a], "juggling", &out)).expect_err("unknown task");
    assert!(err.to_string().contains("juggling"), "{err}");
    assert!(!out.exists());
}

#[test]
fn other_rates_resample_the_same_log() {
    let dir = scratch("rate");
    let a = log(&dir, "a.mcap", &short_spec());
    let out = dir.join("r.parquet");
    let mut opts = ConvertOptions::new(vec![a], "positioning", &out);
    opts.rate_hz = 10.0;
    let report = convert(&opts).expect("10 Hz");
    assert_eq!(report.rows, 2 * 41);
    let m = read_manifest(&out).expect("manifest");
    assert_eq!(m.resampling.rate_hz, 10.0);
}

#[test]
fn a_corrupt_message_is_an_error_or_with_the_flag_skipped_and_reported() {
    // An uncompressed log, so a message's bytes can be found and damaged.
    let dir = scratch("badmsg");
    let path = dir.join("bad.mcap");
    let profile = RobotProfile::rmp200();
    let meta = lfd_dataset::synthetic::LogRecorder::metadata(profile.clone(), "test");
    let opts = lfd_log::WriterOptions {
        compression: false,
        ..lfd_log::WriterOptions::default()
    };
    let mut w = lfd_log::LogWriter::create(&path, &meta, opts).expect("writer");
    let iface = w.add_interface("can0");
    let ev = |event| lfd_log::EpisodeEvent {
        event,
        episode_id: 0,
        kind: lfd_log::EpisodeKind::Demonstration,
        task: "positioning".into(),
        goal: Some(synthetic_goal(0)),
        teacher: None,
        primitive: None,
        reason: None,
    };
    let mut robot = lfd_dataset::synthetic::KinematicRobot::new(profile);
    w.write_episode(1_000, &ev(lfd_log::EpisodeEventKind::Start))
        .expect("start");
    for c in 0..100u64 {
        for (i, f) in robot.step(0.3, 0.0, 0.01).iter().enumerate() {
            w.write_can(
                lfd_log::Direction::Rx,
                iface,
                2_000 + c * 10_000_000 + i as u64 * 1_000,
                f,
            )
            .expect("frame");
        }
        let cmd = lfd_log::TeleopCommand {
            velocity_mps: 0.3,
            turn_radps: 0.0,
            velocity_counts: 99,
            turn_counts: 0,
            source: "MARKER".into(),
        };
        w.write_teleop(3_000 + c * 10_000_000, &cmd)
            .expect("teleop");
    }
    w.write_episode(995_000_000, &ev(lfd_log::EpisodeEventKind::Stop))
        .expect("stop");
    w.finish().expect("finish");
    // Damage one teleop message's JSON (chunk CRCs are zero when uncompressed
    // logs are written without them; if not, the reader reports corruption,
    // which the flag also handles).
    let mut bytes = std::fs::read(&path).expect("read");
    let at = bytes
        .windows(6)
        .position(|w| w == b"MARKER")
        .expect("marker");
    bytes[at - 2] = b'\x01';
    std::fs::write(&path, &bytes).expect("write");

    let out = dir.join("bad.parquet");
    let err = convert(&ConvertOptions::new(
        vec![path.clone()],
        "positioning",
        &out,
    ))
    .expect_err("bad message");
    assert!(err.to_string().contains("bad.mcap"), "{err}");
    let mut o = ConvertOptions::new(vec![path], "positioning", &out);
    o.allow_truncated = true;
    let report = convert(&o).expect("converts what is readable");
    assert!(!report.complete);
    let i = &report.inputs[0];
    assert_eq!(
        i.bad_messages.len() + usize::from(i.truncation.is_some()),
        1,
        "{i:?}"
    );
    eprintln!("{report}");
    assert!(report.to_string().contains("LOST"), "{report}");
}

#[test]
fn a_logs_reference_path_reaches_the_manifest_and_a_bad_one_is_refused() {
    let dir = scratch("trajectory");
    let path =
        lfd_task::Trajectory::from_xy_m(&[(0.0, 0.0), (1.5, 0.25), (3.0, -0.5)]).expect("path");
    let spec = SyntheticSpec {
        trajectory: Some(path.waypoints_text()),
        ..short_spec()
    };
    let input = log(&dir, "traj.mcap", &spec);
    let out = dir.join("traj.parquet");
    convert(&ConvertOptions::new(vec![input], "positioning", &out)).expect("converts");
    let (manifest, rows) = read_steps(&out).expect("reads");
    assert_eq!(
        manifest.inputs[0].trajectory.as_deref(),
        Some(path.waypoints_text().as_str())
    );
    // Episode rows give the path back, bit for bit.
    let episodes = lfd_dataset::episode_rows(&manifest, rows).expect("groups");
    assert!(!episodes.is_empty());
    for e in &episodes {
        assert_eq!(e.trajectory.as_ref(), Some(&path));
    }

    // A value that is not a path: refused, naming the log and the pair;
    // nothing written.
    let spec = SyntheticSpec {
        trajectory: Some("0,0;1,x".to_owned()),
        ..short_spec()
    };
    let input = log(&dir, "bad-traj.mcap", &spec);
    let out = dir.join("bad.parquet");
    let e = convert(&ConvertOptions::new(vec![input], "positioning", &out))
        .expect_err("refused")
        .to_string();
    assert!(
        e.contains("bad-traj.mcap") && e.contains("sim.trajectory") && e.contains("pair 1"),
        "{e}"
    );
    assert!(!out.exists());
}

/// A racetrack log's range-finder frames (`lfd_rmp::sensor`, 0x7B1) reach
/// the observation: each row's ranges and the centre's border side are
/// one reading's (of the cycle closed before the step), in the task's
/// order.
#[test]
fn range_finder_frames_reach_the_racetrack_observation() {
    use lfd_dataset::synthetic::synthetic_ranges;
    let dir = scratch("ranges");
    let spec = SyntheticSpec {
        task: lfd_task::RacetrackRanges::NAME.into(),
        ranges: true,
        ..short_spec()
    };
    let input = log(&dir, "track.mcap", &spec);
    let out = dir.join("track.parquet");
    convert(&ConvertOptions::new(
        vec![input],
        lfd_task::RacetrackRanges::NAME,
        &out,
    ))
    .expect("converts");
    let (_, rows) = read_steps(&out).expect("rows");
    assert!(rows.len() > 100, "{} rows", rows.len());
    let mut cycles = std::collections::BTreeSet::new();
    for r in &rows {
        assert_eq!(r.z.len(), 5, "{:?}", r.z);
        let c = ((r.z[0] - 0.4) / 0.001).round() as u64;
        let want = synthetic_ranges(c);
        assert!((r.z[0] - want.ranges_m[0]).abs() < 1e-9, "{:?}", r.z);
        assert_eq!(r.z[1], 2.0);
        assert_eq!(r.z[2], 0.6);
        assert!((r.z[3] - r.z[0] / 0.6).abs() < 1e-12);
        assert_eq!(r.z[4], if c % 2 == 1 { 1.0 } else { 0.0 }, "{:?}", r.z);
        cycles.insert(c);
    }
    // The readings move on: the rows see many cycles, not one.
    // (c mod 100 sampled at 30 Hz: about 30 distinct values).
    assert!(cycles.len() >= 25, "{} cycles", cycles.len());
}

/// A racetrack log's track (its `lfd` metadata `track`: the track file's
/// text, as the runtime logs it) reaches the manifest verbatim and the
/// episode rows parsed; a track that does not parse is refused naming the
/// log, the key and the reason, and nothing is written; a log without one
/// has no `track` in its manifest.
#[test]
fn a_logs_track_reaches_the_manifest_and_the_episodes_and_a_bad_one_is_refused() {
    let dir = scratch("track");
    let track = lfd_track::shipped::simplified_racetrack().expect("shipped track");
    let text = track.to_toml("The track this execution drove (test).");
    let spec = SyntheticSpec {
        task: lfd_task::RacetrackRanges::NAME.into(),
        ranges: true,
        track: Some(text.clone()),
        ..short_spec()
    };
    let input = log(&dir, "track.mcap", &spec);
    let out = dir.join("track.parquet");
    convert(&ConvertOptions::new(
        vec![input],
        lfd_task::RacetrackRanges::NAME,
        &out,
    ))
    .expect("converts");
    let (manifest, rows) = read_steps(&out).expect("reads");
    assert_eq!(manifest.inputs[0].track.as_deref(), Some(text.as_str()));
    assert!(manifest.to_json().contains(r#""track":"#));
    let parsed = lfd_track::Track::parse("track", &text).expect("parses");
    let episodes = lfd_dataset::episode_rows(&manifest, rows).expect("groups");
    assert_eq!(episodes.len(), 2);
    for e in &episodes {
        let t = e.track.as_deref().expect("the episode's track");
        assert_eq!(t, &parsed);
        assert_eq!(t.name(), "simplified-racetrack");
        assert!((t.length_m() - track.length_m()).abs() < 1e-3);
    }
    // One track per log, shared by its episodes.
    let (a, b) = (
        episodes[0].track.as_ref().expect("a"),
        episodes[1].track.as_ref().expect("b"),
    );
    assert!(std::sync::Arc::ptr_eq(a, b));

    // A manifest whose track was damaged after conversion: the grouping
    // names the log and says why.
    let mut damaged = manifest.clone();
    damaged.inputs[0].track = Some("version = 1\nname = \"x\"\n".to_owned());
    let (_, rows) = read_steps(&out).expect("reads");
    let e = lfd_dataset::episode_rows(&damaged, rows).expect_err("refused");
    assert!(e.contains("track.mcap") && e.contains("track"), "{e}");

    // A track that is not one (no width): refused, naming the log, the
    // key and the field; nothing written.
    let bad = text.replace("width_m = 1.5", "width_m = 0.0");
    assert_ne!(bad, text);
    let spec = SyntheticSpec {
        track: Some(bad),
        ..spec
    };
    let input = log(&dir, "bad-track.mcap", &spec);
    let out = dir.join("bad.parquet");
    let e = convert(&ConvertOptions::new(
        vec![input],
        lfd_task::RacetrackRanges::NAME,
        &out,
    ))
    .expect_err("refused");
    assert!(matches!(e, Error::TrackMetadata { .. }), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("bad-track.mcap") && e.contains("`track`") && e.contains("width_m"),
        "{e}"
    );
    assert!(!out.exists());

    // A log without a track: none in the manifest, none in the episodes.
    let input = log(&dir, "plain.mcap", &short_spec());
    let out = dir.join("plain.parquet");
    convert(&ConvertOptions::new(vec![input], "positioning", &out)).expect("converts");
    let (manifest, rows) = read_steps(&out).expect("reads");
    assert_eq!(manifest.inputs[0].track, None);
    assert!(!manifest.to_json().contains(r#""track""#));
    let episodes = lfd_dataset::episode_rows(&manifest, rows).expect("groups");
    assert!(episodes.iter().all(|e| e.track.is_none()));
}
