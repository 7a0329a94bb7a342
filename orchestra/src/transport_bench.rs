//! `swarm bench`: what the transport costs, what the distributed lockstep
//! loop costs on top of it, and what the same experiments cost in one
//! process, measured in one run on this machine, so that a choice of
//! transport rests on numbers (docs/decisions.md, "Transport").
//!
//! 1. **The floor.** A plain two-process ping-pong of 120 bytes over
//!    loopback TCP and over a Unix socket, no Zenoh, blocking on the socket
//!    as our processes do (`floor`): the machine's own round trip,
//!    which on a virtual machine is mostly the cost of waking a sleeping
//!    process. Every figure below is also given as a ratio to it.
//! 2. **Zenoh round trip.** A router session (as the arena is) publishes a
//!    real `SensorReading` frame on a robot's reading key with the step QoS
//!    and a client session (as an agent is) answers each with a
//!    `WheelCommand` in its receive callback, through `net` and
//!    `protocol::codec`: once with both sessions in this process, then with
//!    the client in another process (`swarm bench --pong ENDPOINT`, hidden)
//!    over each link of `--transports` (`crate::transport`).
//!    The floors and round trips are measured twice: idle, and with a
//!    process spinning on a core (`--spin`), since a busy core changes the
//!    wake-up cost tenfold.
//! 3. **Distributed loop.** Short experiments built from the `quick` preset
//!    with 1, 4 and 8 robots (`--agents`), run through the same code as
//!    `swarm run` (arena and agent processes over Zenoh), once per link.
//!    The cost of a control step is the wall time of the learning phase
//!    (first round start to run end, seen by the launcher: process start-up
//!    and the a posteriori evaluation excluded) over rounds x steps per
//!    round; its CPU time and context switches are those of every process
//!    (`getrusage` of this one and its reaped children, start-up included).
//! 4. **In-process.** The same experiments through `engine::inprocess::run`.
//! 5. **Memory.** The peak resident set of every process.
//! 6. **`--table-11-3`.** The 25 simulated hours of table-11.3-ocbad, both
//!    ways (minutes; off by default), the distributed run over the link
//!    `auto` picks.
//!
//! Results: a Markdown table on stdout, the figures as JSON with `--json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use engine::experiment::Experiment;
use engine::inprocess::{self, RunOutcome};
use engine::rundir::RunDir;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use net::{Bus, Mode, Qos, Received, ZenohArgs};
use protocol::{KeySpace, Message, RobotId, SensorReading, WheelCommand, WheelSpeeds};
use serde::Serialize;

pub mod floor;

use crate::distributed::{self, Timing};
use crate::run::RunProgress;
use crate::transport::Transport;
use floor::{Load, Socket, Spinner, Usage};

/// What `swarm bench` is asked to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Round trips measured by each ping-pong, after a warm-up of a tenth as many.
    pub round_trips: usize,
    /// Robot (agent) counts of the loop experiments.
    pub agents: Vec<usize>,
    /// Evaluation span t_e of the loop experiments, seconds.
    pub evaluation_seconds: f64,
    /// PSO iterations of the loop experiments.
    pub iterations: u32,
    /// A tiny run for tests: 300 round trips, 1 and 2 agents, one iteration of
    /// 1 s rounds (overrides the four fields above).
    pub quick: bool,
    /// Also run table-11.3-ocbad (25 simulated hours) distributed and in-process.
    pub table_11_3: bool,
    /// Write the figures to this JSON file.
    pub json: Option<PathBuf>,
    /// Keep the runs' directories here instead of in a temporary directory.
    pub keep: Option<PathBuf>,
    /// Zenoh links measured (round trips and loops).
    pub transports: Vec<Transport>,
}

/// Everything `swarm bench` measured (the `--json` file).
#[derive(Serialize, Debug, Clone)]
pub struct Report {
    /// Logical CPUs of the machine.
    pub cpus: usize,
    /// "release" or "debug": figures of a debug build are not the program's.
    pub profile: &'static str,
    pub round_trips: Vec<RoundTrip>,
    pub loops: Vec<LoopFigure>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub table_11_3: Vec<LongRun>,
    /// Peak resident set of this process (the launcher, and every in-process
    /// run), kB.
    pub bench_peak_rss_kb: u64,
}

