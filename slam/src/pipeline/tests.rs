use super::*;
use crate::dataset::Odometry;

/// A circle of 12 m circumference at 0.1 m per frame; the template is a smooth function of the
/// true position, so laps revisit the same templates.
fn input(i: usize) -> (Frame, Template) {
    let circumference_m = 12.0;
    let radius = circumference_m / std::f64::consts::TAU;
    let angle = 0.1 * i as f64 / radius;
    let (x, y) = (radius * angle.cos(), radius * angle.sin());
    let values = (0..32)
        .map(|j| {
            let f = 0.7 + 0.13 * j as f64;
            ((f * x + 0.3 * j as f64).sin() * (f * y - 0.2 * j as f64).cos()) as f32
        })
        .collect();
    let odometry = Odometry { dx_m: 0.102, dy_m: 0.0, dyaw_rad: 0.1 / radius + 0.002 };
    (frame_at(i, odometry), Template { values })
}

/// Frame `i` of a synthetic run at 10 frames a second, with its odometry and no echoes.
fn frame_at(i: usize, odometry: Odometry) -> Frame {
    Frame {
        index: i as u64,
        time_s: 0.1 * i as f64,
        odometry,
        wheel_ticks: None,
        ground_truth: None,
        mount_poses: vec![],
        echoes: vec![],
    }
}

fn run(slam: &mut Slam, frames: std::ops::Range<usize>) -> Vec<Estimate> {
    frames
        .map(|i| {
            let (f, t) = input(i);
            slam.step_with_template(&f, &t).unwrap()
        })
        .collect()
}

#[test]
fn nan_odometry_is_an_error_naming_the_frame() {
    let mut slam = Slam::for_templates(&SlamConfig::default()).unwrap();
    run(&mut slam, 0..3);
    let (mut f, t) = input(3);
    f.odometry.dyaw_rad = f64::NAN;
    let err = slam.step_with_template(&f, &t).unwrap_err();
    assert!(matches!(err, SlamError::BadFrame { index: 3, .. }), "{err}");
    assert!(err.to_string().contains("odometry.dyaw_rad"), "{err}");
    // Time running backwards is refused too.
    let (mut f, t) = input(4);
    f.time_s = 0.0;
    assert!(matches!(slam.step_with_template(&f, &t), Err(SlamError::BadFrame { index: 4, .. })));
    // A non-finite template value as well.
    let (f, mut t) = input(4);
    t.values[5] = f32::NAN;
    assert!(matches!(slam.step_with_template(&f, &t), Err(SlamError::BadFrame { index: 4, .. })));
}

#[test]
fn step_without_a_front_end_is_a_config_error() {
    let mut slam = Slam::for_templates(&SlamConfig::default()).unwrap();
    let (f, _) = input(0);
    assert!(matches!(slam.step(&f), Err(SlamError::Config { .. })));
}

#[test]
fn same_input_gives_the_same_output() {
    let mut config = SlamConfig::default();
    config.multi_em.enabled = true;
    let mut a = Slam::for_templates(&config).unwrap();
    let mut b = Slam::for_templates(&config).unwrap();
    assert_eq!(run(&mut a, 0..400), run(&mut b, 0..400));
    assert_eq!(a.map(), b.map());
    assert_eq!(a.pose_cell_activity().1, b.pose_cell_activity().1);
}

#[test]
fn save_and_load_continue_identically() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("state.json");
    let mut config = SlamConfig::default();
    config.multi_em.enabled = true;
    let mut original = Slam::for_templates(&config).unwrap();
    run(&mut original, 0..150);
    original.save(&path).unwrap();
    let mut restored = Slam::load(&path).unwrap();
    assert_eq!(original.map(), restored.map());
    assert_eq!(run(&mut original, 150..300), run(&mut restored, 150..300));
    assert_eq!(original.map(), restored.map());
    assert_eq!(original.template_sharing(), restored.template_sharing());
    // No temporary file is left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("state.json")]);
}

