//! `report.md` of a run and its PNG plots: trajectories over the floor plan (RadarSLAM Fig. 5), the
//! experience graph, experiences coloured by template sharing (Fig. 7A), the sharing histogram (Fig. 7B),
//! example templates, and the similarity region around a pose (BatSLAM Fig. 6).

use super::plots::{self, Floor, Series};
use crate::evaluation::{self, Metrics, RunScores, SlamRun};
use crate::run_echoes::RunEchoes;
use anyhow::{Context, Result};
use echoslam_slam::frontend::FrontEnd;
use echoslam_slam::{Dataset, Pose2};
use echoslam_worlds::World;
use std::fmt::Write as _;
use std::path::Path;

fn xy(poses: &[Pose2]) -> Vec<[f64; 2]> {
    poses.iter().map(|p| [p.x_m, p.y_m]).collect()
}

/// Writes `report.md` and the plots into `out`.
///
/// `dataset` is the run's frames, their echoes perhaps let go; `echoes` gives them back for the
/// similarity figure.
pub fn write_run_report(
    out: &Path,
    name: &str,
    world: &World,
    dataset: &Dataset,
    echoes: &RunEchoes,
    runs: &[SlamRun],
    metrics: &Metrics,
) -> Result<()> {
    let floor = Floor { footprints: &world.floor_plan.footprints, bounds: world.floor_plan.bounds };
    let truth = evaluation::ground_truth(dataset)?;
    let truth_xy = xy(&truth.iter().map(|p| p.pose).collect::<Vec<_>>());
    let config = echoslam_slam::eval::TrajectoryEvalConfig::default();
    // Odometry and SLAM aligned onto ground truth, as they are scored.
    let aligned = |estimate: &[echoslam_slam::eval::StampedPose2]| -> Result<Vec<[f64; 2]>> {
        let evaluation = echoslam_slam::eval::evaluate_trajectory(estimate, &truth, &config)?;
        Ok(xy(&evaluation.aligned_estimate.iter().map(|p| p.pose).collect::<Vec<_>>()))
    };
    let odometry_xy = aligned(&evaluation::odometry_trajectory(dataset))?;

    let mut md = String::new();
    let _ = writeln!(md, "# echoslam run: {name}\n");
    let _ = writeln!(
        md,
        "World `{}`, {} frames, {:.1} m driven in {:.0} s. Errors are after rigid SE(2) alignment (Umeyama) of each \
         trajectory onto ground truth on time-matched poses. A SLAM run is scored on its final map (every frame \
         placed by its experience in the finished, relaxed experience map: RadarSLAM's Table I and Fig. 5 \
         convention); the online columns score the pose each frame reported when it was processed.\n",
        world.name, metrics.frames, metrics.distance_m, metrics.duration_s
    );
    md.push_str("## Trajectory errors (RadarSLAM Table I layout)\n\n");
    md.push_str("| trajectory | cumulative (m) | mean (m) | median (m) | max (m) | RMSE (m) | mean heading (°) | × odometry | Pearson r (x‖y) | online mean (m) | online × odometry |\n");
    md.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    let mut row = |label: &str, s: &RunScores| {
        let t = &s.trajectory;
        let _ = writeln!(
            md,
            "| {label} | {:.1} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2} | {} | {} | {} | {} |",
            t.cumulative_position_error_m,
            t.mean_position_error_m,
            t.median_position_error_m,
            t.max_position_error_m,
            t.rmse_position_error_m,
            t.mean_heading_error_rad.to_degrees(),
            s.error_ratio_to_odometry.map_or("—".into(), |r| format!("{r:.3}")),
            t.pearson_r_xy.map_or("—".into(), |r| format!("{r:.4}")),
            s.online_trajectory.as_ref().map_or("—".into(), |o| format!("{:.3}", o.mean_position_error_m)),
            s.online_error_ratio_to_odometry.map_or("—".into(), |r| format!("{r:.3}")),
        );
    };
    row("odometry", &metrics.odometry);
    for (run_name, scores) in &metrics.slam {
        row(run_name, scores);
    }
    md.push_str("\n## Place recognition, loop closures and templates\n\n");
    md.push_str("| run | templates | experiences | single-experience templates | precision | recall | closures accepted | correct | wrong | rejected | CPU ms / frame |\n");
    md.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (run_name, s) in &metrics.slam {
        let pr = s.place_recognition.as_ref();
        let lc = s.loop_closures.as_ref();
        let fmt = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.3}"));
        let _ = writeln!(
            md,
            "| {run_name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.templates,
            s.experiences,
            s.template_sharing.as_ref().and_then(|t| t.single_experience_share).map_or("—".into(), |v| format!("{:.0} %", 100.0 * v)),
            fmt(pr.and_then(|p| p.precision)),
            fmt(pr.and_then(|p| p.recall)),
            lc.map_or(0, |l| l.links),
            lc.map_or(0, |l| l.correct),
            lc.map_or(0, |l| l.incorrect),
            s.loop_closures_rejected,
            s.ms_per_frame.map_or("—".into(), |v| format!("{v:.2}")),
        );
    }
    md.push_str(
        "\nA recognition is true when the two ground-truth positions are within the stated radius (1 m); a loop \
         closure is correct within 0.6 m and 26°. Single-experience templates: share of used templates that \
         exactly one experience uses (RadarSLAM reports 80 %).\n\n## Plots\n\n",
    );

    let add = |md: &mut String, file: &str, caption: &str| {
        let _ = writeln!(md, "![{caption}]({file})\n\n*{caption}*\n");
    };
    let similarity = similarity_regions(runs, dataset, echoes, &truth_xy)?;
    for (run, similarity) in runs.iter().zip(similarity) {
        let slam_xy = aligned(&evaluation::map_trajectory(run))?;
        let file = format!("trajectories_{}.png", run.name);
        plots::trajectories(
            &out.join(&file),
            &format!("{}: ground truth, odometry, SLAM", run.name),
            &floor,
            &[
                Series { name: "ground truth", points: &truth_xy },
                Series { name: "odometry", points: &odometry_xy },
                Series { name: &run.name, points: &slam_xy },
            ],
        )?;
        add(&mut md, &file, &format!("{}: trajectories over the floor plan (aligned; SLAM: the final map), cf. RadarSLAM Fig. 5", run.name));

        let nodes = xy(&run.map.nodes.iter().map(|n| n.1).collect::<Vec<_>>());
        let edges: Vec<(usize, usize)> = run.map.edges.iter().map(|&(a, b)| (a.index(), b.index())).collect();
        let file = format!("experience_map_{}.png", run.name);
        plots::graph(&out.join(&file), &format!("{}: experience map (map frame)", run.name), &floor_for_map(&nodes), &nodes, &edges, None)?;
        add(&mut md, &file, &format!("{}: experience map graph in its own frame", run.name));

        // Experiences at their ground-truth place, coloured by how many experiences share the template.
        let gt_nodes: Vec<[f64; 2]> = node_ground_truth(run, &truth_xy);
        let sharing: Vec<f64> = run.map.nodes.iter().map(|n| run.sharing.get(n.2.index()).copied().unwrap_or(0) as f64).collect();
        let file = format!("template_sharing_map_{}.png", run.name);
        plots::graph(&out.join(&file), &format!("{}: experiences coloured by template sharing (blue 1 → red max)", run.name), &floor, &gt_nodes, &[], Some(&sharing))?;
        add(&mut md, &file, &format!("{}: experiences at their true place, coloured by template sharing (RadarSLAM Fig. 7A)", run.name));

        let histogram = sharing_histogram(&run.sharing);
        let labels: Vec<String> = (1..=histogram.len()).map(|k| k.to_string()).collect();
        let file = format!("template_sharing_hist_{}.png", run.name);
        plots::bars(&out.join(&file), &format!("{}: experiences per template", run.name), "experiences sharing a template", "templates", &labels, &histogram)?;
        add(&mut md, &file, &format!("{}: template sharing histogram (RadarSLAM Fig. 7B)", run.name));

        if !run.example_template.is_empty() {
            let (rows, cols) = run.template_shape;
            if rows * cols == run.example_template.len() {
                let file = format!("template_{}.png", run.name);
                plots::heatmap(&out.join(&file), &format!("{}: first template ({rows} × {cols})", run.name), rows, cols, &run.example_template)?;
                add(&mut md, &file, &format!("{}: an example template", run.name));
            }
        }

        if let Some(series) = similarity {
            let file = format!("similarity_{}.png", run.name);
            plots::lines(&out.join(&file), &format!("{}: template distance against displacement", run.name), "ground-truth displacement from the reference frame (m)", "template distance", &[Series { name: "distance", points: &series }], false)?;
            add(&mut md, &file, &format!("{}: similarity region around the middle frame (BatSLAM Fig. 6)", run.name));
        }
    }
    md.push_str("## Files\n\n`metrics.json` (keys in the README), `ground_truth.tum`, `odometry.tum`, `slam_<run>.tum` (TUM: `t x y z qx qy qz qw`), `map_<run>.json`, `events_<run>.jsonl`, `dataset/` (format in `slam/README.md`), `recording.rrd`.\n");
    crate::output::write_atomic(&out.join("report.md"), md.as_bytes())
}

