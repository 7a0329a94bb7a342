//! Flocking as the thesis ran it (chapter 9), in process: the four-fold
//! evaluation (section 9.1.1, `[learning] repeats-per-sample`) and the test
//! of a heterogeneous solution with its group under the global metric
//! (section 9.1.3, `[evaluation] test = "group"`). The distributed runs of
//! the same presets are in `equivalence.rs`.

mod support;

use std::collections::BTreeMap;

use agent::session::Team;
use engine::evaluate::{self, FINAL_SALT};
use engine::experiment::FinalTest;
use engine::inprocess::{self, Observer, Quiet, RoundSummary};
use engine::shutdown::Shutdown;
use fitness::MetricKind;
use protocol::{CandidateId, RobotId, Stats};
use support::runs::experiment;

/// Every evaluation the robots reported, round by round: (round, robot,
/// candidate, fitness).
#[derive(Default)]
struct Reports(Vec<(u64, RobotId, CandidateId, f64)>);

impl Observer for Reports {
    fn round(&mut self, s: &RoundSummary<'_>) -> bool {
        for r in s.reports {
            if let Some(e) = r.evaluation {
                self.0.push((s.round, r.robot, e.candidate, e.fitness));
            }
        }
        true
    }
}

impl Reports {
    /// Each candidate's evaluations in round order, as one robot reported
    /// them (a homogeneous team's followers all report the round's value).
    fn by_candidate(&self, robot: Option<RobotId>) -> BTreeMap<CandidateId, Vec<(u64, f64)>> {
        let mut out: BTreeMap<CandidateId, Vec<(u64, f64)>> = BTreeMap::new();
        for &(round, _, c, f) in self.0.iter().filter(|(_, r, _, _)| robot.is_none_or(|x| x == *r)) {
            out.entry(c).or_default().push((round, f));
        }
        out
    }
}

/// Table 9.1's homogeneous flocking, shortened: 8 particles, 15 iterations
/// of 3 s evaluations, four per sample.
fn homogeneous(repeats: u32) -> engine::Experiment {
    experiment("table-9.1-homogeneous", "test-four-fold", |e| {
        e.seed = 11;
        e.arena.evaluation_seconds = 3.0;
        e.learning.optimizer.pso.population = 8;
        e.learning.optimizer.pso.iterations = Some(15);
        e.learning.repeats_per_sample = repeats;
        e.evaluation.final_evaluations = 2;
    })
}

/// A sample is the mean of its four evaluations: the optimiser's statistics
/// of every best it believed in are those of the means of the candidate's
/// consecutive groups of four reported rounds; the rounds of a sample are
/// consecutive; and the run plays four times the rounds of a one-fold run.
/// And the variance shrinks as it should: the spread of a candidate's
/// four-fold samples is a quarter of that of its single evaluations (both
/// measured on the same candidates: the personal bests pbest re-evaluates,
/// after the sample that made them personal bests), because each repeat is
/// re-placed.
#[test]
fn a_four_fold_sample_is_the_mean_of_four_re_placed_evaluations() {
    let exp = homogeneous(4);
    assert_eq!(exp.learning.team, Team::Homogeneous);
    let mut reports = Reports::default();
    let outcome = inprocess::run(&exp, &mut reports).expect("run");
    let single = inprocess::run(&homogeneous(1), &mut Quiet).expect("one-fold run");
    // pbest: 8 particles x (2 x 15 - 1) samples, four rounds each.
    assert_eq!(single.rounds, 8 * 29);
    assert_eq!(outcome.rounds, 4 * 8 * 29);
    assert_eq!(exp.budget().evaluations, 4 * single.history.last().unwrap().evaluations);

    let by_candidate = reports.by_candidate(Some(0));
    let mut samples: BTreeMap<CandidateId, Vec<f64>> = BTreeMap::new();
    let (mut within, mut within_df) = (0.0, 0u64);
    for (candidate, rounds) in &by_candidate {
        assert_eq!(rounds.len() % 4, 0, "candidate {candidate:?} has a partial sample: {rounds:?}");
        for chunk in rounds.chunks(4) {
            assert!(
                chunk.windows(2).all(|w| w[1].0 == w[0].0 + 1),
                "the repeats of a sample of {candidate:?} are not consecutive rounds: {chunk:?}"
            );
            let values: Vec<f64> = chunk.iter().map(|(_, f)| *f).collect();
            let s = Stats::from_samples(&values);
            within += s.m2;
            within_df += 3;
            samples.entry(*candidate).or_default().push(s.mean);
        }
    }
    for record in &outcome.history {
        let best = &record.best;
        let means = &samples[&best.id];
        // The best as believed at this iteration has its first samples.
        let told = Stats::from_samples(&means[..best.stats.count as usize]);
        assert!((told.mean - best.stats.mean).abs() < 1e-12, "iteration {}: {told:?} vs {:?}", record.iteration, best);
        assert!((told.m2 - best.stats.m2).abs() < 1e-12, "iteration {}: {told:?} vs {:?}", record.iteration, best);
    }

    // A personal best's first sample is why it was chosen (it beat the
    // old one), so it is biased upwards; its re-evaluations are not.
    let (mut between, mut between_df) = (0.0, 0u64);
    for means in samples.values().map(|m| &m[1.min(m.len())..]).filter(|m| m.len() >= 2) {
        between += Stats::from_samples(means).m2;
        between_df += means.len() as u64 - 1;
    }
    assert!(between_df >= 10, "too few re-sampled candidates: {between_df} degrees of freedom");
    let single_variance = within / within_df as f64;
    let sample_variance = between / between_df as f64;
    let ratio = sample_variance / single_variance;
    eprintln!(
        "single evaluation variance {single_variance:.5} ({within_df} df), four-fold sample variance \
         {sample_variance:.5} ({between_df} df): ratio {ratio:.3} (expected 0.25)"
    );
    assert!((0.13..0.4).contains(&ratio), "a four-fold sample's variance is {ratio} of an evaluation's, not 1/4");
}

