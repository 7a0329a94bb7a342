//! Figure 8.5's control experiment: some robots learn while the others run
//! a fixed controller, in both run modes alike.

mod support;

use std::time::Duration;

use engine::Experiment;
use support::runs::{Mode, TempDir, assert_same_learning, experiment, swarm_run};

const TIMEOUT: Duration = Duration::from_secs(180);

/// A brait20 controller that drives: the final best of a table-8.1 run.
const FIXED: [f64; 20] = [
    -29.44, -1.68, 0.79, -29.13, 30.10, -8.02, -28.39, 23.65, 13.29, 19.43, -6.50, 90.36, 28.53, -8.67, -32.04, -29.50,
    12.07, 16.87, 42.92, 46.48,
];

fn control(name: &str) -> Experiment {
    experiment("quick", name, |e| {
        e.set_robots(3);
        e.learning.controller = agent::controllers::ControllerKind::Brait20;
        e.learning.learners = Some(1);
        e.learning.fixed_params = Some(FIXED.to_vec());
        e.learning.optimizer.pso.iterations = Some(3);
    })
}

/// Per robot of `trajectories.csv`: how far it went, summed over steps.
fn travelled(run: &std::path::Path) -> Vec<f64> {
    let mut r = csv::Reader::from_path(run.join("trajectories.csv")).unwrap();
    let mut last: std::collections::BTreeMap<usize, (f64, f64)> = Default::default();
    let mut out = vec![0.0; 3];
    for row in r.records() {
        let row = row.unwrap();
        let robot: usize = row[2].parse().unwrap();
        let (x, y): (f64, f64) = (row[3].parse().unwrap(), row[4].parse().unwrap());
        if let Some((px, py)) = last.insert(robot, (x, y)) {
            let d = ((x - px).powi(2) + (y - py).powi(2)).sqrt();
            // A new evaluation re-places the robot: not travel.
            if d < 0.05 {
                out[robot] += d;
            }
        }
    }
    out
}

#[test]
fn one_robot_learns_while_the_others_run_a_fixed_controller() {
    let tmp = TempDir::new("control");
    let exp = control("control-run");
    let a = swarm_run(&exp, Mode::InProcess, tmp.path(), TIMEOUT);
    // Every particle is the learner's: one evaluation per round, so the
    // learner ran all of them (pbest, 8 particles, 3 iterations: 8 + 16 + 16).
    assert_eq!(a.summary["evaluations"].as_u64(), Some(40));
    assert_eq!(a.summary["rounds"].as_u64(), Some(40), "the fixed robots evaluated nothing");
    // The fixed robots drive in the final evaluations too.
    let moved = travelled(&a.dir);
    assert!(moved.iter().all(|&d| d > 0.5), "every robot drives: {moved:?}");
    let d = swarm_run(&exp, Mode::Distributed { port: 17863 }, tmp.path(), TIMEOUT);
    assert_same_learning(&a, &d);
}

#[test]
fn learners_that_do_not_fit_the_robots_are_refused() {
    let mut exp = control("control-bad");
    exp.learning.learners = Some(4);
    let e = exp.validate().unwrap_err().to_string();
    assert!(e.contains("learners is 4, must be between 1 and the 3 robots"), "{e}");
    exp.learning.learners = Some(2);
    exp.learning.fixed_params = None;
    let e = exp.validate().unwrap_err().to_string();
    assert!(e.contains("1 robots do not learn but fixed-params"), "{e}");
    exp.learning.fixed_params = Some(vec![1.0; 3]);
    let e = exp.validate().unwrap_err().to_string();
    assert!(e.contains("fixed-params"), "{e}");
    exp.learning.fixed_params = Some(FIXED.to_vec());
    exp.learning.optimizer.algorithm = agent::optim::AlgorithmKind::OcbaC.thesis_default();
    let e = exp.validate().unwrap_err().to_string();
    assert!(e.contains("learners needs a heterogeneous team"), "{e}");
}
