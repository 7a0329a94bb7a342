//! Statistics of studies: the five-number summary, mean and sd of a
//! condition's runs (what `summary.csv` and the box plots show), and the
//! Mann-Whitney U test the thesis uses to compare conditions (e.g. section
//! 11.6, figure 11.7).
//!
//! Two-sided and one-sided p values; exact (the permutation distribution
//! of U) for small samples without ties, otherwise the normal approximation
//! with tie correction and continuity correction, as scipy's
//! `mannwhitneyu` computes them (the tests check both against it).
//!
//! The two-sample Kolmogorov-Smirnov test ([`ks_two_sample`]) asks whether
//! two samples come from one distribution (the world model's fixtures,
//! `launch/tests/world_model.rs`). The one-sample test
//! ([`ks_one_sample_normal`]) asks whether a sample is normal (section
//! 10.1.1's fitness distributions).

use serde::{Deserialize, Serialize};

/// Largest `n1 * n2` for which the exact distribution is used (when there
/// are no ties): scipy's automatic choice is exact below 8 per sample; the
/// exact count is cheap well beyond (40 x 40 runs), and more accurate.
pub const EXACT_MAX_PRODUCT: usize = 40 * 40;

/// The result of a Mann-Whitney U test of sample `a` against sample `b`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct MannWhitney {
    /// U of the first sample: the number of pairs (x from a, y from b) with
    /// x > y, ties counting one half.
    pub u: f64,
    /// P value of the two-sided test (the distributions differ).
    pub p_two_sided: f64,
    /// P value of the one-sided test that `a` tends to be larger than `b`.
    pub p_greater: f64,
    /// Whether the p values come from the exact distribution.
    pub exact: bool,
}

/// What a sample of runs looks like: n, mean, sd (n - 1 denominator),
/// extremes and quartiles (linear interpolation between order statistics,
/// numpy's and R's default "type 7"), the numbers behind a box plot.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct SampleSummary {
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
}

impl SampleSummary {
    /// The summary of `values` (NaNs are left out); `None` when nothing is left.
    pub fn of(values: &[f64]) -> Option<SampleSummary> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 { (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() } else { 0.0 };
        Some(SampleSummary {
            n,
            mean,
            sd,
            min: v[0],
            q1: quantile_sorted(&v, 0.25),
            median: quantile_sorted(&v, 0.5),
            q3: quantile_sorted(&v, 0.75),
            max: v[n - 1],
        })
    }
}

/// The median of `values`, the mean of the two middle values for an even
/// count ([`quantile_sorted`] at 0.5, so a [`SampleSummary`]'s median is the
/// same number), in `f64::total_cmp`'s order; `None` for no values, so
/// each caller says what an empty sample means. The one median of the
/// workspace.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    Some(quantile_sorted(&sorted, 0.5))
}

/// The `q`-quantile of sorted, non-empty `sorted` by linear interpolation
/// (type 7); it panics on an empty slice (callers check, as [`median`]
/// and [`SampleSummary::of`] do).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Average ranks (1-based) of `values`, ties sharing the mean of their
/// ranks, and the tie correction term sum(t^3 - t) over tied groups.
fn ranks(values: &[f64]) -> (Vec<f64>, f64) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let mut out = vec![0.0; values.len()];
    let mut ties = 0.0;
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        let rank = 0.5 * ((start + 1) + end) as f64;
        for &i in &order[start..end] {
            out[i] = rank;
        }
        let t = (end - start) as f64;
        ties += t * t * t - t;
        start = end;
    }
    (out, ties)
}

/// The number of arrangements of n1 + n2 items giving each U = 0..=n1 n2,
/// as probabilities.
fn exact_distribution(n1: usize, n2: usize) -> Vec<f64> {
    // counts[i][j][u] by the recurrence f(i, j, u) = f(i-1, j, u-j) + f(i, j-1, u),
    // kept one row of i at a time.
    let max = n1 * n2;
    let mut prev: Vec<Vec<f64>> = (0..=n2)
        .map(|_| {
            let mut v = vec![0.0; max + 1];
            v[0] = 1.0;
            v
        })
        .collect();
    for _ in 1..=n1 {
        let mut row: Vec<Vec<f64>> = vec![vec![0.0; max + 1]; n2 + 1];
        row[0][0] = 1.0;
        for j in 1..=n2 {
            for u in 0..=max {
                let from_i = if u >= j { prev[j][u - j] } else { 0.0 };
                row[j][u] = from_i + row[j - 1][u];
            }
        }
        prev = row;
    }
    let counts = &prev[n2];
    let total: f64 = counts.iter().sum();
    counts.iter().map(|c| c / total).collect()
}

