//! Running the SLAM core over a dataset and scoring it, and odometry, against ground truth: the numbers
//! behind `metrics.json` and the report (RadarSLAM Table I, BatSLAM Pearson r, RadarSLAM Fig. 7 template
//! sharing, place-recognition precision / recall, loop-closure correctness).

use anyhow::{bail, Context, Result};
use echoslam_slam::eval::{
    self, LoopLink, LoopLinkEvalConfig, LoopLinkStats, PlaceRecognitionConfig, PlaceRecognitionStats,
    StampedPose2, TemplateSharing, TrajectoryErrors, TrajectoryEvalConfig,
};
use echoslam_slam::frontend::{FrontEnd, Template};
use echoslam_slam::pipeline::{Estimate, MapSnapshot, Slam, SlamConfig, SlamEvent};
use echoslam_slam::{Dataset, DatasetHeader, ExperienceId, Frame, Pose2, ViewId};
use serde::Serialize;
use std::ops::Deref;
use std::time::Instant;

/// Everything one SLAM run over a dataset produced.
pub struct SlamRun {
    /// Name of the run (the front-end configuration), used in file names and tables.
    pub name: String,
    pub estimates: Vec<Estimate>,
    /// Every frame's pose in the final map (its experience's relaxed pose ⊕ odometry since), in frame
    /// order: the trajectory RadarSLAM's Table I scores.
    pub map_poses: Vec<Pose2>,
    pub map: MapSnapshot,
    /// Experiences per template (index = view id).
    pub sharing: Vec<usize>,
    /// Number of local view templates stored.
    pub templates: usize,
    /// Template image shape (rows, cols) and the first frame's template, for the report.
    pub template_shape: (usize, usize),
    pub example_template: Vec<f32>,
    /// CPU time of the SLAM steps per frame (the run's own thread), milliseconds.
    pub ms_per_frame: f64,
    /// The front-end the run used (for similarity plots).
    pub frontend: echoslam_slam::frontend::FrontEndConfig,
    /// Pose-cell activity, current template and experience graph sampled during the run (recording).
    #[cfg_attr(not(feature = "rerun"), allow(dead_code))]
    pub timeline: Vec<crate::timeline::TimelineSample>,
}

/// Runs `config` over every frame of `dataset`, calling `progress(frames done)` as it goes.
pub fn run_slam(name: &str, config: &SlamConfig, dataset: &Dataset, progress: &mut dyn FnMut(usize)) -> Result<SlamRun> {
    run_slam_with(name, config, dataset, None, progress)
}

/// Every frame's template under one front-end, with what making them cost.
pub struct FrameTemplates {
    frontend: echoslam_slam::frontend::FrontEndConfig,
    templates: Vec<Template>,
    /// CPU time of the front-end per frame, milliseconds.
    ms_per_frame: f64,
}

/// The front-end's template of every frame of `dataset` under `config`, in frame order: what [`run_slam`]
/// computes on its way. Runs that share a front-end on one dataset, or on datasets that differ only in
/// odometry (a drift sweep's), read them through [`run_slam_on_templates`] instead of each computing them.
pub fn frame_templates(name: &str, config: &SlamConfig, dataset: &Dataset) -> Result<FrameTemplates> {
    templates_over(name, config, &dataset.header, dataset.frames.iter().map(Ok), None)
}

/// [`frame_templates`] over the frames of the dataset `reader` opens, read as they are needed: memory
/// holds the templates, not the echoes. With `motion`, every frame's motion ([`Frame::motion`]) is
/// gathered on the way, so scoring needs no second pass over the dataset.
pub fn frame_templates_read(
    name: &str,
    config: &SlamConfig,
    reader: &echoslam_slam::DatasetReader,
    motion: Option<&mut Vec<Frame>>,
) -> Result<FrameTemplates> {
    templates_over(name, config, reader.header(), reader.frames().map(|f| f.context("reading the dataset")), motion)
}

/// The templates of `frames` in order; `ms_per_frame` is the front-end's CPU alone (reading excluded).
fn templates_over<F: std::borrow::Borrow<Frame>>(
    name: &str,
    config: &SlamConfig,
    header: &DatasetHeader,
    frames: impl Iterator<Item = Result<F>>,
    mut motion: Option<&mut Vec<Frame>>,
) -> Result<FrameTemplates> {
    let context = || format!("SLAM run '{name}'");
    let mut frontend = FrontEnd::new(&config.frontend, header).with_context(context)?;
    let (mut templates, mut cpu_s) = (Vec::new(), 0.0);
    for frame in frames {
        let frame = frame.with_context(context)?;
        let frame = frame.borrow();
        if let Some(motion) = motion.as_deref_mut() {
            motion.push(frame.motion());
        }
        let start = ThreadClock::now();
        templates.push(frontend.template(frame).with_context(context)?);
        cpu_s += start.elapsed_s();
    }
    let ms_per_frame = 1e3 * cpu_s / templates.len().max(1) as f64;
    Ok(FrameTemplates { frontend: config.frontend.clone(), templates, ms_per_frame })
}

