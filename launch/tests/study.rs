//! `swarm study`: a study's run is `swarm run --in-process`'s run, a killed
//! study resumes without losing or repeating a run, shards merge into the
//! whole, and the plots are real pictures.

mod support;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use engine::shutdown::Shutdown;
use study::{RunRecord, Shard, Study, StudyDir};
use support::process::{Proc, swarm, tail};
use support::runs::{Mode, TempDir, swarm_run};

/// A study of `runs` short runs per cell over 1 and 2 robots, with ground
/// truth every 2nd iteration and a cross test.
fn small_study(runs: u32, iterations: u32) -> String {
    format!(
        r#"
name = "test-study"
base = "quick"
runs = {runs}
seed = 5
[grid]
robots = [1, 2]
"learning.optimizer.pso.iterations" = [{iterations}]
[evaluation]
final-evaluations = 3
ground-truth-every = 2
ground-truth-evaluations = 2
[[cross-test]]
name = "square-2m"
set = {{ "arena.environment" = "square-2m" }}
evaluations = 2
[[plot]]
kind = "curves"
[[plot]]
kind = "box"
[[plot]]
kind = "sweep"
x = "robots"
[[plot]]
kind = "trajectories"
[[plot]]
kind = "steps"
[[plot]]
kind = "matrix"
[[plot]]
kind = "rmse"
"#
    )
}

fn write_study(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("study.toml");
    std::fs::write(&path, text).expect("temp dir is writable");
    path
}

/// A record without its wall-clock time (what may differ between two runs
/// of the same thing).
fn timeless(mut r: RunRecord) -> RunRecord {
    r.wall_seconds = 0.0;
    r
}

#[test]
fn a_study_run_is_the_in_process_run_of_its_experiment() {
    let tmp = TempDir::new("study-equals-run");
    let study = Study::from_toml(&small_study(1, 4), "test", tmp.path()).unwrap();
    let key = study.runs()[1];
    assert_eq!(key.cell, 1, "robots=2");
    let record = study::run_one(&study, key, None, &Shutdown::new()).unwrap();
    let mut exp = study.experiment(key);
    exp.name = "study-equals-run".into();
    let run = swarm_run(&exp, Mode::InProcess, tmp.path(), Duration::from_secs(120));
    let best = run.final_best();
    assert_eq!(best["estimated_fitness"].as_f64(), record.final_estimate);
    assert_eq!(best["samples"].as_u64(), Some(record.final_samples));
    let truth = record.final_truth.as_ref().unwrap();
    assert_eq!(best["evaluated_mean"].as_f64(), Some(truth.mean()));
    assert_eq!(best["evaluated_std"].as_f64(), Some(truth.std_dev()));
    assert_eq!(run.summary["evaluations"].as_u64(), Some(record.evaluations));
    let truths = run.summary["ground_truth"].as_array().unwrap();
    let measured: Vec<_> = record.curve.iter().filter(|p| p.truth_mean.is_some()).collect();
    assert_eq!(truths.len(), measured.len());
    for (t, p) in truths.iter().zip(measured) {
        assert_eq!(t["iteration"].as_u64(), Some(p.iteration as u64));
        assert_eq!(t["truth_mean"].as_f64(), p.truth_mean);
    }
    for (row, p) in record.curve.iter().enumerate() {
        assert_eq!(run.history_value(row, "estimated_best").parse::<f64>().ok(), Some(p.estimate), "iteration {row}");
    }
}

#[test]
fn shards_merged_are_the_whole_study() {
    let tmp = TempDir::new("study-shards");
    let study = Study::from_toml(&small_study(3, 3), "test", tmp.path()).unwrap();
    let quiet = |_: study::Progress<'_>| {};
    let whole = StudyDir::open(&tmp.path().join("whole"), &study).unwrap();
    let done = study::execute(&study, &whole, Shard::ALL, 2, &Shutdown::new(), &quiet).unwrap();
    assert_eq!((done.finished, done.skipped, done.left), (6, 0, 0));
    let mut parts = Vec::new();
    for k in 1..=3 {
        let path = tmp.path().join(format!("shard-{k}"));
        let dir = StudyDir::open(&path, &study).unwrap();
        let shard = Shard::parse(&format!("{k}/3")).unwrap();
        let done = study::execute(&study, &dir, shard, 1, &Shutdown::new(), &quiet).unwrap();
        assert_eq!(done.finished, 2, "6 runs over 3 shards");
        assert_eq!(dir.records(&study).len(), 2);
        parts.push(path);
    }
    let merged_path = tmp.path().join("merged");
    let (merged, _, copied) = study::merge(&merged_path, &parts).unwrap();
    assert_eq!(copied, 6);
    let a: Vec<RunRecord> = whole.records(&study).into_iter().map(timeless).collect();
    let b: Vec<RunRecord> = merged.records(&study).into_iter().map(timeless).collect();
    assert_eq!(a.len(), 6);
    assert_eq!(a, b, "the merged shards hold exactly the whole study's runs");
    // A shard of another study is refused.
    let other = Study::from_toml(&small_study(3, 4), "other", tmp.path()).unwrap();
    let err = StudyDir::open(&parts[0], &other).unwrap_err().to_string();
    assert!(err.contains("holds another study"), "{err}");
}

