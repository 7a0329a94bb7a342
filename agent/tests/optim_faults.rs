//! Fault tolerance of the distributed optimisers (PSO std, rep, pbest,
//! ocbaD): a robot's particles are lost mid-run, the survivors retire them
//! and go on to the end of the run; the ring closes around them; what they
//! shared stays as legacy; the robot comes back from an old checkpoint (or
//! without one) and catches up; and all of it gives the same history
//! whatever the split of the particles over robots, the delivery order and
//! the moment the calls are made.
//!
//! ocbaC is not tested here beyond its refusal: it is centralised, so a lost
//! robot only loses the evaluations it was running and there is no ring to
//! repair (`FaultError::Centralised`).

mod common;

use std::collections::{BTreeMap, BTreeSet};

use agent::optim::budget::evaluations;
use agent::optim::pso::Motion;
use agent::optim::{
    Algorithm, AlgorithmKind, Belief, DeliveryOrder, FaultError, Group, IterationRecord, Objective, OptimizerConfig,
    Request, Ring, build_groups, merge_with_retired,
};
use protocol::{NeighbourUpdate, SimRng};
use rand::{Rng, SeedableRng};

const SEED: u64 = 9;
const POPULATION: u32 = 12;
const ITERATIONS: u32 = 14;
/// The lost particles complete this many iterations (and, for rep, pbest
/// and ocbaD, part of the next one) before they die.
const DEATH: u32 = 3;
/// The ring closes around them from this iteration.
const CLOSE: u32 = 7;
/// The checkpoint the lost robot comes back from: the start of this
/// iteration.
const CHECKPOINT: u32 = 1;
/// It comes back at this iteration.
const BACK: u32 = 10;
/// A run that takes more driver steps than this has stalled.
const STEP_BOUND: usize = 5_000;

/// Every algorithm with a ring to repair.
const KINDS: [AlgorithmKind; 4] = [AlgorithmKind::Std, AlgorithmKind::Rep, AlgorithmKind::Pbest, AlgorithmKind::OcbaD];

fn config(kind: AlgorithmKind, neighbourhood: usize) -> OptimizerConfig {
    common::small_config(kind, POPULATION as usize, neighbourhood, Some(ITERATIONS))
}

/// Evaluations one particle performs in `iterations` iterations.
fn per_particle(config: &OptimizerConfig, iterations: u32) -> u64 {
    evaluations(config, iterations) / POPULATION as u64
}

/// How many evaluations a lost particle is told before it dies: its first
/// DEATH iterations, and part of the next one where an iteration has more
/// than one evaluation (mid-phase for rep and pbest, after two phases for
/// ocbaD).
fn kill_point(config: &OptimizerConfig) -> u64 {
    let extra = match config.algorithm {
        Algorithm::Rep { .. } | Algorithm::Pbest => 1,
        Algorithm::OcbaD { initial_samples, delta, .. } => (initial_samples + delta) as u64,
        _ => 0,
    };
    per_particle(config, DEATH) + extra
}

