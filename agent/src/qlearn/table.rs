//! The Q-table of section 8.2.2's first approach (table 8.2): binary states
//! from the nine IR readings, 25 actions.

use protocol::IR_SENSORS;
use serde::{Deserialize, Serialize};

use super::q_target;
use crate::controllers::discrete::binarize;

/// States: nine binary sensors, 2^9 (not the thesis' "9^2", a typo).
pub const STATES: usize = 1 << IR_SENSORS;
/// Actions: five speed levels per wheel.
pub const ACTIONS: usize = 25;
/// The table's size, the greedy policy's parameter count.
pub const TABLE_PARAMS: usize = STATES * ACTIONS;

/// The state of a reading: sensor k thresholded at 0.5 (section 8.2.1's
/// [`binarize`]: "a predefined threshold to indicate safe and unsafe
/// zones") is bit k.
pub fn binary_state(ir: &[f64; IR_SENSORS]) -> usize {
    binarize(ir).iter().enumerate().map(|(k, &b)| (b as usize) << k).sum()
}

/// Q(s, a) for every state and action, state-major (`q[s * 25 + a]`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct QTable {
    q: Vec<f64>,
}

impl QTable {
    pub fn zeros() -> Self {
        Self { q: vec![0.0; TABLE_PARAMS] }
    }

    /// The table these values are, state-major; `None` unless there are
    /// [`TABLE_PARAMS`] of them.
    pub fn from_params(params: &[f64]) -> Option<Self> {
        (params.len() == TABLE_PARAMS).then(|| Self { q: params.to_vec() })
    }

    pub fn params(&self) -> &[f64] {
        &self.q
    }

    /// The Q-values of the 25 actions in state `s`.
    pub fn values(&self, s: usize) -> &[f64] {
        &self.q[s * ACTIONS..(s + 1) * ACTIONS]
    }

    /// Equation 8.5 for (`s`, `a`), `next_max` being `max_a' Q(s', a')`.
    pub fn update(&mut self, s: usize, a: usize, reward: f64, next_max: f64, alpha: f64, gamma: f64) {
        let cell = &mut self.q[s * ACTIONS + a];
        *cell = q_target(*cell, alpha, reward, gamma, next_max);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_are_the_thresholded_sensors_as_bits() {
        assert_eq!(binary_state(&[0.0; 9]), 0);
        assert_eq!(binary_state(&[1.0; 9]), STATES - 1);
        // Sensors 0 and 3 at or above 0.5, sensor 8 just below.
        assert_eq!(binary_state(&[0.5, 0.1, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0, 0.49]), 0b1001);
        assert_eq!(STATES, 512);
    }

    /// Equation 8.5 by hand on two states, gamma = 0.5:
    /// 1. Q(0,3) = (1-1) 0 + 1 (0.6 + 0.5 max Q(5,.) = 0) = 0.6 (alpha 1);
    /// 2. Q(5,7) = 0.5 0 + 0.5 (0.2 + 0.5 max Q(0,.) = 0.6) = 0.25 (alpha 0.5);
    /// 3. Q(0,3) = 0.5 0.6 + 0.5 (1.0 + 0.5 max Q(5,.) = 0.25) = 0.8625;
    /// 4. Q(5,7) = 0.7 0.25 + 0.3 (0.0 + 0.5 0.8625) = 0.304375 (alpha 0.3).
    #[test]
    fn update_matches_a_hand_computed_sequence() {
        let mut t = QTable::zeros();
        let max = |t: &QTable, s: usize| t.values(s).iter().copied().fold(f64::MIN, f64::max);
        let steps = [
            (0, 3, 0.6, 5, 1.0, 0.6),
            (5, 7, 0.2, 0, 0.5, 0.25),
            (0, 3, 1.0, 5, 0.5, 0.8625),
            (5, 7, 0.0, 0, 0.3, 0.304375),
        ];
        for (s, a, r, next, alpha, want) in steps {
            let next_max = max(&t, next);
            t.update(s, a, r, next_max, alpha, 0.5);
            assert!((t.values(s)[a] - want).abs() < 1e-12, "Q({s},{a}) = {}, want {want}", t.values(s)[a]);
        }
        // Nothing else moved.
        let moved = t.params().iter().filter(|&&v| v != 0.0).count();
        assert_eq!(moved, 2);
        assert_eq!(QTable::from_params(t.params()), Some(t.clone()));
        assert_eq!(QTable::from_params(&[0.0; 3]), None);
    }
}
