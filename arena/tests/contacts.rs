//! Contacts: robots never end up inside walls, obstacles or each other;
//! a robot pushing into a wall stops or slides, it does not pass through or
//! bounce back.

mod common;

use arena::robot::{BODY_RADIUS, MAX_WHEEL_SPEED, body_centre};
use arena::{Environment, Fixture, NoiseConfig, RobotStatus, World, WorldConfig};
use common::{arena_with, deg, overlaps, pose_robots, quiet_world};
use protocol::{Pose, SimRng, WheelSpeeds};
use rand::{Rng, SeedableRng};

/// Random wheel commands, each held for 5 to 20 steps, mostly forwards so
/// that robots reach and push into things.
struct RandomDriver {
    rng: SimRng,
    held: Vec<(WheelSpeeds, u32)>,
}

impl RandomDriver {
    fn new(seed: u64, robots: usize) -> Self {
        RandomDriver { rng: SimRng::seed_from_u64(seed), held: vec![(WheelSpeeds::default(), 0); robots] }
    }

    fn commands(&mut self) -> Vec<WheelSpeeds> {
        for (command, left) in &mut self.held {
            if *left == 0 {
                let rng = &mut self.rng;
                *command = if rng.random::<f64>() < 0.7 {
                    WheelSpeeds::new(rng.random_range(0.3..=1.0), rng.random_range(0.3..=1.0))
                } else {
                    WheelSpeeds::new(rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0))
                };
                *left = rng.random_range(5..=20);
            }
            *left -= 1;
        }
        self.held.iter().map(|h| h.0).collect()
    }
}

#[test]
fn ten_thousand_random_runs_never_overlap() {
    let scenes: [(&str, usize); 8] = [
        ("small-cylinders", 4),
        ("medium-cylinders", 4),
        ("mixed-cylinders", 4),
        ("corridor", 4),
        ("cylinders-2m:15", 8),
        ("square-1m", 12),
        ("square:0.4", 3),
        ("flocking", 9),
    ];
    let runs_per_scene = 1250;
    let steps = 60;
    let mut runs = 0;
    let mut contacts = 0u64;
    for (k, (name, robots)) in scenes.iter().enumerate() {
        for (s, step_seconds) in [0.032, 0.1, 0.25].into_iter().enumerate() {
            let mut config = WorldConfig::new(Environment::preset(name).unwrap(), *robots);
            config.step_seconds = step_seconds;
            let mut world = World::new(config, 1000 + k as u64).unwrap();
            // Most runs at the thesis' 32 ms step, some with long steps.
            let rounds = match s {
                0 => runs_per_scene - 250,
                _ => 125,
            };
            for round in 0..rounds as u64 {
                world.reset(round).unwrap();
                let mut driver = RandomDriver::new(round * 31 + k as u64, *robots);
                assert!(overlaps(&world).is_empty(), "{name} round {round} starts overlapping");
                for step in 0..steps {
                    world.step(&driver.commands());
                    let found = overlaps(&world);
                    assert!(found.is_empty(), "{name}, dt {step_seconds}, round {round}, step {step}: {found:?}");
                    assert!(world.deepest_penetration() <= common::TOLERANCE);
                }
                contacts += world.truth().robots.iter().map(|r| r.contact_steps as u64).sum::<u64>();
                runs += 1;
            }
        }
    }
    assert_eq!(runs, 10_000);
    eprintln!("{runs} runs, {contacts} robot-steps in contact");
    // The runs are only worth something if robots do push into things.
    assert!(contacts > 10_000, "only {contacts} contact steps");
}

fn driving_into_the_right_wall(heading_degrees: f64, seconds: f64) -> (World, Vec<Pose>) {
    let mut world = quiet_world(Environment::preset("square-2m").unwrap(), 1, 1);
    // Body 10 cm from the wall at x = 1.
    pose_robots(&mut world, &[Pose { x: 1.0 - BODY_RADIUS - 0.1, y: -0.5, theta: deg(heading_degrees) }]);
    let steps = (seconds / world.config().step_seconds).round() as usize;
    let mut poses = vec![world.truth().robots[0].pose];
    for _ in 0..steps {
        world.step(&[WheelSpeeds::new(1.0, 1.0)]);
        poses.push(world.truth().robots[0].pose);
    }
    (world, poses)
}

#[test]
fn a_robot_driving_into_a_wall_at_an_angle_slides_along_it() {
    let (world, poses) = driving_into_the_right_wall(30.0, 3.0);
    let wall = 1.0 - BODY_RADIUS;
    let dt = world.config().step_seconds;
    let first_contact = poses.iter().position(|p| body_centre(p)[0] >= wall - 1e-9).expect("reaches the wall");
    for (k, w) in poses.windows(2).enumerate().skip(first_contact) {
        let (a, b) = (body_centre(&w[0]), body_centre(&w[1]));
        // Never into the wall, never bounced back from it.
        assert!(b[0] <= wall + 1e-9 && b[0] >= wall - 1e-9, "step {k}: body x {}", b[0]);
        // Slides at the tangential part of its speed.
        let expected = MAX_WHEEL_SPEED * dt * deg(30.0).sin();
        assert!(((b[1] - a[1]) - expected).abs() < 1e-9, "step {k}: slid {} instead of {expected}", b[1] - a[1]);
        // The wheels, not the wall, set the heading.
        assert!((w[1].theta - deg(30.0)).abs() < 1e-12);
    }
    assert!(world.truth().robots[0].in_contact);
    assert_eq!(world.truth().robots[0].collisions, 1);
    assert!(world.truth().robots[0].contact_steps as usize >= poses.len() - first_contact - 2);
}

