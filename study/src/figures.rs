//! The plots of a study, drawn from its records (`swarm study plot`): what
//! each [`PlotKind`] shows, from which numbers. The drawing itself is
//! the `plot` crate; trajectories are replayed from the best run's final best
//! (the first rounds of its a posteriori evaluation, exactly), so a study
//! keeps no trajectory files.

use std::collections::BTreeMap;
use std::path::PathBuf;

use arena::environment::{Bounds, Environment, Fixture};
use arena::{Cylinder, GroundTruth};
use protocol::{SensorReading, WheelCommand};

use super::spec::{PanelBy, Per, PlotSpec, value_text};
use super::tables::summarise;
use super::{PlotKind, RunRecord, Study, StudyDir, StudyRunError};
use crate::behaviour::{Tracks, step_points};
use crate::statistics::SampleSummary;
use engine::evaluate;
use engine::inprocess::Observer;
use plot::{ArenaDrawing, Band, Bar, BoxStats, SweepSeries};

/// What the y axis of a final-performance plot shows.
const TRUTH: &str = "fitness of the final best (a posteriori mean)";

/// Most values a box plot draws as dots.
const MAX_POINTS: usize = 200;

/// Rounds replayed for the trajectory plot and for the step histogram.
const TRAJECTORY_ROUNDS: u32 = 1;
const STEP_ROUNDS: u32 = 10;

/// Draws every plot the study asks for into `DIR/plots`; returns the files.
pub fn draw(dir: &StudyDir, study: &Study, records: &[RunRecord]) -> Result<Vec<PathBuf>, StudyRunError> {
    let out = dir.path().join("plots");
    std::fs::create_dir_all(&out)
        .map_err(|e| StudyRunError::Dir { path: out.display().to_string(), reason: e.to_string() })?;
    let mut written = Vec::new();
    for (index, spec) in study.spec.plots.iter().enumerate() {
        let name = spec.file.clone().unwrap_or_else(|| default_name(spec, index, study));
        let files = draw_one(&out, &name, spec, study, records)
            .map_err(|reason| StudyRunError::Dir { path: out.display().to_string(), reason })?;
        written.extend(files);
    }
    Ok(written)
}

fn default_name(spec: &PlotSpec, index: usize, study: &Study) -> String {
    let kind = serde_json::to_value(spec.kind).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
    // Two plots of one kind get their index.
    if study.spec.plots.iter().filter(|p| p.kind == spec.kind).count() > 1 { format!("{kind}-{index}") } else { kind }
}

/// A cell's label as a plot shows it: fields by their last path part, and
/// only the axes that vary.
pub fn short_label(study: &Study, cell: usize) -> String {
    label(study, cell, true, &study.cells.iter().collect::<Vec<_>>())
}

/// A cell's label for a table: every varying field named ("robots=4").
pub fn table_label(study: &Study, cell: usize) -> String {
    label(study, cell, false, &study.cells.iter().collect::<Vec<_>>())
}

/// [`short_label`] among the cells of one plot: what is the same in all of
/// them (its `only`) is not repeated on every label.
fn short_label_in(study: &Study, cell: usize, among: &[&super::Cell]) -> String {
    label(study, cell, true, among)
}

/// [`table_label`] among the cells of one plot.
fn table_label_in(study: &Study, cell: usize, among: &[&super::Cell]) -> String {
    label(study, cell, false, among)
}

fn label(study: &Study, cell: usize, terse: bool, among: &[&super::Cell]) -> String {
    let c = &study.cells[cell];
    let mut parts: Vec<String> = Vec::new();
    // A variant, or an axis, of one value among the cells says nothing
    // about the cell.
    let variants: std::collections::BTreeSet<&Option<String>> = among.iter().map(|c| &c.variant).collect();
    if let Some(v) = &c.variant
        && variants.len() > 1
    {
        parts.push(v.clone());
    }
    let varying: Vec<&(String, toml::Value)> =
        c.point.iter().filter(|(k, _)| distinct_values(among, k).len() > 1).collect();
    for (k, v) in &varying {
        let value = match v {
            toml::Value::Float(f) => format!("{f}"),
            other => value_text(other),
        };
        // The one thing that varies is named by its value alone, less what
        // all its values share ("cylinders-2m:0" .. ":15" are "0" .. "15").
        if terse && varying.len() == 1 {
            let texts = distinct_values(among, k);
            let common = common_part(&texts);
            let rest = value.strip_prefix(common).filter(|r| !r.is_empty()).unwrap_or(&value);
            parts.push(rest.to_string());
        } else {
            parts.push(format!("{}={value}", short_field(k)));
        }
    }
    if parts.is_empty() { c.variant.clone().unwrap_or_else(|| study.spec.name.clone()) } else { parts.join(", ") }
}

