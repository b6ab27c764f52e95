//! The complex transfer of one path at one frequency, as used by synthesis.
//!
//! H(f) = (diffuse_weight · divergence / length) × Π surface coefficients(f) × Π aperture factors(f) ×
//! air absorption(f, length). Amplitude is relative to the free-field amplitude at 1 m (a direct path of
//! length r gives 1/r). The propagation delay term exp(−j2πf·delay_s) is NOT included: synthesis applies
//! `delay_s`. Emitter and receiver patterns are not included either: the engine multiplies them in from
//! `departure_local` and `arrival_local`.

use super::{InteractionKind, Path};
use crate::medium::{AirAbsorption, Medium, WaveKind};
use crate::surface::{
    acoustic_reflection, radio_crossing, radio_reflection, radio_roughness_specular_factor,
    Polarization,
};
use echoslam_worlds::{AcousticProperties, RadioProperties, World};
use rustfft::num_complex::Complex64;

/// Physical-optics aperture of a specular reflection on a finite planar face, in the Fresnel
/// (quadratic-phase) approximation: the face is replaced by the rectangle spanned by its chords through
/// the specular point along (u, in the plane of incidence) and across (v) the plane of incidence, shrunk to
/// the face's area when the face is smaller than that rectangle. With ν = x·√(2q f / c),
/// q_u = cos²θ (1/r1 + 1/r2) and q_v = 1/r1 + 1/r2 (r1, r2 unfolded distances to the image source and the
/// receiver), the Kirchhoff integral over the face relative to the image-source field is
/// F = Π_{u,v} [E(ν₂) − E(ν₁)] / (1 − j), E(x) = ∫₀ˣ e^{−jπt²/2} dt = C(x) − jS(x).
/// F → 1 for faces much larger than the first Fresnel zone (image source, R/(2d) monostatic) and
/// F → j·A·cosθ·(1/r1 + 1/r2)/λ for small plates, which is the radar cross-section σ = 4πA²/λ² at normal
/// incidence.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FresnelAperture {
    /// Chord ends along u, scaled by √(2 q_u): [x₁, x₂]·√(2q_u), √m.
    pub u_edges_sqrt_m: [f64; 2],
    /// Chord ends along v, scaled by √(2 q_v), √m.
    pub v_edges_sqrt_m: [f64; 2],
}

impl FresnelAperture {
    /// The complex aperture factor F at `f_hz` for propagation speed `speed_m_s`.
    #[inline]
    pub fn factor(&self, f_hz: f64, speed_m_s: f64) -> Complex64 {
        let s = (f_hz / speed_m_s).sqrt();
        let one_d = |e: [f64; 2]| fresnel_e(e[1] * s) - fresnel_e(e[0] * s);
        // 1/(1 − j)² = j/2.
        one_d(self.u_edges_sqrt_m) * one_d(self.v_edges_sqrt_m) * Complex64::new(0.0, 0.5)
    }
}

/// E(x) = C(x) − jS(x) = ∫₀ˣ e^{−jπt²/2} dt: power series for |x| ≤ 3.3, asymptotic expansion of the
/// auxiliary functions above, each summed to its smallest term (absolute error below 1e-8).
pub fn fresnel_e(x: f64) -> Complex64 {
    let ax = x.abs();
    let value = if ax <= 3.3 {
        // E(x) = Σ (−jπ/2)ⁿ x^{2n+1} / (n! (2n+1)).
        let z = Complex64::new(0.0, -std::f64::consts::FRAC_PI_2 * ax * ax);
        let mut term = Complex64::new(ax, 0.0); // x · zⁿ / n!
        let mut sum = term;
        for n in 1..90 {
            term = term * z / n as f64;
            let contribution = term / (2 * n + 1) as f64;
            sum += contribution;
            if contribution.norm() < 1e-17 {
                break;
            }
        }
        sum
    } else {
        // C = ½ + f sin(πx²/2) − g cos(πx²/2), S = ½ − f cos(πx²/2) − g sin(πx²/2) (A&S 7.3.9–10), with
        // f ~ (1/πx) Σ (−1)ⁿ (4n−1)!!/w²ⁿ and g ~ (1/π²x³) Σ (−1)ⁿ (4n+1)!!/w²ⁿ, w = πx² (A&S 7.3.27–28).
        let w = std::f64::consts::PI * ax * ax;
        let inv_w2 = 1.0 / (w * w);
        let asymptotic = |first_odd: f64| {
            // Terms t_n = (−1)ⁿ Π_{k<2n} (first_odd + 2k) / w²ⁿ, summed while they shrink.
            let (mut term, mut sum, mut previous) = (1.0f64, 1.0f64, f64::INFINITY);
            for n in 1..40 {
                let a = first_odd + 4.0 * (n - 1) as f64;
                term *= -(a * (a + 2.0)) * inv_w2;
                if term.abs() >= previous || term.abs() < 1e-18 {
                    break;
                }
                previous = term.abs();
                sum += term;
            }
            sum
        };
        let f = asymptotic(1.0) / (std::f64::consts::PI * ax);
        let g = asymptotic(3.0) / (std::f64::consts::PI * std::f64::consts::PI * ax * ax * ax);
        let (sn, cs) = (0.5 * w).sin_cos();
        Complex64::new(0.5 + f * sn - g * cs, -(0.5 - f * cs - g * sn))
    };
    if x < 0.0 {
        -value
    } else {
        value
    }
}

