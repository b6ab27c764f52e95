use super::relaxation::largest_move_and_restart;
use super::*;

fn grid() -> PoseCellGrid {
    PoseCellGrid { dim_xy: 30, dim_theta: 36 }
}

fn packet(x: f64, y: f64, t: f64) -> PacketCentre {
    PacketCentre { x_cells: x, y_cells: y, theta_cells: t, peak_activity: 0.05 }
}

#[test]
fn compose_and_relative_are_inverse() {
    let a = Pose2 { x_m: 1.0, y_m: -2.0, yaw_rad: 0.7 };
    let d = Pose2 { x_m: 0.3, y_m: 0.4, yaw_rad: -2.0 };
    let b = a.compose(&d);
    let r = a.between(&b);
    assert!((r.x_m - d.x_m).abs() < 1e-12 && (r.y_m - d.y_m).abs() < 1e-12);
    assert!((r.yaw_rad - d.yaw_rad).abs() < 1e-12);
}

#[test]
fn matching_respects_view_threshold_and_wrap_around() {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    let a = m.create_experience(ViewId(3), &packet(29.5, 0.5, 35.5), 0.0);
    // 1 cell away across the wrap in every axis: √3 < 2.
    assert_eq!(m.find_match(ViewId(3), &packet(0.5, 1.5, 0.5)), Some(a));
    assert_eq!(m.find_match(ViewId(3), &packet(3.0, 0.5, 35.5)), None);
    assert_eq!(m.find_match(ViewId(4), &packet(29.5, 0.5, 35.5)), None);
}

#[test]
fn a_closure_with_a_known_offset_is_solved_to_that_offset() {
    // A 10 × 10 m square at 0.5 m per experience, odometry turning 2 % too far; the robot ends
    // 0.4 m ahead, 0.3 m to the left of the first experience and turned 0.2 rad, as measured.
    let offset = Pose2 { x_m: 0.4, y_m: 0.3, yaw_rad: 0.2 };
    for (variance, tolerance) in [(1e-6, 1e-3), (1.0, 0.05)] {
        let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
        for k in 0..80 {
            m.create_experience(ViewId(k), &packet(0.0, 0.0, 0.0), k as f64);
            let turn = if k % 20 == 19 { std::f64::consts::FRAC_PI_2 * 1.02 } else { 0.0 };
            m.integrate_odometry(0.5, 0.0, turn);
        }
        m.integrate_odometry(offset.x_m, offset.y_m, offset.yaw_rad);
        assert!(!m.close_loop(ExperienceId(0), 80.0, offset, 0.0), "a variance must be positive");
        assert!(m.close_loop(ExperienceId(0), 80.0, offset, variance));
        m.relax();
        let solved = m.experiences()[0].pose.between(&m.pose());
        let error = (solved.x_m - offset.x_m).hypot(solved.y_m - offset.y_m).max((solved.yaw_rad - offset.yaw_rad).abs());
        assert!(error < tolerance, "variance {variance}: solved {solved:?}, measured {offset:?}");
        // The link itself carries the odometry and the offset: the map is consistent there.
        let link = m.links().iter().find(|l| l.loop_closure).unwrap();
        assert_eq!(link.variance, variance);
    }
}

#[test]
fn an_undone_loop_link_leaves_the_odometric_map_and_joins_nothing() {
    for relaxation in [Relaxation::LeastSquares, Relaxation::Passes] {
        let config = ExperienceMapConfig { relaxation, ..Default::default() };
        let mut m = ExperienceMap::new(&config, grid()).unwrap();
        // A 30 m corridor, then a wrong closure back onto its start from its far end.
        for k in 0..31 {
            m.create_experience(ViewId(k), &packet(0.0, 0.0, 0.0), k as f64);
            m.integrate_odometry(1.0, 0.0, 0.0);
        }
        let odometric: Vec<Pose2> = m.experiences().iter().map(|e| e.pose).collect();
        assert!(m.travel_to(ExperienceId(0), 31.0, true));
        m.relax();
        assert!(m.experiences()[30].pose.x_m < 29.0, "the closure pulled the far end in");
        assert_eq!(m.path_length_between(ExperienceId(30), ExperienceId(0), 100.0).map(|d| d.round()), Some(1.0));
        let closure = m.links().iter().position(|l| l.loop_closure).unwrap();
        assert_eq!(m.loop_closures_between(ExperienceId(30), ExperienceId(0), 100.0), Some(vec![closure]));
        m.undo_link(closure);
        m.relax();
        // The corridor is straight and 30 m long again, wherever the relaxation left it as a whole
        // (the passes creep there, so only the exact solve is checked for it).
        let first = m.experiences()[0].pose;
        for (e, o) in m.experiences().iter().zip(&odometric).filter(|_| relaxation == Relaxation::LeastSquares) {
            let r = first.between(&e.pose);
            assert!((r.x_m - o.x_m).abs() < 1e-3 && r.y_m.abs() < 1e-3, "{relaxation:?}: {r:?} against {o:?}");
        }
        assert_eq!(m.path_length_between(ExperienceId(30), ExperienceId(0), 100.0).map(|d| d.round()), Some(30.0));
        assert_eq!(m.hops_between(ExperienceId(30), ExperienceId(0), 5, Direction::Either), None);
        assert!(!m.linked(ExperienceId(30), ExperienceId(0)));
        assert!(!m.links()[closure].active);
    }
}

