//! REPRODUCTION.md: each study's figures beside the thesis' (`swarm study
//! report DIR...`).
//!
//! Per study: the command that regenerates it (with the runs it had, and
//! whether that is the full preset), a table of every cell (n, ground truth
//! mean ± sd, median and quartiles, estimate, RMSE of equation 12.1, cross
//! tests), the thesis' numbers beside ours with the difference, whether the
//! ordering of the thesis' conditions holds in ours and with what
//! Mann-Whitney p, the thesis' words, the plots, and the notes on why we
//! differ. The notes come from the shipped preset of the same name when
//! there is one (they are written after the runs, so the preset's are the
//! current ones), else from the directory's study file.
//!
//! The report opens with one table of every thesis claim the studies test
//! (their `[[claim]]`s, from the same place as the notes): the thesis'
//! words, ours with its n, the verdict and, for each difference, its
//! explanation or "unexplained". `swarm study claims` prints that table
//! alone, without the runs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::figures::table_label;
use super::spec::{StudySpec, ThesisValue, Verdict};
use super::tables::{CellSummary, summarise};
use super::{RunRecord, STUDIES, Study, StudyDir, StudyRunError};
use crate::statistics::mann_whitney;

/// The report of the study directories, as markdown; plots are linked
/// relative to `base` (where the report will be written). With `copy_to`,
/// each study's plots are copied into `copy_to/<study>/` and linked there
/// (to commit a report without its runs).
pub fn report(dirs: &[PathBuf], base: &Path, copy_to: Option<&Path>) -> Result<String, StudyRunError> {
    let mut out = String::new();
    let _ = writeln!(out, "# Reproducing the thesis' simulation results\n");
    let _ = writeln!(
        out,
        "Written by `swarm study report {}` from the study directories' own runs; every number below comes from \
         them. \"Truth\" is the a posteriori mean fitness of a run's final best (its ground truth), \"estimate\" \
         what the algorithm believed of it, RMSE is equation 12.1 over a cell's runs.\n",
        dirs.iter().map(|d| relative(d, base)).collect::<Vec<_>>().join(" ")
    );
    let mut studies = Vec::new();
    for dir in dirs {
        let (d, study) = StudyDir::existing(dir)?;
        let records = d.records(&study);
        studies.push((d, study, records));
    }
    // The claims come before the table of studies: they are what the report
    // is read for (does the thesis reproduce?), the table of studies is its
    // bookkeeping (runs, wall time) and links the sections the claims'
    // rows link too.
    let specs: Vec<StudySpec> = studies.iter().map(|(_, s, _)| current_spec(s)).collect();
    out.push_str(&claims_table(&specs));
    let _ = writeln!(out, "| study | cells | runs per cell | finished | full preset | wall time |");
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    for (_, study, records) in &studies {
        let wall: f64 = records.iter().map(|r| r.wall_seconds).sum();
        let _ = writeln!(
            out,
            "| [{}](#{}) | {} | {} | {} of {} | {} | {:.0} s of one core |",
            study.spec.name,
            anchor(&study.spec.name),
            study.cells.len(),
            study.spec.runs,
            records.len(),
            study.runs().len(),
            fullness(study),
            wall
        );
    }
    out.push('\n');
    for (dir, study, records) in &studies {
        write_study(&mut out, dir, study, records, base, copy_to)?;
    }
    Ok(out)
}

/// Most cells a study's table lists in full.
const MAX_CELLS: usize = 40;

fn anchor(name: &str) -> String {
    name.chars().filter(|c| c.is_alphanumeric() || *c == '-').collect::<String>().to_lowercase()
}

/// Whether the directory ran the shipped preset in full.
fn fullness(study: &Study) -> String {
    match STUDIES.iter().find(|p| p.name == study.spec.name).and_then(|p| Study::preset(p.name).ok()) {
        Some(p) if p.spec.runs == study.spec.runs => {
            if study.spec.name.ends_with("-small") {
                "the -small variant".into()
            } else {
                "yes".into()
            }
        }
        Some(p) => format!("no: {} of its {} runs per cell", study.spec.runs, p.spec.runs),
        None => "not a shipped preset".into(),
    }
}

