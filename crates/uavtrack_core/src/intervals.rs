//! 95% confidence intervals for the two scores: a Wilson score interval for SR and a percentile
//! bootstrap of the mean for ATF.
//!
//! **SR** is a binomial proportion, often 0 or 1 in a cell. The normal ("Wald") interval
//! `p ± z·sqrt(p(1-p)/n)` collapses to zero width there and leaves [0, 1] elsewhere; the Wilson
//! score interval stays inside [0, 1], is asymmetric near the bounds and keeps close to its
//! nominal coverage down to n ≈ 10.
//!
//! **ATF** is the mean of per-episode tracked steps, bounded by 0 and the horizon and usually
//! bimodal (an episode is either lost early or tracked to the end). A t interval is symmetric
//! and can leave [0, horizon] (an expert at 498 / 500 with one early loss would get an upper
//! bound above 500). The percentile bootstrap follows the skew and never leaves the range of
//! the observed values. It is deterministic here: the values are sorted first and resampled with
//! one fixed seed, so an interval depends only on the multiset of values, not on episode order,
//! run, machine or thread count. Its known weakness is small n: below about 10 episodes it is
//! narrower than a true 95% interval, and with all values equal (one episode, or every episode
//! tracked to the horizon) it has zero width. Read an ATF interval with its episode count.

use crate::rng::Rng;

/// The two-sided 95% quantile of the standard normal distribution.
pub const Z_95: f64 = 1.959964;

/// Bootstrap resamples per ATF interval.
pub const ATF_RESAMPLES: usize = 2_000;

/// The fixed seed of every ATF bootstrap (intervals are reproducible, not re-randomised).
pub const ATF_BOOTSTRAP_SEED: u64 = 0x0A7F_B007_5EED_0095;

/// The Wilson score interval of `successes` out of `n` at normal quantile `z`, as fractions.
///
/// With `p = successes / n`: centre `(p + z²/2n) / (1 + z²/n)`, half-width
/// `z / (1 + z²/n) · sqrt(p(1-p)/n + z²/4n²)`. The lower bound of 0 successes is exactly 0 and
/// the upper bound of `n` successes exactly 1. With `n = 0` there is nothing to estimate and the
/// interval is [0, 1] (the formula's limit as n goes to 0).
pub fn wilson_interval(successes: u32, n: u32, z: f64) -> [f64; 2] {
    debug_assert!(successes <= n);
    if n == 0 {
        return [0.0, 1.0];
    }
    let n_f = f64::from(n);
    let p = f64::from(successes) / n_f;
    let z2 = z * z;
    let denom = 1.0 + z2 / n_f;
    let centre = (p + z2 / (2.0 * n_f)) / denom;
    let half = z / denom * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt();
    let lo = if successes == 0 { 0.0 } else { centre - half };
    let hi = if successes == n { 1.0 } else { centre + half };
    [lo.clamp(0.0, 1.0), hi.clamp(0.0, 1.0)]
}

/// The 95% Wilson score interval of an SR (`z` = [`Z_95`]).
pub fn sr_interval(successes: u32, n: u32) -> [f64; 2] {
    wilson_interval(successes, n, Z_95)
}

/// The percentile bootstrap 95% interval of the mean of `values`.
///
/// The values are sorted, then `resamples` samples of the same size are drawn with replacement
/// (indices from [`Rng`] seeded with `seed`) and their means sorted; the interval is the
/// `k`-th smallest and the `k`-th largest mean, `k = floor(0.025 · resamples) + 1` (the 51st of
/// 2,000 from either end; `resamples` of 0 counts as 1). One value, or all values equal, give the zero-width interval
/// [value, value]; no values give [0, 0], the mean that an empty aggregate reports.
pub fn bootstrap_mean_interval(values: &[u32], resamples: usize, seed: u64) -> [f64; 2] {
    let values: Vec<i64> = values.iter().map(|&v| i64::from(v)).collect();
    bootstrap_signed(values, resamples, seed)
}

