//! Synthesis of received waveforms from many propagation paths, with exact fractional delays and no FFT
//! per path.
//!
//! The received signal is y(t) = Σ_p (h_p ∗ x)(t − τ_p): the transmitted pulse x filtered by each path's
//! response a_p(f) (emitter gain at departure × receiver gain at arrival × path transfer, BatSLAM eq. 1–6)
//! and delayed by its delay τ_p. In the frequency domain, Y(f) = X(f) Σ_p a_p(f) e^{−j2πfτ_p}.
//!
//! a_p(f) is smooth in frequency (the delay is taken out; factors that are not, a piston's rims and a
//! finite face's edges, are arrivals of their own: [`crate::arrivals`]), so it is evaluated at B band
//! centres f_b only and interpolated between them with Keys' cubic convolution weights w_b(f)
//! (Σ_b w_b = 1, third-order accurate, the outer bands by Keys' boundary condition; [`band_weights`]):
//! Y(f) = Σ_b X(f) w_b(f) T_b(f), T_b(f) = Σ_p a_{p,b} e^{−j2πfτ_p}.
//! Each T_b is needed only within ±2Δ (Δ the band spacing) of f_b, so it is computed at complex baseband:
//! T_b(f_b + ν) = Σ_p (a_{p,b} e^{−j2π f_b τ_p}) e^{−j2πντ_p}, the spectrum of an impulse train at a low
//! rate r ≥ 8Δ whose impulses sit at the exact (fractional) delays, laid down with a Kaiser-windowed sinc
//! kernel (flat to ±r/4, images suppressed beyond 3r/4). Per pulse this costs P·B·L multiply-adds (L kernel
//! taps), B short complex FFTs, one pass over the signal band and one inverse real FFT; all plans and
//! buffers are made once in [`Synthesizer::new`].

use std::f64::consts::PI;
use std::sync::Arc;

use realfft::{ComplexToReal, RealFftPlanner};
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};

use crate::config::ConfigError;
use crate::waveform::SampledWaveform;

/// Tuning of the synthesis (band count, kernel length, signal band, arrivals); the defaults keep the error
/// below −60 dB for path responses that are smooth over a band spacing. A piston's rims and a finite
/// face's edges are split off as arrivals of their own (`split_arrivals`); what is left with structure
/// finer than the spacing (pinna notches) converges only as the spacing resolves it.
/// `cargo run --release -p echoslam-sensors --example model_cost` measures a preset against 256 bands.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthesisConfig {
    /// Number B of band centres at which each path's response is evaluated (≥ 1) per pulse.
    pub bands: usize,
    /// Taps L of the fractional-delay kernel (even, 4–64).
    pub kernel_taps: usize,
    /// Spectrum level below the transmit spectrum's peak (power, dB, negative) that bounds the signal band.
    pub spectrum_floor_db: f64,
    /// Render a piston's two rim terms and a finite face's edge terms as arrivals of their own, with
    /// smooth gains (an exact rewriting that converges at few bands; [`crate::arrivals`]); false: one
    /// arrival per path, every factor interpolated between band centres.
    pub split_arrivals: bool,
    /// Arrivals whose mean power over the received pulse lies more than this far below the receiver
    /// noise power are left out (dB, negative; `-inf` keeps every arrival; no effect without noise).
    pub noise_floor_db: f64,
}

impl Default for SynthesisConfig {
    fn default() -> Self {
        SynthesisConfig { bands: 12, kernel_taps: 12, spectrum_floor_db: -60.0, split_arrivals: true, noise_floor_db: -60.0 }
    }
}

