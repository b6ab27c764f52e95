//! White Gaussian noise in blocks: the samples of `rand_distr`'s `StandardNormal`, bit for bit and drawn
//! from the generator in the same order, at a fraction of the cost.
//!
//! `StandardNormal` is Marsaglia and Tsang's ziggurat with 256 layers: one 64-bit draw gives a layer i
//! (its low 8 bits) and u ∈ [−1, 1) (its high 52 bits); x = u·x_i is the sample when |x| < x_{i+1}
//! (98.8 % of draws). Otherwise the wedge test takes one more draw, or, in the base layer, the tail takes
//! two or more, and the loop starts again. Sampled one at a time behind the generator's buffer, the
//! accepted case costs 4–5 ns here, three times the generator's own 1.8 ns per draw.
//!
//! Here the draws of a block are taken at once, the accepted case is evaluated for all of them in a loop
//! the compiler vectorises, and the samples are then read off in order. A rejected draw continues from the
//! next draws of the block (then from the generator), exactly as the one-at-a-time loop would; a block
//! never takes more draws than it has samples left, so the generator ends where `StandardNormal` leaves it
//! and what draws from it next is unchanged.

mod tables;

use rand::Rng;
use tables::{ZIG_NORM_F, ZIG_NORM_R, ZIG_NORM_X};

/// Draws taken from the generator at once.
const BLOCK: usize = 256;

/// Adds `scale` times standard normal samples to `x`, the samples `rand_distr::StandardNormal` would
/// give from `rng`, and leaves `rng` where that would.
pub fn add_scaled_standard_normal(x: &mut [f64], scale: f64, rng: &mut impl Rng) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { add_scaled_avx2(x, scale, rng) };
        return;
    }
    add_scaled_portable(x, scale, rng);
}

/// [`add_scaled_standard_normal`] compiled for AVX2 (the same arithmetic: no fused multiply-adds).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn add_scaled_avx2(x: &mut [f64], scale: f64, rng: &mut impl Rng) {
    add_scaled_portable(x, scale, rng);
}

#[inline(always)]
fn add_scaled_portable(x: &mut [f64], scale: f64, rng: &mut impl Rng) {
    let mut draws = [0u64; BLOCK];
    let mut accepted = [0.0f64; BLOCK];
    let mut ok = [false; BLOCK];
    let mut done = 0;
    while done < x.len() {
        // At least one draw per sample: never more draws than samples left.
        let n = (x.len() - done).min(BLOCK);
        rng.fill(&mut draws[..n]);
        accepted_case(&draws[..n], &mut accepted[..n], &mut ok[..n]);
        let mut next = 0;
        while next < n {
            // A run of accepted draws, one sample each; then the rejected draw's loop.
            let run = accepted_run(&ok[next..n]);
            add_scaled(&mut x[done..done + run], scale, &accepted[next..next + run]);
            next += run;
            done += run;
            if next < n {
                let mut source = Draws { block: &draws[..n], next: &mut next, rng: &mut *rng };
                x[done] += scale * source.sample();
                done += 1;
            }
        }
    }
}

/// Length of the leading run of `true`, eight flags at a time (a rejection comes once in ≈ 80 draws).
#[inline(always)]
fn accepted_run(ok: &[bool]) -> usize {
    const ALL: u64 = 0x0101_0101_0101_0101;
    let mut run = 0;
    for chunk in ok.chunks_exact(8) {
        let flags = u64::from_le_bytes(std::array::from_fn(|k| chunk[k] as u8));
        if flags != ALL {
            return run + ((flags ^ ALL).trailing_zeros() / 8) as usize;
        }
        run += 8;
    }
    run + ok[run..].iter().position(|&o| !o).unwrap_or(ok.len() - run)
}

/// x += scale · s, element by element.
#[inline(always)]
fn add_scaled(x: &mut [f64], scale: f64, s: &[f64]) {
    for (v, s) in x.iter_mut().zip(s) {
        *v += scale * s;
    }
}

/// The ziggurat's first test for every draw: the sample u·x_i and whether it lies inside layer i.
#[inline(always)]
fn accepted_case(draws: &[u64], sample: &mut [f64], ok: &mut [bool]) {
    for ((&bits, s), ok) in draws.iter().zip(sample.iter_mut()).zip(ok.iter_mut()) {
        let (layer, _, x) = layer_and_sample(bits);
        *s = x;
        *ok = x.abs() < ZIG_NORM_X[layer + 1];
    }
}

/// Layer i (low 8 bits), u ∈ [−1, 1) from the high 52 bits (as a float in [2, 4) minus 3) and
/// x = u·x_i, as `rand_distr` forms them.
#[inline(always)]
fn layer_and_sample(bits: u64) -> (usize, f64, f64) {
    let layer = (bits & 0xff) as usize;
    let u = f64::from_bits((bits >> 12) | (1024u64 << 52)) - 3.0;
    (layer, u, u * ZIG_NORM_X[layer])
}

/// The draws after a rejected one: the rest of the block, then the generator.
struct Draws<'a, R: Rng> {
    block: &'a [u64],
    next: &'a mut usize,
    rng: &'a mut R,
}

