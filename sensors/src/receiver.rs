//! The receiver chain after the antenna or microphone: Butterworth filters, thermal / acoustic noise,
//! optional pulse integration, ADC quantisation with clipping, and blanking of the emission pick-up.
//!
//! Order in the engine: the analog filters act on the synthesised spectrum (exact analog response at every
//! frequency bin, as the active anti-alias filter precedes the ADC), then noise (white, at the ADC input,
//! with the configured RMS, divided by √N for N integrated pulses), then quantisation, then blanking.
//! [`Butterworth::digital`] gives the equivalent digital filter (bilinear transform with prewarping,
//! second-order sections) for users who filter sampled data.

use std::f64::consts::PI;

use rand::Rng;
use rustfft::num_complex::Complex64;

use crate::config::ConfigError;

/// Boltzmann constant, J/K.
pub const BOLTZMANN_J_PER_K: f64 = 1.380_649e-23;
/// Reference sound pressure of dB SPL, Pa.
pub const REFERENCE_PRESSURE_PA: f64 = 20e-6;

/// Low-pass or high-pass.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    #[default]
    Lowpass,
    Highpass,
}

/// One analog Butterworth filter of the receiver (BatSLAM: 6th-order low-pass at 150 kHz).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterConfig {
    /// Low-pass or high-pass.
    pub kind: FilterKind,
    /// Filter order (1–16).
    pub order: usize,
    /// −3 dB cut-off frequency, Hz.
    pub cutoff_hz: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig { kind: FilterKind::Lowpass, order: 6, cutoff_hz: 150e3 }
    }
}

impl FilterConfig {
    /// Checks the parameters; `field` is the config path used in messages.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        if !(1..=16).contains(&self.order) {
            return Err(ConfigError::new(format!("{field}.order"), format!("must be 1–16, got {}", self.order)));
        }
        if !(self.cutoff_hz.is_finite() && self.cutoff_hz > 0.0) {
            return Err(ConfigError::new(format!("{field}.cutoff_hz"), format!("must be > 0, got {}", self.cutoff_hz)));
        }
        Ok(())
    }
}

/// An analog Butterworth filter H(s) = Π 1/(s/ωc − p_k) (low-pass) with the prototype poles
/// p_k = exp(jπ(2k + n − 1)/(2n)), k = 1..n; high-pass by s/ωc → ωc/s.
#[derive(Clone, Debug, PartialEq)]
pub struct Butterworth {
    pub kind: FilterKind,
    pub order: usize,
    pub cutoff_hz: f64,
    prototype_poles: Vec<Complex64>,
}

impl Butterworth {
    /// The filter of `config` (validated).
    pub fn new(config: &FilterConfig, field: &str) -> Result<Butterworth, ConfigError> {
        config.validate(field)?;
        let n = config.order;
        let prototype_poles =
            (1..=n).map(|k| Complex64::from_polar(1.0, PI * (2 * k + n - 1) as f64 / (2 * n) as f64)).collect();
        Ok(Butterworth { kind: config.kind, order: n, cutoff_hz: config.cutoff_hz, prototype_poles })
    }

    /// Complex analog response H(j2πf).
    pub fn analog_response(&self, f_hz: f64) -> Complex64 {
        let s_norm = match self.kind {
            FilterKind::Lowpass => Complex64::new(0.0, f_hz / self.cutoff_hz),
            FilterKind::Highpass => {
                if f_hz == 0.0 {
                    return Complex64::new(0.0, 0.0);
                }
                Complex64::new(0.0, -self.cutoff_hz / f_hz)
            }
        };
        // Π(−p_k) = 1 normalises the DC (low-pass) or infinite-frequency (high-pass) gain to 1.
        self.prototype_poles.iter().fold(Complex64::new(1.0, 0.0), |h, p| h * (-p) / (s_norm - p))
    }

