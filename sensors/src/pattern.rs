//! Frequency-dependent complex amplitude patterns of emitters and receivers (antennas, transducers, pinnae).
//!
//! A pattern maps a unit direction in the device's local frame (+x boresight, +y left, +z up) and a
//! frequency to a complex amplitude gain `g`. Power gain is `|g|²`; every parametric pattern is normalised
//! so that the sphere mean of `|g|²` is 1 (a lossless device): its peak power gain then equals its
//! directivity (for [`PatternConfig::Beam`] the configured `gain_dbi`).

use std::path::{Path as FsPath, PathBuf};

pub use rustfft::num_complex::Complex64;

use crate::config::ConfigError;
use crate::arrivals::Arrivals;
use crate::pinna::{Pinna, PinnaConfig};
use piston_rim::RimTable;

pub mod piston_rim;
pub mod sofa;

/// The largest gain or loss a pattern may state, dB (power): the largest dish antennas reach about
/// 70 dBi, and beyond ±100 dB an echo's amplitude leaves the range its sums stay exact in (NaN echoes).
pub const MAX_GAIN_DB: f64 = 100.0;
/// Narrowest beam a pattern may state, degrees: narrower than any antenna at these wavelengths, and
/// the beam's shape stays finite.
pub const MIN_BEAMWIDTH_DEG: f64 = 0.1;
/// Largest piston radius, metres (290 wavelengths at 100 kHz in air): the rim table grows with k·a.
pub const MAX_PISTON_RADIUS_M: f64 = 1.0;

/// Configuration of one emitter or receiver pattern (TOML: `type = "beam"`, ...).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PatternConfig {
    /// Equal gain in every direction (0 dBi).
    Isotropic,
    /// Baffled circular piston of radius `radius_m` radiating into the front half-space:
    /// amplitude 2·J1(ka·sinθ)/(ka·sinθ) (REFERENCES "Echo physics" 6); Polaroid transducer ≈ 19 mm.
    Piston {
        /// Piston radius in metres.
        radius_m: f64,
    },
    /// Elliptical Gaussian main lobe with exact −3 dB widths in the two principal planes and a uniform
    /// side/back-lobe floor chosen so that the peak power gain is `gain_dbi` (sinuous antennas of the X2 kit:
    /// 65° × 85°, 6 dBi). Frequency independent.
    Beam {
        /// Full −3 dB width in the azimuth (x–y) plane, degrees.
        azimuth_beamwidth_deg: f64,
        /// Full −3 dB width in the elevation (x–z) plane, degrees.
        elevation_beamwidth_deg: f64,
        /// Peak power gain (= directivity, lossless), dBi.
        gain_dbi: f64,
    },
    /// Omnidirectional in azimuth, |cos(elevation)|^n power in elevation (n = 2: a short dipole along z,
    /// 1.76 dBi); the doughnut antennas of the Time Domain P4.
    Doughnut {
        /// Exponent n of the elevation power pattern |cos el|^n (> 0).
        elevation_exponent: f64,
    },
    /// A [`PatternConfig::Beam`] whose main lobe steers in azimuth with frequency:
    /// azimuth of the lobe = `scan_rate_deg_per_ghz` · (f − `centre_hz`) / 1 GHz (towards +y for positive).
    FrequencyScanning {
        /// Frequency at which the main lobe points along +x, Hz.
        centre_hz: f64,
        /// Azimuth steering rate, degrees per GHz.
        scan_rate_deg_per_ghz: f64,
        /// Full −3 dB width in azimuth, degrees.
        azimuth_beamwidth_deg: f64,
        /// Full −3 dB width in elevation, degrees.
        elevation_beamwidth_deg: f64,
        /// Peak power gain, dBi.
        gain_dbi: f64,
    },
    /// A measured grid loaded from a CSV file (format: see [`MeasuredPattern::from_csv_str`]).
    Measured {
        /// Path of the CSV grid file (relative paths resolve against the folder of the sensor file or
        /// scenario that names it; against the working directory where the config comes from no file).
        file: PathBuf,
        /// Gain used for directions outside the grid's azimuth/elevation range, dB.
        outside_gain_db: f64,
    },
    /// Parametric bat-like pinna (see [`crate::pinna`]).
    Pinna(PinnaConfig),
    /// A measured ear (HRIR / ERTF) or antenna read from a SOFA file (AES69; see [`sofa`]), interpolated
    /// between its measured directions and frequencies.
    Sofa {
        /// Path of the `.sofa` file (relative paths resolve as for `measured`).
        file: PathBuf,
        /// Which receiver of the file (0: the left ear of a binaural file, 1: the right); for
        /// `FreeFieldDirectivityTF`, which measurement.
        #[serde(default)]
        receiver: usize,
        /// Gain used for directions outside the measured elevations, dB.
        #[serde(default = "default_sofa_outside_gain_db")]
        outside_gain_db: f64,
    },
}

/// Default gain outside a SOFA file's elevations, dB (far below any measured lobe).
fn default_sofa_outside_gain_db() -> f64 {
    -60.0
}

impl Default for PatternConfig {
    fn default() -> Self {
        PatternConfig::Isotropic
    }
}

/// Errors while building a pattern or reading a measured grid.
#[derive(Debug, thiserror::Error)]
pub enum PatternError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{file}: cannot read pattern grid: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{file}: row {row} (line {line}), field `{field}`: {message}")]
    Grid { file: PathBuf, row: usize, line: usize, field: String, message: String },
    #[error("{file}: {message}")]
    GridShape { file: PathBuf, message: String },
}

