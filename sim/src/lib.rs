//! The simulated robot: rapier3d physics of a differential-drive robot in a meshed world
//! ([`physics::RobotPhysics`]), controllers that drive it ([`controllers`]), wheel encoders and odometry
//! ([`odometry`]), odometry drift models ([`drift`]), scenario files ([`scenario::Scenario`]) and the runner
//! that records an `echoslam_slam::Dataset` frame by frame ([`runner::ScenarioRun`]).
//!
//! Data flow of one run: controller → wheel speeds → physics step → wheel angles → encoder ticks → clean
//! odometry → drift → at each sampling event a frame with ground truth, mount poses and echoes.
//!
//! Depends on worlds, robots, sensors and slam; the slam crate must never depend on this one.

pub mod controllers;
pub mod drift;
pub mod fixtures;
pub mod odometry;
pub mod physics;
pub mod runner;
pub mod scenario;

pub use controllers::{Controller, VelocityCommand};
pub use physics::{PhysicsConfig, PhysicsError, RobotPhysics};
pub use runner::{Progress, RunSummary, ScenarioRun, SimError};
pub use scenario::{Scenario, ScenarioError};