/// Bounds around the experience-map nodes, with no footprints (the map frame is not the world frame).
fn floor_for_map(nodes: &[[f64; 2]]) -> Floor<'static> {
    let (mut b0, mut b1, mut b2, mut b3) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in nodes {
        b0 = b0.min(p[0]);
        b1 = b1.min(p[1]);
        b2 = b2.max(p[0]);
        b3 = b3.max(p[1]);
    }
    if nodes.is_empty() {
        (b0, b1, b2, b3) = (0.0, 0.0, 1.0, 1.0);
    }
    Floor { footprints: &[], bounds: [b0, b1, b2, b3] }
}

/// Ground-truth position of the frame at which each experience was created.
fn node_ground_truth(run: &SlamRun, truth_xy: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut first_frame = vec![None; run.map.nodes.len()];
    for (k, e) in run.estimates.iter().enumerate() {
        if let Some(slot) = first_frame.get_mut(e.experience_id.index()) {
            slot.get_or_insert(k);
        }
    }
    first_frame.iter().filter_map(|f| f.and_then(|k| truth_xy.get(k).copied())).collect()
}

/// Histogram of templates by the number of experiences using them (1, 2, ...), unused templates left out.
pub fn sharing_histogram(sharing: &[usize]) -> Vec<f64> {
    let max = sharing.iter().copied().max().unwrap_or(0);
    let mut h = vec![0.0; max.max(1)];
    for &n in sharing.iter().filter(|&&n| n > 0) {
        h[n - 1] += 1.0;
    }
    h
}

