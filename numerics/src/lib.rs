//! Numerical kernels that both the echo engine (`echoslam-sensors`) and the SLAM core (`echoslam-slam`)
//! run in their hot loops. No dependencies, so the SLAM core still builds alone.
//!
//! - [`trig`]: sin and cos together, inlined and in vectorised batches that give the scalar values bit
//!   for bit (relaxation headings, Fresnel-integral phases).
//! - [`exp`]: e^x in vectorised batches within 1 ulp of the library (pinna lobes and notches).

// The kernels' coefficients are written as their sources print them.
#![allow(clippy::excessive_precision)]

pub mod exp;
pub mod trig;
