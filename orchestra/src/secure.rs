//! A secured swarm (docs/security.md): the experiment's own certificate
//! authority, one certificate per role, and the router's access control,
//! generated from the experiment.
//!
//! Every process speaks Zenoh over TLS with mutual authentication: the
//! router (the arena, or `swarm router`) accepts only clients whose
//! certificate the experiment's CA signed, and its access control names
//! each role by its certificate's common name. What a role may publish and
//! subscribe to is the key space of `protocol::keys` cut down to that
//! role's part of the round protocol (docs/protocol.md):
//!
//! | role (common name) | publishes                                  | subscribes to                                                   |
//! |--------------------|--------------------------------------------|-----------------------------------------------------------------|
//! | `arena`            | readings, `arena/**`                       | every robot's `ready` and `command`, `assign`, `control`        |
//! | `agent-<id>`       | its own `command`, `ready`, `report`, `progress`, `history` | its own readings, round start/end, run end, `control`, `assign`, its ring neighbours' reports |
//! | `coordinator`      | `assign`, its history                      | round end, run end, `control`, every robot's report             |
//! | `launcher`         | `control`                                  | everything                                                      |
//! | `observer`         | nothing                                    | everything                                                      |
//!
//! The router checks publications both ways: a put is refused when its
//! publisher may not publish on the key (ingress) and not forwarded to a
//! subscriber that may not receive it (egress), so a wildcard subscription
//! gains nothing. Liveliness tokens follow the same split (an agent declares
//! only its own).
//!
//! Retirement changes ring neighbourhoods during a run (the ring closes over
//! the survivors, `agent::optim::Group::retire`), and zenoh's access control
//! is fixed when the router starts. So the report keys an agent may
//! subscribe to are its ring neighbours' when no fault is planned, and every
//! robot's when one is ([`Neighbours`]); see docs/security.md, "Ring changes".

use std::path::{Path, PathBuf};

use agent::session::AgentSession;
use protocol::{KeySpace, RobotId};
use serde_json::{Value, json};

use engine::experiment::Experiment;

/// A process's identity in a secured swarm: its certificate's common name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Subject {
    Arena,
    /// A router of its own (`swarm router`, when the arena may be killed).
    Router,
    Agent(RobotId),
    Coordinator,
    /// The `swarm run` process: watches and may stop the run.
    Launcher,
    /// A viewer or a logger: watches, says nothing.
    Observer,
}

impl Subject {
    /// The certificate's common name, also its files' stem.
    pub fn name(self) -> String {
        match self {
            Subject::Arena => "arena".into(),
            Subject::Router => "router".into(),
            Subject::Agent(r) => format!("agent-{r}"),
            Subject::Coordinator => "coordinator".into(),
            Subject::Launcher => "launcher".into(),
            Subject::Observer => "observer".into(),
        }
    }

    /// Every subject of a swarm of `robots`.
    pub fn all(robots: usize) -> Vec<Subject> {
        let mut all = vec![Subject::Arena, Subject::Router, Subject::Coordinator, Subject::Launcher, Subject::Observer];
        all.extend((0..robots as RobotId).map(Subject::Agent));
        all
    }
}

/// What went wrong making or reading a swarm's credentials.
#[derive(Debug, thiserror::Error)]
pub enum SecureError {
    #[error("cannot make certificate '{name}': {source}")]
    Certificate { name: String, source: rcgen::Error },
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error("invalid experiment name for a key space: {0}")]
    Keys(#[from] protocol::keys::KeyError),
    #[error("cannot work out robot {robot}'s ring neighbours: {reason}")]
    Ring { robot: RobotId, reason: String },
}

/// The files of a swarm's credentials in one directory: `ca.pem` (and the
/// CA's key `ca.key`, which only `swarm certs` needs), and `<name>.pem`,
/// `<name>.key` per [`Subject`]. Every file is readable by its owner only.
#[derive(Clone, Debug)]
pub struct Credentials {
    pub dir: PathBuf,
}

impl Credentials {
    pub fn new(dir: impl Into<PathBuf>) -> Credentials {
        Credentials { dir: dir.into() }
    }

    pub fn ca(&self) -> PathBuf {
        self.dir.join("ca.pem")
    }

    pub fn cert(&self, who: Subject) -> PathBuf {
        self.dir.join(format!("{}.pem", who.name()))
    }

    pub fn key(&self, who: Subject) -> PathBuf {
        self.dir.join(format!("{}.key", who.name()))
    }

    /// The access control file of the router.
    pub fn access_control(&self) -> PathBuf {
        self.dir.join("access-control.json5")
    }

