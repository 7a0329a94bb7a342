//! The world: robots in an environment, stepped one control step at a time.
//!
//! A [`World`] is deterministic: its state is a function of its
//! configuration, its seed and the calls made on it. Placement before round
//! r draws from `rng_for(seed, Stream::Placement, 0, r)`; robot i's noise in
//! round r from `rng_for(seed, Stream::SensorNoise, i, r)`, split into one
//! generator per sensor so that, for instance, reading the IR sensors never
//! changes the wheel noise. That is what lets an arena process serving remote
//! agents reproduce an in-process run bit for bit.
//!
//! A round goes: [`World::reset`], then for each control step
//! [`World::sense`] (or [`World::sense_all`]) and [`World::step`]. Ground
//! truth ([`World::truth`]) never enters a [`SensorReading`].

use protocol::{Pose, RabObservation, RobotId, SensorReading, SimRng, Stream, WheelCommand, WheelSpeeds, rng_for};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::ArenaError;
use crate::contacts::{self, Body};
use crate::environment::Environment;
use crate::geometry::{Shape, norm};
use crate::grid::{RobotGrid, StaticGrid};
use crate::motor::{MotorConfig, MotorModel, Motors};
use crate::noise::gaussian::standard_normal;
use crate::noise::{NoiseConfig, SLIP_TRUNCATION};
use crate::placement::{self, Cylinder};
use crate::robot::{
    BODY_OFFSET, BODY_RADIUS, CONTROL_STEP, Heading, MAX_SUBSTEP_TRAVEL, MAX_WHEEL_SPEED, WHEEL_BASE, body_centre_at,
    clamp_command, integrate_heading, wrap_angle,
};
use crate::sensors::ir::{self, Rig, Target};
use crate::sensors::odometry::{Encoders, Odometry};
use crate::sensors::range_and_bearing as rab;

/// Side of the static grid's cells, metres.
const STATIC_CELL: f64 = 0.1;

/// A sub-step's contact push larger than this many times the largest
/// distance a body can move in a sub-step means the robot is wedged.
const MAX_PUSH_FACTOR: f64 = 3.0;

/// Up to this many robots, every robot is a candidate neighbour of every
/// other: cheaper than maintaining the robot grid.
const ALL_PAIRS_MAX: usize = 8;

/// Everything that defines a world, apart from its seed.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct WorldConfig {
    /// The arena: walls, fixtures, obstacles to draw, how robots start.
    pub environment: Environment,
    /// Number of robots, ids 0..robots.
    pub robots: usize,
    /// Every noise source and its magnitude; [`NoiseConfig::none`] for
    /// ideal sensors and wheels.
    pub noise: NoiseConfig,
    /// How each wheel's actual speed follows its command ([`crate::motor`]):
    /// the Khepera III's torque limit by default.
    pub motors: MotorConfig,
    /// Length of a control step, seconds (32 ms in the thesis, section 4.1).
    pub step_seconds: f64,
    /// Obstacles are placed once (those of round 0) and kept for every
    /// round, robots re-drawn each round: the thesis' real-robot setup
    /// (sections 4.2, 6.1, 11.3). Otherwise everything is re-drawn.
    pub fixed_layout: bool,
    /// Robots start every round at round 0's poses (position and heading),
    /// and the obstacles, unless the layout is fixed too, are re-drawn
    /// around them: switches off the initial pose, one of section 3.5.3's
    /// sources of uncertainty, to measure what it adds (section 10.1.1).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fixed_poses: bool,
    /// Whether readings carry range and bearing observations. Line of sight
    /// costs O(robots^2 (robots + obstacles)) per step, so it is only
    /// computed when asked for (the flocking experiments of chapter 9).
    pub range_and_bearing: bool,
}

impl WorldConfig {
    /// `robots` robots in `environment`, every noise on, 32 ms steps,
    /// re-drawn layouts, and range and bearing as the environment suggests.
    pub fn new(environment: Environment, robots: usize) -> WorldConfig {
        let range_and_bearing = environment.range_and_bearing;
        WorldConfig {
            environment,
            robots,
            noise: NoiseConfig::default(),
            motors: MotorConfig::default(),
            step_seconds: CONTROL_STEP,
            fixed_layout: false,
            fixed_poses: false,
            range_and_bearing,
        }
    }

    /// Checks the environment, the noise magnitudes, the robot count (at
    /// most `protocol::MAX_ROBOTS`) and the step length (in (0, 10] s).
    pub fn validate(&self) -> Result<(), ArenaError> {
        self.environment.validate()?;
        self.noise.validate()?;
        self.motors.validate()?;
        if self.robots > protocol::MAX_ROBOTS {
            return Err(ArenaError::InvalidConfig {
                field: "robots",
                problem: format!("is {}, more than {}", self.robots, protocol::MAX_ROBOTS),
            });
        }
        if !(self.step_seconds.is_finite() && self.step_seconds > 0.0 && self.step_seconds <= 10.0) {
            return Err(ArenaError::InvalidConfig {
                field: "step_seconds",
                problem: format!("is {}, must be in (0, 10]", self.step_seconds),
            });
        }
        Ok(())
    }

