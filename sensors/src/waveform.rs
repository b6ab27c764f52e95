//! Transmit waveforms: the UWB Gaussian-modulated sine pulse of impulse radars and the hyperbolic chirp of
//! BatSLAM's sonar.
//!
//! Time origin: t = 0 is the emission reference of the pulse (the Gaussian's peak; the chirp's start), so
//! an echo over a path of delay τ is the waveform shifted by τ.

use std::f64::consts::PI;

use crate::config::{ConfigError, MAX_AMPLITUDE};

/// Amplitude window of a chirp.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Window {
    /// 0.54 − 0.46 cos(2πt/T) (BatSLAM).
    #[default]
    Hamming,
    /// 0.5 − 0.5 cos(2πt/T).
    Hann,
    /// No tapering.
    Rectangular,
}

impl Window {
    /// Window value at fraction `u` ∈ [0, 1] of the duration.
    pub fn value(self, u: f64) -> f64 {
        match self {
            Window::Hamming => 0.54 - 0.46 * (2.0 * PI * u).cos(),
            Window::Hann => 0.5 - 0.5 * (2.0 * PI * u).cos(),
            Window::Rectangular => 1.0,
        }
    }
}

/// One transmitted pulse (TOML: `kind = "gaussian_pulse"` or `kind = "hyperbolic_chirp"`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WaveformConfig {
    /// s(t) = A·exp(−t²/(2σ²))·cos(2π f_c t), σ = √(ln 10)/(π·B) so that the power spectrum is 10 dB down
    /// at f_c ± B/2; truncated where the envelope falls below 1e−7 (|t| > 5.68 σ).
    GaussianPulse {
        /// Centre (carrier) frequency, Hz.
        centre_hz: f64,
        /// Full −10 dB bandwidth of the power spectrum, Hz.
        bandwidth_minus10db_hz: f64,
        /// Peak amplitude (radar: volts at the antenna port; any linear unit the noise config shares).
        peak_amplitude: f64,
    },
    /// s(t) = A·w(t/T)·sin φ(t), 0 ≤ t ≤ T, instantaneous frequency hyperbolic from f0 to f1:
    /// f(t) = f0·f1·T / (f1·T + (f0 − f1)·t), phase φ(t) = 2π·f0·f1·T/(f0 − f1)·ln(1 + (f0 − f1)·t/(f1·T)).
    HyperbolicChirp {
        /// Frequency at t = 0, Hz (BatSLAM: 100 kHz).
        start_hz: f64,
        /// Frequency at t = T, Hz (BatSLAM: 20 kHz).
        end_hz: f64,
        /// Duration T, seconds (BatSLAM: 3 ms).
        duration_s: f64,
        /// Amplitude window.
        window: Window,
        /// Peak amplitude (sonar: pascal at 1 m on the emitter's axis).
        peak_amplitude: f64,
    },
}

impl WaveformConfig {
    /// Envelope threshold at which the Gaussian pulse is truncated.
    const GAUSSIAN_TRUNCATION: f64 = 1e-7;