    /// The digital equivalent at `fs_hz`: bilinear transform s = 2fs (1 − z⁻¹)/(1 + z⁻¹) with the cut-off
    /// prewarped to Ωc = 2fs·tan(π fc / fs), as cascaded second-order sections (a first-order section for
    /// odd orders). The cut-off must lie below fs/2.
    pub fn digital(&self, fs_hz: f64, field: &str) -> Result<SosFilter, ConfigError> {
        if !(fs_hz.is_finite() && self.cutoff_hz < 0.5 * fs_hz) {
            return Err(ConfigError::new(
                format!("{field}.cutoff_hz"),
                format!("must be below fs/2 = {} Hz for a digital filter, got {}", 0.5 * fs_hz, self.cutoff_hz),
            ));
        }
        let k = 2.0 * fs_hz;
        let omega_c = k * (PI * self.cutoff_hz / fs_hz).tan();
        let bilinear = |s: Complex64| (Complex64::new(k, 0.0) + s) / (Complex64::new(k, 0.0) - s);
        let mut sections = Vec::new();
        let n = self.order;
        // Poles in the upper half plane pair with their conjugates; the real pole (odd n) is alone.
        for (i, p) in self.prototype_poles.iter().enumerate() {
            let analog = match self.kind {
                FilterKind::Lowpass => p * omega_c,
                FilterKind::Highpass => omega_c / p,
            };
            let z = bilinear(analog);
            let is_real = n % 2 == 1 && i == n / 2;
            let (b, a) = if is_real {
                let b = match self.kind {
                    FilterKind::Lowpass => [1.0, 1.0, 0.0],
                    FilterKind::Highpass => [1.0, -1.0, 0.0],
                };
                (b, [1.0, -z.re, 0.0])
            } else if p.im > 0.0 {
                let b = match self.kind {
                    FilterKind::Lowpass => [1.0, 2.0, 1.0],
                    FilterKind::Highpass => [1.0, -2.0, 1.0],
                };
                (b, [1.0, -2.0 * z.re, z.norm_sqr()])
            } else {
                continue;
            };
            // Unit gain at DC (low-pass, z = 1) or at Nyquist (high-pass, z = −1).
            let zr = match self.kind {
                FilterKind::Lowpass => 1.0,
                FilterKind::Highpass => -1.0,
            };
            let num = b[0] + b[1] * zr + b[2] * zr * zr;
            let den = a[0] + a[1] * zr + a[2] * zr * zr;
            let g = den / num;
            sections.push(Biquad { b: [b[0] * g, b[1] * g, b[2] * g], a: [a[1], a[2]], state: [0.0; 2] });
        }
        Ok(SosFilter { fs_hz, sections })
    }
}

/// One second-order section y = (b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²) x, transposed direct form II.
#[derive(Clone, Debug, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    /// a1, a2 (a0 = 1).
    pub a: [f64; 2],
    state: [f64; 2],
}

/// Cascaded second-order sections.
#[derive(Clone, Debug, PartialEq)]
pub struct SosFilter {
    pub fs_hz: f64,
    pub sections: Vec<Biquad>,
}

impl SosFilter {
    /// Complex response at `f_hz`.
    pub fn response(&self, f_hz: f64) -> Complex64 {
        let z1 = Complex64::from_polar(1.0, -2.0 * PI * f_hz / self.fs_hz);
        let z2 = z1 * z1;
        self.sections.iter().fold(Complex64::new(1.0, 0.0), |h, s| {
            h * (s.b[0] + z1 * s.b[1] + z2 * s.b[2]) / (1.0 + z1 * s.a[0] + z2 * s.a[1])
        })
    }

    /// Clears the filter state.
    pub fn reset(&mut self) {
        for s in &mut self.sections {
            s.state = [0.0; 2];
        }
    }

    /// Filters `x` in place (state carries over between calls).
    pub fn process(&mut self, x: &mut [f64]) {
        for s in &mut self.sections {
            let [b0, b1, b2] = s.b;
            let [a1, a2] = s.a;
            let [mut z1, mut z2] = s.state;
            for v in x.iter_mut() {
                let y = b0 * *v + z1;
                z1 = b1 * *v - a1 * y + z2;
                z2 = b2 * *v - a2 * y;
                *v = y;
            }
            s.state = [z1, z2];
        }
    }
}