/// Upper tail of the standard normal distribution.
pub fn normal_sf(z: f64) -> f64 {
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

/// A two-sample Kolmogorov-Smirnov test: the largest distance between the
/// two empirical distribution functions, and its two-sided p value.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct KolmogorovSmirnov {
    /// D = sup_x |F_a(x) - F_b(x)|.
    pub d: f64,
    /// The asymptotic two-sided p value (Kolmogorov's distribution with
    /// Stephens' small-sample correction); 1 for an empty sample.
    pub p: f64,
}

/// The two-sample Kolmogorov-Smirnov test of `a` against `b` (NaN values
/// are left out). p = Q_KS((sqrt(n_e) + 0.12 + 0.11 / sqrt(n_e)) D) with
/// n_e = n_a n_b / (n_a + n_b) (Numerical Recipes, section 14.3), within
/// 0.005 of scipy's `ks_2samp(method="asymp")` on the tests' samples.
pub fn ks_two_sample(a: &[f64], b: &[f64]) -> KolmogorovSmirnov {
    let sorted = |v: &[f64]| {
        let mut v: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let (a, b) = (sorted(a), sorted(b));
    let (na, nb) = (a.len(), b.len());
    if na == 0 || nb == 0 {
        return KolmogorovSmirnov { d: 0.0, p: 1.0 };
    }
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < na && j < nb {
        let x = a[i].min(b[j]);
        while i < na && a[i] <= x {
            i += 1;
        }
        while j < nb && b[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / na as f64 - j as f64 / nb as f64).abs());
    }
    let ne = (na * nb) as f64 / (na + nb) as f64;
    let root = ne.sqrt();
    KolmogorovSmirnov { d, p: kolmogorov_sf((root + 0.12 + 0.11 / root) * d) }
}

/// The one-sample Kolmogorov-Smirnov test of normality that section
/// 10.1.1 applies to every distribution of a posteriori evaluations
/// (figure 10.1): D = sup_x |F_n(x) - Phi((x - m) / s)|, the largest
/// distance between the sample's empirical distribution function and the
/// normal distribution with the sample's own mean m and sd s (n - 1), and
/// p = Q_KS((sqrt(n) + 0.12 + 0.11 / sqrt(n)) D) (Numerical Recipes,
/// section 14.3). NaN values are left out. As in the thesis, m and s come
/// from the sample, which makes p conservative (Lilliefors): a rejection
/// stands, an acceptance is weak. Within a few percent of scipy's
/// `kstest(x, "norm", args=(m, s), method="exact")` on the tests' samples.
/// Fewer than 3 values, or no spread, give D = 0 and p = 1.
pub fn ks_one_sample_normal(values: &[f64]) -> KolmogorovSmirnov {
    let mut x: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    let n = x.len();
    if n < 3 {
        return KolmogorovSmirnov { d: 0.0, p: 1.0 };
    }
    x.sort_by(f64::total_cmp);
    let mean = x.iter().sum::<f64>() / n as f64;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    if sd.is_nan() || sd <= 0.0 {
        return KolmogorovSmirnov { d: 0.0, p: 1.0 };
    }
    let d = x
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let f = 1.0 - normal_sf((v - mean) / sd);
            (f - i as f64 / n as f64).max((i + 1) as f64 / n as f64 - f)
        })
        .fold(0.0f64, f64::max);
    let root = (n as f64).sqrt();
    KolmogorovSmirnov { d, p: kolmogorov_sf((root + 0.12 + 0.11 / root) * d) }
}

/// Upper tail of Kolmogorov's distribution, Q_KS(lambda) = 2 sum_{k>=1}
/// (-1)^(k-1) exp(-2 k^2 lambda^2) (1 for lambda near 0, where the series
/// converges too slowly and the value is 1 to 1e-12 anyway).
pub fn kolmogorov_sf(lambda: f64) -> f64 {
    if lambda < 0.2 {
        return 1.0;
    }
    let mut sum = 0.0;
    let mut sign = 1.0;
    for k in 1..=100 {
        let term = sign * (-2.0 * (k * k) as f64 * lambda * lambda).exp();
        sum += term;
        if term.abs() < 1e-16 * sum.abs().max(1e-300) {
            break;
        }
        sign = -sign;
    }
    (2.0 * sum).clamp(0.0, 1.0)
}

