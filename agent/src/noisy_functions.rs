//! Numerical benchmark functions (section 3.4) with the noise models of
//! chapter 10, used to test the optimisers before robots are involved.
//!
//! * [`Function`]: f1 sphere (equation 3.1), f2 Rosenbrock (3.2), f3
//!   Rastrigin (3.3) and f4 Griewank (3.4). All are minimisation problems with
//!   minimum 0.
//! * [`Noise`]: none, additive Gaussian (equation 10.1) or Bernoulli
//!   outliers (equation 10.2).
//! * [`NoisyFunction`]: a function normalised to [0, 1] by its maximum on
//!   the initial range `[-X_init, X_init]^D` (section 10.2), plus noise and
//!   clipping to [0, 1]. Its noise-free value is always available for scoring.
//!
//! **Sign convention.** The optimisers maximise (robot fitness is
//! maximised), so the objective a [`NoisyFunction`] hands to them
//! ([`NoisyFunction::fitness`], and its [`Objective`] implementation) is the
//! *negated* noisy value: fitness = -value, in [-1, 0] when normalised.
//! Every value reported to people ([`NoisyFunction::noise_free`],
//! [`NoisyFunction::sample`]) is in the minimisation sense of the thesis:
//! lower is better, 0 is the optimum.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use protocol::SimRng;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::optim::Objective;

/// Equation 3.1, the sphere f1: `sum x_i^2`. Smooth and unimodal.
pub fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

/// Rosenbrock's function f2 in its standard form,
/// `sum_{i=1}^{D-1} (1 - x_i)^2 + 100 (x_{i+1} - x_i^2)^2`, minimum 0 at
/// `x = (1, ..., 1)`.
///
/// The thesis' equation 3.2 writes the first term `(1 - x_i^2)`, a typo: with
/// it the function is unbounded below. We use the standard `(1 - x_i)^2` of De
/// Jong's suite, which the thesis cites.
pub fn rosenbrock(x: &[f64]) -> f64 {
    x.windows(2).map(|w| (1.0 - w[0]).powi(2) + 100.0 * (w[1] - w[0] * w[0]).powi(2)).sum()
}

/// Equation 3.3, Rastrigin's function f3: `10 D + sum (x_i^2 - 10 cos(2 pi x_i))`.
/// Many regularly spaced local minima.
pub fn rastrigin(x: &[f64]) -> f64 {
    10.0 * x.len() as f64 + x.iter().map(|v| v * v - 10.0 * (2.0 * PI * v).cos()).sum::<f64>()
}

/// Equation 3.4, Griewank's function f4:
/// `1 + sum x_i^2 / 4000 - prod cos(x_i / sqrt(i))`, i from 1.
pub fn griewank(x: &[f64]) -> f64 {
    let sum: f64 = x.iter().map(|v| v * v).sum::<f64>() / 4000.0;
    let prod: f64 = x.iter().enumerate().map(|(i, v)| (v / ((i + 1) as f64).sqrt()).cos()).product();
    1.0 + sum - prod
}

/// One of the four benchmark functions of section 3.4.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[serde(rename_all = "kebab-case")]
pub enum Function {
    /// f1, equation 3.1.
    Sphere,
    /// f2, equation 3.2 (standard form, see [`rosenbrock`]).
    Rosenbrock,
    /// f3, equation 3.3.
    Rastrigin,
    /// f4, equation 3.4.
    Griewank,
}

impl Function {
    /// Every function, in the thesis' order f1..f4.
    pub const ALL: [Function; 4] = [Function::Sphere, Function::Rosenbrock, Function::Rastrigin, Function::Griewank];

