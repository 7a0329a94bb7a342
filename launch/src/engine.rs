//! The in-process engine: a whole learning run in one process, with the same
//! sans-IO cores as the distributed run and no network.
//!
//! It plays the round protocol of `docs/protocol.md` with function calls
//! instead of messages, in the canonical order the distributed shells
//! reproduce: assignments (if a coordinator holds the swarm), `Ready` from
//! every agent, `RoundStart`, the steps (readings in robot order, commands in
//! robot order), `RoundEnd`, every agent's `RoundReport`, then each agent
//! receives its neighbours' reports by ascending robot id. For a given seed
//! the distributed lockstep run must produce the same history; that is the
//! test that the protocol loses, duplicates and reorders nothing.

use agent::optim::{IterationRecord, merge_histories};
use agent::session::{AgentSession, Coordinator, FillerEvaluation, SessionError};
use arena::session::ArenaSession;
use arena::{ArenaError, GroundTruth};
use fitness::Scope;
use protocol::{RobotId, RoundEnd, RoundReport, SensorReading, WheelCommand};
use serde::{Deserialize, Serialize};

use crate::experiment::Experiment;

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Arena(#[from] ArenaError),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error("{0}")]
    Metric(#[from] fitness::MetricError),
    #[error("the run did not finish within {rounds} rounds")]
    TooManyRounds { rounds: u64 },
    #[error("the run was stopped at round {round}")]
    Stopped { round: u64 },
}

/// What happened in one round, for observers (progress bars, trajectories).
pub struct RoundSummary<'a> {
    pub round: u64,
    pub end: &'a RoundEnd,
    pub reports: &'a [RoundReport],
    /// The swarm's history so far.
    pub history: &'a [IterationRecord],
    /// Evaluations run for the optimiser so far.
    pub evaluations: u64,
    /// Simulated seconds so far.
    pub simulated_seconds: f64,
}

/// Receives what the engine does, for progress, logs and trajectories.
pub trait Observer {
    /// Whether [`step`](Self::step) wants to be called (it costs a little on
    /// the hot path).
    fn wants_steps(&self) -> bool {
        false
    }
    /// At every control step, before it is applied: the arena's ground truth
    /// (for trajectories; the agents never see it), the readings the robots
    /// were given and the commands they answered.
    fn step(&mut self, _truth: &GroundTruth, _readings: &[SensorReading], _commands: &[WheelCommand]) {}
    /// After every round. Return `false` to stop the run.
    fn round(&mut self, _summary: &RoundSummary<'_>) -> bool {
        true
    }
}

/// An observer that does nothing.
pub struct Quiet;
impl Observer for Quiet {}

/// The outcome of a learning run.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RunOutcome {
    /// Per iteration: evaluations so far and the swarm's believed best.
    pub history: Vec<IterationRecord>,
    /// Evaluation rounds played.
    pub rounds: u64,
    /// Evaluations run for the optimiser.
    pub evaluations: u64,
    /// Re-evaluations of their best by robots that had nothing to evaluate.
    pub fillers: Vec<(RobotId, FillerEvaluation)>,
    /// Simulated seconds.
    pub simulated_seconds: f64,
}

/// Every agent of a run, and the coordinator if the experiment has one.
pub struct Swarm {
    pub agents: Vec<AgentSession>,
    pub coordinator: Option<Coordinator>,
}

impl Swarm {
    pub fn new(exp: &Experiment) -> Result<Self, EngineError> {
        let agents = (0..exp.robots)
            .map(|r| AgentSession::new(r as RobotId, exp.robots, exp.seed, &exp.learning))
            .collect::<Result<Vec<_>, _>>()?;
        let coordinator =
            if exp.learning.needs_coordinator() { Some(Coordinator::new(exp.seed, &exp.learning)?) } else { None };
        Ok(Self { agents, coordinator })
    }

    /// The run is over: every learner (and the coordinator) is done.
    pub fn done(&self) -> bool {
        match &self.coordinator {
            Some(c) => c.done(),
            None => self.agents.iter().all(AgentSession::done),
        }
    }

