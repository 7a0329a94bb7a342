//! The optimisers of the thesis as ask/tell state machines: PSO std (figure
//! 3.5), PSO rep (section 11.2), PSO pbest (figure 3.7), PSO ocbaC (figure
//! 11.1) and PSO ocbaD (figure 11.2). All of them **maximise**.
//!
//! # Shape
//! The same machines run inside separate agent processes that talk over the
//! network, and in one process. They never call the objective themselves:
//!
//! * A [`Group`] holds the particles one robot owns (particle `p` belongs to
//!   robot `p mod N_rob`). It asks for evaluations ([`Group::requests`]),
//!   takes their results ([`Group::tell`]), emits the small messages its
//!   particles send their ring neighbours ([`Group::outbox`]) and takes the
//!   messages of other groups ([`Group::deliver`]).
//! * PSO std, rep, pbest and ocbaD are per-particle machines: each particle
//!   only talks to its ring neighbours ([`Ring`]). PSO ocbaC is centralised:
//!   one machine holds the whole swarm and hands out every evaluation.
//! * The [`Executor`] (in the style of argmin's) owns all groups of a run,
//!   evaluates the requests on an [`Objective`], delivers messages and stops
//!   at an iteration count or evaluation budget. Tests and benchmarks use it;
//!   the robotic engine drives the same groups with robot evaluations.
//!
//! # Determinism
//! Synchronisation is logical, not timing-based: a particle's next step
//! depends only on the messages of one (iteration, phase) from its ring
//! neighbours, processed by sender. Samples are folded into statistics in the
//! order they were requested, not the order results arrive, and statistics
//! gathered by several particles are merged by contributor. Every particle's
//! randomness comes from `rng_for(seed, Stream::Optimizer, particle,
//! iteration)`. So any split of the particles over groups, any interleaving
//! and any delivery order give bit-identical histories.
//!
//! # Faults
//! A robot whose agent dies takes its particles with it. The survivors
//! [`Group::retire`] them: their neighbours stop waiting for them after the
//! last update they sent, keep what they shared as a frozen legacy
//! candidate, and from an agreed iteration the ring closes over the
//! survivors. A group restored from a checkpoint (or started afresh)
//! [`Group::fast_forward`]s to an agreed iteration and the survivors
//! [`Group::rejoin`] its particles there. The rules and why they cannot
//! deadlock are on [`Group`]. ocbaC is centralised: a lost robot there only
//! loses the evaluations it was running; there is no ring to repair.
//!
//! # Modules
//! [`config`] (parameters, thesis defaults, validation), [`ring`] (ring
//! neighbourhood), [`ocba`] (budget allocation, equations 11.2 and 11.3),
//! [`budget`] (evaluation counts and times, equations 5.1 to 5.4), [`pso`]
//! (particle motion, equations 3.7 and 3.8), [`candidate`] (statistics per
//! contributor), [`checkpoint`] (a group's state as bytes, for crash
//! recovery), [`pool`] (a run that starts from another run's particles,
//! section 5.7).

pub mod budget;
pub mod candidate;
mod central;
pub mod checkpoint;
pub mod config;
mod executor;
mod group;
pub mod ocba;
mod particle;
pub mod pool;
pub mod pso;
pub mod ring;

use protocol::{CandidateId, SimRng, Stats};
use serde::{Deserialize, Serialize};

pub use checkpoint::CheckpointError;
pub use config::{Algorithm, AlgorithmKind, ConfigError, OptimizerConfig, PsoConfig};
pub use executor::{DeliveryOrder, Executor, Outcome, RunError, Stop, shuffled_step};
pub use group::{DeliverError, FaultError, Group, Outgoing, build_groups};
pub use particle::PhaseId;
pub use ring::Ring;

/// What the optimisers maximise: one (possibly noisy) evaluation of a
/// parameter vector. The generator is the evaluation's own noise stream
/// ([`Request::noise`] in the [`Executor`]), so results do not depend on
/// evaluation order.
pub trait Objective {
    fn evaluate(&mut self, params: &[f64], rng: &mut SimRng) -> f64;
}

impl<F: FnMut(&[f64], &mut SimRng) -> f64> Objective for F {
    fn evaluate(&mut self, params: &[f64], rng: &mut SimRng) -> f64 {
        self(params, rng)
    }
}

/// Names one evaluation of a run uniquely: the particle that asked for it
/// and how many evaluations that particle asked for before. (For ocbaC, the
/// particle that owns the candidate.) Keys order requests canonically and
/// seed the evaluation's noise.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EvalKey {
    pub particle: u32,
    pub index: u64,
}

/// One evaluation the optimiser wants: run candidate `candidate` (parameters
/// `params`) once and [`tell`](Group::tell) the fitness. A candidate that
/// must be sampled n times appears in n requests with consecutive keys.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Request {
    pub key: EvalKey,
    pub candidate: CandidateId,
    pub params: Vec<f64>,
}

impl Request {
    /// The evaluation's own noise stream in a run seeded `seed`: the same
    /// request gets the same noise whoever runs it and in whatever order.
    pub fn noise(&self, seed: u64) -> SimRng {
        protocol::rng_for(seed, protocol::Stream::FunctionNoise, self.key.particle as u64, self.key.index)
    }
}

/// The candidate an optimiser believes best, and that belief.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Belief {
    pub id: CandidateId,
    pub params: Vec<f64>,
    /// Its estimated fitness (`stats.mean`) and how many samples support it
    /// (`stats.count`), as the algorithm holds them.
    pub stats: Stats,
}

