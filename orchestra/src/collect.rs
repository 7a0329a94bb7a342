//! `swarm collect`: the watching half of `swarm run`'s launcher, for a run
//! whose roles someone else started (the containers of `swarm compose`,
//! or processes on separate hosts). It connects to the run's router like
//! any client, listens to the run's round, progress and history keys and
//! the learners' liveliness, and at the run's end writes the run directory
//! exactly as `swarm run` does: the outcome from the learners' histories
//! and, for an agent that handed over none (killed, cut off), the
//! checkpoint it left in `<run>/checkpoints` (the rule of
//! `engine::outcome`), then the same a posteriori evaluation.
//!
//! It starts, kills and stops nothing: faults across hosts are the
//! operator's (or docker's), and every role ends on its own at the run's
//! end.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use engine::experiment::Experiment;
use engine::faults::unix_ms;
use engine::outcome::{assemble, simulated_seconds};
use engine::rundir::RunDir;
use engine::watch::RunWatch;
use net::{Bus, Event, Events, Liveliness, Mode, ZenohArgs};
use protocol::{AgentHistory, KeySpace, Learner, Message, RobotId};
use serde::Serialize;
use tokio::time::Instant;

use crate::distributed::{Timing, checkpoint_history};
use crate::run::{RunProgress, finish_run};

/// What `swarm collect` is asked to do.
#[derive(Debug, Clone)]
pub struct CollectOptions {
    /// The experiment file the roles run (the run's `experiment.toml`).
    pub config: PathBuf,
    /// The run directory: the results go here, and the agents' checkpoints
    /// are read from its `checkpoints/`.
    pub out: PathBuf,
    /// How long the collector waits while it hears nothing of the run, ms.
    pub give_up_ms: u64,
    /// How long after the run's end the live learners get to hand over
    /// their histories, ms.
    pub histories_ms: u64,
    /// No progress bar.
    pub quiet: bool,
    pub zenoh: ZenohArgs,
}

/// Facts of a collected run beyond its outcome (`summary.json`'s `extra`).
#[derive(Serialize)]
struct CollectFacts {
    /// Who watched the run: `swarm collect`, not a launcher of processes.
    watched_by: &'static str,
    connect: Vec<String>,
    completed: bool,
    /// Seconds after the collector started.
    timing: Timing,
    /// Wall-clock time (ms since the Unix epoch) when the collector started
    /// and when it saw the first round start: containers share the host's
    /// clock, so these time a deployment from outside.
    started_unix_ms: u64,
    first_round_unix_ms: Option<u64>,
    /// Learners that handed over their history; the others counted with
    /// their checkpoints.
    histories: Vec<String>,
}

/// How often the loop wakes up to show progress and check its patience.
const TICK: Duration = Duration::from_millis(200);
/// How long a learner that went after the run's end may still have its
/// history in flight.
const GONE_GRACE: Duration = Duration::from_millis(500);

/// `swarm collect`.
pub fn run(args: &CollectOptions) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
    runtime.block_on(collect(args))
}

/// What the collector heard of the run.
#[derive(Default)]
struct Heard {
    starts: BTreeMap<u64, f64>,
    ends: BTreeMap<u64, f64>,
    first_round_unix_ms: Option<u64>,
    /// Rounds ended, progress and histories.
    watch: RunWatch,
    alive: BTreeSet<Learner>,
    /// When each learner that is not alive went.
    gone_at: BTreeMap<Learner, Instant>,
    /// When the run's end (`watch.run_end`) was first heard.
    run_end_at: Option<f64>,
}

impl Heard {
    fn take(&mut self, keys: &KeySpace, event: Event, at: f64) {
        match event {
            Event::Message(received) => {
                match &received.message {
                    Message::RoundStart(s) => {
                        self.starts.entry(s.round).or_insert(at);
                        self.first_round_unix_ms.get_or_insert_with(unix_ms);
                    }
                    Message::RoundEnd(e) => {
                        self.ends.entry(e.round).or_insert(at);
                    }
                    Message::RunEnd(_) => {
                        self.run_end_at.get_or_insert(at);
                    }
                    _ => {}
                }
                self.watch.take(received.message);
            }
            Event::Live(change) => {
                let (key, alive) = match change {
                    Liveliness::Alive(k) => (k, true),
                    Liveliness::Gone(k) => (k, false),
                };
                let learner = match keys.robot_of(&key) {
                    Some(r) => Learner::Robot(r),
                    None if key == keys.alive_coordinator() => Learner::Coordinator,
                    None => return,
                };
                if alive {
                    self.alive.insert(learner);
                    self.gone_at.remove(&learner);
                } else {
                    self.alive.remove(&learner);
                    self.gone_at.insert(learner, Instant::now());
                }
            }
        }
    }

    fn show(&self, exp: &Experiment, progress: &mut RunProgress) {
        // The swarm's iteration: the least of the live agents' progress.
        let iteration = self.watch.iteration(|r| self.alive.contains(&Learner::Robot(r)));
        let seconds = simulated_seconds(exp, self.watch.rounds);
        progress.update(iteration as usize, self.watch.evaluations(), self.watch.best(), seconds);
    }
}

