//! Path tracing in a furnished room (a few thousand triangles) at order 3, on one rayon thread: time per
//! trace, paths per second, and the per-path transfer evaluation used by synthesis.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use echoslam_sensors::medium::{Medium, WaveKind, SPEED_OF_LIGHT_M_S};
use echoslam_sensors::paths::{
    PathResponse, PathTracer, PathTracerConfig, Paths, TransmissionConfig,
};
use echoslam_sensors::Pose3;
use echoslam_worlds::{AcousticProperties, Material, RadioProperties, World};
use parry3d::math::Vector;
use parry3d::shape::TriMesh;
use rustfft::num_complex::Complex64;

#[derive(Default)]
struct Soup {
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

    /// Quad from `o` spanned by `u`, `v` (normal u × v), split into `n × n` cells.
    fn grid(&mut self, o: [f64; 3], u: [f64; 3], v: [f64; 3], n: usize, m: u16) {
        let at = |i: usize, j: usize| {
            let (a, b) = (i as f64 / n as f64, j as f64 / n as f64);
            [
                o[0] + a * u[0] + b * v[0],
                o[1] + a * u[1] + b * v[1],
                o[2] + a * u[2] + b * v[2],
            ]
        };
        for i in 0..n {
            for j in 0..n {
                let p = self.vertex(at(i, j));
                let q = self.vertex(at(i + 1, j));
                let r = self.vertex(at(i + 1, j + 1));
                let s = self.vertex(at(i, j + 1));
                self.indices.extend([[p, q, r], [p, r, s]]);
                self.materials.extend([m, m]);
            }
        }
    }

    /// Axis-aligned box, normals outward (`inward`: into the box), faces split `n × n`.
    fn cuboid(&mut self, lo: [f64; 3], hi: [f64; 3], m: u16, inward: bool, n: usize) {
        let d = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        let faces = [
            (lo, [0.0, 0.0, d[2]], [0.0, d[1], 0.0]),
            ([hi[0], lo[1], lo[2]], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]),
            (lo, [d[0], 0.0, 0.0], [0.0, 0.0, d[2]]),
            ([lo[0], hi[1], lo[2]], [0.0, 0.0, d[2]], [d[0], 0.0, 0.0]),
            (lo, [0.0, d[1], 0.0], [d[0], 0.0, 0.0]),
            ([lo[0], lo[1], hi[2]], [d[0], 0.0, 0.0], [0.0, d[1], 0.0]),
        ];
        for (o, u, v) in faces {
            if inward {
                self.grid(o, v, u, n, m);
            } else {
                self.grid(o, u, v, n, m);
            }
        }
    }

    /// Vertical cylinder with a top cap (pillar, leg), `sides` facets, outward normals.
    fn cylinder(&mut self, c: [f64; 2], radius: f64, height: f64, sides: usize, m: u16) {
        for k in 0..sides {
            let a0 = 2.0 * std::f64::consts::PI * k as f64 / sides as f64;
            let a1 = 2.0 * std::f64::consts::PI * (k + 1) as f64 / sides as f64;
            let p = |a: f64, z: f64| [c[0] + radius * a.cos(), c[1] + radius * a.sin(), z];
            let i0 = self.vertex(p(a0, 0.0));
            let i1 = self.vertex(p(a1, 0.0));
            let i2 = self.vertex(p(a1, height));
            let i3 = self.vertex(p(a0, height));
            let top = self.vertex([c[0], c[1], height]);
            self.indices
                .extend([[i0, i1, i2], [i0, i2, i3], [i3, i2, top]]);
            self.materials.extend([m, m, m]);
        }
    }
}

fn material(name: &str, absorption: f64, scattering: f64, eps: f64, sigma: f64) -> Material {
    Material {
        name: name.into(),
        acoustic: AcousticProperties {
            band_centres_hz: vec![20e3, 40e3, 80e3, 160e3],
            absorption: vec![
                absorption,
                absorption * 1.2,
                absorption * 1.5,
                absorption * 2.0,
            ],
            scattering: vec![scattering; 4],
        },
        radio: RadioProperties {
            relative_permittivity: eps,
            conductivity_s_per_m: sigma,
            roughness_m: 0.0,
        },
    }
}

/// 8 × 6 × 3 m office: subdivided walls, desks with legs, chairs, shelves, pillars.
fn furnished_room() -> World {
    let mut s = Soup::default();
    s.cuboid([0.0; 3], [8.0, 6.0, 3.0], 0, true, 8);
    for (i, x) in [1.5, 4.0, 6.5].iter().enumerate() {
        for y in [1.2, 4.2] {
            s.cuboid(
                [x - 0.7, y - 0.4, 0.72],
                [x + 0.7, y + 0.4, 0.75],
                1,
                false,
                2,
            );
            for (dx, dy) in [(-0.65, -0.35), (0.65, -0.35), (-0.65, 0.35), (0.65, 0.35)] {
                s.cylinder([x + dx, y + dy], 0.025, 0.72, 8, 2);
            }
            let cy = if i % 2 == 0 { y + 0.7 } else { y - 0.7 };
            s.cuboid(
                [x - 0.25, cy - 0.25, 0.42],
                [x + 0.25, cy + 0.25, 0.46],
                1,
                false,
                1,
            );
            s.cuboid(
                [x - 0.25, cy + 0.2, 0.46],
                [x + 0.25, cy + 0.25, 0.95],
                1,
                false,
                1,
            );
            s.cylinder([*x, cy], 0.03, 0.42, 10, 2);
        }
    }
    for k in 0..4 {
        let x0 = 0.4 + 1.9 * k as f64;
        s.cuboid([x0, 5.55, 0.0], [x0 + 1.6, 5.95, 2.0], 1, false, 3);
    }
    s.cylinder([2.7, 3.0], 0.2, 3.0, 24, 0);
    s.cylinder([5.3, 3.0], 0.2, 3.0, 24, 0);
    World::from_parts(
        "furnished office",
        TriMesh::new(s.vertices, s.indices).expect("non-empty mesh"),
        s.materials,
        vec![
            material("plaster", 0.05, 0.1, 3.0, 0.01),
            material("wood", 0.15, 0.3, 2.0, 0.05),
            material("steel", 0.02, 0.05, 1.0, 1e7),
        ],
    )
}

