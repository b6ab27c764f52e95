//! Front-ends: turn one frame's echoes of one sensor into a local view [`Template`] (a small image).
//!
//! Three front-ends, chosen by [`FrontEndConfig`]:
//! - [`RadarSpectrogramConfig`] (RadarSLAM): STFT spectrogram per pulse, cropped in range and frequency,
//!   in dB, channels stacked into one image;
//! - [`SonarCochleogramConfig`] (BatSLAM eq. 7–11): gammatone cochleogram of both ears, L|R concatenated;
//! - [`RawWaveformConfig`] (Takeuchi et al.): the echo envelope or waveform itself with the sensitivity
//!   weight w_t = k·t.
//!
//! Every front-end plans its FFTs and filters once in [`FrontEnd::new`]; [`FrontEnd::template_into`] then
//! runs without allocating. A [`RangeGain`] (time-varying gain) can be applied to the raw samples first.

mod cochleogram;
mod image;
mod spectrogram;
mod waveform;

pub use cochleogram::{erb_hz, erb_rate, erb_spaced_centres_hz, Gammatone, SonarCochleogramConfig};
pub use image::{AreaResampler, GaussianSmoother};
pub use spectrogram::RadarSpectrogramConfig;
pub use waveform::{RawSignal, RawWaveformConfig};

use crate::dataset::{DatasetHeader, EchoBlock, Frame, SensorInfo};
use crate::error::SlamError;
use serde::{Deserialize, Serialize};

/// Speed of light in vacuum (m/s), the default propagation speed of radar front-ends.
pub const SPEED_OF_LIGHT_M_PER_S: f64 = 299_792_458.0;
/// Speed of sound in air at 20 °C (m/s), the default propagation speed of sonar front-ends.
pub const SPEED_OF_SOUND_M_PER_S: f64 = 343.2;

/// One local view template: a `rows × cols` image flattened row-major (see [`FrontEnd::template_shape`]
/// for what rows and columns mean for each front-end).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Template {
    pub values: Vec<f32>,
}

/// Which front-end turns echoes into templates, with its parameters (TOML/JSON: `kind = "radar_spectrogram"`,
/// `"sonar_cochleogram"` or `"raw_waveform"`; files that spell the tags as the variants are read too).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FrontEndConfig {
    /// RadarSLAM: STFT spectrograms of the radar pulses.
    #[serde(alias = "RadarSpectrogram")]
    RadarSpectrogram(RadarSpectrogramConfig),
    /// BatSLAM: binaural gammatone cochleogram.
    #[serde(alias = "SonarCochleogram")]
    SonarCochleogram(SonarCochleogramConfig),
    /// Takeuchi et al.: the echo envelope / waveform as the place signature.
    #[serde(alias = "RawWaveform")]
    RawWaveform(RawWaveformConfig),
}

impl Default for FrontEndConfig {
    fn default() -> Self {
        FrontEndConfig::SonarCochleogram(SonarCochleogramConfig::default())
    }
}

impl FrontEndConfig {
    /// Checks every value that does not depend on the dataset header; field paths start at `frontend`.
    pub fn validate(&self) -> Result<(), SlamError> {
        match self {
            FrontEndConfig::RadarSpectrogram(c) => c.validate(),
            FrontEndConfig::SonarCochleogram(c) => c.validate(),
            FrontEndConfig::RawWaveform(c) => c.validate(),
        }
    }

    /// BatSLAM's adaptive threshold a_t (`views.matcher.adaptive_threshold`) for this front-end's
    /// templates, when a config leaves it unset. Chosen on the training floors of `echoslam bench slam
    /// --split train` (BENCHMARKS.md, "SLAM benchmark"): spectrograms vary from pass to pass and need a
    /// looser threshold than the cochleogram, whose templates alias more.
    pub fn default_adaptive_threshold(&self) -> f64 {
        match self {
            FrontEndConfig::RadarSpectrogram(_) => 0.6,
            FrontEndConfig::RawWaveform(_) => 0.45,
            FrontEndConfig::SonarCochleogram(_) => 0.25,
        }
    }

