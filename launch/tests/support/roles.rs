//! The roles of a distributed run started one by one (what `swarm run` does,
//! with the library's [`Role`] arguments, but with the network options in
//! the test's hands), and a watcher that
//! listens to an experiment's keys like the launcher does.

use std::path::{Path, PathBuf};
use std::time::Duration;

use agent::optim::IterationRecord;
use engine::Experiment;
use engine::watch::RunWatch;
use net::{Bus, Mode, ZenohArgs};
use orchestra::system::Role;
use protocol::{AgentHistory, KeySpace, Message, RobotId, RoundReport, RunEnd};
use tokio::time::Instant;

use super::process::{Proc, swarm, tail};
use super::runs::write_experiment;

/// `tcp/127.0.0.1:<port>`.
pub fn loopback(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// The processes of one experiment: its arena, then its agents (and the
/// coordinator, last, when the experiment has one).
pub struct Roles {
    pub config: PathBuf,
    pub arena: Proc,
    pub learners: Vec<Proc>,
}

impl Roles {
    /// Starts `swarm arena` with `arena_net` (e.g. `--listen ENDPOINT`, or
    /// `--mode client --connect ENDPOINT`), then every agent connecting to
    /// `connect`. `agent_env` goes to the agents and the coordinator.
    pub fn start(
        exp: &Experiment,
        dir: &Path,
        arena_net: &[String],
        connect: &str,
        agent_env: &[(&str, &str)],
    ) -> Roles {
        let mut roles = Roles::start_arena(exp, dir, arena_net);
        roles.start_learners(exp, dir, connect, &[], agent_env);
        roles
    }

    /// Starts only the arena, with `arena_args` (network options, timeouts;
    /// the join timeout is 60 s unless given). The learners come with
    /// [`start_learners`](Self::start_learners).
    pub fn start_arena(exp: &Experiment, dir: &Path, arena_args: &[String]) -> Roles {
        let config = write_experiment(dir, exp);
        let mut cmd = swarm(Role::Arena.args(&config));
        cmd.args(arena_args);
        if !arena_args.iter().any(|a| a == "--join-timeout-ms") {
            cmd.args(["--join-timeout-ms", "60000"]);
        }
        if exp.learning.needs_coordinator() {
            cmd.arg("--coordinator");
        }
        let arena = Proc::spawn(format!("{} arena", exp.name), cmd, &dir.join(format!("{}-arena.log", exp.name)));
        Roles { config, arena, learners: Vec::new() }
    }

    /// The arena listening on loopback `port`, a watcher connected to it,
    /// then every learner (with `args` and `env`): the usual start of a
    /// multi-process test.
    pub async fn start_watched(
        exp: &Experiment,
        dir: &Path,
        port: u16,
        args: &[&str],
        env: &[(&str, &str)],
    ) -> (Roles, Watcher) {
        let endpoint = loopback(port);
        let mut roles = Roles::start_arena(exp, dir, &["--listen".into(), endpoint.clone()]);
        let watcher = Watcher::connect(&endpoint, &exp.name).await;
        roles.start_learners(exp, dir, &endpoint, args, env);
        (roles, watcher)
    }

    /// Starts robot `robot`'s agent alone (a late one), connecting to
    /// `connect`, with `args` added.
    pub fn start_agent(&mut self, exp: &Experiment, dir: &Path, connect: &str, robot: RobotId, args: &[&str]) {
        let mut cmd = swarm(Role::Agent(robot).args(&self.config));
        cmd.args(["--connect", connect]).args(args);
        let log = dir.join(format!("{}-agent-{robot}.log", exp.name));
        self.learners.push(Proc::spawn(format!("{} agent-{robot}", exp.name), cmd, &log));
    }

    /// Starts every agent (and the coordinator, if the experiment has one),
    /// connecting to `connect`, with `args` added and `env` set.
    pub fn start_learners(&mut self, exp: &Experiment, dir: &Path, connect: &str, args: &[&str], env: &[(&str, &str)]) {
        self.start_learners_of(exp, dir, connect, args, env, exp.robots);
    }

    /// [`start_learners`](Self::start_learners) for the first `robots` robots only.
    pub fn start_learners_of(
        &mut self,
        exp: &Experiment,
        dir: &Path,
        connect: &str,
        args: &[&str],
        env: &[(&str, &str)],
        robots: usize,
    ) {
        let mut roles: Vec<(String, Role)> =
            (0..robots as RobotId).map(|r| (format!("agent-{r}"), Role::Agent(r))).collect();
        if exp.learning.needs_coordinator() {
            roles.push(("coordinator".into(), Role::Coordinator));
        }
        for (name, role) in roles {
            let mut cmd = swarm(role.args(&self.config));
            cmd.args(["--connect", connect]).args(args);
            for (k, v) in env {
                cmd.env(k, v);
            }
            let log = dir.join(format!("{}-{name}.log", exp.name));
            self.learners.push(Proc::spawn(format!("{} {name}", exp.name), cmd, &log));
        }
    }

    /// Waits until `deadline` for every process to exit; panics unless all
    /// succeeded, with the end of every log.
    pub fn wait_success(&mut self, deadline: std::time::Instant) {
        let mut failures = Vec::new();
        for p in std::iter::once(&mut self.arena).chain(self.learners.iter_mut()) {
            match p.wait_until(deadline) {
                Ok(exit) if exit.status.success() => {}
                Ok(exit) => failures.push(format!("{} failed ({}):\n{}", p.name, exit.status, tail(&exit.log, 20))),
                Err(e) => failures.push(e),
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    }

    /// The end of every log, for failure messages.
    pub fn logs(&self) -> String {
        std::iter::once(&self.arena)
            .chain(&self.learners)
            .map(|p| format!("--- {}\n{}", p.name, tail(&p.log(), 15)))
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// What a [`Watcher`] heard of one experiment: the run as the launcher
/// watches it (`RunWatch`), and every round report.
#[derive(Debug, Default)]
pub struct Heard {
    /// Every round report, with the key it came on.
    pub reports: Vec<(String, RoundReport)>,
    /// Histories, the run's end, progress.
    pub watch: RunWatch,
    /// Messages seen under the prefix that belong to it (a sanity count).
    pub messages: u64,
}

impl Heard {
    /// The swarm's history from the learners' (the launcher's rule).
    pub fn swarm_history(&self) -> Vec<IterationRecord> {
        let histories: Vec<AgentHistory> = self.watch.histories.values().cloned().collect();
        agent::session::swarm_history(&histories)
    }

    /// Evaluations the robots ran for the optimiser.
    pub fn evaluations(&self) -> u64 {
        self.watch.history_evaluations()
    }

    /// The run's end, if it was heard.
    pub fn run_end(&self) -> Option<RunEnd> {
        self.watch.run_end
    }
}

/// A Zenoh client listening to one experiment's reports, run end and
/// histories (the launcher's view of a run).
pub struct Watcher {
    bus: Bus,
    all: net::Sub,
}

impl Watcher {
    /// Connects to `endpoint` (waiting up to 20 s for the router) and
    /// subscribes to `swarm/<experiment>/**`.
    pub async fn connect(endpoint: &str, experiment: &str) -> Watcher {
        let keys = KeySpace::new(experiment).unwrap_or_else(|e| panic!("{e}"));
        let args = ZenohArgs { connect: vec![endpoint.to_string()], connect_timeout_ms: 20_000, ..Default::default() };
        let bus = Bus::open(&args, Mode::Client, keys.clone()).await.unwrap_or_else(|e| panic!("watcher: {e}"));
        let all = bus.subscribe(keys.all()).await.unwrap_or_else(|e| panic!("watcher: {e}"));
        Watcher { bus, all }
    }

    /// Waits until some robot reports round `round` (the run is under way),
    /// or `deadline` passes (an error).
    pub async fn until_round(&self, round: u64, deadline: Instant) -> Result<(), String> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(format!("no report of round {round} before the deadline"));
            }
            let received = self.all.recv(left).await.map_err(|e| e.to_string())?;
            if let Some(net::Received { message: Message::Report(r), .. }) = received
                && r.round >= round
            {
                return Ok(());
            }
        }
    }

    /// Listens until `learners` histories have arrived after the run's end,
    /// or `deadline` passes (an error saying what was missing).
    pub async fn until_histories(self, learners: usize, deadline: Instant) -> Result<Heard, String> {
        let mut heard = Heard::default();
        let robot_of = |key: &str| self.bus.keys().robot_of(key);
        loop {
            if heard.watch.histories.len() >= learners && heard.watch.run_end.is_some() {
                break;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                self.bus.close().await;
                return Err(format!(
                    "after the deadline: run end {:?}, {} of {learners} histories, {} reports",
                    heard.watch.run_end,
                    heard.watch.histories.len(),
                    heard.reports.len()
                ));
            }
            let Some(m) = self.all.recv(left.min(Duration::from_millis(200))).await.map_err(|e| e.to_string())? else {
                continue;
            };
            heard.messages += 1;
            match m.message {
                Message::Report(r) => {
                    assert_eq!(robot_of(&m.key), Some(r.robot), "report of robot {} on key {}", r.robot, m.key);
                    heard.reports.push((m.key, r));
                }
                message => heard.watch.take(message),
            }
        }
        self.bus.close().await;
        Ok(heard)
    }
}

/// The robots whose report keys a process subscribed to, read from its log
/// when it ran with `zenoh::api::session=trace` (Zenoh traces every
/// `declare_subscriber(<key>)`).
pub fn report_subscriptions(log: &str, experiment: &str) -> Vec<RobotId> {
    let prefix = format!("swarm/{experiment}/robot/");
    let mut robots: Vec<RobotId> = log
        .lines()
        .filter(|l| l.contains("declare_subscriber(") && !l.contains("undeclare_subscriber("))
        .filter_map(|l| {
            let rest = &l[l.find(&prefix)? + prefix.len()..];
            let (id, tail) = rest.split_once('/')?;
            tail.starts_with("report").then(|| id.parse().ok()).flatten()
        })
        .collect();
    robots.sort_unstable();
    robots
}

/// Whether a process subscribed to a wildcard that covers other robots'
/// reports (`robot/*/report`, `robot/**`, `**`).
pub fn wildcard_report_subscription(log: &str, experiment: &str) -> Option<String> {
    let prefix = format!("swarm/{experiment}");
    log.lines().filter(|l| l.contains("declare_subscriber(") && !l.contains("undeclare_subscriber(")).find_map(|l| {
        let at = l.find(&prefix)?;
        let key: String = l[at..].chars().take_while(|c| !matches!(c, '`' | ')' | '"' | ' ')).collect();
        let rest = &key[prefix.len()..];
        let covers = rest.contains('*') && (rest.ends_with("/report") || rest.ends_with("**"));
        covers.then_some(key)
    })
}