/// [`run_slam`] with the templates given (from [`frame_templates`] with the same front-end, on a dataset
/// with the same echoes): the same run, bit for bit, without computing them again. `ms_per_frame` still
/// counts the front-end, as measured when the templates were made.
pub fn run_slam_on_templates(
    name: &str,
    config: &SlamConfig,
    dataset: &Dataset,
    templates: &FrameTemplates,
    progress: &mut dyn FnMut(usize),
) -> Result<SlamRun> {
    if templates.templates.len() != dataset.frames.len() {
        bail!("SLAM run '{name}': {} templates for {} frames", templates.templates.len(), dataset.frames.len());
    }
    if templates.frontend != config.frontend {
        bail!("SLAM run '{name}': the templates were made by another front-end");
    }
    let mut run = run_slam_with(name, config, dataset, Some(&templates.templates), progress)?;
    run.ms_per_frame += templates.ms_per_frame;
    Ok(run)
}

fn run_slam_with(
    name: &str,
    config: &SlamConfig,
    dataset: &Dataset,
    templates: Option<&[Template]>,
    progress: &mut dyn FnMut(usize),
) -> Result<SlamRun> {
    let timeline = crate::timeline::TimelineRecorder::new(dataset.frames.len());
    run_slam_over(name, config, &dataset.header, dataset.frames.iter(), timeline, templates, progress)
}

/// [`run_slam`] on frames as they arrive (the simulation still running): `frames` yields each frame in
/// order and ends after the last. The same run, bit for bit; only the recording's state samples, taken at
/// rates that adapt to the length, differ.
pub fn run_slam_streamed<F: Deref<Target = Frame>>(
    name: &str,
    config: &SlamConfig,
    header: &DatasetHeader,
    frames: impl Iterator<Item = F>,
    progress: &mut dyn FnMut(usize),
) -> Result<SlamRun> {
    let timeline = crate::timeline::TimelineRecorder::streaming();
    run_slam_over(name, config, header, frames, timeline, None, progress)
}

/// The SLAM run over `frames`, in order, with their templates where given.
fn run_slam_over<F: Deref<Target = Frame>>(
    name: &str,
    config: &SlamConfig,
    header: &DatasetHeader,
    frames: impl Iterator<Item = F>,
    mut timeline: crate::timeline::TimelineRecorder,
    templates: Option<&[Template]>,
    progress: &mut dyn FnMut(usize),
) -> Result<SlamRun> {
    let context = || format!("SLAM run '{name}'");
    let mut slam = Slam::new(config, header).with_context(context)?;
    let mut estimates: Vec<Estimate> = Vec::with_capacity(templates.map_or(0, <[Template]>::len));
    let start = ThreadClock::now();
    for (k, frame) in frames.enumerate() {
        let estimate = match templates {
            Some(t) => {
                let template = t.get(k).with_context(|| format!("SLAM run '{name}': no template for frame {k}"))?;
                slam.step_with_template(&frame, template)
            }
            None => slam.step(&frame),
        };
        let estimate = estimate.with_context(context)?;
        timeline.observe(k, &slam, &estimate);
        estimates.push(estimate);
        if k % 16 == 0 {
            progress(k + 1);
        }
    }
    if let Some(last) = estimates.last_mut() {
        last.events.extend(slam.finish());
    }
    progress(estimates.len());
    let elapsed_s = start.elapsed_s();
    let timeline = match estimates.last() {
        Some(last) => timeline.finish_at(estimates.len() - 1, &slam, last),
        None => timeline.finish(),
    };
    let templates = slam.views().len();
    let example_template = if templates > 0 { slam.views().template(ViewId(0)).to_vec() } else { Vec::new() };
    Ok(SlamRun {
        name: name.to_string(),
        template_shape: template_shape(config, header, example_template.len()),
        example_template,
        map: slam.map(),
        map_poses: slam.map_trajectory(),
        sharing: slam.template_sharing(),
        templates,
        ms_per_frame: 1e3 * elapsed_s / estimates.len().max(1) as f64,
        estimates,
        frontend: config.frontend.clone(),
        timeline,
    })
}

