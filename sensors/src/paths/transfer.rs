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
use echoslam_numerics::trig;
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

/// R(x) = [E(x) − sgn(x)·(1 − j)/2]·e^{jπx²/2} = (j·f − g)/(πx) for |x| ≥ [`FRESNEL_EDGE_SPLIT_X`], with f, g the auxiliary
/// functions of [`fresnel_e`]'s asymptotic branch (A&S 7.3.9–10): the complex amplitude of an edge's
/// arrival, ≈ j/(πx), smooth in x.
pub fn fresnel_edge_amplitude(x: f64) -> Complex64 {
    let (f, g) = fresnel_auxiliary(x * x);
    Complex64::new(-g, f) / (std::f64::consts::PI * x)
}

/// [`fresnel_edge_amplitude`] with the auxiliary functions interpolated linearly in w = 1/x² (in which
/// they are smooth: f = 1 − 3w²/π² + …, g = w/π − …) from a table of 1025 points on (0, 1/2.5625]:
/// relative error below 1e−7, a few multiply-adds where the rational functions take two divisions.
fn edge_amplitude_tabulated(x: f64) -> Complex64 {
    static TABLE: std::sync::OnceLock<Vec<(f64, f64)>> = std::sync::OnceLock::new();
    const POINTS: usize = 1024;
    let w_max = 1.0 / (FRESNEL_EDGE_SPLIT_X * FRESNEL_EDGE_SPLIT_X);
    let table = TABLE.get_or_init(|| {
        (0..=POINTS)
            .map(|i| match i {
                0 => (1.0, 0.0),
                _ => fresnel_auxiliary(POINTS as f64 / (i as f64 * w_max)),
            })
            .collect()
    });
    let w = 1.0 / (x * x);
    let pos = w / w_max * POINTS as f64;
    let i = pos as usize;
    if i >= POINTS {
        return fresnel_edge_amplitude(x);
    }
    let t = pos - i as f64;
    let ((f0, g0), (f1, g1)) = (table[i], table[i + 1]);
    Complex64::new(-(g0 + t * (g1 - g0)), f0 + t * (f1 - f0)) / (std::f64::consts::PI * x)
}

/// E(x) = C(x) − jS(x) = ∫₀ˣ e^{−jπt²/2} dt by Cephes' `fresnl` (S. L. Moshier, Cephes Math Library 2.8):
/// rational approximations in x⁴ for x² < 2.5625, otherwise C = ½ + (f sin(πx²/2) − g cos(πx²/2))/(πx) and
/// S = ½ − (f cos(πx²/2) + g sin(πx²/2))/(πx) with the auxiliary functions f, g as rational functions of
/// 1/(πx²)² (A&S 7.3.9–10). Relative error below 2e-15 on [0, 10] (Cephes' figures); a fixed cost of a few
/// dozen multiply-adds and one sin/cos, where a power series needs up to ~40 complex terms near |x| = 3.
pub fn fresnel_e(x: f64) -> Complex64 {
    let ax = x.abs();
    let x2 = ax * ax;
    let (c, s) = if x2 < FRESNEL_SMALL_X2 {
        fresnel_small(ax, x2)
    } else if ax > FRESNEL_LARGE_X {
        (0.5, 0.5)
    } else {
        let (f, g) = fresnel_auxiliary(x2);
        fresnel_asymptotic(ax, f, g, trig::sin_cos(fresnel_phase(x2)))
    };
    fresnel_signed(x, c, s)
}

