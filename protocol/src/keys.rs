//! The key space: where each message is published.
//!
//! Every key of an experiment lives under one prefix, `swarm/<experiment>`,
//! so that two experiments on one Zenoh network never see each other's
//! messages. The full schema (who publishes what, when, with which QoS) is in
//! `docs/protocol.md`; this module is its executable form.
//!
//! | key (under the prefix)     | message            | from -> to                  |
//! |----------------------------|--------------------|-----------------------------|
//! | `arena/round/start`        | `RoundStart`       | arena -> agents             |
//! | `arena/round/end`          | `RoundEnd`         | arena -> agents, launcher   |
//! | `arena/run/end`            | `RunEnd`           | arena -> everyone           |
//! | `robot/<id>/reading`       | `SensorReading`    | arena -> agent `<id>`       |
//! | `robot/<id>/command`       | `WheelCommand`     | agent `<id>` -> arena       |
//! | `robot/<id>/ready`         | `Ready`            | agent `<id>` -> arena       |
//! | `robot/<id>/report`        | `RoundReport`      | agent `<id>` -> neighbours  |
//! | `coordinator/assign`       | `Assignment`       | coordinator -> agents       |
//! | `progress/<id>`            | `Progress`         | agents -> launcher          |
//! | `history/<id>`             | `AgentHistory`     | agents -> launcher          |
//! | `history/coordinator`      | `AgentHistory`     | coordinator -> launcher     |
//! | `control`                  | `Control`          | launcher -> everyone        |
//! | `arena/view/frame`         | `ViewFrame`        | arena -> viewers            |
//! | `arena/view/layout`        | `ArenaLayout`      | arena -> viewers            |
//! | `alive/arena`              | liveliness token   | arena                       |
//! | `alive/robot/<id>`         | liveliness token   | agent `<id>`                |
//! | `alive/coordinator`        | liveliness token   | coordinator                 |
//! | `alive/viewer/<n>`         | liveliness token   | a viewer (`swarm view`)     |

use crate::messages::RobotId;

/// Root of every key the project publishes.
pub const ROOT: &str = "swarm";

/// Why an experiment name cannot be used as a key prefix.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("experiment name is empty")]
    Empty,
    #[error("experiment name '{name}' contains '{bad}': use letters, digits, '-', '_' and '.'")]
    BadCharacter { name: String, bad: char },
}

/// The keys of one experiment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KeySpace {
    prefix: String,
}