/// The study as its shipped preset of the same name says it now (its notes
/// and claims are written after the runs), else as its directory does.
fn current_spec(study: &Study) -> StudySpec {
    STUDIES
        .iter()
        .find(|p| p.name == study.spec.name)
        .and_then(|p| Study::preset(p.name).ok())
        .map(|p| p.spec)
        .unwrap_or_else(|| study.spec.clone())
}

fn notes(study: &Study) -> String {
    current_spec(study).notes
}

/// The report's opening table of the claims of these studies, without
/// their runs: each argument is a study directory or, when there is no
/// such directory, a shipped preset named by the path's last part (so the
/// report's own arguments give its table on a machine without the runs).
/// No argument: every shipped study, in [`crate::STUDIES`]' order.
pub fn claims(studies: &[PathBuf]) -> Result<String, StudyRunError> {
    let shipped: Vec<PathBuf>;
    let studies = if studies.is_empty() {
        shipped = crate::STUDIES.iter().map(|p| PathBuf::from(p.name)).collect();
        &shipped
    } else {
        studies
    };
    let mut specs = Vec::with_capacity(studies.len());
    for path in studies {
        let study = if path.join("study.toml").exists() {
            StudyDir::existing(path)?.1
        } else {
            let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
            Study::preset(&name)?
        };
        specs.push(current_spec(&study));
    }
    Ok(claims_table(&specs))
}

/// The claims of the studies, in their order: a count line, then a row per
/// claim (study, source, the thesis' claim, ours with its n, verdict,
/// explanation). Empty when no study has a claim.
pub fn claims_table(specs: &[StudySpec]) -> String {
    let rows: Vec<(&StudySpec, &super::spec::Claim)> =
        specs.iter().flat_map(|s| s.claims.iter().map(move |c| (s, c))).collect();
    if rows.is_empty() {
        return String::new();
    }
    let count = |v: Verdict| rows.iter().filter(|(_, c)| c.verdict == v).count();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} {}: {} agree, {} partly, {} differ, {} not testable at this n.\n",
        rows.len(),
        if rows.len() == 1 { "claim" } else { "claims" },
        count(Verdict::Agree),
        count(Verdict::Partly),
        count(Verdict::Differs),
        count(Verdict::Untestable)
    );
    let _ = writeln!(out, "| study | source | the thesis | ours | verdict | explanation |");
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    for (s, c) in rows {
        let explanation = if c.explanation.trim().is_empty() { "-".to_string() } else { cell_text(&c.explanation) };
        let _ = writeln!(
            out,
            "| [{}](#{}) | {} | {} | {} | {} | {explanation} |",
            s.name,
            anchor(&s.name),
            cell_text(&c.source),
            cell_text(&c.claim),
            cell_text(&c.ours),
            c.verdict.shown()
        );
    }
    out.push('\n');
    out
}

/// Text as one markdown table cell: on one line, its bars escaped.
fn cell_text(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ").replace('|', "\\|")
}

fn f3(v: f64) -> String {
    format!("{v:.3}")
}

