//! The arena's side of the round protocol (`docs/protocol.md`) as a sans-IO
//! state machine: [`ArenaMachine`] takes [`Input`]s (a decoded message, an
//! agent's liveliness, a stop) and the time as a value, and returns
//! [`Action`]s (messages to publish, the end of the run). It owns the
//! start-up, the Ready barrier, the membership and ring changes, the steps
//! and their command deadline, and the coordinator's done flag; every
//! timeout's consequence is decided here. The arena process
//! (`crate::node`) and the in-process engine (`launch::engine`) are thin
//! drivers over it, which is why they make the same decisions.
//!
//! A driver calls [`start`](ArenaMachine::start) once, then
//! [`handle`](ArenaMachine::handle) for every input and
//! [`handle_timeout`](ArenaMachine::handle_timeout) when
//! [`deadline`](ArenaMachine::deadline) has passed, and after each call
//! carries out what [`poll`](ArenaMachine::poll) hands out, in order.
//!
//! # What the arena waits for, and what a timeout means
//! * **Joining**: every robot's agent, or (an arena restarted in a running
//!   experiment) a Ready naming a round after 0; at `join_timeout` it
//!   starts with the agents that are there (none: the run fails). When it
//!   resumes, it lets the other agents' Ready arrive for [`SETTLE`].
//! * **Ready barrier**: every live agent's Ready (see `Membership`); at
//!   `round_timeout` the round starts with those that answered and
//!   announces no ring change (a frontier might be missing). With nobody
//!   alive for `join_timeout`, the run ends with an error.
//! * **Steps**: each participant's command for the step; an agent whose
//!   liveliness goes, or whose command misses `command_timeout`, has its
//!   robot stopped (or removed) for the rest of the round.
//! * **Coordinator**: after each round, its assignment for the next one
//!   (which says whether the swarm is done), for at most `round_timeout`.

use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

use protocol::{Control, Message, RobotId, RoundStart, RunEnd, SensorReading, WheelCommand};

use crate::GroundTruth;
use crate::membership::Membership;
use crate::session::{ArenaSession, Pacing};

/// How long a resuming arena lets the running agents' Ready arrive before
/// it decides the round (it decides at once when every robot's agent is up
/// and has spoken). Long enough for agents that start with it (every role
/// restarted at once: their client sessions retry the connection about once
/// a second), short beside a round.
pub const SETTLE: Duration = Duration::from_secs(2);

/// How long the arena waits before it looks again when no agent was ready.
pub const RETRY: Duration = Duration::from_millis(100);

/// How long the arena waits between looks when no agent is alive.
pub const ALL_GONE_POLL: Duration = Duration::from_millis(20);

/// The arena's patience (the process takes them from its command line).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArenaOptions {
    /// A coordinator holds the swarm: the run ends when its assignment says
    /// the swarm is done.
    pub coordinator: bool,
    /// How long a step waits for a robot's command before its robot stops
    /// for the rest of the round.
    pub command_timeout: Duration,
    /// How long the arena waits for every agent at start (and, with nobody
    /// alive, before it gives up on the run).
    pub join_timeout: Duration,
    /// How long the Ready barrier (and the wait for an assignment) lasts
    /// before going on without the silent ones.
    pub round_timeout: Duration,
    pub pacing: Pacing,
}

impl Default for ArenaOptions {
    fn default() -> Self {
        Self {
            coordinator: false,
            command_timeout: Duration::from_secs(2),
            join_timeout: Duration::from_secs(60),
            round_timeout: Duration::from_secs(10),
            pacing: Pacing::Lockstep,
        }
    }
}

/// What reaches the arena.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// A decoded message (Ready, Command, Assignment, Control).
    Message(Message),
    /// A robot's agent appeared (its liveliness token).
    AgentUp(RobotId),
    /// A robot's agent went (token deleted).
    AgentGone(RobotId),
    /// The arena's own operator asked it to stop (a signal).
    Stop,
}

