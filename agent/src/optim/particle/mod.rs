//! One particle of a distributed algorithm (PSO std, rep, pbest, ocbaD) as
//! an ask/tell state machine that only talks to its ring neighbours.
//!
//! An iteration is a sequence of phases; a (iteration, phase) pair is a
//! [`PhaseId`]. In each phase the particle asks for some evaluations; when all
//! are answered it folds them into its statistics (in request order), sends
//! one [`NeighbourUpdate`] for the step and waits until it holds the update
//! of the same step from every neighbour that counts at that step. It then
//! processes them (by sender) and starts the next phase or iteration.
//! Updates of later steps are kept until their turn, updates of earlier ones
//! are stale and dropped, and a repeated update is ignored: the result
//! depends only on the contents of the messages, never on when they arrive.
//!
//! * std / rep / pbest: one phase. Evaluate the new position (once, or k
//!   times for rep; pbest also re-evaluates the personal best once), update
//!   the personal best, share it, then move towards the best personal best
//!   of the neighbourhood.
//! * ocbaD (figure 11.2): phase 0 evaluates the new position n_0 times and
//!   shares the particle's two candidates (position and personal best) with
//!   every contribution known to them; this tells the neighbours which
//!   candidates the neighbourhood has. Each later phase allocates Delta
//!   samples over the neighbourhood's candidates with OCBA, evaluates them
//!   and shares the particle's candidates again plus its own contributions
//!   to its neighbours' candidates. After the last phase: personal best,
//!   neighbourhood best, move.
//!
//! # Who counts when: links
//! A particle's neighbourhood is a set of [`Link`]s, each saying at which
//! steps that neighbour counts. Without faults every link is the ring's and
//! counts at every step. The fault rules of [`Group`](super::Group)
//! (`retire`, `rejoin`, `fast_forward`) change links only in two ways, which
//! is what keeps the particles deadlock-free and their histories
//! independent of timing:
//!
//! * a **lost** neighbour's link ends at the first step at which it counts
//!   and its update is not held (it will never come): the particle uses
//!   everything the lost particle sent and waits for nothing more from it;
//! * every other change (a new neighbour when the ring closes, a neighbour
//!   that is no longer one when a particle comes back) takes effect at the
//!   first phase of an iteration `at` that neither end has started, given
//!   by the caller and the same for both ends, so both ends agree at every
//!   step on whether they count each other, and nothing either sent before
//!   the change is needed by the other afterwards.
//!
//! # Modules
//! `settings` (what every machine of a run shares, [`PhaseId`]), `links`
//! ([`Link`], [`Frozen`], [`shared_best`]), `phases` (the phases of an
//! iteration, by algorithm), `faults` (the particle's side of the ring
//! changes), `restore` (the checks of a restored state).

mod faults;
mod links;
mod phases;
mod restore;
mod settings;

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use protocol::{CandidateId, NeighbourUpdate, ParticleState};
use serde::{Deserialize, Serialize};

use super::candidate::Candidate;
use super::checkpoint;
use super::pool;
use super::pso::Motion;
use super::{Belief, EvalKey, IterationRecord, Request, TellError};
pub(crate) use links::Frozen;
use links::{Link, shared_best};
pub use settings::PhaseId;
pub(crate) use settings::Settings;

/// Updates held until their step comes, by sender. The `Arc`s share one
/// delivered update between the particles of a group; a checkpoint stores
/// them by value (see [`checkpoint::updates_by_value`]).
pub(crate) type Inbox = BTreeMap<PhaseId, BTreeMap<u32, Arc<NeighbourUpdate>>>;

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    /// Some requests of the current phase are unanswered.
    Evaluating,
    /// The phase's update is sent; waiting for the neighbours'.
    Waiting,
    Done,
}

/// An update to send and the particles it is for.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Sent {
    pub update: Arc<NeighbourUpdate>,
    /// Ascending.
    pub to: Vec<u32>,
}

