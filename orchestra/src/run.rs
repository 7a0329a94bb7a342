//! `swarm run`: a learning experiment from start to a posteriori evaluation,
//! as the terminal sees it (the progress bar and the report at the end).
//!
//! With `--in-process` every core runs in this process (no network); without
//! it, the arena and one agent per robot run as separate OS processes that
//! talk over Zenoh (`crate::distributed`). Either way the run directory gets
//! the same files (see `engine::finish` and `engine::rundir`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use engine::evaluate;
use engine::experiment::Experiment;
use engine::faults::{FaultKind, FaultOptions, FaultPlan};
use engine::finish::{self, Timing};
use engine::inprocess::{self, Observer, RoundSummary, RunOutcome};
use engine::rundir::RunDir;
use engine::shutdown::Shutdown;
use indicatif::{ProgressBar, ProgressStyle};

/// Which experiment a command runs, with the command line's overrides,
/// where its results go and the network's lease: what `swarm run` and
/// `swarm compose` share (clap's derive, flattened into both, so each
/// option is documented once).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ExperimentChoice {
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

/// What `swarm run` is asked to do, in either mode.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub experiment: ExperimentChoice,
    /// No progress bar.
    pub quiet: bool,
    /// Loopback port of the arena's router (distributed runs; a free one when `None`).
    pub port: Option<u16>,
    /// The Zenoh link between the processes of a distributed run.
    pub transport: crate::transport::Transport,
    /// The faults to carry out.
    pub faults: FaultOptions,
    /// Start `swarm view` beside a distributed run, serving on this address.
    pub view: Option<String>,
    /// TLS with mutual authentication and the router's access control.
    pub secure: bool,
}

impl RunOptions {
    /// The fault schedule the options ask for, for `exp`.
    pub fn fault_plan(&self, exp: &Experiment) -> anyhow::Result<FaultPlan> {
        let iterations = exp.learning.optimizer().iterations();
        Ok(FaultPlan::build(&self.faults, exp.seed, exp.robots, iterations)?)
    }
}

/// Loads the experiment the arguments name, with their overrides applied.
pub fn load(args: &ExperimentChoice) -> anyhow::Result<Experiment> {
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
pub fn out_dir(args: &ExperimentChoice, exp: &Experiment) -> PathBuf {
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

/// Runs the a posteriori evaluation under the progress bar, writes every
/// result file (`engine::finish::finish_run`) and says what they hold.
pub fn finish_run(
    exp: &Experiment,
    run: &RunDir,
    outcome: &RunOutcome,
    progress: &RunProgress,
    mode: &'static str,
    extra: serde_json::Value,
) -> anyhow::Result<()> {
    let bar = progress.bar().clone();
    let timing = Timing { started: progress.started, iteration_times: &progress.iteration_times };
    let done = finish::finish_run(exp, run, outcome, &timing, mode, extra, |stage| match stage {
        evaluate::Stage::FinalBest { evaluations } => {
            bar.set_message(format!("evaluating the final best {evaluations} times"))
        }
        evaluate::Stage::GroundTruth { done, of } => {
            bar.set_message(format!("ground truth of iteration best {done}/{of}"))
        }
    })
    .with_context(|| format!("cannot finish the run in {}", run.path().display()))?;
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
        done.simulated_hours,
        done.wall_clock_seconds,
        done.real_time_factor
    );
    if let Some(b) = &done.final_best {
        println!(
            "final best:   estimated {:.4} ({} samples), measured {:.4} +- {:.4} over {} evaluations",
            b.estimated_fitness, b.samples, b.evaluated_mean, b.evaluated_std, b.evaluations
        );
    }
    if let Some(r) = done.iteration_rmse {
        println!(
            "ground truth: RMSE between estimates and truth {r:.4} over {} iterations of this run",
            done.ground_truths
        );
    }
    println!("results:      {}", run.path().display());
    Ok(())
}

/// What every `swarm run` starts with: the experiment and its fault
/// schedule (checked before anything is written), the run directory with
/// the exact experiment in it, and the progress bar.
pub fn start_run(args: &RunOptions) -> anyhow::Result<(Experiment, FaultPlan, RunDir, RunProgress)> {
    let exp = load(&args.experiment)?;
    let plan = args.fault_plan(&exp)?;
    let dir = out_dir(&args.experiment, &exp);
    let run = RunDir::create(&dir).with_context(|| format!("cannot use run directory {}", dir.display()))?;
    run.write("experiment.toml", exp.to_toml().as_bytes())?;
    let progress = RunProgress::new(&exp, args.quiet);
    Ok((exp, plan, run, progress))
}

/// `swarm run --in-process`.
pub fn in_process(args: &RunOptions) -> anyhow::Result<()> {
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
