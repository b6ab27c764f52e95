//! Surface materials: acoustic absorption and scattering per ultrasonic band, radio permittivity and
//! conductivity, and the built-in library every world starts from.
//!
//! # Sources and assumptions
//! - Radio: ITU-R P.2040-1 (2015), Table 3, models ε' = a·f^b and σ = c·f^d with f in GHz. The library
//!   evaluates them at [`RADIO_REFERENCE_FREQUENCY_HZ`] (7 GHz, the middle of the 3–10 GHz UWB band);
//!   [`radio_at_frequency`] evaluates them at any frequency. Metal is the table's "perfect" conductor
//!   (σ = 10⁷ S/m). Floorboard's table range starts at 50 GHz, so its values here are an extrapolation.
//!   Vinyl, plastic, fabric and carpet are not in the table: ε' from typical polymer / textile data and
//!   σ = ω ε0 ε' tan δ with the loss tangent stated on each entry.
//! - Acoustic: published absorption tables (ISO 354 style) stop at 4–8 kHz. Above, hard non-porous
//!   surfaces lose energy mainly in the viscous-thermal boundary layer, which grows roughly as √f, so
//!   their α stays at 0.01–0.08; porous absorbers (mineral-fibre ceiling tiles, fabric, carpet) tend to
//!   α ≈ 0.6–0.95. Scattering follows the Rayleigh roughness criterion: the diffuse share grows as the
//!   wavelength (17 mm at 20 kHz, 2 mm at 160 kHz) shrinks towards the surface roughness, so rough
//!   masonry scatters strongly and glass or metal hardly at all. The numbers are engineering estimates
//!   chosen to be monotone and plausible, not measurements; override them per world when you have data.

/// Band centres (Hz) of every built-in acoustic table: 20–160 kHz, covering the 100→20 kHz BatSLAM chirp
/// and its harmonics up to the 150 kHz anti-alias corner.
pub const STANDARD_BAND_CENTRES_HZ: [f64; 8] =
    [20e3, 30e3, 40e3, 60e3, 80e3, 100e3, 125e3, 160e3];

/// Frequency (Hz) at which the library's radio properties are evaluated (middle of 3–10 GHz).
pub const RADIO_REFERENCE_FREQUENCY_HZ: f64 = 7e9;

/// Vacuum permittivity ε0 in F/m.
const VACUUM_PERMITTIVITY_F_PER_M: f64 = 8.854_187_812_8e-12;

/// Acoustic surface properties per frequency band (energy coefficients, 0..=1).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AcousticProperties {
    /// Band centre frequencies in Hz, strictly increasing (covering 20–160 kHz for bat sonar).
    pub band_centres_hz: Vec<f64>,
    /// Energy absorption coefficient α per band (reflected energy is 1 − α).
    pub absorption: Vec<f64>,
    /// Scattering coefficient s per band: share of reflected energy sent diffusely instead of specularly.
    pub scattering: Vec<f64>,
}

impl AcousticProperties {
    /// Absorption at `frequency_hz`, linearly interpolated between band centres (clamped at the ends).
    pub fn absorption_at(&self, frequency_hz: f64) -> f64 {
        interpolate(&self.band_centres_hz, &self.absorption, frequency_hz)
    }

    /// Scattering at `frequency_hz`, linearly interpolated between band centres (clamped at the ends).
    pub fn scattering_at(&self, frequency_hz: f64) -> f64 {
        interpolate(&self.band_centres_hz, &self.scattering, frequency_hz)
    }
}

/// Piecewise-linear interpolation of `values` over increasing `centres`, clamped outside.
fn interpolate(centres: &[f64], values: &[f64], x: f64) -> f64 {
    let n = centres.len().min(values.len());
    if n == 0 {
        return 0.0;
    }
    if x <= centres[0] {
        return values[0];
    }
    for i in 1..n {
        if x <= centres[i] {
            let t = (x - centres[i - 1]) / (centres[i] - centres[i - 1]);
            return values[i - 1] + t * (values[i] - values[i - 1]);
        }
    }
    values[n - 1]
}

/// Radio properties of a material (ITU-R P.2040 style: ε' and σ, so Fresnel coefficients can be computed).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RadioProperties {
    /// Real relative permittivity ε'.
    pub relative_permittivity: f64,
    /// Conductivity σ in S/m (complex permittivity ε = ε' − j σ/(ω ε0)). Metals: use ≥ 1e6 ("perfect").
    pub conductivity_s_per_m: f64,
    /// RMS surface roughness in metres (diffuse share for radio), 0 for smooth.
    pub roughness_m: f64,
}

