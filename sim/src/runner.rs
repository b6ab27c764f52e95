//! The scenario runner: steps physics and controller, integrates encoders into clean odometry, drifts
//! it, and at every sampling event records a frame (time, ground truth, odometry increment since the last
//! frame, cumulative wheel ticks, mount poses, echoes) into a dataset, frame by frame.
//!
//! Physics runs on a thread of its own, sending recorded frames through a bounded channel; the calling
//! thread renders their echoes in batches of frames in parallel (rayon: the engines and scenes shared, a
//! scratch per worker) while physics drives on. Every render depends only on the frame's poses and
//! index, and frames are written in index order, so the dataset is byte-identical whatever the thread
//! count. Sensors that trace alike from the same mounts (one radar with several antennas) render from one
//! trace and one set of path transfers per frame.

use std::ops::ControlFlow;
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender};

use echoslam_robots::RobotModel;
use echoslam_sensors::config::{SensorConfig, SensorKind};
use echoslam_sensors::engine::{EchoEngine, EchoScene, PathSource, PathTransfers, SensorError};
use echoslam_sensors::paths::Paths;
use echoslam_sensors::gpu::{Backend, BatchError, BatchRenderer, PulseRequest};
use echoslam_slam::{Dataset, DatasetHeader, DatasetWriter, EchoBlock, Frame, Odometry, Pose2, Pose3, SensorInfo};
use echoslam_numerics::wrap_angle_rad;
use echoslam_worlds::World;
use rayon::prelude::*;

use crate::controllers::{
    find_route, parse_command_csv, route_start, Controller, ControllerError, DriveLimiter, Explorer, Meander,
    Observation, Replay, RouteFollower, WallFollower,
};
use crate::drift::{DriftError, DriftModel};
use crate::odometry::{DiffDriveGeometry, Encoder, OdometryError};
use crate::physics::{PhysicsError, RobotPhysics};
use crate::scenario::{ControllerKind, Scenario, ScenarioError, StopConfig};

mod drive;
mod render;
mod setup;

pub use render::RenderBackendUsed;
pub use setup::{load_robot, load_world, sensor_config, sensor_engine, sensor_noise_seed};
use drive::{drive_and_record, DriveState, Recorded};
use render::{first_alike, gpu_renderers, render_and_write, Rendering, Sharing};
use setup::{build_controller, build_sensor, field_error, start_pose, SensorRuntime};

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

/// What [`ScenarioRun::feed`] hands over as the run is recorded: the dataset header first, then every
/// frame in order, as soon as it is rendered and written.
pub enum Feed<'a> {
    Header(&'a DatasetHeader),
    Frame(Frame),
}

/// One run of a scenario, set up step by step and started with [`ScenarioRun::run`]:
///
/// ```no_run
/// # use echoslam_sim::{runner::ScenarioRun, scenario::Scenario};
/// # let scenario: Scenario = unimplemented!();
/// let summary = ScenarioRun::new(&scenario).out_dir(std::path::Path::new("out/dataset")).run()?;
/// # Ok::<(), echoslam_sim::runner::SimError>(())
/// ```
///
/// Physics, controller and odometry run on a thread of their own; echoes render on the calling thread's
/// rayon pool (wrap the call in `ThreadPool::install` to choose it).
pub struct ScenarioRun<'a> {
    scenario: &'a Scenario,
    world: Option<&'a World>,
    robot: Option<&'a RobotModel>,
    out_dir: Option<&'a Path>,
    backend: Backend,
    progress: Option<&'a mut dyn FnMut(Progress)>,
    feed: Option<&'a mut dyn FnMut(Feed) -> ControlFlow<()>>,
}

impl<'a> ScenarioRun<'a> {
    /// A run of `scenario` as it stands: its world and robot loaded from the files it names, the dataset
    /// kept in memory (in [`RunSummary::dataset`]), echoes rendered on the CPU.
    pub fn new(scenario: &'a Scenario) -> Self {
        ScenarioRun { scenario, world: None, robot: None, out_dir: None, backend: Backend::Cpu, progress: None, feed: None }
    }

    /// Runs in `world`, already loaded (the scenario's `world` is then only provenance).
    pub fn world(mut self, world: &'a World) -> Self {
        self.world = Some(world);
        self
    }

