//! `swarm study`: many in-process runs over a grid of conditions, in
//! parallel and resumable, with their tables, plots and report (the library
//! is `launch::study`).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use launch::shutdown::Shutdown;
use launch::study::{self, Shard, Study, StudyDir, tables};

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct StudyArgs {
    #[command(subcommand)]
    pub action: Option<Action>,
    /// A shipped study (see `swarm study --list`).
    #[arg(long, conflicts_with = "config")]
    pub preset: Option<String>,
    /// A study TOML file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// List the shipped studies.
    #[arg(long)]
    pub list: bool,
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
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Do not draw the plots at the end.
    #[arg(long)]
    pub no_plots: bool,
    /// Show the cells and their budgets, run nothing.
    #[arg(long)]
    pub dry_run: bool,
}

#[derive(clap::Subcommand, Debug)]
pub enum Action {
    /// Draw a study directory's plots into DIR/plots
    Plot { dir: PathBuf },
    /// Join shard directories (into the first, or --out)
    Merge {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write the report of study directories (markdown, to standard output)
    Report {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where the plots are linked from [default: the current directory].
        #[arg(long)]
        relative_to: Option<PathBuf>,
        /// Copy each study's plots into DIR/<study>/ and link them there.
        #[arg(long, value_name = "DIR")]
        copy_plots: Option<PathBuf>,
    },
    /// Print the report's opening table of thesis claims, without the runs
    /// (markdown, to standard output)
    Claims {
        /// Study directories, or shipped presets by name (a path that is
        /// not a study directory names the preset of its last part, so the
        /// report's arguments work) [default: every shipped study].
        studies: Vec<PathBuf>,
    },
}

pub fn run(args: &StudyArgs) -> anyhow::Result<()> {
    match &args.action {
        Some(Action::Plot { dir }) => return plot(dir),
        Some(Action::Merge { dirs, out }) => return merge(dirs, out.as_deref()),
        Some(Action::Report { dirs, relative_to, copy_plots }) => {
            let base = relative_to.clone().unwrap_or_else(|| PathBuf::from("."));
            print!("{}", study::report::report(dirs, &base, copy_plots.as_deref())?);
            return Ok(());
        }
        Some(Action::Claims { studies }) => {
            let all: Vec<PathBuf>;
            let studies = if studies.is_empty() {
                all = study::STUDIES.iter().map(|p| PathBuf::from(p.name)).collect();
                &all
            } else {
                studies
            };
            print!("{}", study::report::claims(studies)?);
            return Ok(());
        }
        None => {}
    }
    if args.list {
        return list();
    }
    let mut study = match (&args.preset, &args.config) {
        (Some(p), _) => Study::preset(p)?,
        (None, Some(path)) => Study::from_file(path)?,
        (None, None) => bail!("give --preset NAME or --config FILE (see `swarm study --list`)"),
    };
    if let Some(n) = args.runs {
        if n == 0 {
            bail!("--runs is 0, must be at least 1");
        }
        study.spec.runs = n;
    }
    if args.dry_run {
        return dry_run(&study);
    }
    let shard = match &args.shard {
        Some(s) => Shard::parse(s).map_err(anyhow::Error::msg)?,
        None => Shard::ALL,
    };
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    if jobs == 0 {
        bail!("--jobs is 0, must be at least 1");
    }
    let out = args.out.clone().unwrap_or_else(|| Path::new("studies").join(&study.spec.name));
    let dir = StudyDir::open(&out, &study)?;
    let total = shard.select(&study.runs()).len();
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(total as u64) };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {prefix} [{bar:30}] run {pos}/{len} {msg} ({elapsed_precise}, eta {eta})",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(study.spec.name.clone());
    bar.set_position(shard.select(&study.runs()).iter().filter(|k| dir.is_done(**k)).count() as u64);
    // The ETA counts only this start's runs.
    bar.reset_eta();
    let shutdown = Shutdown::on_ctrl_c();
    let on_progress = |p: study::Progress<'_>| {
        bar.set_position(p.done as u64);
        let truth = p.record.truth().map(|t| format!("{t:.3}")).unwrap_or_else(|| "-".into());
        bar.set_message(format!("| last: {} seed {} truth {truth}", p.record.label, p.record.key.seed));
    };
    let executed = study::execute(&study, &dir, shard, jobs, &shutdown, &on_progress);
    bar.finish_and_clear();
    let records = dir.records(&study);
    let summaries = tables::write_all(&dir, &study, &records).context("cannot write the study's tables")?;
    let executed = executed?;
    println!(
        "study:        {} ({} cells x {} runs{}; {} jobs)",
        study.spec.name,
        study.cells.len(),
        study.spec.runs,
        if shard == Shard::ALL { String::new() } else { format!(", shard {}/{}", shard.index, shard.of) },
        jobs
    );
    println!(
        "runs:         {} finished now in {:.1} s, {} were done before, {} left",
        executed.finished, executed.wall_seconds, executed.skipped, executed.left
    );
    for s in &summaries {
        match &s.truth {
            Some(t) => println!(
                "  {:<48} n {:>3}  truth {:.3} +- {:.3} (median {:.3}){}",
                s.label,
                s.n,
                t.mean,
                t.sd,
                t.median,
                s.rmse.map(|r| format!("  rmse {r:.3}")).unwrap_or_default()
            ),
            None => println!("  {:<48} n {:>3}", s.label, s.n),
        }
    }
    let complete = records.len() == study.runs().len();
    if complete && !args.no_plots && !study.spec.plots.is_empty() {
        let written = study::figures::draw(&dir, &study, &records)?;
        println!("plots:        {} in {}", written.len(), dir.path().join("plots").display());
    }
    println!("results:      {} ({:.1} MB)", dir.path().display(), dir.size() as f64 / 1e6);
    if executed.left > 0 {
        println!("stopped:      start the same command again to run the {} runs left", executed.left);
    }
    Ok(())
}

