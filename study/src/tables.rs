//! A study's tables: `runs.csv` (a row per run), `curves.csv` (a row per
//! run and iteration) and `summary.csv` (a row per cell), and the per-cell
//! statistics the plots and the report share ([`CellSummary`]).

use std::collections::BTreeMap;

use super::{RunRecord, Study};
use crate::statistics::SampleSummary;
use engine::evaluate::rmse_over_runs;

/// What the runs of one cell show.
#[derive(Clone, Debug, PartialEq)]
pub struct CellSummary {
    pub cell: usize,
    pub label: String,
    /// Runs finished.
    pub n: usize,
    /// The final bests' ground truth (the a posteriori mean of each run).
    pub truth: Option<SampleSummary>,
    /// The final estimates.
    pub estimate: Option<SampleSummary>,
    /// Equation 12.1 over the cell's runs.
    pub rmse: Option<f64>,
    /// Each cross test's means over runs, by name.
    pub cross: BTreeMap<String, SampleSummary>,
    /// The Q-learners' final performance while learning (measure
    /// `learning`, `RunRecord::learning`).
    pub learning: Option<SampleSummary>,
    /// The same measure robot by robot, every robot of every run
    /// (`RunRecord::learning_robots`: section 8.2.2's "final performance
    /// of each robot").
    pub learning_robots: Option<SampleSummary>,
    /// The spread of single episodes' rewards over the evaluation
    /// episodes: at each, the sd over the cell's runs of the episode's mean
    /// reward (what the bands of figures 8.6 and 8.7 show), averaged over
    /// the episodes. `None` below two runs or without Q-learning.
    pub learning_episode_sd: Option<f64>,
    /// Wall seconds per run.
    pub wall: Option<SampleSummary>,
}

/// The summary of every cell of `study` from `records` (cells without a
/// finished run have n = 0).
pub fn summarise(study: &Study, records: &[RunRecord]) -> Vec<CellSummary> {
    study
        .cells
        .iter()
        .map(|cell| {
            let mine: Vec<&RunRecord> = records.iter().filter(|r| r.key.cell == cell.index).collect();
            let truths: Vec<f64> = mine.iter().filter_map(|r| r.truth()).collect();
            let estimates: Vec<f64> = mine.iter().filter_map(|r| r.final_estimate).collect();
            let pairs: Vec<(f64, f64)> = mine.iter().filter_map(|r| Some((r.final_estimate?, r.truth()?))).collect();
            let mut cross = BTreeMap::new();
            for t in &study.spec.cross_tests {
                let values: Vec<f64> =
                    mine.iter().filter_map(|r| r.cross.iter().find(|c| c.name == t.name).map(|c| c.mean)).collect();
                if let Some(d) = SampleSummary::of(&values) {
                    cross.insert(t.name.clone(), d);
                }
            }
            let wall: Vec<f64> = mine.iter().map(|r| r.wall_seconds).collect();
            let learning: Vec<f64> = mine.iter().filter_map(|r| r.learning).collect();
            let robots: Vec<f64> = mine.iter().flat_map(|r| r.learning_robots.iter().copied()).collect();
            CellSummary {
                cell: cell.index,
                label: cell.label.clone(),
                n: mine.len(),
                truth: SampleSummary::of(&truths),
                estimate: SampleSummary::of(&estimates),
                rmse: rmse_over_runs(&pairs),
                cross,
                learning: SampleSummary::of(&learning),
                learning_robots: SampleSummary::of(&robots),
                learning_episode_sd: episode_sd(study, &mine),
                wall: SampleSummary::of(&wall),
            }
        })
        .collect()
}

