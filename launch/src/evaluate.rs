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

use agent::optim::IterationRecord;
use fitness::{LocalMetric, Scope};
use protocol::{Stats, Stream, WheelCommand, derive_seed};
use serde::{Deserialize, Serialize};

use crate::engine::{EngineError, Observer, arena_session};
use crate::experiment::Experiment;
use crate::shutdown::Shutdown;

/// The result of evaluating one candidate a posteriori (not the arena's `GroundTruth`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Evaluated {
    pub stats: Stats,
    pub samples: Vec<f64>,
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

/// Evaluates `params` `evaluations` times. `salt` separates the arena seeds
/// of different candidates (use the iteration number).
pub fn evaluate(
    exp: &Experiment,
    params: &[f64],
    evaluations: u32,
    salt: u64,
    observer: &mut dyn Observer,
) -> Result<Evaluated, EngineError> {
    let mut arena = evaluation_arena(exp, salt)?;
    let robots: Vec<protocol::RobotId> = (0..exp.robots as protocol::RobotId).collect();
    let local = exp.learning.metric.scope() == Scope::Local;
    // Figure 8.5's control experiment: the robots that do not learn run
    // their fixed controller here too, and only the learners are scored.
    let learners = exp.learning.learning_robots(exp.robots);
    let fixed = exp.learning.fixed_params.clone().unwrap_or_default();
    let mut samples = Vec::with_capacity(evaluations as usize);
    for round in 0..evaluations as u64 {
        arena.start_round(round, &robots)?;
        let mut controllers = robots
            .iter()
            .map(|&r| {
                // A team of Q-learners' policies: each robot runs its own.
                let own = exp.learning.controller.robot_params(params, r as usize);
                exp.learning.controller.build(if (r as usize) < learners { own } else { &fixed })
            })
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
        let value = if local {
            metrics.iter().take(learners).map(|m| m.value()).sum::<f64>() / learners as f64
        } else {
            end.global_fitness.unwrap_or(0.0)
        };
        samples.push(value);
    }
    Ok(Evaluated { stats: Stats::from_samples(&samples), samples })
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
            evaluate(exp, &r.best.params, evaluations, 1_000_000 + r.iteration as u64, &mut crate::engine::Quiet)?;
        out.push(IterationTruth {
            iteration: r.iteration,
            estimate: r.best.stats.mean,
            estimate_samples: r.best.stats.count,
            truth_mean: truth.mean(),
            truth_std: truth.std_dev(),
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
    pub truths: Vec<IterationTruth>,
}

/// What the a posteriori evaluation is doing, for a progress display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stage {
    FinalBest { evaluations: u32 },
    GroundTruth { done: usize, of: usize },
}

/// Runs the a posteriori evaluation of `history` (see [`APosteriori`]);
/// `trace` sees the final best's evaluations (the trajectories). A stop
/// request ends it between the ground truth of two iterations.
pub fn a_posteriori(
    exp: &Experiment,
    history: &[IterationRecord],
    trace: &mut dyn Observer,
    shutdown: &Shutdown,
    mut progress: impl FnMut(Stage),
) -> Result<APosteriori, EngineError> {
    let final_best = match history.last() {
        Some(last) => {
            progress(Stage::FinalBest { evaluations: exp.evaluation.final_evaluations });
            let truth = evaluate(exp, &last.best.params, exp.evaluation.final_evaluations, FINAL_SALT, trace)?;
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
    Ok(APosteriori { final_best, truths })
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
