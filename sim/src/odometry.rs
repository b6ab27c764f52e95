//! Wheel encoders and differential-drive odometry.
//!
//! An [`Encoder`] turns a continuous wheel angle into cumulative integer ticks (floor quantisation);
//! [`diff_drive_increment`] turns tick increments into a body-frame pose increment by exact arc
//! integration (the robot moves on a circular arc while both wheel speeds are constant); the math
//! crate's `Pose2::moved_by` and `Odometry::between` move between poses and increments.
//!
//! Units: angles in radians, distances in metres, ticks as signed integers (forward rotation counts up).

use std::f64::consts::TAU;

use echoslam_slam::Odometry;
use serde::{Deserialize, Serialize};

/// Ticks per wheel revolution of the Pioneer P3-DX: a 500-line encoder on the motor shaft × the 19.7:1
/// gearbox = 9850 ticks per wheel revolution (0.062 mm of travel per tick with a 0.0975 m wheel).
pub const PIONEER_TICKS_PER_REVOLUTION: u32 = 9850;

/// Errors of encoder and odometry inputs, naming the field or value at fault.
#[derive(Debug, thiserror::Error)]
pub enum OdometryError {
    /// A configuration or geometry value is out of range.
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    /// A wheel angle that cannot be counted (NaN, infinite or beyond the i64 tick range).
    #[error("wheel angle {angle_rad} rad cannot be counted in ticks (must be finite and within ±{limit_rad:.3e} rad)")]
    BadAngle { angle_rad: f64, limit_rad: f64 },
}

/// Wheel encoder settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderConfig {
    /// Encoder ticks per wheel revolution (encoder lines × gear ratio), ticks/rev; default 9850 (Pioneer
    /// P3-DX: 500 lines × 19.7:1).
    pub ticks_per_revolution: u32,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        EncoderConfig {
            ticks_per_revolution: PIONEER_TICKS_PER_REVOLUTION,
        }
    }
}

impl EncoderConfig {
    /// Checks the settings; the error path starts with `encoder.`.
    pub fn validate(&self) -> Result<(), OdometryError> {
        if self.ticks_per_revolution == 0 {
            return Err(OdometryError::Invalid {
                path: "encoder.ticks_per_revolution".to_string(),
                message: "must be > 0".to_string(),
            });
        }
        Ok(())
    }
}

/// A quadrature wheel encoder: cumulative ticks of a continuous wheel angle, counted from angle 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encoder {
    ticks_per_revolution: u32,
}

impl Encoder {
    pub fn new(config: &EncoderConfig) -> Result<Encoder, OdometryError> {
        config.validate()?;
        Ok(Encoder {
            ticks_per_revolution: config.ticks_per_revolution,
        })
    }

    pub fn ticks_per_revolution(&self) -> u32 {
        self.ticks_per_revolution
    }

    /// Cumulative ticks at wheel angle `angle_rad` (rad, counted from 0 at the start of the run):
    /// ⌊angle · N / 2π⌋. The reading lags the true angle by less than one tick (2π/N rad), never leads.
    pub fn ticks(&self, angle_rad: f64) -> Result<i64, OdometryError> {
        let ticks = (angle_rad * f64::from(self.ticks_per_revolution) / TAU).floor();
        // 2^62 ticks: far beyond any run, and exactly representable, so the cast below is exact.
        const LIMIT_TICKS: f64 = 4.611_686_018_427_388e18;
        if ticks.is_nan() || ticks.abs() > LIMIT_TICKS {
            return Err(OdometryError::BadAngle {
                angle_rad,
                limit_rad: LIMIT_TICKS * TAU / f64::from(self.ticks_per_revolution),
            });
        }
        Ok(ticks as i64)
    }

    /// Ticks of both wheels (left, right).
    pub fn ticks_pair(&self, angles_rad: [f64; 2]) -> Result<[i64; 2], OdometryError> {
        Ok([self.ticks(angles_rad[0])?, self.ticks(angles_rad[1])?])
    }

    /// The wheel angle at the start of tick `ticks` (rad): the inverse of [`Encoder::ticks`] up to one tick.
    pub fn angle_rad(&self, ticks: i64) -> f64 {
        ticks as f64 * TAU / f64::from(self.ticks_per_revolution)
    }
}