#[test]
fn routes_and_distances_follow_the_links_in_micrometres() {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    // A 30 m corridor of 1 m links and a 0.5 m closure from its far end onto its start.
    for k in 0..31 {
        m.create_experience(ViewId(k), &packet(0.0, 0.0, 0.0), k as f64);
        m.integrate_odometry(1.0, 0.0, 0.0);
    }
    m.integrate_odometry(-0.5, 0.0, 0.0);
    assert!(m.travel_to(ExperienceId(0), 31.0, true));
    let closure = m.links().len() - 1;
    // The links' own displacements: 1 m each and the closure's.
    let closure_um = m.links()[closure].length_um();
    assert_eq!(m.links()[0].length_um(), 1_000_000);
    let (length, links) = m.shortest_route(ExperienceId(0), ExperienceId(29)).unwrap();
    assert_eq!((length, links.len()), (closure_um + 1_000_000, 2));
    assert_eq!(links[1], closure, "links run from the target back to the start");
    let steps = m.route_steps(&links, ExperienceId(29));
    assert_eq!(steps.len(), 2);
    assert_eq!(m.path_steps(ExperienceId(0), ExperienceId(29), f64::INFINITY), Some(steps));
    // From two sources at once: each experience's nearer one, along either way round.
    let d = m.distances_um_from(&[0, 10].map(ExperienceId));
    assert_eq!((d[0], d[10], d[5], d[13]), (0, 0, 5_000_000, 3_000_000));
    assert_eq!(d[29], closure_um + 1_000_000);
    assert_eq!(d[20], 10_000_000);
    m.undo_link(closure);
    assert_eq!(m.shortest_route(ExperienceId(0), ExperienceId(29)).map(|(l, _)| l), Some(29_000_000));
    assert_eq!(m.distances_um_from(&[0].map(ExperienceId))[30], 30_000_000);
    assert_eq!(m.distances_um_from(&[99].map(ExperienceId)), vec![u64::MAX; 31]);
}