#[test]
fn a_robot_driving_straight_into_a_wall_stops_there() {
    let (_, poses) = driving_into_the_right_wall(0.0, 2.0);
    let wall = 1.0 - BODY_RADIUS;
    let last = body_centre(poses.last().unwrap());
    assert!((last[0] - wall).abs() < 1e-9 && (last[1] - poses[0].y).abs() < 1e-12, "{last:?}");
    assert!(poses.iter().all(|p| body_centre(p)[0] <= wall + 1e-9));
}

#[test]
fn a_robot_at_full_speed_never_passes_through_a_2_cm_cylinder() {
    // One-second control steps: 25 cm per step, more than the robot's
    // diameter plus the cylinder's, so only sub-stepping stops it.
    let env = arena_with(vec![Fixture::Cylinder { centre: [0.5, 0.0], diameter: 0.02 }]);
    let mut config = WorldConfig::new(env, 1);
    config.noise = NoiseConfig::none();
    config.step_seconds = 1.0;
    assert!(config.substeps() >= 50);
    let mut world = World::new(config, 3).unwrap();
    for y in [0.0, 0.005, 0.02, -0.04] {
        pose_robots(&mut world, &[Pose { x: -0.5, y, theta: 0.0 }]);
        for step in 0..6 {
            world.step(&[WheelSpeeds::new(1.0, 1.0)]);
            let found = overlaps(&world);
            assert!(found.is_empty(), "y {y} step {step}: {found:?}");
        }
        let c = body_centre(&world.truth().robots[0].pose);
        // Head-on it stays in front; off-centre it may slide around, but
        // never through: its centre stays clear of the cylinder's.
        if y == 0.0 {
            assert!((c[0] - (0.5 - BODY_RADIUS - 0.01)).abs() < 1e-9, "{c:?}");
        }
        assert!((c[0] - 0.5).hypot(c[1]) >= BODY_RADIUS + 0.01 - 1e-9);
    }
}

#[test]
fn substeps_bound_the_travel_per_substep() {
    let config = WorldConfig::new(Environment::preset("square-2m").unwrap(), 4);
    assert_eq!(config.substeps(), 2);
    let per_substep = config.max_step_travel() / config.substeps() as f64;
    assert!(per_substep <= arena::robot::MAX_SUBSTEP_TRAVEL);
}

#[test]
fn robots_meeting_head_on_stop_without_overlapping() {
    let mut world = quiet_world(Environment::preset("square-2m").unwrap(), 2, 5);
    pose_robots(&mut world, &[Pose { x: -0.3, y: 0.0, theta: 0.0 }, Pose { x: 0.3, y: 0.0, theta: deg(180.0) }]);
    for _ in 0..100 {
        world.step(&[WheelSpeeds::new(1.0, 1.0), WheelSpeeds::new(1.0, 1.0)]);
        assert!(overlaps(&world).is_empty());
    }
    let (a, b) = (body_centre(&world.truth().robots[0].pose), body_centre(&world.truth().robots[1].pose));
    assert!(((b[0] - a[0]) - 2.0 * BODY_RADIUS).abs() < 1e-6, "{a:?} {b:?}");
    assert!(world.truth().robots.iter().all(|r| r.in_contact && r.collisions == 1));
}

#[test]
fn still_robots_are_obstacles_and_removed_robots_are_not() {
    let mut world = quiet_world(Environment::preset("square-2m").unwrap(), 2, 6);
    let start = [Pose { x: -0.3, y: 0.0, theta: 0.0 }, Pose { x: 0.0, y: 0.0, theta: deg(90.0) }];
    pose_robots(&mut world, &start);
    world.set_robot_status(1, RobotStatus::Still);
    for _ in 0..60 {
        world.step(&[WheelSpeeds::new(1.0, 1.0), WheelSpeeds::new(1.0, 1.0)]);
    }
    let truth = world.truth();
    assert_eq!(truth.robots[1].pose, start[1], "a still robot does not move, even when pushed");
    assert_eq!(truth.robots[1].command, WheelSpeeds::new(0.0, 0.0));
    let (a, b) = (body_centre(&truth.robots[0].pose), body_centre(&truth.robots[1].pose));
    let gap = (b[0] - a[0]).hypot(b[1] - a[1]);
    assert!((gap - 2.0 * BODY_RADIUS).abs() < 1e-6, "{gap}");
    assert!(a[0] < b[0], "stopped in front of it");
    world.set_robot_status(1, RobotStatus::Removed);
    for _ in 0..60 {
        world.step(&[WheelSpeeds::new(1.0, 1.0), WheelSpeeds::new(1.0, 1.0)]);
    }
    assert!(world.truth().robots[0].pose.x > 0.2, "drove through where the removed robot was");
}

#[test]
fn robots_without_commands_stand_still_and_commands_are_clamped() {
    let mut world = quiet_world(Environment::preset("square-2m").unwrap(), 2, 7);
    pose_robots(&mut world, &[Pose { x: -0.5, y: 0.0, theta: 0.0 }, Pose { x: 0.5, y: 0.0, theta: 0.0 }]);
    world.step(&[WheelSpeeds::new(5.0, f64::NAN)]);
    let truth = world.truth();
    assert_eq!(truth.robots[0].command, WheelSpeeds::new(1.0, 0.0));
    assert_eq!(truth.robots[1].pose, Pose { x: 0.5, y: 0.0, theta: 0.0 });
}
