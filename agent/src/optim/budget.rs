//! Parameter guidelines and evaluation budgets (chapter 5): how many
//! evaluations and how much time a configuration costs, and how many
//! iterations a budget buys.
//!
//! The thesis' equations are written for PSO std and pbest (N_re
//! re-evaluations per iteration); [`TimeBudget::of`] extends them to every
//! algorithm by counting the evaluations each one really performs and the
//! synchronisation points between them.

use serde::{Deserialize, Serialize};

use super::config::{Algorithm, OptimizerConfig};

/// Equation 5.1: total evaluation time on one robot,
/// `t_tot = t_e N_p N_i (N_re + 1)`, seconds.
pub fn total_evaluation_time(t_e: f64, population: usize, iterations: u32, re_evaluations: u32) -> f64 {
    t_e * population as f64 * iterations as f64 * (re_evaluations as f64 + 1.0)
}

/// Equation 5.2: wall-clock time with the evaluations spread over N_rob
/// robots, `t_wc = t_e ceil(N_p / N_rob) N_i (N_re + 1)`, seconds.
pub fn wall_clock_time(t_e: f64, population: usize, robots: usize, iterations: u32, re_evaluations: u32) -> f64 {
    t_e * population.div_ceil(robots.max(1)) as f64 * iterations as f64 * (re_evaluations as f64 + 1.0)
}

/// Equation 5.3: the suggested population size `N_p = max(D, N_rob)`.
pub fn population_size(dimension: usize, robots: usize) -> usize {
    dimension.max(robots)
}

/// Equation 5.4: the iterations that fit in a wall-clock budget,
/// `N_i = t_wc / (t_e ceil(N_p / N_rob) (N_re + 1))`, rounded down to whole
/// iterations.
pub fn iterations_for_wall_clock(t_wc: f64, t_e: f64, population: usize, robots: usize, re_evaluations: u32) -> u32 {
    let per_iteration = t_e * population.div_ceil(robots.max(1)) as f64 * (re_evaluations as f64 + 1.0);
    if per_iteration.is_nan() || per_iteration <= 0.0 || t_wc.is_nan() || t_wc < 0.0 {
        return 0;
    }
    (t_wc / per_iteration).floor().min(u32::MAX as f64) as u32
}

/// Evaluations one particle performs in `iterations` iterations of a
/// distributed algorithm (PSO pbest has no personal best to re-evaluate in
/// its first iteration, so it uses `2 N_i - 1`, not the `2 N_i` of equation
/// 5.1), or `None` for the centralised ocbaC.
fn per_particle(algorithm: &Algorithm, iterations: u32) -> Option<u64> {
    let n = iterations as u64;
    match *algorithm {
        Algorithm::Std => Some(n),
        Algorithm::Rep { evaluations } => Some(evaluations as u64 * n),
        Algorithm::Pbest => Some((2 * n).saturating_sub(1)),
        Algorithm::OcbaD { iteration_budget, .. } => Some(iteration_budget as u64 * n),
        Algorithm::OcbaC { .. } => None,
    }
}

/// Exact number of evaluations of a run of `iterations` iterations.
pub fn evaluations(config: &OptimizerConfig, iterations: u32) -> u64 {
    match (per_particle(&config.algorithm, iterations), config.algorithm) {
        (Some(per), _) => per * config.pso.population as u64,
        (None, Algorithm::OcbaC { iteration_budget, .. }) => iteration_budget as u64 * iterations as u64,
        (None, _) => unreachable!("only ocbaC is centralised"),
    }
}

/// The largest number of iterations whose evaluations fit in `budget`
/// (`None` when not even one does). How the thesis gives every algorithm the
/// same budget: 96,000 evaluations are 4000 iterations of PSO std with 24
/// particles, 2000 of pbest, 400 of rep, ocbaC and ocbaD.
pub fn iterations_for_evaluations(config: &OptimizerConfig, budget: u64) -> Option<u32> {
    if evaluations(config, 1) > budget {
        return None;
    }
    // evaluations() is increasing in the iterations: bisect.
    let (mut lo, mut hi) = (1u32, u32::MAX);
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        if evaluations(config, mid) <= budget { lo = mid } else { hi = mid - 1 }
    }
    Some(lo)
}

