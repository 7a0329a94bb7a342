//! The flocking controllers of chapter 9: flock26 (first iteration,
//! equations 9.8 and 9.9) and flock50 (second iteration, section 9.3.1).
//!
//! Unit outputs are sigmoids in (0, 1), mapped to speeds in (-1, 1) by
//! [`sigmoid_to_speed`] as for the obstacle avoiders.

use protocol::SensorReading;

use super::ir_groups::quadrant_sensors;
use super::neuron::{neuron, sigmoid, sigmoid_to_speed, weighted_sum};
use super::rab_sectors::{RAB_SECTORS, mean_relative_heading, sector_inputs};
use super::{Controller, WheelSpeeds};

/// Equations 9.8 and 9.9 (figure 9.2): a feed-forward network of two units,
/// each with 13 inputs: a bias, the four virtual IR sensors of figure 7.4
/// (front-left, front-right, back-left, back-right) and the eight range and
/// bearing sectors of section 9.1.2.
///
/// ```text
/// v_l = s(w1  + sum_k=1..4 i_k * w_(k+1)  + sum_k=1..8 rb_k * w_(k+5))
/// v_r = s(w14 + sum_k=1..4 i_k * w_(k+14) + sum_k=1..8 rb_k * w_(k+18))
/// ```
///
/// The thesis numbers these weights from 1; `weights[i]` is `w_(i+1)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Flock26 {
    /// Per unit (left, then right): bias, four IR weights, eight range and
    /// bearing weights.
    pub weights: [f64; 26],
}

impl Flock26 {
    /// Number of parameters (section 9.1.2, table 9.1).
    pub const PARAMS: usize = 26;

    pub fn new(weights: [f64; 26]) -> Self {
        Self { weights }
    }

    /// The 12 non-bias inputs in weight order: IR quadrants, then sectors.
    fn inputs(reading: &SensorReading) -> [f64; 12] {
        let mut x = [0.0; 12];
        x[..4].copy_from_slice(&quadrant_sensors(&reading.ir));
        x[4..].copy_from_slice(&sector_inputs(&reading.rab));
        x
    }
}

impl Controller for Flock26 {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let x = Self::inputs(reading);
        let w = &self.weights;
        let left = sigmoid_to_speed(neuron(w[0], &w[1..13], &x));
        let right = sigmoid_to_speed(neuron(w[13], &w[14..26], &x));
        WheelSpeeds::new(left, right).clamped()
    }
}

/// Number of inputs of flock50: the eight sectors and the mean heading.
const FLOCK50_INPUTS: usize = RAB_SECTORS + 1;
/// Number of hidden units of flock50.
const FLOCK50_HIDDEN: usize = 4;

/// Section 9.3.1 (figure 9.9): nine inputs (the eight range and bearing
/// sectors and the mean relative heading of the neighbours, in [-1, 1]), a
/// hidden layer of four sigmoid units, and two sigmoid output units with
/// recurrent and lateral connections.
///
/// The thesis counts "36 from the inputs to the hidden layer, eight from the
/// hidden layer to the output neurons, four from the recurrent connections,
/// and two from the bias speeds" = 50, so the hidden units have no bias (the
/// bias feeds the output units only). It gives no equation; the layout below
/// follows the ordering of equation 4.5 (bias first, then inputs, then the
/// previous left and right speeds):
///
/// ```text
/// h_j   = s(sum_i x_i * w_(9j + i))                         j = 0..3, weights 0..35
/// v_l,t = s(w36 + sum_j h_j * w_(37+j) + w41 * v_l,t-1 + w42 * v_r,t-1)
/// v_r,t = s(w43 + sum_j h_j * w_(44+j) + w48 * v_l,t-1 + w49 * v_r,t-1)
/// ```
///
/// with `x = [rb_1..rb_8, mean heading]`. As in [`super::ann::Ann24`], the
/// recurrent inputs are the previous speeds in [-1, 1], reset to 0.
#[derive(Clone, Debug, PartialEq)]
pub struct Flock50 {
    /// Hidden-layer weights (36), then per output unit (left, right): bias,
    /// four hidden weights, previous-left weight, previous-right weight.
    pub weights: [f64; 50],
    /// The speeds output at the previous step, `[v_l,t-1, v_r,t-1]`.
    previous: [f64; 2],
}

impl Flock50 {
    /// Number of parameters (section 9.3.1, table 9.2).
    pub const PARAMS: usize = 50;

    pub fn new(weights: [f64; 50]) -> Self {
        Self { weights, previous: [0.0; 2] }
    }

    /// The recurrent state: the speeds output at the previous step.
    pub fn previous(&self) -> WheelSpeeds {
        WheelSpeeds::new(self.previous[0], self.previous[1])
    }

    /// The nine inputs in weight order: the eight sectors, then the heading.
    fn inputs(reading: &SensorReading) -> [f64; FLOCK50_INPUTS] {
        let mut x = [0.0; FLOCK50_INPUTS];
        x[..RAB_SECTORS].copy_from_slice(&sector_inputs(&reading.rab));
        x[RAB_SECTORS] = mean_relative_heading(&reading.rab);
        x
    }
}

