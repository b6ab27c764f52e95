//! Rigid transforms in f64: URDF roll-pitch-yaw, composition along joint chains, quaternions.

/// A rotation matrix (row-major) and a translation: `p_parent = rotation · p_child + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Transform {
    pub rotation: [[f64; 3]; 3],
    pub translation_m: [f64; 3],
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation_m: [0.0; 3],
    };

    /// The transform of a URDF `<origin xyz rpy>`: R = Rz(yaw) · Ry(pitch) · Rx(roll) (fixed axes X-Y-Z).
    pub fn from_xyz_rpy(xyz_m: [f64; 3], rpy_rad: [f64; 3]) -> Transform {
        Transform {
            rotation: rotation_from_rpy(rpy_rad),
            translation_m: xyz_m,
        }
    }

    /// `self ∘ child`: the child frame expressed in this transform's parent frame.
    pub fn compose(&self, child: &Transform) -> Transform {
        Transform {
            rotation: mat_mul(&self.rotation, &child.rotation),
            translation_m: self.transform_point(child.translation_m),
        }
    }

    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        [
            r[0] + self.translation_m[0],
            r[1] + self.translation_m[1],
            r[2] + self.translation_m[2],
        ]
    }

    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        mat_vec(&self.rotation, v)
    }

    /// Roll, pitch, yaw (URDF convention) of the rotation.
    pub fn rpy_rad(&self) -> [f64; 3] {
        rpy_from_rotation(&self.rotation)
    }

    /// True when the rotation is the identity within `tolerance` per element.
    pub fn is_unrotated(&self, tolerance: f64) -> bool {
        (0..3).all(|i| {
            (0..3).all(|j| (self.rotation[i][j] - f64::from(u8::from(i == j))).abs() <= tolerance)
        })
    }
}

/// R = Rz(yaw) · Ry(pitch) · Rx(roll).
pub(crate) fn rotation_from_rpy([roll, pitch, yaw]: [f64; 3]) -> [[f64; 3]; 3] {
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
pub(crate) fn rpy_from_rotation(r: &[[f64; 3]; 3]) -> [f64; 3] {
    let sin_pitch = (-r[2][0]).clamp(-1.0, 1.0);
    let pitch = sin_pitch.asin();
    if sin_pitch.abs() > 1.0 - 1e-12 {
        // cos(pitch) = 0: only yaw − roll (or yaw + roll) is defined.
        [0.0, pitch, (-r[0][1]).atan2(r[1][1])]
    } else {
        [r[2][1].atan2(r[2][2]), pitch, r[1][0].atan2(r[0][0])]
    }
}

/// Unit quaternion (w, x, y, z) of URDF roll-pitch-yaw: q = qz(yaw) · qy(pitch) · qx(roll).
pub(crate) fn quaternion_wxyz_from_rpy([roll, pitch, yaw]: [f64; 3]) -> [f64; 4] {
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

pub(crate) fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

pub(crate) fn transpose(a: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = a[j][i];
        }
    }
    out
}

pub(crate) fn mat_vec(a: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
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
    fn rpy_matrix_matches_elementary_rotations() {
        // Yaw 90°: x → y. Pitch 90°: x → −z. Roll 90°: y → z.
        let yaw = Transform::from_xyz_rpy([0.0; 3], [0.0, 0.0, FRAC_PI_2]);
        assert_close(yaw.rotate([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-15);
        let pitch = Transform::from_xyz_rpy([0.0; 3], [0.0, FRAC_PI_2, 0.0]);
        assert_close(pitch.rotate([1.0, 0.0, 0.0]), [0.0, 0.0, -1.0], 1e-15);
        let roll = Transform::from_xyz_rpy([0.0; 3], [FRAC_PI_2, 0.0, 0.0]);
        assert_close(roll.rotate([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0], 1e-15);
    }

    #[test]
    fn rpy_round_trips_through_the_matrix() {
        for rpy in [
            [0.3, -0.7, 2.9],
            [-1.2, 0.4, -3.0],
            [0.0, 0.0, 0.0],
            [2.0, 1.5, -0.5],
        ] {
            let back = rpy_from_rotation(&rotation_from_rpy(rpy));
            assert_close(back, rpy, 1e-12);
        }
    }

    #[test]
    fn quaternion_rotates_like_the_matrix() {
        let rpy = [0.3, -0.7, 2.9];
        let [w, x, y, z] = quaternion_wxyz_from_rpy(rpy);
        assert!((w * w + x * x + y * y + z * z - 1.0).abs() < 1e-15);
        // Rotation matrix of a unit quaternion.
        let q = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        let r = rotation_from_rpy(rpy);
        for i in 0..3 {
            assert_close(q[i], r[i], 1e-14);
        }
    }

    #[test]
    fn composition_applies_parent_rotation_to_child_offset() {
        let parent = Transform::from_xyz_rpy([1.0, 2.0, 0.5], [0.0, 0.0, FRAC_PI_2]);
        let child = Transform::from_xyz_rpy([0.3, 0.0, 0.1], [0.0, 0.0, FRAC_PI_2]);
        let both = parent.compose(&child);
        assert_close(both.translation_m, [1.0, 2.3, 0.6], 1e-15);
        assert_close(both.rpy_rad(), [0.0, 0.0, std::f64::consts::PI], 1e-15);
    }
}