/// Why the run failed, as the arena sees it.
#[derive(Debug, thiserror::Error)]
pub enum ArenaFailure {
    #[error("every agent is gone, and none came back within {} ms", .waited.as_millis())]
    AllGone { waited: Duration },
    #[error("only {seen} of {expected} agents appeared within {} ms", .waited.as_millis())]
    JoinTimeout { seen: usize, expected: usize, waited: Duration },
    #[error(transparent)]
    World(#[from] crate::ArenaError),
}

/// What the driver does, in the order given.
#[derive(Debug)]
pub enum Action {
    /// Publish a message (round start and end, run end).
    Send(Message),
    /// Publish the current step's readings ([`ArenaMachine::readings`]),
    /// each on its robot's key. (Lent, not copied into the action: the
    /// in-process driver hands them to the agents by reference.)
    SendReadings,
    /// The run is over: the rounds played, or why it failed. The driver
    /// lets the last messages leave, then exits.
    Finished(Result<u64, ArenaFailure>),
}

/// Sees every control step before it is applied (the in-process engine's
/// trajectories); the arena process passes [`NoWatch`].
pub trait StepWatch {
    fn step(&mut self, truth: &GroundTruth, readings: &[SensorReading], commands: &[WheelCommand]);
}

/// A [`StepWatch`] that looks at nothing.
pub struct NoWatch;
impl StepWatch for NoWatch {
    fn step(&mut self, _: &GroundTruth, _: &[SensorReading], _: &[WheelCommand]) {}
}

/// Where the arena is in the protocol.
#[derive(Clone, Debug, PartialEq)]
enum Phase {
    /// Not started.
    Idle,
    /// Waiting for the agents to appear.
    Joining {
        until: Duration,
    },
    /// Resuming: waiting for the other running agents' Ready.
    Settling {
        until: Duration,
    },
    /// The Ready barrier of the next round.
    Barrier {
        until: Duration,
    },
    /// Looking again later (nobody ready, or nobody alive).
    Retry {
        until: Duration,
    },
    /// Waiting for the participants' commands of the current step.
    Stepping {
        until: Duration,
    },
    /// Real-time pacing: the next step starts at `until`.
    Pacing {
        until: Duration,
    },
    /// Waiting for the coordinator's assignment of the next round.
    Assignment {
        until: Duration,
    },
    Over,
}

/// The arena's side of the round protocol (see the module doc).
pub struct ArenaMachine {
    session: ArenaSession,
    options: ArenaOptions,
    /// Robots of the experiment.
    robots: usize,
    membership: Membership,
    /// Done flags of the coordinator's assignments, by round.
    assignment_done: BTreeMap<u64, bool>,
    stop: bool,
    phase: Phase,
    /// The round being decided or played.
    round: u64,
    /// Since when nobody at all has been alive.
    gone_since: Option<Duration>,
    /// The participants whose command for the current step is still awaited
    /// (indexed by robot).
    awaiting: Vec<bool>,
    waiting_for: usize,
    /// The commands of the current step.
    commands: Vec<WheelCommand>,
    /// When the round's first step began (real-time pacing).
    round_began: Duration,
    actions: VecDeque<Action>,
}

impl ArenaMachine {
    /// A machine for a run of `robots` robots over `session`.
    pub fn new(session: ArenaSession, robots: usize, options: ArenaOptions) -> Self {
        Self {
            session,
            options,
            robots,
            membership: Membership::new(),
            assignment_done: BTreeMap::new(),
            stop: false,
            phase: Phase::Idle,
            round: 0,
            gone_since: None,
            awaiting: vec![false; robots],
            waiting_for: 0,
            commands: Vec::with_capacity(robots),
            round_began: Duration::ZERO,
            actions: VecDeque::new(),
        }
    }

    /// The session it plays (ground truth for trajectories, the world).
    pub fn session(&self) -> &ArenaSession {
        &self.session
    }

    /// The readings of the current step, in robot order (what
    /// [`Action::SendReadings`] publishes).
    pub fn readings(&self) -> &[SensorReading] {
        self.session.view().1
    }

