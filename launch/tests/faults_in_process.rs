//! The in-process engine under a fault schedule: the same
//! rules as the distributed run (membership, ring changes, checkpoints),
//! without processes, so the outcomes can be checked exactly.

mod support;

use agent::optim::Algorithm;
use engine::faults::{FaultKind, FaultPlan, Kill, Target};
use engine::inprocess::{self, Quiet};
use support::runs::experiment;

fn plan(kills: &[(Target, u32, Option<f64>)]) -> FaultPlan {
    FaultPlan {
        kills: kills
            .iter()
            .map(|&(target, iteration, restart_after)| Kill { target, iteration, restart_after, hang: false })
            .collect(),
    }
}

fn short(name: &str, algorithm: &Algorithm, iterations: u32) -> engine::Experiment {
    experiment("quick", name, |e| {
        e.arena.evaluation_seconds = 2.0;
        e.learning.optimizer.pso.iterations = Some(iterations);
        e.learning.optimizer.algorithm = *algorithm;
    })
}

fn ocbad() -> Algorithm {
    Algorithm::OcbaD { iteration_budget: 4, initial_samples: 2, delta: 1 }
}

fn ocbac() -> Algorithm {
    Algorithm::OcbaC { iteration_budget: 16, initial_samples: 2, delta: 4 }
}

#[test]
fn losing_one_of_four_agents_the_survivors_finish_and_its_work_stays() {
    for algorithm in [Algorithm::Pbest, ocbad(), Algorithm::Std] {
        let exp = short("lose-one", &algorithm, 8);
        let out = inprocess::run_with_faults(&exp, &plan(&[(Target::Robot(2), 3, None)]), &mut Quiet)
            .unwrap_or_else(|e| panic!("{algorithm:?}: {e}"));
        assert_eq!(out.history.len(), 8, "{algorithm:?}: every iteration recorded");
        assert!(out.faults.iter().any(|f| f.target == Target::Robot(2) && f.what == FaultKind::Killed));
        // The lost robot's records are frozen from its loss on; the
        // evaluations keep growing with the survivors'.
        let evals: Vec<u64> = out.history.iter().map(|r| r.evaluations).collect();
        assert!(evals.windows(2).all(|w| w[0] < w[1]), "{algorithm:?}: {evals:?}");
        let clean = inprocess::run(&exp, &mut Quiet).expect("no-fault run");
        assert!(out.evaluations < clean.evaluations, "{algorithm:?}: the lost robot's share was not run");
        // Same seed, same schedule: same run.
        let again = inprocess::run_with_faults(&exp, &plan(&[(Target::Robot(2), 3, None)]), &mut Quiet).expect("rerun");
        assert_eq!(again.history, out.history, "{algorithm:?}");
    }
}

#[test]
fn a_killed_agent_restarts_from_its_checkpoint_and_rejoins() {
    let exp = short("restart", &Algorithm::Pbest, 10);
    let out = inprocess::run_with_faults(&exp, &plan(&[(Target::Robot(1), 3, Some(4.0))]), &mut Quiet).expect("run");
    let restarted: Vec<_> = out.faults.iter().filter(|f| matches!(f.what, FaultKind::Restarted { .. })).collect();
    assert_eq!(restarted.len(), 1, "{:?}", out.faults);
    let FaultKind::Restarted { checkpoint_iterations: Some(held) } = restarted[0].what else {
        panic!("it should resume from a checkpoint: {:?}", restarted[0]);
    };
    assert!(held >= 3, "the checkpoint holds the iterations completed before the kill: {held}");
    assert_eq!(out.history.len(), 10);
    // Nothing is skipped in the swarm's record: the others went on.
    assert!(out.history.iter().all(|r| !r.skipped));
    // Back in the ring, its particles evaluated again: more evaluations
    // than the same kill without a restart.
    let lost = inprocess::run_with_faults(&exp, &plan(&[(Target::Robot(1), 3, None)]), &mut Quiet).expect("run");
    assert!(out.evaluations > lost.evaluations, "{} vs {}", out.evaluations, lost.evaluations);
}

#[test]
fn a_killed_arena_redoes_its_round_and_changes_nothing() {
    for algorithm in [Algorithm::Pbest, ocbad(), ocbac()] {
        let exp = short("arena", &algorithm, 6);
        let clean = inprocess::run(&exp, &mut Quiet).expect("no-fault run");
        let out = inprocess::run_with_faults(&exp, &plan(&[(Target::Arena, 2, Some(0.5))]), &mut Quiet).expect("run");
        assert_eq!(out.faults.len(), 2, "{algorithm:?}: killed and restarted: {:?}", out.faults);
        // The abandoned round is redone from the same world: the history,
        // evaluation count and sample counts are those of the run without
        // the fault (nothing counted twice or half).
        assert_eq!(out.history, clean.history, "{algorithm:?}");
        assert_eq!(out.evaluations, clean.evaluations, "{algorithm:?}");
        assert_eq!(out.rounds, clean.rounds, "{algorithm:?}");
    }
}
