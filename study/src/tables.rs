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
            CellSummary {
                cell: cell.index,
                label: cell.label.clone(),
                n: mine.len(),
                truth: SampleSummary::of(&truths),
                estimate: SampleSummary::of(&estimates),
                rmse: rmse_over_runs(&pairs),
                cross,
                learning: SampleSummary::of(&learning),
                wall: SampleSummary::of(&wall),
            }
        })
        .collect()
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
