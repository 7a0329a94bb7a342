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

use std::collections::BTreeMap;

use agent::optim::{IterationRecord, merge_histories, merge_with_retired};
use agent::session::{AgentSession, Coordinator, FillerEvaluation, SessionError};
use arena::membership::Membership;
use arena::session::ArenaSession;
use arena::{ArenaError, GroundTruth};
use fitness::Scope;
use protocol::{RobotId, RoundEnd, RoundReport, SensorReading, WheelCommand};
use serde::{Deserialize, Serialize};

use crate::experiment::Experiment;
use crate::faults::{FaultEvent, FaultKind, FaultPlan, Kill, Target};

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Arena(#[from] ArenaError),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error(transparent)]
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
    /// The kills and restarts of the run, in order (none without faults).
    #[serde(default)]
    pub faults: Vec<FaultEvent>,
}

/// Every agent of a run, and the coordinator if the experiment has one.
pub struct Swarm {
    /// The live agents, by robot.
    pub agents: BTreeMap<RobotId, AgentSession>,
    pub coordinator: Option<Coordinator>,
    /// Each robot's last checkpoint, with the iterations it holds: what a
    /// restarted agent resumes from, and what a dead one contributes to the
    /// swarm's history.
    checkpoints: BTreeMap<RobotId, (usize, Vec<u8>)>,
    /// Histories of dead agents' particles, and the evaluations they hold
    /// (from their checkpoints).
    dead: BTreeMap<RobotId, (Vec<IterationRecord>, u64)>,
    robots: usize,
    seed: u64,
    learning: agent::session::LearningConfig,
}

impl Swarm {
    pub fn new(exp: &Experiment) -> Result<Self, EngineError> {
        let agents = (0..exp.robots)
            .map(|r| Ok((r as RobotId, AgentSession::new(r as RobotId, exp.robots, exp.seed, &exp.learning)?)))
            .collect::<Result<BTreeMap<_, _>, SessionError>>()?;
        let coordinator =
            if exp.learning.needs_coordinator() { Some(Coordinator::new(exp.seed, &exp.learning)?) } else { None };
        Ok(Self {
            agents,
            coordinator,
            checkpoints: BTreeMap::new(),
            dead: BTreeMap::new(),
            robots: exp.robots,
            seed: exp.seed,
            learning: exp.learning.clone(),
        })
    }

    /// The run is over: every live learner (and the coordinator) is done.
    pub fn done(&self) -> bool {
        match &self.coordinator {
            Some(c) => c.done(),
            None => self.agents.values().all(AgentSession::done),
        }
    }

    /// The swarm's history: the coordinator's, or the merge of the agents'
    /// (a dead agent's particles count with the history of its checkpoint,
    /// frozen: `merge_with_retired`).
    pub fn history(&self) -> Vec<IterationRecord> {
        match &self.coordinator {
            Some(c) => c.history().to_vec(),
            None => {
                let owners = || self.agents.values().filter(|a| a.owns_particles());
                let live: Vec<&[IterationRecord]> =
                    owners().filter(|a| !a.out_of_ring()).map(AgentSession::history).collect();
                let out: Vec<&[IterationRecord]> =
                    owners().filter(|a| a.out_of_ring()).map(AgentSession::history).collect();
                if self.dead.is_empty() && out.is_empty() {
                    return merge_histories(&live);
                }
                let dead: Vec<&[IterationRecord]> = self.dead.values().map(|d| d.0.as_slice()).chain(out).collect();
                merge_with_retired(&live, &dead)
            }
        }
    }

    /// Evaluations whose results the swarm kept: the live agents', and the
    /// dead ones' up to their last checkpoint (what a dead agent ran after
    /// it is lost with it).
    pub fn evaluations(&self) -> u64 {
        self.agents.values().map(AgentSession::evaluations).sum::<u64>() + self.dead.values().map(|d| d.1).sum::<u64>()
    }

    /// Keeps every live agent's checkpoint up to date (after each of its
    /// iterations, as the agent process writes it).
    fn checkpoint(&mut self) {
        for (&r, a) in &self.agents {
            let held = self.checkpoints.get(&r).map_or(0, |c| c.0);
            if (a.history().len() > held || !self.checkpoints.contains_key(&r))
                && let Some(bytes) = a.checkpoint()
            {
                self.checkpoints.insert(r, (a.history().len(), bytes));
            }
        }
    }

    /// Robot `robot`'s agent dies: what it had not checkpointed is lost.
    fn kill(&mut self, robot: RobotId) -> Result<(), EngineError> {
        if let Some(a) = self.agents.remove(&robot)
            && a.owns_particles()
        {
            let kept = match self.checkpoints.get(&robot) {
                Some((_, bytes)) => {
                    let s = AgentSession::resume(robot, self.robots, self.seed, &self.learning, bytes)?;
                    (s.history().to_vec(), s.evaluations())
                }
                None => (Vec::new(), 0),
            };
            self.dead.insert(robot, kept);
        }
        Ok(())
    }