    /// The name used on command lines and in configuration files.
    pub fn name(self) -> &'static str {
        match self {
            Function::Sphere => "sphere",
            Function::Rosenbrock => "rosenbrock",
            Function::Rastrigin => "rastrigin",
            Function::Griewank => "griewank",
        }
    }

    /// The function's value at `x` (minimisation sense, minimum 0).
    pub fn value(self, x: &[f64]) -> f64 {
        match self {
            Function::Sphere => sphere(x),
            Function::Rosenbrock => rosenbrock(x),
            Function::Rastrigin => rastrigin(x),
            Function::Griewank => griewank(x),
        }
    }

    /// Smallest dimension for which the function is not constant.
    pub fn min_dimension(self) -> usize {
        match self {
            Function::Rosenbrock => 2,
            _ => 1,
        }
    }

    /// The maximum of the function on the box `[-half_width, half_width]^dim`,
    /// the `max f_i` of section 10.2 that normalises values to [0, 1].
    ///
    /// Sphere: `D X^2` at any corner. Rosenbrock: every term is largest at
    /// `x = (-X, ..., -X)` at once (`(1 + X)^2` and `100 (X + X^2)^2`), so
    /// `(D - 1) ((1 + X)^2 + 100 (X + X^2)^2)`. Rastrigin and Griewank: the
    /// thesis gives no value (it normalises only f1 and f2); we take the
    /// largest value found by coordinate ascent on a fine grid from several
    /// deterministic starts (exact for the separable Rastrigin; for Griewank
    /// the maximiser puts one coordinate where its cosine is -1 and the
    /// others at 0, about 2.005 for X = 5.12).
    pub fn max_on_box(self, dim: usize, half_width: f64) -> f64 {
        let d = dim as f64;
        let x = half_width;
        match self {
            Function::Sphere => d * x * x,
            Function::Rosenbrock => (d - 1.0).max(0.0) * ((1.0 + x).powi(2) + 100.0 * (x + x * x).powi(2)),
            Function::Rastrigin | Function::Griewank => coordinate_ascent_max(self, dim, half_width),
        }
    }
}

impl fmt::Display for Function {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a benchmark description was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoisyFunctionError {
    #[error("unknown function '{0}' (expected sphere, rosenbrock, rastrigin or griewank)")]
    UnknownFunction(String),
    #[error("invalid noise '{text}': {reason}")]
    InvalidNoise { text: String, reason: String },
    #[error("dimension {dim} is too small for {function} (at least {min})")]
    Dimension { function: Function, dim: usize, min: usize },
    #[error("initial range {0} must be positive and finite")]
    InitialRange(f64),
}

impl FromStr for Function {
    type Err = NoisyFunctionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Function::ALL
            .into_iter()
            .find(|f| f.name() == s.trim().to_ascii_lowercase())
            .ok_or_else(|| NoisyFunctionError::UnknownFunction(s.to_string()))
    }
}

/// Largest value of `function` on the box. Rastrigin is separable: `D`
/// times the largest `10 + x^2 - 10 cos(2 pi x)` on a fine grid, refined by
/// golden-section search. Griewank is not: coordinate ascent (each coordinate
/// in turn set to the best of a grid, others fixed, until a sweep no longer
/// improves) from the origin, both corners, and each coordinate alone at its
/// best value.
fn coordinate_ascent_max(function: Function, dim: usize, half_width: f64) -> f64 {
    const GRID: usize = 2001;
    let grid: Vec<f64> = (0..GRID).map(|k| -half_width + 2.0 * half_width * k as f64 / (GRID - 1) as f64).collect();
    let step = 2.0 * half_width / (GRID - 1) as f64;
    if function == Function::Rastrigin {
        let g = |v: f64| 10.0 + v * v - 10.0 * (2.0 * PI * v).cos();
        let best = grid.iter().copied().max_by(|a, b| g(*a).total_cmp(&g(*b))).unwrap_or(0.0);
        let v = golden_max(g, (best - step).max(-half_width), (best + step).min(half_width));
        return dim as f64 * g(v).max(g(best));
    }
    let ascend = |mut x: Vec<f64>| -> f64 {
        let mut best = function.value(&x);
        loop {
            let before = best;
            for i in 0..dim {
                for &g in &grid {
                    let old = x[i];
                    x[i] = g;
                    let v = function.value(&x);
                    if v > best {
                        best = v;
                    } else {
                        x[i] = old;
                    }
                }
            }
            if best <= before {
                return best;
            }
        }
    };
    let mut starts = vec![vec![0.0; dim], vec![half_width; dim], vec![-half_width; dim]];
    for i in 0..dim {
        let mut x = vec![0.0; dim];
        let mut best = (f64::MIN, 0.0);
        for &g in &grid {
            x[i] = g;
            let v = function.value(&x);
            if v > best.0 {
                best = (v, g);
            }
        }
        x[i] = best.1;
        starts.push(x);
    }
    starts.into_iter().map(ascend).fold(f64::MIN, f64::max)
}

