//! Path tracer tests against closed forms (image sources, radar equation, Fresnel, energy balance).

use super::*;
use crate::medium::{Medium, SPEED_OF_LIGHT_M_S};
use crate::surface::{acoustic_reflection, radio_reflection, radio_slab_transmission};
use echoslam_worlds::{AcousticProperties, Material, RadioProperties};
use parry3d::math::Vector;
use parry3d::shape::TriMesh;
use rustfft::num_complex::Complex64;

pub(super) const C_SOUND: f64 = 343.0;
pub(super) const FS_RADAR_HZ: f64 = 39e9;
pub(super) const FS_SONAR_HZ: f64 = 500e3;

pub(crate) fn material(
    name: &str,
    absorption: f64,
    scattering: f64,
    eps: f64,
    sigma: f64,
) -> Material {
    Material {
        name: name.into(),
        acoustic: AcousticProperties {
            band_centres_hz: vec![20e3, 40e3, 80e3, 160e3],
            absorption: vec![absorption; 4],
            scattering: vec![scattering; 4],
        },
        radio: RadioProperties {
            relative_permittivity: eps,
            conductivity_s_per_m: sigma,
            roughness_m: 0.0,
        },
    }
}

/// Triangle soup with per-triangle materials.
#[derive(Default)]
pub(crate) struct Soup {
    vertices: Vec<Vector>,
    indices: Vec<[u32; 3]>,
    materials: Vec<u16>,
}

impl Soup {
    fn vertex(&mut self, p: [f64; 3]) -> u32 {
        self.vertices
            .push(Vector::new(p[0] as f32, p[1] as f32, p[2] as f32));
        (self.vertices.len() - 1) as u32
    }

    /// Quad a, b, c, d (counter-clockwise seen from the side its normal points to).
    pub(crate) fn quad(&mut self, a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3], m: u16) {
        let (ia, ib, ic, id) = (
            self.vertex(a),
            self.vertex(b),
            self.vertex(c),
            self.vertex(d),
        );
        self.indices.push([ia, ib, ic]);
        self.indices.push([ia, ic, id]);
        self.materials.extend([m, m]);
    }

    /// Axis-aligned box; `inward` puts normals inside (a room), else outside (a solid).
    pub(crate) fn cuboid(&mut self, lo: [f64; 3], hi: [f64; 3], m: u16, inward: bool) {
        let p = |x: usize, y: usize, z: usize| {
            [
                if x == 0 { lo[0] } else { hi[0] },
                if y == 0 { lo[1] } else { hi[1] },
                if z == 0 { lo[2] } else { hi[2] },
            ]
        };
        // Each face counter-clockwise seen from outside.
        let faces = [
            [p(0, 0, 0), p(0, 0, 1), p(0, 1, 1), p(0, 1, 0)], // −x
            [p(1, 0, 0), p(1, 1, 0), p(1, 1, 1), p(1, 0, 1)], // +x
            [p(0, 0, 0), p(1, 0, 0), p(1, 0, 1), p(0, 0, 1)], // −y
            [p(0, 1, 0), p(0, 1, 1), p(1, 1, 1), p(1, 1, 0)], // +y
            [p(0, 0, 0), p(0, 1, 0), p(1, 1, 0), p(1, 0, 0)], // −z
            [p(0, 0, 1), p(1, 0, 1), p(1, 1, 1), p(0, 1, 1)], // +z
        ];
        for [a, b, c, d] in faces {
            if inward {
                self.quad(a, d, c, b, m);
            } else {
                self.quad(a, b, c, d, m);
            }
        }
    }

    /// UV sphere of `radius` about `centre` (normals outward), vertices exactly on the sphere.
    pub(crate) fn sphere(&mut self, centre: [f64; 3], radius: f64, m: u16) {
        let (n_lon, n_lat) = (48, 24);
        let point = |i: usize, j: usize| {
            let theta = std::f64::consts::PI * j as f64 / n_lat as f64;
            let phi = 2.0 * std::f64::consts::PI * i as f64 / n_lon as f64;
            [
                centre[0] + radius * theta.sin() * phi.cos(),
                centre[1] + radius * theta.sin() * phi.sin(),
                centre[2] + radius * theta.cos(),
            ]
        };
        for j in 0..n_lat {
            for i in 0..n_lon {
                let (a, b, c, d) = (
                    point(i, j),
                    point(i, j + 1),
                    point(i + 1, j + 1),
                    point(i + 1, j),
                );
                let (ia, ib, ic, id) = (
                    self.vertex(a),
                    self.vertex(b),
                    self.vertex(c),
                    self.vertex(d),
                );
                if j > 0 {
                    self.indices.push([ia, ib, id]);
                    self.materials.push(m);
                }
                if j + 1 < n_lat {
                    self.indices.push([ib, ic, id]);
                    self.materials.push(m);
                }
            }
        }
    }

    pub(crate) fn world(self, materials: Vec<Material>) -> World {
        World::from_parts(
            "test",
            TriMesh::new(self.vertices, self.indices).expect("non-empty test mesh"),
            self.materials,
            materials,
        )
    }
}

