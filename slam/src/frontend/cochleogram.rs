//! BatSLAM front-end (Steckel & Peremans 2013, eq. 7–11): a gammatone filterbank cochlea per ear,
//! half-wave rectification, a 1st-order low-pass, subsampling in time, log compression, Gaussian
//! smoothing, the ears concatenated (L|R) without per-ear normalisation, unit energy for the whole.
//!
//! The 4th-order gammatone h(t) = t³·e^{−2πbt}·cos(2πf_c t) (eq. 7) is realised as a cascade of four
//! complex one-pole filters with pole p = e^{−2πb/fs}·e^{j2πf_c/fs}: the cascade's impulse response is
//! C(n+3, 3)·pⁿ, whose real part is the sampled gammatone (C(n+3,3) ≈ n³/6). Each stage has gain
//! (1 − |p|), so the response at f_c is 1; the real output is 2·Re(y), unit gain for a real tone at f_c.
//! Cost: ~40 flops per sample and channel, 8 channels per vector block, no FFT, no allocation.

use super::image::GaussianSmoother;
use super::{range_limits, 
    at_least, config_error, positive, range_window, Normalisation, RangeGain,
    SPEED_OF_SOUND_M_PER_S,
};
use crate::dataset::{EchoBlock, SensorInfo};
use crate::error::SlamError;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Equivalent rectangular bandwidth (Hz) at `f_hz` after Glasberg & Moore (1990): 24.7·(4.37·f/1000 + 1).
pub fn erb_hz(f_hz: f64) -> f64 {
    24.7 * (4.37 * f_hz / 1000.0 + 1.0)
}

/// ERB-rate (number of ERBs below `f_hz`), Glasberg & Moore (1990): 21.4·log10(4.37·f/1000 + 1).
pub fn erb_rate(f_hz: f64) -> f64 {
    21.4 * (4.37 * f_hz / 1000.0 + 1.0).log10()
}

fn erb_rate_inverse(rate: f64) -> f64 {
    (10f64.powf(rate / 21.4) - 1.0) * 1000.0 / 4.37
}

/// `channels` centre frequencies (Hz) equally spaced on the ERB-rate scale from `low_hz` to `high_hz`
/// (both included; one channel sits halfway on the ERB-rate scale), ascending.
pub fn erb_spaced_centres_hz(low_hz: f64, high_hz: f64, channels: usize) -> Vec<f64> {
    let (lo, hi) = (erb_rate(low_hz), erb_rate(high_hz));
    if channels == 1 {
        return vec![erb_rate_inverse(0.5 * (lo + hi))];
    }
    (0..channels)
        .map(|k| erb_rate_inverse(lo + (hi - lo) * k as f64 / (channels - 1) as f64))
        .collect()
}

/// Ratio of the gammatone parameter b to the ERB for order 4: ERB = b·π·(2n−2)!·2^{−(2n−2)}/((n−1)!)²
/// = 0.9817·b, so b = 1.019·ERB (Patterson et al. 1992).
pub const GAMMATONE_B_PER_ERB: f64 = 1.019;

/// One gammatone channel: centre frequency and bandwidth parameter b (Hz) of eq. 7.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gammatone {
    pub centre_hz: f64,
    pub b_hz: f64,
}

impl Gammatone {
    /// The channel at `centre_hz` with b = 1.019 · erb_scale · ERB(f_c).
    pub fn at(centre_hz: f64, erb_scale: f64) -> Gammatone {
        Gammatone {
            centre_hz,
            b_hz: GAMMATONE_B_PER_ERB * erb_scale * erb_hz(centre_hz),
        }
    }
}

