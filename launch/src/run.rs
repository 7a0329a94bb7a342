//! `swarm run`'s command line: a learning experiment in this process
//! (`--in-process`) or as processes (`orchestra::run`, `orchestra::distributed`).

use engine::faults::FaultOptions;
use orchestra::run::{ExperimentChoice, RunOptions};

#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub experiment: ExperimentChoice,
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

impl RunArgs {
    pub fn options(&self) -> RunOptions {
        RunOptions {
            experiment: self.experiment.clone(),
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