    /// Checks the parameters; `field` is the config path used in messages.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        let positive = |name: &str, v: f64| -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.{name}"), format!("must be finite and > 0, got {v}")))
            }
        };
        let amplitude = |v: f64| -> Result<(), ConfigError> {
            positive("peak_amplitude", v)?;
            if v <= MAX_AMPLITUDE {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.peak_amplitude"), format!("must be ≤ {MAX_AMPLITUDE:e}, got {v}")))
            }
        };
        match self {
            WaveformConfig::GaussianPulse { centre_hz, bandwidth_minus10db_hz, peak_amplitude } => {
                positive("centre_hz", *centre_hz)?;
                positive("bandwidth_minus10db_hz", *bandwidth_minus10db_hz)?;
                amplitude(*peak_amplitude)?;
                if *bandwidth_minus10db_hz >= 2.0 * centre_hz {
                    return Err(ConfigError::new(
                        format!("{field}.bandwidth_minus10db_hz"),
                        format!("must be below 2 × centre_hz ({}), got {bandwidth_minus10db_hz}", 2.0 * centre_hz),
                    ));
                }
                Ok(())
            }
            WaveformConfig::HyperbolicChirp { start_hz, end_hz, duration_s, peak_amplitude, .. } => {
                positive("start_hz", *start_hz)?;
                positive("end_hz", *end_hz)?;
                positive("duration_s", *duration_s)?;
                amplitude(*peak_amplitude)?;
                if start_hz == end_hz {
                    return Err(ConfigError::new(format!("{field}.end_hz"), "must differ from start_hz (empty band)"));
                }
                Ok(())
            }
        }
    }

    /// Gaussian σ in seconds from the −10 dB bandwidth.
    fn sigma_s(bandwidth_minus10db_hz: f64) -> f64 {
        10f64.ln().sqrt() / (PI * bandwidth_minus10db_hz)
    }

    /// Time interval [start, end] in seconds outside which the waveform is zero.
    pub fn support_s(&self) -> (f64, f64) {
        match self {
            WaveformConfig::GaussianPulse { bandwidth_minus10db_hz, .. } => {
                let half = Self::sigma_s(*bandwidth_minus10db_hz) * (-2.0 * Self::GAUSSIAN_TRUNCATION.ln()).sqrt();
                (-half, half)
            }
            WaveformConfig::HyperbolicChirp { duration_s, .. } => (0.0, *duration_s),
        }
    }

    /// Nominal centre frequency, Hz (Gaussian: the carrier; chirp: its frequency at mid-duration).
    pub fn centre_hz(&self) -> f64 {
        match self {
            WaveformConfig::GaussianPulse { centre_hz, .. } => *centre_hz,
            // f(T/2) of the hyperbola = 2 f0 f1 / (f0 + f1), the harmonic mean.
            WaveformConfig::HyperbolicChirp { start_hz, end_hz, .. } => 2.0 * start_hz * end_hz / (start_hz + end_hz),
        }
    }

    /// Highest frequency in Hz at which the spectrum is still above `level_db` (negative, power, relative
    /// to its peak); for the chirp the swept band widened by 4/T for the window's spectral skirts.
    pub fn highest_frequency_hz(&self, level_db: f64) -> f64 {
        match self {
            WaveformConfig::GaussianPulse { centre_hz, bandwidth_minus10db_hz, .. } => {
                centre_hz + 0.5 * bandwidth_minus10db_hz * (level_db.abs() / 10.0).sqrt()
            }
            WaveformConfig::HyperbolicChirp { start_hz, end_hz, duration_s, .. } => start_hz.max(*end_hz) + 4.0 / duration_s,
        }
    }

    /// Instantaneous frequency at `t_s`, Hz (Gaussian: the carrier).
    pub fn instantaneous_frequency_hz(&self, t_s: f64) -> f64 {
        match self {
            WaveformConfig::GaussianPulse { centre_hz, .. } => *centre_hz,
            WaveformConfig::HyperbolicChirp { start_hz, end_hz, duration_s, .. } => {
                let (f0, f1, t_len) = (*start_hz, *end_hz, *duration_s);
                f0 * f1 * t_len / (f1 * t_len + (f0 - f1) * t_s)
            }
        }
    }

    /// Waveform value at `t_s`.
    pub fn value_at(&self, t_s: f64) -> f64 {
        let (start, end) = self.support_s();
        if t_s < start || t_s > end {
            return 0.0;
        }
        match self {
            WaveformConfig::GaussianPulse { centre_hz, bandwidth_minus10db_hz, peak_amplitude } => {
                let sigma = Self::sigma_s(*bandwidth_minus10db_hz);
                peak_amplitude * (-0.5 * (t_s / sigma).powi(2)).exp() * (2.0 * PI * centre_hz * t_s).cos()
            }
            WaveformConfig::HyperbolicChirp { start_hz, end_hz, duration_s, window, peak_amplitude } => {
                let (f0, f1, t_len) = (*start_hz, *end_hz, *duration_s);
                let phase = 2.0 * PI * f0 * f1 * t_len / (f0 - f1) * (1.0 + (f0 - f1) * t_s / (f1 * t_len)).ln();
                peak_amplitude * window.value(t_s / t_len) * phase.sin()
            }
        }
    }

    /// Samples the waveform at `fs_hz`: sample i is at time (`first_index` + i) / fs.
    pub fn sample(&self, fs_hz: f64) -> SampledWaveform {
        let (start, end) = self.support_s();
        let first_index = (start * fs_hz).ceil() as i64;
        let last_index = (end * fs_hz).floor() as i64;
        let samples = (first_index..=last_index).map(|n| self.value_at(n as f64 / fs_hz)).collect();
        SampledWaveform { fs_hz, first_index, samples }
    }
}