async fn collect(args: &CollectOptions) -> anyhow::Result<()> {
    let exp = Experiment::from_file(&args.config)?;
    let run = RunDir::create(&args.out).with_context(|| format!("cannot use run directory {}", args.out.display()))?;
    // The run directory keeps what ran, as `swarm run`'s does (`swarm
    // compose` wrote it there already, and the roles read it).
    if !run.path().join("experiment.toml").exists() {
        run.write("experiment.toml", exp.to_toml().as_bytes())?;
    }
    let mut progress = RunProgress::new(&exp, args.quiet);
    let keys = KeySpace::new(&exp.name)?;
    let started_unix_ms = unix_ms();
    let origin = Instant::now();
    let bus = Bus::open(&args.zenoh, Mode::Client, keys.clone())
        .await
        .with_context(|| format!("the collector cannot reach the router at {:?}", args.zenoh.connect))?;
    let mut events = Events::new();
    let mut subscriptions = Vec::new();
    for key in [keys.round_start(), keys.round_end(), keys.run_end(), keys.all_progress(), keys.all_history()] {
        subscriptions.push(bus.subscribe_into(key, &events).await?);
    }
    let _live = [
        bus.watch_into(keys.all_alive_robots(), &events).await?,
        bus.watch_into(keys.alive_coordinator(), &events).await?,
    ];
    let give_up = Duration::from_millis(args.give_up_ms);
    let mut stop = std::pin::pin!(net::stop_signal());
    let mut heard = Heard::default();
    let mut last_heard = Instant::now();
    // The run.
    while heard.watch.run_end.is_none() {
        let wake = (Instant::now() + TICK).min(last_heard + give_up);
        let event = tokio::select! {
            event = events.next_before(wake) => event,
            () = &mut stop => bail!("stopped by a signal before the run ended; nothing was written"),
        };
        match event {
            Some(event) => {
                last_heard = Instant::now();
                heard.take(&keys, event, origin.elapsed().as_secs_f64());
            }
            None if last_heard.elapsed() >= give_up => bail!(
                "heard nothing of experiment '{}' for {give_up:?} (connect {:?}); is its arena running?",
                exp.name,
                args.zenoh.connect
            ),
            None => {}
        }
        heard.show(&exp, &mut progress);
    }
    // The histories of the learners still alive.
    let mut expected: Vec<Learner> = (0..exp.robots as RobotId).map(Learner::Robot).collect();
    if exp.learning.needs_coordinator() {
        expected.push(Learner::Coordinator);
    }
    let deadline = Instant::now() + Duration::from_millis(args.histories_ms);
    // A learner hands its history over just before it leaves: one that has
    // just gone may still have it in flight.
    let waited_for = |heard: &Heard, l: &Learner| {
        !heard.watch.histories.contains_key(l)
            && (heard.alive.contains(l) || heard.gone_at.get(l).is_some_and(|t| t.elapsed() < GONE_GRACE))
    };
    while expected.iter().any(|l| waited_for(&heard, l)) {
        let wake = if expected.iter().any(|l| heard.alive.contains(l) && !heard.watch.histories.contains_key(l)) {
            deadline
        } else {
            deadline.min(Instant::now() + GONE_GRACE)
        };
        match events.next_before(wake).await {
            Some(event) => heard.take(&keys, event, origin.elapsed().as_secs_f64()),
            None => break,
        }
    }
    drop(subscriptions);
    bus.close().await;
    let missing: Vec<Learner> = expected.iter().copied().filter(|l| !heard.watch.histories.contains_key(l)).collect();
    if heard.watch.histories.is_empty() || missing.contains(&Learner::Coordinator) {
        bail!(
            "only {} of {} learners handed over their history (missing: {missing:?})",
            heard.watch.histories.len(),
            expected.len()
        );
    }
    let mut dead = Vec::new();
    if !exp.learning.needs_coordinator() {
        for l in &missing {
            if let Learner::Robot(r) = l
                && let Some(h) = checkpoint_history(&exp, &run.path().join("checkpoints"), *r)?
            {
                dead.push(h);
            }
        }
    }
    if !missing.is_empty() {
        eprintln!(
            "{} of {} learners handed over their history; {missing:?} count with their checkpoints",
            heard.watch.histories.len(),
            expected.len()
        );
    }
    let (Some(run_end), Some(run_end_at)) = (heard.watch.run_end, heard.run_end_at) else {
        unreachable!("the loop ends at the run's end")
    };
    let histories: Vec<AgentHistory> = std::mem::take(&mut heard.watch.histories).into_values().collect();
    let names = histories.iter().map(|h| format!("{:?}", h.learner)).collect();
    let outcome = assemble(&histories, &dead, run_end.rounds, simulated_seconds(&exp, run_end.rounds), Vec::new());
    let facts = CollectFacts {
        watched_by: "swarm collect",
        connect: args.zenoh.connect.clone(),
        completed: run_end.completed,
        timing: Timing::of(&heard.starts, &heard.ends, run_end_at),
        started_unix_ms,
        first_round_unix_ms: heard.first_round_unix_ms,
        histories: names,
    };
    finish_run(&exp, &run, &outcome, &progress, "distributed", serde_json::to_value(facts)?)
}
