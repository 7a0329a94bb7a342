//! A tiny, exact kinematic "world" for hand-made flocking traces: robots
//! move in straight lines at constant speed, and each robot's reading is
//! derived from the true poses the way a perfect sensor would (odometry in
//! the robot's start frame, range and bearing to every other robot).

#![allow(dead_code)]

use std::f64::consts::{PI, TAU};

use fitness::{GlobalMetric, LocalMetric};
use protocol::{Pose, RabObservation, RobotId, SensorReading};

/// Distance a robot at full speed covers in one 32 ms step (0.25 m/s).
pub const FULL_STEP: f64 = 0.25 * 0.032;

pub fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// One robot of the trace: start pose and speed (fraction of full speed)
/// along its heading.
#[derive(Clone, Copy, Debug)]
pub struct Mover {
    pub start: Pose,
    pub speed: f64,
}

/// A flock of robots moving in straight lines.
#[derive(Clone, Debug)]
pub struct Trace {
    pub robots: Vec<Mover>,
    /// IR proximity every robot reads at every step.
    pub ir: [f64; 9],
    /// Range and bearing only reports neighbours within this distance.
    pub rab_range: f64,
}

impl Trace {
    pub fn new(robots: Vec<Mover>) -> Self {
        Self { robots, ir: [0.0; 9], rab_range: 3.3 }
    }

    /// Robots placed at `positions`, all with heading `theta` and speed
    /// `speed`.
    pub fn formation(positions: &[(f64, f64)], theta: f64, speed: f64) -> Self {
        Self::new(positions.iter().map(|&(x, y)| Mover { start: Pose { x, y, theta }, speed }).collect())
    }

    pub fn poses(&self, step: u32) -> Vec<Pose> {
        self.robots
            .iter()
            .map(|m| {
                let d = m.speed * FULL_STEP * step as f64;
                Pose {
                    x: m.start.x + d * m.start.theta.cos(),
                    y: m.start.y + d * m.start.theta.sin(),
                    theta: m.start.theta,
                }
            })
            .collect()
    }

    pub fn readings(&self, step: u32) -> Vec<SensorReading> {
        let poses = self.poses(step);
        (0..poses.len())
            .map(|i| {
                let me = poses[i];
                let m = self.robots[i];
                let rab = poses
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .filter_map(|(j, p)| {
                        let (dx, dy) = (p.x - me.x, p.y - me.y);
                        let range = dx.hypot(dy);
                        (range <= self.rab_range).then(|| RabObservation {
                            robot: j as RobotId,
                            range,
                            bearing: wrap(dy.atan2(dx) - me.theta),
                            relative_heading: Some(wrap(p.theta - me.theta)),
                        })
                    })
                    .collect();
                let travelled = m.speed * FULL_STEP * step as f64;
                SensorReading {
                    robot: i as RobotId,
                    round: 0,
                    step,
                    ir: self.ir,
                    wheel_travel: [m.speed * FULL_STEP; 2],
                    odometry: Pose { x: travelled, y: 0.0, theta: 0.0 },
                    rab,
                }
            })
            .collect()
    }

    /// Runs a global metric over `steps` steps.
    pub fn global(&self, metric: &mut dyn GlobalMetric, steps: u32) -> f64 {
        for k in 0..steps {
            metric.observe(&self.poses(k), &self.readings(k));
        }
        metric.value()
    }

    /// Runs one local metric per robot over `steps` steps; returns each
    /// robot's value. The commands are the robot's constant speed.
    pub fn local(&self, metrics: &mut [Box<dyn LocalMetric>], steps: u32) -> Vec<f64> {
        for k in 0..steps {
            for (i, r) in self.readings(k).iter().enumerate() {
                metrics[i].observe(r, self.robots[i].speed, self.robots[i].speed);
            }
        }
        metrics.iter().map(|m| m.value()).collect()
    }
}

/// A square of side `side` centred on the origin.
pub fn square(side: f64) -> Vec<(f64, f64)> {
    let h = side / 2.0;
    vec![(-h, -h), (h, -h), (h, h), (-h, h)]
}

/// An equilateral triangle of side `side`.
pub fn triangle(side: f64) -> Vec<(f64, f64)> {
    vec![(0.0, 0.0), (side, 0.0), (side / 2.0, side * 3f64.sqrt() / 2.0)]
}
