//! The sans-IO core of the arena's side of a learning run: evaluation rounds
//! over a [`World`].
//!
//! The arena's state machine (`crate::machine`) drives an [`ArenaSession`]
//! in the order of the round protocol (`docs/protocol.md`):
//! [`start_round`](ArenaSession::start_round) with the robots taking part,
//! then for each step [`readings`](ArenaSession::readings) and
//! [`apply_commands`](ArenaSession::apply_commands) with the robots' commands, then
//! [`end_round`](ArenaSession::end_round). The session never runs a
//! controller; it only turns commands into motion and motion into readings.

use fitness::GlobalMetric;
use protocol::{RobotId, RoundEnd, SensorReading, WheelCommand};
use serde::{Deserialize, Serialize};

use crate::robot::CONTROL_STEP;
use crate::{ArenaError, Environment, GroundTruth, MotorConfig, NoiseConfig, RobotStatus, World, WorldConfig};

/// An environment given by preset name (`"cylinders-2m:15"`) or in full.
/// The `environment` of an `[arena]` section: a preset's name, an arena
/// file (a name ending in `.toml`, as `swarm sim --arena FILE` takes), or
/// the environment inline. The launcher reads an experiment's arena file
/// into it (inline), so a run directory's `experiment.toml` holds the arena
/// that ran and the roles read no other file.
#[derive(Serialize, Clone, Debug, PartialEq)]
#[serde(untagged)]
pub enum EnvironmentSpec {
    Preset(String),
    Inline(Box<Environment>),
}

/// A string or a table, with the table's own error when it is malformed
/// (an untagged enum would only say that no variant matched).
impl<'de> Deserialize<'de> for EnvironmentSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match toml::Value::deserialize(d)? {
            toml::Value::String(name) => Ok(EnvironmentSpec::Preset(name)),
            table @ toml::Value::Table(_) => Environment::deserialize(table)
                .map(|e| EnvironmentSpec::Inline(Box::new(e)))
                .map_err(|e| D::Error::custom(format!("inline environment: {}", e.message().trim()))),
            other => Err(D::Error::custom(format!(
                "environment is {other}: give a preset's name, an arena file (.toml) or a table"
            ))),
        }
    }
}

impl EnvironmentSpec {
    /// Whether a name is an arena file rather than a preset.
    pub fn is_file(name: &str) -> bool {
        name.ends_with(".toml")
    }

    pub fn resolve(&self) -> Result<Environment, ArenaError> {
        match self {
            EnvironmentSpec::Preset(name) if Self::is_file(name) => Err(ArenaError::UnreadFile { path: name.clone() }),
            EnvironmentSpec::Preset(name) => Environment::preset(name),
            EnvironmentSpec::Inline(env) => {
                env.validate()?;
                Ok((**env).clone())
            }
        }
    }
}

/// How fast the arena steps.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Pacing {
    /// Each step as soon as every command is in: as fast as possible.
    #[default]
    Lockstep,
    /// One control step per control period of wall clock (32 ms), for
    /// watching and for parity with real robots.
    RealTime,
}

/// What becomes of a robot whose agent is gone.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LostRobot {
    /// It stays where it is, a motionless obstacle (a robot whose controller
    /// died does not vanish from a real arena).
    #[default]
    Still,
    /// It is taken out of the arena.
    Removed,
}

/// The `[arena]` section of an experiment.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct ArenaConfig {
    pub environment: EnvironmentSpec,
    /// t_e, the evaluation span of one round, seconds.
    #[serde(default = "default_evaluation_seconds")]
    pub evaluation_seconds: f64,
    /// Control step, seconds (32 ms, section 4.1).
    #[serde(default = "default_step_seconds")]
    pub step_seconds: f64,
    /// Obstacles placed once and kept (the thesis' real-robot setup).
    #[serde(default)]
    pub fixed_layout: bool,
    /// Robots start every round where they started round 0
    /// (`WorldConfig::fixed_poses`: the initial pose switched off).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fixed_poses: bool,
    #[serde(default)]
    pub noise: NoiseConfig,
    /// The wheels' motor dynamics (`[arena.motors]`, see `arena::motor`):
    /// the Khepera III's torque limit by default, `model = "ideal"` for
    /// commands that take effect at once.
    #[serde(default)]
    pub motors: MotorConfig,
    /// Whether readings carry range and bearing; default: as the environment
    /// says (on for flocking).
    #[serde(default)]
    pub range_and_bearing: Option<bool>,
    #[serde(default)]
    pub pacing: Pacing,
    #[serde(default)]
    pub lost_robot: LostRobot,
}

fn default_evaluation_seconds() -> f64 {
    30.0
}

