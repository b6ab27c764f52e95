//! Correctness of accepted loop-closure links against ground truth: a link claims that the pose at
//! `to_frame`, seen from the pose at `from_frame`, is `relative` (zero for "the same place"); it is
//! correct when the ground-truth relative pose differs from the claim by at most 0.6 m and 26° (the
//! defaults, after the RatSLAM loop-closure precision convention in REFERENCES.md).

use serde::{Deserialize, Serialize};

use echoslam_numerics::wrap_angle_rad;
use super::{check_poses, input_error, EvalError};
use crate::dataset::Pose2;

/// Settings of [`loop_link_correctness`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopLinkEvalConfig {
    /// Largest position error of a correct link (m).
    pub max_position_error_m: f64,
    /// Largest heading error of a correct link (rad); 26° by default.
    pub max_heading_error_rad: f64,
}

impl Default for LoopLinkEvalConfig {
    fn default() -> Self {
        Self {
            max_position_error_m: 0.6,
            max_heading_error_rad: 26f64.to_radians(),
        }
    }
}

impl LoopLinkEvalConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), EvalError> {
        for (field, v) in [
            ("loop_links.max_position_error_m", self.max_position_error_m),
            (
                "loop_links.max_heading_error_rad",
                self.max_heading_error_rad,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EvalError::Config {
                    field: field.into(),
                    message: format!("must be finite and >= 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// One accepted loop-closure link between two frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopLink {
    /// The frame the link starts from (usually the current frame).
    pub from_frame: usize,
    /// The frame (place) the link closes onto.
    pub to_frame: usize,
    /// Claimed pose of `to_frame` in `from_frame`'s body frame (m, rad); zero = same place and heading.
    pub relative: Pose2,
}

/// The check of one link.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinkCheck {
    /// Distance between claimed and ground-truth relative position (m).
    pub position_error_m: f64,
    /// Absolute difference of claimed and ground-truth relative heading, in [0, π] (rad).
    pub heading_error_rad: f64,
    /// Both errors within the tolerances.
    pub correct: bool,
}

/// Counts and per-link checks (JSON keys = field names).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopLinkStats {
    /// Links checked.
    pub links: usize,
    /// Links within both tolerances.
    pub correct: usize,
    /// Links outside a tolerance.
    pub incorrect: usize,
    /// correct / links; `null` without links.
    pub precision: Option<f64>,
    /// One check per link, in input order.
    pub checks: Vec<LinkCheck>,
}

/// Checks one link from the ground-truth poses of its two ends.
pub fn check_link(
    gt_from: &Pose2,
    gt_to: &Pose2,
    claimed_relative: &Pose2,
    config: &LoopLinkEvalConfig,
) -> LinkCheck {
    let truth = gt_from.between(gt_to);
    let position_error_m =
        (truth.x_m - claimed_relative.x_m).hypot(truth.y_m - claimed_relative.y_m);
    let heading_error_rad = wrap_angle_rad(truth.yaw_rad - claimed_relative.yaw_rad).abs();
    LinkCheck {
        position_error_m,
        heading_error_rad,
        correct: position_error_m <= config.max_position_error_m
            && heading_error_rad <= config.max_heading_error_rad,
    }
}

/// Checks every link against the ground-truth pose of every frame (`ground_truth[frame]`).
pub fn loop_link_correctness(
    links: &[LoopLink],
    ground_truth: &[Pose2],
    config: &LoopLinkEvalConfig,
) -> Result<LoopLinkStats, EvalError> {
    config.validate()?;
    check_poses("ground_truth", ground_truth)?;
    let mut checks = Vec::with_capacity(links.len());
    for (k, link) in links.iter().enumerate() {
        let pose = |frame: usize, end: &str| {
            ground_truth.get(frame).ok_or_else(|| {
                input_error(
                    format!("links[{k}].{end}"),
                    format!(
                        "frame {frame} has no ground truth ({} poses given)",
                        ground_truth.len()
                    ),
                )
            })
        };
        let (from, to) = (
            pose(link.from_frame, "from_frame")?,
            pose(link.to_frame, "to_frame")?,
        );
        check_poses(
            &format!("links[{k}].relative"),
            std::slice::from_ref(&link.relative),
        )?;
        checks.push(check_link(from, to, &link.relative, config));
    }
    let correct = checks.iter().filter(|c| c.correct).count();
    Ok(LoopLinkStats {
        links: checks.len(),
        correct,
        incorrect: checks.len() - correct,
        precision: (!checks.is_empty()).then(|| correct as f64 / checks.len() as f64),
        checks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_are_judged_by_0_6_m_and_26_degrees() {
        let gt = [
            Pose2 {
                x_m: 0.0,
                y_m: 0.0,
                yaw_rad: 0.0,
            },
            Pose2 {
                x_m: 10.0,
                y_m: 0.0,
                yaw_rad: 1.0,
            },
            Pose2 {
                x_m: 0.5,
                y_m: 0.0,
                yaw_rad: 0.3,
            }, // 0.5 m, 17.2° from frame 0: correct
            Pose2 {
                x_m: 0.0,
                y_m: 0.7,
                yaw_rad: 0.0,
            }, // 0.7 m: wrong
            Pose2 {
                x_m: 0.0,
                y_m: 0.0,
                yaw_rad: 0.5,
            }, // 28.6°: wrong
            Pose2 {
                x_m: 10.0,
                y_m: 2.0,
                yaw_rad: 1.0,
            },
        ];
        let same = |from_frame, to_frame| LoopLink {
            from_frame,
            to_frame,
            relative: Pose2::default(),
        };
        // Frame 5 sees frame 1 at 2 m ahead-right: in frame 5's body frame (yaw 1 rad) the vector
        // (0, −2) world becomes (−2 sin 1, −2 cos 1).
        let claimed = Pose2 {
            x_m: -2.0 * 1f64.sin(),
            y_m: -2.0 * 1f64.cos(),
            yaw_rad: 0.0,
        };
        let links = [
            same(2, 0),
            same(3, 0),
            same(4, 0),
            same(5, 1),
            LoopLink {
                from_frame: 5,
                to_frame: 1,
                relative: claimed,
            },
        ];
        let s = loop_link_correctness(&links, &gt, &Default::default()).expect("stats");
        let verdicts: Vec<bool> = s.checks.iter().map(|c| c.correct).collect();
        assert_eq!(verdicts, [true, false, false, false, true]);
        assert_eq!((s.links, s.correct, s.incorrect), (5, 2, 3));
        assert_eq!(s.precision, Some(0.4));
        assert!(
            (s.checks[0].position_error_m - 0.5).abs() < 1e-15
                && (s.checks[0].heading_error_rad - 0.3).abs() < 1e-15
        );
        assert!(s.checks[4].position_error_m < 1e-12);
        let msg = loop_link_correctness(&[same(9, 0)], &gt, &Default::default())
            .expect_err("range")
            .to_string();
        assert!(msg.contains("links[0].from_frame"), "{msg}");
    }
}
