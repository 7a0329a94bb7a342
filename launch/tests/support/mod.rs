//! Helpers for the tests that run `swarm` processes. Each integration test
//! that needs them says `mod support;` (cargo compiles it into each).
//!
//! * [`process`]: the `swarm` executable cargo built for the tests, and child
//!   processes that can never hang a test: every wait has a deadline and a
//!   child is killed when its handle drops.
//! * [`runs`]: experiments written as TOML, `swarm run` in both modes, the
//!   files a run leaves and how to compare two runs.
//! * [`roles`]: the arena and agent processes started one by one with the
//!   network options in the test's hands, and a watcher that listens to an
//!   experiment's keys like the launcher does.
//!
//! Statistical claims about learning use `study::statistics`' Mann-Whitney
//! U test, so that they do not hang on one lucky number.
#![allow(dead_code)]

pub mod process;
pub mod roles;
pub mod runs;
