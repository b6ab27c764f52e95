//! Takeuchi et al. front-end: the received waveform itself (or its envelope) over a range window is the
//! place signature, weighted by the sensitivity weight w_t = k·t (§3.3) that offsets the weakening of
//! distant echoes. Here t is written as range, w = k·r with r = c·t/2, so k is per metre.

use super::image::AreaResampler;
use super::{range_limits, 
    config_error, finite, positive, range_window, sample_range_m, Normalisation, RangeGain,
    SPEED_OF_LIGHT_M_PER_S,
};
use crate::dataset::{EchoBlock, SensorInfo};
use crate::error::SlamError;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Which signal of the range window forms the template.
/// Tags as in [`super::FrontEndConfig`]: `kind = "envelope"` (`"Envelope"` is read too).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RawSignal {
    /// Magnitude of the analytic signal (Hilbert transform by FFT over the range window).
    #[default]
    #[serde(alias = "Envelope")]
    Envelope,
    /// Full-wave rectified samples smoothed by a 1st-order low-pass (cheaper envelope).
    #[serde(alias = "RectifiedLowpass")]
    RectifiedLowpass {
        /// Low-pass cut-off (Hz).
        #[serde(default = "default_cutoff_hz")]
        cutoff_hz: f64,
    },
    /// The samples themselves (keep `output_samples` = 0 or near the sample count: averaging an RF
    /// waveform over several samples cancels it).
    #[serde(alias = "Waveform")]
    Waveform,
}

fn default_cutoff_hz() -> f64 {
    1e9
}

/// Parameters of the raw waveform front-end. Defaults follow Takeuchi et al. (range used to 9 m) for a
/// UWB radar. Default template: channels × 256 values (768 for the 3-pulse radar).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawWaveformConfig {
    /// Name of the sensor in the dataset header.
    pub sensor: String,
    /// Propagation speed (m/s) mapping the range window to times after emission, t = 2r/c.
    pub propagation_speed_m_per_s: f64,
    /// Near end of the range window (m).
    pub range_min_m: f64,
    /// Far end of the range window (m).
    pub range_max_m: f64,
    /// Envelope, rectified + low-pass, or waveform.
    pub signal: RawSignal,
    /// Sensitivity weight slope k (1/m): every sample is multiplied by k·r; 0 turns the weight off.
    pub sensitivity_k_per_m: f64,
    /// Samples per channel after area-averaging decimation; 0 keeps every sample of the window.
    pub output_samples: usize,
    /// Final scaling (Takeuchi's E_ij normalises by energy itself, so none by default).
    pub normalisation: Normalisation,
    /// Time-varying gain applied to the samples before everything else.
    pub range_gain: RangeGain,
}

impl Default for RawWaveformConfig {
    fn default() -> Self {
        RawWaveformConfig {
            sensor: "radar".to_string(),
            propagation_speed_m_per_s: SPEED_OF_LIGHT_M_PER_S,
            range_min_m: 0.3,
            range_max_m: 9.0,
            signal: RawSignal::Envelope,
            sensitivity_k_per_m: 1.0,
            output_samples: 256,
            normalisation: Normalisation::None,
            range_gain: RangeGain::None,
        }
    }
}

/// Largest sensitivity slope, 1/m: the weight k·r only scales a template, and beyond this its squared
/// sums leave the range of f32.
pub const MAX_SENSITIVITY_K_PER_M: f64 = 1e3;

impl RawWaveformConfig {
    pub fn validate(&self) -> Result<(), SlamError> {
        positive(
            self.propagation_speed_m_per_s,
            "frontend.propagation_speed_m_per_s",
        )?;
        range_limits(self.range_min_m, self.range_max_m)?;
        if let RawSignal::RectifiedLowpass { cutoff_hz } = self.signal {
            positive(cutoff_hz, "frontend.signal.cutoff_hz")?;
        }
        finite(self.sensitivity_k_per_m, "frontend.sensitivity_k_per_m")?;
        if self.sensitivity_k_per_m < 0.0 {
            return Err(config_error("frontend.sensitivity_k_per_m", "must be ≥ 0"));
        }
        super::at_most(self.sensitivity_k_per_m, MAX_SENSITIVITY_K_PER_M, "frontend.sensitivity_k_per_m")?;
        self.range_gain.validate("frontend.range_gain")
    }
}

