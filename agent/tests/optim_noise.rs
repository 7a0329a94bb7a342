//! Chapter 11's claim on the noisy benchmark of section 10.2: at an equal
//! evaluation budget, PSO ocbaC and ocbaD find better solutions than PSO std,
//! and believe in them far more accurately than PSO pbest does.
//!
//! Normalised sphere (D = 24, X_init = 5.12), Gaussian noise sigma = 0.1,
//! table 10.2's PSO parameters, the 12,000 evaluations of tables 11.2 and
//! 11.3 (500 iterations of std, 250 of pbest, 50 of ocbaC and ocbaD), 10
//! seeds. All values are noise-free and in the minimisation sense.

mod common;

use agent::optim::{AlgorithmKind, PsoConfig};
use common::{mann_whitney_less, median, noisy_sphere, run_at_budget};

const SEEDS: u64 = 10;
const BUDGET: u64 = 12_000;

/// Per seed: (noise-free value of the final best, |estimate - noise-free value|).
fn finals(kind: AlgorithmKind) -> (Vec<f64>, Vec<f64>) {
    let f = noisy_sphere(24, 0.1);
    (0..SEEDS)
        .map(|seed| {
            let out = run_at_budget(kind, PsoConfig::table_10_2(), &f, seed, BUDGET);
            assert!(out.evaluations <= BUDGET && out.evaluations > BUDGET - 50, "{kind}: {}", out.evaluations);
            let best = &out.last().best;
            let truth = f.noise_free(&best.params);
            // The estimate is a mean fitness, i.e. minus a normalised value.
            (truth, (-best.stats.mean - truth).abs())
        })
        .unzip()
}

#[test]
fn ocba_beats_std_and_estimates_better_than_pbest() {
    let (std_values, _) = finals(AlgorithmKind::Std);
    let (_, pbest_errors) = finals(AlgorithmKind::Pbest);
    for kind in [AlgorithmKind::OcbaC, AlgorithmKind::OcbaD] {
        let (values, errors) = finals(kind);
        let (u, p) = mann_whitney_less(&values, &std_values);
        assert!(
            p < 0.01,
            "{kind} does not reach lower noise-free values than std: U = {u}, p = {p}, medians {} vs {}",
            median(&values),
            median(&std_values)
        );
        let (u, p) = mann_whitney_less(&errors, &pbest_errors);
        assert!(p < 0.01, "{kind}'s estimate is not closer to the truth than pbest's: U = {u}, p = {p}");
        assert!(
            median(&errors) * 3.0 < median(&pbest_errors),
            "{kind}: median estimation error {} is not much below pbest's {}",
            median(&errors),
            median(&pbest_errors)
        );
    }
}