impl Belief {
    /// The order every "best" choice uses: higher mean; on equal means, more
    /// samples (the better-supported estimate); then the smaller candidate id
    /// (an arbitrary but order-independent rule).
    pub fn beats(&self, other: &Belief) -> bool {
        better(&self.stats, self.id, &other.stats, other.id)
    }
}

/// `true` when (a, a_id) is preferred to (b, b_id) under the rule of
/// [`Belief::beats`].
///
/// A candidate without samples is no evidence: any sampled one is preferred
/// to it (only the placeholder belief of a particle that skipped iterations
/// before it had a personal best has none).
pub fn better(a: &Stats, a_id: CandidateId, b: &Stats, b_id: CandidateId) -> bool {
    match (a.count == 0, b.count == 0) {
        (true, false) => return false,
        (false, true) => return true,
        _ => {}
    }
    match a.mean.total_cmp(&b.mean) {
        std::cmp::Ordering::Greater => true,
        std::cmp::Ordering::Less => false,
        std::cmp::Ordering::Equal => (a.count, std::cmp::Reverse(a_id)) > (b.count, std::cmp::Reverse(b_id)),
    }
}

/// What an optimiser records at the end of each iteration, so that ground
/// truth can be compared with its belief later.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct IterationRecord {
    /// Iteration number, from 0.
    pub iteration: u32,
    /// Evaluations used so far, this iteration included (of the whole swarm
    /// in a merged history, of a group's particles in a group's).
    pub evaluations: u64,
    /// The best personal best, as the algorithm believes it.
    pub best: Belief,
    /// None of the particles behind the record took part in the iteration:
    /// it was skipped by a group that came back late
    /// ([`Group::fast_forward`]) or its particles were retired; the record
    /// repeats their last belief and evaluations.
    #[serde(default)]
    pub skipped: bool,
}

impl IterationRecord {
    /// The record as the protocol carries it.
    pub fn to_entry(&self) -> protocol::HistoryEntry {
        protocol::HistoryEntry {
            iteration: self.iteration,
            evaluations: self.evaluations,
            best: protocol::BestCandidate {
                id: self.best.id,
                params: self.best.params.clone(),
                stats: self.best.stats,
            },
            skipped: self.skipped,
        }
    }

    /// The record a protocol entry describes.
    pub fn from_entry(e: &protocol::HistoryEntry) -> Self {
        IterationRecord {
            iteration: e.iteration,
            evaluations: e.evaluations,
            best: Belief { id: e.best.id, params: e.best.params.clone(), stats: e.best.stats },
            skipped: e.skipped,
        }
    }

    /// This record standing for iteration `iteration` of particles that took
    /// no part in it (retired): same belief and evaluations, `skipped`.
    pub fn frozen_at(&self, iteration: u32) -> Self {
        IterationRecord { iteration, skipped: true, ..self.clone() }
    }
}

/// Merges per-group histories into the swarm's: record t exists once every
/// history has it; evaluations add up, the best is the best of the groups'
/// bests. (Leave out the histories of groups without particles.)
pub fn merge_histories(histories: &[&[IterationRecord]]) -> Vec<IterationRecord> {
    let mut merged = Vec::new();
    extend_merged(&mut merged, histories);
    merged
}

/// The swarm's history when some groups are retired: record t exists once
/// every history in `live` has it; a history in `retired` (a group whose
/// robot was lost, as it was when it was lost) contributes its record t if
/// it has one, else its last record, frozen ([`IterationRecord::frozen_at`]):
/// the evaluations its particles spent and the best they found still count.
/// A group retires its own particles by the same rule, so the swarm's
/// history does not depend on which robot held the lost particles.
pub fn merge_with_retired(live: &[&[IterationRecord]], retired: &[&[IterationRecord]]) -> Vec<IterationRecord> {
    let len = live.iter().map(|h| h.len()).min().unwrap_or(0);
    (0..len)
        .map(|t| {
            let mut records: Vec<IterationRecord> = live.iter().map(|h| h[t].clone()).collect();
            records.extend(retired.iter().filter_map(|h| match h.get(t) {
                Some(r) => Some(r.clone()),
                None => h.last().map(|r| r.frozen_at(t as u32)),
            }));
            merge_records(t as u32, &records)
        })
        .collect()
}

/// One record of several: evaluations add up, the best is the best of the
/// bests, skipped when all are.
pub(crate) fn merge_records(iteration: u32, records: &[IterationRecord]) -> IterationRecord {
    let mut best = &records[0];
    let mut evaluations = 0;
    for r in records {
        evaluations += r.evaluations;
        if r.best.beats(&best.best) {
            best = r;
        }
    }
    IterationRecord { iteration, evaluations, best: best.best.clone(), skipped: records.iter().all(|r| r.skipped) }
}

/// Appends to `merged` the records of [`merge_histories`] it does not have yet.
pub(crate) fn extend_merged(merged: &mut Vec<IterationRecord>, histories: &[&[IterationRecord]]) {
    let len = histories.iter().map(|h| h.len()).min().unwrap_or(0);
    for t in merged.len()..len {
        let records: Vec<IterationRecord> = histories.iter().map(|h| h[t].clone()).collect();
        merged.push(merge_records(t as u32, &records));
    }
}

/// Why a result was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TellError {
    #[error("no pending request with key {particle}/{index}")]
    UnknownRequest { particle: u32, index: u64 },
    #[error("request {particle}/{index} was already answered")]
    AlreadyAnswered { particle: u32, index: u64 },
    #[error("fitness {0} is not finite")]
    NotFinite(f64),
}