/// Parameters of the binaural cochleogram front-end; defaults follow BatSLAM (20–100 kHz chirp, 500 kS/s,
/// 200 Hz low-pass). Default template: 16 channels × (2 ears × 32 time bins) = 16 × 64 = 1024 values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SonarCochleogramConfig {
    /// Name of the sensor in the dataset header; all its channels (ears) are concatenated left to right.
    pub sensor: String,
    /// Speed of sound (m/s) mapping the range window to times after emission, t = 2r/c.
    pub speed_of_sound_m_per_s: f64,
    /// Near end of the range window (m); 0.55 m skips the 3 ms emission at 343 m/s.
    pub range_min_m: f64,
    /// Far end of the range window (m).
    pub range_max_m: f64,
    /// Lowest gammatone centre frequency (Hz).
    pub low_hz: f64,
    /// Highest gammatone centre frequency (Hz).
    pub high_hz: f64,
    /// Number of gammatone channels, ERB-spaced from low_hz to high_hz.
    pub channels: usize,
    /// Factor on the Glasberg & Moore ERB (1 = the human formula evaluated at ultrasonic frequencies;
    /// the BatSLAM text gives no bandwidth, so the factor is left to the user).
    pub erb_scale: f64,
    /// Cut-off (Hz) of the 1st-order low-pass after half-wave rectification (BatSLAM: 200 Hz).
    pub lowpass_cutoff_hz: f64,
    /// Time bins per ear over the range window (subsampling: the low-passed value at each bin centre).
    pub time_bins: usize,
    /// Log compression floor: dB below the strongest value of both ears; values are shifted so the floor is 0.
    pub dynamic_range_db: f64,
    /// Gaussian smoothing σ across channels (bins).
    pub smoothing_sigma_channels: f64,
    /// Gaussian smoothing σ along time (bins).
    pub smoothing_sigma_time_bins: f64,
    /// Final scaling of the whole template (BatSLAM eq. 11: unit energy).
    pub normalisation: Normalisation,
    /// Time-varying gain applied to the samples before the cochlea.
    pub range_gain: RangeGain,
}

impl Default for SonarCochleogramConfig {
    fn default() -> Self {
        SonarCochleogramConfig {
            sensor: "sonar".to_string(),
            speed_of_sound_m_per_s: SPEED_OF_SOUND_M_PER_S,
            range_min_m: 0.55,
            range_max_m: 10.0,
            low_hz: 20e3,
            high_hz: 100e3,
            channels: 16,
            erb_scale: 1.0,
            lowpass_cutoff_hz: 200.0,
            time_bins: 32,
            dynamic_range_db: 60.0,
            smoothing_sigma_channels: 1.0,
            smoothing_sigma_time_bins: 1.0,
            normalisation: Normalisation::UnitEnergy,
            range_gain: RangeGain::None,
        }
    }
}

impl SonarCochleogramConfig {
    pub fn validate(&self) -> Result<(), SlamError> {
        positive(
            self.speed_of_sound_m_per_s,
            "frontend.speed_of_sound_m_per_s",
        )?;
        range_limits(self.range_min_m, self.range_max_m)?;
        positive(self.low_hz, "frontend.low_hz")?;
        if !(self.high_hz.is_finite() && self.high_hz > self.low_hz) {
            return Err(config_error(
                "frontend.high_hz",
                &format!("must be > low_hz = {} Hz", self.low_hz),
            ));
        }
        at_least(self.channels, 1, "frontend.channels")?;
        positive(self.erb_scale, "frontend.erb_scale")?;
        positive(self.lowpass_cutoff_hz, "frontend.lowpass_cutoff_hz")?;
        at_least(self.time_bins, 1, "frontend.time_bins")?;
        // A template is channels × time bins f32 per ear, kept for every place: one must fit the budget
        // many times over (the filter bank's per-sample state is bounded by the sensor's window).
        echoslam_numerics::budget::check(
            &format!("1024 templates of {} channels × {} time bins (two ears), which", self.channels, self.time_bins),
            1024.0 * 8.0 * self.channels as f64 * self.time_bins as f64,
        )
        .map_err(|message| config_error("frontend.channels", &message))?;
        positive(self.dynamic_range_db, "frontend.dynamic_range_db")?;
        super::at_most(self.dynamic_range_db, super::MAX_DYNAMIC_RANGE_DB, "frontend.dynamic_range_db")?;
        // The kernel spans ±3σ; beyond the axis's own length smoothing is an average over it.
        for (v, f, axis, length) in [
            (
                self.smoothing_sigma_channels,
                "frontend.smoothing_sigma_channels",
                "channels",
                self.channels,
            ),
            (
                self.smoothing_sigma_time_bins,
                "frontend.smoothing_sigma_time_bins",
                "time_bins",
                self.time_bins,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0 && v <= length as f64) {
                return Err(config_error(
                    f,
                    &format!("must be in 0..={length} (frontend.{axis}), got {v}"),
                ));
            }
        }
        self.range_gain.validate("frontend.range_gain")
    }
}

