//! The one place where protocol messages become bytes and back.
//!
//! A frame is two bytes of [`PROTOCOL_VERSION`] (little endian) followed by
//! the bincode 2 (standard configuration, serde) encoding of a [`Message`].
//! The version comes first and outside bincode so that a frame from another
//! version is reported as such, not as garbage.
//!
//! Decoding never panics, allocates at most [`MAX_FRAME`] bytes, and only
//! returns messages that pass [`Validate`]: wrong versions, truncated or
//! over-long frames, trailing bytes, NaN and infinities, out-of-range values
//! and over-long lists are all [`DecodeError`]s. Shells count and log them
//! with [`RejectCounter`].

use std::sync::atomic::{AtomicU64, Ordering};

use crate::PROTOCOL_VERSION;
use crate::messages::{InvalidMessage, Message, Validate};

/// Largest frame accepted, bytes. A neighbourhood message of 4096 candidates
/// of 50 parameters is about 1.7 MB; sensor readings are under 200 bytes.
pub const MAX_FRAME: usize = 1 << 24;

const HEADER: usize = 2;

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_FRAME>()
}

/// Why a frame was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("frame of {len} bytes is too short for the version header")]
    TooShort { len: usize },
    #[error("frame of {len} bytes exceeds the limit of {max}")]
    TooLong { len: usize, max: usize },
    #[error("frame has protocol version {found}, expected {expected}")]
    WrongVersion { found: u16, expected: u16 },
    #[error("frame body does not decode: {0}")]
    Malformed(String),
    #[error("frame has {extra} trailing bytes after the message")]
    TrailingBytes { extra: usize },
    #[error("frame decodes to an invalid message: {0}")]
    Invalid(#[from] InvalidMessage),
}

/// Encodes a message into a frame.
///
/// Panics only if serde itself fails on one of our own plain data types,
/// which cannot happen for the types in [`crate::messages`].
pub fn encode(message: &Message) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    bincode::serde::encode_into_std_write(message, &mut out, config())
        .expect("protocol messages are plain data and always encode");
    out
}

/// Decodes and validates a frame.
pub fn decode(frame: &[u8]) -> Result<Message, DecodeError> {
    if frame.len() < HEADER {
        return Err(DecodeError::TooShort { len: frame.len() });
    }
    if frame.len() > MAX_FRAME + HEADER {
        return Err(DecodeError::TooLong { len: frame.len(), max: MAX_FRAME + HEADER });
    }
    let found = u16::from_le_bytes([frame[0], frame[1]]);
    if found != PROTOCOL_VERSION {
        return Err(DecodeError::WrongVersion { found, expected: PROTOCOL_VERSION });
    }
    let body = &frame[HEADER..];
    let (message, used): (Message, usize) =
        bincode::serde::decode_from_slice(body, config()).map_err(|e| DecodeError::Malformed(e.to_string()))?;
    if used != body.len() {
        return Err(DecodeError::TrailingBytes { extra: body.len() - used });
    }
    message.validate()?;
    Ok(message)
}

/// Counts rejected frames and logs each one; shared by every process shell.
#[derive(Debug, Default)]
pub struct RejectCounter {
    rejected: AtomicU64,
}

impl RejectCounter {
    pub fn new() -> Self {
        Self::default()
    }

    /// Decodes a frame received on `key`; on failure, counts it, logs it with
    /// the key and returns `None`.
    pub fn decode(&self, key: &str, frame: &[u8]) -> Option<Message> {
        match decode(frame) {
            Ok(m) => Some(m),
            Err(error) => {
                let total = self.rejected.fetch_add(1, Ordering::Relaxed) + 1;
                tracing::warn!(%key, %error, rejected_total = total, "rejected frame");
                None
            }
        }
    }

    /// Frames rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::*;
    use crate::stats::Stats;
    use proptest::prelude::*;

    fn finite() -> impl Strategy<Value = f64> {
        -1e6f64..1e6
    }

    fn angle() -> impl Strategy<Value = f64> {
        -std::f64::consts::PI..std::f64::consts::PI
    }

    fn pose() -> impl Strategy<Value = Pose> {
        (finite(), finite(), angle()).prop_map(|(x, y, theta)| Pose { x, y, theta })
    }

    fn rab() -> impl Strategy<Value = RabObservation> {
        (any::<u16>(), 0.0f64..3.3, angle(), prop::option::of(angle())).prop_map(
            |(robot, range, bearing, relative_heading)| RabObservation { robot, range, bearing, relative_heading },
        )
    }

