//! A posteriori evaluation: how good a learnt controller really is.
//!
//! The fitness an algorithm believes its best has is an estimate from noisy
//! samples. After a run, the final best is evaluated again many times (40 in
//! section 5.2) and, with `ground-truth-every = K`, so is the best of every
//! K-th iteration (100 times, section 12.1), which gives the RMSE between the
//! algorithm's estimates and the truth (table 12.3).
//!
//! One evaluation is one round in which every robot runs the candidate; its
//! value is the mean of the robots' local fitness (or the round's global
//! fitness for a global metric). The arena of these rounds is seeded from
//! `Stream::Evaluation`, so the layouts differ from the learning run's.
//!
//! The final test (`[evaluation] test`, [`FinalTest`]) either copies the
//! final best onto every robot (`copy`) or, for heterogeneous flocking,
//! runs the team that was learnt with the global metric (`group`, section
//! 9.1.3; [`lineup`]), for `test-seconds` (section 9.4: 60 s).

use agent::optim::{Belief, IterationRecord};
use agent::session::Team;
use fitness::{LocalMetric, Scope};
use protocol::{ParticleState, Stats, Stream, WheelCommand, derive_seed};
use serde::{Deserialize, Serialize};

use crate::experiment::{Experiment, FinalTest};
use crate::inprocess::{EngineError, Observer, arena_session};
use crate::shutdown::Shutdown;

/// The result of evaluating one candidate a posteriori (not the arena's `GroundTruth`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Evaluated {
    pub stats: Stats,
    /// One value per evaluation: the mean of the scored robots' values (or
    /// the round's global metric).
    pub samples: Vec<f64>,
    /// With `[evaluation] robot-samples = true` and a local metric, every
    /// scored robot's own value, evaluation by evaluation (evaluation `e`'s
    /// robot `r` at `e * robots + r`): the samples of section 10.1.1's
    /// distributions. Empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub robot_samples: Vec<f64>,
}

impl Evaluated {
    pub fn mean(&self) -> f64 {
        self.stats.mean
    }

    pub fn std_dev(&self) -> f64 {
        self.stats.std_dev()
    }
}

/// The salt of the final best's evaluations (the trajectories a run keeps).
pub const FINAL_SALT: u64 = u64::MAX;

/// The arena of the evaluations salted `salt`: its round `r` is the world
/// of evaluation `r` (what a replay draws the trajectories in).
pub fn evaluation_arena(exp: &Experiment, salt: u64) -> Result<arena::session::ArenaSession, EngineError> {
    arena_session(exp, derive_seed(exp.seed, Stream::Evaluation, salt, 0))
}

/// Evaluates `params` `evaluations` times, on every robot that learns (the
/// others run their fixed controller), scored with the learning metric.
/// `salt` separates the arena seeds of different candidates (use the
/// iteration number).
pub fn evaluate(
    exp: &Experiment,
    params: &[f64],
    evaluations: u32,
    salt: u64,
    observer: &mut dyn Observer,
) -> Result<Evaluated, EngineError> {
    evaluate_lineup(exp, &copied(exp, params), evaluations, salt, observer)
}

/// `params` on every robot that learns, the fixed controller on the others
/// (figure 8.5's control experiment). A team of Q-learners' policies holds
/// every robot's own one after the other: each robot runs its own
/// (`ControllerKind::robot_params`).
pub fn copied(exp: &Experiment, params: &[f64]) -> Vec<Vec<f64>> {
    let learners = exp.learning.learning_robots(exp.robots);
    let fixed = exp.learning.fixed_params.clone().unwrap_or_default();
    let controller = exp.learning.controller;
    (0..exp.robots)
        .map(|r| if r < learners { controller.robot_params(params, r).to_vec() } else { fixed.clone() })
        .collect()
}

/// The final test's lineup: the parameters each robot runs, robot by robot.
///
/// With `test = "copy"`, or for a homogeneous team, the final best on every
/// robot that learns. With `test = "group"` and a heterogeneous team
/// (section 9.1.3), the best particle with "the other three particles of
/// its group". Particle p lives on robot p mod N (N the robots that learn);
/// its group is the particles of the same rank p / N on the other robots,
/// the thesis' groups of four particles "always evaluated together as a
/// flock" (the k-th particle of every robot). Decision: our agents run a
/// particle as soon as its ring neighbours allow rather than in lockstep,
/// so a rank's members share most of their rounds but not all; the rank is
/// the thesis' group nevertheless, the team the particles were dealt into,
/// and the one thing both run modes know without a record of who ran with
/// whom in every round. Each member runs its
/// personal best, the solution it holds at the end (`pool`, the run's final
/// particles), on the robot that learnt it, the best particle the final
/// best itself. A member without a personal best (retired by a fault that
/// never came back, or a rank the population does not fill) runs the final
/// best.
pub fn lineup(exp: &Experiment, best: &Belief, pool: &[ParticleState]) -> Vec<Vec<f64>> {
    let mut lineup = copied(exp, &best.params);
    if exp.evaluation.test == FinalTest::Copy || exp.learning.team == Team::Homogeneous {
        return lineup;
    }
    let learners = exp.learning.learning_robots(exp.robots);
    let rank = best.id.particle as usize / learners.max(1);
    for (robot, params) in lineup.iter_mut().enumerate().take(learners) {
        let particle = (rank * learners + robot) as u32;
        if particle == best.id.particle {
            continue;
        }
        if let Some(b) = pool.iter().find(|s| s.particle == particle).and_then(|s| s.best.as_ref()) {
            params.clone_from(&b.params);
        }
    }
    lineup
}

