//! Statistics of a sweep, as pure functions: mean, sample standard
//! deviation, median, and percentile-bootstrap confidence intervals of a
//! mean and of a difference of means, from a seeded generator so that the
//! same numbers always give the same interval.
//!
//! A missing value (a member that never reached a level) is never a
//! number here: [`describe`] counts it apart and summarizes the others.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 10_000;

/// The arithmetic mean; `None` for no values.
pub fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// The sample standard deviation (divisor `n − 1`); `None` below 2 values.
pub fn sd(xs: &[f64]) -> Option<f64> {
    if xs.len() < 2 {
        return None;
    }
    let m = mean(xs)?;
    let ss: f64 = xs.iter().map(|x| (x - m) * (x - m)).sum();
    Some((ss / (xs.len() - 1) as f64).sqrt())
}

/// The `q`-quantile (0 ≤ q ≤ 1) of sorted values, linear between order
/// statistics (Hyndman & Fan type 7, as R and NumPy by default).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// The median; `None` for no values.
pub fn median(xs: &[f64]) -> Option<f64> {
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    quantile_sorted(&s, 0.5)
}

fn resample_mean(xs: &[f64], rng: &mut ChaCha8Rng) -> f64 {
    let n = xs.len();
    let mut sum = 0.0;
    for _ in 0..n {
        sum += xs[rng.random_range(0..n)];
    }
    sum / n as f64
}

fn percentile_interval(mut stats: Vec<f64>, level: f64) -> (f64, f64) {
    stats.sort_by(f64::total_cmp);
    let a = (1.0 - level) / 2.0;
    // Non-empty: the callers draw at least one resample.
    (
        quantile_sorted(&stats, a).unwrap_or(f64::NAN),
        quantile_sorted(&stats, 1.0 - a).unwrap_or(f64::NAN),
    )
}

/// Percentile-bootstrap interval at `level` (e.g. 0.95) of the mean of
/// `xs`, from `resamples` resamples drawn by a generator seeded with
/// `seed`; `None` below 2 values.
pub fn bootstrap_mean_ci(
    xs: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
) -> Option<(f64, f64)> {
    if xs.len() < 2 || resamples == 0 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let means = (0..resamples)
        .map(|_| resample_mean(xs, &mut rng))
        .collect();
    Some(percentile_interval(means, level))
}

/// Percentile-bootstrap interval of `mean(b) − mean(a)`, resampling each
/// group on its own; `None` unless both have 2 values or more.
pub fn bootstrap_diff_ci(
    a: &[f64],
    b: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
) -> Option<(f64, f64)> {
    if a.len() < 2 || b.len() < 2 || resamples == 0 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let diffs = (0..resamples)
        .map(|_| {
            let ma = resample_mean(a, &mut rng);
            resample_mean(b, &mut rng) - ma
        })
        .collect();
    Some(percentile_interval(diffs, level))
}

