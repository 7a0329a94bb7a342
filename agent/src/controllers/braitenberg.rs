//! The learnable linear (Braitenberg) controllers of chapter 7: brait2a
//! (equation 7.1), brait2b (7.2), brait10 (7.3) and brait20 (7.4, repeated
//! as 8.4).
//!
//! A linear controller's output is not bounded, so the speeds are clamped to
//! [-1, 1]: the real wheels saturate (the thesis notes for brait2b that "the
//! actual robot speed will saturate when there are no obstacles around",
//! section 7.2).

use protocol::SensorReading;

use super::ir_groups::{quadrant_sensors, side_sensors};
use super::neuron::weighted_sum;
use super::{Controller, WheelSpeeds};

/// Equation 7.1: `v_l = 1 + w0 * i_r`, `v_r = 1 + w1 * i_l`, with the side
/// virtual sensors of figure 7.1 and a bias speed fixed at the maximum.
#[derive(Clone, Debug, PartialEq)]
pub struct Brait2a {
    /// `[w0, w1]`: the weight of the right virtual sensor on the left wheel,
    /// and of the left virtual sensor on the right wheel.
    pub weights: [f64; 2],
}

impl Brait2a {
    /// Number of parameters (table 7.1).
    pub const PARAMS: usize = 2;

    pub fn new(weights: [f64; 2]) -> Self {
        Self { weights }
    }
}

impl Controller for Brait2a {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let [i_l, i_r] = side_sensors(&reading.ir);
        let [w0, w1] = self.weights;
        WheelSpeeds::new(1.0 + w0 * i_r, 1.0 + w1 * i_l).clamped()
    }
}

/// Equation 7.2: `v_l = w0 + w1 * i_r`, `v_r = w0 + w1 * i_l`: one shared
/// bias speed and one shared crossed sensor weight (figure 7.3).
#[derive(Clone, Debug, PartialEq)]
pub struct Brait2b {
    /// `[w0, w1]`: the bias speed of both wheels, and the weight of the
    /// opposite virtual sensor on each wheel.
    pub weights: [f64; 2],
}

impl Brait2b {
    /// Number of parameters (table 7.1).
    pub const PARAMS: usize = 2;

    pub fn new(weights: [f64; 2]) -> Self {
        Self { weights }
    }
}

impl Controller for Brait2b {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let [i_l, i_r] = side_sensors(&reading.ir);
        let [w0, w1] = self.weights;
        WheelSpeeds::new(w0 + w1 * i_r, w0 + w1 * i_l).clamped()
    }
}

/// Equation 7.3: `v_l = w0 + sum_k iv_k * w_k`, `v_r = w5 + sum_k iv_k *
/// w_(k+5)`, k = 1..4, over the four virtual sensors of figure 7.4 in the
/// order front-left, front-right, back-left, back-right.
///
/// (The thesis' text names the parameters `w0..w10`, but the equation and
/// table 7.1 use ten, `w0..w9`.)
#[derive(Clone, Debug, PartialEq)]
pub struct Brait10 {
    /// `[w0..w9]`: left bias, four left weights, right bias, four right
    /// weights.
    pub weights: [f64; 10],
}

impl Brait10 {
    /// Number of parameters (table 7.1).
    pub const PARAMS: usize = 10;

    pub fn new(weights: [f64; 10]) -> Self {
        Self { weights }
    }
}

impl Controller for Brait10 {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let iv = quadrant_sensors(&reading.ir);
        let w = &self.weights;
        WheelSpeeds::new(weighted_sum(w[0], &w[1..5], &iv), weighted_sum(w[5], &w[6..10], &iv)).clamped()
    }
}

/// Equations 7.4 and 8.4: `v_l = w0 + sum_k i_k * w_k`, `v_r = w10 + sum_k
/// i_k * w_(k+10)`, k = 1..9, over every IR sensor (i_1..i_9 being ds0..ds8).
#[derive(Clone, Debug, PartialEq)]
pub struct Brait20 {
    /// `[w0..w19]`: left bias, nine left weights, right bias, nine right
    /// weights.
    pub weights: [f64; 20],
}

impl Brait20 {
    /// Number of parameters (table 7.1).
    pub const PARAMS: usize = 20;

    pub fn new(weights: [f64; 20]) -> Self {
        Self { weights }
    }

    /// The unclamped linear outputs for the given sensor values. Shared with
    /// the discretised variants of chapter 8, which feed it binary sensors.
    pub(crate) fn linear(&self, ir: &[f64; 9]) -> WheelSpeeds {
        let w = &self.weights;
        WheelSpeeds::new(weighted_sum(w[0], &w[1..10], ir), weighted_sum(w[10], &w[11..20], ir))
    }
}

