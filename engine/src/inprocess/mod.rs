//! The in-process engine: a whole learning run in one process, over the
//! same state machines as the distributed run (`arena::machine`,
//! `agent::machine`) and no network.
//!
//! It is a driver and nothing else: a loop that moves each machine's
//! messages to the machines that would receive them over Zenoh (the same
//! subscriptions), one at a time, first in first out, so the order is
//! deterministic. The machines' clock is virtual: it stands still while
//! messages are in flight and jumps to the earliest deadline when none are
//! (a deadline in process means the protocol waits on purpose, such as a
//! resuming arena letting Readies arrive). For a given seed the distributed
//! lockstep run produces the same history; that is the test that the
//! protocol loses, duplicates and reorders nothing.
//!
//! Faults (`crate::faults`) strike at the halfway step of the first round
//! the swarm reaches their iteration: a killed agent's machine is dropped
//! (what it had not checkpointed is lost), a killed arena's round is
//! abandoned; restarts come at the first round boundary their delay, in
//! simulated seconds, has passed.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

use agent::machine::{self as learner, AgentFailure, AgentMachine, AgentOptions, CoordinatorMachine};
use agent::session::{AgentSession, Coordinator, SessionError};
use arena::ArenaError;
use arena::machine::{self as am, ArenaFailure, ArenaMachine, ArenaOptions, NoWatch};
use arena::session::ArenaSession;
use protocol::{AgentHistory, Learner, Message, RobotId, RoundEnd, RoundReport, WheelCommand};

use crate::experiment::Experiment;

mod kills;