impl RadioProperties {
    /// ITU-R P.2040-1 eq. (28)–(29): ε' = a·f^b, σ = c·f^d with f in GHz.
    pub fn itu_p2040(a: f64, b: f64, c: f64, d: f64, frequency_hz: f64, roughness_m: f64) -> Self {
        let f_ghz = frequency_hz / 1e9;
        RadioProperties {
            relative_permittivity: a * f_ghz.powf(b),
            conductivity_s_per_m: c * f_ghz.powf(d),
            roughness_m,
        }
    }

    /// Properties from ε' and a loss tangent tan δ at `frequency_hz`: σ = ω ε0 ε' tan δ.
    pub fn from_loss_tangent(
        relative_permittivity: f64,
        loss_tangent: f64,
        frequency_hz: f64,
        roughness_m: f64,
    ) -> Self {
        let omega = 2.0 * std::f64::consts::PI * frequency_hz;
        RadioProperties {
            relative_permittivity,
            conductivity_s_per_m: omega * VACUUM_PERMITTIVITY_F_PER_M * relative_permittivity * loss_tangent,
            roughness_m,
        }
    }
}

/// One material of the world's material table.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// Name, unique within a world (built-in names are reserved).
    pub name: String,
    /// Ultrasonic behaviour (sonar).
    pub acoustic: AcousticProperties,
    /// Microwave behaviour (UWB radar).
    pub radio: RadioProperties,
}

/// How the radio part of a library entry is computed.
#[derive(Clone, Copy)]
enum RadioModel {
    /// ITU-R P.2040-1 Table 3 coefficients (a, b, c, d) and RMS roughness in metres.
    Itu { a: f64, b: f64, c: f64, d: f64, roughness_m: f64 },
    /// ε', loss tangent and roughness in metres, for materials outside the ITU table.
    LossTangent { permittivity: f64, loss_tangent: f64, roughness_m: f64 },
}

/// One built-in material: name, α and s on [`STANDARD_BAND_CENTRES_HZ`], radio model.
struct LibraryEntry {
    name: &'static str,
    absorption: [f64; 8],
    scattering: [f64; 8],
    radio: RadioModel,
}

