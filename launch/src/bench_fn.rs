//! `swarm bench-fn`: one optimiser run on a noisy benchmark function
//! (sections 3.4 and 10.2), and `swarm bench-fn-table`: the comparison table
//! of the five algorithms over noise models and seeds.
//!
//! Values are always reported in the minimisation sense of the benchmark
//! functions (lower is better, 0 is the optimum) and, unless `--raw`,
//! normalised by the function's maximum on [-X_init, X_init]^D. The
//! optimisers themselves maximise the negated noisy value.

use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use agent::benchfn::{Function, Noise, NoisyFunction};
use agent::optim::{AlgorithmKind, Executor, IterationRecord, OptimizerConfig, Outcome, PsoConfig, Stop};
use anyhow::Context;
use launch::benchmark::objective;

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

impl PsoArgs {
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

/// One run; the observer sees every iteration.
fn run_once(
    f: &NoisyFunction,
    config: OptimizerConfig,
    seed: u64,
    evaluations: u64,
    robots: usize,
    observer: impl FnMut(&IterationRecord),
) -> anyhow::Result<Outcome> {
    config.validate()?;
    let outcome = Executor::new(config, seed)
        .groups(robots)
        .stop(Stop::Evaluations(evaluations))
        .run(&mut f.clone(), observer)?;
    Ok(outcome)
}

/// Runs `swarm bench-fn`, writing to stdout.
pub fn run(args: &BenchFnArgs) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    run_to(args, &mut stdout.lock())?;
    Ok(())
}