use crate::faults::{Clock, FaultPlan, FaultSchedule};
use crate::observe::Steps;
pub use crate::observe::{Observer, Quiet, RoundSummary};
pub use crate::outcome::RunOutcome;
use crate::outcome::{assemble, checkpoint_history, learnt, simulated_seconds};
use crate::shutdown::Shutdown;

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Arena(#[from] ArenaError),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error(transparent)]
    Metric(#[from] fitness::MetricError),
    #[error("the arena failed")]
    ArenaFailed(#[source] ArenaFailure),
    #[error("robot {robot}'s agent failed")]
    AgentFailed { robot: RobotId, source: AgentFailure },
    #[error("the coordinator failed")]
    CoordinatorFailed(#[source] AgentFailure),
    #[error("the run did not finish within {rounds} rounds")]
    TooManyRounds { rounds: u64 },
    #[error("the run stalled at round {round}: no message in flight and no deadline")]
    Stalled { round: u64 },
    #[error("the run was stopped at round {round}")]
    Stopped { round: u64 },
}

/// Builds the arena's side of a run.
pub fn arena_session(exp: &Experiment, seed: u64) -> Result<ArenaSession, EngineError> {
    Ok(ArenaSession::new(
        &exp.arena,
        exp.robots,
        seed,
        exp.learning.metric.build_arena_global(&exp.learning.metric_config)?,
    )?)
}

/// Runs a whole learning experiment in this process.
pub fn run(exp: &Experiment, observer: &mut dyn Observer) -> Result<RunOutcome, EngineError> {
    run_with_faults(exp, &FaultPlan::default(), observer)
}

/// Runs a whole learning experiment in this process, carrying out `plan`
/// (see the module doc).
pub fn run_with_faults(
    exp: &Experiment,
    plan: &FaultPlan,
    observer: &mut dyn Observer,
) -> Result<RunOutcome, EngineError> {
    run_until(exp, plan, observer, &Shutdown::new())
}

/// [`run_with_faults`] that stops at the first round boundary after
/// `shutdown` is requested (with [`EngineError::Stopped`]).
pub fn run_until(
    exp: &Experiment,
    plan: &FaultPlan,
    observer: &mut dyn Observer,
    shutdown: &Shutdown,
) -> Result<RunOutcome, EngineError> {
    let mut engine = Engine::new(exp, plan)?;
    engine.run(observer, shutdown)?;
    engine.outcome()
}

/// A generous bound on the rounds a run may take (four times the
/// evaluations on the critical path, plus slack), so that a bug that stalls
/// the swarm fails instead of spinning.
pub fn round_limit(exp: &Experiment) -> u64 {
    let b = exp.budget();
    4 * b.evaluations.max(b.sequential_evaluations) + 100
}

/// What is in flight between the machines.
enum InFlight {
    Message(Message),
    /// The arena's readings of its current step (`ArenaMachine::readings`).
    Readings,
    /// A command, kept apart from the (much larger) other messages: the
    /// step path moves it without copying a whole `Message`.
    Command(WheelCommand),
}

/// A kill due in the round being played, at its halfway step.
struct DueKill {
    round: u64,
    kill: crate::faults::Kill,
}

/// The round that ended and waits for its summary (which comes once its
/// reports have been learnt from: at the next round's start, or the end).
struct Ended {
    end: RoundEnd,
    reports: Vec<RoundReport>,
}

/// The machines of a run and the messages between them.
struct Engine<'e> {
    exp: &'e Experiment,
    /// The machines' clock (see the module doc).
    now: Duration,
    arena: Option<ArenaMachine>,
    agents: BTreeMap<RobotId, AgentMachine>,
    coordinator: Option<CoordinatorMachine>,
    /// The robots whose reports each agent subscribed to.
    listening: BTreeMap<RobotId, BTreeSet<RobotId>>,
    /// Messages in flight, oldest first.
    queue: VecDeque<InFlight>,
    /// Each robot's last checkpoint: what a restarted agent resumes from,
    /// and what a dead one contributes to the swarm's history.
    checkpoints: BTreeMap<RobotId, Vec<u8>>,
    /// The histories the learners handed over at the end.
    histories: BTreeMap<Learner, AgentHistory>,
    schedule: FaultSchedule,
    strike: Option<DueKill>,
    /// Rounds whose time has passed (ended, abandoned, or without an arena).
    played: u64,
    /// Rounds the arena ended.
    rounds: u64,
    limit: u64,
    ended: Option<Ended>,
    /// The reports of the round in progress, as they were sent.
    reports: Vec<RoundReport>,
    /// Asked at each round's end.
    shutdown: Shutdown,
}

impl<'e> Engine<'e> {
    fn new(exp: &'e Experiment, plan: &FaultPlan) -> Result<Self, EngineError> {
        let mut engine = Self {
            exp,
            now: Duration::ZERO,
            arena: None,
            agents: BTreeMap::new(),
            coordinator: None,
            listening: BTreeMap::new(),
            queue: VecDeque::new(),
            checkpoints: BTreeMap::new(),
            histories: BTreeMap::new(),
            schedule: FaultSchedule::new(plan, Clock::Simulated),
            strike: None,
            played: 0,
            rounds: 0,
            limit: round_limit(exp) + 2 * plan.kills.len() as u64,
            ended: None,
            reports: Vec::new(),
            shutdown: Shutdown::new(),
        };
        if exp.learning.needs_coordinator() {
            let machine = CoordinatorMachine::new(Coordinator::new(exp.seed, &exp.learning)?, exp.robots, options());
            engine.coordinator = Some(machine);
        }
        for r in 0..exp.robots as RobotId {
            let session = AgentSession::new(r, exp.robots, exp.seed, &exp.learning)?;
            engine.agents.insert(r, AgentMachine::new(session, options()));
        }
        Ok(engine)
    }

    fn seconds(&self) -> f64 {
        simulated_seconds(self.exp, self.played)
    }

    fn run(&mut self, observer: &mut dyn Observer, shutdown: &Shutdown) -> Result<(), EngineError> {
        self.shutdown = shutdown.clone();
        // Every process up: the learners subscribe and say they are there,
        // then the arena appears.
        let robots: Vec<RobotId> = self.agents.keys().copied().collect();
        for &r in &robots {
            self.agents.get_mut(&r).expect("just made").start(self.now);
            self.collect_agent(r)?;
        }
        if let Some(c) = self.coordinator.as_mut() {
            c.start(self.now);
        }
        self.collect_coordinator()?;
        for &r in &robots {
            self.deliver_learners(learner::Input::RobotUp(r))?;
        }
        self.start_arena()?;
        loop {
            while let Some(in_flight) = self.queue.pop_front() {
                match in_flight {
                    InFlight::Message(message) => self.route(message, observer)?,
                    InFlight::Readings => self.readings()?,
                    InFlight::Command(command) => self.command(command, observer)?,
                }
            }
            if self.arena.as_ref().is_some_and(ArenaMachine::is_over) {
                break;
            }
            if self.arena.is_none() || self.agents.is_empty() {
                if self.agents.is_empty() && !self.schedule.restarts_pending() {
                    break; // nobody left and nobody coming back
                }
                // Time passes with nobody to play: rounds go by until a restart.
                self.played += 1;
                self.check_limit()?;
                self.restarts()?;
                continue;
            }
            self.wait_for_deadline(observer)?;
        }
        self.summarise(observer)
    }

    /// Nothing is in flight: the clock jumps to the earliest deadline and
    /// the machines due see it.
    fn wait_for_deadline(&mut self, observer: &mut dyn Observer) -> Result<(), EngineError> {
        let deadlines = self
            .arena
            .iter()
            .filter_map(ArenaMachine::deadline)
            .chain(self.agents.values().filter_map(|a| a.deadline()))
            .chain(self.coordinator.iter().filter_map(|c| c.deadline()));
        let Some(next) = deadlines.min() else {
            return Err(EngineError::Stalled { round: self.rounds });
        };
        self.now = self.now.max(next);
        let now = self.now;
        if let Some(a) = self.arena.as_mut().filter(|a| a.deadline().is_some_and(|d| d <= now)) {
            if observer.wants_steps() {
                a.handle_timeout_watched(now, &mut Steps(observer));
            } else {
                a.handle_timeout(now);
            }
            self.collect_arena()?;
        }
        let due: Vec<RobotId> =
            self.agents.iter().filter(|(_, a)| a.deadline().is_some_and(|d| d <= now)).map(|(&r, _)| r).collect();
        for r in due {
            self.agents.get_mut(&r).expect("listed").handle_timeout(now);
            self.collect_agent(r)?;
        }
        if let Some(c) = self.coordinator.as_mut().filter(|c| c.deadline().is_some_and(|d| d <= now)) {
            c.handle_timeout(now);
            self.collect_coordinator()?;
        }
        Ok(())
    }

    /// Delivers the arena's readings of the current step, each to its
    /// robot's agent, by reference (a kill due at this step strikes first).
    fn readings(&mut self) -> Result<(), EngineError> {
        let Some(arena) = self.arena.as_ref() else {
            return Ok(()); // they died with the arena
        };
        let step = arena.readings().first().map(|r| (r.round, r.step));
        if let (Some(strike), Some((round, step))) = (&self.strike, step)
            && strike.round == round
            && step >= self.exp.arena.steps_per_round() / 2
        {
            self.strike_now(step)?;
        }
        let Some(arena) = self.arena.as_ref() else {
            return Ok(());
        };
        let now = self.now;
        for reading in arena.readings() {
            if let Some(agent) = self.agents.get_mut(&reading.robot) {
                if let Some(command) = agent.answer_reading(now, reading) {
                    self.queue.push_back(InFlight::Command(command));
                }
                // (A reading only ever yields its command.)
                debug_assert!(agent.poll().is_none());
            }
        }
        Ok(())
    }

    /// Delivers a command to the arena.
    fn command(&mut self, command: WheelCommand, observer: &mut dyn Observer) -> Result<(), EngineError> {
        let now = self.now;
        let Some(a) = self.arena.as_mut() else {
            return Ok(()); // it died with the arena
        };
        if observer.wants_steps() {
            a.command(now, command, &mut Steps(observer));
        } else {
            a.command(now, command, &mut NoWatch);
        }
        self.collect_arena()
    }

    /// Delivers one message to the machines subscribed to its key.
    fn route(&mut self, message: Message, observer: &mut dyn Observer) -> Result<(), EngineError> {
        let now = self.now;
        match message {
            // The arena sends readings as `InFlight::Readings`; the view
            // stream is the arena process's, never sent in process.
            Message::Reading(_) | Message::View(_) | Message::Layout(_) => {}
            Message::Command(_) | Message::Ready(_) => self.deliver_arena(am::Input::Message(message), observer)?,
            Message::RoundStart(start) => {
                self.summarise(observer)?;
                self.plan_strike(start.round);
                self.deliver_agents(&Message::RoundStart(start))?;
            }
            Message::RoundEnd(end) => {
                self.rounds = self.rounds.max(end.round + 1);
                self.played += 1;
                self.check_limit()?;
                self.ended = Some(Ended { end: end.clone(), reports: Vec::new() });
                let message = Message::RoundEnd(end);
                self.deliver_agents(&message)?;
                self.deliver_coordinator(message)?;
                self.restarts()?;
            }
            Message::RunEnd(_) => {
                self.summarise(observer)?;
                self.deliver_agents(&message)?;
                self.deliver_coordinator(message)?;
            }
            Message::Report(report) => {
                self.reports.push(report.clone());
                let message = Message::Report(report);
                let from = match &message {
                    Message::Report(r) => r.robot,
                    _ => unreachable!(),
                };
                let listeners: Vec<RobotId> =
                    self.listening.iter().filter(|(_, l)| l.contains(&from)).map(|(&r, _)| r).collect();
                for r in listeners {
                    if let Some(a) = self.agents.get_mut(&r) {
                        a.handle(now, learner::Input::Message(message.clone()));
                        self.collect_agent(r)?;
                    }
                }
                self.deliver_coordinator(message)?;
            }
            Message::Assignment(_) => {
                self.deliver_arena(am::Input::Message(message.clone()), observer)?;
                self.deliver_agents(&message)?;
            }
            Message::History(h) => {
                self.histories.insert(h.learner, h);
            }
            Message::Progress(_) | Message::Neighbour(_) | Message::Control(_) => {}
        }
        Ok(())
    }

    fn check_limit(&self) -> Result<(), EngineError> {
        if self.played >= self.limit { Err(EngineError::TooManyRounds { rounds: self.limit }) } else { Ok(()) }
    }

    /// The summary of the round that ended, once its reports were learnt
    /// from (called at the next round's start and at the end).
    fn summarise(&mut self, observer: &mut dyn Observer) -> Result<(), EngineError> {
        let Some(mut ended) = self.ended.take() else {
            return Ok(());
        };
        let round = ended.end.round;
        ended.reports = std::mem::take(&mut self.reports).into_iter().filter(|r| r.round == round).collect();
        let so_far = self.learnt()?;
        let summary = RoundSummary {
            round,
            end: &ended.end,
            reports: &ended.reports,
            history: &so_far.history,
            evaluations: so_far.evaluations,
            simulated_seconds: self.seconds(),
        };
        if observer.round(&summary) && !self.shutdown.requested() {
            Ok(())
        } else {
            Err(EngineError::Stopped { round })
        }
    }

    /// The swarm's learning so far, from the live learners' state and the
    /// dead agents' checkpoints.
    fn learnt(&self) -> Result<crate::outcome::Learnt, EngineError> {
        let mut histories: Vec<AgentHistory> = self.agents.values().map(|a| a.session().final_history()).collect();
        if let Some(c) = &self.coordinator {
            histories.push(c.coordinator().final_history());
        }
        let dead = self.dead(&histories)?;
        Ok(learnt(&histories, &dead))
    }

    /// The checkpoint histories of the robots not among `histories`.
    fn dead(&self, histories: &[AgentHistory]) -> Result<Vec<AgentHistory>, EngineError> {
        if self.exp.learning.needs_coordinator() {
            return Ok(Vec::new());
        }
        let mut dead = Vec::new();
        for (&r, bytes) in &self.checkpoints {
            if !histories.iter().any(|h| h.learner == Learner::Robot(r)) {
                dead.push(checkpoint_history(self.exp, r, bytes)?);
            }
        }
        Ok(dead)
    }

    fn outcome(self) -> Result<RunOutcome, EngineError> {
        let histories: Vec<AgentHistory> = self.histories.values().cloned().collect();
        let dead = self.dead(&histories)?;
        let rounds = self.arena.as_ref().map_or(self.rounds, |a| a.round().max(self.rounds));
        let seconds = self.seconds();
        Ok(assemble(&histories, &dead, rounds, seconds, self.schedule.into_events()))
    }

    /// A new arena, knowing nothing but who is there.
    fn start_arena(&mut self) -> Result<(), EngineError> {
        let options = ArenaOptions {
            coordinator: self.exp.learning.needs_coordinator(),
            pacing: self.exp.arena.pacing,
            ..ArenaOptions::default()
        };
        let mut arena = ArenaMachine::new(arena_session(self.exp, self.exp.seed)?, self.exp.robots, options);
        arena.start(self.now);
        self.arena = Some(arena);
        self.collect_arena()?;
        let live: Vec<RobotId> = self.agents.keys().copied().collect();
        for r in live {
            self.deliver_arena(am::Input::AgentUp(r), &mut Quiet)?;
        }
        self.deliver_learners(learner::Input::ArenaUp)
    }

    fn deliver_arena(&mut self, input: am::Input, observer: &mut dyn Observer) -> Result<(), EngineError> {
        let now = self.now;
        let Some(a) = self.arena.as_mut() else {
            return Ok(());
        };
        if observer.wants_steps() {
            a.handle_watched(now, input, &mut Steps(observer));
        } else {
            a.handle_watched(now, input, &mut NoWatch);
        }
        self.collect_arena()
    }

    fn deliver_agent(&mut self, robot: RobotId, input: learner::Input) -> Result<(), EngineError> {
        if let Some(a) = self.agents.get_mut(&robot) {
            a.handle(self.now, input);
            self.collect_agent(robot)?;
        }
        Ok(())
    }

    fn deliver_agents(&mut self, message: &Message) -> Result<(), EngineError> {
        let robots: Vec<RobotId> = self.agents.keys().copied().collect();
        for r in robots {
            self.deliver_agent(r, learner::Input::Message(message.clone()))?;
        }
        Ok(())
    }

    fn deliver_coordinator(&mut self, message: Message) -> Result<(), EngineError> {
        if let Some(c) = self.coordinator.as_mut() {
            c.handle(self.now, learner::Input::Message(message));
            self.collect_coordinator()?;
        }
        Ok(())
    }

    /// A liveliness change every learner sees.
    fn deliver_learners(&mut self, input: learner::Input) -> Result<(), EngineError> {
        let robots: Vec<RobotId> = self.agents.keys().copied().collect();
        for r in robots {
            self.deliver_agent(r, input.clone())?;
        }
        if let Some(c) = self.coordinator.as_mut() {
            c.handle(self.now, input);
            self.collect_coordinator()?;
        }
        Ok(())
    }

    fn collect_arena(&mut self) -> Result<(), EngineError> {
        let Some(a) = self.arena.as_mut() else {
            return Ok(());
        };
        while let Some(action) = a.poll() {
            match action {
                am::Action::Send(m) => self.queue.push_back(InFlight::Message(m)),
                am::Action::SendReadings => self.queue.push_back(InFlight::Readings),
                am::Action::Finished(Ok(_)) => {}
                am::Action::Finished(Err(e)) => return Err(EngineError::ArenaFailed(e)),
            }
        }
        Ok(())
    }

    fn collect_agent(&mut self, robot: RobotId) -> Result<(), EngineError> {
        self.collect_learner(Learner::Robot(robot))
    }

    fn collect_coordinator(&mut self) -> Result<(), EngineError> {
        self.collect_learner(Learner::Coordinator)
    }

    /// Carries out a learner's actions: its messages go in flight, its
    /// subscriptions and checkpoints are kept.
    fn collect_learner(&mut self, who: Learner) -> Result<(), EngineError> {
        let machine: &mut dyn learner::Learner = match who {
            Learner::Robot(r) => match self.agents.get_mut(&r) {
                Some(a) => a,
                None => return Ok(()),
            },
            Learner::Coordinator => match self.coordinator.as_mut() {
                Some(c) => c,
                None => return Ok(()),
            },
        };
        while let Some(action) = machine.poll() {
            match (action, who) {
                (learner::Action::Send(m), _) => self.queue.push_back(InFlight::Message(m)),
                (learner::Action::Listen(n), Learner::Robot(r)) => {
                    self.listening.entry(r).or_default().insert(n);
                }
                (learner::Action::Checkpoint(bytes), Learner::Robot(r)) => {
                    self.checkpoints.insert(r, bytes);
                }
                (learner::Action::Listen(_) | learner::Action::Checkpoint(_), Learner::Coordinator) => {}
                // Nobody gives up in process: there is no clock to run out.
                (learner::Action::ResumePoint(_), _) => {}
                (learner::Action::Finished(Ok(_)), _) => {}
                (learner::Action::Finished(Err(source)), Learner::Robot(robot)) => {
                    return Err(EngineError::AgentFailed { robot, source });
                }
                (learner::Action::Finished(Err(e)), Learner::Coordinator) => {
                    return Err(EngineError::CoordinatorFailed(e));
                }
            }
        }
        Ok(())
    }
}

/// The learners' patience in process: the process defaults (deadlines only
/// matter when the protocol waits on purpose).
fn options() -> AgentOptions {
    AgentOptions::default()
}
