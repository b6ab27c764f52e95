//! A parametric bat-like pinna: the receiver half of the Echolocation Related Transfer Function.
//!
//! BatSLAM (eq. 1–6) writes the echo filter of each ear as H_e = H_em · H_a · H_refl · H_h, and the ERTF as
//! H_ERTF(f, θ) = H_em(f, θ) · H_h(f, θ): the emitter pattern times the pinna pattern. The engine forms that
//! product per path (emitter gain at the departure direction × pinna gain at the arrival direction). This
//! module gives a smooth parametric H_h standing in for the micro-CT pinnae of the paper:
//!
//! * a main lobe around the ear's axis (+x of the receiver frame) whose −3 dB width narrows with frequency,
//!   `width(f) = reference_beamwidth_deg · (reference_hz / f)^narrowing_exponent` (an aperture's width
//!   ∝ λ for exponent 1), von Mises–Fisher shaped, exp(κ (cos θ − 1)), on a floor `floor_db` below the
//!   peak, normalised at every frequency so that the sphere mean of the power gain is 1;
//! * spectral notches whose centre frequency moves linearly with elevation in the ear frame,
//!   `f_n(el) = notch_hz + notch_slope_hz_per_deg · el`, as the elevation-dependent notches of bat pinnae;
//!   each notch is a Gaussian dip in frequency of depth `depth_db` and standard deviation `width_hz`.
//!
//! Each ear's orientation is the rotation of its receiver pose (the presets turn the ears ±40° in
//! azimuth, as BatSLAM's pinnae point in opposite directions); interaural intensity differences follow
//! from the two differently oriented lobes and the ears' positions give the interaural time differences.
//! The gain is real (zero phase): the pinna's own group delay is not modelled. Synthesis interpolates each
//! path's response between band centres (cubic), so a notch of standard deviation `width_hz` needs a
//! band spacing of about 0.7 × `width_hz` for −45 dB of the echo energy: the pinna is what sets the sonar
//! preset's band count (BENCHMARKS.md, "Coarser models").

use crate::config::ConfigError;
use echoslam_numerics::exp::exp_batch;
use rustfft::num_complex::Complex64;

/// One elevation-dependent spectral notch.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NotchConfig {
    /// Notch centre frequency at 0° elevation (ear frame), Hz.
    pub notch_hz: f64,
    /// Change of the notch frequency per degree of elevation, Hz/deg (positive: rises with elevation).
    pub notch_slope_hz_per_deg: f64,
    /// Depth of the notch at its centre, dB (≥ 0).
    pub depth_db: f64,
    /// Standard deviation of the Gaussian notch shape in frequency, Hz.
    pub width_hz: f64,
}

impl NotchConfig {
    /// Centre of the notch for elevation `elevation_deg` (ear frame), Hz.
    pub fn centre_hz(&self, elevation_deg: f64) -> f64 {
        self.notch_hz + self.notch_slope_hz_per_deg * elevation_deg
    }
}

impl Default for NotchConfig {
    fn default() -> Self {
        NotchConfig { notch_hz: 45e3, notch_slope_hz_per_deg: 400.0, depth_db: 15.0, width_hz: 4e3 }
    }
}

/// Parameters of the parametric pinna (see the module documentation).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PinnaConfig {
    /// Full −3 dB width of the main lobe at `reference_hz`, degrees.
    pub reference_beamwidth_deg: f64,
    /// Frequency at which the main lobe has `reference_beamwidth_deg`, Hz.
    pub reference_hz: f64,
    /// Exponent of the narrowing law width ∝ (reference_hz / f)^exponent (0: constant width).
    pub narrowing_exponent: f64,
    /// Narrowest and widest allowed −3 dB width, degrees (the law is clamped to this range).
    pub beamwidth_limits_deg: [f64; 2],
    /// Level of the uniform side/back floor below the lobe peak, dB (negative).
    pub floor_db: f64,
    /// Elevation-dependent spectral notches.
    pub notches: Vec<NotchConfig>,
}

impl Default for PinnaConfig {
    fn default() -> Self {
        PinnaConfig {
            reference_beamwidth_deg: 60.0,
            reference_hz: 40e3,
            narrowing_exponent: 1.0,
            beamwidth_limits_deg: [15.0, 180.0],
            floor_db: -25.0,
            notches: vec![
                NotchConfig::default(),
                NotchConfig { notch_hz: 75e3, notch_slope_hz_per_deg: 500.0, depth_db: 12.0, width_hz: 5e3 },
            ],
        }
    }
}

