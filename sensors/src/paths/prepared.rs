//! Per-world data the tracer computes once: f64 triangles, coplanar-merged face planes with 2-D polygons,
//! analytic spheres fitted to tessellated balls, and per-material flags.

use super::bvh::{RayCastCounts, TriangleBvh};
use super::vec3::{self, Vec3};
use crate::surface::{acoustic_max_scattering, radio_slab_transmission, Polarization};
use echoslam_worlds::World;
use smallvec::SmallVec;
use std::collections::HashMap;

/// Why a world cannot be traced.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PrepareError {
    #[error(
        "world `{world}`: triangle_material has {got} entries, the mesh has {expected} triangles"
    )]
    MaterialCount {
        world: String,
        got: usize,
        expected: usize,
    },
    #[error(
        "world `{world}`: triangle {triangle} uses material {material}, the table has {count}"
    )]
    MaterialIndex {
        world: String,
        triangle: usize,
        material: u16,
        count: usize,
    },
    #[error("world `{world}`: vertex {vertex} is not finite")]
    NonFiniteVertex { world: String, vertex: usize },
}

/// PlaneSequence element ids at or above this are spheres (`id - SPHERE_BASE`); below are planes.
pub(crate) const SPHERE_BASE: u32 = 1 << 30;
/// Element id of degenerate triangles (never reflect).
pub(crate) const NO_ELEMENT: u32 = u32::MAX;

/// One face plane: every triangle of the mesh lying in it (coplanar merge), with 2-D coordinates.
pub(crate) struct Plane {
    /// Unit normal (canonical sign: the largest component positive).
    pub normal: Vec3,
    /// Offset: n · x = offset for points x of the plane, m.
    pub offset_m: f64,
    pub origin: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    pub triangles: Vec<u32>,
    /// 2-D vertices of each triangle in (e1, e2) about `origin`, counter-clockwise.
    pub tri2d: Vec<[[f64; 2]; 3]>,
    /// Inward unit edge normals and offsets of each 2-D triangle: inside ⇔ n·p ≥ c for all three edges.
    pub tri_edges: Vec<[[f64; 3]; 3]>,
    /// 2-D bounds [min_x, min_y, max_x, max_y] of each triangle and (last) of the whole plane.
    pub tri_bounds: Vec<[f64; 4]>,
    pub bounds: [f64; 4],
    /// Connected component (shared edges or vertices within this plane) of each triangle.
    pub tri_component: Vec<u32>,
    /// Area of each connected component, m².
    pub component_area_m2: Vec<f64>,
}

/// A sphere recognised in the mesh (a closed tessellated ball), reflected analytically.
pub(crate) struct Sphere {
    pub centre: Vec3,
    pub radius_m: f64,
    pub triangles: Vec<u32>,
}

/// Precomputed tracing data of one world, and the discovery cells its traces fill. A tracer builds it
/// once per world ([`super::PathTracer::prepare`]); every trace with that tracer takes it by reference,
/// from any thread.
pub struct PreparedWorld {
    pub(crate) fingerprint: u64,
    /// Triangle vertices in f64, metres.
    pub(crate) tri_vertices: Vec<[Vec3; 3]>,
    /// Unit normal of each triangle from its winding (points into free space).
    pub(crate) tri_normal: Vec<Vec3>,
    /// Plane or sphere element of each triangle.
    pub(crate) tri_element: Vec<u32>,
    pub(crate) planes: Vec<Plane>,
    pub(crate) spheres: Vec<Sphere>,
    /// Upper bound of the diffuse amplitude share of each material (0: never scatters).
    pub(crate) material_scatter_bound: Vec<f64>,
    /// Whether radio waves can pass each material (1 cm slab at the reference frequency passes ≥ 1e-3).
    pub(crate) material_transmits: Vec<bool>,
    /// Ray-casting hierarchy over `tri_vertices`.
    pub(crate) bvh: TriangleBvh,
    /// The materials' largest specular reflections over the band of the tracer's floor, when it has one.
    pub(crate) reflection_peaks: Option<super::floor::ReflectionPeaks>,
    /// Sequences discovered per cell (see [`super::PathTracerConfig::discovery_cell_m`]), filled by the
    /// traces in this world.
    pub(crate) cells: std::sync::Mutex<super::discovery::DiscoveredCells>,
}

