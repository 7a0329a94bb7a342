//! The particles one robot owns, behind one ask/tell interface, and what
//! the survivors do when a robot is lost or comes back.
//!
//! # Modules
//! `checks` (the consistency checks of a restored state), `changes` (the
//! ring changes: [`Group::retire`], [`Group::rejoin`],
//! [`Group::fast_forward`] and the earliest iterations they accept).

mod changes;
mod checks;

use std::collections::BTreeSet;
use std::sync::Arc;

use protocol::{InvalidMessage, NeighbourUpdate, ParticleState, Validate};
use serde::{Deserialize, Serialize};

use super::central::Central;
use super::config::{Algorithm, ConfigError, OptimizerConfig};
use super::particle::{Frozen, Particle, Settings};
use super::ring::Ring;
use super::{Belief, IterationRecord, PhaseId, Request, TellError, merge_records};
pub use changes::FaultError;

/// An update to send, with the particles it is for: the sender's ring
/// neighbours that live in other groups (neighbours in the same group have
/// already received it).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Outgoing {
    /// Destination particles, ascending.
    pub to: Vec<u32>,
    pub update: NeighbourUpdate,
}

/// Why an update was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeliverError {
    #[error("update from particle {from}, which does not exist among {population}")]
    UnknownSender { from: u32, population: u32 },
    #[error("update from particle {from} has a candidate of {found} parameters, expected {expected}")]
    WrongDimension { from: u32, expected: usize, found: usize },
    #[error("update from particle {from} is malformed: {error}")]
    Invalid { from: u32, error: InvalidMessage },
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
enum Kind {
    Particles {
        ring: Ring,
        /// The live particles of this group, ascending.
        particles: Vec<Particle>,
        outbox: Vec<Outgoing>,
        /// The retired particles, as this group was told: the ring is the
        /// ring over the others.
        absent: BTreeSet<u32>,
        /// This group's own retired particles, for its history.
        frozen: Vec<Frozen>,
    },
    Central(Box<Central>),
    /// A robot without particles (more robots than particles, or a robot
    /// other than 0 under the centralised ocbaC).
    Empty,
}

