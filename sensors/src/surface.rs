//! Surface interaction coefficients: acoustic reflection from a material's absorption and scattering bands,
//! radio Fresnel reflection and transmission (TE and TM) with complex permittivity, slab transmission and
//! roughness.
//!
//! All coefficients are field (pressure or electric-field) amplitude ratios, complex for radio. Time
//! convention e^{+jωt}: a delay τ is e^{−jωτ}, lossy permittivity is ε = ε' − jσ/(ωε0).

use crate::medium::{SPEED_OF_LIGHT_M_S, VACUUM_PERMITTIVITY_F_PER_M};
use echoslam_numerics::trig;
use echoslam_worlds::{AcousticProperties, RadioProperties};
use rustfft::num_complex::Complex64;

/// Pressure amplitude shares of an acoustic reflection at one frequency.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcousticReflection {
    /// Specular amplitude √((1 − α)(1 − s)).
    pub specular: f64,
    /// Diffuse amplitude √((1 − α) s): the share radiated by the scattering lobe.
    pub diffuse: f64,
}

/// Interpolates a band table at `f_hz`, linearly in log-frequency, clamped at the end bands.
pub fn interpolate_bands(band_centres_hz: &[f64], values: &[f64], f_hz: f64) -> f64 {
    let n = band_centres_hz.len().min(values.len());
    if n == 0 {
        return 0.0;
    }
    if n == 1 || f_hz <= band_centres_hz[0] {
        return values[0];
    }
    if f_hz >= band_centres_hz[n - 1] {
        return values[n - 1];
    }
    // First band centre above f (binary search: tables are short but evaluated often).
    let hi = band_centres_hz[..n]
        .partition_point(|&c| c <= f_hz)
        .clamp(1, n - 1);
    let (f0, f1) = (band_centres_hz[hi - 1], band_centres_hz[hi]);
    let t = (f_hz / f0).ln() / (f1 / f0).ln();
    values[hi - 1] + t * (values[hi] - values[hi - 1])
}

/// Acoustic reflection of `material` at `f_hz`: pressure reflection magnitude √(1 − α) split into the
/// specular (1 − s) and diffuse (s) energy shares. α and s are clamped to 0..=1.
pub fn acoustic_reflection(material: &AcousticProperties, f_hz: f64) -> AcousticReflection {
    let alpha =
        interpolate_bands(&material.band_centres_hz, &material.absorption, f_hz).clamp(0.0, 1.0);
    let s =
        interpolate_bands(&material.band_centres_hz, &material.scattering, f_hz).clamp(0.0, 1.0);
    let reflected_energy = 1.0 - alpha;
    AcousticReflection {
        specular: (reflected_energy * (1.0 - s)).sqrt(),
        diffuse: (reflected_energy * s).sqrt(),
    }
}

/// Largest scattering coefficient over the bands (0 when the material never scatters sound).
pub fn acoustic_max_scattering(material: &AcousticProperties) -> f64 {
    material
        .scattering
        .iter()
        .copied()
        .fold(0.0, f64::max)
        .clamp(0.0, 1.0)
}

/// Complex relative permittivity ε = ε' − j σ/(ω ε0) at `f_hz` (ITU-R P.2040 eq. 9b form).
pub fn complex_permittivity(radio: &RadioProperties, f_hz: f64) -> Complex64 {
    let omega = 2.0 * std::f64::consts::PI * f_hz.max(1.0);
    Complex64::new(
        radio.relative_permittivity,
        -radio.conductivity_s_per_m / (omega * VACUUM_PERMITTIVITY_F_PER_M),
    )
}

/// Polarisation used for radio coefficients. The path tracer does not follow polarisation; `Mean` averages
/// the TE and TM field coefficients (equal at normal incidence) as an unpolarised approximation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarization {
    /// E perpendicular to the plane of incidence (s).
    Te,
    /// E in the plane of incidence (p); has a Brewster angle for lossless dielectrics.
    Tm,
    /// Average of the TE and TM coefficients.
    #[default]
    Mean,
}

