//! The swarm's history from the histories the learners hand over at the
//! end of a run.

use protocol::AgentHistory;

use crate::optim::{Belief, IterationRecord};

/// The swarm's history from what every learner handed over: the
/// coordinator's if there is one, else the merge of the agents' that own
/// particles (the same rule as the in-process engine).
pub fn swarm_history(histories: &[AgentHistory]) -> Vec<IterationRecord> {
    if histories.iter().any(|h| h.q_learning.is_some()) {
        return q_history(histories, &[]);
    }
    if let Some(c) = histories.iter().find(|h| h.is_coordinator()) {
        return c.entries.iter().map(IterationRecord::from_entry).collect();
    }
    let mut owned: Vec<&AgentHistory> = histories.iter().filter(|h| h.owns_particles).collect();
    owned.sort_by_key(|h| h.robot());
    let records: Vec<Vec<IterationRecord>> =
        owned.iter().map(|h| h.entries.iter().map(IterationRecord::from_entry).collect()).collect();
    let slices: Vec<&[IterationRecord]> = records.iter().map(Vec::as_slice).collect();
    crate::optim::merge_histories(&slices)
}

/// [`swarm_history`] when some agents died and never came back: `dead` are
/// the histories their checkpoints hold, frozen from their end on (the rule
/// of `merge_with_retired`, as the in-process engine applies it); so are
/// the histories of agents whose particles ended out of the ring.
pub fn swarm_history_with_dead(histories: &[AgentHistory], dead: &[AgentHistory]) -> Vec<IterationRecord> {
    if histories.iter().chain(dead).any(|h| h.q_learning.is_some()) {
        return q_history(histories, dead);
    }
    if histories.iter().any(|h| h.is_coordinator()) || (dead.is_empty() && !histories.iter().any(|h| h.retired)) {
        return swarm_history(histories);
    }
    let (out, live): (Vec<AgentHistory>, Vec<AgentHistory>) = histories.iter().cloned().partition(|h| h.retired);
    let dead: Vec<AgentHistory> = dead.iter().cloned().chain(out).collect();
    let (histories, dead) = (&live[..], &dead[..]);
    let records = |hs: &[&AgentHistory]| -> Vec<Vec<IterationRecord>> {
        hs.iter().map(|h| h.entries.iter().map(IterationRecord::from_entry).collect()).collect()
    };
    let mut live: Vec<&AgentHistory> = histories.iter().filter(|h| h.owns_particles).collect();
    live.sort_by_key(|h| h.robot());
    let mut gone: Vec<&AgentHistory> = dead.iter().filter(|h| h.owns_particles).collect();
    gone.sort_by_key(|h| h.robot());
    let (live, gone) = (records(&live), records(&gone));
    let live: Vec<&[IterationRecord]> = live.iter().map(Vec::as_slice).collect();
    let gone: Vec<&[IterationRecord]> = gone.iter().map(Vec::as_slice).collect();
    crate::optim::merge_with_retired(&live, &gone)
}

/// The global metric of each record's best (figures 9.3b and 9.11b: the
/// progress of a heterogeneous team's learning "measured using the global
/// metric" beside the local one it learns with): the mean of the global
/// values of the rounds its candidate was evaluated in
/// (`AgentHistory::globals`, from every learner, live or dead). `None`
/// for a record whose best was never evaluated with a global metric
/// measured; all `None` for runs that measure none (and Q-learning, whose
/// records are episodes).
///
/// Decision: every round the candidate ran in counts, as every sample
/// counts in its local estimate; the thesis says only that the curve is
/// "the best solution found at each iteration".
pub fn global_curve(
    history: &[IterationRecord],
    histories: &[AgentHistory],
    dead: &[AgentHistory],
) -> Vec<Option<f64>> {
    let mut by_candidate: std::collections::BTreeMap<protocol::CandidateId, (f64, usize)> =
        std::collections::BTreeMap::new();
    let learners = histories.iter().chain(dead).filter(|h| h.q_learning.is_none());
    // A dead agent's checkpoint and its restarted process may both hold a
    // round: count each (robot, round) once.
    let mut seen = std::collections::BTreeSet::new();
    for h in learners {
        for g in &h.globals {
            if seen.insert((h.robot(), g.round)) {
                let e = by_candidate.entry(g.candidate).or_insert((0.0, 0));
                e.0 += g.fitness;
                e.1 += 1;
            }
        }
    }
    history.iter().map(|r| by_candidate.get(&r.best.id).map(|(sum, n)| sum / *n as f64)).collect()
}

