//! Scenario files: everything one simulated run needs (world, robot, controller, stop condition,
//! sampling, encoder, drift, sensors, kidnaps, physics, seed) as TOML. Every key is optional; the
//! defaults are listed by [`defaults_documented`] (`echoslam config --defaults`).

use std::path::{Path, PathBuf};

use echoslam_slam::Pose2;
use serde::{Deserialize, Serialize};

use crate::controllers::{ExplorerConfig, MeanderConfig, MotionLimits, RouteFollowerConfig, WallFollowerConfig};
use crate::drift::DriftConfig;
use crate::odometry::EncoderConfig;
use crate::physics::PhysicsConfig;

/// A planar pose in a scenario file.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// x position, metres.
    pub x_m: f64,
    /// y position, metres.
    pub y_m: f64,
    /// Heading, degrees counter-clockwise from +x.
    pub yaw_deg: f64,
}

impl Default for PoseConfig {
    fn default() -> Self {
        PoseConfig { x_m: 0.0, y_m: 0.0, yaw_deg: 0.0 }
    }
}

impl PoseConfig {
    pub fn to_pose2(self) -> Pose2 {
        Pose2 { x_m: self.x_m, y_m: self.y_m, yaw_rad: self.yaw_deg.to_radians() }
    }

    fn validate(&self, field: &str) -> Result<(), (String, String)> {
        for (name, v) in [("x_m", self.x_m), ("y_m", self.y_m), ("yaw_deg", self.yaw_deg)] {
            if !v.is_finite() {
                return Err((format!("{field}.{name}"), format!("must be finite, got {v}")));
            }
        }
        Ok(())
    }
}

/// Which controller drives the robot.
/// TOML: `kind = "route"`, `"wall_follower"`, ... (the older `"wall-follower"` is read too).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Pure pursuit along a world route ([controller.route]).
    Route,
    /// Wall following with the range sonars ([controller.wall_follower]).
    #[serde(alias = "wall-follower")]
    WallFollower,
    /// Random walk over the route graph ([controller.explorer]).
    Explorer,
    /// Meandering with obstacle avoidance ([controller.meander]).
    Meander,
    /// Replay of a velocity-command file ([controller.replay]).
    Replay,
}

/// Replay settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// Velocity-command CSV (`t_s,v_m_s,omega_rad_s`), relative to the scenario file's folder.
    pub file: String,
}

/// The controller and the settings of every kind (only the chosen kind's table is used).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Controller kind: "route", "wall_follower", "explorer", "meander" or "replay".
    pub kind: ControllerKind,
    pub route: RouteFollowerConfig,
    pub wall_follower: WallFollowerConfig,
    pub explorer: ExplorerConfig,
    pub meander: MeanderConfig,
    pub replay: ReplayConfig,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: ControllerKind::Route,
            route: RouteFollowerConfig::default(),
            wall_follower: WallFollowerConfig::default(),
            explorer: ExplorerConfig::default(),
            meander: MeanderConfig::default(),
            replay: ReplayConfig::default(),
        }
    }
}

/// When the run ends: the first condition met (any combination). A `[stop]` table in a file replaces the
/// default rule as a whole, so unset keys there are off.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StopConfig {
    /// Stop after this much simulated time, seconds (default 3600 s, so that every run has a time limit;
    /// inf: none).
    pub duration_s: Option<f64>,
    /// Stop after driving this far, metres (unset: no distance limit).
    pub distance_m: Option<f64>,
    /// Stop after this many route laps (route controller; unset: no lap limit).
    pub laps: Option<f64>,
    /// Stop when the controller is done (route plan completed, command file ended).
    pub when_controller_done: bool,
}

impl Default for StopConfig {
    fn default() -> Self {
        StopConfig { duration_s: Some(3600.0), distance_m: None, laps: None, when_controller_done: true }
    }
}

impl StopConfig {
    /// The stop rules other than the time limit, as a user would name them (empty: none).
    pub fn other_rules(&self, controller: ControllerKind) -> Vec<String> {
        let mut rules = Vec::new();
        if let Some(d) = self.distance_m {
            rules.push(format!("stop.distance_m = {d} m"));
        }
        if let Some(l) = self.laps {
            rules.push(format!("stop.laps = {l}"));
        }
        if self.when_controller_done && matches!(controller, ControllerKind::Route | ControllerKind::Replay) {
            rules.push("the controller's end (stop.when_controller_done)".to_string());
        }
        rules
    }
}

