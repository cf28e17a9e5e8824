//! Bundles that name a kind this build does not know, whose declared kind
//! does not match what they hold, or whose sub-policies do not fit one
//! policy, are refused; format-version-1 bundles still read as `lwr`.
//!
//! Each hostile bundle is made from a valid fixture by editing its manifest
//! and recomputing the trailing SHA-256, so the checksum passes and the
//! check under test is the one that refuses.

#[path = "support/fixture.rs"]
#[allow(dead_code)]
mod fixture;

use std::sync::OnceLock;

use lfd_policy::synthetic::{positioning_demonstrations, queries_near, trajectory_dataset};
use lfd_policy::{
    BundleCheck, Dataset, DwlParams, DwlSelector, Error, KernelScales, LwrPolicy, Policy,
    PolicyBundle, PolicyKind, Selector, SubPolicy, SubPolicyRole,
};
use lfd_task::Positioning;
use serde_json::Value;
use sha2::{Digest, Sha256};

const HEADER: usize = 12;
const CHECKSUM: usize = 32;

fn u64_at(bytes: &[u8], at: usize) -> usize {
    let mut b = [0u8; 8];
    b.copy_from_slice(&bytes[at..at + 8]);
    u64::from_le_bytes(b) as usize
}

/// The manifest of valid bundle bytes, as JSON.
fn manifest(bytes: &[u8]) -> Value {
    let len = u64_at(bytes, HEADER);
    serde_json::from_slice(&bytes[HEADER + 8..HEADER + 8 + len]).expect("manifest JSON")
}

/// The bundle with its header version set to `version`, its manifest
/// edited by `edit`, and the checksum recomputed.
fn rewrite(bytes: &[u8], version: u32, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let len = u64_at(bytes, HEADER);
    let mut m = manifest(bytes);
    edit(&mut m);
    let json = serde_json::to_vec(&m).expect("JSON");
    let rest = &bytes[HEADER + 8 + len..bytes.len() - CHECKSUM];
    let mut out = bytes[..8].to_vec();
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(rest);
    let digest = Sha256::digest(&out);
    out.extend_from_slice(&digest);
    out
}

fn edit(bytes: &[u8], f: impl FnOnce(&mut Value)) -> Vec<u8> {
    rewrite(bytes, lfd_policy::BUNDLE_FORMAT_VERSION, f)
}

fn read(bytes: &[u8]) -> Result<PolicyBundle, Error> {
    let task = Positioning::new();
    PolicyBundle::from_bytes(
        bytes,
        &BundleCheck {
            task: &task,
            robot_profile: None,
        },
    )
}

/// The fixture bundle of this kind (generated once per test binary).
fn fixture(kind: PolicyKind) -> Vec<u8> {
    static ALL: OnceLock<Vec<fixture::Fixture>> = OnceLock::new();
    ALL.get_or_init(fixture::all)
        .iter()
        .find(|f| f.kind == kind)
        .expect("a fixture of every kind")
        .bytes
        .clone()
}

fn manifest_refusal(bytes: &[u8]) -> String {
    match read(bytes) {
        Err(Error::Manifest { reason }) => reason,
        other => panic!("expected a manifest refusal, got {other:?}"),
    }
}

#[test]
fn the_rewrite_helper_keeps_a_valid_bundle_valid() {
    for kind in PolicyKind::ALL {
        let bytes = fixture(kind);
        let same = edit(&bytes, |_| {});
        let back = read(&same).expect("an unedited rewrite reads");
        assert_eq!(back.policy.kind(), kind);
    }
}

#[test]
fn an_unknown_kind_is_its_own_error_naming_the_known_ones() {
    for kind in PolicyKind::ALL {
        let bytes = edit(&fixture(kind), |m| m["policy_kind"] = "gmm".into());
        let err = read(&bytes).expect_err("unknown kind");
        assert_eq!(
            err,
            Error::UnknownPolicyKind {
                kind: "gmm".into(),
                known: "lwr, bc, fps, dwl".into(),
            }
        );
        assert!(err.to_string().contains("`gmm`"), "{err}");
        // Inspection tools refuse it the same way.
        assert!(matches!(
            PolicyBundle::inspect(&bytes),
            Err(Error::UnknownPolicyKind { .. })
        ));
    }
    // Not a string: no kind this build knows either.
    let bytes = edit(&fixture(PolicyKind::Lwr), |m| m["policy_kind"] = 3.into());
    assert!(matches!(read(&bytes), Err(Error::UnknownPolicyKind { .. })));
}

