//! The discretised brait20 controllers of section 8.2.1, built to compare PSO
//! with Q-learning on the same state and action spaces:
//!
//! * DD, discrete sensors and discrete speeds: "the input proximity sensor
//!   values are discretized to binary values using a threshold of 0.5 [...]
//!   and the output speeds are discretized to the closest of the 5 values
//!   {+-v_max, +-v_max/2, 0}";
//! * CD, continuous sensors and discrete speeds: "the proximity sensor values
//!   remain continuous and the output speeds are discretized to the closest
//!   of the 3 values {+-v_max, 0}".
//!
//! Both keep the 20 parameters of brait20 (equation 8.4).

use protocol::{IR_SENSORS, SensorReading};

use super::braitenberg::Brait20;
use super::{Controller, WheelSpeeds};

/// Section 8.2.1: the proximity threshold of the binary sensors, "half of the
/// proximity sensors' range (10 cm)".
pub const BINARY_THRESHOLD: f64 = 0.5;

/// The other reading of that threshold: half of the raw response's range.
/// The real sensor's raw value is 3983 touching and about 7 far away
/// (`shared/reference/khepera3.md`); half of it, 1992, is the response at
/// 2.22 cm (between the table's rows at 1.8 cm, 2645, and 2.25 cm, 1945),
/// a proximity of 1 - 2.22 / 10 = 0.778 in our linear-in-distance units.
pub const RAW_HALF_THRESHOLD: f64 = 0.778;

/// The threshold at 10 cm, the end of the sensors' range: any reading above
/// 0 is an obstacle.
pub const ANY_READING_THRESHOLD: f64 = f64::MIN_POSITIVE;

/// Binary sensors: 1 ("unsafe") for a proximity at or above
/// [`BINARY_THRESHOLD`], 0 ("safe") below it. The thesis does not say which
/// side the threshold itself falls on; a reading of exactly 0.5 is counted as
/// an obstacle.
pub fn binarize(ir: &[f64; IR_SENSORS]) -> [f64; IR_SENSORS] {
    binarize_at(ir, BINARY_THRESHOLD)
}

/// Binary sensors with the threshold `threshold`: 1 at or above it.
pub fn binarize_at(ir: &[f64; IR_SENSORS], threshold: f64) -> [f64; IR_SENSORS] {
    ir.map(|v| if v >= threshold { 1.0 } else { 0.0 })
}

/// The discrete speed sets of section 8.2.1, in units of v_max.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpeedLevels {
    /// `{-1, -1/2, 0, 1/2, 1}` (DD controllers).
    Five,
    /// `{-1, 0, 1}` (CD controllers).
    Three,
}

impl SpeedLevels {
    /// The levels, lowest first (the actions of section 8.2.2's Q-learners
    /// are pairs of them).
    pub fn values(self) -> &'static [f64] {
        match self {
            SpeedLevels::Five => &[-1.0, -0.5, 0.0, 0.5, 1.0],
            SpeedLevels::Three => &[-1.0, 0.0, 1.0],
        }
    }

    /// Distance between neighbouring levels.
    fn spacing(self) -> f64 {
        match self {
            SpeedLevels::Five => 0.5,
            SpeedLevels::Three => 1.0,
        }
    }

    /// The level closest to `v` once `v` is clamped to [-1, 1] (NaN becomes
    /// 0, as in [`WheelSpeeds::clamped`]). A value exactly halfway between
    /// two levels goes to the one farther from zero (`f64::round`'s rule):
    /// the thesis does not break ties, and this keeps the map symmetric,
    /// `quantize(-v) == -quantize(v)`.
    pub fn quantize(self, v: f64) -> f64 {
        let v = if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) };
        let h = self.spacing();
        (v / h).round() * h
    }
}

/// brait20 with the discretisation of section 8.2.1 on its inputs and/or
/// outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct DiscreteBrait20 {
    /// The underlying linear controller of equation 8.4.
    pub inner: Brait20,
    /// Whether the IR inputs are made binary with [`binarize_at`] first.
    pub binary_sensors: bool,
    /// The threshold of the binary sensors ([`BINARY_THRESHOLD`] but for
    /// the other readings of section 8.2.1 that a study tests).
    pub threshold: f64,
    /// The speed levels the outputs are rounded to.
    pub levels: SpeedLevels,
}

impl DiscreteBrait20 {
    /// Number of parameters: those of brait20.
    pub const PARAMS: usize = Brait20::PARAMS;

    /// DD: binary sensors, five speed levels.
    pub fn dd(weights: [f64; 20]) -> Self {
        Self::dd_at(weights, BINARY_THRESHOLD)
    }

    /// DD with its binary sensors' threshold at `threshold`.
    pub fn dd_at(weights: [f64; 20], threshold: f64) -> Self {
        Self { inner: Brait20::new(weights), binary_sensors: true, threshold, levels: SpeedLevels::Five }
    }

