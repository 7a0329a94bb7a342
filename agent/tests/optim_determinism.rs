//! Same seed, same history; and the history does not depend on how the
//! particles are split over groups (robots) nor on the order in which
//! evaluations run and messages arrive (logical synchronisation).

mod common;

use agent::optim::{AlgorithmKind, DeliveryOrder, Executor, OptimizerConfig, Outcome, Stop};

fn config(kind: AlgorithmKind, neighbourhood: usize) -> OptimizerConfig {
    common::small_config(kind, 12, neighbourhood, None)
}

fn run(kind: AlgorithmKind, neighbourhood: usize, seed: u64, groups: usize, order: DeliveryOrder) -> Outcome {
    let f = common::noisy_sphere(5, 0.1);
    Executor::new(config(kind, neighbourhood), seed)
        .groups(groups)
        .order(order)
        .stop(Stop::Iterations(15))
        .run(&mut f.clone(), |_| {})
        .unwrap()
}

#[test]
fn same_seed_same_history_other_seed_other_history() {
    for kind in AlgorithmKind::ALL {
        let a = run(kind, 3, 7, 1, DeliveryOrder::Canonical);
        let b = run(kind, 3, 7, 1, DeliveryOrder::Canonical);
        assert_eq!(a, b, "{kind}");
        assert_eq!(a.history.len(), 15);
        let c = run(kind, 3, 8, 1, DeliveryOrder::Canonical);
        assert_ne!(a.history, c.history, "{kind}");
    }
}

#[test]
fn groups_and_delivery_order_do_not_change_the_history() {
    for kind in AlgorithmKind::ALL {
        for neighbourhood in [3, 5, 12] {
            let reference = run(kind, neighbourhood, 3, 1, DeliveryOrder::Canonical);
            for groups in [1, 2, 4, 5] {
                for shuffle in [None, Some(11), Some(12)] {
                    let order = shuffle.map_or(DeliveryOrder::Canonical, DeliveryOrder::Shuffled);
                    let other = run(kind, neighbourhood, 3, groups, order);
                    assert_eq!(
                        reference.history, other.history,
                        "{kind}, neighbourhood {neighbourhood}, {groups} groups, order {order:?}"
                    );
                    assert_eq!(reference.evaluations, other.evaluations);
                }
            }
        }
    }
}

#[test]
fn history_records_evaluations_and_beliefs() {
    for kind in AlgorithmKind::ALL {
        let c = config(kind, 3);
        let out = run(kind, 3, 5, 2, DeliveryOrder::Canonical);
        let per_iteration: Vec<u64> = out.history.iter().map(|r| r.evaluations).collect();
        let expected: Vec<u64> = (1..=15).map(|n| agent::optim::budget::evaluations(&c, n)).collect();
        assert_eq!(per_iteration, expected, "{kind}");
        assert_eq!(out.evaluations, *expected.last().unwrap());
        for (t, r) in out.history.iter().enumerate() {
            assert_eq!(r.iteration as usize, t);
            assert_eq!(r.best.params.len(), 5);
            assert!(r.best.stats.count >= 1);
            assert!((-1.0..=0.0).contains(&r.best.stats.mean));
        }
    }
}
