//! A bounding-volume hierarchy over the world's triangles in f64, for the tracer's ray casts.
//!
//! Built once per world ([`super::PreparedWorld`]) by binned surface-area heuristic; nodes are stored depth
//! first (left child right after its parent) with the split axis, and traversed nearest child first with a
//! small fixed stack. Two queries: the closest hit within a distance (discovery, diffuse rain, crossings),
//! and any hit within a distance (occlusion: stops at the first). The triangle test is parry's
//! (`local_ray_intersection_with_triangle`: two-sided, edges inclusive, hits from t = 0) in f64, so the
//! tracer's hits are exact to f64 rounding instead of f32.

use super::vec3::V3;

/// Leaves hold at most this many triangles.
const LEAF_SIZE: usize = 4;
/// SAH bins per split.
const BINS: usize = 16;
/// Traversal stack depth (the tree depth is bounded by it at build: deeper subtrees become leaves).
const STACK: usize = 64;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: [f64; 3],
    max: [f64; 3],
    /// Inner: index of the right child (the left one is the next node). Leaf: first triangle.
    index: u32,
    /// Leaf: number of triangles (> 0). Inner: 0.
    count: u32,
    /// Inner: split axis (0, 1, 2).
    axis: u32,
}

/// A ray prepared for slab tests against node boxes.
struct SlabRay {
    origin: [f64; 3],
    inverse: [f64; 3],
    negative: [bool; 3],
}

impl SlabRay {
    fn new(origin: V3, dir: V3) -> Self {
        // Zero direction components: a huge finite inverse keeps the slab products finite (no 0·∞).
        let inverse = dir.0.map(|d| 1.0 / if d.abs() < 1e-300 { 1e-300f64.copysign(d) } else { d });
        Self { origin: origin.0, inverse, negative: [inverse[0] < 0.0, inverse[1] < 0.0, inverse[2] < 0.0] }
    }

    /// Slab test: true when the ray's segment 0 ≤ t ≤ `t_max` overlaps the node's box.
    #[inline(always)]
    fn enters(&self, n: &Node, t_max: f64) -> bool {
        let mut t_in = 0.0f64;
        let mut t_out = t_max;
        for k in 0..3 {
            let (lo, hi) = if self.negative[k] { (n.max[k], n.min[k]) } else { (n.min[k], n.max[k]) };
            t_in = t_in.max((lo - self.origin[k]) * self.inverse[k]);
            t_out = t_out.min((hi - self.origin[k]) * self.inverse[k]);
        }
        t_in <= t_out
    }

    /// The children of inner node `n` (at index `node`), nearer first: the left child, the next node,
    /// holds the lower half along the split axis.
    #[inline(always)]
    fn near_far(&self, n: &Node, node: usize) -> (usize, usize) {
        if self.negative[n.axis as usize] {
            (n.index as usize, node + 1)
        } else {
            (node + 1, n.index as usize)
        }
    }
}

/// One triangle as vertex a and edges ab, ac, with its index in the world mesh.
#[derive(Clone, Copy, Debug)]
struct Tri {
    a: V3,
    ab: V3,
    ac: V3,
    n: V3,
    id: u32,
}

/// Counts of one query's work (for benchmarks: triangle tests per second).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCastCounts {
    /// Nodes whose box was tested.
    pub nodes: u32,
    /// Ray-triangle tests.
    pub triangles: u32,
}

/// The triangle BVH of one world.
#[derive(Clone, Debug, Default)]
pub(crate) struct TriangleBvh {
    nodes: Vec<Node>,
    tris: Vec<Tri>,
}

#[derive(Clone, Copy)]
struct Aabb {
    min: [f64; 3],
    max: [f64; 3],
}