#[test]
fn a_killed_study_resumes_without_losing_or_repeating_a_run() {
    let tmp = TempDir::new("study-resume");
    // 2 cells x 12 runs of about 0.1 s each.
    let config = write_study(tmp.path(), &small_study(12, 5));
    let out = tmp.path().join("out");
    let start = || {
        let mut cmd = swarm(["study", "--quiet", "--no-plots", "--jobs", "2", "--config"]);
        cmd.arg(&config).arg("--out").arg(&out);
        cmd
    };
    let runs_dir = out.join("runs");
    let count = || {
        std::fs::read_dir(&runs_dir)
            .map(|d| d.filter_map(Result::ok).filter(|e| e.path().extension().is_some_and(|x| x == "json")).count())
            .unwrap_or(0)
    };
    let mut first = Proc::spawn("swarm study (killed)", start(), &tmp.path().join("first.log"));
    let deadline = Instant::now() + Duration::from_secs(120);
    while count() < 4 {
        assert!(first.try_wait().is_none(), "the study ended before it could be killed:\n{}", tail(&first.log(), 20));
        assert!(Instant::now() < deadline, "no 4 runs within 120 s:\n{}", tail(&first.log(), 20));
        std::thread::sleep(Duration::from_millis(5));
    }
    first.signal(libc::SIGKILL);
    let _ = first.wait(Duration::from_secs(10));
    // Every file there is a whole record (written atomically), none torn.
    let study = Study::from_file(&config).unwrap();
    let dir = StudyDir::open(&out, &study).unwrap();
    let before: Vec<(PathBuf, std::time::SystemTime)> = std::fs::read_dir(&runs_dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| (e.path(), e.metadata().unwrap().modified().unwrap()))
        .filter(|(p, _)| p.extension().is_some_and(|e| e == "json"))
        .collect();
    let kept = dir.records(&study).len();
    assert_eq!(kept, before.len(), "a run file that does not read back: {before:?}");
    assert!((4..24).contains(&kept), "{kept} runs were done when the study was killed");
    let mut second = Proc::spawn("swarm study (resumed)", start(), &tmp.path().join("second.log"));
    let exit = second.wait_success(Duration::from_secs(180));
    let expected = format!("{} finished now", 24 - kept);
    assert!(exit.log.contains(&expected) && exit.log.contains(&format!("{kept} were done before")), "{}", exit.log);
    assert_eq!(dir.records(&study).len(), 24, "no run lost");
    for (path, modified) in before {
        assert_eq!(std::fs::metadata(&path).unwrap().modified().unwrap(), modified, "{} ran twice", path.display());
    }
    let runs_csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert_eq!(runs_csv.lines().count(), 25, "a header and a row per run");
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(summary.lines().nth(1).unwrap().contains(",12,"), "n = 12 in the first cell: {summary}");
}

#[test]
fn a_study_draws_real_pictures() {
    let tmp = TempDir::new("study-plots");
    let study = Study::from_toml(&small_study(2, 3), "test", tmp.path()).unwrap();
    let dir = StudyDir::open(&tmp.path().join("out"), &study).unwrap();
    study::execute(&study, &dir, Shard::ALL, 2, &Shutdown::new(), &|_| {}).unwrap();
    let records = dir.records(&study);
    let files = study::figures::draw(&dir, &study, &records).unwrap();
    // curves, box, sweep, rmse, matrix, and per cell a trajectory and a histogram.
    assert_eq!(files.len(), 5 + 2 * study.cells.len(), "{files:?}");
    for f in &files {
        let img = image::open(f).unwrap_or_else(|e| panic!("{}: {e}", f.display())).to_rgb8();
        assert!(img.width() >= 600 && img.height() >= 400, "{}: {}x{}", f.display(), img.width(), img.height());
        let coloured = img.pixels().filter(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 60).count();
        assert!(coloured > 500, "{} is nearly blank ({coloured} coloured pixels)", f.display());
    }
    let report = study::report::report(&[dir.path().to_path_buf()], tmp.path(), None).unwrap();
    assert!(report.contains("## test-study"), "{report}");
    assert!(report.contains("![test-study box](out/plots/box.png)"), "{report}");
    assert!(report.contains("| robots=2 | 2 |"), "{report}");
    // The header names the directory relative to the report, not the machine's path.
    assert!(report.contains("`swarm study report out`"), "{report}");
    assert!(!report.contains(&tmp.path().display().to_string()), "{report}");
    let copied =
        study::report::report(&[dir.path().to_path_buf()], tmp.path(), Some(&tmp.path().join("docs"))).unwrap();
    assert!(copied.contains("![test-study box](docs/test-study/box.png)"), "{copied}");
    assert!(tmp.path().join("docs/test-study/box.png").is_file());
}

