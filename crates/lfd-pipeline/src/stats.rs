//! The statistics of the study reports (issue 12, item 5): paired
//! comparisons of two policies on shared goals, and spreads across seed sets.
//!
//! - [`mcnemar_exact`]: McNemar's exact test of two policies run on the same
//!   goals. Only discordant goals count (`b`: the first succeeds and the
//!   second fails, `c`: the reverse); under the null hypothesis of equal
//!   success each discordant goal is a fair coin, so the two-sided p-value
//!   is `min(1, 2 P[X <= min(b, c)])` for `X ~ Binomial(b + c, 1/2)`.
//! - [`bootstrap_mean_interval`]: a percentile bootstrap interval of a mean
//!   (here: the mean over seed sets of a per-seed paired difference),
//!   resampling the values with replacement from a seeded SplitMix64
//!   stream, so a report is reproducible byte for byte.
//! - [`mean_sd`]: mean and sample standard deviation.

/// Two-sided exact McNemar p-value for `b` and `c` discordant pairs.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // P[X <= k] for X ~ Bin(n, 1/2), summed in log space (n can be
    // thousands across seed sets).
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    let mut ln_choose = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_choose + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

/// A p-value for a report: three decimals, or `< 0.001` (`< 1e-6`) below.
pub fn format_p(p: f64) -> String {
    if p >= 0.001 {
        format!("{p:.3}")
    } else if p >= 1e-6 {
        "< 0.001".to_owned()
    } else {
        "< 1e-6".to_owned()
    }
}

/// Mean and sample standard deviation (0 for fewer than two values).
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, 0.0);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    (mean, var.sqrt())
}

/// Resamples in a bootstrap interval.
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The 95 % percentile bootstrap interval of the mean of `values`, from
/// [`BOOTSTRAP_RESAMPLES`] resamples drawn with `seed`. `None` for fewer
/// than two values.
pub fn bootstrap_mean_interval(values: &[f64], seed: u64) -> Option<(f64, f64)> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mut state = seed;
    let mut means: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            let mut sum = 0.0;
            for _ in 0..n {
                // Multiply-shift: an unbiased-enough index for n << 2^32.
                let i = ((splitmix(&mut state) >> 32) * n as u64) >> 32;
                sum += values[i as usize];
            }
            sum / n as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (BOOTSTRAP_RESAMPLES - 1) as f64).round()) as usize];
    Some((at(0.025), at(0.975)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcnemar_matches_the_binomial_by_hand() {
        // b = 1, c = 5: P[X <= 1] = (1 + 6) / 64; two-sided 14/64.
        assert!((mcnemar_exact(1, 5) - 14.0 / 64.0).abs() < 1e-12);
        assert!((mcnemar_exact(5, 1) - 14.0 / 64.0).abs() < 1e-12);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        assert_eq!(mcnemar_exact(3, 3), 1.0);
        // 0 vs 10: 2 / 1024.
        assert!((mcnemar_exact(0, 10) - 2.0 / 1024.0).abs() < 1e-15);
        // Large counts stay finite and small.
        let p = mcnemar_exact(100, 200);
        assert!(p > 0.0 && p < 1e-7, "{p}");
    }

    #[test]
    fn p_values_are_printed_without_false_zeros() {
        assert_eq!(format_p(0.5), "0.500");
        assert_eq!(format_p(0.0004), "< 0.001");
        assert_eq!(format_p(1e-12), "< 1e-6");
    }

    #[test]
    fn mean_and_sd_known_values() {
        let (m, s) = mean_sd(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert!((m - 5.0).abs() < 1e-12);
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_sd(&[3.0]), (3.0, 0.0));
    }

    #[test]
    fn bootstrap_interval_holds_the_mean_and_is_reproducible() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
        let (lo, hi) = bootstrap_mean_interval(&v, 7).expect("interval");
        assert!(lo < 5.5 && 5.5 < hi && lo > 1.0 && hi < 10.0, "{lo} {hi}");
        assert_eq!(bootstrap_mean_interval(&v, 7), Some((lo, hi)));
        // Constant values: a point interval.
        assert_eq!(bootstrap_mean_interval(&[2.0; 5], 1), Some((2.0, 2.0)));
        assert_eq!(bootstrap_mean_interval(&[2.0], 1), None);
    }
}
