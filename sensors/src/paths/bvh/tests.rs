use super::*;
use echoslam_worlds::World;
use parry3d::query::{Ray, RayCast};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn triangles(world: &World) -> Vec<[Vec3; 3]> {
    let v = world.mesh.vertices();
    world.mesh.indices().iter().map(|i| i.map(|k| super::super::vec3::from_parry(v[k as usize]))).collect()
}

/// Brute force over every triangle: the smallest t (the reference for the hierarchy).
fn brute_force(tris: &[[Vec3; 3]], origin: Vec3, dir: Vec3, max_t: f64) -> Option<f64> {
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
        let origin = Vec3::new(
            rng.random_range(aabb.mins.x as f64..aabb.maxs.x as f64),
            rng.random_range(aabb.mins.y as f64..aabb.maxs.y as f64),
            rng.random_range(0.05..2.9),
        );
        // Every few rays axis-aligned (zero direction components), the rest uniform on the sphere.
        let dir = if i % 7 == 0 {
            [Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, -1.0, 0.0), Vec3::new(0.0, 0.0, 1.0)][i % 3]
        } else {
            let z: f64 = rng.random_range(-1.0..1.0);
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r = (1.0 - z * z).sqrt();
            Vec3::new(r * a.cos(), r * a.sin(), z)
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
        let ray = Ray::new(super::super::vec3::to_parry(origin), super::super::vec3::to_parry(dir));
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

/// Rays from the points of a 1 m grid at two heights in Fibonacci directions, as discovery casts
/// them, against a scan of every triangle: axis-aligned walls, floors and ceilings lie in box faces,
/// and coincident triangles (objects standing on the floor, touching furniture) are hit at equal
/// distances.
#[test]
fn closest_and_nearest_do_not_depend_on_the_traversal_order() {
    for name in ["office", "corridor-loop"] {
        let world = World::bundled(name).unwrap();
        let bvh = TriangleBvh::new(&triangles(&world));
        let slots = bvh.tris.len() as u32;
        let dirs = super::super::vec3::fibonacci_sphere(96);
        let aabb = world.mesh.local_aabb();
        let (mut rays, mut ties) = (0, 0);
        for i in 0..(aabb.maxs.x - aabb.mins.x) as usize {
            for j in 0..(aabb.maxs.y - aabb.mins.y) as usize {
                // Heights off every surface (an origin in a triangle's plane is a degenerate case of
                // the triangle test).
                for z in [0.27, 1.13] {
                    let o = Vec3::new(aabb.mins.x as f64 + 0.35 + i as f64, aabb.mins.y as f64 + 0.35 + j as f64, z);
                    for d in &dirs {
                        // Every hit within reach, in (t, slot) order: the reference.
                        let mut all: Vec<(f64, u32)> =
                            (0..slots).filter_map(|s| bvh.slot_hit(s, o, *d).map(|t| (t, s))).filter(|h| h.0 <= 60.0).collect();
                        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                        rays += 1;
                        ties += all.windows(2).any(|w| w[0].0 == w[1].0) as usize;
                        // The closest: the smallest t, at equal t the lowest mesh index.
                        let want = all.first().map(|&(t, _)| {
                            let id = all.iter().take_while(|h| h.0 == t).map(|h| bvh.slot_triangle(h.1)).min().unwrap();
                            (t, id)
                        });
                        assert_eq!(bvh.closest(o, *d, 60.0), want, "{name}: closest hit from {o:?} along {d:?}");
                        // The four nearest (nothing stops the ray), in (t, slot) order.
                        let mut hits = [(0.0, 0u32); 4];
                        let (n, _) = bvh.nearest(o, *d, 60.0, &mut hits, |_| false, 0.0);
                        assert_eq!(&hits[..n], &all[..all.len().min(4)], "{name}: nearest hits from {o:?} along {d:?}");
                    }
                }
            }
        }
        // The case is there: many rays meet coincident triangles.
        assert!(ties > rays / 100, "{name}: {ties} of {rays} rays with equal-distance hits");
    }
}

#[test]
fn counts_show_logarithmic_work() {
    let world = World::bundled("office").unwrap();
    let tris = triangles(&world);
    let bvh = TriangleBvh::new(&tris);
    let mut total = RayCastCounts::default();
    let rays = super::super::vec3::fibonacci_sphere(512);
    for d in &rays {
        let (_, c) = bvh.closest_counted(Vec3::new(5.0, 6.5, 0.5), *d, 60.0);
        total.nodes += c.nodes;
        total.triangles += c.triangles;
    }
    let per_ray = total.triangles as f64 / rays.len() as f64;
    // Far fewer than the 1270 triangles a scan would test.
    assert!(per_ray < 60.0, "{per_ray} triangle tests per ray");
    assert!(total.nodes as f64 / (rays.len() as f64) < 200.0);
}
