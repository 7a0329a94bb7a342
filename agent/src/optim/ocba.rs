//! Optimal Computing Budget Allocation (section 11.1, Chen et al.): how many
//! of a budget of new samples each candidate gets, so that the best one is
//! identified with the highest probability.
//!
//! Written for **maximisation**: the best candidate b has the highest mean
//! and `delta_{b,i} = mean_b - mean_i >= 0` (the thesis' section 11.1 writes
//! minimisation and notes that negating means switches the sense).
//!
//! * Equation 11.2: `N_i / N_j = ((sigma_i / delta_{b,i}) / (sigma_j / delta_{b,j}))^2`
//!   for i, j != b, i.e. `N_i` proportional to `sigma_i^2 / delta_{b,i}^2`.
//! * Equation 11.3: `N_b = sigma_b sqrt(sum_{i != b} N_i^2 / sigma_i^2)`
//!   (the standard deviation of b, not its variance).
//!
//! Integer allocation (Chen et al.'s reference code, see
//! `shared/reference/khepera3.md`): with T = samples already taken plus the
//! budget, each candidate's target is `floor(T ratio_i / sum ratios)`; a
//! candidate whose target is below the samples it already has keeps them and
//! leaves the pool, T is recomputed without it, and so on; the rounding
//! remainder goes to the best; each candidate gets `target - samples` new
//! samples.
//!
//! # Edge cases (each an explicit rule, each tested)
//! 1. **No samples yet** (count 0): its mean is unknown, so before anything
//!    else each such candidate gets one sample, in key order, while the
//!    budget lasts; it then takes no part in the rest of this allocation.
//! 2. **A single sampled candidate** gets the whole remaining budget.
//! 3. **All means equal**: the mean differences carry no information, so the
//!    budget levels the sample counts: each new sample goes to the candidate
//!    with the fewest samples, ties by key.
//! 4. **Ties for the best**: b is the tied candidate with the most samples,
//!    then the smallest key (the same rule as [`crate::optim::Belief::beats`]);
//!    the others tied with it count as being at distance `1e-6 x (mean_b -
//!    lowest mean)` from it, so they, and b, take almost all of the budget:
//!    they cannot be told apart from the best yet.
//! 5. **One sample** (count 1): the variance is unknown; it is taken to be
//!    the largest sample variance among candidates with two or more samples
//!    (the pessimistic guess), or 1 if there is none.
//! 6. **Zero variance** (count >= 2, all samples equal): floored at `1e-6 x`
//!    the largest sample variance, so such a candidate gets (almost) no new
//!    samples unless it is tied with the best. When no candidate has a
//!    positive variance (noise-free evaluations, or too few samples to see
//!    noise), every variance is taken as 1: then only the mean differences
//!    decide, `N_i` proportional to `1 / delta_{b,i}^2`.
//!
//! Ratios are computed in logarithms and normalised by the largest, so no
//! combination of tiny differences and large variances overflows. Candidates
//! are processed in key order whatever the order they are given in, so the
//! result does not depend on that order.

use protocol::Stats;

/// Relative floor on a sample variance (rule 6).
pub const VARIANCE_FLOOR: f64 = 1e-6;
/// Relative floor on a mean difference to the best (rule 4).
pub const DELTA_FLOOR: f64 = 1e-6;

