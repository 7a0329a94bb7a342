//! `swarm sim`: look at the simulated world. Runs fixed controllers
//! (Braitenberg or constant speeds) on every robot of an arena for a while,
//! writes the trajectories to a CSV file and prints a summary.
//!
//! ```text
//! swarm sim --arena medium-cylinders --robots 4 --controller braitenberg \
//!           --seconds 40 --seed 1 --trace run.csv
//! swarm sim --arena my-arena.toml --controller constant --left 1 --right 0.8
//! swarm sim --list-arenas
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use agent::controllers::Controller;
use agent::controllers::fixed::{Braitenberg, Constant};
use agent::controllers::potential_field::PotentialField;
use anyhow::{Context, bail};
use arena::{Environment, MotorConfig, MotorModel, NoiseConfig, World, WorldConfig};
use launch::behaviour::Tracks;
use launch::rundir::TraceWriter;
use launch::simulate;

/// Which fixed controller drives the robots.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControllerKind {
    /// Hand-tuned obstacle avoider.
    Braitenberg,
    /// Constant wheel speeds (--left, --right).
    Constant,
    /// The potential field baseline of section 11.5, with its hand-tuned gains.
    PotentialField,
}

/// The motor model of the wheels (see `arena::motor`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Motors {
    /// The Khepera III's torque limit (7.6 m/s^2).
    TorqueLimited,
    /// A first-order lag with the default time constant (33 ms).
    FirstOrder,
    /// Commands take effect at once (the world before motor dynamics).
    Ideal,
}

impl Motors {
    fn config(self) -> MotorConfig {
        let model = match self {
            Motors::TorqueLimited => MotorModel::TorqueLimited,
            Motors::FirstOrder => MotorModel::FirstOrder,
            Motors::Ideal => MotorModel::Ideal,
        };
        MotorConfig { model, ..MotorConfig::default() }
    }
}

#[derive(clap::Args, Debug, Clone)]
pub struct SimArgs {
    /// Arena: a preset name (see --list-arenas) or the path of a TOML file
    /// (see arena/presets/ for examples).
    #[arg(long, default_value = "square-2m")]
    pub arena: String,
    /// Number of robots [default: the arena's, 4 for the thesis' arenas].
    #[arg(long)]
    pub robots: Option<usize>,
    /// Controller run on every robot.
    #[arg(long, value_enum, default_value_t = ControllerKind::Braitenberg)]
    pub controller: ControllerKind,
    /// Left wheel speed of the constant controller, in [-1, 1].
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub left: f64,
    /// Right wheel speed of the constant controller, in [-1, 1].
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub right: f64,
    /// Simulated time, seconds.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Seed of the run (placement and noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the trajectories to this CSV file: one row per robot and
    /// control step (round, time, robot, true x, y, heading, the 9 normalised IR
    /// values, wheel speeds).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Control step, seconds.
    #[arg(long, default_value_t = arena::robot::CONTROL_STEP)]
    pub step_seconds: f64,
    /// Switch every noise source off.
    #[arg(long)]
    pub no_noise: bool,
    /// How the wheels follow their commands.
    #[arg(long, value_enum, default_value_t = Motors::TorqueLimited)]
    pub motors: Motors,
    /// Keep obstacles where round 0 put them (the real-robot setup).
    #[arg(long)]
    pub fixed_layout: bool,
    /// List the arena presets and exit.
    #[arg(long)]
    pub list_arenas: bool,
    /// Run a learnt controller on every robot instead: a weights file
    /// (`best.json` of a run directory) naming any thesis controller and
    /// its parameters. Overrides --controller.
    #[arg(long, value_name = "FILE")]
    pub weights: Option<PathBuf>,
    /// Then show the simulation in a web page served on ADDR (`swarm
    /// view`'s replay), until Ctrl-C.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = launch::view::DEFAULT_LISTEN)]
    pub view: Option<String>,
}

/// An arena given on the command line: a TOML file if the argument names
/// one (or ends in `.toml`), a preset otherwise.
pub fn load_environment(spec: &str) -> anyhow::Result<Environment> {
    let path = Path::new(spec);
    if path.is_file() || arena::session::EnvironmentSpec::is_file(spec) {
        return Ok(launch::experiment::read_arena_file(path)?);
    }
    Environment::preset(spec)
        .with_context(|| format!("arena '{spec}' is neither a preset nor a file (try --list-arenas)"))
}

