//! Planar rigid motions, SE(2): poses, their composition and the odometry increments between them.

use crate::angle::wrap_angle_rad;

/// A planar pose: position in metres, heading in radians (counter-clockwise from +x).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Pose2 {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// A motion in the body frame of the pose it starts from (an odometry increment between two frames).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Odometry {
    /// Forward displacement in metres.
    pub dx_m: f64,
    /// Leftward displacement in metres.
    pub dy_m: f64,
    /// Heading change in radians (counter-clockwise positive).
    pub dyaw_rad: f64,
}

impl Pose2 {
    /// `self ⊕ local`: the pose `local`, given in this pose's body frame, in this pose's parent frame.
    /// The heading is wrapped to (−π, π].
    #[inline]
    pub fn compose(&self, local: &Pose2) -> Pose2 {
        let (s, c) = self.yaw_rad.sin_cos();
        Pose2 {
            x_m: self.x_m + c * local.x_m - s * local.y_m,
            y_m: self.y_m + s * local.x_m + c * local.y_m,
            yaw_rad: wrap_angle_rad(self.yaw_rad + local.yaw_rad),
        }
    }

    /// `self⁻¹ ⊕ other`: the pose `other` in this pose's body frame; `a.compose(&a.between(&b))` is `b`.
    #[inline]
    pub fn between(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.yaw_rad.sin_cos();
        let (dx, dy) = (other.x_m - self.x_m, other.y_m - self.y_m);
        Pose2 {
            x_m: c * dx + s * dy,
            y_m: -s * dx + c * dy,
            yaw_rad: wrap_angle_rad(other.yaw_rad - self.yaw_rad),
        }
    }

    /// `self⁻¹`: the parent frame's origin in this pose's body frame.
    #[inline]
    pub fn inverse(&self) -> Pose2 {
        self.between(&Pose2::default())
    }

    /// The pose after moving by `step` (given in this pose's body frame).
    #[inline]
    pub fn moved_by(&self, step: &Odometry) -> Pose2 {
        self.compose(&step.as_pose())
    }
}

impl Odometry {
    /// The increment from `from` to `to`, in `from`'s body frame (heading change wrapped to (−π, π]):
    /// `from.moved_by(&Odometry::between(&from, &to))` is `to`.
    #[inline]
    pub fn between(from: &Pose2, to: &Pose2) -> Odometry {
        Odometry::from_pose(&from.between(to))
    }

    /// The increment as the pose it reaches from the origin.
    #[inline]
    pub fn as_pose(&self) -> Pose2 {
        Pose2 { x_m: self.dx_m, y_m: self.dy_m, yaw_rad: self.dyaw_rad }
    }

    /// The increment that reaches `pose` from the origin.
    #[inline]
    pub fn from_pose(pose: &Pose2) -> Odometry {
        Odometry { dx_m: pose.x_m, dy_m: pose.y_m, dyaw_rad: pose.yaw_rad }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Pose2, b: &Pose2, tol: f64) -> bool {
        (a.x_m - b.x_m).abs() <= tol
            && (a.y_m - b.y_m).abs() <= tol
            && wrap_angle_rad(a.yaw_rad - b.yaw_rad).abs() <= tol
    }

    #[test]
    fn composition_turns_the_local_offset_by_the_heading() {
        let a = Pose2 { x_m: 1.0, y_m: 2.0, yaw_rad: std::f64::consts::FRAC_PI_2 };
        let b = Pose2 { x_m: 3.0, y_m: 0.5, yaw_rad: 3.0 };
        // 90° left: forward is +y, left is −x; 90° + 3 rad wraps past π.
        let want = Pose2 { x_m: 0.5, y_m: 5.0, yaw_rad: std::f64::consts::FRAC_PI_2 + 3.0 - std::f64::consts::TAU };
        assert!(close(&a.compose(&b), &want, 1e-15), "{:?}", a.compose(&b));
    }

    #[test]
    fn between_inverse_and_odometry_undo_composition() {
        let a = Pose2 { x_m: -4.0, y_m: 0.3, yaw_rad: 2.9 };
        let b = Pose2 { x_m: 7.5, y_m: -1.25, yaw_rad: -3.1 };
        assert!(close(&a.compose(&a.between(&b)), &b, 1e-14));
        assert!(close(&a.compose(&a.inverse()), &Pose2::default(), 1e-15));
        assert!(close(&a.inverse().inverse(), &a, 1e-14));
        let step = Odometry::between(&a, &b);
        assert!(close(&a.moved_by(&step), &b, 1e-14));
        assert_eq!(Odometry::from_pose(&step.as_pose()), step);
    }
}
