//! `swarm bench-fn` and `swarm bench-fn-table`'s command lines
//! (`study::function_runs`: one optimiser run on a noisy benchmark
//! function, sections 3.4 and 10.2, and the comparison table of the five
//! algorithms over noise models and seeds).

use agent::noisy_functions::{Function, Noise};
use agent::optim::AlgorithmKind;
use study::function_runs::{OneRun, Pso, Table};

/// PSO parameters shared by both commands; the defaults are table 10.2's.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct PsoArgs {
    /// Population size N_p
    #[arg(long, default_value_t = 24)]
    pub population: usize,
    /// Ring neighbourhood size N_n, the particle included (3, 7, 15, 24 in chapter 12)
    #[arg(long, default_value_t = 3)]
    pub neighbourhood: usize,
    /// Inertia w_I
    #[arg(long, default_value_t = 0.8)]
    pub inertia: f64,
    /// Initial range X_init (also the normalisation box)
    #[arg(long, default_value_t = 5.12)]
    pub initial_range: f64,
    /// Split the particles over this many groups, as over robots (results are identical)
    #[arg(long, default_value_t = 1)]
    pub robots: usize,
}

/// `swarm bench-fn`: prints, per iteration, a CSV line with the evaluations
/// used, the best candidate as the algorithm believes it, its estimated
/// value and sample count, and its noise-free value; then a final
/// `# final noise-free value: V` line.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct BenchFnArgs {
    /// Benchmark function: sphere, rosenbrock, rastrigin or griewank
    #[arg(long)]
    pub function: Function,
    /// Dimension D
    #[arg(long, default_value_t = 24)]
    pub dim: usize,
    /// Noise: none, gauss:SIGMA (eq 10.1) or bernoulli:P:A (eq 10.2)
    #[arg(long, default_value = "none")]
    pub noise: Noise,
    /// Algorithm: std, rep, pbest, ocbac or ocbad (thesis parameters, tables 11.2 and 11.3)
    #[arg(long, default_value = "std")]
    pub algorithm: AlgorithmKind,
    /// Evaluation budget; the algorithm runs as many whole iterations as fit
    #[arg(long, default_value_t = 96_000)]
    pub evaluations: u64,
    /// Run seed
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Use the raw function, not normalised to [0, 1] (table 5.1's noise-free runs)
    #[arg(long)]
    pub raw: bool,
    #[command(flatten)]
    pub pso: PsoArgs,
}

/// `swarm bench-fn-table`: the median noise-free final value of every
/// algorithm for every function and noise model, over seeds, as a Markdown
/// table (chapter 10's setting: table 10.2 parameters, equal evaluation
/// budgets). Progress goes to stderr.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct BenchTableArgs {
    /// Functions (rows), comma-separated
    #[arg(long, value_delimiter = ',', default_value = "sphere,rosenbrock")]
    pub functions: Vec<Function>,
    /// Noise models (rows), comma-separated
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "gauss:0,gauss:0.01,gauss:0.05,gauss:0.1,bernoulli:0.01:-1,bernoulli:0.01:-0.5,bernoulli:0.01:0.5,bernoulli:0.01:1"
    )]
    pub noises: Vec<Noise>,
    /// Algorithms (columns), comma-separated
    #[arg(long, value_delimiter = ',', default_value = "std,rep,pbest,ocbac,ocbad")]
    pub algorithms: Vec<AlgorithmKind>,
    /// Dimension D
    #[arg(long, default_value_t = 24)]
    pub dim: usize,
    /// Evaluation budget of every run
    #[arg(long, default_value_t = 96_000)]
    pub evaluations: u64,
    /// Seeds per cell (first-seed, first-seed + 1, ...); every algorithm gets the same seeds
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// Runs in parallel
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    #[command(flatten)]
    pub pso: PsoArgs,
}

impl PsoArgs {
    fn pso(&self) -> Pso {
        Pso {
            population: self.population,
            neighbourhood: self.neighbourhood,
            inertia: self.inertia,
            initial_range: self.initial_range,
            robots: self.robots,
        }
    }
}

impl BenchFnArgs {
    pub fn one_run(&self) -> OneRun {
        OneRun {
            function: self.function,
            dim: self.dim,
            noise: self.noise,
            algorithm: self.algorithm,
            evaluations: self.evaluations,
            seed: self.seed,
            raw: self.raw,
            pso: self.pso.pso(),
        }
    }
}

impl BenchTableArgs {
    pub fn table(&self) -> Table {
        Table {
            functions: self.functions.clone(),
            noises: self.noises.clone(),
            algorithms: self.algorithms.clone(),
            dim: self.dim,
            evaluations: self.evaluations,
            seeds: self.seeds,
            first_seed: self.first_seed,
            jobs: self.jobs,
            pso: self.pso.pso(),
        }
    }
}

/// `swarm bench-fn`, to stdout.
pub fn run(args: &BenchFnArgs) -> anyhow::Result<()> {
    args.one_run().run_to(&mut std::io::stdout().lock())?;
    Ok(())
}

/// `swarm bench-fn-table`, the table to stdout and progress to stderr.
pub fn run_table(args: &BenchTableArgs) -> anyhow::Result<()> {
    args.table().run_to(&mut std::io::stdout().lock(), true)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct One {
        #[command(flatten)]
        args: BenchFnArgs,
    }

    #[derive(Parser, Debug)]
    struct Table {
        #[command(flatten)]
        args: BenchTableArgs,
    }

    fn parse(line: &str) -> Result<BenchFnArgs, String> {
        One::try_parse_from(std::iter::once("bench-fn").chain(line.split_whitespace()))
            .map(|o| o.args)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn arguments_and_their_errors() {
        let a = parse(
            "--function rosenbrock --dim 10 --noise bernoulli:0.01:-0.5 --algorithm ocbad --evaluations 500 --seed 3",
        )
        .unwrap();
        assert_eq!(a.function, Function::Rosenbrock);
        assert_eq!(a.noise, Noise::Bernoulli { p: 0.01, amplitude: -0.5 });
        assert_eq!((a.algorithm, a.evaluations, a.seed, a.dim), (AlgorithmKind::OcbaD, 500, 3, 10));
        let e = parse("--function sphere --noise gauss:x").unwrap_err();
        assert!(e.contains("invalid noise 'gauss:x': sigma must be a number"), "{e}");
        let e = parse("--function circle").unwrap_err();
        assert!(e.contains("unknown function 'circle'"), "{e}");
        let e = parse("--function sphere --algorithm best").unwrap_err();
        assert!(e.contains("unknown algorithm 'best' (expected std, rep, pbest, ocbac or ocbad)"), "{e}");
        let t = Table::try_parse_from(["t"]).unwrap().args;
        assert_eq!(t.functions, vec![Function::Sphere, Function::Rosenbrock]);
        assert_eq!(t.noises.len(), 8);
        assert_eq!(t.algorithms, AlgorithmKind::ALL.to_vec());
    }
}
