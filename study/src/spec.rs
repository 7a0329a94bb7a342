//! Study files: a base experiment, the conditions to compare (a grid of
//! overrides and named variants), how many runs per condition, which a
//! posteriori tests to run, which plots to draw, and what the thesis
//! reports for them.
//!
//! ```toml
//! name = "fig-5.2-te"
//! description = "t_e sweep for 1, 2, 4, 8 robots (figure 5.2)"
//! base = "table-5.2"             # a preset, or base-file = "exp.toml" (relative to the study file)
//! runs = 20                      # per cell
//! seed = 1                       # run r of every cell has seed + r
//!
//! [grid]                         # every combination, by the experiment's TOML paths
//! "arena.evaluation-seconds" = [5.0, 10.0, 20.0, 40.0]
//! robots = [1, 2, 4, 8]
//!
//! [[variant]]                    # named sets of overrides, each crossed with the grid
//! name = "pbest"
//! set = { "learning.optimizer.algorithm.kind" = "pbest" }
//!
//! [evaluation]                   # the experiment's [evaluation], for every run
//! final-evaluations = 40
//!
//! [[cross-test]]                 # evaluate each final best again under these overrides
//! name = "corridor"
//! set = { "arena.environment" = "corridor" }
//!
//! [[plot]]
//! kind = "sweep"                 # curves, box, sweep, trajectories, steps, matrix, rmse, landscape
//! x = "arena.evaluation-seconds"
//! series = "robots"
//!
//! [[thesis]]                     # what the thesis reports, for the report
//! source = "figure 5.2"
//! cell = "robots=4, arena.evaluation-seconds=20"
//! value = 0.6
//! ```
//!
//! Overrides go through the experiment's own parser, so an unknown field or
//! a value of the wrong type is refused with the experiment's message,
//! naming the study file, the field and the value.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::function_runs::FunctionRun;
use engine::experiment::{EvaluationConfig, Experiment};

/// A study, as its file says it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct StudySpec {
    /// The study's name (the default directory name).
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// A preset to start from.
    #[serde(default)]
    pub base: Option<String>,
    /// Or an experiment file, relative to the study file.
    #[serde(default)]
    pub base_file: Option<PathBuf>,
    /// Or a run on a noisy benchmark function (chapter 10), inline: the
    /// study's runs optimise it instead of robots.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_function: Option<FunctionRun>,
    /// Runs per cell.
    #[serde(default = "default_runs")]
    pub runs: u32,
    /// Seed of each cell's first run; run r has `seed + r`, so every cell
    /// sees the same seeds (paired conditions).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Every combination of these values, by TOML path.
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    /// Named override sets, each crossed with the grid.
    #[serde(default, rename = "variant")]
    pub variants: Vec<Variant>,
    /// The a posteriori evaluation of every run (replaces the base's).
    #[serde(default)]
    pub evaluation: Option<EvaluationConfig>,
    /// Each run's final best evaluated again in other settings.
    #[serde(default, rename = "cross-test")]
    pub cross_tests: Vec<CrossTest>,
    /// What `swarm study plot` draws.
    #[serde(default, rename = "plot")]
    pub plots: Vec<PlotSpec>,
    /// What the thesis reports, for `swarm study report`.
    #[serde(default)]
    pub thesis: Vec<ThesisValue>,
    /// Prose for the report: how ours compares and why, written after the runs.
    #[serde(default)]
    pub notes: String,
    /// The thesis' claims this study tests, with our verdict, for the
    /// report's opening table (written after the runs, like the notes).
    #[serde(default, rename = "claim", skip_serializing_if = "Vec::is_empty")]
    pub claims: Vec<Claim>,
    /// Where the files the study names (base-file, arena files) are looked
    /// up: the study file's directory, recorded when the study is loaded so
    /// that the copy in a study directory still finds them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub files_dir: Option<PathBuf>,
}

fn default_runs() -> u32 {
    20
}

fn default_seed() -> u64 {
    1
}

/// A named set of overrides.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// Section 5.7's hybrid run: each run of this variant starts from the
    /// final particles of the run of the named (earlier) variant with the
    /// same grid point and seed, and its iterations count on from there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<String>,
}

/// A test of each run's final best in another setting (figure 6.4: learnt in
/// one environment, tested in all four).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct CrossTest {
    pub name: String,
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// Evaluations [default: the run's final-evaluations].
    #[serde(default)]
    pub evaluations: Option<u32>,
}