/// A waveform sampled at `fs_hz`; sample i is at time (`first_index` + i) / `fs_hz`.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledWaveform {
    pub fs_hz: f64,
    pub first_index: i64,
    pub samples: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use realfft::RealFftPlanner;
    use rustfft::num_complex::Complex64;
    use rustfft::FftPlanner;

    fn power_spectrum(w: &SampledWaveform, n: usize) -> Vec<f64> {
        let mut planner = RealFftPlanner::<f64>::new();
        let fft = planner.plan_fft_forward(n);
        let mut input = vec![0.0; n];
        input[..w.samples.len()].copy_from_slice(&w.samples);
        let mut out = fft.make_output_vec();
        fft.process(&mut input, &mut out).unwrap();
        out.iter().map(|c| c.norm_sqr()).collect()
    }

    #[test]
    fn x2_pulses_have_configured_centre_and_minus10db_bandwidth() {
        let fs = 39e9;
        for fc in [6.4e9, 7.3e9, 7.8e9] {
            let bw = 3.0e9;
            let w = WaveformConfig::GaussianPulse { centre_hz: fc, bandwidth_minus10db_hz: bw, peak_amplitude: 1.0 }.sample(fs);
            let n = 1 << 16;
            let p = power_spectrum(&w, n);
            let df = fs / n as f64;
            let (k_peak, peak) = p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
            let f_peak = k_peak as f64 * df;
            // The −10 dB edges by linear interpolation between bins.
            let edge = |range: &mut dyn Iterator<Item = usize>| -> f64 {
                let mut prev: Option<usize> = None;
                for k in range {
                    if p[k] < 0.1 * peak {
                        let kp = prev.unwrap();
                        let t = (p[kp] - 0.1 * peak) / (p[kp] - p[k]);
                        return (kp as f64 + t * (k as f64 - kp as f64)) * df;
                    }
                    prev = Some(k);
                }
                panic!("no edge");
            };
            let hi = edge(&mut (k_peak..p.len()));
            let lo = edge(&mut (0..=k_peak).rev());
            // Centre: the spectrum of the real pulse is the Gaussian at +fc plus its mirror at −fc, whose
            // tail shifts the peak slightly; ±2 % tolerance as specified.
            assert!((f_peak - fc).abs() / fc < 0.02, "centre {f_peak} vs {fc}");
            assert!(((hi - lo) - bw).abs() / bw < 0.02, "−10 dB bandwidth {} vs {bw}", hi - lo);
        }
    }

    #[test]
    fn chirp_instantaneous_frequency_follows_the_hyperbola() {
        let fs = 500e3;
        let cfg = WaveformConfig::HyperbolicChirp {
            start_hz: 100e3,
            end_hz: 20e3,
            duration_s: 3e-3,
            window: Window::Hamming,
            peak_amplitude: 1.0,
        };
        let w = cfg.sample(fs);
        assert_eq!(w.samples.len(), 1501);
        // Analytic signal by FFT (Hilbert transform), phase derivative by central differences.
        let n = 8192;
        let mut planner = FftPlanner::<f64>::new();
        let fwd = planner.plan_fft_forward(n);
        let inv = planner.plan_fft_inverse(n);
        let mut buf: Vec<Complex64> = (0..n).map(|i| Complex64::new(*w.samples.get(i).unwrap_or(&0.0), 0.0)).collect();
        fwd.process(&mut buf);
        for (k, c) in buf.iter_mut().enumerate() {
            let h = if k == 0 || k == n / 2 { 1.0 } else if k < n / 2 { 2.0 } else { 0.0 };
            *c *= h;
        }
        inv.process(&mut buf);
        let mut worst: f64 = 0.0;
        // Skip the first and last 5 % where the window is small and the Hilbert estimate has edge effects.
        for i in 75..1425 {
            let dphi = (buf[i + 1] * buf[i - 1].conj()).arg();
            let f_est = dphi / (2.0 * PI) * fs / 2.0;
            let f_true = cfg.instantaneous_frequency_hz(i as f64 / fs);
            worst = worst.max((f_est - f_true).abs() / f_true);
        }
        assert!(worst < 0.01, "worst relative instantaneous-frequency error {worst}");
        // End points of the hyperbola and its sign convention (falling sweep).
        assert!((cfg.instantaneous_frequency_hz(0.0) - 100e3).abs() < 1e-6);
        assert!((cfg.instantaneous_frequency_hz(3e-3) - 20e3).abs() < 1e-6);
        assert!(cfg.instantaneous_frequency_hz(1e-3) > cfg.instantaneous_frequency_hz(2e-3));
    }

    #[test]
    fn chirp_phase_derivative_is_the_instantaneous_frequency() {
        // Analytic phase against the hyperbola, by a fine numerical derivative (no sampling involved).
        let (f0, f1, t_len) = (100e3, 20e3, 3e-3);
        let phase = |t: f64| 2.0 * PI * f0 * f1 * t_len / (f0 - f1) * (1.0 + (f0 - f1) * t / (f1 * t_len)).ln();
        let cfg = WaveformConfig::HyperbolicChirp { start_hz: f0, end_hz: f1, duration_s: t_len, window: Window::Rectangular, peak_amplitude: 1.0 };
        for t in [0.1e-3, 1e-3, 2.5e-3] {
            let h = 1e-9;
            let f = (phase(t + h) - phase(t - h)) / (2.0 * h) / (2.0 * PI);
            assert!((f - cfg.instantaneous_frequency_hz(t)).abs() / f < 1e-6);
        }
    }

    #[test]
    fn bad_waveforms_name_the_field() {
        let e = WaveformConfig::HyperbolicChirp { start_hz: 20e3, end_hz: 20e3, duration_s: 3e-3, window: Window::Hamming, peak_amplitude: 1.0 }
            .validate("sonar.pulses[0]")
            .unwrap_err();
        assert!(e.to_string().starts_with("sonar.pulses[0].end_hz"), "{e}");
        let e = WaveformConfig::GaussianPulse { centre_hz: 6e9, bandwidth_minus10db_hz: f64::NAN, peak_amplitude: 1.0 }
            .validate("radar.pulses[1]")
            .unwrap_err();
        assert!(e.to_string().starts_with("radar.pulses[1].bandwidth_minus10db_hz"), "{e}");
    }
}
