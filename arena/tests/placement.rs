//! Placement before each evaluation: uniform, without overlap, at every
//! preset's density; errors that name the environment and its density.

mod common;

use arena::environment::FIXED_PRESETS;
use arena::robot::{BODY_RADIUS, body_centre};
use arena::{ArenaError, CylinderGroup, Environment, World, WorldConfig};
use common::overlaps;

fn preset_names() -> Vec<String> {
    let mut names: Vec<String> = FIXED_PRESETS.iter().map(|s| s.to_string()).collect();
    names.extend(["square:0.4", "square:3.5", "cylinders-2m:15", "cylinders-2m:0"].map(String::from));
    names
}

#[test]
fn every_preset_places_without_overlap_for_a_thousand_seeds() {
    for name in preset_names() {
        let env = Environment::preset(&name).unwrap();
        let config = WorldConfig::new(env.clone(), env.robots);
        for seed in 0..1000 {
            let world = World::new(config.clone(), seed).unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"));
            let found = overlaps(&world);
            assert!(found.is_empty(), "{name} seed {seed}: {found:?}");
            assert_eq!(world.truth().cylinders.len(), env.random_cylinders());
            for c in &world.truth().cylinders {
                for d in world.truth().cylinders.iter().filter(|d| *d != c) {
                    assert!(
                        (c.x - d.x).hypot(c.y - d.y) >= c.radius + d.radius,
                        "{name} seed {seed}: cylinders overlap"
                    );
                }
                if let Some([x0, y0, x1, y1]) = env.interior() {
                    assert!(
                        c.x - c.radius >= x0 && c.x + c.radius <= x1 && c.y - c.radius >= y0 && c.y + c.radius <= y1
                    );
                }
            }
        }
    }
}

#[test]
fn placement_is_uniform() {
    let env = Environment::preset("square-2m").unwrap();
    let mut world = World::new(WorldConfig::new(env, 1), 1).unwrap();
    let n = 4000;
    let (mut left, mut upper, mut cos, mut sin) = (0, 0, 0.0, 0.0);
    for round in 0..n {
        world.reset(round).unwrap();
        let p = world.truth().robots[0].pose;
        left += (p.x < 0.0) as usize;
        upper += (p.y > 0.5) as usize;
        cos += p.theta.cos();
        sin += p.theta.sin();
    }
    let n = n as f64;
    assert!((left as f64 / n - 0.5).abs() < 0.03, "{left}");
    // Centres range over [-1 + R, 1 - R]: y > 0.5 has probability 0.5 / (2 - 2R).
    let expected = (1.0 - BODY_RADIUS - 0.5) / (2.0 - 2.0 * BODY_RADIUS);
    assert!((upper as f64 / n - expected).abs() < 0.03, "{upper}");
    assert!(cos.abs() / n < 0.05 && sin.abs() / n < 0.05, "headings are not uniform");
}

#[test]
fn flocking_robots_start_on_a_square_of_two_diameters() {
    let env = Environment::preset("flocking").unwrap();
    let mut world = World::new(WorldConfig::new(env, 4), 2).unwrap();
    let mut headings = vec![];
    for round in 0..20 {
        world.reset(round).unwrap();
        let c: Vec<_> = world.truth().robots.iter().map(|r| body_centre(&r.pose)).collect();
        let d = |a: usize, b: usize| (c[a][0] - c[b][0]).hypot(c[a][1] - c[b][1]);
        for (a, b) in [(0, 1), (1, 3), (3, 2), (2, 0)] {
            assert!((d(a, b) - 0.24).abs() < 1e-12, "side {a}-{b} is {}", d(a, b));
        }
        assert!((d(0, 3) - 0.24 * 2f64.sqrt()).abs() < 1e-12);
        headings.extend(world.truth().robots.iter().map(|r| r.pose.theta));
    }
    headings.sort_by(f64::total_cmp);
    headings.dedup();
    assert_eq!(headings.len(), 80, "headings are drawn for every robot and round");
}

#[test]
fn an_impossible_density_names_the_environment_and_density() {
    let env = Environment::preset("square-1m").unwrap();
    let err = World::new(WorldConfig::new(env, 100), 1).unwrap_err();
    assert!(matches!(err, ArenaError::Placement { robots: 100, obstacles: 0, .. }), "{err:?}");
    let text = err.to_string();
    assert!(text.contains("'square-1m'") && text.contains("100 robots") && text.contains("1.000 m^2"), "{text}");
    assert!(text.contains("density"), "{text}");

    // Not too dense overall, but nothing 30 cm wide fits a 25 cm corridor:
    // found out by running out of attempts.
    let mut env = Environment::preset("corridor").unwrap();
    env.cylinders.push(CylinderGroup { count: 1, diameter: 0.3 });
    let err = World::new(WorldConfig::new(env, 4), 1).unwrap_err();
    let ArenaError::Placement { ref environment, obstacles, robots, attempts, .. } = err else { panic!("{err:?}") };
    assert_eq!((environment.as_str(), obstacles, robots), ("corridor", 1, 4));
    assert!(attempts > 1);
}

#[test]
fn a_fixed_layout_keeps_the_obstacles_and_redraws_the_robots() {
    let env = Environment::preset("medium-cylinders").unwrap();
    let mut config = WorldConfig::new(env, 4);
    let mut moving = World::new(config.clone(), 9).unwrap();
    config.fixed_layout = true;
    let mut fixed = World::new(config, 9).unwrap();
    let first = fixed.truth().cylinders.clone();
    // The kept obstacles are round 0's.
    assert_eq!(first, moving.truth().cylinders);
    let mut poses = vec![fixed.truth().robots[0].pose];
    for round in 1..20 {
        fixed.reset(round).unwrap();
        moving.reset(round).unwrap();
        assert_eq!(fixed.truth().cylinders, first);
        assert_ne!(moving.truth().cylinders, first);
        assert!(overlaps(&fixed).is_empty());
        poses.push(fixed.truth().robots[0].pose);
    }
    poses.dedup();
    assert_eq!(poses.len(), 20, "robots are re-drawn every round");
}

#[test]
fn fixed_poses_keep_every_robots_start_and_redraw_the_obstacles_around_them() {
    let env = Environment::preset("medium-cylinders").unwrap();
    let mut config = WorldConfig::new(env, 4);
    let moving = World::new(config.clone(), 9).unwrap();
    config.fixed_poses = true;
    let mut fixed = World::new(config.clone(), 9).unwrap();
    let starts: Vec<_> = fixed.truth().robots.iter().map(|r| r.start).collect();
    // The kept poses are round 0's, as a world without the switch draws them.
    assert_eq!(starts, moving.truth().robots.iter().map(|r| r.start).collect::<Vec<_>>());
    let mut layouts = vec![fixed.truth().cylinders.clone()];
    for round in 1..20 {
        fixed.reset(round).unwrap();
        assert_eq!(fixed.truth().robots.iter().map(|r| r.start).collect::<Vec<_>>(), starts, "round {round}");
        assert!(overlaps(&fixed).is_empty(), "round {round}: {:?}", overlaps(&fixed));
        layouts.push(fixed.truth().cylinders.clone());
    }
    layouts.dedup();
    assert_eq!(layouts.len(), 20, "the obstacles are re-drawn every round");
    // Both switches: the whole of round 0, every round.
    config.fixed_layout = true;
    let mut both = World::new(config, 9).unwrap();
    let first = both.truth().cylinders.clone();
    both.reset(7).unwrap();
    assert_eq!(both.truth().cylinders, first);
    assert_eq!(both.truth().robots.iter().map(|r| r.start).collect::<Vec<_>>(), starts);
}
