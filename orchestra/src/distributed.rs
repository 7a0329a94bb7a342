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
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, bail};
use engine::experiment::Experiment;
use engine::faults::{Clock, FaultPlan, FaultSchedule, Target, When, unix_ms};
use engine::outcome::{RunOutcome, assemble, simulated_seconds};
use net::{Bus, Mode, Qos, ZenohArgs};
use protocol::{AgentHistory, KeySpace, Learner, Message, RobotId};
use serde::Serialize;
use tokio::time::Instant;

use crate::run::{RunOptions, RunProgress, finish_run, start_run};
use crate::secure::{Credentials, Neighbours, Subject};
use crate::system::System;
use crate::system::free_port;
use crate::transport::{Link, Transport};
use engine::shutdown::Shutdown;
use engine::watch::RunWatch;

/// Facts of a distributed run beyond its outcome (`summary.json`'s `extra`).
#[derive(Serialize)]
pub struct RunFacts {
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
    /// The timing of a run from when each round started and ended (by
    /// round) and when the run ended.
    pub fn of(starts: &BTreeMap<u64, f64>, ends: &BTreeMap<u64, f64>, run_end: f64) -> Timing {
        let timed: Vec<f64> = ends.iter().filter_map(|(r, end)| starts.get(r).map(|start| end - start)).collect();
        Timing {
            first_round_start: starts.values().copied().reduce(f64::min),
            run_end,
            stepping: timed.iter().sum(),
            rounds_timed: timed.len() as u64,
        }
    }

    /// Wall-clock seconds of the learning phase: first round start to run end.
    pub fn learning_seconds(&self) -> f64 {
        self.run_end - self.first_round_start.unwrap_or(0.0)
    }
}

/// `swarm run` (distributed).
pub fn run(args: &RunOptions) -> anyhow::Result<()> {
    if args.secure && args.view.is_some() {
        anyhow::bail!("--view cannot watch a --secure run yet: the viewer has no certificate; run without one of them");
    }
    let (exp, plan, run, mut progress) = start_run(args)?;
    let port = match args.port {
        Some(p) => p,
        None => free_port()?,
    };
    let tls = if args.secure {
        let tls = crate::secure::make_credentials(&run.path().join("certs"), exp.robots, &[])?;
        // Faults change the ring during the run: any robot may become a neighbour.
        let neighbours = if plan.is_empty() { Neighbours::Ring } else { Neighbours::Any };
        crate::secure::write_access_control(&tls, &exp, neighbours)?;
        Some(tls)
    } else {
        None
    };
    let transport = args.transport.resolve(tls.is_some())?;
    let _viewer = match &args.view {
        Some(listen) => Some(Viewer::start(&exp, run.path(), &transport.link(port, false), listen, &progress)?),
        None => None,
    };
    let launch = Launch {
        port: Some(port),
        plan,
        lease_ms: args.experiment.lease_ms,
        shutdown: Shutdown::on_ctrl_c(),
        tls,
        transport,
    };
    let (outcome, extra) = run_experiment(&exp, run.path(), &mut progress, &launch)?;
    finish_run(&exp, &run, &outcome, &progress, "distributed", serde_json::to_value(extra)?)
}

/// `swarm view` beside a run (`swarm run --view`), stopped with it.
struct Viewer {
    child: std::process::Child,
}

/// How long the viewer gets to say where it serves.
const VIEWER_STARTS: Duration = Duration::from_secs(10);

