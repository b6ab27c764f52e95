//! Trajectory errors after alignment: time matching, absolute position and heading errors (RadarSLAM
//! Table I: cumulative, average and maximum error; plus median and RMSE), Pearson r of concatenated x
//! and y (BatSLAM), and dead reckoning of a dataset's odometry.

use serde::{Deserialize, Serialize};

use super::align::{align_poses, Alignment2};
use echoslam_numerics::wrap_angle_rad;
use super::{check_poses, check_times, input_error, EvalError, StampedPose2};
use crate::dataset::{Frame, Pose2};

/// Pairs each estimate time with the nearest reference time within `tolerance_s`, one to one: when
/// several estimate times pick the same reference time, the closest keeps it (ties: the earlier).
/// Both time lists must be finite and non-decreasing. Returns (estimate index, reference index) pairs
/// in increasing estimate order.
pub fn match_by_time(
    estimate_times_s: &[f64],
    reference_times_s: &[f64],
    tolerance_s: f64,
) -> Result<Vec<(usize, usize)>, EvalError> {
    if !(tolerance_s.is_finite() && tolerance_s >= 0.0) {
        return Err(EvalError::Config {
            field: "time_tolerance_s".into(),
            message: format!("must be finite and >= 0 s, got {tolerance_s}"),
        });
    }
    check_times("estimate times", estimate_times_s)?;
    check_times("reference times", reference_times_s)?;
    // best[j] = (estimate index, |Δt|) of the closest estimate for reference j.
    let mut best: Vec<Option<(usize, f64)>> = vec![None; reference_times_s.len()];
    for (i, &t) in estimate_times_s.iter().enumerate() {
        let k = reference_times_s.partition_point(|&r| r < t);
        let candidates = [k.checked_sub(1), (k < reference_times_s.len()).then_some(k)];
        let nearest = candidates
            .into_iter()
            .flatten()
            .map(|j| (j, (reference_times_s[j] - t).abs()))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((j, dt)) = nearest {
            if dt <= tolerance_s && best[j].is_none_or(|(_, old)| dt < old) {
                best[j] = Some((i, dt));
            }
        }
    }
    let mut pairs: Vec<(usize, usize)> = best
        .iter()
        .enumerate()
        .filter_map(|(j, b)| b.map(|(i, _)| (i, j)))
        .collect();
    pairs.sort_unstable();
    Ok(pairs)
}

/// Length of the polyline through the positions, in metres.
pub fn path_length_m(poses: &[Pose2]) -> f64 {
    poses
        .windows(2)
        .map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m))
        .sum()
}

/// Pearson's correlation coefficient of two equally long samples; `None` when either has zero variance.
pub fn pearson_r(a: &[f64], b: &[f64]) -> Result<Option<f64>, EvalError> {
    if a.len() != b.len() {
        return Err(input_error(
            "pearson_r",
            format!("samples of {} and {} values", a.len(), b.len()),
        ));
    }
    if a.len() < 2 {
        return Err(input_error(
            "pearson_r",
            format!("needs at least 2 values, got {}", a.len()),
        ));
    }
    if let Some(i) = a.iter().chain(b).position(|v| !v.is_finite()) {
        return Err(input_error(
            "pearson_r",
            format!("value {i} of the concatenated samples is not finite"),
        ));
    }
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    if saa == 0.0 || sbb == 0.0 {
        return Ok(None);
    }
    Ok(Some((sab / (saa.sqrt() * sbb.sqrt())).clamp(-1.0, 1.0)))
}

/// BatSLAM's similarity measure: Pearson r between the concatenated coordinates
/// `[x₀ … x_{n−1}, y₀ … y_{n−1}]` of two paired trajectories. Not rotation invariant: pass aligned
/// poses (as [`evaluate_trajectory`] does) or map and ground truth in the same frame.
pub fn pearson_r_xy(estimate: &[Pose2], reference: &[Pose2]) -> Result<Option<f64>, EvalError> {
    let concat = |p: &[Pose2]| {
        p.iter()
            .map(|q| q.x_m)
            .chain(p.iter().map(|q| q.y_m))
            .collect::<Vec<_>>()
    };
    pearson_r(&concat(estimate), &concat(reference))
}

