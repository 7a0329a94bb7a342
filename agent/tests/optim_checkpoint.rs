//! Checkpoints of optimiser groups (crash recovery): a group killed after
//! writing a checkpoint, restored from it and sent again what it received
//! since, ends the run bit-identical to a group that never died; and damaged
//! checkpoints are refused, never half-read.

mod common;

use agent::optim::checkpoint::{FORMAT_VERSION, HEADER_LEN, fnv1a64};
use agent::optim::{
    AlgorithmKind, CheckpointError, DeliveryOrder, Executor, Group, IterationRecord, Objective, OptimizerConfig, Stop,
    build_groups, merge_histories,
};
use std::sync::OnceLock;

use proptest::prelude::*;
use protocol::{NeighbourUpdate, SimRng};
use rand::SeedableRng;
use rand::seq::SliceRandom;

const SEED: u64 = 5;
const ITERATIONS: u32 = 8;

fn config(kind: AlgorithmKind) -> OptimizerConfig {
    common::small_config(kind, 12, 3, Some(ITERATIONS))
}

/// When the agents die: every `period` steps each group writes a checkpoint;
/// `lost` steps later (0: at once) every group is killed, restored from its
/// checkpoint, and sent again every update delivered to it since (what a
/// replaying network, or neighbours re-sending their latest updates, do).
#[derive(Clone, Copy, Debug)]
struct Crashes {
    period: usize,
    lost: usize,
}

/// How a run ended: the swarm's history, each group's final checkpoint, and
/// how many times the groups were restored.
struct Ended {
    history: Vec<IterationRecord>,
    finals: Vec<Vec<u8>>,
    restores: usize,
}

/// The executor's loop (evaluations seeded by request key, updates routed to
/// the groups of their destination particles), with crashes. A shuffled
/// order runs a random part of the pending work and mail at every step, so
/// checkpoints catch particles with some requests answered and updates held
/// for later phases.
fn drive(kind: AlgorithmKind, robots: usize, order: DeliveryOrder, crashes: Option<Crashes>) -> Ended {
    let config = config(kind);
    let mut groups = build_groups(&config, SEED, robots).unwrap();
    let robots = groups.len();
    let populated: Vec<bool> = groups.iter().map(|g| !g.particles().is_empty()).collect();
    let mut objective = common::noisy_sphere(5, 0.1);
    let mut shuffle = match order {
        DeliveryOrder::Canonical => None,
        DeliveryOrder::Shuffled(s) => Some(SimRng::seed_from_u64(s)),
    };
    let mut mail: Vec<(usize, NeighbourUpdate)> = Vec::new();
    // Per group: its last checkpoint and the updates delivered since.
    let mut saved: Vec<Option<(Vec<u8>, Vec<NeighbourUpdate>)>> = vec![None; robots];
    let mut restores = 0;
    for step in 0.. {
        assert!(step < 100_000, "{kind}: the run does not end");
        for g in groups.iter_mut() {
            for out in g.outbox() {
                let mut targets: Vec<usize> = out.to.iter().map(|&p| Group::owner(p, robots)).collect();
                targets.sort_unstable();
                targets.dedup();
                mail.extend(targets.into_iter().map(|t| (t, out.update.clone())));
            }
        }
        let mut work: Vec<(usize, agent::optim::Request)> =
            groups.iter().enumerate().flat_map(|(i, g)| g.requests().into_iter().map(move |r| (i, r))).collect();
        if work.is_empty() && mail.is_empty() {
            assert!(groups.iter().all(Group::done), "{kind}: stalled at step {step}");
            break;
        }
        let deliver_now = match shuffle.as_mut() {
            Some(rng) => agent::optim::shuffled_step(rng, &mut work, &mut mail),
            None => mail.len(),
        };
        for (g, request) in work {
            let mut rng = request.noise(SEED);
            let fitness = objective.evaluate(&request.params, &mut rng);
            groups[g].tell(&request, fitness).unwrap();
        }
        for (g, update) in mail.drain(..deliver_now).collect::<Vec<_>>() {
            groups[g].deliver(&update).unwrap();
            if let Some((_, since)) = saved[g].as_mut() {
                since.push(update);
            }
        }
        // Between two steps: nothing of the group is outside it but the
        // mail in flight.
        let Some(c) = crashes else { continue };
        if step % c.period == c.period - 1 {
            saved = groups.iter().map(|g| Some((g.checkpoint(), Vec::new()))).collect();
        }
        if step % c.period == (c.period - 1 + c.lost) % c.period && step >= c.period - 1 + c.lost {
            for (g, slot) in groups.iter_mut().zip(&saved) {
                let (bytes, since) = slot.as_ref().expect("a checkpoint was written");
                *g = Group::restore(bytes).unwrap();
                for update in since {
                    g.deliver(update).unwrap();
                }
                restores += 1;
            }
            saved = vec![None; robots];
        }
    }
    let histories: Vec<&[IterationRecord]> =
        groups.iter().zip(&populated).filter(|(_, p)| **p).map(|(g, _)| g.history()).collect();
    Ended { history: merge_histories(&histories), finals: groups.iter().map(Group::checkpoint).collect(), restores }
}

