//! The tracer's configuration: orders, ray counts, discovery cells, diffuse scattering and transmission.

use super::*;

/// Shape of the diffuse scattering lobe: a mix of Lambert (cos θ_out / π) and a directional lobe
/// ((n + 1)/(2π) cosⁿ ψ about the specular direction), each normalised to unit energy over the hemisphere.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScatteringLobe {
    /// Share of the scattered energy in the Lambert lobe (0..=1); the rest goes to the directional lobe.
    pub lambert_share: f64,
    /// Exponent n of the directional lobe cosⁿ ψ (≥ 0, dimensionless).
    pub directional_exponent: f64,
}

impl Default for ScatteringLobe {
    fn default() -> Self {
        ScatteringLobe {
            lambert_share: 1.0,
            directional_exponent: 8.0,
        }
    }
}

impl ScatteringLobe {
    /// Radiant intensity per steradian of unit scattered power towards `out` (unit), for surface normal
    /// `normal` (unit, on the outgoing side) and specular direction `specular` (unit), 1/sr.
    pub(super) fn density_per_sr(&self, out: Vec3, normal: Vec3, specular: Vec3) -> f64 {
        let cos_out = out.dot(normal).max(0.0);
        let cos_psi = out.dot(specular).max(0.0);
        let n = self.directional_exponent;
        self.lambert_share * cos_out / std::f64::consts::PI
            + (1.0 - self.lambert_share) * (n + 1.0) / (2.0 * std::f64::consts::PI)
                * cos_psi.powf(n)
    }
}

/// Diffuse scattering settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiffuseConfig {
    /// Generate diffuse paths (rough and curved surfaces returning energy to the sensor).
    pub enabled: bool,
    /// Rays launched from the emitter for diffuse scattering (each carries 4π/rays sr).
    pub rays: usize,
    /// Highest bounce (1 = the first hit only) at which a ray scatters towards the receivers.
    pub max_order: u32,
    /// Scattering lobe.
    pub lobe: ScatteringLobe,
}

impl Default for DiffuseConfig {
    fn default() -> Self {
        DiffuseConfig {
            enabled: true,
            rays: 256,
            max_order: 1,
            lobe: ScatteringLobe::default(),
        }
    }
}

/// Transmission through surfaces (radar only: sound paths through walls carry no energy).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransmissionConfig {
    /// Let segments pass passable materials.
    pub enabled: bool,
    /// Most surface crossings per path (a wall slab is two: entry and exit).
    pub max_crossings: u32,
    /// Radio frequency at which passability and the amplitude cut-off of crossings are judged, Hz.
    pub reference_frequency_hz: f64,
    /// Thickness assumed for a crossing with no matching exit surface (a single sheet), m.
    pub unpaired_thickness_m: f64,
}

impl Default for TransmissionConfig {
    fn default() -> Self {
        TransmissionConfig {
            enabled: false,
            max_crossings: 4,
            reference_frequency_hz: 7.3e9,
            unpaired_thickness_m: 0.01,
        }
    }
}

/// Path tracer settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PathTracerConfig {
    /// Highest number of specular reflections per path (0 = direct path only).
    pub max_order: u32,
    /// Rays launched from the emitter and from each receiver (or from their cells' centres) to discover
    /// reflection sequences.
    pub discovery_rays: usize,
    /// Also launch discovery rays from receivers more than 5 cm from the emitter (symmetric discovery:
    /// swapping emitter and receiver finds the same paths).
    pub discover_from_receivers: bool,
    /// Edge of the cubic cells that discovery is shared over, m (0: discover from the exact positions at
    /// every pulse). Rays then start from the centre of the cell holding the emitter (or a receiver), and
    /// the sequences they find serve every pulse from that cell; each candidate is still built and
    /// validated from the exact positions. Falls back to the exact position where a surface lies between
    /// it and the cell centre.
    pub discovery_cell_m: f64,
    /// Enumerate all plane sequences of one order when there are at most this many (first order: planes
    /// plus spheres); otherwise only the discovered ones are built.
    pub exhaustive_sequence_limit: usize,
    /// Paths longer than this are dropped, m (an echo engine also drops those arriving after its window).
    pub max_path_length_m: f64,
    /// Paths whose amplitude bound (re the free field at 1 m) is below this are dropped (dimensionless).
    pub min_relative_amplitude: f64,
    /// An echo engine leaves a path out, before it is built, when the bound on its echo's mean power over
    /// the received pulse lies this far below the receiver noise power, dB (−inf: every path up to
    /// `max_order`). Each path is bounded on its own, so this sets the order a path reaches (see [`PathFloor`]).
    pub noise_floor_db: f64,
    /// Multiply planar specular reflections by the finite-face Fresnel aperture (plates as radar targets).
    pub finite_aperture: bool,
    /// Diffuse scattering.
    pub diffuse: DiffuseConfig,
    /// Transmission through surfaces (radar).
    pub transmission: TransmissionConfig,
}

