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
use std::time::Duration;

use agent::session::swarm_history;
use anyhow::{Context, bail};
use launch::engine::RunOutcome;
use launch::experiment::Experiment;
use launch::rundir::RunDir;
use net::{Bus, Mode, Qos, ZenohArgs};
use protocol::{AgentHistory, KeySpace, Message, RobotId};
use serde::Serialize;
use tokio::process::{Child, Command};
use tokio::time::Instant;

use crate::run::{Progress, RunArgs, finish_run, load, out_dir, stop_flag};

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
    let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
        return 0;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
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
    Ok(cmd)
}

pub fn spawn(mut cmd: Command, name: String) -> anyhow::Result<Spawned> {
    let child = cmd.spawn().with_context(|| format!("cannot start {name}"))?;
    let pid = child.id().unwrap_or(0);
    Ok(Spawned { name, child, pid, max_rss_kb: 0 })
}

/// The processes of a distributed run.
pub struct System {
    pub arena: Spawned,
    pub agents: BTreeMap<RobotId, Spawned>,
    pub coordinator: Option<Spawned>,
    pub endpoint: String,
    pub exe: PathBuf,
    pub config: PathBuf,
    pub logs: PathBuf,
}

impl System {
    /// Starts the arena, then every agent and the coordinator.
    pub fn start(exp: &Experiment, run_dir: &Path, port: u16, arena_extra: &[String]) -> anyhow::Result<System> {
        let exe = std::env::current_exe().context("cannot find the swarm executable")?;
        let config = run_dir.join("experiment.toml");
        let logs = run_dir.join("logs");
        std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut extra = vec!["--listen".to_string(), endpoint.clone()];
        if exp.learning.needs_coordinator() {
            extra.push("--coordinator".into());
        }
        extra.extend(arena_extra.iter().cloned());
        let arena = spawn(role_command(&exe, "arena", &config, &extra, &logs.join("arena.log"))?, "arena".into())?;
        let mut system =
            System { arena, agents: BTreeMap::new(), coordinator: None, endpoint, exe, config, logs };
        for r in 0..exp.robots as RobotId {
            system.start_agent(r)?;
        }
        if exp.learning.needs_coordinator() {
            let extra = vec!["--coordinator".to_string(), "--connect".into(), system.endpoint.clone()];
            let cmd = role_command(&system.exe, "agent", &system.config, &extra, &system.logs.join("coordinator.log"))?;
            system.coordinator = Some(spawn(cmd, "coordinator".into())?);
        }
        Ok(system)
    }

    /// Starts (or restarts) robot `r`'s agent.
    pub fn start_agent(&mut self, r: RobotId) -> anyhow::Result<()> {
        let extra = vec!["--robot".to_string(), r.to_string(), "--connect".into(), self.endpoint.clone()];
        let log = self.logs.join(format!("agent-{r}.log"));
        let cmd = role_command(&self.exe, "agent", &self.config, &extra, &log)?;
        self.agents.insert(r, spawn(cmd, format!("agent {r}"))?);
        Ok(())
    }

    fn all_mut(&mut self) -> impl Iterator<Item = &mut Spawned> {
        std::iter::once(&mut self.arena).chain(self.agents.values_mut()).chain(self.coordinator.iter_mut())
    }

    /// Samples every process's memory.
    pub fn sample_memory(&mut self) {
        for p in self.all_mut() {
            p.max_rss_kb = p.max_rss_kb.max(rss_kb(p.pid));
        }
    }

