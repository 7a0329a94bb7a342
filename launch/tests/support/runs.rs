//! Experiments, `swarm run` in both modes, and comparing what runs leave.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use engine::Experiment;

use super::process::{Proc, swarm, tail};
#[allow(unused_imports)]
pub use tests::TempDir;

/// A preset renamed `name` (the key prefix: tests that run at once must
/// not share one) and changed by `edit`, validated.
pub fn experiment(preset: &str, name: &str, edit: impl FnOnce(&mut Experiment)) -> Experiment {
    let mut exp = Experiment::preset(preset).unwrap_or_else(|e| panic!("{e}"));
    exp.name = name.to_string();
    edit(&mut exp);
    exp.validate().unwrap_or_else(|e| panic!("test experiment '{name}' is not valid: {e}"));
    exp
}

/// Writes `exp` as `<dir>/<name>.toml` and returns the path.
pub fn write_experiment(dir: &Path, exp: &Experiment) -> PathBuf {
    let path = dir.join(format!("{}.toml", exp.name));
    std::fs::write(&path, exp.to_toml()).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
    path
}

/// How `swarm run` executes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Arena and agents as processes; the arena's router on this loopback port.
    Distributed {
        port: u16,
    },
    InProcess,
}

/// What a finished run left in its directory.
#[derive(Debug)]
pub struct RunResult {
    pub dir: PathBuf,
    /// history.csv without the wall-clock column, header first.
    pub history: Vec<Vec<String>>,
    pub summary: serde_json::Value,
    /// Wall-clock time of the `swarm run` process.
    pub elapsed: Duration,
    /// What `swarm run` printed.
    pub output: String,
}

impl RunResult {
    /// The final best of summary.json.
    pub fn final_best(&self) -> &serde_json::Value {
        &self.summary["final_best"]
    }

    /// A value of a history row by column name.
    pub fn history_value(&self, row: usize, column: &str) -> &str {
        let at = self.history[0].iter().position(|c| c == column).unwrap_or_else(|| panic!("no column {column}"));
        &self.history[row + 1][at]
    }

    /// Iterations in the history.
    pub fn iterations(&self) -> usize {
        self.history.len() - 1
    }
}

/// The files every run directory must hold.
pub const RUN_FILES: [&str; 5] = ["experiment.toml", "history.csv", "summary.json", "best.json", "trajectories.csv"];

/// Runs `swarm run --config <exp> --out <dir>/<mode>` and reads what it
/// wrote. Panics (with the end of the logs) when it fails or is late.
pub fn swarm_run(exp: &Experiment, mode: Mode, dir: &Path, timeout: Duration) -> RunResult {
    swarm_run_with(exp, mode, dir, timeout, &[])
}

/// [`swarm_run`] with extra environment variables for `swarm run` and the
/// processes it starts.
pub fn swarm_run_with(exp: &Experiment, mode: Mode, dir: &Path, timeout: Duration, env: &[(&str, &str)]) -> RunResult {
    swarm_run_full(exp, mode, dir, timeout, env, &[])
}

/// [`swarm_run_with`] with extra arguments for `swarm run` (fault options).
pub fn swarm_run_full(
    exp: &Experiment,
    mode: Mode,
    dir: &Path,
    timeout: Duration,
    env: &[(&str, &str)],
    args: &[&str],
) -> RunResult {
    let config = write_experiment(dir, exp);
    let label = match mode {
        Mode::Distributed { .. } => "distributed",
        Mode::InProcess => "in-process",
    };
    let out = dir.join(format!("{}-{label}", exp.name));
    let mut cmd = swarm(["run", "--quiet", "--config"]);
    cmd.arg(&config).arg("--out").arg(&out);
    match mode {
        Mode::Distributed { port } => {
            cmd.arg("--port").arg(port.to_string());
        }
        Mode::InProcess => {
            cmd.arg("--in-process");
        }
    }
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let started = Instant::now();
    let mut proc =
        Proc::spawn(format!("swarm run {} ({label})", exp.name), cmd, &dir.join(format!("{}-{label}.log", exp.name)));
    let exit = match proc.wait_until(started + timeout) {
        Ok(exit) => exit,
        Err(e) => panic!("{e}\n{}", role_logs(&out)),
    };
    let elapsed = started.elapsed();
    if !exit.status.success() {
        panic!("{} failed ({}):\n{}\n{}", proc.name, exit.status, tail(&exit.log, 40), role_logs(&out));
    }
    for f in RUN_FILES {
        assert!(out.join(f).is_file(), "{} did not write {f} in {}", proc.name, out.display());
    }
    RunResult {
        history: read_history(&out.join("history.csv")),
        summary: read_json(&out.join("summary.json")),
        dir: out,
        elapsed,
        output: exit.log,
    }
}

/// The end of every role's log of a distributed run directory, for failure
/// messages.
pub fn role_logs(run_dir: &Path) -> String {
    let mut text = String::new();
    if let Ok(entries) = std::fs::read_dir(run_dir.join("logs")) {
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok()).map(|e| e.path()).collect();
        paths.sort();
        for p in paths {
            let log = std::fs::read_to_string(&p).unwrap_or_default();
            text.push_str(&format!("--- {}\n{}\n", p.display(), tail(&log, 15)));
        }
    }
    text
}

/// history.csv without the wall-clock column (the only one that may differ
/// between two runs of one experiment), header first.
pub fn read_history(path: &Path) -> Vec<Vec<String>> {
    let mut reader = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let header: Vec<String> = reader.headers().expect("history.csv has a header").iter().map(String::from).collect();
    let wall = header.iter().position(|c| c == "wall_clock_s").expect("history.csv has wall_clock_s");
    let keep = |row: Vec<String>| row.into_iter().enumerate().filter(|(i, _)| *i != wall).map(|(_, v)| v).collect();
    let mut rows = vec![keep(header)];
    for record in reader.records() {
        let record = record.unwrap_or_else(|e| panic!("bad row in {}: {e}", path.display()));
        rows.push(keep(record.iter().map(String::from).collect()));
    }
    rows
}

pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// Asserts that two runs of one experiment learnt the same: the same
/// history row for row (wall clock aside), the same final best (estimate,
/// samples and its a posteriori evaluation) and the same evaluation count.
pub fn assert_same_learning(a: &RunResult, b: &RunResult) {
    assert!(a.iterations() > 0, "{} has an empty history", a.dir.display());
    for (i, (ra, rb)) in a.history.iter().zip(&b.history).enumerate() {
        assert_eq!(ra, rb, "history row {i} differs between {} and {}", a.dir.display(), b.dir.display());
    }
    assert_eq!(a.history.len(), b.history.len(), "history lengths differ: {} vs {}", a.dir.display(), b.dir.display());
    assert!(a.final_best().is_object(), "{} has no final best", a.dir.display());
    assert_eq!(a.final_best(), b.final_best(), "final bests differ");
    for key in ["experiment", "seed", "robots", "algorithm", "iterations", "evaluations"] {
        assert_eq!(a.summary[key], b.summary[key], "summary.json's {key} differs");
    }
    assert_eq!(
        read_json(&a.dir.join("best.json")),
        read_json(&b.dir.join("best.json")),
        "best.json differs between {} and {}",
        a.dir.display(),
        b.dir.display()
    );
}
