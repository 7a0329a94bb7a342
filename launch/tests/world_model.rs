//! The world's model is the one the studies were run on: a faster world
//! (sensing, stepping, contacts) may change how it computes, not what it
//! computes. Checked against a fixture recorded from the world before it was
//! made faster (`tests/fixtures/world-model.json`):
//!
//! * a fixed controller's trajectories (the potential field, 4 robots, every
//!   noise source on, 1,000 control steps in each of three arenas) differ from
//!   the recorded ones as rounding makes them differ: within
//!   [`TRAJECTORY_BOUND`] over the first [`PREDICTABLE_STEPS`], and never by
//!   more than [`CHAOS_FACTOR`] times what a 1e-15 m nudge of every robot
//!   makes of the same world (or a micrometre). The closed loop of walls, contacts and controller
//!   amplifies any difference: measured when the world was made faster, a
//!   1e-15 m nudge of one robot grew to 1e-3 m in 1,000 steps in square-1m and to a
//!   different history among the cylinders, and the faster world's own
//!   difference from the recorded one grew the same way (2e-16 m at step
//!   10, 4e-12 at 300, 1.4e-3 at 1,000 in square-1m). A changed model
//!   (a sensor a millimetre off, a noise draw more or less) differs by far
//!   more than rounding within the first steps;
//! * the fitness of 1,000 evaluations (equation 4.1, 30 s, 4 robots) of three
//!   controllers (a learnt brait20, a learnt ann24, the tuned potential field)
//!   in three arenas (square-1m, cylinders-2m:15, corridor) is distributed as
//!   the recorded one: a two-sample Kolmogorov-Smirnov test per cell at the
//!   family-wise 5 % level ([`KS_LEVEL`]), and the same mean to within
//!   [`MEAN_BOUND`]. The test can fail: a world without wheel noise is told
//!   apart ([`a_world_without_wheel_noise_is_told_apart`]).
//!
//! A change that is meant to change the model (new physics, other noise)
//! records the fixture anew, and says so in its commit:
//! `SWARM_WRITE_FIXTURES=1 cargo test --release -p launch --test world_model`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use agent::controllers::ControllerKind;
use agent::controllers::potential_field::PotentialField;
use arena::{Environment, World, WorldConfig};
use engine::Experiment;
use engine::inprocess::Quiet;
use serde::{Deserialize, Serialize};
use study::statistics::ks_two_sample;

/// The arenas of the fixture.
const ARENAS: [&str; 3] = ["square-1m", "cylinders-2m:15", "corridor"];

/// Evaluations per (controller, arena) cell.
const EVALUATIONS: u32 = 1000;

/// Control steps of each recorded trajectory, and how often a pose is kept.
const TRAJECTORY_STEPS: usize = 1000;
const TRAJECTORY_EVERY: usize = 10;

/// Largest distance, metres (and angle, radians), between a recorded pose
/// and today's over the first [`PREDICTABLE_STEPS`] steps.
const TRAJECTORY_BOUND: f64 = 1e-9;

/// Steps over which rounding stays below [`TRAJECTORY_BOUND`] in every
/// arena of the fixture (measured: 5e-11 at most by step 300).
const PREDICTABLE_STEPS: usize = 300;

/// How much larger than a 1e-15 m nudge's effect today's difference from the
/// recording may grow over 1,000 steps (or up to [`LATE_BOUND`]).
const CHAOS_FACTOR: f64 = 1000.0;

/// Past [`PREDICTABLE_STEPS`], a difference of a micrometre passes whatever
/// a nudge does (in the corridor robots forget a nudge that rounding in
/// every step keeps renewing).
const LATE_BOUND: f64 = 1e-6;

/// Largest difference between the recorded mean fitness of a cell and
/// today's: a tenth of the smallest sd over runs the studies report (0.02).
const MEAN_BOUND: f64 = 0.002;

/// The level of each cell's Kolmogorov-Smirnov test: 5 % over the nine
/// cells (Bonferroni). A world that only rounds differently decorrelates
/// every noisy trajectory from the recorded one, so each cell's p is then
/// uniform in (0, 1), and nine tests at 5 % each would fail a faithful world
/// 37 % of the time. The IR scan's faces met it: brait20 in the corridor
/// gave D = 0.061, p = 0.046 against the recording (means 0.1660 and
/// 0.1671), while the faces' world against the boxes' on the same seeds
/// gave p = 0.57, 0.14 and 0.60 for three sets of 1,000 evaluations
/// (means within 0.0007).
const KS_LEVEL: f64 = 0.05 / 9.0;

