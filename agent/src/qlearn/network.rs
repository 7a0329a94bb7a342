//! The Q-network of section 8.2.2's second approach (table 8.3, figure
//! 8.2): 9 continuous inputs, 18 sigmoid hidden units, 9 sigmoid outputs
//! (the Q-values of the 3 x 3 actions), fully connected, with a bias per
//! unit, trained by backpropagation on the selected action only.

use protocol::{IR_SENSORS, SimRng};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::controllers::neuron::neuron;

/// Hidden units (figure 8.2).
pub const HIDDEN: usize = 18;
/// Outputs: one Q-value per action, three speed levels per wheel.
pub const OUTPUTS: usize = 9;
/// Weights per hidden unit: its bias, then one per input.
const HIDDEN_WIDTH: usize = IR_SENSORS + 1;
/// Weights per output unit: its bias, then one per hidden unit.
const OUTPUT_WIDTH: usize = HIDDEN + 1;
/// Every weight: 18 x 10 + 9 x 19 = 351, the greedy policy's parameters.
pub const NETWORK_PARAMS: usize = HIDDEN * HIDDEN_WIDTH + OUTPUTS * OUTPUT_WIDTH;

/// The half-width of the initial weights' uniform range (see the module
/// documentation of `qlearn`).
pub const INITIAL_RANGE: f64 = 0.5;

/// The weights, hidden units first (each its bias then its 9 input
/// weights), then the outputs (each its bias then its 18 hidden weights):
/// the order of every controller's parameters, `w0` first.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct QNetwork {
    w: Vec<f64>,
}

impl QNetwork {
    /// Weights uniform in [-[`INITIAL_RANGE`], [`INITIAL_RANGE`]].
    pub fn random(rng: &mut SimRng) -> Self {
        Self { w: (0..NETWORK_PARAMS).map(|_| rng.random_range(-INITIAL_RANGE..=INITIAL_RANGE)).collect() }
    }

    /// The network with these weights; `None` unless there are
    /// [`NETWORK_PARAMS`] of them.
    pub fn from_params(params: &[f64]) -> Option<Self> {
        (params.len() == NETWORK_PARAMS).then(|| Self { w: params.to_vec() })
    }

    pub fn params(&self) -> &[f64] {
        &self.w
    }

    fn hidden_unit(&self, h: usize) -> &[f64] {
        &self.w[h * HIDDEN_WIDTH..(h + 1) * HIDDEN_WIDTH]
    }

    fn output_unit(&self, o: usize) -> &[f64] {
        let base = HIDDEN * HIDDEN_WIDTH + o * OUTPUT_WIDTH;
        &self.w[base..base + OUTPUT_WIDTH]
    }

    fn hidden(&self, x: &[f64; IR_SENSORS]) -> [f64; HIDDEN] {
        std::array::from_fn(|h| {
            let u = self.hidden_unit(h);
            neuron(u[0], &u[1..], x)
        })
    }

    /// The Q-values of the nine actions for readings `x` (equation 3.5 in
    /// both layers).
    pub fn forward(&self, x: &[f64; IR_SENSORS]) -> [f64; OUTPUTS] {
        let hidden = self.hidden(x);
        std::array::from_fn(|o| {
            let u = self.output_unit(o);
            neuron(u[0], &u[1..], &hidden)
        })
    }

    /// The gradient, with respect to every weight, of the squared error
    /// `(target - Q(x, action))^2 / 2` of the selected output alone (the
    /// others' targets are their own values, so their error is 0).
    pub fn gradient(&self, x: &[f64; IR_SENSORS], action: usize, target: f64) -> Vec<f64> {
        let hidden = self.hidden(x);
        let out = self.output_unit(action);
        let q = neuron(out[0], &out[1..], &hidden);
        // dE/dnet of the output: -(target - q) s'(net), s' = q (1 - q).
        let delta = -(target - q) * q * (1.0 - q);
        let mut g = vec![0.0; NETWORK_PARAMS];
        let base = HIDDEN * HIDDEN_WIDTH + action * OUTPUT_WIDTH;
        g[base] = delta;
        for h in 0..HIDDEN {
            g[base + 1 + h] = delta * hidden[h];
            // Back through the output's weight to hidden unit h.
            let delta_h = delta * out[1 + h] * hidden[h] * (1.0 - hidden[h]);
            let hb = h * HIDDEN_WIDTH;
            g[hb] = delta_h;
            for (i, &xi) in x.iter().enumerate() {
                g[hb + 1 + i] = delta_h * xi;
            }
        }
        g
    }

