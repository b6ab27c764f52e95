//! Plane angles.

use std::f64::consts::{PI, TAU};

/// Wraps an angle to (−π, π] radians. Angles already in range come back bit for bit.
#[inline]
pub fn wrap_angle_rad(angle_rad: f64) -> f64 {
    // Fast path for angles at most one turn out, the sums and differences of wrapped angles that map
    // relaxation and pose composition produce (one subtraction, no fmod).
    let in_range = |a: f64| a > -PI && a <= PI;
    if in_range(angle_rad) {
        return angle_rad;
    }
    let once = if angle_rad > 0.0 { angle_rad - TAU } else { angle_rad + TAU };
    if in_range(once) {
        return once;
    }
    let mut a = angle_rad.rem_euclid(TAU);
    if a > PI {
        a -= TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapped_angles_lie_in_the_half_open_interval_and_keep_their_direction() {
        assert_eq!(wrap_angle_rad(PI), PI);
        assert_eq!(wrap_angle_rad(-PI), PI);
        assert_eq!(wrap_angle_rad(0.25), 0.25);
        assert_eq!(wrap_angle_rad(-0.25), -0.25);
        assert!(wrap_angle_rad(f64::NAN).is_nan());
        // Every path (in range, one turn out, many turns out) against the direction it stands for.
        for k in -4000..=4000 {
            let a = k as f64 * 0.01;
            let w = wrap_angle_rad(a);
            assert!(w > -PI && w <= PI, "{a} → {w}");
            assert!((w.sin() - a.sin()).abs() < 1e-12 && (w.cos() - a.cos()).abs() < 1e-12, "{a} → {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-12, "{a} → {w}: not whole turns");
        }
    }
}
