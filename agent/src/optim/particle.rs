//! One particle of a distributed algorithm (PSO std, rep, pbest, ocbaD) as
//! an ask/tell state machine that only talks to its ring neighbours.
//!
//! An iteration is a sequence of phases; a (iteration, phase) pair is a
//! [`Step`]. In each phase the particle asks for some evaluations; when all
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

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use protocol::{CandidateId, NeighbourUpdate, Stats, Validate};
use serde::{Deserialize, Serialize};

use super::candidate::Candidate;
use super::checkpoint::{self, Inconsistent};
use super::config::{Algorithm, OptimizerConfig, PsoConfig};
use super::pso::Motion;
use super::{Belief, EvalKey, IterationRecord, Request, TellError, better, ocba};

/// A point in a particle's sequence of phases: (iteration, phase). Steps
/// compare in the order a particle goes through them.
pub type Step = (u32, u32);

/// What every machine of a run shares. The [`Group`](super::Group) owns the
/// one copy and lends it to its particles (or to the central machine) on
/// every call, so a checkpoint holds it once.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Settings {
    pub pso: PsoConfig,
    /// Serialised through a mirror type: the configuration's own serde form
    /// is an internally tagged enum (for TOML), which bincode cannot read.
    #[serde(with = "checkpoint::algorithm_by_variant")]
    pub algorithm: Algorithm,
    pub iterations: u32,
    pub seed: u64,
}

impl Settings {
    /// The settings of a run of `config` with `seed` (N_i resolved).
    pub fn of(config: &OptimizerConfig, seed: u64) -> Self {
        Self { pso: config.pso.clone(), algorithm: config.algorithm, iterations: config.iterations(), seed }
    }

    /// Phases per iteration: one, or for ocbaD the n_0 phase and one per
    /// Delta samples of the rest of the iteration's budget.
    pub fn phases(&self) -> u32 {
        match self.algorithm {
            Algorithm::OcbaD { iteration_budget, initial_samples, delta } => {
                1 + (iteration_budget - initial_samples).div_ceil(delta)
            }
            _ => 1,
        }
    }

    /// The step after `step`.
    pub fn next(&self, (iteration, phase): Step) -> Step {
        if phase + 1 < self.phases() { (iteration, phase + 1) } else { (iteration.saturating_add(1), 0) }
    }

    /// The first step after the run.
    pub fn end(&self) -> Step {
        (self.iterations, 0)
    }
}

/// Updates held until their step comes, by sender. The `Arc`s share one
/// delivered update between the particles of a group; a checkpoint stores
/// them by value (see [`checkpoint::updates_by_value`]).
pub(crate) type Inbox = BTreeMap<Step, BTreeMap<u32, Arc<NeighbourUpdate>>>;

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    /// Some requests of the current phase are unanswered.
    Evaluating,
    /// The phase's update is sent; waiting for the neighbours'.
    Waiting,
    Done,
}

/// One neighbour as a particle knows it: at which steps it counts (the
/// particle waits for its update and uses it), and what it last shared.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Link {
    /// Whether it counts before the first of `edges`.
    initially: bool,
    /// Membership changes, by strictly ascending step: from the step on, the
    /// neighbour counts iff the flag says so. A later change overrides an
    /// earlier one from its step on (see [`Link::set_from`]).
    edges: Vec<(Step, bool)>,
    /// A lost neighbour: the first step at which it no longer counts.
    until: Option<Step>,
    /// The last update of this neighbour the particle used: what becomes
    /// its legacy if it is lost.
    #[serde(with = "checkpoint::updates_by_value::option")]
    last: Option<Arc<NeighbourUpdate>>,
}

impl Link {
    /// A link of the ring the run starts with: it counts at every step.
    fn original() -> Self {
        Self { initially: true, edges: Vec::new(), until: None, last: None }
    }

    /// A link that counts from `at` on.
    fn starting(at: Step) -> Self {
        Self { initially: false, edges: vec![(at, true)], until: None, last: None }
    }

    fn member(&self, k: Step) -> bool {
        self.edges.iter().rev().find(|(s, _)| *s <= k).map_or(self.initially, |e| e.1)
    }

    /// Whether the neighbour counts at step `k`.
    pub fn counts(&self, k: Step) -> bool {
        self.until.is_none_or(|u| k < u) && self.member(k)
    }

