//! Messages exchanged between the arena, the agents and the launcher.
//!
//! Everything here is plain data. Units are SI (metres, seconds, radians);
//! angles are measured counter-clockwise, with x forward and y to the left of
//! the robot (the Webots convention of `shared/reference/khepera3.md`).
//! Wheel speeds are normalised to [-1, 1], 1 being the thesis' 0.25 m/s
//! (section 5.4.1).
//!
//! [`Validate`] states what a well-formed message is; the codec refuses to
//! hand out a message that fails it.

use serde::{Deserialize, Serialize};

use crate::stats::Stats;

/// Identifies one robot (and so one agent process) in an experiment.
pub type RobotId = u16;

/// Number of infrared proximity sensors of a Khepera III (section 3.1).
pub const IR_SENSORS: usize = 9;

/// Where a sensor sits on the robot: position in the robot frame (axle
/// midpoint, x forward, y left, metres) and the direction it faces
/// (radians, counter-clockwise from forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorPose {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

const fn deg(d: f64) -> f64 {
    d * std::f64::consts::PI / 180.0
}

/// The IR sensors ds0..ds8 in K-Team order: back-left, left 90, left 45,
/// front-left, front-right, right 45, right 90, back-right, back (Webots
/// `Khepera3.proto`; ds7's yaw mirrors ds0's, see `khepera3.md`).
pub const IR_SENSOR_POSES: [SensorPose; IR_SENSORS] = [
    SensorPose { x: -0.0404, y: 0.0496, yaw: deg(129.2) },
    SensorPose { x: 0.0148, y: 0.063, yaw: deg(76.7) },
    SensorPose { x: 0.0488, y: 0.0454, yaw: deg(42.8) },
    SensorPose { x: 0.0656, y: 0.0155, yaw: deg(13.3) },
    SensorPose { x: 0.0656, y: -0.0155, yaw: deg(-13.4) },
    SensorPose { x: 0.0488, y: -0.0454, yaw: deg(-42.9) },
    SensorPose { x: 0.0148, y: -0.063, yaw: deg(-76.8) },
    SensorPose { x: -0.0404, y: -0.0496, yaw: deg(-129.2) },
    SensorPose { x: -0.055, y: 0.0, yaw: deg(180.0) },
];

/// Upper bound on robots in one experiment; bounds the length of
/// range-and-bearing lists a decoder accepts.
pub const MAX_ROBOTS: usize = 1024;

/// Upper bound on the length of a parameter vector a decoder accepts (the
/// largest thesis controller has 50 parameters; benchmark functions may use
/// more dimensions).
pub const MAX_PARAMS: usize = 4096;

/// Most particles a message describes.
pub const MAX_PARTICLES: usize = 1 << 16;
/// Upper bound on obstacles in an [`ArenaLayout`] a decoder accepts (an
/// environment's random cylinders are limited to 100 000).
pub const MAX_OBSTACLES: usize = 200_000;

/// Upper bound on the parameters of a Q-learner's policy (a Q-table has
/// 512 x 25).
pub const MAX_POLICY: usize = 1 << 16;
/// Upper bound on the episodes a Q-learner's history holds.
pub const MAX_EPISODES: usize = 1 << 22;

/// Upper bound on candidates in one neighbourhood message.
pub const MAX_CANDIDATES: usize = 4096;

/// A planar pose: position in metres, heading in radians.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// One neighbour as seen by the range and bearing board (sections 3.1, 9.1.2).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct RabObservation {
    /// The neighbour's id, which the board communicates.
    pub robot: RobotId,
    /// Distance between centres, metres (at most 3.3 m).
    pub range: f64,
    /// Direction to the neighbour in the observer's frame, radians in (-pi, pi].
    pub bearing: f64,
    /// The neighbour's heading relative to the observer's, radians in
    /// (-pi, pi], as estimated by exchanging bearings (section 9.3.1); `None`
    /// when the exchange did not succeed.
    pub relative_heading: Option<f64>,
}

