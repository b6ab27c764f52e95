use super::*;

fn packet_at(k: usize) -> PacketCentre {
    // 0.1 m per frame = 0.4 cells of 0.25 m, wrapping in a 30-cell network.
    PacketCentre { x_cells: (k as f64 * 0.4) % 30.0, y_cells: 15.0, theta_cells: 0.0, peak_activity: 0.05 }
}

fn maps(probabilities: Vec<f64>) -> ExperienceMaps {
    let config = MultiEmConfig {
        enabled: true,
        map_count: probabilities.len(),
        acceptance_probabilities: probabilities,
        ..Default::default()
    };
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    ExperienceMaps::new(&ExperienceMapConfig::default(), &without_drift_bound(), &config, grid).unwrap()
}

/// One map (multi-EM off) with the safeguard `closure`.
fn single_map(closure: &LoopClosureConfig) -> ExperienceMaps {
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    ExperienceMaps::new(&ExperienceMapConfig::default(), closure, &MultiEmConfig::default(), grid).unwrap()
}

/// The safeguard without its drift bound: the aliased corridor's false closure then completes, so
/// that the tests can follow what the maps make of it.
fn without_drift_bound() -> LoopClosureConfig {
    LoopClosureConfig { drift_tolerance_m: f64::INFINITY, drift_heading_tolerance_deg: f64::INFINITY, ..Default::default() }
}

/// A straight corridor at 0.1 m per 0.1 s frame; frames 60..70 see views 5..15 again with the
/// pose cell packet that learnt them (perceptual aliasing), although the robot is 5.5 m further on.
fn run_aliased_corridor(m: &mut ExperienceMaps, frames: usize) -> Vec<SlamEvent> {
    let mut events = Vec::new();
    for k in 0..frames {
        let (view, packet) = if (60..70).contains(&k) { (k - 55, packet_at(k - 55)) } else { (k, packet_at(k)) };
        let input = MapInput { view_id: ViewId(view), packet, odometry: [0.1, 0.0, 0.0], time_s: k as f64 * 0.1 };
        m.step(&input, &mut events);
    }
    events
}

#[test]
fn config_validation_names_fields() {
    let bad = MultiEmConfig { enabled: true, map_count: 3, ..Default::default() };
    let err = bad.validate("multi_em").unwrap_err().to_string();
    assert!(err.starts_with("multi_em.acceptance_probabilities:"), "{err}");
    let bad = MultiEmConfig { acceptance_probabilities: vec![1.0, 2.0, 0.5, 0.5], enabled: true, ..Default::default() };
    assert!(bad.validate("m").unwrap_err().to_string().starts_with("m.acceptance_probabilities[1]:"));
    MultiEmConfig::default().validate("multi_em").unwrap();
}

#[test]
fn a_map_that_made_a_false_closure_is_replaced_by_the_best() {
    // Maps 0 and 1 never accept closures; map 2 accepts the false one.
    let mut m = maps(vec![0.0, 0.0, 1.0]);
    let events = run_aliased_corridor(&mut m, 200);
    let accepted: Vec<_> = events.iter().filter(|e| matches!(e, SlamEvent::LoopClosureAccepted { .. })).collect();
    assert_eq!(accepted.len(), 1, "{accepted:?}");
    assert!(matches!(accepted[0], SlamEvent::LoopClosureAccepted { map: 2, .. }));
    let replaced: Vec<_> = events.iter().filter(|e| matches!(e, SlamEvent::MapReplaced { .. })).collect();
    assert!(!replaced.is_empty(), "no replacement");
    assert!(matches!(replaced[0], SlamEvent::MapReplaced { replaced: 2, by: 0 | 1 }), "{replaced:?}");
    // After the replacement map 2 is an odometric copy: no loop closure link remains, and no record
    // of its own provisional closure (whose link index means nothing in the copy).
    assert!(m.hypotheses()[2].map.links().iter().all(|l| !l.loop_closure));
    assert!(m.hypotheses()[2].provisional.is_empty() && m.hypotheses()[2].closures_made.is_empty());
    assert_ne!(m.best_index(), 2);
}

