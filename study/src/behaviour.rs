//! What a controller does, from its trajectories: the step length and step
//! angle analysis of section 5.3 (figure 5.1b), and the two signs of a
//! controller that exploits the simulator rather than moving (it travels
//! little, and its commands flip sign from step to step).
//!
//! A "step" in the sense of section 5.3 is the robot's displacement over
//! one second (the thesis' figure 5.1b puts the full-speed step at 25 cm,
//! 0.25 m/s for one second); the step angle is the turn between two
//! consecutive steps' directions. A controller that goes back and forth
//! between walls has a median step length near 0.25 m and a median step
//! angle of 0, with a few sharp 180 degree turns; a circling one has a
//! large median step angle (the thesis' criterion for circular solutions).

use std::collections::BTreeMap;

use arena::GroundTruth;
use protocol::{Pose, RobotId, SensorReading, WheelCommand, WheelSpeeds};
use serde::{Deserialize, Serialize};

use crate::statistics::median;
use engine::inprocess::Observer;

/// A displacement of more than this in a one-second window counts as
/// travelling, metres (0.4 of full speed).
pub const TRAVEL_THRESHOLD: f64 = 0.1;

/// Length of a step of the analysis, seconds.
pub const STEP_WINDOW: f64 = 1.0;

/// One robot's trajectory in one round: its true pose and command at every
/// control step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Track {
    pub poses: Vec<Pose>,
    pub commands: Vec<WheelSpeeds>,
}

/// The behaviour of one or several tracks, pooled.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Behaviour {
    /// Control steps analysed.
    pub steps: usize,
    /// One-second windows analysed.
    pub windows: usize,
    /// Median displacement over one second, metres (figure 5.1b's step
    /// length).
    pub median_step_length: f64,
    /// Median turn between consecutive one-second displacements, degrees in
    /// (-180, 180], counter-clockwise positive (figure 5.1b's step angle).
    pub median_step_angle: f64,
    /// Share of one-second windows in which the robot travelled more than
    /// [`TRAVEL_THRESHOLD`].
    pub travelling: f64,
    /// Share of control steps at which a wheel's command has the opposite
    /// sign of the step before (a vibrating controller: close to 1).
    pub sign_changes: f64,
}

impl Behaviour {
    /// The behaviour in one line, as `swarm sim` prints it.
    pub fn line(&self) -> String {
        format!(
            "behaviour:  median step {:.3} m/s, median step angle {:.1} deg, travelling in {:.0} % of 1 s windows, \
             command sign changes on {:.1} % of steps",
            self.median_step_length,
            self.median_step_angle,
            100.0 * self.travelling,
            100.0 * self.sign_changes
        )
    }
}

/// Records the tracks of every robot and round it observes.
#[derive(Clone, Debug, Default)]
pub struct Tracks {
    tracks: BTreeMap<(u64, RobotId), Track>,
    step_seconds: Option<f64>,
}

impl Tracks {
    /// The tracks recorded, by (round, robot).
    pub fn tracks(&self) -> &BTreeMap<(u64, RobotId), Track> {
        &self.tracks
    }

    /// The behaviour of all tracks pooled, for control steps of
    /// `step_seconds`.
    pub fn behaviour(&self, step_seconds: f64) -> Behaviour {
        analyse(self.tracks.values(), step_seconds)
    }

    /// The behaviour of one robot's tracks.
    pub fn behaviour_of(&self, robot: RobotId, step_seconds: f64) -> Behaviour {
        analyse(self.tracks.iter().filter(|((_, r), _)| *r == robot).map(|(_, t)| t), step_seconds)
    }

    /// The control step seen, from the ground truth's clock.
    pub fn step_seconds(&self) -> Option<f64> {
        self.step_seconds
    }
}

impl Observer for Tracks {
    fn wants_steps(&self) -> bool {
        true
    }

    fn step(&mut self, truth: &GroundTruth, readings: &[SensorReading], commands: &[WheelCommand]) {
        if truth.step == 1 && self.step_seconds.is_none() {
            self.step_seconds = Some(truth.time);
        }
        for (r, c) in readings.iter().zip(commands) {
            let track = self.tracks.entry((truth.round, r.robot)).or_default();
            track.poses.push(truth.robots[r.robot as usize].pose);
            track.commands.push(c.speeds);
        }
    }
}

/// Control steps in one window of [`STEP_WINDOW`] seconds.
fn window(step_seconds: f64) -> usize {
    ((STEP_WINDOW / step_seconds).round() as usize).max(1)
}