impl Aabb {
    const EMPTY: Aabb = Aabb { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] };

    fn grow(&mut self, p: [f64; 3]) {
        self.merge(&Aabb { min: p, max: p });
    }

    fn merge(&mut self, o: &Aabb) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(o.min[k]);
            self.max[k] = self.max[k].max(o.max[k]);
        }
    }

    fn half_area(&self) -> f64 {
        let d = [self.max[0] - self.min[0], self.max[1] - self.min[1], self.max[2] - self.min[2]];
        if d.iter().any(|x| *x < 0.0) {
            return 0.0;
        }
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    }
}

impl TriangleBvh {
    /// The hierarchy over `triangles` (vertices in metres; index i is triangle i of the mesh).
    pub fn new(triangles: &[[V3; 3]]) -> TriangleBvh {
        let bounds: Vec<Aabb> = triangles
            .iter()
            .map(|t| {
                let mut b = Aabb::EMPTY;
                for v in t {
                    b.grow(v.0);
                }
                b
            })
            .collect();
        let centroids: Vec<[f64; 3]> = bounds.iter().map(|b| [0, 1, 2].map(|k| 0.5 * (b.min[k] + b.max[k]))).collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * triangles.len().max(1));
        if !triangles.is_empty() {
            build(&mut nodes, &mut order, 0, &bounds, &centroids, 0);
        }
        let tris = order
            .iter()
            .map(|&i| {
                let [a, b, c] = triangles[i as usize];
                let (ab, ac) = (b - a, c - a);
                Tri { a, ab, ac, n: ab.cross(ac), id: i }
            })
            .collect();
        TriangleBvh { nodes, tris }
    }

    /// Closest hit of the ray `origin + t·dir` with 0 ≤ t ≤ `max_t` (`dir` need not be unit; t is in units
    /// of |dir|): (t, triangle index).
    #[inline]
    pub fn closest(&self, origin: V3, dir: V3, max_t: f64) -> Option<(f64, u32)> {
        self.traverse::<false>(origin, dir, max_t, &mut RayCastCounts::default())
    }

    /// Whether any triangle meets the ray within 0 ≤ t ≤ `max_t`.
    #[inline]
    pub fn any(&self, origin: V3, dir: V3, max_t: f64) -> bool {
        self.traverse::<true>(origin, dir, max_t, &mut RayCastCounts::default()).is_some()
    }

    /// The `hits.len()` nearest hits of the ray within 0 ≤ t ≤ `max_t` as (t, slot), sorted by t, that lie
    /// no farther than `stop_margin` beyond the first hit on a triangle for which `stops(triangle)` holds
    /// (hits behind a blocker are not needed). Returns how many were found and the horizon: every hit
    /// with t below it is among them. A slot names a triangle for [`TriangleBvh::slot_hit`] /
    /// [`TriangleBvh::slot_triangle`]. One traversal instead of one per hit for a chain of crossings.
    pub fn nearest(
        &self,
        origin: V3,
        dir: V3,
        max_t: f64,
        hits: &mut [(f64, u32)],
        stops: impl Fn(u32) -> bool,
        stop_margin: f64,
    ) -> (usize, f64) {
        let k = hits.len();
        if self.nodes.is_empty() || max_t.is_nan() || max_t < 0.0 || k == 0 {
            return (0, max_t);
        }
        let ray = SlabRay::new(origin, dir);
        let mut count = 0usize;
        // Boxes beyond the k-th hit so far (or max_t) cannot contribute.
        let mut cut_t = max_t;
        let mut stack = [0u32; STACK];
        let mut top = 0usize;
        let mut node = 0usize;
        loop {
            let n = &self.nodes[node];
            if ray.enters(n, cut_t) {
                if n.count > 0 {
                    let first = n.index as usize;
                    for (slot, tri) in (first as u32..).zip(&self.tris[first..first + n.count as usize]) {
                        let Some(t) = ray_triangle(tri, origin, dir) else { continue };
                        if t > cut_t || (count == k && t >= hits[k - 1].0) {
                            continue;
                        }
                        // Insert after the hits of equal t (traversal order breaks ties, as in `closest`).
                        let mut at = count.min(k - 1);
                        while at > 0 && hits[at - 1].0 > t {
                            if at < k {
                                hits[at] = hits[at - 1];
                            }
                            at -= 1;
                        }
                        hits[at] = (t, slot);
                        count = (count + 1).min(k);
                        if count == k {
                            cut_t = cut_t.min(hits[k - 1].0);
                        }
                        if stops(tri.id) {
                            cut_t = cut_t.min(t + stop_margin);
                        }
                    }
                } else {
                    let (near, far) = ray.near_far(n, node);
                    stack[top] = far as u32;
                    top += 1;
                    node = near;
                    continue;
                }
            }
            if top == 0 {
                return (count, cut_t);
            }
            top -= 1;
            node = stack[top] as usize;
        }
    }

    /// t of the ray's hit on the triangle in `slot` (as [`TriangleBvh::closest`] computes it), if any.
    #[inline]
    pub fn slot_hit(&self, slot: u32, origin: V3, dir: V3) -> Option<f64> {
        ray_triangle(&self.tris[slot as usize], origin, dir)
    }

    /// The mesh triangle index of `slot`.
    #[inline]
    pub fn slot_triangle(&self, slot: u32) -> u32 {
        self.tris[slot as usize].id
    }

    /// [`TriangleBvh::closest`] counting the work done.
    pub fn closest_counted(&self, origin: V3, dir: V3, max_t: f64) -> (Option<(f64, u32)>, RayCastCounts) {
        let mut counts = RayCastCounts::default();
        let hit = self.traverse::<false>(origin, dir, max_t, &mut counts);
        (hit, counts)
    }

    #[inline]
    fn traverse<const ANY: bool>(&self, origin: V3, dir: V3, max_t: f64, counts: &mut RayCastCounts) -> Option<(f64, u32)> {
        if self.nodes.is_empty() || max_t.is_nan() || max_t < 0.0 {
            return None;
        }
        let ray = SlabRay::new(origin, dir);
        let mut best_t = max_t;
        let mut best: Option<(f64, u32)> = None;
        let mut stack = [0u32; STACK];
        let mut top = 0usize;
        let mut node = 0usize;
        loop {
            let n = &self.nodes[node];
            counts.nodes += 1;
            if ray.enters(n, best_t) {
                if n.count > 0 {
                    let first = n.index as usize;
                    for tri in &self.tris[first..first + n.count as usize] {
                        counts.triangles += 1;
                        if let Some(t) = ray_triangle(tri, origin, dir) {
                            if t <= best_t && best.is_none_or(|(bt, _)| t < bt) {
                                if ANY {
                                    return Some((t, tri.id));
                                }
                                best_t = t;
                                best = Some((t, tri.id));
                            }
                        }
                    }
                } else {
                    let (near, far) = ray.near_far(n, node);
                    stack[top] = far as u32;
                    top += 1;
                    node = near;
                    continue;
                }
            }
            if top == 0 {
                return best;
            }
            top -= 1;
            node = stack[top] as usize;
        }
    }
}

