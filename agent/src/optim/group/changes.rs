//! The ring changes of the fault rules on [`Group`]: retiring lost
//! particles ([`Group::retire`]), bringing them back ([`Group::rejoin`] on
//! the survivors, [`Group::fast_forward`] on the returning group), the
//! earliest iterations they accept, and the per-particle plan of gained and
//! dropped neighbours they apply.

use std::collections::BTreeSet;

use super::{Group, Kind};
use crate::optim::particle::Particle;
use crate::optim::ring::Ring;

/// Why a ring change was refused (the group is left as it was).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FaultError {
    #[error("ocbaC is centralised: a lost robot only loses the evaluations it was running, there is no ring to repair")]
    Centralised,
    #[error("particle {particle} does not exist among {population}")]
    UnknownParticle { particle: u32, population: u32 },
    #[error("retiring particles {lost:?} would leave no particle in the swarm")]
    NoSurvivor { lost: Vec<u32> },
    #[error("particle {particle} is not retired, it cannot rejoin")]
    NotRetired { particle: u32 },
    #[error("particle {particle} belongs to this group: restore the group and fast-forward it instead")]
    OwnParticle { particle: u32 },
    #[error("particle {particle} of this group was retired: only a group with all its particles can fast-forward")]
    Incomplete { particle: u32 },
    #[error(
        "particle {particle} is in iteration {iteration}: a ring change involving it must take effect at a later iteration than {at}"
    )]
    TooLate { particle: u32, iteration: u32, at: u32 },
    #[error("particle {particle} is in iteration {iteration}, it cannot go back to {at}")]
    Backwards { particle: u32, iteration: u32, at: u32 },
    #[error("iteration {at} is not before the end of the run ({iterations} iterations)")]
    AfterEnd { at: u32, iterations: u32 },
}

impl Group {
    /// The smallest iteration at which a ring change may take effect for
    /// this group's particles: one none of them has started (the run's
    /// end for those that are done), and not before the links to retired
    /// particles have ended. The maximum over the surviving groups is an
    /// `at` every call accepts. (0 for a group without particles; for ocbaC,
    /// which has no ring, its current iteration.)
    pub fn frontier(&self) -> u32 {
        match &self.kind {
            Kind::Particles { particles, .. } => {
                particles.iter().map(|p| p.frontier(&self.settings)).max().unwrap_or(0)
            }
            Kind::Central(_) => self.history.len() as u32,
            Kind::Empty => 0,
        }
    }

    /// The retired particles, as this group was told, ascending.
    pub fn retired(&self) -> Vec<u32> {
        match &self.kind {
            Kind::Particles { absent, .. } => absent.iter().copied().collect(),
            _ => Vec::new(),
        }
    }

    /// What every ring change checks first: the particles exist; the group
    /// has a ring (ocbaC's central machine has none: an error; a group
    /// without particles has nothing to change: `Ok(false)`); and, for a
    /// return (`at` given), that it is before the run's end.
    fn ring_change(&self, particles: &[u32], at: Option<u32>) -> Result<bool, FaultError> {
        self.known(particles)?;
        match self.kind {
            Kind::Central(_) => return Err(FaultError::Centralised),
            Kind::Empty => return Ok(false),
            Kind::Particles { .. } => {}
        }
        let iterations = self.settings.iterations;
        match at {
            Some(at) if at >= iterations => Err(FaultError::AfterEnd { at, iterations }),
            _ => Ok(true),
        }
    }

    fn known(&self, particles: &[u32]) -> Result<(), FaultError> {
        match particles.iter().find(|&&p| p >= self.population) {
            Some(&particle) => Err(FaultError::UnknownParticle { particle, population: self.population }),
            None => Ok(()),
        }
    }

    /// The earliest `at` this group accepts for [`retire`](Self::retire)
    /// `(lost, at)`: only its particles whose links change constrain it
    /// (not the whole group, as [`frontier`](Self::frontier) does), so a
    /// ring closes as soon as the particles next to the loss allow. 0 when
    /// nothing here changes; for ocbaC, its frontier.
    pub fn earliest_retire(&self, lost: &[u32]) -> u32 {
        let Kind::Particles { ring, particles, absent, .. } = &self.kind else {
            return self.frontier();
        };
        let before: BTreeSet<u32> = (0..self.population).filter(|p| !absent.contains(p)).collect();
        let newly: BTreeSet<u32> = lost.iter().copied().filter(|p| before.contains(p)).collect();
        if newly.is_empty() {
            return 0;
        }
        let after: BTreeSet<u32> = before.difference(&newly).copied().collect();
        self.earliest_change(ring, particles, &before, &after, &newly, false)
    }