/// The particles of one robot: particle `p` belongs to robot `p mod N_rob`.
///
/// Use: run the [`requests`](Self::requests) (any order, any time) and
/// [`tell`](Self::tell) their fitness; send every [`outbox`](Self::outbox)
/// entry to the groups of its destination particles, which
/// [`deliver`](Self::deliver) it; repeat until [`done`](Self::done). When
/// `requests()` is empty and the group is not done, its particles wait for
/// their neighbours' updates.
///
/// PSO ocbaC is centralised: robot 0's group holds the whole swarm (and the
/// other robots' groups are empty), and its requests may be run by any
/// robot.
///
/// A group is plain data between two calls: [`checkpoint`](Self::checkpoint)
/// writes all of it (with the outbox not yet taken), and
/// [`restore`](Self::restore) gives back a group that continues exactly as
/// this one would. (The serde implementations are what the checkpoint
/// encodes; deserialise through `restore`, which also checks the state.)
///
/// # Faults: losing particles and getting them back
/// PSO std, rep, pbest and ocbaD (ocbaC is centralised: a lost robot only
/// loses its running evaluations, there is nothing to repair, and these
/// calls return [`FaultError::Centralised`]). A ring change takes effect
/// between two evaluations; it is made on every surviving group with the
/// same arguments (and, for a comeback, `fast_forward` on the returning
/// group), in the same order of changes everywhere, and before any update
/// a group sends after its call is delivered to another. For the history
/// not to depend on timing, a retire comes after every update the lost
/// particles sent has been delivered (or is known lost). In the round
/// protocol: every agent at the same round boundary, after it has
/// delivered the reports of the previous rounds, before it delivers the
/// next ones.
///
/// * [`retire`](Self::retire)`(lost, at)`: the particles in `lost` are
///   gone. **Links to them end** at the first step (iteration, phase) at
///   which they count and their update is not held: the survivors use
///   everything the lost particles sent before the call, wait for nothing
///   more from them, and drop what arrives later. **Legacy**: the best
///   candidate a lost neighbour last shared (its personal best; for ocbaD
///   the better of its position and personal best, with the statistics
///   that update carried, and for the iteration in which it was lost also
///   those the survivor gathered) becomes a frozen candidate that takes part
///   in every later neighbourhood-best computation of that survivor. So the
///   neighbourhood best never gets worse through a loss, and what the lost
///   robot learnt stays in the swarm (ocbaD survivors also keep sampling
///   its candidates of the current iteration, which are in their tables).
///   **The ring closes** from the first phase of iteration `at`: it is
///   re-formed over the survivors in index order with the same N_n
///   ([`Ring::neighbours_among`]); the lost particles' neighbours count
///   their new neighbours from there.
/// * [`fast_forward`](Self::fast_forward)`(at, absent)` on a group coming
///   back (restored from a checkpoint, or a fresh [`Group::new`] when there
///   is none): its particles skip to the start of iteration `at`, keeping
///   position, velocity, personal best and every sample of their own
///   candidates (so no completed iteration of theirs is lost), the skipped
///   iterations are recorded as such ([`IterationRecord::skipped`], with the
///   unchanged personal best), and their neighbours are those of the ring
///   over every particle but `absent`, counting from `at`.
/// * [`rejoin`](Self::rejoin)`(particles, at)` on the survivors: the ring
///   is re-formed with `particles` back, from the first phase of `at`
///   (links to them count from there, links that the returning particles
///   displace stop there).
///
/// **`at`** is the iteration at which the ring change takes effect for
/// both ends of every changed link. It must be one that no particle whose
/// links change has started: the maximum of [`frontier`](Self::frontier)
/// over the surviving groups is always accepted (a call with an earlier one
/// is refused with [`FaultError::TooLate`] and changes nothing). Until then
/// a survivor that lost neighbours goes on with the others and the legacy.
/// Each change applies, from its own `at`, the difference between the rings
/// before and after it; a later change overrides an earlier one from its
/// `at` on (a robot back before the ring closed around it cancels the
/// closing).
///
/// ## Why it cannot deadlock, and why histories do not depend on timing
/// A particle waits only for updates of neighbours that count at its
/// current step. (1) A lost neighbour counts only at steps whose update is
/// held. (2) Every other link changes at step (`at`, 0) at both ends, so
/// the two ends agree, at every step, on whether they count each other;
/// each particle sends each update to every neighbour that counts at that
/// step, and since neither end had reached iteration `at` at the call, no
/// update either needs from the other was sent before the link existed, so
/// nothing has to be sent again. (3) A receiver keeps every update of a
/// counting neighbour for a step it has not processed (a neighbour that
/// counts is at most one phase ahead, or at the first step from which it
/// counts, which it cannot pass alone). Now take the surviving particle
/// with the earliest unfinished step: if it is evaluating, its requests
/// can run; if it waits, each neighbour that counts is lost (its update is
/// held, by 1) or has reached that step too and has sent or will send its
/// update, which reaches it (2, 3). So the earliest step always advances:
/// every survivor finishes.
///
/// Ending a link immediately and closing the ring at an agreed later
/// iteration is deliberate. Waiting for new neighbours at once, from each
/// particle's current step, needs updates the new neighbour sent before it
/// knew of the change, and new neighbours can be several phases apart (with
/// N_rob = 2 and N_n = 3, PSO std, particles 0 and 2 can be two iterations
/// apart when 1 dies), so no fixed window of re-sent updates suffices; and
/// which step each particle is at when the call comes depends on message
/// timing, so the history would too. Here every rule depends only on what
/// was delivered before the call and on `at`: the same losses with the same
/// `at`, after the lost particles' updates were delivered, give the same
/// history for any split of the particles over robots, any delivery order
/// and any moment of the call. (A lost particle's last update that reached
/// only some of its neighbours does not stall anybody, by 1; those
/// neighbours' histories then differ from the fully delivered case.)
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Group {
    robot: usize,
    robots: usize,
    population: u32,
    dimension: usize,
    /// The run's parameters, lent to the particles on every call.
    settings: Settings,
    kind: Kind,
    history: Vec<IterationRecord>,
}

