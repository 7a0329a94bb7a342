//! Every source of noise in the simulated world, with its magnitude.
//!
//! The thesis lists the uncertainties of its evaluations (section 3.5.3):
//! proximity sensor noise, wheel slip, initial poses, obstacle positions and
//! the other robots. The first two are modelled here (the others come from
//! placement and the controllers); the range and bearing board adds its own
//! (section 9.1.3: "all with added noise"). All are on by default;
//! [`NoiseConfig::none`] switches them all off for tests.

use serde::{Deserialize, Serialize};

use crate::ArenaError;

pub(crate) mod gaussian;

/// Magnitudes of the noise sources. Zero switches a source off.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Scale of the IR sensors' measured noise: each raw reading gets
    /// Gaussian noise of standard deviation `ir * fraction(d) * raw(d)`, with
    /// the fraction measured on a real robot for each distance d (the lookup
    /// table of `shared/reference/khepera3.md`, from 0.1 % when touching to
    /// 24 % at 4 cm). Default 1.0: the table as measured.
    pub ir: f64,
    /// Motor noise: each step, each wheel turns at its commanded speed times
    /// a factor drawn uniformly in [1 - w, 1 + w]. The encoders see this
    /// noise, so it does not make odometry drift. Default 0.05 (Enki's wheel
    /// noise, `shared/reference/khepera3.md`).
    pub wheel_speed: f64,
    /// Wheel slip: each step, the distance each wheel moves the robot over the
    /// ground is the distance it turned times `1 + e`, e Gaussian of this
    /// standard deviation truncated at 3 sigma. The encoders do not see it, so
    /// odometry drifts from the truth. Default 0.02: assumed, the thesis
    /// names wheel slip as a noise source (section 3.5.3) without a value.
    /// With it, dead reckoning over a 40 s evaluation at 80 % speed (8 m)
    /// drifts by about 30 cm and 5 degrees rms (the `drift_statistics` test
    /// in `arena/tests/world.rs`), 4 % of the distance travelled: the order
    /// of magnitude of odometry on small differential robots.
    pub wheel_slip: f64,
    /// Encoder quantisation: the encoders count whole ticks of
    /// 2 pi / 2764 rad (0.048 mm of travel; K-Team manual). Default on.
    pub encoder_quantization: bool,
    /// Range and bearing board, range error: measured range = true range
    /// times `1 + e`, e Gaussian of this standard deviation. A neighbour is
    /// reported when its measured range is within 3.3 m. Default 0.1:
    /// assumed. The thesis states no accuracy for the board (its reference
    /// \[52\] characterises it); 10 % is a round figure for a range estimated
    /// from infrared signal strength.
    pub rab_range: f64,
    /// Range and bearing board, bearing error: Gaussian, standard deviation
    /// in radians. Default 0.1 (about 6 degrees): assumed, as `rab_range`.
    pub rab_bearing: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            ir: 1.0,
            wheel_speed: 0.05,
            wheel_slip: 0.02,
            encoder_quantization: true,
            rab_range: 0.1,
            rab_bearing: 0.1,
        }
    }
}

/// Wheel slip is truncated at this many standard deviations, so the
/// distance a robot can travel in one step is bounded.
pub const SLIP_TRUNCATION: f64 = 3.0;

impl NoiseConfig {
    /// No noise at all: sensors and wheels are ideal.
    pub fn none() -> Self {
        NoiseConfig {
            ir: 0.0,
            wheel_speed: 0.0,
            wheel_slip: 0.0,
            encoder_quantization: false,
            rab_range: 0.0,
            rab_bearing: 0.0,
        }
    }

    /// Checks that every magnitude is finite and sensible.
    pub fn validate(&self) -> Result<(), ArenaError> {
        let check = |field: &'static str, value: f64, max: f64| {
            if value.is_finite() && (0.0..=max).contains(&value) {
                Ok(())
            } else {
                Err(ArenaError::InvalidConfig { field, problem: format!("{value} is outside 0..={max}") })
            }
        };
        check("noise.ir", self.ir, 10.0)?;
        check("noise.wheel_speed", self.wheel_speed, 0.5)?;
        check("noise.wheel_slip", self.wheel_slip, 0.1)?;
        check("noise.rab_range", self.rab_range, 1.0)?;
        check("noise.rab_bearing", self.rab_bearing, std::f64::consts::PI)
    }

    /// Largest factor by which noise can lengthen a wheel's travel over the
    /// commanded distance.
    pub fn max_travel_factor(&self) -> f64 {
        (1.0 + self.wheel_speed) * (1.0 + SLIP_TRUNCATION * self.wheel_slip)
    }
}
