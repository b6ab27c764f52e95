//! Rigid 3-D poses of sensors in the world.

/// A rigid pose: position in metres and unit quaternion (w, x, y, z) rotating the local frame into the
/// world. Local frame convention for every emitter and receiver: +x boresight (forward), +y left, +z up.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    pub position_m: [f64; 3],
    pub rotation_wxyz: [f64; 4],
}

impl Pose {
    /// A pose at `position_m` rotated by `yaw_rad` about +z (counter-clockwise from +x).
    pub fn from_position_yaw(position_m: [f64; 3], yaw_rad: f64) -> Self {
        let h = 0.5 * yaw_rad;
        Pose { position_m, rotation_wxyz: [h.cos(), 0.0, 0.0, h.sin()] }
    }
}
