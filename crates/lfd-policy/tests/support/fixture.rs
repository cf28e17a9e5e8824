//! The committed fixture bundles, one per policy kind, defined once:
//! `examples/gen_fixtures.rs` writes them and `tests/fixtures.rs` checks
//! that the committed copies are fresh.
//!
//! Every fixture is for the `positioning` task, small (at most a few
//! hundred points) and deterministic: synthetic go-to-goal demonstrations
//! from [`lfd_policy::synthetic`], fitted the way `lfd fit` fits each kind
//! (LOOCV bandwidths, FPS selection by 10-fold cross-validation), with an
//! expectation file of a few predictions beside each bundle.

use lfd_policy::synthetic::{SplitMix64, positioning_demonstrations, queries_near};
use lfd_policy::{
    BcPolicy, BundleInfo, CritiqueParams, CritiqueStep, Dataset, DwlParams, DwlSelector,
    FpsSelector, KernelScales, LwrPolicy, PointMeta, Policy, PolicyKind, ProvenanceEntry, Selector,
    SourceKind, SubPolicy, SubPolicyRole, SupportReport, default_bandwidth_grid, loocv,
    tune_fps_bandwidth,
};
use lfd_task::Positioning;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};

/// Path of the `lwr` bundle, relative to the workspace root.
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

/// One committed fixture: where it goes, its kind, its bytes and its
/// expectation text.
pub struct Fixture {
    /// The policy kind the bundle holds.
    pub kind: PolicyKind,
    /// Bundle path, relative to the workspace root.
    pub bundle_path: &'static str,
    /// Expectation path, relative to the workspace root.
    pub expect_path: &'static str,
    /// The bundle bytes.
    pub bytes: Vec<u8>,
    /// The expectation text (pretty JSON).
    pub expect: String,
}

/// Every fixture, one per kind, in [`PolicyKind::ALL`] order.
pub fn all() -> Vec<Fixture> {
    let (bytes, expect) = positioning_small();
    vec![
        Fixture {
            kind: PolicyKind::Lwr,
            bundle_path: BUNDLE_PATH,
            expect_path: EXPECT_PATH,
            bytes,
            expect,
        },
        positioning_bc(),
        positioning_fps(),
        positioning_dwl(),
    ]
}

fn demonstrations() -> Dataset {
    positioning_demonstrations(&Positioning::new(), &GOALS, 60, 42)
        .expect("synthetic demonstrations")
}

/// Hex SHA-256 of a dataset's values (its provenance hash).
fn dataset_sha(d: &Dataset) -> String {
    let mut hasher = Sha256::new();
    for v in d.observations().iter().chain(d.actions()) {
        hasher.update(v.to_le_bytes());
    }
    format!("{:x}", hasher.finalize())
}

/// Synthetic points from other goals, as feedback of `source`: ids start
/// at `first_id`, primitive label `primitive` (or none).
fn feedback_points(
    goals: &[(f64, f64, f64)],
    steps: usize,
    seed: u64,
    source: SourceKind,
    first_id: u64,
    primitive: Option<&str>,
) -> Dataset {
    let d = positioning_demonstrations(&Positioning::new(), goals, steps, seed)
        .expect("synthetic feedback points");
    retag(&d, |i, m| PointMeta {
        id: first_id + i as u64,
        source,
        teacher: "synthetic-teacher".into(),
        primitive: primitive.map(str::to_owned),
        critique_scale: m.critique_scale,
    })
}

/// The points of `d` with new metadata.
fn retag(d: &Dataset, meta: impl Fn(usize, &PointMeta) -> PointMeta) -> Dataset {
    let mut out = Dataset::new(d.obs_dim(), d.action_dim()).expect("dims");
    for i in 0..d.len() {
        out.push(meta(i, d.meta(i)), d.observation(i), d.action(i))
            .expect("valid point");
    }
    out
}

