//! What a watcher of a distributed run hears of it, whoever it is (the
//! launcher, `swarm collect`, the viewer, the tests' watcher): the rounds
//! ended, each robot's progress and best, the learners' histories and the
//! run's end, and what they say of the swarm. Sans-IO: the watcher passes
//! in the messages it received.

use std::collections::BTreeMap;

use protocol::{AgentHistory, Learner, Message, Progress, RobotId, RunEnd};

/// A run as its messages tell it.
#[derive(Clone, Debug, Default)]
pub struct RunWatch {
    /// Rounds ended so far (the last round end seen + 1).
    pub rounds: u64,
    /// Each robot's latest progress.
    pub progress: BTreeMap<RobotId, Progress>,
    /// Each robot's latest best estimate that has samples, with them (a
    /// progress without samples leaves it as it was).
    pub bests: BTreeMap<RobotId, (f64, u64)>,
    /// The histories handed over, by learner.
    pub histories: BTreeMap<Learner, AgentHistory>,
    /// The latest end of the run heard.
    pub run_end: Option<RunEnd>,
}

impl RunWatch {
    /// Takes in a message of the run: round ends, progress, histories and
    /// the run's end (the others say nothing of this).
    pub fn take(&mut self, message: Message) {
        match message {
            Message::RoundEnd(e) => self.rounds = self.rounds.max(e.round + 1),
            Message::Progress(p) => {
                if p.best_samples > 0 {
                    self.bests.insert(p.robot, (p.best_estimate, p.best_samples));
                }
                self.progress.insert(p.robot, p);
            }
            Message::History(h) => {
                self.histories.insert(h.learner, h);
            }
            Message::RunEnd(e) => self.run_end = Some(e),
            _ => {}
        }
    }

    /// The swarm's iteration: the least of the progress of the robots that
    /// still take part (`takes_part`; a dead or hung robot's progress stays
    /// where it stopped), `None` before any of them reported.
    pub fn swarm_iteration(&self, takes_part: impl Fn(RobotId) -> bool) -> Option<u32> {
        self.progress.iter().filter(|(r, _)| takes_part(**r)).map(|(_, p)| p.iteration).min()
    }

    /// [`RunWatch::swarm_iteration`], 0 before any.
    pub fn iteration(&self, takes_part: impl Fn(RobotId) -> bool) -> u32 {
        self.swarm_iteration(takes_part).unwrap_or(0)
    }

    /// Evaluations made so far, over every robot.
    pub fn evaluations(&self) -> u64 {
        self.progress.values().map(|p| p.evaluations).sum()
    }

    /// The best estimate any robot reports, with its samples.
    pub fn best(&self) -> Option<(f64, u64)> {
        self.bests.values().copied().max_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// Evaluations the robots ran for the optimiser, from the histories
    /// handed over (the coordinator's counts none of its own).
    pub fn history_evaluations(&self) -> u64 {
        self.histories.values().filter(|h| !h.is_coordinator()).map(|h| h.evaluations).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{RoundEnd, RunEnd};

    fn progress(robot: RobotId, iteration: u32, evaluations: u64, best: (f64, u64)) -> Message {
        Message::Progress(Progress {
            robot,
            round: 0,
            iteration,
            evaluations,
            best_estimate: best.0,
            best_samples: best.1,
        })
    }

    #[test]
    fn the_swarm_is_at_its_slowest_robots_iteration_and_its_best_robots_estimate() {
        let mut watch = RunWatch::default();
        assert_eq!((watch.iteration(|_| true), watch.evaluations(), watch.best()), (0, 0, None));
        for round in [3, 1] {
            watch.take(Message::RoundEnd(RoundEnd { round, robots: vec![], global_fitness: None }));
        }
        assert_eq!(watch.rounds, 4, "the last round end seen + 1, whatever the order");
        watch.take(progress(0, 5, 10, (0.4, 3)));
        watch.take(progress(1, 2, 7, (0.9, 2)));
        watch.take(progress(2, 4, 1, (2.0, 0)));
        assert_eq!(watch.iteration(|_| true), 2);
        assert_eq!(watch.iteration(|r| r != 1), 4, "a robot that left does not hold the swarm back");
        assert_eq!(watch.evaluations(), 18);
        assert_eq!(watch.best(), Some((0.9, 2)), "an estimate without samples is no best");
        watch.take(progress(1, 6, 9, (0.5, 4)));
        assert_eq!(watch.iteration(|_| true), 4, "the latest progress counts");
        assert_eq!(watch.best(), Some((0.5, 4)), "the latest best counts");
        watch.take(progress(1, 7, 10, (3.0, 0)));
        assert_eq!(watch.best(), Some((0.5, 4)), "a progress without samples keeps the robot's best");
        assert_eq!(watch.swarm_iteration(|r| r > 5), None, "nobody reported");
        assert_eq!(watch.run_end, None);
        watch.take(Message::RunEnd(RunEnd { rounds: 9, completed: true }));
        assert_eq!(watch.run_end.map(|e| e.rounds), Some(9));
    }
}
