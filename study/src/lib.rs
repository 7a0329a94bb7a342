//! Studies: many runs of an experiment under a grid of conditions, the
//! statistics over them, their plots and the report beside the thesis'
//! figures (`swarm study`).
//!
//! - `spec`: the study file (base experiment, grid, variants, a posteriori
//!   tests, plots, the thesis' values) and its cells.
//! - this module: one run of a study ([`run_one`], the same engine and a
//!   posteriori evaluation as `swarm run --in-process`, so the same numbers
//!   for the same seed), the parallel executor ([`execute`]), and the study
//!   directory ([`StudyDir`]): one JSON file per finished run, written
//!   atomically, which is what makes a study resumable, shardable and
//!   mergeable.
//! - `tables`: `runs.csv`, `curves.csv`, `summary.csv`.
//! - `figures`: the plots, from the records.
//! - `report`: REPRODUCTION.md, our figures beside the thesis'.
//! - `statistics`: the five-number summary of a condition's runs, the
//!   median and the Mann-Whitney U test.
//! - `behaviour`: section 5.3's step length and angle analysis of
//!   trajectories, and the signs of a vibrating controller.
//! - `function_runs`: optimiser runs on the noisy benchmark functions:
//!   the objective, `FunctionRun` (a study cell on a function, chapter
//!   10), `OneRun` (`swarm bench-fn`) and `Table` (`swarm bench-fn-table`).
//! - `noise`: the distributions of single robots' a posteriori
//!   evaluations, their spread and normality (section 10.1.1).
//!
//! It builds on the `engine` crate and the `plot` crate only: no network,
//! no web server, no certificates.
//!
//! A study directory:
//!
//! | file | content |
//! |---|---|
//! | `study.toml` | the study that runs there (later starts must match it) |
//! | `base.toml` | its base experiment, as it was when the study started |
//! | `runs/c<cell>-s<seed>.json` | one finished run ([`RunRecord`]) |
//! | `runs.csv`, `curves.csv`, `summary.csv` | the tables, rewritten after every start |
//! | `plots/*.png` | `swarm study plot` |

pub mod behaviour;
pub mod figures;
pub mod function_runs;
pub mod noise;
pub mod overview;
pub mod parallel;
pub mod report;
pub mod spec;
pub mod statistics;
pub mod tables;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use engine::evaluate::{self, Evaluated};
use engine::faults::FaultPlan;
use engine::inprocess::{self, EngineError, Quiet};
use engine::shutdown::Shutdown;
pub use spec::{Cell, CrossTest, PlotKind, RunKey, Study, StudyError, StudySpec, Subject};

/// A shipped study: its name and TOML text.
pub struct StudyPreset {
    pub name: &'static str,
    pub text: &'static str,
}

macro_rules! studies {
    ($($name:literal),* $(,)?) => {
        /// Every study shipped with the program (`study/studies/`).
        pub const STUDIES: &[StudyPreset] = &[
            $(StudyPreset { name: $name, text: include_str!(concat!("../studies/", $name, ".toml")) },)*
        ];
    };
}

studies![
    "smoke",
    "fig-5.1",
    "table-5.2",
    "table-5.2-small",
    "fig-5.2-ni",
    "fig-5.2-ni-small",
    "fig-5.2-np",
    "fig-5.2-np-small",
    "fig-5.2-te",
    "fig-5.2-te-small",
    "fig-5.3",
    "fig-5.3-small",
    "fig-5.4",
    "fig-5.4-small",
    "fig-5.6-np",
    "fig-5.6-ni",
    "fig-5.10",
    "fig-6.4",
    "fig-6.4-small",
    "fig-7.10",
    "fig-7.10-small",
    "fig-7.10-hypotheses",
    "fig-7.14",
    "table-8.4",
    "table-8.4-dd-threshold",
    "table-8.4-motors",
    "table-8.4-q",
    "table-8.4-q-hypotheses",
    "fig-8.5",
    "fig-9.4",
    "fig-9.4-small",
    "fig-9.6",
    "fig-9.12",
    "fig-9.12-small",
    "fig-10.1",
    "fig-10.1-sources",
    "fig-10.4",
    "fig-10.4-readings",
    "fig-10.6",
    "fig-10.8",
    "fig-11.4",
    "potential-field-tuning",
    "potential-field-tuning-fine",
    "potential-field-check",
    "fig-11.6",
    "fig-11.6-small",
    "fig-11.7",
    "fig-12.1",
    "table-12.3",
    "table-12.3-small",
    "table-12.4",
    "table-12.5",
];

