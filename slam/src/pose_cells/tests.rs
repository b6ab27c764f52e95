use super::*;

fn network() -> PoseCellNetwork {
    PoseCellNetwork::new(&PoseCellConfig::default()).expect("default config is valid")
}

fn total(n: &PoseCellNetwork) -> f64 {
    n.activity().iter().map(|&a| a as f64).sum()
}

/// Distance in cells between the decoded centre and an expected (x, y) with wrap-around.
fn planar_error_cells(n: &PoseCellNetwork, x: f64, y: f64) -> f64 {
    let c = n.centre();
    let dx = wrapped_difference_cells(c.x_cells, x, n.dims()[0]);
    let dy = wrapped_difference_cells(c.y_cells, y, n.dims()[1]);
    (dx * dx + dy * dy).sqrt()
}

#[test]
fn default_config_validates_and_bad_fields_are_named() {
    PoseCellConfig::default().validate("pose_cells").unwrap();
    let bad = PoseCellConfig { excitation_kernel_cells: 6, ..Default::default() };
    let err = bad.validate("pose_cells").unwrap_err().to_string();
    assert!(err.starts_with("pose_cells.excitation_kernel_cells:"), "{err}");
    let bad = PoseCellConfig { cell_size_m: f64::NAN, ..Default::default() };
    assert!(bad.validate("x").unwrap_err().to_string().starts_with("x.cell_size_m:"));
}

#[test]
fn kernels_are_normalised_gaussians() {
    let k = gaussian_kernel(7, 1.0);
    let sum: f32 = k.iter().sum();
    assert!((sum - 1.0).abs() < 1e-6);
    // Ratio of neighbouring taps of exp(-i²/2): e^{-1/2}.
    assert!((k[4] / k[3] - (-0.5f32).exp()).abs() < 1e-6);
}

#[test]
fn activity_stays_normalised_after_every_step() {
    let mut n = network();
    for i in 0..30 {
        let view = ViewInput { view_id: ViewId(i % 5), is_new: i < 5, view_count: 50 };
        n.step(0.07, 0.01, 0.05, Some(view)).unwrap();
        assert!((total(&n) - 1.0).abs() < 1e-5, "step {i}: total {}", total(&n));
        assert!(n.activity().iter().all(|&a| a >= 0.0));
    }
}

#[test]
fn packet_follows_a_straight_line_within_one_cell() {
    // Heading 0: +x. 40 steps of 0.1 m = 4 m = 16 cells.
    let mut n = network();
    let start = n.centre();
    for _ in 0..40 {
        n.step(0.1, 0.0, 0.0, None).unwrap();
    }
    let err = planar_error_cells(&n, start.x_cells + 16.0, start.y_cells);
    assert!(err < 1.0, "error {err} cells");
    // Heading 90° (θ cell 9): +y.
    n.reset_to_cell(10, 10, 9);
    let start = n.centre();
    for _ in 0..20 {
        n.step(0.125, 0.0, 0.0, None).unwrap();
    }
    let err = planar_error_cells(&n, start.x_cells, start.y_cells + 10.0);
    assert!(err < 1.0, "error {err} cells");
}

