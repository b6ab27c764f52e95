//! The elliptical Gaussian main lobe with a uniform floor, the floor solved so that the sphere mean of the
//! power is 1 at the configured peak gain (solved shapes kept for the life of the process).

use super::*;

/// Elliptical Gaussian main lobe around +x plus a uniform floor, normalised to sphere mean 1.
///
/// Power P = G·[(1 − b)·exp(−c·(θ/h(ψ))²) + b], θ = angle off boresight, ψ = atan2(z, y) the angle
/// around the boresight, h(ψ) = 1/√((cos ψ/h_az)² + (sin ψ/h_el)²) the elliptical half-width. c makes
/// P = G/2 at θ = h(ψ) (so the −3 dB widths in both principal planes are exact) and b makes the sphere
/// mean of P equal to 1 at the configured peak G.
#[derive(Clone, Copy, Debug)]
pub(super) struct BeamShape {
    peak_gain: f64,
    floor: f64,
    c: f64,
    inv_half_az2: f64,
    inv_half_el2: f64,
}

impl BeamShape {
    /// The shape for these widths and gain. The floor's fixed-point iteration takes up to 30 sphere means
    /// of 64 800 points (tens of ms), and configs are validated and built several times per run, so solved
    /// shapes are kept for the life of the process (keyed by the exact bits of the three parameters; the
    /// result is a pure function of them).
    pub(super) fn new(az_bw_deg: f64, el_bw_deg: f64, gain_dbi: f64, field: &str) -> Result<BeamShape, ConfigError> {
        use std::collections::HashMap;
        use std::sync::{Mutex, OnceLock};
        static SOLVED: OnceLock<Mutex<HashMap<[u64; 3], BeamShape>>> = OnceLock::new();
        let key = [az_bw_deg.to_bits(), el_bw_deg.to_bits(), gain_dbi.to_bits()];
        let solved = SOLVED.get_or_init(|| Mutex::new(HashMap::new()));
        if let Some(shape) = solved.lock().ok().and_then(|m| m.get(&key).copied()) {
            return Ok(shape);
        }
        let shape = Self::solve(az_bw_deg, el_bw_deg, gain_dbi, field)?;
        if let Ok(mut m) = solved.lock() {
            m.insert(key, shape);
        }
        Ok(shape)
    }

    pub(super) fn solve(az_bw_deg: f64, el_bw_deg: f64, gain_dbi: f64, field: &str) -> Result<BeamShape, ConfigError> {
        let peak_gain = 10f64.powf(gain_dbi / 10.0);
        let ha = 0.5 * az_bw_deg.to_radians();
        let he = 0.5 * el_bw_deg.to_radians();
        let mut shape =
            BeamShape { peak_gain, floor: 0.0, c: std::f64::consts::LN_2, inv_half_az2: 1.0 / (ha * ha), inv_half_el2: 1.0 / (he * he) };
        // Fixed-point iteration on the floor b: b = (1/G − m(b)) / (1 − m(b)), m = sphere mean of the lobe.
        for _ in 0..30 {
            let m = sphere_mean(180, |d| shape.lobe(d));
            let b = (1.0 / peak_gain - m) / (1.0 - m);
            if !(0.0..0.5).contains(&b) || !b.is_finite() {
                let max_dbi = 10.0 * (1.0 / m).log10();
                return Err(ConfigError::new(
                    format!("{field}.gain_dbi"),
                    format!(
                        "{gain_dbi} dBi is not reachable with −3 dB widths {az_bw_deg}° × {el_bw_deg}° \
                         (a lossless beam of these widths has at most {max_dbi:.2} dBi and needs a side-lobe floor below −3 dB)"
                    ),
                ));
            }
            let converged = (b - shape.floor).abs() < 1e-12;
            shape.floor = b;
            shape.c = -((0.5 - b) / (1.0 - b)).ln();
            if converged {
                break;
            }
        }
        Ok(shape)
    }

    /// Unit-peak main lobe exp(−c (θ/h(ψ))²).
    pub(super) fn lobe(&self, d: [f64; 3]) -> f64 {
        let lateral2 = d[1] * d[1] + d[2] * d[2];
        let theta = lateral2.sqrt().atan2(d[0]);
        if lateral2 <= 0.0 {
            return if d[0] >= 0.0 { 1.0 } else { (-self.c * theta * theta * self.inv_half_az2).exp() };
        }
        // (θ/h)² = θ² (cos²ψ/h_az² + sin²ψ/h_el²), cos ψ = y/ρ, sin ψ = z/ρ.
        let q = theta * theta * (d[1] * d[1] * self.inv_half_az2 + d[2] * d[2] * self.inv_half_el2) / lateral2;
        (-self.c * q).exp()
    }

    pub(super) fn power(&self, d: [f64; 3]) -> f64 {
        self.peak_gain * ((1.0 - self.floor) * self.lobe(d) + self.floor)
    }
}