impl Default for PathTracerConfig {
    fn default() -> Self {
        PathTracerConfig {
            max_order: 3,
            discovery_rays: 2048,
            discover_from_receivers: true,
            discovery_cell_m: 1.0,
            exhaustive_sequence_limit: 4096,
            max_path_length_m: 60.0,
            min_relative_amplitude: 1e-5,
            noise_floor_db: -40.0,
            finite_aperture: true,
            diffuse: DiffuseConfig::default(),
            transmission: TransmissionConfig::default(),
        }
    }
}

impl PathTracerConfig {
    /// Checks every field; `prefix` is prepended to field names in errors (e.g. `"sonar.paths"`).
    pub fn validate(&self, prefix: &str) -> Result<(), ParameterError> {
        let field = |name: &str| echoslam_numerics::input::field_path(prefix, name);
        let err = |name: &str, msg: &str| Err(ParameterError::new(field(name), msg));
        if self.max_order > 12 {
            return err("max_order", "must be at most 12");
        }
        if self.max_order > 0 && self.discovery_rays == 0 && self.exhaustive_sequence_limit == 0 {
            return err(
                "discovery_rays",
                "must be > 0 when max_order > 0 and exhaustive enumeration is off",
            );
        }
        if self.discovery_rays > 10_000_000 {
            return err("discovery_rays", "must be at most 1e7");
        }
        if !(self.discovery_cell_m.is_finite() && (0.0..=100.0).contains(&self.discovery_cell_m)) {
            return err("discovery_cell_m", "must be within 0..=100 m");
        }
        if !(self.max_path_length_m.is_finite() && self.max_path_length_m > 0.0) {
            return err("max_path_length_m", "must be finite and > 0 m");
        }
        if !(self.min_relative_amplitude.is_finite() && self.min_relative_amplitude >= 0.0) {
            return err("min_relative_amplitude", "must be finite and ≥ 0");
        }
        if !(self.noise_floor_db <= -10.0) {
            return err("noise_floor_db", "must be −10 dB or lower (or -inf)");
        }
        if self.diffuse.enabled && (self.diffuse.rays == 0 || self.diffuse.rays > 10_000_000) {
            return err(
                "diffuse.rays",
                "must be within 1..=1e7 when diffuse.enabled",
            );
        }
        if self.diffuse.max_order > 12 {
            return err("diffuse.max_order", "must be at most 12");
        }
        let lobe = &self.diffuse.lobe;
        if !(lobe.lambert_share.is_finite() && (0.0..=1.0).contains(&lobe.lambert_share)) {
            return err("diffuse.lobe.lambert_share", "must be within 0..=1");
        }
        if !(lobe.directional_exponent.is_finite() && lobe.directional_exponent >= 0.0) {
            return err(
                "diffuse.lobe.directional_exponent",
                "must be finite and ≥ 0",
            );
        }
        let t = &self.transmission;
        if t.max_crossings > 64 {
            return err("transmission.max_crossings", "must be at most 64");
        }
        if !(t.reference_frequency_hz.is_finite() && t.reference_frequency_hz > 0.0) {
            return err(
                "transmission.reference_frequency_hz",
                "must be finite and > 0 Hz",
            );
        }
        if !(t.unpaired_thickness_m.is_finite() && t.unpaired_thickness_m >= 0.0) {
            return err(
                "transmission.unpaired_thickness_m",
                "must be finite and ≥ 0 m",
            );
        }
        Ok(())
    }
}