/// Error statistics of a trajectory against its reference, after alignment. Serialised to JSON with
/// these field names as keys (`Option` values are `null` when undefined).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryErrors {
    /// Number of time-matched pose pairs (Table I: "Number of sampled locations").
    pub matched_poses: usize,
    /// Path length of the matched reference poses in metres (Table I: "Total distance traveled").
    pub reference_distance_m: f64,
    /// Time from the first to the last matched reference pose in seconds (`null` without times).
    pub duration_s: Option<f64>,
    /// `reference_distance_m / duration_s` in m/s (Table I: "Average speed"; `null` without times).
    pub mean_speed_m_per_s: Option<f64>,
    /// Sum of the position errors in metres (Table I: "Cumulative … error").
    pub cumulative_position_error_m: f64,
    /// Mean position error in metres (Table I: "Average … error").
    pub mean_position_error_m: f64,
    /// Median position error in metres.
    pub median_position_error_m: f64,
    /// Largest position error in metres (Table I: "Maximum … error").
    pub max_position_error_m: f64,
    /// Root mean square of the position errors in metres (the usual absolute trajectory error).
    pub rmse_position_error_m: f64,
    /// Mean absolute heading error in radians (wrapped to [0, π]).
    pub mean_heading_error_rad: f64,
    /// Median absolute heading error in radians.
    pub median_heading_error_rad: f64,
    /// Largest absolute heading error in radians.
    pub max_heading_error_rad: f64,
    /// Root mean square heading error in radians.
    pub rmse_heading_error_rad: f64,
    /// Pearson r of concatenated x and y (BatSLAM); `null` when a coordinate list has zero variance.
    pub pearson_r_xy: Option<f64>,
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_unstable_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Error statistics of paired poses as given (no alignment, no times: `duration_s` is `None`).
pub fn trajectory_errors(
    estimate: &[Pose2],
    reference: &[Pose2],
) -> Result<TrajectoryErrors, EvalError> {
    if estimate.len() != reference.len() {
        return Err(input_error(
            "trajectory_errors",
            format!(
                "{} estimate poses but {} reference poses",
                estimate.len(),
                reference.len()
            ),
        ));
    }
    if estimate.is_empty() {
        return Err(input_error("trajectory_errors", "no pose pairs"));
    }
    check_poses("estimate", estimate)?;
    check_poses("reference", reference)?;
    let mut position: Vec<f64> = estimate
        .iter()
        .zip(reference)
        .map(|(e, r)| (e.x_m - r.x_m).hypot(e.y_m - r.y_m))
        .collect();
    let mut heading: Vec<f64> = estimate
        .iter()
        .zip(reference)
        .map(|(e, r)| wrap_angle_rad(e.yaw_rad - r.yaw_rad).abs())
        .collect();
    let n = position.len() as f64;
    let sum = |v: &[f64]| v.iter().sum::<f64>();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let pearson = if estimate.len() >= 2 {
        pearson_r_xy(estimate, reference)?
    } else {
        None
    };
    Ok(TrajectoryErrors {
        matched_poses: position.len(),
        reference_distance_m: path_length_m(reference),
        duration_s: None,
        mean_speed_m_per_s: None,
        cumulative_position_error_m: sum(&position),
        mean_position_error_m: sum(&position) / n,
        rmse_position_error_m: rms(&position),
        max_position_error_m: max(&position),
        median_position_error_m: median(&mut position),
        mean_heading_error_rad: sum(&heading) / n,
        rmse_heading_error_rad: rms(&heading),
        max_heading_error_rad: max(&heading),
        median_heading_error_rad: median(&mut heading),
        pearson_r_xy: pearson,
    })
}