#[test]
fn averaged_frames_are_matched_and_stored_as_their_mean_and_survive_a_save() {
    // Templates far apart (one-hot, × 100) are each new, so the store holds every average.
    let one_hot = |i: usize| Template { values: (0..8).map(|j| if j == i % 8 { 100.0 } else { 0.0 }).collect() };
    let mut config = SlamConfig::default();
    config.views.frames_averaged = 3;
    let odometry = Odometry { dx_m: 0.1, dy_m: 0.0, dyaw_rad: 0.0 };
    let mut slam = Slam::for_templates(&config).unwrap();
    for i in 0..4 {
        slam.step_with_template(&frame_at(i, odometry), &one_hot(i)).unwrap();
    }
    assert_eq!(slam.views().len(), 4);
    let expected: [&[f32]; 4] = [
        &[100.0, 0.0, 0.0, 0.0],
        &[50.0, 50.0, 0.0, 0.0],
        &[100.0 / 3.0, 100.0 / 3.0, 100.0 / 3.0, 0.0],
        &[0.0, 100.0 / 3.0, 100.0 / 3.0, 100.0 / 3.0],
    ];
    for (k, want) in expected.iter().enumerate() {
        let stored = &slam.views().template(ViewId(k))[..4];
        assert!(stored.iter().zip(*want).all(|(a, b)| (a - b).abs() < 1e-4), "view {k}: {stored:?}");
    }
    // The latest templates are part of the state.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("state.json");
    slam.save(&path).unwrap();
    let mut restored = Slam::load(&path).unwrap();
    for i in 4..12 {
        let (a, b) = (slam.step_with_template(&frame_at(i, odometry), &one_hot(i)), restored.step_with_template(&frame_at(i, odometry), &one_hot(i)));
        assert_eq!(a.unwrap(), b.unwrap());
    }
    // A template of another length is refused, naming the frame.
    let err = slam.step_with_template(&frame_at(12, odometry), &Template { values: vec![1.0; 5] }).unwrap_err();
    assert!(matches!(err, SlamError::BadFrame { index: 12, .. }), "{err}");
    // So is one the views refuse (a NaN), and neither enters the average.
    let mut bad = one_hot(12);
    bad.values[0] = f32::NAN;
    assert!(slam.step_with_template(&frame_at(12, odometry), &bad).is_err());
    assert_eq!(slam.step_with_template(&frame_at(12, odometry), &one_hot(12)).unwrap(), restored.step_with_template(&frame_at(12, odometry), &one_hot(12)).unwrap());
    config.views.frames_averaged = 0;
    assert!(Slam::for_templates(&config).unwrap_err().to_string().starts_with("views.frames_averaged:"));
}

#[test]
fn a_state_with_unbounded_settings_loads_and_continues_identically() {
    // Infinity is a valid setting (no drift bound, no signed heading check, OpenRatSLAM's local
    // matching); the state must read back as it was written although JSON has no number for it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("state.json");
    let mut config = SlamConfig::default();
    config.loop_closure.drift_tolerance_m = f64::INFINITY;
    config.loop_closure.heading_bias_residual_deg_per_m = f64::INFINITY;
    config.experience_map.local_match_tolerance_m = f64::INFINITY;
    let mut original = Slam::for_templates(&config).unwrap();
    run(&mut original, 0..150);
    original.save(&path).unwrap();
    let mut restored = Slam::load(&path).unwrap();
    assert_eq!(restored.config().loop_closure.drift_tolerance_m, f64::INFINITY);
    assert_eq!(restored.config().experience_map.local_match_tolerance_m, f64::INFINITY);
    assert_eq!(run(&mut original, 150..300), run(&mut restored, 150..300));
    assert_eq!(original.map(), restored.map());
}

#[test]
fn corrupt_foreign_or_missing_state_files_are_state_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut slam = Slam::for_templates(&SlamConfig::default()).unwrap();
    run(&mut slam, 0..20);
    let good = dir.path().join("good.json");
    slam.save(&good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    let cases = [
        ("truncated.json", text[..text.len() / 2].to_string()),
        ("foreign.json", r#"{"hello": "world"}"#.to_string()),
        ("binary.json", "\u{0}\u{1}garbage".to_string()),
        ("newer.json", text.replacen("\"version\":1", "\"version\":99", 1)),
        ("inconsistent.json", text.replacen("\"current\":", "\"current\":123456789,\"_x\":", 1)),
    ];
    for (name, content) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        match Slam::load(&path) {
            Err(SlamError::State { path: p, message }) => {
                assert!(p.ends_with(name), "{p}");
                assert!(!message.is_empty());
            }
            Err(other) => panic!("{name}: wrong error {other}"),
            Ok(_) => panic!("{name}: loaded"),
        }
    }
    assert!(matches!(Slam::load(dir.path().join("missing.json")), Err(SlamError::State { .. })));
    // Loop closure records that name experiences or links the map does not have.
    let pending = r#""sequences":[{"matches":[999999],"direction":null,"odometry_since_last":{"x_m":0.0,"y_m":0.0,"yaw_rad":0.0},"gap_frames":0,"refused":null}]"#;
    let cases = [
        ("pending.json", text.replacen("\"sequences\":[]", pending, 1), "pending loop closure sequence"),
        ("provisional.json", text.replacen("\"provisional\":[]", "\"provisional\":[999999]", 1), "names link"),
        ("empty-sequence.json", text.replacen("\"sequences\":[]", &pending.replace("999999", ""), 1), "no recognition"),
    ];
    for (name, content, expected) in cases {
        assert_ne!(content, text, "{name}: the state has no such field");
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        match Slam::load(&path) {
            Err(SlamError::State { message, .. }) => assert!(message.contains(expected), "{name}: {message}"),
            Err(other) => panic!("{name}: wrong error {other}"),
            Ok(_) => panic!("{name}: loaded"),
        }
    }
}