/// LWR on `d` with the shared `scales`, bandwidth by LOOCV over the default
/// grid of `d`'s own support (as `lfd fit` fits each sub-policy).
fn lwr_fit(d: &Dataset, scales: &KernelScales) -> LwrPolicy {
    let support = SupportReport::compute(d, scales).expect("support").stats;
    let cv = loocv(d, scales, &default_bandwidth_grid(&support)).expect("loocv");
    LwrPolicy::fit_with_scales(d.clone(), scales.clone(), cv.best_bandwidth).expect("fit")
}

fn info(provenance: &[(&str, &Dataset)]) -> BundleInfo {
    BundleInfo {
        software_version: "fixture-generator".into(),
        robot_profile: Some("rmp200".into()),
        provenance: provenance
            .iter()
            .map(|(name, d)| ProvenanceEntry {
                name: (*name).to_owned(),
                sha256: dataset_sha(d),
            })
            .collect(),
        dwl_history: Vec::new(),
    }
}

/// One prediction as the expectation records it; `draw` samples a DWL
/// source.
pub fn prediction_json(policy: &Policy, z: &[f64], draw: Option<f64>) -> Value {
    let p = match draw {
        Some(d) => policy.predict_sampled(z, d),
        None => policy.predict(z),
    }
    .expect("prediction");
    let i = p.sub_policy_index.expect("a policy names its sub-policy");
    let sub = &policy.sub_policies()[i];
    json!({
        "z": z,
        "draw": draw,
        "action": p.action,
        "sub_policy": sub.name(),
        "sub_policy_index": i,
        "selection_probability": p.selection_probability,
        "support_distance": p.support_distance,
        "support_class": sub.support().classify(p.support_distance),
        "predicting_point_id": p.predicting_point_id,
        "critique_scale": p.critique_scale,
    })
}

fn finish(
    kind: PolicyKind,
    name: &'static str,
    what: &str,
    policy: &Policy,
    info: &BundleInfo,
    details: Value,
    predictions: Vec<Value>,
) -> Fixture {
    assert_eq!(policy.kind(), kind);
    let bytes = policy.to_bundle_bytes(info).expect("bundle");
    let (bundle_path, expect_path) = paths(name);
    let expect = json!({
        "what": what,
        "bundle": bundle_path,
        "bundle_sha256": format!("{:x}", Sha256::digest(&bytes[..bytes.len() - 32])),
        "bundle_bytes": bytes.len(),
        "policy_kind": kind,
        "task": policy.task_name(),
        "task_version": policy.task_version(),
        "policy": policy.summary(),
        "details": details,
        "predictions": predictions,
    });
    let expect = serde_json::to_string_pretty(&expect).expect("json") + "\n";
    Fixture {
        kind,
        bundle_path,
        expect_path,
        bytes,
        expect,
    }
}

fn paths(name: &'static str) -> (&'static str, &'static str) {
    match name {
        "bc" => (
            "fixtures/bundles/positioning-bc.lfdb",
            "fixtures/bundles/positioning-bc.expect.json",
        ),
        "fps" => (
            "fixtures/bundles/positioning-fps.lfdb",
            "fixtures/bundles/positioning-fps.expect.json",
        ),
        _ => (
            "fixtures/bundles/positioning-dwl.lfdb",
            "fixtures/bundles/positioning-dwl.expect.json",
        ),
    }
}