/// Every group of a run: one per robot for the distributed algorithms, a
/// single one for ocbaC.
pub fn build_groups(config: &OptimizerConfig, seed: u64, robots: usize) -> Result<Vec<Group>, ConfigError> {
    let robots = if matches!(config.algorithm, Algorithm::OcbaC { .. }) { 1.min(robots) } else { robots };
    if robots == 0 {
        return Err(ConfigError::Robots(0));
    }
    (0..robots).map(|r| Group::new(config, seed, r, robots)).collect()
}

impl Group {
    /// The group of robot `robot` out of `robots`.
    pub fn new(config: &OptimizerConfig, seed: u64, robot: usize, robots: usize) -> Result<Self, ConfigError> {
        config.validate()?;
        if robots == 0 {
            return Err(ConfigError::Robots(robots));
        }
        if robot >= robots {
            return Err(ConfigError::Robot { robot, robots });
        }
        let ring = Ring::new(config.pso.population, config.pso.neighbourhood_size)?;
        let settings = Settings::of(config, seed);
        let kind = match config.algorithm {
            Algorithm::OcbaC { .. } if robot == 0 => {
                Kind::Central(Box::new(Central::new(&settings, ring, config.start.as_deref())))
            }
            Algorithm::OcbaC { .. } => Kind::Empty,
            _ => {
                let start = config.start.as_deref();
                let particles: Vec<Particle> = Self::indexes(robot, robots, ring.population())
                    .map(|p| Particle::new(p, ring.neighbours(p), &settings, start.map(|s| &s[p as usize])))
                    .collect();
                if particles.is_empty() {
                    Kind::Empty
                } else {
                    Kind::Particles { ring, particles, outbox: Vec::new(), absent: BTreeSet::new(), frozen: Vec::new() }
                }
            }
        };
        let mut g = Self {
            robot,
            robots,
            population: config.pso.population as u32,
            dimension: config.pso.dimension,
            settings,
            kind,
            history: Vec::new(),
        };
        let all = (0..g.particles().len()).collect();
        g.settle(all);
        Ok(g)
    }

    /// The robot this group belongs to.
    pub fn robot(&self) -> usize {
        self.robot
    }

    /// The number of robots the particles are split over.
    pub fn robots(&self) -> usize {
        self.robots
    }

    /// The parameters the group was built with, with N_i resolved.
    pub(crate) fn settings(&self) -> &Settings {
        &self.settings
    }

    /// N_i, the iterations of the run (resolved from the budget if the
    /// configuration left it open).
    pub fn iterations(&self) -> u32 {
        self.settings.iterations
    }

    /// The particles robot `robot` of `robots` owns: `p mod robots == robot`.
    fn indexes(robot: usize, robots: usize, population: u32) -> impl Iterator<Item = u32> {
        (robot as u64..population as u64).step_by(robots).map(|p| p as u32)
    }

    /// The robot that owns particle `particle` among `robots`.
    pub fn owner(particle: u32, robots: usize) -> usize {
        particle as usize % robots.max(1)
    }

    /// Whether this group is ocbaC's central machine.
    pub fn is_central(&self) -> bool {
        matches!(self.kind, Kind::Central(_))
    }

    /// The state of the particles it runs, ascending, for a later run to
    /// start from (section 5.7, [`pool`](super::pool)); a retired particle
    /// keeps only its history, so it has none.
    pub fn final_state(&self) -> Vec<ParticleState> {
        match &self.kind {
            Kind::Particles { particles, .. } => particles.iter().map(Particle::final_state).collect(),
            Kind::Central(c) => c.final_state(),
            Kind::Empty => Vec::new(),
        }
    }