/// One finished run of a study: what `runs.csv` and `curves.csv` are made of.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RunRecord {
    pub key: RunKey,
    pub label: String,
    pub iterations: usize,
    pub evaluations: u64,
    pub simulated_seconds: f64,
    /// Wall-clock seconds of the run and its a posteriori evaluation.
    pub wall_seconds: f64,
    /// The final best as the algorithm believed it (eq 12.1's X^).
    pub final_estimate: Option<f64>,
    pub final_samples: u64,
    /// Its a posteriori evaluation (eq 12.1's X).
    pub final_truth: Option<Evaluated>,
    /// The final best's parameters (to replay its trajectories).
    pub best_params: Vec<f64>,
    /// What each robot ran in the final test, robot by robot, when that is
    /// not the final best copied (a group test, section 9.1.3): the team to
    /// replay.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lineup: Option<Vec<Vec<f64>>>,
    /// Per iteration: the estimate and, where measured, the ground truth.
    pub curve: Vec<CurvePoint>,
    /// The final best in each cross test, in the study's order.
    pub cross: Vec<CrossResult>,
    /// A Q-learner's final performance as the thesis measures it (measure
    /// `learning`): the mean reward per episode, over the robots, of its
    /// evaluation episodes while it learns (`QParams::evaluation_episodes`:
    /// the q-table's last 200 of 1000, the q-network's 1000 to 1500).
    /// `None` for the optimisers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learning: Option<f64>,
    /// A Q-learning run's final performance robot by robot, as section
    /// 8.2.2 defines it ("The final performance of each robot is the
    /// average of the rewards during the last 200 episodes"): each robot's
    /// own mean reward over the evaluation episodes, in robot order. Empty
    /// for the optimisers.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub learning_robots: Vec<f64>,
    /// The iteration this run's curve starts at: 0, or for a run that
    /// started from another's particles (`init-from`) where that run's
    /// curve ended, so that the hybrid run of figure 5.10 reads on.
    #[serde(default)]
    pub first_iteration: u32,
    /// The ground truth of the iterations' bests with every robot's own
    /// value, with `[evaluation] robot-samples = true` (section 10.1.1's
    /// distributions, `noise`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub distributions: Vec<evaluate::IterationTruth>,
    /// The final particles, kept when another cell's runs start from this
    /// one's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pool: Option<engine::rundir::PoolFile>,
}

impl RunRecord {
    /// What each robot ran in the final test of `exp` (this run's
    /// experiment): the recorded lineup, or the final best copied.
    pub fn lineup(&self, exp: &engine::experiment::Experiment) -> Vec<Vec<f64>> {
        self.lineup.clone().unwrap_or_else(|| evaluate::copied(exp, &self.best_params))
    }

    /// The final best's ground truth mean.
    pub fn truth(&self) -> Option<f64> {
        self.final_truth.as_ref().map(|t| t.mean())
    }
}

/// One iteration of a run's learning curve.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    pub iteration: u32,
    pub evaluations: u64,
    pub estimate: f64,
    pub samples: u64,
    pub truth_mean: Option<f64>,
    pub truth_sd: Option<f64>,
    /// The best's global metric while learning, where the arena measured
    /// one (`RunOutcome::global`: a heterogeneous flocking team's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub global: Option<f64>,
}

/// A final best evaluated in another setting.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct CrossResult {
    pub name: String,
    pub mean: f64,
    pub sd: f64,
    pub samples: Vec<f64>,
}

