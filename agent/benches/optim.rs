//! Speed of the optimisers and benchmark functions: evaluations per second
//! of whole runs (what `swarm bench-fn` does), and the OCBA allocation that
//! ocbaC performs 48 times per iteration.

use std::hint::black_box;

use agent::noisy_functions::{Function, Noise, NoisyFunction};
use agent::optim::ocba::allocate;
use agent::optim::{AlgorithmKind, Executor, OptimizerConfig, PsoConfig, Stop};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use protocol::{Stats, Stream, rng_for};
use rand::Rng;

fn runs(c: &mut Criterion) {
    let f = NoisyFunction::new(Function::Sphere, 24, 5.12, Noise::Gaussian { sigma: 0.1 }).unwrap();
    let budget = 12_000u64;
    let mut group = c.benchmark_group("run_12000_evaluations_noisy_sphere_d24");
    group.sample_size(10);
    group.throughput(Throughput::Elements(budget));
    for kind in AlgorithmKind::ALL {
        let config = OptimizerConfig::new(PsoConfig::table_10_2(), kind.thesis_default());
        group.bench_function(kind.name(), |b| {
            b.iter(|| {
                let out = Executor::new(config.clone(), 1)
                    .stop(Stop::Evaluations(budget))
                    .run(&mut f.clone(), |_| {})
                    .unwrap();
                black_box(out.evaluations)
            })
        });
    }
    group.finish();
}

fn pieces(c: &mut Criterion) {
    let mut rng = rng_for(1, Stream::Evaluation, 0, 0);
    let candidates: Vec<(u32, Stats)> = (0..48)
        .map(|k| {
            let samples: Vec<f64> = (0..rng.random_range(2..20)).map(|_| rng.random::<f64>()).collect();
            (k, Stats::from_samples(&samples))
        })
        .collect();
    c.bench_function("ocba_allocate_4_over_48", |b| b.iter(|| black_box(allocate(black_box(&candidates), 4))));
    let f = NoisyFunction::new(Function::Rosenbrock, 24, 5.12, Noise::Gaussian { sigma: 0.1 }).unwrap();
    let x: Vec<f64> = (0..24).map(|i| i as f64 * 0.1).collect();
    c.bench_function("noisy_rosenbrock_d24_sample", |b| {
        let mut i = 0;
        b.iter(|| {
            i += 1;
            black_box(f.sample(black_box(&x), &mut rng_for(1, Stream::FunctionNoise, 0, i)))
        })
    });
}

criterion_group!(benches, runs, pieces);
criterion_main!(benches);
