//! The swarm across containers: `swarm compose` files run with
//! `docker-compose`, one container per role on a private network, and the
//! faults that only separate hosts have: a container killed, a host cut off
//! from the network for longer or shorter than the lease, the arena's
//! container restarted.
//!
//! The image is built FROM scratch (`deploy/build-image.sh --binary`) from
//! the `swarm` executable cargo built for this test run and the shared
//! libraries it loads: no release build, no registry. Every test that runs
//! containers is ignored (`needs Docker Engine`), so `cargo test` reports
//! it as not run; `.ci/run` runs them with `--ignored`, and asked to run
//! where no Docker engine or `docker-compose` answers they fail. Each test has its own compose project
//! (and experiment name), removed with its containers, network and volumes
//! when the test ends, even when it fails; every wait has a deadline. The
//! tests run one at a time: two cores cannot carry two swarms of
//! containers without leases expiring falsely.

mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use agent::optim::AlgorithmKind;
use engine::Experiment;
use support::process::{Proc, swarm_exe, tail};
use support::runs::{
    Mode, RUN_FILES, RunResult, TempDir, assert_same_learning, experiment, read_history, read_json, swarm_run,
    write_experiment,
};

/// The image the tests build and run.
const IMAGE: &str = "swarm:containers-test";
/// How long one docker or docker-compose command may take.
const COMMAND: Duration = Duration::from_secs(120);
/// How long a compose run may take from `up` to the last exit.
const RUN: Duration = Duration::from_secs(150);
/// The lease of every process in the fault tests, ms.
const LEASE_MS: u64 = 2_000;

/// The right to run a container test, once the image is built (once per
/// test run). Without a Docker engine or `docker-compose` the test fails,
/// saying so: it is ignored unless asked for.
fn docker() -> MutexGuard<'static, ()> {
    static READY: OnceLock<Result<(), String>> = OnceLock::new();
    static SERIAL: Mutex<()> = Mutex::new(());
    let ready = READY.get_or_init(|| {
        let dir = TempDir::new("containers-setup");
        for (what, args) in [("docker", vec!["info"]), ("docker-compose", vec!["version"])] {
            let mut cmd = Command::new(what);
            cmd.args(&args);
            run_command(&format!("{what} {}", args.join(" ")), cmd, dir.path(), Duration::from_secs(30))
                .map_err(|e| format!("no answer from `{what}`: {e}"))?;
        }
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/build-image.sh");
        let mut cmd = Command::new(&script);
        // Symbols kept: a hung role's stacks (`Project::stacks`) name its functions.
        cmd.arg("--binary").arg(swarm_exe()).args(["--tag", IMAGE, "--no-strip"]);
        let out = run_command("deploy/build-image.sh", cmd, dir.path(), COMMAND)?;
        eprintln!("{}", out.trim());
        Ok(())
    });
    match ready {
        Ok(()) => SERIAL.lock().unwrap_or_else(|p| p.into_inner()),
        Err(e) => panic!("the container tests need Docker Engine and docker-compose: {e}"),
    }
}

/// Runs `cmd` to its end within `timeout`; its output, or why it failed.
fn run_command(name: &str, cmd: Command, dir: &Path, timeout: Duration) -> Result<String, String> {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut proc = Proc::spawn(name, cmd, &dir.join(format!("command-{n}.log")));
    let exit = proc.wait_until(Instant::now() + timeout)?;
    if exit.status.success() {
        Ok(exit.log)
    } else {
        Err(format!("{name} failed ({}):\n{}", exit.status, tail(&exit.log, 30)))
    }
}

fn unix_ms() -> u64 {
    engine::faults::unix_ms()
}

/// The quick preset cut down: 4 robots, ocbaD, `iterations` of 2 s
/// evaluations, 3 final evaluations.
fn tiny(name: &str, seed: u64, iterations: u32) -> Experiment {
    experiment("quick", name, |e| {
        e.seed = seed;
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.iterations = Some(iterations);
        e.learning.optimizer.algorithm = AlgorithmKind::OcbaD.thesis_default();
        if let agent::optim::Algorithm::OcbaD { iteration_budget, .. } = &mut e.learning.optimizer.algorithm {
            *iteration_budget = 4; // n0 = 2, plus two steps of 1
        }
        e.evaluation.final_evaluations = 3;
    })
}

