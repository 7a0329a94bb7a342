//! The factors of the flocking metrics, each an accumulator fed one control
//! step at a time and each in [0, 1]:
//!
//! | factor | global (true poses) | local (own reading) |
//! |---|---|---|
//! | movement | [`CentroidMovement`], eq 9.1 | [`OdometryMovement`], eq 9.4; [`GroupMovement`], eq 9.11 |
//! | compactness | [`PairCompactness`], eq 9.2 | [`NeighbourCompactness`], eq 9.2 over seen neighbours |
//! | collision avoidance | [`FlockAvoidance`], eq 9.3 | [`OwnAvoidance`], eq 9.5 |
//! | alignment | [`PairAlignment`], eq 9.10 | [`NeighbourAlignment`], eq 9.10 over seen neighbours |
//!
//! # Movement normalisation
//!
//! Equations 9.1, 9.4 and 9.11 divide a displacement by `D_max`, "the
//! robot's maximum speed multiplied by the evaluation time". The evaluation
//! time is taken from the trace itself: `D_max = v_max * dt * (n - 1)` for
//! `n` observed steps of `dt` seconds, the farthest a robot can go between
//! the first and the last observation. A robot driving straight at full speed
//! the whole time scores exactly 1 whether or not the caller also observes
//! the pose before the first command. Values are clamped to [0, 1] (slip or
//! odometry drift can make a displacement look longer than possible).

use std::collections::BTreeMap;
use std::f64::consts::{PI, TAU};

use protocol::{Pose, RobotId, SensorReading};

use crate::inter_robot::InterRobot;
use crate::obstacle::max_proximity;

/// The absolute difference between two headings, radians, in [0, pi].
pub fn heading_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d).clamp(0.0, PI)
}

/// A displacement over `observations` steps, normalised by `D_max` (see the
/// module documentation). `step_distance` is `v_max * dt`, metres.
fn normalised_displacement(displacement: f64, observations: u64, step_distance: f64) -> f64 {
    if observations < 2 || step_distance <= 0.0 || !displacement.is_finite() {
        return 0.0;
    }
    (displacement / (step_distance * (observations - 1) as f64)).clamp(0.0, 1.0)
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn centroid(points: impl Iterator<Item = [f64; 2]>) -> Option<[f64; 2]> {
    let (mut sum, mut n) = ([0.0, 0.0], 0usize);
    for p in points {
        sum[0] += p[0];
        sum[1] += p[1];
        n += 1;
    }
    (n > 0).then(|| [sum[0] / n as f64, sum[1] / n as f64])
}

/// A mean of per-step values; 0 before the first step.
#[derive(Clone, Debug, Default, PartialEq)]
struct StepMean {
    sum: f64,
    steps: u64,
}

impl StepMean {
    fn push(&mut self, v: f64) {
        self.sum += v;
        self.steps += 1;
    }

    fn mean(&self) -> f64 {
        if self.steps == 0 { 0.0 } else { self.sum / self.steps as f64 }
    }
}

/// Equation 9.1 (global movement `f_1g`, both iterations): the distance
/// between the first and the last centroid of the true positions of all
/// robots, over `D_max`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CentroidMovement {
    first: Option<[f64; 2]>,
    last: [f64; 2],
    observations: u64,
}

impl CentroidMovement {
    /// Number of steps observed so far.
    pub fn observations(&self) -> u64 {
        self.observations
    }

    /// Adds one step's true poses; an empty slice is ignored.
    pub fn observe(&mut self, poses: &[Pose]) {
        if let Some(c) = centroid(poses.iter().map(|p| [p.x, p.y])) {
            self.first.get_or_insert(c);
            self.last = c;
            self.observations += 1;
        }
    }

    /// The factor, given `v_max * dt` in metres.
    pub fn value(&self, step_distance: f64) -> f64 {
        let d = self.first.map_or(0.0, |f| distance(f, self.last));
        normalised_displacement(d, self.observations, step_distance)
    }
}