    /// Longest distance a wheel can move the robot in one control step (no
    /// motor model makes a wheel faster than its command).
    pub fn max_step_travel(&self) -> f64 {
        MAX_WHEEL_SPEED * self.step_seconds * self.noise.max_travel_factor()
    }

    /// Integration sub-steps per control step: enough that no robot moves
    /// more than [`MAX_SUBSTEP_TRAVEL`] per sub-step.
    pub fn substeps(&self) -> usize {
        ((self.max_step_travel() / MAX_SUBSTEP_TRAVEL).ceil() as usize).max(1)
    }
}

/// What a robot is doing in the world.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RobotStatus {
    /// Drives, senses and is sensed.
    #[default]
    Active,
    /// Stays where it is, a motionless obstacle: still sensed by the others
    /// (IR, range and bearing) but no longer exchanging bearings, so
    /// neighbours get no relative heading for it.
    Still,
    /// No body: neither an obstacle nor sensed, not placed by resets.
    Removed,
}

/// The truth about one robot, for trajectories and global metrics.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct RobotTruth {
    pub status: RobotStatus,
    /// Pose of the axle midpoint, world frame.
    pub pose: Pose,
    /// Pose at the start of the round.
    pub start: Pose,
    /// Normalised wheel command applied during the last step, after
    /// clamping (0 for robots that are not active).
    pub command: WheelSpeeds,
    /// Normalised actual wheel speeds at the end of the last step: the
    /// command after the motor dynamics, before motor noise.
    pub wheel_speeds: WheelSpeeds,
    /// The robot's motion was obstructed during the last step: it pushed
    /// into a wall, an obstacle or a robot (or was pushed into).
    pub in_contact: bool,
    /// Steps of this round with `in_contact`.
    pub contact_steps: u32,
    /// Collisions this round: steps where contact began.
    pub collisions: u32,
}

/// Ground truth of the current step. Stays in the arena: it feeds
/// trajectories and global metrics and is never part of a reading.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct GroundTruth {
    pub round: u64,
    /// Control steps done in this round.
    pub step: u32,
    /// Simulated seconds since the round started.
    pub time: f64,
    pub robots: Vec<RobotTruth>,
    /// The cylinders of this round.
    pub cylinders: Vec<Cylinder>,
}

/// A robot's private state: its sensors' memory and noise generators.
#[derive(Clone, Debug)]
struct RobotState {
    encoders: Encoders,
    odometry: Odometry,
    /// Wheel travel measured during the last step.
    travel: [f64; 2],
    /// Actual surface speed of each wheel, m/s, at the end of the last step:
    /// the state of the motor dynamics.
    speed: [f64; 2],
    /// This step's distance each wheel turns (what the encoders see) and
    /// moves the robot over the ground (what the world sees), metres.
    turned: [f64; 2],
    ground: [f64; 2],
    /// Whether the robot was in contact at the end of the previous step.
    was_in_contact: bool,
    ir_rng: SimRng,
    wheel_rng: SimRng,
    rab_rng: SimRng,
}

impl RobotState {
    fn new(seed: u64, robot: usize, round: u64) -> RobotState {
        let mut base = rng_for(seed, Stream::SensorNoise, robot as u64, round);
        let mut child = || SimRng::seed_from_u64(base.random());
        RobotState {
            encoders: Encoders::default(),
            odometry: Odometry::default(),
            travel: [0.0; 2],
            speed: [0.0; 2],
            turned: [0.0; 2],
            ground: [0.0; 2],
            was_in_contact: false,
            ir_rng: child(),
            wheel_rng: child(),
            rab_rng: child(),
        }
    }
}

