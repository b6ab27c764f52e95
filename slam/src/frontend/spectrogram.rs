//! RadarSLAM front-end: one STFT spectrogram per radar pulse (channel), cropped to a range window and to a
//! frequency window around the channel's centre frequency, in dB above a floor, the channels stacked
//! into one image, resized by area averaging and normalised.

use super::image::AreaResampler;
use super::{range_limits, 
    at_least, config_error, positive, range_window, Normalisation, RangeGain,
    SPEED_OF_LIGHT_M_PER_S,
};
use crate::dataset::{EchoBlock, SensorInfo};
use crate::error::SlamError;
use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Parameters of the radar spectrogram front-end. Defaults suit the RadarSLAM radar (39 GS/s, pulses at
/// 6.4 / 7.3 / 7.8 GHz, ~10 m range): 128-sample Hann windows (3.3 ns, 305 MHz bins), hop 32 samples.
/// Default template: 3 pulses × 8 frequency rows = 24 rows × 32 range columns = 768 values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RadarSpectrogramConfig {
    /// Name of the sensor in the dataset header.
    pub sensor: String,
    /// Propagation speed c0 (m/s) that maps the range window to times after emission, t = 2r/c0.
    pub propagation_speed_m_per_s: f64,
    /// Near end of the range window (m).
    pub range_min_m: f64,
    /// Far end of the range window (m).
    pub range_max_m: f64,
    /// STFT window length (samples), periodic Hann window.
    pub window_samples: usize,
    /// STFT hop between windows (samples).
    pub hop_samples: usize,
    /// Half width (Hz) of the frequency window kept around each channel's centre frequency.
    pub half_bandwidth_hz: f64,
    /// Floor (dB below the frame's strongest STFT bin over all channels); values are shifted so the floor is 0.
    pub dynamic_range_db: f64,
    /// Template rows per channel (frequency, after area averaging).
    pub rows_per_channel: usize,
    /// Template columns (range, after area averaging).
    pub cols: usize,
    /// Final scaling of the template.
    pub normalisation: Normalisation,
    /// Time-varying gain applied to the samples before the STFT.
    pub range_gain: RangeGain,
}

impl Default for RadarSpectrogramConfig {
    fn default() -> Self {
        RadarSpectrogramConfig {
            sensor: "radar".to_string(),
            propagation_speed_m_per_s: SPEED_OF_LIGHT_M_PER_S,
            range_min_m: 0.3,
            range_max_m: 10.0,
            window_samples: 128,
            hop_samples: 32,
            half_bandwidth_hz: 1.5e9,
            dynamic_range_db: 60.0,
            rows_per_channel: 8,
            cols: 32,
            normalisation: Normalisation::ZeroMeanUnitEnergy,
            range_gain: RangeGain::None,
        }
    }
}

impl RadarSpectrogramConfig {
    pub fn validate(&self) -> Result<(), SlamError> {
        positive(
            self.propagation_speed_m_per_s,
            "frontend.propagation_speed_m_per_s",
        )?;
        range_limits(self.range_min_m, self.range_max_m)?;
        at_least(self.window_samples, 4, "frontend.window_samples")?;
        at_least(self.hop_samples, 1, "frontend.hop_samples")?;
        positive(self.half_bandwidth_hz, "frontend.half_bandwidth_hz")?;
        positive(self.dynamic_range_db, "frontend.dynamic_range_db")?;
        super::at_most(self.dynamic_range_db, super::MAX_DYNAMIC_RANGE_DB, "frontend.dynamic_range_db")?;
        at_least(self.rows_per_channel, 1, "frontend.rows_per_channel")?;
        at_least(self.cols, 1, "frontend.cols")?;
        self.range_gain.validate("frontend.range_gain")
    }
}

/// Frequency crop of one channel: first FFT bin, and the resampler from its bins to the template rows.
struct ChannelCrop {
    first_bin: usize,
    rows: AreaResampler,
}