    /// The round being decided or played.
    pub fn round(&self) -> u64 {
        self.round
    }

    /// Whether the run is over.
    pub fn is_over(&self) -> bool {
        self.phase == Phase::Over
    }

    /// Starts the run: the arena waits for its agents.
    pub fn start(&mut self, now: Duration) {
        if self.phase == Phase::Idle {
            self.phase = Phase::Joining { until: now + self.options.join_timeout };
            self.advance(now, &mut NoWatch);
        }
    }

    /// The next action to carry out.
    pub fn poll(&mut self) -> Option<Action> {
        self.actions.pop_front()
    }

    /// When [`handle_timeout`](Self::handle_timeout) is due, if anything is
    /// waited for.
    pub fn deadline(&self) -> Option<Duration> {
        match self.phase {
            Phase::Idle | Phase::Over => None,
            Phase::Joining { until }
            | Phase::Settling { until }
            | Phase::Barrier { until }
            | Phase::Retry { until }
            | Phase::Stepping { until }
            | Phase::Pacing { until }
            | Phase::Assignment { until } => Some(until),
        }
    }

    /// Takes one input.
    pub fn handle(&mut self, now: Duration, input: Input) {
        self.handle_watched(now, input, &mut NoWatch);
    }

    /// Takes one input; `watch` sees a step that it completes.
    pub fn handle_watched(&mut self, now: Duration, input: Input, watch: &mut dyn StepWatch) {
        if self.phase == Phase::Over {
            return;
        }
        match input {
            Input::AgentUp(robot) => {
                tracing::info!(robot, "agent up");
                self.membership.appeared(robot);
            }
            Input::AgentGone(robot) => {
                tracing::warn!(robot, "agent gone");
                self.membership.gone(robot);
                // A killed agent's token goes within milliseconds: its robot
                // stops now rather than at the command deadline.
                if matches!(self.phase, Phase::Stepping { .. } | Phase::Pacing { .. })
                    && self.session.participants().contains(&robot)
                {
                    tracing::warn!(robot, round = self.round, "agent gone mid-round: robot stops for this round");
                    self.unawait(robot);
                    self.session.drop_robot(robot);
                }
            }
            Input::Stop | Input::Message(Message::Control(Control::Stop)) => self.stop = true,
            Input::Message(Message::Ready(ready)) => self.membership.ready(ready),
            Input::Message(Message::Assignment(a)) => {
                self.assignment_done.insert(a.round, a.done);
            }
            Input::Message(Message::Command(c)) => return self.command(now, c, watch),
            Input::Message(_) => {}
        }
        self.advance(now, watch);
    }

    /// The step path: a robot's command (what [`handle`](Self::handle)
    /// does with one, for a driver that holds commands apart from the other
    /// messages); `watch` sees the step it completes. A command of another
    /// round or step, of a robot not in the round, or a second one, is
    /// ignored.
    pub fn command(&mut self, now: Duration, c: WheelCommand, watch: &mut dyn StepWatch) {
        if matches!(self.phase, Phase::Stepping { .. })
            && c.round == self.round
            && c.step == self.session.step()
            && self.unawait(c.robot)
        {
            self.commands.push(c);
            if self.waiting_for == 0 {
                self.advance(now, watch);
            }
        }
    }

    /// The deadline passed (calling it early does no harm).
    pub fn handle_timeout(&mut self, now: Duration) {
        self.handle_timeout_watched(now, &mut NoWatch);
    }

    /// [`handle_timeout`](Self::handle_timeout); `watch` sees a step that it
    /// completes.
    pub fn handle_timeout_watched(&mut self, now: Duration, watch: &mut dyn StepWatch) {
        self.advance(now, watch);
    }

    /// Stops waiting for `robot`'s command; whether it was awaited.
    fn unawait(&mut self, robot: RobotId) -> bool {
        match self.awaiting.get_mut(robot as usize) {
            Some(w) if *w => {
                *w = false;
                self.waiting_for -= 1;
                true
            }
            _ => false,
        }
    }