/// What turns tick increments into odometry: ticks per revolution, wheel radii (left, right) and track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffDriveGeometry {
    pub ticks_per_revolution: u32,
    /// Wheel radii (left, right), metres.
    pub wheel_radius_m: [f64; 2],
    /// Distance between the wheel contact points, metres.
    pub track_m: f64,
}

impl DiffDriveGeometry {
    /// Checks that ticks per revolution, radii and track are positive and finite.
    pub fn new(
        ticks_per_revolution: u32,
        wheel_radius_m: [f64; 2],
        track_m: f64,
    ) -> Result<Self, OdometryError> {
        let invalid = |path: &str, message: String| OdometryError::Invalid {
            path: path.to_string(),
            message,
        };
        if ticks_per_revolution == 0 {
            return Err(invalid("ticks_per_revolution", "must be > 0".to_string()));
        }
        for (side, radius) in ["wheel_radius_m[left]", "wheel_radius_m[right]"]
            .iter()
            .zip(wheel_radius_m)
        {
            if !(radius.is_finite() && radius > 0.0) {
                return Err(invalid(
                    side,
                    format!("must be finite and > 0, got {radius}"),
                ));
            }
        }
        if !(track_m.is_finite() && track_m > 0.0) {
            return Err(invalid(
                "track_m",
                format!("must be finite and > 0, got {track_m}"),
            ));
        }
        Ok(DiffDriveGeometry {
            ticks_per_revolution,
            wheel_radius_m,
            track_m,
        })
    }

    /// Distance each wheel rolled (left, right), metres: 2π r Δn / N.
    pub fn wheel_travel_m(&self, delta_ticks: [i64; 2]) -> [f64; 2] {
        let n = f64::from(self.ticks_per_revolution);
        [0, 1].map(|k| TAU * self.wheel_radius_m[k] * delta_ticks[k] as f64 / n)
    }

    /// The body-frame increment of the tick increments (see [`arc_increment`]).
    pub fn increment(&self, delta_ticks: [i64; 2]) -> Odometry {
        let [left_m, right_m] = self.wheel_travel_m(delta_ticks);
        arc_increment(left_m, right_m, self.track_m)
    }
}

/// The odometry increment of tick increments (left, right) of a differential drive, in the previous body
/// frame, by exact arc integration (see [`arc_increment`]). The inputs must be positive and finite (see
/// [`DiffDriveGeometry::new`], which checks them).
pub fn diff_drive_increment(
    delta_ticks: [i64; 2],
    ticks_per_rev: u32,
    wheel_radius_m: [f64; 2],
    track_m: f64,
) -> Odometry {
    DiffDriveGeometry {
        ticks_per_revolution: ticks_per_rev,
        wheel_radius_m,
        track_m,
    }
    .increment(delta_ticks)
}

/// Body-frame increment of wheel travels (left, right, metres) over a track (metres), assuming constant
/// wheel speeds in between, i.e. a circular arc:
/// d = (d_L + d_R)/2, Δθ = (d_R − d_L)/track,
/// dx = d · sinc(Δθ/2) · cos(Δθ/2), dy = d · sinc(Δθ/2) · sin(Δθ/2), with sinc(u) = sin(u)/u.
/// The chord of an arc of length d and turn Δθ has length d·sinc(Δθ/2) and points at Δθ/2.
pub fn arc_increment(left_m: f64, right_m: f64, track_m: f64) -> Odometry {
    let distance_m = 0.5 * (left_m + right_m);
    let dyaw_rad = (right_m - left_m) / track_m;
    let half = 0.5 * dyaw_rad;
    let chord_m = distance_m * sinc(half);
    Odometry {
        dx_m: chord_m * half.cos(),
        dy_m: chord_m * half.sin(),
        dyaw_rad,
    }
}

/// Signed path length (metres) of the circular arc that produces `increment`: the chord
/// √(dx² + dy²) divided by sinc(Δθ/2), negative when the increment points backwards (dx < 0).
/// For turns of π or more per increment the chord no longer determines the arc; the chord is returned.
pub fn arc_length_m(increment: &Odometry) -> f64 {
    let chord_m = increment.dx_m.hypot(increment.dy_m);
    let s = sinc(0.5 * increment.dyaw_rad);
    let length_m = if s > 1e-6 { chord_m / s } else { chord_m };
    if increment.dx_m < 0.0 {
        -length_m
    } else {
        length_m
    }
}

