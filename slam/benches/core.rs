//! Benchmarks of the RatSLAM core: one pose cell step, experience map relaxation at 5 000 experiences
//! (OpenRatSLAM's passes; one least-squares solve after a closure),
//! and one whole pipeline step with 5 000 stored templates.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use echoslam_slam::experience_map::{ExperienceMap, ExperienceMapConfig, PoseCellGrid};
use echoslam_slam::frontend::Template;
use echoslam_slam::pipeline::{Slam, SlamConfig};
use echoslam_slam::pose_cells::{PacketCentre, PoseCellConfig, PoseCellNetwork, ViewInput};
use echoslam_slam::{ExperienceId, Frame, Odometry, ViewId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn pose_cell_step(c: &mut Criterion) {
    let mut network = PoseCellNetwork::new(&PoseCellConfig::default()).expect("default config");
    // Learn some views so the step includes an injection.
    for k in 0..50 {
        network.step(0.1, 0.0, 0.02, Some(ViewInput { view_id: ViewId(k), is_new: true, view_count: k + 1 })).unwrap();
    }
    let mut k = 0;
    c.bench_function("pose_cells/step_30x30x36_with_injection", |b| {
        b.iter(|| {
            k = (k + 1) % 30;
            let view = ViewInput { view_id: ViewId(k), is_new: false, view_count: 100 };
            network.step(0.1, 0.0, 0.02, Some(view)).unwrap()
        })
    });
    c.bench_function("pose_cells/step_30x30x36_odometry_only", |b| {
        b.iter(|| network.step(0.1, 0.0, 0.02, None).unwrap())
    });
}

/// A 5 000-experience loop (1 250 m at 0.25 m spacing) with a drift-induced gap, closed at the end.
fn closed_loop(experiences: usize) -> ExperienceMap {
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    let mut map = ExperienceMap::new(&ExperienceMapConfig::default(), grid).expect("default config");
    let turn = std::f64::consts::TAU / experiences as f64 * 1.01;
    for k in 0..experiences {
        map.integrate_odometry(0.25, 0.0, turn);
        let packet = PacketCentre { x_cells: (k % 30) as f64, ..Default::default() };
        map.create_experience(ViewId(k), &packet, k as f64 * 0.1);
    }
    map.travel_to(ExperienceId(0), experiences as f64 * 0.1, true);
    map
}

/// Laps of a `per_lap`-experience loop with drifting odometry; from the second lap on, every
/// `every`-th step closes a loop on the previous lap's experience at the same place. Relaxed after
/// every step.
fn lapped_loop(per_lap: usize, laps: usize, every: usize) -> ExperienceMap {
    let grid = PoseCellGrid { dim_xy: 30, dim_theta: 36 };
    let mut map = ExperienceMap::new(&ExperienceMapConfig::default(), grid).expect("default config");
    let turn = std::f64::consts::TAU / per_lap as f64 * 1.01;
    let mut at_phase = vec![ExperienceId(0); per_lap];
    for k in 0..laps * per_lap {
        map.integrate_odometry(0.25, 0.0, turn);
        if k >= per_lap && k % every == 0 {
            map.travel_to(at_phase[k % per_lap], k as f64 * 0.1, true);
        } else {
            at_phase[k % per_lap] = map.create_experience(ViewId(k), &PacketCentre::default(), k as f64 * 0.1);
        }
        map.relax();
    }
    map
}

fn relaxation(c: &mut Criterion) {
    let map = closed_loop(5000);
    c.bench_function("experience_map/relax_10_passes_5k_experiences", |b| {
        b.iter_batched_ref(|| map.clone(), |m| m.relax_passes(10), BatchSize::LargeInput)
    });
    // The least-squares relaxation of one more loop closure: its row of the factor and the solve.
    for laps in [2, 4] {
        let map = lapped_loop(1250, laps, 8);
        let loops = map.links().len() + 1 - map.len();
        eprintln!("least-squares bench: {} experiences, {loops} loop links", map.len());
        let name = format!("experience_map/least_squares_closure_{}_experiences_{loops}_loops", map.len());
        c.bench_function(&name, |b| {
            b.iter_batched_ref(
                || {
                    let mut m = map.clone();
                    m.integrate_odometry(0.25, 0.0, 0.0);
                    m.travel_to(ExperienceId(10), 1e6, true);
                    m
                },
                |m| m.relax(),
                BatchSize::LargeInput,
            )
        });
    }
    // Undoing a loop link, then one relaxation: the factor made again (`relax`) or the multipliers by
    // conjugate gradients (`relax_once`, as the closure checks and the audit relax their trial copies),
    // on a map that is mostly loops, as the cochleogram's (2 564 experiences, 1 532 loop links at 3 km).
    let map = lapped_loop(250, 10, 2);
    let loops = map.links().len() + 1 - map.len();
    let undone = map.links().iter().rposition(|l| l.loop_closure).expect("a loop closure");
    eprintln!("undo bench: {} experiences, {loops} loop links", map.len());
    for (method, once) in [("factor", false), ("conjugate_gradients", true)] {
        let name = format!("experience_map/undo_and_relax_{}_experiences_{loops}_loops_{method}", map.len());
        c.bench_function(&name, |b| {
            b.iter_batched_ref(
                || {
                    let mut m = map.clone();
                    m.undo_link(undone);
                    m
                },
                |m| if once { m.relax_once() } else { m.relax() },
                BatchSize::LargeInput,
            )
        });
    }
}

fn template(i: usize) -> Template {
    // 128 independent values per place index: every index is a distinct place.
    let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
    Template { values: (0..128).map(|_| rng.random_range(-1.0f32..1.0)).collect() }
}

fn frame(i: usize) -> Frame {
    Frame {
        index: i as u64,
        time_s: i as f64 * 0.1,
        odometry: Odometry { dx_m: 0.1, dy_m: 0.0, dyaw_rad: 0.01 },
        wheel_ticks: None,
        ground_truth: None,
        mount_poses: vec![],
        echoes: vec![],
    }
}

fn whole_step(c: &mut Criterion) {
    let mut slam = Slam::for_templates(&SlamConfig::default()).expect("default config");
    let mut i = 0;
    while slam.views().len() < 5000 && i < 50_000 {
        slam.step_with_template(&frame(i), &template(i)).unwrap();
        i += 1;
    }
    eprintln!(
        "whole step benchmark: {} templates, {} experiences after {i} frames",
        slam.views().len(),
        slam.experience_map().len()
    );
    // Revisit the stored places in order: every step recognises a template and injects energy.
    let templates: Vec<Template> = (0..5000).map(template).collect();
    let mut k = 0;
    c.bench_function("pipeline/step_with_template_5k_templates", |b| {
        b.iter(|| {
            i += 1;
            k = (k + 1) % templates.len();
            slam.step_with_template(&frame(i), &templates[k]).unwrap()
        })
    });
}

criterion_group!(benches, pose_cell_step, relaxation, whole_step);
criterion_main!(benches);
