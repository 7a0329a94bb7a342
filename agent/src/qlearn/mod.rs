//! Q-learning, the other evaluative learner of chapter 8 (section 8.2.2):
//! each robot refines one policy on board, step by step, with no
//! communication between robots ("When there are 4 robots learning at the
//! same time, there is no direct communication to assist in solving the
//! problem").
//!
//! Two learners, chosen by `[learning] learner` (PSO stays the default):
//!
//! * [`QTable`] (`"q-table"`, table 8.2): the nine IR readings thresholded
//!   at 0.5 make the state, the 5 x 5 wheel speed levels
//!   `{+-v_max, +-v_max/2, 0}` the actions. That is 2^9 = 512 states; the
//!   thesis' "9^2 possible states" is a typo (nine binary sensors give 2^9
//!   patterns, and 81 could not hold them).
//! * [`QNetwork`] (`"q-network"`, table 8.3, figure 8.2): the nine
//!   continuous readings feed 18 sigmoid hidden units and 9 sigmoid outputs,
//!   the Q-values of the 3 x 3 actions `{+-v_max, 0}`, trained by
//!   backpropagation every step on the selected action only.
//!
//! Both update with equation 8.5 ([`q_target`]) and choose with the Softmax
//! of equation 8.6 ([`softmax`], [`select`]); the learning rate and the
//! temperature decay per control step ([`Decay`]). The reward of a step is
//! the per-step value of equation 8.1 (`fitness::ObstacleAvoidance::reward`).
//!
//! This is a sans-IO core like the optimisers: [`QLearner`] holds the
//! Q-function and its counters, [`Episode`] runs one evaluation span of it
//! on readings given one at a time, randomness comes from the generator
//! passed in (`protocol::rng_for(seed, Stream::QLearning, robot, episode)`).
//!
//! # Decisions where the thesis is silent
//!
//! * **What an episode is.** Learning is continual; an episode is one
//!   evaluation span (t_e, one round), after which the robots are re-placed
//!   as for PSO. The transition across a re-placement is not learnt from
//!   (the next state belongs to another world), so the last action of an
//!   episode gets no update. Only completed episodes count: a round the
//!   arena cut short for this robot leaves the learner as it was at the
//!   round's start ([`Episode`] works on a copy), as a PSO evaluation cut
//!   short is never counted. The step count `k` of the schedules counts the
//!   actions taken in completed episodes.
//! * **The schedules' step.** "alpha_{k+1} = alpha_k / 1.0001" is per control
//!   step (32 ms) by default (`decay-per = "step"`, [`DecayUnit`]): section
//!   8.2.2 updates "in every step of the simulation", and only so does the
//!   q-network's temperature (20 / 1.000007^k) fall to 0.08 by 25000 s,
//!   where figure 8.7a converges. The q-table's temperature then reaches
//!   its floor after about 7500 steps (240 s, 12 episodes), long before
//!   figure 8.6a's convergence "at around 8000 seconds"; `decay-per =
//!   "episode"` and `"second"` are the other readings of `k` (tested in
//!   study `table-8.4-q-hypotheses`). The schedules are computed in closed
//!   form, `max(x0 / d^k, floor)`, so a resumed learner needs only its
//!   counters.
//! * **Initial values.** The table starts at 0 (every reward is >= 0); the
//!   network's weights are drawn uniformly in [-0.5, 0.5] (its outputs
//!   start near 0.5 for every action, no action favoured).
//! * **Reward scaling for the network.** A sigmoid output lies in (0, 1),
//!   but with rewards in [0, 1] and gamma = 0.5 the fixed point of equation
//!   8.5 lies in [0, 2]. By default (`network-scaling = "reward"`,
//!   [`NetworkScaling`]) the network learns `(1 - gamma) r` instead of `r`:
//!   its fixed point is `(1 - gamma) Q`, in [0, 1], and the greedy action,
//!   which is what is learnt, is the same. The Softmax (eq 8.6) then sees
//!   Q-value gaps `1 - gamma` times those of equation 8.5 with table 8.3's
//!   T; `"reward-and-temperature"` also multiplies T by `1 - gamma`, so
//!   that the choice probabilities are those of the unscaled Q-values, and
//!   `"none"` learns `r` as it is (the sigmoid cannot reach a Q-value above
//!   1). The table learns `r` as it is.
//! * **Backpropagation's step.** "The error signal used for the adjustment
//!   is the difference between the new and old Q-values": the error is
//!   `Q_new - Q_old = alpha (target - Q_old)`, which already carries the
//!   learning rate, so gradient descent on `(Q_new - Q_old)^2 / 2` takes a
//!   step of 1 (the thesis gives no second rate).
//! * **Ties.** The greedy policy takes the lowest action index among equal
//!   Q-values (a state never visited has all its table values at 0).

mod checkpoint;
mod network;
mod table;

use protocol::{IR_SENSORS, SensorReading, SimRng, WheelSpeeds};
use rand::Rng;
use serde::{Deserialize, Serialize};

pub use checkpoint::MAGIC as CHECKPOINT_MAGIC;
pub use network::{HIDDEN, NETWORK_PARAMS, QNetwork};
pub use table::{QTable, STATES, TABLE_PARAMS, binary_state};

use crate::controllers::discrete::SpeedLevels;