/// Fresnel field reflection coefficients (TE, TM) of a half-space of relative permittivity `eps` under
/// incidence angle `incidence_rad` from air. Sign convention: both equal (1 − n)/(1 + n) at normal incidence;
/// r_TE = (cos θ − √(ε − sin²θ)) / (cos θ + √(ε − sin²θ)), r_TM = (√(ε − sin²θ) − ε cos θ) / (√(ε − sin²θ) + ε cos θ)
/// (ITU-R P.2040 eq. 31, with the TM sign chosen so that the two agree at normal incidence).
pub fn fresnel_reflection(eps: Complex64, incidence_rad: f64) -> (Complex64, Complex64) {
    fresnel_reflection_cos(eps, incidence_rad.cos().abs())
}

/// [`fresnel_reflection`] from |cos θ| (callers that evaluate many frequencies compute it once).
#[inline]
pub(crate) fn fresnel_reflection_cos(eps: Complex64, cos_i: f64) -> (Complex64, Complex64) {
    fresnel_reflection_with(eps, cos_i, principal_sqrt)
}

/// [`fresnel_reflection_cos`] with the principal square root taken by `sqrt`.
#[inline(always)]
fn fresnel_reflection_with(
    eps: Complex64,
    cos_i: f64,
    mut sqrt: impl FnMut(Complex64) -> Complex64,
) -> (Complex64, Complex64) {
    let sin2 = 1.0 - cos_i * cos_i;
    let root = sqrt(eps - sin2);
    let te = (cos_i - root) / (cos_i + root);
    let tm = (root - eps * cos_i) / (root + eps * cos_i);
    (te, tm)
}

/// Fresnel reflection at `f_hz` for a material with the given polarisation.
pub fn radio_reflection(
    radio: &RadioProperties,
    f_hz: f64,
    incidence_rad: f64,
    polarization: Polarization,
) -> Complex64 {
    let (te, tm) = fresnel_reflection(complex_permittivity(radio, f_hz), incidence_rad);
    select(te, tm, polarization)
}

/// Field amplitude factor of the specular share of a rough radio surface (Ament / Rayleigh roughness):
/// ρ = exp(−g²/2) with g = 2 k σ_h cos θ; the diffuse energy share is 1 − ρ².
pub fn radio_roughness_specular_factor(
    radio: &RadioProperties,
    f_hz: f64,
    incidence_rad: f64,
) -> f64 {
    let k = 2.0 * std::f64::consts::PI * f_hz / SPEED_OF_LIGHT_M_S;
    roughness_factor_cos(radio.roughness_m, k, incidence_rad.cos().abs())
}

/// [`radio_roughness_specular_factor`] from the wavenumber and |cos θ|.
#[inline]
pub(crate) fn roughness_factor_cos(roughness_m: f64, k_rad_per_m: f64, cos_i: f64) -> f64 {
    echoslam_numerics::exp::exp(roughness_exponent(roughness_m, k_rad_per_m, cos_i))
}

/// −g²/2 with g = 2 k σ_h cos θ: the exponent of [`roughness_factor_cos`].
#[inline(always)]
pub(crate) fn roughness_exponent(roughness_m: f64, k_rad_per_m: f64, cos_i: f64) -> f64 {
    let g = 2.0 * k_rad_per_m * roughness_m.max(0.0) * cos_i;
    -0.5 * g * g
}

/// Transmission through one surface crossing of a slab, as a field amplitude factor.
///
/// A slab crossing is two interfaces (air → material → air) at the same incidence angle; by the Stokes
/// relations t·t' = 1 − r², so each of the two crossings contributes √(1 − r²) (principal root). When
/// `inside_m` > 0 (the entry crossing), the wave then travels `inside_m` metres in the material: attenuation
/// and excess phase exp(−j k0 (n − 1) d) with complex index n = √ε (Im n ≤ 0). Multiple internal reflections
/// and refraction bending are neglected (straight-line path, delay from the geometric length).
pub fn radio_crossing(
    radio: &RadioProperties,
    f_hz: f64,
    incidence_rad: f64,
    inside_m: f64,
    polarization: Polarization,
) -> Complex64 {
    let eps = complex_permittivity(radio, f_hz);
    let k0 = 2.0 * std::f64::consts::PI * f_hz / SPEED_OF_LIGHT_M_S;
    crossing_from_permittivity(eps, k0, incidence_rad.cos().abs(), inside_m, polarization)
}

