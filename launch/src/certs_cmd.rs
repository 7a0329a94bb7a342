//! `swarm certs`: the credentials of a secured swarm (docs/security.md).

use std::path::PathBuf;

use anyhow::{Context, bail};
use launch::experiment::Experiment;
use launch::secure::{self, Neighbours, Subject};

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

pub fn run(args: &CertsArgs) -> anyhow::Result<()> {
    let exp = match (&args.preset, &args.config) {
        (Some(p), _) => Some(Experiment::preset(p)?),
        (None, Some(path)) => Some(Experiment::from_file(path)?),
        (None, None) => None,
    };
    let robots = match (args.robots, &exp) {
        (Some(r), Some(e)) if r != e.robots => {
            bail!("--robots {r} disagrees with the experiment's {} robots", e.robots)
        }
        (Some(r), _) => r,
        (None, Some(e)) => e.robots,
        (None, None) => bail!("give --robots N (or an experiment with --preset or --config)"),
    };
    let files = secure::make_credentials(&args.out, robots, &args.hosts)
        .with_context(|| format!("cannot make the credentials in {}", args.out.display()))?;
    println!("CA:           {}", files.ca().display());
    for who in Subject::all(robots) {
        println!("{:<13} {} {}", format!("{}:", who.name()), files.cert(who).display(), files.key(who).display());
    }
    if let Some(exp) = &exp {
        let neighbours = if args.any_neighbour { Neighbours::Any } else { Neighbours::Ring };
        secure::write_access_control(&files, exp, neighbours)?;
        println!("access:       {} (for the router: --access-control)", files.access_control().display());
    }
    Ok(())
}