/// Latency of one reading out and one command back.
#[derive(Serialize, Debug, Clone)]
pub struct RoundTrip {
    /// "raw tcp" / "raw unix" (the floor: no Zenoh), "zenoh in-process"
    /// (both sessions here, TCP) or "zenoh" (the client in another process).
    pub kind: &'static str,
    /// The Zenoh link (none for the raw floors).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transport: Option<Transport>,
    /// Whether the other core was kept busy.
    pub load: Load,
    pub samples: usize,
    /// Encoded frame sizes, bytes: the reading (ping) and the command (pong).
    pub ping_bytes: usize,
    pub pong_bytes: usize,
    pub min_us: f64,
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    /// CPU time of every process per round trip (user + system), us; the
    /// pong process's start-up included.
    pub cpu_us: f64,
    /// Context switches of every process per round trip.
    pub context_switches: f64,
    /// p50 over the raw TCP floor's p50 under the same load.
    pub over_floor: f64,
}

/// Cost of one control step of a learning run.
#[derive(Serialize, Debug, Clone)]
pub struct LoopFigure {
    /// "distributed" or "in-process".
    pub mode: &'static str,
    /// The Zenoh link (distributed only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transport: Option<Transport>,
    pub agents: usize,
    pub population: usize,
    pub rounds: u64,
    pub steps_per_round: u32,
    /// Wall time of the learning phase, s.
    pub learning_seconds: f64,
    /// Wall time before the first round started (processes starting,
    /// joining and preparing), s; 0 in-process.
    pub startup_seconds: f64,
    /// learning_seconds / (rounds x steps_per_round), microseconds.
    pub per_step_us: f64,
    /// per_step_us over the cross-process round trip's p50 (of the same
    /// link when distributed, of the default TCP one in-process).
    pub per_step_over_rtt: f64,
    /// per_step_us over the raw TCP floor's p50 (idle).
    pub per_step_over_floor: f64,
    /// CPU time of every process per step (user + system), us: start-up
    /// included for the processes of a distributed run.
    pub cpu_us_per_step: f64,
    /// CPU time per step and agent, us.
    pub cpu_us_per_agent_step: f64,
    /// Context switches of every process per step.
    pub context_switches_per_step: f64,
    /// p50 of a shorter cross-process round trip measured just before this
    /// run (distributed only): on a shared machine the load changes within
    /// a minute, and this ratio compares figures taken under the same load.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nearby_rtt_p50_us: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub per_step_over_nearby_rtt: Option<f64>,
    /// Share of the learning time spent between a round's start and end
    /// (the rest is the round protocol: ready barrier, reports); distributed only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stepping_share: Option<f64>,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Peak resident set of each process, kB (distributed only).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub peak_rss_kb: BTreeMap<String, u64>,
    /// Whether a distributed run's history equals the in-process run's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub same_history_as_in_process: Option<bool>,
}

/// Wall time of a whole preset.
#[derive(Serialize, Debug, Clone)]
pub struct LongRun {
    pub experiment: String,
    pub mode: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transport: Option<Transport>,
    pub rounds: u64,
    pub simulated_hours: f64,
    /// Learning phase only, s.
    pub learning_seconds: f64,
    /// Start-up included (distributed), s.
    pub total_seconds: f64,
    pub real_time_factor: f64,
    /// The target total wall time, s.
    pub target_seconds: f64,
    /// Control steps x the idle raw TCP floor, s: the wall time no
    /// distributed run can beat (distributed only).
    pub steps_times_floor_seconds: f64,
    pub peak_rss_kb: BTreeMap<String, u64>,
}

