//! What the page shows besides the frames, as the viewer has heard it: the
//! arena's layout, the round, the learning curve, the robots and the ring,
//! the faults, and the viewer's own status. Plain data fed by protocol
//! messages and liveliness changes with the time as a value (no clock, no
//! socket), so the observer is a thin loop around it and its rules are
//! tested here.

use std::collections::{BTreeMap, BTreeSet};

use agent::session::Hosting;
use engine::watch::RunWatch;
use protocol::{ArenaLayout, ChangeKind, IR_SENSOR_POSES, KeySpace, Message, Progress, RingChange, RobotId, RunEnd};
use serde::Serialize;

/// How many happenings (faults, ring changes) the page lists.
pub const HAPPENINGS_KEPT: usize = 50;

/// Whether the page shows a running experiment or a finished run.
#[derive(Serialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    Live,
    Replay,
}

/// How the viewer is doing.
#[derive(Serialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Level {
    /// Frames or round messages arrive.
    Ok,
    /// Connected (or connecting), nothing heard yet.
    Waiting,
    /// Something is wrong: the page says what.
    Error,
}

#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct Status {
    pub level: Level,
    pub text: String,
}

/// Where a robot stands in the ring, as the page shows it
/// ([`ViewState::ring_state`]).
#[derive(Serialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum RingState {
    /// Its agent was never seen.
    #[default]
    NotThereYet,
    /// Its agent is there and its particles are in the ring.
    InRing,
    /// Its agent is gone; the ring has not closed over its particles yet
    /// (the next round start will retire them).
    Lost,
    /// Its particles are out of the ring and its agent is gone.
    Retired,
    /// Its agent is back: its particles wait to be brought back, or were
    /// announced back at an iteration the robot has not reached.
    Rejoining,
    /// A robot that does not learn (`learning.learners`): it runs its fixed
    /// controller and hosts no particle.
    Fixed,
    /// A robot of a run whose coordinator holds every particle.
    Follower,
}

/// One robot as the viewer knows it.
#[derive(Serialize, Clone, Debug, Default, PartialEq)]
pub struct RobotInfo {
    /// Its agent's liveliness token is there.
    pub alive: bool,
    /// Its agent was seen once (a robot never seen is "not there yet").
    pub seen: bool,
    /// Times its agent was lost.
    pub lost: u32,
    /// Its particles are out of the ring (the last round start says so).
    pub retired: bool,
    /// The iteration at which the last round start that brought it back
    /// said its particles rejoin (cleared when it is retired again).
    pub rejoin_at: Option<u32>,
    /// The particles it hosts (from the experiment, when the viewer has it:
    /// `LearningConfig::hosting`).
    pub particles: Vec<u32>,
    /// Where it stands, from all of the above.
    pub ring: RingState,
    /// Its last progress report.
    pub iteration: Option<u32>,
    pub evaluations: u64,
    pub best: Option<f64>,
    pub samples: u64,
}

/// The round in progress, from its `RoundStart`.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct RoundInfo {
    pub round: u64,
    pub robots: Vec<RobotId>,
    pub steps: u32,
    pub step_seconds: f64,
    pub retired: Vec<RobotId>,
}

/// A point of the learning curve: the swarm's iteration (the least of its
/// robots'), the evaluations run so far, the best estimate and its
/// samples; the ground truth of the iteration's best where it was measured
/// (a replay of a run with `ground-truth-every`).
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct CurvePoint {
    pub iteration: u32,
    pub evaluations: u64,
    pub best: f64,
    pub samples: u64,
    pub truth: Option<f64>,
}

/// Something that happened, for the page's list.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct Happening {
    /// Seconds since the viewer started.
    pub at: f64,
    pub text: String,
}