/// For each run, the template distance from the middle frame to every frame within 3 m, against their
/// ground-truth displacement (sorted by displacement); `None` where no frame has echoes. The frames are
/// read once for all runs, one at a time. Where only a sample of the echoes is at hand (`echoes`), the
/// reference is the sampled frame nearest the middle, and the region holds the sampled frames.
fn similarity_regions(runs: &[SlamRun], dataset: &Dataset, echoes: &RunEchoes, truth_xy: &[[f64; 2]]) -> Result<Vec<Option<Vec<[f64; 2]>>>> {
    let n = dataset.frames.len().min(truth_xy.len());
    let middle = n / 2;
    let reference = (0..=middle).find_map(|d| [middle + d, middle.wrapping_sub(d)].into_iter().find(|&k| k < n && echoes.has(dataset, k)));
    let Some(reference) = reference else {
        return Ok(vec![None; runs.len()]);
    };
    let centre = truth_xy[reference];
    let displacement = |k: usize| (truth_xy[k][0] - centre[0]).hypot(truth_xy[k][1] - centre[1]);
    let region: Vec<usize> = (0..n).filter(|&k| displacement(k) <= 3.0 && echoes.has(dataset, k)).collect();
    let mut frontends = runs.iter().map(|run| FrontEnd::new(&run.frontend, &dataset.header)).collect::<Result<Vec<_>, _>>()?;
    let reference_frame = echoes.frames(dataset, vec![reference]).next().context("the reference frame")??;
    let references = frontends.iter_mut().map(|f| f.template(&reference_frame)).collect::<Result<Vec<_>, _>>()?;
    let mut points: Vec<Vec<[f64; 2]>> = vec![Vec::with_capacity(region.len()); runs.len()];
    for (k, frame) in region.iter().zip(echoes.frames(dataset, region.clone())) {
        let frame = frame?;
        for ((frontend, reference), points) in frontends.iter_mut().zip(&references).zip(&mut points) {
            let t = frontend.template(&frame)?;
            let dist: f64 = t.values.iter().zip(&reference.values).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>().sqrt();
            points.push([displacement(*k), dist]);
        }
    }
    Ok(points
        .into_iter()
        .map(|mut p| {
            p.sort_by(|a, b| a[0].total_cmp(&b[0]));
            Some(p)
        })
        .collect())
}

