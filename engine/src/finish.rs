//! The end of a learning run, whichever mode ran it: the a posteriori
//! evaluation, then every result file of the run directory
//! (`trajectories.csv`, `best.json`, `history.csv`, `pool.json`,
//! `summary.json`). `swarm run` in both modes, `swarm collect` and
//! `swarm bench` end their runs here; so can a test, without processes.

use std::collections::BTreeMap;
use std::time::Instant;

use agent::optim::IterationRecord;

use serde::Serialize;

use crate::evaluate::{self, IterationTruth};
use crate::experiment::Experiment;
use crate::faults::{FaultEvent, FaultKind};
use crate::inprocess::{EngineError, RunOutcome};
use crate::rundir::{RunDir, TraceWriter, Weights};
use crate::shutdown::Shutdown;

/// Why the result files could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FinishError {
    #[error("cannot write {file}: {source}")]
    Write { file: &'static str, source: std::io::Error },
    #[error("cannot write trajectories.csv: {0}")]
    Trajectories(#[from] csv::Error),
    #[error("the a posteriori evaluation failed: {0}")]
    Evaluation(#[from] EngineError),
}

fn write_error(file: &'static str) -> impl FnOnce(std::io::Error) -> FinishError {
    move |source| FinishError::Write { file, source }
}

/// What `summary.json` holds.
#[derive(Serialize)]
pub struct Summary<'a> {
    pub experiment: &'a str,
    pub seed: u64,
    pub robots: usize,
    pub algorithm: String,
    pub mode: &'static str,
    pub iterations: usize,
    pub rounds: u64,
    pub evaluations: u64,
    pub simulated_hours: f64,
    pub wall_clock_seconds: f64,
    pub real_time_factor: f64,
    pub final_best: Option<FinalBest>,
    pub ground_truth: &'a [IterationTruth],
    /// RMSE between this run's estimates and the ground truth of the same
    /// iterations (within one run; equation 12.1 is over runs: `swarm study`).
    pub iteration_rmse: Option<f64>,
    pub filler_evaluations: usize,
    /// Kills and restarts, in order (empty without faults).
    pub faults: &'a [FaultEvent],
    /// Per robot that was killed: what it cost.
    pub losses: Vec<Loss>,
    /// Extra facts of the mode (process memory, faults, ...).
    #[serde(skip_serializing_if = "serde_json::Value::is_null")]
    pub extra: serde_json::Value,
}

/// What losing a robot cost: how long it was away, in rounds and seconds.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct Loss {
    pub target: String,
    pub killed_at_iteration: u32,
    /// Rounds it missed (until its restart, or the end of the run).
    pub rounds_away: Option<u64>,
    pub seconds_away: Option<f64>,
    /// Iterations its checkpoint held when it came back.
    pub resumed_with_iterations: Option<u32>,
}

/// Pairs each kill with the restart that followed it.
pub fn losses(faults: &[FaultEvent]) -> Vec<Loss> {
    let mut out = Vec::new();
    for (i, f) in faults.iter().enumerate() {
        if !matches!(f.what, FaultKind::Killed | FaultKind::Hung) {
            continue;
        }
        let back =
            faults[i + 1..].iter().find(|g| g.target == f.target && matches!(g.what, FaultKind::Restarted { .. }));
        out.push(Loss {
            target: f.target.to_string(),
            killed_at_iteration: f.iteration,
            rounds_away: back.map(|b| b.round.saturating_sub(f.round)),
            seconds_away: back.map(|b| b.seconds - f.seconds),
            resumed_with_iterations: back.and_then(|b| match b.what {
                FaultKind::Restarted { checkpoint_iterations } => checkpoint_iterations,
                FaultKind::Killed | FaultKind::Hung => None,
            }),
        });
    }
    out
}

#[derive(Serialize, Clone)]
pub struct FinalBest {
    pub particle: u32,
    pub serial: u32,
    pub estimated_fitness: f64,
    pub samples: u64,
    pub evaluated_mean: f64,
    pub evaluated_std: f64,
    pub evaluations: u32,
    /// The final test (`[evaluation] test`): `copy` or `group`.
    pub test: &'static str,
    /// The metric that scored it, and its t_e.
    pub test_metric: &'static str,
    pub test_seconds: f64,
    /// A group test's particles, robot by robot (section 9.1.3).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub group: Option<Vec<u32>>,
}

/// A run that ended: when it started, and the wall-clock seconds at the
/// end of each of its iterations.
pub struct Timing<'a> {
    pub started: Instant,
    pub iteration_times: &'a [f64],
}

/// What the result files say, for the terminal.
pub struct Finished {
    pub wall_clock_seconds: f64,
    pub simulated_hours: f64,
    pub real_time_factor: f64,
    pub final_best: Option<FinalBest>,
    pub iteration_rmse: Option<f64>,
    /// Iterations whose ground truth was measured.
    pub ground_truths: usize,
}