/// Table 9.1's heterogeneous flocking, shortened: 8 particles (two per
/// robot), 3 iterations of 3 s evaluations, two per sample.
fn heterogeneous() -> engine::Experiment {
    experiment("table-9.1-heterogeneous", "test-group", |e| {
        e.seed = 4;
        e.arena.evaluation_seconds = 3.0;
        e.learning.optimizer.pso.population = 8;
        e.learning.optimizer.pso.iterations = Some(3);
        e.learning.repeats_per_sample = 2;
        e.evaluation.final_evaluations = 3;
        e.evaluation.test_seconds = Some(4.0);
    })
}

/// The heterogeneous test runs the group's own particles (particle p lives
/// on robot p mod N_rob; a group is a rank p / N_rob): the final test puts the best particle's group on the robots that learnt it
/// (each member its personal best, the best the final best), scores it
/// with the global metric for test-seconds, and the copy test is the final
/// best on every robot under the local metric, as before.
#[test]
fn the_heterogeneous_test_runs_the_groups_own_particles() {
    let exp = heterogeneous();
    assert_eq!(exp.evaluation.test, FinalTest::Group);
    let robots = exp.robots as u32;
    let mut reports = Reports::default();
    let outcome = inprocess::run(&exp, &mut reports).expect("run");
    let mut ranks: BTreeMap<u64, Vec<u32>> = BTreeMap::new();
    for &(round, robot, candidate, _) in &reports.0 {
        assert_eq!(candidate.particle % robots, robot as u32, "particle p lives on robot p mod N");
        ranks.entry(round).or_default().push(candidate.particle / robots);
    }
    // The thesis' robots evaluate their k-th particles together; ours run
    // each particle as soon as its ring neighbours allow, so a rank's
    // members share most rounds but not all (what lineup's doc says).
    let together = ranks.values().filter(|r| r.len() == exp.robots && r.iter().all(|&x| x == r[0])).count();
    eprintln!("{together} of {} rounds evaluated one rank's particles together", ranks.len());
    assert!(together > 0, "no round evaluated one rank's particles together");

    let post = evaluate::a_posteriori(&exp, &outcome.history, &outcome.pool, &mut Quiet, &Shutdown::new(), |_| {})
        .expect("a posteriori");
    let (best, truth) = post.final_best.clone().expect("a final best");
    let rank = best.id.particle / robots;
    let group = evaluate::group_of(&exp, &best).expect("a group");
    assert_eq!(group, (0..robots).map(|r| rank * robots + r).collect::<Vec<_>>());
    assert_eq!(post.lineup.len(), exp.robots);
    for (robot, params) in post.lineup.iter().enumerate() {
        let particle = group[robot];
        let expected = if particle == best.id.particle {
            best.params.clone()
        } else {
            let state = outcome.pool.iter().find(|s| s.particle == particle).expect("every particle's final state");
            state.best.as_ref().expect("a personal best").params.clone()
        };
        assert_eq!(params, &expected, "robot {robot} runs particle {particle}'s personal best");
    }
    assert!(post.lineup.iter().any(|p| p != &best.params), "the group is not the best copied");

    // Scored with the global metric (flocking-global-1), for 4 s.
    let mut global = exp.clone();
    global.learning.metric = MetricKind::FlockingGlobal1;
    global.arena.evaluation_seconds = 4.0;
    let again = evaluate::evaluate_lineup(&global, &post.lineup, 3, FINAL_SALT, &mut Quiet).expect("global");
    assert_eq!(again.samples, truth.samples);
    let mut local = global.clone();
    local.learning.metric = exp.learning.metric;
    let locally = evaluate::evaluate_lineup(&local, &post.lineup, 3, FINAL_SALT, &mut Quiet).expect("local");
    assert_ne!(locally.samples, truth.samples, "the group test is not scored with the local metric");

    // The copy test: the final best on every robot, the local metric.
    let mut copy = exp.clone();
    copy.evaluation.test = FinalTest::Copy;
    copy.evaluation.test_seconds = None;
    let post = evaluate::a_posteriori(&copy, &outcome.history, &outcome.pool, &mut Quiet, &Shutdown::new(), |_| {})
        .expect("a posteriori");
    assert!(post.lineup.iter().all(|p| p == &best.params));
    let (_, copied) = post.final_best.expect("a final best");
    assert_eq!(copied, evaluate::evaluate(&copy, &best.params, 3, FINAL_SALT, &mut Quiet).expect("copy"));

    // A homogeneous team's group is its best on every robot.
    let hom = homogeneous(1);
    assert_eq!(hom.evaluation.test, FinalTest::Group);
    assert_eq!(evaluate::lineup(&hom, &best, &outcome.pool), vec![best.params.clone(); hom.robots]);
}

