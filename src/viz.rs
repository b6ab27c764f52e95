//! The rerun recording of a run (feature `rerun`): the world mesh, ground-truth / odometry / SLAM poses
//! over time, the experience graph growing, the current template image, and loop-closure events. The
//! libraries never depend on rerun: this module only reads their results.

use crate::evaluation::{self, SlamRun};
use anyhow::{Context, Result};
use echoslam_slam::pipeline::SlamEvent;
use echoslam_slam::Dataset;
use echoslam_worlds::World;
use std::path::Path;

/// Writes `path` (an `.rrd` file), streaming to a spawned viewer as well when `spawn` is set.
pub fn record_run(path: &Path, spawn: bool, world: &World, dataset: &Dataset, runs: &[SlamRun]) -> Result<()> {
    let tmp = path.with_extension("partial.rrd");
    let rec = rerun::RecordingStreamBuilder::new("echoslam").save(&tmp).context("opening the rerun recording")?;
    if spawn {
        if let Err(e) = rec.spawn() {
            eprintln!("note: could not start a rerun viewer ({e}); the recording is still saved");
        }
    }
    let vertices: Vec<[f32; 3]> = world.mesh.vertices().iter().map(|v| [v.x, v.y, v.z]).collect();
    let indices: Vec<[u32; 3]> = world
        .mesh
        .indices()
        .iter()
        .zip(&world.triangle_kind)
        .filter(|(_, kind)| !matches!(kind, echoslam_worlds::SurfaceKind::Ceiling))
        .map(|(t, _)| *t)
        .collect();
    rec.log_static("world/mesh", &rerun::Mesh3D::new(vertices).with_triangle_indices(indices))?;

    let truth = evaluation::ground_truth(dataset)?;
    let odometry = evaluation::odometry_trajectory(dataset);
    let strip = |poses: &[echoslam_slam::eval::StampedPose2], upto: usize| -> Vec<[f32; 3]> {
        poses[..upto].iter().map(|p| [p.pose.x_m as f32, p.pose.y_m as f32, 0.05]).collect()
    };
    let step = (dataset.frames.len() / 400).max(1);
    for k in (0..dataset.frames.len()).step_by(step).chain(std::iter::once(dataset.frames.len().saturating_sub(1))) {
        rec.set_time_sequence("frame", k as i64);
        rec.set_duration_secs("time", dataset.frames[k].time_s);
        rec.log("trajectory/ground_truth", &rerun::LineStrips3D::new([strip(&truth, k + 1)]).with_colors([rerun::Color::from_rgb(0, 0, 0)]))?;
        rec.log("trajectory/odometry", &rerun::LineStrips3D::new([strip(&odometry, k + 1)]).with_colors([rerun::Color::from_rgb(214, 39, 40)]))?;
        for run in runs {
            let e = &run.estimates[k];
            rec.log(
                format!("slam/{}/pose", run.name),
                &rerun::Points3D::new([[e.pose.x_m as f32, e.pose.y_m as f32, 0.1]]).with_radii([0.15]),
            )?;
            rec.log(format!("slam/{}/view_distance", run.name), &rerun::Scalars::new([e.view_distance]))?;
        }
    }
    for run in runs {
        let nodes: Vec<[f32; 3]> = run.map.nodes.iter().map(|n| [n.1.x_m as f32, n.1.y_m as f32, 0.0]).collect();
        let edges: Vec<Vec<[f32; 3]>> = run
            .map
            .edges
            .iter()
            .filter_map(|&(a, b)| Some(vec![*nodes.get(a)?, *nodes.get(b)?]))
            .collect();
        rec.set_time_sequence("frame", dataset.frames.len().saturating_sub(1) as i64);
        rec.log(format!("slam/{}/experience_map/nodes", run.name), &rerun::Points3D::new(nodes.clone()).with_radii([0.05]))?;
        rec.log(format!("slam/{}/experience_map/edges", run.name), &rerun::LineStrips3D::new(edges))?;
        let (rows, cols) = run.template_shape;
        if rows * cols == run.example_template.len() && rows > 0 {
            let (lo, hi) = run.example_template.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            let bytes: Vec<u8> = run.example_template.iter().map(|&v| (255.0 * (v - lo) / (hi - lo).max(1e-12)) as u8).collect();
            rec.log(format!("slam/{}/template", run.name), &rerun::Image::from_l8(bytes, [cols as u32, rows as u32]))?;
        }
        for e in &run.estimates {
            for event in &e.events {
                if let SlamEvent::LoopClosureAccepted { from_exp, to_exp, .. } = event {
                    rec.set_time_sequence("frame", e.frame_index as i64);
                    rec.log(format!("slam/{}/events", run.name), &rerun::TextLog::new(format!("loop closure {from_exp} → {to_exp}")))?;
                }
            }
        }
    }
    rec.flush_blocking().context("flushing the rerun recording")?;
    drop(rec);
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