/// How many new samples each candidate gets out of `budget`, in the order
/// the candidates are given. Keys must be distinct; they only fix the order
/// of processing and break ties. The result always sums to `budget` when
/// there is at least one candidate (and is empty otherwise).
pub fn allocate<K: Ord>(candidates: &[(K, Stats)], budget: u64) -> Vec<u64> {
    let n = candidates.len();
    let mut out = vec![0u64; n];
    if n == 0 || budget == 0 {
        return out;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| candidates[a].0.cmp(&candidates[b].0));
    debug_assert!(order.windows(2).all(|w| candidates[w[0]].0 != candidates[w[1]].0), "keys must be distinct");

    // Rule 1.
    let mut left = budget;
    for &i in &order {
        if left == 0 {
            return out;
        }
        if candidates[i].1.count == 0 {
            out[i] = 1;
            left -= 1;
        }
    }
    if left == 0 {
        return out;
    }
    let sampled: Vec<usize> = order.iter().copied().filter(|&i| candidates[i].1.count > 0).collect();
    if sampled.is_empty() {
        // Everybody has just received its first sample: level the rest.
        let counts: Vec<u64> = order.iter().map(|&i| out[i]).collect();
        for (k, extra) in level(&counts, left).into_iter().enumerate() {
            out[order[k]] += extra;
        }
        return out;
    }
    let stats: Vec<Stats> = sampled.iter().map(|&i| candidates[i].1).collect();
    let counts: Vec<u64> = stats.iter().map(|s| s.count).collect();
    // Rule 2.
    if sampled.len() == 1 {
        out[sampled[0]] += left;
        return out;
    }
    let Some((best, ratio)) = ratios_in_order(&stats) else {
        // Rule 3.
        for (k, extra) in level(&counts, left).into_iter().enumerate() {
            out[sampled[k]] += extra;
        }
        return out;
    };
    for (k, extra) in integer_allocation(&counts, &ratio, best, left).into_iter().enumerate() {
        out[sampled[k]] += extra;
    }
    out
}

/// The OCBA ratios of equations 11.2 and 11.3 (normalised so the largest is
/// 1), in the order given, with the edge-case rules of the module; 0 for
/// candidates without samples, and equal ratios when all means are equal.
pub fn ratios<K: Ord>(candidates: &[(K, Stats)]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..candidates.len()).filter(|&i| candidates[i].1.count > 0).collect();
    order.sort_by(|&a, &b| candidates[a].0.cmp(&candidates[b].0));
    let stats: Vec<Stats> = order.iter().map(|&i| candidates[i].1).collect();
    let mut out = vec![0.0; candidates.len()];
    match ratios_in_order(&stats) {
        Some((_, r)) => order.iter().zip(r).for_each(|(&i, r)| out[i] = r),
        None => order.iter().for_each(|&i| out[i] = 1.0),
    }
    out
}

/// Index of the best candidate (rule 4) and the ratios, for candidates that
/// all have samples, in key order. `None` when all means are equal (rule 3)
/// or there are fewer than two candidates.
fn ratios_in_order(stats: &[Stats]) -> Option<(usize, Vec<f64>)> {
    if stats.len() < 2 {
        return None;
    }
    // Best: highest mean, then most samples, then first in key order.
    let mut best = 0;
    for (i, s) in stats.iter().enumerate().skip(1) {
        let b = &stats[best];
        if s.mean > b.mean || (s.mean == b.mean && s.count > b.count) {
            best = i;
        }
    }
    let lowest = stats.iter().map(|s| s.mean).fold(f64::INFINITY, f64::min);
    let spread = stats[best].mean - lowest;
    if spread.is_nan() || spread <= 0.0 {
        return None;
    }
    // Rules 5 and 6: the variances used.
    let known_max = stats.iter().filter(|s| s.count >= 2).map(|s| s.variance()).fold(0.0, f64::max);
    let variance: Vec<f64> = if known_max > 0.0 {
        stats
            .iter()
            .map(|s| if s.count >= 2 { s.variance().max(VARIANCE_FLOOR * known_max) } else { known_max })
            .collect()
    } else {
        vec![1.0; stats.len()]
    };
    // Equation 11.2 in logarithms: ln N_i = ln sigma_i^2 - 2 ln delta_{b,i}.
    let min_delta = DELTA_FLOOR * spread;
    let mut log_ratio = vec![0.0; stats.len()];
    for i in (0..stats.len()).filter(|&i| i != best) {
        let delta = (stats[best].mean - stats[i].mean).max(min_delta);
        log_ratio[i] = variance[i].ln() - 2.0 * delta.ln();
    }
    // Equation 11.3: ln N_b = ln sigma_b + 1/2 ln sum_{i != b} N_i^2 / sigma_i^2,
    // the sum by log-sum-exp.
    let terms: Vec<f64> =
        (0..stats.len()).filter(|&i| i != best).map(|i| 2.0 * log_ratio[i] - variance[i].ln()).collect();
    let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let log_sum = top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln();
    log_ratio[best] = 0.5 * variance[best].ln() + 0.5 * log_sum;
    let max = log_ratio.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some((best, log_ratio.iter().map(|l| (l - max).exp()).collect()))
}