/// Why a study run or the study directory failed.
#[derive(Debug, thiserror::Error)]
pub enum StudyRunError {
    #[error(transparent)]
    Study(#[from] StudyError),
    #[error("run {label}, seed {seed} failed")]
    Run { label: String, seed: u64, source: EngineError },
    #[error("study directory {path}: {reason}")]
    Dir { path: String, reason: String },
    #[error("run {label}, seed {seed} failed: {reason}")]
    Function { label: String, seed: u64, reason: String },
    #[error("study directory {path} holds another study: {reason}; use another --out")]
    Mismatch { path: String, reason: String },
}

/// Runs one run of a study: learning, then the a posteriori evaluation and
/// the cross tests. Exactly what `swarm run --in-process` computes for the
/// same experiment and seed.
/// `source`: the record of the run it starts from ([`Study::source`]),
/// as `swarm run --init-from` would start from that run's directory.
pub fn run_one(
    study: &Study,
    key: RunKey,
    source: Option<&RunRecord>,
    shutdown: &Shutdown,
) -> Result<RunRecord, StudyRunError> {
    let started = Instant::now();
    let cell = &study.cells[key.cell];
    if let Subject::Function(f) = &cell.subject {
        return run_function(study, key, f, shutdown, started);
    }
    let mut exp = study.experiment(key);
    let fail = |source| StudyRunError::Run { label: cell.label.clone(), seed: key.seed, source };
    if let Some(params) = exp.learning.set_params() {
        return evaluate_set(study, key, &exp, params, started);
    }
    let first_iteration = match (study.source(key), source) {
        (None, _) => 0,
        (Some(_), Some(RunRecord { pool: Some(pool), first_iteration, .. })) => {
            exp.learning.init_from = Some(format!("{} seed {}", pool.experiment, pool.seed));
            exp.learning.initial_pool = Some(pool.particles.clone());
            first_iteration + pool.iterations
        }
        (Some(from), _) => {
            return Err(StudyRunError::Dir {
                path: study.origin.clone(),
                reason: format!(
                    "run {}, seed {} starts from run {}, seed {}, whose final particles are not at hand",
                    cell.label, key.seed, study.cells[from.cell].label, from.seed
                ),
            });
        }
    };
    let outcome = inprocess::run_until(&exp, &FaultPlan::default(), &mut Quiet, shutdown).map_err(fail)?;
    let post =
        evaluate::a_posteriori(&exp, &outcome.history, &outcome.pool, &mut Quiet, shutdown, |_| {}).map_err(fail)?;
    let truths: std::collections::BTreeMap<u32, &evaluate::IterationTruth> =
        post.truths.iter().map(|t| (t.iteration, t)).collect();
    let curve = outcome
        .history
        .iter()
        .zip(outcome.global.iter().copied().chain(std::iter::repeat(None)))
        .map(|(r, global)| CurvePoint {
            iteration: first_iteration + r.iteration,
            evaluations: r.evaluations,
            estimate: r.best.stats.mean,
            samples: r.best.stats.count,
            truth_mean: truths.get(&r.iteration).map(|t| t.truth_mean),
            truth_sd: truths.get(&r.iteration).map(|t| t.truth_std),
            global,
        })
        .collect();
    let cross = match &post.final_best {
        Some(_) => cross_tests(study, key, &post.lineup)?,
        None => Vec::new(),
    };
    let lineup = (post.final_best.is_some() && exp.evaluation.test == engine::experiment::FinalTest::Group)
        .then(|| post.lineup.clone());
    let span = learning_span(&exp, outcome.history.len());
    let learning = span.clone().and_then(|span| {
        let rewards: Vec<f64> = outcome.history[span].iter().map(|r| r.best.stats.mean).collect();
        statistics::SampleSummary::of(&rewards).map(|d| d.mean)
    });
    let learning_robots = match span {
        Some(span) => outcome
            .q_rewards
            .iter()
            .filter_map(|r| statistics::SampleSummary::of(r.get(span.clone()).unwrap_or_default()).map(|d| d.mean))
            .collect(),
        None => Vec::new(),
    };
    let (final_estimate, final_samples, best_params, final_truth) = match post.final_best {
        Some((best, truth)) => (Some(best.stats.mean), best.stats.count, best.params, Some(truth)),
        None => (None, 0, Vec::new(), None),
    };
    Ok(RunRecord {
        key,
        label: cell.label.clone(),
        iterations: outcome.history.len(),
        evaluations: outcome.evaluations,
        simulated_seconds: outcome.simulated_seconds,
        wall_seconds: started.elapsed().as_secs_f64(),
        final_estimate,
        final_samples,
        final_truth,
        best_params,
        lineup,
        curve,
        cross,
        learning,
        learning_robots,
        first_iteration,
        distributions: post.truths.iter().filter(|t| !t.robot_samples.is_empty()).cloned().collect(),
        pool: study.is_source(key.cell).then(|| outcome.pool_file(&exp)),
    })
}

/// The episodes (history records) of a Q-learning run of `exp` with
/// `episodes` episodes whose rewards are its final performance as the
/// thesis measures it (`agent::qlearn::QParams::evaluation_episodes`);
/// `None` for the optimisers.
pub fn learning_span(exp: &engine::experiment::Experiment, episodes: usize) -> Option<std::ops::Range<usize>> {
    exp.learning.q_params().ok().flatten().map(|q| q.evaluation_episodes(episodes))
}

/// Most iterations a function run's record keeps in its curve.
pub const CURVE_POINTS: usize = 200;

/// A run of a study of a benchmark function (chapter 10): the curve in the
/// minimisation sense, with each iteration's best's noise-free value as its
/// ground truth (section 10.2), and that value at the end as the final one.
fn run_function(
    study: &Study,
    key: RunKey,
    f: &crate::function_runs::FunctionRun,
    shutdown: &Shutdown,
    started: Instant,
) -> Result<RunRecord, StudyRunError> {
    let cell = &study.cells[key.cell];
    let fail = |reason: String| StudyRunError::Function { label: cell.label.clone(), seed: key.seed, reason };
    let Some((points, evaluations)) = f.run(key.seed, &|| shutdown.requested()).map_err(|e| fail(e.to_string()))?
    else {
        return Err(StudyRunError::Run {
            label: cell.label.clone(),
            seed: key.seed,
            source: EngineError::Stopped { round: 0 },
        });
    };
    let last = *points.last().ok_or_else(|| fail("the run made no iteration".into()))?;
    // Thousands of iterations: the record keeps at most CURVE_POINTS of them
    // (evenly spaced, the last always), so that a study stays small.
    let every = points.len().div_ceil(CURVE_POINTS).max(1);
    let curve = points
        .iter()
        .enumerate()
        .filter(|(i, _)| i % every == every - 1 || *i + 1 == points.len())
        .map(|(_, p)| p)
        .map(|p| CurvePoint {
            iteration: p.iteration,
            evaluations: p.evaluations,
            estimate: p.estimate,
            samples: p.samples,
            truth_mean: Some(p.noise_free),
            truth_sd: Some(0.0),
            global: None,
        })
        .collect();
    Ok(RunRecord {
        key,
        label: cell.label.clone(),
        iterations: points.len(),
        evaluations,
        simulated_seconds: 0.0,
        wall_seconds: started.elapsed().as_secs_f64(),
        final_estimate: Some(last.estimate),
        final_samples: last.samples,
        final_truth: Some(Evaluated {
            stats: protocol::Stats::from_samples(&[last.noise_free]),
            samples: vec![last.noise_free],
            robot_samples: Vec::new(),
        }),
        best_params: Vec::new(),
        lineup: None,
        curve,
        cross: Vec::new(),
        learning: None,
        learning_robots: Vec::new(),
        first_iteration: 0,
        distributions: Vec::new(),
        pool: None,
    })
}

/// A run of a controller whose parameters are set, not learnt (the
/// potential field): its a posteriori evaluation and cross tests only.
fn evaluate_set(
    study: &Study,
    key: RunKey,
    exp: &engine::experiment::Experiment,
    params: Vec<f64>,
    started: Instant,
) -> Result<RunRecord, StudyRunError> {
    let cell = &study.cells[key.cell];
    let fail = |source| StudyRunError::Run { label: cell.label.clone(), seed: key.seed, source };
    let lineup = evaluate::copied(exp, &params);
    let truth = evaluate::final_test(exp, &lineup, exp.evaluation.final_evaluations, evaluate::FINAL_SALT, &mut Quiet)
        .map_err(fail)?;
    let cross = cross_tests(study, key, &lineup)?;
    Ok(RunRecord {
        key,
        label: cell.label.clone(),
        iterations: 0,
        evaluations: 0,
        simulated_seconds: 0.0,
        wall_seconds: started.elapsed().as_secs_f64(),
        final_estimate: None,
        final_samples: 0,
        final_truth: Some(truth),
        best_params: params,
        lineup: None,
        curve: Vec::new(),
        cross,
        learning: None,
        learning_robots: Vec::new(),
        first_iteration: 0,
        distributions: Vec::new(),
        pool: None,
    })
}

/// The final test's lineup (the final best, or its group) evaluated in each
/// of the study's cross tests.
fn cross_tests(study: &Study, key: RunKey, lineup: &[Vec<f64>]) -> Result<Vec<CrossResult>, StudyRunError> {
    let mut out = Vec::with_capacity(study.spec.cross_tests.len());
    for test in &study.spec.cross_tests {
        let e = study.cross_experiment(key, test)?;
        let t = evaluate::final_test(&e, lineup, e.evaluation.final_evaluations, evaluate::FINAL_SALT, &mut Quiet)
            .map_err(|source| StudyRunError::Run {
                label: format!("{} (cross test {})", study.cells[key.cell].label, test.name),
                seed: key.seed,
                source,
            })?;
        out.push(CrossResult { name: test.name.clone(), mean: t.mean(), sd: t.std_dev(), samples: t.samples });
    }
    Ok(out)
}

/// A study directory (see the module doc).
#[derive(Debug, Clone)]
pub struct StudyDir {
    path: PathBuf,
}

impl StudyDir {
    /// Opens (or creates) the directory for `study`. A directory that holds
    /// another study (other cells or seeds) is refused; one that holds the
    /// same study, perhaps with fewer runs, is resumed.
    pub fn open(path: &Path, study: &Study) -> Result<StudyDir, StudyRunError> {
        let dir = StudyDir { path: path.to_path_buf() };
        let io = |e: std::io::Error| StudyRunError::Dir { path: path.display().to_string(), reason: e.to_string() };
        std::fs::create_dir_all(path.join("runs")).map_err(io)?;
        let file = path.join("study.toml");
        if file.exists() {
            let held = Study::from_file(&file)?;
            same_conditions(&held, study)
                .map_err(|reason| StudyRunError::Mismatch { path: path.display().to_string(), reason })?;
        }
        // The directory keeps its base experiment, so that it means the same
        // when a preset it was made from changes.
        let mut spec = study.spec.clone();
        if let Some(exp) = study.base.experiment() {
            let base = std::fs::canonicalize(path).map_err(io)?.join("base.toml");
            engine::rundir::write_atomic(&base, exp.to_toml().as_bytes()).map_err(io)?;
            spec.base = None;
            spec.base_file = Some(base);
        }
        let text = toml::to_string(&spec).expect("studies are plain data");
        engine::rundir::write_atomic(&file, text.as_bytes()).map_err(io)?;
        Ok(dir)
    }