/// The texts of grid field `field`'s values among `among`'s cells, each
/// once, in the cells' order.
fn distinct_values(among: &[&super::Cell], field: &str) -> Vec<String> {
    let mut seen: Vec<String> = Vec::new();
    for t in among.iter().filter_map(|c| c.point.iter().find(|(f, _)| f == field)).map(|(_, v)| value_text(v)) {
        if !seen.contains(&t) {
            seen.push(t);
        }
    }
    seen
}

/// What every text of `texts` starts with, cut after a separator (so that
/// "10" and "15" keep their "1"): "cylinders-2m:" of "cylinders-2m:0" ..
/// "cylinders-2m:15".
fn common_part(texts: &[String]) -> &str {
    let Some(first) = texts.first() else { return "" };
    let common = texts.iter().skip(1).fold(first.as_str(), |acc, t| {
        let n = acc.chars().zip(t.chars()).take_while(|(a, b)| a == b).count();
        &acc[..acc.char_indices().nth(n).map(|(i, _)| i).unwrap_or(acc.len())]
    });
    &common[..common.rfind(|ch: char| !ch.is_alphanumeric()).map(|i| i + 1).unwrap_or(0)]
}

/// What a categorical axis of `among`'s cells shows, when their terse
/// labels do not say it: the one grid field that varies among them (of a
/// single variant), with the part of its values that the labels leave out
/// ("arena.environment (cylinders-2m:...)" under "0" .. "15"); empty when
/// the labels name their fields or variants themselves.
fn category_axis(among: &[&super::Cell]) -> String {
    let variants: std::collections::BTreeSet<&Option<String>> = among.iter().map(|c| &c.variant).collect();
    let Some(first) = among.first() else { return String::new() };
    if variants.len() > 1 {
        return String::new();
    }
    let varying: Vec<(&String, Vec<String>)> =
        first.point.iter().map(|(k, _)| (k, distinct_values(among, k))).filter(|(_, texts)| texts.len() > 1).collect();
    match varying.as_slice() {
        [(k, texts)] => match common_part(texts) {
            "" => axis_label(k),
            common => format!("{} ({common}...)", axis_label(k)),
        },
        _ => String::new(),
    }
}

/// A field by its last path part; an array index keeps its array's name
/// ("learning.params.1" is "params[1]").
pub fn short_field(field: &str) -> String {
    let mut parts = field.rsplit('.');
    let last = parts.next().unwrap_or(field);
    match (last.parse::<usize>(), parts.next()) {
        (Ok(i), Some(name)) => format!("{name}[{i}]"),
        _ => last.to_string(),
    }
}

fn cells_of<'a>(spec: &PlotSpec, study: &'a Study) -> Vec<&'a super::Cell> {
    study.cells.iter().filter(|c| spec.only.as_ref().is_none_or(|o| c.label.contains(o.as_str()))).collect()
}

fn title(spec: &PlotSpec, study: &Study, default: &str) -> String {
    spec.title.clone().unwrap_or_else(|| format!("{}: {default}", study.spec.name))
}

