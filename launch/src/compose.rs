//! `swarm compose`'s command line (`orchestra::compose`).

use std::path::PathBuf;

use orchestra::compose::ComposeOptions;

use orchestra::run::ExperimentChoice;

/// Command line of `swarm compose`.
#[derive(clap::Args, Debug, Clone)]
pub struct ComposeArgs {
    /// The experiment, as `swarm run` takes it; `--out` is the run
    /// directory on this host (the results land there), `--lease-ms` goes
    /// to every role.
    #[command(flatten)]
    pub experiment: ExperimentChoice,
    /// The image every service runs (`deploy/build-image.sh` builds it).
    #[arg(long, default_value = "swarm:latest")]
    pub image: String,
    /// How long a role keeps waiting for the others before it exits (its
    /// state kept: an agent's checkpoint), ms: the learners' and the
    /// collector's `--give-up-ms`, the arena's `--join-timeout-ms`
    /// [default: each role's own, 120 s and 60 s].
    #[arg(long, value_name = "MS")]
    pub give_up_ms: Option<u64>,
    /// Also publish the arena's router port on this port of the host, to
    /// watch the run from outside or add a role from another machine (the
    /// network is then not internal).
    #[arg(long, value_name = "PORT")]
    pub publish: Option<u16>,
    /// TLS with mutual authentication between the containers, a
    /// certificate per role from the experiment's own CA (each container
    /// mounts only its own key), and the router's access control
    /// (docs/security.md).
    #[arg(long)]
    pub secure: bool,
    /// Where `--secure` writes the credentials on this host (created; never
    /// inside the run directory, which containers mount whole) [default:
    /// the run directory's path with `-certs` appended].
    #[arg(long, value_name = "DIR", requires = "secure")]
    pub certs: Option<PathBuf>,
    /// With `--secure`: let every agent hear every robot's reports, not only
    /// its ring neighbours' (for runs whose ring may change: containers
    /// killed or cut off; docs/security.md, "Ring changes").
    #[arg(long, requires = "secure")]
    pub any_neighbour: bool,
}

impl ComposeArgs {
    pub fn options(&self) -> ComposeOptions {
        ComposeOptions {
            experiment: self.experiment.clone(),
            image: self.image.clone(),
            give_up_ms: self.give_up_ms,
            publish: self.publish,
            secure: self.secure,
            certs: self.certs.clone(),
            any_neighbour: self.any_neighbour,
        }
    }
}
