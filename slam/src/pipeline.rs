//! The SLAM pipeline: frame → front-end template → local view match → pose cell step → experience
//! map(s) → estimate. Online, one frame at a time; the same call on recorded data and on hardware.
//!
//! [`Slam::step`] runs the whole chain on a [`Frame`]; [`Slam::step_with_template`] starts from a
//! template computed elsewhere (tests, external front-ends). The state — views, pose cells, maps —
//! is saved and restored with [`Slam::save`] / [`Slam::load`] (versioned JSON, written atomically);
//! a restored pipeline continues exactly as the saved one would have.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::dataset::{DatasetHeader, Frame, Pose2};
use crate::error::SlamError;
use crate::experience_map::{ExperienceMap, ExperienceMapConfig, PoseCellGrid};
use crate::frontend::{FrontEnd, FrontEndConfig, Template};
use crate::ids::{ExperienceId, ViewId};
use crate::experience_map::loop_closure::{LoopClosureConfig, RejectionReason};
use crate::experience_map::multi_hypothesis::{ExperienceMaps, MapInput, MultiEmConfig};
use crate::pose_cells::{PoseCellConfig, PoseCellNetwork, ViewInput};
use crate::local_view::{LocalViewConfig, LocalViews};

/// Every parameter of the SLAM core, grouped by module.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlamConfig {
    /// Which front-end turns echoes into templates, and its parameters.
    pub frontend: FrontEndConfig,
    /// Local view matching.
    pub views: LocalViewConfig,
    /// The pose cell network.
    pub pose_cells: PoseCellConfig,
    /// The experience map.
    pub experience_map: ExperienceMapConfig,
    /// Multi-hypothesis experience maps (off: a single map).
    pub multi_em: MultiEmConfig,
    /// The loop closure safeguard.
    pub loop_closure: LoopClosureConfig,
}

impl SlamConfig {
    /// The defaults for `frontend`.
    pub fn for_frontend(frontend: FrontEndConfig) -> SlamConfig {
        SlamConfig { frontend, ..Default::default() }
    }

    /// The local view parameters with every unset value taken from the front-end (the Euclidean
    /// matcher's a_t).
    pub fn resolved_views(&self) -> LocalViewConfig {
        let mut views = self.views.clone();
        if let crate::local_view::MatcherConfig::Euclidean { adaptive_threshold: a @ None } = &mut views.matcher {
            *a = Some(self.frontend.default_adaptive_threshold());
        }
        views
    }

    /// Checks the parameters that do not depend on the dataset; errors name the field path, e.g.
    /// `pose_cells.dim_xy`. The local view parameters are checked when the matcher is built.
    pub fn validate(&self) -> Result<(), SlamError> {
        self.frontend.validate()?;
        self.pose_cells.validate("pose_cells")?;
        self.experience_map.validate("experience_map")?;
        self.multi_em.validate("multi_em")?;
        self.loop_closure.validate("loop_closure")?;
        Ok(())
    }
}

/// Something noteworthy that happened during a step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum SlamEvent {
    /// A new experience was created (in the reported map).
    NewExperience { experience: ExperienceId, view: ViewId },
    /// The robot travelled to an existing experience (in the reported map).
    Recognition { view: ViewId, experience: ExperienceId },
    /// Map `map` accepted a loop closure after `sequence_length` consistent recognitions: a link from
    /// `from_exp` to the old experience `to_exp`, asking the map for the correction `drift` (none where
    /// no path joined the two).
    LoopClosureAccepted {
        map: usize,
        from_exp: ExperienceId,
        to_exp: ExperienceId,
        sequence_length: usize,
        #[serde(default)]
        drift: Option<crate::experience_map::loop_closure::ClosureDrift>,
    },
    /// Map `map` dropped a candidate loop closure towards `to_exp` after `sequence_length`
    /// recognitions, for `reason`; `drift` is what a complete sequence asked of the map (for
    /// `BeyondDrift`).
    LoopClosureRejected {
        map: usize,
        from_exp: ExperienceId,
        to_exp: ExperienceId,
        sequence_length: usize,
        reason: RejectionReason,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        drift: Option<crate::experience_map::loop_closure::ClosureDrift>,
    },
    /// Map `map` undid its loop closure link from `from_exp` to `to_exp`: verified sequences that the
    /// drift bound rejected became consistent without it, `contradictions` times (0: a provisional
    /// closure nothing confirmed, undone by [`Slam::finish`]).
    LoopClosureUndone { map: usize, from_exp: ExperienceId, to_exp: ExperienceId, contradictions: usize },
    /// Multi-hypothesis maps: map `replaced` was rated worst often enough and became a copy of `by`.
    MapReplaced { replaced: usize, by: usize },
}

