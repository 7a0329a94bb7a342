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
//!
//! `--secure` makes the experiment's CA, a certificate per role and the
//! router's access control with `crate::secure` (what `swarm certs` and
//! `swarm run --secure` use), and the endpoints become `tls/`. The arena's
//! certificate names `arena`, the service name the clients connect to
//! (rustls checks it). Each container mounts, read-only under `/certs`,
//! the CA's certificate and its own pair only (the arena also the access
//! control; the collector, which only listens, speaks as `observer`); the
//! CA's key is mounted nowhere. The credentials are written beside the run
//! directory, not in it: the agents and the collector mount the run
//! directory whole, and would see every key in it.
//!
//! `--give-up-ms` is every role's patience with the others: the learners'
//! and the collector's `--give-up-ms`, the arena's `--join-timeout-ms`.
//! An arena cut off from every agent for longer then ends with every role
//! exiting on its own (status 1, saying why), the agents' checkpoints
//! kept; `docker-compose up` again resumes the run from them.

use std::path::{Path, PathBuf};

use crate::secure::{self, Credentials, Neighbours, Subject};
use crate::system::Role;
use anyhow::{Context, bail};
use engine::experiment::Experiment;
use engine::rundir::RunDir;
use protocol::RobotId;

use crate::run::{ExperimentChoice, load, out_dir};

/// Where the experiment file is inside every container.
pub const EXPERIMENT: &str = "/data/experiment.toml";
/// Where the run directory is inside the containers that write to it.
pub const RUN: &str = "/data/run";
/// The port the arena's router listens on inside its container.
pub const PORT: u16 = 7447;
/// How long the arena's router stays up after the run's end, ms.
pub const LINGER_MS: u64 = 3_000;

/// What `swarm compose` is asked for.
#[derive(Debug, Clone)]
pub struct ComposeOptions {
    /// The experiment, as `swarm run` takes it; `out` is the run directory
    /// on this host, `lease_ms` goes to every role.
    pub experiment: ExperimentChoice,
    /// The image every service runs (`deploy/build-image.sh` builds it).
    pub image: String,
    /// How long a role keeps waiting for the others before it exits, ms
    /// (each role's own default when `None`).
    pub give_up_ms: Option<u64>,
    /// Also publish the arena's router port on this port of the host.
    pub publish: Option<u16>,
    /// TLS with mutual authentication and the router's access control.
    pub secure: bool,
    /// Where `secure` writes the credentials on this host [default: beside
    /// the run directory].
    pub certs: Option<PathBuf>,
    /// With `secure`: every agent may hear every robot's reports.
    pub any_neighbour: bool,
}

/// What the compose file is made of, besides the experiment.
#[derive(Clone, Debug)]
pub struct Spec {
    pub image: String,
    /// The run directory on the host (absolute).
    pub run_dir: PathBuf,
    pub lease_ms: Option<u64>,
    pub give_up_ms: Option<u64>,
    pub publish: Option<u16>,
    /// `uid:gid` the containers run as (`None`: the image's, root).
    pub user: Option<String>,
    /// The credentials on the host (absolute) of a secured run.
    pub tls: Option<Credentials>,
}

/// Where the credentials are inside every container.
pub const CERTS: &str = "/certs";

/// `swarm compose`: writes the run directory's experiment (and with
/// `--secure` the credentials), prints the compose file.
pub fn run(args: &ComposeOptions) -> anyhow::Result<()> {
    let exp = load(&args.experiment)?;
    let dir = out_dir(&args.experiment, &exp);
    let dir = std::path::absolute(&dir).with_context(|| format!("cannot make {} absolute", dir.display()))?;
    let certs = match (&args.certs, args.secure) {
        (Some(d), _) => Some(std::path::absolute(d).with_context(|| format!("cannot make {} absolute", d.display()))?),
        (None, true) => Some(certs_beside(&dir)),
        (None, false) => None,
    };
    if let Some(certs) = certs.as_ref().filter(|c| c.starts_with(&dir)) {
        bail!(
            "--certs {} is inside the run directory {}, which the agents and the collector mount whole: every \
             container would see every key",
            certs.display(),
            dir.display()
        );
    }
    let run = RunDir::create(&dir).with_context(|| format!("cannot use run directory {}", dir.display()))?;
    run.write("experiment.toml", exp.to_toml().as_bytes())?;
    // Created now, by this user: docker would create a missing one as root.
    let checkpoints = dir.join("checkpoints");
    std::fs::create_dir_all(&checkpoints).with_context(|| format!("cannot create {}", checkpoints.display()))?;
    let tls = match &certs {
        Some(certs) => {
            // The arena's certificate is valid for its service name
            // (`arena`), which the clients connect to, and for localhost
            // (a client on the host through `--publish`).
            let files = secure::make_credentials(certs, exp.robots, &[])
                .with_context(|| format!("cannot make the credentials in {}", certs.display()))?;
            let neighbours = if args.any_neighbour { Neighbours::Any } else { Neighbours::Ring };
            secure::write_access_control(&files, &exp, neighbours)?;
            Some(files)
        }
        None => None,
    };
    // SAFETY: getuid and getgid cannot fail and touch no memory.
    let (uid, gid) = unsafe { (libc::getuid(), libc::getgid()) };
    let spec = Spec {
        image: args.image.clone(),
        run_dir: dir.clone(),
        lease_ms: args.experiment.lease_ms,
        give_up_ms: args.give_up_ms,
        publish: args.publish,
        user: (uid != 0).then(|| format!("{uid}:{gid}")),
        tls,
    };
    print!("{}", document(&exp, &spec));
    eprintln!(
        "{}: {} robots, run directory {} (the results land there){}; start it with `docker-compose -f FILE up`",
        exp.name,
        exp.robots,
        dir.display(),
        spec.tls.as_ref().map(|t| format!(", credentials in {}", t.dir.display())).unwrap_or_default()
    );
    Ok(())
}

