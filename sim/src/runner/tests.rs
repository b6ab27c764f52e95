use super::*;
use crate::controllers::RouteFollowerConfig;
use crate::drift::DriftConfig;
use crate::fixtures;
use crate::odometry::arc_increment;
use crate::scenario::{KidnapConfig, PoseConfig, SamplingConfig, StopConfig};

/// A scenario without sensors or drift on the fixture room's 20 m loop, one lap.
fn loop_scenario() -> Scenario {
    let mut s = Scenario { world: "open-room".into(), robot: "pioneer-like".into(), ..Scenario::default() };
    s.sensors.clear();
    s.drift = DriftConfig::none();
    s.controller.route =
        RouteFollowerConfig { route: "loop20".into(), laps: 1, reverse_laps: 0, ..Default::default() };
    s.stop = StopConfig { duration_s: Some(300.0), ..StopConfig::default() };
    s.sampling = SamplingConfig { every_m: Some(0.1), every_s: None, every_turn_deg: Some(5.0) };
    s
}

fn pose_error(a: Pose2, b: Pose2) -> (f64, f64) {
    ((a.x_m - b.x_m).hypot(a.y_m - b.y_m), wrap_angle_rad(a.yaw_rad - b.yaw_rad))
}

#[test]
fn odometry_without_drift_matches_ground_truth_over_a_20_m_loop() {
    // Direct loop: exact wheel angles vs. encoder ticks vs. ground truth, so slip and quantisation
    // are measured separately.
    let world = fixtures::open_room();
    let robot = fixtures::pioneer_like();
    let s = loop_scenario();
    let start = start_pose(&s, &world).expect("route start");
    let mut physics = RobotPhysics::new(&world, &robot, &s.physics, start).expect("physics");
    let mut controller = build_controller(&s, &world, &robot, start).expect("controller");
    let mut limiter = DriveLimiter::new(&s.motion, &robot);
    let encoder = Encoder::new(&s.encoder).expect("encoder");
    let n = s.encoder.ticks_per_revolution;
    let (r, b) = (robot.wheel_radius_m, robot.track_m);
    let (mut from_angles, mut from_ticks) = (start, start);
    let (mut last_angles, mut last_ticks) = ([0.0; 2], [0i64; 2]);
    let mut path_m = 0.0;
    let mut last = start;
    let mut step = 0u64;
    let mut command = Default::default();
    while !controller.finished() && physics.time_s() < 200.0 {
        if step.is_multiple_of(10) {
            command = controller.command(&Observation {
                time_s: physics.time_s(),
                pose: physics.chassis_pose(),
                distance_m: 0.0,
                ranges_m: &[],
            });
        }
        let (left, right) = limiter.wheel_speeds(command, physics.dt_s());
        physics.set_wheel_speeds(left, right);
        physics.step();
        step += 1;
        let gt = physics.chassis_pose();
        path_m += (gt.x_m - last.x_m).hypot(gt.y_m - last.y_m);
        last = gt;
        let angles = physics.wheel_angles();
        from_angles = from_angles.moved_by(&arc_increment((angles[0] - last_angles[0]) * r, (angles[1] - last_angles[1]) * r, b));
        last_angles = angles;
        if step.is_multiple_of(25) {
            // Ticks at 10 Hz, like frames.
            let ticks = encoder.ticks_pair(angles).expect("ticks");
            from_ticks = from_ticks.moved_by(&crate::odometry::diff_drive_increment(
                    [ticks[0] - last_ticks[0], ticks[1] - last_ticks[1]],
                    n,
                    [r, r],
                    b,
                ));
            last_ticks = ticks;
        }
    }
    let ticks = encoder.ticks_pair(physics.wheel_angles()).expect("ticks");
    from_ticks = from_ticks.moved_by(&crate::odometry::diff_drive_increment([ticks[0] - last_ticks[0], ticks[1] - last_ticks[1]], n, [r, r], b));
    assert!(controller.finished(), "the lap was not completed in 200 s");
    let gt = physics.chassis_pose();
    let (slip_m, slip_rad) = pose_error(from_angles, gt);
    let (quant_m, quant_rad) = pose_error(from_ticks, from_angles);
    let (total_m, total_rad) = pose_error(from_ticks, gt);
    let rolled_m = 0.5 * (physics.wheel_angles()[0] + physics.wheel_angles()[1]) * r;
    let wheel_turn_rad = (physics.wheel_angles()[1] - physics.wheel_angles()[0]) * r / b;
    let true_turn_rad = wrap_angle_rad(gt.yaw_rad - start.yaw_rad) + std::f64::consts::TAU;
    // Quantisation bound: each frame's heading is off by at most 2 ticks / track, so position by at
    // most that times the path; heading itself telescopes to within 2 ticks.
    let tick_m = std::f64::consts::TAU * r / n as f64;
    let quant_bound_rad = 2.0 * tick_m / b;
    let quant_bound_m = quant_bound_rad * path_m + 2.0 * tick_m;
    println!(
        "20 m loop: path {path_m:.3} m, wheels rolled {rolled_m:.3} m (longitudinal slip {:+.3} %), \
             turned {:.3}° by the wheels vs {:.3}° true (yaw slip {:+.3} %); \
             odometry from exact wheel angles off by {:.1} mm / {:.3}°; quantisation adds {:.2} mm / {:.4}° \
             (bound {:.2} mm / {:.4}°); total {:.1} mm / {:.3}°",
        100.0 * (rolled_m - path_m) / path_m,
        wheel_turn_rad.to_degrees(),
        true_turn_rad.to_degrees(),
        100.0 * (wheel_turn_rad - true_turn_rad) / true_turn_rad,
        slip_m * 1e3,
        slip_rad.to_degrees(),
        quant_m * 1e3,
        quant_rad.to_degrees(),
        quant_bound_m * 1e3,
        quant_bound_rad.to_degrees(),
        total_m * 1e3,
        total_rad.to_degrees()
    );
    // Pure pursuit cuts the corners of the 20 m rectangle a little.
    assert!((path_m - 20.0).abs() < 1.0, "path {path_m}");
    assert!(quant_m <= quant_bound_m && quant_rad.abs() <= quant_bound_rad + 1e-12);
    // Slip: the wheels roll within 0.5 % of the path and turn within 0.5 % of the true turn; what
    // odometry gets wrong beyond quantisation is that slip (exact wheel angles, same integration).
    assert!((rolled_m - path_m).abs() < 0.005 * path_m, "longitudinal slip {} m", rolled_m - path_m);
    assert!(
        (wheel_turn_rad - true_turn_rad).abs() < 0.005 * true_turn_rad,
        "yaw slip {} rad",
        wheel_turn_rad - true_turn_rad
    );
    assert!((slip_rad - wrap_angle_rad(from_angles.yaw_rad - gt.yaw_rad)).abs() < 1e-12);
    assert!(total_m < 0.01 * path_m, "odometry off by {total_m} m after {path_m} m");
    assert!(total_rad.abs() < 1.5f64.to_radians());
}

