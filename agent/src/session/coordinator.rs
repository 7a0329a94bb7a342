//! The coordinator of the centralised algorithms ([`Coordinator`]).

use std::collections::BTreeMap;

use fitness::Scope;
use protocol::{AgentHistory, Assignment, AssignmentEntry, Learner, RobotId, RoundEnd, RoundReport};

use super::repeats::Repeats;
use super::{LearningConfig, SessionError, Team};
use crate::optim::{Belief, Group, IterationRecord, Request};

/// The coordinator of the centralised algorithms: it holds the whole swarm
/// and tells each robot what to run. Under PSO ocbaC (figure 11.1) it hands
/// distinct candidates to the robots; with a homogeneous team (chapter 9) it
/// hands the same candidate to all and scores it with the round's fitness.
pub struct Coordinator {
    team: Team,
    group: Group,
    metric_scope: Scope,
    /// What each robot was given in the current round, with the request it
    /// answers (`None` for filler).
    given: BTreeMap<RobotId, Option<Request>>,
    round: Option<u64>,
    /// The evaluations of samples not yet complete (`repeats-per-sample`).
    repeats: Repeats,
}

impl Coordinator {
    pub fn new(seed: u64, config: &LearningConfig) -> Result<Self, SessionError> {
        config.validate()?;
        config.check_learnable()?;
        let group = Group::new(&config.optimizer(), seed, 0, 1)?;
        Ok(Self {
            team: config.team,
            group,
            metric_scope: config.metric.scope(),
            given: BTreeMap::new(),
            round: None,
            repeats: Repeats::new(config.repeats_per_sample),
        })
    }

    /// What each of `robots` runs in `round`.
    pub fn assign(&mut self, round: u64, robots: &[RobotId]) -> Assignment {
        // Samples part way through their repeats run first, on the same robots.
        let requests = self.repeats.order(self.group.requests());
        self.given.clear();
        self.round = Some(round);
        let best = self.group.history().last().map(|r| r.best.clone());
        let filler = |best: &Option<Belief>, dimension: usize| match best {
            Some(b) => (Some(b.id), b.params.clone()),
            None => (None, vec![0.0; dimension]),
        };
        let dimension =
            requests.first().map(|r| r.params.len()).unwrap_or_else(|| best.as_ref().map_or(0, |b| b.params.len()));
        let mut entries = Vec::with_capacity(robots.len());
        for (i, &robot) in robots.iter().enumerate() {
            let request = match self.team {
                Team::Homogeneous => requests.first(),
                Team::Heterogeneous => requests.get(i),
            };
            let (candidate, params) = match request {
                Some(r) => (Some(r.candidate), r.params.clone()),
                None => filler(&best, dimension),
            };
            self.given.insert(robot, request.cloned());
            entries.push(AssignmentEntry { robot, candidate, params });
        }
        Assignment { round, entries, done: self.group.done() }
    }

    /// The round is over: tell the swarm what was measured. `reports` are the
    /// robots' reports of the round (any order; robots that died are absent).
    pub fn finish(&mut self, end: &RoundEnd, reports: &[RoundReport]) -> Result<(), SessionError> {
        let mut by_robot: Vec<&RoundReport> = reports.iter().filter(|r| r.round == end.round).collect();
        by_robot.sort_by_key(|r| r.robot);
        match self.team {
            Team::Homogeneous => {
                let Some(request) = self.given.values().flatten().next().cloned() else {
                    return Ok(());
                };
                let fitness = match self.metric_scope {
                    Scope::Global => {
                        end.global_fitness.ok_or(SessionError::MissingGlobalFitness { round: end.round })?
                    }
                    Scope::Local => {
                        let values: Vec<f64> =
                            by_robot.iter().filter_map(|r| r.evaluation.map(|e| e.fitness)).collect();
                        if values.is_empty() {
                            return Ok(()); // nobody survived to measure it: ask again
                        }
                        values.iter().sum::<f64>() / values.len() as f64
                    }
                };
                if let Some(sample) = self.repeats.add(&request, fitness) {
                    self.group.tell(&request, sample)?;
                }
            }
            Team::Heterogeneous => {
                for report in by_robot {
                    let (Some(Some(request)), Some(e)) = (self.given.get(&report.robot), report.evaluation) else {
                        continue;
                    };
                    if e.candidate == request.candidate
                        && let Some(sample) = self.repeats.add(request, e.fitness)
                    {
                        self.group.tell(request, sample)?;
                    }
                }
            }
        }
        self.given.clear();
        Ok(())
    }

    pub fn done(&self) -> bool {
        self.group.done()
    }

    pub fn history(&self) -> &[IterationRecord] {
        self.group.history()
    }

    /// The coordinator's history, as it hands it over at the end of a run.
    pub fn final_history(&self) -> AgentHistory {
        AgentHistory {
            learner: Learner::Coordinator,
            owns_particles: true,
            retired: false,
            evaluations: self.history().last().map_or(0, |r| r.evaluations),
            entries: self.history().iter().map(IterationRecord::to_entry).collect(),
            fillers: Vec::new(),
            // A coordinator's team learns with the global metric itself.
            globals: Vec::new(),
            final_state: self.group.final_state(),
            q_learning: None,
        }
    }
}