/// Which learner a run uses (`[learning] learner`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LearnerKind {
    /// The optimisers of `learning.optimizer` (PSO and its variants).
    #[default]
    Pso,
    /// Section 8.2.2's first approach, a Q-table (table 8.2).
    QTable,
    /// Section 8.2.2's second approach, a Q-network (table 8.3).
    QNetwork,
}

impl LearnerKind {
    pub fn name(self) -> &'static str {
        match self {
            LearnerKind::Pso => "pso",
            LearnerKind::QTable => "q-table",
            LearnerKind::QNetwork => "q-network",
        }
    }

    pub fn is_q(self) -> bool {
        self != LearnerKind::Pso
    }
}

/// A quantity that decays by a constant factor per step of its schedule
/// ([`DecayUnit`]) down to a floor (tables 8.2 and 8.3): `x_k =
/// max(initial / divisor^k, floor)`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Decay {
    pub initial: f64,
    pub divisor: f64,
    #[serde(default)]
    pub floor: f64,
}

impl Decay {
    /// The value after `k` steps.
    pub fn at(&self, k: u64) -> f64 {
        (self.initial / self.divisor.powf(k as f64)).max(self.floor)
    }

    fn validate(&self, field: &'static str) -> Result<(), QConfigError> {
        let bad = |value: f64, what: &'static str| QConfigError::Decay { field, what, value };
        if !(self.initial.is_finite() && self.initial > 0.0) {
            return Err(bad(self.initial, "initial must be positive and finite"));
        }
        if !(self.divisor.is_finite() && self.divisor >= 1.0) {
            return Err(bad(self.divisor, "divisor must be at least 1"));
        }
        if !(self.floor.is_finite() && self.floor >= 0.0) {
            return Err(bad(self.floor, "floor must be non-negative and finite"));
        }
        Ok(())
    }
}

/// What the `k` of tables 8.2 and 8.3's schedules ("alpha_{k+1} = alpha_k /
/// 1.0001", "T_{k+1} = T_k / 1.0008") counts (`[learning.q-learning]
/// decay-per`). The thesis does not name the unit; `alpha = 0 after episode
/// 1000` (table 8.3) counts episodes whatever this says.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DecayUnit {
    /// Control steps (32 ms), the actions taken: section 8.2.2's update "in
    /// every step of the simulation" (the default).
    #[default]
    Step,
    /// Completed learning episodes (20 s each): the divisions happen
    /// between episodes.
    Episode,
    /// Whole seconds of simulated learning: the unit of figures 8.6 and 8.7
    /// (the q-table's T reaches its floor of 0.05 after 7493 s, where
    /// figure 8.6a converges "at around 8000 seconds").
    Second,
}

impl DecayUnit {
    pub fn name(self) -> &'static str {
        match self {
            DecayUnit::Step => "step",
            DecayUnit::Episode => "episode",
            DecayUnit::Second => "second",
        }
    }
}

/// How the q-network's sigmoid outputs, in (0, 1), hold the Q-values of
/// equation 8.5, whose fixed point lies in [0, 1 / (1 - gamma)] for rewards
/// in [0, 1] (`[learning.q-learning] network-scaling`; the module
/// documentation says why). The thesis is silent: table 8.3 gives T for
/// its own Q-values.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NetworkScaling {
    /// The network learns `(1 - gamma) r`; the Softmax of equation 8.6 uses
    /// table 8.3's T on its outputs (the default).
    #[default]
    Reward,
    /// The network learns `(1 - gamma) r` and the Softmax uses `(1 - gamma)
    /// T`: the choice probabilities of equation 8.6 for the unscaled
    /// Q-values `output / (1 - gamma)` with table 8.3's T.
    RewardAndTemperature,
    /// The network learns `r` as it is: its outputs cannot reach a target
    /// above 1.
    None,
}

impl NetworkScaling {
    pub fn name(self) -> &'static str {
        match self {
            NetworkScaling::Reward => "reward",
            NetworkScaling::RewardAndTemperature => "reward-and-temperature",
            NetworkScaling::None => "none",
        }
    }
}

/// The `[learning.q-learning]` section: the length of a run and the
/// learner's parameters. Every field is optional; an unset one takes the
/// value of the learner's table (8.2 or 8.3, see [`QParams::of`]).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct QLearningConfig {
    /// The run's length in simulated seconds of learning per robot (the
    /// learner is done once its completed episodes add up to this), so
    /// that its curve lines up with PSO's. Default: the thesis' 1000
    /// episodes of 20 s for the q-table (20000 s), 1500 for the q-network
    /// (30000 s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<Decay>,
    /// Episodes after which alpha is 0 (the q-network's 1000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_zero_after: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<Decay>,
    /// What the schedules' `k` counts: `"step"` (the default), `"episode"`
    /// or `"second"` ([`DecayUnit`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decay_per: Option<DecayUnit>,
    /// The q-network only: `"reward"` (the default),
    /// `"reward-and-temperature"` or `"none"` ([`NetworkScaling`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network_scaling: Option<NetworkScaling>,
}

/// Why a Q-learning configuration is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QConfigError {
    #[error("q-learning.{field}: {what}, got {value}")]
    Decay { field: &'static str, what: &'static str, value: f64 },
    #[error("q-learning.gamma must be in [0, 1), got {0}")]
    Gamma(f64),
    #[error("q-learning.seconds must be positive and finite, got {0}")]
    Seconds(f64),
    #[error("q-learning.network-scaling is the q-network's, got \"{scaling}\" for learner {learner}")]
    NetworkScaling { scaling: &'static str, learner: &'static str },
}

