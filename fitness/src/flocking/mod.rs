//! The flocking performance metrics of chapter 9: a global and a local
//! metric for each of the two iterations, each aggregating three factors
//! (see [`factors`]) with equation 9.6 / 9.7.
//!
//! | metric | factors, in weight order | default weights |
//! |---|---|---|
//! | [`FlockingGlobal1`] | movement 9.1, compactness 9.2 (fig 9.1), avoidance 9.3 | 0.25, 0.5, 0.25 |
//! | [`FlockingLocal1`] | movement 9.4, compactness (fig 9.1), avoidance 9.5 | 0.25, 0.5, 0.25 |
//! | [`FlockingGlobal2`] | movement 9.1, alignment 9.10, compactness (fig 9.10) | 0.4, 0.5, 0.1 |
//! | [`FlockingLocal2`] | movement 9.11, alignment 9.10, compactness (fig 9.10) | 0.4, 0.5, 0.1 |
//!
//! Global metrics see the true poses of every robot (and, for the first
//! iteration's avoidance factor, the robots' own IR readings); local metrics
//! see only the robot's own [`SensorReading`].

pub mod factors;

use protocol::{Pose, SensorReading};

use crate::aggregation::Aggregation;
use crate::inter_robot::InterRobot;
use crate::{GlobalMetric, LocalMetric, MetricConfig};
use factors::{
    CentroidMovement, FlockAvoidance, GroupMovement, NeighbourAlignment, NeighbourCompactness, OdometryMovement,
    OwnAvoidance, PairAlignment, PairCompactness,
};

/// First iteration, global (section 9.1.1): movement of the centroid (9.1),
/// compactness over all pairs with figure 9.1 (9.2), collision avoidance
/// (9.3, inverted: see [`FlockAvoidance`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FlockingGlobal1 {
    /// Equation 9.6 weights for (movement, compactness, avoidance).
    pub aggregation: Aggregation,
    /// `v_max * dt`, metres: the normalisation of the movement factor.
    pub step_distance: f64,
    movement: CentroidMovement,
    compactness: PairCompactness,
    avoidance: FlockAvoidance,
}

impl FlockingGlobal1 {
    pub fn new(config: &MetricConfig) -> Self {
        Self {
            aggregation: config.flocking_1,
            step_distance: config.step_distance(),
            movement: CentroidMovement::default(),
            compactness: PairCompactness::new(InterRobot::Attraction),
            avoidance: FlockAvoidance::default(),
        }
    }

    /// `[movement, compactness, avoidance]`, each in [0, 1].
    pub fn factors(&self) -> [f64; 3] {
        [self.movement.value(self.step_distance), self.compactness.value(), self.avoidance.value()]
    }
}

impl GlobalMetric for FlockingGlobal1 {
    fn observe(&mut self, true_poses: &[Pose], readings: &[SensorReading]) {
        self.movement.observe(true_poses);
        self.compactness.observe(true_poses);
        self.avoidance.observe(readings);
    }

    /// Equation 9.7 (or 9.6) of the factors; 0 before the first step.
    fn value(&self) -> f64 {
        if self.movement.observations() == 0 { 0.0 } else { self.aggregation.aggregate(self.factors()) }
    }

    fn reset(&mut self) {
        self.movement = CentroidMovement::default();
        self.compactness = PairCompactness::new(InterRobot::Attraction);
        self.avoidance = FlockAvoidance::default();
    }
}

/// First iteration, local (section 9.1.1): the robot's own odometric
/// displacement (9.4), compactness over its measured neighbours with figure
/// 9.1, its own collision avoidance (9.5, inverted: see [`OwnAvoidance`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FlockingLocal1 {
    /// Equation 9.6 weights for (movement, compactness, avoidance).
    pub aggregation: Aggregation,
    /// `v_max * dt`, metres: the normalisation of the movement factor.
    pub step_distance: f64,
    movement: OdometryMovement,
    compactness: NeighbourCompactness,
    avoidance: OwnAvoidance,
}

impl FlockingLocal1 {
    pub fn new(config: &MetricConfig) -> Self {
        Self {
            aggregation: config.flocking_1,
            step_distance: config.step_distance(),
            movement: OdometryMovement::default(),
            compactness: NeighbourCompactness::new(InterRobot::Attraction, config.flockmates()),
            avoidance: OwnAvoidance::default(),
        }
    }

    /// `[movement, compactness, avoidance]`, each in [0, 1].
    pub fn factors(&self) -> [f64; 3] {
        [self.movement.value(self.step_distance), self.compactness.value(), self.avoidance.value()]
    }
}

