//! The ring neighbourhood (figure 3.6): particles are placed on a ring by
//! index, and a particle's neighbourhood is the N_n particles centred on it
//! (itself included). It depends only on the indexes, not on where particles
//! are in the search space or where robots are in the arena.

use serde::{Deserialize, Serialize};

use super::config::{ConfigError, check_neighbourhood};

/// Ring neighbourhood of size `size` (N_n, counting the particle itself) over
/// `population` particles. Sizes of at least the population mean the whole
/// swarm (chapter 12's N_n = 24 with 24 particles).
///
/// Deserialising goes through [`Ring::new`], so a stored ring is valid too.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(try_from = "RingParts")]
pub struct Ring {
    population: u32,
    size: u32,
}

/// A ring as stored, before validation.
#[derive(Deserialize)]
struct RingParts {
    population: u32,
    size: u32,
}

impl TryFrom<RingParts> for Ring {
    type Error = ConfigError;

    fn try_from(parts: RingParts) -> Result<Self, ConfigError> {
        Ring::new(parts.population as usize, parts.size as usize)
    }
}

impl Ring {
    /// Fails on sizes below 3 and on even sizes smaller than the population,
    /// which have no centre.
    pub fn new(population: usize, size: usize) -> Result<Self, ConfigError> {
        if population == 0 || population > u32::MAX as usize {
            return Err(ConfigError::Population(population));
        }
        check_neighbourhood(size, population)?;
        Ok(Self {
            population: population as u32,
            size: size.min(population) as u32,
        })
    }

    pub fn population(&self) -> u32 {
        self.population
    }

    /// Whether every particle is every other particle's neighbour.
    pub fn is_global(&self) -> bool {
        self.size >= self.population
    }

    /// The neighbours of `particle` (itself excluded), ascending: those at
    /// ring distance 1..=(N_n - 1) / 2 on either side, or everybody else for
    /// a global neighbourhood.
    pub fn neighbours(&self, particle: u32) -> Vec<u32> {
        let n = self.population;
        debug_assert!(particle < n);
        let mut out: Vec<u32> = if self.is_global() {
            (0..n).filter(|&q| q != particle).collect()
        } else {
            let radius = (self.size - 1) / 2;
            (1..=radius)
                .flat_map(|k| [(particle + k) % n, (particle + n - k % n) % n])
                .collect()
        };
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The neighbourhood of `particle`, itself included, ascending.
    pub fn members(&self, particle: u32) -> Vec<u32> {
        let mut m = self.neighbours(particle);
        m.push(particle);
        m.sort_unstable();
        m
    }

    /// Whether `a` and `b` are neighbours (the relation is symmetric).
    pub fn are_neighbours(&self, a: u32, b: u32) -> bool {
        a != b
            && (self.is_global() || {
                let d = a.abs_diff(b);
                d.min(self.population - d) <= (self.size - 1) / 2
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn one_neighbour_on_each_side() {
        let r = Ring::new(24, 3).unwrap();
        assert_eq!(r.neighbours(0), vec![1, 23]);
        assert_eq!(r.neighbours(5), vec![4, 6]);
        assert_eq!(r.neighbours(23), vec![0, 22]);
        assert_eq!(r.members(0), vec![0, 1, 23]);
    }

    #[test]
    fn chapter_12_sizes() {
        for (size, count) in [(3, 2), (7, 6), (15, 14), (24, 23)] {
            let r = Ring::new(24, size).unwrap();
            for p in 0..24 {
                assert_eq!(r.neighbours(p).len(), count, "size {size} particle {p}");
            }
        }
        assert_eq!(
            Ring::new(24, 7).unwrap().neighbours(1),
            vec![0, 2, 3, 4, 22, 23]
        );
        assert!(Ring::new(24, 24).unwrap().is_global());
        assert!(Ring::new(24, 4).is_err());
        assert!(Ring::new(24, 1).is_err());
    }

    #[test]
    fn small_swarms() {
        assert_eq!(Ring::new(1, 3).unwrap().neighbours(0), Vec::<u32>::new());
        assert_eq!(Ring::new(2, 3).unwrap().neighbours(0), vec![1]);
        assert_eq!(Ring::new(3, 3).unwrap().neighbours(1), vec![0, 2]);
    }

    proptest! {
        #[test]
        fn symmetric_and_consistent(population in 1usize..60, half in 1usize..30, a in 0u32..60, b in 0u32..60) {
            let size = 2 * half + 1;
            let r = Ring::new(population, size).unwrap();
            let (a, b) = (a % population as u32, b % population as u32);
            let na = r.neighbours(a);
            prop_assert_eq!(na.contains(&b), r.neighbours(b).contains(&a));
            prop_assert_eq!(na.contains(&b), r.are_neighbours(a, b));
            prop_assert!(!na.contains(&a));
            prop_assert_eq!(na.len(), (size - 1).min(population - 1));
        }
    }
}
