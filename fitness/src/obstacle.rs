//! The obstacle-avoidance performance metrics: equation 4.1 (Floreano and
//! Mondada's three factors, factors 4.2-4.4), its variant that penalises
//! going backwards (equation 6.1 replacing 4.2), and the two-factor metric of
//! equation 8.1.
//!
//! # Averaging: per-step product by default, product of averages as an option
//!
//! Equations 4.2-4.4 are written as time averages of each factor, which read
//! alone would make equation 4.1 a product of averages. The text right after
//! them settles it the other way: "Each factor is calculated at each time
//! step and then the product is averaged for the total number of time steps
//! in the evaluation period" (section 4.1), and explains why ("the robot
//! getting stuck is much more heavily penalized than a single instantaneous
//! collision"). So the default ([`Combination::PerStepProduct`]) is
//!
//! ```text
//! f = 1/N_e * sum_k V_k * (1 - sqrt(T_k)) * (1 - i_max,k)
//! V_k = |v_l,k + v_r,k| / 2      T_k = |v_l,k - v_r,k| / 2
//! ```
//!
//! The same reading is used for equations 6.1 and 8.1, which the thesis
//! presents as changes to one factor of this metric (8.1 is also the per-step
//! reward of the Q-learning comparison, section 8.2.2, which only makes sense
//! per step). The factor averages of equations 4.2-4.4 are still available
//! from [`ObstacleAvoidance::factors`], for reporting.
//!
//! The equations' literal reading, [`Combination::ProductOfAverages`]
//! (`combination = "product-of-averages"` in [`crate::MetricConfig`]), is
//! the product of the averaged factors, `f = f_v * (1 - sqrt(f_t)) * (1 -
//! f_i)` with `f_v`, `f_t`, `f_i` of equations 4.2-4.4 (or 6.1, 8.2-8.3).
//! The two differ in two ways. The square root of the turn factor is taken
//! after averaging, so a robot that turns sharply for a few steps pays more
//! (turning fully for 5 % of the time costs `sqrt(0.05)` = 22 % instead of
//! 5 %), while going back and forth in a straight line costs nothing under
//! either; and speed, turn and proximity no longer meet step by step, so
//! being fast away from obstacles does not make up for being slow near
//! them. Over a single step the two are the same number, so a Q-learner's
//! per-step reward ([`ObstacleAvoidance::reward`]) is one reading or the
//! other alike.
//!
//! # Which speeds
//!
//! `v_l,k`, `v_r,k` are "the normalized speeds of the left and right wheels
//! at time step k" (section 4.1). The text leaves open whether these are the
//! speeds the controller commanded or the speeds the wheels had, so both are
//! available ([`SpeedSource`], `speeds` in [`crate::MetricConfig`]):
//!
//! * **measured** (the default): the speeds the robot measures on board, as
//!   a real Khepera III computes its fitness: each wheel's encoder travel
//!   over the last control step (`SensorReading::wheel_travel`, the step
//!   that ended when the reading was taken) divided by the farthest a wheel
//!   can travel in a step (`v_max * dt`, 0.25 m/s x 32 ms). With motor
//!   dynamics (`arena::motor`) a controller that alternates full forward and
//!   full backward commands hardly moves its wheels, and scores so.
//! * **commanded**: the speeds the controller commanded at step k,
//!   normalised to [-1, 1]. This scores the controller's decision whatever
//!   the wheels did, and rewards a controller that vibrates in place: kept
//!   for comparison with results obtained that way.
//!
//! Either way the speeds are clamped to [-1, 1]. A robot pushing against a
//! wall turns its wheels (the encoders count them) but its proximity factor
//! is near 0.

use protocol::{IR_SENSORS, SensorReading};
use serde::{Deserialize, Serialize};

use crate::LocalMetric;

/// Equation 4.4's `i_max,k`: the activation of the most active proximity
/// sensor, clamped to [0, 1] (NaN counts as 0). Also used by the flocking
/// collision-avoidance factors (equations 9.3 and 9.5).
pub fn max_proximity(ir: &[f64; IR_SENSORS]) -> f64 {
    // `f64::max` returns the other argument where one is NaN: NaN readings
    // are skipped without a test of their own.
    ir.iter().copied().fold(0.0, f64::max).clamp(0.0, 1.0)
}

