//! Helpers for tests that span crates and processes.
//!
//! * [`process`]: the `swarm` executable (built once per test binary with the
//!   test's own profile) and child processes that can never hang a test:
//!   every wait has a deadline and a child is killed when its handle drops.
//! * [`runs`]: experiments written as TOML, `swarm run` in both modes, the
//!   files a run leaves and how to compare two runs.
//! * [`roles`]: the arena and agent processes started one by one with the
//!   network options in the test's hands, and a watcher that listens to an
//!   experiment's keys like the launcher does.
//!
//! Statistical claims about learning use `launch::statistics`' Mann-Whitney
//! U test, so that they do not hang on one lucky number.

pub mod process;
pub mod roles;
pub mod runs;

pub use process::{Proc, swarm, swarm_exe};
pub use runs::{Mode, RunResult, TempDir, swarm_run};