/// `swarm bench`.
pub fn run(args: &BenchOptions) -> anyhow::Result<()> {
    let (round_trips, agents, evaluation_seconds, iterations) = if args.quick {
        (300, vec![1, 2], 1.0, 1)
    } else {
        (args.round_trips, args.agents.clone(), args.evaluation_seconds, args.iterations)
    };
    if round_trips == 0 {
        bail!("--round-trips is 0, must be at least 1");
    }
    if let Some(&bad) = agents.iter().find(|&&n| n == 0 || n > protocol::MAX_ROBOTS) {
        bail!("--agents has {bad}, each must be between 1 and {}", protocol::MAX_ROBOTS);
    }
    if let Some(auto) = args.transports.iter().find(|t| **t == Transport::Auto) {
        bail!("--transports has {}, name the links to measure (auto is {})", auto.name(), Transport::SAME_HOST.name());
    }
    let (work, temporary) = match &args.keep {
        Some(dir) => (dir.clone(), false),
        None => (std::env::temp_dir().join(format!("swarm-bench-{}", std::process::id())), true),
    };
    std::fs::create_dir_all(&work).with_context(|| format!("cannot create {}", work.display()))?;
    let result = measure(args, round_trips, &agents, evaluation_seconds, iterations, &work);
    if temporary {
        let _ = std::fs::remove_dir_all(&work);
    }
    let report = result?;
    print!("{}", markdown(&report));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn measure(
    args: &BenchOptions,
    round_trips: usize,
    agents: &[usize],
    evaluation_seconds: f64,
    iterations: u32,
    work: &Path,
) -> anyhow::Result<Report> {
    let transports = &args.transports;
    let multi = MultiProgress::new();
    let per_load = 3 + transports.len() as u64;
    let parts =
        2 * per_load + agents.len() as u64 * (1 + transports.len() as u64) + if args.table_11_3 { 2 } else { 0 };
    let overall = multi.add(ProgressBar::new(parts));
    overall.set_style(
        ProgressStyle::with_template("bench [{bar:20}] {pos}/{len} {msg} ({elapsed})")
            .expect("valid template")
            .progress_chars("=> "),
    );

    // Round trips: the raw floors, then Zenoh over each link, idle and with
    // the other core busy.
    let mut trips = Vec::new();
    for load in [Load::Idle, Load::OtherCoreBusy] {
        let spinner = Spinner::start(load)?;
        let mut row = |kind, transport, (times, usage): (Vec<f64>, Usage), sizes: (usize, usize)| {
            let mut t = RoundTrip::of(kind, times, sizes.0, sizes.1);
            (t.transport, t.load, t.cpu_us, t.context_switches) = (transport, load, usage.cpu_us, usage.switches);
            trips.push(t);
            overall.inc(1);
        };
        let floor = (floor::FLOOR_BYTES, floor::FLOOR_BYTES);
        overall.set_message(format!("raw tcp round trip, {}", load.name()));
        row("raw tcp", None, floor::raw_ping(Socket::Tcp, round_trips, work)?, floor);
        overall.set_message(format!("raw unix round trip, {}", load.name()));
        row("raw unix", None, floor::raw_ping(Socket::Unix, round_trips, work)?, floor);
        let sizes = frame_sizes()?;
        overall.set_message(format!("zenoh round trip in-process, {}", load.name()));
        row("zenoh in-process", Some(Transport::Tcp), round_trip_in_process(round_trips, &overall)?, sizes);
        for &t in transports {
            overall.set_message(format!("zenoh round trip {}, {}", t.name(), load.name()));
            row("zenoh", Some(t), round_trip_cross_process(t, round_trips, work, &overall)?, sizes);
        }
        drop(spinner);
    }
    let floor_of = |trips: &[RoundTrip], load: Load| {
        trips.iter().find(|t| t.kind == "raw tcp" && t.load == load).map_or(f64::NAN, |t| t.p50_us)
    };
    let floors: Vec<f64> = trips.iter().map(|t| floor_of(&trips, t.load)).collect();
    for (t, floor) in trips.iter_mut().zip(floors) {
        t.over_floor = t.p50_us / floor;
    }
    let floor = floor_of(&trips, Load::Idle);
    let rtt_of = |t: Transport| {
        trips.iter().find(|r| r.kind == "zenoh" && r.load == Load::Idle && r.transport == Some(t)).map(|r| r.p50_us)
    };

    let mut loops = Vec::new();
    for &n in agents {
        let exp = loop_experiment(n, evaluation_seconds, iterations)?;
        overall.set_message(format!("in-process, {n} agents"));
        let (mut inproc, outcome_in) = in_process_loop(&exp, rtt_of(Transport::Tcp).unwrap_or(f64::NAN))?;
        inproc.per_step_over_floor = inproc.per_step_us / floor;
        overall.inc(1);
        for &t in transports {
            overall.set_message(format!("round trip {} before the loop", t.name()));
            let nearby =
                RoundTrip::of("", round_trip_cross_process(t, (round_trips / 5).max(100), work, &overall)?.0, 0, 0);
            overall.set_message(format!("distributed, {n} agents, {}", t.name()));
            let rtt = rtt_of(t).unwrap_or(f64::NAN);
            let (mut dist, outcome_dist) = distributed_loop(&exp, t, rtt, work, &multi, false)?;
            dist.per_step_over_floor = dist.per_step_us / floor;
            dist.nearby_rtt_p50_us = Some(nearby.p50_us);
            dist.per_step_over_nearby_rtt = Some(dist.per_step_us / nearby.p50_us);
            dist.same_history_as_in_process = Some(same_history(&outcome_in, &outcome_dist));
            overall.inc(1);
            loops.push(dist);
        }
        loops.push(inproc);
    }

    let mut table_11_3 = Vec::new();
    if args.table_11_3 {
        let exp = Experiment::preset("table-11.3-ocbad")?;
        overall.set_message("table-11.3-ocbad, in-process");
        let t0 = Instant::now();
        let mut progress = RunProgress::new(&exp, false);
        multi.add(progress.bar().clone());
        let outcome = inprocess::run(&exp, &mut progress).context("table-11.3-ocbad in-process failed")?;
        let wall = t0.elapsed().as_secs_f64();
        progress.finish();
        overall.inc(1);
        table_11_3.push(LongRun {
            experiment: exp.name.clone(),
            mode: "in-process",
            transport: None,
            rounds: outcome.rounds,
            simulated_hours: outcome.simulated_seconds / 3600.0,
            learning_seconds: wall,
            total_seconds: wall,
            real_time_factor: outcome.simulated_seconds / wall,
            target_seconds: 10.0,
            steps_times_floor_seconds: 0.0,
            peak_rss_kb: BTreeMap::new(),
        });
        overall.set_message("table-11.3-ocbad, distributed");
        let (outcome, timing, memory) = distributed_run(&exp, Transport::SAME_HOST, work, &multi, true)?;
        overall.inc(1);
        let learning = timing.learning_seconds();
        let steps = outcome.rounds as f64 * exp.arena.steps_per_round() as f64;
        table_11_3.push(LongRun {
            experiment: exp.name.clone(),
            mode: "distributed",
            transport: Some(Transport::SAME_HOST),
            rounds: outcome.rounds,
            simulated_hours: outcome.simulated_seconds / 3600.0,
            learning_seconds: learning,
            total_seconds: timing.run_end,
            real_time_factor: outcome.simulated_seconds / learning,
            target_seconds: 300.0,
            steps_times_floor_seconds: steps * floor / 1e6,
            peak_rss_kb: memory,
        });
    }
    overall.finish_and_clear();
    Ok(Report {
        cpus: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        profile: if cfg!(debug_assertions) { "debug" } else { "release" },
        round_trips: trips,
        loops,
        table_11_3,
        bench_peak_rss_kb: crate::system::peak_rss_kb(std::process::id()),
    })
}

/// The loop experiment with `robots` robots: the quick preset with a
/// population of at least one particle per robot, `evaluation_seconds`
/// rounds and `iterations` iterations.
pub fn loop_experiment(robots: usize, evaluation_seconds: f64, iterations: u32) -> anyhow::Result<Experiment> {
    let mut exp = Experiment::preset("quick")?;
    exp.name = format!("bench-loop-{robots}");
    exp.set_robots(robots);
    exp.learning.optimizer.pso.population = exp.learning.optimizer.pso.population.max(robots);
    exp.learning.optimizer.pso.iterations = Some(iterations);
    exp.arena.evaluation_seconds = evaluation_seconds;
    exp.validate().with_context(|| format!("the bench experiment with {robots} robots is not valid"))?;
    Ok(exp)
}

/// Distributed and in-process runs learnt the same: the same iteration
/// records (evaluations so far, believed best, its statistics) and the same
/// evaluation count, which is what `history.csv` holds. The rounds played
/// are reported for both modes, not compared: filler rounds at the end are
/// not part of the learning.
fn same_history(a: &RunOutcome, b: &RunOutcome) -> bool {
    a.history == b.history && a.evaluations == b.evaluations
}

fn in_process_loop(exp: &Experiment, rtt_us: f64) -> anyhow::Result<(LoopFigure, RunOutcome)> {
    let mut progress = RunProgress::new(exp, true);
    let (t0, before) = (Instant::now(), Usage::now());
    let outcome = inprocess::run(exp, &mut progress).with_context(|| format!("{} in-process failed", exp.name))?;
    let wall = t0.elapsed().as_secs_f64();
    let steps = exp.arena.steps_per_round();
    let all_steps = outcome.rounds as f64 * steps as f64;
    let usage = Usage::now().per(before, all_steps);
    let per_step_us = wall * 1e6 / all_steps;
    let figure = LoopFigure {
        mode: "in-process",
        transport: None,
        per_step_over_floor: f64::NAN,
        cpu_us_per_step: usage.cpu_us,
        cpu_us_per_agent_step: usage.cpu_us / exp.robots as f64,
        context_switches_per_step: usage.switches,
        agents: exp.robots,
        population: exp.learning.optimizer.pso.population,
        rounds: outcome.rounds,
        steps_per_round: steps,
        learning_seconds: wall,
        startup_seconds: 0.0,
        per_step_us,
        per_step_over_rtt: per_step_us / rtt_us,
        nearby_rtt_p50_us: None,
        per_step_over_nearby_rtt: None,
        stepping_share: None,
        real_time_factor: outcome.simulated_seconds / wall,
        peak_rss_kb: BTreeMap::new(),
        same_history_as_in_process: None,
    };
    Ok((figure, outcome))
}

fn distributed_loop(
    exp: &Experiment,
    transport: Transport,
    rtt_us: f64,
    work: &Path,
    multi: &MultiProgress,
    visible: bool,
) -> anyhow::Result<(LoopFigure, RunOutcome)> {
    let before = Usage::now();
    let (outcome, timing, memory) = distributed_run(exp, transport, work, multi, visible)?;
    let learning = timing.learning_seconds();
    let steps = exp.arena.steps_per_round();
    let all_steps = outcome.rounds as f64 * steps as f64;
    let usage = Usage::now().per(before, all_steps);
    let per_step_us = learning * 1e6 / all_steps;
    let figure = LoopFigure {
        mode: "distributed",
        transport: Some(transport),
        per_step_over_floor: f64::NAN,
        cpu_us_per_step: usage.cpu_us,
        cpu_us_per_agent_step: usage.cpu_us / exp.robots as f64,
        context_switches_per_step: usage.switches,
        agents: exp.robots,
        population: exp.learning.optimizer.pso.population,
        rounds: outcome.rounds,
        steps_per_round: steps,
        learning_seconds: learning,
        startup_seconds: timing.first_round_start.unwrap_or(0.0),
        per_step_us,
        per_step_over_rtt: per_step_us / rtt_us,
        nearby_rtt_p50_us: None,
        per_step_over_nearby_rtt: None,
        stepping_share: (learning > 0.0).then(|| timing.stepping / learning),
        real_time_factor: outcome.simulated_seconds / learning,
        peak_rss_kb: memory,
        same_history_as_in_process: None,
    };
    Ok((figure, outcome))
}

/// One distributed learning run in a fresh directory under `work`.
fn distributed_run(
    exp: &Experiment,
    transport: Transport,
    work: &Path,
    multi: &MultiProgress,
    visible: bool,
) -> anyhow::Result<(RunOutcome, Timing, BTreeMap<String, u64>)> {
    let dir = work.join(format!("{}-distributed-{}", exp.name, transport.name()));
    let run = RunDir::create(&dir).with_context(|| format!("cannot use run directory {}", dir.display()))?;
    run.write("experiment.toml", exp.to_toml().as_bytes())?;
    let mut progress = RunProgress::new(exp, !visible);
    if visible {
        multi.add(progress.bar().clone());
    }
    let launch = distributed::Launch { transport, ..Default::default() };
    let result = distributed::run_experiment(exp, run.path(), &mut progress, &launch);
    progress.finish();
    let (outcome, extra) = result.with_context(|| format!("{} distributed failed", exp.name))?;
    if !extra.completed {
        bail!("{} distributed did not complete; see the logs in {}", exp.name, dir.join("logs").display());
    }
    if extra.timing.first_round_start.is_none() || extra.timing.run_end <= 0.0 {
        bail!("{} distributed: the launcher saw no round start or no run end", exp.name);
    }
    Ok((outcome, extra.timing, extra.max_rss_kb))
}

// ---------------------------------------------------------------------------
// Round trips

/// A real reading of the quick preset's arena (robot 0, first step): the
/// frame the arena sends each robot at each step.
fn sample_reading() -> anyhow::Result<SensorReading> {
    let exp = Experiment::preset("quick")?;
    let mut arena = inprocess::arena_session(&exp, exp.seed)?;
    let robots: Vec<RobotId> = (0..exp.robots as RobotId).collect();
    arena.start_round(0, &robots)?;
    Ok(arena.readings()[0].clone())
}

fn command_for(reading: &SensorReading) -> WheelCommand {
    WheelCommand {
        robot: reading.robot,
        round: reading.round,
        step: reading.step,
        speeds: WheelSpeeds::new(0.5, -0.25),
    }
}

/// The runtime of the processes' shells: multi-threaded (zenoh needs it),
/// one worker, as the arena and agents build theirs.
fn shell_runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?)
}