pub(super) fn tracer(cfg: PathTracerConfig) -> PathTracer {
    PathTracer::new(cfg).expect("valid config")
}

pub(super) fn specular_only(max_order: u32) -> PathTracerConfig {
    PathTracerConfig {
        max_order,
        diffuse: DiffuseConfig {
            enabled: false,
            ..DiffuseConfig::default()
        },
        ..PathTracerConfig::default()
    }
}

pub(super) fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

pub(super) fn still_air() -> Medium {
    Medium {
        air_absorption: false,
        ..Medium::default()
    }
}

#[test]
fn single_large_wall_monostatic_delay_and_amplitude() {
    // Wall x = d, 200 m × 200 m, normal facing the sensor at the origin.
    let brick = material("brick", 0.1, 0.2, 4.5, 0.02);
    let medium = still_air();
    for d in [0.5, 1.0, 2.0, 4.0, 8.0] {
        let mut soup = Soup::default();
        soup.quad(
            [d, -100.0, -100.0],
            [d, 100.0, -100.0],
            [d, 100.0, 100.0],
            [d, -100.0, 100.0],
            0,
        );
        let world = soup.world(vec![brick.clone()]);
        let pose = Pose3::from_position_yaw([0.0, 0.0, 0.0], 0.0);
        for (wave, fs, f_hz) in [
            (WaveKind::Radio, FS_RADAR_HZ, 7.3e9),
            (WaveKind::Acoustic, FS_SONAR_HZ, 40e3),
        ] {
            let c = medium.speed_m_s(wave);
            let paths = tracer(specular_only(1)).trace(&world, &pose, &[pose], c);
            assert_eq!(
                paths.paths.len(),
                1,
                "d = {d}: one echo, no direct path when co-located"
            );
            let p = &paths.paths[0];
            let sample_error = (p.delay_s - 2.0 * d / c).abs() * fs;
            assert!(
                sample_error < 0.1,
                "{wave:?} d = {d}: delay off by {sample_error} samples"
            );
            let r = match wave {
                WaveKind::Acoustic => acoustic_reflection(&brick.acoustic, f_hz).specular,
                WaveKind::Radio => {
                    radio_reflection(&brick.radio, f_hz, 0.0, Polarization::Mean).norm()
                }
            };
            let h = path_transfer(p, &world, &medium, wave, f_hz).norm();
            let err_db = (db(h) - db(r / (2.0 * d))).abs();
            assert!(
                err_db < 0.2,
                "{wave:?} d = {d}: |H| = {h}, R/(2d) = {}, {err_db} dB",
                r / (2.0 * d)
            );
            assert!(
                (p.departure_local[0] - 1.0).abs() < 1e-9
                    && (p.arrival_local[0] - 1.0).abs() < 1e-9
            );
        }
    }
}

pub(super) fn shoebox(l: [f64; 3]) -> World {
    let mut soup = Soup::default();
    soup.cuboid([0.0; 3], l, 0, true);
    soup.world(vec![material("plaster", 0.05, 0.0, 3.0, 0.01)])
}