    /// Name of the sensor (in the dataset header) this front-end reads.
    pub fn sensor(&self) -> &str {
        match self {
            FrontEndConfig::RadarSpectrogram(c) => &c.sensor,
            FrontEndConfig::SonarCochleogram(c) => &c.sensor,
            FrontEndConfig::RawWaveform(c) => &c.sensor,
        }
    }
}

/// A time-varying (range) gain applied to every raw sample before the front-end's processing, to offset
/// spherical spreading and absorption so that distant echoes weigh as much as near ones.
/// Range of a sample at time t after emission: r = c·t/2 (monostatic round trip).
/// Tags as in [`FrontEndConfig`]: `kind = "power"` (`"Power"` is read too).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RangeGain {
    /// No gain (1 everywhere).
    #[default]
    #[serde(alias = "None")]
    None,
    /// gain = (max(r, reference_range_m) / reference_range_m)^exponent; exponent 1 undoes 1/r amplitude
    /// spreading, 2 the radar 1/r² amplitude law.
    #[serde(alias = "Power")]
    Power {
        /// Exponent n of r^n (dimensionless).
        #[serde(default = "one")]
        exponent: f64,
        /// Range (m) at and below which the gain is 1.
        #[serde(default = "one")]
        reference_range_m: f64,
    },
    /// gain = 10^(db_per_m · r / 20): undoes an absorption of `db_per_m` dB per metre of range.
    #[serde(alias = "DecibelsPerMetre")]
    DecibelsPerMetre {
        /// Gain slope in dB per metre of range.
        #[serde(default = "one")]
        db_per_m: f64,
    },
}

fn one() -> f64 {
    1.0
}

impl RangeGain {
    fn validate(&self, field: &str) -> Result<(), SlamError> {
        match *self {
            RangeGain::None => Ok(()),
            RangeGain::Power {
                exponent,
                reference_range_m,
            } => {
                finite(exponent, &format!("{field}.exponent"))?;
                positive(reference_range_m, &format!("{field}.reference_range_m"))
            }
            RangeGain::DecibelsPerMetre { db_per_m } => {
                finite(db_per_m, &format!("{field}.db_per_m"))?;
                if db_per_m.abs() > 100.0 {
                    return Err(config_error(
                        &format!("{field}.db_per_m"),
                        "must be within ±100 dB/m",
                    ));
                }
                Ok(())
            }
        }
    }

    /// Gain (dimensionless) at range `range_m`.
    pub fn gain(&self, range_m: f64) -> f64 {
        match *self {
            RangeGain::None => 1.0,
            RangeGain::Power {
                exponent,
                reference_range_m,
            } => (range_m.max(reference_range_m) / reference_range_m).powf(exponent),
            RangeGain::DecibelsPerMetre { db_per_m } => {
                10f64.powf(db_per_m * range_m.max(0.0) / 20.0)
            }
        }
    }

    /// Gain per sample `start..end` of a sensor (None when the gain is 1 everywhere).
    fn per_sample(
        &self,
        info: &SensorInfo,
        speed_m_per_s: f64,
        start: usize,
        end: usize,
    ) -> Option<Vec<f32>> {
        if *self == RangeGain::None {
            return None;
        }
        Some(
            (start..end)
                .map(|i| self.gain(sample_range_m(info, speed_m_per_s, i)) as f32)
                .collect(),
        )
    }
}

/// How a template image is scaled at the end of a front-end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Normalisation {
    /// Values as computed.
    None,
    /// Divided by the root of the sum of squares (unit energy, BatSLAM eq. 11).
    #[default]
    UnitEnergy,
    /// Mean subtracted, then unit energy (contrast only; a flat image becomes all zeros).
    ZeroMeanUnitEnergy,
}

