//! The neuron math every learnable controller shares: the artificial neuron
//! of equation 3.5, the sigmoid of equation 3.6 (repeated as 7.5), the linear
//! unit of the Braitenberg controllers (equations 7.1-7.4), and the mapping
//! from a sigmoid output to a normalised wheel speed.

/// Equation 3.6 (and 7.5): the logistic sigmoid `s(x) = 1 / (1 + e^-x)`,
/// the activation function of every non-linear unit in the thesis.
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The weighted sum inside a unit: `w0 + sum_i x_i * w_i`, where `bias` is
/// `w0` (the weight of the constant bias input) and `weights[i]` multiplies
/// `inputs[i]`. This is the argument of `s` in equation 3.5 and the whole
/// output of a linear (Braitenberg) unit, equations 7.1-7.4.
///
/// `weights` and `inputs` must have the same length; only the common prefix
/// is used if they do not (a debug assertion catches the mistake in tests).
pub fn weighted_sum(bias: f64, weights: &[f64], inputs: &[f64]) -> f64 {
    debug_assert_eq!(weights.len(), inputs.len(), "one weight per input");
    bias + weights.iter().zip(inputs).map(|(w, x)| w * x).sum::<f64>()
}

/// Equation 3.5: a sigmoid neuron, `y = s(w0 + sum_i x_i * w_i)`, output in
/// (0, 1).
pub fn neuron(bias: f64, weights: &[f64], inputs: &[f64]) -> f64 {
    sigmoid(weighted_sum(bias, weights, inputs))
}

/// Maps a sigmoid output in (0, 1) to a normalised wheel speed in (-1, 1):
/// `v = 2 s - 1`.
///
/// The thesis writes the wheel speed as the sigmoid output itself (equations
/// 4.5, 7.6, 7.7, 9.8, 9.9) without saying how (0, 1) becomes a signed speed,
/// but its robots do drive backwards with these controllers: the best ann24
/// solutions go "back and forth between walls in a straight line, reversing
/// the direction of motion" (section 5.3) and equation 6.1 exists to penalise
/// going backwards. A speed confined to (0, 1) could never reverse, so the
/// output must span both directions; `2 s - 1` is the affine map that sends
/// the sigmoid's range onto [-1, 1] with `s = 1/2` (zero net input) meaning a
/// stopped wheel.
pub fn sigmoid_to_speed(s: f64) -> f64 {
    2.0 * s - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigmoid_known_values() {
        assert_eq!(sigmoid(0.0), 0.5);
        // s(ln 3) = 1 / (1 + 1/3) = 0.75
        assert!((sigmoid(3f64.ln()) - 0.75).abs() < 1e-15);
        assert!((sigmoid(-3f64.ln()) - 0.25).abs() < 1e-15);
        assert_eq!(sigmoid(1000.0), 1.0);
        assert_eq!(sigmoid(-1000.0), 0.0);
    }

    #[test]
    fn neuron_is_sigmoid_of_biased_weighted_sum() {
        // 0.5 + 2*0.25 + (-1)*1 = 0  =>  s(0) = 0.5
        assert_eq!(weighted_sum(0.5, &[2.0, -1.0], &[0.25, 1.0]), 0.0);
        assert_eq!(neuron(0.5, &[2.0, -1.0], &[0.25, 1.0]), 0.5);
        assert_eq!(weighted_sum(1.5, &[], &[]), 1.5);
    }

    #[test]
    fn speed_map_spans_both_directions() {
        assert_eq!(sigmoid_to_speed(0.5), 0.0);
        assert_eq!(sigmoid_to_speed(0.75), 0.5);
        assert_eq!(sigmoid_to_speed(0.25), -0.5);
        assert_eq!(sigmoid_to_speed(1.0), 1.0);
        assert_eq!(sigmoid_to_speed(0.0), -1.0);
    }
}