/// The built-in library, in the order that fixes every world's first material ids.
const LIBRARY: &[LibraryEntry] = &[
    // Cast or painted concrete: hard, slightly rough (≈0.3 mm grain).
    LibraryEntry {
        name: "concrete",
        absorption: [0.02, 0.02, 0.03, 0.03, 0.04, 0.04, 0.05, 0.05],
        scattering: [0.10, 0.12, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40],
        radio: RadioModel::Itu { a: 5.24, b: 0.0, c: 0.0462, d: 0.7822, roughness_m: 1e-3 },
    },
    // Unpainted brick: rough faces and mortar joints scatter strongly at ultrasound.
    LibraryEntry {
        name: "brick",
        absorption: [0.04, 0.04, 0.05, 0.05, 0.06, 0.06, 0.07, 0.08],
        scattering: [0.25, 0.30, 0.35, 0.45, 0.50, 0.55, 0.60, 0.65],
        radio: RadioModel::Itu { a: 3.91, b: 0.0, c: 0.0238, d: 0.16, roughness_m: 2e-3 },
    },
    // Painted plasterboard (drywall) partitions.
    LibraryEntry {
        name: "plasterboard",
        absorption: [0.05, 0.05, 0.05, 0.06, 0.06, 0.07, 0.07, 0.08],
        scattering: [0.05, 0.05, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16],
        radio: RadioModel::Itu { a: 2.73, b: 0.0, c: 0.0085, d: 0.9395, roughness_m: 2e-4 },
    },
    // Varnished wood and chipboard furniture.
    LibraryEntry {
        name: "wood",
        absorption: [0.06, 0.06, 0.07, 0.07, 0.08, 0.08, 0.09, 0.10],
        scattering: [0.05, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18],
        radio: RadioModel::Itu { a: 1.99, b: 0.0, c: 0.0047, d: 1.0718, roughness_m: 3e-4 },
    },
    // Float glass: optically smooth, nearly lossless acoustically.
    LibraryEntry {
        name: "glass",
        absorption: [0.02, 0.02, 0.02, 0.02, 0.02, 0.03, 0.03, 0.03],
        scattering: [0.01, 0.01, 0.01, 0.02, 0.02, 0.02, 0.03, 0.03],
        radio: RadioModel::Itu { a: 6.31, b: 0.0, c: 0.0036, d: 1.3394, roughness_m: 0.0 },
    },
    // Sheet steel or aluminium (cabinets, machines, shelving): ITU "metal", σ = 1e7 S/m.
    LibraryEntry {
        name: "metal",
        absorption: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01],
        scattering: [0.02, 0.02, 0.03, 0.03, 0.04, 0.05, 0.05, 0.06],
        radio: RadioModel::Itu { a: 1.0, b: 0.0, c: 1e7, d: 0.0, roughness_m: 5e-5 },
    },
    // Wooden floorboards (ITU "floorboard", extrapolated below its 50 GHz range).
    LibraryEntry {
        name: "floorboard",
        absorption: [0.07, 0.07, 0.08, 0.08, 0.09, 0.10, 0.10, 0.11],
        scattering: [0.08, 0.10, 0.12, 0.15, 0.18, 0.20, 0.22, 0.25],
        radio: RadioModel::Itu { a: 3.66, b: 0.0, c: 0.0044, d: 1.3515, roughness_m: 2e-4 },
    },
    // Vinyl (PVC) floor covering on screed: ε' ≈ 3.0, tan δ ≈ 0.015.
    LibraryEntry {
        name: "vinyl",
        absorption: [0.03, 0.03, 0.04, 0.04, 0.05, 0.05, 0.06, 0.06],
        scattering: [0.03, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09],
        radio: RadioModel::LossTangent { permittivity: 3.0, loss_tangent: 0.015, roughness_m: 1e-4 },
    },
    // Mineral-fibre suspended ceiling tiles: porous, strongly absorbing (ITU "ceiling board").
    LibraryEntry {
        name: "ceiling_board",
        absorption: [0.70, 0.75, 0.80, 0.85, 0.88, 0.90, 0.92, 0.93],
        scattering: [0.30, 0.35, 0.40, 0.45, 0.50, 0.55, 0.60, 0.60],
        radio: RadioModel::Itu { a: 1.48, b: 0.0, c: 0.0011, d: 1.075, roughness_m: 1e-3 },
    },
    // Upholstery, cushions, curtains: open porous textile over foam, ε' ≈ 1.3, tan δ ≈ 0.01.
    LibraryEntry {
        name: "fabric",
        absorption: [0.60, 0.70, 0.75, 0.80, 0.85, 0.88, 0.90, 0.92],
        scattering: [0.40, 0.45, 0.50, 0.55, 0.60, 0.60, 0.65, 0.65],
        radio: RadioModel::LossTangent { permittivity: 1.3, loss_tangent: 0.01, roughness_m: 2e-3 },
    },
    // Hard plastics (ABS, PVC housings, bins): ε' ≈ 2.8, tan δ ≈ 0.01.
    LibraryEntry {
        name: "plastic",
        absorption: [0.02, 0.02, 0.03, 0.03, 0.03, 0.04, 0.04, 0.05],
        scattering: [0.03, 0.03, 0.04, 0.05, 0.05, 0.06, 0.07, 0.08],
        radio: RadioModel::LossTangent { permittivity: 2.8, loss_tangent: 0.01, roughness_m: 5e-5 },
    },
    // Short-pile carpet tiles on screed: porous pile, ε' ≈ 2.0, tan δ ≈ 0.02.
    LibraryEntry {
        name: "carpet",
        absorption: [0.45, 0.55, 0.60, 0.70, 0.75, 0.80, 0.85, 0.88],
        scattering: [0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55],
        radio: RadioModel::LossTangent { permittivity: 2.0, loss_tangent: 0.02, roughness_m: 2e-3 },
    },
];

/// Other spellings accepted by [`Material::library`].
const ALIASES: &[(&str, &str)] = &[
    ("drywall", "plasterboard"),
    ("gypsum", "plasterboard"),
    ("plaster", "plasterboard"),
    ("steel", "metal"),
    ("aluminium", "metal"),
    ("aluminum", "metal"),
    ("ceiling_tile", "ceiling_board"),
    ("cushion", "fabric"),
];

/// Names of the built-in materials in library order (material id i of every world is entry i).
pub const LIBRARY_NAMES: [&str; 12] = [
    "concrete",
    "brick",
    "plasterboard",
    "wood",
    "glass",
    "metal",
    "floorboard",
    "vinyl",
    "ceiling_board",
    "fabric",
    "plastic",
    "carpet",
];

fn find_entry(name: &str) -> Option<&'static LibraryEntry> {
    let canonical = ALIASES.iter().find(|(alias, _)| *alias == name).map_or(name, |(_, c)| *c);
    LIBRARY.iter().find(|e| e.name == canonical)
}

impl LibraryEntry {
    fn radio_at(&self, frequency_hz: f64) -> RadioProperties {
        match self.radio {
            RadioModel::Itu { a, b, c, d, roughness_m } => {
                RadioProperties::itu_p2040(a, b, c, d, frequency_hz, roughness_m)
            }
            RadioModel::LossTangent { permittivity, loss_tangent, roughness_m } => {
                RadioProperties::from_loss_tangent(permittivity, loss_tangent, frequency_hz, roughness_m)
            }
        }
    }

