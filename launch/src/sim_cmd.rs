//! `swarm sim`'s command line: fixed controllers (or a learnt one) on every
//! robot of an arena for a while (`engine::simulate::SimSetup`), the
//! trajectories to a CSV file, a summary, and optionally the replay in a page.

use std::path::PathBuf;
use std::time::Instant;

use arena::MotorModel;
use engine::simulate::{self, Driver, SimSetup};
use study::behaviour::Tracks;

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
    fn model(self) -> MotorModel {
        match self {
            Motors::TorqueLimited => MotorModel::TorqueLimited,
            Motors::FirstOrder => MotorModel::FirstOrder,
            Motors::Ideal => MotorModel::Ideal,
        }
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
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = view::DEFAULT_LISTEN)]
    pub view: Option<String>,
}

impl SimArgs {
    fn setup(&self) -> SimSetup {
        let driver = match (&self.weights, self.controller) {
            (Some(path), _) => Driver::Weights(path.clone()),
            (None, ControllerKind::Braitenberg) => Driver::Braitenberg,
            (None, ControllerKind::Constant) => Driver::Constant { left: self.left, right: self.right },
            (None, ControllerKind::PotentialField) => Driver::PotentialField,
        };
        SimSetup {
            arena: self.arena.clone(),
            robots: self.robots,
            driver,
            seconds: self.seconds,
            seed: self.seed,
            step_seconds: self.step_seconds,
            no_noise: self.no_noise,
            motors: self.motors.model(),
            fixed_layout: self.fixed_layout,
            trace: self.trace.clone(),
        }
    }
}

/// Runs `swarm sim`.
pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    if args.list_arenas {
        print!("{}", simulate::arena_list());
        return Ok(());
    }
    let mut sim = args.setup().build()?;
    let started = Instant::now();
    let mut tracks = Tracks::default();
    let mut recorder = args.view.as_ref().map(|_| {
        let config = sim.world.config();
        view::replay::Recorder::new(&sim.name, &config.environment, sim.robots, config.step_seconds)
    });
    let summary = match recorder.as_mut() {
        Some(r) => sim.run(&mut [&mut tracks, r])?,
        None => sim.run(&mut [&mut tracks])?,
    };
    print!("{}", sim.report(started.elapsed().as_secs_f64()));
    println!("{}", tracks.behaviour(sim.world.config().step_seconds).line());
    if let Some((path, rows)) = summary.trace_rows {
        println!("trace:      {} ({rows} rows)", path.display());
    }
    if let (Some(listen), Some(recorder)) = (&args.view, recorder) {
        return view::serve_replay(&recorder.finish(), listen);
    }
    Ok(())
}