pub(super) struct RadarSpectrogram {
    config: RadarSpectrogramConfig,
    channels: usize,
    samples: usize,
    start: usize,
    frames: usize,
    crops: Vec<ChannelCrop>,
    /// Sum of the bins of all channels (rows of `db`).
    total_bins: usize,
    cols: AreaResampler,
    gain: Option<Vec<f32>>,
    hann: Vec<f32>,
    fft: Arc<dyn RealToComplex<f32>>,
    fft_in: Vec<f32>,
    fft_out: Vec<Complex<f32>>,
    fft_scratch: Vec<Complex<f32>>,
    /// Power in dB, `total_bins × frames`.
    db: Vec<f32>,
    /// One channel after the column resampling, `bins × cols`.
    resized_cols: Vec<f32>,
}

impl RadarSpectrogram {
    pub(super) fn new(
        config: &RadarSpectrogramConfig,
        info: &SensorInfo,
    ) -> Result<Self, SlamError> {
        let c = config;
        let (start, end) = range_window(
            info,
            c.propagation_speed_m_per_s,
            c.range_min_m,
            c.range_max_m,
            "frontend",
        )?;
        let len = end - start;
        if len < c.window_samples {
            return Err(config_error(
                "frontend.window_samples",
                &format!(
                    "{} samples is longer than the range window ({len} samples)",
                    c.window_samples
                ),
            ));
        }
        // A template is channels × rows × cols f32, kept for every place: one must fit the budget many
        // times over, checked before the resamplers are sized by it.
        let (rows, cols) = (c.rows_per_channel as f64, c.cols as f64);
        echoslam_numerics::budget::check(
            &format!("1024 templates of {} channels × {rows} rows × {cols} columns, which", info.channels),
            1024.0 * 4.0 * info.channels as f64 * rows * cols,
        )
        .map_err(|message| config_error(if rows >= cols { "frontend.rows_per_channel" } else { "frontend.cols" }, &message))?;
        let frames = 1 + (len - c.window_samples) / c.hop_samples;
        let bin_hz = info.fs_hz / c.window_samples as f64;
        let last_bin = c.window_samples / 2;
        let mut crops = Vec::with_capacity(info.channels);
        for ch in 0..info.channels {
            let centre_hz = info.channel_centre_hz.get(ch).copied().unwrap_or(0.0);
            if !(centre_hz > 0.0 && centre_hz < info.fs_hz / 2.0) {
                return Err(config_error(
                    &format!("sensors[{}].channel_centre_hz[{ch}]", info.name),
                    &format!(
                        "must lie in (0, fs/2 = {} Hz) for the spectrogram crop (is {centre_hz})",
                        info.fs_hz / 2.0
                    ),
                ));
            }
            let first = ((centre_hz - c.half_bandwidth_hz) / bin_hz).ceil().max(0.0) as usize;
            let last =
                (((centre_hz + c.half_bandwidth_hz) / bin_hz).floor() as usize).min(last_bin);
            if last < first {
                return Err(config_error(
                    "frontend.half_bandwidth_hz",
                    &format!(
                        "keeps no FFT bin (bins are {bin_hz:.3e} Hz wide) around {centre_hz} Hz"
                    ),
                ));
            }
            crops.push(ChannelCrop {
                first_bin: first,
                rows: AreaResampler::new(last - first + 1, c.rows_per_channel),
            });
        }
        let total_bins = crops.iter().map(|k| k.rows.input_len()).sum();
        let max_bins = crops.iter().map(|k| k.rows.input_len()).max().unwrap_or(0);
        let mut planner = RealFftPlanner::<f32>::new();
        let fft = planner.plan_fft_forward(c.window_samples);
        let hann = (0..c.window_samples)
            .map(|n| {
                (0.5 - 0.5
                    * (2.0 * std::f64::consts::PI * n as f64 / c.window_samples as f64).cos())
                    as f32
            })
            .collect();
        Ok(RadarSpectrogram {
            config: c.clone(),
            channels: info.channels,
            samples: info.samples,
            start,
            frames,
            crops,
            total_bins,
            cols: AreaResampler::new(frames, c.cols),
            gain: c
                .range_gain
                .per_sample(info, c.propagation_speed_m_per_s, start, end),
            hann,
            fft_in: fft.make_input_vec(),
            fft_out: fft.make_output_vec(),
            fft_scratch: fft.make_scratch_vec(),
            fft,
            db: vec![0.0; total_bins * frames],
            resized_cols: vec![0.0; max_bins * c.cols],
        })
    }

