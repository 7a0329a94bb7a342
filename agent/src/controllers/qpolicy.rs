//! The greedy policies of section 8.2.2's Q-learners, frozen: what a
//! Q-learning run hands over as its result and what its final evaluation
//! runs ("the learnt greedy policy, frozen"). The parameters are the
//! learnt Q-function itself: the table (`q-table`, 512 x 25 values,
//! state-major) or the network's weights (`q-network`, 351).

use protocol::SensorReading;

use super::discrete::SpeedLevels;
use super::{Controller, WheelSpeeds};
use crate::qlearn::{QNetwork, QTable, action_speeds, binary_state, greedy};

/// A Q-table's greedy policy: in the reading's binary state, the action
/// with the largest Q-value.
#[derive(Clone, Debug, PartialEq)]
pub struct QTableGreedy {
    pub table: QTable,
}

impl Controller for QTableGreedy {
    fn param_count(&self) -> usize {
        crate::qlearn::TABLE_PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let a = greedy(self.table.values(binary_state(&reading.ir)));
        action_speeds(SpeedLevels::Five, a)
    }
}

/// A Q-network's greedy policy: the action whose output is largest for the
/// reading.
#[derive(Clone, Debug, PartialEq)]
pub struct QNetworkGreedy {
    pub network: QNetwork,
}

impl Controller for QNetworkGreedy {
    fn param_count(&self) -> usize {
        crate::qlearn::NETWORK_PARAMS
    }

    fn reset(&mut self) {}

    fn step(&mut self, reading: &SensorReading) -> WheelSpeeds {
        let a = greedy(&self.network.forward(&reading.ir));
        action_speeds(SpeedLevels::Three, a)
    }
}
