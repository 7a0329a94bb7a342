//! Optimiser parameters, with the thesis' values as defaults and presets,
//! and their validation.
//!
//! In TOML (kebab-case; every field may be left out):
//! ```toml
//! [pso]
//! population = 24            # N_p
//! neighbourhood-size = 3     # N_n, counts the particle itself
//! initial-range = 20.0       # X_init
//! # iterations = 50          # N_i; left out: the thesis' value for the algorithm
//!
//! [algorithm]
//! kind = "ocbad"             # std | rep | pbest | ocbac | ocbad
//! iteration-budget = 10      # B_i
//! initial-samples = 2        # n_0
//! delta = 1                  # Delta
//! ```

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Parameters every PSO variant shares (tables 5.1, 10.2, 11.1, 12.1).
/// The default is table 11.1 (= table 12.1), the setting of the PSO OCBA
/// chapters.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", default, deny_unknown_fields)]
pub struct PsoConfig {
    /// D, the number of parameters a candidate has. Set by the problem (the
    /// controller's parameter count, the benchmark's dimension).
    pub dimension: usize,
    /// N_p, the population size. Equation 5.3 suggests `max(D, N_rob)`
    /// ([`crate::optim::budget::population_size`]).
    pub population: usize,
    /// N_i. `None`: the thesis' value for the algorithm (tables 11.2 and
    /// 11.3, [`Algorithm::thesis_iterations`]), so that all algorithms get
    /// the same evaluation budget.
    pub iterations: Option<u32>,
    /// w_I, weight of the previous velocity (equation 3.8).
    pub inertia: f64,
    /// w_p, weight of the attraction to the personal best.
    pub personal_weight: f64,
    /// w_n, weight of the attraction to the neighbourhood best.
    pub neighbourhood_weight: f64,
    /// X_init: positions and velocities start uniform in [-X_init, X_init]
    /// and velocities are clamped to it (section 3.6.1).
    pub initial_range: f64,
    /// N_n, the ring neighbourhood size counting the particle itself: 3 is one
    /// neighbour on each side (figure 3.6); chapter 12 also uses 7, 15 and 24.
    /// Odd, or at least N_p (the whole swarm).
    pub neighbourhood_size: usize,
}

impl Default for PsoConfig {
    fn default() -> Self {
        Self::table_11_1()
    }
}

impl PsoConfig {
    /// Table 11.1 (and 12.1): obstacle avoidance with PSO OCBA, 24 particles
    /// of 24 parameters, ring of 3.
    pub fn table_11_1() -> Self {
        Self {
            dimension: 24,
            population: 24,
            iterations: None,
            inertia: 0.8,
            personal_weight: 2.0,
            neighbourhood_weight: 2.0,
            initial_range: 20.0,
            neighbourhood_size: 3,
        }
    }

    /// Table 5.1, benchmark functions column: 100 particles, 500 iterations,
    /// w_I = 0.6, X_init = 5.12 (noise-free PSO std).
    pub fn table_5_1_benchmark() -> Self {
        Self { population: 100, iterations: Some(500), inertia: 0.6, initial_range: 5.12, ..Self::table_11_1() }
    }

    /// Table 5.1, obstacle avoidance column (full-time adaptation baseline,
    /// used with PSO pbest: N_re = 1, t_e = 150 s).
    pub fn table_5_1_obstacle() -> Self {
        Self { population: 100, iterations: Some(50), ..Self::table_11_1() }
    }

    /// Table 5.2, limited-time adaptation (PSO pbest, t_e = 20 s); the
    /// parameters it does not list keep their table 5.1 values.
    pub fn table_5_2() -> Self {
        Self { population: 24, iterations: Some(30), ..Self::table_5_1_obstacle() }
    }

    /// Table 10.2, noisy benchmark functions: 24 particles, X_init = 5.12,
    /// w_I = 0.8, 4000 iterations of PSO std (2000 of PSO pbest: scale with
    /// [`crate::optim::budget::iterations_for_evaluations`]).
    pub fn table_10_2() -> Self {
        Self { iterations: Some(4000), initial_range: 5.12, ..Self::table_11_1() }
    }
}

