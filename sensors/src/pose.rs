//! Rigid 3-D poses of sensors in the world.

/// A rigid pose: position in metres and unit quaternion (w, x, y, z) rotating the local frame into the
/// world. Local frame convention for every emitter and receiver: +x boresight (forward), +y left, +z up.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    pub position_m: [f64; 3],
    pub rotation_wxyz: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Pose {
            position_m: [0.0; 3],
            rotation_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }
}

impl Pose {
    /// A pose at `position_m` rotated by `yaw_rad` about +z (counter-clockwise from +x).
    pub fn from_position_yaw(position_m: [f64; 3], yaw_rad: f64) -> Self {
        let h = 0.5 * yaw_rad;
        Pose {
            position_m,
            rotation_wxyz: [h.cos(), 0.0, 0.0, h.sin()],
        }
    }

    /// True when the position is finite and the quaternion is finite with a non-zero norm.
    pub fn is_valid(&self) -> bool {
        let n2: f64 = self.rotation_wxyz.iter().map(|c| c * c).sum();
        self.position_m.iter().all(|c| c.is_finite())
            && self.rotation_wxyz.iter().all(|c| c.is_finite())
            && n2 > 1e-12
    }

    /// The rotation quaternion scaled to unit norm.
    fn unit_rotation(&self) -> [f64; 4] {
        let q = self.rotation_wxyz;
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if n > 0.0 {
            [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
        } else {
            [1.0, 0.0, 0.0, 0.0]
        }
    }

    /// Rotates a direction from the local frame into the world frame.
    pub fn to_world_direction(&self, local: [f64; 3]) -> [f64; 3] {
        rotate(self.unit_rotation(), local)
    }

    /// Rotates a world direction into the local frame (the inverse rotation).
    pub fn to_local_direction(&self, world: [f64; 3]) -> [f64; 3] {
        let q = self.unit_rotation();
        rotate([q[0], -q[1], -q[2], -q[3]], world)
    }

    /// Maps a point of the local frame (metres) into the world.
    pub fn to_world_point(&self, local_m: [f64; 3]) -> [f64; 3] {
        let r = self.to_world_direction(local_m);
        [
            r[0] + self.position_m[0],
            r[1] + self.position_m[1],
            r[2] + self.position_m[2],
        ]
    }
}

/// v' = q v q* for a unit quaternion (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (w, u) = (q[0], [q[1], q[2], q[3]]);
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    // v' = v + 2w (u × v) + 2 u × (u × v)
    let t = cross(u, v);
    let t = [2.0 * t[0], 2.0 * t[1], 2.0 * t[2]];
    let ut = cross(u, t);
    [
        v[0] + w * t[0] + ut[0],
        v[1] + w * t[1] + ut[1],
        v[2] + w * t[2] + ut[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_rotates_boresight_and_inverse_restores_it() {
        let p = Pose::from_position_yaw([1.0, 2.0, 3.0], std::f64::consts::FRAC_PI_2);
        let w = p.to_world_direction([1.0, 0.0, 0.0]);
        assert!((w[0]).abs() < 1e-12 && (w[1] - 1.0).abs() < 1e-12 && w[2].abs() < 1e-12);
        let l = p.to_local_direction([0.0, 1.0, 0.0]);
        assert!((l[0] - 1.0).abs() < 1e-12 && l[1].abs() < 1e-12);
        let pt = p.to_world_point([1.0, 0.0, 0.0]);
        assert!((pt[0] - 1.0).abs() < 1e-12 && (pt[1] - 3.0).abs() < 1e-12);
        assert!(p.is_valid());
        assert!(!Pose {
            position_m: [f64::NAN, 0.0, 0.0],
            ..p
        }
        .is_valid());
    }
}