/// The stall watchdog: a run whose robot makes no progress stops with an error instead of running on
/// (a robot stuck on a wall with a distance-only stop rule would never end).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Simulated time without progress after which the run stops with an error, seconds (inf: never).
    pub stuck_after_s: f64,
    /// Distance driven that counts as progress, metres.
    pub min_progress_m: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        WatchdogConfig { stuck_after_s: 120.0, min_progress_m: 0.1 }
    }
}

/// When a frame is recorded: after any of these since the last frame (a `[sampling]` table in a file
/// replaces this default rule as a whole, so unset keys there are off).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingConfig {
    /// A frame every this many metres driven (unset: off).
    pub every_m: Option<f64>,
    /// A frame every this many seconds (unset: off).
    pub every_s: Option<f64>,
    /// A frame after the heading turned by this many degrees (unset: off).
    pub every_turn_deg: Option<f64>,
}

fn default_sampling() -> SamplingConfig {
    SamplingConfig { every_m: Some(0.15), every_s: None, every_turn_deg: Some(10.0) }
}

/// One echo sensor of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// Sensor name in the dataset (empty: the preset's name, or a sensor file's stem); unique within the
    /// scenario.
    pub name: String,
    /// Preset the sensor starts from (see `echoslam echo --presets`), e.g. "x2-radar", "batslam-sonar";
    /// or a sensor TOML file (`*.toml`, relative to the scenario's folder), as `echoslam echo --sensor`
    /// takes.
    pub preset: String,
    /// Robot mount carrying the emitter (empty: the preset's, e.g. "radar_tx" or "sonar_emitter").
    pub emitter_mount: String,
    /// Robot mounts of the receivers in order (empty: the preset's, e.g. ["ear_left", "ear_right"]).
    pub receiver_mounts: Vec<String>,
    /// Any fields of the sensor configuration to change (an inline table merged key by key onto the
    /// preset, e.g. `{ fs_hz = 4e5, range_window = { max_m = 6.0 } }`).
    pub overrides: toml::Table,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec {
            name: String::new(),
            preset: "batslam-sonar".to_string(),
            emitter_mount: String::new(),
            receiver_mounts: Vec::new(),
            overrides: toml::Table::new(),
        }
    }
}

fn default_sensors() -> Vec<SensorSpec> {
    vec![
        SensorSpec { preset: "x2-radar".to_string(), ..SensorSpec::default() },
        SensorSpec { preset: "batslam-sonar".to_string(), ..SensorSpec::default() },
    ]
}

/// A kidnap: the robot is picked up and put down elsewhere, and odometry is not told.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KidnapConfig {
    /// When: simulated time, seconds (set this or `at_distance_m`).
    pub at_time_s: Option<f64>,
    /// When: distance driven, metres (set this or `at_time_s`).
    pub at_distance_m: Option<f64>,
    /// Where to: an absolute pose (set this or `by`).
    pub to: Option<PoseConfig>,
    /// Where to: a displacement in the robot's body frame at the time (x forward, y left, yaw turn), e.g.
    /// `{ yaw_deg = 90 }` turns it on the spot (set this or `to`).
    pub by: Option<PoseConfig>,
}

/// How a run's dataset is stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DatasetStorage {
    /// Float32 samples, uncompressed in `frames.bin` (memory-mappable).
    Full,
    /// ADC'd channels as int16 codes, records in zstd chunks in `frames.zst` (lossless).
    #[default]
    Compact,
}

impl DatasetStorage {
    /// The dataset header's storage.
    pub fn storage(self) -> echoslam_slam::Storage {
        match self {
            DatasetStorage::Full => echoslam_slam::Storage::FULL,
            DatasetStorage::Compact => echoslam_slam::Storage::COMPACT,
        }
    }
}

