//! e^x in vectorised batches: a binaural sonar pulse evaluates each ear's pinna lobe and notches at
//! every band centre of every path (about 40 exponentials per path and ear), and the library call was a
//! quarter of the pulse's render.
//!
//! fdlibm's `e_exp.c`: x = k·ln 2 + r with ln 2 in Cody–Waite form (a head whose product with k is exact,
//! and a tail), e^r from its Remez rational form on |r| ≤ ½ ln 2, then scaled by 2^k. Within 1 ulp of
//! the library's value for |x| ≤ [`FAST_RANGE`] (tested over the whole range); beyond it, or for
//! non-finite input, it returns what `f64::exp` does.

use crate::ROUNDING;

/// Largest |x| taken here: 2^k then stays a normal number, so the scaling is one exact multiply.
pub const FAST_RANGE: f64 = 708.0;

const LOG2_E: f64 = std::f64::consts::LOG2_E;
/// ln 2 to 32 bits (its product with |k| ≤ 1022 is exact).
const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
/// ln 2 − `LN2_HI`.
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;

const P1: f64 = 1.666_666_666_666_660_190_37e-1;
const P2: f64 = -2.777_777_777_701_559_338_42e-3;
const P3: f64 = 6.613_756_321_437_934_361_17e-5;
const P4: f64 = -1.653_390_220_546_525_153_90e-6;
const P5: f64 = 4.138_136_797_057_238_460_39e-8;

/// e^x for |x| ≤ [`FAST_RANGE`], without branches so that a loop of it vectorises.
#[inline(always)]
fn exp_in_range(x: f64) -> f64 {
    let shifted = x * LOG2_E + ROUNDING;
    let k = shifted - ROUNDING;
    let hi = x - k * LN2_HI;
    let lo = k * LN2_LO;
    let r = hi - lo;
    let t = r * r;
    let c = r - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
    let y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi);
    // 2^k: the integer sits in the low bits of `shifted`; the bits above it leave with the shift.
    let two_to_k = f64::from_bits(shifted.to_bits().wrapping_add(1023) << 52);
    y * two_to_k
}

/// e^x, the value [`exp_batch`] gives for the same argument (for scalar code that must agree with a
/// batch bit for bit).
#[inline]
pub fn exp(x: f64) -> f64 {
    // Negated test so that NaN takes the library path too.
    if !(x.abs() <= FAST_RANGE) {
        return x.exp();
    }
    exp_in_range(x)
}

/// e^x of every element of `x` into `out` (the shorter sets the count), in a loop the compiler
/// vectorises (AVX2 where the processor has it); elements beyond [`FAST_RANGE`] or not finite take
/// `f64::exp`.
pub fn exp_batch(x: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { exp_batch_avx2(x, out) };
        return;
    }
    exp_batch_portable(x, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn exp_batch_avx2(x: &[f64], out: &mut [f64]) {
    exp_batch_portable(x, out);
}

#[inline(always)]
fn exp_batch_portable(x: &[f64], out: &mut [f64]) {
    let n = x.len().min(out.len());
    let (x, out) = (&x[..n], &mut out[..n]);
    let mut all_in_range = true;
    for (o, &v) in out.iter_mut().zip(x) {
        *o = exp_in_range(v);
        all_in_range &= v.abs() <= FAST_RANGE;
    }
    if !all_in_range {
        for (o, &v) in out.iter_mut().zip(x) {
            // Negated test so that NaN takes the library path too.
            if !(v.abs() <= FAST_RANGE) {
                *o = v.exp();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two positive finite values.
    fn ulps(a: f64, b: f64) -> u64 {
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn within_one_ulp_of_the_library_over_the_whole_range() {
        let n = 2_000_001;
        let x: Vec<f64> = (0..n).map(|i| -FAST_RANGE + 2.0 * FAST_RANGE * i as f64 / (n - 1) as f64).collect();
        let mut out = vec![0.0; n];
        exp_batch(&x, &mut out);
        let mut worst = 0;
        for (&v, &e) in x.iter().zip(&out) {
            let d = ulps(e, v.exp());
            assert!(d <= 1, "exp({v}) = {e}, library {}", v.exp());
            worst = worst.max(d);
        }
        assert!(worst <= 1);
    }

    #[test]
    fn the_scalar_gives_the_batch_values_bit_for_bit() {
        let x: Vec<f64> = (0..20_001).map(|i| -800.0 + 0.08 * i as f64).chain([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0]).collect();
        let mut out = vec![0.0; x.len()];
        exp_batch(&x, &mut out);
        for (&v, &e) in x.iter().zip(&out) {
            assert_eq!(exp(v).to_bits(), e.to_bits(), "exp({v})");
        }
    }

    #[test]
    fn small_arguments_halfway_points_and_exact_values() {
        let mut x = vec![0.0, -0.0, 1.0, -1.0, 0.5, 1e-300, -1e-300, 1e-17, 2.0 * std::f64::consts::LN_2, -0.5 * std::f64::consts::LN_2];
        // Either side of the points where the nearest k changes.
        for k in -1000..1000 {
            let edge = (k as f64 + 0.5) * std::f64::consts::LN_2;
            x.extend([edge, f64::from_bits(edge.to_bits() + 1), f64::from_bits(edge.to_bits() - 1)]);
        }
        x.retain(|v| v.abs() <= FAST_RANGE);
        let mut out = vec![0.0; x.len()];
        exp_batch(&x, &mut out);
        for (&v, &e) in x.iter().zip(&out) {
            assert!(ulps(e, v.exp()) <= 1, "exp({v}) = {e}, library {}", v.exp());
        }
        assert_eq!(out[0], 1.0);
        assert_eq!(out[1], 1.0);
    }

    #[test]
    fn out_of_range_and_non_finite_take_the_library() {
        let x = [709.5, -709.5, -745.2, -800.0, 1000.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, 3.0];
        let mut out = [0.0; 9];
        exp_batch(&x, &mut out);
        for (&v, &e) in x.iter().zip(&out).take(7) {
            assert_eq!(e.to_bits(), v.exp().to_bits(), "exp({v})");
        }
        assert!(out[7].is_nan());
        assert!(ulps(out[8], 3f64.exp()) <= 1);
        // The shorter of the two sets the count.
        let mut short = [7.0; 2];
        exp_batch(&x[..1], &mut short);
        assert_eq!(short[1], 7.0);
    }
}
