//! `swarm bench`: what the transport costs, what the distributed lockstep
//! loop costs on top of it, and what the same experiments cost in one
//! process, measured in one run on this machine.
//!
//! 1. **Round trip.** A router session (as the arena is) publishes a real
//!    `SensorReading` frame on a robot's reading key with the step QoS
//!    (express, real-time priority, blocking) and a client session (as an
//!    agent is) answers each with a `WheelCommand` on the robot's command
//!    key (in its receive callback, as the agents answer), both through
//!    `net` and `protocol::codec`: once with both
//!    sessions in this process, once with the client in another process
//!    (`swarm bench --pong ENDPOINT`, hidden). The cross-process round trip
//!    is the yardstick of everything else: a lockstep step can be no
//!    cheaper than one reading out and one command back.
//! 2. **Distributed loop.** Short experiments built from the `quick` preset
//!    with 1, 4 and 8 robots, run through the same code as `swarm run`
//!    (arena and agent processes over Zenoh on loopback). The cost of a
//!    control step is the wall time of the learning phase (first round
//!    start to run end, seen by the launcher: process start-up and the a
//!    posteriori evaluation excluded) over rounds x steps per round. Its
//!    ratio to the round trip is given twice: to the main measurement, and
//!    to a shorter one taken just before the run (on a shared machine the
//!    load, and with it the round trip, changes within a minute).
//! 3. **In-process.** The same experiments through `launch::engine::run`.
//! 4. **Memory.** The peak resident set of every process.
//! 5. **`--table-11-3`.** The 25 simulated hours of table-11.3-ocbad, both
//!    ways (minutes; off by default).
//!
//! Results: a Markdown table on stdout, the figures as JSON with `--json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use launch::engine::{self, RunOutcome};
use launch::experiment::Experiment;
use launch::rundir::RunDir;
use net::{Bus, Mode, Qos, Received, ZenohArgs};
use protocol::{KeySpace, Message, RobotId, SensorReading, WheelCommand, WheelSpeeds};
use serde::Serialize;

use crate::distributed::{self, Timing};
use crate::run::RunProgress;

/// Command line of `swarm bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Round trips measured by each ping-pong, after a warm-up of a tenth as many.
    #[arg(long, default_value_t = 5_000)]
    pub round_trips: usize,
    /// Robot (agent) counts of the loop experiments, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1, 4, 8])]
    pub agents: Vec<usize>,
    /// Evaluation span t_e of the loop experiments, seconds (the quick preset's is 8).
    #[arg(long, default_value_t = 4.0)]
    pub evaluation_seconds: f64,
    /// PSO iterations of the loop experiments.
    #[arg(long, default_value_t = 3)]
    pub iterations: u32,
    /// A tiny run for tests: 300 round trips, 1 and 2 agents, one iteration of
    /// 1 s rounds (overrides the four options above).
    #[arg(long)]
    pub quick: bool,
    /// Also run table-11.3-ocbad (25 simulated hours) distributed and
    /// in-process. Takes minutes.
    #[arg(long = "table-11-3")]
    pub table_11_3: bool,
    /// Write the figures to this JSON file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Keep the runs' directories (experiment files, process logs) here
    /// instead of in a temporary directory that is removed at the end.
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// Internal: be the client side of the cross-process round trip,
    /// answering pings from the router at ENDPOINT.
    #[arg(long, hide = true, value_name = "ENDPOINT")]
    pub pong: Option<String>,
    /// Internal: the experiment (key prefix) of the round trip.
    #[arg(long, hide = true, default_value = "bench-rtt")]
    pub pong_experiment: String,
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
    /// "in-process" (both sessions here) or "cross-process".
    pub kind: &'static str,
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
}

/// Cost of one control step of a learning run.
#[derive(Serialize, Debug, Clone)]
pub struct LoopFigure {
    /// "distributed" or "in-process".
    pub mode: &'static str,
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
    /// per_step_us over the cross-process round trip's p50.
    pub per_step_over_rtt: f64,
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
    pub rounds: u64,
    pub simulated_hours: f64,
    /// Learning phase only, s.
    pub learning_seconds: f64,
    /// Start-up included (distributed), s.
    pub total_seconds: f64,
    pub real_time_factor: f64,
    /// The target total wall time, s.
    pub target_seconds: f64,
    pub peak_rss_kb: BTreeMap<String, u64>,
}

