//! The agents' side of the round protocol (`docs/protocol.md`) as sans-IO
//! state machines: [`AgentMachine`] (one robot's agent, over an
//! [`AgentSession`]) and [`CoordinatorMachine`] (the coordinator of the
//! centralised algorithms, over a [`Coordinator`]). They take [`Input`]s
//! (a decoded message, a liveliness change, a stop) with the time as a
//! value, and return [`Action`]s (messages to publish, report keys to
//! listen to, checkpoints to write, the end of the run). What to wait for
//! next, when to give up, what an arena's loss means: all of it is decided
//! here. The agent process (`crate::node`) and the in-process engine
//! (`launch::engine`) are thin drivers over them.
//!
//! A driver calls [`start`](AgentMachine::start) once, then
//! [`handle`](AgentMachine::handle) for every input and
//! [`handle_timeout`](AgentMachine::handle_timeout) once
//! [`deadline`](AgentMachine::deadline) has passed, and after each call
//! carries out what [`poll`](AgentMachine::poll) hands out, in order.
//!
//! # An agent's round
//! 1. (A follower: the coordinator's assignment for the round.)
//! 2. `Ready`, built whole by the session (frontier, proposals).
//! 3. The arena's `RoundStart` for this round or a later one: its ring
//!    changes apply; out of the ring, the agent sits the round out.
//! 4. Taking part: every `SensorReading` is answered with a `WheelCommand`
//!    (readings that overtake the round's start are held until it starts
//!    here); otherwise it only waits for the round's end.
//! 5. `RoundEnd`: its `RoundReport` (a participant only), then the reports
//!    of the neighbours that completed the round and are alive, for at most
//!    `wait_timeout` (a hung neighbour is not waited for).
//! 6. Its checkpoint if an iteration completed, its progress, next round.
//!
//! The arena going away in mid-round abandons the round (nothing of it
//! counts); the agent says Ready again to the arena that comes back. With
//! no input at all for `give_up`, the agent fails.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

use protocol::{
    Assignment, Control, Message, Ready, RobotId, RoundEnd, RoundReport, RoundStart, SensorReading, WheelCommand,
};

use crate::session::{AgentSession, Coordinator, SessionError};

/// What reaches an agent or the coordinator.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// A decoded message.
    Message(Message),
    /// A robot's agent appeared (its liveliness token).
    RobotUp(RobotId),
    /// A robot's agent went.
    RobotGone(RobotId),
    /// The arena's liveliness token appeared.
    ArenaUp,
    /// The arena's liveliness token went.
    ArenaGone,
    /// The process's own operator asked it to stop (a signal).
    Stop,
}

/// How a run ended for a learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The arena ended the run.
    RunEnd,
    /// The launcher (or the operator) said stop.
    Stopped,
}

/// Why a learner failed.
#[derive(Debug, thiserror::Error)]
pub enum AgentFailure {
    #[error("no {what} for {} ms; giving up", .waited.as_millis())]
    GaveUp { what: &'static str, waited: Duration },
    #[error(transparent)]
    Session(#[from] SessionError),
}

/// What the driver does, in the order given.
#[derive(Debug)]
pub enum Action {
    /// Publish a message on this learner's key for it.
    Send(Message),
    /// Subscribe to this robot's round reports (a new ring neighbour's host).
    Listen(RobotId),
    /// Write this checkpoint (atomically) where a restart will find it.
    Checkpoint(Vec<u8>),
    /// The run is over for this learner (its history was sent).
    Finished(Result<Ending, AgentFailure>),
}

/// A learner's patience.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentOptions {
    /// How long the neighbours' reports are waited for once the round ended.
    pub wait_timeout: Duration,
    /// How long the learner waits with no input at all before it fails
    /// (and, at start, how long it waits for the arena).
    pub give_up: Duration,
}

impl Default for AgentOptions {
    fn default() -> Self {
        Self { wait_timeout: Duration::from_secs(10), give_up: Duration::from_secs(120) }
    }
}

/// The kinds of wait a learner makes, for its deadline.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Wait {
    /// At start, for the arena: `give_up` from `since`, whatever else comes.
    Arena { since: Duration },
    /// For the neighbours' reports: `wait_timeout` from `since` (or giving up).
    Reports { since: Duration },
    /// Anything else: `give_up` after the last input.
    Input,
}