    /// The network options a process needs to speak as `who`
    /// (`net::ZenohArgs`' TLS options).
    pub fn args(&self, who: Subject) -> Vec<String> {
        [("--tls-ca", self.ca()), ("--tls-cert", self.cert(who)), ("--tls-key", self.key(who))]
            .into_iter()
            .flat_map(|(flag, path)| [flag.to_string(), path.display().to_string()])
            .collect()
    }

    /// [`args`](Self::args) for the router, with its access control.
    pub fn router_args(&self, who: Subject) -> Vec<String> {
        let mut args = self.args(who);
        args.extend(["--access-control".to_string(), self.access_control().display().to_string()]);
        args
    }
}

/// Writes `bytes` to `path`, readable and writable by its owner only
/// (also when the file was there before with wider permissions).
pub fn write_private(path: &Path, bytes: &[u8]) -> Result<(), SecureError> {
    use std::io::Write;
    let fail = |source| SecureError::Write { path: path.to_path_buf(), source };
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut file = options.open(path).map_err(fail)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        file.set_permissions(std::fs::Permissions::from_mode(0o600)).map_err(fail)?;
    }
    file.write_all(bytes).map_err(fail)?;
    file.sync_all().map_err(fail)
}

/// Names a router's certificate is valid for, besides those given: how
/// clients on this host and in a compose network reach it.
const ROUTER_NAMES: [&str; 4] = ["localhost", "127.0.0.1", "arena", "router"];

/// Makes the CA and a certificate for every role of a swarm of `robots`
/// in `dir` (created, mode 0700). `hosts` are further names (DNS names or
/// IP addresses) the routers' certificates are valid for, e.g. the arena
/// host's address on a lab network.
pub fn make_credentials(dir: &Path, robots: usize, hosts: &[String]) -> Result<Credentials, SecureError> {
    use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair, KeyUsagePurpose};
    let cert_error = |name: &str| {
        let name = name.to_string();
        move |source| SecureError::Certificate { name: name.clone(), source }
    };
    std::fs::create_dir_all(dir).map_err(|source| SecureError::Write { path: dir.to_path_buf(), source })?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .map_err(|source| SecureError::Write { path: dir.to_path_buf(), source })?;
    }
    let files = Credentials::new(dir);

    let ca_key = KeyPair::generate().map_err(cert_error("ca"))?;
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(cert_error("ca"))?;
    ca.distinguished_name.push(DnType::CommonName, "swarm experiment CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    let ca_cert = ca.self_signed(&ca_key).map_err(cert_error("ca"))?;
    write_private(&files.ca(), ca_cert.pem().as_bytes())?;
    write_private(&dir.join("ca.key"), ca_key.serialize_pem().as_bytes())?;
    let issuer = Issuer::new(ca, ca_key);

    for who in Subject::all(robots) {
        let name = who.name();
        let mut sans: Vec<String> = vec![name.clone()];
        if matches!(who, Subject::Arena | Subject::Router) {
            sans.extend(ROUTER_NAMES.iter().map(|s| s.to_string()));
            sans.extend(hosts.iter().cloned());
        }
        sans.dedup();
        let key = KeyPair::generate().map_err(cert_error(&name))?;
        let mut params = CertificateParams::new(sans).map_err(cert_error(&name))?;
        params.distinguished_name.push(DnType::CommonName, name.as_str());
        params.use_authority_key_identifier_extension = true;
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages =
            vec![rcgen::ExtendedKeyUsagePurpose::ServerAuth, rcgen::ExtendedKeyUsagePurpose::ClientAuth];
        let cert = params.signed_by(&key, &issuer).map_err(cert_error(&name))?;
        write_private(&files.cert(who), cert.pem().as_bytes())?;
        write_private(&files.key(who), key.serialize_pem().as_bytes())?;
    }
    Ok(files)
}

/// Whose reports an agent may subscribe to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Neighbours {
    /// The robots hosting its particles' ring neighbours at the start (no
    /// fault planned: the ring never changes).
    Ring,
    /// Every robot: after retirements the ring closes over the survivors,
    /// and any robot may become a neighbour.
    Any,
}

/// What one subject may do, as key expressions.
#[derive(Default)]
struct Grants {
    publish: Vec<String>,
    subscribe: Vec<String>,
    /// Liveliness tokens it declares.
    tokens: Vec<String>,
    /// Liveliness tokens it watches.
    watch: Vec<String>,
}

