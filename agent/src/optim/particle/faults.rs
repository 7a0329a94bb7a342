//! The particle's side of the fault rules of [`Group`](crate::optim::Group)
//! (`retire`, `rejoin`, `fast_forward`): when a ring change may involve it,
//! how its links change, what stays of it once it is retired, and how it
//! skips to an agreed iteration.

use protocol::{CandidateId, Stats};

use super::links::{Frozen, Link};
use super::{Particle, PhaseId, Settings};
use crate::optim::{Belief, IterationRecord};

impl Particle {
    /// The smallest iteration from which a ring change may involve this
    /// particle: one it has not started (the run's end once done), and for
    /// a lost neighbour coming back, not before its link has ended.
    pub fn frontier(&self, settings: &Settings) -> u32 {
        if self.done() {
            return settings.iterations;
        }
        let lost = self.links.values().filter_map(|l| l.until).map(|u| u.iteration + u32::from(u.phase > 0));
        lost.fold(self.iteration + 1, u32::max)
    }

    /// What stays of the particle in its group's history once it is retired.
    pub fn into_frozen(self) -> Frozen {
        Frozen { particle: self.index, pending: self.records, last: self.last_record }
    }

    /// Why a ring change at iteration `at` cannot involve this particle, if
    /// it cannot: the particle has started `at` (or is done), or a lost
    /// neighbour in `rejoining` still counts at `at` (its old updates could
    /// be taken for its new ones).
    pub fn too_late(&self, settings: &Settings, at: u32, rejoining: &[u32]) -> Option<u32> {
        if self.done() {
            return Some(settings.iterations);
        }
        if self.iteration >= at {
            return Some(self.iteration);
        }
        rejoining
            .iter()
            .filter_map(|n| self.links.get(n)?.until)
            .any(|u| u > PhaseId::new(at, 0))
            .then_some(self.iteration)
    }

    /// Applies a ring change (checked with [`too_late`](Self::too_late)):
    /// links to `lost` neighbours end after what they sent; `gains` count
    /// and `drops` stop counting from step (`at`, 0); a gained neighbour
    /// that was lost (it comes back) counts again from there.
    pub fn change(
        &mut self,
        settings: &Settings,
        at: u32,
        gains: &[u32],
        drops: &[u32],
        lost: &std::collections::BTreeSet<u32>,
    ) {
        if self.done() {
            return;
        }
        let lost_here: Vec<u32> = self.links.keys().copied().filter(|n| lost.contains(n)).collect();
        for l in lost_here {
            let until = self.lost_until(settings, l);
            let link = self.links.get_mut(&l).expect("listed");
            link.until = Some(until);
            for (k, by_sender) in self.inbox.iter_mut() {
                if *k >= until {
                    by_sender.remove(&l);
                }
            }
        }
        self.inbox.retain(|_, by_sender| !by_sender.is_empty());
        let cut = PhaseId::new(at, 0);
        if at < settings.iterations {
            for n in drops {
                if let Some(link) = self.links.get_mut(n) {
                    link.set_from(cut, false);
                }
            }
            for &n in gains {
                let link = self.links.entry(n).or_insert_with(|| Link {
                    initially: false,
                    edges: Vec::new(),
                    until: None,
                    last: None,
                });
                // A lost neighbour coming back: its old self counted up to
                // where its updates ended (no later than `at`, checked), its
                // new self counts from `at`.
                if let Some(u) = link.until.take() {
                    link.set_from(u, false);
                }
                link.set_from(cut, true);
            }
        }
        self.tidy_links();
    }

    /// The first step from now at which lost neighbour `l` counts but its
    /// update is not held: where its link ends.
    fn lost_until(&self, settings: &Settings, l: u32) -> PhaseId {
        let link = &self.links[&l];
        let mut k = self.step();
        loop {
            let Some(c) = link.next_counting(k) else {
                return k;
            };
            if c >= settings.end() || !self.inbox.get(&c).is_some_and(|h| h.contains_key(&l)) {
                return c.min(settings.end());
            }
            k = settings.next(c);
        }
    }

    /// Skips to the start of iteration `at` (not before the current one,
    /// before the end; checked by the group) with `neighbours`, all counting
    /// from there. The particle keeps its position and velocity, its
    /// personal best and every sample of its own candidates (answered
    /// requests of the interrupted phase are folded in, the others
    /// dropped); the neighbourhood's candidates of the interrupted
    /// iteration and what it held from its old neighbours are dropped (they
    /// are out of date). The skipped iterations are recorded as such
    /// (`skipped`), with its unchanged personal best as their belief.
    pub fn fast_forward(&mut self, settings: &Settings, at: u32, neighbours: &[u32]) {
        for (_, (candidate, value)) in std::mem::take(&mut self.pending) {
            if let Some(v) = value {
                self.table.get_mut(&candidate).expect("asked candidates are in the table").push(self.index, v);
                self.evaluations += 1;
            }
        }
        self.unanswered = 0;
        let own = self.index;
        self.table.retain(|id, _| id.particle == own);
        if self.position.serial != at {
            let mut c = self.table.remove(&self.position).expect("an unfinished particle holds its position");
            let old = c.id;
            c.id = CandidateId { particle: own, serial: at };
            self.position = c.id;
            // The position may also be the personal best: one candidate,
            // one new name.
            if self.pbest == Some(old) {
                self.pbest = Some(c.id);
            }
            self.table.insert(c.id, c);
        }
        let best = self.personal_best().unwrap_or_else(|| Belief {
            id: self.position,
            params: self.motion.position.clone(),
            stats: Stats::EMPTY,
        });
        for t in self.iteration..at {
            self.records.push_back(IterationRecord {
                iteration: t,
                evaluations: self.evaluations,
                best: best.clone(),
                skipped: true,
            });
        }
        self.skipped += at - self.iteration;
        self.iteration = at;
        self.links = neighbours.iter().map(|&n| (n, Link::starting(PhaseId::new(at, 0)))).collect();
        self.inbox.clear();
        self.sent.clear();
        self.begin_iteration(settings);
    }
}
