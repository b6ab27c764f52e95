//! Differential-drive robot models read from URDF files (urdf-rs): drive geometry (wheel radius, track,
//! caster), masses and inertias, motor torque and speed limits, and named sensor mount frames.
//!
//! Main type: [`RobotModel`]. Must never depend on physics, sensors or SLAM.

/// A rigid transform of a mount relative to the chassis (base_link) frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MountFrame {
    /// Translation in metres (x forward, y left, z up) from base_link's origin.
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw in radians (URDF convention, fixed axes X-Y-Z).
    pub rpy_rad: [f64; 3],
}

/// An inertial body: mass and principal moments.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Inertial {
    pub mass_kg: f64,
    /// Diagonal of the inertia tensor (ixx, iyy, izz) in kg·m².
    pub inertia_diag_kg_m2: [f64; 3],
}

/// A differential-drive robot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotModel {
    pub name: String,
    pub wheel_radius_m: f64,
    pub wheel_width_m: f64,
    /// Distance between the two wheel contact points, metres.
    pub track_m: f64,
    /// Height of the wheel axle above the floor, metres (equals the wheel radius on a flat floor).
    pub axle_height_m: f64,
    /// Chassis box half extents (x, y, z) in metres, centred at `chassis_offset_m` from base_link.
    pub chassis_half_extents_m: [f64; 3],
    pub chassis_offset_m: [f64; 3],
    pub chassis: Inertial,
    pub wheel: Inertial,
    /// Caster sphere radius and its contact position (x, y) relative to base_link.
    pub caster_radius_m: f64,
    pub caster_xy_m: [f64; 2],
    /// Wheel joint limits from the URDF `limit` tag.
    pub max_wheel_torque_nm: f64,
    pub max_wheel_speed_rad_s: f64,
    /// Named sensor mounts relative to base_link (base_link is on the floor-projected axle centre).
    pub mounts: std::collections::BTreeMap<String, MountFrame>,
}
