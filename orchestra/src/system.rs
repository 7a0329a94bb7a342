//! The processes of a distributed run and their supervisor: how each role
//! of `swarm` is started ([`Role`]), the running processes ([`System`]):
//! started, killed, hung, restarted, waited for, with their peak memory.
//! `swarm run`, `swarm bench` and the multi-process tests use it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use anyhow::{Context, bail};
use protocol::RobotId;
use tokio::process::{Child, Command};
use tokio::time::Instant;

use crate::secure::{Credentials, Subject};
use crate::transport::Link;
use engine::experiment::Experiment;
use engine::faults::Target;

/// How long a router of its own gets to listen.
const ROUTER_LISTENS: Duration = Duration::from_secs(20);
/// How long one attempt to connect to a listening port may take.
const CONNECT_PROBE: Duration = Duration::from_millis(50);
/// The pause between two such attempts.
const PROBE_PAUSE: Duration = Duration::from_millis(5);
/// How long a killed process gets to be reaped.
const REAP: Duration = Duration::from_secs(5);

/// A process the launcher started.
pub struct Spawned {
    pub name: String,
    pub child: Child,
    pub pid: u32,
    /// Where its standard error goes ([`role_command`]).
    pub log: PathBuf,
    /// Largest resident set seen, kB.
    pub max_rss_kb: u64,
}

/// Resident set size of a process, kB (Linux `/proc`; 0 elsewhere).
pub fn rss_kb(pid: u32) -> u64 {
    status_kb(pid, "VmRSS:")
}

/// Peak resident set size of a process since it started (its high-water
/// mark), kB (Linux `/proc`; 0 elsewhere). Unlike sampling [`rss_kb`], it
/// misses no short-lived peak.
pub fn peak_rss_kb(pid: u32) -> u64 {
    status_kb(pid, "VmHWM:")
}

fn status_kb(pid: u32, field: &str) -> u64 {
    let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
        return 0;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// A free TCP port on loopback (bound then released).
pub fn free_port() -> anyhow::Result<u16> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").context("cannot find a free port on 127.0.0.1")?;
    Ok(listener.local_addr()?.port())
}

/// A role of the system, as `swarm` starts it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Arena,
    Agent(RobotId),
    Coordinator,
    /// A Zenoh router that outlives the arena.
    Router,
}

impl Role {
    /// The `swarm` arguments that start this role on `config`, before any
    /// network or timeout option: the one place that knows how each role is
    /// invoked (the launcher and the multi-process tests both use it).
    pub fn args(self, config: &Path) -> Vec<std::ffi::OsString> {
        let mut args: Vec<std::ffi::OsString> = match self {
            Role::Arena => vec!["arena".into()],
            Role::Agent(_) | Role::Coordinator => vec!["agent".into()],
            Role::Router => vec!["router".into()],
        };
        args.extend(["--config".into(), config.as_os_str().to_owned()]);
        match self {
            Role::Agent(r) => args.extend(["--robot".into(), r.to_string().into()]),
            Role::Coordinator => args.push("--coordinator".into()),
            Role::Arena | Role::Router => {}
        }
        args
    }
}

/// How to start one role of the system: its output to `log`, in a process
/// group of its own.
pub fn role_command(exe: &Path, role: Role, config: &Path, extra: &[String], log: &Path) -> anyhow::Result<Command> {
    let log_file = std::fs::File::create(log).with_context(|| format!("cannot create log file {}", log.display()))?;
    let mut cmd = Command::new(exe);
    cmd.args(role.args(config)).args(extra);
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::from(log_file)).kill_on_drop(true);
    // A process group of its own: a Ctrl-C in the terminal reaches only the
    // launcher, which then stops every role cleanly over the protocol.
    #[cfg(unix)]
    cmd.process_group(0);
    Ok(cmd)
}

/// Starts `cmd`, made by [`role_command`] with `log`.
pub fn spawn(mut cmd: Command, name: String, log: &Path) -> anyhow::Result<Spawned> {
    let child = cmd.spawn().with_context(|| format!("cannot start {name}"))?;
    let pid = child.id().unwrap_or(0);
    Ok(Spawned { name, child, pid, log: log.to_path_buf(), max_rss_kb: 0 })
}

