//! Triangle soup assembly and the solid primitives (boxes, prisms, wall slabs with door gaps), plus the
//! 2-D polygon helpers used for floor plans and clearance.
//!
//! Every face is emitted with an explicit outward direction and wound so that the right-hand normal
//! (b − a) × (c − a) points that way: out of the solid, into free space.

use crate::error::FieldError;
use crate::MaterialId;
use crate::spec::SurfaceKind;

/// A point or vector in world metres (f64 while building; the mesh stores f32).
pub(crate) type P3 = [f64; 3];

fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: P3, b: P3) -> P3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn dot(a: P3, b: P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Triangles with per-triangle material, surface kind and object index, in emission order.
#[derive(Default)]
pub(crate) struct MeshBuilder {
    pub vertices: Vec<P3>,
    pub indices: Vec<[u32; 3]>,
    pub material: Vec<MaterialId>,
    pub kind: Vec<SurfaceKind>,
    pub object: Vec<u32>,
    tag: (MaterialId, SurfaceKind, u32),
}

impl MeshBuilder {
    /// Tag every following triangle with `material`, `kind` and `object`.
    pub fn set_tag(&mut self, material: MaterialId, kind: SurfaceKind, object: u32) {
        self.tag = (material, kind, object);
    }

    fn vertex(&mut self, p: P3) -> u32 {
        self.vertices.push(p);
        (self.vertices.len() - 1) as u32
    }

    /// Emit triangle (a, b, c) as given (used for imported meshes, which carry their own winding).
    pub fn raw_triangle(&mut self, a: P3, b: P3, c: P3) {
        let n = cross(sub(b, a), sub(c, a));
        if dot(n, n) <= 1e-24 {
            return; // degenerate: no area, no normal, invisible to rays
        }
        let (ia, ib, ic) = (self.vertex(a), self.vertex(b), self.vertex(c));
        self.indices.push([ia, ib, ic]);
        self.material.push(self.tag.0);
        self.kind.push(self.tag.1);
        self.object.push(self.tag.2);
    }

    /// Emit triangle (a, b, c), flipped if needed so its normal points along `outward`.
    pub fn triangle(&mut self, a: P3, b: P3, c: P3, outward: P3) {
        if dot(cross(sub(b, a), sub(c, a)), outward) >= 0.0 {
            self.raw_triangle(a, b, c);
        } else {
            self.raw_triangle(a, c, b);
        }
    }

    /// Emit a planar convex quad given in cyclic order (either sense) as two triangles facing `outward`.
    pub fn quad(&mut self, q: [P3; 4], outward: P3) {
        self.triangle(q[0], q[1], q[2], outward);
        self.triangle(q[0], q[2], q[3], outward);
    }

    /// Emit a convex planar polygon (cyclic order) as a triangle fan facing `outward`.
    pub fn convex_polygon(&mut self, poly: &[P3], outward: P3) {
        for i in 1..poly.len().saturating_sub(1) {
            self.triangle(poly[0], poly[i], poly[i + 1], outward);
        }
    }

    /// A vertical prism over the convex footprint `footprint` (cyclic order), from `z0` to `z1`.
    /// `bottom` / `top` say whether to emit the caps (omitted where they lie on the floor or ceiling).
    pub fn prism(&mut self, footprint: &[[f64; 2]], z0: f64, z1: f64, bottom: bool, top: bool) {
        let n = footprint.len();
        let centre = centroid(footprint);
        for i in 0..n {
            let a = footprint[i];
            let b = footprint[(i + 1) % n];
            let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
            let outward = [mid[0] - centre[0], mid[1] - centre[1], 0.0];
            self.quad([[a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]], outward);
        }
        if top {
            let poly: Vec<P3> = footprint.iter().map(|p| [p[0], p[1], z1]).collect();
            self.convex_polygon(&poly, [0.0, 0.0, 1.0]);
        }
        if bottom {
            let poly: Vec<P3> = footprint.iter().map(|p| [p[0], p[1], z0]).collect();
            self.convex_polygon(&poly, [0.0, 0.0, -1.0]);
        }
    }
}

/// Mean of the vertices of a polygon.
pub(crate) fn centroid(poly: &[[f64; 2]]) -> [f64; 2] {
    let n = poly.len().max(1) as f64;
    let s = poly.iter().fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
    [s[0] / n, s[1] / n]
}

/// Footprint (counter-clockwise) of a box of size (sx, sy) centred at `c`, rotated by `yaw_rad`.
pub(crate) fn rectangle(c: [f64; 2], sx: f64, sy: f64, yaw_rad: f64) -> Vec<[f64; 2]> {
    let (s, co) = yaw_rad.sin_cos();
    [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]
        .iter()
        .map(|[u, v]| {
            let (x, y) = (u * sx, v * sy);
            [c[0] + co * x - s * y, c[1] + s * x + co * y]
        })
        .collect()
}

/// Regular polygon (counter-clockwise) with `segments` vertices on the circle of `radius` about `c`.
pub(crate) fn regular_polygon(c: [f64; 2], radius: f64, segments: u32) -> Vec<[f64; 2]> {
    (0..segments)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / segments as f64;
            [c[0] + radius * a.cos(), c[1] + radius * a.sin()]
        })
        .collect()
}

