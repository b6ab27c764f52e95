//! The echo engine: propagation paths from a transmitter to each receiver over a world mesh (specular
//! reflections image-source exact, diffuse scattering, occlusion, transmission), surface and medium
//! models, antenna / transducer / pinna (ERTF) patterns, transmit waveforms, receivers, and the synthesis of
//! the waveforms a UWB radar or a binaural bat-like sonar records.
//!
//! Main types: [`paths::Paths`], [`paths::PathTracer`], [`config::SensorConfig`],
//! [`engine::EchoEngine`]. Depends on worlds and parry3d only; never on physics, simulation or SLAM.

pub mod arrivals;
pub mod config;
pub mod engine;
pub mod gaussian;
pub mod gpu;
pub mod medium;
pub mod paths;
pub mod pattern;
pub mod pinna;
pub mod receiver;
pub mod surface;
pub mod synthesis;
pub mod waveform;

/// Poses of sensors in the world: the math crate's.
pub use echoslam_numerics::Pose3;
