//! The particles one robot owns, behind one ask/tell interface.

use std::sync::Arc;

use protocol::{InvalidMessage, NeighbourUpdate, Validate};
use serde::{Deserialize, Serialize};

use super::central::Central;
use super::checkpoint::{self, Inconsistent};
use super::config::{Algorithm, ConfigError, OptimizerConfig};
use super::particle::{Particle, Settings};
use super::ring::Ring;
use super::{IterationRecord, Request, TellError, extend_merged};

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
    #[error(
        "update from particle {from} has a candidate of {found} parameters, expected {expected}"
    )]
    WrongDimension {
        from: u32,
        expected: usize,
        found: usize,
    },
    #[error("update from particle {from} is malformed: {error}")]
    Invalid { from: u32, error: InvalidMessage },
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
enum Kind {
    Particles {
        ring: Ring,
        particles: Vec<Particle>,
        outbox: Vec<Outgoing>,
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
pub fn build_groups(
    config: &OptimizerConfig,
    seed: u64,
    robots: usize,
) -> Result<Vec<Group>, ConfigError> {
    let robots = if matches!(config.algorithm, Algorithm::OcbaC { .. }) {
        1.min(robots)
    } else {
        robots
    };
    if robots == 0 {
        return Err(ConfigError::Robots(0));
    }
    (0..robots)
        .map(|r| Group::new(config, seed, r, robots))
        .collect()
}

impl Group {
    /// The group of robot `robot` out of `robots`.
    pub fn new(
        config: &OptimizerConfig,
        seed: u64,
        robot: usize,
        robots: usize,
    ) -> Result<Self, ConfigError> {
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
                Kind::Central(Box::new(Central::new(&settings, ring)))
            }
            Algorithm::OcbaC { .. } => Kind::Empty,
            _ => {
                let particles: Vec<Particle> = Self::indexes(robot, robots, ring.population())
                    .map(|p| Particle::new(p, ring.neighbours(p), &settings))
                    .collect();
                if particles.is_empty() {
                    Kind::Empty
                } else {
                    Kind::Particles {
                        ring,
                        particles,
                        outbox: Vec::new(),
                    }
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

    /// The particles robot `robot` of `robots` owns: `p mod robots == robot`.
    fn indexes(robot: usize, robots: usize, population: u32) -> impl Iterator<Item = u32> {
        (robot as u64..population as u64)
            .step_by(robots)
            .map(|p| p as u32)
    }

    /// Checks the invariants the methods rely on, for a state that was not
    /// built by [`new`](Self::new) and the calls since (a restored
    /// checkpoint): what `new` would have built for these settings and robot,
    /// and a consistent state in every machine.
    pub(crate) fn check(&self) -> Result<(), Inconsistent> {
        let s = &self.settings;
        let config = OptimizerConfig::new(s.pso.clone(), s.algorithm);
        config
            .validate()
            .map_err(|e| Inconsistent::new(format!("its configuration is invalid: {e}")))?;
        checkpoint::ensure(config.iterations() == s.iterations, || {
            format!(
                "{} iterations, the configuration says {}",
                s.iterations,
                config.iterations()
            )
        })?;
        checkpoint::ensure(self.robots >= 1 && self.robot < self.robots, || {
            format!("robot {} of {} robots", self.robot, self.robots)
        })?;
        checkpoint::ensure(
            self.population as usize == s.pso.population && self.dimension == s.pso.dimension,
            || {
                format!(
                    "{} particles of {} parameters, the configuration says {} of {}",
                    self.population, self.dimension, s.pso.population, s.pso.dimension
                )
            },
        )?;
        let ring = Ring::new(s.pso.population, s.pso.neighbourhood_size)
            .map_err(|e| Inconsistent::new(format!("its ring is invalid: {e}")))?;
        let expected: Vec<u32> = match s.algorithm {
            Algorithm::OcbaC { .. } => Vec::new(),
            _ => Self::indexes(self.robot, self.robots, self.population).collect(),
        };
        match &self.kind {
            Kind::Particles {
                ring: held,
                particles,
                outbox,
            } => {
                let indexes: Vec<u32> = particles.iter().map(Particle::index).collect();
                checkpoint::ensure(
                    !indexes.is_empty() && indexes == expected && *held == ring,
                    || {
                        format!(
                            "robot {} of {} holds particles {indexes:?}, expected {expected:?}",
                            self.robot, self.robots
                        )
                    },
                )?;
                for p in particles {
                    p.check(s, &ring, self.history.len())?;
                }
                for out in outbox {
                    checkpoint::ensure(
                        indexes.contains(&out.update.from)
                            && !out.to.is_empty()
                            && out.to.iter().all(|&to| {
                                to < self.population && ring.are_neighbours(to, out.update.from)
                            })
                            && out.update.validate().is_ok()
                            && out
                                .update
                                .entries
                                .iter()
                                .all(|e| e.params.len() == self.dimension),
                        || format!("a bad outgoing update from particle {}", out.update.from),
                    )?;
                }
            }
            Kind::Central(c) => {
                checkpoint::ensure(
                    matches!(s.algorithm, Algorithm::OcbaC { .. }) && self.robot == 0,
                    || {
                        format!(
                            "robot {} holds the central machine of {}",
                            self.robot,
                            s.algorithm.kind()
                        )
                    },
                )?;
                c.check(s, &ring)?;
                checkpoint::ensure(self.history == c.history(), || {
                    format!(
                        "the group records {} iterations, its machine {}",
                        self.history.len(),
                        c.history().len()
                    )
                })?;
            }
            Kind::Empty => {
                let central = matches!(s.algorithm, Algorithm::OcbaC { .. }) && self.robot == 0;
                checkpoint::ensure(expected.is_empty() && !central, || {
                    format!(
                        "robot {} holds no particles, expected {expected:?}",
                        self.robot
                    )
                })?;
                checkpoint::ensure(self.history.is_empty(), || {
                    "a group without particles has a history".to_string()
                })?;
            }
        }
        checkpoint::ensure(
            self.history.len() <= s.iterations as usize
                && self.history.iter().enumerate().all(|(t, r)| {
                    r.iteration as usize == t
                        && r.best.params.len() == self.dimension
                        && r.best.stats.validate().is_ok()
                }),
            || format!("a bad history of {} records", self.history.len()),
        )
    }

    /// The robot that owns particle `particle` among `robots`.
    pub fn owner(particle: u32, robots: usize) -> usize {
        particle as usize % robots.max(1)
    }

    /// Whether this group is ocbaC's central machine.
    pub fn is_central(&self) -> bool {
        matches!(self.kind, Kind::Central(_))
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
            Kind::Particles { particles, .. } => {
                particles.iter().flat_map(|p| p.requests()).collect()
            }
            Kind::Central(c) => c.requests().collect(),
            Kind::Empty => Vec::new(),
        }
    }

    /// The fitness of one request.
    pub fn tell(&mut self, request: &Request, fitness: f64) -> Result<(), TellError> {
        let key = request.key;
        let unknown = TellError::UnknownRequest {
            particle: key.particle,
            index: key.index,
        };
        match &mut self.kind {
            Kind::Particles { particles, .. } => {
                if Self::owner(key.particle, self.robots) != self.robot {
                    return Err(unknown);
                }
                let slot = (key.particle as usize - self.robot) / self.robots;
                particles
                    .get_mut(slot)
                    .ok_or(unknown)?
                    .tell(&self.settings, key.index, fitness)?;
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
            return Err(DeliverError::UnknownSender {
                from: update.from,
                population: self.population,
            });
        }
        update.validate().map_err(|error| DeliverError::Invalid {
            from: update.from,
            error,
        })?;
        if let Some(e) = update
            .entries
            .iter()
            .find(|e| e.params.len() != self.dimension)
        {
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
        let touched: Vec<usize> = particles
            .iter_mut()
            .enumerate()
            .filter_map(|(i, p)| p.receive(&shared).then_some(i))
            .collect();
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

    /// Settles the group after particles in `touched` (slots) changed:
    /// each may act on what it holds; the updates it sent go to its
    /// neighbours in this group, which are settled in turn, and to the outbox
    /// for the others. (Only a tell makes a particle send, and only a
    /// received update makes a waiting particle move on.) Then extends the
    /// group's history.
    fn settle(&mut self, mut touched: Vec<usize>) {
        match &mut self.kind {
            Kind::Particles {
                ring,
                particles,
                outbox,
            } => {
                while let Some(slot) = touched.pop() {
                    particles[slot].advance(&self.settings);
                    for update in particles[slot].take_sent() {
                        let mut remote = Vec::new();
                        for to in ring.neighbours(update.from) {
                            if Self::owner(to, self.robots) == self.robot {
                                let local = (to as usize - self.robot) / self.robots;
                                if particles[local].receive(&update) {
                                    touched.push(local);
                                }
                            } else {
                                remote.push(to);
                            }
                        }
                        if !remote.is_empty() {
                            outbox.push(Outgoing {
                                to: remote,
                                update: update.as_ref().clone(),
                            });
                        }
                    }
                }
                // The group's record of an iteration: once every particle has
                // finished it, their evaluations added up and the best of their
                // personal bests (the rule of `merge_histories`).
                while particles.iter().all(|p| p.next_record().is_some()) {
                    let records: Vec<IterationRecord> = particles
                        .iter_mut()
                        .map(|p| p.take_record().expect("checked"))
                        .collect();
                    let slices: Vec<&[IterationRecord]> =
                        records.iter().map(std::slice::from_ref).collect();
                    let mut merged = Vec::new();
                    extend_merged(&mut merged, &slices);
                    self.history.extend(merged);
                }
            }
            Kind::Central(c) => {
                let known = self.history.len();
                self.history.extend_from_slice(&c.history()[known..]);
            }
            Kind::Empty => {}
        }
    }
}