impl AgentOptions {
    /// When a wait's timeout is due, the last input having come at `last_input`.
    fn deadline(&self, wait: Wait, last_input: Duration) -> Duration {
        let give_up = last_input + self.give_up;
        match wait {
            Wait::Arena { since } => since + self.give_up,
            Wait::Reports { since } => give_up.min(since + self.wait_timeout),
            Wait::Input => give_up,
        }
    }

    /// Whether the learner gives up waiting at `now`.
    fn gives_up(&self, wait: Wait, last_input: Duration, now: Duration) -> bool {
        match wait {
            Wait::Arena { since } => now >= since + self.give_up,
            Wait::Reports { .. } | Wait::Input => now >= last_input + self.give_up,
        }
    }
}

/// What a learner has heard and not used yet, by round.
#[derive(Default)]
struct Mailbox {
    starts: BTreeMap<u64, RoundStart>,
    ends: BTreeMap<u64, RoundEnd>,
    reports: BTreeMap<u64, BTreeMap<RobotId, RoundReport>>,
    assignments: BTreeMap<u64, Assignment>,
    ending: Option<Ending>,
    /// Robots whose agent's liveliness token is up.
    alive: BTreeSet<RobotId>,
    arena_up: bool,
    /// How many times the arena's token appeared: a new arena (after one
    /// was lost) must hear this agent's Ready again.
    arena_epoch: u64,
    /// When the last input came (what "giving up" counts from).
    last_input: Duration,
}

impl Mailbox {
    fn take(&mut self, now: Duration, input: Input) {
        self.last_input = now;
        match input {
            Input::Message(m) => match m {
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
                Message::Control(Control::Stop) => self.ending = Some(Ending::Stopped),
                _ => {}
            },
            Input::Stop => self.ending = Some(Ending::Stopped),
            Input::RobotUp(r) => {
                self.alive.insert(r);
            }
            Input::RobotGone(r) => {
                self.alive.remove(&r);
            }
            Input::ArenaUp => {
                self.arena_up = true;
                self.arena_epoch += 1;
            }
            Input::ArenaGone => {
                tracing::warn!("the arena is gone; waiting for it to come back");
                self.arena_up = false;
            }
        }
    }

    /// Whether every robot of `expected` that is alive reported `round`.
    fn reports_in(&self, round: u64, expected: &[RobotId]) -> bool {
        let reports = self.reports.get(&round);
        expected.iter().all(|n| !self.alive.contains(n) || reports.is_some_and(|r| r.contains_key(n)))
    }

    fn forget_before(&mut self, round: u64) {
        self.starts.retain(|&r, _| r >= round);
        self.ends.retain(|&r, _| r >= round);
        self.reports.retain(|&r, _| r >= round);
        self.assignments.retain(|&r, _| r >= round);
    }
}

/// Where an agent is in its round.
#[derive(Clone, Debug, PartialEq)]
enum Phase {
    Idle,
    /// At start: waiting for the arena's token (at most `give_up` from `since`).
    Arena {
        since: Duration,
    },
    /// A follower waiting for its coordinator's assignment.
    Assignment,
    /// Ready sent; waiting for a round start (or a new arena).
    Start {
        epoch: u64,
    },
    /// Taking part: answering readings until the round ends.
    Playing,
    /// Not taking part: waiting for the round to end.
    Watching,
    /// The round ended: waiting for the neighbours' reports.
    Reports {
        expected: Vec<RobotId>,
        since: Duration,
    },
    /// The arena went away mid-round: waiting for one to come back.
    ArenaBack,
    Over,
}

impl Phase {
    /// The kind of wait, if any.
    fn wait(&self) -> Option<Wait> {
        match self {
            Phase::Idle | Phase::Over => None,
            Phase::Arena { since } => Some(Wait::Arena { since: *since }),
            Phase::Reports { since, .. } => Some(Wait::Reports { since: *since }),
            _ => Some(Wait::Input),
        }
    }

    /// What is waited for, for the give-up error.
    fn waits_for(&self) -> &'static str {
        match self {
            Phase::Arena { .. } | Phase::ArenaBack => "arena",
            Phase::Assignment => "assignment",
            Phase::Start { .. } => "round start",
            Phase::Playing => "reading",
            Phase::Watching => "round end",
            Phase::Reports { .. } => "reports",
            Phase::Idle | Phase::Over => "input",
        }
    }
}

