//! Crash safety, on which resuming a killed agent rests: 100 kills (SIGKILL) of a process while it writes
//! its checkpoint or results never leave a file that fails to load.
//!
//! The process is `crash_writer` (tests/src/bin/crash_writer.rs): it writes
//! an optimiser group's checkpoint, a `summary.json` of a few hundred KB and
//! a `best.json` in a loop, every one with `agent::store::write_atomic`. The
//! same directory serves all 100 processes, so most kills land while a file
//! that already exists is being replaced. After each kill:
//!
//! * the checkpoint restores ([`Group::restore`]: header, length, hash,
//!   decoding and every invariant) and is the checkpoint of this test's
//!   configuration, robot and of a seed some writer used
//!   ([`Group::restore_for`]); it never goes back to an older process's;
//! * `summary.json` parses as JSON and is whole (its counts match its
//!   arrays); `best.json` loads as [`Weights`] of the writer's controller;
//! * a file that existed once still exists (a rename never removes one);
//! * nothing else is in the directory but temporary files named
//!   `.<target>.tmp-<pid of the killed writer>`: a temporary file is never
//!   taken for a target, nor a target for a temporary file.
//!
//! A temporary file left behind shows the kill landed inside a write (after
//! the temporary was created, before the rename). The test counts those
//! kills and requires at least one, so that it is known to have hit the
//! dangerous window. Temporary files are removed after each check (a
//! restarted agent would overwrite its own anyway; removing them keeps
//! every count to one kill).

#[allow(dead_code)]
#[path = "../src/bin/crash_writer.rs"]
mod crash_writer;

use std::collections::BTreeMap;
use std::io::Read;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use agent::optim::{CheckpointError, Group};
use agent::store::read_checkpoint;
use crash_writer::{BEST, BULK, CONTROLLER, MAX_GENERATIONS, ROBOT, SUMMARY, checkpoint_file, generation_seed};
use engine::rundir::Weights;
use protocol::{Stream, rng_for};
use rand::Rng;
use tests::TempDir;

/// How many writers are killed.
const KILLS: u64 = 100;
/// Writer `i` is started with seed `BASE_SEED + i * MAX_GENERATIONS`, so
/// every generation of every writer has its own seed.
const BASE_SEED: u64 = 0x5eed_0005;
/// Kills land a uniform 0..=MAX_SLEEP_MS milliseconds after the start (of
/// the first writer: after its first checkpoint is complete).
const MAX_SLEEP_MS: u64 = 40;
/// Deadline of every wait on a writer.
const WAIT: Duration = Duration::from_secs(10);

const SIGKILL: i32 = 9;

fn writer_seed(kill: u64) -> u64 {
    BASE_SEED + kill * MAX_GENERATIONS
}

/// A running `crash_writer`, killed and reaped if the test fails while it
/// runs.
struct Writer {
    child: Child,
}