/// The result of one step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Index of the frame.
    pub frame_index: u64,
    /// Time of the frame, seconds.
    pub time_s: f64,
    /// Robot pose in the map frame (the odometry frame of the first frame, corrected by the map).
    pub pose: Pose2,
    /// The current experience (of the best ranked map).
    pub experience_id: ExperienceId,
    /// The local view (template) matched or created.
    pub view_id: ViewId,
    /// True when the template was new.
    pub new_view: bool,
    /// Distance of the template to its best stored match (the matcher's unit).
    pub view_distance: f64,
    /// What happened during the step.
    pub events: Vec<SlamEvent>,
}

/// The map at one moment, for plots and evaluation.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// (experience id, pose in the map frame, view id, creation time in s).
    pub nodes: Vec<(ExperienceId, Pose2, ViewId, f64)>,
    /// (from, to) of every link.
    pub edges: Vec<(ExperienceId, ExperienceId)>,
    /// (from, to) of the links that closed loops (a subset of `edges`).
    pub loop_closures: Vec<(ExperienceId, ExperienceId)>,
}

/// Version of the state file format written by [`Slam::save`].
pub const STATE_FORMAT_VERSION: u32 = 1;
const STATE_FORMAT_NAME: &str = "echoslam-slam-state";

/// The saved state, borrowed for writing.
#[derive(Serialize)]
struct StateOut<'a> {
    format: &'a str,
    version: u32,
    config: &'a SlamConfig,
    header: &'a Option<DatasetHeader>,
    views: &'a LocalViews,
    pose_cells: &'a PoseCellNetwork,
    maps: &'a ExperienceMaps,
    last_time_s: Option<f64>,
    recent_templates: &'a std::collections::VecDeque<Vec<f32>>,
}

/// The saved state, owned for reading.
#[derive(Deserialize)]
struct StateIn {
    format: String,
    version: u32,
    config: SlamConfig,
    header: Option<DatasetHeader>,
    views: LocalViews,
    pose_cells: PoseCellNetwork,
    maps: ExperienceMaps,
    last_time_s: Option<f64>,
    #[serde(default)]
    recent_templates: std::collections::VecDeque<Vec<f32>>,
}

/// Only the format name and version, read first so a foreign or newer file gets a clear message.
#[derive(Deserialize)]
struct StateTag {
    format: Option<String>,
    version: Option<u32>,
}

/// The SLAM pipeline (see the module documentation).
pub struct Slam {
    config: SlamConfig,
    header: Option<DatasetHeader>,
    frontend: Option<FrontEnd>,
    views: LocalViews,
    pose_cells: PoseCellNetwork,
    maps: ExperienceMaps,
    last_time_s: Option<f64>,
    /// The latest templates, newest last, that the next one is averaged with (`views.frames_averaged`).
    recent_templates: std::collections::VecDeque<Vec<f32>>,
}

impl std::fmt::Debug for Slam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slam")
            .field("front_end", &self.frontend.is_some())
            .field("views", &self.views.len())
            .field("experiences", &self.maps.best().len())
            .field("maps", &self.maps.hypotheses().len())
            .field("last_time_s", &self.last_time_s)
            .finish()
    }
}

impl Slam {
    /// A pipeline for a dataset: validates `config` and plans the front-end for `header`'s sensor.
    pub fn new(config: &SlamConfig, header: &DatasetHeader) -> Result<Slam, SlamError> {
        config.validate()?;
        let frontend = FrontEnd::new(&config.frontend, header)?;
        let mut slam = Self::build(config, Some(header.clone()))?;
        slam.frontend = Some(frontend);
        Ok(slam)
    }