    /// The first step from `from` on at which the neighbour counts.
    fn next_counting(&self, from: Step) -> Option<Step> {
        if self.counts(from) {
            return Some(from);
        }
        self.edges.iter().find(|&&(s, c)| s > from && c && self.until.is_none_or(|u| s < u)).map(|e| e.0)
    }

    /// Whether a counting stretch begins at step `k` (a new or returning
    /// neighbour's first step).
    fn starts_at(&self, k: Step) -> bool {
        self.edges.iter().any(|&(s, c)| s == k && c)
    }

    /// From `at` on the neighbour counts iff `counts` (whatever earlier
    /// changes said about those steps).
    fn set_from(&mut self, at: Step, counts: bool) {
        self.edges.retain(|(s, _)| *s < at);
        self.edges.push((at, counts));
    }

    /// Forgets the changes of steps before `now`.
    fn compact(&mut self, now: Step) {
        self.initially = self.member(now);
        self.edges.retain(|(s, _)| *s > now);
    }

    fn is_lost(&self) -> bool {
        self.until.is_some()
    }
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

/// The records of a particle that was retired from its own group: they
/// still count in the group's history (its last one, frozen, from then on),
/// as a retired group's do in the swarm's ([`super::merge_with_retired`]).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Frozen {
    pub particle: u32,
    pending: VecDeque<IterationRecord>,
    last: Option<IterationRecord>,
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

    pub(crate) fn check(&self, recorded: usize) -> Result<(), Inconsistent> {
        checkpoint::ensure(
            self.pending.iter().enumerate().all(|(k, r)| r.iteration as usize == recorded + k)
                && self.last.as_ref().is_none_or(|r| (r.iteration as usize) < recorded),
            || format!("retired particle {} has bad records", self.particle),
        )
    }
}

/// The best of the candidates a neighbour announced as its own in an
/// update (its personal best, and for ocbaD also its position), with the
/// statistics the update carries.
fn shared_best(update: &NeighbourUpdate) -> Option<Candidate> {
    let mut own: BTreeMap<CandidateId, Candidate> = BTreeMap::new();
    for e in update.entries.iter().filter(|e| e.id.particle == update.from) {
        own.entry(e.id).or_insert_with(|| Candidate::new(e.id, e.params.clone())).absorb(e.contributor, e.stats);
    }
    own.into_values().reduce(|a, b| {
        let (ta, tb) = (a.total(), b.total());
        if better(&tb, b.id, &ta, a.id) { b } else { a }
    })
}

