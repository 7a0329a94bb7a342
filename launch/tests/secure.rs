//! A secured swarm (docs/security.md): TLS with mutual authentication, a
//! certificate per role from the experiment's own CA, and the router's
//! access control generated from the experiment.
//!
//! * Nobody without a certificate of the experiment's CA opens a session.
//! * A certificate lets its holder do only its role's part: agent 1's
//!   certificate cannot command robot 2 or start a round, an observer's
//!   can watch everything but publish nothing, and the run under attack
//!   learns exactly what the in-process run learns.
//! * `swarm run --secure` does all of it on one host.

mod support;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use engine::Experiment;
use engine::inprocess::{self, Quiet};
use net::{Bus, Mode, ZenohArgs};
use orchestra::secure::{Credentials, Subject};
use protocol::{AgentHistory, Control, KeySpace, Message, Progress, RoundStart, RunEnd, WheelCommand, WheelSpeeds};
use support::process::swarm;
use support::roles::Roles;
use support::runs::{Mode as RunMode, TempDir, assert_same_learning, experiment, swarm_run, swarm_run_full};
use tokio::time::Instant;

const RUN_TIMEOUT: Duration = Duration::from_secs(120);

/// The tests of this file run one at a time: each is a swarm of TLS
/// processes (one floods forged frames), and three at once on two cores
/// starve a session past its lease.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn tls(port: u16) -> String {
    format!("tls/127.0.0.1:{port}")
}

/// The quick preset cut down: 4 robots, 3 iterations of 2 s evaluations.
fn tiny(name: &str, seed: u64) -> Experiment {
    experiment("quick", name, |e| {
        e.seed = seed;
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.iterations = Some(3);
        e.evaluation.final_evaluations = 2;
    })
}

/// `swarm certs` for `exp` into `dir` (the command, as a user runs it).
fn certs(exp_file: &Path, dir: &Path) -> Credentials {
    let mut cmd = swarm(["certs", "--config"]);
    cmd.arg(exp_file).arg("--out").arg(dir);
    let out = cmd.output().expect("swarm certs runs");
    assert!(out.status.success(), "swarm certs failed: {}", String::from_utf8_lossy(&out.stderr));
    Credentials::new(dir)
}

/// Client options speaking as `who` with `files`.
fn client(endpoint: &str, files: &Credentials, who: Subject) -> ZenohArgs {
    ZenohArgs {
        connect: vec![endpoint.to_string()],
        connect_timeout_ms: 20_000,
        tls_ca: Some(files.ca()),
        tls_cert: Some(files.cert(who)),
        tls_key: Some(files.key(who)),
        ..Default::default()
    }
}

/// The arena as the TLS router with the experiment's access control; no learners yet.
fn secure_arena(exp: &Experiment, dir: &Path, port: u16) -> (Roles, Credentials) {
    let config = support::runs::write_experiment(dir, exp);
    let files = certs(&config, &dir.join("certs"));
    let mut args = vec!["--listen".to_string(), tls(port)];
    args.extend(files.router_args(Subject::Arena));
    (Roles::start_arena(exp, dir, &args), files)
}

/// Whether a session opens within 1.5 s.
async fn opens(args: ZenohArgs, keys: &KeySpace) -> bool {
    let args = ZenohArgs { connect_timeout_ms: 1_500, ..args };
    match Bus::open(&args, Mode::Client, keys.clone()).await {
        Ok(bus) => {
            bus.close().await;
            true
        }
        Err(_) => false,
    }
}

