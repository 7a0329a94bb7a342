//! Fault schedules: which process dies when, and whether it comes back.
//! The distributed launcher carries them out with real SIGKILLs; the
//! in-process engine with the same rules on its sessions, so the effect of
//! losing robots can be studied quickly.
//!
//! A kill names its target and the swarm iteration at which it strikes:
//! the first moment the launcher sees the swarm at that iteration or later
//! (distributed: from the agents' progress; in-process: at the round's
//! halfway step, so the robot dies mid-evaluation). A restart delay counts
//! wall-clock seconds in a distributed run and simulated seconds in
//! process (where wall-clock time means nothing): [`Clock`] says which.
//! [`FaultSchedule`] carries a plan out, for both.

use protocol::{RobotId, Stream, rng_for};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// What a kill strikes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[serde(rename_all = "kebab-case")]
pub enum Target {
    Robot(RobotId),
    Arena,
}

impl std::fmt::Display for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Target::Robot(r) => write!(f, "agent {r}"),
            Target::Arena => f.write_str("arena"),
        }
    }
}

/// One scheduled kill.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Kill {
    pub target: Target,
    /// The swarm iteration at which it strikes.
    pub iteration: u32,
    /// Seconds after the kill at which the process is started again (with
    /// the same id: an agent resumes from its checkpoint); `None`: never.
    pub restart_after: Option<f64>,
    /// Not killed but hung (SIGSTOP): alive to the network until its lease
    /// expires, silent to the protocol. It is never restarted (the
    /// launcher kills it at the end). In process, a hang is a kill.
    #[serde(default)]
    pub hang: bool,
}

/// Every kill of a run, in the order they strike.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct FaultPlan {
    pub kills: Vec<Kill>,
}

/// A fault option that cannot be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultError {
    #[error("kill '{text}' is not ROBOT@ITERATION or arena@ITERATION")]
    Syntax { text: String },
    #[error("kill '{text}': robot {robot} is not one of the {robots} robots")]
    UnknownRobot { text: String, robot: RobotId, robots: usize },
    #[error("kill '{text}': iteration {iteration} is not before the run's last iteration {iterations}")]
    TooLate { text: String, iteration: u32, iterations: u32 },
    #[error("--kill-random {count} asks for more robots than the run's {robots}, and at least one must survive")]
    TooMany { count: usize, robots: usize },
    #[error("--restart-after {seconds} is not a duration in seconds (finite, not negative)")]
    BadDelay { seconds: f64 },
    #[error(
        "an agent cannot be killed under a coordinator's centralised algorithm without a follower to spare: {robots} robot(s)"
    )]
    NoSpare { robots: usize },
}

/// What the fault options of `swarm run` ask for.
#[derive(Clone, Debug, Default)]
pub struct FaultOptions {
    /// `--kill ROBOT@ITERATION` (or `arena@ITERATION`), repeatable.
    pub kills: Vec<String>,
    /// `--hang ROBOT@ITERATION`, repeatable: SIGSTOP instead of SIGKILL.
    pub hangs: Vec<String>,
    /// `--kill-random K`: K distinct robots at seeded random iterations.
    pub kill_random: Option<usize>,
    /// `--restart-after SECONDS` for the kills above.
    pub restart_after: Option<f64>,
    /// `--chaos`: seeded random kills and restarts of agents, and one of the
    /// arena.
    pub chaos: bool,
}

impl FaultOptions {
    pub fn is_empty(&self) -> bool {
        self.kills.is_empty() && self.hangs.is_empty() && self.kill_random.is_none() && !self.chaos
    }
}

