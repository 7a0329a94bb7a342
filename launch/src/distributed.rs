//! `swarm run` without `--in-process`: the arena and one agent per robot
//! (and the coordinator of a centralised algorithm) as separate OS
//! processes on this machine, talking over Zenoh on loopback.
//!
//! The launcher spawns this very executable in its `arena` and `agent`
//! roles (the same code as the `arena` and `agent` binaries), watches the
//! run through the protocol's progress, round-end and history keys, stops
//! everything cleanly at the end or on Ctrl-C, and then runs the same a
//! posteriori evaluation as an in-process run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, bail};
use launch::experiment::Experiment;
use launch::faults::{Clock, FaultPlan, FaultSchedule, Target, When, unix_ms};
use launch::outcome::{RunOutcome, assemble, simulated_seconds};
use net::{Bus, Mode, Qos, ZenohArgs};
use protocol::{AgentHistory, KeySpace, Message, RobotId};
use serde::Serialize;
use tokio::process::{Child, Command};
use tokio::time::Instant;

use crate::run::{Progress, RunArgs, finish_run, start_run};

/// A process the launcher started.
pub struct Spawned {
    pub name: String,
    pub child: Child,
    pub pid: u32,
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

/// How to start one role of the system.
pub fn role_command(exe: &Path, role: &str, config: &Path, extra: &[String], log: &Path) -> anyhow::Result<Command> {
    let log_file = std::fs::File::create(log).with_context(|| format!("cannot create log file {}", log.display()))?;
    let mut cmd = Command::new(exe);
    cmd.arg(role).arg("--config").arg(config).args(extra);
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::from(log_file)).kill_on_drop(true);
    // A process group of its own: a Ctrl-C in the terminal reaches only the
    // launcher, which then stops every role cleanly over the protocol.
    #[cfg(unix)]
    cmd.process_group(0);
    Ok(cmd)
}