/// Runs `swarm sim`.
pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    if args.list_arenas {
        for p in arena::presets() {
            println!("{:<18} {}", p.name, p.description);
        }
        return Ok(());
    }
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be a positive number of seconds, got {}", args.seconds);
    }
    for (name, v) in [("--left", args.left), ("--right", args.right)] {
        if !(-1.0..=1.0).contains(&v) {
            bail!("{name} must be a normalised wheel speed in [-1, 1], got {v}");
        }
    }
    let environment = load_environment(&args.arena)?;
    let robots = args.robots.unwrap_or(environment.robots);
    let name = environment.name.clone();
    let mut config = WorldConfig::new(environment, robots);
    config.step_seconds = args.step_seconds;
    config.fixed_layout = args.fixed_layout;
    config.motors = args.motors.config();
    if args.no_noise {
        config.noise = NoiseConfig::none();
    }
    let mut world = World::new(config, args.seed)
        .with_context(|| format!("cannot build arena '{name}' with {robots} robots (seed {})", args.seed))?;
    let weights = match &args.weights {
        Some(path) => Some(launch::rundir::Weights::load(path).map_err(anyhow::Error::msg)?),
        None => None,
    };
    let mut controllers: Vec<Box<dyn Controller>> = (0..robots)
        .map(|robot| -> anyhow::Result<Box<dyn Controller>> {
            if let Some(w) = &weights {
                return Ok(w.controller.build_for(&w.params, robot)?);
            }
            Ok(match args.controller {
                ControllerKind::Braitenberg => Box::new(Braitenberg::default()),
                ControllerKind::Constant => Box::new(Constant::new(args.left, args.right)),
                ControllerKind::PotentialField => Box::new(PotentialField::new(PotentialField::TUNED)),
            })
        })
        .collect::<anyhow::Result<_>>()?;
    controllers.iter_mut().for_each(|c| c.reset());
    let controller_name = match &weights {
        Some(w) => format!("{} (weights {})", w.controller, args.weights.as_ref().expect("given").display()),
        None => format!("{:?}", args.controller).to_lowercase(),
    };

    let mut trace = match &args.trace {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("cannot create trace file '{}'", path.display()))?;
            Some(TraceWriter::new(std::io::BufWriter::new(file))?)
        }
        None => None,
    };

    let steps = (args.seconds / world.config().step_seconds).round().max(1.0) as u64;
    let started = Instant::now();
    let mut tracks = Tracks::default();
    let mut recorder = args.view.as_ref().map(|_| {
        let config = world.config();
        launch::view::replay::Recorder::new(&name, &config.environment, robots, config.step_seconds)
    });
    {
        let mut observers: Vec<&mut dyn launch::inprocess::Observer> = vec![&mut tracks];
        if let Some(t) = trace.as_mut() {
            observers.push(t);
        }
        if let Some(r) = recorder.as_mut() {
            observers.push(r);
        }
        simulate::run(&mut world, &mut controllers, steps, &mut observers);
    }
    let elapsed = started.elapsed().as_secs_f64();
    let rows = match trace {
        Some(t) => t.finish().context("cannot write the trace file")?,
        None => 0,
    };

    let truth = world.truth();
    let simulated = truth.time;
    let collisions: u32 = truth.robots.iter().map(|r| r.collisions).sum();
    let contact_steps: u32 = truth.robots.iter().map(|r| r.contact_steps).sum();
    println!("arena:      {name} ({robots} robots, seed {}, {controller_name} controller)", args.seed);
    println!("steps:      {steps} of {} s, {simulated:.2} s simulated", world.config().step_seconds);
    println!(
        "wall-clock: {:.3} s, {:.0}x real time",
        elapsed,
        if elapsed > 0.0 { simulated / elapsed } else { f64::INFINITY }
    );
    println!("collisions: {collisions} (robot-steps in contact: {contact_steps})");
    let b = tracks.behaviour(world.config().step_seconds);
    println!(
        "behaviour:  median step {:.3} m/s, median step angle {:.1} deg, travelling in {:.0} % of 1 s windows, \
         command sign changes on {:.1} % of steps",
        b.median_step_length,
        b.median_step_angle,
        100.0 * b.travelling,
        100.0 * b.sign_changes
    );
    if let Some(path) = &args.trace {
        println!("trace:      {} ({rows} rows)", path.display());
    }
    if let (Some(listen), Some(recorder)) = (&args.view, recorder) {
        return launch::view::serve_replay(&recorder.finish(), listen);
    }
    Ok(())
}
