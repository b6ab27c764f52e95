//! Rigid motions in space, SE(3): poses as a position and a unit quaternion, their composition, and
//! the roll-pitch-yaw angles and rotation matrices that URDF files and inertia tensors use.

/// A rigid pose: position in metres and quaternion (w, x, y, z) rotating the local frame into the
/// parent frame (the world, or a robot's base). Local frame of every emitter and receiver: +x boresight
/// (forward), +y left, +z up. The quaternion is normalised where it is used, so a scaled one is accepted.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Pose3 {
    pub position_m: [f64; 3],
    pub rotation_wxyz: [f64; 4],
}

/// A row-major 3 × 3 matrix.
pub type Matrix3 = [[f64; 3]; 3];

impl Default for Pose3 {
    #[inline]
    fn default() -> Self {
        Pose3::IDENTITY
    }
}

impl Pose3 {
    pub const IDENTITY: Pose3 = Pose3 { position_m: [0.0; 3], rotation_wxyz: [1.0, 0.0, 0.0, 0.0] };

    /// A pose at `position_m` rotated by `yaw_rad` about +z (counter-clockwise from +x).
    #[inline]
    pub fn from_position_yaw(position_m: [f64; 3], yaw_rad: f64) -> Self {
        let h = 0.5 * yaw_rad;
        Pose3 { position_m, rotation_wxyz: [h.cos(), 0.0, 0.0, h.sin()] }
    }

    /// A pose at `xyz_m` with URDF roll-pitch-yaw angles (see [`quaternion_wxyz_from_rpy`]).
    #[inline]
    pub fn from_xyz_rpy(xyz_m: [f64; 3], rpy_rad: [f64; 3]) -> Self {
        Pose3 { position_m: xyz_m, rotation_wxyz: quaternion_wxyz_from_rpy(rpy_rad) }
    }

    /// True when the position is finite and the quaternion is finite with a non-zero norm.
    #[inline]
    pub fn is_valid(&self) -> bool {
        let n2: f64 = self.rotation_wxyz.iter().map(|c| c * c).sum();
        self.position_m.iter().all(|c| c.is_finite()) && self.rotation_wxyz.iter().all(|c| c.is_finite()) && n2 > 1e-12
    }

    /// The rotation quaternion scaled to unit norm (the identity for a zero quaternion).
    #[inline]
    pub fn unit_rotation(&self) -> [f64; 4] {
        let q = self.rotation_wxyz;
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if n > 0.0 {
            [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
        } else {
            [1.0, 0.0, 0.0, 0.0]
        }
    }

    /// Rotates a direction from the local frame into the parent frame.
    #[inline]
    pub fn to_world_direction(&self, local: [f64; 3]) -> [f64; 3] {
        rotate(self.unit_rotation(), local)
    }

    /// Rotates a parent-frame direction into the local frame (the inverse rotation).
    #[inline]
    pub fn to_local_direction(&self, world: [f64; 3]) -> [f64; 3] {
        let q = self.unit_rotation();
        rotate([q[0], -q[1], -q[2], -q[3]], world)
    }

    /// Maps a point of the local frame (metres) into the parent frame.
    #[inline]
    pub fn to_world_point(&self, local_m: [f64; 3]) -> [f64; 3] {
        let r = self.to_world_direction(local_m);
        [r[0] + self.position_m[0], r[1] + self.position_m[1], r[2] + self.position_m[2]]
    }

    /// The rotation as a matrix (of the unit quaternion): p_parent = R · p_local + position.
    #[inline]
    pub fn rotation_matrix(&self) -> Matrix3 {
        let [w, x, y, z] = self.unit_rotation();
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }

    /// `self ∘ child`: the pose of a frame given in this pose's local frame, in this pose's parent frame.
    #[inline]
    pub fn compose(&self, child: &Pose3) -> Pose3 {
        let n = self.rotation_wxyz.iter().map(|c| c * c).sum::<f64>().sqrt().max(1e-300);
        let p = self.rotation_wxyz.map(|c| c / n);
        Pose3 { position_m: self.to_world_point(child.position_m), rotation_wxyz: quaternion_product(p, child.rotation_wxyz) }
    }
}

/// Hamilton product of quaternions (w, x, y, z).
#[inline]
pub fn quaternion_product(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// v' = q v q* for a unit quaternion (w, x, y, z).
#[inline]
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (w, u) = (q[0], [q[1], q[2], q[3]]);
    // v' = v + 2w (u × v) + 2 u × (u × v)
    let t = cross(u, v);
    let t = [2.0 * t[0], 2.0 * t[1], 2.0 * t[2]];
    let ut = cross(u, t);
    [v[0] + w * t[0] + ut[0], v[1] + w * t[1] + ut[1], v[2] + w * t[2] + ut[2]]
}

#[inline]

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Unit quaternion (w, x, y, z) of URDF roll-pitch-yaw: q = qz(yaw) · qy(pitch) · qx(roll).
#[inline]
pub fn quaternion_wxyz_from_rpy([roll, pitch, yaw]: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (0.5 * roll).sin_cos();
    let (sp, cp) = (0.5 * pitch).sin_cos();
    let (sy, cy) = (0.5 * yaw).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// The rotation matrix of URDF roll-pitch-yaw: R = Rz(yaw) · Ry(pitch) · Rx(roll) (fixed axes X-Y-Z).
#[inline]
pub fn rotation_from_rpy([roll, pitch, yaw]: [f64; 3]) -> Matrix3 {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// Inverse of [`rotation_from_rpy`]; at gimbal lock (pitch = ±90°) roll is set to 0.
#[inline]
pub fn rpy_from_rotation(r: &Matrix3) -> [f64; 3] {
    let sin_pitch = (-r[2][0]).clamp(-1.0, 1.0);
    let pitch = sin_pitch.asin();
    if sin_pitch.abs() > 1.0 - 1e-12 {
        // cos(pitch) = 0: only yaw − roll (or yaw + roll) is defined.
        [0.0, pitch, (-r[0][1]).atan2(r[1][1])]
    } else {
        [r[2][1].atan2(r[2][2]), pitch, r[1][0].atan2(r[0][0])]
    }
}

/// A · B.
#[inline]
pub fn matrix_product(a: &Matrix3, b: &Matrix3) -> Matrix3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Aᵀ.
#[inline]
pub fn transpose(a: &Matrix3) -> Matrix3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = a[j][i];
        }
    }
    out
}