/// The group test needs a metric with a global form, and groups of
/// particles; the options are refused with their values otherwise.
#[test]
fn the_group_test_and_its_options_are_checked() {
    let mut e = experiment("quick", "test-group-refused", |_| {});
    e.evaluation.test = FinalTest::Group;
    let err = e.validate().unwrap_err().to_string();
    assert!(err.contains("group") && err.contains("obstacle-avoidance"), "{err}");
    let mut e = heterogeneous();
    e.evaluation.test_seconds = Some(-1.0);
    let err = e.validate().unwrap_err().to_string();
    assert!(err.contains("test-seconds is -1"), "{err}");
    let mut e = heterogeneous();
    e.learning.repeats_per_sample = 0;
    let err = e.validate().unwrap_err().to_string();
    assert!(err.contains("repeats-per-sample is 0"), "{err}");
    // The budget counts every repeat: a quarter of the thesis' time without them.
    let four = engine::Experiment::preset("table-9.1-heterogeneous").unwrap();
    let mut one = four.clone();
    one.learning.repeats_per_sample = 1;
    assert_eq!(four.budget().evaluations, 4 * one.budget().evaluations);
    assert_eq!(four.budget().wall_clock_time, 4.0 * one.budget().wall_clock_time);
}

/// Every round's global metric, and who ran which candidate in it.
#[derive(Default)]
struct Globals(Vec<(u64, Option<f64>, Vec<CandidateId>)>);

impl Observer for Globals {
    fn round(&mut self, s: &RoundSummary<'_>) -> bool {
        let candidates = s.reports.iter().filter_map(|r| r.evaluation.map(|e| e.candidate)).collect();
        self.0.push((s.round, s.end.global_fitness, candidates));
        true
    }
}

/// Figures 9.3b and 9.11b: heterogeneous learning with the local metric is
/// also measured with the global one. The arena measures the global form
/// of the local metric every round, and each record's best gets the mean
/// of the global values of the rounds its candidate ran in; a metric with
/// no global form (obstacle avoidance) gets none.
#[test]
fn heterogeneous_learning_is_also_measured_with_the_global_metric() {
    let exp = heterogeneous();
    let mut rounds = Globals::default();
    let outcome = inprocess::run(&exp, &mut rounds).expect("run");
    assert!(rounds.0.iter().all(|(_, g, _)| g.is_some()), "the arena measured the global metric every round");
    assert_eq!(outcome.global.len(), outcome.history.len());
    for (r, global) in outcome.history.iter().zip(&outcome.global) {
        let values: Vec<f64> =
            rounds.0.iter().filter(|(_, _, c)| c.contains(&r.best.id)).filter_map(|(_, g, _)| *g).collect();
        let expected = (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64);
        assert_eq!(*global, expected, "iteration {}", r.iteration);
    }
    assert!(outcome.global.iter().all(Option::is_some), "every best was evaluated: {:?}", outcome.global);
    let local: Vec<f64> = outcome.history.iter().map(|r| r.best.stats.mean).collect();
    assert_ne!(outcome.global.iter().map(|g| g.unwrap()).collect::<Vec<_>>(), local, "two metrics, two curves");

    let avoid = experiment("quick", "test-no-global", |e| {
        e.learning.optimizer.pso.iterations = Some(2);
        e.arena.evaluation_seconds = 1.0;
        e.evaluation.final_evaluations = 1;
    });
    let outcome = inprocess::run(&avoid, &mut Quiet).expect("run");
    assert!(outcome.global.iter().all(Option::is_none), "obstacle avoidance has no global form");
}
