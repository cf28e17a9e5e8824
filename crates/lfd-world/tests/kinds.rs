//! Simulated executions of every policy kind go through the runtime's loop:
//! a dwl execution samples its sources from the spec's `selection_seed`, so
//! the same spec gives the same episode and log bytes, another seed other
//! sources, and the log replays bit for bit.

use std::path::Path;

use lfd_log::execution::{POLICY_STEP_TOPIC, RUN_METADATA_NAME};
use lfd_log::{LogReader, LogRecord};
use lfd_world::{DEMONSTRATION_GOALS, EpisodeSpec, PositioningWorld, selection_seed_for};

use lfd_testkit::bundles::{
    bc_positioning_policy, bundle_file, dwl_positioning_policy, fps_positioning_policy,
};

fn steps_and_seed(bytes: &[u8]) -> (Vec<serde_json::Value>, Option<String>) {
    let mut steps = Vec::new();
    let mut seed = None;
    for rec in LogReader::from_reader(bytes, Path::new("sim.mcap")) {
        match rec.expect("record") {
            LogRecord::Json { channel, value, .. } if channel == POLICY_STEP_TOPIC => {
                steps.push(value)
            }
            LogRecord::Metadata { name, map } if name == RUN_METADATA_NAME => {
                seed = map.get("selection_seed").cloned();
            }
            _ => {}
        }
    }
    (steps, seed)
}

#[test]
fn a_simulated_dwl_execution_is_reproducible_from_its_spec() {
    let w = PositioningWorld::positioning().expect("world");
    let policy = dwl_positioning_policy(60, 3);
    let bundle = bundle_file(&policy, "rmp200");
    let spec = EpisodeSpec::execution(7, DEMONSTRATION_GOALS[0], 3);
    assert_eq!(spec.selection_seed, selection_seed_for(3, 7));
    assert_ne!(
        spec.selection_seed,
        EpisodeSpec::execution(8, DEMONSTRATION_GOALS[0], 3).selection_seed,
        "episodes draw unrelated streams"
    );
    let a = w.run_execution(&spec, &policy, &bundle).expect("runs");
    let b = w.run_execution(&spec, &policy, &bundle).expect("runs");
    assert_eq!(a, b, "same spec, same episode and log bytes");
    let log = a.log.as_ref().expect("log");
    let (steps, seed) = steps_and_seed(&log.bytes);
    assert_eq!(seed, Some(spec.selection_seed.to_string()));
    let drive: Vec<_> = steps.iter().filter(|s| s["mode"] == "drive").collect();
    assert!(drive.len() > 20);
    assert!(drive.iter().all(|s| s["selection_draw"].is_f64()));
    let r = lfd_runtime::replay_reader(&log.bytes[..], Path::new("sim.mcap")).expect("replays");
    assert!(r.is_exact(), "{r:?}");

    let mut other = spec.clone();
    other.selection_seed ^= 1;
    let c = w.run_execution(&other, &policy, &bundle).expect("runs");
    let sources = |e: &lfd_world::EpisodeResult| -> Vec<Option<usize>> {
        e.steps
            .iter()
            .map(|s| s.prediction.as_ref().and_then(|p| p.sub_policy_index))
            .collect()
    };
    assert_ne!(
        sources(&a),
        sources(&c),
        "another seed samples other sources"
    );
}

#[test]
fn simulated_bc_and_fps_executions_name_their_sub_policies() {
    let w = PositioningWorld::positioning().expect("world");
    for (policy, names) in [
        (bc_positioning_policy(60, 3), &["bc"][..]),
        (
            fps_positioning_policy(60, 3),
            &["left", "right", "left-feedback"][..],
        ),
    ] {
        let bundle = bundle_file(&policy, "rmp200");
        let spec = EpisodeSpec::execution(1, DEMONSTRATION_GOALS[0], 3);
        let res = w.run_execution(&spec, &policy, &bundle).expect("runs");
        let predicted: Vec<_> = res
            .steps
            .iter()
            .filter_map(|s| s.prediction.as_ref())
            .collect();
        assert!(!predicted.is_empty());
        for p in predicted {
            let name = p.sub_policy.as_deref().expect("named");
            assert!(names.contains(&name), "{name}");
        }
        let (steps, seed) = steps_and_seed(&res.log.as_ref().expect("log").bytes);
        assert!(seed.is_some(), "logged for every kind");
        assert!(steps.iter().all(|s| s["selection_draw"].is_null()));
    }
}