/// The particles of the final best's group, robot by robot (see
/// [`lineup`]); `None` when the test copies the best.
pub fn group_of(exp: &Experiment, best: &Belief) -> Option<Vec<u32>> {
    if exp.evaluation.test == FinalTest::Copy || exp.learning.team == Team::Homogeneous {
        return None;
    }
    let learners = exp.learning.learning_robots(exp.robots).max(1);
    let rank = best.id.particle as usize / learners;
    Some((0..learners).map(|r| (rank * learners + r) as u32).collect())
}

/// The final test of `lineup` (robot by robot): `evaluations` rounds in
/// [`Experiment::final_test`]'s arena and metric, salted [`FINAL_SALT`] (or
/// `salt`). What a run's final best, its cross tests and a replay of its
/// trajectories evaluate.
pub fn final_test(
    exp: &Experiment,
    lineup: &[Vec<f64>],
    evaluations: u32,
    salt: u64,
    observer: &mut dyn Observer,
) -> Result<Evaluated, EngineError> {
    evaluate_lineup(&exp.final_test(), lineup, evaluations, salt, observer)
}

/// Evaluates `lineup` (robot `r` runs `lineup[r]`) `evaluations` times,
/// scored with `exp`'s metric: the mean of the learning robots' local
/// metric, or the round's global metric.
pub fn evaluate_lineup(
    exp: &Experiment,
    lineup: &[Vec<f64>],
    evaluations: u32,
    salt: u64,
    observer: &mut dyn Observer,
) -> Result<Evaluated, EngineError> {
    let mut arena = evaluation_arena(exp, salt)?;
    let robots: Vec<protocol::RobotId> = (0..exp.robots as protocol::RobotId).collect();
    let local = exp.learning.metric.scope() == Scope::Local;
    // Figure 8.5's control experiment: only the learners are scored.
    let learners = exp.learning.learning_robots(exp.robots);
    let mut samples = Vec::with_capacity(evaluations as usize);
    let keep_robots = local && exp.evaluation.robot_samples;
    let mut robot_samples = Vec::with_capacity(if keep_robots { evaluations as usize * learners } else { 0 });
    for round in 0..evaluations as u64 {
        arena.start_round(round, &robots)?;
        let mut controllers = robots
            .iter()
            .map(|&r| exp.learning.controller.build(lineup.get(r as usize).map_or(&[][..], Vec::as_slice)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(agent::session::SessionError::from)?;
        let mut metrics: Vec<Box<dyn LocalMetric>> = if local {
            robots
                .iter()
                .map(|_| exp.learning.metric.build_local(&exp.learning.metric_config))
                .collect::<Result<_, _>>()?
        } else {
            Vec::new()
        };
        let mut commands = Vec::with_capacity(robots.len());
        while !arena.round_over() {
            commands.clear();
            for (i, reading) in arena.readings().iter().enumerate() {
                let speeds = controllers[i].step(reading);
                if let Some(m) = metrics.get_mut(i) {
                    m.observe(reading, speeds.left, speeds.right);
                }
                commands.push(WheelCommand { robot: reading.robot, round, step: reading.step, speeds });
            }
            if observer.wants_steps() {
                let (truth, readings) = arena.view();
                observer.step(truth, readings, &commands);
            }
            arena.apply_commands(&commands);
        }
        let end = arena.end_round();
        if keep_robots {
            robot_samples.extend(metrics.iter().take(learners).map(|m| m.value()));
        }
        let value = if local {
            metrics.iter().take(learners).map(|m| m.value()).sum::<f64>() / learners as f64
        } else {
            end.global_fitness.unwrap_or(0.0)
        };
        samples.push(value);
    }
    Ok(Evaluated { stats: Stats::from_samples(&samples), samples, robot_samples })
}

/// The ground truth of one iteration's believed best.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct IterationTruth {
    pub iteration: u32,
    /// What the algorithm believed: estimated fitness and its samples.
    pub estimate: f64,
    pub estimate_samples: u64,
    /// What it is.
    pub truth_mean: f64,
    pub truth_std: f64,
    /// Every robot's own value of every evaluation, with `[evaluation]
    /// robot-samples = true` (see [`Evaluated::robot_samples`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub robot_samples: Vec<f64>,
}

/// Ground truth of the best of every `every`-th iteration (iterations
/// every-1, 2 every-1, ..., and always the last). A stop request ends it
/// between two iterations' evaluations ([`EngineError::Stopped`]).
pub fn ground_truth_every(
    exp: &Experiment,
    history: &[IterationRecord],
    every: u32,
    evaluations: u32,
    shutdown: &Shutdown,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<IterationTruth>, EngineError> {
    let every = every.max(1) as usize;
    let mut picked: Vec<&IterationRecord> = history.iter().skip(every - 1).step_by(every).collect();
    if let Some(last) = history.last()
        && picked.last().map(|r| r.iteration) != Some(last.iteration)
    {
        picked.push(last);
    }
    let total = picked.len();
    let mut out = Vec::with_capacity(total);
    for (i, r) in picked.into_iter().enumerate() {
        if shutdown.requested() {
            return Err(EngineError::Stopped { round: r.iteration as u64 });
        }
        progress(i, total);
        let truth =
            evaluate(exp, &r.best.params, evaluations, 1_000_000 + r.iteration as u64, &mut crate::inprocess::Quiet)?;
        out.push(IterationTruth {
            iteration: r.iteration,
            estimate: r.best.stats.mean,
            estimate_samples: r.best.stats.count,
            truth_mean: truth.mean(),
            truth_std: truth.std_dev(),
            robot_samples: truth.robot_samples,
        });
    }
    progress(total, total);
    Ok(out)
}

/// Root-mean-squared error between one run's estimates and the ground
/// truth of the same iterations' bests. This is a within-run figure, not
/// the thesis' RMSE: equation 12.1 is over runs ([`rmse_over_runs`]).
pub fn iteration_rmse(truths: &[IterationTruth]) -> Option<f64> {
    if truths.is_empty() {
        return None;
    }
    let sum: f64 = truths.iter().map(|t| (t.estimate - t.truth_mean).powi(2)).sum();
    Some((sum / truths.len() as f64).sqrt())
}

/// Equation 12.1: RMSE = sqrt(1/N sum_i (X^_i - X_i)^2) over N runs, with
/// X^_i the final estimate of run i and X_i the ground truth of run i's
/// final best (tables 12.3-12.5). `pairs` is (estimate, truth) per run.
pub fn rmse_over_runs(pairs: &[(f64, f64)]) -> Option<f64> {
    if pairs.is_empty() {
        return None;
    }
    let sum: f64 = pairs.iter().map(|(e, t)| (e - t).powi(2)).sum();
    Some((sum / pairs.len() as f64).sqrt())
}

/// The a posteriori evaluation of a finished run: the final best evaluated
/// `final-evaluations` times, and, with `ground-truth-every = K`, the best
/// of every K-th iteration (what `swarm run` and every study run do, in this
/// one place).
#[derive(Clone, Debug, PartialEq)]
pub struct APosteriori {
    /// The final best as the algorithm believed it, and its truth.
    pub final_best: Option<(agent::optim::Belief, Evaluated)>,
    /// What each robot ran in the final test ([`lineup`]).
    pub lineup: Vec<Vec<f64>>,
    pub truths: Vec<IterationTruth>,
}

/// What the a posteriori evaluation is doing, for a progress display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stage {
    FinalBest { evaluations: u32 },
    GroundTruth { done: usize, of: usize },
}

/// Runs the a posteriori evaluation of `history` (see [`APosteriori`]);
/// `pool` is the run's final particles (a group test's team, [`lineup`]);
/// `trace` sees the final best's evaluations (the trajectories). A stop
/// request ends it between the ground truth of two iterations.
pub fn a_posteriori(
    exp: &Experiment,
    history: &[IterationRecord],
    pool: &[ParticleState],
    trace: &mut dyn Observer,
    shutdown: &Shutdown,
    mut progress: impl FnMut(Stage),
) -> Result<APosteriori, EngineError> {
    let mut team = Vec::new();
    let final_best = match history.last() {
        Some(last) => {
            progress(Stage::FinalBest { evaluations: exp.evaluation.final_evaluations });
            team = lineup(exp, &last.best, pool);
            let truth = final_test(exp, &team, exp.evaluation.final_evaluations, FINAL_SALT, trace)?;
            Some((last.best.clone(), truth))
        }
        None => None,
    };
    let truths = match exp.evaluation.ground_truth_every.filter(|&k| k > 0) {
        Some(k) => {
            ground_truth_every(exp, history, k, exp.evaluation.ground_truth_evaluations, shutdown, |done, of| {
                progress(Stage::GroundTruth { done, of })
            })?
        }
        None => Vec::new(),
    };
    Ok(APosteriori { final_best, lineup: team, truths })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_over_runs_is_equation_12_1() {
        // Errors 0.1, -0.2, 0.2: sqrt((0.01 + 0.04 + 0.04) / 3) = sqrt(0.03).
        let r = rmse_over_runs(&[(0.8, 0.7), (0.5, 0.7), (0.9, 0.7)]).unwrap();
        assert!((r - 0.03f64.sqrt()).abs() < 1e-12, "{r}");
        assert_eq!(rmse_over_runs(&[]), None);
    }
}