/// The plots a study draws.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct PlotSpec {
    pub kind: PlotKind,
    /// The swept parameter (sweep, landscape), by TOML path; for curves,
    /// "evaluations" puts the evaluations used on the x axis instead of the
    /// iteration, "seconds" the simulated learning time (figures 8.4, 8.6,
    /// 8.7).
    #[serde(default)]
    pub x: Option<String>,
    /// The second swept parameter (landscape).
    #[serde(default)]
    pub y: Option<String>,
    /// One series per value of this parameter (sweep), or `variant`.
    #[serde(default)]
    pub series: Option<String>,
    /// Logarithmic x axis (sweep).
    #[serde(default)]
    pub log_x: bool,
    /// Curves and sweeps: log10 of the values (the mean and sd over runs of
    /// the log),
    /// for values over orders of magnitude (chapter 10's functions).
    #[serde(default)]
    pub log_y: bool,
    /// Only the cells whose label contains this text.
    #[serde(default)]
    pub only: Option<String>,
    /// File name without extension [default: the kind].
    #[serde(default)]
    pub file: Option<String>,
    #[serde(default)]
    pub title: Option<String>,
    /// What a box or sweep plot shows: "truth" (the final best's ground
    /// truth, the default), "learning" (a Q-learner's mean reward while
    /// learning) or a cross test's name; for curves, "truth", "estimate"
    /// or "global" (the best's global metric while learning) draws only
    /// that one (all there are by default).
    #[serde(default)]
    pub measure: Option<String>,
    /// Box plots: one value per run (its a posteriori mean, the default) or
    /// per a posteriori evaluation ("evaluations": the thesis' boxes of
    /// figures 11.4 and 11.7 are over single evaluations).
    #[serde(default)]
    pub per: Per,
    /// Axis labels [default: the field, with its unit where known].
    #[serde(default)]
    pub x_label: Option<String>,
    #[serde(default)]
    pub y_label: Option<String>,
    /// Landscapes: what the colour bar measures [default: the cells' mean
    /// fitness].
    #[serde(default)]
    pub z_label: Option<String>,
    /// Curves: how more than five curves are split into panels (`cell`,
    /// `measure` or `point`; see `figures::curve_panels`).
    #[serde(default)]
    pub panels: Option<PanelBy>,
    /// Curves: vertical dashed lines, such as figure 5.10's transfer at
    /// iteration 30 (`mark = [{ x = 30, label = "transfer" }]`).
    #[serde(default, rename = "mark")]
    pub marks: Vec<MarkSpec>,
    /// Distributions: the iterations (as the thesis counts them, from 1)
    /// whose bests are drawn.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub iterations: Vec<u32>,
}

/// How learning curves too many for one panel are split into panels.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PanelBy {
    /// A panel per cell, its measures as series.
    Cell,
    /// A panel per measure (estimate, ground truth, global metric), the cells as series.
    Measure,
    /// A panel per grid point, its variants as series.
    Point,
}

/// A vertical line across a curves plot.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MarkSpec {
    /// Where, in the plot's x unit.
    pub x: f64,
    /// What happens there.
    pub label: String,
}

/// What one value of a box plot is.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Per {
    #[default]
    Run,
    Evaluation,
}

/// The kinds of plot (section "Statistics and plots" of the study issue).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PlotKind {
    /// Estimated best and ground truth per iteration, mean ± sd over runs
    /// (figs 6.2, 11.5, 11.6, 12.2).
    Curves,
    /// Final ground truth per cell (figs 8.3, 11.4, 11.7, 12.1).
    Box,
    /// Final ground truth against a swept parameter (figs 5.2, 5.3, 5.5).
    Sweep,
    /// The best run's final best over the arena (figs 5.1a, 6.3).
    Trajectories,
    /// Step length / step angle histogram of the best run (fig 5.1b).
    Steps,
    /// Learnt-in (cells) x tested-in (cross tests) (fig 6.4).
    Matrix,
    /// Equation 12.1 per cell (tables 12.3-12.5).
    Rmse,
    /// Final ground truth over a two-parameter grid, `x` and `y` (fig 7.14).
    Landscape,
    /// A plot per cell with a box per run over its final test's
    /// evaluations, runs by seed (figs 9.4, 9.12).
    Solutions,
    /// Histograms of single robots' values in a posteriori evaluations
    /// (`[evaluation] robot-samples = true`), with the normal curve a
    /// one-sample test compares them with: of `iterations`' bests in the
    /// first run of each cell (fig 10.1), or, without `iterations`, of each
    /// cell's final test (a fixed controller in each condition).
    Distributions,
    /// Per cell, its first run's iterations: the believed best beside the a
    /// posteriori mean ± sd of single robots' values, and the distribution
    /// of every iteration's best as a 2-D histogram (figs 10.2, 10.3).
    Spread,
}

/// One figure of the thesis, for the report.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct ThesisValue {
    /// Where the thesis says it ("table 8.4", "figure 11.7").
    pub source: String,
    /// The cell it is about: a cell label, or a text every matching cell's
    /// label contains.
    #[serde(default)]
    pub cell: Option<String>,
    /// The measure: "truth" (final ground truth, the default), "rmse",
    /// "estimate", or a cross test's name.
    #[serde(default)]
    pub measure: Option<String>,
    /// The thesis' number, where it gives one.
    #[serde(default)]
    pub value: Option<f64>,
    /// What the thesis says, quoted.
    #[serde(default)]
    pub quote: String,
}

