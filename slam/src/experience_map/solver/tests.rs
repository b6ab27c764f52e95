use super::*;
use crate::experience_map::{ExperienceMap, ExperienceMapConfig, PoseCellGrid, Relaxation};
use crate::ids::{ExperienceId, ViewId};
use crate::pose_cells::PacketCentre;
use rand::{Rng, SeedableRng};

fn least_squares_map() -> ExperienceMap {
    let config = ExperienceMapConfig { relaxation: Relaxation::LeastSquares, ..Default::default() };
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    ExperienceMap::new(&config, grid).unwrap()
}

fn packet() -> PacketCentre {
    PacketCentre { x_cells: 0.0, y_cells: 0.0, theta_cells: 0.0, peak_activity: 0.05 }
}

/// A link's errors: heading wrap(θ_to − θ_from − Δθ) (rad) and position p_to − p_from − R(θ_from) Δp (m).
fn link_errors(experiences: &[Experience], link: &Link) -> (f64, [f64; 2]) {
    let (from, to) = (experiences[link.from.index()].pose, experiences[link.to.index()].pose);
    let (s, c) = from.yaw_rad.sin_cos();
    let heading = wrap_angle_rad(to.yaw_rad - from.yaw_rad - link.dyaw_rad);
    let x = to.x_m - from.x_m - (c * link.dx_m - s * link.dy_m);
    let y = to.y_m - from.y_m - (s * link.dx_m + c * link.dy_m);
    (heading, [x, y])
}

/// The largest imbalance of an experience: Σ of the errors of the links into it minus those out of it,
/// for headings (rad) and positions (m). This is RatSLAM's correction of the experience; zero at rest
/// (the gradient of the least-squares cost).
fn largest_imbalance(experiences: &[Experience], links: &[Link]) -> (f64, f64) {
    let mut heading = vec![0.0; experiences.len()];
    let mut position = vec![[0.0; 2]; experiences.len()];
    for link in links.iter().filter(|l| l.from != l.to) {
        let (h, p) = link_errors(experiences, link);
        heading[link.to.index()] += h;
        heading[link.from.index()] -= h;
        for k in 0..2 {
            position[link.to.index()][k] += p[k];
            position[link.from.index()][k] -= p[k];
        }
    }
    let h = heading.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let p = position.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    (h, p)
}

/// Drives laps of a 60-step circle with drifting, noisy odometry, closing a loop now and then on the
/// previous lap's experience at the same place (sometimes in bursts of consecutive closures), and
/// relaxes at every step as the SLAM does.
fn random_map(seed: u64, laps: usize) -> ExperienceMap {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut m = least_squares_map();
    let per_lap = 60;
    let mut at_phase = vec![ExperienceId(0); per_lap];
    m.create_experience(ViewId(0), &packet(), 0.0);
    for step in 1..laps * per_lap {
        let turn = std::f64::consts::TAU / per_lap as f64;
        m.integrate_odometry(0.5 * rng.random_range(1.0..1.04), rng.random_range(-0.01..0.01), turn * rng.random_range(1.0..1.06));
        let (time_s, phase) = (step as f64, step % per_lap);
        if step > per_lap && (rng.random_range(0.0..1.0) < 0.15 || (step % 13 < 3)) {
            m.travel_to(at_phase[phase], time_s, true);
        } else {
            at_phase[phase] = m.create_experience(ViewId(step), &packet(), time_s);
        }
        m.relax();
    }
    m
}

#[test]
fn the_solution_balances_every_experiences_link_errors() {
    let m = random_map(11, 20);
    let loops = m.links().len() - (m.len() - 1);
    assert!(loops > 100, "{loops} loop links");
    let (heading, position) = largest_imbalance(m.experiences(), m.links());
    assert!(heading < 1e-9, "heading imbalance {heading} rad");
    assert!(position < 1e-8, "position imbalance {position} m");
}