/// The simulated world.
#[derive(Clone, Debug)]
pub struct World {
    config: WorldConfig,
    seed: u64,
    substeps: usize,
    /// The motor model, prepared.
    motors: Motors,
    /// Largest push out of contact accepted in one sub-step, metres.
    max_push: f64,
    /// Farthest a body's centre can move in a control step on its wheels
    /// alone, metres (a contact's pushes add at most [`MAX_PUSH_FACTOR`]
    /// times as much).
    body_motion: f64,
    /// What each robot's body may touch during this step: robot i's fixed
    /// shapes are `touch_shapes[touch_start[i][0]..touch_start[i + 1][0]]`,
    /// its robots `touch_robots[touch_start[i][1]..touch_start[i + 1][1]]`
    /// ([`find_touchable`](Self::find_touchable)). A sub-step that
    /// penetrates none of them skips the contact solver.
    touch_shapes: Vec<u32>,
    touch_robots: Vec<u32>,
    touch_start: Vec<[u32; 2]>,
    /// Bounding walls and fixtures (the first four are the walls when
    /// bounded).
    fixed: Vec<Shape>,
    /// The inner faces of the bounding walls, in the order of `fixed`'s
    /// first shapes (outward unit normal, offset; empty when unbounded):
    /// what the IR rays of a robot inside the arena meet of them
    /// ([`Target::Face`]).
    faces: Vec<([f64; 2], f64)>,
    /// The obstacles kept for every round when the layout is fixed.
    kept: Option<Vec<Cylinder>>,
    /// The start poses kept for every round when the poses are fixed.
    kept_poses: Option<Vec<Option<Pose>>>,
    /// Fixed shapes and this round's cylinders.
    shapes: Vec<Shape>,
    /// The shapes an IR ray of a robot at a point can reach.
    ir_grid: StaticGrid,
    /// The shapes a robot at a point can touch within a sub-step: fewer
    /// than the IR grid's, so that contacts test only what is close.
    contact_grid: StaticGrid,
    robot_grid: RobotGrid,
    /// Whether `bodies` and `near` hold for the current positions.
    neighbours_valid: bool,
    robot_cell: f64,
    /// The robots with a body, in id order: every robot's candidate
    /// neighbours when there are at most [`ALL_PAIRS_MAX`] robots.
    bodies: Vec<u32>,
    /// With more robots, robot i's candidates (itself among them) are
    /// `near[near_start[i]..near_start[i + 1]]`, from the robot grid: found
    /// once per control step, they hold for the step's sub-steps and for the
    /// readings after it (the grid's cell allows for a step's motion).
    near: Vec<u32>,
    near_start: Vec<u32>,
    truth: GroundTruth,
    /// Body centres, kept in step with the poses.
    centres: Vec<[f64; 2]>,
    /// Each robot's heading as a sine and cosine, kept in step with the
    /// poses (so that a step needs no trigonometric call).
    headings: Vec<Heading>,
    robots: Vec<RobotState>,
    /// This step's IR readings, once measured.
    ir_readings: Vec<Option<[f64; protocol::IR_SENSORS]>>,
    rab: Option<Vec<Vec<RabObservation>>>,
    rig: Rig,
    /// Each robot's ground travel (left, right) in each sub-step of the
    /// current step, robot-major (motor models with dynamics).
    substep_travel: Vec<[f64; 2]>,
    /// Reused buffer: the shapes and robot bodies a robot's IR rays can
    /// reach this step, in its frame.
    scratch_targets: Vec<Target>,
    /// Reused buffer: the commands of [`step_with`](Self::step_with), by
    /// robot.
    scratch_speeds: Vec<WheelSpeeds>,
}

impl World {
    /// Builds a world and draws the layout of round 0.
    pub fn new(config: WorldConfig, seed: u64) -> Result<World, ArenaError> {
        config.validate()?;
        let fixed = config.environment.fixed_shapes();
        // The order of `Environment::fixed_shapes`' walls: top, bottom,
        // right, left.
        let faces = config.environment.interior().map_or(vec![], |[x0, y0, x1, y1]| {
            vec![([0.0, 1.0], y1), ([0.0, -1.0], -y0), ([1.0, 0.0], x1), ([-1.0, 0.0], -x0)]
        });
        let n = config.robots;
        let (kept, kept_poses) = if config.fixed_layout || config.fixed_poses {
            let layout =
                placement::place(&config.environment, &fixed, &vec![true; n], None, None, &mut placement_rng(seed, 0))?;
            (config.fixed_layout.then_some(layout.cylinders), config.fixed_poses.then_some(layout.poses))
        } else {
            (None, None)
        };
        let substeps = config.substeps();
        // Robots interact (IR, contacts) when their axles are within this
        // distance; the grid built at the start of a step must still be
        // valid after every robot moved (and was pushed) during the step.
        // The body moves with the axle and swings with the heading; contacts
        // push it by at most MAX_PUSH_FACTOR times that per sub-step (more
        // means the robot is wedged, and it stays put), so in one step a
        // body moves at most (1 + MAX_PUSH_FACTOR) * body_motion.
        let body_motion = config.max_step_travel() * (1.0 + 2.0 * BODY_OFFSET / WHEEL_BASE);
        let max_push = MAX_PUSH_FACTOR * body_motion / substeps as f64;
        let robot_cell = ir::reach() + BODY_RADIUS + BODY_OFFSET + 2.0 * (1.0 + MAX_PUSH_FACTOR) * body_motion;
        let mut world = World {
            substeps,
            motors: config.motors.prepare(),
            max_push,
            body_motion,
            touch_shapes: Vec::new(),
            touch_robots: Vec::new(),
            touch_start: Vec::with_capacity(n + 1),
            fixed,
            faces,
            kept,
            kept_poses,
            shapes: vec![],
            ir_grid: StaticGrid::default(),
            contact_grid: StaticGrid::default(),
            robot_grid: RobotGrid::default(),
            neighbours_valid: false,
            robot_cell,
            bodies: Vec::with_capacity(n),
            near: Vec::new(),
            near_start: Vec::with_capacity(n + 1),
            truth: GroundTruth { round: 0, step: 0, time: 0.0, robots: vec![], cylinders: vec![] },
            centres: vec![[0.0; 2]; n],
            headings: vec![Heading::default(); n],
            robots: (0..n).map(|i| RobotState::new(seed, i, 0)).collect(),
            ir_readings: vec![None; n],
            rab: None,
            rig: Rig::new(),
            substep_travel: vec![[0.0; 2]; n * substeps],
            scratch_targets: Vec::new(),
            scratch_speeds: Vec::new(),
            config,
            seed,
        };
        world.truth.robots = vec![
            RobotTruth {
                status: RobotStatus::Active,
                pose: Pose::default(),
                start: Pose::default(),
                command: WheelSpeeds::default(),
                wheel_speeds: WheelSpeeds::default(),
                in_contact: false,
                contact_steps: 0,
                collisions: 0,
            };
            n
        ];
        world.reset(0)?;
        Ok(world)
    }