impl PreparedWorld {
    /// Prepares `world` (coplanar merge tolerance 1e-4 in normal and 0.1 mm in offset); `transmission_reference_hz`
    /// is the radio frequency at which materials are classified as passable.
    pub fn new(world: &World, transmission_reference_hz: f64) -> Result<Self, PrepareError> {
        let mesh = &world.mesh;
        let indices = mesh.indices();
        let vertices: Vec<Vec3> = mesh.vertices().iter().map(|v| vec3::from_parry(*v)).collect();
        if let Some(bad) = vertices.iter().position(|v| !v.is_finite()) {
            return Err(PrepareError::NonFiniteVertex {
                world: world.name.clone(),
                vertex: bad,
            });
        }
        if world.triangle_material.len() != indices.len() {
            return Err(PrepareError::MaterialCount {
                world: world.name.clone(),
                got: world.triangle_material.len(),
                expected: indices.len(),
            });
        }
        for (t, &m) in world.triangle_material.iter().enumerate() {
            if m as usize >= world.materials.len() {
                return Err(PrepareError::MaterialIndex {
                    world: world.name.clone(),
                    triangle: t,
                    material: m,
                    count: world.materials.len(),
                });
            }
        }
        let tri_vertices: Vec<[Vec3; 3]> = indices
            .iter()
            .map(|i| {
                [
                    vertices[i[0] as usize],
                    vertices[i[1] as usize],
                    vertices[i[2] as usize],
                ]
            })
            .collect();
        let tri_scaled_normal: Vec<Vec3> = tri_vertices
            .iter()
            .map(|[a, b, c]| (*b - *a).cross(*c - *a))
            .collect();
        let tri_normal: Vec<Vec3> = tri_scaled_normal.iter().map(|n| n.unit()).collect();

        // Canonical vertex ids by quantised position (meshes often duplicate vertices per face).
        let canonical = canonical_vertices(&vertices);
        let tri_canon: Vec<[u32; 3]> = indices
            .iter()
            .map(|i| {
                [
                    canonical[i[0] as usize],
                    canonical[i[1] as usize],
                    canonical[i[2] as usize],
                ]
            })
            .collect();

        let spheres = find_spheres(&tri_vertices, &tri_normal, &tri_canon);
        let mut tri_element = vec![NO_ELEMENT; indices.len()];
        for (s, sphere) in spheres.iter().enumerate() {
            for &t in &sphere.triangles {
                tri_element[t as usize] = SPHERE_BASE + s as u32;
            }
        }

        // Coplanar merge of the remaining triangles.
        let mut plane_of_key: HashMap<(i64, i64, i64, i64), u32> = HashMap::new();
        let mut plane_triangles: Vec<Vec<u32>> = Vec::new();
        let mut plane_normal: Vec<(Vec3, f64)> = Vec::new();
        for t in 0..indices.len() {
            if tri_element[t] != NO_ELEMENT || tri_scaled_normal[t].norm() < 1e-12 {
                continue;
            }
            let mut n = tri_normal[t];
            let largest = (0..3)
                .max_by(|&a, &b| n.0[a].abs().total_cmp(&n.0[b].abs()))
                .unwrap_or(0);
            if n.0[largest] < 0.0 {
                n = -n;
            }
            let offset = n.dot(tri_vertices[t][0]);
            let q = |x: f64, step: f64| (x / step).round() as i64;
            let key = (
                q(n.0[0], 1e-4),
                q(n.0[1], 1e-4),
                q(n.0[2], 1e-4),
                q(offset, 1e-4),
            );
            let id = *plane_of_key.entry(key).or_insert_with(|| {
                plane_triangles.push(Vec::new());
                plane_normal.push((n, offset));
                (plane_triangles.len() - 1) as u32
            });
            plane_triangles[id as usize].push(t as u32);
            tri_element[t] = id;
        }
        let planes = plane_triangles
            .into_iter()
            .zip(plane_normal)
            .map(|(tris, (n, offset))| build_plane(n, offset, tris, &tri_vertices, &tri_canon))
            .collect();

        let material_scatter_bound = world
            .materials
            .iter()
            .map(|m| {
                let radio = if m.radio.roughness_m > 0.0 { 1.0 } else { 0.0 };
                acoustic_max_scattering(&m.acoustic).max(radio).sqrt()
            })
            .collect();
        let material_transmits = world
            .materials
            .iter()
            .map(|m| {
                radio_slab_transmission(
                    &m.radio,
                    transmission_reference_hz,
                    0.0,
                    0.01,
                    Polarization::Mean,
                )
                .norm()
                    >= 1e-3
            })
            .collect();

        Ok(PreparedWorld {
            bvh: TriangleBvh::new(&tri_vertices),
            fingerprint: fingerprint(world),
            tri_vertices,
            tri_normal,
            tri_element,
            planes,
            spheres,
            material_scatter_bound,
            material_transmits,
            reflection_peaks: None,
            cells: Default::default(),
        })
    }

