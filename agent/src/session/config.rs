//! What the agents learn and how (the `[learning]` section of an
//! experiment), and why a session cannot be built or cannot go on.

use fitness::{MetricConfig, MetricError, MetricKind, Scope};
use protocol::RobotId;
use serde::{Deserialize, Serialize};

use crate::controllers::{ControllerError, ControllerKind};
use crate::optim::{
    Algorithm, CheckpointError, ConfigError, DeliverError, FaultError, Group, OptimizerConfig, TellError,
};
use crate::qlearn::{LearnerKind, QConfigError, QLearningConfig, QParams};

/// Who the robots of a run are learning for.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Team {
    /// Every robot evaluates its own candidates (chapters 5-8, 11, 12, and
    /// the heterogeneous flocking of chapter 9).
    #[default]
    Heterogeneous,
    /// Every robot runs the same candidate in a round and the round's
    /// fitness scores it (homogeneous flocking, chapter 9): a coordinator
    /// holds the swarm.
    Homogeneous,
}

/// Where a run's particles live ([`LearningConfig::hosting`]).
#[derive(Serialize, Clone, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Hosting {
    /// The coordinator holds all `population` particles; the robots only
    /// evaluate what it assigns.
    Coordinator { population: u32 },
    /// The particles each robot hosts, by robot, ascending.
    Robots(Vec<Vec<u32>>),
}

impl Hosting {
    /// The particles robot `robot` hosts (none under a coordinator).
    pub fn particles_of(&self, robot: RobotId) -> &[u32] {
        match self {
            Hosting::Coordinator { .. } => &[],
            Hosting::Robots(by_robot) => by_robot.get(robot as usize).map_or(&[], Vec::as_slice),
        }
    }
}

/// The `[learning]` section of an experiment: what the agents learn and how.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct LearningConfig {
    /// Who learns: the optimisers (`"pso"`, the default: PSO and its
    /// variants, `optimizer`) or one of section 8.2.2's on-board
    /// Q-learners (`"q-table"`, `"q-network"`, `q-learning`), each robot
    /// its own policy with no communication. A Q-learner learns the
    /// controller of its name (the greedy policy of its Q-function).
    #[serde(default, skip_serializing_if = "is_pso")]
    pub learner: LearnerKind,
    /// The Q-learner's run length and parameters (defaults: tables 8.2 and
    /// 8.3).
    #[serde(default, skip_serializing_if = "is_default_q")]
    pub q_learning: QLearningConfig,
    /// The controller whose parameters are learnt; its parameter count is the
    /// dimension D of the search space.
    pub controller: ControllerKind,
    /// The performance metric. A local one is computed by each agent from its
    /// own readings; a global one by the arena from ground truth.
    pub metric: MetricKind,
    #[serde(default)]
    pub metric_config: MetricConfig,
    #[serde(default)]
    pub team: Team,
    /// Section 9.1.1's four-fold evaluation (table 9.1's "t_e = 4 x 45 s"):
    /// each sample the optimiser learns from is the mean of this many
    /// evaluations of t_e, run in consecutive rounds by whoever tells the
    /// optimiser, each re-placed (`session::repeats`). Default 1.
    #[serde(default = "one_repeat", skip_serializing_if = "is_one_repeat")]
    pub repeats_per_sample: u32,
    /// The optimiser; `pso.dimension` is set from the controller.
    #[serde(default)]
    pub optimizer: OptimizerConfig,
    /// Set parameters: the experiment evaluates this controller instead of
    /// learning one (a study runs it as evaluations only: the potential
    /// field of section 11.5, or one point of a fitness landscape, figure
    /// 7.14). A controller that is not learnt defaults to its hand-tuned
    /// parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<Vec<f64>>,
    /// Section 5.7's hybrid simulate-and-transfer: the run directory (or its
    /// `pool.json`) of an earlier run whose final particles this run starts
    /// from, relative to the experiment file. The shell reads it into
    /// `initial-pool`; a session refuses to start from a name it was not
    /// given the pool of.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<String>,
    /// The pool `init-from` names, one state per particle
    /// ([`optim::pool`](crate::optim::pool)); what a run's resolved
    /// `experiment.toml` holds, so that every process starts from the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_pool: Option<Vec<protocol::ParticleState>>,
    /// Figure 8.5's control experiment ("one robot is learning and the
    /// other 3 robots are avoiding obstacles with a previously optimized
    /// controller"): only robots 0..learners learn, the particles dealt
    /// over them; the others run `fixed-params` throughout, learning and
    /// final evaluations alike, and are not scored. Default: every robot
    /// learns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learners: Option<usize>,
    /// The controller parameters the robots that do not learn run (a
    /// previously learnt controller: a run's `best.json` params).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_params: Option<Vec<f64>>,
}

fn one_repeat() -> u32 {
    1
}

