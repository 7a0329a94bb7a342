//! The view stream (`docs/protocol.md`, "The view stream"): what the arena
//! shows people watching a run, and when. Sans-IO: the time comes in as a
//! value, frames and layouts go out; the arena process publishes them on
//! droppable keys. Nothing here feeds back into the run.
//!
//! * [`ViewStream`] decides when: a frame when `1 / max_fps` of wall clock
//!   has passed since the last one (at most 30 per second by default), the
//!   arena's layout when a round starts in a newly placed world and then
//!   every [`LAYOUT_EVERY`] for viewers that join late.
//! * [`frame`] and [`layout`] say what: every robot's true pose, presence,
//!   most active IR sensor, contact and range-and-bearing neighbours; the
//!   interior, walls, fixtures and the round's cylinders.

use std::time::Duration;

use protocol::{ArenaLayout, IR_SENSORS, Obstacle, RobotPresence, RobotView, SensorReading, ViewFrame};

use crate::geometry::Shape;
use crate::robot::BODY_RADIUS;
use crate::session::ArenaSession;
use crate::{Environment, GroundTruth, RobotStatus, World};

/// The most frames per second of wall clock the arena shows by default.
pub const MAX_FPS: f64 = 30.0;

/// How often the layout is sent again within a round, for late viewers.
pub const LAYOUT_EVERY: Duration = Duration::from_secs(1);

/// When the arena shows a frame or its layout.
#[derive(Clone, Debug)]
pub struct ViewStream {
    /// `None`: the stream is off.
    period: Option<Duration>,
    last_frame: Option<Duration>,
    /// The layout last sent: its round and when.
    last_layout: Option<(u64, Duration)>,
}

impl ViewStream {
    /// A stream of at most `max_fps` frames per second; 0 (or a value that
    /// is not a positive number) turns it off.
    pub fn new(max_fps: f64) -> ViewStream {
        let period = (max_fps.is_finite() && max_fps > 0.0).then(|| Duration::from_secs_f64(1.0 / max_fps));
        ViewStream { period, last_frame: None, last_layout: None }
    }

    /// Whether the stream shows anything.
    pub fn is_on(&self) -> bool {
        self.period.is_some()
    }

    /// What to publish at `now`, when the readings of a step have gone out:
    /// the layout (first, when due) and a frame (when due).
    pub fn poll(&mut self, now: Duration, session: &ArenaSession) -> (Option<ArenaLayout>, Option<ViewFrame>) {
        let Some(period) = self.period else { return (None, None) };
        let (truth, readings) = session.view();
        let layout_due = match self.last_layout {
            None => true,
            Some((round, at)) => round != truth.round || now.saturating_sub(at) >= LAYOUT_EVERY,
        };
        let layout = layout_due.then(|| {
            self.last_layout = Some((truth.round, now));
            layout(session.world())
        });
        let frame_due = self.last_frame.is_none_or(|at| now.saturating_sub(at) >= period);
        let frame = frame_due.then(|| {
            self.last_frame = Some(now);
            frame(truth, readings, session.steps(), session.config().step_seconds)
        });
        (layout, frame)
    }
}

/// The picture of one step: every robot of `truth`, with what `readings`
/// (the participants' readings of the step) say of its sensors.
pub fn frame(truth: &GroundTruth, readings: &[SensorReading], steps: u32, step_seconds: f64) -> ViewFrame {
    let robots = truth
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let reading = readings.iter().find(|s| s.robot as usize == i);
            let (ir_sensor, ir_value) = reading.map_or((0, 0.0), |s| most_active(&s.ir));
            RobotView {
                robot: i as protocol::RobotId,
                x: r.pose.x,
                y: r.pose.y,
                theta: r.pose.theta,
                status: match r.status {
                    RobotStatus::Active => RobotPresence::Active,
                    RobotStatus::Still => RobotPresence::Still,
                    RobotStatus::Removed => RobotPresence::Removed,
                },
                ir_sensor,
                ir_value,
                contact: r.in_contact,
                neighbours: reading.map(|s| s.rab.iter().map(|o| o.robot).collect()).unwrap_or_default(),
            }
        })
        .collect();
    ViewFrame { round: truth.round, step: truth.step, steps, step_seconds, layout: truth.round, robots }
}

/// The most active IR sensor (the first of equals) and its value.
pub fn most_active(ir: &[f64; IR_SENSORS]) -> (u8, f64) {
    let mut best = (0u8, ir[0]);
    for (k, &v) in ir.iter().enumerate().skip(1) {
        if v > best.1 {
            best = (k as u8, v);
        }
    }
    (best.0, best.1.clamp(0.0, 1.0))
}

/// The geometry of `world` as it is now (its round's cylinders).
pub fn layout(world: &World) -> ArenaLayout {
    layout_of(&world.config().environment, world.truth())
}

