//! Checkpoints of a [`Group`], for crash recovery: an agent that is killed
//! restarts from the last checkpoint it wrote and continues exactly as if it
//! had never died.
//!
//! # What a checkpoint holds
//! Everything a group holds between two calls: its particles (or ocbaC's
//! central machine) with their open requests and the answers already told,
//! the updates received ahead of their phase, their links to their
//! neighbours (with the ring changes still to come) and the legacy of lost
//! ones, the retired particles, the outbox not yet taken, the history, and
//! the run's settings (configuration and seed). No generator
//! state: every random draw comes from `rng_for(seed, Stream::Optimizer,
//! particle, iteration)` when it is made. So `Group::restore(&g.checkpoint())`
//! is equal to `g` and makes the same requests, updates and history from then
//! on.
//!
//! It does not hold what was outside the group: updates in flight, and the
//! results of requests that ran but were not yet told. After a restore the
//! group asks again for every request it was not told (same keys, same
//! candidates); updates its neighbours sent after the checkpoint was written
//! must be sent again (repeated and stale updates are dropped, so sending
//! again is always safe), and the outbox it holds must be sent (again).
//!
//! A group whose robot was retired while it was down is behind the swarm:
//! restore it, then [`Group::fast_forward`] it to the iteration at which the
//! survivors [`Group::rejoin`] it (see [`Group`]).
//!
//! # Format (version 2)
//! All integers little endian.
//!
//! | bytes  | content                                                    |
//! |--------|------------------------------------------------------------|
//! | 0..4   | magic `b"SWCK"`                                            |
//! | 4..6   | format version, u16 ([`FORMAT_VERSION`])                   |
//! | 6..14  | body length in bytes, u64                                  |
//! | 14..22 | FNV-1a 64 hash of the body, u64 ([`fnv1a64`])              |
//! | 22..   | body: the group, bincode 2 standard configuration, serde   |
//!
//! A torn write (short body), a corrupted byte anywhere, trailing bytes, a
//! file of another format or version are all a [`CheckpointError`], never a
//! panic: FNV-1a detects every change of a single byte of the body (each step
//! `h = (h ^ b) * prime` is a bijection of `h` for a given byte `b`, and of
//! `b` for a given `h`), the header is checked field by field, and a body
//! that decodes is checked against every invariant the machines rely on
//! before it is returned.
//!
//! Any change to the serialised types (`Group` and everything it holds) must
//! increase [`FORMAT_VERSION`]: the unit test `format_fingerprint` fails
//! until it does.

use std::collections::BTreeMap;
use std::sync::Arc;

use protocol::NeighbourUpdate;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::config::{Algorithm, OptimizerConfig};
use super::group::Group;
use super::particle::Settings;

/// The first four bytes of every checkpoint.
pub const MAGIC: [u8; 4] = *b"SWCK";

/// The version of the checkpoint format this build writes and reads.
pub const FORMAT_VERSION: u16 = 2;

/// Magic, version, body length and body hash.
pub const HEADER_LEN: usize = 4 + 2 + 8 + 8;

/// Why a checkpoint was refused.
/// Why a checkpoint's body did not decode: bincode's error, kept as the
/// source (shared, so that the error can be cloned; equal when it says the
/// same).
#[derive(Debug, Clone)]
pub struct DecodeFailure(pub std::sync::Arc<bincode::error::DecodeError>);

impl PartialEq for DecodeFailure {
    fn eq(&self, other: &Self) -> bool {
        self.0.to_string() == other.0.to_string()
    }
}

