//! Hand-made controllers with no learnable parameters, used to look at the
//! simulated world (`swarm sim`) and as baselines.

use protocol::SensorReading;

use super::{Controller, WheelSpeeds};

/// Drives both wheels at fixed speeds.
#[derive(Clone, Debug)]
pub struct Constant {
    pub speeds: WheelSpeeds,
}

impl Constant {
    pub fn new(left: f64, right: f64) -> Self {
        Self { speeds: WheelSpeeds::new(left, right).clamped() }
    }
}

impl Controller for Constant {
    fn param_count(&self) -> usize {
        0
    }

    fn reset(&mut self) {}

    fn step(&mut self, _reading: &SensorReading) -> WheelSpeeds {
        self.speeds
    }
}

/// A hand-tuned Braitenberg obstacle avoider: full speed ahead, and each IR
/// sensor slows the wheel on the other side of the robot in proportion to
/// its activation, so the robot turns away from what it senses.
#[derive(Clone, Debug)]
pub struct Braitenberg {
    /// Weight of each sensor (ds0..ds8) on the left wheel; the right wheel
    /// uses the mirror image.
    pub left_weights: [f64; 9],
    pub bias: f64,
    /// An obstacle straight ahead activates the two front sensors (ds3, ds4)
    /// equally, and a mirror-symmetric vehicle would drive straight into it:
    /// their sum turns the robot to the right with this gain.
    pub front_turn: f64,
}

impl Default for Braitenberg {
    fn default() -> Self {
        // ds0 back-left .. ds8 back. Sensors on the right (ds4..ds6) slow the
        // left wheel; sensors on the left (ds1..ds3) speed it up.
        Self { left_weights: [0.0, 1.0, 2.0, 2.5, -3.0, -2.0, -1.0, 0.0, 0.0], bias: 0.8, front_turn: 2.0 }
    }
}

impl Controller for Braitenberg {
    fn param_count(&self) -> usize {
        0
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        // Mirror map: sensor k on the left side is sensor (7 - k) on the right
        // for ds0..ds7; ds8 (back) maps to itself.
        let mirror = |k: usize| if k == 8 { 8 } else { 7 - k };
        let mut left = self.bias;
        let mut right = self.bias;
        for k in 0..9 {
            left += self.left_weights[k] * reading.ir[k];
            right += self.left_weights[mirror(k)] * reading.ir[k];
        }
        let front = reading.ir[3] + reading.ir[4];
        left += self.front_turn * front;
        right -= self.front_turn * front;
        WheelSpeeds::new(left, right).clamped()
    }
}

#[cfg(test)]
mod tests {
    use super::super::braitenberg::tests::reading;
    use super::*;

    #[test]
    fn braitenberg_goes_straight_in_the_open_and_turns_away() {
        let mut b = Braitenberg::default();
        let open = b.step(&reading([0.0; 9]));
        assert!(open.left == open.right && open.left > 0.5, "{open:?}");
        // Obstacle front-right (ds4): left wheel slower than right => turn left.
        let mut ir = [0.0; 9];
        ir[4] = 0.8;
        let s = b.step(&reading(ir));
        assert!(s.left < s.right, "{s:?}");
        // Obstacle front-left (ds3): turn right.
        let mut ir = [0.0; 9];
        ir[3] = 0.8;
        let s = b.step(&reading(ir));
        assert!(s.left > s.right, "{s:?}");
        // Head-on (ds3 and ds4 alike): it still turns, instead of driving in.
        let mut ir = [0.0; 9];
        ir[3] = 0.7;
        ir[4] = 0.7;
        let s = b.step(&reading(ir));
        assert!(s.left - s.right > 1.0, "{s:?}");
    }

    #[test]
    fn constant_clamps() {
        let mut c = Constant::new(2.0, f64::NAN);
        assert_eq!(c.step(&reading([0.0; 9])), WheelSpeeds::new(1.0, 0.0));
    }
}