impl Controller for Flock50 {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {
        self.previous = [0.0; 2];
    }

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let x = Self::inputs(reading);
        let w = &self.weights;
        let hidden: [f64; FLOCK50_HIDDEN] =
            std::array::from_fn(|j| neuron(0.0, &w[FLOCK50_INPUTS * j..FLOCK50_INPUTS * (j + 1)], &x));
        let p = &self.previous;
        let unit = |base: usize| {
            let net =
                weighted_sum(w[base], &w[base + 1..base + 5], &hidden) + weighted_sum(0.0, &w[base + 5..base + 7], p);
            sigmoid_to_speed(sigmoid(net))
        };
        let speeds = WheelSpeeds::new(unit(36), unit(43)).clamped();
        self.previous = [speeds.left, speeds.right];
        speeds
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Pose, RabObservation};

    fn reading(ir: [f64; 9], rab: Vec<RabObservation>) -> SensorReading {
        SensorReading { robot: 0, round: 0, step: 0, ir, wheel_travel: [0.0; 2], odometry: Pose::default(), rab }
    }

    fn neighbour(range: f64, bearing_deg: f64, heading_deg: Option<f64>) -> RabObservation {
        RabObservation {
            robot: 2,
            range,
            bearing: bearing_deg.to_radians(),
            relative_heading: heading_deg.map(f64::to_radians),
        }
    }

    fn speed(net: f64) -> f64 {
        2.0 / (1.0 + (-net).exp()) - 1.0
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn flock26_weights_ir_quadrants_and_sectors() {
        let mut w = [0.0; 26];
        w[0] = 0.5; // w1: left bias
        w[2] = -2.0; // w3: front-right IR on the left wheel
        w[5] = 1.0; // w6: sector 1 (front) on the left wheel
        w[13] = -0.25; // w14: right bias
        w[13 + 1 + 4 + 2] = 3.0; // w21: sector 3 (left) on the right wheel
        let mut c = Flock26::new(w);
        // Nothing sensed: every sector reads 1 (nearest at maximum range).
        // left net = 0.5 + 1 * 1 = 1.5; right net = -0.25 + 3 * 1 = 2.75
        let s = c.step(&reading([0.0; 9], vec![]));
        assert!(close(s.left, speed(1.5)) && close(s.right, speed(2.75)), "{s:?}");
        // Front-right quadrant (ds4, ds5) = (0.6, 0.2) -> 0.4; a neighbour
        // in front at 1.1 m -> sector 1 reads 1/3; one on the left at 0.33 m
        // -> sector 3 reads 0.1.
        let mut ir = [0.0; 9];
        ir[4] = 0.6;
        ir[5] = 0.2;
        let s = c.step(&reading(ir, vec![neighbour(1.1, 10.0, None), neighbour(0.33, 85.0, None)]));
        // left net = 0.5 - 2 * 0.4 + 1/3; right net = -0.25 + 3 * 0.1
        assert!(close(s.left, speed(0.5 - 0.8 + 1.0 / 3.0)), "{s:?}");
        assert!(close(s.right, speed(-0.25 + 0.3)), "{s:?}");
    }

    #[test]
    fn flock50_known_weights() {
        let mut w = [0.0; 50];
        // Hidden unit 0 reads only the heading input (index 8): weight ln 3.
        w[8] = 3f64.ln();
        // Hidden unit 2 reads only sector 5 (index 4, the back): weight -2.
        w[2 * 9 + 4] = -2.0;
        // Left output: bias -1, h0 weight 2.
        w[36] = -1.0;
        w[37] = 2.0;
        // Right output: h2 weight 1, lateral from previous left 0.5.
        w[43 + 1 + 2] = 1.0;
        w[48] = 0.5;
        let mut c = Flock50::new(w);
        // One neighbour behind at 1.65 m (sector 5 reads 0.5) with relative
        // heading 180 deg (input 1).
        let r = reading([1.0; 9], vec![neighbour(1.65, 180.0, Some(180.0))]);
        // h0 = s(ln 3) = 0.75; h2 = s(-2 * 0.5) = s(-1); h1 = h3 = s(0) = 0.5
        let h0 = 0.75;
        let h2 = 1.0 / (1.0 + 1f64.exp());
        // left: -1 + 2 * 0.75 = 0.5; right: h2 (no previous speeds yet)
        let s1 = c.step(&r);
        assert!(close(s1.left, speed(-1.0 + 2.0 * h0)), "{s1:?}");
        assert!(close(s1.right, speed(h2)), "{s1:?}");
        // IR is not an input of flock50.
        let mut fresh = Flock50::new(w);
        assert_eq!(fresh.step(&reading([0.0; 9], r.rab.clone())), s1);
        // Step 2: the right unit adds 0.5 * previous left.
        let s2 = c.step(&r);
        assert!(close(s2.left, s1.left), "{s2:?}");
        assert!(close(s2.right, speed(h2 + 0.5 * s1.left)), "{s2:?}");
        c.reset();
        assert_eq!(c.previous(), WheelSpeeds::new(0.0, 0.0));
        assert_eq!(c.step(&r), s1);
    }
}