/// [`bootstrap_mean_interval`] for signed values (sums of i64 values below 2^31 are exact).
fn bootstrap_signed(mut sorted: Vec<i64>, resamples: usize, seed: u64) -> [f64; 2] {
    let Some(&first) = sorted.first() else {
        return [0.0, 0.0];
    };
    if sorted.iter().all(|&v| v == first) {
        return [first as f64; 2];
    }
    let resamples = resamples.max(1);
    sorted.sort_unstable();
    let n = sorted.len();
    let mut rng = Rng::new(seed);
    let mut sums: Vec<i64> = (0..resamples)
        .map(|_| (0..n).map(|_| sorted[rng.below(n)]).sum())
        .collect();
    sums.sort_unstable();
    let k = (0.025 * resamples as f64) as usize;
    let mean = |sum: i64| sum as f64 / n as f64;
    [mean(sums[k]), mean(sums[resamples - 1 - k])]
}

/// The 95% interval of the mean paired difference `other[i] - baseline[i]` (two runs' tracked
/// steps, or successes as 0 / 1, on the same episodes in the same order): the percentile
/// bootstrap of [`bootstrap_mean_interval`] over the differences, with the ATF intervals'
/// resamples and seed. Pairing removes the episodes' own spread (a hard start is hard for
/// both runs), so the interval is narrower than the difference of the two ATF intervals.
///
/// # Errors
/// The two lists differ in length.
pub fn paired_difference_interval(baseline: &[u32], other: &[u32]) -> crate::Result<[f64; 2]> {
    if baseline.len() != other.len() {
        return Err(crate::error::invalid(
            "paired values",
            format!("{} and {} values", baseline.len(), other.len()),
            "one value of each run per shared episode",
        ));
    }
    let diffs = baseline
        .iter()
        .zip(other)
        .map(|(&a, &b)| i64::from(b) - i64::from(a))
        .collect();
    Ok(bootstrap_signed(diffs, ATF_RESAMPLES, ATF_BOOTSTRAP_SEED))
}

/// The 95% interval of an ATF from the episodes' tracked steps ([`ATF_RESAMPLES`] resamples,
/// [`ATF_BOOTSTRAP_SEED`]).
pub fn atf_interval(tracked_steps: &[u32]) -> [f64; 2] {
    bootstrap_mean_interval(tracked_steps, ATF_RESAMPLES, ATF_BOOTSTRAP_SEED)
}

/// How the intervals of an aggregate were made, written beside them in a summary.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct IntervalMethod {
    pub confidence: f64,
    pub sr: &'static str,
    pub atf: &'static str,
    pub atf_resamples: usize,
    pub atf_seed: u64,
}