impl SynthesisConfig {
    /// Checks the parameters; `field` is the config path used in messages.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        if !(1..=256).contains(&self.bands) {
            return Err(ConfigError::new(format!("{field}.bands"), format!("must be 1–256, got {}", self.bands)));
        }
        if self.kernel_taps % 2 != 0 || !(4..=64).contains(&self.kernel_taps) {
            return Err(ConfigError::new(format!("{field}.kernel_taps"), format!("must be even and 4–64, got {}", self.kernel_taps)));
        }
        if !(self.spectrum_floor_db.is_finite() && self.spectrum_floor_db < -10.0) {
            return Err(ConfigError::new(
                format!("{field}.spectrum_floor_db"),
                format!("must be below −10 dB, got {}", self.spectrum_floor_db),
            ));
        }
        if !(self.noise_floor_db <= -10.0) {
            return Err(ConfigError::new(
                format!("{field}.noise_floor_db"),
                format!("must be −10 dB or lower (or -inf), got {}", self.noise_floor_db),
            ));
        }
        Ok(())
    }
}

/// Kaiser-windowed sinc h(x) = sinc(x)·I0(β√(1 − (2x/L)²))/I0(β), tabulated for linear interpolation.
#[derive(Clone, Debug)]
struct FractionalDelayKernel {
    taps: usize,
    per_unit: usize,
    table: Vec<f64>,
}

impl FractionalDelayKernel {
    /// Kaiser β for about 80 dB stop-band attenuation (Kaiser's formula 0.1102 (A − 8.7)).
    const BETA: f64 = 7.857;
    /// Table points per unit of the argument.
    const PER_UNIT: usize = 512;

    fn new(taps: usize) -> Self {
        let half = taps as f64 / 2.0;
        let i0_beta = bessel_i0(Self::BETA);
        let n = taps * Self::PER_UNIT + 2;
        let table = (0..n)
            .map(|i| {
                let x = -half + i as f64 / Self::PER_UNIT as f64;
                let u = x / half;
                if u.abs() >= 1.0 {
                    return 0.0;
                }
                let sinc = if x.abs() < 1e-12 { 1.0 } else { (PI * x).sin() / (PI * x) };
                sinc * bessel_i0(Self::BETA * (1.0 - u * u).sqrt()) / i0_beta
            })
            .collect();
        FractionalDelayKernel { taps, per_unit: Self::PER_UNIT, table }
    }

    /// Taps for a delay with fractional part `frac` ∈ [0, 1): tap l multiplies sample m0 − L/2 + 1 + l.
    #[inline]
    fn fill(&self, frac: f64, out: &mut [f64]) {
        // Argument x_l = l − (L/2 − 1) − frac; table index (x + L/2)·per_unit = (l + 1 − frac)·per_unit.
        let pos0 = (1.0 - frac) * self.per_unit as f64;
        let i0 = pos0.floor();
        let t = pos0 - i0;
        let base = i0 as usize;
        for (l, o) in out.iter_mut().enumerate().take(self.taps) {
            let i = base + l * self.per_unit;
            *o = self.table[i] + t * (self.table[i + 1] - self.table[i]);
        }
    }
}