fn router_args(endpoint: &str, low_latency: bool) -> ZenohArgs {
    ZenohArgs { listen: vec![endpoint.to_string()], low_latency, ..Default::default() }
}

fn client_args(endpoint: &str, low_latency: bool) -> ZenohArgs {
    ZenohArgs { connect: vec![endpoint.to_string()], connect_timeout_ms: 20_000, low_latency, ..Default::default() }
}

/// Answers every reading on robot 0's key with a command on its command key,
/// until `idle` passes without a reading. It answers as an agent does: in
/// zenoh's receive callback (`Bus::subscribe_with`), so the round trip is
/// the floor of the agents' step path, not of a slower one.
async fn pong(bus: &Bus, idle: Duration) -> anyhow::Result<u64> {
    use std::sync::atomic::{AtomicU64, Ordering};
    let keys = bus.keys().clone();
    let commands = Arc::new(bus.publisher(keys.command(0), Qos::Step).await?);
    let answered = Arc::new(AtomicU64::new(0));
    let _readings = {
        let (commands, answered) = (commands.clone(), answered.clone());
        bus.subscribe_with(keys.reading(0), move |m| {
            if let Message::Reading(r) = m.message
                && commands.send_now(&Message::Command(command_for(&r))).is_ok()
            {
                answered.fetch_add(1, Ordering::Relaxed);
            }
        })
        .await?
    };
    let mut seen = 0;
    let mut last = Instant::now();
    while last.elapsed() < idle {
        tokio::time::sleep(Duration::from_millis(50)).await;
        let now = answered.load(Ordering::Relaxed);
        if now != seen {
            seen = now;
            last = Instant::now();
        }
    }
    Ok(seen)
}

