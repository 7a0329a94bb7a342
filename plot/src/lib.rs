//! Figures of the thesis drawn from plain numbers: learning curves with bands, box plots, parameter
//! sweeps with error bars, robot trajectories over the arena, 2-D histograms, matrices of values,
//! bar charts and fitness landscapes.
//!
//! Every function takes plain data (no project types) and writes one file: PNG when the path ends in
//! `.png`, SVG when it ends in `.svg` (any other name is an error naming the path). Text is drawn
//! with DejaVu Sans, embedded in the binary and registered with plotters' `ab_glyph` support, so no
//! system font or font library is needed. NaN values are skipped; axis ranges come from the data
//! with a 5% margin.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Width of a figure in pixels, unless the figure needs another shape (trajectories).
pub const WIDTH: u32 = 800;
/// Height of a figure in pixels, unless the figure needs another shape (trajectories).
pub const HEIGHT: u32 = 500;

/// The embedded font: DejaVu Sans (DejaVu fonts licence, free to redistribute).
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
/// Whether the embedded font was registered with plotters.
static FONT_READY: OnceLock<bool> = OnceLock::new();

const TITLE_SIZE: f64 = 22.0;
/// Title of one panel of small multiples.
const PANEL_TITLE_SIZE: f64 = 18.0;
/// Size of one panel of small multiples.
const PANEL: (u32, u32) = (560, 400);
const DESC_SIZE: f64 = 18.0;
const TICK_SIZE: f64 = 16.0;
const LEGEND_SIZE: f64 = 16.0;
/// Height of the band above every plot that holds its title.
const TITLE_BAND: u32 = 40;
/// Height of the label area under a plot whose x axis has numbers and a description.
const X_AREA: u32 = 52;

/// Colours of successive series (the "category10" palette, distinguishable in print).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const GRID: RGBColor = RGBColor(225, 225, 225);
const BOX_FILL: RGBColor = RGBColor(158, 202, 225);
const BOX_EDGE: RGBColor = RGBColor(33, 72, 120);
const MISSING: RGBColor = RGBColor(215, 215, 215);

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The file name ends in neither `.png` nor `.svg`.
    #[error("cannot tell how to write {}: the file name must end in .png or .svg", .path.display())]
    UnknownFormat { path: PathBuf },
    /// There is no finite value to draw.
    #[error("nothing to plot in {}: {what}", .path.display())]
    Empty { path: PathBuf, what: String },
    /// The data are inconsistent (mismatched lengths, unordered statistics, a bad range...).
    #[error("bad data for {}: {reason}", .path.display())]
    BadData { path: PathBuf, reason: String },
    /// Plotters failed, or the file could not be written.
    #[error("cannot draw {}: {reason}", .path.display())]
    Draw { path: PathBuf, reason: String },
}

/// One line with a band: mean per x and sd (band = mean ± sd).
pub struct Band {
    pub label: String,
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
}

/// The five numbers of one box (whiskers go to min and max) and how many values it summarises.
pub struct BoxStats {
    pub label: String,
    pub n: usize,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
}

/// Mean ± sd at each value of a swept parameter: `points` are `(x, mean, sd)`.
pub struct SweepSeries {
    pub label: String,
    pub points: Vec<(f64, f64, f64)>,
}

/// The arena seen from above, in metres.
pub struct ArenaDrawing {
    /// `[min_x, min_y, max_x, max_y]`.
    pub bounds: [f64; 4],
    /// Wall segments, drawn as thick black lines.
    pub walls: Vec<[(f64, f64); 2]>,
    /// Round obstacles `(x, y, radius)`, drawn as grey discs.
    pub circles: Vec<(f64, f64, f64)>,
}

/// One bar, with an optional error bar (± `error`).
pub struct Bar {
    pub label: String,
    pub value: f64,
    pub error: Option<f64>,
}

/// Most series one panel shows: more go into small multiples (a reader cannot tell more than about
/// five bands apart on one plot).
pub const MAX_SERIES: usize = 5;

/// One panel of a figure of small multiples: its title and at most [`MAX_SERIES`] series.
pub struct Panel {
    pub title: String,
    pub series: Vec<Band>,
}

/// A vertical dashed line across every panel at `x`, labelled at its top (fig 5.10's transfer from
/// simulation at iteration 30).
pub struct Mark {
    pub x: f64,
    pub label: String,
}

/// What learning curves may add to their data.
#[derive(Default)]
pub struct CurveStyle {
    /// The range the metric lives in, such as `(0.0, 1.0)` for every fitness of the `fitness` crate:
    /// the y axis and the bands stay inside it.
    pub y_bounds: Option<(f64, f64)>,
    /// Vertical marks.
    pub marks: Vec<Mark>,
}

/// Learning curves: one line per series with a band of mean ± sd, x and y labelled with the units the
/// caller gives, a legend when there is more than one series. Figs 6.2, 11.5, 11.6 and 12.2 of the
/// thesis (fitness against iteration or evaluation). More than [`MAX_SERIES`] series are drawn as
/// small multiples of consecutive series; [`learning_curve_panels`] lets the caller group them.
pub fn learning_curves(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Band],
) -> Result<(), PlotError> {
    let panels: Vec<Panel> = balanced_chunks(series.len(), MAX_SERIES)
        .into_iter()
        .map(|range| Panel {
            title: if series.len() > MAX_SERIES {
                format!("{} to {}", series[range.start].label, series[range.end - 1].label)
            } else {
                String::new()
            },
            series: series[range]
                .iter()
                .map(|b| Band { label: b.label.clone(), x: b.x.clone(), mean: b.mean.clone(), sd: b.sd.clone() })
                .collect(),
        })
        .collect();
    learning_curve_panels(path, title, x_label, y_label, &panels, &CurveStyle::default())
}

/// `n` items in consecutive groups of at most `most`, as even in size as can be.
pub fn balanced_chunks(n: usize, most: usize) -> Vec<Range<usize>> {
    let groups = n.div_ceil(most.max(1)).max(1);
    (0..groups).map(|g| g * n / groups..(g + 1) * n / groups).filter(|r| !r.is_empty()).collect()
}

/// Learning curves as small multiples: one panel per [`Panel`], each with at most [`MAX_SERIES`]
/// series, all on the same x and y axes so that panels compare at a glance (the thesis' figs 10.4 and
/// 12.2 draw one panel per condition). One panel without a title is an ordinary figure of
/// [`WIDTH`] x [`HEIGHT`]; more are laid out in rows of up to three.
pub fn learning_curve_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    panels: &[Panel],
    style: &CurveStyle,
) -> Result<(), PlotError> {
    start(path)?;
    if let Some((lo, hi)) = style.y_bounds
        && !(lo.is_finite() && hi.is_finite() && hi > lo)
    {
        return Err(bad(path, format!("the y bounds ({lo}, {hi}) must be finite and increasing")));
    }
    let mut drawn_panels = Vec::new();
    for panel in panels {
        if panel.series.len() > MAX_SERIES {
            return Err(bad(
                path,
                format!(
                    "panel '{}' has {} series; a panel shows at most {MAX_SERIES}",
                    panel.title,
                    panel.series.len()
                ),
            ));
        }
        let mut drawn = Vec::new();
        for (index, band) in panel.series.iter().enumerate() {
            if band.x.len() != band.mean.len() || band.x.len() != band.sd.len() {
                return Err(bad(
                    path,
                    format!(
                        "series '{}' has {} x values, {} means and {} sds",
                        band.label,
                        band.x.len(),
                        band.mean.len(),
                        band.sd.len()
                    ),
                ));
            }
            let clip = |v: f64| style.y_bounds.map_or(v, |(lo, hi)| v.clamp(lo, hi));
            let mut line = Vec::new();
            let mut spread = Vec::new();
            for ((&x, &m), &s) in band.x.iter().zip(&band.mean).zip(&band.sd) {
                if x.is_finite() && m.is_finite() {
                    line.push((x, m));
                    if s.is_finite() {
                        spread.push((x, clip(m - s.abs()), clip(m + s.abs())));
                    }
                }
            }
            if line.is_empty() {
                continue;
            }
            line.sort_by(|a, b| a.0.total_cmp(&b.0));
            spread.sort_by(|a, b| a.0.total_cmp(&b.0));
            let markers = line.len() <= 15;
            drawn.push(Series {
                label: band.label.clone(),
                colour: colour(index),
                line,
                band: spread,
                bars: Vec::new(),
                markers,
            });
        }
        if !drawn.is_empty() {
            drawn_panels.push((panel.title.as_str(), drawn));
        }
    }
    if drawn_panels.is_empty() {
        return Err(empty(path, "every series is empty"));
    }
    let all = || drawn_panels.iter().flat_map(|(_, s)| s.iter());
    let x_range = min_max(all().flat_map(|s| s.line.iter().map(|p| p.0)));
    let y_range = extent_of(all());
    let figures: Vec<XyFigure> = drawn_panels
        .into_iter()
        .map(|(panel_title, series)| XyFigure {
            title: panel_title,
            x_label,
            y_label,
            series,
            log_x: false,
            data_ticks: None,
            bounds: style.y_bounds,
            marks: &style.marks,
            x_range: Some(x_range),
            y_range: Some(y_range),
            title_size: PANEL_TITLE_SIZE,
        })
        .collect();
    if figures.len() == 1 && figures[0].title.is_empty() {
        let one = XyFigure { title, title_size: TITLE_SIZE, ..figures.into_iter().next().expect("one figure") };
        return render(path, &one);
    }
    render(path, &PanelsFigure { title, panels: figures })
}

/// Box plots from precomputed statistics: one box per condition from q1 to q3 with the median, whiskers
/// to min and max, and the condition's label with its n under the box. Figs 8.3, 11.4, 11.7 and 12.1.
/// A box with a non-finite statistic is left out (its label stays). With `y_bounds` (the range of a
/// bounded metric) the axis stays inside it. `x_label` says what the conditions are, under their
/// labels (empty: the labels say it themselves, as variants' names do).
pub fn box_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    boxes: &[BoxStats],
    y_bounds: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    start(path)?;
    box_figure(path, title, (x_label, y_label), boxes, &[], y_bounds)
}

/// [`box_plot`] with each individual value drawn as a small dot over its box, spread sideways by a
/// deterministic jitter so that equal values stay visible. `points[i]` are the values of `boxes[i]`.
/// Figs 8.3, 11.4, 11.7 and 12.1.
pub fn box_plot_with_points(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    boxes: &[BoxStats],
    points: &[Vec<f64>],
    y_bounds: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    start(path)?;
    if points.len() != boxes.len() {
        return Err(bad(path, format!("{} boxes but {} lists of points", boxes.len(), points.len())));
    }
    box_figure(path, title, (x_label, y_label), boxes, points, y_bounds)
}

/// A parameter sweep: mean ± sd error bars against the swept parameter, one line per series (e.g. one per
/// robot count), the series nudged sideways a little so that their bars do not hide each other. With
/// `log_x` the x axis is logarithmic (sweeps such as t_e = 5..150 s) and every x must be positive.
/// With `y_bounds` (the range of a bounded metric) the axis and the error bars stay inside it.
/// Figs 5.2, 5.3 and 5.5.
pub fn sweep(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[SweepSeries],
    log_x: bool,
    y_bounds: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    start(path)?;
    let mut kept = Vec::new();
    for (index, s) in series.iter().enumerate() {
        let mut points: Vec<(f64, f64, f64)> =
            s.points.iter().copied().filter(|&(x, m, _)| x.is_finite() && m.is_finite()).collect();
        if log_x && let Some(&(x, _, _)) = points.iter().find(|p| p.0 <= 0.0) {
            return Err(bad(path, format!("series '{}' has x = {x}, which a logarithmic axis cannot show", s.label)));
        }
        if points.is_empty() {
            continue;
        }
        if log_x {
            for p in &mut points {
                p.0 = p.0.log10();
            }
        }
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        kept.push((index, s.label.clone(), points));
    }
    if kept.is_empty() {
        return Err(empty(path, "every series is empty"));
    }
    // Nudge the series apart by a small fraction of the x span, and of the gap between swept values.
    let mut swept: Vec<f64> = kept.iter().flat_map(|(_, _, p)| p.iter().map(|q| q.0)).collect();
    swept.sort_by(f64::total_cmp);
    swept.dedup();
    let span = if swept.len() > 1 { swept[swept.len() - 1] - swept[0] } else { 1.0 };
    let gap = swept.windows(2).map(|w| w[1] - w[0]).fold(span, f64::min);
    let count = kept.len() as f64;
    let step =
        if kept.len() > 1 { (0.04 * span / count).min(0.012 * span).min(0.3 * gap / (count - 1.0)) } else { 0.0 };
    let drawn = kept
        .into_iter()
        .enumerate()
        .map(|(k, (index, label, points))| {
            let dx = (k as f64 - (count - 1.0) / 2.0) * step;
            let line = points.iter().map(|&(x, m, _)| (x + dx, m)).collect();
            let bars = points
                .iter()
                .filter(|p| p.2.is_finite() && p.2 != 0.0)
                .map(|&(x, m, s)| {
                    let clip = |v: f64| y_bounds.map_or(v, |(lo, hi)| v.clamp(lo, hi));
                    (x + dx, clip(m - s.abs()), clip(m + s.abs()))
                })
                .collect();
            Series { label, colour: colour(index), line, band: Vec::new(), bars, markers: true }
        })
        .collect();
    let figure = XyFigure {
        title,
        x_label,
        y_label,
        series: drawn,
        log_x,
        data_ticks: Some(swept),
        bounds: y_bounds,
        marks: &[],
        x_range: None,
        y_range: None,
        title_size: TITLE_SIZE,
    };
    render(path, &figure)
}