/// The particles of robot 1 of 4: the ones that are lost.
fn lost() -> Vec<u32> {
    (0..POPULATION).filter(|p| p % 4 == 1).collect()
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Back {
    /// From the checkpoint its group wrote at the start of iteration
    /// CHECKPOINT.
    Checkpoint,
    /// Without a checkpoint: fresh particles.
    Fresh,
}

#[derive(Clone, Copy, Debug)]
struct Faults {
    kind: AlgorithmKind,
    neighbourhood: usize,
    robots: usize,
    order: DeliveryOrder,
    /// Driver steps between the moment everything the lost particles sent
    /// has been delivered and the retire call.
    delay: usize,
    /// The lost particles' updates still in flight when they die reach only
    /// some of their destinations.
    half_delivered: bool,
    /// The lost robot comes back (4 robots only) at iteration `back_at`.
    back: Option<Back>,
    back_at: u32,
}

impl Faults {
    fn new(kind: AlgorithmKind, robots: usize) -> Self {
        Self {
            kind,
            neighbourhood: 3,
            robots,
            order: DeliveryOrder::Canonical,
            delay: 0,
            half_delivered: false,
            back: None,
            back_at: BACK,
        }
    }
}

/// What a run with faults gave.
struct Ended {
    /// The swarm's history (retired groups' records frozen).
    history: Vec<IterationRecord>,
    steps: usize,
    /// Survivor steps at or after CLOSE whose neighbours were checked
    /// against the closed ring.
    ring_checks: usize,
    /// Cases where a lost neighbour's legacy was a survivor's neighbourhood
    /// best when the link to it ended.
    legacy_best: usize,
    /// For a comeback from a checkpoint: the checkpoint's history, its
    /// particles' personal bests then, and at the end.
    comeback: Option<Comeback>,
}

struct Comeback {
    checkpoint_history: Vec<IterationRecord>,
    final_history: Vec<IterationRecord>,
    /// The personal bests in the checkpoint, and right after the
    /// fast-forward.
    pbest_then: Vec<Option<Belief>>,
    pbest_back: Vec<Option<Belief>>,
}

/// The executor's loop (evaluations seeded by request key, updates routed
/// to the groups of their destinations, a shuffled order running a random
/// part of the pending work and mail at every step and repeating some
/// messages), with the fault schedule of `f`: the lost particles stop after
/// their kill point; once they are blocked there and everything they sent
/// is delivered (and `delay`
/// steps later) every surviving group retires them with `at = CLOSE`; with
/// `back`, once the swarm's frontier reaches `back_at` - 1 their robot
/// comes back at `back_at`.
fn drive(f: Faults) -> Ended {
    let config = config(f.kind, f.neighbourhood);
    let ring = Ring::new(POPULATION as usize, f.neighbourhood).unwrap();
    let lost = lost();
    let lost_set: BTreeSet<u32> = lost.iter().copied().collect();
    let survivors: BTreeSet<u32> = (0..POPULATION).filter(|p| !lost_set.contains(p)).collect();
    let mut groups = build_groups(&config, SEED, f.robots).unwrap();
    let robots = groups.len();
    // A robot all of whose particles are lost dies with them.
    let dying: Vec<bool> = groups.iter().map(|g| g.particles().iter().all(|p| lost_set.contains(p))).collect();
    assert!(f.back.is_none() || (robots == 4 && dying[1]));
    let mut dead = vec![false; robots];
    let kill = kill_point(&config);
    let hold = per_particle(&config, CHECKPOINT);
    let mut told: BTreeMap<u32, u64> = BTreeMap::new();
    let mut checkpoint: Option<(Vec<u8>, Vec<Option<Belief>>)> = None;
    let mut pbest_back = Vec::new();
    let mut shuffle = match f.order {
        DeliveryOrder::Canonical => None,
        DeliveryOrder::Shuffled(s) => Some(SimRng::seed_from_u64(s)),
    };
    let mut objective = common::noisy_sphere(5, 0.1);
    let mut mail: Vec<(usize, NeighbourUpdate, bool)> = Vec::new();
    // The last update of each lost particle delivered for each particle.
    let mut last_from_lost: BTreeMap<(u32, u32), NeighbourUpdate> = BTreeMap::new();
    let mut countdown: Option<usize> = None;
    let mut retired = false;
    let mut back = false;
    let mut ring_checks = 0;
    let mut legacy_best = 0;
    // Survivors whose legacy of a lost neighbour was their neighbourhood's
    // best: it must stay at least as good.
    let mut floors: BTreeMap<(u32, u32), Belief> = BTreeMap::new();
    let told_of = |told: &BTreeMap<u32, u64>, p: u32| told.get(&p).copied().unwrap_or(0);
    let mut steps = 0;
    loop {
        steps += 1;
        assert!(steps < STEP_BOUND, "{f:?}: the run does not end");
        for (i, g) in groups.iter_mut().enumerate() {
            if dead[i] {
                continue;
            }
            for out in g.outbox() {
                let mut targets: Vec<usize> = out.to.iter().map(|&p| Group::owner(p, robots)).collect();
                targets.sort_unstable();
                targets.dedup();
                mail.extend(targets.into_iter().map(|t| (t, out.update.clone(), false)));
            }
        }
        // The checkpoint the lost robot will come back from: when its
        // particles have just started iteration CHECKPOINT.
        if f.back == Some(Back::Checkpoint) && checkpoint.is_none() {
            let g = &groups[1];
            if g.history().len() == CHECKPOINT as usize && g.particles().iter().all(|&p| told_of(&told, p) == hold) {
                let pbests = g.particles().iter().map(|&p| g.personal_best(p)).collect();
                checkpoint = Some((g.checkpoint(), pbests));
            }
        }
        let holding = f.back == Some(Back::Checkpoint) && checkpoint.is_none();
        // The loss, at a logical point: every lost particle has been told
        // its kill point and has moved on as far as it can without more
        // evaluations (so the iterations it completed do not depend on
        // timing).
        let at_kill_point = lost.iter().all(|&p| {
            told_of(&told, p) == kill
                && groups[Group::owner(p, robots)].requests().iter().any(|r| r.key.particle == p && r.key.index >= kill)
        });
        if !retired && at_kill_point {
            if f.half_delivered && countdown.is_none() {
                let mut n = 0;
                mail.retain(|(_, u, _)| {
                    !lost_set.contains(&u.from) || {
                        n += 1;
                        n % 2 == 0
                    }
                });
            }
            if !mail.iter().any(|(_, u, _)| lost_set.contains(&u.from)) {
                let c = countdown.get_or_insert(f.delay);
                if *c == 0 {
                    for (i, g) in groups.iter_mut().enumerate() {
                        if dying[i] {
                            dead[i] = true;
                        } else if let Err(e) = g.retire(&lost, CLOSE) {
                            panic!("{f:?}: {e}");
                        }
                    }
                    retired = true;
                } else {
                    *c -= 1;
                }
            }
        }
        // The comeback.
        if let Some(how) = f.back
            && retired
            && !back
        {
            let frontier = groups.iter().zip(&dead).filter(|(_, d)| !**d).map(|(g, _)| g.frontier()).max().unwrap();
            if frontier + 1 >= f.back_at {
                assert!(frontier <= f.back_at, "{f:?}: the swarm is already at {frontier}");
                let mut g = match how {
                    Back::Checkpoint => Group::restore(&checkpoint.as_ref().expect("written").0).unwrap(),
                    Back::Fresh => Group::new(&config, SEED, 1, robots).unwrap(),
                };
                g.fast_forward(f.back_at, &[]).unwrap();
                pbest_back = g.particles().iter().map(|&p| g.personal_best(p)).collect();
                groups[1] = g;
                dead[1] = false;
                for (i, g) in groups.iter_mut().enumerate() {
                    if i != 1 {
                        g.rejoin(&lost, f.back_at).unwrap();
                    }
                }
                back = true;
            }
        }
        let mut work: Vec<(usize, Request)> = groups
            .iter()
            .enumerate()
            .filter(|(i, _)| !dead[*i])
            .flat_map(|(i, g)| g.requests().into_iter().map(move |r| (i, r)))
            .filter(|(_, r)| {
                let p = r.key.particle;
                !(lost_set.contains(&p) && ((!back && r.key.index >= kill) || (holding && r.key.index >= hold)))
            })
            .collect();
        if work.is_empty() && mail.is_empty() {
            if countdown.is_some() && !retired {
                continue;
            }
            assert!(
                retired && (f.back.is_none() || back),
                "{f:?}: stalled at step {steps} before the faults were over"
            );
            for (g, d) in groups.iter().zip(&dead) {
                assert!(*d || g.done(), "{f:?}: stalled at step {steps}");
            }
            break;
        }
        let deliver_now = match shuffle.as_mut() {
            Some(rng) => agent::optim::shuffled_step(rng, &mut work, &mut mail),
            None => mail.len(),
        };
        for (g, request) in work {
            let mut rng = request.noise(SEED);
            let fitness = objective.evaluate(&request.params, &mut rng);
            *told.entry(request.key.particle).or_default() += 1;
            groups[g].tell(&request, fitness).unwrap();
        }
        for (g, update, repeated) in mail.drain(..deliver_now).collect::<Vec<_>>() {
            if dead[g] {
                continue;
            }
            groups[g].deliver(&update).unwrap();
            if lost_set.contains(&update.from) && !back {
                for p in groups[g].particles() {
                    let newer = last_from_lost
                        .get(&(p, update.from))
                        .is_none_or(|u| (u.iteration, u.phase) < (update.iteration, update.phase));
                    if newer && ring.are_neighbours(p, update.from) {
                        last_from_lost.insert((p, update.from), update.clone());
                    }
                }
            }
            if let Some(rng) = shuffle.as_mut()
                && !repeated
                && rng.random::<f64>() < 0.1
            {
                mail.push((g, update, true));
            }
        }
        if !retired {
            continue;
        }
        for (i, g) in groups.iter().enumerate() {
            if dead[i] {
                continue;
            }
            for p in g.particles() {
                if lost_set.contains(&p) {
                    continue;
                }
                // The ring: before CLOSE, the old neighbours that survive
                // (and lost ones while their updates last); from CLOSE to
                // the comeback, the nearest survivors on each side.
                if let Some(step) = g.step(p) {
                    let now = g.neighbours(p).unwrap();
                    if step.iteration >= CLOSE && (!back || step.iteration < f.back_at) {
                        assert_eq!(now, ring.neighbours_among(p, &survivors), "{f:?}: particle {p} at {step:?}");
                        assert!(!now.is_empty());
                        ring_checks += 1;
                    } else if step.iteration < CLOSE && (!back || step.iteration < f.back_at) {
                        let old = ring.neighbours(p);
                        assert!(now.iter().all(|q| old.contains(q)), "{f:?}: particle {p} waits for {now:?}");
                    }
                }
                // The legacy: what a lost neighbour last shared stays.
                let legacy = g.legacy(p);
                let nbest = g.neighbourhood_best(p);
                for b in &legacy {
                    let l = b.id.particle;
                    assert!(lost_set.contains(&l));
                    assert!(!b.beats(nbest.as_ref().unwrap()), "{f:?}: particle {p} lost the legacy of {l}");
                    if let Some(u) = last_from_lost.get(&(p, l)) {
                        let own: Vec<_> = u.entries.iter().filter(|e| e.id.particle == l).collect();
                        assert!(own.iter().any(|e| e.id == b.id && e.params == b.params), "{f:?}: {p}'s legacy of {l}");
                        if f.kind != AlgorithmKind::OcbaD {
                            assert_eq!(own.len(), 1);
                            assert_eq!(own[0].stats, b.stats, "{f:?}: {p}'s legacy of {l}");
                        }
                    }
                    if let std::collections::btree_map::Entry::Vacant(e) = floors.entry((p, l)) {
                        if nbest.as_ref() == Some(b) {
                            legacy_best += 1;
                        }
                        e.insert(b.clone());
                    }
                }
                // The neighbourhood best after losing a neighbour whose
                // candidate was the best: still at least as good (for ocbaD
                // the legacy's statistics can still gain samples in the
                // iteration of the loss; its candidate stays).
                for ((q, _), floor) in floors.range((p, 0)..=(p, u32::MAX)) {
                    debug_assert_eq!(*q, p);
                    let nbest = nbest.as_ref().unwrap();
                    if f.kind == AlgorithmKind::OcbaD {
                        assert!(legacy.iter().any(|b| b.id == floor.id && b.params == floor.params));
                    } else {
                        assert!(!floor.beats(nbest), "{f:?}: particle {p}'s neighbourhood best got worse");
                    }
                }
            }
            // A group is plain data at every point of a faulty run too.
            if steps % 17 == 0 {
                assert_eq!(&Group::restore(&g.checkpoint()).unwrap(), g, "{f:?}");
            }
        }
    }
    let live: Vec<&[IterationRecord]> =
        groups.iter().zip(&dead).filter(|(_, d)| !**d).map(|(g, _)| g.history()).collect();
    let retired_histories: Vec<&[IterationRecord]> =
        groups.iter().zip(&dead).filter(|(_, d)| **d).map(|(g, _)| g.history()).collect();
    let history = merge_with_retired(&live, &retired_histories);
    let comeback = match (f.back, checkpoint) {
        (Some(Back::Checkpoint), Some((bytes, pbest_then))) => {
            let then = Group::restore(&bytes).unwrap();
            let g = &groups[1];
            Some(Comeback {
                checkpoint_history: then.history().to_vec(),
                final_history: g.history().to_vec(),
                pbest_then,
                pbest_back,
            })
        }
        _ => None,
    };
    Ended { history, steps, ring_checks, legacy_best, comeback }
}

/// A record as bits: iteration, evaluations, parameters, count, mean, m2,
/// skipped.
type RecordBits = (u32, u64, Vec<u64>, u64, u64, u64, bool);

/// The records as bits, so that 0.0 and -0.0 (or two NaNs) are not taken
/// for each other.
fn bits(history: &[IterationRecord]) -> Vec<RecordBits> {
    history
        .iter()
        .map(|r| {
            let s = r.best.stats;
            (
                r.iteration,
                r.evaluations,
                r.best.params.iter().map(|p| p.to_bits()).collect(),
                s.count,
                s.mean.to_bits(),
                s.m2.to_bits(),
                r.skipped,
            )
        })
        .collect()
}

fn check_complete(f: &Faults, out: &Ended) {
    assert_eq!(out.history.len(), ITERATIONS as usize, "{f:?}");
    assert!(out.steps < STEP_BOUND, "{f:?}");
    for (t, r) in out.history.iter().enumerate() {
        assert_eq!(r.iteration as usize, t);
        assert!(r.best.stats.count >= 1, "{f:?}: a placeholder won iteration {t}");
        assert!(!r.skipped);
    }
    // Evaluations never decrease (the lost particles' count stays).
    assert!(out.history.windows(2).all(|w| w[0].evaluations <= w[1].evaluations), "{f:?}");
}

#[test]
fn survivors_finish_on_a_closed_ring_with_the_same_history_for_any_split_order_and_timing() {
    for kind in KINDS {
        for neighbourhood in [3, 5] {
            let base = Faults { neighbourhood, ..Faults::new(kind, 4) };
            let reference = drive(base);
            check_complete(&base, &reference);
            assert!(reference.ring_checks > 0, "{base:?}");
            // The lost particles' evaluations up to their last complete
            // iteration stay in the count; the survivors' are all there.
            let config = config(kind, neighbourhood);
            let survivors = (POPULATION - lost().len() as u32) as u64;
            let last = reference.history.last().unwrap();
            assert_eq!(
                last.evaluations,
                survivors * per_particle(&config, ITERATIONS) + 3 * per_particle(&config, DEATH),
                "{base:?}"
            );
            for robots in [1, 2, 3, 4] {
                for (order, delay) in [
                    (DeliveryOrder::Canonical, 0),
                    (DeliveryOrder::Canonical, 4),
                    (DeliveryOrder::Shuffled(31), 0),
                    (DeliveryOrder::Shuffled(32), 3),
                ] {
                    let f = Faults { robots, order, delay, ..base };
                    let other = drive(f);
                    assert_eq!(bits(&other.history), bits(&reference.history), "{f:?}");
                }
            }
        }
    }
}

#[test]
fn a_lost_neighbours_candidate_stays_in_the_neighbourhood_best() {
    // The driver checks, at every step after the loss, that each legacy is
    // what the lost neighbour last shared and that the neighbourhood best
    // stays at least as good as a legacy that was the best; here: that the
    // case of a lost neighbour holding the neighbourhood's best occurs.
    let mut cases = 0;
    for kind in KINDS {
        for neighbourhood in [3, 5] {
            for order in [DeliveryOrder::Canonical, DeliveryOrder::Shuffled(5)] {
                let f = Faults { neighbourhood, order, ..Faults::new(kind, 4) };
                cases += drive(f).legacy_best;
            }
        }
    }
    assert!(cases >= 4, "only {cases} survivors had a lost neighbour's candidate as their best");
}

#[test]
fn a_half_delivered_last_update_does_not_stall_anybody() {
    for kind in KINDS {
        for neighbourhood in [3, 5] {
            for order in [DeliveryOrder::Canonical, DeliveryOrder::Shuffled(8)] {
                let f = Faults { neighbourhood, order, half_delivered: true, ..Faults::new(kind, 4) };
                check_complete(&f, &drive(f));
            }
        }
    }
}

#[test]
fn a_robot_comes_back_from_an_old_checkpoint_and_keeps_what_it_had() {
    // Back after the ring closed around it, and back before it did.
    for (kind, back_at) in KINDS.into_iter().flat_map(|k| [(k, BACK), (k, CLOSE - 1)]) {
        for neighbourhood in [3, 5] {
            let base = Faults { neighbourhood, back: Some(Back::Checkpoint), back_at, ..Faults::new(kind, 4) };
            let reference = drive(base);
            check_complete(&base, &reference);
            let c = reference.comeback.as_ref().unwrap();
            // Its completed iterations are those of the checkpoint, then
            // the skipped ones, then real ones again.
            let h = &c.final_history;
            assert_eq!(h.len(), ITERATIONS as usize);
            assert_eq!(bits(&h[..CHECKPOINT as usize]), bits(&c.checkpoint_history), "{base:?}");
            assert!(h[CHECKPOINT as usize..back_at as usize].iter().all(|r| r.skipped), "{base:?}");
            assert!(h[back_at as usize..].iter().all(|r| !r.skipped), "{base:?}");
            // Nothing the particles had measured is lost: the personal bests
            // (with every sample) they come back with are the checkpoint's,
            // and they are what the skipped iterations record.
            assert_eq!(c.pbest_then.len(), 3);
            assert!(c.pbest_then.iter().all(Option::is_some), "{base:?}");
            assert_eq!(c.pbest_back, c.pbest_then, "{base:?}");
            let best = c.pbest_then.iter().flatten().reduce(|a, b| if b.beats(a) { b } else { a }).unwrap();
            assert_eq!(&h[CHECKPOINT as usize].best, best, "{base:?}");
            assert_eq!(h[back_at as usize - 1].evaluations, h[CHECKPOINT as usize - 1].evaluations, "{base:?}");
            // Deterministic too.
            for (order, delay) in [(DeliveryOrder::Shuffled(41), 0), (DeliveryOrder::Shuffled(42), 2)] {
                let f = Faults { order, delay, ..base };
                let other = drive(f);
                assert_eq!(bits(&other.history), bits(&reference.history), "{f:?}");
                let o = other.comeback.unwrap();
                assert_eq!(bits(&o.final_history), bits(&c.final_history), "{f:?}");
            }
        }
    }
}

#[test]
fn a_robot_without_a_checkpoint_comes_back_fresh() {
    for kind in KINDS {
        let f = Faults { back: Some(Back::Fresh), order: DeliveryOrder::Shuffled(3), ..Faults::new(kind, 4) };
        let out = drive(f);
        // Its placeholder records (no personal best yet) never win.
        check_complete(&f, &out);
    }
}

/// The legacy steers the survivors: with N_n = 3 and 2 robots, every
/// survivor's neighbours are lost, and with the ring never closing its
/// neighbourhood best is its own personal best or a lost neighbour's legacy
/// from then on. Each move it makes (the positions it asks to evaluate) is
/// equation 3.8 with that neighbourhood best; where a legacy is the better,
/// the move is not the one towards its own personal best.
#[test]
fn the_legacy_steers_the_survivors() {
    let config = config(AlgorithmKind::Std, 3);
    let mut groups = build_groups(&config, SEED, 2).unwrap();
    let kill = DEATH as u64;
    let mut objective = common::noisy_sphere(5, 0.1);
    // (particle, iteration) -> (position, fitness)
    let mut seen: BTreeMap<(u32, u32), (Vec<f64>, f64)> = BTreeMap::new();
    let mut retired = false;
    for _ in 0..STEP_BOUND {
        let mut mail = Vec::new();
        for g in groups.iter_mut() {
            mail.extend(g.outbox());
        }
        for out in mail {
            if !retired || Group::owner(out.to[0], 2) == 0 {
                groups[Group::owner(out.to[0], 2)].deliver(&out.update).unwrap();
            }
        }
        let blocked = groups[1].requests().iter().all(|r| r.key.index >= kill) && !groups[1].requests().is_empty();
        if !retired && blocked {
            let lost: Vec<u32> = (0..POPULATION).filter(|p| p % 2 == 1).collect();
            groups[0].retire(&lost, ITERATIONS).unwrap();
            retired = true;
        }
        let work: Vec<(usize, Request)> = groups
            .iter()
            .enumerate()
            .filter(|(i, _)| !retired || *i == 0)
            .flat_map(|(i, g)| g.requests().into_iter().map(move |r| (i, r)))
            .filter(|(i, r)| *i == 0 || r.key.index < kill)
            .collect();
        if work.is_empty() && retired {
            break;
        }
        for (g, r) in work {
            let mut noise = r.noise(SEED);
            let fitness = objective.evaluate(&r.params, &mut noise);
            seen.insert((r.key.particle, r.key.index as u32), (r.params.clone(), fitness));
            groups[g].tell(&r, fitness).unwrap();
        }
    }
    let g = &groups[0];
    assert!(g.done());
    let pso = &config.pso;
    let mut steered = 0;
    for p in g.particles() {
        let legacy = g.legacy(p);
        assert_eq!(legacy.len(), 2, "particle {p} keeps both lost neighbours");
        let x = |t: u32| seen[&(p, t)].0.clone();
        for t in DEATH..ITERATIONS - 1 {
            // The personal best at the end of iteration t (PSO std: one
            // sample each, replaced only when strictly better).
            let mut pbest = (x(0), seen[&(p, 0)].1);
            for s in 1..=t {
                if seen[&(p, s)].1 > pbest.1 {
                    pbest = (x(s), seen[&(p, s)].1);
                }
            }
            let own = Belief { id: legacy[0].id, params: pbest.0.clone(), stats: protocol::Stats::of(pbest.1) };
            let best_legacy = legacy.iter().reduce(|a, b| if b.beats(a) { b } else { a }).unwrap();
            let nbest = if best_legacy.stats.mean > pbest.1 { &best_legacy.params } else { &pbest.0 };
            let predict = |nbest: &[f64]| {
                let (prev, now) = (x(t - 1), x(t));
                let velocity = now.iter().zip(&prev).map(|(a, b)| a - b).collect();
                let mut m = Motion { position: now, velocity };
                m.step(pso, SEED, p, t, &pbest.0, nbest);
                m.position
            };
            let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(u, v)| (u - v).abs() < 1e-9);
            assert!(close(&predict(nbest), &x(t + 1)), "particle {p}, iteration {t}");
            if best_legacy.stats.mean > own.stats.mean {
                assert!(!close(&predict(&pbest.0), &x(t + 1)), "particle {p}, iteration {t}");
                steered += 1;
            }
        }
    }
    assert!(steered > 0, "no survivor had a legacy better than its own best");
}