/// `swarm bench --pong ENDPOINT`: the client process of the cross-process
/// round trip.
pub fn pong_process(endpoint: &str, experiment: &str, low_latency: bool) -> anyhow::Result<()> {
    let keys = KeySpace::new(experiment)?;
    shell_runtime()?.block_on(async {
        let bus = Bus::open(&client_args(endpoint, low_latency), Mode::Client, keys)
            .await
            .context("the pong cannot reach the router")?;
        pong(&bus, Duration::from_secs(20)).await?;
        bus.close().await;
        Ok(())
    })
}

/// Sends `warmup + samples` readings one at a time from the router session
/// and times each until its command comes back. The first ping is repeated
/// until the other side answers (it may still be connecting).
async fn ping(bus: &Bus, samples: usize, bar: &ProgressBar, label: &str) -> anyhow::Result<Vec<f64>> {
    let keys = bus.keys().clone();
    let out = bus.publisher(keys.reading(0), Qos::Step).await?;
    let back = bus.subscribe(keys.command(0)).await?;
    let mut reading = sample_reading()?;

    // Handshake: until a command for step 0 comes back.
    let deadline = Instant::now() + Duration::from_secs(30);
    'handshake: loop {
        if Instant::now() > deadline {
            bail!("no answer to the first ping within 30 s");
        }
        reading.step = 0;
        if out.has_subscribers().await {
            out.send(&Message::Reading(reading.clone())).await?;
        }
        while let Some(m) = back.recv(Duration::from_millis(100)).await? {
            if matches!(m.message, Message::Command(c) if c.step == 0) {
                break 'handshake;
            }
        }
    }
    let warmup = (samples / 10).max(50);
    let mut times = Vec::with_capacity(samples);
    for i in 1..=(warmup + samples) as u32 {
        reading.step = i;
        let message = Message::Reading(reading.clone());
        let t0 = Instant::now();
        out.send(&message).await?;
        loop {
            match back.recv(Duration::from_secs(5)).await? {
                Some(Received { message: Message::Command(c), .. }) if c.step == i => break,
                Some(_) => {}
                None => bail!("round trip {i}: no answer within 5 s"),
            }
        }
        let dt = t0.elapsed();
        if i as usize > warmup {
            times.push(dt.as_secs_f64() * 1e6);
        }
        if i % 500 == 0 {
            bar.set_message(format!("round trip, {label} ({i}/{})", warmup + samples));
        }
    }
    Ok(times)
}

