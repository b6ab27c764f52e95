use super::*;
use crate::experience_map::{ExperienceMapConfig, PoseCellGrid};
use crate::ids::ViewId;
use crate::pose_cells::PacketCentre;

/// A straight old trajectory of 20 experiences 0.25 m apart along +x, then the robot elsewhere.
fn old_corridor() -> ExperienceMap {
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid).unwrap();
    for k in 0..40 {
        let p = PacketCentre { x_cells: k as f64, ..Default::default() };
        m.create_experience(ViewId(k), &p, k as f64);
        m.integrate_odometry(0.25, 0.0, 0.0);
    }
    m
}

fn config(l: usize) -> LoopClosureConfig {
    LoopClosureConfig { sequence_length: l, ..Default::default() }
}

#[test]
fn a_consistent_sequence_is_accepted_only_when_complete() {
    let mut map = old_corridor();
    let mut v = LoopClosureVerifier::new(&config(4)).unwrap();
    for (i, m) in [2usize, 3, 4, 5].into_iter().enumerate() {
        if i > 0 {
            v.integrate_odometry(0.25, 0.0, 0.0);
        }
        let verdict = v.observe(&mut map, Some(ExperienceId(m)));
        assert_eq!(verdict.rejected, vec![]);
        if i < 3 {
            assert_eq!(verdict.accepted, None, "accepted after {} recognitions", i + 1);
        } else {
            assert_eq!(verdict.accepted, Some([2, 3, 4, 5].map(ExperienceId).to_vec()));
        }
    }
    assert_eq!(v.pending_len(), 0);
}

/// One pending sequence at a time: what does not follow it ends it at once.
fn single(l: usize) -> LoopClosureConfig {
    LoopClosureConfig { max_pending_sequences: 1, ..config(l) }
}

#[test]
fn out_of_order_and_odometry_mismatch_are_rejected() {
    let mut map = old_corridor();
    let mut v = LoopClosureVerifier::new(&single(4)).unwrap();
    v.observe(&mut map, Some(ExperienceId(10)));
    v.integrate_odometry(0.25, 0.0, 0.0);
    v.observe(&mut map, Some(ExperienceId(11)));
    // A jump far along the trajectory: out of order.
    v.integrate_odometry(0.25, 0.0, 0.0);
    let verdict = v.observe(&mut map, Some(ExperienceId(30)));
    assert_eq!(verdict.rejected, vec![(ExperienceId(11), 2, RejectionReason::OutOfOrder)]);
    assert_eq!(v.pending_len(), 1);
    // Direction reversal after a forward step is out of order too.
    v.integrate_odometry(0.25, 0.0, 0.0);
    assert_eq!(v.observe(&mut map, Some(ExperienceId(31))).rejected, vec![]);
    v.integrate_odometry(-0.25, 0.0, 0.0);
    let verdict = v.observe(&mut map, Some(ExperienceId(30)));
    assert_eq!(verdict.rejected.iter().map(|r| r.2).collect::<Vec<_>>(), vec![RejectionReason::OutOfOrder]);
    // The map says 3 × 0.25 m, odometry says 2 m: mismatch.
    v.clear();
    v.observe(&mut map, Some(ExperienceId(20)));
    v.integrate_odometry(2.0, 0.0, 0.0);
    let verdict = v.observe(&mut map, Some(ExperienceId(23)));
    assert_eq!(verdict.rejected, vec![(ExperienceId(20), 1, RejectionReason::OdometryMismatch)]);
}

