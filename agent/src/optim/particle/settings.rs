//! The settings every machine of a run shares, and the points of its
//! iterations and phases a particle goes through ([`PhaseId`]).

use serde::{Deserialize, Serialize};

use crate::optim::checkpoint;
use crate::optim::config::{Algorithm, OptimizerConfig, PsoConfig};

/// A point in a particle's sequence of phases: an optimiser iteration and
/// the allocation phase within it (0 for algorithms without phases; ocbaD's
/// n_0 phase and its Delta phases otherwise). Not a control step of the
/// arena. Points compare in the order a particle goes through them
/// (iteration first), and encode as the two numbers in that order.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct PhaseId {
    pub iteration: u32,
    pub phase: u32,
}

impl PhaseId {
    pub const fn new(iteration: u32, phase: u32) -> Self {
        Self { iteration, phase }
    }
}

/// What every machine of a run shares. The
/// [`Group`](crate::optim::Group) owns the one copy and lends it to its
/// particles (or to the central machine) on every call, so a checkpoint
/// holds it once.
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

    /// The point after `at`.
    pub fn next(&self, at: PhaseId) -> PhaseId {
        if at.phase + 1 < self.phases() {
            PhaseId::new(at.iteration, at.phase + 1)
        } else {
            PhaseId::new(at.iteration.saturating_add(1), 0)
        }
    }

    /// The first point after the run.
    pub fn end(&self) -> PhaseId {
        PhaseId::new(self.iterations, 0)
    }
}