impl KeySpace {
    /// Keys under `swarm/<experiment>`. The name must be a single key chunk
    /// without wildcards, so that no experiment's keys can match another's.
    pub fn new(experiment: &str) -> Result<Self, KeyError> {
        if experiment.is_empty() {
            return Err(KeyError::Empty);
        }
        if let Some(bad) = experiment.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))) {
            return Err(KeyError::BadCharacter { name: experiment.to_string(), bad });
        }
        Ok(Self { prefix: format!("{ROOT}/{experiment}") })
    }

    /// `swarm/<experiment>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Every key of the experiment (for watching with stock zenoh tools).
    pub fn all(&self) -> String {
        format!("{}/**", self.prefix)
    }

    pub fn round_start(&self) -> String {
        format!("{}/arena/round/start", self.prefix)
    }

    pub fn round_end(&self) -> String {
        format!("{}/arena/round/end", self.prefix)
    }

    pub fn run_end(&self) -> String {
        format!("{}/arena/run/end", self.prefix)
    }

    /// The view stream's frames (robots' true poses, for people).
    pub fn view_frame(&self) -> String {
        format!("{}/arena/view/frame", self.prefix)
    }

    /// The view stream's arena geometry.
    pub fn view_layout(&self) -> String {
        format!("{}/arena/view/layout", self.prefix)
    }

    pub fn history(&self, robot: RobotId) -> String {
        format!("{}/history/{robot}", self.prefix)
    }

    pub fn coordinator_history(&self) -> String {
        format!("{}/history/coordinator", self.prefix)
    }

    pub fn all_history(&self) -> String {
        format!("{}/history/*", self.prefix)
    }

    pub fn all_reports(&self) -> String {
        format!("{}/robot/*/report", self.prefix)
    }

    pub fn reading(&self, robot: RobotId) -> String {
        format!("{}/robot/{robot}/reading", self.prefix)
    }

    pub fn command(&self, robot: RobotId) -> String {
        format!("{}/robot/{robot}/command", self.prefix)
    }

    /// Every robot's command key (the arena subscribes once).
    pub fn all_commands(&self) -> String {
        format!("{}/robot/*/command", self.prefix)
    }

    pub fn ready(&self, robot: RobotId) -> String {
        format!("{}/robot/{robot}/ready", self.prefix)
    }

    pub fn all_ready(&self) -> String {
        format!("{}/robot/*/ready", self.prefix)
    }

    pub fn report(&self, robot: RobotId) -> String {
        format!("{}/robot/{robot}/report", self.prefix)
    }

    pub fn assign(&self) -> String {
        format!("{}/coordinator/assign", self.prefix)
    }

    pub fn progress(&self, robot: RobotId) -> String {
        format!("{}/progress/{robot}", self.prefix)
    }

    pub fn all_progress(&self) -> String {
        format!("{}/progress/*", self.prefix)
    }

    pub fn control(&self) -> String {
        format!("{}/control", self.prefix)
    }

    pub fn alive_arena(&self) -> String {
        format!("{}/alive/arena", self.prefix)
    }

    pub fn alive_robot(&self, robot: RobotId) -> String {
        format!("{}/alive/robot/{robot}", self.prefix)
    }

    /// Every robot's agent liveliness token (the arena and the agents watch
    /// them).
    pub fn all_alive_robots(&self) -> String {
        format!("{}/alive/robot/*", self.prefix)
    }

    pub fn alive_coordinator(&self) -> String {
        format!("{}/alive/coordinator", self.prefix)
    }

    /// A viewer's liveliness token (`n` tells viewers apart: a process id).
    pub fn alive_viewer(&self, n: u64) -> String {
        format!("{}/alive/viewer/{n}", self.prefix)
    }

    /// Every liveliness token of the experiment.
    pub fn all_alive(&self) -> String {
        format!("{}/alive/**", self.prefix)
    }

    /// Every arena's liveliness token on the network, whatever its
    /// experiment: what a viewer that hears nothing of its own lists.
    pub fn every_arena() -> String {
        format!("{ROOT}/*/alive/arena")
    }

    /// The experiment name in a key (`swarm/<experiment>/...`).
    pub fn experiment_of(key: &str) -> Option<&str> {
        key.strip_prefix(ROOT)?.strip_prefix('/')?.split('/').next().filter(|s| !s.is_empty())
    }

    /// The robot id in a `robot/<id>/...` or `alive/robot/<id>` or
    /// `progress/<id>` key of this experiment; `None` for any other key.
    pub fn robot_of(&self, key: &str) -> Option<RobotId> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        let mut parts = rest.split('/');
        let id = match parts.next()? {
            "robot" | "progress" | "history" => parts.next()?,
            "alive" if parts.next()? == "robot" => parts.next()?,
            _ => return None,
        };
        id.parse().ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_checked() {
        assert_eq!(KeySpace::new(""), Err(KeyError::Empty));
        assert!(matches!(KeySpace::new("a/b"), Err(KeyError::BadCharacter { bad: '/', .. })));
        assert!(matches!(KeySpace::new("a*"), Err(KeyError::BadCharacter { bad: '*', .. })));
        assert!(KeySpace::new("table-11.3_ocbad").is_ok());
    }

    #[test]
    fn robot_ids_parse_back() {
        let k = KeySpace::new("exp").unwrap();
        assert_eq!(k.robot_of(&k.reading(3)), Some(3));
        assert_eq!(k.robot_of(&k.command(12)), Some(12));
        assert_eq!(k.robot_of(&k.alive_robot(7)), Some(7));
        assert_eq!(k.robot_of(&k.progress(2)), Some(2));
        assert_eq!(k.robot_of(&k.alive_arena()), None);
        let other = KeySpace::new("exp2").unwrap();
        assert_eq!(k.robot_of(&other.reading(3)), None);
    }

    /// Each one-chunk wildcard (`*`) stands for exactly the keys it is
    /// meant to match: a chunk for the chunk.
    #[test]
    fn wildcards_match_their_keys() {
        let k = KeySpace::new("exp").unwrap();
        let matches = |pattern: &str, key: &str| {
            let (p, q): (Vec<&str>, Vec<&str>) = (pattern.split('/').collect(), key.split('/').collect());
            p.len() == q.len() && p.iter().zip(&q).all(|(a, b)| *a == "*" || a == b)
        };
        for r in [0, 3, 15] {
            assert!(matches(&k.all_alive_robots(), &k.alive_robot(r)));
            assert!(matches(&k.all_history(), &k.history(r)));
            assert!(matches(&k.all_commands(), &k.command(r)));
            assert!(matches(&k.all_ready(), &k.ready(r)));
            assert!(matches(&k.all_reports(), &k.report(r)));
            assert!(matches(&k.all_progress(), &k.progress(r)));
            assert!(!matches(&k.all_alive_robots(), &k.alive_arena()));
        }
        assert!(matches(&k.all_history(), &k.coordinator_history()));
        assert!(!matches(&k.all_alive_robots(), &k.alive_coordinator()));
    }

    #[test]
    fn prefixes_do_not_overlap() {
        let a = KeySpace::new("exp").unwrap();
        let b = KeySpace::new("exp2").unwrap();
        assert!(!b.reading(1).starts_with(&format!("{}/", a.prefix())));
    }

    #[test]
    fn experiment_names_parse_back_from_keys() {
        let k = KeySpace::new("table-11.3").unwrap();
        assert_eq!(KeySpace::experiment_of(&k.alive_arena()), Some("table-11.3"));
        assert_eq!(KeySpace::experiment_of("other/x"), None);
        assert_eq!(k.robot_of(&k.alive_viewer(4)), None);
        assert_eq!(k.robot_of(&k.view_frame()), None);
    }
}