impl Particle {
    /// Evaluations this particle was told so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    pub fn new(index: u32, neighbours: Vec<u32>, settings: &Settings) -> Self {
        let motion = Motion::initial(&settings.pso, settings.seed, index);
        let position = CandidateId { particle: index, serial: 0 };
        let mut table = BTreeMap::new();
        table.insert(position, Candidate::new(position, motion.position.clone()));
        let mut p = Self {
            index,
            links: neighbours.into_iter().map(|n| (n, Link::original())).collect(),
            legacy: BTreeMap::new(),
            motion,
            position,
            pbest: None,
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
    pub fn step(&self) -> Step {
        (self.iteration, self.phase)
    }

    /// The smallest iteration from which a ring change may involve this
    /// particle: one it has not started (the run's end once done), and for
    /// a lost neighbour coming back, not before its link has ended.
    pub fn frontier(&self, settings: &Settings) -> u32 {
        if self.done() {
            return settings.iterations;
        }
        let lost = self.links.values().filter_map(|l| l.until).map(|(t, phase)| t + u32::from(phase > 0));
        lost.fold(self.iteration + 1, u32::max)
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

    /// Checks the invariants the methods rely on (a restored checkpoint must
    /// satisfy them, or the particle could panic or silently diverge).
    /// `recorded`: how many iteration records the group has already taken.
    pub fn check(&self, settings: &Settings, recorded: usize) -> Result<(), Inconsistent> {
        let who = self.index;
        let population = settings.pso.population as u32;
        let dimension = settings.pso.dimension;
        let ocbad = matches!(settings.algorithm, Algorithm::OcbaD { .. });
        let end = settings.end();
        for (&n, l) in &self.links {
            checkpoint::ensure(
                n < population
                    && n != who
                    && l.edges.windows(2).all(|w| w[0].0 < w[1].0)
                    && l.edges.iter().all(|e| e.0 <= end && e.0.1 < settings.phases())
                    && l.until.is_none_or(|u| u <= end && u.1 < settings.phases())
                    && l.last.as_ref().is_none_or(|u| {
                        u.from == n && u.validate().is_ok() && u.entries.iter().all(|e| e.params.len() == dimension)
                    }),
                || format!("particle {who} has a bad link to {n}"),
            )?;
        }
        for (&n, c) in &self.legacy {
            checkpoint::ensure(n < population && n != who && c.id.particle == n, || {
                format!("particle {who} holds a bad legacy candidate {:?} of {n}", c.id)
            })?;
            c.check(dimension).map_err(|e| e.context(format!("particle {who}")))?;
        }
        self.motion.check(dimension).map_err(|e| e.context(format!("particle {who}")))?;
        checkpoint::ensure(self.iteration < settings.iterations, || {
            format!("particle {who} is at iteration {} of {}", self.iteration, settings.iterations)
        })?;
        let position = CandidateId { particle: who, serial: self.iteration };
        checkpoint::ensure(self.position == position, || {
            format!("particle {who} at iteration {} has position {:?}", self.iteration, self.position)
        })?;
        for (id, c) in &self.table {
            checkpoint::ensure(c.id == *id && c.id.particle < population, || {
                format!("particle {who} holds candidate {:?} under {:?}", c.id, id)
            })?;
            c.check(dimension).map_err(|e| e.context(format!("particle {who}")))?;
        }
        // (Once done, only the personal best is kept.)
        checkpoint::ensure(self.done() || self.table.contains_key(&self.position), || {
            format!("particle {who} does not hold its position {:?}", self.position)
        })?;
        let finished = self.iteration + u32::from(self.done());
        checkpoint::ensure(self.skipped <= finished, || {
            format!("particle {who} skipped {} of {finished} iterations", self.skipped)
        })?;
        let needs_pbest = finished > self.skipped || (self.stage == Stage::Waiting && !ocbad);
        match self.pbest {
            Some(pbest) => checkpoint::ensure(pbest.particle == who && self.table.contains_key(&pbest), || {
                format!("particle {who} does not hold its personal best {pbest:?}")
            })?,
            None => checkpoint::ensure(!needs_pbest, || format!("particle {who} has no personal best"))?,
        }
        let open = self.pending.values().filter(|(_, v)| v.is_none()).count();
        let consistent = match self.stage {
            Stage::Evaluating => open > 0 && open == self.unanswered,
            Stage::Waiting | Stage::Done => self.pending.is_empty() && self.unanswered == 0,
        };
        checkpoint::ensure(consistent, || {
            format!(
                "particle {who} is {:?} with {} requests, {open} of them open, {} counted unanswered",
                self.stage,
                self.pending.len(),
                self.unanswered
            )
        })?;
        for (&index, (candidate, value)) in &self.pending {
            checkpoint::ensure(
                index < self.next_index && self.table.contains_key(candidate) && value.is_none_or(f64::is_finite),
                || format!("particle {who} has a bad request {index} for {candidate:?}"),
            )?;
        }
        let phases_ok = match settings.algorithm {
            Algorithm::OcbaD { iteration_budget, initial_samples, .. } => {
                self.remaining <= iteration_budget - initial_samples && self.phase < settings.phases()
            }
            _ => self.phase == 0 && self.remaining == 0,
        };
        checkpoint::ensure(phases_ok, || {
            format!("particle {who} is in phase {} with {} samples left", self.phase, self.remaining)
        })?;
        let now = self.step();
        for (&k, by_sender) in &self.inbox {
            for (&from, u) in by_sender {
                let link = self.links.get(&from);
                checkpoint::ensure(
                    k >= now
                        && u.from == from
                        && (u.iteration, u.phase) == k
                        && link.is_some_and(|l| {
                            l.counts(k) && (k.0 <= self.iteration.saturating_add(1) || l.next_counting(now) == Some(k))
                        })
                        && u.validate().is_ok()
                        && u.entries.iter().all(|e| e.params.len() == dimension),
                    || {
                        format!(
                            "particle {who} at {}/{} holds a bad update from {from} for {}/{}",
                            self.iteration, self.phase, k.0, k.1
                        )
                    },
                )?;
            }
        }
        checkpoint::ensure(self.sent.is_empty(), || format!("particle {who} has updates its group has not taken"))?;
        checkpoint::ensure(
            recorded + self.records.len() == finished as usize
                && self.records.iter().enumerate().all(|(k, r)| r.iteration as usize == recorded + k)
                && self.last_record.as_ref().map_or(recorded == 0, |r| r.iteration as usize + 1 == recorded),
            || {
                format!(
                    "particle {who} has finished {finished} iterations, but {recorded} + {} are recorded",
                    self.records.len()
                )
            },
        )?;
        Ok(())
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

    /// What stays of the particle in its group's history once it is retired.
    pub fn into_frozen(self) -> Frozen {
        Frozen { particle: self.index, pending: self.records, last: self.last_record }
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
        let k = (update.iteration, update.phase);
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
            || (k.0 > self.iteration.saturating_add(1) && link.next_counting(now) != Some(k) && !link.starts_at(k))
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

    /// Processes the neighbours' updates of the current step once all are
    /// in. Returns whether it did.
    pub fn advance(&mut self, settings: &Settings) -> bool {
        if self.stage != Stage::Waiting {
            return false;
        }
        let key = self.step();
        let required: Vec<u32> = self.links.iter().filter(|(_, l)| l.counts(key)).map(|(&n, _)| n).collect();
        let held = self.inbox.get(&key);
        if !required.iter().all(|n| held.is_some_and(|h| h.contains_key(n))) {
            return false;
        }
        let mut by_sender = self.inbox.remove(&key).unwrap_or_default();
        let updates: Vec<Arc<NeighbourUpdate>> =
            required.iter().map(|n| by_sender.remove(n).expect("checked above")).collect();
        for u in &updates {
            self.links.get_mut(&u.from).expect("a counting link").last = Some(Arc::clone(u));
        }
        match settings.algorithm {
            Algorithm::OcbaD { delta, .. } => self.advance_ocbad(settings, &updates, delta),
            _ => {
                // The best personal best of the neighbourhood: own, one a
                // neighbour shared (its own candidate), or a lost neighbour's
                // legacy.
                let own = &self.table[&self.pbest.expect("set after the first phase")];
                let (mut best_stats, mut best_id, mut best_params) = (own.total(), own.id, &own.params);
                for e in updates.iter().flat_map(|u| u.entries.iter().filter(move |e| e.id.particle == u.from)) {
                    if better(&e.stats, e.id, &best_stats, best_id) {
                        (best_stats, best_id, best_params) = (e.stats, e.id, &e.params);
                    }
                }
                for c in self.legacy.values() {
                    let stats = c.total();
                    if better(&stats, c.id, &best_stats, best_id) {
                        (best_stats, best_id, best_params) = (stats, c.id, &c.params);
                    }
                }
                let nbest = best_params.clone();
                self.end_iteration(settings, &nbest);
            }
        }
        self.tidy_links();
        true
    }

    fn advance_ocbad(&mut self, settings: &Settings, updates: &[Arc<NeighbourUpdate>], delta: u32) {
        if self.phase == 0 {
            // The neighbourhood's candidates of this iteration are those the
            // neighbours announce as their own.
            for u in updates {
                for e in u.entries.iter().filter(|e| e.id.particle == u.from) {
                    self.table.entry(e.id).or_insert_with(|| Candidate::new(e.id, e.params.clone()));
                }
            }
        }
        for u in updates {
            for e in &u.entries {
                if let Some(c) = self.table.get_mut(&e.id) {
                    c.absorb(e.contributor, e.stats);
                }
            }
        }
        if self.remaining > 0 {
            let step = delta.min(self.remaining);
            self.remaining -= step;
            let candidates: Vec<(CandidateId, protocol::Stats)> =
                self.table.iter().map(|(&id, c)| (id, c.total())).collect();
            let allocation = ocba::allocate(&candidates, step as u64);
            self.phase += 1;
            for ((id, _), n) in candidates.iter().zip(allocation) {
                self.ask(*id, n as u32);
            }
            self.stage = Stage::Evaluating;
            return;
        }
        self.update_pbest();
        // The statistics of a lost neighbour's candidates gathered this
        // iteration stay with its legacy when the table is emptied.
        for c in self.legacy.values_mut() {
            if let Some(held) = self.table.get(&c.id) {
                for e in held.entries() {
                    c.absorb(e.contributor, e.stats);
                }
            }
        }
        // The neighbourhood best: the best of the neighbourhood's personal
        // bests once updated, which is the best of all its candidates (and
        // of the lost neighbours' legacy).
        let nbest = self
            .table
            .values()
            .chain(self.legacy.values())
            .map(Candidate::belief)
            .reduce(|a, b| if b.beats(&a) { b } else { a })
            .expect("own candidates are in the table");
        self.end_iteration(settings, &nbest.params);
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

    /// Why a ring change at iteration `at` cannot involve this particle, if
    /// it cannot: the particle has started `at` (or is done), or a lost
    /// neighbour in `rejoining` still counts at `at` (its old updates could
    /// be taken for its new ones).
    pub fn too_late(&self, settings: &Settings, at: u32, rejoining: &[u32]) -> Option<u32> {
        if self.done() {
            return Some(settings.iterations);
        }
        if self.iteration >= at {
            return Some(self.iteration);
        }
        rejoining.iter().filter_map(|n| self.links.get(n)?.until).any(|u| u > (at, 0)).then_some(self.iteration)
    }

    /// Applies a ring change (checked with [`too_late`](Self::too_late)):
    /// links to `lost` neighbours end after what they sent; `gains` count
    /// and `drops` stop counting from step (`at`, 0); a gained neighbour
    /// that was lost (it comes back) counts again from there.
    pub fn change(
        &mut self,
        settings: &Settings,
        at: u32,
        gains: &[u32],
        drops: &[u32],
        lost: &std::collections::BTreeSet<u32>,
    ) {
        if self.done() {
            return;
        }
        let lost_here: Vec<u32> = self.links.keys().copied().filter(|n| lost.contains(n)).collect();
        for l in lost_here {
            let until = self.lost_until(settings, l);
            let link = self.links.get_mut(&l).expect("listed");
            link.until = Some(until);
            for (k, by_sender) in self.inbox.iter_mut() {
                if *k >= until {
                    by_sender.remove(&l);
                }
            }
        }
        self.inbox.retain(|_, by_sender| !by_sender.is_empty());
        let cut = (at, 0);
        if at < settings.iterations {
            for n in drops {
                if let Some(link) = self.links.get_mut(n) {
                    link.set_from(cut, false);
                }
            }
            for &n in gains {
                let link = self.links.entry(n).or_insert_with(|| Link {
                    initially: false,
                    edges: Vec::new(),
                    until: None,
                    last: None,
                });
                // A lost neighbour coming back: its old self counted up to
                // where its updates ended (no later than `at`, checked), its
                // new self counts from `at`.
                if let Some(u) = link.until.take() {
                    link.set_from(u, false);
                }
                link.set_from(cut, true);
            }
        }
        self.tidy_links();
    }

    /// The first step from now at which lost neighbour `l` counts but its
    /// update is not held: where its link ends.
    fn lost_until(&self, settings: &Settings, l: u32) -> Step {
        let link = &self.links[&l];
        let mut k = self.step();
        loop {
            let Some(c) = link.next_counting(k) else {
                return k;
            };
            if c >= settings.end() || !self.inbox.get(&c).is_some_and(|h| h.contains_key(&l)) {
                return c.min(settings.end());
            }
            k = settings.next(c);
        }
    }

    /// Skips to the start of iteration `at` (not before the current one,
    /// before the end; checked by the group) with `neighbours`, all counting
    /// from there. The particle keeps its position and velocity, its
    /// personal best and every sample of its own candidates (answered
    /// requests of the interrupted phase are folded in, the others
    /// dropped); the neighbourhood's candidates of the interrupted
    /// iteration and what it held from its old neighbours are dropped (they
    /// are out of date). The skipped iterations are recorded as such
    /// (`skipped`), with its unchanged personal best as their belief.
    pub fn fast_forward(&mut self, settings: &Settings, at: u32, neighbours: &[u32]) {
        for (_, (candidate, value)) in std::mem::take(&mut self.pending) {
            if let Some(v) = value {
                self.table.get_mut(&candidate).expect("asked candidates are in the table").push(self.index, v);
                self.evaluations += 1;
            }
        }
        self.unanswered = 0;
        let own = self.index;
        self.table.retain(|id, _| id.particle == own);
        if self.position.serial != at {
            let mut c = self.table.remove(&self.position).expect("an unfinished particle holds its position");
            let old = c.id;
            c.id = CandidateId { particle: own, serial: at };
            self.position = c.id;
            // The position may also be the personal best: one candidate,
            // one new name.
            if self.pbest == Some(old) {
                self.pbest = Some(c.id);
            }
            self.table.insert(c.id, c);
        }
        let best = self.personal_best().unwrap_or_else(|| Belief {
            id: self.position,
            params: self.motion.position.clone(),
            stats: Stats::EMPTY,
        });
        for t in self.iteration..at {
            self.records.push_back(IterationRecord {
                iteration: t,
                evaluations: self.evaluations,
                best: best.clone(),
                skipped: true,
            });
        }
        self.skipped += at - self.iteration;
        self.iteration = at;
        self.links = neighbours.iter().map(|&n| (n, Link::starting((at, 0)))).collect();
        self.inbox.clear();
        self.sent.clear();
        self.begin_iteration(settings);
    }

    fn ask(&mut self, candidate: CandidateId, times: u32) {
        for _ in 0..times {
            self.unanswered += 1;
            self.pending.insert(self.next_index, (candidate, None));
            self.next_index += 1;
        }
    }

    fn begin_iteration(&mut self, settings: &Settings) {
        self.phase = 0;
        self.stage = Stage::Evaluating;
        match settings.algorithm {
            Algorithm::Std => self.ask(self.position, 1),
            Algorithm::Rep { evaluations } => self.ask(self.position, evaluations),
            Algorithm::Pbest => {
                self.ask(self.position, 1);
                if let Some(pbest) = self.pbest {
                    self.ask(pbest, 1);
                }
            }
            Algorithm::OcbaD { iteration_budget, initial_samples, .. } => {
                self.ask(self.position, initial_samples);
                self.remaining = iteration_budget - initial_samples;
            }
            Algorithm::OcbaC { .. } => unreachable!("ocbaC is centralised"),
        }
    }

    /// All requests of the phase are answered: fold them, share, wait.
    fn finish_phase(&mut self, settings: &Settings) {
        for (_, (candidate, value)) in std::mem::take(&mut self.pending) {
            let value = value.expect("all answered");
            self.table.get_mut(&candidate).expect("asked candidates are in the table").push(self.index, value);
            self.evaluations += 1;
        }
        let mut entries = Vec::new();
        match settings.algorithm {
            Algorithm::OcbaD { .. } => {
                for id in [Some(self.position), self.pbest].into_iter().flatten() {
                    entries.extend(self.table[&id].entries());
                }
                if self.phase > 0 {
                    let own = self.index;
                    entries.extend(self.table.values().filter(|c| c.id.particle != own).filter_map(|c| c.entry(own)));
                }
            }
            _ => {
                // Pugh's bookkeeping (khepera3.md): the re-evaluation is
                // already folded into the personal best's mean; the new
                // position replaces it only when strictly better, and then
                // its count starts from the new position's own samples.
                self.update_pbest();
                let pbest = self.pbest.expect("just set");
                entries.extend(self.table[&pbest].entry(self.index));
            }
        }
        let update = NeighbourUpdate { from: self.index, iteration: self.iteration, phase: self.phase, entries };
        let now = self.step();
        let to = self.links.iter().filter(|(_, l)| !l.is_lost() && l.counts(now)).map(|(&n, _)| n).collect();
        self.sent.push(Sent { update: Arc::new(update), to });
        self.stage = Stage::Waiting;
    }

    /// The new position becomes the personal best when it has none yet or
    /// its estimate is strictly higher.
    fn update_pbest(&mut self) {
        let replace = match self.pbest {
            None => true,
            Some(pbest) => self.table[&self.position].total().mean > self.table[&pbest].total().mean,
        };
        if replace && let Some(old) = self.pbest.replace(self.position) {
            self.table.remove(&old);
        }
    }

    /// Records the iteration and moves (equations 3.7 and 3.8).
    fn end_iteration(&mut self, settings: &Settings, nbest: &[f64]) {
        let pbest = self.pbest.expect("set by the first iteration");
        self.records.push_back(IterationRecord {
            iteration: self.iteration,
            evaluations: self.evaluations,
            best: self.table[&pbest].belief(),
            skipped: false,
        });
        // Only the personal best survives the iteration.
        self.table.retain(|&id, _| id == pbest);
        if self.iteration + 1 >= settings.iterations {
            self.stage = Stage::Done;
            self.inbox.clear();
            return;
        }
        let pbest_params = self.table[&pbest].params.clone();
        self.motion.step(&settings.pso, settings.seed, self.index, self.iteration, &pbest_params, nbest);
        self.position = CandidateId { particle: self.index, serial: self.position.serial + 1 };
        self.table.insert(self.position, Candidate::new(self.position, self.motion.position.clone()));
        self.iteration += 1;
        self.begin_iteration(settings);
    }
}