/// What a configuration costs with N_rob robots and evaluations of t_e
/// seconds.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct TimeBudget {
    /// Evaluations of the whole run.
    pub evaluations: u64,
    /// Evaluations on the critical path: those one robot runs one after the
    /// other, between synchronisation points, with the others in parallel.
    pub sequential_evaluations: u64,
    /// Equation 5.1 generalised: `t_e` times the evaluations, seconds.
    pub total_time: f64,
    /// Equation 5.2 generalised: `t_e` times the sequential evaluations,
    /// seconds. Communication time is neglected (section 12.1: under 1 s
    /// against 30 s evaluations).
    pub wall_clock_time: f64,
}

impl TimeBudget {
    /// The budget of `config` run for its [`OptimizerConfig::iterations`].
    ///
    /// Distributed algorithms: a robot runs its `ceil(N_p / N_rob)`
    /// particles' evaluations one after the other. ocbaC: each OCBA step of
    /// Delta samples (and the n_0 N_p initial samples) is spread over the
    /// robots and ends with a synchronisation, so an iteration takes
    /// `ceil(n_0 N_p / N_rob) + sum over steps of ceil(Delta / N_rob)`
    /// evaluation slots; the thesis' Delta = N_rob leaves no robot idle.
    pub fn of(config: &OptimizerConfig, robots: usize, t_e: f64) -> Self {
        let iterations = config.iterations();
        let robots = robots.max(1) as u64;
        let evaluations = evaluations(config, iterations);
        let sequential = match (per_particle(&config.algorithm, iterations), config.algorithm) {
            (Some(per), _) => per * (config.pso.population as u64).div_ceil(robots),
            (None, Algorithm::OcbaC { iteration_budget, initial_samples, delta }) => {
                let initial = initial_samples as u64 * config.pso.population as u64;
                let mut rest = (iteration_budget as u64).saturating_sub(initial);
                let mut slots = initial.div_ceil(robots);
                while rest > 0 {
                    let step = rest.min(delta.max(1) as u64);
                    slots += step.div_ceil(robots);
                    rest -= step;
                }
                slots * iterations as u64
            }
            (None, _) => unreachable!("only ocbaC is centralised"),
        };
        Self {
            evaluations,
            sequential_evaluations: sequential,
            total_time: t_e * evaluations as f64,
            wall_clock_time: t_e * sequential as f64,
        }
    }