    /// The configuration the world was built with.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// The run's seed, from which every random stream is derived.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Number of robots (of any status).
    pub fn robot_count(&self) -> usize {
        self.config.robots
    }

    /// Integration sub-steps per control step.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Ground truth of the current step: true poses, contacts, obstacles.
    /// For trajectories and global metrics, never for controllers.
    pub fn truth(&self) -> &GroundTruth {
        &self.truth
    }

    /// Re-draws the layout for evaluation round `round` (obstacles unless the
    /// layout is fixed, and the poses of every robot that has a body unless
    /// the poses are fixed), and
    /// resets odometry, the step counter, contacts and the noise generators.
    /// On error the world is unchanged.
    pub fn reset(&mut self, round: u64) -> Result<(), ArenaError> {
        let placed: Vec<bool> = self.truth.robots.iter().map(|r| r.status != RobotStatus::Removed).collect();
        let layout = placement::place(
            &self.config.environment,
            &self.fixed,
            &placed,
            self.kept.as_deref(),
            self.kept_poses.as_deref(),
            &mut placement_rng(self.seed, round),
        )?;
        self.shapes = self.fixed.clone();
        self.shapes.extend(layout.cylinders.iter().map(|c| Shape::circle([c.x, c.y], c.radius)));
        // Every shape an IR ray of a robot at a point can reach, and every
        // shape its body can touch in a sub-step.
        // The contact grid also finds what a body may touch in a whole step
        // (`find_touchable`), pushes included; listing more changes no
        // contact, only how many shapes are tried.
        let contact_reach = (BODY_OFFSET + BODY_RADIUS + contacts::CONTACT_MARGIN + MAX_SUBSTEP_TRAVEL + self.max_push)
            .max(BODY_OFFSET + BODY_RADIUS + (1.0 + MAX_PUSH_FACTOR) * self.body_motion);
        let aabbs: Vec<_> = self.shapes.iter().map(Shape::aabb).collect();
        self.ir_grid = StaticGrid::new(&aabbs, self.rig.reach + 1e-6, STATIC_CELL);
        self.contact_grid = StaticGrid::new(&aabbs, contact_reach + 1e-6, STATIC_CELL);
        for (i, (truth, pose)) in self.truth.robots.iter_mut().zip(&layout.poses).enumerate() {
            if let Some(pose) = pose {
                truth.pose = *pose;
            }
            truth.start = truth.pose;
            truth.command = WheelSpeeds::default();
            truth.wheel_speeds = WheelSpeeds::default();
            truth.in_contact = false;
            truth.contact_steps = 0;
            truth.collisions = 0;
            self.headings[i] = Heading::of(truth.pose.theta);
            self.centres[i] = body_centre_at(&truth.pose, self.headings[i]);
            self.robots[i] = RobotState::new(self.seed, i, round);
        }
        self.truth.round = round;
        self.truth.step = 0;
        self.truth.time = 0.0;
        self.truth.cylinders = layout.cylinders;
        self.invalidate();
        self.neighbours_valid = false;
        Ok(())
    }

    /// Changes a robot's status from now on (it persists across resets).
    /// A removed robot brought back mid-round gets its body back at its last
    /// pose without any overlap check; bring robots back before a
    /// [`reset`](Self::reset), which places them.
    ///
    /// # Panics
    /// If `robot` is not a robot of this world.
    pub fn set_robot_status(&mut self, robot: usize, status: RobotStatus) {
        self.truth.robots[robot].status = status;
        self.invalidate();
        self.neighbours_valid = false;
    }

    /// Forgets this step's readings (after anything that changes them).
    fn invalidate(&mut self) {
        self.ir_readings.fill(None);
        self.rab = None;
    }

    fn has_body(&self, robot: usize) -> bool {
        self.truth.robots[robot].status != RobotStatus::Removed
    }

    /// Finds every robot's candidate neighbours for the current positions,
    /// unless they are known.
    #[inline]
    fn ensure_neighbours(&mut self) {
        if !self.neighbours_valid {
            self.find_neighbours();
        }
    }

    /// The work of [`ensure_neighbours`](Self::ensure_neighbours), out of
    /// line: it runs once per step at most.
    #[inline(never)]
    fn find_neighbours(&mut self) {
        let robots = &self.truth.robots;
        self.bodies.clear();
        self.bodies.extend((0..robots.len() as u32).filter(|&j| robots[j as usize].status != RobotStatus::Removed));
        if self.config.robots > ALL_PAIRS_MAX {
            self.robot_grid.rebuild(
                self.robot_cell,
                robots.iter().map(|r| (r.status != RobotStatus::Removed).then_some([r.pose.x, r.pose.y])),
            );
            self.near.clear();
            self.near_start.clear();
            self.near_start.push(0);
            for r in robots {
                if r.status != RobotStatus::Removed {
                    self.robot_grid.near([r.pose.x, r.pose.y], &mut self.near);
                }
                self.near_start.push(self.near.len() as u32);
            }
        }
        self.neighbours_valid = true;
    }