impl PinnaConfig {
    /// Checks the parameters; `field` is the config path used in messages.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        let check = |name: &str, ok: bool, v: String| -> Result<(), ConfigError> {
            if ok {
                Ok(())
            } else {
                Err(ConfigError::new(format!("{field}.{name}"), v))
            }
        };
        let b = self.reference_beamwidth_deg;
        check("reference_beamwidth_deg", b.is_finite() && b > 0.0 && b <= 360.0, format!("must be in (0, 360], got {b}"))?;
        check("reference_hz", self.reference_hz.is_finite() && self.reference_hz > 0.0, format!("must be > 0, got {}", self.reference_hz))?;
        check(
            "narrowing_exponent",
            self.narrowing_exponent.is_finite() && self.narrowing_exponent >= 0.0,
            format!("must be finite and ≥ 0, got {}", self.narrowing_exponent),
        )?;
        let [lo, hi] = self.beamwidth_limits_deg;
        check(
            "beamwidth_limits_deg",
            lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 360.0,
            format!("must be 0 < min ≤ max ≤ 360, got [{lo}, {hi}]"),
        )?;
        check(
            "floor_db",
            self.floor_db.is_finite() && self.floor_db < -3.1,
            format!("must be finite and below −3.1 dB, got {}", self.floor_db),
        )?;
        for (i, n) in self.notches.iter().enumerate() {
            let p = format!("notches[{i}]");
            check(&format!("{p}.notch_hz"), n.notch_hz.is_finite() && n.notch_hz > 0.0, format!("must be > 0, got {}", n.notch_hz))?;
            check(
                &format!("{p}.notch_slope_hz_per_deg"),
                n.notch_slope_hz_per_deg.is_finite(),
                format!("must be finite, got {}", n.notch_slope_hz_per_deg),
            )?;
            check(&format!("{p}.depth_db"), n.depth_db.is_finite() && n.depth_db >= 0.0, format!("must be ≥ 0, got {}", n.depth_db))?;
            check(&format!("{p}.width_hz"), n.width_hz.is_finite() && n.width_hz > 0.0, format!("must be > 0, got {}", n.width_hz))?;
        }
        Ok(())
    }
}

/// A built pinna pattern.
#[derive(Clone, Debug)]
pub struct Pinna {
    config: PinnaConfig,
    floor: f64,
    /// 1 − 10^(−depth/20) per notch.
    dips: Vec<f64>,
}

impl Pinna {
    /// Builds the pinna; `field` is the config path used in messages.
    pub fn new(config: &PinnaConfig, field: &str) -> Result<Pinna, ConfigError> {
        config.validate(field)?;
        let dips = config.notches.iter().map(|n| 1.0 - 10f64.powf(-n.depth_db / 20.0)).collect();
        Ok(Pinna { config: config.clone(), floor: 10f64.powf(config.floor_db / 10.0), dips })
    }

    /// Full −3 dB width of the main lobe at `f_hz`, degrees.
    pub fn beamwidth_deg(&self, f_hz: f64) -> f64 {
        let c = &self.config;
        let w = c.reference_beamwidth_deg * (c.reference_hz / f_hz.abs().max(1e-9)).powf(c.narrowing_exponent);
        w.clamp(c.beamwidth_limits_deg[0], c.beamwidth_limits_deg[1])
    }

    /// Centre frequencies of the notches for elevation `elevation_deg` (ear frame), Hz.
    pub fn notch_frequencies_hz(&self, elevation_deg: f64) -> Vec<f64> {
        self.config.notches.iter().map(|n| n.centre_hz(elevation_deg)).collect()
    }

    /// Lobe parameters (κ, peak power gain) at `f_hz`: the lobe s = exp(κ(cosθ − 1)) on the floor b,
    /// P = peak·((1 − b)s + b), with −3 dB at θ = width/2 (s(h) = (0.5 − b)/(1 − b)) and sphere mean 1
    /// (mean of s = (1 − e^{−2κ})/(2κ)).
    pub(crate) fn lobe_parameters(&self, f_hz: f64) -> (f64, f64) {
        let b = self.floor;
        let h = 0.5 * self.beamwidth_deg(f_hz).to_radians();
        let one_minus_cos_h = (1.0 - h.cos()).max(1e-12);
        let kappa = -((0.5 - b) / (1.0 - b)).ln() / one_minus_cos_h;
        let mean_lobe = -(-2.0 * kappa).exp_m1() / (2.0 * kappa);
        (kappa, 1.0 / ((1.0 - b) * mean_lobe + b))
    }

