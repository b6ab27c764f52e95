//! What a run is built from: the world, the robot, each sensor's configuration and engine, the
//! controller and the start pose, every error naming the scenario field at fault.

use super::*;

pub(super) fn field_error(scenario: &Scenario, field: &str, message: impl Into<String>) -> SimError {
    SimError::Field { source_name: scenario.source.clone(), field: field.to_string(), message: message.into() }
}

/// The world a scenario names: a bundled name, else a world file (relative to the scenario's folder).
pub fn load_world(scenario: &Scenario) -> Result<World, SimError> {
    let name = scenario.world.trim();
    if echoslam_worlds::bundled_names().contains(&name) {
        return World::bundled(name).map_err(|e| field_error(scenario, "world", e.to_string()));
    }
    let path = scenario.resolve_path(name);
    if !path.exists() {
        return Err(field_error(
            scenario,
            "world",
            format!(
                "{name:?} is neither a bundled world ({}) nor an existing file ({})",
                echoslam_worlds::bundled_names().join(", "),
                path.display()
            ),
        ));
    }
    World::load(&path).map_err(|e| field_error(scenario, "world", e.to_string()))
}

/// The robot a scenario names: a bundled name, else a URDF file (relative to the scenario's folder).
pub fn load_robot(scenario: &Scenario) -> Result<RobotModel, SimError> {
    let name = scenario.robot.trim();
    if echoslam_robots::bundled_names().contains(&name) {
        return RobotModel::bundled(name).map_err(|e| field_error(scenario, "robot", e.to_string()));
    }
    let path = scenario.resolve_path(name);
    if !path.exists() {
        return Err(field_error(
            scenario,
            "robot",
            format!(
                "{name:?} is neither a bundled robot ({}) nor an existing file ({})",
                echoslam_robots::bundled_names().join(", "),
                path.display()
            ),
        ));
    }
    RobotModel::load(&path).map_err(|e| field_error(scenario, "robot", e.to_string()))
}

/// Merges `overrides` into `base` key by key (tables recursively, other values replaced).
/// One configured sensor, ready to render.
#[derive(Clone)]
pub(super) struct SensorRuntime {
    pub(super) name: String,
    pub(super) engine: EchoEngine,
    pub(super) emitter_mount: String,
    pub(super) receiver_mounts: Vec<String>,
    pub(super) info: SensorInfo,
}

/// The noise seed of sensor `index` of a scenario seeded with `scenario_seed`, unless its overrides set one:
/// every sensor's noise follows the scenario seed, distinct per sensor.
pub fn sensor_noise_seed(scenario_seed: u64, index: usize) -> u64 {
    scenario_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(index as u64 + 1)
}

/// Builds sensor `i` of the scenario: preset, overrides, mounts (checked against the robot), seed.
/// The configuration of the scenario's sensor `i`: its preset with the overrides merged, its name and
/// noise seed (the emitter and receiver mounts as the preset or the scenario names them).
pub fn sensor_config(scenario: &Scenario, i: usize) -> Result<SensorConfig, SimError> {
    let spec = &scenario.sensors[i];
    let field = format!("sensors[{i}]");
    let name = scenario.sensor_name(i);
    let preset = match SensorConfig::preset(&spec.preset) {
        Some(preset) => preset,
        // A sensor file (as `echoslam echo --sensor` reads): its own pattern files are found beside it.
        None if spec.preset.ends_with(".toml") => {
            let path = scenario.resolve_path(&spec.preset);
            let at = |message: String| field_error(scenario, &format!("{field}.preset"), format!("{}: {message}", path.display()));
            let text = echoslam_numerics::input::read_to_string(&path).map_err(|e| at(e.to_string()))?;
            SensorConfig::from_toml_str_in(&text, path.parent()).map_err(|e| at(e.to_string()))?
        }
        None => {
            return Err(field_error(
                scenario,
                &format!("{field}.preset"),
                format!(
                    "unknown sensor preset {:?} (known: {}; or a sensor TOML file, *.toml)",
                    spec.preset,
                    SensorConfig::preset_names().join(", ")
                ),
            ))
        }
    };
    let mut config = if spec.overrides.is_empty() {
        preset
    } else {
        let mut table = toml::Table::try_from(&preset)
            .map_err(|e| field_error(scenario, &format!("{field}.preset"), e.to_string()))?;
        echoslam_sensors::config::merge_overrides(&mut table, &spec.overrides);
        toml::Value::Table(table)
            .try_into::<SensorConfig>()
            .map_err(|e| field_error(scenario, &format!("{field}.overrides"), e.to_string().trim_end().to_string()))?
    };
    // Pattern files named in the scenario are found beside it, like its world and robot files.
    config.resolve_pattern_files(|file| scenario.resolve_path(&file.to_string_lossy()));
    config.name = name;
    if !spec.overrides.contains_key("seed") {
        config.seed = sensor_noise_seed(scenario.seed, i);
    }
    if !spec.emitter_mount.is_empty() {
        config.emitter.mount = spec.emitter_mount.clone();
    }
    Ok(config)
}

/// The echo engine of the scenario's sensor `i` on `robot`, built as a run builds it (preset and
/// overrides merged, mounts checked against the robot).
pub fn sensor_engine(scenario: &Scenario, i: usize, robot: &RobotModel) -> Result<EchoEngine, SimError> {
    build_sensor(scenario, i, robot).map(|s| s.engine)
}

