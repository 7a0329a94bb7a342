//! Learning works and what it learns is physical: table-5.2-like ann24 runs
//! (in process) beat their initial swarm, and their best controllers,
//! replayed as `swarm sim --weights` replays them, travel rather than
//! vibrate (the exploit the motor dynamics and measured wheel speeds
//! closed, issue "Wheels that cannot teleport").

use agent::controllers::Controller;
use arena::{World, WorldConfig};
use engine::experiment::Experiment;
use engine::inprocess::Quiet;
use engine::{evaluate, simulate};
use study::behaviour::{Behaviour, Tracks};
use study::statistics::{mann_whitney, median};

const SEEDS: [u64; 6] = [1, 2, 3, 4, 5, 6];
/// Most steps on which a learnt controller that travels may flip a wheel
/// command's sign: ann24 reverses between obstacles (thesis figure 7.11),
/// on 4-15 % of steps in these runs, while the exploit vibrates in place,
/// flipping on 99-100 % of steps (fig-7.10-hypotheses, ideal motors).
const TRAVELLER_FLIPS: f64 = 0.25;

/// Evaluations of each candidate for its ground truth.
const TRUTH_EVALUATIONS: u32 = 8;

/// Table 5.2 (ann24, eq 4.1, 1 x 1 m, PSO pbest) with a smaller budget:
/// 24 particles as in the thesis, 20 iterations instead of 30.
fn experiment(robots: usize, seed: u64) -> Experiment {
    let mut exp = Experiment::preset("table-5.2").unwrap();
    exp.robots = robots;
    exp.seed = seed;
    exp.learning.optimizer.pso.iterations = Some(20);
    exp.validate().unwrap();
    exp
}

/// The best candidate's behaviour when every robot of a 1 x 1 m arena runs
/// it for 60 s (what `swarm sim --arena square-1m --weights best.json`
/// does).
fn replay(exp: &Experiment, params: &[f64], seed: u64) -> Behaviour {
    let config: WorldConfig = exp.arena.world_config(exp.robots).unwrap();
    let step = config.step_seconds;
    let mut world = World::new(config, seed).unwrap();
    let mut controllers: Vec<Box<dyn Controller>> =
        (0..exp.robots).map(|_| exp.learning.controller.build(params).unwrap()).collect();
    let mut tracks = Tracks::default();
    simulate::run(&mut world, &mut controllers, (60.0 / step) as u64, &mut [&mut tracks]);
    tracks.behaviour(step)
}

fn learns_a_physical_behaviour(robots: usize) {
    let (mut initial, mut last) = (Vec::new(), Vec::new());
    let mut best: Option<(f64, Behaviour)> = None;
    let mut travellers = 0;
    let mut behaviours = Vec::new();
    for seed in SEEDS {
        let exp = experiment(robots, seed);
        let outcome = engine::run_in_process(&exp, &mut Quiet).unwrap();
        let first = &outcome.history.first().unwrap().best.params;
        let end = &outcome.history.last().unwrap().best.params;
        let truth =
            |params: &[f64], salt| evaluate::evaluate(&exp, params, TRUTH_EVALUATIONS, salt, &mut Quiet).unwrap();
        initial.push(truth(first, 0).mean());
        let final_truth = truth(end, 1).mean();
        last.push(final_truth);
        let b = replay(&exp, end, seed);
        eprintln!("{robots} robots, seed {seed}: initial {:.3} final {final_truth:.3}, {b:?}", initial.last().unwrap());
        if b.travelling > 0.5 && b.sign_changes < TRAVELLER_FLIPS {
            travellers += 1;
        }
        if best.is_none_or(|(f, _)| final_truth > f) {
            best = Some((final_truth, b));
        }
        behaviours.push(b);
    }
    let test = mann_whitney(&last, &initial);
    assert!(test.p_greater < 0.05, "{robots} robots: final {last:?} does not beat initial {initial:?}: {test:?}");
    // The exploit is a controller that scores by vibrating in place: it
    // does not travel. The best controller must travel; reversing its
    // wheels now and then (ann24's back and forth between obstacles, thesis
    // figure 7.11) is behaviour, not the exploit, so the flips are checked
    // on the learnt controllers as a group (all but one travel without
    // flipping, and so does the median), not on the one that happens to
    // score best over 8 evaluations.
    let (fitness, b) = best.unwrap();
    assert!(b.travelling > 0.5, "the best controller ({fitness:.3}) travels in only {} of 1 s windows", b.travelling);
    let flips: Vec<f64> = behaviours.iter().map(|b| b.sign_changes).collect();
    let median = median(&flips).expect("a controller per seed");
    assert!(median < 0.1, "the median learnt controller flips its commands on {median} of steps: {flips:?}");
    assert!(travellers + 1 >= SEEDS.len(), "only {travellers} of {} learnt controllers travel", SEEDS.len());
}

#[test]
fn one_robot_learns_to_travel() {
    learns_a_physical_behaviour(1);
}

#[test]
fn four_robots_learn_to_travel() {
    learns_a_physical_behaviour(4);
}