/// Every experience where the odometry links of a map's creation put it (no loop link followed).
fn dead_reckoned(m: &ExperienceMap) -> Vec<Experience> {
    let mut experiences = m.experiences().to_vec();
    let mut placed = vec![false; experiences.len()];
    placed[0] = true;
    for link in m.links() {
        if !placed[link.to.index()] {
            let from = experiences[link.from.index()].pose;
            let d = Pose2 { x_m: link.dx_m, y_m: link.dy_m, yaw_rad: link.dyaw_rad };
            experiences[link.to.index()].pose = from.compose(&d);
            placed[link.to.index()] = true;
        }
    }
    experiences
}

#[test]
fn solves_as_the_map_grows_equal_one_solve_of_the_finished_graph() {
    let m = random_map(5, 12);
    // One solve from scratch, from the dead-reckoned poses, through the breadth-first rebuild.
    let mut experiences = dead_reckoned(&m);
    let mut solver = TreeSolver::default();
    solver.rebuild(&experiences, m.links(), true);
    solver.solve(&mut experiences, m.links());
    assert_eq!(solver.loop_count(), m.links().len() - (m.len() - 1));
    // The same poses up to the gauge: compare after removing each map's mean.
    let mean = |e: &[Experience]| {
        let n = e.len() as f64;
        let (x, y) = e.iter().fold((0.0, 0.0), |(x, y), e| (x + e.pose.x_m, y + e.pose.y_m));
        (x / n, y / n)
    };
    let (a, b) = (mean(m.experiences()), mean(&experiences));
    let turn = wrap_angle_rad(m.experiences()[0].pose.yaw_rad - experiences[0].pose.yaw_rad);
    let (s, c) = turn.sin_cos();
    let mut worst = 0.0f64;
    for (grown, once) in m.experiences().iter().zip(&experiences) {
        let (x, y) = (once.pose.x_m - b.0, once.pose.y_m - b.1);
        let (x, y) = (c * x - s * y + a.0, s * x + c * y + a.1);
        worst = worst.max((grown.pose.x_m - x).abs()).max((grown.pose.y_m - y).abs());
        worst = worst.max(wrap_angle_rad(grown.pose.yaw_rad - once.pose.yaw_rad - turn).abs());
    }
    assert!(worst < 1e-9, "grown and one-shot solutions differ by {worst}");
}

#[test]
fn a_solve_once_by_conjugate_gradients_agrees_with_the_factored_solve() {
    for (seed, variance) in [(7, [1.0, 0.0, 0.0]), (8, [0.2, 0.5, 2.0])] {
        let m = random_map(seed, 12);
        let (mut exact, mut once) = (dead_reckoned(&m), dead_reckoned(&m));
        let mut factored = TreeSolver { link_variance: variance, ..Default::default() };
        let mut iterative = TreeSolver { link_variance: variance, always_iterate: true, ..Default::default() };
        factored.solve(&mut exact, m.links());
        iterative.solve_once(&mut once, m.links());
        assert!(iterative.loop_count() > 80, "{} loop links", iterative.loop_count());
        assert_eq!(iterative.factored, 0, "the solve made factor rows");
        let mut worst = 0.0f64;
        for (a, b) in exact.iter().zip(&once) {
            worst = worst.max((a.pose.x_m - b.pose.x_m).abs()).max((a.pose.y_m - b.pose.y_m).abs());
            worst = worst.max(wrap_angle_rad(a.pose.yaw_rad - b.pose.yaw_rad).abs());
        }
        assert!(worst < 1e-11, "seed {seed}: the solves differ by {worst}");
        // A later exact solve completes the factor, row for row as a factored build makes it.
        iterative.solve(&mut once, m.links());
        assert_eq!(iterative.factor, factored.factor);
    }
}

/// Drives `m` round a square of 4 × 10 links (1.1 m on the first side, 1 m on the others, each corner
/// turning 3 % too far) and closes the loop at the first experience. Returns the side's link count.
fn misclose_a_square(m: &mut ExperienceMap) -> usize {
    m.create_experience(ViewId(0), &packet(), 0.0);
    let side = 10;
    for k in 0..4 * side {
        m.integrate_odometry(if k < side { 1.1 } else { 1.0 }, 0.0, 0.0);
        if (k + 1) % side == 0 {
            m.integrate_odometry(0.0, 0.0, std::f64::consts::FRAC_PI_2 * 1.03);
        }
        if k + 1 < 4 * side {
            m.create_experience(ViewId(k + 1), &packet(), k as f64 + 1.0);
        }
    }
    assert!(m.travel_to(ExperienceId(0), 40.0, true));
    side
}

