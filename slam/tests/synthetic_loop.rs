//! End-to-end test of the SLAM core without the simulator: a robot drives several laps of a 50 m
//! rectangular loop; its "echo templates" are a smooth deterministic random field of its position plus
//! noise, its odometry drifts (scale error, heading bias, noise). After rigid alignment to the ground
//! truth, the online SLAM trajectory must be at least three times better than the odometry.

use echoslam_slam::frontend::Template;
use echoslam_slam::experience_map::loop_closure::RejectionReason;
use echoslam_slam::pipeline::{Slam, SlamConfig, SlamEvent};
use echoslam_slam::{ExperienceId, Frame, Odometry, Pose2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Template length (values).
const TEMPLATE_LEN: usize = 64;
/// Random Fourier features per template value.
const WAVES: usize = 6;

/// A smooth random field R² → R^TEMPLATE_LEN: every value is a sum of plane waves with wavelengths of
/// 1.5–4 m, so nearby places give similar templates and places metres apart give different ones.
struct PlaceField {
    waves: Vec<[f64; 4]>, // (kx, ky, phase, amplitude) per value × WAVES
}

impl PlaceField {
    fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let waves = (0..TEMPLATE_LEN * WAVES)
            .map(|_| {
                let wavelength_m = rng.random_range(1.5..4.0);
                let direction = rng.random_range(0.0..std::f64::consts::TAU);
                let k = std::f64::consts::TAU / wavelength_m;
                [k * direction.cos(), k * direction.sin(), rng.random_range(0.0..std::f64::consts::TAU), rng.random_range(0.5..1.0)]
            })
            .collect();
        Self { waves }
    }

    /// The template at (x, y) with Gaussian noise of standard deviation `noise` (per value; the
    /// noise-free values have a standard deviation of about 0.35).
    fn template(&self, x: f64, y: f64, noise: f64, rng: &mut ChaCha8Rng) -> Template {
        let values = (0..TEMPLATE_LEN)
            .map(|j| {
                let clean: f64 = self.waves[j * WAVES..(j + 1) * WAVES]
                    .iter()
                    .map(|[kx, ky, phase, a]| a * (kx * x + ky * y + phase).cos())
                    .sum::<f64>()
                    / WAVES as f64;
                (clean + noise * gaussian(rng)) as f32
            })
            .collect();
        Template { values }
    }
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Ground-truth poses of `laps` laps of a 16 m × 9 m rectangle (50 m), 0.1 m per frame on the
/// straights and 90° corners turned in place in 9 frames of 10°.
fn ground_truth(laps: usize) -> Vec<Pose2> {
    let mut poses = vec![Pose2::default()];
    let (mut x, mut y, mut yaw) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..laps {
        for side_m in [16.0, 9.0, 16.0, 9.0] {
            let steps = (side_m / 0.1f64).round() as usize;
            for _ in 0..steps {
                x += 0.1 * yaw.cos();
                y += 0.1 * yaw.sin();
                poses.push(Pose2 { x_m: x, y_m: y, yaw_rad: yaw });
            }
            for _ in 0..9 {
                yaw += 10f64.to_radians();
                poses.push(Pose2 { x_m: x, y_m: y, yaw_rad: yaw });
            }
        }
    }
    poses
}

/// Odometry increments between consecutive true poses, with a 2 % forward scale error, a heading bias
/// of 0.3°/m travelled plus 0.5 % of every turn, and white noise (1 mm, 0.1° per frame).
fn drifting_odometry(truth: &[Pose2], rng: &mut ChaCha8Rng) -> Vec<Odometry> {
    let mut odometry = vec![Odometry::default()];
    for w in truth.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (s, c) = a.yaw_rad.sin_cos();
        let forward = c * (b.x_m - a.x_m) + s * (b.y_m - a.y_m);
        let turn = b.yaw_rad - a.yaw_rad;
        odometry.push(Odometry {
            dx_m: forward * 1.02 + 0.001 * gaussian(rng),
            dy_m: 0.0,
            dyaw_rad: turn * 1.005 + forward.abs() * 0.3f64.to_radians() + 0.1f64.to_radians() * gaussian(rng),
        });
    }
    odometry
}

/// Dead reckoning from the odometry increments.
fn integrate(odometry: &[Odometry]) -> Vec<Pose2> {
    let mut pose = Pose2::default();
    odometry
        .iter()
        .map(|o| {
            let (s, c) = pose.yaw_rad.sin_cos();
            pose.x_m += c * o.dx_m - s * o.dy_m;
            pose.y_m += s * o.dx_m + c * o.dy_m;
            pose.yaw_rad += o.dyaw_rad;
            pose
        })
        .collect()
}

