//! One robot's agent in a learning run ([`AgentSession`]): what the robot
//! runs in a round ([`Job`]), what answers its readings, and the
//! re-evaluations it runs while it has nothing to evaluate
//! ([`FillerEvaluation`]).

use fitness::{LocalMetric, ObstacleAvoidance, Scope};
use protocol::{
    AgentHistory, Assignment, AssignmentEntry, CandidateId, ChangeKind, Evaluation, FillerRecord, Learner,
    NeighbourUpdate, Progress, QHistory, Ready, RobotId, RoundEnd, RoundReport, RoundStart, SensorReading, Stream,
    WheelCommand, WheelSpeeds, rng_for,
};
use serde::{Deserialize, Serialize};

use super::repeats::Repeats;
use super::resume::ResumePoint;
use super::{LearningConfig, SessionError};
use crate::controllers::Controller;
use crate::optim::checkpoint::CheckpointError;
use crate::optim::{Group, IterationRecord, Request};
use crate::qlearn::{Episode, QLearner};

/// What a robot runs in a round.
#[derive(Clone, Debug, PartialEq)]
pub enum Job {
    /// An evaluation its own optimiser asked for.
    Request(Request),
    /// What the coordinator assigned.
    Assigned { candidate: CandidateId, params: Vec<f64> },
    /// Nothing to evaluate (its particles wait for neighbours, or are done):
    /// the robot re-evaluates its best candidate rather than idle, so the
    /// others still share the arena with a moving robot. `candidate` is
    /// `None` before any best exists: the robot then stands still.
    Filler { candidate: Option<CandidateId>, params: Vec<f64> },
    /// A robot that does not learn runs its fixed controller (figure 8.5's
    /// control experiment, `learning.learners`).
    Fixed { params: Vec<f64> },
    /// A Q-learner's episode (section 8.2.2): one evaluation span of
    /// learning, or, once its learning time is used up (`learn` false),
    /// of its frozen greedy policy, which is not counted.
    Episode { learn: bool },
}

impl Job {
    fn params(&self) -> &[f64] {
        match self {
            Job::Request(r) => &r.params,
            Job::Assigned { params, .. } => params,
            Job::Filler { params, .. } => params,
            Job::Fixed { params } => params,
            Job::Episode { .. } => &[],
        }
    }
}

/// What answers a robot's readings during a round: its controller and its
/// local metric (which sees every reading and command).
struct Stepper {
    robot: RobotId,
    controller: Option<Box<dyn Controller>>,
    metric: Option<Box<dyn LocalMetric>>,
    /// Nothing to run (no candidate yet): the wheels stay still.
    idle: bool,
    /// A Q-learner's episode in progress (instead of `controller`).
    learning: Option<Learning>,
}

/// A Q-learner's episode as it answers readings: the episode, the per-step
/// reward of the previous action, the length of the round.
struct Learning {
    episode: Episode,
    reward: ObstacleAvoidance,
    previous: Option<WheelSpeeds>,
    seconds: f64,
}

impl Stepper {
    /// The wheel command answering one reading.
    fn command(&mut self, reading: &SensorReading) -> WheelCommand {
        let speeds = match (self.learning.as_mut(), self.controller.as_mut()) {
            (Some(l), _) => {
                let reward = l.previous.map(|p| l.reward.reward(reading, p.left, p.right));
                let speeds = l.episode.step(reading, reward);
                l.previous = Some(speeds);
                speeds
            }
            (None, Some(c)) if !self.idle => c.step(reading),
            _ => Default::default(),
        };
        if let Some(m) = self.metric.as_mut() {
            m.observe(reading, speeds.left, speeds.right);
        }
        WheelCommand { robot: self.robot, round: reading.round, step: reading.step, speeds }
    }
}

/// A re-evaluation a robot ran while it had nothing to evaluate. Kept for
/// the run's report, never fed to the optimiser: the evaluation budget and
/// the history stay those of the algorithm.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct FillerEvaluation {
    pub round: u64,
    pub candidate: CandidateId,
    pub fitness: f64,
}

/// A robot's Q-learner (section 8.2.2) between episodes, with the reward
/// its episodes learn from.
struct QAgent {
    learner: QLearner,
    reward: ObstacleAvoidance,
}