fn default_step_seconds() -> f64 {
    CONTROL_STEP
}

impl ArenaConfig {
    /// An arena section for `environment` with the thesis' defaults.
    pub fn new(environment: EnvironmentSpec) -> Self {
        Self {
            environment,
            evaluation_seconds: default_evaluation_seconds(),
            step_seconds: default_step_seconds(),
            fixed_layout: false,
            fixed_poses: false,
            noise: NoiseConfig::default(),
            motors: MotorConfig::default(),
            range_and_bearing: None,
            pacing: Pacing::default(),
            lost_robot: LostRobot::default(),
        }
    }

    /// Control steps in one round: t_e divided by the control step (N_e of
    /// equation 4.4), at least 1.
    pub fn steps_per_round(&self) -> u32 {
        ((self.evaluation_seconds / self.step_seconds).round() as u32).max(1)
    }

    /// The world configuration for `robots` robots.
    pub fn world_config(&self, robots: usize) -> Result<WorldConfig, ArenaError> {
        if !(self.evaluation_seconds.is_finite() && self.evaluation_seconds > 0.0) {
            return Err(ArenaError::InvalidConfig {
                field: "evaluation-seconds",
                problem: format!("is {}, must be a positive number of seconds", self.evaluation_seconds),
            });
        }
        let environment = self.environment.resolve()?;
        let mut config = WorldConfig::new(environment, robots);
        config.noise = self.noise;
        config.motors = self.motors;
        config.step_seconds = self.step_seconds;
        config.fixed_layout = self.fixed_layout;
        config.fixed_poses = self.fixed_poses;
        if let Some(rab) = self.range_and_bearing {
            config.range_and_bearing = rab;
        }
        config.validate()?;
        Ok(config)
    }
}

/// The arena's side of a learning run.
pub struct ArenaSession {
    world: World,
    config: ArenaConfig,
    steps: u32,
    global: Option<Box<dyn GlobalMetric>>,
    /// Robots taking part in the current round, ascending.
    participants: Vec<RobotId>,
    round: Option<u64>,
    readings: Vec<SensorReading>,
}

impl ArenaSession {
    /// A session for `robots` robots seeded `seed`; `global` is the metric
    /// the arena computes from ground truth, if the experiment has one.
    pub fn new(
        config: &ArenaConfig,
        robots: usize,
        seed: u64,
        global: Option<Box<dyn GlobalMetric>>,
    ) -> Result<Self, ArenaError> {
        let world = World::new(config.world_config(robots)?, seed)?;
        Ok(Self {
            world,
            config: config.clone(),
            steps: config.steps_per_round(),
            global,
            participants: Vec::new(),
            round: None,
            readings: Vec::new(),
        })
    }

    pub fn config(&self) -> &ArenaConfig {
        &self.config
    }

    /// Control steps per round.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The round in progress, if any.
    pub fn round(&self) -> Option<u64> {
        self.round
    }

    /// Robots of the round in progress.
    pub fn participants(&self) -> &[RobotId] {
        &self.participants
    }