impl PatternConfig {
    /// Checks the parameters; `field` is the config path used in messages.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        let positive = |name: &str, v: f64| -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.{name}"), format!("must be finite and > 0, got {v}")))
            }
        };
        let finite = |name: &str, v: f64| -> Result<(), ConfigError> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.{name}"), format!("must be finite, got {v}")))
            }
        };
        let gain = |name: &str, v: f64| -> Result<(), ConfigError> {
            if v.is_finite() && v.abs() <= MAX_GAIN_DB {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.{name}"), format!("must be within ±{MAX_GAIN_DB} dB, got {v}")))
            }
        };
        let width = |name: &str, v: f64| -> Result<(), ConfigError> {
            if v.is_finite() && (MIN_BEAMWIDTH_DEG..360.0).contains(&v) {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.{name}"), format!("must be in [{MIN_BEAMWIDTH_DEG}, 360) degrees, got {v}")))
            }
        };
        match self {
            PatternConfig::Isotropic => Ok(()),
            PatternConfig::Piston { radius_m } => {
                positive("radius_m", *radius_m)?;
                if *radius_m > MAX_PISTON_RADIUS_M {
                    return Err(ConfigError::new(
                        format!("{field}.radius_m"),
                        format!("must be ≤ {MAX_PISTON_RADIUS_M} m (a larger aperture: a measured pattern), got {radius_m}"),
                    ));
                }
                Ok(())
            }
            PatternConfig::Beam { azimuth_beamwidth_deg, elevation_beamwidth_deg, gain_dbi } => {
                width("azimuth_beamwidth_deg", *azimuth_beamwidth_deg)?;
                width("elevation_beamwidth_deg", *elevation_beamwidth_deg)?;
                gain("gain_dbi", *gain_dbi)?;
                BeamShape::new(*azimuth_beamwidth_deg, *elevation_beamwidth_deg, *gain_dbi, field).map(|_| ())
            }
            PatternConfig::Doughnut { elevation_exponent } => positive("elevation_exponent", *elevation_exponent),
            PatternConfig::FrequencyScanning {
                centre_hz,
                scan_rate_deg_per_ghz,
                azimuth_beamwidth_deg,
                elevation_beamwidth_deg,
                gain_dbi,
            } => {
                positive("centre_hz", *centre_hz)?;
                finite("scan_rate_deg_per_ghz", *scan_rate_deg_per_ghz)?;
                width("azimuth_beamwidth_deg", *azimuth_beamwidth_deg)?;
                width("elevation_beamwidth_deg", *elevation_beamwidth_deg)?;
                gain("gain_dbi", *gain_dbi)?;
                BeamShape::new(*azimuth_beamwidth_deg, *elevation_beamwidth_deg, *gain_dbi, field).map(|_| ())
            }
            PatternConfig::Measured { file, outside_gain_db } => {
                gain("outside_gain_db", *outside_gain_db)?;
                if file.as_os_str().is_empty() {
                    return Err(ConfigError::new(format!("{field}.file"), "must name a grid file"));
                }
                Ok(())
            }
            PatternConfig::Pinna(p) => p.validate(field),
            PatternConfig::Sofa { file, outside_gain_db, .. } => {
                gain("outside_gain_db", *outside_gain_db)?;
                if file.as_os_str().is_empty() {
                    return Err(ConfigError::new(format!("{field}.file"), "must name a SOFA file"));
                }
                Ok(())
            }
        }
    }

    /// A short human-readable name of the pattern kind.
    pub fn kind_name(&self) -> &'static str {
        match self {
            PatternConfig::Isotropic => "isotropic",
            PatternConfig::Piston { .. } => "piston",
            PatternConfig::Beam { .. } => "beam",
            PatternConfig::Doughnut { .. } => "doughnut",
            PatternConfig::FrequencyScanning { .. } => "frequency_scanning",
            PatternConfig::Measured { .. } => "measured",
            PatternConfig::Pinna(_) => "pinna",
            PatternConfig::Sofa { .. } => "sofa",
        }
    }
}

/// A built pattern, ready to evaluate.
#[derive(Clone, Debug)]
pub struct Pattern {
    kind: PatternKind,
}

#[derive(Clone, Debug)]
enum PatternKind {
    Isotropic,
    Piston { radius_m: f64, wave_speed_m_s: f64 },
    Beam(BeamShape),
    Doughnut { exponent: f64, peak_gain: f64 },
    FrequencyScanning { shape: BeamShape, centre_hz: f64, rate_rad_per_hz: f64 },
    Measured(MeasuredPattern),
    Pinna(Pinna),
}