/// What kind of agent a robot is in a learning run: it holds exactly what
/// that kind needs, so no combination of optional fields can say two things.
enum Role {
    /// Hosts its share of the swarm's particles (ring PSO / OCBA, or
    /// ocbaC's central machine): the distributed algorithms 3.1 and 3.2.
    Particles(Group),
    /// Runs what a coordinator assigns and holds nothing of its own
    /// (the centralised baselines of section 3.3).
    Follower,
    /// Does not learn: always runs these parameters (figure 8.5's control
    /// robots, `learning.learners` fewer than the robots).
    Fixed(Vec<f64>),
    /// A Q-learner instead of particles (section 8.2.2, `learning.learner`).
    QLearner(QAgent),
}

impl Role {
    /// The kind of robot `robot` is: a Q-learner whenever the run learns
    /// with Q-learning, else fixed beyond the learners, else a follower
    /// when the algorithm needs a coordinator, else a particle host.
    fn choose(robot: RobotId, seed: u64, config: &LearningConfig, learners: usize) -> Result<Self, SessionError> {
        if let Some(params) = config.q_params()? {
            let reward = config.metric.step_reward(&config.metric_config)?.expect("validated: a per-step reward");
            let mut init = rng_for(seed, Stream::QLearning, robot as u64, u64::MAX);
            return Ok(Role::QLearner(QAgent { learner: QLearner::new(params, &mut init), reward }));
        }
        if robot as usize >= learners {
            return Ok(Role::Fixed(config.fixed_params.clone().unwrap_or_default()));
        }
        if config.needs_coordinator() {
            return Ok(Role::Follower);
        }
        Ok(Role::Particles(Group::new(&config.optimizer(), seed, robot as usize, learners)?))
    }
}

/// One robot's agent in a learning run.
pub struct AgentSession {
    robot: RobotId,
    robots: usize,
    seed: u64,
    /// The robots that learn, 0..learners: the particles are dealt over
    /// them (all robots unless `learning.learners` says fewer).
    learners: usize,
    config: LearningConfig,
    /// What kind of agent this robot is, with what that kind holds.
    role: Role,
    /// Robots hosting ring neighbours of this robot's particles, ascending.
    neighbours: Vec<RobotId>,
    assignment: Option<(u64, AssignmentEntry)>,
    prepared: Option<(u64, Job)>,
    /// The controller and local metric of the round in progress: what
    /// answers readings.
    stepper: Stepper,
    evaluations: u64,
    fillers: Vec<FillerEvaluation>,
    /// The round's global metric for each evaluation of a local-metric
    /// learner, where the arena measures one (`AgentHistory::globals`).
    globals: Vec<FillerEvaluation>,
    rounds: u64,
    coordinator_done: bool,
    /// Whether this robot's particles are in the ring. `false` for an agent
    /// restarted from its checkpoint, or one the arena announced retired:
    /// it says `joining` in its Ready until the arena brings it back.
    in_swarm: bool,
    /// Brought back when the run was already over for the ring (the agreed
    /// iteration is past the last): nothing is left for its particles.
    late_for_good: bool,
    /// The evaluations of samples not yet complete (`repeats-per-sample`).
    repeats: Repeats,
}

impl AgentSession {
    /// The agent of robot `robot` out of `robots`, for a run seeded `seed`.
    pub fn new(robot: RobotId, robots: usize, seed: u64, config: &LearningConfig) -> Result<Self, SessionError> {
        config.validate()?;
        config.check_learnable()?;
        if robot as usize >= robots {
            return Err(SessionError::UnknownRobot { robot, robots });
        }
        let learners = config.learning_robots(robots);
        let role = Role::choose(robot, seed, config, learners)?;
        let metric = match config.metric.scope() {
            Scope::Local => Some(config.metric.build_local(&config.metric_config)?),
            Scope::Global => None,
        };
        let mut session = Self {
            robot,
            robots,
            seed,
            learners,
            config: config.clone(),
            role,
            neighbours: Vec::new(),
            assignment: None,
            prepared: None,
            stepper: Stepper { robot, controller: None, metric, idle: false, learning: None },
            evaluations: 0,
            fillers: Vec::new(),
            globals: Vec::new(),
            rounds: 0,
            coordinator_done: false,
            in_swarm: true,
            late_for_good: false,
            repeats: Repeats::new(config.repeats_per_sample),
        };
        session.neighbours = session.hosts_of_peers();
        Ok(session)
    }

