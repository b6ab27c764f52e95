//! The elliptical Gaussian main lobe with a uniform floor, the floor solved so that the sphere mean of the
//! power is 1 at the configured peak gain .

use super::*;

/// Elliptical Gaussian main lobe around +x plus a uniform floor, normalised to sphere mean 1.
///
/// Power P = G·[(1 − b)·exp(−c·(θ/h(ψ))²) + b], θ = angle off boresight, ψ = atan2(z, y) the angle
/// around the boresight, h(ψ) = 1/√((cos ψ/h_az)² + (sin ψ/h_el)²) the elliptical half-width. c makes
/// P = G/2 at θ = h(ψ) (so the −3 dB widths in both principal planes are exact) and b makes the sphere
/// mean of P equal to 1 at the configured peak G.
#[derive(Clone, Copy, Debug)]
pub(super) struct BeamShape {
    pub(super) peak_gain: f64,
    pub(super) floor: f64,
    pub(super) c: f64,
    pub(super) inv_half_az2: f64,
    pub(super) inv_half_el2: f64,
}

impl BeamShape {
    /// The shape for these widths and gain: the floor by fixed-point iteration on sphere means of the
    /// lobe over 64 800 directions. The lobe is exp(−c·q(d)) with q independent of c, so q is evaluated
    /// once per direction and each iteration costs one exponential per direction.
    pub(super) fn new(az_bw_deg: f64, el_bw_deg: f64, gain_dbi: f64, field: &str) -> Result<BeamShape, ConfigError> {
        let peak_gain = 10f64.powf(gain_dbi / 10.0);
        let ha = 0.5 * az_bw_deg.to_radians();
        let he = 0.5 * el_bw_deg.to_radians();
        let mut shape =
            BeamShape { peak_gain, floor: 0.0, c: std::f64::consts::LN_2, inv_half_az2: 1.0 / (ha * ha), inv_half_el2: 1.0 / (he * he) };
        let grid = LobeGrid::new(&shape);
        // Fixed-point iteration on the floor b: b = (1/G − m(b)) / (1 − m(b)), m = sphere mean of the lobe.
        for _ in 0..30 {
            let m = grid.mean(shape.c);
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

    /// The lobe's exponent per unit c towards `d` off the boresight axis (`d` not on it).
    fn exponent_per_c(&self, d: [f64; 3]) -> f64 {
        let lateral2 = d[1] * d[1] + d[2] * d[2];
        let theta = lateral2.sqrt().atan2(d[0]);
        theta * theta * (d[1] * d[1] * self.inv_half_az2 + d[2] * d[2] * self.inv_half_el2) / lateral2
    }

    /// Unit-peak main lobe exp(−c (θ/h(ψ))²).
    pub(super) fn lobe(&self, d: [f64; 3]) -> f64 {
        let lateral2 = d[1] * d[1] + d[2] * d[2];
        let theta = lateral2.sqrt().atan2(d[0]);
        if lateral2 <= 0.0 {
            return if d[0] >= 0.0 { 1.0 } else { (-self.c * theta * theta * self.inv_half_az2).exp() };
        }
        // (θ/h)² = θ² (cos²ψ/h_az² + sin²ψ/h_el²), cos ψ = y/ρ, sin ψ = z/ρ.
        (-self.c * self.exponent_per_c(d)).exp()
    }

    pub(super) fn power(&self, d: [f64; 3]) -> f64 {
        self.peak_gain * ((1.0 - self.floor) * self.lobe(d) + self.floor)
    }
}

/// The lobe's exponents per unit c on [`sphere_mean`]'s grid of 180 elevations, with each row's weight,
/// so that the sphere mean for any c sums the same terms in the same order as `sphere_mean` would.
pub(super) struct LobeGrid {
    /// Per elevation row: cos(elevation).
    row_cosines: Vec<f64>,
    /// The grid's steps in elevation and azimuth, rad.
    d_el: f64,
    d_az: f64,
    /// Row-major: the exponent per unit c of each direction.
    exponents: Vec<f64>,
}

impl LobeGrid {
    const ELEVATIONS: usize = 180;

    pub(super) fn new(shape: &BeamShape) -> LobeGrid {
        use std::f64::consts::PI;
        let n_el = Self::ELEVATIONS;
        let (d_el, d_az) = (PI / n_el as f64, 2.0 * PI / (2 * n_el) as f64);
        let mut exponents = Vec::with_capacity(2 * n_el * n_el);
        sphere_mean(n_el, |d| {
            exponents.push(shape.exponent_per_c(d));
            0.0
        });
        let row_cosines = (0..n_el).map(|i| (-0.5 * PI + (i as f64 + 0.5) * d_el).sin_cos().1).collect();
        LobeGrid { row_cosines, d_el, d_az, exponents }
    }

    /// Sphere mean of exp(−c·q) (as `sphere_mean(180, |d| lobe(d))` for the shape with this c).
    pub(super) fn mean(&self, c: f64) -> f64 {
        let n_az = 2 * Self::ELEVATIONS;
        let sum: f64 = self
            .row_cosines
            .iter()
            .zip(self.exponents.chunks_exact(n_az))
            .fold(0.0, |sum, (ce, row)| sum + row.iter().fold(0.0, |r, q| r + (-c * q).exp()) * ce * self.d_el * self.d_az);
        sum / (4.0 * std::f64::consts::PI)
    }
}
