//! A distributed lockstep run and an in-process run of the same experiment
//! learn the same thing (docs/protocol.md, "The round protocol", step 6):
//! the protocol loses, duplicates and reorders nothing that matters.
//!
//! Every experiment here is tiny (2-3 s evaluations, a few iterations) so
//! that the processes' start-up dominates; each test has its own router
//! port and experiment name, so they run in parallel.

mod support;

use std::collections::BTreeSet;
use std::time::Duration;

use agent::optim::AlgorithmKind;
use agent::session::AgentSession;
use engine::Experiment;
use engine::inprocess::{self, Quiet};
use protocol::RobotId;
use support::roles::{Roles, report_subscriptions, wildcard_report_subscription};
use support::runs::{Mode, RunResult, TempDir, assert_same_learning, experiment, swarm_run, swarm_run_full};

const RUN_TIMEOUT: Duration = Duration::from_secs(90);

/// The quick preset cut down: 4 robots, 8 particles, 3 iterations of 2 s
/// evaluations, 3 final evaluations.
fn tiny(name: &str, seed: u64, algorithm: AlgorithmKind) -> Experiment {
    experiment("quick", name, |e| {
        e.seed = seed;
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.iterations = Some(3);
        e.learning.optimizer.algorithm = algorithm.thesis_default();
        e.evaluation.final_evaluations = 3;
        if let agent::optim::Algorithm::OcbaC { iteration_budget, delta, .. } = &mut e.learning.optimizer.algorithm {
            *iteration_budget = 24; // n0 N_p = 16, plus two OCBA steps of 4
            *delta = 4;
        }
        if let agent::optim::Algorithm::OcbaD { iteration_budget, .. } = &mut e.learning.optimizer.algorithm {
            *iteration_budget = 4; // n0 = 2, plus two steps of 1
        }
    })
}

/// Runs `exp` both ways and checks they learnt the same; returns the
/// distributed run.
fn distributed_equals_in_process(exp: &Experiment, port: u16) -> RunResult {
    let dir = TempDir::new(&exp.name);
    let distributed = swarm_run(exp, Mode::Distributed { port }, dir.path(), RUN_TIMEOUT);
    let in_process = swarm_run(exp, Mode::InProcess, dir.path(), RUN_TIMEOUT);
    assert_eq!(distributed.summary["mode"], "distributed");
    assert_eq!(in_process.summary["mode"], "in-process");
    assert_eq!(distributed.summary["extra"]["completed"], true, "the distributed run did not complete");
    let exits = distributed.summary["extra"]["exits"].as_array().expect("exits");
    assert_eq!(exits.len(), 1 + exp.robots + usize::from(exp.learning.needs_coordinator()), "{exits:?}");
    for e in exits {
        assert_eq!(e[1], "exit status: 0", "a role did not exit cleanly: {e}");
    }
    assert_same_learning(&distributed, &in_process);
    eprintln!(
        "{}: {} iterations, distributed {:.1} s, in-process {:.1} s",
        exp.name,
        distributed.iterations(),
        distributed.elapsed.as_secs_f64(),
        in_process.elapsed.as_secs_f64()
    );
    distributed
}

/// Every link the launcher can pick (`--transport`, `auto` among them)
/// learns what the in-process run learns: the transport changes the cost
/// of a message, never which messages arrive or in what order.
#[test]
fn every_transport_learns_the_same_as_in_process() {
    use orchestra::transport::Transport;
    let exp = tiny("test-eq-transport", 6, AlgorithmKind::Pbest);
    let dir = TempDir::new(&exp.name);
    let in_process = swarm_run(&exp, Mode::InProcess, dir.path(), RUN_TIMEOUT);
    for (i, transport) in Transport::CHOICES.into_iter().enumerate() {
        let out = dir.path().join(transport.name());
        std::fs::create_dir_all(&out).expect("a directory per transport");
        let port = 17830 + i as u16;
        let run = swarm_run_full(
            &exp,
            Mode::Distributed { port },
            &out,
            RUN_TIMEOUT,
            &[],
            &["--transport", transport.name()],
        );
        let endpoint = run.summary["extra"]["endpoint"].as_str().unwrap_or_default().to_string();
        let unix = matches!(transport, Transport::Unix | Transport::UnixLowLatency);
        assert_eq!(endpoint.starts_with("unixsock-stream/"), unix, "{}: endpoint {endpoint}", transport.name());
        assert_eq!(run.summary["extra"]["completed"], true, "{}", transport.name());
        assert_same_learning(&run, &in_process);
    }
}