// The guard serialises whole tests, each on a runtime of its own.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nobody_without_a_certificate_of_the_experiments_ca_opens_a_session() {
    let _serial = serial();
    const PORT: u16 = 17851;
    let dir = TempDir::new("secure-strangers");
    let exp = tiny("test-secure-strangers", 1);
    let keys = KeySpace::new(&exp.name).unwrap();
    let (roles, files) = secure_arena(&exp, dir.path(), PORT);
    let endpoint = tls(PORT);

    // Control: a certificate of the experiment's CA opens a session (and
    // waits for the router, so the arena is up for the cases below).
    let observer = Bus::open(&client(&endpoint, &files, Subject::Observer), Mode::Client, keys.clone())
        .await
        .unwrap_or_else(|e| panic!("the observer cannot connect: {e}\n{}", roles.logs()));
    observer.close().await;

    // Plain TCP to the TLS port.
    let plain = ZenohArgs { connect: vec![format!("tcp/127.0.0.1:{PORT}")], ..Default::default() };
    assert!(!opens(plain, &keys).await, "a plain TCP client opened a session");

    // TLS that trusts the CA but shows no certificate of its own.
    let mut config = net::zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"client\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("connect/timeout_ms", "1500".into()),
        ("scouting/multicast/enabled", "false".into()),
        ("transport/link/tls/root_ca_certificate", format!("{:?}", files.ca().display().to_string())),
    ] {
        config.insert_json5(key, &value).unwrap();
    }
    if let Ok(session) = net::zenoh::open(config).await {
        let _ = session.close().await;
        panic!("a client without a certificate opened a session");
    }

    // A certificate of another CA (its own CA trusted, or ours).
    let other = orchestra::secure::make_credentials(&dir.path().join("other-ca"), exp.robots, &[]).unwrap();
    assert!(!opens(client(&endpoint, &other, Subject::Agent(1)), &keys).await, "another CA's agent opened a session");
    let mixed = ZenohArgs { tls_ca: Some(files.ca()), ..client(&endpoint, &other, Subject::Agent(1)) };
    assert!(!opens(mixed, &keys).await, "another CA's certificate, trusting ours, opened a session");

    // And the experiment's own still does.
    assert!(opens(client(&endpoint, &files, Subject::Agent(1)), &keys).await);
    drop(roles);
}

/// What the observer heard.
#[derive(Default)]
struct Watched {
    histories: Vec<AgentHistory>,
    run_end: Option<RunEnd>,
    round_starts: Vec<RoundStart>,
    commands_of_2: Vec<WheelCommand>,
    /// The attacker's own progress message arrived (it is connected and may
    /// publish on its own keys).
    own_progress_seen: bool,
    messages: u64,
}

const FORGED_SPEED: f64 = 0.123_456;
const FORGED_ROUND: u64 = 1_000_000;
const MARKER_SAMPLES: u64 = 424_242;