    /// The agent of robot `robot` restarted from its checkpoint (the bytes
    /// [`checkpoint`](Self::checkpoint) gave): its particles as they were
    /// after their last completed iteration. It starts out of the ring and
    /// says it is joining until the arena brings it back.
    pub fn resume(
        robot: RobotId,
        robots: usize,
        seed: u64,
        config: &LearningConfig,
        checkpoint: &[u8],
    ) -> Result<Self, SessionError> {
        let mut session = Self::new(robot, robots, seed, config)?;
        let broken = |source| SessionError::Checkpoint { robot, source };
        match &mut session.role {
            Role::QLearner(q) => {
                q.learner = QLearner::restore_for(checkpoint, &q.learner.params, robot as u64, seed).map_err(broken)?;
                session.evaluations = q.learner.episodes();
            }
            Role::Particles(group) => {
                *group = Group::restore_for(checkpoint, &config.optimizer(), seed, robot as usize, session.learners)
                    .map_err(broken)?;
                session.evaluations = group.evaluations();
                session.neighbours = session.hosts_of_peers();
            }
            Role::Follower | Role::Fixed(_) => {}
        }
        session.in_swarm = false;
        Ok(session)
    }

    /// The resume point of an agent that stops on its own between rounds,
    /// at round `round` (see `super::resume`): `None` out of the ring, and
    /// for a follower or a fixed robot, which hold nothing.
    pub fn resume_point(&self, round: u64) -> Option<Vec<u8>> {
        if !self.in_swarm || self.late_for_good {
            return None;
        }
        let state = self.checkpoint()?;
        let point = ResumePoint {
            robot: self.robot,
            seed: self.seed,
            round,
            state,
            evaluations: self.evaluations,
            fillers: self.fillers.clone(),
            globals: self.globals.clone(),
            repeats: self.repeats.clone(),
        };
        Some(point.to_bytes())
    }

    /// The agent of robot `robot` started again from its resume point (the
    /// bytes [`resume_point`](Self::resume_point) gave): in the ring, as it
    /// was, and the round it says Ready for. A resume point of another
    /// robot, seed or configuration is refused.
    pub fn resume_at(
        robot: RobotId,
        robots: usize,
        seed: u64,
        config: &LearningConfig,
        bytes: &[u8],
    ) -> Result<(Self, u64), SessionError> {
        let checkpoint = |source| SessionError::Checkpoint { robot, source };
        let point = ResumePoint::from_bytes(bytes).map_err(checkpoint)?;
        if point.robot != robot {
            return Err(checkpoint(CheckpointError::WrongRobot {
                found_robot: point.robot as usize,
                found_robots: robots,
                robot: robot as usize,
                robots,
            }));
        }
        if point.seed != seed {
            return Err(checkpoint(CheckpointError::WrongSeed { found: point.seed, expected: seed }));
        }
        let mut session = Self::resume(robot, robots, seed, config, &point.state)?;
        if point.repeats.per_sample() != session.repeats.per_sample() {
            return Err(checkpoint(CheckpointError::WrongConfig));
        }
        session.evaluations = point.evaluations;
        session.fillers = point.fillers;
        session.globals = point.globals;
        session.repeats = point.repeats;
        session.in_swarm = true;
        Ok((session, point.round))
    }

    /// The state a restarted agent resumes from ([`resume`](Self::resume)):
    /// its particles (`None` for a follower, which holds nothing). Taken
    /// between rounds; written after every completed iteration (a
    /// Q-learner's: its learner, after every completed episode).
    pub fn checkpoint(&self) -> Option<Vec<u8>> {
        match &self.role {
            Role::QLearner(q) => Some(q.learner.checkpoint(self.robot as u64, self.seed)),
            Role::Particles(group) => Some(group.checkpoint()),
            Role::Follower | Role::Fixed(_) => None,
        }
    }

    /// How much this agent has completed that a checkpoint would keep:
    /// iterations of its particles, or a Q-learner's episodes (the agent's
    /// machine checkpoints when it grows).
    pub fn completed(&self) -> usize {
        match &self.role {
            Role::QLearner(q) => q.learner.episodes() as usize,
            _ => self.history().len(),
        }
    }

    /// The robot's Q-learner (`None` for the optimisers), for inspection.
    pub fn q_learner(&self) -> Option<&QLearner> {
        match &self.role {
            Role::QLearner(q) => Some(&q.learner),
            _ => None,
        }
    }

