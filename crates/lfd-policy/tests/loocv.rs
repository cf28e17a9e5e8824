//! The tree LOOCV agrees with the naive O(n^2) one.

use lfd_policy::synthetic::trajectory_dataset;
use lfd_policy::{
    Error, KernelScales, SupportReport, default_bandwidth_grid, log_spaced, loocv, loocv_naive,
};

#[test]
fn tree_loocv_matches_naive_on_every_candidate() {
    for (n, dim) in [(400, 3), (600, 6), (250, 2)] {
        let d = trajectory_dataset(n, dim, 3).expect("dataset");
        let scales = KernelScales::from_datasets(&[&d]).expect("scales");
        let support = SupportReport::compute(&d, &scales).expect("support").stats;
        let grid = default_bandwidth_grid(&support);
        assert_eq!(grid.len(), 16);
        let fast = loocv(&d, &scales, &grid).expect("ok");
        let slow = loocv_naive(&d, &scales, &grid).expect("ok");
        for (a, b) in fast.candidates.iter().zip(&slow.candidates) {
            assert_eq!(a.bandwidth, b.bandwidth);
            assert!(
                (a.mse - b.mse).abs() <= 1e-8 * (1.0 + b.mse),
                "h={} tree {} naive {}",
                a.bandwidth,
                a.mse,
                b.mse
            );
        }
        assert_eq!(fast.best_bandwidth, slow.best_bandwidth);
        // A U-shaped curve: the best is not the widest kernel.
        assert!(
            fast.best_bandwidth < grid[15],
            "n={n}: {:?}",
            fast.candidates
        );
    }
}

#[test]
fn candidate_order_is_kept_and_bad_input_refused() {
    let d = trajectory_dataset(100, 3, 3).expect("dataset");
    let scales = KernelScales::from_datasets(&[&d]).expect("scales");
    let grid = [0.3, 0.01, 0.1];
    let r = loocv(&d, &scales, &grid).expect("ok");
    let got: Vec<f64> = r.candidates.iter().map(|c| c.bandwidth).collect();
    assert_eq!(got, grid);
    let naive = loocv_naive(&d, &scales, &grid).expect("ok");
    for (a, b) in r.candidates.iter().zip(&naive.candidates) {
        assert!((a.mse - b.mse).abs() <= 1e-8 * (1.0 + b.mse));
    }
    assert!(matches!(
        loocv(&d, &scales, &[]),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        loocv(&d, &scales, &[0.1, -1.0]),
        Err(Error::InvalidParameter { .. })
    ));
    let one = trajectory_dataset(1, 3, 3).expect("dataset");
    assert!(matches!(
        loocv(&one, &scales, &[0.1]),
        Err(Error::TooFewPoints { .. })
    ));
    let g = log_spaced(0.01, 1.0, 3);
    assert!((g[1] - 0.1).abs() < 1e-12);
}