/// The last line of a role's log that says why it failed: the error its
/// `main` printed (`error: ...`) or a panic's message.
pub fn last_error_line(log: &str) -> Option<&str> {
    log.lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with("error: ") || l.contains("panicked at"))
        .map(|l| l.strip_prefix("error: ").unwrap_or(l))
}

/// "`name` exited with `status`", with the role's own last error line
/// from its log when it left one.
fn exit_failure(p: &Spawned, status: std::process::ExitStatus) -> String {
    let log = std::fs::read_to_string(&p.log).unwrap_or_default();
    match last_error_line(&log) {
        Some(line) => format!("{} exited with {status}: {line}", p.name),
        None => format!("{} exited with {status}", p.name),
    }
}

/// The processes of a distributed run.
pub struct System {
    /// `None` while a killed arena is down.
    pub arena: Option<Spawned>,
    pub agents: BTreeMap<RobotId, Spawned>,
    pub coordinator: Option<Spawned>,
    /// A router of its own when the arena may be killed (so the network
    /// outlives it); otherwise the arena is the router.
    pub router: Option<Spawned>,
    /// Processes killed on purpose (reaped), with their peak memory.
    pub killed: Vec<Spawned>,
    pub endpoint: String,
    /// How the roles reach the router.
    pub link: Link,
    pub exe: PathBuf,
    pub config: PathBuf,
    pub logs: PathBuf,
    /// The arena's arguments, for a restart.
    arena_extra: Vec<String>,
    /// Where the agents keep their checkpoints.
    pub checkpoints: PathBuf,
    /// How many times each role was started (log file names).
    starts: BTreeMap<String, u32>,
    /// Arguments every role gets (the Zenoh lease).
    common: Vec<String>,
    /// Agents hung on purpose (SIGSTOP): alive, silent, killed at the end.
    pub hung: std::collections::BTreeSet<RobotId>,
    /// The run's credentials when it is secured.
    pub tls: Option<Credentials>,
}

impl System {
    /// Starts the arena alone; [`start_learners`](Self::start_learners)
    /// starts the rest. In between, the launcher can connect and subscribe
    /// before the run can begin (a short run could otherwise end before the
    /// launcher hears anything).
    ///
    /// With `own_router`, a router
    /// process listens on `port` and the arena connects to it as a client,
    /// so that killing the arena does not take the network down.
    /// `exe` is the `swarm` executable. With `tls`, the run is secured: TLS
    /// with mutual authentication, each role with its own certificate, the
    /// router with its access control (`crate::secure`).
    #[allow(clippy::too_many_arguments)]
    pub fn start(
        exe: &Path,
        exp: &Experiment,
        run_dir: &Path,
        link: &Link,
        arena_extra: &[String],
        own_router: bool,
        lease_ms: Option<u64>,
        tls: Option<&Credentials>,
    ) -> anyhow::Result<System> {
        let mut common: Vec<String> =
            lease_ms.map(|ms| vec!["--lease-ms".to_string(), ms.to_string()]).unwrap_or_default();
        common.extend(link.role_args());
        let exe = exe.to_path_buf();
        let config = run_dir.join("experiment.toml");
        let logs = run_dir.join("logs");
        std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
        let endpoint = link.endpoint.clone();
        let mut extra = Vec::new();
        let mut router = None;
        if own_router {
            let mut args = vec!["--listen".to_string(), endpoint.clone()];
            args.extend(common.iter().cloned());
            if let Some(tls) = tls {
                args.extend(tls.router_args(Subject::Router));
            }
            let log = logs.join("router.log");
            let mut cmd = role_command(&exe, Role::Router, &config, &args, &log)?;
            cmd.kill_on_drop(true);
            router = Some(spawn(cmd, "router".into(), &log)?);
            extra.extend(["--mode".to_string(), "client".into(), "--connect".into(), endpoint.clone()]);
            if let Some(tls) = tls {
                extra.extend(tls.args(Subject::Arena));
            }
        } else {
            extra.extend(["--listen".to_string(), endpoint.clone()]);
            if let Some(tls) = tls {
                extra.extend(tls.router_args(Subject::Arena));
            }
        }
        if exp.learning.needs_coordinator() {
            // The arena ends the run when the coordinator says so.
            extra.push("--coordinator".into());
        }
        extra.extend(arena_extra.iter().cloned());
        extra.extend(common.iter().cloned());
        let mut system = System {
            arena: None,
            agents: BTreeMap::new(),
            coordinator: None,
            router,
            killed: Vec::new(),
            endpoint,
            link: link.clone(),
            exe,
            config,
            checkpoints: run_dir.join("checkpoints"),
            logs,
            arena_extra: extra,
            starts: BTreeMap::new(),
            common,
            hung: Default::default(),
            tls: tls.cloned(),
        };
        if own_router {
            // The arena connects as a client: the router must be up first.
            let deadline = std::time::Instant::now() + ROUTER_LISTENS;
            while !link.accepts(CONNECT_PROBE) {
                if std::time::Instant::now() >= deadline {
                    bail!(
                        "the router did not listen on {} within {ROUTER_LISTENS:?}; see {}",
                        link.endpoint,
                        system.logs.display()
                    );
                }
                std::thread::sleep(PROBE_PAUSE);
            }
        }
        system.start_arena_process()?;
        Ok(system)
    }