/// A wall slab: the builder input for one polyline.
pub(crate) struct WallGeometry<'a> {
    pub field: &'a str,
    pub points: &'a [[f64; 2]],
    pub closed: bool,
    pub height_m: f64,
    pub thickness_m: f64,
    /// Doors as (field path, near-edge distance, width, height).
    pub doors: Vec<(String, f64, f64, f64)>,
}

/// A run of slab between cuts: left start, left end, right start, right end (x, y) and bottom z in metres.
type SlabPiece = ([f64; 2], [f64; 2], [f64; 2], [f64; 2], f64);

/// Turning angles above this (degrees) make mitre joints too long to be meaningful.
const MAX_TURN_DEG: f64 = 150.0;

/// Emit a wall polyline as a solid slab: both faces, top, end caps (open polylines), mitred joints, and
/// door gaps (jambs, lintel soffit, lintel). Returns the footprints of its solid parts (door gaps left
/// open) for the floor plan.
pub(crate) fn wall_slab(mesh: &mut MeshBuilder, w: &WallGeometry) -> Result<Vec<Vec<[f64; 2]>>, FieldError> {
    let pts = w.points;
    let n_pts = pts.len();
    let n_seg = if w.closed { n_pts } else { n_pts - 1 };
    let half = w.thickness_m / 2.0;
    let h = w.height_m;
    // Segment directions and left normals.
    let mut dirs = Vec::with_capacity(n_seg);
    let mut lengths = Vec::with_capacity(n_seg);
    for i in 0..n_seg {
        let a = pts[i];
        let b = pts[(i + 1) % n_pts];
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if len < 1e-6 {
            return Err(FieldError::new(
                format!("{}.points[{}]", w.field, (i + 1) % n_pts),
                "repeats the previous point (zero-length segment)",
            ));
        }
        dirs.push([d[0] / len, d[1] / len]);
        lengths.push(len);
    }
    let normal = |d: [f64; 2]| [-d[1], d[0]];
    // Mitre offset vector at each point (left corner = p + m, right corner = p − m).
    let mut mitre = vec![[0.0, 0.0]; n_pts];
    for (j, m) in mitre.iter_mut().enumerate() {
        let incoming = if j > 0 { Some(j - 1) } else if w.closed { Some(n_seg - 1) } else { None };
        let outgoing = if j < n_seg { Some(j) } else { None };
        *m = match (incoming, outgoing) {
            (Some(a), Some(b)) => {
                let (na, nb) = (normal(dirs[a]), normal(dirs[b]));
                let turn = (dirs[a][0] * dirs[b][1] - dirs[a][1] * dirs[b][0])
                    .atan2(dirs[a][0] * dirs[b][0] + dirs[a][1] * dirs[b][1]);
                if turn.abs().to_degrees() > MAX_TURN_DEG {
                    return Err(FieldError::new(
                        format!("{}.points[{j}]", w.field),
                        format!("the wall turns by {:.0}° here; at most {MAX_TURN_DEG}° is allowed", turn.abs().to_degrees()),
                    ));
                }
                let s = [na[0] + nb[0], na[1] + nb[1]];
                let sl = (s[0] * s[0] + s[1] * s[1]).sqrt();
                let md = [s[0] / sl, s[1] / sl];
                let scale = half / (md[0] * na[0] + md[1] * na[1]);
                [md[0] * scale, md[1] * scale]
            }
            (None, Some(b)) | (Some(b), None) => {
                let nb = normal(dirs[b]);
                [nb[0] * half, nb[1] * half]
            }
            (None, None) => unreachable!("a wall has at least one segment"),
        };
    }
    // Assign doors to segments.
    let mut seg_start = vec![0.0; n_seg];
    for i in 1..n_seg {
        seg_start[i] = seg_start[i - 1] + lengths[i - 1];
    }
    let mut doors_of: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); n_seg];
    for (field, distance, width, door_h) in &w.doors {
        let s = seg_start.iter().rposition(|&s| s <= *distance + 1e-9).unwrap_or(0);
        let (u0, u1) = (distance - seg_start[s], distance - seg_start[s] + width);
        let a = pts[s];
        let u = dirs[s];
        let proj = |m: [f64; 2], p: [f64; 2]| (p[0] + m[0] - a[0]) * u[0] + (p[1] + m[1] - a[1]) * u[1];
        let e = (s + 1) % n_pts;
        let mi = mitre[s];
        let me = mitre[e];
        let lo = proj(mi, pts[s]).max(proj([-mi[0], -mi[1]], pts[s])).max(0.0);
        let hi = proj(me, pts[e]).min(proj([-me[0], -me[1]], pts[e])).min(lengths[s]);
        if u0 < lo - 1e-9 || u1 > hi + 1e-9 {
            return Err(FieldError::new(
                field.clone(),
                format!(
                    "door from {:.3} to {:.3} m along the wall does not fit in segment {s} (usable {:.3}..{:.3} m)",
                    distance,
                    distance + width,
                    seg_start[s] + lo,
                    seg_start[s] + hi
                ),
            ));
        }
        doors_of[s].push((u0, u1, door_h.min(h)));
    }
    let mut footprints = Vec::new();
    for s in 0..n_seg {
        let doors = &mut doors_of[s];
        doors.sort_by(|x, y| x.0.total_cmp(&y.0));
        for k in 1..doors.len() {
            if doors[k].0 < doors[k - 1].1 + 1e-6 {
                return Err(FieldError::new(
                    format!("{}.doors", w.field),
                    format!("doors overlap or touch in segment {s} (at {:.3} m)", seg_start[s] + doors[k].0),
                ));
            }
        }
        let a = pts[s];
        let e = (s + 1) % n_pts;
        let u = dirs[s];
        let nl = normal(u);
        let left = |t: f64| [a[0] + u[0] * t + nl[0] * half, a[1] + u[1] * t + nl[1] * half];
        let right = |t: f64| [a[0] + u[0] * t - nl[0] * half, a[1] + u[1] * t - nl[1] * half];
        let start_l = [a[0] + mitre[s][0], a[1] + mitre[s][1]];
        let start_r = [a[0] - mitre[s][0], a[1] - mitre[s][1]];
        let end_l = [pts[e][0] + mitre[e][0], pts[e][1] + mitre[e][1]];
        let end_r = [pts[e][0] - mitre[e][0], pts[e][1] - mitre[e][1]];
        // Pieces along the segment: (left start, left end, right start, right end, z of the bottom face).
        let mut pieces: Vec<SlabPiece> = Vec::new();
        let mut cursor_l = start_l;
        let mut cursor_r = start_r;
        for &(u0, u1, dh) in doors.iter() {
            pieces.push((cursor_l, left(u0), cursor_r, right(u0), 0.0));
            if dh < h {
                pieces.push((left(u0), left(u1), right(u0), right(u1), dh));
            }
            cursor_l = left(u1);
            cursor_r = right(u1);
        }
        pieces.push((cursor_l, end_l, cursor_r, end_r, 0.0));
        let up = |p: [f64; 2], z: f64| [p[0], p[1], z];
        let out_l = [nl[0], nl[1], 0.0];
        let out_r = [-nl[0], -nl[1], 0.0];
        for &(l0, l1, r0, r1, z0) in &pieces {
            mesh.quad([up(l0, z0), up(l1, z0), up(l1, h), up(l0, h)], out_l);
            mesh.quad([up(r0, z0), up(r1, z0), up(r1, h), up(r0, h)], out_r);
            mesh.quad([up(l0, h), up(l1, h), up(r1, h), up(r0, h)], [0.0, 0.0, 1.0]);
            if z0 > 0.0 {
                mesh.quad([up(l0, z0), up(l1, z0), up(r1, z0), up(r0, z0)], [0.0, 0.0, -1.0]);
            } else {
                footprints.push(vec![l0, l1, r1, r0]);
            }
        }
        // Jambs: the faces of the solid parts that look into each gap.
        let along = [u[0], u[1], 0.0];
        let back = [-u[0], -u[1], 0.0];
        for &(u0, u1, dh) in doors.iter() {
            mesh.quad([up(left(u0), 0.0), up(right(u0), 0.0), up(right(u0), dh), up(left(u0), dh)], along);
            mesh.quad([up(left(u1), 0.0), up(right(u1), 0.0), up(right(u1), dh), up(left(u1), dh)], back);
        }
        if !w.closed && s == 0 {
            mesh.quad([up(start_l, 0.0), up(start_r, 0.0), up(start_r, h), up(start_l, h)], back);
        }
        if !w.closed && s == n_seg - 1 {
            mesh.quad([up(end_l, 0.0), up(end_r, 0.0), up(end_r, h), up(end_l, h)], along);
        }
    }
    Ok(footprints)
}

