//! Sensors: IR against walls, robots and thin cylinders; range and bearing
//! with occlusion and exchanged headings.

mod common;

use arena::robot::{BODY_OFFSET, BODY_RADIUS};
use arena::sensors::ir::{IR_RANGE, RAY_ANGLES_DEGREES, SENSOR_POSES, normalize};
use arena::sensors::range_and_bearing::MAX_RANGE;
use arena::{Environment, Fixture, NoiseConfig, RobotStatus, World, WorldConfig};
use common::{arena_with, deg, pose_robots, quiet_world};
use protocol::{Pose, WheelSpeeds};

/// Expected noise-free proximity of sensor `k` of a robot heading along +x
/// with its axle at `x`, facing a wall at x = 1: the nearest of its rays.
fn expected_against_right_wall(k: usize, x: f64) -> f64 {
    let s = SENSOR_POSES[k];
    let gap = 1.0 - (x + s.x);
    let nearest = RAY_ANGLES_DEGREES
        .iter()
        .map(|a| (s.yaw + a.to_radians()).cos())
        .filter(|c| *c > 1e-9)
        .map(|c| gap / c)
        .fold(f64::INFINITY, f64::min);
    if nearest.is_finite() { normalize(nearest.max(0.0)) } else { 0.0 }
}

#[test]
fn a_wall_ahead_gives_the_expected_front_readings() {
    let mut world = quiet_world(Environment::preset("square-2m").unwrap(), 1, 1);
    let touching = 1.0 - BODY_RADIUS - BODY_OFFSET;
    for gap in [0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.07, 0.09, 0.099, 0.1, 0.101, 0.12, 0.3] {
        let x = touching - gap;
        pose_robots(&mut world, &[Pose { x, y: 0.0, theta: 0.0 }]);
        let ir = world.sense(0).ir;
        for k in [3, 4] {
            let expected = expected_against_right_wall(k, x);
            assert!((ir[k] - expected).abs() < 1e-9, "gap {gap}: ds{k} reads {} instead of {expected}", ir[k]);
        }
        if gap == 0.0 {
            assert!(ir[3] > 0.95 && ir[4] > 0.95, "touching reads {ir:?}");
        }
        // The sensors nearest the wall are ds3/ds4, whose sensor-to-wall
        // distance is 1.9 mm more than the body's.
        if gap + 0.0019 >= IR_RANGE {
            assert_eq!(ir, [0.0; 9], "gap {gap}: nothing within 10 cm must read exactly 0");
        }
        assert_eq!(ir[8], 0.0);
        assert_eq!(ir[0], 0.0);
    }
}

#[test]
fn noisy_wall_readings_scatter_around_the_expected_value() {
    let mut config = WorldConfig::new(Environment::preset("square-2m").unwrap(), 1);
    config.noise = NoiseConfig { wheel_speed: 0.0, wheel_slip: 0.0, ..NoiseConfig::default() };
    let mut world = World::new(config, 2).unwrap();
    for gap in [0.01, 0.03, 0.05] {
        let x = 1.0 - BODY_RADIUS - BODY_OFFSET - gap;
        pose_robots(&mut world, &[Pose { x, y: 0.0, theta: 0.0 }]);
        let n = 400;
        let mut sum = [0.0; 2];
        let mut spread = 0.0f64;
        for _ in 0..n {
            let ir = world.sense(0).ir;
            for (s, k) in [3, 4].into_iter().enumerate() {
                assert!((0.0..=1.0).contains(&ir[k]));
                sum[s] += ir[k];
                spread = spread.max((ir[k] - expected_against_right_wall(k, x)).abs());
            }
            world.step(&[WheelSpeeds::new(0.0, 0.0)]);
        }
        for (s, k) in [3, 4].into_iter().enumerate() {
            let mean = sum[s] / n as f64;
            let expected = expected_against_right_wall(k, x);
            assert!((mean - expected).abs() < 0.03, "gap {gap} ds{k}: mean {mean}, expected {expected}");
        }
        assert!(spread > 0.005, "gap {gap}: noise is on but readings do not vary");
    }
}