impl<R: Rng> Draws<'_, R> {
    fn next_u64(&mut self) -> u64 {
        match self.block.get(*self.next) {
            Some(&bits) => {
                *self.next += 1;
                bits
            }
            None => self.rng.next_u64(),
        }
    }

    /// `rand_distr`'s ziggurat loop from the next draw on (the rejected draw is tested again first).
    fn sample(&mut self) -> f64 {
        loop {
            let bits = self.next_u64();
            let (layer, u, x) = layer_and_sample(bits);
            if x.abs() < ZIG_NORM_X[layer + 1] {
                return x;
            }
            if layer == 0 {
                return self.tail(u);
            }
            // Wedge: a uniform [0, 1) from the top 53 bits of one more draw.
            let uniform = (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            if ZIG_NORM_F[layer + 1] + (ZIG_NORM_F[layer] - ZIG_NORM_F[layer + 1]) * uniform < (-x * x / 2.0).exp() {
                return x;
            }
        }
    }

    /// A sample beyond the base layer's edge R (Marsaglia's tail method), on the side of `u`.
    fn tail(&mut self, u: f64) -> f64 {
        let (mut x, mut y) = (1.0f64, 0.0f64);
        while -2.0 * y < x * x {
            x = self.open01().ln() / ZIG_NORM_R;
            y = self.open01().ln();
        }
        if u < 0.0 {
            x - ZIG_NORM_R
        } else {
            ZIG_NORM_R - x
        }
    }

    /// A uniform (0, 1) from the high 52 bits of one draw (`rand`'s `Open01`).
    fn open01(&mut self) -> f64 {
        f64::from_bits((self.next_u64() >> 12) | (1023u64 << 52)) - (1.0 - f64::EPSILON / 2.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngCore, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    /// One sample at a time from `rand_distr`, the reference.
    fn reference(x: &mut [f64], scale: f64, rng: &mut impl Rng) {
        for v in x {
            let n: f64 = rng.sample(StandardNormal);
            *v += scale * n;
        }
    }

    fn same_bits(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits())
    }

    #[test]
    fn blocks_give_standard_normal_bit_for_bit_and_leave_the_generator_where_it_would() {
        // Lengths below, at and across the block size, called one after another on one generator (as the
        // channels of a pulse are): 2.4 M samples, ≈ 600 of them from the tail, ≈ 28 000 rejected at first.
        let lengths = [1usize, 255, 256, 257, 1000, 28_300, 28_301, 511, 0, 3];
        let mut ours = ChaCha8Rng::seed_from_u64(11);
        let mut theirs = ours.clone();
        let (mut tail, mut total) = (0usize, 0usize);
        for round in 0..40 {
            for &n in &lengths {
                let start: Vec<f64> = (0..n).map(|i| (i + round) as f64 * 0.25).collect();
                let (mut a, mut b) = (start.clone(), start.clone());
                add_scaled_standard_normal(&mut a, 0.5, &mut ours);
                reference(&mut b, 0.5, &mut theirs);
                assert!(same_bits(&a, &b), "round {round}, {n} samples");
                tail += a.iter().zip(&start).filter(|(v, s)| ((*v - *s) / 0.5).abs() > ZIG_NORM_R).count();
                total += n;
            }
            assert_eq!(ours.next_u64(), theirs.next_u64(), "generator after round {round}");
        }
        assert!(total > 2_000_000, "{total} samples");
        // P(|x| > R) = 2.6e-4: the tail ran hundreds of times.
        assert!(tail > 400, "{tail} tail samples of {total}");
    }

    /// A generator whose draws often fall in the base layer or at the layers' outer edges, so that
    /// rejections, wedge tests and tails come in runs and straddle block boundaries.
    struct Rejecting(ChaCha8Rng, u64);

    impl RngCore for Rejecting {
        fn next_u32(&mut self) -> u32 {
            self.next_u64() as u32
        }
        fn next_u64(&mut self) -> u64 {
            self.1 += 1;
            let bits = self.0.next_u64();
            match self.1 % 5 {
                0 => bits & !0xff,                  // base layer: tail or rejection
                1 => bits | (0xfff_ff00u64 << 36), // |u| close to 1: outside the layer
                _ => bits,
            }
        }
        fn fill_bytes(&mut self, dest: &mut [u8]) {
            rand::rand_core::impls::fill_bytes_via_next(self, dest)
        }
    }

    #[test]
    fn runs_of_rejections_across_blocks_give_the_same_samples() {
        let mut ours = Rejecting(ChaCha8Rng::seed_from_u64(3), 0);
        let mut theirs = Rejecting(ChaCha8Rng::seed_from_u64(3), 0);
        for n in [256usize, 700, 1, 4096, 255] {
            let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
            add_scaled_standard_normal(&mut a, 1.0, &mut ours);
            reference(&mut b, 1.0, &mut theirs);
            assert!(same_bits(&a, &b), "{n} samples");
            assert_eq!(ours.next_u64(), theirs.next_u64(), "generator after {n} samples");
        }
    }
}
