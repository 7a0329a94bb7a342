//! The Khepera III robot: body, wheels and differential-drive kinematics.
//!
//! Frame: the robot's pose is the midpoint of its wheel axle, heading along
//! its x axis (forward), y to the left (the Webots convention of
//! `shared/reference/khepera3.md`). Angles are counter-clockwise radians.
//!
//! # Body centre offset
//! The Webots model puts the collision cylinder 3.5 mm ahead of the axle.
//! The offset matters, and is modelled (at no cost):
//! * the front IR sensors ds1..ds6 lie on the body circle only when it is
//!   centred 3.5 mm ahead of the axle (their distance from that centre is
//!   64.0 +- 0.1 mm, against 66.2..67.4 mm from the axle); without the offset
//!   a robot touching a wall with its front would read 0.95 instead of 1;
//! * a robot turning in place against a wall sweeps its body 7 mm back and
//!   forth, which pushes it away from the wall, as a real one is.
//!
//! # Wheel base
//! Two public models disagree: 0.0916 m (the Webots `Khepera3.proto`, wheel
//! to wheel) and 0.0885 m. We use 0.0916 m because the thesis' simulation
//! results come from Webots (section 3.3), so it is the value its learned
//! behaviours were tuned against; the 3.5 % difference only changes the
//! turning rate for given wheel speeds.

use protocol::Pose;

/// Diameter of the robot body, metres (section 3.1). The collision body is
/// slightly larger, see [`BODY_RADIUS`].
pub const BODY_DIAMETER: f64 = 0.12;

/// Radius of the collision cylinder, metres (Webots `Khepera3.proto`; the
/// 12 cm body plus the soft protective cover of section 3.1).
pub const BODY_RADIUS: f64 = 0.064;

/// Distance of the collision cylinder's centre ahead of the axle midpoint,
/// metres (Webots `Khepera3.proto`).
pub const BODY_OFFSET: f64 = 0.0035;

/// Distance between the two wheels' contact points, metres (Webots
/// `Khepera3.proto`; see the module documentation for the choice).
pub const WHEEL_BASE: f64 = 0.0916;

/// Wheel radius, metres (Webots `Khepera3.proto`). Converts encoder counts
/// to travelled distance.
pub const WHEEL_RADIUS: f64 = 0.0212;

/// Linear wheel speed of a normalised command of 1, m/s: the maximum speed
/// used in learning (section 5.4.1).
pub const MAX_WHEEL_SPEED: f64 = 0.25;

/// Encoder counts per wheel revolution (K-Team Khepera III manual).
pub const ENCODER_COUNTS_PER_REVOLUTION: f64 = 2764.0;

/// Control step of the thesis' controllers, seconds (section 4.1).
pub const CONTROL_STEP: f64 = 0.032;

/// Largest distance any robot may travel in one integration sub-step,
/// metres. A robot can only tunnel through an obstacle if one sub-step
/// carries its centre past the obstacle's middle: 64 mm + 10 mm for the
/// thinnest obstacle of the thesis (a 2 cm cylinder, section 6.1), 64 mm for a
/// wall of any thickness. 5 mm leaves a margin of more than 12x and keeps the
/// contact resolution error below 5 mm; at 0.25 m/s and 32 ms it means two
/// sub-steps per control step.
pub const MAX_SUBSTEP_TRAVEL: f64 = 0.005;

/// Wraps an angle into (-pi, pi].
pub fn wrap_angle(angle: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if angle > -PI && angle <= PI {
        return angle;
    }
    let a = angle.rem_euclid(TAU);
    if a > PI { a - TAU } else { a }
}

/// A normalised wheel command made safe: clamped to [-1, 1], NaN becomes 0
/// (a stopped wheel).
pub fn clamp_command(value: f64) -> f64 {
    if value.is_nan() { 0.0 } else { value.clamp(-1.0, 1.0) }
}

/// Differential-drive kinematics: the pose after the left and right wheels
/// roll `left` and `right` metres with constant speeds. Exact for constant
/// wheel speeds (the axle midpoint follows a circular arc, or a straight line
/// when the wheels travel equally), so the result does not depend on how a
/// step is cut into sub-steps. [`integrate_heading`] is the same for a pose
/// whose heading's sine and cosine are known.
pub fn integrate(pose: Pose, left: f64, right: f64, wheel_base: f64) -> Pose {
    integrate_heading(pose, Heading::of(pose.theta), left, right, wheel_base).0
}

/// A robot's heading as its sine and cosine, kept beside the angle so that
/// the hot path needs no trigonometric call: advanced by the exact rotation
/// of each turn ([`integrate_heading`]), renormalised every time, and set
/// from the angle itself ([`Heading::of`]) wherever a pose is placed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heading {
    pub sin: f64,
    pub cos: f64,
}

impl Heading {
    /// The heading of angle `theta`.
    pub fn of(theta: f64) -> Heading {
        let (sin, cos) = theta.sin_cos();
        Heading { sin, cos }
    }

    /// This heading turned by the angle whose sine and cosine are `by`.
    #[inline]
    fn rotated(self, by: Heading) -> Heading {
        Heading { sin: self.sin * by.cos + self.cos * by.sin, cos: self.cos * by.cos - self.sin * by.sin }
    }
}

impl Default for Heading {
    fn default() -> Self {
        Heading { sin: 0.0, cos: 1.0 }
    }
}

/// Largest angle, radians, for which [`small_sin_cos`] uses its
/// polynomials: there the first term they leave out is below 1e-17 of the
/// result. A sub-step turns a robot by at most about 0.11 rad.
const SMALL_ANGLE: f64 = 0.25;