#[test]
fn pbest_distributed_equals_in_process() {
    distributed_equals_in_process(&tiny("test-eq-pbest", 5, AlgorithmKind::Pbest), 17811);
}

#[test]
fn ocbad_distributed_equals_in_process() {
    let run = distributed_equals_in_process(&tiny("test-eq-ocbad", 6, AlgorithmKind::OcbaD), 17812);
    // OCBA re-samples candidates: a best with several samples shows the
    // statistics merged across robots arrived intact.
    let samples: u64 = run.history_value(run.iterations() - 1, "samples").parse().unwrap();
    assert!(samples >= 2, "ocbaD's final best has {samples} samples");
}

#[test]
fn std_distributed_equals_in_process() {
    distributed_equals_in_process(&tiny("test-eq-std", 7, AlgorithmKind::Std), 17813);
}

#[test]
fn ocbac_coordinator_distributed_equals_in_process() {
    distributed_equals_in_process(&tiny("test-eq-ocbac", 8, AlgorithmKind::OcbaC), 17814);
}

/// Homogeneous flocking (table 9.1, shortened): a coordinator hands every
/// robot the same candidate and the arena's global metric (eqs 9.1-9.3)
/// scores the round; each sample is the mean of four rounds (the preset's
/// repeats-per-sample, section 9.1.1), as many rounds in both modes.
#[test]
fn homogeneous_flocking_with_the_global_metric_completes() {
    let exp = experiment("table-9.1-homogeneous", "test-flock-homogeneous", |e| {
        e.arena.evaluation_seconds = 3.0;
        e.learning.optimizer.pso.population = 4;
        e.learning.optimizer.pso.iterations = Some(2);
        e.evaluation.final_evaluations = 2;
    });
    assert!(exp.learning.needs_coordinator());
    assert_eq!(exp.learning.metric.scope(), fitness::Scope::Global);
    assert_eq!(exp.learning.repeats_per_sample, 4);
    let run = distributed_equals_in_process(&exp, 17816);
    // pbest: 4 particles x (2 x 2 - 1) samples of four rounds, run by
    // each of the 4 robots.
    assert_eq!(run.summary["evaluations"], 4 * 4 * 3 * 4, "{}", run.summary);
    let exits = run.summary["extra"]["exits"].as_array().unwrap();
    assert!(exits.iter().any(|e| e[0] == "coordinator"), "no coordinator ran: {exits:?}");
}

/// Heterogeneous flocking (table 9.1, shortened): every robot learns its own
/// controller under the local metric (eqs 9.4, 9.2, 9.5), each sample the
/// mean of four rounds, and the final test runs the best particle's group
/// under the global metric (section 9.1.3), the same in both modes.
#[test]
fn heterogeneous_flocking_with_the_local_metric_completes() {
    let exp = experiment("table-9.1-heterogeneous", "test-flock-heterogeneous", |e| {
        e.arena.evaluation_seconds = 3.0;
        e.learning.optimizer.pso.population = 8;
        e.learning.optimizer.pso.iterations = Some(2);
        e.evaluation.final_evaluations = 2;
    });
    assert!(!exp.learning.needs_coordinator());
    assert_eq!(exp.learning.metric.scope(), fitness::Scope::Local);
    assert_eq!(exp.learning.repeats_per_sample, 4);
    let run = distributed_equals_in_process(&exp, 17817);
    let best = run.final_best();
    assert_eq!(best["test"], "group", "{best}");
    assert_eq!(best["test_metric"], "flocking-global-1", "{best}");
    assert_eq!(best["group"].as_array().map(Vec::len), Some(4), "{best}");
}

