//! `swarm study`'s command line: many in-process runs over a grid of
//! conditions, in parallel and resumable, with their tables, plots and
//! report (`study`, `study::overview`); the progress bar over runs.

use std::path::PathBuf;

use engine::shutdown::Shutdown;
use indicatif::{ProgressBar, ProgressStyle};
use study::overview::{self, StudyRequest};

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct StudyArgs {
    #[command(subcommand)]
    pub action: Option<Action>,
    #[command(flatten)]
    pub request: StudyRequest,
    /// List the shipped studies.
    #[arg(long)]
    pub list: bool,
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
        Some(Action::Plot { dir }) => {
            overview::plot(dir)?.iter().for_each(|w| println!("{}", w.display()));
            return Ok(());
        }
        Some(Action::Merge { dirs, out }) => {
            print!("{}", overview::merge(dirs, out.as_deref())?);
            return Ok(());
        }
        Some(Action::Report { dirs, relative_to, copy_plots }) => {
            let base = relative_to.clone().unwrap_or_else(|| PathBuf::from("."));
            print!("{}", study::report::report(dirs, &base, copy_plots.as_deref())?);
            return Ok(());
        }
        Some(Action::Claims { studies }) => {
            print!("{}", study::report::claims(studies)?);
            return Ok(());
        }
        None => {}
    }
    if args.list {
        print!("{}", overview::list()?);
        return Ok(());
    }
    let study = args.request.study()?;
    if args.dry_run {
        print!("{}", overview::dry_run(&study));
        return Ok(());
    }
    let opened = args.request.open(study)?;
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(opened.total as u64) };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {prefix} [{bar:30}] run {pos}/{len} {msg} ({elapsed_precise}, eta {eta})",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(opened.study.spec.name.clone());
    bar.set_position(opened.done as u64);
    // The ETA counts only this start's runs.
    bar.reset_eta();
    let shutdown = Shutdown::on_ctrl_c();
    let on_progress = |p: study::Progress<'_>| {
        bar.set_position(p.done as u64);
        let truth = p.record.truth().map(|t| format!("{t:.3}")).unwrap_or_else(|| "-".into());
        bar.set_message(format!("| last: {} seed {} truth {truth}", p.record.label, p.record.key.seed));
    };
    let executed = study::execute(&opened.study, &opened.dir, opened.shard, opened.jobs, &shutdown, &on_progress);
    bar.finish_and_clear();
    print!("{}", overview::finish(&opened, executed, !args.no_plots)?);
    Ok(())
}
