//! Propagation paths from one transmitter to each receiver over a world mesh.
//!
//! [`PathTracer::trace`] finds, for every receiver:
//! - the direct path (when unoccluded and longer than 1 mm);
//! - specular paths up to [`PathTracerConfig::max_order`] reflections, with exact image-source geometry over
//!   the coplanar-merged face planes: candidate plane sequences are enumerated exhaustively when few, and
//!   otherwise discovered by launching a fixed Fibonacci ray set from the emitter and from each receiver
//!   (by default from the centre of the 1 m cell holding each, kept for every pulse from that cell);
//!   each candidate is then built by image sources and validated (every reflection point inside its face,
//!   every segment unoccluded; a point on an edge or vertex that faces share, as in a corner return at a
//!   square pose, counts once, in the plane order that holds beside the edge). Delays are exact, not ray-quantised. Tessellated spheres are recognised and
//!   reflected analytically (first order) with geometric-optics divergence;
//! - diffuse paths by "diffuse rain": a second Fibonacci ray set follows specular bounces; every hit on a
//!   scattering surface sends a path straight to each visible receiver, weighted by the scattering lobe and
//!   the ray's solid angle, so that summed diffuse energy is independent of the ray count;
//! - transmissions (radar): segments may cross passable materials (drywall, wood), recorded as
//!   [`InteractionKind::Transmission`] with the in-material distance; metals block.
//!
//! The result is sorted by (receiver, delay, order, triangles), identical for any rayon thread count.
//! [`path_transfer`] / [`PathResponse`] give each path's complex transfer at a frequency.

mod bvh;
mod floor;
mod prepared;
mod transfer;
mod vec3;

#[cfg(test)]
mod tests;

pub use crate::medium::{ParameterError, WaveKind};
pub use bvh::RayCastCounts;
pub use floor::{FloorPatterns, PathFloor, APERTURE_PEAK};
pub use prepared::{PrepareError, PreparedWorld};
pub use transfer::{fresnel_e, fresnel_edge_amplitude, path_transfer, ApertureScratch, BandTransfer, FresnelAperture, PathResponse};

use crate::Pose3;
use crate::surface::{radio_crossing, Polarization};
use echoslam_worlds::World;
use prepared::{NO_ELEMENT, SPHERE_BASE};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};
use vec3::{fibonacci_sphere, Vec3};

/// How a path interacted with one surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum InteractionKind {
    /// Mirror reflection (image-source exact delay for planar faces).
    Specular,
    /// Diffuse scattering (lobe model with the material's scattering coefficient).
    Diffuse,
    /// Transmission through a surface (radar through drywall, wood).
    Transmission,
}

/// One surface interaction along a path.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Interaction {
    pub kind: InteractionKind,
    /// Triangle index in the world mesh.
    pub triangle: u32,
    /// Material index into `World::materials`.
    pub material: u16,
    /// Angle between the incoming ray and the surface normal, radians (0 = normal incidence).
    pub incidence_rad: f64,
    /// Interaction point in world metres.
    pub point_m: [f64; 3],
    /// Transmission entering a solid: distance travelled inside the material to the exit surface, m
    /// (0 for exits, reflections and scattering).
    #[serde(default)]
    pub inside_material_m: f64,
    /// Finite-face physical-optics aperture of a planar specular reflection (None: no aperture factor).
    #[serde(default)]
    pub aperture: Option<FresnelAperture>,
}

/// One propagation path from the transmitter to one receiver.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Path {
    /// Receiver index (into the receivers passed to the tracer).
    pub receiver: usize,
    /// Total unfolded path length in metres.
    pub length_m: f64,
    /// Propagation delay in seconds (length / propagation speed).
    pub delay_s: f64,
    /// Number of reflections/scatterings (0 = direct path; transmissions are not counted).
    pub order: u32,
    /// Unit direction of departure in the emitter's local frame.
    pub departure_local: [f64; 3],
    /// Unit direction the wave arrives FROM, in the receiver's local frame.
    pub arrival_local: [f64; 3],
    pub interactions: Vec<Interaction>,
    /// Geometric weight for diffuse paths (solid-angle / scattering-lobe weight so that a diffuse
    /// path's energy sums correctly over the rays that found it); 1 for specular and direct paths.
    pub diffuse_weight: f64,
    /// Geometric-optics divergence factor of curved reflectors relative to a plane mirror (1 for planar
    /// faces; a/(a + R) for a sphere of radius a seen monostatically at range R from its surface).
    #[serde(default = "one")]
    pub divergence: f64,
}

fn one() -> f64 {
    1.0
}

/// All paths of one pulse.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Paths {
    pub paths: Vec<Path>,
}

impl Paths {
    /// Paths reaching receiver `receiver`, in delay order.
    pub fn for_receiver(&self, receiver: usize) -> impl Iterator<Item = &Path> + '_ {
        self.paths.iter().filter(move |p| p.receiver == receiver)
    }
}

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
    fn density_per_sr(&self, out: Vec3, normal: Vec3, specular: Vec3) -> f64 {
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
        let field = |name: &str| {
            if prefix.is_empty() {
                name.to_string()
            } else {
                format!("{prefix}.{name}")
            }
        };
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

/// Why a trace could not run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TraceError {
    #[error(transparent)]
    Config(#[from] ParameterError),
    #[error(transparent)]
    World(#[from] PrepareError),
    #[error("emitter pose is not finite or its quaternion is zero: {0:?}")]
    Emitter(Pose3),
    #[error("receiver {index}: pose is not finite or its quaternion is zero: {pose:?}")]
    Receiver { index: usize, pose: Pose3 },
    #[error("propagation speed must be finite and > 0 m/s, got {0}")]
    Speed(f64),
    #[error(
        "prepared world does not match world `{0}` (prepare it again after changing the mesh)"
    )]
    StalePreparation(String),
}

/// Propagation path tracer. Holds its configuration and a cache of the last [`PreparedWorld`].
pub struct PathTracer {
    config: PathTracerConfig,
    cache: Mutex<Option<Arc<PreparedWorld>>>,
    /// Sequences discovered per cell (see [`PathTracerConfig::discovery_cell_m`]), shared with clones.
    cells: Arc<Mutex<DiscoveredCells>>,
    /// The ray directions of discovery and of diffuse scattering, computed once: every trace launches
    /// the same ones, and their sines and cosines cost a tenth of a trace whose cells are known.
    directions: Arc<RayDirections>,
    /// Longest path a receiver can record, m ([`PathTracer::recording_up_to`]; infinite by default).
    recorded_length_m: f64,
    /// Paths that reach none of these floors are left out ([`PathTracer::leaving_out_below`]; none by
    /// default: every path is kept). They share one band and wave.
    floors: Option<Arc<Vec<PathFloor>>>,
}

/// The Fibonacci-sphere directions a tracer launches ([`fibonacci_sphere`] of the configured counts).
#[derive(Debug)]
struct RayDirections {
    discovery: Vec<Vec3>,
    diffuse: Vec<Vec3>,
}

/// The candidate sequences discovered from each cell's centre, for one prepared world. Each entry is a
/// function of the world, the configuration and the cell alone, so which pulse filled it (and in which
/// thread) does not change any trace.
#[derive(Default)]
struct DiscoveredCells {
    /// The preparation (its [`PreparedWorld::id`]) the entries belong to.
    world: Option<u64>,
    cells: std::collections::HashMap<[i64; 3], Arc<CellSequences>>,
}

/// What discovery from one cell's centre found, sorted and distinct: as found (paths leaving the cell) and
/// reversed (paths arriving there).
struct CellSequences {
    forward: Vec<Sequence>,
    reversed: Vec<Sequence>,
}