// The examples' helpers; the on-CPU clock (independent of how loaded the machine is) is the one used here.
#[path = "../examples/route/mod.rs"]
mod route;
use route::thread_cpu_ns;

/// Mean on-CPU time of `f` over `n` runs on the calling thread, ms.
fn cpu_ms(n: u32, mut f: impl FnMut()) -> Option<f64> {
    let start = thread_cpu_ns()?;
    for _ in 0..n {
        f();
    }
    Some((thread_cpu_ns()? - start) as f64 / n as f64 / 1e6)
}

fn count(p: &Paths, order: u32) -> usize {
    p.paths.iter().filter(|p| p.order == order).count()
}

fn bench_paths(c: &mut Criterion) {
    let world = furnished_room();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    let medium = Medium::default();
    let emitter = Pose3::from_position_yaw([2.8, 2.1, 0.5], 0.3);
    let ears = [
        Pose3::from_position_yaw(emitter.to_world_point([0.0, 0.02, 0.0]), 0.8),
        Pose3::from_position_yaw(emitter.to_world_point([0.0, -0.02, 0.0]), -0.2),
    ];
    // Default settings, with 512 diffuse rays (≥ 1000 paths for two ears).
    let mut sonar_config = PathTracerConfig::default();
    sonar_config.diffuse.rays = 512;
    let sonar = PathTracer::new(sonar_config).expect("valid config");
    let radar = PathTracer::new(PathTracerConfig {
        transmission: TransmissionConfig {
            enabled: true,
            ..TransmissionConfig::default()
        },
        ..PathTracerConfig::default()
    })
    .expect("valid config");
    let prepared = sonar.prepare(&world).expect("valid world");
    let radar_pose = [emitter];
    let c_sound = medium.speed_of_sound_m_s();
    let sonar_paths = pool.install(|| sonar.trace(&world, &emitter, &ears, c_sound));
    let radar_paths =
        pool.install(|| radar.trace(&world, &emitter, &radar_pose, SPEED_OF_LIGHT_M_S));
    eprintln!(
        "world: {} triangles, {} planes; sonar (2 ears): {} paths (order 0-3 specular+diffuse: {} {} {} {}); radar: {} paths",
        world.mesh.indices().len(),
        prepared.plane_count(),
        sonar_paths.paths.len(),
        count(&sonar_paths, 0),
        count(&sonar_paths, 1),
        count(&sonar_paths, 2),
        count(&sonar_paths, 3),
        radar_paths.paths.len()
    );

    let freqs: Vec<f64> = (0..32).map(|k| 20e3 + 2.5e3 * k as f64).collect();
    let mut out = vec![Complex64::default(); freqs.len()];
    let sonar_cpu =
        pool.install(|| cpu_ms(20, || drop(sonar.trace(&world, &emitter, &ears, c_sound))));
    let radar_cpu = pool.install(|| {
        cpu_ms(20, || {
            drop(radar.trace(&world, &emitter, &radar_pose, SPEED_OF_LIGHT_M_S))
        })
    });
    let transfer_cpu = cpu_ms(20, || {
        for p in &sonar_paths.paths {
            PathResponse::new(p, &world, &medium, WaveKind::Acoustic).fill(&freqs, &mut out);
        }
    });
    eprintln!(
        "on-CPU time (one thread): sonar trace {sonar_cpu:.2?} ms, radar trace {radar_cpu:.2?} ms, sonar transfer 32 f × all paths {transfer_cpu:.2?} ms"
    );

    let mut group = c.benchmark_group("paths");
    group.throughput(Throughput::Elements(sonar_paths.paths.len() as u64));
    group.bench_function("sonar_binaural_order3_one_thread", |b| {
        b.iter(|| pool.install(|| sonar.trace(&world, &emitter, &ears, c_sound)))
    });
    group.throughput(Throughput::Elements(radar_paths.paths.len() as u64));
    group.bench_function("radar_monostatic_order3_transmission_one_thread", |b| {
        b.iter(|| pool.install(|| radar.trace(&world, &emitter, &radar_pose, SPEED_OF_LIGHT_M_S)))
    });
    group.throughput(Throughput::Elements(1));
    group.bench_function("prepare_world", |b| {
        b.iter(|| sonar.prepare(&world).expect("valid world"))
    });

    // Synthesis-side cost: 32 frequencies per path.
    group.throughput(Throughput::Elements(
        (sonar_paths.paths.len() * freqs.len()) as u64,
    ));
    group.bench_function("sonar_transfer_32_frequencies_all_paths", |b| {
        b.iter(|| {
            for p in &sonar_paths.paths {
                PathResponse::new(p, &world, &medium, WaveKind::Acoustic).fill(&freqs, &mut out);
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench_paths);
criterion_main!(benches);