pub(super) struct RawWaveform {
    config: RawWaveformConfig,
    channels: usize,
    samples: usize,
    start: usize,
    len: usize,
    out_len: usize,
    /// Range gain × sensitivity weight per window sample.
    weight: Vec<f32>,
    lowpass_alpha: f32,
    decimate: Option<AreaResampler>,
    fft: Option<(Arc<dyn Fft<f32>>, Arc<dyn Fft<f32>>)>,
    spectrum: Vec<Complex<f32>>,
    fft_scratch: Vec<Complex<f32>>,
    window: Vec<f32>,
}

impl RawWaveform {
    pub(super) fn new(config: &RawWaveformConfig, info: &SensorInfo) -> Result<Self, SlamError> {
        let c = config;
        let (start, end) = range_window(
            info,
            c.propagation_speed_m_per_s,
            c.range_min_m,
            c.range_max_m,
            "frontend",
        )?;
        let len = end - start;
        if len < 2 {
            return Err(config_error(
                "frontend.range_max_m",
                "the range window holds fewer than 2 samples",
            ));
        }
        if c.output_samples > len {
            return Err(config_error(
                "frontend.output_samples",
                &format!(
                    "{} is more than the {len} samples of the range window",
                    c.output_samples
                ),
            ));
        }
        let out_len = if c.output_samples == 0 {
            len
        } else {
            c.output_samples
        };
        let gain = c
            .range_gain
            .per_sample(info, c.propagation_speed_m_per_s, start, end);
        let weight = (0..len)
            .map(|i| {
                let r = sample_range_m(info, c.propagation_speed_m_per_s, start + i);
                let w = if c.sensitivity_k_per_m > 0.0 {
                    c.sensitivity_k_per_m * r
                } else {
                    1.0
                };
                (w * gain.as_ref().map_or(1.0, |g| g[i] as f64)) as f32
            })
            .collect();
        let fft = if c.signal == RawSignal::Envelope {
            let mut planner = FftPlanner::<f32>::new();
            Some((planner.plan_fft_forward(len), planner.plan_fft_inverse(len)))
        } else {
            None
        };
        let scratch_len = fft.as_ref().map_or(0, |(f, i)| {
            f.get_inplace_scratch_len().max(i.get_inplace_scratch_len())
        });
        let cutoff_hz = match c.signal {
            RawSignal::RectifiedLowpass { cutoff_hz } => cutoff_hz,
            _ => 0.0,
        };
        Ok(RawWaveform {
            config: c.clone(),
            channels: info.channels,
            samples: info.samples,
            start,
            len,
            out_len,
            weight,
            lowpass_alpha: (1.0 - (-2.0 * std::f64::consts::PI * cutoff_hz / info.fs_hz).exp())
                as f32,
            decimate: (out_len != len).then(|| AreaResampler::new(len, out_len)),
            spectrum: vec![Complex::default(); if fft.is_some() { len } else { 0 }],
            fft_scratch: vec![Complex::default(); scratch_len],
            fft,
            window: vec![0.0; len],
        })
    }

    pub(super) fn shape(&self) -> (usize, usize) {
        (self.channels, self.out_len)
    }