    /// Number of merged face planes (the image-source mirrors).
    pub fn plane_count(&self) -> usize {
        self.planes.len()
    }

    /// Number of tessellated spheres recognised and reflected analytically.
    pub fn sphere_count(&self) -> usize {
        self.spheres.len()
    }

    /// First hit of the ray from `origin_m` along `direction` (unit) within `max_m`: distance (m) and
    /// triangle index — the tracer's ray cast (f64, two-sided triangles, edges inclusive).
    pub fn cast_ray(&self, origin_m: [f64; 3], direction: [f64; 3], max_m: f64) -> Option<(f64, u32)> {
        self.bvh.closest(Vec3(origin_m), Vec3(direction), max_m)
    }

    /// [`PreparedWorld::cast_ray`] with the count of box and triangle tests it took.
    pub fn cast_ray_counted(&self, origin_m: [f64; 3], direction: [f64; 3], max_m: f64) -> (Option<(f64, u32)>, RayCastCounts) {
        self.bvh.closest_counted(Vec3(origin_m), Vec3(direction), max_m)
    }

    /// Discovery cells held and the sequences they keep (forward and reversed together).
    pub fn discovery_cells_held(&self) -> (usize, usize) {
        self.cells.lock().map(|c| (c.cells.len(), c.cells.values().map(|v| v.forward.len() + v.reversed.len()).sum())).unwrap_or((0, 0))
    }

    /// Whether this preparation was made from (an identical copy of) `world`.
    pub fn matches(&self, world: &World) -> bool {
        self.fingerprint == fingerprint(world)
    }
}

/// FNV-1a over vertex bits, indices and materials: identifies a world's geometry cheaply (O(n)).
pub(crate) fn fingerprint(world: &World) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u32| {
        h ^= x as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    for v in world.mesh.vertices() {
        eat(v.x.to_bits());
        eat(v.y.to_bits());
        eat(v.z.to_bits());
    }
    for i in world.mesh.indices() {
        eat(i[0]);
        eat(i[1]);
        eat(i[2]);
    }
    for &m in &world.triangle_material {
        eat(m as u32);
    }
    eat(world.materials.len() as u32);
    h
}

fn canonical_vertices(vertices: &[Vec3]) -> Vec<u32> {
    let mut map: HashMap<(i64, i64, i64), u32> = HashMap::new();
    vertices
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let q = |x: f64| (x / 1e-6).round() as i64;
            *map.entry((q(v.0[0]), q(v.0[1]), q(v.0[2])))
                .or_insert(i as u32)
        })
        .collect()
}

struct UnionFind(Vec<u32>);
impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind((0..n as u32).collect())
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let p = self.0[self.0[x as usize] as usize];
            self.0[x as usize] = p;
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// Labels triangles (given by canonical vertex ids) into vertex-connected components, labels 0..count.
fn components(tris: &[[u32; 3]]) -> (Vec<u32>, usize) {
    let mut uf = UnionFind::new(tris.len());
    let mut first_with_vertex: HashMap<u32, u32> = HashMap::new();
    for (t, tri) in tris.iter().enumerate() {
        for &v in tri {
            match first_with_vertex.get(&v) {
                Some(&other) => uf.union(t as u32, other),
                None => {
                    first_with_vertex.insert(v, t as u32);
                }
            }
        }
    }
    let mut label: HashMap<u32, u32> = HashMap::new();
    let labels = (0..tris.len() as u32)
        .map(|t| {
            let root = uf.find(t);
            let next = label.len() as u32;
            *label.entry(root).or_insert(next)
        })
        .collect();
    (labels, label.len())
}