/// The sorted union of sorted, distinct lists.
fn merge_sorted(lists: &[&[Sequence]]) -> Vec<Sequence> {
    let mut merged: Vec<Sequence> = Vec::new();
    for list in lists {
        if merged.is_empty() {
            merged = list.to_vec();
            continue;
        }
        let mut out = Vec::with_capacity(merged.len() + list.len());
        let (mut a, mut b) = (merged.iter().peekable(), list.iter().peekable());
        loop {
            match (a.peek(), b.peek()) {
                (Some(x), Some(y)) => match x.cmp(y) {
                    std::cmp::Ordering::Less => out.push(*a.next().expect("peeked")),
                    std::cmp::Ordering::Greater => out.push(*b.next().expect("peeked")),
                    std::cmp::Ordering::Equal => {
                        out.push(*a.next().expect("peeked"));
                        b.next();
                    }
                },
                (Some(_), None) => out.extend(a.by_ref().copied()),
                (None, Some(_)) => out.extend(b.by_ref().copied()),
                (None, None) => break,
            }
        }
        merged = out;
    }
    merged
}

impl Clone for PathTracer {
    fn clone(&self) -> Self {
        PathTracer {
            config: self.config.clone(),
            cache: Mutex::new(self.cached()),
            cells: self.cells.clone(),
            directions: self.directions.clone(),
            recorded_length_m: self.recorded_length_m,
            floors: self.floors.clone(),
        }
    }
}

impl std::fmt::Debug for PathTracer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PathTracer")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// Minimum offset of ray origins from surfaces and of occluders from segment ends, m.
const SURFACE_EPSILON_M: f64 = 1e-4;
/// Tolerance of "reflection point inside its face", m.
const FACE_TOLERANCE_M: f64 = 1e-6;
/// Distance from a plane within which a reflection point counts as lying on it (on an edge it shares), m:
/// far above the rounding of points tens of metres out, far below any face.
const EDGE_TOLERANCE_M: f64 = 1e-9;
/// Offset of the receiver for the trace that confirms a reflection on an edge, m: a hundred face
/// tolerances, so that trace is off the edge, in a direction no bundled mesh is aligned with.
const EDGE_PROBE_M: Vec3 = Vec3([3.1e-5, 5.3e-5, 7.9e-5]);

impl PathTracer {
    /// A tracer with `config` (checked with [`PathTracerConfig::validate`]).
    pub fn new(config: PathTracerConfig) -> Result<Self, ParameterError> {
        config.validate("paths")?;
        let directions = Arc::new(RayDirections {
            discovery: fibonacci_sphere(config.discovery_rays),
            diffuse: fibonacci_sphere(config.diffuse.rays),
        });
        Ok(PathTracer {
            config,
            cache: Mutex::new(None),
            cells: Arc::default(),
            directions,
            recorded_length_m: f64::INFINITY,
            floors: None,
        })
    }

    /// The same tracer leaving out every path whose amplitude bound lies below `floor` (see
    /// [`PathFloor`]): an echo engine sets it from its receiver noise. Discovery is unchanged; the paths
    /// kept are exactly those of the trace without a floor that pass the bound, in their order.
    pub fn leaving_out_below(mut self, floor: PathFloor) -> Self {
        self.floors = Some(Arc::new(vec![floor]));
        // A preparation made without the floor's reflection table would bound every reflection by 1.
        if let Ok(mut c) = self.cache.lock() {
            *c = None;
        }
        self
    }

    /// Also keeps every path that reaches `floor` (None: every path), so that this tracer's trace holds
    /// the paths another sensor's would. A floor over another band or wave than those held makes it keep
    /// every path.
    pub fn also_keep_above(&mut self, floor: Option<&PathFloor>) {
        let widened = match (self.floors.as_deref(), floor) {
            (None, _) | (Some(_), None) => None,
            (Some(held), Some(f)) if held.iter().any(|g| g.admits_all_of(f)) => Some(held.clone()),
            (Some(held), Some(f)) if held[0].frequencies_hz() == f.frequencies_hz() && held[0].wave() == f.wave() => {
                Some(held.iter().cloned().chain([f.clone()]).collect())
            }
            (Some(_), Some(_)) => None,
        };
        // The floors held share the first one's band, whose reflection table the preparation keeps.
        self.floors = widened.map(Arc::new);
    }

    /// The floors a path must reach one of to be kept; None when every path is kept.
    pub fn floors(&self) -> Option<&[PathFloor]> {
        self.floors.as_deref().map(Vec::as_slice)
    }

    /// Whether this tracer keeps every path a tracer under `floor` (None: no floor) keeps.
    pub fn keeps_all_above(&self, floor: Option<&PathFloor>) -> bool {
        match (self.floors(), floor) {
            (None, _) => true,
            (Some(held), Some(f)) => held.iter().any(|g| g.admits_all_of(f)),
            (Some(_), None) => false,
        }
    }

    /// Whether each of `paths` (traced in `world` at `speed_m_s`) reaches `floor`, into `out`: the test a
    /// trace under that floor keeps a path by, so that a sensor renders the same paths from another
    /// sensor's wider trace.
    pub fn paths_reaching(&self, world: &World, paths: &[Path], floor: &PathFloor, speed_m_s: f64, out: &mut Vec<bool>) -> Result<(), TraceError> {
        let prepared = self.prepared_for(world)?;
        let peaks = prepared.reflection_peaks_for(floor);
        out.clear();
        // A bound that is not a number (an overflowing material) keeps the path: its echo says what is wrong.
        out.extend(paths.iter().map(|p| !(floor::path_bound(floor, p, world, &prepared, peaks, speed_m_s) < floor.amplitude())));
        Ok(())
    }

    /// The same tracer building no path longer than `length_m`: a sensor whose window ends at that
    /// length records nothing of longer paths. Discovery still runs to `max_path_length_m`, so a trace
    /// gives exactly the paths of the unlimited trace that are at most `length_m` long, in their order.
    pub fn recording_up_to(mut self, length_m: f64) -> Self {
        self.recorded_length_m = length_m;
        self
    }

    /// Longest path built, m: `max_path_length_m` or the recorded length if shorter.
    pub fn max_built_length_m(&self) -> f64 {
        self.config.max_path_length_m.min(self.recorded_length_m)
    }

    /// The configuration.
    pub fn config(&self) -> &PathTracerConfig {
        &self.config
    }

    /// Discovery cells held and the sequences they keep (forward and reversed together).
    pub fn discovery_cells_held(&self) -> (usize, usize) {
        self.cells.lock().map(|c| (c.cells.len(), c.cells.values().map(|v| v.forward.len() + v.reversed.len()).sum())).unwrap_or((0, 0))
    }

    fn cached(&self) -> Option<Arc<PreparedWorld>> {
        self.cache.lock().map(|c| c.clone()).unwrap_or(None)
    }

    /// Prepares `world` for tracing (see [`PreparedWorld`]).
    pub fn prepare(&self, world: &World) -> Result<PreparedWorld, PrepareError> {
        let mut prepared = PreparedWorld::new(world, self.config.transmission.reference_frequency_hz)?;
        prepared.reflection_peaks = self.floors().map(|f| floor::ReflectionPeaks::new(world, &f[0]));
        Ok(prepared)
    }

    /// Traces all paths from `emitter` to every receiver at `speed_m_s`. The world's preparation is cached
    /// (recomputed when the mesh changes; checking costs O(vertices)). Invalid input (non-finite poses,
    /// speed ≤ 0, inconsistent world) yields no paths: use [`PathTracer::try_trace`] to get the reason.
    pub fn trace(
        &self,
        world: &World,
        emitter: &Pose3,
        receivers: &[Pose3],
        speed_m_s: f64,
    ) -> Paths {
        self.try_trace(world, emitter, receivers, speed_m_s)
            .unwrap_or_default()
    }

