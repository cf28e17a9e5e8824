//! `lfd-run` runs every policy kind (lwr, bc, fps, dwl) in process on the
//! simulated plant (virtual clock): each `/policy/step` names the predicting
//! sub-policy and its support class, a dwl run logs its seed and one draw
//! per predicting step, its sources are the ones an independent re-sampling
//! from the logged draws gives, and its replay reproduces every command and
//! step record bit for bit. A bundle the runtime cannot load is refused
//! before a frame is sent.

use std::collections::BTreeMap;
use std::path::Path;

use clap::Parser;
use lfd_control::SelectionStream;
use lfd_log::execution::{POLICY_STEP_TOPIC, RUN_METADATA_NAME};
use lfd_log::{Direction, LogReader, LogRecord};
use lfd_policy::{DwlSelector, Policy, PolicyKind, PolicySummary};
use lfd_rmp::{CanFrame, RobotProfile};
use lfd_rmp_sim::{NoiseConfig, PlantBus, PlantConfig, RmpPlant};
use lfd_robot::run::{RunArgs, prepare, replay};
use lfd_testkit::ScratchDir;
use lfd_testkit::bundles::{
    bc_positioning_policy, bundle_bytes, dwl_positioning_policy, edit_manifest,
    fps_positioning_policy, synthetic_positioning_policy,
};
use serde_json::Value;

const T0_NS: u64 = 1_700_000_000_000_000_000;

fn plant_bus() -> PlantBus {
    let plant = RmpPlant::new(
        PlantConfig::new(RobotProfile::rmp200(), 5).with_noise(NoiseConfig::level(0.5)),
    )
    .expect("plant");
    PlantBus::virtual_clock(plant, "sim0", T0_NS)
}

fn args(bundle: &Path, out: &Path, goal: &str, extra: &[&str]) -> RunArgs {
    let b = bundle.to_string_lossy().into_owned();
    let o = out.to_string_lossy().into_owned();
    let mut argv = vec![
        "lfd-run",
        "--iface",
        "sim0",
        "--bundle",
        &b,
        "--task",
        "positioning",
        "--goal",
        goal,
        "--out",
        &o,
        "--max-duration-s",
        "8",
    ];
    argv.extend_from_slice(extra);
    RunArgs::try_parse_from(argv).expect("parses")
}

/// What a run's log says.
struct Logged {
    run: BTreeMap<String, String>,
    steps: Vec<Value>,
    tx: Vec<CanFrame>,
}

fn read_log(path: &Path) -> Logged {
    let mut l = Logged {
        run: BTreeMap::new(),
        steps: Vec::new(),
        tx: Vec::new(),
    };
    for rec in LogReader::open(path).expect("log opens") {
        match rec.expect("record decodes") {
            LogRecord::Metadata { name, map } if name == RUN_METADATA_NAME => l.run = map,
            LogRecord::Json { channel, value, .. } if channel == POLICY_STEP_TOPIC => {
                l.steps.push(value)
            }
            LogRecord::Can {
                dir: Direction::Tx,
                frame,
                ..
            } => l.tx.push(frame),
            _ => {}
        }
    }
    l
}

/// Writes `policy`'s bundle, runs it with `lfd-run`'s own preparation on
/// the plant, and returns the log's path and contents.
fn run_kind(dir: &ScratchDir, name: &str, policy: &Policy, extra: &[&str]) -> Logged {
    let bundle = dir.path(&format!("{name}.lfdb"));
    std::fs::write(&bundle, bundle_bytes(policy, "rmp200")).expect("bundle written");
    let out = dir.path(&format!("{name}.mcap"));
    let p = prepare(&args(&bundle, &out, "2.0,0.8,0.3", extra)).expect("prepared");
    let mut bus = plant_bus();
    let summary = lfd_robot::run::run(&mut bus, p.setup, p.predictor, &p.file, &p.cfg, &|| false)
        .expect("run");
    assert!(summary.core.drive_steps > 30, "{}", summary.text());
    let r = replay(&out).expect("replays");
    assert!(r.is_exact(), "{name}: {r:?}");
    assert!(r.commands_compared > 30, "{r:?}");
    read_log(&out)
}

fn drive_steps(l: &Logged) -> Vec<&Value> {
    l.steps.iter().filter(|s| s["mode"] == "drive").collect()
}

