//! Fixed controllers in a world, without learning: what `swarm sim` runs
//! ([`SimSetup`]: the world, the controllers, the trace file and the
//! summary), and how a learnt controller is replayed (`swarm sim --weights`).

use std::path::{Path, PathBuf};

use agent::controllers::Controller;
use agent::controllers::fixed::{Braitenberg, Constant};
use agent::controllers::potential_field::PotentialField;
use arena::{Environment, MotorConfig, MotorModel, NoiseConfig, RobotStatus, World, WorldConfig};
use protocol::{WheelCommand, WheelSpeeds};

use crate::inprocess::Observer;
use crate::rundir::{TraceWriter, Weights};

/// Why a simulation could not be set up or its trace written.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("--seconds must be a positive number of seconds, got {0}")]
    Seconds(f64),
    #[error("{name} must be a normalised wheel speed in [-1, 1], got {value}")]
    WheelSpeed { name: &'static str, value: f64 },
    #[error(transparent)]
    ArenaFile(#[from] crate::experiment::ExperimentError),
    #[error("arena '{spec}' is neither a preset nor a file (try --list-arenas): {reason}")]
    UnknownArena { spec: String, reason: String },
    #[error("cannot build arena '{name}' with {robots} robots (seed {seed}): {reason}")]
    World { name: String, robots: usize, seed: u64, reason: String },
    #[error("{0}")]
    Weights(String),
    #[error("cannot build the controller of robot {robot}: {reason}")]
    Controller { robot: usize, reason: String },
    #[error("cannot create trace file '{path}': {reason}")]
    TraceFile { path: String, reason: String },
    #[error("cannot write the trace file: {0}")]
    Trace(#[from] csv::Error),
}

/// The fixed controller every robot of a simulation runs.
#[derive(Clone, Debug, PartialEq)]
pub enum Driver {
    /// The hand-tuned obstacle avoider.
    Braitenberg,
    /// Constant wheel speeds, each in [-1, 1].
    Constant { left: f64, right: f64 },
    /// The potential field baseline of section 11.5, with its hand-tuned gains.
    PotentialField,
    /// A learnt controller: a weights file (`best.json` of a run directory).
    Weights(PathBuf),
}

/// What `swarm sim` simulates.
#[derive(Clone, Debug)]
pub struct SimSetup {
    /// A preset name or the path of an arena TOML file ([`load_environment`]).
    pub arena: String,
    /// Robots [default: the arena's].
    pub robots: Option<usize>,
    pub driver: Driver,
    /// Simulated time, seconds.
    pub seconds: f64,
    /// Seed of the run (placement and noise).
    pub seed: u64,
    /// Control step, seconds.
    pub step_seconds: f64,
    /// Every noise source off.
    pub no_noise: bool,
    pub motors: MotorModel,
    /// Obstacles stay where round 0 put them.
    pub fixed_layout: bool,
    /// The trajectories' CSV file.
    pub trace: Option<PathBuf>,
}

/// An arena given on the command line: a TOML file if the argument names
/// one (or ends in `.toml`), a preset otherwise.
pub fn load_environment(spec: &str) -> Result<Environment, SimError> {
    let path = Path::new(spec);
    if path.is_file() || arena::session::EnvironmentSpec::is_file(spec) {
        return Ok(crate::experiment::read_arena_file(path)?);
    }
    Environment::preset(spec).map_err(|e| SimError::UnknownArena { spec: spec.to_string(), reason: e.to_string() })
}

/// The arena presets, one line each (`swarm sim --list-arenas`).
pub fn arena_list() -> String {
    arena::presets().iter().map(|p| format!("{:<18} {}\n", p.name, p.description)).collect()
}

/// A simulation set up: its world, its controllers and its trace.
pub struct Sim {
    pub world: World,
    pub controllers: Vec<Box<dyn Controller>>,
    /// The arena's name.
    pub name: String,
    pub robots: usize,
    /// What drives the robots, for people.
    pub controller_name: String,
    pub steps: u64,
    pub seed: u64,
    trace: Option<(PathBuf, TraceWriter<std::io::BufWriter<std::fs::File>>)>,
}

/// What a finished simulation did.
#[derive(Clone, Debug)]
pub struct SimSummary {
    /// Trace rows written (`None`: no trace).
    pub trace_rows: Option<(PathBuf, u64)>,
}

impl SimSetup {
    /// Checks the setup and builds the world, the controllers and the trace file.
    pub fn build(&self) -> Result<Sim, SimError> {
        if !(self.seconds.is_finite() && self.seconds > 0.0) {
            return Err(SimError::Seconds(self.seconds));
        }
        if let Driver::Constant { left, right } = self.driver {
            for (name, value) in [("--left", left), ("--right", right)] {
                if !(-1.0..=1.0).contains(&value) {
                    return Err(SimError::WheelSpeed { name, value });
                }
            }
        }
        let environment = load_environment(&self.arena)?;
        let robots = self.robots.unwrap_or(environment.robots);
        let name = environment.name.clone();
        let mut config = WorldConfig::new(environment, robots);
        config.step_seconds = self.step_seconds;
        config.fixed_layout = self.fixed_layout;
        config.motors = MotorConfig { model: self.motors, ..MotorConfig::default() };
        if self.no_noise {
            config.noise = NoiseConfig::none();
        }
        let world = World::new(config, self.seed).map_err(|e| SimError::World {
            name: name.clone(),
            robots,
            seed: self.seed,
            reason: e.to_string(),
        })?;
        let weights = match &self.driver {
            Driver::Weights(path) => Some(Weights::load(path).map_err(SimError::Weights)?),
            _ => None,
        };
        let mut controllers = (0..robots)
            .map(|robot| -> Result<Box<dyn Controller>, SimError> {
                Ok(match (&self.driver, &weights) {
                    (_, Some(w)) => w
                        .controller
                        .build_for(&w.params, robot)
                        .map_err(|e| SimError::Controller { robot, reason: e.to_string() })?,
                    (Driver::Constant { left, right }, None) => Box::new(Constant::new(*left, *right)),
                    (Driver::PotentialField, None) => Box::new(PotentialField::new(PotentialField::TUNED)),
                    (_, None) => Box::new(Braitenberg::default()),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        controllers.iter_mut().for_each(|c| c.reset());
        let controller_name = match (&self.driver, &weights) {
            (Driver::Weights(path), Some(w)) => format!("{} (weights {})", w.controller, path.display()),
            (Driver::Constant { .. }, _) => "constant".into(),
            (Driver::PotentialField, _) => "potentialfield".into(),
            _ => "braitenberg".into(),
        };
        let trace = match &self.trace {
            Some(path) => {
                let file = std::fs::File::create(path)
                    .map_err(|e| SimError::TraceFile { path: path.display().to_string(), reason: e.to_string() })?;
                Some((path.clone(), TraceWriter::new(std::io::BufWriter::new(file))?))
            }
            None => None,
        };
        let steps = (self.seconds / world.config().step_seconds).round().max(1.0) as u64;
        Ok(Sim { world, controllers, name, robots, controller_name, steps, seed: self.seed, trace })
    }
}

impl Sim {
    /// Runs every step, the trace and `observers` watching; flushes the trace.
    pub fn run(&mut self, extra: &mut [&mut dyn Observer]) -> Result<SimSummary, SimError> {
        let mut observers: Vec<&mut dyn Observer> = extra.iter_mut().map(|o| &mut **o as &mut dyn Observer).collect();
        if let Some((_, t)) = self.trace.as_mut() {
            observers.push(t);
        }
        run(&mut self.world, &mut self.controllers, self.steps, &mut observers);
        let trace_rows = match self.trace.take() {
            Some((path, t)) => Some((path, t.finish()?)),
            None => None,
        };
        Ok(SimSummary { trace_rows })
    }

    /// The summary of the simulation that ran, `wall_seconds` long, as
    /// `swarm sim` prints it (without the trace line).
    pub fn report(&self, wall_seconds: f64) -> String {
        let truth = self.world.truth();
        let simulated = truth.time;
        let collisions: u32 = truth.robots.iter().map(|r| r.collisions).sum();
        let contact_steps: u32 = truth.robots.iter().map(|r| r.contact_steps).sum();
        let ratio = if wall_seconds > 0.0 { simulated / wall_seconds } else { f64::INFINITY };
        format!(
            "arena:      {} ({} robots, seed {}, {} controller)\n\
             steps:      {} of {} s, {simulated:.2} s simulated\n\
             wall-clock: {wall_seconds:.3} s, {ratio:.0}x real time\n\
             collisions: {collisions} (robot-steps in contact: {contact_steps})\n",
            self.name,
            self.robots,
            self.seed,
            self.controller_name,
            self.steps,
            self.world.config().step_seconds,
        )
    }
}

/// Runs `steps` control steps of `world`, robot i driven by
/// `controllers[i]` (robots that are not active stand still and their
/// controllers are not asked). Every observer sees every step, before it is
/// applied.
pub fn run(
    world: &mut World,
    controllers: &mut [Box<dyn Controller>],
    steps: u64,
    observers: &mut [&mut dyn Observer],
) {
    let robots = world.robot_count();
    assert_eq!(controllers.len(), robots, "one controller per robot");
    let watched = observers.iter().any(|o| o.wants_steps());
    let mut commands = vec![WheelSpeeds::default(); robots];
    let mut wheel_commands = Vec::with_capacity(robots);
    for _ in 0..steps {
        let readings = world.sense_all();
        wheel_commands.clear();
        for (i, reading) in readings.iter().enumerate() {
            let speeds = if world.truth().robots[i].status == RobotStatus::Active {
                controllers[i].step(reading)
            } else {
                Default::default()
            };
            commands[i] = speeds;
            wheel_commands.push(WheelCommand {
                robot: reading.robot,
                round: world.truth().round,
                step: reading.step,
                speeds,
            });
        }
        if watched {
            for o in observers.iter_mut().filter(|o| o.wants_steps()) {
                o.step(world.truth(), &readings, &wheel_commands);
            }
        }
        world.step(&commands);
    }
}