/// The groups of a 4-robot run at the moment robot 1's particles have all
/// been told their kill point and everything they sent was delivered.
fn at_the_loss(kind: AlgorithmKind) -> Vec<Group> {
    let config = config(kind, 3);
    let mut groups = build_groups(&config, SEED, 4).unwrap();
    let kill = kill_point(&config);
    let mut objective = common::noisy_sphere(5, 0.1);
    for _ in 0..200 {
        let mut mail = Vec::new();
        for g in groups.iter_mut() {
            for out in g.outbox() {
                for &p in &out.to {
                    mail.push((Group::owner(p, 4), out.update.clone()));
                }
            }
        }
        for (g, u) in mail {
            groups[g].deliver(&u).unwrap();
        }
        for g in groups.iter_mut() {
            for r in g.requests() {
                if r.key.particle % 4 == 1 && r.key.index >= kill {
                    continue;
                }
                let mut noise = r.noise(SEED);
                let fitness = objective.evaluate(&r.params, &mut noise);
                g.tell(&r, fitness).unwrap();
            }
        }
    }
    groups
}

#[test]
fn refused_changes_say_why_and_change_nothing() {
    let groups = at_the_loss(AlgorithmKind::Std);
    let lost = lost();
    let frontier = groups.iter().map(Group::frontier).max().unwrap();
    assert!(frontier > DEATH && frontier < CLOSE, "{frontier}");
    let mut g = groups[0].clone();
    let before = g.checkpoint();
    let err = g.retire(&lost, DEATH).unwrap_err();
    assert!(matches!(err, FaultError::TooLate { at: DEATH, .. }), "{err}");
    assert!(err.to_string().contains("must take effect at a later iteration than 3"), "{err}");
    assert_eq!(g.checkpoint(), before);
    assert_eq!(g.retire(&[12], CLOSE).unwrap_err().to_string(), "particle 12 does not exist among 12");
    let all: Vec<u32> = (0..POPULATION).collect();
    assert!(matches!(g.retire(&all, CLOSE), Err(FaultError::NoSurvivor { .. })));
    assert_eq!(g.rejoin(&[1], CLOSE), Err(FaultError::NotRetired { particle: 1 }));
    assert_eq!(g.checkpoint(), before);
    // The maximum frontier is always accepted.
    g.retire(&lost, frontier).unwrap();
    assert_eq!(g.retired(), lost);
    // Retiring again changes nothing.
    let once = g.checkpoint();
    g.retire(&lost, frontier).unwrap();
    assert_eq!(g.checkpoint(), once);
    assert_eq!(g.rejoin(&[4], CLOSE), Err(FaultError::OwnParticle { particle: 4 }));
    assert_eq!(g.rejoin(&lost, ITERATIONS), Err(FaultError::AfterEnd { at: ITERATIONS, iterations: ITERATIONS }));
    // The peers are the live neighbours: 1, 5 and 9 are gone, 2 and 3 (and
    // the new neighbours from CLOSE on) remain.
    assert!(g.peers().iter().all(|p| !lost.contains(p)));
    // A group cannot go back in time, nor come back without all its
    // particles.
    let mut late = groups[1].clone();
    assert!(matches!(late.fast_forward(0, &[]), Err(FaultError::Backwards { .. })));
    let mut single = build_groups(&config(AlgorithmKind::Std, 3), SEED, 1).unwrap().remove(0);
    single.retire(&[1], 2).unwrap();
    assert_eq!(single.particles().len(), 11);
    assert_eq!(single.fast_forward(3, &[]), Err(FaultError::Incomplete { particle: 1 }));
}

