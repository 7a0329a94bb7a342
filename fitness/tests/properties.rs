//! Property tests: every metric stays in [0, 1] on arbitrary traces and
//! configurations, the obstacle-avoidance variants are ordered as their
//! definitions imply, and global metrics do not depend on where the arena's
//! frame is.

use std::f64::consts::PI;

use fitness::{
    Aggregation, Combination, GlobalMetric, LocalMetric, MetricConfig, MetricKind, ObstacleAvoidance, Scope,
    SpeedSource,
};
use proptest::prelude::*;
use protocol::{Pose, RabObservation, SensorReading};

fn pose() -> impl Strategy<Value = Pose> {
    (-20.0..20.0, -20.0..20.0, -PI..PI).prop_map(|(x, y, theta)| Pose { x, y, theta })
}

fn rab() -> impl Strategy<Value = RabObservation> {
    (0u16..8, 0.0..3.3, -PI..PI, proptest::option::of(-PI..PI)).prop_map(|(robot, range, bearing, relative_heading)| {
        RabObservation { robot, range, bearing, relative_heading }
    })
}

fn reading() -> impl Strategy<Value = SensorReading> {
    (
        proptest::array::uniform9(prop_oneof![Just(0.0), Just(1.0), 0.0..=1.0]),
        pose(),
        proptest::collection::vec(rab(), 0..6),
        proptest::array::uniform2(-0.012..0.012),
    )
        .prop_map(|(ir, odometry, rab, wheel_travel)| SensorReading {
            robot: 0,
            round: 0,
            step: 0,
            ir,
            wheel_travel,
            odometry,
            rab,
        })
}

/// A local trace: readings with the commands answered to them (some out of
/// range, to check clamping).
fn local_trace() -> impl Strategy<Value = Vec<(SensorReading, f64, f64)>> {
    proptest::collection::vec((reading(), -1.5..1.5, -1.5..1.5), 0..40)
}

/// A global trace: per step, the poses and readings of a flock of 1 to 5.
fn global_trace() -> impl Strategy<Value = Vec<(Vec<Pose>, Vec<SensorReading>)>> {
    (1usize..6).prop_flat_map(|n| {
        proptest::collection::vec(
            (proptest::collection::vec(pose(), n), proptest::collection::vec(reading(), n)),
            0..30,
        )
    })
}

fn aggregation() -> impl Strategy<Value = Aggregation> {
    (proptest::array::uniform3(0.0..1.0), -3.0..3.0, any::<bool>()).prop_map(|(w, s, thesis_s)| Aggregation {
        weights: [w[0] + 0.01, w[1], w[2]],
        s: if thesis_s { 0.0 } else { s },
    })
}

fn config() -> impl Strategy<Value = MetricConfig> {
    (1usize..7, aggregation(), aggregation(), any::<bool>()).prop_map(
        |(flock_size, flocking_1, flocking_2, averages)| MetricConfig {
            flock_size,
            flocking_1,
            flocking_2,
            combination: if averages { Combination::ProductOfAverages } else { Combination::PerStepProduct },
            ..MetricConfig::default()
        },
    )
}

fn in_unit(v: f64) -> bool {
    (0.0..=1.0).contains(&v)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn local_metrics_stay_in_unit_interval(trace in local_trace(), cfg in config()) {
        for kind in MetricKind::ALL.into_iter().filter(|k| k.scope() == Scope::Local) {
            let mut m: Box<dyn LocalMetric> = kind.build_local(&cfg).unwrap();
            for (r, l, rt) in &trace {
                m.observe(r, *l, *rt);
                let v = m.value();
                prop_assert!(in_unit(v), "{} gave {}", kind, v);
            }
        }
    }

    #[test]
    fn global_metrics_stay_in_unit_interval(trace in global_trace(), cfg in config()) {
        for kind in MetricKind::ALL.into_iter().filter(|k| k.scope() == Scope::Global) {
            let mut m: Box<dyn GlobalMetric> = kind.build_global(&cfg).unwrap();
            for (poses, readings) in &trace {
                m.observe(poses, readings);
                let v = m.value();
                prop_assert!(in_unit(v), "{} gave {}", kind, v);
            }
        }
    }

    /// Equation 6.1 only lowers the speed factor of 4.2, and 8.1 only drops
    /// 4.1's turn penalty, so on any trace 6.1 <= 4.1 <= 8.1, whichever way
    /// the factors are combined.
    #[test]
    fn obstacle_variants_are_ordered(trace in local_trace()) {
        for speeds in [SpeedSource::Commanded, SpeedSource::Measured { step_distance: 0.008 }] {
            for combination in [Combination::PerStepProduct, Combination::ProductOfAverages] {
                let mut forward = ObstacleAvoidance::forward_only(speeds).combined(combination);
                let mut classic = ObstacleAvoidance::floreano_mondada(speeds).combined(combination);
                let mut two = ObstacleAvoidance::two_factor(speeds).combined(combination);
                for (r, l, rt) in &trace {
                    forward.observe(r, *l, *rt);
                    classic.observe(r, *l, *rt);
                    two.observe(r, *l, *rt);
                }
                prop_assert!(forward.value() <= classic.value() + 1e-12);
                prop_assert!(classic.value() <= two.value() + 1e-12);
                // And the value never exceeds its speed factor's average.
                prop_assert!(classic.value() <= classic.factors().speed + 1e-12);
            }
        }
    }

    /// Without the turn factor and with nothing in sight (eq 8.1 in the
    /// open), the per-step product and the product of averages are the same
    /// mean speed: the readings differ only where factors meet.
    #[test]
    fn readings_agree_where_only_speed_varies(speeds in proptest::collection::vec((-1.0..1.0, -1.0..1.0), 1..40)) {
        let clear = SensorReading::default();
        let mut per_step = ObstacleAvoidance::two_factor(SpeedSource::Commanded);
        let mut averages = per_step.clone().combined(Combination::ProductOfAverages);
        for (l, r) in &speeds {
            per_step.observe(&clear, *l, *r);
            averages.observe(&clear, *l, *r);
        }
        prop_assert!((per_step.value() - averages.value()).abs() < 1e-12);
    }

    /// Moving and turning the whole world does not change a global metric:
    /// it only depends on distances and heading differences.
    #[test]
    fn global_metrics_ignore_the_arena_frame(
        trace in global_trace(),
        (dx, dy, rot) in (-5.0..5.0, -5.0..5.0, -PI..PI),
    ) {
        let cfg = MetricConfig::default();
        let (s, c) = rot.sin_cos();
        let moved = |p: &Pose| Pose { x: c * p.x - s * p.y + dx, y: s * p.x + c * p.y + dy, theta: p.theta + rot };
        for kind in [MetricKind::FlockingGlobal1, MetricKind::FlockingGlobal2] {
            let mut a = kind.build_global(&cfg).unwrap();
            let mut b = kind.build_global(&cfg).unwrap();
            for (poses, readings) in &trace {
                a.observe(poses, readings);
                b.observe(&poses.iter().map(moved).collect::<Vec<_>>(), readings);
            }
            prop_assert!((a.value() - b.value()).abs() < 1e-9, "{}: {} vs {}", kind, a.value(), b.value());
        }
    }
}
