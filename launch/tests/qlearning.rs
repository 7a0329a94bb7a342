//! Q-learning on board (section 8.2.2), in process: it learns (a Q-learner
//! beats a random policy on equation 8.1), and its checkpoints work (an
//! aborted episode counts for nothing, a killed agent resumes its
//! Q-values).

mod support;

use agent::qlearn::{Decay, LearnerKind};
use engine::Experiment;
use engine::evaluate::evaluate;
use engine::faults::{FaultKind, FaultPlan, Kill, Target};
use engine::inprocess::{self, Quiet};
use study::statistics::mann_whitney;
use support::runs::experiment;

fn q_experiment(name: &str, learner: LearnerKind, robots: usize, seconds: f64, t_e: f64) -> Experiment {
    let preset = match learner {
        LearnerKind::QNetwork => "table-8.4-q-network",
        _ => "table-8.4-q-table",
    };
    experiment(preset, name, |e| {
        e.set_robots(robots);
        e.arena.evaluation_seconds = t_e;
        e.learning.q_learning.seconds = Some(seconds);
        e.evaluation.final_evaluations = 10;
    })
}

/// Seeds of the comparison.
const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;

/// The claim: in the 1 m² arena, one robot's Q-table after 4000 s of
/// learning (200 episodes of 20 s), its greedy policy frozen and evaluated
/// 10 times, scores higher on equation 8.1 than a random policy (uniform
/// choices among the same 25 actions: the same learner at a temperature of
/// 1e12, where equation 8.6 is uniform, over 10 episodes of the same
/// arena), one-sided Mann-Whitney U over 8 seeds, p < 0.05.
///
/// The random policy's mean is its learning curve's (it learns nothing
/// that changes what it does); the learner's is the a posteriori
/// evaluation of its final policy, as every run's.
#[test]
fn a_q_table_beats_a_random_policy() {
    let mut learnt = Vec::new();
    let mut random = Vec::new();
    for seed in SEEDS {
        let mut exp = q_experiment("q-beats-random", LearnerKind::QTable, 1, 4000.0, 20.0);
        exp.seed = seed;
        let out = inprocess::run(&exp, &mut Quiet).expect("q-table run");
        assert_eq!(out.history.len(), 200, "one record per episode");
        let policy = &out.history.last().expect("a history").best.params;
        let truth = evaluate(&exp, policy, exp.evaluation.final_evaluations, u64::MAX, &mut Quiet).expect("evaluate");
        learnt.push(truth.mean());

        let mut blind = q_experiment("q-random", LearnerKind::QTable, 1, 200.0, 20.0);
        blind.seed = seed;
        blind.learning.q_learning.temperature = Some(Decay { initial: 1e12, divisor: 1.0, floor: 0.0 });
        let out = inprocess::run(&blind, &mut Quiet).expect("random run");
        let rewards: Vec<f64> = out.history.iter().map(|r| r.best.stats.mean).collect();
        assert_eq!(rewards.len(), 10);
        random.push(rewards.iter().sum::<f64>() / rewards.len() as f64);
    }
    let test = mann_whitney(&learnt, &random);
    eprintln!("q-table greedy {learnt:?}\nrandom policy {random:?}\n{test:?}");
    assert!(test.p_greater < 0.05, "the Q-table does not beat a random policy: {test:?}");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&learnt) > mean(&random) + 0.1, "learnt {learnt:?}, random {random:?}");
}

fn plan(target: Target, iteration: u32, restart_after: Option<f64>) -> FaultPlan {
    FaultPlan { kills: vec![Kill { target, iteration, restart_after, hang: false }] }
}

/// An arena killed mid-episode: the robots' episodes in flight are dropped
/// with what they learnt in them, and the redone round learns exactly what
/// the run without the fault learnt.
#[test]
fn a_killed_arena_changes_no_q_learning() {
    for learner in [LearnerKind::QTable, LearnerKind::QNetwork] {
        let exp = q_experiment("q-arena", learner, 2, 12.0, 2.0);
        let clean = inprocess::run(&exp, &mut Quiet).expect("no-fault run");
        let out = inprocess::run_with_faults(&exp, &plan(Target::Arena, 2, Some(0.5)), &mut Quiet).expect("run");
        assert_eq!(out.faults.len(), 2, "{learner:?}: killed and restarted: {:?}", out.faults);
        assert_eq!(out.history, clean.history, "{learner:?}");
        assert_eq!(out.evaluations, clean.evaluations, "{learner:?}");
        assert_eq!(clean.history.len(), 6);
    }
}

