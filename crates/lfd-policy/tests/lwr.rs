//! LWR, BC and support against their brute-force references, and the
//! typed errors that keep NaN out.

use lfd_policy::synthetic::{queries_near, trajectory_dataset};
use lfd_policy::{
    BcPolicy, DEFAULT_TRUNCATION_TOLERANCE, Dataset, Error, KernelScales, LwrPolicy, PointMeta,
    SourceKind, SupportReport,
};

fn max_rel_deviation(policy: &LwrPolicy, queries: &[Vec<f64>]) -> f64 {
    let ranges = policy.dataset().action_ranges();
    let mut worst: f64 = 0.0;
    for q in queries {
        let fast = policy.predict(q).expect("valid query");
        let exact = policy.predict_exact(q).expect("valid query");
        assert_eq!(fast.nearest_point_id, exact.nearest_point_id);
        assert_eq!(fast.support_distance, exact.support_distance);
        for ((a, b), r) in fast.action.iter().zip(&exact.action).zip(&ranges) {
            worst = worst.max((a - b).abs() / r);
        }
    }
    worst
}

#[test]
fn truncated_lwr_stays_within_its_bound_of_brute_force() {
    for (n, dim, h) in [
        (600, 3, 0.05),
        (1500, 6, 0.08),
        (400, 2, 0.3),
        (300, 1, 0.02),
    ] {
        let d = trajectory_dataset(n, dim, 7).expect("dataset");
        let policy = LwrPolicy::fit(d, h).expect("fit");
        let queries = queries_near(policy.dataset(), 200, 0.05, 11);
        let dev = max_rel_deviation(&policy, &queries);
        assert!(
            dev <= DEFAULT_TRUNCATION_TOLERANCE,
            "n={n} dim={dim}: deviation {dev:e}"
        );
    }
}

#[test]
fn far_queries_fall_back_to_the_nearest_point_without_nan() {
    let d = trajectory_dataset(500, 3, 1).expect("dataset");
    let policy = LwrPolicy::fit(d, 0.01).expect("fit");
    for q in [[1e6, 1e6, 1e6], [-1e9, 0.0, 3.0], [1e300, -1e300, 0.0]] {
        let p = policy.predict(&q).expect("finite query");
        let exact = policy.predict_exact(&q).expect("finite query");
        assert!(
            p.action.iter().all(|v| v.is_finite()),
            "{q:?} -> {:?}",
            p.action
        );
        let nearest = policy
            .dataset()
            .index_of(p.nearest_point_id)
            .expect("known id");
        // So far away that one point's weight dominates completely.
        assert_eq!(p.action, policy.dataset().action(nearest), "{q:?}");
        assert_eq!(p.action, exact.action);
        assert!(p.support_distance > 1e5);
    }
}

#[test]
fn bad_queries_and_datasets_are_typed_errors() {
    let d = trajectory_dataset(50, 3, 1).expect("dataset");
    let lwr = LwrPolicy::fit(d.clone(), 0.1).expect("fit");
    let bc = BcPolicy::fit(d).expect("fit");
    for q in [
        [f64::NAN, 0.0, 0.0],
        [0.0, f64::INFINITY, 0.0],
        [0.0, 0.0, f64::NEG_INFINITY],
    ] {
        assert!(matches!(
            lwr.predict(&q),
            Err(Error::NonFiniteObservation { .. })
        ));
        assert!(matches!(
            bc.predict(&q),
            Err(Error::NonFiniteObservation { .. })
        ));
    }
    assert!(matches!(
        lwr.predict(&[0.0, 0.0]),
        Err(Error::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        })
    ));
    assert!(matches!(
        bc.predict(&[0.0; 4]),
        Err(Error::DimensionMismatch { .. })
    ));
    let empty = Dataset::new(3, 2).expect("dims");
    assert!(matches!(
        LwrPolicy::fit(empty.clone(), 0.1),
        Err(Error::EmptyDataset { .. })
    ));
    let scales = KernelScales {
        obs_min: vec![0.0; 3],
        obs_range: vec![1.0; 3],
    };
    let fitted_empty =
        LwrPolicy::fit_with_scales(empty.clone(), scales.clone(), 0.1).expect("allowed");
    assert!(matches!(
        fitted_empty.predict(&[0.0; 3]),
        Err(Error::EmptyDataset { .. })
    ));
    let bc_empty = BcPolicy::fit_with_scales(empty, scales).expect("allowed");
    assert!(matches!(
        bc_empty.predict(&[0.0; 3]),
        Err(Error::EmptyDataset { .. })
    ));
    assert!(matches!(
        LwrPolicy::fit(trajectory_dataset(5, 3, 1).expect("d"), 0.0),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        LwrPolicy::fit(trajectory_dataset(5, 9, 1).expect("d"), 0.1),
        Err(Error::UnsupportedDimension { dim: 9, .. })
    ));
}

#[test]
fn many_points_sharing_a_coordinate_are_fine() {
    // 500 points on one line x = 1 (a paused robot, or a constant dimension).
    let mut d = Dataset::new(2, 1).expect("dims");
    for i in 0..500u64 {
        d.push(
            PointMeta::new(i, SourceKind::Demonstration, "t"),
            &[1.0, (i % 37) as f64],
            &[i as f64],
        )
        .expect("ok");
    }
    let p = LwrPolicy::fit(d, 0.05).expect("fit");
    let q = [1.0, 5.0];
    let fast = p.predict(&q).expect("ok");
    let exact = p.predict_exact(&q).expect("ok");
    assert!((fast.action[0] - exact.action[0]).abs() < 1e-6);
}

#[test]
fn support_by_tree_equals_brute_force() {
    for (n, dim) in [(800, 3), (1200, 6), (2, 2), (1, 3)] {
        let d = trajectory_dataset(n, dim, 5).expect("dataset");
        let scales = KernelScales::from_datasets(&[&d]).expect("scales");
        let tree = SupportReport::compute(&d, &scales).expect("ok");
        let naive = SupportReport::compute_naive(&d, &scales).expect("ok");
        assert_eq!(tree.nn_distances, naive.nn_distances, "n={n}");
        assert_eq!(tree.stats, naive.stats);
    }
    // The synthetic data hold exact duplicates: some distances are 0.
    let d = trajectory_dataset(300, 3, 5).expect("dataset");
    let s = SupportReport::compute(&d, &KernelScales::from_datasets(&[&d]).expect("scales"))
        .expect("ok");
    assert!(s.nn_distances.contains(&0.0));
}

#[test]
fn bc_reports_the_critique_inputs() {
    let mut d = Dataset::new(1, 1).expect("dims");
    d.push(
        PointMeta::new(1, SourceKind::Demonstration, "t"),
        &[0.0],
        &[10.0],
    )
    .expect("ok");
    d.push(
        PointMeta::new(2, SourceKind::Demonstration, "t"),
        &[1.0],
        &[20.0],
    )
    .expect("ok");
    d.set_critique_scale(1, 100.0).expect("known id");
    let bc = BcPolicy::fit(d).expect("fit");
    // Query at 0.2: point 1 is nearer (0.04 * 100 = 4) but point 2 wins (0.64 * 1).
    let p = bc.predict(&[0.2]).expect("ok");
    assert_eq!(p.predicting_point_id, 2);
    assert_eq!(p.nearest_point_id, 1);
    assert_eq!(p.action, vec![20.0]);
    assert!((p.predicting_sq_distance - 0.64).abs() < 1e-12);
    assert!((p.support_distance - 0.2).abs() < 1e-12);
    assert_eq!(p.critique_scale, 1.0);
}