/// The Mann-Whitney U test of `a` against `b`. Empty samples give p = 1.
pub fn mann_whitney(a: &[f64], b: &[f64]) -> MannWhitney {
    let (n1, n2) = (a.len(), b.len());
    if n1 == 0 || n2 == 0 {
        return MannWhitney { u: 0.0, p_two_sided: 1.0, p_greater: 1.0, exact: true };
    }
    let all: Vec<f64> = a.iter().chain(b).copied().collect();
    let (r, ties) = ranks(&all);
    let r1: f64 = r[..n1].iter().sum();
    let u1 = r1 - (n1 * (n1 + 1)) as f64 / 2.0;
    let product = (n1 * n2) as f64;
    if ties == 0.0 && n1 * n2 <= EXACT_MAX_PRODUCT {
        let pmf = exact_distribution(n1, n2);
        let k = u1.round() as usize;
        let sf: f64 = pmf[k..].iter().sum();
        let cdf: f64 = pmf[..=k].iter().sum();
        return MannWhitney { u: u1, p_two_sided: (2.0 * sf.min(cdf)).min(1.0), p_greater: sf.min(1.0), exact: true };
    }
    let n = (n1 + n2) as f64;
    let mean = product / 2.0;
    let variance = product / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)));
    if variance <= 0.0 {
        return MannWhitney { u: u1, p_two_sided: 1.0, p_greater: 1.0, exact: false };
    }
    let sd = variance.sqrt();
    let p_greater = normal_sf((u1 - mean - 0.5) / sd);
    let u = u1.max(product - u1);
    let p_two_sided = (2.0 * normal_sf((u - mean - 0.5) / sd)).min(1.0);
    MannWhitney { u: u1, p_two_sided, p_greater, exact: false }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_is_the_middle_value_or_the_mean_of_the_two_and_none_of_nothing() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[7.0]), Some(7.0));
        assert_eq!(median(&[]), None);
        let d = SampleSummary::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!(Some(d.median), median(&[4.0, 1.0, 3.0, 2.0]), "one median");
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-12)
    }

    /// Reference values from scipy 1.x, `scipy.stats.mannwhitneyu(a, b,
    /// alternative=..., method=...)`: "exact" for the samples without ties,
    /// "asymptotic" (with its default continuity correction) otherwise.
    #[test]
    fn agrees_with_scipy() {
        // (a, b, U, two-sided p, one-sided p, exact)
        type Case = (Vec<f64>, Vec<f64>, f64, f64, f64, bool);
        let cases: [Case; 5] = [
            (
                vec![0.81, 0.79, 0.85, 0.9, 0.77],
                vec![0.5, 0.62, 0.71, 0.55, 0.8],
                23.0,
                0.031_746_031_746_031_744,
                0.015_873_015_873_015_872,
                true,
            ),
            (
                vec![1.2, 3.4, 2.2, 5.6, 4.1, 3.3, 2.8],
                vec![2.0, 1.1, 0.4, 1.9, 2.5, 3.0],
                35.0,
                0.051_282_051_282_051_28,
                0.025_641_025_641_025_64,
                true,
            ),
            (
                [1, 2, 2, 3, 3, 3, 4, 5, 6, 7, 8, 9].map(f64::from).to_vec(),
                [2, 3, 4, 4, 5, 5, 6, 1, 1, 0, 2, 3, 4].map(f64::from).to_vec(),
                99.0,
                0.260_287_815_978_824,
                0.130_143_907_989_412,
                false,
            ),
            (
                (0..25).map(|i| 0.1 * i as f64).collect(),
                (0..22).map(|i| 0.1 * i as f64 + 0.35).collect(),
                231.0,
                0.357_088_969_598_585_77,
                0.826_959_484_626_745_4,
                true,
            ),
            (
                (0..45).map(|i| 0.1 * i as f64).collect(),
                (0..40).map(|i| 0.1 * i as f64 + 0.35).collect(),
                860.0,
                0.728_006_831_865_699_9,
                0.639_297_853_652_677,
                false,
            ),
        ];
        for (a, b, u, two, greater, exact) in cases {
            let r = mann_whitney(&a, &b);
            assert_eq!(r.u, u, "{a:?} {b:?}");
            assert_eq!(r.exact, exact);
            assert!(close(r.p_two_sided, two, 1e-6), "{r:?} vs {two}");
            assert!(close(r.p_greater, greater, 1e-6), "{r:?} vs {greater}");
        }
    }

    #[test]
    fn smallest_case_by_hand() {
        // Six equally likely arrangements of {1,2,3,4} into two pairs; only
        // a = {3,4} gives U = 4.
        let r = mann_whitney(&[3.0, 4.0], &[1.0, 2.0]);
        assert_eq!(r.u, 4.0);
        assert!(r.exact);
        assert!((r.p_greater - 1.0 / 6.0).abs() < 1e-12, "{r:?}");
        assert!((r.p_two_sided - 2.0 / 6.0).abs() < 1e-12, "{r:?}");
        let r = mann_whitney(&[1.0, 2.0], &[3.0, 4.0]);
        assert_eq!(r.u, 0.0);
        assert!((r.p_greater - 1.0).abs() < 1e-12);
    }

    #[test]
    fn normal_approximation_agrees_with_the_exact_p() {
        let a: Vec<f64> = (0..20).map(|i| (i as f64 * 0.37).sin() + 0.4).collect();
        let b: Vec<f64> = (0..20).map(|i| (i as f64 * 0.53 + 1.0).cos()).collect();
        let exact = mann_whitney(&a, &b);
        assert!(exact.exact);
        // One tie between the samples forces the approximation.
        let mut tied = b.clone();
        tied[0] = a[0];
        let approx = mann_whitney(&a, &tied);
        assert!(!approx.exact);
        assert!((approx.p_greater - exact.p_greater).abs() < 0.03, "{approx:?} vs {exact:?}");
    }

    #[test]
    fn separated_samples_are_significant_and_equal_ones_are_not() {
        let low: Vec<f64> = (0..20).map(|i| i as f64 / 100.0).collect();
        let high: Vec<f64> = low.iter().map(|v| v + 0.5).collect();
        assert!(mann_whitney(&high, &low).p_greater < 1e-6);
        assert!(mann_whitney(&high, &low).p_two_sided < 2e-6);
        assert!(mann_whitney(&low, &high).p_greater > 0.99);
        let same = mann_whitney(&low, &low);
        assert!(same.p_greater > 0.4 && same.p_greater < 0.6, "{same:?}");
        assert!(same.p_two_sided > 0.9, "{same:?}");
    }

    /// Reference: scipy 1.17 `kstwobign.sf` and `ks_2samp(a, b,
    /// method="asymp")` for the samples below.
    #[test]
    fn kolmogorov_smirnov_agrees_with_scipy() {
        assert!(close(kolmogorov_sf(1.36), 0.049_485_876_755_377_876, 1e-9));
        assert!(close(kolmogorov_sf(0.5), 0.963_945_243_664_875_1, 1e-9));
        let a: Vec<f64> = (0..20).map(|i| 0.1 * i as f64).collect();
        let b: Vec<f64> = (0..25).map(|i| 0.1 * i as f64 + 0.35).collect();
        let ks = ks_two_sample(&a, &b);
        assert!(close(ks.d, 0.36, 1e-12), "{ks:?}");
        assert!((ks.p - 0.087_899_630_592_962_02).abs() < 0.005, "{ks:?}");
        let same = ks_two_sample(&a, &a);
        assert_eq!((same.d, same.p), (0.0, 1.0));
        // Far apart: D = 1 and a p value that rejects.
        let far: Vec<f64> = a.iter().map(|x| x + 10.0).collect();
        let ks = ks_two_sample(&a, &far);
        assert_eq!(ks.d, 1.0);
        assert!(ks.p < 1e-6, "{ks:?}");
        assert_eq!(ks_two_sample(&[], &a).p, 1.0);
    }

    /// Reference: numpy 1.x `np.percentile(v, [25, 50, 75])` and
    /// `np.std(v, ddof=1)` for v = [7, 1, 3, 9, 4, 4].
    #[test]
    fn describe_agrees_with_numpy() {
        let d = SampleSummary::of(&[7.0, 1.0, 3.0, 9.0, 4.0, 4.0]).unwrap();
        assert_eq!(d.n, 6);
        assert!(close(d.mean, 4.666_666_666_666_667, 1e-12));
        assert!(close(d.sd, 2.875_181_153_713_063_7, 1e-12), "{d:?}");
        assert_eq!((d.min, d.q1, d.median, d.q3, d.max), (1.0, 3.25, 4.0, 6.25, 9.0));
        let one = SampleSummary::of(&[2.5, f64::NAN]).unwrap();
        assert_eq!((one.n, one.sd, one.q1, one.q3), (1, 0.0, 2.5, 2.5));
        assert!(SampleSummary::of(&[]).is_none());
    }

    #[test]
    fn ranks_share_ties() {
        let (r, t) = ranks(&[3.0, 1.0, 3.0, 2.0]);
        assert_eq!(r, vec![3.5, 1.0, 3.5, 2.0]);
        assert_eq!(t, 6.0);
    }

    #[test]
    fn normal_tail() {
        assert!(close(normal_sf(0.0), 0.5, 1e-7));
        assert!(close(normal_sf(1.959_963_984_540_054), 0.025, 1e-6));
        assert!(close(normal_sf(-1.0), 0.841_344_746_068_542_9, 1e-6));
        assert!(close(normal_sf(4.0), 3.167_124_183_311_998e-5, 1e-6));
    }

    #[test]
    fn the_exact_distribution_sums_to_one_and_is_symmetric() {
        let p = exact_distribution(4, 6);
        assert_eq!(p.len(), 25);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for u in 0..=24 {
            assert!((p[u] - p[24 - u]).abs() < 1e-15);
        }
        // One arrangement in C(10, 4) = 210 gives U = 0.
        assert!((p[0] - 1.0 / 210.0).abs() < 1e-15);
    }

    /// Reference values from scipy 1.17, `scipy.stats.kstest(x, "norm",
    /// args=(x.mean(), x.std(ddof=1)), method="exact")`: (D, p).
    #[test]
    fn the_one_sample_normality_test_agrees_with_scipy() {
        let golden = |n: usize| (1..=n).map(|i| (i as f64 * 0.618_033_988_749_894_9) % 1.0).collect::<Vec<_>>();
        let squares: Vec<f64> = (1..=40).map(|i| (i as f64 / 20.0).powi(2)).collect();
        let exponential: Vec<f64> = (1..=300).map(|i| -(1.0 - (i as f64 - 0.5) / 300.0).ln()).collect();
        let cases: [(Vec<f64>, f64, f64); 4] = [
            (golden(50), 0.071_892_778_352_185_77, 0.941_858_873_311_295_4),
            (squares, 0.131_811_917_630_432_26, 0.452_114_461_665_345_63),
            (golden(1000), 0.058_081_086_794_094_63, 0.002_251_855_853_145_788_5),
            (exponential, 0.157_801_955_329_740_56, 5.429_307_079_366_262e-7),
        ];
        for (x, d, p) in cases {
            let ks = ks_one_sample_normal(&x);
            assert!(close(ks.d, d, 1e-6), "n {}: D {} against scipy's {d}", x.len(), ks.d);
            assert!(close(ks.p, p, 0.05), "n {}: p {} against scipy's {p}", x.len(), ks.p);
        }
    }

    #[test]
    fn normal_quantiles_pass_the_normality_test_and_a_uniform_sample_of_a_thousand_fails_it() {
        // The sample's own normal quantiles: D is only the steps' height.
        let quantiles: Vec<f64> = (1..=500)
            .map(|i| {
                let q = (i as f64 - 0.5) / 500.0;
                // Bisect Phi(z) = q.
                let (mut lo, mut hi) = (-10.0f64, 10.0f64);
                for _ in 0..100 {
                    let mid = 0.5 * (lo + hi);
                    if 1.0 - normal_sf(mid) < q { lo = mid } else { hi = mid }
                }
                0.5 * (lo + hi)
            })
            .collect();
        let ks = ks_one_sample_normal(&quantiles);
        assert!(ks.d < 0.01 && ks.p > 0.99, "{ks:?}");
        let uniform: Vec<f64> = (1..=1000).map(|i| (i as f64 - 0.5) / 1000.0).collect();
        let ks = ks_one_sample_normal(&uniform);
        assert!(ks.p < 0.01, "{ks:?}");
        assert_eq!(ks_one_sample_normal(&[1.0, 1.0, 1.0]), KolmogorovSmirnov { d: 0.0, p: 1.0 });
        assert_eq!(ks_one_sample_normal(&[1.0, 2.0]).p, 1.0);
    }
}