fn build_plane(
    n: Vec3,
    offset_m: f64,
    triangles: Vec<u32>,
    tri_vertices: &[[Vec3; 3]],
    tri_canon: &[[u32; 3]],
) -> Plane {
    let origin = n * offset_m;
    let helper = if n.0[0].abs() < 0.9 {
        Vec3::new(1.0, 0.0, 0.0)
    } else {
        Vec3::new(0.0, 1.0, 0.0)
    };
    let e1 = helper.cross(n).unit();
    let e2 = n.cross(e1);
    let tri2d = triangles
        .iter()
        .map(|&t| {
            let p = tri_vertices[t as usize].map(|v| [(v - origin).dot(e1), (v - origin).dot(e2)]);
            let area2 = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
            if area2 < 0.0 {
                [p[0], p[2], p[1]]
            } else {
                p
            }
        })
        .collect::<Vec<_>>();
    let local: Vec<[u32; 3]> = triangles.iter().map(|&t| tri_canon[t as usize]).collect();
    let (tri_component, count) = components(&local);
    let mut component_area_m2 = vec![0.0; count];
    for (p, &c) in tri2d.iter().zip(&tri_component) {
        component_area_m2[c as usize] += 0.5
            * ((p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]))
                .abs();
    }
    let tri_edges = tri2d
        .iter()
        .map(|t| {
            [0, 1, 2].map(|i| {
                let (a, b) = (t[i], t[(i + 1) % 3]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let len = (ex * ex + ey * ey).sqrt().max(1e-300);
                // Inward normal of a counter-clockwise edge: (−ey, ex)/len.
                let (nx, ny) = (-ey / len, ex / len);
                [nx, ny, nx * a[0] + ny * a[1]]
            })
        })
        .collect();
    let tri_bounds: Vec<[f64; 4]> = tri2d
        .iter()
        .map(|t| {
            let xs = [t[0][0], t[1][0], t[2][0]];
            let ys = [t[0][1], t[1][1], t[2][1]];
            [
                xs.iter().cloned().fold(f64::INFINITY, f64::min),
                ys.iter().cloned().fold(f64::INFINITY, f64::min),
                xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
                ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            ]
        })
        .collect();
    let bounds = tri_bounds.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, t| {
            [
                b[0].min(t[0]),
                b[1].min(t[1]),
                b[2].max(t[2]),
                b[3].max(t[3]),
            ]
        },
    );
    Plane {
        normal: n,
        offset_m,
        origin,
        e1,
        e2,
        triangles,
        tri2d,
        tri_edges,
        tri_bounds,
        bounds,
        tri_component,
        component_area_m2,
    }
}

impl Plane {
    /// Signed distance of `x` from the plane along the canonical normal, m.
    #[inline]
    pub fn signed_distance(&self, x: Vec3) -> f64 {
        self.normal.dot(x) - self.offset_m
    }

    /// Mirror image of `x` in the plane.
    #[inline]
    pub fn mirror(&self, x: Vec3) -> Vec3 {
        x - self.normal * (2.0 * self.signed_distance(x))
    }

    #[inline]
    pub fn to_2d(&self, x: Vec3) -> [f64; 2] {
        let d = x - self.origin;
        [d.dot(self.e1), d.dot(self.e2)]
    }

    /// Index (into `triangles`) of a triangle of this plane containing the in-plane point `p`, with an edge
    /// tolerance of `tolerance_m`.
    pub fn locate(&self, p: [f64; 2], tolerance_m: f64) -> Option<usize> {
        let inside_bounds = |b: &[f64; 4]| {
            p[0] >= b[0] - tolerance_m
                && p[0] <= b[2] + tolerance_m
                && p[1] >= b[1] - tolerance_m
                && p[1] <= b[3] + tolerance_m
        };
        if !inside_bounds(&self.bounds) {
            return None;
        }
        (0..self.tri2d.len()).find(|&i| {
            inside_bounds(&self.tri_bounds[i])
                && self.tri_edges[i]
                    .iter()
                    .all(|e| e[0] * p[0] + e[1] * p[1] - e[2] >= -tolerance_m)
        })
    }

    /// The connected interval [t_min, t_max] (containing 0) of the line p + t·u inside the triangles of
    /// this plane, m. Used for the finite-face aperture. The crossed triangles' intervals go to a buffer on
    /// the stack (not zeroed; a line crosses few triangles): a radar frame asks for thousands of chords.
    pub fn chord(&self, p: [f64; 2], u: [f64; 2]) -> (f64, f64) {
        let mut intervals: SmallVec<[(f64, f64); 32]> = self
            .tri2d
            .iter()
            .filter(|t| !clear_of_line(t, p, u))
            .filter_map(|t| interval_in_triangle(t, p, u))
            .collect();
        closest_merged_interval(&mut intervals)
    }
}