#[test]
fn single_map_accepts_verified_closures_and_reports_motion() {
    let mut m = single_map(&without_drift_bound());
    let events = run_aliased_corridor(&mut m, 100);
    assert_eq!(m.hypotheses().len(), 1);
    let accepted: Vec<_> = events.iter().filter(|e| matches!(e, SlamEvent::LoopClosureAccepted { map: 0, .. })).collect();
    assert_eq!(accepted.len(), 1);
    // The event says what the closure asked of the map, against the path that joined its ends.
    let SlamEvent::LoopClosureAccepted { drift: Some(drift), .. } = accepted[0] else { panic!("no drift: {accepted:?}") };
    assert!(drift.path_m > 0.0 && drift.position_m.is_finite() && drift.heading_deg.is_finite(), "{drift:?}");
    assert!(events.iter().any(|e| matches!(e, SlamEvent::NewExperience { .. })));
    // The closure came after the 5th consistent recognition (frames 60..64), not before.
    let first = events.iter().position(|e| matches!(e, SlamEvent::LoopClosureAccepted { .. })).unwrap();
    let new_before = events[..first].iter().filter(|e| matches!(e, SlamEvent::NewExperience { .. })).count();
    assert_eq!(new_before, 60);
}

#[test]
fn the_drift_bound_rejects_the_corridor_alias() {
    // The alias asks the map to move the robot 5.5 m back, after 6 m of odometry that drifted not at all.
    let mut m = single_map(&LoopClosureConfig::default());
    let events = run_aliased_corridor(&mut m, 100);
    assert!(!events.iter().any(|e| matches!(e, SlamEvent::LoopClosureAccepted { .. })), "{events:?}");
    assert!(events.iter().any(|e| matches!(e, SlamEvent::LoopClosureRejected { reason: RejectionReason::BeyondDrift, .. })));
    assert!(m.best().links().iter().all(|l| !l.loop_closure));
}

#[test]
fn a_closure_odometry_cannot_vouch_for_is_undone_at_the_finish_with_its_ride() {
    // Without a heading bound (∞) every closure's bound is at its cap: the corridor's false closure
    // is taken online and is provisional; nothing confirms it before the finish.
    let mut m = single_map(&without_drift_bound());
    let mut events = run_aliased_corridor(&mut m, 100);
    assert_eq!(events.iter().filter(|e| matches!(e, SlamEvent::LoopClosureAccepted { .. })).count(), 1);
    assert!(m.best().links().iter().any(|l| l.active && l.loop_closure));
    let online = m.best().frame_poses();
    let first = online[0];
    assert!(first.between(&online[99]).x_m < 9.0, "online, the closure pulled the robot back");
    let before = events.len();
    m.finish(&mut events);
    assert!(
        matches!(events[before..], [SlamEvent::LoopClosureUndone { map: 0, contradictions: 0, .. }]),
        "{:?}",
        &events[before..]
    );
    assert!(m.best().links().iter().all(|l| !(l.active && l.loop_closure)));
    // The finished map is the odometry: 0.1 m a frame along x, the frames after the closure included.
    let poses = m.best().frame_poses();
    for (k, p) in poses.iter().enumerate() {
        let r = poses[0].between(p);
        assert!((r.x_m - 0.1 * k as f64).abs() < 1e-9 && r.y_m.abs() < 1e-9, "frame {k}: {r:?}");
    }
    let mut again = Vec::new();
    m.finish(&mut again);
    assert!(again.is_empty(), "a second finish has nothing to undo");
    // With confirmation off the closure is final.
    let config = LoopClosureConfig { confirm_unbounded_closures: false, ..without_drift_bound() };
    let mut kept = single_map(&config);
    let mut events = run_aliased_corridor(&mut kept, 100);
    let before = events.len();
    kept.finish(&mut events);
    assert_eq!(events.len(), before);
    assert!(kept.best().links().iter().any(|l| l.active && l.loop_closure));
}

