//! Motor dynamics: how each wheel's actual speed follows its command.
//!
//! A Khepera III wheel is driven by a velocity-controlled DC motor with a
//! torque limit, on a body with mass, so a commanded speed is not reached at
//! once. The thesis' simulations ran in Webots, whose `Khepera3.proto` gives
//! (`shared/reference/khepera3.md`, section "Motor dynamics"): a maximum
//! motor torque of 0.057 N m, wheels of radius 0.0212 m, a body of 0.69 kg
//! and two wheels of 0.01 kg. Without a model the wheels reverse within one
//! 32 ms control step (15.6 m/s^2), which lets a recurrent controller score
//! the full speed factor of equation 4.2 by vibrating in place.
//!
//! # The torque-limited model (the default)
//! The motor's velocity controller pushes with its full torque until the
//! wheel turns at the commanded speed, so the wheel's surface speed moves
//! towards the command at a constant acceleration
//!
//! ```text
//! a_max = tau_max / (r * m / 2) = 0.057 / (0.0212 * 0.355) = 7.57 m/s^2
//! ```
//!
//! Each wheel carries half the mass. That is exact for straight-line motion
//! (both wheels push the body, a = 2 F / m) and close for turning in place:
//! the body's moment of inertia about the axle, about m R^2 / 2 = 1.45e-3
//! kg m^2 for a uniform disc of the collision radius, is within 3 % of
//! m (b / 2)^2 = 1.49e-3 kg m^2, the value for which the two wheels
//! accelerate independently. The wheels' own inertia (0.01 kg each, an
//! equivalent mass of 0.005 kg at the rim) is neglected, and so is traction:
//! a robot whose wheels slip against a wall is modelled by [`crate::contacts`].
//! A step command from rest reaches 0.25 m/s in 33 ms; a full reversal
//! from +0.25 to -0.25 m/s takes 66 ms, more than two control steps.
//!
//! # The first-order lag (an option)
//! `v' = (v_cmd - v) / tau`: the speed approaches the command exponentially,
//! as a motor limited by its back-EMF rather than its current would. Its
//! default time constant, 0.033 s, gives a full-speed step command the same
//! initial acceleration as the torque limit (0.25 / 7.57 s); no public
//! measurement of the Khepera III's wheel response was found.
//!
//! # The ideal model
//! The commanded speed takes effect at once, as before this module existed:
//! for comparison with earlier results only.
//!
//! All three models are integrated in closed form: [`MotorConfig::distance`]
//! is the exact wheel travel between two instants of a control step, so the
//! result does not depend on how the world cuts a step into sub-steps.

use serde::{Deserialize, Serialize};

use crate::ArenaError;
use crate::robot::WHEEL_RADIUS;

/// Maximum torque of each wheel's motor, N m (Webots `Khepera3.proto`,
/// `RotationalMotor.maxTorque`).
pub const KHEPERA3_MAX_TORQUE: f64 = 0.057;

/// Mass the two motors accelerate, kg: the body's 0.69 kg and the two
/// wheels' 0.01 kg each (Webots `Khepera3.proto`).
pub const KHEPERA3_MASS: f64 = 0.71;

/// How a wheel's actual speed follows its commanded speed.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MotorModel {
    /// The command takes effect within the step (no dynamics): today's
    /// behaviour before motor dynamics, for comparison.
    Ideal,
    /// Constant acceleration at the motor's torque limit until the command
    /// is reached (the Webots model the thesis simulated).
    #[default]
    TorqueLimited,
    /// Exponential approach with time constant `time-constant`.
    FirstOrder,
}

/// The `[arena.motors]` section: the motor model and its parameters.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct MotorConfig {
    pub model: MotorModel,
    /// Largest torque of each motor, N m (torque-limited model).
    pub max_torque: f64,
    /// Mass of the robot, kg (torque-limited model); each wheel accelerates
    /// half of it.
    pub mass: f64,
    /// Time constant of the first-order lag, seconds.
    pub time_constant: f64,
}

impl Default for MotorConfig {
    fn default() -> Self {
        MotorConfig {
            model: MotorModel::TorqueLimited,
            max_torque: KHEPERA3_MAX_TORQUE,
            mass: KHEPERA3_MASS,
            time_constant: crate::robot::MAX_WHEEL_SPEED * KHEPERA3_MASS * WHEEL_RADIUS / (2.0 * KHEPERA3_MAX_TORQUE),
        }
    }
}

