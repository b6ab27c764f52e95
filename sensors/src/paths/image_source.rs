//! Specular paths by image sources over the merged face planes, validated face by face and segment by
//! segment, with the finite-face Fresnel aperture of each reflection; spheres reflected analytically.

use super::*;

/// The finite-face Fresnel aperture of a specular reflection at `q` on `plane` (see [`FresnelAperture`]).
#[allow(clippy::too_many_arguments)]
pub(super) fn aperture(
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

impl Context<'_> {
    /// Builds and validates the specular path of `seq` to receiver `r` by image sources.
    pub(super) fn specular_path(&self, seq: &[u32], r: usize) -> Option<Path> {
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
        // A `PlaneSequence` holds at most MAX_SEQUENCE elements; a longer slice cannot come from the tracer.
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
    pub(super) fn back_trace(&self, seq: &[u32], images: &[Vec3], rx: Vec3, mut out: Option<(&mut [Vec3], &mut [u32])>) -> Option<bool> {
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
    pub(super) fn sphere_path(&self, sphere: u32, r: usize) -> Option<Path> {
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
}

#[cfg(test)]
mod tests;
