//! The echo engine in the bundled office (the default world) at the default sensor poses (the
//! pioneer-p3dx mounts of the `x2-radar` and `batslam-sonar` presets) along its main route, on one rayon
//! thread: per stage (trace, transfer, patterns + synthesis + receiver) on-CPU time per pulse, paths per
//! second against reflection order and against the triangle count of every bundled world, and criterion
//! timings of whole renders.
//!
//! `cargo bench -p echoslam-sensors --bench office` (add `-- --quick` for a short run); the tables are
//! printed to stderr before the criterion cases.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use echoslam_robots::RobotModel;
use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::engine::{EchoEngine, PathSource};
use echoslam_sensors::paths::{Path, PathTracer, Paths};
use echoslam_sensors::Pose3;
use echoslam_worlds::World;
use rustfft::num_complex::Complex64;
use std::hint::black_box;

// The examples' helpers; the on-CPU clock (independent of how loaded the machine is) is the one used here.
#[path = "../examples/route/mod.rs"]
mod route;
use route::thread_cpu_ns;

/// On-CPU time of `f` on the calling thread, ms (wall time where the clock is missing).
fn cpu_ms<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let wall = std::time::Instant::now();
    let start = thread_cpu_ns();
    let out = f();
    let ms = match (start, thread_cpu_ns()) {
        (Some(a), Some(b)) => (b - a) as f64 / 1e6,
        _ => wall.elapsed().as_secs_f64() * 1e3,
    };
    (out, ms)
}

/// A sensor on the robot: its config and the poses of its emitter and receivers for a chassis pose.
struct Mounted {
    config: SensorConfig,
    robot: RobotModel,
}

impl Mounted {
    fn new(preset: &str) -> Mounted {
        Mounted {
            config: SensorConfig::preset(preset).expect("bundled preset"),
            robot: RobotModel::bundled("pioneer-p3dx").expect("bundled robot"),
        }
    }

    /// Mount pose of `name` for the chassis level on the floor at (x, y, yaw) (as the simulator places it).
    fn mount(&self, chassis: &Pose3, name: &str) -> Pose3 {
        let frame = self.robot.mount(name).expect("preset mount on the robot");
        let [roll, pitch, yaw] = frame.rpy_rad;
        let q = |axis: usize, a: f64| {
            let mut q = [(0.5 * a).cos(), 0.0, 0.0, 0.0];
            q[axis + 1] = (0.5 * a).sin();
            q
        };
        let local = Pose3 { position_m: frame.xyz_m, rotation_wxyz: q(2, yaw) };
        let local = local.compose(&Pose3 { position_m: [0.0; 3], rotation_wxyz: q(1, pitch) });
        let local = local.compose(&Pose3 { position_m: [0.0; 3], rotation_wxyz: q(0, roll) });
        chassis.compose(&local)
    }

    fn poses(&self, chassis: &Pose3) -> (Pose3, Vec<Pose3>) {
        let e = self.mount(chassis, &self.config.emitter.mount);
        let rx = self.config.receivers.iter().map(|r| self.mount(chassis, &r.mount)).collect();
        (e, rx)
    }
}

/// `n` chassis poses evenly spaced along the world's first route, heading along the route.
fn route_poses(world: &World, n: usize) -> Vec<Pose3> {
    let route = world.routes.first().expect("bundled world has a route");
    let segments = route.segments();
    let total = route.length_m();
    (0..n)
        .map(|i| {
            let mut s = (i as f64 + 0.5) * total / n as f64;
            for (a, b) in &segments {
                let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                if s <= len || std::ptr::eq(b, &segments.last().expect("segments").1) {
                    let t = (s / len).min(1.0);
                    let yaw = (b[1] - a[1]).atan2(b[0] - a[0]);
                    return Pose3::from_position_yaw([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), 0.0], yaw);
                }
                s -= len;
            }
            unreachable!("s lies within the route")
        })
        .collect()
}

fn free_field(path: &Path, _f: &[f64], out: &mut [Complex64]) {
    out.iter_mut().for_each(|o| *o = Complex64::new(1.0 / path.length_m, 0.0));
}

const POSES: usize = 24;

