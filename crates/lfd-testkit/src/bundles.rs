//! Policies and bundles for tests and benchmarks, fitted the way `lfd fit`
//! and `lfd export` fit them (kernel scales from the data, LOOCV bandwidth
//! over the default grid), written once: one LWR sub-policy
//! ([`synthetic_positioning_policy`]), and one policy of each other kind on
//! the same synthetic demonstrations ([`bc_positioning_policy`],
//! [`fps_positioning_policy`], [`dwl_positioning_policy`]). Also
//! [`edit_manifest`], which crafts a bundle the runtime must refuse.

use lfd_policy::synthetic::positioning_demonstrations;
use lfd_policy::{
    BcPolicy, BundleCheck, BundleInfo, Dataset, DwlParams, DwlSelector, FpsSelector, KernelScales,
    LwrPolicy, PointMeta, Policy, PolicyBundle, Selector, SourceKind, SubPolicy, SubPolicyRole,
    SupportReport, default_bandwidth_grid, loocv,
};
use lfd_runtime::BundleFile;
use lfd_task::{Positioning, Task};
use sha2::{Digest, Sha256};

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

/// An LWR model on `dataset` with the shared `scales` and its own LOOCV
/// bandwidth over the default grid.
fn lwr_with_scales(dataset: Dataset, scales: &KernelScales) -> LwrPolicy {
    let support = SupportReport::compute(&dataset, scales)
        .expect("support")
        .stats;
    let cv = loocv(&dataset, scales, &default_bandwidth_grid(&support)).expect("loocv");
    LwrPolicy::fit_with_scales(dataset, scales.clone(), cv.best_bandwidth).expect("fit")
}

/// The points of `dataset` whose primitive label is one of `goals`'s
/// `goal-<i>` labels (as `lfd_policy::synthetic::positioning_demonstrations`
/// writes them), relabelled as `source` with primitive `primitive`.
pub fn relabel(dataset: &Dataset, goals: &[usize], source: SourceKind, primitive: &str) -> Dataset {
    let labels: Vec<String> = goals.iter().map(|g| format!("goal-{g}")).collect();
    let mut out = Dataset::new(dataset.obs_dim(), dataset.action_dim()).expect("dataset");
    for i in 0..dataset.len() {
        let m = dataset.meta(i);
        if m.primitive.as_ref().is_some_and(|p| labels.contains(p)) {
            let meta = PointMeta::new(m.id, source, &m.teacher).with_primitive(primitive);
            out.push(meta, dataset.observation(i), dataset.action(i))
                .expect("point");
        }
    }
    out
}

/// The synthetic demonstrations of [`GOALS`] (`steps` steps each).
fn demonstrations(steps: usize, seed: u64) -> Dataset {
    let task = Positioning::new();
    positioning_demonstrations(&task, &GOALS, steps, seed).expect("demonstrations")
}

/// A `bc` positioning policy (critique-scaled 1-NN, every scale 1) on the
/// synthetic demonstrations of [`GOALS`]; its one sub-policy is `bc`.
pub fn bc_positioning_policy(steps: usize, seed: u64) -> Policy {
    bc_policy(&Positioning::new(), demonstrations(steps, seed))
}

/// A `bc` policy for `task` on `dataset`, its one sub-policy named `bc`.
pub fn bc_policy(task: &dyn Task, dataset: Dataset) -> Policy {
    let bc = BcPolicy::fit(dataset).expect("bc fit");
    Policy::new(
        task,
        vec![SubPolicy::bc("bc", SubPolicyRole::Single, bc)],
        Selector::Single,
    )
    .expect("bc policy")
}

/// An `fps` positioning policy: primitives `left` (the demonstrations to
/// goals with y > 0) and `right` (the others), and `left-feedback`, the
/// feedback sub-policy of `left`, holding corrections toward two goals far
/// to the left that neither primitive was demonstrated on. One kernel
/// scaling over all three datasets; selection bandwidth 0.5 (scaled units).
pub fn fps_positioning_policy(steps: usize, seed: u64) -> Policy {
    let task = Positioning::new();
    let demos = demonstrations(steps, seed);
    let left = relabel(&demos, &[0, 2, 6, 7], SourceKind::Demonstration, "left");
    let right = relabel(&demos, &[1, 3, 4, 5], SourceKind::Demonstration, "right");
    let far_left = positioning_demonstrations(
        &task,
        &[(0.5, 3.0, 1.5), (-0.5, 2.5, 2.0)],
        steps,
        seed ^ 0xfeed,
    )
    .expect("feedback demonstrations");
    // Ids after the demonstrations', as the feedback session would give.
    let offset = demos.len() as u64;
    let mut feedback = Dataset::new(far_left.obs_dim(), far_left.action_dim()).expect("dataset");
    for i in 0..far_left.len() {
        let m = far_left.meta(i);
        let meta = PointMeta::new(m.id + offset, SourceKind::Correction, &m.teacher)
            .with_primitive("left");
        feedback
            .push(meta, far_left.observation(i), far_left.action(i))
            .expect("point");
    }
    fps_policy(&task, left, right, feedback)
}

