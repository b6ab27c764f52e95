//! rapier3d physics of a differential-drive robot in a world, controllers, wheel encoders and odometry,
//! odometry drift models, and the scenario runner that records a `echoslam_slam::Dataset`.

pub mod drift;
pub mod odometry;