/// Analog-to-digital converter: uniform mid-tread quantiser with clipping.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdcConfig {
    /// Quantise the samples (false: keep them unquantised).
    pub enabled: bool,
    /// Resolution in bits (BatSLAM: 12).
    pub bits: u32,
    /// Full-scale peak input (codes span [−full_scale, full_scale)), in the channel's unit (Pa, V).
    pub full_scale: f64,
}

impl Default for AdcConfig {
    fn default() -> Self {
        AdcConfig { enabled: true, bits: 12, full_scale: 2.0 }
    }
}

impl AdcConfig {
    /// Checks the parameters; `field` is the config path used in messages.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        if !(2..=32).contains(&self.bits) {
            return Err(ConfigError::new(format!("{field}.bits"), format!("must be 2–32, got {}", self.bits)));
        }
        if !(self.full_scale.is_finite() && self.full_scale > 0.0) {
            return Err(ConfigError::new(format!("{field}.full_scale"), format!("must be > 0, got {}", self.full_scale)));
        }
        Ok(())
    }

    /// Quantisation step (one LSB) = 2·full_scale / 2^bits.
    pub fn step(&self) -> f64 {
        2.0 * self.full_scale / 2f64.powi(self.bits as i32)
    }

    /// Quantises `x` in place: code = round(x / step) clipped to [−2^(bits−1), 2^(bits−1) − 1]; the value
    /// kept is code · step (in the input unit; code 0 is +0).
    pub fn quantise(&self, x: &mut [f64]) {
        let step = self.step();
        let max_code = 2f64.powi(self.bits as i32 - 1) - 1.0;
        let min_code = -(max_code + 1.0);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked just above).
            unsafe { quantise_avx2(x, step, min_code, max_code) };
            return;
        }
        quantise_portable(x, step, min_code, max_code);
    }
}

/// [`AdcConfig::quantise`]'s loop with AVX2: `round` becomes a vector instruction sequence instead of a
/// library call per sample (the same rounding, half away from zero, so the same codes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn quantise_avx2(x: &mut [f64], step: f64, min_code: f64, max_code: f64) {
    quantise_portable(x, step, min_code, max_code);
}

#[inline(always)]
fn quantise_portable(x: &mut [f64], step: f64, min_code: f64, max_code: f64) {
    for v in x {
        // `+ 0.0` turns code −0 into 0: an ADC has no negative zero, and int16 storage keeps none.
        *v = (*v / step).round().clamp(min_code, max_code) * step + 0.0;
    }
}

/// Receiver noise, white over the output band, added at the ADC input.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum NoiseConfig {
    /// No noise.
    #[default]
    None,
    /// Gaussian noise of the given RMS, in the channel's unit (Pa for sonar, V for radar).
    Rms {
        /// Noise RMS per sample.
        rms: f64,
    },
    /// Acoustic noise floor as a sound pressure level (RMS re 20 µPa), dB SPL.
    SoundPressureLevel {
        /// Noise level, dB SPL.
        level_db_spl: f64,
    },
    /// Thermal receiver noise: power k·T·B·F into `impedance_ohm`, V_rms = √(k T B F R).
    Thermal {
        /// Reference temperature, kelvin (290 K standard).
        temperature_k: f64,
        /// Receiver noise figure F, dB.
        noise_figure_db: f64,
        /// Noise bandwidth B, Hz.
        bandwidth_hz: f64,
        /// Load impedance, ohm.
        impedance_ohm: f64,
    },
}

