//! The processes on the network: experiments sharing a router, and what
//! happens when the other side never comes.

mod support;

use std::time::{Duration, Instant};

use agent::optim::AlgorithmKind;
use engine::Experiment;
use engine::inprocess::{self, Quiet};
use net::{Bus, Mode, ZenohArgs};
use orchestra::system::Role;
use protocol::KeySpace;
use support::process::{Exit, Proc, swarm};
use support::roles::{Heard, Roles, Watcher, loopback};
use support::runs::{TempDir, experiment, write_experiment};

/// A short obstacle-avoidance experiment named `name`.
fn short(name: &str, seed: u64, iterations: u32, algorithm: AlgorithmKind) -> Experiment {
    experiment("quick", name, |e| {
        e.seed = seed;
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.iterations = Some(iterations);
        e.learning.optimizer.algorithm = algorithm.thesis_default();
        if let agent::optim::Algorithm::OcbaD { iteration_budget, .. } = &mut e.learning.optimizer.algorithm {
            *iteration_budget = 4;
        }
    })
}

/// Checks a distributed run against the in-process run of `exp`.
fn assert_as_in_process(exp: &Experiment, heard: &Heard) {
    let run_end = heard.run_end().expect("run end");
    assert!(run_end.completed, "{} did not complete: {run_end:?}", exp.name);
    let in_process = inprocess::run(exp, &mut Quiet).expect("in-process run");
    assert!(!in_process.history.is_empty());
    assert_eq!(
        heard.swarm_history(),
        in_process.history,
        "{}: the distributed history differs from in-process",
        exp.name
    );
    assert_eq!(heard.evaluations(), in_process.evaluations, "{}: evaluations", exp.name);
}

/// Two experiments with different prefixes on one router do not interfere.
///
/// Experiment A's arena is the router (`--listen`); experiment B's arena is a
/// Zenoh client of it (`--mode client --connect`), and all eight agents and
/// both watchers connect to the same port. The two experiments have the same
/// robot ids, so their keys differ only by the prefix; they have different
/// seeds and algorithms, so any message crossing over would change a
/// history. Each must give exactly its in-process history. A plays four
/// times B's rounds so that its router outlives B's run (when A's arena
/// exits, B loses its router); the test checks that it did.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_experiments_share_one_router_without_interfering() {
    const PORT: u16 = 17821;
    let dir = TempDir::new("shared-router");
    let a = short("test-shared-a", 21, 3, AlgorithmKind::OcbaD);
    let b = short("test-shared-b", 22, 2, AlgorithmKind::Pbest);
    assert_eq!(a.robots, b.robots);
    let rounds = |e: &Experiment| inprocess::run(e, &mut Quiet).expect("in-process run").rounds;
    assert!(rounds(&a) >= 3 * rounds(&b), "A ({} rounds) must outlast B ({} rounds)", rounds(&a), rounds(&b));
    let endpoint = loopback(PORT);

    let mut roles_a = Roles::start_arena(&a, dir.path(), &["--listen".into(), endpoint.clone()]);
    let watch_a = Watcher::connect(&endpoint, &a.name).await;
    let watch_b = Watcher::connect(&endpoint, &b.name).await;
    let mut roles_b =
        Roles::start_arena(&b, dir.path(), &["--mode".into(), "client".into(), "--connect".into(), endpoint.clone()]);
    roles_a.start_learners(&a, dir.path(), &endpoint, &[], &[]);
    roles_b.start_learners(&b, dir.path(), &endpoint, &[], &[]);

    let deadline = tokio::time::Instant::now() + Duration::from_secs(90);
    let (heard_a, heard_b) = tokio::join!(watch_a.until_histories(a.robots, deadline), async {
        let heard = watch_b.until_histories(b.robots, deadline).await;
        // Was A's router still serving when B ended? (Otherwise B could not
        // have ended; this documents that the runs overlapped.)
        let a_running = roles_a.arena.try_wait().is_none();
        (heard, a_running)
    });
    let (heard_b, a_running_at_b_end) = heard_b;
    let heard_a = heard_a.unwrap_or_else(|e| panic!("experiment A: {e}\n{}\n{}", roles_a.logs(), roles_b.logs()));
    let heard_b = heard_b.unwrap_or_else(|e| panic!("experiment B: {e}\n{}\n{}", roles_a.logs(), roles_b.logs()));
    let wait = std::time::Instant::now() + Duration::from_secs(20);
    roles_a.wait_success(wait);
    roles_b.wait_success(wait);
    assert!(a_running_at_b_end, "A's arena (the router) had exited before B's run ended");

    assert_as_in_process(&a, &heard_a);
    assert_as_in_process(&b, &heard_b);
    // Each watcher heard its own experiment only (its subscription is the
    // prefix; the reports it saw are of its robots, checked on arrival).
    assert!(heard_a.reports.len() > heard_b.reports.len(), "A ran more rounds than B");
}