/// What one robot senses at one control step. Sent by the arena on the
/// robot's own key; contains nothing a real robot could not measure. The
/// default is robot 0 at the first step of round 0 with nothing in range,
/// which tests complete with `..Default::default()`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct SensorReading {
    pub robot: RobotId,
    /// Evaluation round this step belongs to.
    pub round: u64,
    /// Control step within the round, from 0.
    pub step: u32,
    /// Normalised proximity of each IR sensor, in [0, 1]: 1 touching, 0 at
    /// 10 cm or more (section 3.1). K-Team order ds0..ds8.
    pub ir: [f64; IR_SENSORS],
    /// Distance each wheel (left, right) travelled during the last step as the
    /// encoders measured it, metres. Includes wheel slip.
    pub wheel_travel: [f64; 2],
    /// The robot's own dead-reckoning estimate of its pose relative to where
    /// the round started, integrated from the encoders. Drifts from the truth.
    pub odometry: Pose,
    /// Neighbours currently in line of sight and range.
    pub rab: Vec<RabObservation>,
}

/// A pair of normalised wheel speeds, each in [-1, 1] (1 is the thesis'
/// 0.25 m/s, section 5.4.1; negative turns the wheel backwards). What a
/// controller answers, what a [`WheelCommand`] carries and what the world
/// steps with and reports.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct WheelSpeeds {
    /// Normalised left wheel speed in [-1, 1].
    pub left: f64,
    /// Normalised right wheel speed in [-1, 1].
    pub right: f64,
}

impl WheelSpeeds {
    pub fn new(left: f64, right: f64) -> Self {
        Self { left, right }
    }

    /// Both speeds clamped to [-1, 1]; NaN becomes 0 (a stopped wheel), so a
    /// controller can never command an impossible speed.
    pub fn clamped(self) -> Self {
        let c = |v: f64| if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) };
        Self { left: c(self.left), right: c(self.right) }
    }
}

/// An agent's answer to a [`SensorReading`]: the wheel speeds to apply
/// during the next control step.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct WheelCommand {
    pub robot: RobotId,
    pub round: u64,
    pub step: u32,
    /// The wheel speeds to apply (bincode writes them as their two fields in
    /// order, so the frame is the same as before they were grouped).
    pub speeds: WheelSpeeds,
}

/// Names one candidate solution: the particle that created it and a serial
/// number that the particle increments for every new position it takes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CandidateId {
    pub particle: u32,
    pub serial: u32,
}

/// The statistics one contributor gathered for one candidate, together with
/// the candidate's parameter vector (so that a neighbour can adopt it as its
/// neighbourhood best).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct CandidateStats {
    pub id: CandidateId,
    /// The particle whose evaluations these statistics summarise. Keeping
    /// contributions apart is what makes merging exact and idempotent.
    pub contributor: u32,
    pub params: Vec<f64>,
    pub stats: Stats,
}

/// What a particle shares with its ring neighbours.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct NeighbourUpdate {
    /// Sending particle.
    pub from: u32,
    /// Optimiser iteration the update belongs to.
    pub iteration: u32,
    /// Allocation sub-step within the iteration (0 for algorithms without one).
    pub phase: u32,
    pub entries: Vec<CandidateStats>,
}

/// The arena announces an evaluation round.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RoundStart {
    pub round: u64,
    /// Robots taking part, ascending.
    pub robots: Vec<RobotId>,
    /// Control steps in the round (t_e divided by the control step).
    pub steps: u32,
    /// Control step length, seconds.
    pub step_seconds: f64,
    /// Ring changes every learner applies when the round starts, before any
    /// report of this round, in this order (faults: a robot lost, or back).
    pub changes: Vec<RingChange>,
    /// The robots whose particles are retired once `changes` are applied,
    /// ascending: a returning agent's ring is the ring over all the others.
    pub retired: Vec<RobotId>,
}

/// Whether a ring change takes a robot's particles out or brings them back.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChangeKind {
    /// The robot's agent is gone: its particles retire and the ring closes
    /// around them.
    Retire,
    /// The robot's agent is back (restarted from its checkpoint, fresh, or
    /// late): its particles take their place in the ring again.
    Rejoin,
}

/// One ring change the arena announces in a [`RoundStart`].
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub struct RingChange {
    pub robot: RobotId,
    pub kind: ChangeKind,
    /// The iteration from which the new ring counts: the largest frontier
    /// the ready agents reported, so that no particle whose links change has
    /// started it.
    pub at: u32,
}

