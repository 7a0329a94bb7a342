//! The simulated world of the thesis: Khepera III robots (section 3.1) in
//! the arenas of sections 4.2, 6.1, 7.1.2, 9.1.3 and 11.3, with their IR
//! proximity sensors, wheel encoders and range and bearing boards.
//!
//! Sans-IO and deterministic: no files, clocks, threads or global random
//! generators. A [`World`] is built from a [`WorldConfig`] and a seed, and
//! every random number it draws comes from `protocol::seed::rng_for` (see
//! [`world`]).
//!
//! * [`robot`]: body and wheel constants, differential-drive kinematics.
//! * [`contacts`]: robots never pass through anything; they stop or slide.
//! * [`sensors`]: IR ([`sensors::ir`]), encoders and odometry
//!   ([`sensors::odometry`]), range and bearing ([`sensors::range_and_bearing`]).
//! * [`motor`]: how the wheels follow their commands ([`MotorConfig`]).
//! * [`noise`]: every noise source and its magnitude ([`NoiseConfig`]).
//! * [`environment`]: arenas as presets and TOML ([`Environment`]).
//! * [`placement`]: layouts drawn before each evaluation.
//! * `grid` (internal): the broad phase that keeps a step linear in the
//!   robots.
//! * [`world`]: the [`World`] that ties it together, and its [`GroundTruth`].
//! * [`view`]: the view stream for people watching (what and when).

pub mod contacts;
pub mod environment;
pub mod error;
pub(crate) mod geometry;
pub(crate) mod grid;
pub mod machine;
pub mod membership;
pub mod motor;
pub mod noise;
pub mod placement;
pub mod robot;
pub mod sensors;
pub mod session;
pub mod view;
pub mod world;

pub use environment::{Bounds, CylinderGroup, Environment, Fixture, PresetInfo, Start, presets};
pub use error::ArenaError;
pub use motor::{MotorConfig, MotorModel};
pub use noise::NoiseConfig;
pub use placement::Cylinder;
pub use world::{GroundTruth, RobotStatus, RobotTruth, World, WorldConfig};