/// CPU time of the calling thread (wall time where there is no per-thread clock): runs that share the
/// cores report their own cost, not the time they waited for a core.
struct ThreadClock {
    start_s: f64,
    wall: Instant,
}

impl ThreadClock {
    fn now() -> Self {
        Self { start_s: thread_cpu_s().unwrap_or(0.0), wall: Instant::now() }
    }

    fn elapsed_s(&self) -> f64 {
        match thread_cpu_s() {
            Some(now_s) => now_s - self.start_s,
            None => self.wall.elapsed().as_secs_f64(),
        }
    }
}

#[cfg(unix)]
fn thread_cpu_s() -> Option<f64> {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) } == 0;
    ok.then(|| t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64)
}

#[cfg(not(unix))]
fn thread_cpu_s() -> Option<f64> {
    None
}

fn template_shape(config: &SlamConfig, header: &DatasetHeader, len: usize) -> (usize, usize) {
    match echoslam_slam::frontend::FrontEnd::new(&config.frontend, header) {
        Ok(frontend) => frontend.template_shape(),
        Err(_) => (1, len),
    }
}

/// Scores of one trajectory (odometry or a SLAM run).
#[derive(Clone, Debug, Serialize)]
pub struct RunScores {
    /// Position and heading errors after rigid SE(2) alignment (Umeyama) on time-matched poses. For a
    /// SLAM run: of the final map's trajectory (every frame placed by its experience in the finished,
    /// relaxed map), RadarSLAM's Table I convention; odometry: dead reckoning.
    pub trajectory: TrajectoryErrors,
    /// Mean position error of `trajectory` divided by odometry's (below 1/3 = three times better).
    pub error_ratio_to_odometry: Option<f64>,
    /// SLAM runs: the same errors of the online estimate (each frame's pose as the SLAM reported it at
    /// that frame, before later loop closures corrected the map); none for odometry.
    pub online_trajectory: Option<TrajectoryErrors>,
    /// Mean position error of `online_trajectory` divided by odometry's.
    pub online_error_ratio_to_odometry: Option<f64>,
    /// Place recognition: a recognition is true when the two ground-truth positions are within the radius.
    pub place_recognition: Option<PlaceRecognitionStats>,
    /// Accepted loop closures checked against ground truth (correct within 0.6 m and 26°).
    pub loop_closures: Option<LoopLinkStats>,
    /// Loop closures the safeguard rejected.
    pub loop_closures_rejected: usize,
    /// The same, by reason (`OutOfOrder`, `OdometryMismatch`, `Interrupted`, `HeadingMismatch`,
    /// `Declined`, `BeyondDrift`).
    pub loop_closures_rejected_by_reason: std::collections::BTreeMap<String, usize>,
    /// Multi-hypothesis map replacements.
    pub map_replacements: usize,
    pub experiences: usize,
    pub templates: usize,
    /// Template sharing statistics (RadarSLAM Fig. 7B).
    pub template_sharing: Option<TemplateSharing>,
    /// SLAM cost per frame, CPU milliseconds (front-end + matching + pose cells + map).
    pub ms_per_frame: Option<f64>,
}

/// All scores of one dataset.
#[derive(Clone, Debug, Serialize)]
pub struct Metrics {
    pub frames: usize,
    /// Ground-truth path length, metres.
    pub distance_m: f64,
    pub duration_s: f64,
    pub odometry: RunScores,
    /// One entry per SLAM run, in run order: (name, scores); in JSON an object per run, its `name`
    /// beside the scores.
    #[serde(serialize_with = "named_runs")]
    pub slam: Vec<(String, RunScores)>,
}

/// `[{"name": ..., "trajectory": ..., ...}, ...]` for (name, scores) pairs.
fn named_runs<S: serde::Serializer>(runs: &[(String, RunScores)], serializer: S) -> Result<S::Ok, S::Error> {
    use serde::ser::{Error, SerializeSeq};
    let mut seq = serializer.serialize_seq(Some(runs.len()))?;
    for (name, scores) in runs {
        let mut object = match serde_json::to_value(scores).map_err(S::Error::custom)? {
            serde_json::Value::Object(map) => map,
            _ => return Err(S::Error::custom("run scores serialise to an object")),
        };
        object.insert("name".to_string(), serde_json::Value::String(name.clone()));
        seq.serialize_element(&object)?;
    }
    seq.end()
}

/// Ground truth of every frame; an error names the first frame without one.
pub fn ground_truth(dataset: &Dataset) -> Result<Vec<StampedPose2>> {
    dataset
        .frames
        .iter()
        .map(|f| match f.ground_truth {
            Some(pose) => Ok(StampedPose2 { time_s: f.time_s, pose }),
            None => bail!("frame {} has no ground-truth pose: evaluation needs one in every frame", f.index),
        })
        .collect()
}

