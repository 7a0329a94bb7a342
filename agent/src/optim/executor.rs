//! A single-process driver (in the style of argmin's `Executor`): it owns
//! every group of a run, evaluates their requests on an [`Objective`],
//! delivers their messages and reports each iteration to an observer.

use protocol::{NeighbourUpdate, SimRng};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

use super::budget::{evaluations, iterations_for_evaluations};
use super::config::{ConfigError, OptimizerConfig};
use super::group::{DeliverError, Group, build_groups};
use super::{IterationRecord, Objective, TellError, extend_merged};

/// When a run ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// After this many iterations (replaces the configuration's N_i).
    Iterations(u32),
    /// After as many whole iterations as fit in this many evaluations
    /// ([`crate::optim::budget::iterations_for_evaluations`]): how the thesis
    /// compares algorithms at equal budget.
    Evaluations(u64),
}

/// The order in which the executor runs requests and delivers messages.
/// Results do not depend on it; the shuffled order exists to test that.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeliveryOrder {
    /// Everything in canonical order, as soon as possible.
    Canonical,
    /// A random subset of the pending evaluations and messages at every
    /// step, in random order, with some messages delivered twice.
    Shuffled(u64),
}

/// What went wrong in a run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("an evaluation budget of {budget} does not cover one iteration ({per_iteration} evaluations)")]
    Budget { budget: u64, per_iteration: u64 },
    #[error("the optimiser stalled: nothing to evaluate, no message in flight, not done")]
    Stalled,
    #[error(transparent)]
    Tell(#[from] TellError),
    #[error(transparent)]
    Deliver(#[from] DeliverError),
}

/// The result of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// One record per iteration, for the whole swarm.
    pub history: Vec<IterationRecord>,
    /// Evaluations performed.
    pub evaluations: u64,
    /// The configuration run, with its iterations resolved from the stop
    /// rule.
    pub config: OptimizerConfig,
    /// Every particle's final state, ascending: what a later run can start
    /// from (`OptimizerConfig::start`, section 5.7).
    pub pool: Vec<protocol::ParticleState>,
}

impl Outcome {
    /// The final record.
    pub fn last(&self) -> &IterationRecord {
        self.history.last().expect("a run has at least one iteration")
    }
}

/// Runs an optimiser in one process.
///
/// ```
/// use agent::optim::{AlgorithmKind, Executor, OptimizerConfig, PsoConfig, Stop};
/// let config = OptimizerConfig::new(PsoConfig { dimension: 2, population: 6, ..PsoConfig::default() }, AlgorithmKind::Std.thesis_default());
/// let outcome = Executor::new(config, 1)
///     .stop(Stop::Iterations(20))
///     .run(&mut |x: &[f64], _: &mut protocol::SimRng| -x.iter().map(|v| v * v).sum::<f64>(), |_| {})
///     .unwrap();
/// assert_eq!(outcome.history.len(), 20);
/// ```
#[derive(Clone, Debug)]
pub struct Executor {
    config: OptimizerConfig,
    seed: u64,
    groups: usize,
    order: DeliveryOrder,
    stop: Option<Stop>,
}

impl Executor {
    /// One group, canonical order, the configuration's iterations.
    pub fn new(config: OptimizerConfig, seed: u64) -> Self {
        Self { config, seed, groups: 1, order: DeliveryOrder::Canonical, stop: None }
    }

    /// Splits the particles over `groups` groups as over that many robots
    /// (ocbaC always has one).
    pub fn groups(mut self, groups: usize) -> Self {
        self.groups = groups;
        self
    }

    pub fn order(mut self, order: DeliveryOrder) -> Self {
        self.order = order;
        self
    }

    pub fn stop(mut self, stop: Stop) -> Self {
        self.stop = Some(stop);
        self
    }

    /// The configuration with its iterations resolved from the stop rule.
    pub fn resolved_config(&self) -> Result<OptimizerConfig, RunError> {
        let mut config = self.config.clone();
        match self.stop {
            None => {}
            Some(Stop::Iterations(n)) => config.pso.iterations = Some(n),
            Some(Stop::Evaluations(budget)) => {
                let n = iterations_for_evaluations(&config, budget)
                    .ok_or(RunError::Budget { budget, per_iteration: evaluations(&config, 1) })?;
                config.pso.iterations = Some(n);
            }
        }
        config.validate()?;
        Ok(config)
    }

    /// Runs to the end. Each evaluation gets the generator
    /// `rng_for(seed, Stream::FunctionNoise, key.particle, key.index)`; the
    /// observer sees every iteration's swarm record as soon as it is
    /// complete.
    pub fn run<O: Objective + ?Sized>(
        &self,
        objective: &mut O,
        mut observer: impl FnMut(&IterationRecord),
    ) -> Result<Outcome, RunError> {
        self.run_watched(objective, |r, _| observer(r), |_, _| {})
    }