#[test]
fn reverting_a_closure_puts_its_rides_and_the_trail_after_them_back_on_dead_reckoning() {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    let mut reckoned = Vec::new();
    let mut robot = Pose2::default();
    let mut frame = |m: &mut ExperienceMap, turn: f64, action: &dyn Fn(&mut ExperienceMap, f64)| {
        m.integrate_odometry(1.0, 0.0, turn);
        robot = robot.compose(&Pose2 { x_m: 1.0, y_m: 0.0, yaw_rad: turn });
        reckoned.push(robot);
        let t = reckoned.len() as f64;
        action(m, t);
        m.relax();
        m.record_frame();
    };
    let new = |m: &mut ExperienceMap, t: f64| {
        m.create_experience(ViewId(0), &packet(0.0, 0.0, 0.0), t);
    };
    // A 20 m corridor along x (experiences 0..20), a U-turn of two 90° turns 1 m apart, and back
    // along a parallel corridor 1 m away.
    for _ in 0..20 {
        frame(&mut m, 0.0, &new);
    }
    frame(&mut m, std::f64::consts::FRAC_PI_2, &new);
    frame(&mut m, std::f64::consts::FRAC_PI_2, &new);
    for _ in 0..8 {
        frame(&mut m, 0.0, &new);
    }
    // A false closure onto the first corridor's experience 10 (facing the other way), then a ride
    // back along it over experiences 9 and 8, a skip to 6 (a link the ride adds), off onto a new
    // trail, a return onto experience 3 and off again.
    let (closure_frame, before) = (m.frame_anchors().len(), m.experiences().len());
    frame(&mut m, 0.0, &|m, t| assert!(m.travel_to(ExperienceId(10), t, true)));
    let closure = m.links().len() - 1;
    frame(&mut m, 0.0, &|m, t| assert!(!m.travel_to(ExperienceId(9), t, false)));
    frame(&mut m, 0.0, &|m, t| assert!(!m.travel_to(ExperienceId(8), t, false)));
    frame(&mut m, 0.0, &|m, t| assert!(m.travel_to(ExperienceId(6), t, false)));
    frame(&mut m, 0.0, &new);
    frame(&mut m, 0.0, &new);
    frame(&mut m, 0.0, &|m, t| assert!(m.travel_to(ExperienceId(3), t, false)));
    frame(&mut m, 0.0, &new);
    frame(&mut m, 0.0, &new);
    let online = m.frame_poses();
    let off = |poses: &[Pose2], k: usize| {
        let (got, want) = (poses[0].between(&poses[k]), reckoned[0].between(&reckoned[k]));
        (got.x_m - want.x_m).hypot(got.y_m - want.y_m)
    };
    assert!(off(&online, 33) > 1.0, "online, the ride runs on the old experiences");
    m.revert_closure(closure, closure_frame, before, None);
    m.relax();
    // No link joins the first corridor to what the robot did after the closure any more.
    let first_corridor = |e: usize| e <= 20;
    let crossing: Vec<_> = (m.links().iter().enumerate())
        .filter(|(_, l)| {
            let joins = |a: ExperienceId, b: ExperienceId| first_corridor(a.index()) && b.index() >= before;
            l.active && (l.loop_closure || joins(l.from, l.to) || joins(l.to, l.from))
        })
        .map(|(i, l)| (i, l.from, l.to))
        .collect();
    assert!(crossing.is_empty(), "links from the first corridor to the trail after the closure: {crossing:?}");
    let poses = m.frame_poses();
    assert_eq!(poses.len(), 39);
    for k in 0..poses.len() {
        assert!(off(&poses, k) < 1e-9, "frame {k}: {:?} against dead reckoning", poses[0].between(&poses[k]));
    }
}

/// Drives a square loop with odometry that turns 3 % too much; returns the map after closing the
/// loop on the first experience, and the true positions of the experiences.
fn drifting_square() -> (ExperienceMap, Vec<(f64, f64)>) {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    let mut truth = Vec::new();
    let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
    let side = 10;
    let mut view = 0;
    m.create_experience(ViewId(view), &packet(0.0, 0.0, 0.0), 0.0);
    truth.push((x, y));
    for k in 0..4 * side {
        // Move 1 m, then turn 90° at each corner.
        m.integrate_odometry(1.0, 0.0, 0.0);
        x += th.cos();
        y += th.sin();
        if (k + 1) % side == 0 {
            let turn = std::f64::consts::FRAC_PI_2;
            m.integrate_odometry(0.0, 0.0, turn * 1.03);
            th += turn;
        }
        if k + 1 < 4 * side {
            view += 1;
            m.create_experience(ViewId(view), &packet(view as f64, 0.0, 0.0), k as f64 + 1.0);
            truth.push((x, y));
        }
    }
    // Back at the start: close the loop on experience 0.
    assert!(m.travel_to(ExperienceId(0), 40.0, true));
    (m, truth)
}

/// RMS position error after the best rigid 2-D alignment (closed-form Procrustes).
pub(crate) fn aligned_rms_m(estimate: &[(f64, f64)], truth: &[(f64, f64)]) -> f64 {
    let n = truth.len() as f64;
    let mean = |v: &[(f64, f64)]| {
        let (sx, sy) = v.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
        (sx / n, sy / n)
    };
    let (ex, ey) = mean(estimate);
    let (tx, ty) = mean(truth);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for ((x, y), (u, v)) in estimate.iter().zip(truth) {
        let (a, b, c, d) = (x - ex, y - ey, u - tx, v - ty);
        sxx += a * c + b * d;
        sxy += a * d - b * c;
    }
    let angle = sxy.atan2(sxx);
    let (s, c) = angle.sin_cos();
    let sum: f64 = estimate
        .iter()
        .zip(truth)
        .map(|((x, y), (u, v))| {
            let (a, b) = (x - ex, y - ey);
            let (rx, ry) = (c * a - s * b + tx, s * a + c * b + ty);
            (rx - u).powi(2) + (ry - v).powi(2)
        })
        .sum();
    (sum / n).sqrt()
}

