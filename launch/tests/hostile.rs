//! Hostile input on the wire: a stranger floods every key of a running
//! experiment with malformed frames. Nothing the swarm learns changes (the
//! run's history is the in-process one), every process counts exactly the
//! frames that reached it, by reason, and its log stays short (the
//! rate-limited reject log of `protocol::codec`).

mod support;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use agent::session::AgentSession;
use engine::Experiment;
use engine::inprocess::{self, Quiet};
use net::zenoh::qos::CongestionControl;
use net::{Bus, Mode, ZenohArgs};
use protocol::codec::MAX_FRAME;
use protocol::{
    AgentHistory, DecodeError, KeySpace, Message, PROTOCOL_VERSION, RejectCounts, RejectReason, RobotId, SimRng,
};
use rand::{Rng, SeedableRng};
use support::process::Proc;
use support::roles::{Roles, loopback};
use support::runs::{TempDir, experiment};
use tokio::time::Instant;

const RUN_TIMEOUT: Duration = Duration::from_secs(240);

/// How many malformed frames the test sends in all (spread over the keys).
const FRAMES: usize = 100_000;

/// A malformed frame of one of the kinds the issue lists, for `key`'s
/// message (`valid`: a good frame of that key to truncate and corrupt).
fn malformed(rng: &mut SimRng, valid: &[u8], kind: usize) -> Vec<u8> {
    let version = PROTOCOL_VERSION.to_le_bytes();
    match kind {
        // Random bytes.
        0 => (0..rng.random_range(0..96)).map(|_| rng.random()).collect(),
        // Empty, or shorter than the header.
        1 => (0..rng.random_range(0..2)).map(|_| rng.random()).collect(),
        // A valid frame truncated.
        2 => valid[..rng.random_range(0..valid.len())].to_vec(),
        // A valid frame of another version.
        3 => {
            let mut f = valid.to_vec();
            let other = loop {
                let v: u16 = rng.random();
                if v != PROTOCOL_VERSION {
                    break v;
                }
            };
            f[..2].copy_from_slice(&other.to_le_bytes());
            f
        }
        // The right header, then garbage.
        4 => {
            let mut f = version.to_vec();
            f.extend((0..rng.random_range(1..96)).map(|_| rng.random::<u8>()));
            f
        }
        // A valid frame with trailing bytes.
        5 => {
            let mut f = valid.to_vec();
            f.extend((0..rng.random_range(1..8)).map(|_| rng.random::<u8>()));
            f
        }
        // A valid frame with one byte changed (often out of range or not finite).
        _ => {
            let mut f = valid.to_vec();
            let i = rng.random_range(2..f.len());
            f[i] = rng.random();
            f
        }
    }
}

/// A well-formed message of the kind each key carries (to corrupt).
fn sample_for(keys: &KeySpace, key: &str) -> Message {
    use protocol::*;
    let robot = keys.robot_of(key).unwrap_or(0);
    if key.ends_with("/reading") {
        Message::Reading(SensorReading {
            robot,
            round: 1,
            step: 2,
            ir: [0.5; 9],
            wheel_travel: [0.01, 0.02],
            odometry: Pose { x: 0.1, y: 0.2, theta: 0.3 },
            rab: vec![],
        })
    } else if key.ends_with("/command") {
        Message::Command(WheelCommand { robot, round: 1, step: 2, speeds: WheelSpeeds { left: 0.5, right: -0.5 } })
    } else if key.ends_with("/ready") {
        Message::Ready(Ready {
            robot,
            round: 1,
            done: false,
            frontier: 1,
            joining: false,
            proposals: vec![],
            retired: vec![],
        })
    } else if key.ends_with("/report") {
        Message::Report(RoundReport { robot, round: 1, evaluation: None, updates: vec![], done: false })
    } else if key.ends_with("round/start") {
        Message::RoundStart(RoundStart {
            round: 1,
            robots: vec![0, 1],
            steps: 10,
            step_seconds: 0.032,
            changes: vec![],
            retired: vec![],
        })
    } else if key.ends_with("round/end") {
        Message::RoundEnd(RoundEnd { round: 1, robots: vec![0, 1], global_fitness: None })
    } else if key.ends_with("run/end") {
        Message::RunEnd(RunEnd { rounds: 3, completed: true })
    } else if key.ends_with("/assign") {
        Message::Assignment(Assignment { round: 1, done: false, entries: vec![] })
    } else if key.contains("/progress/") {
        Message::Progress(Progress {
            robot,
            round: 1,
            iteration: 1,
            evaluations: 2,
            best_estimate: 0.5,
            best_samples: 1,
        })
    } else {
        Message::Control(Control::Stop)
    }
}