/// A learner's parameters, resolved from [`QLearningConfig`] and its
/// table.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct QParams {
    pub kind: LearnerKind,
    pub seconds: f64,
    pub alpha: Decay,
    pub alpha_zero_after: Option<u64>,
    pub gamma: f64,
    pub temperature: Decay,
    pub decay_per: DecayUnit,
    pub network_scaling: NetworkScaling,
}

impl QParams {
    /// Table 8.2: alpha from 1 divided by 1.0001 per step down to 0.3,
    /// gamma = 0.5, T from 20 divided by 1.0008 per step down to 0.05;
    /// "each robot performs 1000 learning episodes of 20 s".
    pub const TABLE_8_2: QParams = QParams {
        kind: LearnerKind::QTable,
        seconds: 20_000.0,
        alpha: Decay { initial: 1.0, divisor: 1.0001, floor: 0.3 },
        alpha_zero_after: None,
        gamma: 0.5,
        temperature: Decay { initial: 20.0, divisor: 1.0008, floor: 0.05 },
        decay_per: DecayUnit::Step,
        network_scaling: NetworkScaling::Reward,
    };

    /// Table 8.3: alpha from 1 divided by 1.000001 per step, 0 after
    /// episode 1000; gamma = 0.5; T from 20 divided by 1.000007 per step (no
    /// floor given); "1500 episodes of 20 s".
    pub const TABLE_8_3: QParams = QParams {
        kind: LearnerKind::QNetwork,
        seconds: 30_000.0,
        alpha: Decay { initial: 1.0, divisor: 1.000001, floor: 0.0 },
        alpha_zero_after: Some(1000),
        gamma: 0.5,
        temperature: Decay { initial: 20.0, divisor: 1.000007, floor: 0.0 },
        decay_per: DecayUnit::Step,
        network_scaling: NetworkScaling::Reward,
    };

    /// The parameters of `kind` (a Q-learner) with `config`'s overrides.
    pub fn of(kind: LearnerKind, config: &QLearningConfig) -> Result<Self, QConfigError> {
        let base = match kind {
            LearnerKind::QNetwork => Self::TABLE_8_3,
            _ => Self::TABLE_8_2,
        };
        let p = QParams {
            kind,
            seconds: config.seconds.unwrap_or(base.seconds),
            alpha: config.alpha.unwrap_or(base.alpha),
            alpha_zero_after: config.alpha_zero_after.or(base.alpha_zero_after),
            gamma: config.gamma.unwrap_or(base.gamma),
            temperature: config.temperature.unwrap_or(base.temperature),
            decay_per: config.decay_per.unwrap_or(base.decay_per),
            network_scaling: config.network_scaling.unwrap_or(base.network_scaling),
        };
        if let (Some(scaling), false) = (config.network_scaling, kind == LearnerKind::QNetwork) {
            return Err(QConfigError::NetworkScaling { scaling: scaling.name(), learner: kind.name() });
        }
        p.alpha.validate("alpha")?;
        p.temperature.validate("temperature")?;
        if !(p.gamma.is_finite() && (0.0..1.0).contains(&p.gamma)) {
            return Err(QConfigError::Gamma(p.gamma));
        }
        if !(p.seconds.is_finite() && p.seconds > 0.0) {
            return Err(QConfigError::Seconds(p.seconds));
        }
        Ok(p)
    }

    /// The episodes (of `episodes` learnt) whose mean reward is the
    /// thesis' final performance of a Q-learner (section 8.2.2): "the
    /// average of the rewards during the last 200 episodes" of the
    /// q-table's 1000, and for the q-network "the evaluation phase goes from
    /// episode 1000 to 1500", the episodes after alpha is 0. So: from
    /// `alpha_zero_after` when the run goes past it, else the last fifth
    /// (200 of 1000, and in proportion for a shorter or longer run); never
    /// empty when something was learnt.
    pub fn evaluation_episodes(&self, episodes: usize) -> std::ops::Range<usize> {
        let start = match self.alpha_zero_after {
            Some(n) if (n as usize) < episodes => n as usize,
            _ => episodes - episodes / 5,
        };
        start.min(episodes.saturating_sub(1))..episodes
    }

    /// The schedules' `k` ([`DecayUnit`]) after `steps` actions in
    /// `episodes` completed episodes and `seconds` of simulated learning.
    pub fn schedule_k(&self, steps: u64, episodes: u64, seconds: f64) -> u64 {
        match self.decay_per {
            DecayUnit::Step => steps,
            DecayUnit::Episode => episodes,
            // Whole seconds; the margin keeps a sum of 0.032 s steps that
            // should be 20 at 20, not 19.
            DecayUnit::Second => (seconds + 1e-6).floor().max(0.0) as u64,
        }
    }

    /// The learning rate at schedule step `k` of episode `episode` (from 0).
    pub fn alpha_at(&self, k: u64, episode: u64) -> f64 {
        match self.alpha_zero_after {
            Some(n) if episode >= n => 0.0,
            _ => self.alpha.at(k),
        }
    }