    /// Opens a directory a study ran in, with the study it holds.
    pub fn existing(path: &Path) -> Result<(StudyDir, Study), StudyRunError> {
        let file = path.join("study.toml");
        if !file.exists() {
            return Err(StudyRunError::Dir {
                path: path.display().to_string(),
                reason: "no study.toml: not a study directory".into(),
            });
        }
        let study = Study::from_file(&file)?;
        Ok((StudyDir { path: path.to_path_buf() }, study))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn record_path(&self, key: RunKey) -> PathBuf {
        self.path.join("runs").join(format!("c{:03}-s{}.json", key.cell, key.seed))
    }

    /// Whether a run is done (its record exists and reads back).
    pub fn is_done(&self, key: RunKey) -> bool {
        self.load(key).is_some()
    }

    /// A finished run's record.
    pub fn load(&self, key: RunKey) -> Option<RunRecord> {
        let text = std::fs::read_to_string(self.record_path(key)).ok()?;
        serde_json::from_str::<RunRecord>(&text).ok().filter(|r| r.key == key)
    }

    /// Writes a finished run atomically.
    pub fn save(&self, record: &RunRecord) -> Result<(), StudyRunError> {
        let text = serde_json::to_string(record).expect("records are plain data");
        engine::rundir::write_atomic(&self.record_path(record.key), text.as_bytes())
            .map_err(|e| StudyRunError::Dir { path: self.path.display().to_string(), reason: e.to_string() })
    }

    /// Every finished run of `study`, in the study's order.
    pub fn records(&self, study: &Study) -> Vec<RunRecord> {
        study.runs().into_iter().filter_map(|k| self.load(k)).collect()
    }

    /// Bytes on disk under the directory.
    pub fn size(&self) -> u64 {
        fn walk(p: &Path) -> u64 {
            std::fs::read_dir(p)
                .map(|entries| {
                    entries
                        .filter_map(Result::ok)
                        .map(|e| match e.metadata() {
                            Ok(m) if m.is_dir() => walk(&e.path()),
                            Ok(m) => m.len(),
                            Err(_) => 0,
                        })
                        .sum()
                })
                .unwrap_or(0)
        }
        walk(&self.path)
    }
}

/// Whether two studies run the same conditions on the same seeds (their
/// run counts, plots and report texts may differ).
fn same_conditions(held: &Study, new: &Study) -> Result<(), String> {
    if held.spec.seed != new.spec.seed {
        return Err(format!("first seed {} there, {} here", held.spec.seed, new.spec.seed));
    }
    if held.cells.len() != new.cells.len() {
        return Err(format!("{} cells there, {} here", held.cells.len(), new.cells.len()));
    }
    for (a, b) in held.cells.iter().zip(&new.cells) {
        if a.label != b.label || a.subject != b.subject {
            return Err(format!("cell {} is '{}' there, '{}' here", a.index, a.label, b.label));
        }
    }
    if held.spec.cross_tests != new.spec.cross_tests {
        return Err("the cross tests differ".into());
    }
    Ok(())
}

/// A slice of a study: the K-th of M (`--shard K/M`, K from 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub of: usize,
}

impl Shard {
    /// The whole study.
    pub const ALL: Shard = Shard { index: 1, of: 1 };