/// The intervals of [`crate::scoring::Aggregate`].
pub const INTERVAL_METHOD: IntervalMethod = IntervalMethod {
    confidence: 0.95,
    sr: "Wilson score interval, z = 1.959964",
    atf: "percentile bootstrap of the mean (sorted values, fixed seed)",
    atf_resamples: ATF_RESAMPLES,
    atf_seed: ATF_BOOTSTRAP_SEED,
};

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
        (a[0] - b[0]).abs() < tol && (a[1] - b[1]).abs() < tol
    }

    #[test]
    fn wilson_matches_known_values() {
        // Reference values from the closed form (e.g. statsmodels' proportion_confint, "wilson").
        assert!(close(sr_interval(10, 20), [0.299_298, 0.700_702], 1e-5));
        assert!(close(sr_interval(0, 20), [0.0, 0.161_130], 1e-5));
        assert!(close(sr_interval(20, 20), [0.838_870, 1.0], 1e-5));
        assert!(close(sr_interval(1, 10), [0.017_876, 0.404_150], 1e-5));
        assert!(close(sr_interval(50, 100), [0.403_832, 0.596_168], 1e-5));
    }

    #[test]
    fn wilson_edge_cases_stay_in_the_unit_interval() {
        assert_eq!(sr_interval(0, 0), [0.0, 1.0]);
        assert!(close(sr_interval(1, 1), [0.206_549, 1.0], 1e-5));
        assert!(close(sr_interval(0, 1), [0.0, 0.793_451], 1e-5));
        for n in 1..60 {
            for s in 0..=n {
                let [lo, hi] = sr_interval(s, n);
                let p = f64::from(s) / f64::from(n);
                assert!(
                    (0.0..=p).contains(&lo) && (p..=1.0).contains(&hi),
                    "{s}/{n}"
                );
            }
        }
    }

    #[test]
    fn wilson_narrows_as_one_over_root_n() {
        let width = |n: u32| {
            let [lo, hi] = sr_interval(n / 2, n);
            hi - lo
        };
        assert!(width(400) < width(100) && width(100) < width(20));
        assert!((width(400) / 2.0 - 0.049).abs() < 1e-3);
    }

    /// Tracked steps as a mix of early losses and full-horizon episodes, `n` of them.
    fn bimodal(n: usize) -> Vec<u32> {
        let pattern = [500, 500, 37, 500, 210, 500, 12, 500, 480, 95];
        (0..n).map(|i| pattern[i % pattern.len()]).collect()
    }

    #[test]
    fn bootstrap_is_deterministic_and_order_free() {
        let values = bimodal(20);
        let mut reversed = values.clone();
        reversed.reverse();
        assert_eq!(atf_interval(&values), atf_interval(&values));
        assert_eq!(atf_interval(&values), atf_interval(&reversed));
        let other_seed = bootstrap_mean_interval(&values, ATF_RESAMPLES, 1);
        assert_ne!(atf_interval(&values), other_seed);
    }

    #[test]
    fn bootstrap_contains_the_mean_and_stays_in_range() {
        for values in [
            bimodal(20),
            bimodal(7),
            vec![0, 0, 0, 500],
            vec![499, 500, 500, 500, 3],
        ] {
            let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / values.len() as f64;
            let [lo, hi] = atf_interval(&values);
            assert!(lo < mean && mean < hi, "{values:?}: {lo} {mean} {hi}");
            let (min, max) = (values.iter().min().unwrap(), values.iter().max().unwrap());
            assert!(lo >= f64::from(*min) && hi <= f64::from(*max));
        }
    }

    #[test]
    fn bootstrap_narrows_with_more_episodes_like_the_standard_error() {
        let width = |n: usize| {
            let [lo, hi] = atf_interval(&bimodal(n));
            hi - lo
        };
        assert!(width(400) < width(100) && width(100) < width(20));
        // For large n the percentile interval approaches mean ± 1.96 · sd / sqrt(n).
        let values = bimodal(400);
        let n = values.len() as f64;
        let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = values
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        let normal_width = 2.0 * Z_95 * (var / n).sqrt();
        assert!(
            (width(400) / normal_width - 1.0).abs() < 0.1,
            "{}",
            width(400)
        );
    }

    #[test]
    fn paired_difference_removes_the_episodes_spread() {
        // the other run tracks every episode 20 steps longer: a wide spread of episodes, a
        // constant difference, so the paired interval is the point +20
        let base = bimodal(40).iter().map(|&v| v.min(480)).collect::<Vec<_>>();
        let other: Vec<u32> = base.iter().map(|&v| v + 20).collect();
        assert_eq!(
            paired_difference_interval(&base, &other).unwrap(),
            [20.0, 20.0]
        );
        // mixed gains and losses: the interval holds the mean difference, is signed, and is
        // narrower than the unpaired ATF intervals
        let other: Vec<u32> = base
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                if i % 3 == 0 {
                    v.saturating_sub(30)
                } else {
                    v + 15
                }
            })
            .collect();
        let [lo, hi] = paired_difference_interval(&base, &other).unwrap();
        let mean = other
            .iter()
            .zip(&base)
            .map(|(&b, &a)| f64::from(b) - f64::from(a))
            .sum::<f64>()
            / base.len() as f64;
        assert!(lo < mean && mean < hi && lo < 0.0, "{lo} {mean} {hi}");
        let unpaired = atf_interval(&base);
        assert!(hi - lo < unpaired[1] - unpaired[0]);
    }

    #[test]
    fn paired_difference_needs_one_value_per_episode_of_each() {
        let err = paired_difference_interval(&[1, 2, 3], &[1, 2]).unwrap_err();
        assert!(err.to_string().contains("3 and 2 values"), "{err}");
        assert_eq!(paired_difference_interval(&[], &[]).unwrap(), [0.0, 0.0]);
    }

    #[test]
    fn bootstrap_degenerate_inputs_give_no_nan() {
        assert_eq!(atf_interval(&[]), [0.0, 0.0]);
        assert_eq!(atf_interval(&[321]), [321.0, 321.0]);
        assert_eq!(atf_interval(&[500; 20]), [500.0, 500.0]);
        let [lo, hi] = atf_interval(&[0, 500]);
        assert!(lo == 0.0 && hi == 500.0);
    }
}