/// Robot trajectories over the arena seen from above, on equal scales (a square plot area, axes in
/// metres): walls as thick black segments, obstacles as grey discs, one colour per robot, an open
/// circle where each track starts and a filled square where it ends, and a legend beside the arena.
/// Figs 5.1a and 6.3.
pub fn trajectories(
    path: &Path,
    title: &str,
    arena: &ArenaDrawing,
    tracks: &[(String, Vec<(f64, f64)>)],
) -> Result<(), PlotError> {
    start(path)?;
    let [x0, y0, x1, y1] = arena.bounds;
    if !(arena.bounds.iter().all(|v| v.is_finite()) && x1 > x0 && y1 > y0) {
        return Err(bad(path, format!("the arena bounds {:?} are not [min_x, min_y, max_x, max_y]", arena.bounds)));
    }
    let drawn: Vec<Track> = tracks
        .iter()
        .enumerate()
        .map(|(index, (label, points))| Track {
            index,
            label,
            points: points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect(),
        })
        .filter(|track| !track.points.is_empty())
        .collect();
    if drawn.is_empty() {
        return Err(empty(path, "every track is empty"));
    }
    let mut entries: Vec<LegendEntry> = drawn
        .iter()
        .map(|t| LegendEntry { label: t.label.to_string(), colour: colour(t.index), swatch: Swatch::Line })
        .collect();
    entries.push(LegendEntry { label: "start".into(), colour: BLACK, swatch: Swatch::Start });
    entries.push(LegendEntry { label: "end".into(), colour: BLACK, swatch: Swatch::End });
    let ((x0, x1), (y0, y1), plot) = arena_view(arena.bounds);
    let x = Axis::new(x0, x1, (plot.0 / 75).max(3) as usize);
    let y = Axis::new(y0, y1, (plot.1 / 60).max(3) as usize);
    let y_area = y_label_area(&y);
    let legend_w = legend_size(&entries).0 as u32;
    let figure = ArenaFigure { title, arena, tracks: drawn, entries, x, y, plot, y_area, legend_w };
    render(path, &figure)
}

/// A 2-D histogram as a heat map: the fraction of all finite samples that fall in each cell, with a colour
/// bar; empty cells stay white. Points outside the ranges are not drawn but count in the total; a point
/// on the upper edge goes in the last cell. Fig 5.1b (x = step length in m, y = step angle in degrees).
#[allow(clippy::too_many_arguments)]
pub fn histogram_2d(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(f64, f64)],
    x_range: (f64, f64),
    y_range: (f64, f64),
    bins: (usize, usize),
) -> Result<(), PlotError> {
    start(path)?;
    for (name, (lo, hi)) in [("x", x_range), ("y", y_range)] {
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(bad(path, format!("the {name} range ({lo}, {hi}) must be finite and increasing")));
        }
    }
    if bins.0 == 0 || bins.1 == 0 {
        return Err(bad(path, format!("{} × {} bins: each count must be at least 1", bins.0, bins.1)));
    }
    let (nx, ny) = bins;
    let mut counts = vec![0usize; nx * ny];
    let mut total = 0usize;
    let mut inside = 0usize;
    for &(x, y) in points {
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        total += 1;
        let (Some(i), Some(j)) = (bin_of(x, x_range, nx), bin_of(y, y_range, ny)) else { continue };
        counts[i * ny + j] += 1;
        inside += 1;
    }
    if inside == 0 {
        return Err(empty(path, "no point falls inside the ranges"));
    }
    let dx = (x_range.1 - x_range.0) / nx as f64;
    let dy = (y_range.1 - y_range.0) / ny as f64;
    let mut cells = Vec::new();
    let mut top = 0.0f64;
    for i in 0..nx {
        for j in 0..ny {
            let c = counts[i * ny + j];
            if c > 0 {
                let fraction = c as f64 / total as f64;
                top = top.max(fraction);
                let x = x_range.0 + i as f64 * dx;
                let y = y_range.0 + j as f64 * dy;
                cells.push(([x, y, x + dx, y + dy], fraction));
            }
        }
    }
    let figure = HeatFigure {
        title,
        x_label,
        y_label,
        x: Axis::new(x_range.0, x_range.1, 8),
        y: Axis::new(y_range.0, y_range.1, 8),
        cells,
        scale: (0.0, top),
        scale_label: "fraction of samples",
    };
    render(path, &figure)
}

/// One panel of [`histograms`]: a label and the values whose distribution it shows.
pub struct Histogram {
    pub label: String,
    pub values: Vec<f64>,
    /// A sample without a spread to test (a deterministic evaluation's few distinct values): drawn
    /// without a normal curve, on a y axis of its own (labelled so), and left out of the others'
    /// shared axis, whose bars its spikes would otherwise flatten.
    pub degenerate: bool,
}

/// Small multiples of histograms over one x range (up to `columns` panels a row, all with the same
/// bins), each bar the fraction of the panel's finite values in its bin, with the normal density of
/// the panel's own mean and sd drawn over it as a line (what a one-sample test of normality compares
/// the sample with). Values outside the range count in the total but are not drawn; each panel is
/// titled with its label and its count. The panels share one y axis, scaled to their bars (and
/// curves, see [`histogram_top`]); a [`Histogram::degenerate`] panel has its own, without a curve.
/// Fig 10.1 (the distributions of 1000 a posteriori evaluations of a solution's fitness).
pub fn histograms(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Histogram],
    x_range: (f64, f64),
    bins: usize,
    columns: usize,
) -> Result<(), PlotError> {
    start(path)?;
    let (lo, hi) = x_range;
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(bad(path, format!("the x range ({lo}, {hi}) must be finite and increasing")));
    }
    if bins == 0 || columns == 0 {
        return Err(bad(path, format!("{bins} bins and {columns} columns: each must be at least 1")));
    }
    let mut shown = Vec::new();
    for h in panels {
        let finite: Vec<f64> = h.values.iter().copied().filter(|v| v.is_finite()).collect();
        if finite.is_empty() {
            continue;
        }
        let mut counts = vec![0usize; bins];
        for &v in &finite {
            if let Some(i) = bin_of(v, x_range, bins) {
                counts[i] += 1;
            }
        }
        let n = finite.len() as f64;
        let mean = finite.iter().sum::<f64>() / n;
        let sd = if finite.len() > 1 {
            (finite.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        let fractions = counts.iter().map(|&c| c as f64 / n).collect();
        shown.push(HistogramPanel {
            label: h.label.clone(),
            fractions,
            mean,
            sd,
            n: finite.len(),
            degenerate: h.degenerate,
        });
    }
    if shown.is_empty() {
        return Err(empty(path, "no panel has a finite value"));
    }
    let columns = columns.min(shown.len());
    let rows = shown.len().div_ceil(columns);
    let size = (WIDTH.max(360 * columns as u32), TITLE_BAND + 300 * rows as u32);
    render(path, &HistogramsFigure { title, x_label, panels: &shown, x_range, columns, size })
}

/// The top of a histogram figure's shared y axis from its tallest bar and
/// its tallest normal curve: the curves may raise it by a quarter at most,
/// so that one sample with almost no spread (a spike of a curve) cannot
/// flatten every other panel's bars; a taller curve is clipped.
fn histogram_top(bars: f64, curves: f64) -> f64 {
    curves.min(1.25 * bars).max(bars).min(1.0)
}

/// The peak of a panel's normal curve as a fraction per bin of `width`; 0 for a panel drawn
/// without one (no spread, or degenerate).
fn normal_peak(p: &HistogramPanel, width: f64) -> f64 {
    if p.sd > 0.0 && !p.degenerate { width / (p.sd * (std::f64::consts::TAU).sqrt()) } else { 0.0 }
}

/// The top of each panel's y axis: one shared by the panels that are not degenerate (from their
/// bars and curves, [`histogram_top`]), and each degenerate panel's own from its bars.
fn histogram_tops(panels: &[HistogramPanel], width: f64) -> Vec<f64> {
    let bars = |p: &HistogramPanel| p.fractions.iter().copied().fold(0.0f64, f64::max);
    let shared = panels.iter().filter(|p| !p.degenerate);
    let top = shared.clone().map(bars).fold(0.0f64, f64::max);
    let curves = shared.map(|p| normal_peak(p, width)).fold(0.0, f64::max);
    let shared_top = histogram_top(top, curves) * 1.1;
    panels.iter().map(|p| if p.degenerate { (bars(p) * 1.1).min(1.0) } else { shared_top }).collect()
}

struct HistogramPanel {
    label: String,
    fractions: Vec<f64>,
    mean: f64,
    sd: f64,
    n: usize,
    degenerate: bool,
}

struct HistogramsFigure<'a> {
    title: &'a str,
    x_label: &'a str,
    panels: &'a [HistogramPanel],
    x_range: (f64, f64),
    columns: usize,
    size: (u32, u32),
}

impl Figure for HistogramsFigure<'_> {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled(root, self.title)?;
        let rows = self.panels.len().div_ceil(self.columns);
        let cells = area.split_evenly((rows, self.columns));
        let (lo, hi) = self.x_range;
        let bins = self.panels[0].fractions.len();
        let width = (hi - lo) / bins as f64;
        let x = Axis::new(lo, hi, 5);
        for ((panel, cell), top) in self.panels.iter().zip(cells.iter()).zip(histogram_tops(self.panels, width)) {
            let (head, body) = cell.split_vertically(26);
            head.draw(&Text::new(
                format!("{} (n {})", panel.label, panel.n),
                ((head.dim_in_pixel().0 / 2) as i32, 6),
                text_style(LEGEND_SIZE, BLACK, HPos::Center, VPos::Top),
            ))?;
            let y = Axis::new(0.0, top, 5);
            let y_desc = if panel.degenerate { "fraction (own scale)" } else { "fraction" };
            let mut chart = build_chart(&body, &x, &y, X_AREA, y_label_area(&y))?;
            draw_mesh(&mut chart, &x, &y, self.x_label, y_desc)?;
            for (i, &f) in panel.fractions.iter().enumerate() {
                if f <= 0.0 {
                    continue;
                }
                let x0 = lo + i as f64 * width;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x0, 0.0), (x0 + width, f.min(y.hi))],
                    BOX_FILL.filled(),
                )))?;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x0, 0.0), (x0 + width, f.min(y.hi))],
                    BOX_EDGE.stroke_width(1),
                )))?;
            }
            if normal_peak(panel, width) > 0.0 {
                let curve: Vec<(f64, f64)> = (0..=200)
                    .map(|k| {
                        let v = lo + (hi - lo) * k as f64 / 200.0;
                        let z = (v - panel.mean) / panel.sd;
                        (v, (normal_peak(panel, width) * (-0.5 * z * z).exp()).min(y.hi))
                    })
                    .collect();
                chart.draw_series(std::iter::once(PathElement::new(curve, colour(3).stroke_width(2))))?;
            }
            let plot = chart.plotting_area().get_pixel_range();
            draw_frame(root, &plot)?;
        }
        Ok(())
    }
}

/// A matrix of values as coloured cells with each value printed (2 decimals), row labels on the left
/// and column labels underneath; NaN cells are grey with "-". Fig 6.4 (rows: arena learnt in, columns:
/// arena tested in).
pub fn matrix(
    path: &Path,
    title: &str,
    row_axis: &str,
    col_axis: &str,
    rows: &[String],
    cols: &[String],
    values: &[Vec<f64>],
) -> Result<(), PlotError> {
    start(path)?;
    if rows.is_empty() || cols.is_empty() {
        return Err(empty(path, "the matrix has no rows or no columns"));
    }
    if values.len() != rows.len() {
        return Err(bad(path, format!("{} row labels but {} rows of values", rows.len(), values.len())));
    }
    if let Some((i, row)) = values.iter().enumerate().find(|(_, r)| r.len() != cols.len()) {
        return Err(bad(path, format!("row {i} has {} values for {} columns", row.len(), cols.len())));
    }
    let figure = MatrixFigure { title, row_axis, col_axis, rows, cols, values };
    render(path, &figure)
}

/// Bars with optional ± error bars, one per label, each value printed above its bar. Tables 12.3 to
/// 12.5 (RMSE per method). A bar whose value is NaN is left out (its label stays).
pub fn bars(path: &Path, title: &str, y_label: &str, bars: &[Bar]) -> Result<(), PlotError> {
    start(path)?;
    if !bars.iter().any(|b| b.value.is_finite()) {
        return Err(empty(path, "no bar has a finite value"));
    }
    render(path, &BarFigure { title, y_label, bars })
}

/// A scalar field over a regular grid as a heat map with a colour scale: `z[i][j]` is the value at
/// `(xs[i], ys[j])`, each drawn as the cell around its grid point; `xs` and `ys` must increase. NaN
/// cells are left blank; `z_label` names what the colour bar measures. Fig 7.14 (the fitness landscape
/// of a two-parameter controller).
#[allow(clippy::too_many_arguments)]
pub fn landscape(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    z_label: &str,
    xs: &[f64],
    ys: &[f64],
    z: &[Vec<f64>],
) -> Result<(), PlotError> {
    start(path)?;
    if xs.is_empty() || ys.is_empty() {
        return Err(empty(path, "the grid has no x or no y values"));
    }
    if z.len() != xs.len() {
        return Err(bad(path, format!("{} x values but {} columns of z", xs.len(), z.len())));
    }
    if let Some((i, column)) = z.iter().enumerate().find(|(_, c)| c.len() != ys.len()) {
        return Err(bad(path, format!("z[{i}] has {} values for {} y values", column.len(), ys.len())));
    }
    for (name, values) in [("xs", xs), ("ys", ys)] {
        if values.iter().any(|v| !v.is_finite()) || values.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad(path, format!("{name} must be finite and strictly increasing")));
        }
    }
    let x_edges = edges(xs);
    let y_edges = edges(ys);
    let mut cells = Vec::new();
    for (i, column) in z.iter().enumerate() {
        for (j, &v) in column.iter().enumerate() {
            if v.is_finite() {
                cells.push(([x_edges[i], y_edges[j], x_edges[i + 1], y_edges[j + 1]], v));
            }
        }
    }
    if cells.is_empty() {
        return Err(empty(path, "every value of z is NaN"));
    }
    let (lo, hi) = min_max(cells.iter().map(|c| c.1));
    let figure = HeatFigure {
        title,
        x_label,
        y_label,
        x: Axis::new(x_edges[0], x_edges[xs.len()], 8),
        y: Axis::new(y_edges[0], y_edges[ys.len()], 8),
        cells,
        scale: (lo, hi),
        scale_label: z_label,
    };
    render(path, &figure)
}

// ---------------------------------------------------------------------------------------------
// Rendering machinery.

type Failure = Box<dyn std::error::Error + Send + Sync>;
type Drawn = Result<(), Failure>;

/// A backend whose errors can be boxed.
trait Canvas: DrawingBackend<ErrorType: 'static> {}
impl<T: DrawingBackend<ErrorType: 'static>> Canvas for T {}

/// Something that can be drawn on any backend.
trait Figure {
    fn size(&self) -> (u32, u32) {
        (WIDTH, HEIGHT)
    }
    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn;
}

enum Format {
    Png,
    Svg,
}

fn format_of(path: &Path) -> Result<Format, PlotError> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => Ok(Format::Png),
        Some("svg") => Ok(Format::Svg),
        _ => Err(PlotError::UnknownFormat { path: path.to_path_buf() }),
    }
}

