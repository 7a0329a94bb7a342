//! Experiments: what a learning run is, as a TOML file.
//!
//! ```toml
//! name = "table-11.3-ocbad"      # also the key prefix: swarm/<name>/...
//! description = "..."
//! seed = 1
//! robots = 4
//!
//! [arena]                         # arena::session::ArenaConfig
//! environment = "cylinders-2m:15"
//! evaluation-seconds = 30.0
//!
//! [learning]                      # agent::session::LearningConfig
//! controller = "ann24"
//! metric = "obstacle-avoidance"
//! [learning.optimizer.pso]
//! population = 24
//! [learning.optimizer.algorithm]
//! kind = "ocbad"
//!
//! [evaluation]                    # a posteriori evaluation
//! final-evaluations = 40
//! ```
//!
//! Presets named after the thesis' tables ship with the program (the files in
//! `engine/presets/`, compiled in).

use std::path::Path;

use agent::optim::budget::TimeBudget;
use agent::session::LearningConfig;
use arena::session::{ArenaConfig, EnvironmentSpec};
use serde::{Deserialize, Serialize};

/// A whole experiment.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Experiment {
    /// Experiment name: the key prefix on the network, and the default name
    /// of the run directory.
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Seed of every random stream of the run.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// N_rob.
    pub robots: usize,
    pub arena: ArenaConfig,
    pub learning: LearningConfig,
    #[serde(default)]
    pub evaluation: EvaluationConfig,
}

fn default_seed() -> u64 {
    1
}

/// The a posteriori evaluation of a run's results.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", default, deny_unknown_fields)]
pub struct EvaluationConfig {
    /// Evaluations of the final best (40 in section 5.2).
    pub final_evaluations: u32,
    /// Evaluate the best of every K-th iteration too (chapters 11-12); `None`
    /// or 0: only the final best.
    pub ground_truth_every: Option<u32>,
    /// Evaluations of each of those bests (100 in section 12.1).
    pub ground_truth_evaluations: u32,
    /// What the final test runs and how it is scored (`copy`, the default,
    /// or `group`, section 9.1.3); see [`FinalTest`].
    #[serde(skip_serializing_if = "FinalTest::is_copy")]
    pub test: FinalTest,
    /// t_e of the final test and the cross tests, seconds [default: the
    /// arena's evaluation-seconds]. Section 9.4 tests for 60 s what was
    /// learnt with 45 s evaluations. The ground truth of `ground-truth-every`
    /// keeps the learning t_e: it is compared with the estimates.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub test_seconds: Option<f64>,
    /// Keep each robot's own value of every a posteriori evaluation
    /// (`Evaluated::robot_samples`, and each iteration's ground truth's):
    /// one sample per robot and evaluation, the value an optimiser is told
    /// of a particle, which section 10.1.1's distributions are of.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub robot_samples: bool,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self {
            final_evaluations: 40,
            ground_truth_every: None,
            ground_truth_evaluations: 100,
            test: FinalTest::Copy,
            test_seconds: None,
            robot_samples: false,
        }
    }
}

/// What the final test (the a posteriori evaluation of the final best, and
/// the cross tests) runs on each robot, and which metric scores it.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FinalTest {
    /// The final best's parameters on every robot that learns, scored with
    /// the learning metric (the mean of the robots' local metric, or the
    /// round's global metric). What chapters 5-8, 11 and 12 test.
    #[default]
    Copy,
    /// Section 9.1.3's test of heterogeneous flocking: "we find the particle
    /// with the best local performance and test it together with the other
    /// three particles of its group", scored with the global metric of the
    /// learning metric's iteration (flocking-local-1 is tested with
    /// flocking-global-1, as figures 9.4b and 9.12b are). The group is the
    /// team that was learnt together (see `evaluate::lineup`). A
    /// homogeneous team's group is the best on every robot, so it is tested
    /// as with `copy`, with its global metric.
    Group,
}

impl FinalTest {
    fn is_copy(&self) -> bool {
        *self == FinalTest::Copy
    }

    pub fn name(self) -> &'static str {
        match self {
            FinalTest::Copy => "copy",
            FinalTest::Group => "group",
        }
    }
}

