//! Discovery cells: the same paths in any order and thread count, and a centre behind a wall falls back.

use crate::paths::tests::*;
use crate::paths::*;

#[test]
fn discovery_cells_give_the_same_paths_in_any_order_and_thread_count() {
    let world = furnished_room();
    let cfg = PathTracerConfig {
        exhaustive_sequence_limit: 8,
        discovery_cell_m: 0.5,
        ..PathTracerConfig::default()
    };
    // Poses 0.2 m apart: neighbours share cells, so which pulse fills a cell depends on the order.
    let poses: Vec<(Pose3, [Pose3; 2])> = (0..6)
        .map(|k| {
            let (x, y) = (0.9 + 0.2 * k as f64, 1.3 + 0.05 * k as f64);
            (
                Pose3::from_position_yaw([x, y, 1.2], 0.4),
                [Pose3::from_position_yaw([x + 0.02, y + 0.01, 1.2], 0.9), Pose3::from_position_yaw([x + 0.02, y - 0.01, 1.2], -0.1)],
            )
        })
        .collect();
    let alone: Vec<Paths> = poses.iter().map(|(e, ears)| tracer(cfg.clone()).trace(&world, e, ears, C_SOUND)).collect();
    let shared = tracer(cfg.clone());
    let shared_world = shared.prepare(&world).expect("world");
    let forwards: Vec<Paths> =
        poses.iter().map(|(e, ears)| shared.trace_prepared(&shared_world, &world, e, ears, C_SOUND).expect("trace")).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("thread pool");
    let backwards = tracer(cfg.clone());
    let backwards_world = backwards.prepare(&world).expect("world");
    let mut reversed: Vec<Paths> = pool.install(|| {
        poses.iter().rev().map(|(e, ears)| backwards.trace_prepared(&backwards_world, &world, e, ears, C_SOUND).expect("trace")).collect()
    });
    reversed.reverse();
    assert!(alone.iter().all(|p| p.paths.len() > 100), "{:?} paths", alone.iter().map(|p| p.paths.len()).collect::<Vec<_>>());
    assert_eq!(alone, forwards, "a shared tracer traces what a fresh one does");
    assert_eq!(alone, reversed, "the order in which cells fill does not matter");
    let (cells, _) = shared_world.discovery_cells_held();
    assert!((2..=12).contains(&cells), "{cells} cells for 6 poses in 0.5 m cells (emitter and ears)");
}

#[test]
fn a_discovery_cell_centre_behind_a_wall_falls_back_to_the_exact_position() {
    // A metal slab x ∈ [2.0, 2.2]; the emitter at x = 1.5 lies in the 5 m cell [0, 5)³ whose centre (2.5, 2.5,
    // 2.5) is behind the slab, where the rays would see nothing of the emitter's side.
    let world = partition_world(0.2, metal());
    let sensor = Pose3::from_position_yaw([1.5, 0.5, 0.5], 0.0);
    let exact = PathTracerConfig {
        exhaustive_sequence_limit: 0,
        discover_from_receivers: false,
        ..specular_only(2)
    };
    let cells = PathTracerConfig {
        discovery_cell_m: 5.0,
        ..exact.clone()
    };
    let expected = tracer(exact).trace(&world, &sensor, &[sensor], C_SOUND);
    let got = tracer(cells).trace(&world, &sensor, &[sensor], C_SOUND);
    assert!(
        expected.paths.iter().any(|p| p.order == 1 && (p.length_m - 1.0).abs() < 1e-9),
        "the slab's face at 0.5 m is found from the exact position"
    );
    assert_eq!(got, expected, "discovery falls back to the exact position");
}