fn draw_one(
    out: &std::path::Path,
    name: &str,
    spec: &PlotSpec,
    study: &Study,
    records: &[RunRecord],
) -> Result<Vec<PathBuf>, String> {
    let cells = cells_of(spec, study);
    let summaries = summarise(study, records);
    let path = out.join(format!("{name}.png"));
    let e = |err: plot::PlotError| err.to_string();
    match spec.kind {
        PlotKind::Curves => {
            // One entry per (cell, measure) shown.
            let only = spec.measure.as_deref();
            let axis = CurveX::of(spec.x.as_deref());
            // `log-y`: the mean and sd over runs of log10 of the values.
            let scale = |v: f64| if spec.log_y { v.max(1e-300).log10() } else { v };
            let shown = |m: &str| only.is_none_or(|o| o == m);
            let mut curves: Vec<Curve> = Vec::new();
            for c in &cells {
                let runs: Vec<&RunRecord> = records.iter().filter(|r| r.key.cell == c.index).collect();
                let measures: [(&str, &str, Option<MeanBand>); 3] = [
                    (
                        "estimate",
                        "estimate",
                        if shown("estimate") { band(&runs, axis, |p| Some(scale(p.estimate))) } else { None },
                    ),
                    (
                        "truth",
                        "ground truth",
                        if shown("truth") { band(&runs, axis, |p| p.truth_mean.map(scale)) } else { None },
                    ),
                    (
                        "global",
                        "global metric",
                        if shown("global") { band(&runs, axis, |p| p.global.map(scale)) } else { None },
                    ),
                ];
                for (measure, name, data) in measures {
                    if let Some((x, mean, sd)) = data {
                        curves.push(Curve {
                            cell: c.index,
                            measure,
                            name,
                            band: Band { label: String::new(), x, mean, sd },
                        });
                    }
                }
            }
            let panels = curve_panels(study, spec, &cells, curves);
            let marks = spec.marks.iter().map(|m| plot::Mark { x: m.x, label: m.label.clone() }).collect();
            plot::learning_curve_panels(
                &path,
                &title(spec, study, "best per iteration, mean ± sd over runs"),
                match axis {
                    CurveX::Iteration => "iteration",
                    CurveX::Evaluations => "evaluations",
                    CurveX::Seconds => "simulated time (s)",
                },
                spec.y_label.as_deref().unwrap_or("fitness of the iteration's best"),
                &panels,
                &plot::CurveStyle { y_bounds: bounds(study, spec), marks },
            )
            .map_err(e)?;
        }
        PlotKind::Box => {
            let mut boxes = Vec::new();
            let mut points = Vec::new();
            for c in &cells {
                let values = values_of(records, c.index, spec);
                if let Some(d) = SampleSummary::of(&values) {
                    boxes.push(box_stats(short_label_in(study, c.index, &cells), &d));
                    points.push(values);
                }
            }
            let what = match spec.per {
                Per::Run => "per condition, a point per run",
                Per::Evaluation => "per condition, a point per evaluation",
            };
            let y = spec.y_label.clone().unwrap_or_else(|| measure_label(spec));
            let x = spec.x_label.clone().unwrap_or_else(|| category_axis(&cells));
            let t = title(spec, study, &format!("final performance {what}"));
            // Hundreds of dots a box hide it: then the box alone.
            if points.iter().any(|p| p.len() > MAX_POINTS) {
                plot::box_plot(&path, &t, &x, &y, &boxes, bounds(study, spec)).map_err(e)?;
            } else {
                plot::box_plot_with_points(&path, &t, &x, &y, &boxes, &points, bounds(study, spec)).map_err(e)?;
            }
        }
        PlotKind::Distributions | PlotKind::Spread => return crate::noise::draw(out, name, spec, study, records),
        PlotKind::Solutions => {
            // A plot per cell: a box per run over its final test's
            // evaluations, runs by seed (figures 9.4 and 9.12).
            let mut files = Vec::new();
            for c in &cells {
                let mut runs: Vec<&RunRecord> = records.iter().filter(|r| r.key.cell == c.index).collect();
                runs.sort_by_key(|r| r.key.seed);
                let boxes: Vec<BoxStats> = runs
                    .iter()
                    .filter_map(|r| {
                        let samples = r.final_truth.as_ref().map(|t| t.samples.clone()).unwrap_or_default();
                        SampleSummary::of(&samples).map(|d| box_stats(format!("{}", r.key.seed), &d))
                    })
                    .collect();
                if boxes.is_empty() {
                    continue;
                }
                let file = out.join(format!("{name}-c{:03}.png", c.index));
                let label = table_label_in(study, c.index, &cells);
                let n = runs.first().and_then(|r| r.final_truth.as_ref()).map_or(0, |t| t.samples.len());
                let t = format!("{label}: the final test of each run's solution ({n} evaluations), by seed");
                let t = spec.title.as_ref().map(|given| format!("{given}: {label}")).unwrap_or(t);
                let y = spec.y_label.clone().unwrap_or_else(|| TRUTH.to_string());
                plot::box_plot(&file, &t, "run (its seed)", &y, &boxes, bounds(study, spec)).map_err(e)?;
                files.push(file);
            }
            return Ok(files);
        }
        PlotKind::Sweep => {
            let x = spec.x.as_deref().ok_or("a sweep needs x")?;
            let mut series: BTreeMap<String, Vec<(f64, f64, f64)>> = BTreeMap::new();
            for c in &cells {
                let Some(xv) = c.number_of(x) else { continue };
                // `log-y`: the mean and sd over runs of log10 of the values.
                let values: Vec<f64> = values_of(records, c.index, &PlotSpec { per: Per::Run, ..spec.clone() })
                    .into_iter()
                    .map(|v| if spec.log_y { v.max(1e-300).log10() } else { v })
                    .collect();
                let Some(t) = SampleSummary::of(&values) else {
                    continue;
                };
                let key = match spec.series.as_deref() {
                    Some(s) => format!("{}={}", short_field(s), c.value_of(s).unwrap_or_default()),
                    None => c.variant.clone().unwrap_or_else(|| "all".into()),
                };
                series.entry(key).or_default().push((xv, t.mean, t.sd));
            }
            let series: Vec<SweepSeries> = series
                .into_iter()
                .map(|(label, mut points)| {
                    points.sort_by(|a, b| a.0.total_cmp(&b.0));
                    SweepSeries { label, points }
                })
                .collect();
            plot::sweep(
                &path,
                &title(spec, study, "final performance, mean ± sd"),
                &spec.x_label.clone().unwrap_or_else(|| axis_label(x)),
                spec.y_label.as_deref().unwrap_or(TRUTH),
                &series,
                spec.log_x,
                bounds(study, spec),
            )
            .map_err(e)?;
        }
        PlotKind::Trajectories | PlotKind::Steps => {
            let mut files = Vec::new();
            for c in &cells {
                let Some(best) = best_run(records, c.index) else { continue };
                let exp = study.experiment(best.key);
                let rounds = if spec.kind == PlotKind::Trajectories { TRAJECTORY_ROUNDS } else { STEP_ROUNDS };
                let mut replay = Replay::default();
                evaluate::final_test(&exp, &best.lineup(&exp), rounds, evaluate::FINAL_SALT, &mut replay)
                    .map_err(|e| e.to_string())?;
                let file = out.join(format!("{name}-c{:03}.png", c.index));
                let label = table_label_in(study, c.index, &cells);
                if spec.kind == PlotKind::Trajectories {
                    let env = exp.arena.environment.resolve().map_err(|e| e.to_string())?;
                    let tracks: Vec<(String, Vec<(f64, f64)>)> = replay
                        .tracks
                        .tracks()
                        .iter()
                        .filter(|((round, _), _)| *round == 0)
                        .map(|((_, robot), t)| (format!("robot {robot}"), t.poses.iter().map(|p| (p.x, p.y)).collect()))
                        .collect();
                    let drawing =
                        arena_drawing(&env, replay.cylinders.get(&0).map(Vec::as_slice).unwrap_or(&[]), &tracks);
                    let t = format!("{label}: best run (seed {}), {} s", best.key.seed, exp.arena.evaluation_seconds);
                    let t = spec.title.as_ref().map(|given| format!("{given}: {label}")).unwrap_or(t);
                    plot::trajectories(&file, &t, &drawing, &tracks).map_err(e)?;
                } else {
                    let step = replay.tracks.step_seconds().unwrap_or(exp.arena.step_seconds);
                    let points = step_points(replay.tracks.tracks().values(), step);
                    let t = format!("{label}: steps of the best run's final best ({} evaluations)", rounds);
                    let t = spec.title.as_ref().map(|given| format!("{given}: {label}")).unwrap_or(t);
                    plot::histogram_2d(
                        &file,
                        &t,
                        "step length over 1 s (m)",
                        "step angle (degrees)",
                        &points,
                        (0.0, 0.3),
                        (-180.0, 180.0),
                        (30, 36),
                    )
                    .map_err(e)?;
                }
                files.push(file);
            }
            return Ok(files);
        }
        PlotKind::Matrix => {
            let cols: Vec<String> = study.spec.cross_tests.iter().map(|t| t.name.clone()).collect();
            if cols.is_empty() {
                return Err("a matrix plot needs cross tests".into());
            }
            let rows: Vec<String> = cells.iter().map(|c| short_label_in(study, c.index, &cells)).collect();
            let values: Vec<Vec<f64>> = cells
                .iter()
                .map(|c| {
                    cols.iter().map(|n| summaries[c.index].cross.get(n).map(|d| d.mean).unwrap_or(f64::NAN)).collect()
                })
                .collect();
            plot::matrix(
                &path,
                &title(spec, study, "mean performance"),
                "learnt in",
                "tested in",
                &rows,
                &cols,
                &values,
            )
            .map_err(e)?;
        }
        PlotKind::Rmse => {
            let bars: Vec<Bar> = cells
                .iter()
                .map(|c| Bar {
                    label: short_label_in(study, c.index, &cells),
                    value: summaries[c.index].rmse.unwrap_or(f64::NAN),
                    error: None,
                })
                .collect();
            plot::bars(
                &path,
                &title(spec, study, "RMSE of final estimates against ground truth (eq 12.1)"),
                "RMSE",
                &bars,
            )
            .map_err(e)?;
        }
        PlotKind::Landscape => {
            let (x, y) = (spec.x.as_deref().ok_or("needs x")?, spec.y.as_deref().ok_or("needs y")?);
            let mut xs: Vec<f64> = cells.iter().filter_map(|c| c.number_of(x)).collect();
            let mut ys: Vec<f64> = cells.iter().filter_map(|c| c.number_of(y)).collect();
            for v in [&mut xs, &mut ys] {
                v.sort_by(f64::total_cmp);
                v.dedup();
            }
            let mut z = vec![vec![f64::NAN; ys.len()]; xs.len()];
            for c in &cells {
                let (Some(xv), Some(yv), Some(t)) = (c.number_of(x), c.number_of(y), summaries[c.index].truth) else {
                    continue;
                };
                let i = xs.iter().position(|v| *v == xv).expect("collected");
                let j = ys.iter().position(|v| *v == yv).expect("collected");
                z[i][j] = t.mean;
            }
            plot::landscape(
                &path,
                &title(spec, study, "mean performance"),
                &landscape_label(spec.x_label.as_deref(), x),
                &landscape_label(spec.y_label.as_deref(), y),
                spec.z_label.as_deref().unwrap_or("fitness (mean of the cell's evaluations)"),
                &xs,
                &ys,
                &z,
            )
            .map_err(e)?;
        }
    }
    Ok(vec![path])
}

