//! Run directories: everything a run leaves behind, written so that nothing
//! is lost or half-written.
//!
//! | file | content |
//! |---|---|
//! | `experiment.toml` | the exact experiment that ran (presets resolved) |
//! | `history.csv` | per iteration: evaluations, wall-clock, estimated best, its samples, ground truth where measured, its global metric while learning where measured |
//! | `summary.json` | totals, the final best and its a posteriori evaluation, RMSE |
//! | `best.json` | the final best controller's weights (`swarm sim --weights`) |
//! | `trajectories.csv` | the final evaluations, one row per robot and control step |
//! | `pool.json` | every particle's final state: what `init-from` starts a later run from (section 5.7) |
//!
//! Every file is written atomically: to a temporary file in the same
//! directory, flushed to disk, then renamed over the target, so a crash
//! leaves either the old file or the new one, never a torn one.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use agent::controllers::ControllerKind;
use arena::GroundTruth;
use protocol::{SensorReading, WheelCommand};
use serde::{Deserialize, Serialize};

use crate::observe::Observer;

pub use agent::store::write_atomic;

/// A learnt controller, as `best.json` stores it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Weights {
    pub controller: ControllerKind,
    pub params: Vec<f64>,
    /// The algorithm's estimate of its fitness, and the samples behind it.
    #[serde(default)]
    pub estimated_fitness: Option<f64>,
    #[serde(default)]
    pub samples: Option<u64>,
}

impl Weights {
    /// Reads and checks a weights file: the parameter count must be the
    /// controller's (or a whole multiple of it: a team of Q-learners, one
    /// policy per robot, `ControllerKind::robot_params`).
    pub fn load(path: &Path) -> Result<Weights, String> {
        let text = fs::read_to_string(path).map_err(|e| format!("cannot read weights file {}: {e}", path.display()))?;
        let w: Weights =
            serde_json::from_str(&text).map_err(|e| format!("weights file {} is not valid: {e}", path.display()))?;
        w.controller.build_for(&w.params, 0).map_err(|e| format!("weights file {}: {e}", path.display()))?;
        Ok(w)
    }
}

/// The version of the `pool.json` format this build writes and reads.
pub const POOL_FORMAT: u32 = 1;

/// `pool.json`: a run's final particles (section 5.7's "pool of candidate
/// solutions"), for `[learning] init-from` to start a later run from.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PoolFile {
    pub format: u32,
    /// The run it comes from.
    pub experiment: String,
    pub seed: u64,
    /// Iterations that run made: where a run started from it goes on
    /// counting (a study's curves of the hybrid run, figure 5.10).
    pub iterations: u32,
    /// One state per particle, ascending.
    pub particles: Vec<protocol::ParticleState>,
}

impl PoolFile {
    /// Reads a pool: `path` is a run directory (its `pool.json`) or the
    /// file itself. The error says which file and what is wrong with it.
    pub fn load(path: &Path) -> Result<PoolFile, String> {
        let file = if path.is_dir() { path.join("pool.json") } else { path.to_path_buf() };
        let text = fs::read_to_string(&file).map_err(|e| format!("cannot read pool {}: {e}", file.display()))?;
        let pool: PoolFile =
            serde_json::from_str(&text).map_err(|e| format!("pool {} is not valid: {e}", file.display()))?;
        if pool.format != POOL_FORMAT {
            return Err(format!(
                "pool {} has format {}, this build reads format {POOL_FORMAT}",
                file.display(),
                pool.format
            ));
        }
        for s in &pool.particles {
            protocol::Validate::validate(s)
                .map_err(|e| format!("pool {}: particle {}: {e}", file.display(), s.particle))?;
        }
        Ok(pool)
    }
}

/// A run directory.
#[derive(Debug)]
pub struct RunDir {
    path: PathBuf,
}

impl RunDir {
    /// Creates the directory. Refuses one that already holds a run
    /// (`summary.json`), so no result is ever overwritten.
    pub fn create(path: &Path) -> io::Result<RunDir> {
        if path.join("summary.json").exists() {
            return Err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                format!("run directory '{}' already holds a run; choose another --out", path.display()),
            ));
        }
        fs::create_dir_all(path)?;
        Ok(RunDir { path: path.to_path_buf() })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one file of the run atomically.
    pub fn write(&self, name: &str, bytes: &[u8]) -> io::Result<()> {
        write_atomic(&self.path.join(name), bytes)
    }

    pub fn write_json<T: Serialize>(&self, name: &str, value: &T) -> io::Result<()> {
        let mut text = serde_json::to_string_pretty(value).map_err(io::Error::other)?;
        text.push('\n');
        self.write(name, text.as_bytes())
    }
}