/// One robot's agent in the round protocol (see the module doc).
pub struct AgentMachine {
    session: AgentSession,
    options: AgentOptions,
    mail: Mailbox,
    phase: Phase,
    round: u64,
    /// The Ready this agent sent for the round it waits for.
    ready: Option<Ready>,
    /// Whether it takes part in the round in progress.
    taking_part: bool,
    /// A follower's current assignment: kept until its round is over, so
    /// that a round the arena abandoned runs again with it.
    assigned: Option<Assignment>,
    /// Robots whose reports it listens to.
    listening: BTreeSet<RobotId>,
    /// Iterations the last checkpoint holds.
    checkpointed: usize,
    /// Readings that arrived before their round started here (the arena's
    /// first reading can overtake its `RoundStart`).
    early: Vec<SensorReading>,
    actions: VecDeque<Action>,
}

impl AgentMachine {
    pub fn new(session: AgentSession, options: AgentOptions) -> Self {
        let checkpointed = session.history().len();
        Self {
            session,
            options,
            mail: Mailbox::default(),
            phase: Phase::Idle,
            round: 0,
            ready: None,
            taking_part: false,
            assigned: None,
            listening: BTreeSet::new(),
            checkpointed,
            early: Vec::new(),
            actions: VecDeque::new(),
        }
    }

    pub fn session(&self) -> &AgentSession {
        &self.session
    }

    pub fn robot(&self) -> RobotId {
        self.session.robot()
    }

    pub fn is_over(&self) -> bool {
        self.phase == Phase::Over
    }

    /// Starts: asks for the reports it needs, then waits for the arena. The
    /// driver subscribes to what [`poll`](Self::poll) asks before it says
    /// anything on the network.
    pub fn start(&mut self, now: Duration) {
        if self.phase != Phase::Idle {
            return;
        }
        self.mail.last_input = now;
        self.listen_to_neighbours();
        self.phase = Phase::Arena { since: now };
        self.advance(now);
    }

    pub fn poll(&mut self) -> Option<Action> {
        self.actions.pop_front()
    }

    /// When [`handle_timeout`](Self::handle_timeout) is due.
    pub fn deadline(&self) -> Option<Duration> {
        self.phase.wait().map(|w| self.options.deadline(w, self.mail.last_input))
    }

    pub fn handle(&mut self, now: Duration, input: Input) {
        if self.phase == Phase::Over {
            return;
        }
        if let Input::Message(Message::Reading(reading)) = input {
            if let Some(command) = self.answer_reading(now, &reading) {
                self.actions.push_back(Action::Send(Message::Command(command)));
            }
            return;
        }
        self.mail.take(now, input);
        self.advance(now);
    }

    pub fn handle_timeout(&mut self, now: Duration) {
        if self.phase == Phase::Over {
            return;
        }
        let give_up = self.phase.wait().is_some_and(|w| self.options.gives_up(w, self.mail.last_input, now));
        if give_up {
            let failure = AgentFailure::GaveUp { what: self.phase.waits_for(), waited: self.options.give_up };
            return self.fail(failure);
        }
        self.advance(now);
    }

    /// The step path: answers a reading of the round it plays at once
    /// (what [`handle`](Self::handle) does with a reading, without the
    /// action queue, for a driver that answers where readings arrive);
    /// holds one that overtook its round's start; drops one of an abandoned
    /// round.
    pub fn answer_reading(&mut self, now: Duration, reading: &SensorReading) -> Option<WheelCommand> {
        if self.phase == Phase::Over {
            return None;
        }
        self.mail.last_input = now;
        if self.phase == Phase::Playing && reading.round == self.round {
            return Some(self.session.command(reading));
        }
        // Held until its round starts here; dropped if it is from an
        // abandoned round, or from an arena that went away (a new arena
        // sends nothing before this agent, having seen it up, says Ready).
        let stale = match self.phase {
            Phase::Playing => reading.round < self.round,
            Phase::Arena { .. } | Phase::ArenaBack => true,
            _ => false,
        };
        if !stale {
            self.early.push(reading.clone());
        }
        None
    }

    fn fail(&mut self, failure: AgentFailure) {
        self.actions.push_back(Action::Finished(Err(failure)));
        self.phase = Phase::Over;
    }