    /// The particles this group runs, ascending.
    pub fn particles(&self) -> Vec<u32> {
        match &self.kind {
            Kind::Particles { particles, .. } => particles.iter().map(Particle::index).collect(),
            Kind::Central(_) => (0..self.population).collect(),
            Kind::Empty => Vec::new(),
        }
    }

    /// The evaluations that can run now, in canonical order (by key).
    pub fn requests(&self) -> Vec<Request> {
        match &self.kind {
            Kind::Particles { particles, .. } => particles.iter().flat_map(|p| p.requests()).collect(),
            Kind::Central(c) => c.requests().collect(),
            Kind::Empty => Vec::new(),
        }
    }

    /// The fitness of one request.
    pub fn tell(&mut self, request: &Request, fitness: f64) -> Result<(), TellError> {
        let key = request.key;
        let unknown = TellError::UnknownRequest { particle: key.particle, index: key.index };
        match &mut self.kind {
            Kind::Particles { particles, .. } => {
                if Self::owner(key.particle, self.robots) != self.robot {
                    return Err(unknown);
                }
                let slot = slot_of(particles, key.particle).ok_or(unknown)?;
                particles[slot].tell(&self.settings, key.index, fitness)?;
                self.settle(vec![slot]);
            }
            Kind::Central(c) => {
                c.tell(&self.settings, key, fitness)?;
                self.settle(Vec::new());
            }
            Kind::Empty => return Err(unknown),
        }
        Ok(())
    }

    /// Updates for other groups produced since the last call.
    pub fn outbox(&mut self) -> Vec<Outgoing> {
        match &mut self.kind {
            Kind::Particles { outbox, .. } => std::mem::take(outbox),
            _ => Vec::new(),
        }
    }

    /// Takes an update from another group. `Ok(false)`: nothing here needed
    /// it (no neighbour of the sender lives here, or it is stale or
    /// repeated), which is normal on a broadcast medium.
    pub fn deliver(&mut self, update: &NeighbourUpdate) -> Result<bool, DeliverError> {
        if update.from >= self.population {
            return Err(DeliverError::UnknownSender { from: update.from, population: self.population });
        }
        update.validate().map_err(|error| DeliverError::Invalid { from: update.from, error })?;
        if let Some(e) = update.entries.iter().find(|e| e.params.len() != self.dimension) {
            return Err(DeliverError::WrongDimension {
                from: update.from,
                expected: self.dimension,
                found: e.params.len(),
            });
        }
        let Kind::Particles { particles, .. } = &mut self.kind else {
            return Ok(false);
        };
        let shared = Arc::new(update.clone());
        let touched: Vec<usize> =
            particles.iter_mut().enumerate().filter_map(|(i, p)| p.receive(&shared).then_some(i)).collect();
        let accepted = !touched.is_empty();
        self.settle(touched);
        Ok(accepted)
    }

    /// Whether every particle has finished its iterations.
    pub fn done(&self) -> bool {
        match &self.kind {
            Kind::Particles { particles, .. } => particles.iter().all(Particle::done),
            Kind::Central(c) => c.done(),
            Kind::Empty => true,
        }
    }

    /// Per iteration: the evaluations of this group's particles so far and
    /// the best of their personal bests. Merge groups' histories with
    /// [`crate::optim::merge_histories`].
    pub fn history(&self) -> &[IterationRecord] {
        &self.history
    }

    /// Evaluations told to this group's live particles so far (for ocbaC's
    /// central machine, to the swarm).
    pub fn evaluations(&self) -> u64 {
        match &self.kind {
            Kind::Particles { particles, .. } => particles.iter().map(Particle::evaluations).sum(),
            Kind::Central(_) => self.history.last().map_or(0, |r| r.evaluations),
            Kind::Empty => 0,
        }
    }