impl Pattern {
    /// Builds a pattern. `wave_speed_m_s` sets the wavenumber of size-dependent patterns (piston);
    /// `field` is the config path used in error messages.
    pub fn new(config: &PatternConfig, wave_speed_m_s: f64, field: &str) -> Result<Pattern, PatternError> {
        config.validate(field)?;
        let kind = match config {
            PatternConfig::Isotropic => PatternKind::Isotropic,
            PatternConfig::Piston { radius_m } => PatternKind::Piston { radius_m: *radius_m, wave_speed_m_s },
            PatternConfig::Beam { azimuth_beamwidth_deg, elevation_beamwidth_deg, gain_dbi } => {
                PatternKind::Beam(BeamShape::new(*azimuth_beamwidth_deg, *elevation_beamwidth_deg, *gain_dbi, field)?)
            }
            PatternConfig::Doughnut { elevation_exponent } => {
                // Sphere mean of |cos el|^n = ∫_0^{π/2} cos^{n+1}(e) de (midpoint rule, 20 000 steps).
                let steps = 20_000;
                let de = 0.5 * std::f64::consts::PI / steps as f64;
                let mean: f64 =
                    (0..steps).map(|i| ((i as f64 + 0.5) * de).cos().powf(elevation_exponent + 1.0) * de).sum();
                PatternKind::Doughnut { exponent: *elevation_exponent, peak_gain: 1.0 / mean }
            }
            PatternConfig::FrequencyScanning {
                centre_hz,
                scan_rate_deg_per_ghz,
                azimuth_beamwidth_deg,
                elevation_beamwidth_deg,
                gain_dbi,
            } => PatternKind::FrequencyScanning {
                shape: BeamShape::new(*azimuth_beamwidth_deg, *elevation_beamwidth_deg, *gain_dbi, field)?,
                centre_hz: *centre_hz,
                rate_rad_per_hz: scan_rate_deg_per_ghz.to_radians() * 1e-9,
            },
            PatternConfig::Measured { file, outside_gain_db } => {
                PatternKind::Measured(MeasuredPattern::from_csv_file(file, *outside_gain_db)?)
            }
            PatternConfig::Pinna(p) => PatternKind::Pinna(Pinna::new(p, field)?),
            PatternConfig::Sofa { file, receiver, outside_gain_db } => {
                PatternKind::Measured(sofa::read(file, *receiver, *outside_gain_db)?)
            }
        };
        Ok(Pattern { kind })
    }

    /// The isotropic pattern.
    pub fn isotropic() -> Pattern {
        Pattern { kind: PatternKind::Isotropic }
    }

    /// Complex amplitude gain towards the unit direction `direction_local` (local frame) at `f_hz`.
    pub fn gain(&self, direction_local: [f64; 3], f_hz: f64) -> Complex64 {
        let d = normalised(direction_local);
        match &self.kind {
            PatternKind::Isotropic => Complex64::new(1.0, 0.0),
            PatternKind::Piston { radius_m, wave_speed_m_s } => {
                Complex64::new(piston_amplitude(d, f_hz, *radius_m, *wave_speed_m_s), 0.0)
            }
            PatternKind::Beam(shape) => Complex64::new(shape.power(d).sqrt(), 0.0),
            PatternKind::Doughnut { exponent, peak_gain } => {
                let cos_el = (1.0 - d[2] * d[2]).max(0.0).sqrt();
                Complex64::new((peak_gain * cos_el.powf(*exponent)).sqrt(), 0.0)
            }
            PatternKind::FrequencyScanning { shape, centre_hz, rate_rad_per_hz } => {
                // Rotate the direction by −α about z so the lobe that points at azimuth α is evaluated on axis.
                let alpha = rate_rad_per_hz * (f_hz - centre_hz);
                let (s, c) = alpha.sin_cos();
                let r = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
                Complex64::new(shape.power(r).sqrt(), 0.0)
            }
            PatternKind::Measured(m) => m.gain(d, f_hz),
            PatternKind::Pinna(p) => Complex64::new(p.amplitude(d, f_hz), 0.0),
        }
    }

    /// Power gain |g|² in dBi towards `direction_local` at `f_hz`.
    pub fn gain_dbi(&self, direction_local: [f64; 3], f_hz: f64) -> f64 {
        10.0 * self.gain(direction_local, f_hz).norm_sqr().log10()
    }

    /// Sphere mean of |g|² at `f_hz` (1 for a normalised pattern), midpoint rule on an
    /// `n_elevation` × 2·`n_elevation` grid in (elevation, azimuth).
    pub fn sphere_mean_power(&self, f_hz: f64, n_elevation: usize) -> f64 {
        sphere_mean(n_elevation, |d| self.gain(d, f_hz).norm_sqr())
    }
}

/// A pattern prepared for a fixed list of frequencies (the synthesis band centres): frequency-only
/// parameters are computed once, direction-only quantities once per call of [`BandPattern::gains`].
#[derive(Clone, Debug)]
pub struct BandPattern {
    pattern: Pattern,
    f_hz: Vec<f64>,
    kind: BandKind,
}

#[derive(Clone, Debug)]
enum BandKind {
    /// Frequency-independent patterns: one evaluation per direction.
    Constant,
    /// √D per band and ka per band, jinc and the rim amplitude tabulated, a/c (s) and the band spacing (Hz).
    Piston { sqrt_directivity: Vec<f64>, ka: Vec<f64>, jinc: JincTable, rim: RimTable, radius_delay_s: f64, spacing_hz: f64 },
    /// (κ, peak) per band.
    Pinna(Vec<(f64, f64)>),
    /// Evaluate [`Pattern::gain`] per band.
    PerBand,
}

impl Pattern {
    /// Prepares this pattern for evaluation at the frequencies `f_hz`.
    pub fn at_frequencies(&self, f_hz: &[f64]) -> BandPattern {
        let kind = match &self.kind {
            PatternKind::Isotropic | PatternKind::Beam(_) | PatternKind::Doughnut { .. } => BandKind::Constant,
            PatternKind::Piston { radius_m, wave_speed_m_s } => {
                let ka: Vec<f64> =
                    f_hz.iter().map(|f| 2.0 * std::f64::consts::PI * f.abs() * radius_m / wave_speed_m_s).collect();
                let max_ka = ka.iter().cloned().fold(0.0, f64::max);
                let spacing_hz = match f_hz {
                    [first, .., last] => (last - first).abs() / (f_hz.len() - 1) as f64,
                    _ => 0.0,
                };
                BandKind::Piston {
                    sqrt_directivity: ka.iter().map(|k| piston_directivity(*k).sqrt()).collect(),
                    ka,
                    jinc: JincTable::new(max_ka),
                    rim: RimTable::new(max_ka),
                    radius_delay_s: radius_m / wave_speed_m_s,
                    spacing_hz,
                }
            }
            PatternKind::Pinna(p) => BandKind::Pinna(f_hz.iter().map(|f| p.lobe_parameters(*f)).collect()),
            PatternKind::FrequencyScanning { .. } | PatternKind::Measured(_) => BandKind::PerBand,
        };
        BandPattern { pattern: self.clone(), f_hz: f_hz.to_vec(), kind }
    }
}

