//! `swarm run`: a learning experiment from start to a posteriori evaluation.
//!
//! With `--in-process` every core runs in this process (no network); without
//! it, the arena and one agent per robot run as separate OS processes that
//! talk over Zenoh (see `distributed.rs`). Either way the run directory gets
//! the same files (see `launch::rundir`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use launch::evaluate::{self, IterationTruth};
use launch::experiment::Experiment;
use launch::faults::{FaultEvent, FaultKind, FaultOptions, FaultPlan};
use launch::inprocess::{self, Observer, RoundSummary, RunOutcome};
use launch::rundir::{RunDir, TraceWriter, Weights, history_csv};
use launch::shutdown::Shutdown;
use serde::Serialize;

/// Which experiment a command runs, with the command line's overrides,
/// where its results go and the network's lease: what `swarm run` and
/// `swarm compose` share (flattened into both).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ExperimentArgs {
    /// A shipped experiment (see `swarm presets`).
    #[arg(long, conflicts_with = "config", required_unless_present = "config")]
    pub preset: Option<String>,
    /// An experiment TOML file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the number of robots (one agent each). It also sets the
    /// flocking metrics' flock size (`metric-config.flock_size`, N_rob of
    /// section 9.1.1) to the same number, since the flock is the robots in
    /// the arena.
    #[arg(long)]
    pub robots: Option<usize>,
    /// Override the seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run directory, created with the experiment in it [default:
    /// runs/<name>-seed<S>-<unix time>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also evaluate the best of every K-th iteration (100 times by default)
    /// and report the RMSE between estimates and ground truth.
    #[arg(long, value_name = "K")]
    pub ground_truth_every: Option<u32>,
    /// Evaluations of the final best [default: the experiment's, 40].
    #[arg(long)]
    pub final_evaluations: Option<u32>,
    /// Start from the final particles of an earlier run (its run directory
    /// or its pool.json): section 5.7's simulate-and-transfer
    /// (`[learning] init-from`).
    #[arg(long, value_name = "RUN_DIR")]
    pub init_from: Option<PathBuf>,
    /// Zenoh lease of every process, ms: how soon a hung or cut-off
    /// process counts as gone [default: zenoh's, 10 s].
    #[arg(long, value_name = "MS")]
    pub lease_ms: Option<u64>,
}

#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub experiment: ExperimentArgs,
    /// Run every core in this process, without the network.
    #[arg(long)]
    pub in_process: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Loopback port of the arena's router (distributed runs) [default: a free one].
    #[arg(long)]
    pub port: Option<u16>,
    /// The Zenoh link between the processes of a distributed run: `auto`
    /// is the fastest that carries every experiment (a Unix socket; TLS
    /// over TCP for `--secure`). The low-latency ones carry no message
    /// over 64 KB (a Q-table's history is larger).
    #[arg(long, value_enum, default_value_t = launch::transport::Transport::Auto)]
    pub transport: launch::transport::Transport,
    /// SIGKILL robot ROBOT's agent (or `arena`) once the swarm reaches
    /// iteration ITERATION (repeatable).
    #[arg(long = "kill", value_name = "ROBOT@ITERATION")]
    pub kill: Vec<String>,
    /// Hang robot ROBOT's agent (SIGSTOP: alive to the network, silent)
    /// once the swarm reaches iteration ITERATION (repeatable).
    #[arg(long = "hang", value_name = "ROBOT@ITERATION")]
    pub hang: Vec<String>,
    /// Kill K distinct agents at seeded random iterations.
    #[arg(long, value_name = "K")]
    pub kill_random: Option<usize>,
    /// Start killed processes again this many seconds later (an agent
    /// resumes from its checkpoint) [default: they stay dead].
    #[arg(long, value_name = "SECONDS")]
    pub restart_after: Option<f64>,
    /// Kill and restart agents, and once the arena, at seeded random times.
    #[arg(long)]
    pub chaos: bool,
    /// Watch the run in a web page: start `swarm view` beside it, serving
    /// on ADDR (a distributed run only).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = launch::view::DEFAULT_LISTEN)]
    pub view: Option<String>,
    /// Secure the distributed run: TLS with mutual authentication, a
    /// certificate per role from a CA of its own (in the run directory's
    /// `certs/`), and the router's access control from the experiment
    /// (docs/security.md).
    #[arg(long, conflicts_with = "in_process")]
    pub secure: bool,
}

