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
mod tests {
    use super::*;
    use crate::controllers::RouteFollowerConfig;
    use crate::drift::DriftConfig;
    use crate::fixtures;
    use crate::odometry::arc_increment;
    use crate::scenario::{KidnapConfig, PoseConfig, SamplingConfig, StopConfig};

    /// A scenario without sensors or drift on the fixture room's 20 m loop, one lap.
    fn loop_scenario() -> Scenario {
        let mut s = Scenario { world: "open-room".into(), robot: "pioneer-like".into(), ..Scenario::default() };
        s.sensors.clear();
        s.drift = DriftConfig::none();
        s.controller.route =
            RouteFollowerConfig { route: "loop20".into(), laps: 1, reverse_laps: 0, ..Default::default() };
        s.stop = StopConfig { duration_s: Some(300.0), ..StopConfig::default() };
        s.sampling = SamplingConfig { every_m: Some(0.1), every_s: None, every_turn_deg: Some(5.0) };
        s
    }

    fn pose_error(a: Pose2, b: Pose2) -> (f64, f64) {
        ((a.x_m - b.x_m).hypot(a.y_m - b.y_m), wrap_angle_rad(a.yaw_rad - b.yaw_rad))
    }

    #[test]
    fn odometry_without_drift_matches_ground_truth_over_a_20_m_loop() {
        // Direct loop: exact wheel angles vs. encoder ticks vs. ground truth, so slip and quantisation
        // are measured separately.
        let world = fixtures::open_room();
        let robot = fixtures::pioneer_like();
        let s = loop_scenario();
        let start = start_pose(&s, &world).expect("route start");
        let mut physics = RobotPhysics::new(&world, &robot, &s.physics, start).expect("physics");
        let mut controller = build_controller(&s, &world, &robot, start).expect("controller");
        let mut limiter = DriveLimiter::new(&s.motion, &robot);
        let encoder = Encoder::new(&s.encoder).expect("encoder");
        let n = s.encoder.ticks_per_revolution;
        let (r, b) = (robot.wheel_radius_m, robot.track_m);
        let (mut from_angles, mut from_ticks) = (start, start);
        let (mut last_angles, mut last_ticks) = ([0.0; 2], [0i64; 2]);
        let mut path_m = 0.0;
        let mut last = start;
        let mut step = 0u64;
        let mut command = Default::default();
        while !controller.finished() && physics.time_s() < 200.0 {
            if step.is_multiple_of(10) {
                command = controller.command(&Observation {
                    time_s: physics.time_s(),
                    pose: physics.chassis_pose(),
                    distance_m: 0.0,
                    ranges_m: &[],
                });
            }
            let (left, right) = limiter.wheel_speeds(command, physics.dt_s());
            physics.set_wheel_speeds(left, right);
            physics.step();
            step += 1;
            let gt = physics.chassis_pose();
            path_m += (gt.x_m - last.x_m).hypot(gt.y_m - last.y_m);
            last = gt;
            let angles = physics.wheel_angles();
            from_angles = from_angles.moved_by(&arc_increment((angles[0] - last_angles[0]) * r, (angles[1] - last_angles[1]) * r, b));
            last_angles = angles;
            if step.is_multiple_of(25) {
                // Ticks at 10 Hz, like frames.
                let ticks = encoder.ticks_pair(angles).expect("ticks");
                from_ticks = from_ticks.moved_by(&crate::odometry::diff_drive_increment(
                        [ticks[0] - last_ticks[0], ticks[1] - last_ticks[1]],
                        n,
                        [r, r],
                        b,
                    ));
                last_ticks = ticks;
            }
        }
        let ticks = encoder.ticks_pair(physics.wheel_angles()).expect("ticks");
        from_ticks = from_ticks.moved_by(&crate::odometry::diff_drive_increment([ticks[0] - last_ticks[0], ticks[1] - last_ticks[1]], n, [r, r], b));
        assert!(controller.finished(), "the lap was not completed in 200 s");
        let gt = physics.chassis_pose();
        let (slip_m, slip_rad) = pose_error(from_angles, gt);
        let (quant_m, quant_rad) = pose_error(from_ticks, from_angles);
        let (total_m, total_rad) = pose_error(from_ticks, gt);
        let rolled_m = 0.5 * (physics.wheel_angles()[0] + physics.wheel_angles()[1]) * r;
        let wheel_turn_rad = (physics.wheel_angles()[1] - physics.wheel_angles()[0]) * r / b;
        let true_turn_rad = wrap_angle_rad(gt.yaw_rad - start.yaw_rad) + std::f64::consts::TAU;
        // Quantisation bound: each frame's heading is off by at most 2 ticks / track, so position by at
        // most that times the path; heading itself telescopes to within 2 ticks.
        let tick_m = std::f64::consts::TAU * r / n as f64;
        let quant_bound_rad = 2.0 * tick_m / b;
        let quant_bound_m = quant_bound_rad * path_m + 2.0 * tick_m;
        println!(
            "20 m loop: path {path_m:.3} m, wheels rolled {rolled_m:.3} m (longitudinal slip {:+.3} %), \
             turned {:.3}° by the wheels vs {:.3}° true (yaw slip {:+.3} %); \
             odometry from exact wheel angles off by {:.1} mm / {:.3}°; quantisation adds {:.2} mm / {:.4}° \
             (bound {:.2} mm / {:.4}°); total {:.1} mm / {:.3}°",
            100.0 * (rolled_m - path_m) / path_m,
            wheel_turn_rad.to_degrees(),
            true_turn_rad.to_degrees(),
            100.0 * (wheel_turn_rad - true_turn_rad) / true_turn_rad,
            slip_m * 1e3,
            slip_rad.to_degrees(),
            quant_m * 1e3,
            quant_rad.to_degrees(),
            quant_bound_m * 1e3,
            quant_bound_rad.to_degrees(),
            total_m * 1e3,
            total_rad.to_degrees()
        );
        // Pure pursuit cuts the corners of the 20 m rectangle a little.
        assert!((path_m - 20.0).abs() < 1.0, "path {path_m}");
        assert!(quant_m <= quant_bound_m && quant_rad.abs() <= quant_bound_rad + 1e-12);
        // Slip: the wheels roll within 0.5 % of the path and turn within 0.5 % of the true turn; what
        // odometry gets wrong beyond quantisation is that slip (exact wheel angles, same integration).
        assert!((rolled_m - path_m).abs() < 0.005 * path_m, "longitudinal slip {} m", rolled_m - path_m);
        assert!(
            (wheel_turn_rad - true_turn_rad).abs() < 0.005 * true_turn_rad,
            "yaw slip {} rad",
            wheel_turn_rad - true_turn_rad
        );
        assert!((slip_rad - wrap_angle_rad(from_angles.yaw_rad - gt.yaw_rad)).abs() < 1e-12);
        assert!(total_m < 0.01 * path_m, "odometry off by {total_m} m after {path_m} m");
        assert!(total_rad.abs() < 1.5f64.to_radians());
    }