    /// A pipeline without a front-end, driven by [`Slam::step_with_template`] alone (templates from
    /// elsewhere: tests, an external front-end). [`Slam::step`] then fails with a config error.
    pub fn for_templates(config: &SlamConfig) -> Result<Slam, SlamError> {
        config.validate()?;
        Self::build(config, None)
    }

    fn build(config: &SlamConfig, header: Option<DatasetHeader>) -> Result<Slam, SlamError> {
        let views = LocalViews::new(&config.resolved_views())?;
        let pose_cells = PoseCellNetwork::new(&config.pose_cells)?;
        let grid = PoseCellGrid { dim_xy: config.pose_cells.dim_xy, dim_theta: config.pose_cells.dim_theta };
        let maps = ExperienceMaps::new(&config.experience_map, &config.loop_closure, &config.multi_em, grid)?;
        Ok(Slam { config: config.clone(), header, frontend: None, views, pose_cells, maps, last_time_s: None, recent_templates: Default::default() })
    }

    /// The configuration.
    pub fn config(&self) -> &SlamConfig {
        &self.config
    }

    /// The dataset header the pipeline reads frames of (none for [`Slam::for_templates`]).
    pub fn header(&self) -> Option<&DatasetHeader> {
        self.header.as_ref()
    }

    /// The local view cells.
    pub fn views(&self) -> &LocalViews {
        &self.views
    }

    /// The pose cell network.
    pub fn pose_cells(&self) -> &PoseCellNetwork {
        &self.pose_cells
    }

    /// The experience map hypotheses (one when multi-EM is off).
    pub fn experience_maps(&self) -> &ExperienceMaps {
        &self.maps
    }

    /// The map whose estimate is reported (the best ranked one).
    pub fn experience_map(&self) -> &ExperienceMap {
        self.maps.best()
    }

    /// One frame through the whole pipeline.
    pub fn step(&mut self, frame: &Frame) -> Result<Estimate, SlamError> {
        self.check_frame(frame)?;
        let frontend = self.frontend.as_mut().ok_or_else(|| SlamError::Config {
            field: "frontend".into(),
            message: "this pipeline has no front-end (built with Slam::for_templates); use step_with_template".into(),
        })?;
        let template = frontend.template(frame)?;
        self.step_with_template(frame, &template)
    }

    /// `template` averaged with the latest ones (`views.frames_averaged`; None when that is 1). The
    /// latest are kept by [`Self::remember`] once the views have taken the frame.
    fn averaged(&self, frame: &Frame, template: &Template) -> Result<Option<Template>, SlamError> {
        let count = self.config.views.frames_averaged;
        if count <= 1 {
            return Ok(None);
        }
        if let Some(previous) = self.recent_templates.back().filter(|p| p.len() != template.values.len()) {
            return Err(SlamError::BadFrame {
                index: frame.index,
                message: format!("template of {} values after templates of {}", template.values.len(), previous.len()),
            });
        }
        let earlier = self.recent_templates.len().min(count - 1);
        let mut sum = vec![0.0f64; template.values.len()];
        let latest = self.recent_templates.iter().skip(self.recent_templates.len() - earlier);
        for values in latest.chain(std::iter::once(&template.values)) {
            for (s, &v) in sum.iter_mut().zip(values) {
                *s += v as f64;
            }
        }
        let n = (earlier + 1) as f64;
        Ok(Some(Template { values: sum.into_iter().map(|s| (s / n) as f32).collect() }))
    }

    /// Keeps `template` among the latest (the `views.frames_averaged` − 1 newest are needed).
    fn remember(&mut self, template: &Template) {
        let keep = self.config.views.frames_averaged.saturating_sub(1);
        if keep == 0 {
            return;
        }
        self.recent_templates.push_back(template.values.clone());
        while self.recent_templates.len() > keep {
            self.recent_templates.pop_front();
        }
    }

