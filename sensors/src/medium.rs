//! The propagation medium: speed of sound and ISO 9613-1 atmospheric absorption for sonar, free space for
//! radar.

/// Speed of light in vacuum, m/s (exact, SI).
pub const SPEED_OF_LIGHT_M_S: f64 = 299_792_458.0;

/// Vacuum permittivity ε0 in F/m (CODATA 2018).
pub const VACUUM_PERMITTIVITY_F_PER_M: f64 = 8.854_187_812_8e-12;

/// Which kind of wave a path carries: selects the surface model (acoustic bands or radio Fresnel) and the
/// medium model (air absorption or free space).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WaveKind {
    /// Sound in air (sonar).
    Acoustic,
    /// Electromagnetic waves (radar).
    Radio,
}

/// A configuration value outside its valid range: `field` is the dotted path of the value.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ParameterError {
    /// Dotted path of the offending field, e.g. `medium.temperature_c`.
    pub field: String,
    /// What is wrong and what is expected.
    pub message: String,
}

impl ParameterError {
    /// An error for `field` with `message`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        ParameterError {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Air as the medium of sound (radio propagates in free space, unaffected by these values).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Medium {
    /// Air temperature in °C.
    pub temperature_c: f64,
    /// Relative humidity in percent (0–100).
    pub relative_humidity_percent: f64,
    /// Ambient atmospheric pressure in Pa.
    pub pressure_pa: f64,
    /// Apply ISO 9613-1 atmospheric absorption to sound (false: lossless air).
    pub air_absorption: bool,
}

impl Default for Medium {
    fn default() -> Self {
        Medium {
            temperature_c: 20.0,
            relative_humidity_percent: 50.0,
            pressure_pa: 101_325.0,
            air_absorption: true,
        }
    }
}

/// ISO 9613-1 reference pressure, Pa.
const REFERENCE_PRESSURE_PA: f64 = 101_325.0;
/// ISO 9613-1 reference temperature T0, K.
const REFERENCE_TEMPERATURE_K: f64 = 293.15;
/// Triple-point isotherm T01 of ISO 9613-1 eq. (B.3), K.
const TRIPLE_POINT_K: f64 = 273.16;

impl Medium {
    /// Checks every field; `prefix` is prepended to field names in errors (e.g. `"sensor.medium"`).
    pub fn validate(&self, prefix: &str) -> Result<(), ParameterError> {
        let field = |name: &str| echoslam_numerics::input::field_path(prefix, name);
        if !self.temperature_c.is_finite() || !(-100.0..=100.0).contains(&self.temperature_c) {
            return Err(ParameterError::new(
                field("temperature_c"),
                "must be within -100..=100 °C",
            ));
        }
        if !self.relative_humidity_percent.is_finite()
            || !(0.0..=100.0).contains(&self.relative_humidity_percent)
        {
            return Err(ParameterError::new(
                field("relative_humidity_percent"),
                "must be within 0..=100 %",
            ));
        }
        if !self.pressure_pa.is_finite() || self.pressure_pa <= 1_000.0 || self.pressure_pa > 1.0e6
        {
            return Err(ParameterError::new(
                field("pressure_pa"),
                "must be within 1 kPa..1 MPa",
            ));
        }
        Ok(())
    }

    /// Speed of sound in air, m/s: c = 331.3 · √(1 + T/273.15) with T in °C.
    pub fn speed_of_sound_m_s(&self) -> f64 {
        331.3 * (1.0 + self.temperature_c / 273.15).sqrt()
    }

    /// Propagation speed of `wave`, m/s (speed of sound or c0).
    pub fn speed_m_s(&self, wave: WaveKind) -> f64 {
        match wave {
            WaveKind::Acoustic => self.speed_of_sound_m_s(),
            WaveKind::Radio => SPEED_OF_LIGHT_M_S,
        }
    }

    /// The precomputed ISO 9613-1 absorption model of this air (use it in loops over frequency).
    pub fn air(&self) -> AirAbsorption {
        AirAbsorption::new(self)
    }

    /// ISO 9613-1 pure-tone atmospheric absorption coefficient in dB/m at `f_hz` (0 when disabled).
    pub fn absorption_db_per_m(&self, f_hz: f64) -> f64 {
        self.air().db_per_m(f_hz)
    }
}

/// ISO 9613-1 (1993) atmospheric absorption, with the relaxation frequencies precomputed (eq. 3–5 and
/// Annex B for the saturation vapour pressure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AirAbsorption {
    enabled: bool,
    /// Oxygen relaxation frequency frO, Hz (eq. 3).
    pub oxygen_relaxation_hz: f64,
    /// Nitrogen relaxation frequency frN, Hz (eq. 4).
    pub nitrogen_relaxation_hz: f64,
    classical: f64,
    oxygen: f64,
    nitrogen: f64,
}

