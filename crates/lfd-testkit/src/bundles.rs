//! Policies and bundles for tests and benchmarks, fitted the way `lfd fit`
//! and `lfd export` fit them (kernel scales from the data, LOOCV bandwidth
//! over the default grid, one LWR sub-policy), written once.

use lfd_policy::synthetic::positioning_demonstrations;
use lfd_policy::{
    BundleCheck, BundleInfo, Dataset, KernelScales, LwrPolicy, Policy, PolicyBundle, Selector,
    SubPolicy, SubPolicyRole, SupportReport, default_bandwidth_grid, loocv,
};
use lfd_runtime::BundleFile;
use lfd_task::{Positioning, Task};

/// Goals (x m, y m, theta rad) of the synthetic demonstrations; every one
/// starts at the origin facing +x.
pub const GOALS: [(f64, f64, f64); 8] = [
    (2.0, 0.5, 0.3),
    (2.5, -1.0, -0.6),
    (1.5, 1.5, 1.2),
    (3.0, 0.0, 0.0),
    (2.0, -2.0, -1.2),
    (1.0, -1.5, -1.5),
    (3.0, 1.5, 0.5),
    (2.5, 2.5, 1.0),
];

/// One LWR sub-policy named `name` on `dataset` for `task`, with the LOOCV
/// bandwidth over the default grid. Panics (a test failure) on bad data.
pub fn lwr_policy(task: &dyn Task, name: &str, dataset: Dataset) -> Policy {
    let scales = KernelScales::from_datasets(&[&dataset]).expect("kernel scales");
    let support = SupportReport::compute(&dataset, &scales)
        .expect("support")
        .stats;
    let cv = loocv(&dataset, &scales, &default_bandwidth_grid(&support)).expect("loocv");
    let lwr = LwrPolicy::fit_with_scales(dataset, scales, cv.best_bandwidth).expect("fit");
    Policy::new(
        task,
        vec![SubPolicy::lwr(name, SubPolicyRole::Single, lwr)],
        Selector::Single,
    )
    .expect("policy")
}

/// An LWR positioning policy fitted on `lfd-policy`'s synthetic go-to-goal
/// demonstrations of [`GOALS`], `steps` control steps each.
pub fn synthetic_positioning_policy(steps: usize, seed: u64) -> Policy {
    let task = Positioning::new();
    let demos = positioning_demonstrations(&task, &GOALS, steps, seed).expect("demonstrations");
    lwr_policy(&task, "demo", demos)
}

/// `policy` as bundle bytes for `robot_profile`.
pub fn bundle_bytes(policy: &Policy, robot_profile: &str) -> Vec<u8> {
    policy
        .to_bundle_bytes(&BundleInfo {
            software_version: "lfd tests".into(),
            robot_profile: Some(robot_profile.into()),
            provenance: Vec::new(),
            dwl_history: Vec::new(),
        })
        .expect("bundle bytes")
}

/// `policy` as a verified bundle file named `policy.lfdb` (what `lfd export`
/// writes and the runtime attaches to its log).
pub fn bundle_file(policy: &Policy, robot_profile: &str) -> BundleFile {
    let bytes = bundle_bytes(policy, robot_profile);
    let task = lfd_task::task_by_name(policy.task_name()).expect("task");
    let verified = PolicyBundle::from_bytes(
        &bytes,
        &BundleCheck {
            task: task.as_ref(),
            robot_profile: Some(robot_profile),
        },
    )
    .expect("bundle verifies");
    BundleFile {
        bytes,
        name: "policy.lfdb".into(),
        sha256: verified.sha256,
    }
}