    /// The temperature of equation 8.6 at schedule step `k` for this
    /// learner's Q-values: table 8.2's or 8.3's T, times `1 - gamma` for a
    /// network that learns scaled rewards with
    /// [`NetworkScaling::RewardAndTemperature`].
    pub fn temperature_at(&self, k: u64) -> f64 {
        let t = self.temperature.at(k);
        match (self.kind, self.network_scaling) {
            (LearnerKind::QNetwork, NetworkScaling::RewardAndTemperature) => t * (1.0 - self.gamma),
            _ => t,
        }
    }

    /// The reward this learner's Q-function learns for a step's reward `r`
    /// (equation 8.1): `r` for the table, `(1 - gamma) r` for the network
    /// unless its scaling is [`NetworkScaling::None`] (the module
    /// documentation says why).
    pub fn learnt_reward(&self, r: f64) -> f64 {
        match (self.kind, self.network_scaling) {
            (LearnerKind::QNetwork, NetworkScaling::Reward | NetworkScaling::RewardAndTemperature) => {
                (1.0 - self.gamma) * r
            }
            _ => r,
        }
    }
}

/// Equation 8.5: `Q(s, a) := (1 - alpha) Q(s, a) + alpha [r + gamma max_a'
/// Q(s', a')]`, the new value of the selected pair.
pub fn q_target(old: f64, alpha: f64, reward: f64, gamma: f64, next_max: f64) -> f64 {
    (1.0 - alpha) * old + alpha * (reward + gamma * next_max)
}

/// Equation 8.6: `p(s, a) = e^{Q(s,a)/T} / sum_a' e^{Q(s,a')/T}`, computed
/// with the largest Q-value subtracted (the same probabilities without
/// overflow at small T). A temperature that is not positive gives the
/// greedy choice probability 1.
pub fn softmax(q: &[f64], temperature: f64) -> Vec<f64> {
    let weights = softmax_weights(q, temperature);
    let sum: f64 = weights.iter().sum();
    weights.iter().map(|w| w / sum).collect()
}

fn softmax_weights(q: &[f64], temperature: f64) -> Vec<f64> {
    let best = greedy(q);
    if temperature.is_nan() || temperature <= 0.0 {
        return (0..q.len()).map(|i| if i == best { 1.0 } else { 0.0 }).collect();
    }
    let max = q[best];
    q.iter().map(|&v| ((v - max) / temperature).exp()).collect()
}

/// An action drawn with the probabilities of equation 8.6: one uniform draw
/// from `rng`, the first action whose cumulative weight exceeds it.
pub fn select(q: &[f64], temperature: f64, rng: &mut SimRng) -> usize {
    let weights = softmax_weights(q, temperature);
    let sum: f64 = weights.iter().sum();
    let u: f64 = rng.random::<f64>() * sum;
    let mut cumulative = 0.0;
    for (i, w) in weights.iter().enumerate() {
        cumulative += w;
        if u < cumulative {
            return i;
        }
    }
    // Rounding left u at the very top: the last action with any weight.
    weights.iter().rposition(|&w| w > 0.0).unwrap_or(0)
}

/// The greedy action: the largest Q-value, the lowest index among equals
/// (NaN never wins).
pub fn greedy(q: &[f64]) -> usize {
    let mut best = 0;
    for (i, &v) in q.iter().enumerate() {
        if v > q[best] || (q[best].is_nan() && !v.is_nan()) {
            best = i;
        }
    }
    best
}

/// The wheel speeds of action `action` out of `levels`^2: the left wheel's
/// level is `action / n`, the right wheel's `action % n` (n levels, lowest
/// first).
pub fn action_speeds(levels: SpeedLevels, action: usize) -> WheelSpeeds {
    let values = levels.values();
    let n = values.len();
    WheelSpeeds::new(values[(action / n) % n], values[action % n])
}

/// A Q-function: a table over binary states or a network over continuous
/// readings.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub enum QFunction {
    Table(QTable),
    Network(QNetwork),
}

/// What a Q-function sees of a reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum State {
    Binary(usize),
    Continuous([f64; IR_SENSORS]),
}

impl QFunction {
    pub fn state(&self, reading: &SensorReading) -> State {
        match self {
            QFunction::Table(_) => State::Binary(binary_state(&reading.ir)),
            QFunction::Network(_) => State::Continuous(reading.ir),
        }
    }

    /// The Q-values of every action in `state`.
    pub fn values(&self, state: &State) -> Vec<f64> {
        match (self, state) {
            (QFunction::Table(t), State::Binary(s)) => t.values(*s).to_vec(),
            (QFunction::Network(n), State::Continuous(x)) => n.forward(x).to_vec(),
            _ => unreachable!("a state comes from its own Q-function"),
        }
    }

    /// Equation 8.5 for the pair (`state`, `action`) given `reward` (as
    /// the Q-function learns it, [`QParams::learnt_reward`]) and the next
    /// state's largest Q-value (for the network, one backpropagation step
    /// on the error, see the module documentation).
    pub fn update(&mut self, state: &State, action: usize, reward: f64, next_max: f64, alpha: f64, gamma: f64) {
        match (self, state) {
            (QFunction::Table(t), State::Binary(s)) => t.update(*s, action, reward, next_max, alpha, gamma),
            (QFunction::Network(n), State::Continuous(x)) => {
                let old = n.forward(x)[action];
                let new = q_target(old, alpha, reward, gamma, next_max);
                n.train(x, action, new);
            }
            _ => unreachable!("a state comes from its own Q-function"),
        }
    }

