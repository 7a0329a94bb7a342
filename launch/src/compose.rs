//! `swarm compose`: the docker-compose file of an experiment, so that nobody
//! hand-edits one service per robot.
//!
//! One container per role, each its own host on a private network:
//! `arena` (the Zenoh router, listening on every interface of its
//! container), `agent-<id>` per robot and `coordinator` where the
//! algorithm needs one (clients of `tcp/arena:7447`, the arena's service
//! name), and `collector` (`swarm collect`), which does what `swarm run`'s
//! launcher does at the end of a run: it gathers the learners' histories
//! (and a lost agent's checkpoint) and writes the run directory. The roles'
//! command lines come from [`Role::args`], the one place that knows how each
//! role is started.
//!
//! Two volumes: the experiment file, read-only, and the run directory,
//! where the agents keep their checkpoints (`checkpoints/`, as in `swarm
//! run`, so a restarted or reconnected agent resumes from it) and the
//! collector writes the results. `swarm compose` creates the run directory
//! and writes the experiment into it (`experiment.toml`, what `swarm run`
//! keeps there too) before it prints the compose file; the containers run
//! as the user who ran it, so the results are that user's files.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use launch::experiment::Experiment;
use launch::rundir::RunDir;
use launch::system::Role;
use protocol::RobotId;

use crate::run::{RunArgs, load, out_dir};

/// Where the experiment file is inside every container.
pub const EXPERIMENT: &str = "/data/experiment.toml";
/// Where the run directory is inside the containers that write to it.
pub const RUN: &str = "/data/run";
/// The port the arena's router listens on inside its container.
pub const PORT: u16 = 7447;
/// How long the arena's router stays up after the run's end, ms.
pub const LINGER_MS: u64 = 3_000;

/// Command line of `swarm compose`.
#[derive(clap::Args, Debug, Clone)]
pub struct ComposeArgs {
    /// A shipped experiment (see `swarm presets`).
    #[arg(long, conflicts_with = "config", required_unless_present = "config")]
    pub preset: Option<String>,
    /// An experiment TOML file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the number of robots (one agent service each).
    #[arg(long)]
    pub robots: Option<usize>,
    /// Override the seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Also evaluate the best of every K-th iteration (see `swarm run`).
    #[arg(long, value_name = "K")]
    pub ground_truth_every: Option<u32>,
    /// Evaluations of the final best [default: the experiment's].
    #[arg(long)]
    pub final_evaluations: Option<u32>,
    /// The run directory on this host, created now with the experiment in
    /// it [default: runs/<name>-seed<S>-<unix time>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The image every service runs (`deploy/build-image.sh` builds it).
    #[arg(long, default_value = "swarm:latest")]
    pub image: String,
    /// Zenoh lease of every process, ms: how soon a silent or cut-off
    /// container counts as gone [default: zenoh's, 10 s].
    #[arg(long, value_name = "MS")]
    pub lease_ms: Option<u64>,
    /// How long an agent keeps waiting for a silent arena before it exits
    /// (its checkpoint kept), ms [default: the agent's, 120 s].
    #[arg(long, value_name = "MS")]
    pub give_up_ms: Option<u64>,
    /// Also publish the arena's router port on this port of the host, to
    /// watch the run from outside or add a role from another machine (the
    /// network is then not internal).
    #[arg(long, value_name = "PORT")]
    pub publish: Option<u16>,
    /// TLS with certificates and the router's access control (not yet
    /// available across containers).
    #[arg(long)]
    pub secure: bool,
}

/// What the compose file is made of, besides the experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    pub image: String,
    /// The run directory on the host (absolute).
    pub run_dir: PathBuf,
    pub lease_ms: Option<u64>,
    pub give_up_ms: Option<u64>,
    pub publish: Option<u16>,
    /// `uid:gid` the containers run as (`None`: the image's, root).
    pub user: Option<String>,
}