impl MotorConfig {
    /// The ideal motors: commands take effect at once.
    pub fn ideal() -> Self {
        MotorConfig { model: MotorModel::Ideal, ..MotorConfig::default() }
    }

    /// A first-order lag of time constant `tau` seconds.
    pub fn first_order(tau: f64) -> Self {
        MotorConfig { model: MotorModel::FirstOrder, time_constant: tau, ..MotorConfig::default() }
    }

    /// Largest acceleration of a wheel's surface, m/s^2, under the torque
    /// limit: `max_torque / (WHEEL_RADIUS * mass / 2)` (7.57 for the
    /// Khepera III).
    pub fn max_acceleration(&self) -> f64 {
        self.max_torque / (WHEEL_RADIUS * self.mass / 2.0)
    }

    /// Checks every parameter the chosen model uses; the error names the
    /// field and its value.
    pub fn validate(&self) -> Result<(), ArenaError> {
        let positive = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ArenaError::InvalidConfig { field, problem: format!("is {value}, must be positive and finite") })
            }
        };
        match self.model {
            MotorModel::Ideal => Ok(()),
            MotorModel::TorqueLimited => {
                positive("motors.max-torque", self.max_torque)?;
                positive("motors.mass", self.mass)
            }
            MotorModel::FirstOrder => positive("motors.time-constant", self.time_constant),
        }
    }

    /// The model with its constants worked out, for the world's hot loop.
    pub fn prepare(&self) -> Motors {
        let accel = self.max_acceleration();
        Motors { model: self.model, accel, inverse_accel: 1.0 / accel, tau: self.time_constant }
    }

    /// How a wheel whose speed is `v0` moves over the next instants with the
    /// command at `target` (both m/s).
    pub fn ramp(&self, v0: f64, target: f64) -> Ramp {
        self.prepare().ramp(v0, target)
    }

    /// The wheel speed `t` seconds after it was `v0` with the command at
    /// `target` (both m/s), `t >= 0`.
    pub fn speed_after(&self, v0: f64, target: f64, t: f64) -> f64 {
        self.ramp(v0, target).speed(t)
    }

    /// How far the wheel's surface travels between `t0` and `t1` seconds
    /// (`0 <= t0 <= t1`) after its speed was `v0` with the command at
    /// `target`, metres: the integral of [`speed_after`](Self::speed_after).
    pub fn distance(&self, v0: f64, target: f64, t0: f64, t1: f64) -> f64 {
        let ramp = self.ramp(v0, target);
        match ramp {
            Ramp::Constant { target } => target * (t1 - t0),
            _ => ramp.position(t1) - ramp.position(t0),
        }
    }
}

/// A [`MotorConfig`] ready to use: what a step needs per wheel, with no
/// division.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motors {
    model: MotorModel,
    accel: f64,
    inverse_accel: f64,
    tau: f64,
}

impl Motors {
    /// How a wheel whose speed is `v0` moves over the next instants with the
    /// command at `target` (both m/s): what a step needs, computed once.
    #[inline]
    pub fn ramp(&self, v0: f64, target: f64) -> Ramp {
        if v0 == target {
            return Ramp::Constant { target };
        }
        match self.model {
            MotorModel::Ideal => Ramp::Constant { target },
            MotorModel::TorqueLimited => {
                let gap = target - v0;
                // The time at which the command is reached.
                Ramp::Linear { v0, target, accel: self.accel.copysign(gap), reach: gap.abs() * self.inverse_accel }
            }
            MotorModel::FirstOrder => Ramp::Exponential { target, gap: v0 - target, tau: self.tau },
        }
    }
}

/// A wheel's motion from a given instant under a constant command: its
/// speed and travel `t` seconds later, in closed form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ramp {
    /// At the command at once (ideal motors).
    Constant { target: f64 },
    /// At constant acceleration `accel` (signed) until the command is
    /// reached, `reach` seconds later (torque-limited motors).
    Linear { v0: f64, target: f64, accel: f64, reach: f64 },
    /// Exponentially towards the command, `gap` = v0 - target (first-order
    /// lag of time constant `tau`).
    Exponential { target: f64, gap: f64, tau: f64 },
}

impl Ramp {
    /// The speed after `t` seconds, m/s.
    #[inline]
    pub fn speed(&self, t: f64) -> f64 {
        match *self {
            Ramp::Constant { target } => target,
            Ramp::Linear { v0, target, accel, reach } => {
                if t >= reach {
                    target
                } else {
                    v0 + accel * t
                }
            }
            Ramp::Exponential { target, gap, tau } => target + gap * (-t / tau).exp(),
        }
    }

