//! Controllers: functions from a robot's sensor readings (and their own
//! internal state) to normalised wheel speeds.
//!
//! Every controller implements [`Controller`]. Fixed, hand-made controllers
//! used to look at the world live in [`fixed`]. The learnable architectures
//! of the thesis are named by [`ControllerKind`], which builds them from a
//! parameter vector:
//!
//! * [`braitenberg`]: brait2a, brait2b, brait10, brait20 (equations 7.1-7.4);
//! * [`discrete`]: the DD and CD variants of brait20 (section 8.2.1);
//! * [`ann`]: ann20 and ann24 (equations 7.6, 4.5 / 7.7);
//! * [`flocking`]: flock26 and flock50 (equations 9.8-9.9, section 9.3.1);
//! * [`potential_field`]: the hand-tuned baseline of section 11.5, a kind
//!   with parameters that are set, not learnt ([`ControllerKind::learnable`]);
//! * [`qpolicy`]: the greedy policies of the Q-learners of section 8.2.2
//!   (`q-table`, `q-network`), whose parameters are the learnt Q-function.
//!
//! Shared pieces live in one place each: the neuron and sigmoid (equations
//! 3.5, 3.6) in [`neuron`], the IR sensor grouping (figures 7.1, 7.4) in
//! [`ir_groups`], the range-and-bearing sectors and mean heading (sections
//! 9.1.2, 9.3.1) in [`rab_sectors`].

use protocol::SensorReading;

pub mod ann;
pub mod braitenberg;
pub mod discrete;
pub mod fixed;
pub mod flocking;
pub mod ir_groups;
pub mod kind;
pub mod neuron;
pub mod potential_field;
pub mod qpolicy;
pub mod rab_sectors;

pub use kind::{ControllerError, ControllerKind};
/// Normalised wheel speeds, each in [-1, 1]: the output of every controller.
pub use protocol::WheelSpeeds;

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
