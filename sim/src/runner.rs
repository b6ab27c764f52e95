//! The scenario runner: steps physics and controller, integrates encoders into clean odometry, drifts
//! it, and at every sampling event records a frame (time, ground truth, odometry increment since the last
//! frame, cumulative wheel ticks, mount poses, echoes) into a dataset, frame by frame.
//!
//! Physics runs on a thread of its own, sending recorded frames through a bounded channel; the calling
//! thread renders their echoes in batches of frames in parallel (rayon, one engine clone per worker) while
//! physics drives on. Every render depends only on the frame's poses and index, and frames are written in
//! index order, so the dataset is byte-identical whatever the thread count. Sensors that trace alike from
//! the same mounts (one radar with several antennas) render from one trace and one set of path transfers
//! per frame.

use std::ops::ControlFlow;
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender};

use echoslam_robots::RobotModel;
use echoslam_sensors::config::{SensorConfig, SensorKind};
use echoslam_sensors::engine::{EchoEngine, PathTransfers, SensorError};
use echoslam_sensors::paths::Paths;
use echoslam_sensors::gpu::{Backend, BatchError, BatchRenderer, PulseRequest};
use echoslam_slam::{Dataset, DatasetHeader, DatasetWriter, EchoBlock, Frame, Odometry, Pose2, Pose3, SensorInfo};
use echoslam_worlds::World;
use rayon::prelude::*;

use crate::controllers::{
    find_route, parse_command_csv, route_start, Controller, ControllerError, DriveLimiter, Explorer, Meander,
    Observation, Replay, RouteFollower, WallFollower,
};
use crate::drift::{DriftError, DriftModel};
use crate::odometry::{DiffDriveGeometry, Encoder, OdometryError};
use crate::physics::{PhysicsError, RobotPhysics};
use echoslam_numerics::wrap_angle_rad;
use crate::scenario::{ControllerKind, Scenario, ScenarioError, StopConfig};

/// Frames whose echoes are rendered together (in parallel) before they are written.
const RENDER_BATCH: usize = 32;