    /// The log file of the next start of `role` (`arena.log`, then `arena-2.log`, ...).
    fn log_for(&mut self, role: &str) -> PathBuf {
        let n = self.starts.entry(role.to_string()).or_insert(0);
        *n += 1;
        if *n == 1 { self.logs.join(format!("{role}.log")) } else { self.logs.join(format!("{role}-{n}.log")) }
    }

    /// Starts (or restarts) the arena process.
    pub fn start_arena_process(&mut self) -> anyhow::Result<()> {
        let log = self.log_for("arena");
        let cmd = role_command(&self.exe, Role::Arena, &self.config, &self.arena_extra, &log)?;
        self.arena = Some(spawn(cmd, "arena".into(), &log)?);
        Ok(())
    }

    /// SIGSTOPs robot `r`'s agent: it stays connected (until its lease
    /// expires) but says nothing more.
    pub fn hang(&mut self, r: RobotId) -> anyhow::Result<()> {
        let Some(p) = self.agents.get(&r) else {
            return Ok(());
        };
        // SAFETY: kill(2) with a pid this launcher spawned and still owns.
        if unsafe { libc::kill(p.pid as libc::pid_t, libc::SIGSTOP) } != 0 {
            bail!("cannot stop {}: {}", p.name, std::io::Error::last_os_error());
        }
        self.hung.insert(r);
        Ok(())
    }

    /// SIGKILLs a process of the run and reaps it.
    pub async fn kill(&mut self, target: Target) -> anyhow::Result<()> {
        let p = match target {
            Target::Arena => self.arena.take(),
            Target::Robot(r) => self.agents.remove(&r),
        };
        let Some(mut p) = p else {
            return Ok(()); // already dead
        };
        p.max_rss_kb = p.max_rss_kb.max(peak_rss_kb(p.pid));
        p.child.start_kill().with_context(|| format!("cannot kill {}", p.name))?;
        let _ = tokio::time::timeout(REAP, p.child.wait()).await;
        self.killed.push(p);
        Ok(())
    }

    /// Starts every robot's agent and the coordinator, if the experiment has one.
    pub fn start_learners(&mut self, exp: &Experiment) -> anyhow::Result<()> {
        for r in 0..exp.robots as RobotId {
            self.start_agent(r)?;
        }
        if exp.learning.needs_coordinator() {
            let mut extra = vec!["--connect".to_string(), self.endpoint.clone()];
            extra.extend(self.common.iter().cloned());
            extra.extend(self.tls.iter().flat_map(|t| t.args(Subject::Coordinator)));
            let log = self.logs.join("coordinator.log");
            let cmd = role_command(&self.exe, Role::Coordinator, &self.config, &extra, &log)?;
            self.coordinator = Some(spawn(cmd, "coordinator".into(), &log)?);
        }
        Ok(())
    }