fn write_study(
    out: &mut String,
    dir: &StudyDir,
    study: &Study,
    records: &[RunRecord],
    base: &Path,
    copy_to: Option<&Path>,
) -> Result<(), StudyRunError> {
    let s = &study.spec;
    let summaries = summarise(study, records);
    let _ = writeln!(out, "## {}\n", s.name);
    let _ = writeln!(out, "{}\n", s.description);
    let preset = STUDIES.iter().any(|p| p.name == s.name);
    let source = if preset { format!("--preset {}", s.name) } else { "--config STUDY.toml".into() };
    let _ = writeln!(out, "Command: `swarm study {source} --runs {}` ({}).\n", s.runs, fullness(study));
    if records.len() < study.runs().len() {
        let _ = writeln!(
            out,
            "**Incomplete**: {} of {} runs finished; the same command resumes it.\n",
            records.len(),
            study.runs().len()
        );
    }
    // The cells.
    let cross: Vec<&str> = s.cross_tests.iter().map(|t| t.name.as_str()).collect();
    // Q-learners: their final performance while learning, as the thesis
    // measures it (`RunRecord::learning`).
    let learning = summaries.iter().any(|c| c.learning.is_some());
    let _ = write!(out, "| cell | n | truth mean ± sd | median [q1, q3] | estimate | RMSE |");
    if learning {
        // Three spreads of it: over runs (the ± sd), over every robot of
        // every run, over runs episode by episode (`CellSummary`).
        let _ = write!(out, " learning mean ± sd | learning sd of robots | learning sd of episodes |");
    }
    for c in &cross {
        let _ = write!(out, " in {c} |");
    }
    let _ = writeln!(out);
    let _ = writeln!(out, "|---|---|---|---|---|---|{}", "---|".repeat(cross.len() + 3 * learning as usize));
    // A large grid (a landscape) shows its best and worst cells; the whole
    // table is the directory's summary.csv.
    let shown: Vec<&CellSummary> = if summaries.len() > MAX_CELLS {
        let mut by_truth: Vec<&CellSummary> = summaries.iter().collect();
        by_truth.sort_by(|a, b| {
            let t = |c: &CellSummary| c.truth.map(|d| d.mean).unwrap_or(f64::NEG_INFINITY);
            t(b).total_cmp(&t(a))
        });
        let mut picked: Vec<&CellSummary> = by_truth[..MAX_CELLS / 2].to_vec();
        picked.extend(&by_truth[by_truth.len() - MAX_CELLS / 4..]);
        picked
    } else {
        summaries.iter().collect()
    };
    for c in shown.iter().copied() {
        let (truth, quart) = match &c.truth {
            Some(t) => {
                (format!("{} ± {}", f3(t.mean), f3(t.sd)), format!("{} [{}, {}]", f3(t.median), f3(t.q1), f3(t.q3)))
            }
            None => ("-".into(), "-".into()),
        };
        let est = c.estimate.map(|e| format!("{} ± {}", f3(e.mean), f3(e.sd))).unwrap_or_else(|| "-".into());
        let rmse = c.rmse.map(f3).unwrap_or_else(|| "-".into());
        let _ = write!(out, "| {} | {} | {truth} | {quart} | {est} | {rmse} |", table_label(study, c.cell), c.n);
        if learning {
            let v = c.learning.map(|d| format!("{} ± {}", f3(d.mean), f3(d.sd))).unwrap_or_else(|| "-".into());
            let robots = c.learning_robots.map(|d| format!("{} (n {})", f3(d.sd), d.n)).unwrap_or_else(|| "-".into());
            let episodes = c.learning_episode_sd.map(f3).unwrap_or_else(|| "-".into());
            let _ = write!(out, " {v} | {robots} | {episodes} |");
        }
        for name in &cross {
            let v = c.cross.get(*name).map(|d| format!("{} ± {}", f3(d.mean), f3(d.sd))).unwrap_or_else(|| "-".into());
            let _ = write!(out, " {v} |");
        }
        let _ = writeln!(out);
    }
    out.push('\n');
    if shown.len() < summaries.len() {
        let _ = writeln!(
            out,
            "(The {} best and {} worst of {} cells by truth; every cell is in the study's summary.csv.)\n",
            MAX_CELLS / 2,
            MAX_CELLS / 4,
            summaries.len()
        );
    }
    // The thesis beside ours.
    let numbered: Vec<(&ThesisValue, Vec<&CellSummary>)> = s
        .thesis
        .iter()
        .filter(|t| t.value.is_some() && !crate::noise::is_noise_measure(t))
        .map(|t| (t, matching(t, &summaries)))
        .collect();
    if !numbered.is_empty() {
        let _ = writeln!(out, "Beside the thesis:\n");
        let _ = writeln!(out, "| source | cell | measure | thesis | ours | ours - thesis |");
        let _ = writeln!(out, "|---|---|---|---|---|---|");
        for (t, cells) in &numbered {
            let measure = t.measure.as_deref().unwrap_or("truth");
            let theirs = t.value.expect("filtered");
            for c in cells {
                let ours = measure_of(c, measure);
                let (o, d) = match ours {
                    Some(v) => {
                        (f3(v), format!("{:+.3} ({:+.0}%)", v - theirs, 100.0 * (v - theirs) / theirs.abs().max(1e-12)))
                    }
                    None => ("-".into(), "-".into()),
                };
                let _ =
                    writeln!(out, "| {} | {} | {measure} | {} | {o} (n {}) | {d} |", t.source, c.label, theirs, c.n);
            }
        }
        out.push('\n');
        write_ordering(out, &numbered, records);
    }
    write_comparisons(out, study, records);
    crate::noise::write(out, study, records);
    let quotes: Vec<&ThesisValue> = s.thesis.iter().filter(|t| !t.quote.is_empty()).collect();
    if !quotes.is_empty() {
        let _ = writeln!(out, "What the thesis says:\n");
        for t in quotes {
            let _ = writeln!(out, "> {} ({})\n", t.quote.trim(), t.source);
        }
    }
    let plots = dir.path().join("plots");
    if let Ok(entries) = std::fs::read_dir(&plots) {
        let mut files: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "png"))
            .collect();
        files.sort();
        for f in files {
            let f = match copy_to {
                Some(to) => {
                    let target = to.join(&s.name).join(f.file_name().expect("a png file"));
                    let fail = |e: std::io::Error| StudyRunError::Dir {
                        path: target.display().to_string(),
                        reason: e.to_string(),
                    };
                    std::fs::create_dir_all(target.parent().expect("under copy_to")).map_err(fail)?;
                    std::fs::copy(&f, &target).map_err(fail)?;
                    target
                }
                None => f,
            };
            let shown = relative(&f, base);
            let name = f.file_stem().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
            let _ = writeln!(out, "![{} {name}]({shown})\n", s.name);
        }
    }
    let n = notes(study);
    if !n.trim().is_empty() {
        let _ = writeln!(out, "Notes: {}\n", n.trim());
    }
    Ok(())
}