/// One simulated claim of the thesis and what our runs say of it: a row of
/// REPRODUCTION.md's opening table.
///
/// ```toml
/// [[claim]]
/// source = "table 8.4"
/// claim = "PSO learns obstacle avoidance with a fitness of 0.73 (CC, 4 robots)"
/// ours = "0.680 ± 0.06 (n 100)"
/// verdict = "partly"            # agree | partly | differs | untestable
/// explanation = "unexplained"   # required unless agree
/// ```
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Claim {
    /// Where the thesis makes it ("fig 7.10", "table 8.4", "section 5.3").
    pub source: String,
    /// The claim in a short sentence, the thesis' numbers quoted exactly.
    pub claim: String,
    /// Our number(s) with their n, as the study's section shows them.
    pub ours: String,
    pub verdict: Verdict,
    /// Why ours differs (`partly`, `differs`: the explanation, or
    /// "unexplained", with an untested hypothesis named as such), or what
    /// n would decide it (`untestable`); optional for `agree`.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub explanation: String,
}

/// How our result compares with a thesis claim.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// The thesis' direction and significance, or a number within our spread.
    Agree,
    /// The direction and not the size, or one of two conditions.
    Partly,
    /// The opposite direction, or a significantly different number.
    Differs,
    /// Our n cannot decide it ("not testable at this n").
    Untestable,
}

impl Verdict {
    pub const ALL: [Verdict; 4] = [Verdict::Agree, Verdict::Partly, Verdict::Differs, Verdict::Untestable];

    /// As the study file writes it.
    pub fn key(self) -> &'static str {
        match self {
            Verdict::Agree => "agree",
            Verdict::Partly => "partly",
            Verdict::Differs => "differs",
            Verdict::Untestable => "untestable",
        }
    }

    /// As the report's table shows it.
    pub fn shown(self) -> &'static str {
        match self {
            Verdict::Untestable => "not testable at this n",
            other => other.key(),
        }
    }
}

/// Why a study cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("cannot read study file {path}: {reason}")]
    Read { path: String, reason: String },
    #[error("study {origin} is not valid TOML for a study: {reason}")]
    Parse { origin: String, reason: String },
    #[error("study {origin}: give exactly one of base (a preset), base-file and base-function")]
    Base { origin: String },
    #[error("study {origin}: {reason}")]
    BaseExperiment { origin: String, reason: String },
    #[error("study {origin}: runs is {runs}, must be at least 1")]
    Runs { origin: String, runs: u32 },
    #[error("study {origin}: grid field `{field}` has no values")]
    EmptyAxis { origin: String, field: String },
    #[error("study {origin}: `{field}` = {value}: {reason}")]
    Override { origin: String, field: String, value: String, reason: String },
    #[error("study {origin}: `{field}` is not a field of the experiment (a table, or under a value)")]
    Path { origin: String, field: String },
    #[error("unknown study preset '{name}' (known: {known})")]
    UnknownPreset { name: String, known: String },
    #[error("study {origin}: plot {index} ({kind:?}) needs `{needs}`")]
    Plot { origin: String, index: usize, kind: PlotKind, needs: &'static str },
    #[error("study {origin}: a study of a benchmark function (base-function) cannot have {what}")]
    FunctionStudy { origin: String, what: &'static str },
    #[error("study {origin}: claim {index} ({at}) has {field} = \"{value}\": {reason}")]
    Claim { origin: String, index: usize, at: String, field: &'static str, value: String, reason: &'static str },
    #[error("study {origin}: variant `{variant}` has init-from = \"{from}\", which is not a variant listed before it")]
    InitFrom { origin: String, variant: String, from: String },
}

/// One condition of a study: its overrides and the experiment they make.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Position in the study's order (variants outer, grid axes in key
    /// order, last axis fastest).
    pub index: usize,
    /// "variant=pbest, robots=4, arena.evaluation-seconds=20".
    pub label: String,
    /// The variant's name, if the study has variants.
    pub variant: Option<String>,
    /// The grid point: (TOML path, value).
    pub point: Vec<(String, toml::Value)>,
    /// The experiment (or function run) of this cell, seed not yet set.
    pub subject: Subject,
    /// The cell whose runs this cell's runs start from (its variant's
    /// `init-from`), always an earlier one.
    pub from: Option<usize>,
}

impl Cell {
    /// The value of a grid field (or `variant`) in this cell, as text.
    pub fn value_of(&self, field: &str) -> Option<String> {
        if field == "variant" {
            return self.variant.clone();
        }
        self.point.iter().find(|(k, _)| k == field).map(|(_, v)| value_text(v))
    }

    /// A grid field's value as a number.
    pub fn number_of(&self, field: &str) -> Option<f64> {
        self.point.iter().find(|(k, _)| k == field).and_then(|(_, v)| match v {
            toml::Value::Integer(i) => Some(*i as f64),
            toml::Value::Float(f) => Some(*f),
            _ => None,
        })
    }
}

