//! The complex transfer of one path at one frequency, as used by synthesis.
//!
//! H(f) = (diffuse_weight · divergence / length) × Π surface coefficients(f) × Π aperture factors(f) ×
//! air absorption(f, length). Amplitude is relative to the free-field amplitude at 1 m (a direct path of
//! length r gives 1/r). The propagation delay term exp(−j2πf·delay_s) is NOT included: synthesis applies
//! `delay_s`. Emitter and receiver patterns are not included either: the engine multiplies them in from
//! `departure_local` and `arrival_local`.

use super::{InteractionKind, Path};
use crate::medium::{AirAbsorption, Medium, WaveKind};
use crate::medium::SPEED_OF_LIGHT_M_S;
use crate::surface::{
    acoustic_reflection, complex_permittivity, multiply_crossings, multiply_reflections, radio_crossing,
    radio_reflection, radio_roughness_specular_factor, roughness_exponent, slab_exponent_per_m,
    AcousticReflection, Polarization,
};
use crate::arrivals::Arrivals;
use echoslam_numerics::exp::exp_batch;
use echoslam_worlds::{AcousticProperties, RadioProperties, World};
use rustfft::num_complex::Complex64;

use super::fresnel::{edge_amplitude_tabulated, fresnel_e, fresnel_e_batch};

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
        self.factor_at_scale((f_hz / speed_m_s).sqrt())
    }

    /// [`FresnelAperture::factor`] for the scale s = √(f / speed), 1/√m.
    #[inline]
    pub fn factor_at_scale(&self, s: f64) -> Complex64 {
        let one_d = |e: [f64; 2]| fresnel_e(e[1] * s) - fresnel_e(e[0] * s);
        // 1/(1 − j)² = j/2.
        one_d(self.u_edges_sqrt_m) * one_d(self.v_edges_sqrt_m) * Complex64::new(0.0, 0.5)
    }

    /// Multiplies each element of `out` by [`FresnelAperture::factor_at_scale`] at the scale of the same
    /// index (the shorter sets the count), bit for bit, with the Fresnel integrals of a block of scales
    /// taken at once ([`fresnel_e_batch`]).
    pub fn multiply_factors_at_scales(&self, scales: &[f64], out: &mut [Complex64]) {
        const BLOCK: usize = 16;
        let [u0, u1] = self.u_edges_sqrt_m;
        let [v0, v1] = self.v_edges_sqrt_m;
        for (scales, out) in scales.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
            let n = scales.len().min(out.len());
            let mut x = [0.0; 4 * BLOCK];
            for (x, &s) in x.chunks_exact_mut(4).zip(&scales[..n]) {
                x.copy_from_slice(&[u1 * s, u0 * s, v1 * s, v0 * s]);
            }
            let mut e = [Complex64::new(0.0, 0.0); 4 * BLOCK];
            fresnel_e_batch(&x[..4 * n], &mut e[..4 * n]);
            for (o, e) in out[..n].iter_mut().zip(e.chunks_exact(4)) {
                *o *= (e[0] - e[1]) * (e[2] - e[3]) * Complex64::new(0.0, 0.5);
            }
        }
    }
}