/// The dataset a run writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    /// `full` or `compact`.
    pub storage: DatasetStorage,
    /// Free disk space the dataset must leave, GB: a run that would write into it stops with an error,
    /// its frames so far readable (0: never checked).
    pub disk_reserve_gb: f64,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        DatasetConfig { storage: DatasetStorage::default(), disk_reserve_gb: 1.0 }
    }
}

/// A simulated run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// World: a bundled name (office, lab, corridor-loop, arena, hall) or a path to a world TOML file.
    pub world: String,
    /// Robot: a bundled name (pioneer-p3dx, patrolbot) or a path to a URDF file.
    pub robot: String,
    /// Seed of every random draw of the run (drift, controllers, sensor noise).
    pub seed: u64,
    /// Start pose (unset: the controller's route start, i.e. its first point facing the second).
    pub start: Option<PoseConfig>,
    pub controller: ControllerConfig,
    pub motion: MotionLimits,
    pub stop: StopConfig,
    #[serde(default = "default_sampling")]
    pub sampling: SamplingConfig,
    pub encoder: EncoderConfig,
    pub drift: DriftConfig,
    pub physics: PhysicsConfig,
    #[serde(default = "default_sensors")]
    pub sensors: Vec<SensorSpec>,
    pub kidnaps: Vec<KidnapConfig>,
    /// The stall watchdog.
    pub watchdog: WatchdogConfig,
    /// How the dataset is stored.
    pub dataset: DatasetConfig,
    /// Where the scenario came from (file path or `bundled:NAME`), for messages and provenance.
    #[serde(skip)]
    pub source: String,
    /// Folder that relative paths (world, robot, command file) are resolved against.
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
    /// The TOML text the scenario was read from (provenance), empty when built in code.
    #[serde(skip)]
    pub text: String,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            world: "office".to_string(),
            robot: "pioneer-p3dx".to_string(),
            seed: 1,
            start: None,
            controller: ControllerConfig::default(),
            motion: MotionLimits::default(),
            stop: StopConfig::default(),
            sampling: default_sampling(),
            encoder: EncoderConfig::default(),
            drift: DriftConfig::default(),
            physics: PhysicsConfig::default(),
            sensors: default_sensors(),
            kidnaps: Vec::new(),
            watchdog: WatchdogConfig::default(),
            dataset: DatasetConfig::default(),
            source: "defaults".to_string(),
            base_dir: None,
            text: String::new(),
        }
    }
}

/// Errors reading a scenario, naming the source and the field.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{source_name}: {message}")]
    Parse { source_name: String, message: String },
    #[error("{source_name}: {field}: {message}")]
    Invalid { source_name: String, field: String, message: String },
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("unknown bundled scenario {name:?} (known: {known})")]
    UnknownBundled { name: String, known: String },
}

/// (name, TOML text) of the bundled scenarios, one per bundled world.
const BUNDLED: [(&str, &str); 5] = [
    ("office", include_str!("../data/office.toml")),
    ("lab", include_str!("../data/lab.toml")),
    ("corridor-loop", include_str!("../data/corridor-loop.toml")),
    ("arena", include_str!("../data/arena.toml")),
    ("hall", include_str!("../data/hall.toml")),
];
const BUNDLED_NAMES: [&str; 5] = [BUNDLED[0].0, BUNDLED[1].0, BUNDLED[2].0, BUNDLED[3].0, BUNDLED[4].0];

/// Names accepted by [`Scenario::bundled`]; the first is the default scenario.
pub fn bundled_names() -> &'static [&'static str] {
    &BUNDLED_NAMES
}