/// Whether ours orders the thesis' conditions as the thesis does, pair by
/// pair, with the two-sided Mann-Whitney p of the two cells' truths.
fn write_ordering(out: &mut String, numbered: &[(&ThesisValue, Vec<&CellSummary>)], records: &[RunRecord]) {
    let single: Vec<(&ThesisValue, &CellSummary)> =
        numbered.iter().filter(|(_, c)| c.len() == 1).map(|(t, c)| (*t, c[0])).collect();
    let mut lines = Vec::new();
    let (mut agree, mut pairs) = (0, 0);
    for (i, (a, ca)) in single.iter().enumerate() {
        for (b, cb) in &single[i + 1..] {
            let m = a.measure.as_deref().unwrap_or("truth");
            if m != b.measure.as_deref().unwrap_or("truth") || ca.cell == cb.cell {
                continue;
            }
            let (ta, tb) = (a.value.expect("numbered"), b.value.expect("numbered"));
            let (Some(oa), Some(ob)) = (measure_of(ca, m), measure_of(cb, m)) else { continue };
            if ta == tb {
                continue;
            }
            pairs += 1;
            let same = (ta > tb) == (oa > ob);
            agree += same as usize;
            let p = if m == "truth" {
                let va: Vec<f64> = records.iter().filter(|r| r.key.cell == ca.cell).filter_map(|r| r.truth()).collect();
                let vb: Vec<f64> = records.iter().filter(|r| r.key.cell == cb.cell).filter_map(|r| r.truth()).collect();
                format!(", Mann-Whitney p = {:.2e}", mann_whitney(&va, &vb).p_two_sided)
            } else {
                String::new()
            };
            let (hi, lo) = if ta > tb { (&ca.label, &cb.label) } else { (&cb.label, &ca.label) };
            lines.push(format!(
                "- thesis: {hi} > {lo} on {m}; ours: {}{p}",
                if same { "the same order" } else { "**the opposite order**" }
            ));
        }
    }
    if pairs > 0 {
        let _ = writeln!(out, "Ordering: ours agrees with the thesis on {agree} of {pairs} pairs of conditions.\n");
        // Long lists stay readable: the disagreements first, then at most 12 more.
        lines.sort_by_key(|l| !l.contains("opposite"));
        let shown = lines.len().min(12.max(lines.iter().filter(|l| l.contains("opposite")).count()));
        for l in &lines[..shown] {
            let _ = writeln!(out, "{l}");
        }
        if shown < lines.len() {
            let _ = writeln!(out, "- ... and {} more pairs in the same order", lines.len() - shown);
        }
        out.push('\n');
    }
}