    /// The robot's Q-learner, to change (`None` for the others).
    fn q_agent_mut(&mut self) -> Option<&mut QAgent> {
        match &mut self.role {
            Role::QLearner(q) => Some(q),
            _ => None,
        }
    }

    /// The robot's particles, to change (`None` for the others).
    fn group_mut(&mut self) -> Option<&mut Group> {
        match &mut self.role {
            Role::Particles(g) => Some(g),
            _ => None,
        }
    }

    /// Robots hosting the particles this agent's particles still need.
    fn hosts_of_peers(&self) -> Vec<RobotId> {
        let Some(g) = self.group() else {
            return Vec::new();
        };
        let mut hosts: Vec<RobotId> = g
            .peers()
            .into_iter()
            .map(|p| Group::owner(p, self.learners) as RobotId)
            .filter(|&r| r != self.robot)
            .collect();
        hosts.sort_unstable();
        hosts.dedup();
        hosts
    }

    /// The particles robot `robot` hosts.
    fn particles_of(&self, robot: RobotId) -> Vec<u32> {
        let population = self.config.optimizer().pso.population as u32;
        (0..population).filter(|&p| Group::owner(p, self.learners) == robot as usize).collect()
    }

    /// The robot's particles (`None` for a follower), for inspection.
    pub fn group(&self) -> Option<&Group> {
        match &self.role {
            Role::Particles(g) => Some(g),
            _ => None,
        }
    }

    /// Whether this robot's particles are out of the ring for good or for
    /// now (retired, waiting to rejoin, or back too late): at the end of a
    /// run their history counts frozen, as a dead agent's.
    pub fn out_of_ring(&self) -> bool {
        self.group().is_some() && (!self.in_swarm || self.late_for_good)
    }

    /// The robots whose particles this agent holds as retired, ascending
    /// (`Ready::retired`): empty out of the ring (its view is out of date
    /// until it is brought back), for followers and for ocbaC.
    pub fn retired_robots(&self) -> Vec<RobotId> {
        let Some(group) = self.group().filter(|g| !g.is_central() && self.in_swarm) else {
            return Vec::new();
        };
        let retired = group.retired();
        (0..self.learners as RobotId)
            .filter(|&r| r != self.robot)
            .filter(|&r| {
                let particles = self.particles_of(r);
                !particles.is_empty() && particles.iter().all(|p| retired.contains(p))
            })
            .collect()
    }

    /// Whether this robot's particles are in the ring (see
    /// [`apply_ring_changes`](Self::apply_ring_changes)).
    pub fn in_swarm(&self) -> bool {
        self.in_swarm
    }

    /// The first iteration none of this agent's particles has started (what
    /// its Ready reports; see `Group::frontier`).
    pub fn frontier(&self) -> u32 {
        self.group().map_or(0, Group::frontier)
    }

    /// Applies the ring changes a round's start announces, in order, before
    /// anything of that round (every agent does, taking part or not): a
    /// retired robot's particles leave this agent's ring, a returning one's
    /// come back; this robot's own retirement takes it out of the swarm, and
    /// its own return fast-forwards its particles to the agreed iteration.
    /// Returns whether this agent's set of neighbour robots changed.
    pub fn apply_ring_changes(&mut self, start: &RoundStart) -> Result<bool, SessionError> {
        let before = self.neighbours.clone();
        let robot = self.robot;
        let fault = |source| SessionError::Fault { robot, source };
        for change in &start.changes {
            let own = change.robot == robot;
            // A follower, or ocbaC's central machine: no ring to change, the
            // coordinator hands work to whoever is there.
            let ring = self.group().filter(|g| !g.is_central());
            match (change.kind, own, ring) {
                (ChangeKind::Retire, true, _) => self.in_swarm = false,
                (ChangeKind::Rejoin, true, None) => self.in_swarm = true,
                (ChangeKind::Rejoin, true, Some(group)) => {
                    if !self.in_swarm && change.at >= group.iterations() {
                        self.late_for_good = true;
                    } else if !self.in_swarm {
                        let absent: Vec<u32> =
                            start.retired.iter().filter(|&&r| r != robot).flat_map(|&r| self.particles_of(r)).collect();
                        self.group_mut().expect("checked").fast_forward(change.at, &absent).map_err(fault)?;
                    }
                    self.in_swarm = true;
                }
                // Out of the ring, this agent's view of the others is rebuilt
                // when it comes back (fast_forward takes the retired list).
                (_, false, None) => {}
                (_, false, Some(_)) if !self.in_swarm => {}
                (ChangeKind::Retire, false, Some(_)) => {
                    let lost = self.particles_of(change.robot);
                    self.group_mut().expect("checked").retire(&lost, change.at).map_err(fault)?;
                }
                (ChangeKind::Rejoin, false, Some(group)) => {
                    let retired = group.retired();
                    let back: Vec<u32> =
                        self.particles_of(change.robot).into_iter().filter(|p| retired.contains(p)).collect();
                    if !back.is_empty() && change.at < group.iterations() {
                        self.group_mut().expect("checked").rejoin(&back, change.at).map_err(fault)?;
                    }
                }
            }
        }
        if start.retired.contains(&robot) {
            // Retired by an arena this agent did not hear announce it.
            self.in_swarm = false;
        }
        self.neighbours = self.hosts_of_peers();
        Ok(self.neighbours != before)
    }