#[test]
fn obstacle_removes_the_first_order_wall_path() {
    let l = [6.0, 4.0, 3.0];
    let sensor = Pose3::from_position_yaw([1.0, 2.0, 1.5], 0.0);
    let has_far_wall_echo = |world: &World| {
        tracer(specular_only(1))
            .trace(world, &sensor, &[sensor], C_SOUND)
            .paths
            .iter()
            .any(|p| p.order == 1 && (p.interactions[0].point_m[0] - 6.0).abs() < 1e-6)
    };
    let mut soup = Soup::default();
    soup.cuboid([0.0; 3], l, 0, true);
    let empty = soup.world(vec![material("plaster", 0.05, 0.0, 3.0, 0.01)]);
    assert!(has_far_wall_echo(&empty));
    let mut soup = Soup::default();
    soup.cuboid([0.0; 3], l, 0, true);
    soup.cuboid([3.0, 1.5, 1.0], [3.5, 2.5, 2.0], 0, false);
    let blocked = soup.world(vec![material("plaster", 0.05, 0.0, 3.0, 0.01)]);
    assert!(
        !has_far_wall_echo(&blocked),
        "the box must hide the far wall"
    );
    let paths = tracer(specular_only(1)).trace(&blocked, &sensor, &[sensor], C_SOUND);
    // The box's own face at x = 3 now echoes at 2 × 2 m; the near wall at x = 0 still does at 2 × 1 m.
    assert!(paths.paths.iter().any(|p| (p.length_m - 4.0).abs() < 1e-6));
    assert!(paths.paths.iter().any(|p| (p.length_m - 2.0).abs() < 1e-6));
}

pub(super) fn metal() -> Material {
    material("steel", 0.02, 0.0, 1.0, 1e7)
}

#[test]
fn radar_plate_follows_the_radar_equation() {
    let f_hz = 7.3e9;
    let lambda = SPEED_OF_LIGHT_M_S / f_hz;
    let side = 0.1;
    let area = side * side;
    let sigma = 4.0 * std::f64::consts::PI * area * area / (lambda * lambda);
    let mut soup = Soup::default();
    soup.cuboid(
        [0.0, -side / 2.0, -side / 2.0],
        [0.002, side / 2.0, side / 2.0],
        0,
        false,
    );
    let world = soup.world(vec![metal()]);
    let mut levels = Vec::new();
    for range in [3.0, 5.0, 8.0, 12.0] {
        let pose = Pose3::from_position_yaw([-range, 0.0, 0.0], 0.0);
        let paths = tracer(specular_only(1)).trace(&world, &pose, &[pose], SPEED_OF_LIGHT_M_S);
        assert_eq!(paths.paths.len(), 1, "one plate echo at {range} m");
        let h = path_transfer(
            &paths.paths[0],
            &world,
            &Medium::default(),
            WaveKind::Radio,
            f_hz,
        )
        .norm();
        // Radar equation re 1 m: |H|² = σ / (4π R⁴).
        let expected = (sigma / (4.0 * std::f64::consts::PI)).sqrt() / (range * range);
        let err = (db(h) - db(expected)).abs();
        assert!(
            err < 1.0,
            "plate at {range} m: {:.2} dB vs σ/R⁴ {:.2} dB",
            db(h),
            db(expected)
        );
        levels.push(db(h) + 40.0 * range.log10());
    }
    // Power ∝ R⁻⁴: the range-compensated level is flat.
    let spread = levels.iter().cloned().fold(f64::MIN, f64::max)
        - levels.iter().cloned().fold(f64::MAX, f64::min);
    assert!(
        spread < 1.0,
        "range-compensated plate level spread {spread} dB"
    );
}

