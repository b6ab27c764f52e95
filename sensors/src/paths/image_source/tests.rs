//! Image sources against Allen–Berkley and pyroomacoustics geometry: every reflection found once, at
//! axis-aligned and oblique poses, continuous in pose, and the noise floor's order.

use crate::paths::tests::*;
use crate::paths::*;

/// Allen–Berkley image delays (with orders) of a shoebox [0, L], source s, receiver r, up to `max_order`.
fn allen_berkley(l: [f64; 3], s: [f64; 3], r: [f64; 3], max_order: i64) -> Vec<(f64, i64)> {
    let mut out = Vec::new();
    let range = -(max_order + 1)..=(max_order + 1);
    for nx in range.clone() {
        for px in 0..2 {
            for ny in range.clone() {
                for py in 0..2 {
                    for nz in range.clone() {
                        for pz in 0..2 {
                            let (n, p) = ([nx, ny, nz], [px, py, pz]);
                            let order: i64 = (0..3).map(|a| (2 * n[a] - p[a]).abs()).sum();
                            if order > max_order {
                                continue;
                            }
                            let img: Vec<f64> = (0..3)
                                .map(|a| {
                                    2.0 * n[a] as f64 * l[a] + if p[a] == 1 { -s[a] } else { s[a] }
                                })
                                .collect();
                            let dist = ((img[0] - r[0]).powi(2)
                                + (img[1] - r[1]).powi(2)
                                + (img[2] - r[2]).powi(2))
                            .sqrt();
                            out.push((dist, order));
                        }
                    }
                }
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

#[test]
fn shoebox_specular_paths_match_allen_berkley_to_order_three() {
    let l = [6.0, 4.0, 3.0];
    let (s, r) = ([1.3, 1.1, 1.2], [4.2, 2.7, 1.7]);
    let world = shoebox(l);
    let discovery_only = PathTracerConfig {
        exhaustive_sequence_limit: 0,
        discovery_rays: 4096,
        ..specular_only(3)
    };
    // Discovery shared over 1 m cells: the emitter's cell centre (1.5, 1.5, 1.5) sees every image source.
    let cells = PathTracerConfig {
        discovery_cell_m: 1.0,
        ..discovery_only.clone()
    };
    for cfg in [specular_only(3), discovery_only, cells] {
        assert_matches_image_sources(&world, l, (s, 0.3), (r, -1.0), &cfg);
    }
}

/// Traced specular paths of a shoebox against its image sources, one by one: count, length, delay and
/// order; emitter and receiver as (position, yaw in radians).
fn assert_matches_image_sources(
    world: &World,
    l: [f64; 3],
    (s, s_yaw): ([f64; 3], f64),
    (r, r_yaw): ([f64; 3], f64),
    cfg: &PathTracerConfig,
) {
    let expected: Vec<(f64, i64)> = allen_berkley(l, s, r, cfg.max_order as i64)
        .into_iter()
        .filter(|(dist, _)| *dist > 1e-3)
        .collect();
    let paths = tracer(cfg.clone()).trace(
        world,
        &Pose3::from_position_yaw(s, s_yaw),
        &[Pose3::from_position_yaw(r, r_yaw)],
        C_SOUND,
    );
    // Equal lengths (the monostatic pose has many) in order of reflection count on both sides.
    let key = |length: f64, order: i64| ((length * 1e9).round() as i64, order);
    let mut expected = expected;
    expected.sort_by_key(|&(dist, order)| key(dist, order));
    let mut paths = paths;
    paths.paths.sort_by_key(|p| key(p.length_m, p.order as i64));
    let found: Vec<(f64, u32)> = paths.paths.iter().map(|p| (p.length_m, p.order)).collect();
    assert_eq!(
        found.len(),
        expected.len(),
        "emitter {s:?}, receiver {r:?} (exhaustive limit {}): traced {found:?}\nimage sources {expected:?}",
        cfg.exhaustive_sequence_limit
    );
    for (p, (dist, order)) in paths.paths.iter().zip(&expected) {
        let err = (p.delay_s - dist / C_SOUND).abs() * FS_SONAR_HZ;
        assert!(err < 0.01, "image at {dist} m: delay off by {err} samples");
        assert!((p.length_m - dist).abs() < 1e-5, "image at {dist} m: length {} m", p.length_m);
        assert_eq!(p.order as i64, *order, "order of the image at {dist} m");
    }
}

#[test]
fn reflection_points_on_shared_edges_and_vertices_are_found_once() {
    let l = [6.0, 4.0, 3.0];
    let world = shoebox(l);
    let discovery = PathTracerConfig {
        exhaustive_sequence_limit: 0,
        discovery_rays: 4096,
        ..specular_only(3)
    };
    let cases = [
        // Emitter and ear at one height and one x: the wall–floor and wall–ceiling dihedral returns of
        // the x walls reflect on the shared edges.
        ([1.3, 2.0, 1.2], [1.3, 2.1, 1.2]),
        // Monostatic: every dihedral return reflects on its edge, every trihedral one on its vertex.
        ([1.3, 1.1, 1.2], [1.3, 1.1, 1.2]),
        // On the diagonal of the vertical corner at the origin, at one height.
        ([1.0, 1.0, 1.5], [2.0, 2.0, 1.5]),
    ];
    for (s, r) in cases {
        for cfg in [specular_only(3), discovery.clone()] {
            assert_matches_image_sources(&world, l, (s, 0.0), (r, 0.0), &cfg);
        }
    }
}

/// Traces `world` from the (emitter, ear) positions `at(step)` for steps −5..=5 (step 0 on the edge case)
/// and checks the specular path set and its spreading energy do not jump between steps.
fn assert_continuous(world: &World, case: &str, at: impl Fn(f64) -> ([f64; 3], [f64; 3], f64)) {
    let trace = |step: f64| {
        let (emitter, ear, yaw) = at(step);
        let paths = tracer(specular_only(3)).trace(
            world,
            &Pose3::from_position_yaw(emitter, yaw),
            &[Pose3::from_position_yaw(ear, yaw)],
            C_SOUND,
        );
        let energies: Vec<f64> = paths.paths.iter().map(|p| 1.0 / (p.length_m * p.length_m)).collect();
        (energies.len(), energies.iter().sum::<f64>(), energies.iter().cloned().fold(f64::INFINITY, f64::min))
    };
    let (count_at_0, energy_at_0, weakest) = trace(0.0);
    for step in -5..=5 {
        let (count, energy, _) = trace(step as f64);
        assert_eq!(count, count_at_0, "{case}: paths at step {step}");
        // A path lost or gained moves the sum by at least the weakest path's energy; the sweep's few
        // micrometres move it by under a tenth of that.
        assert!(
            (energy - energy_at_0).abs() < 0.1 * weakest,
            "{case}: energy at step {step} is {energy} against {energy_at_0} at 0 (weakest path {weakest})"
        );
    }
}

#[test]
fn corner_echo_energy_is_continuous_in_yaw_through_square_poses() {
    // A sensor square to the walls (yaw 0) with its ear 5 cm to the left of the emitter, both at one
    // height, turned through 0° in 0.01° steps.
    let square = |step: f64| {
        let emitter = [1.3, 2.0, 1.2];
        let yaw = (0.01 * step).to_radians();
        (emitter, [emitter[0] - 0.05 * yaw.sin(), emitter[1] + 0.05 * yaw.cos(), emitter[2]], yaw)
    };
    assert_continuous(&shoebox([6.0, 4.0, 3.0]), "shoebox", square);
    // A partition at x = 3 with a doorway (y 1.5–2.5 m, 2 m high): its face meets floor, ceiling and side
    // walls in dihedral corners, and the jambs and lintel are box edges.
    let mut soup = Soup::default();
    soup.cuboid([0.0; 3], [6.0, 4.0, 3.0], 0, true);
    soup.cuboid([3.0, 0.0, 0.0], [3.1, 1.5, 3.0], 0, false);
    soup.cuboid([3.0, 2.5, 0.0], [3.1, 4.0, 3.0], 0, false);
    soup.cuboid([3.0, 1.5, 2.0], [3.1, 2.5, 3.0], 0, false);
    let doorway = soup.world(vec![material("plaster", 0.05, 0.0, 3.0, 0.01)]);
    assert_continuous(&doorway, "doorway", square);
}

#[test]
fn corner_echo_energy_is_continuous_across_corner_diagonals() {
    // An L-shaped room: a solid block in one corner of a shoebox. Its face x = 3 meets the wall y = 4 in a
    // concave vertical corner at (3, 4) and its faces meet each other in a convex one at (3, 2).
    let mut soup = Soup::default();
    soup.cuboid([0.0; 3], [6.0, 4.0, 3.0], 0, true);
    soup.cuboid([3.0, 2.0, 0.0], [6.0, 4.0, 3.0], 0, false);
    let l_room = soup.world(vec![material("plaster", 0.05, 0.0, 3.0, 0.01)]);
    let across = |corner: [f64; 2]| {
        move |step: f64| {
            // Emitter and ear on the corner's diagonal at one height; the ear steps 2 µm across it. (The
            // positions are not round so that no reflection point sits on a face's outer boundary, where a
            // geometric path appears or vanishes.)
            let d = 2e-6 * step / std::f64::consts::SQRT_2;
            ([corner[0] - 1.1, corner[1] - 1.1, 1.37], [corner[0] - 1.7 + d, corner[1] - 1.7 - d, 1.37], 0.0)
        }
    };
    assert_continuous(&l_room, "L-room, concave corner", across([3.0, 4.0]));
    assert_continuous(&l_room, "L-room, convex corner", across([3.0, 2.0]));
    // A low box on the floor: emitter and ear on the diagonal of its top edge at x = 3, z = 1.
    let mut soup = Soup::default();
    soup.cuboid([0.0; 3], [6.0, 4.0, 3.0], 0, true);
    soup.cuboid([3.0, 1.5, 0.0], [4.0, 2.5, 1.0], 0, false);
    let low_box = soup.world(vec![material("plaster", 0.05, 0.0, 3.0, 0.01)]);
    let box_edge = |step: f64| {
        let d = 2e-6 * step / std::f64::consts::SQRT_2;
        ([2.5, 2.0, 1.5], [2.2 + d, 2.1, 1.8 + d], 0.0)
    };
    assert_continuous(&low_box, "box edge", box_edge);
}

#[test]
fn a_noise_floor_sets_the_order_of_shoebox_image_sources() {
    // Plaster with α = 0.05 and no scattering at every band, no apertures, isotropic patterns, still air:
    // the floor's bound of an image source of order n at distance d is exactly its amplitude √0.95ⁿ / d,
    // so the trace keeps exactly the Allen–Berkley images of order ≤ 5 at or above the floor, in order.
    let l = [6.0, 4.0, 3.0];
    let (s, r) = ([1.3, 1.1, 1.2], [4.2, 2.7, 1.7]);
    let world = shoebox(l);
    let f_hz = [40e3, 60e3];
    let iso = crate::pattern::Pattern::isotropic().at_frequencies(&f_hz);
    let amplitude = 1.0 / 11.0;
    let patterns = FloorPatterns::new(iso.clone(), vec![iso], vec![crate::pattern::PatternConfig::Isotropic; 2]);
    let floor = PathFloor::new(amplitude, patterns, f_hz.to_vec(), WaveKind::Acoustic, 0.0);
    let cfg = PathTracerConfig { finite_aperture: false, ..specular_only(5) };
    let (emitter, receiver) = (Pose3::from_position_yaw(s, 0.3), Pose3::from_position_yaw(r, -1.0));
    let all = tracer(cfg.clone()).trace(&world, &emitter, &[receiver], C_SOUND);
    let floored = tracer(cfg).leaving_out_below(floor).trace(&world, &emitter, &[receiver], C_SOUND);
    let reflection = 0.95f64.sqrt();
    let images = allen_berkley(l, s, r, 5);
    let amplitude_of = |d: f64, order: i64| reflection.powi(order as i32) / d;
    assert!(images.iter().all(|&(d, n)| (amplitude_of(d, n) / amplitude - 1.0).abs() > 1e-6), "no image on the floor");
    let expected: Vec<(f64, i64)> = images.iter().copied().filter(|&(d, n)| amplitude_of(d, n) >= amplitude).collect();
    assert_eq!(all.paths.len(), images.len(), "without a floor: every image to order 5");
    assert_eq!(floored.paths.len(), expected.len(), "with the floor: the images above it");
    // It cuts within an order: some fourth-order images stay, others go (and every fifth-order one).
    let of_order = |list: &[(f64, i64)], n: i64| list.iter().filter(|e| e.1 == n).count();
    assert!(0 < of_order(&expected, 4) && of_order(&expected, 4) < of_order(&images, 4) && of_order(&expected, 5) == 0);
    for (p, (d, n)) in floored.paths.iter().zip(&expected) {
        assert!((p.length_m - d).abs() < 1e-5 && p.order as i64 == *n, "image at {d} m, order {n}: path {} m, order {}", p.length_m, p.order);
    }
    // The kept paths are those of the trace without the floor, unchanged and in their order.
    let mut rest = all.paths.iter();
    assert!(floored.paths.iter().all(|p| rest.any(|q| q == p)));
}
