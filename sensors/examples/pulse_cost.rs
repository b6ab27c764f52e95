//! What one pulse costs along the bundled office's first route, stage by stage: the trace with every
//! discovery cell known, or the render of traced paths (transfer, patterns, synthesis, noise, ADC), on
//! one thread. Prints the mean on-CPU time per pulse. On this project's shared machine timings spread by
//! ±30 % from one minute to the next; under valgrind the same run gives instruction counts, which do not:
//! the difference of two runs with different repetition counts is the cost of the repeated passes alone.
//!
//! ```sh
//! cargo run --release -p echoslam-sensors --example pulse_cost -- [trace|render] [PRESET] [REPS] [DIFFUSE_RAYS] [PATH_FLOOR_DB]
//! valgrind --tool=callgrind target/release/examples/pulse_cost trace x2-radar 3   # then with 1, subtract
//! ```
//! `ECHOSLAM_PULSE_DUMP=FILE` writes the traced paths and rendered echoes (Rust debug format, every value
//! to the bit) to compare two builds with `cmp`.

use echoslam_sensors::engine::{EchoEngine, PathSource};
use std::hint::black_box;

mod route;
use route::{office_route, thread_cpu_ns};

fn main() {
    // One thread: the on-CPU time is then all of the work.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    pool.install(measure);
}

fn measure() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let stage = args.first().map(String::as_str).unwrap_or("trace");
    let preset = args.get(1).map(String::as_str).unwrap_or("batslam-sonar");
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    if !matches!(stage, "trace" | "render") {
        eprintln!("stage must be trace or render, got {stage:?}");
        std::process::exit(2);
    }
    let route::OfficeRoute { world, mut config, poses } = office_route(preset, args.get(3).and_then(|s| s.parse().ok()));
    // `-inf` traces every path up to the preset's order (see `paths.noise_floor_db`).
    if let Some(db) = args.get(4).and_then(|s| s.parse().ok()) {
        config.paths.noise_floor_db = db;
    }
    let engine = EchoEngine::new(&config).expect("engine");
    let scene = engine.prepare(&world).expect("world");
    let mut scratch = engine.scratch();
    let mut render = |paths, k: usize| {
        let source = PathSource::Paths { world: &world, scene: &scene, paths, transfers: None };
        engine.render(&mut scratch, source, k as u64).expect("render")
    };
    let traced: Vec<_> = poses.iter().map(|(e, rx)| engine.trace(&world, &scene, e, rx).expect("trace")).collect();
    if let Some(file) = std::env::var_os("ECHOSLAM_PULSE_DUMP") {
        let echoes: Vec<_> = traced.iter().enumerate().map(|(k, p)| render(p, k)).collect();
        std::fs::write(file, format!("{traced:?}\n{echoes:?}\n")).expect("dump written");
    }
    let start = thread_cpu_ns();
    for _ in 0..reps {
        for (k, ((e, rx), paths)) in poses.iter().zip(&traced).enumerate() {
            if stage == "trace" {
                black_box(engine.trace(&world, &scene, e, rx).expect("trace"));
            } else {
                black_box(render(paths, k));
            }
        }
    }
    let paths: usize = traced.iter().map(|p| p.paths.len()).sum();
    let per_pulse = match (start, thread_cpu_ns()) {
        _ if reps == 0 => "no passes timed".into(),
        (Some(a), Some(b)) => format!("{:.3} ms on-CPU per pulse", (b - a) as f64 / 1e6 / (reps * poses.len()) as f64),
        _ => "no on-CPU clock here".into(),
    };
    println!("{preset} {stage}: {} poses × {reps}, {:.0} paths per pulse, {per_pulse}", poses.len(), paths as f64 / poses.len() as f64);
}