impl LocalMetric for FlockingLocal1 {
    fn observe(&mut self, reading: &SensorReading, _command_left: f64, _command_right: f64) {
        self.movement.observe(reading);
        self.compactness.observe(reading);
        self.avoidance.observe(reading);
    }

    /// Equation 9.7 (or 9.6) of the factors; 0 before the first step.
    fn value(&self) -> f64 {
        if self.movement.observations() == 0 { 0.0 } else { self.aggregation.aggregate(self.factors()) }
    }

    fn reset(&mut self) {
        self.movement = OdometryMovement::default();
        self.compactness = NeighbourCompactness::new(InterRobot::Attraction, self.compactness.others);
        self.avoidance = OwnAvoidance::default();
    }
}

/// Second iteration, global (section 9.3.3): movement of the centroid (9.1),
/// alignment of the true headings over all pairs (9.10), compactness over all
/// pairs with figure 9.10.
#[derive(Clone, Debug, PartialEq)]
pub struct FlockingGlobal2 {
    /// Equation 9.6 weights for (movement, alignment, compactness).
    pub aggregation: Aggregation,
    /// `v_max * dt`, metres: the normalisation of the movement factor.
    pub step_distance: f64,
    movement: CentroidMovement,
    alignment: PairAlignment,
    compactness: PairCompactness,
}

impl FlockingGlobal2 {
    pub fn new(config: &MetricConfig) -> Self {
        Self {
            aggregation: config.flocking_2,
            step_distance: config.step_distance(),
            movement: CentroidMovement::default(),
            alignment: PairAlignment::default(),
            compactness: PairCompactness::new(InterRobot::Triangular),
        }
    }

    /// `[movement, alignment, compactness]`, each in [0, 1].
    pub fn factors(&self) -> [f64; 3] {
        [self.movement.value(self.step_distance), self.alignment.value(), self.compactness.value()]
    }
}

impl GlobalMetric for FlockingGlobal2 {
    /// The readings are not used: every factor of this metric comes from the
    /// true poses.
    fn observe(&mut self, true_poses: &[Pose], _readings: &[SensorReading]) {
        self.movement.observe(true_poses);
        self.alignment.observe(true_poses);
        self.compactness.observe(true_poses);
    }

    /// Equation 9.7 (or 9.6) of the factors; 0 before the first step.
    fn value(&self) -> f64 {
        if self.movement.observations() == 0 { 0.0 } else { self.aggregation.aggregate(self.factors()) }
    }

    fn reset(&mut self) {
        self.movement = CentroidMovement::default();
        self.alignment = PairAlignment::default();
        self.compactness = PairCompactness::new(InterRobot::Triangular);
    }
}

/// Second iteration, local (section 9.3.3): the group centroid's
/// displacement estimated from odometry and range and bearing (9.11),
/// alignment with the neighbours' estimated relative headings (9.10 over
/// seen neighbours), compactness over measured neighbours with figure 9.10.
#[derive(Clone, Debug, PartialEq)]
pub struct FlockingLocal2 {
    /// Equation 9.6 weights for (movement, alignment, compactness).
    pub aggregation: Aggregation,
    /// `v_max * dt`, metres: the normalisation of the movement factor.
    pub step_distance: f64,
    movement: GroupMovement,
    alignment: NeighbourAlignment,
    compactness: NeighbourCompactness,
}

impl FlockingLocal2 {
    pub fn new(config: &MetricConfig) -> Self {
        Self {
            aggregation: config.flocking_2,
            step_distance: config.step_distance(),
            movement: GroupMovement::default(),
            alignment: NeighbourAlignment::default(),
            compactness: NeighbourCompactness::new(InterRobot::Triangular, config.flockmates()),
        }
    }

    /// `[movement, alignment, compactness]`, each in [0, 1].
    pub fn factors(&self) -> [f64; 3] {
        [self.movement.value(self.step_distance), self.alignment.value(), self.compactness.value()]
    }
}

impl LocalMetric for FlockingLocal2 {
    fn observe(&mut self, reading: &SensorReading, _command_left: f64, _command_right: f64) {
        self.movement.observe(reading);
        self.alignment.observe(reading);
        self.compactness.observe(reading);
    }

    /// Equation 9.7 (or 9.6) of the factors; 0 before the first step.
    fn value(&self) -> f64 {
        if self.movement.observations() == 0 { 0.0 } else { self.aggregation.aggregate(self.factors()) }
    }

    fn reset(&mut self) {
        self.movement = GroupMovement::default();
        self.alignment = NeighbourAlignment::default();
        self.compactness = NeighbourCompactness::new(InterRobot::Triangular, self.compactness.others);
    }
}