    #[test]
    fn runner_odometry_without_drift_follows_ground_truth() {
        let s = loop_scenario();
        let mut fractions = Vec::new();
        let summary =
            run_scenario_in(&s, &fixtures::open_room(), &fixtures::pioneer_like(), None, &mut |p| fractions.push(p.fraction))
                .expect("run");
        assert!(summary.controller_done && summary.stop_reason == StopReason::ControllerDone);
        assert!((summary.laps_done - 1.0).abs() < 1e-9);
        // Progress follows the route, which ends the run well before its 300 s limit.
        let last = *fractions.last().expect("progress reported");
        assert!(last > 0.9 && fractions.windows(2).all(|w| w[0] <= w[1]), "progress {last} at the end of the route");
        let last = summary.frames as usize - 1;
        let (e_m, e_rad) = pose_error(summary.odometry_poses[last], summary.ground_truth[last]);
        println!(
            "runner, 20 m loop, no drift: {} frames, odometry end error {:.1} mm / {:.3}°",
            summary.frames,
            e_m * 1e3,
            e_rad.to_degrees()
        );
        assert!(e_m < 0.2 && e_rad.abs() < 1.5f64.to_radians());
        assert!(summary.min_clearance_m >= 0.0);
        let ds = summary.dataset.expect("in memory");
        assert_eq!(ds.frames.len() as u64, summary.frames);
        assert_eq!(ds.frames[0].odometry, Odometry::default());
        assert_eq!(ds.frames[0].wheel_ticks, Some([0, 0]));
        // Frames every 0.1 m or 5°: consecutive ground-truth poses are never far apart.
        for w in summary.ground_truth.windows(2) {
            assert!(pose_error(w[0], w[1]).0 < 0.1 + 0.01);
        }
    }

