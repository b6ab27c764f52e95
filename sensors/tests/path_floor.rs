//! The noise-bounded path order, end to end: an engine's trace leaves out exactly the paths of the
//! unbounded trace that its floor rules out, and every path it leaves out, rendered alone, stays below
//! `paths.noise_floor_db` of the receiver noise power in every channel (mean power over the received
//! pulse), for the radar and the sonar presets in the bundled office.

use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::engine::{EchoEngine, PathSource};
use echoslam_sensors::paths::Paths;
use echoslam_sensors::receiver::NoiseConfig;
use echoslam_sensors::Pose3;
use echoslam_worlds::World;

/// Sensor poses 30 cm up, at the middle of the first three segments of the office's route, facing along them.
fn poses(world: &World) -> Vec<Pose3> {
    let route = world.routes.first().expect("the office has a route");
    route
        .segments()
        .into_iter()
        .take(3)
        .map(|(a, b)| {
            let yaw = (b[1] - a[1]).atan2(b[0] - a[0]);
            Pose3::from_position_yaw([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.3], yaw)
        })
        .collect()
}

fn check(preset: &str) {
    let world = World::bundled("office").expect("office");
    let config = SensorConfig::preset(preset).expect("preset");
    let fraction = 10f64.powf(config.paths.noise_floor_db / 10.0);
    assert!(fraction > 0.0, "{preset}: the preset has a path floor");
    let unbounded_config = {
        let mut c = config.clone();
        c.paths.noise_floor_db = f64::NEG_INFINITY;
        c
    };
    let bounded = EchoEngine::new(&config).expect("engine");
    let unbounded = EchoEngine::new(&unbounded_config).expect("engine");
    assert!(bounded.floor().is_some() && unbounded.floor().is_none() && unbounded.tracer().floors().is_none());
    // The unbounded trace serves the bounded sensor, not the other way round.
    assert!(unbounded.traces_like(&bounded) && !bounded.traces_like(&unbounded));
    let mut quiet = config.clone();
    quiet.noise = NoiseConfig::None;
    quiet.adc.enabled = false;
    quiet.coupling.enabled = false;
    let alone = EchoEngine::new(&quiet).expect("engine");
    let (alone_scene, unbounded_scene, bounded_scene) =
        (alone.prepare(&world).expect("world"), unbounded.prepare(&world).expect("world"), bounded.prepare(&world).expect("world"));
    let mut scratch = alone.scratch();
    let noise_power = (config.noise.rms() / (config.pulses_integrated as f64).sqrt()).powi(2);
    let pulse_samples: Vec<f64> = config.pulses.iter().map(|p| p.sample(config.fs_hz).samples.len() as f64).collect();
    let receivers = config.receivers.len();
    let (mut dropped, mut kept, mut loudest) = (0, 0, 0.0f64);
    for (k, pose) in poses(&world).iter().enumerate() {
        let rx = vec![*pose; receivers];
        let all = unbounded.trace(&world, &unbounded_scene, pose, &rx).expect("trace");
        let some = bounded.trace(&world, &bounded_scene, pose, &rx).expect("trace");
        // The kept paths are the unbounded trace's, unchanged and in order.
        let mut rest = all.paths.iter();
        assert!(some.paths.iter().all(|p| rest.any(|q| q == p)), "{preset} pose {k}: kept paths are the unbounded trace's");
        kept += some.paths.len();
        for p in all.paths.iter().filter(|p| !some.paths.contains(p)) {
            dropped += 1;
            let paths = Paths { paths: vec![p.clone()] };
            let source = PathSource::Paths { world: &world, scene: &alone_scene, paths: &paths, transfers: None };
            let echo = alone.render(&mut scratch, source, k as u64).expect("render");
            for (ch, samples) in echo.channels.iter().enumerate() {
                let energy: f64 = samples.iter().map(|&v| (v as f64).powi(2)).sum();
                let power = energy / pulse_samples[ch / receivers] / noise_power;
                loudest = loudest.max(power);
                assert!(power <= fraction, "{preset} pose {k}: a dropped path at {:.1} dB re noise: {p:?}", 10.0 * power.log10());
            }
        }
    }
    assert!(dropped > 0 && kept > dropped / 4, "{preset}: {dropped} dropped, {kept} kept");
    eprintln!("{preset}: {dropped} paths left out, {kept} kept; loudest left out {:.1} dB re noise", 10.0 * loudest.max(1e-300).log10());
}

#[test]
fn radar_leaves_out_only_paths_below_its_noise_floor() {
    check("x2-radar");
}

#[test]
fn sonar_leaves_out_only_paths_below_its_noise_floor() {
    check("batslam-sonar");
}