/// [`fresnel_e`] of every element of `x` into `out` (the shorter sets the count), bit for bit: for a block
/// of arguments, the rational functions of each branch that some argument needs and the sines and
/// cosines of the asymptotic branch's phases, side by side in loops the compiler vectorises (AVX2 where
/// the processor has it), then per argument its branch's values.
pub fn fresnel_e_batch(x: &[f64], out: &mut [Complex64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { fresnel_e_batch_avx2(x, out) };
        return;
    }
    fresnel_e_batch_portable(x, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn fresnel_e_batch_avx2(x: &[f64], out: &mut [Complex64]) {
    fresnel_e_batch_portable(x, out);
}

#[inline(always)]
fn fresnel_e_batch_portable(x: &[f64], out: &mut [Complex64]) {
    const BLOCK: usize = 64;
    for (x, out) in x.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
        let n = x.len().min(out.len());
        let x = &x[..n];
        let mut small = [(0.0, 0.0); BLOCK];
        let mut asymptotic = [(0.0, 0.0); BLOCK];
        // Each branch's rational functions only for blocks that have an argument in it (a radar aperture's
        // arguments are mostly all large).
        if x.iter().any(|&x| x * x < FRESNEL_SMALL_X2) {
            for (&x, small) in x.iter().zip(&mut small[..n]) {
                let ax = x.abs();
                *small = fresnel_small(ax, ax * ax);
            }
        }
        if x.iter().any(|&x| !(x * x < FRESNEL_SMALL_X2)) {
            let (mut phase, mut sin, mut cos) = ([0.0; BLOCK], [0.0; BLOCK], [0.0; BLOCK]);
            for (&x, phase) in x.iter().zip(&mut phase[..n]) {
                *phase = fresnel_phase(x * x);
            }
            trig::sin_cos_batch(&phase[..n], &mut sin[..n], &mut cos[..n]);
            for (i, (&x, asymptotic)) in x.iter().zip(&mut asymptotic[..n]).enumerate() {
                let ax = x.abs();
                let (f, g) = fresnel_auxiliary(ax * ax);
                *asymptotic = fresnel_asymptotic(ax, f, g, (sin[i], cos[i]));
            }
        }
        for (i, (&x, out)) in x.iter().zip(&mut out[..n]).enumerate() {
            let ax = x.abs();
            let x2 = ax * ax;
            let (c, s) = if x2 < FRESNEL_SMALL_X2 {
                small[i]
            } else if ax > FRESNEL_LARGE_X {
                (0.5, 0.5)
            } else {
                asymptotic[i]
            };
            *out = fresnel_signed(x, c, s);
        }
    }
}

/// Below this x² [`fresnel_e`] takes its small-argument rational approximations.
const FRESNEL_SMALL_X2: f64 = 2.5625;
/// Beyond this |x|, C = S = ½ to double precision.
const FRESNEL_LARGE_X: f64 = 36974.0;

/// (C, S) for x² < 2.5625: x · CN(x⁴) / CD(x⁴) and x³ · SN(x⁴) / SD(x⁴), for |x| = `ax`.
#[inline(always)]
fn fresnel_small(ax: f64, x2: f64) -> (f64, f64) {
    let t = x2 * x2;
    (ax * polynomial(t, &CN) / polynomial(t, &CD), ax * x2 * polynomial(t, &SN) / monic(t, &SD))
}

/// The auxiliary functions (f, g) of the asymptotic branch at x².
#[inline(always)]
fn fresnel_auxiliary(x2: f64) -> (f64, f64) {
    use std::f64::consts::PI;
    let t = PI * x2;
    let u = 1.0 / (t * t);
    let f = 1.0 - u * polynomial(u, &FN) / monic(u, &FD);
    let g = polynomial(u, &GN) / (t * monic(u, &GD));
    (f, g)
}

/// The asymptotic branch's phase πx²/2 at x², rad.
#[inline(always)]
fn fresnel_phase(x2: f64) -> f64 {
    0.5 * std::f64::consts::PI * x2
}

/// (C, S) from the auxiliary functions and (sin, cos) of the phase πx²/2:
/// ½ + (f sin − g cos)/(πx), ½ − (f cos + g sin)/(πx).
#[inline(always)]
fn fresnel_asymptotic(ax: f64, f: f64, g: f64, (sn, cs): (f64, f64)) -> (f64, f64) {
    let px = std::f64::consts::PI * ax;
    (0.5 + (f * sn - g * cs) / px, 0.5 - (f * cs + g * sn) / px)
}

/// E(x) = C − jS, odd in x.
#[inline(always)]
fn fresnel_signed(x: f64, c: f64, s: f64) -> Complex64 {
    let value = Complex64::new(c, -s);
    if x < 0.0 {
        -value
    } else {
        value
    }
}

/// Σ c_i t^{n−i} (Horner, leading coefficient first).
#[inline(always)]
fn polynomial(t: f64, c: &[f64]) -> f64 {
    c.iter().fold(0.0, |acc, &ci| acc * t + ci)
}

/// t^n + Σ c_i t^{n−1−i} (leading coefficient 1, not stored).
#[inline(always)]
fn monic(t: f64, c: &[f64]) -> f64 {
    c.iter().fold(1.0, |acc, &ci| acc * t + ci)
}

// Cephes' coefficients.
// S(x) for small x: x³ · SN(x⁴) / SD(x⁴).
#[allow(clippy::excessive_precision)]
const SN: [f64; 6] = [
    -2.991_819_194_010_198_537_26e3,
    7.088_400_452_577_385_768_63e5,
    -6.297_414_862_058_625_065_37e7,
    2.548_908_805_733_763_591_04e9,
    -4.429_795_180_596_977_791_03e10,
    3.180_162_978_765_678_179_86e11,
];
#[allow(clippy::excessive_precision)]
const SD: [f64; 6] = [
    2.813_762_688_899_943_156_96e2,
    4.558_478_108_065_325_816_75e4,
    5.173_438_887_700_964_007_30e6,
    4.193_202_458_981_112_311_29e8,
    2.244_117_956_453_409_209_40e10,
    6.073_663_894_900_846_390_49e11,
];
// C(x) for small x: x · CN(x⁴) / CD(x⁴).
#[allow(clippy::excessive_precision)]
const CN: [f64; 6] = [
    -4.988_431_145_735_735_486_51e-8,
    9.504_280_628_298_596_051_34e-6,
    -6.451_914_356_839_650_509_62e-4,
    1.888_433_193_967_038_500_64e-2,
    -2.055_259_009_550_138_917_93e-1,
    9.999_999_999_999_999_988_22e-1,
];
#[allow(clippy::excessive_precision)]
const CD: [f64; 7] = [
    3.999_829_689_724_959_803_67e-12,
    9.154_392_157_746_574_787_99e-10,
    1.250_018_624_795_988_214_74e-7,
    1.222_627_890_241_790_309_97e-5,
    8.680_295_429_417_843_006_06e-4,
    4.121_420_907_221_997_929_36e-2,
    1.000_000_000_000_000_001_18e0,
];
// Auxiliary f: 1 − u · FN(u) / FD(u), u = 1/(πx²)².
#[allow(clippy::excessive_precision)]
const FN: [f64; 10] = [
    4.215_435_550_436_775_465_06e-1,
    1.434_079_197_807_588_852_61e-1,
    1.152_209_550_735_857_588_35e-2,
    3.450_179_397_825_740_279_00e-4,
    4.636_137_492_878_673_220_88e-6,
    3.055_689_837_902_576_058_27e-8,
    1.023_045_141_649_072_334_65e-10,
    1.720_107_432_681_618_288_79e-13,
    1.342_832_762_330_627_589_25e-16,
    3.763_297_112_699_878_890_06e-20,
];
#[allow(clippy::excessive_precision)]
const FD: [f64; 10] = [
    7.515_863_983_533_789_471_75e-1,
    1.168_889_258_591_913_821_42e-1,
    6.440_515_265_088_586_110_05e-3,
    1.559_344_091_641_530_208_73e-4,
    1.846_275_673_489_305_458_70e-6,
    1.126_992_247_639_990_352_61e-8,
    3.601_400_295_893_713_704_04e-11,
    5.887_545_336_215_784_100_10e-14,
    4.520_014_340_741_297_014_96e-17,
    1.254_432_370_900_112_643_84e-20,
];
// Auxiliary g: (1/(πx²)) · GN(u) / GD(u).
#[allow(clippy::excessive_precision)]
const GN: [f64; 11] = [
    5.044_420_736_433_832_658_87e-1,
    1.971_028_335_255_234_117_09e-1,
    1.876_485_840_925_752_492_93e-2,
    6.840_793_809_153_930_901_72e-4,
    1.151_388_261_118_842_809_31e-5,
    9.828_524_436_884_222_238_54e-8,
    4.453_444_158_617_501_447_38e-10,
    1.082_680_411_390_208_703_18e-12,
    1.375_554_606_332_617_998_68e-15,
    8.363_544_356_306_774_215_31e-19,
    1.869_587_101_627_832_351_06e-22,
];
#[allow(clippy::excessive_precision)]
const GD: [f64; 11] = [
    1.474_957_599_251_283_245_29e0,
    3.377_489_891_200_199_704_51e-1,
    2.536_037_414_203_387_951_22e-2,
    8.146_791_071_843_061_790_49e-4,
    1.275_450_756_677_291_187_02e-5,
    1.043_145_896_575_719_905_85e-7,
    4.606_807_281_465_204_282_11e-10,
    1.102_732_150_662_402_707_57e-12,
    1.387_965_312_595_788_712_58e-15,
    8.391_588_162_831_187_073_63e-19,
    1.869_587_101_627_832_363_42e-22,
];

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