/// Where the per-step wheel speeds `v_l,k`, `v_r,k` come from (see the
/// module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpeedSource {
    /// The controller's commands.
    Commanded,
    /// The encoders' travel over the last step divided by `step_distance`,
    /// the farthest a wheel travels in one step at full speed, metres.
    Measured { step_distance: f64 },
}

impl SpeedSource {
    /// The normalised (left, right) speeds of one step, clamped to [-1, 1].
    pub fn speeds(self, reading: &SensorReading, command_left: f64, command_right: f64) -> (f64, f64) {
        match self {
            SpeedSource::Commanded => (clamp_speed(command_left), clamp_speed(command_right)),
            SpeedSource::Measured { step_distance } => (
                clamp_speed(reading.wheel_travel[0] / step_distance),
                clamp_speed(reading.wheel_travel[1] / step_distance),
            ),
        }
    }
}

/// How the speed factor treats the direction of motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpeedFactor {
    /// Equation 4.2 (and 8.2): `|v_l + v_r| / 2`; going backwards scores
    /// like going forwards.
    Absolute,
    /// Equation 6.1: `max(v_l + v_r, 0) / 2`; going backwards scores 0.
    ForwardOnly,
}

impl SpeedFactor {
    /// The per-step speed factor for clamped speeds.
    fn of(self, left: f64, right: f64) -> f64 {
        match self {
            SpeedFactor::Absolute => (left + right).abs() / 2.0,
            SpeedFactor::ForwardOnly => (left + right).max(0.0) / 2.0,
        }
    }
}

/// How the per-step factors of equation 4.1 (or 6.1, 8.1) make one fitness
/// over an evaluation (see the module documentation, "Averaging").
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Combination {
    /// The mean over the steps of each step's product of factors (the
    /// default: section 4.1's text, "the product is averaged").
    #[default]
    PerStepProduct,
    /// The product of the factors' time averages (equations 4.2-4.4 as
    /// written, multiplied by equation 4.1).
    ProductOfAverages,
}

/// Time averages of the three factors of equation 4.1 over the steps seen so
/// far (equations 4.2-4.4, or 6.1 for the speed factor), for reporting.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ObstacleFactors {
    /// `f_v`, the mean speed factor.
    pub speed: f64,
    /// `f_t`, the mean turn factor.
    pub turn: f64,
    /// `f_i`, the mean maximum proximity.
    pub proximity: f64,
}

/// An obstacle-avoidance metric: equation 4.1, 6.1 or 8.1 depending on its
/// configuration (see the module documentation for the averaging).
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleAvoidance {
    /// Speed factor used: equation 4.2 or 6.1.
    pub speed_factor: SpeedFactor,
    /// Whether the `(1 - sqrt(f_t))` turn factor is applied: true for 4.1 and
    /// 6.1, false for 8.1 (which removed it "to avoid penalizing turning").
    pub turn_factor: bool,
    /// Commanded or measured wheel speeds.
    pub speeds: SpeedSource,
    /// Per-step product (the default) or product of averages.
    pub combination: Combination,
    steps: u64,
    /// Sum of the per-step products.
    product_sum: f64,
    /// Sums of each factor, for [`Self::factors`].
    speed_sum: f64,
    turn_sum: f64,
    proximity_sum: f64,
}

impl ObstacleAvoidance {
    fn with(speed_factor: SpeedFactor, turn_factor: bool, speeds: SpeedSource) -> Self {
        Self {
            speed_factor,
            turn_factor,
            speeds,
            combination: Combination::PerStepProduct,
            steps: 0,
            product_sum: 0.0,
            speed_sum: 0.0,
            turn_sum: 0.0,
            proximity_sum: 0.0,
        }
    }

    /// Equation 4.1 (section 4.1).
    pub fn floreano_mondada(speeds: SpeedSource) -> Self {
        Self::with(SpeedFactor::Absolute, true, speeds)
    }

    /// Equation 4.1 with the speed factor of equation 6.1 (section 6.1).
    pub fn forward_only(speeds: SpeedSource) -> Self {
        Self::with(SpeedFactor::ForwardOnly, true, speeds)
    }

    /// Equation 8.1: `f = f_v * (1 - f_i)`, speed factor 8.2 (section 8.2).
    pub fn two_factor(speeds: SpeedSource) -> Self {
        Self::with(SpeedFactor::Absolute, false, speeds)
    }

