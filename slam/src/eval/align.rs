//! Rigid (optionally scaled) alignment of two planar point sets, closed form.
//!
//! Umeyama (1991), "Least-squares estimation of transformation parameters between two point
//! patterns", eqs. (40)–(42): with centred point sets and cross-covariance Σ = (1/n) Σ qᵢ pᵢᵀ, the
//! rotation is R = U S Vᵀ of the SVD of Σ. In 2-D this reduces to θ = atan2(Σ₁₀ − Σ₀₁, Σ₀₀ + Σ₁₁)
//! (no reflection is possible), the scale to c = √((Σ₀₀ + Σ₁₁)² + (Σ₁₀ − Σ₀₁)²) / σₚ² and the
//! translation to t = μ_q − c R μ_p. This is also Horn's (1987) closed form.

use serde::{Deserialize, Serialize};

use super::{check_poses, input_error, EvalError, StampedPose2};
use crate::dataset::Pose2;
use echoslam_numerics::wrap_angle_rad;

/// A planar similarity p ↦ s·R(θ)·p + t; `scale` is 1 for a rigid alignment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Alignment2 {
    /// Rotation θ in radians (counter-clockwise).
    pub rotation_rad: f64,
    /// Translation t in metres.
    pub translation_m: [f64; 2],
    /// Scale s (dimensionless; 1 unless scale was estimated).
    pub scale: f64,
}

impl Default for Alignment2 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Alignment2 {
    /// The identity transform.
    pub const IDENTITY: Alignment2 = Alignment2 {
        rotation_rad: 0.0,
        translation_m: [0.0, 0.0],
        scale: 1.0,
    };

    /// Transforms a point.
    pub fn apply_point(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.rotation_rad.sin_cos();
        [
            self.scale * (c * p[0] - s * p[1]) + self.translation_m[0],
            self.scale * (s * p[0] + c * p[1]) + self.translation_m[1],
        ]
    }

    /// Transforms a pose: position as a point, heading rotated by θ.
    pub fn apply(&self, pose: &Pose2) -> Pose2 {
        let [x_m, y_m] = self.apply_point([pose.x_m, pose.y_m]);
        Pose2 {
            x_m,
            y_m,
            yaw_rad: wrap_angle_rad(pose.yaw_rad + self.rotation_rad),
        }
    }

    /// Transforms every pose of a trajectory, keeping the time stamps.
    pub fn apply_trajectory(&self, poses: &[StampedPose2]) -> Vec<StampedPose2> {
        poses
            .iter()
            .map(|p| StampedPose2 {
                time_s: p.time_s,
                pose: self.apply(&p.pose),
            })
            .collect()
    }
}

/// Relative threshold below which the cross-covariance counts as zero.
const DEGENERATE_RELATIVE: f64 = 1e-12;
/// Points closer than this fraction of their distance from the origin count as coinciding.
const COINCIDENT_RELATIVE: f64 = 1e-9;

/// The transform that maps `source` onto `target` (paired point by point) with least squared error:
/// rigid, or a similarity when `with_scale` (Umeyama 1991, eqs. 40–42). Needs at least two pairs and
/// source points that do not all coincide.
pub fn align_points(
    source: &[[f64; 2]],
    target: &[[f64; 2]],
    with_scale: bool,
) -> Result<Alignment2, EvalError> {
    if source.len() != target.len() {
        return Err(input_error(
            "alignment",
            format!(
                "{} source points but {} target points",
                source.len(),
                target.len()
            ),
        ));
    }
    if source.len() < 2 {
        return Err(input_error(
            "alignment",
            format!("needs at least 2 point pairs, got {}", source.len()),
        ));
    }
    for (name, set) in [("source", source), ("target", target)] {
        if let Some(i) = set
            .iter()
            .position(|p| !p[0].is_finite() || !p[1].is_finite())
        {
            return Err(input_error(
                format!("alignment {name}[{i}]"),
                format!("not finite: {:?}", set[i]),
            ));
        }
    }
    let n = source.len() as f64;
    let mean = |set: &[[f64; 2]]| {
        let s = set
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] / n, s[1] / n]
    };
    let (mu_p, mu_q) = (mean(source), mean(target));
    let (mut sxx, mut sxy, mut syx, mut syy, mut var_p, mut var_q) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (p, q) in source.iter().zip(target) {
        let (px, py) = (p[0] - mu_p[0], p[1] - mu_p[1]);
        let (qx, qy) = (q[0] - mu_q[0], q[1] - mu_q[1]);
        // Σ = (1/n) Σ q pᵀ: row = target component, column = source component.
        sxx += qx * px;
        sxy += qx * py;
        syx += qy * px;
        syy += qy * py;
        var_p += px * px + py * py;
        var_q += qx * qx + qy * qy;
    }
    // Spread below ~1e-9 of the coordinates' magnitude is rounding noise, not geometry.
    let resolution_m = COINCIDENT_RELATIVE * (1.0 + mu_p[0].abs().max(mu_p[1].abs()));
    if var_p <= n * resolution_m * resolution_m {
        return Err(input_error(
            "alignment",
            "the source points all coincide: rotation is undetermined",
        ));
    }
    let (a, b) = (sxx + syy, syx - sxy);
    let trace_ds = a.hypot(b);
    if trace_ds <= DEGENERATE_RELATIVE * (var_p * var_q).sqrt() || var_q == 0.0 {
        return Err(input_error(
            "alignment",
            "the source and target points are uncorrelated (e.g. the target points coincide): rotation is undetermined",
        ));
    }
    let rotation_rad = b.atan2(a);
    let scale = if with_scale { trace_ds / var_p } else { 1.0 };
    let (s, c) = rotation_rad.sin_cos();
    let translation_m = [
        mu_q[0] - scale * (c * mu_p[0] - s * mu_p[1]),
        mu_q[1] - scale * (s * mu_p[0] + c * mu_p[1]),
    ];
    Ok(Alignment2 {
        rotation_rad,
        translation_m,
        scale,
    })
}

