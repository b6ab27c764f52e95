//! The baffled circular piston: its far-field directivity 2 J₁(ka sin θ)/(ka sin θ), the Bessel function
//! and jinc it needs, and the sphere means that normalise patterns to their directivity.

/// Time spread (× band spacing) of a piston's off-axis response beyond which [`super::BandPattern::arrivals`]
/// splits it into rim arrivals: below it the direct gain interpolates between band centres about as well
/// as the rim terms (`sensors/tests/piston_rim.rs` at 16 bands: −52 against −54 dB at 20°, −27 against
/// −56 dB at 45°).
pub const RIM_SPLIT_SPREAD: f64 = 0.08;

/// 2·J1(x)/x tabulated on [0, x_max] for linear interpolation (step 0.005: error below 4e−6).
#[derive(Clone, Debug)]
pub(super) struct JincTable {
    step: f64,
    values: Vec<f64>,
}

impl JincTable {
    const STEP: f64 = 0.005;

    pub(super) fn new(x_max: f64) -> Self {
        let n = (x_max / Self::STEP).ceil() as usize + 2;
        JincTable { step: Self::STEP, values: (0..n).map(|i| jinc(i as f64 * Self::STEP)).collect() }
    }

    #[inline]
    pub(super) fn at(&self, x: f64) -> f64 {
        let pos = x / self.step;
        let i = pos as usize;
        if i + 1 >= self.values.len() {
            return jinc(x);
        }
        let t = pos - i as f64;
        self.values[i] + t * (self.values[i + 1] - self.values[i])
    }
}

/// Sphere mean of `f(direction)`: midpoint rule in (elevation, azimuth) with cos(el) weights.
pub(crate) fn sphere_mean(n_elevation: usize, mut f: impl FnMut([f64; 3]) -> f64) -> f64 {
    use std::f64::consts::PI;
    let n_el = n_elevation.max(2);
    let n_az = 2 * n_el;
    let d_el = PI / n_el as f64;
    let d_az = 2.0 * PI / n_az as f64;
    let mut sum = 0.0;
    for i in 0..n_el {
        let el = -0.5 * PI + (i as f64 + 0.5) * d_el;
        let (se, ce) = el.sin_cos();
        let mut row = 0.0;
        for j in 0..n_az {
            let az = -PI + (j as f64 + 0.5) * d_az;
            let (sa, ca) = az.sin_cos();
            row += f([ce * ca, ce * sa, se]);
        }
        sum += row * ce * d_el * d_az;
    }
    sum / (4.0 * PI)
}

pub(super) fn normalised(d: [f64; 3]) -> [f64; 3] {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if n > 0.0 && n.is_finite() {
        [d[0] / n, d[1] / n, d[2] / n]
    } else {
        [1.0, 0.0, 0.0]
    }
}

/// Baffled piston amplitude gain √D · 2·J1(x)/x with x = k·a·sinθ, zero behind the baffle, where
/// D = (ka)² / (1 − J1(2ka)/(ka)) is the half-space piston directivity so the sphere mean of |g|² is 1.
pub(super) fn piston_amplitude(d: [f64; 3], f_hz: f64, radius_m: f64, wave_speed_m_s: f64) -> f64 {
    if d[0] < 0.0 {
        return 0.0;
    }
    let ka = 2.0 * std::f64::consts::PI * f_hz.abs() * radius_m / wave_speed_m_s;
    let directivity = piston_directivity(ka);
    let sin_theta = (d[1] * d[1] + d[2] * d[2]).sqrt().min(1.0);
    directivity.sqrt() * jinc(ka * sin_theta)
}

/// Directivity (power, linear) of a baffled circular piston with ka = k·radius radiating into a half-space.
pub fn piston_directivity(ka: f64) -> f64 {
    if ka < 1e-3 {
        // Limit ka → 0: uniform radiation into the half-space.
        return 2.0;
    }
    ka * ka / (1.0 - bessel_j1(2.0 * ka) / ka)
}

/// 2·J1(x)/x (1 at x = 0): the far-field amplitude of a uniform circular aperture.
pub fn jinc(x: f64) -> f64 {
    if x.abs() < 1e-6 {
        1.0 - x * x / 8.0
    } else {
        2.0 * bessel_j1(x) / x
    }
}

/// Bessel function of the first kind, order 1. Power series for |x| < 12 (about 1e-12 absolute),
/// Hankel asymptotic expansion beyond (Abramowitz & Stegun 9.2.5, 9.2.9, 9.2.10).
pub fn bessel_j1(x: f64) -> f64 {
    let ax = x.abs();
    let value = if ax < 12.0 {
        let h = 0.5 * ax;
        let h2 = h * h;
        let mut term = h;
        let mut sum = h;
        let mut k = 0.0f64;
        while k < 80.0 {
            k += 1.0;
            term *= -h2 / (k * (k + 1.0));
            sum += term;
            if term.abs() < 1e-17 * sum.abs().max(1e-300) {
                break;
            }
        }
        sum
    } else {
        // J1(x) = sqrt(2/(πx)) (P cos χ − Q sin χ), χ = x − 3π/4, μ = 4.
        let mu = 4.0;
        let z = 8.0 * ax;
        let mut p = 1.0;
        let mut q = 0.0;
        let mut term = 1.0f64;
        let mut k = 1.0f64;
        // term_k = Π_{j=1..k} (μ − (2j−1)²) / (k! (8x)^k); odd k feed Q, even k feed P, with alternating
        // signs; stop at the smallest term (the series is asymptotic).
        while k <= 40.0 {
            let next = term * (mu - (2.0 * k - 1.0).powi(2)) / (k * z);
            if next.abs() >= term.abs() || next == 0.0 {
                break;
            }
            term = next;
            let ki = k as i64;
            let sign = if ((ki - 1) / 2) % 2 == 0 { 1.0 } else { -1.0 };
            if ki % 2 == 1 {
                q += sign * term;
            } else {
                p -= sign * term;
            }
            if term.abs() < 1e-17 {
                break;
            }
            k += 1.0;
        }
        let chi = ax - 0.75 * std::f64::consts::PI;
        (2.0 / (std::f64::consts::PI * ax)).sqrt() * (p * chi.cos() - q * chi.sin())
    };
    if x < 0.0 {
        -value
    } else {
        value
    }
}