pub fn spawn(mut cmd: Command, name: String) -> anyhow::Result<Spawned> {
    let child = cmd.spawn().with_context(|| format!("cannot start {name}"))?;
    let pid = child.id().unwrap_or(0);
    Ok(Spawned { name, child, pid, max_rss_kb: 0 })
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
    pub fn start(
        exp: &Experiment,
        run_dir: &Path,
        port: u16,
        arena_extra: &[String],
        own_router: bool,
        lease_ms: Option<u64>,
    ) -> anyhow::Result<System> {
        let common: Vec<String> = lease_ms.map(|ms| vec!["--lease-ms".to_string(), ms.to_string()]).unwrap_or_default();
        let exe = std::env::current_exe().context("cannot find the swarm executable")?;
        let config = run_dir.join("experiment.toml");
        let logs = run_dir.join("logs");
        std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut extra = Vec::new();
        let mut router = None;
        if own_router {
            let mut args = vec!["--listen".to_string(), endpoint.clone()];
            args.extend(common.iter().cloned());
            let mut cmd = role_command(&exe, "router", &config, &args, &logs.join("router.log"))?;
            cmd.kill_on_drop(true);
            router = Some(spawn(cmd, "router".into())?);
            extra.extend(["--mode".to_string(), "client".into(), "--connect".into(), endpoint.clone()]);
        } else {
            extra.extend(["--listen".to_string(), endpoint.clone()]);
        }
        if exp.learning.needs_coordinator() {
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
            exe,
            config,
            checkpoints: run_dir.join("checkpoints"),
            logs,
            arena_extra: extra,
            starts: BTreeMap::new(),
            common,
            hung: Default::default(),
        };
        if own_router {
            // The arena connects as a client: the router must be up first.
            let address = std::net::SocketAddr::from(([127, 0, 0, 1], port));
            let deadline = std::time::Instant::now() + Duration::from_secs(20);
            while std::net::TcpStream::connect_timeout(&address, Duration::from_millis(50)).is_err() {
                if std::time::Instant::now() >= deadline {
                    bail!("the router did not listen on {address} within 20 s; see {}", system.logs.display());
                }
                std::thread::sleep(Duration::from_millis(5));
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
        let cmd = role_command(&self.exe, "arena", &self.config, &self.arena_extra, &log)?;
        self.arena = Some(spawn(cmd, "arena".into())?);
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
        let _ = tokio::time::timeout(Duration::from_secs(5), p.child.wait()).await;
        self.killed.push(p);
        Ok(())
    }

    /// Starts every robot's agent and the coordinator, if the experiment has one.
    pub fn start_learners(&mut self, exp: &Experiment) -> anyhow::Result<()> {
        for r in 0..exp.robots as RobotId {
            self.start_agent(r)?;
        }
        if exp.learning.needs_coordinator() {
            let mut extra = vec!["--coordinator".to_string(), "--connect".into(), self.endpoint.clone()];
            extra.extend(self.common.iter().cloned());
            let cmd = role_command(&self.exe, "agent", &self.config, &extra, &self.logs.join("coordinator.log"))?;
            self.coordinator = Some(spawn(cmd, "coordinator".into())?);
        }
        Ok(())
    }

    /// Waits until the arena accepts connections on `port` (so that clients
    /// connect at their first attempt instead of retrying a second later),
    /// failing if the arena exits or `timeout` passes.
    pub async fn wait_for_arena(&mut self, port: u16, timeout: Duration) -> anyhow::Result<()> {
        let address = std::net::SocketAddr::from(([127, 0, 0, 1], port));
        let deadline = Instant::now() + timeout;
        loop {
            if std::net::TcpStream::connect_timeout(&address, Duration::from_millis(50)).is_ok() {
                return Ok(());
            }
            if let Some(failure) = self.failed() {
                bail!("{failure}; see the logs in {}", self.logs.display());
            }
            if Instant::now() >= deadline {
                bail!(
                    "the arena did not listen on {address} within {timeout:?}; see the logs in {}",
                    self.logs.display()
                );
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    /// Starts (or restarts) robot `r`'s agent.
    pub fn start_agent(&mut self, r: RobotId) -> anyhow::Result<()> {
        let extra = vec![
            "--robot".to_string(),
            r.to_string(),
            "--connect".into(),
            self.endpoint.clone(),
            "--checkpoint-dir".into(),
            self.checkpoints.display().to_string(),
        ];
        let extra: Vec<String> = extra.into_iter().chain(self.common.iter().cloned()).collect();
        let log = self.log_for(&format!("agent-{r}"));
        let cmd = role_command(&self.exe, "agent", &self.config, &extra, &log)?;
        self.agents.insert(r, spawn(cmd, format!("agent {r}"))?);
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

    /// The first process that exited with a failure, if any.
    pub fn failed(&mut self) -> Option<String> {
        for p in self.all_mut() {
            if let Ok(Some(status)) = p.child.try_wait()
                && !status.success()
            {
                return Some(format!("{} exited with {status}", p.name));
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

/// Facts of a distributed run beyond its outcome (`summary.json`'s `extra`).
#[derive(Serialize)]
pub struct Extra {
    pub endpoint: String,
    /// Peak resident set of every process, kB.
    pub max_rss_kb: BTreeMap<String, u64>,
    pub exits: Vec<(String, String)>,
    pub completed: bool,
    pub timing: Timing,
}

/// When the run's landmarks reached the launcher, in seconds after it
/// started the processes: what separates start-up from learning.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Timing {
    /// The first `RoundStart`: every process is up, joined and ready.
    pub first_round_start: Option<f64>,
    /// `RunEnd`: learning is over (the a posteriori evaluation follows).
    pub run_end: f64,
    /// Sum over rounds of `RoundEnd` minus `RoundStart`: the time spent in
    /// control steps; the rest of the learning time is the round protocol
    /// (ready barrier, reports) between them.
    pub stepping: f64,
    /// Rounds whose start and end were both seen.
    pub rounds_timed: u64,
}

impl Timing {
    /// Wall-clock seconds of the learning phase: first round start to run end.
    pub fn learning_seconds(&self) -> f64 {
        self.run_end - self.first_round_start.unwrap_or(0.0)
    }
}

/// `swarm run` (distributed).
pub fn run_distributed(args: &RunArgs) -> anyhow::Result<()> {
    let (exp, plan, run, mut progress) = start_run(args)?;
    let (outcome, extra) =
        run_experiment_with_faults(&exp, run.path(), args.port, &plan, args.lease_ms, &mut progress)?;
    finish_run(&exp, &run, &outcome, &progress, "distributed", serde_json::to_value(extra)?)
}

/// Runs the learning phase of `exp` distributed (arena, agents and
/// coordinator as processes of this executable) and returns its outcome
/// without the a posteriori evaluation. `run_dir` must hold the run's
/// `experiment.toml`; the processes' logs go to `run_dir/logs`. `port`: the
/// arena router's loopback port (a free one when `None`).
pub fn run_experiment(
    exp: &Experiment,
    run_dir: &Path,
    port: Option<u16>,
    progress: &mut Progress,
) -> anyhow::Result<(RunOutcome, Extra)> {
    run_experiment_with_faults(exp, run_dir, port, &FaultPlan::default(), None, progress)
}

/// [`run_experiment`], carrying out a fault schedule with real SIGKILLs.
pub fn run_experiment_with_faults(
    exp: &Experiment,
    run_dir: &Path,
    port: Option<u16>,
    plan: &FaultPlan,
    lease_ms: Option<u64>,
    progress: &mut Progress,
) -> anyhow::Result<(RunOutcome, Extra)> {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
    runtime.block_on(drive(exp, run_dir, progress, port, plan, lease_ms))
}

/// The history a robot's checkpoint file holds (`None`: no checkpoint).
fn checkpoint_history(exp: &Experiment, dir: &Path, robot: RobotId) -> anyhow::Result<Option<AgentHistory>> {
    let path = agent::store::checkpoint_path(dir, robot);
    let Some(bytes) =
        agent::store::read_checkpoint(&path).with_context(|| format!("cannot read {}", path.display()))?
    else {
        return Ok(None);
    };
    let history = launch::outcome::checkpoint_history(exp, robot, &bytes)
        .with_context(|| format!("checkpoint {}", path.display()))?;
    Ok(Some(history))
}

/// Records when each round's message on `sub` arrives (seconds after
/// `origin`), into the map it returns, until the task is aborted.
fn clock_task(sub: net::Sub, origin: Instant) -> (tokio::task::JoinHandle<()>, Arc<Mutex<BTreeMap<u64, f64>>>) {
    let seen = Arc::new(Mutex::new(BTreeMap::new()));
    let map = seen.clone();
    let task = tokio::spawn(async move {
        while let Ok(m) = sub.recv(Duration::from_secs(3600)).await {
            let at = origin.elapsed().as_secs_f64();
            let round = match m.map(|m| m.message) {
                Some(Message::RoundStart(s)) => s.round,
                Some(Message::RoundEnd(e)) => e.round,
                _ => continue,
            };
            map.lock().expect("clock map").entry(round).or_insert(at);
        }
    });
    (task, seen)
}

/// The swarm's iteration as the launcher sees it: the least of the live,
/// answering agents' (a dead or hung one's progress stays where it stopped).
fn swarm_iteration(progress: &BTreeMap<RobotId, protocol::Progress>, system: &System) -> u32 {
    progress
        .iter()
        .filter(|(r, _)| system.agents.contains_key(r) && !system.hung.contains(r))
        .map(|(_, p)| p.iteration)
        .min()
        .unwrap_or(0)
}

async fn drive(
    exp: &Experiment,
    run_dir: &Path,
    progress: &mut Progress,
    port: Option<u16>,
    plan: &FaultPlan,
    lease_ms: Option<u64>,
) -> anyhow::Result<(RunOutcome, Extra)> {
    let port = match port {
        Some(p) => p,
        None => free_port()?,
    };
    let keys = KeySpace::new(&exp.name)?;
    let origin = Instant::now();
    let mut system = System::start(exp, run_dir, port, &[], plan.kills_arena(), lease_ms)?;
    system.wait_for_arena(port, Duration::from_secs(20)).await?;
    let zenoh = ZenohArgs { connect: vec![system.endpoint.clone()], connect_timeout_ms: 20_000, ..Default::default() };
    let bus = Bus::open(&zenoh, Mode::Client, keys.clone()).await.context("the launcher cannot reach the arena")?;
    let progress_sub = bus.subscribe(keys.all_progress()).await?;
    let history_sub = bus.subscribe(keys.all_history()).await?;
    let round_end_sub = bus.subscribe(keys.round_end()).await?;
    let run_end_sub = bus.subscribe(keys.run_end()).await?;
    let control = bus.publisher(keys.control(), Qos::Round).await?;
    let starts = clock_task(bus.subscribe(keys.round_start()).await?, origin);
    let ends = clock_task(bus.subscribe(keys.round_end()).await?, origin);
    // Everything the launcher listens to is in place: the run may begin.
    system.start_learners(exp)?;

    let steps = exp.arena.steps_per_round() as f64;
    let mut rounds = 0u64;
    let mut agent_progress: BTreeMap<RobotId, protocol::Progress> = BTreeMap::new();
    let mut histories: BTreeMap<(bool, RobotId), AgentHistory> = BTreeMap::new();
    let mut stop_sent = false;
    let mut arena_gone_at: Option<Instant> = None;
    let mut last_sample = Instant::now();
    let mut schedule = FaultSchedule::new(plan, Clock::Wall);
    let (run_end, run_end_at) = loop {
        // The fault schedule: kills when the swarm reaches their iteration,
        // restarts when their delay is over.
        let live_iteration = swarm_iteration(&agent_progress, &system);
        let when =
            |iteration| When { seconds: origin.elapsed().as_secs_f64(), iteration, round: rounds, unix_ms: unix_ms() };
        while let Some(k) = schedule.next_kill(live_iteration, |t| match t {
            Target::Arena => system.arena.is_some(),
            Target::Robot(r) => system.agents.contains_key(&r) && !system.hung.contains(&r),
        }) {
            match (k.hang, k.target) {
                (true, Target::Robot(r)) => {
                    system.hang(r)?;
                    progress.bar().println(format!("fault: hung {} at iteration {live_iteration}", k.target));
                }
                _ => {
                    system.kill(k.target).await?;
                    progress.bar().println(format!("fault: killed {} at iteration {live_iteration}", k.target));
                }
            }
            schedule.struck(&k, when(live_iteration));
        }
        for target in schedule.due_restarts(origin.elapsed().as_secs_f64()) {
            let checkpoint_iterations = match target {
                Target::Arena => {
                    system.start_arena_process()?;
                    arena_gone_at = None;
                    None
                }
                Target::Robot(r) => {
                    let held = checkpoint_history(exp, &system.checkpoints, r)?.map(|h| h.entries.len() as u32);
                    system.start_agent(r)?;
                    held
                }
            };
            progress.bar().println(format!("fault: restarted {target}"));
            schedule.restarted(target, checkpoint_iterations, when(live_iteration));
        }
        if let Some(failure) = system.failed() {
            let _ = control.send(&Message::Control(protocol::Control::Stop)).await;
            system.wait_all(Duration::from_secs(5)).await;
            bail!("{failure}; see the logs in {}", system.logs.display());
        }
        if progress.stopped() && !stop_sent {
            control.send(&Message::Control(protocol::Control::Stop)).await?;
            stop_sent = true;
        }
        // The arena exited cleanly but its end of run never arrived (the
        // launcher connected too late, or it was lost): do not wait forever.
        if let Some(Ok(Some(_))) = system.arena.as_mut().map(|a| a.child.try_wait()) {
            let since = *arena_gone_at.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_secs(2) {
                let _ = control.send(&Message::Control(protocol::Control::Stop)).await;
                system.wait_all(Duration::from_secs(5)).await;
                bail!(
                    "the arena exited before the launcher saw the end of the run; see the logs in {}",
                    system.logs.display()
                );
            }
        }
        while let Some(m) = round_end_sub.try_recv()? {
            if let Message::RoundEnd(e) = m.message {
                rounds = rounds.max(e.round + 1);
            }
        }
        while let Some(m) = progress_sub.try_recv()? {
            if let Message::Progress(p) = m.message {
                agent_progress.insert(p.robot, p);
            }
        }
        while let Some(m) = history_sub.try_recv()? {
            if let Message::History(h) = m.message {
                histories.insert((h.coordinator, h.robot), h);
            }
        }
        let iteration = swarm_iteration(&agent_progress, &system);
        let evaluations: u64 = agent_progress.values().map(|p| p.evaluations).sum();
        let best = agent_progress
            .values()
            .filter(|p| p.best_samples > 0)
            .max_by(|a, b| a.best_estimate.total_cmp(&b.best_estimate))
            .map(|p| (p.best_estimate, p.best_samples));
        progress.update(iteration as usize, evaluations, best, rounds as f64 * steps * exp.arena.step_seconds);
        if last_sample.elapsed() > Duration::from_millis(500) {
            system.sample_memory();
            last_sample = Instant::now();
        }
        // Wait for the run's end (20 ms at most), so its time is exact.
        if let Some(m) = run_end_sub.recv(Duration::from_millis(20)).await?
            && let Message::RunEnd(e) = m.message
        {
            break (e, origin.elapsed().as_secs_f64());
        }
    };
    // Hung agents say nothing more: they go now.
    for r in std::mem::take(&mut system.hung) {
        system.kill(Target::Robot(r)).await?;
    }
    // Every learner hands over its history after the run's end (those
    // killed and not restarted: their checkpoint holds what they did).
    let expected = system.agents.len() + usize::from(system.coordinator.is_some());
    let deadline = Instant::now() + Duration::from_secs(20);
    while histories.len() < expected && Instant::now() < deadline {
        if let Some(m) = history_sub.recv(Duration::from_millis(100)).await?
            && let Message::History(h) = m.message
        {
            histories.insert((h.coordinator, h.robot), h);
        }
    }
    system.sample_memory();
    let mut exits = system.wait_all(Duration::from_secs(10)).await;
    if let Some(mut router) = system.router.take() {
        let _ = router.child.start_kill();
        let _ = tokio::time::timeout(Duration::from_secs(5), router.child.wait()).await;
        exits.push(("router".into(), "stopped by the launcher".into()));
    }
    starts.0.abort();
    ends.0.abort();
    let starts = std::mem::take(&mut *starts.1.lock().expect("clock map"));
    let ends = std::mem::take(&mut *ends.1.lock().expect("clock map"));
    bus.close().await;
    // A learner that did not hand over its history (it died at the very
    // end) counts with its checkpoint, like a dead one; without a
    // coordinator's history there is nothing to report.
    let missing_coordinator = system.coordinator.is_some() && !histories.keys().any(|(c, _)| *c);
    if histories.is_empty() || missing_coordinator {
        bail!(
            "only {} of {expected} learners handed over their history; see the logs in {}",
            histories.len(),
            system.logs.display()
        );
    }
    if histories.len() < expected {
        progress.bar().println(format!(
            "only {} of {expected} learners handed over their history; the others count with their checkpoints",
            histories.len()
        ));
    }
    let mut dead = Vec::new();
    if !exp.learning.needs_coordinator() {
        for r in 0..exp.robots as RobotId {
            if !histories.contains_key(&(false, r))
                && let Some(h) = checkpoint_history(exp, &system.checkpoints, r)?
            {
                dead.push(h);
            }
        }
    }
    let histories: Vec<AgentHistory> = histories.into_values().collect();
    let seconds = simulated_seconds(exp, run_end.rounds);
    let outcome = assemble(&histories, &dead, run_end.rounds, seconds, schedule.into_events());
    if progress.stopped() {
        progress.bar().println("stopped on request: the results cover the iterations completed so far");
    }
    let timed: Vec<f64> = ends.iter().filter_map(|(r, end)| starts.get(r).map(|start| end - start)).collect();
    let timing = Timing {
        first_round_start: starts.values().copied().reduce(f64::min),
        run_end: run_end_at,
        stepping: timed.iter().sum(),
        rounds_timed: timed.len() as u64,
    };
    let extra = Extra {
        endpoint: system.endpoint.clone(),
        max_rss_kb: system.memory(),
        exits,
        completed: run_end.completed,
        timing,
    };
    Ok((outcome, extra))
}