    /// Waits until the arena accepts connections on its link (so that clients
    /// connect at their first attempt instead of retrying a second later),
    /// failing if the arena exits or `timeout` passes.
    pub async fn wait_for_arena(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.link.accepts(CONNECT_PROBE) {
                return Ok(());
            }
            if let Some(failure) = self.failed() {
                bail!("{failure}; see the logs in {}", self.logs.display());
            }
            if Instant::now() >= deadline {
                bail!(
                    "the arena did not listen on {} within {timeout:?}; see the logs in {}",
                    self.link.endpoint,
                    self.logs.display()
                );
            }
            tokio::time::sleep(PROBE_PAUSE).await;
        }
    }

    /// Starts (or restarts) robot `r`'s agent.
    pub fn start_agent(&mut self, r: RobotId) -> anyhow::Result<()> {
        let extra = vec![
            "--connect".to_string(),
            self.endpoint.clone(),
            "--checkpoint-dir".into(),
            self.checkpoints.display().to_string(),
        ];
        let tls = self.tls.iter().flat_map(|t| t.args(Subject::Agent(r)));
        let extra: Vec<String> = extra.into_iter().chain(self.common.iter().cloned()).chain(tls).collect();
        let log = self.log_for(&format!("agent-{r}"));
        let cmd = role_command(&self.exe, Role::Agent(r), &self.config, &extra, &log)?;
        self.agents.insert(r, spawn(cmd, format!("agent {r}"), &log)?);
        Ok(())
    }

    fn all_mut(&mut self) -> impl Iterator<Item = &mut Spawned> {
        self.arena.iter_mut().chain(self.agents.values_mut()).chain(self.coordinator.iter_mut())
    }

    /// Samples every process's memory.
    pub fn sample_memory(&mut self) {
        for p in self.all_mut() {
            p.max_rss_kb = p.max_rss_kb.max(rss_kb(p.pid)).max(peak_rss_kb(p.pid));
        }
    }

    /// The first process that exited with a failure, if any, and the
    /// error it said last.
    pub fn failed(&mut self) -> Option<String> {
        for p in self.all_mut() {
            if let Ok(Some(status)) = p.child.try_wait()
                && !status.success()
            {
                return Some(exit_failure(p, status));
            }
        }
        None
    }

    /// Waits for every process to exit, killing those still running after
    /// `grace`.
    pub async fn wait_all(&mut self, grace: Duration) -> Vec<(String, String)> {
        let deadline = Instant::now() + grace;
        let mut statuses = Vec::new();
        for p in self.all_mut() {
            let left = deadline.saturating_duration_since(Instant::now());
            let status = match tokio::time::timeout(left, p.child.wait()).await {
                Ok(Ok(s)) => s.to_string(),
                Ok(Err(e)) => format!("unknown ({e})"),
                Err(_) => {
                    let _ = p.child.kill().await;
                    "killed after the grace period".to_string()
                }
            };
            statuses.push((p.name.clone(), status));
        }
        statuses
    }

    /// Memory of every process, for the report.
    pub fn memory(&self) -> BTreeMap<String, u64> {
        let mut memory = BTreeMap::new();
        for p in self.killed.iter().chain(self.arena.iter()).chain(self.agents.values()).chain(self.coordinator.iter())
        {
            let kb = memory.entry(p.name.clone()).or_insert(0);
            *kb = p.max_rss_kb.max(*kb);
        }
        memory
    }
}

/// `swarm router`: a bare Zenoh router (what a run starts when the arena
/// may be killed, so that the network outlives it), until a signal.
pub fn run_router(zenoh: &net::ZenohArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
    runtime.block_on(async {
        let keys = protocol::KeySpace::new("router")?;
        let bus = net::Bus::open(zenoh, net::Mode::Router, keys).await?;
        tokio::signal::ctrl_c().await?;
        bus.close().await;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::last_error_line;

    #[test]
    fn a_failed_role_is_known_by_its_last_error_line() {
        let log = "2026-12-22T04:00:00Z  WARN arena: a warning\n\
                   error: arena: cannot place the layout of 'square-1m' without overlap\n\
                   trailing noise\n";
        assert_eq!(last_error_line(log), Some("arena: cannot place the layout of 'square-1m' without overlap"));
        let panic = "thread 'main' panicked at roles/src/arena.rs:1:1:\nboom\n";
        assert_eq!(last_error_line(panic), Some("thread 'main' panicked at roles/src/arena.rs:1:1:"));
        assert_eq!(last_error_line("all good\n"), None);
    }
}