#[test]
fn every_shipped_study_parses() {
    use study::spec::Verdict;
    for p in study::STUDIES {
        let s = Study::preset(p.name).unwrap_or_else(|e| panic!("{}: {e}", p.name));
        assert_eq!(s.spec.name, p.name, "a study preset's name is its file's");
        assert!(!s.cells.is_empty());
        // Its claims parse, and every difference says why.
        for c in &s.spec.claims {
            assert!(
                !c.source.trim().is_empty() && !c.claim.trim().is_empty() && !c.ours.trim().is_empty(),
                "{}",
                p.name
            );
            if c.verdict != Verdict::Agree {
                assert!(!c.explanation.trim().is_empty(), "{}: {} ({:?}) says not why", p.name, c.source, c.verdict);
            }
        }
    }
}

/// `swarm study claims` prints the report's opening table without runs: a
/// row per claim of the studies named (by directory path or preset name),
/// in their order, under a count line that adds up.
#[test]
fn swarm_study_claims_prints_a_row_per_claim_of_the_studies_named() {
    let names = ["fig-7.10-small", "table-8.4", "table-8.4-q"];
    let out =
        swarm(["study", "claims", "studies/fig-7.10-small", "table-8.4", "no/such/dir/table-8.4-q"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let claims: Vec<(String, usize)> =
        names.iter().map(|n| (n.to_string(), Study::preset(n).unwrap().spec.claims.len())).collect();
    let total: usize = claims.iter().map(|(_, n)| n).sum();
    assert!(claims.iter().all(|(_, n)| *n > 0), "{claims:?}");
    assert!(text.starts_with(&format!("{total} claims: ")), "{text}");
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("| [")).collect();
    assert_eq!(rows.len(), total, "{text}");
    // In the order named.
    let mut at = 0;
    for (name, n) in &claims {
        for r in &rows[at..at + n] {
            assert!(r.starts_with(&format!("| [{name}](#")), "{r}");
        }
        at += n;
    }
    let out = swarm(["study", "claims", "no-such-study"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-study"));
}

#[test]
fn a_bad_study_is_refused_with_the_field_and_the_value() {
    let tmp = TempDir::new("study-errors");
    let config =
        write_study(tmp.path(), "name = \"bad\"\nbase = \"quick\"\n[grid]\n\"arena.evaluation-seconds\" = [-3.0]\n");
    let mut cmd = swarm(["study", "--dry-run", "--config"]);
    cmd.arg(&config);
    let mut p = Proc::spawn("swarm study (bad)", cmd, &tmp.path().join("bad.log"));
    let exit = p.wait(Duration::from_secs(30));
    assert!(!exit.status.success());
    assert!(
        exit.log.contains("arena.evaluation-seconds") && exit.log.contains("-3") && exit.log.contains("study.toml"),
        "{}",
        exit.log
    );
}

/// The potential field of section 11.5 avoids obstacles: it beats random
/// controllers, and more obstacles make its task harder (figure 11.4).
#[test]
fn the_potential_field_beats_random_controllers_and_suffers_from_obstacles() {
    use engine::evaluate::evaluate;
    use rand::Rng;
    use study::statistics::mann_whitney;
    let arena = |obstacles: u32| {
        support::runs::experiment("table-11.3-ocbad", "potential-field-test", |e| {
            e.arena.environment = arena::session::EnvironmentSpec::Preset(format!("cylinders-2m:{obstacles}"));
            e.learning.controller = agent::controllers::ControllerKind::PotentialField;
        })
    };
    let field = agent::controllers::potential_field::PotentialField::TUNED.to_vec();
    let quiet = &mut engine::inprocess::Quiet;
    let empty = evaluate(&arena(0), &field, 20, 1, quiet).unwrap();
    let cluttered = evaluate(&arena(15), &field, 20, 1, quiet).unwrap();
    let mut rng = protocol::rng_for(7, protocol::Stream::Optimizer, 0, 0);
    let mut random = Vec::new();
    let mut ann = arena(15);
    ann.learning.controller = agent::controllers::ControllerKind::Ann24;
    for i in 0..5 {
        let w: Vec<f64> = (0..24).map(|_| rng.random_range(-4.0..4.0)).collect();
        random.extend(evaluate(&ann, &w, 4, 10 + i, quiet).unwrap().samples);
    }
    let beats = mann_whitney(&cluttered.samples, &random);
    assert!(beats.p_greater < 1e-3, "potential field {:.3} vs random {random:?}: {beats:?}", cluttered.mean());
    let harder = mann_whitney(&empty.samples, &cluttered.samples);
    assert!(
        harder.p_greater < 0.01,
        "0 obstacles {:.3}, 15 obstacles {:.3}: {harder:?}",
        empty.mean(),
        cluttered.mean()
    );
}

#[test]
fn an_experiment_names_an_arena_file_and_a_bad_inline_arena_names_its_field() {
    let tmp = TempDir::new("arena-file");
    let room = arena::Environment::preset("medium-cylinders").unwrap();
    std::fs::create_dir_all(tmp.path().join("arena")).unwrap();
    std::fs::write(tmp.path().join("arena/room.toml"), room.to_toml()).unwrap();
    let mut text = engine::Experiment::preset("quick").unwrap().to_toml();
    text = text.replace("environment = \"square-1m\"", "environment = \"arena/room.toml\"");
    let path = tmp.path().join("exp.toml");
    std::fs::write(&path, &text).unwrap();
    let exp = engine::Experiment::from_file(&path).unwrap();
    assert_eq!(exp.arena.environment, arena::session::EnvironmentSpec::Inline(Box::new(room)), "read inline");
    // A missing file names itself.
    std::fs::write(&path, text.replace("arena/room.toml", "arena/nowhere.toml")).unwrap();
    let err = engine::Experiment::from_file(&path).unwrap_err().to_string();
    assert!(err.contains("nowhere.toml"), "{err}");
    // A malformed inline environment names the wrong field.
    let inline = text.replace(
        "environment = \"arena/room.toml\"",
        "environment = { name = \"x\", bounds = { kind = \"square\", side = 1.0 }, colour = \"red\" }",
    );
    let err = engine::Experiment::from_toml(&inline, "test").unwrap_err().to_string();
    assert!(err.contains("colour") && !err.contains("untagged"), "{err}");
}

#[test]
fn more_runs_grow_a_finished_study_and_a_shard_is_checked() {
    let tmp = TempDir::new("study-grow");
    let two = Study::from_toml(&small_study(2, 3), "test", tmp.path()).unwrap();
    let dir = StudyDir::open(&tmp.path().join("out"), &two).unwrap();
    let done = study::execute(&two, &dir, Shard::ALL, 2, &Shutdown::new(), &|_| {}).unwrap();
    assert_eq!((done.finished, done.skipped), (4, 0));
    let before = dir.records(&two);
    let three = Study::from_toml(&small_study(3, 3), "test", tmp.path()).unwrap();
    let dir = StudyDir::open(&tmp.path().join("out"), &three).unwrap();
    let done = study::execute(&three, &dir, Shard::ALL, 2, &Shutdown::new(), &|_| {}).unwrap();
    assert_eq!((done.finished, done.skipped), (2, 4), "only the new seed runs");
    let after = dir.records(&three);
    assert_eq!(after.len(), 6);
    for r in &before {
        assert!(after.contains(r), "run {:?} was not kept as it was", r.key);
    }
    // A stop asked for before the start runs nothing and loses nothing.
    let stopped = Shutdown::new();
    stopped.request();
    let four = Study::from_toml(&small_study(4, 3), "test", tmp.path()).unwrap();
    let dir = StudyDir::open(&tmp.path().join("out"), &four).unwrap();
    let done = study::execute(&four, &dir, Shard::ALL, 2, &stopped, &|_| {}).unwrap();
    assert_eq!((done.finished, done.skipped, done.left), (0, 6, 2));
    for bad in ["0/3", "4/3", "3", "a/2", "1/0"] {
        let err = Shard::parse(bad).unwrap_err();
        assert!(err.contains(bad), "{err}");
    }
    assert_eq!(Shard::parse("2/3").unwrap().select(&four.runs()).len(), 3, "every 3rd of 8 runs from the 2nd");
}

/// What a start prints after its runs (`study::overview::finish`): the
/// tables even when a run failed (the failure comes back after them), the
/// plots only once every run is done, and where the results are.
#[test]
fn a_start_ends_with_its_tables_then_its_plots_once_complete() {
    use study::overview::{StudyRequest, finish};
    let tmp = TempDir::new("study-finish");
    let out = tmp.path().join("out");
    let request = StudyRequest { out: Some(out.clone()), jobs: Some(2), ..Default::default() };
    let study = Study::from_toml(FUNCTION_STUDY, "test", tmp.path()).unwrap();
    let opened = request.open(study).unwrap();
    let failed = study::StudyRunError::Function { label: "std".into(), seed: 3, reason: "boom".into() };
    let e = finish(&opened, Err(failed), true).unwrap_err().to_string();
    assert!(e.contains("run std, seed 3 failed: boom"), "{e}");
    assert!(out.join("runs.csv").exists(), "the tables are written before the error comes back");
    assert!(!out.join("plots").exists(), "no plots of an unfinished study");
    let done = study::execute(&opened.study, &opened.dir, Shard::ALL, 2, &Shutdown::new(), &|_| {});
    let text = finish(&opened, done, true).unwrap();
    assert!(text.contains("runs:         8 finished now"), "{text}");
    assert!(text.contains(&format!("plots:        2 in {}", out.join("plots").display())), "{text}");
    assert!(text.contains(&format!("results:      {}", out.display())), "{text}");
    assert!(!text.contains("stopped:"), "{text}");
    let text =
        finish(&opened, Ok(study::Executed { finished: 0, skipped: 8, left: 3, wall_seconds: 0.0 }), false).unwrap();
    assert!(!text.contains("plots:") && text.contains("the 3 runs left"), "{text}");
}

/// Chapter 10's benchmark functions through the study machinery.
const FUNCTION_STUDY: &str = r#"
name = "test-functions"
base-function = { function = "sphere", dim = 6, evaluations = 2400 }
runs = 2
seed = 3
[[variant]]
name = "std"
set = { "optimizer.algorithm" = { kind = "std" } }
[[variant]]
name = "pbest"
set = { "optimizer.algorithm" = { kind = "pbest" } }
[grid]
noise = ["gauss:0", "gauss:0.1"]
[[plot]]
kind = "curves"
x = "evaluations"
measure = "truth"
log-y = true
[[plot]]
kind = "box"
"#;

#[test]
fn a_function_study_run_is_the_bench_fn_run_of_its_settings() {
    let tmp = TempDir::new("study-functions");
    let study = Study::from_toml(FUNCTION_STUDY, "test", tmp.path()).unwrap();
    assert_eq!(study.cells.len(), 4);
    let dir = StudyDir::open(&tmp.path().join("out"), &study).unwrap();
    let done = study::execute(&study, &dir, Shard::ALL, 2, &Shutdown::new(), &|_| {}).unwrap();
    assert_eq!(done.finished, 8);
    for r in dir.records(&study) {
        let cell = &study.cells[r.key.cell];
        let f = cell.subject.function().unwrap();
        let mut cmd = swarm(["bench-fn", "--function", "sphere", "--dim", "6", "--evaluations", "2400"]);
        cmd.arg("--noise").arg(&f.noise).arg("--seed").arg(r.key.seed.to_string());
        cmd.arg("--algorithm").arg(f.optimizer.algorithm.kind().to_string());
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let value: f64 =
            text.lines().find_map(|l| l.strip_prefix("# final noise-free value: ")).unwrap().trim().parse().unwrap();
        assert_eq!(r.truth(), Some(value), "{}, seed {}", cell.label, r.key.seed);
        assert!(r.evaluations <= 2400 && r.evaluations > 2300, "whole iterations within the budget: {}", r.evaluations);
        assert_eq!(r.curve.last().unwrap().truth_mean, Some(value));
    }
    let plots = study::figures::draw(&dir, &study, &dir.records(&study)).unwrap();
    assert_eq!(plots.len(), 2);
    // What a function has no use for is refused, with what it was.
    let bad = format!("{FUNCTION_STUDY}\n[[cross-test]]\nname = \"x\"\nset = {{ dim = 4 }}\n");
    let e = Study::from_toml(&bad, "bad", tmp.path()).unwrap_err().to_string();
    assert!(e.contains("base-function") && e.contains("cross tests"), "{e}");
    let bad = FUNCTION_STUDY.replace("\"gauss:0.1\"", "\"gauss:-1\"");
    let e = Study::from_toml(&bad, "bad", tmp.path()).unwrap_err().to_string();
    assert!(e.contains("`noise` = \"gauss:-1\"") && e.contains("sigma must not be negative"), "{e}");
}
