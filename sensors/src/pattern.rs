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
use beam_shape::BeamShape;
#[cfg(test)]
use beam_shape::LobeGrid;
pub use measured::MeasuredPattern;
pub use piston::{bessel_j1, jinc, piston_directivity, RIM_SPLIT_SPREAD};
pub(crate) use piston::sphere_mean;
use piston::{normalised, piston_amplitude, JincTable};
use piston_rim::RimTable;

mod beam_shape;
mod measured;
mod piston;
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

/// Configuration of one emitter or receiver pattern (TOML: `kind = "beam"`, ...).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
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

#[cfg(test)]
mod tests;