/// A loaded study: its file, where it came from, and its cells.
#[derive(Clone, Debug)]
pub struct Study {
    pub spec: StudySpec,
    /// Names the study in errors ("preset 'fig-5.2-te'", "file s.toml").
    pub origin: String,
    /// Where the study file is: files it names are relative to it.
    pub dir: PathBuf,
    /// The base experiment (or function run), before any override.
    pub base: Subject,
    pub cells: Vec<Cell>,
}

/// What a study's runs run: robots learning a controller (an experiment),
/// or an optimiser on a noisy benchmark function (chapter 10).
#[derive(Clone, Debug, PartialEq)]
pub enum Subject {
    Robots(Box<Experiment>),
    Function(FunctionRun),
}

impl Subject {
    pub fn experiment(&self) -> Option<&Experiment> {
        match self {
            Subject::Robots(e) => Some(e),
            Subject::Function(_) => None,
        }
    }

    pub fn function(&self) -> Option<&FunctionRun> {
        match self {
            Subject::Function(f) => Some(f),
            Subject::Robots(_) => None,
        }
    }

    /// Evaluations a run makes while learning (0 for set parameters).
    pub fn learning_evaluations(&self) -> u64 {
        match self {
            Subject::Robots(e) if e.learning.set_params().is_some() => 0,
            Subject::Robots(e) => e.budget().evaluations,
            Subject::Function(f) => f
                .evaluations
                .unwrap_or_else(|| agent::optim::budget::evaluations(&f.optimizer, f.optimizer.iterations())),
        }
    }
}

/// A value as a label shows it: strings without quotes.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

impl Study {
    /// Parses a study's TOML text; `dir` is where `base-file` is looked up.
    pub fn from_toml(text: &str, origin: &str, dir: &Path) -> Result<Study, StudyError> {
        let spec: StudySpec = toml::from_str(text)
            .map_err(|e| StudyError::Parse { origin: origin.to_string(), reason: e.to_string() })?;
        Self::from_spec(spec, origin, dir)
    }