/// Every key of the experiment a process subscribes to or publishes on.
fn every_key(keys: &KeySpace, robots: usize) -> Vec<String> {
    let mut all = vec![
        keys.round_start(),
        keys.round_end(),
        keys.run_end(),
        keys.control(),
        keys.assign(),
        keys.coordinator_history(),
    ];
    for r in 0..robots as RobotId {
        all.extend([
            keys.reading(r),
            keys.command(r),
            keys.ready(r),
            keys.report(r),
            keys.progress(r),
            keys.history(r),
        ]);
    }
    all
}

/// The keys each role subscribes to (the node modules' subscriptions): the
/// arena, then each agent.
fn subscribed(keys: &KeySpace, exp: &Experiment) -> BTreeMap<String, Vec<String>> {
    let mut roles = BTreeMap::new();
    let mut arena = vec![keys.control(), keys.assign()];
    for r in 0..exp.robots as RobotId {
        arena.extend([keys.ready(r), keys.command(r)]);
    }
    roles.insert("arena".to_string(), arena);
    for r in 0..exp.robots as RobotId {
        let session = AgentSession::new(r, exp.robots, exp.seed, &exp.learning).expect("session");
        let mut mine =
            vec![keys.reading(r), keys.round_start(), keys.round_end(), keys.run_end(), keys.control(), keys.assign()];
        mine.extend(session.neighbour_robots().iter().map(|&n| keys.report(n)));
        roles.insert(format!("agent-{r}"), mine);
    }
    roles
}

/// The counts in a role's `rejected frames this session: total N (...)` line.
fn logged_counts(log: &str) -> Option<RejectCounts> {
    let line = log.lines().rev().find(|l| l.contains("rejected frames this session: total "))?;
    let rest = &line[line.find("total ")? + "total ".len()..];
    let (total, reasons) = rest.split_once(" (")?;
    let mut counts = RejectCounts { total: total.parse().ok()?, ..Default::default() };
    for part in reasons.trim_end_matches(')').split(", ") {
        let (name, n) = part.rsplit_once(' ')?;
        let i = RejectReason::ALL.iter().position(|r| r.name() == name)?;
        counts.by_reason[i] = n.parse().ok()?;
    }
    Some(counts)
}

fn add(counts: &mut RejectCounts, reason: RejectReason, n: u64) {
    counts.total += n;
    counts.by_reason[RejectReason::ALL.iter().position(|r| *r == reason).unwrap()] += n;
}

