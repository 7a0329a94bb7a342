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
//! with [`RejectCounter`], whose log is rate-limited ([`RejectLimiter`]: the
//! first few frames in detail, then one count line per interval) so that a
//! flood of bad frames cannot flood the logs.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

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

/// What kind of fault made a frame fail, for the counts (one per
/// [`DecodeError`] variant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum RejectReason {
    TooShort,
    TooLong,
    WrongVersion,
    Malformed,
    TrailingBytes,
    Invalid,
}

impl RejectReason {
    /// Every reason, in the order of [`RejectCounts::by_reason`].
    pub const ALL: [RejectReason; 6] = [
        RejectReason::TooShort,
        RejectReason::TooLong,
        RejectReason::WrongVersion,
        RejectReason::Malformed,
        RejectReason::TrailingBytes,
        RejectReason::Invalid,
    ];

    /// Its name in log lines.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::TooShort => "too-short",
            RejectReason::TooLong => "too-long",
            RejectReason::WrongVersion => "wrong-version",
            RejectReason::Malformed => "malformed",
            RejectReason::TrailingBytes => "trailing-bytes",
            RejectReason::Invalid => "invalid",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl DecodeError {
    /// The kind of fault, for counting.
    pub fn reason(&self) -> RejectReason {
        match self {
            DecodeError::TooShort { .. } => RejectReason::TooShort,
            DecodeError::TooLong { .. } => RejectReason::TooLong,
            DecodeError::WrongVersion { .. } => RejectReason::WrongVersion,
            DecodeError::Malformed(_) => RejectReason::Malformed,
            DecodeError::TrailingBytes { .. } => RejectReason::TrailingBytes,
            DecodeError::Invalid(_) => RejectReason::Invalid,
        }
    }
}

/// The frames a process rejected, in total and by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectCounts {
    pub total: u64,
    /// Indexed like [`RejectReason::ALL`].
    pub by_reason: [u64; 6],
}

impl RejectCounts {
    pub fn of(&self, reason: RejectReason) -> u64 {
        self.by_reason[reason.index()]
    }
}

/// `total 12 (too-short 3, too-long 0, ...)`: the form of the summary line
/// a shell logs when its session ends, which tests read back.
impl std::fmt::Display for RejectCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "total {} (", self.total)?;
        for (i, reason) in RejectReason::ALL.iter().enumerate() {
            let sep = if i == 0 { "" } else { ", " };
            write!(f, "{sep}{} {}", reason.name(), self.by_reason[i])?;
        }
        write!(f, ")")
    }
}

/// How many rejected frames are logged one by one, with their key and
/// error, before the log switches to counts.
pub const DETAILED_REJECTS: u32 = 5;

/// The shortest time between two count lines once the detailed ones are used up.
pub const REJECT_LOG_INTERVAL: Duration = Duration::from_secs(10);

/// What to log for one rejected frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RejectLine {
    /// The frame itself, with its key and error.
    Detail,
    /// Nothing now: it is counted for the next count line.
    Quiet,
    /// A count line: `frames` rejected (this one included) over `over`
    /// without a line of their own.
    Count { frames: u64, over: Duration },
}

/// The rate limit of the reject log, sans-IO: the time comes in as a value
/// (the time since the shell's origin, like the machines' inputs). The first
/// [`DETAILED_REJECTS`] frames are logged in detail; after that at most one
/// line per interval, counting the frames since the previous line. A flood
/// of bad frames thus costs a few lines, not one per frame.
#[derive(Debug, Clone)]
pub struct RejectLimiter {
    detailed_left: u32,
    interval: Duration,
    /// When the current counting window began (the last line logged).
    window_start: Duration,
    /// Frames since the last line logged.
    pending: u64,
}

impl Default for RejectLimiter {
    fn default() -> Self {
        Self::new(DETAILED_REJECTS, REJECT_LOG_INTERVAL)
    }
}

impl RejectLimiter {
    pub fn new(detailed: u32, interval: Duration) -> Self {
        Self { detailed_left: detailed, interval, window_start: Duration::ZERO, pending: 0 }
    }