    /// The travel from 0 to `t` seconds, metres.
    #[inline]
    pub fn position(&self, t: f64) -> f64 {
        match *self {
            Ramp::Constant { target } => target * t,
            Ramp::Linear { v0, target, accel, reach } => {
                let ramp = if t < reach { t } else { reach };
                v0 * ramp + 0.5 * accel * ramp * ramp + target * (t - ramp)
            }
            Ramp::Exponential { target, gap, tau } => target * t + gap * tau * (1.0 - (-t / tau).exp()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::MAX_WHEEL_SPEED;
    use proptest::prelude::*;

    #[test]
    fn the_khepera_accelerates_at_7_6_m_per_s2() {
        let a = MotorConfig::default().max_acceleration();
        assert!((a - 7.57).abs() < 0.01, "{a}");
        // The first-order default starts a full-speed step at the same rate.
        let m = MotorConfig::first_order(MotorConfig::default().time_constant);
        let early = m.speed_after(0.0, MAX_WHEEL_SPEED, 1e-6) / 1e-6;
        assert!((early - a).abs() / a < 1e-3, "{early}");
    }

    #[test]
    fn ideal_motors_reach_the_command_at_once() {
        let m = MotorConfig::ideal();
        assert_eq!(m.speed_after(-0.25, 0.25, 0.001), 0.25);
        assert_eq!(m.distance(-0.25, 0.25, 0.0, 0.032), 0.25 * 0.032);
    }

    #[test]
    fn torque_limited_ramp_by_hand() {
        let m = MotorConfig::default();
        let a = m.max_acceleration();
        // Half way to the command: v = a t, x = a t^2 / 2.
        let t = 0.01;
        assert!((m.speed_after(0.0, 0.25, t) - a * t).abs() < 1e-15);
        assert!((m.distance(0.0, 0.25, 0.0, t) - 0.5 * a * t * t).abs() < 1e-15);
        // Past the reach time the wheel turns at the command.
        let reach = 0.25 / a;
        assert_eq!(m.speed_after(0.0, 0.25, 0.1), 0.25);
        let x = m.distance(0.0, 0.25, 0.0, 0.1);
        assert!((x - (0.5 * 0.25 * reach + 0.25 * (0.1 - reach))).abs() < 1e-15, "{x}");
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let m = MotorConfig { max_torque: -1.0, ..MotorConfig::default() };
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("motors.max-torque") && e.contains("-1"), "{e}");
        let m = MotorConfig { model: MotorModel::FirstOrder, time_constant: f64::NAN, ..MotorConfig::default() };
        assert!(m.validate().unwrap_err().to_string().contains("motors.time-constant"));
        // A model does not check what it does not use.
        assert!(MotorConfig { max_torque: 0.0, ..MotorConfig::ideal() }.validate().is_ok());
    }

    proptest! {
        /// The travel over a step does not depend on how it is cut, and the
        /// speed stays between where it was and the command.
        #[test]
        fn distance_is_additive_and_speed_bounded(
            v0 in -0.3f64..0.3, target in -0.3f64..0.3, split in 0.0f64..1.0, model in 0usize..3,
        ) {
            let m = [MotorConfig::ideal(), MotorConfig::default(), MotorConfig::first_order(0.02)][model];
            let dt = 0.032;
            let whole = m.distance(v0, target, 0.0, dt);
            let cut = m.distance(v0, target, 0.0, split * dt) + m.distance(v0, target, split * dt, dt);
            prop_assert!((whole - cut).abs() < 1e-15);
            let v = m.speed_after(v0, target, split * dt);
            prop_assert!(v >= v0.min(target) - 1e-15 && v <= v0.max(target) + 1e-15);
        }

        /// A numerical integral of the speed agrees with the closed form.
        #[test]
        fn distance_integrates_the_speed(v0 in -0.3f64..0.3, target in -0.3f64..0.3, model in 1usize..3) {
            let m = [MotorConfig::ideal(), MotorConfig::default(), MotorConfig::first_order(0.02)][model];
            let (dt, n) = (0.032, 4000);
            let h = dt / n as f64;
            let sum: f64 = (0..n).map(|k| m.speed_after(v0, target, (k as f64 + 0.5) * h) * h).sum();
            prop_assert!((sum - m.distance(v0, target, 0.0, dt)).abs() < 1e-8);
        }
    }
}
