//! Place-recognition precision and recall against ground-truth positions.
//!
//! Each frame either recognises an earlier frame (`Some(j)`) or not (`None`). With `r` the radius:
//! - frame `j` is a *revisitable* earlier place for frame `i` when it lies within `r` of `i`, is at least
//!   `exclude_recent_s` seconds and more than `exclude_recent_frames` frames older, and precedes the
//!   current pass: the robot has been farther than `r` from `i`'s position at some frame between `j`
//!   and `i` (standing still or crawling through a place is not a revisit);
//! - a recognition is a true positive when the matched frame is revisitable, a false positive when the
//!   matched frame lies farther than `r`, and a *same-pass match* (counted apart, neither true nor false)
//!   when it lies within `r` but in the current pass;
//! - precision = TP / (TP + FP); recall = TP / (frames that had a revisitable earlier place).

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::{check_poses, check_times, input_error, EvalError};
use crate::dataset::Pose2;

/// Settings of [`place_recognition`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaceRecognitionConfig {
    /// A recognition is true when the two ground-truth positions are at most this far apart (m).
    pub radius_m: f64,
    /// Earlier frames less than this many seconds old are part of the current pass (s).
    pub exclude_recent_s: f64,
    /// Earlier frames at most this many frames old are part of the current pass.
    pub exclude_recent_frames: usize,
}

impl Default for PlaceRecognitionConfig {
    fn default() -> Self {
        Self {
            radius_m: 1.0,
            exclude_recent_s: 10.0,
            exclude_recent_frames: 10,
        }
    }
}

impl PlaceRecognitionConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), EvalError> {
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) {
            return Err(EvalError::Config {
                field: "place_recognition.radius_m".into(),
                message: format!("must be finite and > 0 m, got {}", self.radius_m),
            });
        }
        if !(self.exclude_recent_s.is_finite() && self.exclude_recent_s >= 0.0) {
            return Err(EvalError::Config {
                field: "place_recognition.exclude_recent_s".into(),
                message: format!("must be finite and >= 0 s, got {}", self.exclude_recent_s),
            });
        }
        Ok(())
    }
}

/// Place-recognition counts and rates (JSON keys = field names; rates `null` when undefined).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaceRecognitionStats {
    /// Frames evaluated.
    pub frames: usize,
    /// Frames that recognised an earlier frame.
    pub recognitions: usize,
    /// Recognitions of a revisitable earlier place.
    pub true_positives: usize,
    /// Recognitions of a frame farther than the radius.
    pub false_positives: usize,
    /// Recognitions within the radius but in the current pass (not counted in precision).
    pub same_pass_matches: usize,
    /// Frames that had a revisitable earlier place (recall's denominator).
    pub revisitable_frames: usize,
    /// Revisitable frames without a true positive.
    pub false_negatives: usize,
    /// TP / (TP + FP); `null` without recognitions.
    pub precision: Option<f64>,
    /// TP / revisitable frames; `null` when no frame was revisitable.
    pub recall: Option<f64>,
    /// The radius used (m).
    pub radius_m: f64,
}