impl std::fmt::Display for DecodeFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for DecodeFailure {}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint of {len} bytes is shorter than its {HEADER_LEN} byte header")]
    TooShort { len: usize },
    #[error("checkpoint starts with {found:?}, not the magic \"{}\"", String::from_utf8_lossy(.expected))]
    BadMagic { found: [u8; 4], expected: [u8; 4] },
    #[error("checkpoint format version {found} is not supported (this build reads version {supported})")]
    UnsupportedVersion { found: u16, supported: u16 },
    #[error("checkpoint body is {actual} bytes, its header says {declared} (torn or padded write)")]
    Length { declared: u64, actual: u64 },
    #[error("checkpoint body hash {computed:#018x} does not match the stored {stored:#018x} (corrupted)")]
    Checksum { stored: u64, computed: u64 },
    #[error("checkpoint body does not decode")]
    Decode(#[source] DecodeFailure),
    #[error("checkpoint body has {extra} trailing bytes after the group")]
    TrailingBytes { extra: usize },
    #[error("checkpoint holds an inconsistent state: {0}")]
    Inconsistent(String),
    #[error("checkpoint is of robot {found_robot} of {found_robots}, expected robot {robot} of {robots}")]
    WrongRobot { found_robot: usize, found_robots: usize, robot: usize, robots: usize },
    #[error("checkpoint is of seed {found}, expected seed {expected}")]
    WrongSeed { found: u64, expected: u64 },
    #[error("checkpoint was written with another optimiser configuration")]
    WrongConfig,
}

/// FNV-1a, 64 bits: the hash of a checkpoint's body.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    bytes.iter().fold(OFFSET, |h, &b| (h ^ b as u64).wrapping_mul(PRIME))
}