fn rms_error_after_alignment(m: &ExperienceMap, truth: &[(f64, f64)]) -> f64 {
    let estimate: Vec<(f64, f64)> = m.experiences().iter().map(|e| (e.pose.x_m, e.pose.y_m)).collect();
    aligned_rms_m(&estimate, truth)
}

#[test]
fn relaxation_reduces_the_loop_error_of_a_drifting_square() {
    let mut link_errors = Vec::new();
    for relaxation in [Relaxation::Passes, Relaxation::LeastSquares] {
        let (mut m, truth) = drifting_square();
        m.config.relaxation = relaxation;
        let before_links = m.link_error_m2();
        let before_rms = rms_error_after_alignment(&m, &truth);
        for _ in 0..200 {
            m.relax();
        }
        let after_links = m.link_error_m2();
        let after_rms = rms_error_after_alignment(&m, &truth);
        eprintln!("{relaxation:?}: link error {before_links:.3} → {after_links:.5} m²; rms {before_rms:.3} → {after_rms:.3} m");
        assert!(before_links > 1.0);
        assert!(after_links < 0.05 * before_links, "{relaxation:?}: link error {before_links} → {after_links}");
        assert!(after_rms < 0.5 * before_rms, "{relaxation:?}: rms {before_rms} → {after_rms}");
        link_errors.push(after_links);
    }
    // The least-squares poses have the least squared link error there is; the passes come close.
    assert!(link_errors[1] <= link_errors[0] * (1.0 + 1e-9), "{link_errors:?}");
}

/// OpenRatSLAM's pass written directly on the map's records: what the dense copies must reproduce.
fn reference_pass(m: &mut ExperienceMap) {
    let c = m.config.correction;
    for link in m.links.clone() {
        let from = m.experiences[link.from.index()].pose;
        let to = m.experiences[link.to.index()].pose;
        let (s, co) = trig::sin_cos(from.yaw_rad);
        let ex = (to.x_m - (from.x_m + co * link.dx_m - s * link.dy_m)) * c;
        let ey = (to.y_m - (from.y_m + s * link.dx_m + co * link.dy_m)) * c;
        let eyaw = wrap_angle_rad(to.yaw_rad - (from.yaw_rad + link.dyaw_rad)) * c;
        let f = &mut m.experiences[link.from.index()].pose;
        (f.x_m, f.y_m, f.yaw_rad) = (f.x_m + ex, f.y_m + ey, wrap_angle_rad(f.yaw_rad + eyaw));
        let t = &mut m.experiences[link.to.index()].pose;
        (t.x_m, t.y_m, t.yaw_rad) = (t.x_m - ex, t.y_m - ey, wrap_angle_rad(t.yaw_rad - eyaw));
    }
}

#[test]
fn passes_on_dense_copies_equal_the_reference_pass_bit_for_bit() {
    let (mut m, _) = drifting_square();
    m.config.relaxation_tolerance_m = 0.0; // every pass runs, as in the reference
    let mut reference = m.clone();
    let poses = |m: &ExperienceMap| m.experiences().iter().map(|e| e.pose).collect::<Vec<_>>();
    for round in 0..3 {
        m.relax_passes(7);
        for _ in 0..7 {
            reference_pass(&mut reference);
        }
        assert_eq!(poses(&m), poses(&reference), "round {round}");
        // A loop closed between calls: the dense link list must pick up the new link.
        let last = m.experiences().len() - 1;
        for map in [&mut m, &mut reference] {
            map.integrate_odometry(0.3, 0.1, 0.05);
            map.travel_to(ExperienceId(last - 3 * (round + 1)), 1e3 + round as f64, true);
        }
    }
}