/// Golden-section search for the maximum of a unimodal `f` on `[a, b]`.
fn golden_max(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..100 {
        let (c, d) = (b - r * (b - a), a + r * (b - a));
        if f(c) > f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    (a + b) / 2.0
}

/// The noise added to a normalised function value (chapter 10).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Noise {
    /// The normalised function itself, not clipped.
    None,
    /// Equation 10.1: add `N(0, sigma)`, then clip to [0, 1].
    Gaussian { sigma: f64 },
    /// Equation 10.2: add `A` with probability `p` (`A * B(p)`), then clip to
    /// [0, 1]. Its variance is `A^2 p (1 - p)` (equation 10.3).
    Bernoulli { p: f64, amplitude: f64 },
}

impl Noise {
    /// Standard deviation of the noise before clipping (equation 10.3 for
    /// Bernoulli noise).
    pub fn std_dev(&self) -> f64 {
        match *self {
            Noise::None => 0.0,
            Noise::Gaussian { sigma } => sigma,
            Noise::Bernoulli { p, amplitude } => (amplitude * amplitude * p * (1.0 - p)).sqrt(),
        }
    }
}

impl fmt::Display for Noise {
    /// The command-line form, which [`FromStr`] reads back.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Noise::None => f.write_str("none"),
            Noise::Gaussian { sigma } => write!(f, "gauss:{sigma}"),
            Noise::Bernoulli { p, amplitude } => write!(f, "bernoulli:{p}:{amplitude}"),
        }
    }
}

impl FromStr for Noise {
    type Err = NoisyFunctionError;

    /// Reads `none`, `gauss:SIGMA` (sigma >= 0) or `bernoulli:P:A` (p in
    /// [0, 1], any finite amplitude).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |reason: &str| NoisyFunctionError::InvalidNoise { text: s.to_string(), reason: reason.to_string() };
        let number = |field: &str, text: &str| -> Result<f64, NoisyFunctionError> {
            match text.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(bad(&format!("{field} must be a number"))),
            }
        };
        let parts: Vec<&str> = s.trim().split(':').collect();
        match parts.as_slice() {
            ["none"] => Ok(Noise::None),
            ["gauss" | "gaussian", sigma] => {
                let sigma = number("sigma", sigma)?;
                if sigma < 0.0 {
                    return Err(bad("sigma must not be negative"));
                }
                Ok(Noise::Gaussian { sigma })
            }
            ["bernoulli", p, amplitude] => {
                let p = number("p", p)?;
                if !(0.0..=1.0).contains(&p) {
                    return Err(bad("p must be a probability in [0, 1]"));
                }
                Ok(Noise::Bernoulli { p, amplitude: number("amplitude", amplitude)? })
            }
            ["gauss" | "gaussian", ..] => Err(bad("expected gauss:SIGMA")),
            ["bernoulli", ..] => Err(bad("expected bernoulli:P:A")),
            _ => Err(bad("expected none, gauss:SIGMA or bernoulli:P:A")),
        }
    }
}

/// A benchmark function as the optimisers see it in chapter 10: normalised
/// by its maximum on the initial range, with noise and clipping.
#[derive(Clone, Debug, PartialEq)]
pub struct NoisyFunction {
    pub function: Function,
    pub dim: usize,
    /// X_init: the normalisation box is `[-X_init, X_init]^D` (section 10.2).
    pub initial_range: f64,
    pub noise: Noise,
    /// Divide by `max f` (section 10.2). Without it (table 5.1's noise-free
    /// runs) values are the raw function's and are not clipped.
    pub normalize: bool,
    /// `max f` on the box, computed once.
    max: f64,
}

impl NoisyFunction {
    /// A normalised noisy function (section 10.2).
    pub fn new(function: Function, dim: usize, initial_range: f64, noise: Noise) -> Result<Self, NoisyFunctionError> {
        if dim < function.min_dimension() {
            return Err(NoisyFunctionError::Dimension { function, dim, min: function.min_dimension() });
        }
        if !(initial_range.is_finite() && initial_range > 0.0) {
            return Err(NoisyFunctionError::InitialRange(initial_range));
        }
        let max = function.max_on_box(dim, initial_range);
        Ok(Self { function, dim, initial_range, noise, normalize: true, max })
    }

    /// The raw function with the given noise, not normalised (values are
    /// clipped below at 0 only when noise is added).
    pub fn raw(function: Function, dim: usize, noise: Noise) -> Result<Self, NoisyFunctionError> {
        if dim < function.min_dimension() {
            return Err(NoisyFunctionError::Dimension { function, dim, min: function.min_dimension() });
        }
        Ok(Self { function, dim, initial_range: 1.0, noise, normalize: false, max: 1.0 })
    }