    /// Reads a study file.
    pub fn from_file(path: &Path) -> Result<Study, StudyError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| StudyError::Read { path: path.display().to_string(), reason: e.to_string() })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, &format!("file {}", path.display()), dir)
    }

    /// A shipped study preset.
    pub fn preset(name: &str) -> Result<Study, StudyError> {
        let p = super::STUDIES.iter().find(|p| p.name == name).ok_or_else(|| StudyError::UnknownPreset {
            name: name.to_string(),
            known: super::STUDIES.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
        })?;
        Self::from_toml(p.text, &format!("preset '{name}'"), Path::new("."))
    }

    /// Checks a parsed study and expands its cells.
    pub fn from_spec(mut spec: StudySpec, origin: &str, dir: &Path) -> Result<Study, StudyError> {
        let o = || origin.to_string();
        let dir = match &spec.files_dir {
            Some(d) => d.clone(),
            None => std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf()),
        };
        spec.files_dir = Some(dir.clone());
        let dir = dir.as_path();
        if spec.runs == 0 {
            return Err(StudyError::Runs { origin: o(), runs: 0 });
        }
        let experiment = |r: Result<Experiment, engine::experiment::ExperimentError>| {
            r.map(|e| Subject::Robots(Box::new(e)))
                .map_err(|e| StudyError::BaseExperiment { origin: o(), reason: e.to_string() })
        };
        let base = match (&spec.base, &spec.base_file, &spec.base_function) {
            (Some(p), None, None) => experiment(Experiment::preset(p))?,
            (None, Some(f), None) => experiment(Experiment::from_file(&dir.join(f)))?,
            (None, None, Some(f)) => {
                f.prepare().map_err(|e| StudyError::BaseExperiment { origin: o(), reason: e.to_string() })?;
                Subject::Function(f.clone())
            }
            _ => return Err(StudyError::Base { origin: o() }),
        };
        let mut base_value = match &base {
            Subject::Robots(e) => toml::Value::try_from(e.as_ref()).expect("experiments are plain data"),
            Subject::Function(f) => toml::Value::try_from(f).expect("function runs are plain data"),
        };
        if let Some(ev) = &spec.evaluation {
            if matches!(base, Subject::Function(_)) {
                return Err(StudyError::FunctionStudy { origin: o(), what: "an [evaluation] section" });
            }
            set_path(&mut base_value, "evaluation", toml::Value::try_from(ev).expect("plain data"), origin)?;
        }
        if matches!(base, Subject::Function(_)) {
            if !spec.cross_tests.is_empty() {
                return Err(StudyError::FunctionStudy { origin: o(), what: "cross tests" });
            }
            if spec.variants.iter().any(|v| v.init_from.is_some()) {
                return Err(StudyError::FunctionStudy { origin: o(), what: "init-from" });
            }
            if spec.plots.iter().any(|p| {
                matches!(p.kind, PlotKind::Trajectories | PlotKind::Steps | PlotKind::Matrix | PlotKind::Landscape)
            }) {
                return Err(StudyError::FunctionStudy {
                    origin: o(),
                    what: "trajectories, steps, matrix or landscape plots",
                });
            }
        }
        check_claims(&spec.claims, origin)?;
        for (field, values) in &spec.grid {
            if values.is_empty() {
                return Err(StudyError::EmptyAxis { origin: o(), field: field.clone() });
            }
        }
        for (index, plot) in spec.plots.iter().enumerate() {
            if matches!(plot.kind, PlotKind::Sweep | PlotKind::Landscape) && plot.x.is_none() {
                return Err(StudyError::Plot { origin: o(), index, kind: plot.kind, needs: "x" });
            }
            if let Some(m) = &plot.measure
                && m != "truth"
                && !(plot.kind == PlotKind::Curves && (m == "estimate" || m == "global"))
                && !(matches!(plot.kind, PlotKind::Box | PlotKind::Sweep) && m == "learning")
                && !spec.cross_tests.iter().any(|t| &t.name == m)
            {
                return Err(StudyError::Plot {
                    origin: o(),
                    index,
                    kind: plot.kind,
                    needs: "a measure that is truth, learning (box and sweep) or a cross test's name",
                });
            }
            if plot.kind == PlotKind::Landscape && plot.y.is_none() {
                return Err(StudyError::Plot { origin: o(), index, kind: plot.kind, needs: "y" });
            }
        }
        let variants: Vec<Option<&Variant>> =
            if spec.variants.is_empty() { vec![None] } else { spec.variants.iter().map(Some).collect() };
        let axes: Vec<(&String, &Vec<toml::Value>)> = spec.grid.iter().collect();
        let points = product(&axes);
        let mut cells = Vec::with_capacity(variants.len() * points.len());
        for variant in &variants {
            for point in &points {
                let mut sets: Vec<(String, toml::Value)> = Vec::new();
                if let Some(v) = variant {
                    sets.extend(v.set.iter().map(|(k, v)| (k.clone(), v.clone())));
                }
                sets.extend(point.iter().cloned());
                let subject = match &base {
                    Subject::Robots(_) => {
                        Subject::Robots(Box::new(experiment_with_overrides(&base_value, &sets, origin, dir)?))
                    }
                    Subject::Function(_) => Subject::Function(make_function(&base_value, &sets, origin)?),
                };
                let mut parts: Vec<String> = Vec::new();
                if let Some(v) = variant {
                    parts.push(format!("variant={}", v.name));
                }
                parts.extend(point.iter().map(|(k, v)| format!("{k}={}", value_text(v))));
                let label = if parts.is_empty() { "all".to_string() } else { parts.join(", ") };
                let from = match variant.and_then(|v| v.init_from.as_ref().map(|f| (v, f))) {
                    None => None,
                    Some((v, f)) => {
                        // Variants are outer: the source variant's cell of
                        // the same point is `points.len()` cells per variant
                        // earlier, at the same offset.
                        let at = spec
                            .variants
                            .iter()
                            .position(|w| &w.name == f)
                            .filter(|&i| i < spec.variants.iter().position(|w| w.name == v.name).expect("listed"));
                        let Some(at) = at else {
                            return Err(StudyError::InitFrom { origin: o(), variant: v.name.clone(), from: f.clone() });
                        };
                        Some(at * points.len() + cells.len() % points.len())
                    }
                };
                cells.push(Cell {
                    index: cells.len(),
                    label,
                    variant: variant.map(|v| v.name.clone()),
                    point: point.clone(),
                    subject,
                    from,
                });
            }
        }
        // Cross tests must make valid experiments too.
        if let Some(exp) = cells.first().and_then(|c| c.subject.experiment()) {
            for t in &spec.cross_tests {
                cross_experiment(exp, t, origin, dir)?;
            }
        }
        Ok(Study { spec, origin: origin.to_string(), dir: dir.to_path_buf(), base, cells })
    }

    /// Every run of the study, in order: cell by cell, seed by seed.
    pub fn runs(&self) -> Vec<RunKey> {
        let mut out = Vec::with_capacity(self.cells.len() * self.spec.runs as usize);
        for cell in &self.cells {
            for r in 0..self.spec.runs as u64 {
                out.push(RunKey { cell: cell.index, seed: self.spec.seed + r });
            }
        }
        out
    }

    /// The run a run starts from (its cell's `from`, same seed).
    pub fn source(&self, key: RunKey) -> Option<RunKey> {
        self.cells[key.cell].from.map(|cell| RunKey { cell, seed: key.seed })
    }

    /// Whether some cell's runs start from this cell's (so its records
    /// keep their final particles).
    pub fn is_source(&self, cell: usize) -> bool {
        self.cells.iter().any(|c| c.from == Some(cell))
    }

    /// The experiment of one run of a robot study (a function study has
    /// none: see [`Subject`]; the study refuses everything that would ask).
    pub fn experiment(&self, key: RunKey) -> Experiment {
        let mut exp = self.cells[key.cell].subject.experiment().expect("a robot study's cell").clone();
        exp.seed = key.seed;
        exp
    }

    /// The experiment a cross test evaluates a run's final best in.
    pub fn cross_experiment(&self, key: RunKey, test: &CrossTest) -> Result<Experiment, StudyError> {
        cross_experiment(&self.experiment(key), test, &self.origin, &self.dir)
    }
}