/// x, mean and sd over runs per x of a learning curve.
type MeanBand = (Vec<f64>, Vec<f64>, Vec<f64>);

/// One learning curve of a cell: which measure, its legend name, its band.
struct Curve {
    cell: usize,
    /// "estimate", "truth" or "global".
    measure: &'static str,
    /// How a legend names the measure.
    name: &'static str,
    band: Band,
}

/// The range a plot's values live in: every metric of the `fitness` crate
/// is in [0, 1] (so are the a posteriori means and a Q-learner's rewards);
/// a benchmark function's values, or their log10, have no such bounds.
fn bounds(study: &Study, spec: &PlotSpec) -> Option<(f64, f64)> {
    (study.spec.base_function.is_none() && !spec.log_y).then_some((0.0, 1.0))
}

/// The learning curves of a plot in panels of at most [`plot::MAX_SERIES`]
/// series. A few curves share one panel. Beyond that, by `panels`
/// (default: `cell` when several measures are shown, else `point`):
/// `cell`, one panel per cell with its measures (the thesis' figure 12.2);
/// `measure`, one panel per measure with the cells as series (figure 5.10's
/// hybrid against full-noise runs); `point`, one panel per grid point with
/// its variants as series (figure 10.4's noise levels). A group still too
/// large is cut into consecutive panels.
fn curve_panels(study: &Study, spec: &PlotSpec, cells: &[&super::Cell], curves: Vec<Curve>) -> Vec<plot::Panel> {
    let measures: std::collections::BTreeSet<&str> = curves.iter().map(|c| c.measure).collect();
    let several = measures.len() > 1;
    // A curve's legend among `among`: its cell and, with several measures, the measure.
    let name = |c: &Curve, among: &[&super::Cell], with_cell: bool, with_measure: bool| -> String {
        match (with_cell, with_measure && several) {
            (true, true) => format!("{}: {}", table_label_in(study, c.cell, among), c.name),
            (true, false) => table_label_in(study, c.cell, among),
            (false, _) => c.name.to_string(),
        }
    };
    if curves.len() <= plot::MAX_SERIES {
        let series = curves.iter().map(|c| Band { label: name(c, cells, true, true), ..clone_band(&c.band) }).collect();
        return vec![plot::Panel { title: String::new(), series }];
    }
    let by = spec.panels.unwrap_or(if several { PanelBy::Cell } else { PanelBy::Point });
    // Groups of curves, each with its title and how its series are named.
    let mut groups: Vec<(String, Vec<&Curve>, bool)> = Vec::new();
    match by {
        PanelBy::Cell => {
            for c in cells {
                let mine: Vec<&Curve> = curves.iter().filter(|k| k.cell == c.index).collect();
                if !mine.is_empty() {
                    groups.push((table_label_in(study, c.index, cells), mine, false));
                }
            }
        }
        PanelBy::Measure => {
            for m in ["estimate", "truth", "global"] {
                let mine: Vec<&Curve> = curves.iter().filter(|k| k.measure == m).collect();
                if let Some(first) = mine.first() {
                    groups.push((first.name.to_string(), mine, true));
                }
            }
        }
        PanelBy::Point => {
            let mut points: Vec<&Vec<(String, toml::Value)>> = Vec::new();
            for c in cells {
                if !points.contains(&&c.point) {
                    points.push(&c.point);
                }
            }
            let variants = cells.iter().map(|c| &c.variant).collect::<std::collections::BTreeSet<_>>().len();
            for point in points {
                let mine: Vec<&Curve> = curves.iter().filter(|k| &study.cells[k.cell].point == point).collect();
                let Some(first) = mine.first() else { continue };
                let label = table_label_in(study, first.cell, cells);
                let title = if variants > 1 { label.split(", ").skip(1).collect::<Vec<_>>().join(", ") } else { label };
                groups.push((title, mine, true));
            }
        }
    }
    let mut panels = Vec::new();
    for (title, group, with_cell) in groups {
        let among: Vec<&super::Cell> = group.iter().map(|c| &study.cells[c.cell]).collect();
        let chunks = plot::balanced_chunks(group.len(), plot::MAX_SERIES);
        let parts = chunks.len();
        for (k, range) in chunks.into_iter().enumerate() {
            let series = group[range]
                .iter()
                .map(|c| Band {
                    label: name(c, &among, with_cell, !with_cell || by == PanelBy::Point),
                    ..clone_band(&c.band)
                })
                .collect();
            let title = if parts > 1 { format!("{title} ({} of {parts})", k + 1) } else { title.clone() };
            panels.push(plot::Panel { title, series });
        }
    }
    panels
}

