//! sononav-kinematics: serial-chain kinematics of the robot arm.
//!
//! - [`geom`]: rigid transforms in metres, from `scan_model` (re-exported for the chain's users).
//! - [`chain`]: a 7-joint serial chain read from a URDF (the LBR iiwa 7 R800 + probe of
//!   `urdf/iiwa7_probe.urdf` by default): forward kinematics of the flange and the probe, the
//!   geometric Jacobian, damped least-squares IK with joint limits and a null-space pull
//!   towards the seed, and velocity-limited joint stepping. Radians, rad/s.

// Index loops over axes and joints read closer to the maths than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod chain;
/// Rigid transforms: the scan model's (the chain's poses are the same type).
pub use scan_model::geom;

pub use chain::{Chain, DOF, IkError, IkParams, Joints};
pub use geom::{Mat3, Pose, Quat};
