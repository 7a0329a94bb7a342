//! The agents' side of the round protocol (`docs/protocol.md`) as sans-IO
//! state machines: [`AgentMachine`] (one robot's agent, over an
//! [`AgentSession`]) and [`CoordinatorMachine`] (the coordinator of the
//! centralised algorithms, over a [`Coordinator`]). They take [`Input`]s
//! (a decoded message, a liveliness change, a stop) with the time as a
//! value, and return [`Action`]s (messages to publish, report keys to
//! listen to, checkpoints to write, the end of the run). What to wait for
//! next, when to give up, what an arena's loss means: all of it is decided
//! here. The agent process (`crate::node`) and the in-process engine
//! (`engine::inprocess`) are thin drivers over them.
//!
//! # Modules
//! `agent` holds [`AgentMachine`], `coordinator` [`CoordinatorMachine`];
//! this module what both share: inputs, actions, patience, the mailbox.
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

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use protocol::{Assignment, Control, Message, RobotId, RoundEnd, RoundReport, RoundStart};

use crate::session::SessionError;

mod agent;
mod coordinator;

pub use agent::AgentMachine;
pub use coordinator::CoordinatorMachine;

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
    /// Write this resume point (atomically) where a restart will find it:
    /// the agent gives up on the arena between rounds (`crate::session`'s
    /// `resume` module). Comes just before `Finished`.
    ResumePoint(Vec<u8>),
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
pub(crate) enum Wait {
    /// At start, for the arena: `give_up` from `since`, whatever else comes.
    Arena { since: Duration },
    /// For the neighbours' reports: `wait_timeout` from `since` (or giving up).
    Reports { since: Duration },
    /// Anything else: `give_up` after the last input.
    Input,
}

impl AgentOptions {
    /// When a wait's timeout is due, the last input having come at `last_input`.
    pub(crate) fn deadline(&self, wait: Wait, last_input: Duration) -> Duration {
        let give_up = last_input + self.give_up;
        match wait {
            Wait::Arena { since } => since + self.give_up,
            Wait::Reports { since } => give_up.min(since + self.wait_timeout),
            Wait::Input => give_up,
        }
    }

    /// Whether the learner gives up waiting at `now`.
    pub(crate) fn gives_up(&self, wait: Wait, last_input: Duration, now: Duration) -> bool {
        match wait {
            Wait::Arena { since } => now >= since + self.give_up,
            Wait::Reports { .. } | Wait::Input => now >= last_input + self.give_up,
        }
    }
}

/// What a learner has heard and not used yet, by round.
#[derive(Default)]
pub(crate) struct Mailbox {
    pub(crate) starts: BTreeMap<u64, RoundStart>,
    pub(crate) ends: BTreeMap<u64, RoundEnd>,
    pub(crate) reports: BTreeMap<u64, BTreeMap<RobotId, RoundReport>>,
    pub(crate) assignments: BTreeMap<u64, Assignment>,
    pub(crate) ending: Option<Ending>,
    /// Robots whose agent's liveliness token is up.
    pub(crate) alive: BTreeSet<RobotId>,
    pub(crate) arena_up: bool,
    /// How many times the arena's token appeared: a new arena (after one
    /// was lost) must hear this agent's Ready again.
    pub(crate) arena_epoch: u64,
    /// When the last input came (what "giving up" counts from).
    pub(crate) last_input: Duration,
}

impl Mailbox {
    pub(crate) fn take(&mut self, now: Duration, input: Input) {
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

    /// The live robots among `expected` whose report of `round` has not
    /// come (a gone one sends none).
    pub(crate) fn missing_reports(&self, round: u64, expected: &[RobotId]) -> Vec<RobotId> {
        let reports = self.reports.get(&round);
        expected
            .iter()
            .copied()
            .filter(|n| self.alive.contains(n) && !reports.is_some_and(|r| r.contains_key(n)))
            .collect()
    }

    pub(crate) fn forget_before(&mut self, round: u64) {
        self.starts.retain(|&r, _| r >= round);
        self.ends.retain(|&r, _| r >= round);
        self.reports.retain(|&r, _| r >= round);
        self.assignments.retain(|&r, _| r >= round);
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