    /// CD: continuous sensors, three speed levels.
    pub fn cd(weights: [f64; 20]) -> Self {
        Self {
            inner: Brait20::new(weights),
            binary_sensors: false,
            threshold: BINARY_THRESHOLD,
            levels: SpeedLevels::Three,
        }
    }
}

impl Controller for DiscreteBrait20 {
    fn param_count(&self) -> usize {
        Self::PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let ir = if self.binary_sensors { binarize_at(&reading.ir, self.threshold) } else { reading.ir };
        let v = self.inner.linear(&ir);
        WheelSpeeds::new(self.levels.quantize(v.left), self.levels.quantize(v.right))
    }
}

#[cfg(test)]
mod tests {
    use super::super::braitenberg::tests::reading;
    use super::*;

    #[test]
    fn binary_threshold_is_half_range() {
        let ir = [0.0, 0.49, 0.5, 0.51, 1.0, 0.2, 0.7, 0.1, 0.0];
        assert_eq!(binarize(&ir), [0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0]);
        assert_eq!(binarize_at(&ir, RAW_HALF_THRESHOLD), [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(binarize_at(&ir, ANY_READING_THRESHOLD), [0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0]);
    }

    #[test]
    fn the_other_readings_of_the_threshold_change_what_the_controller_sees() {
        // Left wheel: bias 0 and -1 per sensor; right wheel: bias 1, no weights.
        let mut w = [0.0; 20];
        w[1..10].copy_from_slice(&[-1.0; 9]);
        w[10] = 1.0;
        let ir = [0.0, 0.0, 0.0, 0.6, 0.0, 0.0, 0.0, 0.0, 0.0];
        let left = |mut c: DiscreteBrait20| c.step(&reading(ir)).left;
        assert_eq!(left(DiscreteBrait20::dd(w)), -1.0);
        assert_eq!(left(DiscreteBrait20::dd_at(w, RAW_HALF_THRESHOLD)), 0.0);
        let faint = [0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(DiscreteBrait20::dd(w).step(&reading(faint)).left, 0.0);
        assert_eq!(DiscreteBrait20::dd_at(w, ANY_READING_THRESHOLD).step(&reading(faint)).left, -1.0);
    }

    #[test]
    fn speeds_snap_to_the_nearest_level() {
        let five = SpeedLevels::Five;
        let cases = [(0.9, 1.0), (0.74, 0.5), (0.3, 0.5), (0.2, 0.0), (-0.2, 0.0), (-0.6, -0.5), (-0.8, -1.0)];
        for (v, q) in cases {
            assert_eq!(five.quantize(v), q, "{v}");
        }
        assert_eq!(five.quantize(7.0), 1.0);
        assert_eq!(five.quantize(f64::NAN), 0.0);
        assert_eq!(five.quantize(0.25), 0.5);
        assert_eq!(five.quantize(-0.25), -0.5);
        let three = SpeedLevels::Three;
        let cases = [(0.9, 1.0), (0.6, 1.0), (0.4, 0.0), (-0.4, 0.0), (-0.7, -1.0), (-3.0, -1.0)];
        for (v, q) in cases {
            assert_eq!(three.quantize(v), q, "{v}");
        }
    }

    #[test]
    fn dd_binarizes_inputs_and_uses_five_levels() {
        let mut w = [0.0; 20];
        w[0] = 1.0; // left bias
        w[1 + 3] = -0.6; // ds3 on the left wheel
        w[10] = 0.3; // right bias
        w[11 + 3] = 0.1; // ds3 on the right wheel
        let mut ir = [0.0; 9];
        ir[3] = 0.55; // binary 1
        let mut dd = DiscreteBrait20::dd(w);
        // v_l = 1 - 0.6 * 1 = 0.4 -> 0.5; v_r = 0.3 + 0.1 = 0.4 -> 0.5
        let s = dd.step(&reading(ir));
        assert_eq!((s.left, s.right), (0.5, 0.5));
        // Below threshold the sensor is 0: v_l = 1, v_r = 0.3 -> 0.5
        ir[3] = 0.45;
        let s = dd.step(&reading(ir));
        assert_eq!((s.left, s.right), (1.0, 0.5));
    }

    #[test]
    fn cd_keeps_inputs_continuous_and_uses_three_levels() {
        let mut w = [0.0; 20];
        w[0] = 1.0;
        w[1 + 3] = -0.6;
        w[10] = 0.3;
        w[11 + 3] = 0.1;
        let mut ir = [0.0; 9];
        ir[3] = 0.55;
        let mut cd = DiscreteBrait20::cd(w);
        // v_l = 1 - 0.33 = 0.67 -> 1; v_r = 0.3 + 0.055 = 0.355 -> 0
        let s = cd.step(&reading(ir));
        assert_eq!((s.left, s.right), (1.0, 0.0));
        ir[3] = 1.0;
        // v_l = 0.4 -> 0; v_r = 0.4 -> 0
        let s = cd.step(&reading(ir));
        assert_eq!((s.left, s.right), (0.0, 0.0));
    }
}