    /// Robots with a body that may interact with robot `me` this step (`me`
    /// may be among them). Call [`ensure_neighbours`](Self::ensure_neighbours)
    /// first.
    #[inline]
    fn candidates(&self, me: usize) -> &[u32] {
        if self.config.robots <= ALL_PAIRS_MAX {
            &self.bodies
        } else {
            &self.near[self.near_start[me] as usize..self.near_start[me + 1] as usize]
        }
    }

    /// The reading of `robot` for the current step. Readings are measured
    /// once per step: asking again returns the same reading. A removed robot
    /// reads nothing (IR 0, no travel, no neighbours).
    ///
    /// # Panics
    /// If `robot` is not a robot of this world.
    pub fn sense(&mut self, robot: usize) -> SensorReading {
        // Only the IR readings are kept (and the observations in `rab`):
        // the rest of a reading stays as it is until the next step.
        let body = self.has_body(robot);
        let ir = match self.ir_readings[robot] {
            Some(ir) => ir,
            None => {
                let ir = if body {
                    self.ensure_neighbours();
                    self.infrared(robot)
                } else {
                    [0.0; protocol::IR_SENSORS]
                };
                self.ir_readings[robot] = Some(ir);
                ir
            }
        };
        let rab = if body && self.config.range_and_bearing {
            self.ensure_range_and_bearing();
            self.rab.as_ref().expect("computed above")[robot].clone()
        } else {
            vec![]
        };
        let state = &self.robots[robot];
        SensorReading {
            robot: robot as RobotId,
            round: self.truth.round,
            step: self.truth.step,
            ir,
            wheel_travel: state.travel,
            odometry: state.odometry.pose,
            rab,
        }
    }

    /// The readings of every robot, in id order.
    pub fn sense_all(&mut self) -> Vec<SensorReading> {
        (0..self.config.robots).map(|i| self.sense(i)).collect()
    }

    /// Nearest surface seen by each IR sensor of `robot`, then its reading:
    /// what lies within the rays' reach (shapes from the IR grid, robots
    /// among the candidates), turned into the robot's frame, is scanned by
    /// the rig ([`Rig::scan`]).
    fn infrared(&mut self, robot: usize) -> [f64; protocol::IR_SENSORS] {
        let pose = self.truth.robots[robot].pose;
        let Heading { sin, cos } = self.headings[robot];
        let p = [pose.x, pose.y];
        // World to robot frame.
        let local = |c: [f64; 2]| {
            let (dx, dy) = (c[0] - p[0], c[1] - p[1]);
            [cos * dx + sin * dy, -sin * dx + cos * dy]
        };
        let mut targets = std::mem::take(&mut self.scratch_targets);
        targets.clear();
        let ir_reach = self.rig.reach;
        for &k in self.ir_grid.near(p) {
            if let Some(&(n, offset)) = self.faces.get(k as usize) {
                // The axle's distance to the face, which inside the arena is
                // its distance to the wall's box.
                let gap = offset - (n[0] * p[0] + n[1] * p[1]);
                if gap <= ir_reach {
                    targets.push(Target::Face {
                        normal: [cos * n[0] + sin * n[1], -sin * n[0] + cos * n[1]],
                        offset: gap,
                    });
                }
                continue;
            }
            let shape = &self.shapes[k as usize];
            if shape.clear_of(p, ir_reach) {
                continue;
            }
            targets.push(match *shape {
                Shape::Circle { centre, radius } => Target::Disc { centre: local(centre), radius },
                Shape::Box { centre, cos: c, sin: s, half } => {
                    Target::Box { centre: local(centre), axis: [c * cos + s * sin, s * cos - c * sin], half }
                }
            });
        }
        // Every ray starts within `ir_reach` of the axle, and reaches no
        // farther from it, so a body whose centre lies farther than that
        // and its radius is out of reach.
        let reach = ir_reach + BODY_RADIUS;
        for &j in self.candidates(robot) {
            let c = self.centres[j as usize];
            let (dx, dy) = (c[0] - p[0], c[1] - p[1]);
            if j as usize != robot && dx * dx + dy * dy <= reach * reach {
                targets.push(Target::Disc { centre: [cos * dx + sin * dy, -sin * dx + cos * dy], radius: BODY_RADIUS });
            }
        }
        let distances = if targets.is_empty() { [None; protocol::IR_SENSORS] } else { self.rig.scan(&targets) };
        self.scratch_targets = targets;
        let noise = self.config.noise.ir;
        let rng = &mut self.robots[robot].ir_rng;
        // A loop, not `distances.map`: the array adaptor's machinery cost
        // more than the readings themselves.
        let mut readings = [0.0; protocol::IR_SENSORS];
        for (reading, &d) in readings.iter_mut().zip(&distances) {
            if d.is_some() {
                *reading = ir::reading(d, noise, rng);
            }
        }
        readings
    }

