//! `echoslam echo --world W --pose x,y,yaw --sensor PRESET_OR_FILE --out DIR`: one pulse at one pose,
//! written for study: `paths.csv` (one row per propagation path), each channel as `.npy` (and `.wav` for
//! sonar), and a spectrogram PNG per channel, so two antenna patterns can be compared at the same pose.

use crate::commands::worlds::load_world;
use crate::output;
use crate::report::{npy, spectrogram};
use anyhow::{bail, Context, Result};
use clap::Args;
use echoslam_sensors::config::{SensorConfig, SensorKind};
use echoslam_sensors::engine::{EchoEngine, PathSource};
use echoslam_sensors::paths::{InteractionKind, Paths};
use echoslam_sensors::Pose3;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct EchoArgs {
    /// Bundled world name or world TOML file.
    #[arg(long, default_value = "office")]
    pub world: String,
    /// Sensor pose `x,y,yaw_deg[,z]` in metres and degrees (z defaults to the sensor's usual height).
    #[arg(long, default_value = "5,3,0")]
    pub pose: String,
    /// Sensor preset name (see the list in `--help` of `echoslam config`) or a sensor TOML file.
    #[arg(long, default_value = "batslam-sonar")]
    pub sensor: String,
    /// Output directory.
    #[arg(long, default_value = "results/echo")]
    pub out: PathBuf,
}

/// A sensor by preset name or TOML file; errors list the presets.
pub fn load_sensor(name: &str) -> Result<SensorConfig> {
    let path = Path::new(name);
    // A folder of that name does not hide the preset.
    if path.is_file() {
        let text = echoslam_numerics::input::read_to_string(path).with_context(|| format!("reading {name}"))?;
        let config =
            SensorConfig::from_toml_str_in(&text, path.parent()).with_context(|| format!("sensor file {name}"))?;
        return Ok(config);
    }
    SensorConfig::preset(name).with_context(|| {
        format!("'{name}' is neither a file nor a sensor preset ({})", SensorConfig::preset_names().join(", "))
    })
}

/// Parses `x,y,yaw_deg[,z]`.
fn parse_pose(text: &str, default_z_m: f64) -> Result<Pose3> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>().with_context(|| format!("--pose {text}: '{v}' is not a number")))
        .collect::<Result<_>>()?;
    if !(3..=4).contains(&values.len()) || values.iter().any(|v| !v.is_finite()) {
        bail!("--pose {text}: expected x,y,yaw_deg[,z] with finite numbers");
    }
    let z = values.get(3).copied().unwrap_or(default_z_m);
    Ok(Pose3::from_position_yaw([values[0], values[1], z], values[2].to_radians()))
}

pub fn run(args: EchoArgs) -> Result<()> {
    let world = load_world(&args.world)?;
    let config = load_sensor(&args.sensor)?;
    let default_z = if config.kind == SensorKind::Sonar { 0.5 } else { 0.4 };
    let pose = parse_pose(&args.pose, default_z)?;
    let [x, y, z] = pose.position_m;
    if let Some(problem) = world.position_problem(x, y) {
        bail!("--pose {}: {problem}", args.pose);
    }
    let engine = EchoEngine::new(&config).with_context(|| format!("sensor {}", config.name))?;
    let (emitter, receivers) = config.placement(&pose);
    // Emitter and receivers between floor (z = 0) and ceiling, where the world's free space is.
    let placed = std::iter::once(("emitter".to_string(), &emitter))
        .chain(receivers.iter().enumerate().map(|(i, r)| (format!("receiver {i}"), r)));
    for (what, p) in placed {
        if let Some(problem) = world.height_problem(p.position_m[2]) {
            bail!("--pose {}: the {what} is at {problem}", args.pose);
        }
    }
    let scene = engine.prepare(&world).with_context(|| format!("world {}", world.name))?;
    let paths = engine.trace(&world, &scene, &emitter, &receivers).with_context(|| format!("--pose {}", args.pose))?;
    let source = PathSource::Paths { world: &world, scene: &scene, paths: &paths, transfers: None };
    let echo = engine.render(&mut engine.scratch(), source, 0).with_context(|| format!("--pose {}", args.pose))?;
    output::create_dir(&args.out)?;
    output::write_atomic(&args.out.join("paths.csv"), paths_csv(&paths, &world).as_bytes())?;
    for (k, (channel, label)) in echo.channels.iter().zip(&echo.channel_labels).enumerate() {
        let stem = format!("channel{k}_{}", sanitize(label));
        npy::write_f32(&args.out.join(format!("{stem}.npy")), channel)?;
        if config.kind == SensorKind::Sonar {
            npy::write_wav_f32(&args.out.join(format!("{stem}.wav")), channel, echo.fs_hz)?;
        }
        let spec = spectrogram::Spectrogram::compute(channel, echo.fs_hz, echo.t0_s, config.kind == SensorKind::Radar)?;
        spec.plot(&args.out.join(format!("{stem}_spectrogram.png")), &format!("{} — {label}", config.name))?;
    }
    let orders = paths.paths.iter().fold([0usize; 8], |mut h, p| {
        h[(p.order as usize).min(7)] += 1;
        h
    });
    println!(
        "{}: {} paths at ({x:.2}, {y:.2}, {z:.2}) m in {} (by order: {:?}); {} channels × {} samples at {:.3e} Hz",
        config.name,
        paths.paths.len(),
        world.name,
        &orders[..],
        echo.channels.len(),
        echo.channels.first().map_or(0, |c| c.len()),
        echo.fs_hz
    );
    println!("wrote {}", args.out.display());
    Ok(())
}

fn sanitize(label: &str) -> String {
    label.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect()
}

/// One row per path: receiver, length, delay, order, directions, and its interactions.
fn paths_csv(paths: &Paths, world: &echoslam_worlds::World) -> String {
    let mut csv = String::from(
        "receiver,length_m,delay_s,order,departure_x,departure_y,departure_z,arrival_x,arrival_y,arrival_z,diffuse_weight,interactions,materials,incidence_deg\n",
    );
    for p in &paths.paths {
        let kinds: Vec<&str> = p
            .interactions
            .iter()
            .map(|i| match i.kind {
                InteractionKind::Specular => "specular",
                InteractionKind::Diffuse => "diffuse",
                InteractionKind::Transmission => "transmission",
            })
            .collect();
        let materials: Vec<&str> =
            p.interactions.iter().map(|i| world.materials.get(i.material as usize).map_or("?", |m| m.name.as_str())).collect();
        let incidence: Vec<String> = p.interactions.iter().map(|i| format!("{:.2}", i.incidence_rad.to_degrees())).collect();
        let _ = writeln!(
            csv,
            "{},{:.9},{:.12e},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6e},{},{},{}",
            p.receiver,
            p.length_m,
            p.delay_s,
            p.order,
            p.departure_local[0],
            p.departure_local[1],
            p.departure_local[2],
            p.arrival_local[0],
            p.arrival_local[1],
            p.arrival_local[2],
            p.diffuse_weight,
            kinds.join(";"),
            materials.join(";"),
            incidence.join(";")
        );
    }
    csv
}