    fn listen_to_neighbours(&mut self) {
        for &n in self.session.neighbour_robots() {
            if self.listening.insert(n) {
                self.actions.push_back(Action::Listen(n));
            }
        }
    }

    fn finish(&mut self, ending: Ending) {
        self.actions.push_back(Action::Send(Message::History(self.session.final_history())));
        self.actions.push_back(Action::Finished(Ok(ending)));
        self.phase = Phase::Over;
    }

    fn advance(&mut self, now: Duration) {
        if let Err(e) = self.try_advance(now) {
            self.fail(e.into());
        }
    }

    /// Moves through the round as far as what was heard allows.
    fn try_advance(&mut self, now: Duration) -> Result<(), SessionError> {
        loop {
            match self.phase.clone() {
                Phase::Idle | Phase::Over => return Ok(()),
                Phase::Arena { .. } | Phase::ArenaBack => {
                    if !self.mail.arena_up {
                        return Ok(());
                    }
                    self.next_round()?;
                }
                Phase::Assignment => {
                    if let Some(ending) = self.mail.ending {
                        self.finish(ending);
                        return Ok(());
                    }
                    let Some((&latest, _)) = self.mail.assignments.range(self.round..).next_back() else {
                        return Ok(());
                    };
                    // The latest one (a restarted follower catches up at once).
                    self.assigned = self.mail.assignments.remove(&latest);
                    self.say_ready()?;
                }
                Phase::Start { epoch } => {
                    if let Some(ending) = self.mail.ending {
                        self.finish(ending);
                        return Ok(());
                    }
                    if let Some(r) = self.mail.starts.range(self.round..).next().map(|(&r, _)| r) {
                        let start = self.mail.starts.remove(&r).expect("found it");
                        self.started(start)?;
                    } else if self.mail.arena_epoch != epoch {
                        self.next_round()?; // a new arena: say Ready again
                    } else {
                        return Ok(());
                    }
                }
                Phase::Playing | Phase::Watching => {
                    if let Some(end) = self.mail.ends.remove(&self.round) {
                        self.ended(now, end)?;
                    } else if let Some(ending) = self.mail.ending {
                        self.finish(ending);
                        return Ok(());
                    } else if !self.mail.arena_up {
                        // The arena went away mid-round: nothing of the round
                        // counts; it runs again when an arena is back.
                        self.session.abort();
                        self.early.clear();
                        self.phase = Phase::ArenaBack;
                    } else {
                        return Ok(());
                    }
                }
                Phase::Reports { expected, since } => {
                    let all_in = self.mail.reports_in(self.round, &expected);
                    let late = now >= since + self.options.wait_timeout;
                    if !(all_in || late || self.mail.ending.is_some()) {
                        return Ok(());
                    }
                    self.learn()?;
                    if let Some(ending) = self.mail.ending {
                        self.finish(ending);
                        return Ok(());
                    }
                    self.round += 1;
                    self.mail.forget_before(self.round);
                    self.next_round()?;
                }
            }
        }
    }

    /// The top of a round: a follower's assignment, then Ready.
    fn next_round(&mut self) -> Result<(), SessionError> {
        if let Some(ending) = self.mail.ending {
            self.finish(ending);
            return Ok(());
        }
        if self.session.is_follower() && self.assigned.as_ref().is_none_or(|a| a.round < self.round) {
            self.phase = Phase::Assignment;
            return Ok(());
        }
        self.say_ready()
    }

    fn say_ready(&mut self) -> Result<(), SessionError> {
        if let Some(a) = &self.assigned {
            self.round = a.round;
            self.session.assign(a);
        }
        let ready = self.session.prepare(self.round, &self.mail.alive)?;
        self.actions.push_back(Action::Send(Message::Ready(ready.clone())));
        self.ready = Some(ready);
        self.phase = Phase::Start { epoch: self.mail.arena_epoch };
        Ok(())
    }