/// The history of a Q-learning run (section 8.2.2), from the robots' own
/// learners: record t is episode t. Its belief's statistics are the
/// robots' mean rewards in episode t merged (their mean over robots, what
/// figures 8.6b and 8.7b show: "the average performance of the 4
/// robots"), its evaluations the episodes completed so far by all robots.
/// Only the last record carries parameters: every robot's policy, in robot
/// order (the team the final evaluation runs, each robot its own,
/// `ControllerKind::robot_params`); a table per episode would be 100 kB.
///
/// Records run to the end of the shortest live learner's curve (to the
/// longest dead one's when none is live); a dead agent (`dead`: its last
/// checkpoint) adds its episodes while it has them, and its last policy.
pub fn q_history(histories: &[AgentHistory], dead: &[AgentHistory]) -> Vec<IterationRecord> {
    let (by_robot, len) = q_learners(histories, dead);
    let mut out = Vec::with_capacity(len);
    let mut evaluations = 0u64;
    for t in 0..len {
        let rewards: Vec<f64> = by_robot.values().filter_map(|(q, _)| q.rewards.get(t).copied()).collect();
        evaluations += rewards.len() as u64;
        let params =
            if t + 1 == len { by_robot.values().flat_map(|(q, _)| q.policy.clone()).collect() } else { Vec::new() };
        out.push(IterationRecord {
            iteration: t as u32,
            evaluations,
            best: Belief {
                id: protocol::CandidateId { particle: 0, serial: t as u32 },
                params,
                stats: protocol::Stats::from_samples(&rewards),
            },
            skipped: false,
        });
    }
    out
}

/// Each Q-learning robot's own mean reward per episode, in robot order, over
/// the episodes of [`q_history`]'s records (a dead robot's while it has
/// them): the values its records merge, for section 8.2.2's "final
/// performance of each robot". Empty when no robot is a Q-learner.
pub fn q_robot_rewards(histories: &[AgentHistory], dead: &[AgentHistory]) -> Vec<Vec<f64>> {
    let (by_robot, len) = q_learners(histories, dead);
    by_robot.values().map(|(q, _)| q.rewards.iter().take(len).copied().collect()).collect()
}

/// The Q-learners' histories by robot (a live one before a dead one's
/// checkpoint), each marked live or not, and how many records
/// [`q_history`] makes of them.
fn q_learners<'a>(
    histories: &'a [AgentHistory],
    dead: &'a [AgentHistory],
) -> (std::collections::BTreeMap<protocol::RobotId, (&'a protocol::QHistory, bool)>, usize) {
    let mut by_robot = std::collections::BTreeMap::new();
    for (h, live) in histories.iter().map(|h| (h, true)).chain(dead.iter().map(|h| (h, false))) {
        if let (Some(robot), Some(q)) = (h.robot(), &h.q_learning) {
            by_robot.entry(robot).or_insert((q, live));
        }
    }
    let live_len = by_robot.values().filter(|(_, live)| *live).map(|(q, _)| q.rewards.len()).min();
    let len = live_len.unwrap_or_else(|| by_robot.values().map(|(q, _)| q.rewards.len()).max().unwrap_or(0));
    (by_robot, len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Learner, QHistory};

    fn q(robot: protocol::RobotId, rewards: Vec<f64>) -> AgentHistory {
        AgentHistory {
            learner: Learner::Robot(robot),
            owns_particles: false,
            retired: false,
            evaluations: rewards.len() as u64,
            entries: Vec::new(),
            fillers: Vec::new(),
            globals: Vec::new(),
            final_state: Vec::new(),
            q_learning: Some(QHistory { rewards, policy: vec![robot as f64] }),
        }
    }

    #[test]
    fn a_q_run_keeps_each_robots_rewards_beside_their_mean() {
        // Robot 1 handed over first; robot 0 has one episode more than the
        // shortest live learner, which the records end with.
        let live = [q(1, vec![0.2, 0.6]), q(0, vec![0.4, 0.8, 0.9])];
        let records = q_history(&live, &[]);
        assert_eq!(records.len(), 2);
        assert!((records[1].best.stats.mean - 0.7).abs() < 1e-12);
        assert_eq!(records[1].best.params, vec![0.0, 1.0], "policies in robot order");
        assert_eq!(q_robot_rewards(&live, &[]), vec![vec![0.4, 0.8], vec![0.2, 0.6]]);
        // A dead robot's checkpoint adds its episodes while it has them.
        let dead = [q(2, vec![0.1])];
        assert_eq!(q_robot_rewards(&live, &dead), vec![vec![0.4, 0.8], vec![0.2, 0.6], vec![0.1]]);
        // No Q-learner: nothing.
        let mut pso = q(0, Vec::new());
        pso.q_learning = None;
        assert!(q_robot_rewards(&[pso], &[]).is_empty());
    }
}
