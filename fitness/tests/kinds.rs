//! Metric names, building, and the configuration's thesis defaults.

use fitness::{Aggregation, Combination, LocalMetric, MetricConfig, MetricError, MetricKind, Scope, Speeds};
use protocol::SensorReading;
use serde::{Deserialize, Serialize};

#[derive(Serialize, Deserialize, Debug, PartialEq)]
struct Experiment {
    metric: MetricKind,
    #[serde(default)]
    metrics: MetricConfig,
}

#[test]
fn names_round_trip_through_text_and_toml() {
    let expected = [
        "obstacle-avoidance",
        "obstacle-avoidance-forward",
        "two-factor",
        "flocking-local-1",
        "flocking-global-1",
        "flocking-local-2",
        "flocking-global-2",
    ];
    assert_eq!(MetricKind::ALL.map(MetricKind::name), expected);
    for kind in MetricKind::ALL {
        assert_eq!(kind.to_string().parse::<MetricKind>().unwrap(), kind);
        let text = toml::to_string(&Experiment { metric: kind, metrics: MetricConfig::default() }).unwrap();
        assert!(text.contains(&format!("metric = \"{}\"", kind.name())), "{text}");
        let back: Experiment = toml::from_str(&text).unwrap();
        assert_eq!(back.metric, kind);
    }
}

#[test]
fn unknown_name_lists_the_valid_ones() {
    let err = "flocking-3".parse::<MetricKind>().unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with("unknown metric 'flocking-3' (valid: obstacle-avoidance, "), "{msg}");
    for kind in MetricKind::ALL {
        assert!(msg.contains(kind.name()), "{msg}");
    }
}

#[test]
fn scopes_and_wrong_scope_errors() {
    let cfg = MetricConfig::default();
    for kind in MetricKind::ALL {
        match kind.scope() {
            Scope::Local => {
                assert!(kind.build_local(&cfg).is_ok());
                let err = kind.build_global(&cfg).err().unwrap();
                assert_eq!(err.to_string(), format!("metric '{kind}' is local, not global"));
            }
            Scope::Global => {
                assert!(kind.build_global(&cfg).is_ok());
                assert!(matches!(kind.build_local(&cfg), Err(MetricError::WrongScope { .. })));
            }
        }
    }
    assert_eq!(MetricKind::FlockingGlobal2.scope(), Scope::Global);
    assert_eq!(MetricKind::FlockingLocal2.scope(), Scope::Local);
    assert_eq!(MetricKind::TwoFactor.scope(), Scope::Local);
}

#[test]
fn defaults_are_the_thesis_values() {
    let cfg = MetricConfig::default();
    assert_eq!(cfg.max_speed, 0.25); // section 5.4.1
    assert_eq!(cfg.control_step, 0.032); // section 4.1
    assert_eq!(cfg.flock_size, 4); // chapter 9
    assert_eq!(cfg.flocking_1, Aggregation { weights: [0.25, 0.5, 0.25], s: 0.0 }); // section 9.2
    assert_eq!(cfg.flocking_2, Aggregation { weights: [0.4, 0.5, 0.1], s: 0.0 }); // section 9.3.3
    assert_eq!(cfg.speeds, Speeds::Measured);
    assert_eq!(cfg.combination, Combination::PerStepProduct); // section 4.1: "the product is averaged"
    assert!(cfg.validate().is_ok());
}

#[test]
fn the_combination_is_read_and_reaches_the_metrics() {
    let text =
        "metric = \"obstacle-avoidance\"\n[metrics]\nspeeds = \"commanded\"\ncombination = \"product-of-averages\"\n";
    let e: Experiment = toml::from_str(text).unwrap();
    assert_eq!(e.metrics.combination, Combination::ProductOfAverages);
    let back: Experiment = toml::from_str(&toml::to_string(&e).unwrap()).unwrap();
    assert_eq!(back, e);
    // Half the steps at full speed in the open, half stopped against a wall:
    // 1/2 per step, 0.5 x 1 x 0.5 as a product of averages.
    let clear = SensorReading::default();
    let wall = SensorReading { ir: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0], ..Default::default() };
    let per_step = MetricConfig { speeds: Speeds::Commanded, ..MetricConfig::default() };
    for (config, expected) in [(&per_step, 0.5), (&e.metrics, 0.25)] {
        let mut m = MetricKind::ObstacleAvoidance.build_local(config).unwrap();
        let mut reward = MetricKind::ObstacleAvoidance.step_reward(config).unwrap().unwrap();
        for _ in 0..10 {
            m.observe(&clear, 1.0, 1.0);
            m.observe(&wall, 0.0, 0.0);
            reward.observe(&clear, 1.0, 1.0);
            reward.observe(&wall, 0.0, 0.0);
        }
        assert_eq!(m.value(), expected);
        assert_eq!(reward.value(), expected);
    }
    // An unknown reading is refused, naming the value and the valid ones.
    let err = toml::from_str::<Experiment>("metric = \"two-factor\"\n[metrics]\ncombination = \"mean\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("unknown variant `mean`"), "{err}");
    assert!(err.contains("per-step-product") && err.contains("product-of-averages"), "{err}");
    assert!(err.contains("combination"), "{err}");
}

#[test]
fn a_config_file_overrides_only_what_it_names() {
    let text = r#"
        metric = "flocking-global-1"
        [metrics]
        flock_size = 6
        flocking_1 = { weights = [0.1, 0.8, 0.1], s = 0.0 }
    "#;
    let e: Experiment = toml::from_str(text).unwrap();
    assert_eq!(e.metric, MetricKind::FlockingGlobal1);
    assert_eq!(e.metrics.flock_size, 6);
    assert_eq!(e.metrics.flocking_1.weights, [0.1, 0.8, 0.1]);
    assert_eq!(e.metrics.flocking_2, Aggregation::FLOCKING_2);
    assert_eq!(e.metrics.max_speed, 0.25);
    // Misspelt fields are refused, not ignored.
    assert!(toml::from_str::<Experiment>("metric = \"two-factor\"\n[metrics]\nmax_sped = 1.0\n").is_err());
}

#[test]
fn invalid_configs_are_refused_with_the_field_named() {
    let bad_speed = MetricConfig { max_speed: -0.25, ..MetricConfig::default() };
    let err = MetricKind::FlockingLocal1.build_local(&bad_speed).err().unwrap();
    assert_eq!(err.to_string(), "metric setting 'max_speed' must be positive and finite, got -0.25");
    let no_flock = MetricConfig { flock_size: 0, ..MetricConfig::default() };
    assert_eq!(MetricKind::FlockingGlobal2.build_global(&no_flock).err().unwrap(), MetricError::EmptyFlock);
    let bad_weight =
        MetricConfig { flocking_2: Aggregation { weights: [0.4, f64::NAN, 0.1], s: 0.0 }, ..MetricConfig::default() };
    let err = bad_weight.validate().unwrap_err();
    assert_eq!(err.to_string(), "aggregation weight 1 of 'flocking_2' must be finite and non-negative, got NaN");
}