/// A claim says where, what and ours; a verdict other than `agree` says why
/// (or what n would decide it).
fn check_claims(claims: &[Claim], origin: &str) -> Result<(), StudyError> {
    for (index, c) in claims.iter().enumerate() {
        let refuse = |field: &'static str, value: &str, reason: &'static str| StudyError::Claim {
            origin: origin.to_string(),
            index,
            at: c.source.clone(),
            field,
            value: value.to_string(),
            reason,
        };
        for (field, value) in [("source", &c.source), ("claim", &c.claim), ("ours", &c.ours)] {
            if value.trim().is_empty() {
                return Err(refuse(field, value, "a claim needs it"));
            }
        }
        if c.verdict != Verdict::Agree && c.explanation.trim().is_empty() {
            return Err(refuse(
                "explanation",
                &c.explanation,
                match c.verdict {
                    Verdict::Untestable => "verdict untestable needs the n that would decide it, or why none does",
                    _ => "a difference needs its explanation, or \"unexplained\"",
                },
            ));
        }
    }
    Ok(())
}

/// One run of a study: which cell, which seed.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunKey {
    pub cell: usize,
    pub seed: u64,
}

fn cross_experiment(exp: &Experiment, test: &CrossTest, origin: &str, dir: &Path) -> Result<Experiment, StudyError> {
    let value = toml::Value::try_from(exp).expect("experiments are plain data");
    let sets: Vec<(String, toml::Value)> = test.set.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    let mut e = experiment_with_overrides(&value, &sets, origin, dir)?;
    if let Some(n) = test.evaluations {
        e.evaluation.final_evaluations = n;
    }
    Ok(e)
}

/// The function run `sets` make of `base` (see [`experiment_with_overrides`]).
fn make_function(base: &toml::Value, sets: &[(String, toml::Value)], origin: &str) -> Result<FunctionRun, StudyError> {
    apply_overrides(base, sets, origin, |value, _| {
        let f: FunctionRun = value.try_into().map_err(|e: toml::de::Error| e.message().trim().to_string())?;
        f.prepare().map_err(|e| e.to_string())?;
        Ok(f)
    })
}

/// The experiment `sets` make of `base`. A refusal names the override at
/// fault (the first that fails on its own), with its value.
fn experiment_with_overrides(
    base: &toml::Value,
    sets: &[(String, toml::Value)],
    origin: &str,
    dir: &Path,
) -> Result<Experiment, StudyError> {
    apply_overrides(base, sets, origin, |value, sets| {
        let mut exp: Experiment = value.try_into().map_err(|e: toml::de::Error| e.message().trim().to_string())?;
        // An arena file is read relative to the study file.
        exp.read_files(dir).map_err(|e| e.to_string())?;
        // The one override with a consequence elsewhere: the flock is the robots.
        if let Some((_, v)) = sets.iter().find(|(k, _)| k == "robots")
            && let Some(r) = v.as_integer()
        {
            exp.set_robots(r.max(0) as usize);
        }
        exp.validate().map_err(|e| e.to_string())?;
        Ok(exp)
    })
}

/// What `sets` make of `base` through `build` (the value with the
/// overrides applied, and the overrides). A refusal names the override at
/// fault (the first that fails on its own), with its value.
fn apply_overrides<T>(
    base: &toml::Value,
    sets: &[(String, toml::Value)],
    origin: &str,
    build: impl Fn(toml::Value, &[(String, toml::Value)]) -> Result<T, String>,
) -> Result<T, StudyError> {
    let parse = |sets: &[(String, toml::Value)]| -> Result<T, String> {
        let mut value = base.clone();
        for (field, v) in sets {
            set_path(&mut value, field, v.clone(), origin).map_err(|e| e.to_string())?;
        }
        build(value, sets)
    };
    for (field, v) in sets {
        set_path(&mut base.clone(), field, v.clone(), origin)?;
    }
    parse(sets).map_err(|reason| {
        let (field, value, reason) =
            match sets.iter().find_map(|s| parse(std::slice::from_ref(s)).err().map(|r| (s, r))) {
                Some(((k, v), r)) => (k.clone(), v.to_string(), r),
                None => (
                    sets.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>().join(" with "),
                    sets.iter().map(|(_, v)| v.to_string()).collect::<Vec<_>>().join(" with "),
                    reason,
                ),
            };
        StudyError::Override { origin: origin.to_string(), field, value, reason }
    })
}

