//! Shared helpers of the integration tests: demonstrations, and a policy
//! fitted on them the way `lfd fit` does (`lfd-testkit`).

#![allow(dead_code)]

use lfd_feedback::demonstration_point_id;
use lfd_log::Goal;
use lfd_policy::{Dataset, PointMeta, Policy, SourceKind};
use lfd_runtime::BundleFile;
use lfd_world::{
    DemonstrationTeacher, DemonstrationTeacherConfig, EpisodeResult, EpisodeSpec, PositioningWorld,
    derive_seed,
};

/// Runs one demonstration per goal with the programmed teacher.
pub fn demonstrations(world: &PositioningWorld, goals: &[Goal], seed: u64) -> Vec<EpisodeResult> {
    goals
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let id = i as u32;
            let spec = EpisodeSpec::demonstration(
                id,
                *g,
                derive_seed(seed, "plant", i as u64),
                "sim-teleop",
            );
            let mut teacher = DemonstrationTeacher::new(
                DemonstrationTeacherConfig::default(),
                &world.config().profile,
                derive_seed(seed, "teacher", i as u64),
            )
            .expect("teacher");
            world
                .run_demonstration(&spec, &mut teacher)
                .expect("demonstration runs")
        })
        .collect()
}

/// A dataset of every step of the episodes.
pub fn dataset(episodes: &[EpisodeResult]) -> Dataset {
    let dim = episodes
        .first()
        .and_then(|e| e.steps.first())
        .map_or(3, |s| s.z.len());
    let mut d = Dataset::new(dim, 2).expect("dims");
    for e in episodes {
        let hash = e
            .log
            .as_ref()
            .map_or_else(|| format!("{:064x}", e.episode_id), |l| l.sha256.clone());
        for s in &e.steps {
            let id = demonstration_point_id(&hash, u64::from(e.episode_id), s.step_index);
            d.push(
                PointMeta::new(id, SourceKind::Demonstration, "sim-teleop"),
                &s.z,
                &s.a,
            )
            .expect("point");
        }
    }
    d
}

/// LWR fitted with the LOOCV bandwidth, for the 3-D positioning task.
pub fn fit(dataset: Dataset) -> Policy {
    fit_for("positioning", dataset)
}

/// LWR fitted with the LOOCV bandwidth, for `task`.
pub fn fit_for(task: &str, dataset: Dataset) -> Policy {
    let task = lfd_task::task_by_name(task).expect("task");
    lfd_testkit::bundles::lwr_policy(task.as_ref(), "demonstration", dataset)
}

/// `policy` as a verified bundle file for the RMP 200.
pub fn bundle(policy: &Policy) -> BundleFile {
    lfd_testkit::bundles::bundle_file(policy, "rmp200")
}