#[test]
fn ocbac_is_centralised_and_refuses() {
    let mut groups = build_groups(&config(AlgorithmKind::OcbaC, 3), SEED, 4).unwrap();
    let g = &mut groups[0];
    assert!(g.is_central());
    assert_eq!(g.retire(&[1], 5), Err(FaultError::Centralised));
    assert_eq!(g.rejoin(&[1], 5), Err(FaultError::Centralised));
    assert_eq!(g.fast_forward(5, &[]), Err(FaultError::Centralised));
    assert!(FaultError::Centralised.to_string().contains("no ring to repair"));
}

/// The earliest `at` a group reports for a change is accepted, the one
/// before it is refused, and it is never later than the group's frontier:
/// only the particles next to the change constrain it.
#[test]
fn the_earliest_change_is_accepted_and_one_earlier_is_not() {
    for kind in KINDS {
        let groups = at_the_loss(kind);
        let lost = lost();
        for (i, g) in groups.iter().enumerate() {
            if i == 1 {
                continue; // the lost robot's own group
            }
            let at = g.earliest_retire(&lost);
            assert!(at <= g.frontier().max(1), "{kind:?} group {i}: {at} > frontier {}", g.frontier());
            let mut ok = g.clone();
            ok.retire(&lost, at).unwrap_or_else(|e| panic!("{kind:?} group {i} refused its earliest {at}: {e}"));
            if at > 0 {
                let mut early = g.clone();
                assert!(
                    matches!(early.retire(&lost, at - 1), Err(FaultError::TooLate { .. })),
                    "{kind:?} group {i}: {} is accepted too",
                    at - 1
                );
            }
            // Back again, later: the earliest return is accepted too.
            let back = ok.earliest_rejoin(&lost).max(at + 1);
            if back < ITERATIONS {
                ok.rejoin(&lost, back).unwrap_or_else(|e| panic!("{kind:?} group {i} refused rejoin at {back}: {e}"));
            }
        }
        // Over the survivors, the agreed earliest is at most the largest
        // frontier (the rule before), usually less.
        let earliest = groups.iter().enumerate().filter(|(i, _)| *i != 1).map(|(_, g)| g.earliest_retire(&lost)).max();
        let frontier = groups.iter().map(Group::frontier).max();
        assert!(earliest <= frontier, "{kind:?}: {earliest:?} vs {frontier:?}");
    }
}
