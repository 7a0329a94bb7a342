//! A finished run, replayed from its files (`engine::rundir`): the final
//! evaluations' `trajectories.csv`, the learning curve of `history.csv`,
//! and the arena of each evaluation, drawn again from `experiment.toml`
//! (the evaluations' worlds depend only on the run's seed, so the
//! cylinders are the ones the robots met).
//!
//! The page gets it whole as `/replay.json`: per evaluation its layout and,
//! per control step, five numbers per robot (x, y, heading, most active IR
//! sensor, its value).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use protocol::{ArenaLayout, IR_SENSORS, RobotId};
use serde::Serialize;

use super::state::CurvePoint;
use engine::evaluate::{FINAL_SALT, evaluation_arena};
use engine::experiment::Experiment;

/// Why a directory cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{dir} is not a run directory: it has no {file} ({what})")]
    Missing { dir: PathBuf, file: &'static str, what: &'static str },
    #[error("cannot read {path}: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{path}, row {row}: {reason}")]
    Row { path: PathBuf, row: u64, reason: String },
    #[error("{path} holds no control step: nothing to replay")]
    Empty { path: PathBuf },
}

/// One evaluation of the replay.
#[derive(Serialize, Debug)]
pub struct ReplayRound {
    pub round: u64,
    pub layout: ArenaLayout,
    /// Per control step, (x, y, heading, IR sensor, IR value) of each robot
    /// in id order, flat.
    pub steps: Vec<Vec<f64>>,
}

/// Everything the page replays.
#[derive(Serialize, Debug)]
pub struct Replay {
    pub experiment: String,
    pub dir: String,
    pub robots: usize,
    pub step_seconds: f64,
    pub rounds: Vec<ReplayRound>,
    pub curve: Vec<CurvePoint>,
    /// What the directory lacks that a replay could show (history.csv).
    pub notes: Vec<String>,
}

/// Numbers per robot and step in [`ReplayRound::steps`].
pub const PER_ROBOT: usize = 5;

impl Replay {
    /// Reads the run directory `dir`.
    pub fn load(dir: &Path) -> Result<Replay, ReplayError> {
        let need = |file: &'static str, what: &'static str| {
            let path = dir.join(file);
            if path.is_file() { Ok(path) } else { Err(ReplayError::Missing { dir: dir.to_path_buf(), file, what }) }
        };
        let exp_path = need("experiment.toml", "the experiment that ran")?;
        let traj_path = need(
            "trajectories.csv",
            "the final evaluations' trajectories, written when the run finishes: was it stopped, or is it still running?",
        )?;
        let exp = Experiment::from_file(&exp_path)
            .map_err(|e| ReplayError::Read { path: exp_path.clone(), reason: e.to_string() })?;
        let mut notes = Vec::new();
        let history_path = dir.join("history.csv");
        let curve = if history_path.is_file() {
            read_curve(&history_path)?
        } else {
            notes.push(format!("{} has no history.csv: no learning curve", dir.display()));
            Vec::new()
        };
        let mut rounds = read_trajectories(&traj_path, exp.robots)?;
        if rounds.is_empty() {
            return Err(ReplayError::Empty { path: traj_path });
        }
        let mut arena = evaluation_arena(&exp.final_test(), FINAL_SALT)
            .map_err(|e| ReplayError::Read { path: exp_path.clone(), reason: e.to_string() })?;
        let everyone: Vec<RobotId> = (0..exp.robots as RobotId).collect();
        let mut out = Vec::with_capacity(rounds.len());
        for (round, steps) in std::mem::take(&mut rounds) {
            arena
                .start_round(round, &everyone)
                .map_err(|e| ReplayError::Read { path: exp_path.clone(), reason: e.to_string() })?;
            out.push(ReplayRound { round, layout: arena::view::layout(arena.world()), steps });
            arena.end_round();
        }
        Ok(Replay {
            experiment: exp.name.clone(),
            dir: dir.display().to_string(),
            robots: exp.robots,
            step_seconds: exp.arena.step_seconds,
            rounds: out,
            curve,
            notes,
        })
    }
}

/// Records a simulation as a replay (`swarm sim --view`): every step's
/// robots, and the layout of each round it sees.
pub struct Recorder {
    environment: arena::Environment,
    replay: Replay,
}

