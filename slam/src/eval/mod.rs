//! Evaluation against ground truth, usable on hardware data with any ground-truth source:
//! - [`align`]: rigid (optionally scaled) SE(2) alignment, closed form (Umeyama 1991 / Horn 1987);
//! - [`trajectory`]: time matching, absolute trajectory errors after alignment (RadarSLAM Table I
//!   layout), Pearson r of concatenated x and y (BatSLAM), dead reckoning from odometry;
//! - [`place_recognition`](mod@place_recognition): precision / recall of per-frame recognitions against ground-truth positions;
//! - [`loop_links`]: correctness of accepted loop-closure links (0.6 m and 26° by default);
//! - [`template_sharing`](mod@template_sharing): how many experiences share each template (RadarSLAM Fig. 7B);
//! - [`trig`]: sin and cos of a heading together, inlined (the relaxation's hot path; from
//!   `echoslam-numerics`, which the echo engine shares);
//! - [`tum`]: TUM trajectory files `timestamp tx ty tz qx qy qz qw`.
//!
//! Angles are radians, counter-clockwise; positions metres; times seconds.

pub mod align;
pub mod loop_links;
pub mod place_recognition;
pub mod template_sharing;
pub mod trajectory;
pub use echoslam_numerics::trig;
pub mod tum;

use serde::{Deserialize, Serialize};

use crate::dataset::Pose2;

pub use align::{align_points, align_poses, Alignment2};
pub use loop_links::{
    check_link, loop_link_correctness, LinkCheck, LoopLink, LoopLinkEvalConfig, LoopLinkStats,
};
pub use place_recognition::{place_recognition, PlaceRecognitionConfig, PlaceRecognitionStats};
pub use template_sharing::{template_sharing, TemplateSharing};
pub use trajectory::{
    dead_reckoning, evaluate_trajectory, match_by_time, path_length_m, pearson_r, pearson_r_xy,
    table_i_markdown, trajectory_errors, TrajectoryErrors, TrajectoryEvalConfig,
    TrajectoryEvaluation,
};
pub use tum::{format_tum, parse_tum, read_tum, write_tum};

/// A planar pose with its time stamp (seconds, same clock as the dataset's `time_s`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StampedPose2 {
    pub time_s: f64,
    pub pose: Pose2,
}

/// An evaluation error, naming the input, file line or config field at fault.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// A malformed line of a trajectory file (`line` counts from 1).
    #[error("{path}:{line}: {message}")]
    Parse {
        path: String,
        line: usize,
        message: String,
    },
    /// Unusable input data; `what` names it, e.g. `estimate[3].x_m`.
    #[error("{what}: {message}")]
    Input { what: String, message: String },
    /// An invalid evaluation setting; `field` is its path, e.g. `place_recognition.radius_m`.
    #[error("{field}: {message}")]
    Config { field: String, message: String },
}

pub(crate) fn input_error(what: impl Into<String>, message: impl Into<String>) -> EvalError {
    EvalError::Input {
        what: what.into(),
        message: message.into(),
    }
}

/// Checks that every pose of `poses` is finite; `name` prefixes the error (`estimate[3].yaw_rad`).
pub(crate) fn check_poses(name: &str, poses: &[Pose2]) -> Result<(), EvalError> {
    for (i, p) in poses.iter().enumerate() {
        for (field, v) in [("x_m", p.x_m), ("y_m", p.y_m), ("yaw_rad", p.yaw_rad)] {
            if !v.is_finite() {
                return Err(input_error(
                    format!("{name}[{i}].{field}"),
                    format!("must be finite, got {v}"),
                ));
            }
        }
    }
    Ok(())
}

/// Checks that times are finite and non-decreasing.
pub(crate) fn check_times(name: &str, times_s: &[f64]) -> Result<(), EvalError> {
    for (i, t) in times_s.iter().enumerate() {
        if !t.is_finite() {
            return Err(input_error(
                format!("{name}[{i}]"),
                format!("time must be finite, got {t}"),
            ));
        }
        if i > 0 && *t < times_s[i - 1] {
            return Err(input_error(
                format!("{name}[{i}]"),
                format!(
                    "time {t} s is before the previous {} s (times must not decrease)",
                    times_s[i - 1]
                ),
            ));
        }
    }
    Ok(())
}
