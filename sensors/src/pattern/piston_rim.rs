//! The baffled piston's far field as two rim arrivals with smooth spectra.
//!
//! Off axis at angle θ the piston's impulse response is the half-ellipse (2/(πT))·√(1 − (t/T)²),
//! |t| < T = a·sinθ/c: its spectrum 2·J1(x)/x, x = 2πfT, oscillates with a period 1/T in frequency that a
//! band interpolation must resolve. Written with the Hankel functions H1⁽¹,²⁾ = J1 ± jY1,
//! 2·J1(x)/x = A(x)·e^{+jx} + conj(A(x))·e^{−jx}, A(x) = H1⁽¹⁾(x)·e^{−jx}/x,
//! it is the sum of two arrivals, from the near rim T early and from the far rim T late, whose amplitude
//! A(x) ≈ √(2/(πx³))·e^{−j3π/4} varies slowly with frequency: interpolated between band centres these
//! converge at the band spacing that suits the path's other factors, whatever θ.

use super::bessel_j1;
use rustfft::num_complex::Complex64;
use std::f64::consts::PI;

/// A(x) = H1⁽¹⁾(x)·e^{−jx}/x for x > 0: the power series of J1 and Y1 (A&S 9.1.10–11) below 12,
/// Hankel's asymptotic expansion with the oscillation taken out (A&S 9.2.7) above.
pub fn rim_amplitude(x: f64) -> Complex64 {
    if x < SERIES_BELOW {
        let h = Complex64::new(bessel_j1(x), bessel_y1_series(x));
        h * Complex64::from_polar(1.0 / x, -x)
    } else {
        rim_amplitude_asymptotic(x)
    }
}

/// Below this argument the power series is used (above it the asymptotic series is below 1e-11).
const SERIES_BELOW: f64 = 12.0;

/// Y1 by its power series (A&S 9.1.11 with n = 1), for 0 < x < 12 (about 1e-11 absolute at 12).
fn bessel_y1_series(x: f64) -> f64 {
    const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;
    let h = 0.5 * x;
    let q = -h * h;
    // Σ_k (ψ(k+1) + ψ(k+2)) q^k / (k!(k+1)!), ψ(1) = −γ, ψ(n+1) = ψ(n) + 1/n.
    let mut psi_k1 = -EULER_GAMMA;
    let mut psi_k2 = 1.0 - EULER_GAMMA;
    let mut term = 1.0;
    let mut sum = psi_k1 + psi_k2;
    for k in 1..80 {
        let kf = k as f64;
        term *= q / (kf * (kf + 1.0));
        psi_k1 += 1.0 / kf;
        psi_k2 += 1.0 / (kf + 1.0);
        let add = term * (psi_k1 + psi_k2);
        sum += add;
        if add.abs() < 1e-17 * sum.abs().max(1e-300) {
            break;
        }
    }
    (2.0 / PI) * bessel_j1(x) * h.ln() - 2.0 / (PI * x) - (h / PI) * sum
}

/// A(x) = √(2/(πx))·e^{−j3π/4}/x · Σ_k j^k a_k / x^k, a_k = Π_{m=1..k} (4 − (2m−1)²) / (k!·8^k),
/// summed to its smallest term.
fn rim_amplitude_asymptotic(x: f64) -> Complex64 {
    let mut sum = Complex64::new(1.0, 0.0);
    let mut term = Complex64::new(1.0, 0.0);
    let mut last = f64::INFINITY;
    for k in 1..60 {
        let kf = k as f64;
        let next = term * Complex64::new(0.0, (4.0 - (2.0 * kf - 1.0).powi(2)) / (kf * 8.0 * x));
        let size = next.norm();
        if size >= last || size == 0.0 {
            break;
        }
        last = size;
        term = next;
        sum += term;
        if size < 1e-17 {
            break;
        }
    }
    sum * Complex64::from_polar((2.0 / (PI * x)).sqrt() / x, -0.75 * PI)
}

/// [`rim_amplitude`] tabulated on [`RimTable::X_MIN`, x_max] for linear interpolation (step 0.005:
/// relative error below 2e−5, the largest at x = 1).
#[derive(Clone, Debug)]
pub struct RimTable {
    values: Vec<Complex64>,
}

impl RimTable {
    /// Smallest argument the split is used at: below it the two rim terms grow as 1/x² and cancel.
    pub const X_MIN: f64 = 1.0;
    const STEP: f64 = 0.005;

    /// A table up to `x_max`.
    pub fn new(x_max: f64) -> Self {
        let n = ((x_max - Self::X_MIN).max(0.0) / Self::STEP).ceil() as usize + 2;
        RimTable { values: (0..n).map(|i| rim_amplitude(Self::X_MIN + i as f64 * Self::STEP)).collect() }
    }

    /// A(x) for x ≥ [`RimTable::X_MIN`] (direct evaluation beyond the table).
    #[inline]
    pub fn at(&self, x: f64) -> Complex64 {
        let pos = (x - Self::X_MIN) / Self::STEP;
        let i = pos as usize;
        if !(pos >= 0.0) || i + 1 >= self.values.len() {
            return rim_amplitude(x);
        }
        let t = pos - i as f64;
        self.values[i] + (self.values[i + 1] - self.values[i]) * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pattern::jinc;

    #[test]
    fn bessel_y1_matches_tabulated_values() {
        // scipy.special.y1.
        for (x, y) in [(1.0, -0.781_212_821_300_288_8), (2.5, 0.145_918_137_966_785_77), (5.0, 0.147_863_143_391_226_9), (10.0, 0.249_015_424_206_953_88), (11.9, -0.034_711_498_334_030_43)] {
            assert!((bessel_y1_series(x) - y).abs() < 1e-10, "Y1({x}) = {} expected {y}", bessel_y1_series(x));
        }
    }

    #[test]
    fn rim_amplitude_matches_the_hankel_function() {
        // scipy: hankel1(1, x)·exp(−jx)/x.
        for (x, re, im) in [
            (1.0, -0.419_607_575_907_496_2, -0.792_380_888_474_382),
            (5.0, -0.046_942_274_321_439_575, -0.054_436_080_901_170_89),
            (11.9, -0.013_322_728_195_921_675, -0.014_187_287_602_655_804),
            (12.1, -0.013_000_366_940_477_4, -0.013_829_693_159_401_224),
            (35.0, -0.002_695_800_405_333_173, -0.002_754_174_408_541_061_5),
        ] {
            let a = rim_amplitude(x);
            assert!((a - Complex64::new(re, im)).norm() < 1e-11 * (re * re + im * im).sqrt().max(1e-3) * 100.0, "A({x}) = {a}");
        }
    }

    /// The two rim terms add up to the piston's 2·J1(x)/x, directly and from the table.
    #[test]
    fn rim_terms_sum_to_the_jinc() {
        let table = RimTable::new(40.0);
        let mut worst_table: f64 = 0.0;
        for i in 0..4000 {
            let x = RimTable::X_MIN + i as f64 * 0.00971;
            let sum = |a: Complex64| 2.0 * (a * Complex64::from_polar(1.0, x)).re;
            assert!((sum(rim_amplitude(x)) - jinc(x)).abs() < 1e-10, "x {x}");
            worst_table = worst_table.max((table.at(x) - rim_amplitude(x)).norm() / rim_amplitude(x).norm());
        }
        assert!(worst_table < 2e-5, "table error {worst_table:.2e}");
    }
}