/// Passes over the route poses per measured block, so that a block averages over the machine's
/// minute-to-minute spread.
const PASSES: usize = 5;

/// Mean on-CPU time per pulse of each stage over the route poses, and the paths per pulse. `diffuse_rays`
/// overrides the preset's diffuse ray count.
fn stage_table(world: &World, preset: &str, diffuse_rays: Option<usize>) {
    let mut m = Mounted::new(preset);
    if let Some(rays) = diffuse_rays {
        m.config.paths.diffuse.rays = rays;
    }
    let engine = EchoEngine::new(&m.config).expect("engine");
    let scene = engine.prepare(world).expect("world");
    let mut scratch = engine.scratch();
    let speed = m.config.wave_speed_m_s();
    let poses: Vec<_> = route_poses(world, POSES).iter().map(|c| m.poses(c)).collect();
    // Every pass with a fresh tracer, so that each pose discovers its cell: the cost of a first visit (the
    // poses lie metres apart, in distinct cells). `warm` traces them again with their cells discovered.
    let fresh = || {
        let tracer = PathTracer::new(m.config.paths.clone()).expect("valid");
        let prepared = tracer.prepare(world).expect("world");
        (tracer, prepared)
    };
    let tracers: Vec<_> = (0..PASSES).map(|_| fresh()).collect();
    let (traced, trace) = cpu_ms(|| {
        let mut traced = Vec::new();
        for (tracer, prepared) in &tracers {
            traced = poses.iter().map(|(e, rx)| tracer.trace_prepared(prepared, world, e, rx, speed).expect("trace")).collect::<Vec<_>>();
        }
        traced
    });
    let (_, warm) = cpu_ms(|| {
        for (tracer, prepared) in &tracers {
            black_box(poses.iter().map(|(e, rx)| tracer.trace_prepared(prepared, world, e, rx, speed).expect("trace")).collect::<Vec<_>>());
        }
    });
    let (_, full) = cpu_ms(|| {
        for _ in 0..PASSES {
            for (k, p) in traced.iter().enumerate() {
                let source = PathSource::Paths { world, scene: &scene, paths: p, transfers: None };
                black_box(engine.render(&mut scratch, source, k as u64).expect("render"));
            }
        }
    });
    let (_, synth) = cpu_ms(|| {
        for _ in 0..PASSES {
            for (k, p) in traced.iter().enumerate() {
                let source = PathSource::Custom { paths: p, transfer: &free_field };
                black_box(engine.render(&mut scratch, source, k as u64).expect("render"));
            }
        }
    });
    // Fixed cost of a pulse without paths: the FFTs over the whole window, noise, ADC, conversion.
    let empty = Paths::default();
    let (_, fixed) = cpu_ms(|| {
        for _ in 0..PASSES {
            for k in 0..POSES {
                let source = PathSource::Custom { paths: &empty, transfer: &free_field };
                black_box(engine.render(&mut scratch, source, k as u64).expect("render"));
            }
        }
    });
    let n = (POSES * PASSES) as f64;
    let paths_n: usize = traced.iter().map(|p| p.paths.len()).sum();
    let label = match diffuse_rays {
        Some(r) => format!("{preset} ({r} diffuse rays)"),
        None => preset.to_string(),
    };
    eprintln!(
        "{label:32} office {} triangles, {POSES} route poses: {:.0} paths/pulse, trace {:.2} ms (cell discovered: {:.2} ms), \
         render {:.2} ms (transfer {:.2} ms, patterns + synthesis + receiver {:.2} ms, of which {:.2} ms without paths), \
         total {:.2} ms per pulse",
        world.triangle_count(),
        paths_n as f64 / POSES as f64,
        trace / n,
        warm / n,
        full / n,
        (full - synth) / n,
        synth / n,
        fixed / n,
        (trace + full) / n
    );
}

