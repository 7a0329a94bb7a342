//! Speed of the simulated world: one control step (kinematics and
//! contacts), the sensor sweep (IR, and range and bearing where it is on),
//! and the whole control loop (sense, decide, step), for 4, 16 and 64
//! robots; the control step under each motor model; and the whole loop per
//! robot-step in the three workloads of the speed targets (`per robot-step`;
//! their instruction counts: `cargo run --release -p arena --example
//! step_cost -- --callgrind`). Target: cost linear in the robots.
//!
//! `cargo bench -p arena`

use std::hint::black_box;
use std::time::{Duration, Instant};

use arena::{CylinderGroup, Environment, MotorConfig, World, WorldConfig};
use criterion::{Criterion, criterion_group, criterion_main};
use protocol::{SensorReading, WheelSpeeds};

/// 4 or 16 robots with 15 cylinders in 2 x 2 m (section 11.3's densest
/// arena); 64 robots with 60 cylinders in 4 x 4 m (the same obstacle
/// density).
fn scene(robots: usize) -> (String, World) {
    let env = if robots <= 16 {
        Environment::preset("cylinders-2m:15").unwrap()
    } else {
        let mut env = Environment::preset("square:4").unwrap();
        env.cylinders.push(CylinderGroup { count: 60, diameter: 0.10 });
        env
    };
    let name = format!("{robots} robots, {}", if robots <= 16 { "15 cylinders, 2x2 m" } else { "60 cylinders, 4x4 m" });
    (name, World::new(WorldConfig::new(env, robots), 1).unwrap())
}

/// The flocking arena with range and bearing on.
fn flock(robots: usize) -> (String, World) {
    let env = Environment::preset("flocking").unwrap();
    (format!("{robots} robots, flocking, range and bearing"), World::new(WorldConfig::new(env, robots), 1).unwrap())
}

/// A quick obstacle avoider, so that robots keep moving and meet things.
fn avoid(r: &SensorReading) -> WheelSpeeds {
    let left = r.ir[1] + r.ir[2] + r.ir[3];
    let right = r.ir[4] + r.ir[5] + r.ir[6];
    WheelSpeeds::new(1.0 - 1.2 * right + 0.2 * left, 1.0 - 1.2 * left + 0.2 * right)
}

/// Runs `iters` iterations of `timed` in rounds of 1000 steps, timing only
/// `timed`; `untimed` runs before each (sensing and deciding, or stepping).
/// `commands` is shared by both.
fn rounds(
    world: &mut World,
    round: &mut u64,
    iters: u64,
    commands: &mut Vec<WheelSpeeds>,
    mut untimed: impl FnMut(&mut World, &mut Vec<WheelSpeeds>),
    mut timed: impl FnMut(&mut World, &mut Vec<WheelSpeeds>),
) -> Duration {
    let mut total = Duration::ZERO;
    let mut done = 0;
    while done < iters {
        *round += 1;
        world.reset(*round).unwrap();
        let chunk = (iters - done).min(1000);
        for _ in 0..chunk {
            untimed(world, commands);
            let start = Instant::now();
            timed(world, commands);
            total += start.elapsed();
        }
        done += chunk;
    }
    total
}

/// `iters` control steps of `world` under the avoider (sensing and deciding
/// untimed), in rounds of 1000 from `round` on.
fn avoider_steps(world: &mut World, round: &mut u64, iters: u64) -> Duration {
    let mut commands = vec![WheelSpeeds::new(1.0, 1.0); world.robot_count()];
    rounds(
        world,
        round,
        iters,
        &mut commands,
        |w, c| *c = w.sense_all().iter().map(avoid).collect(),
        |w, c| w.step(black_box(c)),
    )
}

fn control_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("control step");
    for robots in [4, 16, 64] {
        let (name, mut world) = scene(robots);
        let mut round = 0;
        group.bench_function(name, |b| b.iter_custom(|iters| avoider_steps(&mut world, &mut round, iters)));
    }
    group.finish();
}