/// sin(u)/u, with its Taylor series near 0 so that sinc(0) = 1 exactly.
pub fn sinc(u: f64) -> f64 {
    if u.abs() < 1e-4 {
        1.0 - u * u / 6.0
    } else {
        u.sin() / u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use echoslam_slam::Pose2;
    use std::f64::consts::PI;

    const TRACK_M: f64 = 0.33;
    const RADIUS_M: f64 = 0.0975;

    fn assert_odometry(actual: Odometry, expected: Odometry, tol: f64) {
        assert!(
            (actual.dx_m - expected.dx_m).abs() <= tol
                && (actual.dy_m - expected.dy_m).abs() <= tol
                && (actual.dyaw_rad - expected.dyaw_rad).abs() <= tol,
            "{actual:?} vs {expected:?}"
        );
    }

    #[test]
    fn default_encoder_is_the_pioneer_and_zero_ticks_is_refused() {
        assert_eq!(EncoderConfig::default().ticks_per_revolution, 9850);
        let err = Encoder::new(&EncoderConfig {
            ticks_per_revolution: 0,
        })
        .expect_err("zero ticks");
        assert!(
            err.to_string().starts_with("encoder.ticks_per_revolution:"),
            "{err}"
        );
        let parsed: Result<EncoderConfig, _> = serde_json::from_str(r#"{"ticks_per_rev": 100}"#);
        assert!(parsed.is_err(), "unknown fields are refused");
    }

    #[test]
    fn one_revolution_is_ticks_per_revolution_ticks() {
        let encoder = Encoder::new(&EncoderConfig::default()).expect("valid");
        // Just past each whole revolution (floor of an exact multiple may land one tick low).
        for turns in [-3i64, -1, 1, 2, 1000] {
            let angle = turns as f64 * TAU * (1.0 + 1e-12);
            let expected = turns * 9850;
            assert_eq!(
                encoder.ticks(angle).expect("finite"),
                if turns > 0 { expected } else { expected - 1 }
            );
        }
        assert_eq!(encoder.ticks(0.0).expect("finite"), 0);
        // Just below zero is tick −1: floor, not truncation towards zero.
        assert_eq!(encoder.ticks(-1e-9).expect("finite"), -1);
    }

    #[test]
    fn quantisation_lags_by_less_than_one_tick() {
        let encoder = Encoder::new(&EncoderConfig {
            ticks_per_revolution: 500,
        })
        .expect("valid");
        let tick_rad = TAU / 500.0;
        let mut worst = 0.0f64;
        for k in 0..20_000 {
            let angle = (k as f64 * 0.012_345_6 - 123.0).sin() * 400.0 + k as f64 * 1e-3;
            let ticks = encoder.ticks(angle).expect("finite");
            let error = angle - encoder.angle_rad(ticks);
            // 0 ≤ error < one tick, up to the rounding of angle · N / 2π (|angle| ≤ 420 rad here).
            assert!(
                error >= -1e-12 && error < tick_rad + 1e-12,
                "angle {angle}: error {error}"
            );
            worst = worst.max(error);
        }
        // The bound is tight: some angle sits near the top of its tick.
        assert!(worst > 0.99 * tick_rad, "worst {worst} vs tick {tick_rad}");
        // Deterministic.
        assert_eq!(
            encoder.ticks(1.234_567).expect("finite"),
            encoder.ticks(1.234_567).expect("finite")
        );
    }

    #[test]
    fn non_finite_angles_are_errors() {
        let encoder = Encoder::new(&EncoderConfig::default()).expect("valid");
        for angle in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300] {
            assert!(
                matches!(encoder.ticks(angle), Err(OdometryError::BadAngle { .. })),
                "{angle}"
            );
        }
        assert!(encoder.ticks_pair([0.0, f64::NAN]).is_err());
    }

    #[test]
    fn straight_line_is_the_wheel_travel() {
        // One revolution of both wheels: 2π r forward, no turn.
        let inc = diff_drive_increment([9850, 9850], 9850, [RADIUS_M, RADIUS_M], TRACK_M);
        assert_odometry(
            inc,
            Odometry {
                dx_m: TAU * RADIUS_M,
                dy_m: 0.0,
                dyaw_rad: 0.0,
            },
            1e-15,
        );
        let back = diff_drive_increment([-4925, -4925], 9850, [RADIUS_M, RADIUS_M], TRACK_M);
        assert_odometry(
            back,
            Odometry {
                dx_m: -PI * RADIUS_M,
                dy_m: 0.0,
                dyaw_rad: 0.0,
            },
            1e-15,
        );
    }

    #[test]
    fn pure_rotation_turns_by_wheel_travel_over_half_track() {
        // Opposite wheel travels ±a turn the robot by 2a/track on the spot.
        let inc = diff_drive_increment([-1000, 1000], 9850, [RADIUS_M, RADIUS_M], TRACK_M);
        let a = TAU * RADIUS_M * 1000.0 / 9850.0;
        assert_odometry(
            inc,
            Odometry {
                dx_m: 0.0,
                dy_m: 0.0,
                dyaw_rad: 2.0 * a / TRACK_M,
            },
            1e-15,
        );
    }

    #[test]
    fn arcs_follow_a_circle_of_known_radius() {
        // Circle of radius R = 1.5 m counter-clockwise: left wheel on R − T/2, right on R + T/2.
        let radius = 1.5;
        for phi in [1e-6, 0.01, 0.5, PI / 2.0, 3.0] {
            let inc = arc_increment(
                (radius - TRACK_M / 2.0) * phi,
                (radius + TRACK_M / 2.0) * phi,
                TRACK_M,
            );
            let expected = Odometry {
                dx_m: radius * phi.sin(),
                dy_m: radius * (1.0 - phi.cos()),
                dyaw_rad: phi,
            };
            assert_odometry(inc, expected, 1e-14);
            assert!(
                (arc_length_m(&inc) - radius * phi).abs() < 1e-13,
                "arc length at {phi}"
            );
        }
        // 1000 small arcs compose to a full circle and back to the start.
        let step = TAU / 1000.0;
        let inc = arc_increment(
            (radius - TRACK_M / 2.0) * step,
            (radius + TRACK_M / 2.0) * step,
            TRACK_M,
        );
        let mut pose = Pose2::default();
        for k in 1..=1000 {
            pose = pose.moved_by(&inc);
            if k == 250 {
                assert!(
                    (pose.x_m - radius).abs() < 1e-12 && (pose.y_m - radius).abs() < 1e-12,
                    "{pose:?}"
                );
                assert!((pose.yaw_rad - PI / 2.0).abs() < 1e-12);
            }
        }
        assert!(
            pose.x_m.abs() < 1e-11 && pose.y_m.abs() < 1e-11 && pose.yaw_rad.abs() < 1e-11,
            "{pose:?}"
        );
    }

    #[test]
    fn unequal_radii_turn_towards_the_smaller_wheel() {
        // Same ticks, right wheel 1 % larger: Δθ = 0.01 · d_L / T counter-clockwise.
        let inc = diff_drive_increment([9850, 9850], 9850, [RADIUS_M, 1.01 * RADIUS_M], TRACK_M);
        let left = TAU * RADIUS_M;
        assert!((inc.dyaw_rad - 0.01 * left / TRACK_M).abs() < 1e-14);
    }

    #[test]
    fn geometry_refuses_bad_values_by_name() {
        assert!(DiffDriveGeometry::new(9850, [RADIUS_M, RADIUS_M], TRACK_M).is_ok());
        let err = DiffDriveGeometry::new(9850, [RADIUS_M, RADIUS_M], 0.0).expect_err("zero track");
        assert!(err.to_string().starts_with("track_m:"), "{err}");
        let err =
            DiffDriveGeometry::new(9850, [RADIUS_M, f64::NAN], TRACK_M).expect_err("NaN radius");
        assert!(
            err.to_string().starts_with("wheel_radius_m[right]:"),
            "{err}"
        );
        let err = DiffDriveGeometry::new(0, [RADIUS_M, RADIUS_M], TRACK_M).expect_err("zero ticks");
        assert!(
            err.to_string().starts_with("ticks_per_revolution:"),
            "{err}"
        );
    }
}
