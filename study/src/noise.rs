//! The noise of one evaluation (section 10.1.1): the distributions of a
//! solution's fitness over many a posteriori evaluations, one sample per
//! robot and evaluation (`[evaluation] robot-samples = true`), their
//! spread, and the one-sample Kolmogorov-Smirnov test of normality the
//! thesis applies to each (figure 10.1).
//!
//! A study's records carry the samples in two places: each learning run's
//! ground truth of its iterations' bests (`RunRecord::distributions`, with
//! `ground-truth-every`: figures 10.1 to 10.3), and a fixed controller's
//! final test (`final_truth.robot_samples`: the decomposition of the
//! variance, one cell per source of noise switched off). The report gets a
//! table of each ([`write`]) and the plots `distributions` and `spread`
//! ([`draw`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::spec::{PlotKind, PlotSpec, ThesisValue};
use super::{RunRecord, Study};
use crate::figures::table_label;
use crate::statistics::{KolmogorovSmirnov, ks_one_sample_normal};

/// The thesis measures of the spread of a cell's distributions, which the
/// report puts beside ours here rather than in its table of final truths:
/// the smallest, largest and mean per-robot sd over the cell's
/// distributions (section 10.1.1: "ranges from 0.039 to 0.226, averaging
/// 0.099 over all tested distributions").
pub const MEASURES: [&str; 3] = ["robot-sd-min", "robot-sd-max", "robot-sd-mean"];

/// Whether `t` is about the spread of the distributions ([`MEASURES`]).
pub fn is_noise_measure(t: &ThesisValue) -> bool {
    t.measure.as_deref().is_some_and(|m| MEASURES.contains(&m))
}

/// The spread of one distribution of a posteriori evaluations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// Evaluations (rounds).
    pub evaluations: usize,
    /// Robots scored in each.
    pub robots: usize,
    /// Mean of the single robots' values.
    pub mean: f64,
    /// Sd of the single robots' values about each robot's own mean,
    /// sqrt(sum_r sum_e (x_er - m_r)^2 / (R (E - 1))): the noise of one
    /// sample as an optimiser sees it. With the robots' start poses drawn
    /// anew it is the plain sd of all values (the robots are exchangeable);
    /// with fixed poses it leaves out what tells one fixed start from another.
    pub sd: f64,
    /// Sd of the evaluations' values, each the mean of its robots' (what
    /// `final-evaluations` reports).
    pub team_sd: f64,
    /// One-sample KS test of normality of all the single robots' values
    /// (the robots of one evaluation share its layout, so they are not
    /// quite independent draws).
    pub ks: KolmogorovSmirnov,
}

fn sd(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return 0.0;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
}

/// The spread of `robot_samples`, evaluation-major with `robots` values
/// per evaluation (`Evaluated::robot_samples`); `None` when there is not
/// one whole evaluation.
pub fn spread(robot_samples: &[f64], robots: usize) -> Option<Spread> {
    let robots = robots.max(1);
    let evaluations = robot_samples.len() / robots;
    if evaluations == 0 {
        return None;
    }
    let samples = &robot_samples[..evaluations * robots];
    let team: Vec<f64> = samples.chunks(robots).map(|c| c.iter().sum::<f64>() / robots as f64).collect();
    let within = if evaluations > 1 {
        let squares: f64 = (0..robots)
            .map(|r| {
                let own: Vec<f64> = samples.chunks(robots).map(|c| c[r]).collect();
                sd(&own).powi(2) * (evaluations - 1) as f64
            })
            .sum();
        (squares / (robots * (evaluations - 1)) as f64).sqrt()
    } else {
        0.0
    };
    Some(Spread {
        evaluations,
        robots,
        mean: samples.iter().sum::<f64>() / samples.len() as f64,
        sd: within,
        team_sd: sd(&team),
        ks: ks_one_sample_normal(samples),
    })
}