/// Modified Bessel function I0 by its power series (enough terms for x ≤ 30).
fn bessel_i0(x: f64) -> f64 {
    let q = 0.25 * x * x;
    let mut term = 1.0;
    let mut sum = 1.0;
    for k in 1..200 {
        term *= q / (k as f64 * k as f64);
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

/// Smallest even n ≥ `at_least` of the form 2^a 3^b 5^c (fast FFT sizes).
pub fn fft_friendly_len(at_least: usize) -> usize {
    let mut n = at_least.max(2);
    loop {
        if n % 2 == 0 {
            let mut m = n;
            for p in [2, 3, 5] {
                while m % p == 0 {
                    m /= p;
                }
            }
            if m == 1 {
                return n;
            }
        }
        n += 1;
    }
}

/// The plan to synthesise channels of one transmitted pulse at one sample rate: immutable, shared by
/// every thread, each of which brings its own [`SynthesisScratch`].
#[derive(Clone)]
pub struct Synthesizer {
    fs_hz: f64,
    fft_len: usize,
    window_start_s: f64,
    grid_start_s: f64,
    output_offset: usize,
    output_len: usize,
    band_bins: Vec<usize>,
    band_centres_hz: Vec<f64>,
    band_spacing_bins: usize,
    /// Per band: first bin of its support and X·H_rx·w_b over the support.
    band_spectra: Vec<(usize, Vec<Complex64>)>,
    /// Mean power over the received pulse (filtered, length of the transmitted one) of an arrival of
    /// unit gain.
    pulse_power: f64,
    baseband_len: usize,
    /// Baseband samples per second of grid time (r = M·df).
    baseband_rate_hz: f64,
    delay_range_s: (f64, f64),
    kernel: FractionalDelayKernel,
    baseband_fft: Arc<dyn Fft<f64>>,
    inverse_fft: Arc<dyn ComplexToReal<f64>>,
}

/// The working buffers of one [`Synthesizer::synthesise`] call, owned by the caller and reused between
/// calls ([`Synthesizer::scratch`]).
#[derive(Clone, Debug, Default)]
pub struct SynthesisScratch {
    trains: Vec<Complex64>,
    spectrum: Vec<Complex64>,
    time: Vec<f64>,
    fft_scratch: Vec<Complex64>,
    inverse_scratch: Vec<Complex64>,
    taps: Vec<f64>,
}

impl Synthesizer {
    /// Plans the synthesis of `output_len` samples at `waveform.fs_hz` starting at `window_start_s` (time
    /// after the emission reference), for the transmitted `waveform` and the receiver's analog response
    /// `receiver_response(f_hz)` (filters; use `|_| 1` for none) whose impulse response lasts about
    /// `receiver_tail_s`. `field` names the sensor config in errors.
    pub fn new(
        waveform: &SampledWaveform,
        window_start_s: f64,
        output_len: usize,
        config: &SynthesisConfig,
        receiver_response: &dyn Fn(f64) -> Complex64,
        receiver_tail_s: f64,
        field: &str,
    ) -> Result<Synthesizer, ConfigError> {
        config.validate(&format!("{field}.synthesis"))?;
        let fs = waveform.fs_hz;
        let x_len = waveform.samples.len();
        if x_len == 0 || waveform.samples.iter().all(|v| *v == 0.0) {
            return Err(ConfigError::new(format!("{field}.pulses"), "the sampled waveform is empty"));
        }
        let mut real_planner = RealFftPlanner::<f64>::new();
        // Signal band from a trial spectrum of the waveform alone.
        let (band_lo_hz, band_hi_hz) = {
            let n = fft_friendly_len(4 * x_len + 64);
            let spectrum = waveform_spectrum(waveform, n, &mut real_planner);
            let (lo, hi) = band_edges(&spectrum, config.spectrum_floor_db, |k| receiver_response(k as f64 * fs / n as f64))
                .ok_or_else(|| ConfigError::new(format!("{field}.pulses"), "empty signal band"))?;
            (lo as f64 * fs / n as f64, hi as f64 * fs / n as f64)
        };
        let bands = config.bands;
        let spacing_hz = if bands > 1 { (band_hi_hz - band_lo_hz) / (bands - 1) as f64 } else { 0.5 * (band_hi_hz - band_lo_hz) };
        let spacing_hz = spacing_hz.max(fs * 1e-6);
        // Time margins: kernel half-length (L/2)/r with r ≥ 8Δ, the band weights' tails in time (a few
        // 1/Δ), the receiver filter's tail.
        let tails_s = config.kernel_taps as f64 / (16.0 * spacing_hz) + 4.0 / spacing_hz + receiver_tail_s;
        let pad = 2 * (tails_s * fs).ceil() as usize + 16;
        let x_first = waveform.first_index;
        let x_last = x_first + x_len as i64 - 1;
        let x_span = x_len;
        let output_offset = x_span + pad;
        let fft_len = fft_friendly_len(output_offset + output_len + x_span + pad);
        let df = fs / fft_len as f64;
        let grid_start_s = window_start_s - output_offset as f64 / fs;
        // Exact signal spectrum on the synthesis grid.
        let x_spectrum = waveform_spectrum(waveform, fft_len, &mut real_planner);
        let (k_lo, k_hi) = band_edges(&x_spectrum, config.spectrum_floor_db, |k| receiver_response(k as f64 * df))
            .ok_or_else(|| ConfigError::new(format!("{field}.pulses"), "empty signal band"))?;
        let nyquist_bin = fft_len / 2;
        let (band_bins, spacing_bins) = band_layout(k_lo, k_hi, bands, nyquist_bin);
        let baseband_len = fft_friendly_len(8 * spacing_bins + 4).max(16);
        let baseband_rate_hz = baseband_len as f64 * df;
        // Band spectra X·H·w_b over each band's support (the bins where its weight is not zero).
        let (first_bin, last_bin) = covered_bins(k_lo, k_hi, &band_bins, nyquist_bin);
        let mut band_spectra: Vec<(usize, Vec<Complex64>)> = vec![(usize::MAX, Vec::new()); bands];
        for k in first_bin..=last_bin {
            let (first, weights) = band_weights(k, &band_bins, spacing_bins);
            let xh = x_spectrum[k] * receiver_response(k as f64 * df);
            for (j, &w) in weights.iter().enumerate().filter(|(_, w)| **w != 0.0) {
                let (start, values) = &mut band_spectra[first + j];
                if *start == usize::MAX {
                    *start = k;
                }
                values.resize(k - *start, Complex64::new(0.0, 0.0));
                values.push(xh * w);
            }
        }
        for (start, _) in &mut band_spectra {
            if *start == usize::MAX {
                *start = first_bin;
            }
        }
        // Parseval over the positive-frequency bins the synthesis covers.
        let pulse_energy: f64 = (first_bin..=last_bin).map(|k| (x_spectrum[k] * receiver_response(k as f64 * df)).norm_sqr()).sum::<f64>()
            * 2.0
            / fft_len as f64;
        let pulse_power = pulse_energy / x_len as f64;
        let band_centres_hz = band_bins.iter().map(|k| *k as f64 * df).collect();
        // Paths whose delays lie outside this range contribute nothing to the output window.
        let delay_range_s = (
            window_start_s - (x_last as f64 + pad as f64 / 2.0) / fs,
            window_start_s + (output_len as f64 - x_first as f64 + pad as f64 / 2.0) / fs,
        );
        let mut planner = FftPlanner::<f64>::new();
        let baseband_fft = planner.plan_fft_forward(baseband_len);
        let inverse_fft = real_planner.plan_fft_inverse(fft_len);
        Ok(Synthesizer {
            fs_hz: fs,
            fft_len,
            window_start_s,
            grid_start_s,
            output_offset,
            output_len,
            band_bins,
            band_centres_hz,
            band_spacing_bins: spacing_bins,
            band_spectra,
            pulse_power,
            baseband_len,
            baseband_rate_hz,
            delay_range_s,
            kernel: FractionalDelayKernel::new(config.kernel_taps),
            baseband_fft,
            inverse_fft,
        })
    }

    /// Buffers sized for this plan's [`Synthesizer::synthesise`].
    pub fn scratch(&self) -> SynthesisScratch {
        let mut scratch = SynthesisScratch::default();
        self.fit(&mut scratch);
        scratch
    }

    /// Sizes `scratch` for this plan (a scratch made for another plan, or a default one, is resized).
    fn fit(&self, scratch: &mut SynthesisScratch) {
        let zero = Complex64::new(0.0, 0.0);
        scratch.trains.resize(self.bands() * self.baseband_len, zero);
        scratch.spectrum.resize(self.fft_len / 2 + 1, zero);
        scratch.time.resize(self.fft_len, 0.0);
        scratch.fft_scratch.resize(self.baseband_fft.get_inplace_scratch_len(), zero);
        scratch.inverse_scratch.resize(self.inverse_fft.get_scratch_len(), zero);
        scratch.taps.resize(self.kernel.taps, 0.0);
    }

    /// Frequencies f_b at which each path's response must be given, Hz (increasing).
    pub fn band_centres_hz(&self) -> &[f64] {
        &self.band_centres_hz
    }

    /// Mean power over the received pulse of an arrival of unit gain at every band (its filtered pulse's
    /// energy over the transmitted pulse's length in samples).
    pub fn pulse_power(&self) -> f64 {
        self.pulse_power
    }

    /// Number of bands B.
    pub fn bands(&self) -> usize {
        self.band_bins.len()
    }

    /// Output sample rate, Hz.
    pub fn fs_hz(&self) -> f64 {
        self.fs_hz
    }

    /// Time of output sample 0 after the emission reference, s.
    pub fn window_start_s(&self) -> f64 {
        self.window_start_s
    }

    /// Samples per output channel.
    pub fn output_len(&self) -> usize {
        self.output_len
    }

    /// FFT length of the synthesis grid (for reports and benchmarks).
    pub fn fft_len(&self) -> usize {
        self.fft_len
    }

    /// Delays (s) outside this range contribute nothing to the output window and are skipped.
    pub fn delay_range_s(&self) -> (f64, f64) {
        self.delay_range_s
    }

    /// Synthesises one channel: path p has delay `delays_s[p]` and complex response `gains[p·B + b]` at
    /// band centre b. Writes `output_len` samples to `out`.
    /// `scratch` holds the working buffers (any scratch: it is resized to this plan when it does not fit).
    pub fn synthesise(&self, scratch: &mut SynthesisScratch, delays_s: &[f64], gains: &[Complex64], out: &mut [f64]) {
        self.fit(scratch);
        let SynthesisScratch { trains, spectrum, time, fft_scratch, inverse_scratch, taps: kernel_taps } = scratch;
        let bands = self.bands();
        assert_eq!(gains.len(), delays_s.len() * bands, "gains must hold B values per path");
        assert_eq!(out.len(), self.output_len, "output buffer length");
        let m_len = self.baseband_len;
        let taps = self.kernel.taps;
        let half = taps / 2;
        trains.iter_mut().for_each(|c| *c = Complex64::new(0.0, 0.0));
        let df = self.fs_hz / self.fft_len as f64;
        let k0 = self.band_bins[0] as f64;
        let spacing = self.band_spacing_bins as f64;
        let (lo, hi) = self.delay_range_s;
        for (p, &tau) in delays_s.iter().enumerate() {
            if !(tau >= lo && tau <= hi) {
                continue;
            }
            let delta = tau - self.grid_start_s;
            // Baseband position d = δ·r; first tap at m0 − L/2 + 1.
            let d = delta * self.baseband_rate_hz;
            let m0 = d.floor();
            self.kernel.fill(d - m0, kernel_taps);
            let first = (m0 as i64 - half as i64 + 1).rem_euclid(m_len as i64) as usize;
            // e^{−j2π f_b δ} for f_b = (k0 + b·s)·df by recurrence.
            let mut rot = Complex64::from_polar(1.0, -2.0 * PI * k0 * df * delta);
            let step = Complex64::from_polar(1.0, -2.0 * PI * spacing * df * delta);
            let g = &gains[p * bands..(p + 1) * bands];
            for (b, gb) in g.iter().enumerate() {
                let a = gb * rot;
                rot *= step;
                let row = &mut trains[b * m_len..(b + 1) * m_len];
                if first + taps <= m_len {
                    for (slot, h) in row[first..first + taps].iter_mut().zip(kernel_taps.iter()) {
                        *slot += a * *h;
                    }
                } else {
                    for (l, h) in kernel_taps.iter().enumerate() {
                        row[(first + l) % m_len] += a * *h;
                    }
                }
            }
        }
        spectrum.iter_mut().for_each(|c| *c = Complex64::new(0.0, 0.0));
        for b in 0..bands {
            let row = &mut trains[b * m_len..(b + 1) * m_len];
            self.baseband_fft.process_with_scratch(row, fft_scratch);
            let kb = self.band_bins[b];
            let (start, values) = &self.band_spectra[b];
            for (i, xw) in values.iter().enumerate() {
                let k = start + i;
                let m = (k as i64 - kb as i64).rem_euclid(m_len as i64) as usize;
                spectrum[k] += xw * row[m];
            }
        }
        let last = spectrum.len() - 1;
        spectrum[0].im = 0.0;
        spectrum[last].im = 0.0;
        self.inverse_fft
            .process_with_scratch(spectrum, time, inverse_scratch)
            .expect("buffers sized by the plan; DC and Nyquist imaginary parts cleared");
        let scale = 1.0 / self.fft_len as f64;
        for (o, y) in out.iter_mut().zip(&time[self.output_offset..self.output_offset + self.output_len]) {
            *o = y * scale;
        }
    }
}

/// Centre bins of `bands` bands over the signal band `k_lo..=k_hi` and their spacing in bins (for one
/// band: the half-width that covers the signal band). The GPU plan lays its bands out with the same one.
pub(crate) fn band_layout(k_lo: usize, k_hi: usize, bands: usize, nyquist_bin: usize) -> (Vec<usize>, usize) {
    if bands == 1 {
        let centre = (k_lo + k_hi) / 2;
        return (vec![centre], (centre - k_lo).max(k_hi - centre).max(1));
    }
    let s = (k_hi - k_lo).div_ceil(bands - 1).max(1);
    let first = (((k_lo + k_hi) as i64 - (s * (bands - 1)) as i64) / 2).max(1) as usize;
    ((0..bands).map(|b| (first + b * s).min(nyquist_bin)).collect(), s)
}

/// The bins a synthesis covers: the signal band `k_lo..=k_hi` and the band centres `bins`, to Nyquist.
pub(crate) fn covered_bins(k_lo: usize, k_hi: usize, bins: &[usize], nyquist_bin: usize) -> (usize, usize) {
    let first = k_lo.min(bins[0]);
    let last = k_hi.max(bins[bins.len() - 1]).min(nyquist_bin);
    (first, last.max(first))
}

/// The interpolation weights of the bands at bin `k`: the first band they apply to and the weights of
/// it and the next three (Σ = 1). Between band centres Keys' cubic convolution (a = −½), whose outermost
/// intervals take the missing neighbour from Keys' boundary condition g₋₁ = 3g₀ − 3g₁ + g₂ (third order
/// at the ends too); beyond the outer centres the outer band's gain; with two bands, linear
/// interpolation. The GPU plan lays its bins out with the same weights.
pub(crate) fn band_weights(k: usize, bins: &[usize], spacing: usize) -> (usize, [f64; 4]) {
    let bands = bins.len();
    let last = bands - 1;
    let u = (k as f64 - bins[0] as f64) / spacing as f64;
    if bands == 1 || u <= 0.0 {
        return (0, [1.0, 0.0, 0.0, 0.0]);
    }
    if u >= last as f64 {
        return (last, [1.0, 0.0, 0.0, 0.0]);
    }
    let i = (u.floor() as usize).min(last - 1);
    let t = u - i as f64;
    if bands == 2 {
        return (0, [1.0 - t, t, 0.0, 0.0]);
    }
    let (t2, t3) = (t * t, t * t * t);
    let keys = [(-t3 + 2.0 * t2 - t) / 2.0, (3.0 * t3 - 5.0 * t2 + 2.0) / 2.0, (-3.0 * t3 + 4.0 * t2 + t) / 2.0, (t3 - t2) / 2.0];
    // Weights of bands i − 1 ..= i + 2, the missing outer ones folded onto the three nearest.
    let first = i.saturating_sub(1).min(bands.saturating_sub(4));
    let mut w = [0.0; 4];
    for (j, &kw) in keys.iter().enumerate() {
        let band = i as i64 - 1 + j as i64;
        if band < 0 {
            for (b, c) in [(0, 3.0), (1, -3.0), (2, 1.0)] {
                w[b - first] += c * kw;
            }
        } else if band > last as i64 {
            for (b, c) in [(last, 3.0), (last - 1, -3.0), (last - 2, 1.0)] {
                w[b - first] += c * kw;
            }
        } else {
            w[band as usize - first] += kw;
        }
    }
    (first, w)
}

/// Spectrum of `waveform` (time origin at index 0, negative times wrapped) on an `n`-point grid.
pub(crate) fn waveform_spectrum(waveform: &SampledWaveform, n: usize, planner: &mut RealFftPlanner<f64>) -> Vec<Complex64> {
    let fft = planner.plan_fft_forward(n);
    let mut input = vec![0.0; n];
    for (i, v) in waveform.samples.iter().enumerate() {
        let idx = (waveform.first_index + i as i64).rem_euclid(n as i64) as usize;
        input[idx] += v;
    }
    let mut out = fft.make_output_vec();
    fft.process(&mut input, &mut out).expect("buffers made by the plan");
    out
}

/// First and last bin where |X·H|² is within `floor_db` of its peak (the signal band; the GPU plan uses
/// the same one).
pub(crate) fn band_edges(spectrum: &[Complex64], floor_db: f64, response: impl Fn(usize) -> Complex64) -> Option<(usize, usize)> {
    let power: Vec<f64> = spectrum.iter().enumerate().map(|(k, x)| (x * response(k)).norm_sqr()).collect();
    let peak = power.iter().cloned().fold(0.0, f64::max);
    if !(peak > 0.0) {
        return None;
    }
    let threshold = peak * 10f64.powf(floor_db / 10.0);
    let lo = power.iter().position(|p| *p >= threshold)?;
    let hi = power.iter().rposition(|p| *p >= threshold)?;
    Some((lo.max(1), hi.max(lo.max(1))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::waveform::{WaveformConfig, Window};

    /// A Hann-windowed chirp: no step at its ends (the Hamming window's 8 % pedestal makes a step whose
    /// Gibbs ripple no band-limited synthesis can match to the continuous reference).
    fn chirp() -> WaveformConfig {
        WaveformConfig::HyperbolicChirp { start_hz: 100e3, end_hz: 20e3, duration_s: 3e-3, window: Window::Hann, peak_amplitude: 1.0 }
    }

    fn radar_pulse() -> WaveformConfig {
        WaveformConfig::GaussianPulse { centre_hz: 7.3e9, bandwidth_minus10db_hz: 3e9, peak_amplitude: 1.0 }
    }

    /// Reference: direct evaluation Σ_p a_p x(t − τ_p) of the analytic waveform (gains constant over f).
    fn direct(w: &WaveformConfig, t0: f64, fs: f64, n: usize, paths: &[(f64, f64)]) -> Vec<f64> {
        (0..n).map(|i| paths.iter().map(|(tau, a)| a * w.value_at(t0 + i as f64 / fs - tau)).sum()).collect()
    }

    fn max_abs(x: &[f64]) -> f64 {
        x.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    #[test]
    fn fractional_delays_match_direct_evaluation() {
        for (w, fs, t0, n, bands) in [(chirp(), 500e3, 2e-3, 6000, 10), (radar_pulse(), 39e9, 1e-9, 1200, 6)] {
            let sampled = w.sample(fs);
            let synth_cfg = SynthesisConfig { bands, ..SynthesisConfig::default() };
            let s = Synthesizer::new(&sampled, t0, n, &synth_cfg, &|_| Complex64::new(1.0, 0.0), 0.0, "t").unwrap();
            // Delays at arbitrary sub-sample positions inside the window.
            let span = n as f64 / fs;
            let paths: Vec<(f64, f64)> =
                (0..7).map(|i| (t0 + span * (0.1 + 0.11 * i as f64) + 0.37 / fs * i as f64, 1.0 / (1.0 + i as f64))).collect();
            let delays: Vec<f64> = paths.iter().map(|p| p.0).collect();
            let gains: Vec<Complex64> = paths.iter().flat_map(|p| std::iter::repeat(Complex64::new(p.1, 0.0)).take(bands)).collect();
            let mut out = vec![0.0; n];
            s.synthesise(&mut s.scratch(), &delays, &gains, &mut out);
            let reference = direct(&w, t0, fs, n, &paths);
            let err: Vec<f64> = out.iter().zip(&reference).map(|(a, b)| a - b).collect();
            let rel = max_abs(&err) / max_abs(&reference);
            // Kernel, truncation of the spectrum at −60 dB and the sampled transmit pulse: below −50 dB.
            assert!(rel < 3e-3, "fs {fs}: max error {rel:.2e} of peak");
        }
    }

    #[test]
    fn single_path_peak_lands_at_the_exact_sub_sample_delay() {
        let fs = 39e9;
        let w = radar_pulse();
        let t0 = 0.0;
        let n = 2600;
        let s = Synthesizer::new(&w.sample(fs), t0, n, &SynthesisConfig { bands: 6, ..Default::default() }, &|_| Complex64::new(1.0, 0.0), 0.0, "t").unwrap();
        for frac in [0.0, 0.25, 0.5, 0.73] {
            let tau = (1000.0 + frac) / fs;
            let gains = vec![Complex64::new(1.0, 0.0); 6];
            let mut out = vec![0.0; n];
            s.synthesise(&mut s.scratch(), &[tau], &gains, &mut out);
            // Envelope peak by the analytic signal is overkill: fit a parabola to the three largest samples
            // of the squared signal's local energy (sum over a carrier period) around the maximum.
            let energy: Vec<f64> = (0..n).map(|i| {
                let lo = i.saturating_sub(3);
                let hi = (i + 3).min(n - 1);
                out[lo..=hi].iter().map(|v| v * v).sum::<f64>()
            }).collect();
            let (i_max, _) = energy.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
            let (a, b, c) = (energy[i_max - 1], energy[i_max], energy[i_max + 1]);
            let peak = i_max as f64 + 0.5 * (a - c) / (a - 2.0 * b + c);
            assert!((peak - (1000.0 + frac)).abs() < 0.1, "frac {frac}: peak at {peak}");
            // And the waveform itself matches the delayed pulse sample by sample.
            let reference: Vec<f64> = (0..n).map(|i| w.value_at(i as f64 / fs - tau)).collect();
            let err = out.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(err < 2e-3, "frac {frac}: max error {err}");
        }
    }

    #[test]
    fn frequency_dependent_gain_is_interpolated_between_bands() {
        // A path whose gain rises linearly with frequency is reproduced exactly by the hat interpolation.
        let fs = 500e3;
        let w = chirp();
        let n = 4000;
        let t0 = 1e-3;
        let s = Synthesizer::new(&w.sample(fs), t0, n, &SynthesisConfig::default(), &|_| Complex64::new(1.0, 0.0), 0.0, "t").unwrap();
        let tau = 3.3e-3 + 0.4 / fs;
        let gains: Vec<Complex64> = s.band_centres_hz().iter().map(|f| Complex64::new(f / 60e3, 0.0)).collect();
        let mut out = vec![0.0; n];
        s.synthesise(&mut s.scratch(), &[tau], &gains, &mut out);
        // Reference: gain f/60 kHz is the derivative operator / (2π·60 kHz) applied with a phase of −90°:
        // a(f) = f/f_r ⇒ y(t) = (1/(2π f_r)) · H{x'}(t)… simpler: compare spectra bin by bin.
        let mut planner = RealFftPlanner::<f64>::new();
        let m = 8192;
        let fft = planner.plan_fft_forward(m);
        let mut a_in = vec![0.0; m];
        a_in[..n].copy_from_slice(&out);
        let mut a_out = fft.make_output_vec();
        fft.process(&mut a_in, &mut a_out).unwrap();
        let mut b_in = vec![0.0; m];
        for i in 0..n {
            b_in[i] = w.value_at(t0 + i as f64 / fs - tau);
        }
        let mut b_out = fft.make_output_vec();
        fft.process(&mut b_in, &mut b_out).unwrap();
        let peak = b_out.iter().map(|c| c.norm()).fold(0.0, f64::max);
        let mut worst: f64 = 0.0;
        for k in 0..m / 2 {
            let f = k as f64 * fs / m as f64;
            if (30e3..90e3).contains(&f) {
                worst = worst.max((a_out[k] - b_out[k] * (f / 60e3)).norm() / peak);
            }
        }
        assert!(worst < 5e-3, "worst spectral error {worst:.2e}");
    }

    #[test]
    fn fft_friendly_lengths() {
        assert_eq!(fft_friendly_len(1000), 1000);
        assert_eq!(fft_friendly_len(1001), 1024);
        assert_eq!(fft_friendly_len(29_300), 30_000);
    }
}