/// The means of `groups` in each of `resamples` bootstrap resamples. With
/// `paired`, the groups are columns of one table (equal lengths: value `r`
/// of every group belongs to replicate `r`) and one draw of row indices
/// resamples them all; else each group is resampled on its own. `None`
/// unless every group has 2 values or more (and, paired, one length).
pub fn bootstrap_means(
    groups: &[&[f64]],
    paired: bool,
    resamples: usize,
    seed: u64,
) -> Option<Vec<Vec<f64>>> {
    if groups.is_empty() || groups.iter().any(|g| g.len() < 2) || resamples == 0 {
        return None;
    }
    let n = groups[0].len();
    if paired && groups.iter().any(|g| g.len() != n) {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(resamples);
    let mut rows = vec![0usize; n];
    for _ in 0..resamples {
        if paired {
            for r in rows.iter_mut() {
                *r = rng.random_range(0..n);
            }
            out.push(
                groups
                    .iter()
                    .map(|g| rows.iter().map(|&r| g[r]).sum::<f64>() / n as f64)
                    .collect(),
            );
        } else {
            out.push(groups.iter().map(|g| resample_mean(g, &mut rng)).collect());
        }
    }
    Some(out)
}

/// Percentile-bootstrap interval at `level` of `mean(b) / mean(a)`,
/// resampled as [`bootstrap_means`] does.
pub fn bootstrap_ratio_ci(
    a: &[f64],
    b: &[f64],
    paired: bool,
    resamples: usize,
    level: f64,
    seed: u64,
) -> Option<(f64, f64)> {
    let means = bootstrap_means(&[a, b], paired, resamples, seed)?;
    Some(percentile_interval(
        means.iter().map(|m| m[1] / m[0]).collect(),
        level,
    ))
}

/// The share of bootstrap resamples (as [`bootstrap_means`]) in which the
/// means of `groups` increase strictly in the order given: the bootstrap
/// confidence that `mean(g₀) < mean(g₁) < …`.
pub fn order_confidence(
    groups: &[&[f64]],
    paired: bool,
    resamples: usize,
    seed: u64,
) -> Option<f64> {
    let means = bootstrap_means(groups, paired, resamples, seed)?;
    let hits = means
        .iter()
        .filter(|m| m.windows(2).all(|w| w[0] < w[1]))
        .count();
    Some(hits as f64 / means.len() as f64)
}

/// One quantity over the members of a configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Description {
    /// Members with a value.
    pub n: usize,
    /// Members without one (a level not reached).
    pub missing: usize,
    /// Mean of the values.
    pub mean: Option<f64>,
    /// Sample standard deviation.
    pub sd: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// 95 % percentile-bootstrap interval of the mean.
    pub ci95: Option<[f64; 2]>,
}

