//! What `swarm study` says and does around the runs: the study a command
//! line asks for ([`StudyRequest`]), the list of shipped studies, a dry
//! run's cells and budgets, the summary after running, plotting and
//! merging directories. Text is returned, not printed: the command prints it.

use std::path::{Path, PathBuf};

use crate::tables::{self, CellSummary};
use crate::{Executed, Shard, Study, StudyDir, StudyError, StudyRunError};

/// Why `swarm study` cannot do what it is asked.
#[derive(Debug, thiserror::Error)]
pub enum RequestError {
    #[error("give --preset NAME or --config FILE (see `swarm study --list`)")]
    NoStudy,
    #[error("--runs is 0, must be at least 1")]
    NoRuns,
    #[error("--jobs is 0, must be at least 1")]
    NoJobs,
    #[error("{0}")]
    Shard(String),
    #[error("study directory {0} has no finished run to plot")]
    NothingToPlot(String),
    #[error("cannot write the study's tables: {0}")]
    Tables(std::io::Error),
    #[error(transparent)]
    Study(#[from] StudyError),
    #[error(transparent)]
    Run(#[from] StudyRunError),
}

/// The study a command line names, with its overrides: `swarm study`'s
/// options (clap's derive, so each is documented once).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct StudyRequest {
    /// A shipped study (see `swarm study --list`).
    #[arg(long, conflicts_with = "config")]
    pub preset: Option<String>,
    /// A study TOML file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Runs per cell [default: the study's].
    #[arg(long)]
    pub runs: Option<u32>,
    /// Runs at a time, one per worker thread [default: every core].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Study directory [default: studies/<name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only the K-th of M slices (for a cluster's job array; join the
    /// slices with `swarm study merge`).
    #[arg(long, value_name = "K/M")]
    pub shard: Option<String>,
}

/// A study ready to run: its directory, its slice and its workers.
pub struct Opened {
    pub study: Study,
    pub dir: StudyDir,
    pub shard: Shard,
    pub jobs: usize,
    /// Runs of the slice, and those of them already done.
    pub total: usize,
    pub done: usize,
}

impl StudyRequest {
    /// The study with the overrides applied.
    pub fn study(&self) -> Result<Study, RequestError> {
        let mut study = match (&self.preset, &self.config) {
            (Some(p), _) => Study::preset(p)?,
            (None, Some(path)) => Study::from_file(path)?,
            (None, None) => return Err(RequestError::NoStudy),
        };
        if let Some(n) = self.runs {
            if n == 0 {
                return Err(RequestError::NoRuns);
            }
            study.spec.runs = n;
        }
        Ok(study)
    }