    /// Ground truth, for trajectories: never sent to an agent.
    pub fn truth(&self) -> &GroundTruth {
        self.world.truth()
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    fn lost_status(&self) -> RobotStatus {
        match self.config.lost_robot {
            LostRobot::Still => RobotStatus::Still,
            LostRobot::Removed => RobotStatus::Removed,
        }
    }

    /// Starts round `round` with `robots` (other robots of the world are
    /// treated as lost: motionless or removed). Resets the world.
    pub fn start_round(&mut self, round: u64, robots: &[RobotId]) -> Result<(), ArenaError> {
        let mut participants: Vec<RobotId> =
            robots.iter().copied().filter(|&r| (r as usize) < self.world.robot_count()).collect();
        participants.sort_unstable();
        participants.dedup();
        let lost = self.lost_status();
        for r in 0..self.world.robot_count() {
            let status = if participants.binary_search(&(r as RobotId)).is_ok() { RobotStatus::Active } else { lost };
            if self.world.truth().robots[r].status != status {
                self.world.set_robot_status(r, status);
            }
        }
        self.world.reset(round)?;
        if let Some(g) = self.global.as_mut() {
            g.reset();
        }
        self.participants = participants;
        self.round = Some(round);
        self.readings.clear();
        Ok(())
    }

    /// Control steps done in the current round.
    pub fn step(&self) -> u32 {
        self.world.truth().step
    }

    /// Whether the current round has run all its steps.
    pub fn round_over(&self) -> bool {
        self.step() >= self.steps
    }

    /// The readings of every participant for the current step, in robot order.
    pub fn readings(&mut self) -> &[SensorReading] {
        if self.readings.is_empty() {
            // Into the buffer of the last step's readings: no allocation.
            for &r in &self.participants {
                self.readings.push(self.world.sense(r as usize));
            }
        }
        &self.readings
    }

    /// The ground truth and the readings of the current step, together (for
    /// trajectories that show what each robot sensed where it truly was).
    /// Call [`readings`](Self::readings) first.
    pub fn view(&self) -> (&GroundTruth, &[SensorReading]) {
        (self.world.truth(), &self.readings)
    }

    /// Applies the participants' commands for the current step (a robot with
    /// no command stands still) and advances one control step.
    pub fn apply_commands(&mut self, commands: &[WheelCommand]) {
        self.readings();
        self.world.step_with(commands);
        if let Some(g) = self.global.as_mut() {
            let truth = self.world.truth();
            let poses: Vec<_> = self.participants.iter().map(|&r| truth.robots[r as usize].pose).collect();
            g.observe(&poses, &self.readings);
        }
        self.readings.clear();
    }

    /// A participant's agent is gone in mid-round: its robot stops (or leaves)
    /// and the round goes on for the others.
    pub fn drop_robot(&mut self, robot: RobotId) {
        if let Ok(i) = self.participants.binary_search(&robot) {
            self.participants.remove(i);
            let lost = self.lost_status();
            self.world.set_robot_status(robot as usize, lost);
            self.readings.clear();
        }
    }

    /// Ends the round.
    pub fn end_round(&mut self) -> RoundEnd {
        let round = self.round.take().unwrap_or_default();
        RoundEnd { round, robots: self.participants.clone(), global_fitness: self.global.as_ref().map(|g| g.value()) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::WheelSpeeds;

    #[test]
    fn a_round_runs_its_steps_and_reports_who_took_part() {
        let mut config = ArenaConfig::new(EnvironmentSpec::Preset("square-1m".into()));
        config.evaluation_seconds = 1.0;
        let mut s = ArenaSession::new(&config, 4, 7, None).unwrap();
        assert_eq!(s.steps(), 31);
        s.start_round(0, &[2, 0, 1]).unwrap();
        assert_eq!(s.participants(), [0, 1, 2]);
        assert_eq!(s.truth().robots[3].status, RobotStatus::Still);
        let mut n = 0;
        while !s.round_over() {
            let cmds: Vec<WheelCommand> = s
                .readings()
                .iter()
                .map(|r| WheelCommand { robot: r.robot, round: 0, step: r.step, speeds: WheelSpeeds::new(1.0, 1.0) })
                .collect();
            assert_eq!(cmds.len(), 3);
            s.apply_commands(&cmds);
            n += 1;
        }
        assert_eq!(n, 31);
        let end = s.end_round();
        assert_eq!(end.robots, vec![0, 1, 2]);
        assert_eq!(end.global_fitness, None);
    }

    #[test]
    fn a_dropped_robot_stops_and_the_round_goes_on() {
        let mut config = ArenaConfig::new(EnvironmentSpec::Preset("square-2m".into()));
        config.evaluation_seconds = 0.64;
        config.noise = NoiseConfig::none();
        let mut s = ArenaSession::new(&config, 2, 1, None).unwrap();
        s.start_round(0, &[0, 1]).unwrap();
        let go = |s: &mut ArenaSession| {
            let cmds: Vec<WheelCommand> = s
                .readings()
                .iter()
                .map(|r| WheelCommand { robot: r.robot, round: 0, step: r.step, speeds: WheelSpeeds::new(0.5, 0.5) })
                .collect();
            s.apply_commands(&cmds);
        };
        go(&mut s);
        s.drop_robot(1);
        let before = s.truth().robots[1].pose;
        while !s.round_over() {
            go(&mut s);
        }
        assert_eq!(s.truth().robots[1].pose, before, "a lost robot stays still");
        assert_eq!(s.end_round().robots, vec![0]);
    }

    #[test]
    fn environment_specs_parse_both_ways() {
        let by_name: ArenaConfig = toml::from_str("environment = \"corridor\"").unwrap();
        assert_eq!(by_name.environment, EnvironmentSpec::Preset("corridor".into()));
        let env = Environment::preset("small-cylinders").unwrap();
        let inline = ArenaConfig::new(EnvironmentSpec::Inline(Box::new(env.clone())));
        let text = toml::to_string(&inline).unwrap();
        let back: ArenaConfig = toml::from_str(&text).unwrap();
        assert_eq!(back.environment.resolve().unwrap(), env);
        let bad = ArenaConfig::new(EnvironmentSpec::Preset("nowhere".into()));
        assert!(bad.world_config(4).unwrap_err().to_string().contains("nowhere"));
    }
}