/// `swarm bench`.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    if let Some(endpoint) = &args.pong {
        return pong_process(endpoint, &args.pong_experiment);
    }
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
    args: &BenchArgs,
    round_trips: usize,
    agents: &[usize],
    evaluation_seconds: f64,
    iterations: u32,
    work: &Path,
) -> anyhow::Result<Report> {
    let multi = MultiProgress::new();
    let parts = 2 + 2 * agents.len() as u64 + if args.table_11_3 { 2 } else { 0 };
    let overall = multi.add(ProgressBar::new(parts));
    overall.set_style(
        ProgressStyle::with_template("bench [{bar:20}] {pos}/{len} {msg} ({elapsed})")
            .expect("valid template")
            .progress_chars("=> "),
    );

    overall.set_message("round trip, in-process");
    let in_process = round_trip_in_process(round_trips, &overall)?;
    overall.inc(1);
    overall.set_message("round trip, cross-process");
    let cross = round_trip_cross_process(round_trips, work, &overall)?;
    overall.inc(1);
    let rtt = cross.p50_us;

    let mut loops = Vec::new();
    for &n in agents {
        let exp = loop_experiment(n, evaluation_seconds, iterations)?;
        overall.set_message(format!("in-process, {n} agents"));
        let (inproc, outcome_in) = in_process_loop(&exp, rtt)?;
        overall.inc(1);
        overall.set_message("round trip, cross-process");
        let nearby = round_trip_cross_process((round_trips / 5).max(100), work, &overall)?.p50_us;
        overall.set_message(format!("distributed, {n} agents"));
        let (mut dist, outcome_dist) = distributed_loop(&exp, rtt, work, &multi, false)?;
        dist.nearby_rtt_p50_us = Some(nearby);
        dist.per_step_over_nearby_rtt = Some(dist.per_step_us / nearby);
        dist.same_history_as_in_process = Some(same_history(&outcome_in, &outcome_dist));
        overall.inc(1);
        loops.push(dist);
        loops.push(inproc);
    }

    let mut table_11_3 = Vec::new();
    if args.table_11_3 {
        let exp = Experiment::preset("table-11.3-ocbad")?;
        overall.set_message("table-11.3-ocbad, in-process");
        let t0 = Instant::now();
        let mut progress = RunProgress::new(&exp, false);
        multi.add(progress.bar().clone());
        let outcome = engine::run(&exp, &mut progress).context("table-11.3-ocbad in-process failed")?;
        let wall = t0.elapsed().as_secs_f64();
        progress.finish();
        overall.inc(1);
        table_11_3.push(LongRun {
            experiment: exp.name.clone(),
            mode: "in-process",
            rounds: outcome.rounds,
            simulated_hours: outcome.simulated_seconds / 3600.0,
            learning_seconds: wall,
            total_seconds: wall,
            real_time_factor: outcome.simulated_seconds / wall,
            target_seconds: 10.0,
            peak_rss_kb: BTreeMap::new(),
        });
        overall.set_message("table-11.3-ocbad, distributed");
        let (outcome, timing, memory) = distributed_run(&exp, work, &multi, true)?;
        overall.inc(1);
        let learning = timing.learning_seconds();
        table_11_3.push(LongRun {
            experiment: exp.name.clone(),
            mode: "distributed",
            rounds: outcome.rounds,
            simulated_hours: outcome.simulated_seconds / 3600.0,
            learning_seconds: learning,
            total_seconds: timing.run_end,
            real_time_factor: outcome.simulated_seconds / learning,
            target_seconds: 300.0,
            peak_rss_kb: memory,
        });
    }
    overall.finish_and_clear();
    Ok(Report {
        cpus: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        profile: if cfg!(debug_assertions) { "debug" } else { "release" },
        round_trips: vec![in_process, cross],
        loops,
        table_11_3,
        bench_peak_rss_kb: distributed::peak_rss_kb(std::process::id()),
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
    let t0 = Instant::now();
    let outcome = engine::run(exp, &mut progress).with_context(|| format!("{} in-process failed", exp.name))?;
    let wall = t0.elapsed().as_secs_f64();
    let steps = exp.arena.steps_per_round();
    let per_step_us = wall * 1e6 / (outcome.rounds as f64 * steps as f64);
    let figure = LoopFigure {
        mode: "in-process",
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
    rtt_us: f64,
    work: &Path,
    multi: &MultiProgress,
    visible: bool,
) -> anyhow::Result<(LoopFigure, RunOutcome)> {
    let (outcome, timing, memory) = distributed_run(exp, work, multi, visible)?;
    let learning = timing.learning_seconds();
    let steps = exp.arena.steps_per_round();
    let per_step_us = learning * 1e6 / (outcome.rounds as f64 * steps as f64);
    let figure = LoopFigure {
        mode: "distributed",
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
    work: &Path,
    multi: &MultiProgress,
    visible: bool,
) -> anyhow::Result<(RunOutcome, Timing, BTreeMap<String, u64>)> {
    let dir = work.join(format!("{}-distributed", exp.name));
    let run = RunDir::create(&dir).with_context(|| format!("cannot use run directory {}", dir.display()))?;
    run.write("experiment.toml", exp.to_toml().as_bytes())?;
    let mut progress = RunProgress::new(exp, !visible);
    if visible {
        multi.add(progress.bar().clone());
    }
    let result = distributed::run_experiment(exp, run.path(), &mut progress, &distributed::Launch::default());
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
    let mut arena = engine::arena_session(&exp, exp.seed)?;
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

fn router_args(endpoint: &str) -> ZenohArgs {
    ZenohArgs { listen: vec![endpoint.to_string()], ..Default::default() }
}

fn client_args(endpoint: &str) -> ZenohArgs {
    ZenohArgs { connect: vec![endpoint.to_string()], connect_timeout_ms: 20_000, ..Default::default() }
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
fn pong_process(endpoint: &str, experiment: &str) -> anyhow::Result<()> {
    let keys = KeySpace::new(experiment)?;
    shell_runtime()?.block_on(async {
        let bus =
            Bus::open(&client_args(endpoint), Mode::Client, keys).await.context("the pong cannot reach the router")?;
        pong(&bus, Duration::from_secs(20)).await?;
        bus.close().await;
        Ok(())
    })
}

/// Sends `warmup + samples` readings one at a time from the router session
/// and times each until its command comes back. The first ping is repeated
/// until the other side answers (it may still be connecting).
async fn ping(bus: &Bus, samples: usize, bar: &ProgressBar, label: &str) -> anyhow::Result<RoundTrip> {
    let keys = bus.keys().clone();
    let out = bus.publisher(keys.reading(0), Qos::Step).await?;
    let back = bus.subscribe(keys.command(0)).await?;
    let mut reading = sample_reading()?;
    let ping_bytes = protocol::encode(&Message::Reading(reading.clone())).len();
    let pong_bytes = protocol::encode(&Message::Command(command_for(&reading))).len();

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
    Ok(RoundTrip::of("", times, ping_bytes, pong_bytes))
}

impl RoundTrip {
    fn of(kind: &'static str, mut times: Vec<f64>, ping_bytes: usize, pong_bytes: usize) -> RoundTrip {
        times.sort_by(f64::total_cmp);
        let mean = times.iter().sum::<f64>() / times.len() as f64;
        RoundTrip {
            kind,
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

fn round_trip_in_process(samples: usize, bar: &ProgressBar) -> anyhow::Result<RoundTrip> {
    let endpoint = format!("tcp/127.0.0.1:{}", distributed::free_port()?);
    let keys = KeySpace::new("bench-rtt-local")?;
    shell_runtime()?.block_on(async {
        let router = Bus::open(&router_args(&endpoint), Mode::Router, keys.clone()).await?;
        let client = Bus::open(&client_args(&endpoint), Mode::Client, keys).await?;
        let answering = client.clone();
        let ponger = tokio::spawn(async move { pong(&answering, Duration::from_secs(20)).await });
        let result = ping(&router, samples, bar, "in-process").await;
        ponger.abort();
        client.close().await;
        router.close().await;
        let mut rtt = result?;
        rtt.kind = "in-process";
        Ok(rtt)
    })
}

fn round_trip_cross_process(samples: usize, work: &Path, bar: &ProgressBar) -> anyhow::Result<RoundTrip> {
    let endpoint = format!("tcp/127.0.0.1:{}", distributed::free_port()?);
    let experiment = "bench-rtt";
    let keys = KeySpace::new(experiment)?;
    let exe = std::env::current_exe().context("cannot find the swarm executable")?;
    let log = work.join("pong.log");
    let log_file = std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
    shell_runtime()?.block_on(async {
        let router = Bus::open(&router_args(&endpoint), Mode::Router, keys).await?;
        let mut child = tokio::process::Command::new(&exe)
            .args(["bench", "--pong", &endpoint, "--pong-experiment", experiment])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log_file))
            .kill_on_drop(true)
            .spawn()
            .context("cannot start the pong process")?;
        let result = ping(&router, samples, bar, "cross-process").await;
        let _ = child.kill().await;
        router.close().await;
        let mut rtt = result.with_context(|| format!("cross-process round trip (pong log: {})", log.display()))?;
        rtt.kind = "cross-process";
        Ok(rtt)
    })
}

// ---------------------------------------------------------------------------
// Report

fn markdown(r: &Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let rtt = r.round_trips.iter().find(|t| t.kind == "cross-process").map(|t| t.p50_us).unwrap_or(f64::NAN);
    let _ = writeln!(s, "## swarm bench ({} build, {} CPUs)\n", r.profile, r.cpus);
    let _ = writeln!(
        s,
        "| round trip (reading out, command back) | frames | p50 us | p90 us | p99 us | p50 / cross-process p50 |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|");
    for t in &r.round_trips {
        let _ = writeln!(
            s,
            "| {} ({} samples) | {} B -> {} B | {:.1} | {:.1} | {:.1} | {:.2} |",
            t.kind,
            t.samples,
            t.ping_bytes,
            t.pong_bytes,
            t.p50_us,
            t.p90_us,
            t.p99_us,
            t.p50_us / rtt
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| learning loop | agents | rounds x steps | learning s | start-up s | per step us | per step / RTT | per step / RTT just before | stepping share | real-time factor | peak RSS kB (arena / max agent / all) | same history |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|");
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
            "| {} | {} | {} x {} | {:.3} | {:.2} | {:.1} | {:.2} | {} | {} | {:.0} | {} | {} |",
            l.mode,
            l.agents,
            l.rounds,
            l.steps_per_round,
            l.learning_seconds,
            l.startup_seconds,
            l.per_step_us,
            l.per_step_over_rtt,
            match (l.per_step_over_nearby_rtt, l.nearby_rtt_p50_us) {
                (Some(r), Some(t)) => format!("{r:.2} ({t:.0} us)"),
                _ => "-".into(),
            },
            l.stepping_share.map(|v| format!("{:.0}%", v * 100.0)).unwrap_or_else(|| "-".into()),
            l.real_time_factor,
            memory,
            l.same_history_as_in_process.map(|b| if b { "yes" } else { "NO" }).unwrap_or("-"),
        );
    }
    if let Some(l) = r.loops.iter().find(|l| l.mode == "distributed" && l.agents == 4) {
        let met = |r: f64| if r <= 1.5 { "met" } else { "NOT met" };
        let _ = write!(
            s,
            "\nTarget, distributed step with 4 agents <= 1.5 x RTT: {:.2} x, {}",
            l.per_step_over_rtt,
            met(l.per_step_over_rtt)
        );
        if let Some(r) = l.per_step_over_nearby_rtt {
            let _ = write!(s, "; against the RTT measured just before: {r:.2} x, {}", met(r));
        }
        let _ = writeln!(s, ".");
    }
    if !r.table_11_3.is_empty() {
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "| preset | mode | rounds | simulated h | learning s | total s | real-time factor | target | |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---|");
        for l in &r.table_11_3 {
            let met = if l.total_seconds < l.target_seconds { "met" } else { "NOT met" };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | < {:.0} s | {met} |",
                l.experiment,
                l.mode,
                l.rounds,
                l.simulated_hours,
                l.learning_seconds,
                l.total_seconds,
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