    #[test]
    fn runner_odometry_carries_the_configured_drift_bias() {
        // A straight 8.8 m drive, run twice with the same seed: without drift, and with BatSLAM 2.0's
        // systematic terms at b = 1 (heading bias 0.6°/m, scale error 2 %) and no noise. Physics does not
        // see the drift, so the difference of the two odometries is the drift alone.
        let mut spec = fixtures::room("straight", 12.0, 4.0, 2.5);
        spec.add_route("line", &[[1.0, 2.0], [10.0, 2.0]], false);
        let world = spec.build().expect("world");
        let robot = fixtures::pioneer_like();
        let mut s = loop_scenario();
        s.controller.route =
            RouteFollowerConfig { route: "line".into(), laps: 1, reverse_laps: 0, ..Default::default() };
        let clean = run_scenario_in(&s, &world, &robot, None, &mut |_| {}).expect("clean run");
        s.drift = DriftConfig { bias_factor: 1.0, ..DriftConfig::none() };
        let drifted = run_scenario_in(&s, &world, &robot, None, &mut |_| {}).expect("drifted run");
        assert_eq!(clean.ground_truth, drifted.ground_truth, "drift must not change the physics");
        let (cf, df) = (&clean.dataset.expect("memory").frames, &drifted.dataset.expect("memory").frames);
        let arc = |o: &Odometry| crate::odometry::arc_length_m(o);
        let clean_m: f64 = cf.iter().map(|f| arc(&f.odometry)).sum();
        let drifted_m: f64 = df.iter().map(|f| arc(&f.odometry)).sum();
        let heading_drift: f64 = df.iter().zip(cf).map(|(d, c)| d.odometry.dyaw_rad - c.odometry.dyaw_rad).sum();
        let expected = 0.6f64.to_radians() * clean_m;
        println!(
            "straight {clean_m:.3} m at b = 1: heading drift {:.4}° (expected {:.4}°), distance ×{:.5} (expected ×1.02)",
            heading_drift.to_degrees(), expected.to_degrees(), drifted_m / clean_m
        );
        assert!(clean_m > 8.0);
        assert!((heading_drift - expected).abs() < 1e-3 * expected, "heading drift {heading_drift} vs {expected}");
        assert!((drifted_m / clean_m - 1.02).abs() < 1e-4, "scale {}", drifted_m / clean_m);
    }

    #[test]
    fn recorded_ticks_redrifted_with_the_seed_reproduce_the_recorded_odometry() {
        let mut s = loop_scenario();
        s.drift = DriftConfig { slip_rate_per_m: 0.2, left_wheel_radius_error: 0.003, ..DriftConfig::default() };
        s.stop = StopConfig { duration_s: Some(20.0), ..StopConfig::default() };
        let run =
            run_scenario_in(&s, &fixtures::open_room(), &fixtures::pioneer_like(), None, &mut |_| {}).expect("run");
        let dataset = run.dataset.expect("memory");
        let again = crate::drift::reapply_drift(&dataset, &s.drift, s.seed).expect("re-drift");
        for (a, b) in dataset.frames.iter().zip(&again.frames) {
            assert_eq!(a.odometry, b.odometry, "frame {}", a.index);
        }
        let other = crate::drift::reapply_drift(&dataset, &s.drift, s.seed + 1).expect("re-drift");
        assert!(dataset.frames.iter().zip(&other.frames).any(|(a, b)| a.odometry != b.odometry));
    }

