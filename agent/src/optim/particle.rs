//! One particle of a distributed algorithm (PSO std, rep, pbest, ocbaD) as
//! an ask/tell state machine that only talks to its ring neighbours.
//!
//! An iteration is a sequence of phases. In each phase the particle asks for
//! some evaluations; when all are answered it folds them into its
//! statistics (in request order), sends one [`NeighbourUpdate`] for
//! (iteration, phase) and waits until it holds the update of the same
//! (iteration, phase) from every neighbour. It then processes them (by
//! sender) and starts the next phase or iteration. Updates of later phases
//! are kept until their turn, updates of earlier ones are stale and dropped,
//! and a repeated update is ignored: the result depends only on the contents
//! of the messages, never on when they arrive.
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

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use protocol::{CandidateId, NeighbourUpdate, Validate};
use serde::{Deserialize, Serialize};

use super::candidate::Candidate;
use super::checkpoint::{self, Inconsistent};
use super::config::{Algorithm, OptimizerConfig, PsoConfig};
use super::pso::Motion;
use super::ring::Ring;
use super::{EvalKey, IterationRecord, Request, TellError, better, ocba};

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
        Self {
            pso: config.pso.clone(),
            algorithm: config.algorithm,
            iterations: config.iterations(),
            seed,
        }
    }
}

/// Updates held until their (iteration, phase) comes, by sender. The `Arc`s
/// share one delivered update between the particles of a group; a checkpoint
/// stores them by value (see [`checkpoint::updates_by_value`]).
pub(crate) type Inbox = BTreeMap<(u32, u32), BTreeMap<u32, Arc<NeighbourUpdate>>>;

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    /// Some requests of the current phase are unanswered.
    Evaluating,
    /// The phase's update is sent; waiting for the neighbours'.
    Waiting,
    Done,
}

/// The whole state of a particle between two calls (all of it goes into a
/// checkpoint). Its randomness is not state: every draw comes from a
/// generator built from (seed, particle, iteration) when it is needed.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Particle {
    index: u32,
    neighbours: Vec<u32>,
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
    /// always empty between two calls to the group).
    #[serde(with = "checkpoint::updates_by_value::list")]
    sent: Vec<Arc<NeighbourUpdate>>,
    next_index: u64,
    evaluations: u64,
    /// Records of finished iterations the group has not taken yet.
    records: VecDeque<IterationRecord>,
}