/// Why an experiment is not usable.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("cannot read file {path}: {reason}")]
    Read { path: String, reason: String },
    #[error("arena file {path} is not valid: {reason}")]
    ArenaFile { path: String, reason: String },
    #[error("experiment {origin} is not valid TOML for an experiment: {reason}")]
    Parse { origin: String, reason: String },
    #[error("unknown preset '{name}' (known: {known})")]
    UnknownPreset { name: String, known: String },
    #[error("experiment '{name}': robots is {robots}, must be between 1 and {max}")]
    Robots { name: String, robots: usize, max: usize },
    // The inner errors are part of the message, not `source`s, so that a
    // report does not print them twice.
    #[error("experiment '{name}': {error}")]
    Name { name: String, error: protocol::keys::KeyError },
    #[error("experiment '{name}', section [arena]: {error}")]
    Arena { name: String, error: arena::ArenaError },
    #[error("experiment '{name}', section [learning]: {error}")]
    Learning { name: String, error: agent::session::SessionError },
    #[error("experiment '{name}', section [evaluation]: final-evaluations must be at least 1")]
    Evaluations { name: String },
    #[error("experiment '{name}', section [evaluation]: {reason}")]
    Test { name: String, reason: String },
    #[error("learning.init-from '{from}': {reason}")]
    InitFrom { from: String, reason: String },
}

/// Reads and validates an arena file (what `environment = "room.toml"` and
/// `swarm sim --arena room.toml` name).
pub fn read_arena_file(path: &Path) -> Result<arena::Environment, ExperimentError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ExperimentError::Read { path: path.display().to_string(), reason: e.to_string() })?;
    arena::Environment::from_toml(&text)
        .map_err(|e| ExperimentError::ArenaFile { path: path.display().to_string(), reason: e.to_string() })
}

/// A preset: its name and TOML text.
pub struct Preset {
    pub name: &'static str,
    pub text: &'static str,
}

/// Every preset shipped with the program.
pub const PRESETS: &[Preset] = &[
    Preset { name: "quick", text: include_str!("../presets/quick.toml") },
    Preset { name: "table-5.2", text: include_str!("../presets/table-5.2.toml") },
    Preset { name: "table-6.1", text: include_str!("../presets/table-6.1.toml") },
    Preset { name: "table-8.1", text: include_str!("../presets/table-8.1.toml") },
    Preset { name: "table-8.1-4-robots", text: include_str!("../presets/table-8.1-4-robots.toml") },
    Preset { name: "table-8.4-q-table", text: include_str!("../presets/table-8.4-q-table.toml") },
    Preset { name: "table-8.4-q-table-4-robots", text: include_str!("../presets/table-8.4-q-table-4-robots.toml") },
    Preset { name: "table-8.4-q-network", text: include_str!("../presets/table-8.4-q-network.toml") },
    Preset { name: "table-8.4-q-network-4-robots", text: include_str!("../presets/table-8.4-q-network-4-robots.toml") },
    Preset { name: "table-9.1-homogeneous", text: include_str!("../presets/table-9.1-homogeneous.toml") },
    Preset { name: "table-9.1-heterogeneous", text: include_str!("../presets/table-9.1-heterogeneous.toml") },
    Preset { name: "table-9.2-homogeneous", text: include_str!("../presets/table-9.2-homogeneous.toml") },
    Preset { name: "table-9.2-heterogeneous", text: include_str!("../presets/table-9.2-heterogeneous.toml") },
    Preset { name: "table-10.1-std", text: include_str!("../presets/table-10.1-std.toml") },
    Preset { name: "table-10.1-pbest", text: include_str!("../presets/table-10.1-pbest.toml") },
    Preset { name: "table-11.2-std", text: include_str!("../presets/table-11.2-std.toml") },
    Preset { name: "table-11.2-rep", text: include_str!("../presets/table-11.2-rep.toml") },
    Preset { name: "table-11.2-pbest", text: include_str!("../presets/table-11.2-pbest.toml") },
    Preset { name: "table-11.3-ocbac", text: include_str!("../presets/table-11.3-ocbac.toml") },
    Preset { name: "table-11.3-ocbad", text: include_str!("../presets/table-11.3-ocbad.toml") },
    Preset { name: "table-12.1-pbest", text: include_str!("../presets/table-12.1-pbest.toml") },
    Preset { name: "table-12.1-ocbac", text: include_str!("../presets/table-12.1-ocbac.toml") },
    Preset { name: "table-12.1-ocbad", text: include_str!("../presets/table-12.1-ocbad.toml") },
];