    /// [`PathTracer::trace`] with errors reported.
    pub fn try_trace(
        &self,
        world: &World,
        emitter: &Pose3,
        receivers: &[Pose3],
        speed_m_s: f64,
    ) -> Result<Paths, TraceError> {
        let prepared = self.prepared_for(world)?;
        self.trace_prepared(&prepared, world, emitter, receivers, speed_m_s)
    }

    /// Prepares `world` now and keeps it, so that the clones of this tracer made afterwards (one per
    /// rendering thread) share the preparation instead of each building its own.
    pub fn warm(&self, world: &World) -> Result<(), TraceError> {
        self.prepared_for(world).map(|_| ())
    }

    /// The cached preparation of `world`, made (and cached) when there is none for it.
    fn prepared_for(&self, world: &World) -> Result<Arc<PreparedWorld>, TraceError> {
        match self.cached() {
            Some(p) if p.matches(world) => Ok(p),
            _ => {
                let p = Arc::new(self.prepare(world)?);
                if let Ok(mut c) = self.cache.lock() {
                    *c = Some(p.clone());
                }
                Ok(p)
            }
        }
    }

    /// Traces with an explicit preparation of `world` (made by [`PathTracer::prepare`]).
    pub fn trace_prepared(
        &self,
        prepared: &PreparedWorld,
        world: &World,
        emitter: &Pose3,
        receivers: &[Pose3],
        speed_m_s: f64,
    ) -> Result<Paths, TraceError> {
        self.trace_with(prepared, world, emitter, receivers, speed_m_s, true)
    }

    /// [`PathTracer::trace_prepared`]; `one_traversal_per_chain` false casts every crossing on its own (the
    /// straightforward reference the chained traversal is tested against).
    fn trace_with(
        &self,
        prepared: &PreparedWorld,
        world: &World,
        emitter: &Pose3,
        receivers: &[Pose3],
        speed_m_s: f64,
        one_traversal_per_chain: bool,
    ) -> Result<Paths, TraceError> {
        if !emitter.is_valid() {
            return Err(TraceError::Emitter(*emitter));
        }
        if let Some((index, pose)) = receivers.iter().enumerate().find(|(_, p)| !p.is_valid()) {
            return Err(TraceError::Receiver { index, pose: *pose });
        }
        if !(speed_m_s.is_finite() && speed_m_s > 0.0) {
            return Err(TraceError::Speed(speed_m_s));
        }
        if prepared.tri_vertices.len() != world.mesh.indices().len() {
            return Err(TraceError::StalePreparation(world.name.clone()));
        }
        let ctx = &Context {
            cells: &self.cells,
            cfg: &self.config,
            max_length_m: self.max_built_length_m(),
            discovery_directions: &self.directions.discovery,
            prepared,
            world,
            emitter,
            receivers,
            speed_m_s,
            one_traversal_per_chain,
            floors: self.floors().map(|f| (f, prepared.reflection_peaks_for(&f[0]))),
        };
        // Every path must be at most `max_length_m` long and pass the amplitude check
        // ([`Context::keeps`]); specular paths take it as they are built, the others here.
        let mut paths: Vec<Path> = Vec::new();
        paths.extend((0..receivers.len()).filter_map(|r| ctx.direct_path(r)).filter(|p| ctx.keeps(p)));
        if self.config.max_order > 0 {
            let candidates = ctx.candidate_sequences();
            let built: Vec<Path> = candidates
                .par_iter()
                .flat_map_iter(|seq| {
                    (0..receivers.len()).filter_map(move |r| ctx.specular_path(seq.as_slice(), r))
                })
                .collect();
            paths.extend(built);
        }
        if self.config.diffuse.enabled && self.config.diffuse.max_order > 0 {
            let rays = &self.directions.diffuse;
            let solid_angle = 4.0 * std::f64::consts::PI / rays.len() as f64;
            let diffuse: Vec<Path> = rays
                .par_iter()
                .flat_map_iter(|&dir| ctx.diffuse_paths(dir, solid_angle).into_iter().filter(|p| ctx.keeps(p)))
                .collect();
            paths.extend(diffuse);
        }
        sort_paths(&mut paths);
        Ok(Paths { paths })
    }
}

/// Orders a trace's paths by (receiver, length, order, interactions, diffuse weight), as a stable sort
/// would: equal paths keep the order they were built in. The sort runs on small keys (receiver and
/// length in one integer, then the index) and the paths are then moved once into place; sorting the
/// paths themselves (≈ 130 bytes each) moved them about log n times and cost a tenth of a sonar trace.
/// Paths of equal receiver and length (rare) are then ordered by the rest.
fn sort_paths(paths: &mut [Path]) {
    let mut keys: Vec<(u128, usize)> = paths
        .iter()
        .enumerate()
        .map(|(i, p)| (((p.receiver as u128) << 64) | total_order_bits(p.length_m) as u128, i))
        .collect();
    keys.sort_unstable();
    let mut start = 0;
    while start < keys.len() {
        let end = start + keys[start..].iter().take_while(|k| k.0 == keys[start].0).count();
        if end - start > 1 {
            // In index order already: a stable sort by the rest keeps it for equals.
            keys[start..end].sort_by(|a, b| {
                let (pa, pb) = (&paths[a.1], &paths[b.1]);
                pa.order
                    .cmp(&pb.order)
                    .then_with(|| {
                        let ka = pa.interactions.iter().map(|i| (i.triangle, i.kind as u8));
                        let kb = pb.interactions.iter().map(|i| (i.triangle, i.kind as u8));
                        ka.cmp(kb)
                    })
                    .then(pa.diffuse_weight.total_cmp(&pb.diffuse_weight))
            });
        }
        start = end;
    }
    // Position i takes the path at keys[i].1: each cycle of that permutation by swaps along it.
    let mut placed = vec![false; paths.len()];
    for start in 0..paths.len() {
        if placed[start] {
            continue;
        }
        let mut at = start;
        loop {
            placed[at] = true;
            let from = keys[at].1;
            if from == start {
                break;
            }
            paths.swap(at, from);
            at = from;
        }
    }
}

/// An unsigned integer in the order of `f64::total_cmp` (its sign-magnitude bits made monotonic).
fn total_order_bits(x: f64) -> u64 {
    let bits = x.to_bits();
    if bits >> 63 == 1 {
        !bits
    } else {
        bits | (1 << 63)
    }
}

/// Everything one trace needs, shared by the parallel workers.
struct Context<'a> {
    cells: &'a Mutex<DiscoveredCells>,
    cfg: &'a PathTracerConfig,
    /// [`fibonacci_sphere`] of `cfg.discovery_rays`.
    discovery_directions: &'a [Vec3],
    prepared: &'a PreparedWorld,
    world: &'a World,
    emitter: &'a Pose3,
    receivers: &'a [Pose3],
    speed_m_s: f64,
    /// Serve a chain of wall crossings from one BVH traversal (false: one cast per crossing).
    one_traversal_per_chain: bool,
    /// Longest path built ([`PathTracer::max_built_length_m`]); discovery rays run to the configured one.
    max_length_m: f64,
    /// The levels a path must reach one of, with the reflection table for their band when the
    /// preparation holds one (else reflections are bounded by 1).
    floors: Option<(&'a [PathFloor], Option<&'a floor::ReflectionPeaks>)>,
}

/// Where the next cast of a chain of wall crossings starts (the arithmetic its caller has always used).
#[derive(Clone, Copy)]
enum Restart {
    /// From the hit point, within what is left: origin += dir·distance, max −= distance.
    FromHit,
    /// From the chain's start at the summed distance: origin = start + dir·travelled, max = total − travelled.
    FromStart,
}

/// A ray-cast hit: distance, triangle.
#[derive(Clone, Copy)]
struct Hit {
    distance_m: f64,
    triangle: u32,
}