/// Sets the value at a dotted TOML path, creating tables on the way (an
/// unknown field or a wrong type is found when the experiment is parsed).
/// A numeric part indexes an array, which grows with zeros as needed:
/// `learning.params.1` is the second parameter (figure 7.14's grids).
fn set_path(root: &mut toml::Value, path: &str, value: toml::Value, origin: &str) -> Result<(), StudyError> {
    let bad = || StudyError::Path { origin: origin.to_string(), field: path.to_string() };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad());
    }
    let mut at = root;
    for (i, part) in parts.iter().enumerate() {
        let last = i == parts.len() - 1;
        let next_is_index = !last && parts[i + 1].parse::<usize>().is_ok();
        let fresh =
            || if next_is_index { toml::Value::Array(Vec::new()) } else { toml::Value::Table(toml::map::Map::new()) };
        if let Ok(index) = part.parse::<usize>() {
            let array = at.as_array_mut().ok_or_else(bad)?;
            if index > 4096 {
                return Err(bad());
            }
            while array.len() <= index {
                array.push(if last { toml::Value::Float(0.0) } else { fresh() });
            }
            if last {
                array[index] = value;
                return Ok(());
            }
            at = &mut array[index];
        } else {
            let table = at.as_table_mut().ok_or_else(bad)?;
            if last {
                table.insert(part.to_string(), value);
                return Ok(());
            }
            at = table.entry(part.to_string()).or_insert_with(fresh);
        }
    }
    Ok(())
}

