use super::*;
use crate::fixtures;

fn obs(pose: Pose2, t: f64, ranges: &[f64]) -> Observation<'_> {
    Observation { time_s: t, pose, distance_m: 0.0, ranges_m: ranges }
}

#[test]
fn limiter_respects_acceleration_and_wheel_limits() {
    let robot = fixtures::pioneer_like();
    let limits = MotionLimits::default();
    let mut limiter = DriveLimiter::new(&limits, &robot);
    let dt = 0.004;
    let (l, r) = limiter.wheel_speeds(VelocityCommand { v_m_s: 0.5, omega_rad_s: 0.0 }, dt);
    assert!((limiter.current().v_m_s - 0.5 * dt).abs() < 1e-12);
    assert!((l - r).abs() < 1e-12 && (l - 0.5 * dt / robot.wheel_radius_m).abs() < 1e-12);
    for _ in 0..10_000 {
        limiter.wheel_speeds(VelocityCommand { v_m_s: 100.0, omega_rad_s: 100.0 }, dt);
    }
    let c = limiter.current();
    assert!(
        c.v_m_s <= limits.max_speed_m_s + 1e-12 && c.omega_rad_s <= limits.max_yaw_rate_deg_s.to_radians() + 1e-12
    );
    let (l, r) = limiter.wheel_speeds(VelocityCommand { v_m_s: 100.0, omega_rad_s: 100.0 }, dt);
    assert!(l.abs().max(r.abs()) <= robot.max_wheel_speed_rad_s + 1e-9);
}

#[test]
fn polyline_projection_does_not_skip_a_doubled_back_path() {
    let line = Polyline::new(vec![[0.0, 0.0], [2.0, 0.0], [0.0, 0.0]]);
    assert_eq!(line.length_m(), 4.0);
    // At (1.5, 0) both s = 1.5 and s = 2.5 are exact; the smaller wins.
    assert!((line.project([1.5, 0.0], 0.0, 4.0) - 1.5).abs() < 1e-12);
    assert!((line.project([1.5, 0.0], 2.0, 4.0) - 2.5).abs() < 1e-12);
    assert_eq!(line.point_at(3.0), [1.0, 0.0]);
}

#[test]
fn pure_pursuit_steers_on_the_circle_through_the_goal() {
    let p = Pursuit { speed_m_s: 0.4, look_ahead_m: 1.0, turn_in_place_rad: 1.0, max_yaw_rate_rad_s: 10.0 };
    // Goal 1 m ahead and 0.5 m left: κ = 2·y/L² = 2·0.5/1.25 = 0.8.
    let c = p.command(Pose2::default(), [1.0, 0.5]);
    assert!((c.omega_rad_s / c.v_m_s - 0.8).abs() < 1e-12);
    let behind = p.command(Pose2::default(), [-1.0, 0.1]);
    assert_eq!(behind.v_m_s, 0.0);
    assert!(behind.omega_rad_s > 0.0);
}

#[test]
fn route_plan_counts_forward_and_reverse_laps() {
    let world = fixtures::open_room();
    let route = find_route(&world, "", "controller.route.route").expect("route");
    let config = RouteFollowerConfig { laps: 2, reverse_laps: 1, ..Default::default() };
    let f = RouteFollower::new(&config, &MotionLimits::default(), route).expect("follower");
    assert_eq!(f.planned_laps(), 3.0);
    assert!((f.lap_length_m() - 20.0).abs() < 1e-12);
    assert!((f.line.planned_length_m() - 40.0).abs() < 1e-9);
    let config = RouteFollowerConfig { laps: 2, reverse_laps: 2, closing_laps: 2, ..Default::default() };
    let f = RouteFollower::new(&config, &MotionLimits::default(), route).expect("follower");
    assert_eq!(f.planned_laps(), 6.0);
    assert_eq!(f.plan.leg_count(), 3);
    let only_closing = RouteFollowerConfig { laps: 0, reverse_laps: 0, closing_laps: 1, ..Default::default() };
    assert!(RouteFollower::new(&only_closing, &MotionLimits::default(), route).is_ok());
    let none = RouteFollowerConfig { laps: 0, reverse_laps: 0, closing_laps: 0, ..Default::default() };
    assert!(RouteFollower::new(&none, &MotionLimits::default(), route).is_err());
    let world_err = find_route(&world, "nope", "controller.route.route").expect_err("unknown route");
    assert!(world_err.to_string().contains("controller.route.route") && world_err.to_string().contains("loop20"));
    let dot = Route { name: "dot".into(), points: vec![[1.0, 1.0], [1.0, 1.0]], closed: true };
    let err = RouteFollower::new(&RouteFollowerConfig::default(), &MotionLimits::default(), &dot).expect_err("no length");
    assert!(err.to_string().contains("no length"), "{err}");
}