#[test]
fn a_robot_sees_a_robot_next_to_it() {
    let mut config = WorldConfig::new(Environment::preset("square-2m").unwrap(), 2);
    config.noise = NoiseConfig::none();
    config.range_and_bearing = true;
    let mut world = World::new(config, 3).unwrap();
    // Face to face, bodies 3 cm apart.
    let d = 2.0 * (BODY_RADIUS + BODY_OFFSET) + 0.03;
    pose_robots(
        &mut world,
        &[Pose { x: -0.5 * d, y: 0.2, theta: 0.0 }, Pose { x: 0.5 * d, y: 0.2, theta: deg(180.0) }],
    );
    let readings = world.sense_all();
    for r in &readings {
        assert!(r.ir[3] > 0.5 && r.ir[4] > 0.5, "robot {} reads {:?}", r.robot, r.ir);
        assert_eq!(r.ir[8], 0.0);
        assert_eq!(r.rab.len(), 1);
        let o = r.rab[0];
        assert_eq!(o.robot, 1 - r.robot);
        assert!((o.range - 2.0 * BODY_RADIUS - 0.03).abs() < 1e-9, "{o:?}");
        assert!(o.bearing.abs() < 1e-9, "{o:?}");
        let h = o.relative_heading.expect("both see each other");
        assert!((h.abs() - std::f64::consts::PI).abs() < 1e-9, "{h}");
    }
    // Side by side, 90 degrees apart: bearings and relative heading follow.
    pose_robots(&mut world, &[Pose { x: 0.0, y: 0.0, theta: 0.0 }, Pose { x: 0.0, y: 0.5, theta: deg(90.0) }]);
    let r = world.sense(0);
    assert!((r.rab[0].bearing - deg(90.0)).abs() < 0.02, "{:?}", r.rab);
    assert!((r.rab[0].relative_heading.unwrap() - deg(90.0)).abs() < 1e-9, "{:?}", r.rab);
}

#[test]
fn obstacles_and_robots_occlude_range_and_bearing() {
    let env = arena_with(vec![Fixture::Cylinder { centre: [0.0, 0.5], diameter: 0.1 }]);
    let mut config = WorldConfig::new(env, 3);
    config.noise = NoiseConfig::none();
    config.range_and_bearing = true;
    let mut world = World::new(config, 4).unwrap();
    let seen = |world: &mut World, who: usize| -> Vec<u16> { world.sense(who).rab.iter().map(|o| o.robot).collect() };
    // A robot in the middle of a line hides the far end.
    pose_robots(
        &mut world,
        &[
            Pose { x: -0.8, y: -0.5, theta: 0.0 },
            Pose { x: 0.0, y: -0.5, theta: 0.0 },
            Pose { x: 0.8, y: -0.5, theta: 0.0 },
        ],
    );
    assert_eq!(seen(&mut world, 0), vec![1]);
    assert_eq!(seen(&mut world, 1), vec![0, 2]);
    assert_eq!(seen(&mut world, 2), vec![1]);
    // The cylinder hides robot 2 from robot 0, until robot 2 moves out of
    // its shadow.
    pose_robots(
        &mut world,
        &[
            Pose { x: -0.8, y: 0.5, theta: 0.0 },
            Pose { x: 0.0, y: -0.5, theta: 0.0 },
            Pose { x: 0.8, y: 0.5, theta: 0.0 },
        ],
    );
    assert_eq!(seen(&mut world, 0), vec![1]);
    assert_eq!(seen(&mut world, 2), vec![1]);
    pose_robots(
        &mut world,
        &[
            Pose { x: -0.8, y: 0.5, theta: 0.0 },
            Pose { x: 0.0, y: -0.5, theta: 0.0 },
            Pose { x: 0.8, y: 0.8, theta: 0.0 },
        ],
    );
    assert_eq!(seen(&mut world, 0), vec![1, 2]);
}

#[test]
fn range_is_limited_to_3_3_m() {
    let mut config = WorldConfig::new(Environment::preset("square:5").unwrap(), 2);
    config.noise = NoiseConfig::none();
    config.range_and_bearing = true;
    let mut world = World::new(config, 5).unwrap();
    for (gap, visible) in [(MAX_RANGE - 0.01, true), (MAX_RANGE + 0.01, false)] {
        pose_robots(
            &mut world,
            &[Pose { x: -0.5 * gap, y: 0.0, theta: 0.0 }, Pose { x: 0.5 * gap, y: 0.0, theta: 0.0 }],
        );
        assert_eq!(world.sense(0).rab.len() == 1, visible, "at {gap} m");
    }
}

