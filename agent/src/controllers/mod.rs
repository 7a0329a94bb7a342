//! Controllers: functions from a robot's sensor readings (and their own
//! internal state) to normalised wheel speeds.
//!
//! Every controller implements [`Controller`]. Fixed, hand-made controllers
//! used to look at the world live in [`fixed`].

use protocol::SensorReading;

pub mod fixed;

/// Normalised wheel speeds, each in [-1, 1] (1 is the thesis' 0.25 m/s).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct WheelSpeeds {
    pub left: f64,
    pub right: f64,
}

impl WheelSpeeds {
    pub fn new(left: f64, right: f64) -> Self {
        Self { left, right }
    }

    /// Both speeds clamped to [-1, 1]; NaN becomes 0 (a stopped wheel), so a
    /// controller can never command an impossible speed.
    pub fn clamped(self) -> Self {
        let c = |v: f64| if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) };
        Self { left: c(self.left), right: c(self.right) }
    }
}

/// A robot controller.
pub trait Controller: Send {
    /// Number of learnable parameters (the dimension D of the search space).
    fn param_count(&self) -> usize;

    /// Clears internal state (recurrent outputs, memories) before an
    /// evaluation starts.
    fn reset(&mut self);

    /// Maps one control step's reading to the wheel speeds for the next step.
    /// The result is always within [-1, 1].
    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds;
}