/// Checks the file name and registers the embedded font (once per process).
fn start(path: &Path) -> Result<Format, PlotError> {
    let format = format_of(path)?;
    let ready =
        *FONT_READY.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES).is_ok());
    if !ready {
        return Err(draw_error(path, "the embedded DejaVu Sans font could not be loaded"));
    }
    Ok(format)
}

fn render(path: &Path, figure: &impl Figure) -> Result<(), PlotError> {
    let fail = |e: Failure| draw_error(path, e.to_string());
    let size = figure.size();
    match start(path)? {
        Format::Png => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(e.into()))?;
            figure.draw(&root).map_err(fail)?;
            root.present().map_err(|e| fail(e.into()))
        }
        Format::Svg => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(e.into()))?;
            figure.draw(&root).map_err(fail)?;
            root.present().map_err(|e| fail(e.into()))
        }
    }
}

fn bad(path: &Path, reason: String) -> PlotError {
    PlotError::BadData { path: path.to_path_buf(), reason }
}

fn empty(path: &Path, what: &str) -> PlotError {
    PlotError::Empty { path: path.to_path_buf(), what: what.to_string() }
}

fn draw_error(path: &Path, reason: impl Into<String>) -> PlotError {
    PlotError::Draw { path: path.to_path_buf(), reason: reason.into() }
}

fn colour(index: usize) -> RGBColor {
    PALETTE[index % PALETTE.len()]
}

fn font(size: f64) -> FontDesc<'static> {
    FontDesc::new(FontFamily::SansSerif, size, FontStyle::Normal)
}

fn text_style(size: f64, colour: RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle { font: font(size), color: colour.to_backend_color(), pos: Pos::new(h, v) }
}

/// Width of a text in pixels.
fn text_width(text: &str, size: f64) -> i32 {
    font(size).box_size(text).map(|(w, _)| w as i32).unwrap_or((text.chars().count() as f64 * size * 0.6) as i32)
}

fn min_max(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// The data range widened by 5% on each side; a constant gets a range around it.
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()) || span == 0.0 {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - d, hi + d)
    } else {
        (lo - 0.05 * span, hi + 0.05 * span)
    }
}

/// The cell of `v` among `n` equal cells over `range`, the upper edge in the last.
fn bin_of(v: f64, range: (f64, f64), n: usize) -> Option<usize> {
    if v < range.0 || v > range.1 {
        return None;
    }
    let i = ((v - range.0) / (range.1 - range.0) * n as f64).floor() as usize;
    Some(i.min(n - 1))
}

/// Cell edges around increasing grid points: halfway between neighbours, half a gap beyond the ends.
fn edges(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    if n == 1 {
        let d = if values[0] == 0.0 { 0.5 } else { values[0].abs() * 0.05 };
        return vec![values[0] - d, values[0] + d];
    }
    let mut out = Vec::with_capacity(n + 1);
    out.push(values[0] - (values[1] - values[0]) / 2.0);
    for w in values.windows(2) {
        out.push((w[0] + w[1]) / 2.0);
    }
    out.push(values[n - 1] + (values[n - 1] - values[n - 2]) / 2.0);
    out
}

/// Writes `v` with `decimals` decimals, without a minus sign on zero.
fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') { s[1..].to_string() } else { s }
}

/// The fewest decimals (up to 8) that write `v` exactly enough.
fn decimals_for(v: f64) -> usize {
    (0..8).find(|&d| ((v * 10f64.powi(d as i32)).round() - v * 10f64.powi(d as i32)).abs() < 1e-6).unwrap_or(8)
}

/// Decimals that give the largest of `values` three significant digits (for numbers printed on bars).
fn bar_decimals(values: impl Iterator<Item = f64>) -> usize {
    let largest = values.filter(|v| v.is_finite()).fold(0.0f64, |m, v| m.max(v.abs()));
    if largest == 0.0 { 0 } else { (2 - largest.log10().floor() as i32).clamp(0, 8) as usize }
}

/// One axis: its range, the values of its ticks and how to write them.
#[derive(Clone)]
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
    decimals: usize,
    /// The values are log10 of the real ones (ticks are written as 10^v).
    log: bool,
}

impl Axis {
    /// An axis over exactly `lo..hi` with at most about `max_ticks` round ticks.
    fn new(lo: f64, hi: f64, max_ticks: usize) -> Axis {
        let span = hi - lo;
        let raw = span / max_ticks.max(2) as f64;
        let angle_like = (90.0..=720.0).contains(&span) && lo % 45.0 == 0.0 && hi % 45.0 == 0.0;
        let step = if angle_like {
            *[15.0, 30.0, 45.0, 90.0, 180.0].iter().find(|&&s| s >= raw).unwrap_or(&180.0)
        } else {
            let magnitude = 10f64.powf(raw.log10().floor());
            [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * magnitude).find(|&s| s >= raw * (1.0 - 1e-9)).unwrap_or(raw)
        };
        let first = (lo / step - 1e-9).ceil() as i64;
        let last = (hi / step + 1e-9).floor() as i64;
        let decimals = decimals_for(step);
        let ticks =
            (first..=last).map(|k| fixed(k as f64 * step, decimals).parse().unwrap_or(k as f64 * step)).collect();
        Axis { lo, hi, ticks, decimals, log: false }
    }

    /// An axis over the data range plus 5% on each side.
    fn padded(lo: f64, hi: f64, max_ticks: usize) -> Axis {
        let (lo, hi) = padded(lo, hi);
        Axis::new(lo, hi, max_ticks)
    }

    fn label(&self, v: f64) -> String {
        if self.log {
            let real = 10f64.powf(v);
            fixed(real, decimals_for(real).min(4))
        } else {
            fixed(v, self.decimals)
        }
    }

    fn widest_label(&self) -> i32 {
        self.ticks.iter().map(|&t| text_width(&self.label(t), TICK_SIZE)).max().unwrap_or(0)
    }

    /// Drops ticks whose labels would touch their neighbours on an axis `pixels` long.
    fn thin_out(&mut self, pixels: f64) {
        let mut kept: Vec<f64> = Vec::new();
        let mut last_edge = f64::NEG_INFINITY;
        for &t in &self.ticks {
            let at = (t - self.lo) / (self.hi - self.lo) * pixels;
            let half = text_width(&self.label(t), TICK_SIZE) as f64 / 2.0;
            if at - half >= last_edge + 10.0 {
                kept.push(t);
                last_edge = at + half;
            }
        }
        self.ticks = kept;
    }
}

/// An axis is its own plotters coordinate: linear over `lo..hi`, with bold key points at its ticks
/// (and no light ones, so no minor grid).
impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = (v - self.lo) / (self.hi - self.lo);
        let length = f64::from(limit.1 - limit.0);
        if !t.is_finite() {
            return limit.0;
        }
        limit.0 + (length * t).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() { Vec::new() } else { self.ticks.clone() }
    }

    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

/// Width of the label area left of a plot whose y axis is `axis`, with its description.
fn y_label_area(axis: &Axis) -> u32 {
    (axis.widest_label() + 8 + 8 + DESC_SIZE as i32 + 8) as u32
}

type Coords = Cartesian2d<Axis, Axis>;

/// Margins of a chart inside its area: top, right, bottom, left.
const MARGIN: (u32, u32, u32, u32) = (8, 25, 8, 10);

fn build_chart<'a, DB: Canvas>(
    area: &'a DrawingArea<DB, Shift>,
    x: &Axis,
    y: &Axis,
    x_area: u32,
    y_area: u32,
) -> Result<ChartContext<'a, DB, Coords>, Failure> {
    let chart = ChartBuilder::on(area)
        .margin_top(MARGIN.0)
        .margin_right(MARGIN.1)
        .margin_bottom(MARGIN.2)
        .margin_left(MARGIN.3)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x.clone(), y.clone())?;
    Ok(chart)
}

fn draw_mesh<DB: Canvas>(
    chart: &mut ChartContext<'_, DB, Coords>,
    x: &Axis,
    y: &Axis,
    x_desc: &str,
    y_desc: &str,
) -> Drawn {
    let x_format = |v: &f64| x.label(*v);
    let y_format = |v: &f64| y.label(*v);
    // A long y description on a short plot (a panel of small multiples) is
    // written smaller rather than past the plot's ends.
    let (plot_w, plot_h) = chart.plotting_area().dim_in_pixel();
    let mut desc = DESC_SIZE;
    while desc > 11.0 && (text_width(y_desc, desc) > plot_h as i32 + 40 || text_width(x_desc, desc) > plot_w as i32) {
        desc -= 1.0;
    }
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(font(TICK_SIZE))
        .axis_desc_style(font(desc))
        .x_label_formatter(&x_format)
        .y_label_formatter(&y_format)
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK)
        .draw()?;
    Ok(())
}

/// Draws the frame around the plotting area (the mesh draws only the left and bottom axes).
fn draw_frame<DB: Canvas>(root: &DrawingArea<DB, Shift>, plot: &(Range<i32>, Range<i32>)) -> Drawn {
    let (xs, ys) = plot;
    root.draw(&Rectangle::new([(xs.start, ys.start), (xs.end - 1, ys.end - 1)], BLACK.stroke_width(1)))?;
    Ok(())
}

/// Draws the title centred in the band at the top and returns the area under it.
fn titled<DB: Canvas>(root: &DrawingArea<DB, Shift>, title: &str) -> Result<DrawingArea<DB, Shift>, Failure> {
    titled_at(root, title, TITLE_SIZE)
}

/// [`titled`] with the largest text size to try.
fn titled_at<DB: Canvas>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    largest: f64,
) -> Result<DrawingArea<DB, Shift>, Failure> {
    let (w, _) = root.dim_in_pixel();
    let (band, rest) = root.split_vertically(TITLE_BAND);
    let mut size = largest;
    while size > 12.0 && text_width(title, size) > w as i32 - 20 {
        size -= 1.0;
    }
    let style = text_style(size, BLACK, HPos::Center, VPos::Center);
    band.draw(&Text::new(title.to_string(), (w as i32 / 2, TITLE_BAND as i32 / 2 + 2), style))?;
    Ok(rest)
}

// ---------------------------------------------------------------------------------------------
// Legends, and where to put them.

#[derive(Clone, Copy)]
enum Swatch {
    Line,
    Band,
    LineMarker,
    Start,
    End,
}

struct LegendEntry {
    label: String,
    colour: RGBColor,
    swatch: Swatch,
}

const LEGEND_ROW: i32 = 22;
const LEGEND_PAD: i32 = 8;
const SWATCH_W: i32 = 30;

fn legend_size(entries: &[LegendEntry]) -> (i32, i32) {
    let text = entries.iter().map(|e| text_width(&e.label, LEGEND_SIZE)).max().unwrap_or(0);
    (2 * LEGEND_PAD + SWATCH_W + 8 + text, 2 * LEGEND_PAD + entries.len() as i32 * LEGEND_ROW - 4)
}

fn draw_legend<DB: Canvas>(root: &DrawingArea<DB, Shift>, entries: &[LegendEntry], (x, y): (i32, i32)) -> Drawn {
    let (w, h) = legend_size(entries);
    root.draw(&Rectangle::new([(x, y), (x + w, y + h)], WHITE.mix(0.9).filled()))?;
    root.draw(&Rectangle::new([(x, y), (x + w, y + h)], RGBColor(150, 150, 150).stroke_width(1)))?;
    for (k, entry) in entries.iter().enumerate() {
        let cy = y + LEGEND_PAD + k as i32 * LEGEND_ROW + (LEGEND_ROW - 4) / 2;
        let (sx0, sx1) = (x + LEGEND_PAD, x + LEGEND_PAD + SWATCH_W);
        let c = entry.colour;
        match entry.swatch {
            Swatch::Line | Swatch::LineMarker | Swatch::Band => {
                if let Swatch::Band = entry.swatch {
                    root.draw(&Rectangle::new([(sx0, cy - 7), (sx1, cy + 7)], c.mix(0.2).filled()))?;
                }
                root.draw(&PathElement::new(vec![(sx0, cy), (sx1, cy)], c.stroke_width(2)))?;
                if let Swatch::LineMarker = entry.swatch {
                    root.draw(&Circle::new(((sx0 + sx1) / 2, cy), 4, c.filled()))?;
                }
            }
            Swatch::Start => {
                root.draw(&Circle::new(((sx0 + sx1) / 2, cy), 5, WHITE.filled()))?;
                root.draw(&Circle::new(((sx0 + sx1) / 2, cy), 5, c.stroke_width(2)))?;
            }
            Swatch::End => {
                let m = (sx0 + sx1) / 2;
                root.draw(&Rectangle::new([(m - 5, cy - 5), (m + 5, cy + 5)], c.filled()))?;
            }
        }
        let style = text_style(LEGEND_SIZE, BLACK, HPos::Left, VPos::Center);
        root.draw(&Text::new(entry.label.clone(), (sx1 + 8, cy), style))?;
    }
    Ok(())
}

/// Which parts of a plotting area are covered by data, on a grid of 4-pixel cells.
struct Occupancy {
    x0: i32,
    y0: i32,
    cols: i32,
    rows: i32,
    cells: Vec<bool>,
}

const CELL: i32 = 4;

impl Occupancy {
    fn new(plot: &(Range<i32>, Range<i32>)) -> Occupancy {
        let cols = (plot.0.end - plot.0.start) / CELL + 1;
        let rows = (plot.1.end - plot.1.start) / CELL + 1;
        Occupancy { x0: plot.0.start, y0: plot.1.start, cols, rows, cells: vec![false; (cols * rows) as usize] }
    }

    fn mark(&mut self, (x, y): (i32, i32)) {
        let (c, r) = ((x - self.x0).div_euclid(CELL), (y - self.y0).div_euclid(CELL));
        if (0..self.cols).contains(&c) && (0..self.rows).contains(&r) {
            self.cells[(r * self.cols + c) as usize] = true;
        }
    }