    /// One frame from a ready template: the frame supplies index, time and odometry (its echoes are
    /// not read).
    pub fn step_with_template(&mut self, frame: &Frame, template: &Template) -> Result<Estimate, SlamError> {
        self.check_frame(frame)?;
        if let Some(i) = template.values.iter().position(|v| !v.is_finite()) {
            return Err(SlamError::BadFrame {
                index: frame.index,
                message: format!("template value {i} is not finite ({})", template.values[i]),
            });
        }
        // Where the map puts the robot now (before this frame's map step): stored with new views and
        // used by the Takeuchi matcher's check that the candidates' stored positions are not spread out.
        let odometry = frame.odometry;
        let hint = self.maps.best().pose().moved_by(&odometry);
        let averaged = self.averaged(frame, template)?;
        let view = self.views.observe(averaged.as_ref().unwrap_or(template), Some([hint.x_m, hint.y_m]))?;
        self.remember(template);
        let view_count = self.views.len();
        if view.view_id.index() >= view_count {
            return Err(SlamError::BadFrame {
                index: frame.index,
                message: format!("view matcher returned id {} of {view_count} views", view.view_id),
            });
        }
        let packet = self
            .pose_cells
            .step(
                odometry.dx_m,
                odometry.dy_m,
                odometry.dyaw_rad,
                Some(ViewInput { view_id: view.view_id, is_new: view.is_new, view_count }),
            )
            .map_err(|e| SlamError::BadFrame { index: frame.index, message: e.to_string() })?;
        let mut events = Vec::new();
        let input = MapInput {
            view_id: view.view_id,
            packet,
            odometry: [odometry.dx_m, odometry.dy_m, odometry.dyaw_rad],
            time_s: frame.time_s,
        };
        self.maps.step(&input, &mut events);
        self.last_time_s = Some(frame.time_s);
        let map = self.maps.best();
        Ok(Estimate {
            frame_index: frame.index,
            time_s: frame.time_s,
            pose: map.pose(),
            experience_id: map.current().expect("a map has a current experience after its first step"),
            view_id: view.view_id,
            new_view: view.is_new,
            view_distance: view.distance,
            events,
        })
    }

    /// Ends the run: undoes the loop closures that were provisional and that no later closure confirmed
    /// (see [`LoopClosureConfig::confirm_unbounded_closures`](crate::experience_map::loop_closure::LoopClosureConfig)),
    /// so that [`map`](Self::map) and [`map_trajectory`](Self::map_trajectory) give the finished map.
    /// Returns the undone closures as events. Stepping on afterwards continues without them.
    pub fn finish(&mut self) -> Vec<SlamEvent> {
        let mut events = Vec::new();
        self.maps.finish(&mut events);
        events
    }

    /// Refuses frames with non-finite odometry or time, or time running backwards.
    fn check_frame(&self, frame: &Frame) -> Result<(), SlamError> {
        let bad = |message: String| Err(SlamError::BadFrame { index: frame.index, message });
        let o = frame.odometry;
        for (name, v) in [("odometry.dx_m", o.dx_m), ("odometry.dy_m", o.dy_m), ("odometry.dyaw_rad", o.dyaw_rad)] {
            if !v.is_finite() {
                return bad(format!("{name} is not finite ({v})"));
            }
        }
        if !frame.time_s.is_finite() {
            return bad(format!("time_s is not finite ({})", frame.time_s));
        }
        if let Some(last) = self.last_time_s {
            if frame.time_s < last {
                return bad(format!("time_s {} s is before the previous frame's {last} s", frame.time_s));
            }
        }
        Ok(())
    }

    /// The reported map: every experience with its pose, view and creation time, and every link.
    pub fn map(&self) -> MapSnapshot {
        let map = self.maps.best();
        MapSnapshot {
            nodes: map
                .experiences()
                .iter()
                .enumerate()
                .map(|(id, e)| (ExperienceId::new(id), e.pose, e.view_id, e.time_s))
                .collect(),
            edges: map.links().iter().filter(|l| l.active).map(|l| (l.from, l.to)).collect(),
            loop_closures: map.links().iter().filter(|l| l.active && l.loop_closure).map(|l| (l.from, l.to)).collect(),
        }
    }