#[test]
fn a_loops_misclosure_is_spread_evenly_over_its_links() {
    // One loop of m links (closed form: every link's error is the misclosure ÷ m): a square of
    // 4 × 10 one-metre links with odometry that turns 3 % too much and runs 10 % long on one side.
    let mut m = least_squares_map();
    let side = misclose_a_square(&mut m);
    let before: Vec<(f64, f64)> = m.experiences().iter().map(|e| (e.pose.x_m, e.pose.y_m)).collect();
    let mean_yaw_before: f64 = m.experiences().iter().map(|e| e.pose.yaw_rad).sum::<f64>();
    m.relax();
    let links = m.links();
    assert_eq!(links.len(), 4 * side);
    let errors: Vec<(f64, [f64; 2])> = links.iter().map(|l| link_errors(m.experiences(), l)).collect();
    // Headings: the loop turns 4 × 90° × 1.03 by odometry, 0.06π too much, so each link's heading
    // error is −0.06π ÷ 40.
    let expected = -0.06 * std::f64::consts::PI / 40.0;
    for (i, (h, _)) in errors.iter().enumerate() {
        assert!((h - expected).abs() < 1e-12, "link {i}: heading error {h} rad, expected {expected}");
    }
    // Positions: the same error vector on every link, in the map frame.
    for (i, (_, p)) in errors.iter().enumerate() {
        let d = (p[0] - errors[0].1[0]).abs().max((p[1] - errors[0].1[1]).abs());
        assert!(d < 1e-12, "link {i}: position error {p:?} against {:?}", errors[0].1);
    }
    // The misclosure was spread, not hidden: the error vectors sum to what the loop leaves open.
    assert!(errors[0].1[0].hypot(errors[0].1[1]) > 1e-3);
    // The mean position and heading stay (the gauge of the passes).
    let n = before.len() as f64;
    let mean = |v: Vec<(f64, f64)>| v.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (b0, b1) = mean(before);
    let (a0, a1) = mean(m.experiences().iter().map(|e| (e.pose.x_m, e.pose.y_m)).collect());
    assert!((a0 - b0).abs() < 1e-12 && (a1 - b1).abs() < 1e-12, "mean moved from ({b0}, {b1}) to ({a0}, {a1})");
    let mean_yaw_after: f64 = m.experiences().iter().map(|e| e.pose.yaw_rad).sum::<f64>();
    assert!(((mean_yaw_after - mean_yaw_before) / n).abs() < 1e-12);
}

#[test]
fn with_variance_per_metre_a_misclosure_is_spread_in_proportion_to_link_length() {
    // The square above (10 links of 1.1 m, 30 of 1 m, corners turning 3 % too far), each link's
    // variance its length: a link takes length ÷ 41 m of the heading misclosure, and its position
    // error is the same vector per metre on every link.
    let config = ExperienceMapConfig {
        relaxation: Relaxation::LeastSquares,
        link_variance: 0.0,
        link_variance_per_m: 1.0,
        ..Default::default()
    };
    let mut m = ExperienceMap::new(&config, PoseCellGrid { dim_xy: 30, dim_theta: 36 }).unwrap();
    misclose_a_square(&mut m);
    m.relax();
    let per_m: Vec<(f64, [f64; 2])> = m
        .links()
        .iter()
        .map(|l| {
            let (h, p) = link_errors(m.experiences(), l);
            let length = l.dx_m.hypot(l.dy_m);
            (h / length, [p[0] / length, p[1] / length])
        })
        .collect();
    // The closing link (variance 1, as a 1 m odometry link here) is one of the 40: every link's error
    // per metre is the same.
    let expected = -0.06 * std::f64::consts::PI / 41.0;
    for (i, (h, p)) in per_m.iter().enumerate() {
        assert!((h - expected).abs() < 1e-12, "link {i}: {h} rad/m, expected {expected}");
        let d = (p[0] - per_m[0].1[0]).abs().max((p[1] - per_m[0].1[1]).abs());
        assert!(d < 1e-12, "link {i}: {p:?} per m against {:?}", per_m[0].1);
    }
    assert!(per_m[0].1[0].hypot(per_m[0].1[1]) > 1e-4);
}