/// The cost of the motor dynamics: the control step of 4 and 16 robots
/// with each motor model (ideal is the world before motor dynamics),
/// under the avoider (whose trajectories differ with the model: slower
/// reactions mean more contacts) and under constant commands (the same
/// trajectories after the first steps of a round: the model's own cost).
fn motor_models(c: &mut Criterion) {
    let mut group = c.benchmark_group("motor models");
    for robots in [4, 16] {
        for (model, motors) in [
            ("ideal", MotorConfig::ideal()),
            ("torque-limited", MotorConfig::default()),
            ("first-order", MotorConfig::first_order(0.033)),
        ] {
            let (name, world) = scene(robots);
            let mut config = world.config().clone();
            config.motors = motors;
            let mut world = World::new(config, 1).unwrap();
            let mut round = 0;
            group.bench_function(format!("{name}, {model}, avoider"), |b| {
                b.iter_custom(|iters| avoider_steps(&mut world, &mut round, iters))
            });
            let mut constant = vec![WheelSpeeds::new(1.0, 0.9); robots];
            group.bench_function(format!("{name}, {model}, constant"), |b| {
                b.iter_custom(|iters| {
                    rounds(&mut world, &mut round, iters, &mut constant, |_, _| {}, |w, c| w.step(black_box(c)))
                })
            });
        }
    }
    group.finish();
}

fn sensor_sweep(c: &mut Criterion) {
    let mut group = c.benchmark_group("sensor sweep");
    let scenes = [scene(4), scene(16), scene(64), flock(4), flock(16)];
    for (name, mut world) in scenes {
        let robots = world.robot_count();
        let mut round = 0;
        let mut commands = vec![WheelSpeeds::new(1.0, 0.9); robots];
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                rounds(
                    &mut world,
                    &mut round,
                    iters,
                    &mut commands,
                    |w, c| w.step(c),
                    |w, c| {
                        let readings = w.sense_all();
                        *c = readings.iter().map(avoid).collect();
                        black_box(readings);
                    },
                )
            })
        });
    }
    group.finish();
}

fn control_loop(c: &mut Criterion) {
    let mut group = c.benchmark_group("control loop (sense, decide, step)");
    for robots in [4, 16, 64] {
        let (name, mut world) = scene(robots);
        let mut round = 0;
        let mut commands = vec![];
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                rounds(
                    &mut world,
                    &mut round,
                    iters,
                    &mut commands,
                    |_, _| {},
                    |w, c| {
                        *c = w.sense_all().iter().map(avoid).collect();
                        w.step(black_box(c));
                    },
                )
            })
        });
    }
    group.finish();
}

/// The speed targets' workloads, per robot-step (criterion's throughput in
/// elements is robot-steps): 4 robots in the empty 1 m arena, 4 among 15
/// cylinders in 2 x 2 m, 64 in the empty 6 x 6 m arena; the whole loop under
/// the avoider. `arena/examples/step_cost.rs` counts their instructions.
fn per_robot_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("per robot-step");
    for (name, preset, robots) in
        [("square-1m", "square-1m", 4), ("cylinders", "cylinders-2m:15", 4), ("crowd", "square:6", 64)]
    {
        let env = Environment::preset(preset).unwrap();
        let mut world = World::new(WorldConfig::new(env, robots), 1).unwrap();
        let mut round = 0;
        let mut commands = vec![];
        group.throughput(criterion::Throughput::Elements(robots as u64));
        group.bench_function(format!("{name}, {robots} robots"), |b| {
            b.iter_custom(|iters| {
                rounds(
                    &mut world,
                    &mut round,
                    iters,
                    &mut commands,
                    |_, _| {},
                    |w, c| {
                        *c = w.sense_all().iter().map(avoid).collect();
                        w.step(black_box(c));
                    },
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, per_robot_step, control_step, motor_models, sensor_sweep, control_loop);
criterion_main!(benches);