/// The five algorithms with their own parameters (tables 11.2 and 11.3).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "kind", rename_all = "kebab-case", rename_all_fields = "kebab-case", deny_unknown_fields)]
pub enum Algorithm {
    /// PSO std (figure 3.5): every new position evaluated once, no
    /// re-evaluation.
    Std,
    /// PSO rep (section 11.2): every new position evaluated `evaluations`
    /// times (10 in the thesis), no re-evaluation.
    Rep {
        #[serde(default = "default_rep_evaluations")]
        evaluations: u32,
    },
    /// PSO pbest (figure 3.7, Pugh et al.): new positions once, and the
    /// personal best re-evaluated once per iteration and averaged.
    Pbest,
    /// PSO ocbaC (figure 11.1): centralised OCBA over all new positions and
    /// personal bests.
    #[serde(rename = "ocbac")]
    OcbaC {
        /// B_i, evaluations per iteration for the whole swarm (240).
        #[serde(default = "default_ocbac_budget")]
        iteration_budget: u32,
        /// n_0, samples of every new position before allocating (2).
        #[serde(default = "default_initial_samples")]
        initial_samples: u32,
        /// Delta, samples allocated per OCBA step (4, the number of robots).
        #[serde(default = "default_ocbac_delta")]
        delta: u32,
    },
    /// PSO ocbaD (figure 11.2): each particle allocates its own budget over
    /// its neighbourhood's candidates. After its n_0 initial samples a
    /// particle has `B_i - n_0` samples left to allocate: figure 11.2's line 6
    /// subtracts `n_0 N_p`, copied from figure 11.1, which with B_i = 10 would
    /// leave nothing (the text: B_i is "1/24 the budget of the centralized
    /// version", so 24 particles use the same 240 evaluations per iteration).
    #[serde(rename = "ocbad")]
    OcbaD {
        /// B_i, evaluations per iteration of one particle (10 = 240 / 24).
        #[serde(default = "default_ocbad_budget")]
        iteration_budget: u32,
        /// n_0, samples of the particle's new position (2).
        #[serde(default = "default_initial_samples")]
        initial_samples: u32,
        /// Delta, samples allocated per step between two exchanges with the
        /// neighbours (1).
        #[serde(default = "default_ocbad_delta")]
        delta: u32,
    },
}

fn default_rep_evaluations() -> u32 {
    10
}
fn default_ocbac_budget() -> u32 {
    240
}
fn default_ocbad_budget() -> u32 {
    10
}
fn default_initial_samples() -> u32 {
    2
}
fn default_ocbac_delta() -> u32 {
    4
}
fn default_ocbad_delta() -> u32 {
    1
}

impl Default for Algorithm {
    /// PSO ocbaD, the thesis' proposal, with table 11.3's values.
    fn default() -> Self {
        AlgorithmKind::OcbaD.thesis_default()
    }
}

impl Algorithm {
    pub fn kind(&self) -> AlgorithmKind {
        match self {
            Algorithm::Std => AlgorithmKind::Std,
            Algorithm::Rep { .. } => AlgorithmKind::Rep,
            Algorithm::Pbest => AlgorithmKind::Pbest,
            Algorithm::OcbaC { .. } => AlgorithmKind::OcbaC,
            Algorithm::OcbaD { .. } => AlgorithmKind::OcbaD,
        }
    }

    /// N_i of tables 11.2 and 11.3 (500, 50, 250, 50, 50): the same 12,000
    /// evaluations for 24 particles whatever the algorithm.
    pub fn thesis_iterations(&self) -> u32 {
        match self {
            Algorithm::Std => 500,
            Algorithm::Rep { .. } => 50,
            Algorithm::Pbest => 250,
            Algorithm::OcbaC { .. } | Algorithm::OcbaD { .. } => 50,
        }
    }
}

/// The algorithm names, without their parameters.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[serde(rename_all = "kebab-case")]
pub enum AlgorithmKind {
    Std,
    Rep,
    Pbest,
    #[serde(rename = "ocbac")]
    OcbaC,
    #[serde(rename = "ocbad")]
    OcbaD,
}

impl AlgorithmKind {
    pub const ALL: [AlgorithmKind; 5] =
        [AlgorithmKind::Std, AlgorithmKind::Rep, AlgorithmKind::Pbest, AlgorithmKind::OcbaC, AlgorithmKind::OcbaD];

    pub fn name(self) -> &'static str {
        match self {
            AlgorithmKind::Std => "std",
            AlgorithmKind::Rep => "rep",
            AlgorithmKind::Pbest => "pbest",
            AlgorithmKind::OcbaC => "ocbac",
            AlgorithmKind::OcbaD => "ocbad",
        }
    }

    /// The algorithm with the parameters of tables 11.2 and 11.3.
    pub fn thesis_default(self) -> Algorithm {
        match self {
            AlgorithmKind::Std => Algorithm::Std,
            AlgorithmKind::Rep => Algorithm::Rep { evaluations: default_rep_evaluations() },
            AlgorithmKind::Pbest => Algorithm::Pbest,
            AlgorithmKind::OcbaC => Algorithm::OcbaC {
                iteration_budget: default_ocbac_budget(),
                initial_samples: default_initial_samples(),
                delta: default_ocbac_delta(),
            },
            AlgorithmKind::OcbaD => Algorithm::OcbaD {
                iteration_budget: default_ocbad_budget(),
                initial_samples: default_initial_samples(),
                delta: default_ocbad_delta(),
            },
        }
    }
}