    /// Every frame stepped so far as the reported map places it now (its experience's relaxed pose ⊕
    /// the odometry since), map frame: the trajectory of the finished map, which RadarSLAM evaluates
    /// (Fig. 5, Table I), next to the online [`Estimate::pose`] of each step.
    pub fn map_trajectory(&self) -> Vec<Pose2> {
        self.maps.best().frame_poses()
    }

    /// Number of experiences of every view template, index = view id (RadarSLAM Fig. 7B: how many
    /// places share one template; 0 for a template no experience kept).
    pub fn template_sharing(&self) -> Vec<usize> {
        let mut sharing = self.maps.best().experiences_per_view();
        sharing.resize(self.views.len(), 0);
        sharing
    }

    /// Dimensions (x, y, θ) of the pose cell network and the activity of every cell, index
    /// `(θ · dim_y + y) · dim_x + x`, for visualisation.
    pub fn pose_cell_activity(&self) -> ([usize; 3], &[f32]) {
        (self.pose_cells.dims(), self.pose_cells.activity())
    }

    /// Writes the whole state to `path` as versioned JSON, atomically (temporary file + rename).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SlamError> {
        let path = path.as_ref();
        let state_error = |message: String| SlamError::State { path: path.display().to_string(), message };
        let state = StateOut {
            format: STATE_FORMAT_NAME,
            version: STATE_FORMAT_VERSION,
            config: &self.config,
            header: &self.header,
            views: &self.views,
            pose_cells: &self.pose_cells,
            maps: &self.maps,
            last_time_s: self.last_time_s,
            recent_templates: &self.recent_templates,
        };
        let text = serde_json::to_string(&state).map_err(|e| state_error(format!("cannot serialise: {e}")))?;
        let file_name = path.file_name().ok_or_else(|| state_error("not a file path".into()))?;
        let tmp = path.with_file_name(format!(".{}.tmp-{}", file_name.to_string_lossy(), std::process::id()));
        let write = || -> std::io::Result<()> {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)
        };
        write().map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            state_error(format!("cannot write: {e}"))
        })
    }

    /// Restores a pipeline saved by [`Slam::save`]. A missing, corrupt, foreign or other-version file
    /// is a [`SlamError::State`] naming the path.
    pub fn load(path: impl AsRef<Path>) -> Result<Slam, SlamError> {
        let path = path.as_ref();
        let state_error = |message: String| SlamError::State { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| state_error(format!("cannot read: {e}")))?;
        let tag: StateTag =
            serde_json::from_str(&text).map_err(|e| state_error(format!("not a SLAM state file: {e}")))?;
        if tag.format.as_deref() != Some(STATE_FORMAT_NAME) {
            return Err(state_error(format!("not a SLAM state file (format {:?})", tag.format)));
        }
        if tag.version != Some(STATE_FORMAT_VERSION) {
            return Err(state_error(format!(
                "state format version {:?}, this build reads version {STATE_FORMAT_VERSION}",
                tag.version
            )));
        }
        let state: StateIn = serde_json::from_str(&text).map_err(|e| state_error(format!("corrupt state: {e}")))?;
        debug_assert_eq!(state.format, STATE_FORMAT_NAME);
        debug_assert_eq!(state.version, STATE_FORMAT_VERSION);
        state.config.validate().map_err(|e| state_error(format!("invalid saved config: {e}")))?;
        state.pose_cells.check_state(&state.config.pose_cells).map_err(|m| state_error(format!("pose_cells: {m}")))?;
        state.maps.check_state(state.views.len()).map_err(|m| state_error(format!("maps: {m}")))?;
        let frontend = match &state.header {
            Some(header) => Some(
                FrontEnd::new(&state.config.frontend, header)
                    .map_err(|e| state_error(format!("cannot rebuild the front-end: {e}")))?,
            ),
            None => None,
        };
        Ok(Slam {
            config: state.config,
            header: state.header,
            frontend,
            views: state.views,
            pose_cells: state.pose_cells,
            maps: state.maps,
            last_time_s: state.last_time_s,
            recent_templates: state.recent_templates,
        })
    }
}

#[cfg(test)]
mod tests;
