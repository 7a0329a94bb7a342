//! The neural-network obstacle avoiders: ann20 (equation 7.6), a two-unit
//! feed-forward network, and ann24 (equations 4.5 and 7.7), the same network
//! with recurrent and lateral connections, the thesis' default controller.
//!
//! Unit outputs are sigmoids in (0, 1), mapped to speeds in (-1, 1) by
//! [`sigmoid_to_speed`] (see there for why).

use protocol::SensorReading;

use super::neuron::{neuron, sigmoid, sigmoid_to_speed, weighted_sum};
use super::{Controller, WheelSpeeds};

/// Equation 7.6: `v_l = s(w0 + sum_k i_k * w_k)`, `v_r = s(w10 + sum_k i_k *
/// w_(k+10))`, k = 1..9 over ds0..ds8.
#[derive(Clone, Debug, PartialEq)]
pub struct Ann20 {
    /// `[w0..w19]`: left bias, nine left weights, right bias, nine right
    /// weights.
    pub weights: [f64; 20],
}

impl Ann20 {
    /// Number of parameters (table 7.1).
    pub const PARAMS: usize = 20;

    pub fn new(weights: [f64; 20]) -> Self {
        Self { weights }
    }
}

impl Controller for Ann20 {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let w = &self.weights;
        let ir = &reading.ir;
        let left = sigmoid_to_speed(neuron(w[0], &w[1..10], ir));
        let right = sigmoid_to_speed(neuron(w[10], &w[11..20], ir));
        WheelSpeeds::new(left, right).clamped()
    }
}

/// Equations 4.5 and 7.7:
///
/// ```text
/// v_l,t = s(w0  + sum_k i_k * w_k      + w10 * v_l,t-1 + w11 * v_r,t-1)
/// v_r,t = s(w12 + sum_k i_k * w_(k+12) + w22 * v_l,t-1 + w23 * v_r,t-1)
/// ```
///
/// The recurrent and lateral inputs are the previous step's wheel speeds
/// `v_t-1`, the quantities the equations name, i.e. after the map to
/// [-1, 1]. [`Controller::reset`] sets them to 0 (wheels at rest), the state
/// of a robot before its first step.
#[derive(Clone, Debug, PartialEq)]
pub struct Ann24 {
    /// `[w0..w23]`: per unit, a bias, nine sensor weights, then the weights
    /// of the previous left and right speeds.
    pub weights: [f64; 24],
    /// The speeds output at the previous step, `[v_l,t-1, v_r,t-1]`.
    previous: [f64; 2],
}

impl Ann24 {
    /// Number of parameters (section 4.3, table 7.1).
    pub const PARAMS: usize = 24;

    pub fn new(weights: [f64; 24]) -> Self {
        Self { weights, previous: [0.0; 2] }
    }

    /// The recurrent state: the speeds output at the previous step.
    pub fn previous(&self) -> WheelSpeeds {
        WheelSpeeds::new(self.previous[0], self.previous[1])
    }
}

impl Controller for Ann24 {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {
        self.previous = [0.0; 2];
    }

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let w = &self.weights;
        let ir = &reading.ir;
        let p = &self.previous;
        let unit = |base: usize| {
            let net =
                weighted_sum(w[base], &w[base + 1..base + 10], ir) + weighted_sum(0.0, &w[base + 10..base + 12], p);
            sigmoid_to_speed(sigmoid(net))
        };
        let speeds = WheelSpeeds::new(unit(0), unit(12)).clamped();
        self.previous = [speeds.left, speeds.right];
        speeds
    }
}

#[cfg(test)]
mod tests {
    use super::super::braitenberg::tests::reading;
    use super::*;

    /// Inverse of `2 s(x) - 1`: the net input that gives speed `v`.
    fn net_for(v: f64) -> f64 {
        // v = 2 / (1 + e^-x) - 1  =>  x = ln((1 + v) / (1 - v))
        ((1.0 + v) / (1.0 - v)).ln()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn ann20_zero_weights_stop_the_robot() {
        let mut c = Ann20::new([0.0; 20]);
        assert_eq!(c.step(&reading([0.7; 9])), WheelSpeeds::new(0.0, 0.0));
    }

    #[test]
    fn ann20_known_weights() {
        let mut w = [0.0; 20];
        w[0] = 3f64.ln(); // left bias: s(ln 3) = 3/4 -> speed 1/2
        w[10] = 0.0; // right bias
        w[11 + 2] = 3f64.ln() * 2.0; // ds2 on the right wheel
        let mut c = Ann20::new(w);
        // Nothing sensed: left s(ln 3) = 0.75 -> 0.5; right s(0) -> 0.
        let s = c.step(&reading([0.0; 9]));
        assert!(close(s.left, 0.5) && close(s.right, 0.0), "{s:?}");
        // ds2 = 0.5 adds ln 3 to the right unit: s(ln 3) -> 0.5.
        let mut ir = [0.0; 9];
        ir[2] = 0.5;
        let s = c.step(&reading(ir));
        assert!(close(s.left, 0.5) && close(s.right, 0.5), "{s:?}");
        // Negative net input reverses: bias -ln 3 gives s = 1/4 -> -1/2.
        w[0] = -(3f64.ln());
        let s = Ann20::new(w).step(&reading([0.0; 9]));
        assert!(close(s.left, -0.5), "{s:?}");
    }

    #[test]
    fn ann24_feeds_back_its_previous_speeds() {
        let mut w = [0.0; 24];
        w[0] = 3f64.ln(); // left bias -> first left speed 0.5
        w[12] = -(3f64.ln()); // right bias -> first right speed -0.5
        w[10] = 2.0; // left <- previous left (recurrent)
        w[11] = 1.0; // left <- previous right (lateral)
        w[22] = 4.0; // right <- previous left (lateral)
        w[23] = 0.0; // right <- previous right (recurrent)
        let mut c = Ann24::new(w);
        let r = reading([0.0; 9]);

        let s1 = c.step(&r);
        assert!(close(s1.left, 0.5) && close(s1.right, -0.5), "{s1:?}");
        assert_eq!(c.previous(), s1);

        // Step 2: left net = ln 3 + 2 * 0.5 + 1 * (-0.5) = ln 3 + 0.5
        //         right net = -ln 3 + 4 * 0.5 = 2 - ln 3
        let s2 = c.step(&r);
        let expect_l = 2.0 / (1.0 + (-(3f64.ln() + 0.5)).exp()) - 1.0;
        let expect_r = 2.0 / (1.0 + (-(2.0 - 3f64.ln())).exp()) - 1.0;
        assert!(close(s2.left, expect_l) && close(s2.right, expect_r), "{s2:?}");
        // The same reading gives a different answer: the state matters.
        assert_ne!(s1, s2);

        // reset() clears the state: the first answer comes back.
        c.reset();
        assert_eq!(c.previous(), WheelSpeeds::new(0.0, 0.0));
        let again = c.step(&r);
        assert!(close(again.left, s1.left) && close(again.right, s1.right), "{again:?}");
    }

    #[test]
    fn ann24_sensor_weights_follow_equation_4_5() {
        let mut w = [0.0; 24];
        // Left unit: ds8 (i_9) weight w9. Right unit: ds0 (i_1) weight w13.
        w[9] = net_for(0.6) / 0.5;
        w[13] = net_for(-0.8);
        let mut c = Ann24::new(w);
        let mut ir = [0.0; 9];
        ir[8] = 0.5;
        ir[0] = 1.0;
        let s = c.step(&reading(ir));
        assert!(close(s.left, 0.6) && close(s.right, -0.8), "{s:?}");
    }
}