#[test]
fn every_kind_runs_and_its_steps_name_the_sub_policy_and_support_class() {
    let dir = ScratchDir::new("run-kinds");
    let kinds = [
        (PolicyKind::Lwr, synthetic_positioning_policy(60, 3)),
        (PolicyKind::Bc, bc_positioning_policy(60, 3)),
        (PolicyKind::Fps, fps_positioning_policy(60, 3)),
        (PolicyKind::Dwl, dwl_positioning_policy(60, 3)),
    ];
    for (kind, policy) in &kinds {
        let l = run_kind(&dir, kind.as_str(), policy, &["--selection-seed", "11"]);
        let summary: PolicySummary =
            serde_json::from_str(&l.run["policy"]).expect("lfd.run policy is a summary");
        assert_eq!(summary, policy.summary());
        assert_eq!(l.run["selection_seed"], "11", "logged for every kind");
        let names: Vec<&str> = policy.sub_policies().iter().map(|s| s.name()).collect();
        let drive = drive_steps(&l);
        for s in &drive {
            let i = s["sub_policy_index"].as_u64().expect("index") as usize;
            assert_eq!(s["sub_policy"].as_str(), Some(names[i]), "{kind}: {s}");
            let d = s["support_distance"].as_f64().expect("support distance");
            let class = serde_json::to_value(policy.sub_policies()[i].support().classify(d))
                .expect("class");
            assert_eq!(s["support_class"], class, "{kind}");
            assert_eq!(s["selection_draw"].is_null(), *kind != PolicyKind::Dwl);
            assert_eq!(
                s["selection_probability"].is_null(),
                *kind != PolicyKind::Dwl
            );
        }
        for s in l.steps.iter().filter(|s| s["mode"] != "drive") {
            assert!(s["support_class"].is_null() && s["selection_draw"].is_null());
        }
        if *kind == PolicyKind::Fps {
            // Toward a goal at +y the left primitive predicts.
            assert!(drive.iter().any(|s| s["sub_policy"] == "left"), "fps");
        }
    }
}

/// Squared scaled distance from `z` to the nearest point of each source,
/// by brute force over the datasets (not the policy's trees).
fn nearest_sq_distances(policy: &Policy, z: &[f64]) -> Vec<Option<f64>> {
    let mut u = vec![0.0; z.len()];
    policy.scales().scale_into(z, &mut u);
    policy
        .sub_policies()
        .iter()
        .map(|s| {
            let d = s.dataset();
            (0..d.len())
                .map(|i| {
                    let mut p = vec![0.0; z.len()];
                    policy.scales().scale_into(d.observation(i), &mut p);
                    p.iter()
                        .zip(&u)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                })
                .reduce(f64::min)
        })
        .collect()
}

#[test]
fn a_dwl_runs_sources_are_resampled_from_its_logged_draws_and_it_replays_bit_for_bit() {
    let dir = ScratchDir::new("run-dwl");
    let policy = dwl_positioning_policy(60, 3);
    let seed = 0x5eed_u64;
    let l = run_kind(
        &dir,
        "dwl",
        &policy,
        &["--selection-seed", &seed.to_string()],
    );
    assert_eq!(l.run["selection_seed"], seed.to_string());
    let lfd_policy::Selector::Dwl(dwl) = policy.selector() else {
        panic!("a dwl policy");
    };
    let mut stream = SelectionStream::new(seed);
    let mut chosen = std::collections::BTreeSet::new();
    let drive = drive_steps(&l);
    for s in &drive {
        let draw = s["selection_draw"]
            .as_f64()
            .expect("a draw per predicting step");
        assert_eq!(
            draw.to_bits(),
            stream.next_draw().to_bits(),
            "the seed's stream"
        );
        let z: Vec<f64> = serde_json::from_value(s["z"].clone()).expect("z");
        let p = dwl
            .probabilities(&nearest_sq_distances(&policy, &z))
            .expect("probabilities");
        let i = DwlSelector::sample(&p, draw);
        assert_eq!(s["sub_policy_index"].as_u64(), Some(i as u64), "{s}");
        let logged_p = s["selection_probability"].as_f64().expect("probability");
        assert!((logged_p - p[i]).abs() <= 1e-12, "{logged_p} vs {}", p[i]);
        chosen.insert(i);
    }
    assert!(
        chosen.len() >= 2,
        "the draws picked several sources: {chosen:?}"
    );

    // Another seed samples other sources, so other commands.
    let other = run_kind(&dir, "dwl-other", &policy, &["--selection-seed", "1"]);
    let indices = |l: &Logged| -> Vec<Value> {
        drive_steps(l)
            .iter()
            .map(|s| s["sub_policy_index"].clone())
            .collect()
    };
    assert_ne!(indices(&l), indices(&other));
    assert_ne!(l.tx, other.tx);
}

