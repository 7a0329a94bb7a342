//! One robot's agent in the round protocol (see the parent module).

use std::collections::{BTreeSet, VecDeque};
use std::time::Duration;

use protocol::{Assignment, Message, Ready, RobotId, RoundEnd, RoundStart, SensorReading, WheelCommand};

use super::{Action, AgentFailure, AgentOptions, Ending, Input, Mailbox, Wait};
use crate::session::{AgentSession, SessionError};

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
        Self::at_round(session, options, 0)
    }

    /// A machine whose agent comes back at round `round`: the one its
    /// resume point names (`AgentSession::resume_at`).
    pub fn at_round(session: AgentSession, options: AgentOptions, round: u64) -> Self {
        let checkpointed = session.completed();
        Self {
            session,
            options,
            mail: Mailbox::default(),
            phase: Phase::Idle,
            round,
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
            // Between rounds, with nothing in flight: the whole state can be
            // kept, so that restarting every role resumes exactly here.
            if matches!(self.phase, Phase::Arena { .. } | Phase::ArenaBack | Phase::Start { .. })
                && let Some(bytes) = self.session.resume_point(self.round)
            {
                self.actions.push_back(Action::ResumePoint(bytes));
            }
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
                    let missing = self.mail.missing_reports(self.round, &expected);
                    let late = now >= since + self.options.wait_timeout;
                    if !(missing.is_empty() || late || self.mail.ending.is_some()) {
                        return Ok(());
                    }
                    if !missing.is_empty() && self.mail.ending.is_none() {
                        tracing::warn!(
                            robot = self.robot(),
                            round = self.round,
                            ?missing,
                            "neighbours' reports did not come in time: learning without them"
                        );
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
        let iterations = self.session.completed();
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