/// The encoded sizes of a reading (ping) and a command (pong), bytes.
fn frame_sizes() -> anyhow::Result<(usize, usize)> {
    let reading = sample_reading()?;
    let ping = protocol::encode(&Message::Reading(reading.clone())).len();
    Ok((ping, protocol::encode(&Message::Command(command_for(&reading))).len()))
}

impl RoundTrip {
    fn of(kind: &'static str, mut times: Vec<f64>, ping_bytes: usize, pong_bytes: usize) -> RoundTrip {
        times.sort_by(f64::total_cmp);
        let mean = times.iter().sum::<f64>() / times.len() as f64;
        RoundTrip {
            kind,
            transport: None,
            load: Load::Idle,
            cpu_us: 0.0,
            context_switches: 0.0,
            over_floor: f64::NAN,
            samples: times.len(),
            ping_bytes,
            pong_bytes,
            min_us: times[0],
            mean_us: mean,
            p50_us: percentile(&times, 0.50),
            p90_us: percentile(&times, 0.90),
            p99_us: percentile(&times, 0.99),
            max_us: times[times.len() - 1],
        }
    }
}

/// Nearest-rank percentile of sorted, non-empty `values`.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Both sessions in this process, default TCP: what Zenoh costs without a
/// process boundary.
fn round_trip_in_process(samples: usize, bar: &ProgressBar) -> anyhow::Result<(Vec<f64>, Usage)> {
    let endpoint = format!("tcp/127.0.0.1:{}", crate::system::free_port()?);
    let keys = KeySpace::new("bench-rtt-local")?;
    shell_runtime()?.block_on(async {
        let router = Bus::open(&router_args(&endpoint, false), Mode::Router, keys.clone()).await?;
        let client = Bus::open(&client_args(&endpoint, false), Mode::Client, keys).await?;
        let answering = client.clone();
        let ponger = tokio::spawn(async move { pong(&answering, Duration::from_secs(20)).await });
        let before = Usage::now();
        let result = ping(&router, samples, bar, "in-process").await;
        let usage = Usage::now().per(before, samples as f64);
        ponger.abort();
        client.close().await;
        router.close().await;
        Ok((result?, usage))
    })
}