fn clone_band(b: &Band) -> Band {
    Band { label: b.label.clone(), x: b.x.clone(), mean: b.mean.clone(), sd: b.sd.clone() }
}

/// The values a box or sweep shows for one cell: per run its mean, or
/// every a posteriori evaluation, of the final best's truth or of a cross
/// test.
fn values_of(records: &[RunRecord], cell: usize, spec: &PlotSpec) -> Vec<f64> {
    let mine = records.iter().filter(|r| r.key.cell == cell);
    match (spec.measure.as_deref().filter(|m| *m != "truth"), spec.per) {
        (None, Per::Run) => mine.filter_map(|r| r.truth()).collect(),
        (None, Per::Evaluation) => mine.flat_map(|r| r.final_truth.iter().flat_map(|t| t.samples.clone())).collect(),
        (Some("learning"), _) => mine.filter_map(|r| r.learning).collect(),
        (Some(m), per) => mine
            .filter_map(|r| r.cross.iter().find(|c| c.name == m))
            .flat_map(|c| if per == Per::Run { vec![c.mean] } else { c.samples.clone() })
            .collect(),
    }
}

/// The y label of what a box or sweep shows.
fn measure_label(spec: &PlotSpec) -> String {
    match spec.measure.as_deref().filter(|m| *m != "truth") {
        None if spec.per == Per::Evaluation => "fitness of one a posteriori evaluation of the final best".to_string(),
        None => TRUTH.to_string(),
        Some("learning") => "mean reward per episode while learning (evaluation episodes)".to_string(),
        Some(m) => format!("fitness of the final best in {m}"),
    }
}