/// The default directory of a secured run's credentials: beside the run
/// directory (`<run>-certs`), never in it.
pub fn certs_beside(run_dir: &Path) -> PathBuf {
    let mut name = run_dir.as_os_str().to_owned();
    name.push("-certs");
    PathBuf::from(name)
}

/// The service name of robot `r`'s agent.
pub fn agent_service(r: RobotId) -> String {
    format!("agent-{r}")
}

/// The compose file of `exp` (YAML; every scalar quoted as JSON, which
/// YAML reads the same, and `$` doubled so compose does not interpolate).
pub fn document(exp: &Experiment, spec: &Spec) -> String {
    let scheme = if spec.tls.is_some() { "tls" } else { "tcp" };
    let router = format!("{scheme}/arena:{PORT}");
    let config = Path::new(EXPERIMENT);
    let experiment_volume = format!("{}:{EXPERIMENT}:ro", spec.run_dir.join("experiment.toml").display());
    let run_volume = format!("{}:{RUN}", spec.run_dir.display());
    let lease: Vec<String> = spec.lease_ms.map(|ms| vec!["--lease-ms".into(), ms.to_string()]).unwrap_or_default();
    let give_up = |flag: &str| -> Vec<String> {
        spec.give_up_ms.map(|ms| vec![flag.to_string(), ms.to_string()]).unwrap_or_default()
    };
    // A secured role's options (the paths inside its container) and its
    // volumes: the CA's certificate and its own pair, nobody else's key.
    let inside = Credentials::new(CERTS);
    let credentials = |who: Subject| -> (Vec<String>, Vec<String>) {
        let Some(host) = &spec.tls else { return (Vec::new(), Vec::new()) };
        let mount =
            |on_host: PathBuf, in_container: PathBuf| format!("{}:{}:ro", on_host.display(), in_container.display());
        let mut volumes = vec![
            mount(host.ca(), inside.ca()),
            mount(host.cert(who), inside.cert(who)),
            mount(host.key(who), inside.key(who)),
        ];
        let args = if who == Subject::Arena {
            volumes.push(mount(host.access_control(), inside.access_control()));
            inside.router_args(who)
        } else {
            inside.args(who)
        };
        (args, volumes)
    };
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
    let (tls_args, tls_volumes) = credentials(Subject::Arena);
    let mut arena_args = vec!["--listen".to_string(), format!("{scheme}/0.0.0.0:{PORT}")];
    if exp.learning.needs_coordinator() {
        arena_args.push("--coordinator".into());
    }
    // The learners hand over their histories after the run's end, through
    // the arena's router: it stays up for them.
    arena_args.extend(["--linger-ms".to_string(), LINGER_MS.to_string()]);
    // With nobody alive for this long the arena ends the run (with an
    // error); it also waits this long for every agent at start.
    arena_args.extend(give_up("--join-timeout-ms"));
    arena_args.extend(lease.iter().cloned());
    arena_args.extend(tls_args);
    services.push(Service {
        name: "arena".into(),
        command: role(Role::Arena, arena_args),
        volumes: [vec![experiment_volume.clone()], tls_volumes].concat(),
        depends_on: vec![],
        ports: spec.publish.map(|p| format!("{p}:{PORT}")).into_iter().collect(),
    });
    // The collector watches and says nothing: an observer.
    let (tls_args, tls_volumes) = credentials(Subject::Observer);
    let collect = {
        let mut args = vec!["collect".to_string(), "--config".into(), EXPERIMENT.into(), "--out".into(), RUN.into()];
        args.push("--quiet".into());
        args.extend(client(&[give_up("--give-up-ms"), tls_args].concat()));
        args
    };
    services.push(Service {
        name: "collector".into(),
        command: collect,
        volumes: [vec![experiment_volume.clone(), run_volume.clone()], tls_volumes].concat(),
        depends_on: vec!["arena".into()],
        ports: vec![],
    });
    let mut agent_extra = vec!["--checkpoint-dir".to_string(), format!("{RUN}/checkpoints")];
    agent_extra.extend(give_up("--give-up-ms"));
    let learners_depend = vec!["arena".to_string(), "collector".into()];
    for r in 0..exp.robots as RobotId {
        let (tls_args, tls_volumes) = credentials(Subject::Agent(r));
        services.push(Service {
            name: agent_service(r),
            command: role(Role::Agent(r), client(&[agent_extra.clone(), tls_args].concat())),
            volumes: [vec![experiment_volume.clone(), run_volume.clone()], tls_volumes].concat(),
            depends_on: learners_depend.clone(),
            ports: vec![],
        });
    }
    if exp.learning.needs_coordinator() {
        let (tls_args, tls_volumes) = credentials(Subject::Coordinator);
        services.push(Service {
            name: "coordinator".into(),
            command: role(Role::Coordinator, client(&[give_up("--give-up-ms"), tls_args].concat())),
            volumes: [vec![experiment_volume.clone()], tls_volumes].concat(),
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
            tls: None,
        }
    }

    fn services(doc: &str) -> Vec<String> {
        doc.lines()
            .filter(|l| l.starts_with("  ") && !l.starts_with("   ") && l.ends_with(':'))
            .map(|l| l.trim().trim_end_matches(':').to_string())
            .collect()
    }

    /// The volumes of `service` in `doc`.
    fn volumes_of(doc: &str, service: &str) -> Vec<String> {
        let header = format!("  {service}:");
        let mut lines = doc.lines().skip_while(|l| *l != header).skip(1);
        let body: Vec<&str> = lines.by_ref().take_while(|l| l.starts_with("   ")).collect();
        assert!(!body.is_empty(), "no service {service}");
        body.iter()
            .skip_while(|l| **l != "    volumes:")
            .skip(1)
            .take_while(|l| l.starts_with("      - "))
            .map(|l| serde_json::from_str(l.trim_start_matches("      - ")).unwrap())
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
    fn a_secured_run_speaks_tls_and_each_container_mounts_only_its_own_key() {
        let mut exp = Experiment::preset("quick").unwrap();
        exp.set_robots(3);
        let spec = Spec { tls: Some(Credentials::new("/data/runs/r1-certs")), give_up_ms: Some(5000), ..spec() };
        let doc = document(&exp, &spec);
        assert!(!doc.contains("tcp/"), "no plain TCP endpoint:\n{doc}");
        assert!(doc.contains("\"--listen\", \"tls/0.0.0.0:7447\""));
        assert_eq!(doc.matches("\"--connect\", \"tls/arena:7447\"").count(), 4, "the collector and three agents");
        assert!(doc.contains(
            "\"--tls-ca\", \"/certs/ca.pem\", \"--tls-cert\", \"/certs/agent-1.pem\", \"--tls-key\", \
             \"/certs/agent-1.key\""
        ));
        assert!(doc.contains("\"--access-control\", \"/certs/access-control.json5\""));
        for (service, who) in [("agent-1", "agent-1"), ("arena", "arena"), ("collector", "observer")] {
            let keys: Vec<String> = volumes_of(&doc, service).into_iter().filter(|v| v.contains(".key")).collect();
            assert_eq!(keys, vec![format!("/data/runs/r1-certs/{who}.key:/certs/{who}.key:ro")], "{service}");
            assert!(volumes_of(&doc, service).contains(&"/data/runs/r1-certs/ca.pem:/certs/ca.pem:ro".to_string()));
        }
        let arena = volumes_of(&doc, "arena");
        assert!(arena.iter().any(|v| v.ends_with("/certs/access-control.json5:ro")), "{arena:?}");
        assert!(!volumes_of(&doc, "agent-1").iter().any(|v| v.contains("access-control")));
        assert!(!doc.contains("ca.key"), "the CA's key stays on the host");
        // Every role's patience.
        assert!(doc.contains("\"--join-timeout-ms\", \"5000\""));
        assert_eq!(doc.matches("\"--give-up-ms\", \"5000\"").count(), 4, "the collector and three agents");
    }

    #[test]
    fn the_credentials_go_beside_the_run_directory() {
        assert_eq!(certs_beside(Path::new("/data/runs/r1")), PathBuf::from("/data/runs/r1-certs"));
        assert!(!certs_beside(Path::new("/data/runs/r1")).starts_with("/data/runs/r1"));
    }

    #[test]
    fn dollars_are_not_interpolated() {
        assert_eq!(q("a$b"), "\"a$$b\"");
    }
}
