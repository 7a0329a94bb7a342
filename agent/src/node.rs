//! The agent process: a thin shell that moves messages between Zenoh and an
//! [`AgentSession`] (one robot's learner) or a [`Coordinator`]. It is the
//! only module of this crate that touches the network or the clock; the
//! round protocol it plays is in `docs/protocol.md`.
//!
//! The `agent` binary and `swarm agent` both call [`main`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use net::{Bus, Liveliness, Mode, Pub, Qos, Sub, ZenohArgs};
use protocol::{KeySpace, Message, RobotId, RoundEnd, RoundReport, RoundStart, SensorReading};
use serde::Deserialize;
use tokio::sync::mpsc;
use tokio::time::Instant;

use crate::session::{AgentSession, Coordinator, LearningConfig, SessionError, Stepper};
use crate::store::{checkpoint_path, read_checkpoint, write_atomic};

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
    /// Directory of the agents' checkpoints: the agent writes its own there
    /// after every completed iteration (atomically), and resumes from it
    /// when it starts and finds one (a restarted agent).
    #[arg(long)]
    pub checkpoint_dir: Option<PathBuf>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// The part of an experiment file an agent reads (besides the header).
#[derive(Deserialize, Debug)]
#[serde(rename_all = "kebab-case")]
struct AgentView {
    learning: LearningConfig,
}

/// Why an agent stopped.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Config(#[from] net::ConfigError),
    #[error(transparent)]
    Net(#[from] net::NetError),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error("cannot write checkpoint {path}: {reason}")]
    Checkpoint { path: String, reason: String },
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

/// Runs an agent (or the coordinator) until the run ends.
pub async fn serve(args: AgentArgs) -> Result<Ending, NodeError> {
    let config: net::RoleConfig<AgentView> = net::read_role_config(&args.config)?;
    let (keys, seed, robots, learning) = (config.keys, config.seed, config.robots, config.part.learning);
    // Without a router there is no arena either: give up on both together.
    let mut zenoh = args.zenoh.clone();
    zenoh.connect_timeout_ms = zenoh.connect_timeout_ms.min(args.give_up_ms);
    let bus = Bus::open(&zenoh, Mode::Client, keys.clone()).await?;
    let ending = if args.coordinator {
        let coordinator = Coordinator::new(seed, &learning)?;
        run_coordinator(&bus, coordinator, robots, &args).await
    } else {
        let robot = args.robot.expect("clap requires --robot without --coordinator");
        let path = args.checkpoint_dir.as_ref().map(|d| checkpoint_path(d, robot));
        let saved = match &path {
            Some(p) => {
                let dir = p.parent().expect("a checkpoint path has a directory");
                std::fs::create_dir_all(dir)
                    .map_err(|e| NodeError::Checkpoint { path: dir.display().to_string(), reason: e.to_string() })?;
                read_checkpoint(p)
                    .map_err(|e| NodeError::Checkpoint { path: p.display().to_string(), reason: e.to_string() })?
            }
            None => None,
        };
        let session = match &saved {
            Some(bytes) => {
                let s = AgentSession::resume(robot, robots, seed, &learning, bytes)?;
                tracing::info!(robot, iterations = s.history().len(), "resuming from checkpoint");
                s
            }
            None => AgentSession::new(robot, robots, seed, &learning)?,
        };
        let checkpoints = Checkpoints { path, held: session.history().len() };
        run_agent(&bus, session, &args, checkpoints).await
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
            None => {
                return Err(NodeError::GaveUp {
                    robot: who.to_string(),
                    what: "arena",
                    ms: give_up.as_millis() as u64,
                });
            }
        }
    }
}

/// What reaches an agent on its round-level keys and liveliness watches.
enum Event {
    Message(Message),
    Live(Liveliness),
}