    /// The swarm's history: the coordinator's, or the merge of the agents'.
    pub fn history(&self) -> Vec<IterationRecord> {
        match &self.coordinator {
            Some(c) => c.history().to_vec(),
            None => {
                let with_particles: Vec<&[IterationRecord]> =
                    self.agents.iter().filter(|a| a.owns_particles()).map(AgentSession::history).collect();
                merge_histories(&with_particles)
            }
        }
    }

    pub fn evaluations(&self) -> u64 {
        self.agents.iter().map(AgentSession::evaluations).sum()
    }
}

/// Builds the arena's side of a run.
pub fn arena_session(exp: &Experiment, seed: u64) -> Result<ArenaSession, EngineError> {
    let global = match exp.learning.metric.scope() {
        Scope::Global => Some(exp.learning.metric.build_global(&exp.learning.metric_config)?),
        Scope::Local => None,
    };
    Ok(ArenaSession::new(&exp.arena, exp.robots, seed, global)?)
}

/// Plays one round: every robot runs what its agent prepared.
pub fn play_round(
    arena: &mut ArenaSession,
    swarm: &mut Swarm,
    round: u64,
    observer: &mut dyn Observer,
) -> Result<(RoundEnd, Vec<RoundReport>), EngineError> {
    let robots: Vec<RobotId> = swarm.agents.iter().map(AgentSession::robot).collect();
    if let Some(c) = swarm.coordinator.as_mut() {
        let assignment = c.assign(round, &robots);
        for a in &mut swarm.agents {
            a.assign(&assignment);
        }
    }
    for a in &mut swarm.agents {
        a.prepare(round)?;
    }
    let start = arena.start_round(round, &robots)?;
    for a in &mut swarm.agents {
        a.start(&start)?;
    }
    let mut commands = Vec::with_capacity(robots.len());
    let watch = observer.wants_steps();
    while !arena.round_over() {
        commands.clear();
        for (a, reading) in swarm.agents.iter_mut().zip(arena.readings()) {
            commands.push(a.command(reading));
        }
        if watch {
            let (truth, readings) = arena.view();
            observer.step(truth, readings, &commands);
        }
        arena.apply(&commands);
    }
    let end = arena.end_round();
    let reports = swarm.agents.iter_mut().map(|a| a.finish(&end)).collect::<Result<Vec<_>, _>>()?;
    if let Some(c) = swarm.coordinator.as_mut() {
        c.finish(&end, &reports)?;
    }
    for a in &mut swarm.agents {
        let wanted: Vec<RobotId> = a.neighbour_robots().to_vec();
        for r in &reports {
            if wanted.binary_search(&r.robot).is_ok() {
                a.receive(r)?;
            }
        }
    }
    Ok((end, reports))
}

/// Runs a whole learning experiment in this process.
pub fn run(exp: &Experiment, observer: &mut dyn Observer) -> Result<RunOutcome, EngineError> {
    let mut arena = arena_session(exp, exp.seed)?;
    let mut swarm = Swarm::new(exp)?;
    let limit = round_limit(exp);
    let mut round = 0;
    while !swarm.done() {
        if round >= limit {
            return Err(EngineError::TooManyRounds { rounds: limit });
        }
        let (end, reports) = play_round(&mut arena, &mut swarm, round, observer)?;
        round += 1;
        let history = swarm.history();
        let summary = RoundSummary {
            round: end.round,
            end: &end,
            reports: &reports,
            history: &history,
            evaluations: swarm.evaluations(),
            simulated_seconds: round as f64 * arena.steps() as f64 * exp.arena.step_seconds,
        };
        if !observer.round(&summary) {
            return Err(EngineError::Stopped { round: end.round });
        }
    }
    let fillers = swarm
        .agents
        .iter()
        .flat_map(|a| a.fillers().iter().map(move |f| (a.robot(), f.clone())))
        .collect();
    Ok(RunOutcome {
        history: swarm.history(),
        rounds: round,
        evaluations: swarm.evaluations(),
        fillers,
        simulated_seconds: round as f64 * arena.steps() as f64 * exp.arena.step_seconds,
    })
}

/// A generous bound on the rounds a run may take (four times the
/// evaluations on the critical path, plus slack), so that a bug that stalls
/// the swarm fails instead of spinning.
pub fn round_limit(exp: &Experiment) -> u64 {
    let b = exp.budget();
    4 * b.evaluations.max(b.sequential_evaluations) + 100
}
