//! Resume points: the whole state an agent leaves when it gives up on the
//! arena between rounds (an arena cut off from every agent for longer than
//! their give-up time, as a host or a container can be), so that a later `docker-compose up` (or any restart
//! of every role) resumes the experiment exactly where it stopped.
//!
//! # Decision: a second file beside the checkpoint, used once
//!
//! A checkpoint (`robot-<id>.ckpt`) is written after every completed
//! iteration, at any moment a kill may strike: its agent comes back behind
//! the swarm, so it is retired and rejoins (`docs/protocol.md`, "Faults").
//! A resume point (`robot-<id>.resume`) is written only when the agent
//! stops on its own between rounds, giving up on an arena that went away:
//! then nothing is in flight (the round the arena abandoned never counts,
//! every report of the round before was taken in), so its state is exactly
//! the one the agent would have carried into that round. It holds that
//! state (the checkpoint bytes of the particles or Q-learner as they are
//! now, not as of the last completed iteration), the round the agent was at,
//! the evaluations it ran, the filler evaluations and global metrics of its
//! history, and the samples part way through
//! their repeats. An agent started with one comes back *in the ring*, at
//! that round, as if the arena had only restarted; a new arena resumes at
//! the largest round the agents name and adopts the retirements they hold
//! (`Ready::retired`), so a resume point that is older than the swarm (its
//! agent gave up while the others went on) makes its agent retired, then
//! rejoined, as a checkpoint would.
//!
//! The agent removes the file once it has read it: a later crash resumes
//! from the (older) checkpoint, the safe way. Followers of a coordinator
//! and agents out of the ring write none (their restart is a rejoin).
//!
//! # Format
//! The checkpoint header (`crate::optim::checkpoint`, [`seal`]) with magic
//! `b"SWRP"`, version [`VERSION`], over a bincode body.

use serde::{Deserialize, Serialize};

use super::agent::FillerEvaluation;
use super::repeats::Repeats;
use crate::optim::checkpoint::{CheckpointError, seal, unseal};

/// The first four bytes of every resume point.
pub const MAGIC: [u8; 4] = *b"SWRP";

/// The version of the resume point format this build writes and reads.
pub const VERSION: u16 = 1;

/// What a resume point holds (see the module doc).
#[derive(Serialize, Deserialize, Debug, Clone)]
pub(super) struct ResumePoint {
    pub robot: u16,
    pub seed: u64,
    /// The round the agent was at: the one it says Ready for when it
    /// comes back.
    pub round: u64,
    /// Its particles' or Q-learner's checkpoint bytes, as of now.
    pub state: Vec<u8>,
    /// The evaluations the agent ran for its learner (its history's count;
    /// a checkpoint's group counts only those told to its live particles).
    pub evaluations: u64,
    pub fillers: Vec<FillerEvaluation>,
    pub globals: Vec<FillerEvaluation>,
    pub repeats: Repeats,
}

impl ResumePoint {
    pub fn to_bytes(&self) -> Vec<u8> {
        seal(MAGIC, VERSION, self)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, CheckpointError> {
        unseal(MAGIC, VERSION, bytes)
    }
}
