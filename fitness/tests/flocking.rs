//! The flocking metrics of chapter 9 on hand-made traces, with the expected
//! values computed by hand from equations 9.1-9.11 and figures 9.1 / 9.10.

mod common;

use std::f64::consts::{FRAC_PI_2, SQRT_2};

use common::{Mover, Trace, square, triangle};
use fitness::{
    FlockingGlobal1, FlockingGlobal2, FlockingLocal1, FlockingLocal2, GlobalMetric, LocalMetric, MetricConfig,
    MetricKind,
};
use protocol::Pose;

const STEPS: u32 = 200;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

fn config(flock_size: usize) -> MetricConfig {
    MetricConfig { flock_size, ..MetricConfig::default() }
}

fn locals(kind: MetricKind, cfg: &MetricConfig, n: usize) -> Vec<Box<dyn LocalMetric>> {
    (0..n).map(|_| kind.build_local(cfg).unwrap()).collect()
}

/// Figure 9.1 averaged over the pairs of a square of side 0.35 m: four sides
/// at 0.35 m (1 - 0.35/0.7 = 1/2) and two diagonals at 0.35 sqrt 2 m
/// (1 - sqrt 2 / 2): (4 - sqrt 2) / 6.
fn square_035_attraction() -> f64 {
    (4.0 - SQRT_2) / 6.0
}

/// Figure 9.10 averaged over the pairs of a square of side 0.4 m: sides at
/// the desired distance (1), diagonals at 0.4 sqrt 2 m ((0.6 - 0.4 sqrt 2) /
/// 0.2 = 3 - 2 sqrt 2): (10 - 4 sqrt 2) / 6.
fn square_040_triangular() -> f64 {
    (10.0 - 4.0 * SQRT_2) / 6.0
}

#[test]
fn first_iteration_moving_square_by_hand() {
    let trace = Trace::formation(&square(0.35), 0.3, 1.0);
    let cfg = config(4);
    // Movement 1 (full speed throughout), compactness (4 - sqrt 2)/6,
    // avoidance 1 (nothing sensed). Eq 9.7 with {0.25, 0.5, 0.25}:
    // F = 1^0.25 * c^0.5 * 1^0.25.
    let expect = square_035_attraction().sqrt();

    let mut global = FlockingGlobal1::new(&cfg);
    let g = trace.global(&mut global, STEPS);
    let [m, c, a] = global.factors();
    assert!(close(m, 1.0) && close(c, square_035_attraction()) && close(a, 1.0), "{:?}", global.factors());
    assert!(close(g, expect), "{g} vs {expect}");

    // Each robot sees two flockmates at 0.35 m and one at 0.35 sqrt 2 m:
    // (1/2 + 1/2 + 1 - sqrt 2 / 2) / 3, the same mean as over all pairs.
    for (i, l) in trace.local(&mut locals(MetricKind::FlockingLocal1, &cfg, 4), STEPS).into_iter().enumerate() {
        assert!(close(l, expect), "robot {i}: {l} vs {expect}");
    }
}

#[test]
fn first_iteration_stationary_flock_scores_zero() {
    let trace = Trace::formation(&square(0.35), 0.0, 0.0);
    let cfg = config(4);
    assert_eq!(trace.global(&mut FlockingGlobal1::new(&cfg), STEPS), 0.0);
    for l in trace.local(&mut locals(MetricKind::FlockingLocal1, &cfg, 4), STEPS) {
        assert_eq!(l, 0.0);
    }
}

#[test]
fn second_iteration_triangle_at_desired_distance_scores_one() {
    // Three robots pairwise 0.4 m apart, aligned, at full speed: movement 1,
    // alignment 1, compactness 1.
    let trace = Trace::formation(&triangle(0.4), -1.0, 1.0);
    let cfg = config(3);
    let g = trace.global(&mut FlockingGlobal2::new(&cfg), STEPS);
    assert!(close(g, 1.0), "{g}");
    for l in trace.local(&mut locals(MetricKind::FlockingLocal2, &cfg, 3), STEPS) {
        assert!(close(l, 1.0), "{l}");
    }
}

