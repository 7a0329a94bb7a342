//! A Q-learner's checkpoint: what an agent killed mid-run resumes from (its
//! Q-values, counters and curve after its last completed episode). The
//! layout is the optimisers' (`optim::checkpoint`: magic, format version,
//! body length, FNV-1a 64 hash of the body, then the body in bincode 2)
//! with its own magic, `b"SWQL"`; every kind of damage is a
//! [`CheckpointError`], never a panic.

use serde::{Deserialize, Serialize};

use super::{QFunction, QLearner, QParams};
use crate::optim::checkpoint::{CheckpointError, seal, unseal};

/// The first four bytes of a Q-learner's checkpoint.
pub const MAGIC: [u8; 4] = *b"SWQL";
/// Its format version.
pub const FORMAT_VERSION: u16 = 2;

#[derive(Serialize, Deserialize)]
struct Body {
    robot: u64,
    seed: u64,
    learner: QLearner,
}

impl QLearner {
    /// This learner, robot `robot`'s in a run seeded `seed`, as bytes.
    pub fn checkpoint(&self, robot: u64, seed: u64) -> Vec<u8> {
        seal(MAGIC, FORMAT_VERSION, &Body { robot, seed, learner: self.clone() })
    }

    /// The learner a [`checkpoint`](Self::checkpoint) of robot `robot` in a
    /// run seeded `seed` with `params` holds.
    pub fn restore_for(bytes: &[u8], params: &QParams, robot: u64, seed: u64) -> Result<QLearner, CheckpointError> {
        let decoded: Body = unseal(MAGIC, FORMAT_VERSION, bytes)?;
        if decoded.robot != robot {
            return Err(CheckpointError::WrongRobot {
                found_robot: decoded.robot as usize,
                found_robots: 0,
                robot: robot as usize,
                robots: 0,
            });
        }
        if decoded.seed != seed {
            return Err(CheckpointError::WrongSeed { found: decoded.seed, expected: seed });
        }
        let learner = decoded.learner;
        if learner.params != *params {
            return Err(CheckpointError::WrongConfig);
        }
        let inconsistent = |what: &str| Err(CheckpointError::Inconsistent(what.to_string()));
        let values = match &learner.q {
            QFunction::Table(t) if params.kind == super::LearnerKind::QTable => t.params(),
            QFunction::Network(n) if params.kind == super::LearnerKind::QNetwork => n.params(),
            _ => return inconsistent("its Q-function is not of its learner"),
        };
        if !values.iter().chain(&learner.rewards).all(|v| v.is_finite()) || !learner.seconds.is_finite() {
            return inconsistent("a Q-value or reward is not finite");
        }
        Ok(learner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qlearn::LearnerKind;
    use protocol::{Stream, rng_for};

    #[test]
    fn round_trips_and_refuses_damage() {
        for params in [QParams::TABLE_8_2, QParams::TABLE_8_3] {
            let mut l = QLearner::new(params, &mut rng_for(4, Stream::QLearning, 2, u64::MAX));
            l.rewards = vec![0.1, 0.5];
            l.steps = 1250;
            l.seconds = 40.0;
            let bytes = l.checkpoint(2, 4);
            assert_eq!(QLearner::restore_for(&bytes, &params, 2, 4).unwrap(), l);
            assert!(matches!(QLearner::restore_for(&bytes, &params, 1, 4), Err(CheckpointError::WrongRobot { .. })));
            assert!(matches!(QLearner::restore_for(&bytes, &params, 2, 5), Err(CheckpointError::WrongSeed { .. })));
            let other = QParams { seconds: 1.0, ..params };
            assert_eq!(QLearner::restore_for(&bytes, &other, 2, 4), Err(CheckpointError::WrongConfig));
            for i in [0, 5, crate::optim::checkpoint::HEADER_LEN + 3, bytes.len() - 1] {
                let mut bad = bytes.clone();
                bad[i] ^= 0x40;
                assert!(QLearner::restore_for(&bad, &params, 2, 4).is_err(), "byte {i}");
            }
            assert!(QLearner::restore_for(&bytes[..bytes.len() - 1], &params, 2, 4).is_err());
            assert!(QLearner::restore_for(&bytes[..3], &params, 2, 4).is_err());
        }
        // A network's state under a table's settings is refused.
        let net = QLearner::new(QParams::TABLE_8_3, &mut rng_for(4, Stream::QLearning, 0, u64::MAX));
        let mut forged = net.clone();
        forged.params = QParams { kind: LearnerKind::QTable, ..QParams::TABLE_8_3 };
        let bytes = forged.checkpoint(0, 4);
        assert!(matches!(QLearner::restore_for(&bytes, &forged.params, 0, 4), Err(CheckpointError::Inconsistent(_))));
    }
}