impl FresnelAperture {
    /// The factor as arrivals at the scales `scales` (√(f/speed) per frequency, `speed_m_s` the wave
    /// speed). Each 1-D factor E(ν₂) − E(ν₁), ν = x·s, is written at the frequencies where an edge's
    /// |ν| reaches 2·[`FRESNEL_EDGE_SPLIT_X`] with E(ν) = sgn(ν)·(1 − j)/2 + R(ν)·e^{−jπν²/2}
    /// ([`fresnel_edge_amplitude`]): the edge's term is then an arrival x²/(4·speed) after the specular one
    /// with the smooth gain ±R(ν). Below FRESNEL_EDGE_SPLIT_X, where the face's first Fresnel zone still
    /// reaches the edge, E(ν) stays in the specular term, and between the two it passes smoothly from one
    /// form to the other. The product of the two 1-D sums (specular, edge
    /// and corner terms) times j/2 is [`FresnelAperture::factor`] at every frequency.
    pub fn split(&self, scales: &[f64], speed_m_s: f64, out: &mut Arrivals, one_dimension: &mut [Arrivals; 2]) {
        let s_max = scales.iter().cloned().fold(0.0, f64::max);
        // The share of the split form: 0 below FRESNEL_EDGE_SPLIT_X, 1 from twice that, smooth between,
        // so that each arrival's gains stay smooth across the bands where the form changes.
        let split_share = |nu: f64| {
            let t = ((nu.abs() - FRESNEL_EDGE_SPLIT_X) / FRESNEL_EDGE_SPLIT_X).clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        };
        const BLOCK: usize = 64;
        for (edges, arrivals) in [self.u_edges_sqrt_m, self.v_edges_sqrt_m].into_iter().zip(one_dimension.iter_mut()) {
            arrivals.reset(scales.len());
            arrivals.push(0.0);
            let resolved = edges.map(|x| split_share(x * s_max) > 0.0);
            for (edge, (&x, sign)) in edges.iter().zip([-1.0, 1.0]).enumerate() {
                let step = Complex64::new(0.5, -0.5) * (sign * x.signum());
                if resolved[edge] {
                    arrivals.push(x * x / (4.0 * speed_m_s));
                }
                // A block of frequencies at a time: the shares, and E(ν) where it is still needed.
                for (block, scales) in scales.chunks(BLOCK).enumerate() {
                    let n = scales.len();
                    let (mut nu, mut share, mut e) = ([0.0; BLOCK], [0.0; BLOCK], [Complex64::new(0.0, 0.0); BLOCK]);
                    for i in 0..n {
                        nu[i] = x * scales[i];
                        share[i] = split_share(nu[i]);
                    }
                    if share[..n].iter().any(|&c| c < 1.0) {
                        fresnel_e_batch(&nu[..n], &mut e[..n]);
                    }
                    let first = block * BLOCK;
                    for (i, o) in arrivals.gains_mut(0)[first..first + n].iter_mut().enumerate() {
                        *o += match share[i] {
                            1.0 => step,
                            0.0 => e[i] * sign,
                            c => e[i] * (sign * (1.0 - c)) + step * c,
                        };
                    }
                    if resolved[edge] {
                        let k = arrivals.len() - 1;
                        for (i, o) in arrivals.gains_mut(k)[first..first + n].iter_mut().enumerate() {
                            if share[i] > 0.0 {
                                *o = edge_amplitude_tabulated(nu[i]) * (sign * share[i]);
                            }
                        }
                    }
                }
            }
        }
        let [u, v] = one_dimension;
        out.product_of(u, v, Complex64::new(0.0, 0.5));
        out.keep_above(0.0);
    }
}

/// |ν| from which [`FresnelAperture::split`] gives an edge its own arrival: where [`fresnel_e`] takes its
/// asymptotic branch (x² ≥ 2.5625), so that R(ν) is a ratio of the auxiliary functions.
pub const FRESNEL_EDGE_SPLIT_X: f64 = 1.601;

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

/// Path transfers at a fixed list of frequencies (the synthesis band centres) over one world's materials.
/// Everything that depends on frequency and material only — acoustic reflection shares, complex
/// permittivities, wavenumbers, air absorption per metre, the Fresnel-zone scale √(f/c) — is computed once
/// here; [`BandTransfer::fill`] then costs per path and frequency only the angle- and length-dependent
/// terms. Term by term and frequency by frequency it multiplies the same values in the same order as
/// [`PathResponse::at`], so both give identical results.
#[derive(Clone, Debug)]
pub struct BandTransfer {
    f_hz: Vec<f64>,
    wave: WaveKind,
    polarization: Polarization,
    /// Air absorption in dB/m per frequency (sound only).
    air_db_per_m: Option<Vec<f64>>,
    /// Per material, per frequency: acoustic reflection shares.
    acoustic: Vec<AcousticReflection>,
    /// Per material, per frequency: complex relative permittivity.
    permittivity: Vec<Complex64>,
    /// Per material, per frequency: the in-slab exponent −j k0 (n − 1), 1/m.
    slab_exponent_per_m: Vec<Complex64>,
    /// Per material: RMS roughness, m.
    roughness_m: Vec<f64>,
    /// Per frequency: free-space wavenumber 2πf/c0, rad/m.
    k0_rad_per_m: Vec<f64>,
    /// Per frequency: √(f / speed), the scale of the Fresnel aperture arguments, 1/√m.
    fresnel_scale: Vec<f64>,
    /// The materials the tables were made from (for [`BandTransfer::matches`]).
    materials: Vec<echoslam_worlds::Material>,
    medium: Medium,
}