#[test]
fn a_bundle_the_runtime_cannot_load_is_refused_before_any_frame_is_sent() {
    let dir = ScratchDir::new("run-refused");
    let dwl = bundle_bytes(&dwl_positioning_policy(30, 3), "rmp200");
    let lwr = bundle_bytes(&synthetic_positioning_policy(30, 3), "rmp200");
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "unknown-kind",
            edit_manifest(&lwr, |m| {
                m.replace(r#""policy_kind":"lwr""#, r#""policy_kind":"gpr""#)
            }),
            "gpr",
        ),
        (
            "kind-disagrees",
            edit_manifest(&dwl, |m| {
                m.replace(r#""policy_kind":"dwl""#, r#""policy_kind":"lwr""#)
            }),
            "lwr",
        ),
        (
            "inconsistent-roles",
            edit_manifest(&dwl, |m| {
                m.replacen(r#"{"kind":"source"}"#, r#"{"kind":"single"}"#, 1)
            }),
            "role",
        ),
    ];
    for (name, bytes, says) in cases {
        let bundle = dir.path(&format!("{name}.lfdb"));
        std::fs::write(&bundle, &bytes).expect("bundle written");
        let out = dir.path(&format!("{name}.mcap"));
        let bus = plant_bus();
        let e = prepare(&args(&bundle, &out, "2,0,0", &[])).expect_err(name);
        assert!(
            matches!(
                e,
                lfd_robot::Error::Runtime(lfd_runtime::Error::BundleRefused { .. })
            ),
            "{name}: {e}"
        );
        assert!(e.to_string().contains(says), "{name}: {e}");
        // Nothing went out and no log was begun.
        assert!(bus.sent.is_empty(), "{name}");
        assert!(!out.exists() && !dir.path(&format!("{name}.mcap.partial")).exists());
    }
}

/// The log at `from` rewritten to `to` as a build before issue 11 wrote
/// it: `/policy/step` records without `support_class` and
/// `selection_draw`, `lfd.run` without `policy` and `selection_seed`.
fn rewrite_as_older_build(from: &Path, to: &Path) {
    let records: Vec<LogRecord> = LogReader::open(from)
        .expect("log opens")
        .map(|r| r.expect("record"))
        .collect();
    let meta = records
        .iter()
        .find_map(|r| match r {
            LogRecord::Metadata { name, map } if name == lfd_log::LFD_METADATA_NAME => {
                Some(lfd_log::LogMetadata::from_map(map, from).expect("lfd record"))
            }
            _ => None,
        })
        .expect("an lfd record");
    let mut w =
        lfd_log::LogWriter::create(to, &meta, lfd_log::WriterOptions::default()).expect("writer");
    let iface = w.add_interface("sim0");
    for rec in records {
        match rec {
            LogRecord::Metadata { name, mut map } if name == RUN_METADATA_NAME => {
                map.remove("policy");
                map.remove("selection_seed");
                w.write_metadata(RUN_METADATA_NAME, map).expect("lfd.run");
            }
            LogRecord::Metadata { name, map } if name == "run_summary" => {
                w.write_metadata(&name, map).expect("summary");
            }
            LogRecord::Attachment {
                name,
                media_type,
                data,
            } => w
                .attach(&name, &media_type, T0_NS, &data)
                .expect("attachment"),
            LogRecord::Can {
                dir,
                time_ns,
                frame,
                ..
            } => w.write_can(dir, iface, time_ns, &frame).expect("frame"),
            LogRecord::Status { time_ns, rec } => w.write_status(time_ns, &rec).expect("status"),
            LogRecord::Episode { time_ns, ev } => w.write_episode(time_ns, &ev).expect("episode"),
            // Derived channels: the old log had none.
            LogRecord::Json { channel, .. } if lfd_log::foxglove::is_foxglove_topic(&channel) => {}
            LogRecord::Json {
                channel,
                time_ns,
                mut value,
            } => {
                let (schema_name, schema) = if channel == POLICY_STEP_TOPIC {
                    let o = value.as_object_mut().expect("a step is an object");
                    o.remove("support_class");
                    o.remove("selection_draw");
                    (
                        lfd_log::execution::POLICY_STEP_SCHEMA_NAME,
                        lfd_log::execution::POLICY_STEP_SCHEMA_JSON,
                    )
                } else {
                    (
                        lfd_log::execution::RUN_EVENT_SCHEMA_NAME,
                        lfd_log::execution::RUN_EVENT_SCHEMA_JSON,
                    )
                };
                w.write_json(&channel, schema_name, schema, time_ns, &value)
                    .expect("json")
            }
            _ => {}
        }
    }
    w.finish().expect("finished");
}

#[test]
fn a_log_written_before_support_class_and_selection_draw_still_replays_exactly() {
    let dir = ScratchDir::new("run-old-log");
    let l = run_kind(&dir, "lwr", &synthetic_positioning_policy(60, 3), &[]);
    assert!(
        l.steps
            .iter()
            .all(|s| s["support_class"].is_string() || s["mode"] != "drive")
    );
    let old = dir.path("old.mcap");
    rewrite_as_older_build(&dir.path("lwr.mcap"), &old);
    let o = read_log(&old);
    assert!(!o.run.contains_key("selection_seed") && !o.run.contains_key("policy"));
    assert!(o.steps.iter().all(|s| s.get("selection_draw").is_none()));
    assert_eq!(o.tx, l.tx);
    // Compared without the fields the older build did not write; an lwr
    // run needs no seed.
    let r = replay(&old).expect("replays");
    assert!(r.is_exact(), "{r:?}");
    assert!(r.commands_compared > 30);
    // A dwl log that lost its seed is refused, not replayed on a guess.
    let d = run_kind(
        &dir,
        "dwl",
        &dwl_positioning_policy(30, 3),
        &["--selection-seed", "9"],
    );
    assert!(!d.steps.is_empty());
    let old_dwl = dir.path("old-dwl.mcap");
    rewrite_as_older_build(&dir.path("dwl.mcap"), &old_dwl);
    let e = replay(&old_dwl).expect_err("no seed");
    assert!(e.to_string().contains("selection_seed"), "{e}");
}