/// [`align_points`] on the positions of paired poses (headings do not enter the fit).
pub fn align_poses(
    source: &[Pose2],
    target: &[Pose2],
    with_scale: bool,
) -> Result<Alignment2, EvalError> {
    check_poses("alignment source", source)?;
    check_poses("alignment target", target)?;
    let points = |poses: &[Pose2]| poses.iter().map(|p| [p.x_m, p.y_m]).collect::<Vec<_>>();
    align_points(&points(source), &points(target), with_scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lissajous(n: usize) -> Vec<Pose2> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.1;
                Pose2 {
                    x_m: 3.0 * (0.7 * t).sin() + 0.2 * t,
                    y_m: 2.0 * (1.3 * t).cos(),
                    yaw_rad: wrap_angle_rad(0.4 * t),
                }
            })
            .collect()
    }

    #[test]
    fn rigid_alignment_recovers_a_known_transform() {
        let source = lissajous(200);
        let truth = Alignment2 {
            rotation_rad: 2.4,
            translation_m: [-7.5, 12.25],
            scale: 1.0,
        };
        let target: Vec<Pose2> = source.iter().map(|p| truth.apply(p)).collect();
        let found = align_poses(&source, &target, false).expect("align");
        assert!((found.rotation_rad - 2.4).abs() < 1e-12, "{found:?}");
        assert!(
            (found.translation_m[0] + 7.5).abs() < 1e-9
                && (found.translation_m[1] - 12.25).abs() < 1e-9
        );
        assert_eq!(found.scale, 1.0);
        for (p, q) in source.iter().zip(&target) {
            let a = found.apply(p);
            assert!((a.x_m - q.x_m).hypot(a.y_m - q.y_m) < 1e-9);
            assert!(wrap_angle_rad(a.yaw_rad - q.yaw_rad).abs() < 1e-12);
        }
    }

    #[test]
    fn scaled_alignment_recovers_the_scale() {
        let source = lissajous(50);
        let truth = Alignment2 {
            rotation_rad: -0.9,
            translation_m: [1.0, 2.0],
            scale: 1.7,
        };
        let target: Vec<Pose2> = source.iter().map(|p| truth.apply(p)).collect();
        let found = align_poses(&source, &target, true).expect("align");
        assert!(
            (found.scale - 1.7).abs() < 1e-12 && (found.rotation_rad + 0.9).abs() < 1e-12,
            "{found:?}"
        );
        // Without scale, the rotation is still exact (it does not depend on the scale in closed form).
        let rigid = align_poses(&source, &target, false).expect("align");
        assert!((rigid.rotation_rad + 0.9).abs() < 1e-12 && rigid.scale == 1.0);
    }

    #[test]
    fn two_points_a_quarter_turn_apart() {
        // (0,0),(1,0) → (5,5),(5,6): rotation +90°, translation (5,5).
        let a = align_points(&[[0.0, 0.0], [1.0, 0.0]], &[[5.0, 5.0], [5.0, 6.0]], false)
            .expect("align");
        assert!((a.rotation_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!(
            (a.translation_m[0] - 5.0).abs() < 1e-15 && (a.translation_m[1] - 5.0).abs() < 1e-15
        );
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        assert!(align_points(&[[1.0, 1.0]], &[[0.0, 0.0]], false).is_err());
        let msg = align_points(
            &[[1.0, 1.0]; 3],
            &[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
            false,
        )
        .expect_err("coincident")
        .to_string();
        assert!(msg.contains("coincide"), "{msg}");
        assert!(align_points(&[[0.0, 0.0], [1.0, 0.0]], &[[2.0, 2.0]; 2], false).is_err());
        assert!(align_points(
            &[[0.0, f64::NAN], [1.0, 0.0]],
            &[[0.0, 0.0], [1.0, 0.0]],
            false
        )
        .is_err());
    }
}
