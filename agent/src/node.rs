//! The agent process: a thin shell that moves messages between Zenoh and an
//! [`AgentSession`] (one robot's learner) or a [`Coordinator`]. It is the
//! only module of this crate that touches the network or the clock; the
//! round protocol it plays is in `docs/protocol.md`.
//!
//! The `agent` binary and `swarm agent` both call [`main`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::Duration;

use net::{Bus, Liveliness, Mode, Pub, Qos, Received, Sub, ZenohArgs};
use protocol::{KeySpace, Message, RobotId, RoundEnd, RoundReport, RoundStart};
use serde::Deserialize;
use tokio::sync::mpsc;
use tokio::time::Instant;

use crate::session::{AgentSession, Coordinator, LearningConfig, SessionError};

/// Command line of the agent process.
#[derive(clap::Args, Debug, Clone)]
pub struct AgentArgs {
    /// The experiment file (the launcher writes the run's experiment.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// The robot this agent controls.
    #[arg(long, required_unless_present = "coordinator", conflicts_with = "coordinator")]
    pub robot: Option<RobotId>,
    /// Run the coordinator of a centralised algorithm instead of a robot.
    #[arg(long)]
    pub coordinator: bool,
    /// How long any one wait (for a round to start, a reading, the round's
    /// end, neighbours' reports) may take before the agent gives up on it, ms.
    #[arg(long, default_value_t = 10_000)]
    pub wait_timeout_ms: u64,
    /// How long the agent keeps waiting for a silent arena before it exits
    /// with an error, ms.
    #[arg(long, default_value_t = 120_000)]
    pub give_up_ms: u64,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// The parts of an experiment file an agent reads.
#[derive(Deserialize, Debug)]
#[serde(rename_all = "kebab-case")]
struct AgentView {
    name: String,
    #[serde(default = "one")]
    seed: u64,
    robots: usize,
    learning: LearningConfig,
}

fn one() -> u64 {
    1
}

/// Why an agent stopped.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("cannot read experiment file {path}: {reason}")]
    Config { path: String, reason: String },
    #[error(transparent)]
    Net(#[from] net::NetError),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error("robot {robot}: no {what} for {ms} ms; giving up")]
    GaveUp { robot: String, what: &'static str, ms: u64 },
}

/// How a run ended for this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The arena ended the run.
    RunEnd,
    /// The launcher said stop.
    Stopped,
}

fn read_view(path: &PathBuf) -> Result<AgentView, NodeError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| NodeError::Config { path: path.display().to_string(), reason: e.to_string() })?;
    toml::from_str(&text).map_err(|e| NodeError::Config { path: path.display().to_string(), reason: e.to_string() })
}

/// Runs an agent (or the coordinator) until the run ends.
pub async fn serve(args: AgentArgs) -> Result<Ending, NodeError> {
    let view = read_view(&args.config)?;
    let keys = KeySpace::new(&view.name)
        .map_err(|e| NodeError::Config { path: args.config.display().to_string(), reason: e.to_string() })?;
    // Without a router there is no arena either: give up on both together.
    let mut zenoh = args.zenoh.clone();
    zenoh.connect_timeout_ms = zenoh.connect_timeout_ms.min(args.give_up_ms);
    let bus = Bus::open(&zenoh, Mode::Client, keys.clone()).await?;
    let ending = if args.coordinator {
        let coordinator = Coordinator::new(view.seed, &view.learning)?;
        run_coordinator(&bus, coordinator, view.robots, &args).await
    } else {
        let robot = args.robot.expect("clap requires --robot without --coordinator");
        let session = AgentSession::new(robot, view.robots, view.seed, &view.learning)?;
        run_agent(&bus, session, &args).await
    };
    // Let the last messages leave before the session closes.
    tokio::time::sleep(Duration::from_millis(50)).await;
    bus.close().await;
    ending
}