    pub(super) fn run(&mut self, block: &EchoBlock, out: &mut [f32]) {
        let len = self.len;
        for ch in 0..self.channels {
            let samples =
                &block.data[ch * self.samples + self.start..ch * self.samples + self.start + len];
            match (&self.config.signal, &self.fft) {
                (RawSignal::Envelope, Some((forward, inverse))) => {
                    for (z, &x) in self.spectrum.iter_mut().zip(samples) {
                        *z = Complex::new(x, 0.0);
                    }
                    forward.process_with_scratch(&mut self.spectrum, &mut self.fft_scratch);
                    // Analytic signal: keep DC (and Nyquist), double positive, zero negative frequencies.
                    let half = len / 2;
                    for (k, z) in self.spectrum.iter_mut().enumerate() {
                        let is_edge = k == 0 || (len % 2 == 0 && k == half);
                        if k > half {
                            *z = Complex::default();
                        } else if !is_edge {
                            *z *= 2.0;
                        }
                    }
                    inverse.process_with_scratch(&mut self.spectrum, &mut self.fft_scratch);
                    let scale = 1.0 / len as f32;
                    for ((w, z), &g) in self.window.iter_mut().zip(&self.spectrum).zip(&self.weight)
                    {
                        *w = z.norm() * scale * g;
                    }
                }
                (RawSignal::RectifiedLowpass { .. }, _) => {
                    let mut y = 0.0f32;
                    for ((w, &x), &g) in self.window.iter_mut().zip(samples).zip(&self.weight) {
                        y += self.lowpass_alpha * (x.abs() - y);
                        *w = y * g;
                    }
                }
                _ => {
                    for ((w, &x), &g) in self.window.iter_mut().zip(samples).zip(&self.weight) {
                        *w = x * g;
                    }
                }
            }
            let row = &mut out[ch * self.out_len..(ch + 1) * self.out_len];
            match &self.decimate {
                Some(d) => d.apply(&self.window, row),
                None => row.copy_from_slice(&self.window),
            }
        }
        self.config.normalisation.apply(out);
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{FrontEnd, FrontEndConfig};
    use super::*;
    use crate::dataset::EchoBlock;

    #[test]
    fn envelope_of_a_tone_burst_is_its_gaussian_envelope_times_the_weight() {
        let fs = 39e9;
        let samples = 4096;
        let info = sensor("radar", fs, 1, samples, vec![7.3e9]);
        let config = RawWaveformConfig {
            range_min_m: 0.0,
            range_max_m: 15.0,
            output_samples: 0,
            ..Default::default()
        };
        let mut fe = FrontEnd::new(
            &FrontEndConfig::RawWaveform(config),
            &header(vec![info.clone()]),
        )
        .unwrap();
        let centre = 2000.0;
        let width = 60.0;
        let data: Vec<f32> = (0..samples)
            .map(|n| {
                let x = (n as f64 - centre) / width;
                ((-0.5 * x * x).exp() * (2.0 * std::f64::consts::PI * 7.3e9 * n as f64 / fs).cos())
                    as f32
            })
            .collect();
        let t = fe
            .template(&frame(
                0,
                vec![EchoBlock {
                    channels: 1,
                    samples,
                    data,
                }],
            ))
            .unwrap();
        let (_, cols) = fe.template_shape();
        for n in (1500..2500).step_by(50) {
            if n >= cols {
                break;
            }
            let x = (n as f64 - centre) / width;
            let range = sample_range_m(&info, SPEED_OF_LIGHT_M_PER_S, n);
            let expected = (-0.5 * x * x).exp() * range;
            assert!(
                (t.values[n] as f64 - expected).abs() < 1e-3 * range.max(1.0),
                "sample {n}: {} vs {expected}",
                t.values[n]
            );
        }
    }

    #[test]
    fn decimated_shape() {
        let info = sensor("radar", 39e9, 3, 4096, vec![6.4e9, 7.3e9, 7.8e9]);
        let fe = FrontEnd::new(
            &FrontEndConfig::RawWaveform(Default::default()),
            &header(vec![info]),
        )
        .unwrap();
        assert_eq!(fe.template_shape(), (3, 256));
    }
}
