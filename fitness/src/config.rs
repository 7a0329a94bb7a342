//! [`MetricConfig`]: the constants the metrics need, with the thesis'
//! values as defaults.

use serde::{Deserialize, Serialize};

use crate::MetricError;
use crate::aggregation::Aggregation;
use crate::obstacle::{Combination, SpeedSource};

/// Which wheel speeds the obstacle-avoidance metrics (equations 4.2, 4.3,
/// 6.1, 8.2) score: see [`crate::obstacle`], section "Which speeds".
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Speeds {
    /// Measured on board by the wheel encoders over each step (the default:
    /// what a real robot can compute, and what its wheels really did).
    #[default]
    Measured,
    /// Commanded by the controller (the thesis' text leaves the choice
    /// open; with this choice a controller can score by vibrating in place).
    Commanded,
}

/// Settings shared by the metrics. Every field has the thesis' value as its
/// default, so a configuration file only names what it changes.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct MetricConfig {
    /// `v_max`, m/s: the speed a normalised wheel speed of 1 stands for
    /// (section 5.4.1: 0.25 m/s). With `control_step` it sets `D_max`, the
    /// normalisation of the flocking movement factors (equations 9.1, 9.4,
    /// 9.11).
    pub max_speed: f64,
    /// Duration of one control step, seconds (section 4.1: 32 ms).
    pub control_step: f64,
    /// `N_rob`, the number of robots in the flock (4 in chapter 9). A local
    /// compactness factor averages over the `N_rob - 1` flockmates, seen or
    /// not (section 9.1.1).
    pub flock_size: usize,
    /// Equation 9.6 weights and `s` of the first flocking iteration, for
    /// (movement, compactness, avoidance); section 9.2 uses {0.25, 0.5,
    /// 0.25} and also tried {1/3, 1/3, 1/3} and {0.1, 0.8, 0.1}.
    pub flocking_1: Aggregation,
    /// Equation 9.6 weights and `s` of the second flocking iteration, for
    /// (movement, alignment, compactness); section 9.3.3 uses {0.4, 0.5,
    /// 0.1}.
    pub flocking_2: Aggregation,
    /// Which wheel speeds `v_l`, `v_r` the obstacle-avoidance metrics score:
    /// `measured` (default) or `commanded`.
    pub speeds: Speeds,
    /// How the obstacle-avoidance metrics (equations 4.1, 6.1, 8.1) combine
    /// their factors over an evaluation: `per-step-product` (default,
    /// section 4.1's text) or `product-of-averages` (equations 4.2-4.4 as
    /// written); see [`crate::obstacle`], "Averaging". The flocking metrics
    /// ignore it.
    pub combination: Combination,
}

impl Default for MetricConfig {
    fn default() -> Self {
        Self {
            max_speed: 0.25,
            control_step: 0.032,
            flock_size: 4,
            flocking_1: Aggregation::FLOCKING_1,
            flocking_2: Aggregation::FLOCKING_2,
            speeds: Speeds::Measured,
            combination: Combination::PerStepProduct,
        }
    }
}

impl MetricConfig {
    /// `v_max * dt`: the farthest a robot can travel in one control step,
    /// metres.
    pub fn step_distance(&self) -> f64 {
        self.max_speed * self.control_step
    }

    /// Where the obstacle-avoidance metrics take their wheel speeds from.
    pub fn speed_source(&self) -> SpeedSource {
        match self.speeds {
            Speeds::Commanded => SpeedSource::Commanded,
            Speeds::Measured => SpeedSource::Measured { step_distance: self.step_distance() },
        }
    }

    /// `N_rob - 1`: how many flockmates each robot has.
    pub fn flockmates(&self) -> usize {
        self.flock_size.saturating_sub(1)
    }

    /// Checks every field; the error names the first bad one and its value.
    pub fn validate(&self) -> Result<(), MetricError> {
        for (field, value) in [("max_speed", self.max_speed), ("control_step", self.control_step)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(MetricError::NotPositive { field, value });
            }
        }
        if self.flock_size == 0 {
            return Err(MetricError::EmptyFlock);
        }
        self.flocking_1.validate("flocking_1")?;
        self.flocking_2.validate("flocking_2")
    }
}