    /// Parses "K/M".
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (k, m) = text.split_once('/').ok_or_else(|| format!("shard '{text}' is not K/M"))?;
        let index: usize = k.trim().parse().map_err(|_| format!("shard '{text}': K '{k}' is not a number"))?;
        let of: usize = m.trim().parse().map_err(|_| format!("shard '{text}': M '{m}' is not a number"))?;
        if of == 0 || index == 0 || index > of {
            return Err(format!("shard '{text}': need 1 <= K <= M"));
        }
        Ok(Shard { index, of })
    }

    /// The runs of this slice: every M-th run from the K-th, so each slice
    /// holds some of every cell.
    pub fn select(&self, runs: &[RunKey]) -> Vec<RunKey> {
        runs.iter().enumerate().filter(|(i, _)| i % self.of == self.index - 1).map(|(_, k)| *k).collect()
    }
}

/// What the executor reports as runs finish.
#[derive(Clone, Debug)]
pub struct Progress<'a> {
    pub record: &'a RunRecord,
    pub done: usize,
    pub of: usize,
}

/// What [`execute`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Executed {
    /// Runs finished and written by this call.
    pub finished: usize,
    /// Runs that were already done.
    pub skipped: usize,
    /// Runs not done because a stop was asked for.
    pub left: usize,
    pub wall_seconds: f64,
}

