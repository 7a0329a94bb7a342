//! The consistency checks of a group's state that was not built by
//! [`Group::new`] and the calls since (a restored checkpoint).

use protocol::Validate;

use super::{Group, Kind};
use crate::optim::checkpoint::{self, Inconsistent};
use crate::optim::config::{Algorithm, OptimizerConfig};
use crate::optim::particle::Particle;
use crate::optim::ring::Ring;

impl Group {
    /// Checks the invariants the methods rely on, for a state that was not
    /// built by [`new`](Self::new) and the calls since (a restored
    /// checkpoint): what `new` would have built for these settings and robot,
    /// and a consistent state in every machine.
    pub(crate) fn check(&self) -> Result<(), Inconsistent> {
        let s = &self.settings;
        let config = OptimizerConfig::new(s.pso.clone(), s.algorithm);
        config.validate().map_err(|e| Inconsistent::new(format!("its configuration is invalid: {e}")))?;
        checkpoint::ensure(config.iterations() == s.iterations, || {
            format!("{} iterations, the configuration says {}", s.iterations, config.iterations())
        })?;
        checkpoint::ensure(self.robots >= 1 && self.robot < self.robots, || {
            format!("robot {} of {} robots", self.robot, self.robots)
        })?;
        checkpoint::ensure(self.population as usize == s.pso.population && self.dimension == s.pso.dimension, || {
            format!(
                "{} particles of {} parameters, the configuration says {} of {}",
                self.population, self.dimension, s.pso.population, s.pso.dimension
            )
        })?;
        let ring = Ring::new(s.pso.population, s.pso.neighbourhood_size)
            .map_err(|e| Inconsistent::new(format!("its ring is invalid: {e}")))?;
        let expected: Vec<u32> = match s.algorithm {
            Algorithm::OcbaC { .. } => Vec::new(),
            _ => Self::indexes(self.robot, self.robots, self.population).collect(),
        };
        match &self.kind {
            Kind::Particles { ring: held, particles, outbox, absent, frozen } => {
                let indexes: Vec<u32> = particles.iter().map(Particle::index).collect();
                let live: Vec<u32> = expected.iter().copied().filter(|p| !absent.contains(p)).collect();
                let retired: Vec<u32> = expected.iter().copied().filter(|p| absent.contains(p)).collect();
                let frozen_ids: Vec<u32> = frozen.iter().map(|f| f.particle).collect();
                checkpoint::ensure(
                    !expected.is_empty() && indexes == live && frozen_ids == retired && *held == ring,
                    || {
                        format!(
                            "robot {} of {} holds particles {indexes:?} and retired {frozen_ids:?}, expected {expected:?}",
                            self.robot, self.robots
                        )
                    },
                )?;
                checkpoint::ensure(
                    absent.iter().all(|&p| p < self.population) && absent.len() < self.population as usize,
                    || format!("retired particles {absent:?} of {}", self.population),
                )?;
                for p in particles {
                    p.check(s, self.history.len())?;
                }
                for f in frozen {
                    f.check(self.history.len())?;
                }
                for out in outbox {
                    checkpoint::ensure(
                        indexes.contains(&out.update.from)
                            && !out.to.is_empty()
                            && out.to.windows(2).all(|w| w[0] < w[1])
                            && out.to.iter().all(|&to| to < self.population && to != out.update.from)
                            && out.update.validate().is_ok()
                            && out.update.entries.iter().all(|e| e.params.len() == self.dimension),
                        || format!("a bad outgoing update from particle {}", out.update.from),
                    )?;
                }
            }
            Kind::Central(c) => {
                checkpoint::ensure(matches!(s.algorithm, Algorithm::OcbaC { .. }) && self.robot == 0, || {
                    format!("robot {} holds the central machine of {}", self.robot, s.algorithm.kind())
                })?;
                c.check(s, &ring)?;
                checkpoint::ensure(self.history == c.history(), || {
                    format!("the group records {} iterations, its machine {}", self.history.len(), c.history().len())
                })?;
            }
            Kind::Empty => {
                let central = matches!(s.algorithm, Algorithm::OcbaC { .. }) && self.robot == 0;
                checkpoint::ensure(expected.is_empty() && !central, || {
                    format!("robot {} holds no particles, expected {expected:?}", self.robot)
                })?;
                checkpoint::ensure(self.history.is_empty(), || "a group without particles has a history".to_string())?;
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
}
