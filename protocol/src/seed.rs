//! The seeding scheme: every random stream of a run is a pure function of
//! (run seed, stream, robot or particle, round or iteration).
//!
//! No process ever draws from a global or time-seeded generator. Because a
//! stream depends only on these four numbers, the arena and the agents draw
//! the same numbers whether they run as separate processes or in one, and
//! whatever order messages arrive in.

use rand::SeedableRng;

/// The generator used everywhere in the project: small, fast, and with a
/// stable output for a given seed across platforms and releases.
pub type SimRng = rand_pcg::Pcg64Mcg;

/// Which part of a run a random stream feeds. The discriminants are part of
/// the reproducibility contract: changing one changes every run's results.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum Stream {
    /// Arena: obstacle and robot placement before an evaluation.
    Placement = 1,
    /// Arena: sensor and actuator noise during an evaluation.
    SensorNoise = 2,
    /// Optimiser: particle initialisation and velocity updates.
    Optimizer = 3,
    /// Benchmark functions: evaluation noise.
    FunctionNoise = 4,
    /// Launcher: fault schedules (which agent dies when).
    Faults = 5,
    /// A posteriori evaluation of final candidates.
    Evaluation = 6,
    /// Q-learning (section 8.2.2): a Q-network's initial weights and each
    /// episode's Softmax action choices.
    QLearning = 7,
}

/// SplitMix64 finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The 64-bit seed of one stream.
pub fn derive_seed(seed: u64, stream: Stream, who: u64, when: u64) -> u64 {
    mix(mix(mix(mix(seed) ^ stream as u64) ^ who) ^ when)
}

/// A generator for one stream: `who` is a robot or particle index, `when` a
/// round or iteration number.
pub fn rng_for(seed: u64, stream: Stream, who: u64, when: u64) -> SimRng {
    SimRng::seed_from_u64(derive_seed(seed, stream, who, when))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = rng_for(7, Stream::Placement, 1, 2).random();
        let b: u64 = rng_for(7, Stream::Placement, 1, 2).random();
        assert_eq!(a, b);
        let others = [
            rng_for(8, Stream::Placement, 1, 2).random::<u64>(),
            rng_for(7, Stream::SensorNoise, 1, 2).random::<u64>(),
            rng_for(7, Stream::Placement, 2, 2).random::<u64>(),
            rng_for(7, Stream::Placement, 1, 3).random::<u64>(),
            rng_for(7, Stream::Placement, 2, 1).random::<u64>(),
        ];
        for o in others {
            assert_ne!(a, o);
        }
    }
}