/// Whether the three vertices of `t` lie [`CHORD_REJECT_MARGIN`] or more to one side of the line
/// p + t·u: such a triangle is not crossed, and is rejected before the edges' divisions (most of a
/// plane's triangles are far from any one line).
#[inline(always)]
fn clear_of_line(t: &[[f64; 2]; 3], p: [f64; 2], u: [f64; 2]) -> bool {
    let side = t.map(|v| u[0] * (v[1] - p[1]) - u[1] * (v[0] - p[0]));
    side.iter().all(|&s| s > CHORD_REJECT_MARGIN) || side.iter().all(|&s| s < -CHORD_REJECT_MARGIN)
}

/// The interval of the line p + t·u inside the counter-clockwise triangle `t`, if it crosses it.
#[inline(always)]
fn interval_in_triangle(t: &[[f64; 2]; 3], p: [f64; 2], u: [f64; 2]) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..3 {
        let (a, b) = (t[i], t[(i + 1) % 3]);
        // Inside: cross(b − a, x − a) ≥ 0 for a counter-clockwise triangle.
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let c0 = ex * (p[1] - a[1]) - ey * (p[0] - a[0]);
        let c1 = ex * u[1] - ey * u[0];
        if c1.abs() < 1e-15 {
            if c0 < -1e-9 {
                return None;
            }
        } else if c1 > 0.0 {
            lo = lo.max(-c0 / c1);
        } else {
            hi = hi.min(-c0 / c1);
        }
    }
    (hi > lo).then_some((lo, hi))
}

/// How far (m, for a unit direction) all three vertices of a triangle must lie on one side of a line for
/// [`Plane::chord`] to skip it: far above the edge tests' rounding and tolerances, so the chords are
/// those of testing every triangle (test).
const CHORD_REJECT_MARGIN: f64 = 1e-3;

/// Of the unions of overlapping `intervals` (gaps up to 1 µm closed), the one nearest 0, the first of
/// equals in ascending order; (0, 0) for none. Sorts `intervals` in place.
fn closest_merged_interval(intervals: &mut [(f64, f64)]) -> (f64, f64) {
    // Intervals that start together merge whatever their order, so an unstable sort gives the same.
    intervals.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut closest: Option<(f64, f64)> = None;
    let mut keep = |merged: (f64, f64)| match closest {
        Some(best) if interval_distance(merged).total_cmp(&interval_distance(best)).is_ge() => {}
        _ => closest = Some(merged),
    };
    let mut current: Option<(f64, f64)> = None;
    for &(lo, hi) in intervals.iter() {
        match current.as_mut() {
            Some(last) if lo <= last.1 + 1e-6 => last.1 = last.1.max(hi),
            _ => {
                if let Some(done) = current {
                    keep(done);
                }
                current = Some((lo, hi));
            }
        }
    }
    if let Some(done) = current {
        keep(done);
    }
    closest.unwrap_or((0.0, 0.0))
}

fn interval_distance((lo, hi): (f64, f64)) -> f64 {
    if lo <= 0.0 && hi >= 0.0 {
        0.0
    } else {
        lo.abs().min(hi.abs())
    }
}

