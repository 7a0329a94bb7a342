//! Fault tolerance as processes: agents and the arena are
//! SIGKILLed by `swarm run --kill ...` in the middle of a run, and the swarm
//! goes on.
//!
//! The 20-run chaos stress test is outside the default run:
//! `cargo test --release -p launch --test faults -- --ignored --nocapture`.

mod support;

use std::path::Path;
use std::time::Duration;

use agent::session::AgentSession;
use engine::Experiment;
use support::runs::{Mode, RunResult, TempDir, assert_same_learning, experiment, swarm_run, swarm_run_full};

fn short(name: &str, seed: u64) -> Experiment {
    experiment("quick", name, |e| {
        e.seed = seed;
        e.arena.evaluation_seconds = 4.0;
        e.learning.optimizer.pso.iterations = Some(8);
        e.evaluation.final_evaluations = 4;
    })
}

fn faulty(exp: &Experiment, port: u16, dir: &Path, args: &[&str]) -> RunResult {
    swarm_run_full(exp, Mode::Distributed { port }, dir, Duration::from_secs(180), &[], args)
}

/// No role panicked, in any log of the run.
fn no_panics(run: &RunResult) {
    for entry in std::fs::read_dir(run.dir.join("logs")).expect("logs") {
        let path = entry.expect("log").path();
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(!text.contains("panicked"), "{} panicked:\n{text}", path.display());
    }
}

fn faults(run: &RunResult) -> Vec<serde_json::Value> {
    run.summary["faults"].as_array().cloned().unwrap_or_default()
}

fn is(f: &serde_json::Value, target: &str, what: &str) -> bool {
    let t = &f["target"];
    let target_ok = match target {
        "arena" => t == "arena",
        r => t["robot"].as_u64().map(|x| x.to_string()) == Some(r.to_string()),
    };
    let what_ok = if what == "killed" { f["what"] == "killed" } else { f["what"].get("restarted").is_some() };
    target_ok && what_ok
}

#[test]
fn losing_one_of_four_agents_mid_evaluation_the_run_completes() {
    let dir = TempDir::new("kill-one");
    let exp = short("test-kill-one", 2);
    let run = faulty(&exp, 17901, dir.path(), &["--kill", "2@3"]);
    no_panics(&run);
    assert_eq!(run.iterations(), 8, "every iteration of the survivors is in the history");
    let f = faults(&run);
    assert!(f.iter().any(|f| is(f, "2", "killed")), "the lost robot is in the report: {f:?}");
    let losses = run.summary["losses"].as_array().expect("losses");
    assert_eq!(losses.len(), 1);
    assert_eq!(losses[0]["target"], "agent 2");
    assert!(losses[0]["rounds_away"].is_null(), "it never came back");
    // The survivors finished: their final best was evaluated a posteriori.
    assert!(run.final_best()["evaluated_mean"].as_f64().is_some());
    // The arena saw it go and retired it from the ring.
    let arena = std::fs::read_to_string(run.dir.join("logs/arena.log")).expect("arena log");
    assert!(arena.contains("agent gone") && arena.contains("Retire"), "{arena}");
}

#[test]
fn a_killed_agent_restarts_from_its_checkpoint_and_loses_no_completed_iteration() {
    let dir = TempDir::new("restart");
    let exp = experiment("quick", "test-restart", |e| {
        e.seed = 4;
        e.arena.evaluation_seconds = 4.0;
        e.learning.optimizer.pso.iterations = Some(14);
        e.evaluation.final_evaluations = 4;
    });
    let run = faulty(&exp, 17902, dir.path(), &["--kill", "1@2", "--restart-after", "0.3"]);
    no_panics(&run);
    assert_eq!(run.iterations(), 14);
    let f = faults(&run);
    let back = f.iter().find(|f| is(f, "1", "restarted")).unwrap_or_else(|| panic!("no restart: {f:?}"));
    let held = back["what"]["restarted"]["checkpoint_iterations"].as_u64().expect("it had a checkpoint") as usize;
    assert!(held >= 2, "the checkpoint holds the iterations completed before the kill: {held}");
    // Its final checkpoint: the iterations it had completed before the kill
    // are all there (not skipped), and the records never lose evaluations.
    let bytes = std::fs::read(run.dir.join("checkpoints/robot-1.ckpt")).expect("final checkpoint");
    let session = AgentSession::resume(1, exp.robots, exp.seed, &exp.learning, &bytes).expect("loads");
    let history = session.history();
    assert!(history.len() >= held, "{} records, {held} held", history.len());
    assert!(history[..held].iter().all(|r| !r.skipped), "completed iterations were kept");
    let evals: Vec<u64> = history.iter().map(|r| r.evaluations).collect();
    assert!(evals.windows(2).all(|w| w[0] <= w[1]), "{evals:?}");
    // The arena brought it back into the ring; when that was before the
    // run's last iteration, it went on learning to the end.
    let arena = std::fs::read_to_string(run.dir.join("logs/arena.log")).expect("arena log");
    let rejoin = arena.lines().find(|l| l.contains("kind=Rejoin")).unwrap_or_else(|| panic!("no rejoin:\n{arena}"));
    let at: u32 = rejoin
        .split("at=")
        .nth(1)
        .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|t| t.parse().ok())
        .expect("at");
    if at < 14 {
        assert_eq!(history.len(), 14, "back at iteration {at}, it finished the run");
        assert!(history[at as usize..].iter().all(|r| !r.skipped));
        assert!(evals[13] > evals[held - 1], "it evaluated again after rejoining: {evals:?}");
    }
}

