//! Helpers for tests that span crates and processes.