#[test]
fn packet_follows_a_turn_within_one_cell() {
    // A quarter circle: 18 steps of 0.1 m forward and 5° left, then 10 steps straight.
    let mut n = network();
    let c0 = n.centre();
    let (mut x, mut y, mut th) = (c0.x_cells * 0.25, c0.y_cells * 0.25, 0.0f64);
    let dth = 5f64.to_radians();
    for k in 0..28 {
        let turn = if k < 18 { dth } else { 0.0 };
        n.step(0.1, 0.0, turn, None).unwrap();
        x += 0.1 * (th + 0.5 * turn).cos();
        y += 0.1 * (th + 0.5 * turn).sin();
        th += turn;
    }
    let err = planar_error_cells(&n, x / 0.25, y / 0.25);
    assert!(err < 1.0, "position error {err} cells");
    let dth_cells = wrapped_difference_cells(n.centre().theta_cells, th / n.config().theta_cell_rad(), 36);
    assert!(dth_cells.abs() < 1.0, "heading error {dth_cells} cells");
    assert!((th - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn packet_wraps_around_in_x_y_and_theta() {
    let mut n = network();
    n.reset_to_cell(28, 3, 0);
    for _ in 0..10 {
        n.step(0.1, 0.0, 0.0, None).unwrap(); // 1 m = 4 cells → x 28 + 4 = 32 → 2
    }
    let c = n.centre();
    assert!(wrapped_difference_cells(c.x_cells, 2.0, 30).abs() < 1.0, "x {}", c.x_cells);
    assert!(c.x_cells < 4.0, "x wrapped to {}", c.x_cells);
    // Backwards along y at heading 90°: y 3 − 6 = −3 → 27.
    n.reset_to_cell(3, 3, 9);
    for _ in 0..6 {
        n.step(-0.25, 0.0, 0.0, None).unwrap();
    }
    let c = n.centre();
    assert!(wrapped_difference_cells(c.y_cells, 27.0, 30).abs() < 1.0, "y {}", c.y_cells);
    // θ: from cell 35 turn +30° → cell 2 (wrapped).
    n.reset_to_cell(10, 10, 35);
    for _ in 0..3 {
        n.step(0.0, 0.0, 10f64.to_radians(), None).unwrap();
    }
    let c = n.centre();
    assert!(wrapped_difference_cells(c.theta_cells, 2.0, 36).abs() < 0.5, "θ {}", c.theta_cells);
}

#[test]
fn two_packets_settle_to_one_without_input() {
    let mut a = network();
    a.reset_to_cell(8, 8, 5);
    let mut b = network();
    b.reset_to_cell(22, 20, 25);
    let mixed: Vec<f32> =
        a.activity().iter().zip(b.activity()).map(|(&p, &q)| 0.55 * p + 0.45 * q).collect();
    let mut n = network();
    n.set_activity(&mixed).unwrap();
    let near_b = |n: &PoseCellNetwork| -> f64 {
        let mut s = 0.0;
        for t in 18..33 {
            for y in 14..27 {
                for x in 16..29 {
                    s += n.activity()[n.index(x, y, t)] as f64;
                }
            }
        }
        s
    };
    assert!(near_b(&n) > 0.4);
    let mut steps = 0;
    while near_b(&n) > 1e-3 && steps < 3000 {
        n.step(0.0, 0.0, 0.0, None).unwrap();
        steps += 1;
    }
    assert!(near_b(&n) <= 1e-3, "second packet still holds {} after {steps} steps", near_b(&n));
    assert!(planar_error_cells(&n, 8.0, 8.0) < 0.5);
    eprintln!("two packets became one after {steps} steps");
}

#[test]
fn recognition_moves_the_packet_only_after_several_consistent_frames() {
    let mut n = network();
    // Lap 1: learn views 0..30 along a straight path from cell (5, 5), heading 0.
    n.reset_to_cell(5, 5, 0);
    let mut learnt = Vec::new();
    for k in 0..30 {
        n.step(0.1, 0.0, 0.0, Some(ViewInput { view_id: ViewId(k), is_new: true, view_count: k + 1 })).unwrap();
        learnt.push(n.centre());
    }
    // Lap 2: the same path seen from a packet that drifted to (5, 20).
    n.reset_to_cell(5, 20, 0);
    let mut moved_after = None;
    for k in 0..30 {
        n.step(0.1, 0.0, 0.0, Some(ViewInput { view_id: ViewId(k), is_new: false, view_count: 200 })).unwrap();
        let err = planar_error_cells(&n, learnt[k].x_cells, learnt[k].y_cells);
        if k == 0 {
            assert!(err > 10.0, "one recognition already moved the packet ({err} cells)");
        }
        if err < 1.5 && moved_after.is_none() {
            moved_after = Some(k + 1);
        }
    }
    let frames = moved_after.expect("the packet never moved to the remembered place");
    assert!(frames >= 3, "moved after {frames} frames");
    assert!(frames <= 10, "moved after {frames} frames");
    eprintln!("packet re-localised after {frames} consistent recognitions");
}

#[test]
fn newest_views_and_new_templates_do_not_inject() {
    let mut n = network();
    n.step(0.0, 0.0, 0.0, Some(ViewInput { view_id: ViewId(0), is_new: true, view_count: 1 })).unwrap();
    n.reset_to_cell(20, 20, 18);
    let before = n.activity().to_vec();
    // Known view but among the ten newest: no injection, so nothing changes without motion except
    // the association (which does not touch activity).
    let mut m = n.clone();
    m.step(0.0, 0.0, 0.0, Some(ViewInput { view_id: ViewId(0), is_new: false, view_count: 5 })).unwrap();
    n.step(0.0, 0.0, 0.0, None).unwrap();
    assert_eq!(m.activity(), n.activity());
    assert_ne!(before.as_slice(), n.activity());
}

#[test]
fn non_finite_odometry_is_refused() {
    let mut n = network();
    assert!(n.step(f64::NAN, 0.0, 0.0, None).is_err());
    assert!(n.step(0.0, 0.0, f64::INFINITY, None).is_err());
}

#[test]
fn zero_scan_agrees_with_comparing_each_value() {
    for len in [0, 1, 7, 8, 9, 30, 64, 900] {
        for at in 0..len {
            for v in [-0.0f32, 1e-45, -1e-45, 1e-30, f32::NAN, f32::INFINITY, 1.0] {
                let mut values = vec![0.0f32; len];
                values[at] = v;
                assert_eq!(is_zero(&values), values.iter().all(|&x| x == 0.0), "len {len}, {v} at {at}");
            }
        }
        assert!(is_zero(&vec![0.0; len]));
    }
}