/// An agent killed mid-episode and restarted resumes its Q-values from its
/// last checkpoint (written after every completed episode) and learns all
/// its episodes: up to the kill the run is the run without the fault, the
/// episode in flight is run again, and no episode is lost.
#[test]
fn a_killed_agent_resumes_its_q_values() {
    for learner in [LearnerKind::QTable, LearnerKind::QNetwork] {
        let exp = q_experiment("q-restart", learner, 2, 16.0, 2.0);
        let clean = inprocess::run(&exp, &mut Quiet).expect("no-fault run");
        let out = inprocess::run_with_faults(&exp, &plan(Target::Robot(1), 3, Some(3.0)), &mut Quiet).expect("run");
        let restarted: Vec<_> = out.faults.iter().filter(|f| matches!(f.what, FaultKind::Restarted { .. })).collect();
        assert_eq!(restarted.len(), 1, "{learner:?}: {:?}", out.faults);
        let FaultKind::Restarted { checkpoint_iterations: Some(held) } = restarted[0].what else {
            panic!("{learner:?}: it should resume from a checkpoint: {:?}", restarted[0]);
        };
        assert_eq!(held, 3, "{learner:?}: the checkpoint holds the episodes completed before the kill");
        // Both robots learnt all their 8 episodes: nothing lost, nothing
        // counted twice; the killed round took longer.
        assert_eq!(out.history.len(), 8, "{learner:?}");
        assert_eq!(out.evaluations, 16, "{learner:?}");
        assert!(out.rounds > clean.rounds, "{learner:?}: {} rounds vs {}", out.rounds, clean.rounds);
        // Up to the kill, the same learning as without it.
        assert_eq!(out.history[..3], clean.history[..3], "{learner:?}");
        // The same fault plan again: the same run.
        let again = inprocess::run_with_faults(&exp, &plan(Target::Robot(1), 3, Some(3.0)), &mut Quiet).expect("rerun");
        assert_eq!(again.history, out.history, "{learner:?}");
    }
}

/// The same as processes: `swarm run --kill 0@3 --restart-after 0.3`
/// SIGKILLs the robot's agent process mid-run and starts it again; it
/// resumes its Q-learner from its checkpoint on disk and learns every
/// episode, none lost or counted twice.
///
/// One robot, not two: the run is over when every participant is done, and
/// a retired robot is not one (`arena::membership`), so a second robot's
/// agent may finish its episodes before the restarted process is up, and
/// the run ends without it (CI saw it: the restarted robot stopped at the 3
/// episodes its checkpoint held). Alone, the arena waits for it (nobody
/// alive: up to its join timeout). Two robots, one killed, are the
/// in-process test above, where restarts come at simulated times.
#[test]
fn a_killed_agent_process_resumes_its_q_values_from_its_checkpoint() {
    use std::time::Duration;
    use support::runs::{Mode, TempDir, swarm_run, swarm_run_full};
    for (learner, port) in [(LearnerKind::QTable, 17911), (LearnerKind::QNetwork, 17912)] {
        let dir = TempDir::new("q-kill");
        let exp = q_experiment("test-q-kill", learner, 1, 40.0, 2.0);
        let args = ["--kill", "0@3", "--restart-after", "0.3"];
        let run = swarm_run_full(&exp, Mode::Distributed { port }, dir.path(), Duration::from_secs(180), &[], &args);
        let faults = run.summary["faults"].as_array().cloned().unwrap_or_default();
        let back = faults
            .iter()
            .find(|f| f["target"]["robot"] == 0 && f["what"].get("restarted").is_some())
            .unwrap_or_else(|| panic!("{learner:?}: no restart: {faults:?}"));
        let held = back["what"]["restarted"]["checkpoint_iterations"]
            .as_u64()
            .unwrap_or_else(|| panic!("{learner:?}: it restarted without a checkpoint: {back}"));
        assert!(held >= 1, "{learner:?}: the checkpoint holds the episodes completed before the kill");
        // Its last checkpoint holds all its episodes: it went on from the
        // ones it held.
        let bytes = std::fs::read(run.dir.join("checkpoints/robot-0.ckpt")).expect("robot 0's checkpoint");
        let session = agent::session::AgentSession::resume(0, exp.robots, exp.seed, &exp.learning, &bytes)
            .unwrap_or_else(|e| panic!("{learner:?}: {e}"));
        assert_eq!(session.completed(), 20, "{learner:?}: the robot learnt every episode");
        // Every episode, the one in flight at the kill run again.
        assert_eq!(run.iterations(), 20, "{learner:?}");
        assert_eq!(run.summary["evaluations"], 20, "{learner:?}: {}", run.summary);
        // Up to the kill, the episodes are those of the run without it (the
        // history's header first).
        let clean = swarm_run(&exp, Mode::InProcess, dir.path(), Duration::from_secs(120));
        for row in 0..=held as usize {
            assert_eq!(run.history[row], clean.history[row], "{learner:?}: episode {row}");
        }
    }
}
