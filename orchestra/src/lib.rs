//! The processes of a distributed run, and a run as the terminal sees it.
//!
//! `system` starts and supervises the role processes (`swarm arena`,
//! `swarm agent`, `swarm router`) of one run; `transport` is the Zenoh
//! link between them on one host; `secure` the credentials and access
//! control of a secured swarm, and `certs` what `swarm certs` writes of
//! them; `distributed` is `swarm run` as processes (the launcher: faults
//! with real signals, the run watched over Zenoh), `collect` its watching
//! half for roles someone else started, and `compose` the docker-compose
//! file of an experiment. `run` is what both modes of `swarm run` share:
//! the experiment chosen on the command line, the run directory, the
//! progress bar and the report of the results. `transport_bench` is
//! `swarm bench`, the measurement of the transport and of the distributed
//! loop against the in-process one.

pub mod certs;
pub mod collect;
pub mod compose;
pub mod distributed;
pub mod run;
pub mod secure;
pub mod system;
pub mod transport;
pub mod transport_bench;