/// Waits for the arena's liveliness token: the arena declares it after its
/// subscriptions, so from then on nothing this process says is lost.
async fn wait_for_arena(bus: &Bus, give_up: Duration, who: &str) -> Result<(), NodeError> {
    let watch = bus.watch(bus.keys().alive_arena()).await?;
    let deadline = Instant::now() + give_up;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match watch.next(left).await? {
            Some(Liveliness::Alive(_)) => return Ok(()),
            Some(Liveliness::Gone(_)) => {}
            None => return Err(NodeError::GaveUp { robot: who.to_string(), what: "arena", ms: give_up.as_millis() as u64 }),
        }
    }
}

/// Messages of the round-level keys, merged into one queue.
struct Inbox {
    rx: mpsc::UnboundedReceiver<Received>,
    /// Tasks forwarding subscriptions into the queue.
    _tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Inbox {
    fn new(subs: Vec<Sub>) -> Inbox {
        let (tx, rx) = mpsc::unbounded_channel();
        let tasks = subs
            .into_iter()
            .map(|sub| {
                let tx = tx.clone();
                tokio::spawn(async move {
                    while let Ok(m) = sub.recv(Duration::from_secs(3600)).await {
                        if let Some(m) = m {
                            if tx.send(m).is_err() {
                                return;
                            }
                        }
                    }
                })
            })
            .collect();
        Inbox { rx, _tasks: tasks }
    }

    async fn next(&mut self, timeout: Duration) -> Option<Message> {
        tokio::time::timeout(timeout, self.rx.recv()).await.ok().flatten().map(|r| r.message)
    }
}

/// What an agent has heard between its waits.
#[derive(Default)]
struct Heard {
    starts: BTreeMap<u64, RoundStart>,
    ends: BTreeMap<u64, RoundEnd>,
    reports: BTreeMap<u64, BTreeMap<RobotId, RoundReport>>,
    assignments: BTreeMap<u64, protocol::Assignment>,
    ending: Option<Ending>,
    alive: BTreeSet<RobotId>,
}

impl Heard {
    fn take(&mut self, m: Message) {
        match m {
            Message::RoundStart(s) => {
                self.starts.insert(s.round, s);
            }
            Message::RoundEnd(e) => {
                self.ends.insert(e.round, e);
            }
            Message::Report(r) => {
                self.reports.entry(r.round).or_default().insert(r.robot, r);
            }
            Message::Assignment(a) => {
                self.assignments.insert(a.round, a);
            }
            Message::RunEnd(_) => self.ending = Some(Ending::RunEnd),
            Message::Control(protocol::Control::Stop) => self.ending = Some(Ending::Stopped),
            _ => {}
        }
    }