/// An axis label for a swept field, with its unit where it has one.
/// A landscape axis' label: the preset's, else the swept field's.
fn landscape_label(given: Option<&str>, field: &str) -> String {
    given.map_or_else(|| axis_label(field), str::to_string)
}

fn axis_label(field: &str) -> String {
    match field {
        "arena.evaluation-seconds" => "evaluation time t_e (s)".into(),
        "robots" => "robots N_rob".into(),
        "learning.optimizer.pso.population" => "particles N_p".into(),
        "learning.optimizer.pso.iterations" => "iterations N_i".into(),
        other => match other.strip_prefix("learning.params.") {
            Some(i) => format!("parameter w{i}"),
            None => other.to_string(),
        },
    }
}

fn box_stats(label: String, d: &SampleSummary) -> BoxStats {
    BoxStats { label, n: d.n, min: d.min, q1: d.q1, median: d.median, q3: d.q3, max: d.max }
}

/// Mean and sd over runs per iteration of a curve's value, for iterations
/// every run has it at; x is the iteration (from 1) or, with
/// `by_evaluations`, the mean evaluations used by then (to compare
/// algorithms with different iteration counts on one budget, figure 11.6).
/// What a learning curve's x axis shows (`x` of a curves plot).
#[derive(Clone, Copy, Debug, PartialEq)]
enum CurveX {
    Iteration,
    /// The evaluations used so far.
    Evaluations,
    /// The simulated learning time so far, seconds: the run's simulated
    /// time in proportion to the evaluations used (each round is t_e). It
    /// lines Q-learning's episodes (figures 8.6, 8.7) up with PSO's
    /// iterations (figure 8.4, "the horizontal axis was converted from
    /// iterations to evaluation time in seconds").
    Seconds,
}

