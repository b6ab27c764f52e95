//! A bounding-volume hierarchy over the world's triangles in f64, for the tracer's ray casts.
//!
//! Built once per world ([`super::PreparedWorld`]) as a binary tree by binned surface-area heuristic, then
//! collapsed into a four-wide tree: each node holds the boxes of up to four children side by side, so
//! that one node's four slab tests run together (one AVX2 register per coordinate) and a ray visits
//! about half as many nodes. Traversal takes the entered children nearest first from a fixed stack.
//! Three queries: the closest hit within a distance (discovery, diffuse rain, crossings), any hit within a
//! distance (occlusion: stops at the first), and the k nearest hits (chains of crossings). Hits at equal
//! distance are ordered by triangle, so no result depends on the traversal order. The triangle test is parry's
//! (`local_ray_intersection_with_triangle`: two-sided, edges inclusive, hits from t = 0) in f64, so the
//! tracer's hits are exact to f64 rounding instead of f32.

use super::vec3::Vec3;

/// Leaves hold at most this many triangles.
const LEAF_SIZE: usize = 4;
/// SAH bins per split.
const BINS: usize = 16;
/// Depth bound of the binary tree (deeper subtrees become leaves).
const MAX_DEPTH: usize = 64;
/// Children per node of the traversed tree.
const WIDTH: usize = 4;
/// Traversal stack: each node visited below the root adds at most `WIDTH − 1` entries.
const STACK: usize = (WIDTH - 1) * MAX_DEPTH + 1;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: [f64; 3],
    max: [f64; 3],
    /// Inner: index of the right child (the left one is the next node). Leaf: first triangle.
    index: u32,
    /// Leaf: number of triangles (> 0). Inner: 0.
    count: u32,
}

/// How far along the ray boxes are entered when hits up to `t` count: a little beyond t. A triangle in a
/// box's face (walls, floors, ceilings are axis-aligned) is hit at the box's entry distance, but the slab
/// test and the triangle test round differently, so the box can seem to start an ulp beyond the hit;
/// culling it at exactly t would then make the result depend on which box the traversal opened first.
#[inline(always)]
fn box_reach(t: f64) -> f64 {
    t + t * 1e-12
}

/// A node of the traversed tree: up to four children, their boxes by axis and lane.
#[derive(Clone, Copy, Debug)]
struct Node4 {
    /// Per axis, the children's box minima (an unused lane: +∞, never entered).
    min: [[f64; WIDTH]; 3],
    /// Per axis, the children's box maxima (an unused lane: −∞).
    max: [[f64; WIDTH]; 3],
    /// Per child: inner, the index of its node; leaf, its first triangle.
    index: [u32; WIDTH],
    /// Per child: leaf, its number of triangles (> 0); inner or unused, 0.
    count: [u32; WIDTH],
}

impl Node4 {
    const EMPTY: Node4 = Node4 {
        min: [[f64::INFINITY; WIDTH]; 3],
        max: [[f64::NEG_INFINITY; WIDTH]; 3],
        index: [u32::MAX; WIDTH],
        count: [0; WIDTH],
    };
}

/// A child waiting on the traversal stack: its node or triangles and the distance at which the ray
/// enters its box.
#[derive(Clone, Copy)]
struct Pending {
    index: u32,
    count: u32,
    t_in: f64,
}

/// The traversal stack, on the thread's stack and never initialised as a whole (a cast is a few hundred
/// nanoseconds; clearing its 3 KiB would cost a tenth of it).
struct Stack {
    entries: [std::mem::MaybeUninit<Pending>; STACK],
    top: usize,
}

impl Stack {
    #[inline(always)]
    fn new() -> Stack {
        Stack { entries: [const { std::mem::MaybeUninit::uninit() }; STACK], top: 0 }
    }