impl Viewer {
    /// Starts `swarm view` on `listen` for the run whose router is at
    /// `link` and prints its address; its output goes to `logs/viewer.log`.
    fn start(
        exp: &Experiment,
        run_dir: &Path,
        link: &Link,
        listen: &str,
        progress: &RunProgress,
    ) -> anyhow::Result<Viewer> {
        let logs = run_dir.join("logs");
        std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
        let log_path = logs.join("viewer.log");
        let log = std::fs::File::create(&log_path).with_context(|| format!("cannot create {}", log_path.display()))?;
        let exe = std::env::current_exe().context("cannot find the swarm executable")?;
        let mut command = std::process::Command::new(exe);
        command
            .args(["view", "--connect", &link.endpoint, "--experiment", &exp.name, "--listen", listen])
            .arg("--config")
            .arg(run_dir.join("experiment.toml"))
            .stdin(std::process::Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        // Its own process group, like the roles: a Ctrl-C reaches the launcher only.
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let mut viewer = Viewer { child: command.spawn().context("cannot start the viewer")? };
        let deadline = std::time::Instant::now() + VIEWER_STARTS;
        loop {
            let text = std::fs::read_to_string(&log_path).unwrap_or_default();
            if let Some(url) = text.lines().find_map(|l| l.strip_prefix("viewer: http://")) {
                progress.bar().suspend(|| println!("viewer:       http://{url}"));
                return Ok(viewer);
            }
            if viewer.child.try_wait()?.is_some() || std::time::Instant::now() > deadline {
                bail!("the viewer did not start on {listen}: {}", text.trim());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// How a distributed run is launched, besides its experiment.
#[derive(Clone, Debug, Default)]
pub struct Launch {
    /// The arena router's loopback port (a free one when `None`).
    pub port: Option<u16>,
    /// The faults to carry out, with real SIGKILLs and restarts.
    pub plan: FaultPlan,
    /// Zenoh lease of every process, ms (zenoh's when `None`).
    pub lease_ms: Option<u64>,
    /// Asked for, the run stops cleanly (the results cover what it did).
    pub shutdown: Shutdown,
    /// Secures the run (TLS with mutual authentication, each role with its
    /// certificate, the router with its access control) when given.
    pub tls: Option<Credentials>,
    /// The Zenoh link between the processes (`auto`: the fastest correct
    /// one, `crate::transport`).
    pub transport: Transport,
}

/// Runs the learning phase of `exp` distributed (arena, agents and
/// coordinator as processes of this executable) and returns its outcome
/// without the a posteriori evaluation. `run_dir` must hold the run's
/// `experiment.toml`; the processes' logs go to `run_dir/logs`.
pub fn run_experiment(
    exp: &Experiment,
    run_dir: &Path,
    progress: &mut RunProgress,
    launch: &Launch,
) -> anyhow::Result<(RunOutcome, RunFacts)> {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
    runtime.block_on(drive(exp, run_dir, progress, launch))
}

/// The history a robot's checkpoint file holds (`None`: no checkpoint).
pub(crate) fn checkpoint_history(exp: &Experiment, dir: &Path, robot: RobotId) -> anyhow::Result<Option<AgentHistory>> {
    let path = agent::store::checkpoint_path(dir, robot);
    let Some(bytes) =
        agent::store::read_checkpoint(&path).with_context(|| format!("cannot read {}", path.display()))?
    else {
        return Ok(None);
    };
    let history = engine::outcome::checkpoint_history(exp, robot, &bytes)
        .with_context(|| format!("checkpoint {}", path.display()))?;
    Ok(Some(history))
}

/// How long the launcher waits for the arena to listen.
const ARENA_LISTENS: Duration = Duration::from_secs(20);
/// How long the launcher's own Zenoh session tries to reach the arena, ms.
const CONNECT_TIMEOUT_MS: u64 = 20_000;
/// How long the processes get to exit after a stop on failure.
const STOP_GRACE: Duration = Duration::from_secs(5);
/// How long after a clean arena exit the launcher waits for its RunEnd.
const RUN_END_GRACE: Duration = Duration::from_secs(2);
/// How often every process's memory is sampled.
const MEMORY_SAMPLE: Duration = Duration::from_millis(500);
/// The longest the watch loop waits for a RunEnd between its chores (so
/// the end's time is exact to this).
const TICK: Duration = Duration::from_millis(20);
/// How long the learners get to hand over their histories after RunEnd.
const HISTORIES_WAIT: Duration = Duration::from_secs(20);
/// How long the processes get to exit at the end of a run.
const EXIT_GRACE: Duration = Duration::from_secs(10);

/// When each round's start or end reached the launcher (seconds after it
/// started the processes), recorded in zenoh's receive thread.
#[derive(Clone, Default)]
struct RoundClock(Arc<Mutex<BTreeMap<u64, f64>>>);

impl RoundClock {
    async fn record(bus: &Bus, key: String, origin: Instant) -> anyhow::Result<(RoundClock, net::CallbackSub)> {
        let clock = RoundClock::default();
        let map = clock.0.clone();
        let sub = bus
            .subscribe_with(key, move |received| {
                let at = origin.elapsed().as_secs_f64();
                let round = match received.message {
                    Message::RoundStart(s) => s.round,
                    Message::RoundEnd(e) => e.round,
                    _ => return,
                };
                map.lock().expect("clock map").entry(round).or_insert(at);
            })
            .await?;
        Ok((clock, sub))
    }

    fn take(&self) -> BTreeMap<u64, f64> {
        std::mem::take(&mut *self.0.lock().expect("clock map"))
    }
}

/// The swarm's iteration as the launcher sees it: the least of the live,
/// answering agents' (a dead or hung one's progress stays where it stopped).
fn swarm_iteration(watch: &RunWatch, system: &System) -> u32 {
    watch.iteration(|r| system.agents.contains_key(&r) && !system.hung.contains(&r))
}

/// The launcher while a distributed run goes on: the processes, the fault
/// schedule and what it heard of the run.
struct Launcher<'a> {
    exp: &'a Experiment,
    system: System,
    schedule: FaultSchedule,
    origin: Instant,
    control: net::Pub,
    progress_sub: net::Sub,
    history_sub: net::Sub,
    round_end_sub: net::Sub,
    /// Rounds ended, progress and histories.
    watch: RunWatch,
    arena_gone_at: Option<Instant>,
}

impl Launcher<'_> {
    fn when(&self, iteration: u32) -> When {
        When { seconds: self.origin.elapsed().as_secs_f64(), iteration, round: self.watch.rounds, unix_ms: unix_ms() }
    }

    /// Carries out the kills due at the swarm's iteration and the restarts
    /// whose delay is over.
    async fn faults(&mut self, progress: &RunProgress) -> anyhow::Result<()> {
        let iteration = swarm_iteration(&self.watch, &self.system);
        loop {
            let system = &self.system;
            let Some(k) = self.schedule.next_kill(iteration, |t| match t {
                Target::Arena => system.arena.is_some(),
                Target::Robot(r) => system.agents.contains_key(&r) && !system.hung.contains(&r),
            }) else {
                break;
            };
            match (k.hang, k.target) {
                (true, Target::Robot(r)) => {
                    self.system.hang(r)?;
                    progress.bar().println(format!("fault: hung {} at iteration {iteration}", k.target));
                }
                _ => {
                    self.system.kill(k.target).await?;
                    progress.bar().println(format!("fault: killed {} at iteration {iteration}", k.target));
                }
            }
            self.schedule.struck(&k, self.when(iteration));
        }
        for target in self.schedule.due_restarts(self.origin.elapsed().as_secs_f64()) {
            let checkpoint_iterations = match target {
                Target::Arena => {
                    self.system.start_arena_process()?;
                    self.arena_gone_at = None;
                    None
                }
                Target::Robot(r) => {
                    let held = checkpoint_history(self.exp, &self.system.checkpoints, r)?;
                    self.system.start_agent(r)?;
                    held.map(|h| h.completed() as u32)
                }
            };
            progress.bar().println(format!("fault: restarted {target}"));
            self.schedule.restarted(target, checkpoint_iterations, self.when(iteration));
        }
        Ok(())
    }

    /// Fails (after stopping everything) when a process failed, or when the
    /// arena exited cleanly but its end of run never arrived (the launcher
    /// connected too late, or it was lost): nothing is waited for forever.
    async fn check_health(&mut self) -> anyhow::Result<()> {
        let failure = match self.system.failed() {
            Some(failure) => Some(failure),
            None => match self.system.arena.as_mut().map(|a| a.child.try_wait()) {
                Some(Ok(Some(_))) => {
                    let since = *self.arena_gone_at.get_or_insert_with(Instant::now);
                    (since.elapsed() > RUN_END_GRACE)
                        .then(|| "the arena exited before the launcher saw the end of the run".to_string())
                }
                _ => None,
            },
        };
        if let Some(failure) = failure {
            let _ = self.control.send(&Message::Control(protocol::Control::Stop)).await;
            self.system.wait_all(STOP_GRACE).await;
            bail!("{failure}; see the logs in {}", self.system.logs.display());
        }
        Ok(())
    }

    /// Takes in the round ends, progress and histories queued.
    fn take_in(&mut self) -> anyhow::Result<()> {
        for sub in [&self.round_end_sub, &self.progress_sub, &self.history_sub] {
            while let Some(m) = sub.try_recv()? {
                self.watch.take(m.message);
            }
        }
        Ok(())
    }

    /// Shows the swarm's progress as its agents report it.
    fn show(&self, progress: &mut RunProgress) {
        let iteration = swarm_iteration(&self.watch, &self.system);
        let seconds = simulated_seconds(self.exp, self.watch.rounds);
        progress.update(iteration as usize, self.watch.evaluations(), self.watch.best(), seconds);
    }

    /// After the run's end: every learner hands over its history (those
    /// killed and not restarted count with their checkpoint); a learner
    /// that did not (it died at the very end) counts with its checkpoint,
    /// like a dead one. Without a coordinator's history there is nothing
    /// to report.
    async fn histories(&mut self, progress: &RunProgress) -> anyhow::Result<(Vec<AgentHistory>, Vec<AgentHistory>)> {
        // Hung agents say nothing more: they go now.
        for r in std::mem::take(&mut self.system.hung) {
            self.system.kill(Target::Robot(r)).await?;
        }
        let expected = self.system.agents.len() + usize::from(self.system.coordinator.is_some());
        let deadline = Instant::now() + HISTORIES_WAIT;
        while self.watch.histories.len() < expected && Instant::now() < deadline {
            if let Some(m) = self.history_sub.recv(Duration::from_millis(100)).await?
                && let Message::History(h) = m.message
            {
                self.watch.histories.insert(h.learner, h);
            }
        }
        let handed = self.watch.histories.len();
        let missing_coordinator =
            self.system.coordinator.is_some() && !self.watch.histories.contains_key(&Learner::Coordinator);
        if handed == 0 || missing_coordinator {
            bail!(
                "only {handed} of {expected} learners handed over their history; see the logs in {}",
                self.system.logs.display()
            );
        }
        if handed < expected {
            progress.bar().println(format!(
                "only {handed} of {expected} learners handed over their history; the others count with their checkpoints"
            ));
        }
        let mut dead = Vec::new();
        if !self.exp.learning.needs_coordinator() {
            for r in 0..self.exp.robots as RobotId {
                if !self.watch.histories.contains_key(&Learner::Robot(r))
                    && let Some(h) = checkpoint_history(self.exp, &self.system.checkpoints, r)?
                {
                    dead.push(h);
                }
            }
        }
        Ok((std::mem::take(&mut self.watch.histories).into_values().collect(), dead))
    }

    /// Lets every process exit (the router last).
    async fn stop(&mut self) -> Vec<(String, String)> {
        self.system.sample_memory();
        let mut exits = self.system.wait_all(EXIT_GRACE).await;
        if let Some(mut router) = self.system.router.take() {
            let _ = router.child.start_kill();
            let _ = tokio::time::timeout(STOP_GRACE, router.child.wait()).await;
            exits.push(("router".into(), "stopped by the launcher".into()));
        }
        exits
    }
}

async fn drive(
    exp: &Experiment,
    run_dir: &Path,
    progress: &mut RunProgress,
    launch: &Launch,
) -> anyhow::Result<(RunOutcome, RunFacts)> {
    let Launch { port, plan, lease_ms, shutdown, tls, transport } = launch;
    let tls = tls.as_ref();
    let port = match *port {
        Some(p) => p,
        None => free_port()?,
    };
    let link = transport.resolve(tls.is_some())?.link(port, tls.is_some());
    let keys = KeySpace::new(&exp.name)?;
    let origin = Instant::now();
    let exe = std::env::current_exe().context("cannot find the swarm executable")?;
    let mut system = System::start(&exe, exp, run_dir, &link, &[], plan.kills_arena(), *lease_ms, tls)?;
    system.wait_for_arena(ARENA_LISTENS).await?;
    let mut zenoh = ZenohArgs {
        connect: vec![system.endpoint.clone()],
        connect_timeout_ms: CONNECT_TIMEOUT_MS,
        low_latency: link.transport.low_latency(),
        ..Default::default()
    };
    if let Some(tls) = tls {
        zenoh.tls_ca = Some(tls.ca());
        zenoh.tls_cert = Some(tls.cert(Subject::Launcher));
        zenoh.tls_key = Some(tls.key(Subject::Launcher));
    }
    let bus = Bus::open(&zenoh, Mode::Client, keys.clone()).await.context("the launcher cannot reach the arena")?;
    let run_end_sub = bus.subscribe(keys.run_end()).await?;
    let (starts, _starts_sub) = RoundClock::record(&bus, keys.round_start(), origin).await?;
    let (ends, _ends_sub) = RoundClock::record(&bus, keys.round_end(), origin).await?;
    let mut launcher = Launcher {
        exp,
        schedule: FaultSchedule::new(plan, Clock::Wall),
        origin,
        control: bus.publisher(keys.control(), Qos::Round).await?,
        progress_sub: bus.subscribe(keys.all_progress()).await?,
        history_sub: bus.subscribe(keys.all_history()).await?,
        round_end_sub: bus.subscribe(keys.round_end()).await?,
        watch: RunWatch::default(),
        arena_gone_at: None,
        system,
    };
    // Everything the launcher listens to is in place: the run may begin.
    launcher.system.start_learners(exp)?;
    let mut stop_sent = false;
    let mut last_sample = Instant::now();
    let (run_end, run_end_at) = loop {
        launcher.faults(progress).await?;
        launcher.check_health().await?;
        if shutdown.requested() && !stop_sent {
            launcher.control.send(&Message::Control(protocol::Control::Stop)).await?;
            stop_sent = true;
        }
        launcher.take_in()?;
        launcher.show(progress);
        if last_sample.elapsed() > MEMORY_SAMPLE {
            launcher.system.sample_memory();
            last_sample = Instant::now();
        }
        if let Some(m) = run_end_sub.recv(TICK).await?
            && let Message::RunEnd(e) = m.message
        {
            break (e, origin.elapsed().as_secs_f64());
        }
    };
    let (histories, dead) = launcher.histories(progress).await?;
    let exits = launcher.stop().await;
    let (starts, ends) = (starts.take(), ends.take());
    let Launcher { schedule, system, .. } = launcher;
    bus.close().await;
    link.clean_up();
    let seconds = simulated_seconds(exp, run_end.rounds);
    let outcome = assemble(&histories, &dead, run_end.rounds, seconds, schedule.into_events());
    if shutdown.requested() {
        progress.bar().println("stopped on request: the results cover the iterations completed so far");
    }
    let timing = Timing::of(&starts, &ends, run_end_at);
    let extra = RunFacts {
        endpoint: system.endpoint.clone(),
        max_rss_kb: system.memory(),
        exits,
        completed: run_end.completed,
        timing,
    };
    Ok((outcome, extra))
}