#[test]
fn radar_sphere_follows_the_optical_cross_section() {
    let f_hz = 7.3e9;
    let a = 0.2;
    let mut soup = Soup::default();
    soup.sphere([0.0, 0.0, 0.0], a, 0);
    let world = soup.world(vec![metal()]);
    let prepared = tracer(specular_only(1))
        .prepare(&world)
        .expect("valid world");
    assert_eq!(prepared.sphere_count(), 1);
    let sigma = std::f64::consts::PI * a * a;
    for range in [3.0, 5.0, 8.0, 12.0] {
        let pose = Pose3::from_position_yaw([-range, 0.3, 0.2], 0.0);
        let paths = tracer(specular_only(1)).trace(&world, &pose, &[pose], SPEED_OF_LIGHT_M_S);
        assert_eq!(paths.paths.len(), 1, "one sphere echo at {range} m");
        let p = &paths.paths[0];
        let r_centre = (range * range + 0.09 + 0.04f64).sqrt();
        assert!(
            (p.length_m - 2.0 * (r_centre - a)).abs() < 1e-6,
            "specular point on the sphere: {} vs {}",
            p.length_m,
            2.0 * (r_centre - a)
        );
        let h = path_transfer(p, &world, &Medium::default(), WaveKind::Radio, f_hz).norm();
        let expected = (sigma / (4.0 * std::f64::consts::PI)).sqrt() / (r_centre * r_centre);
        let err = (db(h) - db(expected)).abs();
        assert!(
            err < 1.0,
            "sphere at {range} m: {:.2} dB vs σ/R⁴ {:.2} dB",
            db(h),
            db(expected)
        );
    }
}

pub(super) fn partition_world(thickness: f64, m: Material) -> World {
    let mut soup = Soup::default();
    soup.cuboid([2.0, -5.0, -5.0], [2.0 + thickness, 5.0, 5.0], 0, false);
    soup.world(vec![m])
}

#[test]
fn drywall_passes_a_transmitted_path_and_metal_blocks() {
    let tx = Pose3::from_position_yaw([0.0, 0.0, 0.0], 0.0);
    let rx = Pose3::from_position_yaw([4.0, 0.0, 0.0], std::f64::consts::PI);
    let radar = PathTracerConfig {
        transmission: TransmissionConfig {
            enabled: true,
            ..TransmissionConfig::default()
        },
        ..specular_only(1)
    };
    let drywall = material("drywall", 0.05, 0.0, 2.9, 0.03);
    let world = partition_world(0.0125, drywall.clone());
    let paths = tracer(radar.clone()).trace(&world, &tx, &[rx], SPEED_OF_LIGHT_M_S);
    let through: Vec<&Path> = paths.paths.iter().filter(|p| p.order == 0).collect();
    assert_eq!(through.len(), 1, "a transmitted direct path");
    let p = through[0];
    assert_eq!(p.interactions.len(), 2);
    assert!(p
        .interactions
        .iter()
        .all(|i| i.kind == InteractionKind::Transmission));
    assert!((p.interactions[0].inside_material_m - 0.0125).abs() < 1e-5);
    let f = 7.3e9;
    let h = path_transfer(p, &world, &Medium::default(), WaveKind::Radio, f);
    let expected =
        radio_slab_transmission(&drywall.radio, f, 0.0, 0.0125, Polarization::Mean) / 4.0;
    assert!(
        (h - expected).norm() < 1e-4 * expected.norm(),
        "{h} vs {expected} (f32 mesh thickness)"
    );
    // Without transmission the wall blocks; sound never passes.
    let blocked = tracer(specular_only(1)).trace(&world, &tx, &[rx], SPEED_OF_LIGHT_M_S);
    assert!(blocked.paths.iter().all(|p| p.order > 0));
    assert_eq!(
        path_transfer(p, &world, &Medium::default(), WaveKind::Acoustic, 40e3).norm(),
        0.0
    );
    // A 2 mm steel sheet blocks.
    let sheet = partition_world(0.002, metal());
    let paths = tracer(radar).trace(&sheet, &tx, &[rx], SPEED_OF_LIGHT_M_S);
    assert!(
        paths.paths.iter().all(|p| p.order > 0),
        "metal passes nothing"
    );
    assert!(paths.paths.iter().all(|p| p
        .interactions
        .iter()
        .all(|i| i.kind != InteractionKind::Transmission)));
}

/// A shoebox room with a table, a cabinet and a pillar-like box: several thousand triangles when
/// `subdivide` splits faces.
pub(crate) fn furnished_room() -> World {
    let mut soup = Soup::default();
    soup.cuboid([0.0; 3], [7.0, 5.0, 3.0], 0, true);
    soup.cuboid([2.0, 1.0, 0.0], [3.2, 1.8, 0.75], 1, false);
    soup.cuboid([5.5, 3.8, 0.0], [6.8, 4.8, 2.0], 1, false);
    soup.cuboid([4.0, 0.5, 0.0], [4.4, 0.9, 3.0], 0, false);
    soup.sphere([1.5, 3.5, 1.0], 0.25, 2);
    soup.world(vec![
        material("plaster", 0.05, 0.1, 3.0, 0.01),
        material("wood", 0.15, 0.3, 2.0, 0.05),
        metal(),
    ])
}