impl FaultPlan {
    /// The plan the options describe for a run of `robots` robots and
    /// `iterations` iterations seeded `seed`.
    pub fn build(options: &FaultOptions, seed: u64, robots: usize, iterations: u32) -> Result<FaultPlan, FaultError> {
        if let Some(s) = options.restart_after
            && !(s.is_finite() && s >= 0.0)
        {
            return Err(FaultError::BadDelay { seconds: s });
        }
        let mut kills = Vec::new();
        for text in &options.kills {
            let (target, iteration) = parse_kill(text, robots)?;
            if iteration >= iterations.max(1) {
                return Err(FaultError::TooLate { text: text.clone(), iteration, iterations });
            }
            kills.push(Kill { target, iteration, restart_after: options.restart_after, hang: false });
        }
        for text in &options.hangs {
            let (target, iteration) = parse_kill(text, robots)?;
            if target == Target::Arena {
                return Err(FaultError::Syntax { text: text.clone() });
            }
            if iteration >= iterations.max(1) {
                return Err(FaultError::TooLate { text: text.clone(), iteration, iterations });
            }
            kills.push(Kill { target, iteration, restart_after: None, hang: true });
        }
        let mut rng = rng_for(seed, Stream::Faults, 0, 0);
        let last = iterations.saturating_sub(1).max(1);
        if let Some(count) = options.kill_random {
            if count >= robots {
                return Err(FaultError::TooMany { count, robots });
            }
            let mut pool: Vec<RobotId> = (0..robots as RobotId).collect();
            for _ in 0..count {
                let robot = pool.remove(rng.random_range(0..pool.len()));
                let iteration = rng.random_range(1..=last);
                kills.push(Kill {
                    target: Target::Robot(robot),
                    iteration,
                    restart_after: options.restart_after,
                    hang: false,
                });
            }
        }
        if options.chaos {
            if robots < 2 {
                return Err(FaultError::NoSpare { robots });
            }
            // One kill per robot on average, each back after 0.5-3 s, and
            // the arena once, back after 1 s.
            for _ in 0..robots {
                let robot = rng.random_range(0..robots) as RobotId;
                let iteration = rng.random_range(1..=last);
                let restart_after = Some(rng.random_range(0.5..3.0));
                kills.push(Kill { target: Target::Robot(robot), iteration, restart_after, hang: false });
            }
            let iteration = rng.random_range(1..=last);
            kills.push(Kill { target: Target::Arena, iteration, restart_after: Some(1.0), hang: false });
        }
        kills.sort_by(|a, b| a.iteration.cmp(&b.iteration).then(a.target.cmp(&b.target)));
        Ok(FaultPlan { kills })
    }

    pub fn is_empty(&self) -> bool {
        self.kills.is_empty()
    }

    /// Whether the arena is ever killed (the launcher then runs a separate
    /// router, so that the network outlives the arena).
    pub fn kills_arena(&self) -> bool {
        self.kills.iter().any(|k| k.target == Target::Arena)
    }
}

fn parse_kill(text: &str, robots: usize) -> Result<(Target, u32), FaultError> {
    let syntax = || FaultError::Syntax { text: text.to_string() };
    let (who, at) = text.split_once('@').ok_or_else(syntax)?;
    let iteration: u32 = at.trim().parse().map_err(|_| syntax())?;
    let who = who.trim();
    let target = if who.eq_ignore_ascii_case("arena") {
        Target::Arena
    } else {
        let robot: RobotId = who.parse().map_err(|_| syntax())?;
        if robot as usize >= robots {
            return Err(FaultError::UnknownRobot { text: text.to_string(), robot, robots });
        }
        Target::Robot(robot)
    };
    Ok((target, iteration))
}

/// Which clock a fault's time is on.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// Wall-clock seconds after the launcher started the processes (a
    /// distributed run).
    #[default]
    Wall,
    /// Simulated seconds of the run (in process, where wall-clock time
    /// means nothing).
    Simulated,
}

/// What happened to a process during a run, for the report.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct FaultEvent {
    pub target: Target,
    pub what: FaultKind,
    /// The swarm iteration when it happened.
    pub iteration: u32,
    /// The round in progress (distributed: the last round end seen + 1).
    pub round: u64,
    /// When it happened, in seconds after the run started, on `clock`.
    pub seconds: f64,
    /// The clock `seconds` and the plan's restart delays count on.
    #[serde(default)]
    pub clock: Clock,
    /// Wall-clock time, ms since the Unix epoch (distributed runs; 0 in
    /// process): to line the event up with the roles' logs.
    #[serde(default)]
    pub unix_ms: u64,
}

/// A fault plan being carried out: which kill is due, which restart is
/// due, and the events that happened. Both `swarm run` modes drive it (the
/// distributed launcher with the wall clock and real signals, the
/// in-process engine with simulated time and its sessions); the rules of
/// when a kill strikes and when its target comes back are here once.
#[derive(Clone, Debug)]
pub struct FaultSchedule {
    kills: std::collections::VecDeque<Kill>,
    /// Restarts due, at seconds on `clock`.
    restarts: Vec<(f64, Target)>,
    events: Vec<FaultEvent>,
    clock: Clock,
}

/// Where a run is when a fault happens (for its event).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct When {
    /// Seconds on the schedule's clock.
    pub seconds: f64,
    pub iteration: u32,
    pub round: u64,
    pub unix_ms: u64,
}

impl FaultSchedule {
    pub fn new(plan: &FaultPlan, clock: Clock) -> Self {
        Self { kills: plan.kills.iter().copied().collect(), restarts: Vec::new(), events: Vec::new(), clock }
    }

    /// The next kill due once the swarm reached `iteration`, skipping those
    /// whose target is already dead (`alive` says which are not).
    pub fn next_kill(&mut self, iteration: u32, alive: impl Fn(Target) -> bool) -> Option<Kill> {
        while self.kills.front().is_some_and(|k| k.iteration <= iteration) {
            let k = self.kills.pop_front().expect("checked");
            if alive(k.target) {
                return Some(k);
            }
        }
        None
    }