/// [`tiny`] paced in real time with 1 s evaluations: a round takes a
/// second of wall-clock time, so that a fault lands mid-run and a
/// partition spans rounds.
fn paced(name: &str, seed: u64, iterations: u32) -> Experiment {
    let mut exp = tiny(name, seed, iterations);
    exp.arena.evaluation_seconds = 1.0;
    exp.arena.pacing = arena::session::Pacing::RealTime;
    exp.validate().expect("a valid experiment");
    exp
}

/// One compose project: its directory (experiment, compose file, run
/// directory), brought down with everything it made when dropped.
struct Project {
    name: String,
    dir: TempDir,
    file: PathBuf,
    run_dir: PathBuf,
    exp: Experiment,
    /// When `up` was called (ms since the Unix epoch).
    up_at: Option<u64>,
}

impl Project {
    /// `swarm compose` of `exp` with `args`, into a new directory.
    fn new(exp: &Experiment, args: &[&str]) -> Project {
        let dir = TempDir::new(&exp.name);
        let config = write_experiment(dir.path(), exp);
        let run_dir = dir.path().join("run");
        let file = dir.path().join("compose.yml");
        // `swarm compose ... > compose.yml`, as the README says.
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "exec \"$0\" \"$@\" > \"$COMPOSE_FILE_OUT\""]).arg(swarm_exe());
        cmd.args(["compose", "--image", IMAGE, "--config"]).arg(&config).arg("--out").arg(&run_dir).args(args);
        cmd.env("COMPOSE_FILE_OUT", &file);
        run_command("swarm compose", cmd, dir.path(), COMMAND).unwrap_or_else(|e| panic!("{e}"));
        // Unique across tests and concurrent test runs on one engine.
        let name = format!("{}{}", exp.name.replace(|c: char| !c.is_ascii_alphanumeric(), ""), std::process::id());
        Project { name, dir, file, run_dir, exp: exp.clone(), up_at: None }
    }

    fn compose(&self, args: &[&str]) -> String {
        let mut cmd = Command::new("docker-compose");
        cmd.arg("--project-name").arg(&self.name).arg("--file").arg(&self.file).args(args);
        // The arena says at info when it resumes a running experiment, an
        // agent when it resumes from its checkpoint.
        cmd.env("RUST_LOG", "warn,arena=info,roles=info");
        run_command(&format!("docker-compose {}", args.join(" ")), cmd, self.dir.path(), COMMAND)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    fn docker(&self, args: &[&str]) -> String {
        let mut cmd = Command::new("docker");
        cmd.args(args);
        run_command(&format!("docker {}", args.join(" ")), cmd, self.dir.path(), COMMAND)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    fn up(&mut self) {
        self.up_at = Some(unix_ms());
        self.compose(&["up", "--detach", "--no-color"]);
    }

    /// The services of the compose file.
    fn services(&self) -> Vec<String> {
        self.compose(&["config", "--services"])
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .collect()
    }

    /// The container of `service`.
    fn container(&self, service: &str) -> String {
        let id = self.compose(&["ps", "--quiet", service]).trim().to_string();
        assert!(!id.is_empty(), "no container for service {service}");
        id
    }

    /// The private network of the project.
    fn network(&self) -> String {
        format!("{}_swarm", self.name)
    }

    /// Waits until every container has exited; their exit codes by service.
    fn exits(&self, timeout: Duration) -> BTreeMap<String, i64> {
        let deadline = Instant::now() + timeout;
        let ids: Vec<String> = self.services().iter().map(|s| self.container(s)).collect();
        let mut args = vec![
            "inspect",
            "--format",
            "{{index .Config.Labels \"com.docker.compose.service\"}} {{.State.Running}} {{.State.ExitCode}}",
        ];
        args.extend(ids.iter().map(String::as_str));
        loop {
            // One command for every container: docker-compose is slow to start.
            let out = self.docker(&args);
            let states: BTreeMap<String, (bool, i64)> = out
                .lines()
                .filter_map(|l| {
                    let mut parts = l.split_whitespace();
                    let service = parts.next()?.to_string();
                    let running = parts.next()? == "true";
                    Some((service, (running, parts.next()?.parse().ok()?)))
                })
                .collect();
            assert_eq!(states.len(), ids.len(), "cannot read every container's state:\n{out}");
            if states.values().all(|(running, _)| !running) {
                return states.into_iter().map(|(s, (_, code))| (s, code)).collect();
            }
            if Instant::now() >= deadline {
                let running: Vec<&String> = states.iter().filter(|(_, (r, _))| *r).map(|(s, _)| s).collect();
                panic!("still running after {timeout:?}: {running:?}\n{}\n{}", self.logs(), self.stacks(&running));
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    /// Every thread's stack in each of `services`' main process, read from
    /// the host by gdb when it is installed: what a role that hangs was
    /// waiting for (its log says only what it last did).
    fn stacks(&self, services: &[&String]) -> String {
        if Command::new("gdb").arg("--version").output().is_err() {
            return "(no gdb here to show the hung roles' stacks)".to_string();
        }
        let mut out = String::new();
        for service in services {
            let mut inspect = Command::new("docker");
            inspect.args(["inspect", "--format", "{{.State.Pid}}", &self.container(service)]);
            let stacks = run_command("docker inspect", inspect, self.dir.path(), COMMAND).and_then(|pid| {
                let mut gdb = Command::new("gdb");
                gdb.args(["-batch", "-ex", "thread apply all bt 40", "-p", pid.trim()]);
                run_command("gdb", gdb, self.dir.path(), Duration::from_secs(60))
            });
            out.push_str(&format!("===== the threads of {service}\n{}\n", stacks.unwrap_or_else(|e| e)));
        }
        out
    }

    /// Waits until `file` exists in the run directory.
    fn wait_for_file(&self, file: &str, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while !self.run_dir.join(file).exists() {
            if Instant::now() >= deadline {
                panic!("no {file} after {timeout:?}\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Every service's log, with docker's timestamps.
    fn log_of(&self, service: &str) -> String {
        self.docker(&["logs", "--timestamps", &self.container(service)])
    }

    /// Where each of `service`'s mounts comes from on the host, by where it
    /// is in the container.
    fn mounts(&self, service: &str) -> BTreeMap<String, String> {
        let out = self.docker(&[
            "inspect",
            "--format",
            "{{range .Mounts}}{{.Destination}} {{.Source}}\n{{end}}",
            &self.container(service),
        ]);
        out.lines().filter_map(|l| l.split_once(' ')).map(|(d, s)| (d.to_string(), s.to_string())).collect()
    }

    /// The end of every service's log, for failure messages.
    fn logs(&self) -> String {
        let mut cmd = Command::new("docker-compose");
        cmd.arg("--project-name").arg(&self.name).arg("--file").arg(&self.file).args([
            "logs",
            "--no-color",
            "--tail",
            "40",
        ]);
        run_command("docker-compose logs", cmd, self.dir.path(), COMMAND).unwrap_or_else(|e| e)
    }

    /// What the run left in its directory, read as the process tests do.
    fn result(&self) -> RunResult {
        for f in RUN_FILES {
            assert!(self.run_dir.join(f).is_file(), "the compose run wrote no {f}\n{}", self.logs());
        }
        RunResult {
            dir: self.run_dir.clone(),
            history: read_history(&self.run_dir.join("history.csv")),
            summary: read_json(&self.run_dir.join("summary.json")),
            elapsed: Duration::ZERO,
            output: String::new(),
        }
    }

    /// Asserts that every container exited 0 (but `except`).
    fn all_exited_cleanly(&self, exits: &BTreeMap<String, i64>, except: &[&str]) {
        for (service, code) in exits {
            if !except.contains(&service.as_str()) {
                assert_eq!(*code, 0, "{service} exited with {code}\n{}", self.logs());
            }
        }
        assert_eq!(exits.len(), 2 + self.exp.robots, "arena, collector and one service per agent: {exits:?}");
    }

    /// How long after `up` the first round started (the collector's clock;
    /// every container shares the host's).
    fn first_round_after_up(&self, run: &RunResult) -> Option<f64> {
        let first = run.summary["extra"]["first_round_unix_ms"].as_u64()?;
        Some((first as f64 - self.up_at? as f64) / 1000.0)
    }
}

impl Drop for Project {
    fn drop(&mut self) {
        let mut cmd = Command::new("docker-compose");
        cmd.arg("--project-name").arg(&self.name).arg("--file").arg(&self.file);
        cmd.args(["down", "--volumes", "--remove-orphans", "--timeout", "2"]);
        if let Err(e) = run_command("docker-compose down", cmd, self.dir.path(), COMMAND) {
            eprintln!("cannot bring project {} down: {e}", self.name);
        }
    }
}

/// The timestamp docker gave a log line (RFC 3339, UTC), ms since the epoch.
fn log_time_ms(line: &str) -> Option<u64> {
    let stamp = line.split_whitespace().next()?;
    // 2026-12-15T14:03:07.123456789Z
    let (date, time) = stamp.trim_end_matches('Z').split_once('T')?;
    let d: Vec<i64> = date.split('-').map(|p| p.parse().ok()).collect::<Option<_>>()?;
    let (hms, frac) = time.split_once('.').unwrap_or((time, "0"));
    let t: Vec<i64> = hms.split(':').map(|p| p.parse().ok()).collect::<Option<_>>()?;
    let ms: i64 = format!("{frac:0<3}")[..3].parse().ok()?;
    // Days from the civil date (Howard Hinnant's algorithm).
    let (y, m) = if d[1] <= 2 { (d[0] - 1, d[1] + 9) } else { (d[0], d[1] - 3) };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * m + 2) / 5 + d[2] - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some((((days * 24 + t[0]) * 60 + t[1]) * 60 + t[2]) as u64 * 1000 + ms as u64)
}

#[test]
fn log_times_are_read() {
    assert_eq!(log_time_ms("1970-01-01T00:00:01.5Z x"), Some(1500));
    assert_eq!(log_time_ms("2026-12-15T14:03:07.123456789Z agent gone"), Some(1_797_343_387_123));
}

#[test]
#[ignore = "needs Docker Engine"]
fn a_compose_run_learns_exactly_what_the_in_process_run_learns() {
    let _serial = docker();
    let exp = tiny("test-compose-eq", 6, 3);
    let mut project = Project::new(&exp, &[]);
    project.up();
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &[]);
    let compose = project.result();
    assert_eq!(compose.summary["extra"]["completed"], true);
    let in_process = swarm_run(&exp, Mode::InProcess, project.dir.path(), RUN);
    assert_same_learning(&compose, &in_process);
    let first = project.first_round_after_up(&compose).expect("the collector saw the first round");
    eprintln!("compose run: first round {first:.2} s after `docker-compose up`, {} iterations", compose.iterations());
}

#[test]
#[ignore = "needs Docker Engine"]
fn a_secure_compose_run_learns_exactly_what_the_in_process_run_learns() {
    let _serial = docker();
    let exp = tiny("test-compose-secure", 9, 3);
    let mut project = Project::new(&exp, &["--secure"]);
    let certs = project.dir.path().join("run-certs");
    project.up();
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &[]);
    let compose = project.result();
    assert_eq!(compose.summary["extra"]["completed"], true);
    assert_eq!(compose.summary["extra"]["connect"], serde_json::json!(["tls/arena:7447"]), "the collector spoke TLS");
    let arena = project.log_of("arena");
    assert!(lines_with(&arena, &["without TLS"]).is_empty(), "the router listened on plain TCP:\n{arena}");
    // Each container holds the CA's certificate and its own pair: no other
    // key, and the CA's key none.
    for service in project.services() {
        let who = if service == "collector" { "observer".to_string() } else { service.clone() };
        let mut expected: BTreeMap<String, String> = ["ca.pem".to_string(), format!("{who}.pem"), format!("{who}.key")]
            .into_iter()
            .map(|f| (format!("/certs/{f}"), certs.join(&f).display().to_string()))
            .collect();
        if service == "arena" {
            let acl = "access-control.json5";
            expected.insert(format!("/certs/{acl}"), certs.join(acl).display().to_string());
        }
        let mounted: BTreeMap<String, String> =
            project.mounts(&service).into_iter().filter(|(d, _)| d.starts_with("/certs/")).collect();
        assert_eq!(mounted, expected, "{service}'s credentials");
        let run_mount = project.mounts(&service).get("/data/run").cloned();
        assert!(run_mount.is_none_or(|m| !certs.starts_with(&m)), "{service} mounts a directory holding the keys");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        for entry in std::fs::read_dir(&certs).expect("the credentials are on the host") {
            let path = entry.unwrap().path();
            let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{}", path.display());
        }
    }
    let in_process = swarm_run(&exp, Mode::InProcess, project.dir.path(), RUN);
    assert_same_learning(&compose, &in_process);
}

/// The lines of a timestamped log that contain every one of `parts`.
fn lines_with<'a>(log: &'a str, parts: &[&str]) -> Vec<&'a str> {
    log.lines().filter(|l| parts.iter().all(|p| l.contains(p))).collect()
}

/// Polls `service`'s log until a line holds every one of `parts`; that
/// line's time (ms since the epoch).
fn wait_for_line(project: &Project, service: &str, parts: &[&str], timeout: Duration) -> u64 {
    let deadline = Instant::now() + timeout;
    let id = project.container(service);
    loop {
        let log = project.docker(&["logs", "--timestamps", &id]);
        if let Some(line) = lines_with(&log, parts).first() {
            return log_time_ms(line).unwrap_or_else(|| panic!("no timestamp on {line}"));
        }
        if Instant::now() >= deadline {
            panic!("no line with {parts:?} in {service}'s log after {timeout:?}:\n{}", tail(&log, 30));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The learners that handed over their history in a collected run.
fn histories(run: &RunResult) -> Vec<String> {
    run.summary["extra"]["histories"]
        .as_array()
        .map(|a| a.iter().filter_map(|h| h.as_str().map(String::from)).collect())
        .unwrap_or_default()
}

#[test]
#[ignore = "needs Docker Engine"]
fn a_killed_agent_container_leaves_the_ring_and_the_run_ends_with_results() {
    let _serial = docker();
    let exp = paced("test-compose-kill", 2, 4);
    let lease = LEASE_MS.to_string();
    let mut project = Project::new(&exp, &["--lease-ms", &lease]);
    project.up();
    // Mid-run: after its first completed iteration.
    project.wait_for_file("checkpoints/robot-2.ckpt", RUN);
    project.docker(&["kill", &project.container("agent-2")]);
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &["agent-2"]);
    assert_eq!(exits["agent-2"], 137, "docker kill is a SIGKILL");
    let run = project.result();
    assert_eq!(run.iterations(), 4, "every iteration of the survivors is in the history");
    assert!(run.final_best().is_object(), "the run ended with a final best");
    let arena = project.log_of("arena");
    assert!(!lines_with(&arena, &["agent gone", "robot=2"]).is_empty(), "{arena}");
    assert!(!lines_with(&arena, &["robot=2", "kind=Retire"]).is_empty(), "the ring healed around it:\n{arena}");
    let handed = histories(&run);
    assert_eq!(handed.len(), 3, "the killed agent counts with its checkpoint: {handed:?}");
    assert!(!handed.contains(&"Robot(2)".to_string()), "{handed:?}");
}

#[test]
#[ignore = "needs Docker Engine"]
fn a_killed_agent_container_started_again_resumes_from_its_checkpoint_on_the_volume() {
    let _serial = docker();
    let exp = paced("test-compose-restart", 7, 5);
    let lease = LEASE_MS.to_string();
    let mut project = Project::new(&exp, &["--lease-ms", &lease]);
    project.up();
    project.wait_for_file("checkpoints/robot-1.ckpt", RUN);
    let agent = project.container("agent-1");
    project.docker(&["kill", &agent]);
    wait_for_line(&project, "arena", &["robot=1", "kind=Retire"], Duration::from_secs(30));
    project.docker(&["start", &agent]);
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &[]);
    let run = project.result();
    assert_eq!(run.iterations(), 5);
    let log = project.log_of("agent-1");
    assert!(!lines_with(&log, &["resuming from checkpoint"]).is_empty(), "it read its checkpoint:\n{log}");
    let arena = project.log_of("arena");
    assert!(!lines_with(&arena, &["robot=1", "kind=Rejoin"]).is_empty(), "it came back into the ring:\n{arena}");
    assert!(histories(&run).contains(&"Robot(1)".to_string()), "it handed over its history: {:?}", histories(&run));
}

#[test]
#[ignore = "needs Docker Engine"]
fn an_agent_cut_off_for_longer_than_the_lease_is_retired_and_rejoins() {
    let _serial = docker();
    let exp = paced("test-compose-partition", 3, 6);
    let lease = LEASE_MS.to_string();
    let mut project = Project::new(&exp, &["--lease-ms", &lease]);
    project.up();
    project.wait_for_file("checkpoints/robot-1.ckpt", RUN);
    let agent = project.container("agent-1");
    let network = project.network();
    project.docker(&["network", "disconnect", &network, &agent]);
    let cut = unix_ms();
    let gone = wait_for_line(&project, "arena", &["agent gone", "robot=1"], Duration::from_millis(5 * LEASE_MS));
    eprintln!("partitioned agent detected {:.2} s after the cut (lease {LEASE_MS} ms)", (gone - cut) as f64 / 1000.0);
    wait_for_line(&project, "arena", &["robot=1", "kind=Retire"], Duration::from_secs(30));
    project.docker(&["network", "connect", &network, &agent]);
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &[]);
    let run = project.result();
    assert_eq!(run.iterations(), 6);
    let arena = project.log_of("arena");
    assert!(!lines_with(&arena, &["robot=1", "kind=Rejoin"]).is_empty(), "it came back into the ring:\n{arena}");
    assert!(histories(&run).contains(&"Robot(1)".to_string()), "it handed over its history: {:?}", histories(&run));
}

#[test]
#[ignore = "needs Docker Engine"]
fn an_agent_cut_off_for_less_than_the_lease_loses_nothing() {
    let _serial = docker();
    let exp = paced("test-compose-blip", 4, 4);
    let lease = LEASE_MS.to_string();
    let mut project = Project::new(&exp, &["--lease-ms", &lease]);
    project.up();
    project.wait_for_file("checkpoints/robot-3.ckpt", RUN);
    let agent = project.container("agent-3");
    let network = project.network();
    project.docker(&["network", "disconnect", &network, &agent]);
    std::thread::sleep(Duration::from_millis(LEASE_MS / 4));
    project.docker(&["network", "connect", &network, &agent]);
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &[]);
    let compose = project.result();
    let arena = project.log_of("arena");
    assert!(lines_with(&arena, &["agent gone"]).is_empty(), "nobody was lost:\n{arena}");
    assert!(lines_with(&arena, &["kind=Retire"]).is_empty(), "nobody was retired:\n{arena}");
    assert_eq!(histories(&compose).len(), exp.robots, "every agent handed over its history");
    // Nothing lost, nothing counted twice: what the run learnt is the
    // in-process run's.
    let in_process = swarm_run(&exp, Mode::InProcess, project.dir.path(), RUN);
    assert_same_learning(&compose, &in_process);
}

#[test]
#[ignore = "needs Docker Engine"]
fn a_restarted_arena_container_resumes_the_run_with_the_same_history() {
    let _serial = docker();
    let exp = paced("test-compose-arena", 5, 4);
    let mut project = Project::new(&exp, &[]);
    project.up();
    project.wait_for_file("checkpoints/robot-0.ckpt", RUN);
    // A crash, then a start: SIGKILL, so the arena says nothing on the way
    // out. (`docker restart --time 0` sends SIGTERM first, and an arena that
    // handles it in time ends the run as stopped, which the agents obey by
    // exiting: that raced, and failed in one of two suite runs on 21 December 2026.)
    let arena = project.container("arena");
    project.docker(&["kill", &arena]);
    project.docker(&["start", &arena]);
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &[]);
    let compose = project.result();
    let in_process = swarm_run(&exp, Mode::InProcess, project.dir.path(), RUN);
    assert_same_learning(&compose, &in_process);
    let arena = project.log_of("arena");
    assert!(
        !lines_with(&arena, &["resuming a running experiment"]).is_empty(),
        "the arena restarted mid-run:\n{arena}"
    );
}

/// How long every role of the cut-off test waits for the others, ms.
const GIVE_UP_MS: u64 = 10_000;

/// How many iterations robot `r`'s checkpoint holds (it must be there and
/// decode as the experiment's).
fn checkpoint_iterations(project: &Project, r: protocol::RobotId) -> usize {
    let path = agent::store::checkpoint_path(&project.run_dir.join("checkpoints"), r);
    let bytes = agent::store::read_checkpoint(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
        .unwrap_or_else(|| panic!("no checkpoint {}", path.display()));
    let history = engine::outcome::checkpoint_history(&project.exp, r, &bytes)
        .unwrap_or_else(|e| panic!("checkpoint {} does not resume: {e}", path.display()));
    history.entries.len()
}

#[test]
#[ignore = "needs Docker Engine"]
fn an_arena_cut_off_from_every_agent_past_their_give_up_leaves_checkpoints_a_second_up_resumes() {
    let _serial = docker();
    let exp = paced("test-compose-cutoff", 8, 6);
    let iterations = 6;
    let (lease, give_up) = (LEASE_MS.to_string(), GIVE_UP_MS.to_string());
    let mut project = Project::new(&exp, &["--lease-ms", &lease, "--give-up-ms", &give_up]);
    project.up();
    // Mid-run: every robot has completed an iteration.
    for r in 0..exp.robots {
        project.wait_for_file(&format!("checkpoints/robot-{r}.ckpt"), RUN);
    }
    let network = project.network();
    let arena = project.container("arena");
    project.docker(&["network", "disconnect", &network, &arena]);
    let cut = Instant::now();
    // Nobody is killed: every role gives up on its own. The arena's way out
    // is the longest: the lease to see the agents gone, its join timeout
    // waiting for a Ready, then its join timeout again for them to come
    // back (measured 25-32 s); the bound leaves room for a loaded machine.
    let exits = project.exits(Duration::from_millis(LEASE_MS + 6 * GIVE_UP_MS));
    eprintln!("every container exited {:.1} s after the cut", cut.elapsed().as_secs_f64());
    for r in 0..exp.robots {
        let service = format!("agent-{r}");
        assert_eq!(exits[&service], 1, "{service} ended with its give-up error\n{}", project.logs());
        let log = project.log_of(&service);
        assert!(!lines_with(&log, &["giving up"]).is_empty(), "{service} said why it stopped:\n{log}");
        assert!(!lines_with(&log, &["left a resume point"]).is_empty(), "{service} kept its whole state:\n{log}");
        let point = agent::store::resume_path(&project.run_dir.join("checkpoints"), r as protocol::RobotId);
        assert!(point.exists(), "{} is on the volume", point.display());
    }
    assert_eq!(exits.len(), 2 + exp.robots, "{exits:?}");
    assert!(!project.run_dir.join("summary.json").exists(), "a run cut off has no results yet");
    // The checkpoints are intact, mid-run.
    let held: Vec<usize> = (0..exp.robots as protocol::RobotId).map(|r| checkpoint_iterations(&project, r)).collect();
    assert!(held.iter().all(|&n| n >= 1 && n < iterations), "checkpoints mid-run: {held:?}");
    // The partition heals; the operator runs `docker-compose up` again.
    project.docker(&["network", "connect", &network, &arena]);
    project.up();
    let exits = project.exits(RUN);
    project.all_exited_cleanly(&exits, &[]);
    let run = project.result();
    assert_eq!(run.iterations(), iterations, "the run went on to its end");
    assert_eq!(histories(&run).len(), exp.robots, "every agent handed over its history");
    for (r, n) in held.iter().enumerate() {
        let log = project.log_of(&format!("agent-{r}"));
        let resumed = lines_with(&log, &["resuming from resume point, in the ring"]);
        assert!(!resumed.is_empty(), "agent {r} resumed from its resume point:\n{log}");
        let at: usize = resumed[0]
            .split("completed=")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no completed=N in {}", resumed[0]));
        assert!(at >= *n, "agent {r}: its resume point holds at least its checkpoint ({at} >= {n})");
        let point = agent::store::resume_path(&project.run_dir.join("checkpoints"), r as protocol::RobotId);
        assert!(!point.exists(), "{} was used once and removed", point.display());
    }
    // The first arena may have seen some agents go before the others and
    // retired them in a round nobody heard of; the second one starts from
    // the agents' resume points, where nobody left.
    let arena = project.log_of("arena");
    let second_up = project.up_at.expect("brought up");
    let changes: Vec<&str> = lines_with(&arena, &["ring change"])
        .into_iter()
        .filter(|l| log_time_ms(l).is_some_and(|t| t >= second_up))
        .collect();
    assert!(changes.is_empty(), "nobody left the ring or came back:\n{arena}");
    // The agents came back where they stopped, in the ring, and the new
    // arena resumed at their round: the run is the one without the fault.
    let in_process = swarm_run(&exp, Mode::InProcess, project.dir.path(), RUN);
    assert_same_learning(&run, &in_process);
}