/// Runs the study's runs of `shard` that are not yet in `dir`, `jobs` at a
/// time (one run per worker thread), writing each as it finishes. A stop
/// request ends the runs in flight unwritten and starts no more; a failed
/// run stops the study and is returned (the runs written stay).
pub fn execute(
    study: &Study,
    dir: &StudyDir,
    shard: Shard,
    jobs: usize,
    shutdown: &Shutdown,
    on_progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Executed, StudyRunError> {
    let started = Instant::now();
    let mine = shard.select(&study.runs());
    let pending: Vec<RunKey> = mine.iter().copied().filter(|k| !dir.is_done(*k)).collect();
    let skipped = mine.len() - pending.len();
    let finished = AtomicUsize::new(0);
    let in_flight = InFlight::default();
    // A failure (or Ctrl-C) stops the other workers at their next round boundary.
    let stop = shutdown.child();
    parallel::for_each_index(jobs, pending.len(), &|| !stop.requested(), &|i| {
        let key = pending[i];
        let result = in_flight
            .run(key, || source_of(study, dir, key, &in_flight, &stop))
            .and_then(|source| run_one(study, key, source.as_ref(), &stop))
            .and_then(|r| dir.save(&r).map(|()| r));
        in_flight.done(key);
        match result {
            Ok(record) => {
                let done = skipped + finished.fetch_add(1, Ordering::SeqCst) + 1;
                on_progress(Progress { record: &record, done, of: mine.len() });
                Ok(true)
            }
            Err(StudyRunError::Run { source: EngineError::Stopped { .. }, .. }) => Ok(false),
            Err(e) => {
                stop.request();
                Err(e)
            }
        }
    })?;
    let finished = finished.into_inner();
    Ok(Executed { finished, skipped, left: pending.len() - finished, wall_seconds: started.elapsed().as_secs_f64() })
}

/// The runs being run now, so that a run waits for the run it starts
/// from rather than running it twice.
#[derive(Default)]
struct InFlight {
    keys: Mutex<std::collections::BTreeSet<RunKey>>,
    changed: std::sync::Condvar,
}

impl InFlight {
    /// Marks `key` as running, then calls `f`.
    fn run<T>(&self, key: RunKey, f: impl FnOnce() -> T) -> T {
        self.keys.lock().expect("no panic holds it").insert(key);
        f()
    }

    fn done(&self, key: RunKey) {
        self.keys.lock().expect("no panic holds it").remove(&key);
        self.changed.notify_all();
    }

    /// Waits while `key` runs elsewhere (or a stop is asked for); true if
    /// it was running.
    fn wait_for(&self, key: RunKey, stop: &Shutdown) -> bool {
        let mut keys = self.keys.lock().expect("no panic holds it");
        let was = keys.contains(&key);
        while keys.contains(&key) && !stop.requested() {
            keys = self.changed.wait_timeout(keys, Duration::from_millis(200)).expect("no panic holds it").0;
        }
        was
    }
}

/// The record of the run `key` starts from, if any: written already, being
/// run by another worker (waited for), or else run here and written (a
/// shard may not hold it; the same seed gives the same record anywhere).
fn source_of(
    study: &Study,
    dir: &StudyDir,
    key: RunKey,
    in_flight: &InFlight,
    stop: &Shutdown,
) -> Result<Option<RunRecord>, StudyRunError> {
    let Some(from) = study.source(key) else {
        return Ok(None);
    };
    in_flight.wait_for(from, stop);
    if let Some(r) = dir.load(from).filter(|r| r.pool.is_some()) {
        return Ok(Some(r));
    }
    let upstream = source_of(study, dir, from, in_flight, stop)?;
    let r = in_flight.run(from, || run_one(study, from, upstream.as_ref(), stop));
    in_flight.done(from);
    let r = r?;
    dir.save(&r)?;
    Ok(Some(r))
}

/// Joins shard directories into `out`: every run record of the others that
/// `out` lacks is copied in. All must hold the same study.
pub fn merge(out: &Path, others: &[PathBuf]) -> Result<(StudyDir, Study, usize), StudyRunError> {
    let (first, study) = match StudyDir::existing(out) {
        Ok(found) => found,
        Err(_) => {
            let source = others.first().ok_or_else(|| StudyRunError::Dir {
                path: out.display().to_string(),
                reason: "nothing to merge".into(),
            })?;
            let (_, study) = StudyDir::existing(source)?;
            (StudyDir::open(out, &study)?, study)
        }
    };
    let mut copied = 0;
    for path in others {
        if path == out {
            continue;
        }
        let (dir, held) = StudyDir::existing(path)?;
        same_conditions(&held, &study)
            .map_err(|reason| StudyRunError::Mismatch { path: path.display().to_string(), reason })?;
        for key in study.runs() {
            if !first.is_done(key)
                && let Some(r) = dir.load(key)
            {
                first.save(&r)?;
                copied += 1;
            }
        }
    }
    Ok((first, study, copied))
}
