//! The committed fixture bundles, one per policy kind, are fresh
//! (regenerating them gives the same bytes), load for their task with the
//! kind they name, predict what their expectation files say, and agree
//! with the brute-force predictions.

#[path = "support/fixture.rs"]
mod fixture;

use std::path::PathBuf;

use lfd_policy::{BundleCheck, PolicyBundle, PolicyKind};
use lfd_task::Positioning;
use serde_json::Value;

const REGENERATE: &str = "run `cargo run -p lfd-policy --example gen_fixtures`";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn load(bytes: &[u8]) -> PolicyBundle {
    let task = Positioning::new();
    PolicyBundle::from_bytes(
        bytes,
        &BundleCheck {
            task: &task,
            robot_profile: Some("rmp200"),
        },
    )
    .expect("loads")
}

#[test]
fn every_kind_has_one_fixture() {
    let kinds: Vec<PolicyKind> = fixture::all().iter().map(|f| f.kind).collect();
    assert_eq!(kinds, PolicyKind::ALL);
}

#[test]
fn committed_fixture_bundles_are_fresh_and_load_with_their_kind() {
    for f in fixture::all() {
        let committed = std::fs::read(root().join(f.bundle_path))
            .unwrap_or_else(|e| panic!("{}: {e}: {REGENERATE}", f.bundle_path));
        assert!(
            committed == f.bytes,
            "{} is stale: {REGENERATE}",
            f.bundle_path
        );
        let committed_expect = std::fs::read_to_string(root().join(f.expect_path))
            .unwrap_or_else(|e| panic!("{}: {e}: {REGENERATE}", f.expect_path));
        assert_eq!(
            committed_expect, f.expect,
            "{} is stale: {REGENERATE}",
            f.expect_path
        );
        let bundle = load(&committed);
        assert_eq!(bundle.policy.kind(), f.kind, "{}", f.bundle_path);
        assert_eq!(bundle.info.robot_profile.as_deref(), Some("rmp200"));
        assert!(!bundle.info.provenance.is_empty(), "{}", f.bundle_path);
    }
}

#[test]
fn the_lwr_fixture_holds_the_300_demonstration_points() {
    let (bytes, _) = fixture::positioning_small();
    let bundle = load(&bytes);
    assert_eq!(bundle.policy.sub_policies()[0].dataset().len(), 300);
}

/// Each kind's fixture has the structure its kind needs: BC points with
/// raised critique scales, FPS primitives with a feedback sub-policy, DWL
/// sources with unequal weights.
#[test]
fn each_fixture_exercises_its_kind() {
    for f in fixture::all() {
        let bundle = load(&f.bytes);
        let subs = bundle.policy.sub_policies();
        let expect: Value = serde_json::from_str(&f.expect).expect("json");
        let predictions = expect["predictions"].as_array().expect("predictions");
        let used: std::collections::BTreeSet<u64> = predictions
            .iter()
            .filter_map(|p| p["sub_policy_index"].as_u64())
            .collect();
        match f.kind {
            PolicyKind::Lwr => assert_eq!(subs.len(), 1),
            PolicyKind::Bc => {
                let raised = subs[0]
                    .dataset()
                    .metas()
                    .iter()
                    .filter(|m| m.critique_scale > 1.0)
                    .count();
                assert!(raised >= 3, "{raised} critiqued points");
                // The critique changes what predicts somewhere along the
                // recorded queries: the same points with every scale 1 pick
                // another point for at least one of them.
                let mut plain = subs[0].dataset().clone();
                for id in plain.metas().iter().map(|m| m.id).collect::<Vec<_>>() {
                    plain.set_critique_scale(id, 1.0).expect("valid");
                }
                let plain = lfd_policy::BcPolicy::fit_with_scales(plain, subs[0].scales().clone())
                    .expect("fit");
                let changed = predictions
                    .iter()
                    .filter(|p| {
                        let z = numbers(&p["z"]);
                        Some(plain.predict(&z).expect("prediction").predicting_point_id)
                            != p["predicting_point_id"].as_u64()
                    })
                    .count();
                assert!(changed >= 1, "the critique changed no recorded prediction");
            }
            PolicyKind::Fps => {
                let roles: Vec<_> = subs.iter().map(|s| s.role()).collect();
                assert_eq!(
                    roles,
                    [
                        lfd_policy::SubPolicyRole::Primitive { feedback: Some(2) },
                        lfd_policy::SubPolicyRole::Primitive { feedback: None },
                        lfd_policy::SubPolicyRole::Feedback { primitive: 0 },
                    ]
                );
                assert_eq!(used.len(), 3, "every sub-policy predicts somewhere");
            }
            PolicyKind::Dwl => {
                let lfd_policy::Selector::Dwl(d) = bundle.policy.selector() else {
                    panic!("a dwl bundle has a DWL selector");
                };
                assert_eq!(d.log_weights.len(), 3);
                assert!(d.log_weights.windows(2).all(|w| w[0] != w[1]));
                assert!(used.len() >= 2, "sampling reaches more than one source");
            }
        }
    }
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// The loaded bundles predict exactly what the expectation files record,
/// and the tree path agrees with brute force (identical for BC, within
/// 1e-6 of the action range otherwise).
#[test]
fn loaded_fixtures_reproduce_their_expectations_and_match_brute_force() {
    for f in fixture::all() {
        let bundle = load(&f.bytes);
        let policy = &bundle.policy;
        let expect: Value = serde_json::from_str(&f.expect).expect("json");
        let predictions = expect["predictions"].as_array().expect("predictions");
        assert!(predictions.len() >= 5, "{}", f.expect_path);
        for p in predictions {
            let z = numbers(&p["z"]);
            let draw = p.get("draw").and_then(Value::as_f64);
            let got = match draw {
                Some(d) => policy.predict_sampled(&z, d),
                None => policy.predict(&z),
            }
            .expect("prediction");
            assert_eq!(
                got.action,
                numbers(&p["action"]),
                "{} at {z:?}",
                f.expect_path
            );
            assert_eq!(
                Some(got.predicting_point_id),
                p["predicting_point_id"].as_u64()
            );
            if let Some(i) = p.get("sub_policy_index") {
                assert_eq!(got.sub_policy_index.map(|i| i as u64), i.as_u64());
            }
            let exact = policy.predict_exact(&z, draw).expect("prediction");
            if f.kind == PolicyKind::Bc {
                assert_eq!(got, exact, "{} at {z:?}", f.expect_path);
            } else {
                assert_eq!(got.sub_policy_index, exact.sub_policy_index);
                let sub = &policy.sub_policies()[got.sub_policy_index.unwrap_or(0)];
                for ((a, b), r) in got
                    .action
                    .iter()
                    .zip(&exact.action)
                    .zip(sub.dataset().action_ranges())
                {
                    assert!((a - b).abs() <= 1e-6 * r, "{} at {z:?}", f.expect_path);
                }
            }
        }
    }
}