fn grants(exp: &Experiment, keys: &KeySpace, who: Subject, neighbours: Neighbours) -> Result<Grants, SecureError> {
    let robots = exp.robots as RobotId;
    let all_robots = || 0..robots;
    Ok(match who {
        Subject::Arena => Grants {
            publish: vec![format!("{}/robot/*/reading", keys.prefix()), format!("{}/arena/**", keys.prefix())],
            subscribe: vec![keys.all_ready(), keys.all_commands(), keys.assign(), keys.control()],
            tokens: vec![keys.alive_arena()],
            watch: vec![keys.all_alive_robots()],
        },
        Subject::Agent(r) => {
            let session = AgentSession::new(r, exp.robots, exp.seed, &exp.learning)
                .map_err(|e| SecureError::Ring { robot: r, reason: e.to_string() })?;
            let reports: Vec<RobotId> = match neighbours {
                Neighbours::Ring => session.neighbour_robots().to_vec(),
                Neighbours::Any => all_robots().filter(|&n| n != r).collect(),
            };
            let mut subscribe = vec![
                keys.reading(r),
                keys.round_start(),
                keys.round_end(),
                keys.run_end(),
                keys.control(),
                keys.assign(),
            ];
            subscribe.extend(reports.into_iter().map(|n| keys.report(n)));
            Grants {
                publish: vec![keys.command(r), keys.ready(r), keys.report(r), keys.progress(r), keys.history(r)],
                subscribe,
                tokens: vec![keys.alive_robot(r)],
                watch: vec![keys.all_alive_robots(), keys.alive_arena()],
            }
        }
        Subject::Coordinator => Grants {
            publish: vec![keys.assign(), keys.coordinator_history()],
            subscribe: vec![keys.round_end(), keys.run_end(), keys.control(), keys.all_reports()],
            tokens: vec![keys.alive_coordinator()],
            watch: vec![keys.all_alive_robots(), keys.alive_arena()],
        },
        Subject::Launcher => Grants {
            publish: vec![keys.control()],
            subscribe: vec![keys.all()],
            tokens: vec![],
            watch: vec![keys.all_alive()],
        },
        Subject::Observer => {
            Grants { publish: vec![], subscribe: vec![keys.all()], tokens: vec![], watch: vec![keys.all_alive()] }
        }
        // A router of its own has no session of its own on the key space.
        Subject::Router => Grants::default(),
    })
}

/// The router's `access_control` configuration for `exp` (zenoh 1.x:
/// rules, subjects by certificate common name, policies; everything not
/// granted is denied).
pub fn access_control(exp: &Experiment, neighbours: Neighbours) -> Result<Value, SecureError> {
    let keys = KeySpace::new(&exp.name)?;
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    let mut subjects_of = vec![Subject::Arena, Subject::Coordinator, Subject::Launcher, Subject::Observer];
    subjects_of.extend((0..exp.robots as RobotId).map(Subject::Agent));
    for who in subjects_of {
        let name = who.name();
        let g = grants(exp, &keys, who, neighbours)?;
        let mut ids = Vec::new();
        let mut rule = |what: &str, messages: &[&str], flow: &str, key_exprs: &[String]| {
            if key_exprs.is_empty() {
                return;
            }
            let id = format!("{name}:{what}");
            rules.push(json!({
                "id": id,
                "messages": messages,
                "flows": [flow],
                "permission": "allow",
                "key_exprs": key_exprs,
            }));
            ids.push(id);
        };
        rule("publish", &["put"], "ingress", &g.publish);
        rule("subscribe", &["declare_subscriber"], "ingress", &g.subscribe);
        rule("receive", &["put"], "egress", &g.subscribe);
        // Publishers learn who subscribes (zenoh drops a put nobody wants
        // at its source): subscriptions are no secret within the experiment.
        rule("learn-subscribers", &["declare_subscriber"], "egress", &[keys.all()]);
        rule("declare-token", &["liveliness_token"], "ingress", &g.tokens);
        rule("token-interest", &["declare_liveliness_subscriber"], "egress", &g.tokens);
        rule("watch", &["declare_liveliness_subscriber", "liveliness_query"], "ingress", &g.watch);
        rule("see-tokens", &["liveliness_token", "reply"], "egress", &g.watch);
        let subject_id = format!("subject:{name}");
        subjects.push(json!({ "id": subject_id, "cert_common_names": [name] }));
        policies.push(json!({ "id": format!("policy:{name}"), "rules": ids, "subjects": [subject_id] }));
    }
    Ok(json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }))
}