    /// The budget when every sample is the mean of `repeats` evaluations
    /// (section 9.1.1's four-fold evaluation): each sample costs `repeats`
    /// evaluations of t_e, one after the other on the same robots, so every
    /// count and time is `repeats` times larger. Table 9.1 writes this as
    /// the evaluation span: t_e = 4 x 45 s.
    pub fn with_repeats(self, repeats: u32) -> Self {
        let r = repeats.max(1) as u64;
        Self {
            evaluations: self.evaluations * r,
            sequential_evaluations: self.sequential_evaluations * r,
            total_time: self.total_time * r as f64,
            wall_clock_time: self.wall_clock_time * r as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::config::{AlgorithmKind, PsoConfig};

    #[test]
    fn section_5_2_full_time_baseline_is_417_hours() {
        // Table 5.1, obstacle avoidance: t_e = 150 s, N_p = 100, N_i = 50, N_re = 1.
        let hours = total_evaluation_time(150.0, 100, 50, 1) / 3600.0;
        assert!((hours - 416.67).abs() < 0.01, "{hours}");
        let pbest = OptimizerConfig::new(PsoConfig::table_5_1_obstacle(), Algorithm::Pbest);
        let b = TimeBudget::of(&pbest, 1, 150.0);
        // One iteration fewer of re-evaluations than equation 5.1 counts.
        assert_eq!(b.evaluations, 100 * 99);
    }

    #[test]
    fn section_5_5_limited_time_fits_in_two_hours_with_4_robots() {
        // Table 5.2: N_p = 24, N_i = 30, t_e = 20 s, N_re = 1, 4 robots.
        let t = wall_clock_time(20.0, 24, 4, 30, 1);
        assert_eq!(t, 20.0 * 6.0 * 30.0 * 2.0);
        assert!(t <= 2.0 * 3600.0);
        assert_eq!(iterations_for_wall_clock(2.0 * 3600.0, 20.0, 24, 4, 1), 30);
        assert_eq!(iterations_for_wall_clock(7199.0, 20.0, 24, 4, 1), 29);
        assert_eq!(wall_clock_time(1.0, 25, 4, 1, 0), 7.0);
    }

    #[test]
    fn equation_5_3() {
        assert_eq!(population_size(24, 4), 24);
        assert_eq!(population_size(2, 8), 8);
    }

    #[test]
    fn table_11_budgets_are_equal() {
        // Tables 11.2 and 11.3: 12,000 evaluations for every algorithm
        // (pbest: 24 fewer, no re-evaluation in its first iteration).
        let counts: Vec<u64> = AlgorithmKind::ALL
            .iter()
            .map(|k| {
                let c = OptimizerConfig::new(PsoConfig::table_11_1(), k.thesis_default());
                evaluations(&c, c.iterations())
            })
            .collect();
        assert_eq!(counts, vec![12_000, 12_000, 11_976, 12_000, 12_000]);
    }

    #[test]
    fn iterations_for_96000_evaluations() {
        let its: Vec<Option<u32>> = AlgorithmKind::ALL
            .iter()
            .map(|k| {
                iterations_for_evaluations(&OptimizerConfig::new(PsoConfig::table_10_2(), k.thesis_default()), 96_000)
            })
            .collect();
        assert_eq!(its, vec![Some(4000), Some(400), Some(2000), Some(400), Some(400)]);
        let c = OptimizerConfig::new(PsoConfig::table_10_2(), AlgorithmKind::OcbaC.thesis_default());
        assert_eq!(iterations_for_evaluations(&c, 239), None);
    }

    #[test]
    fn table_9_1_four_fold_evaluation_is_4_x_45_s_per_sample() {
        // Table 9.1: N_p = 28, N_i = 50, pbest, 4 robots, t_e = 4 x 45 s.
        let mut c = OptimizerConfig::new(PsoConfig::table_11_1(), Algorithm::Pbest);
        c.pso.population = 28;
        c.pso.iterations = Some(50);
        let once = TimeBudget::of(&c, 4, 45.0);
        let four = once.with_repeats(4);
        assert_eq!(once.evaluations, 28 * 99);
        assert_eq!(four.evaluations, 4 * 28 * 99);
        assert_eq!(four.sequential_evaluations, 4 * 7 * 99);
        // Equation 5.2 with t_e = 180 s (one re-evaluation fewer for pbest).
        assert_eq!(four.wall_clock_time, TimeBudget::of(&c, 4, 180.0).wall_clock_time);
        assert_eq!(four.wall_clock_time, 180.0 * 7.0 * 99.0);
        assert_eq!(once.with_repeats(1), once);
    }

    #[test]
    fn wall_clock_of_every_algorithm_with_4_robots() {
        let t = |k: AlgorithmKind| {
            TimeBudget::of(&OptimizerConfig::new(PsoConfig::table_11_1(), k.thesis_default()), 4, 30.0)
        };
        // 6 particles per robot: std 500 x 6, rep 50 x 10 x 6, pbest 499 x 6,
        // ocbaD 50 x 10 x 6; ocbaC 50 x (48 / 4 + 48 steps of 4 / 4).
        assert_eq!(t(AlgorithmKind::Std).sequential_evaluations, 3000);
        assert_eq!(t(AlgorithmKind::Rep).sequential_evaluations, 3000);
        assert_eq!(t(AlgorithmKind::Pbest).sequential_evaluations, 2994);
        assert_eq!(t(AlgorithmKind::OcbaD).sequential_evaluations, 3000);
        assert_eq!(t(AlgorithmKind::OcbaC).sequential_evaluations, 3000);
        assert_eq!(t(AlgorithmKind::OcbaC).wall_clock_time, 90_000.0);
        assert_eq!(t(AlgorithmKind::Std).total_time, 360_000.0);
    }
}