/// Equation 9.4 (local movement `f_1l`, first iteration): the distance
/// between the robot's first and last position as its own odometry
/// estimates them, over `D_max`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OdometryMovement {
    first: Option<[f64; 2]>,
    last: [f64; 2],
    observations: u64,
}

impl OdometryMovement {
    /// Number of steps observed so far.
    pub fn observations(&self) -> u64 {
        self.observations
    }

    pub fn observe(&mut self, reading: &SensorReading) {
        let p = [reading.odometry.x, reading.odometry.y];
        self.first.get_or_insert(p);
        self.last = p;
        self.observations += 1;
    }

    /// The factor, given `v_max * dt` in metres.
    pub fn value(&self, step_distance: f64) -> f64 {
        let d = self.first.map_or(0.0, |f| distance(f, self.last));
        normalised_displacement(d, self.observations, step_distance)
    }
}

/// Equation 9.11 (local movement `f_1l`, second iteration): the displacement
/// of the group's centroid as one robot estimates it from its odometry and
/// the range and bearing of its neighbours.
///
/// At each step the robot places itself at its odometry position and each
/// neighbour it sees at `own position + R(own heading) * (range cos bearing,
/// range sin bearing)`, in its odometry frame. "If a neighboring robot
/// position can not be estimated [...], the last absolute position where the
/// robot was seen is used as final position." The thesis does not say what
/// to do with a neighbour that is not seen at the first step; symmetrically,
/// the first position where it was seen is used as its initial position. The
/// group is the robot and every neighbour seen at least once; `x_c(t_0)` is
/// the mean of their initial positions and `x_c(t_f)` of their final ones.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroupMovement {
    own: OdometryMovement,
    /// Per neighbour: first and last estimated position.
    neighbours: BTreeMap<RobotId, ([f64; 2], [f64; 2])>,
}

impl GroupMovement {
    /// Number of steps observed so far.
    pub fn observations(&self) -> u64 {
        self.own.observations
    }

    pub fn observe(&mut self, reading: &SensorReading) {
        self.own.observe(reading);
        let o = &reading.odometry;
        let (sin, cos) = o.theta.sin_cos();
        for n in reading.rab.iter().filter(|n| n.robot != reading.robot) {
            if !(n.range.is_finite() && n.bearing.is_finite()) {
                continue;
            }
            let (lx, ly) = (n.range * n.bearing.cos(), n.range * n.bearing.sin());
            let p = [o.x + cos * lx - sin * ly, o.y + sin * lx + cos * ly];
            self.neighbours.entry(n.robot).or_insert((p, p)).1 = p;
        }
    }

    /// Number of neighbours seen so far.
    pub fn neighbours_seen(&self) -> usize {
        self.neighbours.len()
    }

    /// The factor, given `v_max * dt` in metres.
    pub fn value(&self, step_distance: f64) -> f64 {
        let Some(own_first) = self.own.first else { return 0.0 };
        let firsts = std::iter::once(own_first).chain(self.neighbours.values().map(|v| v.0));
        let lasts = std::iter::once(self.own.last).chain(self.neighbours.values().map(|v| v.1));
        let (c0, c1) = (centroid(firsts).unwrap_or_default(), centroid(lasts).unwrap_or_default());
        normalised_displacement(distance(c0, c1), self.own.observations, step_distance)
    }
}

/// Equation 9.2 (global compactness; `f_2g` in the first iteration, `f_3g`
/// in the second): the inter-robot fitness averaged over every pair of
/// robots, then over time. A step with fewer than two robots has no pair and
/// scores 0 (one robot is not a flock).
#[derive(Clone, Debug, PartialEq)]
pub struct PairCompactness {
    /// Figure 9.1 or 9.10.
    pub shape: InterRobot,
    mean: StepMean,
}

impl PairCompactness {
    pub fn new(shape: InterRobot) -> Self {
        Self { shape, mean: StepMean::default() }
    }