    #[inline(always)]
    fn push(&mut self, p: Pending) {
        self.entries[self.top].write(p);
        self.top += 1;
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<Pending> {
        if self.top == 0 {
            return None;
        }
        self.top -= 1;
        // SAFETY: every entry below `top` was written by `push` (tops only grow by writing).
        Some(unsafe { self.entries[self.top].assume_init() })
    }
}

/// A ray prepared for slab tests against node boxes.
struct SlabRay {
    origin: [f64; 3],
    inverse: [f64; 3],
    negative: [bool; 3],
}

impl SlabRay {
    fn new(origin: Vec3, dir: Vec3) -> Self {
        // Zero direction components: a huge finite inverse keeps the slab products finite (no 0·∞).
        let inverse = dir.0.map(|d| 1.0 / if d.abs() < 1e-300 { 1e-300f64.copysign(d) } else { d });
        Self { origin: origin.0, inverse, negative: [inverse[0] < 0.0, inverse[1] < 0.0, inverse[2] < 0.0] }
    }

    /// Slab tests of a node's four child boxes: per lane, the entry distance and whether the segment
    /// 0 ≤ t ≤ `t_max` overlaps the box.
    #[inline(always)]
    fn enters4(&self, n: &Node4, t_max: f64) -> ([f64; WIDTH], [bool; WIDTH]) {
        let mut t_in = [0.0f64; WIDTH];
        let mut t_out = [t_max; WIDTH];
        for k in 0..3 {
            let (lo, hi) = if self.negative[k] { (&n.max[k], &n.min[k]) } else { (&n.min[k], &n.max[k]) };
            for lane in 0..WIDTH {
                t_in[lane] = t_in[lane].max((lo[lane] - self.origin[k]) * self.inverse[k]);
                t_out[lane] = t_out[lane].min((hi[lane] - self.origin[k]) * self.inverse[k]);
            }
        }
        let mut hit = [false; WIDTH];
        for lane in 0..WIDTH {
            hit[lane] = t_in[lane] <= t_out[lane];
        }
        (t_in, hit)
    }

    /// Pushes the children of `n` that the ray enters within `t_max`, the nearest last (popped first);
    /// returns how many boxes were tested.
    #[inline(always)]
    fn push_entered(&self, n: &Node4, t_max: f64, stack: &mut Stack) -> u32 {
        let (t_in, hit) = self.enters4(n, t_max);
        // The entered lanes by decreasing entry distance (insertion sort of at most four; at equal
        // distance the lower lane comes later, so it is popped first). Unused lanes are never entered,
        // whatever the ray (a NaN origin passes every slab test).
        let mut order = [0usize; WIDTH];
        let mut entered = 0;
        for lane in 0..WIDTH {
            if !hit[lane] || n.index[lane] == u32::MAX {
                continue;
            }
            let mut at = entered;
            while at > 0 && t_in[order[at - 1]] <= t_in[lane] {
                order[at] = order[at - 1];
                at -= 1;
            }
            order[at] = lane;
            entered += 1;
        }
        for &lane in &order[..entered] {
            stack.push(Pending { index: n.index[lane], count: n.count[lane], t_in: t_in[lane] });
        }
        WIDTH as u32
    }
}

/// One triangle as vertex a and edges ab, ac, with its index in the world mesh.
#[derive(Clone, Copy, Debug)]
struct Tri {
    a: Vec3,
    ab: Vec3,
    ac: Vec3,
    n: Vec3,
    id: u32,
}

/// Counts of one query's work (for benchmarks: triangle tests per second).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCastCounts {
    /// Node boxes tested (four per node visited, side by side).
    pub nodes: u32,
    /// Ray-triangle tests.
    pub triangles: u32,
}