    #[test]
    fn kidnaps_move_the_robot_without_telling_odometry() {
        let mut s = loop_scenario();
        s.kidnaps.push(KidnapConfig {
            at_time_s: Some(5.0),
            by: Some(PoseConfig { x_m: 0.0, y_m: 0.0, yaw_deg: 90.0 }),
            ..Default::default()
        });
        s.stop = StopConfig { duration_s: Some(12.0), ..StopConfig::default() };
        let summary =
            run_scenario_in(&s, &fixtures::open_room(), &fixtures::pioneer_like(), None, &mut |_| {}).expect("run");
        assert_eq!(summary.kidnaps_done, 1);
        let i = summary.frame_times_s.iter().position(|&t| t > 5.0).expect("a frame after the kidnap");
        let (_, gt_turn) = pose_error(summary.ground_truth[i], summary.ground_truth[i - 1]);
        let (_, odo_turn) = pose_error(summary.odometry_poses[i], summary.odometry_poses[i - 1]);
        assert!((gt_turn.abs() - std::f64::consts::FRAC_PI_2).abs() < 0.1, "ground truth turned {gt_turn}");
        assert!(odo_turn.abs() < 0.1, "odometry saw the kidnap: {odo_turn}");
        // Into a wall: refused with the kidnap's field path.
        let mut s = loop_scenario();
        s.kidnaps.push(KidnapConfig {
            at_time_s: Some(1.0),
            to: Some(PoseConfig { x_m: 12.0, y_m: 5.0, yaw_deg: 0.0 }),
            ..Default::default()
        });
        let err = run_scenario_in(&s, &fixtures::open_room(), &fixtures::pioneer_like(), None, &mut |_| {})
            .expect_err("refused");
        assert!(err.to_string().contains("kidnaps[0]: target (12.000, 5.000) overlaps a solid"), "{err}");
    }

    #[test]
    fn bad_inputs_are_errors_naming_the_field() {
        let world = fixtures::open_room();
        let robot = fixtures::pioneer_like();
        let run =
            |s: &Scenario| run_scenario_in(s, &world, &robot, None, &mut |_| {}).expect_err("rejected").to_string();
        // Start and kidnap targets outside the world's bounds are refused, naming the field.
        let mut s = loop_scenario();
        s.start = Some(crate::scenario::PoseConfig { x_m: 500.0, y_m: 2.0, yaw_deg: 0.0 });
        let e = run(&s);
        assert!(e.contains("start: the robot's start (500, 2) is outside world"), "{e}");
        let mut s = loop_scenario();
        s.kidnaps.push(crate::scenario::KidnapConfig {
            at_time_s: Some(0.5),
            at_distance_m: None,
            to: Some(crate::scenario::PoseConfig { x_m: -40.0, y_m: 2.0, yaw_deg: 0.0 }),
            by: None,
        });
        let e = run(&s);
        assert!(e.contains("kidnaps[0]: target (-40, 2) is outside world"), "{e}");
        let mut s = loop_scenario();
        s.world = "atlantis".into();
        let e = run_scenario(&s, None, &mut |_| {}).expect_err("unknown world").to_string();
        assert!(e.starts_with("defaults: world: \"atlantis\" is neither a bundled world"), "{e}");
        let mut s = loop_scenario();
        s.world = "office".into();
        s.robot = "r2d2".into();
        let e = run_scenario(&s, None, &mut |_| {}).expect_err("unknown robot").to_string();
        assert!(e.starts_with("defaults: robot: \"r2d2\" is neither a bundled robot"), "{e}");
        let mut s = loop_scenario();
        s.controller.route.route = "nowhere".into();
        assert!(run(&s).contains("controller.route.route: world open-room has no route \"nowhere\""));
        let mut s = loop_scenario();
        s.start = Some(PoseConfig { x_m: 0.05, y_m: 5.0, yaw_deg: 0.0 });
        assert!(run(&s).contains("start: the robot at (0.050, 5.000) overlaps a solid"));

        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(dir.path().join("cmd.csv"), "t_s,v_m_s,omega_rad_s\n0,0.2,0\n1,fast,0\n").expect("write");
        let text = "world = \"open-room\"\n[controller]\nkind = \"replay\"\n[controller.replay]\nfile = \"cmd.csv\"\n";
        let path = dir.path().join("s.toml");
        let mut s = Scenario::from_toml_str(text, &path.display().to_string()).expect("valid scenario");
        s.sensors.clear();
        let e = run(&s);
        assert!(
            e.contains("controller.replay.file") && e.contains("cmd.csv:3: v_m_s: \"fast\" is not a finite number"),
            "{e}"
        );
        s.controller.replay.file = "missing.csv".into();
        assert!(run(&s).contains("controller.replay.file: cannot read"), "{}", run(&s));

        let mut s = loop_scenario();
        s.sensors.push(crate::scenario::SensorSpec { preset: "lidar".into(), ..Default::default() });
        assert!(run(&s).contains("sensors[0].preset: unknown sensor preset \"lidar\""), "{}", run(&s));
        let mut s = loop_scenario();
        let mut overrides = toml::Table::new();
        overrides.insert("fs_hz".into(), toml::Value::Float(-1.0));
        s.sensors.push(crate::scenario::SensorSpec { preset: "batslam-sonar".into(), overrides, ..Default::default() });
        assert!(run(&s).contains("sensors[0].overrides"), "{}", run(&s));
        let mut s = loop_scenario();
        let mut overrides = toml::Table::new();
        overrides.insert("sample_rate".into(), toml::Value::Float(1.0));
        s.sensors.push(crate::scenario::SensorSpec { preset: "batslam-sonar".into(), overrides, ..Default::default() });
        assert!(run(&s).contains("sensors[0].overrides") && run(&s).contains("sample_rate"), "{}", run(&s));
        let mut s = loop_scenario();
        s.sensors.push(crate::scenario::SensorSpec {
            preset: "batslam-sonar".into(),
            emitter_mount: "nose".into(),
            ..Default::default()
        });
        assert!(run(&s).contains("sensors[0].emitter_mount: robot pioneer-like has no mount \"nose\""), "{}", run(&s));
    }