/// The geometry of `environment` with the cylinders of `truth` (a world of
/// that environment).
pub fn layout_of(environment: &Environment, truth: &GroundTruth) -> ArenaLayout {
    let mut obstacles: Vec<Obstacle> = environment
        .fixed_shapes()
        .iter()
        .map(|s| match s {
            Shape::Circle { centre, radius } => Obstacle::Circle { x: centre[0], y: centre[1], radius: *radius },
            Shape::Box { centre, cos, sin, half } => {
                Obstacle::Box { x: centre[0], y: centre[1], half_x: half[0], half_y: half[1], angle: sin.atan2(*cos) }
            }
        })
        .collect();
    obstacles.extend(truth.cylinders.iter().map(|c| Obstacle::Circle { x: c.x, y: c.y, radius: c.radius }));
    ArenaLayout {
        round: truth.round,
        name: environment.name.clone(),
        interior: environment.interior(),
        obstacles,
        robot_radius: BODY_RADIUS,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::{ArenaConfig, EnvironmentSpec};
    use protocol::{Validate, WheelCommand, WheelSpeeds};

    fn session() -> ArenaSession {
        let mut config = ArenaConfig::new(EnvironmentSpec::Preset("cylinders-2m:5".into()));
        config.evaluation_seconds = 2.0;
        ArenaSession::new(&config, 4, 3, None).unwrap()
    }

    fn step(s: &mut ArenaSession) {
        let cmds: Vec<WheelCommand> = s
            .readings()
            .iter()
            .map(|r| WheelCommand { robot: r.robot, round: r.round, step: r.step, speeds: WheelSpeeds::new(0.5, 0.6) })
            .collect();
        s.apply_commands(&cmds);
    }

    /// A step every millisecond of wall clock for 3 s: at most 30 frames a
    /// second, and about that many; a layout at each new round and each
    /// second, never more.
    #[test]
    fn frames_are_decimated_to_the_wall_clock_and_layouts_follow_the_rounds() {
        let mut s = session();
        let mut view = ViewStream::new(MAX_FPS);
        let (mut frames, mut layouts) = (Vec::new(), Vec::new());
        let mut round = 0;
        s.start_round(round, &[0, 1, 2, 3]).unwrap();
        for ms in 0..3000u64 {
            if s.round_over() {
                s.end_round();
                round += 1;
                s.start_round(round, &[0, 1, 3]).unwrap();
            }
            s.readings();
            let (l, f) = view.poll(Duration::from_millis(ms), &s);
            layouts.extend(l.map(|l| (ms, l)));
            frames.extend(f.map(|f| (ms, f)));
            step(&mut s);
        }
        assert!((88..=91).contains(&frames.len()), "{} frames in 3 s", frames.len());
        for pair in frames.windows(2) {
            assert!(pair[1].0 - pair[0].0 >= 33, "frames {} ms apart", pair[1].0 - pair[0].0);
        }
        // 63 steps a round: 47 rounds, each with its layout first.
        let rounds: Vec<u64> = layouts.iter().map(|(_, l)| l.round).collect();
        assert_eq!(rounds.iter().copied().collect::<std::collections::BTreeSet<_>>().len(), round as usize + 1);
        assert!(layouts.len() <= round as usize + 1 + 3, "{} layouts", layouts.len());
        let (_, last) = frames.last().unwrap();
        last.validate().unwrap();
        assert_eq!(last.robots.len(), 4);
        assert_eq!(last.robots[2].status, RobotPresence::Still, "robot 2 sits out after round 0");
        assert_eq!(last.robots[0].status, RobotPresence::Active);
        assert_eq!(last.steps, s.steps());
    }

    #[test]
    fn a_layout_holds_the_walls_and_the_rounds_cylinders() {
        let mut s = session();
        s.start_round(0, &[0, 1, 2, 3]).unwrap();
        let l = layout(s.world());
        l.validate().unwrap();
        assert_eq!(l.interior, Some([-1.0, -1.0, 1.0, 1.0]));
        let circles: Vec<_> = l.obstacles.iter().filter(|o| matches!(o, Obstacle::Circle { .. })).collect();
        let boxes = l.obstacles.len() - circles.len();
        assert_eq!((circles.len(), boxes), (5, 4), "5 cylinders, 4 walls");
        s.end_round();
        s.start_round(1, &[0, 1, 2, 3]).unwrap();
        assert_ne!(layout(s.world()).obstacles, l.obstacles, "round 1 re-places the cylinders");
    }

    #[test]
    fn the_most_active_sensor_is_the_largest_reading() {
        let mut ir = [0.0; IR_SENSORS];
        assert_eq!(most_active(&ir), (0, 0.0));
        ir[4] = 0.7;
        ir[6] = 0.7;
        ir[2] = 0.3;
        assert_eq!(most_active(&ir), (4, 0.7));
    }

    #[test]
    fn a_stream_at_zero_fps_is_off() {
        let mut s = session();
        s.start_round(0, &[0]).unwrap();
        s.readings();
        let mut view = ViewStream::new(0.0);
        assert!(!view.is_on());
        assert_eq!(view.poll(Duration::ZERO, &s), (None, None));
    }
}