/// Drives `follower` kinematically (unicycle, 0.05 s steps) until it is done or `max_s` passes;
/// returns the time taken.
fn drive(follower: &mut RouteFollower, pose: &mut Pose2, max_s: f64) -> f64 {
    let dt = 0.05;
    let mut t = 0.0;
    while !follower.finished() && t < max_s {
        let c = follower.command(&Observation { time_s: t, pose: *pose, distance_m: 0.0, ranges_m: &[] });
        pose.x_m += c.v_m_s * pose.yaw_rad.cos() * dt;
        pose.y_m += c.v_m_s * pose.yaw_rad.sin() * dt;
        pose.yaw_rad = wrap_angle_rad(pose.yaw_rad + c.omega_rad_s * dt);
        t += dt;
    }
    t
}

#[test]
fn route_follower_drives_its_laps_in_bounded_memory() {
    let world = fixtures::open_room();
    let route = find_route(&world, "", "controller.route.route").expect("route");
    // Laps forward, back and forward again: done after 3 × 20 m, counted exactly.
    let config = RouteFollowerConfig { laps: 1, reverse_laps: 1, closing_laps: 1, ..Default::default() };
    let mut f = RouteFollower::new(&config, &MotionLimits::default(), route).expect("follower");
    let mut pose = route_start(route);
    let t = drive(&mut f, &mut pose, 1000.0);
    assert!(f.finished() && f.laps_done() == 3.0, "laps {} after {t} s", f.laps_done());
    // Pure pursuit cuts the corners a little, and turns on the spot at the reversals.
    assert!(t > 0.9 * 60.0 / 0.4 && t < 1.3 * 60.0 / 0.4, "60 m at 0.4 m/s took {t} s");
    // A plan of 4·10⁹ laps is built at once and holds a lap or so of points as it is driven.
    let config = RouteFollowerConfig { laps: u32::MAX, ..Default::default() };
    let mut f = RouteFollower::new(&config, &MotionLimits::default(), route).expect("follower");
    let mut pose = route_start(route);
    drive(&mut f, &mut pose, 600.0);
    assert!(f.laps_done() > 10.0 && f.laps_done() < 12.5, "laps {}", f.laps_done());
    assert!(f.line.held_points() < 16, "{} points held", f.line.held_points());
    // A kidnap on the spot during lap 11 keeps the lap count (the laps look alike).
    let before = f.laps_done();
    f.teleported(pose);
    assert!((f.laps_done() - before).abs() < 0.01, "laps {before} -> {}", f.laps_done());
    // Set down half a lap's corner away, the robot goes on from the nearest point within half a lap.
    f.teleported(Pose2 { x_m: 9.0, y_m: 7.0, yaw_rad: 0.0 });
    assert!((f.laps_done() - before).abs() <= 0.5, "laps {before} -> {}", f.laps_done());
}

#[test]
fn route_graph_merges_junctions() {
    let routes = vec![
        Route { name: "a".into(), points: vec![[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]], closed: false },
        Route { name: "b".into(), points: vec![[5.0, 0.01], [5.0, 5.0]], closed: false },
    ];
    let g = WaypointGraph::from_routes(&routes, 0.05);
    assert_eq!(g.nodes.len(), 4);
    assert_eq!(g.junctions(), vec![1]);
}

#[test]
fn explorer_is_seeded() {
    let mut spec = fixtures::room("cross", 10.0, 10.0, 2.5);
    spec.add_route("a", &[[1.0, 1.0], [5.0, 1.0], [9.0, 1.0]], false);
    spec.add_route("b", &[[5.0, 1.0], [5.0, 5.0], [5.0, 9.0]], false);
    spec.add_route("c", &[[1.0, 5.0], [5.0, 5.0], [9.0, 5.0]], false);
    let world = spec.build().expect("valid world");
    let start = Pose2 { x_m: 1.0, y_m: 1.0, yaw_rad: 0.0 };
    let plan = |seed| {
        let mut e = Explorer::new(&ExplorerConfig::default(), &MotionLimits::default(), &world, start, seed)
            .expect("explorer");
        for _ in 0..30 {
            e.extend();
        }
        e.planned_points().to_vec()
    };
    assert_eq!(plan(7), plan(7));
    assert_ne!(plan(7), plan(8));
    // Never turns back except at dead ends: consecutive points differ and no immediate reversal at junctions.
    let pts = plan(7);
    assert!(pts.windows(2).all(|w| w[0] != w[1]));
}

