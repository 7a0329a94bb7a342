//! `swarm certs`: the credentials of a secured swarm (docs/security.md),
//! written with `crate::secure`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use engine::experiment::Experiment;

use crate::secure::{self, Neighbours, Subject};

/// What `swarm certs` is asked to write.
#[derive(Debug, Clone, Default)]
pub struct CertsOptions {
    /// Robots of the swarm (one agent certificate each) [default: the experiment's].
    pub robots: Option<usize>,
    /// Directory to write into (created; every file mode 0600).
    pub out: PathBuf,
    /// Also write the router's access control for this shipped experiment.
    pub preset: Option<String>,
    /// Also write the router's access control for this experiment file.
    pub config: Option<PathBuf>,
    /// Every agent may subscribe to every robot's reports, not only its ring neighbours'.
    pub any_neighbour: bool,
    /// Further names or addresses the router's certificate is valid for.
    pub hosts: Vec<String>,
}

/// Writes the CA, a certificate per role and (for an experiment) the
/// router's access control, and says where each is.
pub fn run(args: &CertsOptions) -> anyhow::Result<()> {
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
