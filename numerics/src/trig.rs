//! sin and cos together, inlined and in batches: experience-map relaxation needs both for every link
//! on every pass, and the echo engine for the phase πx²/2 of every Fresnel integral of every aperture
//! and frequency; the libm call was most of a relaxation link update and a third of a radar transfer.
//!
//! Reduction by π/2 in Cody–Waite form (π/2 split into a 33-bit head, whose product with the quadrant
//! count is exact, and a tail), then the minimax kernels of fdlibm's `k_sin.c` / `k_cos.c` on
//! |r| ≤ π/4 with the reduction's tail carried in. Within 1 ulp of the library's values (of the value,
//! or of 1 near a zero) for |x| ≤ [`FAST_RANGE_RAD`] (tested over the whole range); beyond it, or for
//! non-finite input, it returns what `f64::sin_cos` does.

use crate::ROUNDING;

/// Largest |x| (rad) reduced here: the quadrant count then stays below 2²⁰, so `k · PIO2_HI` is exact.
pub const FAST_RANGE_RAD: f64 = 1.0e5;

const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// First 33 bits of π/2.
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17;
/// π/2 − `PIO2_HI`.
const PIO2_LO: f64 = 6.077_100_506_506_192_249_32e-11;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// sin of `x + y` for |x| ≤ π/4, `y` a tail much smaller than x's last bit (fdlibm `__kernel_sin`).
#[inline(always)]
fn kernel_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// cos of `x + y` for |x| ≤ π/4 (fdlibm `__kernel_cos`).
#[inline(always)]
fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_minus = 1.0 - hz;
    one_minus + (((1.0 - one_minus) - hz) + (z * r - x * y))
}