    pub(super) fn shape(&self) -> (usize, usize) {
        (
            self.channels * self.config.rows_per_channel,
            self.config.cols,
        )
    }

    /// STFT bins kept per channel and STFT frames over the range window (for tests and plots).
    #[cfg(test)]
    pub(super) fn grid(&self) -> (Vec<usize>, usize, usize, usize) {
        (
            self.crops.iter().map(|k| k.first_bin).collect(),
            self.crops[0].rows.input_len(),
            self.frames,
            self.start,
        )
    }

    pub(super) fn run(&mut self, block: &EchoBlock, out: &mut [f32]) {
        let window = self.config.window_samples;
        let hop = self.config.hop_samples;
        let mut row0 = 0;
        let mut peak_db = f32::NEG_INFINITY;
        for (ch, crop) in self.crops.iter().enumerate() {
            let samples = &block.data[ch * self.samples..(ch + 1) * self.samples];
            let bins = crop.rows.input_len();
            for f in 0..self.frames {
                let offset = f * hop;
                let first = self.start + offset;
                for n in 0..window {
                    let g = self.gain.as_ref().map_or(1.0, |g| g[offset + n]);
                    self.fft_in[n] = samples[first + n] * g * self.hann[n];
                }
                self.fft
                    .process_with_scratch(
                        &mut self.fft_in,
                        &mut self.fft_out,
                        &mut self.fft_scratch,
                    )
                    .expect("buffers come from the plan");
                for b in 0..bins {
                    let power = self.fft_out[crop.first_bin + b].norm_sqr();
                    let db = 10.0 * (power + 1e-30).log10();
                    peak_db = peak_db.max(db);
                    self.db[(row0 + b) * self.frames + f] = db;
                }
            }
            row0 += bins;
        }
        let floor = peak_db - self.config.dynamic_range_db as f32;
        for v in &mut self.db[..self.total_bins * self.frames] {
            *v = (*v - floor).max(0.0);
        }
        let out_cols = self.config.cols;
        let rows_per_channel = self.config.rows_per_channel;
        let mut row0 = 0;
        for (ch, crop) in self.crops.iter().enumerate() {
            let bins = crop.rows.input_len();
            for b in 0..bins {
                let src = &self.db[(row0 + b) * self.frames..(row0 + b + 1) * self.frames];
                self.cols.apply(
                    src,
                    &mut self.resized_cols[b * out_cols..(b + 1) * out_cols],
                );
            }
            let image =
                &mut out[ch * rows_per_channel * out_cols..(ch + 1) * rows_per_channel * out_cols];
            for col in 0..out_cols {
                crop.rows.apply_strided(
                    &self.resized_cols[col..],
                    out_cols,
                    &mut image[col..],
                    out_cols,
                );
            }
            row0 += bins;
        }
        self.config.normalisation.apply(out);
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::super::{FrontEnd, FrontEndConfig, Kind};
    use super::*;
    use crate::dataset::EchoBlock;

    /// A Gaussian-enveloped tone burst at `freq_hz` centred on sample `centre`.
    fn burst(
        samples: usize,
        fs_hz: f64,
        freq_hz: f64,
        centre: f64,
        width_samples: f64,
    ) -> Vec<f32> {
        (0..samples)
            .map(|n| {
                let x = (n as f64 - centre) / width_samples;
                ((-0.5 * x * x).exp()
                    * (2.0 * std::f64::consts::PI * freq_hz * n as f64 / fs_hz).cos())
                    as f32
            })
            .collect()
    }

    #[test]
    fn a_tone_burst_peaks_at_its_frequency_bin_and_time() {
        let fs = 39e9;
        let samples = 4096;
        let centres = vec![6.4e9, 7.3e9, 7.8e9];
        let info = sensor("radar", fs, 3, samples, centres.clone());
        // Identity resampling: one template row per FFT bin, one column per STFT frame.
        let probe = RadarSpectrogram::new(&RadarSpectrogramConfig::default(), &info).unwrap();
        let (_, bins, frames, start) = probe.grid();
        let config = RadarSpectrogramConfig {
            rows_per_channel: bins,
            cols: frames,
            ..Default::default()
        };
        let mut fe = FrontEnd::new(
            &FrontEndConfig::RadarSpectrogram(config.clone()),
            &header(vec![info]),
        )
        .unwrap();
        let first_bins = match &fe.kind {
            Kind::Radar(r) => r.grid().0,
            _ => unreachable!(),
        };
        let bin_hz = fs / config.window_samples as f64;
        // Channel 1 only: 7.1 GHz burst at a range of 6 m.
        let tone_hz = 7.1e9;
        let range_m = 6.0;
        let centre = 2.0 * range_m / SPEED_OF_LIGHT_M_PER_S * fs;
        let mut data = vec![0.0f32; 3 * samples];
        data[samples..2 * samples].copy_from_slice(&burst(samples, fs, tone_hz, centre, 40.0));
        let t = fe
            .template(&frame(
                0,
                vec![EchoBlock {
                    channels: 3,
                    samples,
                    data,
                }],
            ))
            .unwrap();
        let (rows, cols) = fe.template_shape();
        assert_eq!((rows, cols), (3 * bins, frames));
        let (arg, _) = t
            .values
            .iter()
            .enumerate()
            .fold((0, f32::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        let (row, col) = (arg / cols, arg % cols);
        assert_eq!(row / bins, 1, "peak in the channel holding the tone");
        let peak_hz = (first_bins[1] + row % bins) as f64 * bin_hz;
        assert!(
            (peak_hz - tone_hz).abs() <= bin_hz / 2.0,
            "peak at {peak_hz} Hz, tone {tone_hz} Hz"
        );
        let frame_centre =
            start as f64 + (col * config.hop_samples) as f64 + config.window_samples as f64 / 2.0;
        assert!(
            (frame_centre - centre).abs() <= config.hop_samples as f64 / 2.0,
            "peak frame centred on sample {frame_centre}, burst on {centre}"
        );
        let mean: f32 = t.values.iter().sum::<f32>() / t.values.len() as f32;
        let energy: f64 = t.values.iter().map(|&v| (v as f64).powi(2)).sum();
        assert!(
            mean.abs() < 1e-5 && (energy - 1.0).abs() < 1e-5,
            "mean {mean}, energy {energy}"
        );
    }

    #[test]
    fn default_template_shape_and_missing_centre_frequency() {
        let info = sensor("radar", 39e9, 3, 4096, vec![6.4e9, 7.3e9, 7.8e9]);
        let fe = FrontEnd::new(
            &FrontEndConfig::RadarSpectrogram(Default::default()),
            &header(vec![info]),
        )
        .unwrap();
        assert_eq!(fe.template_shape(), (24, 32));
        let info = sensor("radar", 39e9, 3, 4096, vec![6.4e9, 0.0, 7.8e9]);
        let err = FrontEnd::new(
            &FrontEndConfig::RadarSpectrogram(Default::default()),
            &header(vec![info]),
        )
        .err()
        .unwrap();
        assert!(
            err.to_string()
                .starts_with("sensors[radar].channel_centre_hz[1]"),
            "{err}"
        );
    }
}
