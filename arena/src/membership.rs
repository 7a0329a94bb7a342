//! Who takes part in each round, and the ring changes the arena announces
//! when robots are lost or come back, so that a swarm goes on learning
//! without them. Sans-IO:
//! the arena's state machine (`crate::machine`) feeds it liveliness changes
//! and `Ready` messages, whoever drives that machine.
//!
//! # Rules
//! * A robot whose agent is **gone** (liveliness token deleted) is *lost*;
//!   at the next complete Ready barrier the arena announces
//!   `Retire { robot, at }`. Every robot that went, even one already back,
//!   is retired: a restarted process lost what it had not checkpointed, so
//!   its neighbours must stop waiting for its old state.
//! * A retired robot's agent that says it is **joining** (`Ready::joining`)
//!   is brought back with `Rejoin { robot, at }` at the next complete
//!   barrier; it takes part from the round after.
//! * `at` is, for a change that comes alone, the largest earliest iteration
//!   the members propose for it in their Ready (`Ready::proposals`, from
//!   `Group::earliest_retire` / `earliest_rejoin`: only the particles whose
//!   links change constrain it; a member that proposes nothing counts with
//!   its whole frontier, a returning robot with its own frontier); for
//!   several changes at one barrier, the largest `frontier` heard. Either way
//!   no particle whose links change has started it, which is what
//!   `agent::optim::Group::retire` / `rejoin` / `fast_forward` require. A
//!   return is also later than the retirement it undoes (so a robot always
//!   misses at least one iteration of the ring, and a closing is never
//!   cancelled by a return at the same iteration: one rule fewer to trust).
//! * Changes are announced only at a **complete** barrier (every live agent
//!   heard): a frontier missing from the maximum could make `at` too early.
//!   Until then, lost robots just do not take part.
//! * Participants of round `r` are the live, not retired, not lost robots
//!   whose Ready is for round `r`; a live agent whose Ready is for an earlier
//!   round (it was behind, e.g. when a restarted arena resumed at the
//!   largest round it heard) sits the round out and catches up.
//! * An arena that starts in a running experiment (restarted, or new after
//!   every role gave up and came back from its resume point) **adopts the
//!   retirements** the agents at the round it resumes at hold
//!   (`Ready::retired`): they are retired here too, not announced again.
//!   Only those agents count: they are the most recent view of the ring,
//!   and one further behind may have resumed from a point older than the
//!   swarm. An agent that says it is in the ring but is among them (it gave
//!   up while the others went on without it) finds itself in `retired`,
//!   says joining, and is brought back as any joiner.
//! * The run is over when every participant is done.

use std::collections::{BTreeMap, BTreeSet};

use protocol::{ChangeKind, Ready, RingChange, RobotId};

/// What the arena knows of the agents, between and across rounds.
#[derive(Clone, Debug, Default)]
pub struct Membership {
    /// Robots whose agent's liveliness token is up.
    alive: BTreeSet<RobotId>,
    /// Gone robots not yet announced as retired.
    lost: BTreeSet<RobotId>,
    /// Robots whose retirement was announced and who are not back.
    retired: BTreeSet<RobotId>,
    /// The latest Ready of each robot since the last round started.
    ready: BTreeMap<RobotId, Ready>,
    /// The `at` of each retired robot's retirement: it comes back at a later
    /// iteration (a closing and a return at one iteration would cancel).
    retired_at: BTreeMap<RobotId, u32>,
}

/// What the arena does at a Ready barrier.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Robots taking part in the round, ascending.
    pub participants: Vec<RobotId>,
    /// Ring changes to announce in the round's start, in order.
    pub changes: Vec<RingChange>,
    /// Retired robots once the changes apply, ascending.
    pub retired: Vec<RobotId>,
    /// Every participant is done: end the run instead of starting the round.
    pub done: bool,
}

impl Membership {
    pub fn new() -> Self {
        Self::default()
    }

    /// A robot's agent appeared (its liveliness token).
    pub fn appeared(&mut self, robot: RobotId) {
        self.alive.insert(robot);
    }

    /// A robot's agent went (token deleted): it is lost until its
    /// retirement is announced.
    pub fn gone(&mut self, robot: RobotId) {
        self.alive.remove(&robot);
        self.ready.remove(&robot);
        if !self.retired.contains(&robot) {
            self.lost.insert(robot);
        }
    }