/// [`radio_crossing`] from the complex permittivity `eps`, the free-space wavenumber `k0_rad_per_m` and
/// |cos θ| (callers that evaluate many paths at fixed frequencies precompute the first two).
#[inline]
pub(crate) fn crossing_from_permittivity(
    eps: Complex64,
    k0_rad_per_m: f64,
    cos_i: f64,
    inside_m: f64,
    polarization: Polarization,
) -> Complex64 {
    if inside_m <= 0.0 {
        return crossing_interface(eps, cos_i, polarization);
    }
    crossing_with_slab_exponent(eps, slab_exponent_per_m(eps, k0_rad_per_m), cos_i, inside_m, polarization)
}

/// √(1 − r²) of one interface crossing.
#[inline]
fn crossing_interface(eps: Complex64, cos_i: f64, polarization: Polarization) -> Complex64 {
    let (te, tm) = fresnel_reflection_cos(eps, cos_i);
    let r = select(te, tm, polarization);
    principal_sqrt(Complex64::new(1.0, 0.0) - r * r)
}

/// −j k0 (n − 1), n = √ε with Im n ≤ 0: the in-slab exponent per metre, which depends on material and
/// frequency only (tabulated by [`crate::paths::BandTransfer`]).
pub(crate) fn slab_exponent_per_m(eps: Complex64, k0_rad_per_m: f64) -> Complex64 {
    let n = principal_sqrt(eps);
    let n = if n.im > 0.0 { n.conj() } else { n };
    let minus_j = Complex64::new(0.0, -1.0);
    minus_j * k0_rad_per_m * (n - 1.0)
}

/// [`crossing_from_permittivity`] with the exponent of [`slab_exponent_per_m`] given: the same value.
#[inline]
pub(crate) fn crossing_with_slab_exponent(
    eps: Complex64,
    exponent_per_m: Complex64,
    cos_i: f64,
    inside_m: f64,
    polarization: Polarization,
) -> Complex64 {
    let interface = crossing_interface(eps, cos_i, polarization);
    if inside_m <= 0.0 {
        return interface;
    }
    interface * exp_complex(exponent_per_m * inside_m)
}

/// e^z for finite z: e^re (cos im + j sin im), the sine and cosine inlined ([`trig::sin_cos`]).
#[inline(always)]
fn exp_complex(z: Complex64) -> Complex64 {
    let (sin, cos) = trig::sin_cos(z.im);
    let magnitude = echoslam_numerics::exp::exp(z.re);
    Complex64::new(magnitude * cos, magnitude * sin)
}

/// Field transmission of a whole slab of `thickness_m` at normal or oblique incidence (both crossings and the
/// in-slab attenuation): the product of the two `radio_crossing` factors.
pub fn radio_slab_transmission(
    radio: &RadioProperties,
    f_hz: f64,
    incidence_rad: f64,
    thickness_m: f64,
    polarization: Polarization,
) -> Complex64 {
    radio_crossing(radio, f_hz, incidence_rad, thickness_m, polarization)
        * radio_crossing(radio, f_hz, incidence_rad, 0.0, polarization)
}

#[inline]
pub(crate) fn select(te: Complex64, tm: Complex64, polarization: Polarization) -> Complex64 {
    match polarization {
        Polarization::Te => te,
        Polarization::Tm => tm,
        Polarization::Mean => 0.5 * (te + tm),
    }
}

/// Principal square root with a non-negative real part, in closed form:
/// √(a + jb) = (t, b/(2t)) with t = √((|z| + a)/2) for a ≥ 0, and (|b|/(2t), sgn(b)·t) with
/// t = √((|z| − a)/2) for a < 0 (no cancellation in either branch; a few ulp, like the polar form, but
/// without its atan2, hypot and sin/cos). A real argument keeps the sign of its zero imaginary part (the
/// branch cut's side).
#[inline]
pub(crate) fn principal_sqrt(z: Complex64) -> Complex64 {
    let m2 = z.re * z.re + z.im * z.im;
    // |z| without hypot where squaring neither overflows nor loses precision to underflow.
    let modulus = if MODULUS_BY_SQUARES.contains(&m2) { m2.sqrt() } else { z.re.hypot(z.im) };
    principal_sqrt_from_modulus(z, modulus)
}

/// Where |z|² may be taken as a² + b²: neither overflow nor loss of precision to underflow.
const MODULUS_BY_SQUARES: std::ops::Range<f64> = 1e-280..1e280;