const LANES: usize = 8;
type Lanes = [f32; LANES];

/// Coefficients of 8 gammatone channels processed together (unused lanes have zero gain).
#[derive(Clone, Debug)]
pub(crate) struct Bank8 {
    pole_re: Lanes,
    pole_im: Lanes,
    stage_gain: Lanes,
    lowpass_alpha: Lanes,
}

/// Filter state of 8 channels: four complex one-pole stages and the low-pass.
#[derive(Clone, Copy, Default)]
struct State8 {
    re: [Lanes; 4],
    im: [Lanes; 4],
    lowpass: Lanes,
}

impl Bank8 {
    pub(crate) fn new(channels: &[Gammatone], fs_hz: f64, lowpass_cutoff_hz: f64) -> Bank8 {
        let mut bank = Bank8 {
            pole_re: [0.0; LANES],
            pole_im: [0.0; LANES],
            stage_gain: [0.0; LANES],
            lowpass_alpha: [0.0; LANES],
        };
        for (l, g) in channels.iter().enumerate().take(LANES) {
            let radius = (-2.0 * PI * g.b_hz / fs_hz).exp();
            let angle = 2.0 * PI * g.centre_hz / fs_hz;
            bank.pole_re[l] = (radius * angle.cos()) as f32;
            bank.pole_im[l] = (radius * angle.sin()) as f32;
            bank.stage_gain[l] = (1.0 - radius) as f32;
            bank.lowpass_alpha[l] = (1.0 - (-2.0 * PI * lowpass_cutoff_hz / fs_hz).exp()) as f32;
        }
        bank
    }

    /// One input sample through the four stages; returns the real band-pass output 2·Re(y₄).
    #[inline(always)]
    fn step(&self, s: &mut State8, x: f32) -> Lanes {
        let mut in_re = [x; LANES];
        let mut in_im = [0.0f32; LANES];
        for k in 0..4 {
            for l in 0..LANES {
                let (yr, yi) = (s.re[k][l], s.im[k][l]);
                let nr =
                    self.stage_gain[l] * in_re[l] + self.pole_re[l] * yr - self.pole_im[l] * yi;
                let ni =
                    self.stage_gain[l] * in_im[l] + self.pole_re[l] * yi + self.pole_im[l] * yr;
                s.re[k][l] = nr;
                s.im[k][l] = ni;
                in_re[l] = nr;
                in_im[l] = ni;
            }
        }
        let mut out = [0.0f32; LANES];
        for l in 0..LANES {
            out[l] = 2.0 * in_re[l];
        }
        out
    }

    /// Band-pass output of every channel for `input` (row per sample), for tests of the filter response.
    #[cfg(test)]
    pub(crate) fn bandpass(&self, input: &[f32]) -> Vec<Lanes> {
        let mut s = State8::default();
        input.iter().map(|&x| self.step(&mut s, x)).collect()
    }

