//! Metric names, building, and the configuration's thesis defaults.

use fitness::{Aggregation, MetricConfig, MetricError, MetricKind, Scope};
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
    assert!(cfg.validate().is_ok());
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