#[test]
fn a_consistent_map_is_left_where_it_is() {
    let mut m = least_squares_map();
    m.create_experience(ViewId(0), &packet(), 0.0);
    for k in 0..30 {
        m.integrate_odometry(0.5, 0.01, 0.2);
        m.create_experience(ViewId(k + 1), &packet(), k as f64);
    }
    // Back to experience 3 by odometry that agrees with the map: the loop link closes no error.
    let here = m.experience(m.current().unwrap()).pose;
    let exact = here.between(&m.experiences()[3].pose);
    m.integrate_odometry(exact.x_m, exact.y_m, exact.yaw_rad);
    assert!(m.travel_to(ExperienceId(3), 31.0, true));
    let before = m.experiences().to_vec();
    let moved = m.relax();
    assert!(moved < 1e-12, "moved {moved}");
    for (a, b) in before.iter().zip(m.experiences()) {
        let d = (a.pose.x_m - b.pose.x_m).abs().max((a.pose.y_m - b.pose.y_m).abs());
        assert!(d < 1e-12 && wrap_angle_rad(a.pose.yaw_rad - b.pose.yaw_rad).abs() < 1e-12);
    }
}

#[test]
fn separate_trees_joined_later_and_links_to_themselves_are_solved() {
    // Built by hand as a map file may hold it: two chains, each with a loop, then a link between
    // them (the tree must be made again), and links from an experience to itself.
    let experience = |x: f64, y: f64, yaw: f64| Experience {
        pose: Pose2 { x_m: x, y_m: y, yaw_rad: yaw },
        view_id: ViewId(0),
        pose_cell: packet(),
        time_s: 0.0,
        links_out: Vec::new(),
        links_in: Vec::new(),
    };
    let mut experiences: Vec<Experience> =
        (0..20).map(|i| experience(i as f64 * 0.9, if i < 10 { 0.0 } else { 5.0 }, 0.01 * i as f64)).collect();
    let mut links = Vec::new();
    fn link(from: usize, to: usize, dx: f64, dyaw: f64, experiences: &mut [Experience], links: &mut Vec<Link>) {
        experiences[from].links_out.push(links.len());
        experiences[to].links_in.push(links.len());
        let (from, to) = (ExperienceId(from), ExperienceId(to));
        links.push(Link { from, to, dx_m: dx, dy_m: 0.05, dyaw_rad: dyaw, dt_s: 1.0, loop_closure: false, active: true, variance: 1.0 });
    }
    for i in 0..9 {
        link(i, i + 1, 1.0, 0.02, &mut experiences, &mut links);
        link(i + 10, i + 11, 1.0, -0.02, &mut experiences, &mut links);
    }
    link(8, 2, -6.5, 0.1, &mut experiences, &mut links);
    link(17, 11, -6.2, -0.1, &mut experiences, &mut links);
    link(4, 4, 0.3, 0.2, &mut experiences, &mut links);
    let mut solver = TreeSolver::default();
    let mut first = experiences.clone();
    solver.solve(&mut first, &links);
    assert_eq!(solver.loop_count(), 2);
    let (h, p) = largest_imbalance(&first, &links);
    assert!(h < 1e-12 && p < 1e-12, "imbalance {h} rad, {p} m");
    // Now the link that joins the two trees, and one more loop through it.
    link(9, 10, 0.5, 0.0, &mut experiences, &mut links);
    link(15, 5, 0.2, 3.0, &mut experiences, &mut links);
    link(19, 19, 1.0, 1.0, &mut experiences, &mut links);
    let mut second = experiences.clone();
    for (e, solved) in second.iter_mut().zip(&first) {
        e.pose = solved.pose;
    }
    solver.solve(&mut second, &links);
    assert_eq!(solver.loop_count(), 3);
    let (h, p) = largest_imbalance(&second, &links);
    assert!(h < 1e-12 && p < 1e-12, "imbalance {h} rad, {p} m");
}