    fn reading() -> impl Strategy<Value = SensorReading> {
        (
            any::<u16>(),
            any::<u64>(),
            any::<u32>(),
            prop::array::uniform9(0.0f64..=1.0),
            prop::array::uniform2(finite()),
            pose(),
            prop::collection::vec(rab(), 0..8),
        )
            .prop_map(|(robot, round, step, ir, wheel_travel, odometry, rab)| SensorReading {
                robot,
                round,
                step,
                ir,
                wheel_travel,
                odometry,
                rab,
            })
    }

    fn command() -> impl Strategy<Value = WheelCommand> {
        (any::<u16>(), any::<u64>(), any::<u32>(), -1.0f64..=1.0, -1.0f64..=1.0).prop_map(
            |(robot, round, step, left, right)| WheelCommand {
                robot,
                round,
                step,
                speeds: WheelSpeeds { left, right },
            },
        )
    }

    fn stats() -> impl Strategy<Value = Stats> {
        prop::collection::vec(finite(), 0..20).prop_map(|xs| Stats::from_samples(&xs))
    }

    fn particle_state() -> impl Strategy<Value = ParticleState> {
        (1usize..30).prop_flat_map(|d| {
            (
                any::<u32>(),
                prop::collection::vec(finite(), d),
                prop::collection::vec(finite(), d),
                prop::option::of((
                    prop::collection::vec(finite(), d),
                    prop::collection::vec((any::<u32>(), stats()), 1..4),
                )),
            )
                .prop_map(|(particle, position, velocity, best)| ParticleState {
                    particle,
                    position,
                    velocity,
                    best: best.map(|(params, cs)| CarriedBest {
                        params,
                        contributions: cs
                            .into_iter()
                            .map(|(contributor, stats)| Contribution { contributor, stats })
                            .collect(),
                    }),
                })
        })
    }

    fn neighbour() -> impl Strategy<Value = NeighbourUpdate> {
        let entry = (any::<u32>(), any::<u32>(), any::<u32>(), prop::collection::vec(finite(), 1..60), stats())
            .prop_map(|(particle, serial, contributor, params, stats)| CandidateStats {
                id: CandidateId { particle, serial },
                contributor,
                params,
                stats,
            });
        (any::<u32>(), any::<u32>(), any::<u32>(), prop::collection::vec(entry, 0..6))
            .prop_map(|(from, iteration, phase, entries)| NeighbourUpdate { from, iteration, phase, entries })
    }

    fn view() -> impl Strategy<Value = ViewFrame> {
        let robot = (
            any::<u16>(),
            pose(),
            0u8..3,
            0u8..IR_SENSORS as u8,
            0.0f64..=1.0,
            any::<bool>(),
            prop::collection::vec(any::<u16>(), 0..4),
        )
            .prop_map(|(robot, p, status, ir_sensor, ir_value, contact, neighbours)| RobotView {
                robot,
                x: p.x,
                y: p.y,
                theta: p.theta,
                status: [RobotPresence::Active, RobotPresence::Still, RobotPresence::Removed][status as usize],
                ir_sensor,
                ir_value,
                contact,
                neighbours,
            });
        (any::<u64>(), any::<u32>(), any::<u32>(), 0.001f64..1.0, any::<u64>(), prop::collection::vec(robot, 0..6))
            .prop_map(|(round, step, steps, step_seconds, layout, robots)| ViewFrame {
                round,
                step,
                steps,
                step_seconds,
                layout,
                robots,
            })
    }

    fn layout() -> impl Strategy<Value = ArenaLayout> {
        let obstacle = (any::<bool>(), finite(), finite(), 0.0f64..2.0, 0.0f64..2.0, angle()).prop_map(
            |(circle, x, y, a, b, angle)| {
                if circle {
                    Obstacle::Circle { x, y, radius: a }
                } else {
                    Obstacle::Box { x, y, half_x: a, half_y: b, angle }
                }
            },
        );
        (any::<u64>(), prop::option::of(prop::array::uniform4(finite())), prop::collection::vec(obstacle, 0..8))
            .prop_map(|(round, interior, obstacles)| ArenaLayout {
                round,
                name: "square-2m".into(),
                interior,
                obstacles,
                robot_radius: 0.0653,
            })
    }

