//! PSO std on noise-free benchmark functions with table 5.1's settings
//! (D = 24, N_p = 100, 500 iterations, w_I = 0.6, X_init = 5.12, ring of 3).

use agent::noisy_functions::{Function, Noise, NoisyFunction};
use agent::optim::{Algorithm, Executor, OptimizerConfig, PsoConfig};

/// (value of the best after the first iteration, after the last), raw
/// function values.
fn run(function: Function, seed: u64) -> (f64, f64) {
    let f = NoisyFunction::raw(function, 24, Noise::None).unwrap();
    let config = OptimizerConfig::new(PsoConfig::table_5_1_benchmark(), Algorithm::Std);
    let mut first = None;
    let out = Executor::new(config, seed)
        .run(&mut f.clone(), |r| {
            first.get_or_insert(f.noise_free(&r.best.params));
        })
        .unwrap();
    assert_eq!(out.history.len(), 500);
    // Noise-free: the belief is the truth.
    let last = out.last();
    assert!((-last.best.stats.mean - f.noise_free(&last.best.params)).abs() < 1e-9);
    // The best personal best never gets worse without noise.
    assert!(out.history.windows(2).all(|w| w[1].best.stats.mean >= w[0].best.stats.mean));
    (first.unwrap(), f.noise_free(&last.best.params))
}

#[test]
fn sphere_improves_by_orders_of_magnitude() {
    for seed in 0..2 {
        let (first, last) = run(Function::Sphere, seed);
        assert!(last * 1000.0 < first, "seed {seed}: {first} -> {last}");
    }
}

/// Rastrigin's many local minima stop a ring PSO of 500 iterations around
/// f3 = 50-80 in 24 dimensions, from about 300 for the best initial particle
/// (450 for the average one): a factor of 4 to 6, not orders of magnitude.
#[test]
fn rastrigin_improves_several_fold() {
    for seed in 0..2 {
        let (first, last) = run(Function::Rastrigin, seed);
        assert!(last * 3.0 < first, "seed {seed}: {first} -> {last}");
        assert!(last < 100.0, "seed {seed}: {last}");
    }
}

#[test]
fn rosenbrock_and_griewank_improve() {
    let (first, last) = run(Function::Rosenbrock, 0);
    assert!(last * 100.0 < first, "{first} -> {last}");
    let (first, last) = run(Function::Griewank, 0);
    assert!(last * 100.0 < first, "{first} -> {last}");
}