    pub fn levels(&self) -> SpeedLevels {
        match self {
            QFunction::Table(_) => SpeedLevels::Five,
            QFunction::Network(_) => SpeedLevels::Three,
        }
    }

    /// The parameters of the greedy policy: the table, or the weights.
    pub fn params(&self) -> Vec<f64> {
        match self {
            QFunction::Table(t) => t.params().to_vec(),
            QFunction::Network(n) => n.params().to_vec(),
        }
    }
}

/// One robot's Q-learner between episodes: its Q-function, its counters and
/// the mean reward of each completed episode (its learning curve). This is
/// what its checkpoint holds.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct QLearner {
    pub params: QParams,
    pub q: QFunction,
    /// Actions taken in completed episodes: the `k` of the schedules.
    pub steps: u64,
    /// Simulated seconds of the completed episodes.
    pub seconds: f64,
    /// The mean reward (the experiment's metric, equation 8.1) of every
    /// completed episode.
    pub rewards: Vec<f64>,
}

impl QLearner {
    /// A learner that has learnt nothing: a table of zeros, or a network
    /// with weights drawn from `init` (see the module documentation).
    pub fn new(params: QParams, init: &mut SimRng) -> Self {
        let q = match params.kind {
            LearnerKind::QNetwork => QFunction::Network(QNetwork::random(init)),
            _ => QFunction::Table(QTable::zeros()),
        };
        Self { params, q, steps: 0, seconds: 0.0, rewards: Vec::new() }
    }

    /// Completed episodes.
    pub fn episodes(&self) -> u64 {
        self.rewards.len() as u64
    }

    /// Whether the run's learning time is used up.
    pub fn done(&self) -> bool {
        // Tolerance for the sum of per-episode seconds (625 x 0.032 s is
        // not exactly 20 in binary).
        self.seconds >= self.params.seconds - 1e-6
    }

    /// One episode of learning from this state, on a copy ([`Episode::end`]
    /// gives the learner after it). `rng` draws its action choices;
    /// `step_seconds` is the control step (for `decay-per = "second"`).
    pub fn episode(&self, rng: SimRng, step_seconds: f64) -> Episode {
        Episode { learner: self.clone(), rng, previous: None, steps: 0, step_seconds }
    }
}

/// One episode of a [`QLearner`] in progress: the learner updated step by
/// step, the previous state and action (waiting for their reward).
#[derive(Clone, Debug)]
pub struct Episode {
    learner: QLearner,
    rng: SimRng,
    previous: Option<(State, usize)>,
    steps: u64,
    step_seconds: f64,
}

impl Episode {
    /// One control step: `reward` is the reward of the previous action
    /// (equation 8.1 for the step that just ended, `None` at the first
    /// step), `reading` the state it led to. Updates the previous pair
    /// (equation 8.5), then draws this step's action (equation 8.6) and
    /// returns its wheel speeds.
    pub fn step(&mut self, reading: &SensorReading, reward: Option<f64>) -> WheelSpeeds {
        let learner = &mut self.learner;
        let episode = learner.episodes();
        let seconds = learner.seconds + self.steps as f64 * self.step_seconds;
        let k = learner.params.schedule_k(learner.steps + self.steps, episode, seconds);
        let state = learner.q.state(reading);
        if let (Some((s, a)), Some(r)) = (self.previous.take(), reward) {
            let next = learner.q.values(&state);
            let next_max = next[greedy(&next)];
            let alpha = learner.params.alpha_at(k, episode);
            learner.q.update(&s, a, learner.params.learnt_reward(r), next_max, alpha, learner.params.gamma);
        }
        let values = learner.q.values(&state);
        let action = select(&values, learner.params.temperature_at(k), &mut self.rng);
        self.previous = Some((state, action));
        self.steps += 1;
        action_speeds(learner.q.levels(), action)
    }

    /// The learner after this episode, completed: `reward` is its mean
    /// reward (for the curve), `seconds` its simulated length.
    pub fn end(self, reward: f64, seconds: f64) -> QLearner {
        let mut learner = self.learner;
        learner.steps += self.steps;
        learner.seconds += seconds;
        learner.rewards.push(reward);
        learner
    }

    /// The learner as it is now (for inspection).
    pub fn learner(&self) -> &QLearner {
        &self.learner
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Stream, rng_for};

    #[test]
    fn schedules_of_tables_8_2_and_8_3() {
        let t = QParams::TABLE_8_2;
        // Closed form equals repeated division (to rounding) until the floor.
        let (mut alpha, mut temp) = (1.0f64, 20.0f64);
        for k in 0..20_000u64 {
            assert!((t.alpha.at(k) - alpha.max(0.3)).abs() < 1e-9 * alpha.max(0.3), "alpha at {k}");
            assert!((t.temperature.at(k) - temp.max(0.05)).abs() < 1e-9 * temp.max(0.05), "T at {k}");
            alpha /= 1.0001;
            temp /= 1.0008;
        }
        assert_eq!(t.alpha.at(0), 1.0);
        assert_eq!(t.temperature.at(0), 20.0);
        assert!((t.alpha.at(1) - 1.0 / 1.0001).abs() < 1e-15);
        // The floors: alpha reaches 0.3 after ln(1/0.3)/ln(1.0001) = 12040.3
        // steps, T reaches 0.05 after ln(400)/ln(1.0008) = 7492.5 steps.
        assert!(t.alpha.at(12_040) > 0.3 && t.alpha.at(12_041) == 0.3);
        assert!(t.temperature.at(7_492) > 0.05 && t.temperature.at(7_493) == 0.05);
        assert_eq!(t.alpha.at(u64::MAX), 0.3);
        let n = QParams::TABLE_8_3;
        // alpha = 1 / 1.000001^k until episode 1000, then 0.
        assert!((n.alpha_at(625_000, 999) - (-625_000.0 * 1.000001f64.ln()).exp()).abs() < 1e-12);
        assert_eq!(n.alpha_at(625_000, 1000), 0.0);
        assert_eq!(n.alpha_at(0, 1500), 0.0);
        // T = 20 / 1.000007^k: 20 / e^(781250 ln 1.000007) = 0.084 at 25000 s.
        assert!((n.temperature.at(781_250) - 0.0843).abs() < 1e-3, "{}", n.temperature.at(781_250));
        assert!(n.temperature.at(u64::MAX) >= 0.0);
    }

