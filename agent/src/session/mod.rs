//! The sans-IO core of a learning run on the agents' side: what one robot's
//! agent does in each evaluation round ([`AgentSession`]), and the
//! coordinator of the centralised algorithms ([`Coordinator`]).
//!
//! The agent's state machine (`crate::machine`) drives them, one message
//! at a time, in the order of the round protocol (`docs/protocol.md`):
//!
//! 1. [`AgentSession::prepare`] chooses what the robot runs in the round
//!    (for a follower of a coordinator, after [`AgentSession::assign`]) and
//!    builds its `Ready`;
//! 2. [`AgentSession::apply_ring_changes`] and, taking part,
//!    [`AgentSession::begin_round`] on the arena's `RoundStart`;
//! 3. [`AgentSession::command`] for every `SensorReading`;
//! 4. [`AgentSession::finish`] on the arena's `RoundEnd`, which gives the
//!    agent's `RoundReport`;
//! 5. [`AgentSession::receive`] for the reports of the agents that host ring
//!    neighbours of this agent's particles ([`AgentSession::neighbour_robots`]).
//!
//! Nothing here reads a clock or the network, so the same messages give the
//! same decisions wherever the machine runs.
//!
//! # Modules
//! `config` (the `[learning]` section, [`LearningConfig`], and
//! [`SessionError`]), `agent` ([`AgentSession`] and what it runs),
//! `coordinator` ([`Coordinator`]), `history` (the swarm's history from
//! what the learners hand over: [`swarm_history`],
//! [`swarm_history_with_dead`]), `repeats` (section 9.1.1's four-fold
//! evaluation: a sample is the mean of `repeats-per-sample` rounds), `resume`
//! (the resume point an agent leaves when it gives up on the arena).

mod agent;
mod config;
mod coordinator;
mod history;
mod repeats;
mod resume;

pub use agent::{AgentSession, FillerEvaluation, Job};
pub use config::{Hosting, LearningConfig, SessionError, Team};
pub use coordinator::Coordinator;
pub use history::{global_curve, q_history, q_robot_rewards, swarm_history, swarm_history_with_dead};