/// One distribution of a study: a run's iteration's best, or a run's final
/// test.
#[derive(Clone, Debug)]
pub struct Distribution<'a> {
    pub record: &'a RunRecord,
    /// The iteration as the thesis counts them (from 1); `None` for the
    /// final test.
    pub iteration: Option<u32>,
    /// What the algorithm believed of the iteration's best.
    pub estimate: Option<f64>,
    pub samples: &'a [f64],
    pub spread: Spread,
}

fn robots_of(study: &Study, record: &RunRecord) -> usize {
    let exp = study.experiment(record.key);
    exp.learning.learning_robots(exp.robots)
}

/// Every distribution the records hold: the iterations' (when there are
/// any), else the final tests'.
pub fn distributions<'a>(study: &Study, records: &'a [RunRecord]) -> Vec<Distribution<'a>> {
    let mut out = Vec::new();
    for r in records {
        // A run without any robot's samples (a benchmark function's run
        // has no robots at all) holds no distribution.
        if r.distributions.is_empty() && r.final_truth.as_ref().is_none_or(|t| t.robot_samples.is_empty()) {
            continue;
        }
        let robots = robots_of(study, r);
        if r.distributions.is_empty() {
            if let Some(t) = &r.final_truth
                && let Some(spread) = spread(&t.robot_samples, robots)
            {
                out.push(Distribution {
                    record: r,
                    iteration: None,
                    estimate: r.final_estimate,
                    samples: &t.robot_samples,
                    spread,
                });
            }
            continue;
        }
        for t in &r.distributions {
            if let Some(spread) = spread(&t.robot_samples, robots) {
                out.push(Distribution {
                    record: r,
                    iteration: Some(r.first_iteration + t.iteration + 1),
                    estimate: Some(t.estimate),
                    samples: &t.robot_samples,
                    spread,
                });
            }
        }
    }
    out
}

fn f3(v: f64) -> String {
    format!("{v:.3}")
}

fn p_text(p: f64) -> String {
    if p < 1e-6 { "< 1e-6".into() } else { format!("{p:.2e}") }
}

/// The per-robot sd over a cell's distributions: (min, max, mean).
fn sd_range(ds: &[&Distribution]) -> Option<(f64, f64, f64)> {
    if ds.is_empty() {
        return None;
    }
    let sds: Vec<f64> = ds.iter().map(|d| d.spread.sd).collect();
    let min = sds.iter().copied().fold(f64::INFINITY, f64::min);
    let max = sds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some((min, max, sds.iter().sum::<f64>() / sds.len() as f64))
}