pub(super) fn build_sensor(scenario: &Scenario, i: usize, robot: &RobotModel) -> Result<SensorRuntime, SimError> {
    let spec = &scenario.sensors[i];
    let field = format!("sensors[{i}]");
    let name = scenario.sensor_name(i);
    let mut config = sensor_config(scenario, i)?;
    if !spec.receiver_mounts.is_empty() {
        if spec.receiver_mounts.len() != config.receivers.len() {
            return Err(field_error(
                scenario,
                &format!("{field}.receiver_mounts"),
                format!("{} mounts given for {} receivers", spec.receiver_mounts.len(), config.receivers.len()),
            ));
        }
        for (r, m) in config.receivers.iter_mut().zip(&spec.receiver_mounts) {
            r.mount = m.clone();
        }
    }
    config
        .validate_at(&format!("{field}.overrides"))
        .map_err(|e| field_error(scenario, &format!("{field}.overrides"), e.to_string()))?;
    let known = || robot.mounts.keys().cloned().collect::<Vec<_>>().join(", ");
    if !robot.mounts.contains_key(&config.emitter.mount) {
        return Err(field_error(
            scenario,
            &format!("{field}.emitter_mount"),
            format!("robot {} has no mount {:?} (known: {})", robot.name, config.emitter.mount, known()),
        ));
    }
    for (k, r) in config.receivers.iter().enumerate() {
        if !robot.mounts.contains_key(&r.mount) {
            return Err(field_error(
                scenario,
                &format!("{field}.receiver_mounts[{k}]"),
                format!("robot {} has no mount {:?} (known: {})", robot.name, r.mount, known()),
            ));
        }
    }
    let engine =
        EchoEngine::new(&config).map_err(|e| SimError::Sensor { sensor: name.clone(), message: e.to_string() })?;
    let (channels, samples) = config.output_shape();
    let mut labels = Vec::new();
    let mut centres = Vec::new();
    for p in &config.pulses {
        for r in &config.receivers {
            let fc = p.centre_hz();
            labels.push(if config.pulses.len() == 1 {
                r.label.clone()
            } else {
                format!("{}@{:.2}GHz", r.label, fc / 1e9)
            });
            centres.push(fc);
        }
    }
    let info = SensorInfo {
        name: name.clone(),
        kind: match config.kind {
            SensorKind::Radar => "radar".to_string(),
            SensorKind::Sonar => "sonar".to_string(),
        },
        fs_hz: config.fs_hz,
        t0_s: config.window_start_s(),
        channels,
        samples,
        channel_labels: labels,
        channel_centre_hz: centres,
        mount: config.emitter.mount.clone(),
        unit: match config.kind {
            SensorKind::Radar => "V".to_string(),
            SensorKind::Sonar => "Pa".to_string(),
        },
        // Codes of up to 16 bits fit the int16 storage of compact datasets.
        adc_step: if config.adc.enabled && config.adc.bits <= 16 { config.adc.step() } else { 0.0 },
    };
    Ok(SensorRuntime {
        name,
        emitter_mount: config.emitter.mount.clone(),
        receiver_mounts: config.receivers.iter().map(|r| r.mount.clone()).collect(),
        engine,
        info,
    })
}

/// The controller a scenario asks for.
pub(super) fn build_controller(
    scenario: &Scenario,
    world: &World,
    robot: &RobotModel,
    start: Pose2,
) -> Result<Box<dyn Controller>, SimError> {
    let c = &scenario.controller;
    let err = |e: ControllerError| match e {
        ControllerError::Config { field, message } => field_error(scenario, &field, message),
        other => field_error(scenario, "controller.replay.file", other.to_string()),
    };
    Ok(match c.kind {
        ControllerKind::Route => {
            let route = find_route(world, &c.route.route, "controller.route.route").map_err(err)?;
            Box::new(RouteFollower::new(&c.route, &scenario.motion, route).map_err(err)?)
        }
        ControllerKind::WallFollower => {
            Box::new(WallFollower::new(&c.wall_follower, &scenario.motion, robot).map_err(err)?)
        }
        ControllerKind::Explorer => {
            Box::new(Explorer::new(&c.explorer, &scenario.motion, world, start, scenario.seed).map_err(err)?)
        }
        ControllerKind::Meander => {
            Box::new(Meander::new(&c.meander, &scenario.motion, robot, scenario.seed).map_err(err)?)
        }
        ControllerKind::Replay => {
            let path = scenario.resolve_path(&c.replay.file);
            let shown = path.display().to_string();
            let text = echoslam_numerics::input::read_to_string(&path)
                .map_err(|e| field_error(scenario, "controller.replay.file", format!("cannot read {shown}: {e}")))?;
            Box::new(Replay::new(parse_command_csv(&text, &shown).map_err(err)?))
        }
    })
}

/// The start pose: the scenario's, else the route start of the chosen (or first) route.
pub(super) fn start_pose(scenario: &Scenario, world: &World) -> Result<Pose2, SimError> {
    if let Some(p) = scenario.start {
        return Ok(p.to_pose2());
    }
    let route_controller = scenario.controller.kind == ControllerKind::Route;
    let (route_name, field) = if route_controller {
        (scenario.controller.route.route.as_str(), "controller.route.route")
    } else {
        ("", "start")
    };
    let route = find_route(world, route_name, field).map_err(|e| match e {
        ControllerError::Config { field, message } if field == "start" => {
            field_error(scenario, &field, format!("{message}; set [start] x_m, y_m, yaw_deg"))
        }
        ControllerError::Config { field, message } => field_error(scenario, &field, message),
        other => field_error(scenario, field, other.to_string()),
    })?;
    Ok(route_start(route))
}