impl fmt::Display for AlgorithmKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for AlgorithmKind {
    type Err = ConfigError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase();
        AlgorithmKind::ALL
            .into_iter()
            .find(|k| k.name() == lower)
            .ok_or_else(|| ConfigError::UnknownAlgorithm(s.to_string()))
    }
}

/// A complete optimiser configuration.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(rename_all = "kebab-case", default, deny_unknown_fields)]
pub struct OptimizerConfig {
    pub pso: PsoConfig,
    pub algorithm: Algorithm,
    /// The particles start from this state, one per particle in order,
    /// instead of section 3.6.1's random one: section 5.7's hybrid run
    /// ([`pool`](super::pool)). Set from the experiment's
    /// `learning.init-from`, never written in `[learning.optimizer]`.
    #[serde(skip)]
    pub start: Option<Vec<protocol::ParticleState>>,
}

impl OptimizerConfig {
    pub fn new(pso: PsoConfig, algorithm: Algorithm) -> Self {
        Self { pso, algorithm, start: None }
    }

    /// N_i: the configured value, or the thesis' for the algorithm.
    pub fn iterations(&self) -> u32 {
        self.pso.iterations.unwrap_or_else(|| self.algorithm.thesis_iterations())
    }

    /// Checks every field; the error names the field and its value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let p = &self.pso;
        if p.dimension == 0 {
            return Err(ConfigError::Dimension(p.dimension));
        }
        if p.population == 0 || p.population > u32::MAX as usize {
            return Err(ConfigError::Population(p.population));
        }
        if self.iterations() == 0 {
            return Err(ConfigError::Iterations(0));
        }
        if !p.inertia.is_finite() {
            return Err(ConfigError::NotFinite { field: "inertia", value: p.inertia });
        }
        for (field, value) in [("personal weight", p.personal_weight), ("neighbourhood weight", p.neighbourhood_weight)]
        {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError::Weight { field, value });
            }
        }
        if !(p.initial_range.is_finite() && p.initial_range > 0.0) {
            return Err(ConfigError::InitialRange(p.initial_range));
        }
        check_neighbourhood(p.neighbourhood_size, p.population)?;
        if let Some(start) = &self.start {
            super::pool::check_pool(start, p.population, p.dimension)?;
        }
        match self.algorithm {
            Algorithm::Std | Algorithm::Pbest => {}
            Algorithm::Rep { evaluations } => {
                if evaluations == 0 {
                    return Err(ConfigError::RepEvaluations(evaluations));
                }
            }
            Algorithm::OcbaC { iteration_budget, initial_samples, delta }
            | Algorithm::OcbaD { iteration_budget, initial_samples, delta } => {
                let kind = self.algorithm.kind();
                if initial_samples == 0 {
                    return Err(ConfigError::InitialSamples { algorithm: kind, value: initial_samples });
                }
                if delta == 0 {
                    return Err(ConfigError::Delta { algorithm: kind, value: delta });
                }
                let needed = match kind {
                    AlgorithmKind::OcbaC => initial_samples as u64 * p.population as u64,
                    _ => initial_samples as u64,
                };
                if (iteration_budget as u64) < needed {
                    return Err(ConfigError::IterationBudget { algorithm: kind, budget: iteration_budget, needed });
                }
            }
        }
        Ok(())
    }
}

/// The neighbourhood-size rule shared by the configuration and [`crate::optim::Ring`].
pub(crate) fn check_neighbourhood(size: usize, population: usize) -> Result<(), ConfigError> {
    if size < 3 {
        return Err(ConfigError::NeighbourhoodTooSmall(size));
    }
    if size.is_multiple_of(2) && size < population {
        return Err(ConfigError::NeighbourhoodEven { size, population });
    }
    Ok(())
}

