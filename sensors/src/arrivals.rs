//! A path's band response as a short sum of arrivals, each with its own delay offset.
//!
//! Synthesis interpolates a path's response between band centres, which converges only when the
//! response, its delay taken out, is compact in time against the inverse band spacing. Some factors are
//! not: a piston's off-axis response spans ±a·sinθ/c, a finite face's edge terms come up to milliseconds
//! after its specular return. Each such factor is written exactly as Σ_k g_k(f)·e^{−j2πfδ_k} with smooth
//! g_k ([`crate::pattern::piston_rim`], [`crate::paths::FresnelAperture::split`]), and a path's response
//! is the product of its factors: the arrivals (δ_k, g_k at every band centre) multiply out term by term.

use rustfft::num_complex::Complex64;

/// Arrivals relative to a path's delay: per arrival an offset (s, added to the delay) and one complex
/// gain per frequency of a fixed list.
#[derive(Clone, Debug, Default)]
pub struct Arrivals {
    width: usize,
    offsets_s: Vec<f64>,
    gains: Vec<Complex64>,
    /// Scratch of [`Arrivals::keep_above`]: each arrival's largest |gain|².
    peaks: Vec<f64>,
}

impl Arrivals {
    /// No arrivals, `width` gains each.
    pub fn new(width: usize) -> Self {
        Arrivals { width, offsets_s: Vec::new(), gains: Vec::new(), peaks: Vec::new() }
    }

    /// Removes every arrival and sets the number of gains per arrival.
    pub fn reset(&mut self, width: usize) {
        self.width = width;
        self.offsets_s.clear();
        self.gains.clear();
    }

    /// Gains per arrival.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of arrivals.
    pub fn len(&self) -> usize {
        self.offsets_s.len()
    }

    /// True when there is no arrival.
    pub fn is_empty(&self) -> bool {
        self.offsets_s.is_empty()
    }

    /// Offset of arrival `k`, s.
    pub fn offset_s(&self, k: usize) -> f64 {
        self.offsets_s[k]
    }

    /// Gains of arrival `k`.
    pub fn gains(&self, k: usize) -> &[Complex64] {
        &self.gains[k * self.width..(k + 1) * self.width]
    }

    /// Gains of arrival `k`, to be written.
    pub fn gains_mut(&mut self, k: usize) -> &mut [Complex64] {
        &mut self.gains[k * self.width..(k + 1) * self.width]
    }

    /// Appends an arrival at `offset_s` with zero gains and returns them to be written.
    pub fn push(&mut self, offset_s: f64) -> &mut [Complex64] {
        self.offsets_s.push(offset_s);
        let start = self.gains.len();
        self.gains.resize(start + self.width, Complex64::new(0.0, 0.0));
        &mut self.gains[start..]
    }

    /// Replaces the arrivals by one at offset 0 with zero gains and returns them to be written.
    pub fn single(&mut self) -> &mut [Complex64] {
        self.offsets_s.clear();
        self.gains.clear();
        self.push(0.0)
    }

    /// The product of these arrivals and `factor`'s (offsets add, gains multiply), through `scratch`,
    /// keeping the terms whose largest gain is at least `relative_floor` × the largest of all terms.
    pub fn multiply(&mut self, factor: &Arrivals, relative_floor: f64, scratch: &mut Arrivals) {
        scratch.product_of(self, factor, Complex64::new(1.0, 0.0));
        scratch.keep_above(relative_floor);
        std::mem::swap(self, scratch);
    }

    /// Sets these arrivals to the product of `a` and `b` (every pair: offsets add, gains multiply) times
    /// `factor`.
    pub fn product_of(&mut self, a: &Arrivals, b: &Arrivals, factor: Complex64) {
        debug_assert_eq!(a.width, b.width, "same frequencies");
        self.reset(a.width);
        self.gains.reserve(a.len() * b.len() * a.width);
        for i in 0..a.len() {
            for k in 0..b.len() {
                self.offsets_s.push(a.offsets_s[i] + b.offsets_s[k]);
                let pairs = a.gains(i).iter().zip(b.gains(k));
                if factor == Complex64::new(1.0, 0.0) {
                    self.gains.extend(pairs.map(|(x, y)| x * y));
                } else {
                    self.gains.extend(pairs.map(|(x, y)| x * y * factor));
                }
            }
        }
    }

    /// Drops the arrivals whose largest |gain| is below `relative_floor` × the largest |gain| of all
    /// (all-zero arrivals always), keeping the order of the others.
    pub fn keep_above(&mut self, relative_floor: f64) {
        let w = self.width.max(1);
        self.peaks.clear();
        self.peaks.extend(self.gains.chunks_exact(w).map(|g| g.iter().map(|v| v.norm_sqr()).fold(0.0, |m, v| if v > m { v } else { m })));
        let largest = self.peaks.iter().fold(0.0, |m: f64, &v| if v > m { v } else { m });
        let floor = largest * relative_floor * relative_floor;
        let mut kept = 0;
        for k in 0..self.offsets_s.len() {
            let p = self.peaks[k];
            if p > 0.0 && p >= floor {
                if kept != k {
                    self.offsets_s[kept] = self.offsets_s[k];
                    self.gains.copy_within(k * w..(k + 1) * w, kept * w);
                }
                kept += 1;
            }
        }
        self.offsets_s.truncate(kept);
        self.gains.truncate(kept * w);
    }

    /// Σ_k g_k(f_i)·e^{−j2πf_i·δ_k} at frequency index `i` of `f_hz` (the response the arrivals stand for).
    pub fn response_at(&self, i: usize, f_hz: f64) -> Complex64 {
        (0..self.len())
            .map(|k| self.gains(k)[i] * Complex64::from_polar(1.0, -2.0 * std::f64::consts::PI * f_hz * self.offsets_s[k]))
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_add_offsets_and_multiply_gains() {
        let mut a = Arrivals::new(2);
        a.push(0.0).copy_from_slice(&[Complex64::new(1.0, 0.0), Complex64::new(2.0, 0.0)]);
        a.push(1e-3).copy_from_slice(&[Complex64::new(0.0, 1.0), Complex64::new(0.0, 0.5)]);
        let mut b = Arrivals::new(2);
        b.push(-2e-4).copy_from_slice(&[Complex64::new(3.0, 0.0), Complex64::new(1.0, 0.0)]);
        b.push(5e-4).copy_from_slice(&[Complex64::new(1e-9, 0.0), Complex64::new(0.0, 0.0)]);
        let f = [40e3, 61e3];
        let expected: Vec<Complex64> = (0..2).map(|i| a.response_at(i, f[i]) * b.response_at(i, f[i])).collect();
        let mut scratch = Arrivals::default();
        let mut all = a.clone();
        all.multiply(&b, 0.0, &mut scratch);
        assert_eq!(all.len(), 4);
        assert!((all.offset_s(1) - 5e-4).abs() < 1e-18 && (all.offset_s(2) - 8e-4).abs() < 1e-18);
        for i in 0..2 {
            assert!((all.response_at(i, f[i]) - expected[i]).norm() < 1e-12);
        }
        // Terms below 1e-6 of the largest go; the order of the others stays.
        a.multiply(&b, 1e-6, &mut scratch);
        assert_eq!(a.len(), 2);
        assert_eq!((a.offset_s(0), a.gains(1)[0]), (-2e-4, Complex64::new(0.0, 3.0)));
    }
}