#[test]
fn a_declared_kind_that_does_not_match_the_structure_is_refused() {
    for (held, declared) in [
        (PolicyKind::Lwr, "bc"),
        (PolicyKind::Bc, "lwr"),
        (PolicyKind::Fps, "dwl"),
        (PolicyKind::Dwl, "fps"),
        (PolicyKind::Dwl, "lwr"),
    ] {
        let bytes = edit(&fixture(held), |m| m["policy_kind"] = declared.into());
        let reason = manifest_refusal(&bytes);
        assert!(
            reason.contains(&format!(
                "manifest says `{declared}` but holds a `{held}` policy"
            )),
            "{reason}"
        );
    }
    // A version-2 manifest without a kind.
    let bytes = edit(&fixture(PolicyKind::Fps), |m| {
        m.as_object_mut().expect("object").remove("policy_kind");
    });
    assert!(manifest_refusal(&bytes).contains("no `policy_kind`"));
}

#[test]
fn sub_policies_that_do_not_fit_their_selector_are_refused() {
    // An FPS sub-policy with a DWL role.
    let bytes = edit(&fixture(PolicyKind::Fps), |m| {
        m["sub_policies"][1]["role"] = serde_json::json!({"kind": "source"});
    });
    let reason = manifest_refusal(&bytes);
    assert!(
        reason.contains("sub-policy 1 (`right`) has role"),
        "{reason}"
    );
    // A DWL source that is BC, not LWR.
    let bytes = edit(&fixture(PolicyKind::Dwl), |m| {
        m["sub_policies"][2]["method"] = "bc_nearest".into();
        m["sub_policies"][2]["lwr"] = Value::Null;
    });
    let reason = manifest_refusal(&bytes);
    assert!(
        reason.contains("FPS and DWL sub-policies are LWR"),
        "{reason}"
    );
    // Two weights for three sources.
    let bytes = edit(&fixture(PolicyKind::Dwl), |m| {
        m["selector"]["dwl"]["log_weights"] = serde_json::json!([0.0, -1.0]);
    });
    let reason = manifest_refusal(&bytes);
    assert!(
        reason.contains("DWL has 2 weights for 3 sources"),
        "{reason}"
    );
    // A primitive whose feedback sub-policy does not exist.
    let bytes = edit(&fixture(PolicyKind::Fps), |m| {
        m["sub_policies"][0]["role"]["feedback"] = 7.into();
    });
    assert!(matches!(
        read(&bytes),
        Err(Error::UnknownSubPolicy { index: 7, count: 3 })
    ));
    // A single selector over three sub-policies.
    let bytes = edit(&fixture(PolicyKind::Dwl), |m| {
        m["selector"] = serde_json::json!({"kind": "single"});
        m["policy_kind"] = "lwr".into();
    });
    let reason = manifest_refusal(&bytes);
    assert!(
        reason.contains("a single selector needs 1 sub-policy, found 3"),
        "{reason}"
    );
}

/// A bundle has one task spec and one kernel scaling for all its
/// sub-policies; a sub-policy whose points do not fit them is refused,
/// and so is a kernel of another dimension.
#[test]
fn sub_policies_that_disagree_with_the_bundles_spec_or_kernel_are_refused() {
    // The task spec gains an observation dimension the sub-policies'
    // arrays do not have: the caller's check refuses it first ...
    let wider = edit(&fixture(PolicyKind::Fps), |m| {
        let obs = m["task"]["observation"]["dims"]
            .as_array_mut()
            .expect("observation dims");
        let extra = obs[0].clone();
        obs.push(extra);
    });
    assert!(matches!(
        read(&wider),
        Err(Error::SpecMismatch {
            what: "observation",
            ..
        })
    ));
    // ... and without a caller's task, the arrays do not fit the spec.
    let err = PolicyBundle::inspect(&wider).expect_err("arrays do not fit");
    assert!(
        matches!(&err, Error::DimensionMismatch { .. })
            || matches!(&err, Error::Manifest { reason } if reason.contains("elements")),
        "{err}"
    );
    // One sub-policy claims more points than its arrays hold.
    let bytes = edit(&fixture(PolicyKind::Dwl), |m| {
        let n = m["sub_policies"][1]["points"].as_u64().expect("points");
        m["sub_policies"][1]["points"] = (n + 1).into();
    });
    let reason = manifest_refusal(&bytes);
    assert!(reason.contains("sub_policies/1/"), "{reason}");
    // Kernel scales of another dimension than the observations.
    let bytes = edit(&fixture(PolicyKind::Fps), |m| {
        m["kernel"]["obs_min"]
            .as_array_mut()
            .expect("obs_min")
            .push(0.0.into());
        m["kernel"]["obs_range"]
            .as_array_mut()
            .expect("obs_range")
            .push(1.0.into());
    });
    assert!(matches!(
        read(&bytes),
        Err(Error::DimensionMismatch {
            what: "bundle kernel scales",
            ..
        })
    ));
}