#[derive(Clone, Copy, Debug)]
enum Term<'a> {
    AcousticSpecular(&'a AcousticProperties),
    AcousticDiffuse(&'a AcousticProperties),
    RadioSpecular(&'a RadioProperties, f64),
    RadioDiffuse(&'a RadioProperties, f64),
    RadioCrossing(&'a RadioProperties, f64, f64),
    Aperture(FresnelAperture),
    /// Sound through walls is not modelled: such a path carries nothing.
    Blocked,
}

/// A path's transfer prepared for evaluation at many frequencies: materials looked up and the
/// frequency-independent factors multiplied once; `at(f_hz)` costs a few interpolations, Fresnel
/// coefficients and exponentials per interaction.
#[derive(Clone, Debug)]
pub struct PathResponse<'a> {
    /// diffuse_weight · divergence / length (relative to 1 m).
    geometric_amplitude: f64,
    length_m: f64,
    speed_m_s: f64,
    air: Option<AirAbsorption>,
    polarization: Polarization,
    terms: Vec<Term<'a>>,
}

impl<'a> PathResponse<'a> {
    /// Prepares `path` over `world` in `medium` for `wave`, radio coefficients with the mean polarisation.
    pub fn new(path: &Path, world: &'a World, medium: &Medium, wave: WaveKind) -> Self {
        Self::with_polarization(path, world, medium, wave, Polarization::Mean)
    }

    /// As [`PathResponse::new`] with an explicit radio polarisation.
    pub fn with_polarization(
        path: &Path,
        world: &'a World,
        medium: &Medium,
        wave: WaveKind,
        polarization: Polarization,
    ) -> Self {
        let mut terms = Vec::with_capacity(path.interactions.len() + 2);
        for interaction in &path.interactions {
            let Some(material) = world.materials.get(interaction.material as usize) else {
                terms.push(Term::Blocked);
                continue;
            };
            let theta = interaction.incidence_rad;
            terms.push(match (wave, interaction.kind) {
                (WaveKind::Acoustic, InteractionKind::Specular) => {
                    Term::AcousticSpecular(&material.acoustic)
                }
                (WaveKind::Acoustic, InteractionKind::Diffuse) => {
                    Term::AcousticDiffuse(&material.acoustic)
                }
                (WaveKind::Acoustic, InteractionKind::Transmission) => Term::Blocked,
                (WaveKind::Radio, InteractionKind::Specular) => {
                    Term::RadioSpecular(&material.radio, theta)
                }
                (WaveKind::Radio, InteractionKind::Diffuse) => {
                    Term::RadioDiffuse(&material.radio, theta)
                }
                (WaveKind::Radio, InteractionKind::Transmission) => {
                    Term::RadioCrossing(&material.radio, theta, interaction.inside_material_m)
                }
            });
            if let Some(aperture) = interaction.aperture {
                terms.push(Term::Aperture(aperture));
            }
        }
        let length_m = path.length_m.max(1e-9);
        PathResponse {
            geometric_amplitude: path.diffuse_weight * path.divergence / length_m,
            length_m,
            speed_m_s: medium.speed_m_s(wave),
            air: (wave == WaveKind::Acoustic).then(|| medium.air()),
            polarization,
            terms,
        }
    }

    /// The complex transfer at `f_hz` (see the module documentation for what it includes).
    pub fn at(&self, f_hz: f64) -> Complex64 {
        let mut h = Complex64::new(self.geometric_amplitude, 0.0);
        if let Some(air) = &self.air {
            h *= air.amplitude_factor(f_hz, self.length_m);
        }
        for term in &self.terms {
            match *term {
                Term::AcousticSpecular(m) => h *= acoustic_reflection(m, f_hz).specular,
                Term::AcousticDiffuse(m) => h *= acoustic_reflection(m, f_hz).diffuse,
                Term::RadioSpecular(m, theta) => {
                    h *= radio_reflection(m, f_hz, theta, self.polarization)
                        * radio_roughness_specular_factor(m, f_hz, theta)
                }
                Term::RadioDiffuse(m, theta) => {
                    let rho = radio_roughness_specular_factor(m, f_hz, theta);
                    h *= radio_reflection(m, f_hz, theta, self.polarization)
                        * (1.0 - rho * rho).max(0.0).sqrt()
                }
                Term::RadioCrossing(m, theta, inside_m) => {
                    h *= radio_crossing(m, f_hz, theta, inside_m, self.polarization)
                }
                Term::Aperture(a) => h *= a.factor(f_hz, self.speed_m_s),
                Term::Blocked => return Complex64::new(0.0, 0.0),
            }
        }
        h
    }

    /// Evaluates [`PathResponse::at`] at every frequency of `f_hz` into `out` (same length; extra entries of
    /// the longer slice are left untouched).
    pub fn fill(&self, f_hz: &[f64], out: &mut [Complex64]) {
        for (o, &f) in out.iter_mut().zip(f_hz) {
            *o = self.at(f);
        }
    }
}

/// The complex transfer of `path` at `f_hz`: spherical spreading (1/length re 1 m) × surface coefficients
/// (acoustic band model or radio Fresnel, mean polarisation) × finite-face aperture and curved-surface
/// divergence × air absorption (sound only) × diffuse weight. Excludes the delay phase and the antenna /
/// pinna patterns. For many frequencies build a [`PathResponse`] once instead.
pub fn path_transfer(
    path: &Path,
    world: &World,
    medium: &Medium,
    wave: WaveKind,
    f_hz: f64,
) -> Complex64 {
    PathResponse::new(path, world, medium, wave).at(f_hz)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Trapezoid-free reference: E(x) by Simpson integration of e^{−jπt²/2}.
    fn simpson(x: f64) -> Complex64 {
        let n = 200_000;
        let h = x / n as f64;
        let f = |t: f64| Complex64::new(0.0, -std::f64::consts::FRAC_PI_2 * t * t).exp();
        let mut s = f(0.0) + f(x);
        for i in 1..n {
            s += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * (h / 3.0)
    }

    #[test]
    fn fresnel_integral_matches_quadrature_and_limits() {
        for x in [0.1, 0.7, 1.5, 3.0, 3.29, 3.31, 4.5, 6.0, 11.0, -2.5] {
            let e = fresnel_e(x);
            let r = simpson(x);
            assert!((e - r).norm() < 1e-8, "E({x}) = {e}, quadrature {r}");
        }
        // E(∞) = (1 − j)/2.
        let far = fresnel_e(1e4);
        assert!((far - Complex64::new(0.5, -0.5)).norm() < 1e-4);
    }

    #[test]
    fn aperture_tends_to_one_for_large_faces_and_to_plate_for_small() {
        let c = 343.0;
        let f = 40e3;
        let d = 2.0; // monostatic normal incidence at 2 m: q = 2/d in both directions
        let scale = (2.0f64 * 2.0 / d).sqrt();
        let big = FresnelAperture {
            u_edges_sqrt_m: [-50.0 * scale, 50.0 * scale],
            v_edges_sqrt_m: [-50.0 * scale, 50.0 * scale],
        };
        let fb = big.factor(f, c);
        assert!(
            (fb.norm() - 1.0).abs() < 0.01,
            "large face |F| = {}",
            fb.norm()
        );
        let a = 0.002; // 2 mm half-width: far smaller than the Fresnel zone
        let small = FresnelAperture {
            u_edges_sqrt_m: [-a * scale, a * scale],
            v_edges_sqrt_m: [-a * scale, a * scale],
        };
        let area = (2.0 * a) * (2.0 * a);
        let expected = 2.0 * area / ((c / f) * d); // A (1/r1 + 1/r2)/λ with r1 = r2 = d
        let fs = small.factor(f, c);
        assert!(
            (fs.norm() / expected - 1.0).abs() < 1e-3,
            "{} vs {expected}",
            fs.norm()
        );
        assert!(
            fs.re.abs() < 1e-3 * fs.im.abs(),
            "small-plate PO field is in quadrature: {fs}"
        );
    }
}