impl BandPattern {
    /// Whether the gain is the same at every frequency (isotropic, beam and doughnut patterns).
    pub fn is_constant(&self) -> bool {
        matches!(self.kind, BandKind::Constant)
    }

    /// The gain towards `direction_local` when it is the same at every frequency: what
    /// [`BandPattern::gains`] writes to every band. None for the other patterns.
    pub fn constant_gain(&self, direction_local: [f64; 3]) -> Option<Complex64> {
        self.is_constant().then(|| self.constant_value(normalised(direction_local)))
    }

    /// A frequency-independent pattern's gain towards the unit direction `d`.
    fn constant_value(&self, d: [f64; 3]) -> Complex64 {
        self.pattern.gain(d, self.f_hz.first().copied().unwrap_or(1.0))
    }

    /// The frequencies, Hz.
    pub fn frequencies_hz(&self) -> &[f64] {
        &self.f_hz
    }

    /// The gain towards `direction_local` as arrivals relative to the path's delay (see
    /// [`crate::arrivals`]): a piston whose off-axis response spans more than [`RIM_SPLIT_SPREAD`] of the
    /// inverse band spacing gives its two rim arrivals at ∓a·sinθ/c where x = ka·sinθ ≥ 2·[`RimTable::X_MIN`]
    /// (below X_MIN, where the rim terms grow and cancel, its gain stays in an arrival at offset 0, and
    /// between the two it passes smoothly from one form to the other); every other pattern one arrival
    /// at offset 0 with [`BandPattern::gains`]. At each frequency the arrivals sum to the gain.
    pub fn arrivals(&self, direction_local: [f64; 3], out: &mut Arrivals) {
        out.reset(self.f_hz.len());
        if let BandKind::Piston { sqrt_directivity, ka, jinc, rim, radius_delay_s, spacing_hz } = &self.kind {
            let d = normalised(direction_local);
            let sin_theta = (d[1] * d[1] + d[2] * d[2]).sqrt().min(1.0);
            let spread_s = radius_delay_s * sin_theta;
            let x_highest = ka.iter().cloned().fold(0.0, f64::max) * sin_theta;
            if d[0] >= 0.0 && spread_s * spacing_hz > RIM_SPLIT_SPREAD && x_highest >= 2.0 * RimTable::X_MIN {
                // The share c(x) of the rim form: 0 up to X_MIN, 1 from 2·X_MIN, smooth between, so that
                // each arrival's gains stay smooth across the bands where the form changes.
                let rim_share = |k: f64| {
                    let s = ((k * sin_theta - RimTable::X_MIN) / RimTable::X_MIN).clamp(0.0, 1.0);
                    s * s * (3.0 - 2.0 * s)
                };
                if ka.iter().any(|&k| rim_share(k) < 1.0) {
                    let centre = out.push(0.0);
                    for ((o, &k), s) in centre.iter_mut().zip(ka).zip(sqrt_directivity) {
                        *o = Complex64::new((1.0 - rim_share(k)) * s * jinc.at(k * sin_theta), 0.0);
                    }
                }
                // e^{+jx} is an arrival T early, e^{−jx} one T late.
                for (offset_s, conjugate) in [(-spread_s, false), (spread_s, true)] {
                    let rim_arrival = out.push(offset_s);
                    for ((o, &k), s) in rim_arrival.iter_mut().zip(ka).zip(sqrt_directivity) {
                        let c = rim_share(k);
                        if c > 0.0 {
                            let a = rim.at(k * sin_theta) * (c * s);
                            *o = if conjugate { a.conj() } else { a };
                        }
                    }
                }
                return;
            }
        }
        let row = out.push(0.0);
        self.gains(direction_local, row);
    }

    /// An upper bound of |gain| over the prepared frequencies towards `direction_local`: the largest value
    /// [`BandPattern::gains`] writes (for a pinna, the lobe at its widest and highest, a little above it),
    /// found without a buffer.
    pub fn peak_towards(&self, direction_local: [f64; 3]) -> f64 {
        let d = normalised(direction_local);
        match &self.kind {
            BandKind::Constant => self.constant_value(d).norm(),
            BandKind::Piston { sqrt_directivity, ka, jinc, .. } => {
                if d[0] < 0.0 {
                    return 0.0;
                }
                let sin_theta = (d[1] * d[1] + d[2] * d[2]).sqrt().min(1.0);
                ka.iter().zip(sqrt_directivity).map(|(k, s)| (s * jinc.at(k * sin_theta)).abs()).fold(0.0, f64::max)
            }
            // The lobe peak·((1 − b)e^{κ(cos θ − 1)} + b) is largest at the largest peak and the smallest κ
            // (the widest lobe); the notches only take away. One exponential instead of one per band.
            BandKind::Pinna(params) => {
                let PatternKind::Pinna(p) = &self.pattern.kind else { unreachable!("band kind follows the pattern kind") };
                if params.is_empty() {
                    return 0.0;
                }
                let kappa = params.iter().map(|q| q.0).fold(f64::INFINITY, f64::min);
                let peak = params.iter().map(|q| q.1).fold(0.0, f64::max);
                p.lobe_power_at(d[0], kappa, peak).sqrt()
            }
            BandKind::PerBand => self.f_hz.iter().map(|&f| self.pattern.gain(d, f).norm()).fold(0.0, f64::max),
        }
    }