/// Runs the a posteriori evaluation (telling `stage` what it does) and
/// writes every result file of `run`.
pub fn finish_run(
    exp: &Experiment,
    run: &RunDir,
    outcome: &RunOutcome,
    timing: &Timing<'_>,
    mode: &'static str,
    extra: serde_json::Value,
    stage: impl FnMut(evaluate::Stage),
) -> Result<Finished, FinishError> {
    let wall = timing.started.elapsed().as_secs_f64();
    let file = std::fs::File::create(run.path().join("trajectories.csv")).map_err(write_error("trajectories.csv"))?;
    let mut trace = TraceWriter::new(std::io::BufWriter::new(file))?;
    let evaluated = evaluate::a_posteriori(exp, &outcome.history, &outcome.pool, &mut trace, &Shutdown::new(), stage)?;
    trace.finish()?;
    let truths = evaluated.truths;
    let final_best = evaluated.final_best.map(|(best, truth)| FinalBest {
        particle: best.id.particle,
        serial: best.id.serial,
        estimated_fitness: best.stats.mean,
        samples: best.stats.count,
        evaluated_mean: truth.mean(),
        evaluated_std: truth.std_dev(),
        evaluations: exp.evaluation.final_evaluations,
        test: exp.evaluation.test.name(),
        test_metric: exp.final_test().learning.metric.name(),
        test_seconds: exp.test_seconds(),
        group: evaluate::group_of(exp, &best),
    });
    if let Some(last) = outcome.history.last() {
        let weights = Weights {
            controller: exp.learning.controller,
            params: last.best.params.clone(),
            estimated_fitness: Some(last.best.stats.mean),
            samples: Some(last.best.stats.count),
        };
        run.write_json("best.json", &weights).map_err(write_error("best.json"))?;
    }
    let history = history_csv(&outcome.history, timing.iteration_times, &truths, &outcome.global);
    run.write("history.csv", history.as_bytes()).map_err(write_error("history.csv"))?;
    run.write_json("pool.json", &outcome.pool_file(exp)).map_err(write_error("pool.json"))?;
    let summary = Summary {
        experiment: &exp.name,
        seed: exp.seed,
        robots: exp.robots,
        algorithm: exp.learning.algorithm_name(),
        mode,
        iterations: outcome.history.len(),
        rounds: outcome.rounds,
        evaluations: outcome.evaluations,
        simulated_hours: outcome.simulated_seconds / 3600.0,
        wall_clock_seconds: wall,
        real_time_factor: if wall > 0.0 { outcome.simulated_seconds / wall } else { 0.0 },
        final_best: final_best.clone(),
        ground_truth: &truths,
        iteration_rmse: evaluate::iteration_rmse(&truths),
        filler_evaluations: outcome.fillers.len(),
        faults: &outcome.faults,
        losses: losses(&outcome.faults),
        extra,
    };
    run.write_json("summary.json", &summary).map_err(write_error("summary.json"))?;
    Ok(Finished {
        wall_clock_seconds: wall,
        simulated_hours: summary.simulated_hours,
        real_time_factor: summary.real_time_factor,
        final_best,
        iteration_rmse: summary.iteration_rmse,
        ground_truths: truths.len(),
    })
}

/// The history of a run as CSV text; `global`: per record, its best's
/// global metric while learning, where measured (`RunOutcome::global`).
pub fn history_csv(
    history: &[IterationRecord],
    wall_clock: &[f64],
    truths: &[IterationTruth],
    global: &[Option<f64>],
) -> String {
    let by_iteration: BTreeMap<u32, &IterationTruth> = truths.iter().map(|t| (t.iteration, t)).collect();
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "iteration",
        "evaluations",
        "wall_clock_s",
        "best_particle",
        "best_serial",
        "estimated_best",
        "samples",
        "truth_mean",
        "truth_std",
        "global_while_learning",
    ])
    .expect("in memory");
    for (i, r) in history.iter().enumerate() {
        let t = by_iteration.get(&r.iteration);
        w.write_record([
            r.iteration.to_string(),
            r.evaluations.to_string(),
            wall_clock.get(i).map(|s| format!("{s:.3}")).unwrap_or_default(),
            r.best.id.particle.to_string(),
            r.best.id.serial.to_string(),
            r.best.stats.mean.to_string(),
            r.best.stats.count.to_string(),
            t.map(|t| t.truth_mean.to_string()).unwrap_or_default(),
            t.map(|t| t.truth_std.to_string()).unwrap_or_default(),
            global.get(i).copied().flatten().map(|g| g.to_string()).unwrap_or_default(),
        ])
        .expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("csv is utf-8")
}