#[test]
fn second_iteration_moving_square_by_hand() {
    let trace = Trace::formation(&square(0.4), 2.0, 1.0);
    let cfg = config(4);
    // F = 1^0.4 * 1^0.5 * c^0.1
    let expect = square_040_triangular().powf(0.1);
    let mut global = FlockingGlobal2::new(&cfg);
    let g = trace.global(&mut global, STEPS);
    let [m, a, c] = global.factors();
    assert!(close(m, 1.0) && close(a, 1.0) && close(c, square_040_triangular()), "{:?}", global.factors());
    assert!(close(g, expect), "{g} vs {expect}");
    // Locally: two flockmates at 0.4 m (1) and one at 0.4 sqrt 2 m, over the
    // three flockmates: (5 - 2 sqrt 2) / 3, equal to the pair mean.
    for l in trace.local(&mut locals(MetricKind::FlockingLocal2, &cfg, 4), STEPS) {
        assert!(close(l, expect), "{l} vs {expect}");
    }
}

#[test]
fn alignment_is_half_for_perpendicular_headings() {
    // Two robots 0.4 m apart, headings 0 and pi/2, standing still.
    let trace = Trace::new(vec![
        Mover { start: Pose { x: 0.0, y: 0.0, theta: 0.0 }, speed: 0.0 },
        Mover { start: Pose { x: 0.4, y: 0.0, theta: FRAC_PI_2 }, speed: 0.0 },
    ]);
    let cfg = config(2);
    let mut global = FlockingGlobal2::new(&cfg);
    trace.global(&mut global, 10);
    assert!(close(global.factors()[1], 0.5), "{:?}", global.factors());
    // Nobody moves: movement 0, so the aggregate is 0.
    assert_eq!(global.value(), 0.0);
    let mut local = FlockingLocal2::new(&cfg);
    for k in 0..10 {
        local.observe(&trace.readings(k)[0], 0.0, 0.0);
    }
    assert!(close(local.factors()[1], 0.5), "{:?}", local.factors());
}

#[test]
fn a_robot_alone_is_not_a_flock() {
    // One robot driving straight at full speed; the flock is four robots but
    // it sees none of them.
    let trace = Trace::formation(&[(0.0, 0.0)], 0.0, 1.0);
    let cfg = config(4);
    let mut l1 = FlockingLocal1::new(&cfg);
    let mut l2 = FlockingLocal2::new(&cfg);
    for k in 0..STEPS {
        let r = &trace.readings(k)[0];
        l1.observe(r, 1.0, 1.0);
        l2.observe(r, 1.0, 1.0);
    }
    // First iteration: moved fully, no collision, compactness 0 -> F = 0.
    let [m, c, a] = l1.factors();
    assert!(close(m, 1.0) && c == 0.0 && a == 1.0, "{:?}", l1.factors());
    assert_eq!(l1.value(), 0.0);
    // Second iteration: no neighbour seen at any step, so every step has
    // H_diff = 1 and the alignment factor is 0.
    let [m, al, c] = l2.factors();
    assert!(close(m, 1.0) && al == 0.0 && c == 0.0, "{:?}", l2.factors());
    assert_eq!(l2.value(), 0.0);
}

#[test]
fn local_movement_2_follows_the_group_not_the_robot() {
    // Robot 0 stands still while its three flockmates drive at full speed
    // alongside each other: its own displacement is 0 (eq 9.4) but the
    // centroid of the four it estimates moves at 3/4 of full speed (eq 9.11).
    let mut robots = vec![Mover { start: Pose { x: 0.0, y: 0.0, theta: 0.0 }, speed: 0.0 }];
    for y in [-0.3, 0.0, 0.3] {
        robots.push(Mover { start: Pose { x: 0.3, y, theta: 0.0 }, speed: 1.0 });
    }
    let trace = Trace::new(robots);
    let cfg = config(4);
    let mut l1 = FlockingLocal1::new(&cfg);
    let mut l2 = FlockingLocal2::new(&cfg);
    for k in 0..50 {
        let r = &trace.readings(k)[0];
        l1.observe(r, 0.0, 0.0);
        l2.observe(r, 0.0, 0.0);
    }
    assert_eq!(l1.factors()[0], 0.0);
    assert!(close(l2.factors()[0], 0.75), "{:?}", l2.factors());
}

#[test]
fn a_lost_neighbour_keeps_its_last_seen_position() {
    // Robot 1 drives away at full speed and leaves the 0.504 m range the
    // board is limited to here; robot 0 stands still. Robot 1 starts 0.1 m
    // ahead, so it is seen while within 0.5 m: up to 0.4 m of travel, i.e.
    // 50 steps. After that the estimated centroid stops moving.
    let mut trace = Trace::new(vec![
        Mover { start: Pose { x: 0.0, y: 0.0, theta: 0.0 }, speed: 0.0 },
        Mover { start: Pose { x: 0.1, y: 0.0, theta: 0.0 }, speed: 1.0 },
    ]);
    trace.rab_range = 0.504;
    let cfg = config(2);
    let mut l2 = FlockingLocal2::new(&cfg);
    for k in 0..=100 {
        l2.observe(&trace.readings(k)[0], 0.0, 0.0);
    }
    // Last seen at step 50, 0.4 m from where it was first seen: the centroid
    // moved 0.2 m, over D_max = 100 steps at full speed = 0.8 m.
    let m = l2.factors()[0];
    assert!((m - 0.25).abs() < 1e-6, "{m}");
}