    fn mark_line(&mut self, a: (i32, i32), b: (i32, i32)) {
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) / 2).max(1);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            self.mark((
                (a.0 as f64 + t * (b.0 - a.0) as f64).round() as i32,
                (a.1 as f64 + t * (b.1 - a.1) as f64).round() as i32,
            ));
        }
    }

    fn mark_column(&mut self, x: i32, y_a: i32, y_b: i32) {
        let mut y = y_a.min(y_b);
        while y <= y_a.max(y_b) {
            self.mark((x, y));
            y += CELL / 2;
        }
    }

    /// How many covered cells a box at `(x, y)` of size `(w, h)` would hide.
    fn count(&self, (x, y): (i32, i32), (w, h): (i32, i32)) -> usize {
        let c0 = ((x - self.x0) / CELL).max(0);
        let c1 = ((x + w - self.x0) / CELL).min(self.cols - 1);
        let r0 = ((y - self.y0) / CELL).max(0);
        let r1 = ((y + h - self.y0) / CELL).min(self.rows - 1);
        let mut n = 0;
        for r in r0..=r1 {
            for c in c0..=c1 {
                n += usize::from(self.cells[(r * self.cols + c) as usize]);
            }
        }
        n
    }
}

/// The place for a legend of `size` in the plotting area that hides the fewest covered cells, trying
/// the corners first, and how many it hides.
fn best_place(occupancy: &Occupancy, plot: &(Range<i32>, Range<i32>), size: (i32, i32)) -> ((i32, i32), usize) {
    let inset = 10;
    let (xs, ys) = plot;
    let left = xs.start + inset;
    let right = xs.end - inset - size.0;
    let centre = (xs.start + xs.end - size.0) / 2;
    let top = ys.start + inset;
    let bottom = ys.end - inset - size.1;
    let middle = (ys.start + ys.end - size.1) / 2;
    let candidates = [
        (right, top),
        (left, top),
        (right, bottom),
        (left, bottom),
        (centre, top),
        (centre, bottom),
        (right, middle),
        (left, middle),
    ];
    let mut best = (candidates[0], usize::MAX);
    for place in candidates {
        // Leave a few pixels of air around the legend.
        let hidden = occupancy.count((place.0 - 4, place.1 - 4), (size.0 + 8, size.1 + 8));
        if hidden < best.1 {
            best = (place, hidden);
        }
    }
    best
}

// ---------------------------------------------------------------------------------------------
// Line charts: learning curves and sweeps.

struct Series {
    label: String,
    colour: RGBColor,
    /// The line, sorted by x.
    line: Vec<(f64, f64)>,
    /// A band `(x, low, high)`, sorted by x.
    band: Vec<(f64, f64, f64)>,
    /// Error bars `(x, low, high)`.
    bars: Vec<(f64, f64, f64)>,
    markers: bool,
}

struct XyFigure<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: Vec<Series>,
    log_x: bool,
    /// The swept x values, where x ticks go when there are few of them (rather than at round numbers).
    data_ticks: Option<Vec<f64>>,
    /// The range of a bounded metric: the y axis stays inside it.
    bounds: Option<(f64, f64)>,
    marks: &'a [Mark],
    /// The data ranges all panels of a figure share (else this figure's own).
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    title_size: f64,
}

/// The y range of the series: lines, bands and error bars.
fn extent_of<'s>(series: impl Iterator<Item = &'s Series>) -> (f64, f64) {
    min_max(series.flat_map(|s| {
        s.line
            .iter()
            .map(|p| p.1)
            .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
            .chain(s.bars.iter().flat_map(|b| [b.1, b.2]))
    }))
}

impl XyFigure<'_> {
    fn x_axis(&self, pixels: f64) -> Axis {
        let xs = || self.series.iter().flat_map(|s| s.line.iter().map(|p| p.0));
        let (lo, hi) = self.x_range.unwrap_or_else(|| min_max(xs()));
        let mut axis = Axis::padded(lo, hi, (pixels / 90.0).max(2.0) as usize);
        axis.log = self.log_x;
        match &self.data_ticks {
            Some(values) if values.len() <= 12 => {
                axis.ticks = values.clone();
                if !self.log_x {
                    axis.decimals = values.iter().map(|&t| decimals_for(t)).max().unwrap_or(0).min(4);
                }
            }
            _ if self.log_x => axis.ticks = log_ticks(axis.lo, axis.hi),
            _ => {}
        }
        axis.thin_out(pixels);
        axis
    }

    /// The y axis: the data range plus 5 %, inside the metric's bounds.
    fn y_axis(&self, plot_h: f64) -> Axis {
        let (lo, hi) = self.y_range.unwrap_or_else(|| extent_of(self.series.iter()));
        let (mut lo, mut hi) = padded(lo, hi);
        if let Some((b_lo, b_hi)) = self.bounds {
            (lo, hi) = (lo.max(b_lo), hi.min(b_hi));
            if hi <= lo {
                (lo, hi) = (b_lo, b_hi);
            }
        }
        Axis::new(lo, hi, (plot_h / 42.0).max(2.0) as usize)
    }

    /// Marks where the data are drawn.
    fn occupancy(&self, chart: &ChartContext<'_, impl Canvas, Coords>, plot: &(Range<i32>, Range<i32>)) -> Occupancy {
        let mut occupancy = Occupancy::new(plot);
        for s in &self.series {
            let px = |p: (f64, f64)| chart.backend_coord(&p);
            for w in s.line.windows(2) {
                occupancy.mark_line(px(w[0]), px(w[1]));
            }
            for &p in &s.line {
                let (x, y) = px(p);
                for d in [-4, 0, 4] {
                    occupancy.mark((x + d, y));
                    occupancy.mark((x, y + d));
                }
            }
            for w in s.band.windows(2) {
                let (a, b) = (w[0], w[1]);
                let (xa, xb) = (px((a.0, a.1)).0, px((b.0, b.1)).0);
                let steps = ((xb - xa).abs() / 2).max(1);
                for k in 0..=steps {
                    let t = k as f64 / steps as f64;
                    let x = a.0 + t * (b.0 - a.0);
                    let low = px((x, a.1 + t * (b.1 - a.1)));
                    let high = px((x, a.2 + t * (b.2 - a.2)));
                    occupancy.mark_column(low.0, low.1, high.1);
                }
            }
            for &(x, low, high) in &s.bars {
                let (a, b) = (px((x, low)), px((x, high)));
                occupancy.mark_column(a.0, a.1, b.1);
            }
        }
        occupancy
    }

    /// Draws the figure into `area`, a part of `root` (the whole picture, whose pixels are the
    /// backend's: frames and legends are placed in those). A legend goes in the corner of the plot
    /// that hides the least data; where every corner would hide some, beside the plot (or above it,
    /// when it is too wide), never over the data and never by stretching the axis.
    fn draw_in<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>, area: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled_at(area, self.title, self.title_size)?;
        let (w, h) = area.dim_in_pixel();
        let entries: Vec<LegendEntry> = self
            .series
            .iter()
            .map(|s| {
                let swatch = if !s.band.is_empty() {
                    Swatch::Band
                } else if s.markers {
                    Swatch::LineMarker
                } else {
                    Swatch::Line
                };
                LegendEntry { label: s.label.clone(), colour: s.colour, swatch }
            })
            .collect();
        let legend = legend_size(&entries);
        let with_legend = self.series.len() > 1;
        // Where the legend goes when no corner is free.
        enum Outside {
            No,
            Right,
            Above,
        }
        let mut outside = Outside::No;
        let mut place = None;
        let plot_h = |h: u32| (h - X_AREA - MARGIN.0 - MARGIN.2) as f64;
        if with_legend {
            let y = self.y_axis(plot_h(h));
            let y_area = y_label_area(&y);
            let x = self.x_axis((w - y_area - MARGIN.1 - MARGIN.3) as f64);
            let probe = build_chart(&area, &x, &y, X_AREA, y_area)?;
            let plot = probe.plotting_area().get_pixel_range();
            let (spot, hidden) = best_place(&self.occupancy(&probe, &plot), &plot, legend);
            if hidden == 0 {
                place = Some(spot);
            } else if (legend.0 as u32) < w * 2 / 5 {
                outside = Outside::Right;
            } else {
                outside = Outside::Above;
            }
        }
        let (chart_area, legend_at) = match outside {
            Outside::No => (area.clone(), None),
            Outside::Right => {
                let (left, right) = area.split_horizontally(w - legend.0 as u32 - 8);
                let (bx, by) = right.get_base_pixel();
                (left, Some((bx, by + MARGIN.0 as i32)))
            }
            Outside::Above => {
                let (top, rest) = area.split_vertically(legend.1 as u32 + 8);
                let (bx, by) = top.get_base_pixel();
                let (tw, _) = top.dim_in_pixel();
                (rest, Some((bx + (tw as i32 - legend.0) / 2, by)))
            }
        };
        let (cw, ch) = chart_area.dim_in_pixel();
        let y = self.y_axis(plot_h(ch));
        let y_area = y_label_area(&y);
        let x = self.x_axis((cw - y_area - MARGIN.1 - MARGIN.3) as f64);
        let mut chart = build_chart(&chart_area, &x, &y, X_AREA, y_area)?;
        let plot = chart.plotting_area().get_pixel_range();
        if let Some(spot) = legend_at {
            place = Some(spot);
        }
        draw_mesh(&mut chart, &x, &y, self.x_label, self.y_label)?;
        for s in &self.series {
            if s.band.len() > 1 {
                let mut outline: Vec<(f64, f64)> = s.band.iter().map(|b| (b.0, b.2)).collect();
                outline.extend(s.band.iter().rev().map(|b| (b.0, b.1)));
                chart.draw_series(std::iter::once(Polygon::new(outline, s.colour.mix(0.18).filled())))?;
            } else if let Some(&(bx, low, high)) = s.band.first() {
                chart.draw_series(std::iter::once(PathElement::new(vec![(bx, low), (bx, high)], s.colour.mix(0.4))))?;
            }
        }
        let cap = (x.hi - x.lo) * 5.0 / (plot.0.end - plot.0.start).max(1) as f64;
        for s in &self.series {
            let style = s.colour.stroke_width(2);
            for &(bx, low, high) in &s.bars {
                chart.draw_series(std::iter::once(PathElement::new(vec![(bx, low), (bx, high)], style)))?;
                for end in [low, high] {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(bx - cap, end), (bx + cap, end)],
                        style,
                    )))?;
                }
            }
            chart.draw_series(LineSeries::new(s.line.iter().copied(), s.colour.stroke_width(2)))?;
            if s.markers || s.line.len() == 1 {
                chart.draw_series(s.line.iter().map(|&p| Circle::new(p, 4, s.colour.filled())))?;
            }
        }
        for mark in self.marks.iter().filter(|m| m.x.is_finite() && m.x >= x.lo && m.x <= x.hi) {
            let style = ShapeStyle { color: BLACK.mix(0.7), filled: false, stroke_width: 2 };
            chart.draw_series(DashedLineSeries::new(vec![(mark.x, y.lo), (mark.x, y.hi)], 8, 6, style))?;
            let (px, py) = chart.backend_coord(&(mark.x, y.hi));
            let text = text_style(TICK_SIZE, BLACK, HPos::Left, VPos::Top);
            root.draw(&Text::new(mark.label.clone(), (px + 5, py + 4), text))?;
        }
        draw_frame(root, &plot)?;
        if with_legend && let Some(spot) = place {
            draw_legend(root, &entries, spot)?;
        }
        Ok(())
    }
}

/// Ticks at 1, 2 and 5 times powers of ten within a log10 range.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut ticks = Vec::new();
    for decade in (lo.floor() as i32 - 1)..=(hi.ceil() as i32) {
        for m in [1.0, 2.0, 5.0] {
            let v = (m * 10f64.powi(decade)).log10();
            if v >= lo && v <= hi {
                ticks.push(v);
            }
        }
    }
    ticks
}

impl Figure for XyFigure<'_> {
    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        self.draw_in(root, root)
    }
}

/// Small multiples: panels of the same axes under one title, in rows of up to three.
struct PanelsFigure<'a> {
    title: &'a str,
    panels: Vec<XyFigure<'a>>,
}

impl PanelsFigure<'_> {
    /// Rows and columns of the layout.
    fn grid(&self) -> (usize, usize) {
        let n = self.panels.len();
        let cols = match n {
            0..=3 => n.max(1),
            4 => 2,
            _ => 3,
        };
        (n.div_ceil(cols), cols)
    }
}

impl Figure for PanelsFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let (rows, cols) = self.grid();
        (PANEL.0 * cols as u32, TITLE_BAND + PANEL.1 * rows as u32)
    }

    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let rest = titled(root, self.title)?;
        let areas = rest.split_evenly(self.grid());
        for (panel, area) in self.panels.iter().zip(&areas) {
            panel.draw_in(root, area)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Categories along x: box plots and bars.

/// Labels under categorical slots, wrapped to fit their slot, with a second text (such as n) under each.
struct CategoryLabels {
    lines: Vec<Vec<String>>,
    size: f64,
}

impl CategoryLabels {
    fn new(labels: &[String], slot: f64) -> CategoryLabels {
        let room = (slot - 8.0).max(20.0) as i32;
        for size in [16.0, 15.0, 14.0, 13.0, 12.0] {
            let lines: Vec<Vec<String>> = labels.iter().map(|l| wrap(l, room, size)).collect();
            let fits = lines.iter().flatten().all(|line| text_width(line, size) <= room);
            if (fits && lines.iter().all(|l| l.len() <= 3)) || size == 12.0 {
                return CategoryLabels { lines, size };
            }
        }
        unreachable!("the last size is always accepted")
    }

    fn height(&self) -> u32 {
        let rows = self.lines.iter().map(Vec::len).max().unwrap_or(1) as u32;
        rows * (self.size as u32 + 4) + 16
    }

    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>, centres: &[i32], top: i32) -> Drawn {
        let step = self.size as i32 + 4;
        for (lines, &x) in self.lines.iter().zip(centres) {
            for (k, line) in lines.iter().enumerate() {
                let colour =
                    if k + 1 == lines.len() && line.starts_with("n = ") { RGBColor(90, 90, 90) } else { BLACK };
                let style = text_style(self.size, colour, HPos::Center, VPos::Top);
                root.draw(&Text::new(line.clone(), (x, top + 8 + k as i32 * step), style))?;
            }
        }
        Ok(())
    }
}

/// Splits a text into lines no wider than `room` pixels, at spaces; a word
/// too wide for a line is split after its `=` ("environment=" over
/// "mixed-cylinders,"), and a part still too wide stays whole.
fn wrap(text: &str, room: i32, size: f64) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for paragraph in text.split('\n') {
        let mut line = String::new();
        let words = paragraph.split_whitespace().flat_map(|word| {
            let parts: Vec<&str> =
                if text_width(word, size) > room { word.split_inclusive('=').collect() } else { vec![word] };
            parts
        });
        for word in words {
            let candidate = if line.is_empty() { word.to_string() } else { format!("{line} {word}") };
            if text_width(&candidate, size) <= room || line.is_empty() {
                line = candidate;
            } else {
                lines.push(std::mem::replace(&mut line, word.to_string()));
            }
        }
        lines.push(line);
    }
    lines
}

