//! The Fresnel integral E(x) = C(x) − jS(x) = ∫₀ˣ e^{−jπt²/2} dt (Cephes rational approximations,
//! A&S 7.3.9–10 for the auxiliary functions) and the complex amplitude of an aperture edge's arrival.

use echoslam_numerics::trig;
use rustfft::num_complex::Complex64;

use super::transfer::FRESNEL_EDGE_SPLIT_X;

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
pub(super) fn edge_amplitude_tabulated(x: f64) -> Complex64 {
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
pub(super) const FRESNEL_SMALL_X2: f64 = 2.5625;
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

#[cfg(test)]
mod tests;
