//! Diffuse rain: a Fibonacci ray set follows specular bounces, and every hit on a scattering surface
//! sends a path to each visible receiver, weighted by the lobe and the ray's solid angle.

use super::*;



impl Context<'_> {
    /// Diffuse rain of one ray of solid angle `solid_angle_sr` along world direction `dir`.
    pub(super) fn diffuse_paths(&self, dir: Vec3, solid_angle_sr: f64) -> Vec<Path> {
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