/// What the test's own listener heard (in zenoh's receive thread, so that
/// it never holds up the router while the test floods it).
#[derive(Default)]
struct Heard {
    histories: Vec<AgentHistory>,
    run_end: Option<Instant>,
    /// The highest round reported so far.
    round: Option<u64>,
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_malformed_frames_on_every_key_changes_nothing_and_is_counted() {
    const PORT: u16 = 17841;
    let dir = TempDir::new("hostile");
    let exp = experiment("quick", "test-hostile", |e| {
        e.seed = 11;
        e.arena.evaluation_seconds = 2.0;
        // Long enough that the flood (about 4 s) ends well before the run.
        e.learning.optimizer.pso.iterations = Some(30);
        e.evaluation.final_evaluations = 2;
    });
    let keys = KeySpace::new(&exp.name).unwrap();
    let endpoint = loopback(PORT);
    let mut roles = Roles::start_arena(&exp, dir.path(), &["--listen".into(), endpoint.clone()]);
    let args = ZenohArgs { connect: vec![endpoint.clone()], connect_timeout_ms: 20_000, ..Default::default() };

    // The listener: every key of the experiment, like the launcher and more.
    let listener = Bus::open(&args, Mode::Client, keys.clone()).await.expect("listener session");
    let heard = Arc::new(Mutex::new(Heard::default()));
    let _all = {
        let heard = heard.clone();
        listener
            .subscribe_with(keys.all(), move |received| {
                let mut h = heard.lock().unwrap();
                match received.message {
                    Message::History(history) => h.histories.push(history),
                    Message::RunEnd(_) => h.run_end = Some(Instant::now()),
                    Message::Report(r) => h.round = h.round.max(Some(r.round)),
                    _ => {}
                }
            })
            .await
            .expect("listener subscription")
    };
    roles.start_learners(&exp, dir.path(), &endpoint, &[], &[]);
    let deadline = Instant::now() + RUN_TIMEOUT;
    let round = |heard: &Mutex<Heard>| heard.lock().unwrap().round;
    // Round 0 is under way: every process has made all its subscriptions.
    while round(&heard).is_none() {
        assert!(Instant::now() < deadline, "no round was reported\n{}", roles.logs());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    // Agents run zenoh's receive path on the application runtime
    // (net::CLIENT_RUNTIME: no `rx-` threads of their own); the arena, the
    // router, keeps zenoh's receive threads, without which this flood's
    // 16 MB frames stall its other links (docs/decisions.md, "Transport").
    let zenoh_rx = |p: &Proc| p.thread_names().iter().filter(|n| n.starts_with("rx-")).count();
    assert!(zenoh_rx(&roles.arena) > 0, "the arena has no zenoh rx threads: {:?}", roles.arena.thread_names());
    for agent in &roles.learners {
        assert_eq!(zenoh_rx(agent), 0, "{} has zenoh rx threads: {:?}", agent.name, agent.thread_names());
        assert!(agent.thread_names().iter().any(|n| n.starts_with("app-")), "{} runs no zenoh app thread", agent.name);
    }

    // The flood, from a session of its own, blocking so that none is dropped.
    let stranger = Bus::open(&args, Mode::Client, keys.clone()).await.expect("stranger session");
    let targets = every_key(&keys, exp.robots);
    let mut rng = SimRng::seed_from_u64(20261215);
    let mut sent: BTreeMap<String, RejectCounts> = BTreeMap::new();
    let started = Instant::now();
    for i in 0..FRAMES + targets.len() {
        let key = &targets[i % targets.len()];
        let frame = if i < targets.len() {
            // One oversized frame per key.
            vec![0u8; MAX_FRAME + 3]
        } else {
            let valid = protocol::encode(&sample_for(&keys, key));
            loop {
                let kind = rng.random_range(0..7);
                let f = malformed(&mut rng, &valid, kind);
                if protocol::decode(&f).is_err() {
                    break f;
                }
            }
        };
        let reason = protocol::decode(&frame).map(|_| ()).unwrap_err();
        add(sent.entry(key.clone()).or_default(), DecodeError::reason(&reason), 1);
        stranger
            .session()
            .put(key.as_str(), frame)
            .congestion_control(CongestionControl::Block)
            .await
            .unwrap_or_else(|e| panic!("cannot put on {key}: {e}"));
    }
    let injected_by = round(&heard);
    eprintln!(
        "{} malformed frames on {} keys in {:.2} s, by round {injected_by:?}",
        FRAMES + targets.len(),
        targets.len(),
        started.elapsed().as_secs_f64()
    );
    stranger.close().await;

    // The run goes on to its end.
    let learners = exp.robots;
    loop {
        {
            let h = heard.lock().unwrap();
            if h.run_end.is_some() && h.histories.len() >= learners {
                break;
            }
        }
        assert!(Instant::now() < deadline, "the run did not end\n{}", roles.logs());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let listener_counts = listener.reject_counts();
    listener.close().await;
    roles.wait_success(std::time::Instant::now() + Duration::from_secs(30));
    let last_round = round(&heard).unwrap();
    assert!(
        injected_by.unwrap() + 3 <= last_round,
        "the flood ended at round {injected_by:?} of {last_round}: too late to be sure every frame arrived; lengthen \
         the run"
    );

    // Nothing learnt differs.
    let histories = std::mem::take(&mut heard.lock().unwrap().histories);
    let in_process = inprocess::run(&exp, &mut Quiet).expect("in-process run");
    assert_eq!(
        agent::session::swarm_history(&histories),
        in_process.history,
        "the flooded run's history differs from the in-process one"
    );

    // Every frame is counted where it arrived, with its reason.
    let mut everything = RejectCounts::default();
    for counts in sent.values() {
        for reason in RejectReason::ALL {
            add(&mut everything, reason, counts.of(reason));
        }
    }
    assert_eq!(everything.total as usize, FRAMES + targets.len());
    for reason in RejectReason::ALL {
        if reason != RejectReason::Invalid && reason != RejectReason::TrailingBytes {
            assert!(everything.of(reason) > 0, "no {} frame was sent", reason.name());
        }
    }
    assert_eq!(listener_counts, everything, "the listener (subscribed to every key) counted");
    let expected = subscribed(&keys, &exp);
    for p in std::iter::once(&roles.arena).chain(&roles.learners) {
        let role = p.name.rsplit(' ').next().unwrap().to_string();
        let mut want = RejectCounts::default();
        for key in &expected[&role] {
            for reason in RejectReason::ALL {
                add(&mut want, reason, sent[key].of(reason));
            }
        }
        let log = p.log();
        let got = logged_counts(&log).unwrap_or_else(|| panic!("{role} logged no reject counts:\n{}", log));
        assert_eq!(got, want, "{role}'s reject counts");
        eprintln!("{role}: rejected frames this session: {got}");
        // A few lines, not one per frame: the detailed ones, a count per
        // interval, the end of session.
        let lines = log.lines().filter(|l| l.contains("rejected")).count();
        assert!(lines <= 20, "{role} logged {lines} lines about rejected frames:\n{log}");
    }
}