/// The records as bits, so that 0.0 and -0.0 (or two NaNs) are not taken
/// for each other.
fn bits(history: &[IterationRecord]) -> Vec<(u32, u64, Vec<u64>, u64, u64, u64)> {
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
            )
        })
        .collect()
}

#[test]
fn restored_groups_continue_bit_identically() {
    for kind in AlgorithmKind::ALL {
        for robots in [1, 4] {
            let reference = drive(kind, robots, DeliveryOrder::Canonical, None);
            // The driver is the executor's loop: same history.
            let executor = Executor::new(config(kind), SEED)
                .groups(robots)
                .stop(Stop::Iterations(ITERATIONS))
                .run(&mut common::noisy_sphere(5, 0.1), |_| {})
                .unwrap();
            assert_eq!(bits(&reference.history), bits(&executor.history), "{kind}, {robots} robots");
            assert_eq!(reference.history.len(), ITERATIONS as usize);
            for order in [DeliveryOrder::Canonical, DeliveryOrder::Shuffled(21)] {
                for crashes in [Crashes { period: 3, lost: 0 }, Crashes { period: 4, lost: 2 }] {
                    let what = format!("{kind}, {robots} robots, {order:?}, {crashes:?}");
                    let crashed = drive(kind, robots, order, Some(crashes));
                    assert!(crashed.restores >= 2, "{what}: only {} restores", crashed.restores);
                    assert_eq!(bits(&crashed.history), bits(&reference.history), "{what}");
                    // Not only the history: every byte of the final state.
                    assert_eq!(crashed.finals, reference.finals, "{what}");
                }
            }
        }
    }
}

/// The groups of a run some way in, with requests open and updates held.
fn mid_run(kind: AlgorithmKind, robots: usize, steps: usize) -> Vec<Group> {
    let config = config(kind);
    let mut groups = build_groups(&config, SEED, robots).unwrap();
    let robots = groups.len();
    let mut objective = common::noisy_sphere(5, 0.1);
    let mut rng = SimRng::seed_from_u64(3);
    let mut mail = Vec::new();
    for _ in 0..steps {
        for g in groups.iter_mut() {
            for out in g.outbox() {
                for &p in &out.to {
                    mail.push((Group::owner(p, robots), out.update.clone()));
                }
            }
        }
        mail.shuffle(&mut rng);
        for (g, update) in mail.split_off(mail.len() / 2) {
            groups[g].deliver(&update).unwrap();
        }
        for g in groups.iter_mut() {
            let mut requests = g.requests();
            requests.shuffle(&mut rng);
            requests.truncate(requests.len().div_ceil(2));
            for r in requests {
                let mut noise = r.noise(SEED);
                let fitness = objective.evaluate(&r.params, &mut noise);
                g.tell(&r, fitness).unwrap();
            }
        }
    }
    groups
}

#[test]
fn checkpoint_is_deterministic() {
    for kind in AlgorithmKind::ALL {
        for robots in [1, 4] {
            let groups = mid_run(kind, robots, 7);
            let again = mid_run(kind, robots, 7);
            for (g, h) in groups.iter().zip(&again) {
                let bytes = g.checkpoint();
                assert_eq!(bytes, g.checkpoint(), "{kind}");
                assert_eq!(bytes, g.clone().checkpoint(), "{kind}");
                // The same state reached again gives the same bytes.
                assert_eq!(bytes, h.checkpoint(), "{kind}");
                let restored = Group::restore(&bytes).unwrap();
                assert_eq!(&restored, g, "{kind}");
                assert_eq!(restored.checkpoint(), bytes, "{kind}");
                assert_eq!(restored.requests(), g.requests(), "{kind}");
            }
            // A different state gives different bytes.
            let later = mid_run(kind, robots, 8);
            assert_ne!(groups[0].checkpoint(), later[0].checkpoint(), "{kind}");
        }
    }
}

#[test]
fn restore_for_refuses_the_checkpoint_of_another_run() {
    let c = config(AlgorithmKind::OcbaD);
    let bytes = Group::new(&c, SEED, 1, 4).unwrap().checkpoint();
    assert!(Group::restore_for(&bytes, &c, SEED, 1, 4).is_ok());
    let err = |r: Result<Group, CheckpointError>| r.unwrap_err().to_string();
    assert_eq!(err(Group::restore_for(&bytes, &c, SEED, 2, 4)), "checkpoint is of robot 1 of 4, expected robot 2 of 4");
    assert_eq!(
        err(Group::restore_for(&bytes, &c, SEED + 1, 1, 4)),
        format!("checkpoint is of seed {SEED}, expected seed {}", SEED + 1)
    );
    let mut other = c.clone();
    other.pso.inertia = 0.7;
    assert_eq!(
        err(Group::restore_for(&bytes, &other, SEED, 1, 4)),
        "checkpoint was written with another optimiser configuration"
    );
}

