//! PSO ocbaC (figure 11.1): one machine holds the whole swarm, allocates
//! every iteration's budget with OCBA over all new positions and personal
//! bests, and hands out the evaluations.
//!
//! Per iteration: every new position is sampled n_0 times; then, while budget
//! remains, Delta samples (fewer for the last step) are allocated over the
//! N_p positions and N_p personal bests (only the positions in the first
//! iteration) and evaluated; then personal bests, neighbourhood bests (over
//! the ring, as for the distributed algorithms) and positions are updated.
//! A position that becomes the personal best keeps all its samples.

use std::collections::BTreeMap;

use protocol::{CandidateId, ParticleState, Stats, Validate};
use serde::{Deserialize, Serialize};

use super::candidate::Candidate;
use super::checkpoint::{self, Inconsistent};
use super::config::Algorithm;
use super::particle::Settings;
use super::pool;
use super::pso::Motion;
use super::ring::Ring;
use super::{Belief, EvalKey, IterationRecord, Request, TellError, ocba};

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
struct Member {
    motion: Motion,
    position: CandidateId,
    pbest: Option<CandidateId>,
}

/// The whole swarm's state between two calls (all of it goes into a
/// checkpoint; the settings are lent by the group on every call).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub(crate) struct Central {
    ring: Ring,
    members: Vec<Member>,
    /// Positions and personal bests; each sample is recorded as contributed
    /// by the candidate's own particle, whose request key it carries.
    candidates: BTreeMap<CandidateId, Candidate>,
    iteration: u32,
    remaining: u32,
    /// Requests of `pending` not answered yet.
    unanswered: usize,
    pending: BTreeMap<EvalKey, (CandidateId, Option<f64>)>,
    next_index: Vec<u64>,
    evaluations: u64,
    history: Vec<IterationRecord>,
    done: bool,
}

impl Central {
    /// The swarm at its first iteration: random (section 3.6.1), or the
    /// state `start` carries from another run (section 5.7,
    /// [`pool`](super::pool)).
    pub fn new(settings: &Settings, ring: Ring, start: Option<&[ParticleState]>) -> Self {
        let n = settings.pso.population;
        let mut candidates = BTreeMap::new();
        let members = (0..n as u32)
            .map(|p| {
                let carried = start.map(|s| &s[p as usize]);
                let motion = match carried {
                    Some(s) => pool::carried_motion(s),
                    None => Motion::initial(&settings.pso, settings.seed, p),
                };
                let position = CandidateId { particle: p, serial: 0 };
                candidates.insert(position, Candidate::new(position, motion.position.clone()));
                let best = carried.and_then(|s| pool::carried_best(p, s));
                let pbest = best.as_ref().map(|c| c.id);
                if let Some(c) = best {
                    candidates.insert(c.id, c);
                }
                Member { motion, position, pbest }
            })
            .collect();
        let mut c = Self {
            ring,
            members,
            candidates,
            iteration: 0,
            remaining: 0,
            unanswered: 0,
            pending: BTreeMap::new(),
            next_index: vec![0; n],
            evaluations: 0,
            history: Vec::new(),
            done: false,
        };
        c.begin_iteration(settings);
        c
    }

    /// B_i, n_0 and Delta.
    fn params(settings: &Settings) -> (u32, u32, u32) {
        match settings.algorithm {
            Algorithm::OcbaC { iteration_budget, initial_samples, delta } => (iteration_budget, initial_samples, delta),
            _ => unreachable!("the central machine runs ocbaC only"),
        }
    }

    pub fn done(&self) -> bool {
        self.done
    }

    /// Checks the invariants the methods rely on (a restored checkpoint must
    /// satisfy them, or the machine could panic or silently diverge).
    pub fn check(&self, settings: &Settings, ring: &Ring) -> Result<(), Inconsistent> {
        let n = settings.pso.population;
        let dimension = settings.pso.dimension;
        let (budget, initial, _) = Self::params(settings);
        checkpoint::ensure(self.ring == *ring, || format!("ocbaC ring {:?}, expected {ring:?}", self.ring))?;
        checkpoint::ensure(self.members.len() == n && self.next_index.len() == n, || {
            format!(
                "ocbaC holds {} members and {} request counters for {n} particles",
                self.members.len(),
                self.next_index.len()
            )
        })?;
        checkpoint::ensure(self.iteration < settings.iterations, || {
            format!("ocbaC is at iteration {} of {}", self.iteration, settings.iterations)
        })?;
        checkpoint::ensure(self.remaining <= budget - initial * n as u32, || {
            format!("ocbaC has {} samples left of an iteration budget of {budget}", self.remaining)
        })?;
        for (id, c) in &self.candidates {
            checkpoint::ensure(c.id == *id && (id.particle as usize) < n, || {
                format!("ocbaC holds candidate {:?} under {id:?}", c.id)
            })?;
            c.check(dimension).map_err(|e| e.context("ocbaC".to_string()))?;
        }
        for (p, m) in self.members.iter().enumerate() {
            m.motion.check(dimension).map_err(|e| e.context(format!("ocbaC particle {p}")))?;
            let position = CandidateId { particle: p as u32, serial: self.iteration };
            let pbest_ok = match m.pbest {
                Some(pbest) => pbest.particle == p as u32 && self.candidates.contains_key(&pbest),
                None => self.iteration == 0 && !self.done,
            };
            // (Once done, only the personal bests are kept.)
            let held = self.done || self.candidates.contains_key(&position);
            checkpoint::ensure(m.position == position && held && pbest_ok, || {
                format!("ocbaC particle {p} has a bad position {:?} or personal best {:?}", m.position, m.pbest)
            })?;
        }
        let open = self.pending.values().filter(|(_, v)| v.is_none()).count();
        let consistent = if self.done {
            self.pending.is_empty() && self.unanswered == 0
        } else {
            open > 0 && open == self.unanswered
        };
        checkpoint::ensure(consistent, || {
            format!(
                "ocbaC has {} requests, {open} of them open, {} counted unanswered",
                self.pending.len(),
                self.unanswered
            )
        })?;
        for (key, (candidate, value)) in &self.pending {
            checkpoint::ensure(
                self.next_index.get(key.particle as usize).is_some_and(|&next| key.index < next)
                    && self.candidates.contains_key(candidate)
                    && value.is_none_or(f64::is_finite),
                || format!("ocbaC has a bad request {}/{} for {candidate:?}", key.particle, key.index),
            )?;
        }
        let finished = self.iteration as usize + usize::from(self.done);
        checkpoint::ensure(
            self.history.len() == finished
                && self.history.iter().enumerate().all(|(t, r)| {
                    r.iteration as usize == t && r.best.params.len() == dimension && r.best.stats.validate().is_ok()
                }),
            || format!("ocbaC has finished {finished} iterations but records {}", self.history.len()),
        )
    }