    /// Writes the gain at every prepared frequency towards `direction_local` into `out` (same length).
    pub fn gains(&self, direction_local: [f64; 3], out: &mut [Complex64]) {
        let d = normalised(direction_local);
        match &self.kind {
            BandKind::Constant => {
                let g = self.constant_value(d);
                out.iter_mut().for_each(|o| *o = g);
            }
            BandKind::Piston { sqrt_directivity, ka, jinc, .. } => {
                if d[0] < 0.0 {
                    out.iter_mut().for_each(|o| *o = Complex64::new(0.0, 0.0));
                    return;
                }
                let sin_theta = (d[1] * d[1] + d[2] * d[2]).sqrt().min(1.0);
                for ((o, k), s) in out.iter_mut().zip(ka).zip(sqrt_directivity) {
                    *o = Complex64::new(s * jinc.at(k * sin_theta), 0.0);
                }
            }
            BandKind::Pinna(params) => {
                let PatternKind::Pinna(p) = &self.pattern.kind else { unreachable!("band kind follows the pattern kind") };
                let elevation_deg = d[2].clamp(-1.0, 1.0).asin().to_degrees();
                p.amplitudes_with(d, &self.f_hz, params, elevation_deg, out);
            }
            BandKind::PerBand => {
                for (o, f) in out.iter_mut().zip(&self.f_hz) {
                    *o = self.pattern.gain(d, *f);
                }
            }
        }
    }
}

/// Time spread (× band spacing) of a piston's off-axis response beyond which [`BandPattern::arrivals`]
/// splits it into rim arrivals: below it the direct gain interpolates between band centres about as well
/// as the rim terms (`sensors/tests/piston_rim.rs` at 16 bands: −52 against −54 dB at 20°, −27 against
/// −56 dB at 45°).
pub const RIM_SPLIT_SPREAD: f64 = 0.08;

/// 2·J1(x)/x tabulated on [0, x_max] for linear interpolation (step 0.005: error below 4e−6).
#[derive(Clone, Debug)]
struct JincTable {
    step: f64,
    values: Vec<f64>,
}

impl JincTable {
    const STEP: f64 = 0.005;

    fn new(x_max: f64) -> Self {
        let n = (x_max / Self::STEP).ceil() as usize + 2;
        JincTable { step: Self::STEP, values: (0..n).map(|i| jinc(i as f64 * Self::STEP)).collect() }
    }

    #[inline]
    fn at(&self, x: f64) -> f64 {
        let pos = x / self.step;
        let i = pos as usize;
        if i + 1 >= self.values.len() {
            return jinc(x);
        }
        let t = pos - i as f64;
        self.values[i] + t * (self.values[i + 1] - self.values[i])
    }
}

/// Sphere mean of `f(direction)`: midpoint rule in (elevation, azimuth) with cos(el) weights.
pub(crate) fn sphere_mean(n_elevation: usize, mut f: impl FnMut([f64; 3]) -> f64) -> f64 {
    use std::f64::consts::PI;
    let n_el = n_elevation.max(2);
    let n_az = 2 * n_el;
    let d_el = PI / n_el as f64;
    let d_az = 2.0 * PI / n_az as f64;
    let mut sum = 0.0;
    for i in 0..n_el {
        let el = -0.5 * PI + (i as f64 + 0.5) * d_el;
        let (se, ce) = el.sin_cos();
        let mut row = 0.0;
        for j in 0..n_az {
            let az = -PI + (j as f64 + 0.5) * d_az;
            let (sa, ca) = az.sin_cos();
            row += f([ce * ca, ce * sa, se]);
        }
        sum += row * ce * d_el * d_az;
    }
    sum / (4.0 * PI)
}

fn normalised(d: [f64; 3]) -> [f64; 3] {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if n > 0.0 && n.is_finite() {
        [d[0] / n, d[1] / n, d[2] / n]
    } else {
        [1.0, 0.0, 0.0]
    }
}

/// Baffled piston amplitude gain √D · 2·J1(x)/x with x = k·a·sinθ, zero behind the baffle, where
/// D = (ka)² / (1 − J1(2ka)/(ka)) is the half-space piston directivity so the sphere mean of |g|² is 1.
fn piston_amplitude(d: [f64; 3], f_hz: f64, radius_m: f64, wave_speed_m_s: f64) -> f64 {
    if d[0] < 0.0 {
        return 0.0;
    }
    let ka = 2.0 * std::f64::consts::PI * f_hz.abs() * radius_m / wave_speed_m_s;
    let directivity = piston_directivity(ka);
    let sin_theta = (d[1] * d[1] + d[2] * d[2]).sqrt().min(1.0);
    directivity.sqrt() * jinc(ka * sin_theta)
}

/// Directivity (power, linear) of a baffled circular piston with ka = k·radius radiating into a half-space.
pub fn piston_directivity(ka: f64) -> f64 {
    if ka < 1e-3 {
        // Limit ka → 0: uniform radiation into the half-space.
        return 2.0;
    }
    ka * ka / (1.0 - bessel_j1(2.0 * ka) / ka)
}

/// 2·J1(x)/x (1 at x = 0): the far-field amplitude of a uniform circular aperture.
pub fn jinc(x: f64) -> f64 {
    if x.abs() < 1e-6 {
        1.0 - x * x / 8.0
    } else {
        2.0 * bessel_j1(x) / x
    }
}

