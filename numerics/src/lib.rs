//! The math every crate shares, with no dependencies (serde only behind the `serde` feature), so the
//! SLAM core still builds alone.
//!
//! Geometry, one definition each:
//! - [`angle`]: wrapping to (−π, π].
//! - [`se2`]: planar poses ([`Pose2`]), composition, inverse, the pose between two, odometry increments.
//! - [`se3`]: poses in space ([`Pose3`], position and unit quaternion), composition, URDF roll-pitch-yaw
//!   and rotation matrices.
//! - [`vec3`]: a small f64 3-vector for exact path geometry.
//!
//! Kernels that the echo engine (`echoslam-sensors`) and the SLAM core (`echoslam-slam`) run in their
//! hot loops:
//! - [`trig`]: sin and cos together, inlined and in vectorised batches that give the scalar values bit
//!   for bit (relaxation headings, Fresnel-integral phases).
//! - [`exp`]: e^x in vectorised batches within 1 ulp of the library (pinna lobes and notches).
//!
//! And [`budget`]: the memory budget that configuration-sized allocations of every crate are checked
//! against; [`input`]: reading a user's file within it.

// The kernels' coefficients are written as their sources print them.
#![allow(clippy::excessive_precision)]

pub mod angle;
pub mod budget;
pub mod exp;
pub mod input;
pub mod se2;
pub mod se3;
pub mod trig;
pub mod vec3;

pub use angle::wrap_angle_rad;
pub use se2::{Odometry, Pose2};
pub use se3::Pose3;
pub use vec3::Vec3;

/// 1.5·2⁵²: adding it rounds to the nearest integer (ties to even) and leaves that integer in the low
/// mantissa bits; subtracting it again gives the integer as a float (exact below 2⁵¹).
const ROUNDING: f64 = 6_755_399_441_055_744.0;