    #[test]
    fn scenario_overrides_can_swap_a_pattern_for_a_measured_grid_beside_the_scenario() {
        let dir = tempfile::tempdir().unwrap();
        let mut grid = String::from("azimuth_deg,elevation_deg,frequency_hz,gain_db\n");
        for f in [4.0e9, 10.0e9] {
            for el in [-45.0, 45.0] {
                for az in [-90.0, 0.0, 90.0] {
                    grid.push_str(&format!("{az},{el},{f},{}\n", if az == 0.0 { 6.0 } else { -4.0 }));
                }
            }
        }
        std::fs::write(dir.path().join("grid.csv"), grid).unwrap();
        let mut s = loop_scenario();
        s.base_dir = Some(dir.path().to_path_buf());
        let overrides: toml::Table =
            toml::from_str("emitter = { pattern = { type = \"measured\", file = \"grid.csv\", outside_gain_db = -30.0 } }")
                .unwrap();
        s.sensors.push(crate::scenario::SensorSpec { preset: "x2-radar".into(), overrides, ..Default::default() });
        // The preset's beam table is replaced whole (its fields would not fit a measured pattern) and the
        // grid is found beside the scenario, not in the working directory.
        let config = sensor_config(&s, 0).expect("a measured emitter pattern");
        let expected =
            echoslam_sensors::pattern::PatternConfig::Measured { file: dir.path().join("grid.csv"), outside_gain_db: -30.0 };
        assert_eq!(config.emitter.pattern, expected);
        config.validate().expect("the grid covers the pulses");
    }
}

#[cfg(test)]
mod office_tests {
    use super::*;
    use crate::scenario::StopConfig;

    /// Runs `scenario` into a fresh folder on a pool of `threads` workers; returns the summary and the
    /// bytes of the dataset files.
    fn run_to_disk(scenario: &Scenario, threads: usize) -> (RunSummary, Vec<u8>, Vec<u8>) {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("dataset");
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        let summary = pool.install(|| run_scenario(scenario, Some(&out), &mut |_| {})).expect("run");
        let header = std::fs::read(out.join(echoslam_slam::dataset::HEADER_FILE)).expect("header");
        (summary, header, records(&out))
    }