#[test]
fn runner_odometry_without_drift_follows_ground_truth() {
    let s = loop_scenario();
    let mut fractions = Vec::new();
    let summary =
        ScenarioRun::new(&s).world(&fixtures::open_room()).robot(&fixtures::pioneer_like()).progress(&mut |p| fractions.push(p.fraction)).run()
            .expect("run");
    assert!(summary.controller_done && summary.stop_reason == StopReason::ControllerDone);
    assert!((summary.laps_done - 1.0).abs() < 1e-9);
    // Progress follows the route, which ends the run well before its 300 s limit.
    let last = *fractions.last().expect("progress reported");
    assert!(last > 0.9 && fractions.windows(2).all(|w| w[0] <= w[1]), "progress {last} at the end of the route");
    let last = summary.frames as usize - 1;
    let (e_m, e_rad) = pose_error(summary.odometry_poses[last], summary.ground_truth[last]);
    println!(
        "runner, 20 m loop, no drift: {} frames, odometry end error {:.1} mm / {:.3}°",
        summary.frames,
        e_m * 1e3,
        e_rad.to_degrees()
    );
    assert!(e_m < 0.2 && e_rad.abs() < 1.5f64.to_radians());
    assert!(summary.min_clearance_m >= 0.0);
    let ds = summary.dataset.expect("in memory");
    assert_eq!(ds.frames.len() as u64, summary.frames);
    assert_eq!(ds.frames[0].odometry, Odometry::default());
    assert_eq!(ds.frames[0].wheel_ticks, Some([0, 0]));
    // Frames every 0.1 m or 5°: consecutive ground-truth poses are never far apart.
    for w in summary.ground_truth.windows(2) {
        assert!(pose_error(w[0], w[1]).0 < 0.1 + 0.01);
    }
}