    /// Range and bearing observations of every robot with a body, in line of
    /// sight, with relative headings from exchanged bearings.
    fn ensure_range_and_bearing(&mut self) {
        if self.rab.is_some() {
            return;
        }
        let n = self.config.robots;
        let noise = self.config.noise;
        let consider = rab::consideration_range(noise.rab_range);
        let mut all: Vec<Vec<RabObservation>> = vec![vec![]; n];
        for (i, seen) in all.iter_mut().enumerate() {
            if !self.has_body(i) {
                continue;
            }
            let ci = self.centres[i];
            let theta = self.truth.robots[i].pose.theta;
            for j in 0..n {
                if j == i || !self.has_body(j) {
                    continue;
                }
                let cj = self.centres[j];
                let (dx, dy) = (cj[0] - ci[0], cj[1] - ci[1]);
                let range = norm(dx, dy);
                if range > consider {
                    continue;
                }
                let bearing = dy.atan2(dx) - theta;
                let rng = &mut self.robots[i].rab_rng;
                let Some((r, b)) = rab::measure(range, bearing, noise.rab_range, noise.rab_bearing, rng) else {
                    continue;
                };
                if self.line_of_sight(i, j) {
                    seen.push(RabObservation { robot: j as RobotId, range: r, bearing: b, relative_heading: None });
                }
            }
        }
        // Exchange: i learns the bearing at which j sees i, if j is active
        // and sees i this step.
        let mut headings: Vec<Vec<Option<f64>>> = Vec::with_capacity(n);
        for (i, observations) in all.iter().enumerate() {
            headings.push(
                observations
                    .iter()
                    .map(|o| {
                        let j = o.robot as usize;
                        if self.truth.robots[j].status != RobotStatus::Active {
                            return None;
                        }
                        let back = all[j].binary_search_by_key(&(i as RobotId), |p| p.robot).ok()?;
                        Some(rab::relative_heading(o.bearing, all[j][back].bearing))
                    })
                    .collect(),
            );
        }
        for (observations, headings) in all.iter_mut().zip(headings) {
            for (o, h) in observations.iter_mut().zip(headings) {
                o.relative_heading = h;
            }
        }
        self.rab = Some(all);
    }

    /// Whether the segment between the body centres of `i` and `j` is clear
    /// of obstacles and of the other robots' bodies.
    fn line_of_sight(&self, i: usize, j: usize) -> bool {
        let (a, b) = (self.centres[i], self.centres[j]);
        let length = norm(b[0] - a[0], b[1] - a[1]);
        if length == 0.0 {
            return true;
        }
        let dir = [(b[0] - a[0]) / length, (b[1] - a[1]) / length];
        let blocks = |shape: &Shape| {
            // Cheap rejection: the shape's bounding circle misses the segment.
            let c = shape.centre();
            let t = ((c[0] - a[0]) * dir[0] + (c[1] - a[1]) * dir[1]).clamp(0.0, length);
            let (px, py) = (a[0] + t * dir[0] - c[0], a[1] + t * dir[1] - c[1]);
            norm(px, py) <= shape.bounding_radius() && shape.cast_ray(a, dir, length).is_some()
        };
        if self.shapes.iter().any(blocks) {
            return false;
        }
        !(0..self.config.robots)
            .filter(|&k| k != i && k != j && self.has_body(k))
            .any(|k| blocks(&Shape::circle(self.centres[k], BODY_RADIUS)))
    }