// The guard serialises whole tests, each on a runtime of its own.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_messages_are_refused_by_the_router_and_the_run_learns_as_in_process() {
    let _serial = serial();
    const PORT: u16 = 17852;
    let dir = TempDir::new("secure-forgery");
    let exp = tiny("test-secure-forgery", 3);
    let keys = KeySpace::new(&exp.name).unwrap();
    let (mut roles, files) = secure_arena(&exp, dir.path(), PORT);
    let endpoint = tls(PORT);

    // The observer: watches every key.
    let observer = Bus::open(&client(&endpoint, &files, Subject::Observer), Mode::Client, keys.clone())
        .await
        .unwrap_or_else(|e| panic!("the observer cannot connect: {e}\n{}", roles.logs()));
    let watched = Arc::new(Mutex::new(Watched::default()));
    let _all = {
        let watched = watched.clone();
        observer
            .subscribe_with(keys.all(), move |received| {
                let mut w = watched.lock().unwrap();
                w.messages += 1;
                match received.message {
                    Message::History(h) => w.histories.push(h),
                    Message::RunEnd(e) => w.run_end = Some(e),
                    Message::RoundStart(s) => w.round_starts.push(s),
                    Message::Command(c) if c.robot == 2 => w.commands_of_2.push(c),
                    Message::Progress(p) if p.best_samples == MARKER_SAMPLES => w.own_progress_seen = true,
                    _ => {}
                }
            })
            .await
            .unwrap()
    };
    // The attackers: agent 1's certificate (a compromised robot) and the observer's.
    let robot_1 = Bus::open(&client(&endpoint, &files, Subject::Agent(1)), Mode::Client, keys.clone()).await.unwrap();
    let spy = Bus::open(&client(&endpoint, &files, Subject::Observer), Mode::Client, keys.clone()).await.unwrap();

    for r in 0..exp.robots as protocol::RobotId {
        let args: Vec<String> = files.args(Subject::Agent(r));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        roles.start_agent(&exp, dir.path(), &endpoint, r, &args);
    }

    let deadline = Instant::now() + RUN_TIMEOUT;
    let mut forged = 0u64;
    let mut step = 0u32;
    loop {
        {
            let w = watched.lock().unwrap();
            if w.run_end.is_some() && w.histories.len() >= exp.robots {
                break;
            }
        }
        assert!(Instant::now() < deadline, "the run did not end\n{}", roles.logs());
        let round = watched.lock().unwrap().round_starts.last().map(|s| s.round).unwrap_or(0);
        // Robot 2's command for the current round, from robot 1.
        let command = Message::Command(WheelCommand {
            robot: 2,
            round,
            step,
            speeds: WheelSpeeds { left: FORGED_SPEED, right: -FORGED_SPEED },
        });
        robot_1.session().put(keys.command(2), protocol::encode(&command)).await.unwrap();
        // A round start only the arena may send.
        let start = Message::RoundStart(RoundStart {
            round: FORGED_ROUND,
            robots: vec![0, 1, 2, 3],
            steps: 5,
            step_seconds: 0.032,
            changes: vec![],
            retired: vec![],
        });
        robot_1.session().put(keys.round_start(), protocol::encode(&start)).await.unwrap();
        // The observer tries to stop the run and to speak for the arena.
        spy.session().put(keys.control(), protocol::encode(&Message::Control(Control::Stop))).await.unwrap();
        spy.session().put(keys.round_start(), protocol::encode(&start)).await.unwrap();
        // Robot 1's certificate may speak on robot 1's own keys.
        let progress = Message::Progress(Progress {
            robot: 1,
            round,
            iteration: 0,
            evaluations: 0,
            best_estimate: 0.0,
            best_samples: MARKER_SAMPLES,
        });
        robot_1.session().put(keys.progress(1), protocol::encode(&progress)).await.unwrap();
        forged += 1;
        step = (step + 1) % 60;
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    roles.wait_success(std::time::Instant::now() + Duration::from_secs(30));
    for bus in [robot_1, spy, observer] {
        bus.close().await;
    }

    let w = std::mem::take(&mut *watched.lock().unwrap());
    eprintln!("{forged} rounds of forgeries; the observer heard {} messages", w.messages);
    assert!(forged > 10, "only {forged} forgeries were tried");
    // The observer watched the run, and the attackers were connected.
    assert!(!w.round_starts.is_empty() && !w.commands_of_2.is_empty(), "the observer saw the run");
    assert!(w.own_progress_seen, "robot 1's certificate could not publish on its own progress key");
    // Nothing forged got through.
    assert!(
        w.commands_of_2.iter().all(|c| c.speeds.left != FORGED_SPEED),
        "a command for robot 2 forged with robot 1's certificate got through"
    );
    assert!(w.round_starts.iter().all(|s| s.round != FORGED_ROUND), "a forged round start got through");
    let end = w.run_end.expect("run end");
    assert!(end.completed, "the run was stopped: the observer's Control::Stop got through");
    // And the run learnt exactly what it learns in process.
    let in_process = inprocess::run(&exp, &mut Quiet).expect("in-process run");
    assert_eq!(agent::session::swarm_history(&w.histories), in_process.history, "the attacked run's history");
}

#[test]
fn swarm_run_secure_learns_as_in_process() {
    let _serial = serial();
    let exp = tiny("test-secure-run", 4);
    let dir = TempDir::new(&exp.name);
    let secure =
        swarm_run_full(&exp, RunMode::Distributed { port: 17853 }, dir.path(), RUN_TIMEOUT, &[], &["--secure"]);
    let in_process = swarm_run(&exp, RunMode::InProcess, dir.path(), RUN_TIMEOUT);
    assert_eq!(secure.summary["extra"]["completed"], true);
    assert!(secure.summary["extra"]["endpoint"].as_str().unwrap().starts_with("tls/"), "{}", secure.summary["extra"]);
    assert_same_learning(&secure, &in_process);
    let certs = Credentials::new(secure.dir.join("certs"));
    for path in [certs.ca(), certs.key(Subject::Arena), certs.key(Subject::Agent(3)), certs.access_control()] {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode =
                std::fs::metadata(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).permissions().mode();
            assert_eq!(mode & 0o777, 0o600, "{}", path.display());
        }
    }
}