/// What the fixture records.
#[derive(Serialize, Deserialize, Debug)]
struct Fixture {
    /// How it was made (commit and command), for a reader.
    made: String,
    /// The controllers' parameters, by controller name: learnt ones are
    /// fixed here so that the fixture does not depend on learning.
    controllers: BTreeMap<String, Vec<f64>>,
    /// Per "controller/arena": the fitness of each evaluation.
    samples: BTreeMap<String, Vec<f64>>,
    /// Per arena: the potential field's poses, every [`TRAJECTORY_EVERY`]
    /// steps, robot by robot, as (x, y, theta).
    trajectories: BTreeMap<String, Vec<[f64; 3]>>,
}

fn fixture_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/world-model.json")
}

fn writing() -> bool {
    std::env::var_os("SWARM_WRITE_FIXTURES").is_some()
}

fn read_fixture() -> Fixture {
    let text = std::fs::read_to_string(fixture_path()).expect("read tests/fixtures/world-model.json");
    serde_json::from_str(&text).expect("parse the world-model fixture")
}

/// The experiment a cell evaluates: `controller` on 4 robots in `arena`,
/// 30 s evaluations scored with equation 4.1.
fn experiment(controller: &str, arena: &str) -> Experiment {
    let text = format!(
        r#"name = "world-model"
seed = 1
robots = 4

[arena]
environment = "{arena}"
evaluation-seconds = 30.0

[learning]
controller = "{controller}"
metric = "obstacle-avoidance"
team = "heterogeneous"

[learning.optimizer.pso]
population = 8
iterations = 1

[learning.optimizer.algorithm]
kind = "pbest"
"#
    );
    Experiment::from_toml(&text, "world-model").expect("a valid experiment")
}

/// The fitness of `EVALUATIONS` evaluations of `params` in `arena`.
fn samples(controller: &str, params: &[f64], arena: &str) -> Vec<f64> {
    let exp = experiment(controller, arena);
    engine::evaluate::evaluate(&exp, params, EVALUATIONS, 0, &mut Quiet).expect("evaluate").samples
}

/// The potential field's poses in `arena`, every `TRAJECTORY_EVERY` steps;
/// with `nudge`, every robot starts 1e-15 m to the right of where it would.
fn trajectory(arena: &str, nudge: bool) -> Vec<[f64; 3]> {
    let env = Environment::preset(arena).expect("a preset arena");
    let mut world = World::new(WorldConfig::new(env, 4), 7).expect("a world");
    for robot in (0..4).filter(|_| nudge) {
        let mut pose = world.truth().robots[robot].pose;
        pose.x += 1e-15;
        world.teleport(robot, pose);
    }
    let mut controllers: Vec<_> =
        (0..4).map(|_| ControllerKind::PotentialField.build(&PotentialField::TUNED).expect("a controller")).collect();
    let mut poses = Vec::new();
    for step in 1..=TRAJECTORY_STEPS {
        engine::simulate::run(&mut world, &mut controllers, 1, &mut []);
        if step.is_multiple_of(TRAJECTORY_EVERY) {
            poses.extend(world.truth().robots.iter().map(|r| [r.pose.x, r.pose.y, r.pose.theta]));
        }
    }
    poses
}

