//! The launcher's library: experiments (TOML, presets), the in-process
//! engine, the a posteriori evaluation, run directories, fixed controllers
//! in a world (`simulate`) and what their trajectories show (`behaviour`),
//! the web viewer (`view`). The `swarm`
//! binary is a thin CLI over it; the cross-process tests use it too.

pub mod behaviour;
pub mod benchmark;
pub mod engine;
pub mod evaluate;
pub mod experiment;
pub mod faults;
pub mod outcome;
pub mod rundir;
pub mod secure;
pub mod shutdown;
pub mod simulate;
pub mod statistics;
pub mod study;
pub mod system;
pub mod transport;
pub mod view;

pub use engine::{RunOutcome, run as run_in_process};
pub use experiment::{Experiment, PRESETS};
