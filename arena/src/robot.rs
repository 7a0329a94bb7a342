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

/// sin(x) / x, accurate near 0.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 { 1.0 - x * x / 6.0 } else { x.sin() / x }
}

/// Differential-drive kinematics: the pose after the left and right wheels
/// roll `left` and `right` metres with constant speeds. Exact for constant
/// wheel speeds (the axle midpoint follows a circular arc, or a straight line
/// when the wheels travel equally), so the result does not depend on how a
/// step is cut into sub-steps.
pub fn integrate(pose: Pose, left: f64, right: f64, wheel_base: f64) -> Pose {
    let distance = 0.5 * (left + right);
    let turn = (right - left) / wheel_base;
    let half = 0.5 * turn;
    // Chord of the arc: length distance * sinc(turn / 2), direction the mean
    // of the initial and final headings.
    let chord = distance * sinc(half);
    let (s, c) = (pose.theta + half).sin_cos();
    Pose { x: pose.x + chord * c, y: pose.y + chord * s, theta: wrap_angle(pose.theta + turn) }
}

/// Centre of the collision body of a robot at `pose`.
pub fn body_centre(pose: &Pose) -> [f64; 2] {
    let (s, c) = pose.theta.sin_cos();
    [pose.x + BODY_OFFSET * c, pose.y + BODY_OFFSET * s]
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