/// Errors of a run, naming the scenario field, sensor or frame at fault.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("{source_name}: {field}: {message}")]
    Field { source_name: String, field: String, message: String },
    #[error("sensor {sensor}: {message}")]
    Sensor { sensor: String, message: String },
    #[error("frame {frame}: sensor {sensor}: {message}")]
    Render { frame: u64, sensor: String, message: String },
    #[error(transparent)]
    Physics(#[from] PhysicsError),
    #[error(transparent)]
    Odometry(#[from] OdometryError),
    #[error(transparent)]
    Drift(#[from] DriftError),
    #[error(transparent)]
    Dataset(#[from] echoslam_slam::DatasetError),
    /// The consumer of the frames handed over asked the run to stop.
    #[error("frame {frame}: the run was stopped by the consumer of its frames")]
    Stopped { frame: u64 },
}

/// Progress reported once per frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    pub time_s: f64,
    pub distance_m: f64,
    pub frames: u64,
    pub laps_done: f64,
    /// Best estimate of the fraction of the run done, 0..=1 (by the nearest stop condition).
    pub fraction: f64,
}

impl RunSummary {
    /// Says so when the run ended at its time limit before another stop rule it has was met.
    pub fn time_limit_notice(&self, stop: &StopConfig, controller: ControllerKind) -> Option<String> {
        let rules = stop.other_rules(controller);
        (self.stop_reason == StopReason::Duration && !rules.is_empty()).then(|| {
            format!(
                "the run ended at its time limit (stop.duration_s = {} s) before {} was met",
                self.duration_s.round(),
                rules.join(" or ")
            )
        })
    }

    /// The run's figures as JSON, as `metrics.json` gives them under `provenance.simulation`.
    pub fn figures(&self) -> serde_json::Value {
        serde_json::json!({
            "frames": self.frames,
            "physics_steps": self.physics_steps,
            "duration_s": self.duration_s,
            "distance_m": self.distance_m,
            "min_clearance_m": self.min_clearance_m,
            "laps_done": self.laps_done,
            "route_completed": self.controller_done,
            "stop_reason": format!("{:?}", self.stop_reason),
            "kidnaps": self.kidnaps_done,
        })
    }
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Duration,
    Distance,
    Laps,
    ControllerDone,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub frames: u64,
    pub physics_steps: u64,
    pub duration_s: f64,
    /// Distance driven (ground truth, kidnap jumps excluded), metres.
    pub distance_m: f64,
    /// Smallest robot–solid clearance over every physics step, metres (≥ 0: never penetrated).
    pub min_clearance_m: f64,
    pub laps_done: f64,
    /// True when the route plan (or command file) was completed.
    pub controller_done: bool,
    pub stop_reason: StopReason,
    pub kidnaps_done: usize,
    /// Ground-truth pose of every frame, in frame order.
    pub ground_truth: Vec<Pose2>,
    /// Dead-reckoned pose of every frame from the recorded (drifted) odometry, from the start pose.
    pub odometry_poses: Vec<Pose2>,
    /// Frame times, seconds.
    pub frame_times_s: Vec<f64>,
    /// The whole dataset, kept in memory when no output folder was given.
    pub dataset: Option<Dataset>,
    /// The echo-rendering backend that ran.
    pub render_backend: RenderBackendUsed,
}

fn field_error(scenario: &Scenario, field: &str, message: impl Into<String>) -> SimError {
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
struct SensorRuntime {
    name: String,
    engine: EchoEngine,
    emitter_mount: String,
    receiver_mounts: Vec<String>,
    info: SensorInfo,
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

fn build_sensor(scenario: &Scenario, i: usize, robot: &RobotModel) -> Result<SensorRuntime, SimError> {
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
fn build_controller(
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
fn start_pose(scenario: &Scenario, world: &World) -> Result<Pose2, SimError> {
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

/// A frame waiting for its echoes.
struct Pending {
    /// The frame; its `mount_poses` are the world poses of the header's mounts, in header order.
    frame: Frame,
}

/// Where frames go: a dataset folder, and as well memory or the caller's feed.
struct Sink<'f> {
    disk: Option<Box<DatasetWriter>>,
    kept: Kept<'f>,
}

/// What becomes of a frame once it is written.
enum Kept<'f> {
    Dropped,
    Memory(Vec<Frame>),
    Fed(&'f mut dyn FnMut(Feed) -> ControlFlow<()>),
}

/// What [`run_scenario_fed`] hands over as the run is recorded: the dataset header first, then every
/// frame in order, as soon as it is rendered and written.
pub enum Feed<'a> {
    Header(&'a DatasetHeader),
    Frame(Frame),
}

/// Runs `scenario`, writing the dataset to `out_dir` (a new folder; `None` keeps it in memory, in the
/// summary). `progress` is called (on the calling thread) as every frame reaches rendering. Physics,
/// controller and odometry run on a thread of their own; echoes render on the calling thread's rayon pool
/// (wrap the call in `ThreadPool::install` to choose it).
pub fn run_scenario(
    scenario: &Scenario,
    out_dir: Option<&Path>,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary, SimError> {
    scenario.validate()?;
    let world = load_world(scenario)?;
    let robot = load_robot(scenario)?;
    run_scenario_in(scenario, &world, &robot, out_dir, progress)
}

/// [`run_scenario`] with the world and robot already loaded (the scenario's `world` and `robot` are
/// then only provenance).
pub fn run_scenario_in(
    scenario: &Scenario,
    world: &World,
    robot: &RobotModel,
    out_dir: Option<&Path>,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary, SimError> {
    run_scenario_on(scenario, world, robot, out_dir, Backend::Cpu, progress)
}

/// [`run_scenario_in`] with echoes rendered on `backend`: the CPU engine (the reference), the GPU batch
/// synthesis (feature `gpu` of echoslam-sensors; GPU and CPU agree to 1e-3 relative RMS), or `Auto`, which
/// falls back to the CPU when no GPU adapter exists. [`RunSummary::render_backend`] says which rendered
/// and why; the dataset's provenance records it.
pub fn run_scenario_on(
    scenario: &Scenario,
    world: &World,
    robot: &RobotModel,
    out_dir: Option<&Path>,
    backend: Backend,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary, SimError> {
    let kept = if out_dir.is_none() { Kept::Memory(Vec::new()) } else { Kept::Dropped };
    run_scenario_to(scenario, world, robot, out_dir, kept, backend, progress)
}

/// [`run_scenario_on`] handing the header, then every frame as soon as it is made (and written to
/// `out_dir` where given), to `feed` (on the calling thread): bit for bit what reading the folder back
/// gives, while the run goes on (a whole run does SLAM alongside the simulation this way). `feed`
/// returning `Break` stops the run with [`SimError::Stopped`].
pub fn run_scenario_fed(
    scenario: &Scenario,
    world: &World,
    robot: &RobotModel,
    out_dir: Option<&Path>,
    backend: Backend,
    progress: &mut dyn FnMut(Progress),
    feed: &mut dyn FnMut(Feed) -> ControlFlow<()>,
) -> Result<RunSummary, SimError> {
    run_scenario_to(scenario, world, robot, out_dir, Kept::Fed(feed), backend, progress)
}

/// The run behind [`run_scenario_on`] and [`run_scenario_fed`]: the dataset to `out_dir` where given,
/// each frame then `kept`.
fn run_scenario_to(
    scenario: &Scenario,
    world: &World,
    robot: &RobotModel,
    out_dir: Option<&Path>,
    kept: Kept,
    backend: Backend,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary, SimError> {
    scenario.validate()?;
    let start = start_pose(scenario, world)?;
    if let Some(problem) = world.position_problem(start.x_m, start.y_m) {
        return Err(field_error(scenario, "start", format!("the robot's start {problem}")));
    }
    let physics = RobotPhysics::new(world, robot, &scenario.physics, start)?;
    let start_clearance = physics.clearance_at_pose_m(start);
    if start_clearance < 0.0 {
        return Err(field_error(
            scenario,
            "start",
            format!("the robot at ({:.3}, {:.3}) overlaps a solid by {:.3} m", start.x_m, start.y_m, -start_clearance),
        ));
    }
    let controller = build_controller(scenario, world, robot, start)?;
    let range_mounts: Vec<String> = controller.range_mounts().to_vec();
    for (i, m) in range_mounts.iter().enumerate() {
        if !robot.mounts.contains_key(m) {
            return Err(field_error(
                scenario,
                &format!("controller.range_mounts[{i}]"),
                format!("robot has no mount {m:?}"),
            ));
        }
    }
    let limiter = DriveLimiter::new(&scenario.motion, robot);
    let encoder = Encoder::new(&scenario.encoder)?;
    let geometry = DiffDriveGeometry::new(
        scenario.encoder.ticks_per_revolution,
        [robot.wheel_radius_m, robot.wheel_radius_m],
        robot.track_m,
    )?;
    let drift = DriftModel::new(&scenario.drift, scenario.seed)?;

    let mut sensors: Vec<SensorRuntime> =
        (0..scenario.sensors.len()).map(|i| build_sensor(scenario, i, robot)).collect::<Result<_, _>>()?;
    // Prepared once here, the world's BVH and transfer tables are shared by every worker's engine clone.
    for s in &mut sensors {
        s.engine
            .prepare_for(world)
            .map_err(|e| SimError::Sensor { sensor: s.name.clone(), message: e.to_string() })?;
    }
    let (gpu, render_backend) = gpu_renderers(&sensors, backend)?;
    let mut mounts: Vec<String> = Vec::new();
    for s in &sensors {
        for m in std::iter::once(&s.emitter_mount).chain(&s.receiver_mounts) {
            if !mounts.contains(m) {
                mounts.push(m.clone());
            }
        }
    }
    // Every sensor starts between floor and ceiling: a mast taller than the room, or a mount under the
    // floor, would trace from outside the world's free space.
    for (i, s) in sensors.iter().enumerate() {
        for m in std::iter::once(&s.emitter_mount).chain(&s.receiver_mounts) {
            if let Some(problem) = world.height_problem(physics.mount_pose(m)?.position_m[2]) {
                let message = format!("mount {m:?} of robot {} starts at {problem}", robot.name);
                return Err(field_error(scenario, &format!("sensors[{i}]"), message));
            }
        }
    }
    let mount_index = |name: &str| mounts.iter().position(|m| m == name).expect("mount listed in the header");
    let sensor_mounts: Vec<(usize, Vec<usize>)> = sensors
        .iter()
        .map(|s| (mount_index(&s.emitter_mount), s.receiver_mounts.iter().map(|m| mount_index(m)).collect()))
        .collect();
    // Sensors that trace alike from the same mounts (e.g. one radar with several antennas) share one trace
    // per frame: each renders from the paths of the first of them, whose trace is widened to every path
    // the others' floors keep (each still renders only the paths its own floor keeps). Within such a
    // group, sensors with the same band centres, medium and wave also share the paths' transfers.
    let trace_from = {
        let engines: Vec<&EchoEngine> = sensors.iter().map(|s| &s.engine).collect();
        first_alike(sensors.len(), |j, i| sensor_mounts[j] == sensor_mounts[i] && engines[j].can_trace_for(engines[i]))
    };
    for (i, &from) in trace_from.iter().enumerate() {
        if from != i {
            let floor = sensors[i].engine.floor().cloned();
            sensors[from].engine.trace_also_above(floor.as_ref());
        }
    }
    let engines: Vec<&EchoEngine> = sensors.iter().map(|s| &s.engine).collect();
    debug_assert!(trace_from.iter().enumerate().all(|(i, &j)| engines[j].traces_like(engines[i])));
    let transfer_from = first_alike(sensors.len(), |j, i| trace_from[j] == trace_from[i] && engines[j].transfers_like(engines[i]));
    let shares_transfers = (0..sensors.len()).map(|i| transfer_from.iter().filter(|&&f| f == transfer_from[i]).count() > 1).collect();
    let shares_trace = (0..sensors.len()).map(|i| trace_from.iter().filter(|&&f| f == trace_from[i]).count() > 1).collect();
    let sharing = Sharing { trace_from, transfer_from, shares_trace, shares_transfers };

    let mut header = DatasetHeader::new(sensors.iter().map(|s| s.info.clone()).collect(), mounts.clone());
    header.ticks_per_revolution = scenario.encoder.ticks_per_revolution;
    header.wheel_radius_m = robot.wheel_radius_m;
    header.track_m = robot.track_m;
    header.storage = scenario.dataset.storage.storage();
    header.provenance = serde_json::json!({
        "generator": "echoslam-sim",
        "version": env!("CARGO_PKG_VERSION"),
        "scenario_source": scenario.source,
        "scenario_toml": scenario.text,
        "seed": scenario.seed,
        "world": world.name,
        "robot": robot.name,
        "physics_step_hz": scenario.physics.step_hz,
        "drift": serde_json::to_value(&scenario.drift).unwrap_or(serde_json::Value::Null),
        "render_backend": render_backend.backend.to_string(),
    });
    let mut sink = Sink {
        disk: match out_dir {
            Some(dir) => {
                let mut writer = DatasetWriter::create(dir, &header)?;
                writer.set_disk_reserve((scenario.dataset.disk_reserve_gb * 1e9) as u64, "dataset.disk_reserve_gb");
                Some(Box::new(writer))
            }
            None => None,
        },
        kept,
    };
    if let Kept::Fed(feed) = &mut sink.kept {
        if feed(Feed::Header(&header)).is_break() {
            return Err(SimError::Stopped { frame: 0 });
        }
    }
    let state = DriveState { world, physics, controller, limiter, drift, start, start_clearance };
    let drive = |out: SyncSender<Recorded>| drive_and_record(scenario, state, &encoder, &geometry, &mounts, out);
    let render = |rx: Receiver<Recorded>| -> Result<Sink, SimError> {
        let mut sink = sink;
        let mut batch: Vec<Pending> = Vec::with_capacity(RENDER_BATCH);
        // A batch is also rendered once its first frame has waited a second, so that frames reach the
        // file at least every second however slowly they come (each frame renders alike in any batch).
        let mut waiting_since = std::time::Instant::now();
        for recorded in rx {
            if batch.is_empty() {
                waiting_since = std::time::Instant::now();
            }
            batch.push(recorded.pending);
            if let Some(p) = recorded.progress {
                progress(p);
            }
            if batch.len() >= RENDER_BATCH || waiting_since.elapsed() >= std::time::Duration::from_secs(1) {
                render_and_write(&mut batch, &mut sink, world, &sensors, gpu.as_deref(), &sensor_mounts, &sharing)?;
            }
        }
        render_and_write(&mut batch, &mut sink, world, &sensors, gpu.as_deref(), &sensor_mounts, &sharing)?;
        Ok(sink)
    };

    // Physics runs on its own thread while the current rayon pool renders the frames it has already
    // recorded: the channel holds at most two batches, so memory stays bounded.
    let (sink, driven) = std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Recorded>(2 * RENDER_BATCH);
        let producer = scope.spawn(move || drive(tx));
        // Dropping the receiver (when rendering fails) makes the physics thread stop at its next frame.
        let sink = render(rx);
        let driven = producer.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (sink, driven)
    });
    let sink = sink?;
    let mut summary = driven?;
    summary.render_backend = render_backend;
    if let Some(w) = sink.disk {
        w.finish()?;
    }
    summary.dataset = match sink.kept {
        Kept::Memory(frames) => Some(Dataset { header, frames }),
        Kept::Dropped | Kept::Fed(_) => None,
    };
    Ok(summary)
}

/// What the physics thread owns for the run.
struct DriveState<'w> {
    /// The world, for checking kidnap targets against its bounds.
    world: &'w World,
    physics: RobotPhysics,
    controller: Box<dyn Controller>,
    limiter: DriveLimiter,
    drift: DriftModel,
    start: Pose2,
    start_clearance: f64,
}

/// A recorded frame on its way to rendering, with the progress report to give when it arrives.
struct Recorded {
    pending: Pending,
    progress: Option<Progress>,
}

/// Steps physics, controller and odometry until a stop condition holds, sending every recorded frame (in
/// index order) to `out`. Returns the summary without the dataset; stops early, without error, when the
/// receiving side has hung up (its own error is then the run's).
fn drive_and_record(
    scenario: &Scenario,
    state: DriveState<'_>,
    encoder: &Encoder,
    geometry: &DiffDriveGeometry,
    mounts: &[String],
    out: SyncSender<Recorded>,
) -> Result<RunSummary, SimError> {
    let DriveState { world, mut physics, mut controller, mut limiter, mut drift, start, start_clearance } = state;
    let range_mounts: Vec<String> = controller.range_mounts().to_vec();
    let dt = physics.dt_s();
    let control_every = ((scenario.physics.step_hz / scenario.motion.control_hz).round() as u64).max(1);
    let mut command = Default::default();
    let mut distance_m = 0.0;
    let mut last_pose = physics.chassis_pose();
    let mut min_clearance = start_clearance.min(scenario.physics.clearance_search_m);
    let mut last_ticks = [0i64; 2];
    let mut since_frame = (0.0f64, 0.0f64, 0.0f64); // (distance, time, |turn|)
    let mut kidnaps: Vec<(usize, bool)> = (0..scenario.kidnaps.len()).map(|i| (i, false)).collect();
    let mut kidnaps_done = 0;
    let mut summary = RunSummary {
        frames: 0,
        physics_steps: 0,
        duration_s: 0.0,
        distance_m: 0.0,
        min_clearance_m: 0.0,
        laps_done: 0.0,
        controller_done: false,
        stop_reason: StopReason::Duration,
        kidnaps_done: 0,
        ground_truth: Vec::new(),
        odometry_poses: Vec::new(),
        frame_times_s: Vec::new(),
        dataset: None,
        render_backend: RenderBackendUsed::default(),
    };
    let mut dead_reckoned = start;
    let stop = &scenario.stop;
    // A run that ends with its controller is as far as the controller's task, where that is known.
    let fraction = |t: f64, d: f64, laps: f64, controller_done: Option<f64>| {
        let mut f: f64 = if stop.when_controller_done { controller_done.unwrap_or(0.0) } else { 0.0 };
        if let Some(x) = stop.duration_s {
            f = f.max(t / x);
        }
        if let Some(x) = stop.distance_m {
            f = f.max(d / x);
        }
        if let Some(x) = stop.laps {
            f = f.max(laps / x);
        }
        f.min(1.0)
    };

    // Records a frame; false when the receiving side has hung up.
    let record = |physics: &RobotPhysics,
                  drift: &mut DriftModel,
                  last_ticks: &mut [i64; 2],
                  summary: &mut RunSummary,
                  dead_reckoned: &mut Pose2,
                  progress: Option<Progress>|
     -> Result<bool, SimError> {
        let ticks = encoder.ticks_pair(physics.wheel_angles())?;
        let delta = [ticks[0] - last_ticks[0], ticks[1] - last_ticks[1]];
        *last_ticks = ticks;
        let odometry: Odometry = drift.odometry_from_ticks(delta, geometry);
        *dead_reckoned = dead_reckoned.moved_by(&odometry);
        let gt = physics.chassis_pose();
        let mount_poses: Vec<Pose3> = mounts.iter().map(|m| physics.mount_pose(m)).collect::<Result<_, _>>()?;
        let index = summary.frames;
        summary.frames += 1;
        summary.ground_truth.push(gt);
        summary.odometry_poses.push(*dead_reckoned);
        summary.frame_times_s.push(physics.time_s());
        let pending = Pending {
            frame: Frame {
                index,
                time_s: physics.time_s(),
                odometry,
                wheel_ticks: Some(ticks),
                ground_truth: Some(gt),
                mount_poses,
                echoes: Vec::new(),
            },
        };
        Ok(out.send(Recorded { pending, progress }).is_ok())
    };

    // Frame 0 at rest at the start.
    if !record(&physics, &mut drift, &mut last_ticks, &mut summary, &mut dead_reckoned, None)? {
        return Ok(summary);
    }
    let mut step: u64 = 0;
    // The watchdog's last progress: (time, distance driven).
    let mut progressed = (0.0f64, 0.0f64);
    let stop_reason = loop {
        let t = physics.time_s();
        if distance_m - progressed.1 >= scenario.watchdog.min_progress_m {
            progressed = (t, distance_m);
        } else if t - progressed.0 > scenario.watchdog.stuck_after_s {
            let here = physics.chassis_pose();
            return Err(field_error(
                scenario,
                "watchdog.stuck_after_s",
                format!(
                    "the robot drove {:.3} m in the last {:.0} s of simulated time (t = {t:.1} s) and is stuck at ({:.2}, {:.2}), \
                     {:.3} m from the nearest solid",
                    distance_m - progressed.1,
                    t - progressed.0,
                    here.x_m,
                    here.y_m,
                    physics.clearance_at_pose_m(here)
                ),
            ));
        }
        // Stop conditions, checked between steps.
        if let Some(x) = stop.duration_s {
            if t >= x - 0.5 * dt {
                break StopReason::Duration;
            }
        }
        if let Some(x) = stop.distance_m {
            if distance_m >= x {
                break StopReason::Distance;
            }
        }
        if let Some(x) = stop.laps {
            if controller.laps_done() >= x {
                break StopReason::Laps;
            }
        }
        if stop.when_controller_done && controller.finished() {
            break StopReason::ControllerDone;
        }

        // Kidnaps whose moment has come, in file order.
        for (i, done) in kidnaps.iter_mut() {
            let k = &scenario.kidnaps[*i];
            let due = k.at_time_s.is_some_and(|x| t >= x) || k.at_distance_m.is_some_and(|x| distance_m >= x);
            if *done || !due {
                continue;
            }
            *done = true;
            let here = physics.chassis_pose();
            let target = match (k.to, k.by) {
                (Some(to), _) => to.to_pose2(),
                (None, Some(by)) => {
                    here.moved_by(&Odometry { dx_m: by.x_m, dy_m: by.y_m, dyaw_rad: by.yaw_deg.to_radians() })
                }
                (None, None) => here,
            };
            // Overlap with a solid is the physics' own check, below: it knows the robot's footprint.
            if let Some(problem) = world.outside_bounds(target.x_m, target.y_m) {
                return Err(field_error(scenario, &format!("kidnaps[{i}]"), format!("target {problem}")));
            }
            let clearance = physics.clearance_at_pose_m(target);
            if clearance < 0.0 {
                return Err(field_error(
                    scenario,
                    &format!("kidnaps[{i}]"),
                    format!("target ({:.3}, {:.3}) overlaps a solid by {:.3} m", target.x_m, target.y_m, -clearance),
                ));
            }
            physics.teleport(target);
            limiter.reset();
            controller.teleported(target);
            last_pose = target;
            kidnaps_done += 1;
        }

        if step.is_multiple_of(control_every) {
            let ranges = physics.range_scan(&range_mounts)?;
            let observation = Observation { time_s: t, pose: physics.chassis_pose(), distance_m, ranges_m: &ranges };
            command = controller.command(&observation);
        }
        let (left, right) = limiter.wheel_speeds(command, dt);
        physics.set_wheel_speeds(left, right);
        physics.step();
        step += 1;

        let pose = physics.chassis_pose();
        let moved = (pose.x_m - last_pose.x_m).hypot(pose.y_m - last_pose.y_m);
        let turned = wrap_angle_rad(pose.yaw_rad - last_pose.yaw_rad).abs();
        last_pose = pose;
        distance_m += moved;
        since_frame = (since_frame.0 + moved, since_frame.1 + dt, since_frame.2 + turned);
        // The clearance query runs only where it could lower the running minimum: the same minimum as a
        // query every step.
        if let Some(c) = physics.clearance_if_below_m(min_clearance) {
            min_clearance = min_clearance.min(c);
        }

        let s = &scenario.sampling;
        let due = s.every_m.is_some_and(|x| since_frame.0 >= x)
            || s.every_s.is_some_and(|x| since_frame.1 >= x - 0.5 * dt)
            || s.every_turn_deg.is_some_and(|x| since_frame.2 >= x.to_radians());
        if due {
            since_frame = (0.0, 0.0, 0.0);
            let laps = controller.laps_done();
            let report = Progress {
                time_s: physics.time_s(),
                distance_m,
                frames: summary.frames + 1,
                laps_done: laps,
                fraction: fraction(physics.time_s(), distance_m, laps, controller.fraction_done()),
            };
            if !record(&physics, &mut drift, &mut last_ticks, &mut summary, &mut dead_reckoned, Some(report))? {
                return Ok(summary);
            }
        }
    };
    summary.physics_steps = step;
    summary.duration_s = physics.time_s();
    summary.distance_m = distance_m;
    summary.min_clearance_m = min_clearance;
    summary.laps_done = controller.laps_done();
    summary.controller_done = controller.finished();
    summary.stop_reason = stop_reason;
    summary.kidnaps_done = kidnaps_done;
    Ok(summary)
}

/// Renders the echoes of `pending` in parallel on the current rayon pool (one engine clone per worker)
/// and writes the frames in index order; empties `pending`.
fn render_and_write(
    pending: &mut Vec<Pending>,
    sink: &mut Sink<'_>,
    world: &World,
    sensors: &[SensorRuntime],
    gpu: Option<&[BatchRenderer]>,
    sensor_mounts: &[(usize, Vec<usize>)],
    sharing: &Sharing,
) -> Result<(), SimError> {
    if pending.is_empty() {
        return Ok(());
    }
    let rendered: Vec<Result<Vec<EchoBlock>, SimError>> = if sensors.is_empty() {
        pending.iter().map(|_| Ok(Vec::new())).collect()
    } else if let Some(renderers) = gpu {
        render_batch_on_gpu(pending, world, sensors, renderers, sensor_mounts)?.into_iter().map(Ok).collect()
    } else {
        pending
            .par_iter()
            .map_init(
                || sensors.iter().map(|s| s.engine.clone()).collect::<Vec<_>>(),
                |engines, p| {
                    let mut blocks = Vec::with_capacity(engines.len());
                    let mut traced: Vec<Option<Paths>> = vec![None; engines.len()];
                    let mut transfers: Vec<Option<PathTransfers>> = vec![None; engines.len()];
                    for (i, (s, (emitter, receivers))) in sensors.iter().zip(sensor_mounts).enumerate() {
                        let failed = |e: SensorError| SimError::Render {
                            frame: p.frame.index,
                            sensor: s.name.clone(),
                            message: e.to_string(),
                        };
                        let from = sharing.trace_from[i];
                        if !sharing.shares_trace[i] {
                            // A trace of its own: traced and rendered in one step (its floor's paths only).
                            let rx: Vec<Pose3> = receivers.iter().map(|&k| p.frame.mount_poses[k]).collect();
                            let echo = engines[i].render(world, &p.frame.mount_poses[*emitter], &rx, p.frame.index).map_err(failed)?;
                            blocks.push(echo_block(&echo, s, p.frame.index)?);
                            continue;
                        }
                        if traced[from].is_none() {
                            let rx: Vec<Pose3> = receivers.iter().map(|&k| p.frame.mount_poses[k]).collect();
                            traced[from] = Some(engines[i].trace(world, &p.frame.mount_poses[*emitter], &rx).map_err(failed)?);
                        }
                        let paths = traced[from].as_ref().expect("traced above");
                        let echo = if sharing.shares_transfers[i] {
                            let from = sharing.transfer_from[i];
                            let t = transfers[from].get_or_insert_with(|| engines[i].path_transfers(paths, world));
                            engines[i].render_paths_with_transfers(paths, world, t, p.frame.index)
                        } else {
                            engines[i].render_paths(paths, world, p.frame.index)
                        };
                        blocks.push(echo_block(&echo.map_err(failed)?, s, p.frame.index)?);
                    }
                    Ok(blocks)
                },
            )
            .collect()
    };
    for (p, echoes) in pending.drain(..).zip(rendered) {
        let mut frame = p.frame;
        frame.echoes = echoes?;
        if let Some(w) = &mut sink.disk {
            w.append(&frame)?;
        }
        match &mut sink.kept {
            Kept::Dropped => {}
            Kept::Memory(frames) => frames.push(frame),
            Kept::Fed(feed) => {
                let index = frame.index;
                if feed(Feed::Frame(frame)).is_break() {
                    return Err(SimError::Stopped { frame: index });
                }
            }
        }
    }
    Ok(())
}

/// Which sensor's trace and path transfers each sensor renders from (its own index where none is shared).
struct Sharing {
    trace_from: Vec<usize>,
    transfer_from: Vec<usize>,
    /// Whether another sensor renders from the same trace.
    shares_trace: Vec<bool>,
    /// Whether another sensor renders from the same transfers (only then are they kept for the frame).
    shares_transfers: Vec<bool>,
}

/// For each of `n` items, the first one (itself, if no earlier one) for which `alike(earlier, item)` holds.
fn first_alike(n: usize, alike: impl Fn(usize, usize) -> bool) -> Vec<usize> {
    (0..n).map(|i| (0..i).find(|&j| alike(j, i)).unwrap_or(i)).collect()
}

/// The echo as a dataset block, checked against the sensor's configured shape.
fn echo_block(echo: &echoslam_sensors::engine::Echo, s: &SensorRuntime, frame: u64) -> Result<EchoBlock, SimError> {
    let (channels, samples) = (s.info.channels, s.info.samples);
    let mut data = Vec::with_capacity(channels * samples);
    for ch in &echo.channels {
        data.extend_from_slice(ch);
    }
    if echo.channels.len() != channels || data.len() != channels * samples {
        return Err(SimError::Render {
            frame,
            sensor: s.name.clone(),
            message: format!(
                "echo shape {}×{} differs from the configured {channels}×{samples}",
                echo.channels.len(),
                echo.channels.first().map_or(0, Vec::len)
            ),
        });
    }
    Ok(EchoBlock { channels, samples, data })
}

/// Which backend renders a run, and why when it is not the one asked for.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RenderBackendUsed {
    pub backend: Backend,
    /// The adapter in use, or why `Auto` fell back to the CPU.
    pub note: Option<String>,
}

/// One GPU batch renderer per sensor when `backend` asks for the GPU and one is available (`None`: the
/// CPU engines render).
fn gpu_renderers(
    sensors: &[SensorRuntime],
    backend: Backend,
) -> Result<(Option<Vec<BatchRenderer>>, RenderBackendUsed), SimError> {
    if backend == Backend::Cpu || sensors.is_empty() {
        return Ok((None, RenderBackendUsed { backend: Backend::Cpu, note: None }));
    }
    let mut renderers = Vec::with_capacity(sensors.len());
    for s in sensors {
        let renderer = BatchRenderer::new(s.engine.clone(), backend)
            .map_err(|e| SimError::Sensor { sensor: s.name.clone(), message: format!("render backend {backend}: {e}") })?;
        renderers.push(renderer);
    }
    let used = RenderBackendUsed { backend: renderers[0].backend(), note: renderers[0].note().map(str::to_string) };
    if used.backend == Backend::Cpu {
        return Ok((None, used));
    }
    Ok((Some(renderers), used))
}

/// Every pending frame's echoes, one GPU batch per sensor; blocks in frame order.
fn render_batch_on_gpu(
    pending: &[Pending],
    world: &World,
    sensors: &[SensorRuntime],
    renderers: &[BatchRenderer],
    sensor_mounts: &[(usize, Vec<usize>)],
) -> Result<Vec<Vec<EchoBlock>>, SimError> {
    let mut blocks: Vec<Vec<EchoBlock>> = pending.iter().map(|_| Vec::with_capacity(sensors.len())).collect();
    for ((s, renderer), (emitter, receivers)) in sensors.iter().zip(renderers).zip(sensor_mounts) {
        let requests: Vec<PulseRequest> = pending
            .iter()
            .map(|p| PulseRequest {
                emitter: p.frame.mount_poses[*emitter],
                receivers: receivers.iter().map(|&k| p.frame.mount_poses[k]).collect(),
                pulse_index: p.frame.index,
            })
            .collect();
        let echoes = renderer.render(world, &requests).map_err(|e| match e {
            BatchError::Sensor { request, source } => {
                SimError::Render { frame: pending[request].frame.index, sensor: s.name.clone(), message: source.to_string() }
            }
            other => SimError::Render { frame: pending[0].frame.index, sensor: s.name.clone(), message: other.to_string() },
        })?;
        for ((frame_blocks, echo), p) in blocks.iter_mut().zip(&echoes).zip(pending) {
            frame_blocks.push(echo_block(echo, s, p.frame.index)?);
        }
    }
    Ok(blocks)
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod office_tests;