fn box_figure(
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    boxes: &[BoxStats],
    points: &[Vec<f64>],
    bounds: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let mut any = false;
    for b in boxes {
        let five = [b.min, b.q1, b.median, b.q3, b.max];
        if five.iter().all(|v| v.is_finite()) {
            if five.windows(2).any(|w| w[1] < w[0]) {
                return Err(bad(
                    path,
                    format!(
                        "box '{}' needs min ≤ q1 ≤ median ≤ q3 ≤ max, got {}, {}, {}, {}, {}",
                        b.label, b.min, b.q1, b.median, b.q3, b.max
                    ),
                ));
            }
            any = true;
        }
    }
    if !any && !points.iter().flatten().any(|v| v.is_finite()) {
        return Err(empty(path, "no box has finite statistics"));
    }
    render(path, &BoxFigure { title, x_label, y_label, boxes, points, bounds })
}

struct BoxFigure<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    boxes: &'a [BoxStats],
    points: &'a [Vec<f64>],
    bounds: Option<(f64, f64)>,
}

/// A deterministic spread in -0.5..0.5 for the k-th dot of a box (golden-ratio sequence).
fn jitter(k: usize) -> f64 {
    ((k as f64 + 0.5) * 0.618_033_988_749_895).fract() - 0.5
}

/// The vertical axis of a categorical chart and the area left of it: the data range plus 5 %,
/// inside `bounds` when the metric has them.
fn category_axes(lo: f64, hi: f64, plot_h: f64, bounds: Option<(f64, f64)>) -> (Axis, u32) {
    let (mut lo, mut hi) = padded(lo, hi);
    if let Some((b_lo, b_hi)) = bounds {
        (lo, hi) = (lo.max(b_lo), hi.min(b_hi));
        if hi <= lo {
            (lo, hi) = (b_lo, b_hi);
        }
    }
    let y = Axis::new(lo, hi, (plot_h / 42.0).max(2.0) as usize);
    let area = y_label_area(&y);
    (y, area)
}

/// Room under a box for its label: a plot of many boxes is wider than
/// [`WIDTH`] rather than crowding their labels into each other.
const BOX_SLOT: u32 = 100;

impl Figure for BoxFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (WIDTH.max(140 + BOX_SLOT * self.boxes.len() as u32), HEIGHT)
    }

    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled(root, self.title)?;
        let (w, h) = area.dim_in_pixel();
        let n = self.boxes.len();
        let finite = |b: &BoxStats| [b.min, b.q1, b.median, b.q3, b.max].iter().all(|v| v.is_finite());
        let values = self
            .boxes
            .iter()
            .filter(|b| finite(b))
            .flat_map(|b| [b.min, b.max])
            .chain(self.points.iter().flatten().copied());
        let (lo, hi) = min_max(values);
        let labels: Vec<String> = self.boxes.iter().map(|b| b.label.clone()).collect();
        let (_, y_area) = category_axes(lo, hi, (h - 120) as f64, self.bounds);
        let slot = (w - y_area - MARGIN.1 - MARGIN.3) as f64 / n.max(1) as f64;
        let mut names = CategoryLabels::new(&labels, slot);
        let common_n = common_n(self.boxes);
        if common_n.is_none() {
            for (lines, b) in names.lines.iter_mut().zip(self.boxes) {
                lines.push(format!("n = {}", b.n));
            }
        }
        let common_row = if common_n.is_some() { names.size as u32 + 8 } else { 0 };
        let desc_row = if self.x_label.is_empty() { 0 } else { DESC_SIZE as u32 + 10 };
        let x_area = names.height() + desc_row + common_row;
        let plot_h = (h - x_area - MARGIN.0 - MARGIN.2) as f64;
        let (y, final_area) = category_axes(lo, hi, plot_h, self.bounds);
        let y_area = final_area.max(y_area);
        let x = Axis { lo: -0.5, hi: n as f64 - 0.5, ticks: Vec::new(), decimals: 0, log: false };
        let mut chart = build_chart(&area, &x, &y, x_area, y_area)?;
        draw_mesh(&mut chart, &x, &y, "", self.y_label)?;
        let half = 0.25;
        for (i, b) in self.boxes.iter().enumerate() {
            if !finite(b) {
                continue;
            }
            let c = i as f64;
            let edge = BOX_EDGE.stroke_width(2);
            for (from, to) in [(b.min, b.q1), (b.q3, b.max)] {
                chart.draw_series(std::iter::once(PathElement::new(vec![(c, from), (c, to)], edge)))?;
            }
            for end in [b.min, b.max] {
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(c - half / 2.0, end), (c + half / 2.0, end)],
                    edge,
                )))?;
            }
            chart.draw_series(std::iter::once(Rectangle::new(
                [(c - half, b.q3), (c + half, b.q1)],
                BOX_FILL.filled(),
            )))?;
            chart.draw_series(std::iter::once(Rectangle::new([(c - half, b.q3), (c + half, b.q1)], edge)))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(c - half, b.median), (c + half, b.median)],
                RGBColor(200, 40, 30).stroke_width(3),
            )))?;
        }
        for (i, values) in self.points.iter().enumerate() {
            let dots = values
                .iter()
                .filter(|v| v.is_finite())
                .enumerate()
                .map(|(k, &v)| Circle::new((i as f64 + 0.32 * jitter(k), v), 3, BLACK.mix(0.55).filled()));
            chart.draw_series(dots)?;
        }
        let plot = chart.plotting_area().get_pixel_range();
        draw_frame(root, &plot)?;
        let centres: Vec<i32> = (0..n).map(|i| chart.backend_coord(&(i as f64, y.lo)).0).collect();
        names.draw(root, &centres, plot.1.end)?;
        let middle = (plot.0.start + plot.0.end) / 2;
        if !self.x_label.is_empty() {
            let style = text_style(DESC_SIZE, BLACK, HPos::Center, VPos::Top);
            root.draw(&Text::new(self.x_label.to_string(), (middle, plot.1.end + names.height() as i32 - 4), style))?;
        }
        if let Some(each) = common_n {
            let style = text_style(names.size, RGBColor(90, 90, 90), HPos::Center, VPos::Top);
            let at = (middle, plot.1.end + (names.height() + desc_row) as i32 - 4);
            root.draw(&Text::new(format!("n = {each} per box"), at, style))?;
        }
        Ok(())
    }
}

/// The n of every box when they all have the same and there are several: then it is written once
/// under them all (sixteen "n = 2000" side by side only repeat each other), else under each box.
fn common_n(boxes: &[BoxStats]) -> Option<usize> {
    let first = boxes.first()?.n;
    (boxes.len() > 1 && boxes.iter().all(|b| b.n == first)).then_some(first)
}

struct BarFigure<'a> {
    title: &'a str,
    y_label: &'a str,
    bars: &'a [Bar],
}

impl Figure for BarFigure<'_> {
    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled(root, self.title)?;
        let (w, h) = area.dim_in_pixel();
        let n = self.bars.len();
        let error = |b: &Bar| b.error.filter(|e| e.is_finite()).map_or(0.0, f64::abs);
        let tops =
            self.bars.iter().filter(|b| b.value.is_finite()).flat_map(|b| [b.value - error(b), b.value + error(b)]);
        let (lo, hi) = min_max(tops.chain([0.0]));
        let labels: Vec<String> = self.bars.iter().map(|b| b.label.clone()).collect();
        let (probe, probe_area) = category_axes(lo, hi, (h - 100) as f64, None);
        let slot = (w - probe_area.max(y_label_area(&probe)) - MARGIN.1 - MARGIN.3) as f64 / n.max(1) as f64;
        let names = CategoryLabels::new(&labels, slot);
        let x_area = names.height();
        let plot_h = (h - x_area - MARGIN.0 - MARGIN.2) as f64;
        // Bars start at zero; leave room above (and below, for negative values) for the printed values.
        let span = (hi - lo).max(1e-12);
        let text_room = span * (TICK_SIZE + 10.0) / plot_h.max(1.0);
        let y_lo = if lo < 0.0 { lo - 0.05 * span - text_room } else { 0.0 };
        let y_hi = if hi > 0.0 { hi + 0.05 * span + text_room } else { 0.0 };
        let (y_lo, y_hi) = if y_hi > y_lo { (y_lo, y_hi) } else { (0.0, 1.0) };
        let y = Axis::new(y_lo, y_hi, (plot_h / 42.0).max(2.0) as usize);
        let y_area = y_label_area(&y);
        let x = Axis { lo: -0.5, hi: n as f64 - 0.5, ticks: Vec::new(), decimals: 0, log: false };
        let mut chart = build_chart(&area, &x, &y, x_area, y_area)?;
        draw_mesh(&mut chart, &x, &y, "", self.y_label)?;
        let half = 0.3;
        let cap = 0.08;
        let decimals = bar_decimals(self.bars.iter().map(|b| b.value));
        // The printed values: with their errors if they fit over their bars at some size, else alone.
        let slot = chart.backend_coord(&(1.0, 0.0)).0 - chart.backend_coord(&(0.0, 0.0)).0;
        let written = |b: &Bar, with_error: bool| match b.error.filter(|e| e.is_finite() && with_error) {
            Some(e) => format!("{} ± {}", fixed(b.value, decimals), fixed(e.abs(), decimals)),
            None => fixed(b.value, decimals),
        };
        let (with_error, size) =
            [(true, 16.0), (true, 14.0), (true, 12.0), (false, 16.0), (false, 14.0), (false, 12.0)]
                .into_iter()
                .find(|&(with_error, size)| {
                    self.bars.iter().all(|b| text_width(&written(b, with_error), size) <= slot - 6)
                })
                .unwrap_or((false, 12.0));
        for (i, b) in self.bars.iter().enumerate() {
            let c = i as f64;
            if !b.value.is_finite() {
                let (px, py) = chart.backend_coord(&(c, 0.0));
                let style = text_style(size, RGBColor(110, 110, 110), HPos::Center, VPos::Bottom);
                root.draw(&Text::new("no value", (px, py - 4), style))?;
                continue;
            }
            let fill = colour(0);
            chart
                .draw_series(std::iter::once(Rectangle::new([(c - half, b.value), (c + half, 0.0)], fill.filled())))?;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(c - half, b.value), (c + half, 0.0)],
                RGBColor(20, 60, 100).stroke_width(1),
            )))?;
            let e = error(b);
            if e > 0.0 {
                let style = BLACK.stroke_width(2);
                let (low, high) = (b.value - e, b.value + e);
                chart.draw_series(std::iter::once(PathElement::new(vec![(c, low), (c, high)], style)))?;
                for end in [low, high] {
                    chart
                        .draw_series(std::iter::once(PathElement::new(vec![(c - cap, end), (c + cap, end)], style)))?;
                }
            }
            let (anchor, v_pos, dy) =
                if b.value >= 0.0 { (b.value + e, VPos::Bottom, -4) } else { (b.value - e, VPos::Top, 4) };
            let (px, py) = chart.backend_coord(&(c, anchor));
            root.draw(&Text::new(written(b, with_error), (px, py + dy), text_style(size, BLACK, HPos::Center, v_pos)))?;
        }
        if y_lo < 0.0 {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x.lo, 0.0), (x.hi, 0.0)],
                BLACK.stroke_width(1),
            )))?;
        }
        let plot = chart.plotting_area().get_pixel_range();
        draw_frame(root, &plot)?;
        let centres: Vec<i32> = (0..n).map(|i| chart.backend_coord(&(i as f64, y.lo)).0).collect();
        names.draw(root, &centres, plot.1.end)?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// The arena from above.

/// One robot's track: its place among the caller's tracks (for its colour), its label and its finite points.
struct Track<'a> {
    index: usize,
    label: &'a str,
    points: Vec<(f64, f64)>,
}

struct ArenaFigure<'a> {
    title: &'a str,
    arena: &'a ArenaDrawing,
    tracks: Vec<Track<'a>>,
    entries: Vec<LegendEntry>,
    x: Axis,
    y: Axis,
    /// Size of the plotting area in pixels.
    plot: (u32, u32),
    y_area: u32,
    legend_w: u32,
}

/// Longer side of the plotting area of a trajectory figure, and the least length of the other.
const ARENA_SIDE: u32 = 600;
const ARENA_MIN_SIDE: u32 = 300;
const ARENA_X_AREA: u32 = 55;

/// How the arena is shown on equal scales: the x and y ranges and the plotting area's size in
/// pixels. The longer side of the arena, with 3% of air on each end, spans `ARENA_SIDE` pixels; the
/// other side gets the pixels its length needs at the same scale (at least `ARENA_MIN_SIDE`, its
/// range then widened around the arena). A square arena gives a square plotting area.
fn arena_view([x0, y0, x1, y1]: [f64; 4]) -> ((f64, f64), (f64, f64), (u32, u32)) {
    let air = 0.03 * (x1 - x0).max(y1 - y0);
    let (sx, sy) = (x1 - x0 + 2.0 * air, y1 - y0 + 2.0 * air);
    // Plotters maps a range onto pixels 0..=side-1, so the scale is (side - 1) / span.
    let scale = f64::from(ARENA_SIDE - 1) / sx.max(sy);
    let w = ((sx * scale).round() as u32 + 1).max(ARENA_MIN_SIDE);
    let h = ((sy * scale).round() as u32 + 1).max(ARENA_MIN_SIDE);
    let (hx, hy) = (f64::from(w - 1) / scale / 2.0, f64::from(h - 1) / scale / 2.0);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    ((cx - hx, cx + hx), (cy - hy, cy + hy), (w, h))
}

impl ArenaFigure<'_> {
    fn chart_size(&self) -> (u32, u32) {
        let (w, h) = self.plot;
        (w + self.y_area + MARGIN.1 + MARGIN.3, h + ARENA_X_AREA + MARGIN.0 + MARGIN.2)
    }
}

