//! The ring neighbourhood (figure 3.6): particles are placed on a ring by
//! index, and a particle's neighbourhood is the N_n particles centred on it
//! (itself included). It depends only on the indexes, not on where particles
//! are in the search space or where robots are in the arena.

use std::collections::BTreeSet;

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
        Ok(Self { population: population as u32, size: size.min(population) as u32 })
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
            (1..=radius).flat_map(|k| [(particle + k) % n, (particle + n - k % n) % n]).collect()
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

    /// The neighbours of `particle` on the ring re-formed over `members`
    /// (the particles still in the swarm, `particle` among them): the ring
    /// closes around the missing particles.
    ///
    /// The rule: the members, in index order, form a ring of their own with
    /// the same neighbourhood size N_n; a member's neighbours are its
    /// (N_n - 1) / 2 nearest members on each side, or every other member
    /// when no more than N_n remain (a global neighbourhood stays global).
    /// With every particle a member this is [`neighbours`](Self::neighbours).
    ///
    /// Why this rule: it is what the thesis' ring (figure 3.6) is when the
    /// swarm is smaller, so a survivor keeps as many neighbours as it had
    /// (as long as enough survive), the relation stays symmetric, and
    /// removing members never takes a surviving neighbour away from anybody
    /// (a member's nearest members on one side are still among its nearest
    /// once others are gone), so only the lost particles' neighbours gain
    /// new ones. It depends on indexes only, so every robot computes it alike.
    pub fn neighbours_among(&self, particle: u32, members: &BTreeSet<u32>) -> Vec<u32> {
        debug_assert!(members.contains(&particle));
        let list: Vec<u32> = members.iter().copied().collect();
        let s = list.len();
        let Ok(i) = list.binary_search(&particle) else {
            return Vec::new();
        };
        let mut out: Vec<u32> = if self.size as usize >= s {
            list.iter().copied().filter(|&q| q != particle).collect()
        } else {
            let radius = (self.size as usize - 1) / 2;
            (1..=radius).flat_map(|k| [list[(i + k) % s], list[(i + s - k % s) % s]]).collect()
        };
        out.sort_unstable();
        out.dedup();
        out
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
        assert_eq!(Ring::new(24, 7).unwrap().neighbours(1), vec![0, 2, 3, 4, 22, 23]);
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

    #[test]
    fn the_ring_closes_around_missing_particles() {
        let r = Ring::new(12, 3).unwrap();
        let members: BTreeSet<u32> = (0..12).filter(|p| p % 4 != 1).collect();
        assert_eq!(r.neighbours_among(0, &members), vec![2, 11]);
        assert_eq!(r.neighbours_among(2, &members), vec![0, 3]);
        let r5 = Ring::new(12, 5).unwrap();
        assert_eq!(r5.neighbours_among(4, &members), vec![2, 3, 6, 7]);
        // Fewer members than N_n: everybody else.
        let few: BTreeSet<u32> = [3, 7, 8].into_iter().collect();
        assert_eq!(r5.neighbours_among(7, &few), vec![3, 8]);
        let alone: BTreeSet<u32> = [6].into_iter().collect();
        assert!(r.neighbours_among(6, &alone).is_empty());
    }

    proptest! {
        /// Over any members: symmetric, N_n - 1 neighbours (or all others),
        /// the plain ring when nobody is missing, and removing members never
        /// takes a remaining neighbour away.
        #[test]
        fn closing_keeps_the_ring_properties(population in 1usize..40, half in 1usize..8, gone in prop::collection::vec(0u32..40, 0..30), more in prop::collection::vec(0u32..40, 0..10)) {
            let size = 2 * half + 1;
            let r = Ring::new(population, size).unwrap();
            let all: BTreeSet<u32> = (0..population as u32).collect();
            let members: BTreeSet<u32> = all.iter().copied().filter(|p| !gone.contains(p)).collect();
            let fewer: BTreeSet<u32> = members.iter().copied().filter(|p| !more.contains(p)).collect();
            for &a in &all {
                prop_assert_eq!(r.neighbours_among(a, &all), r.neighbours(a));
            }
            for &a in &members {
                let na = r.neighbours_among(a, &members);
                prop_assert_eq!(na.len(), (size - 1).min(members.len() - 1));
                for &b in &na {
                    prop_assert!(members.contains(&b) && b != a);
                    prop_assert!(r.neighbours_among(b, &members).contains(&a));
                }
                if fewer.contains(&a) {
                    let nf = r.neighbours_among(a, &fewer);
                    for b in na.iter().filter(|b| fewer.contains(b)) {
                        prop_assert!(nf.contains(b), "{} lost {} when others left", a, b);
                    }
                }
            }
        }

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