    /// The earliest `at` this group accepts for [`rejoin`](Self::rejoin)
    /// `(back, at)` (see [`earliest_retire`](Self::earliest_retire)).
    pub fn earliest_rejoin(&self, back: &[u32]) -> u32 {
        let Kind::Particles { ring, particles, absent, .. } = &self.kind else {
            return self.frontier();
        };
        let before: BTreeSet<u32> = (0..self.population).filter(|p| !absent.contains(p)).collect();
        let mut after = before.clone();
        after.extend(back.iter().copied().filter(|p| absent.contains(p)));
        self.earliest_change(ring, particles, &before, &after, &BTreeSet::new(), true)
    }

    /// The smallest `at` at which no particle whose links change from the
    /// ring over `before` to the ring over `after` is too late (the check
    /// `retire` and `rejoin` make).
    fn earliest_change(
        &self,
        ring: &Ring,
        particles: &[Particle],
        before: &BTreeSet<u32>,
        after: &BTreeSet<u32>,
        lost: &BTreeSet<u32>,
        rejoining: bool,
    ) -> u32 {
        let iterations = self.settings.iterations;
        let plans = plan(ring, particles, before, after, lost);
        let mut at = 0;
        for (p, (gains, drops)) in particles.iter().zip(&plans) {
            if gains.is_empty() && drops.is_empty() {
                continue;
            }
            let checked: &[u32] = if rejoining { gains } else { &[] };
            let mut a = p.step().iteration.max(at);
            while a < iterations && p.too_late(&self.settings, a, checked).is_some() {
                a += 1;
            }
            at = at.max(a);
        }
        at
    }

    /// Retires the particles in `lost` (see [`Group`] for the rules): links
    /// to them end after what they sent, their last shared candidates stay
    /// as legacy, and from iteration `at` the ring is re-formed over the
    /// others. Particles already retired are ignored; this group's own
    /// particles in `lost` are removed (their records stay in its history,
    /// frozen). `at` at or after the end of the run: the ring never closes.
    pub fn retire(&mut self, lost: &[u32], at: u32) -> Result<(), FaultError> {
        if !self.ring_change(lost, None)? {
            return Ok(());
        }
        let population = self.population;
        let iterations = self.settings.iterations;
        let (robot, robots) = (self.robot, self.robots);
        let Kind::Particles { ring, particles, absent, frozen, .. } = &mut self.kind else {
            unreachable!("ring_change checked the kind");
        };
        let before: BTreeSet<u32> = (0..population).filter(|p| !absent.contains(p)).collect();
        let newly: BTreeSet<u32> = lost.iter().copied().filter(|p| before.contains(p)).collect();
        if newly.is_empty() {
            return Ok(());
        }
        let after: BTreeSet<u32> = before.difference(&newly).copied().collect();
        if after.is_empty() {
            return Err(FaultError::NoSurvivor { lost: newly.into_iter().collect() });
        }
        let plans = plan(ring, particles, &before, &after, &newly);
        if at < iterations {
            for (p, (gains, drops)) in particles.iter().zip(&plans) {
                if (!gains.is_empty() || !drops.is_empty())
                    && let Some(iteration) = p.too_late(&self.settings, at, &[])
                {
                    return Err(FaultError::TooLate { particle: p.index(), iteration, at });
                }
            }
        }
        absent.extend(newly.iter().copied());
        let mut kept = Vec::new();
        for (p, plan) in std::mem::take(particles).into_iter().zip(plans) {
            if newly.contains(&p.index()) {
                debug_assert_eq!(Self::owner(p.index(), robots), robot);
                frozen.push(p.into_frozen());
            } else {
                kept.push((p, plan));
            }
        }
        frozen.sort_by_key(|f| f.particle);
        for (mut p, (gains, drops)) in kept {
            p.change(&self.settings, at, &gains, &drops, &newly);
            particles.push(p);
        }
        let all = (0..particles.len()).collect();
        self.settle(all);
        Ok(())
    }