#[test]
fn reciprocity_swapping_emitter_and_receiver() {
    let world = furnished_room();
    let a = Pose3::from_position_yaw([1.1, 1.3, 1.2], 0.4);
    let b = Pose3::from_position_yaw([5.2, 2.9, 1.6], 2.0);
    let medium = Medium::default();
    for cfg in [
        specular_only(3),
        PathTracerConfig {
            exhaustive_sequence_limit: 8,
            discovery_rays: 2048,
            ..specular_only(3)
        },
    ] {
        let t = tracer(cfg);
        let ab = t.trace(&world, &a, &[b], C_SOUND);
        let ba = t.trace(&world, &b, &[a], C_SOUND);
        assert!(
            ab.paths.len() > 20,
            "a furnished room has many paths: {}",
            ab.paths.len()
        );
        assert_eq!(ab.paths.len(), ba.paths.len());
        for (p, q) in ab.paths.iter().zip(&ba.paths) {
            assert!(
                (p.length_m - q.length_m).abs() < 1e-9,
                "{} vs {}",
                p.length_m,
                q.length_m
            );
            for f in [25e3, 60e3] {
                let (hp, hq) = (
                    path_transfer(p, &world, &medium, WaveKind::Acoustic, f),
                    path_transfer(q, &world, &medium, WaveKind::Acoustic, f),
                );
                assert!(
                    (hp - hq).norm() <= 1e-9 * hp.norm().max(1e-12),
                    "transfer {hp} vs {hq}"
                );
            }
        }
    }
}

#[test]
fn identical_paths_with_one_and_two_threads() {
    let world = furnished_room();
    let emitter = Pose3::from_position_yaw([1.1, 1.3, 1.2], 0.4);
    let ears = [
        Pose3::from_position_yaw([1.12, 1.31, 1.2], 0.9),
        Pose3::from_position_yaw([1.12, 1.29, 1.2], -0.1),
    ];
    let cfg = PathTracerConfig {
        exhaustive_sequence_limit: 8,
        ..PathTracerConfig::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        pool.install(|| tracer(cfg.clone()).trace(&world, &emitter, &ears, C_SOUND))
    };
    let one = run(1);
    let two = run(2);
    assert!(one.paths.iter().any(|p| p
        .interactions
        .iter()
        .any(|i| i.kind == InteractionKind::Diffuse)));
    assert!(one.paths.len() > 100, "{} paths", one.paths.len());
    assert_eq!(one, two);
}

#[test]
fn paths_are_sorted_as_a_stable_sort_of_the_paths_would_sort_them() {
    let world = furnished_room();
    let emitter = Pose3::from_position_yaw([1.1, 1.3, 1.2], 0.4);
    let ears = [
        Pose3::from_position_yaw([1.12, 1.31, 1.2], 0.9),
        Pose3::from_position_yaw([1.12, 1.29, 1.2], -0.1),
    ];
    let traced = tracer(PathTracerConfig::default()).trace(&world, &emitter, &ears, C_SOUND);
    // Out of order, with exact duplicates told apart by a field the order ignores (so that a sort that
    // is not stable would show): the second copy of every third path has another departure.
    let mut paths: Vec<Path> = traced.paths.iter().rev().cloned().collect();
    for (k, p) in traced.paths.iter().enumerate().step_by(3) {
        let mut copy = p.clone();
        copy.departure_local[0] += 1.0 + k as f64;
        paths.insert((7 * k) % paths.len(), copy);
    }
    let mut expected = paths.clone();
    expected.sort_by(|a, b| {
        a.receiver
            .cmp(&b.receiver)
            .then(a.length_m.total_cmp(&b.length_m))
            .then(a.order.cmp(&b.order))
            .then_with(|| {
                let ka = a.interactions.iter().map(|i| (i.triangle, i.kind as u8));
                let kb = b.interactions.iter().map(|i| (i.triangle, i.kind as u8));
                ka.cmp(kb)
            })
            .then(a.diffuse_weight.total_cmp(&b.diffuse_weight))
    });
    sort_paths(&mut paths);
    assert!(paths.len() > 100, "{} paths", paths.len());
    assert_eq!(paths, expected);
    assert_eq!(sort_paths_of(&traced.paths), traced.paths, "a trace's paths are sorted already");
}

