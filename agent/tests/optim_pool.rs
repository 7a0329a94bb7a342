//! A run that starts from another run's particles (section 5.7): the new
//! run holds exactly the old run's final state, asks first for what that
//! state says, and goes on to its end.

mod common;

use agent::optim::pool::CARRIED_SERIAL;
use agent::optim::{AlgorithmKind, ConfigError, Executor, Group, OptimizerConfig, build_groups};
use common::small_config;
use protocol::{ParticleState, SimRng, Stats};

const KINDS: [AlgorithmKind; 5] =
    [AlgorithmKind::Std, AlgorithmKind::Rep, AlgorithmKind::Pbest, AlgorithmKind::OcbaC, AlgorithmKind::OcbaD];

/// A noisy sphere, maximised.
fn sphere(x: &[f64], rng: &mut SimRng) -> f64 {
    use rand::Rng;
    -x.iter().map(|v| v * v).sum::<f64>() + rng.random_range(-0.5..0.5)
}

fn total(s: &ParticleState) -> Option<Stats> {
    s.best.as_ref().map(|b| b.contributions.iter().fold(Stats::EMPTY, |acc, c| acc.merge(&c.stats)))
}

fn first_run(kind: AlgorithmKind) -> (OptimizerConfig, agent::optim::Outcome) {
    let config = small_config(kind, 10, 3, Some(4));
    let outcome = Executor::new(config.clone(), 7).groups(3).run(&mut sphere, |_| {}).unwrap();
    (config, outcome)
}

#[test]
fn a_finished_run_hands_over_every_particle_with_its_best() {
    for kind in KINDS {
        let (_, old) = first_run(kind);
        assert_eq!(old.pool.len(), 10, "{kind}");
        assert!(old.pool.iter().enumerate().all(|(i, s)| s.particle as usize == i && s.best.is_some()), "{kind}");
        // The swarm's final best is one of the particles' personal bests,
        // with the same samples.
        let last = old.last();
        assert!(
            old.pool
                .iter()
                .any(|s| s.best.as_ref().unwrap().params == last.best.params && total(s) == Some(last.best.stats)),
            "{kind}: the final best {:?} is no particle's personal best",
            last.best.stats
        );
        // The same run split over other robots hands over the same pool.
        let config = small_config(kind, 10, 3, Some(4));
        let other = Executor::new(config, 7).groups(2).run(&mut sphere, |_| {}).unwrap();
        assert_eq!(other.pool, old.pool, "{kind}");
    }
}

#[test]
fn a_run_started_from_a_pool_holds_it_exactly_and_asks_for_it_first() {
    for kind in KINDS {
        let (mut config, old) = first_run(kind);
        config.start = Some(old.pool.clone());
        // Another seed and another split over robots: the pool decides the
        // start, not the seed.
        let groups = build_groups(&config, 99, 4).unwrap();
        let mut held: Vec<ParticleState> = groups.iter().flat_map(Group::final_state).collect();
        held.sort_by_key(|s| s.particle);
        assert_eq!(held, old.pool, "{kind}: the new run does not hold the old run's final state");
        for g in &groups {
            for p in g.particles() {
                let s = &old.pool[p as usize];
                let pbest = g.personal_best(p);
                if !g.is_central() {
                    let pbest = pbest.expect("carried");
                    assert_eq!(pbest.id.serial, CARRIED_SERIAL, "{kind}");
                    assert_eq!(Some(pbest.stats), total(s), "{kind}");
                }
            }
            for r in g.requests() {
                let s = &old.pool[r.key.particle as usize];
                match r.candidate.serial {
                    0 => assert_eq!(r.params, s.position, "{kind}: the first position is the old last one"),
                    CARRIED_SERIAL => assert_eq!(r.params, s.best.as_ref().unwrap().params, "{kind}"),
                    other => panic!("{kind}: a first request for serial {other}"),
                }
            }
        }
        // pbest re-evaluates the carried personal best in its first
        // iteration; the other algorithms start with the positions.
        let carried: usize =
            groups.iter().flat_map(Group::requests).filter(|r| r.candidate.serial == CARRIED_SERIAL).count();
        assert_eq!(carried > 0, kind == AlgorithmKind::Pbest, "{kind}: {carried} first requests of carried bests");
        // And it runs to its end.
        let new = Executor::new(config.clone(), 99).groups(4).run(&mut sphere, |_| {}).unwrap();
        assert_eq!(new.history.len(), 4, "{kind}");
        // The first iteration's best cannot be worse than the carried bests
        // it started with, for std / rep (no re-evaluation, so the carried
        // estimates stand until beaten).
        if matches!(kind, AlgorithmKind::Std | AlgorithmKind::Rep) {
            let carried_best = old.pool.iter().filter_map(total).map(|s| s.mean).fold(f64::MIN, f64::max);
            assert!(new.history[0].best.stats.mean >= carried_best, "{kind}");
        }
    }
}

#[test]
fn a_pool_that_does_not_fit_the_run_is_refused_with_what_is_wrong() {
    let (mut config, old) = first_run(AlgorithmKind::Pbest);
    config.start = Some(old.pool[..9].to_vec());
    let e = Group::new(&config, 1, 0, 1).unwrap_err();
    assert!(matches!(&e, ConfigError::Pool(_)), "{e:?}");
    assert!(e.to_string().contains("holds 9 particles, the run has a population of 10"), "{e}");
    let mut wrong = old.pool.clone();
    wrong[3].position.pop();
    wrong[3].velocity.pop();
    config.start = Some(wrong);
    let e = Group::new(&config, 1, 0, 1).unwrap_err().to_string();
    assert!(e.contains("particle 3 has 4 components, the run's controller has 5 parameters"), "{e}");
    let mut swapped = old.pool.clone();
    swapped.swap(0, 1);
    config.start = Some(swapped);
    let e = Group::new(&config, 1, 0, 1).unwrap_err().to_string();
    assert!(e.contains("entry 0 is particle 1"), "{e}");
}