/// Paths per second against reflection order (office) and against the world (order 3).
fn throughput_tables(world: &World) {
    let m = Mounted::new("batslam-sonar");
    let speed = m.config.wave_speed_m_s();
    let poses: Vec<_> = route_poses(world, POSES).iter().map(|c| m.poses(c)).collect();
    for order in 0..=3u32 {
        let mut cfg = m.config.paths.clone();
        cfg.max_order = order;
        let tracer = PathTracer::new(cfg).expect("valid");
        let prepared = tracer.prepare(world).expect("world");
        let (n, ms) = cpu_ms(|| {
            (0..PASSES)
                .map(|_| poses.iter().map(|(e, rx)| tracer.trace_prepared(&prepared, world, e, rx, speed).expect("trace").paths.len()).sum::<usize>())
                .sum::<usize>()
        });
        let pulses = (POSES * PASSES) as f64;
        eprintln!("sonar order {order}: {:.0} paths/pulse, {:.2} ms/pulse, {:.0} k paths/s", n as f64 / pulses, ms / pulses, n as f64 / ms);
    }
    for name in echoslam_worlds::bundled_names() {
        let w = World::bundled(name).expect("bundled world");
        if w.routes.is_empty() {
            continue;
        }
        for preset in ["batslam-sonar", "x2-radar"] {
            let m = Mounted::new(preset);
            let speed = m.config.wave_speed_m_s();
            let tracer = PathTracer::new(m.config.paths.clone()).expect("valid");
            let poses: Vec<_> = route_poses(&w, 8).iter().map(|c| m.poses(c)).collect();
            let prepared = tracer.prepare(&w).expect("world");
            let (n, ms) = cpu_ms(|| {
                (0..PASSES)
                    .map(|_| poses.iter().map(|(e, rx)| tracer.trace_prepared(&prepared, &w, e, rx, speed).expect("trace").paths.len()).sum::<usize>())
                    .sum::<usize>()
            });
            let pulses = (8 * PASSES) as f64;
            eprintln!(
                "{name:14} {:5} triangles {preset:14}: {:.0} paths/pulse, {:.2} ms/pulse, {:.0} k paths/s",
                w.triangle_count(),
                n as f64 / pulses,
                ms / pulses,
                n as f64 / ms
            );
        }
    }
}

/// Ray casting against the machine's triangle-test rate: the tracer's caster on Fibonacci rays from the
/// route poses (time, box and triangle tests per ray), and a tight loop of the same ray-triangle test
/// over an L1-resident triangle list (the rate a cast could reach if it tested triangles only).
fn ray_cast_table(world: &World) {
    let tracer = PathTracer::new(Default::default()).expect("valid");
    let prepared = tracer.prepare(world).expect("valid world");
    let dirs: Vec<[f64; 3]> = (0..1024)
        .map(|i| {
            let n = 1024.0;
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n;
            let r = (1.0f64 - z * z).max(0.0).sqrt();
            let phi = std::f64::consts::PI * (3.0 - 5f64.sqrt()) * i as f64;
            [r * phi.cos(), r * phi.sin(), z]
        })
        .collect();
    let origins: Vec<[f64; 3]> = route_poses(world, POSES).iter().map(|p| [p.position_m[0], p.position_m[1], 0.5]).collect();
    let (mut nodes, mut tris, mut hits) = (0u64, 0u64, 0usize);
    for o in &origins {
        for d in &dirs {
            let (h, c) = prepared.cast_ray_counted(*o, *d, 60.0);
            nodes += c.nodes as u64;
            tris += c.triangles as u64;
            hits += h.is_some() as usize;
        }
    }
    let rays = (origins.len() * dirs.len()) as f64;
    const REPEAT: usize = 20;
    let (found, ms) = cpu_ms(|| {
        let mut found = 0usize;
        for _ in 0..REPEAT {
            for o in &origins {
                for d in &dirs {
                    found += black_box(prepared.cast_ray(*o, *d, 60.0)).is_some() as usize;
                }
            }
        }
        found
    });
    assert_eq!(found, REPEAT * hits);
    let ms = ms / REPEAT as f64;
    // Tight loop: the same two-sided test on 256 triangles of the world, every ray against each.
    let v = world.mesh.vertices();
    let tri: Vec<[[f64; 3]; 3]> = world
        .mesh
        .indices()
        .iter()
        .take(256)
        .map(|i| i.map(|k| [v[k as usize].x as f64, v[k as usize].y as f64, v[k as usize].z as f64]))
        .collect();
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let pre: Vec<([f64; 3], [f64; 3], [f64; 3], [f64; 3])> = tri
        .iter()
        .map(|t| {
            let (ab, ac) = (sub(t[1], t[0]), sub(t[2], t[0]));
            (t[0], ab, ac, cross(ab, ac))
        })
        .collect();
    let (count, loop_ms) = cpu_ms(|| {
        let mut count = 0usize;
        for o in origins.iter().cycle().take(4 * REPEAT) {
            for d in &dirs {
                for (a, ab, ac, n) in &pre {
                    let dd = dot(*n, *d);
                    let ap = sub(*o, *a);
                    let t = dot(ap, *n);
                    let e = cross(ap, *d);
                    let (v, w) = if t < 0.0 { (-dot(*ac, e), dot(*ab, e)) } else { (dot(*ac, e), -dot(*ab, e)) };
                    let ad = dd.abs();
                    count += (dd != 0.0 && t * dd <= 0.0 && v >= 0.0 && w >= 0.0 && v + w <= ad) as usize;
                }
            }
        }
        black_box(count)
    });
    let tests = (4 * REPEAT * dirs.len() * pre.len()) as f64;
    eprintln!(
        "ray casts, office ({} triangles): {:.0} ns per ray ({:.1} M rays/s), {:.1} boxes and {:.1} triangle tests per ray, \
         {:.0} % hit; tight loop of triangle tests: {:.1} ns each ({:.0} M/s; {count} hits) → a cast costs as much as {:.0} triangle tests",
        world.triangle_count(),
        ms * 1e6 / rays,
        rays / ms / 1e3,
        nodes as f64 / rays,
        tris as f64 / rays,
        100.0 * hits as f64 / rays,
        loop_ms * 1e6 / tests,
        tests / loop_ms / 1e3,
        (ms / rays) / (loop_ms / tests)
    );
}