/// Chen et al.'s integer allocation of `budget` new samples given the
/// samples already taken and the ratios; the remainder goes to `best`.
fn integer_allocation(counts: &[u64], ratio: &[f64], best: usize, budget: u64) -> Vec<u64> {
    let total: u64 = counts.iter().sum::<u64>() + budget;
    let mut target = vec![0u64; counts.len()];
    let mut in_pool = vec![true; counts.len()];
    let mut pool_budget = total;
    loop {
        let pool_ratio: f64 = (0..counts.len()).filter(|&i| in_pool[i]).map(|i| ratio[i]).sum();
        let mut changed = false;
        for i in 0..counts.len() {
            if !in_pool[i] {
                continue;
            }
            let share = if pool_ratio > 0.0 { (pool_budget as f64 * ratio[i] / pool_ratio).floor() as u64 } else { 0 };
            target[i] = share;
            if share < counts[i] {
                target[i] = counts[i];
                in_pool[i] = false;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        pool_budget = total - (0..counts.len()).filter(|&i| !in_pool[i]).map(|i| target[i]).sum::<u64>();
    }
    let assigned: u64 = target.iter().sum();
    target[best] += total.saturating_sub(assigned);
    target.iter().zip(counts).map(|(t, n)| t - n).collect()
}

/// Rule 3: each new sample to the candidate with the fewest samples, ties
/// by position (key order).
fn level(counts: &[u64], budget: u64) -> Vec<u64> {
    let mut extra = vec![0u64; counts.len()];
    for _ in 0..budget {
        let (k, _) = counts
            .iter()
            .zip(&extra)
            .enumerate()
            .min_by_key(|&(k, (c, e))| (c + e, k))
            .expect("at least one candidate");
        extra[k] += 1;
    }
    extra
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(count: u64, mean: f64, variance: f64) -> Stats {
        Stats { count, mean, m2: variance * (count.saturating_sub(1)) as f64 }
    }

    fn keyed(stats: &[Stats]) -> Vec<(usize, Stats)> {
        stats.iter().copied().enumerate().collect()
    }

    #[test]
    fn equations_11_2_and_11_3() {
        // b = 0; others at delta 0.1, 0.2, 0.1 with sigma 0.1, 0.1, 0.2.
        let c = keyed(&[st(5, 1.0, 0.04), st(5, 0.9, 0.01), st(5, 0.8, 0.01), st(5, 0.9, 0.04)]);
        let r = ratios(&c);
        let n = |sigma: f64, delta: f64| (sigma / delta).powi(2);
        let (n1, n2, n3) = (n(0.1, 0.1), n(0.1, 0.2), n(0.2, 0.1));
        assert!((r[1] / r[2] - n1 / n2).abs() < 1e-9);
        assert!((r[3] / r[1] - n3 / n1).abs() < 1e-9);
        let nb = 0.2 * (n1 * n1 / 0.01 + n2 * n2 / 0.01 + n3 * n3 / 0.04).sqrt();
        assert!((r[0] / r[1] - nb / n1).abs() < 1e-9);
    }

    #[test]
    fn integer_allocation_by_hand() {
        // Ratios from the test above: N_1 = 1, N_2 = 0.25, N_3 = 4,
        // N_b = 0.2 sqrt(100 + 6.25 + 400) = 4.5, sum 9.75. T = 20 + 19 = 39:
        // targets floor(39 x (4.5, 1, 0.25, 4) / 9.75) = (18, 4, 1, 16).
        // Candidates 1 and 2 already have 5: they keep them and leave; T = 29
        // over a sum of 8.5: (15, -, -, 13); the remainder 1 goes to the best:
        // (16, 5, 5, 13), i.e. new samples (11, 0, 0, 8).
        let c = keyed(&[st(5, 1.0, 0.04), st(5, 0.9, 0.01), st(5, 0.8, 0.01), st(5, 0.9, 0.04)]);
        assert_eq!(allocate(&c, 19), vec![11, 0, 0, 8]);
    }

    #[test]
    fn rule_1_unsampled_first() {
        let c = keyed(&[st(3, 0.5, 0.1), st(0, 0.0, 0.0), st(0, 0.0, 0.0)]);
        assert_eq!(allocate(&c, 1), vec![0, 1, 0]);
        assert_eq!(allocate(&c, 2), vec![0, 1, 1]);
        assert_eq!(allocate(&c, 5), vec![3, 1, 1]);
        let none = keyed(&[Stats::EMPTY, Stats::EMPTY, Stats::EMPTY]);
        assert_eq!(allocate(&none, 7), vec![3, 2, 2]);
    }

    #[test]
    fn rule_3_all_means_equal_levels_counts() {
        let c = keyed(&[st(4, 0.5, 0.1), st(2, 0.5, 0.3), st(3, 0.5, 0.0)]);
        assert_eq!(allocate(&c, 1), vec![0, 1, 0]);
        assert_eq!(allocate(&c, 3), vec![0, 2, 1]);
        assert_eq!(allocate(&c, 6), vec![1, 3, 2]);
    }

    #[test]
    fn rule_4_ties_for_the_best_share_the_budget() {
        let c = keyed(&[st(4, 0.2, 0.01), st(4, 0.9, 0.01), st(4, 0.9, 0.01), st(4, 0.5, 0.01)]);
        let a = allocate(&c, 20);
        assert_eq!(a.iter().sum::<u64>(), 20);
        assert_eq!(a[0] + a[3], 0, "{a:?}");
        assert!(a[1] > 0 && a[2] > 0, "{a:?}");
        // Tied candidates with equal variances end up with equal totals (up
        // to the rounding remainder, which goes to the best: the one with
        // more samples).
        let c2 = keyed(&[st(4, 0.2, 0.01), st(4, 0.9, 0.01), st(6, 0.9, 0.01)]);
        let a2 = allocate(&c2, 21);
        assert_eq!((a2[0], 4 + a2[1], 6 + a2[2]), (0, 15, 16), "{a2:?}");
    }

    #[test]
    fn rule_5_and_6_degenerate_variances() {
        // Noise-free: every variance 0, allocation follows 1 / delta^2.
        let c = keyed(&[st(2, 1.0, 0.0), st(2, 0.9, 0.0), st(2, 0.0, 0.0)]);
        let a = allocate(&c, 10);
        assert_eq!(a.iter().sum::<u64>(), 10);
        assert!(a[1] > a[2], "{a:?}");
        // A zero-variance candidate among noisy ones gets nothing.
        let c = keyed(&[st(3, 1.0, 0.04), st(3, 0.9, 0.0), st(3, 0.9, 0.04)]);
        let a = allocate(&c, 10);
        assert_eq!(a[1], 0, "{a:?}");
        // One sample: as noisy as the noisiest, so it gets samples.
        let c = keyed(&[st(3, 1.0, 0.04), st(1, 0.9, 0.0), st(3, 0.9, 0.01)]);
        let a = allocate(&c, 10);
        assert!(a[1] > a[2], "{a:?}");
        // Only one-sample candidates: equal variances.
        let c = keyed(&[st(1, 1.0, 0.0), st(1, 0.9, 0.0), st(1, 0.0, 0.0)]);
        assert_eq!(allocate(&c, 10).iter().sum::<u64>(), 10);
    }

    #[test]
    fn rule_2_and_trivial_cases() {
        assert_eq!(allocate(&keyed(&[st(2, 0.3, 0.1)]), 5), vec![5]);
        assert_eq!(allocate(&keyed(&[st(2, 0.3, 0.1), st(2, 0.1, 0.1)]), 0), vec![0, 0]);
        assert!(allocate::<u8>(&[], 5).is_empty());
        // Extreme scales do not overflow.
        let c = keyed(&[st(2, 1e-300, 1e300), st(2, 0.0, 1e-300), st(2, -1e-300, 1e300)]);
        assert_eq!(allocate(&c, 9).iter().sum::<u64>(), 9);
    }
}