    /// `max f` used to normalise (1 for raw functions).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The noise-free value at `x`, normalised when [`normalize`](Self::normalize)
    /// is set, never clipped: what results are scored with (minimisation
    /// sense, 0 is the optimum).
    pub fn noise_free(&self, x: &[f64]) -> f64 {
        self.function.value(x) / self.max
    }

    /// One noisy evaluation (minimisation sense): equation 10.1 or 10.2, then
    /// clipped to [0, 1] (section 10.2) when normalised, or at 0 from below
    /// when raw. With [`Noise::None`] the noise-free value, unclipped.
    pub fn sample(&self, x: &[f64], rng: &mut SimRng) -> f64 {
        let clean = self.noise_free(x);
        let noisy = match self.noise {
            Noise::None => return clean,
            Noise::Gaussian { sigma } if sigma > 0.0 => {
                clean + Normal::new(0.0, sigma).expect("sigma is finite and non-negative").sample(rng)
            }
            Noise::Gaussian { .. } => clean,
            Noise::Bernoulli { p, amplitude } => {
                if rng.random::<f64>() < p {
                    clean + amplitude
                } else {
                    clean
                }
            }
        };
        if self.normalize { noisy.clamp(0.0, 1.0) } else { noisy.max(0.0) }
    }

    /// The maximisation objective the optimisers get: `-sample(x)`.
    pub fn fitness(&self, x: &[f64], rng: &mut SimRng) -> f64 {
        -self.sample(x, rng)
    }
}