    /// A robot that never appeared before the run started: retired at the
    /// first barrier like a lost one, so that it can join later.
    pub fn missing(&mut self, robot: RobotId) {
        if !self.alive.contains(&robot) && !self.retired.contains(&robot) {
            self.lost.insert(robot);
        }
    }

    /// An agent's Ready (the latest one of a robot counts).
    pub fn ready(&mut self, ready: Ready) {
        self.ready.insert(ready.robot, ready);
    }

    pub fn alive(&self) -> &BTreeSet<RobotId> {
        &self.alive
    }

    pub fn retired(&self) -> &BTreeSet<RobotId> {
        &self.retired
    }

    pub fn lost(&self) -> &BTreeSet<RobotId> {
        &self.lost
    }

    /// The largest round a (non-joining) Ready names: where an arena that
    /// starts in the middle of a run resumes.
    pub fn latest_round(&self) -> Option<u64> {
        self.ready.values().filter(|r| !r.joining).map(|r| r.round).max()
    }

    /// Takes over the retirements the agents ready for `round` hold (see
    /// the module doc): an arena resuming a running experiment at `round`
    /// calls it once, before it counts the missing robots.
    pub fn adopt_retired(&mut self, round: u64) {
        let held: BTreeSet<RobotId> = self
            .ready
            .values()
            .filter(|r| !r.joining && r.round == round)
            .flat_map(|r| r.retired.iter().copied())
            .collect();
        for robot in held {
            self.lost.remove(&robot);
            self.retired.insert(robot);
        }
    }

    /// Whether every live agent has said Ready (for `round`, an earlier one,
    /// or joining): the barrier is complete.
    pub fn complete(&self) -> bool {
        !self.alive.is_empty() && self.silent().next().is_none()
    }

