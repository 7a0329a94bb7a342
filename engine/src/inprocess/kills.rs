//! The fault schedule carried out in process: a kill strikes at the halfway
//! step of the first round the swarm reaches its iteration; restarts come
//! at the first round boundary their delay (simulated seconds) has passed.

use std::collections::BTreeSet;

use agent::machine::{self as learner, AgentMachine};
use agent::session::AgentSession;
use arena::machine as am;
use protocol::RobotId;

use super::{DueKill, Engine, EngineError, InFlight, Quiet, options};
use crate::faults::{Target, When};

impl Engine<'_> {
    /// Decides whether a kill strikes in round `round`.
    pub(super) fn plan_strike(&mut self, round: u64) {
        if !self.schedule.kills_pending() {
            return;
        }
        let iteration = self.learnt().map_or(0, |l| l.history.len() as u32);
        let agents: BTreeSet<RobotId> = self.agents.keys().copied().collect();
        let arena = self.arena.is_some();
        let kill = self.schedule.next_kill(iteration, |t| match t {
            Target::Robot(r) => agents.contains(&r),
            Target::Arena => arena,
        });
        self.strike = kill.map(|kill| DueKill { round, kill });
    }

    /// The strike of this round, at step `step`.
    pub(super) fn strike_now(&mut self, step: u32) -> Result<(), EngineError> {
        let Some(DueKill { round, kill }) = self.strike.take() else {
            return Ok(());
        };
        let iteration = self.learnt()?.history.len() as u32;
        let seconds = self.seconds() + step as f64 * self.exp.arena.step_seconds;
        self.schedule.struck(&kill, When { seconds, iteration, round, unix_ms: 0 });
        match kill.target {
            Target::Robot(r) => {
                // Gone with what it had not checkpointed.
                self.agents.remove(&r);
                self.listening.remove(&r);
                self.deliver_arena(am::Input::AgentGone(r), &mut Quiet)?;
                self.deliver_learners(learner::Input::RobotGone(r))?;
            }
            Target::Arena => {
                // Its messages in flight die with it; nothing of the round counts.
                self.arena = None;
                self.queue.retain(|m| !matches!(m, InFlight::Readings));
                self.played += 1;
                self.deliver_learners(learner::Input::ArenaGone)?;
            }
        }
        Ok(())
    }

    /// Starts what is due to restart at this round boundary.
    pub(super) fn restarts(&mut self) -> Result<(), EngineError> {
        for target in self.schedule.due_restarts(self.seconds()) {
            let iteration = self.learnt()?.history.len() as u32;
            let when = When { seconds: self.seconds(), iteration, round: self.rounds, unix_ms: 0 };
            match target {
                Target::Arena => {
                    self.start_arena()?;
                    self.schedule.restarted(target, None, when);
                }
                Target::Robot(r) => {
                    let (session, held) = match self.checkpoints.get(&r) {
                        Some(bytes) => {
                            let s = AgentSession::resume(r, self.exp.robots, self.exp.seed, &self.exp.learning, bytes)?;
                            let held = s.completed() as u32;
                            (s, Some(held))
                        }
                        None => (AgentSession::new(r, self.exp.robots, self.exp.seed, &self.exp.learning)?, None),
                    };
                    let mut machine = AgentMachine::new(session, options());
                    machine.start(self.now);
                    self.agents.insert(r, machine);
                    self.collect_agent(r)?;
                    // It sees who is there; everybody sees it.
                    let others: Vec<RobotId> = self.agents.keys().copied().filter(|&o| o != r).collect();
                    for o in others {
                        self.deliver_agent(r, learner::Input::RobotUp(o))?;
                    }
                    if self.arena.is_some() {
                        self.deliver_agent(r, learner::Input::ArenaUp)?;
                    }
                    self.deliver_learners(learner::Input::RobotUp(r))?;
                    self.deliver_arena(am::Input::AgentUp(r), &mut Quiet)?;
                    self.schedule.restarted(target, held, when);
                }
            }
        }
        Ok(())
    }
}