impl Objective for NoisyFunction {
    fn evaluate(&mut self, params: &[f64], rng: &mut SimRng) -> f64 {
        self.fitness(params, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use protocol::{Stream, rng_for};
    use rand::Rng;

    #[test]
    fn minima_are_zero() {
        let d = 24;
        assert_eq!(sphere(&vec![0.0; d]), 0.0);
        assert_eq!(rosenbrock(&vec![1.0; d]), 0.0);
        assert!(rastrigin(&vec![0.0; d]).abs() < 1e-12);
        assert!(griewank(&vec![0.0; d]).abs() < 1e-12);
    }

    #[test]
    fn known_values() {
        // Hand-computed: sphere (1,2) = 5; Rosenbrock (0,0) = 1, (-1,1) = 4;
        // Rastrigin at integers = sum x^2; Griewank (pi, 0) = 1 + pi^2/4000 + 1.
        assert_eq!(sphere(&[1.0, 2.0]), 5.0);
        assert_eq!(rosenbrock(&[0.0, 0.0]), 1.0);
        assert_eq!(rosenbrock(&[-1.0, 1.0]), 4.0);
        assert!((rastrigin(&[1.0, -2.0]) - 5.0).abs() < 1e-9);
        assert!((griewank(&[PI, 0.0]) - (2.0 + PI * PI / 4000.0)).abs() < 1e-12);
    }

    #[test]
    fn maxima_of_f1_and_f2() {
        let x = 5.12;
        assert!((Function::Sphere.max_on_box(24, x) - 24.0 * x * x).abs() < 1e-9);
        let corner = vec![-x; 24];
        assert!((Function::Rosenbrock.max_on_box(24, x) - rosenbrock(&corner)).abs() < 1e-6);
        // Griewank: x_2 = pi sqrt(2) with the rest at 0 beats x_1 = pi.
        let g = Function::Griewank.max_on_box(24, x);
        assert!(g >= 2.0 + 2.0 * PI * PI / 4000.0 - 1e-6, "{g}");
        assert!(g < 2.01, "{g}");
    }

    #[test]
    fn maxima_bound_the_box() {
        let mut rng = rng_for(9, Stream::Evaluation, 0, 0);
        for function in Function::ALL {
            let max = function.max_on_box(24, 5.12);
            for _ in 0..2000 {
                let xs: Vec<f64> = (0..24).map(|_| rng.random_range(-5.12..=5.12)).collect();
                assert!(function.value(&xs) <= max * (1.0 + 1e-9), "{function} at {xs:?} exceeds {max}");
            }
            // Corners and the origin, where f1, f2 and f4 peak or nearly do.
            for corner in [vec![5.12; 24], vec![-5.12; 24], vec![0.0; 24]] {
                assert!(function.value(&corner) <= max * (1.0 + 1e-9));
            }
        }
    }

    proptest! {
        #[test]
        fn noisy_values_are_clipped(xs in prop::collection::vec(-20.0f64..=20.0, 8), seed in any::<u64>()) {
            for noise in [Noise::Gaussian { sigma: 0.3 }, Noise::Bernoulli { p: 0.5, amplitude: -1.0 }] {
                let f = NoisyFunction::new(Function::Sphere, 8, 5.12, noise).unwrap();
                let v = f.sample(&xs, &mut rng_for(seed, Stream::FunctionNoise, 0, 0));
                prop_assert!((0.0..=1.0).contains(&v));
            }
        }
    }

    #[test]
    fn gaussian_noise_has_its_sigma() {
        let f = NoisyFunction::new(Function::Sphere, 4, 5.12, Noise::Gaussian { sigma: 0.05 }).unwrap();
        let x = [2.0, -2.0, 2.0, -2.0]; // normalised value 16 / 104.8576 ~ 0.153, far from the clip bounds
        let samples: Vec<f64> = (0..4000).map(|i| f.sample(&x, &mut rng_for(1, Stream::FunctionNoise, 0, i))).collect();
        let stats = protocol::Stats::from_samples(&samples);
        assert!((stats.mean - f.noise_free(&x)).abs() < 0.005);
        assert!((stats.std_dev() - 0.05).abs() < 0.005);
    }

    #[test]
    fn bernoulli_noise_hits_with_probability_p() {
        let f = NoisyFunction::new(Function::Sphere, 4, 5.12, Noise::Bernoulli { p: 0.1, amplitude: 0.5 }).unwrap();
        let x = [1.0; 4];
        let clean = f.noise_free(&x);
        let hits = (0..10_000)
            .filter(|&i| (f.sample(&x, &mut rng_for(2, Stream::FunctionNoise, 0, i)) - clean - 0.5).abs() < 1e-12)
            .count();
        assert!((800..1200).contains(&hits), "{hits}");
        let n = Noise::Bernoulli { p: 0.01, amplitude: 1.0 };
        assert!((n.std_dev() - (0.0099f64).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn fitness_is_negated_sample() {
        let f = NoisyFunction::new(Function::Rosenbrock, 3, 5.12, Noise::Gaussian { sigma: 0.1 }).unwrap();
        let x = [0.5, 0.1, -0.3];
        let a = f.fitness(&x, &mut rng_for(3, Stream::FunctionNoise, 1, 1));
        let b = f.sample(&x, &mut rng_for(3, Stream::FunctionNoise, 1, 1));
        assert_eq!(a, -b);
    }

    #[test]
    fn parsing() {
        assert_eq!("none".parse::<Noise>().unwrap(), Noise::None);
        assert_eq!("gauss:0.1".parse::<Noise>().unwrap(), Noise::Gaussian { sigma: 0.1 });
        assert_eq!("bernoulli:0.01:-1".parse::<Noise>().unwrap(), Noise::Bernoulli { p: 0.01, amplitude: -1.0 });
        for n in [Noise::None, Noise::Gaussian { sigma: 0.05 }, Noise::Bernoulli { p: 0.01, amplitude: 0.5 }] {
            assert_eq!(n.to_string().parse::<Noise>().unwrap(), n);
        }
        assert_eq!(
            "gauss:x".parse::<Noise>().unwrap_err().to_string(),
            "invalid noise 'gauss:x': sigma must be a number"
        );
        assert_eq!(
            "gauss:-1".parse::<Noise>().unwrap_err().to_string(),
            "invalid noise 'gauss:-1': sigma must not be negative"
        );
        assert!("bernoulli:2:1".parse::<Noise>().unwrap_err().to_string().contains("p must be a probability"));
        assert!("bernoulli:0.1".parse::<Noise>().unwrap_err().to_string().contains("expected bernoulli:P:A"));
        assert!("pink".parse::<Noise>().unwrap_err().to_string().contains("expected none, gauss:SIGMA"));
        assert_eq!("Sphere".parse::<Function>().unwrap(), Function::Sphere);
        assert_eq!(
            "foo".parse::<Function>().unwrap_err().to_string(),
            "unknown function 'foo' (expected sphere, rosenbrock, rastrigin or griewank)"
        );
        assert!(NoisyFunction::new(Function::Rosenbrock, 1, 5.12, Noise::None).is_err());
        assert!(NoisyFunction::new(Function::Sphere, 2, 0.0, Noise::None).is_err());
    }
}