/// Everything the page shows but the frames.
#[derive(Serialize, Clone, Debug)]
pub struct ViewState {
    pub mode: Mode,
    pub experiment: String,
    /// Where the viewer listens (live) or the run directory (replay).
    pub source: String,
    pub status: Status,
    pub layout: Option<ArenaLayout>,
    pub round: Option<RoundInfo>,
    /// Rounds ended so far.
    pub rounds_ended: u64,
    pub curve: Vec<CurvePoint>,
    pub robots: BTreeMap<RobotId, RobotInfo>,
    /// Who hosts the particles, when the viewer has the experiment
    /// (`swarm view --config`, which `swarm run --view` passes); `None`:
    /// the page cannot say.
    pub hosting: Option<Hosting>,
    pub arena_alive: bool,
    /// Times the arena came back after it was lost.
    pub arena_restarts: u32,
    pub arena_seen: bool,
    pub coordinator_alive: bool,
    pub happenings: Vec<Happening>,
    pub run_end: Option<RunEnd>,
    /// Frames the viewer received from the arena.
    pub frames: u64,
    /// The other experiments whose arena is on the network (for a viewer
    /// that hears nothing of its own).
    pub other_experiments: BTreeSet<String>,
    /// Where each IR sensor sits on the robot (x, y, yaw), for the marker
    /// of the most active one (`protocol::IR_SENSOR_POSES`).
    pub sensors: Vec<[f64; 3]>,
    /// The run as every watcher of it hears it (`engine::watch`): rounds
    /// ended, progress, bests, the run's end.
    #[serde(skip)]
    watch: RunWatch,
}

impl ViewState {
    pub fn new(mode: Mode, experiment: &str, source: &str) -> ViewState {
        ViewState {
            mode,
            experiment: experiment.to_string(),
            source: source.to_string(),
            status: Status { level: Level::Waiting, text: "starting".into() },
            layout: None,
            round: None,
            rounds_ended: 0,
            curve: Vec::new(),
            robots: BTreeMap::new(),
            hosting: None,
            arena_alive: false,
            arena_restarts: 0,
            arena_seen: false,
            coordinator_alive: false,
            happenings: Vec::new(),
            run_end: None,
            frames: 0,
            other_experiments: BTreeSet::new(),
            sensors: IR_SENSOR_POSES.iter().map(|p| [p.x, p.y, p.yaw]).collect(),
            watch: RunWatch::default(),
        }
    }

    /// Takes in who hosts the particles of the experiment watched, for its
    /// `robots` robots: every robot is listed from the start, with its
    /// particles.
    pub fn set_hosting(&mut self, hosting: Hosting, robots: usize) {
        for robot in 0..robots as RobotId {
            let info = self.robots.entry(robot).or_default();
            info.particles = hosting.particles_of(robot).to_vec();
        }
        self.hosting = Some(hosting);
        self.refresh_ring();
    }

    /// Whether anything of the experiment has arrived.
    pub fn heard(&self) -> bool {
        self.frames > 0
            || self.arena_seen
            || self.round.is_some()
            || self.robots.values().any(|r| r.seen || r.iteration.is_some())
    }

    /// Where robot `info` stands in the ring (see [`RingState`]).
    pub fn ring_state(&self, info: &RobotInfo) -> RingState {
        let gone = info.seen && !info.alive;
        let rejoin_pending = info.rejoin_at.is_some_and(|at| info.iteration.is_none_or(|i| i < at));
        if gone {
            return if info.retired { RingState::Retired } else { RingState::Lost };
        }
        if info.alive && (info.retired || rejoin_pending) {
            return RingState::Rejoining;
        }
        if info.retired {
            // Retired before this viewer saw its agent.
            return RingState::Retired;
        }
        if !info.seen {
            return RingState::NotThereYet;
        }
        match &self.hosting {
            Some(Hosting::Coordinator { .. }) => RingState::Follower,
            Some(Hosting::Robots(_)) if info.particles.is_empty() => RingState::Fixed,
            _ => RingState::InRing,
        }
    }

    fn refresh_ring(&mut self) {
        let states: Vec<(RobotId, RingState)> = self.robots.iter().map(|(&r, i)| (r, self.ring_state(i))).collect();
        for (r, state) in states {
            if let Some(info) = self.robots.get_mut(&r) {
                info.ring = state;
            }
        }
    }

    pub fn set_status(&mut self, level: Level, text: impl Into<String>) -> bool {
        let text = text.into();
        if self.status.level == level && self.status.text == text {
            return false;
        }
        self.status = Status { level, text };
        true
    }

    fn happened(&mut self, at: f64, text: String) {
        self.happenings.push(Happening { at, text });
        let excess = self.happenings.len().saturating_sub(HAPPENINGS_KEPT);
        self.happenings.drain(..excess);
    }