    fn send(&mut self, message: Message) {
        self.actions.push_back(Action::Send(message));
    }

    /// Ends the run (after a RunEnd for the agents and the launcher).
    fn end(&mut self, completed: bool, failure: Option<ArenaFailure>) {
        let rounds = self.round;
        tracing::info!(rounds, completed, "run over");
        self.send(Message::RunEnd(RunEnd { rounds, completed }));
        self.actions.push_back(Action::Finished(failure.map_or(Ok(rounds), Err)));
        self.phase = Phase::Over;
    }

    fn fail(&mut self, failure: ArenaFailure) {
        self.actions.push_back(Action::Finished(Err(failure)));
        self.phase = Phase::Over;
    }

    /// Moves through the phases as far as what is known allows.
    fn advance(&mut self, now: Duration, watch: &mut dyn StepWatch) {
        loop {
            match self.phase.clone() {
                Phase::Idle | Phase::Over => return,
                Phase::Joining { until } => {
                    let running = self.membership.latest_round().is_some_and(|r| r > 0);
                    if self.stop {
                        return self.end(false, None);
                    }
                    if !(self.membership.alive().len() >= self.robots || running || now >= until) {
                        return;
                    }
                    if running {
                        self.phase = Phase::Settling { until: now + SETTLE };
                    } else if !self.joined(now) {
                        return;
                    }
                }
                Phase::Settling { until } => {
                    if self.stop {
                        return self.end(false, None);
                    }
                    let settled = self.membership.complete() && self.membership.alive().len() >= self.robots;
                    if !(settled || now >= until) {
                        return;
                    }
                    if !self.joined(now) {
                        return;
                    }
                }
                Phase::Barrier { until } => {
                    if !(self.membership.complete() || now >= until || self.stop) {
                        return;
                    }
                    if !self.start_round(now) {
                        return;
                    }
                }
                Phase::Retry { until } => {
                    if !(now >= until || self.stop) {
                        return;
                    }
                    self.phase = Phase::Barrier { until: now + self.options.round_timeout };
                }
                Phase::Stepping { until } => {
                    if self.waiting_for > 0 && now < until {
                        return;
                    }
                    for robot in 0..self.awaiting.len() as RobotId {
                        if self.unawait(robot) {
                            tracing::warn!(
                                robot,
                                round = self.round,
                                step = self.session.step(),
                                "no command before the deadline: robot stops for this round"
                            );
                            self.session.drop_robot(robot);
                        }
                    }
                    self.commands.sort_by_key(|c| c.robot);
                    {
                        let (truth, readings) = self.session.view();
                        watch.step(truth, readings, &self.commands);
                    }
                    self.session.apply_commands(&self.commands);
                    let step = self.session.step();
                    if self.session.round_over() {
                        self.end_round(now);
                    } else if self.options.pacing == Pacing::RealTime {
                        let period = Duration::from_secs_f64(self.session.config().step_seconds);
                        self.phase = Phase::Pacing { until: self.round_began + period * step };
                    } else {
                        self.begin_step(now);
                    }
                }
                Phase::Pacing { until } => {
                    if now < until {
                        return;
                    }
                    self.begin_step(now);
                }
                Phase::Assignment { until } => {
                    let known = self.assignment_done.get(&self.round).copied();
                    if known.is_none() && now < until {
                        return;
                    }
                    let round = self.round;
                    self.assignment_done.retain(|&r, _| r >= round);
                    if known == Some(true) {
                        return self.end(true, None);
                    }
                    self.between_rounds(now);
                }
            }
        }
    }