#[test]
fn a_stray_alias_starts_a_sequence_beside_the_true_one_which_goes_on() {
    // The robot drives along the old corridor (10, 11, 12, 13 …, 0.25 m apart); after 11 one frame
    // recognises 30, 5 m on. With two sequences pending, 30 starts its own and the first goes on.
    let mut map = old_corridor();
    let mut v = LoopClosureVerifier::new(&config(4)).unwrap();
    fn step(v: &mut LoopClosureVerifier, map: &mut ExperienceMap, m: usize) -> Verdict {
        v.integrate_odometry(0.25, 0.0, 0.0);
        v.observe(map, Some(ExperienceId(m)))
    }
    v.observe(&mut map, Some(ExperienceId(10)));
    assert_eq!(step(&mut v, &mut map, 11).rejected, vec![]);
    assert_eq!(step(&mut v, &mut map, 30).rejected, vec![], "the alias broke the pending sequence");
    assert_eq!(v.pending_len(), 2);
    assert_eq!(step(&mut v, &mut map, 13).rejected, vec![], "12 was the alias's frame, 13 follows 11 in 2 hops");
    // 30's sequence has taken nothing since (13 and 14 are out of its order); the acceptance ends it.
    let verdict = step(&mut v, &mut map, 14);
    assert_eq!(verdict.rejected, vec![]);
    assert_eq!(verdict.accepted, Some([10, 11, 13, 14].map(ExperienceId).to_vec()));
    assert_eq!(v.pending_len(), 0);
    // One sequence at a time: the alias ends the true sequence, which never completes.
    let mut map = old_corridor();
    let mut one = LoopClosureVerifier::new(&single(4)).unwrap();
    one.observe(&mut map, Some(ExperienceId(10)));
    for (m, odometry) in [(11, 0.25), (30, 0.25), (13, 0.5), (14, 0.25)] {
        one.integrate_odometry(odometry, 0.0, 0.0);
        assert_eq!(one.observe(&mut map, Some(ExperienceId(m))).accepted, None);
    }
    let bad = LoopClosureConfig { max_pending_sequences: 0, ..Default::default() };
    assert!(bad.validate("loop_closure").unwrap_err().to_string().contains("max_pending_sequences"));
}

#[test]
fn gaps_interrupt_a_pending_sequence() {
    let mut map = old_corridor();
    let mut v = LoopClosureVerifier::new(&config(3)).unwrap();
    v.observe(&mut map, Some(ExperienceId(5)));
    assert_eq!(v.observe(&mut map, None).rejected, vec![]);
    assert_eq!(v.observe(&mut map, None).rejected, vec![]);
    assert_eq!(v.observe(&mut map, None).rejected, vec![(ExperienceId(5), 1, RejectionReason::Interrupted)]);
}

#[test]
fn reverse_traversal_is_consistent_and_locality_uses_hops() {
    let mut map = old_corridor();
    let mut v = LoopClosureVerifier::new(&config(3)).unwrap();
    v.observe(&mut map, Some(ExperienceId(20)));
    for m in [19, 18] {
        // Driving backwards along the old corridor: the map displacement is −0.25 m.
        v.integrate_odometry(-0.25, 0.0, 0.0);
        let verdict = v.observe(&mut map, Some(ExperienceId(m)));
        assert_eq!(verdict.rejected, vec![]);
        if m == 18 {
            assert_eq!(verdict.accepted, Some([20, 19, 18].map(ExperienceId).to_vec()));
        }
    }
    // The current experience is 39: 35 is local, 20 is not.
    assert!(v.is_local(&mut map, ExperienceId(35)));
    assert!(!v.is_local(&mut map, ExperienceId(20)));
}

#[test]
fn the_drift_bound_grows_with_the_path_that_joins_robot_and_experience() {
    // The robot is at x = 10 m, at the end of the corridor it has just driven: 37 is 0.75 m behind it,
    // 2 is 9.5 m behind it, and 9.5 m of links join them.
    let map = old_corridor();
    let bound = LoopClosureConfig { drift_tolerance_m: 1.0, drift_tolerance_fraction: 0.1, ..config(3) };
    let v = LoopClosureVerifier::new(&bound).unwrap();
    assert!(v.within_drift(&map, ExperienceId(37)), "a correction within the absolute tolerance");
    assert!(!v.within_drift(&map, ExperienceId(2)), "9.5 m asked after 9.5 m of odometry: 1 m + 10 % allows 1.95 m");
    let loose = LoopClosureConfig { drift_tolerance_fraction: 0.95, ..bound.clone() };
    assert!(LoopClosureVerifier::new(&loose).unwrap().within_drift(&map, ExperienceId(2)), "1 m + 95 % of 9.5 m ≥ 9.5 m");
    let off = LoopClosureConfig { drift_tolerance_m: f64::INFINITY, ..config(3) };
    assert!(LoopClosureVerifier::new(&off).unwrap().within_drift(&map, ExperienceId(2)));
    let bad = LoopClosureConfig { drift_tolerance_fraction: f64::NAN, ..config(3) };
    assert!(bad.validate("loop_closure").unwrap_err().to_string().contains("loop_closure.drift_tolerance_fraction"));
}

