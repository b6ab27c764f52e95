//! A short-time Fourier magnitude (dB) of one channel for `echoslam echo`'s PNGs: Hann window, 75 %
//! overlap, real FFT planned once.

use anyhow::{bail, Result};
use realfft::RealFftPlanner;
use std::path::Path;

pub struct Spectrogram {
    /// rows = frequency bins (row 0 = highest), cols = frames; dB re the maximum.
    pub db: Vec<f32>,
    pub rows: usize,
    pub cols: usize,
    pub fs_hz: f64,
    pub t0_s: f64,
    pub hop: usize,
}

impl Spectrogram {
    /// `radar` picks a short window (fine range resolution); sonar a 256-sample one.
    pub fn compute(signal: &[f32], fs_hz: f64, t0_s: f64, radar: bool) -> Result<Spectrogram> {
        let window = if radar { 64 } else { 256 }.min(signal.len().next_power_of_two());
        if signal.len() < window || window < 8 {
            bail!("spectrogram: {} samples are too few", signal.len());
        }
        let hop = window / 4;
        let cols = (signal.len() - window) / hop + 1;
        let bins = window / 2 + 1;
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(window);
        let (mut input, mut spectrum) = (fft.make_input_vec(), fft.make_output_vec());
        let hann: Vec<f32> =
            (0..window).map(|n| (0.5 - 0.5 * (2.0 * std::f64::consts::PI * n as f64 / window as f64).cos()) as f32).collect();
        let mut power = vec![0f32; bins * cols];
        for c in 0..cols {
            for (k, x) in input.iter_mut().enumerate() {
                *x = signal[c * hop + k] * hann[k];
            }
            fft.process(&mut input, &mut spectrum).map_err(|e| anyhow::anyhow!("{e}"))?;
            for (b, s) in spectrum.iter().enumerate() {
                power[(bins - 1 - b) * cols + c] = s.norm_sqr();
            }
        }
        let max = power.iter().cloned().fold(f32::MIN_POSITIVE, f32::max);
        let db = power.iter().map(|&p| (10.0 * (p / max).max(1e-8).log10()).max(-80.0)).collect();
        Ok(Spectrogram { db, rows: bins, cols, fs_hz, t0_s, hop })
    }

    pub fn plot(&self, path: &Path, title: &str) -> Result<()> {
        let title = format!(
            "{title}: 0–{:.4e} Hz (top) over {:.3e}–{:.3e} s, dB",
            self.fs_hz / 2.0,
            self.t0_s,
            self.t0_s + (self.cols * self.hop) as f64 / self.fs_hz
        );
        super::plots::heatmap(path, &title, self.rows, self.cols, &self.db)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tone_peaks_in_its_frequency_row() {
        let fs = 500_000.0;
        let f = 62_500.0; // bin 32 of a 256-point FFT at 500 kHz
        let signal: Vec<f32> = (0..4096).map(|n| (2.0 * std::f64::consts::PI * f * n as f64 / fs).sin() as f32).collect();
        let s = Spectrogram::compute(&signal, fs, 0.0, false).unwrap();
        let column = 3;
        let peak_row = (0..s.rows).max_by(|&a, &b| s.db[a * s.cols + column].total_cmp(&s.db[b * s.cols + column])).unwrap();
        let bin = s.rows - 1 - peak_row;
        assert_eq!(bin, 32, "the tone's bin");
        assert!(Spectrogram::compute(&signal[..4], fs, 0.0, false).is_err());
    }
}