    /// Start-up is over: decides where the run begins. Returns whether the
    /// machine went on (not failed).
    fn joined(&mut self, now: Duration) -> bool {
        let alive = self.membership.alive().len();
        if alive == 0 {
            self.fail(ArenaFailure::JoinTimeout { seen: 0, expected: self.robots, waited: self.options.join_timeout });
            return false;
        }
        if alive < self.robots {
            tracing::warn!(
                alive,
                robots = self.robots,
                "starting without every agent: the missing ones can join later"
            );
        }
        self.round = self.membership.latest_round().unwrap_or(0);
        if self.round > 0 {
            tracing::info!(round = self.round, "resuming a running experiment");
            self.membership.adopt_retired(self.round);
        }
        for r in 0..self.robots as RobotId {
            self.membership.missing(r);
        }
        self.phase = Phase::Barrier { until: now + self.options.round_timeout };
        true
    }

    /// The barrier is over (complete, timed out or stopped): starts the
    /// round, or decides to wait, or ends the run. Returns whether to go on
    /// advancing.
    fn start_round(&mut self, now: Duration) -> bool {
        if self.stop {
            self.end(false, None);
            return false;
        }
        if self.membership.alive().is_empty() {
            let since = *self.gone_since.get_or_insert(now);
            if now.saturating_sub(since) >= self.options.join_timeout {
                let waited = self.options.join_timeout;
                self.end(false, Some(ArenaFailure::AllGone { waited }));
                return false;
            }
            self.phase = Phase::Retry { until: now + ALL_GONE_POLL };
            return true;
        }
        self.gone_since = None;
        // Agents ahead of this arena (it was restarted, and decided its round
        // before their Ready came): resume where they are.
        if let Some(latest) = self.membership.latest_round().filter(|&r| r > self.round) {
            tracing::info!(round = latest, "resuming a running experiment");
            self.round = latest;
        }
        let complete = self.membership.complete();
        if !complete {
            let silent: Vec<RobotId> = self.membership.silent().collect();
            tracing::warn!(round = self.round, ?silent, "the Ready barrier timed out: the round starts without them");
        }
        let plan = self.membership.plan(self.round, complete);
        // The run is over when every learner is done, or (with a
        // coordinator) when its assignment says so.
        if !self.options.coordinator && plan.done {
            self.end(true, None);
            return false;
        }
        if plan.participants.is_empty() && plan.changes.is_empty() {
            tracing::warn!(round = self.round, "no agent is ready; waiting");
            self.phase = Phase::Retry { until: now + RETRY };
            return true;
        }
        for c in &plan.changes {
            tracing::warn!(robot = c.robot, kind = ?c.kind, at = c.at, round = self.round, "ring change");
        }
        if let Err(e) = self.session.start_round(self.round, &plan.participants) {
            self.fail(e.into());
            return false;
        }
        let start = RoundStart {
            round: self.round,
            robots: self.session.participants().to_vec(),
            steps: self.session.steps(),
            step_seconds: self.session.config().step_seconds,
            changes: plan.changes,
            retired: plan.retired,
        };
        self.send(Message::RoundStart(start));
        // (A round with nobody in it still carries ring changes: robots that
        // rejoin while every other agent is gone.)
        if self.session.participants().is_empty() {
            self.end_round(now);
        } else {
            self.round_began = now;
            self.begin_step(now);
        }
        true
    }

    /// Sends the current step's readings and waits for the commands.
    fn begin_step(&mut self, now: Duration) {
        self.commands.clear();
        self.waiting_for = 0;
        for &r in self.session.participants() {
            self.awaiting[r as usize] = true;
        }
        self.waiting_for = self.session.participants().len();
        self.session.readings();
        self.actions.push_back(Action::SendReadings);
        self.phase = Phase::Stepping { until: now + self.options.command_timeout };
    }

    fn end_round(&mut self, now: Duration) {
        let end = self.session.end_round();
        self.send(Message::RoundEnd(end));
        self.round += 1;
        if self.options.coordinator {
            self.phase = Phase::Assignment { until: now + self.options.round_timeout };
        } else {
            self.between_rounds(now);
        }
    }

    fn between_rounds(&mut self, now: Duration) {
        if self.stop {
            self.end(false, None);
        } else {
            self.phase = Phase::Barrier { until: now + self.options.round_timeout };
        }
    }
}