/// In memory, before any bundle exists: sub-policies fitted with different
/// kernel scales, or for another observation length, make no policy.
#[test]
fn a_composite_of_disagreeing_sub_policies_is_not_built() {
    let task = Positioning::new();
    let goals = [(2.0, 1.0, 0.5), (2.5, -1.5, -1.0)];
    let d = positioning_demonstrations(&task, &goals, 40, 1).expect("demos");
    let half = d.filter(|m| m.id % 2 == 0);
    let shared = KernelScales::from_datasets(&[&d]).expect("scales");
    let own = KernelScales::from_datasets(&[&d.filter(|m| m.id < 40)]).expect("scales");
    assert_ne!(shared, own);
    let dwl = || Selector::Dwl(DwlSelector::new(2, DwlParams::new(0.5)).expect("dwl"));
    let source = |name: &str, data: &Dataset, scales: &KernelScales| {
        SubPolicy::lwr(
            name,
            SubPolicyRole::Source,
            LwrPolicy::fit_with_scales(data.clone(), scales.clone(), 0.05).expect("fit"),
        )
    };
    let err = Policy::new(
        &task,
        vec![
            source("demo", &d, &shared),
            source("feedback_c", &half, &own),
        ],
        dwl(),
    )
    .expect_err("different kernel scales");
    assert!(
        err.to_string()
            .contains("sub-policy 1 (`feedback_c`) has different kernel scales"),
        "{err}"
    );
    let wrong = trajectory_dataset(40, 4, 1).expect("4-D data");
    let wrong_scales = KernelScales::from_datasets(&[&wrong]).expect("scales");
    assert!(matches!(
        Policy::new(
            &task,
            vec![
                source("demo", &d, &shared),
                source("feedback_c", &wrong, &wrong_scales)
            ],
            dwl(),
        ),
        Err(Error::DimensionMismatch { .. })
    ));
    // The agreeing pair builds.
    assert!(
        Policy::new(
            &task,
            vec![
                source("demo", &d, &shared),
                source("feedback_c", &half, &shared)
            ],
            dwl(),
        )
        .is_ok()
    );
}

/// A format-version-1 bundle (no `policy_kind`) reads as `lwr` and predicts
/// as the version-2 bundle it was made from; version 1 cannot carry a kind,
/// and a version-1 manifest over a composite policy is refused.
#[test]
fn format_version_1_bundles_still_read_as_lwr() {
    let v2 = fixture(PolicyKind::Lwr);
    assert_eq!(manifest(&v2)["policy_kind"], "lwr");
    let v1 = rewrite(&v2, 1, |m| {
        m.as_object_mut().expect("object").remove("policy_kind");
        m["format_version"] = 1.into();
    });
    let old = read(&v1).expect("a version-1 bundle reads");
    let new = read(&v2).expect("valid");
    assert_eq!(old.policy.kind(), PolicyKind::Lwr);
    assert_eq!(
        old.sha256,
        format!("{:x}", Sha256::digest(&v1[..v1.len() - CHECKSUM]))
    );
    let data = new.policy.sub_policies()[0].dataset();
    for q in queries_near(data, 20, 0.05, 5) {
        assert_eq!(
            old.policy.predict(&q).expect("ok"),
            new.policy.predict(&q).expect("ok")
        );
    }
    // Rewritten by this build, it becomes version 2 again.
    let again = old.policy.to_bundle_bytes(&old.info).expect("bytes");
    assert!(
        again == v2,
        "a version-1 bundle rewritten is the version-2 bundle"
    );

    let v1_with_kind = rewrite(&v2, 1, |m| m["format_version"] = 1.into());
    assert!(manifest_refusal(&v1_with_kind).contains("format version 1 has no `policy_kind`"));
    let v1_dwl = rewrite(&fixture(PolicyKind::Dwl), 1, |m| {
        m.as_object_mut().expect("object").remove("policy_kind");
        m["format_version"] = 1.into();
    });
    let reason = manifest_refusal(&v1_dwl);
    assert!(
        reason.contains("manifest says `lwr` but holds a `dwl` policy"),
        "{reason}"
    );
}
