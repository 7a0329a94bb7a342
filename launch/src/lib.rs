//! The launcher's library: the distributed run's processes (`system`,
//! `transport`, `secure`), over the `engine`
//! (experiments, the in-process engine, outcomes, faults, evaluation, run
//! directories), `study` and `view` (the web viewer) crates, whose modules it re-exports under
//! their old paths for the `swarm` binary and the cross-process tests.

pub mod secure;
pub mod system;
pub mod transport;

/// Studies (the `study` crate).
pub use ::study;
/// `swarm view` (the `view` crate).
pub use ::view;
pub use engine::{
    Experiment, PRESETS, RunOutcome, evaluate, experiment, faults, finish, inprocess, outcome, run_in_process, rundir,
    shutdown, simulate, watch,
};
pub use study::{behaviour, benchmark, statistics};