    /// The first process that exited with a failure, if any.
    pub fn failed(&mut self) -> Option<String> {
        for p in self.all_mut() {
            if let Ok(Some(status)) = p.child.try_wait() {
                if !status.success() {
                    return Some(format!("{} exited with {status}", p.name));
                }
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
        std::iter::once(&self.arena)
            .chain(self.agents.values())
            .chain(self.coordinator.iter())
            .map(|p| (p.name.clone(), p.max_rss_kb))
            .collect()
    }
}

#[derive(Serialize)]
struct Extra {
    endpoint: String,
    max_rss_kb: BTreeMap<String, u64>,
    exits: Vec<(String, String)>,
    completed: bool,
}

/// `swarm run` (distributed).
pub fn run_distributed(args: &RunArgs) -> anyhow::Result<()> {
    let exp = load(args)?;
    let dir = out_dir(args, &exp);
    let run = RunDir::create(&dir).with_context(|| format!("cannot use run directory {}", dir.display()))?;
    run.write("experiment.toml", exp.to_toml().as_bytes())?;
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
    let mut progress = Progress::new(&exp, args.quiet, stop_flag());
    let (outcome, extra) = runtime.block_on(drive(&exp, run.path(), &mut progress, args))?;
    finish_run(&exp, &run, &outcome, &progress, "distributed", serde_json::to_value(extra)?)
}

async fn drive(
    exp: &Experiment,
    run_dir: &Path,
    progress: &mut Progress,
    args: &RunArgs,
) -> anyhow::Result<(RunOutcome, Extra)> {
    let port = match args.port {
        Some(p) => p,
        None => free_port()?,
    };
    let keys = KeySpace::new(&exp.name)?;
    let mut system = System::start(exp, run_dir, port, &[])?;
    let zenoh = ZenohArgs { connect: vec![system.endpoint.clone()], connect_timeout_ms: 20_000, ..Default::default() };
    let bus = Bus::open(&zenoh, Mode::Client, keys.clone()).await.context("the launcher cannot reach the arena")?;
    let progress_sub = bus.subscribe(keys.all_progress()).await?;
    let history_sub = bus.subscribe(format!("{}/history/**", keys.prefix())).await?;
    let round_end_sub = bus.subscribe(keys.round_end()).await?;
    let run_end_sub = bus.subscribe(keys.run_end()).await?;
    let control = bus.publisher(keys.control(), Qos::Round).await?;

    let steps = exp.arena.steps_per_round() as f64;
    let mut rounds = 0u64;
    let mut agent_progress: BTreeMap<RobotId, protocol::Progress> = BTreeMap::new();
    let mut histories: BTreeMap<(bool, RobotId), AgentHistory> = BTreeMap::new();
    let mut stop_sent = false;
    let mut last_sample = Instant::now();
    let run_end = loop {
        if let Some(m) = run_end_sub.try_recv()? {
            if let Message::RunEnd(e) = m.message {
                break e;
            }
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
        let iteration = agent_progress.values().map(|p| p.iteration).min().unwrap_or(0);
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
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    // Every learner hands over its history after the run's end.
    let expected = system.agents.len() + usize::from(system.coordinator.is_some());
    let deadline = Instant::now() + Duration::from_secs(20);
    while histories.len() < expected && Instant::now() < deadline {
        if let Some(m) = history_sub.recv(Duration::from_millis(100)).await? {
            if let Message::History(h) = m.message {
                histories.insert((h.coordinator, h.robot), h);
            }
        }
    }
    system.sample_memory();
    let exits = system.wait_all(Duration::from_secs(10)).await;
    bus.close().await;
    if histories.len() < expected {
        bail!(
            "only {} of {expected} learners handed over their history; see the logs in {}",
            histories.len(),
            system.logs.display()
        );
    }
    let histories: Vec<AgentHistory> = histories.into_values().collect();
    let history = swarm_history(&histories);
    let evaluations = histories.iter().filter(|h| !h.coordinator).map(|h| h.evaluations).sum();
    let fillers = histories
        .iter()
        .flat_map(|h| {
            h.fillers.iter().map(move |f| {
                (h.robot, agent::session::FillerEvaluation { round: f.round, candidate: f.candidate, fitness: f.fitness })
            })
        })
        .collect();
    let outcome = RunOutcome {
        history,
        rounds: run_end.rounds,
        evaluations,
        fillers,
        simulated_seconds: run_end.rounds as f64 * steps * exp.arena.step_seconds,
    };
    if progress.stopped() {
        progress.bar().println("stopped on request: the results cover the iterations completed so far");
    }
    let extra = Extra { endpoint: system.endpoint.clone(), max_rss_kb: system.memory(), exits, completed: run_end.completed };
    Ok((outcome, extra))
}