/// The arena closes an evaluation round.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RoundEnd {
    pub round: u64,
    /// Robots that completed the round, ascending.
    pub robots: Vec<RobotId>,
    /// Global metric of the round where the experiment needs one (flocking,
    /// centralised learning, reporting), computed from ground truth.
    pub global_fitness: Option<f64>,
}

/// An agent is ready for an evaluation round: it has processed every report
/// of the previous round and chosen what its robot will run.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Ready {
    pub robot: RobotId,
    pub round: u64,
    /// Every particle of this agent has finished its iterations (a follower:
    /// its coordinator said so). When every ready agent is done, the arena
    /// ends the run instead of starting the round.
    pub done: bool,
    /// The first iteration none of this agent's particles has started: the
    /// arena announces ring changes at the largest frontier of the ready
    /// agents.
    pub frontier: u32,
    /// The agent is (re)joining a running experiment: it waits for the
    /// arena to bring its particles back into the ring and does not take
    /// part in this round.
    pub joining: bool,
    /// For each ring change this agent expects (a neighbour it saw go, a
    /// retired robot it saw come back), the earliest iteration its own
    /// particles accept it at: the arena takes the largest of these rather
    /// than of the frontiers, so the ring closes as early as the particles
    /// next to the change allow.
    pub proposals: Vec<RingChange>,
    /// The robots whose particles this agent holds as retired, ascending.
    /// An arena that starts in a running experiment (restarted, or a new
    /// one after every role gave up) adopts them at its first barrier, so
    /// that it retires nobody twice and tells an agent that resumed from an
    /// old resume point, while the swarm went on without it, that it is
    /// out of the ring (`arena::membership`).
    pub retired: Vec<RobotId>,
}

/// One evaluation a robot ran in a round, as the agent measured it.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    pub candidate: CandidateId,
    /// The fitness measured with the robot's local metric (or the global one
    /// where the experiment says so).
    pub fitness: f64,
}

/// What an agent publishes once per round, after the round ends: the
/// evaluation it ran, and the neighbour updates that evaluation produced.
/// Exactly one per agent per round, even when empty, so that every
/// neighbour can wait for it: that is what makes the distributed run
/// deterministic.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RoundReport {
    pub robot: RobotId,
    pub round: u64,
    pub evaluation: Option<Evaluation>,
    pub updates: Vec<NeighbourUpdate>,
    /// Every particle of this agent has finished its iterations.
    pub done: bool,
}

/// The coordinator (centralised algorithms) tells each robot what to run.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Assignment {
    pub round: u64,
    pub entries: Vec<AssignmentEntry>,
    /// The coordinator's swarm has finished its iterations (entries then
    /// still say what to run, so the run can end cleanly).
    pub done: bool,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct AssignmentEntry {
    pub robot: RobotId,
    /// What the robot runs; `None` when the coordinator has nothing to give
    /// yet (no request left and no best known): the robot stands still.
    pub candidate: Option<CandidateId>,
    pub params: Vec<f64>,
}

/// Progress of a learner, for people watching (the launcher's progress bar).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    pub robot: RobotId,
    pub round: u64,
    /// Lowest iteration any of the agent's particles is in.
    pub iteration: u32,
    /// Evaluations this agent has run so far.
    pub evaluations: u64,
    /// The best estimated fitness the agent knows of, and its sample count.
    pub best_estimate: f64,
    pub best_samples: u64,
}

/// A candidate as an optimiser believes it: what it is and how good it
/// seems (estimated fitness = `stats.mean`, supported by `stats.count`
/// samples).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct BestCandidate {
    pub id: CandidateId,
    pub params: Vec<f64>,
    pub stats: Stats,
}

/// One iteration of an optimiser's history.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct HistoryEntry {
    pub iteration: u32,
    /// Evaluations used so far by the particles this history covers.
    pub evaluations: u64,
    pub best: BestCandidate,
    /// The iteration was skipped (its particles were away: a lost robot
    /// that came back); `best` is the unchanged personal best.
    pub skipped: bool,
}

/// A re-evaluation of its best that a robot ran while it had nothing to
/// evaluate.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct FillerRecord {
    pub round: u64,
    pub candidate: CandidateId,
    pub fitness: f64,
}

