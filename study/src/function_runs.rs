//! Optimiser runs on the noisy benchmark functions of `agent::noisy_functions`
//! (sections 3.4 and 10.2): the objective, [`FunctionRun`], a study cell on
//! a function (chapter 10's figures 10.4 to 10.9 through `swarm study`),
//! [`OneRun`], what `swarm bench-fn` runs and prints, and [`Table`], the
//! comparison table of the five algorithms (`swarm bench-fn-table`).
//!
//! Values are always reported in the minimisation sense of the functions
//! (lower is better, 0 is the optimum) and, unless raw, normalised by the
//! function's maximum on [-X_init, X_init]^D. The optimisers themselves
//! maximise the negated noisy value.

use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use agent::noisy_functions::{Function, Noise, NoisyFunction, NoisyFunctionError};
use agent::optim::{
    AlgorithmKind, ConfigError, Executor, IterationRecord, OptimizerConfig, Outcome, PsoConfig, RunError, Stop,
};

/// Why a function run cannot be made or failed.
#[derive(Debug, thiserror::Error)]
pub enum FunctionRunError {
    #[error("noise: {0}")]
    Noise(NoisyFunctionError),
    #[error(transparent)]
    Function(#[from] NoisyFunctionError),
    #[error("optimizer: {0}")]
    Optimizer(#[from] ConfigError),
    #[error(transparent)]
    Run(#[from] RunError),
    /// The optimiser of a command line's run (named by its flags).
    #[error(transparent)]
    Config(ConfigError),
    #[error("seeds {0} must be at least 1")]
    NoSeeds(u64),
    #[error("nothing to run")]
    NothingToRun,
    #[error("writing the CSV output: {0}")]
    Csv(#[from] csv::Error),
    #[error("writing the output: {0}")]
    Write(#[from] std::io::Error),
}

/// The objective of a run.
pub fn objective(
    function: Function,
    dim: usize,
    noise: Noise,
    raw: bool,
    initial_range: f64,
) -> Result<NoisyFunction, NoisyFunctionError> {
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
    /// Which of the swarm's bests the run reports [default: believed].
    #[serde(default, skip_serializing_if = "BestReading::is_believed")]
    pub reading: BestReading,
}

/// Which of the swarm's bests a function run reports as an iteration's
/// "best solution": figures 10.4 and 10.5 plot the "fitness of best solution
/// at each step", noise-free, and do not say which best that is.
#[derive(serde::Serialize, serde::Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum BestReading {
    /// The noise-free value of the best the swarm believes in: the personal
    /// best with the best estimate (for PSO pbest, the mean of its
    /// re-evaluations), what the algorithm would hand out.
    #[default]
    Believed,
    /// The lowest noise-free value among all particles' personal bests,
    /// whatever their estimates: the best the swarm holds, seen by someone
    /// who can evaluate without noise.
    PersonalBests,
    /// The noise-free value of the iteration's new position with the best
    /// estimate (its noisy evaluation, the mean of them for PSO rep): the
    /// best of the current positions as the swarm sees them.
    Current,
}

impl BestReading {
    fn is_believed(&self) -> bool {
        *self == BestReading::Believed
    }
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
    /// section 10.2: "there is no need of 1000 a posteriori evaluations"),
    /// the best being the one the run's [`BestReading`] names; `estimate`
    /// and `samples` are always the believed best's.
    pub noise_free: f64,
}

/// The latest new position of a particle seen in a run's evaluations: its
/// serial, parameters and the sum and count of its fitness samples.
struct Current {
    serial: u32,
    params: Vec<f64>,
    sum: f64,
    count: u64,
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
        // By particle: its newest position (the highest serial; a PSO pbest
        // re-evaluation names an older one) and its samples.
        let current: std::cell::RefCell<std::collections::BTreeMap<u32, Current>> = Default::default();
        let reading = self.reading;
        let outcome = executor.run_watched(
            &mut f.clone(),
            |r, groups| {
                stopped |= stop();
                let noise_free = match reading {
                    BestReading::Believed => f.noise_free(&r.best.params),
                    BestReading::PersonalBests => groups
                        .iter()
                        .flat_map(|g| g.particles().into_iter().filter_map(|p| g.personal_best(p)))
                        .map(|b| f.noise_free(&b.params))
                        .fold(f64::INFINITY, f64::min),
                    BestReading::Current => current
                        .borrow()
                        .values()
                        .map(|c| (c.sum / c.count as f64, &c.params))
                        .reduce(|a, b| if b.0 > a.0 { b } else { a })
                        .map_or(f64::NAN, |(_, params)| f.noise_free(params)),
                };
                points.push(FunctionPoint {
                    iteration: r.iteration,
                    evaluations: r.evaluations,
                    estimate: -r.best.stats.mean,
                    samples: r.best.stats.count,
                    noise_free,
                });
            },
            |request, fitness| {
                if reading != BestReading::Current {
                    return;
                }
                let id = request.candidate;
                let mut current = current.borrow_mut();
                let fresh = || Current { serial: id.serial, params: request.params.clone(), sum: 0.0, count: 0 };
                let c = current.entry(id.particle).or_insert_with(fresh);
                if id.serial > c.serial {
                    *c = fresh();
                }
                if id.serial == c.serial {
                    c.sum += fitness;
                    c.count += 1;
                }
            },
        )?;
        Ok((!stopped).then_some((points, outcome.evaluations)))
    }
}

/// PSO parameters of `swarm bench-fn` and `swarm bench-fn-table`; the
/// command line's defaults are table 10.2's. The command line is these
/// fields (clap's derive), so each is documented once.
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct Pso {
    /// Population size N_p.
    #[arg(long, default_value_t = 24)]
    pub population: usize,
    /// Ring neighbourhood size N_n, the particle included (3, 7, 15, 24 in chapter 12).
    #[arg(long, default_value_t = 3)]
    pub neighbourhood: usize,
    /// Inertia w_I.
    #[arg(long, default_value_t = 0.8)]
    pub inertia: f64,
    /// Initial range X_init (also the normalisation box).
    #[arg(long, default_value_t = 5.12)]
    pub initial_range: f64,
    /// Split the particles over this many groups, as over robots (results are identical).
    #[arg(long, default_value_t = 1)]
    pub robots: usize,
}

impl Pso {
    fn config(&self, dim: usize, algorithm: AlgorithmKind) -> OptimizerConfig {
        let pso = PsoConfig {
            dimension: dim,
            population: self.population,
            neighbourhood_size: self.neighbourhood,
            inertia: self.inertia,
            initial_range: self.initial_range,
            ..PsoConfig::table_10_2()
        };
        OptimizerConfig::new(pso, algorithm.thesis_default())
    }
}

/// One optimiser run on a function (`swarm bench-fn`): prints, per
/// iteration, a CSV line with the evaluations used, the best candidate as
/// the algorithm believes it, its estimated value and sample count, and its
/// noise-free value; then a final `# final noise-free value: V` line.
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct OneRun {
    /// Benchmark function: sphere, rosenbrock, rastrigin or griewank.
    #[arg(long)]
    pub function: Function,
    /// Dimension D.
    #[arg(long, default_value_t = 24)]
    pub dim: usize,
    /// Noise: none, gauss:SIGMA (eq 10.1) or bernoulli:P:A (eq 10.2).
    #[arg(long, default_value = "none")]
    pub noise: Noise,
    /// Algorithm: std, rep, pbest, ocbac or ocbad (thesis parameters, tables 11.2 and 11.3).
    #[arg(long, default_value = "std")]
    pub algorithm: AlgorithmKind,
    /// Evaluation budget; the algorithm runs as many whole iterations as fit.
    #[arg(long, default_value_t = 96_000)]
    pub evaluations: u64,
    /// Run seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Use the raw function, not normalised to [0, 1] (table 5.1's noise-free runs).
    #[arg(long)]
    pub raw: bool,
    #[command(flatten)]
    pub pso: Pso,
}

/// One run; the observer sees every iteration.
fn run_once(
    f: &NoisyFunction,
    config: OptimizerConfig,
    seed: u64,
    evaluations: u64,
    robots: usize,
    observer: impl FnMut(&IterationRecord),
) -> Result<Outcome, FunctionRunError> {
    config.validate().map_err(FunctionRunError::Config)?;
    let outcome = Executor::new(config, seed)
        .groups(robots)
        .stop(Stop::Evaluations(evaluations))
        .run(&mut f.clone(), observer)?;
    Ok(outcome)
}

impl OneRun {
    /// Runs it, writing to `out` per iteration a CSV line with the
    /// evaluations used, the best candidate as the algorithm believes it,
    /// its estimated value and sample count, and its noise-free value; then
    /// a final `# final noise-free value: V` line, whose value it returns.
    pub fn run_to(&self, out: &mut impl Write) -> Result<f64, FunctionRunError> {
        let f = objective(self.function, self.dim, self.noise, self.raw, self.pso.initial_range)?;
        let config = self.pso.config(self.dim, self.algorithm);
        let mut csv = csv::Writer::from_writer(&mut *out);
        csv.write_record([
            "iteration",
            "evaluations",
            "best_particle",
            "best_serial",
            "estimate",
            "samples",
            "noise_free",
        ])?;
        let mut failure = None;
        let outcome = run_once(&f, config, self.seed, self.evaluations, self.pso.robots, |r| {
            if failure.is_some() {
                return;
            }
            let row = [
                r.iteration.to_string(),
                r.evaluations.to_string(),
                r.best.id.particle.to_string(),
                r.best.id.serial.to_string(),
                // The belief is a mean fitness, minus the (noisy) value.
                (-r.best.stats.mean).to_string(),
                r.best.stats.count.to_string(),
                f.noise_free(&r.best.params).to_string(),
            ];
            if let Err(e) = csv.write_record(&row) {
                failure = Some(e);
            }
        })?;
        if let Some(e) = failure {
            return Err(e.into());
        }
        csv.flush()?;
        drop(csv);
        let value = f.noise_free(&outcome.last().best.params);
        writeln!(out, "# final noise-free value: {value}")?;
        Ok(value)
    }
}

/// The noisy benchmark table (`swarm bench-fn-table`): the median
/// noise-free final value of every algorithm for every function and noise
/// model, over seeds (chapter 10's setting: table 10.2 parameters, equal
/// evaluation budgets). Progress goes to stderr.
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct Table {
    /// Functions (rows), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "sphere,rosenbrock")]
    pub functions: Vec<Function>,
    /// Noise models (rows), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "gauss:0,gauss:0.01,gauss:0.05,gauss:0.1,bernoulli:0.01:-1,bernoulli:0.01:-0.5,bernoulli:0.01:0.5,bernoulli:0.01:1"
    )]
    pub noises: Vec<Noise>,
    /// Algorithms (columns), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "std,rep,pbest,ocbac,ocbad")]
    pub algorithms: Vec<AlgorithmKind>,
    /// Dimension D.
    #[arg(long, default_value_t = 24)]
    pub dim: usize,
    /// Evaluation budget of every run.
    #[arg(long, default_value_t = 96_000)]
    pub evaluations: u64,
    /// Seeds per cell (first-seed, first-seed + 1, ...); every algorithm gets the same seeds.
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// The first seed of every cell.
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// Runs in parallel.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    #[command(flatten)]
    pub pso: Pso,
}

/// One cell run of the table.
#[derive(Clone, Copy, Debug)]
struct Job {
    function: Function,
    noise: Noise,
    algorithm: AlgorithmKind,
    seed: u64,
}

impl Table {
    /// Runs every cell, writing the table to `out` as Markdown (and
    /// progress to stderr when `progress`).
    pub fn run_to(&self, out: &mut impl Write, progress: bool) -> Result<(), FunctionRunError> {
        if self.seeds == 0 {
            return Err(FunctionRunError::NoSeeds(self.seeds));
        }
        if self.functions.is_empty() || self.noises.is_empty() || self.algorithms.is_empty() {
            return Err(FunctionRunError::NothingToRun);
        }
        // Check every configuration before the long part.
        for &a in &self.algorithms {
            let c = self.pso.config(self.dim, a);
            c.validate().map_err(FunctionRunError::Config)?;
            Executor::new(c, 0).stop(Stop::Evaluations(self.evaluations)).resolved_config()?;
        }
        for &function in &self.functions {
            objective(function, self.dim, Noise::None, false, self.pso.initial_range)?;
        }
        let mut jobs = Vec::new();
        for &function in &self.functions {
            for &noise in &self.noises {
                for &algorithm in &self.algorithms {
                    for s in 0..self.seeds {
                        jobs.push(Job { function, noise, algorithm, seed: self.first_seed + s });
                    }
                }
            }
        }
        let results: Mutex<Vec<Option<(f64, u64)>>> = Mutex::new(vec![None; jobs.len()]);
        let finished = AtomicUsize::new(0);
        let start = std::time::Instant::now();
        crate::parallel::for_each_index(self.jobs, jobs.len(), &|| true, &|i| {
            let job = jobs[i];
            let f = objective(job.function, self.dim, job.noise, false, self.pso.initial_range)?;
            let config = self.pso.config(self.dim, job.algorithm);
            let outcome = run_once(&f, config, job.seed, self.evaluations, self.pso.robots, |_| {})?;
            results.lock().expect("results")[i] =
                Some((f.noise_free(&outcome.last().best.params), outcome.evaluations));
            let done = finished.fetch_add(1, Ordering::Relaxed) + 1;
            if progress {
                eprint!(
                    "\r[{done}/{}] {} {} {} seed {}          ",
                    jobs.len(),
                    job.function,
                    job.noise,
                    job.algorithm,
                    job.seed
                );
            }
            Ok::<bool, FunctionRunError>(true)
        })?;
        let results = results.into_inner().expect("results");
        let elapsed = start.elapsed().as_secs_f64();
        let evaluations: u64 = results.iter().flatten().map(|r| r.1).sum();
        if progress {
            eprintln!(
                "\n{} runs, {evaluations} evaluations in {elapsed:.1} s: {:.0} evaluations per second ({} jobs)",
                jobs.len(),
                evaluations as f64 / elapsed,
                self.jobs.max(1)
            );
        }
        let header: Vec<String> = self.algorithms.iter().map(|a| a.to_string()).collect();
        writeln!(
            out,
            "Median noise-free final value over {} seeds, {} evaluations, D = {}, N_p = {}, N_n = {} (normalised, lower is better)\n",
            self.seeds, self.evaluations, self.dim, self.pso.population, self.pso.neighbourhood
        )?;
        writeln!(out, "| function | noise | {} |", header.join(" | "))?;
        writeln!(out, "|---|---|{}", "---:|".repeat(header.len()))?;
        let mut k = 0;
        for &function in &self.functions {
            for &noise in &self.noises {
                let mut cells = Vec::new();
                for _ in &self.algorithms {
                    let values: Vec<f64> =
                        results[k..k + self.seeds as usize].iter().map(|r| r.expect("every job ran").0).collect();
                    k += self.seeds as usize;
                    let median = crate::statistics::median(&values).expect("at least one seed");
                    cells.push(format!("{median:.3e}"));
                }
                writeln!(out, "| {function} | {noise} | {} |", cells.join(" | "))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pso() -> Pso {
        Pso { population: 24, neighbourhood: 3, inertia: 0.8, initial_range: 5.12, robots: 1 }
    }

    fn one(function: Function) -> OneRun {
        OneRun {
            function,
            dim: 24,
            noise: Noise::None,
            algorithm: AlgorithmKind::Std,
            evaluations: 96_000,
            seed: 0,
            raw: false,
            pso: pso(),
        }
    }

    #[test]
    fn bad_values_get_clear_errors() {
        let run = |r: OneRun| r.run_to(&mut Vec::new()).unwrap_err().to_string();
        assert_eq!(
            run(OneRun { algorithm: AlgorithmKind::OcbaC, evaluations: 100, ..one(Function::Sphere) }),
            "an evaluation budget of 100 does not cover one iteration (240 evaluations)"
        );
        assert_eq!(
            run(OneRun { pso: Pso { neighbourhood: 4, ..pso() }, ..one(Function::Sphere) }),
            "neighbourhood size 4 must be odd, or cover the whole population of 24"
        );
        assert_eq!(
            run(OneRun { dim: 1, ..one(Function::Rosenbrock) }),
            "dimension 1 is too small for rosenbrock (at least 2)"
        );
    }

    #[test]
    fn prints_one_line_per_iteration_and_the_final_value() {
        let args = OneRun {
            dim: 4,
            noise: "gauss:0.05".parse().unwrap(),
            algorithm: AlgorithmKind::Pbest,
            evaluations: 480,
            seed: 1,
            pso: Pso { population: 8, robots: 3, ..pso() },
            ..one(Function::Sphere)
        };
        let mut out = Vec::new();
        let value = args.run_to(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "iteration,evaluations,best_particle,best_serial,estimate,samples,noise_free");
        // pbest: 8 x (2 N_i - 1) <= 480 -> 30 iterations.
        assert_eq!(lines.len(), 1 + 30 + 1);
        let last: Vec<&str> = lines[30].split(',').collect();
        assert_eq!(last[0], "29");
        assert_eq!(last[1], "472");
        assert_eq!(last[6].parse::<f64>().unwrap(), value);
        assert_eq!(lines[31], format!("# final noise-free value: {value}"));
        // The group split changes nothing.
        let mut again = Vec::new();
        OneRun { pso: Pso { robots: 1, ..args.pso.clone() }, ..args }.run_to(&mut again).unwrap();
        assert_eq!(String::from_utf8(again).unwrap(), text);
    }

    fn reading_run(noise: &str, reading: BestReading) -> Vec<FunctionPoint> {
        let text = format!(
            "function = \"sphere\"\ndim = 4\nnoise = \"{noise}\"\nevaluations = 960\n\
             optimizer = {{ algorithm = {{ kind = \"pbest\" }}, pso = {{ population = 8 }} }}\n"
        );
        let run: FunctionRun = toml::from_str(&text).unwrap();
        assert_eq!(run.reading, BestReading::Believed);
        FunctionRun { reading, ..run }.run(3, &|| false).unwrap().unwrap().0
    }

    #[test]
    fn the_readings_of_the_best_order_as_they_must() {
        for noise in ["none", "gauss:0.05"] {
            let believed = reading_run(noise, BestReading::Believed);
            let personal = reading_run(noise, BestReading::PersonalBests);
            let current = reading_run(noise, BestReading::Current);
            assert_eq!(believed.len(), 60);
            let mut below = 0;
            for ((b, p), c) in believed.iter().zip(&personal).zip(&current) {
                // The same run: only the reported value differs.
                assert_eq!((b.iteration, b.estimate, b.samples), (p.iteration, p.estimate, p.samples));
                assert_eq!((b.iteration, b.estimate, b.samples), (c.iteration, c.estimate, c.samples));
                // The believed best is one of the personal bests. Without
                // noise it is the best of them, and no current position is
                // better than its own personal best; with noise a position
                // better than every personal best can be misjudged.
                assert!(p.noise_free <= b.noise_free, "{noise} {b:?} {p:?}");
                if noise == "none" {
                    assert_eq!(p.noise_free, b.noise_free);
                    assert!(p.noise_free <= c.noise_free, "{p:?} {c:?}");
                } else if p.noise_free < b.noise_free {
                    below += 1;
                }
            }
            // With noise the swarm misjudges its bests at some iterations.
            assert!(noise == "none" || below > 0, "{noise}");
            assert!(current.iter().any(|c| c.noise_free > personal[c.iteration as usize].noise_free));
        }
        let run: FunctionRun = toml::from_str("function = \"sphere\"\nreading = \"personal-bests\"").unwrap();
        assert_eq!(run.reading, BestReading::PersonalBests);
        assert!(!toml::to_string(&FunctionRun { reading: BestReading::Believed, ..run }).unwrap().contains("reading"));
        assert!(toml::from_str::<FunctionRun>("function = \"sphere\"\nreading = \"best\"").is_err());
    }

    #[test]
    fn table_has_a_row_per_function_and_noise() {
        let t = Table {
            functions: vec![Function::Sphere],
            noises: vec![Noise::None, "gauss:0.1".parse().unwrap()],
            algorithms: vec![AlgorithmKind::Std, AlgorithmKind::OcbaD],
            dim: 3,
            evaluations: 240,
            seeds: 3,
            first_seed: 0,
            jobs: 2,
            pso: pso(),
        };
        let mut out = Vec::new();
        t.run_to(&mut out, false).unwrap();
        let text = String::from_utf8(out).unwrap();
        let rows: Vec<&str> = text.lines().filter(|l| l.starts_with('|')).collect();
        assert_eq!(rows.len(), 4, "{text}");
        assert_eq!(rows[0], "| function | noise | std | ocbad |");
        assert!(rows[2].starts_with("| sphere | none | "), "{text}");
        assert!(rows[3].starts_with("| sphere | gauss:0.1 | "), "{text}");
        let empty = Table { seeds: 0, ..t.clone() }.run_to(&mut Vec::new(), false).unwrap_err();
        assert_eq!(empty.to_string(), "seeds 0 must be at least 1");
    }

    #[test]
    fn configuration_reads_from_kebab_case() {
        let c: OptimizerConfig = serde_json::from_str(
            r#"{"pso": {"population": 12, "neighbourhood-size": 5, "initial-range": 5.12},
                "algorithm": {"kind": "ocbad", "iteration-budget": 8}}"#,
        )
        .unwrap();
        assert_eq!(c.pso.population, 12);
        assert_eq!(c.pso.neighbourhood_size, 5);
        assert_eq!(c.pso.inertia, 0.8);
        assert_eq!(c.algorithm, agent::optim::Algorithm::OcbaD { iteration_budget: 8, initial_samples: 2, delta: 1 });
        assert_eq!(c.iterations(), 50);
        let d: OptimizerConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(d, OptimizerConfig::default());
        assert!(serde_json::from_str::<OptimizerConfig>(r#"{"pso": {"populaton": 3}}"#).is_err());
        let round = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<OptimizerConfig>(&round).unwrap(), c);
        let rep: agent::optim::Algorithm = serde_json::from_str(r#"{"kind": "rep"}"#).unwrap();
        assert_eq!(rep, agent::optim::Algorithm::Rep { evaluations: 10 });
    }
}