/// Cells, runs and budgets (equations 5.1 and 5.2, plus the a posteriori
/// evaluations) of a study, without running it.
fn dry_run(study: &Study) -> anyhow::Result<()> {
    println!("study:        {} ({})", study.spec.name, study.origin);
    println!("{:>4}  {:<56} {:>8} {:>10} {:>10}", "cell", "label", "evals", "sim. h/run", "robot-h");
    let (mut hours, mut robot_hours) = (0.0, 0.0);
    for c in &study.cells {
        let Some(e) = c.subject.experiment() else {
            println!("{:>4}  {:<56} {:>8} {:>10} {:>10}", c.index, c.label, c.subject.learning_evaluations(), "-", "-");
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
        println!("{:>4}  {:<56} {:>8} {:>10.1} {:>10.1}", c.index, c.label, learning + after, h, h * e.robots as f64);
    }
    println!(
        "total:        {} cells x {} runs = {} runs, {:.0} simulated hours of the arena, {:.0} of robots",
        study.cells.len(),
        study.spec.runs,
        study.runs().len(),
        hours,
        robot_hours
    );
    Ok(())
}

fn list() -> anyhow::Result<()> {
    let mut text = format!("{:<24} {:>6} {:>5} {:>10}  reproduces\n", "study", "cells", "runs", "evaluations");
    for p in study::STUDIES {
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
    print!("{text}");
    Ok(())
}

fn plot(path: &Path) -> anyhow::Result<()> {
    let (dir, study) = StudyDir::existing(path)?;
    let records = dir.records(&study);
    if records.is_empty() {
        bail!("study directory {} has no finished run to plot", path.display());
    }
    let written = study::figures::draw(&dir, &study, &records)?;
    for w in &written {
        println!("{}", w.display());
    }
    Ok(())
}

fn merge(dirs: &[PathBuf], out: Option<&Path>) -> anyhow::Result<()> {
    let out = out.map(Path::to_path_buf).unwrap_or_else(|| dirs[0].clone());
    let (dir, study, copied) = study::merge(&out, dirs)?;
    let records = dir.records(&study);
    tables::write_all(&dir, &study, &records).context("cannot write the study's tables")?;
    println!(
        "merged:       {copied} runs copied into {}; {} of {} runs there",
        out.display(),
        records.len(),
        study.runs().len()
    );
    Ok(())
}