/// `swarm compose`: writes the run directory's experiment, prints the
/// compose file.
pub fn run(args: &ComposeArgs) -> anyhow::Result<()> {
    if args.secure {
        bail!(
            "--secure is not yet available for compose: TLS and the router's access control come with issue 12's \
             security work; run without --secure"
        );
    }
    let run_args = RunArgs {
        preset: args.preset.clone(),
        config: args.config.clone(),
        robots: args.robots,
        seed: args.seed,
        out: args.out.clone(),
        in_process: false,
        ground_truth_every: args.ground_truth_every,
        final_evaluations: args.final_evaluations,
        quiet: true,
        port: None,
        kill: Vec::new(),
        hang: Vec::new(),
        lease_ms: args.lease_ms,
        kill_random: None,
        restart_after: None,
        chaos: false,
        init_from: None,
        view: None,
        secure: false,
    };
    let exp = load(&run_args)?;
    let dir = out_dir(&run_args, &exp);
    let dir = std::path::absolute(&dir).with_context(|| format!("cannot make {} absolute", dir.display()))?;
    let run = RunDir::create(&dir).with_context(|| format!("cannot use run directory {}", dir.display()))?;
    run.write("experiment.toml", exp.to_toml().as_bytes())?;
    // Created now, by this user: docker would create a missing one as root.
    let checkpoints = dir.join("checkpoints");
    std::fs::create_dir_all(&checkpoints).with_context(|| format!("cannot create {}", checkpoints.display()))?;
    // SAFETY: getuid and getgid cannot fail and touch no memory.
    let (uid, gid) = unsafe { (libc::getuid(), libc::getgid()) };
    let spec = Spec {
        image: args.image.clone(),
        run_dir: dir.clone(),
        lease_ms: args.lease_ms,
        give_up_ms: args.give_up_ms,
        publish: args.publish,
        user: (uid != 0).then(|| format!("{uid}:{gid}")),
    };
    print!("{}", document(&exp, &spec));
    eprintln!(
        "{}: {} robots, run directory {} (the results land there); start it with `docker-compose -f FILE up`",
        exp.name,
        exp.robots,
        dir.display()
    );
    Ok(())
}

/// The service name of robot `r`'s agent.
pub fn agent_service(r: RobotId) -> String {
    format!("agent-{r}")
}

/// The compose file of `exp` (YAML; every scalar quoted as JSON, which
/// YAML reads the same, and `$` doubled so compose does not interpolate).
pub fn document(exp: &Experiment, spec: &Spec) -> String {
    let router = format!("tcp/arena:{PORT}");
    let config = Path::new(EXPERIMENT);
    let experiment_volume = format!("{}:{EXPERIMENT}:ro", spec.run_dir.join("experiment.toml").display());
    let run_volume = format!("{}:{RUN}", spec.run_dir.display());
    let lease: Vec<String> = spec.lease_ms.map(|ms| vec!["--lease-ms".into(), ms.to_string()]).unwrap_or_default();
    // Clients wait for the router instead of failing when they start first.
    let client = |extra: &[String]| -> Vec<String> {
        let mut args = vec!["--connect".to_string(), router.clone(), "--connect-timeout-ms".into(), "60000".into()];
        args.extend(lease.iter().cloned());
        args.extend(extra.iter().cloned());
        args
    };
    let role = |r: Role, extra: Vec<String>| -> Vec<String> {
        let mut args: Vec<String> = r.args(config).iter().map(|a| a.to_string_lossy().into_owned()).collect();
        args.extend(extra);
        args
    };
    let mut services = Vec::new();
    let mut arena_args = vec!["--listen".to_string(), format!("tcp/0.0.0.0:{PORT}")];
    if exp.learning.needs_coordinator() {
        arena_args.push("--coordinator".into());
    }
    // The learners hand over their histories after the run's end, through
    // the arena's router: it stays up for them.
    arena_args.extend(["--linger-ms".to_string(), LINGER_MS.to_string()]);
    arena_args.extend(lease.iter().cloned());
    services.push(Service {
        name: "arena".into(),
        command: role(Role::Arena, arena_args),
        volumes: vec![experiment_volume.clone()],
        depends_on: vec![],
        ports: spec.publish.map(|p| format!("{p}:{PORT}")).into_iter().collect(),
    });
    let collect = {
        let mut args = vec!["collect".to_string(), "--config".into(), EXPERIMENT.into(), "--out".into(), RUN.into()];
        args.push("--quiet".into());
        args.extend(client(&[]));
        args
    };
    services.push(Service {
        name: "collector".into(),
        command: collect,
        volumes: vec![experiment_volume.clone(), run_volume.clone()],
        depends_on: vec!["arena".into()],
        ports: vec![],
    });
    let mut agent_extra = vec!["--checkpoint-dir".to_string(), format!("{RUN}/checkpoints")];
    if let Some(ms) = spec.give_up_ms {
        agent_extra.extend(["--give-up-ms".to_string(), ms.to_string()]);
    }
    let learners_depend = vec!["arena".to_string(), "collector".into()];
    for r in 0..exp.robots as RobotId {
        services.push(Service {
            name: agent_service(r),
            command: role(Role::Agent(r), client(&agent_extra)),
            volumes: vec![experiment_volume.clone(), run_volume.clone()],
            depends_on: learners_depend.clone(),
            ports: vec![],
        });
    }
    if exp.learning.needs_coordinator() {
        let extra: Vec<String> =
            spec.give_up_ms.map(|ms| vec!["--give-up-ms".into(), ms.to_string()]).unwrap_or_default();
        services.push(Service {
            name: "coordinator".into(),
            command: role(Role::Coordinator, client(&extra)),
            volumes: vec![experiment_volume.clone()],
            depends_on: learners_depend.clone(),
            ports: vec![],
        });
    }
    let mut out = String::new();
    out.push_str(&format!(
        "# The experiment '{}' (seed {}, {} robots, {}) as containers, written by\n\
         # `swarm compose`. `docker-compose -f THIS_FILE up` runs it to its end; the\n\
         # results land in {} as `swarm run` writes them.\n",
        exp.name,
        exp.seed,
        exp.robots,
        exp.learning.algorithm_name(),
        spec.run_dir.display()
    ));
    out.push_str("version: \"2.4\"\nservices:\n");
    for s in &services {
        out.push_str(&format!("  {}:\n", s.name));
        out.push_str(&format!("    image: {}\n", q(&spec.image)));
        out.push_str(&format!("    hostname: {}\n", q(&s.name)));
        out.push_str(&format!("    command: [{}]\n", s.command.iter().map(|a| q(a)).collect::<Vec<_>>().join(", ")));
        if let Some(user) = &spec.user {
            out.push_str(&format!("    user: {}\n", q(user)));
        }
        // Plain log lines: `docker logs` keeps them in files.
        out.push_str("    environment:\n      RUST_LOG: \"${RUST_LOG:-warn}\"\n      NO_COLOR: \"1\"\n");
        out.push_str("    restart: \"no\"\n");
        out.push_str("    networks: [\"swarm\"]\n");
        list(&mut out, "volumes", &s.volumes);
        list(&mut out, "depends_on", &s.depends_on);
        list(&mut out, "ports", &s.ports);
    }
    out.push_str("networks:\n  swarm:\n");
    // Private: nothing in it reaches out, unless a port is published.
    out.push_str(&format!("    internal: {}\n", spec.publish.is_none()));
    out
}