    /// The same metric with its factors combined by `combination`.
    pub fn combined(self, combination: Combination) -> Self {
        Self { combination, ..self }
    }

    /// Number of steps observed (N_e so far).
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The averaged factors (equations 4.2-4.4 / 6.1); all 0 before the first
    /// step.
    pub fn factors(&self) -> ObstacleFactors {
        if self.steps == 0 {
            return ObstacleFactors::default();
        }
        let n = self.steps as f64;
        ObstacleFactors { speed: self.speed_sum / n, turn: self.turn_sum / n, proximity: self.proximity_sum / n }
    }

    /// The per-step value of this metric as a reward (section 8.2.2: "The
    /// reward signal used at each time step is the same as the fitness
    /// function [...] given by Equation 8.1"): the reward of the action
    /// taken over the step that ended when `reading` was taken. Its speeds
    /// are that step's, the encoders' travel in `reading` (measured) or the
    /// action's commanded speeds `previous_left`, `previous_right`
    /// (commanded); its proximity is the reading's, where the action led.
    /// The metric's own state is not touched.
    pub fn reward(&self, reading: &SensorReading, previous_left: f64, previous_right: f64) -> f64 {
        let (left, right) = self.speeds.speeds(reading, previous_left, previous_right);
        self.step_value(left, right, max_proximity(&reading.ir)).0.clamp(0.0, 1.0)
    }

    /// The per-step fitness for one (already clamped) command and proximity,
    /// with the step's speed, turn and proximity factors.
    fn step_value(&self, left: f64, right: f64, i_max: f64) -> (f64, f64, f64, f64) {
        let v = self.speed_factor.of(left, right);
        let t = (left - right).abs() / 2.0;
        (self.product(v, t, i_max), v, t, i_max)
    }

    /// Equation 4.1 (or 6.1, 8.1) of a speed, turn and proximity factor:
    /// one step's, or the averages of equations 4.2-4.4.
    fn product(&self, speed: f64, turn: f64, proximity: f64) -> f64 {
        let turn = if self.turn_factor { 1.0 - turn.sqrt() } else { 1.0 };
        speed * turn * (1.0 - proximity)
    }
}

fn clamp_speed(v: f64) -> f64 {
    if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) }
}

impl LocalMetric for ObstacleAvoidance {
    fn observe(&mut self, reading: &SensorReading, command_left: f64, command_right: f64) {
        let (left, right) = self.speeds.speeds(reading, command_left, command_right);
        let (f, v, t, i) = self.step_value(left, right, max_proximity(&reading.ir));
        self.steps += 1;
        self.product_sum += f;
        self.speed_sum += v;
        self.turn_sum += t;
        self.proximity_sum += i;
    }

    /// The mean per-step product, or the product of the mean factors
    /// ([`Combination`]), in [0, 1]; 0 before the first step.
    fn value(&self) -> f64 {
        if self.steps == 0 {
            return 0.0;
        }
        let f = match self.combination {
            Combination::PerStepProduct => self.product_sum / self.steps as f64,
            Combination::ProductOfAverages => {
                let ObstacleFactors { speed, turn, proximity } = self.factors();
                self.product(speed, turn, proximity)
            }
        };
        f.clamp(0.0, 1.0)
    }

