//! The relative positioning board: range and bearing to neighbours in line
//! of sight (sections 3.1, 3.3, 9.1.2), and relative headings estimated by
//! exchanging bearings (sections 3.1, 9.3.1).
//!
//! The world decides who is in line of sight (centre to centre, blocked by
//! obstacles and other robots); this module turns true geometry into what
//! the board reports.

use rand::Rng;
use rand_distr::StandardNormal;

use crate::robot::wrap_angle;

/// Largest range the board measures, metres (section 9.1.2).
pub const MAX_RANGE: f64 = 3.3;

/// Neighbours farther than this are not measured at all, which saves their
/// noise draws and line-of-sight tests: to be reported, one would need a
/// range error beyond 5 standard deviations.
pub fn consideration_range(range_noise: f64) -> f64 {
    MAX_RANGE * (1.0 + 5.0 * range_noise)
}

/// What the board measures of a neighbour at true `range` and `bearing`:
/// `Some((range, bearing))` with noise, or `None` when the measured range
/// exceeds [`MAX_RANGE`] (the signal is too weak to be received). `range`
/// noise is relative, `bearing` noise in radians; both Gaussian.
pub fn measure(
    range: f64,
    bearing: f64,
    range_noise: f64,
    bearing_noise: f64,
    rng: &mut impl Rng,
) -> Option<(f64, f64)> {
    let measured_range = if range_noise > 0.0 {
        let z: f64 = rng.sample(StandardNormal);
        (range * (1.0 + range_noise * z)).max(0.0)
    } else {
        range
    };
    let measured_bearing = if bearing_noise > 0.0 {
        let z: f64 = rng.sample(StandardNormal);
        wrap_angle(bearing + bearing_noise * z)
    } else {
        wrap_angle(bearing)
    };
    (measured_range <= MAX_RANGE).then_some((measured_range, measured_bearing))
}

/// Heading of robot j relative to robot i from the two bearings they measure
/// of each other: i sees j at `bearing_ij` (in i's frame) and j sees i at
/// `bearing_ji` (in j's frame). Along the line joining them,
/// `theta_i + bearing_ij + pi = theta_j + bearing_ji`, so
/// `theta_j - theta_i = bearing_ij - bearing_ji + pi`. The noise of both
/// bearings adds up in the estimate.
pub fn relative_heading(bearing_ij: f64, bearing_ji: f64) -> f64 {
    wrap_angle(bearing_ij - bearing_ji + std::f64::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn exchanged_bearings_give_the_relative_heading(
            xi in -2.0f64..2.0, yi in -2.0f64..2.0, ti in -3.1f64..3.1,
            xj in -2.0f64..2.0, yj in -2.0f64..2.0, tj in -3.1f64..3.1,
        ) {
            prop_assume!((xi - xj).hypot(yi - yj) > 0.01);
            let phi = (yj - yi).atan2(xj - xi);
            let b_ij = wrap_angle(phi - ti);
            let b_ji = wrap_angle(phi + std::f64::consts::PI - tj);
            let rel = relative_heading(b_ij, b_ji);
            prop_assert!(wrap_angle(rel - (tj - ti)).abs() < 1e-9);
        }
    }

    #[test]
    fn range_limit_applies_to_the_measured_range() {
        let mut rng = protocol::rng_for(1, protocol::Stream::SensorNoise, 0, 0);
        assert_eq!(measure(3.0, 0.5, 0.0, 0.0, &mut rng), Some((3.0, 0.5)));
        assert_eq!(measure(3.4, 0.5, 0.0, 0.0, &mut rng), None);
        let seen = (0..2000).filter(|_| measure(3.3, 0.0, 0.1, 0.1, &mut rng).is_some()).count();
        assert!((800..1200).contains(&seen), "{seen}");
    }
}