impl Figure for ArenaFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let (w, h) = self.chart_size();
        let legend_h = legend_size(&self.entries).1 as u32 + MARGIN.0 + 10;
        (w + self.legend_w + 20, TITLE_BAND + h.max(legend_h))
    }

    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled(root, self.title)?;
        let (chart_w, chart_h) = self.chart_size();
        let (left, _) = area.split_horizontally(chart_w);
        let (left, _) = left.split_vertically(chart_h);
        let (x, y) = (&self.x, &self.y);
        let mut chart = build_chart(&left, x, y, ARENA_X_AREA, self.y_area)?;
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let (x_scale, y_scale) = (f64::from(pw - 1) / (x.hi - x.lo), f64::from(ph - 1) / (y.hi - y.lo));
        if (x_scale / y_scale - 1.0).abs() > 0.01 {
            return Err(format!("the scales differ: {x_scale:.1} px/m across and {y_scale:.1} px/m up").into());
        }
        draw_mesh(&mut chart, x, y, "x (m)", "y (m)")?;
        let mut discs = Vec::new();
        for &(cx, cy, r) in &self.arena.circles {
            if cx.is_finite() && cy.is_finite() && r.is_finite() && r > 0.0 {
                let outline: Vec<(f64, f64)> = (0..48)
                    .map(|k| {
                        let a = k as f64 / 48.0 * std::f64::consts::TAU;
                        (cx + r * a.cos(), cy + r * a.sin())
                    })
                    .collect();
                discs.push(outline);
            }
        }
        chart.draw_series(discs.iter().map(|d| Polygon::new(d.clone(), RGBColor(160, 160, 160).filled())))?;
        chart.draw_series(discs.iter().map(|d| {
            let mut ring = d.clone();
            ring.push(d[0]);
            PathElement::new(ring, RGBColor(100, 100, 100).stroke_width(1))
        }))?;
        let walls = self.arena.walls.iter().filter(|w| w.iter().all(|p| p.0.is_finite() && p.1.is_finite()));
        chart.draw_series(walls.map(|w| PathElement::new(w.to_vec(), BLACK.stroke_width(4))))?;
        for track in &self.tracks {
            let style = colour(track.index).mix(0.9).stroke_width(2);
            chart.draw_series(LineSeries::new(track.points.iter().copied(), style))?;
        }
        for Track { index, points, .. } in &self.tracks {
            let c = colour(*index);
            let first = points[0];
            let last = points[points.len() - 1];
            chart.draw_series(std::iter::once(Circle::new(first, 6, WHITE.filled())))?;
            chart.draw_series(std::iter::once(Circle::new(first, 6, c.stroke_width(3))))?;
            let end = EmptyElement::at(last) + Rectangle::new([(-5, -5), (5, 5)], c.filled());
            chart.draw_series(std::iter::once(end))?;
            let end_edge = EmptyElement::at(last) + Rectangle::new([(-5, -5), (5, 5)], BLACK.stroke_width(1));
            chart.draw_series(std::iter::once(end_edge))?;
        }
        let plot = chart.plotting_area().get_pixel_range();
        draw_frame(root, &plot)?;
        draw_legend(root, &self.entries, (chart_w as i32 + 5, plot.1.start))?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Heat maps: 2-D histograms and landscapes.

struct HeatFigure<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x: Axis,
    y: Axis,
    /// `([x0, y0, x1, y1], value)`.
    cells: Vec<([f64; 4], f64)>,
    scale: (f64, f64),
    scale_label: &'a str,
}

fn heat_colour(v: f64, (lo, hi): (f64, f64)) -> RGBColor {
    let t = if hi > lo { ((v - lo) / (hi - lo)).clamp(0.0, 1.0) } else { 0.5 };
    ViridisRGB::get_color(t)
}

/// Draws a vertical colour bar for `scale` in `area`, its bar spanning `top..bottom` of the root.
fn colour_bar<DB: Canvas>(
    area: &DrawingArea<DB, Shift>,
    scale: (f64, f64),
    label: &str,
    top: i32,
    bottom: i32,
) -> Drawn {
    let axis = colour_axis(scale, bottom - top);
    let (lo, hi) = (axis.lo, axis.hi);
    let base = area.get_base_pixel().1;
    let (_, h) = area.dim_in_pixel();
    let label_area = (axis.widest_label() + 14) as u32;
    let (w, _) = area.dim_in_pixel();
    let mut chart = ChartBuilder::on(area)
        .margin_top((top - base).max(0) as u32)
        .margin_bottom((base + h as i32 - bottom).max(0) as u32)
        .margin_left(14)
        .margin_right(w.saturating_sub(14 + COLOUR_BAR_STRIP + label_area))
        .right_y_label_area_size(label_area)
        .build_cartesian_2d(0.0..1.0, axis.clone())?;
    let steps = 128;
    chart.draw_series((0..steps).map(|k| {
        let a = lo + (hi - lo) * k as f64 / steps as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], heat_colour((a + b) / 2.0, (lo, hi)).filled())
    }))?;
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let (ox, oy) = area.get_base_pixel();
    area.draw(&Rectangle::new(
        [(xs.start - ox, ys.start - oy), (xs.end - 1 - ox, ys.end - 1 - oy)],
        BLACK.stroke_width(1),
    ))?;
    for &t in &axis.ticks {
        let y = chart.backend_coord(&(1.0, t)).1 - oy;
        let x = xs.end - ox;
        area.draw(&PathElement::new(vec![(x, y), (x + 5, y)], BLACK.stroke_width(1)))?;
        let style = text_style(TICK_SIZE, BLACK, HPos::Left, VPos::Center);
        area.draw(&Text::new(axis.label(t), (x + 9, y), style))?;
    }
    if !label.is_empty() {
        let x = xs.end - ox + label_area as i32 + 4;
        let style = text_style(DESC_SIZE, BLACK, HPos::Center, VPos::Top).transform(FontTransform::Rotate270);
        area.draw(&Text::new(label.to_string(), (x, (ys.start + ys.end) / 2 - oy), style))?;
    }
    Ok(())
}

/// The axis of a colour bar `pixels` high.
fn colour_axis(scale: (f64, f64), pixels: i32) -> Axis {
    let (lo, hi) = if scale.1 > scale.0 { scale } else { padded(scale.0, scale.1) };
    let mut axis = Axis::new(lo, hi, (f64::from(pixels) / 50.0).max(2.0) as usize);
    if axis.ticks.len() < 2 {
        axis.ticks = vec![lo, hi];
        axis.decimals = 3;
    }
    axis
}

/// Width of the colour bar beside a heat map, with its tick labels and description.
fn colour_bar_width(scale: (f64, f64), label: &str, pixels: i32) -> u32 {
    let widest = colour_axis(scale, pixels).widest_label();
    (14 + COLOUR_BAR_STRIP as i32 + widest + 14 + if label.is_empty() { 0 } else { DESC_SIZE as i32 + 10 } + 10) as u32
}

/// Width of the coloured strip of a colour bar.
const COLOUR_BAR_STRIP: u32 = 24;

impl Figure for HeatFigure<'_> {
    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled(root, self.title)?;
        let (w, h) = area.dim_in_pixel();
        let plot_h = (h - X_AREA - MARGIN.0 - MARGIN.2) as i32;
        let bar_w = colour_bar_width(self.scale, self.scale_label, plot_h);
        let (main, side) = area.split_horizontally(w - bar_w);
        let mut x = self.x.clone();
        x.thin_out((w - bar_w - 150) as f64);
        let y_area = y_label_area(&self.y);
        let mut chart = build_chart(&main, &x, &self.y, X_AREA, y_area)?;
        draw_mesh(&mut chart, &x, &self.y, self.x_label, self.y_label)?;
        chart.draw_series(
            self.cells.iter().map(|&([x0, y0, x1, y1], v)| {
                Rectangle::new([(x0, y1), (x1, y0)], heat_colour(v, self.scale).filled())
            }),
        )?;
        let plot = chart.plotting_area().get_pixel_range();
        draw_frame(root, &plot)?;
        colour_bar(&side, self.scale, self.scale_label, plot.1.start, plot.1.end)?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Matrices.

struct MatrixFigure<'a> {
    title: &'a str,
    row_axis: &'a str,
    col_axis: &'a str,
    rows: &'a [String],
    cols: &'a [String],
    values: &'a [Vec<f64>],
}