#[test]
fn relative_heading_needs_the_other_robot_to_see_this_one() {
    // Near the range limit, with range noise, a pair sees each other only
    // sometimes, and not always both ways.
    let mut config = WorldConfig::new(Environment::preset("square:5").unwrap(), 2);
    config.range_and_bearing = true;
    config.noise = NoiseConfig { wheel_speed: 0.0, wheel_slip: 0.0, ..NoiseConfig::default() };
    let mut world = World::new(config, 6).unwrap();
    pose_robots(&mut world, &[Pose { x: -1.65, y: 0.0, theta: 0.3 }, Pose { x: 1.65, y: 0.0, theta: -2.0 }]);
    let (mut both, mut one_way) = (0, 0);
    for _ in 0..400 {
        let readings = world.sense_all();
        for r in &readings {
            let other = &readings[1 - r.robot as usize];
            let seen_back = other.rab.iter().any(|o| o.robot == r.robot);
            for o in &r.rab {
                assert_eq!(o.relative_heading.is_some(), seen_back);
                if let Some(h) = o.relative_heading {
                    // Two bearings of 0.1 rad noise each.
                    let truth = [0.3, -2.0];
                    let expected = truth[1 - r.robot as usize] - truth[r.robot as usize];
                    assert!(arena::robot::wrap_angle(h - expected).abs() < 0.8, "{h} vs {expected}");
                    both += 1;
                } else {
                    one_way += 1;
                }
            }
        }
        world.step(&[WheelSpeeds::new(0.0, 0.0), WheelSpeeds::new(0.0, 0.0)]);
    }
    assert!(both > 50 && one_way > 50, "both {both}, one way {one_way}");
}

#[test]
fn still_robots_are_seen_but_do_not_exchange_bearings_and_removed_ones_vanish() {
    let mut config = WorldConfig::new(Environment::preset("square-2m").unwrap(), 2);
    config.noise = NoiseConfig::none();
    config.range_and_bearing = true;
    let mut world = World::new(config, 7).unwrap();
    let d = 2.0 * (BODY_RADIUS + BODY_OFFSET) + 0.03;
    pose_robots(
        &mut world,
        &[Pose { x: -0.5 * d, y: 0.0, theta: 0.0 }, Pose { x: 0.5 * d, y: 0.0, theta: deg(180.0) }],
    );
    world.set_robot_status(1, RobotStatus::Still);
    let r = world.sense(0);
    assert!(r.ir[3] > 0.5);
    assert_eq!(r.rab.len(), 1);
    assert_eq!(r.rab[0].relative_heading, None);
    world.set_robot_status(1, RobotStatus::Removed);
    let r = world.sense(0);
    assert_eq!(r.ir, [0.0; 9]);
    assert!(r.rab.is_empty());
    let gone = world.sense(1);
    assert_eq!(gone.ir, [0.0; 9]);
    assert!(gone.rab.is_empty());
}

#[test]
fn a_2_cm_cylinder_in_front_of_a_front_sensor_is_seen() {
    for k in [2, 3, 4, 5] {
        let s = SENSOR_POSES[k];
        // Cylinder centre 5 cm along the sensor's axis: surface at 4 cm.
        let centre = [s.x + 0.05 * s.yaw.cos(), s.y + 0.05 * s.yaw.sin()];
        let env = arena_with(vec![Fixture::Cylinder { centre, diameter: 0.02 }]);
        let mut world = quiet_world(env, 1, 8);
        pose_robots(&mut world, &[Pose::default()]);
        let ir = world.sense(0).ir;
        assert!((ir[k] - normalize(0.04)).abs() < 1e-9, "ds{k} reads {ir:?}");
    }
}

#[test]
fn a_thin_cylinder_between_two_sensors_can_be_missed_a_medium_one_cannot() {
    // Between ds1 (rays up to 91.7 degrees) and ds0 (from 114.2 degrees)
    // there is a blind sector (section 6.2).
    let direction = deg(103.0);
    let place = |diameter: f64| {
        let d = BODY_RADIUS + 0.02 + 0.5 * diameter;
        let centre = [BODY_OFFSET + d * direction.cos(), d * direction.sin()];
        let mut world = quiet_world(arena_with(vec![Fixture::Cylinder { centre, diameter }]), 1, 9);
        pose_robots(&mut world, &[Pose::default()]);
        world.sense(0).ir
    };
    assert_eq!(place(0.02), [0.0; 9]);
    let medium = place(0.10);
    assert!(medium[0] > 0.0 || medium[1] > 0.0, "{medium:?}");
}

#[test]
fn readings_carry_no_ground_truth() {
    let mut world = World::new(WorldConfig::new(Environment::preset("medium-cylinders").unwrap(), 4), 10).unwrap();
    for r in world.sense_all() {
        assert_eq!(r.odometry, Pose::default());
        assert_eq!(r.wheel_travel, [0.0, 0.0]);
        assert_eq!(r.step, 0);
        assert!(r.rab.is_empty(), "range and bearing is off in this preset");
    }
    assert!(world.truth().robots.iter().any(|t| t.pose != Pose::default()));
}

#[test]
fn readings_are_measured_once_per_step() {
    let mut world = World::new(WorldConfig::new(Environment::preset("small-cylinders").unwrap(), 4), 11).unwrap();
    for _ in 0..50 {
        let first = world.sense_all();
        let again = world.sense_all();
        assert_eq!(first, again);
        world.step(&[WheelSpeeds::new(1.0, 0.9); 4]);
    }
}
