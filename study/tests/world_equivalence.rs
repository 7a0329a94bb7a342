//! The simulated world's statistics stay what they were when its fixture
//! was written: speed work on the arena may change floating-point rounding,
//! and with it every trajectory after a few contacts, but not the
//! distribution of a controller's fitness.
//!
//! Three controllers (a learnt brait20, a learnt ann24, the potential field
//! with its tuned gains) in three arenas (the empty 1 x 1 m square, 15
//! cylinders in 2 x 2 m, the corridor), 4 robots, 1,000 evaluations of 10 s
//! each, scored with the obstacle-avoidance metric (eq 4.1) as a run's
//! a posteriori evaluations are (`engine::evaluate`). Each cell's samples
//! are compared with the fixture's by the two-sample Kolmogorov-Smirnov
//! test. Decision: the 5 % level is family-wise over the nine cells
//! (Bonferroni, p > 0.05 / 9 per cell), so that a faithful world fails the
//! suite with probability 5 %, not the 37 % of nine tests at 5 % each; the
//! test is deterministic (fixed seeds), so a given build either passes or
//! fails, every time.
//!
//! The fixture (`fixtures/world-equivalence.json`) holds the controllers'
//! parameters and each cell's samples. It was written at commit dba9f01
//! (before the arena's rounding-changing speed work) with
//! `cargo test --release -p study --test world_equivalence -- --ignored write_the_fixture`,
//! which overwrites it: write it again only when the model is meant to
//! change, and say so in the commit.

use std::collections::BTreeMap;
use std::path::PathBuf;

use engine::experiment::Experiment;
use engine::observe::Quiet;
use serde::{Deserialize, Serialize};
use study::statistics::ks_two_sample;

const ARENAS: [&str; 3] = ["square-1m", "cylinders-2m:15", "corridor"];
const CONTROLLERS: [&str; 3] = ["brait20", "ann24", "potential-field"];
const EVALUATIONS: u32 = 1000;
const CELLS: f64 = (ARENAS.len() * CONTROLLERS.len()) as f64;

#[derive(Serialize, Deserialize)]
struct Fixture {
    /// Which build wrote the samples, and how.
    written: String,
    /// The parameters of each controller.
    params: BTreeMap<String, Vec<f64>>,
    /// "controller in arena" to its samples, evaluation by evaluation.
    samples: BTreeMap<String, Vec<f64>>,
}

fn fixture_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/world-equivalence.json")
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(fixture_path()).expect("read the fixture");
    serde_json::from_str(&text).expect("parse the fixture")
}

fn experiment(arena: &str, controller: &str) -> Experiment {
    let text = format!(
        "name = \"world-equivalence\"\nseed = 1\nrobots = 4\n\n[arena]\nenvironment = \"{arena}\"\n\
         evaluation-seconds = 10.0\n\n[learning]\ncontroller = \"{controller}\"\nmetric = \"obstacle-avoidance\"\n"
    );
    Experiment::from_toml(&text, "world-equivalence").expect("a valid experiment")
}

fn samples(arena: &str, controller: &str, params: &[f64]) -> Vec<f64> {
    samples_in(&experiment(arena, controller), params)
}

fn samples_in(exp: &Experiment, params: &[f64]) -> Vec<f64> {
    engine::evaluate::evaluate(exp, params, EVALUATIONS, 0, &mut Quiet).expect("evaluations").samples
}

fn key(arena: &str, controller: &str) -> String {
    format!("{controller} in {arena}")
}

/// The cell's samples today against the fixture's.
fn check(arena: &str, controller: &str) {
    let fixture = fixture();
    let expected = &fixture.samples[&key(arena, controller)];
    let now = samples(arena, controller, &fixture.params[controller]);
    assert_eq!(now.len(), expected.len());
    let ks = ks_two_sample(&now, expected);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let level = 0.05 / CELLS;
    assert!(
        ks.p > level,
        "{} drifted: Kolmogorov-Smirnov D = {:.4}, p = {:.2e} (level {level:.4}); means {:.4} now against {:.4}",
        key(arena, controller),
        ks.d,
        ks.p,
        mean(&now),
        mean(expected)
    );
}

#[test]
fn brait20_in_the_empty_square() {
    check(ARENAS[0], CONTROLLERS[0]);
}

#[test]
fn brait20_among_cylinders() {
    check(ARENAS[1], CONTROLLERS[0]);
}

#[test]
fn brait20_in_the_corridor() {
    check(ARENAS[2], CONTROLLERS[0]);
}

#[test]
fn ann24_in_the_empty_square() {
    check(ARENAS[0], CONTROLLERS[1]);
}

#[test]
fn ann24_among_cylinders() {
    check(ARENAS[1], CONTROLLERS[1]);
}

#[test]
fn ann24_in_the_corridor() {
    check(ARENAS[2], CONTROLLERS[1]);
}

#[test]
fn the_potential_field_in_the_empty_square() {
    check(ARENAS[0], CONTROLLERS[2]);
}

#[test]
fn the_potential_field_among_cylinders() {
    check(ARENAS[1], CONTROLLERS[2]);
}

#[test]
fn the_potential_field_in_the_corridor() {
    check(ARENAS[2], CONTROLLERS[2]);
}

/// The test can fail: a world whose wheels have half the Khepera III's
/// torque is told apart (D = 0.10, p = 4e-5 when this was written). Its
/// power is limited by the spread of one evaluation, which placement
/// dominates: IR noise three times the measured one (D = 0.044), slip three
/// times (D = 0.022) or 20 % less torque (D = 0.036) pass among cylinders
/// with ann24. What it guards against is a world that plays differently,
/// not a few percent on one noise source.
#[test]
fn a_changed_world_is_told_apart() {
    let fixture = fixture();
    let (arena, controller) = (ARENAS[1], CONTROLLERS[1]);
    let expected = &fixture.samples[&key(arena, controller)];
    let mut exp = experiment(arena, controller);
    exp.arena.motors.max_torque *= 0.5;
    let now = samples_in(&exp, &fixture.params[controller]);
    let ks = ks_two_sample(&now, expected);
    assert!(ks.p < 0.05 / CELLS, "half the torque went unseen: D = {:.4}, p = {:.3}", ks.d, ks.p);
}

/// Writes the fixture from this build (see the module's doc).
#[test]
#[ignore = "writes the fixture: run by hand when the model is meant to change"]
fn write_the_fixture() {
    let old = fixture();
    let mut samples_of = BTreeMap::new();
    for arena in ARENAS {
        for controller in CONTROLLERS {
            samples_of.insert(key(arena, controller), samples(arena, controller, &old.params[controller]));
        }
    }
    let new = Fixture { written: old.written, params: old.params, samples: samples_of };
    std::fs::write(fixture_path(), serde_json::to_string(&new).expect("serialise") + "\n").expect("write the fixture");
}
