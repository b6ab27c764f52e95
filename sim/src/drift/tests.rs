use super::*;
use crate::odometry::{arc_length_m, diff_drive_increment};
use echoslam_slam::{DatasetHeader, EchoBlock, Frame, Pose2};

const TICKS: u32 = 9850;
const RADIUS_M: f64 = 0.0975;
const TRACK_M: f64 = 0.33;

fn geometry() -> DiffDriveGeometry {
    DiffDriveGeometry::new(TICKS, [RADIUS_M; 2], TRACK_M).expect("valid geometry")
}

fn straight(step_m: f64) -> Odometry {
    Odometry {
        dx_m: step_m,
        dy_m: 0.0,
        dyaw_rad: 0.0,
    }
}

/// Sample mean and variance (about the sample mean).
fn mean_variance(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (
        mean,
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0),
    )
}

#[test]
fn defaults_are_batslam_2_values() {
    let c = DriftConfig::default();
    assert_eq!(
        (
            c.forward_sigma_m_per_sqrt_m,
            c.lateral_sigma_m_per_sqrt_m,
            c.heading_sigma_deg_per_sqrt_m
        ),
        (0.03, 0.01, 1.0)
    );
    assert_eq!(
        (
            c.heading_bias_deg_per_m,
            c.forward_scale_error,
            c.bias_factor
        ),
        (0.6, 0.02, 0.25)
    );
    assert_eq!(
        (
            c.left_wheel_radius_error,
            c.right_wheel_radius_error,
            c.track_error,
            c.slip_rate_per_m
        ),
        (0.0, 0.0, 0.0, 0.0)
    );
    c.validate().expect("defaults are valid");
    let json = serde_json::to_string(&c).expect("serialises");
    assert_eq!(
        serde_json::from_str::<DriftConfig>(&json).expect("round trip"),
        c
    );
    let partial: DriftConfig =
        serde_json::from_str(r#"{"bias_factor": 1.0}"#).expect("partial config");
    assert_eq!(partial, DriftConfig::batslam(1.0));
    assert!(
        serde_json::from_str::<DriftConfig>(r#"{"bias": 1.0}"#).is_err(),
        "unknown field refused"
    );
}

#[test]
fn invalid_fields_are_named() {
    type Corruption = fn(&mut DriftConfig);
    let cases: [(Corruption, &str); 17] = [
        // Finite but absurd terms: each applied term is bounded as the factors are.
        (|c| c.forward_sigma_m_per_sqrt_m = 1e300, "drift.forward_sigma_m_per_sqrt_m"),
        (|c| c.heading_bias_deg_per_m = -1e12, "drift.heading_bias_deg_per_m"),
        (|c| c.forward_scale_error = 1e300, "drift.forward_scale_error"),
        (|c| c.right_wheel_radius_error = 1e12, "drift.right_wheel_radius_error"),
        (|c| c.track_error = 9.0, "drift.track_error"),
        (|c| c.slip_rate_per_m = 1e300, "drift.slip_rate_per_m"),
        (|c| c.turn_equivalent_radius_m = 1e300, "drift.turn_equivalent_radius_m"),
        (
            |c| c.forward_sigma_m_per_sqrt_m = -0.1,
            "drift.forward_sigma_m_per_sqrt_m",
        ),
        (
            |c| c.lateral_sigma_m_per_sqrt_m = f64::NAN,
            "drift.lateral_sigma_m_per_sqrt_m",
        ),
        (
            |c| c.heading_sigma_deg_per_sqrt_m = f64::INFINITY,
            "drift.heading_sigma_deg_per_sqrt_m",
        ),
        (
            |c| c.heading_bias_deg_per_m = f64::NAN,
            "drift.heading_bias_deg_per_m",
        ),
        (|c| c.bias_factor = -1.0, "drift.bias_factor"),
        (
            |c| c.left_wheel_radius_error = -4.0,
            "drift.left_wheel_radius_error",
        ),
        (|c| c.noise_factor = f64::NAN, "drift.noise_factor"),
        (|c| c.track_error = f64::NAN, "drift.track_error"),
        (|c| c.slip_fraction = 1.0, "drift.slip_fraction"),
        (
            |c| {
                c.slip_rate_per_m = 0.1;
                c.slip_duration_m = 0.0
            },
            "drift.slip_duration_m",
        ),
    ];
    for (corrupt, path_expected) in cases {
        let mut config = DriftConfig::default();
        corrupt(&mut config);
        let err = DriftModel::new(&config, 1).expect_err(path_expected);
        assert!(
            matches!(&err, DriftError::InvalidConfig { path, .. } if path == path_expected),
            "{err}"
        );
        assert!(err.to_string().starts_with(path_expected), "{err}");
    }
}

#[test]
fn no_drift_gives_the_clean_odometry_exactly() {
    let mut model = DriftModel::new(&DriftConfig::none(), 7).expect("valid");
    let increments = [
        straight(0.15),
        straight(-0.2),
        Odometry {
            dx_m: 0.0,
            dy_m: 0.0,
            dyaw_rad: 0.3,
        },
        Odometry {
            dx_m: 0.1,
            dy_m: 0.004,
            dyaw_rad: 0.08,
        },
        Odometry {
            dx_m: -0.05,
            dy_m: 0.01,
            dyaw_rad: -0.4,
        },
    ];
    for clean in increments {
        assert_eq!(model.apply(clean), clean);
    }
    let g = geometry();
    for delta in [
        [1000, 1000],
        [-300, 700],
        [0, 0],
        [5, -5],
        [123_456, 98_765],
    ] {
        assert_eq!(model.odometry_from_ticks(delta, &g), g.increment(delta));
    }
}

#[test]
fn same_seed_gives_identical_output_and_another_seed_differs() {
    let config = DriftConfig {
        slip_rate_per_m: 0.5,
        left_wheel_radius_error: 0.01,
        ..DriftConfig::batslam(1.0)
    };
    let run = |seed: u64| {
        let mut model = DriftModel::new(&config, seed).expect("valid");
        (0..300)
            .map(|k| model.odometry_from_ticks([1500 + k % 7, 1600 - k % 5], &geometry()))
            .collect::<Vec<_>>()
    };
    assert_eq!(run(42), run(42));
    assert_ne!(run(42), run(43));
}

#[test]
fn configurations_with_the_same_seed_share_their_noise() {
    // Only the systematic part differs between b = 0 and b = 1 (common random numbers).
    let mut calibrated = DriftModel::new(&DriftConfig::batslam(0.0), 9).expect("valid");
    let mut uncalibrated = DriftModel::new(&DriftConfig::batslam(1.0), 9).expect("valid");
    for _ in 0..100 {
        let (a, b) = (
            calibrated.apply(straight(0.15)),
            uncalibrated.apply(straight(0.15)),
        );
        assert!((b.dx_m - a.dx_m - 0.02 * 0.15).abs() < 1e-15);
        assert!((b.dyaw_rad - a.dyaw_rad - 0.6f64.to_radians() * 0.15).abs() < 1e-15);
        assert_eq!(a.dy_m, b.dy_m);
    }
}

#[test]
fn systematic_errors_over_100_m_match_the_configuration() {
    // 100 m straight in 0.2 m steps.
    let steps = 500;
    let distance_m = 100.0;
    // Without noise the systematic part is exact: b = 0.25 → +0.5 m and 15°.
    let mut model = DriftModel::new(
        &DriftConfig {
            bias_factor: 0.25,
            ..DriftConfig::none()
        },
        3,
    )
    .expect("valid");
    let (mut forward, mut heading) = (0.0, 0.0);
    for _ in 0..steps {
        let inc = model.apply(straight(0.2));
        forward += inc.dx_m;
        heading += inc.dyaw_rad;
    }
    assert!((forward - distance_m * 1.005).abs() < 1e-9, "{forward}");
    assert!((heading - 15f64.to_radians()).abs() < 1e-12, "{heading}");

    // With BatSLAM's noise at b = 1, averaged over 400 runs: +2 m and 60° within 5 %. The per-run noise
    // (0.3 m and 10° after 100 m) leaves a standard error of 0.015 m and 0.5°: the tolerances
    // (0.1 m, 3°) are over 6 standard errors.
    let runs = 400;
    let (mut forward_error, mut heading_error) = (Vec::new(), Vec::new());
    for seed in 0..runs {
        let mut model = DriftModel::new(&DriftConfig::batslam(1.0), seed).expect("valid");
        let (mut forward, mut heading) = (0.0, 0.0);
        for _ in 0..steps {
            let inc = model.apply(straight(0.2));
            forward += inc.dx_m;
            heading += inc.dyaw_rad;
        }
        forward_error.push(forward - distance_m);
        heading_error.push(heading.to_degrees());
    }
    let (forward_mean, _) = mean_variance(&forward_error);
    let (heading_mean, _) = mean_variance(&heading_error);
    assert!(
        (forward_mean - 2.0).abs() < 0.05 * 2.0,
        "forward scale error {forward_mean} m"
    );
    assert!(
        (heading_mean - 60.0).abs() < 0.05 * 60.0,
        "heading bias {heading_mean}°"
    );
}

#[test]
fn random_walk_variance_grows_linearly_with_distance() {
    // 4000 runs of 40 m in 0.2 m steps; variances at 10, 20 and 40 m against σ²·L. The sample variance
    // of 4000 Gaussian draws has a relative standard error of √(2/3999) = 2.2 %: 10 % is 4.5 of them.
    let runs = 4000;
    let checkpoints = [50usize, 100, 200];
    let config = DriftConfig::batslam(0.0);
    let sigmas = [
        config.forward_sigma_m_per_sqrt_m,
        config.lateral_sigma_m_per_sqrt_m,
        config.heading_sigma_deg_per_sqrt_m.to_radians(),
    ];
    let mut sums = vec![[[0.0f64; 3]; 3]; runs];
    for (seed, run) in sums.iter_mut().enumerate() {
        let mut model = DriftModel::new(&config, seed as u64).expect("valid");
        let mut total = [0.0; 3];
        for step in 1..=200 {
            let inc = model.apply(straight(0.2));
            total[0] += inc.dx_m - 0.2;
            total[1] += inc.dy_m;
            total[2] += inc.dyaw_rad;
            if let Some(c) = checkpoints.iter().position(|&s| s == step) {
                run[c] = total;
            }
        }
    }
    for (c, steps) in checkpoints.iter().enumerate() {
        let distance_m = 0.2 * *steps as f64;
        for (component, sigma) in sigmas.iter().enumerate() {
            let values: Vec<f64> = sums.iter().map(|run| run[c][component]).collect();
            let (mean, variance) = mean_variance(&values);
            let expected = sigma * sigma * distance_m;
            assert!(
                (variance / expected - 1.0).abs() < 0.10,
                "component {component} at {distance_m} m: {variance} vs {expected}"
            );
            assert!(
                mean.abs() < 4.5 * (expected / runs as f64).sqrt(),
                "component {component}: mean {mean}"
            );
        }
    }
}

#[test]
fn turning_in_place_accumulates_noise() {
    // 20 turns of 0.1 rad on the spot count as 0.165 m × 2 rad = 0.33 m of travel.
    let runs = 4000;
    let config = DriftConfig::batslam(1.0);
    let travel_m = config.turn_equivalent_radius_m * 2.0;
    let mut heading = Vec::new();
    let mut forward = Vec::new();
    for seed in 0..runs {
        let mut model = DriftModel::new(&config, seed).expect("valid");
        let (mut h, mut f) = (0.0, 0.0);
        for _ in 0..20 {
            let inc = model.apply(Odometry {
                dx_m: 0.0,
                dy_m: 0.0,
                dyaw_rad: 0.1,
            });
            h += inc.dyaw_rad - 0.1;
            f += inc.dx_m;
        }
        heading.push(h);
        forward.push(f);
    }
    let (heading_mean, heading_variance) = mean_variance(&heading);
    let expected = config.heading_sigma_deg_per_sqrt_m.to_radians().powi(2) * travel_m;
    assert!(
        (heading_variance / expected - 1.0).abs() < 0.10,
        "{heading_variance} vs {expected}"
    );
    // No systematic heading bias without driving (the bias is per metre driven).
    assert!(
        heading_mean.abs() < 4.5 * (expected / runs as f64).sqrt(),
        "{heading_mean}"
    );
    let (_, forward_variance) = mean_variance(&forward);
    let expected = config.forward_sigma_m_per_sqrt_m.powi(2) * travel_m;
    assert!(
        (forward_variance / expected - 1.0).abs() < 0.10,
        "{forward_variance} vs {expected}"
    );
}

#[test]
fn wheel_radius_and_track_errors_act_at_the_wheels() {
    let g = geometry();
    // Odometry assumes a 1 % larger left wheel: it reports a clockwise turn of 0.01·D/T over D metres
    // and a 0.5 % longer path.
    let wheels_only = DriftConfig {
        bias_factor: 1.0,
        heading_bias_deg_per_m: 0.0,
        forward_scale_error: 0.0,
        ..DriftConfig::none()
    };
    let config = DriftConfig {
        left_wheel_radius_error: 0.01,
        ..wheels_only.clone()
    };
    let mut model = DriftModel::new(&config, 1).expect("valid");
    let (mut heading, mut length) = (0.0, 0.0);
    for _ in 0..100 {
        let inc = model.odometry_from_ticks([1000, 1000], &g);
        heading += inc.dyaw_rad;
        length += arc_length_m(&inc);
    }
    let distance_m = 100.0 * g.wheel_travel_m([1000, 1000])[0];
    assert!(
        (heading + 0.01 * distance_m / TRACK_M).abs() < 1e-12,
        "{heading}"
    );
    assert!((length - 1.005 * distance_m).abs() < 1e-9, "{length}");

    // Odometry assumes a 10 % wider track: turns in place read 1/1.1 of the truth.
    let config = DriftConfig {
        track_error: 0.1,
        ..wheels_only
    };
    let mut model = DriftModel::new(&config, 1).expect("valid");
    let inc = model.odometry_from_ticks([-1000, 1000], &g);
    let clean = diff_drive_increment([-1000, 1000], TICKS, [RADIUS_M; 2], TRACK_M);
    assert!((inc.dyaw_rad - clean.dyaw_rad / 1.1).abs() < 1e-15);
}

#[test]
fn the_bias_factor_scales_the_wheel_errors_and_b_zero_is_calibrated() {
    let g = geometry();
    let wheel_config = |b: f64| DriftConfig {
        bias_factor: b,
        heading_bias_deg_per_m: 0.0,
        forward_scale_error: 0.0,
        left_wheel_radius_error: 0.01,
        track_error: 0.1,
        ..DriftConfig::none()
    };
    // b = 0: the clean odometry of the ticks, bit for bit.
    let mut model = DriftModel::new(&wheel_config(0.0), 1).expect("valid");
    for ticks in [[1000, 1000], [-1000, 1000], [1500, 1200]] {
        assert_eq!(model.odometry_from_ticks(ticks, &g), g.increment(ticks));
    }
    // b = 0.5: half the left-wheel error, a clockwise turn of 0.005·D/T over D metres.
    let mut model = DriftModel::new(&wheel_config(0.5), 1).expect("valid");
    let heading: f64 = (0..100)
        .map(|_| {
            let inc = model.odometry_from_ticks([1000, 1000], &g);
            inc.dyaw_rad
        })
        .sum();
    let distance_m = 100.0 * g.wheel_travel_m([1000, 1000])[0];
    // Both errors at half size: left travel × 1.005, track × 1.05, so Δθ = −0.005·D/(1.05·T).
    let expected = -0.005 * distance_m / (TRACK_M * 1.05);
    assert!(
        (heading - expected).abs() < 1e-12,
        "{heading} vs {expected}"
    );
    // Spinning on the spot: (d + 1.005·d)/(1.05·T).
    let mut model = DriftModel::new(&wheel_config(0.5), 1).expect("valid");
    let inc = model.odometry_from_ticks([-1000, 1000], &g);
    let wheel_m = g.wheel_travel_m([1000, 1000])[0];
    let turn = wheel_m * (1.0 + 1.005) / (TRACK_M * 1.05);
    assert!(
        (inc.dyaw_rad - turn).abs() < 1e-12,
        "{} vs {turn}",
        inc.dyaw_rad
    );
}

#[test]
fn the_noise_factor_scales_the_random_walk_and_the_slip_rate() {
    let base = DriftConfig::batslam(0.0);
    let twice = DriftConfig {
        noise_factor: 2.0,
        ..base.clone()
    };
    let (mut one, mut two) = (
        DriftModel::new(&base, 4).expect("valid"),
        DriftModel::new(&twice, 4).expect("valid"),
    );
    for _ in 0..200 {
        let clean = straight(0.15);
        let (a, b) = (one.apply(clean), two.apply(clean));
        assert!(((b.dx_m - clean.dx_m) - 2.0 * (a.dx_m - clean.dx_m)).abs() < 1e-15);
        assert!((b.dy_m - 2.0 * a.dy_m).abs() < 1e-15);
        assert!((b.dyaw_rad - 2.0 * a.dyaw_rad).abs() < 1e-15);
    }
    // Noise factor 0: no noise and no slip, whatever the slip rate.
    let quiet = DriftConfig {
        noise_factor: 0.0,
        slip_rate_per_m: 5.0,
        ..DriftConfig::batslam(0.0)
    };
    let mut model = DriftModel::new(&quiet, 4).expect("valid");
    let g = geometry();
    for _ in 0..100 {
        assert_eq!(
            model.odometry_from_ticks([1500, 1500], &g),
            g.increment([1500, 1500])
        );
    }
    assert!(!quiet.acts_at_the_wheels());
    let err = DriftModel::new(
        &DriftConfig {
            noise_factor: -1.0,
            ..DriftConfig::default()
        },
        0,
    )
    .expect_err("negative noise factor");
    assert!(err.to_string().starts_with("drift.noise_factor:"), "{err}");
}

#[test]
fn a_mirrored_replicate_negates_the_noise_and_keeps_the_bias() {
    let config = DriftConfig::batslam(1.0);
    let (first, seed_a) = antithetic_replicate(&config, 7, 4);
    let (mirror, seed_b) = antithetic_replicate(&config, 7, 5);
    assert_eq!(
        (seed_a, seed_b, first.mirror_noise, mirror.mirror_noise),
        (9, 9, false, true)
    );
    let clean = straight(0.15);
    let bias = DriftModel::new(
        &DriftConfig {
            noise_factor: 0.0,
            ..config.clone()
        },
        0,
    )
    .expect("valid")
    .apply(clean);
    let (mut a, mut b) = (
        DriftModel::new(&first, seed_a).expect("valid"),
        DriftModel::new(&mirror, seed_b).expect("valid"),
    );
    for _ in 0..100 {
        let (x, y) = (a.apply(clean), b.apply(clean));
        // The pair's mean is the noise-free drift.
        assert!((0.5 * (x.dx_m + y.dx_m) - bias.dx_m).abs() < 1e-15);
        assert!((0.5 * (x.dy_m + y.dy_m) - bias.dy_m).abs() < 1e-15);
        assert!((0.5 * (x.dyaw_rad + y.dyaw_rad) - bias.dyaw_rad).abs() < 1e-15);
        assert_ne!(x, y);
    }
}

#[test]
fn recorded_increments_drift_like_the_ticks_they_came_from() {
    // With wheel errors and slip, drifting the increments of ticks equals drifting the ticks, with the
    // same seed; without wheel terms it is apply() of the increment.
    let g = geometry();
    let config = DriftConfig {
        left_wheel_radius_error: 0.01,
        right_wheel_radius_error: -0.004,
        track_error: 0.03,
        slip_rate_per_m: 0.3,
        bias_factor: 1.0,
        ..DriftConfig::default()
    };
    let ticks = |k: i64| [1500 + 37 * (k % 5), 1600 - 53 * (k % 3)];
    let (mut from_ticks, mut from_increments) = (
        DriftModel::new(&config, 8).expect("valid"),
        DriftModel::new(&config, 8).expect("valid"),
    );
    for k in 0..500 {
        let a = from_ticks.odometry_from_ticks(ticks(k), &g);
        let b = from_increments.odometry_from_increment(g.increment(ticks(k)), TRACK_M);
        assert!((a.dx_m - b.dx_m).abs() < 1e-12, "step {k}: {a:?} vs {b:?}");
        assert!((a.dy_m - b.dy_m).abs() < 1e-12, "step {k}: {a:?} vs {b:?}");
        assert!(
            (a.dyaw_rad - b.dyaw_rad).abs() < 1e-12,
            "step {k}: {a:?} vs {b:?}"
        );
    }
    // Without wheel terms the track is not needed: apply() of the increment itself.
    let plain = DriftConfig::batslam(1.0);
    let (mut a, mut b) = (
        DriftModel::new(&plain, 3).expect("valid"),
        DriftModel::new(&plain, 3).expect("valid"),
    );
    assert_eq!(
        a.odometry_from_increment(straight(0.2), f64::NAN),
        b.apply(straight(0.2))
    );
}

#[test]
fn datasets_without_ticks_drift_their_recorded_increments() {
    let mut dataset = small_dataset();
    for (k, frame) in dataset.frames.iter_mut().enumerate() {
        frame.wheel_ticks = None;
        frame.odometry = straight(0.1 + 0.01 * k as f64);
    }
    let config = DriftConfig::batslam(1.0);
    let drifted = reapply_drift(&dataset, &config, 5).expect("no ticks needed");
    let mut model = DriftModel::new(&config, 5).expect("valid");
    for (frame, original) in drifted.frames.iter().zip(&dataset.frames) {
        assert_eq!(frame.odometry, model.apply(original.odometry));
    }
    assert_eq!(
        drifted.header.provenance["drift"]["odometry"],
        "recorded increments drifted"
    );
    // Wheel-level errors need the track; a non-finite increment is named.
    dataset.header.track_m = 0.0;
    let at_the_wheels = DriftConfig {
        bias_factor: 1.0,
        track_error: 0.01,
        ..DriftConfig::none()
    };
    let err = reapply_drift(&dataset, &at_the_wheels, 0).expect_err("no track");
    assert!(
        matches!(&err, DriftError::Header { field, .. } if field == "track_m"),
        "{err}"
    );
    assert!(reapply_drift(&dataset, &config, 0).is_ok());
    dataset.frames[3].odometry.dyaw_rad = f64::NAN;
    let err = reapply_drift(&dataset, &config, 0).expect_err("NaN increment");
    assert!(matches!(err, DriftError::BadOdometry { index: 3 }), "{err}");
}

#[test]
fn slip_bursts_over_report_distance_at_the_configured_rate() {
    // λ = 0.2 bursts/m of 0.5 m each: the fraction of distance under slip is λD/(1 + λD) = 1/11.
    // The slipping wheel reports f/(1 − f) = 25 % extra; the path length gains half of that.
    let config = DriftConfig {
        slip_rate_per_m: 0.2,
        slip_duration_m: 0.5,
        slip_fraction: 0.2,
        ..DriftConfig::none()
    };
    let g = geometry();
    let mut model = DriftModel::new(&config, 11).expect("valid");
    let steps = 50_000;
    let step_m = g.wheel_travel_m([1607, 1607])[0];
    let (mut length, mut left_turn, mut right_turn) = (0.0, 0.0, 0.0);
    for _ in 0..steps {
        let inc = model.odometry_from_ticks([1607, 1607], &g);
        length += arc_length_m(&inc);
        if inc.dyaw_rad > 0.0 {
            left_turn += inc.dyaw_rad;
        } else {
            right_turn -= inc.dyaw_rad;
        }
    }
    let distance_m = steps as f64 * step_m;
    let slipping_fraction = 0.2 * 0.5 / (1.0 + 0.2 * 0.5);
    let expected_extra_m = distance_m * slipping_fraction * 0.25 / 2.0;
    // About 900 bursts: the renewal count's relative standard error is 3 %; 12 % is 4 of them.
    assert!(
        ((length - distance_m) / expected_extra_m - 1.0).abs() < 0.12,
        "{} vs {expected_extra_m}",
        length - distance_m
    );
    // Either wheel slips about half the time (binomial over ~900 bursts: 20 % is over 4 standard errors).
    let expected_turn = distance_m * slipping_fraction * 0.25 / TRACK_M / 2.0;
    assert!(
        (left_turn / expected_turn - 1.0).abs() < 0.2,
        "{left_turn} vs {expected_turn}"
    );
    assert!(
        (right_turn / expected_turn - 1.0).abs() < 0.2,
        "{right_turn} vs {expected_turn}"
    );
}

fn small_dataset() -> Dataset {
    let header = DatasetHeader {
        format_version: 1,
        sensors: Vec::new(),
        mounts: Vec::new(),
        ticks_per_revolution: TICKS,
        wheel_radius_m: RADIUS_M,
        track_m: TRACK_M,
        provenance: serde_json::json!({ "world": "hall" }),
        storage: Default::default(),
    };
    let ticks: [[i64; 2]; 6] = [
        [100, 120],
        [1100, 1120],
        [2100, 2120],
        [2600, 3620],
        [2000, 4220],
        [1000, 3220],
    ];
    let frames = ticks
        .iter()
        .enumerate()
        .map(|(k, t)| Frame {
            index: k as u64,
            time_s: 0.5 * k as f64,
            odometry: Odometry {
                dx_m: 99.0,
                dy_m: 99.0,
                dyaw_rad: 99.0,
            },
            wheel_ticks: Some(*t),
            ground_truth: Some(Pose2 {
                x_m: k as f64,
                y_m: 0.0,
                yaw_rad: 0.0,
            }),
            mount_poses: Vec::new(),
            echoes: vec![EchoBlock {
                channels: 1,
                samples: 2,
                data: vec![k as f32, 2.0],
            }],
        })
        .collect();
    Dataset { header, frames }
}

#[test]
fn reapply_drift_recomputes_odometry_from_the_ticks() {
    let dataset = small_dataset();
    let clean = reapply_drift(&dataset, &DriftConfig::none(), 0).expect("valid");
    let mut previous = [0i64; 2];
    for (frame, original) in clean.frames.iter().zip(&dataset.frames) {
        let ticks = original.wheel_ticks.expect("ticks");
        let delta = [ticks[0] - previous[0], ticks[1] - previous[1]];
        assert_eq!(
            frame.odometry,
            diff_drive_increment(delta, TICKS, [RADIUS_M; 2], TRACK_M),
            "frame {}",
            frame.index
        );
        assert_eq!(
            (&frame.echoes, frame.ground_truth, frame.wheel_ticks),
            (
                &original.echoes,
                original.ground_truth,
                original.wheel_ticks
            )
        );
        previous = ticks;
    }
    assert_eq!(clean.header.provenance["world"], "hall");
    assert_eq!(clean.header.provenance["drift"]["seed"], 0);

    let drifted = reapply_drift(&dataset, &DriftConfig::batslam(1.0), 5).expect("valid");
    assert_eq!(
        drifted,
        reapply_drift(&dataset, &DriftConfig::batslam(1.0), 5).expect("valid")
    );
    assert_ne!(drifted.frames[1].odometry, clean.frames[1].odometry);
    assert_eq!(
        drifted.header.provenance["drift"]["config"]["bias_factor"],
        1.0
    );
}

#[test]
fn reapply_drift_names_what_is_missing() {
    let mut dataset = small_dataset();
    dataset.frames[2].wheel_ticks = None;
    let err = reapply_drift(&dataset, &DriftConfig::default(), 0).expect_err("no ticks");
    assert!(
        matches!(err, DriftError::MissingTicks { index: 2 }),
        "{err}"
    );
    assert!(err.to_string().starts_with("frame 2:"), "{err}");

    let mut dataset = small_dataset();
    dataset.header.track_m = 0.0;
    let err = reapply_drift(&dataset, &DriftConfig::default(), 0).expect_err("no track");
    assert!(
        matches!(&err, DriftError::Header { field, .. } if field == "track_m"),
        "{err}"
    );
    dataset.header.track_m = TRACK_M;
    dataset.header.ticks_per_revolution = 0;
    let err = reapply_drift(&dataset, &DriftConfig::default(), 0)
        .expect_err("no ticks per revolution");
    assert!(
        matches!(&err, DriftError::Header { field, .. } if field == "ticks_per_revolution"),
        "{err}"
    );

    let mut dataset = small_dataset();
    dataset.frames[0].wheel_ticks = Some([i64::MIN, 0]);
    dataset.frames[1].wheel_ticks = Some([i64::MAX, 0]);
    let err = reapply_drift(&dataset, &DriftConfig::default(), 0).expect_err("overflow");
    assert!(
        matches!(err, DriftError::BadTicks { index: 1, .. }),
        "{err}"
    );

    let bad = DriftConfig {
        bias_factor: f64::NAN,
        ..DriftConfig::default()
    };
    assert!(matches!(
        reapply_drift(&small_dataset(), &bad, 0),
        Err(DriftError::InvalidConfig { .. })
    ));
}