#[test]
fn relaxation_stops_at_the_fixed_point_of_an_inconsistent_loop() {
    let (mut m, _) = drifting_square();
    let passes = 10_000;
    let mut done = 0;
    while m.needs_relaxation && done < passes {
        m.relax_passes(1);
        done += 1;
    }
    assert!(done < passes, "did not converge in {passes} passes");
    // Converged although the links still disagree (the loop's odometry is inconsistent) ...
    assert!(m.link_error_m2() > 1e-4, "{}", m.link_error_m2());
    // ... and further passes barely move it: it is the fixed point.
    let before: Vec<Pose2> = m.experiences().iter().map(|e| e.pose).collect();
    m.needs_relaxation = true;
    m.relax_passes(100);
    let drift = before
        .iter()
        .zip(m.experiences())
        .map(|(a, e)| (a.x_m - e.pose.x_m).hypot(a.y_m - e.pose.y_m))
        .fold(0.0, f64::max);
    assert!(drift < 20.0 * m.config.relaxation_tolerance_m, "moved {drift} m after convergence ({done} passes)");
}

#[test]
fn frame_poses_follow_their_experiences_through_relaxation() {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    m.integrate_odometry(0.5, 0.0, 0.0);
    m.record_frame(); // before any experience: the odometry itself
    m.create_experience(ViewId(0), &packet(0.0, 0.0, 0.0), 0.0);
    m.integrate_odometry(1.0, 0.0, std::f64::consts::FRAC_PI_2);
    m.record_frame();
    let online = m.pose();
    let poses = m.frame_poses();
    assert_eq!(poses[0], Pose2 { x_m: 0.5, y_m: 0.0, yaw_rad: 0.0 });
    assert!((poses[1].x_m - online.x_m).abs() < 1e-12 && (poses[1].y_m - online.y_m).abs() < 1e-12);
    // Moving the experience (as relaxation does) moves the frame by the same rigid motion.
    m.experiences[0].pose = Pose2 { x_m: 2.0, y_m: 1.0, yaw_rad: std::f64::consts::FRAC_PI_2 };
    let moved = m.frame_poses()[1];
    // 1 m along the moved experience's heading (+y), then turned by a further 90°: (2, 2), facing −x.
    assert!((moved.x_m - 2.0).abs() < 1e-12 && (moved.y_m - 2.0).abs() < 1e-12, "{moved:?}");
    assert!((moved.yaw_rad - std::f64::consts::PI).abs() < 1e-12);
    assert_eq!(m.frame_anchors().len(), 2);
    assert!(m.check_state(1).is_ok());
}

#[test]
fn consistent_graph_needs_no_relaxation() {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    for k in 0..10 {
        m.integrate_odometry(0.5, 0.0, 0.1);
        m.create_experience(ViewId(k), &packet(k as f64, 0.0, 0.0), k as f64);
    }
    let poses: Vec<Pose2> = m.experiences().iter().map(|e| e.pose).collect();
    assert_eq!(m.relax(), 0.0);
    assert!(m.link_error_m2() < 1e-20);
    assert_eq!(poses, m.experiences().iter().map(|e| e.pose).collect::<Vec<_>>());
}

/// A map that creates experience k (view k) and then drives step k (forward metres, turn radians).
fn driven(config: ExperienceMapConfig, steps: impl Iterator<Item = (f64, f64)>) -> ExperienceMap {
    let mut m = ExperienceMap::new(&config, grid()).unwrap();
    for (k, (forward_m, turn_rad)) in steps.enumerate() {
        m.create_experience(ViewId(k), &packet(k as f64, 0.0, 0.0), k as f64);
        m.integrate_odometry(forward_m, 0.0, turn_rad);
    }
    m
}

#[test]
fn travelling_back_along_the_own_trail_keeps_the_pose_and_bends_nothing() {
    // Five experiences 0.25 m apart along x; the robot 0.1 m past the last one recognises the third.
    let trail = |config: ExperienceMapConfig| {
        let mut m = driven(config, (0..5).map(|_| (0.25, 0.02)));
        m.integrate_odometry(0.1, 0.0, 0.0);
        m
    };
    let mut m = trail(ExperienceMapConfig::default());
    let (before, poses) = (m.pose(), m.experiences().iter().map(|e| e.pose).collect::<Vec<_>>());
    assert!(m.travel_locally(ExperienceId(2), 5.0));
    assert_eq!(m.current(), Some(ExperienceId(2)));
    let after = m.pose();
    assert!((after.x_m - before.x_m).abs() < 1e-12 && (after.y_m - before.y_m).abs() < 1e-12);
    assert!(wrap_angle_rad(after.yaw_rad - before.yaw_rad).abs() < 1e-12);
    m.relax();
    for (e, p) in m.experiences().iter().zip(&poses) {
        assert!((e.pose.x_m - p.x_m).abs() < 1e-9 && (e.pose.y_m - p.y_m).abs() < 1e-9, "{:?} moved from {p:?}", e.pose);
    }
    // OpenRatSLAM's rule: the robot stands on the recognised experience.
    let mut open = trail(ExperienceMapConfig { own_trail_experiences: 0, recognition_variance: 0.0, ..Default::default() });
    open.travel_locally(ExperienceId(2), 5.0);
    assert_eq!(open.odometry_since_current(), Pose2::default());
}

