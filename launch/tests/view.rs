//! `swarm view` in a real browser: Debian's Chromium, headless,
//! loads the page while a distributed run goes on (and a finished run's
//! replay), and the test reads the counters the page keeps in its DOM.
//! The tests that need Chromium are ignored (`needs Chromium`), so that
//! `cargo test` reports them as not run; `.ci/run` installs Chromium and
//! runs them with `--ignored`, and asked to run without Chromium they fail.
//!
//! Also: bad input is said within seconds, and a viewer that stops
//! reading leaves the run's history bit-identical to the in-process one.

mod support;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use engine::Experiment;
use support::process::{Proc, swarm, tail};
use support::runs::{Mode, TempDir, assert_same_learning, experiment, swarm_run, swarm_run_full};

/// The longest any one wait of these tests lasts.
const WAIT: Duration = Duration::from_secs(30);
/// A whole watched run on a slow machine (CI has played them at 2.5 times
/// real time).
const RUN_TIMEOUT: Duration = Duration::from_secs(300);

/// The Chromium of this machine; the tests that call it are ignored, so
/// one asked to run without it fails, saying so.
fn chromium() -> PathBuf {
    for name in ["chromium", "chromium-browser"] {
        for dir in std::env::var("PATH").unwrap_or_default().split(':') {
            let path = Path::new(dir).join(name);
            if path.is_file() {
                return path;
            }
        }
    }
    panic!("chromium is not installed (apt-get install chromium), and this browser test needs it")
}

/// Chromium's DOM of `url` once the page has had `settle_ms` to take in
/// what arrives, or (with `iteration`) as soon as the swarm is in that
/// iteration: the page's `?settle=` holds the load event, however fast
/// or slow this machine plays the run.
fn dump_dom(chromium: &Path, dir: &Path, url: &str, settle_ms: u64, iteration: Option<u32>) -> String {
    let profile = dir.join(format!("chromium-profile-{settle_ms}-{}", url.len()));
    let mut cmd = std::process::Command::new(chromium);
    cmd.args(["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--dump-dom"])
        .arg(format!("--user-data-dir={}", profile.display()));
    match iteration {
        Some(i) => cmd.arg(format!("{url}?settle={settle_ms}&iteration={i}")),
        None => cmd.arg(format!("{url}?settle={settle_ms}")),
    };
    let log = dir.join(format!("chromium-{settle_ms}.log"));
    let mut proc = Proc::spawn("chromium", cmd, &log);
    let exit = proc.wait(Duration::from_millis(settle_ms) + WAIT);
    assert!(exit.status.success(), "chromium failed: {}", tail(&exit.log, 20));
    exit.log
}

/// The longest a page waits for an iteration: a slow machine's (CI's
/// 2 cores run these tests side by side at about 1.7 times real time).
const SETTLE_AT_MOST_MS: u64 = 240_000;

/// The iteration the fault tests read their page at: well past the
/// fault at iteration 2 and the ring's answer to it.
const READ_AT: u32 = 5;

/// The text of the element with id `id` in `dom`.
fn counter(dom: &str, id: &str) -> String {
    let marker = format!("id=\"{id}\"");
    let at = dom.find(&marker).unwrap_or_else(|| panic!("the page has no #{id}:\n{dom}"));
    let rest = &dom[at..];
    let open = rest.find('>').expect("the element's tag closes") + 1;
    let close = rest[open..].find('<').expect("the element closes") + open;
    rest[open..close].trim().to_string()
}

fn number(dom: &str, id: &str) -> i64 {
    let text = counter(dom, id);
    text.parse().unwrap_or_else(|_| panic!("#{id} is '{text}', not a number"))
}

/// GET `path` from `address`, the body (a request that lasts at most `WAIT`).
fn http_get(address: &str, path: &str) -> Option<String> {
    let mut stream = TcpStream::connect(address).ok()?;
    stream.set_read_timeout(Some(WAIT)).ok()?;
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\n\r\n").ok()?;
    let mut text = String::new();
    stream.read_to_string(&mut text).ok()?;
    text.split_once("\r\n\r\n").map(|(_, body)| body.to_string())
}

/// The viewer's state at `address` (`/state.json`).
fn state(address: &str) -> Option<serde_json::Value> {
    serde_json::from_str(&http_get(address, "/state.json")?).ok()
}

