//! Bundle round trips and refusals, and the composite policy (FPS, DWL).

use lfd_policy::synthetic::{positioning_demonstrations, queries_near, trajectory_dataset};
use lfd_policy::{
    BUNDLE_FORMAT_VERSION, BcPolicy, BundleCheck, BundleInfo, Dataset, DwlParams, DwlSelector,
    Error, FpsSelector, KernelScales, LwrPolicy, Policy, PolicyBundle, ProvenanceEntry, Selector,
    SubPolicy, SubPolicyRole, fps_route, tune_fps_bandwidth,
};
use lfd_task::{Positioning, Task, TrajectoryFollowing};

fn goals() -> Vec<(f64, f64, f64)> {
    vec![
        (2.0, 1.0, 0.5),
        (2.5, -1.5, -1.0),
        (1.5, 2.0, 2.0),
        (3.0, 0.0, 0.0),
    ]
}

fn info() -> BundleInfo {
    BundleInfo {
        software_version: "test 0.0.0".into(),
        robot_profile: Some("rmp200".into()),
        provenance: vec![ProvenanceEntry {
            name: "dataset:test".into(),
            sha256: "ab".repeat(32),
        }],
        dwl_history: Vec::new(),
    }
}

fn single_policy(task: &Positioning) -> Policy {
    let d = positioning_demonstrations(task, &goals(), 120, 9).expect("demos");
    let lwr = LwrPolicy::fit(d, 0.05).expect("fit");
    Policy::new(
        task,
        vec![SubPolicy::lwr("main", SubPolicyRole::Single, lwr)],
        Selector::Single,
    )
    .expect("policy")
}

fn check<'a>(task: &'a dyn Task) -> BundleCheck<'a> {
    BundleCheck {
        task,
        robot_profile: Some("rmp200"),
    }
}

#[test]
fn round_trip_predicts_identically_and_is_deterministic() {
    let task = Positioning::new();
    let policy = single_policy(&task);
    let bytes = policy.to_bundle_bytes(&info()).expect("bytes");
    assert!(
        bytes == policy.to_bundle_bytes(&info()).expect("bytes"),
        "writing is deterministic"
    );
    let back = PolicyBundle::from_bytes(&bytes, &check(&task)).expect("valid bundle");
    assert_eq!(back.info, info());
    assert_eq!(back.sha256.len(), 64);
    let again = back.policy.to_bundle_bytes(&info()).expect("bytes");
    assert!(bytes == again, "read then write gives the same bytes");
    for q in queries_near(policy.sub_policies()[0].dataset(), 100, 0.1, 4) {
        assert_eq!(
            policy.predict(&q).expect("ok"),
            back.policy.predict(&q).expect("ok")
        );
    }
    let manifest = PolicyBundle::manifest_json(&bytes).expect("json");
    assert!(manifest.contains("\"goal_distance_sq\"") && manifest.contains("dataset:test"));
}

#[test]
fn refusals_say_which_check_failed() {
    let task = Positioning::new();
    let bytes = single_policy(&task)
        .to_bundle_bytes(&info())
        .expect("bytes");

    let mut corrupt = bytes.clone();
    let mid = corrupt.len() / 2;
    corrupt[mid] ^= 0x01;
    assert!(matches!(
        PolicyBundle::from_bytes(&corrupt, &check(&task)),
        Err(Error::ChecksumMismatch { .. })
    ));

    let mut version = bytes.clone();
    version[8..12].copy_from_slice(&(BUNDLE_FORMAT_VERSION + 1).to_le_bytes());
    assert!(matches!(
        PolicyBundle::from_bytes(&version, &check(&task)),
        Err(Error::UnsupportedFormatVersion { found, .. }) if found == BUNDLE_FORMAT_VERSION + 1
    ));

    let mut magic = bytes.clone();
    magic[1] = b'X';
    assert!(matches!(
        PolicyBundle::from_bytes(&magic, &check(&task)),
        Err(Error::NotABundle { .. })
    ));
    assert!(matches!(
        PolicyBundle::from_bytes(&bytes[..5], &check(&task)),
        Err(Error::NotABundle { .. })
    ));
    assert!(matches!(
        PolicyBundle::from_bytes(&bytes[..bytes.len() - 1], &check(&task)),
        Err(Error::ChecksumMismatch { .. })
    ));
    assert!(matches!(
        PolicyBundle::from_bytes(&bytes[..20], &check(&task)),
        Err(Error::Truncated { .. } | Error::ChecksumMismatch { .. })
    ));

    let other = TrajectoryFollowing::new();
    let err = PolicyBundle::from_bytes(&bytes, &check(&other)).expect_err("other task");
    assert!(
        matches!(&err, Error::TaskMismatch { found_name, .. } if found_name == "positioning"),
        "{err}"
    );
    assert!(err.to_string().contains("trajectory-following"));

    let augmented = Positioning::with_current_action();
    assert!(matches!(
        PolicyBundle::from_bytes(&bytes, &check(&augmented)),
        Err(Error::TaskMismatch { .. })
    ));

    let wrong_robot = BundleCheck {
        task: &task,
        robot_profile: Some("rmp100"),
    };
    assert!(matches!(
        PolicyBundle::from_bytes(&bytes, &wrong_robot),
        Err(Error::RobotProfileMismatch { .. })
    ));
    let any_robot = BundleCheck {
        task: &task,
        robot_profile: None,
    };
    assert!(PolicyBundle::from_bytes(&bytes, &any_robot).is_ok());
}

