//! The learning core of a robot: controllers that map sensor readings to
//! wheel speeds, and (in later modules) the optimisers that learn their
//! parameters. Sans-IO: no sockets, no clocks, randomness only from seeded
//! generators passed in.

pub mod benchfn;
pub mod controllers;
pub mod node;
pub mod optim;
pub mod session;
pub mod store;