/// One service of the compose file.
struct Service {
    name: String,
    command: Vec<String>,
    volumes: Vec<String>,
    depends_on: Vec<String>,
    ports: Vec<String>,
}

fn list(out: &mut String, key: &str, items: &[String]) {
    if items.is_empty() {
        return;
    }
    out.push_str(&format!("    {key}:\n"));
    for item in items {
        out.push_str(&format!("      - {}\n", q(item)));
    }
}

/// A YAML scalar: JSON-quoted, `$` escaped from compose's interpolation.
fn q(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises").replace('$', "$$")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> Spec {
        Spec {
            image: "swarm:test".into(),
            run_dir: PathBuf::from("/data/runs/r1"),
            lease_ms: Some(2000),
            give_up_ms: None,
            publish: None,
            user: Some("1000:1000".into()),
        }
    }

    fn services(doc: &str) -> Vec<String> {
        doc.lines()
            .filter(|l| l.starts_with("  ") && !l.starts_with("   ") && l.ends_with(':'))
            .map(|l| l.trim().trim_end_matches(':').to_string())
            .collect()
    }

    #[test]
    fn one_service_per_robot_with_the_arena_and_the_collector() {
        let mut exp = Experiment::preset("quick").unwrap();
        exp.set_robots(3);
        let doc = document(&exp, &spec());
        assert_eq!(services(&doc), ["arena", "collector", "agent-0", "agent-1", "agent-2", "swarm"]);
        assert!(doc.contains(
            "command: [\"agent\", \"--config\", \"/data/experiment.toml\", \"--robot\", \"2\", \"--connect\", \
             \"tcp/arena:7447\""
        ));
        assert!(doc.contains("\"--checkpoint-dir\", \"/data/run/checkpoints\""));
        assert!(doc.contains("- \"/data/runs/r1:/data/run\""));
        assert!(doc.contains("- \"/data/runs/r1/experiment.toml:/data/experiment.toml:ro\""));
        assert!(doc.contains("\"--lease-ms\", \"2000\""));
        assert!(doc.contains("internal: true"));
        assert!(!doc.contains("--coordinator"));
    }

    #[test]
    fn a_centralised_algorithm_gets_its_coordinator() {
        let mut exp = Experiment::preset("quick").unwrap();
        exp.learning.optimizer.algorithm = agent::optim::AlgorithmKind::OcbaC.thesis_default();
        let doc = document(&exp, &spec());
        assert!(services(&doc).contains(&"coordinator".to_string()));
        assert!(doc.contains("[\"agent\", \"--config\", \"/data/experiment.toml\", \"--coordinator\", \"--connect\""));
        assert!(doc.contains(
            "[\"arena\", \"--config\", \"/data/experiment.toml\", \"--listen\", \"tcp/0.0.0.0:7447\", \"--coordinator\""
        ));
    }

    #[test]
    fn dollars_are_not_interpolated() {
        assert_eq!(q("a$b"), "\"a$$b\"");
    }
}
