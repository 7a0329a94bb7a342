//! The learning core of a robot: controllers that map sensor readings to
//! wheel speeds, the optimisers that learn their parameters, the Q-learners
//! of chapter 8 (`qlearn`), the benchmark
//! functions and the agent's side of a learning run (`session`). These are
//! sans-IO: no sockets, no clocks, randomness only from seeded generators
//! passed in. The one exception is `store` (the agent's files: atomic
//! writes and checkpoints); the agent process that drives this core over
//! Zenoh is `roles::agent`.

pub mod controllers;
pub mod machine;
pub mod noisy_functions;
pub mod optim;
pub mod qlearn;
pub mod session;
pub mod store;