impl Context<'_> {
    fn emitter_position(&self) -> Vec3 {
        Vec3(self.emitter.position_m)
    }

    fn receiver_position(&self, r: usize) -> Vec3 {
        Vec3(self.receivers[r].position_m)
    }

    fn material(&self, triangle: u32) -> u16 {
        self.world.triangle_material[triangle as usize]
    }

    /// First hit of the ray from `origin` along unit `dir` within `max_m`, ignoring the first
    /// SURFACE_EPSILON_M.
    fn cast(&self, origin: Vec3, dir: Vec3, max_m: f64) -> Option<Hit> {
        let start = origin + dir * SURFACE_EPSILON_M;
        let max = (max_m - SURFACE_EPSILON_M).max(0.0);
        self.prepared.bvh.closest(start, dir, max).map(|(t, triangle)| Hit {
            distance_m: t + SURFACE_EPSILON_M,
            triangle,
        })
    }

    /// Checks the segment a → b. None: blocked. Some(crossings): passable, with the transmissions on the way
    /// (empty when free). Hits within SURFACE_EPSILON_M of either end are ignored (reflection points).
    fn transit(&self, a: Vec3, b: Vec3) -> Option<Vec<Interaction>> {
        self.transit_with_bounds(a, b, |_| {})
    }

    /// [`Self::transit`], handing each crossing's amplitude bound ([`Self::interaction_bound`], the same
    /// value) to `bound` in path order: the specular candidates' amplitude check needs them, and working
    /// them out again cost as much as the crossings' coefficients here.
    fn transit_with_bounds(&self, a: Vec3, b: Vec3, mut bound: impl FnMut(f64)) -> Option<Vec<Interaction>> {
        let delta = b - a;
        let length = delta.norm();
        if length <= 2.0 * SURFACE_EPSILON_M {
            return Some(Vec::new());
        }
        let dir = delta * (1.0 / length);
        let end = length - SURFACE_EPSILON_M;
        let tcfg = &self.cfg.transmission;
        if !tcfg.enabled {
            // Occlusion only: no normal or triangle needed.
            let start = a + dir * SURFACE_EPSILON_M;
            let max = (end - SURFACE_EPSILON_M).max(0.0);
            return (!self.prepared.bvh.any(start, dir, max)).then(Vec::new);
        }
        // Blocked by a hit beyond max_crossings or on a material that does not transmit.
        let mut crossings: Vec<(f64, u32)> = Vec::new();
        let mut blocked = false;
        let mut travelled = 0.0;
        let steps = tcfg.max_crossings as usize + 1;
        self.crossing_chain(a, dir, end, steps, Restart::FromStart, |_, _, _, hit| {
            if crossings.len() as u32 >= tcfg.max_crossings
                || !self.prepared.material_transmits[self.material(hit.triangle) as usize]
            {
                blocked = true;
                return false;
            }
            let at = travelled + hit.distance_m;
            crossings.push((at, hit.triangle));
            travelled = at;
            true
        });
        if blocked {
            return None;
        }
        if crossings.is_empty() {
            return Some(Vec::new());
        }
        let mut out = Vec::with_capacity(crossings.len());
        let mut amplitude = 1.0;
        let mut i = 0;
        while i < crossings.len() {
            let (at, tri) = crossings[i];
            let normal = self.prepared.tri_normal[tri as usize];
            let entering = dir.dot(normal) < 0.0;
            let paired_exit = crossings.get(i + 1).filter(|(_, t2)| {
                entering
                    && dir.dot(self.prepared.tri_normal[*t2 as usize]) > 0.0
                    && self.material(*t2) == self.material(tri)
            });
            let inside = match paired_exit {
                Some((at2, _)) => at2 - at,
                None => tcfg.unpaired_thickness_m,
            };
            let mut push = |at: f64, tri: u32, inside: f64| {
                let material = self.material(tri);
                let incidence = dir
                    .dot(self.prepared.tri_normal[tri as usize])
                    .abs()
                    .min(1.0)
                    .acos();
                let radio = &self.world.materials[material as usize].radio;
                let crossing_bound =
                    radio_crossing(radio, tcfg.reference_frequency_hz, incidence, inside, Polarization::Mean).norm();
                bound(crossing_bound);
                amplitude *= crossing_bound;
                out.push(Interaction {
                    kind: InteractionKind::Transmission,
                    triangle: tri,
                    material,
                    incidence_rad: incidence,
                    point_m: (a + dir * at).0,
                    inside_material_m: inside,
                    aperture: None,
                });
            };
            push(at, tri, inside);
            if let Some(&(at2, tri2)) = paired_exit {
                push(at2, tri2, 0.0);
                i += 1;
            }
            i += 1;
        }
        (amplitude >= self.cfg.min_relative_amplitude).then_some(out)
    }

    fn direct_path(&self, r: usize) -> Option<Path> {
        let (e, rx) = (self.emitter_position(), self.receiver_position(r));
        let length = (rx - e).norm();
        if length < 1e-3 {
            return None;
        }
        let interactions = self.transit(e, rx)?;
        Some(self.make_path(r, &[e, rx], interactions, 0, 1.0, 1.0))
    }

    /// Assembles a path through `points` (emitter, interaction points…, receiver).
    fn make_path(
        &self,
        r: usize,
        points: &[Vec3],
        interactions: Vec<Interaction>,
        order: u32,
        diffuse_weight: f64,
        divergence: f64,
    ) -> Path {
        let length: f64 = points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let departure = (points[1] - points[0]).unit();
        let arrival = (points[points.len() - 2] - points[points.len() - 1]).unit();
        Path {
            receiver: r,
            length_m: length,
            delay_s: length / self.speed_m_s,
            order,
            departure_local: self.emitter.to_local_direction(departure.0),
            arrival_local: self.receivers[r].to_local_direction(arrival.0),
            interactions,
            diffuse_weight,
            divergence,
        }
    }

    /// Whether a trace keeps `p`: at most `max_length_m` long, its amplitude bound at least
    /// `min_relative_amplitude`, and reaching a floor where there is one.
    fn keeps(&self, p: &Path) -> bool {
        p.length_m <= self.max_length_m && self.amplitude_bound(p) >= self.cfg.min_relative_amplitude && self.reaches_floor(p)
    }

    /// Whether `p`'s amplitude bound over the band reaches one of the floors ([`PathFloor`]; true without).
    fn reaches_floor(&self, p: &Path) -> bool {
        let Some((floors, peaks)) = self.floors else { return true };
        // A bound that is not a number (an overflowing material) keeps the path: its echo says what is wrong.
        floors.iter().any(|f| !(floor::path_bound(f, p, self.world, self.prepared, peaks, self.speed_m_s) < f.amplitude()))
    }

    /// Upper bound of the path's amplitude over frequency (surface coefficients ≤ 1, scattering and
    /// crossings at their bounds).
    fn amplitude_bound(&self, p: &Path) -> f64 {
        let mut a = p.diffuse_weight * p.divergence / p.length_m.max(1e-9);
        for i in &p.interactions {
            if i.kind != InteractionKind::Specular {
                a *= self.interaction_bound(i);
            }
        }
        a
    }

    /// One scattering or crossing's factor in [`Self::amplitude_bound`] (a specular one's is 1).
    fn interaction_bound(&self, i: &Interaction) -> f64 {
        match i.kind {
            InteractionKind::Specular => 1.0,
            InteractionKind::Diffuse => self.prepared.material_scatter_bound[i.material as usize],
            InteractionKind::Transmission => {
                let radio = &self.world.materials[i.material as usize].radio;
                radio_crossing(
                    radio,
                    self.cfg.transmission.reference_frequency_hz,
                    i.incidence_rad,
                    i.inside_material_m,
                    Polarization::Mean,
                )
                .norm()
            }
        }
    }

    /// Element (plane or sphere id) hit by a triangle.
    fn element(&self, triangle: u32) -> u32 {
        self.prepared.tri_element[triangle as usize]
    }

    /// Outward surface normal at `point` on the hit triangle: the analytic sphere normal, or the face normal.
    fn surface_normal(&self, triangle: u32, point: Vec3) -> Vec3 {
        let e = self.element(triangle);
        if e != NO_ELEMENT && e >= SPHERE_BASE {
            let s = &self.prepared.spheres[(e - SPHERE_BASE) as usize];
            (point - s.centre).unit()
        } else {
            self.prepared.tri_normal[triangle as usize]
        }
    }

    /// All candidate element sequences (plane / sphere ids, emitter first), deduplicated and sorted.
    fn candidate_sequences(&self) -> Vec<Sequence> {
        let planes = self.prepared.planes.len();
        let spheres = self.prepared.spheres.len();
        let max_order = self.cfg.max_order as usize;
        // Collected, then sorted and deduplicated: the order a BTreeSet would give, at a fraction of the cost.
        let mut set: Vec<Sequence> = Vec::new();
        let mut exhaustive = vec![false; max_order + 1];
        // Exhaustive enumeration per order where affordable.
        for order in 1..=max_order {
            let count = if order == 1 {
                Some(planes + spheres)
            } else {
                (planes.saturating_sub(1))
                    .checked_pow(order as u32 - 1)
                    .and_then(|c| c.checked_mul(planes))
            };
            if count.is_some_and(|c| c <= self.cfg.exhaustive_sequence_limit) {
                exhaustive[order] = true;
                if order == 1 {
                    set.extend((0..planes as u32).map(|p| Sequence::from_slice(&[p])));
                    set.extend((0..spheres as u32).map(|s| Sequence::from_slice(&[SPHERE_BASE + s])));
                } else {
                    let mut seq = vec![0u32; order];
                    enumerate_sequences(planes as u32, 0, &mut seq, &mut set);
                }
            }
        }
        if exhaustive[1..].iter().all(|&e| e) || self.cfg.discovery_rays == 0 {
            set.sort_unstable();
            set.dedup();
            return set;
        }
        // Discovery by ray launching from the emitter and (reversed) from distant receivers.
        let mut seeds: Vec<(Vec3, bool)> = vec![(self.emitter_position(), false)];
        if self.cfg.discover_from_receivers {
            for r in 0..self.receivers.len() {
                let p = self.receiver_position(r);
                let near = seeds.iter().any(|(s, _)| (*s - p).norm() <= 0.05);
                // Shared cells cost a reversal, not rays: every receiver gets its own.
                if !near || self.cfg.discovery_cell_m > 0.0 {
                    seeds.push((p, true));
                }
            }
        }
        let rays = self.discovery_directions;
        let mut exact: Vec<(Vec3, bool)> = Vec::new();
        let mut shared: Vec<([i64; 3], bool, Arc<CellSequences>)> = Vec::new();
        for &(position, reversed) in &seeds {
            match self.discovery_cell(position) {
                // Two ears in one cell need its reversed list once.
                Some((key, _)) if shared.iter().any(|(k, r, _)| *k == key && *r == reversed) => {}
                Some((key, centre)) => {
                    shared.push((key, reversed, self.cell_sequences(key, centre, rays, &exhaustive)))
                }
                None => exact.push((position, reversed)),
            }
        }
        if exact.is_empty() {
            // The enumerated sequences are distinct already.
            set.sort_unstable();
        } else {
            // Rays find the same sequences over and over: deduplicate through a hash set first, so that
            // only the distinct ones are sorted (the sort fixes the order; the set's order is irrelevant).
            let mut distinct: std::collections::HashSet<Sequence, std::hash::BuildHasherDefault<SequenceHasher>> =
                set.drain(..).collect();
            for seqs in self.discover_all(&exact, rays, &exhaustive) {
                distinct.extend(seqs);
            }
            set = distinct.into_iter().collect();
            set.sort_unstable();
        }
        if shared.is_empty() {
            return set;
        }
        // The cells' lists are sorted already: merged, not hashed again.
        let mut lists: Vec<&[Sequence]> = vec![&set];
        lists.extend(shared.iter().map(|(_, reversed, c)| if *reversed { &c.reversed[..] } else { &c.forward[..] }));
        merge_sorted(&lists)
    }

    /// The discovery rays from every `(origin, reversed)` seed, in parallel; each ray's sequences reversed
    /// for reversed seeds (receivers: the path runs back to them).
    fn discover_all(&self, seeds: &[(Vec3, bool)], rays: &[Vec3], exhaustive: &[bool]) -> Vec<Vec<Sequence>> {
        seeds
            .iter()
            .flat_map(|&(origin, reversed)| rays.iter().map(move |&d| (origin, d, reversed)))
            .collect::<Vec<_>>()
            .par_iter()
            .map(|&(origin, dir, reversed)| {
                let mut out = Vec::new();
                let mut prefix = Sequence::default();
                self.discover(
                    origin,
                    dir,
                    self.cfg.max_path_length_m,
                    self.cfg.transmission.max_crossings,
                    &mut prefix,
                    exhaustive,
                    &mut out,
                );
                if reversed {
                    for s in &mut out {
                        s.reverse();
                    }
                }
                out
            })
            .collect()
    }

    /// The discovery cell holding `position` and its centre, when cells are on and nothing lies between
    /// the two (a centre behind a wall would see another room).
    fn discovery_cell(&self, position: Vec3) -> Option<([i64; 3], Vec3)> {
        let edge = self.cfg.discovery_cell_m;
        if edge <= 0.0 {
            return None;
        }
        let key = position.0.map(|c| (c / edge).floor() as i64);
        let centre = Vec3(key.map(|k| (k as f64 + 0.5) * edge));
        let delta = centre - position;
        let distance = delta.norm();
        let clear = distance <= SURFACE_EPSILON_M
            || !self.prepared.bvh.any(position, delta * (1.0 / distance), distance);
        clear.then_some((key, centre))
    }

    /// The sequences discovered from the centre of cell `key` (sorted, distinct): from the shared table, or
    /// discovered now and kept. No lock is held while discovering, so two pulses may both discover a new
    /// cell; they find the same sequences, and the first to finish keeps them.
    fn cell_sequences(&self, key: [i64; 3], centre: Vec3, rays: &[Vec3], exhaustive: &[bool]) -> Arc<CellSequences> {
        let world = self.prepared.id;
        if let Ok(cells) = self.cells.lock() {
            if cells.world == Some(world) {
                if let Some(found) = cells.cells.get(&key) {
                    return found.clone();
                }
            }
        }
        let mut distinct: std::collections::HashSet<Sequence, std::hash::BuildHasherDefault<SequenceHasher>> =
            Default::default();
        for seqs in self.discover_all(&[(centre, false)], rays, exhaustive) {
            distinct.extend(seqs);
        }
        let mut forward: Vec<Sequence> = distinct.into_iter().collect();
        forward.sort_unstable();
        let mut reversed: Vec<Sequence> = forward
            .iter()
            .map(|s| {
                let mut s = *s;
                s.reverse();
                s
            })
            .collect();
        reversed.sort_unstable();
        let sequences = Arc::new(CellSequences { forward, reversed });
        if let Ok(mut cells) = self.cells.lock() {
            if cells.world != Some(world) {
                cells.world = Some(world);
                cells.cells.clear();
            }
            return cells.cells.entry(key).or_insert(sequences).clone();
        }
        sequences
    }

    /// Follows one discovery ray, recording every element-sequence prefix of non-exhaustive orders. At a
    /// passable wall the ray both reflects and goes on through it; the hits straight on come from one
    /// traversal ([`Context::crossing_chain`]).
    #[allow(clippy::too_many_arguments)]
    fn discover(
        &self,
        origin: Vec3,
        dir: Vec3,
        budget_m: f64,
        crossings_left: u32,
        prefix: &mut Sequence,
        exhaustive: &[bool],
        out: &mut Vec<Sequence>,
    ) {
        if prefix.len() >= self.cfg.max_order as usize || budget_m <= 0.0 {
            return;
        }
        let steps = if self.cfg.transmission.enabled {
            crossings_left as usize + 1
        } else {
            1
        };
        self.crossing_chain(origin, dir, budget_m, steps, Restart::FromHit, |i, origin, budget_m, hit| {
            let point = origin + dir * hit.distance_m;
            let element = self.element(hit.triangle);
            let remaining = budget_m - hit.distance_m;
            if element != NO_ELEMENT {
                prefix.push(element);
                if !exhaustive[prefix.len()] {
                    out.push(*prefix);
                }
                let n = self.surface_normal(hit.triangle, point);
                let reflected = dir - n * (2.0 * dir.dot(n));
                // Curved elements only reflect at first order: stop there.
                if element < SPHERE_BASE {
                    self.discover(
                        point,
                        reflected,
                        remaining,
                        crossings_left - i as u32,
                        prefix,
                        exhaustive,
                        out,
                    );
                }
                prefix.pop();
            }
            // Going on through the wall needs budget left (the straight branch of the recursion).
            remaining > 0.0
        });
    }

    /// The chain of casts along unit `dir` that a ray crossing walls makes: cast `i` from `origin_i` within
    /// `max_i` (see [`Context::cast`]), then the next from the hit on, as `restart` says; at most `steps`
    /// casts, ending after the first hit on a material that does not transmit. `visit(i, origin_i, max_i,
    /// hit)` is called in order (the hit as that cast returns it); returning false stops the chain.
    ///
    /// One BVH traversal collects the chain's candidate triangles; each cast is then replayed on them with
    /// the same ray origin and arithmetic as the cast itself (so the same hit distance to the bit). Where
    /// the replay could disagree with a real cast (two hits within a nanometre, or the nearest candidate at
    /// the edge of the collected ones) that cast is made for real.
    #[allow(clippy::too_many_arguments)]
    fn crossing_chain(
        &self,
        origin: Vec3,
        dir: Vec3,
        max_m: f64,
        steps: usize,
        restart: Restart,
        mut visit: impl FnMut(usize, Vec3, f64, Hit) -> bool,
    ) {
        const BUFFER: usize = 8;
        /// Hits closer than this are ties whose order only a real cast settles, m.
        const TIE_M: f64 = 1e-9;
        let passes = |tri: u32| self.prepared.material_transmits[self.material(tri) as usize];
        let bvh = &self.prepared.bvh;
        let mut buffer = [(0.0f64, 0u32); BUFFER];
        let k = steps.min(BUFFER);
        let start = origin + dir * SURFACE_EPSILON_M;
        // Beyond the chain's reach by a margin, so that hits at its very end are collected too.
        let reach_t = (max_m - SURFACE_EPSILON_M).max(0.0) + 1e-6;
        let (found, horizon_t) = if self.one_traversal_per_chain && k > 1 {
            bvh.nearest(start, dir, reach_t, &mut buffer[..k], |t| !passes(t), 10.0 * TIE_M)
        } else {
            (0, 0.0)
        };
        let replay = found > 0;
        // Every hit nearer than the horizon is collected; the chain's whole reach when it was not cut.
        let complete = horizon_t >= reach_t;
        let (mut ray_origin, mut ray_max, mut travelled) = (origin, max_m, 0.0);
        for i in 0..steps {
            let hit = if replay {
                let start = ray_origin + dir * SURFACE_EPSILON_M;
                let max = (ray_max - SURFACE_EPSILON_M).max(0.0);
                let mut best: Option<(f64, usize)> = None;
                let mut tie = false;
                for (j, &(_, slot)) in buffer[..found].iter().enumerate() {
                    let Some(t) = bvh.slot_hit(slot, start, dir) else { continue };
                    match best {
                        Some((bt, _)) if (t - bt).abs() < TIE_M => tie = true,
                        Some((bt, _)) if t >= bt => {}
                        _ if t <= max => {
                            tie = best.is_some_and(|(bt, _)| bt - t < TIE_M);
                            best = Some((t, j));
                        }
                        _ => {}
                    }
                }
                let uncertain = tie
                    || match best {
                        Some((_, j)) => buffer[j].0 >= horizon_t - TIE_M,
                        None => !complete,
                    };
                if uncertain {
                    self.cast(ray_origin, dir, ray_max)
                } else {
                    best.map(|(t, j)| Hit {
                        distance_m: t + SURFACE_EPSILON_M,
                        triangle: bvh.slot_triangle(buffer[j].1),
                    })
                }
            } else {
                self.cast(ray_origin, dir, ray_max)
            };
            let Some(hit) = hit else { return };
            if !visit(i, ray_origin, ray_max, hit) || !passes(hit.triangle) {
                return;
            }
            match restart {
                Restart::FromHit => {
                    ray_origin = ray_origin + dir * hit.distance_m;
                    ray_max -= hit.distance_m;
                }
                Restart::FromStart => {
                    travelled += hit.distance_m;
                    ray_origin = origin + dir * travelled;
                    ray_max = max_m - travelled;
                }
            }
        }
    }

    /// Builds and validates the specular path of `seq` to receiver `r` by image sources.
    fn specular_path(&self, seq: &[u32], r: usize) -> Option<Path> {
        let e = self.emitter_position();
        let rx = self.receiver_position(r);
        if seq.len() == 1 && seq[0] >= SPHERE_BASE {
            return self.sphere_path(seq[0] - SPHERE_BASE, r);
        }
        if seq.iter().any(|&s| s >= SPHERE_BASE) {
            return None;
        }
        let planes = &self.prepared.planes;
        let k = seq.len();
        // A `Sequence` holds at most MAX_SEQUENCE elements; a longer slice cannot come from the tracer.
        if k > MAX_SEQUENCE {
            return None;
        }
        // On the stack: most candidates fail the face test below, and a pulse tries thousands.
        // Images I_0 = E, I_j = mirror of I_{j−1} in plane j.
        let mut images = [Vec3::ZERO; MAX_SEQUENCE + 1];
        images[0] = e;
        for (j, &p) in seq.iter().enumerate() {
            images[j + 1] = planes[p as usize].mirror(images[j]);
        }
        // A valid path unfolds into the straight line from the last image to the receiver: one whose
        // image lies beyond the longest path built would be dropped below (by its length, the same
        // distance summed segment by segment, within rounding far below the margin), so it is dropped
        // before the back-trace. Nearly a quarter of a radar frame's candidates end here.
        if (rx - images[k]).norm() > self.max_length_m * (1.0 + 1e-9) {
            return None;
        }
        // Back-trace from the receiver. A reflection point on an edge or vertex that the next reflection's
        // plane shares (a dihedral or trihedral corner return at a square pose) is the limit of the paths
        // beside it: valid in exactly the plane order that stays valid when the receiver moves off the
        // edge, so that order is kept and the others, then equal to it, are not (no path is lost or doubled).
        let mut points = [Vec3::ZERO; MAX_SEQUENCE + 2];
        let points = &mut points[..k + 2];
        points[0] = e;
        points[k + 1] = rx;
        let mut triangles = [0u32; MAX_SEQUENCE];
        let degenerate = self.back_trace(seq, &images[..=k], rx, Some((&mut points[1..=k], &mut triangles[..k])))?;
        if degenerate && self.back_trace(seq, &images[..=k], rx + EDGE_PROBE_M, None) != Some(false) {
            return None;
        }
        let length: f64 = points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        if length > self.max_length_m {
            return None;
        }
        // Reflection j: incidence from the segment arriving at it (coincident reflection points, a corner
        // return on its edge, leave no segment between them; the ray then arrives along the line from the
        // previous image, which holds in every case) and its face's aperture.
        let reflection = |j: usize| {
            let (prev, q) = (points[j], points[j + 1]);
            let travelled: f64 = points[..=j + 1].windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            let plane = &planes[seq[j] as usize];
            let incoming = if q == prev { (q - images[j]).unit() } else { (q - prev).unit() };
            let cos_i = incoming.dot(plane.normal).abs().min(1.0);
            let aperture = self.cfg.finite_aperture.then(|| {
                aperture(plane, q, incoming, cos_i, travelled, length - travelled, &plane.tri_component, triangles[j], &plane.triangles)
            });
            Interaction {
                kind: InteractionKind::Specular,
                triangle: triangles[j],
                material: self.material(triangles[j]),
                incidence_rad: cos_i.acos(),
                point_m: q.0,
                inside_material_m: 0.0,
                aperture,
            }
        };
        // Under a floor, the reflections come first: a candidate whose bound, with every crossing it may
        // make at the largest factor an interface gives, is below every floor is not built (no segment
        // is cast); a built path is then kept by its own bound ([`Self::reaches_floor`]). Without one,
        // every segment must be passable before any aperture is worked out (a candidate blocked on a
        // later segment wasted the earlier ones' chords).
        let mut reflections: smallvec::SmallVec<[Interaction; 4]> = smallvec::SmallVec::new();
        if let Some((floors, peaks)) = self.floors {
            // The band (and so spreading, surfaces and apertures) is the floors' common one. The factors
            // are the ones `reaches_floor` takes from the built path, each crossing it may make at the
            // largest factor an interface gives.
            let band = &floors[0];
            let mut b = band.spreading(length);
            for j in 0..k {
                let i = reflection(j);
                let cos_i = i.incidence_rad.cos().abs();
                b *= peaks.map_or(1.0, |p| p.at(i.material, cos_i))
                    * i.aperture.map_or(1.0, |a| band.aperture_peak(&a, self.speed_m_s));
                reflections.push(i);
            }
            let crossings = if self.cfg.transmission.enabled { self.cfg.transmission.max_crossings } else { 0 };
            b *= peaks.map_or(1.0, |p| p.crossing_gain()).powi(crossings as i32 * (k as i32 + 1)) * (1.0 + 1e-9);
            let departure = self.emitter.to_local_direction((points[1] - points[0]).unit().0);
            let arrival = self.receivers[r].to_local_direction((points[k] - points[k + 1]).unit().0);
            if floors.iter().all(|f| b * f.pattern_peak(r, departure, arrival) < f.amplitude()) {
                return None;
            }
        }
        // The trace's amplitude check ([`Self::amplitude_bound`]: 1 / length times the crossings' bounds,
        // in path order) needs no aperture, so a path it would drop is not built. Same arithmetic, same
        // value: the paths kept are the same.
        let mut bound = 1.0 / length.max(1e-9); // diffuse weight and divergence are 1
        let mut crossings: [Vec<Interaction>; MAX_SEQUENCE + 1] = std::array::from_fn(|_| Vec::new());
        for (j, crossings) in crossings[..=k].iter_mut().enumerate() {
            *crossings = self.transit_with_bounds(points[j], points[j + 1], |b| bound *= b)?;
        }
        if !(bound >= self.cfg.min_relative_amplitude) {
            return None;
        }
        let mut interactions = Vec::with_capacity(k + crossings.iter().map(Vec::len).sum::<usize>());
        for j in 0..=k {
            interactions.append(&mut crossings[j]);
            if j < k {
                interactions.push(reflections.get(j).copied().unwrap_or_else(|| reflection(j)));
            }
        }
        Some(self.make_path(r, points, interactions, k as u32, 1.0, 1.0)).filter(|p| self.reaches_floor(p))
    }

    /// The reflection points of `seq` traced back from `rx` along its `images` (emitter first), written to
    /// `out` (points and triangles, in path order) when given. None when a point falls outside its face or
    /// on the wrong side of its plane; else whether a point lies on the next reflection's plane as well
    /// (within [`EDGE_TOLERANCE_M`]: an edge or vertex the planes share), which is allowed only in the
    /// exact trace (`out` given) and must be confirmed by a trace from beside the edge.
    #[inline(always)]
    fn back_trace(&self, seq: &[u32], images: &[Vec3], rx: Vec3, mut out: Option<(&mut [Vec3], &mut [u32])>) -> Option<bool> {
        let planes = &self.prepared.planes;
        let k = seq.len();
        let mut degenerate = false;
        let mut target = rx;
        for j in (0..k).rev() {
            let plane = &planes[seq[j] as usize];
            let image = images[j + 1];
            let (sa, sb) = (plane.signed_distance(target), plane.signed_distance(image));
            // On the edge, the sign of `sa` is rounding: whichever it is, the trace from beside decides.
            let q = if j + 1 < k && sa.abs() <= EDGE_TOLERANCE_M {
                if out.is_none() || sb.abs() <= EDGE_TOLERANCE_M {
                    return None;
                }
                degenerate = true;
                target
            } else if sa * sb < 0.0 {
                let t = sa / (sa - sb);
                target + (image - target) * t
            } else {
                return None;
            };
            let local = plane.locate(plane.to_2d(q), FACE_TOLERANCE_M)?;
            if let Some((points, triangles)) = out.as_mut() {
                triangles[j] = plane.triangles[local];
                points[j] = q;
            }
            target = q;
        }
        Some(degenerate)
    }

    /// First-order specular reflection off an analytic sphere, with geometric-optics divergence.
    fn sphere_path(&self, sphere: u32, r: usize) -> Option<Path> {
        let s = &self.prepared.spheres[sphere as usize];
        let e = self.emitter_position();
        let rx = self.receiver_position(r);
        if (e - s.centre).norm() <= s.radius_m || (rx - s.centre).norm() <= s.radius_m {
            return None;
        }
        // Specular point: the unit normal u bisecting the directions to emitter and receiver (fixed point).
        let mut u = ((e - s.centre).unit() + (rx - s.centre).unit()).unit();
        if u.norm() < 0.5 {
            return None; // emitter and receiver on opposite sides: forward scattering, not a reflection
        }
        for _ in 0..100 {
            let p = s.centre + u * s.radius_m;
            let next = ((e - p).unit() + (rx - p).unit()).unit();
            let change = (next - u).norm();
            u = next;
            if change < 1e-14 {
                break;
            }
        }
        let q = s.centre + u * s.radius_m;
        let (s1, s2) = ((q - e).norm(), (rx - q).norm());
        let cos_i = ((e - q).unit().dot(u)).clamp(0.0, 1.0);
        if cos_i <= 1e-6 {
            return None;
        }
        let mut interactions = self.transit(e, q)?;
        // GO principal radii of the reflected wavefront (plane of incidence and across it).
        let a = s.radius_m;
        let rho1 = 1.0 / (1.0 / s1 + 2.0 / (a * cos_i));
        let rho2 = 1.0 / (1.0 / s1 + 2.0 * cos_i / a);
        let divergence = (s1 + s2) / s1 * (rho1 * rho2 / ((rho1 + s2) * (rho2 + s2))).sqrt();
        let triangle = self
            .cast(q + u * 0.01, -u, 0.01 + s.radius_m)
            .map(|h| h.triangle)
            .filter(|t| s.triangles.contains(t))
            .unwrap_or(s.triangles[0]);
        interactions.push(Interaction {
            kind: InteractionKind::Specular,
            triangle,
            material: self.material(triangle),
            incidence_rad: cos_i.acos(),
            point_m: q.0,
            inside_material_m: 0.0,
            aperture: None,
        });
        interactions.extend(self.transit(q, rx)?);
        Some(self.make_path(r, &[e, q, rx], interactions, 1, 1.0, divergence)).filter(|p| self.keeps(p))
    }

    /// Diffuse rain of one ray of solid angle `solid_angle_sr` along world direction `dir`.
    fn diffuse_paths(&self, dir: Vec3, solid_angle_sr: f64) -> Vec<Path> {
        // Sized up front: each path below copies the ray's prefix and adds to it, and growing a copy
        // made to its length reallocates it (a third of a sonar trace's allocations).
        let max_order = self.cfg.diffuse.max_order as usize;
        let mut out = Vec::with_capacity(max_order * self.receivers.len());
        let mut points = Vec::with_capacity(max_order + 1);
        points.push(self.emitter_position());
        let mut interactions: Vec<Interaction> = Vec::with_capacity(max_order);
        // One path's points (the ray's, then a receiver): reused, make_path only reads them.
        let mut path_points = Vec::with_capacity(max_order + 2);
        let mut dir = dir;
        let mut travelled = 0.0;
        for bounce in 1..=self.cfg.diffuse.max_order {
            let origin = *points.last().expect("points start at the emitter");
            let Some(hit) = self.cast(origin, dir, self.max_length_m - travelled) else {
                break;
            };
            let q = origin + dir * hit.distance_m;
            travelled += hit.distance_m;
            let mut n = self.surface_normal(hit.triangle, q);
            if n.dot(dir) > 0.0 {
                n = -n; // the side the ray came from
            }
            let reflected = dir - n * (2.0 * dir.dot(n));
            let material = self.material(hit.triangle);
            let incidence = (-dir.dot(n)).clamp(0.0, 1.0).acos();
            points.push(q);
            if self.prepared.material_scatter_bound[material as usize] > 0.0 {
                for r in 0..self.receivers.len() {
                    let rx = self.receiver_position(r);
                    let to_rx = rx - q;
                    let r2 = to_rx.norm();
                    if r2 < 1e-6 || to_rx.dot(n) <= 0.0 {
                        continue;
                    }
                    let out_dir = to_rx * (1.0 / r2);
                    let density = self.cfg.diffuse.lobe.density_per_sr(out_dir, n, reflected);
                    if density <= 0.0 {
                        continue;
                    }
                    let Some(tail) = self.transit(q, rx) else {
                        continue;
                    };
                    let total = travelled + r2;
                    // Energy: the tube carries ΔΩ (re 1 m); the lobe sends density·ΔΩ per sr; at r2 the
                    // intensity is density·ΔΩ / r2². Amplitude = weight / total length.
                    let weight = (solid_angle_sr * density).sqrt() * total / r2;
                    let mut all = Vec::with_capacity(interactions.len() + 1 + tail.len());
                    all.extend_from_slice(&interactions);
                    all.push(Interaction {
                        kind: InteractionKind::Diffuse,
                        triangle: hit.triangle,
                        material,
                        incidence_rad: incidence,
                        point_m: q.0,
                        inside_material_m: 0.0,
                        aperture: None,
                    });
                    all.extend(tail);
                    path_points.clear();
                    path_points.extend_from_slice(&points);
                    path_points.push(rx);
                    out.push(self.make_path(r, &path_points, all, bounce, weight, 1.0));
                }
            }
            interactions.push(Interaction {
                kind: InteractionKind::Specular,
                triangle: hit.triangle,
                material,
                incidence_rad: incidence,
                point_m: q.0,
                inside_material_m: 0.0,
                aperture: None,
            });
            dir = reflected;
        }
        out
    }
}