#[test]
fn runner_odometry_carries_the_configured_drift_bias() {
    // A straight 8.8 m drive, run twice with the same seed: without drift, and with BatSLAM 2.0's
    // systematic terms at b = 1 (heading bias 0.6°/m, scale error 2 %) and no noise. Physics does not
    // see the drift, so the difference of the two odometries is the drift alone.
    let mut spec = fixtures::room("straight", 12.0, 4.0, 2.5);
    spec.add_route("line", &[[1.0, 2.0], [10.0, 2.0]], false);
    let world = spec.build().expect("world");
    let robot = fixtures::pioneer_like();
    let mut s = loop_scenario();
    s.controller.route =
        RouteFollowerConfig { route: "line".into(), laps: 1, reverse_laps: 0, ..Default::default() };
    let clean = ScenarioRun::new(&s).world(&world).robot(&robot).run().expect("clean run");
    s.drift = DriftConfig { bias_factor: 1.0, ..DriftConfig::none() };
    let drifted = ScenarioRun::new(&s).world(&world).robot(&robot).run().expect("drifted run");
    assert_eq!(clean.ground_truth, drifted.ground_truth, "drift must not change the physics");
    let (cf, df) = (&clean.dataset.expect("memory").frames, &drifted.dataset.expect("memory").frames);
    let arc = |o: &Odometry| crate::odometry::arc_length_m(o);
    let clean_m: f64 = cf.iter().map(|f| arc(&f.odometry)).sum();
    let drifted_m: f64 = df.iter().map(|f| arc(&f.odometry)).sum();
    let heading_drift: f64 = df.iter().zip(cf).map(|(d, c)| d.odometry.dyaw_rad - c.odometry.dyaw_rad).sum();
    let expected = 0.6f64.to_radians() * clean_m;
    println!(
        "straight {clean_m:.3} m at b = 1: heading drift {:.4}° (expected {:.4}°), distance ×{:.5} (expected ×1.02)",
        heading_drift.to_degrees(), expected.to_degrees(), drifted_m / clean_m
    );
    assert!(clean_m > 8.0);
    assert!((heading_drift - expected).abs() < 1e-3 * expected, "heading drift {heading_drift} vs {expected}");
    assert!((drifted_m / clean_m - 1.02).abs() < 1e-4, "scale {}", drifted_m / clean_m);
}

#[test]
fn recorded_ticks_redrifted_with_the_seed_reproduce_the_recorded_odometry() {
    let mut s = loop_scenario();
    s.drift = DriftConfig { slip_rate_per_m: 0.2, left_wheel_radius_error: 0.003, ..DriftConfig::default() };
    s.stop = StopConfig { duration_s: Some(20.0), ..StopConfig::default() };
    let run =
        ScenarioRun::new(&s).world(&fixtures::open_room()).robot(&fixtures::pioneer_like()).run().expect("run");
    let dataset = run.dataset.expect("memory");
    let again = crate::drift::reapply_drift(&dataset, &s.drift, s.seed).expect("re-drift");
    for (a, b) in dataset.frames.iter().zip(&again.frames) {
        assert_eq!(a.odometry, b.odometry, "frame {}", a.index);
    }
    let other = crate::drift::reapply_drift(&dataset, &s.drift, s.seed + 1).expect("re-drift");
    assert!(dataset.frames.iter().zip(&other.frames).any(|(a, b)| a.odometry != b.odometry));
}

