//! TUM trajectory files: one pose per line, `timestamp tx ty tz qx qy qz qw` (seconds, metres, unit
//! quaternion), as read by evo and most SLAM evaluation tools. Lines starting with `#` and blank lines
//! are ignored. Planar poses are written with tz = 0 and a rotation about z; on reading, tz and any
//! roll/pitch are dropped (yaw = atan2(2(w z + x y), 1 − 2(y² + z²))).

use std::path::Path;

use super::{EvalError, StampedPose2};
use crate::dataset::write_atomic;
use crate::dataset::Pose2;

/// A quaternion whose norm differs from 1 by more than this is refused.
pub const TUM_QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// The TUM text of a trajectory, with a `#` comment line naming the columns. Numbers use the shortest
/// representation that reads back to the same `f64`.
pub fn format_tum(poses: &[StampedPose2]) -> String {
    let mut out = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for p in poses {
        let (qz, qw) = (0.5 * p.pose.yaw_rad).sin_cos();
        out.push_str(&format!(
            "{} {} {} 0 0 0 {} {}\n",
            p.time_s, p.pose.x_m, p.pose.y_m, qz, qw
        ));
    }
    out
}

/// Writes a TUM file atomically (temporary file, fsync, rename). Refuses non-finite values.
pub fn write_tum(path: impl AsRef<Path>, poses: &[StampedPose2]) -> Result<(), EvalError> {
    let path = path.as_ref();
    for (i, p) in poses.iter().enumerate() {
        if ![p.time_s, p.pose.x_m, p.pose.y_m, p.pose.yaw_rad]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(super::input_error(
                format!("{}: pose {i}", path.display()),
                format!("not finite: {p:?}"),
            ));
        }
    }
    write_atomic(path, format_tum(poses).as_bytes()).map_err(|source| EvalError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Reads a TUM file; errors name the file and line.
pub fn read_tum(path: impl AsRef<Path>) -> Result<Vec<StampedPose2>, EvalError> {
    let path = path.as_ref();
    let text = echoslam_numerics::input::read_to_string(path.as_ref()).map_err(|source| EvalError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_tum(&text, &path.display().to_string())
}

const COLUMNS: [&str; 8] = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];

/// Parses TUM text; `source` names it in errors (`path:line: message`).
pub fn parse_tum(text: &str, source: &str) -> Result<Vec<StampedPose2>, EvalError> {
    let mut poses = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let err = |message: String| EvalError::Parse {
            path: source.to_string(),
            line: k + 1,
            message,
        };
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != COLUMNS.len() {
            return Err(err(format!(
                "expected 8 fields `timestamp tx ty tz qx qy qz qw`, got {}",
                fields.len()
            )));
        }
        let mut v = [0.0f64; 8];
        for (c, field) in fields.iter().enumerate() {
            v[c] = field
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    err(format!(
                        "field {} (`{}`): `{field}` is not a finite number",
                        c + 1,
                        COLUMNS[c]
                    ))
                })?;
        }
        let [t, x, y, _z, qx, qy, qz, qw] = v;
        let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        if (norm - 1.0).abs() > TUM_QUATERNION_NORM_TOLERANCE {
            return Err(err(format!(
                "quaternion (qx qy qz qw) has norm {norm}, expected 1"
            )));
        }
        let (qx, qy, qz, qw) = (qx / norm, qy / norm, qz / norm, qw / norm);
        let yaw_rad = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        poses.push(StampedPose2 {
            time_s: t,
            pose: Pose2 {
                x_m: x,
                y_m: y,
                yaw_rad,
            },
        });
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tum_round_trip() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("estimate.tum");
        let poses: Vec<StampedPose2> = (0..50)
            .map(|i| StampedPose2 {
                time_s: 1.7e9 + i as f64 * 0.1,
                pose: Pose2 {
                    x_m: 0.1 * i as f64 - 2.0,
                    y_m: (i as f64).sqrt(),
                    yaw_rad: -3.1 + 0.125 * i as f64,
                },
            })
            .collect();
        write_tum(&path, &poses).expect("write");
        let back = read_tum(&path).expect("read");
        assert_eq!(back.len(), poses.len());
        for (a, b) in poses.iter().zip(&back) {
            assert_eq!(a.time_s, b.time_s);
            assert_eq!(a.pose.x_m, b.pose.x_m);
            assert_eq!(a.pose.y_m, b.pose.y_m);
            assert!(echoslam_numerics::wrap_angle_rad(a.pose.yaw_rad - b.pose.yaw_rad).abs() < 1e-12);
        }
        // No temporary file is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).expect("dir").count(), 1);
    }

    #[test]
    fn bad_lines_give_errors_with_line_numbers() {
        let text = "# comment\n\n0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0\n";
        let msg = parse_tum(text, "a.tum").expect_err("short").to_string();
        assert!(msg.starts_with("a.tum:4: expected 8 fields"), "{msg}");
        let msg = parse_tum("0 0 abc 0 0 0 0 1\n", "b.tum")
            .expect_err("nan")
            .to_string();
        assert_eq!(msg, "b.tum:1: field 3 (`ty`): `abc` is not a finite number");
        let msg = parse_tum("0 0 0 0 0 0 0 2\n", "c.tum")
            .expect_err("norm")
            .to_string();
        assert!(msg.starts_with("c.tum:1: quaternion"), "{msg}");
        assert!(read_tum("/nonexistent/x.tum")
            .expect_err("io")
            .to_string()
            .contains("/nonexistent/x.tum"));
    }

    #[test]
    fn yaw_of_a_3d_quaternion_is_its_heading() {
        // 90° about z: (qx qy qz qw) = (0, 0, sin 45°, cos 45°).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let p = parse_tum(&format!("5 1 2 3 0 0 {h} {h}\n"), "t").expect("parse");
        assert!((p[0].pose.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert_eq!((p[0].time_s, p[0].pose.x_m, p[0].pose.y_m), (5.0, 1.0, 2.0));
    }
}