    /// A frame was rejected at `now`: what to log.
    pub fn reject(&mut self, now: Duration) -> RejectLine {
        if self.detailed_left > 0 {
            self.detailed_left -= 1;
            self.window_start = now;
            return RejectLine::Detail;
        }
        self.pending += 1;
        let over = now.saturating_sub(self.window_start);
        if over >= self.interval {
            let frames = std::mem::take(&mut self.pending);
            self.window_start = now;
            RejectLine::Count { frames, over }
        } else {
            RejectLine::Quiet
        }
    }

    /// The frames counted but not yet logged, as a count line (at the end
    /// of a session, or whenever the shell likes); `None` if there are none.
    pub fn flush(&mut self, now: Duration) -> Option<RejectLine> {
        if self.pending == 0 {
            return None;
        }
        let frames = std::mem::take(&mut self.pending);
        let over = now.saturating_sub(self.window_start);
        self.window_start = now;
        Some(RejectLine::Count { frames, over })
    }
}

/// Counts rejected frames (in total and by reason) and logs them through a
/// [`RejectLimiter`]; shared by every process shell. Safe to use from
/// several receive threads at once.
#[derive(Debug, Default)]
pub struct RejectCounter {
    rejected: AtomicU64,
    by_reason: [AtomicU64; 6],
    limiter: Mutex<RejectLimiter>,
}

impl RejectCounter {
    pub fn new() -> Self {
        Self::default()
    }

    /// A counter whose log follows `limiter`.
    pub fn with_limiter(limiter: RejectLimiter) -> Self {
        Self { limiter: Mutex::new(limiter), ..Self::default() }
    }

    /// Decodes a frame received on `key` at `now` (the shell's time since
    /// its origin); on failure, counts it, logs it if the rate limit lets
    /// it, and returns `None`.
    pub fn decode(&self, key: &str, frame: &[u8], now: Duration) -> Option<Message> {
        match decode(frame) {
            Ok(m) => Some(m),
            Err(error) => {
                self.count(key, &error, now);
                None
            }
        }
    }