    /// Takes in a message of the experiment (frames are counted, not kept
    /// here). Returns whether the state changed.
    pub fn message(&mut self, at: f64, message: &Message) -> bool {
        let changed = self.take_message(at, message);
        if changed {
            self.refresh_ring();
        }
        changed
    }

    fn take_message(&mut self, at: f64, message: &Message) -> bool {
        match message {
            Message::View(_) => {
                self.frames += 1;
                return false;
            }
            Message::Layout(layout) => {
                if self.layout.as_ref() == Some(layout) {
                    return false;
                }
                self.layout = Some(layout.clone());
            }
            Message::RoundStart(s) => {
                for c in &s.changes {
                    self.happened(at, ring_change(c));
                    let info = self.robots.entry(c.robot).or_default();
                    info.rejoin_at = match c.kind {
                        ChangeKind::Retire => None,
                        ChangeKind::Rejoin => Some(c.at),
                    };
                }
                for &r in &s.retired {
                    self.robots.entry(r).or_default();
                }
                for (r, info) in self.robots.iter_mut() {
                    info.retired = s.retired.contains(r);
                }
                self.round = Some(RoundInfo {
                    round: s.round,
                    robots: s.robots.clone(),
                    steps: s.steps,
                    step_seconds: s.step_seconds,
                    retired: s.retired.clone(),
                });
            }
            Message::RoundEnd(e) => {
                self.watch.take(Message::RoundEnd(e.clone()));
                self.rounds_ended = self.watch.rounds;
            }
            Message::Progress(p) => return self.progress(p),
            Message::RunEnd(e) => {
                self.watch.take(Message::RunEnd(*e));
                self.run_end = self.watch.run_end;
                let how = if e.completed { "completed" } else { "stopped" };
                self.happened(at, format!("run {how} after {} rounds", e.rounds));
            }
            _ => return false,
        }
        true
    }

    /// A robot's progress: the curve gains a point when the swarm's
    /// iteration (the least of the robots' that report) advances, and
    /// that point follows the swarm's best while it stays there.
    fn progress(&mut self, p: &Progress) -> bool {
        self.watch.take(Message::Progress(*p));
        let info = self.robots.entry(p.robot).or_default();
        info.iteration = Some(p.iteration);
        info.evaluations = p.evaluations;
        if let Some(&(best, samples)) = self.watch.bests.get(&p.robot) {
            info.best = Some(best);
            info.samples = samples;
        }
        // The robots that report: not retired, and alive (or never seen by
        // liveliness, as in a replay).
        let robots = &self.robots;
        let reporting = |r| robots.get(&r).is_some_and(|i: &RobotInfo| !i.retired && (i.alive || !i.seen));
        let Some(iteration) = self.watch.swarm_iteration(reporting) else { return true };
        let evaluations = self.watch.evaluations();
        let Some((best, samples)) = self.watch.best() else { return true };
        let point = CurvePoint { iteration, evaluations, best, samples, truth: None };
        match self.curve.last_mut() {
            // The swarm is still in this iteration: its point gets better.
            Some(last) if last.iteration == iteration => *last = point,
            Some(last) if last.iteration > iteration => {}
            _ => self.curve.push(point),
        }
        true
    }

    /// A liveliness change of the experiment's key space. Returns whether
    /// the state changed.
    pub fn liveliness(&mut self, at: f64, keys: &KeySpace, key: &str, alive: bool) -> bool {
        let changed = self.take_liveliness(at, keys, key, alive);
        if changed {
            self.refresh_ring();
        }
        changed
    }

    fn take_liveliness(&mut self, at: f64, keys: &KeySpace, key: &str, alive: bool) -> bool {
        if let Some(robot) = keys.robot_of(key) {
            let round = self.round.as_ref().map(|r| r.round);
            let info = self.robots.entry(robot).or_default();
            if info.alive == alive {
                return false;
            }
            let back = alive && info.seen;
            info.alive = alive;
            info.seen = true;
            if !alive {
                info.lost += 1;
            }
            let when = round.map(|r| format!(" in round {r}")).unwrap_or_default();
            if !alive {
                self.happened(at, format!("robot {robot} lost{when}"));
            } else if back {
                self.happened(at, format!("robot {robot} back{when}"));
            }
            return true;
        }
        if key == keys.alive_arena() {
            if self.arena_alive == alive {
                return false;
            }
            if !alive {
                self.happened(at, "arena lost".into());
            } else if self.arena_seen {
                self.arena_restarts += 1;
                self.happened(at, "arena restarted".into());
            }
            self.arena_alive = alive;
            self.arena_seen = true;
            return true;
        }
        if key == keys.alive_coordinator() {
            let changed = self.coordinator_alive != alive;
            self.coordinator_alive = alive;
            return changed;
        }
        false
    }

