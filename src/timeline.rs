//! Samples of a SLAM run's internal state taken while it runs, so the recording can show the experience
//! graph growing and the pose-cell activity over time (the final map alone shows neither).

use echoslam_slam::pipeline::{Estimate, Slam};
use echoslam_slam::ExperienceId;

/// Samples over a whole run; the experience graph is sampled less often than the pose cells because it
/// grows to thousands of nodes.
const STATE_SAMPLES: usize = 400;
const GRAPH_SAMPLES: usize = 100;

/// The pose-cell activity summed over θ: an x–y image of where the network believes the robot is.
#[derive(Clone, Debug, PartialEq)]
pub struct ActivityImage {
    pub dim_x: usize,
    pub dim_y: usize,
    /// Row-major (y, x), sums to 1 like the network's activity.
    pub values: Vec<f32>,
}

/// The experience graph at one moment: node positions (m) and links (indices into `nodes`).
#[derive(Clone, Debug, PartialEq)]
pub struct GraphSample {
    pub nodes: Vec<[f32; 2]>,
    pub edges: Vec<(usize, usize)>,
}

/// The state of a run at one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TimelineSample {
    /// Frame index of the sample.
    pub frame: usize,
    pub activity: ActivityImage,
    /// The local-view template matched or created at this frame (the front-end's unit).
    pub template: Vec<f32>,
    /// Present on every few samples only.
    pub graph: Option<GraphSample>,
}

/// Decides which frames are sampled and takes the samples.
#[derive(Clone, Debug)]
pub struct TimelineRecorder {
    state_every: usize,
    graph_every: usize,
    last_frame: usize,
    /// Whether the run's length is unknown (the rates then halve as the run grows).
    streaming: bool,
    samples: Vec<TimelineSample>,
}

impl TimelineRecorder {
    /// A recorder for a run of `frames` frames.
    pub fn new(frames: usize) -> Self {
        TimelineRecorder {
            state_every: (frames / STATE_SAMPLES).max(1),
            graph_every: (frames / GRAPH_SAMPLES).max(1),
            last_frame: frames.saturating_sub(1),
            streaming: false,
            samples: Vec::new(),
        }
    }

    /// A recorder for a run whose length is not known yet (SLAM alongside the simulation): it samples
    /// every frame at first and, whenever it holds twice [`STATE_SAMPLES`], halves both rates and drops
    /// the samples off the new ones, so that a run of any length ends with 1–2 × the target. The last
    /// frame is sampled by [`finish_at`](Self::finish_at).
    pub fn streaming() -> Self {
        TimelineRecorder {
            state_every: 1,
            graph_every: STATE_SAMPLES / GRAPH_SAMPLES,
            last_frame: usize::MAX,
            streaming: true,
            samples: Vec::new(),
        }
    }

    /// Samples `slam` after it has stepped frame `k` with result `estimate`, when `k` is due.
    pub fn observe(&mut self, k: usize, slam: &Slam, estimate: &Estimate) {
        let last = k == self.last_frame;
        if k % self.state_every != 0 && !last {
            return;
        }
        let views = slam.views();
        let seen = estimate.view_id.index() < views.len();
        let template = if seen { views.template(estimate.view_id).to_vec() } else { Vec::new() };
        let graph = (k % self.graph_every == 0 || last).then(|| graph_sample(slam));
        self.samples.push(TimelineSample { frame: k, activity: activity_image(slam), template, graph });
        if self.streaming && self.samples.len() >= 2 * STATE_SAMPLES {
            self.state_every *= 2;
            self.graph_every *= 2;
            let (state_every, graph_every) = (self.state_every, self.graph_every);
            self.samples.retain(|sample| sample.frame % state_every == 0);
            for sample in &mut self.samples {
                if sample.frame % graph_every != 0 {
                    sample.graph = None;
                }
            }
        }
    }

    pub fn finish(self) -> Vec<TimelineSample> {
        self.samples
    }

    /// [`finish`](Self::finish) for a run that ended at frame `k` (with `estimate`): that frame is
    /// sampled, graph included, if it was not.
    pub fn finish_at(mut self, k: usize, slam: &Slam, estimate: &Estimate) -> Vec<TimelineSample> {
        match self.samples.last_mut() {
            Some(sample) if sample.frame == k => {
                if sample.graph.is_none() {
                    sample.graph = Some(graph_sample(slam));
                }
            }
            _ => {
                self.last_frame = k;
                self.streaming = false;
                self.observe(k, slam, estimate);
            }
        }
        self.samples
    }
}

fn activity_image(slam: &Slam) -> ActivityImage {
    let ([dim_x, dim_y, dim_theta], activity) = slam.pose_cell_activity();
    let plane = dim_x * dim_y;
    let mut values = vec![0.0f32; plane];
    for theta in 0..dim_theta {
        for (sum, &a) in values.iter_mut().zip(&activity[theta * plane..(theta + 1) * plane]) {
            *sum += a;
        }
    }
    ActivityImage { dim_x, dim_y, values }
}