/// The whole state of a particle between two calls (all of it goes into a
/// checkpoint). Its randomness is not state: every draw comes from a
/// generator built from (seed, particle, iteration) when it is needed.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Particle {
    index: u32,
    /// Its neighbours, past the ones whose links have ended.
    links: BTreeMap<u32, Link>,
    /// The legacy rule: the best candidate each lost neighbour last shared,
    /// frozen, kept in every neighbourhood-best computation from then on.
    legacy: BTreeMap<u32, Candidate>,
    motion: Motion,
    position: CandidateId,
    pbest: Option<CandidateId>,
    /// Own position and personal best, and (ocbaD) the neighbourhood's
    /// candidates of the current iteration.
    table: BTreeMap<CandidateId, Candidate>,
    iteration: u32,
    phase: u32,
    /// ocbaD: samples of this iteration's budget not yet allocated.
    remaining: u32,
    stage: Stage,
    /// Requests of `pending` not answered yet.
    unanswered: usize,
    /// Requests of the current phase by index, with their answer once told.
    pending: BTreeMap<u64, (CandidateId, Option<f64>)>,
    #[serde(with = "checkpoint::updates_by_value::inbox")]
    inbox: Inbox,
    /// Updates produced by the last call, until the group takes them (so
    /// always empty between two calls to the group, and not stored).
    #[serde(skip)]
    sent: Vec<Sent>,
    next_index: u64,
    evaluations: u64,
    /// Records of finished iterations the group has not taken yet.
    records: VecDeque<IterationRecord>,
    /// The last record the group took (what the particle's history repeats
    /// if it is retired).
    last_record: Option<IterationRecord>,
    /// Iterations it skipped (fast-forward), included in `iteration`.
    skipped: u32,
}

impl Particle {
    /// Evaluations this particle was told so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// A particle at its first iteration: at section 3.6.1's random
    /// position and velocity, or at the state `start` carries from another
    /// run (section 5.7, [`pool`](crate::optim::pool)).
    pub fn new(index: u32, neighbours: Vec<u32>, settings: &Settings, start: Option<&ParticleState>) -> Self {
        let motion = match start {
            Some(s) => pool::carried_motion(s),
            None => Motion::initial(&settings.pso, settings.seed, index),
        };
        let position = CandidateId { particle: index, serial: 0 };
        let mut table = BTreeMap::new();
        table.insert(position, Candidate::new(position, motion.position.clone()));
        let carried = start.and_then(|s| pool::carried_best(index, s));
        let pbest = carried.as_ref().map(|c| c.id);
        if let Some(c) = carried {
            table.insert(c.id, c);
        }
        let mut p = Self {
            index,
            links: neighbours.into_iter().map(|n| (n, Link::original())).collect(),
            legacy: BTreeMap::new(),
            motion,
            position,
            pbest,
            table,
            iteration: 0,
            phase: 0,
            remaining: 0,
            stage: Stage::Evaluating,
            unanswered: 0,
            pending: BTreeMap::new(),
            inbox: BTreeMap::new(),
            sent: Vec::new(),
            next_index: 0,
            evaluations: 0,
            records: VecDeque::new(),
            last_record: None,
            skipped: 0,
        };
        p.begin_iteration(settings);
        p
    }

    pub fn index(&self) -> u32 {
        self.index
    }

    pub fn done(&self) -> bool {
        self.stage == Stage::Done
    }

    /// The step the particle is in.
    pub fn step(&self) -> PhaseId {
        PhaseId::new(self.iteration, self.phase)
    }

    /// The neighbours whose updates it waits for in its current step.
    pub fn neighbours(&self) -> Vec<u32> {
        if self.done() {
            return Vec::new();
        }
        let now = self.step();
        self.links.iter().filter(|(_, l)| l.counts(now)).map(|(&n, _)| n).collect()
    }

