//! Who a particle counts when: its [`Link`]s to its neighbours, the best
//! candidate a neighbour shared ([`shared_best`], a lost neighbour's
//! legacy), and what stays of a retired particle ([`Frozen`]).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use protocol::{CandidateId, NeighbourUpdate};
use serde::{Deserialize, Serialize};

use super::PhaseId;
use crate::optim::candidate::Candidate;
use crate::optim::checkpoint;
use crate::optim::{IterationRecord, better};

/// One neighbour as a particle knows it: at which steps it counts (the
/// particle waits for its update and uses it), and what it last shared.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Link {
    /// Whether it counts before the first of `edges`.
    pub(super) initially: bool,
    /// Membership changes, by strictly ascending step: from the step on, the
    /// neighbour counts iff the flag says so. A later change overrides an
    /// earlier one from its step on (see [`Link::set_from`]).
    pub(super) edges: Vec<(PhaseId, bool)>,
    /// A lost neighbour: the first step at which it no longer counts.
    pub(super) until: Option<PhaseId>,
    /// The last update of this neighbour the particle used: what becomes
    /// its legacy if it is lost.
    #[serde(with = "checkpoint::updates_by_value::option")]
    pub(super) last: Option<Arc<NeighbourUpdate>>,
}

impl Link {
    /// A link of the ring the run starts with: it counts at every step.
    pub(super) fn original() -> Self {
        Self { initially: true, edges: Vec::new(), until: None, last: None }
    }

    /// A link that counts from `at` on.
    pub(super) fn starting(at: PhaseId) -> Self {
        Self { initially: false, edges: vec![(at, true)], until: None, last: None }
    }

    fn member(&self, k: PhaseId) -> bool {
        self.edges.iter().rev().find(|(s, _)| *s <= k).map_or(self.initially, |e| e.1)
    }

    /// Whether the neighbour counts at step `k`.
    pub fn counts(&self, k: PhaseId) -> bool {
        self.until.is_none_or(|u| k < u) && self.member(k)
    }

    /// The first step from `from` on at which the neighbour counts.
    pub(super) fn next_counting(&self, from: PhaseId) -> Option<PhaseId> {
        if self.counts(from) {
            return Some(from);
        }
        self.edges.iter().find(|&&(s, c)| s > from && c && self.until.is_none_or(|u| s < u)).map(|e| e.0)
    }

    /// Whether a counting stretch begins at step `k` (a new or returning
    /// neighbour's first step).
    pub(super) fn starts_at(&self, k: PhaseId) -> bool {
        self.edges.iter().any(|&(s, c)| s == k && c)
    }

    /// From `at` on the neighbour counts iff `counts` (whatever earlier
    /// changes said about those steps).
    pub(super) fn set_from(&mut self, at: PhaseId, counts: bool) {
        self.edges.retain(|(s, _)| *s < at);
        self.edges.push((at, counts));
    }

    /// Forgets the changes of steps before `now`.
    pub(super) fn compact(&mut self, now: PhaseId) {
        self.initially = self.member(now);
        self.edges.retain(|(s, _)| *s > now);
    }

    pub(super) fn is_lost(&self) -> bool {
        self.until.is_some()
    }
}

/// The records of a particle that was retired from its own group: they
/// still count in the group's history (its last one, frozen, from then on),
/// as a retired group's do in the swarm's
/// ([`crate::optim::merge_with_retired`]).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Frozen {
    pub particle: u32,
    pub(super) pending: VecDeque<IterationRecord>,
    pub(super) last: Option<IterationRecord>,
}

impl Frozen {
    /// Its record of iteration `t` (the group has taken those before `t`).
    pub fn record_for(&mut self, t: u32) -> Option<IterationRecord> {
        if self.pending.front().is_some_and(|r| r.iteration == t) {
            self.last = self.pending.pop_front();
            return self.last.clone();
        }
        self.last.as_ref().map(|r| r.frozen_at(t))
    }
}

/// The best of the candidates a neighbour announced as its own in an
/// update (its personal best, and for ocbaD also its position), with the
/// statistics the update carries.
pub(super) fn shared_best(update: &NeighbourUpdate) -> Option<Candidate> {
    let mut own: BTreeMap<CandidateId, Candidate> = BTreeMap::new();
    for e in update.entries.iter().filter(|e| e.id.particle == update.from) {
        own.entry(e.id).or_insert_with(|| Candidate::new(e.id, e.params.clone())).absorb(e.contributor, e.stats);
    }
    own.into_values().reduce(|a, b| {
        let (ta, tb) = (a.total(), b.total());
        if better(&tb, b.id, &ta, a.id) { b } else { a }
    })
}