impl BandTransfer {
    /// Tables for `world`'s materials in `medium` for `wave` at the frequencies `f_hz`, radio coefficients
    /// with the mean polarisation.
    pub fn new(world: &World, medium: &Medium, wave: WaveKind, f_hz: &[f64]) -> Self {
        let speed_m_s = medium.speed_m_s(wave);
        let per_material = |g: &dyn Fn(&echoslam_worlds::Material, f64) -> Complex64| -> Vec<Complex64> {
            world.materials.iter().flat_map(|m| f_hz.iter().map(move |&f| g(m, f))).collect()
        };
        let air = medium.air();
        BandTransfer {
            f_hz: f_hz.to_vec(),
            wave,
            polarization: Polarization::Mean,
            air_db_per_m: (wave == WaveKind::Acoustic).then(|| f_hz.iter().map(|&f| air.db_per_m(f)).collect()),
            acoustic: world
                .materials
                .iter()
                .flat_map(|m| f_hz.iter().map(move |&f| acoustic_reflection(&m.acoustic, f)))
                .collect(),
            permittivity: per_material(&|m, f| complex_permittivity(&m.radio, f)),
            slab_exponent_per_m: per_material(&|m, f| {
                let k0_rad_per_m = 2.0 * std::f64::consts::PI * f / SPEED_OF_LIGHT_M_S;
                slab_exponent_per_m(complex_permittivity(&m.radio, f), k0_rad_per_m)
            }),
            roughness_m: world.materials.iter().map(|m| m.radio.roughness_m).collect(),
            k0_rad_per_m: f_hz.iter().map(|&f| 2.0 * std::f64::consts::PI * f / SPEED_OF_LIGHT_M_S).collect(),
            fresnel_scale: f_hz.iter().map(|&f| (f / speed_m_s).sqrt()).collect(),
            materials: world.materials.clone(),
            medium: medium.clone(),
        }
    }

    /// Whether these tables hold for `world`, `medium`, `wave` and `f_hz`.
    pub fn matches(&self, world: &World, medium: &Medium, wave: WaveKind, f_hz: &[f64]) -> bool {
        self.wave == wave && self.f_hz == f_hz && self.medium == *medium && self.materials == world.materials
    }

    /// The frequencies, Hz.
    pub fn frequencies_hz(&self) -> &[f64] {
        &self.f_hz
    }

    /// Multiplies `out` by the reflection coefficients of the permittivities `eps` (one per frequency) at
    /// |cos θ| `cos_i`, each times `share(ρ)` of the Rayleigh roughness factor ρ at its frequency (σ =
    /// `roughness_m`, as `roughness_factor_cos` gives it). The factors are made on the stack, a block
    /// of frequencies at a time.
    fn multiply_rough_reflections(
        &self,
        out: &mut [Complex64],
        eps: &[Complex64],
        cos_i: f64,
        roughness_m: f64,
        share: impl Fn(f64) -> f64,
    ) {
        const BLOCK: usize = 64;
        for ((out, eps), k) in out.chunks_mut(BLOCK).zip(eps.chunks(BLOCK)).zip(self.k0_rad_per_m.chunks(BLOCK)) {
            let (mut exponents, mut factors) = ([0.0; BLOCK], [0.0; BLOCK]);
            for (e, &k) in exponents.iter_mut().zip(k) {
                *e = roughness_exponent(roughness_m, k, cos_i);
            }
            // The exponentials together: `roughness_factor_cos`'s values, bit for bit.
            exp_batch(&exponents[..k.len()], &mut factors[..k.len()]);
            for factor in &mut factors[..k.len()] {
                *factor = share(*factor);
            }
            multiply_reflections(out, eps, cos_i, Some(&factors[..out.len()]), self.polarization);
        }
    }

    /// Writes the transfer of `path` at every frequency into `out` (at most `out.len()` of them); equal to
    /// [`PathResponse::at`] at each frequency.
    pub fn fill(&self, path: &Path, out: &mut [Complex64]) {
        self.fill_factors(path, out, true);
    }