/// Steps of 1 m round a square of `side_m` (left turns of 90° at the corners), every step turning
/// `drift_deg_per_m` more than it should: a heading drift of odometry.
fn drifting_square(side_m: usize, drift_deg_per_m: f64) -> Vec<Pose2> {
    (0..4 * side_m)
        .map(|k| {
            let corner = if (k + 1) % side_m == 0 { std::f64::consts::FRAC_PI_2 } else { 0.0 };
            Pose2 { x_m: 1.0, y_m: 0.0, yaw_rad: corner + drift_deg_per_m.to_radians() }
        })
        .collect()
}

#[test]
fn spreading_the_heading_misclosure_explains_a_heading_drift_and_leaves_an_alias_offset() {
    let steps = drifting_square(25, 0.18);
    let chain = steps.iter().fold(Pose2::default(), |a, s| a.compose(s));
    assert!(chain.x_m.hypot(chain.y_m) > 5.0, "18° of drift opens the 100 m loop by {chain:?}");
    let left = residual_after_spreading_heading(&steps);
    assert!(left.x_m.hypot(left.y_m) < 1e-9 && left.yaw_rad.abs() < 1e-12, "{left:?}");
    // A wrong track width: every corner turns 3 % too far, the straights are exact.
    let corners: Vec<Pose2> = drifting_square(25, 0.0)
        .into_iter()
        .map(|s| Pose2 { yaw_rad: s.yaw_rad * 1.03, ..s })
        .collect();
    let chain = corners.iter().fold(Pose2::default(), |a, s| a.compose(s));
    assert!(chain.x_m.hypot(chain.y_m) > 2.0, "{chain:?}");
    let left = residual_after_spreading_heading(&corners);
    assert!(left.x_m.hypot(left.y_m) < 1e-9, "{left:?}");
    // The same loop ending 6 m to the side (a parallel corridor): the offset is what is left, to within
    // the swing of that 6 m step itself, which takes 6/106 of the spread turn (±0.4 m).
    let mut alias = steps.clone();
    alias.push(Pose2 { x_m: 0.0, y_m: 6.0, yaw_rad: 0.0 });
    let left = residual_after_spreading_heading(&alias);
    assert!((left.x_m.hypot(left.y_m) - 6.0).abs() < 0.4, "{left:?}");
}

#[test]
fn the_drift_bound_accepts_what_a_heading_drift_explains_and_rejects_an_alias() {
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    let map_of = |steps: &[Pose2]| {
        let mut m = ExperienceMap::new(&ExperienceMapConfig::default(), grid).unwrap();
        for (k, s) in steps.iter().enumerate() {
            m.create_experience(ViewId(k), &PacketCentre { x_cells: k as f64, ..Default::default() }, k as f64);
            m.integrate_odometry(s.x_m, s.y_m, s.yaw_rad);
        }
        m
    };
    // Round the drifting 100 m square and back at experience 0: 18° and over 5 m asked; 1 m + 3 % of the
    // 100 m path allows 3 m, 20° + 0.4°/m allows 60°.
    let steps = drifting_square(25, 0.18);
    let map = map_of(&steps);
    let spread = LoopClosureVerifier::new(&config(3)).unwrap();
    let drift = spread.closure_drift(&map, ExperienceId(0)).unwrap();
    assert!((drift.path_m - 100.0).abs() < 1e-9 && (drift.heading_deg - 18.0).abs() < 1e-6, "{drift:?}");
    assert!(drift.position_m < 1e-6, "{drift:?}");
    assert!(spread.within_drift(&map, ExperienceId(0)));
    let whole = LoopClosureVerifier::new(&LoopClosureConfig { drift_spread_heading: false, ..config(3) }).unwrap();
    assert!(whole.closure_drift(&map, ExperienceId(0)).unwrap().position_m > 5.0);
    assert!(!whole.within_drift(&map, ExperienceId(0)), "the whole correction is beyond 1 m + 2 %");
    // In a parallel corridor 6 m over, the same loop asks 6 m that no heading drift explains.
    let mut alias = steps.clone();
    alias.last_mut().unwrap().y_m = 6.0;
    let map = map_of(&alias);
    let drift = spread.closure_drift(&map, ExperienceId(0)).unwrap();
    assert!((drift.position_m - 6.0).abs() < 0.4, "{drift:?}");
    assert!(!spread.within_drift(&map, ExperienceId(0)));
}