    /// Every particle's state, for a later run to start from (section
    /// 5.7).
    pub fn final_state(&self) -> Vec<ParticleState> {
        (self.members.iter().enumerate())
            .map(|(p, m)| pool::state_of(p as u32, &m.motion, m.pbest.map(|id| &self.candidates[&id])))
            .collect()
    }

    pub fn history(&self) -> &[IterationRecord] {
        &self.history
    }

    pub fn requests(&self) -> impl Iterator<Item = Request> + '_ {
        self.pending.iter().filter(|(_, (_, v))| v.is_none()).map(|(&key, &(candidate, _))| Request {
            key,
            candidate,
            params: self.candidates[&candidate].params.clone(),
        })
    }

    pub fn tell(&mut self, settings: &Settings, key: EvalKey, fitness: f64) -> Result<(), TellError> {
        if !fitness.is_finite() {
            return Err(TellError::NotFinite(fitness));
        }
        let unknown = TellError::UnknownRequest { particle: key.particle, index: key.index };
        let slot = self.pending.get_mut(&key).ok_or(unknown)?;
        if slot.1.is_some() {
            return Err(TellError::AlreadyAnswered { particle: key.particle, index: key.index });
        }
        slot.1 = Some(fitness);
        self.unanswered -= 1;
        if self.unanswered == 0 {
            self.finish_step(settings);
        }
        Ok(())
    }

    fn ask(&mut self, candidate: CandidateId, times: u64) {
        let owner = candidate.particle as usize;
        for _ in 0..times {
            let key = EvalKey { particle: candidate.particle, index: self.next_index[owner] };
            self.next_index[owner] += 1;
            self.unanswered += 1;
            self.pending.insert(key, (candidate, None));
        }
    }

    fn begin_iteration(&mut self, settings: &Settings) {
        let (budget, initial, _) = Self::params(settings);
        for p in 0..self.members.len() {
            self.ask(self.members[p].position, initial as u64);
        }
        self.remaining = budget - initial * self.members.len() as u32;
    }

    fn finish_step(&mut self, settings: &Settings) {
        for (key, (candidate, value)) in std::mem::take(&mut self.pending) {
            self.candidates
                .get_mut(&candidate)
                .expect("asked candidates exist")
                .push(key.particle, value.expect("all answered"));
            self.evaluations += 1;
        }
        if self.remaining > 0 {
            let (_, _, delta) = Self::params(settings);
            let step = delta.min(self.remaining);
            self.remaining -= step;
            let list: Vec<(CandidateId, Stats)> = self.candidates.iter().map(|(&id, c)| (id, c.total())).collect();
            let allocation = ocba::allocate(&list, step as u64);
            for ((id, _), n) in list.iter().zip(allocation) {
                self.ask(*id, n);
            }
            return;
        }
        self.end_iteration(settings);
    }

    fn end_iteration(&mut self, settings: &Settings) {
        // Personal bests: the new position replaces it only when its mean is
        // strictly higher.
        for m in &mut self.members {
            let replace = match m.pbest {
                None => true,
                Some(pbest) => self.candidates[&m.position].total().mean > self.candidates[&pbest].total().mean,
            };
            if replace {
                m.pbest = Some(m.position);
            }
        }
        let beliefs: Vec<Belief> =
            self.members.iter().map(|m| self.candidates[&m.pbest.expect("just set")].belief()).collect();
        let best = beliefs.iter().skip(1).fold(&beliefs[0], |a, b| if b.beats(a) { b } else { a });
        self.history.push(IterationRecord {
            iteration: self.iteration,
            evaluations: self.evaluations,
            best: best.clone(),
            skipped: false,
        });
        let pbests: Vec<CandidateId> = beliefs.iter().map(|b| b.id).collect();
        self.candidates.retain(|id, _| pbests.contains(id));
        if self.iteration + 1 >= settings.iterations {
            self.done = true;
            return;
        }
        for p in 0..self.members.len() {
            let nbest = self
                .ring
                .members(p as u32)
                .into_iter()
                .map(|q| &beliefs[q as usize])
                .reduce(|a, b| if b.beats(a) { b } else { a })
                .expect("a neighbourhood contains its particle");
            let m = &mut self.members[p];
            m.motion.step(&settings.pso, settings.seed, p as u32, self.iteration, &beliefs[p].params, &nbest.params);
            m.position = CandidateId { particle: p as u32, serial: m.position.serial + 1 };
            self.candidates.insert(m.position, Candidate::new(m.position, m.motion.position.clone()));
        }
        self.iteration += 1;
        self.begin_iteration(settings);
    }
}