impl Figure for MatrixFigure<'_> {
    fn draw<DB: Canvas>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled(root, self.title)?;
        let (w, h) = area.dim_in_pixel();
        let (ox, oy) = area.get_base_pixel();
        let row_label_w = self.rows.iter().map(|r| text_width(r, TICK_SIZE)).max().unwrap_or(0);
        let left = 12 + DESC_SIZE as i32 + 12 + row_label_w + 10;
        let right = 25;
        let cell_w = (w as i32 - left - right) as f64 / self.cols.len() as f64;
        let names = CategoryLabels::new(self.cols, cell_w);
        let bottom = names.height() as i32 + DESC_SIZE as i32 + 12;
        let top = 8;
        let cell_h = (h as i32 - top - bottom) as f64 / self.rows.len() as f64;
        let finite = self.values.iter().flatten().copied().filter(|v| v.is_finite());
        let scale = min_max(finite);
        let value_size = (cell_h * 0.35).min(cell_w * 0.22).clamp(10.0, 20.0);
        let (x0, y0) = (ox + left, oy + top);
        for (i, row) in self.values.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let cx0 = x0 + (j as f64 * cell_w).round() as i32;
                let cx1 = x0 + ((j + 1) as f64 * cell_w).round() as i32;
                let cy0 = y0 + (i as f64 * cell_h).round() as i32;
                let cy1 = y0 + ((i + 1) as f64 * cell_h).round() as i32;
                let (fill, text, ink) = if v.is_finite() {
                    let c = heat_colour(v, scale);
                    let luminance = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64;
                    (c, fixed(v, 2), if luminance < 140.0 { WHITE } else { BLACK })
                } else {
                    (MISSING, "-".to_string(), RGBColor(80, 80, 80))
                };
                root.draw(&Rectangle::new([(cx0 + 1, cy0 + 1), (cx1 - 1, cy1 - 1)], fill.filled()))?;
                let style = text_style(value_size, ink, HPos::Center, VPos::Center);
                root.draw(&Text::new(text, ((cx0 + cx1) / 2, (cy0 + cy1) / 2), style))?;
            }
        }
        let plot_bottom = y0 + (self.rows.len() as f64 * cell_h).round() as i32;
        for (i, r) in self.rows.iter().enumerate() {
            let cy = y0 + ((i as f64 + 0.5) * cell_h).round() as i32;
            let style = text_style(TICK_SIZE, BLACK, HPos::Right, VPos::Center);
            root.draw(&Text::new(r.clone(), (x0 - 10, cy), style))?;
        }
        let centres: Vec<i32> = (0..self.cols.len()).map(|j| x0 + ((j as f64 + 0.5) * cell_w).round() as i32).collect();
        names.draw(root, &centres, plot_bottom - 4)?;
        let grid_w = (self.cols.len() as f64 * cell_w).round() as i32;
        let desc = text_style(DESC_SIZE, BLACK, HPos::Center, VPos::Top);
        let below = plot_bottom - 4 + names.height() as i32 + 2;
        root.draw(&Text::new(self.col_axis.to_string(), (x0 + grid_w / 2, below), desc))?;
        let rotated = text_style(DESC_SIZE, BLACK, HPos::Center, VPos::Top).transform(FontTransform::Rotate270);
        root.draw(&Text::new(self.row_axis.to_string(), (ox + 10, (y0 + plot_bottom) / 2), rotated))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    static COUNTER: AtomicUsize = AtomicUsize::new(0);

    /// A fresh directory of its own for one test.
    struct Scratch(PathBuf);

    impl Scratch {
        fn new() -> Scratch {
            let n = COUNTER.fetch_add(1, Ordering::SeqCst);
            let dir = std::env::temp_dir().join(format!("plot-{}-{n}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            Scratch(dir)
        }

        fn file(&self, name: &str) -> PathBuf {
            self.0.join(name)
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// What a decoded PNG holds.
    struct Pixels {
        width: u32,
        height: u32,
        /// Pixels that are not white.
        inked: usize,
        /// Dark pixels: text, axes, walls.
        dark: usize,
        /// Pixels of a clear colour (not a grey): data, since text, axes and grid are black or grey.
        colourful: usize,
    }

    fn pixels(path: &Path) -> Pixels {
        let image = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8();
        let mut p = Pixels { width: image.width(), height: image.height(), inked: 0, dark: 0, colourful: 0 };
        for px in image.pixels() {
            let [r, g, b] = px.0;
            p.inked += usize::from(px.0 != [255, 255, 255]);
            p.dark += usize::from(r.max(g).max(b) < 100);
            p.colourful += usize::from(r.max(g).max(b) - r.min(g).min(b) > 15);
        }
        p
    }

    /// Deterministic numbers in 0..1.
    fn noise(k: usize) -> f64 {
        let mut z = (k as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn curves(n: usize) -> Vec<Band> {
        (0..3)
            .map(|s| Band {
                label: format!("algorithm {s}"),
                x: (0..n).map(|i| i as f64).collect(),
                mean: (0..n).map(|i| 0.3 + 0.5 * (1.0 - (-(i as f64) / (8.0 + 4.0 * s as f64)).exp())).collect(),
                sd: (0..n).map(|i| 0.05 + 0.05 * noise(i + 100 * s)).collect(),
            })
            .collect()
    }

    /// Checks a figure's size, that it has text and axes, and that it has more than `margin` coloured
    /// pixels beyond `bare` (those of the same kind of figure with almost no data).
    fn assert_drawn(path: &Path, size: (u32, u32), bare: usize, margin: usize) -> Pixels {
        let p = pixels(path);
        assert_eq!((p.width, p.height), size, "size of {}", path.display());
        assert!(p.dark > 2_000, "{} has only {} dark pixels: no text or axes", path.display(), p.dark);
        assert!(p.colourful > bare + margin, "{} has {} coloured pixels, bare {bare}", path.display(), p.colourful);
        p
    }

    fn band(label: &str, n: usize, level: f64, sd: f64) -> Band {
        Band {
            label: label.into(),
            x: (0..n).map(|i| i as f64).collect(),
            mean: (0..n).map(|i| level + 0.05 * noise(i)).collect(),
            sd: vec![sd; n],
        }
    }

    #[test]
    fn more_than_five_series_become_small_multiples() {
        let dir = Scratch::new();
        let path = dir.file("eight.png");
        let eight: Vec<Band> = (0..8).map(|k| band(&format!("s{k}"), 30, 0.1 * k as f64, 0.02)).collect();
        learning_curves(&path, "Eight series", "iteration", "fitness", &eight).unwrap();
        // Two panels of four, side by side.
        assert_drawn(&path, (2 * PANEL.0, TITLE_BAND + PANEL.1), 0, 5_000);
        let five = dir.file("five.png");
        learning_curves(&five, "Five series", "iteration", "fitness", &eight[..5]).unwrap();
        assert_drawn(&five, (WIDTH, HEIGHT), 0, 5_000);
        // Seven panels: rows of three.
        let panels: Vec<Panel> =
            (0..7).map(|k| Panel { title: format!("p{k}"), series: vec![band("a", 20, 0.5, 0.1)] }).collect();
        let seven = dir.file("seven.png");
        learning_curve_panels(&seven, "Seven", "iteration", "fitness", &panels, &CurveStyle::default()).unwrap();
        assert_drawn(&seven, (3 * PANEL.0, TITLE_BAND + 3 * PANEL.1), 0, 5_000);
    }

    #[test]
    fn a_panel_of_six_series_is_refused_by_name() {
        let dir = Scratch::new();
        let six =
            Panel { title: "crowded".into(), series: (0..6).map(|k| band(&format!("s{k}"), 5, 0.5, 0.1)).collect() };
        let error =
            learning_curve_panels(&dir.file("six.png"), "t", "x", "y", &[six], &CurveStyle::default()).unwrap_err();
        assert!(matches!(error, PlotError::BadData { .. }), "{error}");
        let message = error.to_string();
        assert!(
            message.contains("'crowded'") && message.contains("6 series") && message.contains("at most 5"),
            "{message}"
        );
        let bounds = CurveStyle { y_bounds: Some((1.0, 0.0)), marks: Vec::new() };
        let error = learning_curve_panels(&dir.file("b.png"), "t", "x", "y", &[], &bounds).unwrap_err();
        assert!(error.to_string().contains("(1, 0)"), "{error}");
    }

    #[test]
    fn chunks_are_balanced_and_never_above_the_limit() {
        assert_eq!(balanced_chunks(8, 5), vec![0..4, 4..8]);
        assert_eq!(balanced_chunks(10, 5), vec![0..5, 5..10]);
        assert_eq!(balanced_chunks(3, 5), vec![0..3]);
        for n in 1..80 {
            let chunks = balanced_chunks(n, MAX_SERIES);
            assert_eq!(chunks.iter().map(|r| r.len()).sum::<usize>(), n);
            assert!(chunks.windows(2).all(|w| w[0].end == w[1].start), "{n}: {chunks:?}");
            let (lo, hi) =
                (chunks.iter().map(|r| r.len()).min().unwrap(), chunks.iter().map(|r| r.len()).max().unwrap());
            assert!(hi <= MAX_SERIES && hi - lo <= 1, "{n}: {chunks:?}");
            assert_eq!(chunks.len(), n.div_ceil(MAX_SERIES));
        }
    }

    /// An XyFigure of the given series with the given bounds.
    fn xy<'a>(series: Vec<Series>, bounds: Option<(f64, f64)>) -> XyFigure<'a> {
        XyFigure {
            title: "",
            x_label: "x",
            y_label: "y",
            series,
            log_x: false,
            data_ticks: None,
            bounds,
            marks: &[],
            x_range: None,
            y_range: None,
            title_size: TITLE_SIZE,
        }
    }

    fn line(values: &[(f64, f64, f64)]) -> Series {
        Series {
            label: "s".into(),
            colour: colour(0),
            line: values.iter().map(|&(x, m, _)| (x, m)).collect(),
            band: values.iter().map(|&(x, m, s)| (x, m - s, m + s)).collect(),
            bars: Vec::new(),
            markers: false,
        }
    }

    #[test]
    fn a_bounded_metric_keeps_its_axis_in_range() {
        // Mean near the top with a wide band: unbounded, the axis goes past 1; bounded, it stops there.
        let data = [(0.0, 0.9, 0.3), (1.0, 0.95, 0.3), (2.0, 0.1, 0.2)];
        let free = xy(vec![line(&data)], None).y_axis(400.0);
        assert!(free.hi > 1.2 && free.lo < -0.1, "{} {}", free.lo, free.hi);
        let bounded = xy(vec![line(&data)], Some((0.0, 1.0))).y_axis(400.0);
        assert_eq!((bounded.lo, bounded.hi), (0.0, 1.0));
        assert!(bounded.ticks.iter().all(|t| (0.0..=1.0).contains(t)), "{:?}", bounded.ticks);
        // Data well inside the bounds keep their own padded range.
        let inside = xy(vec![line(&[(0.0, 0.5, 0.01), (1.0, 0.6, 0.01)])], Some((0.0, 1.0))).y_axis(400.0);
        assert!(inside.lo > 0.4 && inside.hi < 0.7, "{} {}", inside.lo, inside.hi);
        // And the bands drawn are clipped into the bounds.
        let dir = Scratch::new();
        let style = CurveStyle { y_bounds: Some((0.0, 1.0)), marks: Vec::new() };
        let wide = Panel { title: String::new(), series: vec![band("wide", 30, 0.9, 0.5), band("low", 30, 0.1, 0.5)] };
        learning_curve_panels(&dir.file("bounded.png"), "Bounded", "iteration", "fitness", &[wide], &style).unwrap();
    }

    #[test]
    fn a_legend_that_fits_no_corner_goes_beside_the_plot_not_over_the_data() {
        // Bands over the whole plot: no corner is free, yet the y axis keeps the data's range.
        let full: Vec<Band> = (0..5).map(|k| band(&format!("a long series name {k}"), 60, 0.5, 0.45)).collect();
        let figure = xy(Vec::new(), Some((0.0, 1.0)));
        assert_eq!(figure.y_axis(400.0).hi, 1.0);
        let dir = Scratch::new();
        let path = dir.file("full.png");
        learning_curves(&path, "Full", "iteration", "fitness", &full).unwrap();
        // The legend's box (light grey frame) sits right of the plot's frame.
        let image = image::open(&path).unwrap().to_rgb8();
        let frame_x = (0..image.width())
            .rev()
            .find(|&x| (100..400).filter(|&y| image.get_pixel(x, y).0 == [0, 0, 0]).count() > 250)
            .expect("the plot's right edge");
        assert!(frame_x < image.width() - 150, "the plot leaves room for the legend: edge at {frame_x}");
        let legend_ink = (frame_x + 5..image.width())
            .flat_map(|x| (0..image.height()).map(move |y| (x, y)))
            .filter(|&(x, y)| image.get_pixel(x, y).0 == [150, 150, 150])
            .count();
        assert!(legend_ink > 200, "the legend's frame is beside the plot ({legend_ink} pixels)");
    }

    #[test]
    fn a_mark_draws_a_labelled_vertical_line() {
        let dir = Scratch::new();
        let one = |marks: Vec<Mark>, name: &str| {
            let path = dir.file(name);
            let style = CurveStyle { y_bounds: None, marks };
            let panel = Panel { title: String::new(), series: vec![band("a", 60, 0.5, 0.01)] };
            learning_curve_panels(&path, "Marked", "iteration", "fitness", &[panel], &style).unwrap();
            pixels(&path).dark
        };
        let plain = one(Vec::new(), "plain.png");
        let marked = one(vec![Mark { x: 30.0, label: "transfer".into() }], "marked.png");
        let outside = one(vec![Mark { x: 300.0, label: "transfer".into() }], "outside.png");
        assert!(marked > plain + 200, "the mark adds a line and a label: {marked} against {plain}");
        assert_eq!(outside, plain, "a mark outside the x range is not drawn");
    }

    #[test]
    fn the_same_n_under_every_box_is_written_once() {
        let mut b = boxes();
        for x in &mut b {
            x.n = 2000;
        }
        assert_eq!(common_n(&b), Some(2000));
        b[1].n = 7;
        assert_eq!(common_n(&b), None);
        assert_eq!(common_n(&b[..1]), None, "one box keeps its own n");
    }

    #[test]
    fn learning_curves_draw_lines_and_bands() {
        let dir = Scratch::new();
        let full = dir.file("curves.png");
        learning_curves(&full, "Learning", "iteration", "fitness", &curves(50)).unwrap();
        // One point per series: the same frame, title and legend but almost no data.
        let bare = dir.file("bare.png");
        learning_curves(&bare, "Learning", "iteration", "fitness", &curves(1)).unwrap();
        // The bands cover much of the plot.
        assert_drawn(&full, (WIDTH, HEIGHT), pixels(&bare).colourful, 30_000);
    }

    #[test]
    fn text_is_drawn_with_the_embedded_font() {
        let dir = Scratch::new();
        let (titled, untitled) = (dir.file("titled.png"), dir.file("untitled.png"));
        learning_curves(&titled, "A long title, drawn in DejaVu Sans", "iteration", "fitness", &curves(5)).unwrap();
        learning_curves(&untitled, "", "iteration", "fitness", &curves(5)).unwrap();
        let (with, without) = (pixels(&titled).dark, pixels(&untitled).dark);
        assert!(with > without + 500, "the title should add dark pixels: {with} against {without}");
    }

    #[test]
    fn nan_points_are_skipped_and_all_empty_series_fail() {
        let dir = Scratch::new();
        let mut series = curves(20);
        series[0].mean[3] = f64::NAN;
        series[1].sd[5] = f64::NAN;
        series[2].x[7] = f64::NAN;
        let path = dir.file("nan.png");
        learning_curves(&path, "With gaps", "iteration", "fitness", &series).unwrap();
        assert_drawn(&path, (WIDTH, HEIGHT), 0, 15_000);

        let nothing = vec![Band { label: "a".into(), x: vec![f64::NAN], mean: vec![1.0], sd: vec![0.1] }];
        let path = dir.file("empty.png");
        let error = learning_curves(&path, "t", "x", "y", &nothing).unwrap_err();
        assert!(matches!(error, PlotError::Empty { .. }));
        let message = error.to_string();
        assert!(message.contains("every series is empty") && message.contains("empty.png"), "{message}");
        assert!(!path.exists());
        let error = sweep(&path, "t", "x", "y", &[], false, None).unwrap_err();
        assert!(error.to_string().contains("every series is empty"), "{error}");
    }

    #[test]
    fn mismatched_lengths_are_bad_data() {
        let dir = Scratch::new();
        let series = vec![Band { label: "short".into(), x: vec![1.0, 2.0], mean: vec![1.0], sd: vec![0.1, 0.1] }];
        let error = learning_curves(&dir.file("bad.png"), "t", "x", "y", &series).unwrap_err();
        assert!(matches!(error, PlotError::BadData { .. }), "{error}");
        assert!(error.to_string().contains("'short'"), "{error}");
    }

    #[test]
    fn a_constant_series_gets_a_real_range() {
        assert_eq!(padded(0.5, 0.5), (0.45, 0.55));
        assert_eq!(padded(0.0, 0.0), (-1.0, 1.0));
        let (lo, hi) = padded(0.0, 10.0);
        assert!((lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12);
        let axis = Axis::padded(0.7, 0.7, 6);
        assert!(axis.ticks.len() >= 2, "{:?}", axis.ticks);
        let dir = Scratch::new();
        let flat = vec![Band { label: "flat".into(), x: vec![0.0, 1.0, 2.0], mean: vec![0.7; 3], sd: vec![0.0; 3] }];
        let path = dir.file("flat.png");
        learning_curves(&path, "Flat", "iteration", "fitness", &flat).unwrap();
        // The line (2 pixels thick, across the plot) is inside the plot.
        assert_drawn(&path, (WIDTH, HEIGHT), 0, 1_000);
    }

    #[test]
    fn ticks_are_round_and_written_plainly() {
        let axis = Axis::new(0.0, 1.0, 5);
        assert_eq!(
            axis.ticks.iter().map(|&t| axis.label(t)).collect::<Vec<_>>(),
            ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]
        );
        let angles = Axis::new(-180.0, 180.0, 8);
        assert_eq!(angles.ticks, [-180.0, -135.0, -90.0, -45.0, 0.0, 45.0, 90.0, 135.0, 180.0]);
        assert_eq!(fixed(-0.0001, 2), "0.00");
        assert_eq!(bar_decimals([0.151, 0.083, f64::NAN].into_iter()), 3);
        assert_eq!(bar_decimals([123.4, -5.0].into_iter()), 0);
        assert_eq!(bar_decimals([0.0].into_iter()), 0);
    }

    fn boxes() -> Vec<BoxStats> {
        ["PSO", "noise-resistant PSO", "GA"]
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let base = 0.6 + 0.05 * i as f64;
                BoxStats {
                    label: l.to_string(),
                    n: 20,
                    min: base - 0.08,
                    q1: base - 0.03,
                    median: base,
                    q3: base + 0.04,
                    max: base + 0.1,
                }
            })
            .collect()
    }

    /// Twelve boxes with two-axis labels (fig 7.10's): the figure widens
    /// to give each label its slot, and a label word too wide for a line
    /// breaks after its `=`.
    #[test]
    fn many_boxes_widen_the_figure_and_long_label_words_break_after_their_equals() {
        let dir = Scratch::new();
        let path = dir.file("twelve.png");
        let twelve: Vec<BoxStats> = (0..12)
            .map(|i| BoxStats {
                label: format!("environment=mixed-cylinders, controller=c{i}"),
                ..boxes().swap_remove(i % 3)
            })
            .collect();
        box_plot(&path, "Twelve", "condition", "fitness", &twelve, None).unwrap();
        assert_drawn(&path, (140 + BOX_SLOT * 12, HEIGHT), 0, 15_000);
        // Measured in the embedded font, which drawing has registered.
        let lines = wrap("environment=mixed-cylinders, controller=ann24", 92, 12.0);
        assert_eq!(lines, ["environment=", "mixed-cylinders,", "controller=ann24"]);
        assert_eq!(wrap("robots=4, full", 92, 12.0), ["robots=4, full"], "what fits stays whole");
    }

    #[test]
    fn box_plots_draw_boxes_and_points() {
        let dir = Scratch::new();
        let path = dir.file("boxes.png");
        box_plot(&path, "Final fitness", "", "fitness", &boxes(), None).unwrap();
        let plain = assert_drawn(&path, (WIDTH, HEIGHT), 0, 15_000);
        let points: Vec<Vec<f64>> =
            (0..3).map(|i| (0..20).map(|k| 0.55 + 0.15 * noise(k + 20 * i)).collect()).collect();
        let with = dir.file("points.png");
        box_plot_with_points(&with, "Final fitness", "", "fitness", &boxes(), &points, None).unwrap();
        let dotted = assert_drawn(&with, (WIDTH, HEIGHT), 0, 15_000);
        assert!(dotted.inked > plain.inked + 500, "dots should add ink: {} against {}", dotted.inked, plain.inked);
        let error = box_plot_with_points(&with, "t", "", "y", &boxes(), &points[..2], None).unwrap_err();
        assert!(matches!(error, PlotError::BadData { .. }), "{error}");
    }

    #[test]
    fn unordered_box_statistics_are_refused() {
        let mut b = boxes();
        b[1].q1 = 0.9;
        let error = box_plot(Path::new("/nonexistent/boxes.png"), "t", "", "y", &b, None).unwrap_err();
        assert!(error.to_string().contains("noise-resistant PSO"), "{error}");
        let nan: Vec<BoxStats> =
            vec![BoxStats { label: "x".into(), n: 0, min: f64::NAN, q1: 0.0, median: 0.0, q3: 0.0, max: 0.0 }];
        let error = box_plot(Path::new("nan.png"), "t", "", "y", &nan, None).unwrap_err();
        assert!(matches!(error, PlotError::Empty { .. }), "{error}");
    }

    fn sweep_series() -> Vec<SweepSeries> {
        [1.0, 2.0, 4.0, 8.0]
            .iter()
            .enumerate()
            .map(|(i, robots)| SweepSeries {
                label: format!("{robots} robots"),
                points: [5.0f64, 10.0, 20.0, 40.0, 80.0, 150.0]
                    .iter()
                    .enumerate()
                    .map(|(k, &t)| (t, 0.4 + 0.1 * t.ln() / 5.0 + 0.05 * i as f64, 0.03 + 0.02 * noise(k + 10 * i)))
                    .collect(),
            })
            .collect()
    }

    #[test]
    fn sweeps_draw_on_linear_and_log_axes() {
        let dir = Scratch::new();
        let mut one_point = sweep_series();
        for s in &mut one_point {
            s.points.truncate(1);
        }
        for log in [false, true] {
            let bare = dir.file(&format!("bare-{log}.png"));
            sweep(&bare, "Sweep", "t_e (s)", "fitness", &one_point, log, None).unwrap();
            let path = dir.file(&format!("sweep-{log}.png"));
            sweep(&path, "Sweep", "t_e (s)", "fitness", &sweep_series(), log, None).unwrap();
            assert_drawn(&path, (WIDTH, HEIGHT), pixels(&bare).colourful, 4_000);
        }
        let mut zero = sweep_series();
        zero[0].points[0].0 = 0.0;
        let error = sweep(&dir.file("zero.png"), "t", "x", "y", &zero, true, None).unwrap_err();
        assert!(matches!(error, PlotError::BadData { .. }), "{error}");
    }

    fn arena() -> ArenaDrawing {
        ArenaDrawing {
            bounds: [0.0, 0.0, 2.0, 2.0],
            walls: vec![
                [(0.0, 0.0), (2.0, 0.0)],
                [(2.0, 0.0), (2.0, 2.0)],
                [(2.0, 2.0), (0.0, 2.0)],
                [(0.0, 2.0), (0.0, 0.0)],
            ],
            circles: (0..15).map(|k| (0.2 + 1.6 * noise(k), 0.2 + 1.6 * noise(k + 50), 0.1)).collect(),
        }
    }

    #[test]
    fn trajectories_are_square_and_drawn() {
        let dir = Scratch::new();
        let tracks: Vec<(String, Vec<(f64, f64)>)> = (0..4)
            .map(|r| {
                let points = (0..300)
                    .map(|k| {
                        let t = k as f64 / 40.0 + r as f64;
                        (1.0 + 0.8 * (t * 1.3).sin() * (t * 0.4).cos(), 1.0 + 0.8 * (t * 0.9).cos())
                    })
                    .collect();
                (format!("robot {r}"), points)
            })
            .collect();
        let path = dir.file("tracks.png");
        trajectories(&path, "Trajectories", &arena(), &tracks).unwrap();
        let bare = dir.file("bare.png");
        let starts: Vec<(String, Vec<(f64, f64)>)> = tracks.iter().map(|(l, p)| (l.clone(), p[..1].to_vec())).collect();
        trajectories(&bare, "Trajectories", &arena(), &starts).unwrap();
        let p = pixels(&path);
        let (w, h) = (p.width, p.height);
        assert!(h >= ARENA_SIDE && w > h, "{w} × {h}");
        assert_drawn(&path, (w, h), pixels(&bare).colourful, 5_000);
        assert!(p.dark > pixels(&bare).dark / 2 && p.dark > 10_000, "walls and text: {} dark pixels", p.dark);
        let (_, _, side) = arena_view(arena().bounds);
        assert_eq!(side, (ARENA_SIDE, ARENA_SIDE));
        // A corridor keeps equal scales on a wide plotting area.
        let ((x0, x1), (y0, y1), (pw, ph)) = arena_view([0.0, 0.0, 3.0, 1.0]);
        assert_eq!(pw, ARENA_SIDE);
        assert!(ph < pw && ph >= ARENA_MIN_SIDE && x0 < 0.0 && x1 > 3.0 && y0 < 0.0 && y1 > 1.0);
        let ratio = (f64::from(pw - 1) / (x1 - x0)) / (f64::from(ph - 1) / (y1 - y0));
        assert!((ratio - 1.0).abs() < 1e-9, "{ratio}");
        let corridor = ArenaDrawing { bounds: [0.0, 0.0, 3.0, 1.0], walls: vec![], circles: vec![] };
        let path = dir.file("corridor.png");
        trajectories(&path, "Corridor", &corridor, &[("r".into(), vec![(0.5, 0.5), (2.5, 0.6)])]).unwrap();
        let p = pixels(&path);
        assert!(p.width > p.height + 200, "{} × {}", p.width, p.height);
        let error = trajectories(&path, "t", &arena(), &[("r".into(), vec![])]).unwrap_err();
        assert!(error.to_string().contains("every track is empty"), "{error}");
    }

    #[test]
    fn histograms_count_fractions() {
        assert_eq!(bin_of(180.0, (-180.0, 180.0), 36), Some(35));
        assert_eq!(bin_of(-180.0, (-180.0, 180.0), 36), Some(0));
        assert_eq!(bin_of(181.0, (-180.0, 180.0), 36), None);
        let dir = Scratch::new();
        let points: Vec<(f64, f64)> =
            (0..2000).map(|k| (0.25 + 0.2 * (noise(k) - 0.5), 40.0 * (noise(k + 5000) - 0.5))).collect();
        let path = dir.file("histogram.png");
        histogram_2d(
            &path,
            "Steps",
            "step length (m)",
            "step angle (°)",
            &points,
            (0.0, 0.5),
            (-180.0, 180.0),
            (25, 36),
        )
        .unwrap();
        // One point: one cell and the colour bar.
        let bare = dir.file("bare.png");
        histogram_2d(&bare, "Steps", "x", "y", &points[..1], (0.0, 0.5), (-180.0, 180.0), (25, 36)).unwrap();
        assert_drawn(&path, (WIDTH, HEIGHT), pixels(&bare).colourful, 5_000);
        let error = histogram_2d(&path, "t", "x", "y", &[(5.0, 5.0)], (0.0, 1.0), (0.0, 1.0), (10, 10)).unwrap_err();
        assert!(matches!(error, PlotError::Empty { .. }), "{error}");
        let error = histogram_2d(&path, "t", "x", "y", &points, (0.0, 1.0), (0.0, 1.0), (0, 10)).unwrap_err();
        assert!(matches!(error, PlotError::BadData { .. }), "{error}");
    }

    #[test]
    fn matrices_fill_their_cells() {
        let dir = Scratch::new();
        let names: Vec<String> = ["empty", "cylinders", "walls", "maze"].iter().map(|s| s.to_string()).collect();
        let mut values: Vec<Vec<f64>> =
            (0..4).map(|i| (0..4).map(|j| 0.5 + 0.1 * i as f64 - 0.05 * j as f64).collect()).collect();
        values[2][1] = f64::NAN;
        let path = dir.file("matrix.png");
        matrix(&path, "Transfer", "learnt in", "tested in", &names, &names, &values).unwrap();
        // Coloured cells cover most of the figure.
        assert_drawn(&path, (WIDTH, HEIGHT), 0, 150_000);
        let error = matrix(&path, "t", "r", "c", &names, &names[..3], &values).unwrap_err();
        assert!(matches!(error, PlotError::BadData { .. }), "{error}");
    }

    #[test]
    fn bars_show_values() {
        let dir = Scratch::new();
        let data = vec![
            Bar { label: "model A".into(), value: 0.12, error: Some(0.02) },
            Bar { label: "model B".into(), value: 0.08, error: None },
            Bar { label: "model C".into(), value: 0.15, error: Some(0.01) },
        ];
        let path = dir.file("bars.png");
        bars(&path, "RMSE", "RMSE (m)", &data).unwrap();
        assert_drawn(&path, (WIDTH, HEIGHT), 0, 40_000);
        let none = vec![Bar { label: "x".into(), value: f64::NAN, error: None }];
        assert!(matches!(bars(&path, "t", "y", &none).unwrap_err(), PlotError::Empty { .. }));
    }

    #[test]
    fn landscapes_fill_the_grid() {
        let dir = Scratch::new();
        let xs: Vec<f64> = (0..20).map(|i| i as f64 * 0.05).collect();
        let ys: Vec<f64> = (0..20).map(|j| j as f64 * 0.1).collect();
        let z: Vec<Vec<f64>> =
            xs.iter().map(|x| ys.iter().map(|y| (-(x - 0.5).powi(2) - (y - 1.0).powi(2)).exp()).collect()).collect();
        let path = dir.file("landscape.png");
        landscape(&path, "Landscape", "a", "b", "fitness", &xs, &ys, &z).unwrap();
        assert_drawn(&path, (WIDTH, HEIGHT), 0, 150_000);
        let error = landscape(&path, "t", "a", "b", "fitness", &[1.0, 0.0], &ys, &z[..2]).unwrap_err();
        assert!(error.to_string().contains("xs must be"), "{error}");
        assert_eq!(edges(&[0.0, 1.0, 3.0]), [-0.5, 0.5, 2.0, 4.0]);
    }

    #[test]
    fn svg_files_are_svg() {
        let dir = Scratch::new();
        let path = dir.file("curves.svg");
        learning_curves(&path, "Learning", "iteration", "fitness", &curves(10)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("<svg") || text.starts_with("<?xml"), "{}", &text[..text.len().min(80)]);
        assert!(text.contains("Learning") && text.contains("<polygon"), "title and bands should be in the SVG");
        let path = dir.file("TRACKS.SVG");
        trajectories(&path, "t", &arena(), &[("r".into(), vec![(0.5, 0.5), (1.0, 1.0)])]).unwrap();
        assert!(std::fs::read_to_string(&path).unwrap().contains("<svg"));
    }

    #[test]
    fn other_extensions_are_refused_by_name() {
        let dir = Scratch::new();
        for name in ["curves.pdf", "curves", "curves.png.txt"] {
            let path = dir.file(name);
            let error = learning_curves(&path, "t", "x", "y", &curves(5)).unwrap_err();
            assert!(matches!(error, PlotError::UnknownFormat { .. }), "{error}");
            assert!(error.to_string().contains(&path.display().to_string()), "{error}");
            assert!(!path.exists());
        }
        let error = bars(Path::new("rmse.jpg"), "t", "y", &[]).unwrap_err();
        assert!(error.to_string().contains("rmse.jpg"), "{error}");
    }

    #[test]
    fn an_unwritable_path_is_a_draw_error() {
        let error = learning_curves(Path::new("/nonexistent-dir/x/curves.png"), "t", "x", "y", &curves(5)).unwrap_err();
        assert!(matches!(error, PlotError::Draw { .. }), "{error}");
        assert!(error.to_string().starts_with("cannot draw /nonexistent-dir/x/curves.png"), "{error}");
    }

    #[test]
    fn a_spiky_normal_curve_does_not_set_the_histograms_axis() {
        assert_eq!(histogram_top(0.4, 0.3), 0.4);
        assert_eq!(histogram_top(0.4, 0.45), 0.45);
        assert_eq!(histogram_top(0.4, 30.0), 0.5);
        assert_eq!(histogram_top(0.9, 30.0), 1.0);
    }

    #[test]
    fn a_degenerate_histogram_has_its_own_axis_and_leaves_the_others_theirs() {
        let panel = |fractions: Vec<f64>, sd: f64, degenerate: bool| HistogramPanel {
            label: String::new(),
            fractions,
            mean: 0.5,
            sd,
            n: 100,
            degenerate,
        };
        // Four robots' deterministic values, three of them in one bin.
        let spikes = panel(vec![0.75, 0.25, 0.0, 0.0], 0.01, true);
        let spread = panel(vec![0.2, 0.4, 0.3, 0.1], 0.2, false);
        let tops = histogram_tops(&[spikes, spread], 0.025);
        assert!((tops[0] - 0.825).abs() < 1e-12, "{tops:?}");
        assert!((tops[1] - 0.44).abs() < 1e-12, "{tops:?}");
        // Without a degenerate panel the axis is shared.
        let a = panel(vec![0.6, 0.4], 0.2, false);
        let b = panel(vec![0.3, 0.7], 0.2, false);
        let tops = histogram_tops(&[a, b], 0.025);
        assert_eq!(tops[0], tops[1]);
        assert!((tops[0] - 0.77).abs() < 1e-12, "{tops:?}");
    }

    #[test]
    fn histograms_draw_a_panel_per_sample_with_its_normal_curve() {
        let dir = Scratch::new();
        let panels: Vec<Histogram> = (0..4)
            .map(|p| Histogram {
                label: format!("iteration {p}"),
                values: (0..1000).map(|k| 0.3 + 0.1 * p as f64 + 0.2 * (noise(k + 7000 * p) - 0.5)).collect(),
                // The last one on its own axis, without a curve.
                degenerate: p == 3,
            })
            .collect();
        let path = dir.file("histograms.png");
        histograms(&path, "Distributions", "fitness", &panels, (0.0, 1.0), 40, 2).unwrap();
        // Two rows of two panels.
        assert_drawn(&path, (WIDTH, TITLE_BAND + 600), 0, 5_000);
        let nothing = [Histogram { label: "none".into(), values: vec![f64::NAN], degenerate: false }];
        assert!(matches!(
            histograms(&dir.file("none.png"), "t", "x", &nothing, (0.0, 1.0), 10, 2),
            Err(PlotError::Empty { .. })
        ));
        assert!(matches!(
            histograms(&dir.file("bad.png"), "t", "x", &panels, (1.0, 0.0), 10, 2),
            Err(PlotError::BadData { .. })
        ));
    }
}