    pub fn observe(&mut self, poses: &[Pose]) {
        let (mut sum, mut pairs) = (0.0, 0usize);
        for (i, a) in poses.iter().enumerate() {
            for b in &poses[i + 1..] {
                sum += self.shape.fitness(distance([a.x, a.y], [b.x, b.y]));
                pairs += 1;
            }
        }
        self.mean.push(if pairs == 0 { 0.0 } else { sum / pairs as f64 });
    }

    pub fn value(&self) -> f64 {
        self.mean.mean().clamp(0.0, 1.0)
    }
}

/// Equation 9.2 as a robot measures it (local compactness; `f_2l` in the
/// first iteration, `f_3l` in the second): "each robot only measures the
/// distance to the other three using an on-board range and bearing module,
/// and then averages the inter-robot fitness only for those other three
/// robots". So each step sums the inter-robot fitness of the ranges it
/// measures and divides by the number of other robots, `N_rob - 1`: a
/// flockmate that is occluded or out of range contributes 0 ("the local
/// inter-robot distance measurements are affected by occlusion"). Should a
/// robot see more neighbours than that, it divides by the number it sees.
#[derive(Clone, Debug, PartialEq)]
pub struct NeighbourCompactness {
    /// Figure 9.1 or 9.10.
    pub shape: InterRobot,
    /// `N_rob - 1`, the number of flockmates.
    pub others: usize,
    mean: StepMean,
}

impl NeighbourCompactness {
    pub fn new(shape: InterRobot, others: usize) -> Self {
        Self { shape, others, mean: StepMean::default() }
    }

    pub fn observe(&mut self, reading: &SensorReading) {
        let (mut sum, mut seen) = (0.0, 0usize);
        for n in reading.rab.iter().filter(|n| n.robot != reading.robot) {
            sum += self.shape.fitness(n.range);
            seen += 1;
        }
        let pairs = self.others.max(seen);
        self.mean.push(if pairs == 0 { 0.0 } else { sum / pairs as f64 });
    }

    pub fn value(&self) -> f64 {
        self.mean.mean().clamp(0.0, 1.0)
    }
}

/// Equation 9.3 (global collision avoidance `f_3g`, first iteration) turned
/// into a reward: `1 - mean over robots and steps of i_max`.
///
/// # Direction of the factor
///
/// Equation 9.3 as printed is the mean maximum proximity, which is high when
/// robots collide, and equations 9.6-9.7 aggregate factors that are all to be
/// maximised. Read literally, the metric would reward collisions. The text
/// says the factors "reward robots that [...] avoid collisions between them"
/// and are "normalized to the interval [0, 1]", and the obstacle-avoidance
/// metric uses the same quantity as `(1 - f_i)` (equation 4.1). So the
/// factor that enters the aggregation is `1 - (equation 9.3)`: 1 when no
/// robot ever senses anything, 0 when every robot is always touching
/// something. The same holds for [`OwnAvoidance`] (equation 9.5).
///
/// The proximity values come from the robots' own IR readings: a global
/// metric of the thesis is "complemented with the local measures for the
/// avoidance factor obtained from the robots" (section 9.1.3). If no reading
/// was ever given, nothing was sensed and the factor is 1.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlockAvoidance {
    sum: f64,
    samples: u64,
}

impl FlockAvoidance {
    /// Adds one step's readings, one per robot.
    pub fn observe(&mut self, readings: &[SensorReading]) {
        for r in readings {
            self.sum += max_proximity(&r.ir);
            self.samples += 1;
        }
    }

    pub fn value(&self) -> f64 {
        if self.samples == 0 { 1.0 } else { (1.0 - self.sum / self.samples as f64).clamp(0.0, 1.0) }
    }
}

/// Equation 9.5 (local collision avoidance `f_3l`, first iteration) turned
/// into a reward, `1 - mean_k i_max,k`; see [`FlockAvoidance`] for why the
/// factor is inverted. 1 before the first step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OwnAvoidance {
    mean: StepMean,
}

impl OwnAvoidance {
    pub fn observe(&mut self, reading: &SensorReading) {
        self.mean.push(max_proximity(&reading.ir));
    }