#[test]
fn a_killed_arena_is_restarted_and_the_interrupted_round_is_redone_exactly() {
    let dir = TempDir::new("arena");
    let exp = short("test-arena-kill", 5);
    let clean = swarm_run(&exp, Mode::InProcess, dir.path(), Duration::from_secs(60));
    let run = faulty(&exp, 17903, dir.path(), &["--kill", "arena@3", "--restart-after", "0.5"]);
    no_panics(&run);
    let f = faults(&run);
    assert!(f.iter().any(|f| is(f, "arena", "killed")) && f.iter().any(|f| is(f, "arena", "restarted")), "{f:?}");
    assert!(run.dir.join("logs/arena-2.log").is_file(), "a second arena ran");
    // The round in flight was discarded and played again from the same
    // world: the history (evaluations and every estimate's sample count)
    // is exactly that of the run without the fault: nothing counted twice
    // or half.
    assert_same_learning(&run, &clean);
    for row in 0..run.iterations() {
        assert_eq!(run.history_value(row, "samples"), clean.history_value(row, "samples"));
    }
}

#[test]
fn a_chaos_run_finishes_with_results() {
    let dir = TempDir::new("chaos");
    let exp = short("test-chaos", 11);
    let run = faulty(&exp, 17904, dir.path(), &["--chaos"]);
    no_panics(&run);
    let f = faults(&run);
    assert!(f.iter().any(|f| is(f, "arena", "killed")), "chaos kills the arena once: {f:?}");
    assert!(run.final_best()["evaluated_mean"].as_f64().is_some());
}

/// 20 seeded chaos runs in a row, all finishing with results.
#[test]
#[ignore = "stress test: cargo test --release -p launch --test faults -- --ignored --nocapture"]
fn twenty_chaos_runs_in_a_row() {
    let dir = TempDir::new("chaos-20");
    for seed in 1..=20 {
        let exp = short(&format!("chaos-{seed}"), seed);
        let run = faulty(&exp, 17910, dir.path(), &["--chaos"]);
        no_panics(&run);
        let kills = faults(&run).iter().filter(|f| f["what"] == "killed").count();
        println!(
            "chaos seed {seed}: {kills} kills, {} iterations, final best {:.3} in {:.1} s",
            run.iterations(),
            run.final_best()["evaluated_mean"].as_f64().unwrap_or(f64::NAN),
            run.elapsed.as_secs_f64()
        );
        assert!(run.final_best()["evaluated_mean"].as_f64().is_some(), "seed {seed} has no result");
    }
}

#[test]
fn a_hung_agent_cannot_stall_the_swarm() {
    let dir = TempDir::new("hang");
    let exp = short("test-hang", 6);
    // SIGSTOP: the agent stays connected until its lease (4 s here, longer
    // than the 2 s command deadline) expires.
    let run = faulty(&exp, 17905, dir.path(), &["--hang", "3@2", "--lease-ms", "4000"]);
    no_panics(&run);
    assert_eq!(run.iterations(), 8);
    let f = faults(&run);
    assert!(f.iter().any(|f| f["target"]["robot"] == 3 && f["what"] == "hung"), "{f:?}");
    let arena = std::fs::read_to_string(run.dir.join("logs/arena.log")).expect("arena log");
    // First the command deadline stops its robot for the round, then the
    // lease expires and the ring closes around it.
    let deadline = arena.find("no command before the deadline: robot stops for this round robot=3");
    let gone = arena.find("agent gone robot=3");
    assert!(deadline.is_some() && gone.is_some() && deadline < gone, "{arena}");
    assert!(arena.contains("robot=3 kind=Retire"), "{arena}");
    assert!(run.final_best()["evaluated_mean"].as_f64().is_some());
}

/// A late agent joins a running experiment: the arena starts without it
/// (after its join timeout), retires its robot, and brings it back when it
/// comes; its particles start fresh, skip the iterations they missed and
/// learn to the end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_agent_joins_a_running_experiment() {
    use support::roles::{Roles, Watcher, loopback};
    let dir = TempDir::new("late");
    let exp = experiment("quick", "test-late", |e| {
        e.seed = 7;
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.iterations = Some(30);
    });
    let endpoint = loopback(17906);
    let mut roles = Roles::start_arena(
        &exp,
        dir.path(),
        &["--listen".into(), endpoint.clone(), "--join-timeout-ms".into(), "1500".into()],
    );
    let watcher = Watcher::connect(&endpoint, &exp.name).await;
    roles.start_learners_of(&exp, dir.path(), &endpoint, &[], &[], 3);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
    if let Err(e) = watcher.until_round(6, deadline).await {
        panic!("{e}\n{}", roles.logs());
    }
    roles.start_agent(&exp, dir.path(), &endpoint, 3, &[]);
    let heard = match watcher.until_histories(4, deadline).await {
        Ok(h) => h,
        Err(e) => panic!("{e}\n{}", roles.logs()),
    };
    roles.wait_success(std::time::Instant::now() + Duration::from_secs(20));
    let late = heard.watch.histories.values().find(|h| h.robot() == Some(3)).expect("the late agent's history");
    assert_eq!(late.entries.len(), 30, "it learnt to the end");
    let skipped = late.entries.iter().take_while(|e| e.skipped).count();
    assert!(skipped >= 1, "it skipped the iterations it missed");
    assert!(late.entries[skipped..].iter().all(|e| !e.skipped), "and took part in every later one");
    assert!(late.evaluations > 0);
    assert!(roles.logs().contains("robot=3 kind=Rejoin"), "{}", roles.logs());
}