/// RMS position error after the best rigid 2-D alignment of `estimate` onto `truth` (closed-form
/// Umeyama / Procrustes without scale).
fn aligned_rms_error_m(estimate: &[Pose2], truth: &[Pose2]) -> f64 {
    let n = truth.len() as f64;
    let centroid = |p: &[Pose2]| {
        let (sx, sy) = p.iter().fold((0.0, 0.0), |(a, b), q| (a + q.x_m, b + q.y_m));
        (sx / n, sy / n)
    };
    let (ex, ey) = centroid(estimate);
    let (tx, ty) = centroid(truth);
    let (mut dot, mut cross) = (0.0, 0.0);
    for (e, t) in estimate.iter().zip(truth) {
        let (a, b, c, d) = (e.x_m - ex, e.y_m - ey, t.x_m - tx, t.y_m - ty);
        dot += a * c + b * d;
        cross += a * d - b * c;
    }
    let (s, c) = cross.atan2(dot).sin_cos();
    let sum: f64 = estimate
        .iter()
        .zip(truth)
        .map(|(e, t)| {
            let (a, b) = (e.x_m - ex, e.y_m - ey);
            (c * a - s * b + tx - t.x_m).powi(2) + (s * a + c * b + ty - t.y_m).powi(2)
        })
        .sum();
    (sum / n).sqrt()
}

fn frame(index: usize, odometry: Odometry, truth: Pose2) -> Frame {
    Frame {
        index: index as u64,
        time_s: index as f64 * 0.1,
        odometry,
        wheel_ticks: None,
        ground_truth: Some(truth),
        mount_poses: vec![],
        echoes: vec![],
    }
}

struct Run {
    slam_rms_m: f64,
    /// The finished map's trajectory ([`Slam::finish`], then [`Slam::map_trajectory`]).
    final_map_rms_m: f64,
    /// Provisional closures the finish undid.
    undone_at_finish: usize,
    /// Complete sequences the drift bound rejected, and closures undone online.
    beyond_drift_or_undone: usize,
    /// Per loop closure left in the finished map: how far apart its two places are in truth, metres.
    final_closures_m: Vec<f64>,
    odometry_rms_m: f64,
    accepted: usize,
    rejected: usize,
    experiences: usize,
    views: usize,
}

fn run(config: &SlamConfig, laps: usize, seed: u64) -> Run {
    run_with(config, laps, seed, None)
}

/// Frames per lap of [`ground_truth`]: 50 m at 0.1 m a frame and four corners of 9 frames.
const LAP_FRAMES: usize = 536;

/// A run whose frames in `aliased` see the template of the place 8 m back along the loop (x − 8 m):
/// perceptual aliasing with the heading of the true place.
fn run_with(config: &SlamConfig, laps: usize, seed: u64, aliased: Option<std::ops::Range<usize>>) -> Run {
    let truth = ground_truth(laps);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let odometry = drifting_odometry(&truth, &mut rng);
    let dead_reckoning = integrate(&odometry);
    let field = PlaceField::new(seed ^ 0x5EED);
    let mut slam = Slam::for_templates(config).expect("valid config");
    let mut estimates = Vec::with_capacity(truth.len());
    let (mut accepted, mut rejected, mut beyond_drift_or_undone) = (0, 0, 0);
    // Where each experience was made, and per closure kept: its two experiences and how far apart in
    // truth the robot and the old experience were when it was made.
    let mut made_at: Vec<Pose2> = Vec::new();
    let mut closures: Vec<((ExperienceId, ExperienceId), f64)> = Vec::new();
    for (i, (t, o)) in truth.iter().zip(&odometry).enumerate() {
        let seen_x = if aliased.as_ref().is_some_and(|r| r.contains(&i)) { t.x_m - 8.0 } else { t.x_m };
        let template = field.template(seen_x, t.y_m, 0.02, &mut rng);
        let estimate = slam.step_with_template(&frame(i, *o, *t), &template).expect("step");
        for e in &estimate.events {
            match *e {
                SlamEvent::NewExperience { experience, .. } => {
                    made_at.resize(experience.index() + 1, *t);
                }
                SlamEvent::LoopClosureAccepted { from_exp, to_exp, .. } => {
                    accepted += 1;
                    let old = made_at[to_exp.index()];
                    closures.push(((from_exp, to_exp), (old.x_m - t.x_m).hypot(old.y_m - t.y_m)));
                }
                SlamEvent::LoopClosureRejected { reason, .. } => {
                    rejected += 1;
                    beyond_drift_or_undone += usize::from(reason == RejectionReason::BeyondDrift);
                }
                SlamEvent::LoopClosureUndone { from_exp, to_exp, .. } => {
                    beyond_drift_or_undone += 1;
                    closures.retain(|&(joins, _)| joins != (from_exp, to_exp));
                }
                _ => {}
            }
        }
        estimates.push(estimate.pose);
    }
    let undone = slam.finish();
    let undone_at_finish = undone.len();
    for e in undone {
        if let SlamEvent::LoopClosureUndone { from_exp, to_exp, .. } = e {
            closures.retain(|&(joins, _)| joins != (from_exp, to_exp));
        }
    }
    let final_closures_m = closures.into_iter().map(|(_, d)| d).collect();
    Run {
        slam_rms_m: aligned_rms_error_m(&estimates, &truth),
        final_map_rms_m: aligned_rms_error_m(&slam.map_trajectory(), &truth),
        undone_at_finish,
        beyond_drift_or_undone,
        final_closures_m,
        odometry_rms_m: aligned_rms_error_m(&dead_reckoning, &truth),
        accepted,
        rejected,
        experiences: slam.map().nodes.len(),
        views: slam.views().len(),
    }
}