/// [`principal_sqrt`] with |z| taken as √(a² + b²), and `outside` set where that is not its value
/// (the caller then takes [`principal_sqrt`]): no call and no branch, so that loops of it vectorise.
#[inline(always)]
fn principal_sqrt_by_squares(z: Complex64, outside: &mut bool) -> Complex64 {
    let m2 = z.re * z.re + z.im * z.im;
    *outside |= !MODULUS_BY_SQUARES.contains(&m2);
    principal_sqrt_from_modulus(z, m2.sqrt())
}

/// The closed form of [`principal_sqrt`] given |z|, both branches by selection.
#[inline(always)]
fn principal_sqrt_from_modulus(z: Complex64, modulus: f64) -> Complex64 {
    let (a, b) = (z.re, z.im);
    let t = (0.5 * (modulus + a.abs())).sqrt();
    // b/(2t), and b itself (a signed zero) at z = 0.
    let u = b / if t > 0.0 { 2.0 * t } else { 1.0 };
    if a >= 0.0 {
        Complex64::new(t, u)
    } else {
        Complex64::new(u.abs(), t.copysign(b))
    }
}

/// Multiplies every `out[i]` by the reflection coefficient of permittivity `eps[i]` at |cos θ| `cos_i`
/// with `polarization`, times `factors[i]` where given (the shortest slice sets the count): bit for bit
/// `select(fresnel_reflection_cos(eps[i], cos_i), polarization) * factors[i]` (a missing factor is 1), in
/// a loop the compiler vectorises (AVX2 where the processor has it).
pub(crate) fn multiply_reflections(
    out: &mut [Complex64],
    eps: &[Complex64],
    cos_i: f64,
    factors: Option<&[f64]>,
    polarization: Polarization,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { multiply_reflections_avx2(out, eps, cos_i, factors, polarization) };
        return;
    }
    multiply_reflections_portable(out, eps, cos_i, factors, polarization);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn multiply_reflections_avx2(
    out: &mut [Complex64],
    eps: &[Complex64],
    cos_i: f64,
    factors: Option<&[f64]>,
    polarization: Polarization,
) {
    multiply_reflections_portable(out, eps, cos_i, factors, polarization);
}

#[inline(always)]
fn multiply_reflections_portable(
    out: &mut [Complex64],
    eps: &[Complex64],
    cos_i: f64,
    factors: Option<&[f64]>,
    polarization: Polarization,
) {
    let n = out.len().min(eps.len()).min(factors.map_or(usize::MAX, <[f64]>::len));
    let (out, eps) = (&mut out[..n], &eps[..n]);
    // The polarisation chosen outside the loops, so that each loop is straight-line code.
    match (polarization, factors) {
        (Polarization::Te, None) => reflections_by(out, eps, cos_i, |_| 1.0, |te, _| te),
        (Polarization::Tm, None) => reflections_by(out, eps, cos_i, |_| 1.0, |_, tm| tm),
        (Polarization::Mean, None) => reflections_by(out, eps, cos_i, |_| 1.0, |te, tm| 0.5 * (te + tm)),
        (Polarization::Te, Some(f)) => reflections_by(out, eps, cos_i, |i| f[i], |te, _| te),
        (Polarization::Tm, Some(f)) => reflections_by(out, eps, cos_i, |i| f[i], |_, tm| tm),
        (Polarization::Mean, Some(f)) => reflections_by(out, eps, cos_i, |i| f[i], |te, tm| 0.5 * (te + tm)),
    }
}

/// Coefficients are made a block at a time, then multiplied in.
const BLOCK: usize = 32;

/// The loop of [`multiply_reflections`] for one factor source and polarisation (`pick`, as [`select`]
/// does). A block in which some modulus falls outside [`MODULUS_BY_SQUARES`] is made again by the scalar
/// form.
#[inline(always)]
fn reflections_by(
    out: &mut [Complex64],
    eps: &[Complex64],
    cos_i: f64,
    factor: impl Fn(usize) -> f64,
    pick: impl Fn(Complex64, Complex64) -> Complex64,
) {
    for (block, (out, eps)) in out.chunks_mut(BLOCK).zip(eps.chunks(BLOCK)).enumerate() {
        let base = block * BLOCK;
        let mut coefficient = [Complex64::new(0.0, 0.0); BLOCK];
        let coefficient = &mut coefficient[..eps.len()];
        let mut outside = false;
        for (i, (c, &e)) in coefficient.iter_mut().zip(eps).enumerate() {
            let (te, tm) = fresnel_reflection_with(e, cos_i, |z| principal_sqrt_by_squares(z, &mut outside));
            *c = pick(te, tm) * factor(base + i);
        }
        if outside {
            for (i, (c, &e)) in coefficient.iter_mut().zip(eps).enumerate() {
                let (te, tm) = fresnel_reflection_cos(e, cos_i);
                *c = pick(te, tm) * factor(base + i);
            }
        }
        for (o, c) in out.iter_mut().zip(coefficient.iter()) {
            *o *= *c;
        }
    }
}