/// A task that claims the positioning name and version but has another
/// observation layout: the spec check must catch it.
#[derive(Debug)]
struct Impostor;

impl Task for Impostor {
    fn name(&self) -> &'static str {
        "positioning"
    }
    fn version(&self) -> u32 {
        1
    }
    fn observation_spec(&self) -> lfd_task::ObservationSpec {
        lfd_task::ObservationSpec::from_pairs(&[
            ("goal_distance", "m"),
            ("goal_bearing", "rad"),
            ("heading_error", "rad"),
        ])
    }
    fn action_spec(&self) -> lfd_task::ActionSpec {
        Positioning::new().action_spec()
    }
    fn observation(
        &self,
        s: &lfd_task::RobotState,
        c: &lfd_task::TaskContext,
    ) -> Result<Vec<f64>, lfd_task::Error> {
        Positioning::new().observation(s, c)
    }
    fn is_success(
        &self,
        s: &lfd_task::RobotState,
        c: &lfd_task::TaskContext,
    ) -> Result<bool, lfd_task::Error> {
        Positioning::new().is_success(s, c)
    }
    fn metrics(
        &self,
        t: &[lfd_task::TraceStep],
        c: &lfd_task::TaskContext,
    ) -> Result<lfd_task::TaskMetrics, lfd_task::Error> {
        Positioning::new().metrics(t, c)
    }
}

#[test]
fn a_different_observation_spec_under_the_same_name_is_refused() {
    let task = Positioning::new();
    let bytes = single_policy(&task)
        .to_bundle_bytes(&info())
        .expect("bytes");
    let err = PolicyBundle::from_bytes(
        &bytes,
        &BundleCheck {
            task: &Impostor,
            robot_profile: None,
        },
    )
    .expect_err("spec differs");
    assert!(
        matches!(
            err,
            Error::SpecMismatch {
                what: "observation",
                ..
            }
        ),
        "{err}"
    );
}

/// Three "primitives" in separate regions of a 3-D space, plus an empty
/// feedback dataset for the first.
fn primitives() -> (Vec<Dataset>, KernelScales) {
    let base = trajectory_dataset(900, 3, 21).expect("dataset");
    let parts: Vec<Dataset> = (0..3)
        .map(|k| {
            let mut part = Dataset::new(3, 2).expect("dims");
            for i in (0..base.len()).filter(|i| i % 3 == k) {
                let mut z = base.observation(i).to_vec();
                z[0] += 10.0 * k as f64;
                part.push(base.meta(i).clone(), &z, base.action(i))
                    .expect("ok");
            }
            part
        })
        .collect();
    let refs: Vec<&Dataset> = parts.iter().collect();
    let scales = KernelScales::from_datasets(&refs).expect("scales");
    (parts, scales)
}

#[test]
fn fps_selects_the_primitive_whose_region_holds_the_query_and_round_trips() {
    let (parts, scales) = primitives();
    let refs: Vec<&Dataset> = parts.iter().collect();
    let tuning = tune_fps_bandwidth(&refs, &scales, &[0.005, 0.02, 0.08], 10).expect("tuning");
    assert!(tuning.best_error_rate < 0.01, "{tuning:?}");
    let mut subs = Vec::new();
    for (k, p) in parts.iter().enumerate() {
        let role = SubPolicyRole::Primitive {
            feedback: if k == 0 { Some(3) } else { None },
        };
        subs.push(SubPolicy::lwr(
            &format!("p{k}"),
            role,
            LwrPolicy::fit_with_scales(p.clone(), scales.clone(), 0.02).expect("fit"),
        ));
    }
    let empty = Dataset::new(3, 2).expect("dims");
    subs.push(SubPolicy::lwr(
        "p0-feedback",
        SubPolicyRole::Feedback { primitive: 0 },
        LwrPolicy::fit_with_scales(empty, scales.clone(), 0.02).expect("fit"),
    ));
    let task = TrajectoryFollowing::new();
    let policy = Policy::new(
        &task,
        subs,
        Selector::Fps(FpsSelector::new(tuning.best_bandwidth).expect("h")),
    )
    .expect("policy");
    for (k, p) in parts.iter().enumerate() {
        for q in queries_near(p, 30, 0.01, k as u64) {
            let pred = policy.predict(&q).expect("ok");
            assert_eq!(pred.sub_policy_index, Some(k));
            let own = policy.sub_policies()[k].predict(&q).expect("ok");
            assert_eq!(pred.action, own.action);
        }
    }
    // Routing: a weakly supported prediction by primitive 0 goes to its feedback set.
    let roles: Vec<SubPolicyRole> = policy.sub_policies().iter().map(|s| s.role()).collect();
    let supports: Vec<_> = policy.sub_policies().iter().map(|s| *s.support()).collect();
    assert_eq!(fps_route(&roles, &supports, 0, 1e3).expect("ok"), 3);
    assert_eq!(fps_route(&roles, &supports, 0, 0.0).expect("ok"), 0);
    assert_eq!(fps_route(&roles, &supports, 1, 1e3).expect("ok"), 1);

    let bytes = policy
        .to_bundle_bytes(&BundleInfo::default())
        .expect("bytes");
    let back = PolicyBundle::from_bytes(
        &bytes,
        &BundleCheck {
            task: &task,
            robot_profile: None,
        },
    )
    .expect("valid");
    for q in queries_near(&parts[1], 20, 0.05, 99) {
        assert_eq!(
            back.policy.predict(&q).expect("ok"),
            policy.predict(&q).expect("ok")
        );
    }
}

