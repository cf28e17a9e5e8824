//! The committed fixture bundle, defined once: `examples/gen_fixtures.rs`
//! writes it and `tests/fixtures.rs` checks the committed copy is fresh.

use lfd_policy::synthetic::{positioning_demonstrations, queries_near};
use lfd_policy::{
    BundleInfo, KernelScales, LwrPolicy, Policy, ProvenanceEntry, Selector, SubPolicy,
    SubPolicyRole, SupportReport, default_bandwidth_grid, loocv,
};
use lfd_task::Positioning;
use sha2::{Digest, Sha256};

/// Path of the bundle, relative to the workspace root.
pub const BUNDLE_PATH: &str = "fixtures/bundles/positioning-small.lfdb";
/// Path of its readable expectation.
pub const EXPECT_PATH: &str = "fixtures/bundles/positioning-small.expect.json";

/// Goals of the five synthetic demonstrations (x m, y m, theta rad).
const GOALS: [(f64, f64, f64); 5] = [
    (2.2, 1.5, 0.8),
    (2.4, -1.8, -0.9),
    (1.2, 2.0, 2.0),
    (3.0, 0.2, 0.0),
    (2.0, -0.5, -1.0),
];

/// The bundle bytes and the expectation text.
pub fn positioning_small() -> (Vec<u8>, String) {
    let task = Positioning::new();
    let demos =
        positioning_demonstrations(&task, &GOALS, 60, 42).expect("synthetic demonstrations");
    let mut hasher = Sha256::new();
    for v in demos.observations().iter().chain(demos.actions()) {
        hasher.update(v.to_le_bytes());
    }
    let dataset_sha = format!("{:x}", hasher.finalize());
    let scales = KernelScales::from_datasets(&[&demos]).expect("scales");
    let support = SupportReport::compute(&demos, &scales)
        .expect("support")
        .stats;
    let grid = default_bandwidth_grid(&support);
    let cv = loocv(&demos, &scales, &grid).expect("loocv");
    let lwr = LwrPolicy::fit_with_scales(demos.clone(), scales, cv.best_bandwidth).expect("fit");
    let policy = Policy::new(
        &task,
        vec![SubPolicy::lwr("main", SubPolicyRole::Single, lwr)],
        Selector::Single,
    )
    .expect("policy");
    let info = BundleInfo {
        software_version: "fixture-generator".into(),
        robot_profile: Some("rmp200".into()),
        provenance: vec![ProvenanceEntry {
            name: "synthetic:positioning_demonstrations(goals=5, steps=60, seed=42)".into(),
            sha256: dataset_sha,
        }],
        dwl_history: Vec::new(),
    };
    let bytes = policy.to_bundle_bytes(&info).expect("bundle");
    let samples: Vec<serde_json::Value> = queries_near(&demos, 5, 0.05, 7)
        .into_iter()
        .map(|z| {
            let p = policy.predict(&z).expect("prediction");
            serde_json::json!({
                "z": z,
                "action": p.action,
                "support_distance": p.support_distance,
                "predicting_point_id": p.predicting_point_id,
                "support_class": format!("{:?}", support.classify(p.support_distance)),
            })
        })
        .collect();
    let expect = serde_json::json!({
        "what": "LWR policy for `positioning` v1 fitted on 5 synthetic go-to-goal demonstrations (300 points); bandwidth by LOOCV over the default 16-value grid",
        "bundle": BUNDLE_PATH,
        "bundle_sha256": format!("{:x}", Sha256::digest(&bytes[..bytes.len() - 32])),
        "bundle_bytes": bytes.len(),
        "task": "positioning",
        "task_version": 1,
        "points": demos.len(),
        "bandwidth": cv.best_bandwidth,
        "loocv_mse": cv.best_mse,
        "support_lambda": support.lambda,
        "predictions": samples,
    });
    let text = serde_json::to_string_pretty(&expect).expect("json") + "\n";
    (bytes, text)
}