    /// The transfer of `path` as arrivals (see [`crate::arrivals`]): every factor but the finite-face
    /// apertures in each arrival's gains, each aperture split by [`FresnelAperture::split`] and the
    /// splits multiplied out, keeping the terms within [`EDGE_TERM_FLOOR`] of the largest. Their sum is
    /// [`BandTransfer::fill`]'s transfer, less the terms dropped.
    pub fn fill_arrivals(&self, path: &Path, out: &mut Arrivals, scratch: &mut ApertureScratch) {
        let nf = self.f_hz.len();
        out.reset(nf);
        let base = out.single();
        if !self.fill_factors(path, base, false) {
            return;
        }
        for interaction in &path.interactions {
            if let Some(a) = interaction.aperture {
                a.split(&self.fresnel_scale, self.medium.speed_m_s(self.wave), &mut scratch.factor, &mut scratch.one_dimension);
                out.multiply(&scratch.factor, EDGE_TERM_FLOOR, &mut scratch.product);
            }
        }
    }

    /// [`BandTransfer::fill`], the aperture factors only `with_apertures`; false when the path carries
    /// nothing (a material it names is missing, or sound through a wall).
    fn fill_factors(&self, path: &Path, out: &mut [Complex64], with_apertures: bool) -> bool {
        let nf = self.f_hz.len().min(out.len());
        let out = &mut out[..nf];
        let length_m = path.length_m.max(1e-9);
        let geometric = path.diffuse_weight * path.divergence / length_m;
        match &self.air_db_per_m {
            // As AirAbsorption::amplitude_factor (disabled absorption tabulates 0 dB/m: a factor of 1).
            Some(db) => {
                for (o, a) in out.iter_mut().zip(db) {
                    *o = Complex64::new(geometric, 0.0) * (-a * length_m * (std::f64::consts::LN_10 / 20.0)).exp();
                }
            }
            None => out.iter_mut().for_each(|o| *o = Complex64::new(geometric, 0.0)),
        }
        let materials = self.roughness_m.len();
        for interaction in &path.interactions {
            let m = interaction.material as usize;
            if m >= materials {
                out.iter_mut().for_each(|o| *o = Complex64::new(0.0, 0.0));
                return false;
            }
            let row = m * self.f_hz.len()..m * self.f_hz.len() + nf;
            let theta = interaction.incidence_rad;
            match (self.wave, interaction.kind) {
                (WaveKind::Acoustic, InteractionKind::Specular) => {
                    out.iter_mut().zip(&self.acoustic[row]).for_each(|(o, r)| *o *= r.specular)
                }
                (WaveKind::Acoustic, InteractionKind::Diffuse) => {
                    out.iter_mut().zip(&self.acoustic[row]).for_each(|(o, r)| *o *= r.diffuse)
                }
                (WaveKind::Acoustic, InteractionKind::Transmission) => {
                    out.iter_mut().for_each(|o| *o = Complex64::new(0.0, 0.0));
                    return false;
                }
                (WaveKind::Radio, InteractionKind::Specular) => {
                    let cos_i = theta.cos().abs();
                    let sigma = self.roughness_m[m];
                    let eps = &self.permittivity[row];
                    if sigma > 0.0 {
                        self.multiply_rough_reflections(out, eps, cos_i, sigma, |rho| rho);
                    } else {
                        // exp(−0) = 1: a smooth face's factor is exactly 1.
                        multiply_reflections(out, eps, cos_i, None, self.polarization);
                    }
                }
                (WaveKind::Radio, InteractionKind::Diffuse) => {
                    let cos_i = theta.cos().abs();
                    let diffuse_share = |rho: f64| (1.0 - rho * rho).max(0.0).sqrt();
                    self.multiply_rough_reflections(out, &self.permittivity[row], cos_i, self.roughness_m[m], diffuse_share);
                }
                (WaveKind::Radio, InteractionKind::Transmission) => {
                    let cos_i = theta.cos().abs();
                    let exponents = &self.slab_exponent_per_m[row.clone()];
                    let inside = interaction.inside_material_m;
                    multiply_crossings(out, &self.permittivity[row], exponents, cos_i, inside, self.polarization);
                }
            }
            if let (Some(a), true) = (interaction.aperture, with_apertures) {
                a.multiply_factors_at_scales(&self.fresnel_scale, out);
            }
        }
        true
    }
}

/// Edge and corner terms of finite-face apertures below this fraction of a path's largest term (amplitude,
/// over the band) are dropped: each is then below −80 dB of the path's echo.
pub const EDGE_TERM_FLOOR: f64 = 1e-4;

/// Buffers of [`BandTransfer::fill_arrivals`], kept between paths.
#[derive(Clone, Debug, Default)]
pub struct ApertureScratch {
    factor: Arrivals,
    one_dimension: [Arrivals; 2],
    product: Arrivals,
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
mod tests;

#[cfg(test)]
mod split_tests;