    /// The cochlea of eq. 8–9 on `input` (optionally times `gain`): gammatone, half-wave rectification,
    /// 1st-order low-pass; writes the low-passed value after each sample index in `picks` (ascending) to
    /// `out[k]`.
    #[inline(always)]
    fn cochlea_inline(
        &self,
        input: &[f32],
        gain: Option<&[f32]>,
        picks: &[usize],
        out: &mut [Lanes],
    ) {
        let mut s = State8::default();
        let mut next = 0;
        let end = picks.last().map_or(0, |&p| p + 1);
        for n in 0..end {
            let x = input[n] * gain.map_or(1.0, |g| g[n]);
            let band = self.step(&mut s, x);
            for l in 0..LANES {
                let rectified = band[l].max(0.0);
                s.lowpass[l] += self.lowpass_alpha[l] * (rectified - s.lowpass[l]);
            }
            while next < picks.len() && picks[next] == n {
                out[next] = s.lowpass;
                next += 1;
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn cochlea_avx2(
        &self,
        input: &[f32],
        gain: Option<&[f32]>,
        picks: &[usize],
        out: &mut [Lanes],
    ) {
        self.cochlea_inline(input, gain, picks, out)
    }

    /// [`Bank8::cochlea_inline`] compiled for AVX2 where the CPU has it (same arithmetic, same results).
    fn cochlea(&self, input: &[f32], gain: Option<&[f32]>, picks: &[usize], out: &mut [Lanes]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { return self.cochlea_avx2(input, gain, picks, out) }
        }
        self.cochlea_inline(input, gain, picks, out)
    }
}

pub(super) struct SonarCochleogram {
    config: SonarCochleogramConfig,
    ears: usize,
    samples: usize,
    banks: Vec<Bank8>,
    /// Sample index of each time bin's centre.
    picks: Vec<usize>,
    gain: Option<Vec<f32>>,
    /// Low-passed values per bank and time bin.
    lowpassed: Vec<Lanes>,
    smooth_channels: GaussianSmoother,
    smooth_time: GaussianSmoother,
    scratch: Vec<f32>,
}

impl SonarCochleogram {
    pub(super) fn new(
        config: &SonarCochleogramConfig,
        info: &SensorInfo,
    ) -> Result<Self, SlamError> {
        let c = config;
        if c.high_hz >= 0.5 * info.fs_hz {
            return Err(config_error(
                "frontend.high_hz",
                &format!(
                    "{} Hz must be below fs/2 = {} Hz of sensor {:?}",
                    c.high_hz,
                    0.5 * info.fs_hz,
                    info.name
                ),
            ));
        }
        let (start, end) = range_window(
            info,
            c.speed_of_sound_m_per_s,
            c.range_min_m,
            c.range_max_m,
            "frontend",
        )?;
        let len = end - start;
        if len < c.time_bins {
            return Err(config_error(
                "frontend.time_bins",
                &format!("more bins than the {len} samples of the range window"),
            ));
        }
        let picks: Vec<usize> = (0..c.time_bins)
            .map(|k| start + ((k as f64 + 0.5) * len as f64 / c.time_bins as f64) as usize)
            .collect();
        let channels: Vec<Gammatone> = erb_spaced_centres_hz(c.low_hz, c.high_hz, c.channels)
            .into_iter()
            .map(|f| Gammatone::at(f, c.erb_scale))
            .collect();
        let banks: Vec<Bank8> = channels
            .chunks(LANES)
            .map(|g| Bank8::new(g, info.fs_hz, c.lowpass_cutoff_hz))
            .collect();
        let last = picks.last().map_or(0, |&p| p + 1);
        Ok(SonarCochleogram {
            config: c.clone(),
            ears: info.channels,
            samples: info.samples,
            lowpassed: vec![[0.0; LANES]; banks.len() * c.time_bins],
            banks,
            picks,
            gain: c
                .range_gain
                .per_sample(info, c.speed_of_sound_m_per_s, 0, last),
            smooth_channels: GaussianSmoother::new(c.smoothing_sigma_channels),
            smooth_time: GaussianSmoother::new(c.smoothing_sigma_time_bins),
            scratch: vec![0.0; c.channels.max(c.time_bins)],
        })
    }

    pub(super) fn shape(&self) -> (usize, usize) {
        (self.config.channels, self.ears * self.config.time_bins)
    }

    pub(super) fn run(&mut self, block: &EchoBlock, out: &mut [f32]) {
        let bins = self.config.time_bins;
        let channels = self.config.channels;
        let cols = self.ears * bins;
        let mut peak = 0.0f32;
        for ear in 0..self.ears {
            let input = &block.data[ear * self.samples..(ear + 1) * self.samples];
            for (b, bank) in self.banks.iter().enumerate() {
                let out_bins = &mut self.lowpassed[b * bins..(b + 1) * bins];
                bank.cochlea(input, self.gain.as_deref(), &self.picks, out_bins);
                for (k, lanes) in out_bins.iter().enumerate() {
                    for (l, &v) in lanes.iter().enumerate() {
                        let ch = b * LANES + l;
                        if ch < channels {
                            out[ch * cols + ear * bins + k] = v;
                            peak = peak.max(v);
                        }
                    }
                }
            }
        }
        // Log compression, one floor for both ears (no per-ear normalisation, eq. 10).
        let range_db = self.config.dynamic_range_db as f32;
        let floor = if peak > 0.0 {
            peak * 10f32.powf(-range_db / 20.0)
        } else {
            f32::MIN_POSITIVE
        };
        for v in out.iter_mut() {
            *v = 20.0 * (v.max(floor) / floor).log10();
        }
        for ear in 0..self.ears {
            GaussianSmoother::smooth_image(
                &self.smooth_channels,
                &self.smooth_time,
                &mut out[ear * bins..],
                channels,
                bins,
                cols,
                &mut self.scratch,
            );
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
    use realfft::RealFftPlanner;

    /// |H(f)|² of a channel's band-pass output, measured from its impulse response by FFT.
    fn measured_power_response(g: Gammatone, fs: f64, n: usize) -> (Vec<f64>, f64) {
        let bank = Bank8::new(&[g], fs, 200.0);
        let mut impulse = vec![0.0f32; n];
        impulse[0] = 1.0;
        let response = bank.bandpass(&impulse);
        let mut input: Vec<f32> = response.iter().map(|lanes| lanes[0]).collect();
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(n);
        let mut spectrum = fft.make_output_vec();
        fft.process(&mut input, &mut spectrum).unwrap();
        (
            spectrum.iter().map(|c| c.norm_sqr() as f64).collect(),
            fs / n as f64,
        )
    }

    #[test]
    fn erb_formula_and_spacing() {
        assert!((erb_hz(1000.0) - 132.639).abs() < 1e-9);
        let centres = erb_spaced_centres_hz(20e3, 100e3, 16);
        assert!((centres[0] - 20e3).abs() < 1e-6 && (centres[15] - 100e3).abs() < 1e-5);
        let steps: Vec<f64> = centres
            .windows(2)
            .map(|w| erb_rate(w[1]) - erb_rate(w[0]))
            .collect();
        assert!(
            steps.iter().all(|s| (s - steps[0]).abs() < 1e-9),
            "{steps:?}"
        );
    }

    #[test]
    fn gammatone_centre_and_bandwidths_match_the_erb_formula_within_2_percent() {
        let fs = 500e3;
        let n = 1 << 17; // 3.8 Hz resolution; the slowest channel decays in < 1 ms
        for &f in &erb_spaced_centres_hz(20e3, 100e3, 6) {
            let g = Gammatone::at(f, 1.0);
            let (power, df) = measured_power_response(g, fs, n);
            let (peak_bin, peak) =
                power
                    .iter()
                    .enumerate()
                    .fold((0, 0.0), |b, (i, &p)| if p > b.1 { (i, p) } else { b });
            let peak_hz = peak_bin as f64 * df;
            assert!(
                (peak_hz - f).abs() / f < 0.02,
                "peak {peak_hz} Hz for f_c {f} Hz"
            );
            assert!(
                (peak.sqrt() - 1.0).abs() < 0.02,
                "gain at f_c {}",
                peak.sqrt()
            );
            let erb = power.iter().sum::<f64>() * df / peak;
            assert!(
                (erb / erb_hz(f) - 1.0).abs() < 0.02,
                "f_c {f}: measured ERB {erb}, formula {}",
                erb_hz(f)
            );
            let lo = (0..peak_bin)
                .rev()
                .find(|&i| power[i] < 0.5 * peak)
                .unwrap();
            let hi = (peak_bin..power.len())
                .find(|&i| power[i] < 0.5 * peak)
                .unwrap();
            let bw_3db = (hi - lo - 1) as f64 * df;
            // For order 4: −3 dB width = 2·b·√(2^{1/4} − 1) = 0.8865·ERB.
            let expected = 2.0 * g.b_hz * (2f64.powf(0.25) - 1.0).sqrt();
            assert!(
                (bw_3db / expected - 1.0).abs() < 0.02,
                "f_c {f}: −3 dB width {bw_3db}, expected {expected}"
            );
        }
    }

    fn sonar_frame(samples: usize, delays_s: &[(f64, f32, f32)]) -> EchoBlock {
        // Hyperbolic-like downward chirp 100 → 20 kHz, 3 ms, Hamming window, as echoes with (delay, gain L, gain R).
        let fs = 500e3;
        let len = (3e-3 * fs) as usize;
        let chirp: Vec<f32> = (0..len)
            .map(|n| {
                let t = n as f64 / fs;
                let (f0, f1, d) = (100e3, 20e3, 3e-3);
                // Hyperbolic sweep f(t) = f0·f1·d / (f1·d + (f0 − f1)·t), phase = ∫f.
                let k = (f0 - f1) / (f0 * f1 * d);
                let phase = 2.0 * PI * (1.0 + k * f0 * t).ln() / k;
                let w = 0.54 - 0.46 * (2.0 * PI * n as f64 / (len - 1) as f64).cos();
                (w * phase.sin()) as f32
            })
            .collect();
        let mut data = vec![0.0f32; 2 * samples];
        for &(delay, gl, gr) in delays_s {
            let d = (delay * fs) as usize;
            for (i, &c) in chirp.iter().enumerate() {
                if d + i < samples {
                    data[d + i] += gl * c;
                    data[samples + d + i] += gr * c;
                }
            }
        }
        EchoBlock {
            channels: 2,
            samples,
            data,
        }
    }

    #[test]
    fn cochleogram_has_unit_energy_keeps_interaural_differences_and_is_deterministic() {
        let samples = 31_500;
        let info = sensor("sonar", 500e3, 2, samples, vec![0.0, 0.0]);
        let mut fe = FrontEnd::new(&FrontEndConfig::default(), &header(vec![info])).unwrap();
        assert_eq!(fe.template_shape(), (16, 64));
        let block = sonar_frame(samples, &[(0.012, 1.0, 0.25), (0.030, 0.3, 0.3)]);
        let t = fe.template(&frame(0, vec![block.clone()])).unwrap();
        let energy: f64 = t.values.iter().map(|&v| (v as f64).powi(2)).sum();
        assert!((energy - 1.0).abs() < 1e-5, "energy {energy}");
        // The left ear hears the first echo 12 dB louder: its half of the template carries more energy.
        let (rows, cols) = fe.template_shape();
        let half = |ear: usize| -> f64 {
            (0..rows)
                .flat_map(|r| (0..cols / 2).map(move |c| (r, c)))
                .map(|(r, c)| (t.values[r * cols + ear * cols / 2 + c] as f64).powi(2))
                .sum()
        };
        assert!(
            half(0) > 1.1 * half(1),
            "left {} right {}",
            half(0),
            half(1)
        );
        // The strongest time bin of the left ear is the 12 ms echo (range 2.06 m).
        let bins = cols / 2;
        let col_energy: Vec<f64> = (0..bins)
            .map(|c| (0..rows).map(|r| t.values[r * cols + c] as f64).sum())
            .collect();
        let peak_col = col_energy
            .iter()
            .enumerate()
            .fold((0, f64::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b })
            .0;
        let t_start = 2.0 * 0.55 / SPEED_OF_SOUND_M_PER_S;
        let t_end = 2.0 * 10.0 / SPEED_OF_SOUND_M_PER_S;
        let bin_s = (t_end - t_start) / bins as f64;
        let bin_time = t_start + (peak_col as f64 + 0.5) * bin_s;
        // Echo energy sits in 12–15 ms (echo plus low-pass lag).
        assert!(
            bin_time > 0.012 && bin_time < 0.012 + 3e-3 + 2.0 * bin_s,
            "peak bin at {bin_time} s"
        );
        let again = fe.template(&frame(1, vec![block])).unwrap();
        assert_eq!(t, again);
    }

    #[test]
    fn halfwave_lowpass_of_a_tone_is_its_mean_rectified_amplitude() {
        // A steady tone at f_c: the band-pass output is the tone (unit gain), HWR + low-pass gives 1/π.
        let fs = 500e3;
        let g = Gammatone::at(40e3, 1.0);
        let bank = Bank8::new(&[g], fs, 200.0);
        let n = 50_000;
        let tone: Vec<f32> = (0..n)
            .map(|i| (2.0 * PI * 40e3 * i as f64 / fs).cos() as f32)
            .collect();
        let mut out = vec![[0.0; LANES]; 1];
        bank.cochlea(&tone, None, &[n - 1], &mut out);
        // Residual ripple of the 1st-order low-pass at 40 kHz is 0.5·200/40000 ≈ 0.25 % of the mean.
        assert!(
            (out[0][0] as f64 * PI - 1.0).abs() < 0.01,
            "{}",
            out[0][0] as f64 * PI
        );
    }
}