#[test]
fn the_drift_bound_learns_the_drift_that_accepted_closures_measure() {
    // As above: 2 asks 9.5 m after 9.5 m of path, beyond 1 m + 10 %.
    let map = old_corridor();
    let bound = LoopClosureConfig { drift_tolerance_m: 1.0, drift_tolerance_fraction: 0.1, ..config(3) };
    let mut v = LoopClosureVerifier::new(&bound).unwrap();
    assert_eq!(v.drift_rates(), [0.1, bound.drift_heading_deg_per_m]);
    assert!(!v.within_drift(&map, ExperienceId(2)));
    // A closure at 20 measures (5 m − 1 m) / 5 m = 0.8 m of drift per metre; twice that allows 2.
    let asks = |v: &LoopClosureVerifier, m: usize| v.closure_drift(&map, ExperienceId(m)).unwrap();
    let at_20 = asks(&v, 20);
    v.learn_drift(&at_20);
    assert!((v.drift_rates()[0] - 1.6).abs() < 1e-6, "{:?}", v.drift_rates());
    assert!(v.within_drift(&map, ExperienceId(2)));
    // A closure within the absolute tolerance measures no drift: the median of (0, 0.8, 0) is 0.
    let (at_37, at_38) = (asks(&v, 37), asks(&v, 38));
    v.learn_drift(&at_37);
    v.learn_drift(&at_38);
    assert_eq!(v.drift_rates()[0], 0.1);
    // With learning off the configured rates hold whatever the closures measured.
    let mut fixed = LoopClosureVerifier::new(&LoopClosureConfig { drift_learning_factor: 0.0, ..bound }).unwrap();
    fixed.learn_drift(&at_20);
    assert_eq!(fixed.drift_rates()[0], 0.1);
    assert!(!fixed.within_drift(&map, ExperienceId(2)));
}

#[test]
fn the_signed_heading_check_follows_the_measured_bias_and_refuses_an_alias_against_it() {
    // What closures ask, by hand: misclosure and forward distance along their paths (degrees, m).
    let asks = |misclosure_deg: f64, forward_m: f64| ClosureDrift {
        position_m: 0.0,
        heading_deg: misclosure_deg.abs(),
        path_m: forward_m.abs(),
        misclosure_deg,
        forward_m,
        turn_deg: misclosure_deg,
    };
    let signed = LoopClosureConfig { heading_bias_residual_deg_per_m: 0.2, ..Default::default() };
    let mut v = LoopClosureVerifier::new(&signed).unwrap();
    // Before any closure only the unsigned bound holds: 20° + 0.4°/m × 100 m = 60° takes both.
    let (alias, true_closure) = (asks(40.0, 100.0), asks(-30.0, 100.0));
    assert!(v.heading_bias().is_none());
    assert!(v.drift_within(&alias) && v.drift_within(&true_closure));
    // A path under 40 m measures no bias; a 50 m one measures −18° / 50 m = −0.36°/m.
    v.learn_drift(&asks(-5.0, 10.0));
    assert!(v.heading_bias().is_none());
    v.learn_drift(&asks(-18.0, 50.0));
    assert!((v.heading_bias().unwrap() + 0.36).abs() < 1e-12);
    // Over 100 m the bias predicts −36°: −30° is 6° off, within 20° + 0.2°/m × 100 m = 40°; +40° is
    // 76° off and refused. Driven backwards the prediction turns round with the distance.
    assert!(v.drift_within(&true_closure));
    assert!(!v.drift_within(&alias));
    assert!(v.drift_within(&asks(30.0, -100.0)) && !v.drift_within(&asks(-40.0, -100.0)));
    // The residual is an angle: +170° and −166° (wrapped) are 24° apart, not 336°.
    let mut wrapped = LoopClosureVerifier::new(&signed).unwrap();
    wrapped.learn_drift(&asks(-40.0, 40.0));
    let far = ClosureDrift { heading_deg: 10.0, ..asks(170.0, 194.0) };
    assert!(wrapped.drift_within(&far), "−1°/m × 194 m = −194° ≡ 166°, 4° from 170°");
    // inf leaves the unsigned bound alone.
    let unsigned = LoopClosureConfig { heading_bias_residual_deg_per_m: f64::INFINITY, ..Default::default() };
    let mut off = LoopClosureVerifier::new(&unsigned).unwrap();
    off.learn_drift(&asks(-18.0, 50.0));
    assert!(off.drift_within(&alias));
}

