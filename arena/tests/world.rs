//! Kinematics, determinism and odometry of whole worlds.

mod common;

use arena::robot::{MAX_WHEEL_SPEED, WHEEL_BASE, wrap_angle};
use arena::{Environment, GroundTruth, MotorConfig, NoiseConfig, World, WorldConfig};
use common::pose_robots;
use protocol::{Pose, SensorReading, WheelCommand, WheelSpeeds};

#[test]
fn worlds_can_move_between_threads() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<World>();
}

/// An open field without noise and with ideal motors: these tests check the
/// kinematics for constant wheel speeds (the motors are tested in
/// `motors.rs`).
fn open_field(robots: usize) -> World {
    let mut config = WorldConfig::new(Environment::preset("square:20").unwrap(), robots);
    config.noise = NoiseConfig::none();
    config.motors = MotorConfig::ideal();
    World::new(config, 1).unwrap()
}

#[test]
fn full_speed_straight_covers_a_quarter_metre_per_second() {
    let mut world = open_field(1);
    for (speed, heading) in [(1.0, 0.0), (1.0, 2.0), (0.5, -1.0), (-1.0, 0.7)] {
        pose_robots(&mut world, &[Pose { x: 0.0, y: 0.0, theta: heading }]);
        let before = world.truth().time;
        let steps = 625; // 20 s
        for _ in 0..steps {
            world.step(&[WheelSpeeds::new(speed, speed)]);
        }
        let t = world.truth();
        let elapsed = t.time - before;
        assert!((elapsed - 20.0).abs() < 1e-9);
        let expected = speed * MAX_WHEEL_SPEED * elapsed;
        let p = t.robots[0].pose;
        assert!(
            (p.x - expected * heading.cos()).abs() < 1e-9 && (p.y - expected * heading.sin()).abs() < 1e-9,
            "{p:?}"
        );
        assert!(wrap_angle(p.theta - heading).abs() < 1e-12);
    }
}

#[test]
fn opposite_wheel_speeds_turn_in_place() {
    let mut world = open_field(1);
    let start = Pose { x: 0.3, y: -0.2, theta: 0.4 };
    pose_robots(&mut world, &[start]);
    let steps = 100;
    for _ in 0..steps {
        world.step(&[WheelSpeeds::new(-0.6, 0.6)]);
    }
    let p = world.truth().robots[0].pose;
    assert!((p.x - start.x).abs() < 1e-12 && (p.y - start.y).abs() < 1e-12, "translated to {p:?}");
    let turned = 2.0 * 0.6 * MAX_WHEEL_SPEED * world.truth().time / WHEEL_BASE;
    assert!(wrap_angle(p.theta - start.theta - turned).abs() < 1e-9, "{p:?}");
}

#[test]
fn unequal_wheels_drive_a_circle_of_the_kinematic_radius() {
    let mut world = open_field(1);
    pose_robots(&mut world, &[Pose::default()]);
    let (l, r) = (0.5, 1.0);
    // Centre of the circle is to the left, at R = b/2 (vr + vl) / (vr - vl).
    let radius = 0.5 * WHEEL_BASE * (r + l) / (r - l);
    for _ in 0..500 {
        world.step(&[WheelSpeeds::new(l, r)]);
        let p = world.truth().robots[0].pose;
        assert!((p.x.hypot(p.y - radius) - radius).abs() < 1e-9, "{p:?}");
    }
}

/// A small closed-loop controller: turn away from whatever the front
/// sensors see, and towards the nearest neighbour seen by range and bearing.
fn avoider(r: &SensorReading) -> WheelSpeeds {
    let left = r.ir[1] + r.ir[2] + r.ir[3];
    let right = r.ir[4] + r.ir[5] + r.ir[6];
    let pull = r.rab.iter().map(|o| o.bearing).next().unwrap_or(0.0) * 0.1;
    WheelSpeeds::new(1.0 - 1.5 * right + pull - 0.2 * r.step as f64 % 3.0 * 0.1, 1.0 - 1.5 * left - pull)
}

fn run(seed: u64, reverse_sensing: bool, rounds: &[u64]) -> (Vec<GroundTruth>, Vec<SensorReading>) {
    let mut config = WorldConfig::new(Environment::preset("mixed-cylinders").unwrap(), 4);
    config.range_and_bearing = true;
    let mut world = World::new(config, seed).unwrap();
    let (mut truths, mut readings) = (vec![], vec![]);
    for &round in rounds {
        world.reset(round).unwrap();
        for _ in 0..300 {
            let mut step_readings: Vec<SensorReading> = if reverse_sensing {
                let mut v: Vec<_> = (0..4).rev().map(|i| world.sense(i)).collect();
                v.reverse();
                v
            } else {
                world.sense_all()
            };
            let commands: Vec<WheelCommand> = step_readings
                .iter()
                .map(|r| WheelCommand { robot: r.robot, round, step: r.step, speeds: avoider(r) })
                .collect();
            world.step_with(&commands);
            readings.append(&mut step_readings);
            truths.push(world.truth().clone());
        }
    }
    (truths, readings)
}

fn bits(t: &GroundTruth) -> Vec<u64> {
    t.robots.iter().flat_map(|r| [r.pose.x.to_bits(), r.pose.y.to_bits(), r.pose.theta.to_bits()]).collect()
}

#[test]
fn the_same_seed_gives_the_same_trajectory_bit_for_bit() {
    let (a, ra) = run(42, false, &[0, 1, 2]);
    let (b, rb) = run(42, false, &[0, 1, 2]);
    assert_eq!(a.iter().map(bits).collect::<Vec<_>>(), b.iter().map(bits).collect::<Vec<_>>());
    assert_eq!(a, b);
    assert_eq!(ra, rb);
    let (c, _) = run(43, false, &[0, 1, 2]);
    assert_ne!(a.iter().map(bits).collect::<Vec<_>>(), c.iter().map(bits).collect::<Vec<_>>());
}