/// sin(x) / x and cos(x): Taylor polynomials up to |x| = [`SMALL_ANGLE`]
/// (the same values as the library's functions, to rounding), the library's
/// functions beyond.
#[inline]
fn small_sinc_cos(x: f64) -> (f64, f64) {
    if x.abs() > SMALL_ANGLE {
        return (x.sin() / x, x.cos());
    }
    // Horner's scheme in x^2 with the Taylor coefficients: multiplications
    // only, so no division sits on the step's critical path.
    let x2 = x * x;
    let sinc = 1.0
        + x2 * (-1.0 / 6.0
            + x2 * (1.0 / 120.0
                + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0 + x2 * (-1.0 / 39_916_800.0 + x2 / 6_227_020_800.0)))));
    let cos = 1.0
        + x2 * (-0.5
            + x2 * (1.0 / 24.0
                + x2 * (-1.0 / 720.0
                    + x2 * (1.0 / 40_320.0
                        + x2 * (-1.0 / 3_628_800.0 + x2 * (1.0 / 479_001_600.0 - x2 / 87_178_291_200.0))))));
    (sinc, cos)
}

/// [`integrate`] for a pose whose heading's sine and cosine are known:
/// the same arc, and the new heading's sine and cosine, with no
/// trigonometric call for the turns a step makes.
#[inline]
pub fn integrate_heading(pose: Pose, heading: Heading, left: f64, right: f64, wheel_base: f64) -> (Pose, Heading) {
    let distance = 0.5 * (left + right);
    let turn = (right - left) / wheel_base;
    let half = 0.5 * turn;
    let (sinc, cos) = small_sinc_cos(half);
    let by = Heading { sin: half * sinc, cos };
    let mid = heading.rotated(by);
    let chord = distance * sinc;
    let end = mid.rotated(by);
    // One Newton step back onto the unit circle: rounding cannot build up.
    let k = 1.5 - 0.5 * (end.sin * end.sin + end.cos * end.cos);
    let end = Heading { sin: end.sin * k, cos: end.cos * k };
    (Pose { x: pose.x + chord * mid.cos, y: pose.y + chord * mid.sin, theta: wrap_angle(pose.theta + turn) }, end)
}

/// Centre of the collision body of a robot at `pose`.
pub fn body_centre(pose: &Pose) -> [f64; 2] {
    body_centre_at(pose, Heading::of(pose.theta))
}

/// [`body_centre`] for a pose whose heading is known.
#[inline]
pub fn body_centre_at(pose: &Pose, heading: Heading) -> [f64; 2] {
    [pose.x + BODY_OFFSET * heading.cos, pose.y + BODY_OFFSET * heading.sin]
}

/// `pose` expressed in the frame of `origin` (where the robot started): the
/// quantity odometry estimates.
pub fn relative_pose(origin: &Pose, pose: &Pose) -> Pose {
    let (s, c) = origin.theta.sin_cos();
    let (dx, dy) = (pose.x - origin.x, pose.y - origin.y);
    Pose { x: c * dx + s * dy, y: -s * dx + c * dy, theta: wrap_angle(pose.theta - origin.theta) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn straight_line_and_turn_in_place() {
        let p = integrate(Pose { x: 1.0, y: 2.0, theta: PI / 2.0 }, 0.1, 0.1, WHEEL_BASE);
        assert!((p.x - 1.0).abs() < 1e-15 && (p.y - 2.1).abs() < 1e-15 && (p.theta - PI / 2.0).abs() < 1e-15);
        let q = integrate(Pose::default(), -0.01, 0.01, WHEEL_BASE);
        assert_eq!((q.x, q.y), (0.0, 0.0));
        assert!((q.theta - 0.02 / WHEEL_BASE).abs() < 1e-15);
    }

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn front_sensors_lie_on_the_offset_body() {
        for (x, y) in [(0.0148, 0.063), (0.0488, 0.0454), (0.0656, 0.0155)] {
            let r = ((x - BODY_OFFSET).powi(2) + y * y).sqrt();
            assert!((r - BODY_RADIUS).abs() < 2e-4, "{r}");
        }
    }

    proptest! {
        #[test]
        fn substeps_do_not_change_the_arc(
            theta in -3.1f64..3.1, left in -0.01f64..0.01, right in -0.01f64..0.01, n in 1usize..20,
        ) {
            let start = Pose { x: 0.3, y: -0.2, theta };
            let whole = integrate(start, left, right, WHEEL_BASE);
            let mut cut = start;
            for _ in 0..n {
                cut = integrate(cut, left / n as f64, right / n as f64, WHEEL_BASE);
            }
            prop_assert!((whole.x - cut.x).abs() < 1e-12 && (whole.y - cut.y).abs() < 1e-12);
            prop_assert!(wrap_angle(whole.theta - cut.theta).abs() < 1e-12);
        }

        #[test]
        fn relative_pose_inverts_a_rigid_motion(ox in -5.0f64..5.0, oy in -5.0f64..5.0, ot in -3.1f64..3.1,
                                                 x in -1.0f64..1.0, y in -1.0f64..1.0, t in -3.1f64..3.1) {
            let origin = Pose { x: ox, y: oy, theta: ot };
            let (s, c) = ot.sin_cos();
            let world = Pose { x: ox + c * x - s * y, y: oy + s * x + c * y, theta: wrap_angle(ot + t) };
            let rel = relative_pose(&origin, &world);
            prop_assert!((rel.x - x).abs() < 1e-9 && (rel.y - y).abs() < 1e-9 && wrap_angle(rel.theta - t).abs() < 1e-9);
        }
    }
}