#[test]
fn kidnaps_move_the_robot_without_telling_odometry() {
    let mut s = loop_scenario();
    s.kidnaps.push(KidnapConfig {
        at_time_s: Some(5.0),
        by: Some(PoseConfig { x_m: 0.0, y_m: 0.0, yaw_deg: 90.0 }),
        ..Default::default()
    });
    s.stop = StopConfig { duration_s: Some(12.0), ..StopConfig::default() };
    let summary =
        ScenarioRun::new(&s).world(&fixtures::open_room()).robot(&fixtures::pioneer_like()).run().expect("run");
    assert_eq!(summary.kidnaps_done, 1);
    let i = summary.frame_times_s.iter().position(|&t| t > 5.0).expect("a frame after the kidnap");
    let (_, gt_turn) = pose_error(summary.ground_truth[i], summary.ground_truth[i - 1]);
    let (_, odo_turn) = pose_error(summary.odometry_poses[i], summary.odometry_poses[i - 1]);
    assert!((gt_turn.abs() - std::f64::consts::FRAC_PI_2).abs() < 0.1, "ground truth turned {gt_turn}");
    assert!(odo_turn.abs() < 0.1, "odometry saw the kidnap: {odo_turn}");
    // Into a wall: refused with the kidnap's field path.
    let mut s = loop_scenario();
    s.kidnaps.push(KidnapConfig {
        at_time_s: Some(1.0),
        to: Some(PoseConfig { x_m: 12.0, y_m: 5.0, yaw_deg: 0.0 }),
        ..Default::default()
    });
    let err = ScenarioRun::new(&s).world(&fixtures::open_room()).robot(&fixtures::pioneer_like()).run()
        .expect_err("refused");
    assert!(err.to_string().contains("kidnaps[0]: target (12.000, 5.000) overlaps a solid"), "{err}");
}