/// Messages of the round-level keys and liveliness changes, merged into one
/// queue (subscriptions can be added as the ring changes).
struct Inbox {
    tx: mpsc::UnboundedSender<Event>,
    rx: mpsc::UnboundedReceiver<Event>,
    /// Tasks forwarding subscriptions into the queue.
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Inbox {
    fn new(subs: Vec<Sub>, watches: Vec<net::LiveWatch>) -> Inbox {
        let (tx, rx) = mpsc::unbounded_channel();
        let mut inbox = Inbox { tx, rx, tasks: Vec::new() };
        for sub in subs {
            inbox.add(sub);
        }
        for watch in watches {
            let tx = inbox.tx.clone();
            inbox.tasks.push(tokio::spawn(async move {
                while let Ok(change) = watch.next(Duration::from_secs(3600)).await {
                    if let Some(change) = change
                        && tx.send(Event::Live(change)).is_err()
                    {
                        return;
                    }
                }
            }));
        }
        inbox
    }

    fn add(&mut self, sub: Sub) {
        let tx = self.tx.clone();
        self.tasks.push(tokio::spawn(async move {
            while let Ok(m) = sub.recv(Duration::from_secs(3600)).await {
                if let Some(m) = m
                    && tx.send(Event::Message(m.message)).is_err()
                {
                    return;
                }
            }
        }));
    }

    async fn next(&mut self, timeout: Duration) -> Option<Event> {
        tokio::time::timeout(timeout, self.rx.recv()).await.ok().flatten()
    }
}

impl Drop for Inbox {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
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
    /// Robots whose agent's liveliness token is up.
    alive: BTreeSet<RobotId>,
    /// Whether the arena's token is up.
    arena_up: bool,
    /// How many times the arena's token appeared: a new arena (after one
    /// was lost) must hear this agent's Ready again.
    arena_epoch: u64,
}

impl Heard {
    fn take(&mut self, event: Event, keys: &KeySpace) {
        match event {
            Event::Message(m) => self.take_message(m),
            Event::Live(Liveliness::Alive(k)) => {
                if k == keys.alive_arena() {
                    self.arena_up = true;
                    self.arena_epoch += 1;
                } else if let Some(r) = keys.robot_of(&k) {
                    self.alive.insert(r);
                }
            }
            Event::Live(Liveliness::Gone(k)) => {
                if k == keys.alive_arena() {
                    tracing::warn!("the arena is gone; waiting for it to come back");
                    self.arena_up = false;
                } else if let Some(r) = keys.robot_of(&k) {
                    self.alive.remove(&r);
                }
            }
        }
    }

    fn take_message(&mut self, m: Message) {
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

/// How long to wait, and who is waiting (for error messages).
struct Patience {
    timeout: Duration,
    give_up: Duration,
    who: String,
}

/// Waits on the inbox until `until` holds; `Ok(false)` when the run ends
/// first, an error when nothing at all comes for `give_up`. A wait for
/// `reports` ends after `timeout` (a hung neighbour's reports are not
/// waited for).
async fn wait_for(
    inbox: &mut Inbox,
    keys: &KeySpace,
    heard: &mut Heard,
    patience: &Patience,
    what: &'static str,
    mut until: impl FnMut(&Heard) -> bool,
) -> Result<bool, NodeError> {
    let started = Instant::now();
    let mut last_progress = Instant::now();
    loop {
        if until(heard) {
            return Ok(true);
        }
        if heard.ending.is_some() {
            return Ok(false);
        }
        if started.elapsed() >= patience.timeout && what == "reports" {
            return Ok(true);
        }
        if last_progress.elapsed() >= patience.give_up {
            let ms = patience.give_up.as_millis() as u64;
            return Err(NodeError::GaveUp { robot: patience.who.clone(), what, ms });
        }
        if let Some(event) = inbox.next(Duration::from_millis(20)).await {
            heard.take(event, keys);
            last_progress = Instant::now();
        }
    }
}

/// Where this agent's checkpoint goes, and how many iterations it holds.
struct Checkpoints {
    path: Option<PathBuf>,
    held: usize,
}

impl Checkpoints {
    /// Writes the session's checkpoint if it completed an iteration since
    /// the last one (atomically: a kill never leaves a torn file).
    fn save(&mut self, session: &AgentSession) -> Result<(), NodeError> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        let iterations = session.history().len();
        if iterations <= self.held {
            return Ok(());
        }
        if let Some(bytes) = session.checkpoint() {
            write_atomic(path, &bytes)
                .map_err(|e| NodeError::Checkpoint { path: path.display().to_string(), reason: e.to_string() })?;
        }
        self.held = iterations;
        Ok(())
    }
}

/// The step path of an agent: the stepper its session lent for the round,
/// used by zenoh's receive thread to answer each reading at once.
#[derive(Default)]
struct Answering {
    stepper: Option<Stepper>,
    /// Readings that arrived before the round started here (the arena's
    /// first reading can overtake its `RoundStart` through this process).
    early: Vec<SensorReading>,
    /// Readings answered so far (what shows the arena is alive).
    answered: u64,
}

impl Answering {
    fn answer(&mut self, reading: SensorReading, command_pub: &Pub) {
        match self.stepper.as_mut() {
            Some(s) if s.round() == Some(reading.round) => {
                let command = s.command(&reading);
                self.answered += 1;
                if let Err(e) = command_pub.send_now(&Message::Command(command)) {
                    tracing::warn!("cannot send a command: {e}");
                }
            }
            Some(s) if s.round() > Some(reading.round) => {} // from an abandoned round
            _ => self.early.push(reading),
        }
    }