/// Builds the subtree over `order` (the triangle ids at positions `offset..` of the final order) at
/// `depth`; returns its node index.
fn build(nodes: &mut Vec<Node>, order: &mut [u32], offset: usize, bounds: &[Aabb], centroids: &[[f64; 3]], depth: usize) -> usize {
    let mut b = Aabb::EMPTY;
    let mut cb = Aabb::EMPTY;
    for &t in order.iter() {
        b.merge(&bounds[t as usize]);
        cb.grow(centroids[t as usize]);
    }
    let index = nodes.len();
    nodes.push(Node { min: b.min, max: b.max, index: offset as u32, count: order.len() as u32, axis: 0 });
    if order.len() <= LEAF_SIZE || depth + 2 >= STACK {
        return index;
    }
    // Binned SAH along the axis of largest centroid extent.
    let extent = [0, 1, 2].map(|k| cb.max[k] - cb.min[k]);
    let axis = (0..3).max_by(|&a, &c| extent[a].total_cmp(&extent[c])).unwrap_or(0);
    let split_at = if extent[axis] <= 0.0 {
        order.len() / 2
    } else {
        let scale = BINS as f64 / extent[axis];
        let bin_of = |t: u32| (((centroids[t as usize][axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
        let mut bin_bounds = [Aabb::EMPTY; BINS];
        let mut bin_count = [0usize; BINS];
        for &t in order.iter() {
            let k = bin_of(t);
            bin_bounds[k].merge(&bounds[t as usize]);
            bin_count[k] += 1;
        }
        // Cost of splitting after bin k: A_left·N_left + A_right·N_right.
        let mut right_area = [0.0; BINS];
        let mut acc = Aabb::EMPTY;
        let mut count = 0;
        let mut right_count = [0usize; BINS];
        for k in (1..BINS).rev() {
            acc.merge(&bin_bounds[k]);
            count += bin_count[k];
            right_area[k] = acc.half_area();
            right_count[k] = count;
        }
        let mut left = Aabb::EMPTY;
        let mut left_count = 0;
        let mut best = (f64::INFINITY, 0usize);
        for k in 0..BINS - 1 {
            left.merge(&bin_bounds[k]);
            left_count += bin_count[k];
            if left_count == 0 || right_count[k + 1] == 0 {
                continue;
            }
            let cost = left.half_area() * left_count as f64 + right_area[k + 1] * right_count[k + 1] as f64;
            if cost < best.0 {
                best = (cost, k);
            }
        }
        if best.0.is_finite() {
            // Partition: bins ≤ best.1 to the left (stable, for a deterministic layout).
            let (mut lo, mut hi): (Vec<u32>, Vec<u32>) = order.iter().partition(|&&t| bin_of(t) <= best.1);
            let n = lo.len();
            lo.append(&mut hi);
            order.copy_from_slice(&lo);
            n
        } else {
            order.len() / 2
        }
    };
    let split_at = if split_at == 0 || split_at == order.len() {
        // Degenerate bins (all centroids in one bin): split by the median along the axis.
        order.sort_by(|&a, &c| centroids[a as usize][axis].total_cmp(&centroids[c as usize][axis]).then(a.cmp(&c)));
        order.len() / 2
    } else {
        split_at
    };
    let (left, right) = order.split_at_mut(split_at);
    build(nodes, left, offset, bounds, centroids, depth + 1);
    let right_index = build(nodes, right, offset + split_at, bounds, centroids, depth + 1);
    nodes[index].index = right_index as u32;
    nodes[index].count = 0;
    nodes[index].axis = axis as u32;
    index
}

/// parry3d's `local_ray_intersection_with_triangle` in f64: t of the hit (two-sided, edges inclusive).
#[inline]
fn ray_triangle(tri: &Tri, origin: V3, dir: V3) -> Option<f64> {
    let n = tri.n;
    let d = n.dot(dir);
    if d == 0.0 {
        return None;
    }
    let ap = origin - tri.a;
    let t = ap.dot(n);
    if (t < 0.0 && d < 0.0) || (t > 0.0 && d > 0.0) {
        return None;
    }
    let e = -dir.cross(ap);
    let ad = d.abs();
    let (v, w) = if t < 0.0 { (-tri.ac.dot(e), tri.ab.dot(e)) } else { (tri.ac.dot(e), -tri.ab.dot(e)) };
    if v < 0.0 || v > ad || w < 0.0 || v + w > ad {
        return None;
    }
    Some(t.abs() / ad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use echoslam_worlds::World;
    use parry3d::query::{Ray, RayCast};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn triangles(world: &World) -> Vec<[V3; 3]> {
        let v = world.mesh.vertices();
        world.mesh.indices().iter().map(|i| i.map(|k| V3::from_f32(v[k as usize]))).collect()
    }

    /// Brute force over every triangle: the smallest t (the reference for the hierarchy).
    fn brute_force(tris: &[[V3; 3]], origin: V3, dir: V3, max_t: f64) -> Option<f64> {
        tris.iter()
            .filter_map(|&[a, b, c]| {
                let (ab, ac) = (b - a, c - a);
                ray_triangle(&Tri { a, ab, ac, n: ab.cross(ac), id: 0 }, origin, dir)
            })
            .filter(|t| *t <= max_t)
            .min_by(f64::total_cmp)
    }

    #[test]
    fn closest_and_any_hit_equal_brute_force_in_the_office() {
        let world = World::bundled("office").unwrap();
        let tris = triangles(&world);
        let bvh = TriangleBvh::new(&tris);
        let aabb = world.mesh.local_aabb();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut hits, mut parry_agree, n) = (0, 0, 3000);
        for i in 0..n {
            let origin = V3::new(
                rng.random_range(aabb.mins.x as f64..aabb.maxs.x as f64),
                rng.random_range(aabb.mins.y as f64..aabb.maxs.y as f64),
                rng.random_range(0.05..2.9),
            );
            // Every few rays axis-aligned (zero direction components), the rest uniform on the sphere.
            let dir = if i % 7 == 0 {
                [V3::new(1.0, 0.0, 0.0), V3::new(0.0, -1.0, 0.0), V3::new(0.0, 0.0, 1.0)][i % 3]
            } else {
                let z: f64 = rng.random_range(-1.0..1.0);
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let r = (1.0 - z * z).sqrt();
                V3::new(r * a.cos(), r * a.sin(), z)
            };
            let max_t = if i % 2 == 0 { 60.0 } else { rng.random_range(0.0..5.0) };
            let want = brute_force(&tris, origin, dir, max_t);
            let got = bvh.closest(origin, dir, max_t);
            assert_eq!(got.map(|h| h.0.to_bits()), want.map(f64::to_bits), "ray {i}: {got:?} vs {want:?}");
            assert_eq!(bvh.any(origin, dir, max_t), want.is_some(), "ray {i}: any-hit");
            if let Some((t, tri)) = got {
                hits += 1;
                // The reported triangle is hit at that distance.
                let [a, b, c] = tris[tri as usize];
                let (ab, ac) = (b - a, c - a);
                assert_eq!(ray_triangle(&Tri { a, ab, ac, n: ab.cross(ac), id: tri }, origin, dir), Some(t));
            }
            // parry3d (f32) finds the same first hit to f32 precision.
            let ray = Ray::new(origin.to_f32(), dir.to_f32());
            let p = world.mesh.cast_local_ray(&ray, max_t as f32, false).map(|t| t as f64);
            match (got, p) {
                (Some((t, _)), Some(tp)) if (t - tp).abs() < 1e-4 * (1.0 + t) => parry_agree += 1,
                (None, None) => parry_agree += 1,
                _ => {}
            }
        }
        assert!(hits > n / 3, "only {hits} of {n} rays hit");
        // Grazing rays along edges may differ between f32 and f64.
        assert!(parry_agree >= n - 3, "parry agrees on {parry_agree} of {n} rays");
    }

    #[test]
    fn counts_show_logarithmic_work() {
        let world = World::bundled("office").unwrap();
        let tris = triangles(&world);
        let bvh = TriangleBvh::new(&tris);
        let mut total = RayCastCounts::default();
        let rays = super::super::vec3::fibonacci_sphere(512);
        for d in &rays {
            let (_, c) = bvh.closest_counted(V3::new(5.0, 6.5, 0.5), *d, 60.0);
            total.nodes += c.nodes;
            total.triangles += c.triangles;
        }
        let per_ray = total.triangles as f64 / rays.len() as f64;
        // Far fewer than the 1270 triangles a scan would test.
        assert!(per_ray < 60.0, "{per_ray} triangle tests per ray");
        assert!(total.nodes as f64 / (rays.len() as f64) < 200.0);
    }
}