impl Normalisation {
    /// Applies the normalisation in place; an all-zero image stays all zeros.
    pub fn apply(self, values: &mut [f32]) {
        if values.is_empty() {
            return;
        }
        if self == Normalisation::ZeroMeanUnitEnergy {
            let mean = values.iter().map(|&v| v as f64).sum::<f64>() / values.len() as f64;
            values
                .iter_mut()
                .for_each(|v| *v = (*v as f64 - mean) as f32);
        }
        if self != Normalisation::None {
            let energy = values.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>();
            if energy > 0.0 {
                let scale = (1.0 / energy.sqrt()) as f32;
                values.iter_mut().for_each(|v| *v *= scale);
            }
        }
    }
}

/// A front-end ready to run: the chosen processing, planned for one sensor of a dataset.
pub struct FrontEnd {
    sensor_index: usize,
    sensor: SensorInfo,
    kind: Kind,
}

enum Kind {
    Radar(spectrogram::RadarSpectrogram),
    Sonar(cochleogram::SonarCochleogram),
    Raw(waveform::RawWaveform),
}

impl FrontEnd {
    /// Validates `config`, finds its sensor (field `sensor`) in `header` and plans the FFTs / filters.
    pub fn new(config: &FrontEndConfig, header: &DatasetHeader) -> Result<FrontEnd, SlamError> {
        config.validate()?;
        let name = config.sensor();
        let sensor_index = header
            .sensors
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| {
                let known: Vec<&str> = header.sensors.iter().map(|s| s.name.as_str()).collect();
                config_error(
                    "frontend.sensor",
                    &format!("no sensor named {name:?} in the dataset (it has {known:?})"),
                )
            })?;
        let sensor = header.sensors[sensor_index].clone();
        check_sensor(&sensor)?;
        let kind = match config {
            FrontEndConfig::RadarSpectrogram(c) => {
                Kind::Radar(spectrogram::RadarSpectrogram::new(c, &sensor)?)
            }
            FrontEndConfig::SonarCochleogram(c) => {
                Kind::Sonar(cochleogram::SonarCochleogram::new(c, &sensor)?)
            }
            FrontEndConfig::RawWaveform(c) => Kind::Raw(waveform::RawWaveform::new(c, &sensor)?),
        };
        Ok(FrontEnd {
            sensor_index,
            sensor,
            kind,
        })
    }

    /// The template of one frame (see [`FrontEnd::template_shape`] for its layout).
    pub fn template(&mut self, frame: &Frame) -> Result<Template, SlamError> {
        let mut template = Template::default();
        self.template_into(frame, &mut template)?;
        Ok(template)
    }

    /// Like [`FrontEnd::template`] but writes into `out`, reusing its allocation: allocation-free once
    /// `out` has held one template.
    pub fn template_into(&mut self, frame: &Frame, out: &mut Template) -> Result<(), SlamError> {
        let block = checked_block(frame, self.sensor_index, &self.sensor)?;
        let (rows, cols) = self.template_shape();
        out.values.clear();
        out.values.resize(rows * cols, 0.0);
        match &mut self.kind {
            Kind::Radar(f) => f.run(block, &mut out.values),
            Kind::Sonar(f) => f.run(block, &mut out.values),
            Kind::Raw(f) => f.run(block, &mut out.values),
        }
        Ok(())
    }

    /// Rows × columns of the template image.
    /// - RadarSpectrogram: rows = channels × `rows_per_channel` (frequency, channel 0 first, low to high),
    ///   columns = `cols` range bins (near to far).
    /// - SonarCochleogram: rows = `channels` gammatone channels (low to high centre frequency), columns =
    ///   2 × `time_bins` (left ear near→far, then right ear near→far).
    /// - RawWaveform: rows = sensor channels, columns = samples of the range window (after decimation).
    pub fn template_shape(&self) -> (usize, usize) {
        match &self.kind {
            Kind::Radar(f) => f.shape(),
            Kind::Sonar(f) => f.shape(),
            Kind::Raw(f) => f.shape(),
        }
    }

    /// The sensor this front-end reads.
    pub fn sensor(&self) -> &SensorInfo {
        &self.sensor
    }
}

