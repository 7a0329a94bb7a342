//! Noisy benchmark functions as runs (sections 3.4 and 10.2): the objective
//! `swarm bench-fn` optimises, and [`FunctionRun`], a study cell on a
//! function (chapter 10's figures 10.4 to 10.9 through `swarm study`).

use agent::benchfn::{BenchFnError, Function, Noise, NoisyFunction};
use agent::optim::{AlgorithmKind, ConfigError, Executor, OptimizerConfig, PsoConfig, RunError, Stop};

/// Why a function run cannot be made or failed.
#[derive(Debug, thiserror::Error)]
pub enum FunctionRunError {
    #[error("noise: {0}")]
    Noise(BenchFnError),
    #[error(transparent)]
    Function(#[from] BenchFnError),
    #[error("optimizer: {0}")]
    Optimizer(#[from] ConfigError),
    #[error(transparent)]
    Run(#[from] RunError),
}

/// The objective of a run.
pub fn objective(
    function: Function,
    dim: usize,
    noise: Noise,
    raw: bool,
    initial_range: f64,
) -> Result<NoisyFunction, BenchFnError> {
    let f = if raw {
        NoisyFunction::raw(function, dim, noise)?
    } else {
        NoisyFunction::new(function, dim, initial_range, noise)?
    };
    Ok(f)
}

/// A run on a noisy benchmark function as a study cell (chapter 10: figures
/// 10.4 to 10.9): what `swarm bench-fn` runs, described in TOML so that a
/// study's grid can sweep any field by its path (`noise`,
/// `optimizer.algorithm.kind`, `optimizer.pso.population`).
#[derive(serde::Serialize, serde::Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct FunctionRun {
    /// sphere (f1, eq 3.1), rosenbrock (f2, eq 3.2), rastrigin or griewank.
    pub function: Function,
    /// D [default: 24, table 10.2].
    #[serde(default = "default_dim")]
    pub dim: usize,
    /// none, gauss:SIGMA (eq 10.1) or bernoulli:P:A (eq 10.2).
    #[serde(default = "default_noise")]
    pub noise: String,
    /// The optimiser; `pso.dimension` is set from `dim`. Its pso defaults are
    /// table 10.2's (X_init = 5.12).
    #[serde(default = "default_function_optimizer")]
    pub optimizer: OptimizerConfig,
    /// An evaluation budget: the algorithm runs as many whole iterations as
    /// fit (table 10.2's equal budgets: 4000 iterations of std, 2000 of
    /// pbest). Without it, `optimizer.pso.iterations` (figure 10.6 holds
    /// the iterations and grows the population).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluations: Option<u64>,
    /// The raw function, not normalised to [0, 1].
    #[serde(default)]
    pub raw: bool,
}

fn default_dim() -> usize {
    24
}

fn default_noise() -> String {
    "none".into()
}

fn default_function_optimizer() -> OptimizerConfig {
    OptimizerConfig::new(PsoConfig::table_10_2(), AlgorithmKind::Std.thesis_default())
}

/// One iteration of a function run, in the minimisation sense (lower is
/// better): the best as the algorithm believes it and its noise-free value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FunctionPoint {
    pub iteration: u32,
    pub evaluations: u64,
    /// The belief: the mean of its noisy samples.
    pub estimate: f64,
    pub samples: u64,
    /// The best's noise-free value (the "ground truth" of a benchmark,
    /// section 10.2: "there is no need of 1000 a posteriori evaluations").
    pub noise_free: f64,
}

impl FunctionRun {
    /// The objective and the optimiser this run uses; errors name the field.
    pub fn prepare(&self) -> Result<(NoisyFunction, OptimizerConfig), FunctionRunError> {
        let noise: Noise = self.noise.parse().map_err(FunctionRunError::Noise)?;
        let mut config = self.optimizer.clone();
        config.pso.dimension = self.dim;
        let f = objective(self.function, self.dim, noise, self.raw, config.pso.initial_range)?;
        config.validate()?;
        if let Some(b) = self.evaluations {
            Executor::new(config.clone(), 0).stop(Stop::Evaluations(b)).resolved_config()?;
        }
        Ok((f, config))
    }

    /// Runs it with `seed`; `stop` is asked between iterations and ends the
    /// run early (`None` then).
    pub fn run(
        &self,
        seed: u64,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<(Vec<FunctionPoint>, u64)>, FunctionRunError> {
        let (f, config) = self.prepare()?;
        let mut executor = Executor::new(config, seed);
        if let Some(b) = self.evaluations {
            executor = executor.stop(Stop::Evaluations(b));
        }
        let mut points = Vec::new();
        let mut stopped = false;
        let outcome = executor.run(&mut f.clone(), |r| {
            stopped |= stop();
            points.push(FunctionPoint {
                iteration: r.iteration,
                evaluations: r.evaluations,
                estimate: -r.best.stats.mean,
                samples: r.best.stats.count,
                noise_free: f.noise_free(&r.best.params),
            });
        })?;
        Ok((!stopped).then_some((points, outcome.evaluations)))
    }
}
