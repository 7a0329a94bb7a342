//! The protocol crate: the vocabulary every process shares.
//!
//! * [`messages`]: the types that cross a process boundary (and nothing
//!   else does). Every frame carries [`PROTOCOL_VERSION`].
//! * [`codec`]: the one place where bytes are made and read (bincode 2 with
//!   serde). Decoding never panics; bad frames are rejected with a
//!   [`codec::DecodeError`] and counted by [`codec::RejectCounter`].
//! * [`stats`]: the sample statistics robots share (count, mean, variance),
//!   updated incrementally (equations 11.4 and 11.5) and merged exactly.
//! * [`seed`]: how every random stream of a run is derived from the run's
//!   seed, so that the same seed gives the same run in one process or many.

pub mod codec;
pub mod keys;
pub mod messages;
pub mod seed;
pub mod stats;

pub use codec::{DecodeError, RejectCounter, RejectCounts, RejectLimiter, RejectReason, decode, encode};
pub use keys::KeySpace;
pub use messages::*;
pub use seed::{SimRng, Stream, derive_seed, rng_for};
pub use stats::Stats;

/// Version of the wire format. Bumped on every incompatible change (6:
/// `Ready` carries the robots its agent holds as retired, `AgentHistory`
/// the global metric of its rounds; 5:
/// `AgentHistory` carries a Q-learner's episodes and policy; 4:
/// `AgentHistory` carries its particles' final state, and the view
/// stream's `ViewFrame` and `ArenaLayout`; 3:
/// `AgentHistory` names its `Learner`, an `AssignmentEntry`'s candidate is
/// optional; 2: ring changes in `RoundStart`, proposals in `Ready`); a frame
/// of another version is rejected, never guessed at.
pub const PROTOCOL_VERSION: u16 = 6;