    /// A round started (this one or a later one).
    fn started(&mut self, start: RoundStart) -> Result<(), SessionError> {
        self.round = start.round;
        if self.session.apply_ring_changes(&start)? {
            self.listen_to_neighbours();
        }
        if !self.session.in_swarm() {
            // Retired (or joining): sit the round out and say joining again.
            if self.ready.as_ref().is_some_and(|r| r.joining) {
                tracing::info!(robot = self.robot(), round = self.round, "waiting to rejoin the ring");
            }
            self.round += 1;
            self.mail.forget_before(self.round);
            return self.next_round();
        }
        let robot = self.robot();
        self.taking_part =
            start.robots.contains(&robot) && self.ready.as_ref().is_some_and(|r| r.round == self.round && !r.joining);
        if !self.taking_part {
            self.phase = Phase::Watching;
            return Ok(());
        }
        self.session.begin_round(&start)?;
        self.phase = Phase::Playing;
        let round = self.round;
        let mut early = std::mem::take(&mut self.early);
        early.retain(|r| r.round >= round);
        early.sort_by_key(|r| (r.round, r.step));
        for reading in early {
            let command = self.session.command(&reading);
            self.actions.push_back(Action::Send(Message::Command(command)));
        }
        Ok(())
    }

    /// The round ended: report, then wait for the neighbours' reports.
    fn ended(&mut self, now: Duration, end: RoundEnd) -> Result<(), SessionError> {
        if self.taking_part {
            self.early.clear();
            let report = self.session.finish(&end)?;
            self.actions.push_back(Action::Send(Message::Report(report)));
        }
        // Neighbours' reports of this round, from those that completed it
        // and live (one that died in the round sends none, even if a
        // restarted process with its id is already back; one dropped for a
        // missed deadline made no evaluation, so it has nothing to send).
        let expected: Vec<RobotId> =
            self.session.neighbour_robots().iter().copied().filter(|n| end.robots.contains(n)).collect();
        self.phase = Phase::Reports { expected, since: now };
        Ok(())
    }

    /// Takes in the neighbours' reports, checkpoints a completed iteration
    /// and says how far it is.
    fn learn(&mut self) -> Result<(), SessionError> {
        if let Some(reports) = self.mail.reports.remove(&self.round) {
            for report in reports.values() {
                self.session.receive(report)?;
            }
        }
        let iterations = self.session.history().len();
        if iterations > self.checkpointed {
            if let Some(bytes) = self.session.checkpoint() {
                self.actions.push_back(Action::Checkpoint(bytes));
            }
            self.checkpointed = iterations;
        }
        // After the neighbours' updates: an iteration they completed shows.
        self.actions.push_back(Action::Send(Message::Progress(self.session.progress(self.round))));
        Ok(())
    }
}

/// Where the coordinator is.
#[derive(Clone, Debug, PartialEq)]
enum CoordinatorPhase {
    Idle,
    Arena {
        since: Duration,
    },
    /// Every robot's agent must be there (and subscribed) before the first
    /// assignment, or it would miss it.
    Agents,
    /// Assignment sent; waiting for the round's end.
    End,
    Reports {
        end: RoundEnd,
        since: Duration,
    },
    Over,
}

/// The coordinator in the round protocol: hands out an assignment per
/// round, learns from the round's reports.
pub struct CoordinatorMachine {
    coordinator: Coordinator,
    robots: usize,
    options: AgentOptions,
    mail: Mailbox,
    phase: CoordinatorPhase,
    round: u64,
    actions: VecDeque<Action>,
}

impl CoordinatorMachine {
    pub fn new(coordinator: Coordinator, robots: usize, options: AgentOptions) -> Self {
        Self {
            coordinator,
            robots,
            options,
            mail: Mailbox::default(),
            phase: CoordinatorPhase::Idle,
            round: 0,
            actions: VecDeque::new(),
        }
    }

    pub fn coordinator(&self) -> &Coordinator {
        &self.coordinator
    }

    pub fn is_over(&self) -> bool {
        self.phase == CoordinatorPhase::Over
    }

    pub fn start(&mut self, now: Duration) {
        if self.phase == CoordinatorPhase::Idle {
            self.mail.last_input = now;
            self.phase = CoordinatorPhase::Arena { since: now };
            self.advance(now);
        }
    }

    pub fn poll(&mut self) -> Option<Action> {
        self.actions.pop_front()
    }

    pub fn deadline(&self) -> Option<Duration> {
        self.wait().map(|(w, _)| self.options.deadline(w, self.mail.last_input))
    }

    /// The kind of wait, and what is waited for.
    fn wait(&self) -> Option<(Wait, &'static str)> {
        match &self.phase {
            CoordinatorPhase::Idle | CoordinatorPhase::Over => None,
            CoordinatorPhase::Arena { since } => Some((Wait::Arena { since: *since }, "arena")),
            CoordinatorPhase::Agents => Some((Wait::Input, "agents")),
            CoordinatorPhase::End => Some((Wait::Input, "round end")),
            CoordinatorPhase::Reports { since, .. } => Some((Wait::Reports { since: *since }, "reports")),
        }
    }