#[test]
fn the_finish_audit_reverts_a_closure_that_true_recognitions_contradict() {
    // A straight corridor at 0.1 m a frame. Frames 150..160 see the views of 10..11 m again, 5 m
    // further on, and a safeguard without a drift bound takes that false closure. From frame 250 the
    // robot drives backwards to the start under the default bound, without online undo. Below 9 m it
    // truly revisits the first pass, and the false closure makes each verified sequence there ask
    // about 5 m, beyond drift.
    let fooled = LoopClosureConfig { confirm_unbounded_closures: false, ..without_drift_bound() };
    let strict = LoopClosureConfig { undo_after_contradictions: 0, ..Default::default() };
    let unlearnt = 1000; // views that no experience holds
    let run = |audit: usize, audit_max_tries: usize| {
        let mut m = single_map(&fooled);
        let mut events = Vec::new();
        let mut step = |m: &mut ExperienceMaps, k: usize, at: usize, view: usize, forward: f64| {
            let input = MapInput { view_id: ViewId(view), packet: packet_at(at), odometry: [forward, 0.0, 0.0], time_s: k as f64 * 0.1 };
            m.step(&input, &mut events);
        };
        for k in 0..250 {
            let view = if (150..160).contains(&k) { k - 50 } else { k };
            step(&mut m, k, view, view, 0.1);
        }
        let strict = LoopClosureConfig { audit_contradictions: audit, audit_max_tries, ..strict.clone() };
        m.hypotheses[0].verifier = LoopClosureVerifier::new(&strict).unwrap();
        for k in 250..499 {
            let at = 499 - k; // tenths of a metre from the start, after this frame's step back
            step(&mut m, k, at, if at < 90 { at } else { unlearnt + at }, -0.1);
        }
        let before = events.len();
        m.finish(&mut events);
        (m, events, before)
    };
    let (kept, events, _) = run(0, 0);
    let accepted = events.iter().filter(|e| matches!(e, SlamEvent::LoopClosureAccepted { .. })).count();
    let rejected = events
        .iter()
        .filter(|e| matches!(e, SlamEvent::LoopClosureRejected { reason: RejectionReason::BeyondDrift, .. }))
        .count();
    assert_eq!(accepted, 1, "the false closure alone is taken");
    assert!(rejected >= 3, "{rejected} true sequences rejected beyond drift");
    assert!(kept.best().links().iter().any(|l| l.active && l.loop_closure), "without the audit it stays");
    let (audited, events, before) = run(2, 0);
    let undone: Vec<_> = events[before..].iter().filter(|e| matches!(e, SlamEvent::LoopClosureUndone { .. })).collect();
    assert!(
        matches!(undone[..], [SlamEvent::LoopClosureUndone { contradictions, .. }] if *contradictions == rejected),
        "{undone:?} after {rejected} rejections"
    );
    assert!(audited.best().links().iter().all(|l| !(l.active && l.loop_closure)));
    // Odometry is exact here, so the finished map is the corridor itself, to rounding.
    let poses = audited.best().frame_poses();
    let truth = |k: usize| 0.1 * if k < 250 { k + 1 } else { 499 - k } as f64;
    for (k, p) in poses.iter().enumerate() {
        let r = poses[0].between(p);
        assert!((r.x_m - (truth(k) - truth(0))).abs() < 1e-9 && r.y_m.abs() < 1e-9, "frame {k}: {r:?}");
    }
    // A gain below the count reverts nothing.
    let (strict_audit, _, _) = run(rejected + 1, 0);
    assert!(strict_audit.best().links().iter().any(|l| l.active && l.loop_closure));
    // A budget of one try: the round that spends it still reverts the best closure it tried.
    let (budgeted, _, _) = run(2, 1);
    assert_eq!(budgeted.best().frame_poses(), poses);
}

