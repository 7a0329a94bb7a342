//! The checks a particle's state passes when it is restored from a
//! checkpoint: the invariants the particle's methods rely on.

use protocol::{CandidateId, Validate};

use super::links::Frozen;
use super::{Particle, PhaseId, Settings, Stage};
use crate::optim::checkpoint::{self, Inconsistent};
use crate::optim::config::Algorithm;

impl Particle {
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
                    && l.edges.iter().all(|e| e.0 <= end && e.0.phase < settings.phases())
                    && l.until.is_none_or(|u| u <= end && u.phase < settings.phases())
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
                        && PhaseId::new(u.iteration, u.phase) == k
                        && link.is_some_and(|l| {
                            l.counts(k)
                                && (k.iteration <= self.iteration.saturating_add(1) || l.next_counting(now) == Some(k))
                        })
                        && u.validate().is_ok()
                        && u.entries.iter().all(|e| e.params.len() == dimension),
                    || {
                        format!(
                            "particle {who} at {}/{} holds a bad update from {from} for {}/{}",
                            self.iteration, self.phase, k.iteration, k.phase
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
}

impl Frozen {
    pub(crate) fn check(&self, recorded: usize) -> Result<(), Inconsistent> {
        checkpoint::ensure(
            self.pending.iter().enumerate().all(|(k, r)| r.iteration as usize == recorded + k)
                && self.last.as_ref().is_none_or(|r| (r.iteration as usize) < recorded),
            || format!("retired particle {} has bad records", self.particle),
        )
    }
}