/// Known bug (see the report): an agent whose arena dies in the middle of a
/// round never exits. Its step loop (`roles::agent`, `run_agent`) waits
/// for readings with `--wait-timeout-ms`, logs "no reading for 10s" and
/// waits again, forever: `--give-up-ms` is only checked between rounds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn agents_exit_when_their_arena_dies_mid_round() {
    const PORT: u16 = 17825;
    const GIVE_UP_MS: u64 = 2_000;
    let dir = TempDir::new("arena-dies");
    let exp = experiment("quick", "test-arena-dies", |e| e.arena.evaluation_seconds = 30.0);
    let give_up = GIVE_UP_MS.to_string();
    let args = ["--give-up-ms", &give_up, "--wait-timeout-ms", "1000"];
    let (mut roles, watcher) = Roles::start_watched(&exp, dir.path(), PORT, &args, &[]).await;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
    watcher.until_round(0, deadline).await.unwrap_or_else(|e| panic!("{e}\n{}", roles.logs()));
    // Round 1 is 30 simulated seconds long: the arena dies in its middle.
    tokio::time::sleep(Duration::from_millis(300)).await;
    roles.arena.kill();
    let killed = Instant::now();
    let late: Vec<String> = roles
        .learners
        .iter_mut()
        .filter_map(|a| a.wait_until(killed + Duration::from_millis(GIVE_UP_MS + 8_000)).err())
        .collect();
    assert!(
        late.is_empty(),
        "agents still running {} s after their arena died:\n{}",
        GIVE_UP_MS / 1000 + 8,
        late.join("\n")
    );
}

/// Known bug (see the report): an arena whose agents all die never exits.
/// Its ready barrier (`roles::arena`, `Node::run`) times out after
/// `--round-timeout-ms`, finds no participant, logs "no agent is ready;
/// waiting" and waits again, forever.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn arena_exits_when_every_agent_is_gone() {
    const PORT: u16 = 17826;
    let dir = TempDir::new("agents-die");
    let exp = experiment("quick", "test-agents-die", |e| e.arena.evaluation_seconds = 2.0);
    let endpoint = loopback(PORT);
    let arena_args: Vec<String> = [
        "--listen",
        &endpoint,
        "--join-timeout-ms",
        "2000",
        "--round-timeout-ms",
        "1000",
        "--command-timeout-ms",
        "500",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut roles = Roles::start_arena(&exp, dir.path(), &arena_args);
    let watcher = Watcher::connect(&endpoint, &exp.name).await;
    roles.start_learners(&exp, dir.path(), &endpoint, &[], &[]);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
    watcher.until_round(1, deadline).await.unwrap_or_else(|e| panic!("{e}\n{}", roles.logs()));
    for agent in &mut roles.learners {
        agent.kill();
    }
    let killed = Instant::now();
    // Join timeout, round timeout and command timeout are 3.5 s together.
    if let Err(e) = roles.arena.wait_until(killed + Duration::from_secs(12)) {
        panic!("the arena outlived its agents: {e}");
    }
}