/// Finds closed tessellated balls: vertex-connected components of ≥ 32 triangles whose vertices lie within
/// 2 % of a common radius about their centroid and whose face normals all point away from it.
fn find_spheres(
    tri_vertices: &[[Vec3; 3]],
    tri_normal: &[Vec3],
    tri_canon: &[[u32; 3]],
) -> Vec<Sphere> {
    let (labels, count) = components(tri_canon);
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); count];
    for (t, &c) in labels.iter().enumerate() {
        members[c as usize].push(t as u32);
    }
    members
        .into_iter()
        .filter(|tris| tris.len() >= 32)
        .filter_map(|tris| {
            let mut centre = Vec3::ZERO;
            let mut weight = 0.0;
            for &t in &tris {
                let [a, b, c] = tri_vertices[t as usize];
                let area = 0.5 * (b - a).cross(c - a).norm();
                centre = centre + (a + b + c) * (area / 3.0);
                weight += area;
            }
            if weight <= 0.0 {
                return None;
            }
            let centre = centre * (1.0 / weight);
            let radii: Vec<f64> = tris
                .iter()
                .flat_map(|&t| tri_vertices[t as usize].map(|v| (v - centre).norm()))
                .collect();
            let radius = radii.iter().sum::<f64>() / radii.len() as f64;
            let round = radii.iter().all(|r| (r - radius).abs() <= 0.02 * radius);
            let outward = tris.iter().all(|&t| {
                let [a, b, c] = tri_vertices[t as usize];
                tri_normal[t as usize].dot(((a + b + c) * (1.0 / 3.0) - centre).unit()) > 0.8
            });
            (round && outward && radius > 0.0).then_some(Sphere {
                centre,
                radius_m: radius,
                triangles: tris,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The chord's merge as first written: the intervals sorted (stably) into a new vector, merged into
    /// another, the nearest taken with `min_by`.
    fn merged_the_plain_way(intervals: &[(f64, f64)]) -> (f64, f64) {
        let mut intervals = intervals.to_vec();
        intervals.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for (lo, hi) in intervals {
            match merged.last_mut() {
                Some(last) if lo <= last.1 + 1e-6 => last.1 = last.1.max(hi),
                _ => merged.push((lo, hi)),
            }
        }
        merged.into_iter().min_by(|a, b| interval_distance(*a).total_cmp(&interval_distance(*b))).unwrap_or((0.0, 0.0))
    }

    #[test]
    fn merging_in_place_gives_the_plain_merge_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for round in 0..20_000 {
            let n = rng.random_range(0..12);
            // Coarse values in some rounds, so that starts coincide, intervals touch within the 1 µm
            // closing and lie at equal distances on both sides of 0.
            let value = |rng: &mut rand_chacha::ChaCha8Rng| match round % 3 {
                0 => rng.random_range(-4..=4) as f64 * 0.5,
                1 => rng.random_range(-4..=4) as f64 * 0.5 + rng.random_range(0..3) as f64 * 4e-7,
                _ => rng.random_range(-3.0..3.0),
            };
            let intervals: Vec<(f64, f64)> = (0..n)
                .map(|_| {
                    let lo = value(&mut rng);
                    (lo, lo + 0.25 + value(&mut rng).abs())
                })
                .collect();
            let want = merged_the_plain_way(&intervals);
            let got = closest_merged_interval(&mut intervals.clone());
            assert_eq!((got.0.to_bits(), got.1.to_bits()), (want.0.to_bits(), want.1.to_bits()), "{intervals:?}");
        }
    }

    #[test]
    fn chords_skipping_triangles_clear_of_the_line_are_those_of_testing_every_triangle() {
        let prepared = PreparedWorld::new(&World::bundled("office").expect("office"), 4e9).expect("prepared");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (mut lines, mut skipped, mut crossing) = (0usize, 0usize, 0usize);
        for plane in prepared.planes.iter().filter(|p| p.tri2d.len() > 1) {
            let vertices: Vec<[f64; 2]> = plane.tri2d.iter().flatten().copied().collect();
            for k in 0..60 {
                // Through a vertex, along an edge, or anywhere in the plane's bounds.
                let v = vertices[rng.random_range(0..vertices.len())];
                let w = vertices[rng.random_range(0..vertices.len())];
                let p = match k % 3 {
                    0 => v,
                    _ => {
                        let b = plane.bounds;
                        [rng.random_range(b[0]..=b[2]), rng.random_range(b[1]..=b[3])]
                    }
                };
                let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let along = [w[0] - v[0], w[1] - v[1]];
                let norm = along[0].hypot(along[1]);
                let u = if k % 3 == 1 && norm > 0.0 { [along[0] / norm, along[1] / norm] } else { [angle.cos(), angle.sin()] };
                let mut every: Vec<(f64, f64)> = plane.tri2d.iter().filter_map(|t| interval_in_triangle(t, p, u)).collect();
                let want = closest_merged_interval(&mut every);
                let got = plane.chord(p, u);
                assert_eq!((got.0.to_bits(), got.1.to_bits()), (want.0.to_bits(), want.1.to_bits()), "line {p:?} + t {u:?}");
                lines += 1;
                skipped += plane.tri2d.iter().filter(|t| clear_of_line(t, p, u)).count();
                crossing += (want != (0.0, 0.0)) as usize;
            }
        }
        assert!(lines > 1000 && crossing > lines / 2, "{lines} lines, {crossing} crossing a triangle");
        assert!(skipped > lines, "{skipped} triangles skipped on {lines} lines");
    }
}