    /// The bytes of a dataset's records file (`frames.bin`, or `frames.zst` of a compact one).
    fn records(dir: &Path) -> Vec<u8> {
        use echoslam_slam::dataset::{COMPRESSED_FRAMES_FILE, FRAMES_FILE};
        std::fs::read(dir.join(FRAMES_FILE)).or_else(|_| std::fs::read(dir.join(COMPRESSED_FRAMES_FILE))).expect("records")
    }

    fn check_office_run(scenario: &Scenario, max_s: f64) -> RunSummary {
        let (summary, header, frames) = run_to_disk(scenario, 1);
        println!(
            "office {:?} route: {:.0} s simulated, {} steps, {:.1} m, {:.2} laps, {} frames, min clearance {:.4} m, stop {:?}",
            scenario.controller.route.route, summary.duration_s, summary.physics_steps, summary.distance_m,
            summary.laps_done, summary.frames, summary.min_clearance_m, summary.stop_reason
        );
        assert!(summary.min_clearance_m >= 0.0, "the chassis touched a wall: {}", summary.min_clearance_m);
        assert!(summary.controller_done && summary.stop_reason == StopReason::ControllerDone, "route not completed");
        assert!(summary.duration_s < max_s);
        let (again, header2, frames2) = run_to_disk(scenario, 2);
        assert_eq!(again.frames, summary.frames);
        assert!(header == header2 && frames == frames2, "same seed, different bytes");
        summary
    }

    /// The default-test variant (≈ 3 simulated minutes): the office's open-plan loop once each way.
    #[test]
    fn office_open_plan_loop_is_collision_free_complete_and_reproducible() {
        let mut s = Scenario::bundled("office").expect("office");
        s.sensors.clear();
        s.controller.route.route = "open_plan_loop".into();
        s.controller.route.laps = 1;
        s.controller.route.reverse_laps = 1;
        s.controller.route.closing_laps = 0;
        s.stop = StopConfig { duration_s: Some(180.0), ..StopConfig::default() };
        let summary = check_office_run(&s, 180.0);
        assert!((summary.laps_done - 2.0).abs() < 1e-9);
    }

    /// The 20-minute office run: the main loop three times and once in reverse (≈ 410 m). About a minute
    /// in the dev profile on two cores: `cargo test -p echoslam-sim -- --ignored`.
    #[test]
    #[ignore]
    fn office_twenty_minutes_is_collision_free_complete_and_reproducible() {
        let mut s = Scenario::bundled("office").expect("office");
        s.sensors.clear();
        s.controller.route.laps = 3;
        s.controller.route.reverse_laps = 1;
        s.controller.route.closing_laps = 0;
        s.stop = StopConfig { duration_s: Some(1200.0), ..StopConfig::default() };
        let summary = check_office_run(&s, 1200.0);
        assert!((summary.laps_done - 4.0).abs() < 1e-9);
    }

    /// Every bundled scenario loads its world, robot and sensors and drives for 20 s without touching a
    /// wall.
    #[test]
    fn bundled_scenarios_run() {
        for name in crate::scenario::bundled_names() {
            let mut s = Scenario::bundled(name).expect("bundled");
            let world = load_world(&s).expect("world");
            let robot = load_robot(&s).expect("robot");
            for i in 0..s.sensors.len() {
                build_sensor(&s, i, &robot).unwrap_or_else(|e| panic!("{name}: sensor {i}: {e}"));
            }
            s.sensors.clear();
            s.stop = StopConfig { duration_s: Some(20.0), ..StopConfig::default() };
            let r = run_scenario_in(&s, &world, &robot, None, &mut |_| {}).unwrap_or_else(|e| panic!("{name}: {e}"));
            println!(
                "{name}: {:.1} m in 20 s, {} frames, min clearance {:.3} m",
                r.distance_m, r.frames, r.min_clearance_m
            );
            assert!(r.distance_m > 2.0, "{name}: the robot barely moved ({} m)", r.distance_m);
            assert!(r.min_clearance_m >= 0.0, "{name}: touched a wall");
        }
    }