/// Settings of [`evaluate_trajectory`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryEvalConfig {
    /// Largest time difference in seconds for an estimate pose to match a reference pose.
    pub time_tolerance_s: f64,
    /// Estimate a scale as well (a similarity instead of a rigid alignment); false for metric SLAM.
    pub with_scale: bool,
}

impl Default for TrajectoryEvalConfig {
    fn default() -> Self {
        Self {
            time_tolerance_s: 0.02,
            with_scale: false,
        }
    }
}

impl TrajectoryEvalConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), EvalError> {
        if !(self.time_tolerance_s.is_finite() && self.time_tolerance_s >= 0.0) {
            return Err(EvalError::Config {
                field: "trajectory.time_tolerance_s".into(),
                message: format!("must be finite and >= 0 s, got {}", self.time_tolerance_s),
            });
        }
        Ok(())
    }
}

/// The result of [`evaluate_trajectory`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryEvaluation {
    /// The transform applied to the estimate (estimate frame → reference frame).
    pub alignment: Alignment2,
    /// (estimate index, reference index) of the time-matched pairs.
    pub matches: Vec<(usize, usize)>,
    /// Errors of the aligned, matched poses.
    pub errors: TrajectoryErrors,
    /// The whole estimate after alignment (all poses, matched or not).
    pub aligned_estimate: Vec<StampedPose2>,
}

/// Absolute trajectory error: matches estimate and reference poses by time, aligns the estimate onto the
/// reference (rigid SE(2), Umeyama closed form on the matched positions), and computes the errors.
pub fn evaluate_trajectory(
    estimate: &[StampedPose2],
    reference: &[StampedPose2],
    config: &TrajectoryEvalConfig,
) -> Result<TrajectoryEvaluation, EvalError> {
    config.validate()?;
    let times = |t: &[StampedPose2]| t.iter().map(|p| p.time_s).collect::<Vec<_>>();
    let matches = match_by_time(&times(estimate), &times(reference), config.time_tolerance_s)?;
    if matches.len() < 2 {
        return Err(input_error(
            "evaluate_trajectory",
            format!(
                "{} estimate poses matched a reference pose within {} s; at least 2 are needed",
                matches.len(),
                config.time_tolerance_s
            ),
        ));
    }
    let est: Vec<Pose2> = matches.iter().map(|&(i, _)| estimate[i].pose).collect();
    let reference_matched: Vec<Pose2> = matches.iter().map(|&(_, j)| reference[j].pose).collect();
    let alignment = align_poses(&est, &reference_matched, config.with_scale)?;
    let aligned: Vec<Pose2> = est.iter().map(|p| alignment.apply(p)).collect();
    let mut errors = trajectory_errors(&aligned, &reference_matched)?;
    let (first, last) = (matches[0].1, matches[matches.len() - 1].1);
    let duration_s = reference[last].time_s - reference[first].time_s;
    errors.duration_s = Some(duration_s);
    errors.mean_speed_m_per_s =
        (duration_s > 0.0).then(|| errors.reference_distance_m / duration_s);
    Ok(TrajectoryEvaluation {
        alignment,
        matches,
        errors,
        aligned_estimate: alignment.apply_trajectory(estimate),
    })
}

/// Dead reckoning: the odometry increments of `frames` composed from `start`, one pose per frame
/// (frame k's pose = start ⊕ odometry₀ ⊕ … ⊕ odometry_k; frame 0's increment is normally zero).
pub fn dead_reckoning(frames: &[Frame], start: Pose2) -> Vec<StampedPose2> {
    let mut pose = start;
    frames
        .iter()
        .map(|f| {
            let o = &f.odometry;
            pose = pose.moved_by(o);
            StampedPose2 {
                time_s: f.time_s,
                pose,
            }
        })
        .collect()
}