/// Polls the viewer at `address` until `ok` holds of its state, at most
/// `timeout`; panics naming `what` when it does not.
fn wait_for_state(
    address: &str,
    timeout: Duration,
    what: &str,
    ok: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + timeout;
    let mut last = None;
    while Instant::now() < deadline {
        if let Some(s) = state(address) {
            if ok(&s) {
                return s;
            }
            last = Some(s);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("the viewer at {address} never showed {what} in {timeout:?}; its last state: {last:?}");
}

/// Waits until `proc`'s log holds `text`, at most `timeout`.
fn wait_for_log(proc: &Proc, text: &str, timeout: Duration) -> Duration {
    let started = Instant::now();
    while started.elapsed() < timeout {
        if proc.log().contains(text) {
            return started.elapsed();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("{} never said '{text}' in {timeout:?}:\n{}", proc.name, tail(&proc.log(), 20));
}

/// A learning run long enough to watch: 4 robots, 10 s evaluations.
fn watched(name: &str, iterations: u32) -> Experiment {
    experiment("quick", name, |e| {
        e.seed = 3;
        e.arena.evaluation_seconds = 10.0;
        e.learning.optimizer.pso.iterations = Some(iterations);
        e.evaluation.final_evaluations = 2;
    })
}

/// The `data-` attributes of the robots table's row for `robot`.
fn robot_row(dom: &str, robot: u32) -> (String, String) {
    let marker = format!("data-robot=\"{robot}\" ");
    let at = dom.find(&marker).unwrap_or_else(|| panic!("the robots table has no row for robot {robot}:\n{dom}"));
    let row = &dom[at..at + dom[at..].find('>').expect("the row's tag closes")];
    let attribute = |name: &str| {
        let start =
            row.find(&format!("{name}=\"")).unwrap_or_else(|| panic!("robot {robot}'s row has no {name}: {row}"));
        let value = &row[start + name.len() + 2..];
        value[..value.find('"').expect("the attribute closes")].to_string()
    };
    (attribute("data-state"), attribute("data-particles"))
}

/// A distributed run with `swarm run --view`, a robot SIGKILLed at
/// iteration 2: Chromium, opened as soon as the viewer has frames, shows
/// frames arriving and drawn, the four robots, the iteration advancing,
/// robot 1 lost and then retired from the ring, and every robot's
/// particles (the experiment's `Group::owner`).
#[test]
#[ignore = "needs Chromium"]
fn the_live_page_shows_a_distributed_run_its_ring_and_a_retired_robot() {
    let chromium = chromium();
    let dir = TempDir::new("view-live");
    let exp = watched("test-view-live", READ_AT + 3);
    let config = support::runs::write_experiment(dir.path(), &exp);
    let (port, http) = (17951, "127.0.0.1:18951");
    let mut cmd = swarm(["run", "--quiet", "--config"]);
    cmd.arg(&config).arg("--out").arg(dir.path().join("run"));
    cmd.args(["--port", &port.to_string(), "--view", http, "--kill", "1@2"]);
    let mut run = Proc::spawn("swarm run --view", cmd, &dir.path().join("run.log"));
    wait_for_log(&run, &format!("viewer:       http://{http}/"), WAIT);
    wait_for_state(http, WAIT, "a frame", |s| s["frames"].as_u64() > Some(0));
    let dom = dump_dom(&chromium, dir.path(), &format!("http://{http}/"), SETTLE_AT_MOST_MS, Some(READ_AT));
    assert!(number(&dom, "frames-received") > 10, "frames arrived:\n{dom}");
    assert!(number(&dom, "frames-drawn") > 10, "frames were drawn:\n{dom}");
    assert_eq!(number(&dom, "robots-drawn"), 4, "every robot is drawn (the lost one stands still)");
    let (first, now) = (number(&dom, "iteration-first"), number(&dom, "iteration"));
    assert!(now > first, "the iteration advanced while the page was open: {first} -> {now}");
    // The state that let the page go may reach it a moment after: READ_AT - 1.
    assert!(now >= i64::from(READ_AT) - 1, "the page was read at iteration {READ_AT}, not before: {now}");
    assert_eq!(counter(&dom, "lost-robots"), "1", "robot 1 was killed at iteration 2");
    assert!(dom.contains("robot 1 lost"), "the page lists the loss");
    assert!(dom.contains("robot 1's particles retire from iteration"), "the page lists the ring change");
    // The ring panel: who hosts which particles, and robot 1 out of the ring.
    let population = exp.learning.optimizer.pso.population as u32;
    for robot in 0..exp.robots as u32 {
        let (state, particles) = robot_row(&dom, robot);
        let hosted: Vec<String> = (0..population)
            .filter(|&p| agent::optim::Group::owner(p, exp.robots) == robot as usize)
            .map(|p| p.to_string())
            .collect();
        assert!(!hosted.is_empty(), "the test wants every robot to host a particle");
        assert_eq!(particles, hosted.join(","), "robot {robot}'s particles on the page");
        let expected = if robot == 1 { "retired" } else { "in-ring" };
        assert_eq!(state, expected, "robot {robot}'s place in the ring");
    }
    let summary = counter(&dom, "ring-summary");
    let out = (0..population).filter(|&p| agent::optim::Group::owner(p, exp.robots) == 1).count();
    assert_eq!(summary, format!("{population} particles on {} robots, {out} out of the ring", exp.robots), "{summary}");
    let exit = run.wait(RUN_TIMEOUT);
    assert!(exit.status.success(), "the run failed: {}", tail(&exit.log, 30));
}

/// A distributed run with `swarm run --view` whose arena is SIGKILLed at
/// iteration 2 and restarted (a router of its own keeps the network up):
/// the page, open across the restart, lists the arena lost and restarted,
/// counts the restart, and frames arrive again after it.
#[test]
#[ignore = "needs Chromium"]
fn the_live_page_shows_the_arena_restarting_and_frames_resuming() {
    let chromium = chromium();
    let dir = TempDir::new("view-arena");
    let exp = watched("test-view-arena", READ_AT + 3);
    let config = support::runs::write_experiment(dir.path(), &exp);
    let (port, http) = (17958, "127.0.0.1:18958");
    let mut cmd = swarm(["run", "--quiet", "--config"]);
    cmd.arg(&config).arg("--out").arg(dir.path().join("run"));
    cmd.args(["--port", &port.to_string(), "--view", http, "--kill", "arena@2", "--restart-after", "0.5"]);
    let mut run = Proc::spawn("swarm run --view (arena killed)", cmd, &dir.path().join("run.log"));
    wait_for_log(&run, &format!("viewer:       http://{http}/"), WAIT);
    wait_for_state(http, WAIT, "a frame", |s| s["frames"].as_u64() > Some(0));
    // The page opens before the kill (iteration 2) and is read once the
    // viewer has had frames from the second arena for a while.
    let before = state(http).expect("the viewer answers");
    assert_eq!(before["arena_restarts"], 0, "the page opens before the arena is killed: make the kill later");
    let page = {
        let (chromium, dir, url) = (chromium.clone(), dir.path().to_path_buf(), format!("http://{http}/"));
        std::thread::spawn(move || dump_dom(&chromium, &dir, &url, SETTLE_AT_MOST_MS, Some(READ_AT)))
    };
    let restarted = wait_for_state(http, RUN_TIMEOUT, "the arena restarted", |s| s["arena_restarts"] == 1);
    let frames_then = restarted["frames"].as_u64().unwrap();
    wait_for_state(http, WAIT, "frames after the restart", |s| s["frames"].as_u64() > Some(frames_then + 10));
    let dom = page.join().expect("chromium");
    assert_eq!(number(&dom, "arena-restarts"), 1, "the page counts the restart:\n{dom}");
    assert!(dom.contains("arena lost") && dom.contains("arena restarted"), "the page lists the fault:\n{dom}");
    let after = counter(&dom, "frames-after-restart");
    let after: i64 = after.parse().unwrap_or_else(|_| panic!("the page heard no restart while open: '{after}'\n{dom}"));
    assert!(after > 10, "frames resumed after the restart: {after}\n{dom}");
    assert!(number(&dom, "frames-received") > after, "frames came before the kill too");
    assert_eq!(number(&dom, "robots-drawn"), 4, "the second arena's frames show every robot");
    let exit = run.wait(RUN_TIMEOUT);
    assert!(exit.status.success(), "the run failed: {}", tail(&exit.log, 30));
    let log = std::fs::read_to_string(dir.path().join("run/logs/viewer.log")).unwrap_or_default();
    assert!(log.contains("the arena is gone"), "the viewer said so on its terminal too: {log}");
}

/// A short run to replay.
fn replayable(name: &str) -> Experiment {
    experiment("quick", name, |e| {
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.iterations = Some(3);
        e.evaluation.final_evaluations = 2;
    })
}

/// `swarm view RUN_DIR` on a directory without trajectories says at once
/// what is missing, naming the file.
#[test]
fn the_replay_of_a_directory_without_trajectories_says_what_is_missing() {
    let dir = TempDir::new("view-replay-bare");
    let bare = dir.path().join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    std::fs::write(bare.join("experiment.toml"), replayable("test-view-replay-bare").to_toml()).unwrap();
    let mut view =
        Proc::spawn("swarm view bare", swarm(["view".as_ref(), bare.as_os_str()]), &dir.path().join("bare.log"));
    let exit = view.wait(WAIT);
    assert!(!exit.status.success());
    assert!(exit.log.contains("trajectories.csv") && exit.log.contains("final evaluations"), "{}", exit.log);
}

/// `swarm view RUN_DIR` replays a finished run in Chromium: every step of
/// the final evaluations, every robot.
#[test]
#[ignore = "needs Chromium"]
fn the_replay_page_draws_a_finished_run() {
    let chromium = chromium();
    let dir = TempDir::new("view-replay");
    let exp = replayable("test-view-replay");
    let run = swarm_run(&exp, Mode::InProcess, dir.path(), RUN_TIMEOUT);
    let http = "127.0.0.1:18952";
    let mut cmd = swarm(["view".as_ref(), run.dir.as_os_str()]);
    cmd.args(["--listen", http]);
    let _view = {
        let p = Proc::spawn("swarm view RUN_DIR", cmd, &dir.path().join("view.log"));
        wait_for_log(&p, &format!("viewer: http://{http}/"), WAIT);
        p
    };
    let dom = dump_dom(&chromium, dir.path(), &format!("http://{http}/"), 1_500, None);
    assert_eq!(counter(&dom, "mode"), "replay");
    // Every step of the final evaluations.
    let steps = i64::from(exp.arena.steps_per_round() * exp.evaluation.final_evaluations);
    assert_eq!(number(&dom, "frames-received"), steps, "the replay's steps:\n{dom}");
    assert!(number(&dom, "frames-drawn") > 5, "the replay plays:\n{dom}");
    assert_eq!(number(&dom, "robots-drawn"), 4);
    assert!(counter(&dom, "status").contains("replay of"), "{}", counter(&dom, "status"));
}

/// A viewer pointed at a port where nothing listens, or at an experiment
/// that is not there, says so on the terminal and on the page within
/// seconds.
#[test]
fn a_wrong_port_or_experiment_is_said_within_seconds() {
    let dir = TempDir::new("view-bad");
    // Nothing listens on 17953.
    let http = "127.0.0.1:18953";
    let cmd = swarm(["view", "--connect", "tcp/127.0.0.1:17953", "--experiment", "nobody", "--listen", http]);
    let wrong_port = Proc::spawn("swarm view (wrong port)", cmd, &dir.path().join("port.log"));
    let took = wait_for_log(&wrong_port, "cannot reach a zenoh router at tcp/127.0.0.1:17953", WAIT);
    assert!(took < Duration::from_secs(10), "took {took:?}");
    let s = wait_for_state(http, WAIT, "an error", |s| s["status"]["level"] == "error");
    assert!(s["status"]["text"].as_str().unwrap().contains("is the port right"), "{s}");

    // A router with no such experiment on it.
    let (_router, _viewer) = viewer_of_a_missing_experiment(dir.path(), 17954, "127.0.0.1:18954");
}

/// A router, and a viewer watching an experiment that is not on it, once
/// the viewer has said so (within seconds).
fn viewer_of_a_missing_experiment(dir: &Path, router_port: u16, http: &str) -> (Proc, Proc) {
    let router = swarm(["router", "--listen", &format!("tcp/127.0.0.1:{router_port}")]);
    let router = Proc::spawn("swarm router", router, &dir.join("router.log"));
    let cmd = swarm([
        "view",
        "--connect",
        &format!("tcp/127.0.0.1:{router_port}"),
        "--experiment",
        "nobody-here",
        "--listen",
        http,
    ]);
    let wrong_name = Proc::spawn("swarm view (wrong experiment)", cmd, &dir.join("name.log"));
    let took = wait_for_log(&wrong_name, "nothing of experiment 'nobody-here' arrived", WAIT);
    assert!(took < Duration::from_secs(15), "took {took:?}");
    (router, wrong_name)
}

/// The page of a viewer whose experiment is not there shows the error.
#[test]
#[ignore = "needs Chromium"]
fn the_page_says_a_wrong_experiment() {
    let chromium = chromium();
    let dir = TempDir::new("view-bad-page");
    let http = "127.0.0.1:18959";
    let (_router, _viewer) = viewer_of_a_missing_experiment(dir.path(), 17959, http);
    let dom = dump_dom(&chromium, dir.path(), &format!("http://{http}/"), 500, None);
    assert!(dom.contains("class=\"status error\""), "the page shows an error:\n{dom}");
    assert!(counter(&dom, "status").contains("is the name right"), "{}", counter(&dom, "status"));
}

/// A viewer that stops reading changes nothing: a page that opened the
/// event stream and never reads it, and a whole `swarm view` process
/// stopped (SIGSTOP) once it had frames, leave the distributed run's
/// history, final best and evaluations bit-identical to the in-process run's.
#[test]
fn a_stalled_viewer_leaves_the_history_bit_identical_to_the_in_process_run() {
    let dir = TempDir::new("view-stalled");
    let exp = experiment("quick", "test-view-stalled", |e| {
        e.seed = 9;
        e.arena.evaluation_seconds = 8.0;
        e.learning.optimizer.pso.iterations = Some(14);
        e.evaluation.final_evaluations = 3;
    });
    let (port, http, http_stopped) = (17955, "127.0.0.1:18955", "127.0.0.1:18956");
    let stall_dir = dir.path().to_path_buf();
    let name = exp.name.clone();
    let staller = std::thread::spawn(move || {
        // A second viewer on the run's router, stopped once it has frames.
        let cmd = swarm([
            "view",
            "--connect",
            &format!("tcp/127.0.0.1:{port}"),
            "--experiment",
            &name,
            "--listen",
            http_stopped,
        ]);
        let stopped = Proc::spawn("swarm view (to be stopped)", cmd, &stall_dir.join("stopped.log"));
        // A page of the launcher's viewer that never reads.
        let deadline = Instant::now() + RUN_TIMEOUT;
        let mut reader = loop {
            if let Ok(mut s) = TcpStream::connect(http) {
                write!(s, "GET /events HTTP/1.1\r\nHost: {http}\r\n\r\n").unwrap();
                break s;
            }
            assert!(Instant::now() < deadline, "the launcher's viewer never served");
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut first = [0u8; 64];
        let _ = reader.set_read_timeout(Some(WAIT));
        let _ = reader.read(&mut first);
        wait_for_state(http_stopped, RUN_TIMEOUT, "a frame", |s| s["frames"].as_u64() > Some(0));
        stopped.signal(libc::SIGSTOP);
        // The run was still learning when the viewer stopped.
        let learning = state(http).is_some_and(|s| s["run_end"].is_null());
        (stopped, reader, learning)
    });
    // TCP: the second viewer connects to the run's router by its port.
    let args = ["--view", http, "--transport", "tcp"];
    let distributed = swarm_run_full(&exp, Mode::Distributed { port }, dir.path(), RUN_TIMEOUT, &[], &args);
    let (mut stopped, _reader, learning) = staller.join().expect("the staller");
    assert!(learning, "the viewer was stopped after the run's learning ended: make the run longer");
    stopped.signal(libc::SIGCONT);
    stopped.kill();
    let in_process = swarm_run(&exp, Mode::InProcess, dir.path(), RUN_TIMEOUT);
    assert_same_learning(&distributed, &in_process);
    let viewer_log = std::fs::read_to_string(distributed.dir.join("logs/viewer.log")).unwrap_or_default();
    assert!(viewer_log.contains("watching 'test-view-stalled'"), "the launcher's viewer watched: {viewer_log}");
}

/// `swarm sim --view` shows the simulation the same way: every step, every
/// robot, in its arena.
#[test]
#[ignore = "needs Chromium"]
fn swarm_sim_view_shows_the_simulation() {
    let chromium = chromium();
    let dir = TempDir::new("view-sim");
    let http = "127.0.0.1:18957";
    let cmd = swarm(["sim", "--arena", "cylinders-2m:5", "--robots", "3", "--seconds", "2", "--view", http]);
    let sim = Proc::spawn("swarm sim --view", cmd, &dir.path().join("sim.log"));
    wait_for_log(&sim, &format!("viewer: http://{http}/"), WAIT);
    let dom = dump_dom(&chromium, dir.path(), &format!("http://{http}/"), 1_000, None);
    assert_eq!(counter(&dom, "mode"), "replay");
    assert_eq!(number(&dom, "frames-received"), (2.0f64 / arena::robot::CONTROL_STEP).round() as i64, "{dom}");
    assert_eq!(number(&dom, "robots-drawn"), 3);
    assert!(number(&dom, "frames-drawn") > 5, "{dom}");
}
