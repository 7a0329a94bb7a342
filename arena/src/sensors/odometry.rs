//! Wheel encoders and dead reckoning.
//!
//! The encoders measure how far each wheel turned; wheel slip (see
//! [`crate::NoiseConfig::wheel_slip`]) makes that differ from how far the
//! wheel moved the robot, and a robot pushing against a wall turns its wheels
//! without moving at all. Odometry integrates the measured travel with the
//! robot's own kinematic model, so it drifts from the truth exactly as much
//! as the measurements do.

use protocol::Pose;

use crate::geometry::floor;
use crate::robot::{ENCODER_COUNTS_PER_REVOLUTION, Heading, WHEEL_BASE, WHEEL_RADIUS, integrate_heading};

/// Distance of wheel travel per encoder tick, metres.
pub const TICK: f64 = std::f64::consts::TAU / ENCODER_COUNTS_PER_REVOLUTION * WHEEL_RADIUS;

/// The two wheel encoders (left, right).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Encoders {
    /// Distance each wheel has turned since the round started, metres.
    turned: [f64; 2],
    /// Whole ticks counted so far.
    ticks: [i64; 2],
}

impl Encoders {
    /// Records that the wheels turned `travel` metres (left, right) and
    /// returns what the encoders report: the same when `quantize` is off,
    /// otherwise whole ticks since the last reading.
    pub fn measure(&mut self, travel: [f64; 2], quantize: bool) -> [f64; 2] {
        let mut out = travel;
        for w in 0..2 {
            self.turned[w] += travel[w];
            if quantize {
                let ticks = floor(self.turned[w] / TICK);
                out[w] = (ticks - self.ticks[w]) as f64 * TICK;
                self.ticks[w] = ticks;
            }
        }
        out
    }
}

/// Dead-reckoning pose relative to where (and how) the robot started the
/// round: x forward, y left of the starting pose.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Odometry {
    pub pose: Pose,
    /// The estimated heading's sine and cosine (what integrating needs).
    heading: Heading,
}

impl Odometry {
    /// Integrates one step of measured wheel travel (left, right), metres.
    #[inline]
    pub fn update(&mut self, travel: [f64; 2]) {
        (self.pose, self.heading) = integrate_heading(self.pose, self.heading, travel[0], travel[1], WHEEL_BASE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantised_encoders_lose_nothing_over_time() {
        let mut e = Encoders::default();
        let mut total = 0.0;
        for _ in 0..1000 {
            let m = e.measure([0.00123, -0.0007], true);
            assert!((m[0] / TICK - (m[0] / TICK).round()).abs() < 1e-9);
            total += m[0];
        }
        assert!((total - 1.23).abs() <= TICK + 1e-12, "{total}");
        let mut exact = Encoders::default();
        assert_eq!(exact.measure([0.00123, -0.0007], false), [0.00123, -0.0007]);
    }
}