/// Who learns: one robot's agent, or the coordinator of a centralised
/// algorithm.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Learner {
    Robot(RobotId),
    Coordinator,
}

/// What a learner hands over at the end of a run (or when asked): the
/// history of its particles. Sent by each agent (and by the coordinator)
/// so that the launcher can merge the swarm's history without reading any
/// process's files.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct AgentHistory {
    pub learner: Learner,
    /// Whether this learner owns particles (robots without particles send an
    /// empty history that does not take part in the merge).
    pub owns_particles: bool,
    /// Its particles were out of the ring at the end (lost and not brought
    /// back in time): their history counts frozen from its last record, as
    /// a dead agent's does.
    pub retired: bool,
    pub evaluations: u64,
    pub entries: Vec<HistoryEntry>,
    pub fillers: Vec<FillerRecord>,
    /// The global metric of each round this learner's robot evaluated a
    /// candidate in, while learning with a local metric (`fitness` is the
    /// round's global value): what figures 9.3b and 9.11b plot beside the
    /// local one for heterogeneous learning. Empty when the arena measures
    /// no global metric. A restarted agent's starts at its restart.
    pub globals: Vec<FillerRecord>,
    /// The final state of its particles, ascending by particle: what a
    /// later run can start from (section 5.7's simulate-and-transfer).
    pub final_state: Vec<ParticleState>,
    /// A Q-learner's history (section 8.2.2; `None` for the optimisers): it
    /// owns no particles and its `entries` are empty.
    pub q_learning: Option<QHistory>,
}

/// What a Q-learner (section 8.2.2) hands over: its own learning, one
/// robot's, with no particles and nothing shared.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct QHistory {
    /// The mean reward (equation 8.1) of every completed episode, in order.
    pub rewards: Vec<f64>,
    /// The learnt Q-function as the parameters of its greedy policy (the
    /// `q-table` or `q-network` controller).
    pub policy: Vec<f64>,
}

/// A particle's state at the end of a run (section 5.7, figure 5.10: "the
/// pool of candidate solutions" a hybrid run transfers): its last position
/// and velocity (equations 3.7, 3.8) and its personal best with the samples
/// behind it, kept per contributor so that the next run's evaluations
/// average with them exactly (equation 11.5's merge).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ParticleState {
    pub particle: u32,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    /// `None` before its first evaluated iteration.
    pub best: Option<CarriedBest>,
}

/// A personal best as a [`ParticleState`] carries it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct CarriedBest {
    pub params: Vec<f64>,
    /// Per contributor (a particle whose evaluations these are), ascending.
    pub contributions: Vec<Contribution>,
}

/// The samples one particle contributed to a candidate.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Contribution {
    pub contributor: u32,
    pub stats: Stats,
}

/// The arena ends the run: every learner is done (or the launcher said stop).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct RunEnd {
    /// Rounds played.
    pub rounds: u64,
    /// Whether the learners finished (false: stopped early).
    pub completed: bool,
}

/// What one robot looks like in a [`ViewFrame`]: where it truly is and
/// what it senses most. Ground truth, for people only (no agent subscribes
/// to the view keys).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RobotView {
    pub robot: RobotId,
    /// True pose of the axle midpoint, world frame (metres, radians).
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub status: RobotPresence,
    /// The most active IR sensor (K-Team order, see [`IR_SENSOR_POSES`])
    /// and its normalised value in [0, 1] (0: nothing within 10 cm).
    pub ir_sensor: u8,
    pub ir_value: f64,
    /// The robot was obstructed during the last step.
    pub contact: bool,
    /// The neighbours its range and bearing board sees (empty without one).
    pub neighbours: Vec<RobotId>,
}

/// Whether a robot drives in the round a [`ViewFrame`] shows.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotPresence {
    /// It takes part in the round.
    Active,
    /// Its agent is out of the round (lost or not there yet): it stands
    /// still where it is, an obstacle.
    Still,
    /// It is out of the arena.
    Removed,
}