    /// The ring changes this agent expects, given the robots whose agents it
    /// knows are alive, with the earliest iteration its particles accept
    /// each at (`Ready::proposals`): a robot hosting particles that is gone
    /// and not yet retired here, and a retired one that is back. Empty out
    /// of the ring, for followers and for ocbaC.
    pub fn proposals(&self, alive: &std::collections::BTreeSet<RobotId>) -> Vec<protocol::RingChange> {
        let Some(group) = self.group().filter(|g| !g.is_central() && self.in_swarm) else {
            return Vec::new();
        };
        let retired = group.retired();
        let mut out = Vec::new();
        for robot in (0..self.learners as RobotId).filter(|&r| r != self.robot) {
            let particles = self.particles_of(robot);
            if particles.is_empty() {
                continue;
            }
            let is_retired = particles.iter().all(|p| retired.contains(p));
            let change = match (alive.contains(&robot), is_retired) {
                (false, false) => Some((ChangeKind::Retire, group.earliest_retire(&particles))),
                (true, true) => Some((ChangeKind::Rejoin, group.earliest_rejoin(&particles))),
                _ => None,
            };
            if let Some((kind, at)) = change {
                out.push(protocol::RingChange { robot, kind, at });
            }
        }
        out
    }

    /// The round in flight is abandoned (the arena went away): nothing of
    /// it counts; what was prepared runs again when a round starts.
    pub fn abort(&mut self) {
        self.stepper.controller = None;
        self.stepper.learning = None;
    }

    pub fn robot(&self) -> RobotId {
        self.robot
    }

    /// Whether this agent runs particles of its own (not a follower, and not
    /// a robot left without particles when N_p < N_rob).
    pub fn owns_particles(&self) -> bool {
        self.group().is_some_and(|g| !g.particles().is_empty())
    }

    /// Whether this agent follows a coordinator instead of owning particles.
    pub fn is_follower(&self) -> bool {
        matches!(self.role, Role::Follower)
    }

    /// Robots whose reports this agent needs before it can prepare the next
    /// round: those hosting ring neighbours of its particles.
    pub fn neighbour_robots(&self) -> &[RobotId] {
        &self.neighbours
    }

    /// The coordinator's assignment for a round (followers only; others
    /// ignore it).
    pub fn assign(&mut self, assignment: &Assignment) {
        self.coordinator_done = assignment.done;
        if let Some(e) = assignment.entries.iter().find(|e| e.robot == self.robot) {
            self.assignment = Some((assignment.round, e.clone()));
        }
    }

    /// Chooses what the robot runs in `round`, and says so in a `Ready`
    /// built whole: `alive` (the robots whose agents it knows are alive)
    /// gives the ring changes it proposes (see [`proposals`](Self::proposals)).
    pub fn prepare(&mut self, round: u64, alive: &std::collections::BTreeSet<RobotId>) -> Result<Ready, SessionError> {
        let job = match &self.role {
            Role::QLearner(_) => Job::Episode { learn: !self.done() },
            Role::Fixed(params) => Job::Fixed { params: params.clone() },
            Role::Follower => match self.assignment.take() {
                // Nothing to run yet: the robot stands still.
                Some((r, AssignmentEntry { candidate: None, params, .. })) if r == round => {
                    Job::Filler { candidate: None, params }
                }
                Some((r, AssignmentEntry { candidate: Some(candidate), params, .. })) if r == round => {
                    Job::Assigned { candidate, params }
                }
                _ => return Err(SessionError::NoAssignment { robot: self.robot, round }),
            },
            // A sample part way through its repeats runs first.
            Role::Particles(group) => {
                match self.repeats.order(group.requests()).into_iter().next().filter(|_| !self.late_for_good) {
                    Some(request) => Job::Request(request),
                    None => {
                        let best = group.history().last().map(|r| r.best.clone());
                        let dimension = self.config.controller.param_count();
                        match best {
                            Some(b) => Job::Filler { candidate: Some(b.id), params: b.params },
                            None => Job::Filler { candidate: None, params: vec![0.0; dimension] },
                        }
                    }
                }
            }
        };
        self.prepared = Some((round, job));
        Ok(Ready {
            robot: self.robot,
            round,
            done: self.done(),
            frontier: self.frontier(),
            joining: !self.in_swarm,
            proposals: self.proposals(alive),
            retired: self.retired_robots(),
        })
    }