/// [`CellSummary::learning_episode_sd`] of one cell's `runs`: episode t of
/// every run's evaluation episodes (`super::learning_span`) side by side.
fn episode_sd(study: &Study, runs: &[&RunRecord]) -> Option<f64> {
    let mut by_episode: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for r in runs {
        let cell = study.cells[r.key.cell].subject.experiment();
        let Some(span) = cell.and_then(|exp| super::learning_span(exp, r.curve.len())) else { continue };
        for t in span {
            by_episode.entry(t).or_default().push(r.curve[t].estimate);
        }
    }
    let sds: Vec<f64> =
        by_episode.values().filter(|v| v.len() > 1).filter_map(|v| SampleSummary::of(v).map(|d| d.sd)).collect();
    SampleSummary::of(&sds).map(|d| d.mean)
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

/// The grid's fields, in the cells' order, and `variant` first if any.
fn axes(study: &Study) -> Vec<String> {
    let mut out = Vec::new();
    if !study.spec.variants.is_empty() {
        out.push("variant".to_string());
    }
    out.extend(study.spec.grid.keys().cloned());
    out
}

/// `runs.csv`: a row per run.
pub fn runs_csv(study: &Study, records: &[RunRecord]) -> String {
    let axes = axes(study);
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = vec!["cell".into(), "label".into()];
    header.extend(axes.iter().cloned());
    header.extend(
        [
            "seed",
            "iterations",
            "evaluations",
            "final_estimate",
            "final_samples",
            "truth_mean",
            "truth_sd",
            "truth_evaluations",
            "truth_samples",
            "iteration_rmse",
            "wall_seconds",
            "simulated_hours",
            "learning",
        ]
        .map(String::from),
    );
    for t in &study.spec.cross_tests {
        header.push(format!("cross_{}_mean", t.name));
        header.push(format!("cross_{}_sd", t.name));
    }
    w.write_record(&header).expect("in memory");
    for r in records {
        let cell = &study.cells[r.key.cell];
        let mut row: Vec<String> = vec![r.key.cell.to_string(), r.label.clone()];
        row.extend(axes.iter().map(|a| cell.value_of(a).unwrap_or_default()));
        let truth = r.final_truth.as_ref();
        let measured: Vec<(f64, f64)> = r.curve.iter().filter_map(|p| Some((p.estimate, p.truth_mean?))).collect();
        row.extend([
            r.key.seed.to_string(),
            r.iterations.to_string(),
            r.evaluations.to_string(),
            opt(r.final_estimate),
            r.final_samples.to_string(),
            opt(truth.map(|t| t.mean())),
            opt(truth.map(|t| t.std_dev())),
            truth.map(|t| t.samples.len().to_string()).unwrap_or_default(),
            truth
                .map(|t| t.samples.iter().map(|s| format!("{s:.6}")).collect::<Vec<_>>().join(";"))
                .unwrap_or_default(),
            opt(rmse_over_runs(&measured)),
            format!("{:.3}", r.wall_seconds),
            format!("{:.4}", r.simulated_seconds / 3600.0),
            opt(r.learning),
        ]);
        for t in &study.spec.cross_tests {
            let c = r.cross.iter().find(|c| c.name == t.name);
            row.push(opt(c.map(|c| c.mean)));
            row.push(opt(c.map(|c| c.sd)));
        }
        w.write_record(&row).expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
}

/// `curves.csv`: a row per run and iteration.
pub fn curves_csv(records: &[RunRecord]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "cell",
        "label",
        "seed",
        "iteration",
        "evaluations",
        "estimate",
        "samples",
        "truth_mean",
        "truth_sd",
    ])
    .expect("in memory");
    for r in records {
        for p in &r.curve {
            w.write_record([
                r.key.cell.to_string(),
                r.label.clone(),
                r.key.seed.to_string(),
                p.iteration.to_string(),
                p.evaluations.to_string(),
                format!("{}", p.estimate),
                p.samples.to_string(),
                opt(p.truth_mean),
                opt(p.truth_sd),
            ])
            .expect("in memory");
        }
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
}

/// `summary.csv`: a row per cell.
pub fn summary_csv(study: &Study, summaries: &[CellSummary]) -> String {
    let axes = axes(study);
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = vec!["cell".into(), "label".into()];
    header.extend(axes.iter().cloned());
    header.extend(
        [
            "n",
            "truth_mean",
            "truth_sd",
            "truth_median",
            "truth_q1",
            "truth_q3",
            "truth_min",
            "truth_max",
            "estimate_mean",
            "estimate_sd",
            "rmse",
            "wall_seconds_mean",
            "learning_mean",
            "learning_sd",
            "learning_robot_sd",
            "learning_episode_sd",
        ]
        .map(String::from),
    );
    for t in &study.spec.cross_tests {
        header.push(format!("cross_{}_mean", t.name));
        header.push(format!("cross_{}_sd", t.name));
    }
    w.write_record(&header).expect("in memory");
    for s in summaries {
        let cell = &study.cells[s.cell];
        let mut row: Vec<String> = vec![s.cell.to_string(), s.label.clone()];
        row.extend(axes.iter().map(|a| cell.value_of(a).unwrap_or_default()));
        let t = s.truth.as_ref();
        row.extend([
            s.n.to_string(),
            opt(t.map(|d| d.mean)),
            opt(t.map(|d| d.sd)),
            opt(t.map(|d| d.median)),
            opt(t.map(|d| d.q1)),
            opt(t.map(|d| d.q3)),
            opt(t.map(|d| d.min)),
            opt(t.map(|d| d.max)),
            opt(s.estimate.map(|d| d.mean)),
            opt(s.estimate.map(|d| d.sd)),
            opt(s.rmse),
            opt(s.wall.map(|d| d.mean)),
            opt(s.learning.map(|d| d.mean)),
            opt(s.learning.map(|d| d.sd)),
            opt(s.learning_robots.map(|d| d.sd)),
            opt(s.learning_episode_sd),
        ]);
        for c in &study.spec.cross_tests {
            let d = s.cross.get(&c.name);
            row.push(opt(d.map(|d| d.mean)));
            row.push(opt(d.map(|d| d.sd)));
        }
        w.write_record(&row).expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
}

/// Writes the three tables into the study directory.
pub fn write_all(dir: &super::StudyDir, study: &Study, records: &[RunRecord]) -> std::io::Result<Vec<CellSummary>> {
    let summaries = summarise(study, records);
    engine::rundir::write_atomic(&dir.path().join("runs.csv"), runs_csv(study, records).as_bytes())?;
    engine::rundir::write_atomic(&dir.path().join("curves.csv"), curves_csv(records).as_bytes())?;
    engine::rundir::write_atomic(&dir.path().join("summary.csv"), summary_csv(study, &summaries).as_bytes())?;
    Ok(summaries)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CurvePoint, RunKey};

    /// A Q-table run of 10 episodes (its evaluation episodes: the last 2)
    /// whose episode t has mean reward `rewards(t)`.
    fn q_run(cell: usize, seed: u64, rewards: impl Fn(usize) -> f64, robots: Vec<f64>) -> RunRecord {
        let curve = (0..10)
            .map(|t| CurvePoint {
                iteration: t as u32,
                evaluations: t as u64 + 1,
                estimate: rewards(t),
                samples: 1,
                truth_mean: None,
                truth_sd: None,
                global: None,
            })
            .collect();
        RunRecord {
            key: RunKey { cell, seed },
            label: String::new(),
            iterations: 10,
            evaluations: 10,
            simulated_seconds: 200.0,
            wall_seconds: 1.0,
            final_estimate: None,
            final_samples: 0,
            final_truth: None,
            best_params: Vec::new(),
            lineup: None,
            curve,
            cross: Vec::new(),
            learning: Some((rewards(8) + rewards(9)) / 2.0),
            learning_robots: robots,
            first_iteration: 0,
            distributions: Vec::new(),
            pool: None,
        }
    }

    #[test]
    fn a_q_learning_cell_has_its_spreads_by_run_robot_and_episode() {
        let study = Study::from_toml(
            "name = \"q\"\nbase = \"table-8.4-q-table\"\nruns = 2\nseed = 1\n[grid]\nrobots = [4]\n",
            "test",
            std::path::Path::new("."),
        )
        .unwrap();
        // Two runs: episodes 8 and 9 are 0.2 and 0.6 in the first, 0.4 and
        // 0.4 in the second (earlier episodes, 0.9, are not evaluation ones).
        let a = q_run(
            0,
            1,
            |t| match t {
                8 => 0.2,
                9 => 0.6,
                _ => 0.9,
            },
            vec![0.1, 0.3, 0.5, 0.7],
        );
        let b = q_run(0, 2, |t| if t < 8 { 0.9 } else { 0.4 }, vec![0.4, 0.4, 0.4, 0.4]);
        let s = &summarise(&study, &[a, b])[0];
        // Over runs: both runs' measure is 0.4, so no spread at all.
        let runs = s.learning.unwrap();
        assert_eq!((runs.n, runs.mean, runs.sd), (2, 0.4, 0.0));
        // Over robots: eight values, sd of (0.1, 0.3, 0.5, 0.7, 0.4 x 4).
        let robots = s.learning_robots.unwrap();
        let m = 3.2 / 8.0;
        let var = [0.1f64, 0.3, 0.5, 0.7, 0.4, 0.4, 0.4, 0.4].iter().map(|x| (x - m).powi(2)).sum::<f64>() / 7.0;
        assert_eq!(robots.n, 8);
        assert!((robots.sd - var.sqrt()).abs() < 1e-12, "{robots:?}");
        // Episode by episode: sd(0.2, 0.4) = sd(0.6, 0.4) = 0.1414.
        let sd = s.learning_episode_sd.unwrap();
        assert!((sd - 0.02f64.sqrt()).abs() < 1e-12, "{sd}");
        // A single run has no spread over runs per episode.
        let one = q_run(0, 1, |_| 0.5, vec![0.5]);
        assert_eq!(summarise(&study, &[one])[0].learning_episode_sd, None);
    }
}