/// The router here, the pong in another process, over `transport`.
fn round_trip_cross_process(
    transport: Transport,
    samples: usize,
    work: &Path,
    bar: &ProgressBar,
) -> anyhow::Result<(Vec<f64>, Usage)> {
    let link = transport.link(crate::system::free_port()?, false);
    let low_latency = transport.low_latency();
    let experiment = "bench-rtt";
    let keys = KeySpace::new(experiment)?;
    let exe = std::env::current_exe().context("cannot find the swarm executable")?;
    let log = work.join("pong.log");
    let log_file = std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
    let result = shell_runtime()?.block_on(async {
        let router = Bus::open(&router_args(&link.endpoint, low_latency), Mode::Router, keys).await?;
        let before = Usage::now();
        let mut command = tokio::process::Command::new(&exe);
        command.args(["bench", "--pong", &link.endpoint, "--pong-experiment", experiment]);
        if low_latency {
            command.arg("--pong-low-latency");
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log_file))
            .kill_on_drop(true)
            .spawn()
            .context("cannot start the pong process")?;
        let result = ping(&router, samples, bar, transport.name()).await;
        let _ = child.kill().await;
        let usage = Usage::now().per(before, samples as f64);
        router.close().await;
        let times = result.with_context(|| format!("{} round trip (pong log: {})", transport.name(), log.display()))?;
        Ok((times, usage))
    });
    link.clean_up();
    result
}

// ---------------------------------------------------------------------------
// Report