/// A multiply-rotate hash of a [`Sequence`]'s bytes (FxHash's step), far cheaper than SipHash for these
/// short keys; used only to deduplicate, never for an order.
#[derive(Default)]
struct SequenceHasher(u64);

impl std::hash::Hasher for SequenceHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.0 = (self.0.rotate_left(5) ^ u64::from_le_bytes(word)).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
}

/// Longest element sequence (the validated bound of `max_order`).
const MAX_SEQUENCE: usize = 12;

/// An element sequence (plane / sphere ids, emitter side first) stored inline: sorting and deduplicating
/// tens of thousands of discovered sequences needs no allocation and no pointer chasing. Ordered like
/// the `Vec<u32>` of its elements (lexicographic, a prefix first): unused slots are 0, below any element,
/// and the length breaks ties.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
struct Sequence {
    elements: [u32; MAX_SEQUENCE],
    len: u8,
}

impl Sequence {
    fn from_slice(elements: &[u32]) -> Sequence {
        let mut s = Sequence::default();
        for &e in elements {
            s.push(e);
        }
        s
    }

    fn as_slice(&self) -> &[u32] {
        &self.elements[..self.len as usize]
    }

    fn len(&self) -> usize {
        self.len as usize
    }

    fn push(&mut self, e: u32) {
        self.elements[self.len as usize] = e;
        self.len += 1;
    }