    /// Counts and logs a frame rejected with `error`.
    pub fn count(&self, key: &str, error: &DecodeError, now: Duration) {
        let total = self.rejected.fetch_add(1, Ordering::Relaxed) + 1;
        self.by_reason[error.reason().index()].fetch_add(1, Ordering::Relaxed);
        let line = self.limiter.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).reject(now);
        match line {
            RejectLine::Detail => {
                tracing::warn!(%key, %error, rejected_total = total, "rejected frame");
                if total == u64::from(DETAILED_REJECTS) {
                    tracing::warn!(
                        "further rejected frames are counted, one line per {} s at most",
                        REJECT_LOG_INTERVAL.as_secs()
                    );
                }
            }
            RejectLine::Quiet => {}
            RejectLine::Count { frames, over } => tracing::warn!(
                %key,
                %error,
                rejected_total = total,
                "rejected {frames} frames in {:.1} s (the last on this key, with this error)",
                over.as_secs_f64()
            ),
        }
    }

    /// Logs the frames counted since the last line (if any), then the
    /// counts so far: what a shell logs when its session ends.
    pub fn flush(&self, now: Duration) -> RejectCounts {
        let pending = self.limiter.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).flush(now);
        if let Some(RejectLine::Count { frames, over }) = pending {
            tracing::warn!("rejected {frames} more frames in {:.1} s", over.as_secs_f64());
        }
        let counts = self.counts();
        if counts.total > 0 {
            tracing::warn!("rejected frames this session: {counts}");
        }
        counts
    }

    /// Frames rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    /// Frames rejected so far, by reason.
    pub fn counts(&self) -> RejectCounts {
        let mut by_reason = [0; 6];
        for (n, a) in by_reason.iter_mut().zip(&self.by_reason) {
            *n = a.load(Ordering::Relaxed);
        }
        RejectCounts { total: self.rejected(), by_reason }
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
                prop::collection::vec((any::<u16>(), any::<u32>()), 0..3),
                prop::collection::vec(any::<u16>(), 0..3)
            )
                .prop_map(|(robot, round, done, frontier, joining, ps, retired)| Message::Ready(Ready {
                    robot,
                    round,
                    done,
                    frontier,
                    joining,
                    proposals: ps
                        .into_iter()
                        .map(|(robot, at)| RingChange { robot, kind: ChangeKind::Retire, at })
                        .collect(),
                    retired,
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
                    globals: vec![FillerRecord {
                        round: 4,
                        candidate: CandidateId { particle: 1, serial: 2 },
                        fitness: 0.25
                    }],
                    final_state,
                    q_learning: None,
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
    fn counter_counts_rejections_by_reason() {
        let counter = RejectCounter::new();
        let t = Duration::ZERO;
        assert!(counter.decode("k", &encode(&sample_command(0.2)), t).is_some());
        assert!(counter.decode("k", &[1], t).is_none());
        assert!(counter.decode("k", &encode(&sample_command(f64::NAN)), t).is_none());
        let mut wrong = encode(&sample_command(0.2));
        wrong[0] ^= 0xff;
        assert!(counter.decode("k", &wrong, t).is_none());
        assert!(counter.decode("k", &[PROTOCOL_VERSION as u8, 0, 200, 200, 200], t).is_none());
        let mut long = encode(&sample_command(0.2));
        long.push(7);
        assert!(counter.decode("k", &long, t).is_none());
        assert!(counter.decode("k", &vec![0; MAX_FRAME + HEADER + 1], t).is_none());
        let counts = counter.counts();
        assert_eq!(counter.rejected(), 6);
        assert_eq!(counts.total, 6);
        for reason in RejectReason::ALL {
            assert_eq!(counts.of(reason), 1, "{}", reason.name());
        }
        assert_eq!(
            counts.to_string(),
            "total 6 (too-short 1, too-long 1, wrong-version 1, malformed 1, trailing-bytes 1, invalid 1)"
        );
    }

    #[test]
    fn the_first_rejects_are_detailed_then_counted_per_interval() {
        let s = Duration::from_secs;
        let mut limiter = RejectLimiter::new(3, s(10));
        let lines: Vec<RejectLine> = (0..3).map(|i| limiter.reject(s(i))).collect();
        assert_eq!(lines, vec![RejectLine::Detail; 3]);
        // The window starts at the last detailed line (2 s): quiet until 12 s.
        for t in [2, 5, 11] {
            assert_eq!(limiter.reject(s(t)), RejectLine::Quiet, "at {t} s");
        }
        assert_eq!(limiter.reject(s(12)), RejectLine::Count { frames: 4, over: s(10) });
        assert_eq!(limiter.reject(s(13)), RejectLine::Quiet);
        assert_eq!(limiter.reject(s(40)), RejectLine::Count { frames: 2, over: s(28) });
        assert_eq!(limiter.flush(s(41)), None, "nothing pending");
        assert_eq!(limiter.reject(s(42)), RejectLine::Quiet);
        assert_eq!(
            limiter.flush(s(45)),
            Some(RejectLine::Count { frames: 1, over: s(5) }),
            "since the last line, at 40 s"
        );
        assert_eq!(limiter.flush(s(46)), None);
    }

    #[test]
    fn a_flood_of_rejects_costs_a_line_per_interval() {
        // 100,000 frames over 60 s: 5 detailed lines, then one per 10 s.
        let mut limiter = RejectLimiter::default();
        let mut lines = 0;
        let mut counted = 0;
        for i in 0..100_000u64 {
            match limiter.reject(Duration::from_micros(i * 600)) {
                RejectLine::Detail => lines += 1,
                RejectLine::Quiet => {}
                RejectLine::Count { frames, over } => {
                    assert!(over >= REJECT_LOG_INTERVAL);
                    counted += frames;
                    lines += 1;
                }
            }
        }
        if let Some(RejectLine::Count { frames, .. }) = limiter.flush(Duration::from_secs(60)) {
            counted += frames;
            lines += 1;
        }
        assert_eq!(counted + u64::from(DETAILED_REJECTS), 100_000, "every frame is in some line");
        assert!(lines <= DETAILED_REJECTS as usize + 7, "{lines} lines");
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