#[test]
fn config_round_trips_and_names_bad_fields() {
    let config = SlamConfig::default();
    let text = toml::to_string(&config).unwrap();
    let back: SlamConfig = toml::from_str(&text).unwrap();
    assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&config).unwrap());
    assert!(toml::from_str::<SlamConfig>("[pose_cells]\ndim_xyz = 3\n").is_err());
    let mut bad = SlamConfig::default();
    bad.experience_map.correction = 0.9;
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.starts_with("experience_map.correction:"), "{err}");
    let mut bad = SlamConfig::default();
    bad.loop_closure.sequence_length = 0;
    assert!(Slam::for_templates(&bad).unwrap_err().to_string().starts_with("loop_closure.sequence_length:"));
}

#[test]
fn map_trajectory_has_every_frame_and_ends_at_the_online_pose() {
    let mut slam = Slam::for_templates(&SlamConfig::default()).unwrap();
    let estimates = run(&mut slam, 0..300);
    let trajectory = slam.map_trajectory();
    assert_eq!(trajectory.len(), estimates.len());
    let (last, online) = (trajectory[trajectory.len() - 1], estimates[estimates.len() - 1].pose);
    assert!((last.x_m - online.x_m).abs() < 1e-9 && (last.y_m - online.y_m).abs() < 1e-9, "{last:?} {online:?}");
    // The first frames, before any loop closure, have since moved with their relaxed experiences.
    let moved = trajectory.iter().zip(&estimates).any(|(m, e)| (m.x_m - e.pose.x_m).hypot(m.y_m - e.pose.y_m) > 1e-6);
    assert!(moved, "relaxation moved no frame");
}

/// A 16 m × 4 m rectangle driven anticlockwise at 0.1 m per frame, odometry turning 0.2 % too far.
/// Templates are a smooth function of the arc position s, except that the stretch s ∈ [10, 13) m of
/// the first leg looks exactly like s − 8 m: an alias along the same corridor, same heading, 8 m from
/// the true place. Returns (frame, template, true pose).
fn aliased_rectangle(i: usize) -> (Frame, Template, Pose2) {
    let perimeter = 40.0;
    let s = (0.1 * i as f64) % perimeter;
    let (legs, turns) = ([16.0, 4.0, 16.0, 4.0], [0.0, 0.5, 1.0, 1.5]);
    let (mut start, mut origin) = (0.0, [0.0f64, 0.0]);
    let mut truth = Pose2::default();
    for k in 0..4 {
        let yaw = turns[k] * std::f64::consts::PI;
        if s < start + legs[k] || k == 3 {
            let along = s - start;
            truth = Pose2 { x_m: origin[0] + along * yaw.cos(), y_m: origin[1] + along * yaw.sin(), yaw_rad: echoslam_numerics::wrap_angle_rad(yaw) };
            break;
        }
        origin = [origin[0] + legs[k] * yaw.cos(), origin[1] + legs[k] * yaw.sin()];
        start += legs[k];
    }
    let seen = if (10.0..13.0).contains(&s) { s - 8.0 } else { s };
    let values = (0..32).map(|j| ((0.9 + 0.07 * j as f64) * seen + 0.4 * j as f64).sin() as f32).collect();
    // Each frame's true turn: a quarter turn spread over the 0.1 m before each corner.
    let next = (0.1 * (i + 1) as f64) % perimeter;
    let corner = [16.0, 20.0, 36.0, 40.0].iter().any(|&c| s < c && (next >= c || next < s));
    let turn = if corner { std::f64::consts::FRAC_PI_2 } else { 0.0 };
    let odometry = Odometry { dx_m: 0.1, dy_m: 0.0, dyaw_rad: turn * 1.002 + 0.0002 };
    (frame_at(i, odometry), Template { values }, truth)
}