impl RunArgs {
    /// The fault schedule the options ask for, for `exp`.
    pub fn fault_plan(&self, exp: &Experiment) -> anyhow::Result<FaultPlan> {
        let options = FaultOptions {
            kills: self.kill.clone(),
            hangs: self.hang.clone(),
            kill_random: self.kill_random,
            restart_after: self.restart_after,
            chaos: self.chaos,
        };
        let iterations = exp.learning.optimizer().iterations();
        Ok(FaultPlan::build(&options, exp.seed, exp.robots, iterations)?)
    }
}

/// Loads the experiment the arguments name, with their overrides applied.
pub fn load(args: &ExperimentArgs) -> anyhow::Result<Experiment> {
    let mut exp = match (&args.preset, &args.config) {
        (Some(p), _) => Experiment::preset(p)?,
        (None, Some(path)) => Experiment::from_file(path)?,
        (None, None) => bail!("give --preset NAME or --config FILE (see `swarm presets`)"),
    };
    if let Some(r) = args.robots {
        exp.set_robots(r);
    }
    if let Some(s) = args.seed {
        exp.seed = s;
    }
    if let Some(k) = args.ground_truth_every {
        exp.evaluation.ground_truth_every = Some(k);
    }
    if let Some(n) = args.final_evaluations {
        exp.evaluation.final_evaluations = n;
    }
    if let Some(from) = &args.init_from {
        exp.learning.init_from = Some(from.display().to_string());
        exp.learning.initial_pool = None;
        exp.read_files(Path::new(".")).context("cannot start from --init-from")?;
    }
    exp.validate().context("the experiment with the command line's overrides is not valid")?;
    exp.learning.check_learnable().with_context(|| format!("experiment '{}' cannot be learnt", exp.name))?;
    Ok(exp)
}

/// The run directory to use.
pub fn out_dir(args: &ExperimentArgs, exp: &Experiment) -> PathBuf {
    args.out.clone().unwrap_or_else(|| {
        let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        Path::new("runs").join(format!("{}-seed{}-{t}", exp.name, exp.seed))
    })
}

/// A run's progress bar over iterations, and when each iteration ended.
pub struct RunProgress {
    bar: ProgressBar,
    pub started: Instant,
    /// Wall-clock seconds at the end of each iteration.
    pub iteration_times: Vec<f64>,
}

impl RunProgress {
    pub fn new(exp: &Experiment, quiet: bool) -> Self {
        let iterations = exp.learning.optimizer().iterations() as u64;
        let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(iterations) };
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} {prefix} [{bar:30}] iteration {pos}/{len} {msg} ({elapsed_precise}, eta {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(exp.name.clone());
        Self { bar, started: Instant::now(), iteration_times: Vec::new() }
    }

    /// Shows the state after a round.
    pub fn update(&mut self, iterations: usize, evaluations: u64, best: Option<(f64, u64)>, simulated: f64) {
        let wall = self.started.elapsed().as_secs_f64();
        while self.iteration_times.len() < iterations {
            self.iteration_times.push(wall);
        }
        let best = best.map(|(m, n)| format!("best {m:.4} ({n} samples)")).unwrap_or_else(|| "best -".into());
        let ratio = if wall > 0.0 { simulated / wall } else { 0.0 };
        self.bar.set_position(iterations as u64);
        self.bar.set_message(format!("| {evaluations} evaluations | {best} | {ratio:.0}x real time"));
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }

    pub fn bar(&self) -> &ProgressBar {
        &self.bar
    }
}

impl Observer for RunProgress {
    fn round(&mut self, s: &RoundSummary<'_>) -> bool {
        let best = s.history.last().map(|r| (r.best.stats.mean, r.best.stats.count));
        self.update(s.history.len(), s.evaluations, best, s.simulated_seconds);
        true
    }
}

/// What `summary.json` holds.
#[derive(Serialize)]
pub struct Summary<'a> {
    pub experiment: &'a str,
    pub seed: u64,
    pub robots: usize,
    pub algorithm: String,
    pub mode: &'static str,
    pub iterations: usize,
    pub rounds: u64,
    pub evaluations: u64,
    pub simulated_hours: f64,
    pub wall_clock_seconds: f64,
    pub real_time_factor: f64,
    pub final_best: Option<FinalBest>,
    pub ground_truth: &'a [IterationTruth],
    /// RMSE between this run's estimates and the ground truth of the same
    /// iterations (within one run; equation 12.1 is over runs: `swarm study`).
    pub iteration_rmse: Option<f64>,
    pub filler_evaluations: usize,
    /// Kills and restarts, in order (empty without faults).
    pub faults: &'a [FaultEvent],
    /// Per robot that was killed: what it cost.
    pub losses: Vec<Loss>,
    /// Extra facts of the mode (process memory, faults, ...).
    #[serde(skip_serializing_if = "serde_json::Value::is_null")]
    pub extra: serde_json::Value,
}

