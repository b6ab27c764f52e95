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
mod config;
mod diffuse;
mod discovery;
mod image_source;
mod floor;
mod prepared;
mod fresnel;
mod transfer;
mod vec3;

#[cfg(test)]
mod tests;

pub use crate::medium::{ParameterError, WaveKind};
pub use bvh::RayCastCounts;
pub use config::{DiffuseConfig, PathTracerConfig, ScatteringLobe, TransmissionConfig};
pub use floor::{FloorPatterns, PathFloor, APERTURE_PEAK};
pub use prepared::{PrepareError, PreparedWorld};
pub use fresnel::{fresnel_e, fresnel_edge_amplitude};
pub use transfer::{path_transfer, ApertureScratch, BandTransfer, FresnelAperture, PathResponse};

use crate::Pose3;
use crate::surface::{radio_crossing, Polarization};
use echoslam_worlds::World;
use prepared::{NO_ELEMENT, SPHERE_BASE};
use rayon::prelude::*;
use std::sync::Arc;
use discovery::MAX_SEQUENCE;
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

/// Propagation path tracer: its configuration and what every trace shares, immutable once built. What
/// depends on a world lives in that world's [`PreparedWorld`] ([`PathTracer::prepare`]), which the
/// caller keeps and passes to [`PathTracer::trace_prepared`].
#[derive(Clone)]
pub struct PathTracer {
    config: PathTracerConfig,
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

    /// Whether each of `paths` (traced in `world`, prepared as `prepared`, at `speed_m_s`) reaches
    /// `floor`, into `out`: the test a trace under that floor keeps a path by, so that a sensor renders
    /// the same paths from another sensor's wider trace.
    pub fn paths_reaching(
        &self,
        prepared: &PreparedWorld,
        world: &World,
        paths: &[Path],
        floor: &PathFloor,
        speed_m_s: f64,
        out: &mut Vec<bool>,
    ) -> Result<(), TraceError> {
        let peaks = prepared.reflection_peaks_for(floor);
        out.clear();
        // A bound that is not a number (an overflowing material) keeps the path: its echo says what is wrong.
        out.extend(paths.iter().map(|p| !(floor::path_bound(floor, p, world, prepared, peaks, speed_m_s) < floor.amplitude())));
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

    /// Prepares `world` for this tracer's traces (see [`PreparedWorld`]): build it once per world and pass
    /// it to every [`PathTracer::trace_prepared`] (it also holds the discovery cells those traces fill).
    pub fn prepare(&self, world: &World) -> Result<PreparedWorld, PrepareError> {
        let mut prepared = PreparedWorld::new(world, self.config.transmission.reference_frequency_hz)?;
        prepared.reflection_peaks = self.floors().map(|f| floor::ReflectionPeaks::new(world, &f[0]));
        Ok(prepared)
    }

    /// Traces all paths from `emitter` to every receiver at `speed_m_s`, preparing `world` for this one
    /// trace (for many traces, [`PathTracer::prepare`] once and [`PathTracer::trace_prepared`]). Invalid
    /// input (non-finite poses, speed ≤ 0, inconsistent world) yields no paths: use
    /// [`PathTracer::try_trace`] to get the reason.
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
        let prepared = self.prepare(world)?;
        self.trace_prepared(&prepared, world, emitter, receivers, speed_m_s)
    }

    /// Traces with this tracer's preparation of `world` ([`PathTracer::prepare`]). Only the triangle count
    /// is checked here ([`TraceError::StalePreparation`]); [`PreparedWorld::matches`] tells whether a
    /// preparation was made from this very mesh (O(vertices), which an engine checks once per pulse).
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

}