/// Odometry dead reckoning from the origin, one pose per frame.
pub fn odometry_trajectory(dataset: &Dataset) -> Vec<StampedPose2> {
    eval::dead_reckoning(&dataset.frames, Pose2::default())
}

/// A SLAM run's online trajectory: each frame's pose as estimated at that frame.
pub fn slam_trajectory(run: &SlamRun) -> Vec<StampedPose2> {
    run.estimates.iter().map(|e| StampedPose2 { time_s: e.time_s, pose: e.pose }).collect()
}

/// A SLAM run's trajectory in its final map: each frame placed by its experience in the finished map.
pub fn map_trajectory(run: &SlamRun) -> Vec<StampedPose2> {
    run.estimates.iter().zip(&run.map_poses).map(|(e, &pose)| StampedPose2 { time_s: e.time_s, pose }).collect()
}

fn trajectory_scores(estimate: &[StampedPose2], truth: &[StampedPose2]) -> Result<TrajectoryErrors> {
    Ok(eval::evaluate_trajectory(estimate, truth, &TrajectoryEvalConfig::default())?.errors)
}

/// Scores odometry and every SLAM run against the dataset's ground truth.
pub fn evaluate(dataset: &Dataset, runs: &[SlamRun]) -> Result<Metrics> {
    let truth = ground_truth(dataset)?;
    if truth.len() < 2 {
        bail!("the dataset has {} frames: evaluation needs at least 2", truth.len());
    }
    let truth_poses: Vec<Pose2> = truth.iter().map(|p| p.pose).collect();
    let times: Vec<f64> = truth.iter().map(|p| p.time_s).collect();
    let odometry_errors = trajectory_scores(&odometry_trajectory(dataset), &truth)?;
    let odometry_mean = odometry_errors.mean_position_error_m;
    let odometry = RunScores {
        trajectory: odometry_errors,
        error_ratio_to_odometry: Some(1.0),
        online_trajectory: None,
        online_error_ratio_to_odometry: None,
        place_recognition: None,
        loop_closures: None,
        loop_closures_rejected: 0,
        loop_closures_rejected_by_reason: Default::default(),
        map_replacements: 0,
        experiences: 0,
        templates: 0,
        template_sharing: None,
        ms_per_frame: None,
    };
    let mut slam = Vec::new();
    for run in runs {
        if run.map_poses.len() != run.estimates.len() {
            bail!("SLAM run '{}': {} map poses for {} estimates", run.name, run.map_poses.len(), run.estimates.len());
        }
        let ratio_of = |e: &TrajectoryErrors| (odometry_mean > 0.0).then(|| e.mean_position_error_m / odometry_mean);
        let errors = trajectory_scores(&map_trajectory(run), &truth)?;
        let ratio = ratio_of(&errors);
        let online = trajectory_scores(&slam_trajectory(run), &truth)?;
        let online_ratio = ratio_of(&online);
        let recognitions = recognitions(run);
        let place = eval::place_recognition(&recognitions, &truth_poses, &times, &PlaceRecognitionConfig::default())?;
        let (links, rejected_by_reason, replaced) = loop_links(run);
        let loops = eval::loop_link_correctness(&links, &truth_poses, &LoopLinkEvalConfig::default())?;
        let experience_views: Vec<ViewId> = run.map.nodes.iter().map(|n| n.2).collect();
        let sharing = eval::template_sharing(&experience_views, run.templates)?;
        slam.push((
            run.name.clone(),
            RunScores {
                trajectory: errors,
                error_ratio_to_odometry: ratio,
                online_trajectory: Some(online),
                online_error_ratio_to_odometry: online_ratio,
                place_recognition: Some(place),
                loop_closures: Some(loops),
                loop_closures_rejected: rejected_by_reason.values().sum(),
                loop_closures_rejected_by_reason: rejected_by_reason,
                map_replacements: replaced,
                experiences: run.map.nodes.len(),
                templates: run.templates,
                template_sharing: Some(sharing),
                ms_per_frame: Some(run.ms_per_frame),
            },
        ));
    }
    Ok(Metrics {
        frames: dataset.frames.len(),
        distance_m: eval::path_length_m(&truth_poses),
        duration_s: times[times.len() - 1] - times[0],
        odometry,
        slam,
    })
}