fn graph_sample(slam: &Slam) -> GraphSample {
    let map = slam.map();
    let index: std::collections::HashMap<ExperienceId, usize> =
        map.nodes.iter().enumerate().map(|(i, n)| (n.0, i)).collect();
    let nodes = map.nodes.iter().map(|n| [n.1.x_m as f32, n.1.y_m as f32]).collect();
    let edges = map.edges.iter().filter_map(|(a, b)| Some((*index.get(a)?, *index.get(b)?))).collect();
    GraphSample { nodes, edges }
}

#[cfg(test)]
mod tests {
    use super::*;
    use echoslam_slam::dataset::{Frame, Odometry};
    use echoslam_slam::frontend::Template;
    use echoslam_slam::pipeline::SlamConfig;

    fn splitmix(x: u64) -> u64 {
        let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    #[test]
    fn sampling_covers_first_and_last_frame_and_thins_the_graph() {
        let rec = TimelineRecorder::new(4000);
        assert_eq!((rec.state_every, rec.graph_every), (10, 40));
        let short = TimelineRecorder::new(3);
        assert_eq!((short.state_every, short.graph_every, short.last_frame), (1, 1, 2));
    }

    #[test]
    fn a_streaming_recorder_thins_to_the_target_whatever_the_length() {
        let mut slam = Slam::for_templates(&SlamConfig::default()).expect("default config");
        let frame = Frame {
            index: 0,
            time_s: 0.0,
            odometry: Odometry::default(),
            wheel_ticks: None,
            ground_truth: None,
            mount_poses: vec![],
            echoes: vec![],
        };
        let estimate = slam.step_with_template(&frame, &Template { values: vec![0.5; 16] }).expect("step");
        for frames in [1, 799, 800, 4281, 10_000] {
            let mut rec = TimelineRecorder::streaming();
            for k in 0..frames {
                rec.observe(k, &slam, &estimate);
            }
            let samples = rec.finish_at(frames - 1, &slam, &estimate);
            let n = samples.len();
            assert!(n <= 2 * STATE_SAMPLES && (n >= STATE_SAMPLES || n == frames), "{frames} frames: {n} samples");
            assert_eq!(samples[0].frame, 0);
            assert_eq!(samples[n - 1].frame, frames - 1, "the last frame is sampled");
            assert!(samples[n - 1].graph.is_some() && samples[0].graph.is_some());
            // Evenly spaced (but for the last), graphs on every fourth.
            let step = if n > 1 { samples[1].frame } else { 1 };
            let graphs = samples.iter().filter(|s| s.graph.is_some()).count();
            for (i, s) in samples[..n - 1].iter().enumerate() {
                assert_eq!(s.frame, i * step, "{frames} frames");
            }
            assert!(graphs * STATE_SAMPLES / GRAPH_SAMPLES <= n + 2 * STATE_SAMPLES / GRAPH_SAMPLES, "{graphs} graphs of {n}");
        }
    }

    /// A straight drive with a new template every frame: the graph grows by one experience per new place,
    /// the activity image keeps the network's unit sum, and the sampled template is the stored one.
    #[test]
    fn samples_follow_the_growing_map() {
        let mut slam = Slam::for_templates(&SlamConfig::default()).expect("default config");
        let frames = 120;
        let mut rec = TimelineRecorder::new(frames);
        for k in 0..frames {
            let frame = Frame {
                index: k as u64,
                time_s: k as f64,
                odometry: Odometry { dx_m: if k == 0 { 0.0 } else { 0.5 }, dy_m: 0.0, dyaw_rad: 0.0 },
                wheel_ticks: None,
                ground_truth: None,
                mount_poses: vec![],
                echoes: vec![],
            };
            // A distinct pseudo-random template per frame (SplitMix64 of frame and element): no place repeats.
            let values = (0..64u64).map(|i| (splitmix((k as u64) << 8 | i) >> 40) as f32 / (1u64 << 24) as f32).collect();
            let estimate = slam.step_with_template(&frame, &Template { values }).expect("step");
            rec.observe(k, &slam, &estimate);
        }
        let samples = rec.finish();
        assert_eq!(samples.len(), frames);
        let mut last_nodes = 0;
        for s in &samples {
            let sum: f32 = s.activity.values.iter().sum();
            assert!((sum - 1.0).abs() < 1e-3, "frame {}: activity sums to {sum}", s.frame);
            assert_eq!(s.template.len(), 64);
            let graph = s.graph.as_ref().expect("graph sampled every frame on a short run");
            assert!(graph.nodes.len() >= last_nodes, "the graph never shrinks on a straight drive");
            assert!(graph.edges.iter().all(|&(a, b)| a < graph.nodes.len() && b < graph.nodes.len()));
            last_nodes = graph.nodes.len();
        }
        assert_eq!(last_nodes, slam.map().nodes.len());
        assert!(last_nodes > 10, "a 60 m drive makes many experiences, got {last_nodes}");
        let end = &samples[frames - 1].graph.as_ref().expect("last frame sampled").nodes;
        let far = end.iter().map(|p| p[0]).fold(f32::MIN, f32::max);
        assert!((far - 59.5).abs() < 1.0, "the farthest experience lies near x = 59.5 m, got {far}");
    }
}