    /// The arena started a round this robot takes part in: builds the
    /// controller for the prepared job, resets the local metric.
    pub fn begin_round(&mut self, start: &RoundStart) -> Result<(), SessionError> {
        let expected = self.prepared.as_ref().map(|(r, _)| *r);
        let Some((_, job)) = self.prepared.as_ref().filter(|(r, _)| *r == start.round) else {
            return Err(SessionError::WrongRound { robot: self.robot, expected, got: start.round });
        };
        if let (Job::Episode { learn }, Role::QLearner(q)) = (job, &self.role) {
            self.stepper.idle = false;
            if *learn {
                // Each episode's action choices: (seed, robot, episode).
                let rng = rng_for(self.seed, Stream::QLearning, self.robot as u64, q.learner.episodes());
                self.stepper.learning = Some(Learning {
                    episode: q.learner.episode(rng, start.step_seconds),
                    reward: q.reward.clone(),
                    previous: None,
                    seconds: start.steps as f64 * start.step_seconds,
                });
                self.stepper.controller = None;
            } else {
                self.stepper.learning = None;
                self.stepper.controller = Some(self.config.controller.build(&q.learner.q.params())?);
            }
        } else {
            let params = match job {
                Job::Filler { candidate: None, params } => params.clone(),
                other => other.params().to_vec(),
            };
            let idle = matches!(job, Job::Filler { candidate: None, .. });
            let mut controller = self.config.controller.build(&params)?;
            controller.reset();
            self.stepper.controller = Some(controller);
            self.stepper.idle = idle;
            self.stepper.learning = None;
        }
        if let Some(m) = self.stepper.metric.as_mut() {
            m.reset();
        }
        Ok(())
    }

    /// The wheel command answering one reading.
    pub fn command(&mut self, reading: &SensorReading) -> WheelCommand {
        self.stepper.command(reading)
    }

    /// The arena ended the round: score it, tell the optimiser, and report.
    pub fn finish(&mut self, end: &RoundEnd) -> Result<RoundReport, SessionError> {
        let expected = self.prepared.as_ref().map(|(r, _)| *r);
        let Some((round, job)) = self.prepared.take().filter(|(r, _)| *r == end.round) else {
            return Err(SessionError::WrongRound { robot: self.robot, expected, got: end.round });
        };
        self.stepper.controller = None;
        let learning = self.stepper.learning.take();
        self.rounds += 1;
        if !end.robots.contains(&self.robot) {
            // The arena stopped this robot during the round (a missed command
            // deadline): the evaluation is incomplete and is never counted.
            // A request stays pending and runs again in a later round; a
            // Q-learner's episode is dropped with what it learnt.
            let updates = self.take_updates();
            return Ok(RoundReport { robot: self.robot, round, evaluation: None, updates, done: self.done() });
        }
        let fitness = match &self.stepper.metric {
            Some(m) => m.value(),
            None => end.global_fitness.ok_or(SessionError::MissingGlobalFitness { round })?,
        };
        let evaluation = match &job {
            Job::Request(request) => {
                // The report says what this round measured; the optimiser
                // hears the sample once all its repeats are in.
                if let Some(sample) = self.repeats.add(request, fitness) {
                    self.group_mut().expect("requests come from the group").tell(request, sample)?;
                }
                self.evaluations += 1;
                Some(Evaluation { candidate: request.candidate, fitness })
            }
            Job::Assigned { candidate, .. } => {
                self.evaluations += 1;
                Some(Evaluation { candidate: *candidate, fitness })
            }
            Job::Filler { candidate: Some(candidate), .. } => {
                self.fillers.push(FillerEvaluation { round, candidate: *candidate, fitness });
                None
            }
            Job::Episode { learn: true } => {
                let robot = self.robot;
                let q = self.q_agent_mut().expect("episodes are a Q-learner's");
                let l = learning.expect("a learning episode was begun");
                let serial = q.learner.episodes() as u32;
                q.learner = l.episode.end(fitness, l.seconds);
                self.evaluations += 1;
                Some(Evaluation { candidate: CandidateId { particle: robot as u32, serial }, fitness })
            }
            Job::Filler { candidate: None, .. } | Job::Fixed { .. } | Job::Episode { learn: false } => None,
        };
        if let (Some(e), Some(_), Some(global)) = (&evaluation, &self.stepper.metric, end.global_fitness) {
            self.globals.push(FillerEvaluation { round, candidate: e.candidate, fitness: global });
        }
        let updates = self.take_updates();
        Ok(RoundReport { robot: self.robot, round, evaluation, updates, done: self.done() })
    }

