//! Sample statistics of a candidate's fitness: count, mean and the sum of
//! squared deviations, from which the variance follows.
//!
//! This is the only implementation of equations 11.4 and 11.5 in the
//! project. It lives in the protocol crate because these statistics are what
//! robots share with their neighbours (section 11.2): the wire carries
//! `count`, `mean` and `m2`, and `variance = m2 / (count - 1)`.

use serde::{Deserialize, Serialize};

use crate::messages::{InvalidMessage, Validate};

/// Running statistics of a stream of samples (Welford's form of equations
/// 11.4 and 11.5), mergeable across robots (Chan et al.'s pairwise update).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Stats {
    /// Number of samples n.
    pub count: u64,
    /// Sample mean, equation 11.4. 0 when `count == 0`.
    pub mean: f64,
    /// Sum of squared deviations from the mean, `(n - 1) * sigma_n^2`.
    /// Kept instead of the variance because it merges without division.
    pub m2: f64,
}

impl Stats {
    /// No samples yet.
    pub const EMPTY: Stats = Stats { count: 0, mean: 0.0, m2: 0.0 };

    /// Statistics of a single sample.
    pub fn of(sample: f64) -> Stats {
        Stats { count: 1, mean: sample, m2: 0.0 }
    }

    /// Statistics of a slice of samples, one [`push`](Self::push) at a time.
    pub fn from_samples(samples: &[f64]) -> Stats {
        let mut s = Stats::EMPTY;
        samples.iter().for_each(|&x| s.push(x));
        s
    }

    /// Adds one sample.
    ///
    /// Equation 11.4: `mean_n = ((n - 1) mean_{n-1} + x_n) / n`, and equation
    /// 11.5: `sigma_n^2 = (n - 2)/(n - 1) sigma_{n-1}^2 + (x_n - mean_{n-1})^2 / n`.
    /// Multiplying 11.5 by `(n - 1)` gives Welford's update
    /// `m2_n = m2_{n-1} + (x_n - mean_{n-1}) (x_n - mean_n)`, which is the same
    /// quantity computed without cancellation or integer division.
    pub fn push(&mut self, sample: f64) {
        self.count += 1;
        let delta = sample - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (sample - self.mean);
    }

    /// Combines the statistics of two disjoint sets of samples into the
    /// statistics of their union, as if one robot had taken them all (up to
    /// floating-point rounding). Merging with [`Stats::EMPTY`] is the
    /// identity.
    pub fn merge(&self, other: &Stats) -> Stats {
        if other.count == 0 {
            return *self;
        }
        if self.count == 0 {
            return *other;
        }
        let n = self.count + other.count;
        let (na, nb, nf) = (self.count as f64, other.count as f64, n as f64);
        let delta = other.mean - self.mean;
        Stats { count: n, mean: self.mean + delta * (nb / nf), m2: self.m2 + other.m2 + delta * delta * (na * nb / nf) }
    }

    /// Unbiased sample variance `m2 / (n - 1)` (the sigma^2 of equation 11.5).
    /// Returns 0 for fewer than two samples: one sample says nothing about the
    /// spread, and callers that care (OCBA) test [`count`](Self::count).
    pub fn variance(&self) -> f64 {
        if self.count < 2 { 0.0 } else { self.m2 / (self.count - 1) as f64 }
    }

    /// Sample standard deviation, the square root of [`variance`](Self::variance).
    pub fn std_dev(&self) -> f64 {
        self.variance().sqrt()
    }
}

impl Validate for Stats {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if !self.mean.is_finite() {
            return Err(InvalidMessage::NotFinite { field: "stats.mean", value: self.mean });
        }
        if !self.m2.is_finite() {
            return Err(InvalidMessage::NotFinite { field: "stats.m2", value: self.m2 });
        }
        if self.m2 < 0.0 {
            return Err(InvalidMessage::OutOfRange { field: "stats.m2", value: self.m2 });
        }
        if self.count == 0 && (self.mean != 0.0 || self.m2 != 0.0) {
            return Err(InvalidMessage::OutOfRange { field: "stats.mean", value: self.mean });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn two_pass(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = if xs.len() < 2 { 0.0 } else { xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) };
        (mean, var)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn known_values() {
        let s = Stats::from_samples(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(s.count, 8);
        assert!(close(s.mean, 5.0));
        assert!(close(s.variance(), 32.0 / 7.0));
    }

    #[test]
    fn equation_11_5_literally() {
        // The thesis' recursion on the variance itself, next to Welford's.
        let xs: [f64; 5] = [0.3, 0.9, 0.1, 0.5, 0.7];
        let (mut mean, mut var) = (xs[0], 0.0f64);
        for (i, &x) in xs.iter().enumerate().skip(1) {
            let n = (i + 1) as f64;
            var = (n - 2.0) / (n - 1.0) * var + (x - mean).powi(2) / n;
            mean = ((n - 1.0) * mean + x) / n;
        }
        let s = Stats::from_samples(&xs);
        assert!(close(s.mean, mean));
        assert!(close(s.variance(), var));
    }

    #[test]
    fn empty_and_single() {
        assert_eq!(Stats::EMPTY.variance(), 0.0);
        assert_eq!(Stats::of(3.0).variance(), 0.0);
        assert_eq!(Stats::of(3.0).merge(&Stats::EMPTY), Stats::of(3.0));
        assert_eq!(Stats::EMPTY.merge(&Stats::of(3.0)), Stats::of(3.0));
    }

    proptest! {
        #[test]
        fn incremental_matches_two_pass(xs in prop::collection::vec(-1e3f64..1e3, 1..200)) {
            let s = Stats::from_samples(&xs);
            let (mean, var) = two_pass(&xs);
            prop_assert_eq!(s.count as usize, xs.len());
            prop_assert!(close(s.mean, mean), "{} vs {}", s.mean, mean);
            prop_assert!(close(s.variance(), var), "{} vs {}", s.variance(), var);
            prop_assert!(s.validate().is_ok());
        }

        #[test]
        fn merge_is_as_if_one_robot_took_all(
            xs in prop::collection::vec(-1e3f64..1e3, 0..100),
            ys in prop::collection::vec(-1e3f64..1e3, 0..100),
            zs in prop::collection::vec(-1e3f64..1e3, 0..100),
        ) {
            let all: Vec<f64> = xs.iter().chain(&ys).chain(&zs).copied().collect();
            let merged = Stats::from_samples(&xs)
                .merge(&Stats::from_samples(&ys))
                .merge(&Stats::from_samples(&zs));
            let whole = Stats::from_samples(&all);
            prop_assert_eq!(merged.count, whole.count);
            prop_assert!(close(merged.mean, whole.mean));
            prop_assert!(close(merged.variance(), whole.variance()));
            if !all.is_empty() {
                let (mean, var) = two_pass(&all);
                prop_assert!(close(merged.mean, mean));
                prop_assert!(close(merged.variance(), var));
            }
        }

        #[test]
        fn merge_commutes(xs in prop::collection::vec(-1e3f64..1e3, 0..50), ys in prop::collection::vec(-1e3f64..1e3, 0..50)) {
            let (a, b) = (Stats::from_samples(&xs), Stats::from_samples(&ys));
            let (ab, ba) = (a.merge(&b), b.merge(&a));
            prop_assert_eq!(ab.count, ba.count);
            prop_assert!(close(ab.mean, ba.mean));
            prop_assert!(close(ab.m2, ba.m2));
        }
    }
}