    /// Main-lobe power gain (sphere mean 1) for a unit direction `d` in the ear frame.
    pub fn lobe_power(&self, d: [f64; 3], f_hz: f64) -> f64 {
        let (kappa, peak) = self.lobe_parameters(f_hz);
        self.lobe_power_with(d[0], kappa, peak)
    }

    /// [`Pinna::lobe_power`] at cos θ = `cos_theta` with the lobe parameters (κ, peak).
    pub(crate) fn lobe_power_at(&self, cos_theta: f64, kappa: f64, peak: f64) -> f64 {
        self.lobe_power_with(cos_theta, kappa, peak)
    }

    #[inline]
    fn lobe_power_with(&self, cos_theta: f64, kappa: f64, peak: f64) -> f64 {
        self.lobe_power_of((kappa * (cos_theta.clamp(-1.0, 1.0) - 1.0)).exp(), peak)
    }

    /// Lobe power from the lobe's value s = exp(κ(cos θ − 1)): peak·((1 − b)s + b).
    #[inline]
    fn lobe_power_of(&self, s: f64, peak: f64) -> f64 {
        let b = self.floor;
        peak * ((1.0 - b) * s + b)
    }

    /// Real amplitude gain towards the unit direction `d` (ear frame) at `f_hz`: √(lobe power) × notches.
    pub fn amplitude(&self, d: [f64; 3], f_hz: f64) -> f64 {
        let (kappa, peak) = self.lobe_parameters(f_hz);
        self.amplitude_with(d, f_hz, kappa, peak, d[2].clamp(-1.0, 1.0).asin().to_degrees())
    }

    /// [`Pinna::amplitude_with`] at every frequency of `f_hz` with its lobe parameters `params` (κ, peak)
    /// into `out` as real gains (the pinna has no phase; the shortest sets the count). The exponentials
    /// of a block of frequencies are taken at once ([`exp_batch`], within 1 ulp of the library's), so the
    /// values may differ from [`Pinna::amplitude_with`]'s in the last bits.
    pub(crate) fn amplitudes_with(&self, d: [f64; 3], f_hz: &[f64], params: &[(f64, f64)], elevation_deg: f64, out: &mut [Complex64]) {
        const BLOCK: usize = 32;
        let cos_theta_minus_one = d[0].clamp(-1.0, 1.0) - 1.0;
        let n = f_hz.len().min(params.len()).min(out.len());
        let (f_hz, params, out) = (&f_hz[..n], &params[..n], &mut out[..n]);
        let mut arg = [0.0; BLOCK];
        let mut e = [0.0; BLOCK];
        let mut us = [0.0; BLOCK];
        for ((f_hz, params), out) in f_hz.chunks(BLOCK).zip(params.chunks(BLOCK)).zip(out.chunks_mut(BLOCK)) {
            let m = out.len();
            for (a, (kappa, _)) in arg.iter_mut().zip(params) {
                *a = kappa * cos_theta_minus_one;
            }
            exp_batch(&arg[..m], &mut e[..m]);
            for ((o, &s), &(_, peak)) in out.iter_mut().zip(&e).zip(params) {
                *o = Complex64::new(self.lobe_power_of(s, peak).sqrt(), 0.0);
            }
            for (notch, dip) in self.config.notches.iter().zip(&self.dips) {
                let centre = notch.centre_hz(elevation_deg);
                for ((a, u), f) in arg.iter_mut().zip(&mut us).zip(f_hz) {
                    *u = (f - centre) / notch.width_hz;
                    *a = -0.5 * *u * *u;
                }
                exp_batch(&arg[..m], &mut e[..m]);
                for ((o, g), u) in out.iter_mut().zip(&e).zip(&us) {
                    // Beyond 8 σ the dip is below 1e−14.
                    if u.abs() < 8.0 {
                        o.re *= 1.0 - dip * g;
                    }
                }
            }
        }
    }