/// The triangle BVH of one world.
#[derive(Clone, Debug, Default)]
pub(crate) struct TriangleBvh {
    /// The four-wide tree, root first.
    nodes: Vec<Node4>,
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
    pub fn new(triangles: &[[Vec3; 3]]) -> TriangleBvh {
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
        let mut binary = Vec::with_capacity(2 * triangles.len().max(1));
        let mut nodes = Vec::new();
        if !triangles.is_empty() {
            build(&mut binary, &mut order, 0, &bounds, &centroids, 0);
            collapse(&binary, 0, &mut nodes);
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
    pub fn closest(&self, origin: Vec3, dir: Vec3, max_t: f64) -> Option<(f64, u32)> {
        self.traverse::<false>(origin, dir, max_t, &mut RayCastCounts::default())
    }

    /// Whether any triangle meets the ray within 0 ≤ t ≤ `max_t`.
    #[inline]
    pub fn any(&self, origin: Vec3, dir: Vec3, max_t: f64) -> bool {
        self.traverse::<true>(origin, dir, max_t, &mut RayCastCounts::default()).is_some()
    }

    /// The `hits.len()` nearest hits of the ray within 0 ≤ t ≤ `max_t` as (t, slot), sorted by (t, slot), that lie
    /// no farther than `stop_margin` beyond the first hit on a triangle for which `stops(triangle)` holds
    /// (hits behind a blocker are not needed). Returns how many were found and the horizon: every hit
    /// with t below it is among them. A slot names a triangle for [`TriangleBvh::slot_hit`] /
    /// [`TriangleBvh::slot_triangle`]. One traversal instead of one per hit for a chain of crossings.
    pub fn nearest(
        &self,
        origin: Vec3,
        dir: Vec3,
        max_t: f64,
        hits: &mut [(f64, u32)],
        stops: impl Fn(u32) -> bool,
        stop_margin: f64,
    ) -> (usize, f64) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked just above).
            return unsafe { self.nearest_avx2(origin, dir, max_t, hits, stops, stop_margin) };
        }
        self.nearest_portable(origin, dir, max_t, hits, stops, stop_margin)
    }

    /// [`TriangleBvh::nearest`] compiled for AVX2 (the same arithmetic: no fused multiply-adds).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn nearest_avx2(
        &self,
        origin: Vec3,
        dir: Vec3,
        max_t: f64,
        hits: &mut [(f64, u32)],
        stops: impl Fn(u32) -> bool,
        stop_margin: f64,
    ) -> (usize, f64) {
        self.nearest_portable(origin, dir, max_t, hits, stops, stop_margin)
    }

    #[inline(always)]
    fn nearest_portable(
        &self,
        origin: Vec3,
        dir: Vec3,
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
        let mut stack = Stack::new();
        ray.push_entered(&self.nodes[0], box_reach(cut_t), &mut stack);
        while let Some(p) = stack.pop() {
            if p.t_in > box_reach(cut_t) {
                continue;
            }
            if p.count == 0 {
                ray.push_entered(&self.nodes[p.index as usize], box_reach(cut_t), &mut stack);
                continue;
            }
            let first = p.index as usize;
            for (slot, tri) in (first as u32..).zip(&self.tris[first..first + p.count as usize]) {
                let Some(t) = ray_triangle(tri, origin, dir) else { continue };
                // Kept in (t, slot) order, so that equal distances do not depend on the traversal.
                if t > cut_t || (count == k && (t, slot) >= hits[k - 1]) {
                    continue;
                }
                let mut at = count.min(k - 1);
                while at > 0 && hits[at - 1] > (t, slot) {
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
        }
        (count, cut_t)
    }

    /// t of the ray's hit on the triangle in `slot` (as [`TriangleBvh::closest`] computes it), if any.
    #[inline]
    pub fn slot_hit(&self, slot: u32, origin: Vec3, dir: Vec3) -> Option<f64> {
        ray_triangle(&self.tris[slot as usize], origin, dir)
    }

    /// The mesh triangle index of `slot`.
    #[inline]
    pub fn slot_triangle(&self, slot: u32) -> u32 {
        self.tris[slot as usize].id
    }

    /// [`TriangleBvh::closest`] counting the work done.
    pub fn closest_counted(&self, origin: Vec3, dir: Vec3, max_t: f64) -> (Option<(f64, u32)>, RayCastCounts) {
        let mut counts = RayCastCounts::default();
        let hit = self.traverse::<false>(origin, dir, max_t, &mut counts);
        (hit, counts)
    }

    /// The closest (or, with `ANY`, the first found) hit; compiled for AVX2 where the processor has it, the
    /// four slab tests of a node then in one register per coordinate (the same arithmetic: no fused
    /// multiply-adds).
    #[inline]
    fn traverse<const ANY: bool>(&self, origin: Vec3, dir: Vec3, max_t: f64, counts: &mut RayCastCounts) -> Option<(f64, u32)> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked just above).
            return unsafe { self.traverse_avx2::<ANY>(origin, dir, max_t, counts) };
        }
        self.traverse_portable::<ANY>(origin, dir, max_t, counts)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn traverse_avx2<const ANY: bool>(&self, origin: Vec3, dir: Vec3, max_t: f64, counts: &mut RayCastCounts) -> Option<(f64, u32)> {
        self.traverse_portable::<ANY>(origin, dir, max_t, counts)
    }

    #[inline(always)]
    fn traverse_portable<const ANY: bool>(&self, origin: Vec3, dir: Vec3, max_t: f64, counts: &mut RayCastCounts) -> Option<(f64, u32)> {
        if self.nodes.is_empty() || max_t.is_nan() || max_t < 0.0 {
            return None;
        }
        let ray = SlabRay::new(origin, dir);
        let mut best_t = max_t;
        let mut best: Option<(f64, u32)> = None;
        let mut stack = Stack::new();
        counts.nodes += ray.push_entered(&self.nodes[0], box_reach(best_t), &mut stack);
        while let Some(p) = stack.pop() {
            if p.t_in > box_reach(best_t) {
                continue;
            }
            if p.count == 0 {
                counts.nodes += ray.push_entered(&self.nodes[p.index as usize], box_reach(best_t), &mut stack);
                continue;
            }
            let first = p.index as usize;
            for tri in &self.tris[first..first + p.count as usize] {
                counts.triangles += 1;
                if let Some(t) = ray_triangle(tri, origin, dir) {
                    // At equal distance the lower triangle index, whatever the traversal order.
                    if t <= best_t && best.is_none_or(|(bt, bid)| t < bt || (t == bt && tri.id < bid)) {
                        if ANY {
                            return Some((t, tri.id));
                        }
                        best_t = t;
                        best = Some((t, tri.id));
                    }
                }
            }
        }
        best
    }
}

