//! Cost of one control step of each metric: a 45 s evaluation is ~1400
//! steps per robot, and a learning run has thousands of evaluations, so the
//! metrics must stay far below the simulator's own cost per step.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fitness::{MetricConfig, MetricKind};
use protocol::{Pose, RabObservation, SensorReading};

fn reading(k: u32) -> SensorReading {
    let t = k as f64 * 0.01;
    SensorReading {
        robot: 0,
        round: 0,
        step: k,
        ir: [0.1, 0.0, 0.3, 0.7, 0.2, 0.0, 0.0, 0.05, 0.0],
        wheel_travel: [0.008, 0.0079],
        odometry: Pose { x: t, y: 0.1 * t, theta: 0.01 * t },
        rab: (1..4)
            .map(|j| RabObservation {
                robot: j,
                range: 0.3 + 0.1 * j as f64,
                bearing: j as f64 - 2.0,
                relative_heading: Some(0.1 * j as f64),
            })
            .collect(),
    }
}

fn bench_metrics(c: &mut Criterion) {
    let cfg = MetricConfig::default();
    let readings: Vec<SensorReading> = (0..1000).map(reading).collect();
    for kind in [MetricKind::ObstacleAvoidance, MetricKind::FlockingLocal1, MetricKind::FlockingLocal2] {
        c.bench_function(&format!("{kind} observe 1000 steps"), |b| {
            b.iter(|| {
                let mut m = kind.build_local(&cfg).unwrap();
                for r in &readings {
                    m.observe(r, 0.8, 0.6);
                }
                black_box(m.value())
            })
        });
    }
    let poses: Vec<Vec<Pose>> = (0..1000)
        .map(|k| {
            (0..4)
                .map(|j| Pose { x: k as f64 * 0.008 + 0.3 * j as f64, y: 0.2 * j as f64, theta: 0.1 * j as f64 })
                .collect()
        })
        .collect();
    let flock_readings: Vec<SensorReading> = (0..4).map(reading).collect();
    for kind in [MetricKind::FlockingGlobal1, MetricKind::FlockingGlobal2] {
        c.bench_function(&format!("{kind} observe 1000 steps x 4 robots"), |b| {
            b.iter(|| {
                let mut m = kind.build_global(&cfg).unwrap();
                for p in &poses {
                    m.observe(p, &flock_readings);
                }
                black_box(m.value())
            })
        });
    }
}

criterion_group!(benches, bench_metrics);
criterion_main!(benches);
