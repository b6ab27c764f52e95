//! One sensor's configuration (waveforms, patterns, receivers, sampling, noise, ADC, filters, medium, path
//! tracing) and the presets that reproduce the seed papers' sensors.
//!
//! TOML: every field has a default (the `batslam-sonar` preset); a file may start from any preset with
//! `preset = "x2-radar"` and override only what differs ([`SensorConfig::from_toml_str`]).

use crate::medium::{Medium, WaveKind};
use crate::paths::PathTracerConfig;
use crate::pattern::{MeasuredPattern, PatternConfig};
use crate::pinna::PinnaConfig;
use crate::Pose3;
use echoslam_numerics::se3::quaternion_product;
use crate::receiver::{AdcConfig, FilterConfig, FilterKind, NoiseConfig};
use crate::synthesis::SynthesisConfig;
use crate::waveform::{WaveformConfig, Window};

/// A configuration value outside its valid range (`field` is the dotted path of the value).
pub type ConfigError = crate::medium::ParameterError;

/// Largest amplitude a pulse, the coupling or the noise RMS may have, in the channel's unit (Pa or V):
/// beyond any sensor (1e9 Pa is 274 dB SPL), and far below where squared sums overflow.
pub const MAX_AMPLITUDE: f64 = 1e9;

/// Radar (radio waves at the speed of light) or sonar (sound in air).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    Radar,
    #[default]
    Sonar,
}

impl SensorKind {
    /// The wave the sensor uses.
    pub fn wave(self) -> WaveKind {
        match self {
            SensorKind::Radar => WaveKind::Radio,
            SensorKind::Sonar => WaveKind::Acoustic,
        }
    }

    /// The unit of the sensor's samples.
    pub fn unit(self) -> &'static str {
        match self {
            SensorKind::Radar => "V",
            SensorKind::Sonar => "Pa",
        }
    }
}

/// A mount offset relative to the emitter's frame: translation then yaw (about z), pitch (about the new y,
/// positive nose down) and roll (about the new x).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MountOffset {
    /// Position in the emitter frame, m (+x forward, +y left, +z up).
    pub position_m: [f64; 3],
    /// Rotation about +z, degrees (positive turns +x towards +y, i.e. to the left).
    pub yaw_deg: f64,
    /// Rotation about the yawed +y, degrees.
    pub pitch_deg: f64,
    /// Rotation about the final +x, degrees.
    pub roll_deg: f64,
}

impl MountOffset {
    /// The offset as a pose in the emitter frame.
    pub fn pose(&self) -> Pose3 {
        let q = |axis: usize, deg: f64| {
            let h = 0.5 * deg.to_radians();
            let mut q = [h.cos(), 0.0, 0.0, 0.0];
            q[1 + axis] = h.sin();
            q
        };
        let r = quaternion_product(quaternion_product(q(2, self.yaw_deg), q(1, self.pitch_deg)), q(0, self.roll_deg));
        Pose3 { position_m: self.position_m, rotation_wxyz: r }
    }

    fn validate(&self, field: &str) -> Result<(), ConfigError> {
        if !self.position_m.iter().all(|v| v.is_finite()) {
            return Err(ConfigError::new(format!("{field}.position_m"), "must be finite"));
        }
        for (name, v) in [("yaw_deg", self.yaw_deg), ("pitch_deg", self.pitch_deg), ("roll_deg", self.roll_deg)] {
            if !v.is_finite() {
                return Err(ConfigError::new(format!("{field}.{name}"), format!("must be finite, got {v}")));
            }
        }
        Ok(())
    }
}

/// The emitter: its mount on the robot and its pattern.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmitterConfig {
    /// Name of the robot's sensor mount that carries the emitter (e.g. `radar_tx`, `sonar_emitter`).
    pub mount: String,
    /// Emitter pattern.
    pub pattern: PatternConfig,
}

impl Default for EmitterConfig {
    fn default() -> Self {
        EmitterConfig { mount: "sonar_emitter".into(), pattern: PatternConfig::Piston { radius_m: POLAROID_RADIUS_M } }
    }
}

/// One receiver (antenna or ear).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReceiverConfig {
    /// Label of the receiver's channels (e.g. `left`, `rx`).
    pub label: String,
    /// Name of the robot's sensor mount of this receiver (e.g. `ear_left`, `radar_rx`).
    pub mount: String,
    /// Default pose relative to the emitter (used by [`SensorConfig::placement`]).
    pub offset: MountOffset,
    /// Receiver pattern (antenna, microphone or pinna), in the receiver's frame.
    pub pattern: PatternConfig,
}