/// Rewrites the header of a checkpoint whose body was changed, so that only
/// the body's decoding and the state checks stand between it and a group.
fn reseal(mut bytes: Vec<u8>) -> Vec<u8> {
    let body_len = (bytes.len() - HEADER_LEN) as u64;
    let hash = fnv1a64(&bytes[HEADER_LEN..]);
    bytes[6..14].copy_from_slice(&body_len.to_le_bytes());
    bytes[14..22].copy_from_slice(&hash.to_le_bytes());
    bytes
}

#[test]
fn errors_say_what_is_wrong() {
    let good = mid_run(AlgorithmKind::Pbest, 2, 3)[0].checkpoint();
    let err = |b: &[u8]| Group::restore(b).unwrap_err().to_string();
    assert_eq!(err(&good[..5]), "checkpoint of 5 bytes is shorter than its 22 byte header");
    let mut b = good.clone();
    b[0] = b'X';
    assert_eq!(err(&b), "checkpoint starts with [88, 87, 67, 75], not the magic \"SWCK\"");
    let mut b = good.clone();
    b[4..6].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    assert_eq!(
        err(&b),
        format!(
            "checkpoint format version {} is not supported (this build reads version {FORMAT_VERSION})",
            FORMAT_VERSION + 1
        )
    );
    let body = good.len() - HEADER_LEN;
    assert_eq!(
        err(&good[..good.len() - 1]),
        format!("checkpoint body is {} bytes, its header says {body} (torn or padded write)", body - 1)
    );
    let mut b = good.clone();
    *b.last_mut().unwrap() ^= 1;
    assert!(err(&b).starts_with("checkpoint body hash 0x"), "{}", err(&b));
    assert!(err(&b).ends_with("(corrupted)"), "{}", err(&b));
    let mut b = good.clone();
    b.push(0);
    assert_eq!(err(&reseal(b)), "checkpoint body has 1 trailing bytes after the group");
    let torn = Group::restore(&reseal(good[..good.len() - 4].to_vec())).unwrap_err();
    assert_eq!(torn.to_string(), "checkpoint body does not decode");
    let cause = std::error::Error::source(&torn).expect("bincode's error is kept as the source");
    assert!(!cause.to_string().is_empty());
    // A body that decodes but whose state is impossible: the robot index
    // (first field, one varint byte) beyond the number of robots.
    let mut b = good.clone();
    b[HEADER_LEN] = 9;
    assert_eq!(err(&reseal(b)), "checkpoint holds an inconsistent state: robot 9 of 2 robots");
}

/// Checkpoints to damage: mid-run groups of every algorithm.
fn samples() -> &'static [Vec<u8>] {
    static SAMPLES: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    SAMPLES.get_or_init(|| {
        AlgorithmKind::ALL
            .into_iter()
            .flat_map(|kind| mid_run(kind, 2, 6).into_iter().map(|g| g.checkpoint()))
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A checkpoint with one byte set to any value restores only if that
    /// byte is unchanged, and then to the same group.
    #[test]
    fn any_changed_byte_is_refused(which in any::<prop::sample::Index>(), at in any::<prop::sample::Index>(), value in any::<u8>()) {
        let good = which.get(samples());
        let i = at.index(good.len());
        let mut bad = good.clone();
        bad[i] = value;
        match Group::restore(&bad) {
            Ok(g) => {
                prop_assert_eq!(value, good[i]);
                prop_assert_eq!(g.checkpoint(), good.clone());
            }
            Err(_) => prop_assert_ne!(value, good[i]),
        }
    }

    /// Torn (truncated) and padded checkpoints are refused.
    #[test]
    fn truncated_or_extended_checkpoints_are_refused(
        which in any::<prop::sample::Index>(),
        at in any::<prop::sample::Index>(),
        tail in prop::collection::vec(any::<u8>(), 1..16),
    ) {
        let good = which.get(samples());
        let cut = at.index(good.len());
        prop_assert!(Group::restore(&good[..cut]).is_err());
        let mut longer = good.clone();
        longer.extend_from_slice(&tail);
        prop_assert!(Group::restore(&longer).is_err());
    }

    /// Even a damaged body with a matching header (a bug, not a torn file)
    /// never makes restore panic, and what it accepts can run.
    #[test]
    fn resealed_damage_never_panics(
        which in any::<prop::sample::Index>(),
        at in any::<prop::sample::Index>(),
        mask in 1u8..,
    ) {
        let good = which.get(samples());
        let i = HEADER_LEN + at.index(good.len() - HEADER_LEN);
        let mut bad = good.clone();
        bad[i] ^= mask;
        if let Ok(mut g) = Group::restore(&reseal(bad)) {
            let _ = g.checkpoint();
            let _ = (g.done(), g.history().len(), g.particles(), g.outbox());
            for r in g.requests() {
                g.tell(&r, -1.0).unwrap();
            }
        }
    }
}