    fn take_updates(&mut self) -> Vec<NeighbourUpdate> {
        match self.group_mut() {
            Some(g) => g.outbox().into_iter().map(|o| o.update).collect(),
            None => Vec::new(),
        }
    }

    /// Takes another agent's report: hands its updates to this agent's
    /// particles. Returns how many updates were of use here.
    pub fn receive(&mut self, report: &RoundReport) -> Result<usize, SessionError> {
        let Some(group) = self.group_mut() else {
            return Ok(0);
        };
        let mut used = 0;
        for update in &report.updates {
            if group.deliver(update)? {
                used += 1;
            }
        }
        Ok(used)
    }

    /// Every particle of this agent has finished (a follower is done when its
    /// coordinator's last assignment said so).
    pub fn done(&self) -> bool {
        match &self.role {
            Role::QLearner(q) => q.learner.done(),
            Role::Particles(_) if self.late_for_good => true,
            Role::Particles(g) => g.done(),
            // Nothing of its own to finish: the learners end the run.
            Role::Fixed(_) => true,
            Role::Follower => self.coordinator_done,
        }
    }

    /// Per-iteration history of this agent's particles (empty for followers).
    pub fn history(&self) -> &[IterationRecord] {
        self.group().map(Group::history).unwrap_or(&[])
    }

    /// The re-evaluations run while there was nothing to evaluate.
    pub fn fillers(&self) -> &[FillerEvaluation] {
        &self.fillers
    }

    /// Evaluations run for the optimiser (or the coordinator).
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// What the launcher shows about this agent.
    pub fn progress(&self, round: u64) -> Progress {
        if let Role::QLearner(q) = &self.role {
            return Progress {
                robot: self.robot,
                round,
                iteration: q.learner.episodes() as u32,
                evaluations: self.evaluations,
                best_estimate: q.learner.rewards.last().copied().unwrap_or(0.0),
                best_samples: q.learner.episodes().min(1),
            };
        }
        let last = self.history().last();
        Progress {
            robot: self.robot,
            round,
            iteration: self.history().len() as u32,
            evaluations: self.evaluations,
            best_estimate: last.map(|r| r.best.stats.mean).unwrap_or(0.0),
            best_samples: last.map(|r| r.best.stats.count).unwrap_or(0),
        }
    }

    /// Number of robots of the run.
    pub fn robots(&self) -> usize {
        self.robots
    }

    /// This agent's history, as it hands it over at the end of a run.
    pub fn final_history(&self) -> AgentHistory {
        AgentHistory {
            learner: Learner::Robot(self.robot),
            owns_particles: self.owns_particles(),
            retired: self.out_of_ring(),
            evaluations: self.evaluations,
            entries: self.history().iter().map(IterationRecord::to_entry).collect(),
            fillers: self
                .fillers
                .iter()
                .map(|f| FillerRecord { round: f.round, candidate: f.candidate, fitness: f.fitness })
                .collect(),
            globals: self
                .globals
                .iter()
                .map(|g| FillerRecord { round: g.round, candidate: g.candidate, fitness: g.fitness })
                .collect(),
            final_state: self.group().map(Group::final_state).unwrap_or_default(),
            q_learning: self
                .q_learner()
                .map(|learner| QHistory { rewards: learner.rewards.clone(), policy: learner.q.params() }),
        }
    }
}