    fn pop(&mut self) {
        self.len -= 1;
        self.elements[self.len as usize] = 0;
    }

    fn reverse(&mut self) {
        self.elements[..self.len as usize].reverse();
    }
}

/// All plane sequences of `seq.len()` without immediate repeats, written into `set`.
fn enumerate_sequences(
    planes: u32,
    depth: usize,
    seq: &mut Vec<u32>,
    set: &mut Vec<Sequence>,
) {
    if depth == seq.len() {
        set.push(Sequence::from_slice(seq));
        return;
    }
    for p in 0..planes {
        if depth > 0 && seq[depth - 1] == p {
            continue;
        }
        seq[depth] = p;
        enumerate_sequences(planes, depth + 1, seq, set);
    }
}

/// The finite-face Fresnel aperture of a specular reflection at `q` on `plane` (see [`FresnelAperture`]).
#[allow(clippy::too_many_arguments)]
fn aperture(
    plane: &prepared::Plane,
    q: Vec3,
    incoming: Vec3,
    cos_i: f64,
    r1: f64,
    r2: f64,
    tri_component: &[u32],
    triangle: u32,
    plane_triangles: &[u32],
) -> FresnelAperture {
    let n = plane.normal;
    let tangential = incoming - n * incoming.dot(n);
    let u = if tangential.norm() > 1e-9 {
        tangential.unit()
    } else {
        plane.e1
    };
    let v = n.cross(u);
    let p2 = plane.to_2d(q);
    let u2 = [u.dot(plane.e1), u.dot(plane.e2)];
    let v2 = [v.dot(plane.e1), v.dot(plane.e2)];
    let (mut a1, mut a2) = plane.chord(p2, u2);
    let (mut b1, mut b2) = plane.chord(p2, v2);
    // Shrink the chord rectangle to the face's area when the face is smaller than it.
    let local = plane_triangles
        .iter()
        .position(|&t| t == triangle)
        .unwrap_or(0);
    let area = plane.component_area_m2[tri_component[local] as usize];
    let rect = (a2 - a1) * (b2 - b1);
    if rect > area && rect > 0.0 {
        let s = (area / rect).sqrt();
        (a1, a2, b1, b2) = (a1 * s, a2 * s, b1 * s, b2 * s);
    }
    let inv = 1.0 / r1.max(1e-9) + 1.0 / r2.max(1e-9);
    let su = (2.0 * cos_i * cos_i * inv).sqrt();
    let sv = (2.0 * inv).sqrt();
    FresnelAperture {
        u_edges_sqrt_m: [a1 * su, a2 * su],
        v_edges_sqrt_m: [b1 * sv, b2 * sv],
    }
}
