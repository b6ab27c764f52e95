//! Renders a batch of poses in parallel into one (poses, channels, samples) array, as the Python
//! package's `EchoEngine.render` does (one shared engine and scene, a scratch per rayon worker, each
//! writing its poses' part of the output), and prints the wall time: the Rust side of the Python
//! binding's cost.
//!
//! `cargo run --release -p echoslam-sensors --example render_poses -- batslam-sonar poses.csv`
//! renders the office poses of `poses.csv` (one `x_m,y_m,yaw_rad` line per pose, e.g. written by
//! `python/examples/render_cost.py`).

use echoslam_sensors::config::{SensorConfig, SensorKind};
use echoslam_sensors::engine::{EchoEngine, PathSource};
use echoslam_sensors::Pose3;
use echoslam_worlds::World;
use rayon::prelude::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset = args.get(1).map_or("batslam-sonar", String::as_str);
    let file = args.get(2).expect("usage: render_poses PRESET POSES.csv");
    let world = World::bundled("office").expect("office");
    let config = SensorConfig::preset(preset).expect("a sensor preset");
    let z = if config.kind == SensorKind::Sonar { 0.5 } else { 0.4 };
    let text = std::fs::read_to_string(file).expect("a poses file");
    let poses: Vec<Pose3> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().expect("a number")).collect();
            Pose3::from_position_yaw([v[0], v[1], z], v[2])
        })
        .collect();
    let engine = EchoEngine::new(&config).expect("engine");
    let scene = engine.prepare(&world).expect("materials");
    let (channels, samples) = (engine.channel_count(), config.output_shape().1);
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let start = std::time::Instant::now();
        let mut out = vec![0f32; poses.len() * channels * samples];
        out.par_chunks_mut(channels * samples).zip(poses.par_iter()).enumerate().for_each_init(
            || engine.scratch(),
            |scratch, (i, (out, pose))| {
                let (emitter, receivers) = config.placement(pose);
                let source = PathSource::Trace { world: &world, scene: &scene, emitter: &emitter, receivers: &receivers };
                let echo = engine.render(scratch, source, i as u64).expect("render");
                for (k, channel) in echo.channels.iter().enumerate() {
                    out[k * samples..(k + 1) * samples].copy_from_slice(channel);
                }
            },
        );
        best = best.min(start.elapsed().as_secs_f64());
        assert!(out.iter().all(|v| v.is_finite()));
    }
    println!(
        "{preset}: {} poses in {best:.3} s ({:.2} ms a pose, best of 3), echoes ({}, {channels}, {samples})",
        poses.len(),
        1e3 * best / poses.len() as f64,
        poses.len()
    );
}