    /// Runs with `robot`, already loaded (the scenario's `robot` is then only provenance).
    pub fn robot(mut self, robot: &'a RobotModel) -> Self {
        self.robot = Some(robot);
        self
    }

    /// Writes the dataset to `out_dir`, a new folder, instead of keeping it in memory.
    pub fn out_dir<P: AsRef<Path> + ?Sized>(mut self, out_dir: &'a P) -> Self {
        self.out_dir = Some(out_dir.as_ref());
        self
    }

    /// Renders the echoes on `backend`: the CPU engine (the reference), the GPU batch synthesis (feature
    /// `gpu` of echoslam-sensors; GPU and CPU agree to 1e-3 relative RMS), or `Auto`, which falls back to
    /// the CPU when no GPU adapter exists. [`RunSummary::render_backend`] says which rendered and why; the
    /// dataset's provenance records it.
    pub fn backend(mut self, backend: Backend) -> Self {
        self.backend = backend;
        self
    }

    /// Calls `progress` (on the calling thread) as every frame reaches rendering.
    pub fn progress(mut self, progress: &'a mut dyn FnMut(Progress)) -> Self {
        self.progress = Some(progress);
        self
    }

    /// Hands the header, then every frame as soon as it is made (and written, with an out folder), to
    /// `feed` on the calling thread instead of keeping them: bit for bit what reading the folder back
    /// gives, while the run goes on (a whole run does SLAM alongside the simulation this way). `feed`
    /// returning `Break` stops the run with [`SimError::Stopped`].
    pub fn feed(mut self, feed: &'a mut dyn FnMut(Feed) -> ControlFlow<()>) -> Self {
        self.feed = Some(feed);
        self
    }

    /// Validates the scenario, loads what was not given and runs it.
    pub fn run(self) -> Result<RunSummary, SimError> {
        let ScenarioRun { scenario, world, robot, out_dir, backend, progress, feed } = self;
        scenario.validate()?;
        let loaded_world;
        let world = match world {
            Some(world) => world,
            None => {
                loaded_world = load_world(scenario)?;
                &loaded_world
            }
        };
        let loaded_robot;
        let robot = match robot {
            Some(robot) => robot,
            None => {
                loaded_robot = load_robot(scenario)?;
                &loaded_robot
            }
        };
        let kept = match (feed, out_dir) {
            (Some(feed), _) => Kept::Fed(feed),
            (None, None) => Kept::Memory(Vec::new()),
            (None, Some(_)) => Kept::Dropped,
        };
        let mut no_progress = |_: Progress| {};
        let progress = progress.unwrap_or(&mut no_progress);
        record(scenario, world, robot, out_dir, kept, backend, progress)
    }
}

/// The run behind [`ScenarioRun::run`] (the scenario validated there): the dataset to `out_dir` where
/// given, each frame then `kept`.
fn record(
    scenario: &Scenario,
    world: &World,
    robot: &RobotModel,
    out_dir: Option<&Path>,
    kept: Kept,
    backend: Backend,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary, SimError> {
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
    // Each sensor's scene of the world (its BVH, discovery cells and transfer tables), built once and
    // shared by every rendering worker.
    let scenes = sensors
        .iter()
        .map(|s| s.engine.prepare(world).map_err(|e| SimError::Sensor { sensor: s.name.clone(), message: e.to_string() }))
        .collect::<Result<Vec<_>, _>>()?;
    let rendering = Rendering { world, sensors: &sensors, scenes, gpu, sensor_mounts: &sensor_mounts, sharing };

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
        let mut batch: Vec<Frame> = Vec::with_capacity(RENDER_BATCH);
        // A batch is also rendered once its first frame has waited a second, so that frames reach the
        // file at least every second however slowly they come (each frame renders alike in any batch).
        let mut waiting_since = std::time::Instant::now();
        for recorded in rx {
            if batch.is_empty() {
                waiting_since = std::time::Instant::now();
            }
            batch.push(recorded.frame);
            if let Some(p) = recorded.progress {
                progress(p);
            }
            if batch.len() >= RENDER_BATCH || waiting_since.elapsed() >= std::time::Duration::from_secs(1) {
                render_and_write(&mut batch, &mut sink, &rendering)?;
            }
        }
        render_and_write(&mut batch, &mut sink, &rendering)?;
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

#[cfg(test)]
mod tests;