#[test]
fn total_order_bits_order_as_total_cmp() {
    let values = [
        f64::NEG_INFINITY, -1e300, -2.5, -1.0, -f64::MIN_POSITIVE, -5e-324, -0.0, 0.0, 5e-324,
        f64::MIN_POSITIVE, 0.1, 1.0, 1.0 + f64::EPSILON, 3.7, 1e300, f64::INFINITY, f64::NAN, -f64::NAN,
    ];
    for a in values {
        for b in values {
            assert_eq!(total_order_bits(a).cmp(&total_order_bits(b)), a.total_cmp(&b), "{a} against {b}");
        }
    }
}

pub(super) fn sort_paths_of(paths: &[Path]) -> Vec<Path> {
    let mut out = paths.to_vec();
    sort_paths(&mut out);
    out
}

#[test]
fn diffuse_energy_of_a_lambertian_wall_matches_the_integral_and_ray_count() {
    // Monostatic sensor d from an infinite, totally scattering, lossless Lambert plane:
    // Σ|H|² = ∫ cos²θ / (π r⁴) dA = 1 / (2 d²).
    let d = 2.0;
    let mut soup = Soup::default();
    soup.quad(
        [d, -200.0, -200.0],
        [d, 200.0, -200.0],
        [d, 200.0, 200.0],
        [d, -200.0, 200.0],
        0,
    );
    let world = soup.world(vec![material("rough", 0.0, 1.0, 3.0, 0.0)]);
    let pose = Pose3::default();
    let medium = still_air();
    let energy = |rays: usize| {
        let cfg = PathTracerConfig {
            diffuse: DiffuseConfig {
                enabled: true,
                rays,
                max_order: 1,
                lobe: ScatteringLobe::default(),
            },
            max_path_length_m: 1000.0,
            min_relative_amplitude: 0.0,
            ..specular_only(1)
        };
        let paths = tracer(cfg).trace(&world, &pose, &[pose], C_SOUND);
        paths
            .paths
            .iter()
            .filter(|p| p.interactions[0].kind == InteractionKind::Diffuse)
            .map(|p| path_transfer(p, &world, &medium, WaveKind::Acoustic, 40e3).norm_sqr())
            .sum::<f64>()
    };
    let expected = 1.0 / (2.0 * d * d);
    let (e1, e2) = (energy(2000), energy(8000));
    assert!(
        (e1 / expected - 1.0).abs() < 0.03,
        "2000 rays: {e1} vs {expected}"
    );
    assert!(
        (e2 / expected - 1.0).abs() < 0.03,
        "8000 rays: {e2} vs {expected}"
    );
}

#[test]
fn direct_path_transfer_is_spreading_times_air_absorption() {
    let world = shoebox([6.0, 4.0, 3.0]);
    let a = Pose3::from_position_yaw([1.0, 1.0, 1.0], 0.0);
    let b = Pose3::from_position_yaw([5.0, 4.0, 1.0], 0.0);
    let medium = Medium::default();
    let paths = tracer(specular_only(0)).trace(&world, &a, &[b], medium.speed_of_sound_m_s());
    assert_eq!(paths.paths.len(), 1);
    let p = &paths.paths[0];
    assert!((p.length_m - 5.0).abs() < 1e-9);
    let h = PathResponse::new(p, &world, &medium, WaveKind::Acoustic);
    let expected = 0.2 * 10f64.powf(-medium.absorption_db_per_m(40e3) * 5.0 / 20.0);
    assert!((h.at(40e3).norm() - expected).abs() < 1e-12);
    assert!((h.at(40e3).im).abs() < 1e-15, "no phase besides the delay");
    let mut out = [Complex64::default(); 2];
    h.fill(&[40e3, 80e3], &mut out);
    assert!(
        out[1].norm() < out[0].norm(),
        "absorption grows with frequency"
    );
}