#[test]
fn bad_inputs_are_errors_naming_the_field() {
    let world = fixtures::open_room();
    let robot = fixtures::pioneer_like();
    let run =
        |s: &Scenario| ScenarioRun::new(s).world(&world).robot(&robot).run().expect_err("rejected").to_string();
    // Start and kidnap targets outside the world's bounds are refused, naming the field.
    let mut s = loop_scenario();
    s.start = Some(crate::scenario::PoseConfig { x_m: 500.0, y_m: 2.0, yaw_deg: 0.0 });
    let e = run(&s);
    assert!(e.contains("start: the robot's start (500, 2) is outside world"), "{e}");
    let mut s = loop_scenario();
    s.kidnaps.push(crate::scenario::KidnapConfig {
        at_time_s: Some(0.5),
        at_distance_m: None,
        to: Some(crate::scenario::PoseConfig { x_m: -40.0, y_m: 2.0, yaw_deg: 0.0 }),
        by: None,
    });
    let e = run(&s);
    assert!(e.contains("kidnaps[0]: target (-40, 2) is outside world"), "{e}");
    let mut s = loop_scenario();
    s.world = "atlantis".into();
    let e = ScenarioRun::new(&s).run().expect_err("unknown world").to_string();
    assert!(e.starts_with("defaults: world: \"atlantis\" is neither a bundled world"), "{e}");
    let mut s = loop_scenario();
    s.world = "office".into();
    s.robot = "r2d2".into();
    let e = ScenarioRun::new(&s).run().expect_err("unknown robot").to_string();
    assert!(e.starts_with("defaults: robot: \"r2d2\" is neither a bundled robot"), "{e}");
    let mut s = loop_scenario();
    s.controller.route.route = "nowhere".into();
    assert!(run(&s).contains("controller.route.route: world open-room has no route \"nowhere\""));
    let mut s = loop_scenario();
    s.start = Some(PoseConfig { x_m: 0.05, y_m: 5.0, yaw_deg: 0.0 });
    assert!(run(&s).contains("start: the robot at (0.050, 5.000) overlaps a solid"));

    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("cmd.csv"), "t_s,v_m_s,omega_rad_s\n0,0.2,0\n1,fast,0\n").expect("write");
    let text = "world = \"open-room\"\n[controller]\nkind = \"replay\"\n[controller.replay]\nfile = \"cmd.csv\"\n";
    let path = dir.path().join("s.toml");
    let mut s = Scenario::from_toml_str(text, &path.display().to_string()).expect("valid scenario");
    s.sensors.clear();
    let e = run(&s);
    assert!(
        e.contains("controller.replay.file") && e.contains("cmd.csv:3: v_m_s: \"fast\" is not a finite number"),
        "{e}"
    );
    s.controller.replay.file = "missing.csv".into();
    assert!(run(&s).contains("controller.replay.file: cannot read"), "{}", run(&s));

    let mut s = loop_scenario();
    s.sensors.push(crate::scenario::SensorSpec { preset: "lidar".into(), ..Default::default() });
    assert!(run(&s).contains("sensors[0].preset: unknown sensor preset \"lidar\""), "{}", run(&s));
    let mut s = loop_scenario();
    let mut overrides = toml::Table::new();
    overrides.insert("fs_hz".into(), toml::Value::Float(-1.0));
    s.sensors.push(crate::scenario::SensorSpec { preset: "batslam-sonar".into(), overrides, ..Default::default() });
    assert!(run(&s).contains("sensors[0].overrides"), "{}", run(&s));
    let mut s = loop_scenario();
    let mut overrides = toml::Table::new();
    overrides.insert("sample_rate".into(), toml::Value::Float(1.0));
    s.sensors.push(crate::scenario::SensorSpec { preset: "batslam-sonar".into(), overrides, ..Default::default() });
    assert!(run(&s).contains("sensors[0].overrides") && run(&s).contains("sample_rate"), "{}", run(&s));
    let mut s = loop_scenario();
    s.sensors.push(crate::scenario::SensorSpec {
        preset: "batslam-sonar".into(),
        emitter_mount: "nose".into(),
        ..Default::default()
    });
    assert!(run(&s).contains("sensors[0].emitter_mount: robot pioneer-like has no mount \"nose\""), "{}", run(&s));
}

#[test]
fn scenario_overrides_can_swap_a_pattern_for_a_measured_grid_beside_the_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let mut grid = String::from("azimuth_deg,elevation_deg,frequency_hz,gain_db\n");
    for f in [4.0e9, 10.0e9] {
        for el in [-45.0, 45.0] {
            for az in [-90.0, 0.0, 90.0] {
                grid.push_str(&format!("{az},{el},{f},{}\n", if az == 0.0 { 6.0 } else { -4.0 }));
            }
        }
    }
    std::fs::write(dir.path().join("grid.csv"), grid).unwrap();
    let mut s = loop_scenario();
    s.base_dir = Some(dir.path().to_path_buf());
    let overrides: toml::Table =
        toml::from_str("emitter = { pattern = { kind = \"measured\", file = \"grid.csv\", outside_gain_db = -30.0 } }")
            .unwrap();
    s.sensors.push(crate::scenario::SensorSpec { preset: "x2-radar".into(), overrides, ..Default::default() });
    // The preset's beam table is replaced whole (its fields would not fit a measured pattern) and the
    // grid is found beside the scenario, not in the working directory.
    let config = sensor_config(&s, 0).expect("a measured emitter pattern");
    let expected =
        echoslam_sensors::pattern::PatternConfig::Measured { file: dir.path().join("grid.csv"), outside_gain_db: -30.0 };
    assert_eq!(config.emitter.pattern, expected);
    config.validate().expect("the grid covers the pulses");
}