/// A picture of the arena for people watching (`swarm view`): every robot
/// at one control step, published by the arena on `arena/view/frame` at
/// most 30 times per second of wall clock, on a droppable key. It carries
/// ground truth, which is why nothing but a viewer listens to it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ViewFrame {
    pub round: u64,
    /// Control steps done in the round (the robots are where this step starts).
    pub step: u32,
    /// Control steps in the round, and their length in seconds: the
    /// evaluation span t_e is their product.
    pub steps: u32,
    pub step_seconds: f64,
    /// The round of the [`ArenaLayout`] the robots are in (the world is
    /// re-placed every round unless the layout is fixed).
    pub layout: u64,
    /// Every robot of the world, by id.
    pub robots: Vec<RobotView>,
}

/// A fixed obstacle of an [`ArenaLayout`].
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub enum Obstacle {
    /// A cylinder of `radius` at (`x`, `y`).
    Circle { x: f64, y: f64, radius: f64 },
    /// A box (wall, block) centred at (`x`, `y`) with half extents
    /// `half_x` by `half_y`, rotated by `angle` radians.
    Box { x: f64, y: f64, half_x: f64, half_y: f64, angle: f64 },
}

/// The geometry of the arena in one round (`arena/view/layout`): its free
/// interior and every obstacle, walls included. Published when a round
/// re-places the world, and again every second for viewers that join late.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ArenaLayout {
    pub round: u64,
    /// The environment's name (a preset's, or an arena file's).
    pub name: String,
    /// The free interior (min x, min y, max x, max y), `None` if unbounded.
    pub interior: Option<[f64; 4]>,
    pub obstacles: Vec<Obstacle>,
    /// Robot body radius, metres.
    pub robot_radius: f64,
}

/// Orders from the launcher.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Finish the current step and exit cleanly.
    Stop,
}

/// Every message of the protocol, so that a frame names its own type.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub enum Message {
    Reading(SensorReading),
    Command(WheelCommand),
    Neighbour(NeighbourUpdate),
    RoundStart(RoundStart),
    RoundEnd(RoundEnd),
    Ready(Ready),
    Report(RoundReport),
    Assignment(Assignment),
    Progress(Progress),
    Control(Control),
    History(AgentHistory),
    RunEnd(RunEnd),
    View(ViewFrame),
    Layout(ArenaLayout),
}