/// An agent that finds a router but never its arena (its liveliness token)
/// exits with an error after `--give-up-ms`. The router here is a Zenoh
/// router in the test process serving nobody's experiment.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn agent_without_its_arena_gives_up_in_time() {
    const PORT: u16 = 17822;
    const GIVE_UP_MS: u64 = 1_500;
    let dir = TempDir::new("agent-gives-up");
    let exp = short("test-no-arena", 1, 2, AlgorithmKind::Pbest);
    let config = write_experiment(dir.path(), &exp);
    let endpoint = loopback(PORT);
    let router_args = ZenohArgs { listen: vec![endpoint.clone()], ..Default::default() };
    let router = Bus::open(&router_args, Mode::Router, KeySpace::new("test-router").unwrap()).await.expect("router");

    let exit = tokio::task::spawn_blocking(move || {
        let mut cmd = swarm(Role::Agent(0).args(&config));
        cmd.args(["--give-up-ms", &GIVE_UP_MS.to_string(), "--connect", &endpoint]);
        let mut agent = Proc::spawn("agent 0", cmd, &dir.path().join("agent.log"));
        let exit = agent.wait(Duration::from_secs(15));
        drop(dir);
        exit
    })
    .await
    .unwrap();
    router.close().await;
    assert_gave_up(&exit, GIVE_UP_MS, "arena");
}

/// An agent started with no arena at all (the arena is the router by
/// default, so there is no router either) should exit with an error within
/// its `--give-up-ms` too. It does not: opening the Zenoh session waits
/// for `--connect-timeout-ms` (10 s by default) whatever `--give-up-ms`
/// says. See the report; the fix belongs in `roles::agent::serve`.
#[test]
fn agent_without_any_router_gives_up_in_time() {
    const GIVE_UP_MS: u64 = 1_500;
    let dir = TempDir::new("agent-no-router");
    let exp = short("test-no-router", 1, 2, AlgorithmKind::Pbest);
    let config = write_experiment(dir.path(), &exp);
    let endpoint = loopback(17823);
    let mut cmd = swarm(Role::Agent(0).args(&config));
    cmd.args(["--give-up-ms", &GIVE_UP_MS.to_string(), "--connect", &endpoint]);
    let mut agent = Proc::spawn("agent 0", cmd, &dir.path().join("agent.log"));
    let exit = agent.wait(Duration::from_secs(20));
    assert!(!exit.status.success(), "the agent succeeded without an arena:\n{}", exit.log);
    assert!(
        exit.elapsed < Duration::from_millis(GIVE_UP_MS + 3_000),
        "the agent took {:.1} s to give up (--give-up-ms {GIVE_UP_MS}):\n{}",
        exit.elapsed.as_secs_f64(),
        exit.log
    );
}

/// An arena whose agents never come exits with the join-timeout error
/// after `--join-timeout-ms`.
#[test]
fn arena_without_agents_times_out_joining() {
    const JOIN_MS: u64 = 1_500;
    let dir = TempDir::new("arena-alone");
    let exp = short("test-arena-alone", 1, 2, AlgorithmKind::Pbest);
    let config = write_experiment(dir.path(), &exp);
    let mut cmd = swarm(Role::Arena.args(&config));
    cmd.args(["--join-timeout-ms", &JOIN_MS.to_string(), "--listen", &loopback(17824)]);
    let started = Instant::now();
    let mut arena = Proc::spawn("arena", cmd, &dir.path().join("arena.log"));
    let exit = arena.wait(Duration::from_secs(15));
    assert!(!exit.status.success(), "the arena succeeded without agents:\n{}", exit.log);
    let expected = format!("only 0 of {} agents appeared within {JOIN_MS} ms", exp.robots);
    assert!(exit.log.contains(&expected), "the arena's error does not say '{expected}':\n{}", exit.log);
    assert!(started.elapsed() >= Duration::from_millis(JOIN_MS), "the arena gave up before its join timeout");
    assert!(
        exit.elapsed < Duration::from_millis(JOIN_MS + 3_000),
        "the arena took {:.1} s to give up (--join-timeout-ms {JOIN_MS})",
        exit.elapsed.as_secs_f64()
    );
}