#[test]
fn a_recognition_facing_the_other_way_is_rejected() {
    // The robot drives along +x (map heading 0); an old corridor traversed along −x, 40 m away,
    // aliases it in mirror image: each step is consistent, but the headings are 180° apart.
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    let mut map = ExperienceMap::new(&ExperienceMapConfig::default(), grid).unwrap();
    map.create_experience(ViewId(0), &PacketCentre::default(), 0.0);
    map.integrate_odometry(0.0, 0.0, std::f64::consts::PI);
    for k in 1..20 {
        map.create_experience(ViewId(k), &PacketCentre { x_cells: k as f64, ..Default::default() }, k as f64);
        map.integrate_odometry(0.25, 0.0, 0.0);
    }
    // Turn round and drive back 40 m through new experiences; now heading ≈ 0 in the map.
    map.integrate_odometry(0.0, 0.0, std::f64::consts::PI);
    for k in 20..60 {
        map.create_experience(ViewId(k), &PacketCentre::default(), k as f64);
        map.integrate_odometry(1.0, 0.0, 0.0);
    }
    let mut v = LoopClosureVerifier::new(&config(3)).unwrap();
    let verdict = v.observe(&mut map, Some(ExperienceId(5)));
    assert_eq!(verdict.rejected, vec![(ExperienceId(5), 1, RejectionReason::HeadingMismatch)]);
    assert_eq!(v.pending_len(), 0);
    // With the check off (180°) the same recognitions form a sequence.
    let mut off = LoopClosureVerifier::new(&LoopClosureConfig { max_heading_difference_deg: 180.0, ..config(3) }).unwrap();
    assert_eq!(off.observe(&mut map, Some(ExperienceId(5))).rejected, vec![]);
    assert_eq!(off.pending_len(), 1);
    // A heading within the limit (the old corridor's own direction) is accepted.
    map.integrate_odometry(0.0, 0.0, std::f64::consts::PI - 0.5);
    assert_eq!(v.observe(&mut map, Some(ExperienceId(5))).rejected, vec![]);
    let bad = LoopClosureConfig { max_heading_difference_deg: 0.0, ..Default::default() };
    assert!(bad.validate("loop_closure").unwrap_err().to_string().contains("max_heading_difference_deg"));
    // A pending sequence along the robot's own direction (experiences 20.., 1 m apart) survives a
    // stray mirror-image recognition between two of its own: to it that frame has no recognition.
    map.integrate_odometry(0.0, 0.0, 0.5 - std::f64::consts::PI);
    let mut v = LoopClosureVerifier::new(&config(3)).unwrap();
    assert_eq!(v.observe(&mut map, Some(ExperienceId(25))).rejected, vec![]);
    v.integrate_odometry(0.5, 0.0, 0.0);
    assert_eq!(v.observe(&mut map, Some(ExperienceId(5))).rejected, vec![(ExperienceId(5), 1, RejectionReason::HeadingMismatch)]);
    assert_eq!(v.pending_len(), 1, "the alias broke the pending sequence");
    v.integrate_odometry(0.5, 0.0, 0.0);
    assert_eq!(v.observe(&mut map, Some(ExperienceId(26))).rejected, vec![]);
    assert_eq!(v.pending_len(), 2);
    // More mirror-image frames than `max_gap_frames` (2) in a row interrupt it like missing ones.
    assert_eq!(v.observe(&mut map, Some(ExperienceId(5))).rejected, vec![(ExperienceId(5), 1, RejectionReason::HeadingMismatch)]);
    assert_eq!(v.observe(&mut map, Some(ExperienceId(5))).rejected, vec![(ExperienceId(5), 1, RejectionReason::HeadingMismatch)]);
    let verdict = v.observe(&mut map, Some(ExperienceId(5)));
    assert_eq!(verdict.rejected, vec![(ExperienceId(26), 2, RejectionReason::Interrupted), (ExperienceId(5), 1, RejectionReason::HeadingMismatch)]);
    assert_eq!(v.pending_len(), 0);
}