    /// The live neighbours it needs updates from, now or at a later step.
    pub fn peers(&self) -> impl Iterator<Item = u32> + '_ {
        let now = self.step();
        self.links
            .iter()
            .filter(move |(_, l)| !self.done() && !l.is_lost() && l.next_counting(now).is_some())
            .map(|(&n, _)| n)
    }

    /// Its state for a later run to start from (section 5.7): where it is,
    /// how it moves and its personal best with every sample held.
    pub fn final_state(&self) -> ParticleState {
        pool::state_of(self.index, &self.motion, self.pbest.map(|id| &self.table[&id]))
    }

    /// Its personal best with the statistics it holds.
    pub fn personal_best(&self) -> Option<Belief> {
        self.pbest.map(|id| self.table[&id].belief())
    }

    /// The legacy candidates of its lost neighbours.
    pub fn legacy(&self) -> impl Iterator<Item = Belief> + '_ {
        self.legacy.values().map(Candidate::belief)
    }

    /// The best of what its neighbourhood-best computation can draw on now:
    /// its own personal best, the candidates its neighbours last shared and
    /// the legacy of the lost ones.
    pub fn neighbourhood_best(&self) -> Option<Belief> {
        let shared = self.links.values().filter_map(|l| l.last.as_deref()).filter_map(shared_best).map(|c| c.belief());
        self.personal_best()
            .into_iter()
            .chain(shared)
            .chain(self.legacy())
            .reduce(|a, b| if b.beats(&a) { b } else { a })
    }

    /// The oldest record of a finished iteration not taken yet.
    pub fn next_record(&self) -> Option<&IterationRecord> {
        self.records.front()
    }

    /// Removes the oldest record (see [`next_record`](Self::next_record)).
    pub fn take_record(&mut self) -> Option<IterationRecord> {
        let r = self.records.pop_front();
        if r.is_some() {
            self.last_record.clone_from(&r);
        }
        r
    }

    /// Unanswered requests of the current phase, by index.
    pub fn requests(&self) -> impl Iterator<Item = Request> + '_ {
        self.pending.iter().filter(|(_, (_, v))| v.is_none()).map(|(&index, &(candidate, _))| Request {
            key: EvalKey { particle: self.index, index },
            candidate,
            params: self.table[&candidate].params.clone(),
        })
    }

    pub fn tell(&mut self, settings: &Settings, index: u64, fitness: f64) -> Result<(), TellError> {
        if !fitness.is_finite() {
            return Err(TellError::NotFinite(fitness));
        }
        let slot = self.pending.get_mut(&index).ok_or(TellError::UnknownRequest { particle: self.index, index })?;
        if slot.1.is_some() {
            return Err(TellError::AlreadyAnswered { particle: self.index, index });
        }
        slot.1 = Some(fitness);
        self.unanswered -= 1;
        if self.unanswered == 0 {
            self.finish_phase(settings);
        }
        Ok(())
    }

    /// Keeps an update from a neighbour for its step. Returns whether it was
    /// new: stale and repeated updates are dropped, and so are updates of
    /// steps at which the sender does not count, and updates more than one
    /// iteration ahead, which no neighbour can send (a neighbour that counts
    /// is at most one phase ahead) except as its first update after a ring
    /// change (it cannot go further without this particle's), so the inbox
    /// stays bounded.
    pub fn receive(&mut self, update: &Arc<NeighbourUpdate>) -> bool {
        let k = PhaseId::new(update.iteration, update.phase);
        let now = self.step();
        if self.stage == Stage::Done || k < now {
            return false;
        }
        let Some(link) = self.links.get(&update.from) else {
            return false;
        };
        // A counting neighbour is at most one phase ahead, or at the first
        // step from which it counts (again: a neighbour that came back may
        // be far ahead while its old self still counts here), which it
        // cannot pass alone.
        if !link.counts(k)
            || (k.iteration > self.iteration.saturating_add(1)
                && link.next_counting(now) != Some(k)
                && !link.starts_at(k))
        {
            return false;
        }
        let slot = self.inbox.entry(k).or_default();
        if slot.contains_key(&update.from) {
            return false;
        }
        slot.insert(update.from, Arc::clone(update));
        true
    }

    /// Updates produced since the last call.
    pub fn take_sent(&mut self) -> Vec<Sent> {
        std::mem::take(&mut self.sent)
    }

    /// Ends the links that can no longer count; a lost neighbour's last
    /// shared candidate becomes its legacy.
    fn tidy_links(&mut self) {
        if self.done() {
            return;
        }
        let now = self.step();
        let ended: Vec<u32> =
            self.links.iter().filter(|(_, l)| l.next_counting(now).is_none()).map(|(&n, _)| n).collect();
        for n in ended {
            let link = self.links.remove(&n).expect("listed");
            if link.is_lost()
                && let Some(c) = link.last.as_deref().and_then(shared_best)
            {
                self.legacy.insert(n, c);
            }
        }
        for l in self.links.values_mut() {
            l.compact(now);
        }
    }
}