    /// Sensors that differ only in their antennas share each frame's trace, and each renders exactly what
    /// it renders alone; a sensor with other receivers (the monaural sonar) traces for itself.
    #[test]
    fn sensors_sharing_a_trace_render_what_they_render_alone() {
        let mut s = Scenario::bundled("office").expect("office");
        s.stop = StopConfig { duration_s: Some(3.0), ..StopConfig::default() };
        let presets = ["x2-radar", "x2-radar-doughnut", "batslam-sonar", "batslam-sonar-monaural", "batslam-sonar-isotropic-ears"];
        // A lower order keeps the test quick; the seed is stated, as the sensors' indices differ below.
        let spec = |preset: &str| crate::scenario::SensorSpec {
            preset: preset.into(),
            overrides: toml::from_str("seed = 5\npaths = { max_order = 2 }\nrange_window = { max_m = 5.0 }").expect("toml"),
            ..Default::default()
        };
        s.sensors = presets.iter().map(|p| spec(p)).collect();
        let world = load_world(&s).expect("world");
        let robot = load_robot(&s).expect("robot");
        let sensors: Vec<SensorRuntime> = (0..s.sensors.len()).map(|i| build_sensor(&s, i, &robot).expect("sensor")).collect();
        let (radar, doughnut, sonar, monaural) = (&sensors[0].engine, &sensors[1].engine, &sensors[2].engine, &sensors[3].engine);
        // Their floors differ with their antennas: the run widens the first one's trace for the others.
        assert!(radar.can_trace_for(doughnut) && sonar.can_trace_for(&sensors[4].engine));
        assert!(!radar.traces_like(doughnut) && radar.floor().is_some());
        assert!(!radar.can_trace_for(sonar) && !sonar.can_trace_for(monaural));
        let together = run_scenario_in(&s, &world, &robot, None, &mut |_| {}).expect("run").dataset.expect("dataset");
        assert!(together.frames.len() >= 5, "{} frames", together.frames.len());
        for (i, preset) in presets.iter().enumerate() {
            let mut alone_scenario = s.clone();
            alone_scenario.sensors = vec![spec(preset)];
            let alone = run_scenario_in(&alone_scenario, &world, &robot, None, &mut |_| {}).expect("run").dataset.expect("dataset");
            assert_eq!(alone.frames.len(), together.frames.len());
            for (a, t) in alone.frames.iter().zip(&together.frames) {
                assert!(a.echoes[0].data.iter().any(|v| *v != 0.0), "{preset}: frame {} silent", a.index);
                let bits = |b: &EchoBlock| b.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert!(bits(&a.echoes[0]) == bits(&t.echoes[i]), "{preset}: frame {} differs", a.index);
            }
        }
    }

    /// The GPU backend records the same run as the CPU reference: identical poses and odometry, echoes
    /// within 1e-3 relative RMS per channel (the batch synthesis' stated agreement). Where no GPU can be had
    /// `Auto` renders on the CPU, bit for bit, and says why; `Gpu` is then an error naming the backend.
    #[test]
    fn gpu_backend_matches_the_cpu_reference_or_falls_back_with_a_reason() {
        let mut s = Scenario::bundled("office").expect("office");
        s.stop = StopConfig { duration_s: Some(4.0), ..StopConfig::default() };
        for sensor in &mut s.sensors {
            sensor.overrides = toml::from_str("paths = { max_order = 2 }\nrange_window = { max_m = 5.0 }").expect("toml");
        }
        let world = load_world(&s).expect("world");
        let robot = load_robot(&s).expect("robot");
        let run = |backend| run_scenario_on(&s, &world, &robot, None, backend, &mut |_| {});
        let cpu = run(Backend::Cpu).expect("cpu run");
        assert_eq!(cpu.render_backend, RenderBackendUsed { backend: Backend::Cpu, note: None });
        let auto = run(Backend::Auto).expect("auto never fails for want of a GPU");
        let (a, b) = (cpu.dataset.expect("in memory"), auto.dataset.expect("in memory"));
        assert!(a.frames.len() > 8, "{} frames", a.frames.len());
        let note = auto.render_backend.note.clone().unwrap_or_default();
        match auto.render_backend.backend {
            Backend::Cpu => {
                println!("SKIPPED GPU comparison: {note}");
                assert!(note.contains("CPU"), "the fallback says where it renders: {note:?}");
                assert!(a.frames == b.frames, "the CPU fallback is the CPU reference");
                if std::env::var("ECHOSLAM_REQUIRE_GPU").as_deref() == Ok("1") {
                    panic!("ECHOSLAM_REQUIRE_GPU=1 but no GPU rendered: {note}");
                }
                let err = run(Backend::Gpu).expect_err("no GPU: the gpu backend must fail");
                assert!(err.to_string().contains("gpu"), "{err}");
            }
            used => {
                assert_eq!(used, Backend::Gpu);
                let mut worst = 0.0f64;
                for (fa, fb) in a.frames.iter().zip(&b.frames) {
                    assert_eq!((fa.ground_truth, fa.odometry), (fb.ground_truth, fb.odometry), "frame {}", fa.index);
                    for (ea, eb) in fa.echoes.iter().zip(&fb.echoes) {
                        for (ca, cb) in ea.data.chunks(ea.samples).zip(eb.data.chunks(eb.samples)) {
                            let energy: f64 = ca.iter().map(|&v| f64::from(v).powi(2)).sum();
                            let error: f64 = ca.iter().zip(cb).map(|(&x, &y)| f64::from(x - y).powi(2)).sum();
                            if energy > 0.0 {
                                worst = worst.max((error / energy).sqrt());
                            }
                        }
                    }
                }
                println!("GPU ({note}) against CPU: worst channel relative RMS {worst:.2e}");
                assert!(worst <= 1e-3, "GPU echoes differ from the CPU reference by {worst:.2e} relative RMS");
            }
        }
    }