impl Scenario {
    /// Parses and validates a scenario; `source` names it in errors (a file path or `bundled:NAME`).
    /// Relative paths inside are resolved against the folder of `source` when it is a path.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Scenario, ScenarioError> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e: toml::de::Error| ScenarioError::Parse {
            source_name: source.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        scenario.source = source.to_string();
        scenario.text = text.to_string();
        scenario.base_dir =
            if source.starts_with("bundled:") { None } else { Path::new(source).parent().map(Path::to_path_buf) };
        scenario.validate()?;
        Ok(scenario)
    }

    /// Parses a run file: a scenario plus optional `[[slam]]` tables, which are taken out and returned
    /// as they are. The scenario keeps the whole text as its provenance; relative paths resolve against
    /// `base_dir` (the run file's folder) where given.
    pub fn from_run_file_str(
        text: &str,
        source: &str,
        base_dir: Option<&Path>,
    ) -> Result<(Scenario, Option<toml::Value>), ScenarioError> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e: toml::de::Error| ScenarioError::Parse {
            source_name: source.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let slam_tables = table.remove("slam");
        let scenario_text = toml::to_string(&table)
            .map_err(|e| ScenarioError::Parse { source_name: source.to_string(), message: e.to_string() })?;
        let mut scenario = Scenario::from_toml_str(&scenario_text, source)?;
        scenario.text = text.to_string();
        if let Some(dir) = base_dir {
            scenario.base_dir = Some(dir.to_path_buf());
        }
        Ok((scenario, slam_tables))
    }

    /// Reads a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let text = echoslam_numerics::input::read_to_string(path.as_ref())
            .map_err(|e| ScenarioError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Scenario::from_toml_str(&text, &path.display().to_string())
    }

    /// A bundled scenario by name (see [`bundled_names`]).
    pub fn bundled(name: &str) -> Result<Scenario, ScenarioError> {
        let (_, text) = BUNDLED
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| ScenarioError::UnknownBundled { name: name.to_string(), known: BUNDLED_NAMES.join(", ") })?;
        Scenario::from_toml_str(text, &format!("bundled:{name}"))
    }

    /// The TOML text of a bundled scenario.
    pub fn bundled_text(name: &str) -> Option<&'static str> {
        BUNDLED.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
    }

    /// A path from the scenario, resolved against the scenario's folder when relative.
    pub fn resolve_path(&self, path: &str) -> PathBuf {
        let p = Path::new(path);
        match (&self.base_dir, p.is_relative()) {
            (Some(dir), true) => dir.join(p),
            _ => p.to_path_buf(),
        }
    }

    fn invalid(&self, field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid { source_name: self.source.clone(), field: field.into(), message: message.into() }
    }

    /// Checks every value that does not need the world or robot (those are checked when they are
    /// loaded, by the runner, with the same field paths).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.world.trim().is_empty() {
            return Err(self.invalid("world", "must name a bundled world or a world file"));
        }
        if self.robot.trim().is_empty() {
            return Err(self.invalid("robot", "must name a bundled robot or a URDF file"));
        }
        if let Some(start) = &self.start {
            start.validate("start").map_err(|(f, m)| self.invalid(f, m))?;
        }
        let c = &self.controller;
        let controller_result = match c.kind {
            ControllerKind::Route => c.route.validate("controller.route"),
            _ => Ok(()),
        };
        controller_result.map_err(|e| self.controller_error(e))?;
        if c.kind == ControllerKind::Replay && c.replay.file.trim().is_empty() {
            return Err(
                self.invalid("controller.replay.file", "must name a velocity-command CSV for kind = \"replay\"")
            );
        }
        self.motion.validate("motion").map_err(|e| self.controller_error(e))?;

        let reserve = self.dataset.disk_reserve_gb;
        if !(reserve.is_finite() && reserve >= 0.0) {
            return Err(self.invalid("dataset.disk_reserve_gb", format!("must be finite and ≥ 0, got {reserve}")));
        }
        let w = &self.watchdog;
        if !(w.stuck_after_s > 0.0) {
            return Err(self.invalid("watchdog.stuck_after_s", format!("must be > 0 (inf: never), got {}", w.stuck_after_s)));
        }
        if !(w.min_progress_m.is_finite() && w.min_progress_m >= 0.0) {
            return Err(self.invalid("watchdog.min_progress_m", format!("must be finite and ≥ 0, got {}", w.min_progress_m)));
        }
        let s = &self.stop;
        let positive = |field: &str, v: Option<f64>| match v {
            Some(v) if !(v > 0.0 && v.is_finite()) => Err(self.invalid(field, format!("must be > 0, got {v}"))),
            _ => Ok(()),
        };
        // inf is the one non-finite time limit: none, asked for.
        positive("stop.duration_s", s.duration_s.filter(|d| *d != f64::INFINITY))?;
        positive("stop.distance_m", s.distance_m)?;
        positive("stop.laps", s.laps)?;
        if s.laps.is_some() && c.kind != ControllerKind::Route {
            return Err(self.invalid("stop.laps", "needs controller.kind = \"route\""));
        }
        let finite_controller =
            matches!(c.kind, ControllerKind::Route | ControllerKind::Replay) && s.when_controller_done;
        let time_limit = s.duration_s.filter(|d| d.is_finite());
        if time_limit.is_none() && s.distance_m.is_none() && s.laps.is_none() && !finite_controller {
            return Err(self.invalid("stop", "no stop condition: set stop.duration_s or stop.distance_m"));
        }

        let sm = &self.sampling;
        positive("sampling.every_m", sm.every_m)?;
        positive("sampling.every_s", sm.every_s)?;
        positive("sampling.every_turn_deg", sm.every_turn_deg)?;
        if sm.every_m.is_none() && sm.every_s.is_none() && sm.every_turn_deg.is_none() {
            return Err(self.invalid("sampling", "no sampling rule: set sampling.every_m, every_s or every_turn_deg"));
        }

        self.encoder.validate().map_err(|e| self.invalid_from(e.to_string()))?;
        self.drift.validate().map_err(|e| self.invalid_from(e.to_string()))?;
        self.physics.validate("physics").map_err(|e| self.invalid_from(e.to_string()))?;

        let mut names = std::collections::BTreeSet::new();
        for (i, sensor) in self.sensors.iter().enumerate() {
            let field = format!("sensors[{i}]");
            if sensor.preset.trim().is_empty() {
                return Err(self.invalid(format!("{field}.preset"), "must name a sensor preset"));
            }
            let name = self.sensor_name(i);
            if !names.insert(name.clone()) {
                return Err(self.invalid(format!("{field}.name"), format!("sensor name {name:?} is used twice")));
            }
        }
        for (i, k) in self.kidnaps.iter().enumerate() {
            let field = format!("kidnaps[{i}]");
            match (k.at_time_s, k.at_distance_m) {
                (Some(_), Some(_)) | (None, None) => {
                    return Err(self.invalid(field, "set exactly one of at_time_s and at_distance_m"));
                }
                (Some(t), None) if !(t >= 0.0 && t.is_finite()) => {
                    return Err(self.invalid(format!("{field}.at_time_s"), format!("must be ≥ 0, got {t}")));
                }
                (None, Some(d)) if !(d >= 0.0 && d.is_finite()) => {
                    return Err(self.invalid(format!("{field}.at_distance_m"), format!("must be ≥ 0, got {d}")));
                }
                _ => {}
            }
            match (&k.to, &k.by) {
                (Some(p), None) => p.validate(&format!("{field}.to")).map_err(|(f, m)| self.invalid(f, m))?,
                (None, Some(p)) => p.validate(&format!("{field}.by")).map_err(|(f, m)| self.invalid(f, m))?,
                _ => return Err(self.invalid(field, "set exactly one of to and by")),
            }
        }
        Ok(())
    }

    /// The dataset name of sensor `i` (its `name`, else its preset's).
    pub fn sensor_name(&self, i: usize) -> String {
        let s = &self.sensors[i];
        if s.name.trim().is_empty() {
            match s.preset.strip_suffix(".toml") {
                Some(file) => Path::new(file).file_name().map_or_else(|| s.preset.clone(), |n| n.to_string_lossy().into_owned()),
                None => s.preset.clone(),
            }
        } else {
            s.name.clone()
        }
    }

    fn controller_error(&self, e: crate::controllers::ControllerError) -> ScenarioError {
        match e {
            crate::controllers::ControllerError::Config { field, message } => self.invalid(field, message),
            other => self.invalid_from(other.to_string()),
        }
    }

    /// Wraps an error whose message already starts with `field: `.
    fn invalid_from(&self, message: String) -> ScenarioError {
        match message.split_once(": ") {
            Some((field, rest)) if !field.contains(' ') => self.invalid(field, rest),
            _ => self.invalid("scenario", message),
        }
    }
}

mod documented;
pub use documented::defaults_documented;
#[cfg(test)]
use documented::{doc_of, leaf_paths, DOCS};

#[cfg(test)]
mod tests;
