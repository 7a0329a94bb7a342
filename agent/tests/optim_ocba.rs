//! Properties of the OCBA allocation (equations 11.2 and 11.3 with integer
//! allocation), over wide random inputs including every degenerate case.

use agent::optim::ocba::allocate;
use proptest::prelude::*;
use protocol::{Stats, Stream, rng_for};
use rand::Rng;
use rand_distr::{Distribution, Normal};

fn stats(count: u64, mean: f64, variance: f64) -> Stats {
    Stats { count, mean, m2: variance * count.saturating_sub(1) as f64 }
}

/// Candidate statistics with frequent degenerate values: no or one sample,
/// zero variance, means shared by several candidates.
fn candidate() -> impl Strategy<Value = Stats> {
    let count = prop_oneof![Just(0u64), Just(1u64), 2u64..60];
    let mean = prop_oneof![Just(0.0), Just(0.5), Just(1.0), -1.0f64..1.0];
    let variance = prop_oneof![Just(0.0), 0.0f64..0.5, 1e-12f64..1e-9];
    (count, mean, variance).prop_map(|(c, m, v)| if c == 0 { Stats::EMPTY } else { stats(c, m, v) })
}

fn keyed(list: &[Stats]) -> Vec<(u32, Stats)> {
    list.iter().copied().enumerate().map(|(k, s)| (k as u32 * 7 + 3, s)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn allocation_sums_to_the_budget(list in prop::collection::vec(candidate(), 1..50), budget in 0u64..500) {
        let a = allocate(&keyed(&list), budget);
        prop_assert_eq!(a.len(), list.len());
        prop_assert_eq!(a.iter().sum::<u64>(), budget);
    }

    #[test]
    fn allocation_does_not_depend_on_the_order(
        list in prop::collection::vec(candidate(), 1..30),
        budget in 0u64..200,
        seed in any::<u64>(),
    ) {
        let c = keyed(&list);
        let a = allocate(&c, budget);
        let mut order: Vec<usize> = (0..c.len()).collect();
        let mut rng = rng_for(seed, Stream::Evaluation, 0, 0);
        for i in (1..order.len()).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let shuffled: Vec<(u32, Stats)> = order.iter().map(|&i| c[i]).collect();
        let b = allocate(&shuffled, budget);
        for (k, &i) in order.iter().enumerate() {
            prop_assert_eq!(b[k], a[i]);
        }
    }

    /// Of two candidates that are not the best, the one closer to the best
    /// and noisier, with no more samples, never gets fewer new samples.
    #[test]
    fn closer_and_noisier_get_more(
        others in prop::collection::vec((2u64..40, 0.0f64..0.99, 0.0f64..0.3), 0..20),
        best in (2u64..40, 0.0f64..0.3),
        near in (0.0f64..0.99, 0.0f64..0.3, 2u64..40),
        extra in (0.0f64..0.5, 0.0f64..0.3, 0u64..20),
        budget in 1u64..300,
    ) {
        let (near_mean, near_var, near_count) = near;
        let far_mean = (near_mean - extra.0).max(-1.0);
        let far_var = (near_var - extra.1).max(0.0);
        let far_count = near_count + extra.2;
        let mut list = vec![stats(best.0, 1.0, best.1), stats(near_count, near_mean, near_var), stats(far_count, far_mean, far_var)];
        list.extend(others.iter().map(|&(c, m, v)| stats(c, m, v)));
        let a = allocate(&keyed(&list), budget);
        prop_assert!(a[1] >= a[2], "near {:?} got {}, far {:?} got {}", list[1], a[1], list[2], a[2]);
    }
}

/// What OCBA is for: with the same total budget, sequential OCBA allocation
/// identifies the truly best of ten noisy candidates more often than
/// spreading the samples evenly.
#[test]
fn ocba_selects_the_best_more_often_than_equal_allocation() {
    let means = [1.0, 0.9, 0.85, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2];
    let sigma = [0.3, 0.3, 0.5, 0.2, 0.6, 0.3, 0.4, 0.5, 0.3, 0.2];
    let (n0, delta, total) = (4u64, 5u64, 200u64);
    let trials = 400;
    let mut correct = [0u32; 2];
    for trial in 0..trials {
        for (method, hits) in correct.iter_mut().enumerate() {
            let mut rng = rng_for(trial, Stream::Evaluation, method as u64, 0);
            let mut s: Vec<Stats> = vec![Stats::EMPTY; means.len()];
            let sample = |i: usize, s: &mut Vec<Stats>, rng: &mut protocol::SimRng| {
                s[i].push(means[i] + Normal::new(0.0, sigma[i]).unwrap().sample(rng));
            };
            for i in 0..means.len() {
                for _ in 0..n0 {
                    sample(i, &mut s, &mut rng);
                }
            }
            let mut used = n0 * means.len() as u64;
            while used < total {
                let step = delta.min(total - used);
                let allocation = if method == 0 {
                    allocate(&s.iter().copied().enumerate().collect::<Vec<_>>(), step)
                } else {
                    // Equal allocation: level the counts.
                    let mut a = vec![0u64; means.len()];
                    for _ in 0..step {
                        let k = (0..means.len()).min_by_key(|&k| (s[k].count + a[k], k)).unwrap();
                        a[k] += 1;
                    }
                    a
                };
                for (i, n) in allocation.into_iter().enumerate() {
                    for _ in 0..n {
                        sample(i, &mut s, &mut rng);
                    }
                }
                used += step;
            }
            let chosen = (0..means.len()).max_by(|&a, &b| s[a].mean.total_cmp(&s[b].mean)).unwrap();
            *hits += (chosen == 0) as u32;
        }
    }
    let [ocba, equal] = correct.map(|c| c as f64 / trials as f64);
    eprintln!("P(correct selection): OCBA {ocba}, equal {equal}");
    assert!(ocba > equal + 0.05, "P(correct selection): OCBA {ocba}, equal {equal}");
}