/// What losing a robot cost: how long it was away, in rounds and seconds.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct Loss {
    pub target: String,
    pub killed_at_iteration: u32,
    /// Rounds it missed (until its restart, or the end of the run).
    pub rounds_away: Option<u64>,
    pub seconds_away: Option<f64>,
    /// Iterations its checkpoint held when it came back.
    pub resumed_with_iterations: Option<u32>,
}

/// Pairs each kill with the restart that followed it.
pub fn losses(faults: &[FaultEvent]) -> Vec<Loss> {
    let mut out = Vec::new();
    for (i, f) in faults.iter().enumerate() {
        if !matches!(f.what, FaultKind::Killed | FaultKind::Hung) {
            continue;
        }
        let back =
            faults[i + 1..].iter().find(|g| g.target == f.target && matches!(g.what, FaultKind::Restarted { .. }));
        out.push(Loss {
            target: f.target.to_string(),
            killed_at_iteration: f.iteration,
            rounds_away: back.map(|b| b.round.saturating_sub(f.round)),
            seconds_away: back.map(|b| b.seconds - f.seconds),
            resumed_with_iterations: back.and_then(|b| match b.what {
                FaultKind::Restarted { checkpoint_iterations } => checkpoint_iterations,
                FaultKind::Killed | FaultKind::Hung => None,
            }),
        });
    }
    out
}

#[derive(Serialize, Clone)]
pub struct FinalBest {
    pub particle: u32,
    pub serial: u32,
    pub estimated_fitness: f64,
    pub samples: u64,
    pub evaluated_mean: f64,
    pub evaluated_std: f64,
    pub evaluations: u32,
    /// The final test (`[evaluation] test`): `copy` or `group`.
    pub test: &'static str,
    /// The metric that scored it, and its t_e.
    pub test_metric: &'static str,
    pub test_seconds: f64,
    /// A group test's particles, robot by robot (section 9.1.3).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub group: Option<Vec<u32>>,
}

/// Runs the a posteriori evaluation and writes every result file.
pub fn finish_run(
    exp: &Experiment,
    run: &RunDir,
    outcome: &RunOutcome,
    progress: &RunProgress,
    mode: &'static str,
    extra: serde_json::Value,
) -> anyhow::Result<()> {
    let wall = progress.started.elapsed().as_secs_f64();
    let file = std::fs::File::create(run.path().join("trajectories.csv")).context("cannot create trajectories.csv")?;
    let mut trace = TraceWriter::new(std::io::BufWriter::new(file))?;
    let bar = progress.bar().clone();
    let evaluated = evaluate::a_posteriori(
        exp,
        &outcome.history,
        &outcome.pool,
        &mut trace,
        &Shutdown::new(),
        |stage| match stage {
            evaluate::Stage::FinalBest { evaluations } => {
                bar.set_message(format!("evaluating the final best {evaluations} times"))
            }
            evaluate::Stage::GroundTruth { done, of } => {
                bar.set_message(format!("ground truth of iteration best {done}/{of}"))
            }
        },
    )?;
    trace.finish().context("cannot write trajectories.csv")?;
    let truths = evaluated.truths;
    let final_best = evaluated.final_best.map(|(best, truth)| FinalBest {
        particle: best.id.particle,
        serial: best.id.serial,
        estimated_fitness: best.stats.mean,
        samples: best.stats.count,
        evaluated_mean: truth.mean(),
        evaluated_std: truth.std_dev(),
        evaluations: exp.evaluation.final_evaluations,
        test: exp.evaluation.test.name(),
        test_metric: exp.final_test().learning.metric.name(),
        test_seconds: exp.test_seconds(),
        group: evaluate::group_of(exp, &best),
    });
    if let Some(last) = outcome.history.last() {
        run.write_json(
            "best.json",
            &Weights {
                controller: exp.learning.controller,
                params: last.best.params.clone(),
                estimated_fitness: Some(last.best.stats.mean),
                samples: Some(last.best.stats.count),
            },
        )?;
    }
    run.write(
        "history.csv",
        history_csv(&outcome.history, &progress.iteration_times, &truths, &outcome.global).as_bytes(),
    )?;
    run.write_json("pool.json", &outcome.pool_file(exp))?;
    let summary = Summary {
        experiment: &exp.name,
        seed: exp.seed,
        robots: exp.robots,
        algorithm: exp.learning.algorithm_name(),
        mode,
        iterations: outcome.history.len(),
        rounds: outcome.rounds,
        evaluations: outcome.evaluations,
        simulated_hours: outcome.simulated_seconds / 3600.0,
        wall_clock_seconds: wall,
        real_time_factor: if wall > 0.0 { outcome.simulated_seconds / wall } else { 0.0 },
        final_best: final_best.clone(),
        ground_truth: &truths,
        iteration_rmse: evaluate::iteration_rmse(&truths),
        filler_evaluations: outcome.fillers.len(),
        faults: &outcome.faults,
        losses: losses(&outcome.faults),
        extra,
    };
    run.write_json("summary.json", &summary)?;
    progress.finish();
    for f in &outcome.faults {
        let what = match &f.what {
            FaultKind::Killed => "killed".to_string(),
            FaultKind::Hung => "hung (SIGSTOP)".to_string(),
            FaultKind::Restarted { checkpoint_iterations: Some(n) } => {
                format!("restarted from its checkpoint ({n} iterations)")
            }
            FaultKind::Restarted { checkpoint_iterations: None } => "restarted".to_string(),
        };
        println!(
            "fault:        {} {what} at iteration {}, round {}, {:.1} s",
            f.target, f.iteration, f.round, f.seconds
        );
    }
    println!("run:          {} ({mode}, seed {}, {} robots)", exp.name, exp.seed, exp.robots);
    println!(
        "learning:     {} iterations, {} evaluations, {:.2} simulated hours in {:.1} s ({:.0}x real time)",
        outcome.history.len(),
        outcome.evaluations,
        summary.simulated_hours,
        wall,
        summary.real_time_factor
    );
    if let Some(b) = &final_best {
        println!(
            "final best:   estimated {:.4} ({} samples), measured {:.4} +- {:.4} over {} evaluations",
            b.estimated_fitness, b.samples, b.evaluated_mean, b.evaluated_std, b.evaluations
        );
    }
    if let Some(r) = summary.iteration_rmse {
        println!("ground truth: RMSE between estimates and truth {r:.4} over {} iterations of this run", truths.len());
    }
    println!("results:      {}", run.path().display());
    Ok(())
}

