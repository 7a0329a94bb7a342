//! Section 9.1.1's four-fold evaluation ([`Repeats`]): a sample the
//! optimiser learns from is the mean of `repeats-per-sample` evaluations of
//! the same request, `F' = 1/R sum_i F_i` ("each candidate solution is
//! evaluated four times during 45 s and its performance averaged before
//! consideration by the learning algorithm").
//!
//! # Decision: consecutive rounds, run by the learner
//!
//! The repeats are ordinary evaluation rounds, one after the other, run by
//! whoever tells the optimiser (the agent for its own particles, the
//! coordinator for a homogeneous team or ocbaC). Each round re-places the
//! robots (placement depends on (seed, robot, round)), so the repeats see
//! different initial orientations, as the thesis' do ("using different
//! initial orientations for each evaluation and averaging their
//! performances", section 9.5) and as PSO's evaluations always are. The
//! arena needs no change and knows nothing of samples; the round protocol
//! stays one evaluation per round, so a repeat cut short (a missed command
//! deadline, a lost agent) is simply run again, like any evaluation, and the
//! repeats already measured stay. Partial samples are not checkpointed: an
//! agent restarted from its checkpoint (taken at a completed iteration)
//! measures them again. A resume point (`super::resume`) keeps them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::optim::{EvalKey, Request};

/// Partial samples: the evaluations measured so far of each request that
/// still needs more.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Repeats {
    per_sample: u32,
    partial: BTreeMap<EvalKey, (Request, Vec<f64>)>,
}

impl Repeats {
    pub(crate) fn new(per_sample: u32) -> Self {
        Self { per_sample: per_sample.max(1), partial: BTreeMap::new() }
    }

    /// `R`, the evaluations a sample is the mean of.
    pub(crate) fn per_sample(&self) -> u32 {
        self.per_sample
    }

    /// Adds one evaluation of `request`. Returns the sample, the mean of its
    /// `R` evaluations in the order they were run, once it has them all
    /// (with `R = 1`, the fitness itself).
    pub(crate) fn add(&mut self, request: &Request, fitness: f64) -> Option<f64> {
        if self.per_sample == 1 {
            return Some(fitness);
        }
        let entry = self.partial.entry(request.key).or_insert_with(|| (request.clone(), Vec::new()));
        if entry.0 != *request {
            // The same key for another evaluation: what was measured was of
            // a request that is gone.
            *entry = (request.clone(), Vec::new());
        }
        entry.1.push(fitness);
        if entry.1.len() < self.per_sample as usize {
            return None;
        }
        let (_, values) = self.partial.remove(&request.key).expect("just added");
        Some(values.iter().sum::<f64>() / values.len() as f64)
    }

    /// The optimiser's `requests` in the order to run them: those part way
    /// through their repeats first (in key order), so that a sample's
    /// repeats are consecutive, then the others in their order. Partial
    /// samples of requests the optimiser no longer asks for (a ring change
    /// moved its particles on) are dropped.
    pub(crate) fn order(&mut self, requests: Vec<Request>) -> Vec<Request> {
        if self.partial.is_empty() {
            return requests;
        }
        self.partial.retain(|_, (r, _)| requests.contains(r));
        let (mut first, rest): (Vec<Request>, Vec<Request>) =
            requests.into_iter().partition(|r| self.partial.contains_key(&r.key));
        first.sort_by_key(|r| r.key);
        first.extend(rest);
        first
    }

    /// Evaluations measured of samples not yet complete.
    #[cfg(test)]
    fn pending(&self) -> usize {
        self.partial.values().map(|(_, v)| v.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::CandidateId;

    fn request(particle: u32, index: u64) -> Request {
        Request {
            key: EvalKey { particle, index },
            candidate: CandidateId { particle, serial: index as u32 },
            params: vec![particle as f64],
        }
    }

    #[test]
    fn a_four_fold_sample_is_the_mean_of_its_four_evaluations() {
        let mut r = Repeats::new(4);
        let a = request(0, 0);
        assert_eq!(r.add(&a, 0.1), None);
        assert_eq!(r.add(&a, 0.2), None);
        assert_eq!(r.add(&a, 0.3), None);
        assert_eq!(r.pending(), 3);
        let mean = r.add(&a, 0.6).expect("complete");
        assert!((mean - 0.3).abs() < 1e-15, "{mean}");
        assert_eq!(r.pending(), 0);
        // One repeat is the fitness itself, bit for bit.
        assert_eq!(Repeats::new(1).add(&a, 0.123_456_789), Some(0.123_456_789));
    }

    #[test]
    fn a_sample_part_way_runs_first_and_a_stale_one_is_dropped() {
        let mut r = Repeats::new(2);
        let (a, b, c) = (request(0, 0), request(1, 0), request(2, 0));
        assert_eq!(r.add(&b, 0.5), None);
        assert_eq!(r.order(vec![a.clone(), b.clone(), c.clone()]), vec![b.clone(), a.clone(), c.clone()]);
        // b is no longer asked for: its repeat is forgotten.
        assert_eq!(r.order(vec![a.clone(), c.clone()]), vec![a.clone(), c.clone()]);
        assert_eq!(r.pending(), 0);
        assert_eq!(r.add(&b, 0.7), None, "b starts again");
    }
}