    fn message() -> impl Strategy<Value = Message> {
        prop_oneof![
            view().prop_map(Message::View),
            layout().prop_map(Message::Layout),
            reading().prop_map(Message::Reading),
            command().prop_map(Message::Command),
            neighbour().prop_map(Message::Neighbour),
            (
                any::<u64>(),
                prop::collection::vec(any::<u16>(), 0..10),
                any::<u32>(),
                0.001f64..1.0,
                prop::collection::vec((any::<u16>(), any::<bool>(), any::<u32>()), 0..4),
                prop::collection::vec(any::<u16>(), 0..4),
            )
                .prop_map(|(round, robots, steps, step_seconds, changes, retired)| {
                    let changes = changes
                        .into_iter()
                        .map(|(robot, back, at)| RingChange {
                            robot,
                            kind: if back { ChangeKind::Rejoin } else { ChangeKind::Retire },
                            at,
                        })
                        .collect();
                    Message::RoundStart(RoundStart { round, robots, steps, step_seconds, changes, retired })
                }),
            (any::<u64>(), prop::collection::vec(any::<u16>(), 0..10), prop::option::of(finite())).prop_map(
                |(round, robots, global_fitness)| Message::RoundEnd(RoundEnd { round, robots, global_fitness })
            ),
            (
                any::<u16>(),
                any::<u64>(),
                any::<bool>(),
                any::<u32>(),
                any::<bool>(),
                prop::collection::vec((any::<u16>(), any::<u32>()), 0..3)
            )
                .prop_map(|(robot, round, done, frontier, joining, ps)| Message::Ready(Ready {
                    robot,
                    round,
                    done,
                    frontier,
                    joining,
                    proposals: ps
                        .into_iter()
                        .map(|(robot, at)| RingChange { robot, kind: ChangeKind::Retire, at })
                        .collect(),
                })),
            (
                any::<u16>(),
                any::<u64>(),
                prop::option::of((any::<u32>(), any::<u32>(), finite())),
                prop::collection::vec(neighbour(), 0..3),
                any::<bool>()
            )
                .prop_map(|(robot, round, ev, updates, done)| Message::Report(RoundReport {
                    robot,
                    round,
                    evaluation: ev.map(|(particle, serial, fitness)| Evaluation {
                        candidate: CandidateId { particle, serial },
                        fitness
                    }),
                    updates,
                    done,
                })),
            (
                any::<u64>(),
                prop::collection::vec(
                    (any::<u16>(), any::<u32>(), any::<u32>(), prop::collection::vec(finite(), 1..30)),
                    0..5
                )
            )
                .prop_map(|(round, es)| Message::Assignment(Assignment {
                    round,
                    done: round % 2 == 0,
                    entries: es
                        .into_iter()
                        .map(|(robot, particle, serial, params)| AssignmentEntry {
                            robot,
                            // Every fourth entry: nothing to run yet.
                            candidate: (particle % 4 != 0).then_some(CandidateId { particle, serial }),
                            params
                        })
                        .collect(),
                })),
            (any::<u16>(), any::<u64>(), any::<u32>(), any::<u64>(), finite(), any::<u64>()).prop_map(
                |(robot, round, iteration, evaluations, best_estimate, best_samples)| {
                    Message::Progress(Progress { robot, round, iteration, evaluations, best_estimate, best_samples })
                }
            ),
            Just(Message::Control(Control::Stop)),
            (any::<u64>(), any::<bool>()).prop_map(|(rounds, completed)| Message::RunEnd(RunEnd { rounds, completed })),
            (
                any::<u16>(),
                any::<bool>(),
                prop::collection::vec(
                    (any::<u32>(), any::<u64>(), prop::collection::vec(finite(), 1..10), stats()),
                    0..4
                ),
                prop::collection::vec(particle_state(), 0..4)
            )
                .prop_map(|(robot, coordinator, es, final_state)| Message::History(AgentHistory {
                    learner: if coordinator { Learner::Coordinator } else { Learner::Robot(robot) },
                    owns_particles: !coordinator,
                    retired: robot % 2 == 1,
                    evaluations: es.len() as u64,
                    entries: es
                        .into_iter()
                        .map(|(iteration, evaluations, params, stats)| HistoryEntry {
                            iteration,
                            evaluations,
                            best: BestCandidate { id: CandidateId { particle: 1, serial: iteration }, params, stats },
                            skipped: iteration % 3 == 0,
                        })
                        .collect(),
                    fillers: vec![FillerRecord {
                        round: 3,
                        candidate: CandidateId { particle: 0, serial: 1 },
                        fitness: 0.5
                    }],
                    final_state,
                })),
        ]
    }

