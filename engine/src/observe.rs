//! What the engine shows its observers (progress, trajectories, tests).

use arena::GroundTruth;
use arena::machine::StepWatch;
use protocol::{RoundEnd, RoundReport, SensorReading, WheelCommand};

/// What happened in one round, for observers (progress bars, trajectories).
pub struct RoundSummary<'a> {
    pub round: u64,
    pub end: &'a RoundEnd,
    pub reports: &'a [RoundReport],
    /// The swarm's history so far.
    pub history: &'a [agent::optim::IterationRecord],
    /// Evaluations run for the optimiser so far.
    pub evaluations: u64,
    /// Simulated seconds so far.
    pub simulated_seconds: f64,
}

/// Receives what the engine does, for progress, logs and trajectories.
pub trait Observer {
    /// Whether [`step`](Self::step) wants to be called (it costs a little on
    /// the hot path).
    fn wants_steps(&self) -> bool {
        false
    }
    /// At every control step, before it is applied: the arena's ground truth
    /// (for trajectories; the agents never see it), the readings the robots
    /// were given and the commands they answered.
    fn step(&mut self, _truth: &GroundTruth, _readings: &[SensorReading], _commands: &[WheelCommand]) {}
    /// After every round. Return `false` to stop the run.
    fn round(&mut self, _summary: &RoundSummary<'_>) -> bool {
        true
    }
}

/// An observer that does nothing.
pub struct Quiet;
impl Observer for Quiet {}

/// The arena's view of an observer that watches steps.
pub(crate) struct Steps<'a>(pub(crate) &'a mut dyn Observer);
impl StepWatch for Steps<'_> {
    fn step(&mut self, truth: &GroundTruth, readings: &[SensorReading], commands: &[WheelCommand]) {
        self.0.step(truth, readings, commands);
    }
}