/// Bessel function of the first kind, order 1. Power series for |x| < 12 (about 1e-12 absolute),
/// Hankel asymptotic expansion beyond (Abramowitz & Stegun 9.2.5, 9.2.9, 9.2.10).
pub fn bessel_j1(x: f64) -> f64 {
    let ax = x.abs();
    let value = if ax < 12.0 {
        let h = 0.5 * ax;
        let h2 = h * h;
        let mut term = h;
        let mut sum = h;
        let mut k = 0.0f64;
        while k < 80.0 {
            k += 1.0;
            term *= -h2 / (k * (k + 1.0));
            sum += term;
            if term.abs() < 1e-17 * sum.abs().max(1e-300) {
                break;
            }
        }
        sum
    } else {
        // J1(x) = sqrt(2/(πx)) (P cos χ − Q sin χ), χ = x − 3π/4, μ = 4.
        let mu = 4.0;
        let z = 8.0 * ax;
        let mut p = 1.0;
        let mut q = 0.0;
        let mut term = 1.0f64;
        let mut k = 1.0f64;
        // term_k = Π_{j=1..k} (μ − (2j−1)²) / (k! (8x)^k); odd k feed Q, even k feed P, with alternating
        // signs; stop at the smallest term (the series is asymptotic).
        while k <= 40.0 {
            let next = term * (mu - (2.0 * k - 1.0).powi(2)) / (k * z);
            if next.abs() >= term.abs() || next == 0.0 {
                break;
            }
            term = next;
            let ki = k as i64;
            let sign = if ((ki - 1) / 2) % 2 == 0 { 1.0 } else { -1.0 };
            if ki % 2 == 1 {
                q += sign * term;
            } else {
                p -= sign * term;
            }
            if term.abs() < 1e-17 {
                break;
            }
            k += 1.0;
        }
        let chi = ax - 0.75 * std::f64::consts::PI;
        (2.0 / (std::f64::consts::PI * ax)).sqrt() * (p * chi.cos() - q * chi.sin())
    };
    if x < 0.0 {
        -value
    } else {
        value
    }
}

/// Elliptical Gaussian main lobe around +x plus a uniform floor, normalised to sphere mean 1.
///
/// Power P = G·[(1 − b)·exp(−c·(θ/h(ψ))²) + b], θ = angle off boresight, ψ = atan2(z, y) the angle
/// around the boresight, h(ψ) = 1/√((cos ψ/h_az)² + (sin ψ/h_el)²) the elliptical half-width. c makes
/// P = G/2 at θ = h(ψ) (so the −3 dB widths in both principal planes are exact) and b makes the sphere
/// mean of P equal to 1 at the configured peak G.
#[derive(Clone, Copy, Debug)]
struct BeamShape {
    peak_gain: f64,
    floor: f64,
    c: f64,
    inv_half_az2: f64,
    inv_half_el2: f64,
}

impl BeamShape {
    /// The shape for these widths and gain. The floor's fixed-point iteration takes up to 30 sphere means
    /// of 64 800 points (tens of ms), and configs are validated and built several times per run, so solved
    /// shapes are kept for the life of the process (keyed by the exact bits of the three parameters; the
    /// result is a pure function of them).
    fn new(az_bw_deg: f64, el_bw_deg: f64, gain_dbi: f64, field: &str) -> Result<BeamShape, ConfigError> {
        use std::collections::HashMap;
        use std::sync::{Mutex, OnceLock};
        static SOLVED: OnceLock<Mutex<HashMap<[u64; 3], BeamShape>>> = OnceLock::new();
        let key = [az_bw_deg.to_bits(), el_bw_deg.to_bits(), gain_dbi.to_bits()];
        let solved = SOLVED.get_or_init(|| Mutex::new(HashMap::new()));
        if let Some(shape) = solved.lock().ok().and_then(|m| m.get(&key).copied()) {
            return Ok(shape);
        }
        let shape = Self::solve(az_bw_deg, el_bw_deg, gain_dbi, field)?;
        if let Ok(mut m) = solved.lock() {
            m.insert(key, shape);
        }
        Ok(shape)
    }

    fn solve(az_bw_deg: f64, el_bw_deg: f64, gain_dbi: f64, field: &str) -> Result<BeamShape, ConfigError> {
        let peak_gain = 10f64.powf(gain_dbi / 10.0);
        let ha = 0.5 * az_bw_deg.to_radians();
        let he = 0.5 * el_bw_deg.to_radians();
        let mut shape =
            BeamShape { peak_gain, floor: 0.0, c: std::f64::consts::LN_2, inv_half_az2: 1.0 / (ha * ha), inv_half_el2: 1.0 / (he * he) };
        // Fixed-point iteration on the floor b: b = (1/G − m(b)) / (1 − m(b)), m = sphere mean of the lobe.
        for _ in 0..30 {
            let m = sphere_mean(180, |d| shape.lobe(d));
            let b = (1.0 / peak_gain - m) / (1.0 - m);
            if !(0.0..0.5).contains(&b) || !b.is_finite() {
                let max_dbi = 10.0 * (1.0 / m).log10();
                return Err(ConfigError::new(
                    format!("{field}.gain_dbi"),
                    format!(
                        "{gain_dbi} dBi is not reachable with −3 dB widths {az_bw_deg}° × {el_bw_deg}° \
                         (a lossless beam of these widths has at most {max_dbi:.2} dBi and needs a side-lobe floor below −3 dB)"
                    ),
                ));
            }
            let converged = (b - shape.floor).abs() < 1e-12;
            shape.floor = b;
            shape.c = -((0.5 - b) / (1.0 - b)).ln();
            if converged {
                break;
            }
        }
        Ok(shape)
    }