/// The robots hosting ring neighbours of `robot`'s particles, from the
/// definitions alone (figure 3.6: neighbours at ring distance up to
/// (N_n - 1) / 2, everybody when N_n >= N_p; particle p lives on robot
/// p mod N_rob), independently of `agent::optim::Ring`.
fn ring_hosts(robot: usize, robots: usize, population: usize, size: usize) -> Vec<RobotId> {
    let radius = if size >= population { population } else { (size - 1) / 2 };
    let mut hosts = BTreeSet::new();
    for p in (0..population).filter(|p| p % robots == robot) {
        for q in (0..population).filter(|&q| q != p) {
            let d = p.abs_diff(q).min(population - p.abs_diff(q));
            if d <= radius && q % robots != robot {
                hosts.insert(q % robots);
            }
        }
    }
    hosts.into_iter().map(|r| r as RobotId).collect()
}

#[test]
fn neighbour_robots_are_the_hosts_of_ring_neighbours() {
    // (robots, population, neighbourhood size)
    for (robots, population, size) in [(6, 6, 3), (6, 12, 3), (4, 8, 3), (4, 24, 7), (4, 24, 24), (8, 4, 3), (5, 24, 5)]
    {
        let exp = experiment("quick", "test-hosts", |e| {
            e.robots = robots;
            e.learning.optimizer.pso.population = population;
            e.learning.optimizer.pso.neighbourhood_size = size;
        });
        for r in 0..robots {
            let session = AgentSession::new(r as RobotId, robots, 1, &exp.learning).expect("session");
            assert_eq!(
                session.neighbour_robots(),
                ring_hosts(r, robots, population, size),
                "robot {r} of {robots}, {population} particles, ring of {size}"
            );
        }
    }
}

/// A ring neighbourhood sees exactly its neighbours' messages.
///
/// Six robots, six particles (particle p on robot p), a ring of three: robot
/// r needs the reports of robots r - 1 and r + 1 and of no other. The test
/// observes this on the real processes, three ways:
///
/// 1. What each agent process subscribes to. The agents run with
///    `RUST_LOG=zenoh::api::session=trace`, under which Zenoh logs every
///    `declare_subscriber(<key>)`; the report keys agent r declared must be
///    exactly those of r - 1 and r + 1, with no wildcard. Zenoh delivers a
///    sample only to matching subscribers, so this is what the agent can
///    receive, whatever the arena and the other agents do.
/// 2. What goes on the wire. A watcher of our own subscribed to
///    `swarm/<exp>/**` sees every round report: each robot reports every
///    round, and the updates in robot r's report come only from particles
///    robot r hosts. So what a robot hears on a report key is only what
///    that robot's particles share, and (by 1.) only ring neighbours hear it.
/// 3. That it is enough: the swarm's history, rebuilt from the histories
///    the agents hand over, equals the in-process run's record for record
///    (positions and statistics included), where the engine hands each
///    agent only its neighbours' reports.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ring_neighbourhood_sees_exactly_its_neighbours() {
    const PORT: u16 = 17815;
    let dir = TempDir::new("ring");
    let exp = experiment("quick", "test-ring", |e| {
        e.robots = 6;
        e.seed = 9;
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.population = 6;
        e.learning.optimizer.pso.neighbourhood_size = 3;
        e.learning.optimizer.pso.iterations = Some(3);
    });
    let robots = exp.robots;
    let expected_hosts: Vec<Vec<RobotId>> = (0..robots).map(|r| ring_hosts(r, robots, 6, 3)).collect();
    for (r, hosts) in expected_hosts.iter().enumerate() {
        assert_eq!(hosts.len(), 2, "robot {r} has two neighbours, not all five others");
    }

    let env = [("RUST_LOG", "warn,zenoh::api::session=trace")];
    let (mut roles, watcher) = Roles::start_watched(&exp, dir.path(), PORT, &[], &env).await;
    let deadline = tokio::time::Instant::now() + RUN_TIMEOUT;
    let heard = match watcher.until_histories(robots, deadline).await {
        Ok(h) => h,
        Err(e) => panic!("{e}\n{}", roles.logs()),
    };
    roles.wait_success(std::time::Instant::now() + Duration::from_secs(20));

    // 1. Subscriptions.
    for (r, agent) in roles.learners.iter().enumerate() {
        let log = agent.log();
        assert!(
            log.contains("declare_subscriber("),
            "agent {r} ran without zenoh's trace log: {}",
            agent.log_path().display()
        );
        assert_eq!(wildcard_report_subscription(&log, &exp.name), None, "agent {r} subscribed to a wildcard");
        assert_eq!(report_subscriptions(&log, &exp.name), expected_hosts[r], "report keys agent {r} subscribed to");
    }

    // 2. The wire.
    let rounds = heard.run_end().expect("run end").rounds;
    assert!(rounds > 0);
    let mut updates = vec![0usize; robots];
    for robot in 0..robots as RobotId {
        let mut mine: Vec<u64> = heard.reports.iter().filter(|(_, r)| r.robot == robot).map(|(_, r)| r.round).collect();
        mine.sort_unstable();
        assert_eq!(mine, (0..rounds).collect::<Vec<_>>(), "robot {robot} reports every round exactly once");
    }
    for (key, report) in &heard.reports {
        for u in &report.updates {
            assert_eq!(
                u.from as usize % robots,
                report.robot as usize,
                "{key} carries an update from particle {}",
                u.from
            );
            updates[report.robot as usize] += 1;
        }
    }
    assert!(updates.iter().all(|&n| n > 0), "every robot shared something (updates per robot {updates:?})");

    // 3. The same learning as in process.
    let in_process = inprocess::run(&exp, &mut Quiet).expect("in-process run");
    assert_eq!(heard.swarm_history(), in_process.history, "the distributed history differs from the in-process one");
    assert_eq!(heard.evaluations(), in_process.evaluations);
}