    /// The live agents that have not said Ready since the last round started.
    pub fn silent(&self) -> impl Iterator<Item = RobotId> + '_ {
        self.alive.iter().copied().filter(|r| !self.ready.contains_key(r))
    }

    /// Whether a robot is in the swarm: alive, neither lost nor retired.
    pub fn member(&self, robot: RobotId) -> bool {
        self.alive.contains(&robot) && !self.lost.contains(&robot) && !self.retired.contains(&robot)
    }

    /// The iteration at which a lone change of `robot` takes effect: the
    /// largest earliest-acceptable iteration the members' Ready propose for
    /// it (their whole frontier when they propose nothing for it: they had
    /// not seen the change coming, and the frontier is always accepted),
    /// and for a return also the returning agent's frontier.
    fn earliest(&self, robot: RobotId, kind: ChangeKind) -> u32 {
        self.ready
            .values()
            .filter(|r| {
                (!r.joining && self.member(r.robot) && r.robot != robot)
                    || (r.robot == robot && kind == ChangeKind::Rejoin)
            })
            .map(|r| {
                if r.robot == robot {
                    return r.frontier;
                }
                r.proposals.iter().find(|p| p.robot == robot && p.kind == kind).map_or(r.frontier, |p| p.at)
            })
            .max()
            .unwrap_or(0)
    }

    /// Decides round `round` from what was heard. `complete`: the barrier
    /// is complete (see [`complete`](Self::complete)); only then are ring
    /// changes announced. The Readies heard are consumed.
    pub fn plan(&mut self, round: u64, complete: bool) -> Plan {
        let participants: Vec<RobotId> = self
            .ready
            .values()
            .filter(|r| !r.joining && r.round == round && self.member(r.robot))
            .map(|r| r.robot)
            .collect();
        let done = !participants.is_empty() && participants.iter().all(|r| self.ready[r].done);
        let mut changes = Vec::new();
        if complete && !done {
            let frontier = self.ready.values().map(|r| r.frontier).max().unwrap_or(0);
            // Joiners retired at an earlier barrier come back; the others
            // (lost now, or a joiner a restarted arena did not know was
            // retired) are retired now and come back at the next barrier.
            let joiners: Vec<RobotId> = self.ready.values().filter(|r| r.joining).map(|r| r.robot).collect();
            let back: Vec<RobotId> =
                joiners.iter().copied().filter(|r| self.retired.contains(r) && self.alive.contains(r)).collect();
            let mut leaving: BTreeSet<RobotId> = std::mem::take(&mut self.lost);
            leaving.extend(joiners.iter().copied().filter(|&r| self.member(r)));
            let single = leaving.len() + back.len() == 1;
            for robot in leaving {
                let at = if single { self.earliest(robot, ChangeKind::Retire) } else { frontier };
                changes.push(RingChange { robot, kind: ChangeKind::Retire, at });
                self.retired.insert(robot);
                self.retired_at.insert(robot, at);
            }
            for robot in back {
                let at = if single { self.earliest(robot, ChangeKind::Rejoin) } else { frontier };
                let at = at.max(self.retired_at.remove(&robot).map_or(0, |a| a + 1));
                changes.push(RingChange { robot, kind: ChangeKind::Rejoin, at });
                self.retired.remove(&robot);
            }
        }
        self.ready.retain(|_, r| !r.joining && r.round > round);
        Plan { participants, changes, retired: self.retired.iter().copied().collect(), done }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ready(robot: RobotId, round: u64, frontier: u32) -> Ready {
        Ready { robot, round, done: false, frontier, joining: false, proposals: Vec::new(), retired: Vec::new() }
    }

    fn joining(robot: RobotId, frontier: u32) -> Ready {
        Ready { robot, round: 0, done: false, frontier, joining: true, proposals: Vec::new(), retired: Vec::new() }
    }

    fn with(robots: &[RobotId]) -> Membership {
        let mut m = Membership::new();
        for &r in robots {
            m.appeared(r);
        }
        m
    }

    #[test]
    fn a_lost_robot_is_retired_at_the_largest_frontier_then_rejoins() {
        let mut m = with(&[0, 1, 2, 3]);
        m.gone(2);
        for (r, f) in [(0, 3), (1, 5), (3, 4)] {
            m.ready(ready(r, 7, f));
        }
        assert!(m.complete());
        let plan = m.plan(7, true);
        assert_eq!(plan.participants, vec![0, 1, 3]);
        assert_eq!(plan.changes, vec![RingChange { robot: 2, kind: ChangeKind::Retire, at: 5 }]);
        assert_eq!(plan.retired, vec![2]);
        // It comes back and says it is joining: rejoined, not a participant.
        m.appeared(2);
        m.ready(joining(2, 2));
        for (r, f) in [(0, 6), (1, 6), (3, 6)] {
            m.ready(ready(r, 8, f));
        }
        let plan = m.plan(8, m.complete());
        assert_eq!(plan.participants, vec![0, 1, 3]);
        assert_eq!(plan.changes, vec![RingChange { robot: 2, kind: ChangeKind::Rejoin, at: 6 }]);
        assert!(plan.retired.is_empty());
        // And takes part from the next round.
        for r in 0..4 {
            m.ready(ready(r, 9, 7));
        }
        assert_eq!(m.plan(9, m.complete()).participants, vec![0, 1, 2, 3]);
    }

    #[test]
    fn a_lone_change_takes_effect_at_the_largest_proposal_several_at_the_largest_frontier() {
        let propose = |robot, round, frontier, at| Ready {
            proposals: vec![RingChange { robot: 3, kind: ChangeKind::Retire, at }],
            ..ready(robot, round, frontier)
        };
        let mut m = with(&[0, 1, 2, 3]);
        m.gone(3);
        m.ready(propose(0, 5, 9, 0)); // no particle of robot 0 next to the loss
        m.ready(propose(1, 5, 9, 6));
        m.ready(ready(2, 5, 8)); // had not seen it go: its frontier counts
        let plan = m.plan(5, m.complete());
        assert_eq!(plan.changes, vec![RingChange { robot: 3, kind: ChangeKind::Retire, at: 8 }]);
        // Two at once: the largest frontier for both.
        let mut m = with(&[0, 1, 2, 3]);
        m.gone(2);
        m.gone(3);
        m.ready(propose(0, 5, 9, 1));
        m.ready(propose(1, 5, 7, 2));
        let plan = m.plan(5, m.complete());
        assert!(plan.changes.iter().all(|c| c.at == 9), "{:?}", plan.changes);
    }

    #[test]
    fn no_change_is_announced_before_the_barrier_is_complete() {
        let mut m = with(&[0, 1, 2]);
        m.gone(1);
        m.ready(ready(0, 4, 2));
        assert!(!m.complete());
        assert_eq!(m.silent().collect::<Vec<_>>(), vec![2], "the live agent that has not spoken");
        let plan = m.plan(4, m.complete());
        assert_eq!(plan.participants, vec![0]);
        assert!(plan.changes.is_empty(), "robot 2's frontier is unknown");
        m.ready(ready(0, 5, 2));
        m.ready(ready(2, 5, 3));
        let plan = m.plan(5, m.complete());
        assert_eq!(plan.changes, vec![RingChange { robot: 1, kind: ChangeKind::Retire, at: 3 }]);
    }

    #[test]
    fn a_robot_gone_and_back_before_the_barrier_is_still_retired_first() {
        let mut m = with(&[0, 1]);
        m.gone(1);
        m.appeared(1);
        m.ready(ready(0, 2, 1));
        m.ready(ready(1, 0, 0)); // restarted without a checkpoint: behind
        let plan = m.plan(2, m.complete());
        assert_eq!(plan.participants, vec![0]);
        assert_eq!(plan.changes, vec![RingChange { robot: 1, kind: ChangeKind::Retire, at: 1 }]);
    }

    #[test]
    fn a_joiner_a_new_arena_did_not_know_is_retired_then_rejoined() {
        let mut m = with(&[0, 1]);
        m.ready(ready(0, 12, 4));
        m.ready(joining(1, 3));
        assert_eq!(m.latest_round(), Some(12));
        let plan = m.plan(12, m.complete());
        assert_eq!(plan.changes, vec![RingChange { robot: 1, kind: ChangeKind::Retire, at: 4 }]);
        m.ready(ready(0, 13, 4));
        m.ready(joining(1, 3));
        let plan = m.plan(13, m.complete());
        // Back after the iteration its retirement took effect at.
        assert_eq!(plan.changes, vec![RingChange { robot: 1, kind: ChangeKind::Rejoin, at: 5 }]);
    }

    #[test]
    fn a_resuming_arena_adopts_the_retirements_of_the_agents_at_its_round_only() {
        let holding = |robot, round, retired: Vec<RobotId>| Ready { retired, ..ready(robot, round, 5) };
        let mut m = with(&[0, 1, 2, 3, 4]);
        // Robot 4 is dead and was retired by the old arena; robot 2 gave up
        // long ago (its resume point is old) and still thinks robot 3 is out.
        m.gone(4);
        for r in [0, 1, 3] {
            m.ready(holding(r, 20, vec![2, 4]));
        }
        m.ready(holding(2, 8, vec![3]));
        assert_eq!(m.latest_round(), Some(20));
        m.adopt_retired(20);
        let plan = m.plan(20, m.complete());
        assert_eq!(plan.participants, vec![0, 1, 3]);
        assert!(plan.changes.is_empty(), "nobody is retired twice: {:?}", plan.changes);
        assert_eq!(plan.retired, vec![2, 4], "robot 2 learns it is out; robot 3 stays in");
        // Told so, robot 2 says joining and is brought back.
        for r in [0, 1, 3] {
            m.ready(holding(r, 21, vec![2, 4]));
        }
        m.ready(joining(2, 3));
        let plan = m.plan(21, m.complete());
        assert_eq!(plan.changes.iter().map(|c| (c.robot, c.kind)).collect::<Vec<_>>(), vec![(2, ChangeKind::Rejoin)]);
        assert_eq!(plan.retired, vec![4]);
    }

    #[test]
    fn behind_agents_sit_out_and_the_run_ends_when_participants_are_done() {
        let mut m = with(&[0, 1, 2]);
        m.ready(ready(0, 9, 1));
        m.ready(ready(1, 8, 1));
        m.ready(Ready { done: true, ..ready(2, 9, 1) });
        let plan = m.plan(9, m.complete());
        assert_eq!(plan.participants, vec![0, 2]);
        assert!(!plan.done);
        m.ready(Ready { done: true, ..ready(0, 10, 10) });
        m.ready(Ready { done: true, ..ready(2, 10, 10) });
        m.ready(Ready { done: true, ..ready(1, 10, 10) });
        assert!(m.plan(10, m.complete()).done);
    }
}