    #[test]
    fn the_final_performance_spans_the_thesis_evaluation_episodes() {
        // Section 8.2.2: the last 200 of the q-table's 1000 episodes; the
        // q-network's episodes 1000 to 1500 (alpha = 0).
        assert_eq!(QParams::TABLE_8_2.evaluation_episodes(1000), 800..1000);
        assert_eq!(QParams::TABLE_8_3.evaluation_episodes(1500), 1000..1500);
        // A shorter q-network run never reaches alpha = 0: its last fifth.
        assert_eq!(QParams::TABLE_8_3.evaluation_episodes(500), 400..500);
        assert_eq!(QParams::TABLE_8_2.evaluation_episodes(3), 2..3, "never empty");
        assert!(QParams::TABLE_8_2.evaluation_episodes(0).is_empty());
    }

    #[test]
    fn config_overrides_and_refusals() {
        let p = QParams::of(LearnerKind::QTable, &QLearningConfig::default()).unwrap();
        assert_eq!(p, QParams::TABLE_8_2);
        let p = QParams::of(LearnerKind::QNetwork, &QLearningConfig::default()).unwrap();
        assert_eq!(p, QParams::TABLE_8_3);
        let c = QLearningConfig { seconds: Some(400.0), gamma: Some(0.9), ..Default::default() };
        let p = QParams::of(LearnerKind::QTable, &c).unwrap();
        assert_eq!((p.seconds, p.gamma, p.alpha), (400.0, 0.9, QParams::TABLE_8_2.alpha));
        let bad = QLearningConfig { gamma: Some(1.0), ..Default::default() };
        assert_eq!(
            QParams::of(LearnerKind::QTable, &bad).unwrap_err().to_string(),
            "q-learning.gamma must be in [0, 1), got 1"
        );
        let bad = QLearningConfig {
            temperature: Some(Decay { initial: 1.0, divisor: 0.5, floor: 0.0 }),
            ..Default::default()
        };
        assert_eq!(
            QParams::of(LearnerKind::QTable, &bad).unwrap_err().to_string(),
            "q-learning.temperature: divisor must be at least 1, got 0.5"
        );
        let bad = QLearningConfig { seconds: Some(0.0), ..Default::default() };
        assert!(QParams::of(LearnerKind::QNetwork, &bad).is_err());
    }

    #[test]
    fn the_decay_unit_and_the_network_scaling_are_options() {
        // Read from the experiment's TOML, kebab-case; unset, the tables'.
        let c: QLearningConfig =
            toml::from_str("decay-per = \"episode\"\nnetwork-scaling = \"reward-and-temperature\"").unwrap();
        assert_eq!(c.decay_per, Some(DecayUnit::Episode));
        let p = QParams::of(LearnerKind::QNetwork, &c).unwrap();
        assert_eq!((p.decay_per, p.network_scaling), (DecayUnit::Episode, NetworkScaling::RewardAndTemperature));
        assert_eq!(QParams::TABLE_8_2.decay_per, DecayUnit::Step);
        assert_eq!(QParams::TABLE_8_3.network_scaling, NetworkScaling::Reward);
        let c: QLearningConfig = toml::from_str("decay-per = \"second\"").unwrap();
        assert_eq!(QParams::of(LearnerKind::QTable, &c).unwrap().decay_per, DecayUnit::Second);
        assert!(toml::from_str::<QLearningConfig>("decay-per = \"minute\"").is_err());
        assert!(toml::from_str::<QLearningConfig>("network-scaling = \"half\"").is_err());
        // The table has no network to scale: refused, naming field and value.
        let c = QLearningConfig { network_scaling: Some(NetworkScaling::None), ..Default::default() };
        assert_eq!(
            QParams::of(LearnerKind::QTable, &c).unwrap_err().to_string(),
            "q-learning.network-scaling is the q-network's, got \"none\" for learner q-table"
        );
    }