impl Default for ReceiverConfig {
    fn default() -> Self {
        ReceiverConfig { label: "rx".into(), mount: "rx".into(), offset: MountOffset::default(), pattern: PatternConfig::Isotropic }
    }
}

/// The recorded range window: two-way (monostatic) range, mapped to time as t = 2·range / speed.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RangeWindow {
    /// Range of the first sample, m.
    pub min_m: f64,
    /// Range of the end of the window, m.
    pub max_m: f64,
}

impl Default for RangeWindow {
    fn default() -> Self {
        RangeWindow { min_m: 0.3, max_m: 10.0 }
    }
}

/// Direct TX→RX leakage of a radar (board and near-field coupling), added to every channel on top of the
/// free-space direct path the tracer finds.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CouplingConfig {
    /// Add the coupled pulse.
    pub enabled: bool,
    /// Amplitude of the coupled pulse relative to the transmitted pulse (dimensionless).
    pub amplitude: f64,
    /// Delay of the coupled pulse after the emission reference, s.
    pub delay_s: f64,
}

impl Default for CouplingConfig {
    fn default() -> Self {
        CouplingConfig { enabled: true, amplitude: 0.05, delay_s: 0.25e-9 }
    }
}

/// Radius of the Polaroid 600-series electrostatic transducer, m.
pub const POLAROID_RADIUS_M: f64 = 0.019;

/// One sensor: radar or sonar (see the module documentation for TOML use).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Name of the sensor (the preset's name by default).
    pub name: String,
    /// Radar or sonar.
    pub kind: SensorKind,
    /// Pulses transmitted per location; each pulse gives one channel per receiver.
    pub pulses: Vec<WaveformConfig>,
    /// The emitter.
    pub emitter: EmitterConfig,
    /// The receivers.
    pub receivers: Vec<ReceiverConfig>,
    /// Sample rate of the recorded channels, Hz.
    pub fs_hz: f64,
    /// Recorded range window.
    pub range_window: RangeWindow,
    /// Receiver noise per pulse.
    pub noise: NoiseConfig,
    /// Number of pulses averaged per recorded frame (noise RMS falls by √N).
    pub pulses_integrated: u32,
    /// Analog-to-digital converter.
    pub adc: AdcConfig,
    /// Analog Butterworth filters before the ADC.
    pub filters: Vec<FilterConfig>,
    /// Samples earlier than this time after the emission reference are zeroed (emission pick-up), s.
    pub blanking_s: f64,
    /// Direct TX→RX coupling pulse (radar).
    pub coupling: CouplingConfig,
    /// Synthesis accuracy settings.
    pub synthesis: SynthesisConfig,
    /// Propagation medium (air; radio ignores it except for the speed of light).
    pub medium: Medium,
    /// Propagation path tracer settings.
    pub paths: PathTracerConfig,
    /// Seed of the noise generator (combined with the caller's pulse index).
    pub seed: u64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        batslam_sonar()
    }
}

/// Names accepted by [`SensorConfig::preset`].
pub const PRESET_NAMES: [&str; 8] = [
    "x2-radar",
    "x2-radar-isotropic",
    "x2-radar-frequency-scanning",
    "x2-radar-doughnut",
    "p4-radar",
    "batslam-sonar",
    "batslam-sonar-isotropic-ears",
    "batslam-sonar-monaural",
];

