//! The coordinator of the centralised algorithms in the round protocol
//! (see the parent module).

use std::collections::VecDeque;
use std::time::Duration;

use protocol::{Message, RobotId, RoundEnd, RoundReport};

use super::{Action, AgentFailure, AgentOptions, Ending, Input, Mailbox, Wait};
use crate::session::Coordinator;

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
                    let missing = self.mail.missing_reports(self.round, &end.robots);
                    if !(missing.is_empty() || now >= since + self.options.wait_timeout || self.mail.ending.is_some()) {
                        return;
                    }
                    if !missing.is_empty() && self.mail.ending.is_none() {
                        tracing::warn!(
                            round = self.round,
                            ?missing,
                            "reports did not come in time: going on without them"
                        );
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
