//! A learning run without processes: experiments (TOML files and the
//! presets named after the thesis' tables, in `engine/presets/`), the
//! in-process engine over the arena's and the learners' machines
//! ([`inprocess`]), fault plans for both modes ([`faults`]), a run's
//! outcome from the learners' histories ([`outcome`]), the a posteriori
//! evaluation ([`evaluate`]), run directories ([`rundir`]), fixed
//! controllers in a world ([`simulate`]) and the request to stop
//! ([`shutdown`]). No network, no runtime: the distributed launcher, the
//! studies and the fuzz targets share it.

pub mod evaluate;
pub mod experiment;
pub mod faults;
pub mod finish;
pub mod inprocess;
pub mod observe;
pub mod outcome;
pub mod rundir;
pub mod shutdown;
pub mod simulate;
pub mod watch;

pub use experiment::{Experiment, PRESETS};
pub use inprocess::{RunOutcome, run as run_in_process};