/// Known bug (see the report): the distributed run plays one round more than
/// the in-process run. An agent's `RoundReport.done` is computed in
/// `AgentSession::finish`, before the neighbours' reports of that round are
/// delivered; a group whose last iteration completes on delivery reports
/// `done = false`, so the arena starts one more round of fillers before it
/// learns that every agent is done. Histories agree; rounds, simulated
/// hours and filler evaluations do not.
#[test]
fn distributed_run_plays_the_same_rounds_as_in_process() {
    let exp = tiny("test-eq-rounds", 1, AlgorithmKind::Pbest);
    let dir = TempDir::new(&exp.name);
    let distributed = swarm_run(&exp, Mode::Distributed { port: 17818 }, dir.path(), RUN_TIMEOUT);
    let in_process = swarm_run(&exp, Mode::InProcess, dir.path(), RUN_TIMEOUT);
    assert_same_learning(&distributed, &in_process);
    for key in ["rounds", "simulated_hours", "filler_evaluations"] {
        assert_eq!(distributed.summary[key], in_process.summary[key], "summary.json's {key}");
    }
}

/// A Q-learning experiment (section 8.2.2): `robots` robots each learning
/// its own Q-function on board for `episodes` episodes of 2 s.
fn tiny_q(name: &str, seed: u64, learner: agent::qlearn::LearnerKind, robots: usize, episodes: u32) -> Experiment {
    let preset = match learner {
        agent::qlearn::LearnerKind::QNetwork => "table-8.4-q-network",
        _ => "table-8.4-q-table",
    };
    experiment(preset, name, |e| {
        e.seed = seed;
        e.set_robots(robots);
        e.arena.evaluation_seconds = 2.0;
        e.learning.q_learning.seconds = Some(2.0 * episodes as f64);
        e.evaluation.final_evaluations = 3;
    })
}

#[test]
fn q_table_distributed_equals_in_process() {
    let exp = tiny_q("test-eq-q-table", 8, agent::qlearn::LearnerKind::QTable, 3, 4);
    let run = distributed_equals_in_process(&exp, 17971);
    assert_eq!(run.iterations(), 4, "one history row per episode");
    assert_eq!(run.summary["algorithm"], "q-table");
    // Each robot hands over its own table: the final best is the team's.
    let out = inprocess::run(&exp, &mut Quiet).expect("in-process run");
    assert_eq!(out.history.last().map(|r| r.best.params.len()), Some(3 * agent::qlearn::TABLE_PARAMS));
}

#[test]
fn q_network_distributed_equals_in_process() {
    let exp = tiny_q("test-eq-q-network", 9, agent::qlearn::LearnerKind::QNetwork, 2, 3);
    let run = distributed_equals_in_process(&exp, 17972);
    assert_eq!(run.iterations(), 3);
    let out = inprocess::run(&exp, &mut Quiet).expect("in-process run");
    assert_eq!(out.history.last().map(|r| r.best.params.len()), Some(2 * agent::qlearn::NETWORK_PARAMS));
}
