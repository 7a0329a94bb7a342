//! The Mann-Whitney U (Wilcoxon rank-sum) test, one-sided.
//!
//! The thesis compares learnt controllers by their distributions of fitness,
//! and so do the tests: "the learnt controller is better" means its
//! evaluations rank above the others' at p < 0.05, not that one mean came
//! out larger. Exact p-values without ties (the U distribution counted by
//! the usual recurrence); with ties, the normal approximation with tie and
//! continuity corrections.

/// The outcome of a one-sided test of "`a` tends to be larger than `b`".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MannWhitney {
    /// U of `a`: the number of pairs (x in a, y in b) with x > y, ties
    /// counting one half.
    pub u: f64,
    /// P(U >= u) when both samples come from one distribution.
    pub p: f64,
    /// Whether `p` is exact (no ties, small samples) or the normal
    /// approximation.
    pub exact: bool,
}

/// Largest n_a * n_b for the exact distribution.
const EXACT_LIMIT: usize = 40 * 40;

/// Tests whether the values of `a` tend to be larger than those of `b`.
///
/// Panics on an empty sample or a non-finite value (a test's bug).
pub fn mann_whitney_greater(a: &[f64], b: &[f64]) -> MannWhitney {
    assert!(!a.is_empty() && !b.is_empty(), "Mann-Whitney needs two non-empty samples");
    assert!(a.iter().chain(b).all(|v| v.is_finite()), "Mann-Whitney needs finite values");
    let (n1, n2) = (a.len(), b.len());
    let mut all: Vec<(f64, bool)> = a.iter().map(|&v| (v, true)).chain(b.iter().map(|&v| (v, false))).collect();
    all.sort_by(|x, y| x.0.total_cmp(&y.0));
    // Mid-ranks, and the tie correction sum of t^3 - t over tied groups.
    let mut rank_sum_a = 0.0;
    let mut ties = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0 == all[i].0 {
            j += 1;
        }
        let t = (j - i + 1) as f64;
        let mid_rank = (i + j) as f64 / 2.0 + 1.0;
        rank_sum_a += mid_rank * all[i..=j].iter().filter(|x| x.1).count() as f64;
        ties += t * t * t - t;
        i = j + 1;
    }
    let u = rank_sum_a - (n1 * (n1 + 1)) as f64 / 2.0;
    if ties == 0.0 && n1 * n2 <= EXACT_LIMIT {
        let counts = u_distribution(n1, n2);
        let total: f64 = counts.iter().sum();
        let from = u.round() as usize;
        let p = counts[from..].iter().sum::<f64>() / total;
        return MannWhitney { u, p, exact: true };
    }
    let n = (n1 + n2) as f64;
    let mean = (n1 * n2) as f64 / 2.0;
    let var = (n1 * n2) as f64 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)));
    let p = if var <= 0.0 { 1.0 } else { upper_normal_tail((u - mean - 0.5) / var.sqrt()) };
    MannWhitney { u, p, exact: false }
}

/// Number of arrangements of `m` values of one sample and `n` of the other
/// giving each U from 0 to m n: N(u; m, n) = N(u - n; m - 1, n) + N(u; m, n - 1).
fn u_distribution(m: usize, n: usize) -> Vec<f64> {
    // table[i][j][u]
    let mut table: Vec<Vec<Vec<f64>>> = vec![vec![Vec::new(); n + 1]; m + 1];
    for i in 0..=m {
        for j in 0..=n {
            let mut counts = vec![0.0; i * j + 1];
            if i == 0 || j == 0 {
                counts[0] = 1.0;
            } else {
                // The largest value belongs to `a` (it beats all j of `b`) or to `b`.
                for (u, c) in table[i - 1][j].iter().enumerate() {
                    counts[u + j] += c;
                }
                for (u, c) in table[i][j - 1].iter().enumerate() {
                    counts[u] += c;
                }
            }
            table[i][j] = counts;
        }
    }
    std::mem::take(&mut table[m][n])
}

/// P(Z >= z) for a standard normal Z.
fn upper_normal_tail(z: f64) -> f64 {
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

/// The complementary error function (Numerical Recipes' Chebyshev fit,
/// fractional error below 1.2e-7 everywhere).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98 + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smallest_case_by_hand() {
        // Six equally likely arrangements of {1,2,3,4} into two pairs; only
        // a = {3,4} gives U = 4.
        let r = mann_whitney_greater(&[3.0, 4.0], &[1.0, 2.0]);
        assert_eq!(r.u, 4.0);
        assert!(r.exact);
        assert!((r.p - 1.0 / 6.0).abs() < 1e-12, "{r:?}");
        let r = mann_whitney_greater(&[1.0, 2.0], &[3.0, 4.0]);
        assert_eq!(r.u, 0.0);
        assert_eq!(r.p, 1.0);
    }

    #[test]
    fn distribution_counts_every_arrangement() {
        let c = u_distribution(5, 7);
        assert_eq!(c.iter().sum::<f64>(), 792.0); // C(12, 5)
        assert_eq!(c.len(), 36);
        // Symmetric about m n / 2.
        for u in 0..c.len() {
            assert_eq!(c[u], c[c.len() - 1 - u]);
        }
    }

    #[test]
    fn normal_approximation_agrees_with_the_exact_p() {
        let a: Vec<f64> = (0..20).map(|i| (i as f64 * 0.37).sin() + 0.4).collect();
        let b: Vec<f64> = (0..20).map(|i| (i as f64 * 0.53 + 1.0).cos()).collect();
        let exact = mann_whitney_greater(&a, &b);
        assert!(exact.exact);
        // One tie between the samples forces the approximation.
        let mut tied = b.clone();
        tied[0] = a[0];
        let approx = mann_whitney_greater(&a, &tied);
        assert!(!approx.exact);
        let exact_tied_free = mann_whitney_greater(&a, &b);
        assert!((approx.p - exact_tied_free.p).abs() < 0.03, "{approx:?} vs {exact_tied_free:?}");
    }

    #[test]
    fn separated_samples_are_significant_and_equal_ones_are_not() {
        let low: Vec<f64> = (0..20).map(|i| i as f64 / 100.0).collect();
        let high: Vec<f64> = low.iter().map(|v| v + 0.5).collect();
        assert!(mann_whitney_greater(&high, &low).p < 1e-6);
        assert!(mann_whitney_greater(&low, &high).p > 0.99);
        let same = mann_whitney_greater(&low, &low);
        assert!(same.p > 0.4 && same.p < 0.6, "{same:?}");
    }
}
