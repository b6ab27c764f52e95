//! How far sharing discovery over cells (`paths.discovery_cell_m`) moves the rendered echoes, and what it
//! saves: the bundled office's first route is driven once in 0.14 m steps (the default run's frame spacing)
//! with each discovery setting, cells shared from the start of the lap; every pulse is compared with a
//! reference discovered from the exact positions with many rays, noise off.
//!
//! `cargo run --release -p echoslam-sensors --example discovery_cells [-- PRESET [REFERENCE_RAYS]]`

use echoslam_robots::RobotModel;
use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::receiver::NoiseConfig;
use echoslam_sensors::engine::{EchoEngine, PathSource};
use echoslam_sensors::paths::PreparedWorld;
use echoslam_sensors::paths::PathTracer;
use echoslam_sensors::Pose3;
use echoslam_worlds::World;

mod route;
use route::{mount, route_poses, thread_cpu_ns};

fn rms(x: &[f32]) -> f64 {
    (x.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

fn main() {
    // One thread: the trace's on-CPU time is then all of its work.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    pool.install(study);
}

fn study() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map(String::as_str).unwrap_or("x2-radar");
    let reference_rays: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8192);
    let world = World::bundled("office").expect("office");
    let robot = RobotModel::bundled("pioneer-p3dx").expect("robot");
    let mut config = SensorConfig::preset(preset).expect("preset");
    config.noise = NoiseConfig::None;
    let speed = config.wave_speed_m_s();
    let chassis = route_poses(&world, 0.14);
    let poses: Vec<(Pose3, Vec<Pose3>)> = chassis
        .iter()
        .map(|c| {
            let e = mount(&robot, c, &config.emitter.mount);
            (e, config.receivers.iter().map(|r| mount(&robot, c, &r.mount)).collect())
        })
        .collect();
    let engine = EchoEngine::new(&config).expect("engine");
    let scene = engine.prepare(&world).expect("world");
    let mut scratch = engine.scratch();
    let mut render = |(tracer, prepared): &(PathTracer, PreparedWorld)| -> (Vec<Vec<Vec<f32>>>, usize, f64) {
        let start = thread_cpu_ns();
        let traced: Vec<_> = poses.iter().map(|(e, rx)| tracer.trace_prepared(prepared, &world, e, rx, speed).expect("trace")).collect();
        let ms = match (start, thread_cpu_ns()) {
            (Some(a), Some(b)) => (b - a) as f64 / 1e6,
            _ => f64::NAN,
        };
        let paths = traced.iter().map(|p| p.paths.len()).sum();
        let echoes = traced
            .iter()
            .enumerate()
            .map(|(k, paths)| {
                let source = PathSource::Paths { world: &world, scene: &scene, paths, transfers: None };
                engine.render(&mut scratch, source, k as u64).expect("render").channels
            })
            .collect();
        (echoes, paths, ms)
    };
    let tracer_with = |rays: usize, cell_m: f64| {
        let mut paths = config.paths.clone();
        paths.discovery_rays = rays;
        paths.discovery_cell_m = cell_m;
        let tracer = PathTracer::new(paths).expect("valid");
        let prepared = tracer.prepare(&world).expect("world");
        (tracer, prepared)
    };
    let planes = echoslam_sensors::paths::PreparedWorld::new(&world, config.paths.transmission.reference_frequency_hz)
        .expect("office")
        .plane_count();
    eprintln!(
        "{preset}: {} pulses along the office's first route ({planes} planes), reference {reference_rays} rays",
        poses.len()
    );
    let (reference, reference_paths, _) = render(&tracer_with(reference_rays, 0.0));
    let n = poses.len() as f64;
    println!("| Discovery | Paths/pulse | Trace CPU ms/pulse, first lap / second | Relative RMS difference, mean / worst pulse | Cells (sequences held) |");
    println!("|---|---:|---:|---:|---:|");
    println!("| exact positions, {reference_rays} rays (reference) | {:.0} | | | |", reference_paths as f64 / n);
    for (rays, cell) in [(1024, 0.0), (512, 0.0), (1024, 0.5), (2048, 0.5), (2048, 1.0), (4096, 1.0), (2048, 2.0)] {
        if rays >= reference_rays {
            continue;
        }
        let tracer = tracer_with(rays, cell);
        let (echoes, paths, ms) = render(&tracer);
        // A second lap: every cell already discovered (the default run drives six).
        let (_, _, warm_ms) = if cell > 0.0 { render(&tracer) } else { (Vec::new(), 0, ms) };
        let (cells, held) = tracer.1.discovery_cells_held();
        let errors: Vec<f64> = echoes
            .iter()
            .zip(&reference)
            .map(|(e, r)| {
                e.iter()
                    .zip(r)
                    .map(|(a, b)| {
                        let d: Vec<f32> = a.iter().zip(b).map(|(x, y)| x - y).collect();
                        rms(&d) / rms(b).max(1e-30)
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        let mean = errors.iter().sum::<f64>() / n;
        let worst = errors.iter().cloned().fold(0.0, f64::max);
        let label = if cell > 0.0 { format!("{cell} m cells, {rays} rays") } else { format!("exact positions, {rays} rays") };
        println!(
            "| {label} | {:.0} | {:.2} / {:.2} | {:.3} % / {:.3} % | {cells} ({held}) |",
            paths as f64 / n,
            ms / n,
            warm_ms / n,
            100.0 * mean,
            100.0 * worst
        );
    }
}