/// (sin x, cos x), as `f64::sin_cos` but inlined for the range of headings.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // Negated test so that NaN takes the library path too.
    if !(x.abs() <= FAST_RANGE_RAD) {
        return x.sin_cos();
    }
    // Nearest integer by the 1.5·2⁵² trick (exact below 2⁵¹; `round` is a library call on baseline x86-64).
    let k = (x * INV_PIO2 + ROUNDING) - ROUNDING;
    let head = x - k * PIO2_HI;
    let w = k * PIO2_LO;
    let r = head - w;
    let tail = (head - r) - w;
    let (s, c) = (kernel_sin(r, tail), kernel_cos(r, tail));
    match (k as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// [`sin_cos`] of every element of `x`, into `sin` and `cos` (the shortest of the three sets the count):
/// bit for bit the values one call per element gives, in a loop the compiler vectorises (AVX2 where the
/// processor has it). Relaxation takes every link's sin and cos at once this way.
pub fn sin_cos_batch(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { sin_cos_batch_avx2(x, sin, cos) };
        return;
    }
    sin_cos_batch_portable(x, sin, cos);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sin_cos_batch_avx2(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    sin_cos_batch_portable(x, sin, cos);
}

#[inline(always)]
fn sin_cos_batch_portable(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    let n = x.len().min(sin.len()).min(cos.len());
    let (x, sin, cos) = (&x[..n], &mut sin[..n], &mut cos[..n]);
    let mut outside = false;
    for ((&x, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        outside |= !(x.abs() <= FAST_RANGE_RAD);
        (*s, *c) = sin_cos_reduced(x);
    }
    if outside {
        for ((&x, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
            if !(x.abs() <= FAST_RANGE_RAD) {
                (*s, *c) = x.sin_cos();
            }
        }
    }
}

/// The reduction and kernels of [`sin_cos`] without its range test, the quadrant chosen without branches:
/// the rounded sum's low mantissa bits are the quadrant count modulo 4, as `(k as i64) & 3` is.
#[inline(always)]
fn sin_cos_reduced(x: f64) -> (f64, f64) {
    let rounded = x * INV_PIO2 + ROUNDING;
    let quadrant = rounded.to_bits() & 3;
    let k = rounded - ROUNDING;
    let head = x - k * PIO2_HI;
    let w = k * PIO2_LO;
    let r = head - w;
    let tail = (head - r) - w;
    let (s, c) = (kernel_sin(r, tail), kernel_cos(r, tail));
    let (s, c) = if quadrant & 1 != 0 { (c, s) } else { (s, c) };
    let s = if quadrant & 2 != 0 { -s } else { s };
    let c = if (quadrant + 1) & 2 != 0 { -c } else { c };
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place (of the larger magnitude).
    fn ulps(a: f64, b: f64) -> f64 {
        let scale = a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
        (a - b).abs() / (scale * f64::EPSILON)
    }

    #[test]
    fn matches_the_library_within_one_ulp_over_headings_and_beyond() {
        let mut worst = (0.0f64, 0.0f64);
        // 2 million points over ±4π, plus the quadrant boundaries and their neighbours.
        let n = 2_000_000;
        let mut check = |x: f64| {
            let (s, c) = sin_cos(x);
            let (rs, rc) = x.sin_cos();
            // Absolute error near the zeros, relative elsewhere: within 1 ulp of 1 or of the value.
            let es = ulps(s, rs).min((s - rs).abs() / f64::EPSILON);
            let ec = ulps(c, rc).min((c - rc).abs() / f64::EPSILON);
            if es.max(ec) > worst.0 {
                worst = (es.max(ec), x);
            }
        };
        for i in 0..=n {
            check(-4.0 * std::f64::consts::PI + 8.0 * std::f64::consts::PI * i as f64 / n as f64);
        }
        for k in -8..=8 {
            let b = k as f64 * std::f64::consts::FRAC_PI_2;
            let mut x = b;
            for _ in 0..50 {
                check(x);
                check(-x);
                x = x.next_up();
            }
            check(b + std::f64::consts::FRAC_PI_4);
        }
        for x in [1.0e-300, 1.0e-8, 0.1, 3.0, 1234.5, 99_999.9, -77_777.7, FAST_RANGE_RAD, -FAST_RANGE_RAD] {
            check(x);
        }
        // The whole reduced range (Fresnel phases reach it): 1 million points, spaced by an irrational
        // step so that they fall everywhere in their quadrants.
        let step = 2.0 * FAST_RANGE_RAD / 1_000_003.0 * std::f64::consts::SQRT_2.fract();
        let mut x = -FAST_RANGE_RAD;
        while x <= FAST_RANGE_RAD {
            check(x);
            x += step * (1.0 + 0.5 * (x * 0.37).sin().abs());
        }
        assert!(worst.0 <= 1.0, "worst {} ulp at x = {}", worst.0, worst.1);
    }

    #[test]
    fn exact_at_zero_and_the_library_outside_its_range() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        for x in [2.0e5, -3.0e7, 1.0e300, f64::INFINITY] {
            let (s, c) = sin_cos(x);
            let (rs, rc) = x.sin_cos();
            assert!(s.to_bits() == rs.to_bits() || (s.is_nan() && rs.is_nan()), "{x}");
            assert!(c.to_bits() == rc.to_bits() || (c.is_nan() && rc.is_nan()), "{x}");
        }
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
    }

    #[test]
    fn the_batch_gives_the_single_values_bit_for_bit() {
        use std::f64::consts::PI;
        let mut x: Vec<f64> = (0..=40_000).map(|i| -4.0 * PI + 2.0e-4 * PI * i as f64).collect();
        for k in -8..=8 {
            let mut b = k as f64 * std::f64::consts::FRAC_PI_2;
            for _ in 0..20 {
                x.extend([b, -b, b + std::f64::consts::FRAC_PI_4]);
                b = b.next_up();
            }
        }
        x.extend([0.0, -0.0, 1.0e-300, 99_999.9, -77_777.7, 2.0e5, -3.0e7, 1.0e300, f64::INFINITY, f64::NAN]);
        // Every length from 0 to 9 once, for the vector loop's remainders.
        for n in (0..10).chain([x.len()]) {
            let (mut sin, mut cos) = (vec![7.0; n], vec![7.0; n]);
            sin_cos_batch(&x[..n], &mut sin, &mut cos);
            for i in 0..n {
                let (s, c) = sin_cos(x[i]);
                let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
                assert!(same(sin[i], s) && same(cos[i], c), "x = {}: ({}, {}) against ({s}, {c})", x[i], sin[i], cos[i]);
            }
        }
    }
}