impl SensorConfig {
    /// A preset by name (see [`SensorConfig::preset_names`]); `None` for an unknown name.
    ///
    /// * `x2-radar`: RadarSLAM's Novelda X2 (Salsa Ancho kit): 39 GS/s, three pulses per location centred
    ///   at 6.4, 7.3 and 7.8 GHz (3 GHz −10 dB bandwidth, the seed's operating bandwidth), one channel per
    ///   pulse, bistatic sinuous antennas 65° × 85°, 6 dBi, 6 cm apart; range 0–10 m.
    /// * `x2-radar-isotropic`, `x2-radar-frequency-scanning` (lobe steering 15°/GHz about 7.3 GHz,
    ///   20° × 60°, 12 dBi), `x2-radar-doughnut`: the same radar with other antennas.
    /// * `p4-radar`: Takeuchi et al.'s Time Domain PulsON 4: 4.3 GHz centre, 2.2 GHz bandwidth
    ///   (3.1–5.3 GHz), 61 ps bins (16.39 GS/s), doughnut antennas, range 0–9 m.
    /// * `batslam-sonar`: BatSLAM's head: Polaroid piston (19 mm) emitting a 100→20 kHz, 3 ms hyperbolic
    ///   chirp with a Hamming window, two pinna receivers turned ±40°, 6th-order Butterworth at 150 kHz,
    ///   12-bit ADCs at 500 kS/s, range 0.3–10 m, emission blanked until 3.2 ms.
    /// * `batslam-sonar-isotropic-ears`: without pinnae; `batslam-sonar-monaural`: the left ear only.
    pub fn preset(name: &str) -> Option<SensorConfig> {
        let mut c = match name {
            "x2-radar" => x2_radar(),
            "x2-radar-isotropic" => {
                let mut c = x2_radar();
                c.emitter.pattern = PatternConfig::Isotropic;
                c.receivers[0].pattern = PatternConfig::Isotropic;
                c
            }
            "x2-radar-frequency-scanning" => {
                let mut c = x2_radar();
                let p = PatternConfig::FrequencyScanning {
                    centre_hz: 7.3e9,
                    scan_rate_deg_per_ghz: 15.0,
                    azimuth_beamwidth_deg: 20.0,
                    elevation_beamwidth_deg: 60.0,
                    gain_dbi: 12.0,
                };
                c.emitter.pattern = p.clone();
                c.receivers[0].pattern = p;
                c
            }
            "x2-radar-doughnut" => {
                let mut c = x2_radar();
                c.emitter.pattern = PatternConfig::Doughnut { elevation_exponent: 2.0 };
                c.receivers[0].pattern = PatternConfig::Doughnut { elevation_exponent: 2.0 };
                c
            }
            "p4-radar" => p4_radar(),
            "batslam-sonar" => batslam_sonar(),
            "batslam-sonar-isotropic-ears" => {
                let mut c = batslam_sonar();
                for r in &mut c.receivers {
                    r.pattern = PatternConfig::Isotropic;
                }
                c
            }
            "batslam-sonar-monaural" => {
                let mut c = batslam_sonar();
                c.receivers.truncate(1);
                c
            }
            _ => return None,
        };
        c.name = name.to_string();
        Some(c)
    }