/// The largest coordinate difference between two sets of 4 poses.
fn difference(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    a.iter().zip(b).map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn a_fixed_controller_drives_the_recorded_trajectories() {
    if writing() {
        return; // the fitness test below writes the whole fixture
    }
    let fixture = read_fixture();
    for arena in ARENAS {
        let recorded = &fixture.trajectories[arena];
        let today = trajectory(arena, false);
        let nudged = trajectory(arena, true);
        assert_eq!(today.len(), recorded.len(), "{arena}: poses recorded");
        for (k, ((now, then), near)) in today.chunks(4).zip(recorded.chunks(4)).zip(nudged.chunks(4)).enumerate() {
            let step = (k + 1) * TRAJECTORY_EVERY;
            let (d, chaos) = (difference(now, then), difference(now, near));
            if step.is_multiple_of(100) {
                eprintln!("{arena}, step {step}: {d:.1e} from the recording, {chaos:.1e} from a nudged world");
            }
            if step <= PREDICTABLE_STEPS {
                assert!(d <= TRAJECTORY_BOUND, "{arena}: step {step} moved by {d:e} from the recorded trajectory");
            }
            assert!(
                d <= LATE_BOUND.max(CHAOS_FACTOR * chaos),
                "{arena}: step {step} moved by {d:e} from the recorded trajectory, where a 1e-15 m nudge moves it by {chaos:e}"
            );
        }
        // The robots did move: a trajectory that stands still proves nothing.
        let moved = difference(&today[..4], &today[today.len() - 4..]);
        assert!(moved > 0.1, "{arena}: the robots moved only {moved}");
    }
}

#[test]
fn fitness_distributions_match_the_recorded_ones() {
    let recorded = (!writing()).then(read_fixture);
    let controllers: BTreeMap<String, Vec<f64>> = match &recorded {
        Some(f) => f.controllers.clone(),
        None => {
            // The learnt parameters are kept from the fixture being replaced.
            let mut c = read_fixture().controllers;
            c.insert("potential-field".into(), PotentialField::TUNED.to_vec());
            c
        }
    };
    assert_eq!(controllers.len(), 3, "brait20, ann24 and the potential field");
    let mut all = BTreeMap::new();
    for (controller, params) in &controllers {
        for arena in ARENAS {
            let key = format!("{controller}/{arena}");
            let today = samples(controller, params, arena);
            assert_eq!(today.len(), EVALUATIONS as usize);
            if let Some(f) = &recorded {
                let before = &f.samples[&key];
                let ks = ks_two_sample(&today, before);
                let (m0, m1) = (mean(before), mean(&today));
                eprintln!("{key}: mean {m0:.4} recorded, {m1:.4} today; KS D = {:.4}, p = {:.3}", ks.d, ks.p);
                assert!(ks.p > KS_LEVEL, "{key}: fitness distribution changed (KS D = {}, p = {})", ks.d, ks.p);
                assert!((m0 - m1).abs() <= MEAN_BOUND, "{key}: mean fitness moved from {m0} to {m1}");
            }
            all.insert(key, today);
        }
    }
    if writing() {
        let fixture = Fixture {
            made: std::env::var("SWARM_FIXTURE_NOTE").unwrap_or_else(|_| "recorded by world_model.rs".into()),
            controllers,
            samples: all,
            trajectories: ARENAS.iter().map(|a| (a.to_string(), trajectory(a, false))).collect(),
        };
        std::fs::write(fixture_path(), serde_json::to_string(&fixture).expect("json") + "\n").expect("write fixture");
    }
}

/// The distribution test has the power to see a world that plays
/// differently: ann24 among the cylinders with the wheels' noise and slip
/// switched off (D = 0.23, p = 5e-23 when this was written). Its
/// power is bounded by the spread of one evaluation, which placement
/// dominates; when this was written these were not told apart at
/// [`KS_LEVEL`]: ideal motors for the same ann24 (D = 0.072, p = 0.011),
/// half the torque for the potential field (D = 0.059, p = 0.059), and, with
/// 10 s evaluations of another ann24, three times the IR noise (D = 0.044),
/// three times the slip (D = 0.022) or 20 % less torque (D = 0.036).
#[test]
fn a_world_without_wheel_noise_is_told_apart() {
    if writing() {
        return;
    }
    let fixture = read_fixture();
    let (controller, arena) = ("ann24", "cylinders-2m:15");
    let mut exp = experiment(controller, arena);
    exp.arena.noise.wheel_speed = 0.0;
    exp.arena.noise.wheel_slip = 0.0;
    let params = &fixture.controllers[controller];
    let changed = engine::evaluate::evaluate(&exp, params, EVALUATIONS, 0, &mut Quiet).expect("evaluate").samples;
    let ks = ks_two_sample(&changed, &fixture.samples[&format!("{controller}/{arena}")]);
    assert!(ks.p < KS_LEVEL, "a world without wheel noise went unseen: KS D = {}, p = {}", ks.d, ks.p);
}