/// `value` as a checkpoint file: the header of the [module](self) with
/// `magic` and `version`, then the body (bincode 2, standard
/// configuration). The one place a checkpoint's bytes are made (the
/// optimisers' groups, the Q-learners).
pub fn seal<T: Serialize>(magic: [u8; 4], version: u16, value: &T) -> Vec<u8> {
    let body = bincode::serde::encode_to_vec(value, bincode::config::standard())
        .expect("a checkpoint is plain data with sized collections and always encodes");
    let mut out = Vec::with_capacity(HEADER_LEN + body.len());
    out.extend_from_slice(&magic);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(&fnv1a64(&body).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

/// The value a [`seal`]ed checkpoint of `magic` and `version` holds; every
/// kind of damage is an error (the caller checks the value's own
/// invariants).
pub fn unseal<T: serde::de::DeserializeOwned>(
    magic: [u8; 4],
    version: u16,
    bytes: &[u8],
) -> Result<T, CheckpointError> {
    if bytes.len() < HEADER_LEN {
        return Err(CheckpointError::TooShort { len: bytes.len() });
    }
    let (header, body) = bytes.split_at(HEADER_LEN);
    let found: [u8; 4] = header[0..4].try_into().expect("4 bytes");
    if found != magic {
        return Err(CheckpointError::BadMagic { found, expected: magic });
    }
    let found_version = u16::from_le_bytes(header[4..6].try_into().expect("2 bytes"));
    if found_version != version {
        return Err(CheckpointError::UnsupportedVersion { found: found_version, supported: version });
    }
    let declared = u64::from_le_bytes(header[6..14].try_into().expect("8 bytes"));
    if declared != body.len() as u64 {
        return Err(CheckpointError::Length { declared, actual: body.len() as u64 });
    }
    let stored = u64::from_le_bytes(header[14..22].try_into().expect("8 bytes"));
    let computed = fnv1a64(body);
    if stored != computed {
        return Err(CheckpointError::Checksum { stored, computed });
    }
    let (value, used): (T, usize) = bincode::serde::decode_from_slice(body, bincode::config::standard())
        .map_err(|e| CheckpointError::Decode(DecodeFailure(std::sync::Arc::new(e))))?;
    if used != body.len() {
        return Err(CheckpointError::TrailingBytes { extra: body.len() - used });
    }
    Ok(value)
}

impl Group {
    /// The group's whole state as bytes (see the [module](self) for the
    /// format). The same state always gives the same bytes.
    pub fn checkpoint(&self) -> Vec<u8> {
        seal(MAGIC, FORMAT_VERSION, self)
    }

    /// The group a [`checkpoint`](Self::checkpoint) holds. Every kind of
    /// damage is an error; a group is returned only if the bytes are a
    /// checkpoint of this format and its state is consistent.
    pub fn restore(bytes: &[u8]) -> Result<Group, CheckpointError> {
        let group: Group = unseal(MAGIC, FORMAT_VERSION, bytes)?;
        group.check().map_err(|e| CheckpointError::Inconsistent(e.0))?;
        Ok(group)
    }

    /// [`restore`](Self::restore), and check that the checkpoint is the one
    /// of this run and robot: the group [`Group::new`]`(config, seed, robot,
    /// robots)` started as (so that a stale file of another run is refused).
    pub fn restore_for(
        bytes: &[u8],
        config: &OptimizerConfig,
        seed: u64,
        robot: usize,
        robots: usize,
    ) -> Result<Group, CheckpointError> {
        let group = Self::restore(bytes)?;
        if (group.robot(), group.robots()) != (robot, robots) {
            return Err(CheckpointError::WrongRobot {
                found_robot: group.robot(),
                found_robots: group.robots(),
                robot,
                robots,
            });
        }
        let expected = Settings::of(config, seed);
        let found = group.settings();
        if found.seed != seed {
            return Err(CheckpointError::WrongSeed { found: found.seed, expected: seed });
        }
        if *found != expected {
            return Err(CheckpointError::WrongConfig);
        }
        Ok(group)
    }
}

/// A broken invariant of a restored state, in words (becomes
/// [`CheckpointError::Inconsistent`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Inconsistent(pub String);

impl Inconsistent {
    pub fn new(what: String) -> Self {
        Self(what)
    }

    /// The same, prefixed with where it was found.
    pub fn context(self, place: String) -> Self {
        Self(format!("{place}: {}", self.0))
    }
}

/// `Ok` when `ok`, otherwise the inconsistency `what` describes.
pub(crate) fn ensure(ok: bool, what: impl FnOnce() -> String) -> Result<(), Inconsistent> {
    if ok { Ok(()) } else { Err(Inconsistent(what())) }
}

/// Serde for [`Algorithm`] in a checkpoint. The configuration's own serde
/// form is internally tagged (`kind = "ocbad"`, for TOML), which needs a
/// self-describing format; this mirror is externally tagged, which bincode
/// reads.
pub(crate) mod algorithm_by_variant {
    use super::*;

    #[derive(Serialize, Deserialize)]
    enum Variant {
        Std,
        Rep { evaluations: u32 },
        Pbest,
        OcbaC { iteration_budget: u32, initial_samples: u32, delta: u32 },
        OcbaD { iteration_budget: u32, initial_samples: u32, delta: u32 },
    }

    pub fn serialize<S: Serializer>(algorithm: &Algorithm, serializer: S) -> Result<S::Ok, S::Error> {
        let variant = match *algorithm {
            Algorithm::Std => Variant::Std,
            Algorithm::Rep { evaluations } => Variant::Rep { evaluations },
            Algorithm::Pbest => Variant::Pbest,
            Algorithm::OcbaC { iteration_budget, initial_samples, delta } => {
                Variant::OcbaC { iteration_budget, initial_samples, delta }
            }
            Algorithm::OcbaD { iteration_budget, initial_samples, delta } => {
                Variant::OcbaD { iteration_budget, initial_samples, delta }
            }
        };
        variant.serialize(serializer)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Algorithm, D::Error> {
        Ok(match Variant::deserialize(deserializer)? {
            Variant::Std => Algorithm::Std,
            Variant::Rep { evaluations } => Algorithm::Rep { evaluations },
            Variant::Pbest => Algorithm::Pbest,
            Variant::OcbaC { iteration_budget, initial_samples, delta } => {
                Algorithm::OcbaC { iteration_budget, initial_samples, delta }
            }
            Variant::OcbaD { iteration_budget, initial_samples, delta } => {
                Algorithm::OcbaD { iteration_budget, initial_samples, delta }
            }
        })
    }
}

/// Serde for the `Arc`-shared updates a particle holds: stored by value (the
/// sharing between particles is only a saving of memory), shared again by
/// nobody on load.
pub(crate) mod updates_by_value {
    use super::*;
    use crate::optim::particle::{Inbox, PhaseId};

    /// A particle's inbox.
    pub mod inbox {
        use super::*;

        pub fn serialize<S: Serializer>(inbox: &Inbox, serializer: S) -> Result<S::Ok, S::Error> {
            let plain: BTreeMap<&PhaseId, BTreeMap<&u32, &NeighbourUpdate>> =
                inbox.iter().map(|(k, by)| (k, by.iter().map(|(from, u)| (from, u.as_ref())).collect())).collect();
            plain.serialize(serializer)
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Inbox, D::Error> {
            let plain = BTreeMap::<PhaseId, BTreeMap<u32, NeighbourUpdate>>::deserialize(deserializer)?;
            Ok(plain
                .into_iter()
                .map(|(k, by)| (k, by.into_iter().map(|(from, u)| (from, Arc::new(u))).collect()))
                .collect())
        }
    }

    /// An optional update.
    pub mod option {
        use super::*;

        pub fn serialize<S: Serializer>(
            update: &Option<Arc<NeighbourUpdate>>,
            serializer: S,
        ) -> Result<S::Ok, S::Error> {
            update.as_deref().serialize(serializer)
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(
            deserializer: D,
        ) -> Result<Option<Arc<NeighbourUpdate>>, D::Error> {
            Ok(Option::<NeighbourUpdate>::deserialize(deserializer)?.map(Arc::new))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::{AlgorithmKind, PsoConfig};

    #[test]
    fn fnv1a64_matches_the_published_test_vectors() {
        // From the FNV reference (isthe.com/chongo/tech/comp/fnv).
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn the_header_describes_the_body() {
        let config = OptimizerConfig::new(
            PsoConfig { dimension: 2, population: 4, ..PsoConfig::default() },
            AlgorithmKind::Pbest.thesis_default(),
        );
        let bytes = Group::new(&config, 3, 0, 2).unwrap().checkpoint();
        let body = &bytes[HEADER_LEN..];
        assert_eq!(&bytes[0..4], b"SWCK");
        assert_eq!(u16::from_le_bytes([bytes[4], bytes[5]]), FORMAT_VERSION);
        assert_eq!(u64::from_le_bytes(bytes[6..14].try_into().unwrap()), body.len() as u64);
        assert_eq!(u64::from_le_bytes(bytes[14..22].try_into().unwrap()), fnv1a64(body));
    }

    /// Pins the encoding of one small group of every algorithm. If this
    /// fails, a serialised type (or what a fresh group holds) changed:
    /// increase [`FORMAT_VERSION`] (old checkpoints must not be read as new
    /// ones), then update the fingerprints below.
    #[test]
    fn format_fingerprint() {
        let expected: [(AlgorithmKind, u64); 5] = [
            (AlgorithmKind::Std, 0x11bd926e1f2f82ef),
            (AlgorithmKind::Rep, 0x79396f4fb7d173d2),
            (AlgorithmKind::Pbest, 0x10976501676b260d),
            (AlgorithmKind::OcbaC, 0x106c84766395b51e),
            (AlgorithmKind::OcbaD, 0xc4085923458f88b4),
        ];
        let found: Vec<(AlgorithmKind, u64)> = expected
            .iter()
            .map(|&(kind, _)| {
                let algorithm = match kind {
                    AlgorithmKind::OcbaC => Algorithm::OcbaC { iteration_budget: 8, initial_samples: 1, delta: 2 },
                    k => k.thesis_default(),
                };
                let pso = PsoConfig {
                    dimension: 2,
                    population: 4,
                    iterations: Some(3),
                    initial_range: 1.0,
                    ..PsoConfig::table_11_1()
                };
                let group = Group::new(&OptimizerConfig::new(pso, algorithm), 11, 0, 1).unwrap();
                (kind, fnv1a64(&group.checkpoint()))
            })
            .collect();
        assert_eq!(FORMAT_VERSION, 2, "update the fingerprints with the version");
        assert_eq!(found, expected, "format version {FORMAT_VERSION}");
    }
}