    /// [`Pinna::amplitude`] with the frequency's lobe parameters and the direction's elevation given.
    #[inline]
    pub(crate) fn amplitude_with(&self, d: [f64; 3], f_hz: f64, kappa: f64, peak: f64, elevation_deg: f64) -> f64 {
        let mut a = self.lobe_power_with(d[0], kappa, peak).sqrt();
        for (n, dip) in self.config.notches.iter().zip(&self.dips) {
            let centre = n.centre_hz(elevation_deg);
            let u = (f_hz - centre) / n.width_hz;
            // Beyond 8 σ the dip is below 1e−14.
            if u.abs() < 8.0 {
                a *= 1.0 - dip * (-0.5 * u * u).exp();
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pattern::sphere_mean;

    fn dir(az_deg: f64, el_deg: f64) -> [f64; 3] {
        let (a, e) = (az_deg.to_radians(), el_deg.to_radians());
        [e.cos() * a.cos(), e.cos() * a.sin(), e.sin()]
    }

    #[test]
    fn batched_amplitudes_agree_with_one_frequency_at_a_time() {
        let p = Pinna::new(&PinnaConfig::default(), "ear").unwrap();
        // 100 frequencies: several blocks, a partial last one, both notches and their 8 σ edges.
        let f_hz: Vec<f64> = (0..100).map(|i| 15e3 + 900.0 * i as f64).collect();
        let params: Vec<(f64, f64)> = f_hz.iter().map(|&f| p.lobe_parameters(f)).collect();
        let mut out = vec![Complex64::new(0.0, 0.0); f_hz.len()];
        for (az, el) in [(0.0, 0.0), (12.0, 3.0), (-35.0, 20.0), (80.0, -40.0), (175.0, 10.0)] {
            let d = dir(az, el);
            let elevation = d[2].clamp(-1.0, 1.0).asin().to_degrees();
            p.amplitudes_with(d, &f_hz, &params, elevation, &mut out);
            for ((&f, &(kappa, peak)), a) in f_hz.iter().zip(&params).zip(&out) {
                assert_eq!(a.im, 0.0);
                let (a, one) = (a.re, p.amplitude_with(d, f, kappa, peak, elevation));
                // exp within 1 ulp, carried through the square root and the notch factors (1 − dip·g).
                assert!((a - one).abs() <= 2e-15 * one.abs(), "({az}, {el}) at {f} Hz: {a} against {one}");
            }
        }
    }

    #[test]
    fn lobe_is_normalised_and_narrows_with_frequency() {
        let p = Pinna::new(&PinnaConfig::default(), "ear").unwrap();
        let mut last_width = f64::INFINITY;
        for f in [20e3, 40e3, 70e3, 100e3] {
            let mean = sphere_mean(360, |d| p.lobe_power(d, f));
            assert!((10.0 * mean.log10()).abs() < 0.05, "f = {f}: sphere mean {mean}");
            let w = p.beamwidth_deg(f);
            let peak = p.lobe_power([1.0, 0.0, 0.0], f);
            let at_half = p.lobe_power(dir(0.5 * w, 0.0), f);
            assert!((10.0 * (at_half / peak).log10() + 3.0103).abs() < 1e-6, "f = {f}: −3 dB point");
            assert!(w < last_width);
            last_width = w;
        }
        assert!((p.beamwidth_deg(80e3) - 30.0).abs() < 1e-9);
    }

    #[test]
    fn notch_frequency_moves_with_elevation() {
        let cfg = PinnaConfig {
            notches: vec![NotchConfig { notch_hz: 50e3, notch_slope_hz_per_deg: 400.0, depth_db: 20.0, width_hz: 3e3 }],
            narrowing_exponent: 0.0,
            ..PinnaConfig::default()
        };
        let p = Pinna::new(&cfg, "ear").unwrap();
        for el in [-20.0, 0.0, 15.0] {
            let d = dir(10.0, el);
            let f_min = (0..80_000)
                .map(|i| 20e3 + i as f64)
                .min_by(|a, b| p.amplitude(d, *a).total_cmp(&p.amplitude(d, *b)))
                .unwrap();
            let expected = 50e3 + 400.0 * el;
            assert!((f_min - expected).abs() <= 1.0, "el {el}: notch at {f_min} Hz, expected {expected}");
            let depth = 20.0 * (p.amplitude(d, expected) / p.amplitude(d, expected + 30e3)).log10();
            assert!((depth + 20.0).abs() < 0.1, "depth {depth} dB");
        }
    }

    #[test]
    fn bad_pinna_names_the_field() {
        let mut cfg = PinnaConfig::default();
        cfg.notches[1].width_hz = 0.0;
        let e = cfg.validate("sonar.receivers[0].pattern").unwrap_err().to_string();
        assert!(e.starts_with("sonar.receivers[0].pattern.notches[1].width_hz"), "{e}");
    }
}