/// The thesis leaves the direction of the first iteration's avoidance factor
/// open (equation 9.3 is high when robots collide). We score `1 - (9.3)`:
/// a flock whose robots touch must score lower than a spaced one, with every
/// metric, even though the colliding one is more compact.
#[test]
fn colliding_flock_scores_lower_than_spaced_one() {
    let spaced = Trace::formation(&square(0.35), 0.7, 1.0);
    // 13 cm apart: bodies (12 cm) nearly touching, front sensors saturated.
    let mut colliding = Trace::formation(&square(0.13), 0.7, 1.0);
    colliding.ir = [0.0, 0.3, 0.6, 0.9, 0.9, 0.6, 0.3, 0.0, 0.0];
    let cfg = config(4);

    for kind in [MetricKind::FlockingGlobal1, MetricKind::FlockingGlobal2] {
        let s = spaced.global(kind.build_global(&cfg).unwrap().as_mut(), STEPS);
        let c = colliding.global(kind.build_global(&cfg).unwrap().as_mut(), STEPS);
        assert!(c < s, "{kind}: colliding {c} should be below spaced {s}");
    }
    for kind in [MetricKind::FlockingLocal1, MetricKind::FlockingLocal2] {
        let s = spaced.local(&mut locals(kind, &cfg, 4), STEPS);
        let c = colliding.local(&mut locals(kind, &cfg, 4), STEPS);
        for i in 0..4 {
            assert!(c[i] < s[i], "{kind} robot {i}: colliding {} should be below spaced {}", c[i], s[i]);
        }
    }

    // The first iteration's colliding flock is the more compact one, so it
    // is the avoidance factor (1 - 0.9 here) that ranks it lower.
    let mut g = FlockingGlobal1::new(&cfg);
    colliding.global(&mut g, STEPS);
    let [_, compact, avoid] = g.factors();
    assert!(compact > square_035_attraction(), "{compact}");
    assert!(close(avoid, 0.1), "{avoid}");
}

#[test]
fn reset_starts_a_new_evaluation() {
    let trace = Trace::formation(&square(0.4), 0.0, 1.0);
    let still = Trace::formation(&square(0.4), 0.0, 0.0);
    let cfg = config(4);
    for kind in [MetricKind::FlockingGlobal1, MetricKind::FlockingGlobal2] {
        let mut m = kind.build_global(&cfg).unwrap();
        let first = trace.global(m.as_mut(), 50);
        assert!(first > 0.0);
        m.reset();
        assert_eq!(m.value(), 0.0);
        assert_eq!(still.global(m.as_mut(), 50), 0.0, "{kind}");
        m.reset();
        assert_eq!(trace.global(m.as_mut(), 50), first, "{kind}");
    }
    for kind in [MetricKind::FlockingLocal1, MetricKind::FlockingLocal2] {
        let mut ms = locals(kind, &cfg, 4);
        let first = trace.local(&mut ms, 50);
        ms.iter_mut().for_each(|m| m.reset());
        assert!(ms.iter().all(|m| m.value() == 0.0));
        assert_eq!(trace.local(&mut ms, 50), first, "{kind}");
    }
}

#[test]
fn aggregation_weights_change_the_trade_off() {
    // Section 9.2: a higher compactness weight favours a compact flock over
    // a fast one. Compare a slow compact flock with a fast loose one.
    let compact_slow = Trace::formation(&square(0.2), 0.0, 0.3);
    let loose_fast = Trace::formation(&square(0.6), 0.0, 1.0);
    let score = |weights: [f64; 3], t: &Trace| {
        let cfg = MetricConfig { flocking_1: fitness::Aggregation { weights, s: 0.0 }, ..config(4) };
        t.global(&mut FlockingGlobal1::new(&cfg), STEPS)
    };
    let movement_heavy = [0.8, 0.1, 0.1];
    let compact_heavy = [0.1, 0.8, 0.1];
    assert!(score(movement_heavy, &loose_fast) > score(movement_heavy, &compact_slow));
    assert!(score(compact_heavy, &compact_slow) > score(compact_heavy, &loose_fast));
}
