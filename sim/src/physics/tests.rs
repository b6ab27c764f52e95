use super::*;
use crate::fixtures;

fn wheel_speeds(robot: &RobotModel, v: f64, omega: f64) -> (f64, f64) {
    let r = robot.wheel_radius_m;
    let half = 0.5 * robot.track_m;
    ((v - omega * half) / r, (v + omega * half) / r)
}

fn new_sim(start: Pose2) -> RobotPhysics {
    RobotPhysics::new(&fixtures::open_room(), &fixtures::pioneer_like(), &PhysicsConfig::default(), start)
        .expect("physics")
}

/// Drives (v, ω) ramped linearly from 0 over `ramp_s` then held for `hold_s`; returns the physics and
/// the unicycle model's end pose for the same commanded profile (integrated exactly per step).
fn drive(v: f64, omega: f64, ramp_s: f64, hold_s: f64, start: Pose2) -> (RobotPhysics, Pose2) {
    let mut sim = new_sim(start);
    let robot = sim.robot().clone();
    let steps = ((ramp_s + hold_s) / sim.dt_s()).round() as usize;
    let mut model = start;
    for _ in 0..steps {
        let k = ((sim.time_s() + 0.5 * sim.dt_s()) / ramp_s).min(1.0);
        let (l, r) = wheel_speeds(&robot, k * v, k * omega);
        sim.set_wheel_speeds(l, r);
        sim.step();
        let inc = crate::odometry::arc_increment(
            l * robot.wheel_radius_m * sim.dt_s(),
            r * robot.wheel_radius_m * sim.dt_s(),
            robot.track_m,
        );
        model = model.moved_by(&inc);
    }
    (sim, model)
}

