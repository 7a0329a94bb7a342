//! The swarm's history from the histories the learners hand over at the
//! end of a run.

use protocol::AgentHistory;

use crate::optim::IterationRecord;

/// The swarm's history from what every learner handed over: the
/// coordinator's if there is one, else the merge of the agents' that own
/// particles (the same rule as the in-process engine).
pub fn swarm_history(histories: &[AgentHistory]) -> Vec<IterationRecord> {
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
