//! The arena process: a thin shell that moves messages between Zenoh and an
//! [`ArenaSession`]. It is the only module of this crate that touches the
//! network or the clock; the round protocol it plays is in
//! `docs/protocol.md`.
//!
//! The `arena` binary and `swarm arena` both call [`main`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::Duration;

use fitness::{MetricConfig, MetricKind, Scope};
use net::{Bus, Liveliness, Mode, Pub, Qos, ZenohArgs};
use protocol::{KeySpace, Message, RobotId, RunEnd, WheelCommand};
use serde::Deserialize;
use tokio::time::Instant;

use crate::membership::Membership;
use crate::session::{ArenaConfig, ArenaSession, Pacing};

/// Command line of the arena process.
#[derive(clap::Args, Debug, Clone)]
pub struct ArenaArgs {
    /// The experiment file (the launcher writes the run's experiment.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Expect a coordinator (centralised algorithms, homogeneous teams): the
    /// run ends when its assignment says the swarm is done.
    #[arg(long)]
    pub coordinator: bool,
    /// Override the experiment's pacing.
    #[arg(long, value_enum)]
    pub pacing: Option<PacingArg>,
    /// How long a step waits for a robot's command before the robot is
    /// treated as gone for the rest of the round, ms.
    #[arg(long, default_value_t = 2_000)]
    pub command_timeout_ms: u64,
    /// How long the arena waits for every robot's agent to appear at start, ms.
    #[arg(long, default_value_t = 60_000)]
    pub join_timeout_ms: u64,
    /// How long a round waits for the live agents' Ready (and the run for
    /// reports and assignments) before going on without the silent ones, ms.
    #[arg(long, default_value_t = 10_000)]
    pub round_timeout_ms: u64,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PacingArg {
    Lockstep,
    RealTime,
}

/// The parts of an experiment file the arena reads (the rest is the agents').
#[derive(Deserialize, Debug)]
#[serde(rename_all = "kebab-case")]
struct ArenaView {
    arena: ArenaConfig,
    learning: LearningView,
}

#[derive(Deserialize, Debug)]
#[serde(rename_all = "kebab-case")]
struct LearningView {
    metric: MetricKind,
    #[serde(default)]
    metric_config: MetricConfig,
}

/// Why the arena stopped.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Config(#[from] net::ConfigError),
    #[error(transparent)]
    Net(#[from] net::NetError),
    #[error(transparent)]
    Arena(#[from] crate::ArenaError),
    #[error(transparent)]
    Metric(#[from] fitness::MetricError),
    #[error("every agent is gone, and none came back within {ms} ms")]
    AllGone { ms: u64 },
    #[error("only {seen} of {expected} agents appeared within {ms} ms")]
    JoinTimeout { seen: usize, expected: usize, ms: u64 },
}

/// Runs the arena until the run ends. Returns the rounds played.
pub async fn serve(args: ArenaArgs) -> Result<u64, NodeError> {
    let config: net::RoleConfig<ArenaView> = net::read_role_config(&args.config)?;
    let (keys, seed, robots, mut view) = (config.keys, config.seed, config.robots, config.part);
    if let Some(p) = args.pacing {
        view.arena.pacing = match p {
            PacingArg::Lockstep => Pacing::Lockstep,
            PacingArg::RealTime => Pacing::RealTime,
        };
    }
    let global = match view.learning.metric.scope() {
        Scope::Global => Some(view.learning.metric.build_global(&view.learning.metric_config)?),
        Scope::Local => None,
    };
    let mut session = ArenaSession::new(&view.arena, robots, seed, global)?;
    let bus = Bus::open(&args.zenoh, Mode::Router, keys.clone()).await?;
    let node = Node::declare(&bus, robots).await?;
    let _token = bus.token(keys.alive_arena()).await?;
    tracing::info!(experiment = %keys.prefix(), robots, "arena up");
    let rounds = node.run(&mut session, &args, robots, view.arena.pacing).await;
    bus.close().await;
    rounds
}

/// Subscriptions and publishers of the arena.
struct Node {
    keys: KeySpace,
    ready: net::Sub,
    commands: net::Sub,
    assignments: net::Sub,
    control: net::Sub,
    live: net::LiveWatch,
    round_start: Pub,
    round_end: Pub,
    run_end: Pub,
    readings: Vec<Pub>,
}

/// What the arena knows about the agents between rounds.
#[derive(Default)]
struct Agents {
    /// Liveliness, Ready messages and the ring changes they lead to.
    membership: Membership,
    /// Done flags of the coordinator's assignments, by round.
    assignment_done: BTreeMap<u64, bool>,
    stop: bool,
}

impl Node {
    async fn declare(bus: &Bus, robots: usize) -> Result<Node, NodeError> {
        let keys = bus.keys().clone();
        let mut readings = Vec::with_capacity(robots);
        for r in 0..robots {
            readings.push(bus.publisher(keys.reading(r as RobotId), Qos::Step).await?);
        }
        Ok(Node {
            ready: bus.subscribe(keys.all_ready()).await?,
            commands: bus.subscribe(keys.all_commands()).await?,
            assignments: bus.subscribe(keys.assign()).await?,
            control: bus.subscribe(keys.control()).await?,
            live: bus.watch(keys.all_alive_robots()).await?,
            round_start: bus.publisher(keys.round_start(), Qos::Round).await?,
            round_end: bus.publisher(keys.round_end(), Qos::Round).await?,
            run_end: bus.publisher(keys.run_end(), Qos::Round).await?,
            readings,
            keys,
        })
    }

    fn take_liveliness(&self, agents: &mut Agents, change: Liveliness) {
        match change {
            Liveliness::Alive(k) => {
                if let Some(r) = self.keys.robot_of(&k) {
                    tracing::info!(robot = r, "agent up");
                    agents.membership.appeared(r);
                }
            }
            Liveliness::Gone(k) => {
                if let Some(r) = self.keys.robot_of(&k) {
                    tracing::warn!(robot = r, "agent gone");
                    agents.membership.gone(r);
                }
            }
        }
    }

    /// Takes in everything queued on the round-level keys.
    fn drain(&self, agents: &mut Agents) -> Result<(), NodeError> {
        while let Some(change) = self.live.try_next()? {
            self.take_liveliness(agents, change);
        }
        while let Some(m) = self.ready.try_recv()? {
            if let Message::Ready(r) = m.message {
                agents.membership.ready(r);
            }
        }
        while let Some(m) = self.assignments.try_recv()? {
            if let Message::Assignment(a) = m.message {
                agents.assignment_done.insert(a.round, a.done);
            }
        }
        while let Some(m) = self.control.try_recv()? {
            if let Message::Control(protocol::Control::Stop) = m.message {
                agents.stop = true;
            }
        }
        Ok(())
    }

    /// Waits until `until(agents)` holds, the deadline passes, or a stop is
    /// asked for; returns whether the condition held.
    async fn wait(
        &self,
        agents: &mut Agents,
        deadline: Instant,
        mut until: impl FnMut(&Agents) -> bool,
    ) -> Result<bool, NodeError> {
        loop {
            self.drain(agents)?;
            if until(agents) {
                return Ok(true);
            }
            if agents.stop || Instant::now() >= deadline {
                return Ok(false);
            }
            tokio::time::sleep(Duration::from_micros(200)).await;
        }
    }

    async fn run(
        &self,
        session: &mut ArenaSession,
        args: &ArenaArgs,
        robots: usize,
        pacing: Pacing,
    ) -> Result<u64, NodeError> {
        let mut agents = Agents::default();
        // Start-up: every robot's agent, or (an arena restarted in a running
        // experiment) the agents that are there, whose Ready say where the run is.
        let join = Instant::now() + Duration::from_millis(args.join_timeout_ms);
        let running = |a: &Agents| a.membership.latest_round().is_some_and(|r| r > 0);
        self.wait(&mut agents, join, |a| a.membership.alive().len() >= robots || running(a)).await?;
        if agents.stop {
            return self.end(0, false).await;
        }
        if running(&agents) {
            // Let the other agents' Ready arrive before deciding the round.
            let settle = Instant::now() + Duration::from_millis(300);
            self.wait(&mut agents, settle, |a| a.membership.complete() && a.membership.alive().len() >= robots).await?;
        }
        let alive = agents.membership.alive().len();
        if alive == 0 {
            return Err(NodeError::JoinTimeout { seen: 0, expected: robots, ms: args.join_timeout_ms });
        }
        if alive < robots {
            tracing::warn!(alive, robots, "starting without every agent: the missing ones can join later");
        }
        for r in 0..robots as RobotId {
            agents.membership.missing(r);
        }
        let mut round = agents.membership.latest_round().unwrap_or(0);
        if round > 0 {
            tracing::info!(round, "resuming a running experiment");
        }
        let round_timeout = Duration::from_millis(args.round_timeout_ms);
        let join_timeout = Duration::from_millis(args.join_timeout_ms);
        // Since when no agent at all has been alive (the run ends after the
        // join timeout: nobody is left to learn).
        let mut gone_since: Option<Instant> = None;
        let command_timeout = Duration::from_millis(args.command_timeout_ms);
        loop {
            // Ready barrier: every live agent has said what it does.
            let deadline = Instant::now() + round_timeout;
            self.wait(&mut agents, deadline, |a| a.membership.complete()).await?;
            if agents.stop {
                return self.end(round, false).await;
            }
            if agents.membership.alive().is_empty() {
                if gone_since.get_or_insert_with(Instant::now).elapsed() >= join_timeout {
                    self.end(round, false).await?;
                    return Err(NodeError::AllGone { ms: args.join_timeout_ms });
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
                continue;
            }
            gone_since = None;
            // Agents ahead of this arena (it was restarted, and decided its
            // round before their Ready came): resume where they are.
            if let Some(latest) = agents.membership.latest_round().filter(|&r| r > round) {
                tracing::info!(round = latest, "resuming a running experiment");
                round = latest;
            }
            let complete = agents.membership.complete();
            let plan = agents.membership.plan(round, complete);
            // The run is over when every learner is done (the in-process
            // engine's rule), or the coordinator says so.
            if !args.coordinator && plan.done {
                return self.end(round, true).await;
            }
            if plan.participants.is_empty() && plan.changes.is_empty() {
                tracing::warn!(round, "no agent is ready; waiting");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
            for c in &plan.changes {
                tracing::warn!(robot = c.robot, kind = ?c.kind, at = c.at, round, "ring change");
            }
            // (A round with nobody in it still carries ring changes: robots
            // that rejoin while every other agent is gone.)
            let mut start = session.start_round(round, &plan.participants)?;
            plan.stamp(&mut start);
            self.round_start.send(&Message::RoundStart(start)).await?;
            if !plan.participants.is_empty() {
                self.play(session, &mut agents, pacing, command_timeout).await?;
            }
            let end = session.end_round();
            self.round_end.send(&Message::RoundEnd(end)).await?;
            round += 1;
            if args.coordinator {
                let deadline = Instant::now() + round_timeout;
                self.wait(&mut agents, deadline, |a| a.assignment_done.contains_key(&round)).await?;
                let done = agents.assignment_done.get(&round).copied().unwrap_or(false);
                agents.assignment_done.retain(|&r, _| r >= round);
                if done {
                    return self.end(round, true).await;
                }
            }
            if agents.stop {
                return self.end(round, false).await;
            }
        }
    }

    /// Plays the steps of the current round.
    async fn play(
        &self,
        session: &mut ArenaSession,
        agents: &mut Agents,
        pacing: Pacing,
        command_timeout: Duration,
    ) -> Result<(), NodeError> {
        let round = session.round().unwrap_or_default();
        let period = Duration::from_secs_f64(session.config().step_seconds);
        let t0 = Instant::now();
        let mut commands: Vec<WheelCommand> = Vec::with_capacity(self.readings.len());
        while !session.round_over() {
            let step = session.step();
            for reading in session.readings() {
                self.readings[reading.robot as usize].send(&Message::Reading(reading.clone())).await?;
            }
            commands.clear();
            let mut missing: BTreeSet<RobotId> = session.participants().iter().copied().collect();
            let deadline = Instant::now() + command_timeout;
            while !missing.is_empty() {
                let left = deadline.saturating_duration_since(Instant::now());
                tokio::select! {
                    m = self.commands.recv(left) => {
                        let Some(m) = m? else {
                            break;
                        };
                        if let Message::Command(c) = m.message
                            && c.round == round && c.step == step && missing.remove(&c.robot) {
                                commands.push(c);
                            }
                    }
                    // A killed agent's token goes within milliseconds: do not
                    // wait for its command until the deadline.
                    change = self.live.next(left) => {
                        if let Some(change) = change? {
                            self.take_liveliness(agents, change);
                        }
                        let gone: Vec<RobotId> =
                            missing.iter().copied().filter(|r| !agents.membership.alive().contains(r)).collect();
                        for robot in gone {
                            missing.remove(&robot);
                            tracing::warn!(robot, round, step, "agent gone mid-round: robot stops for this round");
                            session.drop_robot(robot);
                        }
                    }
                }
            }
            for robot in missing {
                tracing::warn!(robot, round, step, "no command before the deadline: robot stops for this round");
                session.drop_robot(robot);
            }
            // A liveliness change mid-round (a killed agent) also stops its robot.
            self.drain(agents)?;
            let gone: Vec<RobotId> =
                session.participants().iter().copied().filter(|r| !agents.membership.alive().contains(r)).collect();
            for robot in gone {
                session.drop_robot(robot);
            }
            commands.sort_by_key(|c| c.robot);
            session.apply(&commands);
            if pacing == Pacing::RealTime {
                tokio::time::sleep_until(t0 + period * (step + 1)).await;
            }
        }
        Ok(())
    }

    async fn end(&self, rounds: u64, completed: bool) -> Result<u64, NodeError> {
        tracing::info!(rounds, completed, "run over");
        self.run_end.send(&Message::RunEnd(RunEnd { rounds, completed })).await?;
        // Give the message time to leave before the session closes.
        tokio::time::sleep(Duration::from_millis(100)).await;
        Ok(rounds)
    }
}

/// Entry point of the `arena` binary and of `swarm arena`.
pub fn main(args: ArenaArgs) -> std::process::ExitCode {
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match runtime.block_on(serve(args)) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: arena: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
