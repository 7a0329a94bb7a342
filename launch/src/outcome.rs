//! A learning run's outcome, assembled from what its learners handed over:
//! the one rule both `swarm run` modes use (the distributed launcher with
//! the `AgentHistory` messages and the checkpoint files, the in-process
//! engine with the same messages and its checkpoints in memory).

use agent::optim::IterationRecord;
use agent::session::{AgentSession, FillerEvaluation, swarm_history_with_dead};
use protocol::{AgentHistory, RobotId};
use serde::{Deserialize, Serialize};

use crate::experiment::Experiment;
use crate::faults::FaultEvent;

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

/// What the swarm learnt so far: its history, and the evaluations whose
/// results it kept.
pub struct Learnt {
    pub history: Vec<IterationRecord>,
    pub evaluations: u64,
}

/// The swarm's history and evaluations from the learners' `histories`
/// and, for robots that handed over none (killed and not back), `dead`: the
/// histories their checkpoints hold, frozen from their end on (the rule of
/// `merge_with_retired`). The evaluations are the live learners' and the
/// dead agents' up to their last checkpoint (what an agent ran after it is
/// lost with it); a coordinator's are its followers'.
pub fn learnt(histories: &[AgentHistory], dead: &[AgentHistory]) -> Learnt {
    let history = swarm_history_with_dead(histories, dead);
    let evaluations = histories.iter().chain(dead).filter(|h| !h.is_coordinator()).map(|h| h.evaluations).sum();
    Learnt { history, evaluations }
}

/// The whole outcome (see [`learnt`]).
pub fn assemble(
    histories: &[AgentHistory],
    dead: &[AgentHistory],
    rounds: u64,
    simulated_seconds: f64,
    faults: Vec<FaultEvent>,
) -> RunOutcome {
    let Learnt { history, evaluations } = learnt(histories, dead);
    let fillers = histories
        .iter()
        .filter_map(|h| h.robot().map(|robot| (robot, h)))
        .flat_map(|(robot, h)| {
            h.fillers
                .iter()
                .map(move |f| (robot, FillerEvaluation { round: f.round, candidate: f.candidate, fitness: f.fitness }))
        })
        .collect();
    RunOutcome { history, rounds, evaluations, fillers, simulated_seconds, faults }
}

/// The history a robot's checkpoint holds.
pub fn checkpoint_history(
    exp: &Experiment,
    robot: RobotId,
    bytes: &[u8],
) -> Result<AgentHistory, agent::session::SessionError> {
    let session = AgentSession::resume(robot, exp.robots, exp.seed, &exp.learning, bytes)?;
    Ok(session.final_history())
}

/// Simulated seconds after `rounds` rounds of `exp`.
pub fn simulated_seconds(exp: &Experiment, rounds: u64) -> f64 {
    rounds as f64 * exp.arena.steps_per_round() as f64 * exp.arena.step_seconds
}