    /// Applies one command per robot, normalised wheel speeds (clamped to
    /// [-1, 1], NaN read as 0), for one control step. Each wheel's actual
    /// speed follows its command through the motor model
    /// ([`crate::motor`]); motor noise and slip act on the actual travel, and
    /// the encoders count the travel the wheels turned. Robots without a
    /// command (index beyond `commands`) are commanded to stop, and slow
    /// down as their motors allow; robots that are not active stand still.
    pub fn step(&mut self, commands: &[WheelSpeeds]) {
        let n = self.config.robots;
        let dt = self.config.step_seconds;
        let noise = self.config.noise;
        let motors = self.motors;
        let ideal = self.config.motors.model == MotorModel::Ideal;
        let substeps = self.substeps;
        let h = dt / substeps as f64;
        // Up to ALL_PAIRS_MAX robots the candidates are every robot with a
        // body, whatever the positions: only a change of status (or a
        // reset) invalidates them.
        if self.config.robots > ALL_PAIRS_MAX {
            self.neighbours_valid = false;
        }
        self.ensure_neighbours();
        for i in 0..n {
            let truth = &mut self.truth.robots[i];
            let state = &mut self.robots[i];
            let travel = &mut self.substep_travel[i * substeps..(i + 1) * substeps];
            truth.command = WheelSpeeds::default();
            state.turned = [0.0; 2];
            state.ground = [0.0; 2];
            state.was_in_contact = truth.in_contact;
            truth.in_contact = false;
            if truth.status != RobotStatus::Active {
                state.speed = [0.0; 2];
                truth.wheel_speeds = WheelSpeeds::default();
                travel.fill([0.0; 2]);
                continue;
            }
            let command = commands.get(i).copied().unwrap_or_default();
            truth.command = WheelSpeeds::new(clamp_command(command.left), clamp_command(command.right));
            let rng = &mut state.wheel_rng;
            let (mut motor, mut slip) = ([1.0; 2], [1.0; 2]);
            for w in 0..2 {
                if noise.wheel_speed > 0.0 {
                    motor[w] = 1.0 + noise.wheel_speed * (2.0 * rng.random::<f64>() - 1.0);
                }
                if noise.wheel_slip > 0.0 {
                    let z = standard_normal(rng);
                    slip[w] = 1.0 + noise.wheel_slip * z.clamp(-SLIP_TRUNCATION, SLIP_TRUNCATION);
                }
            }
            let target = [truth.command.left * MAX_WHEEL_SPEED, truth.command.right * MAX_WHEEL_SPEED];
            if ideal {
                // Constant speeds: the world before motor dynamics, bit for
                // bit (equal shares of the step below).
                for w in 0..2 {
                    state.turned[w] = target[w] * dt * motor[w];
                    state.speed[w] = target[w];
                }
            } else {
                let ramps = [motors.ramp(state.speed[0], target[0]), motors.ramp(state.speed[1], target[1])];
                let scale = [motor[0] * slip[0], motor[1] * slip[1]];
                let mut before = [0.0; 2];
                for (k, sub) in travel.iter_mut().enumerate() {
                    let t = if k + 1 == substeps { dt } else { (k + 1) as f64 * h };
                    let at = [ramps[0].position(t), ramps[1].position(t)];
                    *sub = [(at[0] - before[0]) * scale[0], (at[1] - before[1]) * scale[1]];
                    before = at;
                }
                for w in 0..2 {
                    state.turned[w] = before[w] * motor[w];
                    state.speed[w] = ramps[w].speed(dt);
                }
            }
            state.ground = [state.turned[0] * slip[0], state.turned[1] * slip[1]];
            truth.wheel_speeds = WheelSpeeds::new(state.speed[0] / MAX_WHEEL_SPEED, state.speed[1] / MAX_WHEEL_SPEED);
        }
        self.find_touchable();
        let fraction = 1.0 / substeps as f64;
        for k in 0..substeps {
            for i in 0..n {
                let travel = if ideal {
                    let g = self.robots[i].ground;
                    [g[0] * fraction, g[1] * fraction]
                } else {
                    self.substep_travel[i * substeps + k]
                };
                if travel == [0.0, 0.0] {
                    continue;
                }
                self.move_robot(i, travel);
            }
        }
        for i in 0..n {
            let state = &mut self.robots[i];
            state.travel = [0.0; 2];
            if self.truth.robots[i].status == RobotStatus::Active {
                state.travel = state.encoders.measure(state.turned, noise.encoder_quantization);
                state.odometry.update(state.travel);
            }
            let truth = &mut self.truth.robots[i];
            if truth.in_contact {
                truth.contact_steps += 1;
                if !state.was_in_contact {
                    truth.collisions += 1;
                }
            }
        }
        self.truth.step += 1;
        self.truth.time = self.truth.step as f64 * dt;
        self.invalidate();
    }

    /// [`step`](Self::step) with protocol commands, matched to robots by id
    /// (the round and step fields are the caller's business). Robots without
    /// a command stand still; commands for unknown robots are ignored.
    pub fn step_with(&mut self, commands: &[WheelCommand]) {
        let mut speeds = std::mem::take(&mut self.scratch_speeds);
        speeds.clear();
        speeds.resize(self.config.robots, WheelSpeeds::default());
        for c in commands {
            if let Some(s) = speeds.get_mut(c.robot as usize) {
                *s = c.speeds;
            }
        }
        self.step(&speeds);
        self.scratch_speeds = speeds;
    }

    /// Finds what each active robot's body may touch during this step,
    /// wherever its wheels and its contacts take it (a body moves at most
    /// `(1 + MAX_PUSH_FACTOR) * body_motion` in a step): the fixed shapes
    /// the contact grid holds near its axle (its reach covers that motion
    /// and the body) within that motion of the body, and the candidate
    /// robots within the motion of both. Anything else stays clear of the
    /// body through every sub-step of the step.
    fn find_touchable(&mut self) {
        let m = (1.0 + MAX_PUSH_FACTOR) * self.body_motion;
        let apart = 2.0 * BODY_RADIUS + 2.0 * m;
        self.touch_shapes.clear();
        self.touch_robots.clear();
        self.touch_start.clear();
        self.touch_start.push([0, 0]);
        for i in 0..self.config.robots {
            if self.truth.robots[i].status == RobotStatus::Active {
                let pose = self.truth.robots[i].pose;
                let c = self.centres[i];
                for &k in self.contact_grid.near([pose.x, pose.y]) {
                    if !self.shapes[k as usize].clear_of(c, BODY_RADIUS + m) {
                        self.touch_shapes.push(k);
                    }
                }
                let candidates = if self.config.robots <= ALL_PAIRS_MAX {
                    &self.bodies[..]
                } else {
                    &self.near[self.near_start[i] as usize..self.near_start[i + 1] as usize]
                };
                for &j in candidates {
                    let o = self.centres[j as usize];
                    let (dx, dy) = (o[0] - c[0], o[1] - c[1]);
                    if j as usize != i && dx * dx + dy * dy <= apart * apart {
                        self.touch_robots.push(j);
                    }
                }
            }
            self.touch_start.push([self.touch_shapes.len() as u32, self.touch_robots.len() as u32]);
        }
    }