#[test]
fn slam_beats_drifting_odometry_by_a_factor_three_on_a_50_m_loop() {
    let r = run(&SlamConfig::default(), 4, 7);
    println!(
        "synthetic 50 m loop, 4 laps: SLAM RMS {:.3} m, odometry RMS {:.3} m (ratio {:.2}); \
         {} closures accepted, {} rejected; {} experiences, {} views",
        r.slam_rms_m,
        r.odometry_rms_m,
        r.slam_rms_m / r.odometry_rms_m,
        r.accepted,
        r.rejected,
        r.experiences,
        r.views
    );
    assert!(r.accepted >= 1, "no loop closure accepted");
    assert!(r.odometry_rms_m > 1.0, "odometry drift too small to test ({} m)", r.odometry_rms_m);
    assert!(r.slam_rms_m < r.odometry_rms_m / 3.0, "SLAM {} m vs odometry {} m", r.slam_rms_m, r.odometry_rms_m);
    // Every closure of a 50 m loop is within its drift bound: the finished map keeps them all.
    assert_eq!(r.undone_at_finish, 0);
    let (map, odometry) = (r.final_map_rms_m, r.odometry_rms_m);
    assert!(map < odometry / 3.0, "final map {map} m vs odometry {odometry} m");
}

#[test]
fn multi_hypothesis_maps_also_close_the_loop() {
    let mut config = SlamConfig::default();
    config.multi_em.enabled = true;
    let r = run(&config, 3, 11);
    println!(
        "synthetic 50 m loop, 3 laps, 4 map hypotheses: SLAM RMS {:.3} m, odometry RMS {:.3} m; {} accepted, {} rejected",
        r.slam_rms_m, r.odometry_rms_m, r.accepted, r.rejected
    );
    assert!(r.slam_rms_m < r.odometry_rms_m / 2.0, "SLAM {} m vs odometry {} m", r.slam_rms_m, r.odometry_rms_m);
}

#[test]
fn a_place_aliased_in_the_third_lap_is_refused_and_the_map_stays_as_good() {
    // 3 m of the third lap's first side (x = 10–13 m) look like the place 8 m back.
    let start = 2 * LAP_FRAMES + 101;
    let clean = run_with(&SlamConfig::default(), 4, 7, None);
    let aliased = run_with(&SlamConfig::default(), 4, 7, Some(start..start + 30));
    println!(
        "aliased lap: final map RMS {:.3} m against {:.3} m without the alias (odometry {:.3} m); {} refused or undone",
        aliased.final_map_rms_m, clean.final_map_rms_m, aliased.odometry_rms_m, aliased.beyond_drift_or_undone
    );
    assert!(aliased.beyond_drift_or_undone > clean.beyond_drift_or_undone, "the alias never completed a sequence");
    assert!(aliased.final_closures_m.iter().all(|&d| d < 1.0), "wrong closures kept: {:?}", aliased.final_closures_m);
    assert!(
        aliased.final_map_rms_m < 1.05 * clean.final_map_rms_m + 0.02,
        "final map {} m with the alias, {} m without",
        aliased.final_map_rms_m,
        clean.final_map_rms_m
    );
}