/// The variants compared at each grid point: medians and the two-sided
/// Mann-Whitney p of the runs' truths and of each cross test (the tests
/// the thesis quotes p values of, figures 8.3 and 11.7).
fn write_comparisons(out: &mut String, study: &Study, records: &[RunRecord]) {
    let variants = &study.spec.variants;
    if variants.len() < 2 || variants.len() > 6 || study.cells.len() > MAX_CELLS {
        return;
    }
    let values = |cell: usize, measure: Option<&str>| -> Vec<f64> {
        records
            .iter()
            .filter(|r| r.key.cell == cell)
            .filter_map(|r| match measure {
                None => r.truth(),
                Some(name) => r.cross.iter().find(|c| c.name == name).map(|c| c.mean),
            })
            .collect()
    };
    let median =
        |v: &[f64]| crate::statistics::SampleSummary::of(v).map(|d| f3(d.median)).unwrap_or_else(|| "-".into());
    let mut lines = Vec::new();
    for a in &study.cells {
        for b in study.cells.iter().filter(|b| b.index > a.index && b.point == a.point) {
            let (va, vb) = (a.variant.as_deref().unwrap_or("-"), b.variant.as_deref().unwrap_or("-"));
            let mut measures: Vec<Option<&str>> = vec![None];
            measures.extend(study.spec.cross_tests.iter().map(|t| Some(t.name.as_str())));
            let parts: Vec<String> = measures
                .into_iter()
                .filter_map(|m| {
                    let (x, y) = (values(a.index, m), values(b.index, m));
                    if x.is_empty() || y.is_empty() {
                        return None;
                    }
                    let p = mann_whitney(&x, &y).p_two_sided;
                    Some(format!("{} medians {} vs {}, p = {p:.2e}", m.unwrap_or("truth"), median(&x), median(&y)))
                })
                .collect();
            if parts.is_empty() {
                continue;
            }
            let at = table_label(study, a.index);
            let at = at.split(", ").skip(1).collect::<Vec<_>>().join(", ");
            let at = if at.is_empty() { String::new() } else { format!(" ({at})") };
            lines.push(format!("- {va} vs {vb}{at}: {}", parts.join("; ")));
        }
    }
    if !lines.is_empty() {
        let _ = writeln!(out, "Variants compared (two-sided Mann-Whitney U over runs):\n");
        for l in lines {
            let _ = writeln!(out, "{l}");
        }
        out.push('\n');
    }
}