    #[test]
    fn the_schedule_counts_steps_episodes_or_seconds() {
        let with = |decay_per| QParams { decay_per, ..QParams::TABLE_8_2 };
        // 2 episodes of 625 steps (40 s) and 100 steps into the third.
        let (steps, episodes, seconds) = (1350, 2, 40.0 + 100.0 * 0.032);
        assert_eq!(with(DecayUnit::Step).schedule_k(steps, episodes, seconds), 1350);
        assert_eq!(with(DecayUnit::Episode).schedule_k(steps, episodes, seconds), 2);
        assert_eq!(with(DecayUnit::Second).schedule_k(steps, episodes, seconds), 43);
        // A sum of 0.032 s steps a hair below a whole second still counts it.
        let twenty: f64 = (0..625).map(|_| 0.032).sum();
        assert_eq!(with(DecayUnit::Second).schedule_k(625, 1, twenty), 20);
        // Per second, table 8.2's T reaches its floor at 7493 s (episode 375),
        // per episode it is still 20 / 1.0008^1000 = 8.99 after 1000 episodes.
        let p = with(DecayUnit::Second);
        assert!(p.temperature_at(p.schedule_k(0, 374, 7492.0)) > 0.05);
        assert_eq!(p.temperature_at(p.schedule_k(0, 375, 7493.0)), 0.05);
        let e = with(DecayUnit::Episode);
        assert!((e.temperature_at(e.schedule_k(625_000, 1000, 20_000.0)) - 8.99).abs() < 0.01);
    }

    #[test]
    fn an_episode_decays_by_its_unit() {
        // The first update of an episode uses alpha at the schedule's k: per
        // step k = 1 (one action taken), per episode or second k = 0 in the
        // first episode, so alpha = 1 and Q = r exactly.
        let clear = reading([0.0; IR_SENSORS]);
        let first_q = |decay_per, episodes: usize| {
            let params = QParams { decay_per, ..QParams::TABLE_8_2 };
            let mut learner = QLearner::new(params, &mut rng_for(1, Stream::QLearning, 0, u64::MAX));
            for _ in 0..episodes {
                learner = learner.episode(rng_for(1, Stream::QLearning, 0, 9), 0.032).end(0.0, 20.0);
            }
            let mut ep = learner.episode(rng_for(1, Stream::QLearning, 0, 0), 0.032);
            let s0 = ep.step(&clear, None);
            ep.step(&clear, Some(0.8));
            let QFunction::Table(t) = &ep.learner().q else { unreachable!() };
            let levels = SpeedLevels::Five.values();
            let i = |v: f64| levels.iter().position(|&l| l == v).unwrap();
            t.values(0)[i(s0.left) * 5 + i(s0.right)]
        };
        let a = QParams::TABLE_8_2.alpha;
        assert!((first_q(DecayUnit::Step, 0) - a.at(1) * 0.8).abs() < 1e-12);
        assert_eq!(first_q(DecayUnit::Episode, 0), 0.8);
        assert_eq!(first_q(DecayUnit::Second, 0), 0.8);
        // After 3 empty episodes of 20 s: k = 3 per episode, 60 per second.
        assert!((first_q(DecayUnit::Episode, 3) - a.at(3) * 0.8).abs() < 1e-12);
        assert!((first_q(DecayUnit::Second, 3) - a.at(60) * 0.8).abs() < 1e-12);
    }

    #[test]
    fn the_network_scaling_sets_the_learnt_reward_and_the_temperature() {
        let with = |network_scaling| QParams { network_scaling, ..QParams::TABLE_8_3 };
        let t = QParams::TABLE_8_3.temperature.at(1000);
        assert_eq!(with(NetworkScaling::Reward).learnt_reward(0.8), 0.4);
        assert_eq!(with(NetworkScaling::Reward).temperature_at(1000), t);
        assert_eq!(with(NetworkScaling::RewardAndTemperature).learnt_reward(0.8), 0.4);
        assert_eq!(with(NetworkScaling::RewardAndTemperature).temperature_at(1000), 0.5 * t);
        assert_eq!(with(NetworkScaling::None).learnt_reward(0.8), 0.8);
        assert_eq!(with(NetworkScaling::None).temperature_at(1000), t);
        // The table learns r with its own T whatever the (unused) field says.
        assert_eq!(QParams::TABLE_8_2.learnt_reward(0.8), 0.8);
        // Scaled outputs under the scaled T choose as the unscaled Q-values
        // of eq 8.5 under table 8.3's T; under the unscaled T they explore
        // more (the best action less likely).
        let q = [1.2, 0.6, 0.9];
        let unscaled = softmax(&q, 0.3);
        let half: Vec<f64> = q.iter().map(|v| 0.5 * v).collect();
        let scaled = softmax(&half, 0.5 * 0.3);
        for (a, b) in unscaled.iter().zip(&scaled) {
            assert!((a - b).abs() < 1e-12);
        }
        assert!(softmax(&half, 0.3)[0] < unscaled[0]);
        // One update of the network moves the selected output towards
        // (1 - alpha) Q + alpha (learnt reward + gamma max Q').
        let net = QLearner::new(QParams::TABLE_8_3, &mut rng_for(2, Stream::QLearning, 0, u64::MAX));
        let x = State::Continuous([0.0; IR_SENSORS]);
        let before = net.q.values(&x)[4];
        let moved = |reward: f64| {
            let mut q = net.q.clone();
            q.update(&x, 4, reward, 0.0, 0.5, 0.5);
            q.values(&x)[4] - before
        };
        // Target (1 - 0.5) before + 0.5 r: r = 0.8 pulls harder than r = 0.4.
        assert!(moved(0.8) > moved(0.4));
    }