    /// Moves robot `i` by one sub-step of wheel travel, resolving contacts.
    /// A move that penetrates none of what the robot may touch this step
    /// ([`find_touchable`](Self::find_touchable)) penetrates nothing, and
    /// the solver would keep it as it is: it is kept without the solver.
    #[inline]
    fn move_robot(&mut self, i: usize, travel: [f64; 2]) {
        let old = self.truth.robots[i].pose;
        let (desired, heading) = integrate_heading(old, self.headings[i], travel[0], travel[1], WHEEL_BASE);
        let centre = body_centre_at(&desired, heading);
        let ([s0, r0], [s1, r1]) = (self.touch_start[i], self.touch_start[i + 1]);
        let clear = self.touch_shapes[s0 as usize..s1 as usize]
            .iter()
            .all(|&k| !self.shapes[k as usize].penetrates(centre, BODY_RADIUS, contacts::TOLERANCE))
            && self.touch_robots[r0 as usize..r1 as usize].iter().all(|&j| {
                !crate::geometry::discs_penetrate(
                    centre,
                    BODY_RADIUS,
                    self.centres[j as usize],
                    BODY_RADIUS,
                    contacts::TOLERANCE,
                )
            });
        if clear {
            self.truth.robots[i].pose = Pose {
                x: centre[0] - BODY_OFFSET * heading.cos,
                y: centre[1] - BODY_OFFSET * heading.sin,
                theta: desired.theta,
            };
            self.centres[i] = centre;
            self.headings[i] = heading;
            return;
        }
        self.resolve_move(i, desired, heading, centre);
    }

    /// The rest of [`move_robot`](Self::move_robot), out of line: robot
    /// `i`'s body desired at `centre` (axle at `desired`, with `heading`)
    /// may penetrate something, so the contact solver finds where it goes.
    #[cold]
    #[inline(never)]
    fn resolve_move(&mut self, i: usize, desired: Pose, heading: Heading, centre: [f64; 2]) {
        let statics = self.contact_grid.near([desired.x, desired.y]);
        let others = self
            .candidates(i)
            .iter()
            .filter(|&&j| j as usize != i)
            .map(|&j| Body { robot: j as usize, centre: self.centres[j as usize] });
        let outcome = contacts::resolve(centre, statics.iter().map(|&k| &self.shapes[k as usize]), others);
        // A robot that cannot be separated, or only by pushing it further
        // than its own motion could have pressed it in, is wedged: it stays
        // where it was, which is always clear.
        let pushed_within = |c: &[f64; 2]| norm(c[0] - centre[0], c[1] - centre[1]) <= self.max_push;
        if let Some(c) = outcome.centre.filter(pushed_within) {
            let pose =
                Pose { x: c[0] - BODY_OFFSET * heading.cos, y: c[1] - BODY_OFFSET * heading.sin, theta: desired.theta };
            self.truth.robots[i].pose = pose;
            self.centres[i] = c;
            self.headings[i] = heading;
        }
        if outcome.contact {
            self.truth.robots[i].in_contact = true;
        }
        for j in outcome.touched {
            self.truth.robots[j].in_contact = true;
        }
    }

    /// The deepest overlap between any robot and anything else (walls,
    /// obstacles, robots), metres; 0 if none. Brute force over everything,
    /// independent of the broad phase: a check for tests and debugging.
    pub fn deepest_penetration(&self) -> f64 {
        let mut deepest: f64 = 0.0;
        for i in (0..self.config.robots).filter(|&i| self.has_body(i)) {
            let c = self.centres[i];
            for s in &self.shapes {
                if let Some(p) = s.penetration(c, BODY_RADIUS, 0.0) {
                    deepest = deepest.max(p.depth);
                }
            }
            for j in (i + 1..self.config.robots).filter(|&j| self.has_body(j)) {
                if let Some(p) = crate::geometry::disc_penetration(c, BODY_RADIUS, self.centres[j], BODY_RADIUS, 0.0) {
                    deepest = deepest.max(p.depth);
                }
            }
        }
        deepest
    }

    /// The robot's true pose relative to where it started the round: what a
    /// perfect odometry would report.
    pub fn true_displacement(&self, robot: usize) -> Pose {
        let t = &self.truth.robots[robot];
        crate::robot::relative_pose(&t.start, &t.pose)
    }

    /// Places robot `robot` at `pose`, as if the round had started there
    /// (its start pose, odometry and encoders are reset; its noise
    /// generators are not). For tests and hand-made scenes: overlaps are not
    /// checked, so the caller must leave the robot clear of everything.
    ///
    /// # Panics
    /// If `robot` is not a robot of this world.
    pub fn teleport(&mut self, robot: usize, pose: Pose) {
        let pose = Pose { theta: wrap_angle(pose.theta), ..pose };
        self.truth.robots[robot].pose = pose;
        self.truth.robots[robot].start = pose;
        self.headings[robot] = Heading::of(pose.theta);
        self.centres[robot] = body_centre_at(&pose, self.headings[robot]);
        let state = &mut self.robots[robot];
        state.encoders = Encoders::default();
        state.odometry = Odometry::default();
        state.travel = [0.0; 2];
        state.speed = [0.0; 2];
        self.truth.robots[robot].wheel_speeds = WheelSpeeds::default();
        self.neighbours_valid = false;
        self.invalidate();
    }
}

fn placement_rng(seed: u64, round: u64) -> SimRng {
    rng_for(seed, Stream::Placement, 0, round)
}
