//! Section 5.7's hybrid simulate-and-transfer: a run that starts from
//! another run's final particles (`init-from`), in both run modes and in a
//! study, starts exactly where the other run stopped.

mod support;

use std::time::Duration;

use engine::rundir::PoolFile;
use engine::shutdown::Shutdown;
use study::{Shard, Study, StudyDir};
use support::runs::{Mode, TempDir, assert_same_learning, experiment, swarm_run};

const TIMEOUT: Duration = Duration::from_secs(180);

/// Noise-free sensors and wheels first, the thesis' noise second.
const HYBRID_STUDY: &str = r#"
name = "test-hybrid"
base = "quick"
runs = 2
seed = 11
[grid]
"learning.optimizer.pso.iterations" = [3]
[[variant]]
name = "simulation"
set = { "arena.noise" = { ir = 0.0, wheel_speed = 0.0, wheel_slip = 0.0 } }
[[variant]]
name = "transfer"
init-from = "simulation"
[evaluation]
final-evaluations = 2
[[plot]]
kind = "curves"
"#;

#[test]
fn a_run_started_from_another_starts_from_its_last_state_in_both_modes() {
    let tmp = TempDir::new("init-from");
    let first = experiment("quick", "init-from-first", |e| e.learning.optimizer.pso.iterations = Some(3));
    let a = swarm_run(&first, Mode::InProcess, tmp.path(), TIMEOUT);
    let pool = PoolFile::load(&a.dir).unwrap();
    assert_eq!((pool.iterations, pool.particles.len()), (3, 8));
    // The second run: another seed and world, from the first's pool.
    let second = experiment("quick", "init-from-second", |e| {
        e.seed = 2;
        e.arena.evaluation_seconds = 6.0;
        e.learning.init_from = Some(a.dir.display().to_string());
    });
    let b = swarm_run(&second, Mode::InProcess, tmp.path(), TIMEOUT);
    // Its resolved experiment holds the pool exactly.
    let resolved = engine::Experiment::from_file(&b.dir.join("experiment.toml")).unwrap();
    assert_eq!(resolved.learning.initial_pool.as_ref(), Some(&pool.particles));
    // The pool decides the start: the same run without it learns otherwise.
    let mut fresh = second.clone();
    fresh.name = "init-from-fresh".into();
    fresh.learning.init_from = None;
    let c = swarm_run(&fresh, Mode::InProcess, tmp.path(), TIMEOUT);
    assert_ne!(b.history_value(0, "estimated_best"), c.history_value(0, "estimated_best"));
    // The same over the network, from the run directory's pool.
    let d = swarm_run(&second, Mode::Distributed { port: 17862 }, tmp.path(), TIMEOUT);
    assert_same_learning(&b, &d);
    // Not a pool: said with the path.
    let bad = experiment("quick", "init-from-bad", |e| e.learning.init_from = Some(tmp.path().display().to_string()));
    let path = support::runs::write_experiment(tmp.path(), &bad);
    let err = engine::Experiment::from_file(&path).unwrap_err().to_string();
    assert!(err.contains("learning.init-from") && err.contains("pool.json"), "{err}");
}

#[test]
fn a_hybrid_study_reads_on_from_the_run_it_starts_from() {
    let tmp = TempDir::new("hybrid-study");
    let study = Study::from_toml(HYBRID_STUDY, "test", tmp.path()).unwrap();
    assert_eq!(study.cells[1].from, Some(0));
    let dir = StudyDir::open(&tmp.path().join("out"), &study).unwrap();
    let done = study::execute(&study, &dir, Shard::ALL, 2, &Shutdown::new(), &|_| {}).unwrap();
    assert_eq!(done.finished, 4);
    let records = dir.records(&study);
    for seed in [11, 12] {
        let sim = records.iter().find(|r| r.key.cell == 0 && r.key.seed == seed).unwrap();
        let transfer = records.iter().find(|r| r.key.cell == 1 && r.key.seed == seed).unwrap();
        assert!(sim.pool.is_some() && transfer.pool.is_none(), "only a source keeps its particles");
        assert_eq!(transfer.first_iteration, 3);
        let its: Vec<u32> = transfer.curve.iter().map(|p| p.iteration).collect();
        assert_eq!(its, vec![3, 4, 5], "the transfer's curve reads on from the simulation's");
        // The transfer run is `swarm run --init-from` of the simulation run.
        let mut exp = study.experiment(sim.key);
        exp.name = format!("hybrid-sim-{seed}");
        let a = swarm_run(&exp, Mode::InProcess, tmp.path(), TIMEOUT);
        assert_eq!(PoolFile::load(&a.dir).unwrap().particles, sim.pool.as_ref().unwrap().particles);
        let mut exp = study.experiment(transfer.key);
        exp.name = format!("hybrid-transfer-{seed}");
        exp.learning.init_from = Some(a.dir.display().to_string());
        let b = swarm_run(&exp, Mode::InProcess, tmp.path(), TIMEOUT);
        for (row, p) in transfer.curve.iter().enumerate() {
            assert_eq!(b.history_value(row, "estimated_best").parse::<f64>().ok(), Some(p.estimate), "row {row}");
        }
    }
    // A variant that starts from one not listed before it is refused.
    let bad = HYBRID_STUDY.replace("init-from = \"simulation\"", "init-from = \"later\"");
    let err = Study::from_toml(&bad, "bad", tmp.path()).unwrap_err().to_string();
    assert!(err.contains("init-from = \"later\"") && err.contains("transfer"), "{err}");
}