    pub fn value(&self) -> f64 {
        (1.0 - self.mean.mean()).clamp(0.0, 1.0)
    }
}

/// Equation 9.10 (global alignment `f_2g`, second iteration): `1 - mean over
/// time of the mean over pairs of |H_diff| / pi`, with the true headings. A
/// step with fewer than two robots has no pair and counts as fully
/// misaligned (term 1), as a robot that sees no neighbour does locally.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PairAlignment {
    mean: StepMean,
}

impl PairAlignment {
    pub fn observe(&mut self, poses: &[Pose]) {
        let (mut sum, mut pairs) = (0.0, 0usize);
        for (i, a) in poses.iter().enumerate() {
            for b in &poses[i + 1..] {
                sum += heading_difference(a.theta, b.theta) / PI;
                pairs += 1;
            }
        }
        self.mean.push(if pairs == 0 { 1.0 } else { sum / pairs as f64 });
    }

    /// The factor; 0 before the first step.
    pub fn value(&self) -> f64 {
        if self.mean.steps == 0 { 0.0 } else { (1.0 - self.mean.mean()).clamp(0.0, 1.0) }
    }
}

/// The misalignment term of a step in which a robot sees no neighbour whose
/// heading it can estimate (section 9.3.3: "If for a time step no neighbor
/// is seen then H_diff is set to 1 for that time instant").
///
/// We read this 1 as the normalised difference `|H_diff| / pi` of equation
/// 9.10, i.e. the worst possible alignment, so an isolated step adds nothing
/// to the factor. Taken as 1 radian, the term would be `1 / pi`, and a robot
/// would score better by losing sight of its flock than by being more than
/// one radian off its heading, which defeats the factor's purpose (alignment
/// with flockmates).
pub const UNSEEN_MISALIGNMENT: f64 = 1.0;

/// Equation 9.10 as a robot measures it (local alignment `f_2l`, second
/// iteration): each step averages `|relative heading| / pi` over the
/// neighbours whose relative heading it could estimate; a step with none
/// counts [`UNSEEN_MISALIGNMENT`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NeighbourAlignment {
    mean: StepMean,
}

impl NeighbourAlignment {
    pub fn observe(&mut self, reading: &SensorReading) {
        let (mut sum, mut seen) = (0.0, 0usize);
        for h in reading.rab.iter().filter(|n| n.robot != reading.robot).filter_map(|n| n.relative_heading) {
            sum += heading_difference(h, 0.0) / PI;
            seen += 1;
        }
        self.mean.push(if seen == 0 { UNSEEN_MISALIGNMENT } else { sum / seen as f64 });
    }