impl CurveX {
    fn of(x: Option<&str>) -> Self {
        match x {
            Some("evaluations") => CurveX::Evaluations,
            Some("seconds") => CurveX::Seconds,
            _ => CurveX::Iteration,
        }
    }
}

fn band(runs: &[&RunRecord], axis: CurveX, value: impl Fn(&super::CurvePoint) -> Option<f64>) -> Option<MeanBand> {
    let mut by_iteration: BTreeMap<u32, (Vec<f64>, f64)> = BTreeMap::new();
    for r in runs {
        let total = r.curve.last().map_or(0, |p| p.evaluations).max(1) as f64;
        for p in &r.curve {
            if let Some(v) = value(p) {
                let entry = by_iteration.entry(p.iteration).or_default();
                entry.0.push(v);
                entry.1 += match axis {
                    CurveX::Seconds => p.evaluations as f64 / total * r.simulated_seconds,
                    _ => p.evaluations as f64,
                };
            }
        }
    }
    let (mut x, mut mean, mut sd) = (Vec::new(), Vec::new(), Vec::new());
    for (i, (values, evaluations)) in by_iteration {
        if values.len() < runs.len() {
            continue;
        }
        let d = SampleSummary::of(&values)?;
        x.push(match axis {
            CurveX::Iteration => i as f64 + 1.0,
            CurveX::Evaluations | CurveX::Seconds => evaluations / values.len() as f64,
        });
        mean.push(d.mean);
        sd.push(d.sd);
    }
    if x.is_empty() { None } else { Some((x, mean, sd)) }
}

/// The run of `cell` whose final best is truly best.
pub fn best_run(records: &[RunRecord], cell: usize) -> Option<&RunRecord> {
    records
        .iter()
        .filter(|r| r.key.cell == cell && r.truth().is_some())
        .max_by(|a, b| a.truth().unwrap_or(f64::MIN).total_cmp(&b.truth().unwrap_or(f64::MIN)))
}

/// Records the tracks and each round's cylinders of a replay.
#[derive(Default)]
struct Replay {
    tracks: Tracks,
    cylinders: BTreeMap<u64, Vec<Cylinder>>,
}

impl Observer for Replay {
    fn wants_steps(&self) -> bool {
        true
    }

    fn step(&mut self, truth: &GroundTruth, readings: &[SensorReading], commands: &[WheelCommand]) {
        self.cylinders.entry(truth.round).or_insert_with(|| truth.cylinders.clone());
        self.tracks.step(truth, readings, commands);
    }
}

