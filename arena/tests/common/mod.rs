//! Helpers shared by the integration tests: an overlap check written from
//! the public description of a world, independent of the simulator's own
//! geometry code, and small scene builders.
#![allow(dead_code)]

use arena::robot::{BODY_RADIUS, body_centre};
use arena::{Environment, Fixture, NoiseConfig, RobotStatus, World, WorldConfig};
use protocol::Pose;

/// Overlaps deeper than this count as a robot inside something, metres.
pub const TOLERANCE: f64 = 1e-6;

/// Every robot that is inside a wall, a fixture, a cylinder or another
/// robot, described. Handles bounded arenas, axis-aligned rectangle
/// fixtures and cylinder fixtures (what the presets use).
pub fn overlaps(world: &World) -> Vec<String> {
    let env = &world.config().environment;
    let truth = world.truth();
    let mut found = Vec::new();
    let bodies: Vec<(usize, [f64; 2])> = truth
        .robots
        .iter()
        .enumerate()
        .filter(|(_, r)| r.status != RobotStatus::Removed)
        .map(|(i, r)| (i, body_centre(&r.pose)))
        .collect();
    for &(i, c) in &bodies {
        if let Some([x0, y0, x1, y1]) = env.interior() {
            let margin = (c[0] - x0).min(x1 - c[0]).min(c[1] - y0).min(y1 - c[1]);
            if margin < BODY_RADIUS - TOLERANCE {
                found.push(format!("robot {i} at {c:?} is {} m into a bounding wall", BODY_RADIUS - margin));
            }
        }
        for f in &env.fixtures {
            match *f {
                Fixture::Cylinder { centre, diameter } => {
                    let d = (c[0] - centre[0]).hypot(c[1] - centre[1]);
                    if d < BODY_RADIUS + 0.5 * diameter - TOLERANCE {
                        found.push(format!("robot {i} at {c:?} inside fixture cylinder at {centre:?}"));
                    }
                }
                Fixture::Rectangle { centre, size, angle_degrees } => {
                    assert_eq!(angle_degrees, 0.0, "the check handles axis-aligned rectangles only");
                    let dx = ((c[0] - centre[0]).abs() - 0.5 * size[0]).max(0.0);
                    let dy = ((c[1] - centre[1]).abs() - 0.5 * size[1]).max(0.0);
                    if dx.hypot(dy) < BODY_RADIUS - TOLERANCE {
                        found.push(format!("robot {i} at {c:?} inside rectangle at {centre:?}"));
                    }
                }
                Fixture::Wall { .. } => panic!("the check does not handle walls"),
            }
        }
        for cyl in &truth.cylinders {
            let d = (c[0] - cyl.x).hypot(c[1] - cyl.y);
            if d < BODY_RADIUS + cyl.radius - TOLERANCE {
                found.push(format!("robot {i} at {c:?} is {} m inside cylinder {cyl:?}", BODY_RADIUS + cyl.radius - d));
            }
        }
        for &(j, o) in bodies.iter().filter(|(j, _)| *j > i) {
            let d = (c[0] - o[0]).hypot(c[1] - o[1]);
            if d < 2.0 * BODY_RADIUS - TOLERANCE {
                found.push(format!("robots {i} and {j} overlap by {} m", 2.0 * BODY_RADIUS - d));
            }
        }
    }
    found
}

/// A world of `robots` robots in `env` without noise.
pub fn quiet_world(env: Environment, robots: usize, seed: u64) -> World {
    let mut config = WorldConfig::new(env, robots);
    config.noise = NoiseConfig::none();
    World::new(config, seed).unwrap()
}

/// An empty 2 x 2 m arena with the given fixtures.
pub fn arena_with(fixtures: Vec<Fixture>) -> Environment {
    let mut env = Environment::preset("square-2m").unwrap();
    env.name = "test-scene".into();
    env.fixtures = fixtures;
    env
}

/// Moves every robot to the given poses; robots beyond the list are removed.
pub fn pose_robots(world: &mut World, poses: &[Pose]) {
    for i in 0..world.robot_count() {
        match poses.get(i) {
            Some(p) => world.teleport(i, *p),
            None => world.set_robot_status(i, RobotStatus::Removed),
        }
    }
}

pub fn deg(d: f64) -> f64 {
    d.to_radians()
}