    /// The factor; 0 before the first step.
    pub fn value(&self) -> f64 {
        if self.mean.steps == 0 { 0.0 } else { (1.0 - self.mean.mean()).clamp(0.0, 1.0) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::RabObservation;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    fn pose(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    fn reading(odometry: Pose, rab: Vec<RabObservation>) -> SensorReading {
        SensorReading { robot: 0, round: 0, step: 0, ir: [0.0; 9], wheel_travel: [0.0; 2], odometry, rab }
    }

    fn seen(robot: RobotId, range: f64, bearing: f64, heading: Option<f64>) -> RabObservation {
        RabObservation { robot, range, bearing, relative_heading: heading }
    }

    #[test]
    fn heading_difference_wraps() {
        assert!(close(heading_difference(0.1, -0.1), 0.2));
        assert!(close(heading_difference(3.0, -3.0), TAU - 6.0));
        assert!(close(heading_difference(PI, -PI), 0.0));
        assert!(close(heading_difference(PI / 2.0, -PI / 2.0), PI));
    }

    #[test]
    fn centroid_movement_by_hand() {
        let mut m = CentroidMovement::default();
        // Two robots; centroid goes from (0.5, 0) to (0.5, 0.3) in 3 steps.
        m.observe(&[pose(0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0)]);
        m.observe(&[pose(0.0, 0.1, 0.0), pose(1.0, 0.1, 0.0)]);
        m.observe(&[pose(0.0, 0.3, 0.0), pose(1.0, 0.3, 0.0)]);
        // D_max = 0.2 m per step * 2 intervals = 0.4 m
        assert!(close(m.value(0.2), 0.75));
        // Robots swapping places do not move the centroid.
        let mut swap = CentroidMovement::default();
        swap.observe(&[pose(0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0)]);
        swap.observe(&[pose(1.0, 0.0, 0.0), pose(0.0, 0.0, 0.0)]);
        assert_eq!(swap.value(0.5), 0.0);
        assert_eq!(CentroidMovement::default().value(0.1), 0.0);
    }

    #[test]
    fn group_movement_places_neighbours_with_odometry() {
        let mut m = GroupMovement::default();
        // Robot at the origin facing +y; neighbour 1 dead ahead at 0.4 m, so
        // at (0, 0.4); neighbour 2 on its right at 0.2 m, at (0.2, 0).
        m.observe(&reading(pose(0.0, 0.0, PI / 2.0), vec![seen(1, 0.4, 0.0, None), seen(2, 0.2, -PI / 2.0, None)]));
        // Next step: robot at (0, 0.1) facing +y; neighbour 1 now at
        // (0, 0.5), seen ahead at 0.4 m; neighbour 2 lost (stays at (0.2, 0)).
        m.observe(&reading(pose(0.0, 0.1, PI / 2.0), vec![seen(1, 0.4, 0.0, None)]));
        assert_eq!(m.neighbours_seen(), 2);
        // Centroid from (0.2/3, 0.4/3) to (0.2/3, 0.6/3): moved 0.2/3 m in one
        // interval of at most 0.1 m.
        assert!(close(m.value(0.1), 2.0 / 3.0), "{}", m.value(0.1));
    }

    #[test]
    fn neighbour_compactness_divides_by_flockmates() {
        let mut c = NeighbourCompactness::new(InterRobot::Triangular, 3);
        // Sees two of three flockmates, at 0.4 m (fitness 1) and 0.3 m (0.5).
        c.observe(&reading(Pose::default(), vec![seen(1, 0.4, 0.0, None), seen(2, 0.3, 1.0, None)]));
        assert!(close(c.value(), 1.5 / 3.0));
        // Sees nobody: 0 for that step.
        c.observe(&reading(Pose::default(), vec![]));
        assert!(close(c.value(), 0.25));
    }

    #[test]
    fn alignment_terms() {
        let mut g = PairAlignment::default();
        // Headings 0, pi/2, pi: pair differences pi/2, pi, pi/2 -> mean 2/3.
        g.observe(&[pose(0.0, 0.0, 0.0), pose(1.0, 0.0, PI / 2.0), pose(2.0, 0.0, PI)]);
        assert!(close(g.value(), 1.0 / 3.0));
        let mut l = NeighbourAlignment::default();
        // Two neighbours with headings, one without (ignored).
        l.observe(&reading(
            Pose::default(),
            vec![seen(1, 1.0, 0.0, Some(PI / 2.0)), seen(2, 1.0, 0.0, Some(0.0)), seen(3, 1.0, 0.0, None)],
        ));
        assert!(close(l.value(), 0.75));
        // A step with no usable neighbour is fully misaligned.
        l.observe(&reading(Pose::default(), vec![seen(3, 1.0, 0.0, None)]));
        assert!(close(l.value(), 1.0 - (0.25 + 1.0) / 2.0));
    }

    #[test]
    fn avoidance_rewards_staying_clear() {
        let mut ir = [0.0; 9];
        ir[2] = 0.8;
        let touching = SensorReading { ir, ..reading(Pose::default(), vec![]) };
        let clear = reading(Pose::default(), vec![]);
        let mut g = FlockAvoidance::default();
        g.observe(&[touching.clone(), clear.clone()]);
        assert!(close(g.value(), 0.6));
        let mut l = OwnAvoidance::default();
        l.observe(&clear);
        assert_eq!(l.value(), 1.0);
        l.observe(&touching);
        assert!(close(l.value(), 0.6));
    }
}