    pub fn handle(&mut self, now: Duration, input: Input) {
        if self.phase == CoordinatorPhase::Over {
            return;
        }
        self.mail.take(now, input);
        self.advance(now);
    }

    pub fn handle_timeout(&mut self, now: Duration) {
        let Some((wait, what)) = self.wait() else {
            return;
        };
        if self.options.gives_up(wait, self.mail.last_input, now) {
            let failure = AgentFailure::GaveUp { what, waited: self.options.give_up };
            self.actions.push_back(Action::Finished(Err(failure)));
            self.phase = CoordinatorPhase::Over;
            return;
        }
        self.advance(now);
    }

    fn finish(&mut self, ending: Ending) {
        self.actions.push_back(Action::Send(Message::History(self.coordinator.final_history())));
        self.actions.push_back(Action::Finished(Ok(ending)));
        self.phase = CoordinatorPhase::Over;
    }

    fn advance(&mut self, now: Duration) {
        loop {
            match self.phase.clone() {
                CoordinatorPhase::Idle | CoordinatorPhase::Over => return,
                CoordinatorPhase::Arena { .. } => {
                    if !self.mail.arena_up {
                        return;
                    }
                    self.phase = CoordinatorPhase::Agents;
                }
                CoordinatorPhase::Agents => {
                    if let Some(ending) = self.mail.ending {
                        return self.finish(ending);
                    }
                    if self.mail.alive.len() < self.robots {
                        return;
                    }
                    self.assign();
                }
                CoordinatorPhase::End => {
                    if let Some(end) = self.mail.ends.remove(&self.round) {
                        self.phase = CoordinatorPhase::Reports { end, since: now };
                    } else if let Some(ending) = self.mail.ending {
                        return self.finish(ending);
                    } else {
                        return;
                    }
                }
                CoordinatorPhase::Reports { end, since } => {
                    let all_in = self.mail.reports_in(self.round, &end.robots);
                    if !(all_in || now >= since + self.options.wait_timeout || self.mail.ending.is_some()) {
                        return;
                    }
                    let reports: Vec<RoundReport> =
                        self.mail.reports.remove(&self.round).unwrap_or_default().into_values().collect();
                    if let Err(e) = self.coordinator.finish(&end, &reports) {
                        self.actions.push_back(Action::Finished(Err(e.into())));
                        self.phase = CoordinatorPhase::Over;
                        return;
                    }
                    self.round += 1;
                    self.mail.forget_before(self.round);
                    if let Some(ending) = self.mail.ending {
                        return self.finish(ending);
                    }
                    self.assign();
                }
            }
        }
    }

    /// Robots that come and go get work while they are there; a round the
    /// arena abandons is played again with the same assignment.
    fn assign(&mut self) {
        let robots: Vec<RobotId> = self.mail.alive.iter().copied().collect();
        let assignment = self.coordinator.assign(self.round, &robots);
        self.actions.push_back(Action::Send(Message::Assignment(assignment)));
        self.phase = CoordinatorPhase::End;
    }
}

/// What every learner's machine offers its driver: the agent process and
/// the in-process engine drive agents and the coordinator alike.
pub trait Learner: Send {
    fn start(&mut self, now: Duration);
    fn poll(&mut self) -> Option<Action>;
    fn deadline(&self) -> Option<Duration>;
    fn handle(&mut self, now: Duration, input: Input);
    fn handle_timeout(&mut self, now: Duration);
}

macro_rules! learner {
    ($t:ty) => {
        impl Learner for $t {
            fn start(&mut self, now: Duration) {
                <$t>::start(self, now)
            }
            fn poll(&mut self) -> Option<Action> {
                <$t>::poll(self)
            }
            fn deadline(&self) -> Option<Duration> {
                <$t>::deadline(self)
            }
            fn handle(&mut self, now: Duration, input: Input) {
                <$t>::handle(self, now, input)
            }
            fn handle_timeout(&mut self, now: Duration) {
                <$t>::handle_timeout(self, now)
            }
        }
    };
}
learner!(AgentMachine);
learner!(CoordinatorMachine);