/// What is wrong with a configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("dimension {0} must be at least 1")]
    Dimension(usize),
    #[error("population size {0} must be between 1 and 2^32 - 1")]
    Population(usize),
    #[error("iterations {0} must be at least 1")]
    Iterations(u32),
    #[error("{field} {value} must be a finite number")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{field} {value} must be finite and not negative")]
    Weight { field: &'static str, value: f64 },
    #[error("initial range {0} must be positive and finite")]
    InitialRange(f64),
    #[error("neighbourhood size {0} must be odd and at least 3")]
    NeighbourhoodTooSmall(usize),
    #[error("neighbourhood size {size} must be odd, or cover the whole population of {population}")]
    NeighbourhoodEven { size: usize, population: usize },
    #[error("evaluations of new candidates {0} must be at least 1")]
    RepEvaluations(u32),
    #[error("{algorithm} initial samples {value} must be at least 1")]
    InitialSamples { algorithm: AlgorithmKind, value: u32 },
    #[error("{algorithm} delta {value} must be at least 1")]
    Delta { algorithm: AlgorithmKind, value: u32 },
    #[error("{algorithm} iteration budget {budget} is less than the {needed} initial samples it must take")]
    IterationBudget { algorithm: AlgorithmKind, budget: u32, needed: u64 },
    #[error("unknown algorithm '{0}' (expected std, rep, pbest, ocbac or ocbad)")]
    UnknownAlgorithm(String),
    #[error("number of robots {0} must be at least 1")]
    Robots(usize),
    #[error("robot {robot} does not exist among {robots} robots")]
    Robot { robot: usize, robots: usize },
    #[error("the pool of particles to start from does not fit the run: {0}")]
    Pool(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(f: impl FnOnce(&mut OptimizerConfig)) -> Result<(), ConfigError> {
        let mut c = OptimizerConfig::default();
        f(&mut c);
        c.validate()
    }

    #[test]
    fn thesis_defaults_are_valid() {
        for kind in AlgorithmKind::ALL {
            for pso in [
                PsoConfig::table_11_1(),
                PsoConfig::table_5_1_benchmark(),
                PsoConfig::table_5_1_obstacle(),
                PsoConfig::table_5_2(),
                PsoConfig::table_10_2(),
            ] {
                OptimizerConfig::new(pso, kind.thesis_default()).validate().unwrap();
            }
        }
        let c = OptimizerConfig::default();
        assert_eq!(c.algorithm.kind(), AlgorithmKind::OcbaD);
        assert_eq!(c.iterations(), 50);
        assert_eq!(
            (c.pso.population, c.pso.neighbourhood_size, c.pso.initial_range, c.pso.inertia),
            (24, 3, 20.0, 0.8)
        );
        assert_eq!(AlgorithmKind::ALL.map(|k| k.thesis_default().thesis_iterations()), [500, 50, 250, 50, 50]);
    }

    #[test]
    fn errors_name_field_and_value() {
        let msg = |r: Result<(), ConfigError>| r.unwrap_err().to_string();
        assert_eq!(msg(with(|c| c.pso.neighbourhood_size = 2)), "neighbourhood size 2 must be odd and at least 3");
        assert_eq!(
            msg(with(|c| c.pso.neighbourhood_size = 4)),
            "neighbourhood size 4 must be odd, or cover the whole population of 24"
        );
        // 24 is the whole swarm (chapter 12), and so is anything larger.
        with(|c| c.pso.neighbourhood_size = 24).unwrap();
        with(|c| c.pso.neighbourhood_size = 30).unwrap();
        assert_eq!(msg(with(|c| c.pso.population = 0)), "population size 0 must be between 1 and 2^32 - 1");
        assert_eq!(msg(with(|c| c.pso.dimension = 0)), "dimension 0 must be at least 1");
        assert_eq!(msg(with(|c| c.pso.iterations = Some(0))), "iterations 0 must be at least 1");
        assert_eq!(msg(with(|c| c.pso.inertia = f64::NAN)), "inertia NaN must be a finite number");
        assert_eq!(msg(with(|c| c.pso.personal_weight = -1.0)), "personal weight -1 must be finite and not negative");
        assert_eq!(msg(with(|c| c.pso.initial_range = 0.0)), "initial range 0 must be positive and finite");
        assert_eq!(
            msg(with(|c| c.algorithm = Algorithm::Rep { evaluations: 0 })),
            "evaluations of new candidates 0 must be at least 1"
        );
        assert_eq!(
            msg(with(|c| c.algorithm = Algorithm::OcbaC { iteration_budget: 40, initial_samples: 2, delta: 4 })),
            "ocbac iteration budget 40 is less than the 48 initial samples it must take"
        );
        assert_eq!(
            msg(with(|c| c.algorithm = Algorithm::OcbaD { iteration_budget: 10, initial_samples: 2, delta: 0 })),
            "ocbad delta 0 must be at least 1"
        );
        assert_eq!(
            msg(with(|c| c.algorithm = Algorithm::OcbaD { iteration_budget: 10, initial_samples: 0, delta: 1 })),
            "ocbad initial samples 0 must be at least 1"
        );
        assert_eq!(
            "foo".parse::<AlgorithmKind>().unwrap_err().to_string(),
            "unknown algorithm 'foo' (expected std, rep, pbest, ocbac or ocbad)"
        );
        assert_eq!("OcbaD".parse::<AlgorithmKind>().unwrap(), AlgorithmKind::OcbaD);
    }
}