/// A track's displacements over successive windows.
fn moves(track: &Track, window: usize) -> Vec<[f64; 2]> {
    let samples: Vec<&Pose> = track.poses.iter().step_by(window).collect();
    samples.windows(2).map(|p| [p[1].x - p[0].x, p[1].y - p[0].y]).collect()
}

/// The turn from displacement `a` to `b`, degrees in (-180, 180]
/// (counter-clockwise positive); none when either is no displacement.
fn turn(a: [f64; 2], b: [f64; 2]) -> Option<f64> {
    if a == [0.0, 0.0] || b == [0.0, 0.0] {
        return None;
    }
    Some((a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]).to_degrees())
}

/// Every (step length m, step angle degrees) of `tracks`: each window's
/// displacement and its turn from the window before (figure 5.1b's points).
pub fn step_points<'a>(tracks: impl IntoIterator<Item = &'a Track>, step_seconds: f64) -> Vec<(f64, f64)> {
    let window = window(step_seconds);
    let mut out = Vec::new();
    for track in tracks {
        for m in moves(track, window).windows(2) {
            if let Some(angle) = turn(m[0], m[1]) {
                out.push((m[1][0].hypot(m[1][1]), angle));
            }
        }
    }
    out
}

/// The behaviour of `tracks` pooled, for control steps of `step_seconds`.
pub fn analyse<'a>(tracks: impl IntoIterator<Item = &'a Track>, step_seconds: f64) -> Behaviour {
    let window = window(step_seconds);
    let (mut lengths, mut angles) = (Vec::new(), Vec::new());
    let (mut steps, mut transitions, mut flips) = (0usize, 0usize, 0usize);
    for track in tracks {
        steps += track.poses.len();
        let moves = moves(track, window);
        lengths.extend(moves.iter().map(|d| d[0].hypot(d[1])));
        angles.extend(moves.windows(2).filter_map(|m| turn(m[0], m[1])));
        for c in track.commands.windows(2) {
            transitions += 1;
            if c[0].left * c[1].left < 0.0 || c[0].right * c[1].right < 0.0 {
                flips += 1;
            }
        }
    }
    let windows = lengths.len();
    let travelling = lengths.iter().filter(|&&d| d > TRAVEL_THRESHOLD).count();
    Behaviour {
        steps,
        windows,
        // No window (a track shorter than one): no step, of length and angle 0.
        median_step_length: median(&lengths).unwrap_or(0.0),
        median_step_angle: median(&angles).unwrap_or(0.0),
        travelling: if windows == 0 { 0.0 } else { travelling as f64 / windows as f64 },
        sign_changes: if transitions == 0 { 0.0 } else { flips as f64 / transitions as f64 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(poses: impl Iterator<Item = (f64, f64)>, command: impl Fn(usize) -> WheelSpeeds) -> Track {
        let poses: Vec<Pose> = poses.map(|(x, y)| Pose { x, y, theta: 0.0 }).collect();
        let commands = (0..poses.len()).map(command).collect();
        Track { poses, commands }
    }

    #[test]
    fn a_straight_run_at_full_speed() {
        // 0.25 m/s, 32 ms steps, 10 s.
        let t = track((0..313).map(|k| (k as f64 * 0.008, 0.0)), |_| WheelSpeeds::new(1.0, 1.0));
        let b = analyse([&t], 0.032);
        assert_eq!(b.steps, 313);
        assert!((b.median_step_length - 0.248).abs() < 1e-9, "{b:?}");
        assert_eq!(b.median_step_angle, 0.0);
        assert_eq!(b.travelling, 1.0);
        assert_eq!(b.sign_changes, 0.0);
    }

    #[test]
    fn a_vibrator_and_a_circle() {
        let t = track((0..300).map(|_| (0.1, 0.1)), |k| {
            if k % 2 == 0 { WheelSpeeds::new(1.0, 1.0) } else { WheelSpeeds::new(-1.0, -1.0) }
        });
        let b = analyse([&t], 0.032);
        assert_eq!(b.sign_changes, 1.0);
        assert_eq!(b.travelling, 0.0);
        assert_eq!(b.median_step_length, 0.0);
        // A counter-clockwise circle of 1 m radius at 0.25 m/s: every second
        // the direction turns by 0.25 rad.
        let t = track(
            (0..600).map(|k| {
                let a = k as f64 * 0.008;
                (a.cos(), a.sin())
            }),
            |_| WheelSpeeds::new(0.5, 1.0),
        );
        let b = analyse([&t], 0.032);
        let expected = (31.0 * 0.008f64).to_degrees();
        assert!((b.median_step_angle - expected).abs() < 1e-6, "{b:?}");
    }
}