fn is_one_repeat(n: &u32) -> bool {
    *n == 1
}

fn is_pso(l: &LearnerKind) -> bool {
    *l == LearnerKind::Pso
}

fn is_default_q(q: &QLearningConfig) -> bool {
    *q == QLearningConfig::default()
}

/// Why a session cannot be built or cannot go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Metric(#[from] MetricError),
    #[error(transparent)]
    Controller(#[from] ControllerError),
    #[error("robot {robot} is not one of the {robots} robots of the run")]
    UnknownRobot { robot: RobotId, robots: usize },
    #[error(
        "the global metric '{metric}' scores the whole team, so it needs team = \"homogeneous\" (each robot learning \
         its own candidate needs a local metric)"
    )]
    GlobalMetricNeedsHomogeneousTeam { metric: String },
    #[error(
        "controller '{controller}' has its parameters set (learning.params, or a controller that is not learnt): \
         nothing to learn; evaluate it in a study (`swarm study`) or with `swarm sim`"
    )]
    NothingToLearn { controller: String },
    #[error("learning.init-from '{from}' was not read: its pool of particles must be loaded before the run starts")]
    InitFromUnread { from: String },
    #[error("{reason}")]
    Learners { reason: String },
    #[error("repeats-per-sample is {value}, must be at least 1")]
    RepeatsPerSample { value: u32 },
    #[error(transparent)]
    QConfig(#[from] QConfigError),
    #[error("learner '{learner}': {reason}")]
    QLearner { learner: &'static str, reason: String },
    #[error("the centralised ocbac algorithm cannot run a homogeneous team")]
    HomogeneousOcbaC,
    #[error("round {round} has no assignment for robot {robot}")]
    NoAssignment { robot: RobotId, round: u64 },
    #[error("round {got} started but robot {robot} prepared round {expected:?}")]
    WrongRound { robot: RobotId, expected: Option<u64>, got: u64 },
    #[error("round {round} ended without the global fitness its metric needs")]
    MissingGlobalFitness { round: u64 },
    #[error(transparent)]
    Tell(#[from] TellError),
    #[error(transparent)]
    Deliver(#[from] DeliverError),
    #[error("robot {robot}: {source}")]
    Fault { robot: RobotId, source: FaultError },
    #[error("robot {robot}'s checkpoint cannot be used: {source}")]
    Checkpoint { robot: RobotId, source: CheckpointError },
}

impl LearningConfig {
    /// The optimiser configuration with the dimension of the controller.
    pub fn optimizer(&self) -> OptimizerConfig {
        let mut o = self.optimizer.clone();
        o.pso.dimension = self.controller.param_count();
        o.start.clone_from(&self.initial_pool);
        o
    }

    /// The robots that learn among `robots` (see `learners`).
    pub fn learning_robots(&self, robots: usize) -> usize {
        self.learners.unwrap_or(robots).min(robots)
    }

    /// Who hosts the particles in a run of `robots` robots: the
    /// coordinator (ocbaC, a homogeneous team) or, robot by robot, the
    /// particles each learning robot owns (`Group::owner` over the learning
    /// robots; a robot that does not learn hosts none). A pure function of
    /// the experiment, so an observer (the viewer) knows it without asking.
    pub fn hosting(&self, robots: usize) -> Hosting {
        let population = self.optimizer.pso.population as u32;
        if self.needs_coordinator() {
            return Hosting::Coordinator { population };
        }
        let learners = self.learning_robots(robots);
        let mut by_robot = vec![Vec::new(); robots];
        for p in 0..population {
            if let Some(host) = by_robot.get_mut(Group::owner(p, learners)) {
                host.push(p);
            }
        }
        Hosting::Robots(by_robot)
    }

    /// Checks `learners` and `fixed-params` against the run's robots.
    pub fn validate_learners(&self, robots: usize) -> Result<(), SessionError> {
        let Some(learners) = self.learners else {
            return match self.fixed_params {
                Some(_) => Err(SessionError::Learners { reason: "fixed-params is set but learners is not".into() }),
                None => Ok(()),
            };
        };
        let bad = |reason: String| Err(SessionError::Learners { reason });
        if learners == 0 || learners > robots {
            return bad(format!("learners is {learners}, must be between 1 and the {robots} robots"));
        }
        if self.needs_coordinator() {
            return bad("learners needs a heterogeneous team and a distributed algorithm (not ocbac)".into());
        }
        match &self.fixed_params {
            None if learners < robots => bad(format!(
                "{} robots do not learn but fixed-params, the controller they run, is not set",
                robots - learners
            )),
            Some(p) => match self.controller.build(p) {
                Ok(_) => Ok(()),
                Err(e) => bad(format!("fixed-params: {e}")),
            },
            None => Ok(()),
        }
    }

    /// Whether a coordinator holds the swarm (ocbaC, homogeneous teams).
    pub fn needs_coordinator(&self) -> bool {
        self.team == Team::Homogeneous || matches!(self.optimizer.algorithm, Algorithm::OcbaC { .. })
    }

    /// The parameters to evaluate when nothing is learnt: `params`, or the
    /// hand-tuned defaults of a controller that is not learnt. `None` when
    /// the experiment learns.
    pub fn set_params(&self) -> Option<Vec<f64>> {
        self.params.clone().or_else(|| self.controller.default_params())
    }

    /// Refuses a controller with nothing to learn: what every learner
    /// checks before it starts.
    pub fn check_learnable(&self) -> Result<(), SessionError> {
        if self.set_params().is_some() {
            return Err(SessionError::NothingToLearn { controller: self.controller.name().to_string() });
        }
        if let (Some(from), None) = (&self.init_from, &self.initial_pool) {
            return Err(SessionError::InitFromUnread { from: from.clone() });
        }
        Ok(())
    }

    /// Who learns, by name: the Q-learner's (`q-table`, `q-network`) or the
    /// optimiser's algorithm (`pbest`, `ocbad`, ...).
    pub fn algorithm_name(&self) -> String {
        if self.learner.is_q() { self.learner.name().to_string() } else { self.optimizer.algorithm.kind().to_string() }
    }

    /// The Q-learner's resolved parameters (`None` for the optimisers).
    pub fn q_params(&self) -> Result<Option<QParams>, SessionError> {
        if !self.learner.is_q() {
            return Ok(None);
        }
        Ok(Some(QParams::of(self.learner, &self.q_learning)?))
    }

    /// The controller a Q-learner learns (the greedy policy of its kind).
    pub fn q_controller(learner: LearnerKind) -> Option<ControllerKind> {
        match learner {
            LearnerKind::Pso => None,
            LearnerKind::QTable => Some(ControllerKind::QTable),
            LearnerKind::QNetwork => Some(ControllerKind::QNetwork),
        }
    }

    /// What a Q-learner needs: its own controller, a local obstacle metric
    /// with a per-step reward (equation 8.1), every robot learning for
    /// itself; and what the optimisers cannot learn (a Q-function's
    /// policy, beyond a message's parameter limit).
    fn validate_q(&self) -> Result<(), SessionError> {
        let name = self.learner.name();
        let refuse = |reason: String| Err(SessionError::QLearner { learner: name, reason });
        match Self::q_controller(self.learner) {
            None if matches!(self.controller, ControllerKind::QTable | ControllerKind::QNetwork) => {
                if self.params.is_none() {
                    return Err(SessionError::QLearner {
                        learner: "pso",
                        reason: format!(
                            "controller '{}' is a Q-learner's policy: set learner = \"{}\" to learn it",
                            self.controller, self.controller
                        ),
                    });
                }
                Ok(())
            }
            None => Ok(()),
            Some(kind) => {
                if self.controller != kind {
                    return refuse(format!("it learns controller '{kind}', but controller is '{}'", self.controller));
                }
                self.q_params()?;
                if self.metric.step_reward(&self.metric_config)?.is_none() {
                    return refuse(format!(
                        "metric '{}' has no per-step reward (use an obstacle-avoidance metric: two-factor is eq 8.1)",
                        self.metric
                    ));
                }
                if self.team != Team::Heterogeneous {
                    return refuse("each robot learns its own policy: team must be heterogeneous".into());
                }
                if self.learners.is_some() || self.fixed_params.is_some() {
                    return refuse("learners and fixed-params are for the optimisers".into());
                }
                if self.init_from.is_some() || self.initial_pool.is_some() {
                    return refuse("init-from starts from a pool of particles, which a Q-learner has not".into());
                }
                if self.repeats_per_sample != 1 {
                    return refuse(format!(
                        "repeats-per-sample is {}: a Q-learner learns at every step and has no samples to repeat",
                        self.repeats_per_sample
                    ));
                }
                Ok(())
            }
        }
    }

    /// Checks the combination; errors name what does not fit.
    pub fn validate(&self) -> Result<(), SessionError> {
        if let Some(p) = &self.params {
            self.controller.build(p)?;
        }
        self.validate_q()?;
        if self.learner.is_q() {
            self.metric_config.validate()?;
            return Ok(());
        }
        self.optimizer().validate()?;
        self.metric_config.validate()?;
        if self.repeats_per_sample == 0 {
            return Err(SessionError::RepeatsPerSample { value: self.repeats_per_sample });
        }
        if self.metric.scope() == Scope::Global && self.team == Team::Heterogeneous {
            return Err(SessionError::GlobalMetricNeedsHomogeneousTeam { metric: self.metric.name().to_string() });
        }
        if self.team == Team::Homogeneous && matches!(self.optimizer.algorithm, Algorithm::OcbaC { .. }) {
            return Err(SessionError::HomogeneousOcbaC);
        }
        Ok(())
    }
}