impl Writer {
    fn spawn(dir: &Path, seed: u64) -> Writer {
        let child = Command::new(env!("CARGO_BIN_EXE_crash_writer"))
            .arg(dir)
            .arg(seed.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start crash_writer: {e}"));
        Writer { child }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Everything the writer printed (it prints only on error).
    fn output(&mut self) -> String {
        let mut text = String::new();
        if let Some(mut out) = self.child.stdout.take() {
            let _ = out.read_to_string(&mut text);
        }
        if let Some(mut err) = self.child.stderr.take() {
            let _ = err.read_to_string(&mut text);
        }
        text
    }

    /// Panics if the writer has exited by itself (it never should).
    fn assert_running(&mut self, what: &str) {
        if let Some(status) = self.child.try_wait().expect("try_wait on the writer") {
            panic!("{what}: crash_writer exited by itself ({status}): {}", self.output());
        }
    }

    /// Polls until `ready` holds or the deadline passes, checking that the
    /// writer still runs.
    fn wait_for(&mut self, what: &str, ready: impl Fn() -> bool) {
        let deadline = Instant::now() + WAIT;
        while !ready() {
            self.assert_running(what);
            assert!(Instant::now() < deadline, "{what}: not within {WAIT:?}");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// SIGKILL, then the exit status, waited for with a deadline.
    fn kill(&mut self, what: &str) -> ExitStatus {
        self.assert_running(what);
        self.child.kill().unwrap_or_else(|e| panic!("{what}: cannot kill crash_writer: {e}"));
        let deadline = Instant::now() + WAIT;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait on the writer") {
                return status;
            }
            assert!(Instant::now() < deadline, "{what}: crash_writer still running {WAIT:?} after SIGKILL");
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// What the directory held after one kill.
#[derive(Default)]
struct Seen {
    /// Targets present.
    targets: Vec<String>,
    /// Temporary files, by the target they were for.
    temps: BTreeMap<String, Vec<u8>>,
}

/// Sorts the directory's entries into targets and temporary files of the
/// writer `pid`; anything else fails the test.
fn list(dir: &Path, targets: &[String], pid: u32, what: &str) -> Seen {
    let mut seen = Seen::default();
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display())) {
        let entry = entry.expect("directory entry");
        let name = entry.file_name().to_string_lossy().into_owned();
        if targets.contains(&name) {
            seen.targets.push(name);
            continue;
        }
        assert!(name.starts_with('.') && name.contains(".tmp-"), "{what}: unexpected file '{name}' in the directory");
        let target = targets
            .iter()
            .find(|t| name == format!(".{t}.tmp-{pid}"))
            .unwrap_or_else(|| panic!("{what}: temporary file '{name}' is of no target of writer {pid}"));
        let bytes = std::fs::read(entry.path()).expect("temporary file reads");
        seen.temps.insert(target.clone(), bytes);
    }
    seen
}

/// Restores the checkpoint and finds which writer and generation wrote it:
/// the writer's index, at least `oldest` (files never go back to an older
/// writer's) and at most `newest`.
fn check_checkpoint(bytes: &[u8], oldest: u64, newest: u64, what: &str) -> u64 {
    let config = crash_writer::config();
    let group = Group::restore(bytes).unwrap_or_else(|e| panic!("{what}: the checkpoint does not restore: {e}"));
    assert_eq!((group.robot(), group.robots()), (ROBOT, 1), "{what}");
    for generation in 0..MAX_GENERATIONS {
        for writer in (oldest..=newest).rev() {
            let seed = generation_seed(writer_seed(writer), generation);
            match Group::restore_for(bytes, &config, seed, ROBOT, 1) {
                Ok(restored) => {
                    assert_eq!(restored, group, "{what}");
                    return writer;
                }
                Err(CheckpointError::WrongSeed { .. }) => {}
                Err(e) => panic!("{what}: the checkpoint is not of this run: {e}"),
            }
        }
    }
    panic!("{what}: the checkpoint is of none of the seeds of writers {oldest}..={newest}")
}

/// Parses `summary.json` and checks it is whole; returns the index of the
/// writer that wrote it, at least `oldest`, at most `newest`.
fn check_summary(text: &str, oldest: u64, newest: u64, what: &str) -> u64 {
    let v: serde_json::Value =
        serde_json::from_str(text).unwrap_or_else(|e| panic!("{what}: {SUMMARY} is not JSON: {e}"));
    let field = |name: &str| v.get(name).unwrap_or_else(|| panic!("{what}: {SUMMARY} has no '{name}'"));
    let seed = field("seed").as_u64().unwrap_or_else(|| panic!("{what}: {SUMMARY} seed is not a number"));
    let writer = seed.checked_sub(BASE_SEED).map_or(u64::MAX, |d| d / MAX_GENERATIONS);
    assert!(writer <= newest && writer_seed(writer) == seed, "{what}: {SUMMARY} seed {seed} is no writer's");
    assert!(
        (oldest..=newest).contains(&writer),
        "{what}: {SUMMARY} is of writer {writer}, expected one of {oldest}..={newest}"
    );
    let history = field("history").as_array().unwrap_or_else(|| panic!("{what}: {SUMMARY} history"));
    assert_eq!(field("iterations").as_u64(), Some(history.len() as u64), "{what}: {SUMMARY} iterations");
    assert_eq!(field("bulk").as_array().map(Vec::len), Some(BULK), "{what}: {SUMMARY} bulk");
    assert!(field("step").as_u64().is_some_and(|s| s >= 1), "{what}: {SUMMARY} step");
    writer
}

/// Whether a temporary file's bytes would have loaded as its target.
fn temp_loads(target: &str, bytes: &[u8], ckpt_name: &str) -> bool {
    if target == ckpt_name {
        Group::restore(bytes).is_ok()
    } else if target == SUMMARY {
        serde_json::from_slice::<serde_json::Value>(bytes).is_ok()
    } else {
        serde_json::from_slice::<Weights>(bytes).is_ok()
    }
}

#[test]
fn sigkill_while_writing_never_leaves_a_file_that_fails_to_load() {
    let started = Instant::now();
    let tmp = TempDir::new("crash-safety");
    let dir = tmp.path();
    let ckpt = checkpoint_file(dir);
    let ckpt_name = ckpt.file_name().unwrap().to_string_lossy().into_owned();
    let targets = vec![ckpt_name.clone(), SUMMARY.to_string(), BEST.to_string()];
    for t in &targets {
        assert!(!t.starts_with('.') && !t.contains(".tmp-"), "target '{t}' looks like a temporary file");
    }
    let mut sleeps = rng_for(BASE_SEED, Stream::Faults, 0, 0);
    // Which targets were seen once (they must never disappear) and the
    // newest writer each was last written by.
    let mut ever: BTreeMap<String, u64> = BTreeMap::new();
    let mut mid_write = 0u64;
    let mut temps_by_target: BTreeMap<String, u64> = BTreeMap::new();
    let mut torn_temps = 0u64;
    let mut before_first_write = 0u64;
    for kill in 0..KILLS {
        let what = format!("kill {kill}");
        let mut writer = Writer::spawn(dir, writer_seed(kill));
        if kill == 0 {
            // Every target exists once before the kills begin (under load a
            // first writer killed early would leave the test nothing to
            // check of best.json).
            writer.wait_for("the first checkpoint, summary and best", || {
                ckpt.exists() && dir.join(SUMMARY).exists() && dir.join(BEST).exists()
            });
        }
        std::thread::sleep(Duration::from_millis(sleeps.random_range(0..=MAX_SLEEP_MS)));
        let status = writer.kill(&what);
        assert_eq!(status.signal(), Some(SIGKILL), "{what}: crash_writer ended with {status}");
        let printed = writer.output();
        assert!(printed.is_empty(), "{what}: crash_writer printed {printed:?}");

        let seen = list(dir, &targets, writer.pid(), &what);
        for (t, _) in ever.iter() {
            assert!(seen.targets.contains(t), "{what}: {t} existed and is gone");
        }
        let bytes = read_checkpoint(&ckpt).expect("checkpoint reads");
        if let Some(bytes) = bytes {
            let oldest = ever.get(&ckpt_name).copied().unwrap_or(0);
            let by = check_checkpoint(&bytes, oldest, kill, &what);
            if by < kill {
                before_first_write += 1;
            }
            ever.insert(ckpt_name.clone(), by);
        }
        if let Ok(text) = std::fs::read_to_string(dir.join(SUMMARY)) {
            let oldest = ever.get(SUMMARY).copied().unwrap_or(0);
            let by = check_summary(&text, oldest, kill, &what);
            ever.insert(SUMMARY.to_string(), by);
        }
        if dir.join(BEST).exists() {
            let w = Weights::load(&dir.join(BEST)).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(w.controller, CONTROLLER, "{what}");
            ever.insert(BEST.to_string(), 0);
        }

        if !seen.temps.is_empty() {
            mid_write += 1;
        }
        for (target, bytes) in &seen.temps {
            *temps_by_target.entry(target.clone()).or_default() += 1;
            if !temp_loads(target, bytes, &ckpt_name) {
                torn_temps += 1;
            }
            std::fs::remove_file(dir.join(format!(".{target}.tmp-{}", writer.pid()))).expect("temporary file removes");
        }
    }
    for t in &targets {
        assert!(ever.contains_key(t), "no writer ever completed {t}: the writers were killed too early");
    }
    println!(
        "{KILLS} kills in {:.1} s: {mid_write} left a temporary file (by target: {temps_by_target:?}; {torn_temps} \
         of them torn), {before_first_write} landed before the writer's first checkpoint",
        started.elapsed().as_secs_f64()
    );
    assert!(mid_write >= 1, "no kill of {KILLS} landed inside a write: the test did not exercise the window");
}