/// Largest dynamic range of a front-end's dB image, dB: an f32 power spans about 830 dB, and a floor
/// 300 dB below the peak is below any echo.
pub const MAX_DYNAMIC_RANGE_DB: f64 = 300.0;

/// `value` ≤ `limit`, else an error naming `field`.
pub(crate) fn at_most(value: f64, limit: f64, field: &str) -> Result<(), SlamError> {
    if value <= limit {
        Ok(())
    } else {
        Err(config_error(field, &format!("must be ≤ {limit}, got {value}")))
    }
}

pub(crate) fn config_error(field: &str, message: &str) -> SlamError {
    SlamError::Config {
        field: field.to_string(),
        message: message.to_string(),
    }
}

/// Checks a front-end's range window: `0 ≤ range_min_m < range_max_m`, both finite (metres).
pub(crate) fn range_limits(range_min_m: f64, range_max_m: f64) -> Result<(), SlamError> {
    if !(range_min_m.is_finite() && range_min_m >= 0.0) {
        return Err(config_error("frontend.range_min_m", "must be finite and ≥ 0"));
    }
    if !(range_max_m.is_finite() && range_max_m > range_min_m) {
        return Err(config_error("frontend.range_max_m", "must be finite and > range_min_m"));
    }
    Ok(())
}

pub(crate) fn positive(value: f64, field: &str) -> Result<(), SlamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(config_error(
            field,
            &format!("must be a finite number > 0 (is {value})"),
        ))
    }
}

pub(crate) fn finite(value: f64, field: &str) -> Result<(), SlamError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(config_error(field, &format!("must be finite (is {value})")))
    }
}

pub(crate) fn at_least(value: usize, min: usize, field: &str) -> Result<(), SlamError> {
    if value >= min {
        Ok(())
    } else {
        Err(config_error(
            field,
            &format!("must be ≥ {min} (is {value})"),
        ))
    }
}

fn check_sensor(info: &SensorInfo) -> Result<(), SlamError> {
    let field = format!("sensors[{}]", info.name);
    if !(info.fs_hz.is_finite() && info.fs_hz > 0.0) {
        return Err(config_error(
            &format!("{field}.fs_hz"),
            &format!("must be > 0 (is {})", info.fs_hz),
        ));
    }
    if !info.t0_s.is_finite() {
        return Err(config_error(&format!("{field}.t0_s"), "must be finite"));
    }
    if info.channels == 0 || info.samples == 0 {
        return Err(config_error(&field, "has no channels or no samples"));
    }
    Ok(())
}

/// Range (m) of sample `index` of a sensor: r = c·(t0 + index/fs)/2.
pub(crate) fn sample_range_m(info: &SensorInfo, speed_m_per_s: f64, index: usize) -> f64 {
    0.5 * speed_m_per_s * (info.t0_s + index as f64 / info.fs_hz)
}