/// Writes the router's access control for `exp` next to the credentials.
pub fn write_access_control(files: &Credentials, exp: &Experiment, neighbours: Neighbours) -> Result<(), SecureError> {
    let acl = access_control(exp, neighbours)?;
    let text = serde_json::to_string_pretty(&acl).expect("json values always serialise");
    write_private(&files.access_control(), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exp(robots: usize, population: usize, size: usize) -> Experiment {
        let mut e = Experiment::preset("quick").unwrap();
        e.name = "acl".into();
        e.robots = robots;
        e.learning.optimizer.pso.population = population;
        e.learning.optimizer.pso.neighbourhood_size = size;
        e
    }

    fn rule<'a>(acl: &'a Value, id: &str) -> Option<&'a Value> {
        acl["rules"].as_array().unwrap().iter().find(|r| r["id"] == id)
    }

    fn keys_of(acl: &Value, id: &str) -> Vec<String> {
        rule(acl, id)
            .map(|r| r["key_exprs"].as_array().unwrap().iter().map(|k| k.as_str().unwrap().to_string()).collect())
            .unwrap_or_default()
    }

    #[test]
    fn an_agent_publishes_only_its_own_keys_and_hears_only_its_neighbours() {
        // Six robots, six particles, a ring of three: robot 2's neighbours are 1 and 3.
        let e = exp(6, 6, 3);
        let acl = access_control(&e, Neighbours::Ring).unwrap();
        let k = KeySpace::new("acl").unwrap();
        assert_eq!(
            keys_of(&acl, "agent-2:publish"),
            vec![k.command(2), k.ready(2), k.report(2), k.progress(2), k.history(2)]
        );
        let subscribe = keys_of(&acl, "agent-2:subscribe");
        assert!(subscribe.contains(&k.reading(2)) && !subscribe.contains(&k.reading(1)));
        let reports: Vec<&String> = subscribe.iter().filter(|s| s.ends_with("/report")).collect();
        assert_eq!(reports, vec![&k.report(1), &k.report(3)]);
        assert_eq!(keys_of(&acl, "agent-2:receive"), subscribe, "what it may hear is what it may subscribe to");
        assert_eq!(keys_of(&acl, "agent-2:declare-token"), vec![k.alive_robot(2)]);
        // With faults planned, any robot's report.
        let any = access_control(&e, Neighbours::Any).unwrap();
        let reports = keys_of(&any, "agent-2:subscribe").into_iter().filter(|s| s.ends_with("/report")).count();
        assert_eq!(reports, 5);
    }

    #[test]
    fn only_the_arena_speaks_for_the_arena_and_the_observer_says_nothing() {
        let e = exp(4, 8, 3);
        let acl = access_control(&e, Neighbours::Ring).unwrap();
        let k = KeySpace::new("acl").unwrap();
        for rule in acl["rules"].as_array().unwrap() {
            let id = rule["id"].as_str().unwrap();
            let ingress_put = rule["flows"] == json!(["ingress"]) && rule["messages"] == json!(["put"]);
            if !ingress_put {
                continue;
            }
            for key in rule["key_exprs"].as_array().unwrap() {
                let key = key.as_str().unwrap();
                let arena_key = key.contains("/arena/") || key.ends_with("/reading");
                assert_eq!(arena_key, id.starts_with("arena:"), "{id} may publish on {key}");
            }
            assert!(!id.starts_with("observer:"), "the observer publishes on {rule}");
        }
        assert_eq!(keys_of(&acl, "observer:subscribe"), vec![k.all()]);
        assert_eq!(keys_of(&acl, "launcher:publish"), vec![k.control()]);
        assert_eq!(acl["default_permission"], "deny");
        // Each subject is named by its certificate.
        let subjects = acl["subjects"].as_array().unwrap();
        assert_eq!(subjects.len(), 4 + 4);
        assert!(subjects.iter().any(|s| s["cert_common_names"] == json!(["agent-3"])));
    }

    #[test]
    fn credentials_are_private_files_signed_by_the_experiments_ca() {
        let dir = std::env::temp_dir().join(format!("swarm-certs-{}", std::process::id()));
        let files = make_credentials(&dir, 2, &["10.0.0.7".into()]).unwrap();
        for path in [files.ca(), files.cert(Subject::Agent(1)), files.key(Subject::Agent(1)), files.key(Subject::Arena)]
        {
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.starts_with("-----BEGIN"), "{} is PEM", path.display());
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
                assert_eq!(mode, 0o600, "{}", path.display());
            }
        }
        assert!(!files.cert(Subject::Agent(2)).exists(), "two robots: agents 0 and 1");
        assert_eq!(files.args(Subject::Observer)[5], files.key(Subject::Observer).display().to_string());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