/// The report's tables of the study's distributions (nothing when its
/// records hold no robot's samples): per cell, the spread of its
/// iterations' distributions beside the thesis' [`MEASURES`] and the KS
/// tests; or, for fixed controllers, each cell's spread and what it
/// removes from the cell "all on" of its group (the variance
/// decomposition).
pub fn write(out: &mut String, study: &Study, records: &[RunRecord]) {
    let all = distributions(study, records);
    if all.is_empty() {
        return;
    }
    let of_cell = |cell: usize| -> Vec<&Distribution> { all.iter().filter(|d| d.record.key.cell == cell).collect() };
    let learning = all.iter().any(|d| d.iteration.is_some());
    if learning {
        let _ = writeln!(
            out,
            "Distributions of single robots' values (one sample = one robot's fitness in one a posteriori \
             evaluation; the KS test is of all of them):\n"
        );
        let _ = writeln!(
            out,
            "| cell | runs | distributions | evaluations each | per-robot sd: min, max, mean | sd of the robots' \
             mean: mean | KS rejects normality at p < 0.05 | median KS p |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
        for c in &study.cells {
            let ds = of_cell(c.index);
            let Some((lo, hi, mean)) = sd_range(&ds) else { continue };
            let runs: std::collections::BTreeSet<u64> = ds.iter().map(|d| d.record.key.seed).collect();
            let team = ds.iter().map(|d| d.spread.team_sd).sum::<f64>() / ds.len() as f64;
            let rejected = ds.iter().filter(|d| d.spread.ks.p < 0.05).count();
            let mut ps: Vec<f64> = ds.iter().map(|d| d.spread.ks.p).collect();
            ps.sort_by(f64::total_cmp);
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {}, {}, {} | {} | {rejected} of {} | {} |",
                table_label(study, c.index),
                runs.len(),
                ds.len(),
                ds[0].spread.evaluations,
                f3(lo),
                f3(hi),
                f3(mean),
                f3(team),
                ds.len(),
                p_text(ps[ps.len() / 2]),
            );
        }
        out.push('\n');
    } else {
        let _ = writeln!(
            out,
            "The spread of one evaluation per condition (one sample = one robot's fitness in one evaluation; \
             \"removes\" is against the condition \"all on\" of the same group: the sd's drop, and the share \
             of the variance; a cell's runs, each with its own fixed poses or obstacles where they are \
             fixed, are pooled by averaging their variances; the KS test is of all the single robots' \
             values, the run of median p):\n"
        );
        let _ = writeln!(
            out,
            "| cell | runs | evaluations x robots | mean | per-robot sd | sd removed | variance removed | sd of the \
             robots' mean | KS D | KS p |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
        for c in &study.cells {
            let ds = of_cell(c.index);
            let Some(d) = pooled(&ds) else { continue };
            let reference = reference_of(study, c.index).map(&of_cell).and_then(|r| pooled(&r));
            let (removed, share) = match reference {
                Some(r) if reference_of(study, c.index) != Some(c.index) => (
                    format!("{:+.3}", r.sd - d.sd),
                    format!("{:+.0}%", 100.0 * (1.0 - (d.sd * d.sd) / (r.sd * r.sd).max(1e-300))),
                ),
                _ => ("-".into(), "-".into()),
            };
            // No spread within a robot (everything fixed): the values differ
            // only between robots, which a test of one distribution cannot take.
            let (ks_d, ks_p) =
                if d.sd > 1e-9 { (format!("{:.3}", d.ks.d), p_text(d.ks.p)) } else { ("-".into(), "-".into()) };
            let _ = writeln!(
                out,
                "| {} | {} | {} x {} | {} | {} | {removed} | {share} | {} | {ks_d} | {ks_p} |",
                table_label(study, c.index),
                ds.len(),
                d.evaluations,
                d.robots,
                f3(d.mean),
                f3(d.sd),
                f3(d.team_sd),
            );
        }
        out.push('\n');
    }
    // The thesis' spread beside ours.
    let theirs: Vec<&ThesisValue> = study.spec.thesis.iter().filter(|t| is_noise_measure(t)).collect();
    if !theirs.is_empty() {
        let _ = writeln!(out, "The spread beside the thesis':\n");
        let _ = writeln!(out, "| source | cell | measure | thesis | ours | ours - thesis |");
        let _ = writeln!(out, "|---|---|---|---|---|---|");
        for t in theirs {
            let (Some(value), Some(measure)) = (t.value, t.measure.as_deref()) else { continue };
            let cells: Vec<usize> = study
                .cells
                .iter()
                .filter(|c| t.cell.as_ref().is_none_or(|want| &c.label == want || c.label.contains(want.as_str())))
                .map(|c| c.index)
                .collect();
            let ds: Vec<&Distribution> = all.iter().filter(|d| cells.contains(&d.record.key.cell)).collect();
            let Some((lo, hi, mean)) = sd_range(&ds) else { continue };
            let ours = match measure {
                "robot-sd-min" => lo,
                "robot-sd-max" => hi,
                _ => mean,
            };
            let _ = writeln!(
                out,
                "| {} | {} | {measure} | {value} | {} (n {}) | {:+.3} ({:+.0}%) |",
                t.source,
                t.cell.as_deref().unwrap_or("every cell"),
                f3(ours),
                ds.len(),
                ours - value,
                100.0 * (ours - value) / value.abs().max(1e-12)
            );
        }
        out.push('\n');
    }
}

/// The cell "all on" of `cell`'s group: a variant whose name ends in "all
/// on" and starts as `cell`'s does, up to its last ": " (variants "empty:
/// all on", "empty: no IR noise"), at the same grid point.
fn reference_of(study: &Study, cell: usize) -> Option<usize> {
    let c = &study.cells[cell];
    let name = c.variant.as_deref()?;
    let group = name.rsplit_once(": ").map_or("", |(g, _)| g);
    study
        .cells
        .iter()
        .find(|o| {
            o.point == c.point
                && o.variant
                    .as_deref()
                    .is_some_and(|v| v.ends_with("all on") && v.rsplit_once(": ").map_or("", |(g, _)| g) == group)
        })
        .map(|o| o.index)
}

/// The spread of a cell's runs together: each run's variances averaged
/// (each run's fixed poses or obstacles are its own, so what differs
/// between runs is not noise within one), the evaluations summed, and the
/// KS test of the run of median p.
fn pooled(ds: &[&Distribution]) -> Option<Spread> {
    let n = ds.len();
    let first = ds.first()?.spread;
    let mean_of = |f: &dyn Fn(&Spread) -> f64| ds.iter().map(|d| f(&d.spread)).sum::<f64>() / n as f64;
    let mut ks: Vec<KolmogorovSmirnov> = ds.iter().map(|d| d.spread.ks).collect();
    ks.sort_by(|a, b| a.p.total_cmp(&b.p));
    Some(Spread {
        evaluations: ds.iter().map(|d| d.spread.evaluations).sum(),
        robots: first.robots,
        mean: mean_of(&|s| s.mean),
        sd: mean_of(&|s| s.sd * s.sd).sqrt(),
        team_sd: mean_of(&|s| s.team_sd * s.team_sd).sqrt(),
        ks: ks[n / 2],
    })
}

/// A cell's name on a small panel: its variant's condition ("no IR
/// noise" of "cylinders: no IR noise"), or its short label.
fn short_name(study: &Study, c: &super::Cell) -> String {
    match c.variant.as_deref().and_then(|v| v.rsplit_once(": ")) {
        Some((_, condition)) => condition.to_string(),
        None => crate::figures::short_label(study, c.index),
    }
}

/// A distribution's panel title, "sd S, KS p P" with the sd of the very
/// samples drawn (every robot's values pooled, not [`Spread::sd`]'s
/// within-robot sd), and whether the panel is degenerate: with no spread
/// at all, or none within a robot (every source of noise off: each robot
/// repeats its own value), a test of normality has nothing to take, and
/// the title says "degenerate" instead of a p value.
fn panel_note(samples: &[f64], spread: &Spread) -> (String, bool) {
    let pooled = sd(&samples[..spread.evaluations * spread.robots]);
    if pooled <= 1e-9 || spread.sd <= 1e-9 {
        (format!("sd {pooled:.3}, degenerate"), true)
    } else {
        (format!("sd {pooled:.3}, KS p {}", p_text(spread.ks.p)), false)
    }
}

/// The cells a plot is about.
fn cells_of<'a>(spec: &PlotSpec, study: &'a Study) -> Vec<&'a super::Cell> {
    study.cells.iter().filter(|c| spec.only.as_ref().is_none_or(|o| c.label.contains(o.as_str()))).collect()
}