#[test]
fn results_do_not_depend_on_sensing_order_or_on_earlier_rounds() {
    // What a distributed run does differently from an in-process one: the
    // order in which readings are requested, and which rounds a process
    // has seen before.
    let (a, ra) = run(7, false, &[0, 1, 2]);
    let (b, rb) = run(7, true, &[0, 1, 2]);
    assert_eq!(a, b);
    assert_eq!(ra, rb);
    let (c, rc) = run(7, false, &[2]);
    assert_eq!(&a[600..], &c[..]);
    assert_eq!(&ra[2400..], &rc[..]);
}

/// Drives one robot along a wandering path in open space and returns its
/// odometry and its true displacement from the start.
fn wander(noise: NoiseConfig, steps: usize) -> (Pose, Pose) {
    wander_with(noise, MotorConfig::ideal(), steps, 5)
}

fn wander_seeded(noise: NoiseConfig, steps: usize, seed: u64) -> (Pose, Pose) {
    wander_with(noise, MotorConfig::default(), steps, seed)
}

fn wander_with(noise: NoiseConfig, motors: MotorConfig, steps: usize, seed: u64) -> (Pose, Pose) {
    let mut config = WorldConfig::new(Environment::preset("square:20").unwrap(), 1);
    config.noise = noise;
    config.motors = motors;
    let mut world = World::new(config, seed).unwrap();
    pose_robots(&mut world, &[Pose { x: 0.0, y: 0.0, theta: 1.0 }]);
    for k in 0..steps {
        let t = k as f64 * 0.02;
        world.step(&[WheelSpeeds::new(0.8 + 0.2 * t.sin(), 0.8 + 0.2 * (1.3 * t).cos())]);
    }
    let odometry = world.sense(0).odometry;
    (odometry, world.true_displacement(0))
}

fn error(a: &Pose, b: &Pose) -> (f64, f64) {
    ((a.x - b.x).hypot(a.y - b.y), wrap_angle(a.theta - b.theta).abs())
}

#[test]
fn odometry_matches_the_truth_without_slip() {
    let (odometry, truth) = wander(NoiseConfig::none(), 1000);
    let (position, heading) = error(&odometry, &truth);
    assert!(position < 1e-9 && heading < 1e-9, "{odometry:?} vs {truth:?}");
    assert!(truth.x.hypot(truth.y) > 1.0, "the robot went somewhere");
    // Motor noise changes where the robot goes, but the encoders see it.
    let noisy_motor = NoiseConfig { wheel_speed: 0.05, ..NoiseConfig::none() };
    let (odometry, moved) = wander(noisy_motor, 1000);
    let (position, heading) = error(&odometry, &moved);
    assert!(position < 1e-9 && heading < 1e-9, "{odometry:?} vs {moved:?}");
    assert!(error(&moved, &truth).0 > 1e-3, "motor noise changed nothing");
    // Encoder ticks alone lose under a tick per wheel per step.
    let (odometry, truth) = wander(NoiseConfig { encoder_quantization: true, ..NoiseConfig::none() }, 1000);
    let (position, _) = error(&odometry, &truth);
    assert!(position > 0.0 && position < 0.01, "{position}");
    // With motor dynamics the wheels change speed within a step, which the
    // one arc per step of odometry does not follow exactly (a real robot's
    // odometry neither): after 32 s it is still within a millimetre.
    let (odometry, truth) = wander_with(NoiseConfig::none(), MotorConfig::default(), 1000, 5);
    let (position, heading) = error(&odometry, &truth);
    assert!(position < 1e-3 && heading < 1e-3, "{odometry:?} vs {truth:?}");
}

#[test]
fn odometry_drifts_with_wheel_slip() {
    let (odometry, truth) = wander(NoiseConfig::default(), 1250);
    let (position, heading) = error(&odometry, &truth);
    assert!(position > 0.005, "drift {position} m after 40 s");
    assert!(position < 2.0 && heading < 1.0, "drift {position} m, {heading} rad is not plausible");
    eprintln!("odometry drift after 40 s with default noise: {position:.3} m, {:.1} degrees", heading.to_degrees());
}

#[test]
fn the_wheel_travel_reading_is_what_the_encoders_measured() {
    let mut config = WorldConfig::new(Environment::preset("square:20").unwrap(), 1);
    config.noise = NoiseConfig::none();
    config.motors = MotorConfig::ideal();
    let mut world = World::new(config, 6).unwrap();
    pose_robots(&mut world, &[Pose::default()]);
    world.step(&[WheelSpeeds::new(1.0, -0.5)]);
    let r = world.sense(0);
    let dt = world.config().step_seconds;
    assert!((r.wheel_travel[0] - MAX_WHEEL_SPEED * dt).abs() < 1e-15);
    assert!((r.wheel_travel[1] + 0.5 * MAX_WHEEL_SPEED * dt).abs() < 1e-15);
    assert_eq!(r.step, 1);
}

#[test]
#[ignore = "prints drift statistics, run by hand"]
fn drift_statistics() {
    let (mut p, mut h) = (vec![], vec![]);
    for seed in 0..40 {
        let (o, t) = wander_seeded(NoiseConfig::default(), 1250, seed);
        let (a, b) = error(&o, &t);
        p.push(a);
        h.push(b.to_degrees());
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    eprintln!("40 s at 80 % speed: rms drift {:.3} m, rms heading error {:.1} degrees", rms(&p), rms(&h));
}
