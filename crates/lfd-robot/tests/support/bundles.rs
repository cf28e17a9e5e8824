//! Policy bundles for the runtime's tests, fitted from `lfd-policy`'s
//! committed synthetic positioning demonstrations (a programmed go-to-goal
//! teacher), the way `lfd fit` / `lfd export` fit them: kernel scales from
//! the data, LOOCV bandwidth over the default grid, one LWR sub-policy.

#![allow(dead_code)]

use lfd_policy::synthetic::positioning_demonstrations;
use lfd_policy::{
    BundleInfo, KernelScales, LwrPolicy, Policy, Selector, SubPolicy, SubPolicyRole, SupportReport,
    default_bandwidth_grid, loocv,
};
use lfd_task::Positioning;

/// Goals (x m, y m, theta rad) of the demonstrations; every one starts at
/// the origin facing +x.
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

/// A bundle of an LWR policy fitted on demonstrations of `GOALS`,
/// `steps` control steps each, for `robot_profile`.
pub fn positioning_bundle(steps: usize, seed: u64, robot_profile: &str) -> Vec<u8> {
    let task = Positioning::new();
    let demos = positioning_demonstrations(&task, &GOALS, steps, seed).expect("demonstrations");
    let scales = KernelScales::from_datasets(&[&demos]).expect("scales");
    let support = SupportReport::compute(&demos, &scales)
        .expect("support")
        .stats;
    let cv = loocv(&demos, &scales, &default_bandwidth_grid(&support)).expect("loocv");
    let lwr = LwrPolicy::fit_with_scales(demos, scales, cv.best_bandwidth).expect("fit");
    let policy = Policy::new(
        &task,
        vec![SubPolicy::lwr("demo", SubPolicyRole::Single, lwr)],
        Selector::Single,
    )
    .expect("policy");
    policy
        .to_bundle_bytes(&BundleInfo {
            software_version: "lfd-robot tests".into(),
            robot_profile: Some(robot_profile.into()),
            provenance: Vec::new(),
        })
        .expect("bundle bytes")
}