/// Runs `swarm bench-fn`, writing to `out`; returns the final noise-free value.
pub fn run_to(args: &BenchFnArgs, out: &mut impl Write) -> anyhow::Result<f64> {
    let f = objective(args.function, args.dim, args.noise, args.raw, args.pso.initial_range)?;
    let config = args.pso.config(args.dim, args.algorithm);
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
    let outcome = run_once(&f, config, args.seed, args.evaluations, args.pso.robots, |r| {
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
        return Err(e).context("writing the CSV output");
    }
    csv.flush()?;
    drop(csv);
    let value = f.noise_free(&outcome.last().best.params);
    writeln!(out, "# final noise-free value: {value}")?;
    Ok(value)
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

/// One cell run of the table.
#[derive(Clone, Copy, Debug)]
struct Job {
    function: Function,
    noise: Noise,
    algorithm: AlgorithmKind,
    seed: u64,
}

/// Runs `swarm bench-fn-table`, writing the table to stdout.
pub fn run_table(args: &BenchTableArgs) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    run_table_to(args, &mut stdout.lock(), true)
}

/// Runs `swarm bench-fn-table`, writing the table to `out` (and progress to
/// stderr when `progress`).
pub fn run_table_to(args: &BenchTableArgs, out: &mut impl Write, progress: bool) -> anyhow::Result<()> {
    anyhow::ensure!(args.seeds > 0, "seeds {} must be at least 1", args.seeds);
    anyhow::ensure!(
        !args.functions.is_empty() && !args.noises.is_empty() && !args.algorithms.is_empty(),
        "nothing to run"
    );
    // Check every configuration before the long part.
    for &a in &args.algorithms {
        let c = args.pso.config(args.dim, a);
        c.validate()?;
        Executor::new(c, 0).stop(Stop::Evaluations(args.evaluations)).resolved_config()?;
    }
    for &function in &args.functions {
        objective(function, args.dim, Noise::None, false, args.pso.initial_range)?;
    }
    let mut jobs = Vec::new();
    for &function in &args.functions {
        for &noise in &args.noises {
            for &algorithm in &args.algorithms {
                for s in 0..args.seeds {
                    jobs.push(Job { function, noise, algorithm, seed: args.first_seed + s });
                }
            }
        }
    }
    let results: Mutex<Vec<Option<(f64, u64)>>> = Mutex::new(vec![None; jobs.len()]);
    let finished = AtomicUsize::new(0);
    let start = Instant::now();
    launch::study::parallel::for_each_index(args.jobs, jobs.len(), &|| true, &|i| {
        let job = jobs[i];
        let f = objective(job.function, args.dim, job.noise, false, args.pso.initial_range)?;
        let config = args.pso.config(args.dim, job.algorithm);
        let outcome = run_once(&f, config, job.seed, args.evaluations, args.pso.robots, |_| {})?;
        results.lock().unwrap()[i] = Some((f.noise_free(&outcome.last().best.params), outcome.evaluations));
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
        Ok::<bool, anyhow::Error>(true)
    })?;
    let results = results.into_inner().unwrap();
    let elapsed = start.elapsed().as_secs_f64();
    let evaluations: u64 = results.iter().flatten().map(|r| r.1).sum();
    if progress {
        eprintln!(
            "\n{} runs, {evaluations} evaluations in {elapsed:.1} s: {:.0} evaluations per second ({} jobs)",
            jobs.len(),
            evaluations as f64 / elapsed,
            args.jobs.max(1)
        );
    }
    let header: Vec<String> = args.algorithms.iter().map(|a| a.to_string()).collect();
    writeln!(
        out,
        "Median noise-free final value over {} seeds, {} evaluations, D = {}, N_p = {}, N_n = {} (normalised, lower is better)\n",
        args.seeds, args.evaluations, args.dim, args.pso.population, args.pso.neighbourhood
    )?;
    writeln!(out, "| function | noise | {} |", header.join(" | "))?;
    writeln!(out, "|---|---|{}", "---:|".repeat(header.len()))?;
    let mut k = 0;
    for &function in &args.functions {
        for &noise in &args.noises {
            let mut cells = Vec::new();
            for _ in &args.algorithms {
                let values: Vec<f64> =
                    results[k..k + args.seeds as usize].iter().map(|r| r.expect("every job ran").0).collect();
                k += args.seeds as usize;
                let median = launch::statistics::median(&values).expect("at least one seed");
                cells.push(format!("{median:.3e}"));
            }
            writeln!(out, "| {function} | {noise} | {} |", cells.join(" | "))?;
        }
    }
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

    #[test]
    fn bad_values_get_clear_errors() {
        let run = |line: &str| run_to(&parse(line).unwrap(), &mut Vec::new()).unwrap_err().to_string();
        assert_eq!(
            run("--function sphere --algorithm ocbac --evaluations 100"),
            "an evaluation budget of 100 does not cover one iteration (240 evaluations)"
        );
        assert_eq!(
            run("--function sphere --neighbourhood 4"),
            "neighbourhood size 4 must be odd, or cover the whole population of 24"
        );
        assert_eq!(run("--function rosenbrock --dim 1"), "dimension 1 is too small for rosenbrock (at least 2)");
    }

    #[test]
    fn prints_one_line_per_iteration_and_the_final_value() {
        let args = parse("--function sphere --dim 4 --noise gauss:0.05 --algorithm pbest --evaluations 480 --seed 1 --population 8 --robots 3").unwrap();
        let mut out = Vec::new();
        let value = run_to(&args, &mut out).unwrap();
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
        run_to(&BenchFnArgs { pso: PsoArgs { robots: 1, ..args.pso.clone() }, ..args }, &mut again).unwrap();
        assert_eq!(String::from_utf8(again).unwrap(), text);
    }

    #[test]
    fn table_has_a_row_per_function_and_noise() {
        let t = Table::try_parse_from(
            "t --functions sphere --noises none,gauss:0.1 --algorithms std,ocbad --dim 3 --evaluations 240 --seeds 3 --jobs 2"
                .split_whitespace(),
        )
        .unwrap()
        .args;
        let mut out = Vec::new();
        run_table_to(&t, &mut out, false).unwrap();
        let text = String::from_utf8(out).unwrap();
        let rows: Vec<&str> = text.lines().filter(|l| l.starts_with('|')).collect();
        assert_eq!(rows.len(), 4, "{text}");
        assert_eq!(rows[0], "| function | noise | std | ocbad |");
        assert!(rows[2].starts_with("| sphere | none | "), "{text}");
        assert!(rows[3].starts_with("| sphere | gauss:0.1 | "), "{text}");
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