/// The arena seen from above: walls, fixtures and this round's cylinders.
fn arena_drawing(env: &Environment, cylinders: &[Cylinder], tracks: &[(String, Vec<(f64, f64)>)]) -> ArenaDrawing {
    let mut walls = Vec::new();
    let mut circles: Vec<(f64, f64, f64)> = cylinders.iter().map(|c| (c.x, c.y, c.radius)).collect();
    let rect = |cx: f64, cy: f64, w: f64, h: f64, angle: f64| {
        let (s, c) = angle.sin_cos();
        let corner = |dx: f64, dy: f64| (cx + dx * c - dy * s, cy + dx * s + dy * c);
        let p = [
            corner(-w / 2.0, -h / 2.0),
            corner(w / 2.0, -h / 2.0),
            corner(w / 2.0, h / 2.0),
            corner(-w / 2.0, h / 2.0),
        ];
        [[p[0], p[1]], [p[1], p[2]], [p[2], p[3]], [p[3], p[0]]]
    };
    let bounds = match env.bounds {
        Bounds::Square { side } => {
            walls.extend(rect(0.0, 0.0, side, side, 0.0));
            [-side / 2.0, -side / 2.0, side / 2.0, side / 2.0]
        }
        Bounds::Rectangle { width, height } => {
            walls.extend(rect(0.0, 0.0, width, height, 0.0));
            [-width / 2.0, -height / 2.0, width / 2.0, height / 2.0]
        }
        Bounds::Unbounded => {
            let (mut b, mut any) = ([f64::MAX, f64::MAX, f64::MIN, f64::MIN], false);
            for (x, y) in tracks.iter().flat_map(|(_, t)| t.iter()) {
                any = true;
                b = [b[0].min(*x), b[1].min(*y), b[2].max(*x), b[3].max(*y)];
            }
            if any { [b[0] - 0.2, b[1] - 0.2, b[2] + 0.2, b[3] + 0.2] } else { [-1.0, -1.0, 1.0, 1.0] }
        }
    };
    for f in &env.fixtures {
        match *f {
            Fixture::Cylinder { centre, diameter } => circles.push((centre[0], centre[1], diameter / 2.0)),
            Fixture::Wall { from, to, .. } => walls.push([(from[0], from[1]), (to[0], to[1])]),
            Fixture::Rectangle { centre, size, angle_degrees } => {
                walls.extend(rect(centre[0], centre[1], size[0], size[1], angle_degrees.to_radians()))
            }
        }
    }
    ArenaDrawing { bounds, walls, circles }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_landscape_axis_takes_the_presets_label_else_the_fields() {
        assert_eq!(landscape_label(Some("repulsion gain r"), "learning.params.1"), "repulsion gain r");
        assert_eq!(landscape_label(None, "learning.params.1"), "parameter w1");
        assert_eq!(landscape_label(None, "robots"), "robots N_rob");
    }

    #[test]
    fn boxes_of_one_varying_field_say_what_their_terse_labels_leave_out() {
        let study = |grid: &str| {
            let text = format!("name = \"s\"\nbase = \"quick\"\n[grid]\n{grid}\n");
            Study::from_toml(&text, "test", std::path::Path::new(".")).unwrap()
        };
        let s = study("\"arena.environment\" = [\"cylinders-2m:0\", \"cylinders-2m:5\", \"cylinders-2m:15\"]");
        let cells: Vec<&super::super::Cell> = s.cells.iter().collect();
        let labels: Vec<String> = cells.iter().map(|c| short_label_in(&s, c.index, &cells)).collect();
        assert_eq!(labels, ["0", "5", "15"]);
        assert_eq!(category_axis(&cells), "arena.environment (cylinders-2m:...)");
        let s = study("robots = [1, 4]");
        let cells: Vec<&super::super::Cell> = s.cells.iter().collect();
        assert_eq!(category_axis(&cells), "robots N_rob");
        // Two fields: the labels name them.
        let s = study("robots = [1, 4]\n\"arena.evaluation-seconds\" = [10.0, 20.0]");
        let cells: Vec<&super::super::Cell> = s.cells.iter().collect();
        assert_eq!(category_axis(&cells), "");
    }
}