impl Particle {
    pub fn new(index: u32, neighbours: Vec<u32>, settings: &Settings) -> Self {
        let motion = Motion::initial(&settings.pso, settings.seed, index);
        let position = CandidateId {
            particle: index,
            serial: 0,
        };
        let mut table = BTreeMap::new();
        table.insert(position, Candidate::new(position, motion.position.clone()));
        let mut p = Self {
            index,
            neighbours,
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

    /// Checks the invariants the methods rely on (a restored checkpoint must
    /// satisfy them, or the particle could panic or silently diverge).
    /// `recorded`: how many iteration records the group has already taken.
    pub fn check(
        &self,
        settings: &Settings,
        ring: &Ring,
        recorded: usize,
    ) -> Result<(), Inconsistent> {
        let who = self.index;
        let dimension = settings.pso.dimension;
        let ocbad = matches!(settings.algorithm, Algorithm::OcbaD { .. });
        checkpoint::ensure(self.neighbours == ring.neighbours(who), || {
            format!(
                "particle {who} has neighbours {:?}, the ring says {:?}",
                self.neighbours,
                ring.neighbours(who)
            )
        })?;
        self.motion
            .check(dimension)
            .map_err(|e| e.context(format!("particle {who}")))?;
        checkpoint::ensure(self.iteration < settings.iterations, || {
            format!(
                "particle {who} is at iteration {} of {}",
                self.iteration, settings.iterations
            )
        })?;
        let position = CandidateId {
            particle: who,
            serial: self.iteration,
        };
        checkpoint::ensure(self.position == position, || {
            format!(
                "particle {who} at iteration {} has position {:?}",
                self.iteration, self.position
            )
        })?;
        for (id, c) in &self.table {
            checkpoint::ensure(
                c.id == *id && (c.id.particle == who || self.neighbours.contains(&c.id.particle)),
                || format!("particle {who} holds candidate {:?} under {:?}", c.id, id),
            )?;
            c.check(dimension)
                .map_err(|e| e.context(format!("particle {who}")))?;
        }
        // (Once done, only the personal best is kept.)
        checkpoint::ensure(
            self.done() || self.table.contains_key(&self.position),
            || {
                format!(
                    "particle {who} does not hold its position {:?}",
                    self.position
                )
            },
        )?;
        let needs_pbest = self.iteration > 0
            || self.stage == Stage::Done
            || (self.stage == Stage::Waiting && !ocbad);
        match self.pbest {
            Some(pbest) => checkpoint::ensure(
                pbest.particle == who && self.table.contains_key(&pbest),
                || format!("particle {who} does not hold its personal best {pbest:?}"),
            )?,
            None => checkpoint::ensure(!needs_pbest, || {
                format!("particle {who} has no personal best")
            })?,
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
                index < self.next_index
                    && self.table.contains_key(candidate)
                    && value.is_none_or(f64::is_finite),
                || format!("particle {who} has a bad request {index} for {candidate:?}"),
            )?;
        }
        let phases_ok = match settings.algorithm {
            Algorithm::OcbaD {
                iteration_budget,
                initial_samples,
                ..
            } => self.remaining <= iteration_budget - initial_samples,
            _ => self.phase == 0 && self.remaining == 0,
        };
        checkpoint::ensure(phases_ok, || {
            format!(
                "particle {who} is in phase {} with {} samples left",
                self.phase, self.remaining
            )
        })?;
        for (&(iteration, phase), by_sender) in &self.inbox {
            checkpoint::ensure(
                (iteration, phase) >= (self.iteration, self.phase)
                    && iteration <= self.iteration.saturating_add(1),
                || {
                    format!(
                        "particle {who} at {}/{} holds updates of {iteration}/{phase}",
                        self.iteration, self.phase
                    )
                },
            )?;
            for (&from, u) in by_sender {
                checkpoint::ensure(
                    u.from == from
                        && (u.iteration, u.phase) == (iteration, phase)
                        && self.neighbours.contains(&from)
                        && u.validate().is_ok()
                        && u.entries.iter().all(|e| e.params.len() == dimension),
                    || {
                        format!(
                            "particle {who} holds a bad update from {from} for {iteration}/{phase}"
                        )
                    },
                )?;
            }
        }
        checkpoint::ensure(self.sent.is_empty(), || {
            format!("particle {who} has updates its group has not taken")
        })?;
        let finished = self.iteration as usize + usize::from(self.done());
        checkpoint::ensure(
            recorded + self.records.len() == finished
                && self
                    .records
                    .iter()
                    .enumerate()
                    .all(|(k, r)| r.iteration as usize == recorded + k),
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
        self.records.pop_front()
    }

    /// Unanswered requests of the current phase, by index.
    pub fn requests(&self) -> impl Iterator<Item = Request> + '_ {
        self.pending
            .iter()
            .filter(|(_, (_, v))| v.is_none())
            .map(|(&index, &(candidate, _))| Request {
                key: EvalKey {
                    particle: self.index,
                    index,
                },
                candidate,
                params: self.table[&candidate].params.clone(),
            })
    }

    pub fn tell(&mut self, settings: &Settings, index: u64, fitness: f64) -> Result<(), TellError> {
        if !fitness.is_finite() {
            return Err(TellError::NotFinite(fitness));
        }
        let slot = self
            .pending
            .get_mut(&index)
            .ok_or(TellError::UnknownRequest {
                particle: self.index,
                index,
            })?;
        if slot.1.is_some() {
            return Err(TellError::AlreadyAnswered {
                particle: self.index,
                index,
            });
        }
        slot.1 = Some(fitness);
        self.unanswered -= 1;
        if self.unanswered == 0 {
            self.finish_phase(settings);
        }
        Ok(())
    }

    /// Keeps an update from a neighbour for its (iteration, phase). Returns
    /// whether it was new: stale and repeated updates are dropped, and so are
    /// updates more than one iteration ahead, which no neighbour can send (a
    /// neighbour is at most one phase ahead), so the inbox stays bounded.
    pub fn receive(&mut self, update: &Arc<NeighbourUpdate>) -> bool {
        if self.stage == Stage::Done
            || !self.neighbours.contains(&update.from)
            || (update.iteration, update.phase) < (self.iteration, self.phase)
            || update.iteration > self.iteration.saturating_add(1)
        {
            return false;
        }
        let slot = self
            .inbox
            .entry((update.iteration, update.phase))
            .or_default();
        if slot.contains_key(&update.from) {
            return false;
        }
        slot.insert(update.from, Arc::clone(update));
        true
    }

    /// Updates produced since the last call.
    pub fn take_sent(&mut self) -> Vec<Arc<NeighbourUpdate>> {
        std::mem::take(&mut self.sent)
    }

    /// Processes the neighbours' updates of the current phase once all are
    /// in. Returns whether it did.
    pub fn advance(&mut self, settings: &Settings) -> bool {
        if self.stage != Stage::Waiting {
            return false;
        }
        let key = (self.iteration, self.phase);
        let held = self.inbox.get(&key).map_or(0, BTreeMap::len);
        // Only neighbours' updates are kept, so a full count is a full set.
        if held < self.neighbours.len() {
            return false;
        }
        let updates: Vec<Arc<NeighbourUpdate>> = self
            .inbox
            .remove(&key)
            .unwrap_or_default()
            .into_values()
            .collect();
        match settings.algorithm {
            Algorithm::OcbaD { delta, .. } => self.advance_ocbad(settings, &updates, delta),
            _ => {
                // The best personal best of the neighbourhood: own, or one a
                // neighbour shared (its own candidate).
                let own = &self.table[&self.pbest.expect("set after the first phase")];
                let (mut best_stats, mut best_id, mut best_params) =
                    (own.total(), own.id, &own.params);
                for e in updates
                    .iter()
                    .flat_map(|u| u.entries.iter().filter(move |e| e.id.particle == u.from))
                {
                    if better(&e.stats, e.id, &best_stats, best_id) {
                        (best_stats, best_id, best_params) = (e.stats, e.id, &e.params);
                    }
                }
                let nbest = best_params.clone();
                self.end_iteration(settings, &nbest);
            }
        }
        true
    }

    fn advance_ocbad(&mut self, settings: &Settings, updates: &[Arc<NeighbourUpdate>], delta: u32) {
        if self.phase == 0 {
            // The neighbourhood's candidates of this iteration are those the
            // neighbours announce as their own.
            for u in updates {
                for e in u.entries.iter().filter(|e| e.id.particle == u.from) {
                    self.table
                        .entry(e.id)
                        .or_insert_with(|| Candidate::new(e.id, e.params.clone()));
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
        // The neighbourhood best: the best of the neighbourhood's personal
        // bests once updated, which is the best of all its candidates.
        let nbest = self
            .table
            .values()
            .map(Candidate::belief)
            .reduce(|a, b| if b.beats(&a) { b } else { a })
            .expect("own candidates are in the table");
        self.end_iteration(settings, &nbest.params);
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
            Algorithm::OcbaD {
                iteration_budget,
                initial_samples,
                ..
            } => {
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
            self.table
                .get_mut(&candidate)
                .expect("asked candidates are in the table")
                .push(self.index, value);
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
                    entries.extend(
                        self.table
                            .values()
                            .filter(|c| c.id.particle != own)
                            .filter_map(|c| c.entry(own)),
                    );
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
        let update = NeighbourUpdate {
            from: self.index,
            iteration: self.iteration,
            phase: self.phase,
            entries,
        };
        self.sent.push(Arc::new(update));
        self.stage = Stage::Waiting;
    }

    /// The new position becomes the personal best when it has none yet or
    /// its estimate is strictly higher.
    fn update_pbest(&mut self) {
        let replace = match self.pbest {
            None => true,
            Some(pbest) => {
                self.table[&self.position].total().mean > self.table[&pbest].total().mean
            }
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
        });
        // Only the personal best survives the iteration.
        self.table.retain(|&id, _| id == pbest);
        if self.iteration + 1 >= settings.iterations {
            self.stage = Stage::Done;
            self.inbox.clear();
            return;
        }
        let pbest_params = self.table[&pbest].params.clone();
        self.motion.step(
            &settings.pso,
            settings.seed,
            self.index,
            self.iteration,
            &pbest_params,
            nbest,
        );
        self.position = CandidateId {
            particle: self.index,
            serial: self.position.serial + 1,
        };
        self.table.insert(
            self.position,
            Candidate::new(self.position, self.motion.position.clone()),
        );
        self.iteration += 1;
        self.begin_iteration(settings);
    }
}