#[test]
fn dwl_samples_by_weight_and_round_trips_and_refuses_bc_sources() {
    let (parts, scales) = primitives();
    let task = TrajectoryFollowing::new();
    // DWL sources are LWR policies (thesis 7.1): a BC source is refused.
    let with_bc = vec![
        SubPolicy::lwr(
            "demo",
            SubPolicyRole::Source,
            LwrPolicy::fit_with_scales(parts[0].clone(), scales.clone(), 0.02).expect("fit"),
        ),
        SubPolicy::bc(
            "feedback_c",
            SubPolicyRole::Source,
            BcPolicy::fit_with_scales(parts[1].clone(), scales.clone()).expect("fit"),
        ),
    ];
    let dwl2 = DwlSelector::new(2, DwlParams::new(0.05)).expect("valid");
    let refused = Policy::new(&task, with_bc, Selector::Dwl(dwl2)).expect_err("BC source");
    assert!(
        refused
            .to_string()
            .contains("FPS and DWL sub-policies are LWR"),
        "{refused}"
    );
    let subs = vec![
        SubPolicy::lwr(
            "demo",
            SubPolicyRole::Source,
            LwrPolicy::fit_with_scales(parts[0].clone(), scales.clone(), 0.02).expect("fit"),
        ),
        SubPolicy::lwr(
            "feedback_c",
            SubPolicyRole::Source,
            LwrPolicy::fit_with_scales(parts[1].clone(), scales.clone(), 0.02).expect("fit"),
        ),
    ];
    let mut dwl = DwlSelector::new(2, DwlParams::new(0.05)).expect("valid");
    let policy = Policy::new(&task, subs, Selector::Dwl(dwl.clone())).expect("policy");
    let q = parts[0].observation(10).to_vec();
    let (i, p) = policy.select(&q, None).expect("ok");
    assert_eq!(i, 0);
    let p = p.expect("DWL reports a probability");
    assert!(p > 0.5 && p <= 1.0);
    // A draw past the first source's mass selects the second.
    let sampled = policy.predict_sampled(&q, 1.0 - 1e-15).expect("ok");
    assert!(sampled.sub_policy_index == Some(1) || p == 1.0);
    // Weight the second source up by a lot: it now wins at the same query.
    dwl.log_weights = vec![-600.0, 0.0];
    let mut policy = policy;
    policy.set_dwl(dwl).expect("valid");
    assert_eq!(policy.predict(&q).expect("ok").sub_policy_index, Some(1));
    let bytes = policy
        .to_bundle_bytes(&BundleInfo::default())
        .expect("bytes");
    let back = PolicyBundle::from_bytes(
        &bytes,
        &BundleCheck {
            task: &task,
            robot_profile: None,
        },
    )
    .expect("valid");
    assert_eq!(
        back.policy.predict(&q).expect("ok"),
        policy.predict(&q).expect("ok")
    );
    assert!(
        matches!(back.policy.selector(), Selector::Dwl(d) if d.log_weights == vec![-600.0, 0.0])
    );
}

#[test]
fn inconsistent_policies_are_refused() {
    let task = Positioning::new();
    let d = positioning_demonstrations(&task, &goals(), 50, 1).expect("demos");
    let a = LwrPolicy::fit(d.clone(), 0.1).expect("fit");
    let b = LwrPolicy::fit(d.filter(|m| m.id % 2 == 0), 0.1).expect("fit");
    // Single selector with two sub-policies; and different kernel scales.
    let two = vec![
        SubPolicy::lwr("a", SubPolicyRole::Source, a),
        SubPolicy::lwr("b", SubPolicyRole::Source, b),
    ];
    assert!(Policy::new(&task, two, Selector::Single).is_err());
    let wrong_dim = LwrPolicy::fit(trajectory_dataset(30, 4, 1).expect("d"), 0.1).expect("fit");
    assert!(matches!(
        Policy::new(
            &task,
            vec![SubPolicy::lwr("x", SubPolicyRole::Single, wrong_dim)],
            Selector::Single
        ),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(Policy::new(&task, vec![], Selector::Single).is_err());
}
