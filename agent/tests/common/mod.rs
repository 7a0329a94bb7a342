//! Helpers shared by the optimiser tests.
#![allow(dead_code)]

use agent::noisy_functions::{Function, Noise, NoisyFunction};
use agent::optim::{Algorithm, AlgorithmKind, Executor, OptimizerConfig, Outcome, PsoConfig, Stop};

/// A small optimiser of 5 dimensions for the state-machine tests: budgets
/// small enough to keep the tests fast, yet every algorithm still takes
/// several phases per iteration.
pub fn small_config(
    kind: AlgorithmKind,
    population: usize,
    neighbourhood: usize,
    iterations: Option<u32>,
) -> OptimizerConfig {
    let algorithm = match kind {
        AlgorithmKind::OcbaC => Algorithm::OcbaC { iteration_budget: 40, initial_samples: 2, delta: 3 },
        AlgorithmKind::OcbaD => Algorithm::OcbaD { iteration_budget: 6, initial_samples: 2, delta: 1 },
        AlgorithmKind::Rep => Algorithm::Rep { evaluations: 3 },
        k => k.thesis_default(),
    };
    let pso = PsoConfig {
        dimension: 5,
        population,
        neighbourhood_size: neighbourhood,
        iterations,
        initial_range: 5.12,
        ..PsoConfig::table_11_1()
    };
    OptimizerConfig::new(pso, algorithm)
}

/// One-sided Mann-Whitney U test that the values in `a` tend to be smaller
/// than those in `b`: returns (U, p) with U the number of pairs (x in a, y in
/// b) with x < y (ties count one half) and p the exact probability, under the
/// null hypothesis of one common continuous distribution, of a U at least as
/// large (the distribution of U counted by dynamic programming over the
/// interleavings of the two samples). Exact without ties; with ties, a close
/// approximation.
pub fn mann_whitney_less(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (m, n) = (a.len(), b.len());
    let u: f64 = a
        .iter()
        .map(|x| {
            b.iter()
                .map(|y| {
                    if x < y {
                        1.0
                    } else if x == y {
                        0.5
                    } else {
                        0.0
                    }
                })
                .sum::<f64>()
        })
        .sum();
    // ways[i][j][u]: interleavings of i values of a and j of b with
    // statistic u; the number of ways to reach each U, divided by C(m+n, m).
    let max_u = m * n;
    let mut ways = vec![vec![vec![0f64; max_u + 1]; n + 1]; m + 1];
    ways[0][0][0] = 1.0;
    for i in 0..=m {
        for j in 0..=n {
            for k in 0..=max_u {
                let w = ways[i][j][k];
                if w == 0.0 {
                    continue;
                }
                // Next value (in increasing order) from b: it beats the i
                // values of a already placed.
                if j < n {
                    ways[i][j + 1][k + i] += w;
                }
                if i < m {
                    ways[i + 1][j][k] += w;
                }
            }
        }
    }
    let total: f64 = ways[m][n].iter().sum();
    let at_least: f64 = ways[m][n].iter().enumerate().filter(|(k, _)| *k as f64 >= u - 1e-9).map(|(_, w)| w).sum();
    (u, at_least / total)
}

/// The median of some values.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { (v[n / 2 - 1] + v[n / 2]) / 2.0 }
}

/// The normalised sphere of section 10.2 with Gaussian noise.
pub fn noisy_sphere(dim: usize, sigma: f64) -> NoisyFunction {
    NoisyFunction::new(Function::Sphere, dim, 5.12, Noise::Gaussian { sigma }).unwrap()
}

/// Runs one algorithm with table 10.2's parameters at an evaluation budget.
pub fn run_at_budget(kind: AlgorithmKind, pso: PsoConfig, f: &NoisyFunction, seed: u64, budget: u64) -> Outcome {
    let config = OptimizerConfig::new(pso, kind.thesis_default());
    Executor::new(config, seed).stop(Stop::Evaluations(budget)).run(&mut f.clone(), |_| {}).unwrap()
}

#[test]
fn mann_whitney_by_hand() {
    // a entirely below b (3 x 3): U = 9, p = 1 / C(6, 3) = 0.05.
    let (u, p) = mann_whitney_less(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]);
    assert_eq!(u, 9.0);
    assert!((p - 0.05).abs() < 1e-12);
    // Perfectly interleaved: U = 3 of 4 pairs... a = {1, 3}, b = {2, 4}:
    // pairs (1,2) (1,4) (3,4) -> U = 3; P(U >= 3) = 2 / 6.
    let (u, p) = mann_whitney_less(&[1.0, 3.0], &[2.0, 4.0]);
    assert_eq!(u, 3.0);
    assert!((p - 2.0 / 6.0).abs() < 1e-12);
    // a entirely above b: p = 1.
    assert_eq!(mann_whitney_less(&[5.0, 6.0], &[1.0, 2.0]).1, 1.0);
}