    /// Opens (or resumes) the study's directory for its slice.
    pub fn open(&self, study: Study) -> Result<Opened, RequestError> {
        let shard = match &self.shard {
            Some(s) => Shard::parse(s).map_err(RequestError::Shard)?,
            None => Shard::ALL,
        };
        let jobs = self.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
        if jobs == 0 {
            return Err(RequestError::NoJobs);
        }
        let out = self.out.clone().unwrap_or_else(|| Path::new("studies").join(&study.spec.name));
        let dir = StudyDir::open(&out, &study)?;
        let runs = shard.select(&study.runs());
        let done = runs.iter().filter(|k| dir.is_done(**k)).count();
        Ok(Opened { total: runs.len(), done, study, dir, shard, jobs })
    }
}

/// Everything after a start's runs, in order: the tables of every
/// finished run (written even when the start failed part way, so that
/// nothing finished is lost), the summary, the plots once the study is
/// complete (unless `plots` is false), where the results are and what is
/// left. Returns the text to print; `executed` is the start's outcome,
/// whose error comes back after the tables are written.
pub fn finish(opened: &Opened, executed: Result<Executed, StudyRunError>, plots: bool) -> Result<String, RequestError> {
    let (study, dir) = (&opened.study, &opened.dir);
    let records = dir.records(study);
    let summaries = tables::write_all(dir, study, &records).map_err(RequestError::Tables)?;
    let executed = executed?;
    let mut text = summary(opened, &executed, &summaries);
    if records.len() == study.runs().len() && plots && !study.spec.plots.is_empty() {
        let written = crate::figures::draw(dir, study, &records)?;
        text.push_str(&format!("plots:        {} in {}\n", written.len(), dir.path().join("plots").display()));
    }
    text.push_str(&format!("results:      {} ({:.1} MB)\n", dir.path().display(), dir.size() as f64 / 1e6));
    if executed.left > 0 {
        text.push_str(&format!("stopped:      start the same command again to run the {} runs left\n", executed.left));
    }
    Ok(text)
}

/// After running: the tables written, and what this start did per cell.
pub fn summary(opened: &Opened, executed: &Executed, summaries: &[CellSummary]) -> String {
    let Opened { study, shard, jobs, .. } = opened;
    let mut text = format!(
        "study:        {} ({} cells x {} runs{}; {} jobs)\n",
        study.spec.name,
        study.cells.len(),
        study.spec.runs,
        if *shard == Shard::ALL { String::new() } else { format!(", shard {}/{}", shard.index, shard.of) },
        jobs
    );
    text.push_str(&format!(
        "runs:         {} finished now in {:.1} s, {} were done before, {} left\n",
        executed.finished, executed.wall_seconds, executed.skipped, executed.left
    ));
    for s in summaries {
        match &s.truth {
            Some(t) => text.push_str(&format!(
                "  {:<48} n {:>3}  truth {:.3} +- {:.3} (median {:.3}){}\n",
                s.label,
                s.n,
                t.mean,
                t.sd,
                t.median,
                s.rmse.map(|r| format!("  rmse {r:.3}")).unwrap_or_default()
            )),
            None => text.push_str(&format!("  {:<48} n {:>3}\n", s.label, s.n)),
        }
    }
    text
}

/// Cells, runs and budgets (equations 5.1 and 5.2, plus the a posteriori
/// evaluations) of a study, without running it.
pub fn dry_run(study: &Study) -> String {
    let mut text = format!("study:        {} ({})\n", study.spec.name, study.origin);
    text.push_str(&format!("{:>4}  {:<56} {:>8} {:>10} {:>10}\n", "cell", "label", "evals", "sim. h/run", "robot-h"));
    let (mut hours, mut robot_hours) = (0.0, 0.0);
    for c in &study.cells {
        let Some(e) = c.subject.experiment() else {
            text.push_str(&format!(
                "{:>4}  {:<56} {:>8} {:>10} {:>10}\n",
                c.index,
                c.label,
                c.subject.learning_evaluations(),
                "-",
                "-"
            ));
            continue;
        };
        let b = e.budget();
        let learning = if e.learning.set_params().is_none() { b.evaluations } else { 0 };
        let ev = &e.evaluation;
        let truth_points = match ev.ground_truth_every.filter(|&k| k > 0) {
            Some(k) => (e.learning.optimizer().iterations() / k.max(1)) as u64 + 1,
            None => 0,
        };
        let cross: u64 =
            study.spec.cross_tests.iter().map(|t| t.evaluations.unwrap_or(ev.final_evaluations) as u64).sum();
        let tests = ev.final_evaluations as u64 + cross;
        let truths = truth_points * ev.ground_truth_evaluations as u64;
        let after = tests + truths;
        let h = (b.wall_clock_time * learning as f64 / b.evaluations.max(1) as f64
            + tests as f64 * e.test_seconds()
            + truths as f64 * e.arena.evaluation_seconds)
            / 3600.0;
        hours += h * study.spec.runs as f64;
        robot_hours += h * e.robots as f64 * study.spec.runs as f64;
        text.push_str(&format!(
            "{:>4}  {:<56} {:>8} {:>10.1} {:>10.1}\n",
            c.index,
            c.label,
            learning + after,
            h,
            h * e.robots as f64
        ));
    }
    text.push_str(&format!(
        "total:        {} cells x {} runs = {} runs, {:.0} simulated hours of the arena, {:.0} of robots\n",
        study.cells.len(),
        study.spec.runs,
        study.runs().len(),
        hours,
        robot_hours
    ));
    text
}

/// The shipped studies, one line each with what it reproduces.
pub fn list() -> Result<String, StudyError> {
    let mut text = format!("{:<24} {:>6} {:>5} {:>10}  reproduces\n", "study", "cells", "runs", "evaluations");
    for p in crate::STUDIES {
        let s = Study::preset(p.name)?;
        let evaluations: u64 =
            s.cells.iter().map(|c| c.subject.learning_evaluations()).sum::<u64>() * s.spec.runs as u64;
        // The description's first clause: what the study reproduces.
        let what = s.spec.description.split(": ").next().unwrap_or_default();
        let what = if what.chars().count() > 90 {
            format!("{}...", what.chars().take(87).collect::<String>())
        } else {
            what.to_string()
        };
        text.push_str(&format!("{:<24} {:>6} {:>5} {:>10}  {what}\n", p.name, s.cells.len(), s.spec.runs, evaluations));
    }
    Ok(text)
}

/// Draws a study directory's plots; the files written.
pub fn plot(path: &Path) -> Result<Vec<PathBuf>, RequestError> {
    let (dir, study) = StudyDir::existing(path)?;
    let records = dir.records(&study);
    if records.is_empty() {
        return Err(RequestError::NothingToPlot(path.display().to_string()));
    }
    Ok(crate::figures::draw(&dir, &study, &records)?)
}

/// Joins shard directories into `out` (the first by default) and writes
/// the tables; says what it copied.
pub fn merge(dirs: &[PathBuf], out: Option<&Path>) -> Result<String, RequestError> {
    let out = out.map(Path::to_path_buf).unwrap_or_else(|| dirs[0].clone());
    let (dir, study, copied) = crate::merge(&out, dirs)?;
    let records = dir.records(&study);
    tables::write_all(&dir, &study, &records).map_err(RequestError::Tables)?;
    Ok(format!(
        "merged:       {copied} runs copied into {}; {} of {} runs there\n",
        out.display(),
        records.len(),
        study.runs().len()
    ))
}