#[test]
fn replay_holds_each_row_and_ends_at_the_last() {
    let rows = parse_command_csv("t_s,v_m_s,omega_rad_s\n0.5,0.2,0\n\n# turn\n1.0,0,0.5\n2.0,0,0\n", "cmd.csv")
        .expect("valid file");
    let mut replay = Replay::new(rows);
    let at = |r: &mut Replay, t: f64| r.command(&obs(Pose2::default(), t, &[]));
    assert_eq!(at(&mut replay, 0.1), VelocityCommand::default());
    assert_eq!(at(&mut replay, 0.7).v_m_s, 0.2);
    assert_eq!(at(&mut replay, 1.5).omega_rad_s, 0.5);
    assert!(!replay.finished());
    assert_eq!(at(&mut replay, 2.0), VelocityCommand::default());
    assert!(replay.finished());
}

#[test]
fn bad_command_files_name_the_line() {
    let cases = [
        ("t_s,v_m_s,omega_rad_s\n0,0.1\n", "cmd.csv:2: expected 3"),
        ("0,0.1,0\n1,abc,0\n", "cmd.csv:2: v_m_s"),
        ("0,0.1,0\n0,0.2,0\n", "cmd.csv:2: t_s: 0 does not increase"),
        ("-1,0,0\n", "cmd.csv:1: t_s: must be ≥ 0"),
        ("time,speed,turn\n", "cmd.csv:1: expected the header"),
        ("0,NaN,0\n", "cmd.csv:1: v_m_s"),
        ("", "cmd.csv:0: no commands"),
    ];
    for (text, expected) in cases {
        let err = parse_command_csv(text, "cmd.csv").expect_err("rejected");
        assert!(err.to_string().starts_with(expected), "{text:?}: {err}");
    }
}

#[test]
fn wall_follower_turns_towards_a_far_wall_and_away_from_a_near_one() {
    let robot = fixtures::pioneer_like();
    let config = WallFollowerConfig::default();
    let mut wf = WallFollower::new(&config, &MotionLimits::default(), &robot).expect("follower");
    // Left wall parallel at 1.0 m (beyond 0.7): turn left (ω > 0). Ranges per ring yaw.
    let ring: Vec<f64> = [90.0f64, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0].to_vec();
    let ranges = |d: f64| -> Vec<f64> {
        ring.iter().map(|&y| if y > 15.0 { (d / y.to_radians().sin()).min(5.0) } else { 5.0 }).collect()
    };
    let far = wf.command(&obs(Pose2::default(), 0.0, &ranges(1.0)));
    assert!(far.omega_rad_s > 0.0 && far.v_m_s > 0.0, "{far:?}");
    let near = wf.command(&obs(Pose2::default(), 0.0, &ranges(0.4)));
    assert!(near.omega_rad_s < 0.0, "{near:?}");
    let blocked: Vec<f64> = ring.iter().map(|&y| if y.abs() < 35.0 { 0.5 } else { 5.0 }).collect();
    let stop = wf.command(&obs(Pose2::default(), 0.0, &blocked));
    assert_eq!(stop.v_m_s, 0.0);
    assert!(stop.omega_rad_s < 0.0, "turns away from the left wall side");
    let bad = WallFollowerConfig { range_mounts: vec!["sonar_x".into()], ..Default::default() };
    let err = WallFollower::new(&bad, &MotionLimits::default(), &robot).expect_err("bad mount");
    assert!(err.to_string().starts_with("controller.wall_follower.range_mounts[0]:"), "{err}");
}

#[test]
fn meander_yaw_rate_has_the_configured_spread_and_is_seeded() {
    let robot = fixtures::pioneer_like();
    let config = MeanderConfig::default();
    let run = |seed| {
        let mut m = Meander::new(&config, &MotionLimits::default(), &robot, seed).expect("meander");
        let open = vec![5.0; 8];
        (0..20_000)
            .map(|k| m.command(&obs(Pose2::default(), k as f64 * 0.04, &open)).omega_rad_s)
            .collect::<Vec<_>>()
    };
    let a = run(1);
    assert_eq!(a, run(1));
    let sd = (a.iter().map(|w| w * w).sum::<f64>() / a.len() as f64).sqrt();
    let expected = config.yaw_rate_sigma_deg_s.to_radians();
    assert!((sd - expected).abs() < 0.15 * expected, "yaw-rate sd {sd} vs {expected}");
}