    /// Unit-peak main lobe exp(−c (θ/h(ψ))²).
    fn lobe(&self, d: [f64; 3]) -> f64 {
        let lateral2 = d[1] * d[1] + d[2] * d[2];
        let theta = lateral2.sqrt().atan2(d[0]);
        if lateral2 <= 0.0 {
            return if d[0] >= 0.0 { 1.0 } else { (-self.c * theta * theta * self.inv_half_az2).exp() };
        }
        // (θ/h)² = θ² (cos²ψ/h_az² + sin²ψ/h_el²), cos ψ = y/ρ, sin ψ = z/ρ.
        let q = theta * theta * (d[1] * d[1] * self.inv_half_az2 + d[2] * d[2] * self.inv_half_el2) / lateral2;
        (-self.c * q).exp()
    }

    fn power(&self, d: [f64; 3]) -> f64 {
        self.peak_gain * ((1.0 - self.floor) * self.lobe(d) + self.floor)
    }
}

/// A measured pattern on an azimuth × elevation × frequency grid, interpolated trilinearly in the complex
/// amplitude. Measured gains are used as given (not renormalised): a grid in dBi keeps its absolute level.
#[derive(Clone, Debug)]
pub struct MeasuredPattern {
    azimuth_deg: Vec<f64>,
    elevation_deg: Vec<f64>,
    frequency_hz: Vec<f64>,
    /// Complex gains, index ((f · n_el) + e) · n_az + a.
    values: Vec<Complex64>,
    /// Amplitude gain for directions outside the angular grid.
    outside_gain: f64,
}

impl MeasuredPattern {
    /// Reads a grid file (see [`MeasuredPattern::from_csv_str`]).
    pub fn from_csv_file(file: &FsPath, outside_gain_db: f64) -> Result<MeasuredPattern, PatternError> {
        let text = echoslam_numerics::input::read_to_string(file).map_err(|source| PatternError::Io { file: file.to_path_buf(), source })?;
        MeasuredPattern::from_csv_str(&text, file, outside_gain_db)
    }