impl NoiseConfig {
    /// Checks the parameters; `field` is the config path used in messages.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        let check = |name: &str, v: f64, ok: bool| {
            if ok && v.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.{name}"), format!("invalid value {v}")))
            }
        };
        match self {
            NoiseConfig::None => Ok(()),
            NoiseConfig::Rms { rms } => check("rms", *rms, *rms >= 0.0),
            NoiseConfig::SoundPressureLevel { level_db_spl } => check("level_db_spl", *level_db_spl, true),
            NoiseConfig::Thermal { temperature_k, noise_figure_db, bandwidth_hz, impedance_ohm } => {
                check("temperature_k", *temperature_k, *temperature_k > 0.0)?;
                check("noise_figure_db", *noise_figure_db, *noise_figure_db >= 0.0)?;
                check("bandwidth_hz", *bandwidth_hz, *bandwidth_hz > 0.0)?;
                check("impedance_ohm", *impedance_ohm, *impedance_ohm > 0.0)
            }
        }
    }

    /// RMS of one pulse's noise per sample, in the channel's unit.
    pub fn rms(&self) -> f64 {
        match self {
            NoiseConfig::None => 0.0,
            NoiseConfig::Rms { rms } => *rms,
            NoiseConfig::SoundPressureLevel { level_db_spl } => REFERENCE_PRESSURE_PA * 10f64.powf(level_db_spl / 20.0),
            NoiseConfig::Thermal { temperature_k, noise_figure_db, bandwidth_hz, impedance_ohm } => {
                let power_w = BOLTZMANN_J_PER_K * temperature_k * bandwidth_hz * 10f64.powf(noise_figure_db / 10.0);
                (power_w * impedance_ohm).sqrt()
            }
        }
    }
}

