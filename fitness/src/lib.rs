//! Performance metrics of the thesis, as pure functions of what was measured.
//!
//! Every metric is an accumulator fed one control step at a time, so the
//! same code scores a live evaluation and a recorded trace:
//!
//! * [`LocalMetric`]s use only what one robot has: its own
//!   [`SensorReading`] (IR, wheel travel, odometry, range and bearing) and the
//!   wheel speeds it commanded. Obstacle avoidance ([`obstacle`]: equations
//!   4.1, 6.1, 8.1) and the local flocking metrics are local.
//! * [`GlobalMetric`]s use the true poses of all robots, which only the arena
//!   knows: the global flocking metrics ([`flocking`]).
//!
//! [`MetricKind`] names each metric and builds it from a [`MetricConfig`]
//! (thesis defaults). Shared pieces: the aggregation function of equations
//! 9.6 / 9.7 in [`aggregation`], the inter-robot fitness curves of figures
//! 9.1 and 9.10 in [`inter_robot`], `i_max` in [`obstacle::max_proximity`].
//!
//! Every value is in [0, 1], higher is better, and 0 before the first step.

pub mod aggregation;
pub mod config;
pub mod flocking;
pub mod inter_robot;
pub mod kind;
pub mod obstacle;

use protocol::{Pose, SensorReading};
use thiserror::Error;

pub use aggregation::Aggregation;
pub use config::{MetricConfig, Speeds};
pub use flocking::{FlockingGlobal1, FlockingGlobal2, FlockingLocal1, FlockingLocal2};
pub use inter_robot::InterRobot;
pub use kind::{MetricKind, Scope};
pub use obstacle::{Combination, ObstacleAvoidance, SpeedSource};

/// A metric one robot computes on board from its own measurements.
pub trait LocalMetric: Send {
    /// Adds one control step: the reading the controller was given at step k
    /// (with the wheel travel its encoders measured over the step before)
    /// and the normalised wheel speeds (in [-1, 1]) it commanded in answer.
    /// The obstacle-avoidance metrics take the `v_l,k`, `v_r,k` of equations
    /// 4.2, 4.3, 6.1 and 8.2 from one or the other ([`SpeedSource`]).
    /// Out-of-range values are clamped.
    fn observe(&mut self, reading: &SensorReading, command_left: f64, command_right: f64);

    /// The metric over the steps observed so far, in [0, 1].
    fn value(&self) -> f64;

    /// Forgets every step, ready for a new evaluation.
    fn reset(&mut self);
}

/// A metric the arena computes from the ground truth of the whole flock.
pub trait GlobalMetric: Send {
    /// Adds one control step: the true pose of every robot, and the reading
    /// each robot was given at that step (same order). The readings are
    /// there because the first flocking iteration's global collision
    /// avoidance factor (equation 9.3) is, as in the thesis' real-robot
    /// experiments, made of the robots' own proximity measurements; a metric
    /// that does not need them ignores them.
    fn observe(&mut self, true_poses: &[Pose], readings: &[SensorReading]);

    /// The metric over the steps observed so far, in [0, 1].
    fn value(&self) -> f64;

    /// Forgets every step, ready for a new evaluation.
    fn reset(&mut self);
}

/// Why a metric could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MetricError {
    /// The name matches no [`MetricKind`].
    #[error("unknown metric '{name}' (valid: {valid})")]
    UnknownKind { name: String, valid: String },
    /// A global metric was asked for as a local one, or the reverse.
    #[error("metric '{kind}' is {scope}, not {wanted}")]
    WrongScope { kind: MetricKind, scope: Scope, wanted: Scope },
    /// A physical constant of the configuration is not a positive number.
    #[error("metric setting '{field}' must be positive and finite, got {value}")]
    NotPositive { field: &'static str, value: f64 },
    /// The flock has no robot.
    #[error("metric setting 'flock_size' must be at least 1, got 0")]
    EmptyFlock,
    /// An aggregation weight is negative or not finite.
    #[error("aggregation weight {index} of '{field}' must be finite and non-negative, got {value}")]
    BadWeight { field: &'static str, index: usize, value: f64 },
    /// Every aggregation weight is zero.
    #[error("aggregation weights of '{field}' are all zero")]
    ZeroWeights { field: &'static str },
    /// The degree of compensation `s` is not finite.
    #[error("aggregation compensation 's' of '{field}' must be finite, got {value}")]
    BadCompensation { field: &'static str, value: f64 },
}