    fn sample_command(left: f64) -> Message {
        Message::Command(WheelCommand { robot: 1, round: 2, step: 3, speeds: WheelSpeeds { left, right: 0.5 } })
    }

    #[test]
    fn a_command_frame_holds_its_wheel_speeds_as_two_plain_fields() {
        // The speeds are grouped in a struct, but the frame is the same as
        // that of the flat `{ robot, round, step, left, right }` it replaced.
        let flat = bincode::serde::encode_to_vec((1u32, 1u16, 2u64, 3u32, 0.25f64, 0.5f64), config()).unwrap();
        assert_eq!(encode(&sample_command(0.25))[HEADER..], flat[..]);
    }

    #[test]
    fn rejects_wrong_version() {
        let mut frame = encode(&sample_command(0.1));
        frame[0] = frame[0].wrapping_add(1);
        assert!(matches!(decode(&frame), Err(DecodeError::WrongVersion { expected: PROTOCOL_VERSION, .. })));
    }

    #[test]
    fn rejects_nan_and_infinity() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let frame = encode(&sample_command(bad));
            assert!(matches!(decode(&frame), Err(DecodeError::Invalid(InvalidMessage::NotFinite { .. }))), "{bad}");
        }
    }

    #[test]
    fn rejects_out_of_range_and_empty() {
        assert!(matches!(
            decode(&encode(&sample_command(1.5))),
            Err(DecodeError::Invalid(InvalidMessage::OutOfRange { .. }))
        ));
        let empty = Message::Neighbour(NeighbourUpdate {
            from: 0,
            iteration: 0,
            phase: 0,
            entries: vec![CandidateStats {
                id: CandidateId { particle: 0, serial: 0 },
                contributor: 0,
                params: vec![],
                stats: Stats::EMPTY,
            }],
        });
        assert!(matches!(decode(&encode(&empty)), Err(DecodeError::Invalid(InvalidMessage::Empty { .. }))));
    }

    #[test]
    fn rejects_truncation_and_trailing_bytes() {
        let frame = encode(&sample_command(0.1));
        for cut in 0..frame.len() {
            assert!(decode(&frame[..cut]).is_err(), "prefix of {cut} bytes decoded");
        }
        let mut long = frame.clone();
        long.push(0);
        assert_eq!(decode(&long), Err(DecodeError::TrailingBytes { extra: 1 }));
    }

    #[test]
    fn view_frames_with_bad_values_are_rejected() {
        let robot = RobotView {
            robot: 0,
            x: 0.1,
            y: 0.2,
            theta: 0.3,
            status: RobotPresence::Active,
            ir_sensor: 3,
            ir_value: 0.5,
            contact: false,
            neighbours: vec![],
        };
        let frame = |r: RobotView| {
            Message::View(ViewFrame { round: 1, step: 2, steps: 3, step_seconds: 0.032, layout: 1, robots: vec![r] })
        };
        assert!(decode(&encode(&frame(robot.clone()))).is_ok());
        for bad in [
            RobotView { ir_sensor: IR_SENSORS as u8, ..robot.clone() },
            RobotView { ir_value: 1.5, ..robot.clone() },
            RobotView { x: f64::NAN, ..robot.clone() },
        ] {
            assert!(matches!(decode(&encode(&frame(bad))), Err(DecodeError::Invalid(_))));
        }
    }

    #[test]
    fn counter_counts_rejections() {
        let counter = RejectCounter::new();
        assert!(counter.decode("k", &encode(&sample_command(0.2))).is_some());
        assert!(counter.decode("k", &[1]).is_none());
        assert!(counter.decode("k", &encode(&sample_command(f64::NAN))).is_none());
        assert_eq!(counter.rejected(), 2);
    }

    proptest! {
        #[test]
        fn round_trip(m in message()) {
            let frame = encode(&m);
            prop_assert_eq!(decode(&frame), Ok(m));
        }

        #[test]
        fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
            let _ = decode(&bytes);
            let mut framed = PROTOCOL_VERSION.to_le_bytes().to_vec();
            framed.extend_from_slice(&bytes);
            let _ = decode(&framed);
        }

        #[test]
        fn corrupted_frames_never_panic(m in message(), pos in any::<prop::sample::Index>(), byte in any::<u8>()) {
            let mut frame = encode(&m);
            let i = pos.index(frame.len());
            frame[i] = byte;
            if let Ok(decoded) = decode(&frame) {
                prop_assert!(decoded.validate().is_ok());
            }
        }
    }
}