/// Convex hull (counter-clockwise, Andrew's monotone chain) of 2-D points.
pub(crate) fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let turn = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && turn(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Signed distance in metres from `q` to polygon `poly`: positive outside, negative inside.
pub fn signed_distance_to_polygon(q: [f64; 2], poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    if n == 0 {
        return f64::INFINITY;
    }
    let mut best = f64::INFINITY;
    let mut inside = false;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let ab = [b[0] - a[0], b[1] - a[1]];
        let aq = [q[0] - a[0], q[1] - a[1]];
        let len2 = ab[0] * ab[0] + ab[1] * ab[1];
        let t = if len2 > 0.0 { ((aq[0] * ab[0] + aq[1] * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
        let d = [aq[0] - t * ab[0], aq[1] - t * ab[1]];
        best = best.min((d[0] * d[0] + d[1] * d[1]).sqrt());
        if (a[1] > q[1]) != (b[1] > q[1]) && q[0] < a[0] + (q[1] - a[1]) * ab[0] / ab[1] {
            inside = !inside;
        }
    }
    if inside {
        -best
    } else {
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn normal_of(m: &MeshBuilder, t: usize) -> P3 {
        let [a, b, c] = m.indices[t].map(|i| m.vertices[i as usize]);
        cross(sub(b, a), sub(c, a))
    }

    #[test]
    fn prism_normals_point_out_of_the_box() {
        let mut m = MeshBuilder::default();
        m.prism(&rectangle([1.0, 2.0], 2.0, 1.0, 0.3), 0.0, 1.0, true, true);
        assert_eq!(m.indices.len(), 12);
        for t in 0..m.indices.len() {
            let [a, b, c] = m.indices[t].map(|i| m.vertices[i as usize]);
            let centre = [(a[0] + b[0] + c[0]) / 3.0 - 1.0, (a[1] + b[1] + c[1]) / 3.0 - 2.0, (a[2] + b[2] + c[2]) / 3.0 - 0.5];
            assert!(dot(normal_of(&m, t), centre) > 0.0, "triangle {t} faces inward");
        }
    }

    #[test]
    fn hull_of_square_with_inner_point() {
        let h = convex_hull(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5], [0.5, 0.0]]);
        assert_eq!(h, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    }

    #[test]
    fn polygon_signed_distance() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert!((signed_distance_to_polygon([1.0, 1.5], &sq) + 0.5).abs() < 1e-12);
        assert!((signed_distance_to_polygon([3.0, 3.0], &sq) - 2f64.sqrt()).abs() < 1e-12);
        assert!((signed_distance_to_polygon([-0.25, 1.0], &sq) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn l_shaped_wall_is_mitred_and_closed() {
        let mut m = MeshBuilder::default();
        let g = WallGeometry {
            field: "walls[0]",
            points: &[[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]],
            closed: false,
            height_m: 2.5,
            thickness_m: 0.2,
            doors: vec![],
        };
        let fp = wall_slab(&mut m, &g).expect("valid wall");
        assert_eq!(fp.len(), 2);
        // Outer mitre corner of the L at (4.1, -0.1), inner at (3.9, 0.1).
        let has = |p: [f64; 2]| m.vertices.iter().any(|v| (v[0] - p[0]).abs() < 1e-12 && (v[1] - p[1]).abs() < 1e-12);
        assert!(has([4.1, -0.1]) && has([3.9, 0.1]));
        // 2 segments × (2 faces + top) + 2 end caps = 8 quads.
        assert_eq!(m.indices.len(), 16);
        // Footprint area = centreline length × thickness for a mitred joint: (4 + 3) × 0.2.
        let area: f64 = fp.iter().map(|p| shoelace(p).abs()).sum();
        assert!((area - 1.4).abs() < 1e-12);
    }

    fn shoelace(p: &[[f64; 2]]) -> f64 {
        (0..p.len()).map(|i| {
            let (a, b) = (p[i], p[(i + 1) % p.len()]);
            a[0] * b[1] - b[0] * a[1]
        }).sum::<f64>() / 2.0
    }
}