/// Per frame, the earlier frame whose template it recognised (the frame that created that template).
pub fn recognitions(run: &SlamRun) -> Vec<Option<usize>> {
    let mut first_frame_of_view: Vec<usize> = Vec::new();
    run.estimates
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let view = e.view_id.index();
            if view >= first_frame_of_view.len() {
                first_frame_of_view.resize(view + 1, usize::MAX);
            }
            if first_frame_of_view[view] == usize::MAX {
                first_frame_of_view[view] = k;
            }
            let first = first_frame_of_view[view];
            (!e.new_view && first < k).then_some(first)
        })
        .collect()
}

/// The loop closures left in the final map (accepted and not undone) as frame-to-frame links (current
/// frame → the frame that created the old experience; the claim is "same place"), the rejected
/// candidates counted by reason, and the number of map replacements.
fn loop_links(run: &SlamRun) -> (Vec<LoopLink>, std::collections::BTreeMap<String, usize>, usize) {
    let mut frame_of_experience: std::collections::HashMap<(usize, ExperienceId), usize> = Default::default();
    let (mut links, mut rejected, mut replaced) = (Vec::new(), std::collections::BTreeMap::new(), 0);
    // The experiences each link joins, to drop the links undone later.
    let mut joins: Vec<(ExperienceId, ExperienceId)> = Vec::new();
    for (k, e) in run.estimates.iter().enumerate() {
        frame_of_experience.entry((0, e.experience_id)).or_insert(k);
        for event in &e.events {
            match *event {
                SlamEvent::LoopClosureAccepted { from_exp, to_exp, .. } => {
                    if let Some(&to_frame) = frame_of_experience.get(&(0, to_exp)) {
                        links.push(LoopLink { from_frame: k, to_frame, relative: Pose2::default() });
                        joins.push((from_exp, to_exp));
                    }
                }
                SlamEvent::LoopClosureUndone { from_exp, to_exp, .. } => {
                    if let Some(i) = joins.iter().rposition(|&j| j == (from_exp, to_exp)) {
                        links.remove(i);
                        joins.remove(i);
                    }
                }
                SlamEvent::LoopClosureRejected { reason, .. } => *rejected.entry(format!("{reason:?}")).or_insert(0) += 1,
                SlamEvent::MapReplaced { .. } => replaced += 1,
                _ => {}
            }
        }
    }
    (links, rejected, replaced)
}

#[cfg(test)]
mod tests {
    use super::*;
    use echoslam_slam::pipeline::Estimate;

    fn estimate(k: usize, view: usize, new_view: bool, experience: usize, events: Vec<SlamEvent>) -> Estimate {
        Estimate {
            frame_index: k as u64,
            time_s: k as f64,
            pose: Pose2::default(),
            experience_id: ExperienceId(experience),
            view_id: ViewId(view),
            new_view,
            view_distance: 0.0,
            events,
        }
    }

    fn run(estimates: Vec<Estimate>) -> SlamRun {
        SlamRun {
            name: "t".into(),
            map_poses: vec![Pose2::default(); estimates.len()],
            estimates,
            map: MapSnapshot::default(),
            sharing: vec![],
            templates: 0,
            template_shape: (0, 0),
            example_template: vec![],
            ms_per_frame: 0.0,
            frontend: Default::default(),
            timeline: vec![],
        }
    }

    #[test]
    fn recognitions_point_at_the_frame_that_created_the_view() {
        let r = run(vec![estimate(0, 0, true, 0, vec![]), estimate(1, 1, true, 1, vec![]), estimate(2, 0, false, 0, vec![]), estimate(3, 1, false, 1, vec![])]);
        assert_eq!(recognitions(&r), vec![None, None, Some(0), Some(1)]);
    }

    #[test]
    fn accepted_closures_link_the_current_frame_to_the_old_experience_frame() {
        let closure = SlamEvent::LoopClosureAccepted { map: 0, from_exp: ExperienceId(2), to_exp: ExperienceId(0), sequence_length: 5, drift: None };
        let rejected = SlamEvent::LoopClosureRejected {
            map: 0,
            from_exp: ExperienceId(2),
            to_exp: ExperienceId(1),
            sequence_length: 2,
            reason: echoslam_slam::experience_map::loop_closure::RejectionReason::Interrupted,
            drift: None,
        };
        let r = run(vec![estimate(0, 0, true, 0, vec![]), estimate(1, 1, true, 1, vec![]), estimate(2, 0, false, 2, vec![closure, rejected])]);
        let (links, rejected_by_reason, replaced) = loop_links(&r);
        let rejected: usize = rejected_by_reason.values().sum();
        assert_eq!(links.len(), 1);
        assert_eq!((links[0].from_frame, links[0].to_frame), (2, 0));
        assert_eq!((rejected, replaced), (1, 0));
        assert_eq!(rejected_by_reason.get("Interrupted"), Some(&1));
    }
}