/// [`Description`] of `values` (`None` = missing), the interval drawn with `seed`.
pub fn describe(values: &[Option<f64>], seed: u64) -> Description {
    let xs: Vec<f64> = values.iter().flatten().copied().collect();
    Description {
        n: xs.len(),
        missing: values.len() - xs.len(),
        mean: mean(&xs),
        sd: sd(&xs),
        median: median(&xs),
        ci95: bootstrap_mean_ci(&xs, RESAMPLES, 0.95, seed).map(|(l, h)| [l, h]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_sd_median_of_known_data() {
        let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&xs), Some(5.0));
        // Σ(x − 5)² = 32, / 7.
        assert!((sd(&xs).unwrap() - (32.0f64 / 7.0).sqrt()).abs() < 1e-15);
        assert_eq!(median(&xs), Some(4.5));
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(mean(&[]), None);
        assert_eq!(sd(&[1.0]), None);
        assert_eq!(median(&[]), None);
        let s = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile_sorted(&s, 0.25), Some(2.0));
        assert_eq!(quantile_sorted(&s, 0.1), Some(1.4));
        assert_eq!(quantile_sorted(&s, 1.0), Some(5.0));
    }

    fn sample(n: usize, seed: u64) -> Vec<f64> {
        // Uniform on [0, 10): mean 5, sd 10/√12 ≈ 2.887.
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| 10.0 * r.random::<f64>()).collect()
    }

    #[test]
    fn the_bootstrap_interval_holds_the_mean_shrinks_with_n_and_is_seeded() {
        let small = sample(16, 1);
        let large = sample(256, 1);
        let (a, b) = bootstrap_mean_ci(&small, RESAMPLES, 0.95, 42).unwrap();
        let (c, d) = bootstrap_mean_ci(&large, RESAMPLES, 0.95, 42).unwrap();
        let (ms, ml) = (mean(&small).unwrap(), mean(&large).unwrap());
        assert!(a < ms && ms < b, "{a} {ms} {b}");
        assert!(c < ml && ml < d, "{c} {ml} {d}");
        // Width ≈ 2 · 1.96 · σ/√n: 2.83 at n = 16, 0.71 at n = 256 (16× the
        // members, a quarter of the width).
        let (ws, wl) = (b - a, d - c);
        assert!((2.0..3.6).contains(&ws), "{ws}");
        assert!((0.55..0.85).contains(&wl), "{wl}");
        assert!(wl < ws / 3.0, "{ws} {wl}");
        // Same seed, same bits; another seed, another interval.
        assert_eq!(bootstrap_mean_ci(&small, RESAMPLES, 0.95, 42), Some((a, b)));
        assert_ne!(bootstrap_mean_ci(&small, RESAMPLES, 0.95, 43), Some((a, b)));
        // Constant data: a point.
        assert_eq!(bootstrap_mean_ci(&[3.0; 5], 100, 0.95, 1), Some((3.0, 3.0)));
        assert_eq!(bootstrap_mean_ci(&[3.0], 100, 0.95, 1), None);
    }

    #[test]
    fn the_difference_interval_finds_a_shift() {
        let a = sample(64, 2);
        let b: Vec<f64> = sample(64, 3).iter().map(|x| x + 4.0).collect();
        let d = mean(&b).unwrap() - mean(&a).unwrap();
        let (lo, hi) = bootstrap_diff_ci(&a, &b, RESAMPLES, 0.95, 9).unwrap();
        assert!(lo < d && d < hi, "{lo} {d} {hi}");
        assert!(lo > 2.0 && hi < 6.0, "{lo} {hi}");
        // Two samples of one distribution: the interval holds 0.
        let (lo, hi) = bootstrap_diff_ci(&a, &sample(64, 4), RESAMPLES, 0.95, 9).unwrap();
        assert!(lo < 0.0 && 0.0 < hi, "{lo} {hi}");
        assert_eq!(bootstrap_diff_ci(&a, &[1.0], 100, 0.95, 9), None);
    }

    #[test]
    fn pairing_removes_the_shared_noise() {
        // b = a + 1 exactly, a spread widely: paired resampling sees the
        // shift in every resample; unpaired, the spread hides it often.
        let a = sample(32, 5).iter().map(|x| 10.0 * x).collect::<Vec<_>>();
        let b: Vec<f64> = a.iter().map(|x| x + 1.0).collect();
        assert_eq!(order_confidence(&[&a, &b], true, 2000, 1), Some(1.0));
        let un = order_confidence(&[&a, &b], false, 2000, 1).unwrap();
        assert!((0.45..0.75).contains(&un), "{un}");
        // The reverse order never holds paired.
        assert_eq!(order_confidence(&[&b, &a], true, 2000, 1), Some(0.0));
        // Three groups: a < b < c holds in every paired resample.
        let c: Vec<f64> = a.iter().map(|x| x + 2.0).collect();
        assert_eq!(order_confidence(&[&a, &b, &c], true, 500, 2), Some(1.0));
        assert_eq!(order_confidence(&[&a, &c, &b], true, 500, 2), Some(0.0));
        // Paired needs one length.
        assert_eq!(bootstrap_means(&[&a, &b[..5]], true, 10, 1), None);
        assert!(bootstrap_means(&[&a, &b[..5]], false, 10, 1).is_some());
        // A ratio of exactly 2: a point, paired; unpaired, an interval about 2.
        let d: Vec<f64> = a.iter().map(|x| 2.0 * x).collect();
        assert_eq!(
            bootstrap_ratio_ci(&a, &d, true, 500, 0.95, 3),
            Some((2.0, 2.0))
        );
        let (lo, hi) = bootstrap_ratio_ci(&a, &d, false, 2000, 0.95, 3).unwrap();
        assert!(lo < 2.0 && 2.0 < hi && lo > 1.2 && hi < 3.3, "{lo} {hi}");
    }

    #[test]
    fn missing_values_are_counted_not_averaged() {
        let d = describe(&[Some(1.0), None, Some(3.0), None], 5);
        assert_eq!((d.n, d.missing), (2, 2));
        assert_eq!(d.mean, Some(2.0));
        assert_eq!(d.median, Some(2.0));
        assert!((d.sd.unwrap() - 2f64.sqrt()).abs() < 1e-15);
        let [lo, hi] = d.ci95.unwrap();
        assert!((1.0..=2.0).contains(&lo) && (2.0..=3.0).contains(&hi));
        let none = describe(&[None, None], 5);
        assert_eq!(
            (none.n, none.missing, none.mean, none.ci95),
            (0, 2, None, None)
        );
    }
}