/// The agent failed, said why, and did so between `give_up_ms` and a few
/// seconds after it.
fn assert_gave_up(exit: &Exit, give_up_ms: u64, what: &str) {
    assert!(!exit.status.success(), "the agent succeeded without an arena:\n{}", exit.log);
    assert!(
        exit.log.contains("giving up") && exit.log.contains(&format!("no {what} for {give_up_ms} ms")),
        "the agent's error does not say it gave up waiting for the {what}:\n{}",
        exit.log
    );
    assert!(exit.elapsed >= Duration::from_millis(give_up_ms), "gave up after {:?}", exit.elapsed);
    assert!(
        exit.elapsed < Duration::from_millis(give_up_ms + 3_000),
        "the agent took {:.1} s to give up (--give-up-ms {give_up_ms})",
        exit.elapsed.as_secs_f64()
    );
}

/// A SIGTERM to the arena is a clean stop: it finishes the round in
/// progress, ends the run (not completed), and every agent hands over its
/// history and exits successfully.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_terminated_arena_ends_the_run_cleanly() {
    const PORT: u16 = 17827;
    let dir = TempDir::new("arena-sigterm");
    let exp = experiment("quick", "test-arena-sigterm", |e| e.arena.evaluation_seconds = 2.0);
    let (mut roles, watcher) = Roles::start_watched(&exp, dir.path(), PORT, &[], &[]).await;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
    watcher.until_round(0, deadline).await.unwrap_or_else(|e| panic!("{e}\n{}", roles.logs()));
    roles.arena.signal(libc::SIGTERM);
    let heard = watcher
        .until_histories(exp.robots, tokio::time::Instant::now() + Duration::from_secs(30))
        .await
        .unwrap_or_else(|e| panic!("{e}\n{}", roles.logs()));
    let end = heard.run_end().expect("a run end");
    assert!(!end.completed, "stopped, not completed: {end:?}");
    assert!(end.rounds >= 1, "the round in progress was finished: {end:?}");
    roles.wait_success(Instant::now() + Duration::from_secs(20));
}

/// A role that fails says why on the launcher's terminal: the arena of a
/// distributed run that cannot place 64 robots in a 1 m square exits, and
/// `swarm run` prints the arena's own error line, as the in-process run
/// prints the same cause.
#[test]
fn a_failed_arena_names_its_error() {
    let dir = TempDir::new("failed-arena");
    let exp = experiment("quick", "test-failed-arena", |e| {
        e.robots = 64;
        e.arena.environment = arena::session::EnvironmentSpec::Preset("square-1m".into());
    });
    let config = write_experiment(dir.path(), &exp);
    let cause = "cannot place the layout of 'square-1m' without overlap";
    let mut in_process = swarm(["run", "--quiet", "--in-process", "--config"]);
    in_process.arg(&config).arg("--out").arg(dir.path().join("in-process"));
    let exit = Proc::spawn("swarm run --in-process", in_process, &dir.path().join("in-process.log"))
        .wait(Duration::from_secs(60));
    assert!(!exit.status.success() && exit.log.contains(cause), "the in-process run names the cause:\n{}", exit.log);
    let mut distributed = swarm(["run", "--quiet", "--port", "17864", "--config"]);
    distributed.arg(&config).arg("--out").arg(dir.path().join("distributed"));
    let exit =
        Proc::spawn("swarm run", distributed, &dir.path().join("distributed.log")).wait(Duration::from_secs(120));
    assert!(!exit.status.success(), "the run cannot succeed:\n{}", exit.log);
    let said = exit.log.lines().find(|l| l.contains("arena exited with")).unwrap_or_else(|| panic!("{}", exit.log));
    assert!(said.contains(cause), "the launcher prints the arena's error line:\n{}", exit.log);
}