/// The cartesian product of the axes, last axis fastest.
fn product(axes: &[(&String, &Vec<toml::Value>)]) -> Vec<Vec<(String, toml::Value)>> {
    let mut out: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
    for (field, values) in axes {
        let mut next = Vec::with_capacity(out.len() * values.len());
        for prefix in &out {
            for v in values.iter() {
                let mut p = prefix.clone();
                p.push(((*field).clone(), v.clone()));
                next.push(p);
            }
        }
        out = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn study(text: &str) -> Result<Study, StudyError> {
        Study::from_toml(text, "test", Path::new("."))
    }

    #[test]
    fn a_grid_is_every_combination_in_order() {
        let s = study(
            r#"
name = "s"
base = "quick"
runs = 3
seed = 10
[grid]
robots = [1, 2]
"arena.evaluation-seconds" = [5.0, 10.0, 20.0]
"#,
        )
        .unwrap();
        assert_eq!(s.cells.len(), 6);
        // Keys in order: "arena.evaluation-seconds" < "robots"; last fastest.
        assert_eq!(s.cells[0].label, "arena.evaluation-seconds=5.0, robots=1");
        assert_eq!(s.cells[1].label, "arena.evaluation-seconds=5.0, robots=2");
        assert_eq!(s.cells[5].label, "arena.evaluation-seconds=20.0, robots=2");
        assert_eq!(s.cells[5].subject.experiment().unwrap().robots, 2);
        assert_eq!(s.cells[5].subject.experiment().unwrap().arena.evaluation_seconds, 20.0);
        assert_eq!(
            s.cells[1].subject.experiment().unwrap().learning.metric_config.flock_size,
            2,
            "the flock is the robots"
        );
        let runs = s.runs();
        assert_eq!(runs.len(), 18);
        assert_eq!(runs[0], RunKey { cell: 0, seed: 10 });
        assert_eq!(runs[17], RunKey { cell: 5, seed: 12 });
        assert_eq!(s.experiment(runs[4]).seed, 11);
        assert_eq!(s.cells[2].number_of("arena.evaluation-seconds"), Some(10.0));
    }

    #[test]
    fn variants_cross_the_grid() {
        let s = study(
            r#"
name = "s"
base = "quick"
[[variant]]
name = "pbest"
set = { "learning.optimizer.algorithm.kind" = "pbest" }
[[variant]]
name = "std"
set = { "learning.optimizer.algorithm.kind" = "std" }
[grid]
robots = [1, 4]
"#,
        )
        .unwrap();
        assert_eq!(s.cells.len(), 4);
        assert_eq!(s.cells[2].label, "variant=std, robots=1");
        assert_eq!(s.cells[2].value_of("variant").as_deref(), Some("std"));
        assert_eq!(s.cells[2].subject.experiment().unwrap().learning.optimizer.algorithm.kind().to_string(), "std");
        assert_eq!(s.spec.runs, 20, "the default");
    }

    #[test]
    fn a_numeric_part_indexes_an_array() {
        let s = study(
            r#"
name = "s"
base = "quick"
[grid]
"learning.controller" = ["brait2a"]
"learning.params.0" = [-1.0, 1.0]
"learning.params.1" = [0.5]
"#,
        )
        .unwrap();
        assert_eq!(s.cells.len(), 2);
        assert_eq!(s.cells[1].subject.experiment().unwrap().learning.params, Some(vec![1.0, 0.5]));
        assert_eq!(s.cells[1].number_of("learning.params.0"), Some(1.0));
    }

    #[test]
    fn no_grid_is_one_cell() {
        let s = study("name = \"s\"\nbase = \"quick\"\nruns = 2\n").unwrap();
        assert_eq!(s.cells.len(), 1);
        assert_eq!(s.cells[0].label, "all");
        assert_eq!(s.cells[0].subject.experiment(), Some(&Experiment::preset("quick").unwrap()));
    }

    #[test]
    fn errors_name_the_study_field_and_value() {
        let err = study("name = \"s\"\nbase = \"quick\"\n[grid]\n\"arena.speed\" = [3]\n").unwrap_err().to_string();
        assert!(
            err.contains("test") && err.contains("arena.speed") && err.contains('3') && err.contains("speed"),
            "{err}"
        );
        let err = study("name = \"s\"\nbase = \"quick\"\n[grid]\nrobots = [\"four\"]\n").unwrap_err().to_string();
        assert!(err.contains("robots") && err.contains("four"), "{err}");
        let err = study("name = \"s\"\nbase = \"quick\"\n[grid]\nrobots = [0]\n").unwrap_err().to_string();
        assert!(err.contains("robots is 0"), "{err}");
        let err = study("name = \"s\"\nbase = \"quick\"\n[grid]\nrobots = []\n").unwrap_err().to_string();
        assert!(err.contains("no values"), "{err}");
        let err = study("name = \"s\"\nbase = \"quick\"\nrunz = 3\n").unwrap_err().to_string();
        assert!(err.contains("runz"), "{err}");
        let err = study("name = \"s\"\nbase = \"nope\"\n").unwrap_err().to_string();
        assert!(err.contains("nope"), "{err}");
        let err = study("name = \"s\"\n").unwrap_err().to_string();
        assert!(err.contains("base"), "{err}");
        let err = study("name = \"s\"\nbase = \"quick\"\n[grid]\n\"robots.x\" = [1]\n").unwrap_err().to_string();
        assert!(err.contains("robots.x"), "{err}");
        let err = study("name = \"s\"\nbase = \"quick\"\n[[cross-test]]\nname = \"c\"\nset = { \"arena.environment\" = \"mars\" }\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("arena.environment") && err.contains("mars"), "{err}");
        let err = study("name = \"s\"\nbase = \"quick\"\n[[plot]]\nkind = \"sweep\"\n").unwrap_err().to_string();
        assert!(err.contains("needs `x`"), "{err}");
    }

    const CLAIM: &str =
        "name = \"s\"\nbase = \"quick\"\n[[claim]]\nsource = \"table 8.4\"\nclaim = \"c\"\nours = \"0.68 (n 100)\"\n";

    #[test]
    fn a_claim_parses_with_its_verdict() {
        let s = study(&format!("{CLAIM}verdict = \"differs\"\nexplanation = \"unexplained\"\n")).unwrap();
        assert_eq!(s.spec.claims.len(), 1);
        assert_eq!(s.spec.claims[0].verdict, Verdict::Differs);
        assert_eq!(s.spec.claims[0].explanation, "unexplained");
        let s = study(&format!("{CLAIM}verdict = \"untestable\"\nexplanation = \"n 20 would\"\n")).unwrap();
        assert_eq!(s.spec.claims[0].verdict.shown(), "not testable at this n");
        let s = study(&format!("{CLAIM}verdict = \"agree\"\n")).unwrap();
        assert_eq!(s.spec.claims[0].explanation, "", "agree needs no explanation");
    }

    #[test]
    fn a_difference_without_its_explanation_is_refused() {
        for verdict in ["differs", "partly", "untestable"] {
            let err = study(&format!("{CLAIM}verdict = \"{verdict}\"\n")).unwrap_err();
            assert!(matches!(err, StudyError::Claim { field: "explanation", .. }), "{verdict}: {err}");
            let err = err.to_string();
            assert!(
                err.contains("study test") && err.contains("table 8.4") && err.contains("explanation = \"\""),
                "{err}"
            );
            let err = study(&format!("{CLAIM}verdict = \"{verdict}\"\nexplanation = \"  \"\n")).unwrap_err();
            assert!(matches!(err, StudyError::Claim { field: "explanation", .. }), "{verdict}: {err}");
        }
        let err = study("name = \"s\"\nbase = \"quick\"\n[[claim]]\nsource = \"fig 7.10\"\nclaim = \"c\"\nours = \"\"\nverdict = \"agree\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("fig 7.10") && err.contains("ours = \"\""), "{err}");
    }

    #[test]
    fn an_unknown_verdict_is_refused() {
        let err = study(&format!("{CLAIM}verdict = \"maybe\"\n")).unwrap_err();
        assert!(matches!(err, StudyError::Parse { .. }), "{err}");
        let err = err.to_string();
        assert!(err.contains("test") && err.contains("verdict") && err.contains("maybe"), "{err}");
        let err = study(&format!("{CLAIM}verdict = \"agree\"\nwhy = \"x\"\n")).unwrap_err().to_string();
        assert!(err.contains("why"), "{err}");
    }
}
