//! The rerun recording of a run (feature `rerun`): the world mesh, ground-truth / odometry / SLAM poses
//! over time, the experience graph growing, the pose-cell activity, the current template image, the
//! recorded waveforms, and loop-closure events. The libraries never depend on rerun: this module only
//! reads their results.

use crate::evaluation::{self, SlamRun};
use crate::run_echoes::RunEchoes;
use anyhow::{Context, Result};
use echoslam_slam::pipeline::SlamEvent;
use echoslam_slam::Dataset;
use echoslam_worlds::World;
use std::path::Path;

/// Writes `path` (an `.rrd` file), streaming to a spawned viewer as well when `spawn` is set.
/// `dataset` is the run's frames, their echoes perhaps let go; `echoes` gives them back for the
/// waveforms.
pub fn record_run(path: &Path, spawn: bool, world: &World, dataset: &Dataset, echoes: &RunEchoes, runs: &[SlamRun]) -> Result<()> {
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
    log_waveforms(&rec, dataset, echoes, 2 * step)?;
    for run in runs {
        log_timeline(&rec, run)?;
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

/// Points per logged waveform: each is drawn as a min/max envelope of this many buckets.
const WAVEFORM_BUCKETS: usize = 500;

/// Every channel of every sensor at every `step`-th frame (or, where only a sample of the echoes is at
/// hand, the first sampled frame of each `step`), as a line over time in milliseconds.
fn log_waveforms(rec: &rerun::RecordingStream, dataset: &Dataset, echoes: &RunEchoes, step: usize) -> Result<()> {
    let n = dataset.frames.len();
    let indices: Vec<usize> = (0..n).step_by(step).filter_map(|k| echoes.first_from(dataset, k, k + step)).collect();
    for (k, frame) in indices.iter().zip(echoes.frames(dataset, indices.clone())) {
        let frame = frame?;
        rec.set_time_sequence("frame", *k as i64);
        for (sensor, block) in dataset.header.sensors.iter().zip(&frame.echoes) {
            for channel in 0..block.channels {
                let samples = &block.data[channel * block.samples..(channel + 1) * block.samples];
                let label = sensor.channel_labels.get(channel).cloned().unwrap_or_else(|| channel.to_string());
                let line = envelope_line(samples, sensor.fs_hz, sensor.t0_s);
                rec.log(format!("waveforms/{}/{label}", sensor.name), &rerun::LineStrips2D::new([line]))?;
            }
        }
    }
    Ok(())
}

/// A waveform reduced to the minimum and maximum of each of [`WAVEFORM_BUCKETS`] buckets, as (time ms,
/// amplitude) points: the drawn line covers exactly what the full waveform covers.
fn envelope_line(samples: &[f32], fs_hz: f64, t0_s: f64) -> Vec<[f32; 2]> {
    let per_bucket = samples.len().div_ceil(WAVEFORM_BUCKETS).max(1);
    let mut line = Vec::with_capacity(2 * WAVEFORM_BUCKETS);
    for (b, chunk) in samples.chunks(per_bucket).enumerate() {
        let t_ms = (1e3 * (t0_s + (b * per_bucket) as f64 / fs_hz)) as f32;
        let (lo, hi) = chunk.iter().fold((f32::MAX, f32::MIN), |(a, z), &v| (a.min(v), z.max(v)));
        line.push([t_ms, lo]);
        line.push([t_ms, hi]);
    }
    line
}

/// The run's sampled state: pose-cell activity (summed over θ), the current template, and the experience
/// graph as it grew.
fn log_timeline(rec: &rerun::RecordingStream, run: &SlamRun) -> Result<()> {
    let (rows, cols) = run.template_shape;
    for sample in &run.timeline {
        rec.set_time_sequence("frame", sample.frame as i64);
        let a = &sample.activity;
        rec.log(format!("slam/{}/pose_cells_xy", run.name), &rerun::Image::from_l8(to_l8(&a.values), [a.dim_x as u32, a.dim_y as u32]))?;
        if rows > 0 && rows * cols == sample.template.len() {
            rec.log(format!("slam/{}/template", run.name), &rerun::Image::from_l8(to_l8(&sample.template), [cols as u32, rows as u32]))?;
        }
        if let Some(graph) = &sample.graph {
            let nodes: Vec<[f32; 3]> = graph.nodes.iter().map(|p| [p[0], p[1], 0.0]).collect();
            let edges: Vec<Vec<[f32; 3]>> = graph.edges.iter().map(|&(a, b)| vec![nodes[a], nodes[b]]).collect();
            rec.log(format!("slam/{}/experience_map/nodes", run.name), &rerun::Points3D::new(nodes).with_radii([0.05]))?;
            rec.log(format!("slam/{}/experience_map/edges", run.name), &rerun::LineStrips3D::new(edges))?;
        }
    }
    Ok(())
}

/// Grey levels 0–255 spanning the values' range (a constant image is black).
fn to_l8(values: &[f32]) -> Vec<u8> {
    let (lo, hi) = values.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(1e-12);
    values.iter().map(|&v| (255.0 * (v - lo) / span).round() as u8).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_keeps_the_extremes_and_the_time_axis() {
        let fs_hz = 1e6;
        let samples: Vec<f32> = (0..5_000).map(|i| if i == 4321 { 2.5 } else if i == 77 { -1.5 } else { 0.0 }).collect();
        let line = envelope_line(&samples, fs_hz, 1e-3);
        assert_eq!(line.len(), 2 * WAVEFORM_BUCKETS);
        let max = line.iter().map(|p| p[1]).fold(f32::MIN, f32::max);
        let min = line.iter().map(|p| p[1]).fold(f32::MAX, f32::min);
        assert_eq!((min, max), (-1.5, 2.5));
        let peak = line.iter().find(|p| p[1] == 2.5).expect("peak kept");
        // Bucket of 10 samples holding sample 4321 starts at sample 4320: 1 ms + 4.320 ms.
        assert!((peak[0] - 5.320).abs() < 1e-4, "peak at {} ms", peak[0]);
        assert_eq!(line[0][0], 1.0);
    }

    #[test]
    fn grey_levels_span_the_range() {
        assert_eq!(to_l8(&[0.5, 1.0, 0.75]), vec![0, 255, 128]);
        assert_eq!(to_l8(&[3.0, 3.0]), vec![0, 0]);
    }
}
