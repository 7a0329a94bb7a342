//! The `swarm` executable and child processes with deadlines.
//!
//! These tests live in the package that owns the `swarm` binary, so cargo
//! builds it for them, with the features of the test run itself, and says
//! where it is (`CARGO_BIN_EXE_swarm`): `cargo test --workspace` on a clean
//! clone builds zenoh once and runs no nested build.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The `swarm` executable cargo built for this test run.
pub fn swarm_exe() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_swarm"))
}

/// A `swarm` command with `args`, logging at `warn` (set `SWARM_TEST_LOG` to
/// a `RUST_LOG` filter to see more in the children's logs).
pub fn swarm<I, S>(args: I) -> Command
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let mut cmd = Command::new(swarm_exe());
    cmd.args(args);
    cmd.env("RUST_LOG", std::env::var("SWARM_TEST_LOG").unwrap_or_else(|_| "warn".into()));
    cmd.env("NO_COLOR", "1");
    cmd.env_remove("RUST_BACKTRACE");
    cmd
}

/// A child process whose output goes to a log file. It leads a process
/// group of its own, and the whole group (the roles `swarm run` starts
/// included) is killed when the handle drops or a wait is late, so a
/// failing test leaves nothing behind.
pub struct Proc {
    pub name: String,
    child: Option<Child>,
    log: PathBuf,
    started: Instant,
}

/// How a child ended.
#[derive(Debug)]
pub struct Exit {
    pub status: ExitStatus,
    /// From spawn to exit (measured by polling, to within ~10 ms).
    pub elapsed: Duration,
    /// Everything it wrote on stdout and stderr.
    pub log: String,
}

impl Proc {
    /// Starts `cmd` with stdout and stderr appended to `log`.
    pub fn spawn(name: impl Into<String>, mut cmd: Command, log: &Path) -> Proc {
        let name = name.into();
        let out = File::create(log).unwrap_or_else(|e| panic!("cannot create log {}: {e}", log.display()));
        let err = out.try_clone().expect("log file handle clones");
        cmd.stdin(Stdio::null()).stdout(out).stderr(err);
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {name} ({cmd:?}): {e}"));
        Proc { name, child: Some(child), log: log.to_path_buf(), started: Instant::now() }
    }

    /// The names of the child's threads now (Linux: `/proc/PID/task`), or
    /// none once it has exited.
    pub fn thread_names(&self) -> Vec<String> {
        let Some(child) = &self.child else { return Vec::new() };
        let tasks = format!("/proc/{}/task", child.id());
        let mut names: Vec<String> = std::fs::read_dir(tasks)
            .map(|dir| {
                dir.filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
                    .map(|n| n.trim().to_string())
                    .collect()
            })
            .unwrap_or_default();
        names.sort();
        names
    }

    /// What the child wrote so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    pub fn log_path(&self) -> &Path {
        &self.log
    }

    /// The exit status if the child has exited.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.child.as_mut().and_then(|c| c.try_wait().ok().flatten())
    }

    /// Waits for the child to exit until `deadline`; kills it and returns
    /// an error naming it, with the end of its log, when it is late.
    pub fn wait_until(&mut self, deadline: Instant) -> Result<Exit, String> {
        let child = self.child.as_mut().ok_or_else(|| format!("{} was already waited for", self.name))?;
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    let elapsed = self.started.elapsed();
                    self.child = None;
                    return Ok(Exit { status, elapsed, log: self.log() });
                }
                Ok(None) => {}
                Err(e) => return Err(format!("cannot wait for {}: {e}", self.name)),
            }
            if Instant::now() >= deadline {
                let alive = group_members(child.id());
                kill_group(child);
                self.child = None;
                return Err(format!(
                    "{} still running after {:.1} s: killed with the processes of its group, which were\n{}\nEnd \
                     of its log ({}):\n{}",
                    self.name,
                    self.started.elapsed().as_secs_f64(),
                    alive.join("\n"),
                    self.log.display(),
                    tail(&self.log(), 40)
                ));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Sends `signal` (e.g. `libc::SIGTERM`) to the child alone.
    pub fn signal(&self, signal: i32) {
        let child = self.child.as_ref().expect("the child is running");
        // SAFETY: kill(2) on the pid of a child this handle owns and has not reaped.
        let done = unsafe { libc::kill(child.id() as libc::pid_t, signal) };
        assert_eq!(done, 0, "cannot signal {}: {}", self.name, std::io::Error::last_os_error());
    }

    /// Kills the child (and its process group) now.
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            kill_group(&mut child);
        }
    }

    /// Waits at most `timeout`; panics (after killing the child) when late.
    pub fn wait(&mut self, timeout: Duration) -> Exit {
        self.wait_until(Instant::now() + timeout).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Waits at most `timeout` and panics unless the child succeeded.
    pub fn wait_success(&mut self, timeout: Duration) -> Exit {
        let exit = self.wait(timeout);
        assert!(
            exit.status.success(),
            "{} failed ({}). End of its log:\n{}",
            self.name,
            exit.status,
            tail(&exit.log, 40)
        );
        exit
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            kill_group(&mut child);
        }
    }
}

/// Kills `child`'s process group (it leads one, see [`Proc::spawn`]), then
/// reaps the child. The group's other members are the child's children
/// (`swarm run`'s roles), which are not ours to reap.
fn kill_group(child: &mut Child) {
    #[cfg(unix)]
    {
        let _ = Command::new("kill")
            .args(["-KILL", "--", &format!("-{}", child.id())])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The processes of process group `group` ("pid command line"), from
/// `/proc` (empty where there is none).
pub fn group_members(group: u32) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let mut members = Vec::new();
    for entry in entries.filter_map(|e| e.ok()) {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid pgrp ...: comm may hold spaces, so split after ')'.
        let pgrp =
            stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(2)).and_then(|v| v.parse().ok());
        if pgrp == Some(group) {
            let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
            let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
            members.push(format!("  {pid} {}", cmdline.trim()));
        }
    }
    members.sort();
    members
}

/// The last `lines` lines of `text`.
pub fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}