/// A straight corridor at 0.1 m a frame, where the frames in each of `aliases` (frames, how many
/// places back) see the views of places that many frames behind, under a heading bound of 20° +
/// 10°/m (at its 90° cap beyond 7 m of path). Checks that every alias is taken as a closure, the last
/// one within its bound; returns how many the finish undid, and checks that the finish leaves the
/// odometry when it undid them all.
fn closures_undone_along_the_alias(frames: usize, aliases: &[(std::ops::Range<usize>, usize)], revert_resting_closures: bool) -> usize {
    let closure = LoopClosureConfig {
        drift_tolerance_m: f64::INFINITY,
        drift_heading_deg_per_m: 10.0,
        revert_resting_closures,
        ..Default::default()
    };
    let mut m = single_map(&closure);
    let mut events = Vec::new();
    for k in 0..frames {
        let view = aliases.iter().find(|(range, _)| range.contains(&k)).map_or(k, |(_, back)| k - back);
        let input = MapInput { view_id: ViewId(view), packet: packet_at(view), odometry: [0.1, 0.0, 0.0], time_s: k as f64 * 0.1 };
        m.step(&input, &mut events);
    }
    let accepted: Vec<_> = events.iter().filter(|e| matches!(e, SlamEvent::LoopClosureAccepted { .. })).collect();
    assert_eq!(accepted.len(), aliases.len(), "{accepted:?}");
    let SlamEvent::LoopClosureAccepted { drift: Some(last), .. } = accepted[aliases.len() - 1] else { panic!("{accepted:?}") };
    assert!(last.path_m < 7.0, "the last closure's bound held: {last:?}");
    let before = events.len();
    m.finish(&mut events);
    let undone = events[before..].iter().filter(|e| matches!(e, SlamEvent::LoopClosureUndone { .. })).count();
    if undone == aliases.len() {
        let poses = m.best().frame_poses();
        for (k, p) in poses.iter().enumerate() {
            let r = poses[0].between(p);
            assert!((r.x_m - 0.1 * k as f64).abs() < 1e-9 && r.y_m.abs() < 1e-9, "frame {k}: {r:?}");
        }
    }
    undone
}

#[test]
fn a_closure_that_leans_on_an_unconfirmed_one_is_undone_with_it() {
    // At 8 m the robot sees the places at 0.5..1.5 m (path ≈ 7.5 m): a provisional closure. It then
    // rides on from there and at 10 m sees the places at 2.1..3.1 m, which the ride has put 0.5 m
    // behind it: a closure within its bound, but only through the first one's ride. Without the first
    // it would span 8 m of path, beyond the cap: it cannot vouch for the first, stays provisional, and
    // the finish undoes both.
    assert_eq!(closures_undone_along_the_alias(130, &[(80..90, 75), (100..110, 79)], false), 2);
}

#[test]
fn a_chain_of_closures_along_an_unconfirmed_one_falls_with_it_when_resting_closures_are_reverted() {
    // As above, and at 12 m the robot sees the places at 3.5..4.5 m: a third closure, within its bound
    // through the second's ride. With the second reverted its path still runs through the first one's
    // ride, along the same alias (about 5 m, bounded), so it confirms the second: a confirmation that
    // rests on the first, as the third, which leaned on the second, does. Nothing confirms the first:
    // the finish undoes it alone by default, all three with `revert_resting_closures`.
    let aliases = [(80..90, 75), (100..110, 79), (120..130, 85)];
    assert_eq!(closures_undone_along_the_alias(150, &aliases, false), 1);
    assert_eq!(closures_undone_along_the_alias(150, &aliases, true), 3);
}

#[test]
fn acceptance_draws_are_deterministic() {
    let mut a = maps(vec![0.5, 0.5]);
    let mut b = maps(vec![0.5, 0.5]);
    let draws_a: Vec<bool> = (0..32).map(|_| a.hypotheses[0].accepts()).collect();
    let draws_b: Vec<bool> = (0..32).map(|_| b.hypotheses[0].accepts()).collect();
    assert_eq!(draws_a, draws_b);
    let accepted = draws_a.iter().filter(|&&x| x).count();
    assert!((8..=24).contains(&accepted), "{accepted} of 32 accepted at p = 0.5");
}
