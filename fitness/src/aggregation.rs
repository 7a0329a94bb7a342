//! The generalised aggregation function of equation 9.6 (Scott and
//! Antonsson's quasi-linear weighted means, section 3.5.1), which combines
//! the three factors of a flocking metric into one fitness, and its `s = 0`
//! limit, equation 9.7.

use serde::{Deserialize, Serialize};

use crate::MetricError;

/// Weights and degree of compensation of equation 9.6.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Aggregation {
    /// `[w1, w2, w3]`, the importance of each factor, in the order the
    /// metric lists its factors. Non-negative, not all zero; only their
    /// ratios matter.
    pub weights: [f64; 3],
    /// The degree of compensation `s`: how much a high factor can make up
    /// for a low one (higher compensates more). The thesis uses `s = 0`
    /// throughout (section 9.1.1), the weighted geometric mean of
    /// equation 9.7.
    pub s: f64,
}

impl Aggregation {
    /// First iteration (section 9.2): movement 0.25, compactness 0.5,
    /// avoidance 0.25, `s = 0`.
    pub const FLOCKING_1: Aggregation = Aggregation { weights: [0.25, 0.5, 0.25], s: 0.0 };

    /// Second iteration (section 9.3.3): movement 0.4, alignment 0.5,
    /// compactness 0.1, `s = 0`.
    pub const FLOCKING_2: Aggregation = Aggregation { weights: [0.4, 0.5, 0.1], s: 0.0 };

    /// Checks that the weights are finite, non-negative and not all zero,
    /// and that `s` is finite. `name` says which configuration field this is.
    pub fn validate(&self, name: &'static str) -> Result<(), MetricError> {
        for (index, &w) in self.weights.iter().enumerate() {
            if !w.is_finite() || w < 0.0 {
                return Err(MetricError::BadWeight { field: name, index, value: w });
            }
        }
        if self.weights.iter().sum::<f64>() <= 0.0 {
            return Err(MetricError::ZeroWeights { field: name });
        }
        if !self.s.is_finite() {
            return Err(MetricError::BadCompensation { field: name, value: self.s });
        }
        Ok(())
    }

    /// Equation 9.6, `F = ((sum w_i f_i^s) / (sum w_i))^(1/s)`, or for `s = 0`
    /// equation 9.7, `F = (prod f_i^w_i)^(1 / sum w_i)`.
    ///
    /// Factors are clamped to [0, 1] first, so `F` is in [0, 1] too (a
    /// weighted power mean lies between its smallest and largest argument).
    /// A factor with weight 0 is ignored. For `s <= 0` a zero factor with a
    /// positive weight gives `F = 0`, the limit of the formula.
    pub fn aggregate(&self, factors: [f64; 3]) -> f64 {
        let total: f64 = self.weights.iter().sum();
        if total <= 0.0 {
            return 0.0;
        }
        let terms = || {
            self.weights
                .iter()
                .zip(factors)
                .filter(|(w, _)| **w > 0.0)
                .map(|(&w, f)| (w / total, if f.is_nan() { 0.0 } else { f.clamp(0.0, 1.0) }))
        };
        if self.s <= 0.0 && terms().any(|(_, f)| f == 0.0) {
            return 0.0;
        }
        let value = if self.s == 0.0 {
            terms().map(|(w, f)| f.powf(w)).product::<f64>()
        } else {
            terms().map(|(w, f)| w * f.powf(self.s)).sum::<f64>().powf(1.0 / self.s)
        };
        value.clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn s_zero_is_the_weighted_geometric_mean() {
        let a = Aggregation { weights: [0.25, 0.5, 0.25], s: 0.0 };
        // 0.5^0.25 * 0.25^0.5 * 1^0.25 = 2^-0.25 * 2^-1 = 2^-1.25
        assert!(close(a.aggregate([0.5, 0.25, 1.0]), 2f64.powf(-1.25)));
        assert_eq!(a.aggregate([1.0, 1.0, 1.0]), 1.0);
        assert_eq!(a.aggregate([0.0, 1.0, 1.0]), 0.0);
        // Only the ratio of the weights matters (equation 9.7's exponent).
        let b = Aggregation { weights: [1.0, 2.0, 1.0], s: 0.0 };
        assert!(close(b.aggregate([0.5, 0.25, 1.0]), a.aggregate([0.5, 0.25, 1.0])));
    }

    #[test]
    fn s_one_is_the_weighted_arithmetic_mean() {
        let a = Aggregation { weights: [1.0, 1.0, 2.0], s: 1.0 };
        assert!(close(a.aggregate([0.2, 0.6, 0.5]), (0.2 + 0.6 + 1.0) / 4.0));
        // Full compensation: a zero factor does not zero the result.
        assert!(close(a.aggregate([0.0, 1.0, 1.0]), 0.75));
    }

    #[test]
    fn s_approaching_zero_tends_to_equation_9_7() {
        let f = [0.3, 0.8, 0.55];
        let zero = Aggregation { weights: [0.4, 0.5, 0.1], s: 0.0 }.aggregate(f);
        let small = Aggregation { weights: [0.4, 0.5, 0.1], s: 1e-7 }.aggregate(f);
        assert!((zero - small).abs() < 1e-6, "{zero} {small}");
    }

    #[test]
    fn negative_s_and_zero_weights() {
        let a = Aggregation { weights: [1.0, 1.0, 0.0], s: -1.0 };
        // Harmonic mean of 0.5 and 0.25 = 1/3; the third factor is ignored.
        assert!(close(a.aggregate([0.5, 0.25, 0.0]), 1.0 / 3.0));
        assert_eq!(a.aggregate([0.0, 0.25, 0.9]), 0.0);
    }

    #[test]
    fn validation_names_the_field() {
        assert!(Aggregation::FLOCKING_1.validate("x").is_ok());
        assert!(Aggregation::FLOCKING_2.validate("x").is_ok());
        let e = Aggregation { weights: [0.1, -0.2, 0.0], s: 0.0 }.validate("flocking_2").unwrap_err();
        assert_eq!(e.to_string(), "aggregation weight 1 of 'flocking_2' must be finite and non-negative, got -0.2");
        let e = Aggregation { weights: [0.0; 3], s: 0.0 }.validate("flocking_1").unwrap_err();
        assert_eq!(e.to_string(), "aggregation weights of 'flocking_1' are all zero");
        assert!(Aggregation { weights: [1.0; 3], s: f64::NAN }.validate("x").is_err());
    }
}