/// Runs 2.5 laps of the aliased rectangle; returns the closures' true position errors (m), the final
/// map's mean position error and odometry's, both after rigid alignment (m).
fn run_aliased(config: &SlamConfig) -> (Vec<f64>, f64, f64) {
    use crate::eval::{evaluate_trajectory, StampedPose2, TrajectoryEvalConfig};
    let mut slam = Slam::for_templates(config).unwrap();
    let (mut truth, mut odometry, mut closures) = (Vec::new(), Vec::new(), Vec::new());
    let mut dead_reckoned = Pose2::default();
    let mut experience_truth: Vec<Pose2> = Vec::new();
    for i in 0..1000 {
        let (frame, template, true_pose) = aliased_rectangle(i);
        let o = frame.odometry;
        dead_reckoned = dead_reckoned.moved_by(&o);
        let estimate = slam.step_with_template(&frame, &template).unwrap();
        if estimate.experience_id.index() >= experience_truth.len() {
            experience_truth.resize(estimate.experience_id.index() + 1, true_pose);
        }
        for event in &estimate.events {
            if let SlamEvent::LoopClosureAccepted { to_exp, .. } = *event {
                let old = experience_truth[to_exp.index()];
                closures.push((old.x_m - true_pose.x_m).hypot(old.y_m - true_pose.y_m));
            }
        }
        truth.push(StampedPose2 { time_s: frame.time_s, pose: true_pose });
        odometry.push(StampedPose2 { time_s: frame.time_s, pose: dead_reckoned });
    }
    let map: Vec<StampedPose2> =
        slam.map_trajectory().into_iter().zip(&truth).map(|(pose, t)| StampedPose2 { time_s: t.time_s, pose }).collect();
    let error = |estimate: &[StampedPose2]| {
        evaluate_trajectory(estimate, &truth, &TrajectoryEvalConfig::default()).unwrap().errors.mean_position_error_m
    };
    (closures, error(&map), error(&odometry))
}

#[test]
fn an_aliased_closure_beyond_the_drift_is_rejected_and_the_map_stays_within_odometry_error() {
    // Without the drift bound the alias 8 m along the corridor closes a loop: the test's premise.
    let mut unbounded = SlamConfig::default();
    unbounded.loop_closure.drift_tolerance_m = f64::INFINITY;
    let (closures, _, _) = run_aliased(&unbounded);
    assert!(closures.iter().any(|&e| e > 5.0), "the alias never closed a loop without the bound: {closures:?}");
    // With it, every accepted closure joins the true place and the map is no worse than odometry.
    let (closures, map_error, odometry_error) = run_aliased(&SlamConfig::default());
    assert!(closures.iter().all(|&e| e < 0.6), "wrong closures accepted: {closures:?}");
    assert!(!closures.is_empty(), "the true revisits closed no loop");
    assert!(map_error <= odometry_error, "map {map_error:.3} m, odometry {odometry_error:.3} m");
}

#[test]
fn snapshot_sharing_and_activity_are_consistent() {
    let mut slam = Slam::for_templates(&SlamConfig::default()).unwrap();
    let estimates = run(&mut slam, 0..300);
    let map = slam.map();
    assert!(!map.nodes.is_empty());
    assert_eq!(map.nodes.len(), slam.experience_map().len());
    assert!(map.edges.iter().all(|&(a, b)| a.index() < map.nodes.len() && b.index() < map.nodes.len()));
    let sharing = slam.template_sharing();
    assert_eq!(sharing.len(), slam.views().len());
    assert_eq!(sharing.iter().sum::<usize>(), map.nodes.len());
    let (dims, activity) = slam.pose_cell_activity();
    assert_eq!(activity.len(), dims.iter().product::<usize>());
    let total: f64 = activity.iter().map(|&a| a as f64).sum();
    assert!((total - 1.0).abs() < 1e-5);
    let last = estimates.last().unwrap();
    assert!(last.experience_id.index() < map.nodes.len());
    // Two and a half laps of a 12 m circle: the loop was closed at least once.
    let closures = estimates
        .iter()
        .flat_map(|e| &e.events)
        .filter(|e| matches!(e, SlamEvent::LoopClosureAccepted { .. }))
        .count();
    assert!(closures >= 1, "no loop closure in 2.5 laps");
}