/// Collapses the binary subtree at `node` into four-wide nodes appended to `out` (each node's children:
/// the binary children, the inner one with the largest box opened until there are four); returns the
/// index of its node. A binary leaf at the root becomes a node with one child.
fn collapse(binary: &[Node], node: usize, out: &mut Vec<Node4>) -> u32 {
    let inner = |k: usize| binary[k].count == 0;
    let area = |k: usize| Aabb { min: binary[k].min, max: binary[k].max }.half_area();
    let mut children = if inner(node) { vec![node + 1, binary[node].index as usize] } else { vec![node] };
    while children.len() < WIDTH {
        // The inner child with the largest box (the first of equal ones), replaced by its two children.
        let Some(at) = (0..children.len()).filter(|&i| inner(children[i])).fold(None, |best: Option<usize>, i| match best {
            Some(b) if area(children[b]) >= area(children[i]) => Some(b),
            _ => Some(i),
        }) else {
            break;
        };
        let k = children[at];
        children.splice(at..=at, [k + 1, binary[k].index as usize]);
    }
    let index = out.len();
    out.push(Node4::EMPTY);
    let mut n = Node4::EMPTY;
    for (lane, &k) in children.iter().enumerate() {
        for axis in 0..3 {
            n.min[axis][lane] = binary[k].min[axis];
            n.max[axis][lane] = binary[k].max[axis];
        }
        if inner(k) {
            n.index[lane] = collapse(binary, k, out);
        } else {
            n.index[lane] = binary[k].index;
            n.count[lane] = binary[k].count;
        }
    }
    out[index] = n;
    index as u32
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
    nodes.push(Node { min: b.min, max: b.max, index: offset as u32, count: order.len() as u32 });
    if order.len() <= LEAF_SIZE || depth + 2 >= MAX_DEPTH {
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
    index
}

/// parry3d's `local_ray_intersection_with_triangle` in f64: t of the hit (two-sided, edges inclusive).
#[inline]
fn ray_triangle(tri: &Tri, origin: Vec3, dir: Vec3) -> Option<f64> {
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
mod tests;

