//! Physics real-time factor: one simulated second (250 steps at the default 250 Hz) of the Pioneer
//! driving in the bundled office, on one core. Real-time factor = 1 s / measured time. The `runner`
//! group times whole runs: without sensors, and with the office scenario's radar and sonar.
//!
//! Besides wall-clock benchmarks, the `cpu_time` group reports this thread's CPU time (from
//! /proc/thread-self/stat, 10 ms ticks; samples of ≥ 0.5 s), which stays meaningful on a loaded machine.

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use echoslam_robots::RobotModel;
use echoslam_sim::physics::{PhysicsConfig, RobotPhysics};
use echoslam_sim::scenario::Scenario;
use echoslam_slam::Pose2;
use echoslam_worlds::World;

/// CPU time of the calling thread (user + system), or wall time where /proc is unavailable.
fn thread_cpu_time() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let after = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    Some(Duration::from_millis(ticks * 10))
}

/// Drives 0.4 m/s along the office's south corridor, jumping back to the start at its end.
fn simulate_one_second(sim: &mut RobotPhysics, start: Pose2, clearance: bool) -> f64 {
    if sim.chassis_pose().x_m > 12.0 {
        sim.teleport(start);
    }
    sim.set_wheel_speeds(4.0, 4.1);
    let mut c = f64::MAX;
    for _ in 0..250 {
        sim.step();
        if clearance {
            c = c.min(sim.clearance_m());
        }
    }
    c
}

fn physics_step(c: &mut Criterion) {
    let world = World::bundled("office").expect("bundled office");
    let robot = RobotModel::bundled("pioneer-p3dx").expect("bundled robot");
    let start = Pose2 { x_m: 1.5, y_m: 6.5, yaw_rad: 0.0 };
    let mut group = c.benchmark_group("physics");
    let defaults = PhysicsConfig::default().solver_iterations;
    for (label, iterations) in [("office_1_simulated_second", defaults), ("office_1_simulated_second_2_substeps", 2)] {
        let config = PhysicsConfig { solver_iterations: iterations, ..PhysicsConfig::default() };
        group.bench_function(label, |b| {
            let mut sim = RobotPhysics::new(&world, &robot, &config, start).expect("physics");
            b.iter(|| simulate_one_second(&mut sim, start, false))
        });
    }
    let room = echoslam_sim::fixtures::open_room();
    let room_start = Pose2 { x_m: 1.5, y_m: 5.0, yaw_rad: 0.0 };
    group.bench_function("open_room_1_simulated_second", |b| {
        let mut sim = RobotPhysics::new(&room, &robot, &PhysicsConfig::default(), room_start).expect("physics");
        b.iter(|| simulate_one_second(&mut sim, room_start, false))
    });
    group.bench_function("office_1_simulated_second_with_clearance", |b| {
        let mut sim = RobotPhysics::new(&world, &robot, &PhysicsConfig::default(), start).expect("physics");
        b.iter(|| simulate_one_second(&mut sim, start, true))
    });
    group.finish();

    if thread_cpu_time().is_some() {
        let mut group = c.benchmark_group("cpu_time");
        group.sample_size(10);
        group.bench_function("office_1_simulated_second", |b| {
            let mut sim = RobotPhysics::new(&world, &robot, &PhysicsConfig::default(), start).expect("physics");
            b.iter_custom(|iters| {
                let wall = Instant::now();
                let cpu = thread_cpu_time().unwrap_or_default();
                for _ in 0..iters {
                    simulate_one_second(&mut sim, start, false);
                }
                thread_cpu_time().map(|t| t - cpu).unwrap_or_else(|| wall.elapsed())
            })
        });
        group.finish();
    }

    // The whole runner without echo sensors: 20 simulated seconds of the office scenario.
    let mut scenario = Scenario::bundled("office").expect("office scenario");
    scenario.sensors.clear();
    scenario.stop.duration_s = Some(20.0);
    let mut group = c.benchmark_group("runner");
    group.sample_size(10);
    group.bench_function("office_20_simulated_seconds_no_sensors", |b| {
        b.iter(|| echoslam_sim::ScenarioRun::new(&scenario).world(&world).robot(&robot).run().expect("run"))
    });

    // A whole run's real-time factor: 20 simulated seconds of the office scenario with its radar and
    // binaural sonar (≈ 57 frames), physics overlapping the echo rendering on the global rayon pool.
    // Real-time factor = 20 s / measured time.
    let mut scenario = Scenario::bundled("office").expect("office scenario");
    scenario.stop.duration_s = Some(20.0);
    group.bench_function("office_20_simulated_seconds_radar_and_sonar", |b| {
        b.iter(|| echoslam_sim::ScenarioRun::new(&scenario).world(&world).robot(&robot).run().expect("run"))
    });
    group.finish();
}

criterion_group!(benches, physics_step);
criterion_main!(benches);
