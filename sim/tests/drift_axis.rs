//! The drift study's axis on every bundled world: odometry error, averaged over seeds, grows with the bias
//! factor b from the calibrated robot at b = 0.

use echoslam_sim::drift::{antithetic_replicate, reapply_drift, DriftConfig};
use echoslam_sim::runner::{load_robot, load_world, ScenarioRun};
use echoslam_sim::scenario::{bundled_names, Scenario, StopConfig};
use echoslam_slam::eval::{
    dead_reckoning, evaluate_trajectory, StampedPose2, TrajectoryEvalConfig,
};
use echoslam_slam::{Dataset, Pose2};

/// Bias levels of the default drift sweep, and its replicates (three antithetic pairs).
const BIAS: [f64; 5] = [0.0, 0.25, 0.5, 1.0, 2.0];
const SEEDS: u64 = 6;

/// A short route of the scenario (its world, robot, controller and drift), motion only.
fn short_run(name: &str, distance_m: f64) -> (Scenario, Dataset) {
    let mut scenario = Scenario::bundled(name).expect("bundled scenario");
    scenario.sensors.clear();
    // A kidnap is a scenario event, not odometry drift.
    scenario.kidnaps.clear();
    scenario.stop = StopConfig {
        distance_m: Some(distance_m),
        duration_s: Some(1200.0),
        ..StopConfig::default()
    };
    let world = load_world(&scenario).expect("world");
    let robot = load_robot(&scenario).expect("robot");
    let run = ScenarioRun::new(&scenario).world(&world).robot(&robot).run().expect("simulated run");
    (scenario, run.dataset.expect("in-memory dataset"))
}

/// Odometry's mean position error after rigid alignment, the figure the drift sweep reports.
fn odometry_mean_error_m(dataset: &Dataset) -> f64 {
    let truth: Vec<StampedPose2> = dataset
        .frames
        .iter()
        .map(|f| StampedPose2 {
            time_s: f.time_s,
            pose: f.ground_truth.expect("ground truth"),
        })
        .collect();
    let odometry = dead_reckoning(&dataset.frames, Pose2::default());
    evaluate_trajectory(&odometry, &truth, &TrajectoryEvalConfig::default())
        .expect("evaluation")
        .errors
        .mean_position_error_m
}

#[test]
fn odometry_error_grows_with_the_bias_factor_on_every_bundled_world() {
    for name in bundled_names() {
        let (scenario, dataset) = short_run(name, 200.0);
        let distance_m: f64 = dataset
            .frames
            .windows(2)
            .map(|w| {
                let (a, b) = (
                    w[0].ground_truth.expect("truth"),
                    w[1].ground_truth.expect("truth"),
                );
                (b.x_m - a.x_m).hypot(b.y_m - a.y_m)
            })
            .sum();
        let mean_at = |b: f64, noise: f64| {
            let config = DriftConfig {
                bias_factor: b,
                noise_factor: noise,
                ..scenario.drift.clone()
            };
            (0..SEEDS)
                .map(|r| {
                    let (config, seed) = antithetic_replicate(&config, scenario.seed, r);
                    odometry_mean_error_m(&reapply_drift(&dataset, &config, seed).expect("drift"))
                })
                .sum::<f64>()
                / SEEDS as f64
        };
        let curve: Vec<f64> = BIAS.iter().map(|&b| mean_at(b, 1.0)).collect();
        // b = 0 without noise is the encoders' clean odometry: what is left is the physics (wheel
        // compliance, integration) and the tick quantisation.
        let clean = mean_at(0.0, 0.0);
        println!("{name}: {distance_m:.1} m, clean {clean:.4} m, mean error over {SEEDS} seeds at b = {BIAS:?}: {curve:.4?}");
        // Measured: 0.05 m over 80 m on the office; the bound is 0.2 % of the distance.
        assert!(
            clean < 0.002 * distance_m,
            "{name}: the calibrated noise-free odometry errs by {clean} m"
        );
        for (k, pair) in curve.windows(2).enumerate() {
            assert!(
                pair[1] > pair[0],
                "{name}: odometry error falls from {:.3} m at b = {} to {:.3} m at b = {}",
                pair[0],
                BIAS[k],
                pair[1],
                BIAS[k + 1]
            );
        }
    }
}
