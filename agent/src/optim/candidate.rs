//! Statistics of one candidate gathered by several particles.
//!
//! A particle keeps, per candidate, one [`Stats`] per contributor (the
//! particle that took the samples). A contribution is replaced only by a
//! newer one of the same contributor, recognised by its larger count, so
//! receiving the same message twice or out of order changes nothing; and the
//! candidate's total is the merge of its contributions in contributor order,
//! so every particle holding the same contributions computes bit-identical
//! totals.

use std::collections::BTreeMap;

use protocol::{CandidateId, CandidateStats, Stats, Validate};
use serde::{Deserialize, Serialize};

use super::Belief;
use super::checkpoint::{self, Inconsistent};

/// A candidate solution as one particle knows it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Candidate {
    pub id: CandidateId,
    pub params: Vec<f64>,
    contributions: BTreeMap<u32, Stats>,
}

impl Candidate {
    pub fn new(id: CandidateId, params: Vec<f64>) -> Self {
        Self { id, params, contributions: BTreeMap::new() }
    }

    /// Folds one sample taken by `contributor` into its contribution
    /// (equations 11.4 and 11.5).
    pub fn push(&mut self, contributor: u32, sample: f64) {
        self.contributions.entry(contributor).or_default().push(sample);
    }

    /// The samples `contributor` took, as known here.
    pub fn contribution(&self, contributor: u32) -> Stats {
        self.contributions.get(&contributor).copied().unwrap_or_default()
    }

    /// Takes a contribution received from elsewhere: kept if it has more
    /// samples than the one held. Returns whether anything changed.
    pub fn absorb(&mut self, contributor: u32, stats: Stats) -> bool {
        if stats.count == 0 {
            return false;
        }
        let held = self.contributions.entry(contributor).or_default();
        if stats.count > held.count {
            *held = stats;
            true
        } else {
            false
        }
    }

    /// All samples of the candidate: the contributions merged in contributor
    /// order.
    pub fn total(&self) -> Stats {
        self.contributions.values().fold(Stats::EMPTY, |acc, s| acc.merge(s))
    }

    /// One wire entry per non-empty contribution, in contributor order.
    pub fn entries(&self) -> impl Iterator<Item = CandidateStats> + '_ {
        self.contributions.iter().filter(|(_, s)| s.count > 0).map(|(&contributor, &stats)| CandidateStats {
            id: self.id,
            contributor,
            params: self.params.clone(),
            stats,
        })
    }

    /// The wire entry of one contributor, if it has samples.
    pub fn entry(&self, contributor: u32) -> Option<CandidateStats> {
        let stats = self.contribution(contributor);
        (stats.count > 0).then(|| CandidateStats { id: self.id, contributor, params: self.params.clone(), stats })
    }

    /// Checks a restored candidate: `dimension` finite parameters and valid
    /// statistics.
    pub(crate) fn check(&self, dimension: usize) -> Result<(), Inconsistent> {
        checkpoint::ensure(
            self.params.len() == dimension
                && self.params.iter().all(|v| v.is_finite())
                && self.contributions.values().all(|s| s.validate().is_ok()),
            || format!("candidate {:?} has bad parameters or statistics", self.id),
        )
    }

    /// The candidate with its total statistics.
    pub fn belief(&self) -> Belief {
        Belief { id: self.id, params: self.params.clone(), stats: self.total() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn id() -> CandidateId {
        CandidateId { particle: 3, serial: 7 }
    }

    proptest! {
        /// However contributions arrive (repeated, stale, in any order), the
        /// total is that of the newest contribution of each contributor.
        #[test]
        fn exact_and_idempotent(
            samples in prop::collection::vec((0u32..4, -1.0f64..1.0), 1..40),
            order in prop::collection::vec(any::<prop::sample::Index>(), 0..80),
        ) {
            // Each contributor's successive snapshots, as it would send them.
            let mut own = Candidate::new(id(), vec![0.0]);
            let mut snapshots = Vec::new();
            for &(who, x) in &samples {
                own.push(who, x);
                snapshots.push((who, own.contribution(who)));
            }
            let mut other = Candidate::new(id(), vec![0.0]);
            for i in &order {
                let (who, s) = snapshots[i.index(snapshots.len())];
                other.absorb(who, s);
            }
            for &(who, s) in snapshots.iter().rev() {
                other.absorb(who, s); // every snapshot, newest first: older ones must not win
                other.absorb(who, s);
            }
            prop_assert_eq!(other.total(), own.total());
            let all: Vec<f64> = samples.iter().map(|s| s.1).collect();
            let direct = Stats::from_samples(&all);
            prop_assert_eq!(own.total().count, direct.count);
            prop_assert!((own.total().mean - direct.mean).abs() < 1e-9);
        }
    }
}
