//! The settings every machine of a run shares, and the steps a particle
//! goes through.

use serde::{Deserialize, Serialize};

use crate::optim::checkpoint;
use crate::optim::config::{Algorithm, OptimizerConfig, PsoConfig};

/// A point in a particle's sequence of phases: (iteration, phase). Steps
/// compare in the order a particle goes through them.
pub type Step = (u32, u32);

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

    /// The step after `step`.
    pub fn next(&self, (iteration, phase): Step) -> Step {
        if phase + 1 < self.phases() { (iteration, phase + 1) } else { (iteration.saturating_add(1), 0) }
    }

    /// The first step after the run.
    pub fn end(&self) -> Step {
        (self.iterations, 0)
    }
}