    fn material(&self) -> Material {
        Material {
            name: self.name.to_string(),
            acoustic: AcousticProperties {
                band_centres_hz: STANDARD_BAND_CENTRES_HZ.to_vec(),
                absorption: self.absorption.to_vec(),
                scattering: self.scattering.to_vec(),
            },
            radio: self.radio_at(RADIO_REFERENCE_FREQUENCY_HZ),
        }
    }
}

impl Material {
    /// The built-in material `name` (or an alias such as `drywall`, `steel`), radio values at 7 GHz.
    pub fn library(name: &str) -> Option<Material> {
        find_entry(name).map(LibraryEntry::material)
    }

    /// Names of all built-in materials, in library order.
    pub fn library_names() -> &'static [&'static str] {
        &LIBRARY_NAMES
    }

    /// The whole built-in library, in library order.
    pub fn library_all() -> Vec<Material> {
        LIBRARY.iter().map(LibraryEntry::material).collect()
    }
}

/// Radio properties of built-in material `name` at `frequency_hz` (ITU-R P.2040-1 models), or `None`
/// for an unknown name.
pub fn radio_at_frequency(name: &str, frequency_hz: f64) -> Option<RadioProperties> {
    find_entry(name).map(|e| e.radio_at(frequency_hz))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library_names_match_entries_in_order() {
        assert_eq!(LIBRARY.len(), LIBRARY_NAMES.len());
        for (entry, name) in LIBRARY.iter().zip(LIBRARY_NAMES) {
            assert_eq!(entry.name, name);
        }
    }

    #[test]
    fn coefficients_are_energy_fractions_on_the_standard_bands() {
        for m in Material::library_all() {
            assert_eq!(m.acoustic.band_centres_hz.len(), 8, "{}", m.name);
            for (&a, &s) in m.acoustic.absorption.iter().zip(&m.acoustic.scattering) {
                assert!((0.0..=1.0).contains(&a) && (0.0..=1.0).contains(&s), "{}", m.name);
            }
            assert!(m.radio.relative_permittivity >= 1.0, "{}", m.name);
            assert!(m.radio.conductivity_s_per_m > 0.0, "{}", m.name);
        }
        assert_eq!(STANDARD_BAND_CENTRES_HZ[0], 20e3);
        assert_eq!(STANDARD_BAND_CENTRES_HZ[7], 160e3);
    }

    #[test]
    fn itu_values_at_reference_frequency() {
        // ITU-R P.2040-1 Table 3, concrete: σ = 0.0462·7^0.7822 = 0.2117 S/m at 7 GHz.
        let concrete = Material::library("concrete").expect("built in");
        assert_eq!(concrete.radio.relative_permittivity, 5.24);
        assert!((concrete.radio.conductivity_s_per_m - 0.2117).abs() < 5e-4);
        let glass = radio_at_frequency("glass", 3e9).expect("built in");
        assert!((glass.conductivity_s_per_m - 0.0036 * 3f64.powf(1.3394)).abs() < 1e-12);
        assert!(Material::library("metal").expect("built in").radio.conductivity_s_per_m >= 1e7);
    }

    #[test]
    fn loss_tangent_conversion() {
        // σ = ω ε0 ε' tan δ: 2π·7e9·8.854e-12·3·0.015 = 0.01752 S/m.
        let vinyl = Material::library("vinyl").expect("built in");
        assert!((vinyl.radio.conductivity_s_per_m - 0.017_52).abs() < 1e-4);
    }

    #[test]
    fn aliases_and_unknown_names() {
        assert_eq!(Material::library("drywall").expect("alias").name, "plasterboard");
        assert_eq!(Material::library("steel").expect("alias").name, "metal");
        assert!(Material::library("unobtainium").is_none());
    }

    #[test]
    fn interpolation_between_bands() {
        let m = Material::library("concrete").expect("built in");
        assert_eq!(m.acoustic.absorption_at(10e3), 0.02);
        assert!((m.acoustic.scattering_at(50e3) - 0.175).abs() < 1e-12);
        assert_eq!(m.acoustic.scattering_at(1e6), 0.40);
    }

    #[test]
    fn porous_materials_absorb_more_than_hard_ones() {
        let ceiling = Material::library("ceiling_board").expect("built in");
        let glass = Material::library("glass").expect("built in");
        for (a_c, a_g) in ceiling.acoustic.absorption.iter().zip(&glass.acoustic.absorption) {
            assert!(a_c > &(10.0 * a_g));
        }
    }
}
