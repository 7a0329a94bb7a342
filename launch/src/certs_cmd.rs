//! `swarm certs`'s command line (`orchestra::certs`).

use std::path::PathBuf;

use orchestra::certs::CertsOptions;

#[derive(clap::Args, Debug)]
pub struct CertsArgs {
    /// Robots of the swarm (one agent certificate each) [default: the
    /// experiment's, with --preset or --config].
    #[arg(long)]
    pub robots: Option<usize>,
    /// Directory to write into (created; every file mode 0600).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the router's access control for this shipped experiment.
    #[arg(long, conflicts_with = "config")]
    pub preset: Option<String>,
    /// Also write the router's access control for this experiment file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Let every agent subscribe to every robot's reports (for runs whose
    /// ring changes: faults, retirements), not only its ring neighbours'.
    #[arg(long)]
    pub any_neighbour: bool,
    /// A further name or address the router's certificate is valid for
    /// (the arena host as the agents reach it; repeatable).
    #[arg(long = "host", value_name = "NAME")]
    pub hosts: Vec<String>,
}

impl CertsArgs {
    pub fn options(&self) -> CertsOptions {
        CertsOptions {
            robots: self.robots,
            out: self.out.clone(),
            preset: self.preset.clone(),
            config: self.config.clone(),
            any_neighbour: self.any_neighbour,
            hosts: self.hosts.clone(),
        }
    }
}