    /// The survivors' side of bringing retired `particles` back (another
    /// group's, which [`fast_forward`](Self::fast_forward)s to the same
    /// `at`): from the first phase of iteration `at` the ring is re-formed
    /// with them (links to them count from there, links they displace stop
    /// there). A returning particle's last shared candidate stays as
    /// legacy.
    pub fn rejoin(&mut self, particles: &[u32], at: u32) -> Result<(), FaultError> {
        if !self.ring_change(particles, Some(at))? {
            return Ok(());
        }
        let population = self.population;
        let (robot, robots) = (self.robot, self.robots);
        let Kind::Particles { ring, particles: own, absent, .. } = &mut self.kind else {
            unreachable!("ring_change checked the kind");
        };
        if let Some(&particle) = particles.iter().find(|&&p| Self::owner(p, robots) == robot) {
            return Err(FaultError::OwnParticle { particle });
        }
        if let Some(&particle) = particles.iter().find(|p| !absent.contains(p)) {
            return Err(FaultError::NotRetired { particle });
        }
        let before: BTreeSet<u32> = (0..population).filter(|p| !absent.contains(p)).collect();
        let mut after = before.clone();
        after.extend(particles.iter().copied());
        let plans = plan(ring, own, &before, &after, &BTreeSet::new());
        for (p, (gains, drops)) in own.iter().zip(&plans) {
            if (!gains.is_empty() || !drops.is_empty())
                && let Some(iteration) = p.too_late(&self.settings, at, gains)
            {
                return Err(FaultError::TooLate { particle: p.index(), iteration, at });
            }
        }
        for p in particles {
            absent.remove(p);
        }
        for (p, (gains, drops)) in own.iter_mut().zip(plans) {
            p.change(&self.settings, at, &gains, &drops, &BTreeSet::new());
        }
        let all = (0..own.len()).collect();
        self.settle(all);
        Ok(())
    }

    /// Brings this group back after its robot was retired (restored from a
    /// checkpoint, or a fresh [`Group::new`] when there is none): every
    /// particle skips to the start of iteration `at` (the `at` the
    /// survivors [`rejoin`](Self::rejoin) it with), keeping position,
    /// velocity, personal best and the samples of its own candidates, and
    /// recording the skipped iterations as such; its neighbours are those of
    /// the ring over every particle but `absent` (the particles retired
    /// now, as the survivors know them), counting from `at`. Updates it
    /// held or had not sent yet are dropped: they are out of date.
    pub fn fast_forward(&mut self, at: u32, absent: &[u32]) -> Result<(), FaultError> {
        if !self.ring_change(absent, Some(at))? {
            return Ok(());
        }
        let population = self.population;
        let iterations = self.settings.iterations;
        let (robot, robots) = (self.robot, self.robots);
        let Kind::Particles { ring, particles, outbox, absent: held, frozen } = &mut self.kind else {
            unreachable!("ring_change checked the kind");
        };
        if let Some(f) = frozen.first() {
            return Err(FaultError::Incomplete { particle: f.particle });
        }
        if let Some(&particle) = absent.iter().find(|&&p| Self::owner(p, robots) == robot) {
            return Err(FaultError::OwnParticle { particle });
        }
        if let Some(p) = particles.iter().find(|p| p.done() || p.step().iteration > at) {
            return Err(FaultError::Backwards {
                particle: p.index(),
                iteration: if p.done() { iterations } else { p.step().iteration },
                at,
            });
        }
        *held = absent.iter().copied().collect();
        let members: BTreeSet<u32> = (0..population).filter(|p| !held.contains(p)).collect();
        for p in particles.iter_mut() {
            let neighbours = ring.neighbours_among(p.index(), &members);
            p.fast_forward(&self.settings, at, &neighbours);
        }
        outbox.clear();
        let all = (0..particles.len()).collect();
        self.settle(all);
        Ok(())
    }
}

/// For each particle: the neighbours it gains and the (not lost) ones it
/// drops when the ring over `before` becomes the ring over `after`.
fn plan(
    ring: &Ring,
    particles: &[Particle],
    before: &BTreeSet<u32>,
    after: &BTreeSet<u32>,
    lost: &BTreeSet<u32>,
) -> Vec<(Vec<u32>, Vec<u32>)> {
    particles
        .iter()
        .map(|p| {
            if lost.contains(&p.index()) {
                return (Vec::new(), Vec::new());
            }
            let old = ring.neighbours_among(p.index(), before);
            let new = ring.neighbours_among(p.index(), after);
            let gains = new.iter().copied().filter(|n| !old.contains(n)).collect();
            let drops = old.iter().copied().filter(|n| !new.contains(n) && !lost.contains(n)).collect();
            (gains, drops)
        })
        .collect()
}
