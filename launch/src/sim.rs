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
use anyhow::{Context, bail};
use arena::{Environment, NoiseConfig, RobotStatus, World, WorldConfig};

/// Which fixed controller drives the robots.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControllerKind {
    /// Hand-tuned obstacle avoider.
    Braitenberg,
    /// Constant wheel speeds (--left, --right).
    Constant,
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
    /// control step (time, robot, true x, y, heading, the 9 normalised IR
    /// values, wheel speeds).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Control step, seconds.
    #[arg(long, default_value_t = arena::robot::CONTROL_STEP)]
    pub step_seconds: f64,
    /// Switch every noise source off.
    #[arg(long)]
    pub no_noise: bool,
    /// Keep obstacles where round 0 put them (the real-robot setup).
    #[arg(long)]
    pub fixed_layout: bool,
    /// List the arena presets and exit.
    #[arg(long)]
    pub list_arenas: bool,
}

/// An arena given on the command line: a TOML file if the argument names
/// one (or ends in `.toml`), a preset otherwise.
pub fn load_environment(spec: &str) -> anyhow::Result<Environment> {
    let path = Path::new(spec);
    if path.is_file() || spec.ends_with(".toml") {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read arena file '{}'", path.display()))?;
        return Environment::from_toml(&text).with_context(|| format!("arena file '{}' is not valid", path.display()));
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
    if args.no_noise {
        config.noise = NoiseConfig::none();
    }
    let mut world = World::new(config, args.seed)
        .with_context(|| format!("cannot build arena '{name}' with {robots} robots (seed {})", args.seed))?;
    let mut controllers: Vec<Box<dyn Controller>> = (0..robots)
        .map(|_| -> Box<dyn Controller> {
            match args.controller {
                ControllerKind::Braitenberg => Box::new(Braitenberg::default()),
                ControllerKind::Constant => Box::new(Constant::new(args.left, args.right)),
            }
        })
        .collect();
    controllers.iter_mut().for_each(|c| c.reset());

    let mut trace = match &args.trace {
        Some(path) => {
            let mut w = csv::Writer::from_path(path)
                .with_context(|| format!("cannot create trace file '{}'", path.display()))?;
            let mut header = vec!["time".to_string(), "robot".into(), "x".into(), "y".into(), "heading".into()];
            header.extend((0..protocol::IR_SENSORS).map(|k| format!("ir{k}")));
            header.extend(["left".to_string(), "right".into()]);
            w.write_record(&header)?;
            Some(w)
        }
        None => None,
    };

    let steps = (args.seconds / world.config().step_seconds).round().max(1.0) as u64;
    let started = Instant::now();
    let mut rows = 0u64;
    let mut commands = vec![(0.0, 0.0); robots];
    for _ in 0..steps {
        let readings = world.sense_all();
        let time = world.truth().time;
        for (i, reading) in readings.iter().enumerate() {
            let truth = world.truth().robots[i];
            if truth.status != RobotStatus::Active {
                commands[i] = (0.0, 0.0);
                continue;
            }
            let speeds = controllers[i].step(reading);
            commands[i] = (speeds.left, speeds.right);
            if let Some(w) = trace.as_mut() {
                let mut record = vec![
                    time.to_string(),
                    i.to_string(),
                    truth.pose.x.to_string(),
                    truth.pose.y.to_string(),
                    truth.pose.theta.to_string(),
                ];
                record.extend(reading.ir.iter().map(|v| v.to_string()));
                record.extend([speeds.left.to_string(), speeds.right.to_string()]);
                w.write_record(&record)?;
                rows += 1;
            }
        }
        world.step(&commands);
    }
    let elapsed = started.elapsed().as_secs_f64();
    if let Some(mut w) = trace {
        w.flush().context("cannot write the trace file")?;
    }

    let truth = world.truth();
    let simulated = truth.time;
    let collisions: u32 = truth.robots.iter().map(|r| r.collisions).sum();
    let contact_steps: u32 = truth.robots.iter().map(|r| r.contact_steps).sum();
    println!("arena:      {name} ({robots} robots, seed {}, {:?} controller)", args.seed, args.controller);
    println!("steps:      {steps} of {} s, {simulated:.2} s simulated", world.config().step_seconds);
    println!(
        "wall-clock: {:.3} s, {:.0}x real time",
        elapsed,
        if elapsed > 0.0 { simulated / elapsed } else { f64::INFINITY }
    );
    println!("collisions: {collisions} (robot-steps in contact: {contact_steps})");
    if let Some(path) = &args.trace {
        println!("trace:      {} ({rows} rows)", path.display());
    }
    Ok(())
}