/// Multiplies every `out[i]` by the crossing of an interface of permittivity `eps[i]` at |cos θ|
/// `cos_i` with `polarization`, and, for `inside_m` > 0, by the in-slab factor exp(`exponents[i]` ·
/// `inside_m`) (the shortest slice sets the count): bit for bit
/// `crossing_with_slab_exponent(eps[i], exponents[i], cos_i, inside_m, polarization)` per element, the
/// slab factors' sines and cosines in one batch and the interfaces in a loop the compiler vectorises.
pub(crate) fn multiply_crossings(
    out: &mut [Complex64],
    eps: &[Complex64],
    exponents: &[Complex64],
    cos_i: f64,
    inside_m: f64,
    polarization: Polarization,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { multiply_crossings_avx2(out, eps, exponents, cos_i, inside_m, polarization) };
        return;
    }
    multiply_crossings_portable(out, eps, exponents, cos_i, inside_m, polarization);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn multiply_crossings_avx2(
    out: &mut [Complex64],
    eps: &[Complex64],
    exponents: &[Complex64],
    cos_i: f64,
    inside_m: f64,
    polarization: Polarization,
) {
    multiply_crossings_portable(out, eps, exponents, cos_i, inside_m, polarization);
}

#[inline(always)]
fn multiply_crossings_portable(
    out: &mut [Complex64],
    eps: &[Complex64],
    exponents: &[Complex64],
    cos_i: f64,
    inside_m: f64,
    polarization: Polarization,
) {
    match polarization {
        Polarization::Te => crossings_by(out, eps, exponents, cos_i, inside_m, polarization, |te, _| te),
        Polarization::Tm => crossings_by(out, eps, exponents, cos_i, inside_m, polarization, |_, tm| tm),
        Polarization::Mean => {
            crossings_by(out, eps, exponents, cos_i, inside_m, polarization, |te, tm| 0.5 * (te + tm))
        }
    }
}

