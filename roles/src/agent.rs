//! The agent process: a thin driver that moves events from Zenoh into an
//! [`AgentMachine`] (one robot's learner) or a [`CoordinatorMachine`], and
//! their actions back onto Zenoh and into the checkpoint file. The `agent`
//! crate it drives cannot touch the network or the clock (it does not
//! depend on them); every protocol decision is the machines'
//! (`agent::machine`, `docs/protocol.md`).
//!
//! The `agent` binary and `swarm agent` both call [`main`].

use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use net::{Bus, Event, Events, Liveliness, Mode, Pub, Qos, ZenohArgs};
use protocol::{KeySpace, Message, RobotId};
use serde::Deserialize;
use tokio::time::Instant;

pub use agent::machine::Ending;
use agent::machine::{Action, AgentFailure, AgentMachine, AgentOptions, CoordinatorMachine, Input, Learner};
use agent::session::{AgentSession, Coordinator, LearningConfig, SessionError};
use agent::store::{checkpoint_path, read_checkpoint, resume_path, write_atomic};

/// Command line of the agent process.
#[derive(clap::Args, Debug, Clone)]
pub struct AgentArgs {
    /// The experiment file (the launcher writes the run's experiment.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// The robot this agent controls.
    #[arg(long, required_unless_present = "coordinator", conflicts_with = "coordinator")]
    pub robot: Option<RobotId>,
    /// Run the coordinator of a centralised algorithm instead of a robot.
    #[arg(long)]
    pub coordinator: bool,
    /// How long any one wait (for a round to start, a reading, the round's
    /// end, neighbours' reports) may take before the agent gives up on it, ms.
    #[arg(long, default_value_t = 10_000)]
    pub wait_timeout_ms: u64,
    /// How long the agent keeps waiting for a silent arena before it exits
    /// with an error, ms.
    #[arg(long, default_value_t = 120_000)]
    pub give_up_ms: u64,
    /// Directory of the agents' checkpoints: the agent writes its own there
    /// after every completed iteration (atomically), and resumes from it
    /// when it starts and finds one (a restarted agent).
    #[arg(long)]
    pub checkpoint_dir: Option<PathBuf>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// The part of an experiment file an agent reads (besides the header).
#[derive(Deserialize, Debug)]
#[serde(rename_all = "kebab-case")]
struct AgentView {
    learning: LearningConfig,
}

/// Why an agent stopped.
#[derive(Debug, thiserror::Error)]
pub enum AgentProcessError {
    #[error(transparent)]
    Config(#[from] net::RoleConfigError),
    #[error(transparent)]
    Net(#[from] net::NetError),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error("cannot use checkpoint {path}")]
    Checkpoint { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Run(#[from] AgentFailure),
}

/// What the driver waits for when its machine waits for nothing (it never
/// does while the run goes on: only before its start and after its end).
const NO_DEADLINE: Duration = Duration::from_secs(3600);

/// How long the process lets its last messages leave before the session closes.
const LINGER: Duration = Duration::from_millis(50);

impl AgentArgs {
    /// The machine's patience, from the command line.
    pub fn options(&self) -> AgentOptions {
        AgentOptions {
            wait_timeout: Duration::from_millis(self.wait_timeout_ms),
            give_up: Duration::from_millis(self.give_up_ms),
        }
    }
}

/// Runs an agent (or the coordinator) until the run ends or `shutdown`
/// resolves (then as if the launcher had said stop).
pub async fn serve(args: AgentArgs, shutdown: impl Future<Output = ()>) -> Result<Ending, AgentProcessError> {
    let config: net::RoleConfig<AgentView> = net::read_role_config(&args.config)?;
    let (keys, seed, robots, learning) = (config.keys, config.seed, config.robots, config.part.learning);
    // Without a router there is no arena either: give up on both together.
    let mut zenoh = args.zenoh.clone();
    zenoh.connect_timeout_ms = zenoh.connect_timeout_ms.min(args.give_up_ms);
    let bus = Bus::open(&zenoh, Mode::Client, keys.clone()).await?;
    let ending = match args.robot {
        None => {
            let machine = CoordinatorMachine::new(Coordinator::new(seed, &learning)?, robots, args.options());
            serve_coordinator(&bus, machine, shutdown).await
        }
        Some(robot) => {
            let path = args.checkpoint_dir.as_ref().map(|d| checkpoint_path(d, robot));
            let saved = match &path {
                Some(p) => {
                    let dir = p.parent().expect("a checkpoint path has a directory");
                    std::fs::create_dir_all(dir)
                        .map_err(|source| AgentProcessError::Checkpoint { path: dir.to_path_buf(), source })?;
                    read_checkpoint(p).map_err(|source| AgentProcessError::Checkpoint { path: p.clone(), source })?
                }
                None => None,
            };
            let resumed = match &args.checkpoint_dir {
                Some(dir) => take_resume_point(dir, robot, robots, seed, &learning)?,
                None => None,
            };
            let (session, round) = match (resumed, &saved) {
                (Some((s, round)), _) => {
                    tracing::info!(robot, round, completed = s.completed(), "resuming from resume point, in the ring");
                    (s, round)
                }
                (None, Some(bytes)) => {
                    let s = AgentSession::resume(robot, robots, seed, &learning, bytes)?;
                    tracing::info!(robot, completed = s.completed(), "resuming from checkpoint");
                    (s, 0)
                }
                (None, None) => (AgentSession::new(robot, robots, seed, &learning)?, 0),
            };
            let machine = AgentMachine::at_round(session, args.options(), round);
            let resume = args.checkpoint_dir.as_ref().map(|d| resume_path(d, robot));
            serve_agent(&bus, machine, path, resume, shutdown).await
        }
    };
    tokio::time::sleep(LINGER).await;
    bus.close().await;
    ending
}

/// The session and round of robot `robot`'s resume point in `dir`, if it
/// left one, which is removed once read (a later crash resumes from the
/// checkpoint, the safe way). One that cannot be used is set aside as
/// `.resume.bad`, with a warning naming why, and the checkpoint is used.
fn take_resume_point(
    dir: &std::path::Path,
    robot: RobotId,
    robots: usize,
    seed: u64,
    learning: &LearningConfig,
) -> Result<Option<(AgentSession, u64)>, AgentProcessError> {
    let path = resume_path(dir, robot);
    let Some(bytes) =
        read_checkpoint(&path).map_err(|source| AgentProcessError::Checkpoint { path: path.clone(), source })?
    else {
        return Ok(None);
    };
    let resumed = AgentSession::resume_at(robot, robots, seed, learning, &bytes);
    let gone = match &resumed {
        Ok(_) => std::fs::remove_file(&path),
        Err(e) => {
            tracing::warn!(path = %path.display(), "cannot resume from the resume point, using the checkpoint: {e}");
            std::fs::rename(&path, path.with_extension("resume.bad"))
        }
    };
    gone.map_err(|source| AgentProcessError::Checkpoint { path: path.clone(), source })?;
    Ok(resumed.ok())
}

/// A learner's publishers, one per key it speaks on.
struct Publishers {
    /// Commands answering readings held before their round started (the
    /// others are sent from the receive callback).
    command: Option<Arc<Pub>>,
    ready: Option<Pub>,
    report: Option<Pub>,
    progress: Option<Pub>,
    assign: Option<Pub>,
    history: Pub,
}

impl Publishers {
    fn send_on(&self, message: &Message) -> &Pub {
        let publisher = match message {
            Message::Command(_) => self.command.as_deref(),
            Message::Ready(_) => self.ready.as_ref(),
            Message::Report(_) => self.report.as_ref(),
            Message::Progress(_) => self.progress.as_ref(),
            Message::Assignment(_) => self.assign.as_ref(),
            Message::History(_) => Some(&self.history),
            _ => None,
        };
        publisher.unwrap_or_else(|| unreachable!("this learner's machine does not send {message:?}"))
    }
}

async fn serve_agent(
    bus: &Bus,
    machine: AgentMachine,
    checkpoint: Option<PathBuf>,
    resume: Option<PathBuf>,
    shutdown: impl Future<Output = ()>,
) -> Result<Ending, AgentProcessError> {
    let keys = bus.keys().clone();
    let robot = machine.robot();
    let origin = Instant::now();
    let machine = Arc::new(Mutex::new(machine));
    // Subscribe to everything before saying anything (no slow joiners).
    // Readings are answered in zenoh's receive thread, where they arrive.
    let command_pub = Arc::new(bus.publisher(keys.command(robot), Qos::Step).await?);
    let _readings = {
        let machine = machine.clone();
        let command_pub = command_pub.clone();
        bus.subscribe_with(keys.reading(robot), move |received| {
            if let Message::Reading(reading) = received.message {
                let command = machine.lock().expect("machine lock").answer_reading(origin.elapsed(), &reading);
                if let Some(command) = command
                    && let Err(e) = command_pub.send_now(&Message::Command(command))
                {
                    tracing::warn!("cannot send a command: {e}");
                }
            }
        })
        .await?
    };
    let mut events = Events::new();
    let mut subscriptions = Vec::new();
    for key in [keys.round_start(), keys.round_end(), keys.run_end(), keys.control(), keys.assign()] {
        subscriptions.push(bus.subscribe_into(key, &events).await?);
    }
    let _live =
        [bus.watch_into(keys.all_alive_robots(), &events).await?, bus.watch_into(keys.alive_arena(), &events).await?];
    let publishers = Publishers {
        command: Some(command_pub),
        ready: Some(bus.publisher(keys.ready(robot), Qos::Round).await?),
        report: Some(bus.publisher(keys.report(robot), Qos::Round).await?),
        progress: Some(bus.publisher(keys.progress(robot), Qos::Telemetry).await?),
        assign: None,
        history: bus.publisher(keys.history(robot), Qos::Round).await?,
    };
    let shell = Shell { bus, origin, publishers, checkpoint, resume };
    // The reports it needs are subscribed to before the token says it is here.
    machine.lock().expect("machine lock").start(origin.elapsed());
    let actions = drain(&machine);
    let ended = shell.carry_out(actions, &mut subscriptions, &events).await?;
    let _token = bus.token(keys.alive_robot(robot)).await?;
    if let Some(ending) = ended {
        return Ok(ending);
    }
    shell.drive(&machine, &mut events, &mut subscriptions, shutdown).await
}

async fn serve_coordinator(
    bus: &Bus,
    machine: CoordinatorMachine,
    shutdown: impl Future<Output = ()>,
) -> Result<Ending, AgentProcessError> {
    let keys = bus.keys().clone();
    let mut events = Events::new();
    let mut subscriptions = Vec::new();
    for key in [keys.round_end(), keys.run_end(), keys.control(), keys.all_reports()] {
        subscriptions.push(bus.subscribe_into(key, &events).await?);
    }
    let _live =
        [bus.watch_into(keys.all_alive_robots(), &events).await?, bus.watch_into(keys.alive_arena(), &events).await?];
    let publishers = Publishers {
        command: None,
        ready: None,
        report: None,
        progress: None,
        assign: Some(bus.publisher(keys.assign(), Qos::Round).await?),
        history: bus.publisher(keys.coordinator_history(), Qos::Round).await?,
    };
    let _token = bus.token(keys.alive_coordinator()).await?;
    let shell = Shell { bus, origin: Instant::now(), publishers, checkpoint: None, resume: None };
    let machine = Arc::new(Mutex::new(machine));
    machine.lock().expect("machine lock").start(shell.origin.elapsed());
    shell.drive(&machine, &mut events, &mut subscriptions, shutdown).await
}

/// The actions a machine has queued.
fn drain<M: Learner>(machine: &Mutex<M>) -> Vec<Action> {
    let mut m = machine.lock().expect("machine lock");
    std::iter::from_fn(|| m.poll()).collect()
}

/// What a learner's driver needs to carry out its machine's actions.
struct Shell<'a> {
    bus: &'a Bus,
    origin: Instant,
    publishers: Publishers,
    /// Where this agent's checkpoint goes (none: it keeps none).
    checkpoint: Option<PathBuf>,
    /// Where its resume point goes, when it gives up on the arena.
    resume: Option<PathBuf>,
}

impl Shell<'_> {
    /// Carries out `actions` in order; `Some` when the machine finished.
    async fn carry_out(
        &self,
        actions: Vec<Action>,
        subscriptions: &mut Vec<net::CallbackSub>,
        events: &Events,
    ) -> Result<Option<Ending>, AgentProcessError> {
        for action in actions {
            match action {
                Action::Send(message) => self.publishers.send_on(&message).send(&message).await?,
                Action::Listen(robot) => {
                    subscriptions.push(self.bus.subscribe_into(self.bus.keys().report(robot), events).await?)
                }
                Action::Checkpoint(bytes) => {
                    // Atomically: a kill never leaves a torn file.
                    if let Some(path) = &self.checkpoint {
                        write_atomic(path, &bytes)
                            .map_err(|source| AgentProcessError::Checkpoint { path: path.clone(), source })?;
                    }
                }
                Action::ResumePoint(bytes) => {
                    if let Some(path) = &self.resume {
                        write_atomic(path, &bytes)
                            .map_err(|source| AgentProcessError::Checkpoint { path: path.clone(), source })?;
                        tracing::info!(path = %path.display(), "left a resume point");
                    }
                }
                Action::Finished(result) => return Ok(Some(result?)),
            }
        }
        Ok(None)
    }

    /// Moves events into the machine and its actions onto the network until
    /// the run is over. No protocol decision is made here.
    async fn drive<M: Learner>(
        &self,
        machine: &Mutex<M>,
        events: &mut Events,
        subscriptions: &mut Vec<net::CallbackSub>,
        shutdown: impl Future<Output = ()>,
    ) -> Result<Ending, AgentProcessError> {
        let keys = self.bus.keys().clone();
        let mut shutdown = std::pin::pin!(shutdown);
        let mut stopping = false;
        loop {
            if let Some(ending) = self.carry_out(drain(machine), subscriptions, events).await? {
                return Ok(ending);
            }
            let now = self.origin.elapsed();
            let deadline = machine.lock().expect("machine lock").deadline();
            // Far enough to mean "no deadline", near enough to add to an Instant.
            let deadline = self.origin + deadline.unwrap_or(now + NO_DEADLINE);
            let input = tokio::select! {
                event = events.next_before(deadline) => event.map(|e| to_input(&keys, e)),
                () = &mut shutdown, if !stopping => {
                    stopping = true;
                    Some(Some(Input::Stop))
                }
            };
            let mut m = machine.lock().expect("machine lock");
            match input {
                None => m.handle_timeout(self.origin.elapsed()),
                Some(Some(input)) => m.handle(self.origin.elapsed(), input),
                Some(None) => {}
            }
        }
    }
}

/// The machine's input for an event (`None`: not the protocol's).
fn to_input(keys: &KeySpace, event: Event) -> Option<Input> {
    match event {
        Event::Message(received) => Some(Input::Message(received.message)),
        Event::Live(Liveliness::Alive(k)) if k == keys.alive_arena() => Some(Input::ArenaUp),
        Event::Live(Liveliness::Gone(k)) if k == keys.alive_arena() => Some(Input::ArenaGone),
        Event::Live(Liveliness::Alive(k)) => keys.robot_of(&k).map(Input::RobotUp),
        Event::Live(Liveliness::Gone(k)) => keys.robot_of(&k).map(Input::RobotGone),
    }
}

/// Entry point of the `agent` binary and of `swarm agent`.
pub fn main(args: AgentArgs) -> std::process::ExitCode {
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let who = match args.robot {
        Some(r) => format!("agent {r}"),
        None => "coordinator".to_string(),
    };
    match runtime.block_on(serve(args, net::stop_signal())) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {who}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
