//! A run ends the same way in every mode: `finish::finish_run` evaluates
//! the final best and writes every result file, here without processes.

use std::time::Instant;

use engine::finish::{Timing, finish_run};
use engine::inprocess::{self, Quiet};
use engine::rundir::RunDir;
use engine::{Experiment, evaluate};

#[test]
fn a_finished_in_process_run_has_every_result_file_and_its_summary_says_what_ran() {
    let mut exp = Experiment::preset("quick").expect("the quick preset");
    exp.name = "test-finish".into();
    exp.arena.evaluation_seconds = 2.0;
    exp.learning.optimizer.pso.iterations = Some(3);
    exp.evaluation.final_evaluations = 2;
    let dir = std::env::temp_dir().join(format!("engine-finish-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = RunDir::create(&dir).expect("run directory");
    let outcome = inprocess::run(&exp, &mut Quiet).expect("in-process run");
    let times: Vec<f64> = (1..=outcome.history.len()).map(|i| i as f64).collect();
    let timing = Timing { started: Instant::now(), iteration_times: &times };
    let mut stages = Vec::new();
    let done = finish_run(&exp, &run, &outcome, &timing, "in-process", serde_json::Value::Null, |s| {
        stages.push(matches!(s, evaluate::Stage::FinalBest { .. }))
    })
    .expect("the result files");
    assert_eq!(stages.first(), Some(&true), "the final best is evaluated first");
    for file in ["history.csv", "summary.json", "best.json", "trajectories.csv", "pool.json"] {
        assert!(dir.join(file).is_file(), "{file} is written");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).expect("summary.json");
    assert_eq!(summary["experiment"], "test-finish");
    assert_eq!(summary["mode"], "in-process");
    assert_eq!(summary["iterations"], 3);
    let best = done.final_best.expect("a final best");
    assert_eq!(summary["final_best"]["evaluations"], best.evaluations);
    assert_eq!(best.evaluations, 2);
    let history = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    assert_eq!(history.lines().count(), 1 + 3, "a header and a row per iteration");
    assert!(history.lines().nth(1).unwrap().contains(",1.000,"), "the wall clock of iteration 1: {history}");
    std::fs::remove_dir_all(&dir).unwrap();
}
