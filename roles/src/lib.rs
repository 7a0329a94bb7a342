//! The role processes of a distributed run: thin drivers between the
//! sans-IO cores and Zenoh. [`arena`] drives an `arena::machine::ArenaMachine`,
//! [`agent`] an `agent::machine::AgentMachine` or `CoordinatorMachine`; they
//! hold no protocol decision of their own. They start as `swarm arena` /
//! `swarm agent` (what the launcher runs) or as the `arena` / `agent`
//! binaries.

pub mod agent;
pub mod arena;