    /// Echo rendering in parallel batches writes the same bytes on 1 and 3 threads; another seed differs.
    #[test]
    fn echo_datasets_are_byte_identical_across_thread_counts() {
        let mut s = Scenario::bundled("office").expect("office");
        s.stop = StopConfig { duration_s: Some(12.0), ..StopConfig::default() };
        // Cheaper sensors than the presets (first-order paths, 4 m window): determinism, not fidelity.
        for sensor in &mut s.sensors {
            let cheap: toml::Table =
                toml::from_str("paths = { max_order = 1 }\nrange_window = { max_m = 4.0 }").expect("toml");
            sensor.overrides = cheap;
        }
        let (a, header_a, frames_a) = run_to_disk(&s, 1);
        let (_, header_b, frames_b) = run_to_disk(&s, 3);
        assert!(a.frames > 30, "{} frames", a.frames);
        assert!(frames_a.len() > 1_000_000, "echoes are in the frames: {} bytes", frames_a.len());
        assert_eq!(header_a, header_b);
        assert!(frames_a == frames_b, "1 and 3 threads wrote different frames");
        s.seed += 1;
        let (_, _, frames_c) = run_to_disk(&s, 2);
        assert!(frames_a != frames_c, "another seed gave the same frames");
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("d");
        s.seed -= 1;
        run_scenario(&s, Some(&out), &mut |_| {}).expect("run");
        let dataset = echoslam_slam::Dataset::load(&out).expect("readable dataset");
        assert_eq!(records(&out), frames_a);
        s.seed += 1;
        assert_eq!(dataset.header.sensors.len(), 2);
        assert_eq!(dataset.header.provenance["seed"], serde_json::json!(s.seed - 1));
        let radar = &dataset.frames[5].echoes[0];
        assert!(radar.data.iter().any(|&x| x != 0.0), "radar echoes are empty");
        // Handed over as it is written: the same bytes on disk, and in memory what reading them gives.
        s.seed -= 1;
        let kept_out = dir.path().join("kept");
        let (world, robot) = (load_world(&s).expect("world"), load_robot(&s).expect("robot"));
        let (mut header, mut frames) = (None, Vec::new());
        let mut feed = |fed: Feed| {
            match fed {
                Feed::Header(h) => header = Some(h.clone()),
                Feed::Frame(f) => frames.push(f),
            }
            ControlFlow::Continue(())
        };
        run_scenario_fed(&s, &world, &robot, Some(&kept_out), Backend::Cpu, &mut |_| {}, &mut feed).expect("run");
        assert_eq!(records(&kept_out), frames_a);
        let fed = Dataset { header: header.expect("header handed over"), frames };
        assert!(fed == dataset, "the dataset handed over differs from the one read back");
    }
}