/// An `fps` policy for `task`: primitives `left` and `right` on their
/// datasets and `left-feedback`, the feedback sub-policy of `left`; one
/// kernel scaling over the three, each its own LOOCV bandwidth, selection
/// bandwidth 0.5 (scaled units).
pub fn fps_policy(task: &dyn Task, left: Dataset, right: Dataset, feedback: Dataset) -> Policy {
    let scales = KernelScales::from_datasets(&[&left, &right, &feedback]).expect("kernel scales");
    let subs = vec![
        SubPolicy::lwr(
            "left",
            SubPolicyRole::Primitive { feedback: Some(2) },
            lwr_with_scales(left, &scales),
        ),
        SubPolicy::lwr(
            "right",
            SubPolicyRole::Primitive { feedback: None },
            lwr_with_scales(right, &scales),
        ),
        SubPolicy::lwr(
            "left-feedback",
            SubPolicyRole::Feedback { primitive: 0 },
            lwr_with_scales(feedback, &scales),
        ),
    ];
    let selector = FpsSelector::new(0.5).expect("fps selector");
    Policy::new(task, subs, Selector::Fps(selector)).expect("fps policy")
}

/// A `dwl` positioning policy with three sources: `demo` (the
/// demonstrations to goals 0-4 of [`GOALS`]), `feedback_p` (those to goals
/// 5 and 6, as positive credit) and `feedback_c` (goal 7, as corrections);
/// log weights 0, -0.5 and 0.3; selection bandwidth 2.0 (scaled units),
/// wide enough that more than one source has a fair chance at most
/// queries, so a run samples several.
pub fn dwl_positioning_policy(steps: usize, seed: u64) -> Policy {
    let task = Positioning::new();
    let demos = demonstrations(steps, seed);
    let sources = [
        (
            "demo",
            relabel(&demos, &[0, 1, 2, 3, 4], SourceKind::Demonstration, "demo"),
        ),
        (
            "feedback_p",
            relabel(&demos, &[5, 6], SourceKind::PositiveCredit, "feedback_p"),
        ),
        (
            "feedback_c",
            relabel(&demos, &[7], SourceKind::Correction, "feedback_c"),
        ),
    ];
    dwl_policy(&task, sources)
}

/// A `dwl` policy for `task` with the three named sources in order, log
/// weights 0, -0.5 and 0.3, one kernel scaling over them, each its own
/// LOOCV bandwidth, selection bandwidth 2.0 (scaled units).
pub fn dwl_policy(task: &dyn Task, sources: [(&str, Dataset); 3]) -> Policy {
    let refs: Vec<&Dataset> = sources.iter().map(|(_, d)| d).collect();
    let scales = KernelScales::from_datasets(&refs).expect("kernel scales");
    let subs = sources
        .into_iter()
        .map(|(name, d)| SubPolicy::lwr(name, SubPolicyRole::Source, lwr_with_scales(d, &scales)))
        .collect();
    let mut dwl = DwlSelector::new(3, DwlParams::new(2.0)).expect("dwl selector");
    dwl.log_weights = vec![0.0, -0.5, 0.3];
    Policy::new(task, subs, Selector::Dwl(dwl)).expect("dwl policy")
}

/// `bytes` (a valid bundle) with its manifest JSON replaced by
/// `edit(manifest)` and the trailing SHA-256 recomputed, so the bundle
/// passes the checksum and the reader judges the manifest itself: how a
/// test crafts a bundle of an unknown kind or with inconsistent
/// sub-policies. Panics (a test failure) if `bytes` is not a bundle.
pub fn edit_manifest(bytes: &[u8], edit: impl FnOnce(String) -> String) -> Vec<u8> {
    // Magic (8), format version (4), manifest length (8), manifest, ...
    let len_at = 12;
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[len_at..len_at + 8]);
    let m = usize::try_from(u64::from_le_bytes(len)).expect("manifest length");
    let start = len_at + 8;
    let manifest = std::str::from_utf8(&bytes[start..start + m]).expect("manifest is UTF-8");
    let edited = edit(manifest.to_owned());
    let body_end = bytes.len() - 32;
    let mut out = Vec::with_capacity(bytes.len() + edited.len());
    out.extend_from_slice(&bytes[..len_at]);
    out.extend_from_slice(&(edited.len() as u64).to_le_bytes());
    out.extend_from_slice(edited.as_bytes());
    out.extend_from_slice(&bytes[start + m..body_end]);
    let digest = Sha256::digest(&out);
    out.extend_from_slice(&digest);
    out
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