    /// The preset names.
    pub fn preset_names() -> &'static [&'static str] {
        &PRESET_NAMES
    }

    /// Reads a config from TOML. With a top-level `preset = "NAME"` the file overrides that preset (tables
    /// merge key by key, other values replace); without it, missing fields take the default config.
    pub fn from_toml_str(text: &str) -> Result<SensorConfig, ConfigError> {
        Self::from_toml_str_in(text, None)
    }

    /// [`SensorConfig::from_toml_str`] for the text of a file in `base_dir`: relative pattern files
    /// (measured grids) are found there, as world, robot and mesh files are found beside the file that
    /// names them.
    pub fn from_toml_str_in(text: &str, base_dir: Option<&std::path::Path>) -> Result<SensorConfig, ConfigError> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| ConfigError::new("<toml>", e.to_string()))?;
        let base = match table.remove("preset") {
            Some(toml::Value::String(name)) => SensorConfig::preset(&name).ok_or_else(|| {
                ConfigError::new("preset", format!("unknown preset `{name}`; known: {}", PRESET_NAMES.join(", ")))
            })?,
            Some(other) => return Err(ConfigError::new("preset", format!("must be a string, got {other}"))),
            None => SensorConfig::default(),
        };
        let mut merged = toml::Table::try_from(&base).map_err(|e| ConfigError::new("<preset>", e.to_string()))?;
        merge_tables(&mut merged, table);
        let mut config: SensorConfig =
            toml::Value::Table(merged).try_into().map_err(|e: toml::de::Error| ConfigError::new("<toml>", e.to_string()))?;
        if let Some(dir) = base_dir {
            config.resolve_pattern_files(|file| dir.join(file));
        }
        config.validate()?;
        Ok(config)
    }

    /// Replaces every relative pattern file (emitter and receivers) by `resolve(file)`: the path as seen
    /// from the file that names it.
    pub fn resolve_pattern_files(&mut self, resolve: impl Fn(&std::path::Path) -> std::path::PathBuf) {
        let patterns = std::iter::once(&mut self.emitter.pattern).chain(self.receivers.iter_mut().map(|r| &mut r.pattern));
        for pattern in patterns {
            if let PatternConfig::Measured { file, .. } | PatternConfig::Sofa { file, .. } = pattern {
                if file.is_relative() {
                    *file = resolve(file);
                }
            }
        }
    }

    /// Wave speed of this sensor in its medium, m/s.
    pub fn wave_speed_m_s(&self) -> f64 {
        self.medium.speed_m_s(self.kind.wave())
    }

    /// `n` synthetic first-order paths for this sensor, reproducible from `seed`: spread over the
    /// receivers, lengths uniform over twice the range window (from 0.4 m), directions within ±86° of
    /// boresight and ±30° of the horizontal. Input for synthesis benchmarks and backend comparisons.
    pub fn synthetic_paths(&self, n: usize, seed: u64) -> crate::paths::Paths {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let c = self.wave_speed_m_s();
        let (lo, hi) = (2.0 * self.range_window.min_m.max(0.2), 2.0 * self.range_window.max_m);
        let direction = |rng: &mut rand_chacha::ChaCha8Rng| {
            let z: f64 = rng.random_range(-0.5..0.5);
            let a: f64 = rng.random_range(-1.5..1.5);
            let r = (1.0 - z * z).sqrt();
            [r * a.cos(), r * a.sin(), z]
        };
        let paths = (0..n)
            .map(|i| {
                let length_m = rng.random_range(lo..hi);
                crate::paths::Path {
                    receiver: i % self.receivers.len().max(1),
                    length_m,
                    delay_s: length_m / c,
                    order: 1,
                    departure_local: direction(&mut rng),
                    arrival_local: direction(&mut rng),
                    interactions: Vec::new(),
                    diffuse_weight: 1.0,
                    divergence: 1.0,
                }
            })
            .collect();
        crate::paths::Paths { paths }
    }

    /// Time of the first sample after the emission reference, s.
    pub fn window_start_s(&self) -> f64 {
        2.0 * self.range_window.min_m / self.wave_speed_m_s()
    }

    /// Samples per channel: ⌈(t_max − t_min)·fs⌉ for the range window.
    pub fn samples_per_channel(&self) -> usize {
        let span_s = 2.0 * (self.range_window.max_m - self.range_window.min_m) / self.wave_speed_m_s();
        (span_s * self.fs_hz).ceil().max(1.0) as usize
    }

    /// (channels, samples) of every [`crate::engine::Echo`] of this sensor: one channel per pulse and
    /// receiver (pulse-major: channel = pulse · receivers + receiver).
    pub fn output_shape(&self) -> (usize, usize) {
        (self.pulses.len() * self.receivers.len(), self.samples_per_channel())
    }

    /// Emitter and receiver poses for a sensor at `sensor_pose` (the emitter's pose), using the
    /// receivers' default offsets.
    pub fn placement(&self, sensor_pose: &Pose3) -> (Pose3, Vec<Pose3>) {
        (*sensor_pose, self.receivers.iter().map(|r| sensor_pose.compose(&r.offset.pose())).collect())
    }

    /// Checks every field; errors name the field path (e.g. `fs_hz`, `receivers[1].pattern.gain_dbi`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_at("")
    }

    /// [`SensorConfig::validate`] with `prefix` prepended to field paths (e.g. `sensors.radar`).
    pub fn validate_at(&self, prefix: &str) -> Result<(), ConfigError> {
        let f = |name: &str| echoslam_numerics::input::field_path(prefix, name);
        if !(self.fs_hz.is_finite() && self.fs_hz > 0.0) {
            return Err(ConfigError::new(f("fs_hz"), format!("must be finite and > 0, got {}", self.fs_hz)));
        }
        if self.pulses.is_empty() {
            return Err(ConfigError::new(f("pulses"), "needs at least one pulse"));
        }
        for (i, p) in self.pulses.iter().enumerate() {
            p.validate(&f(&format!("pulses[{i}]")))?;
            // The pulse is sampled over its support (f64 samples and their spectrum), bounded first.
            let (start_s, end_s) = p.support_s();
            let samples = ((end_s - start_s) * self.fs_hz).ceil();
            let length_field = match p {
                WaveformConfig::GaussianPulse { .. } => "bandwidth_minus10db_hz",
                WaveformConfig::HyperbolicChirp { .. } => "duration_s",
            };
            echoslam_numerics::budget::check(&format!("a pulse of {samples:e} samples at fs_hz {:e}, which", self.fs_hz), 32.0 * samples)
                .map_err(|message| ConfigError::new(f(&format!("pulses[{i}].{length_field}")), message))?;
            // Nyquist: the spectrum above −40 dB must lie below fs/2.
            let f_max = p.highest_frequency_hz(-40.0);
            if self.fs_hz <= 2.0 * f_max {
                return Err(ConfigError::new(
                    f("fs_hz"),
                    format!(
                        "must be > 2 × highest frequency of pulses[{i}] ({:.6e} Hz at −40 dB), got {:.6e} (Nyquist violation)",
                        f_max, self.fs_hz
                    ),
                ));
            }
        }
        if self.receivers.is_empty() {
            return Err(ConfigError::new(f("receivers"), "needs at least one receiver"));
        }
        self.emitter.pattern.validate(&f("emitter.pattern"))?;
        self.check_measured_coverage(&self.emitter.pattern, &f("emitter.pattern"))?;
        for (i, r) in self.receivers.iter().enumerate() {
            let p = f(&format!("receivers[{i}]"));
            r.offset.validate(&format!("{p}.offset"))?;
            r.pattern.validate(&format!("{p}.pattern"))?;
            self.check_measured_coverage(&r.pattern, &format!("{p}.pattern"))?;
        }
        let w = &self.range_window;
        if !(w.min_m.is_finite() && w.min_m >= 0.0) {
            return Err(ConfigError::new(f("range_window.min_m"), format!("must be finite and ≥ 0, got {}", w.min_m)));
        }
        if !(w.max_m.is_finite() && w.max_m > w.min_m) {
            return Err(ConfigError::new(
                f("range_window.max_m"),
                format!("must be finite and > range_window.min_m ({}), got {}", w.min_m, w.max_m),
            ));
        }
        self.noise.validate(&f("noise"))?;
        let noise_rms = self.noise.rms();
        if !(noise_rms <= MAX_AMPLITUDE) {
            return Err(ConfigError::new(
                f("noise"),
                format!("gives a noise RMS of {noise_rms:e} {0}, beyond {MAX_AMPLITUDE:e} {0}", self.kind.unit()),
            ));
        }
        if self.pulses_integrated == 0 {
            return Err(ConfigError::new(f("pulses_integrated"), "must be ≥ 1"));
        }
        if self.adc.enabled {
            self.adc.validate(&f("adc"))?;
        }
        for (i, flt) in self.filters.iter().enumerate() {
            flt.validate(&f(&format!("filters[{i}]")))?;
        }
        if !(self.blanking_s.is_finite() && self.blanking_s >= 0.0) {
            return Err(ConfigError::new(f("blanking_s"), format!("must be finite and ≥ 0, got {}", self.blanking_s)));
        }
        if self.coupling.enabled {
            let c = &self.coupling;
            if !(c.amplitude.abs() <= MAX_AMPLITUDE) {
                return Err(ConfigError::new(f("coupling.amplitude"), format!("must be within ±{MAX_AMPLITUDE:e}, got {}", c.amplitude)));
            }
            if !(c.delay_s.is_finite() && c.delay_s >= 0.0) {
                return Err(ConfigError::new(f("coupling.delay_s"), format!("must be finite and ≥ 0, got {}", c.delay_s)));
            }
        }
        self.synthesis.validate(&f("synthesis"))?;
        self.medium.validate(&f("medium"))?;
        self.paths.validate(&f("paths"))?;
        // Each channel's samples are held as f64 in the synthesis and receiver, f32 in the echo, with
        // FFT work buffers of up to twice that: 32 bytes a sample, bounded before anything is allocated.
        let w = &self.range_window;
        let span_s = 2.0 * (w.max_m - w.min_m) / self.wave_speed_m_s();
        let samples = (span_s * self.fs_hz).ceil();
        let channels = (self.pulses.len() * self.receivers.len()) as f64;
        echoslam_numerics::budget::check(
            &format!("range_window ({} – {} m) at fs_hz {:e}: {channels} channels × {samples:e} samples, which", w.min_m, w.max_m, self.fs_hz),
            32.0 * channels * samples,
        )
        .map_err(|message| ConfigError::new(f("range_window.max_m"), message))?;
        Ok(())
    }

    /// A measured pattern's grid must cover every pulse's band (spectrum within 20 dB of its peak).
    fn check_measured_coverage(&self, pattern: &PatternConfig, field: &str) -> Result<(), ConfigError> {
        let grid = match pattern {
            PatternConfig::Measured { file, outside_gain_db } => MeasuredPattern::from_csv_file(file, *outside_gain_db),
            PatternConfig::Sofa { file, receiver, outside_gain_db } => crate::pattern::sofa::read(file, *receiver, *outside_gain_db),
            _ => return Ok(()),
        }
        .map_err(|e| ConfigError::new(format!("{field}.file"), e.to_string()))?;
        let freqs = grid.frequencies_hz();
        let (lo, hi) = (freqs[0], freqs[freqs.len() - 1]);
        for (i, p) in self.pulses.iter().enumerate() {
            let (p_lo, p_hi) = pulse_band_hz(p);
            if p_lo < lo || p_hi > hi {
                return Err(ConfigError::new(
                    format!("{field}.file"),
                    format!(
                        "pattern grid is missing frequencies: it spans {lo:.6e}–{hi:.6e} Hz but pulses[{i}] needs {p_lo:.6e}–{p_hi:.6e} Hz"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Band of a pulse within 20 dB of its spectral peak, Hz.
fn pulse_band_hz(p: &WaveformConfig) -> (f64, f64) {
    match p {
        WaveformConfig::GaussianPulse { centre_hz, bandwidth_minus10db_hz, .. } => {
            let half = 0.5 * bandwidth_minus10db_hz * 2f64.sqrt();
            (centre_hz - half, centre_hz + half)
        }
        WaveformConfig::HyperbolicChirp { start_hz, end_hz, .. } => (start_hz.min(*end_hz), start_hz.max(*end_hz)),
    }
}

/// Merges `over` onto `base` key by key, as a sensor file or a scenario's overrides change a preset: a
/// table that names its variant (`type = ...`) replaces the base's table whole.
pub fn merge_overrides(base: &mut toml::Table, over: &toml::Table) {
    merge_tables(base, over.clone());
}

/// Merges `over` into `base` key by key, reading a variant's legacy `type` tag as `kind` first.
fn merge_tables(base: &mut toml::Table, mut over: toml::Table) {
    rename_legacy_tags(&mut over);
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            // A table naming its variant (`kind = ...`) replaces the base: fields differ between variants.
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !o.contains_key("kind") => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Renames the variant tag `type` (patterns, pulses and noise of files written before every variant
/// table was tagged `kind`) to `kind` in `table` and the tables inside it. A table holding both keeps
/// them, so deserialising it names the unknown field.
fn rename_legacy_tags(table: &mut toml::Table) {
    if !table.contains_key("kind") {
        if let Some(tag) = table.remove("type") {
            table.insert("kind".into(), tag);
        }
    }
    for (_, value) in table.iter_mut() {
        match value {
            toml::Value::Table(inner) => rename_legacy_tags(inner),
            toml::Value::Array(items) => items.iter_mut().filter_map(toml::Value::as_table_mut).for_each(rename_legacy_tags),
            _ => {}
        }
    }
}

fn x2_radar() -> SensorConfig {
    let sinuous = PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 };
    let mut paths = PathTracerConfig::default();
    paths.transmission.enabled = true;
    paths.transmission.reference_frequency_hz = 7.3e9;
    SensorConfig {
        name: "x2-radar".into(),
        kind: SensorKind::Radar,
        pulses: [6.4e9, 7.3e9, 7.8e9]
            .iter()
            .map(|&fc| WaveformConfig::GaussianPulse { centre_hz: fc, bandwidth_minus10db_hz: 3.0e9, peak_amplitude: 0.2 })
            .collect(),
        emitter: EmitterConfig { mount: "radar_tx".into(), pattern: sinuous.clone() },
        receivers: vec![ReceiverConfig {
            label: "rx".into(),
            mount: "radar_rx".into(),
            offset: MountOffset { position_m: [0.0, -0.06, 0.0], ..MountOffset::default() },
            pattern: sinuous,
        }],
        fs_hz: 39e9,
        range_window: RangeWindow { min_m: 0.0, max_m: 10.0 },
        noise: NoiseConfig::Thermal { temperature_k: 290.0, noise_figure_db: 6.0, bandwidth_hz: 3.0e9, impedance_ohm: 50.0 },
        pulses_integrated: 64,
        // The X2's swept-threshold sampler with integration is not a plain ADC: samples stay unquantised.
        adc: AdcConfig { enabled: false, ..AdcConfig::default() },
        filters: Vec::new(),
        blanking_s: 0.0,
        coupling: CouplingConfig::default(),
        // The radar's path responses are compact against its band spacing: split arrivals gain nothing
        // (−53.6 against −53.9 dB re a converged synthesis) and cost half a frame more.
        synthesis: SynthesisConfig { bands: 10, split_arrivals: false, ..SynthesisConfig::default() },
        medium: Medium::default(),
        paths,
        seed: 0x5eed_0002,
    }
}

fn p4_radar() -> SensorConfig {
    let doughnut = PatternConfig::Doughnut { elevation_exponent: 2.0 };
    let mut paths = PathTracerConfig::default();
    paths.transmission.enabled = true;
    paths.transmission.reference_frequency_hz = 4.3e9;
    SensorConfig {
        name: "p4-radar".into(),
        kind: SensorKind::Radar,
        pulses: vec![WaveformConfig::GaussianPulse { centre_hz: 4.3e9, bandwidth_minus10db_hz: 2.2e9, peak_amplitude: 0.2 }],
        emitter: EmitterConfig { mount: "radar_tx".into(), pattern: doughnut.clone() },
        receivers: vec![ReceiverConfig {
            label: "rx".into(),
            mount: "radar_rx".into(),
            offset: MountOffset { position_m: [0.0, -0.08, 0.0], ..MountOffset::default() },
            pattern: doughnut,
        }],
        fs_hz: 1.0 / 61e-12,
        range_window: RangeWindow { min_m: 0.0, max_m: 9.0 },
        noise: NoiseConfig::Thermal { temperature_k: 290.0, noise_figure_db: 5.0, bandwidth_hz: 2.2e9, impedance_ohm: 50.0 },
        pulses_integrated: 256,
        adc: AdcConfig { enabled: false, ..AdcConfig::default() },
        filters: Vec::new(),
        blanking_s: 0.0,
        coupling: CouplingConfig { enabled: true, amplitude: 0.05, delay_s: 0.3e-9 },
        synthesis: SynthesisConfig { bands: 8, split_arrivals: false, ..SynthesisConfig::default() },
        medium: Medium::default(),
        paths,
        seed: 0x5eed_0004,
    }
}

fn batslam_sonar() -> SensorConfig {
    let ear = |label: &str, side: f64| ReceiverConfig {
        label: label.into(),
        mount: format!("ear_{label}"),
        offset: MountOffset { position_m: [0.0, side * 0.05, 0.0], yaw_deg: side * 40.0, ..MountOffset::default() },
        pattern: PatternConfig::Pinna(PinnaConfig::default()),
    };
    let mut paths = PathTracerConfig::default();
    paths.transmission.enabled = false;
    SensorConfig {
        name: "batslam-sonar".into(),
        kind: SensorKind::Sonar,
        pulses: vec![WaveformConfig::HyperbolicChirp {
            start_hz: 100e3,
            end_hz: 20e3,
            duration_s: 3e-3,
            window: Window::Hamming,
            peak_amplitude: 10.0,
        }],
        emitter: EmitterConfig { mount: "sonar_emitter".into(), pattern: PatternConfig::Piston { radius_m: POLAROID_RADIUS_M } },
        receivers: vec![ear("left", 1.0), ear("right", -1.0)],
        fs_hz: 500e3,
        range_window: RangeWindow { min_m: 0.3, max_m: 10.0 },
        noise: NoiseConfig::SoundPressureLevel { level_db_spl: 30.0 },
        pulses_integrated: 1,
        adc: AdcConfig { enabled: true, bits: 12, full_scale: 2.0 },
        filters: vec![FilterConfig { kind: FilterKind::Lowpass, order: 6, cutoff_hz: 150e3 }],
        blanking_s: 3.2e-3,
        coupling: CouplingConfig { enabled: false, ..CouplingConfig::default() },
        // The Hamming pedestal spreads the chirp spectrum far below −50 dB; that skirt is dropped. The
        // piston's rims and the faces' edges are arrivals of their own; 32 bands resolve the pinna's notches
        // to about −37 dB of the echo energy (BENCHMARKS.md, "Coarser models").
        synthesis: SynthesisConfig { bands: 32, spectrum_floor_db: -50.0, ..SynthesisConfig::default() },
        medium: Medium::default(),
        paths,
        seed: 0x5eed_0001,
    }
}

#[cfg(test)]
mod tests;