    /// Settles the group after particles in `touched` (slots) changed:
    /// each may act on what it holds; the updates it sent go to its
    /// neighbours in this group, which are settled in turn, and to the outbox
    /// for the others. (Only a tell makes a particle send, and only a
    /// received update or a ring change makes a waiting particle move on.)
    /// Then extends the group's history.
    fn settle(&mut self, mut touched: Vec<usize>) {
        match &mut self.kind {
            Kind::Particles { particles, outbox, frozen, .. } => {
                while let Some(slot) = touched.pop() {
                    particles[slot].advance(&self.settings);
                    for sent in particles[slot].take_sent() {
                        let mut remote = Vec::new();
                        for &to in &sent.to {
                            if Self::owner(to, self.robots) == self.robot {
                                if let Some(local) = slot_of(particles, to)
                                    && particles[local].receive(&sent.update)
                                {
                                    touched.push(local);
                                }
                            } else {
                                remote.push(to);
                            }
                        }
                        if !remote.is_empty() {
                            outbox.push(Outgoing { to: remote, update: sent.update.as_ref().clone() });
                        }
                    }
                }
                // The group's record of an iteration: once every particle has
                // finished it, their evaluations added up and the best of their
                // personal bests (the rule of `merge_histories`), its retired
                // particles' frozen records included (`merge_with_retired`).
                while !particles.is_empty() && particles.iter().all(|p| p.next_record().is_some()) {
                    let t = self.history.len() as u32;
                    let mut records: Vec<IterationRecord> =
                        particles.iter_mut().map(|p| p.take_record().expect("checked")).collect();
                    records.extend(frozen.iter_mut().filter_map(|f| f.record_for(t)));
                    self.history.push(merge_records(t, &records));
                }
            }
            Kind::Central(c) => {
                let known = self.history.len();
                self.history.extend_from_slice(&c.history()[known..]);
            }
            Kind::Empty => {}
        }
    }

    /// The step (iteration, phase) particle `particle` of this group is in;
    /// `None` once it is done, or if it is not here.
    pub fn step(&self, particle: u32) -> Option<PhaseId> {
        self.particle(particle).filter(|p| !p.done()).map(Particle::step)
    }

    /// The neighbours particle `particle` of this group waits for in its
    /// current step (none once done); `None` if it is not here.
    pub fn neighbours(&self, particle: u32) -> Option<Vec<u32>> {
        self.particle(particle).map(Particle::neighbours)
    }

    /// The live particles whose updates this group's particles still need,
    /// now or later, ascending: the agents hosting them are those whose
    /// reports this agent waits for (recompute it after every ring change).
    pub fn peers(&self) -> Vec<u32> {
        let Kind::Particles { particles, .. } = &self.kind else {
            return Vec::new();
        };
        let mut peers: Vec<u32> = particles.iter().flat_map(Particle::peers).collect();
        peers.sort_unstable();
        peers.dedup();
        peers
    }

    /// The personal best of particle `particle` of this group, with the
    /// statistics it holds (`None` if it is not here or has none yet).
    pub fn personal_best(&self, particle: u32) -> Option<Belief> {
        self.particle(particle)?.personal_best()
    }

    /// The best candidate particle `particle`'s neighbourhood-best
    /// computation can draw on now: its personal best, the candidates its
    /// neighbours last shared, and its lost neighbours' legacy.
    pub fn neighbourhood_best(&self, particle: u32) -> Option<Belief> {
        self.particle(particle)?.neighbourhood_best()
    }

    /// The legacy candidates particle `particle` keeps of its lost
    /// neighbours (the legacy rule, see [`Group`]).
    pub fn legacy(&self, particle: u32) -> Vec<Belief> {
        self.particle(particle).map(|p| p.legacy().collect()).unwrap_or_default()
    }

    fn particle(&self, particle: u32) -> Option<&Particle> {
        match &self.kind {
            Kind::Particles { particles, .. } => slot_of(particles, particle).map(|s| &particles[s]),
            _ => None,
        }
    }
}

/// The slot of particle `p` among `particles` (ascending).
fn slot_of(particles: &[Particle], p: u32) -> Option<usize> {
    particles.binary_search_by_key(&p, Particle::index).ok()
}