/// `swarm presets`: every shipped experiment with its derived totals,
/// evaluations, total evaluation time (equation 5.1) and wall-clock time
/// (equation 5.2), generalised to every algorithm; one line each.
pub fn preset_table() -> Result<String, ExperimentError> {
    let mut text = format!(
        "{:<24} {:>6} {:>6} {:>8} {:>9} {:>8}  description\n",
        "preset", "robots", "algo", "evals", "t_tot (h)", "t_wc (h)"
    );
    for p in PRESETS {
        let e = Experiment::preset(p.name)?;
        let b = e.budget();
        text.push_str(&format!(
            "{:<24} {:>6} {:>6} {:>8} {:>9.1} {:>8.1}  {}\n",
            p.name,
            e.robots,
            e.learning.algorithm_name(),
            b.evaluations,
            b.total_time / 3600.0,
            b.wall_clock_time / 3600.0,
            e.description
        ));
    }
    Ok(text)
}

impl Experiment {
    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ExperimentError> {
        let exp: Experiment = toml::from_str(text)
            .map_err(|e| ExperimentError::Parse { origin: origin.to_string(), reason: e.to_string() })?;
        exp.validate()?;
        Ok(exp)
    }

    /// Reads an experiment file; an arena file it names (`environment =
    /// "room.toml"`) is read too, relative to the experiment file, and kept
    /// inline.
    pub fn from_file(path: &Path) -> Result<Self, ExperimentError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ExperimentError::Read { path: path.display().to_string(), reason: e.to_string() })?;
        let origin = format!("file {}", path.display());
        let mut exp: Experiment = toml::from_str(&text)
            .map_err(|e| ExperimentError::Parse { origin: origin.clone(), reason: e.to_string() })?;
        exp.read_files(path.parent().unwrap_or(Path::new(".")))?;
        exp.validate()?;
        Ok(exp)
    }

    /// Reads the files the experiment names (its arena file, the run its
    /// learning starts from), relative to `dir`, into it.
    pub fn read_files(&mut self, dir: &Path) -> Result<(), ExperimentError> {
        if let EnvironmentSpec::Preset(name) = &self.arena.environment
            && EnvironmentSpec::is_file(name)
        {
            self.arena.environment = EnvironmentSpec::Inline(Box::new(read_arena_file(&dir.join(name))?));
        }
        if let (Some(from), None) = (&self.learning.init_from, &self.learning.initial_pool) {
            let pool = crate::rundir::PoolFile::load(&dir.join(from))
                .map_err(|reason| ExperimentError::InitFrom { from: from.clone(), reason })?;
            self.learning.initial_pool = Some(pool.particles);
        }
        Ok(())
    }

    /// A shipped preset.
    pub fn preset(name: &str) -> Result<Self, ExperimentError> {
        let p = PRESETS.iter().find(|p| p.name == name).ok_or_else(|| ExperimentError::UnknownPreset {
            name: name.to_string(),
            known: PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
        })?;
        Self::from_toml(p.text, &format!("preset '{name}'"))
    }

    /// Sets N_rob. It also sets the flocking metrics' flock size
    /// (`metric-config.flock_size`, N_rob of section 9.1.1) to the same
    /// number, since the flock is the robots in the arena.
    pub fn set_robots(&mut self, robots: usize) {
        self.robots = robots;
        self.learning.metric_config.flock_size = robots.max(1);
    }

    /// The experiment as TOML (what a run directory keeps as `experiment.toml`).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("experiments are plain data")
    }

    /// Checks every section; errors name the experiment, section and field.
    pub fn validate(&self) -> Result<(), ExperimentError> {
        let name = self.name.clone();
        protocol::KeySpace::new(&self.name).map_err(|error| ExperimentError::Name { name: name.clone(), error })?;
        if self.robots == 0 || self.robots > protocol::MAX_ROBOTS {
            return Err(ExperimentError::Robots { name, robots: self.robots, max: protocol::MAX_ROBOTS });
        }
        self.arena.world_config(self.robots).map_err(|error| ExperimentError::Arena { name: name.clone(), error })?;
        self.learning.validate().map_err(|error| ExperimentError::Learning { name: name.clone(), error })?;
        self.learning
            .validate_learners(self.robots)
            .map_err(|error| ExperimentError::Learning { name: name.clone(), error })?;
        if self.evaluation.final_evaluations == 0 {
            return Err(ExperimentError::Evaluations { name });
        }
        if self.learning.learner.is_q() && self.evaluation.ground_truth_every.is_some_and(|k| k > 0) {
            // A Q-learning history carries the policy at its end only.
            return Err(ExperimentError::Learning {
                name,
                error: agent::session::SessionError::QLearner {
                    learner: self.learning.learner.name(),
                    reason: "evaluation.ground-truth-every needs a policy per iteration; a Q-learner hands over its \
                             last only"
                        .into(),
                },
            });
        }
        self.validate_test().map_err(|reason| ExperimentError::Test { name, reason })
    }

    /// Checks `[evaluation]`'s `test` and `test-seconds` against the run.
    fn validate_test(&self) -> Result<(), String> {
        if let Some(t) = self.evaluation.test_seconds
            && !(t.is_finite() && t > 0.0)
        {
            return Err(format!("test-seconds is {t}, must be a positive number of seconds"));
        }
        if self.evaluation.test == FinalTest::Group {
            let metric = self.learning.metric;
            if metric.global_counterpart().is_none() {
                return Err(format!(
                    "test = \"group\" scores the team with the global metric of the learning metric, and '{metric}' \
                     has none (only the flocking metrics do)"
                ));
            }
            if self.learning.needs_coordinator() && self.learning.team == agent::session::Team::Heterogeneous {
                return Err("test = \"group\" needs groups of particles evaluated together, which the centralised \
                            ocbac algorithm does not form"
                    .into());
            }
        }
        Ok(())
    }

    /// The experiment the final test runs in: the arena of `test-seconds`
    /// and the metric of `test` (a group test's global metric). Not a
    /// valid learning experiment (a heterogeneous team with a global
    /// metric): only the a posteriori evaluation uses it.
    pub fn final_test(&self) -> Experiment {
        let mut e = self.clone();
        if let Some(t) = self.evaluation.test_seconds {
            e.arena.evaluation_seconds = t;
        }
        if self.evaluation.test == FinalTest::Group
            && let Some(global) = self.learning.metric.global_counterpart()
        {
            e.learning.metric = global;
        }
        e
    }

    /// t_e of the final test, seconds.
    pub fn test_seconds(&self) -> f64 {
        self.evaluation.test_seconds.unwrap_or(self.arena.evaluation_seconds)
    }

    /// Evaluations and times of the run (equations 5.1 and 5.2, generalised
    /// to every algorithm).
    ///
    /// A homogeneous team evaluates one candidate per round with every robot
    /// running it, so each evaluation is on the critical path and occupies
    /// all N_rob robots for t_e. With `repeats-per-sample = R` a sample is R
    /// evaluations (section 9.1.1), so the counts are of evaluations of t_e,
    /// R per sample, and the times R times longer.
    pub fn budget(&self) -> TimeBudget {
        // A Q-learner (section 8.2.2): every robot learns for `seconds` of
        // simulated time, one episode of t_e per round, all in parallel.
        if let Ok(Some(q)) = self.learning.q_params() {
            let t_e = self.arena.evaluation_seconds;
            let episodes = (q.seconds / t_e - 1e-9).ceil().max(1.0) as u64;
            return TimeBudget {
                evaluations: episodes * self.robots as u64,
                sequential_evaluations: episodes,
                total_time: episodes as f64 * t_e * self.robots as f64,
                wall_clock_time: episodes as f64 * t_e,
            };
        }
        // The particles are dealt over the robots that learn (figure 8.5's
        // control experiment has fewer learners than robots).
        let learners = self.learning.learning_robots(self.robots);
        let b = TimeBudget::of(&self.learning.optimizer(), learners, self.arena.evaluation_seconds)
            .with_repeats(self.learning.repeats_per_sample);
        match self.learning.team {
            agent::session::Team::Heterogeneous => b,
            agent::session::Team::Homogeneous => TimeBudget {
                evaluations: b.evaluations,
                sequential_evaluations: b.evaluations,
                total_time: b.evaluations as f64 * self.arena.evaluation_seconds * self.robots as f64,
                wall_clock_time: b.evaluations as f64 * self.arena.evaluation_seconds,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_and_validates() {
        for p in PRESETS {
            let e = Experiment::preset(p.name).unwrap_or_else(|e| panic!("{}: {e}", p.name));
            assert_eq!(e.name, p.name, "a preset's name is its key prefix");
            let back = Experiment::from_toml(&e.to_toml(), "round trip").unwrap();
            assert_eq!(back, e);
            assert!(e.budget().evaluations > 0);
        }
    }

    #[test]
    fn the_preset_table_has_a_line_per_preset_with_its_budget() {
        let table = preset_table().unwrap();
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines.len(), 1 + PRESETS.len());
        assert!(lines[0].starts_with("preset "), "{table}");
        let ocbad = lines.iter().find(|l| l.starts_with("table-11.3-ocbad ")).expect("listed");
        // 12,000 evaluations in 25 simulated hours of wall clock.
        assert!(ocbad.contains(" 12000 ") && ocbad.contains(" 25.0 "), "{ocbad}");
    }

    #[test]
    fn table_11_3_ocbad_is_25_simulated_hours() {
        let e = Experiment::preset("table-11.3-ocbad").unwrap();
        let b = e.budget();
        assert_eq!(b.evaluations, 12_000);
        assert!((b.wall_clock_time / 3600.0 - 25.0).abs() < 1e-9, "{}", b.wall_clock_time);
    }

    #[test]
    fn a_partial_evaluation_section_keeps_the_other_defaults() {
        let text = Experiment::preset("quick").unwrap().to_toml();
        let start = text.find("[evaluation]").expect("serialised");
        let partial = format!("{}[evaluation]\nfinal-evaluations = 7\n", &text[..start]);
        let e = Experiment::from_toml(&partial, "test").unwrap();
        assert_eq!(e.evaluation.final_evaluations, 7);
        assert_eq!(e.evaluation.ground_truth_evaluations, 100);
    }

    #[test]
    fn a_homogeneous_team_runs_one_evaluation_per_round() {
        let e = Experiment::preset("table-9.1-homogeneous").unwrap();
        let b = e.budget();
        assert_eq!(b.sequential_evaluations, b.evaluations);
        assert!((b.wall_clock_time - b.evaluations as f64 * 45.0).abs() < 1e-9);
    }

    #[test]
    fn chapter_9_presets_evaluate_four_fold_and_test_as_the_thesis() {
        // Table 9.1: t_e = 4 x 45 s; 7 particles per robot, pbest's 2 N_i - 1
        // evaluations each, one after the other.
        let het = Experiment::preset("table-9.1-heterogeneous").unwrap();
        assert_eq!(het.learning.repeats_per_sample, 4);
        assert_eq!(het.budget().wall_clock_time, 4.0 * 45.0 * 7.0 * 99.0);
        assert_eq!(het.budget().evaluations, 4 * 28 * 99);
        // Section 9.1.3: 20 x 45 s, the group; section 9.4: 100 x 60 s.
        for name in ["table-9.1-heterogeneous", "table-9.1-homogeneous"] {
            let e = Experiment::preset(name).unwrap();
            assert_eq!((e.evaluation.final_evaluations, e.test_seconds()), (20, 45.0), "{name}");
            assert_eq!(e.evaluation.test, FinalTest::Group);
            assert_eq!(e.final_test().learning.metric, fitness::MetricKind::FlockingGlobal1);
        }
        for name in ["table-9.2-heterogeneous", "table-9.2-homogeneous"] {
            let e = Experiment::preset(name).unwrap();
            assert_eq!(e.learning.repeats_per_sample, 4);
            assert_eq!((e.evaluation.final_evaluations, e.test_seconds()), (100, 60.0), "{name}");
            assert_eq!(e.final_test().learning.metric, fitness::MetricKind::FlockingGlobal2);
            assert_eq!(e.final_test().arena.evaluation_seconds, 60.0);
        }
        // Section 9.3.2: "an increase in the total evaluation time of
        // approximately 7.4 times".
        let second = Experiment::preset("table-9.2-heterogeneous").unwrap().budget().total_time;
        let ratio = second / het.budget().total_time;
        assert!((ratio - 7.4).abs() < 0.1, "{ratio}");
    }

    #[test]
    fn errors_name_the_field_and_value() {
        let e = Experiment::preset("quick").unwrap();
        let mut text = e.to_toml();
        text = text.replace("robots = 4", "robots = 0");
        let err = Experiment::from_toml(&text, "test").unwrap_err().to_string();
        assert!(err.contains("robots is 0"), "{err}");

        let bad_field = e.to_toml().replace("[arena]", "[arena]\nspeed = 3");
        let err = Experiment::from_toml(&bad_field, "test").unwrap_err().to_string();
        assert!(err.contains("speed"), "{err}");

        let bad_value = e.to_toml().replace("controller = \"ann24\"", "controller = \"ann99\"");
        let err = Experiment::from_toml(&bad_value, "test").unwrap_err().to_string();
        assert!(err.contains("ann99"), "{err}");

        let err = Experiment::preset("table-99").unwrap_err().to_string();
        assert!(err.contains("table-99") && err.contains("table-11.3-ocbad"), "{err}");
    }
}