    #[test]
    fn softmax_is_equation_8_6() {
        // T = 1, Q = (0, ln 2, ln 3): e^Q = (1, 2, 3), p = (1/6, 2/6, 3/6).
        let p = softmax(&[0.0, 2f64.ln(), 3f64.ln()], 1.0);
        for (got, want) in p.iter().zip([1.0 / 6.0, 2.0 / 6.0, 3.0 / 6.0]) {
            assert!((got - want).abs() < 1e-12, "{p:?}");
        }
        // T = 2 halves the exponents: Q = (0, 2 ln 2) gives (1, 2) / 3.
        let p = softmax(&[0.0, 2.0 * 2f64.ln()], 2.0);
        assert!((p[0] - 1.0 / 3.0).abs() < 1e-12 && (p[1] - 2.0 / 3.0).abs() < 1e-12, "{p:?}");
        // Large T: uniform; small T: greedy; no overflow at T = 1e-9.
        let p = softmax(&[0.1, 0.5, 0.3], 1e9);
        assert!(p.iter().all(|&x| (x - 1.0 / 3.0).abs() < 1e-9), "{p:?}");
        let p = softmax(&[0.1, 0.5, 0.3], 1e-9);
        assert_eq!(p, vec![0.0, 1.0, 0.0]);
        assert_eq!(softmax(&[0.1, 0.5, 0.3], 0.0), vec![0.0, 1.0, 0.0]);
        // Shifting every Q-value changes nothing.
        let a = softmax(&[0.2, 0.9, -0.4], 0.7);
        let b = softmax(&[100.2, 100.9, 99.6], 0.7);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-12);
        }
    }

    #[test]
    fn selection_follows_the_softmax_probabilities() {
        let q = [0.0, 2f64.ln(), 3f64.ln()];
        let mut rng = rng_for(3, Stream::QLearning, 0, 0);
        let n = 60_000;
        let mut counts = [0usize; 3];
        for _ in 0..n {
            counts[select(&q, 1.0, &mut rng)] += 1;
        }
        for (c, p) in counts.iter().zip([1.0 / 6.0, 2.0 / 6.0, 3.0 / 6.0]) {
            let sd = (p * (1.0 - p) / n as f64).sqrt();
            let f = *c as f64 / n as f64;
            assert!((f - p).abs() < 5.0 * sd, "{counts:?}");
        }
        // A zero temperature always picks the greedy action.
        assert!((0..100).all(|_| select(&q, 0.0, &mut rng) == 2));
    }

    #[test]
    fn greedy_takes_the_lowest_of_equals() {
        assert_eq!(greedy(&[0.0, 0.0, 0.0]), 0);
        assert_eq!(greedy(&[0.0, 0.3, 0.3]), 1);
        assert_eq!(greedy(&[f64::NAN, 0.1, 0.3]), 2);
    }

    #[test]
    fn actions_are_the_speed_levels_of_both_wheels() {
        // Five levels: 25 actions, left-major.
        assert_eq!(action_speeds(SpeedLevels::Five, 0), WheelSpeeds::new(-1.0, -1.0));
        assert_eq!(action_speeds(SpeedLevels::Five, 7), WheelSpeeds::new(-0.5, 0.0));
        assert_eq!(action_speeds(SpeedLevels::Five, 24), WheelSpeeds::new(1.0, 1.0));
        assert_eq!(action_speeds(SpeedLevels::Three, 5), WheelSpeeds::new(0.0, 1.0));
        assert_eq!(action_speeds(SpeedLevels::Three, 8), WheelSpeeds::new(1.0, 1.0));
        let all: std::collections::BTreeSet<(i32, i32)> = (0..25)
            .map(|a| action_speeds(SpeedLevels::Five, a))
            .map(|s| ((s.left * 2.0) as i32, (s.right * 2.0) as i32))
            .collect();
        assert_eq!(all.len(), 25);
    }

    fn reading(ir: [f64; IR_SENSORS]) -> SensorReading {
        SensorReading { ir, ..Default::default() }
    }

    #[test]
    fn an_episode_updates_the_previous_pair_and_counts_its_steps() {
        let params = QParams::TABLE_8_2;
        let learner = QLearner::new(params, &mut rng_for(1, Stream::QLearning, 0, u64::MAX));
        let mut ep = learner.episode(rng_for(1, Stream::QLearning, 0, 0), 0.032);
        let clear = reading([0.0; IR_SENSORS]);
        let s0 = ep.step(&clear, None);
        // The first step has nothing to update.
        assert_eq!(ep.learner().q, learner.q);
        let a0 = {
            let levels = SpeedLevels::Five.values();
            let i = |v: f64| levels.iter().position(|&l| l == v).unwrap();
            i(s0.left) * 5 + i(s0.right)
        };
        ep.step(&clear, Some(0.8));
        // State 0 (all clear) to state 0: Q = (1 - 1) 0 + 1 (0.8 + 0.5 0) at k = 1.
        let QFunction::Table(t) = &ep.learner().q else { unreachable!() };
        let alpha = params.alpha.at(1);
        assert!((t.values(0)[a0] - alpha * 0.8).abs() < 1e-12);
        let after = ep.end(0.4, 0.064);
        assert_eq!((after.steps, after.episodes(), after.rewards.clone()), (2, 1, vec![0.4]));
        assert!((after.seconds - 0.064).abs() < 1e-15);
        assert!(!after.done());
        // The original learner is untouched: an episode works on a copy.
        assert_eq!(learner.steps, 0);
    }
}