/// The sample interval `[start, end)` covering ranges `[range_min_m, range_max_m]` (round trip t = 2r/c),
/// or a config error naming `field_prefix.range_*_m` when it does not lie within the recorded samples.
pub(crate) fn range_window(
    info: &SensorInfo,
    speed_m_per_s: f64,
    range_min_m: f64,
    range_max_m: f64,
    field_prefix: &str,
) -> Result<(usize, usize), SlamError> {
    let to_index = |range_m: f64| (2.0 * range_m / speed_m_per_s - info.t0_s) * info.fs_hz;
    let first = to_index(range_min_m);
    let last = to_index(range_max_m);
    let recorded_max_m = sample_range_m(info, speed_m_per_s, info.samples - 1);
    if first < -1e-6 {
        let min_m = sample_range_m(info, speed_m_per_s, 0);
        return Err(config_error(
            &format!("{field_prefix}.range_min_m"),
            &format!(
                "{range_min_m} m is before the first sample of sensor {:?} (at {min_m:.3} m)",
                info.name
            ),
        ));
    }
    // A window ending at most 1 % past the last sample is the recorded window itself, seen with a
    // slightly different propagation speed (the sensor's from its air temperature, the front-end's
    // configured one) or with the last sample just short of the window end: it is clamped, not refused.
    if last > 1.01 * info.samples as f64 + 1.0 {
        return Err(config_error(
            &format!("{field_prefix}.range_max_m"),
            &format!(
                "{range_max_m} m is beyond the last sample of sensor {:?} (at {recorded_max_m:.3} m)",
                info.name
            ),
        ));
    }
    let start = first.max(0.0).ceil() as usize;
    let end = (last.floor() as usize + 1).min(info.samples);
    Ok((start, end))
}

/// The echo block of `sensor_index` in `frame`, after checking its shape and values.
fn checked_block<'a>(
    frame: &'a Frame,
    sensor_index: usize,
    info: &SensorInfo,
) -> Result<&'a EchoBlock, SlamError> {
    let bad = |message: String| SlamError::BadFrame {
        index: frame.index,
        message: format!("sensor {:?}: {message}", info.name),
    };
    let block = frame.echoes.get(sensor_index).ok_or_else(|| {
        bad(format!(
            "missing echo block (frame has {} blocks)",
            frame.echoes.len()
        ))
    })?;
    if block.data.is_empty() || block.channels == 0 || block.samples == 0 {
        return Err(bad("empty echo block".to_string()));
    }
    if block.channels != info.channels || block.samples != info.samples {
        return Err(bad(format!(
            "echo block is {} × {} but the header says {} channels × {} samples",
            block.channels, block.samples, info.channels, info.samples
        )));
    }
    if block.data.len() != block.channels * block.samples {
        return Err(bad(format!(
            "echo block holds {} values, expected {} × {}",
            block.data.len(),
            block.channels,
            block.samples
        )));
    }
    if let Some(i) = block.data.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!(
            "non-finite sample {} in channel {} at sample {}",
            block.data[i],
            i / block.samples,
            i % block.samples
        )));
    }
    Ok(block)
}

#[cfg(test)]
pub(crate) mod test_support {
    //! Synthetic sensors and frames for the front-end tests and benchmarks.
    use crate::dataset::{DatasetHeader, EchoBlock, Frame, Odometry, SensorInfo};

    pub fn sensor(
        name: &str,
        fs_hz: f64,
        channels: usize,
        samples: usize,
        centres_hz: Vec<f64>,
    ) -> SensorInfo {
        SensorInfo {
            name: name.to_string(),
            kind: name.to_string(),
            fs_hz,
            t0_s: 0.0,
            channels,
            samples,
            channel_labels: (0..channels).map(|c| format!("ch{c}")).collect(),
            channel_centre_hz: centres_hz,
            mount: name.to_string(),
            unit: "V".to_string(),
            adc_step: 0.0,
        }
    }

    pub fn header(sensors: Vec<SensorInfo>) -> DatasetHeader {
        DatasetHeader {
            format_version: 1,
            sensors,
            mounts: vec![],
            ticks_per_revolution: 0,
            wheel_radius_m: 0.0,
            track_m: 0.0,
            provenance: serde_json::Value::Null,
            storage: Default::default(),
        }
    }

    pub fn frame(index: u64, blocks: Vec<EchoBlock>) -> Frame {
        Frame {
            index,
            time_s: index as f64 * 0.1,
            odometry: Odometry::default(),
            wheel_ticks: None,
            ground_truth: None,
            mount_poses: vec![],
            echoes: blocks,
        }
    }
}

#[cfg(test)]
mod tests;