impl Controller for Brait20 {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        self.linear(&reading.ir).clamped()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn reading(ir: [f64; 9]) -> SensorReading {
        SensorReading { ir, ..Default::default() }
    }

    fn assert_speeds(got: WheelSpeeds, left: f64, right: f64) {
        assert!((got.left - left).abs() < 1e-12 && (got.right - right).abs() < 1e-12, "{got:?} != ({left}, {right})");
    }

    #[test]
    fn brait2a_slows_the_wheel_opposite_to_the_obstacle() {
        let mut c = Brait2a::new([-1.0, -0.5]);
        assert_speeds(c.step(&reading([0.0; 9])), 1.0, 1.0);
        // Right side (ds4, ds5, ds6) = 0.9, 0.6, 0.3: i_r = 0.6, i_l = 0.
        // v_l = 1 - 1 * 0.6 = 0.4, v_r = 1.
        assert_speeds(c.step(&reading([0.0, 0.0, 0.0, 0.0, 0.9, 0.6, 0.3, 0.0, 0.0])), 0.4, 1.0);
        // Left side (ds1, ds2, ds3) = 0.3 each: i_l = 0.3, v_r = 1 - 0.5 * 0.3.
        // The back sensors (ds0, ds7, ds8) are ignored.
        assert_speeds(c.step(&reading([1.0, 0.3, 0.3, 0.3, 0.0, 0.0, 0.0, 1.0, 1.0])), 1.0, 0.85);
        // Saturation: 1 + 4 * 0.6 = 3.4 clamps to 1, 1 - 10 * 0.3 = -2 to -1.
        let mut c = Brait2a::new([4.0, -10.0]);
        assert_speeds(c.step(&reading([0.0, 0.3, 0.3, 0.3, 0.9, 0.6, 0.3, 0.0, 0.0])), 1.0, -1.0);
    }

    #[test]
    fn brait2b_shares_bias_and_weight() {
        let mut c = Brait2b::new([0.8, -2.0]);
        assert_speeds(c.step(&reading([0.0; 9])), 0.8, 0.8);
        // i_l = (0.3 + 0.0 + 0.0) / 3 = 0.1, i_r = (0.0 + 0.0 + 0.6) / 3 = 0.2
        // v_l = 0.8 - 2 * 0.2 = 0.4, v_r = 0.8 - 2 * 0.1 = 0.6
        assert_speeds(c.step(&reading([0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.6, 0.0, 0.0])), 0.4, 0.6);
    }

    #[test]
    fn brait10_uses_paired_quadrants() {
        // left: bias 0.5, front-left 0, front-right -1, back-left 0, back-right 0.25
        // right: bias 0.2, front-left -1, front-right 0, back-left 0.5, back-right 0
        let mut c = Brait10::new([0.5, 0.0, -1.0, 0.0, 0.25, 0.2, -1.0, 0.0, 0.5, 0.0]);
        // ds0..ds8: back-left pair (ds0, ds1) = 0.4, front-left (ds2, ds3) =
        // 0.2, front-right (ds4, ds5) = 0.3, back-right (ds6, ds7) = 0.8; ds8
        // (1.0) is discarded.
        let ir = [0.4, 0.4, 0.0, 0.4, 0.6, 0.0, 0.8, 0.8, 1.0];
        // v_l = 0.5 - 0.3 + 0.25 * 0.8 = 0.4
        // v_r = 0.2 - 0.2 + 0.5 * 0.4 = 0.2
        assert_speeds(c.step(&reading(ir)), 0.4, 0.2);
    }

    #[test]
    fn brait20_weights_every_sensor() {
        let mut w = [0.0; 20];
        w[0] = 0.9; // left bias
        w[1 + 8] = -0.5; // ds8 on the left wheel
        w[1 + 4] = -1.0; // ds4 on the left wheel
        w[10] = -0.1; // right bias
        w[11] = 2.0; // ds0 on the right wheel
        let mut c = Brait20::new(w);
        let mut ir = [0.0; 9];
        ir[8] = 0.2;
        ir[4] = 0.3;
        ir[0] = 0.25;
        // v_l = 0.9 - 0.5 * 0.2 - 0.3 = 0.5, v_r = -0.1 + 0.5 = 0.4
        assert_speeds(c.step(&reading(ir)), 0.5, 0.4);
        // Saturates.
        ir[0] = 1.0;
        assert_speeds(c.step(&reading(ir)), 0.5, 1.0);
    }
}
