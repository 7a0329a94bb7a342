//! `swarm collect`'s command line (`orchestra::collect`).

use std::path::PathBuf;

use net::ZenohArgs;
use orchestra::collect::CollectOptions;

/// Command line of `swarm collect`.
#[derive(clap::Args, Debug, Clone)]
pub struct CollectArgs {
    /// The experiment file the roles run (the run's `experiment.toml`).
    #[arg(long)]
    pub config: PathBuf,
    /// The run directory: the results go here, and the agents' checkpoints
    /// are read from its `checkpoints/` (the agents' `--checkpoint-dir`).
    #[arg(long)]
    pub out: PathBuf,
    /// How long the collector waits while it hears nothing of the run
    /// (no round, progress or liveliness change) before it gives up, ms.
    #[arg(long, default_value_t = 120_000)]
    pub give_up_ms: u64,
    /// How long after the run's end the live learners get to hand over
    /// their histories, ms.
    #[arg(long, default_value_t = 20_000)]
    pub histories_ms: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

impl CollectArgs {
    pub fn options(&self) -> CollectOptions {
        CollectOptions {
            config: self.config.clone(),
            out: self.out.clone(),
            give_up_ms: self.give_up_ms,
            histories_ms: self.histories_ms,
            quiet: self.quiet,
            zenoh: self.zenoh.clone(),
        }
    }
}