/// RadarSLAM Table I as a Markdown table: distance, speed and sample count of the reference, then the
/// cumulative, average and maximum position errors of odometry and of the SLAM estimate.
pub fn table_i_markdown(
    odometry: &TrajectoryErrors,
    slam: &TrajectoryErrors,
    slam_name: &str,
) -> String {
    let speed = slam
        .mean_speed_m_per_s
        .or(odometry.mean_speed_m_per_s)
        .map_or("n/a".to_string(), |v| format!("{v:.2} m/s"));
    let rows = [
        (
            "Total distance traveled".to_string(),
            format!("{:.1} m", slam.reference_distance_m),
        ),
        ("Average speed".to_string(), speed),
        (
            "Number of sampled locations".to_string(),
            slam.matched_poses.to_string(),
        ),
        (
            "Cumulative odometry error".to_string(),
            format!("{:.1} m", odometry.cumulative_position_error_m),
        ),
        (
            format!("Cumulative {slam_name} error"),
            format!("{:.1} m", slam.cumulative_position_error_m),
        ),
        (
            "Average odometry error".to_string(),
            format!("{:.2} m", odometry.mean_position_error_m),
        ),
        (
            format!("Average {slam_name} error"),
            format!("{:.2} m", slam.mean_position_error_m),
        ),
        (
            "Maximum odometry error".to_string(),
            format!("{:.2} m", odometry.max_position_error_m),
        ),
        (
            format!("Maximum {slam_name} error"),
            format!("{:.2} m", slam.max_position_error_m),
        ),
    ];
    let mut out = String::from("| Metric | Value |\n|---|---|\n");
    for (name, value) in rows {
        out.push_str(&format!("| {name} | {value} |\n"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamped(poses: &[Pose2], dt_s: f64) -> Vec<StampedPose2> {
        poses
            .iter()
            .enumerate()
            .map(|(i, p)| StampedPose2 {
                time_s: i as f64 * dt_s,
                pose: *p,
            })
            .collect()
    }

    fn loop_path(n: usize) -> Vec<Pose2> {
        (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                Pose2 {
                    x_m: 4.0 * a.cos(),
                    y_m: 2.0 * a.sin(),
                    yaw_rad: wrap_angle_rad(a + 1.5),
                }
            })
            .collect()
    }

    #[test]
    fn a_trajectory_against_itself_has_zero_error() {
        let t = stamped(&loop_path(100), 0.1);
        let eval = evaluate_trajectory(&t, &t, &TrajectoryEvalConfig::default()).expect("eval");
        let e = &eval.errors;
        assert_eq!(e.matched_poses, 100);
        assert!(
            e.max_position_error_m < 1e-12 && e.rmse_position_error_m < 1e-12,
            "{e:?}"
        );
        assert!(e.cumulative_position_error_m < 1e-10 && e.max_heading_error_rad < 1e-12);
        assert!((e.pearson_r_xy.expect("defined") - 1.0).abs() < 1e-12);
        assert!((e.duration_s.expect("times") - 9.9).abs() < 1e-12);
    }

    #[test]
    fn errors_after_alignment_on_a_hand_made_case() {
        // Reference along x; the estimate is the reference with +0.3 m (left) on every second pose,
        // then rotated by 0.5 rad and shifted. Alignment removes the rigid part. A shift of −0.15 m
        // leaves every error at exactly 0.15 m, so the least-squares optimum has RMSE ≤ 0.15 m; a slight
        // tilt does a little better (the offset poses sit at larger x on average): ≈ 0.1477 m by a
        // linear fit of the alternating offsets.
        let reference: Vec<Pose2> = (0..10)
            .map(|i| Pose2 {
                x_m: i as f64,
                y_m: 0.0,
                yaw_rad: 0.0,
            })
            .collect();
        let moved = Alignment2 {
            rotation_rad: 0.5,
            translation_m: [3.0, -1.0],
            scale: 1.0,
        };
        let estimate: Vec<Pose2> = reference
            .iter()
            .enumerate()
            .map(|(i, p)| {
                moved.apply(&Pose2 {
                    y_m: if i % 2 == 1 { 0.3 } else { 0.0 },
                    ..*p
                })
            })
            .collect();
        let eval = evaluate_trajectory(
            &stamped(&estimate, 1.0),
            &stamped(&reference, 1.0),
            &Default::default(),
        )
        .expect("eval");
        let e = &eval.errors;
        assert!(
            e.rmse_position_error_m <= 0.15 + 1e-12 && e.rmse_position_error_m > 0.145,
            "{e:?}"
        );
        assert!((e.cumulative_position_error_m - 10.0 * e.mean_position_error_m).abs() < 1e-12);
        assert!((e.reference_distance_m - 9.0).abs() < 1e-12);
        assert!((e.mean_speed_m_per_s.expect("speed") - 1.0).abs() < 1e-12);
        // The closed form is the least-squares optimum: any small perturbation increases the squared error.
        let sse = |a: &Alignment2| -> f64 {
            estimate
                .iter()
                .zip(&reference)
                .map(|(p, q)| {
                    let r = a.apply(p);
                    (r.x_m - q.x_m).powi(2) + (r.y_m - q.y_m).powi(2)
                })
                .sum()
        };
        let best = sse(&eval.alignment);
        for (dr, dx, dy) in [
            (1e-4, 0.0, 0.0),
            (-1e-4, 0.0, 0.0),
            (0.0, 1e-4, 0.0),
            (0.0, -1e-4, 0.0),
            (0.0, 0.0, 1e-4),
            (0.0, 0.0, -1e-4),
        ] {
            let a = &eval.alignment;
            let p = Alignment2 {
                rotation_rad: a.rotation_rad + dr,
                translation_m: [a.translation_m[0] + dx, a.translation_m[1] + dy],
                scale: 1.0,
            };
            assert!(
                sse(&p) > best,
                "perturbation ({dr}, {dx}, {dy}) improved the fit"
            );
        }
        // Pure offsets of paired poses (no alignment): errors are exact.
        let shifted: Vec<Pose2> = reference
            .iter()
            .map(|p| Pose2 {
                y_m: 0.5,
                yaw_rad: 0.1,
                ..*p
            })
            .collect();
        let raw = trajectory_errors(&shifted, &reference).expect("errors");
        assert!(
            (raw.mean_position_error_m - 0.5).abs() < 1e-15
                && (raw.median_heading_error_rad - 0.1).abs() < 1e-15
        );
        assert!((raw.cumulative_position_error_m - 5.0).abs() < 1e-12);
    }

    #[test]
    fn median_and_max_of_known_errors() {
        let reference = vec![Pose2::default(); 4];
        let estimate: Vec<Pose2> = [1.0, 4.0, 2.0, 3.0]
            .iter()
            .map(|&x| Pose2 {
                x_m: x,
                y_m: 0.0,
                yaw_rad: 0.0,
            })
            .collect();
        let e = trajectory_errors(&estimate, &reference).expect("errors");
        assert_eq!(e.median_position_error_m, 2.5);
        assert_eq!(e.max_position_error_m, 4.0);
        assert_eq!(e.cumulative_position_error_m, 10.0);
        // RMSE = √((1 + 16 + 4 + 9) / 4) = √7.5.
        assert!((e.rmse_position_error_m - 7.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(
            e.pearson_r_xy, None,
            "reference coordinates have zero variance"
        );
    }

    #[test]
    fn pearson_r_of_a_hand_made_case() {
        // a = (1, 2, 3, 4), b = (2, 1, 4, 3): means 2.5 and 2.5; deviations (−1.5, −0.5, 0.5, 1.5) and
        // (−0.5, −1.5, 1.5, 0.5); Σab = 0.75 + 0.75 + 0.75 + 0.75 = 3; Σa² = Σb² = 5 → r = 3/5 = 0.6.
        let r = pearson_r(&[1.0, 2.0, 3.0, 4.0], &[2.0, 1.0, 4.0, 3.0])
            .expect("r")
            .expect("defined");
        assert!((r - 0.6).abs() < 1e-15, "{r}");
        // Concatenated x, y: estimate (0,0), (1,0), (1,1) vs reference (0,0), (2,0), (1,1):
        // a = (0, 1, 1, 0, 0, 1), b = (0, 2, 1, 0, 0, 1); means 0.5 and 2/3;
        // Σab − n·ma·mb = 4 − 6·0.5·(2/3) = 2; Σa² − n·ma² = 3 − 1.5 = 1.5; Σb² − n·mb² = 6 − 8/3 = 10/3;
        // r = 2 / √(1.5 · 10/3) = 2/√5 ≈ 0.894427191.
        let est = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)].map(|(x, y)| Pose2 {
            x_m: x,
            y_m: y,
            yaw_rad: 0.0,
        });
        let refr = [(0.0, 0.0), (2.0, 0.0), (1.0, 1.0)].map(|(x, y)| Pose2 {
            x_m: x,
            y_m: y,
            yaw_rad: 0.0,
        });
        let r = pearson_r_xy(&est, &refr).expect("r").expect("defined");
        assert!((r - 2.0 / 5f64.sqrt()).abs() < 1e-15, "{r}");
        assert_eq!(pearson_r(&[1.0, 1.0], &[0.0, 1.0]).expect("r"), None);
        assert!(pearson_r(&[1.0], &[1.0]).is_err());
    }

    #[test]
    fn time_matching_is_nearest_within_tolerance_and_one_to_one() {
        let est = [0.0, 0.98, 1.01, 2.5, 3.0];
        let refr = [0.005, 1.0, 2.0, 3.02];
        let m = match_by_time(&est, &refr, 0.03).expect("match");
        // 0.98 and 1.01 both want 1.0; 1.01 is closer. 2.5 has nothing within 0.03 s.
        assert_eq!(m, vec![(0, 0), (2, 1), (4, 3)]);
        assert!(match_by_time(&[1.0, 0.5], &refr, 0.1)
            .expect_err("unsorted")
            .to_string()
            .contains("estimate times[1]"));
        assert!(match_by_time(&est, &refr, -1.0).is_err());
    }

    #[test]
    fn dead_reckoning_of_a_square() {
        // Four 1 m legs, each followed by a +90° turn, return to the start.
        let mut frames = Vec::new();
        for k in 0..8 {
            let (dx, dyaw) = if k % 2 == 0 {
                (1.0, 0.0)
            } else {
                (0.0, std::f64::consts::FRAC_PI_2)
            };
            frames.push(Frame {
                index: k,
                time_s: k as f64,
                odometry: crate::dataset::Odometry {
                    dx_m: dx,
                    dy_m: 0.0,
                    dyaw_rad: dyaw,
                },
                wheel_ticks: None,
                ground_truth: None,
                mount_poses: Vec::new(),
                echoes: Vec::new(),
            });
        }
        let path = dead_reckoning(&frames, Pose2::default());
        let end = path[7].pose;
        assert!(
            end.x_m.abs() < 1e-12 && end.y_m.abs() < 1e-12 && end.yaw_rad.abs() < 1e-12,
            "{end:?}"
        );
        assert!((path[2].pose.x_m - 1.0).abs() < 1e-12 && (path[2].pose.y_m - 1.0).abs() < 1e-12);
    }

    #[test]
    fn table_i_lists_the_radarslam_rows() {
        let reference: Vec<Pose2> = (0..3)
            .map(|i| Pose2 {
                x_m: i as f64,
                ..Default::default()
            })
            .collect();
        let t = stamped(&reference, 2.0);
        let e = evaluate_trajectory(&t, &t, &Default::default())
            .expect("eval")
            .errors;
        let table = table_i_markdown(&e, &e, "RadarSLAM");
        assert!(
            table.contains("| Total distance traveled | 2.0 m |"),
            "{table}"
        );
        assert!(table.contains("| Average speed | 0.50 m/s |"), "{table}");
        assert!(table.contains("| Number of sampled locations | 3 |"));
        assert!(table.contains("| Maximum RadarSLAM error | 0.00 m |"));
        let json = serde_json::to_value(&e).expect("json");
        assert!(json.get("rmse_position_error_m").is_some() && json.get("pearson_r_xy").is_some());
    }
}