#[test]
fn arriving_along_an_old_link_moves_the_robot_by_the_arrival_gains() {
    // An old pass of five experiences, the fourth made in a turn; the robot, 0.1 m and 0.2 rad off
    // the last one, recognises the fourth (linked to the last, off the one-experience own trail).
    let pass = |arrival_position_gain: f64, arrival_heading_gain: f64| {
        let config = ExperienceMapConfig { own_trail_experiences: 1, arrival_position_gain, arrival_heading_gain, ..Default::default() };
        let mut m = driven(config, [(0.25, 0.0), (0.25, 0.0), (0.25, 0.0), (0.25, 0.3), (0.1, 0.2)].into_iter());
        let before = m.pose();
        let links = m.links().len();
        assert!(!m.travel_locally(ExperienceId(3), 5.0), "the link exists: none is added");
        assert_eq!((m.current(), m.links().len()), (Some(ExperienceId(3)), links));
        (before, m.experiences()[3].pose.between(&before), m.pose(), m.odometry_since_current())
    };
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    // OpenRatSLAM: on the experience, heading included.
    let (_, _, _, since) = pass(1.0, 1.0);
    assert_eq!(since, Pose2::default());
    // Position only: on its position, with the robot's own heading.
    let (before, _, after, since) = pass(1.0, 0.0);
    assert!(close(since.x_m, 0.0) && close(since.y_m, 0.0) && close(after.yaw_rad, before.yaw_rad), "{since:?}");
    // Nothing: the pose stays, held in the experience's frame.
    let (before, _, after, _) = pass(0.0, 0.0);
    assert!(close(after.x_m, before.x_m) && close(after.y_m, before.y_m) && close(after.yaw_rad, before.yaw_rad));
    // Halfway: half of the offset is left, on each axis of the experience's frame.
    let (_, offset, _, since) = pass(0.5, 0.5);
    assert!(close(since.x_m, 0.5 * offset.x_m) && close(since.y_m, 0.5 * offset.y_m) && close(since.yaw_rad, 0.5 * offset.yaw_rad));
    assert!(offset.yaw_rad.abs() > 0.1, "the turn gives a heading offset to halve: {offset:?}");
}

#[test]
fn a_soft_recognition_bends_the_map_by_its_weight_and_the_robot_follows_the_bent_odometry() {
    // A square of 40 experiences 0.25 m apart, left turns at the corners, whose odometry ends 0.2 m to
    // the left of the start; the robot then recognises experience 0.
    let square = |config: ExperienceMapConfig| {
        let corner = |k: usize| if k % 10 == 9 { std::f64::consts::FRAC_PI_2 } else { 0.0 };
        let mut m = driven(config, (0..40).map(|k| (0.25, corner(k))));
        m.integrate_odometry(0.0, 0.2, 0.0);
        m
    };
    let recognised = |recognition_variance: f64| {
        let mut m = square(ExperienceMapConfig { own_trail_experiences: 3, recognition_variance, ..Default::default() });
        assert!(m.travel_locally(ExperienceId(0), 100.0));
        m.relax();
        m
    };
    // The link weighs as one odometry link against the loop's 39: it keeps 1/40 of the 0.2 m, and the
    // robot stands where the bent map's odometry puts it, 5 mm from experience 0.
    let gap = recognised(1.0).offset_to(ExperienceId(0));
    assert!((gap.x_m.hypot(gap.y_m) - 0.2 / 40.0).abs() < 2e-4 && gap.yaw_rad.abs() < 1e-9, "{gap:?}");
    // Ten times the variance: the link keeps 10/49 of it.
    let gap = recognised(10.0).offset_to(ExperienceId(0));
    assert!((gap.x_m.hypot(gap.y_m) - 0.2 * 10.0 / 49.0).abs() < 2e-3, "{gap:?}");
    // OpenRatSLAM's snap: the robot stands on experience 0.
    let snap = recognised(0.0);
    assert_eq!(snap.odometry_since_current(), Pose2::default());
}

