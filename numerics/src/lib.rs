//! Numerical kernels that both the echo engine (`echoslam-sensors`) and the SLAM core (`echoslam-slam`)
//! run in their hot loops. No dependencies, so the SLAM core still builds alone.
//!
//! - [`trig`]: sin and cos together, inlined and in vectorised batches that give the scalar values bit
//!   for bit (relaxation headings, Fresnel-integral phases).
//! - [`exp`]: e^x in vectorised batches within 1 ulp of the library (pinna lobes and notches).
//!
//! And [`budget`]: the memory budget that configuration-sized allocations of every crate are checked
//! against; [`input`]: reading a user's file within it.

// The kernels' coefficients are written as their sources print them.
#![allow(clippy::excessive_precision)]

pub mod budget;
pub mod input;
pub mod exp;
pub mod trig;

/// 1.5·2⁵²: adding it rounds to the nearest integer (ties to even) and leaves that integer in the low
/// mantissa bits; subtracting it again gives the integer as a float (exact below 2⁵¹).
const ROUNDING: f64 = 6_755_399_441_055_744.0;
