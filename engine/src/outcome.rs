//! A learning run's outcome, assembled from what its learners handed over:
//! the one rule both `swarm run` modes use (the distributed launcher with
//! the `AgentHistory` messages and the checkpoint files, the in-process
//! engine with the same messages and its checkpoints in memory).

use agent::optim::IterationRecord;
use agent::session::{AgentSession, FillerEvaluation, swarm_history_with_dead};
use protocol::{AgentHistory, ParticleState, RobotId};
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
    /// Every particle's final state, ascending: the pool a later run can
    /// start from (section 5.7; `pool.json`). A particle retired by a fault
    /// that never came back has none.
    #[serde(default)]
    pub pool: Vec<ParticleState>,
    /// Per history record: its best's global metric while learning, where
    /// the arena measured one (`agent::session::global_curve`; figures
    /// 9.3b, 9.11b).
    #[serde(default)]
    pub global: Vec<Option<f64>>,
    /// A Q-learning run's rewards robot by robot: each robot's mean reward
    /// per episode over the history's episodes
    /// (`agent::session::q_robot_rewards`), for section 8.2.2's "final
    /// performance of each robot". Empty for the optimisers.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub q_rewards: Vec<Vec<f64>>,
}

impl RunOutcome {
    /// The run's `pool.json`.
    pub fn pool_file(&self, exp: &Experiment) -> crate::rundir::PoolFile {
        crate::rundir::PoolFile {
            format: crate::rundir::POOL_FORMAT,
            experiment: exp.name.clone(),
            seed: exp.seed,
            iterations: self.history.len() as u32,
            particles: self.pool.clone(),
        }
    }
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
    let global = agent::session::global_curve(&history, histories, dead);
    let q_rewards = agent::session::q_robot_rewards(histories, dead);
    RunOutcome {
        history,
        rounds,
        evaluations,
        fillers,
        simulated_seconds,
        faults,
        pool: pool(histories, dead),
        global,
        q_rewards,
    }
}

/// The swarm's final particles: each particle's state from the learner that
/// ran it to the end, or else from the last checkpoint of the dead agent
/// that held it.
pub fn pool(histories: &[AgentHistory], dead: &[AgentHistory]) -> Vec<ParticleState> {
    let mut by_particle = std::collections::BTreeMap::new();
    for h in histories.iter().filter(|h| !h.retired).chain(dead).chain(histories.iter().filter(|h| h.retired)) {
        for s in &h.final_state {
            by_particle.entry(s.particle).or_insert_with(|| s.clone());
        }
    }
    by_particle.into_values().collect()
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