/// The loop of [`multiply_crossings`] for one polarisation (`pick`, as [`select`] does).
#[inline(always)]
fn crossings_by(
    out: &mut [Complex64],
    eps: &[Complex64],
    exponents: &[Complex64],
    cos_i: f64,
    inside_m: f64,
    polarization: Polarization,
    pick: impl Fn(Complex64, Complex64) -> Complex64,
) {
    let n = out.len().min(eps.len()).min(exponents.len());
    let (out, eps, exponents) = (&mut out[..n], &eps[..n], &exponents[..n]);
    for ((out, eps), exponents) in out.chunks_mut(BLOCK).zip(eps.chunks(BLOCK)).zip(exponents.chunks(BLOCK)) {
        let mut factor = [Complex64::new(0.0, 0.0); BLOCK];
        let factor = &mut factor[..eps.len()];
        let mut outside = false;
        for (c, &e) in factor.iter_mut().zip(eps) {
            let (te, tm) = fresnel_reflection_with(e, cos_i, |z| principal_sqrt_by_squares(z, &mut outside));
            let r = pick(te, tm);
            *c = principal_sqrt_by_squares(Complex64::new(1.0, 0.0) - r * r, &mut outside);
        }
        if outside {
            for (c, &e) in factor.iter_mut().zip(eps) {
                *c = crossing_interface(e, cos_i, polarization);
            }
        }
        if inside_m > 0.0 {
            // exp_complex of each exponent, its sines and cosines taken together.
            let (mut phase, mut magnitude) = ([0.0; BLOCK], [0.0; BLOCK]);
            let (mut sin, mut cos) = ([0.0; BLOCK], [0.0; BLOCK]);
            let m = exponents.len();
            let mut real = [0.0; BLOCK];
            for ((p, r), &x) in phase.iter_mut().zip(real.iter_mut()).zip(exponents) {
                let z = x * inside_m;
                (*p, *r) = (z.im, z.re);
            }
            echoslam_numerics::exp::exp_batch(&real[..m], &mut magnitude[..m]);
            trig::sin_cos_batch(&phase[..m], &mut sin[..m], &mut cos[..m]);
            for (i, c) in factor.iter_mut().enumerate() {
                *c *= Complex64::new(magnitude[i] * cos[i], magnitude[i] * sin[i]);
            }
        }
        for (o, c) in out.iter_mut().zip(factor.iter()) {
            *o *= *c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn radio(eps: f64, sigma: f64) -> RadioProperties {
        RadioProperties {
            relative_permittivity: eps,
            conductivity_s_per_m: sigma,
            roughness_m: 0.0,
        }
    }

    #[test]
    fn fresnel_normal_incidence_magnitude_is_eps_minus_one_over_plus_one() {
        for eps in [2.0, 4.0, 6.25, 9.0] {
            let (te, tm) = fresnel_reflection(Complex64::new(eps, 0.0), 0.0);
            let n: f64 = (eps as f64).sqrt();
            let expected = (n - 1.0) / (n + 1.0);
            assert!((te.norm() - expected).abs() < 1e-12, "TE eps={eps}");
            assert!((tm.norm() - expected).abs() < 1e-12, "TM eps={eps}");
            assert!(
                (te - tm).norm() < 1e-12,
                "TE and TM agree at normal incidence"
            );
            // Field coefficient (n − 1)/(n + 1) with n = √ε', i.e. (ε' − 1)/(ε' + 1 + 2√ε').
            assert!((expected - (eps - 1.0) / (eps + 1.0 + 2.0 * n)).abs() < 1e-12);
        }
    }

    #[test]
    fn brewster_angle_zeroes_tm_only() {
        let eps = 4.0f64;
        let brewster = eps.sqrt().atan();
        let (te, tm) = fresnel_reflection(Complex64::new(eps, 0.0), brewster);
        assert!(tm.norm() < 1e-12, "TM at Brewster: {}", tm.norm());
        assert!(te.norm() > 0.5, "TE at Brewster stays large: {}", te.norm());
        // Off Brewster the TM coefficient is not zero.
        let (_, tm_off) = fresnel_reflection(Complex64::new(eps, 0.0), brewster - 0.2);
        assert!(tm_off.norm() > 0.05);
    }

    #[test]
    fn perfect_conductor_reflects_totally_and_transmits_nothing() {
        let metal = radio(1.0, 1e9);
        for theta in [0.0, 0.5, 1.2] {
            for pol in [Polarization::Te, Polarization::Tm, Polarization::Mean] {
                let r = radio_reflection(&metal, 7.3e9, theta, pol);
                assert!(
                    (r.norm() - 1.0).abs() < 2e-3,
                    "|r| = {} at θ = {theta}",
                    r.norm()
                );
            }
        }
        let t = radio_slab_transmission(&metal, 7.3e9, 0.0, 1e-3, Polarization::Mean);
        assert!(t.norm() < 1e-12, "metal slab passes {}", t.norm());
    }

    #[test]
    fn lossless_slab_conserves_the_transmitted_energy_of_the_interfaces() {
        let glassy = radio(4.0, 0.0);
        let t = radio_slab_transmission(&glassy, 7e9, 0.0, 0.01, Polarization::Te);
        // |1 − r²| with r = −1/3.
        assert!((t.norm() - (1.0 - 1.0 / 9.0)).abs() < 1e-12);
        // Drywall-like: lossy but passes most of the wave.
        let drywall = radio(2.9, 0.03);
        let t = radio_slab_transmission(&drywall, 7e9, 0.0, 0.0125, Polarization::Mean);
        assert!(t.norm() > 0.7 && t.norm() < 0.99, "{}", t.norm());
    }

    #[test]
    fn batched_reflections_and_crossings_are_the_single_values_bit_for_bit() {
        // Permittivities of every kind (lossless, lossy, metal-like) and some whose moduli leave the range
        // where |z|² is exact (the block is then made again by the scalar form), over lengths that end
        // inside and on block boundaries.
        let eps: Vec<Complex64> = (0..70)
            .map(|i| {
                let x = i as f64;
                match i % 7 {
                    5 => Complex64::new(1e150 * (1.0 + x), -1e150),
                    6 => Complex64::new(1.0 + 1e-150 * x, -1e-150),
                    _ => Complex64::new(1.0 + 0.37 * x, -0.05 * x * x),
                }
            })
            .collect();
        let exponents: Vec<Complex64> = (0..70).map(|i| Complex64::new(-0.3 * i as f64, -(7.0 + 11.0 * i as f64))).collect();
        let factors: Vec<f64> = (0..70).map(|i| 1.0 - 0.01 * i as f64).collect();
        let start = |n: usize| -> Vec<Complex64> { (0..n).map(|i| Complex64::new(0.5 + i as f64, -0.25 * i as f64)).collect() };
        let same = |a: &[Complex64], b: &[Complex64]| {
            a.iter().zip(b).all(|(a, b)| a.re.to_bits() == b.re.to_bits() && a.im.to_bits() == b.im.to_bits())
        };
        for polarization in [Polarization::Te, Polarization::Tm, Polarization::Mean] {
            for cos_i in [1.0, 0.61, 0.02] {
                for n in [0, 1, 5, 31, 32, 33, 64, 70] {
                    for with_factors in [false, true] {
                        let mut got = start(n);
                        let f = with_factors.then_some(&factors[..n]);
                        multiply_reflections(&mut got, &eps[..n], cos_i, f, polarization);
                        let want: Vec<Complex64> = (0..n)
                            .map(|i| {
                                let (te, tm) = fresnel_reflection_cos(eps[i], cos_i);
                                start(n)[i] * (select(te, tm, polarization) * if with_factors { factors[i] } else { 1.0 })
                            })
                            .collect();
                        assert!(same(&got, &want), "reflections {polarization:?}, cos {cos_i}, n {n}");
                    }
                    for inside_m in [0.0, 0.0125] {
                        let mut got = start(n);
                        multiply_crossings(&mut got, &eps[..n], &exponents[..n], cos_i, inside_m, polarization);
                        let want: Vec<Complex64> = (0..n)
                            .map(|i| {
                                start(n)[i] * crossing_with_slab_exponent(eps[i], exponents[i], cos_i, inside_m, polarization)
                            })
                            .collect();
                        assert!(same(&got, &want), "crossings {polarization:?}, cos {cos_i}, n {n}, inside {inside_m}");
                    }
                }
            }
        }
    }

    #[test]
    fn closed_form_square_root_matches_the_polar_form() {
        // Grid over every quadrant, the axes and a wide range of magnitudes (permittivities of metals
        // reach 1e9): agreement with num-complex's polar form to a few ulp.
        let values = [0.0, 1e-200, 1e-9, 0.3, 1.0, 2.9, 7.0, 3e4, 2.6e7, 1e250];
        for &a in &values {
            for &b in &values {
                for (sa, sb) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    let z = Complex64::new(sa * a, sb * b);
                    let got = principal_sqrt(z);
                    let mut want = z.sqrt();
                    if want.re < 0.0 {
                        want = -want;
                    }
                    assert!(got.re >= 0.0, "√{z} = {got}");
                    assert!((got - want).norm() <= 4.0 * f64::EPSILON * want.norm(), "√{z}: {got} vs {want}");
                    assert!((got * got - z).norm() <= 8.0 * f64::EPSILON * z.norm(), "√{z}² = {}", got * got);
                }
            }
        }
    }

    #[test]
    fn acoustic_shares_follow_absorption_and_scattering_in_log_frequency() {
        let m = AcousticProperties {
            band_centres_hz: vec![20e3, 80e3],
            absorption: vec![0.1, 0.5],
            scattering: vec![0.2, 0.2],
        };
        let r = acoustic_reflection(&m, 40e3); // halfway in log-frequency: α = 0.3
        assert!((r.specular - (0.7f64 * 0.8).sqrt()).abs() < 1e-12);
        assert!((r.diffuse - (0.7f64 * 0.2).sqrt()).abs() < 1e-12);
        assert!((r.specular.powi(2) + r.diffuse.powi(2) - 0.7).abs() < 1e-12);
        assert_eq!(acoustic_reflection(&m, 1e3).specular, (0.9f64 * 0.8).sqrt());
        assert_eq!(acoustic_max_scattering(&m), 0.2);
    }
}