impl AirAbsorption {
    /// Precomputes the model for `medium`.
    pub fn new(medium: &Medium) -> Self {
        let t_k = medium.temperature_c + 273.15;
        let pa_rel = medium.pressure_pa / REFERENCE_PRESSURE_PA;
        let t_rel = t_k / REFERENCE_TEMPERATURE_K;
        // Annex B, eq. (B.1)–(B.3): molar concentration of water vapour h in percent.
        let c = -6.8346 * (TRIPLE_POINT_K / t_k).powf(1.261) + 4.6151;
        let psat_rel = 10f64.powf(c);
        let h = medium.relative_humidity_percent * psat_rel / pa_rel;
        let fr_o = pa_rel * (24.0 + 4.04e4 * h * (0.02 + h) / (0.391 + h));
        let fr_n = pa_rel
            * t_rel.powf(-0.5)
            * (9.0 + 280.0 * h * (-4.170 * (t_rel.powf(-1.0 / 3.0) - 1.0)).exp());
        AirAbsorption {
            enabled: medium.air_absorption,
            oxygen_relaxation_hz: fr_o,
            nitrogen_relaxation_hz: fr_n,
            classical: 1.84e-11 / pa_rel * t_rel.sqrt(),
            oxygen: t_rel.powf(-2.5) * 0.01275 * (-2239.1 / t_k).exp(),
            nitrogen: t_rel.powf(-2.5) * 0.1068 * (-3352.0 / t_k).exp(),
        }
    }

    /// Absorption coefficient α in dB/m at `f_hz` (ISO 9613-1 eq. 5); 0 when absorption is disabled.
    #[inline]
    pub fn db_per_m(&self, f_hz: f64) -> f64 {
        if !self.enabled {
            return 0.0;
        }
        let f2 = f_hz * f_hz;
        let (fo, fn_) = (self.oxygen_relaxation_hz, self.nitrogen_relaxation_hz);
        8.686
            * f2
            * (self.classical + self.oxygen / (fo + f2 / fo) + self.nitrogen / (fn_ + f2 / fn_))
    }

    /// Pressure amplitude factor after `distance_m` of air at `f_hz`: 10^(−α·d/20).
    #[inline]
    pub fn amplitude_factor(&self, f_hz: f64, distance_m: f64) -> f64 {
        if !self.enabled {
            return 1.0;
        }
        (-self.db_per_m(f_hz) * distance_m * (std::f64::consts::LN_10 / 20.0)).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_9613_reference_values_within_two_percent() {
        let air = Medium::default();
        for (f_hz, expected_db_per_m) in [(20e3, 0.52), (40e3, 1.32), (100e3, 3.28), (150e3, 5.39)]
        {
            let a = air.absorption_db_per_m(f_hz);
            assert!(
                (a - expected_db_per_m).abs() <= 0.02 * expected_db_per_m,
                "{f_hz} Hz: {a} dB/m, expected {expected_db_per_m}"
            );
        }
        // Dry air at low frequency absorbs far less; the model must depend on humidity.
        let dry = Medium {
            relative_humidity_percent: 0.0,
            ..Medium::default()
        };
        assert!(dry.absorption_db_per_m(20e3) < 0.5 * air.absorption_db_per_m(20e3));
        let off = Medium {
            air_absorption: false,
            ..Medium::default()
        };
        assert_eq!(off.absorption_db_per_m(40e3), 0.0);
    }

    #[test]
    fn speed_of_sound_follows_the_temperature_formula() {
        let m = Medium {
            temperature_c: 0.0,
            ..Medium::default()
        };
        assert!((m.speed_of_sound_m_s() - 331.3).abs() < 1e-12);
        let m = Medium::default();
        assert!((m.speed_of_sound_m_s() - 331.3 * (1.0f64 + 20.0 / 273.15).sqrt()).abs() < 1e-12);
        assert!((m.speed_of_sound_m_s() - 343.2).abs() < 0.1);
        assert_eq!(m.speed_m_s(WaveKind::Radio), SPEED_OF_LIGHT_M_S);
    }

    #[test]
    fn validation_names_the_field() {
        let m = Medium {
            relative_humidity_percent: 120.0,
            ..Medium::default()
        };
        let e = m.validate("sonar.medium").unwrap_err();
        assert_eq!(e.field, "sonar.medium.relative_humidity_percent");
        assert!(Medium::default().validate("").is_ok());
        let parsed: Medium = toml::from_str("temperature_c = 25.0").expect("valid toml");
        assert_eq!(parsed.relative_humidity_percent, 50.0);
        assert!(toml::from_str::<Medium>("temp = 25.0").is_err());
    }
}
