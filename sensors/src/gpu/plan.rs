//! The direct (kernel-free) synthesis plan of one pulse, the formulation the GPU evaluates.
//!
//! With the band interpolation of [`crate::synthesis`] (cubic weights w_b(f) over the band centres,
//! Σ_b w_b = 1) the spectrum of a channel on bin k of the CPU synthesiser's N-point grid (f_k = k·fs/N) is
//! Y[k] = X[k] H[k] Σ_b w_b[k] Σ_p a_{p,b} e^{−j2π k d_p}, d_p = δ_p·fs/N cycles per bin,
//! δ_p = τ_p − t_grid. At most four consecutive bands have a non-zero weight at a bin (b₀ … b₀ + 3), so
//! Y[k] = Σ_{i<4} c_i[k] S_{b₀+i}[k] with c = X·H·w and S_b[k] = Σ_p a_{p,b} e^{−j2π k d_p}: the exact sum
//! over paths (each path an arrival of [`crate::arrivals`]), no fractional-delay kernel. The band layout, supports and weights are those of
//! the CPU synthesiser (the same signal band at the same spectrum floor), so both backends synthesise the
//! same model and differ only by the CPU's kernel approximation (below −60 dB) and f32 rounding.
//!
//! Phase accuracy in f32: d_p is reduced modulo 1 in f64 and stored as a 32-bit fixed-point fraction
//! D_p = round(frac(d_p)·2³²); the phase of bin k is then k·D_p mod 2³² in wrapping integer arithmetic,
//! exact apart from the rounding of D_p (at most k/2 units of 2⁻³² cycle: < 4·10⁻⁶ cycle for k < 32 768).

use std::sync::Arc;

use realfft::{ComplexToReal, RealFftPlanner};
use rustfft::num_complex::{Complex32, Complex64};

use crate::engine::EchoEngine;
use crate::synthesis::{band_edges, band_layout, band_weights, covered_bins, waveform_spectrum};

/// Direct-synthesis plan of one pulse (one per configured pulse of a sensor).
#[derive(Clone)]
pub struct DirectPlan {
    fs_hz: f64,
    fft_len: usize,
    output_len: usize,
    /// Output sample 0 sits at this index of the inverse FFT.
    output_offset: usize,
    /// Time of grid sample 0 after the emission reference, s.
    grid_start_s: f64,
    delay_range_s: (f64, f64),
    bands: usize,
    /// First bin of the signal band; the plan covers bins k_first .. k_first + coef.len().
    k_first: usize,
    /// Per bin: the first band b₀ with a weight.
    band_first: Vec<u32>,
    /// Per bin: c_i = X·H·w_{b₀+i} (zero for bands beyond the last).
    coef: Vec<[Complex64; 4]>,
    inverse: Arc<dyn ComplexToReal<f64>>,
}

/// Why a plan could not be made (the CPU synthesiser's layout is not the one this plan reproduces).
#[derive(Debug, thiserror::Error)]
#[error("direct synthesis plan of pulses[{pulse}]: {message}")]
pub struct PlanError {
    /// Index of the pulse in the sensor config.
    pub pulse: usize,
    /// What differs.
    pub message: String,
}

impl DirectPlan {
    /// Plans pulse `pulse` of `engine` on the grid of its CPU synthesiser.
    pub fn new(engine: &EchoEngine, pulse: usize) -> Result<DirectPlan, PlanError> {
        let err = |message: String| PlanError { pulse, message };
        let synth = engine.synthesizer(pulse);
        let config = engine.config();
        let fs = synth.fs_hz();
        let n = synth.fft_len();
        let df = fs / n as f64;
        let output_len = synth.output_len();
        if n < output_len + 2 {
            return Err(err(format!("FFT length {n} shorter than the window of {output_len} samples")));
        }
        let response = engine.receiver_response().map_err(|e| err(e.to_string()))?;
        let x = waveform_spectrum(&config.pulses[pulse].sample(fs), n, &mut RealFftPlanner::new());
        let floor_db = config.synthesis.spectrum_floor_db;
        let (k_lo, k_hi) = band_edges(&x, floor_db, |k| response(k as f64 * df)).ok_or_else(|| err("empty signal band".into()))?;
        let nyquist = n / 2;
        let bins: Vec<usize> = synth.band_centres_hz().iter().map(|f| (f / df).round() as usize).collect();
        let bands = bins.len();
        // Band spacing as in the CPU synthesiser (its band centres must follow from it).
        let (expected, spacing) = band_layout(k_lo, k_hi, bands, nyquist);
        if bands > 1 && expected != bins {
            return Err(err(format!("band centre bins {bins:?} differ from the layout {expected:?}")));
        }
        // Bins and weights exactly as the CPU synthesiser lays them.
        let (start, end) = covered_bins(k_lo, k_hi, &bins, nyquist);
        let mut band_first = Vec::with_capacity(end + 1 - start);
        let mut coef = Vec::with_capacity(end + 1 - start);
        for k in start..=end {
            let (first, weights) = band_weights(k, &bins, spacing);
            let xh = x[k] * response(k as f64 * df);
            band_first.push(first as u32);
            coef.push(weights.map(|w| xh * w));
        }
        let offset = (n - output_len) / 2;
        let inverse = RealFftPlanner::<f64>::new().plan_fft_inverse(n);
        Ok(DirectPlan {
            fs_hz: fs,
            fft_len: n,
            output_len,
            output_offset: offset,
            grid_start_s: synth.window_start_s() - offset as f64 / fs,
            delay_range_s: synth.delay_range_s(),
            bands,
            k_first: start,
            band_first,
            coef,
            inverse,
        })
    }