    /// [`run`](Self::run) that also shows the observer the groups as they
    /// are when each swarm record completes (their personal bests then are
    /// those of the record's iteration), and `evaluated` every evaluation
    /// as it is told: the request and its fitness. What a measure of the
    /// swarm other than its believed best needs (figure 10.4's readings).
    pub fn run_watched<O: Objective + ?Sized>(
        &self,
        objective: &mut O,
        mut observer: impl FnMut(&IterationRecord, &[Group]),
        mut evaluated: impl FnMut(&super::Request, f64),
    ) -> Result<Outcome, RunError> {
        let config = self.resolved_config()?;
        let mut groups = build_groups(&config, self.seed, self.groups)?;
        let robots = groups.len();
        let populated: Vec<bool> = groups.iter().map(|g| !g.particles().is_empty()).collect();
        let mut shuffle = match self.order {
            DeliveryOrder::Canonical => None,
            DeliveryOrder::Shuffled(s) => Some(SimRng::seed_from_u64(s)),
        };
        let mut mail: Vec<(usize, NeighbourUpdate, bool)> = Vec::new();
        let mut history = Vec::new();
        let mut performed = 0u64;
        loop {
            for g in groups.iter_mut() {
                for out in g.outbox() {
                    let mut targets: Vec<usize> = out.to.iter().map(|&p| Group::owner(p, robots)).collect();
                    targets.sort_unstable();
                    targets.dedup();
                    for t in targets {
                        mail.push((t, out.update.clone(), false));
                    }
                }
            }
            let mut work: Vec<(usize, super::Request)> =
                groups.iter().enumerate().flat_map(|(i, g)| g.requests().into_iter().map(move |r| (i, r))).collect();
            if work.is_empty() && mail.is_empty() {
                if groups.iter().all(Group::done) {
                    break;
                }
                return Err(RunError::Stalled);
            }
            let deliver_now = match shuffle.as_mut() {
                Some(rng) => shuffled_step(rng, &mut work, &mut mail),
                None => mail.len(),
            };
            for (g, request) in work {
                let mut rng = request.noise(self.seed);
                let fitness = objective.evaluate(&request.params, &mut rng);
                performed += 1;
                evaluated(&request, fitness);
                groups[g].tell(&request, fitness)?;
            }
            let now: Vec<(usize, NeighbourUpdate, bool)> = mail.drain(..deliver_now).collect();
            for (g, update, repeated) in now {
                groups[g].deliver(&update)?;
                // Some messages arrive twice (a network may repeat them).
                if let Some(rng) = shuffle.as_mut()
                    && !repeated
                    && rng.random::<f64>() < 0.1
                {
                    mail.push((g, update, true));
                }
            }
            let histories: Vec<&[IterationRecord]> =
                groups.iter().zip(&populated).filter(|(_, p)| **p).map(|(g, _)| g.history()).collect();
            let known = history.len();
            extend_merged(&mut history, &histories);
            history[known..].iter().for_each(|r| observer(r, &groups));
        }
        let mut pool: Vec<protocol::ParticleState> = groups.iter().flat_map(Group::final_state).collect();
        pool.sort_by_key(|s| s.particle);
        Ok(Outcome { history, evaluations: performed, config, pool })
    }
}

/// One step of a shuffled schedule (`DeliveryOrder::Shuffled`): shuffles the
/// runnable evaluations and the messages in flight, keeps a random prefix of
/// the evaluations to run now, and returns how many messages (from the front)
/// to deliver now; at least one thing happens, so the run progresses. Tests
/// that drive groups by hand use it too, so every shuffled schedule has the
/// same shape.
pub fn shuffled_step<W, M>(rng: &mut protocol::SimRng, work: &mut Vec<W>, mail: &mut [M]) -> usize {
    work.shuffle(rng);
    mail.shuffle(rng);
    let take_work = rng.random_range(0..=work.len());
    let mut deliver_now = rng.random_range(0..=mail.len());
    if take_work + deliver_now == 0 {
        if work.is_empty() {
            deliver_now = 1;
        } else {
            work.truncate(1);
        }
    } else {
        work.truncate(take_work);
    }
    deliver_now
}

#[cfg(test)]
mod tests {
    use rand::Rng;

    use super::*;
    use crate::optim::{AlgorithmKind, PsoConfig};

    /// The watched run is the plain run, and what it shows agrees with the
    /// records: every evaluation once, and the best of the groups' personal
    /// bests is the swarm record's best at each iteration.
    #[test]
    fn a_watched_run_shows_every_evaluation_and_the_personal_bests_behind_each_record() {
        for kind in [AlgorithmKind::Std, AlgorithmKind::Pbest] {
            let pso = PsoConfig { dimension: 3, population: 6, ..PsoConfig::table_10_2() };
            let config = OptimizerConfig::new(pso, kind.thesis_default());
            let executor = Executor::new(config, 7).stop(Stop::Iterations(12));
            let mut f = |x: &[f64], rng: &mut SimRng| -x.iter().map(|v| v * v).sum::<f64>() + rng.random::<f64>();
            let plain = executor.run(&mut f, |_| {}).unwrap();
            let mut told = 0u64;
            let mut checked = 0;
            let watched = executor
                .run_watched(
                    &mut f,
                    |record, groups| {
                        let best = groups
                            .iter()
                            .flat_map(|g| g.particles().into_iter().filter_map(|p| g.personal_best(p)))
                            .reduce(|a, b| if b.beats(&a) { b } else { a })
                            .unwrap();
                        assert_eq!(best, record.best, "{kind}, iteration {}", record.iteration);
                        checked += 1;
                    },
                    |request, fitness| {
                        assert!(fitness.is_finite() && request.params.len() == 3);
                        told += 1;
                    },
                )
                .unwrap();
            assert_eq!(watched, plain, "{kind}");
            assert_eq!(told, plain.evaluations, "{kind}");
            assert_eq!(checked, 12, "{kind}");
        }
    }
}