/// Why a decoded message is not well formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidMessage {
    #[error("field {field} is not finite: {value}")]
    NotFinite { field: &'static str, value: f64 },
    #[error("field {field} is out of range: {value}")]
    OutOfRange { field: &'static str, value: f64 },
    #[error("list {field} has {len} entries, more than the limit of {max}")]
    TooLong { field: &'static str, len: usize, max: usize },
    #[error("list {field} is empty")]
    Empty { field: &'static str },
    #[error("list {field} has {len} entries, expected {expected}")]
    Length { field: &'static str, len: usize, expected: usize },
}

/// Structural checks a message must pass before anybody uses it.
pub trait Validate {
    fn validate(&self) -> Result<(), InvalidMessage>;
}

fn finite(field: &'static str, value: f64) -> Result<(), InvalidMessage> {
    if value.is_finite() { Ok(()) } else { Err(InvalidMessage::NotFinite { field, value }) }
}

fn within(field: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), InvalidMessage> {
    finite(field, value)?;
    if (lo..=hi).contains(&value) { Ok(()) } else { Err(InvalidMessage::OutOfRange { field, value }) }
}

fn bounded<T>(field: &'static str, list: &[T], max: usize) -> Result<(), InvalidMessage> {
    if list.len() > max { Err(InvalidMessage::TooLong { field, len: list.len(), max }) } else { Ok(()) }
}

impl AgentHistory {
    /// Whether the coordinator sent it.
    pub fn is_coordinator(&self) -> bool {
        self.learner == Learner::Coordinator
    }

    /// How much learning it holds: its iterations, or a Q-learner's
    /// episodes.
    pub fn completed(&self) -> usize {
        match &self.q_learning {
            Some(q) => q.rewards.len(),
            None => self.entries.len(),
        }
    }

    /// The robot whose agent sent it (`None`: the coordinator).
    pub fn robot(&self) -> Option<RobotId> {
        match self.learner {
            Learner::Robot(r) => Some(r),
            Learner::Coordinator => None,
        }
    }
}

impl Validate for Pose {
    fn validate(&self) -> Result<(), InvalidMessage> {
        finite("pose.x", self.x)?;
        finite("pose.y", self.y)?;
        finite("pose.theta", self.theta)
    }
}

impl Validate for SensorReading {
    fn validate(&self) -> Result<(), InvalidMessage> {
        for &v in &self.ir {
            within("ir", v, 0.0, 1.0)?;
        }
        for &v in &self.wheel_travel {
            finite("wheel_travel", v)?;
        }
        self.odometry.validate()?;
        bounded("rab", &self.rab, MAX_ROBOTS)?;
        for o in &self.rab {
            within("rab.range", o.range, 0.0, f64::MAX)?;
            within("rab.bearing", o.bearing, -std::f64::consts::PI, std::f64::consts::PI)?;
            if let Some(h) = o.relative_heading {
                within("rab.relative_heading", h, -std::f64::consts::PI, std::f64::consts::PI)?;
            }
        }
        Ok(())
    }
}

impl Validate for WheelCommand {
    fn validate(&self) -> Result<(), InvalidMessage> {
        within("command.left", self.speeds.left, -1.0, 1.0)?;
        within("command.right", self.speeds.right, -1.0, 1.0)
    }
}

impl Validate for CandidateStats {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if self.params.is_empty() {
            return Err(InvalidMessage::Empty { field: "params" });
        }
        bounded("params", &self.params, MAX_PARAMS)?;
        for &p in &self.params {
            finite("params", p)?;
        }
        self.stats.validate()
    }
}

impl Validate for NeighbourUpdate {
    fn validate(&self) -> Result<(), InvalidMessage> {
        bounded("entries", &self.entries, MAX_CANDIDATES)?;
        self.entries.iter().try_for_each(Validate::validate)
    }
}

impl Validate for RoundStart {
    fn validate(&self) -> Result<(), InvalidMessage> {
        bounded("robots", &self.robots, MAX_ROBOTS)?;
        bounded("changes", &self.changes, 2 * MAX_ROBOTS)?;
        bounded("retired", &self.retired, MAX_ROBOTS)?;
        within("step_seconds", self.step_seconds, f64::MIN_POSITIVE, 3600.0)
    }
}

impl Validate for RoundEnd {
    fn validate(&self) -> Result<(), InvalidMessage> {
        bounded("robots", &self.robots, MAX_ROBOTS)?;
        if let Some(f) = self.global_fitness {
            finite("global_fitness", f)?;
        }
        Ok(())
    }
}

impl Validate for RoundReport {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if let Some(e) = &self.evaluation {
            finite("evaluation.fitness", e.fitness)?;
        }
        bounded("updates", &self.updates, MAX_CANDIDATES)?;
        self.updates.iter().try_for_each(Validate::validate)
    }
}

impl Validate for Assignment {
    fn validate(&self) -> Result<(), InvalidMessage> {
        bounded("entries", &self.entries, MAX_ROBOTS)?;
        for e in &self.entries {
            if e.params.is_empty() {
                return Err(InvalidMessage::Empty { field: "assignment.params" });
            }
            bounded("assignment.params", &e.params, MAX_PARAMS)?;
            for &p in &e.params {
                finite("assignment.params", p)?;
            }
        }
        Ok(())
    }
}

impl Validate for AgentHistory {
    fn validate(&self) -> Result<(), InvalidMessage> {
        for e in &self.entries {
            if e.best.params.is_empty() {
                return Err(InvalidMessage::Empty { field: "history.best.params" });
            }
            bounded("history.best.params", &e.best.params, MAX_PARAMS)?;
            for &p in &e.best.params {
                finite("history.best.params", p)?;
            }
            e.best.stats.validate()?;
        }
        for f in &self.fillers {
            finite("fillers.fitness", f.fitness)?;
        }
        bounded("globals", &self.globals, MAX_EPISODES)?;
        for g in &self.globals {
            finite("globals.fitness", g.fitness)?;
        }
        bounded("final_state", &self.final_state, MAX_PARTICLES)?;
        for s in &self.final_state {
            s.validate()?;
        }
        if let Some(q) = &self.q_learning {
            bounded("q_learning.rewards", &q.rewards, MAX_EPISODES)?;
            for &r in &q.rewards {
                finite("q_learning.rewards", r)?;
            }
            if q.policy.is_empty() {
                return Err(InvalidMessage::Empty { field: "q_learning.policy" });
            }
            bounded("q_learning.policy", &q.policy, MAX_POLICY)?;
            for &p in &q.policy {
                finite("q_learning.policy", p)?;
            }
        }
        Ok(())
    }
}

impl Validate for ParticleState {
    fn validate(&self) -> Result<(), InvalidMessage> {
        if self.position.is_empty() {
            return Err(InvalidMessage::Empty { field: "state.position" });
        }
        bounded("state.position", &self.position, MAX_PARAMS)?;
        bounded("state.velocity", &self.velocity, MAX_PARAMS)?;
        for &v in self.position.iter().chain(&self.velocity) {
            finite("state.position", v)?;
        }
        if self.velocity.len() != self.position.len() {
            return Err(InvalidMessage::Length {
                field: "state.velocity",
                len: self.velocity.len(),
                expected: self.position.len(),
            });
        }
        if let Some(b) = &self.best {
            if b.params.len() != self.position.len() {
                return Err(InvalidMessage::Length {
                    field: "state.best.params",
                    len: b.params.len(),
                    expected: self.position.len(),
                });
            }
            for &p in &b.params {
                finite("state.best.params", p)?;
            }
            bounded("state.best.contributions", &b.contributions, MAX_PARTICLES)?;
            if b.contributions.is_empty() {
                return Err(InvalidMessage::Empty { field: "state.best.contributions" });
            }
            for c in &b.contributions {
                c.stats.validate()?;
            }
        }
        Ok(())
    }
}

impl Validate for ViewFrame {
    fn validate(&self) -> Result<(), InvalidMessage> {
        within("step_seconds", self.step_seconds, f64::MIN_POSITIVE, 3600.0)?;
        bounded("view.robots", &self.robots, MAX_ROBOTS)?;
        for r in &self.robots {
            finite("view.x", r.x)?;
            finite("view.y", r.y)?;
            finite("view.theta", r.theta)?;
            within("view.ir_value", r.ir_value, 0.0, 1.0)?;
            within("view.ir_sensor", f64::from(r.ir_sensor), 0.0, (IR_SENSORS - 1) as f64)?;
            bounded("view.neighbours", &r.neighbours, MAX_ROBOTS)?;
        }
        Ok(())
    }
}

impl Validate for ArenaLayout {
    fn validate(&self) -> Result<(), InvalidMessage> {
        bounded("layout.obstacles", &self.obstacles, MAX_OBSTACLES)?;
        bounded("layout.name", self.name.as_bytes(), 1024)?;
        within("layout.robot_radius", self.robot_radius, 0.0, 10.0)?;
        for &v in self.interior.iter().flatten() {
            finite("layout.interior", v)?;
        }
        for o in &self.obstacles {
            let values: &[f64] = match o {
                Obstacle::Circle { x, y, radius } => &[*x, *y, *radius],
                Obstacle::Box { x, y, half_x, half_y, angle } => &[*x, *y, *half_x, *half_y, *angle],
            };
            for &v in values {
                finite("layout.obstacle", v)?;
            }
        }
        Ok(())
    }
}

impl Validate for Message {
    fn validate(&self) -> Result<(), InvalidMessage> {
        match self {
            Message::Reading(m) => m.validate(),
            Message::Command(m) => m.validate(),
            Message::Neighbour(m) => m.validate(),
            Message::RoundStart(m) => m.validate(),
            Message::RoundEnd(m) => m.validate(),
            Message::Ready(m) => {
                bounded("proposals", &m.proposals, 2 * MAX_ROBOTS)?;
                bounded("retired", &m.retired, MAX_ROBOTS)
            }
            Message::Control(_) | Message::RunEnd(_) => Ok(()),
            Message::History(m) => m.validate(),
            Message::Report(m) => m.validate(),
            Message::Assignment(m) => m.validate(),
            Message::Progress(m) => finite("progress.best_estimate", m.best_estimate),
            Message::View(m) => m.validate(),
            Message::Layout(m) => m.validate(),
        }
    }
}