    fn reset(&mut self) {
        *self = Self::with(self.speed_factor, self.turn_factor, self.speeds).combined(self.combination);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(ir: [f64; IR_SENSORS]) -> SensorReading {
        SensorReading { ir, ..Default::default() }
    }

    /// Runs `metric` over `steps` identical steps.
    fn run(mut metric: ObstacleAvoidance, steps: usize, ir: [f64; IR_SENSORS], left: f64, right: f64) -> f64 {
        let r = reading(ir);
        for _ in 0..steps {
            metric.observe(&r, left, right);
        }
        metric.value()
    }

    const CLEAR: [f64; IR_SENSORS] = [0.0; IR_SENSORS];
    const C: SpeedSource = SpeedSource::Commanded;
    /// Full speed over a 32 ms step at 0.25 m/s.
    const FULL: f64 = 0.25 * 0.032;
    const M: SpeedSource = SpeedSource::Measured { step_distance: FULL };

    #[test]
    fn reward_is_the_per_step_value_of_the_previous_action() {
        let m = ObstacleAvoidance::two_factor(M);
        // Half a full step travelled by both wheels, nearest obstacle at 0.4:
        // 0.5 x (1 - 0.4) = 0.3, whatever the previous command says.
        let mut r = reading([0.0, 0.4, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        r.wheel_travel = [FULL / 2.0, FULL / 2.0];
        assert!((m.reward(&r, 1.0, 1.0) - 0.3).abs() < 1e-12);
        // Commanded: the previous command's speeds, here a turn on the spot
        // (no turn factor in eq 8.1: only the speed factor, 0).
        let c = ObstacleAvoidance::two_factor(C);
        assert_eq!(c.reward(&r, 1.0, -1.0), 0.0);
        assert!((c.reward(&r, 1.0, 0.5) - 0.75 * 0.6).abs() < 1e-12);
        // The mean of the per-step rewards is the metric's value.
        let mut acc = ObstacleAvoidance::two_factor(C);
        acc.observe(&r, 1.0, 0.5);
        assert!((acc.value() - c.reward(&r, 1.0, 0.5)).abs() < 1e-12);
    }

    #[test]
    fn measured_speeds_come_from_the_encoders_not_the_command() {
        // The wheels travelled half a full step forward, whatever was
        // commanded: the speed factor is 0.5.
        let mut r = reading(CLEAR);
        r.wheel_travel = [0.5 * FULL, 0.5 * FULL];
        let mut m = ObstacleAvoidance::floreano_mondada(M);
        m.observe(&r, -1.0, 1.0);
        assert_eq!(m.value(), 0.5);
        // Wheels that did not move score 0, even with full-speed commands:
        // the vibrate-in-place exploit of commanded speeds.
        let mut m = ObstacleAvoidance::floreano_mondada(M);
        let mut c = ObstacleAvoidance::floreano_mondada(C);
        let still = reading(CLEAR);
        for k in 0..10 {
            let v = if k % 2 == 0 { 1.0 } else { -1.0 };
            m.observe(&still, v, v);
            c.observe(&still, v, v);
        }
        assert_eq!(m.value(), 0.0);
        assert_eq!(c.value(), 1.0);
        // A turn in place measured by the encoders: V = 0, T = 1.
        r.wheel_travel = [-FULL, FULL];
        let mut m = ObstacleAvoidance::two_factor(M);
        m.observe(&r, 1.0, 1.0);
        assert_eq!(m.value(), 0.0);
        // Travel beyond full speed (motor noise) counts as full speed.
        r.wheel_travel = [1.05 * FULL, 1.05 * FULL];
        let mut m = ObstacleAvoidance::forward_only(M);
        m.observe(&r, 0.0, 0.0);
        assert_eq!(m.value(), 1.0);
    }

    #[test]
    fn max_proximity_is_most_active_sensor() {
        assert_eq!(max_proximity(&[0.1, 0.7, 0.2, 0.0, 0.0, 0.0, 0.3, 0.0, 0.69]), 0.7);
        assert_eq!(max_proximity(&CLEAR), 0.0);
        assert_eq!(max_proximity(&[f64::NAN, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.2);
    }

    #[test]
    fn straight_full_speed_in_the_open_scores_one() {
        assert_eq!(run(ObstacleAvoidance::floreano_mondada(C), 100, CLEAR, 1.0, 1.0), 1.0);
        assert_eq!(run(ObstacleAvoidance::forward_only(C), 100, CLEAR, 1.0, 1.0), 1.0);
        assert_eq!(run(ObstacleAvoidance::two_factor(C), 100, CLEAR, 1.0, 1.0), 1.0);
    }

    #[test]
    fn spinning_in_place_scores_zero() {
        for m in [
            ObstacleAvoidance::floreano_mondada(C),
            ObstacleAvoidance::forward_only(C),
            ObstacleAvoidance::two_factor(C),
        ] {
            assert_eq!(run(m.clone(), 50, CLEAR, 1.0, -1.0), 0.0);
            assert_eq!(run(m, 50, CLEAR, -0.3, 0.3), 0.0);
        }
    }

    #[test]
    fn backwards_is_free_in_4_1_and_worthless_in_6_1() {
        assert_eq!(run(ObstacleAvoidance::floreano_mondada(C), 50, CLEAR, -1.0, -1.0), 1.0);
        assert_eq!(run(ObstacleAvoidance::two_factor(C), 50, CLEAR, -1.0, -1.0), 1.0);
        assert_eq!(run(ObstacleAvoidance::forward_only(C), 50, CLEAR, -1.0, -1.0), 0.0);
        // Half forward, half backward: 4.1 gives 1, 6.1 gives 1/2.
        let mut m41 = ObstacleAvoidance::floreano_mondada(C);
        let mut m61 = ObstacleAvoidance::forward_only(C);
        let r = reading(CLEAR);
        for k in 0..40 {
            let v = if k % 2 == 0 { 1.0 } else { -1.0 };
            m41.observe(&r, v, v);
            m61.observe(&r, v, v);
        }
        assert_eq!(m41.value(), 1.0);
        assert_eq!(m61.value(), 0.5);
    }

    #[test]
    fn always_touching_scores_zero() {
        let mut touching = CLEAR;
        touching[3] = 1.0;
        for m in [
            ObstacleAvoidance::floreano_mondada(C),
            ObstacleAvoidance::forward_only(C),
            ObstacleAvoidance::two_factor(C),
        ] {
            assert_eq!(run(m, 30, touching, 1.0, 1.0), 0.0);
        }
    }

    #[test]
    fn partial_values_by_hand() {
        // Half speed straight: V = 0.5, T = 0.
        assert_eq!(run(ObstacleAvoidance::floreano_mondada(C), 10, CLEAR, 0.5, 0.5), 0.5);
        // One wheel full, the other stopped: V = T = 0.5, f = 0.5 (1 - sqrt 0.5).
        let f = run(ObstacleAvoidance::floreano_mondada(C), 10, CLEAR, 1.0, 0.0);
        assert!((f - 0.5 * (1.0 - 0.5f64.sqrt())).abs() < 1e-12, "{f}");
        // Eq 8.1 does not penalise the turn: f = V = 0.5.
        assert_eq!(run(ObstacleAvoidance::two_factor(C), 10, CLEAR, 1.0, 0.0), 0.5);
        // Straight at full speed with the nearest obstacle at proximity 0.25.
        let mut near = CLEAR;
        near[8] = 0.25;
        near[0] = 0.1;
        assert_eq!(run(ObstacleAvoidance::floreano_mondada(C), 10, near, 1.0, 1.0), 0.75);
        // Commands beyond the normalised range count as full speed.
        assert_eq!(run(ObstacleAvoidance::floreano_mondada(C), 10, CLEAR, 3.0, 7.0), 1.0);
    }

    #[test]
    fn product_is_averaged_per_step() {
        // Half the time full speed in the open (per-step fitness 1), half the
        // time stopped against a wall (0). Per-step product averaged: 1/2.
        // The product of the averaged factors would be 0.5 * 1 * 0.5 = 0.25.
        let mut m = ObstacleAvoidance::floreano_mondada(C);
        let mut wall = CLEAR;
        wall[4] = 1.0;
        for _ in 0..20 {
            m.observe(&reading(CLEAR), 1.0, 1.0);
            m.observe(&reading(wall), 0.0, 0.0);
        }
        assert_eq!(m.value(), 0.5);
        assert_eq!(m.factors(), ObstacleFactors { speed: 0.5, turn: 0.0, proximity: 0.5 });
        // The same steps under the equations' literal reading: 0.25.
        let mut a = ObstacleAvoidance::floreano_mondada(C).combined(Combination::ProductOfAverages);
        for _ in 0..20 {
            a.observe(&reading(CLEAR), 1.0, 1.0);
            a.observe(&reading(wall), 0.0, 0.0);
        }
        assert_eq!(a.value(), 0.25);
        assert_eq!(a.factors(), m.factors());
    }

    /// Feeds `steps` (command, proximity of the nearest obstacle) to a fresh
    /// eq 4.1 combined both ways: (per-step product, product of averages).
    fn both_ways(steps: &[((f64, f64), f64)]) -> (f64, f64) {
        let mut per_step = ObstacleAvoidance::floreano_mondada(C);
        let mut averages = ObstacleAvoidance::floreano_mondada(C).combined(Combination::ProductOfAverages);
        for &((left, right), near) in steps {
            let mut ir = CLEAR;
            ir[0] = near;
            per_step.observe(&reading(ir), left, right);
            averages.observe(&reading(ir), left, right);
        }
        (per_step.value(), averages.value())
    }

    #[test]
    fn product_of_averages_costs_turning_more_than_reversing() {
        // A forward-only robot in the open: 95 steps straight at full speed,
        // then 5 steps pivoting on one wheel (V = T = 0.5). Per step:
        // (95 + 5 x 0.5 (1 - sqrt 0.5)) / 100. Averaged factors: f_v =
        // 0.975, f_t = 0.025, f = 0.975 (1 - sqrt 0.025).
        let mut turning = vec![((1.0, 1.0), 0.0); 95];
        turning.extend([((1.0, 0.0), 0.0); 5]);
        let (per_step, averages) = both_ways(&turning);
        assert!((per_step - (95.0 + 5.0 * 0.5 * (1.0 - 0.5f64.sqrt())) / 100.0).abs() < 1e-12, "{per_step}");
        assert!((averages - 0.975 * (1.0 - 0.025f64.sqrt())).abs() < 1e-12, "{averages}");
        assert!(per_step - averages > 0.13, "{per_step} {averages}");
        // A recurrent robot that reverses instead: 95 steps forward, 2
        // stopped, 3 backward. No turn and no obstacle: both readings are
        // the mean speed, 0.98.
        let mut reversing = vec![((1.0, 1.0), 0.0); 95];
        reversing.extend([((0.0, 0.0), 0.0); 2]);
        reversing.extend([((-1.0, -1.0), 0.0); 3]);
        let (per_step, averages) = both_ways(&reversing);
        assert!((per_step - 0.98).abs() < 1e-12 && (averages - 0.98).abs() < 1e-12, "{per_step} {averages}");
        // Slowing down near obstacles: half the steps at full speed in the
        // open, half at 0.2 with an obstacle at proximity 0.5. Per step:
        // (1 + 0.2 x 0.5) / 2 = 0.55; averaged: 0.6 x (1 - 0.25) = 0.45.
        let slowing: Vec<_> = (0..40).map(|k| if k % 2 == 0 { ((1.0, 1.0), 0.0) } else { ((0.2, 0.2), 0.5) }).collect();
        let (per_step, averages) = both_ways(&slowing);
        assert!((per_step - 0.55).abs() < 1e-12 && (averages - 0.45).abs() < 1e-12, "{per_step} {averages}");
    }

    #[test]
    fn one_step_is_the_same_number_either_way() {
        let mut r = reading([0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.7]);
        r.wheel_travel = [0.9 * FULL, 0.2 * FULL];
        for m in [
            ObstacleAvoidance::floreano_mondada(M),
            ObstacleAvoidance::forward_only(M),
            ObstacleAvoidance::two_factor(M),
        ] {
            let mut per_step = m.clone();
            let mut averages = m.clone().combined(Combination::ProductOfAverages);
            per_step.observe(&r, 0.0, 0.0);
            averages.observe(&r, 0.0, 0.0);
            assert!(per_step.value() > 0.0);
            assert!((per_step.value() - averages.value()).abs() < 1e-15);
            // A Q-learner's reward is that one-step value.
            assert!((averages.reward(&r, 0.0, 0.0) - averages.value()).abs() < 1e-15);
        }
    }

    #[test]
    fn reset_forgets_the_trace() {
        let mut m = ObstacleAvoidance::forward_only(C);
        m.observe(&reading(CLEAR), 1.0, 1.0);
        assert_eq!(m.value(), 1.0);
        m.reset();
        assert_eq!(m.value(), 0.0);
        assert_eq!(m.steps(), 0);
        m.observe(&reading(CLEAR), 0.5, 0.5);
        assert_eq!(m.value(), 0.5);
        assert_eq!(m.speed_factor, SpeedFactor::ForwardOnly);
        // The combination survives a reset.
        let mut a = ObstacleAvoidance::floreano_mondada(C).combined(Combination::ProductOfAverages);
        a.observe(&reading(CLEAR), 1.0, 1.0);
        a.reset();
        assert_eq!(a.combination, Combination::ProductOfAverages);
    }
}
