//! [`MetricKind`]: the names of the metrics and the one place a metric is
//! built from its name and a [`MetricConfig`].

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::flocking::{FlockingGlobal1, FlockingGlobal2, FlockingLocal1, FlockingLocal2};
use crate::obstacle::ObstacleAvoidance;
use crate::{GlobalMetric, LocalMetric, MetricConfig, MetricError};

/// A performance metric of the thesis, by the name configuration files use.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MetricKind {
    /// Equation 4.1 (section 4.1), local.
    #[serde(rename = "obstacle-avoidance")]
    ObstacleAvoidance,
    /// Equation 4.1 with the forward-only speed factor 6.1, local.
    #[serde(rename = "obstacle-avoidance-forward")]
    ObstacleAvoidanceForward,
    /// Equation 8.1, speed and proximity only, local.
    #[serde(rename = "two-factor")]
    TwoFactor,
    /// First flocking iteration, on-board (equations 9.4, 9.2, 9.5).
    #[serde(rename = "flocking-local-1")]
    FlockingLocal1,
    /// First flocking iteration, from true poses (equations 9.1-9.3).
    #[serde(rename = "flocking-global-1")]
    FlockingGlobal1,
    /// Second flocking iteration, on-board (equations 9.11, 9.10, fig 9.10).
    #[serde(rename = "flocking-local-2")]
    FlockingLocal2,
    /// Second flocking iteration, from true poses (equations 9.1, 9.10, fig
    /// 9.10).
    #[serde(rename = "flocking-global-2")]
    FlockingGlobal2,
}

/// Who can compute a metric.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// From one robot's own readings and commands ([`LocalMetric`]): the
    /// robot (agent) can evaluate itself.
    Local,
    /// From the true poses of all robots ([`GlobalMetric`]): only the arena
    /// (the thesis' simulator or overhead camera) can compute it.
    Global,
}

impl fmt::Display for Scope {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Scope::Local => "local",
            Scope::Global => "global",
        })
    }
}

impl MetricKind {
    /// Every kind, in the order of the thesis' chapters.
    pub const ALL: [MetricKind; 7] = [
        MetricKind::ObstacleAvoidance,
        MetricKind::ObstacleAvoidanceForward,
        MetricKind::TwoFactor,
        MetricKind::FlockingLocal1,
        MetricKind::FlockingGlobal1,
        MetricKind::FlockingLocal2,
        MetricKind::FlockingGlobal2,
    ];

    /// The name used in configuration files (the serde name).
    pub fn name(self) -> &'static str {
        match self {
            MetricKind::ObstacleAvoidance => "obstacle-avoidance",
            MetricKind::ObstacleAvoidanceForward => "obstacle-avoidance-forward",
            MetricKind::TwoFactor => "two-factor",
            MetricKind::FlockingLocal1 => "flocking-local-1",
            MetricKind::FlockingGlobal1 => "flocking-global-1",
            MetricKind::FlockingLocal2 => "flocking-local-2",
            MetricKind::FlockingGlobal2 => "flocking-global-2",
        }
    }

    /// Whether the metric is computed on board or by the arena.
    pub fn scope(self) -> Scope {
        match self {
            MetricKind::FlockingGlobal1 | MetricKind::FlockingGlobal2 => Scope::Global,
            _ => Scope::Local,
        }
    }

    /// The global metric of the same flocking iteration (a global metric is
    /// its own): what section 9.1.3 tests a heterogeneous team's solution
    /// with. `None` for the metrics that have no global form (obstacle
    /// avoidance).
    pub fn global_counterpart(self) -> Option<MetricKind> {
        match self {
            MetricKind::FlockingLocal1 | MetricKind::FlockingGlobal1 => Some(MetricKind::FlockingGlobal1),
            MetricKind::FlockingLocal2 | MetricKind::FlockingGlobal2 => Some(MetricKind::FlockingGlobal2),
            MetricKind::ObstacleAvoidance | MetricKind::ObstacleAvoidanceForward | MetricKind::TwoFactor => None,
        }
    }

    /// The global metric an arena measures every round
    /// (`RoundEnd::global_fitness`) for a run that learns with this one:
    /// itself when it is global; for a local one with a global form (the
    /// flocking metrics, [`global_counterpart`](Self::global_counterpart)),
    /// that form, so that heterogeneous learning is also seen with the
    /// global metric, as figures 9.3b and 9.11b show it; none for obstacle
    /// avoidance. Measuring it draws nothing random and changes no
    /// decision. The one rule both arenas (the process and the in-process
    /// engine) follow.
    pub fn build_arena_global(self, config: &MetricConfig) -> Result<Option<Box<dyn GlobalMetric>>, MetricError> {
        let global = match self.scope() {
            Scope::Global => Some(self),
            Scope::Local => self.global_counterpart(),
        };
        global.map(|g| g.build_global(config)).transpose()
    }

    /// Builds a local metric, empty. Fails if the configuration is invalid
    /// or the kind is global.
    pub fn build_local(self, config: &MetricConfig) -> Result<Box<dyn LocalMetric>, MetricError> {
        config.validate()?;
        if let Some(metric) = self.obstacle_avoidance(config) {
            return Ok(Box::new(metric));
        }
        Ok(match self {
            MetricKind::FlockingLocal1 => Box::new(FlockingLocal1::new(config)),
            MetricKind::FlockingLocal2 => Box::new(FlockingLocal2::new(config)),
            // The global flocking metrics (the obstacle-avoidance ones are built above).
            _ => return Err(MetricError::WrongScope { kind: self, scope: Scope::Global, wanted: Scope::Local }),
        })
    }

    /// The per-step reward of a Q-learner (section 8.2.2) for this metric:
    /// the obstacle-avoidance metrics have one
    /// ([`ObstacleAvoidance::reward`]), the flocking ones do not.
    pub fn step_reward(self, config: &MetricConfig) -> Result<Option<ObstacleAvoidance>, MetricError> {
        config.validate()?;
        Ok(self.obstacle_avoidance(config))
    }

    /// The obstacle-avoidance metric of this kind, empty, with the
    /// configuration's speeds and combination; `None` for the flocking ones.
    fn obstacle_avoidance(self, config: &MetricConfig) -> Option<ObstacleAvoidance> {
        let speeds = config.speed_source();
        let metric = match self {
            MetricKind::ObstacleAvoidance => ObstacleAvoidance::floreano_mondada(speeds),
            MetricKind::ObstacleAvoidanceForward => ObstacleAvoidance::forward_only(speeds),
            MetricKind::TwoFactor => ObstacleAvoidance::two_factor(speeds),
            _ => return None,
        };
        Some(metric.combined(config.combination))
    }

    /// Builds a global metric, empty. Fails if the configuration is invalid
    /// or the kind is local.
    pub fn build_global(self, config: &MetricConfig) -> Result<Box<dyn GlobalMetric>, MetricError> {
        config.validate()?;
        Ok(match self {
            MetricKind::FlockingGlobal1 => Box::new(FlockingGlobal1::new(config)),
            MetricKind::FlockingGlobal2 => Box::new(FlockingGlobal2::new(config)),
            _ => return Err(MetricError::WrongScope { kind: self, scope: Scope::Local, wanted: Scope::Global }),
        })
    }
}

impl fmt::Display for MetricKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for MetricKind {
    type Err = MetricError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        MetricKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| MetricError::UnknownKind {
            name: s.to_string(),
            valid: MetricKind::ALL.map(MetricKind::name).join(", "),
        })
    }
}