    fn forget_before(&mut self, round: u64) {
        self.starts.retain(|&r, _| r >= round);
        self.ends.retain(|&r, _| r >= round);
        self.reports.retain(|&r, _| r >= round);
        self.assignments.retain(|&r, _| r >= round);
    }
}

/// Waits on the inbox (and liveliness) until `until` holds; `Ok(false)` when
/// the run ends first, an error when nothing useful comes for `give_up`.
async fn wait_for(
    inbox: &mut Inbox,
    live: &net::LiveWatch,
    keys: &KeySpace,
    heard: &mut Heard,
    timeout: Duration,
    give_up: Duration,
    who: &str,
    what: &'static str,
    mut until: impl FnMut(&Heard) -> bool,
) -> Result<bool, NodeError> {
    let started = Instant::now();
    let mut last_progress = Instant::now();
    loop {
        while let Some(change) = live.try_next()? {
            match change {
                Liveliness::Alive(k) => {
                    if let Some(r) = keys.robot_of(&k) {
                        heard.alive.insert(r);
                    }
                }
                Liveliness::Gone(k) => {
                    if let Some(r) = keys.robot_of(&k) {
                        heard.alive.remove(&r);
                    }
                }
            }
        }
        if until(heard) {
            return Ok(true);
        }
        if heard.ending.is_some() {
            return Ok(false);
        }
        if started.elapsed() >= timeout && what == "reports" {
            // Reports of a hung neighbour: go on without them.
            return Ok(true);
        }
        if last_progress.elapsed() >= give_up {
            return Err(NodeError::GaveUp { robot: who.to_string(), what, ms: give_up.as_millis() as u64 });
        }
        if let Some(m) = inbox.next(Duration::from_millis(20)).await {
            heard.take(m);
            last_progress = Instant::now();
        }
    }
}

async fn run_agent(bus: &Bus, mut session: AgentSession, args: &AgentArgs) -> Result<Ending, NodeError> {
    let keys = bus.keys().clone();
    let robot = session.robot();
    let who = robot.to_string();
    let timeout = Duration::from_millis(args.wait_timeout_ms);
    let give_up = Duration::from_millis(args.give_up_ms);

    // Subscribe to everything before saying anything (no slow joiners).
    let readings = bus.subscribe(keys.reading(robot)).await?;
    let mut subs = vec![
        bus.subscribe(keys.round_start()).await?,
        bus.subscribe(keys.round_end()).await?,
        bus.subscribe(keys.run_end()).await?,
        bus.subscribe(keys.control()).await?,
    ];
    if session.is_follower() {
        subs.push(bus.subscribe(keys.assign()).await?);
    }
    for &n in session.neighbour_robots() {
        subs.push(bus.subscribe(keys.report(n)).await?);
    }
    let mut inbox = Inbox::new(subs);
    let live = bus.watch(format!("{}/alive/robot/*", keys.prefix())).await?;
    let ready_pub = bus.publisher(keys.ready(robot), Qos::Round).await?;
    let command_pub = bus.publisher(keys.command(robot), Qos::Step).await?;
    let report_pub = bus.publisher(keys.report(robot), Qos::Round).await?;
    let progress_pub = bus.publisher(keys.progress(robot), Qos::Telemetry).await?;
    let history_pub = bus.publisher(keys.history(robot), Qos::Round).await?;
    let _token = bus.token(keys.alive_robot(robot)).await?;
    wait_for_arena(bus, give_up, &who).await?;

    let mut heard = Heard::default();
    let mut round = 0u64;
    let ending = loop {
        if session.is_follower() {
            let got = wait_for(&mut inbox, &live, &keys, &mut heard, timeout, give_up, &who, "assignment", |h| {
                h.assignments.contains_key(&round)
            })
            .await?;
            if !got {
                break heard.ending.unwrap_or(Ending::RunEnd);
            }
            let a = heard.assignments.remove(&round).expect("waited for it");
            session.assign(&a);
        }
        let ready = session.prepare(round)?;
        ready_pub.send(&Message::Ready(ready)).await?;
        let got = wait_for(&mut inbox, &live, &keys, &mut heard, timeout, give_up, &who, "round start", |h| {
            h.starts.contains_key(&round)
        })
        .await?;
        if !got {
            break heard.ending.unwrap_or(Ending::RunEnd);
        }
        let start = heard.starts.remove(&round).expect("waited for it");
        if !start.robots.contains(&robot) {
            // The arena started without us (we were late): take part next time.
            tracing::warn!(robot, round, "round started without this robot");
            round += 1;
            continue;
        }
        session.start(&start)?;
        // The steps: answer every reading until the round ends.
        let mut last_heard = Instant::now();
        let end = loop {
            if let Some(end) = heard.ends.remove(&round) {
                break Some(end);
            }
            tokio::select! {
                r = readings.recv(timeout) => match r? {
                    Some(Received { message: Message::Reading(reading), .. }) if reading.round == round => {
                        last_heard = Instant::now();
                        let command = session.command(&reading);
                        command_pub.send(&Message::Command(command)).await?;
                    }
                    Some(_) => {}
                    None => {
                        if heard.ending.is_some() {
                            break None;
                        }
                        tracing::warn!(robot, round, "no reading for {timeout:?}");
                        if last_heard.elapsed() >= give_up {
                            return Err(NodeError::GaveUp { robot: who, what: "reading", ms: args.give_up_ms });
                        }
                    }
                },
                m = inbox.next(timeout) => {
                    if let Some(m) = m {
                        heard.take(m);
                    }
                    if heard.ending.is_some() {
                        break None;
                    }
                }
            }
        };
        let Some(end) = end else {
            break heard.ending.unwrap_or(Ending::RunEnd);
        };
        let report = session.finish(&end)?;
        report_pub.send(&Message::Report(report)).await?;

        // Neighbours' reports of this round, from those that took part and live.
        let expected: Vec<RobotId> =
            session.neighbour_robots().iter().copied().filter(|n| start.robots.contains(n)).collect();
        let got = wait_for(&mut inbox, &live, &keys, &mut heard, timeout, give_up, &who, "reports", |h| {
            let reports = h.reports.get(&round);
            expected.iter().all(|n| !h.alive.contains(n) || reports.is_some_and(|r| r.contains_key(n)))
        })
        .await?;
        if let Some(reports) = heard.reports.remove(&round) {
            for report in reports.values() {
                session.receive(report)?;
            }
        }
        // After the neighbours' updates: an iteration that they completed
        // shows in this progress.
        progress_pub.send(&Message::Progress(session.progress(round))).await?;
        if !got {
            break heard.ending.unwrap_or(Ending::RunEnd);
        }
        round += 1;
        heard.forget_before(round);
    };
    history_pub.send(&Message::History(session.final_history())).await?;
    Ok(ending)
}

async fn run_coordinator(
    bus: &Bus,
    mut coordinator: Coordinator,
    robots: usize,
    args: &AgentArgs,
) -> Result<Ending, NodeError> {
    let keys = bus.keys().clone();
    let who = "coordinator".to_string();
    let timeout = Duration::from_millis(args.wait_timeout_ms);
    let give_up = Duration::from_millis(args.give_up_ms);
    let subs = vec![
        bus.subscribe(keys.round_end()).await?,
        bus.subscribe(keys.run_end()).await?,
        bus.subscribe(keys.control()).await?,
        bus.subscribe(keys.all_reports()).await?,
    ];
    let mut inbox = Inbox::new(subs);
    let live = bus.watch(format!("{}/alive/robot/*", keys.prefix())).await?;
    let assign_pub: Pub = bus.publisher(keys.assign(), Qos::Round).await?;
    let history_pub = bus.publisher(keys.coordinator_history(), Qos::Round).await?;
    let _token = bus.token(keys.alive_coordinator()).await?;
    wait_for_arena(bus, give_up, &who).await?;
    let mut heard = Heard::default();

    // Every robot's agent must be there (and subscribed) before the first
    // assignment, or it would miss it.
    let all = wait_for(&mut inbox, &live, &keys, &mut heard, timeout, give_up, &who, "agents", |h| h.alive.len() >= robots)
        .await?;
    if !all {
        let ending = heard.ending.unwrap_or(Ending::RunEnd);
        history_pub.send(&Message::History(coordinator.final_history())).await?;
        return Ok(ending);
    }
    let mut round = 0u64;
    let ending = loop {
        let robots_now: Vec<RobotId> = heard.alive.iter().copied().collect();
        let assignment = coordinator.assign(round, &robots_now);
        assign_pub.send(&Message::Assignment(assignment)).await?;
        let got = wait_for(&mut inbox, &live, &keys, &mut heard, timeout, give_up, &who, "round end", |h| {
            h.ends.contains_key(&round)
        })
        .await?;
        if !got {
            break heard.ending.unwrap_or(Ending::RunEnd);
        }
        let end = heard.ends.remove(&round).expect("waited for it");
        let expected = end.robots.clone();
        wait_for(&mut inbox, &live, &keys, &mut heard, timeout, give_up, &who, "reports", |h| {
            let reports = h.reports.get(&round);
            expected.iter().all(|n| !h.alive.contains(n) || reports.is_some_and(|r| r.contains_key(n)))
        })
        .await?;
        let reports: Vec<RoundReport> = heard.reports.remove(&round).unwrap_or_default().into_values().collect();
        coordinator.finish(&end, &reports)?;
        round += 1;
        heard.forget_before(round);
    };
    history_pub.send(&Message::History(coordinator.final_history())).await?;
    Ok(ending)
}

/// Entry point of the `agent` binary and of `swarm agent`.
pub fn main(args: AgentArgs) -> std::process::ExitCode {
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let who = match args.robot {
        Some(r) => format!("agent {r}"),
        None => "coordinator".to_string(),
    };
    match runtime.block_on(serve(args)) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {who}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