    /// Robot `robot`'s agent starts again, from its checkpoint if it has
    /// one; returns the iterations the checkpoint held.
    fn restart(&mut self, robot: RobotId) -> Result<Option<u32>, EngineError> {
        self.dead.remove(&robot);
        let (session, held) = match self.checkpoints.get(&robot) {
            Some((n, bytes)) => {
                (AgentSession::resume(robot, self.robots, self.seed, &self.learning, bytes)?, Some(*n as u32))
            }
            None => (AgentSession::new(robot, self.robots, self.seed, &self.learning)?, None),
        };
        self.agents.insert(robot, session);
        Ok(held)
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

/// A kill that strikes in the middle of a round's steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Strike {
    Robot(RobotId),
    Arena,
}

/// How a round went.
pub enum Played {
    /// It ended normally (lost robots did not count).
    Ended(RoundEnd, Vec<RoundReport>),
    /// The arena died in the middle: nothing of it counts.
    Abandoned,
    /// Every participant was done: the run is over.
    RunOver,
}

/// Plays one round: the Ready barrier (through `membership`, which also
/// decides ring changes), the steps, and the reports; `strike` kills a
/// robot's agent or the arena at the round's halfway step.
pub fn play_round(
    arena: &mut ArenaSession,
    membership: &mut Membership,
    swarm: &mut Swarm,
    round: u64,
    strike: Option<Strike>,
    observer: &mut dyn Observer,
) -> Result<Played, EngineError> {
    let live: Vec<RobotId> = swarm.agents.keys().copied().collect();
    if let Some(c) = swarm.coordinator.as_mut() {
        let assignment = c.assign(round, &live);
        for a in swarm.agents.values_mut() {
            a.assign(&assignment);
        }
    }
    let alive: std::collections::BTreeSet<RobotId> = swarm.agents.keys().copied().collect();
    for a in swarm.agents.values_mut() {
        let mut ready = a.prepare(round)?;
        ready.proposals = a.proposals(&alive);
        membership.ready(ready);
    }
    let complete = membership.complete();
    let plan = membership.plan(round, complete);
    if plan.done {
        return Ok(Played::RunOver);
    }
    let mut start = arena.start_round(round, &plan.participants)?;
    plan.stamp(&mut start);
    for a in swarm.agents.values_mut() {
        a.apply(&start)?;
    }
    for r in &start.robots {
        swarm.agents.get_mut(r).expect("participants are live").start(&start)?;
    }
    let mut commands = Vec::with_capacity(start.robots.len());
    let watch = observer.wants_steps();
    let halfway = arena.steps() / 2;
    let mut strike = strike;
    while !arena.round_over() {
        if arena.step() == halfway {
            match strike.take() {
                Some(Strike::Robot(r)) => {
                    arena.drop_robot(r);
                    membership.gone(r);
                    swarm.kill(r)?;
                }
                Some(Strike::Arena) => {
                    for a in swarm.agents.values_mut() {
                        a.abort();
                    }
                    return Ok(Played::Abandoned);
                }
                None => {}
            }
        }
        commands.clear();
        for reading in arena.readings() {
            let a = swarm.agents.get_mut(&reading.robot).expect("participants are live");
            commands.push(a.command(reading));
        }
        if watch {
            let (truth, readings) = arena.view();
            observer.step(truth, readings, &commands);
        }
        arena.apply(&commands);
    }
    let end = arena.end_round();
    let mut reports = Vec::with_capacity(start.robots.len());
    for r in &start.robots {
        if let Some(a) = swarm.agents.get_mut(r) {
            reports.push(a.finish(&end)?);
        }
    }
    if let Some(c) = swarm.coordinator.as_mut() {
        c.finish(&end, &reports)?;
    }
    for a in swarm.agents.values_mut() {
        let wanted: Vec<RobotId> = a.neighbour_robots().to_vec();
        for r in &reports {
            if wanted.binary_search(&r.robot).is_ok() {
                a.receive(r)?;
            }
        }
    }
    swarm.checkpoint();
    Ok(Played::Ended(end, reports))
}

/// Runs a whole learning experiment in this process.
pub fn run(exp: &Experiment, observer: &mut dyn Observer) -> Result<RunOutcome, EngineError> {
    run_with_faults(exp, &FaultPlan::default(), observer)
}

/// Runs a whole learning experiment in this process, carrying out `plan`:
/// a killed agent's session is dropped at the round's halfway step (what it
/// had not checkpointed is lost) and, if the plan says so, started again
/// from its checkpoint at the first round boundary `restart_after`
/// simulated seconds later; a killed arena abandons its round (nothing of
/// it counts) and a new one, knowing nothing, resumes the run from the
/// agents' Ready messages.
pub fn run_with_faults(
    exp: &Experiment,
    plan: &FaultPlan,
    observer: &mut dyn Observer,
) -> Result<RunOutcome, EngineError> {
    let mut arena = Some(arena_session(exp, exp.seed)?);
    let mut swarm = Swarm::new(exp)?;
    let mut membership = Membership::new();
    for &r in swarm.agents.keys() {
        membership.appeared(r);
    }
    let round_seconds = exp.arena.steps_per_round() as f64 * exp.arena.step_seconds;
    // Simulated time after `played` rounds, computed as the distributed
    // launcher computes it (same floating-point result).
    let simulated = |played: u64| played as f64 * exp.arena.steps_per_round() as f64 * exp.arena.step_seconds;
    let limit = round_limit(exp) + 2 * plan.kills.len() as u64;
    let mut kills: std::collections::VecDeque<Kill> = plan.kills.iter().copied().collect();
    let mut restarts: Vec<(f64, Target)> = Vec::new();
    let mut events = Vec::new();
    let mut round = 0;
    let mut played = 0u64;
    let mut seconds = 0.0;
    loop {
        if played >= limit {
            return Err(EngineError::TooManyRounds { rounds: limit });
        }
        // Restarts due at this round boundary.
        restarts.sort_by(|a, b| a.0.total_cmp(&b.0));
        while restarts.first().is_some_and(|(at, _)| *at <= seconds) {
            let (_, target) = restarts.remove(0);
            let what = match target {
                Target::Robot(r) => {
                    let held = swarm.restart(r)?;
                    membership.appeared(r);
                    FaultKind::Restarted { checkpoint_iterations: held }
                }
                Target::Arena => {
                    // A new arena knows nothing but who is there.
                    arena = Some(arena_session(exp, exp.seed)?);
                    membership = Membership::new();
                    for &r in swarm.agents.keys() {
                        membership.appeared(r);
                    }
                    for r in 0..exp.robots as RobotId {
                        membership.missing(r);
                    }
                    FaultKind::Restarted { checkpoint_iterations: None }
                }
            };
            events.push(FaultEvent {
                target,
                what,
                iteration: swarm.history().len() as u32,
                round,
                seconds,
                unix_ms: 0,
            });
        }
        let Some(live_arena) = arena.as_mut() else {
            // No arena: time passes, nothing is evaluated.
            played += 1;
            seconds = simulated(played);
            continue;
        };
        if swarm.agents.is_empty() {
            if restarts.is_empty() {
                break; // nobody left and nobody coming back
            }
            played += 1;
            seconds = simulated(played);
            continue;
        }
        // A kill strikes in the first round the swarm reaches its iteration.
        let iteration = swarm.history().len() as u32;
        let strike = match kills.front() {
            Some(k) if k.iteration <= iteration => {
                let k = kills.pop_front().expect("checked");
                match k.target {
                    Target::Robot(r) if !swarm.agents.contains_key(&r) => None, // already dead
                    Target::Robot(r) => {
                        if let Some(after) = k.restart_after {
                            restarts.push((seconds + round_seconds + after, k.target));
                        }
                        let what = if k.hang { FaultKind::Hung } else { FaultKind::Killed };
                        events.push(FaultEvent { target: k.target, what, iteration, round, seconds, unix_ms: 0 });
                        Some(Strike::Robot(r))
                    }
                    Target::Arena => {
                        if let Some(after) = k.restart_after {
                            restarts.push((seconds + round_seconds / 2.0 + after, k.target));
                        }
                        events.push(FaultEvent {
                            target: k.target,
                            what: FaultKind::Killed,
                            iteration,
                            round,
                            seconds,
                            unix_ms: 0,
                        });
                        Some(Strike::Arena)
                    }
                }
            }
            _ => None,
        };
        let outcome = play_round(live_arena, &mut membership, &mut swarm, round, strike, observer)?;
        if matches!(outcome, Played::RunOver) {
            break;
        }
        played += 1;
        seconds = simulated(played);
        match outcome {
            Played::RunOver => unreachable!("left the loop"),
            Played::Abandoned => {
                arena = None;
                continue; // the same round is played again
            }
            Played::Ended(end, reports) => {
                round += 1;
                let history = swarm.history();
                let summary = RoundSummary {
                    round: end.round,
                    end: &end,
                    reports: &reports,
                    history: &history,
                    evaluations: swarm.evaluations(),
                    simulated_seconds: seconds,
                };
                if !observer.round(&summary) {
                    return Err(EngineError::Stopped { round: end.round });
                }
            }
        }
    }
    let fillers = swarm.agents.values().flat_map(|a| a.fillers().iter().map(move |f| (a.robot(), f.clone()))).collect();
    Ok(RunOutcome {
        history: swarm.history(),
        rounds: round,
        evaluations: swarm.evaluations(),
        fillers,
        simulated_seconds: seconds,
        faults: events,
    })
}

/// A generous bound on the rounds a run may take (four times the
/// evaluations on the critical path, plus slack), so that a bug that stalls
/// the swarm fails instead of spinning.
pub fn round_limit(exp: &Experiment) -> u64 {
    let b = exp.budget();
    4 * b.evaluations.max(b.sequential_evaluations) + 100
}
