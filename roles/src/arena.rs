//! The arena process: a thin driver that moves events from Zenoh into an
//! [`ArenaMachine`] and its actions back onto Zenoh. The `arena` crate it
//! drives cannot touch the network or the clock (it does not depend on
//! them); every protocol decision is the machine's (`arena::machine`,
//! `docs/protocol.md`).
//!
//! The `arena` binary and `swarm arena` both call [`main`].

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use fitness::{MetricConfig, MetricKind};
use net::{Bus, Event, Events, Liveliness, Mode, Pub, Qos, ZenohArgs};
use protocol::{KeySpace, Message, RobotId};
use serde::Deserialize;
use tokio::time::Instant;

use arena::machine::{Action, ArenaFailure, ArenaMachine, ArenaOptions, Input};
use arena::session::{ArenaConfig, ArenaSession, Pacing};
use arena::view::ViewStream;

/// Command line of the arena process.
#[derive(clap::Args, Debug, Clone)]
pub struct ArenaArgs {
    /// The experiment file (the launcher writes the run's experiment.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Expect a coordinator (centralised algorithms, homogeneous teams): the
    /// run ends when its assignment says the swarm is done.
    #[arg(long)]
    pub coordinator: bool,
    /// Override the experiment's pacing.
    #[arg(long, value_enum)]
    pub pacing: Option<PacingArg>,
    /// How long a step waits for a robot's command before the robot is
    /// treated as gone for the rest of the round, ms.
    #[arg(long, default_value_t = 2_000)]
    pub command_timeout_ms: u64,
    /// How long the arena waits for every robot's agent to appear at start, ms.
    #[arg(long, default_value_t = 60_000)]
    pub join_timeout_ms: u64,
    /// How long a round waits for the live agents' Ready (and the run for
    /// reports and assignments) before going on without the silent ones, ms.
    #[arg(long, default_value_t = 10_000)]
    pub round_timeout_ms: u64,
    /// How long the arena stays up after the run's end, ms: as the router it
    /// carries the learners' histories to whoever collects them (`swarm
    /// collect` across containers needs longer than the loopback default).
    #[arg(long, default_value_t = 100)]
    pub linger_ms: u64,
    /// The most frames per second of wall clock the view stream shows
    /// (`swarm view`); 0 turns it off.
    #[arg(long, default_value_t = arena::view::MAX_FPS)]
    pub view_fps: f64,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PacingArg {
    Lockstep,
    RealTime,
}

/// The parts of an experiment file the arena reads (the rest is the agents').
#[derive(Deserialize, Debug)]
#[serde(rename_all = "kebab-case")]
struct ArenaView {
    arena: ArenaConfig,
    learning: LearningView,
}

#[derive(Deserialize, Debug)]
#[serde(rename_all = "kebab-case")]
struct LearningView {
    metric: MetricKind,
    #[serde(default)]
    metric_config: MetricConfig,
}

/// Why the arena stopped.
#[derive(Debug, thiserror::Error)]
pub enum ArenaProcessError {
    #[error(transparent)]
    Config(#[from] net::RoleConfigError),
    #[error(transparent)]
    Net(#[from] net::NetError),
    #[error(transparent)]
    Arena(#[from] arena::ArenaError),
    #[error(transparent)]
    Metric(#[from] fitness::MetricError),
    #[error(transparent)]
    Run(#[from] ArenaFailure),
}

/// What the driver waits for when its machine waits for nothing (it never
/// does while the run goes on: only before its start and after its end).
const NO_DEADLINE: Duration = Duration::from_secs(3600);

impl ArenaArgs {
    /// The machine's patience, from the command line.
    pub fn options(&self, pacing: Pacing) -> ArenaOptions {
        ArenaOptions {
            coordinator: self.coordinator,
            command_timeout: Duration::from_millis(self.command_timeout_ms),
            join_timeout: Duration::from_millis(self.join_timeout_ms),
            round_timeout: Duration::from_millis(self.round_timeout_ms),
            pacing,
        }
    }
}

/// Runs the arena until the run ends or `shutdown` resolves (then as if
/// the launcher had said stop). Returns the rounds played.
pub async fn serve(args: ArenaArgs, shutdown: impl Future<Output = ()>) -> Result<u64, ArenaProcessError> {
    let config: net::RoleConfig<ArenaView> = net::read_role_config(&args.config)?;
    let (keys, seed, robots, mut view) = (config.keys, config.seed, config.robots, config.part);
    if let Some(p) = args.pacing {
        view.arena.pacing = match p {
            PacingArg::Lockstep => Pacing::Lockstep,
            PacingArg::RealTime => Pacing::RealTime,
        };
    }
    let session = ArenaSession::new(
        &view.arena,
        robots,
        seed,
        view.learning.metric.build_arena_global(&view.learning.metric_config)?,
    )?;
    let machine = ArenaMachine::new(session, robots, args.options(view.arena.pacing));
    let bus = Bus::open(&args.zenoh, Mode::Router, keys.clone()).await?;
    let mut events = Events::new();
    let _subscriptions = [
        bus.subscribe_into(keys.all_ready(), &events).await?,
        bus.subscribe_into(keys.all_commands(), &events).await?,
        bus.subscribe_into(keys.assign(), &events).await?,
        bus.subscribe_into(keys.control(), &events).await?,
    ];
    let _live = bus.watch_into(keys.all_alive_robots(), &events).await?;
    let publishers = Publishers::declare(&bus, robots).await?;
    // Declared after the subscriptions: an agent that sees it can speak.
    let _token = bus.token(keys.alive_arena()).await?;
    tracing::info!(experiment = %keys.prefix(), robots, "arena up");
    let linger = Duration::from_millis(args.linger_ms);
    let view = ViewStream::new(args.view_fps);
    let result = drive(machine, view, &keys, &mut events, &publishers, linger, shutdown).await;
    bus.close().await;
    result
}

/// The arena's publishers, one per key it speaks on.
struct Publishers {
    round_start: Pub,
    round_end: Pub,
    run_end: Pub,
    readings: Vec<Pub>,
    /// The view stream's keys: droppable, low priority (telemetry QoS).
    view_frame: Pub,
    view_layout: Pub,
}

impl Publishers {
    async fn declare(bus: &Bus, robots: usize) -> Result<Publishers, ArenaProcessError> {
        let keys = bus.keys();
        let mut readings = Vec::with_capacity(robots);
        for r in 0..robots {
            readings.push(bus.publisher(keys.reading(r as RobotId), Qos::Step).await?);
        }
        Ok(Publishers {
            round_start: bus.publisher(keys.round_start(), Qos::Round).await?,
            round_end: bus.publisher(keys.round_end(), Qos::Round).await?,
            run_end: bus.publisher(keys.run_end(), Qos::Round).await?,
            readings,
            view_frame: bus.publisher(keys.view_frame(), Qos::Telemetry).await?,
            view_layout: bus.publisher(keys.view_layout(), Qos::Telemetry).await?,
        })
    }

    async fn send(&self, message: &Message) -> Result<(), ArenaProcessError> {
        let publisher = match message {
            Message::Reading(r) => &self.readings[r.robot as usize],
            Message::RoundStart(_) => &self.round_start,
            Message::RoundEnd(_) => &self.round_end,
            Message::RunEnd(_) => &self.run_end,
            Message::View(_) => &self.view_frame,
            Message::Layout(_) => &self.view_layout,
            other => unreachable!("the arena machine does not send {other:?}"),
        };
        Ok(publisher.send(message).await?)
    }
}

/// Moves events into the machine and its actions onto the network until
/// the run is over. No protocol decision is made here.
async fn drive(
    mut machine: ArenaMachine,
    mut view: ViewStream,
    keys: &KeySpace,
    events: &mut Events,
    publishers: &Publishers,
    linger: Duration,
    shutdown: impl Future<Output = ()>,
) -> Result<u64, ArenaProcessError> {
    let origin = Instant::now();
    let now = || origin.elapsed();
    let mut shutdown = std::pin::pin!(shutdown);
    let mut stopping = false;
    machine.start(now());
    loop {
        while let Some(action) = machine.poll() {
            match action {
                Action::Send(message) => publishers.send(&message).await?,
                Action::SendReadings => {
                    for reading in machine.readings() {
                        publishers.send(&Message::Reading(reading.clone())).await?;
                    }
                    // After the readings, so that a step never waits for its picture.
                    let (layout, frame) = view.poll(now(), machine.session());
                    for message in [layout.map(Message::Layout), frame.map(Message::View)].into_iter().flatten() {
                        publishers.send(&message).await?;
                    }
                }
                Action::Finished(result) => {
                    // Its last messages leave, and the router carries the others'.
                    tokio::time::sleep(linger).await;
                    return Ok(result?);
                }
            }
        }
        // Far enough to mean "no deadline", near enough to add to an Instant.
        let deadline = machine.deadline().map_or(origin + now() + NO_DEADLINE, |d| origin + d);
        let event = tokio::select! {
            event = events.next_before(deadline) => event,
            () = &mut shutdown, if !stopping => {
                stopping = true;
                machine.handle(now(), Input::Stop);
                continue;
            }
        };
        match event {
            None => machine.handle_timeout(now()),
            Some(Event::Message(received)) => machine.handle(now(), Input::Message(received.message)),
            Some(Event::Live(change)) => {
                let input = match change {
                    Liveliness::Alive(k) => keys.robot_of(&k).map(Input::AgentUp),
                    Liveliness::Gone(k) => keys.robot_of(&k).map(Input::AgentGone),
                };
                if let Some(input) = input {
                    machine.handle(now(), input);
                }
            }
        }
    }
}

/// Entry point of the `arena` binary and of `swarm arena`.
pub fn main(args: ArenaArgs) -> std::process::ExitCode {
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match runtime.block_on(serve(args, net::stop_signal())) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: arena: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