#[test]
fn pose_is_current_experience_plus_odometry_since() {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    m.integrate_odometry(1.0, 0.0, std::f64::consts::FRAC_PI_2);
    m.create_experience(ViewId(0), &packet(0.0, 0.0, 0.0), 0.0);
    m.integrate_odometry(2.0, 0.0, 0.0);
    let p = m.pose();
    assert!((p.x_m - 1.0).abs() < 1e-12 && (p.y_m - 2.0).abs() < 1e-12, "{p:?}");
    assert_eq!(m.experiences_per_view(), vec![1]);
}

#[test]
fn hops_follow_the_requested_direction() {
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    for k in 0..6 {
        m.integrate_odometry(0.5, 0.0, 0.0);
        m.create_experience(ViewId(k), &packet(k as f64, 0.0, 0.0), k as f64);
    }
    assert_eq!(m.hops_between(ExperienceId(1), ExperienceId(4), 5, Direction::Forward), Some(3));
    assert_eq!(m.hops_between(ExperienceId(4), ExperienceId(1), 5, Direction::Forward), None);
    assert_eq!(m.hops_between(ExperienceId(4), ExperienceId(1), 5, Direction::Backward), Some(3));
    assert_eq!(m.hops_between(ExperienceId(0), ExperienceId(5), 3, Direction::Either), None);
}

/// Relaxation as one combined update of position and heading per link, pass after pass: the
/// definition that [`ExperienceMap::relax_passes`] must follow bit for bit.
fn relax_one_link_at_a_time(map: &ExperienceMap, passes: usize) -> (Vec<[f64; 3]>, f64) {
    let c = map.config.correction;
    let mut poses: Vec<[f64; 3]> =
        map.experiences.iter().map(|e| [e.pose.x_m, e.pose.y_m, e.pose.yaw_rad]).collect();
    let mut moved = 0.0;
    for _ in 0..passes {
        let start = poses.clone();
        for link in &map.links {
            let (from, to) = (poses[link.from.index()], poses[link.to.index()]);
            let (s, co) = trig::sin_cos(from[2]);
            let predicted_x = from[0] + co * link.dx_m - s * link.dy_m;
            let predicted_y = from[1] + s * link.dx_m + co * link.dy_m;
            let ex = (to[0] - predicted_x) * c;
            let ey = (to[1] - predicted_y) * c;
            let eyaw = wrap_angle_rad(to[2] - (from[2] + link.dyaw_rad)) * c;
            poses[link.from.index()] = [from[0] + ex, from[1] + ey, wrap_angle_rad(from[2] + eyaw)];
            // A link from an experience to itself ends where the update of its start left it.
            let to = poses[link.to.index()];
            poses[link.to.index()] = [to[0] - ex, to[1] - ey, wrap_angle_rad(to[2] - eyaw)];
        }
        moved = start.iter().zip(&poses).fold(0.0f64, |m, (a, b)| {
            let d = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).max(wrap_angle_rad(b[2] - a[2]).abs());
            if d > m { d } else { m }
        });
        if moved < map.config.relaxation_tolerance_m {
            break;
        }
    }
    (poses, moved)
}

