//! A run that starts from another run's particles: section 5.7's hybrid
//! simulate-and-transfer ("running initially PSO in simulation [...],
//! transferring afterwards the candidate solution pool to real robots, and
//! finally optimizing on real robots", figure 5.10).
//!
//! # What carries over
//! Every particle's [`ParticleState`]: its last position and velocity, and
//! its personal best with the samples behind it, per contributor. The new
//! run's first iteration evaluates the carried position (its first
//! candidate, as a fresh run evaluates its random one, section 3.6.1)
//! and, where the algorithm re-evaluates personal bests (pbest, ocbaD,
//! ocbaC), the carried personal best, whose new samples average with the
//! old ones: the thesis' "previous bests are re-evaluated and lower real
//! performances are averaged with the previous simulated ones", which is
//! what makes the hybrid run dip for about 10 iterations after the switch.
//! The velocity is the one the particle had when the old run stopped: the
//! move after its last iteration was never made, so nothing is invented.
//!
//! # Candidate ids
//! A position takes serial `iteration` (0, 1, ...); a carried personal best
//! takes [`CARRIED_SERIAL`], which no position of a run reaches (N_i is a
//! u32 and positions stop at N_i - 1), so the new run's candidates never
//! collide with the carried ones in any particle's table.
//!
//! # What must match
//! The population N_p and the dimension D (the controller's parameter
//! count); the algorithm, the neighbourhood, the robots, the world and the
//! noise may all differ: that is the point.

use protocol::{CandidateId, CarriedBest, Contribution, ParticleState, Validate};

use super::ConfigError;
use super::candidate::Candidate;
use super::pso::Motion;

/// The serial of a carried personal best in the run that adopted it.
pub const CARRIED_SERIAL: u32 = u32::MAX;

/// Checks a pool against the run that adopts it: one state per particle,
/// `0..population` in order, each of `dimension` finite components with a
/// valid personal best.
pub fn check_pool(pool: &[ParticleState], population: usize, dimension: usize) -> Result<(), ConfigError> {
    let bad = |reason: String| Err(ConfigError::Pool(reason));
    if pool.len() != population {
        return bad(format!("it holds {} particles, the run has a population of {population}", pool.len()));
    }
    for (i, s) in pool.iter().enumerate() {
        if s.particle as usize != i {
            return bad(format!("entry {i} is particle {}, expected particle {i}", s.particle));
        }
        if s.position.len() != dimension {
            return bad(format!(
                "particle {i} has {} components, the run's controller has {dimension} parameters",
                s.position.len()
            ));
        }
        if let Err(e) = s.validate() {
            return bad(format!("particle {i}: {e}"));
        }
    }
    Ok(())
}

/// The motion a carried particle starts with.
pub(crate) fn carried_motion(state: &ParticleState) -> Motion {
    Motion { position: state.position.clone(), velocity: state.velocity.clone() }
}

/// The carried personal best of particle `particle`, under its new id.
pub(crate) fn carried_best(particle: u32, state: &ParticleState) -> Option<Candidate> {
    state.best.as_ref().map(|b| {
        let mut c = Candidate::new(CandidateId { particle, serial: CARRIED_SERIAL }, b.params.clone());
        for k in &b.contributions {
            c.absorb(k.contributor, k.stats);
        }
        c
    })
}

/// A particle's state as a later run takes it.
pub(crate) fn state_of(particle: u32, motion: &Motion, pbest: Option<&Candidate>) -> ParticleState {
    ParticleState {
        particle,
        position: motion.position.clone(),
        velocity: motion.velocity.clone(),
        best: pbest.map(|c| CarriedBest {
            params: c.params.clone(),
            contributions: c.entries().map(|e| Contribution { contributor: e.contributor, stats: e.stats }).collect(),
        }),
    }
}