/// Writes trajectories (one row per robot and control step) as CSV:
/// round, time, robot, true x, y, heading, the 9 normalised IR values, the
/// commanded wheel speeds (`left`, `right`) and the wheels' actual speeds
/// after the motor dynamics (`wheel_left`, `wheel_right`), all normalised.
pub struct TraceWriter<W: Write> {
    writer: csv::Writer<W>,
    rows: u64,
    error: Option<csv::Error>,
}

impl<W: Write> TraceWriter<W> {
    pub fn new(inner: W) -> Result<Self, csv::Error> {
        let mut writer = csv::Writer::from_writer(inner);
        let mut header =
            vec!["round".to_string(), "time".into(), "robot".into(), "x".into(), "y".into(), "heading".into()];
        header.extend((0..protocol::IR_SENSORS).map(|k| format!("ir{k}")));
        header.extend(["left".to_string(), "right".into(), "wheel_left".into(), "wheel_right".into()]);
        writer.write_record(&header)?;
        Ok(Self { writer, rows: 0, error: None })
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes and returns the first error met, if any.
    pub fn finish(mut self) -> Result<u64, csv::Error> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.writer.flush()?;
        Ok(self.rows)
    }

    fn row(&mut self, truth: &GroundTruth, reading: &SensorReading, command: &WheelCommand) -> Result<(), csv::Error> {
        let robot = &truth.robots[reading.robot as usize];
        let pose = robot.pose;
        let mut record = Vec::with_capacity(19);
        record.push(truth.round.to_string());
        record.push(format!("{:.3}", truth.time));
        record.push(reading.robot.to_string());
        record.extend([pose.x, pose.y, pose.theta].iter().map(|v| format!("{v:.5}")));
        record.extend(reading.ir.iter().map(|v| format!("{v:.4}")));
        record.extend(
            [command.speeds.left, command.speeds.right, robot.wheel_speeds.left, robot.wheel_speeds.right]
                .iter()
                .map(|v| format!("{v:.4}")),
        );
        self.writer.write_record(&record)?;
        self.rows += 1;
        Ok(())
    }
}

impl<W: Write> Observer for TraceWriter<W> {
    fn wants_steps(&self) -> bool {
        true
    }

    fn step(&mut self, truth: &GroundTruth, readings: &[SensorReading], commands: &[WheelCommand]) {
        if self.error.is_some() {
            return;
        }
        for (r, c) in readings.iter().zip(commands) {
            if let Err(e) = self.row(truth, r, c) {
                self.error = Some(e);
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_whole_files() {
        let dir = std::env::temp_dir().join(format!("swarm-rundir-{}", std::process::id()));
        let run = RunDir::create(&dir).unwrap();
        run.write("a.txt", b"first").unwrap();
        run.write("a.txt", b"second").unwrap();
        assert_eq!(fs::read_to_string(dir.join("a.txt")).unwrap(), "second");
        let leftovers: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
            .collect();
        assert!(leftovers.is_empty());
        run.write_json("summary.json", &1).unwrap();
        assert!(RunDir::create(&dir).unwrap_err().to_string().contains("already holds a run"));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn weights_load_checks_the_parameter_count() {
        let dir = std::env::temp_dir().join(format!("swarm-weights-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("best.json");
        let w = Weights {
            controller: ControllerKind::Ann24,
            params: vec![0.5; 24],
            estimated_fitness: None,
            samples: None,
        };
        fs::write(&path, serde_json::to_string(&w).unwrap()).unwrap();
        assert_eq!(Weights::load(&path).unwrap(), w);
        let bad = Weights { params: vec![0.5; 23], ..w };
        fs::write(&path, serde_json::to_string(&bad).unwrap()).unwrap();
        let err = Weights::load(&path).unwrap_err();
        assert!(err.contains("24") && err.contains("23"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