fn distance(a: Pose2, b: Pose2) -> f64 {
    (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
}

#[test]
fn straight_line_ends_where_the_unicycle_model_says() {
    let start = Pose2 { x_m: 2.0, y_m: 5.0, yaw_rad: 0.0 };
    let (sim, model) = drive(0.5, 0.0, 1.0, 11.0, start);
    let travelled = distance(start, model);
    assert!((travelled - 5.75).abs() < 1e-6, "model travelled {travelled}");
    let end = sim.chassis_pose();
    let error = distance(end, model);
    println!("straight: model {travelled:.4} m, physics error {error:.4} m ({:.3} %)", 100.0 * error / travelled);
    assert!(error < 1e-3 * travelled, "end {end:?} vs model {model:?}");
    assert!(end.yaw_rad.abs() < 0.01, "heading drifted: {}", end.yaw_rad);
}

#[test]
fn circle_ends_where_the_unicycle_model_says() {
    // v = 0.3 m/s, ω = 0.3 rad/s: radius 1 m; one full turn after a 1 s ramp.
    let start = Pose2 { x_m: 6.0, y_m: 4.0, yaw_rad: 0.0 };
    let hold = std::f64::consts::TAU / 0.3 - 0.5;
    let (sim, model) = drive(0.3, 0.3, 1.0, hold, start);
    let end = sim.chassis_pose();
    let path = std::f64::consts::TAU;
    let error = distance(end, model);
    let heading_error = wrap_angle_rad(end.yaw_rad - model.yaw_rad);
    println!(
        "circle: end error {error:.4} m over a {path:.3} m circle ({:.3} %), heading error {heading_error:.4} rad",
        100.0 * error / path
    );
    assert!(error < 1e-3 * path, "end {end:?} vs model {model:?}");
    assert!(heading_error.abs() < 1e-3 * std::f64::consts::TAU);
}

#[test]
fn robot_at_rest_does_not_creep() {
    let start = Pose2 { x_m: 2.0, y_m: 5.0, yaw_rad: 0.3 };
    let mut sim = new_sim(start);
    for _ in 0..1000 {
        sim.step();
    }
    let moved = distance(sim.chassis_pose(), start);
    let [l, r] = sim.wheel_angles();
    assert!(moved < 1e-3, "moved {moved} m at rest");
    assert!(l.abs() < 1e-3 && r.abs() < 1e-3, "wheels crept: {l} {r} rad");
    assert!(sim.chassis_height_m().abs() < 1e-3, "sank {} m", sim.chassis_height_m());
}

#[test]
fn tyres_barely_sink_into_the_floor() {
    // The soft floor contact's deflection is the rolling-radius error of every metre driven.
    let mut sim = new_sim(Pose2 { x_m: 2.0, y_m: 5.0, yaw_rad: 0.0 });
    for _ in 0..1000 {
        sim.step();
    }
    let sink_m = -sim.chassis_height_m();
    println!("tyre deflection at rest: {:.4} mm", sink_m * 1e3);
    assert!(sink_m.abs() < 5e-5, "sank {sink_m} m");
}

#[test]
fn skipped_clearance_queries_keep_the_running_minimum() {
    // From ≈ 0.25 m off the +x wall (x = 12), driving away from it around a 1.25 m circle: the minimum
    // over steps with skipping equals the minimum of a query at every step, and the steps far from the
    // wall need no query.
    let start = Pose2 { x_m: 11.5, y_m: 5.0, yaw_rad: std::f64::consts::PI + 0.2 };
    let mut sim = new_sim(start);
    let robot = sim.robot().clone();
    let (l, r) = wheel_speeds(&robot, 0.5, 0.4);
    let (mut every_step, mut skipping, mut queries) = (f64::MAX, sim.config.clearance_search_m, 0);
    for _ in 0..1500 {
        sim.set_wheel_speeds(l, r);
        sim.step();
        every_step = every_step.min(sim.clearance_m());
        if let Some(c) = sim.clearance_if_below_m(skipping) {
            skipping = skipping.min(c);
            queries += 1;
        }
    }
    println!("running minimum {skipping:.5} m with {queries} of 1500 queries");
    assert_eq!(skipping, every_step);
    assert!(every_step < 0.3, "the robot never came near the wall: {every_step}");
    assert!(queries < 150, "{queries} queries");
}

#[test]
fn encoders_keep_their_resolution_however_far_the_wheels_have_turned() {
    // The same straight drive twice, once with the wheel joints wound on by 16 400 rad (1.6 km of
    // rolling) first: f32 would resolve those angles to 2⁻⁹ rad, ~15 % of one step's 0.013 rad.
    let start = Pose2 { x_m: 2.0, y_m: 5.0, yaw_rad: 0.0 };
    let rolled = |wind_rad: f32| {
        let mut sim = new_sim(start);
        for joint in sim.joints {
            let (multibody, link) = sim.world.multibody_joints.get_mut(joint).unwrap();
            multibody.link_mut(link).unwrap().joint.apply_displacement(&[wind_rad]);
        }
        // Two steps at rest: in the first the encoders count the wind's fraction of a turn (as f32 holds
        // it at 16 400 rad) and the joints unwind; in the second the wheels are posed from the unwound angle.
        sim.step();
        sim.step();
        let [l_start, r_start] = sim.wheel_angles();
        let robot = sim.robot().clone();
        let (l, r) = wheel_speeds(&robot, 0.3, 0.0);
        for _ in 0..(6.0 / sim.dt_s()) as usize {
            sim.set_wheel_speeds(l, r);
            sim.step();
            for joint in sim.joints {
                let (multibody, link) = sim.world.multibody_joints.get(joint).unwrap();
                let angle = multibody.link(link).unwrap().joint.coords()[3];
                assert!(angle.abs() <= std::f32::consts::PI, "joint angle {angle} rad");
            }
        }
        let [l, r] = sim.wheel_angles();
        (l - l_start, r - r_start, distance(sim.chassis_pose(), start))
    };
    let (l0, r0, driven0) = rolled(0.0);
    let (l1, r1, driven1) = rolled(16_400.0);
    println!("rolled {l0:.6} / {r0:.6} rad, wound {l1:.6} / {r1:.6} rad; driven {driven0:.6} / {driven1:.6} m");
    // Unwound, the drives agree to f32 rounding near ±π (without unwinding they differ by ~1 rad).
    for (a, b) in [(l0, l1), (r0, r1)] {
        assert!((a - b).abs() < 1e-4, "{a} against {b} rad");
    }
    assert!((driven0 - driven1).abs() < 1e-4, "{driven0} against {driven1} m");
}

#[test]
fn wheels_roll_forward_with_positive_speeds() {
    let start = Pose2 { x_m: 2.0, y_m: 5.0, yaw_rad: std::f64::consts::FRAC_PI_2 };
    let (sim, _) = drive(0.3, 0.0, 0.5, 2.0, start);
    let end = sim.chassis_pose();
    assert!(end.y_m - start.y_m > 0.5, "did not move along +y: {end:?}");
    let [l, r] = sim.wheel_angles();
    let rolled = 0.5 * (l + r) * sim.robot().wheel_radius_m;
    assert!((rolled - (end.y_m - start.y_m)).abs() < 0.01, "rolled {rolled} m");
}

#[test]
fn walls_stop_the_robot() {
    // Facing the +x wall (inner face x = 12) from 1.5 m away at 0.5 m/s for 6 s.
    let start = Pose2 { x_m: 10.5, y_m: 5.0, yaw_rad: 0.0 };
    let mut sim = new_sim(start);
    let robot = sim.robot().clone();
    let (l, r) = wheel_speeds(&robot, 0.5, 0.0);
    let mut min_clearance = f64::MAX;
    for _ in 0..1500 {
        sim.set_wheel_speeds(l, r);
        sim.step();
        min_clearance = min_clearance.min(sim.clearance_m());
    }
    let front = sim.chassis_pose().x_m + robot.chassis_offset_m[0] + robot.chassis_half_extents_m[0];
    println!("pushed against a wall: min clearance {min_clearance:.5} m, hull front at {front:.4} m");
    assert!(front <= 12.0 + 0.005, "hull went through the wall: front at {front}");
    assert!(min_clearance > -0.005, "penetrated {min_clearance} m");
}

#[test]
fn clearance_matches_the_geometry() {
    let sim = new_sim(Pose2 { x_m: 5.0, y_m: 5.0, yaw_rad: 0.0 });
    let robot = sim.robot().clone();
    // Hull front = x + offset + half extent; place it 0.3 m from the wall at x = 12.
    let x = 12.0 - 0.3 - robot.chassis_offset_m[0] - robot.chassis_half_extents_m[0];
    let c = sim.clearance_at_pose_m(Pose2 { x_m: x, y_m: 5.0, yaw_rad: 0.0 });
    assert!((c - 0.3).abs() < 1e-3, "clearance {c}");
    let inside = sim.clearance_at_pose_m(Pose2 { x_m: 12.0, y_m: 5.0, yaw_rad: 0.0 });
    assert!(inside < 0.0, "a robot standing in the wall has clearance {inside}");
    assert!((sim.clearance_m() - sim.config.clearance_search_m).abs() < 1e-9);
}

#[test]
fn range_sonar_reads_the_wall_distance() {
    let mut sim = new_sim(Pose2 { x_m: 10.0, y_m: 5.0, yaw_rad: 0.0 });
    sim.step();
    let names = ["range_sonar_3".to_string(), "range_sonar_0".to_string()];
    let ranges = sim.range_scan(&names).expect("mounts exist");
    // Sonar 3 at (0.166, 0.027) looking 10° left, cone ±7.5°: the shortest ray is at 2.5°.
    let x = sim.mount_pose("range_sonar_3").expect("mount").position_m[0];
    let expected = (12.0 - x) / 2.5f64.to_radians().cos();
    assert!((ranges[0] - expected).abs() < 2e-3, "sonar 3 read {} expected {expected}", ranges[0]);
    // Sonar 0 looks left (+y) at the wall y = 10 square on: the central ray is the shortest.
    let y = sim.mount_pose("range_sonar_0").expect("mount").position_m[1];
    assert!((ranges[1] - (10.0 - y)).abs() < 2e-3, "sonar 0 read {} expected {}", ranges[1], 10.0 - y);
    assert!(matches!(sim.range_scan(&["nope".to_string()]), Err(PhysicsError::UnknownMount { .. })));
}

#[test]
fn mount_pose_composes_the_chassis_pose() {
    let yaw = 0.5f64;
    let mut sim = new_sim(Pose2 { x_m: 4.0, y_m: 3.0, yaw_rad: yaw });
    for _ in 0..50 {
        sim.step();
    }
    let p = sim.mount_pose("ear_left").expect("mount");
    let [mx, my, mz] = sim.robot().mounts["ear_left"].xyz_m;
    let (x, y) = (4.0 + mx * yaw.cos() - my * yaw.sin(), 3.0 + mx * yaw.sin() + my * yaw.cos());
    assert!((p.position_m[0] - x).abs() < 2e-3 && (p.position_m[1] - y).abs() < 2e-3);
    assert!((p.position_m[2] - mz).abs() < 2e-3);
    let [w, _, _, z] = p.rotation_wxyz;
    assert!((2.0 * z.atan2(w) - yaw).abs() < 2e-3);
    let sonar = sim.mount_pose("range_sonar_0").expect("mount");
    let [w, _, _, z] = sonar.rotation_wxyz;
    assert!((2.0 * z.atan2(w) - yaw - std::f64::consts::FRAC_PI_2).abs() < 2e-3);
}

#[test]
fn teleport_moves_the_robot_but_not_the_encoders() {
    let (mut sim, _) = drive(0.3, 0.1, 0.5, 2.0, Pose2 { x_m: 3.0, y_m: 3.0, yaw_rad: 0.0 });
    let before = sim.wheel_angles();
    let target = Pose2 { x_m: 8.0, y_m: 6.0, yaw_rad: -2.0 };
    sim.set_wheel_speeds(0.0, 0.0);
    sim.teleport(target);
    sim.step();
    let after = sim.wheel_angles();
    assert!(distance(sim.chassis_pose(), target) < 5e-3, "{:?}", sim.chassis_pose());
    assert!((wrap_angle_rad(sim.chassis_pose().yaw_rad - target.yaw_rad)).abs() < 5e-3);
    assert!((after[0] - before[0]).abs() < 0.02 && (after[1] - before[1]).abs() < 0.02, "{before:?} → {after:?}");
    for _ in 0..250 {
        sim.set_wheel_speeds(3.0, 3.0);
        sim.step();
    }
    let moved = distance(sim.chassis_pose(), target);
    assert!(moved > 0.1, "robot does not drive after a teleport: moved {moved}");
}

#[test]
fn bad_config_names_the_field() {
    let config = PhysicsConfig { step_hz: 100.0, ..Default::default() };
    let err = RobotPhysics::new(&fixtures::open_room(), &fixtures::pioneer_like(), &config, Pose2::default())
        .err()
        .expect("rejected");
    assert!(err.to_string().starts_with("physics.step_hz:"), "{err}");
    let mut robot = fixtures::pioneer_like();
    robot.track_m = f64::NAN;
    let err = RobotPhysics::new(&fixtures::open_room(), &robot, &PhysicsConfig::default(), Pose2::default())
        .err()
        .expect("rejected");
    assert!(err.to_string().contains("track_m"), "{err}");
}