/// `lwr`: the bundle and the expectation text.
pub fn positioning_small() -> (Vec<u8>, String) {
    let task = Positioning::new();
    let demos = demonstrations();
    let dataset_sha = dataset_sha(&demos);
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

/// `bc`: the five demonstrations, critiqued once along a bad segment (20
/// steps toward another goal, run through the uncritiqued policy; Algorithm
/// 2 with kappa 0.1), so the points that predicted it have scales > 1.
pub fn positioning_bc() -> Fixture {
    let task = Positioning::new();
    let demos = demonstrations();
    let scales = KernelScales::from_datasets(&[&demos]).expect("scales");
    let before = BcPolicy::fit_with_scales(demos.clone(), scales.clone()).expect("fit");
    let segment = positioning_demonstrations(&task, &[(2.6, -1.0, -0.5)], 20, 3).expect("segment");
    let steps: Vec<CritiqueStep> = (0..segment.len())
        .map(|i| {
            let p = before.predict(segment.observation(i)).expect("prediction");
            CritiqueStep {
                point_id: p.predicting_point_id,
                sq_distance: p.predicting_sq_distance,
            }
        })
        .collect();
    let params = CritiqueParams::default();
    let mut critiqued = demos.clone();
    let report = critiqued.apply_critique(&steps, &params).expect("critique");
    let bc = BcPolicy::fit_with_scales(critiqued, scales).expect("fit");
    let policy = Policy::new(
        &task,
        vec![SubPolicy::bc("bc", SubPolicyRole::Single, bc)],
        Selector::Single,
    )
    .expect("policy");
    let mut queries = queries_near(&demos, 4, 0.05, 7);
    queries.extend([0, 10, 19].map(|i| segment.observation(i).to_vec()));
    let predictions = queries
        .iter()
        .map(|z| prediction_json(&policy, z, None))
        .collect();
    let details = json!({
        "points": demos.len(),
        "critique": {
            "kappa": params.kappa,
            "sq_distance_floor": params.sq_distance_floor,
            "segment": "positioning_demonstrations(goals=[(2.6, -1.0, -0.5)], steps=20, seed=3), predicted by the uncritiqued policy",
            "steps": steps.len(),
            "raised": report.raised.iter().map(|(id, b, a)| json!({"id": id, "before": b, "after": a})).collect::<Vec<_>>(),
        },
        "predictions_note": "the last three queries are steps 0, 10 and 19 of the critiqued segment",
    });
    finish(
        PolicyKind::Bc,
        "bc",
        "BC (critique-scaled 1-NN) policy for `positioning` v1 on the 5 synthetic demonstrations of positioning-small (300 points), after one critique of a 20-step segment",
        &policy,
        &info(&[(
            "synthetic:positioning_demonstrations(goals=5, steps=60, seed=42)",
            &demos,
        )]),
        details,
        predictions,
    )
}

/// `fps`: two primitives (`left`: goals 0, 2, 3; `right`: goals 1, 4) and
/// a feedback sub-policy of `left` holding 30 correction points.
pub fn positioning_fps() -> Fixture {
    let task = Positioning::new();
    let demos = demonstrations();
    let side = |m: &PointMeta| match m.primitive.as_deref() {
        Some("goal-1" | "goal-4") => "right",
        _ => "left",
    };
    let labelled = retag(&demos, |_, m| PointMeta {
        primitive: Some(side(m).to_owned()),
        ..m.clone()
    });
    let left = labelled.filter(|m| m.primitive.as_deref() == Some("left"));
    let right = labelled.filter(|m| m.primitive.as_deref() == Some("right"));
    let feedback = feedback_points(
        &[(2.8, 1.2, 0.4)],
        30,
        44,
        SourceKind::Correction,
        1000,
        Some("left"),
    );
    let parts = [&left, &right, &feedback];
    let scales = KernelScales::from_datasets(&parts).expect("scales");
    let mut whole = labelled.clone();
    whole.extend_from(&feedback).expect("distinct ids");
    let support = SupportReport::compute(&whole, &scales)
        .expect("support")
        .stats;
    let tuning = tune_fps_bandwidth(&parts, &scales, &default_bandwidth_grid(&support), 10)
        .expect("FPS tuning");
    let roles = [
        ("left", SubPolicyRole::Primitive { feedback: Some(2) }),
        ("right", SubPolicyRole::Primitive { feedback: None }),
        ("feedback:left", SubPolicyRole::Feedback { primitive: 0 }),
    ];
    let subs = parts
        .iter()
        .zip(roles)
        .map(|(d, (name, role))| SubPolicy::lwr(name, role, lwr_fit(d, &scales)))
        .collect();
    let policy = Policy::new(
        &task,
        subs,
        Selector::Fps(FpsSelector::new(tuning.best_bandwidth).expect("bandwidth")),
    )
    .expect("policy");
    let predictions = parts
        .iter()
        .enumerate()
        .flat_map(|(k, d)| queries_near(d, 2, 0.02, 70 + k as u64))
        .map(|z| prediction_json(&policy, &z, None))
        .collect();
    let details = json!({
        "selection_bandwidth": tuning.best_bandwidth,
        "selection_error_rate": tuning.best_error_rate,
        "selection_folds": 10,
        "bandwidths": policy.sub_policies().iter().map(|s| s.bandwidth()).collect::<Vec<_>>(),
        "predictions_note": "two queries near each sub-policy's data, in sub-policy order",
    });
    finish(
        PolicyKind::Fps,
        "fps",
        "FPS policy for `positioning` v1: primitives `left` (goals 0, 2, 3 of positioning-small) and `right` (goals 1, 4), and `feedback:left` (30 synthetic correction points toward (2.8, 1.2, 0.4)); bandwidths by LOOCV, selection bandwidth by 10-fold cross-validation",
        &policy,
        &info(&[
            (
                "synthetic:positioning_demonstrations(goals=5, steps=60, seed=42)",
                &demos,
            ),
            (
                "synthetic:corrections(goals=[(2.8, 1.2, 0.4)], steps=30, seed=44)",
                &feedback,
            ),
        ]),
        details,
        predictions,
    )
}

/// `dwl`: three sources (the demonstrations, positive credit, corrections)
/// with unequal log weights, as after some weight updates.
pub fn positioning_dwl() -> Fixture {
    let task = Positioning::new();
    let demos = demonstrations();
    let credit = feedback_points(
        &[(2.8, 1.2, 0.4), (1.8, -1.2, -0.6)],
        30,
        45,
        SourceKind::PositiveCredit,
        1000,
        None,
    );
    let corrections = feedback_points(
        &[(2.5, 0.8, 1.0)],
        40,
        46,
        SourceKind::Correction,
        2000,
        None,
    );
    let sources = [&demos, &credit, &corrections];
    let scales = KernelScales::from_datasets(&sources).expect("scales");
    let subs = sources
        .iter()
        .zip(["demo", "feedback_p", "feedback_c"])
        .map(|(d, name)| SubPolicy::lwr(name, SubPolicyRole::Source, lwr_fit(d, &scales)))
        .collect();
    let mut dwl = DwlSelector::new(3, DwlParams::new(0.1)).expect("dwl");
    dwl.log_weights = vec![0.0, -0.6, -1.5];
    let policy = Policy::new(&task, subs, Selector::Dwl(dwl)).expect("policy");
    let queries: Vec<Vec<f64>> = sources
        .iter()
        .enumerate()
        .flat_map(|(k, d)| queries_near(d, 2, 0.02, 80 + k as u64))
        .collect();
    let mut draws = SplitMix64::new(11);
    let predictions = queries
        .iter()
        .map(|z| prediction_json(&policy, z, None))
        .chain(
            queries
                .iter()
                .map(|z| prediction_json(&policy, z, Some(draws.uniform()))),
        )
        .collect();
    let details = json!({
        "selection_bandwidth": 0.1,
        "log_weights": [0.0, -0.6, -1.5],
        "bandwidths": policy.sub_policies().iter().map(|s| s.bandwidth()).collect::<Vec<_>>(),
        "predictions_note": "two queries near each source's data, in source order: first deterministic (the most probable source), then the same queries sampled with draws from SplitMix64(11)",
    });
    finish(
        PolicyKind::Dwl,
        "dwl",
        "DWL policy for `positioning` v1: sources `demo` (the 5 demonstrations of positioning-small), `feedback_p` (60 synthetic positive-credit points) and `feedback_c` (40 synthetic correction points), log weights [0, -0.6, -1.5], selection bandwidth 0.1",
        &policy,
        &info(&[
            (
                "synthetic:positioning_demonstrations(goals=5, steps=60, seed=42)",
                &demos,
            ),
            (
                "synthetic:positive_credit(goals=[(2.8, 1.2, 0.4), (1.8, -1.2, -0.6)], steps=30, seed=45)",
                &credit,
            ),
            (
                "synthetic:corrections(goals=[(2.5, 0.8, 1.0)], steps=40, seed=46)",
                &corrections,
            ),
        ]),
        details,
        predictions,
    )
}