fn distance_m(a: &Pose2, b: &Pose2) -> f64 {
    (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
}

/// Precision and recall of per-frame recognitions (`recognitions[i]` = frame matched by frame `i`, which
/// must be earlier) against ground-truth positions and times of every frame; see the module doc.
pub fn place_recognition(
    recognitions: &[Option<usize>],
    ground_truth: &[Pose2],
    times_s: &[f64],
    config: &PlaceRecognitionConfig,
) -> Result<PlaceRecognitionStats, EvalError> {
    config.validate()?;
    let n = recognitions.len();
    if ground_truth.len() != n || times_s.len() != n {
        return Err(input_error(
            "place_recognition",
            format!(
                "{n} recognitions, {} ground-truth poses, {} times: one of each per frame",
                ground_truth.len(),
                times_s.len()
            ),
        ));
    }
    check_poses("ground_truth", ground_truth)?;
    check_times("times_s", times_s)?;
    let r = config.radius_m;

    // Latest earlier place for frame i: the most recent frame before the current pass and before the
    // recency windows; None when there is none.
    let latest_eligible = |i: usize| -> Option<usize> {
        let departure = (0..i)
            .rev()
            .find(|&k| distance_m(&ground_truth[k], &ground_truth[i]) > r)?;
        let by_frames = i.checked_sub(config.exclude_recent_frames + 1)?;
        let by_time = times_s[..i]
            .partition_point(|&t| t <= times_s[i] - config.exclude_recent_s)
            .checked_sub(1)?;
        Some(departure.min(by_frames).min(by_time))
    };

    let cell = |p: &Pose2| ((p.x_m / r).floor() as i64, (p.y_m / r).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let mut stats = PlaceRecognitionStats {
        frames: n,
        recognitions: 0,
        true_positives: 0,
        false_positives: 0,
        same_pass_matches: 0,
        revisitable_frames: 0,
        false_negatives: 0,
        precision: None,
        recall: None,
        radius_m: r,
    };
    for i in 0..n {
        let p = &ground_truth[i];
        let bound = latest_eligible(i);
        let revisitable = bound.is_some_and(|bound| {
            let (cx, cy) = cell(p);
            (-1..=1).any(|dx| {
                (-1..=1).any(|dy| {
                    grid.get(&(cx + dx, cy + dy)).is_some_and(|frames| {
                        frames
                            .iter()
                            .take_while(|&&j| j <= bound)
                            .any(|&j| distance_m(&ground_truth[j], p) <= r)
                    })
                })
            })
        });
        if revisitable {
            stats.revisitable_frames += 1;
        }
        if let Some(j) = recognitions[i] {
            if j >= i {
                return Err(input_error(
                    format!("recognitions[{i}]"),
                    format!("matched frame {j} is not earlier than frame {i}"),
                ));
            }
            stats.recognitions += 1;
            let within = distance_m(&ground_truth[j], p) <= r;
            let eligible = bound.is_some_and(|b| j <= b);
            match (within, eligible) {
                (true, true) => stats.true_positives += 1,
                (true, false) => stats.same_pass_matches += 1,
                (false, _) => stats.false_positives += 1,
            }
        }
        grid.entry(cell(p)).or_default().push(i);
    }
    stats.false_negatives = stats.revisitable_frames - stats.true_positives;
    let predicted = stats.true_positives + stats.false_positives;
    stats.precision = (predicted > 0).then(|| stats.true_positives as f64 / predicted as f64);
    stats.recall = (stats.revisitable_frames > 0)
        .then(|| stats.true_positives as f64 / stats.revisitable_frames as f64);
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64) -> Pose2 {
        Pose2 {
            x_m: x,
            y_m: y,
            yaw_rad: 0.0,
        }
    }

    /// A corridor driven out and back at 1 m per frame (1 s per frame): frames 0..=5 at x = 0..5, then
    /// 6..=10 at x = 4..0. With radius 0.5 m, no recency exclusion beyond the pass rule, frame 6 (x = 4)
    /// revisits frame 4, ..., frame 10 (x = 0) revisits frame 0: 5 revisitable frames (6–10). Frame 5
    /// (the turn) has no earlier place within 0.5 m.
    #[test]
    fn precision_and_recall_on_a_hand_made_case() {
        let xs = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0];
        let gt: Vec<Pose2> = xs.iter().map(|&x| at(x, 0.0)).collect();
        let times: Vec<f64> = (0..11).map(f64::from).collect();
        let mut rec = vec![None; 11];
        rec[6] = Some(4); // true: x 4 = x 4
        rec[7] = Some(3); // true
        rec[8] = Some(0); // false: x 2 vs x 0
        rec[9] = Some(8); // false: x 1 vs x 2 (1 m > 0.5 m)
        rec[2] = Some(1); // false: 1 m apart
        let config = PlaceRecognitionConfig {
            radius_m: 0.5,
            exclude_recent_s: 0.0,
            exclude_recent_frames: 0,
        };
        let s = place_recognition(&rec, &gt, &times, &config).expect("stats");
        assert_eq!(s.revisitable_frames, 5);
        assert_eq!(
            (s.true_positives, s.false_positives, s.same_pass_matches),
            (2, 3, 0)
        );
        assert_eq!(s.false_negatives, 3);
        assert_eq!(s.precision, Some(0.4));
        assert_eq!(s.recall, Some(0.4));

        // A 3 s recency window: frame 6 (t 6) may not use frame 4 (t 4): 6 − 4 < 3, so frame 6 is no
        // longer revisitable and its recognition of frame 4 is a same-pass match; frame 7 ↔ 3 (4 s) still
        // counts. Revisitable: 7, 8, 9, 10.
        let config = PlaceRecognitionConfig {
            exclude_recent_s: 3.0,
            ..config
        };
        let s = place_recognition(&rec, &gt, &times, &config).expect("stats");
        assert_eq!(s.revisitable_frames, 4);
        assert_eq!(
            (s.true_positives, s.false_positives, s.same_pass_matches),
            (1, 3, 1)
        );
        assert_eq!(s.precision, Some(0.25));
        assert_eq!(s.recall, Some(0.25));
    }

    #[test]
    fn standing_still_is_not_a_revisit() {
        // 30 frames at the same spot, 1 s apart: the robot never left, so nothing is revisitable and a
        // match to frame 0 is a same-pass match.
        let gt = vec![at(2.0, 3.0); 30];
        let times: Vec<f64> = (0..30).map(f64::from).collect();
        let mut rec = vec![None; 30];
        rec[29] = Some(0);
        let s = place_recognition(&rec, &gt, &times, &PlaceRecognitionConfig::default())
            .expect("stats");
        assert_eq!(
            (s.revisitable_frames, s.true_positives, s.same_pass_matches),
            (0, 0, 1)
        );
        assert_eq!((s.precision, s.recall), (None, None));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let gt = vec![at(0.0, 0.0); 3];
        let t = [0.0, 1.0, 2.0];
        let msg = place_recognition(&[None, Some(1), None], &gt, &t, &Default::default())
            .expect_err("future")
            .to_string();
        assert!(msg.contains("recognitions[1]"), "{msg}");
        assert!(place_recognition(&[None; 2], &gt, &t, &Default::default()).is_err());
        let bad = PlaceRecognitionConfig {
            radius_m: 0.0,
            ..Default::default()
        };
        assert!(place_recognition(&[None; 3], &gt, &t, &bad)
            .expect_err("radius")
            .to_string()
            .contains("radius_m"));
    }
}