    /// Robots lost now, ascending.
    pub fn lost(&self) -> Vec<RobotId> {
        self.robots.iter().filter(|(_, r)| r.seen && !r.alive).map(|(&id, _)| id).collect()
    }
}

fn ring_change(c: &RingChange) -> String {
    match c.kind {
        ChangeKind::Retire => format!("ring: robot {}'s particles retire from iteration {}", c.robot, c.at),
        ChangeKind::Rejoin => format!("ring: robot {}'s particles rejoin at iteration {}", c.robot, c.at),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::RoundStart;

    fn progress(robot: RobotId, iteration: u32, best: f64) -> Message {
        Message::Progress(Progress {
            robot,
            round: 0,
            iteration,
            evaluations: u64::from(iteration) * 4,
            best_estimate: best,
            best_samples: 1,
        })
    }

    #[test]
    fn the_curve_follows_the_slowest_robot_and_keeps_the_best() {
        let keys = KeySpace::new("v").unwrap();
        let mut s = ViewState::new(Mode::Live, "v", "here");
        for r in 0..2 {
            s.liveliness(0.0, &keys, &keys.alive_robot(r), true);
        }
        s.message(0.0, &progress(0, 1, 0.2));
        s.message(0.0, &progress(1, 1, 0.4));
        s.message(0.0, &progress(0, 2, 0.5));
        assert_eq!(s.curve.len(), 1, "robot 1 is still in iteration 1");
        assert_eq!((s.curve[0].iteration, s.curve[0].best), (1, 0.5), "the best known while the swarm is in 1");
        s.message(0.0, &progress(1, 2, 0.3));
        assert_eq!((s.curve[1].iteration, s.curve[1].best, s.curve[1].evaluations), (2, 0.5, 16));
        assert_eq!(s.curve[0].best, 0.5, "the point of iteration 1 stays as the swarm left it");
        // A lost robot's progress stops: the curve goes on with the others.
        s.liveliness(1.0, &keys, &keys.alive_robot(1), false);
        s.message(0.0, &progress(0, 3, 0.6));
        assert_eq!(s.curve.last().unwrap().iteration, 3);
        assert_eq!(s.lost(), vec![1]);
        assert!(s.happenings.iter().any(|h| h.text == "robot 1 lost"), "{:?}", s.happenings);
        s.liveliness(2.0, &keys, &keys.alive_robot(1), true);
        assert!(s.lost().is_empty());
        assert_eq!(s.happenings.last().unwrap().text, "robot 1 back");
    }

    #[test]
    fn round_starts_name_the_ring_changes_and_the_retired() {
        let keys = KeySpace::new("v").unwrap();
        let mut s = ViewState::new(Mode::Live, "v", "here");
        assert!(!s.heard());
        s.liveliness(0.0, &keys, &keys.alive_robot(2), true);
        assert!(s.heard());
        let start = RoundStart {
            round: 7,
            robots: vec![0, 1],
            steps: 10,
            step_seconds: 0.032,
            changes: vec![RingChange { robot: 2, kind: ChangeKind::Retire, at: 3 }],
            retired: vec![2],
        };
        assert!(s.message(1.0, &Message::RoundStart(start)));
        assert!(s.robots[&2].retired);
        assert_eq!(s.round.as_ref().unwrap().round, 7);
        assert!(s.happenings[0].text.contains("retire from iteration 3"), "{:?}", s.happenings);
        assert!(s.liveliness(0.0, &keys, &keys.alive_arena(), true));
        assert!(s.liveliness(0.0, &keys, &keys.alive_arena(), false));
        assert!(s.liveliness(0.0, &keys, &keys.alive_arena(), true));
        let texts: Vec<&str> = s.happenings.iter().map(|h| h.text.as_str()).collect();
        assert_eq!(&texts[1..], ["arena lost", "arena restarted"]);
        assert_eq!(s.arena_restarts, 1, "the first token is the arena starting, not restarting");
    }

    fn start(round: u64, changes: Vec<RingChange>, retired: Vec<RobotId>) -> Message {
        Message::RoundStart(RoundStart {
            round,
            robots: vec![0, 1, 2],
            steps: 10,
            step_seconds: 0.032,
            changes,
            retired,
        })
    }

    fn ring(s: &ViewState) -> Vec<RingState> {
        s.robots.values().map(|r| r.ring).collect()
    }

    /// The quick preset's particles dealt over its robots, and one robot
    /// through loss, retirement, return and rejoining.
    #[test]
    fn the_ring_shows_who_hosts_which_particles_and_a_robot_lost_retired_and_back() {
        let keys = KeySpace::new("v").unwrap();
        let exp = engine::Experiment::preset("quick").unwrap();
        let population = exp.learning.optimizer.pso.population as u32;
        let mut s = ViewState::new(Mode::Live, "v", "here");
        s.set_hosting(exp.learning.hosting(exp.robots), exp.robots);
        assert_eq!(s.robots.len(), exp.robots, "every robot is listed before it is seen");
        let mut all: Vec<u32> = s.robots.values().flat_map(|r| r.particles.clone()).collect();
        all.sort_unstable();
        assert_eq!(all, (0..population).collect::<Vec<_>>(), "each particle has one host");
        for (&r, info) in &s.robots {
            assert!(info.particles.iter().all(|&p| agent::optim::Group::owner(p, exp.robots) == r as usize));
        }
        assert!(!s.heard(), "knowing the experiment is not hearing it");
        assert!(ring(&s).iter().all(|&r| r == RingState::NotThereYet));
        for r in 0..exp.robots as RobotId {
            s.liveliness(0.0, &keys, &keys.alive_robot(r), true);
        }
        assert!(ring(&s).iter().all(|&r| r == RingState::InRing));
        s.liveliness(1.0, &keys, &keys.alive_robot(1), false);
        assert_eq!(s.robots[&1].ring, RingState::Lost, "gone, not yet retired");
        s.message(2.0, &start(3, vec![RingChange { robot: 1, kind: ChangeKind::Retire, at: 2 }], vec![1]));
        assert_eq!(s.robots[&1].ring, RingState::Retired);
        s.liveliness(3.0, &keys, &keys.alive_robot(1), true);
        assert_eq!(s.robots[&1].ring, RingState::Rejoining, "back, still out of the ring");
        s.message(4.0, &start(5, vec![RingChange { robot: 1, kind: ChangeKind::Rejoin, at: 4 }], vec![]));
        s.message(4.0, &progress(1, 3, 0.1));
        assert_eq!(s.robots[&1].ring, RingState::Rejoining, "in the ring from iteration 4, at 3 now");
        assert_eq!(s.robots[&1].rejoin_at, Some(4));
        s.message(5.0, &progress(1, 4, 0.1));
        assert_eq!(s.robots[&1].ring, RingState::InRing);
        assert_eq!(s.robots[&0].ring, RingState::InRing);
    }

    #[test]
    fn robots_that_host_nothing_are_fixed_or_followers() {
        let keys = KeySpace::new("v").unwrap();
        let mut exp = engine::Experiment::preset("quick").unwrap();
        exp.learning.learners = Some(2);
        let mut s = ViewState::new(Mode::Live, "v", "here");
        s.set_hosting(exp.learning.hosting(exp.robots), exp.robots);
        for r in 0..exp.robots as RobotId {
            s.liveliness(0.0, &keys, &keys.alive_robot(r), true);
        }
        assert!(s.robots[&3].particles.is_empty());
        assert_eq!(s.robots[&3].ring, RingState::Fixed);
        assert_eq!(s.robots[&1].ring, RingState::InRing);
        let mut s = ViewState::new(Mode::Live, "v", "here");
        s.set_hosting(Hosting::Coordinator { population: 8 }, 2);
        s.liveliness(0.0, &keys, &keys.alive_robot(0), true);
        assert_eq!(s.robots[&0].ring, RingState::Follower);
        assert!(s.robots[&0].particles.is_empty());
    }
}