    /// Number B of bands (gains per path).
    pub fn bands(&self) -> usize {
        self.bands
    }

    /// First bin of the signal band.
    pub fn k_first(&self) -> usize {
        self.k_first
    }

    /// Number of bins of the signal band (one GPU invocation each per channel).
    pub fn bin_count(&self) -> usize {
        self.coef.len()
    }

    /// FFT length N of the grid.
    pub fn fft_len(&self) -> usize {
        self.fft_len
    }

    /// Per bin: the first band b₀ with a weight.
    pub fn band_first(&self) -> &[u32] {
        &self.band_first
    }

    /// Per bin: the coefficients c₀ … c₃ of bands b₀ … b₀ + 3.
    pub fn coefficients(&self) -> &[[Complex64; 4]] {
        &self.coef
    }

    /// True when a path at `delay_s` reaches the output window (others are skipped, as on the CPU).
    pub fn contributes(&self, delay_s: f64) -> bool {
        let (lo, hi) = self.delay_range_s;
        delay_s >= lo && delay_s <= hi
    }

    /// Phase step D_p of a path at `delay_s`: cycles per bin as a 32-bit fixed-point fraction.
    pub fn phase_step(&self, delay_s: f64) -> u32 {
        let cycles = (delay_s - self.grid_start_s) * self.fs_hz / self.fft_len as f64;
        let frac = cycles - cycles.floor();
        // frac·2³² rounds to at most 2³², which wraps to 0 (a whole cycle).
        ((frac * 4_294_967_296.0).round() as u64 & 0xFFFF_FFFF) as u32
    }

    /// Reference evaluation of the plan's spectrum in f64 (what the GPU computes in f32), for tests.
    pub fn spectrum_f64(&self, delays_s: &[f64], gains: &[Complex64]) -> Vec<Complex64> {
        let b_n = self.bands;
        let mut out = vec![Complex64::new(0.0, 0.0); self.bin_count()];
        for (p, &tau) in delays_s.iter().enumerate() {
            if !self.contributes(tau) {
                continue;
            }
            let step = self.phase_step(tau);
            let g = &gains[p * b_n..(p + 1) * b_n];
            for (i, o) in out.iter_mut().enumerate() {
                let k = (self.k_first + i) as u32;
                let phase = k.wrapping_mul(step) as f64 / 4_294_967_296.0;
                let e = Complex64::from_polar(1.0, -2.0 * std::f64::consts::PI * phase);
                let first = self.band_first[i] as usize;
                let sum: Complex64 = (0..4).map(|j| self.coef[i][j] * g[(first + j).min(b_n - 1)]).sum();
                *o += sum * e;
            }
        }
        out
    }

    /// Inverse real FFT of the signal-band spectrum `band` (bins k_first ..) into the output window
    /// `out` (`output_len` samples). `spectrum` and `time` are scratch of N/2 + 1 and N values.
    pub fn to_time(&self, band: &[Complex32], spectrum: &mut Vec<Complex64>, time: &mut Vec<f64>, out: &mut [f64]) {
        debug_assert_eq!(band.len(), self.bin_count(), "one value per bin of the signal band");
        debug_assert_eq!(out.len(), self.output_len, "output window length");
        spectrum.clear();
        spectrum.resize(self.fft_len / 2 + 1, Complex64::new(0.0, 0.0));
        time.resize(self.fft_len, 0.0);
        for (s, v) in spectrum[self.k_first..].iter_mut().zip(band) {
            *s = Complex64::new(v.re as f64, v.im as f64);
        }
        let last = spectrum.len() - 1;
        spectrum[0].im = 0.0;
        spectrum[last].im = 0.0;
        self.inverse.process(spectrum, time).expect("buffers sized by the plan; DC and Nyquist imaginary parts cleared");
        let scale = 1.0 / self.fft_len as f64;
        for (o, y) in out.iter_mut().zip(&time[self.output_offset..self.output_offset + self.output_len]) {
            *o = y * scale;
        }
    }
}