    /// Starts answering round `round` with `stepper`.
    fn lend(&mut self, stepper: Stepper, round: u64, command_pub: &Pub) {
        self.stepper = Some(stepper);
        let mut early: Vec<SensorReading> = std::mem::take(&mut self.early);
        early.retain(|r| r.round >= round);
        early.sort_by_key(|r| (r.round, r.step));
        for reading in early {
            self.answer(reading, command_pub);
        }
    }

    /// Stops answering; readings held back are dropped (they belong to
    /// this round, or to one an arena abandoned: a new arena's first
    /// readings come after it is seen up again).
    fn take_back(&mut self, robot: RobotId) -> Stepper {
        self.early.clear();
        self.stepper.take().unwrap_or_else(|| unreachable!("robot {robot}: the stepper was lent for this round"))
    }
}

/// Waits for the end of round `round` while the receive thread answers its
/// readings: `Ok(None)` if the run ends or the arena goes first, an error
/// when neither a reading nor anything else comes for `give_up`.
async fn wait_for_end(
    inbox: &mut Inbox,
    keys: &KeySpace,
    heard: &mut Heard,
    patience: &Patience,
    round: u64,
    answering: &Mutex<Answering>,
) -> Result<Option<RoundEnd>, NodeError> {
    let mut last_progress = Instant::now();
    let mut answered = 0;
    loop {
        if let Some(end) = heard.ends.remove(&round) {
            return Ok(Some(end));
        }
        if heard.ending.is_some() || !heard.arena_up {
            return Ok(None);
        }
        let now = answering.lock().expect("answering lock").answered;
        if now != answered {
            answered = now;
            last_progress = Instant::now();
        }
        if last_progress.elapsed() >= patience.give_up {
            let ms = patience.give_up.as_millis() as u64;
            return Err(NodeError::GaveUp { robot: patience.who.clone(), what: "reading", ms });
        }
        if let Some(event) = inbox.next(Duration::from_millis(50)).await {
            heard.take(event, keys);
            last_progress = Instant::now();
        }
    }
}

async fn run_agent(
    bus: &Bus,
    mut session: AgentSession,
    args: &AgentArgs,
    mut checkpoints: Checkpoints,
) -> Result<Ending, NodeError> {
    let keys = bus.keys().clone();
    let robot = session.robot();
    let patience = Patience {
        timeout: Duration::from_millis(args.wait_timeout_ms),
        give_up: Duration::from_millis(args.give_up_ms),
        who: robot.to_string(),
    };

    // Subscribe to everything before saying anything (no slow joiners).
    // Readings are answered in zenoh's receive thread, by the stepper the
    // session lends out for the round (`Answering`).
    let command_pub = Arc::new(bus.publisher(keys.command(robot), Qos::Step).await?);
    let answering = Arc::new(Mutex::new(Answering::default()));
    let _readings = {
        let answering = answering.clone();
        let command_pub = command_pub.clone();
        bus.subscribe_with(keys.reading(robot), move |received| {
            if let Message::Reading(reading) = received.message {
                answering.lock().expect("answering lock").answer(reading, &command_pub);
            }
        })
        .await?
    };
    let mut subs = vec![
        bus.subscribe(keys.round_start()).await?,
        bus.subscribe(keys.round_end()).await?,
        bus.subscribe(keys.run_end()).await?,
        bus.subscribe(keys.control()).await?,
    ];
    if session.is_follower() {
        subs.push(bus.subscribe(keys.assign()).await?);
    }
    let mut subscribed: BTreeSet<RobotId> = BTreeSet::new();
    for &n in session.neighbour_robots() {
        subs.push(bus.subscribe(keys.report(n)).await?);
        subscribed.insert(n);
    }
    let watches = vec![bus.watch(keys.all_alive_robots()).await?, bus.watch(keys.alive_arena()).await?];
    let mut inbox = Inbox::new(subs, watches);
    let ready_pub = bus.publisher(keys.ready(robot), Qos::Round).await?;
    let report_pub = bus.publisher(keys.report(robot), Qos::Round).await?;
    let progress_pub = bus.publisher(keys.progress(robot), Qos::Telemetry).await?;
    let history_pub = bus.publisher(keys.history(robot), Qos::Round).await?;
    let _token = bus.token(keys.alive_robot(robot)).await?;
    wait_for_arena(bus, patience.give_up, &patience.who).await?;

    let mut heard = Heard { arena_up: true, ..Heard::default() };
    let mut round = 0u64;
    // A follower's current assignment: kept until its round is over, so
    // that a round the arena abandoned runs again with it.
    let mut assigned: Option<protocol::Assignment> = None;
    let ending = 'run: loop {
        if let Some(ending) = heard.ending {
            break ending;
        }
        if session.is_follower() {
            if assigned.as_ref().is_none_or(|a| a.round < round) {
                let got = wait_for(&mut inbox, &keys, &mut heard, &patience, "assignment", |h| {
                    h.assignments.range(round..).next().is_some()
                })
                .await?;
                if !got {
                    continue 'run;
                }
                // The latest one (a restarted follower catches up at once).
                let latest = *heard.assignments.range(round..).next_back().expect("waited for it").0;
                assigned = heard.assignments.remove(&latest);
            }
            let a = assigned.as_ref().expect("just set");
            round = a.round;
            session.assign(a);
        }
        let mut ready = session.prepare(round)?;
        ready.proposals = session.proposals(&heard.alive);
        ready_pub.send(&Message::Ready(ready.clone())).await?;
        // A round at or after ours starts; if a new arena comes up meanwhile,
        // it must hear the Ready again.
        let epoch = heard.arena_epoch;
        let got = wait_for(&mut inbox, &keys, &mut heard, &patience, "round start", |h| {
            h.starts.range(round..).next().is_some() || h.arena_epoch != epoch
        })
        .await?;
        if !got {
            continue 'run;
        }
        let Some(r) = heard.starts.range(round..).next().map(|(&r, _)| r) else {
            continue 'run; // a new arena: say Ready again
        };
        let start = heard.starts.remove(&r).expect("found it");
        round = r;
        if session.apply(&start)? {
            for &n in session.neighbour_robots() {
                if subscribed.insert(n) {
                    inbox.add(bus.subscribe(keys.report(n)).await?);
                }
            }
        }
        if !session.in_swarm() {
            // Retired (or joining): sit the round out and say joining again.
            if ready.joining {
                tracing::info!(robot, round, "waiting to rejoin the ring");
            }
            round += 1;
            heard.forget_before(round);
            continue 'run;
        }
        let taking_part = start.robots.contains(&robot) && ready.round == round && !ready.joining;
        let end = if taking_part {
            session.start(&start)?;
            // Lend the stepper to the receive thread, answering the readings
            // that came before the round started here, then wait for the end.
            answering.lock().expect("answering lock").lend(session.take_stepper(), round, &command_pub);
            let end = wait_for_end(&mut inbox, &keys, &mut heard, &patience, round, &answering).await;
            session.put_back(answering.lock().expect("answering lock").take_back(robot));
            end?
        } else {
            let got = wait_for(&mut inbox, &keys, &mut heard, &patience, "round end", |h| {
                h.ends.contains_key(&round) || !h.arena_up
            })
            .await?;
            if got { heard.ends.remove(&round) } else { None }
        };
        let Some(end) = end else {
            if heard.ending.is_some() {
                continue 'run;
            }
            // The arena went away mid-round: nothing of the round counts; it
            // runs again when an arena is back.
            session.abort();
            answering.lock().expect("answering lock").early.clear();
            wait_for(&mut inbox, &keys, &mut heard, &patience, "arena", |h| h.arena_up).await?;
            continue 'run;
        };
        if taking_part {
            let report = session.finish(&end)?;
            report_pub.send(&Message::Report(report)).await?;
        }

        // Neighbours' reports of this round, from those that completed it and
        // live (one that died in the round sends none, even if a restarted
        // process with its id is already back; one dropped for a missed
        // deadline made no evaluation, so it has nothing to send either).
        let expected: Vec<RobotId> =
            session.neighbour_robots().iter().copied().filter(|n| end.robots.contains(n)).collect();
        let got = wait_for(&mut inbox, &keys, &mut heard, &patience, "reports", |h| {
            let reports = h.reports.get(&round);
            expected.iter().all(|n| !h.alive.contains(n) || reports.is_some_and(|r| r.contains_key(n)))
        })
        .await?;
        if let Some(reports) = heard.reports.remove(&round) {
            for report in reports.values() {
                session.receive(report)?;
            }
        }
        checkpoints.save(&session)?;
        // After the neighbours' updates: an iteration that they completed
        // shows in this progress.
        progress_pub.send(&Message::Progress(session.progress(round))).await?;
        if !got {
            continue 'run;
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
    let patience = Patience {
        timeout: Duration::from_millis(args.wait_timeout_ms),
        give_up: Duration::from_millis(args.give_up_ms),
        who: "coordinator".to_string(),
    };
    let subs = vec![
        bus.subscribe(keys.round_end()).await?,
        bus.subscribe(keys.run_end()).await?,
        bus.subscribe(keys.control()).await?,
        bus.subscribe(keys.all_reports()).await?,
    ];
    let watches = vec![bus.watch(keys.all_alive_robots()).await?];
    let mut inbox = Inbox::new(subs, watches);
    let assign_pub: Pub = bus.publisher(keys.assign(), Qos::Round).await?;
    let history_pub = bus.publisher(keys.coordinator_history(), Qos::Round).await?;
    let _token = bus.token(keys.alive_coordinator()).await?;
    wait_for_arena(bus, patience.give_up, &patience.who).await?;
    let mut heard = Heard::default();

    // Every robot's agent must be there (and subscribed) before the first
    // assignment, or it would miss it.
    let all = wait_for(&mut inbox, &keys, &mut heard, &patience, "agents", |h| h.alive.len() >= robots).await?;
    if !all {
        let ending = heard.ending.unwrap_or(Ending::RunEnd);
        history_pub.send(&Message::History(coordinator.final_history())).await?;
        return Ok(ending);
    }
    let mut round = 0u64;
    let ending = loop {
        // Robots that come and go get work while they are there; a round the
        // arena abandons is played again with the same assignment.
        let robots_now: Vec<RobotId> = heard.alive.iter().copied().collect();
        let assignment = coordinator.assign(round, &robots_now);
        assign_pub.send(&Message::Assignment(assignment)).await?;
        let got =
            wait_for(&mut inbox, &keys, &mut heard, &patience, "round end", |h| h.ends.contains_key(&round)).await?;
        if !got {
            break heard.ending.unwrap_or(Ending::RunEnd);
        }
        let end = heard.ends.remove(&round).expect("waited for it");
        let expected = end.robots.clone();
        wait_for(&mut inbox, &keys, &mut heard, &patience, "reports", |h| {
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