    /// One backpropagation step towards `target` for the selected action
    /// (the error `target - Q` is equation 8.5's `Q_new - Q_old`; the step
    /// size is 1, see the module documentation).
    pub fn train(&mut self, x: &[f64; IR_SENSORS], action: usize, target: f64) {
        let g = self.gradient(x, action, target);
        for (w, d) in self.w.iter_mut().zip(g) {
            *w -= d;
        }
    }

    /// The selected output's pre-activation (for tests of saturation).
    #[cfg(test)]
    fn net_of(&self, x: &[f64; IR_SENSORS], action: usize) -> f64 {
        let hidden = self.hidden(x);
        let u = self.output_unit(action);
        crate::controllers::neuron::weighted_sum(u[0], &u[1..], &hidden)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Stream, rng_for};

    fn net(seed: u64) -> QNetwork {
        QNetwork::random(&mut rng_for(seed, Stream::QLearning, 0, u64::MAX))
    }

    #[test]
    fn shape_of_figure_8_2() {
        assert_eq!(NETWORK_PARAMS, 351);
        let n = net(1);
        assert!(n.params().iter().all(|w| w.abs() <= INITIAL_RANGE));
        assert_ne!(n, net(2));
        assert_eq!(n, net(1));
        let q = n.forward(&[0.3; 9]);
        assert!(q.iter().all(|&v| v > 0.0 && v < 1.0), "{q:?}");
        assert!(n.net_of(&[0.3; 9], 0).abs() < 10.0);
        assert_eq!(QNetwork::from_params(n.params()), Some(n.clone()));
        assert_eq!(QNetwork::from_params(&[0.0; 350]), None);
    }

    /// The analytic gradient against central finite differences of the
    /// loss, for every weight, on a few inputs, actions and targets.
    #[test]
    fn backpropagation_matches_finite_differences() {
        let loss = |n: &QNetwork, x: &[f64; 9], a: usize, y: f64| 0.5 * (y - n.forward(x)[a]).powi(2);
        let cases: [([f64; 9], usize, f64); 3] =
            [([0.0, 0.1, 0.9, 0.3, 0.0, 0.0, 0.5, 1.0, 0.2], 4, 0.9), ([1.0; 9], 0, 0.05), ([0.0; 9], 8, 0.6)];
        for (seed, (x, a, y)) in cases.into_iter().enumerate() {
            let n = net(seed as u64 + 10);
            let g = n.gradient(&x, a, y);
            let h = 1e-6;
            for (i, analytic) in g.iter().enumerate() {
                let (mut up, mut down) = (n.clone(), n.clone());
                up.w[i] += h;
                down.w[i] -= h;
                let numeric = (loss(&up, &x, a, y) - loss(&down, &x, a, y)) / (2.0 * h);
                assert!((numeric - analytic).abs() < 1e-8, "weight {i}: analytic {analytic}, numeric {numeric}");
            }
        }
    }

    #[test]
    fn training_moves_only_the_selected_output_towards_its_target() {
        let mut n = net(3);
        let x = [0.2, 0.0, 0.0, 0.7, 0.0, 0.1, 0.0, 0.0, 0.4];
        let before = n.forward(&x);
        let target = (before[2] + 0.3).min(0.99);
        for _ in 0..50 {
            n.train(&x, 2, target);
        }
        let after = n.forward(&x);
        assert!((after[2] - target).abs() < (before[2] - target).abs() / 2.0, "{} -> {}", before[2], after[2]);
        // The output weights of the other actions did not move.
        for o in (0..OUTPUTS).filter(|&o| o != 2) {
            assert_eq!(n.output_unit(o), net(3).output_unit(o));
        }
    }
}