fn bench_office(c: &mut Criterion) {
    let world = World::bundled("office").expect("bundled office");
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    // The tables take a few seconds; ECHOSLAM_BENCH_NO_TABLES=1 skips them (e.g. when profiling one case).
    pool.install(|| {
        if std::env::var_os("ECHOSLAM_BENCH_NO_TABLES").is_some() {
            return;
        }
        ray_cast_table(&world);
        stage_table(&world, "batslam-sonar", None);
        stage_table(&world, "batslam-sonar", Some(512));
        stage_table(&world, "x2-radar", None);
        throughput_tables(&world);
    });
    let mut group = c.benchmark_group("office");
    for preset in ["batslam-sonar", "x2-radar"] {
        let m = Mounted::new(preset);
        let engine = EchoEngine::new(&m.config).expect("engine");
        let scene = engine.prepare(&world).expect("world");
        let mut scratch = engine.scratch();
        let poses: Vec<_> = route_poses(&world, 4).iter().map(|c| m.poses(c)).collect();
        let traced: Vec<Paths> = pool.install(|| poses.iter().map(|(e, rx)| engine.trace(&world, &scene, e, rx).expect("trace")).collect());
        group.throughput(Throughput::Elements(traced.iter().map(|p| p.paths.len() as u64).sum()));
        group.bench_function(BenchmarkId::new("trace_4_poses", preset), |b| {
            b.iter(|| pool.install(|| poses.iter().map(|(e, rx)| engine.trace(&world, &scene, e, rx).expect("trace").paths.len()).sum::<usize>()))
        });
        group.bench_function(BenchmarkId::new("render_paths_4_poses", preset), |b| {
            b.iter(|| {
                pool.install(|| {
                    for (k, p) in traced.iter().enumerate() {
                        let source = PathSource::Paths { world: &world, scene: &scene, paths: p, transfers: None };
                        black_box(engine.render(&mut scratch, source, k as u64).expect("render"));
                    }
                })
            })
        });
        group.bench_function(BenchmarkId::new("render_4_poses", preset), |b| {
            b.iter(|| {
                pool.install(|| {
                    for (k, (e, rx)) in poses.iter().enumerate() {
                        let source = PathSource::Trace { world: &world, scene: &scene, emitter: e, receivers: rx };
                        black_box(engine.render(&mut scratch, source, k as u64).expect("render"));
                    }
                })
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_office);
criterion_main!(benches);