    /// Parses a measured grid from CSV text; `file` names the source in errors.
    ///
    /// Format: lines starting with `#` and blank lines are ignored. The first other line is a header,
    /// either `azimuth_deg,elevation_deg,frequency_hz,gain_db` (optionally followed by `,phase_deg`) for
    /// amplitude gain in dB (power dBi), or `azimuth_deg,elevation_deg,frequency_hz,re,im` for a complex
    /// amplitude gain. Angles are in the device frame (azimuth from +x towards +y, elevation towards +z).
    /// Every (azimuth, elevation, frequency) combination must appear exactly once, rows ordered by
    /// frequency, then elevation, then azimuth (azimuth varying fastest), each axis strictly increasing.
    /// Frequencies outside the grid clamp to the nearest grid frequency; directions outside the angular
    /// range get `outside_gain_db`.
    pub fn from_csv_str(text: &str, file: &FsPath, outside_gain_db: f64) -> Result<MeasuredPattern, PatternError> {
        let file_buf = file.to_path_buf();
        let grid_err = |row: usize, line: usize, field: &str, message: String| PatternError::Grid {
            file: file_buf.clone(),
            row,
            line,
            field: field.to_string(),
            message,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (header_line, header) = lines
            .next()
            .ok_or_else(|| PatternError::GridShape { file: file_buf.clone(), message: "no header line".into() })?;
        let columns: Vec<&str> = header.split(',').map(|c| c.trim()).collect();
        let complex = match columns.as_slice() {
            ["azimuth_deg", "elevation_deg", "frequency_hz", "gain_db"] => false,
            ["azimuth_deg", "elevation_deg", "frequency_hz", "gain_db", "phase_deg"] => false,
            ["azimuth_deg", "elevation_deg", "frequency_hz", "re", "im"] => true,
            _ => {
                return Err(PatternError::GridShape {
                    file: file_buf.clone(),
                    message: format!(
                        "line {header_line}: header must be `azimuth_deg,elevation_deg,frequency_hz,gain_db[,phase_deg]` \
                         or `azimuth_deg,elevation_deg,frequency_hz,re,im`, got `{header}`"
                    ),
                })
            }
        };
        struct Row {
            line: usize,
            az: f64,
            el: f64,
            f: f64,
            value: Complex64,
        }
        let mut rows = Vec::new();
        for (row_index, (line, text)) in lines.enumerate() {
            let row = row_index + 1;
            let fields: Vec<&str> = text.split(',').map(|c| c.trim()).collect();
            if fields.len() != columns.len() {
                return Err(grid_err(row, line, "*", format!("expected {} fields, found {}", columns.len(), fields.len())));
            }
            let mut numbers = Vec::with_capacity(fields.len());
            for (name, value) in columns.iter().zip(&fields) {
                let v: f64 =
                    value.parse().map_err(|_| grid_err(row, line, name, format!("`{value}` is not a number")))?;
                if !v.is_finite() {
                    return Err(grid_err(row, line, name, format!("value {v} is not finite")));
                }
                numbers.push(v);
            }
            if numbers[2] <= 0.0 {
                return Err(grid_err(row, line, "frequency_hz", format!("must be > 0, got {}", numbers[2])));
            }
            let value = if complex {
                let value = Complex64::new(numbers[3], numbers[4]);
                let limit = 10f64.powf(MAX_GAIN_DB / 20.0);
                if value.norm() > limit {
                    return Err(grid_err(row, line, "re", format!("amplitude {} exceeds {limit} (±{MAX_GAIN_DB} dB)", value.norm())));
                }
                value
            } else {
                if numbers[3].abs() > MAX_GAIN_DB {
                    return Err(grid_err(row, line, "gain_db", format!("{} dB is beyond ±{MAX_GAIN_DB} dB", numbers[3])));
                }
                let amplitude = 10f64.powf(numbers[3] / 20.0);
                let phase = numbers.get(4).copied().unwrap_or(0.0).to_radians();
                Complex64::from_polar(amplitude, phase)
            };
            rows.push(Row { line, az: numbers[0], el: numbers[1], f: numbers[2], value });
        }
        if rows.is_empty() {
            return Err(PatternError::GridShape { file: file_buf, message: "no data rows".into() });
        }
        let axis = |get: &dyn Fn(&Row) -> f64| -> Vec<f64> {
            let mut v: Vec<f64> = rows.iter().map(get).collect();
            v.sort_by(|a, b| a.total_cmp(b));
            v.dedup();
            v
        };
        let azimuth_deg = axis(&|r| r.az);
        let elevation_deg = axis(&|r| r.el);
        let frequency_hz = axis(&|r| r.f);
        let (na, ne, nf) = (azimuth_deg.len(), elevation_deg.len(), frequency_hz.len());
        for (i, r) in rows.iter().enumerate() {
            if i >= na * ne * nf {
                return Err(grid_err(i + 1, r.line, "*", format!("grid has {na} × {ne} × {nf} points but more rows follow")));
            }
            let (a, e, f) = (i % na, (i / na) % ne, i / (na * ne));
            let (ea, ee, ef) = (azimuth_deg[a], elevation_deg[e], frequency_hz[f]);
            if r.az != ea || r.el != ee || r.f != ef {
                return Err(grid_err(
                    i + 1,
                    r.line,
                    "*",
                    format!(
                        "expected azimuth_deg {ea}, elevation_deg {ee}, frequency_hz {ef} here, found {}, {}, {} \
                         (a missing grid point or rows not ordered frequency > elevation > azimuth, each strictly increasing)",
                        r.az, r.el, r.f
                    ),
                ));
            }
        }
        if rows.len() != na * ne * nf {
            let i = rows.len();
            return Err(PatternError::GridShape {
                file: file_buf,
                message: format!(
                    "grid needs {} rows ({na} azimuths × {ne} elevations × {nf} frequencies), found {i}: missing from \
                     azimuth_deg {}, elevation_deg {}, frequency_hz {}",
                    na * ne * nf,
                    azimuth_deg[i % na],
                    elevation_deg[(i / na) % ne],
                    frequency_hz[i / (na * ne)]
                ),
            });
        }
        Ok(MeasuredPattern::from_grid(azimuth_deg, elevation_deg, frequency_hz, rows.into_iter().map(|r| r.value).collect(), outside_gain_db))
    }

    /// A grid from its axes (each strictly increasing) and complex gains, index ((f · n_el) + e) · n_az + a.
    pub(crate) fn from_grid(
        azimuth_deg: Vec<f64>,
        elevation_deg: Vec<f64>,
        frequency_hz: Vec<f64>,
        values: Vec<Complex64>,
        outside_gain_db: f64,
    ) -> MeasuredPattern {
        debug_assert_eq!(values.len(), azimuth_deg.len() * elevation_deg.len() * frequency_hz.len());
        MeasuredPattern { azimuth_deg, elevation_deg, frequency_hz, values, outside_gain: 10f64.powf(outside_gain_db / 20.0) }
    }

    /// Grid frequencies, Hz (increasing).
    pub fn frequencies_hz(&self) -> &[f64] {
        &self.frequency_hz
    }

    /// Trilinear interpolation of the complex gain; outside the angular range: `outside_gain_db`.
    pub fn gain(&self, d: [f64; 3], f_hz: f64) -> Complex64 {
        let az = d[1].atan2(d[0]).to_degrees();
        let el = d[2].clamp(-1.0, 1.0).asin().to_degrees();
        let (Some((a0, ta)), Some((e0, te))) = (bracket(&self.azimuth_deg, az, false), bracket(&self.elevation_deg, el, false))
        else {
            return Complex64::new(self.outside_gain, 0.0);
        };
        let (f0, tf) = bracket(&self.frequency_hz, f_hz, true).expect("clamped bracket always exists");
        let (na, ne) = (self.azimuth_deg.len(), self.elevation_deg.len());
        let at = |a: usize, e: usize, f: usize| {
            let a = a.min(na - 1);
            let e = e.min(ne - 1);
            let f = f.min(self.frequency_hz.len() - 1);
            self.values[(f * ne + e) * na + a]
        };
        let mut sum = Complex64::new(0.0, 0.0);
        for (df, wf) in [(0, 1.0 - tf), (1, tf)] {
            for (de, we) in [(0, 1.0 - te), (1, te)] {
                for (da, wa) in [(0, 1.0 - ta), (1, ta)] {
                    let w = wf * we * wa;
                    if w != 0.0 {
                        sum += at(a0 + da, e0 + de, f0 + df) * w;
                    }
                }
            }
        }
        sum
    }
}

/// Index i and fraction t with axis[i] + t·(axis[i+1] − axis[i]) = x. Outside the axis: `None`, or the
/// clamped end when `clamp`. A single-point axis always maps to (0, 0).
fn bracket(axis: &[f64], x: f64, clamp: bool) -> Option<(usize, f64)> {
    let n = axis.len();
    if n == 1 {
        return if clamp || x == axis[0] { Some((0, 0.0)) } else { None };
    }
    if x <= axis[0] {
        return if clamp || x == axis[0] { Some((0, 0.0)) } else { None };
    }
    if x >= axis[n - 1] {
        return if clamp || x == axis[n - 1] { Some((n - 2, 1.0)) } else { None };
    }
    let i = axis.partition_point(|&v| v <= x) - 1;
    Some((i, (x - axis[i]) / (axis[i + 1] - axis[i])))
}

#[cfg(test)]
mod tests;
