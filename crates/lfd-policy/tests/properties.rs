//! Property tests of the list: convex hull, pull toward an added
//! point, critiques touch only predicting points, DWL never overflows,
//! selection probabilities sum to one, BC equals brute force.

use lfd_policy::{
    BcPolicy, CritiqueParams, CritiqueStep, Dataset, DwlParams, DwlSelector, DwlStep, KernelScales,
    LwrPolicy, PointMeta, SourceKind,
};
use proptest::prelude::*;

/// A random dataset: `n` points in `dim` dimensions on a coarse grid (so
/// duplicates and shared coordinates are common), 2-D actions.
fn dataset_strategy(max_n: usize, dim: usize) -> impl Strategy<Value = Dataset> {
    proptest::collection::vec(
        (
            proptest::collection::vec(-20i32..20, dim),
            -5.0f64..5.0,
            -5.0f64..5.0,
        ),
        1..max_n,
    )
    .prop_map(move |rows| {
        let mut d = Dataset::new(dim, 2).expect("dims");
        for (i, (z, a0, a1)) in rows.into_iter().enumerate() {
            let z: Vec<f64> = z.into_iter().map(|v| v as f64 * 0.1).collect();
            d.push(
                PointMeta::new(i as u64 * 7 + 3, SourceKind::Demonstration, "p"),
                &z,
                &[a0, a1],
            )
            .expect("valid");
        }
        d
    })
}

fn query_strategy(dim: usize) -> impl Strategy<Value = Vec<f64>> {
    proptest::collection::vec(-3.0f64..3.0, dim)
}

