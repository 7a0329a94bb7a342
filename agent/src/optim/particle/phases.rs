//! The phases of an iteration, by algorithm: what a particle asks for,
//! what it shares when a phase is evaluated, and what it does with its
//! neighbours' updates (for ocbaD, figure 11.2, the OCBA allocation of the
//! next phase; at the end of an iteration, the personal and neighbourhood
//! bests and the move).

use std::sync::Arc;

use protocol::{CandidateId, NeighbourUpdate};

use super::{Particle, Sent, Settings, Stage};
use crate::optim::candidate::Candidate;
use crate::optim::config::Algorithm;
use crate::optim::{IterationRecord, better, ocba};

impl Particle {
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

    fn ask(&mut self, candidate: CandidateId, times: u32) {
        for _ in 0..times {
            self.unanswered += 1;
            self.pending.insert(self.next_index, (candidate, None));
            self.next_index += 1;
        }
    }

    pub(super) fn begin_iteration(&mut self, settings: &Settings) {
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
    pub(super) fn finish_phase(&mut self, settings: &Settings) {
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