#[test]
fn config_validates_and_round_trips() {
    let cfg = PathTracerConfig::default();
    assert!(cfg.validate("paths").is_ok());
    let text = toml::to_string(&cfg).expect("serialisable");
    let back: PathTracerConfig = toml::from_str(&text).expect("parsable");
    assert_eq!(back, cfg);
    let bad = PathTracerConfig {
        max_path_length_m: -1.0,
        ..cfg.clone()
    };
    assert_eq!(
        bad.validate("radar.paths").unwrap_err().field,
        "radar.paths.max_path_length_m"
    );
    for cell in [f64::NAN, -0.5, 1e3] {
        let bad = PathTracerConfig {
            discovery_cell_m: cell,
            ..cfg.clone()
        };
        assert_eq!(bad.validate("radar.paths").unwrap_err().field, "radar.paths.discovery_cell_m", "{cell}");
    }
    let bad = PathTracerConfig {
        diffuse: DiffuseConfig {
            lobe: ScatteringLobe {
                lambert_share: 2.0,
                ..ScatteringLobe::default()
            },
            ..DiffuseConfig::default()
        },
        ..cfg
    };
    assert_eq!(
        bad.validate("").unwrap_err().field,
        "diffuse.lobe.lambert_share"
    );
    assert!(toml::from_str::<PathTracerConfig>("max_ordr = 2").is_err());
    let world = shoebox([6.0, 4.0, 3.0]);
    let t = tracer(PathTracerConfig::default());
    assert!(matches!(
        t.try_trace(&world, &Pose3::default(), &[], -1.0),
        Err(TraceError::Speed(_))
    ));
}

#[test]
fn a_preparation_knows_the_mesh_it_was_made_from() {
    let (small, large) = (shoebox([6.0, 4.0, 3.0]), shoebox([8.0, 4.0, 3.0]));
    let t = tracer(PathTracerConfig::default());
    let prepared = t.prepare(&small).expect("world");
    assert!(prepared.matches(&small) && !prepared.matches(&large));
    let pose = Pose3::from_position_yaw([2.0, 2.0, 1.5], 0.0);
    assert!(t.trace_prepared(&prepared, &small, &pose, &[pose], C_SOUND).is_ok());
    assert!(matches!(t.trace_prepared(&prepared, &World::bundled("lab").unwrap(), &pose, &[pose], C_SOUND), Err(TraceError::StalePreparation(_))));
}

#[test]
fn one_traversal_per_crossing_chain_gives_the_paths_of_one_cast_per_crossing() {
    // Radar in the bundled office: transmission branches at every drywall, the case the chained
    // traversal serves. The same paths, to the bit, as casting each crossing on its own.
    let world = World::bundled("office").expect("bundled office");
    let cfg = crate::config::SensorConfig::preset("x2-radar").expect("preset");
    assert!(cfg.paths.transmission.enabled);
    let tracer = tracer(cfg.paths.clone());
    let prepared = tracer.prepare(&world).expect("prepare");
    let speed = cfg.wave_speed_m_s();
    let route = world.routes.first().expect("route");
    let mut transmitted = 0;
    for (a, b) in route.segments().iter().take(4) {
        let (x, y) = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]));
        let yaw = (b[1] - a[1]).atan2(b[0] - a[0]);
        let emitter = Pose3::from_position_yaw([x, y, 0.45], yaw);
        let receivers = [Pose3::from_position_yaw([x + 0.1 * yaw.cos(), y + 0.1 * yaw.sin(), 0.45], yaw)];
        let chained = tracer
            .trace_with(&prepared, &world, &emitter, &receivers, speed, true)
            .expect("trace");
        let single = tracer
            .trace_with(&prepared, &world, &emitter, &receivers, speed, false)
            .expect("trace");
        assert!(single.paths.len() > 50, "{} paths", single.paths.len());
        // The replayed casts use the same origins and arithmetic: identical to the bit.
        assert_eq!(chained, single, "paths at ({x}, {y})");
        transmitted += single
            .paths
            .iter()
            .filter(|p| p.interactions.iter().any(|i| i.kind == InteractionKind::Transmission))
            .count();
    }
    assert!(transmitted > 20, "{transmitted} transmitted paths");
}