fn markdown(r: &Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let name = |t: &Option<Transport>| t.map_or("-", |t| t.name());
    let _ = writeln!(s, "## swarm bench ({} build, {} CPUs)\n", r.profile, r.cpus);
    let _ = writeln!(
        s,
        "| round trip (reading out, command back) | link | load | frames | p50 us | p90 us | p99 us | p50 / raw tcp p50 | CPU us | context switches |"
    );
    let _ = writeln!(s, "|---|---|---|---|---:|---:|---:|---:|---:|---:|");
    for t in &r.round_trips {
        let _ = writeln!(
            s,
            "| {} ({} samples) | {} | {} | {} B -> {} B | {:.1} | {:.1} | {:.1} | {:.2} | {:.1} | {:.1} |",
            t.kind,
            t.samples,
            name(&t.transport),
            t.load.name(),
            t.ping_bytes,
            t.pong_bytes,
            t.p50_us,
            t.p90_us,
            t.p99_us,
            t.over_floor,
            t.cpu_us,
            t.context_switches,
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| learning loop | link | agents | rounds x steps | learning s | start-up s | per step us | per step / RTT | per step / floor | per step / RTT just before | CPU us per step | CPU us per agent-step | context switches per step | stepping share | real-time factor | peak RSS kB (arena / max agent / all) | same history |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|");
    for l in &r.loops {
        let memory = if l.peak_rss_kb.is_empty() {
            "-".to_string()
        } else {
            let arena = l.peak_rss_kb.get("arena").copied().unwrap_or(0);
            let agent =
                l.peak_rss_kb.iter().filter(|(k, _)| k.starts_with("agent")).map(|(_, &v)| v).max().unwrap_or(0);
            format!("{arena} / {agent} / {}", l.peak_rss_kb.values().sum::<u64>())
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} x {} | {:.3} | {:.2} | {:.1} | {:.2} | {:.2} | {} | {:.1} | {:.1} | {:.1} | {} | {:.0} | {} | {} |",
            l.mode,
            name(&l.transport),
            l.agents,
            l.rounds,
            l.steps_per_round,
            l.learning_seconds,
            l.startup_seconds,
            l.per_step_us,
            l.per_step_over_rtt,
            l.per_step_over_floor,
            match (l.per_step_over_nearby_rtt, l.nearby_rtt_p50_us) {
                (Some(r), Some(t)) => format!("{r:.2} ({t:.0} us)"),
                _ => "-".into(),
            },
            l.cpu_us_per_step,
            l.cpu_us_per_agent_step,
            l.context_switches_per_step,
            l.stepping_share.map(|v| format!("{:.0}%", v * 100.0)).unwrap_or_else(|| "-".into()),
            l.real_time_factor,
            memory,
            l.same_history_as_in_process.map(|b| if b { "yes" } else { "NO" }).unwrap_or("-"),
        );
    }
    let met = |ratio: f64, target: f64| if ratio <= target { "met" } else { "NOT met" };
    let best = r
        .round_trips
        .iter()
        .filter(|t| t.kind == "zenoh" && t.load == Load::Idle)
        .min_by(|a, b| a.p50_us.total_cmp(&b.p50_us));
    if let Some(t) = best {
        let _ = writeln!(
            s,
            "\nTarget, Zenoh round trip under the best link ({}) <= 1.3 x the raw floor (idle): {:.2} x, {}.",
            name(&t.transport),
            t.over_floor,
            met(t.over_floor, 1.3)
        );
    }
    for l in r.loops.iter().filter(|l| l.mode == "distributed" && l.agents == 4) {
        let _ = writeln!(
            s,
            "Target, distributed step with 4 agents ({}) <= 1.5 x the raw floor: {:.2} x, {}; {:.2} x its own RTT.",
            name(&l.transport),
            l.per_step_over_floor,
            met(l.per_step_over_floor, 1.5),
            l.per_step_over_rtt,
        );
    }
    if !r.table_11_3.is_empty() {
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "| preset | mode | link | rounds | simulated h | learning s | total s | steps x floor s | real-time factor | target | |"
        );
        let _ = writeln!(s, "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|");
        for l in &r.table_11_3 {
            let met = if l.total_seconds < l.target_seconds { "met" } else { "NOT met" };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | < {:.0} s | {met} |",
                l.experiment,
                l.mode,
                name(&l.transport),
                l.rounds,
                l.simulated_hours,
                l.learning_seconds,
                l.total_seconds,
                l.steps_times_floor_seconds,
                l.real_time_factor,
                l.target_seconds
            );
        }
    }
    let _ = writeln!(s, "\nPeak RSS of this process (launcher and in-process runs): {} kB.", r.bench_peak_rss_kb);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 50.0);
        assert_eq!(percentile(&v, 0.9), 90.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(percentile(&[7.0], 0.99), 7.0);
    }

    #[test]
    fn loop_experiment_has_a_particle_per_robot() {
        let e = loop_experiment(12, 2.0, 2).unwrap();
        assert_eq!(e.robots, 12);
        assert!(e.learning.optimizer.pso.population >= 12);
        assert_eq!(e.arena.steps_per_round(), (2.0 / e.arena.step_seconds).round() as u32);
    }
}