/// Draws a `distributions` or `spread` plot (see [`PlotKind`]); returns
/// the files written.
pub fn draw(
    out: &Path,
    name: &str,
    spec: &PlotSpec,
    study: &Study,
    records: &[RunRecord],
) -> Result<Vec<PathBuf>, String> {
    let e = |err: plot::PlotError| err.to_string();
    let all = distributions(study, records);
    let cells = cells_of(spec, study);
    // A cell's first run (lowest seed) with distributions.
    let first_run = |cell: usize| -> Vec<&Distribution> {
        let seed = all.iter().filter(|d| d.record.key.cell == cell).map(|d| d.record.key.seed).min();
        all.iter().filter(|d| d.record.key.cell == cell && Some(d.record.key.seed) == seed).collect()
    };
    let y_label = spec.y_label.clone().unwrap_or_else(|| "fitness of one robot in one evaluation".into());
    let mut files = Vec::new();
    match spec.kind {
        PlotKind::Distributions => {
            let mut panels = Vec::new();
            for c in &cells {
                // One cell: its iterations are the panels' names.
                let label = if cells.len() == 1 { String::new() } else { format!("{}, ", short_name(study, c)) };
                for d in first_run(c.index) {
                    let wanted = match d.iteration {
                        Some(i) => spec.iterations.is_empty() || spec.iterations.contains(&i),
                        None => true,
                    };
                    if !wanted {
                        continue;
                    }
                    let (ks, degenerate) = panel_note(d.samples, &d.spread);
                    let what = match d.iteration {
                        Some(i) => format!("{label}iteration {i}: {ks}"),
                        None => format!("{label}{ks}"),
                    };
                    panels.push(plot::Histogram { label: what, values: d.samples.to_vec(), degenerate });
                }
            }
            if panels.is_empty() {
                return Err(format!("plot {name}: no distribution of single robots' values to draw"));
            }
            let path = out.join(format!("{name}.png"));
            let title = spec.title.clone().unwrap_or_else(|| {
                format!("{}: distributions of a posteriori evaluations, per robot", study.spec.name)
            });
            let columns = if panels.len() <= 4 { 2 } else { 3 };
            plot::histograms(&path, &title, &y_label, &panels, (0.0, 1.0), 40, columns).map_err(e)?;
            files.push(path);
        }
        PlotKind::Spread => {
            for c in &cells {
                let ds: Vec<&Distribution> = first_run(c.index).into_iter().filter(|d| d.iteration.is_some()).collect();
                if ds.is_empty() {
                    continue;
                }
                let label = table_label(study, c.index);
                let seed = ds[0].record.key.seed;
                let x: Vec<f64> = ds.iter().map(|d| d.iteration.unwrap_or(0) as f64).collect();
                let bands = vec![
                    plot::Band {
                        label: "believed global best (the algorithm's estimate)".into(),
                        x: x.clone(),
                        mean: ds.iter().map(|d| d.estimate.unwrap_or(f64::NAN)).collect(),
                        sd: vec![0.0; ds.len()],
                    },
                    plot::Band {
                        label: "a posteriori mean ± sd of single robots".into(),
                        x: x.clone(),
                        mean: ds.iter().map(|d| d.spread.mean).collect(),
                        sd: ds.iter().map(|d| d.spread.sd).collect(),
                    },
                ];
                let given = spec.title.as_ref().map(|t| format!("{t}: {label}"));
                let path = out.join(format!("{name}-c{:03}.png", c.index));
                let title =
                    given.clone().unwrap_or_else(|| format!("{label} (seed {seed}): global best per iteration"));
                plot::learning_curves(&path, &title, "iteration", "fitness", &bands).map_err(e)?;
                files.push(path);
                let points: Vec<(f64, f64)> = ds
                    .iter()
                    .flat_map(|d| d.samples.iter().map(move |&v| (d.iteration.unwrap_or(0) as f64, v)))
                    .collect();
                let last = x.iter().copied().fold(1.0, f64::max);
                let path = out.join(format!("{name}-c{:03}-hist.png", c.index));
                let title = given
                    .map(|t| format!("{t} (distributions)"))
                    .unwrap_or_else(|| format!("{label} (seed {seed}): distribution of each iteration's global best"));
                plot::histogram_2d(
                    &path,
                    &title,
                    "iteration",
                    &y_label,
                    &points,
                    (0.5, last + 0.5),
                    (0.0, 1.0),
                    (last as usize, 40),
                )
                .map_err(e)?;
                files.push(path);
            }
            if files.is_empty() {
                return Err(format!("plot {name}: no run with its iterations' distributions"));
            }
        }
        _ => return Err(format!("plot {name}: not a plot of distributions")),
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spread_of_single_robots_is_wider_than_that_of_their_mean() {
        // Two robots per evaluation whose values move in opposite
        // directions: their mean never changes.
        let samples: Vec<f64> = (0..200).flat_map(|e| if e % 2 == 0 { [0.4, 0.6] } else { [0.6, 0.4] }).collect();
        let s = spread(&samples, 2).unwrap();
        assert_eq!((s.evaluations, s.robots), (200, 2));
        assert!((s.mean - 0.5).abs() < 1e-12);
        // Each robot's values half 0.4, half 0.6: sd 0.1 (n - 1 over 200).
        assert!((s.sd - 0.1 * (200.0f64 / 199.0).sqrt()).abs() < 1e-12, "{}", s.sd);
        // A robot that always scores more than the other: its lead is not noise.
        let apart: Vec<f64> = (0..100).flat_map(|e| [0.2 + 0.001 * (e % 2) as f64, 0.8]).collect();
        let a = spread(&apart, 2).unwrap();
        assert!(a.sd < 0.001, "{}", a.sd);
        assert!(s.team_sd.abs() < 1e-12, "{}", s.team_sd);
        // Two values only: not normal.
        assert!(s.ks.p < 1e-6, "{:?}", s.ks);
        // A trailing partial evaluation is left out; nothing whole is nothing.
        assert_eq!(spread(&samples[..399], 2).unwrap().evaluations, 199);
        assert_eq!(spread(&[0.5], 2), None);
    }

    #[test]
    fn a_panel_is_titled_with_the_sd_of_its_samples_and_deterministic_ones_are_degenerate() {
        let of = |samples: &[f64], robots: usize| panel_note(samples, &spread(samples, robots).unwrap());
        // Four robots, each repeating its own value: no KS p.
        let fixed: Vec<f64> = (0..100).flat_map(|_| [0.84, 0.85, 0.86, 0.87]).collect();
        let (title, degenerate) = of(&fixed, 4);
        assert!(degenerate);
        assert_eq!(title, format!("sd {:.3}, degenerate", sd(&fixed)));
        assert_ne!(title, "sd 0.000, degenerate");
        assert_eq!(of(&[0.5; 40], 4), ("sd 0.000, degenerate".to_string(), true));
        // Spread within each robot: the pooled sd, with the KS test's p.
        let noisy: Vec<f64> = (0..400).map(|k| 0.2 + 0.6 * ((k * 37 % 101) as f64 / 100.0)).collect();
        let (title, degenerate) = of(&noisy, 4);
        assert!(!degenerate);
        assert!(title.starts_with(&format!("sd {:.3}, KS p ", sd(&noisy))), "{title}");
    }

    #[test]
    fn a_benchmark_function_study_has_no_distributions_and_its_report_has_none() {
        let text = "name = \"f\"\nbase-function = { function = \"sphere\", dim = 3, evaluations = 240 }\n\
                    runs = 2\nseed = 1\n[grid]\nnoise = [\"gauss:0.1\"]\n";
        let study = Study::from_toml(text, "test", Path::new(".")).unwrap();
        let shutdown = engine::shutdown::Shutdown::new();
        let records: Vec<RunRecord> =
            study.runs().into_iter().map(|k| crate::run_one(&study, k, None, &shutdown).unwrap()).collect();
        assert_eq!(records.len(), 2);
        assert!(distributions(&study, &records).is_empty());
        let mut out = String::new();
        write(&mut out, &study, &records);
        assert!(out.is_empty(), "{out}");
    }
}