impl Recorder {
    pub fn new(name: &str, environment: &arena::Environment, robots: usize, step_seconds: f64) -> Recorder {
        Recorder {
            environment: environment.clone(),
            replay: Replay {
                experiment: name.to_string(),
                dir: format!("swarm sim in {}", environment.name),
                robots,
                step_seconds,
                rounds: Vec::new(),
                curve: Vec::new(),
                notes: Vec::new(),
            },
        }
    }

    pub fn finish(self) -> Replay {
        self.replay
    }
}

impl engine::inprocess::Observer for Recorder {
    fn wants_steps(&self) -> bool {
        true
    }

    fn step(&mut self, truth: &arena::GroundTruth, readings: &[protocol::SensorReading], _: &[protocol::WheelCommand]) {
        if self.replay.rounds.last().is_none_or(|r| r.round != truth.round) {
            let layout = arena::view::layout_of(&self.environment, truth);
            self.replay.rounds.push(ReplayRound { round: truth.round, layout, steps: Vec::new() });
        }
        let frame = arena::view::frame(truth, readings, 0, self.replay.step_seconds);
        let mut values = vec![0.0; self.replay.robots * PER_ROBOT];
        for (r, v) in frame.robots.iter().zip(values.chunks_mut(PER_ROBOT)) {
            v.copy_from_slice(&[r.x, r.y, r.theta, f64::from(r.ir_sensor), r.ir_value]);
        }
        self.replay.rounds.last_mut().expect("a round was pushed").steps.push(values);
    }
}

/// The rows of trajectories.csv grouped by round, then by step.
fn read_trajectories(path: &Path, robots: usize) -> Result<BTreeMap<u64, Vec<Vec<f64>>>, ReplayError> {
    let read_err = |reason: String| ReplayError::Read { path: path.to_path_buf(), reason };
    let mut reader = csv::Reader::from_path(path).map_err(|e| read_err(e.to_string()))?;
    let header = reader.headers().map_err(|e| read_err(e.to_string()))?.clone();
    let column = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| read_err(format!("no column '{name}' in the header")))
    };
    let (round_at, time_at, robot_at) = (column("round")?, column("time")?, column("robot")?);
    let (x_at, y_at, heading_at) = (column("x")?, column("y")?, column("heading")?);
    let ir_at: Vec<usize> = (0..IR_SENSORS).map(|k| column(&format!("ir{k}"))).collect::<Result<_, _>>()?;
    let mut rounds: BTreeMap<u64, Vec<Vec<f64>>> = BTreeMap::new();
    let mut last_time: Option<(u64, String)> = None;
    for (i, record) in reader.records().enumerate() {
        let row = i as u64 + 2;
        let bad = |reason: String| ReplayError::Row { path: path.to_path_buf(), row, reason };
        let record = record.map_err(|e| bad(e.to_string()))?;
        let field = |at: usize| record.get(at).unwrap_or("");
        let number = |at: usize| -> Result<f64, ReplayError> {
            let text = field(at);
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("'{text}' in column '{}' is not a number", &header[at])))
        };
        let round: u64 = field(round_at).parse().map_err(|_| bad(format!("round '{}'", field(round_at))))?;
        let robot: usize = field(robot_at).parse().map_err(|_| bad(format!("robot '{}'", field(robot_at))))?;
        if robot >= robots {
            return Err(bad(format!("robot {robot}, but the experiment has {robots} robots")));
        }
        let time = field(time_at).to_string();
        let steps = rounds.entry(round).or_default();
        if last_time.as_ref() != Some(&(round, time.clone())) {
            steps.push(vec![0.0; robots * PER_ROBOT]);
            last_time = Some((round, time));
        }
        let mut ir = [0.0; IR_SENSORS];
        for (k, &at) in ir_at.iter().enumerate() {
            ir[k] = number(at)?.clamp(0.0, 1.0);
        }
        let (sensor, value) = arena::view::most_active(&ir);
        let step = steps.last_mut().expect("a step was pushed");
        let values = [number(x_at)?, number(y_at)?, number(heading_at)?, f64::from(sensor), value];
        step[robot * PER_ROBOT..(robot + 1) * PER_ROBOT].copy_from_slice(&values);
    }
    Ok(rounds)
}

