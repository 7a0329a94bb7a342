//! `swarm run`'s command line: a learning experiment in this process
//! (`--in-process`) or as processes (`orchestra::run`, `orchestra::distributed`).

use std::path::PathBuf;

use engine::faults::FaultOptions;
use orchestra::run::{ExperimentChoice, RunOptions};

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
    #[arg(long, value_enum, default_value_t = orchestra::transport::Transport::Auto)]
    pub transport: orchestra::transport::Transport,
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
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = view::DEFAULT_LISTEN)]
    pub view: Option<String>,
    /// Secure the distributed run: TLS with mutual authentication, a
    /// certificate per role from a CA of its own (in the run directory's
    /// `certs/`), and the router's access control from the experiment
    /// (docs/security.md).
    #[arg(long, conflicts_with = "in_process")]
    pub secure: bool,
}

impl ExperimentArgs {
    pub fn choice(&self) -> ExperimentChoice {
        ExperimentChoice {
            preset: self.preset.clone(),
            config: self.config.clone(),
            robots: self.robots,
            seed: self.seed,
            out: self.out.clone(),
            ground_truth_every: self.ground_truth_every,
            final_evaluations: self.final_evaluations,
            init_from: self.init_from.clone(),
            lease_ms: self.lease_ms,
        }
    }
}

impl RunArgs {
    pub fn options(&self) -> RunOptions {
        RunOptions {
            experiment: self.experiment.choice(),
            quiet: self.quiet,
            port: self.port,
            transport: self.transport,
            faults: FaultOptions {
                kills: self.kill.clone(),
                hangs: self.hang.clone(),
                kill_random: self.kill_random,
                restart_after: self.restart_after,
                chaos: self.chaos,
            },
            view: self.view.clone(),
            secure: self.secure,
        }
    }
}

/// `swarm presets`.
pub fn list_presets() -> anyhow::Result<()> {
    print!("{}", engine::experiment::preset_table()?);
    Ok(())
}
