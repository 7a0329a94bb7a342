//! End to end, as processes: an arena and four agents learn obstacle
//! avoidance over Zenoh, and what they learn is measurably better than what
//! they started from.

mod support;

use std::time::Duration;

use agent::optim::{Group, IterationRecord};
use engine::evaluate::evaluate;
use engine::inprocess::{self, Observer, Quiet, RoundSummary};
use engine::rundir::Weights;
use study::statistics::{MannWhitney, mann_whitney};
use support::runs::{Mode, TempDir, experiment, swarm_run};

/// Router port of this test (each test has its own, so tests run in parallel).
const PORT: u16 = 17801;

/// Evaluations of the final best, and at least as many of the initial swarm
/// together. Both sides use the same evaluation seed, so they meet the same
/// arena layouts.
const EVALUATIONS: u32 = 24;

/// Keeps the first iteration's record of an in-process run.
struct FirstIteration(Option<IterationRecord>);

impl Observer for FirstIteration {
    fn round(&mut self, s: &RoundSummary<'_>) -> bool {
        if self.0.is_none() {
            self.0 = s.history.first().cloned();
        }
        true
    }
}

/// The claim: the final best of a distributed learning run ranks above the
/// initial swarm (every particle's starting controller) at p < 0.05 in a
/// one-sided Mann-Whitney U test (24 a posteriori evaluations of the final
/// best against 2 of each of the 16 initial particles, all on the same
/// evaluation layouts), and its mean fitness is clearly (0.2) higher.
///
/// Why the initial swarm and not the best of iteration 0: in the 1 m square
/// with 8 s evaluations the metric plateaus near 0.7, and on some seeds
/// (7 and 8 of 1..10 with this setting) a lucky initial particle already
/// sits there, so "final best > iteration-0 best" is not a reliable
/// statement, while "learning turned a random swarm (~0.2) into a good
/// controller (~0.65)" held at p < 1e-6 on all ten seeds checked
/// (16 particles, 15 iterations of PSO pbest). The iteration-0 best is
/// still reported, and checked to be one of the initial swarm's particles.
///
/// About 15 s distributed on two busy cores in the dev profile.
#[test]
fn distributed_swarm_learns_obstacle_avoidance() {
    let dir = TempDir::new("learning");
    let exp = experiment("quick", "test-learning", |e| {
        e.seed = 3;
        e.learning.optimizer.pso.population = 16;
        e.learning.optimizer.pso.iterations = Some(15);
        e.arena.evaluation_seconds = 8.0;
        e.evaluation.final_evaluations = 10;
    });
    let run = swarm_run(&exp, Mode::Distributed { port: PORT }, dir.path(), Duration::from_secs(120));
    assert_eq!(run.summary["mode"], "distributed");
    assert_eq!(run.iterations(), 15, "the run did every iteration");

    // The final best, as the distributed run wrote it.
    let best = Weights::load(&run.dir.join("best.json")).unwrap_or_else(|e| panic!("{e}"));

    // The initial swarm: every particle's first position, as the optimiser
    // draws it from the run's seed (a single group holding all particles
    // draws the same positions as the robots' groups do).
    let swarm = Group::new(&exp.learning.optimizer(), exp.seed, 0, 1).expect("valid optimiser");
    let initial: Vec<Vec<f64>> = swarm.requests().into_iter().map(|r| r.params).collect();
    assert_eq!(initial.len(), 16, "one first position per particle");

    // Tie the distributed run to this reading of the initial swarm: the best
    // of its iteration 0 (replayed in process) is one of these particles,
    // and is the one the distributed history names.
    let mut first = FirstIteration(None);
    inprocess::run(&exp, &mut first).expect("in-process replay");
    let first = first.0.expect("iteration 0 recorded");
    assert!(initial.contains(&first.best.params), "the best of iteration 0 is an initial particle");
    assert_eq!(run.history_value(0, "best_particle"), first.best.id.particle.to_string());
    assert_eq!(run.history_value(0, "best_serial"), "0");

    let learnt = evaluate(&exp, &best.params, EVALUATIONS, 7, &mut Quiet).expect("evaluation");
    let per_particle = EVALUATIONS.div_ceil(initial.len() as u32).max(1);
    let mut baseline = Vec::new();
    for params in &initial {
        baseline.extend(evaluate(&exp, params, per_particle, 7, &mut Quiet).expect("evaluation").samples);
    }
    let iteration0 = evaluate(&exp, &first.best.params, EVALUATIONS, 7, &mut Quiet).expect("evaluation");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let MannWhitney { u, p_greater: p, exact, .. } = mann_whitney(&learnt.samples, &baseline);
    eprintln!(
        "learning: final best {:.3} +- {:.3} ({} evaluations), initial swarm {:.3} ({} evaluations), best of \
         iteration 0 {:.3}; Mann-Whitney U = {u}, one-sided p = {p:.2e} ({}); run took {:.1} s",
        learnt.mean(),
        learnt.std_dev(),
        learnt.samples.len(),
        mean(&baseline),
        baseline.len(),
        iteration0.mean(),
        if exact { "exact" } else { "normal approximation" },
        run.elapsed.as_secs_f64()
    );
    assert!(p < 0.05, "the final best does not rank above the initial swarm: U = {u}, p = {p}");
    assert!(
        learnt.mean() > mean(&baseline) + 0.2,
        "the final best ({:.3}) is not clearly above the initial swarm ({:.3})",
        learnt.mean(),
        mean(&baseline)
    );
    // The launcher's own a posteriori evaluation agrees with ours.
    let measured = run.final_best()["evaluated_mean"].as_f64().expect("evaluated_mean");
    assert!(
        measured > mean(&baseline) + 0.2,
        "summary.json's evaluated mean {measured} is not above the initial swarm"
    );
}