    /// `kill` was carried out (killed, or hung): records it, and schedules
    /// the restart it asks for.
    pub fn struck(&mut self, kill: &Kill, when: When) {
        let what = if kill.hang { FaultKind::Hung } else { FaultKind::Killed };
        self.record(kill.target, what, when);
        if let (false, Some(after)) = (kill.hang, kill.restart_after) {
            self.restarts.push((when.seconds + after, kill.target));
        }
    }

    /// The restarts due at `seconds`, earliest first.
    pub fn due_restarts(&mut self, seconds: f64) -> Vec<Target> {
        self.restarts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let due = self.restarts.iter().take_while(|(at, _)| *at <= seconds).count();
        self.restarts.drain(..due).map(|(_, t)| t).collect()
    }

    /// `target` was started again; an agent from a checkpoint holding
    /// `checkpoint_iterations` iterations (`None`: it started fresh).
    pub fn restarted(&mut self, target: Target, checkpoint_iterations: Option<u32>, when: When) {
        self.record(target, FaultKind::Restarted { checkpoint_iterations }, when);
    }

    /// Whether a restart is still to come.
    pub fn restarts_pending(&self) -> bool {
        !self.restarts.is_empty()
    }

    /// Whether any kill is still to come.
    pub fn kills_pending(&self) -> bool {
        !self.kills.is_empty()
    }

    fn record(&mut self, target: Target, what: FaultKind, when: When) {
        self.events.push(FaultEvent {
            target,
            what,
            iteration: when.iteration,
            round: when.round,
            seconds: when.seconds,
            clock: self.clock,
            unix_ms: when.unix_ms,
        });
    }

    /// What happened, in order.
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    pub fn into_events(self) -> Vec<FaultEvent> {
        self.events
    }
}

/// Now, ms since the Unix epoch.
pub fn unix_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// SIGKILLed (in process: dropped mid-round).
    Killed,
    /// SIGSTOPped: hung, silent, still connected until its lease expires.
    Hung,
    /// Started again; for an agent, the iterations its checkpoint held
    /// (`None`: there was none, it started fresh).
    Restarted { checkpoint_iterations: Option<u32> },
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(kills: &[&str]) -> FaultOptions {
        FaultOptions { kills: kills.iter().map(|s| s.to_string()).collect(), ..Default::default() }
    }

    #[test]
    fn kills_parse_and_bad_ones_name_the_value() {
        let plan = FaultPlan::build(&options(&["2@10", "arena@3"]), 1, 4, 50).unwrap();
        assert_eq!(plan.kills[0], Kill { target: Target::Arena, iteration: 3, restart_after: None, hang: false });
        assert_eq!(plan.kills[1].target, Target::Robot(2));
        assert!(plan.kills_arena());
        let err = FaultPlan::build(&options(&["two@1"]), 1, 4, 50).unwrap_err();
        assert_eq!(err.to_string(), "kill 'two@1' is not ROBOT@ITERATION or arena@ITERATION");
        assert!(matches!(FaultPlan::build(&options(&["4@1"]), 1, 4, 50), Err(FaultError::UnknownRobot { .. })));
        assert!(matches!(FaultPlan::build(&options(&["1@50"]), 1, 4, 50), Err(FaultError::TooLate { .. })));
    }

    #[test]
    fn random_kills_are_seeded_distinct_and_leave_a_survivor() {
        let o = FaultOptions { kill_random: Some(3), restart_after: Some(2.0), ..Default::default() };
        let a = FaultPlan::build(&o, 7, 4, 20).unwrap();
        assert_eq!(a, FaultPlan::build(&o, 7, 4, 20).unwrap());
        let mut robots: Vec<Target> = a.kills.iter().map(|k| k.target).collect();
        robots.sort();
        robots.dedup();
        assert_eq!(robots.len(), 3);
        assert!(a.kills.iter().all(|k| (1..20).contains(&k.iteration) && k.restart_after == Some(2.0)));
        assert!(matches!(
            FaultPlan::build(&FaultOptions { kill_random: Some(4), ..Default::default() }, 7, 4, 20),
            Err(FaultError::TooMany { .. })
        ));
    }

    #[test]
    fn chaos_kills_agents_and_the_arena_once_and_restarts_all() {
        let o = FaultOptions { chaos: true, ..Default::default() };
        let plan = FaultPlan::build(&o, 3, 4, 30).unwrap();
        assert_eq!(plan.kills.iter().filter(|k| k.target == Target::Arena).count(), 1);
        assert_eq!(plan.kills.len(), 5);
        assert!(plan.kills.iter().all(|k| k.restart_after.is_some()));
        assert!(plan.kills.windows(2).all(|w| w[0].iteration <= w[1].iteration));
        assert_ne!(plan, FaultPlan::build(&o, 4, 4, 30).unwrap());
    }
}
