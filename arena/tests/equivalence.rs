//! The world moves robots as it did when the fixture was written, up to
//! floating-point rounding: speed work may reorder arithmetic, not change
//! the model.
//!
//! Without noise the world is a continuous function of its commands (a ray
//! that stops reaching a surface reads 0 either way, beyond 10 cm), so
//! rounding differences stay tiny over 1,000 steps of a fixed obstacle
//! avoider, contacts included, while any change of the model (a sensor, a
//! wheel ramp, the contact response) moves a robot by millimetres within a
//! few steps. Three arenas, 4 robots each, the default motors.
//!
//! The fixture (`fixtures/trajectories.txt`: arena, step, robot, x, y,
//! theta every 10 steps) was written at commit dba9f01 with
//! `cargo test -p arena --test equivalence -- --ignored write_the_fixture`;
//! write it again only when the model is meant to change, and say so in
//! the commit. The statistical twin of this test, with noise, learnt
//! controllers and the fitness metric, is `study/tests/world_equivalence.rs`.

use std::path::PathBuf;

use arena::{Environment, NoiseConfig, World, WorldConfig};
use protocol::{SensorReading, WheelSpeeds};

const ARENAS: [&str; 3] = ["square-1m", "cylinders-2m:15", "corridor"];
const ROBOTS: usize = 4;
const STEPS: usize = 1000;
const EVERY: usize = 10;

/// Largest difference accepted in a coordinate (metres) or a heading
/// (radians) over 1,000 steps. Robots that keep bumping into walls and
/// each other amplify a rounding difference about tenfold every 100 steps
/// (from 1e-16 to 1e-10 in the crowded square when this was written); a
/// change of the model moves them by millimetres.
const BOUND: f64 = 1e-6;

fn fixture_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/trajectories.txt")
}

/// The avoider of the arena's benchmarks, with a bias so that robots meet
/// walls and each other.
fn avoid(r: &SensorReading) -> WheelSpeeds {
    let left = r.ir[1] + r.ir[2] + r.ir[3];
    let right = r.ir[4] + r.ir[5] + r.ir[6];
    WheelSpeeds::new(1.0 - 1.2 * right + 0.2 * left, 1.0 - 1.2 * left + 0.2 * right)
}

/// (arena, step, robot, x, y, theta) of every robot every [`EVERY`] steps.
fn trajectories() -> Vec<(String, usize, usize, [f64; 3])> {
    let mut out = Vec::new();
    for arena in ARENAS {
        let mut config = WorldConfig::new(Environment::preset(arena).expect("a preset"), ROBOTS);
        config.noise = NoiseConfig::none();
        let mut world = World::new(config, 7).expect("a world");
        let mut commands = vec![WheelSpeeds::default(); ROBOTS];
        for step in 1..=STEPS {
            for (i, c) in commands.iter_mut().enumerate() {
                *c = avoid(&world.sense(i));
            }
            world.step(&commands);
            if step % EVERY == 0 {
                for (i, r) in world.truth().robots.iter().enumerate() {
                    out.push((arena.to_string(), step, i, [r.pose.x, r.pose.y, r.pose.theta]));
                }
            }
        }
    }
    out
}

fn read_fixture() -> Vec<(String, usize, usize, [f64; 3])> {
    let text = std::fs::read_to_string(fixture_path()).expect("read the fixture");
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let num = |k: usize| f[k].parse::<f64>().expect("a number");
            (f[0].to_string(), f[1].parse().expect("a step"), f[2].parse().expect("a robot"), [num(3), num(4), num(5)])
        })
        .collect()
}

#[test]
fn a_fixed_controller_drives_as_it_did_up_to_rounding() {
    let then = read_fixture();
    let now = trajectories();
    assert_eq!(then.len(), now.len());
    let mut worst = (0.0, String::new());
    for (a, b) in then.iter().zip(&now) {
        assert_eq!((&a.0, a.1, a.2), (&b.0, b.1, b.2));
        let turn = arena::robot::wrap_angle(a.3[2] - b.3[2]).abs();
        let d = (a.3[0] - b.3[0]).abs().max((a.3[1] - b.3[1]).abs()).max(turn);
        if d > worst.0 {
            worst = (d, format!("robot {} in {} at step {}", a.2, a.0, a.1));
        }
    }
    assert!(worst.0 <= BOUND, "{} is {:.3e} from where it was (bound {BOUND:e})", worst.1, worst.0);
}

/// The bound is tight enough to see a small change: moving one robot's
/// start by ten micrometres moves its trajectory beyond it.
#[test]
fn ten_micrometres_are_beyond_the_bound() {
    let mut config = WorldConfig::new(Environment::preset("square-1m").unwrap(), 1);
    config.noise = NoiseConfig::none();
    let run = |nudge: f64| {
        let mut world = World::new(config.clone(), 7).unwrap();
        let mut p = world.truth().robots[0].pose;
        p.x += nudge;
        world.teleport(0, p);
        for _ in 0..STEPS {
            let c = avoid(&world.sense(0));
            world.step(&[c]);
        }
        world.truth().robots[0].pose
    };
    let (a, b) = (run(0.0), run(1e-5));
    assert!((a.x - b.x).abs().max((a.y - b.y).abs()) > BOUND, "{a:?} against {b:?}");
}

#[test]
#[ignore = "writes the fixture: run by hand when the model is meant to change"]
fn write_the_fixture() {
    let mut text = String::from("# arena step robot x y theta: noise off, default motors, seed 7\n");
    for (arena, step, robot, [x, y, t]) in trajectories() {
        text.push_str(&format!("{arena} {step} {robot} {x:?} {y:?} {t:?}\n"));
    }
    std::fs::create_dir_all(fixture_path().parent().unwrap()).unwrap();
    std::fs::write(fixture_path(), text).expect("write the fixture");
}