/// A · v.
#[inline]
pub fn matrix_vector(a: &Matrix3, v: [f64; 3]) -> [f64; 3] {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn assert_close(a: [f64; 3], b: [f64; 3], tol: f64) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() <= tol, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn yaw_rotates_boresight_and_inverse_restores_it() {
        let p = Pose3::from_position_yaw([1.0, 2.0, 3.0], FRAC_PI_2);
        assert_close(p.to_world_direction([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-15);
        assert_close(p.to_local_direction([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0], 1e-15);
        assert_close(p.to_world_point([1.0, 0.0, 0.0]), [1.0, 3.0, 3.0], 1e-15);
        assert!(p.is_valid());
        assert!(!Pose3 { position_m: [f64::NAN, 0.0, 0.0], ..p }.is_valid());
        assert!(!Pose3 { rotation_wxyz: [0.0; 4], ..p }.is_valid());
    }

    #[test]
    fn rpy_matrix_matches_elementary_rotations() {
        // Yaw 90°: x → y. Pitch 90°: x → −z. Roll 90°: y → z.
        assert_close(matrix_vector(&rotation_from_rpy([0.0, 0.0, FRAC_PI_2]), [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-15);
        assert_close(matrix_vector(&rotation_from_rpy([0.0, FRAC_PI_2, 0.0]), [1.0, 0.0, 0.0]), [0.0, 0.0, -1.0], 1e-15);
        assert_close(matrix_vector(&rotation_from_rpy([FRAC_PI_2, 0.0, 0.0]), [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0], 1e-15);
    }

    #[test]
    fn rpy_round_trips_through_the_matrix() {
        for rpy in [[0.3, -0.7, 2.9], [-1.2, 0.4, -3.0], [0.0, 0.0, 0.0], [2.0, 1.5, -0.5]] {
            assert_close(rpy_from_rotation(&rotation_from_rpy(rpy)), rpy, 1e-12);
        }
    }

    #[test]
    fn quaternion_rotates_like_the_matrix() {
        let rpy = [0.3, -0.7, 2.9];
        let q = quaternion_wxyz_from_rpy(rpy);
        assert!((q.iter().map(|c| c * c).sum::<f64>() - 1.0).abs() < 1e-15);
        let pose = Pose3 { position_m: [0.0; 3], rotation_wxyz: q };
        let r = rotation_from_rpy(rpy);
        for axis in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] {
            assert_close(pose.to_world_direction(axis), matrix_vector(&r, axis), 1e-15);
        }
        for (row, want) in pose.rotation_matrix().iter().zip(&r) {
            assert_close(*row, *want, 1e-15);
        }
        assert_close(rpy_from_rotation(&pose.rotation_matrix()), rpy, 1e-14);
    }

    #[test]
    fn composition_applies_the_parent_rotation_to_the_child_offset() {
        let parent = Pose3::from_xyz_rpy([1.0, 2.0, 0.5], [0.0, 0.0, FRAC_PI_2]);
        let child = Pose3::from_xyz_rpy([0.3, 0.0, 0.1], [0.0, 0.0, FRAC_PI_2]);
        let both = parent.compose(&child);
        assert_close(both.position_m, [1.0, 2.3, 0.6], 1e-15);
        assert_close(both.to_world_direction([1.0, 0.0, 0.0]), [-1.0, 0.0, 0.0], 1e-15);
        let r = matrix_product(&rotation_from_rpy([0.0, 0.0, FRAC_PI_2]), &rotation_from_rpy([0.0, 0.0, FRAC_PI_2]));
        assert_close(matrix_vector(&transpose(&r), [-1.0, 0.0, 0.0]), [1.0, 0.0, 0.0], 1e-15);
    }
}
