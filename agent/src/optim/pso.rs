//! How a particle moves (section 3.6.1): initialisation, and equations 3.7
//! and 3.8 with the velocity clamp.

use protocol::{SimRng, Stream, rng_for};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, Inconsistent};
use super::config::PsoConfig;

/// A particle's position in the search space and its velocity.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Motion {
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
}

/// The generator a particle uses when it starts (`iteration = 0`) and when it
/// moves at the end of iteration `t` (`iteration = t + 1`): it depends only on
/// the seed, the particle and the iteration, so which robot runs the particle
/// changes nothing.
pub fn particle_rng(seed: u64, particle: u32, iteration: u32) -> SimRng {
    rng_for(seed, Stream::Optimizer, particle as u64, iteration as u64)
}

impl Motion {
    /// Section 3.6.1: every component of the position, then of the velocity,
    /// uniform in the closed interval [-X_init, X_init].
    pub fn initial(pso: &PsoConfig, seed: u64, particle: u32) -> Self {
        let mut rng = particle_rng(seed, particle, 0);
        let x = pso.initial_range;
        let position = (0..pso.dimension).map(|_| rng.random_range(-x..=x)).collect();
        let velocity = (0..pso.dimension).map(|_| rng.random_range(-x..=x)).collect();
        Self { position, velocity }
    }

    /// Checks a restored motion: `dimension` finite components each.
    pub(crate) fn check(&self, dimension: usize) -> Result<(), Inconsistent> {
        checkpoint::ensure(
            self.position.len() == dimension
                && self.velocity.len() == dimension
                && self.position.iter().chain(&self.velocity).all(|v| v.is_finite()),
            || {
                format!(
                    "motion of {} / {} components, expected {dimension} finite ones",
                    self.position.len(),
                    self.velocity.len()
                )
            },
        )
    }

    /// Moves the particle at the end of iteration `iteration`.
    ///
    /// Equation 3.8: `v := w_I v + w_p r1 (x*_i - x) + w_n r2 (x*_n - x)`,
    /// with `x*_i` the personal best and `x*_n` the neighbourhood best, `r1`
    /// and `r2` fresh uniform numbers in [0, 1) per dimension; then each
    /// velocity component is clamped to [-X_init, X_init], and equation 3.7:
    /// `x := x + v`. Positions are not bounded. (The thesis' equation 3.8
    /// writes `x*_{i'}` in both terms, a typo: the text says the first term
    /// pulls towards the personal best and the second towards the
    /// neighbourhood's best.)
    pub fn step(&mut self, pso: &PsoConfig, seed: u64, particle: u32, iteration: u32, pbest: &[f64], nbest: &[f64]) {
        let mut rng = particle_rng(seed, particle, iteration + 1);
        let limit = pso.initial_range;
        for j in 0..self.position.len() {
            let (r1, r2): (f64, f64) = (rng.random(), rng.random());
            let x = self.position[j];
            let v = pso.inertia * self.velocity[j]
                + pso.personal_weight * r1 * (pbest[j] - x)
                + pso.neighbourhood_weight * r2 * (nbest[j] - x);
            let v = v.clamp(-limit, limit);
            self.velocity[j] = v;
            self.position[j] = x + v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn initial_state_is_in_range_and_reproducible() {
        let pso = PsoConfig::table_5_1_benchmark();
        let a = Motion::initial(&pso, 1, 3);
        assert_eq!(a, Motion::initial(&pso, 1, 3));
        assert_ne!(a, Motion::initial(&pso, 1, 4));
        assert_eq!(a.position.len(), 24);
        assert!(a.position.iter().chain(&a.velocity).all(|v| v.abs() <= 5.12));
    }

    #[test]
    fn step_follows_equations_3_7_and_3_8() {
        let pso = PsoConfig {
            dimension: 2,
            inertia: 0.5,
            personal_weight: 2.0,
            neighbourhood_weight: 1.0,
            initial_range: 3.0,
            ..PsoConfig::default()
        };
        let mut m = Motion { position: vec![0.0, 1.0], velocity: vec![1.0, -1.0] };
        let pbest = [1.0, 1.0];
        let nbest = [10.0, -10.0];
        m.step(&pso, 5, 2, 7, &pbest, &nbest);
        let mut rng = particle_rng(5, 2, 8);
        let (r1, r2): (f64, f64) = (rng.random(), rng.random());
        let v0 = (0.5 * 1.0 + 2.0 * r1 * 1.0 + 1.0 * r2 * 10.0).clamp(-3.0, 3.0);
        let (r1b, r2b): (f64, f64) = (rng.random(), rng.random());
        let v1 = (-0.5 + 2.0 * r1b * 0.0 + 1.0 * r2b * -11.0).clamp(-3.0, 3.0);
        assert_eq!(m.velocity, vec![v0, v1]);
        assert_eq!(m.position, vec![v0, 1.0 + v1]);
        // A particle sitting on both bests only keeps its inertia.
        let mut still = Motion { position: vec![2.0, 2.0], velocity: vec![0.2, -0.2] };
        still.step(&pso, 5, 2, 7, &[2.0, 2.0], &[2.0, 2.0]);
        assert_eq!(still.velocity, vec![0.1, -0.1]);
    }

    #[test]
    fn velocity_is_clamped_positions_are_not() {
        let pso = PsoConfig { dimension: 1, initial_range: 1.0, ..PsoConfig::default() };
        let mut m = Motion { position: vec![0.0], velocity: vec![1.0] };
        for t in 0..50 {
            m.step(&pso, 1, 0, t, &[100.0], &[100.0]);
            assert!(m.velocity[0].abs() <= 1.0);
        }
        assert!(m.position[0] > 10.0, "{}", m.position[0]);
    }
}