#[test]
fn relaxation_gives_the_one_link_at_a_time_update_bit_for_bit() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid()).unwrap();
    m.create_experience(ViewId(0), &packet(0.0, 0.0, 0.0), 0.0);
    let mut time_s = 0.0;
    let mut compared = 0;
    for step in 0..1500 {
        m.integrate_odometry(rng.random_range(0.0..0.3), rng.random_range(-0.05..0.05), rng.random_range(-0.4..0.4));
        time_s += 1.0;
        if step % 97 == 13 {
            // Now and then a link from an experience to itself (no map step makes one, a map read
            // from a file may hold one), in the middle of a chain.
            let here = m.current.unwrap();
            m.push_link(here, here, time_s, false);
        }
        if step % 11 == 5 && m.len() > 10 {
            // Back to the start of the last link (no new link): the next link starts off the chain.
            let back = m.links.last().unwrap().from;
            assert!(!m.travel_to(back, time_s, false));
        } else if step % 7 == 3 && m.len() > 10 {
            // Loop closures to old experiences, some in bursts (links that start where the last ended).
            let target = rng.random_range(0..m.len() - 5);
            m.travel_to(ExperienceId(target), time_s, true);
        } else {
            m.create_experience(ViewId(step), &packet(0.0, 0.0, 0.0), time_s);
        }
        if step % 50 == 49 {
            // Tolerance 0 with few passes, then the default tolerance (passes stop early), both on the
            // graph as it grows: the link lists kept between calls must follow the appends.
            for (passes, tolerance) in [(3, 0.0), (40, 1e-5)] {
                m.config.relaxation_tolerance_m = tolerance;
                m.needs_relaxation = true;
                let (expected, expected_moved) = relax_one_link_at_a_time(&m, passes);
                let moved = m.relax_passes(passes);
                assert_eq!(moved.to_bits(), expected_moved.to_bits(), "step {step}, {passes} passes");
                for (i, (e, want)) in m.experiences.iter().zip(&expected).enumerate() {
                    let got = [e.pose.x_m, e.pose.y_m, e.pose.yaw_rad];
                    assert!(
                        got.iter().zip(want).all(|(a, b)| a.to_bits() == b.to_bits()),
                        "step {step}, experience {i}: {got:?} against {want:?}"
                    );
                }
                compared += 1;
            }
        }
    }
    assert_eq!(compared, 60);
    assert!(m.links.iter().filter(|l| l.loop_closure).count() > 100);
    assert!(m.relax_scratch.chains.len() > 100, "{} chains", m.relax_scratch.chains.len());
    assert!(m.links.iter().filter(|l| l.from == l.to).count() > 10);
}

#[test]
fn the_largest_move_is_the_plain_fold_bit_for_bit_and_restarts_the_pass() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let plain = |a: &[[f64; 2]], b: &[[f64; 2]], ay: &[f64], by: &[f64]| {
        (0..b.len()).fold(0.0f64, |m, i| {
            let turn = wrap_angle_rad(by[i] - ay[i]).abs();
            let d = (b[i][0] - a[i][0]).abs().max((b[i][1] - a[i][1]).abs()).max(turn);
            if d > m { d } else { m }
        })
    };
    use std::f64::consts::PI;
    let specials = [PI, -PI, 2.0 * PI, -2.0 * PI, 3.0, -3.0, 0.0, -0.0, 7.0, f64::NAN];
    for n in [0, 1, 3, 4, 5, 17, 1000] {
        for round in 0..40 {
            let small = |rng: &mut rand_chacha::ChaCha8Rng| rng.random_range(-1e-3..1e-3);
            let a: Vec<[f64; 2]> = (0..n).map(|_| [small(&mut rng), small(&mut rng)]).collect();
            let b: Vec<[f64; 2]> = (0..n).map(|_| [small(&mut rng), small(&mut rng)]).collect();
            let ay: Vec<f64> = (0..n).map(|_| rng.random_range(-PI..=PI)).collect();
            let mut by: Vec<f64> = ay.iter().map(|&y| wrap_angle_rad(y + rng.random_range(-1e-3..1e-3))).collect();
            // Some rounds with headings that cross ±π, sit on the wrap's edges, are unwrapped or NaN.
            if round % 2 == 1 && n > 0 {
                for k in 0..n.min(5) {
                    let i = rng.random_range(0..n);
                    by[i] = ay[i] + specials[(round / 2 + k) % specials.len()];
                }
            }
            let want = plain(&a, &b, &ay, &by);
            let (mut start, mut start_yaw) = (a.clone(), ay.clone());
            let got = largest_move_and_restart(&mut start, &b, &mut start_yaw, &by);
            assert_eq!(got.to_bits(), want.to_bits(), "n {n}, round {round}: {got} against {want}");
            // The end of the pass is the next pass's start.
            assert!(start.iter().flatten().zip(b.iter().flatten()).all(|(s, e)| s.to_bits() == e.to_bits()));
            assert!(start_yaw.iter().zip(&by).all(|(s, e)| s.to_bits() == e.to_bits()));
        }
    }
}