/// history.csv's learning curve (with the ground truth where measured).
fn read_curve(path: &Path) -> Result<Vec<CurvePoint>, ReplayError> {
    let read_err = |reason: String| ReplayError::Read { path: path.to_path_buf(), reason };
    let mut reader = csv::Reader::from_path(path).map_err(|e| read_err(e.to_string()))?;
    let header = reader.headers().map_err(|e| read_err(e.to_string()))?.clone();
    let column = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| read_err(format!("no column '{name}' in the header")))
    };
    let (it, ev, best, samples, truth) = (
        column("iteration")?,
        column("evaluations")?,
        column("estimated_best")?,
        column("samples")?,
        column("truth_mean")?,
    );
    let mut curve = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let bad = |reason: String| ReplayError::Row { path: path.to_path_buf(), row: i as u64 + 2, reason };
        let record = record.map_err(|e| bad(e.to_string()))?;
        let get = |at: usize| record.get(at).unwrap_or("");
        let parse_err = |at: usize| bad(format!("'{}' in column '{}'", get(at), &header[at]));
        curve.push(CurvePoint {
            iteration: get(it).parse().map_err(|_| parse_err(it))?,
            evaluations: get(ev).parse().map_err(|_| parse_err(ev))?,
            best: get(best).parse().map_err(|_| parse_err(best))?,
            samples: get(samples).parse().map_err(|_| parse_err(samples))?,
            truth: get(truth).parse().ok(),
        });
    }
    Ok(curve)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("swarm-replay-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn trajectories(rows: &[(u64, f64, usize, f64)]) -> String {
        let mut text =
            "round,time,robot,x,y,heading,ir0,ir1,ir2,ir3,ir4,ir5,ir6,ir7,ir8,left,right,wheel_left,wheel_right\n"
                .to_string();
        for (round, time, robot, x) in rows {
            text.push_str(&format!("{round},{time:.3},{robot},{x},0.5,0.1,0,0,0.2,0.9,0,0,0,0,0,1,1,1,1\n"));
        }
        text
    }

    #[test]
    fn a_run_directory_replays_its_steps_in_the_arenas_of_its_evaluations() {
        let d = dir("ok");
        let mut exp = Experiment::preset("quick").unwrap();
        exp.set_robots(2);
        std::fs::write(d.join("experiment.toml"), exp.to_toml()).unwrap();
        let rows = [
            (0, 0.0, 0, 0.1),
            (0, 0.0, 1, 0.2),
            (0, 0.032, 0, 0.15),
            (0, 0.032, 1, 0.25),
            (1, 0.0, 0, -0.3),
            (1, 0.0, 1, -0.4),
        ];
        std::fs::write(d.join("trajectories.csv"), trajectories(&rows)).unwrap();
        let replay = Replay::load(&d).unwrap();
        assert_eq!(replay.rounds.len(), 2);
        assert_eq!(replay.rounds[0].steps.len(), 2);
        assert_eq!(replay.rounds[0].steps[1], vec![0.15, 0.5, 0.1, 3.0, 0.9, 0.25, 0.5, 0.1, 3.0, 0.9]);
        assert_eq!(replay.rounds[1].steps.len(), 1);
        // The layouts are the final evaluations' worlds.
        let mut arena = evaluation_arena(&exp, FINAL_SALT).unwrap();
        arena.start_round(1, &[0, 1]).unwrap();
        assert_eq!(replay.rounds[1].layout, arena::view::layout(arena.world()));
        assert!(replay.notes[0].contains("history.csv"), "{:?}", replay.notes);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_directory_without_trajectories_says_what_is_missing() {
        let d = dir("missing");
        let err = Replay::load(&d).unwrap_err().to_string();
        assert!(err.contains("experiment.toml"), "{err}");
        std::fs::write(d.join("experiment.toml"), Experiment::preset("quick").unwrap().to_toml()).unwrap();
        let err = Replay::load(&d).unwrap_err().to_string();
        assert!(err.contains("trajectories.csv") && err.contains("final evaluations"), "{err}");
        std::fs::write(d.join("trajectories.csv"), trajectories(&[(0, 0.0, 9, 0.1)])).unwrap();
        let err = Replay::load(&d).unwrap_err().to_string();
        assert!(err.contains("robot 9"), "{err}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