/// What every `swarm run` starts with: the experiment and its fault
/// schedule (checked before anything is written), the run directory with
/// the exact experiment in it, and the progress bar.
pub fn start_run(args: &RunArgs) -> anyhow::Result<(Experiment, FaultPlan, RunDir, RunProgress)> {
    let exp = load(&args.experiment)?;
    let plan = args.fault_plan(&exp)?;
    let dir = out_dir(&args.experiment, &exp);
    let run = RunDir::create(&dir).with_context(|| format!("cannot use run directory {}", dir.display()))?;
    run.write("experiment.toml", exp.to_toml().as_bytes())?;
    let progress = RunProgress::new(&exp, args.quiet);
    Ok((exp, plan, run, progress))
}

/// `swarm run --in-process`.
pub fn run_in_process(args: &RunArgs) -> anyhow::Result<()> {
    if args.view.is_some() {
        bail!("--view watches a distributed run: leave out --in-process, or replay the run with `swarm view RUN_DIR`");
    }
    let (exp, plan, run, mut progress) = start_run(args)?;
    let shutdown = Shutdown::on_ctrl_c();
    let outcome = match inprocess::run_until(&exp, &plan, &mut progress, &shutdown) {
        Ok(o) => o,
        Err(inprocess::EngineError::Stopped { round }) => {
            progress.finish();
            bail!("stopped at round {round}; the experiment is in {}", run.path().display())
        }
        Err(e) => return Err(e).context("the run failed"),
    };
    finish_run(&exp, &run, &outcome, &progress, "in-process", serde_json::Value::Null)
}

/// `swarm presets`: every shipped experiment with its derived totals:
/// evaluations, total evaluation time (equation 5.1) and wall-clock time
/// (equation 5.2), generalised to every algorithm.
pub fn list_presets() -> anyhow::Result<()> {
    println!(
        "{:<24} {:>6} {:>6} {:>8} {:>9} {:>8}  description",
        "preset", "robots", "algo", "evals", "t_tot (h)", "t_wc (h)"
    );
    for p in launch::PRESETS {
        let e = Experiment::preset(p.name)?;
        let b = e.budget();
        println!(
            "{:<24} {:>6} {:>6} {:>8} {:>9.1} {:>8.1}  {}",
            p.name,
            e.robots,
            e.learning.algorithm_name(),
            b.evaluations,
            b.total_time / 3600.0,
            b.wall_clock_time / 3600.0,
            e.description
        );
    }
    Ok(())
}