fn matching<'a>(t: &ThesisValue, summaries: &'a [CellSummary]) -> Vec<&'a CellSummary> {
    match &t.cell {
        Some(cell) => {
            let exact: Vec<&CellSummary> = summaries.iter().filter(|c| &c.label == cell).collect();
            if exact.is_empty() {
                summaries.iter().filter(|c| c.label.contains(cell.as_str())).collect()
            } else {
                exact
            }
        }
        None => summaries.iter().collect(),
    }
}

fn measure_of(c: &CellSummary, measure: &str) -> Option<f64> {
    match measure {
        "truth" => c.truth.map(|d| d.mean),
        "rmse" => c.rmse,
        "estimate" => c.estimate.map(|d| d.mean),
        "learning" => c.learning.map(|d| d.mean),
        other => c.cross.get(other).map(|d| d.mean),
    }
}

/// `path` relative to `base` when it is under it, else as it is (so a report
/// written with `--relative-to .` names no path of the machine it ran on).
fn relative(path: &Path, base: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (p, b) = (abs(path), abs(base));
    p.strip_prefix(&b).map(|r| r.display().to_string()).unwrap_or_else(|_| path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_claims_table_has_a_row_per_claim_and_its_count_adds_up() {
        let specs: Vec<StudySpec> =
            STUDIES.iter().map(|p| Study::preset(p.name).unwrap_or_else(|e| panic!("{}: {e}", p.name)).spec).collect();
        let claims: Vec<&super::super::spec::Claim> = specs.iter().flat_map(|s| &s.claims).collect();
        assert!(!claims.is_empty(), "the shipped studies have claims");
        let table = claims_table(&specs);
        let rows: Vec<&str> = table.lines().filter(|l| l.starts_with("| [")).collect();
        assert_eq!(rows.len(), claims.len(), "a row per claim");
        for s in &specs {
            let mine = rows.iter().filter(|r| r.starts_with(&format!("| [{}](#{}) |", s.name, anchor(&s.name))));
            assert_eq!(mine.count(), s.claims.len(), "{}'s rows", s.name);
        }
        // Every row has its six cells (a bar in a claim's text is escaped).
        for r in &rows {
            assert_eq!(r.replace("\\|", "").matches('|').count(), 7, "{r}");
        }
        let numbers: Vec<usize> = table
            .lines()
            .next()
            .expect("a count line")
            .split(|c: char| !c.is_ascii_digit())
            .filter(|w| !w.is_empty())
            .map(|w| w.parse().expect("digits"))
            .collect();
        let count = |v: Verdict| claims.iter().filter(|c| c.verdict == v).count();
        assert_eq!(
            numbers,
            vec![
                claims.len(),
                count(Verdict::Agree),
                count(Verdict::Partly),
                count(Verdict::Differs),
                count(Verdict::Untestable)
            ]
        );
        assert_eq!(numbers[1..].iter().sum::<usize>(), numbers[0], "the verdicts add up to the claims");
        for v in Verdict::ALL {
            let shown = format!("| {} |", v.shown());
            assert_eq!(rows.iter().filter(|r| r.contains(&shown)).count(), count(v), "{shown}");
        }
    }

    #[test]
    fn a_claim_is_one_table_cell() {
        assert_eq!(cell_text("a | b\n  c"), "a \\| b c");
        let spec = Study::from_toml(
            "name = \"s\"\nbase = \"quick\"\n[[claim]]\nsource = \"fig 1\"\nclaim = \"\"\"x\ny\"\"\"\nours = \"1 | 2\"\nverdict = \"differs\"\nexplanation = \"unexplained\"\n",
            "test",
            Path::new("."),
        )
        .unwrap()
        .spec;
        let table = claims_table(std::slice::from_ref(&spec));
        assert!(table.starts_with("1 claim: 0 agree, 0 partly, 1 differ, 0 not testable at this n."), "{table}");
        assert!(table.contains("| [s](#s) | fig 1 | x y | 1 \\| 2 | differs | unexplained |"), "{table}");
        assert_eq!(claims_table(&[]), "");
    }
}
