//! What a robot senses: IR proximity, wheel encoders and odometry, and the
//! range and bearing board. Each module models one sensor; the
//! [`World`](crate::World) finds the geometry they measure.

pub mod ir;
pub mod odometry;
pub mod range_and_bearing;