/// Whether `p` is in the convex hull of the 2-D points, tested on 64
/// directions (the hull's support function), with a small tolerance.
fn in_hull(p: &[f64], actions: &[f64]) -> bool {
    (0..64).all(|k| {
        let t = k as f64 * std::f64::consts::TAU / 64.0;
        let (c, s) = (t.cos(), t.sin());
        let max = actions
            .chunks_exact(2)
            .map(|a| a[0] * c + a[1] * s)
            .fold(f64::NEG_INFINITY, f64::max);
        p[0] * c + p[1] * s <= max + 1e-9
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn lwr_predictions_lie_in_the_convex_hull_of_the_actions(
        d in dataset_strategy(120, 3),
        q in query_strategy(3),
        h in 0.01f64..1.0,
    ) {
        let policy = LwrPolicy::fit(d, h).expect("fit");
        let p = policy.predict(&q).expect("valid query");
        prop_assert!(p.action.iter().all(|v| v.is_finite()));
        prop_assert!(in_hull(&p.action, policy.dataset().actions()), "{:?}", p.action);
    }

    #[test]
    fn an_added_point_at_the_query_pulls_the_prediction_toward_its_action(
        d in dataset_strategy(120, 2),
        q in query_strategy(2),
        a_new in (-5.0f64..5.0, -5.0f64..5.0),
        h in 0.02f64..0.8,
    ) {
        let scales = KernelScales::from_datasets(&[&d]).expect("scales");
        let before = LwrPolicy::fit_with_scales(d.clone(), scales.clone(), h).expect("fit").predict(&q).expect("ok");
        let mut more = d;
        more.push(PointMeta::new(1, SourceKind::Correction, "p"), &q, &[a_new.0, a_new.1]).expect("new id");
        let after = LwrPolicy::fit_with_scales(more, scales, h).expect("fit").predict(&q).expect("ok");
        let target = [a_new.0, a_new.1];
        for (j, ((b, a), t)) in before.action.iter().zip(&after.action).zip(target).enumerate() {
            let (b, a) = (*b, *a);
            prop_assert!((a - t).abs() <= (b - t).abs() + 1e-8, "dim {}: before {}, after {}, target {}", j, b, a, t);
        }
        prop_assert_eq!(after.predicting_point_id, 1);
        prop_assert_eq!(after.support_distance, 0.0);
    }

    #[test]
    fn bc_equals_brute_force_scaled_nearest_neighbour(
        d in dataset_strategy(150, 3),
        scales in proptest::collection::vec(prop_oneof![Just(1.0f64), 1.0f64..3.0, 1.0f64..1e4], 150),
        queries in proptest::collection::vec(query_strategy(3), 1..20),
    ) {
        let mut d = d;
        let ids: Vec<u64> = d.metas().iter().map(|m| m.id).collect();
        for (id, m) in ids.iter().zip(&scales) {
            d.set_critique_scale(*id, *m).expect("valid");
        }
        let bc = BcPolicy::fit(d).expect("fit");
        for q in &queries {
            let fast = bc.predict(q).expect("ok");
            let slow = bc.predict_brute_force(q).expect("ok");
            prop_assert_eq!(&fast, &slow);
        }
        // Also at the data points themselves (exact zero distances).
        for i in 0..bc.dataset().len().min(20) {
            let q = bc.dataset().observation(i).to_vec();
            prop_assert_eq!(bc.predict(&q).expect("ok"), bc.predict_brute_force(&q).expect("ok"));
        }
    }

    #[test]
    fn a_critique_raises_only_the_predicting_points_scales(
        d in dataset_strategy(100, 2),
        queries in proptest::collection::vec(query_strategy(2), 1..30),
    ) {
        let bc = BcPolicy::fit(d.clone()).expect("fit");
        let steps: Vec<CritiqueStep> = queries
            .iter()
            .map(|q| {
                let p = bc.predict(q).expect("ok");
                CritiqueStep { point_id: p.predicting_point_id, sq_distance: p.predicting_sq_distance }
            })
            .collect();
        let mut critiqued = d.clone();
        critiqued.apply_critique(&steps, &CritiqueParams::default()).expect("valid");
        for (before, after) in d.metas().iter().zip(critiqued.metas()) {
            let predicted = steps.iter().any(|s| s.point_id == before.id);
            if predicted {
                prop_assert!(after.critique_scale > before.critique_scale);
            } else {
                prop_assert_eq!(after.critique_scale, before.critique_scale);
            }
        }
        // Replaying the same critiques gives the same scales bit for bit.
        let mut again = d;
        again.apply_critique(&steps, &CritiqueParams::default()).expect("valid");
        prop_assert_eq!(again, critiqued);
    }

    #[test]
    fn dwl_weights_never_overflow_after_thousands_of_updates(
        seed in any::<u64>(),
        sources in 2usize..6,
    ) {
        let mut rng = lfd_policy::synthetic::SplitMix64::new(seed);
        let mut dwl = DwlSelector::new(sources, DwlParams::new(0.1)).expect("valid");
        for _ in 0..3000 {
            let steps: Vec<DwlStep> = (0..(1 + rng.next_u64() % 40))
                .map(|_| DwlStep {
                    source: (rng.next_u64() % sources as u64) as usize,
                    // Probabilities down to 1e-300: the floor must hold.
                    probability: 10f64.powf(-300.0 * rng.uniform()).max(1e-300),
                })
                .collect();
            // Rewards up to 1e6 either way.
            let completion = rng.range(-1.0, 1.0) * 10f64.powf(6.0 * rng.uniform());
            let speed = rng.range(0.0, 3.0);
            dwl.update(&steps, completion, speed).expect("valid");
            prop_assert!(dwl.log_weights.iter().all(|w| w.is_finite() && *w <= 0.0));
            prop_assert!(dwl.baseline.mean_completion.is_finite());
        }
        let d: Vec<Option<f64>> = (0..sources).map(|i| Some(i as f64 * 0.01)).collect();
        let p = dwl.probabilities(&d).expect("non-empty");
        prop_assert!(p.iter().all(|x| x.is_finite()));
        prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn selection_probabilities_sum_to_one(
        log_weights in proptest::collection::vec(-700.0f64..0.0, 1..8),
        distances in proptest::collection::vec(prop_oneof![Just(None), (0.0f64..1e6).prop_map(Some)], 8),
        h in 1e-4f64..10.0,
    ) {
        let n = log_weights.len();
        let mut dwl = DwlSelector::new(n, DwlParams::new(h)).expect("valid");
        dwl.log_weights = log_weights;
        let mut d = distances[..n].to_vec();
        if d.iter().all(|x| x.is_none()) {
            d[0] = Some(0.5);
        }
        let p = dwl.probabilities(&d).expect("one source has points");
        prop_assert!(p.iter().all(|x| x.is_finite() && *x >= 0.0));
        prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{:?}", p);
        for (pi, di) in p.iter().zip(&d) {
            if di.is_none() {
                prop_assert_eq!(*pi, 0.0);
            }
        }
    }
}