/// Adds white Gaussian noise of standard deviation `rms` from `rng` (the samples of
/// `rand_distr::StandardNormal`, drawn in blocks: [`crate::gaussian`]).
pub fn add_noise(x: &mut [f64], rms: f64, rng: &mut impl Rng) {
    if rms <= 0.0 {
        return;
    }
    crate::gaussian::add_scaled_standard_normal(x, rms, rng);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn db(h: Complex64) -> f64 {
        20.0 * h.norm().log10()
    }

    fn batslam_filter() -> Butterworth {
        Butterworth::new(&FilterConfig::default(), "f").unwrap()
    }

    #[test]
    fn butterworth_analog_cutoff_and_sixth_order_rolloff() {
        let b = batslam_filter();
        assert!((db(b.analog_response(150e3)) + 3.0103).abs() < 0.1);
        assert!(db(b.analog_response(0.0)).abs() < 1e-12);
        // |H|² = 1/(1 + (f/fc)^12): −36.12 dB at 2 fc, −72.25 dB at 4 fc, −36 dB per octave asymptotically.
        let at2 = db(b.analog_response(300e3));
        let at4 = db(b.analog_response(600e3));
        assert!((at2 + 36.124).abs() < 0.01, "{at2}");
        assert!((at4 + 72.247).abs() < 0.01, "{at4}");
        assert!(((at4 - at2) + 36.12).abs() < 0.05, "octave slope {}", at4 - at2);
        // Maximally flat: −0.0003 dB at fc/2 (closed form 10 log10(1 + 2^-12)).
        assert!((db(b.analog_response(75e3)) + 10.0 * (1.0 + 2f64.powi(-12)).log10()).abs() < 1e-9);
    }

    #[test]
    fn butterworth_digital_sos_prewarped() {
        let b = batslam_filter();
        let d = b.digital(500e3, "f").unwrap();
        assert_eq!(d.sections.len(), 3);
        assert!((db(d.response(150e3)) + 3.0103).abs() < 0.1, "{}", db(d.response(150e3)));
        assert!(db(d.response(0.0)).abs() < 1e-9);
        // At a higher rate the bilinear filter follows the analog roll-off: ≈ −36 dB at 2 fc.
        let d4 = b.digital(4e6, "f").unwrap();
        let at2 = db(d4.response(300e3));
        let at4 = db(d4.response(600e3));
        assert!((db(d4.response(150e3)) + 3.0103).abs() < 0.1);
        assert!((at2 + 36.1).abs() < 1.0, "{at2}");
        assert!(at4 - at2 < -36.0 && at4 - at2 > -40.0, "octave {}", at4 - at2);
        // The time-domain filter reproduces its response on a sinusoid.
        let mut f = d.clone();
        let fs = 500e3;
        let f_test = 120e3;
        let mut x: Vec<f64> = (0..4000).map(|n| (2.0 * PI * f_test * n as f64 / fs).sin()).collect();
        f.process(&mut x);
        let amp = x[2000..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((amp - d.response(f_test).norm()).abs() < 1e-3, "{amp} vs {}", d.response(f_test).norm());
        // Cut-off above Nyquist is an error naming the field.
        assert!(b.digital(200e3, "sonar.filters[0]").unwrap_err().to_string().starts_with("sonar.filters[0].cutoff_hz"));
    }

    #[test]
    fn butterworth_highpass_mirrors_lowpass() {
        let hp = Butterworth::new(&FilterConfig { kind: FilterKind::Highpass, order: 4, cutoff_hz: 10e3 }, "f").unwrap();
        assert!((db(hp.analog_response(10e3)) + 10.0 * 2f64.log10()).abs() < 1e-9);
        assert!((db(hp.analog_response(5e3)) + 10.0 * (1.0 + 2f64.powi(8)).log10()).abs() < 1e-9);
        let d = hp.digital(500e3, "f").unwrap();
        assert!((db(d.response(10e3)) + 3.0103).abs() < 0.01);
        assert!(db(d.response(250e3)).abs() < 1e-9);
    }

    #[test]
    fn adc_quantises_in_12_bit_steps_and_clips() {
        let adc = AdcConfig { enabled: true, bits: 12, full_scale: 2.0 };
        let step = adc.step();
        assert!((step - 4.0 / 4096.0).abs() < 1e-15);
        let mut x = vec![0.0, 0.4 * step, 0.6 * step, -1.6 * step, 1000.0, -1000.0, 1.23456];
        adc.quantise(&mut x);
        assert_eq!(x[0], 0.0);
        assert_eq!(x[1], 0.0);
        assert_eq!(x[2], step);
        assert_eq!(x[3], -2.0 * step);
        assert_eq!(x[4], 2047.0 * step);
        assert_eq!(x[5], -2048.0 * step);
        assert!((x[6] / step - (x[6] / step).round()).abs() < 1e-9 && (x[6] - 1.23456).abs() <= 0.5 * step);
        // Distinct levels of a fine ramp: exactly one per code within ±full scale.
        let mut ramp: Vec<f64> = (0..100_000).map(|i| -2.5 + 5.0 * i as f64 / 100_000.0).collect();
        adc.quantise(&mut ramp);
        ramp.dedup();
        assert_eq!(ramp.len(), 4096);
    }

    #[test]
    fn vectorised_quantiser_gives_the_scalar_codes_bit_for_bit() {
        let adc = AdcConfig { enabled: true, bits: 12, full_scale: 2.0 };
        let step = adc.step();
        // Exact half codes (rounded away from zero), their neighbours, both signs, clipping, odd lengths.
        let mut x: Vec<f64> = (-2100..2100)
            .flat_map(|k| {
                let half = (k as f64 + 0.5) * step;
                [half, f64::from_bits(half.to_bits() + 1), f64::from_bits(half.to_bits() - 1), k as f64 * step, -0.0]
            })
            .collect();
        x.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e-300]);
        let max_code = 2047.0;
        let expected: Vec<f64> = x.iter().map(|v| (v / step).round().clamp(-max_code - 1.0, max_code) * step + 0.0).collect();
        adc.quantise(&mut x);
        for (i, (a, b)) in x.iter().zip(&expected).enumerate() {
            assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()), "sample {i}: {a} against {b}");
        }
        // Code 0 is +0, never −0 (int16 storage has no negative zero to give back).
        assert!(x.iter().all(|v| v.to_bits() != (-0.0f64).to_bits()));
    }

    #[test]
    fn noise_rms_as_configured() {
        let thermal = NoiseConfig::Thermal { temperature_k: 290.0, noise_figure_db: 6.0, bandwidth_hz: 3e9, impedance_ohm: 50.0 };
        let expected = (1.380_649e-23 * 290.0 * 3e9 * 10f64.powf(0.6) * 50.0).sqrt();
        assert!((thermal.rms() - expected).abs() < 1e-18);
        assert!((NoiseConfig::SoundPressureLevel { level_db_spl: 40.0 }.rms() - 2e-3).abs() < 1e-15);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut x = vec![0.0; 200_000];
        add_noise(&mut x, 0.25, &mut rng);
        let rms = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        // Standard error of the RMS estimate ≈ rms/√(2N) = 0.04 %; allow 1 %.
        assert!((rms - 0.25).abs() / 0.25 < 0.01, "{rms}");
    }
}
